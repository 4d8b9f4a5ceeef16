"""What ROS 2 users rely on, over real DDS: sim time, parameter errors, /diagnostics, named and
stamped messages, QoS overrides, a lifecycle plant, namespaces, a failed start, and a plant
and a controller on different ROS 2 distributions.
"""
import json
import os
import subprocess
import time

import numpy as np
import pytest

pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
pytestmark = pytest.mark.ros

from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from aeroservo_sim.engine.controllers import GainController
from aeroservo_sim.nodes import qos
from aeroservo_sim.nodes.arrays import make_array
from aeroservo_sim.engine.simulate import simulate
from aeroservo_sim.testing import CONNER, GAIN, SOURCE_ROOT
from aeroservo_sim.testing.ros import (Probe, assert_clean_exit, controller_process,
                                       later_reports, plant_process, quiet, run_cli,
                                       statuses, wait_for)

DEEP = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)


def _ended(proc, timeout=60.0):
    return wait_for(lambda: not proc.alive, timeout)


@pytest.mark.parametrize('mode', ['lockstep', 'freerun'])
def test_sim_time_never_hangs_the_plant(ros_domain, tmp_path, mode):
    # use_sim_time:=true is a common launch-wide setting; the plant is the /clock source, so
    # its own timers stay on the steady clock (else they would wait for themselves)
    with Probe(ros_domain) as probe:
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        with plant_process(ros_domain, tmp_path, mode=mode, duration=0.5,
                           use_sim_time='true', start_paused='true', status_period=0.1) as p:
            assert wait_for(lambda: status, 20.0), p.logs()   # timers run: it reports
            if mode == 'lockstep':
                with controller_process(ros_domain, tmp_path, 'zero', use_sim_time='true'):
                    probe.pause(False)
                    assert _ended(p), p.logs()
            else:
                probe.pause(False)
                assert _ended(p), p.logs()
        assert_clean_exit(p)
        quiet(status)
    assert statuses(status)[-1]['state'] == 'finished'
    assert statuses(status)[-1]['steps'] == 500


@pytest.mark.parametrize('param, value, needle', [
    ('dt', '5.0', 'dt: must be within [1e-05, 0.1], got 5.0'),
    ('dt', 'fast', 'dt: must be a number'),
    ('catch_up_limit', '0', 'catch_up_limit: must be within [1, 100000]'),
    ('mode', 'warp', "mode: must be one of ['realtime', 'lockstep', 'freerun']"),
])
def test_a_bad_parameter_is_one_line_and_exit_2(ros_domain, tmp_path, param, value, needle):
    with plant_process(ros_domain, tmp_path, **{param: value}) as p:
        assert _ended(p, 30.0)
    assert p.returncode == 2, p.logs()
    err = p.stderr()
    assert needle in err and 'plant_node' in err, err
    assert 'Traceback' not in err


def _diagnostics(probe):
    from diagnostic_msgs.msg import DiagnosticArray
    return probe.subscribe(DiagnosticArray, '/diagnostics', qos.STATUS)


def test_diagnostics_say_ok_warn_and_error_with_reasons(ros_domain, tmp_path):
    with Probe(ros_domain) as probe:
        diag = _diagnostics(probe)
        gust = probe.publisher(Float64MultiArray, 'gust', qos.COMMAND)
        with plant_process(ros_domain, tmp_path, mode='freerun', start_paused='true',
                           status_period=0.1, speed=30.0) as p:
            assert wait_for(lambda: len(diag) > 2, 20.0), p.logs()
            first = diag[-1].status[0]
            assert first.level == b'\x00' and 'paused' in first.message
            values = {kv.key: kv.value for kv in first.values}
            assert {'state', 'sim_time', 'steps', 'region', 'jitter_p99_us'} <= set(values)
            assert wait_for(lambda: gust.get_subscription_count() > 0, 20.0)
            gust.publish(make_array([1.0, float('nan'), 0.0], ['w', 'w_dot', 'w_ddot']))
            assert wait_for(lambda: diag[-1].status[0].level == b'\x01', 10.0), p.logs()
            assert 'rejected' in diag[-1].status[0].message
            # one rejected message: the next report without new ones is OK again
            assert wait_for(lambda: diag[-1].status[0].level == b'\x00', 10.0)
            # 30 m/s is beyond the flutter speed: the run diverges: ERROR, with the reason
            probe.pause(False)
            assert wait_for(lambda: diag[-1].status[0].level == b'\x02', 20.0), p.logs()
    last = diag[-1].status[0]
    assert 'diverged' in last.message and 'plant_node' in last.name
    assert 'conner_freeplay' in last.hardware_id


