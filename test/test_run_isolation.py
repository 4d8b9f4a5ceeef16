"""A run is steered and recorded by its own nodes only (issue 27): two runs on one ROS domain
keep their bags apart, and what comes from outside a run (a latched schedule without a run
id, a schedule of NaN, a message of 10^7 values, a second controller) is kept out, counted
and named, over real DDS with ``aeroservo-sim run``.
"""
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
pytestmark = [pytest.mark.ros, pytest.mark.process]

from std_msgs.msg import Float64MultiArray, String

from aeroservo_sim.nodes import qos
from aeroservo_sim.nodes.arrays import make_array
from aeroservo_sim.testing import SOURCE_ROOT, wait_for
from aeroservo_sim.testing.ros import Probe, isolated_domain, ros_env

CLI = os.path.join(os.path.dirname(sys.executable), 'aeroservo-sim')   # the console script


def _start_run(tmp_path, domain, *args):
    return subprocess.Popen([CLI, 'run', *args], env=ros_env(domain, tmp_path),
                            cwd=SOURCE_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _custom(bag, key):
    import yaml
    with open(os.path.join(bag, 'metadata.yaml')) as f:
        custom = yaml.safe_load(f)['rosbag2_bagfile_information']['custom_data']
    return json.loads(custom[f'aeroservo_sim.{key}'])


def test_two_runs_on_one_domain_record_their_own_graphs_only(tmp_path):
    # the reproduction of issue 27: with ROS_DOMAIN_ID set for both, a 5000-step lockstep run
    # at 17.447 m/s beside a 10 000-step one at 6.453 m/s; bag A held 6947 /sensors and
    # 11 323 /actuator_command, bag B 12 797 and 21 406, and both said succeeded
    from aeroservo_sim.bags.reader import read_bag
    bags = [tmp_path / 'a.bag', tmp_path / 'b.bag']
    with isolated_domain() as domain:
        runs = [_start_run(tmp_path, domain, '--speed', speed, '--duration', duration,
                           '--json', '--record', str(bag))
                for speed, duration, bag in (('17.447', '5.0', bags[0]),
                                             ('6.453', '10.0', bags[1]))]
        outs = [p.communicate(timeout=300) for p in runs]
    summaries = []
    for p, (out, err) in zip(runs, outs):
        assert p.returncode == 0, out + err
        summaries.append(json.loads(out))
    assert summaries[0]['run_id'] != summaries[1]['run_id']
    for summary, bag, steps in zip(summaries, bags, (5000, 10000)):
        assert summary['succeeded'] and summary['status']['steps'] == steps
        b = read_bag(bag)
        # lockstep: every step of every per-step topic, once, and only this run's (the plant
        # waits for its recorder, issue 24; a lockstep resend of a step the controller had
        # not answered is recorded again: the protocol's duplicate, as on every topic)
        every = list(range(steps + 1))
        for key in ('sensors', 'nonlinear_parameters'):
            assert sorted(set(b[key].tags.tolist())) == every, (bag, key)
        # /clock and /region carry no run: the recorder writes its run's own (issue 27)
        assert np.array_equal(np.unique(b['clock'].stamps), np.arange(steps + 1) * 1_000_000)
        assert len(b['region']) + b['region'].duplicates == \
            len(b['nonlinear_parameters']) + b['nonlinear_parameters'].duplicates, bag
        assert set(np.asarray(b['region'].values).ravel().tolist()) <= \
            set(range(len(b.plant_info['regions']))), bag
        # the recording's own account: every step of the plant's topics; a command may be
        # missing (seen: one of 5000-10000 quiet, five under load, at the moment the other
        # graph's nodes matched the controller's writer, also with the controller waiting for
        # its readers' acks: not understood, issue 27); then the bag says so: missed and
        # counted, never complete
        account = b.recording()
        assert account['last_step'] == steps
        assert not any(v for k, v in account['missed'].items() if k != '/actuator_command')
        commands = set(b['actuator_command'].tags.tolist()) & set(range(steps))
        assert account['missed']['/actuator_command'] == steps - len(commands) <= 10, account
        assert account['complete'] is (len(commands) == steps)
        # the commands: only this run's steps (a resent request's answer is there again)
        assert set(b['actuator_command'].tags.tolist()) <= set(range(steps + 1)), bag
        assert b.plant_info['run_id'] == summary['run_id']
        assert all(s['run_id'] == summary['run_id'] for s in b['plant_status'].values)
        # what the recorder kept out is counted and named, in the bag and in the summary
        kept = _custom(bag, 'recorder')['kept_out']
        assert kept == summary['kept_out']['recorder_node']
        other = [s['run_id'] for s in summaries if s is not summary][0]
        assert kept['/sensors']['from'] == {f'run {other}': kept['/sensors']['count']}
        assert kept['/sensors']['count'] > 0
        # the plant took its own controller's commands only
        plant = summary['kept_out']['plant_node']
        assert plant['actuator_command']['from'] == {
            f'run {other}': plant['actuator_command']['count']}, plant


def test_only_the_runs_own_nodes_steer_it(tmp_path):
    # a latched schedule without a run id (today: it replaced the run's, and a run from rest
    # ended divergent, exit 0), one of the run's id with a NaN amplitude, a gust of 10^7
    # values (today: a realtime plant stalled 645 ms) and a second controller's commands
    with isolated_domain() as domain, Probe(domain, name='intruder') as probe:
        info = probe.subscribe(String, 'plant_info', qos.METADATA)
        schedule = probe.publisher(String, 'disturbance_schedule', qos.METADATA)
        schedule.publish(String(data=json.dumps(
            {'disturbances': [{'type': 'gust', 'amplitude': 50.0, 'length': 10.0,
                               'delay': 0.2}]})))
        gust = probe.publisher(Float64MultiArray, 'gust', qos.COMMAND)
        command = probe.publisher(Float64MultiArray, 'actuator_command', qos.COMMAND)
        run = _start_run(tmp_path, domain, '--mode', 'realtime', '--duration', '8.0',
                         '--json', '--gust', '0.5')
        assert wait_for(lambda: info, 120.0), run.stderr.read() if run.poll() else ''
        run_id = json.loads(info[-1].data)['run_id']
        assert wait_for(lambda: gust.get_subscription_count() > 0, 60.0)
        time.sleep(0.5)
        # a second writer: the first one's latched history (depth 1) keeps the foreign
        # schedule for a plant that matches it late (a loaded machine)
        nan_schedule = probe.publisher(String, 'disturbance_schedule', qos.METADATA)
        nan_schedule.publish(String(data=json.dumps(
            {'run_id': run_id, 'disturbances': [{'type': 'gust', 'amplitude': math.nan,
                                                 'length': 10.0, 'delay': 0.1}]})))
        huge = make_array([0.0] * 3, ['w', 'w_dot', 'w_ddot'], run_id=run_id)
        huge.data = [0.0] * 10_000_000
        gust.publish(huge)
        assert wait_for(lambda: command.get_subscription_count() > 0, 60.0)
        # until the run ends: the probe seeing the plant's reader does not mean that the
        # plant's reader knows the probe's writer yet (Fast DDS: one side's endpoint
        # discovery can come a participant announcement period, 3 s, later; seen: none of
        # 20 sent in the first 0.4 s arrived, 41 of 194 sent over 3 s)
        sent = 0
        while run.poll() is None and sent < 2000:
            command.publish(make_array([0.1], ['flap'], run_id='another'))
            sent += 1
            time.sleep(0.02)
        out, err = run.communicate(timeout=120)
    assert run.returncode == 0, out + err
    status = json.loads(out)['status']
    assert status['state'] == 'finished' and status['steps'] == 8000
    kept = status['kept_out_topics']
    assert kept['disturbance_schedule'] == {'count': 1, 'from': {'no run id': 1}}, kept
    # the 80 MB gust: refused before decoding where it arrives (Jazzy's Fast DDS 2 does not
    # always deliver a message that large at all); never taken either way
    assert kept.get('gust', {'from': {'too large': 1}})['from'] == {'too large': 1}, kept
    # (of those sent, the ones after the plant's reader knew the probe)
    assert list(kept['actuator_command']['from']) == ['run another'], (sent, kept)
    assert 1 <= kept['actuator_command']['count'] <= sent, kept
    assert status['rejected'] >= 1                     # the NaN schedule, entry by entry
    assert status['disturbances'] == 1                  # the run's own gust (--gust)
    # (that the 80 MB message, refused before decoding, keeps a realtime plant on time is a
    # timing claim: bench/, not here; CI's loaded machine missed 133 periods in a run that
    # decoded nothing)
