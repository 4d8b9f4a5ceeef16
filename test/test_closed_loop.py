"""Aeroservoelastic closed loop: actuator, LQG flutter suppression, delays, limits."""
import json
import os

import numpy as np
import pytest

from aeroservo_sim.analysis.response import summarize
from aeroservo_sim.analysis.closedloop import closed_loop_flutter, delay_sweep
from aeroservo_sim.engine.controllers import (LoopImperfections, ScheduledGain, ZeroController,
                                       load_controller)
from aeroservo_sim.inputs.errors import InputError
from aeroservo_sim.analysis.flutter import flutter_point
from aeroservo_sim.model.schema import load_model
from aeroservo_sim.engine.simulate import simulate

from aeroservo_sim.testing import SOURCE_ROOT as ROOT

ACTUATED = os.path.join(ROOT, 'config', 'models', 'conner_actuated.yaml')
LQG = os.path.join(ROOT, 'config', 'controllers', 'flutter_suppression.yaml')
SPEEDS = np.arange(5.0, 45.0, 0.5)


@pytest.fixture(scope='module')
def actuated():
    return load_model(ACTUATED)


@pytest.fixture(scope='module')
def tiny_freeplay():
    # the same airfoil with a negligible freeplay: the linear closed loop in the time domain
    return load_model(ACTUATED, parameters={'delta0': 1e-7})


def lqg(model, dt=1e-3):
    return load_controller(LQG, len(model.outputs), len(model.inputs), dt)


def test_servo_leaves_open_loop_flutter_unchanged(actuated):
    # with the servo held at zero the actuated model is the Conner model: U_F = 23.9 m/s
    # (Chen & Sulaeman 2003, sec. V); our Theodorsen/Roger value is 23.83 m/s
    u, f, _ = flutter_point(actuated, actuated.nominal_region, np.arange(5.0, 40.0, 0.25))
    assert u == pytest.approx(23.83, abs=0.02)
    # the sampled loop with a zero controller gives the same boundary (ZOH maps Re s = 0 to
    # |z| = 1 exactly)
    u0, f0 = closed_loop_flutter(actuated, 1e-3, ZeroController(4, 1), SPEEDS)
    assert u0 == pytest.approx(u, rel=1e-4)
    assert f0 == pytest.approx(f, rel=1e-3)


def test_lqg_raises_the_flutter_speed_by_more_than_20_percent(actuated):
    # issue target: the linear closed-loop flutter speed at least 20 % above 23.9 m/s
    u, f = closed_loop_flutter(actuated, 1e-3, lqg(actuated), SPEEDS)
    assert u >= 1.2 * 23.9
    # stable everywhere below it, from 5 m/s up
    assert u > SPEEDS[0]


def test_inside_the_freeplay_the_servo_has_no_authority(actuated):
    # no hinge stiffness inside the band: the loop cannot move the flap, flutter as open loop
    r = actuated.region_names.index('freeplay')
    u_cl, _ = closed_loop_flutter(actuated, 1e-3, lqg(actuated), SPEEDS, region=r)
    u_ol, _, _ = flutter_point(actuated, r, SPEEDS)
    assert u_cl == pytest.approx(u_ol, rel=1e-3)


def test_delay_sweep_falls(actuated):
    rows = delay_sweep(actuated, 1e-3, lqg(actuated), [0, 2, 4, 6], SPEEDS)
    u = [r['flutter_speed'] for r in rows]
    assert u[0] == pytest.approx(u[1], rel=1e-3)     # designed for a 2-step delay
    assert u[2] < 0.8 * u[1]                         # beyond it the margin collapses
    assert u[3] <= u[2]


def test_time_domain_agrees_with_linear_closed_loop(tiny_freeplay):
    m = tiny_freeplay
    ctrl = lqg(m)
    # 27 m/s: open loop flutters, the closed loop is stable (linear boundary 31.1 m/s)
    ol = simulate(m, 27.0, 5.0, 1e-3, initial={'alpha': 0.01})
    cl = simulate(m, 27.0, 5.0, 1e-3, initial={'alpha': 0.01}, controller=ctrl)
    assert ol.status == 'diverged'
    assert cl.status == 'ok'
    assert np.abs(cl.coordinate('alpha')[-500:]).max() < 1e-3 * 0.01
    # an 8-step delay in the loop (far beyond the design's 2) destabilizes it (linear analysis:
    # a 49 Hz controller-induced instability at every speed)
    late = load_controller(LQG, 4, 1, 1e-3)
    late = LoopImperfections(late.inner, 4, 1, 1e-3, delay_steps=8,
                             command_limit=late.command_limit, rate_limit=late.rate_limit)
    bad = simulate(m, 27.0, 5.0, 1e-3, initial={'alpha': 0.01}, controller=late)
    assert summarize(bad).regime != 'decay'


