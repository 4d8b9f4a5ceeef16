"""The regime analysis's spectra and misfit (analysis/response.py) against their plain
definitions: numpy.fft's Hann-windowed spectra made anew on every call and np.linalg.norm over
freshly subtracted arrays, as the summary computed them before its plans, windows and buffers
were kept. Equal bit for bit, on a freeplay limit cycle of the Conner airfoil and on
degenerate signals, so that a summary (and every study row) is unchanged by the fast path; the
harmonic fraction to rounding where its band is summed directly (``BAND_SUM``).
"""
import numpy as np
import pytest

from aeroservo_sim.analysis import response
from aeroservo_sim.analysis.response import settled_slice, summarize
from aeroservo_sim.engine.simulate import one_cycle_flap, simulate


def dominant_frequency(signal, dt):
    """The module's own function with numpy.fft's transform and a window made anew."""
    kept = response.rfft, response._hann
    response.rfft, response._hann = np.fft.rfft, np.hanning
    try:
        return response.dominant_frequency(signal, dt)
    finally:
        response.rfft, response._hann = kept


def harmonic_fraction(s, dt, f0):
    s = s - s.mean()
    if f0 <= 0 or not np.any(s):
        return 0.0
    spec = np.abs(np.fft.rfft(s * np.hanning(s.size))) ** 2
    f = np.fft.rfftfreq(s.size, dt)
    band = (f > 0.85 * f0) & (f < 1.15 * f0)
    return float(spec[band].sum() / spec[1:].sum())


def periodic_misfit(s, dt, f0):
    s = s - s.mean()
    norm = np.linalg.norm(s)
    if f0 <= 0 or norm == 0:
        return float('inf')
    best = float('inf')
    for L in response._lags(s.size, dt, f0):
        a, b = s[L:], s[:-L]
        with np.errstate(divide='ignore', invalid='ignore'):
            best = min(best, float(np.linalg.norm(a - b) / np.linalg.norm(b)))
    return best


# The harmonic fraction of a settled part whose length has a large prime factor (3001 samples
# here, 5001 in a 10 s study case) is summed as a direct DFT of the band and Parseval's
# theorem, not from the transform: equal to it to rounding (test_study_summary.py).
BAND_SUM = dict(rel=1e-12, abs=1e-15)


def test_lags_are_the_periods_searched():
    # 1 ... 8 periods (11 Hz at 1 ms: 91, 182, ... samples), +-3 each, while under half the
    # signal (500 samples: five of them); none below one sample (400 Hz: 2.5 -> 2 samples)
    assert list(response._lags(1000, 1e-3, 11.0)) == [
        L for lag in (91, 182, 273, 364, 455) for L in range(lag - 3, lag + 4)]
    assert list(response._lags(1000, 1e-3, 400.0))[:7] == [1, 2, 3, 4, 5, 2, 3]


@pytest.fixture(scope='module')
def lco(conner):
    """A 6 s freeplay limit cycle (1 deg half-width, 0.83 U_F): its coordinates, settled."""
    model = conner.with_parameters(delta0=np.radians(1.0))
    res = simulate(model, 19.8, 6.0, 1e-3,
                   disturbances=[one_cycle_flap(model, 0.35, 3.0)])
    assert summarize(res).regime in ('harmonic_lco', 'periodic_lco')
    return res, res.x[settled_slice(res.t), :model.n]


