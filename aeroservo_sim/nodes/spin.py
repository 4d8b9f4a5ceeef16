"""Spinning a node until shutdown, quietly on SIGINT / SIGTERM, and a node's ``main()``.

Signals work through rclpy's handlers, which ``rclpy.init`` installs for the default context
only (the factory form of :func:`spin` uses it); don't replace them with ``signal.signal``.
The rclpy differences between ROS 2 distributions are in :mod:`.compat`.
"""
import contextlib
import faulthandler
import functools
import os
import signal
import sys
import threading

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from ..inputs.errors import InputError
from ..runtime import startup
from ..runtime.timing import freeze_heap
from . import compat

__all__ = ['make_executor', 'spin', 'ends_quietly', 'run_node', 'EXECUTOR_ENV']


#: Environment variable overriding the executor choice of :func:`make_executor`.
EXECUTOR_ENV = 'AEROSERVO_EXECUTOR'

# EventsExecutor.spin() without a timeout busy-waits at 100 % CPU and ignores SIGINT in
# rclpy 9.1 (Kilted); spinning in slices of this length avoids both (see docs/ros_notes.md).
_SPIN_SLICE = 0.5

#: Seconds each part of an ended node's teardown (the executor's shutdown, the DDS teardown
#: of its nodes) may take before the process exits without it, with the node's own status
#: (the launcher waits :data:`~aeroservo_sim.graph.launcher.STOP_GRACE_S` after SIGINT before
#: it escalates).
TEARDOWN_LIMIT_S = 5.0

#: Seconds after :data:`TEARDOWN_LIMIT_S` at which a teardown that holds the GIL (a call into
#: rclpy or the RMW that blocks without releasing it: the watchdog thread can then never run)
#: is ended by faulthandler's own thread instead: every thread's Python stack to the node's
#: log, then exit status 1.
TEARDOWN_BACKSTOP_S = 2.0


def make_executor(context=None, kind=None):
    """Create the fastest available executor.

    Parameters
    ----------
    context : rclpy.context.Context, optional
        The context; the default context if None.
    kind : {'events', 'single'}, optional
        Force an executor; default: ``$AEROSERVO_EXECUTOR``, else ``'events'`` when
        ``rclpy.experimental.EventsExecutor`` exists (several times faster), else ``'single'``.

    Returns
    -------
    rclpy.executors.Executor
    """
    kind = kind or os.environ.get(EXECUTOR_ENV) or ('events' if compat.EventsExecutor else
                                                    'single')
    if kind == 'events' and compat.EventsExecutor is not None:
        return compat.EventsExecutor(context=context)
    if kind in ('events', 'single'):
        return SingleThreadedExecutor(context=context)
    raise ValueError(f'{EXECUTOR_ENV} must be events or single, got {kind!r}')


def spin(node_or_nodes, *, args=None, executor=None):
    """Spin nodes until shutdown; SIGINT / SIGTERM end it quietly (no traceback).

    Signals work through rclpy's handlers, which ``rclpy.init`` installs for the default
    context only (the factory form uses it); don't replace them with ``signal.signal``.

    Parameters
    ----------
    node_or_nodes : Node, sequence of Node, or callable
        Nodes to spin (rclpy already initialised by the caller), or a node class / factory
        returning a node or a sequence of nodes: then this call also initialises rclpy with
        ``args``, destroys the nodes and shuts rclpy down.
    args : list of str, optional
        Command-line arguments for ``rclpy.init`` (factory form only).
    executor : rclpy.executors.Executor, optional
        Default: :func:`make_executor`.

    Examples
    --------
    >>> def main(args=None):
    ...     spin(PlantNode, args=args)        # doctest: +SKIP
    """
    if isinstance(node_or_nodes, Node) or not callable(node_or_nodes):
        _spin_nodes(node_or_nodes, executor)
        return
    try:
        with compat.initialized(args=args):
            try:
                nodes = node_or_nodes()
            except Exception:
                # a signal during set-up shuts the context down under the node, whose next
                # entity then fails to be created: that is a quiet end, not an error
                if rclpy.ok():
                    raise
                return
            try:
                _spin_nodes(nodes, executor)
            finally:
                _tear_down(_as_list(nodes))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def _tear_down(nodes, limit=None):
    """Destroy the nodes after their spin, under a watchdog (:func:`_bounded`).

    A node's own closing (``close()``: the recorder's bag) runs first and in full. The DDS
    teardown that follows can, rarely, hang when peers leave the graph at the same moment
    (seen on a loaded machine with two graphs ending together: neither SIGINT nor SIGTERM
    ended the process; the same race once crashed in ``destroy_node``, cf. ros2/rclpy#1644).
    After ``limit`` seconds (:data:`TEARDOWN_LIMIT_S`) the process says so on stderr and
    exits with the node's own exit status: its work is done and nothing is left to lose.
    """
    for node in nodes:
        close = getattr(node, 'close', None)
        if callable(close):
            close()
    code = getattr(nodes[0], 'exit_code', 0) if nodes else 0
    name = _name_of(nodes[0]) if nodes else 'node'
    startup.mark('node', 'teardown')
    try:
        with _bounded(name, 'the DDS teardown', code, limit):
            for node in nodes:
                node.destroy_node()
    finally:
        startup.mark('node', 'torn down')


