"""Strut-braced wing transients (seed sec. VI, Figs 13-14): trim, gust, buckling switch.

Chen & Sulaeman (2003): at 198 m/s, a 1-cosine gust of W_g = 15.24 m/s, 25 chords, 1 s
delay on top of the trim loads; at 2.5 g (alpha 7.155 deg) neither force reaches its buckling
value and the response decays to the trim (Fig. 13); at -1 g (alpha -2.86 deg) the strut
force passes 5.60e5 N at t = 2.2 s and the strut-buckled system, beyond its flutter speed,
diverges (Fig. 14).
"""
import os

import numpy as np
import pytest

from aeroservo_sim.cli import main
from aeroservo_sim.model.database import RuntimeDatabase
from aeroservo_sim.engine.disturbances import OneMinusCosineGust
from aeroservo_sim.analysis.flutter import eigenvalues, growth_rate
from aeroservo_sim.model.schema import load_model
from aeroservo_sim.analysis.trim import free_trim, trim_case, trimmed_simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SBW = os.path.join(ROOT, 'config', 'models', 'sbw', 'sbw.yaml')
U = 198.12       # 650 ft/s


@pytest.fixture(scope='module')
def sbw():
    return load_model(SBW)


@pytest.fixture(scope='module')
def db(sbw):
    return RuntimeDatabase(sbw, 1e-3, speeds=[U])


def _gust(sbw, scale=1.0):
    g = sbw.gusts[0]
    return OneMinusCosineGust(scale * g['amplitude'], g['length'], U, g['delay'])


def _first_switch(r):
    sw = np.nonzero(r.region != r.region[0])[0]
    return r.t[sw[0]] if sw.size else None


@pytest.mark.parametrize('case, alpha_deg', [('2.5g', 7.155), ('-1g', -2.86199)])
def test_computed_trim_against_the_deck(sbw, case, alpha_deg):
    # the deck's MLDTRIM angles and DMI vectors come from ZAERO's trim with ZONA6; here the
    # DLM trim: alpha 6.909 / -2.763 deg (-3.4 %), strut force within 1.2 %, the dominant
    # mode (first bending) within 5.1 %
    c = trim_case(sbw, case)
    t = free_trim(sbw, U, c['load_factor'])
    assert np.degrees(t.alpha) == pytest.approx(alpha_deg, rel=0.05)
    strut = sbw.nonlinear_parameters[1].coefficients
    assert strut @ t.xi == pytest.approx(strut @ c['modal'], rel=0.02)
    assert t.xi[1] == pytest.approx(c['modal'][1], rel=0.06)
    assert sbw.region_names[t.region] == 'nominal'
    # trim is linear in the load factor (alpha(0) = 0: a flat wing)
    t1 = free_trim(sbw, U, 1.0)
    assert t.alpha == pytest.approx(c['load_factor'] * t1.alpha, rel=1e-9)
    # -1 g: the strut is compressed to 94.6 % of its buckling force
    if case == '-1g':
        assert strut @ t.xi / sbw.nonlinear_parameters[1].breakpoints[0] == pytest.approx(
            0.946, abs=0.005)


def test_the_trimmed_state_is_an_equilibrium(sbw, db):
    r = trimmed_simulation(sbw, U, '2.5g', 2.0, database=db)
    dev = np.max(np.abs(r.x[:, :15] - r.x[0, :15]))
    # round-off only (the trim residual integrates in the free plunge: 1.2e-6 in 2 s with the
    # 222 states of the gust's stations, 3e-7 with one fitted gust column's 158; the elastic
    # modes move by 2e-8 at most)
    assert dev < 5e-8 * np.max(np.abs(r.x[0, :15]))
    assert np.max(np.abs(r.x[:, 1:15] - r.x[0, 1:15])) < 1e-9 * np.max(np.abs(r.x[0, :15]))
    acc = [i for i, o in enumerate(sbw.outputs) if o.kind == 'acceleration']
    assert np.max(np.abs(r.y[:, acc])) < 1e-6          # m/s^2: at rest in the trimmed state


def test_fig13_2_5g_stays_nominal_and_decays(sbw, db):
    r = trimmed_simulation(sbw, U, '2.5g', 10.0, disturbances=[_gust(sbw)], database=db)
    assert r.status == 'ok' and np.all(np.isfinite(r.y))
    assert np.all(r.region == 0)                         # nominal throughout
    wing, strut = r.v[:, 0], r.v[:, 1]
    bw, bs = (p.breakpoints[0] for p in sbw.nonlinear_parameters)
    assert wing.max() < bw and strut.max() < bs
    # the gust moves the strut force by ~+-0.5 MN (measured -2.11 ... -0.87 MN about -1.33);
    # after 10 s it is back at the trim within 1 % of that excursion
    excursion = np.ptp(strut)
    assert excursion > 0.5e6
    assert abs(strut[-1] - strut[0]) < 0.01 * excursion
    assert growth_rate(eigenvalues(sbw, U, 0)) < 0


def test_fig14_minus_1g_switches_at_2_2_s_and_grows(sbw, db):
    r = trimmed_simulation(sbw, U, '-1g', 10.0, disturbances=[_gust(sbw)], database=db)
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.y))
    t_sw = _first_switch(r)
    # measured 2.113 s (seed: 2.2 s); 2.236 s with the unverified fit before issue 22
    assert t_sw == pytest.approx(2.2, abs=0.2)
    assert sbw.region_names[r.region[np.searchsorted(r.t, t_sw)]] == 'strut_buckled'
    assert sbw.region_names[r.region[-1]] == 'strut_buckled'
    # the strut-buckled system is unstable at 198 m/s (flutter at 171.1 m/s): growth rate
    # 0.167 1/s at 3.71 Hz, so the oscillation grows (x 3.8 by t = 10 s); the divergence
    # bounds are not reached within 10 s (status 'ok'), see docs/theory/sbw.md
    assert growth_rate(eigenvalues(sbw, U, 1)) == pytest.approx(0.167, rel=0.05)
    wing = r.v[:, 0]
    early = np.ptp(wing[(r.t > 4.0) & (r.t < 5.0)])
    late = np.ptp(wing[(r.t > 9.0) & (r.t < 10.0)])
    assert late > 1.5 * early


@pytest.mark.parametrize('scale', [0.8, 1.2])
def test_switch_time_sensitivity_to_the_gust_amplitude(sbw, db, scale):
    # measured 2.117 s (-20 %) and 2.111 s (+20 %) beside 2.113 s: the crossing comes in the
    # rebound at the end of the gust, whose timing the gust length sets, not its amplitude
    r = trimmed_simulation(sbw, U, '-1g', 3.0, disturbances=[_gust(sbw, scale)], database=db)
    assert _first_switch(r) == pytest.approx(2.113, abs=0.01)


def test_simulate_cli_trim_and_named_gust(capsys):
    code = main(['simulate', '--model', SBW, '--speed', '198.12', '--duration', '3',
                 '--trim=-1g', '--gust', 'dgust33', '--json'])
    import json
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out['first_switch_time'] == pytest.approx(2.113, abs=0.01)
    assert out['final_region'] == 'strut_buckled' and out['final_region_growth_rate'] > 0
    assert main(['simulate', '--model', SBW, '--speed', '198.12', '--duration', '1',
                 '--trim', '3g']) == 2
    assert 'unknown trim case' in capsys.readouterr().err
    assert main(['simulate', '--model', SBW, '--speed', '198.12', '--duration', '1',
                 '--gust', 'nogust']) == 2
