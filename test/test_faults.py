"""Runtime faults: a dying or stalled controller, stale commands, divergence, a restart."""
import json
import signal
import time
import pytest

pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
pytestmark = pytest.mark.ros

from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from aeroservo_sim.nodes import qos
from aeroservo_sim.nodes.arrays import make_array
from aeroservo_sim.testing.ros import (Probe, controller_process as controller,
                                       later_reports, paused_at, plant_process as plant,
                                       wait_for)


def last(status):
    return json.loads(status[-1].data) if status else {}


def test_lockstep_controller_death_times_out_then_a_new_controller_rejoins(ros_domain,
                                                                              tmp_path):
    with Probe(ros_domain) as probe:
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        # max_timeouts 0: hold for ever (the default ends the run: the test after this one)
        with plant(ros_domain, tmp_path, mode='lockstep', command_timeout=0.3,
                   timeout_policy='hold', status_period=0.1, max_timeouts=0) as p:
            with controller(ros_domain, tmp_path, 'zero') as c:
                assert wait_for(lambda: last(status).get('steps', 0) > 500, 30.0), p.logs()
                c.proc.send_signal(signal.SIGKILL)            # the controller dies
                c.proc.wait(5.0)
            assert wait_for(lambda: last(status).get('timeouts', 0) >= 2, 10.0), p.logs()
            assert p.alive and last(status)['state'] == 'running'
            held = last(status)['steps']
            # a restarted controller rejoins the running graph: full speed again
            with controller(ros_domain, tmp_path, 'zero'):
                assert wait_for(lambda: last(status).get('steps', 0) > held + 500, 30.0), \
                    p.logs()
        assert 'holding the last command' in p.logs()


@pytest.mark.parametrize('when', ['later', 'raises', 'nan'])
def test_lockstep_never_waits_for_ever_for_a_silent_controller(ros_domain, tmp_path, when):
    # a controller that dies after a while, or never answers at all (a law that raises or
    # returns NaN from its first step): the hold policy holds max_timeouts times, then the
    # bounded run ends with state timeout and exit status 1
    import os
    from aeroservo_sim.testing import TEST_DATA
    law = {'later': 'zero', 'raises': 'user_law:Broken'}.get(when)
    if when == 'nan':
        law = str(tmp_path / 'nan.yaml')
        (tmp_path / 'nan.yaml').write_text('type: class\nclass: user_law:Broken\n'
                                          'options: {mode: nan}\n')
    env = {'PYTHONPATH': os.pathsep.join([TEST_DATA, os.environ.get('PYTHONPATH', '')])}
    with Probe(ros_domain) as probe:
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        with plant(ros_domain, tmp_path, mode='lockstep', command_timeout=0.2, max_timeouts=4,
                   status_period=0.1, duration=60.0, start_paused='true') as p:
            with controller(ros_domain, tmp_path, law, env=env) as c:
                assert wait_for(lambda: last(status).get('state') == 'paused', 30.0), p.logs()
                probe.pause(False)
                if when == 'later':
                    assert wait_for(lambda: last(status).get('steps', 0) > 300, 30.0), \
                        p.logs()
                    c.proc.send_signal(signal.SIGKILL)
                assert wait_for(lambda: not p.alive, 30.0), p.logs()
    assert p.returncode == 1, p.logs()
    final = last(status)
    assert final['state'] == 'timeout' and final['timeouts'] == 4, final
    assert '4 timeouts in a row' in p.logs() and 'Traceback' not in p.stderr()
    if when != 'later':
        assert final['steps'] == 0


def test_lockstep_stall_with_stop_policy_stops_with_a_diagnostic(ros_domain, tmp_path):
    with Probe(ros_domain) as probe:
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        with plant(ros_domain, tmp_path, mode='lockstep', command_timeout=0.3,
                   timeout_policy='stop', status_period=0.1) as p:
            with controller(ros_domain, tmp_path, 'zero') as c:
                assert wait_for(lambda: last(status).get('steps', 0) > 200, 30.0), p.logs()
                c.proc.send_signal(signal.SIGSTOP)            # stalled, not dead
                try:
                    assert wait_for(lambda: last(status).get('state') == 'timeout', 10.0), \
                        p.logs()
                    steps = last(status)['steps']
                    # no more stepping: the plant's own next reports say so
                    assert [s['steps'] for s in later_reports(status)] == [steps] * 3
                finally:
                    c.proc.send_signal(signal.SIGCONT)
        assert 'stopping (timeout_policy stop)' in p.logs()


@pytest.mark.parametrize('timing', ['thread', 'timer'])
def test_realtime_stale_command_replaced_by_safe_command(ros_domain, tmp_path, timing):
    with Probe(ros_domain) as probe:
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        cmd = probe.publisher(Float64MultiArray, 'actuator_command', qos.COMMAND)
        with plant(ros_domain, tmp_path, mode='realtime', stale_command_timeout=0.05,
                   safe_command='[0.0]', status_period=0.1, realtime_timing=timing) as p:
            assert wait_for(lambda: cmd.get_subscription_count() > 0, 20.0), p.logs()
            for _ in range(3):                    # a few commands, then the sender goes quiet
                cmd.publish(make_array([0.05], ['flap_moment']))
                time.sleep(0.01)
            assert wait_for(lambda: last(status).get('stale', 0) >= 1, 10.0), p.logs()
            # pause and reset from the executor while the realtime clock runs: stepping
            # stops at once and restarts from step 0
            r = probe.pause(True)
            assert r.success
            step = paused_at(r.message)
            assert wait_for(lambda: last(status)['state'] == 'paused', 5.0)
            assert [(s['state'], s['steps']) for s in later_reports(status)] == \
                [('paused', step)] * 3
            assert probe.call(Trigger, '/plant_node/reset').success
            assert [s['steps'] for s in later_reports(status)][-2:] == [0, 0]
            probe.pause(False)
            assert wait_for(lambda: last(status)['steps'] > 100, 10.0)
            assert p.alive
        assert 'using safe_command' in p.logs()


def test_divergence_publishes_diverged_and_stops(ros_domain, tmp_path):
    with Probe(ros_domain) as probe:
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        with plant(ros_domain, tmp_path, mode='freerun', speed=30.0, status_period=0.1) as p:
            assert wait_for(lambda: last(status).get('state') == 'diverged', 30.0), p.logs()
            steps = last(status)['steps']
            assert [s['steps'] for s in later_reports(status)] == [steps] * 3 and p.alive
        assert 'diverged at t =' in p.logs()
        assert 'Traceback' not in p.logs()
