"""Period statistics of the realtime plant (runtime.timing.JitterStats) and of the bench's bare
timer (runtime.timing.timer_stats): missed periods are periods in which no tick ran.
"""

import numpy as np
import pytest

from aeroservo_sim.runtime.timing import JitterStats, StepSchedule, timer_stats


T = 1e-3


def _ticks(stats, stamps):
    for t in stamps:
        stats.tick(t)
    return stats


def _phase_locked(n, late=None, skip=()):
    """Tick times of a timer on absolute deadlines k T: ``late`` {k: seconds late}, and the
    periods in ``skip`` without a tick (as an rcl timer that was overrun).
    """
    late = late or {}
    return np.array([10.0 + k * T + late.get(k, 0.0) for k in range(n) if k not in skip])


@pytest.mark.parametrize('how', ['plant', 'bench'])
def test_a_late_tick_is_jitter_not_a_missed_period(how):
    # tick 50 comes 0.6 periods late and tick 51 on time: every period had its tick
    stamps = _phase_locked(1000, late={50: 0.6 * T, 400: 0.9 * T})
    if how == 'plant':
        s = _ticks(JitterStats(T), stamps).summary()
        missed, late, p_max = s['missed'], s['overruns'], s['jitter_max_us']
    else:
        s = timer_stats(stamps, T)
        missed, late, p_max = round(s['missed_fraction'] * 999), s['late_fraction'] * 999, \
            s['jitter_us']['max']
    assert missed == 0
    assert late == pytest.approx(2)            # two intervals longer than 1.5 periods
    assert p_max == pytest.approx(900, abs=1)  # |1.9 ms - 1 ms|


@pytest.mark.parametrize('how', ['plant', 'bench'])
def test_skipped_periods_are_counted_once_each(how):
    # 3 periods without a tick (two separate overruns); a late tick in between
    stamps = _phase_locked(2000, late={700: 0.7 * T}, skip={100, 101, 1500})
    if how == 'plant':
        assert _ticks(JitterStats(T), stamps).summary()['missed'] == 3
    else:
        assert timer_stats(stamps, T)['missed_fraction'] == pytest.approx(3 / 1999)


def test_the_count_holds_between_ticks_and_after_reset():
    stats = JitterStats(T)
    stamps = _phase_locked(500, skip={200, 201})
    _ticks(stats, stamps[:300])
    assert stats.missed == 2
    stats.reset()
    assert stats.missed == 0 and stats.count == 0
    _ticks(stats, stamps[300:])
    assert stats.missed == 0


def test_percentiles_follow_the_histogram_to_one_microsecond():
    rng = np.random.default_rng(7)
    stamps = 10.0 + np.cumsum(T + rng.normal(0, 40e-6, 5000))
    stats = _ticks(JitterStats(T), stamps)
    jitter = np.abs(np.diff(stamps) - T) * 1e6
    for q, got in zip((50, 99), stats.percentile([50, 99])):
        assert abs(got - np.percentile(jitter, q)) <= 1.0
    assert stats.max_us == pytest.approx(jitter.max())


def test_freeze_heap_puts_the_set_up_beyond_the_collector():
    import gc
    from aeroservo_sim.runtime.timing import freeze_heap
    try:
        freeze_heap()
        frozen = gc.get_freeze_count()
        assert frozen > 10000                     # rclpy, numpy and the rest: all frozen
        assert gc.get_count()[0] < 100            # and the young generation collected
    finally:
        gc.unfreeze()


def test_periodic_skips_the_deadlines_it_overran_instead_of_catching_up():
    import time
    from aeroservo_sim.runtime.timing import periodic
    stats = JitterStats(T)
    stamps, served = [], []
    for now, k in periodic(T, lambda: len(stamps) < 40, index=True):
        stamps.append(now)
        served.append(k)
        stats.tick(now, k)
        if len(stamps) == 20:
            time.sleep(3.5 * T)              # an overrun of three and a half periods
    assert np.all(np.diff(stamps) > 0)
    # the wake-up after the overrun serves a deadline at least three after tick 20's (the
    # sleep alone covers 3.5 periods; on a loaded machine any wake-up may be later still):
    # the two or more deadlines between have no tick. A loop that caught up would serve each
    # of them, one tick per deadline, and count nothing missed. (Wall-clock intervals are not
    # checked: the late wake-up may land just before the next deadline, 0.17 periods seen.)
    gaps = np.diff(served)
    assert np.all(gaps >= 1) and gaps[19] >= 3, served
    assert stats.missed == int(np.sum(gaps - 1)) >= 2


