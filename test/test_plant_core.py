"""The plant node's logic without ROS (runtime.plant.PlantCore, runtime.parameters): built from
the declared defaults, stepped, paused, reset, and reporting the status the node publishes.
"""
import numpy as np
import pytest

from aeroservo_sim.inputs.errors import InputError
from aeroservo_sim.runtime.parameters import PLANT, PlantConfig, parse_initial
from aeroservo_sim.runtime.plant import PlantCore
from aeroservo_sim.engine.simulate import simulate
from aeroservo_sim.testing import CONNER


def _config(tmp_path, **values):
    v = {s.name: s.default for s in PLANT}
    v.update(model=CONNER, database=str(tmp_path / 'db.npz'), **values)
    return PlantConfig.from_values(v)


def test_defaults_run_the_models_case_as_simulate_does(tmp_path, conner):
    core = PlantCore(_config(tmp_path, duration=0.5))
    assert core.sim.speed == conner.speed                 # speed 0: the model's
    assert core.sim.x[1] == 0.01                          # initial 'model': alpha = 0.01
    while core.advance():
        pass
    assert core.finished and core.state == 'finished' and core.sim.k == 500
    offline = simulate(conner, conner.speed, 0.5, 1e-3, initial=conner.initial)
    np.testing.assert_array_equal(core.sim.x, offline.x[-1])


def test_pause_single_step_and_reset(tmp_path):
    core = PlantCore(_config(tmp_path, start_paused=True))
    x0 = core.sim.x.copy()
    assert core.state == 'paused'
    ok, message = core.single_step()
    assert ok and message.startswith('step 1,')
    core.pause(False)
    assert core.single_step() == (False, 'pause first: single steps are taken while paused')
    for _ in range(10):
        core.advance()
    core.reset()
    np.testing.assert_array_equal(core.sim.x, x0)
    assert core.sim.k == 0 and not core.command.any()


def test_realtime_schedule_and_stale_commands(tmp_path):
    core = PlantCore(_config(tmp_path, mode='realtime', stale_command_timeout=0.05,
                             safe_command=[0.0]))
    assert core.due(10.0, 0) == 1                          # the first wake-up owes one step
    core.set_command(np.array([0.2]), 10.0)
    assert core.due(10.0005, 1) == 1 and core.command[0] == 0.2
    # a wake-up 3 periods late owes 3 steps (catch_up) and finds the command stale
    assert core.due(10.1, 4) == 3
    assert core.command[0] == 0.0 and core.counters['stale'] == 1
    core.pause(True)
    assert core.due(10.2, 5) == 0                          # nothing owed while paused


def test_speed_change_keeps_the_state_and_refuses_nonsense(tmp_path):
    core = PlantCore(_config(tmp_path))
    for _ in range(5):
        core.advance()
    x = core.sim.x.copy()
    core.set_speed(10.3)
    assert core.sim.speed == 10.3 and np.array_equal(core.sim.x, x)
    with pytest.raises(ValueError, match='airspeed'):
        core.set_speed(0.0)


def test_status_and_info_name_what_the_graph_needs(tmp_path):
    core = PlantCore(_config(tmp_path))
    status = core.status({'resends': 0, 'timeouts': 0, 'duplicates': 0})
    assert {'state', 'sim_time', 'steps', 'speed', 'region', 'jitter_p99_us', 'missed',
            'rejected', 'stale', 'resends', 'timeouts', 'duplicates'} <= set(status)
    info = core.info()
    assert [s['name'] for s in info['sensors']] == ['h', 'alpha', 'beta', 'hinge_moment']
    assert info['speed'] == 17.447 and info['dt'] == 1e-3
    core.stopped = 'timeout'
    assert core.state == 'timeout' and not core.advance()


def test_initial_condition_items(conner):
    assert parse_initial(['model'], conner) == {'alpha': 0.01}
    assert parse_initial(['rest'], conner) == {}
    assert parse_initial(['h=0.01', ' beta_dot = -2 '], conner) == {'h': 0.01, 'beta_dot': -2.0}
    with pytest.raises(InputError, match='plant_node: initial'):
        parse_initial(['alpha'], conner)


@pytest.mark.parametrize('name, value, needle', [
    ('mode', 'warp', r"plant_node: mode: must be one of \[.realtime"),
    ('timeout_policy', 'wait', 'timeout_policy'),
    ('backend', 'gpu', 'backend'),
    ('dt', 1.0, 'dt: must be within'),
])
def test_bad_values_name_the_parameter(tmp_path, name, value, needle):
    with pytest.raises(InputError, match=needle):
        _config(tmp_path, **{name: value})


def test_an_unknown_initial_coordinate_names_the_parameter(tmp_path):
    with pytest.raises(InputError, match='plant_node: initial'):
        PlantCore(_config(tmp_path, initial=['theta=1']))
