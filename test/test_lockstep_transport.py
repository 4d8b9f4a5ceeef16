"""Lockstep transport over real DDS: step tags, resends, best-effort QoS, CPU pinning.

The claims tested: with best-effort QoS and both nodes on one CPU the loop is still
bit-identical to the offline loop; a lost request is resent after ``resend_timeout`` and
answered once; a duplicate or late answer is recognised by its tag and ignored.
"""
import json
import os
import time

import numpy as np
import pytest

pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
pytestmark = pytest.mark.ros

from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, String

from aeroservo_sim.engine.controllers import GainController
from aeroservo_sim.nodes import qos
from aeroservo_sim.nodes.arrays import make_array, set_step_tag, step_tag
from aeroservo_sim.engine.simulate import simulate
from aeroservo_sim.testing import GAIN as G
from aeroservo_sim.testing.ros import (Probe, controller_process as controller,
                                       plant_process as plant, quiet, statuses, wait_for)

BEST_EFFORT_DEEP = QoSProfile(depth=100000, reliability=ReliabilityPolicy.BEST_EFFORT)
LAST_CPU = str(max(os.sched_getaffinity(0)))


def _offline(conner, T):
    return simulate(conner, 17.447, T, 1e-3, initial={'alpha': 0.01},
                    controller=GainController(G))


def assert_ends_like(states, offline):
    """The last state received is bit for bit one of the offline run's last states (best
    effort may drop the very last messages; any deviation earlier would show everywhere).
    """
    last = np.array(states[-1].data)
    assert any(np.array_equal(last, x) for x in offline.x[-5:]), 'not the offline run'


def test_best_effort_pinned_lockstep_reproduces_offline(ros_domain, tmp_path, conner,
                                                       gain_file):
    T = 1.0
    with Probe(ros_domain) as probe:
        states = probe.subscribe(Float64MultiArray, 'state', BEST_EFFORT_DEEP)
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        with plant(ros_domain, tmp_path, mode='lockstep', duration=T, start_paused='true',
                   lockstep_reliability='best_effort', cpus=f'"{LAST_CPU}"') as p, \
                controller(ros_domain, tmp_path, gain_file, cpus=f'"{LAST_CPU}"') as c:
            assert probe.wait_for_publishers('/state', timeout=20.0), p.logs()
            assert wait_for(lambda: probe.node.count_subscribers('/state') >= 1, 5.0)
            probe.pause(False)
            assert wait_for(lambda: not p.alive, 60.0), p.logs() + c.logs()
            quiet(states)       # the probe may still be taking the backlog
        assert p.returncode == 0, p.logs()
    assert f'scheduling: CPUs [{LAST_CPU}]' in p.logs()
    assert f'scheduling: CPUs [{LAST_CPU}]' in c.logs()
    offline = _offline(conner, T)
    last = statuses(status)[-1]
    assert last['state'] == 'finished' and last['steps'] == offline.steps
    assert last['timeouts'] == 0
    assert_ends_like(states, offline)


class LossyController:
    """The gain law answered by the test itself, dropping and duplicating on purpose.

    Every ``drop_every``-th request is ignored the first time it arrives (the plant must
    resend it); before every ``dup_every``-th answer the previous answer is sent again, a
    late duplicate that the plant must recognise by its tag and ignore.
    """

    def __init__(self, probe, drop_every=50, dup_every=30):
        self.G = np.asarray(G, float)
        self.pub = probe.publisher(Float64MultiArray, 'actuator_command',
                                   qos.LOCKSTEP_BEST_EFFORT)
        self.msg = make_array([0.0], ['flap_moment'], tagged=True)
        self.drop_every, self.dup_every = drop_every, dup_every
        self.seen = set()
        self.answered = 0
        self.dropped = 0
        self.late = 0
        self.law_steps = 0
        self._cache = {}
        probe.node.create_subscription(Float64MultiArray, 'sensors', self.on_sensors,
                                       qos.LOCKSTEP_BEST_EFFORT)

    def on_sensors(self, msg):
        k = step_tag(msg)
        if k is None:
            return
        if k % self.drop_every == 7 and k not in self.seen:
            self.seen.add(k)
            self.dropped += 1
            return
        if k % self.dup_every == 3 and k - 1 in self._cache:
            stale = make_array(self._cache[k - 1], ['flap_moment'], tagged=True)
            self.pub.publish(set_step_tag(stale, k - 1))
            self.late += 1
            time.sleep(0.005)         # (keep-last-1: let the plant take it before the answer)
        if k not in self._cache:      # the law steps once per step, as the node's cache does
            self._cache[k] = (self.G @ np.array(msg.data)).tolist()
            self.law_steps += 1
        self.msg.data = self._cache[k]
        set_step_tag(self.msg, k)
        self.pub.publish(self.msg)
        self.answered += 1