def test_command_and_rate_limits_hold(tiny_freeplay):
    ctrl = lqg(tiny_freeplay)
    res = simulate(tiny_freeplay, 32.0, 3.0, 1e-3, initial={'alpha': 0.05}, controller=ctrl)
    u = res.u[:-1, 0]
    assert np.abs(u).max() <= ctrl.command_limit * (1 + 1e-12)
    assert np.abs(np.diff(u)).max() <= ctrl.rate_limit * 1e-3 * (1 + 1e-9)


def test_sensor_noise_is_seeded_and_reproducible(tiny_freeplay):
    inner = lqg(tiny_freeplay).inner

    def noisy(seed):
        return LoopImperfections(inner, 4, 1, 1e-3, sensor_noise=1e-4, noise_seed=seed)
    a = simulate(tiny_freeplay, 20.0, 0.5, 1e-3, controller=noisy(1))
    b = simulate(tiny_freeplay, 20.0, 0.5, 1e-3, controller=noisy(1))
    c = simulate(tiny_freeplay, 20.0, 0.5, 1e-3, controller=noisy(2))
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.x, c.x)


def test_scheduled_gain_switches_on_the_measured_parameter():
    g = ScheduledGain([0, 0, 1, -1], [-0.01, 0.01], [[[1, 0, 0, 0]], [[0, 2, 0, 0]],
                                                       [[0, 0, 3, 0]]], 4, 1)
    y = np.array([1.0, 1.0, 0.0, 0.0])
    assert g.step(0, y) == pytest.approx([2.0])              # inside the band
    assert g.step(0, y + [0, 0, 0.5, 0]) == pytest.approx([1.5])   # above
    assert g.step(0, y - [0, 0, 0.5, 0]) == pytest.approx([1.0])   # below
    with pytest.raises(InputError, match='gains'):
        ScheduledGain([0, 0, 1, -1], [0.0], [[[1, 0, 0, 0]]], 4, 1)


def test_controller_file_errors_name_file_and_field(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('type: gain\nG: [[1, 2]]\n')
    with pytest.raises(InputError, match=r'bad.yaml: G: has shape \(1, 2\)'):
        load_controller(str(bad), 4, 1, 1e-3)
    bad.write_text('type: state_space\nAc: [[1]]\nBc: [[1, 1, 1, 1]]\nCc: [[1]]\n')
    with pytest.raises(InputError, match='Dc'):
        load_controller(str(bad), 4, 1, 1e-3)
    bad.write_text('type: gain\nG: [[1, 0, 0, 0]]\ndelay_steps: -1\n')
    with pytest.raises(InputError, match='delay_steps'):
        load_controller(str(bad), 4, 1, 1e-3)
    with pytest.raises(InputError, match='no_such_module'):
        load_controller('no_such_module:Law', 4, 1, 1e-3)


@pytest.mark.process
def test_cli_flutter_and_simulate_accept_the_controller():
    from aeroservo_sim.testing import cli
    p = cli('flutter', '--model', ACTUATED, '--controller', LQG, '--speeds', '5:40:71',
            '--json')
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    nominal = next(r for r in out['regions'] if r['name'] == 'linkage_above')
    assert nominal['flutter_speed'] > 1.2 * 23.9
    p = cli('simulate', '--model', ACTUATED, '--controller', LQG, '--speed', '17.447',
            '--duration', '2', '--json')
    assert p.returncode == 0, p.stderr
    assert set(json.loads(p.stdout)['rms']) == {'h', 'alpha', 'beta', 'delta'}
    p = cli('flutter', '--model', ACTUATED, '--controller', 'user_module_missing:Law')
    assert p.returncode == 2 and 'Traceback' not in p.stderr


def test_sensor_dynamics_linear_form_matches_the_wrapper(tiny_freeplay):
    # the wrapper's time stepping and its linear form are the same discrete system
    inner = lqg(tiny_freeplay).inner
    wrapped = LoopImperfections(inner, 4, 1, 1e-3, sensor_bandwidth=[50.0, 50.0, 80.0, 200.0])
    Ac, Bc, Cc, Dc = wrapped.linear_form()
    rng = np.random.default_rng(0)
    xc = np.zeros(Ac.shape[0])
    wrapped.reset()
    for k in range(200):
        y = rng.normal(size=4) * 1e-3
        u_lin = Cc @ xc + Dc @ y
        xc = Ac @ xc + Bc @ y
        np.testing.assert_allclose(wrapped.step(k * 1e-3, y), u_lin, rtol=1e-9, atol=1e-14)
    # a slow sensor costs closed-loop margin
    u_fast, _ = closed_loop_flutter(tiny_freeplay, 1e-3, lqg(tiny_freeplay), SPEEDS)
    slow = LoopImperfections(inner, 4, 1, 1e-3, sensor_bandwidth=5.0)
    u_slow, _ = closed_loop_flutter(tiny_freeplay, 1e-3, slow, SPEEDS)
    assert u_slow < u_fast
