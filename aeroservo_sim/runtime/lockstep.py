"""The plant's side of the lockstep protocol, as plain logic (no ROS, tested without DDS).

One step of the loop: the plant publishes the sensors of step k (the *request*, tagged
``step=k`` in its layout), the controller answers with the command for step k (tagged k), the
plant steps with it and publishes the sensors of step k + 1. :class:`LockstepProtocol` decides,
from the events the node reports, what the node does next:

``start``
    Both directions are matched: the node sends the first request (unless paused).
``command``
    A command arrived with tag ``tag`` (None: untagged) while the plant is at step ``k``. A
    command tagged with another step is the late answer to a resent request: a
    *duplicate*, counted and ignored. Otherwise it is the answer: the node applies it, and
    steps if it was waiting and is not paused.
``tick`` (the watchdog, every few ms of wall time)
    Before the first answer: discovery completes on the two sides at different moments, so
    the first request can be lost although both sides look matched; it is sent again every
    ``first_retry`` seconds (the controller has answered nothing yet, so nothing is counted
    twice). After that, with ``best_effort`` QoS and a controller that tags its commands, an
    unanswered request is resent after ``resend_timeout`` (the controller answers a repeated
    tag from its cache). After ``command_timeout`` without an answer: ``timeout_policy``
    ``hold`` steps with the last command held, ``stop`` ends the run.
Never waiting for ever
    ``max_timeouts`` timeouts in a row (before the first answer as well: a controller that
    never answers, or raises from its first step) end the run whatever the policy; 0 holds
    for ever, as the user asked.

The node owns the clock (``now`` is wall time in seconds, e.g. ``time.perf_counter()``) and
the I/O; this class owns the decisions and the counters ``resends``, ``timeouts``,
``duplicates``.
"""

__all__ = ['LockstepProtocol', 'ReaderWait', 'NOTHING', 'REQUEST', 'RESEND', 'HOLD', 'STOP',
           'ACCEPT', 'DUPLICATE']

#: Actions of :meth:`LockstepProtocol.tick`.
NOTHING, REQUEST, RESEND, HOLD, STOP = 'nothing', 'request', 'resend', 'hold', 'stop'
#: Verdicts of :meth:`LockstepProtocol.command`.
ACCEPT, DUPLICATE = 'accept', 'duplicate'


class LockstepProtocol:
    """Decisions of the lockstep plant (see the module docstring).

    Parameters
    ----------
    command_timeout : float
        Wall time [s] to wait for an answer before ``timeout_policy`` acts.
    resend_timeout : float
        Wall time [s] after which an unanswered request is resent (``best_effort`` only).
    timeout_policy : {'hold', 'stop'}
    best_effort : bool
        The per-step topics are best effort: requests and answers can be lost, so resends
        are worth making. A reliable run never resends after the first answer (a bag then
        holds exactly one request per step).
    first_retry : float
        Interval [s] of the repeated first request before any answer.
    max_timeouts : int
        Timeouts in a row after which the run ends (:data:`STOP`); 0: never.
    """

    def __init__(self, command_timeout, resend_timeout, timeout_policy='hold',
                 best_effort=False, first_retry=0.2, max_timeouts=0):
        if timeout_policy not in ('hold', 'stop'):
            raise ValueError(f"timeout_policy must be 'hold' or 'stop', got {timeout_policy!r}")
        self.command_timeout = float(command_timeout)
        self.resend_timeout = float(resend_timeout)
        self.timeout_policy = timeout_policy
        self.best_effort = bool(best_effort)
        self.first_retry = float(first_retry)
        self.max_timeouts = int(max_timeouts)
        self.in_a_row = 0           # timeouts since the last answer
        self.started = False        # both directions matched, the first request sent
        self.waiting = False        # a request is out and has no answer yet
        self.answered = False       # the controller has answered at least once
        self.peer_tags = False      # the controller tags its commands: resends are safe
        self.sent = None            # wall time of the last (re)sent request
        self.wait_since = None      # wall time since which the current step waits
        self.resends = self.timeouts = self.duplicates = 0

    def start(self, now, paused=False):
        """Both directions are matched: True if the node should send the first request now."""
        self.started = True
        self.answered = False
        return not paused

    def requested(self, now):
        """The node has just published the request of the current step (a repeated first
        request keeps the time the wait began).
        """
        if not (self.waiting and not self.answered):
            self.wait_since = now
        self.waiting = True
        self.sent = now

    def resent(self, now):
        """The node has just resent the current request."""
        self.sent = now
        self.resends += 1

    def command(self, tag, k):
        """A valid command tagged ``tag`` (None: untagged) arrived at step ``k``:
        :data:`ACCEPT` (apply it) or :data:`DUPLICATE` (ignore it).
        """
        if tag is not None:
            self.peer_tags = True
            if tag != k:
                self.duplicates += 1          # the answer to an earlier (resent) request
                return DUPLICATE
        self.answered = True
        self.in_a_row = 0
        return ACCEPT

    def should_step(self, paused):
        """After an accepted command: step now (the plant was waiting and runs)."""
        return self.waiting and not paused

    def stepped(self):
        """The node has taken the step (with the answer, or with the held command)."""
        self.waiting = False

    def tick(self, now, paused=False):
        """The watchdog: what the node does now (one of the action constants)."""
        if not self.waiting or paused:
            return NOTHING
        if not self.answered:
            if now - self.wait_since >= self.command_timeout:
                self.timeouts += 1                # no answer at all yet: counted, bounded
                self.in_a_row += 1
                self.wait_since = now
                if self.max_timeouts and self.in_a_row >= self.max_timeouts:
                    self.waiting = False
                    return STOP
            return REQUEST if now - self.sent > self.first_retry else NOTHING
        action = NOTHING
        if self.best_effort and self.peer_tags and now - self.sent > self.resend_timeout:
            action = RESEND
        if now - self.wait_since < self.command_timeout:
            return action
        self.timeouts += 1
        self.in_a_row += 1
        if self.timeout_policy == 'stop' or (self.max_timeouts
                                             and self.in_a_row >= self.max_timeouts):
            self.waiting = False
            return STOP
        return HOLD

    def counters(self):
        """``resends``, ``timeouts``, ``duplicates`` (for the plant status)."""
        return {'resends': self.resends, 'timeouts': self.timeouts,
                'duplicates': self.duplicates}