def test_lost_requests_are_resent_and_duplicates_ignored(ros_domain, tmp_path, conner):
    T = 0.4
    with Probe(ros_domain) as probe:
        states = probe.subscribe(Float64MultiArray, 'state', qos.LOCKSTEP_BEST_EFFORT)
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        law = LossyController(probe)
        with plant(ros_domain, tmp_path, mode='lockstep', duration=T, start_paused='true',
                   resend_timeout=0.01, status_period=0.05,
                   lockstep_reliability='best_effort') as p:
            assert probe.wait_for_publishers('/state', timeout=20.0), p.logs()
            assert wait_for(lambda: law.pub.get_subscription_count() >= 1, 10.0)
            probe.pause(False)
            assert wait_for(lambda: not p.alive, 60.0), p.logs()
            quiet(states)       # the probe may still be taking the backlog
        assert p.returncode == 0, p.logs()
        last = statuses(status)[-1]
    offline = _offline(conner, T)
    assert last['state'] == 'finished' and last['steps'] == offline.steps
    assert law.dropped >= 7                      # steps 7, 57, ..., 357
    assert last['resends'] >= law.dropped        # each dropped request was sent again
    assert law.late >= 10
    assert last['duplicates'] >= 3               # late answers seen by the plant, ignored
    assert last['timeouts'] == 0                 # no step fell back to the hold policy
    # the law stepped exactly once per request: steps 0..399, and the final outputs (400)
    assert law.law_steps == offline.steps + 1
    assert_ends_like(states, offline)


def test_controller_answers_a_repeated_tag_from_its_cache(ros_domain, tmp_path):
    # the controller node itself, with a stateful law (an integrator of alpha plus a direct
    # term): the same tagged request twice gives the same answer twice and steps the law once
    law = tmp_path / 'integrator.yaml'
    law.write_text('type: state_space\nAc: [[1.0]]\nBc: [[0, 1, 0, 0]]\nCc: [[1.0]]\n'
                   'Dc: [[0, 1, 0, 0]]\n')
    info = {'sensors': [{'name': n} for n in ('h', 'alpha', 'beta', 'delta')],
            'inputs': [{'name': 'flap_moment'}], 'dt': 0.001, 'mode': 'lockstep',
            'lockstep_reliability': 'reliable'}
    with Probe(ros_domain) as probe:
        commands = probe.subscribe(Float64MultiArray, 'actuator_command', qos.LOCKSTEP)
        info_pub = probe.publisher(String, 'plant_info', qos.METADATA)
        sensors = probe.publisher(Float64MultiArray, 'sensors', qos.LOCKSTEP)
        info_pub.publish(String(data=json.dumps(info)))
        with controller(ros_domain, tmp_path, str(law)) as c:
            assert wait_for(lambda: sensors.get_subscription_count() >= 1, 20.0), c.logs()
            assert probe.wait_for_publishers('/actuator_command', timeout=20.0)
            y = make_array([0.0] * 4, ['h', 'alpha', 'beta', 'delta'], tagged=True)
            replies = []
            for k, alpha in ((0, 0.1), (0, 0.1), (1, 0.3)):
                y.data = [0.0, alpha, 0.0, 0.0]
                set_step_tag(y, k)
                n = len(commands)
                # resend until answered (the first may precede matching); a repeat is
                # answered from the cache, so resending cannot step the law
                assert wait_for(lambda: sensors.publish(y) or len(commands) > n, 10.0,
                                interval=0.2), c.logs()
                replies.append((step_tag(commands[-1]), list(commands[-1].data)))
    assert replies[0] == (0, [0.1])
    assert replies[1] == (0, [0.1])
    assert replies[2] == (1, [0.1 + 0.3])     # 0.1 + 0.1 + 0.3 had the repeat stepped it


