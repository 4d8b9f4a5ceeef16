"""Run-time changes at sim times (engine.schedule) without ROS: the entries and their steps,
the offline run with a schedule, and the plant core applying the same schedule at the same
steps, bit for bit (the lockstep loop's arithmetic); laws that look their channels up by name.
"""
import json
import os

import numpy as np
import pytest

from aeroservo_sim.cli import main
from aeroservo_sim.engine.controllers import Channels, GainController, load_controller
from aeroservo_sim.engine.schedule import (RAMP_INTERVAL, RunSchedule, load_schedule_file,
                                           parse_at, parse_entry, parse_ramp)
from aeroservo_sim.engine.simulate import simulate
from aeroservo_sim.inputs.errors import InputError
from aeroservo_sim.runtime.parameters import PLANT, PlantConfig
from aeroservo_sim.runtime.plant import PlantCore
from aeroservo_sim.testing import CONNER, GAIN, SOURCE_ROOT

DT = 1e-3
EXAMPLE = os.path.join(SOURCE_ROOT, 'examples', 'pitch_feedback.yaml')


def test_entries_read_back_exactly():
    for text in ('5:speed=20', '3.25:pause', '2:4:speed=10:20.5', '0.1:speed=17.447'):
        assert parse_entry(text).text == text
    e = parse_at('0.1:speed=0.1234567890123')
    assert parse_entry(e.text) == e                      # no digit lost on the way to a node
    assert parse_ramp('2:4:speed=10:20').as_dict() == {'ramp': [2.0, 4.0], 'speed': [10, 20]}
    assert parse_at('3:pause').as_dict() == {'at': 3.0, 'pause': True}


@pytest.mark.parametrize('text, needle', [
    ('5:sped=20', "cannot schedule 'sped'"),
    ('-1:speed=20', '>= 0'),
    ('nan:speed=20', '>= 0'),
    ('5:speed=-3', 'speed must be > 0'),
    ('5:speed=1e9', 'at most 1000'),
    ('5:speed', 'T:NAME=VALUE'),
    ('4:2:speed=10:20', 'ends after it starts'),
    ('2:4:speed=10', 'T0:T1:NAME=FROM:TO'),
])
def test_bad_entries_say_what_is_wrong(text, needle):
    with pytest.raises(InputError, match=needle):
        parse_entry(text)


def test_times_go_to_the_nearest_step():
    s = RunSchedule([parse_at('0.0014:speed=20'), parse_at('0.0026:pause')], DT)
    assert [c.name for c in s.at(1)] == ['speed'] and s.at(1)[0].value == 20.0
    assert [c.name for c in s.at(3)] == ['pause']
    assert not s.at(0) and not s.at(2)


def test_a_ramp_is_a_staircase_ending_on_its_end_value():
    s = RunSchedule([parse_ramp('2:3:speed=10:20')], DT)
    levels = [(k, c.value) for k in range(1900, 3100) for c in s.at(k)]
    steps, values = zip(*levels)
    assert steps[0] == 2000 and steps[-1] == 3000
    assert np.allclose(np.diff(steps), RAMP_INTERVAL / DT)
    assert values[0] == 10.0 and values[-1] == 20.0
    assert np.all(np.diff(values) > 0)


@pytest.mark.parametrize('texts', [['2:4:speed=10:20', '3:speed=5'],
                                   ['2:4:speed=10:20', '3:5:speed=5:6'],
                                   ['3:speed=5', '3.0001:speed=6']])
def test_overlapping_changes_are_refused(texts):
    with pytest.raises(InputError, match='while'):
        RunSchedule([parse_entry(t) for t in texts], DT)


def test_a_ramp_may_start_where_a_step_ends_and_pauses_overlap_anything():
    RunSchedule([parse_entry(t) for t in ('2:speed=10', '2.5:3:speed=10:20', '2.7:pause')], DT)


