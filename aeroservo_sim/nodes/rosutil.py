"""Small helpers that every aeroservo_sim node uses: arrays, parameters, spinning, sim time.

Array convention
----------------
Every vector topic is a ``std_msgs/Float64MultiArray`` with exactly one layout dimension::

    layout.data_offset = 0
    layout.dim[0].label  = 'h,alpha,beta'   # channel names joined by ',' ('' if unnamed)
    layout.dim[0].size   = len(data)
    layout.dim[0].stride = len(data)

The layout is built once (:func:`make_array`) and the message is reused: in the hot loop only
``msg.data`` changes (:func:`set_data`, or ``msg.data = values.tolist()``).  Receivers check the
length and finiteness with :func:`array_from_msg` and may read the names with
:func:`labels_from_msg`.

Lockstep step tags
------------------
In lockstep mode the plant's ``sensors`` and the controller's ``actuator_command`` carry the
step index k they belong to, in a second, unit layout dimension (the array shape becomes
``(n, 1)``: the data are unchanged)::

    layout.dim[1].label = 'step=1234'
    layout.dim[1].size  = 1
    layout.dim[1].stride = 1

A controller answers the sensors of step k with a command tagged k (:func:`step_tag`,
:func:`set_step_tag`). The tags make resends safe: a resent request is answered from a cache
instead of stepping the control law twice, and a late duplicate answer is recognised by the
plant. Untagged commands (a controller that does not know the convention) are accepted as the
answer to the current step.

Process scheduling
------------------
:func:`apply_scheduling` pins every thread of the process to a set of CPUs and / or gives it
a SCHED_FIFO priority (the nodes' ``cpus`` and ``realtime_priority`` parameters).
"""
import array
import contextlib
import errno
import fcntl
import functools
import gc
import sys
import tempfile
import threading
import time
import math
import os

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from .cdr import STEP_TAG, sim_time_parts   # STEP_TAG: the step tag's label prefix

try:
    from rclpy.experimental import EventsExecutor
except ImportError:  # rclpy older than Jazzy
    EventsExecutor = None

__all__ = [
    'BackgroundNode', 'JitterStats', 'StepSchedule', 'all_finite', 'apply_scheduling',
    'array_from_msg', 'check_cpus', 'declare', 'declare_scheduling', 'ends_quietly', 'freeze_heap',
    'labels_from_msg', 'make_array', 'make_executor', 'parse_cpus', 'periodic',
    'reserve_domain', 'run_node', 'set_data', 'set_step_tag', 'sim_time_msg', 'spin',
    'step_tag',
]


#: Environment variable overriding the executor choice of :func:`make_executor`.
EXECUTOR_ENV = 'AEROSERVO_EXECUTOR'

# EventsExecutor.spin() without a timeout busy-waits at 100 % CPU and ignores SIGINT in
# rclpy 9.1 (Kilted); spinning in slices of this length avoids both (see docs/ros_notes.md).
_SPIN_SLICE = 0.5


def make_array(values, labels=None, *, tagged=False):
    """Build a Float64MultiArray whose single layout dimension names its channels.

    Parameters
    ----------
    values : array_like
        The data; flattened to float64.
    labels : sequence of str or str, optional
        Channel names, joined with ``','`` into ``dim[0].label`` (a str is used as is).
        None leaves the label empty.
    tagged : bool, optional
        Add the unit dimension of the lockstep step tag (``'step=0'``; see
        :func:`set_step_tag`).

    Returns
    -------
    std_msgs.msg.Float64MultiArray
        ``dim[0].size == dim[0].stride == len(data)``, ``data_offset == 0``.

    Raises
    ------
    ValueError
        If the number of labels differs from the number of values, or a label contains ','.
    """
    data = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    if labels is None:
        label = ''
    elif isinstance(labels, str):
        label = labels
    else:
        labels = [str(x) for x in labels]
        if len(labels) != data.size:
            raise ValueError(f'{len(labels)} labels for {data.size} values')
        if any(',' in x for x in labels):
            raise ValueError(f'a channel label must not contain a comma: {labels}')
        label = ','.join(labels)
    dims = [MultiArrayDimension(label=label, size=data.size, stride=data.size)]
    if tagged:
        dims.append(MultiArrayDimension(label=f'{STEP_TAG}0', size=1, stride=1))
    msg = Float64MultiArray(layout=MultiArrayLayout(dim=dims, data_offset=0))
    set_data(msg, data)
    return msg


