"""Continuous turbulence (``engine.disturbances.Turbulence``): the vectorized forming filter
against its definition, the state-space recursion run step by step, and the properties the
plant and the studies rely on (the same seed gives the same samples however they are asked
for).
"""
import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov
from scipy.signal import tf2ss

from aeroservo_sim.engine.disturbances import Turbulence
from aeroservo_sim.model.discretize import zoh


def recursion(spectrum, intensity, scale_length, speed, dt, seed, count):
    """The definition, one step at a time: ``x_{k+1} = Ad x_k + Bd n_k`` from ``x_0 = 0``,
    ``w = C x + D n``, ``w' = C (A x + B n)``, ``w'' = C A (A x + B n)``, scaled to the RMS
    ``intensity`` (the loop the class ran before it was vectorized).
    """
    T = scale_length / speed
    if spectrum == 'dryden':
        num, den = [np.sqrt(3) * T, 1.0], [T * T, 2 * T, 1.0]
    else:
        num = [0.3398 * T * T, 2.7478 * T, 1.0]
        den = [0.1539 * T ** 3, 1.9754 * T * T, 2.9958 * T, 1.0]
    A, B, C, D = tf2ss(num, den)
    Ad, Bd, _ = zoh(A, B, np.zeros(A.shape[0]), dt)
    P = solve_discrete_lyapunov(Ad, Bd @ Bd.T)
    gain = intensity / np.sqrt(float((C @ P @ C.T).ravel()[0] + (D @ D.T).ravel()[0]))
    B, Bd, C, D = B.ravel(), Bd.ravel(), C.ravel(), float(D.ravel()[0])
    noise = np.random.default_rng(seed).standard_normal(count)
    x = np.zeros(A.shape[0])
    out = np.empty((count, 3))
    for k in range(count):
        n = noise[k]
        xdot = A @ x + B * n
        out[k] = (C @ x + D * n, C @ xdot, C @ (A @ xdot))
        x = Ad @ x + Bd * n
    return out * gain


@pytest.mark.parametrize('spectrum', ['dryden', 'von_karman'])
@pytest.mark.parametrize('scale_length, speed', [(10.0, 9.5), (762.0, 20.0)])
def test_samples_equal_the_step_by_step_recursion(spectrum, scale_length, speed):
    # 762 m at 20 m/s: T = 38 s, the filter's poles 3e-5 from 1 (the worst conditioned case
    # of MIL-HDBK-1797's scale lengths); the Dryden filter's double pole makes Ad defective
    count = 5000
    ref = recursion(spectrum, 0.3, scale_length, speed, 1e-3, 11, count)
    turb = Turbulence(spectrum, 0.3, scale_length, speed, 1e-3, seed=11)
    got = np.stack(turb.sample(np.arange(count) * 1e-3), axis=1)
    for j in range(3):                  # w, w', w'' each to round-off of its own scale
        scale = np.abs(ref[:, j]).max()
        np.testing.assert_allclose(got[:, j], ref[:, j], rtol=0, atol=1e-11 * scale)


def test_a_seed_gives_the_same_samples_however_they_are_asked_for():
    # the plant samples an open-ended run in blocks of 10 000 steps and simulate() the whole
    # run at once: sample k must not depend on how far the cache reaches
    dt = 1e-3
    t = (np.arange(30000) + 0.5) * dt
    whole = Turbulence('von_karman', 0.2, 50.0, 17.447, dt, seed=7).sample(t)
    blocks = Turbulence('von_karman', 0.2, 50.0, 17.447, dt, seed=7)
    parts = [blocks.sample(t[i:i + 10000]) for i in range(0, t.size, 10000)]
    for j in range(3):
        np.testing.assert_array_equal(np.concatenate([p[j] for p in parts]), whole[j])
    again = Turbulence('von_karman', 0.2, 50.0, 17.447, dt, seed=7).sample(t[::-1])
    np.testing.assert_array_equal(again[0][::-1], whole[0])
    other = Turbulence('von_karman', 0.2, 50.0, 17.447, dt, seed=8).sample(t)
    assert not np.array_equal(other[0], whole[0])


def test_the_intensity_only_scales_the_record():
    # the filter design is shared by every record of a Monte Carlo (cached per spectrum,
    # time scale and dt); the intensity is the gain alone
    t = np.arange(20000) * 1e-3
    weak = Turbulence('dryden', 0.1, 10.0, 9.5, 1e-3, seed=3).sample(t)[0]
    strong = Turbulence('dryden', 0.4, 10.0, 9.5, 1e-3, seed=3).sample(t)[0]
    np.testing.assert_allclose(strong, 4 * weak, rtol=1e-14, atol=0)


@pytest.mark.parametrize('duration', [12.0, 0.0], ids=['whole run', 'open-ended'])
def test_the_plant_steps_through_the_samples_simulate_uses(tmp_path, conner, duration):
    # the plant evaluates a scheduled turbulence at its own steps: for a run of known
    # duration the whole history at once, open-ended in blocks of 10 000 steps, re-extending
    # the record as it goes; both must be the offline run's state bit for bit
    from aeroservo_sim.engine.simulate import simulate
    from aeroservo_sim.runtime.parameters import PLANT, PlantConfig
    from aeroservo_sim.runtime.plant import PlantCore
    from aeroservo_sim.testing import CONNER
    spec = {'type': 'turbulence', 'spectrum': 'dryden', 'intensity': 0.3,
            'scale_length': 10.0, 'seed': 5}
    values = {s.name: s.default for s in PLANT}
    values.update(model=CONNER, database=str(tmp_path / 'db.npz'), duration=duration)
    core = PlantCore(PlantConfig.from_values(values))
    core.set_schedule([spec])
    steps = 12000                              # past the first block of an open-ended run
    for _ in range(steps):
        assert core.advance()
    turb = Turbulence('dryden', 0.3, 10.0, core.sim.speed, 1e-3, seed=5)
    offline = simulate(conner, core.sim.speed, steps * 1e-3, 1e-3, initial=conner.initial,
                       disturbances=[turb])
    np.testing.assert_array_equal(core.sim.x, offline.x[-1])
