"""The node graph over real DDS: separate processes on an isolated ROS domain."""
import os
import time

import numpy as np
import pytest

pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
pytestmark = pytest.mark.ros

from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int32, String
from std_srvs.srv import Trigger

from aeroservo_sim.engine.controllers import GainController
from aeroservo_sim.model.database import RuntimeDatabase
from aeroservo_sim.nodes import qos
from aeroservo_sim.nodes.arrays import make_array
from aeroservo_sim.engine.simulate import Simulator, initial_state, simulate
from aeroservo_sim.testing import GAIN
from aeroservo_sim.testing.ros import (Probe, controller_process, node_process, paused_at,
                                       plant_process, python_cmd, quiet, ros_process,
                                       statuses, wait_for)

G = GAIN
DEEP = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)
plant, controller = plant_process, controller_process


def test_lockstep_gain_loop_reproduces_offline(ros_domain, tmp_path, conner, gain_file):
    T = 1.5
    with Probe(ros_domain) as probe:
        states = probe.subscribe(Float64MultiArray, 'state', DEEP)
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        with plant(ros_domain, tmp_path, mode='lockstep', duration=T,
                   start_paused='true') as p, controller(ros_domain, tmp_path, gain_file) as c:
            assert probe.wait_for_publishers('/state', timeout=20.0), p.logs()
            assert wait_for(lambda: states.__len__() >= 0 and probe.node.count_subscribers(
                '/state') >= 1, 5.0)
            probe.pause(False)
            assert wait_for(lambda: not p.alive, 60.0), p.logs() + c.logs()
            quiet(states)       # the probe may still be taking the backlog
        assert p.returncode == 0, p.logs()
    offline = simulate(conner, 17.447, T, 1e-3, initial={'alpha': 0.01},
                       controller=GainController(G))
    got = np.array([m.data for m in states])
    assert statuses(status)[-1]['state'] == 'finished'
    assert statuses(status)[-1]['steps'] == offline.steps
    # the last state published is the final state; bit-identical to the offline loop
    np.testing.assert_array_equal(got[-1], offline.x[-1])
    # every state received (reliable, in order) is the offline state of some step, in order
    k = 0
    for x in got:
        while k < len(offline.x) and not np.array_equal(offline.x[k], x):
            k += 1
        assert k < len(offline.x), 'a published state does not match the offline run'
    assert len(got) >= 0.99 * (offline.steps + 1)
    # and the controller really acted: the open loop differs
    open_loop = simulate(conner, 17.447, T, 1e-3, initial={'alpha': 0.01})
    assert np.abs(open_loop.x[-1] - offline.x[-1]).max() > 1e-4


def test_airspeed_change_at_run_time(ros_domain, tmp_path, conner):
    # pause mid-run, change the airspeed through the parameter service, run on: the plant
    # continues from the same state with the other airspeed's sub-systems, as the core does.
    # T is long enough that the plant cannot finish (and take its services with it) between
    # the 200th state and the pause (T = 1 s raced it in CI: 800 steps take ~0.4 s)
    T, U1, U2 = 6.0, 17.447, 6.453
    with Probe(ros_domain) as probe:
        states = probe.subscribe(Float64MultiArray, 'state', DEEP)
        with plant(ros_domain, tmp_path, mode='lockstep', duration=T,
                   start_paused='true') as p, controller(ros_domain, tmp_path, 'zero'):
            assert probe.wait_for_publishers('/state', timeout=20.0), p.logs()
            probe.pause(False)
            assert wait_for(lambda: len(states) > 200, 30.0), p.logs()
            k1 = paused_at(probe.pause(True)
                            .message)
            ok, reason = probe.set_parameters('/plant_node', {'speed': U2})['speed']
            assert ok, reason
            bad, reason = probe.set_parameters('/plant_node', {'speed': -5.0})['speed']
            assert not bad                                   # outside the declared range
            assert probe.get_parameters('/plant_node', ['speed'])['speed'] == U2
            probe.pause(False)
            assert wait_for(lambda: not p.alive, 60.0), p.logs()
            quiet(states)       # the probe may still be taking the backlog
    db = RuntimeDatabase(conner, 1e-3, speeds=[U1, U2])
    sim = Simulator(db, U1, 'event')
    sim.reset(initial_state(conner, sim.sub.states, {'alpha': 0.01}))
    u = np.zeros(sim.sub.n_inputs)
    for _ in range(k1):
        sim.step(u)
    sim.set_speed(U2)
    while sim.k < round(T / 1e-3):
        sim.step(u)
    np.testing.assert_array_equal(np.array(states[-1].data), sim.x)
    # the same run without the change ends elsewhere
    straight = simulate(conner, U1, T, 1e-3, initial={'alpha': 0.01})
    assert np.abs(straight.x[-1] - sim.x).max() > 1e-4