def _signals(lco):
    res, x = lco
    rng = np.random.default_rng(7)
    late = np.zeros(x.shape[0])
    late[x.shape[0] // 2:] = np.sin(np.arange(x.shape[0] - x.shape[0] // 2) * 0.07)
    return [x[:, 0], x[:, 1], x[:, 2], rng.standard_normal(x.shape[0]), late,
            np.zeros(x.shape[0]), np.full(x.shape[0], 0.3), rng.standard_normal(1001)]


def test_spectra_and_misfit_are_their_definitions(lco):
    dt = 1e-3
    signals = _signals(lco)
    for s in signals:
        f0 = dominant_frequency(s, dt)
        assert response.dominant_frequency(s, dt) == f0
        for f in (f0, 11.0, 0.0):
            assert response._harmonic_fraction(s, dt, f) == pytest.approx(
                harmonic_fraction(s, dt, f), **BAND_SUM)
            assert response._periodic_misfit(s, dt, f) == periodic_misfit(s, dt, f)
    # several signals in one transform: each its own value (and a still one gives 0)
    group = signals[:7]
    f0 = dominant_frequency(signals[2], dt)
    assert response._harmonic_fractions(group, dt, f0) == pytest.approx(
        [harmonic_fraction(s, dt, f0) for s in group], **BAND_SUM)


def test_summary_is_unchanged_by_the_kept_plans(lco):
    # the same summary twice (plans, windows and frequencies kept from the first call), and
    # its harmonic fraction and misfit are the definitions' on the run's settled coordinates
    res, x = lco
    first, second = summarize(res).as_dict(), summarize(res).as_dict()
    assert first == second
    f0 = dominant_frequency(res.v[settled_slice(res.t), 0], res.dt)
    assert first['frequency'] == f0
    assert first['harmonic_fraction'] == pytest.approx(
        min(harmonic_fraction(x[:, i], res.dt, f0) for i in range(x.shape[1])), **BAND_SUM)
    assert first['periodic_misfit'] == periodic_misfit(res.v[settled_slice(res.t), 0],
                                                       res.dt, f0)


def test_moving_coordinates_decided_as_the_exact_spread():
    # which coordinates move, decided from each column's own standard deviation (the summary's
    # RMS), is the decision of numpy's along the first axis: also at the threshold (1e-6 of
    # the largest), beside a large offset, and for a column at rest
    rng = np.random.default_rng(11)
    base = rng.standard_normal((5001, 4))
    exact_spread = np.std(base, axis=0)
    cases = []
    for scale in (1e-6, 1e-6 * (1 + 1e-15), 1e-6 * (1 - 1e-15), 2e-6, 5e-7, 0.0):
        x = base.copy()
        x[:, 3] *= scale * exact_spread[0] / exact_spread[3]
        cases.append(x)
    offset = base.copy()
    offset[:, 2] = 1e6 + 1e-3 * base[:, 2]                 # a static offset, a small motion
    cases.append(offset)
    for x in cases:
        spread = [float(np.std(x[:, i])) for i in range(x.shape[1])]
        assert response._moving(x, spread) == response._moving(x)
    assert response._moving(cases[-2], [0.0] * 4) == response._moving(cases[-2]) == [0, 1, 2]


def test_the_command_log_gives_command_summary_of_its_rows():
    """The plant's log of the command of each step (blocks of 8192 rows, crossed here)
    summarizes as command_summary does on the same rows, and a reset forgets them.
    """
    from aeroservo_sim.analysis.response import CommandLog, command_summary
    rng = np.random.default_rng(3)
    u = np.clip(rng.normal(0, 0.1, (20000, 2)), -0.2, 0.2)
    log = CommandLog(2)
    for k, row in enumerate(u, start=5):
        log.add(k, row)
    assert len(log) == 20000
    first, rows = log.values()
    assert first == 5 and np.array_equal(rows, u)
    want = command_summary((5 + np.arange(20000)) * 1e-3, u, ['a', 'b'], None, 0.2,
                           {'a': 'rad'})
    got = log.summary(1e-3, ['a', 'b'], 0.2, {'a': 'rad'})
    assert got == want and got['a']['time_at_limit'] > 0 and got['b']['unit'] == ''
    log.clear()
    assert len(log) == 0 and log.values()[1].shape == (0, 2)
    # a run that ended before its first step (a law that never answered): no figures
    empty = log.summary(1e-3, ['a', 'b'], 0.2)
    assert empty['a'] == {'rms': None, 'peak': None, 'time_at_limit': 0.0, 'limit': 0.2,
                          'unit': '', 'samples': 0}