@contextlib.contextmanager
def _bounded(name, what, code, limit=None):
    """Run the block under a watchdog: after ``limit`` s (:data:`TEARDOWN_LIMIT_S`) the
    process says so on stderr and exits with ``code`` (the node's own status: its run is
    over, nothing is left to lose).

    The watchdog is a Python thread, which needs the GIL: a call that blocks in C++ holding it
    would keep it from ever running (and a signal's Python handler too). So faulthandler's
    watchdog, a thread of its own that needs no GIL, backs it up
    :data:`TEARDOWN_BACKSTOP_S` later: every thread's stack to stderr (the node's log), exit
    status 1.
    """
    limit = TEARDOWN_LIMIT_S if limit is None else limit

    def expire():
        print(f'[{name}] {what} did not end within {limit:g} s: exiting without it '
              f'(status {code})', file=sys.stderr, flush=True)
        os._exit(code)
    watchdog = threading.Timer(limit, expire)
    watchdog.daemon = True
    watchdog.start()
    backstop = _arm_backstop(limit + TEARDOWN_BACKSTOP_S)
    try:
        yield
    finally:
        watchdog.cancel()
        if backstop:
            faulthandler.cancel_dump_traceback_later()


def _arm_backstop(seconds):
    """Arm faulthandler's watchdog: after ``seconds`` every thread's stack to stderr, exit 1."""
    try:
        faulthandler.dump_traceback_later(seconds, exit=True, file=sys.stderr)
        return True
    except (ValueError, AttributeError, OSError, RuntimeError):   # no usable stderr
        return False


def _name_of(node):
    try:
        return node.get_name()
    except Exception:  # noqa: BLE001 - a node that destroyed its handle itself (the plant)
        return type(node).__name__


def _as_list(nodes):
    return [nodes] if isinstance(nodes, Node) else list(nodes)


def _spin_nodes(nodes, executor):
    nodes = _as_list(nodes)
    context = nodes[0].context
    if not context.ok():   # (checked first: a failed executor __init__ prints from __del__)
        return             # a signal arrived before the spin started: nothing to spin
    try:
        executor = executor or make_executor(context)
        for node in nodes:
            executor.add_node(node)
    except Exception:
        if context.ok():
            raise
        return
    try:
        if isinstance(executor, Executor):
            executor.spin()
        else:  # EventsExecutor (not an rclpy.executors.Executor subclass)
            while context.ok():
                executor.spin_until_future_complete(compat.new_future(executor), _SPIN_SLICE)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # a signal in the middle of the EventsExecutor's C++ -> Python call surfaces as a
        # pybind11 RuntimeError ("Unable to convert call argument ..."): a shutdown, not a
        # failure, once the context is down
        if context.ok():
            raise
    finally:
        startup.mark('node', 'spin ended')
        _shut_down_executor(executor, nodes)