def _schedule(stamps, policy, limit=20, paused=()):
    sched = StepSchedule(T, policy, limit)
    steps = [sched.due(t, running=i not in paused) for i, t in enumerate(stamps)]
    return sched, steps


def test_catch_up_runs_every_step_owed_and_keeps_sim_time_on_the_wall_clock():
    # jitter under half a period moves no step; a wake-up 0.6 periods late runs two steps
    # and the next, on time, none; the two skipped periods are made up by the next wake-up
    stamps = _phase_locked(1000, late={50: 0.6 * T, 300: 0.45 * T}, skip={100, 101})
    sched, steps = _schedule(stamps, 'catch_up')
    assert sum(steps) == 1000 and sched.missed == 0      # one step per period, none lost
    assert steps[50:52] == [2, 0] and steps[100] == 3 and steps[300] == 1
    assert sched.caught_up == 1 + 2
    # after every wake-up, the steps run so far are the periods begun since the first one
    for k, t in enumerate(stamps):
        assert sum(steps[:k + 1]) == round((t - stamps[0]) / T) + 1


def test_skip_is_one_step_per_wake_up_and_counts_as_jitter_stats():
    stamps = _phase_locked(2000, late={700: 0.7 * T}, skip={100, 101, 1500})
    sched, steps = _schedule(stamps, 'skip')
    assert set(steps) == {1} and sched.caught_up == 0
    assert sched.missed == _ticks(JitterStats(T), stamps).missed == 3


def test_catch_up_drops_what_exceeds_its_limit_and_pauses_owe_nothing():
    stamps = _phase_locked(200, skip=set(range(50, 80)))        # a 30-period stall
    sched, steps = _schedule(stamps, 'catch_up', limit=10)
    assert steps[50] == 10 and sched.missed == 30 + 1 - 10
    sched, steps = _schedule(_phase_locked(200), 'catch_up', paused=set(range(20, 60)))
    assert sum(steps) == 160 and sched.missed == 0 and steps[60] == 1
    assert sched.paused == 40 and sched.steps + sched.missed + sched.paused == 200
    with pytest.raises(ValueError, match='overrun policy'):
        StepSchedule(T, 'queue')


def test_with_the_deadline_index_a_late_first_wake_up_moves_no_step():
    # the first wake-up 0.6 periods late: counted from it, every on-time wake-up after would
    # look 0.4 periods early, and jitter of 0.1 period would move steps; with the deadline
    # index of the sleep loop (runtime.timing.periodic) each period gets exactly its step
    stamps = _phase_locked(1000, late={0: 0.6 * T, 200: 0.15 * T, 500: 0.2 * T}, skip={700})
    index = [k for k in range(1000) if k != 700]
    sched = StepSchedule(T, 'catch_up')
    steps = [sched.due(t, True, k) for t, k in zip(stamps, index)]
    assert sum(steps) == 1000 and sched.missed == 0 and sched.caught_up == 1
    assert steps[700] == 2 and steps.count(1) == 998          # 700's step ran with 701's
    by_time = StepSchedule(T, 'catch_up')
    steps = [by_time.due(t) for t in stamps]
    assert by_time.caught_up > 1                                # the anchoring it avoids


def test_periodic_reports_the_deadline_each_wake_up_serves():
    import time
    from aeroservo_sim.runtime.timing import periodic
    got = []
    for now, k in periodic(T, lambda: len(got) < 30, index=True):
        got.append(k)
        if len(got) == 10:
            time.sleep(3.5 * T)
    # (a loaded machine may make any wake-up late: only what holds then is asserted)
    assert all(b - a >= 1 for a, b in zip(got, got[1:]))
    assert got[10] - got[9] >= 3                  # the 3.5-period overrun's deadlines


def test_jitter_stats_by_deadline_index_agree_with_the_schedule_exactly():
    # the last wake-up 0.7 periods late: by time that looks like one missed period (it
    # rounds into the next one), by its deadline index it is none; the plant reports both
    # counts from the same wake-ups, so they must use the same basis
    stamps = _phase_locked(100, late={99: 0.7 * T}, skip={40, 41})
    index = [k for k in range(100) if k not in (40, 41)]
    by_time = _ticks(JitterStats(T), stamps)
    assert by_time.missed == 3
    stats, sched = JitterStats(T), StepSchedule(T, 'skip')
    for t, k in zip(stamps, index):
        stats.tick(t, k)
        sched.due(t, True, k)
        assert stats.missed == sched.missed
    assert stats.missed == 2
