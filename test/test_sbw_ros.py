"""The strut-braced wing in the ROS graph (the seed's Fig. 14 over DDS): the plant at its
-1 g trim, the disturbance node's delayed gust scheduled in the plant, recorded, analyzed.
"""
import json
import os

import numpy as np
import pytest

pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
pytestmark = pytest.mark.ros

from aeroservo_sim.testing import SOURCE_ROOT
from aeroservo_sim.testing.ros import run_cli

SBW = os.path.join(SOURCE_ROOT, 'config', 'models', 'sbw', 'sbw.yaml')


@pytest.fixture(scope='module')
def offline():
    from aeroservo_sim.engine.disturbances import OneMinusCosineGust
    from aeroservo_sim.model.schema import load_model
    from aeroservo_sim.analysis.trim import trimmed_simulation
    m = load_model(SBW)
    g = m.gusts[0]
    return trimmed_simulation(m, m.speed, '-1g', 10.0, disturbances=[
        OneMinusCosineGust(g['amplitude'], g['length'], m.speed, g['delay'])])


def test_lockstep_sbw_run_is_the_offline_run_and_analyze_finds_the_switch(tmp_path, offline):
    from aeroservo_sim.bags.reader import read_bag
    params = tmp_path / 'state.yaml'
    params.write_text('/**/plant_node:\n  ros__parameters:\n    publish_state: true\n')
    bag = tmp_path / 'sbw.bag'
    p = run_cli(tmp_path, 'run', '--model', SBW, '--trim=-1g', '--gust', 'dgust33',
                '--duration', '10', '--record', str(bag), '--params', str(params), '--json')
    assert p.returncode == 0, p.stdout + p.stderr
    status = json.loads(p.stdout)['status']
    assert status['steps'] == 10000 and status['disturbances'] == 1
    assert status['region'] == 'strut_buckled'
    b = read_bag(bag)
    x = np.asarray(b['state'].values)
    np.testing.assert_array_equal(x, offline.x)                 # bit for bit
    np.testing.assert_array_equal(np.asarray(b['region'].values), offline.region)
    # the nonlinear parameters topic carries the two member forces, the sensors the outputs
    assert b['nonlinear_parameters'].channels == ['wing_axial_force', 'strut_axial_force']
    assert {'gridgt3_63', 'gridgt3_43', 'strut_elongation'} <= set(b['sensors'].channels)
    a = run_cli(tmp_path, 'analyze', str(bag), '--json')
    assert a.returncode == 0, a.stderr
    out = json.loads(a.stdout)
    first = float(offline.t[np.nonzero(offline.region != offline.region[0])[0][0]])
    assert out['first_switch_time'] == pytest.approx(first, abs=1e-9)
    assert 2.0 <= out['first_switch_time'] <= 2.4                 # the seed: 2.2 s
    assert out['final_region'] == 'strut_buckled' and out['regime'] == 'divergent'


def test_realtime_sbw_at_1khz_switches_as_offline(tmp_path, offline):
    bag = tmp_path / 'rt.bag'
    p = run_cli(tmp_path, 'run', '--mode', 'realtime', '--model', SBW, '--trim=-1g', '--gust',
                'dgust33', '--duration', '3', '--record', str(bag), '--json')
    assert p.returncode == 0, p.stdout + p.stderr
    status = json.loads(p.stdout)['status']
    assert status['steps'] == 3000 and status['region'] == 'strut_buckled'
    a = run_cli(tmp_path, 'analyze', str(bag), '--json')
    out = json.loads(a.stdout)
    first = float(offline.t[np.nonzero(offline.region != offline.region[0])[0][0]])
    # realtime stamps follow the samples: the same step, to a step
    assert out['first_switch_time'] == pytest.approx(first, abs=2e-3)