def _shut_down_executor(executor, nodes, limit=None):
    """Detach the nodes and shut the executor down, bounded (:func:`_bounded`).

    Detach the nodes first: the EventsExecutor then clears the callbacks it set on their DDS
    entities while those still exist. Destroying entities whose callbacks are still armed
    races with late DDS events (a peer that died a moment ago) and can crash
    (ros2/rclpy#1644; seen once as a SIGSEGV in a recorder's destroy_node). The shutdown
    waits for a callback in progress (``timeout_sec``: the limit), and clearing the
    callbacks calls into the RMW, which can block when peers leave at the same moment: the
    watchdog bounds both.
    """
    limit = TEARDOWN_LIMIT_S if limit is None else limit
    name = _name_of(nodes[0])
    with _bounded(name, 'the executor shutdown', getattr(nodes[0], 'exit_code', 0), limit):
        for node in nodes:
            try:
                executor.remove_node(node)
            except Exception:  # noqa: BLE001 - already gone, or the context is down
                pass
        try:
            if executor.shutdown(timeout_sec=limit) is False:
                print(f'[{name}] executor shutdown: a callback still running after {limit:g} '
                      's (left to the process exit)', file=sys.stderr, flush=True)
        except Exception as exc:  # noqa: BLE001 - the spin has ended; the node's work is done
            # (an executor that fails to clear a callback of an entity a late peer touched
            # must not turn a finished run into a failed one: the teardown watchdog still
            # bounds what follows; tested after a burst of parameter calls)
            print(f'[{name}] executor shutdown: {exc!r} (ignored)', file=sys.stderr,
                  flush=True)


def ends_quietly(callback):
    """Decorate a node's callback method: Ctrl-C inside it shuts the node down quietly.

    rclpy's SIGINT handler shuts the context down and then lets Python raise
    KeyboardInterrupt wherever the main thread is; inside a callback the executor would log
    it as ``[FATAL] Exception in ... callback``. The wrapper turns it into
    ``context.try_shutdown()``, which ends :func:`spin` as usual.
    """
    @functools.wraps(callback)
    def wrapper(self, *args):
        try:
            return callback(self, *args)
        except KeyboardInterrupt:
            self.context.try_shutdown()
    return wrapper


def _interrupts_until_set_up():
    """SIGINT raises KeyboardInterrupt until the returned event is set, then does nothing
    at the Python level; returns the event.

    rclpy's handler (installed by ``rclpy.init``, after this) shuts the context down, which
    ends the spin, and then chains to the Python handler it found. Python's default raises
    KeyboardInterrupt in the main thread at its next bytecode, wherever that is: late, under
    load, that can be in the teardown after the spin, skipping the executor's shutdown (the
    nodes then destroyed with the executor's callbacks still set on their entities: the race
    of ros2/rclpy#1644) or cutting a node's close short. A node whose SIGINT handler is its
    own (the recorder's no-op) keeps it.
    """
    set_up = threading.Event()
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        set_up.set()
        return set_up

    def on_sigint(signum, frame):
        if not set_up.is_set():
            raise KeyboardInterrupt
    try:
        signal.signal(signal.SIGINT, on_sigint)
    except ValueError:             # not the main thread: leave Python's default
        pass
    return set_up


def run_node(node_class, args=None):
    """``main()`` of a node: spin ``node_class`` until shutdown, then exit.

    A bad parameter or file (:class:`~aeroservo_sim.inputs.errors.InputError`) is reported in one
    line without a traceback and the process exits with status 2. A node ends its own run by
    setting ``exit_code`` and shutting its context down (never by raising in a callback).

    SIGINT interrupts the node's set-up (KeyboardInterrupt, as Python's default handler: a
    long database build or compilation ends at once); from the end of the set-up on it only
    ends the spin (:func:`_interrupts_until_set_up`), and the teardown after it is bounded
    (:data:`TEARDOWN_LIMIT_S`): the process exits by itself within the launcher's grace.
    """
    made = []
    who = node_class.__name__
    startup.mark(who, 'imported')
    set_up = _interrupts_until_set_up()
    try:       # the launcher's SIGUSR1 before it forces a node that did not stop: its stacks
        faulthandler.register(signal.SIGUSR1, all_threads=True, file=sys.stderr)
    except (ValueError, AttributeError, OSError, RuntimeError):
        pass

    def factory():
        startup.mark(who, 'rclpy initialized')
        made.append(node_class())
        startup.mark(who, 'node made')
        try:
            freeze_heap()
        except KeyboardInterrupt:
            # rclpy 7 (Jazzy) raises it after shutting the context down: the node exists,
            # so it still gets its teardown (its close(): a recorder's bag); spin ends at once
            pass
        set_up.set()
        return made[-1]

    try:
        spin(factory, args=args)
    except InputError as exc:
        print(f'{node_class.__name__}: error: {exc}', file=sys.stderr)
        sys.exit(2)
    startup.mark(who, 'exiting')
    sys.exit(getattr(made[0], 'exit_code', 0) if made else 0)