def test_reset_pause_and_single_step(ros_domain, tmp_path, conner):
    # the freerun /state flood goes to a participant of its own: in the participant that
    # calls the services, it filled the shared-memory port under load and the answers to
    # pause were lost with it, one resend after another for 20 s (1 run in 3 with 4 CPU hogs)
    with Probe(ros_domain) as probe, Probe(ros_domain, 'state_watcher') as watcher:
        states = watcher.subscribe(Float64MultiArray, 'state', DEEP)
        # backend numpy: the reference arithmetic over ROS too (the other tests run 'auto')
        with plant(ros_domain, tmp_path, mode='freerun', start_paused='true',
                   backend='numpy') as p:
            assert watcher.wait_for_publishers('/state', timeout=20.0), p.logs()
            # the plant writes /state only to readers it has matched, and nothing in the
            # watcher's participant tells when that is: step until a state comes, then
            # start over from the initial state
            assert wait_for(lambda: probe.call(Trigger, '/plant_node/step').success and states,
                            20.0, 0.2), p.logs()
            quiet(states)
            assert probe.call(Trigger, '/plant_node/reset').success
            n = len(states)
            for _ in range(3):
                r = probe.call(Trigger, '/plant_node/step')
                assert r.success, r.message
            assert r.message.startswith('step 3,')
            offline = simulate(conner, 17.447, 0.003, 1e-3, initial={'alpha': 0.01},
                               backend='numpy')
            assert wait_for(lambda: len(states) >= n + 3 and
                            np.array_equal(states[-1].data, offline.x[3]), 5.0), \
                (len(states) - n, states[-1].data, offline.x[3])
            np.testing.assert_array_equal(states[-1].data, offline.x[3])
            # running, then reset: back to the initial state exactly
            probe.pause(False)
            assert wait_for(lambda: len(states) > 500, 20.0)
            probe.pause(True)
            quiet(states)                           # the burst published before the pause
            r = probe.call(Trigger, '/plant_node/reset')
            assert r.success
            n = len(states)
            r = probe.call(Trigger, '/plant_node/step')
            assert r.message.startswith('step 1,')
            # one writer's messages arrive in order: what is left of the burst comes first,
            # the step's state last (the quiet wait above is only a heuristic under load)
            assert wait_for(lambda: len(states) > n and np.array_equal(states[-1].data,
                                                                       offline.x[1]), 20.0)
            np.testing.assert_array_equal(states[-1].data, offline.x[1])
            # stepping while running is refused with a reason
            probe.pause(False)
            r = probe.call(Trigger, '/plant_node/step')
            assert not r.success and 'pause' in r.message


def test_a_subscriber_that_joins_a_running_plant_gets_every_per_step_topic(ros_domain,
                                                                          tmp_path):
    # the plant writes parameters, region and /clock only while they have readers
    with Probe(ros_domain) as probe:
        states = probe.subscribe(Float64MultiArray, 'state', DEEP)
        with plant(ros_domain, tmp_path, mode='freerun') as p:
            assert wait_for(lambda: len(states) > 200, 30.0), p.logs()
            params = probe.subscribe(Float64MultiArray, 'nonlinear_parameters', DEEP)
            region = probe.subscribe(Int32, 'region', DEEP)
            clock = probe.subscribe(Clock, '/clock', qos.CLOCK)
            assert wait_for(lambda: min(len(params), len(region), len(clock)) > 100, 20.0), \
                (len(params), len(region), len(clock), p.logs())
            assert np.isfinite(params[-1].data[0]) and region[-1].data in (0, 1, 2)


