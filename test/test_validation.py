"""The Conner airfoil with flap freeplay: the five motions of Chen & Sulaeman (2003), Fig. 7,
and the measured RMS amplitudes of Conner, Tang, Dowell & Virgin (J. Fluids Struct. 11, 1997).
"""
import numpy as np
import pytest

from aeroservo_sim.analysis.response import summarize
from aeroservo_sim.engine.simulate import one_cycle_flap, simulate
from aeroservo_sim.analysis.sweep import experiment_rms, response_sweep

U_F = 23.9   # m/s, published linear flutter speed without freeplay (seed, sec. V)
BIG = np.radians(20.0)   # one-cycle flap oscillation, rad: large enough to reach the 5 Hz LCO


def run(model, speed, duration=30.0, **kw):
    return summarize(simulate(model, speed, duration, 1e-3, **kw))


@pytest.mark.parametrize('ratio', [0.10, 0.15, 0.17])
def test_damped_decay_below_018_uf(conner, ratio):
    # Seed, sec. V: below U/U_F = 0.18 the motion decays whatever the initial disturbance.
    s = run(conner, ratio * U_F, disturbances=[one_cycle_flap(conner, BIG, 3.0)])
    assert s.regime == 'decay'
    assert max(s.rms.values()) < 1e-6


def test_periodic_lco_just_below_5hz_at_6453(conner):
    # Seed, Fig. 8 (U = 6.453 m/s, U/U_F = 0.27): a periodic, non-harmonic LCO with a
    # frequency slightly below 5 Hz, reached from a large enough initial disturbance.
    s = run(conner, 6.453, disturbances=[one_cycle_flap(conner, BIG, 3.0)])
    assert s.regime == 'periodic_lco'
    assert 4.5 < s.frequency < 5.0
    assert np.degrees(s.rms['beta']) > 1.0


@pytest.mark.parametrize('initial', [{'beta': 0.03}, {'alpha': 0.05}])
def test_small_disturbance_at_6453_decays(conner, initial):
    # Seed, sec. V: the low-speed LCO is sensitive to the initial disturbance; small ones decay.
    s = run(conner, 6.453, initial=initial)
    assert s.regime == 'decay'


@pytest.fixture(scope='module')
def lco_17447(conner):
    return run(conner, 17.447, initial={'alpha': 0.01})


@pytest.mark.parametrize('kw', [
    {'initial': {'beta': 0.05}},
    {'initial': {'h': 0.002}},
    {'disturbances': 'big'},
])
def test_harmonic_lco_near_11hz_at_17447(conner, kw, lco_17447):
    # Seed, Fig. 10 (U = 17.447 m/s, U/U_F = 0.74): a nearly harmonic LCO near 11 Hz,
    # insensitive to the initial disturbance.
    if kw.get('disturbances') == 'big':
        kw = {'disturbances': [one_cycle_flap(conner, BIG, 3.0)]}
    s = run(conner, 17.447, **kw)
    assert s.regime == 'harmonic_lco'
    assert 10.5 < s.frequency < 11.8
    for name in ('h', 'alpha', 'beta'):           # the same limit cycle every time
        assert s.rms[name] == pytest.approx(lco_17447.rms[name], rel=0.02)


def test_chaotic_motion_between_the_two_lcos(conner):
    # Seed, Fig. 9 and sec. V: intermittent chaos in the neighbourhood of U/U_F = 0.5 (Conner's
    # 10.3 m/s case); here it appears slightly earlier, at 0.46.
    s = run(conner, 0.46 * U_F, disturbances=[one_cycle_flap(conner, BIG, 3.0)])
    assert s.regime == 'chaotic'


@pytest.mark.parametrize('ratio', [1.02, 1.1])
def test_divergence_above_flutter_speed(conner, ratio):
    # Seed, sec. V: at U/U_F = 1 divergent flutter. The run stops with a clear status.
    res = simulate(conner, ratio * U_F, 10.0, 1e-3, initial={'alpha': 0.01})
    assert res.status == 'diverged'
    assert summarize(res).regime == 'divergent'
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.y))
    assert res.steps < 10000


@pytest.fixture(scope='module')
def experiment_comparison(conner):
    exp = experiment_rms()
    out = {}
    for dof, scale in (('h', 100.0), ('alpha', 180 / np.pi), ('beta', 180 / np.pi)):
        ratio, rms, _ = exp[dof]
        rows = response_sweep(conner, ratio * U_F, 30.0, 1e-3, one_cycle=BIG, processes=2)
        out[dof] = (ratio, rms, np.array([r['rms'][dof] for r in rows]) * scale)
    return out


def test_rms_against_experiment_harmonic_lco(experiment_comparison):
    # Nearly harmonic LCO range (U/U_F 0.58 ... 0.92): flap and pitch RMS against the wind
    # tunnel (digitized points, a few per cent reading error). Plunge is over-predicted, as
    # the seed reports for both numerical methods.
    for dof, tol in (('beta', 0.20), ('alpha', 0.30)):
        ratio, measured, sim = experiment_comparison[dof]
        sel = ratio > 0.575
        np.testing.assert_allclose(sim[sel], measured[sel], rtol=tol, err_msg=dof)
    ratio, measured, sim = experiment_comparison['h']
    sel = ratio > 0.575
    assert np.all(sim[sel] > measured[sel])
    assert np.all(sim[sel] < 4.0 * measured[sel])


def test_rms_against_experiment_low_speed_lco(experiment_comparison):
    # Low-frequency LCO range (U/U_F 0.26 ... 0.45).
    for dof, tol in (('beta', 0.15), ('alpha', 0.35)):
        ratio, measured, sim = experiment_comparison[dof]
        sel = (ratio > 0.26) & (ratio < 0.45)
        np.testing.assert_allclose(sim[sel], measured[sel], rtol=tol, err_msg=dof)
