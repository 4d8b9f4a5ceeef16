"""The recorder node's parameters without ROS (runtime.recording.RecorderConfig): built from the
declared defaults of the RECORDER table, the defaults taken from the run's parameters, and an
error naming the parameter for each bad value.
"""
import os

import pytest

from aeroservo_sim.inputs.errors import InputError
from aeroservo_sim.runtime.parameters import RECORDER
from aeroservo_sim.runtime.recording import RecorderConfig


def _values(tmp_path, **values):
    v = {s.name: s.default for s in RECORDER}
    v.update({'output': str(tmp_path / 'bag'), **values})
    return v


def test_defaults_record_a_lockstep_run_into_mcap(tmp_path):
    cfg = RecorderConfig.from_parameters(_values(tmp_path))
    assert cfg.output == str(tmp_path / 'bag') and os.path.isabs(cfg.output)
    assert (cfg.storage, cfg.mode, cfg.lockstep_reliability) == ('mcap', 'lockstep', 'reliable')
    assert cfg.sim_time and cfg.run_parameters == {} and cfg.history_depth == 10000
    # every topic parameter of the table, as given
    assert cfg.topics == {s.name: s.default for s in RECORDER if s.name.endswith('_topic')}
    assert cfg.topics['clock_topic'] == '/clock'


def test_mode_and_reliability_come_from_the_run_parameters_unless_given(tmp_path):
    run = '{"mode": "realtime", "lockstep_reliability": "best_effort", "speed": 20}'
    cfg = RecorderConfig.from_parameters(_values(tmp_path, run_parameters=run))
    assert (cfg.mode, cfg.lockstep_reliability) == ('realtime', 'best_effort')
    assert not cfg.sim_time                      # realtime: system time stamps
    assert cfg.run_parameters == {'mode': 'realtime', 'lockstep_reliability': 'best_effort',
                                  'speed': 20}
    cfg = RecorderConfig.from_parameters(_values(tmp_path, run_parameters=run, mode='freerun',
                                                 lockstep_reliability='reliable'))
    assert (cfg.mode, cfg.lockstep_reliability) == ('freerun', 'reliable') and cfg.sim_time


def test_output_is_expanded_to_an_absolute_path(tmp_path, monkeypatch):
    monkeypatch.setenv('HOME', str(tmp_path))
    monkeypatch.chdir(tmp_path)
    assert RecorderConfig.from_parameters(_values(tmp_path, output='~/b1')).output == \
        str(tmp_path / 'b1')
    assert RecorderConfig.from_parameters(_values(tmp_path, output='b2')).output == \
        str(tmp_path / 'b2')


@pytest.mark.parametrize('values, message', [
    ({'output': ''}, r'^recorder_node: output: no bag folder given \(parameter output\)$'),
    ({'storage': 'zip'}, r"^recorder_node: storage: must be one of \('mcap', 'sqlite3'\), "
                         r"got 'zip'$"),
    ({'run_parameters': '{mode: x'}, r'^recorder_node: run_parameters: not JSON: '),
    ({'run_parameters': '[1, 2]'}, r'^recorder_node: run_parameters: must be a JSON object$'),
    ({'mode': 'warp'}, r"^recorder_node: mode: must be one of \('realtime', 'lockstep', "
                       r"'freerun'\), got 'warp'$"),
    ({'run_parameters': '{"mode": "warp"}'}, r"^recorder_node: mode: .* got 'warp'$"),
    ({'lockstep_reliability': 'maybe'}, r"^recorder_node: lockstep_reliability: must be one "
                                        r"of \('reliable', 'best_effort'\), got 'maybe'$"),
    ({'run_parameters': '{"lockstep_reliability": 3}'},
     r'^recorder_node: lockstep_reliability: .* got 3$'),
])
def test_a_bad_value_names_the_parameter(tmp_path, values, message):
    with pytest.raises(InputError, match=message) as err:
        RecorderConfig.from_parameters(_values(tmp_path, **values))
    assert err.value.source == 'recorder_node'


def test_an_existing_bag_folder_is_never_overwritten(tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(InputError, match='the bag folder exists already; not overwriting it') \
            as err:
        RecorderConfig.from_parameters(_values(tmp_path))
    assert err.value.source == str(tmp_path / 'bag')        # names the folder
    assert os.listdir(tmp_path / 'bag') == []
