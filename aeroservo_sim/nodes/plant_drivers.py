"""The plant node's stepping drivers, one per ``mode``: what calls the core's step and when.

:class:`RealtimeDriver`
    Steps at 1/dt of wall-clock time, from a stepping thread sleeping to absolute deadlines
    (``realtime_timing: thread``) or from an rclpy timer (``timer``).
:class:`FreerunDriver`
    Steps as fast as possible, in batches of ``FREERUN_BATCH`` steps per timer callback.
:class:`LockstepDriver`
    Publishes the sensors of step k, waits for the controller's command for that step, steps
    (the protocol is :class:`aeroservo_sim.runtime.lockstep.LockstepProtocol`).

Each driver creates its timers (and thread) in :meth:`create_timers`, and ends a bounded run
the same way (:meth:`Driver.end_run`). :func:`make_driver` picks the mode's driver.
"""
import os
import sys
import threading
import time

from ..runtime import lockstep as ls
from ..runtime.timing import freeze_heap, periodic
from .spin import ends_quietly

__all__ = ['Driver', 'RealtimeDriver', 'FreerunDriver', 'LockstepDriver', 'make_driver',
           'FREERUN_BATCH', 'FLUSH_LIMIT_S']

#: Steps of a freerun timer callback.
FREERUN_BATCH = 200
#: Wall time [s] a bounded run's end waits at most for its reliable readers to acknowledge the
#: last messages (a loaded recorder can be a second or more behind; 2 s was once too short).
FLUSH_LIMIT_S = 5.0


class Driver:
    """What every driver does: one step, the end of a finished or diverged run.

    Parameters
    ----------
    node : aeroservo_sim.nodes.plant_node.PlantNode
        The plant node (its lock, status report, logger, context and exit code).
    core : aeroservo_sim.runtime.plant.PlantCore
    out : aeroservo_sim.nodes.plant_publishers.PlantPublishers
    """

    def __init__(self, node, core, out):
        self.node, self.core, self.sim, self.out = node, core, core.sim, out
        self.cfg = node.cfg
        self.context = node.context        # (ends_quietly shuts it down on Ctrl-C)
        self.sent = None                   # the step whose outputs went out last

    def publish(self):
        """The outputs of the current step, once: a step already published is not sent
        again (the end of a run, a diverged step), so a bag holds each step once.
        """
        if self.sent != self.sim.k:
            self.out.outputs()
            self.sent = self.sim.k

    def create_timers(self, clock, own):
        """Create the driver's timers on ``clock``, each recorded with ``own(timer)``."""

    def start(self):
        """Start stepping where a thread steps (after the timers and the start-up log)."""

    def stop(self):
        """Stop a stepping thread (idempotent)."""

    def resume(self):
        """The plant runs again (unpaused, reset while running): go on stepping."""

    def restarted(self):
        """The core was reset to step 0: its outputs go out again."""
        self.sent = None

    def advance(self):
        """One step; on divergence the status goes out at once (and a bounded run ends)."""
        if self.core.advance():
            return True
        if self.sim.status == 'diverged':
            self.node.publish_status()
            if self.cfg.duration > 0:
                self.publish()
                self.end_run(0)
        return False

    def finish_if_done(self):
        if self.core.finished:
            self.publish()
            self.node.publish_status()
            self.node.get_logger().info(
                f'finished: {self.sim.k} steps, t = {self.sim.t:.4f} s')
            self.end_run(0)

    def end_run(self, code):
        """A bounded run is over (``duration`` > 0: finished, diverged, timed out): let the
        readers take the last messages, then end the process with ``code`` (a launch file
        shuts the graph down with it). A run without a duration stays up for reset.
        """
        if self.cfg.duration <= 0:
            return
        self.out.flush(deadline=time.monotonic() + FLUSH_LIMIT_S)
        self.node.exit_code = code
        self.context.try_shutdown()         # ends the spin: the process exits with code