def test_bad_commands_are_rejected_and_counted(ros_domain, tmp_path):
    with Probe(ros_domain) as probe:
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        cmd = probe.publisher(Float64MultiArray, 'actuator_command', qos.COMMAND)
        gust = probe.publisher(Float64MultiArray, 'gust', qos.COMMAND)
        with plant(ros_domain, tmp_path, mode='realtime', status_period=0.1,
                   stale_command_timeout=0.0) as p:
            assert wait_for(lambda: cmd.get_subscription_count() > 0 and
                            gust.get_subscription_count() > 0, 20.0), p.logs()
            assert wait_for(lambda: status and statuses(status)[-1]['steps'] > 50, 20.0)
            bad = [(cmd, make_array([1.0, 2.0], ['a', 'b'])), (cmd, make_array([np.nan], ['u'])),
                   (cmd, make_array([np.inf], ['u'])),
                   (gust, make_array([1.0, np.nan, 0.0], ['w', 'w_dot', 'w_ddot']))]
            # one at a time: commands are keep-last-1 (only the newest matters)
            for i, (pub, msg) in enumerate(bad, start=1):
                pub.publish(msg)
                assert wait_for(lambda: statuses(status)[-1]['rejected'] >= i, 10.0), p.logs()
            cmd.publish(make_array([0.01], ['flap_moment']))        # a good one
            steps = statuses(status)[-1]['steps']
            assert wait_for(lambda: statuses(status)[-1]['steps'] > steps + 50, 10.0)
            assert p.alive
            assert statuses(status)[-1]['rejected'] == 4
            assert statuses(status)[-1]['state'] == 'running'
        log = p.logs()
        assert 'rejected a message on actuator_command' in log
        assert 'rejected a message on gust' in log
        assert 'Traceback' not in log


@pytest.mark.parametrize('policy, timing', [('catch_up', 'thread'), ('skip', 'thread'),
                                            ('catch_up', 'timer')])
def test_realtime_overrun_policy_after_a_stall(ros_domain, tmp_path, policy, timing):
    # stop the realtime plant's process for 80 ms (a stall such as a VM's): with catch_up it
    # then runs the ~80 steps it owes at once, so its sim time stays on the wall clock and no
    # step is lost; with skip (an rcl timer's behaviour) those periods have no step
    import signal
    with Probe(ros_domain) as probe:
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        with plant(ros_domain, tmp_path, mode='realtime', status_period=0.1,
                   overrun_policy=policy, catch_up_limit=1000, realtime_timing=timing) as p:
            assert wait_for(lambda: status and statuses(status)[-1]['steps'] > 200, 20.0), \
                p.logs()
            before = statuses(status)[-1]
            os.kill(p.proc.pid, signal.SIGSTOP)
            time.sleep(0.08)
            os.kill(p.proc.pid, signal.SIGCONT)
            assert wait_for(lambda: statuses(status)[-1]['steps'] > before['steps'] + 300, 20.0)
            assert p.alive
    s = statuses(status)[-1]
    stall = s['missed_wakeups'] - before['missed_wakeups']
    assert stall >= 60, s                      # the wake-ups the stall took
    # every period since the first wake-up has its step, is counted missed, or passed before
    # the activation (the stepping thread starts with the configuration, paused; a loaded
    # machine can take a few periods to activate) (a status sent before the first wake-up has
    # nothing to count yet). The stepping thread
    # knows the deadline each wake-up serves: exact. An rclpy timer's wake-ups are placed by
    # their time, and two that a loaded executor runs back to back can fall in one period
    # (the second owes nothing): then a few steps fewer, never more
    for st in statuses(status):
        if st['steps'] == 0:
            continue
        owed = st['periods'] + 1 + st['missed_wakeups'] - st['paused_periods']
        if timing == 'thread':
            assert st['steps'] + st['missed'] == owed, st
        else:
            assert 0 <= owed - (st['steps'] + st['missed']) <= 2 + 0.01 * st['periods'], st
    if policy == 'catch_up':
        assert s['caught_up'] - before['caught_up'] >= stall and s['missed'] == 0
    else:
        assert s['caught_up'] == 0 and s['missed'] == s['missed_wakeups'] >= stall


