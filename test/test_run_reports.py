"""Issue 25 items 1, 3 and 5 over the node graph (``aeroservo-sim run``, two runs).

A realtime run of the actuated Conner airfoil with the flutter-suppression law, recorded:
each step on ``/sensors`` exactly once from step 0 (once the plant published step 0 never
and its last step twice), each on ``/actuator_command`` at most once; the command in the run's
and ``analyze``'s summaries, in ``analyze --out`` and in the bag's metadata (the controller's
spec, options and file hash). A lockstep run whose law raises ends with the law's error,
step and sim time, exit 1 (once: "error: timeout", the cause only in controller_node.log).
"""
import hashlib
import json
import os

import numpy as np
import pytest

pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
pytestmark = pytest.mark.ros

from aeroservo_sim.testing import SOURCE_ROOT as ROOT
from aeroservo_sim.testing.ros import run_cli

ACTUATED = os.path.join(ROOT, 'config', 'models', 'conner_actuated.yaml')
SUPPRESSION = os.path.join(ROOT, 'config', 'controllers', 'flutter_suppression.yaml')
LAWS = os.path.join(ROOT, 'test', 'data', 'laws')


def test_a_realtime_bag_holds_each_step_once_and_the_command_everywhere(tmp_path):
    from aeroservo_sim.bags.reader import read_bag
    bag = tmp_path / 'rt.bag'
    p = run_cli(tmp_path, 'run', '--mode', 'realtime', '--model', ACTUATED, '--speed', '28',
                '--controller', SUPPRESSION, '--duration', '1', '--record', str(bag), '--json')
    assert p.returncode == 0, p.stdout + p.stderr
    run = json.loads(p.stdout)
    steps = run['status']['steps']
    assert steps == 1000
    b = read_bag(bag)
    sensors, commands = b['sensors'].tags, b['actuator_command'].tags
    np.testing.assert_array_equal(sensors, np.arange(steps + 1))       # 0..N, once, in order
    assert len(np.unique(commands)) == len(commands)                    # none answered twice
    assert commands.min() >= 0 and commands.max() <= steps
    # realtime sensors are best effort to the controller, and a realtime plant does not wait
    # for the recorder to know the controller's writer: answers may be missing, at the start
    # too (quiet: 997-998 of 1001 from step 0; a loaded Jazzy run: from step 476). Counting
    # them in the bag is issue 24's.
    assert len(commands) >= 0.4 * (steps + 1), len(commands)
    # the controller in the bag's metadata
    with open(SUPPRESSION, 'rb') as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    c = b.controller
    assert (c['spec'], c['type'], c['sha256']) == (SUPPRESSION, 'state_space', digest)
    assert c['command_limit'] == pytest.approx(np.radians(15.0))
    assert c['options'] == {'command_limit': c['command_limit'], 'rate_limit': 10.0}
    assert json.loads(b.custom_data['aeroservo_sim.controller']) == c
    assert b.disturbance_schedule == []
    # the command: in the run's summary, in analyze's (the same), in analyze --out
    out = tmp_path / 'rt.parquet'
    a = run_cli(tmp_path, 'analyze', str(bag), '--json', '--out', str(out))
    assert a.returncode == 0, a.stderr
    summary = json.loads(a.stdout)
    assert summary['commands'] == run['commands']
    cmd = summary['commands']['actuator_command']
    import pyarrow.parquet as pq
    table = pq.read_table(out).to_pydict()
    u = np.array(table['command_actuator_command'])
    assert len(u) == steps + 1 and np.count_nonzero(np.isnan(u)) == steps + 1 - len(commands)
    assert cmd['peak'] == pytest.approx(np.nanmax(np.abs(u)))
    assert cmd['samples'] == len(commands) and cmd['limit'] == c['command_limit']
    assert {'t', 'h', 'alpha', 'beta', 'delta', 'alpha_dot', 'region'} <= set(table)
    assert summary['speed_history'] == [{'t': 0.0, 'speed': 28.0}]


def test_a_law_that_raises_ends_the_run_with_its_error(tmp_path):
    env = {'PYTHONPATH': os.pathsep.join(filter(None, [LAWS, ROOT,
                                                       os.environ.get('PYTHONPATH')]))}
    p = run_cli(tmp_path, 'run', '--duration', '1', '--controller', 'badlaws:Raises',
                '--json', env=env)
    assert p.returncode == 1, p.stdout + p.stderr
    reason = json.loads(p.stdout)['reason']
    assert reason.startswith('controller_node exited with status 1: the control law '
                             'badlaws:Raises failed at step 51, t = 0.051 s: ValueError: '
                             'gain schedule out of range (at '), reason
    assert 'badlaws.py:7 in step' in reason


def test_run_gives_the_command_statistics_without_a_recording(tmp_path):
    """Issue 25 item 1: ``run`` without ``--record`` still reports the command (the plant
    keeps the command of each step): in lockstep the figures of the offline run of the same
    law, model and airspeed (lockstep is simulate bit for bit; the plant holds N commands,
    simulate N + 1 samples, so the RMS is compared to 1e-3).
    """
    p = run_cli(tmp_path, 'run', '--mode', 'lockstep', '--model', ACTUATED, '--speed', '28',
                '--controller', SUPPRESSION, '--duration', '2', '--initial', 'alpha=0.05',
                '--json')
    assert p.returncode == 0, p.stdout + p.stderr
    online = json.loads(p.stdout)['commands']['actuator_command']
    s = run_cli(tmp_path, 'simulate', '--model', ACTUATED, '--speed', '28', '--controller',
                SUPPRESSION, '--duration', '2', '--initial', 'alpha=0.05', '--json')
    assert s.returncode == 0, s.stdout + s.stderr
    offline = json.loads(s.stdout)['commands']['actuator_command']
    assert online['samples'] == 2000 and online['unit'] == offline['unit'] == 'rad'
    assert online['limit'] == offline['limit'] == pytest.approx(np.radians(15.0))
    assert online['peak'] == offline['peak'] > 0
    assert online['rms'] == pytest.approx(offline['rms'], rel=1e-3)
    assert online['time_at_limit'] == pytest.approx(offline['time_at_limit'], abs=1.5e-3)
