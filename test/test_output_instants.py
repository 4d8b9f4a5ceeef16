"""Outputs at consistent instants (issue 22, item 6): an acceleration output is the derivative
of the velocity output of the same point.

Both come from the same state, ``y_v = w . xi'`` and ``y_a = w . xi'' = C_a x + D_a u``; a step
holds the disturbances' midpoint values ``u(t_k + dt/2)`` (O(dt^2), see
:mod:`aeroservo_sim.engine.simulate`), and the outputs of x[k] see them at ``t_k``. The
central difference of the velocity output, ``(y_v[k+1] - y_v[k-1]) / (2 dt)``, then equals
the acceleration output to O(dt^2). With the step's midpoint inputs in the outputs (the
convention before) the difference was ``D_a u' dt / 2``, first order: at dt = 1 ms, 13 % of the
strut-braced wing's tip acceleration peak in its 2.5 g gust (the gust angle's direct force,
89.7 m/s^2 per m/s), 0.45 % of the Conner airfoil's pitch acceleration peak in a 5 m gust.
Each test also checks that the old convention fails its tolerance, so that it can fail.
"""
import os

import numpy as np
import pytest

from aeroservo_sim.analysis.trim import trimmed_simulation
from aeroservo_sim.engine.disturbances import OneMinusCosineGust
from aeroservo_sim.engine.simulate import input_rows, simulate
from aeroservo_sim.model.database import RuntimeDatabase
from aeroservo_sim.model.schema import load_model
from aeroservo_sim.model.system import Output
from aeroservo_sim.testing import CONNER, SOURCE_ROOT

SBW = os.path.join(SOURCE_ROOT, 'config', 'models', 'sbw', 'sbw.yaml')
DT = 1e-3


def _with_rate_and_acceleration(model, points):
    """``model`` with a velocity and an acceleration output of each point (name -> w)."""
    for name, w in points.items():
        w = np.asarray(w, float)
        model.outputs = list(model.outputs) + [Output(f'{name}_rate', 'm/s', 'velocity', w),
                                               Output(f'{name}_acc', 'm/s^2', 'acceleration', w)]
    return model


def _errors(result, db, disturbances, name, window):
    """Max |acceleration - d(velocity)/dt| over ``window`` (steps whose central difference
    spans no region switch), relative to the acceleration's peak: with the outputs' inputs
    at the instant of x (now), and with the step's midpoint inputs (the old convention).
    """
    i = result.outputs.index(f'{name}_acc')
    a = result.y[:, i]
    v = result.y[:, result.outputs.index(f'{name}_rate')]
    sub = db.get(result.speed)
    W = input_rows(db.model, disturbances, sub, len(result.t) - 1, result.dt, extra=1,
                   where='instant')
    # the old convention from the same run: D u with the step's (midpoint) inputs instead
    a_old = a + np.einsum('kj,kj->k', result.u - W, sub.D[result.region, i])
    dv = (v[2:] - v[:-2]) / (2 * result.dt)
    t = result.t[1:-1]
    r = result.region
    ok = (r[:-2] == r[1:-1]) & (r[1:-1] == r[2:]) & (t >= window[0]) & (t <= window[1])
    assert ok.sum() >= 50
    peak = np.abs(a - a[0]).max()
    return (np.abs(a[1:-1] - dv)[ok].max() / peak, np.abs(a_old[1:-1] - dv)[ok].max() / peak)


@pytest.fixture(scope='module')
def conner():
    m = load_model(CONNER)
    return _with_rate_and_acceleration(m, {'alpha': [0, 1, 0], 'beta': [0, 0, 1]})


# a 1 m/s, 5 m gust at 17.447 m/s from rest, in the freeplay band until the first switch at
# 0.272 s; compared from two steps after the gust starts (its w'' jumps there: a central
# difference across a jump is no derivative) to 0.2 s
CONNER_GUST = (1.0, 5.0, 0.1)
CONNER_WINDOW = (0.1 + 2e-3, 0.2)


def test_conner_acceleration_is_the_derivative_of_the_rate(conner):
    db = RuntimeDatabase(conner, DT, speeds=[conner.speed])
    gust = [OneMinusCosineGust(*CONNER_GUST[:2], conner.speed, CONNER_GUST[2])]
    r = simulate(conner, conner.speed, 0.45, DT, initial={}, disturbances=gust, database=db)
    for name in ('alpha', 'beta'):
        now, old = _errors(r, db, gust, name, CONNER_WINDOW)
        # measured: alpha 0.027 % of the peak (old 2.9 %), beta 0.009 % (old 0.87 %)
        assert now < 1e-3, name
        assert old > 1e-3, name                      # the old convention fails this test


def test_conner_acceleration_converges_at_second_order(conner):
    # dt / 4 divides the difference by 16 now (4 with the old convention's O(dt))
    gust = [OneMinusCosineGust(*CONNER_GUST[:2], conner.speed, CONNER_GUST[2])]
    err = {}
    for dt in (1e-3, 2.5e-4):
        db = RuntimeDatabase(conner, dt, speeds=[conner.speed])
        r = simulate(conner, conner.speed, 0.45, dt, initial={}, disturbances=gust, database=db)
        err[dt] = _errors(r, db, gust, 'alpha', CONNER_WINDOW)
    assert err[1e-3][0] / err[2.5e-4][0] > 10.0      # measured 16
    assert err[1e-3][1] / err[2.5e-4][1] < 5.0       # measured 4.0