def test_schedule_file(tmp_path):
    path = tmp_path / 's.yaml'
    path.write_text('description: a gust of airspeed\nchanges:\n  - 1:speed=20\n'
                    '  - 2:3:speed=20:10\n  - 2.5:pause\n')
    entries = load_schedule_file(str(path))
    assert [e.text for e in entries] == ['1:speed=20', '2:3:speed=20:10', '2.5:pause']
    assert RunSchedule.from_text(str(path), DT).texts() == [e.text for e in entries]
    path.write_text('changes:\n  - 1:speed=20\n  - 2:velocity=3\n')
    with pytest.raises(InputError, match=r'changes\[1\].*velocity'):
        load_schedule_file(str(path))
    path.write_text('change: []\n')
    with pytest.raises(InputError, match="'changes'"):
        load_schedule_file(str(path))


def _config(tmp_path, **values):
    v = {s.name: s.default for s in PLANT}
    v.update(model=CONNER, database=str(tmp_path / 'db.npz'), **values)
    return PlantConfig.from_values(v)


SCHEDULE = '0.3:speed=20 0.5:0.7:speed=20:12 0.8:pause'


def test_offline_schedule_changes_the_run(conner):
    s = RunSchedule.from_text(SCHEDULE, DT)
    with_schedule = simulate(conner, 17.447, 1.0, DT, initial={'alpha': 0.01}, schedule=s)
    without = simulate(conner, 17.447, 1.0, DT, initial={'alpha': 0.01})
    k = 300
    np.testing.assert_array_equal(with_schedule.x[:k + 1], without.x[:k + 1])  # same until
    assert not np.array_equal(with_schedule.x[k + 2], without.x[k + 2])        # then not
    # a pause changes no number offline
    paused = simulate(conner, 17.447, 1.0, DT, initial={'alpha': 0.01},
                      schedule=RunSchedule.from_text('0.3:speed=20 0.5:0.7:speed=20:12', DT))
    np.testing.assert_array_equal(paused.x, with_schedule.x)


def test_plant_core_applies_the_schedule_as_offline(tmp_path, conner):
    # the lockstep loop without DDS: sensors of step k -> the law -> the command -> the step
    core = PlantCore(_config(tmp_path, duration=1.0, schedule=SCHEDULE))
    law = GainController(GAIN)
    paused_at = None
    while True:
        y = core.outputs()
        core.set_command(law.step(core.sim.t, y), 0.0, core.sim.k)
        if not core.advance():
            break
        if core.paused and paused_at is None:
            paused_at = core.sim.k
            core.pause(False)
    assert core.finished and paused_at == 800
    offline = simulate(conner, 17.447, 1.0, DT, initial={'alpha': 0.01},
                       controller=GainController(GAIN),
                       schedule=RunSchedule.from_text(SCHEDULE, DT))
    np.testing.assert_array_equal(core.sim.x, offline.x[-1])
    assert core.sim.speed == 12.0
    # a reset starts the schedule over, from the airspeed the run started with
    core.reset()
    assert core.sim.speed == 17.447 and core.sim.k == 0


def test_plant_core_refuses_a_bad_schedule(tmp_path):
    with pytest.raises(InputError, match='plant_node: schedule: .*sped'):
        PlantCore(_config(tmp_path, schedule='1:sped=3'))
    with pytest.raises(InputError, match='start_paused'):
        PlantCore(_config(tmp_path, schedule='0:pause'))


def test_lockstep_single_steps_run_the_loop_and_pause_again(tmp_path):
    core = PlantCore(_config(tmp_path, start_paused=True, mode='lockstep'))
    assert core.run_steps(1) == (True, 'stepping to step 1')
    assert core.run_steps(2) == (True, 'stepping to step 3')     # added while running
    steps = 0
    while not core.paused:
        core.advance()
        steps += 1
    assert steps == 3 and core.sim.k == 3
    core.pause(False)
    assert core.run_steps(1)[0] is False


def test_simulate_verb_takes_the_schedule(capsys, tmp_path):
    path = tmp_path / 's.yaml'
    path.write_text('changes:\n  - 0.2:speed=20\n')
    code = main(['simulate', '--duration', '0.5', '--schedule', str(path), '--ramp',
                 '0.3:0.4:speed=20:15', '--at', '0.45:pause', '--json'])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out['schedule'] == [{'at': 0.2, 'speed': 20.0},
                               {'ramp': [0.3, 0.4], 'speed': [20.0, 15.0]},
                               {'at': 0.45, 'pause': True}]
    assert main(['simulate', '--duration', '0.5', '--at', '0.7:speed=20']) == 2
    assert 'after the end of the run' in capsys.readouterr().err


