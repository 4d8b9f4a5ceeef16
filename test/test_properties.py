"""Property-based tests of the core (hypothesis): what must hold for every system."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from aeroservo_sim.model.database import build_subsystems
from aeroservo_sim.model.discretize import zoh
from aeroservo_sim.model.schema import model_from_dict
from aeroservo_sim.analysis.reference import reference_solution
from aeroservo_sim.aero.rfa import roger_fit
from aeroservo_sim.engine.simulate import simulate
from aeroservo_sim.engine.switched import SwitchedSystem

seeds = st.integers(min_value=0, max_value=2 ** 32 - 1)
FAST = settings(max_examples=25, deadline=None)


def random_structure(rng, n):
    """Random symmetric positive definite M, K and positive definite damping B."""
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    M = Q @ np.diag(rng.uniform(0.5, 2.0, n)) @ Q.T
    R = np.linalg.qr(rng.normal(size=(n, n)))[0]
    K = R @ np.diag(rng.uniform(10.0, 400.0, n)) @ R.T
    P = np.linalg.qr(rng.normal(size=(n, n)))[0]
    B = P @ np.diag(rng.uniform(0.05, 2.0, n)) @ P.T
    return M, B, K


def structure_model(M, B, K, breakpoint=None, scale=0.3):
    n = M.shape[0]
    raw = {'coordinates': [{'name': f'q{i}'} for i in range(n)],
           'structure': {'M': M.tolist(), 'B': B.tolist(), 'K': K.tolist()}}
    if breakpoint is not None:
        soft = K.copy()
        soft[0, 0] *= scale
        raw['nonlinear_parameters'] = [{'name': 'v', 'coefficients': {'q0': 1.0},
                                        'breakpoints': [-breakpoint, breakpoint]}]
        raw['regions'] = [{'name': 'below', 'cell': [0], 'offset_force': {'q0': 0.0}},
                          {'name': 'inside', 'cell': [1], 'K': soft.tolist()},
                          {'name': 'above', 'cell': [2]}]
    return model_from_dict(raw)


@FAST
@given(seed=seeds, n=st.integers(1, 4))
def test_stable_subsystems_stay_stable_after_discretization(seed, n):
    rng = np.random.default_rng(seed)
    M, B, K = random_structure(rng, n)
    sub = build_subsystems(structure_model(M, B, K), 1.0, 1e-3)
    assert np.all(np.linalg.eigvals(sub.A[0]).real < 0)
    assert np.all(np.abs(np.linalg.eigvals(sub.Ad[0])) < 1.0)


@FAST
@given(seed=seeds, n=st.integers(1, 4))
def test_unforced_damped_structure_loses_energy_every_step(seed, n):
    rng = np.random.default_rng(seed)
    M, B, K = random_structure(rng, n)
    model = structure_model(M, B, K)
    x0 = {f'q{i}': float(v) for i, v in enumerate(rng.normal(size=n) * 0.01)}
    res = simulate(model, 1.0, 0.5, 1e-3, initial=x0)
    q, qd = res.x[:, :n], res.x[:, n:]
    energy = 0.5 * np.einsum('ti,ij,tj->t', qd, M, qd) + 0.5 * np.einsum('ti,ij,tj->t', q, K, q)
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])
    assert energy[-1] < energy[0]


@FAST
@given(seed=seeds, n=st.integers(1, 5), dt=st.floats(1e-4, 2e-2))
def test_zoh_step_invariance(seed, n, dt):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) - 2 * np.eye(n)
    B = rng.normal(size=(n, 2))
    c = rng.normal(size=n)
    u = rng.normal(size=2)
    Ad, Bd, cd = zoh(A, B, c, dt)
    x0 = rng.normal(size=n)
    exact = solve_ivp(lambda t, x: A @ x + B @ u + c, (0, dt), x0, method='DOP853',
                      rtol=1e-12, atol=1e-14).y[:, -1]
    np.testing.assert_allclose(Ad @ x0 + Bd @ u + cd, exact, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(Ad, expm(A * dt), rtol=1e-12, atol=1e-14)


@FAST
@given(seed=seeds, rows=st.integers(1, 3), cols=st.integers(1, 3),
       roots=st.lists(st.floats(0.05, 2.0), min_size=1, max_size=4, unique=True))
def test_rfa_reproduces_its_points(seed, rows, cols, roots):
    roots = np.array(sorted(roots))
    if np.min(np.diff(roots), initial=1.0) < 0.02:
        return                                  # nearly equal roots: ill-posed basis
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(3 + roots.size, rows, cols))
    k = np.linspace(0.0, 3.0, 31)
    p = 1j * k
    basis = np.stack([np.ones_like(p), p, p * p] + [p / (p + g) for g in roots], axis=1)
    Q = np.einsum('pt,trc->prc', basis, A)
    fit = roger_fit(k, Q, roots)
    assert np.abs(fit.evaluate(1j * k) - Q).max() <= max(fit.max_error, 1e-8) * (1 + 1e-9)
    assert fit.max_error < 1e-6 * max(1.0, np.abs(Q).max())


@settings(max_examples=15, deadline=None)
@given(seed=seeds, n=st.integers(1, 3), scale=st.floats(0.1, 0.9))
def test_state_is_continuous_across_region_boundaries(seed, n, scale):
    # a piecewise-linear spring (softer inside a band): event switching follows the exact
    # piecewise solution, so the state never jumps at a switch
    rng = np.random.default_rng(seed)
    M, B, K = random_structure(rng, n)
    model = structure_model(M, B, K, breakpoint=0.01, scale=scale)
    sub = build_subsystems(model, 1.0, 2e-3)
    x0 = np.zeros(sub.n_states)
    x0[0] = 0.05
    t = np.arange(0, 0.4 + 1e-12, 0.02)
    ref, events = reference_solution(sub, x0, t)
    eng = SwitchedSystem(sub, 'event')
    x, r, err = x0.copy(), None, 0.0
    for k in range(1, 201):
        x, r = eng.step(x, np.zeros(sub.n_inputs), r)
        if k % 10 == 0:
            err = max(err, np.abs(x - ref[k // 10]).max())
    assert err <= 1e-8 * max(1.0, np.abs(ref).max())


def test_offline_runs_are_bit_identical(conner):
    from aeroservo_sim.engine.disturbances import Turbulence
    for backend in ('numpy', 'compiled'):
        runs = [simulate(conner, 17.447, 1.0, 1e-3, initial={'alpha': 0.01}, backend=backend,
                         disturbances=[Turbulence('dryden', 0.5, 20.0, 17.447, 1e-3, seed=7)])
                for _ in range(2)]
        np.testing.assert_array_equal(runs[0].x, runs[1].x)
        np.testing.assert_array_equal(runs[0].y, runs[1].y)
    other = simulate(conner, 17.447, 1.0, 1e-3, initial={'alpha': 0.01},
                     disturbances=[Turbulence('dryden', 0.5, 20.0, 17.447, 1e-3, seed=8)])
    assert not np.array_equal(other.x, runs[0].x)


@pytest.mark.parametrize('spectrum', ['dryden', 'von_karman'])
def test_turbulence_has_the_requested_intensity(spectrum):
    from aeroservo_sim.engine.disturbances import Turbulence
    turb = Turbulence(spectrum, 1.5, 50.0, 20.0, 1e-3, seed=3)
    w, _, _ = turb.sample(np.arange(400000) * 1e-3)
    assert np.std(w) == pytest.approx(1.5, rel=0.08)     # 400 s, about 160 scale lengths