@pytest.mark.parametrize('cpus, message', [('"x1"', 'CPU numbers'),
                                           ('"4096"', 'not available')])
def test_bad_cpus_parameter_exits_2(ros_domain, tmp_path, cpus, message):
    with plant(ros_domain, tmp_path, mode='lockstep', cpus=cpus) as p:
        assert wait_for(lambda: not p.alive, 30.0)
    assert p.returncode == 2
    assert 'cpus' in p.stderr() and message in p.stderr()
    assert 'Traceback' not in p.stderr()


def test_bad_backend_parameter_exits_2(ros_domain, tmp_path):
    with plant(ros_domain, tmp_path, mode='lockstep', backend='gpu') as p:
        assert wait_for(lambda: not p.alive, 30.0)
    assert p.returncode == 2
    assert 'backend' in p.stderr() and 'gpu' in p.stderr()
    assert 'Traceback' not in p.stderr()


def _run_cli(tmp_path, *args, timeout=180):
    import subprocess
    import sys
    from aeroservo_sim.testing import SOURCE_ROOT as ROOT
    from aeroservo_sim.testing.ros import isolated_domain
    with isolated_domain() as domain:
        env = dict(os.environ, PYTHONPATH=ROOT, ROS_DOMAIN_ID=str(domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_LOG_DIR=str(tmp_path / 'log'))
        return subprocess.run([sys.executable, '-m', 'aeroservo_sim.cli', 'run', *args],
                              env=env, cwd=ROOT, capture_output=True, text=True,
                              timeout=timeout)


def test_run_command_fast_lockstep_records_every_step(tmp_path):
    # the README's fast lockstep recipe: plant and controller on one CPU, best effort; the
    # recorder follows the plant's QoS (a reliable reader would not match) and gets the steps
    from aeroservo_sim.bags.reader import read_bag
    bag_dir = tmp_path / 'fast.bag'
    p = _run_cli(tmp_path, '--duration', '1.0', '--cpus', LAST_CPU,
                 '--lockstep-reliability', 'best_effort', '--record', str(bag_dir), '--json',
                 '--log-dir', str(tmp_path / 'logs'))
    assert p.returncode == 0, p.stdout + p.stderr
    summary = json.loads(p.stdout)
    assert summary['status']['steps'] == 1000 and summary['status']['state'] == 'finished'
    bag = read_bag(bag_dir)
    assert bag.run_parameters['lockstep_reliability'] == 'best_effort'
    assert bag.run_parameters['cpus'] == LAST_CPU
    # best effort over shared memory loses (almost) nothing; a resent request appears twice
    n = len(bag['sensors'])
    assert 0.99 * 1001 <= n <= 1001 + summary['status']['resends']
    assert f'scheduling: CPUs [{LAST_CPU}]' in (tmp_path / 'logs' / 'plant_node.log').read_text()


@pytest.mark.parametrize('args, needle', [(['--cpus', 'one'], 'CPU numbers'),
                                          (['--cpus', '4096'], 'not available'),
                                          (['--lockstep-reliability', 'maybe'], 'maybe')])
def test_run_command_refuses_bad_transport_options(tmp_path, args, needle):
    p = _run_cli(tmp_path, '--duration', '0.1', *args, timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    assert needle in p.stderr and 'Traceback' not in p.stderr
