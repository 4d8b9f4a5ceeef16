"""The compiled stepping path (aeroservo_sim.engine.kernels) against the numpy reference."""
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from aeroservo_sim.engine import kernels
from aeroservo_sim.model.database import RuntimeDatabase, SubSystems
from aeroservo_sim.model.discretize import zoh
from aeroservo_sim.engine.simulate import Simulator, input_rows, one_cycle_flap, simulate
from aeroservo_sim.engine.switched import SwitchedSystem

from aeroservo_sim.testing import SOURCE_ROOT as ROOT

DT = 1e-3
SPEEDS = (6.453, 10.3, 17.447)
REL_TOL = 1e-10

needs_numba = pytest.mark.skipif(not kernels.HAVE_NUMBA, reason='numba is not installed')


@pytest.fixture(scope='module')
def db(conner):
    return RuntimeDatabase(conner, DT, speeds=list(SPEEDS) + [25.0])


@pytest.fixture(scope='module')
def flap(conner):
    return [one_cycle_flap(conner, np.radians(20), 3)]


_REF = {}


def reference(conner, db, flap, speed, switching, duration=30.0):
    key = (speed, switching, duration)
    if key not in _REF:
        _REF[key] = simulate(conner, speed, duration, DT, disturbances=flap, database=db,
                             switching=switching, backend='numpy')
    return _REF[key]


def _inputs(ref):
    return ref.u[:ref.steps]            # U[k] held over step k (the last row is output-only)


def _rel(a, b):
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


@needs_numba
@pytest.mark.parametrize('switching', ['event', 'step'])
@pytest.mark.parametrize('speed', SPEEDS)
def test_compiled_matches_reference(conner, db, flap, speed, switching):
    ref = reference(conner, db, flap, speed, switching)
    assert ref.status == 'ok' and ref.steps == 30000
    X, R, status, last, events = kernels.run(db.get(speed), ref.x[0], _inputs(ref), switching,
                                             conner.limits, conner.n, backend='compiled')
    assert status == kernels.STATUS_OK and last == 30000
    assert X.shape == ref.x.shape
    np.testing.assert_array_equal(R, ref.region)          # identical region sequence
    assert events == ref.events
    if switching == 'event':
        assert events > 100                               # the LCO crosses the band often
    assert _rel(X, ref.x) <= REL_TOL
    for j in range(X.shape[1]):                           # every state, on its own scale
        assert np.abs(X[:, j] - ref.x[:, j]).max() <= REL_TOL * max(np.abs(ref.x[:, j]).max(),
                                                                    1e-300)


@needs_numba
@pytest.mark.parametrize('switching', ['event', 'step'])
def test_divergence_stops_at_the_same_step(conner, db, flap, switching):
    ref = simulate(conner, 25.0, 30.0, DT, disturbances=flap, database=db,
                   switching=switching, backend='numpy')
    assert ref.status == 'diverged'
    U = input_rows(conner, flap, db.get(25.0), 30000, DT)
    np.testing.assert_array_equal(U[:ref.steps + 1], ref.u)
    X, R, status, last, events = kernels.run(db.get(25.0), ref.x[0], U, switching,
                                             conner.limits)
    assert kernels.STATUS_NAMES[status] == 'diverged'
    assert last == ref.steps and last * DT == pytest.approx(ref.diverged_at)
    assert X.shape == ref.x.shape
    np.testing.assert_array_equal(R, ref.region)
    assert events == ref.events
    assert _rel(X, ref.x) <= REL_TOL


@needs_numba
def test_compiled_simulate_is_the_numpy_simulate(conner, db, flap):
    ref = reference(conner, db, flap, 17.447, 'event')
    res = simulate(conner, 17.447, 30.0, DT, disturbances=flap, database=db, backend='compiled')
    np.testing.assert_array_equal(res.u, ref.u)           # same input convention
    np.testing.assert_array_equal(res.region, ref.region)
    assert _rel(res.x, ref.x) <= REL_TOL and _rel(res.y, ref.y) <= REL_TOL
    assert (res.status, res.events, res.steps) == (ref.status, ref.events, ref.steps)