# -- laws that know their channels --------------------------------------------------------

def test_a_law_gets_the_channels_by_signature(conner):
    law = load_controller(EXAMPLE, 4, 1, DT, Channels.from_model(conner))
    assert (law.angle, law.rate, law.command) == (1, None, 0)     # alpha differenced
    with pytest.raises(InputError, match='asks for the channels'):
        load_controller(EXAMPLE, 4, 1, DT)
    # a law of the old signature is built as before
    ch = Channels([('a', 'rad')], [('u', 'N m')])
    assert isinstance(load_controller('zero', 1, 1, DT, ch).step(0, [1.0]), np.ndarray)


def test_a_law_asking_for_a_channel_the_plant_lacks(tmp_path, conner):
    path = tmp_path / 'pf.yaml'
    path.write_text('type: class\nclass: pitch_feedback:PitchFeedback\n'
                    'options: {command: aileron}\n')
    (tmp_path / 'pitch_feedback.py').write_text(
        open(os.path.join(SOURCE_ROOT, 'examples', 'pitch_feedback.py')).read())
    with pytest.raises(InputError, match=r"no input 'aileron'; its inputs are \['flap_moment'\]"):
        load_controller(str(path), 4, 1, DT, Channels.from_model(conner))


def test_the_import_error_says_how_to_make_a_module_importable(tmp_path):
    with pytest.raises(InputError, match='PYTHONPATH'):
        load_controller('no_such_law:Law', 4, 1, DT)
    path = tmp_path / 'c.yaml'
    path.write_text('type: class\nclass: no_such_law:Law\n')
    with pytest.raises(InputError, match='no_such_law.py next to the controller file'):
        load_controller(str(path), 4, 1, DT)


def _with_rate_sensor(tmp_path):
    """The shipped Conner model with a pitch-rate sensor (an output of kind velocity)."""
    text = open(CONNER).read().replace(
        'limits:', '  - {name: alpha_dot, unit: rad/s, kind: velocity, coefficients: '
        '{alpha: 1}}\nlimits:')
    path = tmp_path / 'conner_rate.yaml'
    path.write_text(text)
    from aeroservo_sim.model.schema import load_model
    return load_model(str(path))


def test_the_example_law_runs_offline_with_and_without_a_rate_sensor(tmp_path, conner):
    # on the shipped model the pitch rate is the difference of alpha; with a kind: velocity
    # output it is measured: the sensor equals the state's alpha_dot, and the law uses it
    closed = simulate(conner, 17.447, 1.0, DT, initial={'alpha': 0.01},
                      controller=load_controller(EXAMPLE, 4, 1, DT, Channels.from_model(conner)))
    open_loop = simulate(conner, 17.447, 1.0, DT, initial={'alpha': 0.01})
    assert np.abs(closed.x[-1] - open_loop.x[-1]).max() > 1e-4
    rated = _with_rate_sensor(tmp_path)
    law = load_controller(EXAMPLE, 5, 1, DT, Channels.from_model(rated))
    assert law.rate == 4 and law.angle is None
    run = simulate(rated, 17.447, 1.0, DT, initial={'alpha': 0.01}, controller=law)
    np.testing.assert_allclose(run.y[:, 4], run.coordinate('alpha_dot'), rtol=0, atol=1e-12)
    # the measured rate closes the loop too (the freeplay response is too sensitive to
    # compare it with the differenced one, which lags half a step)
    rated_open = simulate(rated, 17.447, 1.0, DT, initial={'alpha': 0.01})
    np.testing.assert_array_equal(rated_open.x, open_loop.x)     # a sensor changes no state
    assert np.abs(run.x[-1] - rated_open.x[-1]).max() > 1e-4


@pytest.mark.process
def test_simulate_finds_the_shipped_model_and_the_example_from_anywhere(tmp_path):
    from aeroservo_sim.testing import cli
    p = cli('simulate', '--duration', '0.5', '--controller', EXAMPLE, '--at', '0.2:speed=20',
            '--json', cwd=str(tmp_path))
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)['schedule'] == [{'at': 0.2, 'speed': 20.0}]