def test_sbw_tip_acceleration_in_the_gust_is_the_derivative_of_the_rate():
    # the seed's Fig. 13 case: 2.5 g trim, the 25-chord 1-cosine gust at 198.12 m/s; the
    # wing tip (gridgt3_63) and mid-span (gridgt3_43) accelerometers
    m = load_model(SBW)
    points = {o.name: o.coefficients for o in m.outputs if o.kind == 'acceleration'}
    _with_rate_and_acceleration(m, points)
    g = m.gusts[0]
    gust = [OneMinusCosineGust(g['amplitude'], g['length'], m.speed, g['delay'])]
    db = RuntimeDatabase(m, DT, speeds=[m.speed])
    r = trimmed_simulation(m, m.speed, '2.5g', 2.5, disturbances=gust, database=db)
    assert r.status == 'ok' and np.all(r.region == 0)
    for name in points:
        now, old = _errors(r, db, gust, name, (0.0, 2.5))
        # measured: tip 0.24 % (old 13 %), mid-span 0.01 % (old 2.8 %)
        assert now < 0.01, name
        assert old > 0.02, name                      # the old convention fails this test
    # and the model's own outputs are these (the added ones are copies)
    for name in points:
        np.testing.assert_array_equal(r.y[:, r.outputs.index(name)],
                                      r.y[:, r.outputs.index(f'{name}_acc')])


def test_the_plant_core_sees_the_same_instants(tmp_path, conner):
    # a lockstep plant with a scheduled gust publishes the offline run's outputs bit for bit
    from aeroservo_sim.runtime.parameters import PLANT, PlantConfig
    from aeroservo_sim.runtime.plant import PlantCore
    import yaml
    raw = yaml.safe_load(open(CONNER))
    raw['outputs'] += [{'name': 'alpha_acc', 'unit': 'rad/s^2', 'kind': 'acceleration',
                        'coefficients': {'alpha': 1}}]
    path = tmp_path / 'conner_acc.yaml'
    path.write_text(yaml.safe_dump(raw))
    values = {s.name: s.default for s in PLANT}
    values.update(model=str(path), database=str(tmp_path / 'db.npz'), duration=0.3,
                  backend='numpy')
    core = PlantCore(PlantConfig.from_values(values))
    spec = {'type': 'gust', 'amplitude': 1.0, 'length': 5.0, 'delay': 0.1}
    core.set_schedule([spec])
    y = [core.outputs()]
    while core.advance():
        y.append(core.outputs())
    m = load_model(str(path))
    offline = simulate(m, core.sim.speed, 0.3, DT, initial=m.initial, backend='numpy',
                       disturbances=[OneMinusCosineGust(1.0, 5.0, core.sim.speed, 0.1)])
    np.testing.assert_array_equal(np.array(y), offline.y)
    i = offline.outputs.index('alpha_acc')
    assert np.abs(np.diff(offline.y[:, i])).max() > 0     # the gust does move it


def test_sbw_switch_jumps_the_tip_acceleration_by_the_stiffness_change():
    # the seed's switch (Fig. 14, -1 g): the state is continuous, the stiffness changes at
    # once, so the restoring force jumps by (K_nominal - K_strut_buckled) xi and the tip
    # acceleration with it: measured -49.6 g over the step of the switch at 2.113 s (0.3 g
    # before), -50.5 g predicted at the state after it; the buckled system then rings, mostly
    # in mode14 (-157 g of the jump, partly cancelled by mode8's +96 g), up to 180 g in 0.1 s
    from aeroservo_sim.model.statespace import aeroelastic_system
    m = load_model(SBW)
    g = m.gusts[0]
    gust = [OneMinusCosineGust(g['amplitude'], g['length'], m.speed, g['delay'])]
    r = trimmed_simulation(m, m.speed, '-1g', 2.2, disturbances=gust)
    sw = np.nonzero(r.region != r.region[0])[0][0]
    assert r.regions[r.region[sw]] == 'strut_buckled' and 2.0 < r.t[sw] < 2.3
    i = r.outputs.index('gridgt3_63')
    n = m.n
    acc_n, acc_b = (aeroelastic_system(m, m.speed, k).A[n:2 * n, :n] for k in (0, 1))
    predicted = m.outputs[i].coefficients @ ((acc_b - acc_n) @ r.x[sw, :n])
    jump = r.y[sw, i] - r.y[sw - 1, i]
    smooth = np.abs(np.diff(r.y[sw - 50:sw, i])).max()   # a step's change before the switch
    assert abs(predicted) > 1000 * smooth
    assert jump == pytest.approx(predicted, rel=0.05)
    assert abs(predicted) / 9.80665 == pytest.approx(50.5, rel=0.05)