def _stepped(sim, U):
    """States, regions and crossings of a Simulator stepped over the rows of U."""
    X, R = [sim.x], [sim.region]
    for u in U:
        if sim.step(u) != 'ok':
            break
        X.append(sim.x)
        R.append(sim.region)
    return np.array(X), np.array(R), sim.events


@needs_numba
def test_compiled_simulator_steps_are_the_kernel_run(conner, db, flap):
    """One compiled step at a time (the ROS plant, a closed loop) is exactly a kernel run,
    and the numpy Simulator's run to round-off with the same regions and crossings.
    """
    U = input_rows(conner, flap, db.get(17.447), 10000, DT)
    ref = reference(conner, db, flap, 17.447, 'event')
    X, R, ev = _stepped(Simulator(db, 17.447, backend='compiled', x0=ref.x[0]), U)
    Xk, Rk, status, last, events = kernels.run(db.get(17.447), ref.x[0], U, 'event',
                                               conner.limits)
    np.testing.assert_array_equal(X, Xk)
    np.testing.assert_array_equal(R, Rk)
    assert ev == events > 50
    Xn, Rn, ev_n = _stepped(Simulator(db, 17.447, backend='numpy', x0=ref.x[0]), U)
    np.testing.assert_array_equal(R, Rn)
    assert ev == ev_n
    assert 0 < _rel(X, Xn) <= REL_TOL               # different arithmetic, same trajectory


@needs_numba
def test_compiled_simulator_across_a_speed_change_and_divergence(conner, db, flap):
    U = input_rows(conner, flap, db.get(17.447), 30000, DT)
    x0 = reference(conner, db, flap, 17.447, 'event').x[0]
    runs = {}
    for backend in ('compiled', 'numpy'):
        sim = Simulator(db, 17.447, backend=backend, x0=x0)
        X1, R1, before = _stepped(sim, U[:2000])
        sim.set_speed(25.0)                          # above the flutter speed: diverges
        X2, R2, events = _stepped(sim, U[2000:])
        assert events > before > 0       # the crossings are counted across the change
        runs[backend] = (X1, R1, X2, R2, events, sim.status, sim.k)
    (X1, R1, X2, R2, ev, status, k), (X1n, R1n, X2n, R2n, evn, status_n, kn) = \
        runs['compiled'], runs['numpy']
    np.testing.assert_array_equal(R1, R1n)
    np.testing.assert_array_equal(R2, R2n)
    assert _rel(X1, X1n) <= REL_TOL
    assert (status, k, ev) == (status_n, kn, evn) and status == 'diverged'
    assert _rel(X2, X2n) <= 1e-8


@pytest.mark.parametrize('backend', ['compiled', 'numpy'])
def test_step_outputs_is_step_then_outputs(conner, db, flap, backend):
    # the plant's one call per step (step and the new outputs) equals the offline loop's two
    # calls bit for bit, through crossings and a divergence; the backends agree to round-off
    if backend == 'compiled' and not kernels.HAVE_NUMBA:
        pytest.skip('numba is not importable')
    U = input_rows(conner, flap, db.get(17.447), 30000, DT)
    x0 = reference(conner, db, flap, 17.447, 'event').x[0]
    one, two, ref = (Simulator(db, 17.447, backend=b, x0=x0) for b in (backend, backend, 'numpy'))
    for k, u in enumerate(U):
        if k == 2000:
            for sim in (one, two, ref):
                sim.set_speed(25.0)                  # above the flutter speed: diverges
        y = one.step_outputs(u)
        if two.step(u) != 'ok':
            assert y is None and one.status == 'diverged' and one.k == two.k
            break
        np.testing.assert_array_equal(y, two.outputs(u))
        np.testing.assert_array_equal(one.x, two.x)
        assert one.region == two.region
        ref.step(u)
        np.testing.assert_allclose(y, ref.outputs(u), rtol=1e-9, atol=1e-12)
    else:
        raise AssertionError('the run at 25 m/s should diverge')
    assert one.events == two.events > 0
    assert one.step_outputs(U[0]) is None                 # and stays stopped