class ReaderWait:
    """When a lockstep plant waits for its recorded readers' acknowledgements.

    The lockstep writers keep the last ``qos.LOCKSTEP_HISTORY`` samples (keep-last: they never
    block); a reliable reader that falls further behind than that loses steps. So, while a
    reader to be waited for is matched (``aeroservo-sim run --record`` waits for its
    ``recorder_node``), the plant waits before the request of every ``window``-th step until
    every reliable reader has acknowledged everything published so far: no writer ever holds
    more than ``window`` unacknowledged steps (plus resends), well within its history, so no
    sample leaves the history before a reader has it.

    A wait is bounded by ``timeout``: a reader that acknowledges nothing for that long (a
    recorder killed or stopped) is given up on: counted, said, and not waited for again in
    this run; the recording may then miss steps (the recorder's metadata count them).

    Parameters
    ----------
    window : int
        Steps between waits (> 0).
    timeout : float
        Wall time [s] a wait lasts at most (> 0).
    who : str
        The node that waits: the plant (its per-step writers) or the controller (its
        commands).
    """

    def __init__(self, window, timeout, who='plant'):
        self.who = who              # the node that waits (in its warning)
        if int(window) < 1 or not float(timeout) > 0:
            raise ValueError(f'reader_ack_window must be >= 1 and reader_ack_timeout > 0, got '
                             f'{window!r} and {timeout!r}')
        self.window, self.timeout = int(window), float(timeout)
        self.last = None            # the step of the last wait (or of the start)
        self.waits = 0              # waits made
        self.wait_s = 0.0           # their total wall time [s]
        self.longest_s = 0.0
        self.timeouts = 0           # waits that ran out
        self.given_up_at = None     # the step from which the plant no longer waits
        self.readers = []           # the awaited readers last seen (node names)

    def due(self, k):
        """True when the request of step ``k`` should first wait for the acknowledgements."""
        if self.given_up_at is not None:
            return False
        if self.last is None or k < self.last:      # the first request, or a reset
            self.last = k
            return False
        return k - self.last >= self.window

    def waited(self, k, seconds, acknowledged, readers=()):
        """Report a wait at step ``k`` that took ``seconds``: ``acknowledged`` false if it ran
        out (then the plant gives up waiting); ``readers``: the awaited readers matched.
        Returns the text of a warning to log, or None.
        """
        self.last = k
        self.waits += 1
        self.wait_s += seconds
        self.longest_s = max(self.longest_s, seconds)
        self.readers = sorted(readers)
        if acknowledged:
            return None
        self.timeouts += 1
        self.given_up_at = k
        return (f'lockstep: the readers {", ".join(self.readers) or "(none named)"} did not '
                f'acknowledge steps up to {k} within {self.timeout:g} s (reader_ack_timeout): '
                f'the {self.who} goes on without waiting for them; the recording may miss '
                'steps')

    def skipped(self, k):
        """Step ``k`` was due but no awaited reader is matched: nothing to wait for."""
        self.last = k

    def counters(self):
        """The plant status's ``reader_waits`` object."""
        return {'waits': self.waits, 'wait_s': round(self.wait_s, 6),
                'longest_s': round(self.longest_s, 6), 'timeouts': self.timeouts,
                'given_up_at': self.given_up_at, 'readers': self.readers,
                'window': self.window}
