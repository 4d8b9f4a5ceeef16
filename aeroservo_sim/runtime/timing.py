"""Realtime timing without ROS: a loop on absolute deadlines, the steps a realtime plant owes,
and the period statistics it reports.

Used by the plant node's stepping thread and the benchmarks' plain sleep loop; plain Python
(no rclpy), tested without DDS.
"""
import gc
import time

import numpy as np

__all__ = ['periodic', 'StepSchedule', 'JitterStats', 'freeze_heap', 'timer_stats',
           'percentiles_us']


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

    @property
    def paused(self):
        """Periods that passed while not running (paused, or before the activation): they owe
        no step, so every period since the first wake-up is stepped, missed or paused.
        """
        return self.done - self.elapsed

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
        moment; by deadline index: exact).
        """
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
        """Percentile(s) q of the jitter [us] (bin centre; 0 before two ticks)."""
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
        ``ticks``.
        """
        p50, p99 = self.percentile([50, 99])
        return {'jitter_p50_us': p50, 'jitter_p99_us': p99, 'jitter_max_us': self.max_us,
                'missed': self.missed, 'overruns': self.overruns, 'ticks': self.count}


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


def percentiles_us(values_s):
    """p50, p99 and max of durations [s], in microseconds."""
    values = np.asarray(values_s) * 1e6
    return {'p50': float(np.percentile(values, 50)), 'p99': float(np.percentile(values, 99)),
            'max': float(values.max())}


def timer_stats(stamps_s, period):
    """Jitter, missed periods and rate of timer callbacks at times ``stamps_s``.

    Parameters
    ----------
    stamps_s : array_like
        Callback times [s], increasing.
    period : float
        Nominal timer period [s].

    Returns
    -------
    dict
        ``jitter_us`` {p50, p99, max}, ``missed_fraction``, ``late_fraction``, ``rate_hz``,
        ``callbacks``.
    """
    stamps = np.asarray(stamps_s, dtype=float)
    intervals = np.diff(stamps)
    expected = max(1, round((stamps[-1] - stamps[0]) / period))
    missed = max(0, expected - intervals.size)     # periods without a callback
    return {
        'jitter_us': percentiles_us(np.abs(intervals - period)),
        'missed_fraction': float(missed / expected),
        'late_fraction': float(np.mean(intervals > 1.5 * period)),
        'rate_hz': float(intervals.size / (stamps[-1] - stamps[0])),
        'callbacks': int(stamps.size),
    }