class RealtimeDriver(Driver):
    """Realtime: a stepping thread on absolute deadlines, or an rclpy timer.

    Parameters
    ----------
    priority : int
        The node's SCHED_FIFO priority (0: normal scheduling); the thread runs one above.
    """

    def __init__(self, node, core, out, priority=0):
        super().__init__(node, core, out)
        self.priority = priority
        self._stop = threading.Event()
        self._thread = None

    def create_timers(self, clock, own):
        if self.cfg.realtime_timing == 'timer':
            own(self.node.create_timer(self.cfg.dt, self._on_tick, clock=clock))
        else:
            self._thread = threading.Thread(target=self._loop, daemon=True,
                                            name='plant_realtime')

    def start(self):
        if self._thread is not None:
            # a callback of the executor thread holding the GIL delays the stepper by at most
            # this long (the default is 5 ms, five periods)
            sys.setswitchinterval(min(sys.getswitchinterval(), 2e-4))
            freeze_heap()         # before the first period: a full collection takes ~30 ms
            self._thread.start()

    def stop(self):
        thread, self._thread = self._thread, None
        if thread is not None:
            self._stop.set()
            if thread.is_alive() and thread is not threading.current_thread():
                thread.join(2.0)

    @ends_quietly
    def _on_tick(self):       # (no argument: rclpy would pass a TimerInfo)
        with self.node.lock:
            self._tick(time.perf_counter())

    def _loop(self):
        """The realtime stepping thread: sleep to the next absolute deadline, tick, repeat.

        A wake-up that comes more than a period late skips the deadlines it missed (as rcl
        timers do; the jitter statistics count them); ``_tick`` then runs the steps those
        periods owe (``overrun_policy``).
        """
        if self.priority:
            # one above the process's other threads (executor, DDS), which share its CPUs and
            # its SCHED_FIFO priority: none of them delays a wake-up by running on
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO,
                                      os.sched_param(min(self.priority + 1, 99)))
            except OSError as exc:
                self.node.get_logger().warning(f'stepping thread priority: {exc}')
        try:
            for now, k in periodic(self.cfg.dt,
                                   lambda: not self._stop.is_set() and self.context.ok(),
                                   index=True):
                with self.node.lock:
                    self._tick(now, k)
        except Exception as exc:  # noqa: BLE001 - a dead stepping thread must not be silent
            if self.context.ok():
                self.node.get_logger().error(f'realtime stepping stopped: {exc!r}')
                self.node.exit_code = 1
                self.context.try_shutdown()

    def _tick(self, now, period=None):
        """A realtime wake-up at ``now``, serving deadline ``period`` when it is known (the
        stepping thread; an rclpy timer's wake-ups are placed by their time).
        """
        for _ in range(self.core.due(now, period)):   # more than one: catching up
            self.publish()            # step 0 (and the first after a reset) before its step
            if not self.advance():
                break
            self.publish()
            if self.core.paused:      # a scheduled pause: the steps owed wait for resume
                break
        self.finish_if_done()


class FreerunDriver(Driver):
    """Freerun: ``FREERUN_BATCH`` steps per callback of a fast timer, publishing each."""

    def create_timers(self, clock, own):
        own(self.node.create_timer(1e-4, self._on_timer, clock=clock))

    @ends_quietly
    def _on_timer(self):
        if self.core.paused:
            return
        for _ in range(FREERUN_BATCH):
            self.publish()            # step 0 (and the first after a reset) before its step
            if not self.advance():
                break
            self.publish()
            if self.core.finished or self.core.paused:     # (paused: a scheduled pause)
                break
        self.finish_if_done()