def test_named_stamped_topics_carry_names_and_sim_time(ros_domain, tmp_path, conner):
    from sensor_msgs.msg import JointState
    with Probe(ros_domain) as probe:
        sensors = probe.subscribe(JointState, 'sensors_named', DEEP)
        state = probe.subscribe(JointState, 'state_named', DEEP)
        params = probe.subscribe(JointState, 'nonlinear_parameters_named', DEEP)
        with plant_process(ros_domain, tmp_path, mode='freerun', start_paused='true',
                           named_topics='true') as p:
            assert probe.wait_for_publishers('/sensors_named', timeout=20.0), p.logs()
            assert wait_for(lambda: probe.node.count_subscribers('/state_named') >= 1, 10.0)
            time.sleep(0.5)                        # the plant's writers match the probe
            for _ in range(3):
                assert probe.call(Trigger, '/plant_node/step').success
            assert wait_for(lambda: min(len(sensors), len(state), len(params)) >= 3, 10.0)
    offline = simulate(conner, 17.447, 0.003, 1e-3, initial={'alpha': 0.01})
    s, x, v = sensors[-1], state[-1], params[-1]
    assert list(s.name) == ['h', 'alpha', 'beta', 'hinge_moment']
    assert list(x.name) == ['h', 'alpha', 'beta'] and list(v.name) == ['flap_angle']
    assert (s.header.stamp.sec, s.header.stamp.nanosec) == (0, 3_000_000)   # sim time, 3 ms
    np.testing.assert_allclose(x.position, offline.x[-1, :3], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(x.velocity, offline.x[-1, 3:6], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(s.position, offline.y[-1], rtol=1e-12, atol=1e-15)


def _offered_reliability(probe, topic):
    infos = probe.node.get_publishers_info_by_topic(topic)
    return [i.qos_profile.reliability for i in infos]


def test_qos_overrides_as_in_ros2(ros_domain, tmp_path):
    # qos_overrides.<topic>.publisher.reliability (QosOverridingOptions): the lockstep
    # sensors are reliable by default and best effort when overridden
    with Probe(ros_domain) as probe:
        with plant_process(ros_domain, tmp_path, mode='lockstep') as p:
            assert probe.wait_for_publishers('/sensors', timeout=20.0), p.logs()
            assert _offered_reliability(probe, '/sensors') == [ReliabilityPolicy.RELIABLE]
        with plant_process(ros_domain, tmp_path, mode='lockstep', **{
                'qos_overrides./sensors.publisher.reliability': 'best_effort'}) as p:
            assert probe.wait_for_publishers('/sensors', timeout=20.0), p.logs()
            assert _offered_reliability(probe, '/sensors') == [ReliabilityPolicy.BEST_EFFORT]
            got = probe.get_parameters('/plant_node',
                                       ['qos_overrides./sensors.publisher.reliability'])
            assert got['qos_overrides./sensors.publisher.reliability'] == 'best_effort'


def _transition(probe, transition_id, attempts=3):
    """Request a lifecycle transition; True if it succeeded.

    Not blindly resent (a second activate would fail): when no answer comes (a service
    answer can be lost while the server has not yet matched the client's response reader,
    seen under load), the node's state says whether the transition happened.
    """
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    goal = {Transition.TRANSITION_CONFIGURE: 'inactive', Transition.TRANSITION_ACTIVATE: 'active',
            Transition.TRANSITION_DEACTIVATE: 'inactive',
            Transition.TRANSITION_CLEANUP: 'unconfigured',
            Transition.TRANSITION_ACTIVE_SHUTDOWN: 'finalized'}[transition_id]
    req = ChangeState.Request()
    req.transition.id = transition_id
    for attempt in range(attempts):
        try:
            return probe.call(ChangeState, '/plant_node/change_state', req, timeout=20.0).success
        except TimeoutError:
            if attempt == attempts - 1:
                raise
            if _lifecycle_state(probe) == goal:
                return True


def _lifecycle_state(probe):
    from lifecycle_msgs.srv import GetState
    return probe.call(GetState, '/plant_node/get_state', timeout=30.0,
                      resend=3.0).current_state.label


def test_a_managed_lifecycle_plant(ros_domain, tmp_path):
    from lifecycle_msgs.msg import Transition, TransitionEvent
    with Probe(ros_domain) as probe:
        events = probe.subscribe(TransitionEvent, '/plant_node/transition_event', DEEP)
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        with plant_process(ros_domain, tmp_path, mode='freerun', lifecycle='true',
                           status_period=0.1) as p:
            assert wait_for(lambda: probe.node.count_publishers(
                '/plant_node/transition_event') >= 1, 20.0), p.logs()
            time.sleep(0.3)
            assert _lifecycle_state(probe) == 'unconfigured'
            assert probe.node.count_publishers('/sensors') == 0      # nothing loaded yet
            assert _transition(probe, Transition.TRANSITION_CONFIGURE), p.logs()
            assert _lifecycle_state(probe) == 'inactive'
            assert wait_for(lambda: status and statuses(status)[-1]['state'] == 'paused', 10.0)
            assert statuses(status)[-1]['steps'] == 0                 # configured, not stepping
            assert _transition(probe, Transition.TRANSITION_ACTIVATE)
            assert wait_for(lambda: statuses(status)[-1]['steps'] > 1000, 20.0), p.logs()
            assert _transition(probe, Transition.TRANSITION_DEACTIVATE)
            # the plant's own reports after the transition: paused, and not stepping
            reports = later_reports(status, 4)[1:]
            assert {(s['state'], s['steps']) for s in reports} == \
                {('paused', reports[0]['steps'])}
            assert _transition(probe, Transition.TRANSITION_CLEANUP)
            assert wait_for(lambda: probe.node.count_publishers('/sensors') == 0, 10.0)
            assert _lifecycle_state(probe) == 'unconfigured'
            # and up again from scratch, then shut down
            assert _transition(probe, Transition.TRANSITION_CONFIGURE)
            assert _transition(probe, Transition.TRANSITION_ACTIVATE)
            assert _transition(probe, Transition.TRANSITION_ACTIVE_SHUTDOWN)
            assert _lifecycle_state(probe) == 'finalized'
            assert p.alive
            quiet(events)
    # the transition events of the standard state machine, in order
    labels = [(e.start_state.label, e.goal_state.label) for e in events]
    want = [('unconfigured', 'configuring'), ('configuring', 'inactive'),
            ('inactive', 'activating'), ('activating', 'active'),
            ('active', 'deactivating'), ('deactivating', 'inactive'),
            ('inactive', 'cleaningup'), ('cleaningup', 'unconfigured')]
    assert labels[:len(want)] == want, labels
    assert labels[-1] == ('shuttingdown', 'finalized'), labels
    assert 'Traceback' not in p.stderr()


def test_a_lifecycle_plant_with_a_bad_model_fails_configure_and_stays_up(ros_domain, tmp_path):
    from lifecycle_msgs.msg import Transition
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: broken\ncoordinates: []\n')
    with Probe(ros_domain) as probe:
        with plant_process(ros_domain, tmp_path, model=str(bad), lifecycle='true') as p:
            assert wait_for(lambda: probe.node.count_publishers(
                '/plant_node/transition_event') >= 1, 20.0), p.logs()
            assert not _transition(probe, Transition.TRANSITION_CONFIGURE)
            assert _lifecycle_state(probe) == 'unconfigured' and p.alive
    assert 'configure failed' in p.stderr() and "missing key 'structure'" in p.stderr()


def test_two_namespaced_graphs_in_one_domain_keep_to_themselves(tmp_path, conner):
    # two `run --namespace` side by side in one domain, each with its own /clock: both finish
    # with their own airspeed, and each bag holds its own run, equal to its offline run
    from aeroservo_sim.bags.reader import read_bag
    from aeroservo_sim.testing.ros import isolated_domain, ros_env
    import sys
    runs = {}
    with isolated_domain() as domain:
        env = ros_env(domain, tmp_path)
        for ns, speed in (('rig_a', 6.453), ('rig_b', 17.447)):
            runs[ns] = subprocess.Popen(
                [sys.executable, '-m', 'aeroservo_sim.cli', 'run', '--namespace', ns,
                 '--speed', str(speed), '--duration', '1.0', '--record',
                 str(tmp_path / f'{ns}.bag'), '--json'], env=env, cwd=SOURCE_ROOT,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out = {ns: p.communicate(timeout=300) for ns, p in runs.items()}
    for (ns, speed) in (('rig_a', 6.453), ('rig_b', 17.447)):
        stdout, stderr = out[ns]
        assert runs[ns].returncode == 0, stdout + stderr
        summary = json.loads(stdout)
        assert summary['status']['speed'] == speed and summary['status']['steps'] == 1000
        assert summary['status']['state'] == 'finished'
        bag = read_bag(tmp_path / f'{ns}.bag')
        offline = simulate(conner, speed, 1.0, 1e-3, initial=conner.initial)
        y = np.asarray(bag['sensors'].values)
        assert len(y) == 1001
        np.testing.assert_array_equal(y[-1], offline.y[-1])


def test_a_failed_start_names_the_node_and_writes_no_bag(tmp_path):
    params = tmp_path / 'bad.yaml'
    params.write_text('/**/plant_node:\n  ros__parameters:\n    catch_up_limit: 0\n')
    bag = tmp_path / 'never.bag'
    p = run_cli(tmp_path, 'run', '--params', str(params), '--record', str(bag),
                '--duration', '1')
    assert p.returncode != 0, p.stdout + p.stderr
    assert 'plant_node exited with status 2' in p.stderr, p.stderr
    assert 'catch_up_limit' in p.stderr
    assert 'bag:' not in p.stdout and not (bag / 'metadata.yaml').exists()
    assert 'Traceback' not in p.stderr


def _other_distribution_python():
    """The interpreter of the other ROS 2 distribution's venv, or None."""
    from aeroservo_sim.nodes.compat import distribution
    explicit = os.environ.get('AEROSERVO_OTHER_PYTHON')
    if explicit:
        return explicit
    here = distribution()
    other = {'kilted': '.venv-jazzy', 'jazzy': '.venv'}.get(here)
    path = os.path.join(SOURCE_ROOT, other, 'bin', 'python') if other else None
    return path if path and os.path.exists(path) else None


def test_plant_and_controller_on_different_distributions(ros_domain, tmp_path, conner,
                                                         gain_file):
    # the normal HIL situation: the simulator on one distribution, the controller computer
    # on another (Kilted and Jazzy: Fast DDS 3 and 2), in lockstep: bit-identical to offline
    other = _other_distribution_python()
    if other is None:
        pytest.skip('the other distribution is not installed: make venv ROS_DISTRO=jazzy '
                    '(or kilted), or set AEROSERVO_OTHER_PYTHON')
    from aeroservo_sim.testing.ros import ros_process
    from aeroservo_sim.testing.ros import ros_env
    version = subprocess.run([other, '-c', 'from aeroservo_sim.nodes.compat import '
                              'distribution; print(distribution())'], capture_output=True,
                             text=True, timeout=60, env=ros_env(ros_domain, foreign=True))
    from aeroservo_sim.nodes.compat import distribution
    assert version.stdout.strip() not in ('', distribution()), version
    T = 1.0
    with Probe(ros_domain) as probe:
        states = probe.subscribe(Float64MultiArray, 'state', DEEP)
        with plant_process(ros_domain, tmp_path, mode='lockstep', duration=T,
                           start_paused='true') as p, \
                ros_process([other, '-m', 'aeroservo_sim.nodes.controller_node',
                             '--ros-args', '-p', f'controller:={gain_file}'],
                            ros_domain, tmp_path, name='other_controller',
                            foreign=True) as c:
            assert probe.wait_for_publishers('/state', timeout=20.0), p.logs()
            assert probe.wait_for_publishers('/actuator_command', timeout=30.0), c.logs()
            probe.pause(False)
            assert _ended(p, 120.0), p.logs() + c.logs()
            quiet(states)
        assert p.returncode == 0, p.logs()
    offline = simulate(conner, 17.447, T, 1e-3, initial={'alpha': 0.01},
                       controller=GainController(GAIN))
    np.testing.assert_array_equal(np.array(states[-1].data), offline.x[-1])
    assert CONNER                                   # (the shipped model both sides load)


# A disturbance node whose DDS teardown blocks holding the GIL (a call into C++ that never
# returns and never releases it: no Python thread, signal handler or watchdog can run), with
# its own teardown limit; the launcher of the run is the CLI's, with its grace from the
# environment. (Issue 24 item 4: a node killed after a complete run under load.)
HANGING_DISTURBANCE = '''
import ctypes
import os
from aeroservo_sim.nodes import spin
from aeroservo_sim.nodes.disturbance_node import DisturbanceNode
spin.TEARDOWN_LIMIT_S = float(os.environ['HANG_TEARDOWN_LIMIT'])


class Hanging(DisturbanceNode):
    def destroy_node(self):
        while True:                             # (a signal's handler ends a sleep early)
            ctypes.PyDLL(None).sleep(3600)      # PyDLL: the GIL stays held


spin.run_node(Hanging)
'''

LAUNCH_WITH_HANGING_DISTURBANCE = '''
import os, sys
from aeroservo_sim.graph import launcher
launcher.NODES['disturbance_node'] = 'hanging_disturbance'
launcher.STOP_GRACE_S = float(os.environ['HANG_STOP_GRACE'])
from aeroservo_sim.cli import main
sys.exit(main(sys.argv[1:]))
'''


def _run_with_hanging_disturbance(tmp_path, limit, grace, *args):
    import sys
    from aeroservo_sim.testing.ros import isolated_domain, ros_env
    modules = tmp_path / 'modules'
    modules.mkdir()
    (modules / 'hanging_disturbance.py').write_text(HANGING_DISTURBANCE)
    logs = tmp_path / 'logs'
    with isolated_domain() as domain:
        env = ros_env(domain, tmp_path, {'HANG_TEARDOWN_LIMIT': str(limit),
                                         'HANG_STOP_GRACE': str(grace)})
        env['PYTHONPATH'] = os.pathsep.join([str(modules), env['PYTHONPATH']])
        p = subprocess.run([sys.executable, '-c', LAUNCH_WITH_HANGING_DISTURBANCE, 'run',
                            '--duration', '0.5', '--log-dir', str(logs), *args], env=env,
                           cwd=SOURCE_ROOT, capture_output=True, text=True, timeout=300)
    return p, (logs / 'disturbance_node.log').read_text()


def test_a_teardown_that_holds_the_gil_ends_by_itself_and_the_complete_run_succeeds(tmp_path):
    # the node's Python watchdog cannot run (the GIL is held): faulthandler's, which needs no
    # GIL, writes the stacks to the node's log and exits 1, well within the launcher's grace;
    # the run is complete, so it succeeds, and its summary says what happened
    p, log = _run_with_hanging_disturbance(tmp_path, 1.0, 120.0)
    assert p.returncode == 0, p.stdout + p.stderr + log
    assert 'run ended: finished' in p.stdout
    assert 'note: disturbance_node hung in its teardown and was ended by its watchdog ' \
           '(status 1; the stacks are in its log); the run is complete' in p.stdout, p.stdout
    assert 'Timeout (' in log and 'destroy_node' in log, log
    assert 'Traceback' not in p.stderr


def test_a_node_the_launcher_must_force_after_a_complete_run_is_said_and_the_run_succeeds(
        tmp_path):
    # a node that does not exit within the grace (its own limit longer than it): SIGUSR1
    # first (its stacks to its log), then SIGTERM, then SIGKILL; the run's results are
    # complete: exit status 0, the note in the summary, every exit code in the JSON
    p, log = _run_with_hanging_disturbance(tmp_path, 600.0, 2.0, '--json')
    assert p.returncode == 0, p.stdout + p.stderr + log
    summary = json.loads(p.stdout)
    assert summary['succeeded'] and summary['reason'] == 'finished'
    assert summary['exit_codes']['disturbance_node'] == -9
    assert summary['teardown'] == {'disturbance_node': 'disturbance_node did not exit within '
                                                       '2 s of SIGINT and was stopped with '
                                                       'SIGKILL'}
    assert 'destroy_node' in log, log             # the stacks SIGUSR1 asked for
