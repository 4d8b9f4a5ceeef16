"""Run-time changes over real DDS: a schedule in lockstep equals the offline run bit for bit
(with the example law that looks its channels up by name), and the small verbs (pause, resume,
step, reset, param) drive a running graph in a namespace.
"""
import json
import os

import numpy as np
import pytest

pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
pytestmark = pytest.mark.ros

from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, String

from aeroservo_sim.engine.controllers import Channels, load_controller
from aeroservo_sim.engine.schedule import RunSchedule
from aeroservo_sim.engine.simulate import simulate
from aeroservo_sim.nodes import qos
from aeroservo_sim.testing import CONNER, SOURCE_ROOT
from aeroservo_sim.testing.ros import (Probe, controller_process, graph_cli, plant_process,
                                       python_cmd, quiet, ros_process, statuses, wait_for)

DEEP = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)
EXAMPLE = os.path.join(SOURCE_ROOT, 'examples', 'pitch_feedback.yaml')
SCHEDULE = '0.3:speed=20 0.5:0.7:speed=20:12'


def test_lockstep_schedule_and_named_channel_law_reproduce_offline(ros_domain, tmp_path,
                                                                     conner):
    # the example law (pitch_feedback.py found next to its YAML by the controller node) and an
    # airspeed step and ramp at sim times: the graph's last state is the offline one exactly
    T = 1.0
    with Probe(ros_domain) as probe:
        states = probe.subscribe(Float64MultiArray, 'state', DEEP)
        with plant_process(ros_domain, tmp_path, mode='lockstep', duration=T,
                           start_paused='true', schedule=json.dumps(SCHEDULE)) as p, \
                controller_process(ros_domain, tmp_path, EXAMPLE) as c:
            assert probe.wait_for_publishers('/state', timeout=20.0), p.logs()
            probe.pause(False)
            assert wait_for(lambda: not p.alive, 60.0), p.logs() + c.logs()
            quiet(states)
        assert p.returncode == 0, p.logs()
        assert 'pitch_feedback.yaml' in c.logs()
    law = load_controller(EXAMPLE, 4, 1, 1e-3, Channels.from_model(conner))
    offline = simulate(conner, 17.447, T, 1e-3, initial={'alpha': 0.01}, controller=law,
                       schedule=RunSchedule.from_text(SCHEDULE, 1e-3))
    np.testing.assert_array_equal(np.array(states[-1].data), offline.x[-1])
    straight = simulate(conner, 17.447, T, 1e-3, initial={'alpha': 0.01},
                        controller=load_controller(EXAMPLE, 4, 1, 1e-3,
                                                   Channels.from_model(conner)))
    assert np.abs(straight.x[-1] - offline.x[-1]).max() > 1e-4      # the schedule acted


def _node(module, ros_domain, tmp_path, name, **params):
    args = ['--ros-args', '-r', '__ns:=/rig']
    for key, value in params.items():
        args += ['-p', f'{key}:={value}']
    return ros_process(python_cmd(module=f'aeroservo_sim.nodes.{module}', args=args),
                       ros_domain, tmp_path, name=name)


def test_verbs_drive_a_lockstep_graph_in_a_namespace(ros_domain, tmp_path):
    def verb(*args):
        p = graph_cli(ros_domain, tmp_path, *args, '--namespace', 'rig')
        return p.returncode, p.stdout.strip(), p.stderr.strip()

    with Probe(ros_domain) as probe:
        status = probe.subscribe(String, '/rig/plant_status', qos.STATUS)

        def paused_at(k):
            return wait_for(lambda: any(s['state'] == 'paused' and s['steps'] == k
                                        for s in statuses(status)), 30.0)
        with _node('plant_node', ros_domain, tmp_path, 'plant', model=CONNER, mode='lockstep',
                   duration=5.0, database=str(tmp_path / 'db.npz'),
                   schedule=json.dumps('0.2:pause')) as p, \
                _node('controller_node', ros_domain, tmp_path, 'ctrl', controller='zero'):
            assert paused_at(200), p.logs()                   # the scheduled pause
            code, out, err = verb('step', '5')
            assert code == 0 and out.startswith('paused at step 205'), (out, err)
            assert verb('param', 'get', 'plant_node', 'speed')[1] == '17.447'
            code, out, _ = verb('param', 'set', 'plant_node', 'speed', '20')   # int -> double
            assert code == 0 and out == 'plant_node speed = 20.0', out
            code, _, err = verb('param', 'set', 'plant_node', 'dt', '0.01')
            assert code == 1 and 'refused dt' in err, err
            code, out, _ = verb('reset')
            assert code == 0 and 'reset' in out
            status.clear()
            code, out, _ = verb('resume')
            assert code == 0 and out.startswith('running at step 0'), out
            assert paused_at(200), p.logs()                   # the schedule started over
            assert verb('param', 'get', 'plant_node', 'speed')[1] == '17.447'
            code, out, _ = verb('pause')
            assert code == 0 and out.startswith('paused at step 200'), out
    # no graph there: one line, exit 1
    code, _, err = verb('pause', '--timeout', '1')
    assert code == 1 and 'did not answer' in err and 'namespace /rig' in err