def test_simulator_backend_arguments(db):
    with pytest.raises(ValueError, match='backend'):
        Simulator(db, 17.447, backend='gpu')
    with pytest.raises(ValueError, match='switch'):
        kernels.Stepper(_synthetic(breakpoints=([-0.02, 0.0, 0.03],), scheme='interpolate'))
    if kernels.HAVE_NUMBA:
        step = kernels.Stepper(db.get(17.447))
        for x, u in ((np.zeros(22), np.zeros(3)), (np.zeros(21), np.zeros(4)),
                     (np.zeros((1, 22)), np.zeros(4)), ([0.0] * 22, [0.0] * 5)):
            with pytest.raises(ValueError, match='should be'):
                step.step(x, u, 1)
            with pytest.raises(ValueError, match='should be'):
                step.outputs(x, u, 1)


@pytest.mark.parametrize('speed', [17.447, 25.0])
def test_numpy_backend_equals_reference_exactly(conner, db, flap, speed):
    ref = simulate(conner, speed, 5.0, DT, disturbances=flap, database=db, backend='numpy')
    U = input_rows(conner, flap, db.get(speed), 5000, DT)
    X, R, status, last, events = kernels.run(db.get(speed), ref.x[0], U, 'event',
                                             conner.limits, backend='numpy')
    np.testing.assert_array_equal(X, ref.x)
    np.testing.assert_array_equal(R, ref.region)
    assert (kernels.STATUS_NAMES[status], last, events) == (ref.status, ref.steps, ref.events)


@pytest.mark.process
def test_fallback_without_numba():
    """With numba unimportable the module imports, reports it and runs the Python path."""
    code = r'''
import sys
sys.modules['numba'] = None                      # makes "import numba" raise ImportError
import numpy as np
from aeroservo_sim.engine import kernels
from aeroservo_sim.model.schema import load_model
from aeroservo_sim.model.database import RuntimeDatabase
from aeroservo_sim.engine.simulate import simulate, one_cycle_flap, input_rows
assert not kernels.HAVE_NUMBA
m = load_model(sys.argv[1])
db = RuntimeDatabase(m, 1e-3, speeds=[17.447])
d = [one_cycle_flap(m, np.radians(20), 3)]
ref = simulate(m, 17.447, 2.0, 1e-3, disturbances=d, database=db, backend='numpy')
U = input_rows(m, d, db.get(17.447), 2000, 1e-3)
X, R, status, last, events = kernels.run(db.get(17.447), ref.x[0], U, 'event', m.limits)
assert np.array_equal(X, ref.x) and np.array_equal(R, ref.region), 'differs'
assert events == ref.events > 0 and status == 0 and last == 2000
out = kernels.run_many([db.get(17.447)] * 2, ref.x[0], U, 'event', m.limits)
assert all(np.array_equal(o[0], ref.x) for o in out)
print('FALLBACK-OK')
'''
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run([sys.executable, '-c', code,
                           os.path.join(ROOT, 'config', 'models', 'conner_freeplay.yaml')],
                          capture_output=True, text=True, env=env, timeout=120)
    assert 'FALLBACK-OK' in proc.stdout, proc.stderr[-3000:]


@needs_numba
@pytest.mark.parametrize('backend', [
    'threads', pytest.param('processes', marks=pytest.mark.process), 'serial'])
def test_run_many_equals_run(conner, db, flap, backend):
    speeds = [6.453, 17.447, 25.0, 10.3]
    subs = [db.get(u) for u in speeds]
    lengths = [3000, 3000, 5000, 1500]                   # unequal lengths are allowed
    Us = [input_rows(conner, flap, s, n, DT) for s, n in zip(subs, lengths)]
    x0 = np.zeros(subs[0].n_states)
    many = kernels.run_many(subs, x0, Us, 'event', conner.limits, backend=backend)
    for sub, U, got in zip(subs, Us, many):
        want = kernels.run(sub, x0, U, 'event', conner.limits)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        assert got[2:] == want[2:]
    assert [g[2] for g in many] == [0, 0, 1, 0]


