"""The regime summary's direct band sum (analysis/response.py, ``_band_fractions``), the study's
fast path for the harmonic test, against the transform it replaces.

A settled part of 5001 samples (the second half of a 10 s study case at 1 ms) has a large prime
factor (3 x 1667), where pocketfft falls back on a Bluestein transform; the harmonic fraction
then sums the band's few bins as a direct DFT and the whole spectrum by Parseval's theorem.
The two agree to rounding: within 1e-12 relative (1e-15 absolute) of numpy.fft's spectrum on
synthetic signals of many lengths and frequencies, and on the shipped freeplay clearance study's
cases every row of the study equals the row of the transform's path (the regime exactly, every
number to 1e-12).
"""
import math
import os

import numpy as np
import pytest

from aeroservo_sim.analysis import response
from aeroservo_sim.testing import SOURCE_ROOT as ROOT
from test_response import harmonic_fraction as fft_fraction   # numpy.fft's Hann spectrum


def test_direct_band_is_used_where_the_transform_is_slow():
    band = np.arange(47, 64)               # 11 Hz +-15 % at 0.2 Hz bins
    assert response._largest_prime_factor(5001) == 1667
    assert response._direct_band(5001, band)
    assert not response._direct_band(5000, band)                 # 2^3 5^4: the FFT
    assert not response._direct_band(5001, np.arange(50, 200))   # 150 bins: the FFT


@pytest.mark.parametrize('size', [5001, 3001, 4999, 2003, 5000, 1001])
def test_band_fraction_is_the_spectrum_s_to_rounding(size):
    rng = np.random.default_rng(size)
    dt = 1e-3
    t = np.arange(size) * dt
    for trial in range(40):
        f = rng.uniform(0.5, 80.0)
        sig = [rng.uniform(0.1, 3) * np.sin(2 * np.pi * f * t + rng.uniform(0, 6))
               + rng.uniform(0, 0.3) * rng.standard_normal(size) + rng.uniform(-1, 1)
               for _ in range(3)]
        if trial % 4 == 0:
            sig[1] = sig[1] + 5.0 * t                          # a drift
        if trial % 5 == 0:
            sig[2] = np.full(size, 0.25)                       # still: 0
        if trial % 7 == 0:
            sig[0] = rng.standard_normal(size)                 # noise
        f0 = response.dominant_frequency(sig[0], dt)
        for f_test in (f0, 11.0, 0.0, 0.3):
            got = response._harmonic_fractions(sig, dt, f_test)
            want = [fft_fraction(s, dt, f_test) for s in sig]
            assert got == pytest.approx(want, rel=1e-12, abs=1e-15)


def test_degenerate_rows_fall_back_on_the_transform():
    # a row whose windowed mean holds most of its energy (a ramp, a step), or a spectrum that
    # the window zeroes: the transform decides (no cancellation in Parseval's difference)
    n = 5001
    ramp = np.linspace(0.0, 1.0, n) ** 3
    assert response._band_fractions(np.ones((1, n)), np.arange(50, 60)) is None
    edge = np.zeros(n)
    edge[0] = 1.0                                             # the window's zero
    assert response._band_fractions((edge * response._hann(n))[None, :],
                                    np.arange(50, 60)) is None
    for s in (ramp, np.r_[np.zeros(n // 2), np.ones(n - n // 2)]):
        assert response._harmonic_fractions([s], 1e-3, 11.0)[0] == pytest.approx(
            fft_fraction(s, 1e-3, 11.0), rel=1e-12)


def _shipped_rows(every):
    from aeroservo_sim.study import runner
    from aeroservo_sim.study.cases import iter_cases
    from aeroservo_sim.study.spec import load_study
    spec = load_study(os.path.join(ROOT, 'config', 'studies', 'freeplay_clearance.yaml'))
    ctx = runner.StudyContext(spec.model, spec.duration, spec.dt, spec.switching,
                              spec.settle_time, list(spec.outputs), spec.seed)
    cases = list(iter_cases(spec))[3::every]
    return runner.run_cases(ctx, cases)


def test_shipped_study_rows_equal_the_transform_s(monkeypatch):
    # the freeplay clearance study (every regime of its map), one case in 15: each row of the
    # direct band sum equals the row of the transform's path, the regime exactly, the numbers
    # to 1e-12 (most of them bit for bit: only the harmonic fraction is summed otherwise)
    fast = _shipped_rows(15)
    monkeypatch.setattr(response, '_direct_band', lambda size, band: False)
    slow = _shipped_rows(15)
    assert len(fast) == len(slow) == 80
    assert len({r['regime'] for r in fast}) >= 3
    differ = 0
    for a, b in zip(fast, slow):
        assert sorted(a) == sorted(b)
        for k, va in a.items():
            vb = b[k]
            if isinstance(va, float) and isinstance(vb, float):
                if math.isnan(vb):
                    assert math.isnan(va), k
                else:
                    assert va == pytest.approx(vb, rel=1e-12, abs=1e-300), (k, a['case_id'])
                    differ += va != vb
            else:
                assert va == vb, (k, a['case_id'])
    assert differ <= len(fast)               # the harmonic fraction alone, where it differs