def _rt_priorities(pid):
    """SCHED_FIFO priority of each thread of a process (0: normal scheduling)."""
    out = []
    for tid in os.listdir(f'/proc/{pid}/task'):
        with open(f'/proc/{pid}/task/{tid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        out.append(int(fields[37]) if int(fields[38]) == 1 else 0)   # rt_priority, policy
    return sorted(out)


def test_realtime_stepping_thread_runs_above_the_other_threads(ros_domain, tmp_path):
    with Probe(ros_domain) as probe:
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        with plant(ros_domain, tmp_path, mode='realtime', status_period=0.1,
                   realtime_priority=10) as p:
            assert wait_for(lambda: status and statuses(status)[-1]['steps'] > 50, 20.0), \
                p.logs()
            if 'not permitted' in p.stderr():
                pytest.skip('SCHED_FIFO is not permitted here')
            prio = _rt_priorities(p.proc.pid)
    assert prio[-1] == 11 and prio[:-1] == [10] * (len(prio) - 1), prio


def test_bad_parameter_exits_2_with_message(ros_domain, tmp_path):
    with plant(ros_domain, tmp_path, mode='warp') as p:
        assert wait_for(lambda: not p.alive, 30.0)
    assert p.returncode == 2
    assert 'mode' in p.stderr() and 'warp' in p.stderr()
    assert 'Traceback' not in p.stderr()


def test_lockstep_flutter_suppression_over_topics_matches_offline(ros_domain, tmp_path):
    # the actuated airfoil at 26 m/s (above the open-loop flutter speed) with the LQG law of
    # examples/design_flutter_suppression.py, over ROS in lockstep: bit-identical to offline
    from aeroservo_sim.engine.controllers import load_controller
    from aeroservo_sim.model.schema import load_model
    from aeroservo_sim.testing import SOURCE_ROOT as ROOT
    model_file = os.path.join(ROOT, 'config', 'models', 'conner_actuated.yaml')
    lqg = os.path.join(ROOT, 'config', 'controllers', 'flutter_suppression.yaml')
    model = load_model(model_file)
    T = 1.0
    with Probe(ros_domain) as probe:
        states = probe.subscribe(Float64MultiArray, 'state', DEEP)
        with plant(ros_domain, tmp_path, model=model_file, mode='lockstep', duration=T,
                   speed=26.0, start_paused='true') as p, \
                controller(ros_domain, tmp_path, lqg) as c:
            assert probe.wait_for_publishers('/state', timeout=20.0), p.logs()
            probe.pause(False)
            assert wait_for(lambda: not p.alive, 60.0), p.logs() + c.logs()
            quiet(states)       # the probe may still be taking the backlog
        assert p.returncode == 0, p.logs()
    offline = simulate(model, 26.0, T, 1e-3, initial={'alpha': 0.01},
                       controller=load_controller(lqg, 4, 1, 1e-3))
    np.testing.assert_array_equal(np.array(states[-1].data), offline.x[-1])
    open_loop = simulate(model, 26.0, T, 1e-3, initial={'alpha': 0.01})
    assert np.abs(open_loop.x[-1, 1]) > 2 * np.abs(offline.x[-1, 1])   # it did something


def test_user_class_controller_closes_the_loop_as_offline(ros_domain, tmp_path, conner,
                                                          monkeypatch):
    # a user law named module:Class closes the loop in the controller node exactly as offline
    from aeroservo_sim.testing import TEST_DATA as DATA
    from aeroservo_sim.engine.controllers import load_controller
    monkeypatch.syspath_prepend(DATA)          # the user's module, for the offline run
    env = {'PYTHONPATH': os.pathsep.join([DATA, os.environ.get('PYTHONPATH', '')])}
    T = 1.0
    with Probe(ros_domain) as probe:
        states = probe.subscribe(Float64MultiArray, 'state', DEEP)
        args = ['--ros-args', '-p', 'controller:=user_law:PitchDamper']
        with plant(ros_domain, tmp_path, mode='lockstep', duration=T,
                   start_paused='true') as p, \
                ros_process(python_cmd(module='aeroservo_sim.nodes.controller_node',
                                       args=args), ros_domain, tmp_path, name='ctrl',
                            env=env) as c:
            assert probe.wait_for_publishers('/state', timeout=20.0), p.logs()
            probe.pause(False)
            assert wait_for(lambda: not p.alive, 60.0), p.logs() + c.logs()
            quiet(states)       # the probe may still be taking the backlog
        assert 'user_law:PitchDamper' in c.logs()
    law = load_controller('user_law:PitchDamper', 4, 1, 1e-3)
    offline = simulate(conner, 17.447, T, 1e-3, initial={'alpha': 0.01}, controller=law)
    np.testing.assert_array_equal(np.array(states[-1].data), offline.x[-1])
    open_loop = simulate(conner, 17.447, T, 1e-3, initial={'alpha': 0.01})
    assert not np.array_equal(open_loop.x[-1], offline.x[-1])


def test_disturbance_node_schedules_its_disturbances(ros_domain, tmp_path):
    # delivery schedule (the default): the latched description of every disturbance, for the
    # plant to evaluate at its own steps; nothing streamed
    import json
    with Probe(ros_domain) as probe:
        schedule = probe.subscribe(String, 'disturbance_schedule', qos.METADATA)
        gusts = probe.subscribe(Float64MultiArray, 'gust', DEEP)
        with node_process('disturbance_node', ros_domain, tmp_path, gust_amplitude=0.5,
                          gust_length=12.0, gust_delay=0.2, turbulence='dryden',
                          turbulence_intensity=0.3, seed=7) as d:
            assert wait_for(lambda: schedule, 20.0), d.logs()
            time.sleep(0.5)
    got = json.loads(schedule[-1].data)['disturbances']
    assert got == [{'type': 'gust', 'amplitude': 0.5, 'length': 12.0, 'delay': 0.2},
                   {'type': 'turbulence', 'spectrum': 'dryden', 'intensity': 0.3,
                    'scale_length': 50.0, 'seed': 7}]
    assert not gusts


def test_disturbance_node_publishes_the_gust_at_the_sim_time_of_each_clock(ros_domain,
                                                                          tmp_path):
    # the probe is the /clock source: it publishes a sim time, waits for the gust sample of
    # that time, then the next, so no sample is lost however loaded the machine is; each one
    # must be the core's 1-cosine gust at exactly that time, and nothing runs on wall time
    from aeroservo_sim.engine.disturbances import OneMinusCosineGust
    from aeroservo_sim.nodes.arrays import sim_time_msg
    gust = OneMinusCosineGust(0.5, 6.35, 17.447, 0.2)
    times = np.round(np.concatenate([[0.0, 0.1, 0.19], np.arange(0.2, 0.58, 0.02),
                                     [0.6, 1.0]]), 9)
    with Probe(ros_domain) as probe:
        got = probe.subscribe(Float64MultiArray, 'gust', DEEP)
        clock = probe.publisher(Clock, '/clock', qos.CLOCK)
        with node_process('disturbance_node', ros_domain, tmp_path, use_sim_time='true',
                          gust_amplitude=0.5, gust_delay=0.2, speed=17.447,
                          delivery='stream') as d:
            assert probe.wait_for_publishers('/gust', timeout=20.0), d.logs()
            assert wait_for(lambda: clock.get_subscription_count() >= 1, 20.0), d.logs()
            time.sleep(0.5)                        # on sim time: nothing before the first /clock
            assert len(got) == 0, [m.data for m in got]
            for t in times:
                n = len(got)
                deadline = time.monotonic() + 20.0
                # best effort /clock (as rclpy's TimeSource): publish again until answered
                while len(got) == n and time.monotonic() < deadline:
                    clock.publish(Clock(clock=sim_time_msg(float(t))))
                    wait_for(lambda: len(got) > n, 0.2)
                assert len(got) > n, (t, d.logs())
                want = np.array([float(np.asarray(v)) for v in gust.sample(t)])
                np.testing.assert_allclose(got[-1].data, want, rtol=1e-12, atol=1e-12)
        assert 'Traceback' not in d.stderr()
