"""The gust response in the frequency domain from the tabulated forces (issue 22, item 5):
a reference for the time integration that does not go through the Roger fit.

First the reference is proven where the fit is good: the Conner airfoil (Theodorsen forces
tabulated at 61 reduced frequencies, fitted within 1 %) in a linear region. Then the
strut-braced wing at its 2.5 g trim with the deck's 1-cosine gust (seed Fig. 13, nominal
throughout, so linear): the shipped model's time response against the reference, with the
issue's acceptance (RMS difference at most 10 % of the response's RMS, peaks within 10 %).
"""
import numpy as np
import pytest
from scipy.fft import rfft, rfftfreq

from aeroservo_sim.analysis.frequency import (aero_table, gust_response, gust_transform,
                                              response_difference, signal_histories)
from aeroservo_sim.analysis.trim import trimmed_simulation
from aeroservo_sim.engine.disturbances import OneMinusCosineGust
from aeroservo_sim.engine.simulate import simulate
from aeroservo_sim.model.schema import load_model
from aeroservo_sim.testing import CONNER, SOURCE_ROOT

SBW = f'{SOURCE_ROOT}/config/models/sbw/sbw.yaml'
U_SBW = 198.12             # m/s (650 ft/s), the deck's NLFLTR speed
U_CONNER = 17.447          # m/s, below the nominal flutter speed (23.9 m/s)
DT = 1e-3


def test_gust_transform_is_the_fft_of_the_sampled_gust():
    g = OneMinusCosineGust(2.0, 30.0, 50.0, 0.25)          # 0.6 s long, 0.25 s delay
    n = 2 ** 14
    omega = 2 * np.pi * rfftfreq(n, DT)
    sampled = rfft(g.sample(np.arange(n) * DT)[0]) * DT
    exact = gust_transform(g, omega)
    assert np.max(np.abs(sampled - exact)) < 1e-5 * np.max(np.abs(exact))
    # the removable singularities: the area w0 T / 2 at omega = 0; -w0 T / 4 e^{-i Om t_d}
    # at the gust's own frequency Om = 2 pi U / L
    T, Om = 0.6, 2 * np.pi / 0.6
    assert gust_transform(g, [0.0])[0] == pytest.approx(2.0 * T / 2, rel=1e-12)
    assert gust_transform(g, [Om])[0] == pytest.approx(-2.0 * T / 4 * np.exp(-1j * Om * 0.25),
                                                       rel=1e-9)


# --- the known answer: the Conner airfoil, linear ----------------------------------------

@pytest.fixture(scope='module')
def conner_pair():
    # a freeplay band of 1e-9 rad: both sides have the hinge stiffness and offsets of
    # 4e-9 N m, so the model is linear (the flap_above/flap_below structure) to round-off
    model = load_model(CONNER, parameters={'delta0': 1e-9})
    gust = OneMinusCosineGust(0.1, 20 * 0.254, U_CONNER, 0.1)   # 20 chords, 0.29 s
    ref = gust_response(model, U_CONNER, gust, 4.0, DT, record=16.0)
    sim = simulate(model, U_CONNER, 4.0, DT, disturbances=[gust],
                   x0=np.zeros(2 * model.n + model.n * model.aero.lag_roots.size
                               + model.aero.lag_roots.size))
    return model, sim, ref


def test_conner_reference_setup(conner_pair):
    model, _, ref = conner_pair
    assert aero_table(model)[1].size == 61 and ref.table == 'table'
    assert ref.rigid == []                  # every coordinate has stiffness
    # measured 0.26 % whatever the record (8 ... 64 s): not an undecayed tail but the
    # precursor of the interpolated forces before t = 0, which the periodic record puts at
    # its end (the response is -0.25 % of its peak before the gust arrives too)
    assert ref.wraparound < 5e-3
    # (almost) causal: before the gust arrives at 0.1 s, 0.25 % of the peak (the plunge)
    before = ref.t < 0.09
    assert np.max(np.abs(ref.y[before])) < 5e-3 * np.max(np.abs(ref.y))


