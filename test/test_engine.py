"""Discretization, run-time database and the switched time integration."""
import os

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete

from aeroservo_sim.model.database import RuntimeDatabase, build_subsystems
from aeroservo_sim.model.discretize import zoh
from aeroservo_sim.inputs.errors import DatabaseError
from aeroservo_sim.model.schema import load_model, model_from_dict
from aeroservo_sim.analysis.reference import convergence_study, observed_order, reference_solution
from aeroservo_sim.engine.simulate import simulate
from aeroservo_sim.engine.switched import SwitchedSystem
from aeroservo_sim.engine.disturbances import OneMinusCosineGust

from aeroservo_sim.testing import TEST_DATA as DATA


def test_zoh_matches_scipy_cont2discrete():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 5)) - 3 * np.eye(5)
    B = rng.normal(size=(5, 2))
    c = rng.normal(size=5)
    Ad, Bd, cd = zoh(A, B, c, 0.01)
    ref = cont2discrete((A, np.column_stack([B, c]), np.eye(5), np.zeros((5, 3))), 0.01)
    np.testing.assert_allclose(Ad, ref[0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(np.column_stack([Bd, cd]), ref[1], rtol=1e-12, atol=1e-14)


def test_zoh_step_invariance(conner):
    # The discrete system reproduces the continuous step response exactly at the samples.
    sub = build_subsystems(conner, 17.447, 1e-3)
    r = 2
    u = np.zeros(sub.n_inputs)
    u[0] = 0.1                                     # a step in hinge moment
    x = np.zeros(sub.n_states)
    for _ in range(50):
        x = sub.Ad[r] @ x + sub.Bd[r] @ u + sub.cd[r]
    sol = solve_ivp(lambda t, y: sub.A[r] @ y + sub.B[r] @ u + sub.c[r], (0, 0.05),
                    np.zeros(sub.n_states), method='DOP853', rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(x, sol.y[:, -1], rtol=1e-8, atol=1e-12)


def test_database_round_trip_and_mismatch(conner, tmp_path):
    path = str(tmp_path / 'db.npz')
    db = RuntimeDatabase.open(path, conner, 1e-3)
    assert os.path.exists(path)
    again = RuntimeDatabase.load(path, conner, 1e-3, strict=True)
    assert again.build_seconds == 0.0               # nothing recomputed
    assert again.speeds == db.speeds
    for u in db.speeds:
        np.testing.assert_array_equal(again.get(u).Ad, db.get(u).Ad)
    # another dt, or a changed model, is refused in strict mode and rebuilt otherwise
    with pytest.raises(DatabaseError, match='dt'):
        RuntimeDatabase.load(path, conner, 2e-3, strict=True)
    stiffer = conner.with_parameters(K_beta=4.5)
    with pytest.raises(DatabaseError, match='model_hash'):
        RuntimeDatabase.load(path, stiffer, 1e-3, strict=True)
    rebuilt = RuntimeDatabase.load(path, stiffer, 1e-3)
    assert rebuilt.build_seconds > 0
    assert not np.allclose(rebuilt.get(17.447).Ad[2], db.get(17.447).Ad[2])
    # a missing airspeed is built on demand
    assert again.get(12.0).speed == 12.0


def test_database_rejects_garbage(conner, tmp_path):
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'\x00\x01 not a database')
    with pytest.raises(DatabaseError, match='bad.npz'):
        RuntimeDatabase.load(str(bad), conner, 1e-3, strict=True)


def test_state_is_continuous_across_a_switch(conner):
    # Property: switching changes the vector field, never the state. Integrating the event
    # step in two halves (stopping near the crossing) gives the same state as one step.
    sub = build_subsystems(conner, 17.447, 1e-3)
    eng = SwitchedSystem(sub, 'event')
    x = np.zeros(sub.n_states)
    x[2] = np.radians(2.12) - 1e-4                  # just inside the band, moving out
    x[5] = 1.0
    u = np.zeros(sub.n_inputs)
    x1, r1 = eng.step(x, u)
    assert eng.events == 1 and r1 == 2
    ref, _ = reference_solution(sub, x, np.array([0.0, 1e-3]))
    np.testing.assert_allclose(x1, ref[-1], rtol=1e-9, atol=1e-12)


def test_unforced_event_switching_is_exact(conner):
    # Event location on the exact sub-system solution leaves no switching error: the
    # discrete result equals the tight-tolerance solve_ivp reference to its own tolerance.
    sub = build_subsystems(conner, 17.447, 2e-3)
    x0 = np.zeros(sub.n_states)
    x0[2] = 0.05
    t = np.arange(0, 0.5 + 1e-12, 0.01)
    ref, n_events = reference_solution(sub, x0, t)
    assert n_events >= 10
    eng = SwitchedSystem(sub, 'event')
    x, r, err = x0.copy(), None, 0.0
    for k in range(1, 251):
        x, r = eng.step(x, np.zeros(sub.n_inputs), r)
        if k % 5 == 0:
            err = max(err, np.abs(x[:3] - ref[k // 5, :3]).max())
    assert err / np.abs(ref[:, :3]).max() < 1e-9


def test_convergence_event_second_order_step_first_order():
    # A preloaded freeplay makes the hinge moment jump at the band edges. Switching at step
    # boundaries then errs by O(dt) per crossing; locating the crossing leaves only the O(dt^2)
    # error of holding the gust over each step (at its midpoint). Reference: solve_ivp DOP853,
    # rtol 1e-12, with events.
    model = load_model(os.path.join(DATA, 'conner_preload.yaml'))
    dts = [0.002, 0.001, 0.0005, 0.00025]
    gust = OneMinusCosineGust(2.0, 6.35, 17.447, 0.05)
    res = convergence_study(model, 17.447, dts, 0.3, disturbances=[gust])
    assert res['events'] >= 3
    p_step = observed_order(dts, res['step'])
    p_event = observed_order(dts, res['event'])
    assert 0.8 < p_step < 1.4, res
    assert 1.8 < p_event < 2.3, res
    assert all(e < s for e, s in zip(res['event'], res['step']))


def _cubic_spring_model(nodes):
    # 1-DOF oscillator with a hardening spring k (1 + eps x^2) x, as secant stiffness on nodes
    k, eps, m, c = 100.0, 50.0, 1.0, 0.5
    return model_from_dict({
        'coordinates': [{'name': 'x', 'unit': 'm'}],
        'structure': {'M': [[m]], 'B': [[c]], 'K': [[k]]},
        'scheme': 'interpolate',
        'nonlinear_parameters': [{'name': 'x', 'coefficients': {'x': 1},
                                  'breakpoints': list(nodes)}],
        'regions': [{'name': f'n{i}', 'cell': [i], 'K': [[k * (1 + eps * v * v)]]}
                    for i, v in enumerate(nodes)],
    }), (k, eps, m, c)


def test_interpolated_matrices_converge_to_smooth_nonlinearity():
    # Chen & Sulaeman's interpolation through the stored matrices: finer nodes -> the exact
    # response of the smooth nonlinear system.
    x0, T, dt = 0.2, 2.0, 1e-4
    errors = []
    for count in (5, 9, 17):
        model, (k, eps, m, c) = _cubic_spring_model(np.linspace(-0.25, 0.25, count))
        ref = solve_ivp(lambda t, y: [y[1], -(c * y[1] + k * (1 + eps * y[0] ** 2) * y[0]) / m],
                        (0, T), [x0, 0.0], rtol=1e-11, atol=1e-13, dense_output=True)
        res = simulate(model, 1.0, T, dt, initial={'x': x0})
        errors.append(np.abs(res.coordinate('x') - ref.sol(res.t)[0]).max())
    # linear interpolation of the secant stiffness: error ~ (node spacing)^2, so each halving
    # of the spacing should cut the error by about 4
    assert errors[0] > 2.5 * errors[1] > 2.5 * 2.5 * errors[2], errors
    assert errors[2] < 0.06 * x0, errors


def test_static_trim_is_an_equilibrium(conner):
    # a constant hinge moment holds the flap outside the freeplay band: started at the static
    # aeroelastic trim solution, the airfoil stays there (Chen & Sulaeman, sec. III: the trim
    # solution as initial condition)
    from aeroservo_sim.model.statespace import static_trim
    load = np.array([0.0, 0.0, 0.2])              # N m on the flap
    xi, region = static_trim(conner, 5.0, load)
    assert conner.region_names[region] == 'flap_above'
    assert xi[2] > np.radians(2.12)
    res = simulate(conner, 5.0, 1.0, 1e-3, trim_force=load)
    np.testing.assert_allclose(res.x[:, :3], np.tile(xi, (res.x.shape[0], 1)), atol=1e-10)
    # the static solution satisfies (K_r - q A0) xi = F + f0_r
    q = 0.5 * 1.225 * 5.0 ** 2
    reg = conner.regions[region]
    np.testing.assert_allclose((reg.K - q * conner.aero.rfa.A[0]) @ xi,
                               load + reg.offset_force, atol=1e-12)


def test_acceleration_output_is_the_derivative_of_velocity():
    from aeroservo_sim.model.schema import load_model
    m = load_model(os.path.join(os.path.dirname(DATA), '..', 'config', 'models',
                                'conner_freeplay.yaml'))
    raw = dict(m.raw)
    raw['outputs'] = [{'name': 'alpha_rate', 'kind': 'velocity', 'coefficients': {'alpha': 1}},
                      {'name': 'alpha_acc', 'kind': 'acceleration',
                       'coefficients': {'alpha': 1}}]
    model = model_from_dict(raw, m.source, os.path.dirname(m.source))
    res = simulate(model, 17.447, 0.5, 1e-4, initial={'alpha': 0.01})
    rate, acc = res.y[:, 0], res.y[:, 1]
    fd = np.gradient(rate, res.t)
    assert np.abs(fd[5:-5] - acc[5:-5]).max() < 2e-3 * np.abs(acc).max()


def test_reference_with_held_inputs_is_the_discrete_system(conner):
    # inputs held over each step (a one-cycle flap pulse, changing every step) are exact for
    # the zero-order-hold discretization, so the event-switched discrete states and the
    # restarted solve_ivp reference agree to the integrator's tolerance through crossings
    from aeroservo_sim.engine.simulate import input_rows, one_cycle_flap
    db = RuntimeDatabase(conner, 1e-3, speeds=[17.447])
    sub = db.get(17.447)
    flap = [one_cycle_flap(conner, np.radians(8), 3.0)]
    res = simulate(conner, 17.447, 0.6, 1e-3, disturbances=flap, database=db, backend='numpy')
    U = input_rows(conner, flap, sub, 600, 1e-3)
    X, events = reference_solution(sub, res.x[0], res.t, u=U)
    assert events == res.events > 4
    scale = np.abs(res.x[:, :3]).max()
    assert np.abs(X[:, :3] - res.x[:, :3]).max() < 1e-9 * scale


def _mask_products(sub, X, R, W):
    """The outputs as every region's masked rows' products give them (the one definition)."""
    Y = np.empty((len(X), len(sub.outputs)))
    for r in np.unique(R):
        sel = R == r
        Y[sel] = X[sel] @ sub.C[r].T + W[sel] @ sub.D[r].T + sub.y0[r]
    return Y


@pytest.mark.parametrize('outputs', ['shipped', 'acceleration'])
def test_outputs_by_region_are_the_masked_products(conner, outputs):
    # result_from_run's outputs, bit for bit (signs of zeros too) those of the per-region
    # products: the shipped outputs each read one state (no product is formed), an
    # acceleration output reads them all (gathered rows, BLAS); non-finite inputs and a run in
    # one region take the products' path as well
    from aeroservo_sim.engine import kernels
    from aeroservo_sim.engine.simulate import (_outputs_by_region, _single_state_outputs,
                                               input_rows, one_cycle_flap)
    model = conner
    if outputs == 'acceleration':
        raw = dict(conner.raw)
        raw['outputs'] = list(raw['outputs']) + [
            {'name': 'beta_acc', 'kind': 'acceleration', 'coefficients': {'beta': 1}}]
        model = model_from_dict(raw, conner.source, os.path.dirname(conner.source))
    sub = RuntimeDatabase(model, 1e-3, speeds=[]).get(17.447)
    flap = [one_cycle_flap(model, np.radians(8), 3.0)]
    U = input_rows(model, flap, sub, 3000, 1e-3, extra=1)
    W = input_rows(model, flap, sub, 3000, 1e-3, extra=1, where='instant')
    X, R = kernels.run(sub, np.zeros(sub.n_states), U[:3000], 'event', model.limits,
                       model.n)[:2]
    assert len(np.unique(R)) == 3 and np.any(X == 0)
    W = W[:len(X)]
    bad = W.copy()
    bad[7, 0] = np.inf
    one = int(np.argmax(R != R[0]))                      # the rows before the first switch
    with np.errstate(invalid='ignore'):                  # (inf * 0 in the products)
        for x, r, w in ((X, R, W), (X, R, bad), (X[:one], R[:one], W[:one])):
            got, want = _outputs_by_region(sub, x, r, w), _mask_products(sub, x, r, w)
            assert got.shape == want.shape and got.tobytes() == want.tobytes()
        assert np.isnan(_outputs_by_region(sub, X, R, bad)[7]).any()
    assert (_single_state_outputs(sub, np.unique(R)) is None) == (outputs == 'acceleration')


def test_single_state_outputs_compiled_and_numpy_agree(conner, monkeypatch):
    # the outputs that read one state: the compiled pass over the rows and its numpy twin
    # (without numba) give the same bits as the per-region products
    from aeroservo_sim.engine import kernels
    from aeroservo_sim.engine.simulate import _outputs_by_region, input_rows, one_cycle_flap
    sub = RuntimeDatabase(conner, 1e-3, speeds=[]).get(17.447)
    flap = [one_cycle_flap(conner, np.radians(8), 3.0)]
    U = input_rows(conner, flap, sub, 3000, 1e-3, extra=1)
    W = input_rows(conner, flap, sub, 3000, 1e-3, extra=1, where='instant')
    X, R = kernels.run(sub, np.zeros(sub.n_states), U[:3000], 'event', conner.limits,
                       conner.n)[:2]
    X = X.copy()
    X[9] = -0.0                                           # a -0 state comes out +0
    W = W[:len(X)]
    want = _mask_products(sub, X, R, W)
    got = {}
    for compiled in (True, False):
        monkeypatch.setattr(kernels, 'HAVE_NUMBA', compiled and kernels.HAVE_NUMBA)
        got[compiled] = _outputs_by_region(sub, X, R, W)
        assert got[compiled].tobytes() == want.tobytes()


def test_parameters_are_the_product(conner):
    # result_from_run's nonlinear parameters, bit for bit (signs of zeros too) X @ Cv.T: the
    # flap angle of a freeplay reads one state (no product is formed); a parameter of two
    # states, a zero row and a non-finite first state take (or agree with) the product
    from aeroservo_sim.engine import kernels
    from aeroservo_sim.engine.simulate import _parameters_of, input_rows, one_cycle_flap
    sub = RuntimeDatabase(conner, 1e-3, speeds=[]).get(17.447)
    flap = [one_cycle_flap(conner, np.radians(8), 3.0)]
    U = input_rows(conner, flap, sub, 3000, 1e-3, extra=1)
    X = kernels.run(sub, np.zeros(sub.n_states), U[:3000], 'event', conner.limits,
                    conner.n)[0]
    assert np.any(X[:, np.flatnonzero(sub.Cv[0])[0]] == 0) and np.any(X < 0)
    neg = X.copy()
    neg[5] = -0.0                                         # a -0 state: +0, as BLAS sums it
    two = np.vstack([sub.Cv, -2.5 * sub.Cv, np.zeros_like(sub.Cv)])
    mixed = two.copy()
    mixed[1, 0] = 0.75                                    # two states: the product
    bad = X.copy()
    bad[0, 3] = np.nan
    for Cv, x in ((sub.Cv, X), (sub.Cv, neg), (two, X), (mixed, X), (two, bad), (two, X[:0])):
        got, want = _parameters_of(Cv, x), x @ Cv.T
        assert got.shape == want.shape and got.tobytes() == want.tobytes()


def test_pilot_inputs_are_their_formulas():
    # PilotInput.sample evaluates a windowed shape only inside its window: the same values as
    # the formula over every time (np.where), signs of zeros too, for arrays of any shape and
    # scalars, windows cut by the record's ends or outside it
    from aeroservo_sim.engine.disturbances import PilotInput

    def formula(d, t):
        t = np.asarray(t, float)
        tau = t - d.start
        a = d.amplitude
        if d.shape == 'one_cycle':
            on = (tau >= 0) & (tau < 1.0 / d.frequency)
            return np.where(on, a * np.sin(2 * np.pi * d.frequency * tau), 0.0)
        on = (tau >= 0) & (tau < d.duration)
        if d.shape == 'sine':
            return np.where(on, a * np.sin(2 * np.pi * d.frequency * tau), 0.0)
        rate = (d.frequency_end - d.frequency) / d.duration
        return np.where(on, a * np.sin(2 * np.pi * (d.frequency * tau + 0.5 * rate * tau * tau)),
                        0.0)
    t = np.arange(10001) * 1e-3
    times = [t, t + 0.5e-3, t.reshape(73, 137), t[::-1], np.array([]), 0.1234, 2.0, -1.0,
             np.float64(0.05)]
    for shape in ('one_cycle', 'sine', 'chirp'):
        for start, amplitude in ((0.0, 0.35), (0.0137, -1.7), (-0.2, 2.0), (9.9, 1e-3),
                                 (20.0, 1.0)):
            d = PilotInput('u', shape, amplitude, start, duration=0.61, frequency=3.0,
                           frequency_end=11.0)
            for tt in times:
                got, want = d.sample(tt), formula(d, tt)
                assert np.shape(got) == np.shape(want)
                assert np.asarray(got).tobytes() == np.asarray(want).tobytes()


def _straightforward_subsystems(model, speed, dt):
    """build_subsystems as one region at a time gives it: aeroelastic_system, then zoh."""
    from aeroservo_sim.model.statespace import aeroelastic_system
    systems = [aeroelastic_system(model, speed, r) for r in range(len(model.regions))]
    out = {k: np.stack([getattr(s, k) for s in systems]) for k in ('A', 'B', 'c', 'C', 'D',
                                                                   'y0')}
    zs = [zoh(s.A, s.B, s.c, dt) for s in systems]
    out.update({k: np.stack([z[i] for z in zs]) for i, k in enumerate(('Ad', 'Bd', 'cd'))})
    out['Cv'] = systems[-1].Cv
    return out, systems


def test_regions_sharing_an_airspeed_are_the_single_region_systems(conner):
    # build_subsystems computes the terms the regions of an airspeed share once
    # (aeroelastic_systems): the same arrays, bit for bit, as one region at a time; with
    # and without aerodynamics, with the gust columns, for the actuated model too
    from aeroservo_sim.model.statespace import aeroelastic_systems
    actuated = load_model(os.path.join(os.path.dirname(conner.source), 'conner_actuated.yaml'))
    raw = dict(conner.raw)
    raw['aerodynamics'] = {'type': 'none'}
    still = model_from_dict(raw, conner.source, os.path.dirname(conner.source))
    for model in (conner, actuated, still):
        for speed in (3.1, 17.447, 23.83):
            want, systems = _straightforward_subsystems(model, speed, 1e-3)
            sub = build_subsystems(model, speed, 1e-3)
            for key, value in want.items():
                assert getattr(sub, key).tobytes() == value.tobytes(), key
            assert (sub.states, sub.inputs, sub.outputs) == (systems[0].states,
                                                             systems[0].inputs,
                                                             systems[0].outputs)
            for one, shared in zip(systems, aeroelastic_systems(model, speed)):
                for key in ('A', 'B', 'c', 'C', 'D', 'y0', 'Cv'):
                    assert getattr(one, key).tobytes() == getattr(shared, key).tobytes()
                assert (one.region, one.speed, one.states) == (shared.region, shared.speed,
                                                               shared.states)
    with pytest.raises(ValueError, match='airspeed'):
        aeroelastic_systems(conner, 0.0)