def set_step_tag(msg, k):
    """Set the lockstep step tag of a message made with ``make_array(..., tagged=True)``."""
    msg.layout.dim[1].label = f'{STEP_TAG}{k}'
    return msg


def step_tag(msg):
    """Return the lockstep step tag of a Float64MultiArray, or None if it has none.

    A tag is a second layout dimension of size 1 labelled ``'step=<k>'`` with k >= 0; anything
    else (no second dimension, another label, a malformed number) counts as untagged.
    """
    dims = msg.layout.dim
    if len(dims) != 2:
        return None
    label = dims[1].label
    if not label.startswith(STEP_TAG):
        return None
    digits = label[len(STEP_TAG):]
    return int(digits) if digits.isdigit() and digits.isascii() else None


def set_data(msg, values):
    """Replace ``msg.data`` with float64 values (the fastest assignment, about 0.4 us).

    Parameters
    ----------
    msg : std_msgs.msg.Float64MultiArray
        The message to fill (its layout is left alone).
    values : array_like
        The new data, flattened to float64.

    Returns
    -------
    std_msgs.msg.Float64MultiArray
        ``msg``.
    """
    data = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    msg.data = array.array('d', data.tobytes())
    return msg


def labels_from_msg(msg):
    """Return the channel names of a message built by :func:`make_array` (``[]`` if none).

    Parameters
    ----------
    msg : std_msgs.msg.Float64MultiArray
        The message.

    Returns
    -------
    list of str
    """
    dims = msg.layout.dim
    return dims[0].label.split(',') if dims and dims[0].label else []


def array_from_msg(msg, n=None, *, topic=None, strict=False):
    """Return ``msg.data`` as a float64 ndarray after checking its length and finiteness.

    Parameters
    ----------
    msg : std_msgs.msg.Float64MultiArray
        The received message.
    n : int, optional
        Required number of values; None accepts any length.
    topic : str, optional
        Topic name used in the error message.
    strict : bool, optional
        Raise ValueError on a bad message instead of returning None.

    Returns
    -------
    numpy.ndarray or None
        A fresh (not shared with the message) 1-D array, or None if the message is bad and
        ``strict`` is false.

    Raises
    ------
    ValueError
        If ``strict`` and the length is not ``n`` or a value is NaN or infinite.
    """
    values = np.frombuffer(msg.data, dtype=np.float64)
    if n is not None and values.size != n:
        reason = f'expected {n} values, got {values.size}'
    elif not np.isfinite(values).all():
        reason = f'non-finite value in {values.tolist()}'
    else:
        return values.copy()
    if strict:
        raise ValueError(f'bad message on {topic or "a topic"}: {reason}')
    return None


_isfinite = math.isfinite


def all_finite(values):
    """True if no value of a float64 array is NaN or infinite (fast for a few values)."""
    if len(values) <= 16:
        return all(map(_isfinite, values.tolist()))
    return bool(np.isfinite(values).all())