@pytest.mark.parametrize('name', ['h', 'alpha', 'beta', 'hinge_moment'])
def test_conner_time_domain_agrees_with_the_frequency_domain(conner_pair, name):
    # measured: RMS 1.3 / 0.3 / 1.1 / 1.1 %, peaks within 2.8 % (the plunge's small rebound)
    # and 1.4 % elsewhere: what a Roger fit within 1 % and a 1 ms step leave
    _, sim, ref = conner_pair
    j = sim.outputs.index(name)
    d = response_difference(sim.y[:, j] - sim.y[0, j], ref.output(name))
    assert d.rms < 0.03, str(d)
    assert d.worst_peak < 0.04, str(d)


# --- the strut-braced wing at 2.5 g -------------------------------------------------------

#: strut and wing axial force [N], the tip's (grid 63) vertical deflection relative to the
#: rigid plunge [m] and its vertical acceleration [m/s^2]
SBW_SIGNALS = {'strut_force': 'forcet1_8001', 'wing_force': 'forcet1_1',
               'tip_deflection': ('gridgt3_63', 'elastic'), 'tip_acceleration': 'gridgt3_63'}


@pytest.fixture(scope='module')
def sbw_pair():
    model = load_model(SBW)
    g = model.gusts[0]
    gust = OneMinusCosineGust(g['amplitude'], g['length'], U_SBW, g['delay'])
    ref = gust_response(model, U_SBW, gust, 10.0, DT, region='nominal')
    sim = trimmed_simulation(model, U_SBW, '2.5g', 10.0, DT, disturbances=[gust])
    assert np.all(sim.region == 0)             # nominal throughout: the linear comparison
    return (model, signal_histories(model, sim, SBW_SIGNALS, ref.rigid),
            signal_histories(model, ref, SBW_SIGNALS, ref.rigid, datum=False), ref)


def test_sbw_reference_setup(sbw_pair):
    model, _, _, ref = sbw_pair
    assert ref.rigid == [0]                    # the free plunge, solved for its rate
    assert ref.wraparound < 0.02               # decayed within the record (21.6 s)


def _dense(model):
    return getattr(model.aero, 'verify_k', None) is not None


@pytest.mark.xfail(not _dense(load_model(SBW)), strict=True, reason=(
    'without a dense verification table the reference interpolates the 12-point table '
    'linearly across k = 0.02 ... 0.5, where the gust column turns by up to 2.7 rad: the '
    'interpolated phase lag spreads the response before the gust (measured before 0.9 s: '
    'tip acceleration 25 % of its peak, wing force 1.9 %, strut force 1.6 %; with an 85-point '
    'DLM table 0.8 % at most), and that reference is 17-45 % RMS off the dense one'))
def test_sbw_reference_is_causal(sbw_pair):
    # the gust front reaches the aerodynamic origin at 1 s; before 0.9 s a sound reference
    # has (almost) nothing (measured with an 85-point DLM table: 0.8 % of the peak at most,
    # the tip acceleration)
    _, _, ref, fr = sbw_pair
    before = fr.t < 0.9
    for name, s in ref.items():
        assert np.max(np.abs(s[before])) < 0.015 * np.max(np.abs(s)), name


@pytest.mark.parametrize('signal', ['strut_force', 'wing_force', 'tip_deflection',
                                    'tip_acceleration'])
def test_sbw_2_5g_gust_time_domain_agrees_with_the_frequency_domain(sbw_pair, signal):
    # the acceptance: RMS difference at most 10 % of the response's RMS, the largest
    # positive and negative excursions within 10 % each. Measured with the gust in 9
    # stations (each fed its delay, the shipped model): strut RMS 1.8 %, wing 1.5 %, tip
    # deflection 2.9 % (peaks within 4.0 %), tip acceleration 1.9 % (within 1.3 %). With one
    # fitted gust column (90 % off at k = 3.8 on the dense grid: its phase turns with the gust
    # travelling over the wing) the forces passed but the tip did not: deflection RMS 14.5 %
    # (min +28.5 %), acceleration RMS 19.4 %
    _, sim, ref, _ = sbw_pair
    d = response_difference(sim[signal], ref[signal])
    assert d.rms <= 0.10, f'{signal}: {d}'
    assert d.worst_peak <= 0.10, f'{signal}: {d}'
