"""Issue 25 items 1 and 3 offline: the command in ``simulate``'s summary and ``--out``, and a
control law that fails ends ``simulate`` with its error (law, step, sim time; exit 1).

The failing laws are in ``test/data/laws/badlaws.py``: ``Raises`` (ValueError after 0.05 s),
``Nan`` (NaN after 0.01 s), ``Quits`` (SystemExit(7) at once), ``Nothing`` (returns None).
"""
import json
import os
import sys

import numpy as np
import pytest

from aeroservo_sim.cli import main
from aeroservo_sim.testing import SOURCE_ROOT as ROOT

LAWS = os.path.join(ROOT, 'test', 'data', 'laws')
ACTUATED = os.path.join(ROOT, 'config', 'models', 'conner_actuated.yaml')
SUPPRESSION = os.path.join(ROOT, 'config', 'controllers', 'flutter_suppression.yaml')


@pytest.fixture
def laws(monkeypatch):
    monkeypatch.syspath_prepend(LAWS)
    yield
    sys.modules.pop('badlaws', None)


@pytest.mark.parametrize('law, step, words', [
    ('Raises', 51, "ValueError: gain schedule out of range (at "),
    ('Nan', 11, 'returned [nan]: NaN or Inf'),
    ('Quits', 0, 'SystemExit: 7 (at '),
    ('Nothing', 0, 'returned None; expected 1 number(s)')])
def test_a_failing_law_ends_simulate_with_its_error(laws, capsys, law, step, words):
    code = main(['simulate', '--duration', '0.2', '--controller', f'badlaws:{law}', '--json'])
    out, err = capsys.readouterr()
    assert code == 1                       # not SystemExit(7), not a 'divergent' result
    assert out == ''
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert f'the control law badlaws:{law} failed at step {step}, t = {step / 1000:g} s' in err
    assert words in err
    if law in ('Raises', 'Quits'):          # the law's own line
        assert 'badlaws.py:' in err and ' in step: raise ' in err


def test_a_study_records_a_failing_law_as_failed(laws):
    from aeroservo_sim.engine.controllers import ControllerError, load_controller
    from aeroservo_sim.engine.simulate import simulate
    from aeroservo_sim.model.schema import load_model
    model = load_model(os.path.join(ROOT, 'config', 'models', 'conner_freeplay.yaml'))
    law = load_controller('badlaws:Nan', 3, 1, 1e-3)
    with pytest.raises(ControllerError) as info:
        simulate(model, 17.447, 0.1, controller=law, initial={'alpha': 0.01})
    assert (info.value.step, info.value.time) == (11, 0.011)
    # the study runner's one guard (an error row) catches it: an Exception, not a SystemExit
    assert isinstance(info.value, Exception)


def test_simulate_reports_and_writes_the_command(tmp_path, capsys):
    out = tmp_path / 'run.csv'
    code = main(['simulate', '--model', ACTUATED, '--controller', SUPPRESSION, '--speed', '28',
                 '--duration', '2', '--one-cycle', '0.2', '--json', '--out', str(out)])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0
    c = summary['commands']['actuator_command']
    data = np.genfromtxt(out, delimiter=',', names=True)
    u = data['command_actuator_command']
    limit = np.radians(15.0)                     # the file's command_limit
    assert c['limit'] == pytest.approx(limit) and c['unit'] == 'rad'
    assert c['peak'] == pytest.approx(np.abs(u).max()) and c['peak'] <= limit + 1e-12
    settled = data['t'] >= summary['settle_time'] - 1e-12
    assert c['rms'] == pytest.approx(np.sqrt(np.mean(u[settled] ** 2)))
    at = np.count_nonzero(np.abs(u) >= limit * (1 - 1e-9)) * 1e-3
    assert c['time_at_limit'] == pytest.approx(at) and at > 0.1     # it saturates here
    # every input as applied (command + pilot one-cycle), the actuator output a coordinate
    for name in ('u_actuator_command', 'u_gust_velocity', 'delta'):
        assert name in data.dtype.names
    pilot = data['u_actuator_command'] - u
    assert np.abs(pilot).max() > 0 and np.all(pilot[data['t'] > 0.34] == 0)   # 3 Hz, 1 cycle


def test_command_summary_without_a_limit_and_with_missing_steps():
    from aeroservo_sim.analysis.response import command_summary
    t = np.arange(5) * 0.1
    u = np.array([[1.0], [np.nan], [-3.0], [2.0], [2.0]])
    c = command_summary(t, u, ['u0'], settle_time=0.2)['u0']
    assert c['peak'] == 3.0 and c['time_at_limit'] is None and c['samples'] == 4
    assert c['rms'] == pytest.approx(np.sqrt((9 + 4 + 4) / 3))
    c = command_summary(t, u, ['u0'], limit=2.0)['u0']
    assert c['time_at_limit'] == pytest.approx(0.3)      # |u| >= 2 on three steps