# -- synthetic systems: several nonlinear parameters, the interpolate scheme ---------------
def _synthetic(n=10, breakpoints=([-0.02, 0.03], [-0.01, 0.0, 0.04]), scheme='switch',
               seed=3):
    """A random stable system with piecewise-linear, continuous springs on v_i = x[i].

    ``dx/dt = A0 x + B u + sum_i b_i g_i(x[i])`` with each g_i piecewise linear and continuous
    at its breakpoints (as the freeplay hinge moment is), so the vector field is continuous
    across the boundaries and there is no sliding motion along them, whose event sequence
    would hinge on round-off.
    """
    rng = np.random.default_rng(seed)
    npar = len(breakpoints)
    shape = tuple(len(b) + (1 if scheme == 'switch' else 0) for b in breakpoints)
    nr = int(np.prod(shape))
    nu = 2
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    blocks = np.zeros((n, n))
    for i in range(n // 2):
        w = 2 * np.pi * rng.uniform(3, 30)
        blocks[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[-0.3 * w, w], [-w, -0.3 * w]]
    A0 = Q @ blocks @ Q.T
    B = rng.normal(size=(n, nu)) * 10.0
    springs = []                    # per parameter: slopes and offsets of g_i in each cell
    for i, bp in enumerate(breakpoints):
        cells = len(bp) + 1 if scheme == 'switch' else len(bp)
        slopes = rng.uniform(-20, 0, cells)
        offsets = np.zeros(cells)
        for j in range(1, cells):   # continuity at bp[j - 1]
            offsets[j] = offsets[j - 1] + (slopes[j - 1] - slopes[j]) * bp[j - 1]
        springs.append((slopes, offsets, rng.normal(size=n) * 2.0))
    As, cs = [], []
    for flat in range(nr):
        cell = np.unravel_index(flat, shape)
        A, c = A0.copy(), np.zeros(n)
        for i, (slopes, offsets, b) in enumerate(springs):
            A[:, i] += b * slopes[cell[i]]
            c += b * offsets[cell[i]]
        As.append(A)
        cs.append(c)
    parts = [zoh(A, B, c, DT) for A, c in zip(As, cs)]
    Cv = np.zeros((npar, n))
    for i in range(npar):
        Cv[i, i] = 1.0
    return SubSystems(
        speed=1.0, dt=DT, scheme=scheme, breakpoints=[np.array(b) for b in breakpoints],
        grid_shape=shape, A=np.stack(As), B=np.stack([B] * nr), c=np.stack(cs),
        Ad=np.stack([p[0] for p in parts]), Bd=np.stack([p[1] for p in parts]),
        cd=np.stack([p[2] for p in parts]), C=np.stack([np.eye(n)] * nr),
        D=np.zeros((nr, n, nu)), y0=np.zeros((nr, n)), Cv=Cv,
        states=[f'x{i}' for i in range(n)], inputs=['u0', 'u1'],
        outputs=[f'x{i}' for i in range(n)], regions=[f'r{i}' for i in range(nr)])


def _reference_loop(sub, x0, U, switching):
    eng = SwitchedSystem(sub, switching)
    X = np.empty((len(U) + 1, sub.n_states))
    R = np.empty(len(U) + 1, dtype=np.int64)
    x, r = x0.copy(), eng.region_of(x0)
    X[0], R[0] = x, r
    for k in range(len(U)):
        x, r = eng.step(x, U[k], r)
        X[k + 1], R[k + 1] = x, r
    return X, R, eng.events


@needs_numba
@pytest.mark.parametrize('switching', ['event', 'step'])
def test_two_parameter_grid_matches_reference(switching):
    sub = _synthetic()
    rng = np.random.default_rng(0)
    U = np.repeat(rng.normal(size=(40, 2)) * 0.2, 50, axis=0)      # 2000 steps
    x0 = np.zeros(sub.n_states)
    X_ref, R_ref, ev_ref = _reference_loop(sub, x0, U, switching)
    X, R, status, last, events = kernels.run(sub, x0, U, switching)
    assert status == 0 and last == len(U)
    np.testing.assert_array_equal(R, R_ref)
    assert len(np.unique(R)) >= 4                     # it really visits several cells
    assert events == ev_ref
    assert _rel(X, X_ref) <= REL_TOL


def test_interpolate_scheme_uses_the_reference():
    sub = _synthetic(breakpoints=([-0.02, 0.0, 0.03],), scheme='interpolate')
    U = np.full((300, 2), 0.1)
    X_ref, R_ref, _ = _reference_loop(sub, np.zeros(sub.n_states), U, 'event')
    X, R, status, last, _ = kernels.run(sub, np.zeros(sub.n_states), U)
    np.testing.assert_array_equal(X, X_ref)
    np.testing.assert_array_equal(R, R_ref)


def test_constants_equal_the_reference():
    from aeroservo_sim.engine import switched
    from aeroservo_sim.model import regions
    assert kernels._BIG == regions.DIVERGENCE_BOUND
    assert kernels._MAX_EVENTS == switched._MAX_EVENTS_PER_STEP
    assert kernels._TAYLOR_TOL == switched._TAYLOR_TOL
    assert kernels._TAYLOR_MAX == switched._TAYLOR_MAX


def test_bad_arguments(db):
    sub = db.get(17.447)
    with pytest.raises(ValueError):
        kernels.run(sub, np.zeros(22), np.zeros((5, 4)), switching='late')
    with pytest.raises(ValueError):
        kernels.run(sub, np.zeros(21), np.zeros((5, 4)))
    with pytest.raises(ValueError):
        kernels.run(sub, np.zeros(22), np.zeros((5, 3)))
    with pytest.raises(ValueError):
        kernels.run_many([sub], np.zeros(22), np.zeros((5, 4)), backend='gpu')


# -- the jitted twins against the one definition (aeroservo_sim.model.regions) --
_finite = st.floats(-1e13, 1e13, allow_nan=False)
_value = st.one_of(_finite, st.just(np.nan), st.just(np.inf), st.just(-np.inf),
                   st.sampled_from([-0.05, -0.02, 0.0, 0.03, 0.1, 1e12, -1e12]))


@given(st.lists(_value, min_size=6, max_size=6),
       st.lists(st.floats(0.01, 1e13), min_size=0, max_size=3))
@settings(max_examples=400, deadline=None)
def test_jitted_divergence_test_is_regions_diverged(x, limits):
    from aeroservo_sim.model.regions import diverged
    x = np.array(x)
    lim = np.array(limits) if limits else np.zeros(1)
    assert kernels._diverged(x, x.size, lim, len(limits)) == diverged(x, np.array(limits))


@given(st.lists(_value, min_size=2, max_size=2))
@settings(max_examples=400, deadline=None)
def test_jitted_region_lookup_is_the_region_grid(v):
    # two parameters, breakpoints [-0.02, 0.0, 0.03] and [0.1]: a value on a breakpoint
    # belongs to the cell above, NaN to the last cell
    from aeroservo_sim.model.regions import RegionGrid
    sub = _synthetic(breakpoints=([-0.02, 0.0, 0.03], [0.1]))
    p = kernels.pack(sub)
    grid = RegionGrid.of(sub)
    x = np.zeros(sub.n_states)
    x[0], x[1] = v       # _synthetic's Cv rows pick states 0 and 1 (the kernel's sparse rows
    want = grid.index(v)  # give exactly v; a dense Cv @ x would turn 0 * inf into NaN)
    got = kernels._cell(p.bp, p.nbp, p.shape, p.npar, p.cvi, p.cvv, p.cvn, x)
    assert got == want