class LockstepDriver(Driver):
    """Lockstep: publish y[k], wait for u[k], step, publish y[k+1], ...

    The timing and the decisions (timeouts, resends, duplicates) are the node's
    :class:`~aeroservo_sim.runtime.lockstep.LockstepProtocol`; this driver turns them into
    publications and steps.
    """

    def __init__(self, node, core, out):
        super().__init__(node, core, out)
        self.protocol = node.protocol
        self.waits = node.reader_wait
        self.awaited = tuple(n for n in self.cfg.wait_for_readers if n)
        self._start_timer = None

    def create_timers(self, clock, own):
        cfg = self.cfg
        self._start_timer = own(self.node.create_timer(0.05, self._start, clock=clock))
        own(self.node.create_timer(min(0.05, cfg.command_timeout / 4, cfg.resend_timeout / 2),
                                   self._watchdog, clock=clock))

    def resume(self):
        if self.protocol.started:
            self.request()

    def _start(self):
        # matched both ways: our sensors reach a subscriber, and a command publisher reaches us
        if self.out.sensor_readers() == 0 or self.node.sub_command.get_publisher_count() == 0:
            return
        self._start_timer.cancel()
        self.node.get_logger().info('controller connected: lockstep running')
        if self.protocol.start(time.perf_counter(), self.core.paused):
            self.request()

    def request(self):
        """Publish the sensors of this step: the request for its command (after the wait
        for the recorded readers that is due, :class:`~aeroservo_sim.runtime.lockstep.ReaderWait`).
        """
        if self.waits.due(self.sim.k):
            self.wait_for_readers()
        self.out.outputs()
        self.sent = self.sim.k
        self.protocol.requested(time.perf_counter())

    def wait_for_readers(self):
        """Wait (at most ``reader_ack_timeout``) until every reliable reader has acknowledged
        every step published, if a reader of a ``wait_for_readers`` node is matched; a wait
        that runs out is said once and the plant waits no more (``reader_waits`` in the
        status counts both).
        """
        k = self.sim.k
        readers = self.out.readers_of_nodes(self.awaited) if self.awaited else []
        if not readers:
            self.waits.skipped(k)
            return
        t0 = time.perf_counter()
        late = self.out.wait_for_acks(t0 + self.waits.timeout)
        warning = self.waits.waited(k, time.perf_counter() - t0, not late, readers)
        if warning:
            self.node.get_logger().error(f'{warning} (not acknowledged on {", ".join(late)})')
            self.node.publish_status()

    @ends_quietly
    def _watchdog(self):
        action = self.protocol.tick(time.perf_counter(), self.core.paused)
        if action == ls.REQUEST:
            self.request()
        elif action == ls.RESEND:
            # best effort: the request or its answer was lost, or is late: send the same
            # tagged sensors again; the controller answers a repeated tag from its cache
            try:
                self.out.resend()
            except Exception:
                if self.context.ok():
                    raise
                return
            self.protocol.resent(time.perf_counter())
        elif action == ls.STOP:
            p = self.protocol
            why = ('timeout_policy stop' if p.timeout_policy == 'stop'
                   else f'{p.in_a_row} timeouts in a row, max_timeouts')
            self.node.get_logger().error(f'no command within {self.cfg.command_timeout} s at '
                                         f'step {self.sim.k}: stopping ({why})')
            self.core.stopped = 'timeout'
            self.node.publish_status()
            self.end_run(1)
        elif action == ls.HOLD:
            self.node.get_logger().warning(f'no command within {self.cfg.command_timeout} s '
                                           f'at step {self.sim.k}: holding the last command')
            self.step()

    def step(self):
        """The command of this step is in (or held): step, and request the next one."""
        self.protocol.stepped()
        if self.advance():
            if self.core.finished:
                self.finish_if_done()
                return
            self.request()


def make_driver(node, core, out, priority=0):
    """The driver of the node's ``mode`` (``priority``: the realtime thread's, see
    :class:`RealtimeDriver`).
    """
    mode = node.cfg.mode
    if mode == 'realtime':
        return RealtimeDriver(node, core, out, priority)
    return (LockstepDriver if mode == 'lockstep' else FreerunDriver)(node, core, out)