def periodic(period, keep_going, index=False):
    """Yield the wake-up time [s, perf_counter] of each period of a loop that sleeps to
    absolute deadlines ``t0 + k period``, while ``keep_going()`` is true; with ``index``,
    ``(time, k)``: k is the deadline the wake-up serves (the last one before it, from 0).

    A wake-up more than a period late skips the deadlines it missed, as rcl timers do
    (:class:`JitterStats` counts them); a late one does not shift the following ones.
    The plant's realtime stepping thread and the bench's plain sleep loop (its floor) run
    this same loop.
    """
    start = time.perf_counter()
    deadline, k = start + period, 0
    while keep_going():
        delay = deadline - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        now = time.perf_counter()
        late = max(0, int((now - deadline) // period))      # deadlines overrun
        yield (now, k + late) if index else now
        k += 1 + late
        deadline = start + (k + 1) * period


class StepSchedule:
    """The steps a realtime plant owes at each wake-up: sim time locked to the wall clock.

    Period k (from the first wake-up, ``first + k period``) owes one step. A wake-up belongs
    to the period of the deadline it serves, when the caller knows it (``index``: the deadline
    index of :func:`periodic`), else to ``round((now - first) / period)``. Policies:

    ``catch_up``
        Run every step owed, late: after a wake-up 2.3 periods late, three steps at once. Sim
        time stays locked to the wall clock and no period's step is lost, unless more than
        ``limit`` are owed at once (a long stall): those beyond it are dropped and counted as
        missed.
    ``skip``
        One step per wake-up, as an rcl timer: the periods a late wake-up overran have no step
        (missed), and sim time falls behind the wall clock by one step for each.

    ``missed`` counts the periods whose step never ran (for ``skip`` exactly
    :attr:`JitterStats.missed` of the same wake-ups, given the same ``index``); ``caught_up``
    the steps run late, in a later period's wake-up. Periods that pass while paused owe
    nothing.
    """

    POLICIES = ('catch_up', 'skip')

    def __init__(self, period, policy='catch_up', limit=200):
        if policy not in self.POLICIES:
            raise ValueError(f'overrun policy must be one of {self.POLICIES}, got {policy!r}')
        self.period, self.policy, self.limit = float(period), policy, max(1, int(limit))
        self.first = self._index0 = None
        self.done = 0          # periods accounted for (stepped, dropped or paused through)
        self.elapsed = 0       # periods owed while running
        self.steps = 0         # steps run
        self.caught_up = 0

    @property
    def missed(self):
        """Periods whose step never ran."""
        return max(0, self.elapsed - self.steps)

    def due(self, now, running=True, index=None):
        """Steps to run at wall time ``now`` [s] (0 while not ``running``).

        ``index``: the deadline this wake-up serves, when the caller knows it (the deadline
        index of :func:`periodic`); else ``round((now - first) / period)``, which counts from
        the first wake-up and so takes that one's lateness for all of them.
        """
        if self.first is None:
            self.first = now
            self._index0 = index
        if index is None:
            index = round((now - self.first) / self.period)
        else:
            index -= self._index0
        owed = max(0, index + 1 - self.done)
        self.done += owed
        if not running:
            return 0
        self.elapsed += owed
        n = 1 if self.policy == 'skip' else min(owed, self.limit)
        self.steps += n
        self.caught_up += max(0, n - 1)
        return n


class JitterStats:
    """Period statistics of a periodic callback, kept in O(1) per tick.

    ``tick(now)`` records the interval since the previous tick: its jitter ``|interval -
    period|`` goes into a histogram of 1 us bins (up to ``max_us``, beyond that into the last
    bin; the exact maximum is kept separately); an interval longer than 1.5 periods counts as
    an overrun. :meth:`summary` reads p50 / p99 from the histogram (to 1 us) in well under a
    millisecond, however long the run - unlike sorting a list of every period, which took
    milliseconds inside a 1 ms timer callback.

    Missed periods are the periods in which no tick ran, for a callback scheduled on absolute
    deadlines that skips the periods it overran (an rcl timer, the plant's stepping thread):
    the periods elapsed since the first tick less the ticks since, ``round((last - first) /
    period) - count``, or with the deadline index of each tick (``tick(now, index)``, as
    :func:`periodic` gives it) exactly ``index_last - index_first - count``. A tick that
    comes 0.6 periods late is jitter and an overrun, not a missed period: its period had its
    tick, and the next tick keeps to the schedule.

    Parameters
    ----------
    period : float
        Nominal period [s].
    max_us : int
        Histogram range [us].
    """

    def __init__(self, period, max_us=20_000):
        self.period = float(period)
        self._top = int(max_us)
        self.reset()

    def reset(self):
        """Forget every recorded tick."""
        self._hist = np.zeros(self._top + 1, dtype=np.int64)
        self.count = 0
        self.max_us = 0.0
        self.overruns = 0
        self.first = self.last = None
        self._index0 = self._index = None

    @property
    def missed(self):
        """Periods without a tick since the first tick (by time: exact to one period at any
        moment; by deadline index: exact)."""
        if self.first is None:
            return 0
        if self._index is not None:
            return max(0, self._index - self._index0 - self.count)
        return max(0, round((self.last - self.first) / self.period) - self.count)

    def tick(self, now, index=None):
        """Record a callback at time ``now`` [s], serving deadline ``index`` if known."""
        last, self.last = self.last, now
        self._index = index
        if last is None:
            self.first, self._index0 = now, index
            return
        interval = now - last
        jitter_us = abs(interval - self.period) * 1e6
        b = int(jitter_us)
        self._hist[b if b < self._top else self._top] += 1
        self.count += 1
        if jitter_us > self.max_us:
            self.max_us = jitter_us
        if interval > 1.5 * self.period:
            self.overruns += 1

    def percentile(self, q, _cumulative=None):
        """The q-th percentile(s) of the jitter [us] (bin centre; 0 before two ticks)."""
        qs = np.atleast_1d(np.asarray(q, dtype=float))
        if not self.count:
            out = np.zeros(qs.size)
        else:
            cumulative = np.cumsum(self._hist) if _cumulative is None else _cumulative
            bins = np.searchsorted(cumulative, qs / 100.0 * (self.count - 1), side='right')
            out = np.where(bins < self._top, np.minimum(bins + 0.5, self.max_us), self.max_us)
        return float(out[0]) if np.ndim(q) == 0 else out.tolist()

    def summary(self):
        """``jitter_p50_us``, ``jitter_p99_us``, ``jitter_max_us``, ``missed``, ``overruns``,
        ``ticks``."""
        p50, p99 = self.percentile([50, 99])
        return {'jitter_p50_us': p50, 'jitter_p99_us': p99, 'jitter_max_us': self.max_us,
                'missed': self.missed, 'overruns': self.overruns, 'ticks': self.count}


def declare(node, name, default, description, *, read_only=False, range=None, integer=False):
    """Declare a statically typed parameter with a descriptor and return its value.

    Numbers are doubles unless ``integer`` is true, so ``declare(node, 'dt', 1, ...)`` is a
    DOUBLE parameter, and an integer override such as ``-p speed:=17`` is accepted for it
    (rclpy alone rejects it with InvalidParameterTypeException).

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    name : str
        Parameter name.
    default : bool, int, float, str or list of one of those
        Default value; it fixes the parameter type.  A list must not be empty.
    description : str
        Human-readable description, shown by ``ros2 param describe``.
    read_only : bool, optional
        Refuse changes after start-up.
    range : tuple of (lo, hi), optional
        Inclusive bounds, checked by rclpy on declaration and on every change.
    integer : bool, optional
        Declare an INTEGER parameter (``default`` and ``range`` are cast to int).

    Returns
    -------
    object
        The value after command-line / YAML overrides.
    """
    is_number = isinstance(default, (int, float)) and not isinstance(default, bool)
    if integer:
        default = int(default)
    elif is_number:
        default = float(default)
        _coerce_integer_override(node, name)
    elif range is not None:
        raise ValueError(f'parameter {name}: a range needs a numeric default, got {default!r}')
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if range is not None:
        lo, hi = range
        if integer:
            descriptor.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        else:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return node.declare_parameter(name, default, descriptor).value


def _coerce_integer_override(node, name):
    """Turn an INTEGER override of a DOUBLE parameter into a DOUBLE one (``speed:=17``)."""
    overrides = getattr(node, '_parameter_overrides', {})
    override = overrides.get(name)
    if override is not None and override.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(override.value))


def parse_cpus(text):
    """Parse a CPU list as ``taskset -c`` writes it: ``'0'``, ``'0,1'``, ``'0-3,6'``.

    Returns
    -------
    set of int
        Empty for an empty or blank string (meaning: leave the affinity alone).

    Raises
    ------
    ValueError
        On anything else, naming the offending item.
    """
    cpus = set()
    for item in str(text).replace(' ', '').split(','):
        if not item:
            continue
        lo, sep, hi = item.partition('-')
        if not lo.isdigit() or (sep and not hi.isdigit()):
            raise ValueError(f'expected CPU numbers like 0 or 0,1 or 0-3, got {item!r}')
        lo, hi = int(lo), int(hi) if sep else int(lo)
        if hi < lo:
            raise ValueError(f'empty CPU range {item!r}')
        cpus.update(range(lo, hi + 1))
    return cpus


def check_cpus(cpus):
    """Raise ValueError if a CPU number is not one of this machine's (0 .. cpu_count-1)."""
    present = set(range(os.cpu_count() or 1))
    if not set(cpus) <= present:
        raise ValueError(f'CPU(s) {sorted(set(cpus) - present)} not available; this machine '
                         f'has CPUs 0..{max(present)}')


def apply_scheduling(cpus=(), priority=0):
    """Pin every thread of this process to ``cpus`` and / or make it SCHED_FIFO ``priority``.

    rcl and the DDS implementation start their threads in ``rclpy.init`` and when a node is
    created, so a node that calls this from its constructor must apply it to all threads of
    the process (``/proc/self/task``), not only the calling one; threads started later (the
    executor's) inherit the settings of the thread that starts them.

    Why pin: in lockstep only one of plant and controller works at any moment, so putting
    both on one CPU replaces every cross-CPU wake-up (tens of microseconds on a virtual
    machine) by a same-CPU context switch. Why SCHED_FIFO: a realtime plant's timer then
    preempts ordinary processes. It needs CAP_SYS_NICE (or an rtprio limit).

    Parameters
    ----------
    cpus : iterable of int
        CPUs to run on; empty leaves the affinity alone.
    priority : int
        1..99 for SCHED_FIFO; 0 leaves the scheduling policy alone.

    Returns
    -------
    list of str
        Problems that did not stop the node (no permission): one message each, to be logged.

    Raises
    ------
    ValueError
        If a CPU is not available to this process, or the priority is out of range.
    """
    cpus = set(cpus)
    if not 0 <= int(priority) <= 99:
        raise ValueError(f'must be 0 (normal) or 1..99 (SCHED_FIFO), got {priority}')
    check_cpus(cpus)
    try:
        threads = [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        threads = [0]
    for tid in threads if cpus else ():
        try:
            os.sched_setaffinity(tid, cpus)
        except ProcessLookupError:   # a thread that ended meanwhile
            continue
        except OSError as exc:
            if exc.errno == errno.EINVAL:      # e.g. none of them in our cpuset
                raise ValueError(f'cannot run on CPU(s) {sorted(cpus)}: {exc.strerror}; '
                                 f'allowed: {sorted(os.sched_getaffinity(0))}') from None
            raise
    for tid in threads if priority else ():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(int(priority)))
        except ProcessLookupError:
            continue
        except PermissionError as exc:
            return [f'SCHED_FIFO priority {priority} not permitted ({exc.strerror}); '
                    'running with normal scheduling (needs CAP_SYS_NICE or an rtprio limit)']
    return []


def declare_scheduling(node):
    """Declare a node's ``cpus`` and ``realtime_priority`` parameters and apply them.

    Raises
    ------
    aeroservo_sim.errors.InputError
        On a malformed CPU list, an unavailable CPU or a priority out of range (the node's
        name and the parameter are named).
    """
    from ..errors import InputError
    name = node.get_name()
    text = declare(node, 'cpus', '', "CPUs for every thread of this node's process, as "
                   "taskset -c: '0', '0,1', '0-3'; empty: unchanged", read_only=True)
    priority = declare(node, 'realtime_priority', 0, 'SCHED_FIFO priority 1..99 for every '
                       'thread of the process; 0: normal scheduling', read_only=True,
                       integer=True)
    if not 0 <= priority <= 99:
        raise InputError(f'must be 0 (normal) or 1..99 (SCHED_FIFO), got {priority}', name,
                         'realtime_priority')
    try:
        cpus = parse_cpus(text)
    except ValueError as exc:
        raise InputError(str(exc), name, 'cpus') from None
    try:
        problems = apply_scheduling(cpus, priority)
    except ValueError as exc:
        raise InputError(str(exc), name, 'cpus') from None
    for problem in problems:
        node.get_logger().warning(f'realtime_priority: {problem}')
    if cpus or (priority and not problems):
        node.get_logger().info(
            'scheduling: ' + ', '.join(filter(None, [
                f'CPUs {sorted(cpus)}' if cpus else '',
                f'SCHED_FIFO {priority}' if priority and not problems else ''])))
    return cpus, (0 if problems else priority)


def sim_time_msg(t_seconds):
    """Convert a simulation time in seconds into a ``builtin_interfaces/Time``.

    Parameters
    ----------
    t_seconds : float
        Time since the start of the simulation [s], >= 0; rounded to the nanosecond.

    Returns
    -------
    builtin_interfaces.msg.Time
    """
    sec, nanosec = sim_time_parts(t_seconds)
    return Time(sec=sec, nanosec=nanosec)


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
    kind = kind or os.environ.get(EXECUTOR_ENV) or ('events' if EventsExecutor else 'single')
    if kind == 'events' and EventsExecutor is not None:
        return EventsExecutor(context=context)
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
        with rclpy.init(args=args):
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
                for node in _as_list(nodes):
                    node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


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
                executor.spin_until_future_complete(executor.create_future(), _SPIN_SLICE)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # a signal in the middle of the EventsExecutor's C++ -> Python call surfaces as a
        # pybind11 RuntimeError ("Unable to convert call argument ..."): a shutdown, not a
        # failure, once the context is down
        if context.ok():
            raise
    finally:
        # Detach the nodes first: the EventsExecutor then clears the callbacks it set on
        # their DDS entities while those still exist. Destroying entities whose callbacks are
        # still armed races with late DDS events (a peer that died a moment ago) and can
        # crash (ros2/rclpy#1644; seen once as a SIGSEGV in a recorder's destroy_node).
        for node in nodes:
            try:
                executor.remove_node(node)
            except Exception:  # noqa: BLE001 - already gone, or the context is down
                pass
        executor.shutdown()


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


def freeze_heap():
    """Collect once, then put every object alive now beyond the cyclic garbage collector.

    A node's imports (rclpy, numpy, scipy, numba) leave ~100 000 tracked objects; a full
    collection walks all of them and takes 30-40 ms, a stall of 30-40 periods in a 1 kHz loop
    and longer than a lockstep resend timeout, at a moment the collector chooses.
    ``gc.freeze()`` (the remedy CPython documents for this) leaves only the objects made
    afterwards to the collector; the frozen ones are never freed, which is what a node's
    modules and set-up want anyway.
    """
    gc.collect()
    gc.freeze()


def run_node(node_class, args=None):
    """``main()`` of a node: spin ``node_class`` until shutdown, then exit.

    A bad parameter or file (:class:`~aeroservo_sim.errors.InputError`) is reported in one
    line without a traceback and the process exits with status 2. A node ends its own run by
    setting ``exit_code`` and shutting its context down (never by raising in a callback).
    """
    from ..errors import InputError
    made = []

    def factory():
        made.append(node_class())
        freeze_heap()
        return made[-1]

    try:
        spin(factory, args=args)
    except InputError as exc:
        print(f'{node_class.__name__}: error: {exc}', file=sys.stderr)
        sys.exit(2)
    sys.exit(getattr(made[0], 'exit_code', 0) if made else 0)


DOMAIN_LOCK_DIR = os.path.join(tempfile.gettempdir(), 'aeroservo_ros_domains')


@contextlib.contextmanager
def reserve_domain(domains, start=0):
    """Hold a ROS domain id from ``domains`` that no other user of this protocol holds.

    The ids are tried from ``start`` (modulo their count); each is held by an ``flock`` on a
    file in ``$TMPDIR/aeroservo_ros_domains`` until the block exits, so parallel test runs and
    benchmarks on one machine never share a domain.

    Yields
    ------
    int

    Raises
    ------
    RuntimeError
        If every id is held.
    """
    domains = list(domains)
    os.makedirs(DOMAIN_LOCK_DIR, exist_ok=True)
    for i in range(len(domains)):
        domain_id = domains[(start + i) % len(domains)]
        fd = os.open(os.path.join(DOMAIN_LOCK_DIR, f'{domain_id}.lock'),
                     os.O_CREAT | os.O_RDWR)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        try:
            yield domain_id
        finally:
            os.close(fd)  # releases the lock
        return
    raise RuntimeError(f'all ROS domains {domains[0]}..{domains[-1]} are in use')


class BackgroundNode:
    """A node in its own rclpy Context, spun by a SingleThreadedExecutor in a daemon thread.

    For watchers and probes inside another program (the ``run`` command, tests, benchmarks):
    a fresh Context never touches rclpy's default context or its signal handlers. Entities may
    be created on ``self.node`` while it spins. Use as a context manager, or call
    :meth:`close`.

    Parameters
    ----------
    name : str
        Node name.
    domain_id : int, optional
        ROS domain (default: ``ROS_DOMAIN_ID`` of the environment).
    localhost : bool
        Discover peers on this machine only (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
        read by rcl at initialisation; the environment is restored afterwards).
    """

    def __init__(self, name, domain_id=None, localhost=False):
        old = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
        if localhost:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        try:
            self.context = rclpy.Context()
            rclpy.init(context=self.context, domain_id=domain_id)
        finally:
            if localhost and old is None:
                del os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']
            elif localhost:
                os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = old
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=f'{name}-spin', daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            while not self._stop.is_set() and self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass

    def close(self):
        """Stop spinning, destroy the node and shut the context down."""
        self._stop.set()
        self._thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
