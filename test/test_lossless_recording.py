"""Issue 24, items 1 and 2: a lockstep recording holds every step whatever the load (the plant
waits for its recorder's acknowledgements, ``runtime.lockstep.ReaderWait``), and the steps a
realtime recording missed are counted per topic, in the bag's metadata, in ``run``'s summary
and in ``analyze`` (``runtime.recording.StepLedger``).

The logic is tested here without DDS; the runs (marked ``ros`` and ``process``) go through
``aeroservo-sim run`` as a user's would, with four busy loops beside them.
"""
import contextlib
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from aeroservo_sim.runtime.cdr import ArrayEncoder
from aeroservo_sim.runtime.lockstep import ReaderWait
from aeroservo_sim.runtime.recording import StepLedger, step_of

CLI = os.path.join(os.path.dirname(sys.executable), 'aeroservo-sim')   # the console script


# -- the logic, without DDS ----------------------------------------------------------------
def test_the_plant_waits_every_window_steps_and_gives_up_after_a_timeout():
    w = ReaderWait(window=400, timeout=2.0)
    assert not w.due(0)                     # the first request: nothing published yet
    assert not w.due(399) and w.due(400)
    assert w.waited(400, 0.01, True, ['/recorder_node']) is None
    assert not w.due(799) and w.due(800)
    w.skipped(800)                          # no awaited reader matched: no wait, next window
    assert not w.due(1199) and w.due(1200)
    warning = w.waited(1200, 2.0, False, ['/recorder_node'])
    assert '/recorder_node' in warning and 'reader_ack_timeout' in warning
    assert 'may miss steps' in warning
    assert not w.due(1600) and not w.due(10_000)      # given up: never again in this run
    c = w.counters()
    assert (c['waits'], c['timeouts'], c['given_up_at']) == (2, 1, 1200)
    assert c['longest_s'] == 2.0 and c['readers'] == ['/recorder_node']


def test_a_reset_starts_the_window_again():
    w = ReaderWait(window=10, timeout=1.0)
    w.due(0)
    assert w.due(10)
    w.waited(10, 0.0, True)
    assert not w.due(3)                     # step 3 after a reset: a new start
    assert not w.due(12) and w.due(13)


@pytest.mark.parametrize('window, timeout', [(0, 1.0), (10, 0.0), (10, float('nan'))])
def test_a_bad_window_or_timeout_is_refused_and_named(window, timeout):
    with pytest.raises(ValueError, match='reader_ack_window.*reader_ack_timeout'):
        ReaderWait(window, timeout)


def test_step_of_reads_the_tag_of_an_encoded_array():
    enc = ArrayEncoder('a,b', 2, 'r1')
    assert step_of(enc.encode([1.0, 2.0], 1234)) == 1234
    assert step_of(enc.encode([1.0, 2.0])) is None


def _ledger(last, sensors, commands, region, clock, state=None):
    kinds = {'/clock': 'clock', '/sensors': 'tagged', '/region': 'counted',
             '/actuator_command': 'command', '/state': 'tagged'}
    ledger = StepLedger(kinds)
    enc = ArrayEncoder('a', 1, 'r')
    for k in sensors:
        ledger.message('/sensors', enc.encode([0.0], k))
    for k in commands:
        ledger.message('/actuator_command', enc.encode([0.0], k))
    for _ in range(region):
        ledger.message('/region')
    for k in clock:
        ledger.clock('/clock', k * 1_000_000)
    ledger.published.update(t for t in kinds if t != '/state' or state)
    ledger.plant_status(last)
    return ledger.report()


def test_the_ledger_counts_distinct_steps_per_topic():
    # steps 0..9: every sensor (one resent: recorded twice), commands for 0..8
    r = _ledger(9, [0, 0, *range(1, 10)], range(9), 10, range(10))
    assert r['complete'] and r['last_step'] == 9
    assert r['expected'] == {'/clock': 10, '/sensors': 10, '/region': 10,
                             '/actuator_command': 9}
    assert set(r['missed'].values()) == {0} and r['unpublished'] == ['/state']


def test_a_recording_that_lost_steps_is_not_complete():
    r = _ledger(9, [0, 1, 2, 5, 6, 7, 8, 9], [0, 1, 2, 3, 6, 7, 8], 7, range(10))
    assert not r['complete']
    assert r['missed'] == {'/clock': 0, '/sensors': 2, '/region': 3,
                           '/actuator_command': 2}
    assert r['recorded']['/sensors'] == 8


def test_the_last_step_is_the_larger_of_the_status_and_the_tags():
    r = _ledger(5, range(8), range(7), 8, range(8))        # the last status was early
    assert r['last_step'] == 7 and r['complete']
    assert not _ledger(None, [], [], 0, [])['complete']    # nothing: never complete


def test_a_published_state_without_messages_is_missed_whole():
    r = _ledger(3, range(4), range(3), 4, range(4), state=True)
    assert r['missed']['/state'] == 4 and not r['complete']


def test_run_s_summary_says_a_recording_is_incomplete_and_a_wait_given_up(capsys):
    from types import SimpleNamespace
    from aeroservo_sim.cli.common import print_outcome
    account = _ledger(9, [0, 1, 2, 5, 6, 7, 8, 9], range(9), 10, range(10))
    status = {'steps': 9, 'sim_time': 0.009, 'state': 'finished', 'rejected': 0,
              'timeouts': 0, 'reader_waits': {'timeouts': 1, 'given_up_at': 400,
                                              'readers': ['/recorder_node']}}
    print_outcome(SimpleNamespace(succeeded=True, interrupted=False, reason='finished',
                                  status=status, record='/tmp/x.bag', recording=account,
                                  commands=None, log_dir=None))
    out = capsys.readouterr().out
    assert 'recording: INCOMPLETE: steps missed: sensors 2 of 10' in out
    assert 'stopped waiting for /recorder_node at step 400' in out


def test_a_step_set_holds_a_byte_a_step_and_keeps_a_forged_far_tag_apart():
    from aeroservo_sim.runtime.recording import StepSet
    steps = StepSet()
    for k in (0, 1, 1, 5000, -3):
        steps.add(k)
    assert steps.count() == 3 and steps.count(5000) == 2 and steps.max == 5000
    steps.add(10 ** 15)                       # no petabyte array: kept apart
    assert steps.count() == 4 and steps.count(10 ** 6) == 3 and steps.max == 10 ** 15


def test_clock_stamps_are_steps_once_dt_is_known():
    ledger = StepLedger({'/clock': 'clock', '/sensors': 'tagged'})
    ledger.dt_ns = 1e6
    for k in (0, 1, 1, 2):                    # a tick taken twice is one step
        ledger.clock('/clock', k * 1_000_000)
    ledger.message('/sensors', step=2)
    ledger.published.update(('/clock', '/sensors'))
    r = ledger.report()
    assert r['recorded']['/clock'] == 3 and r['missed'] == {'/clock': 0, '/sensors': 2}


def test_an_unknown_kind_is_refused():
    with pytest.raises(ValueError, match='kinds'):
        StepLedger({'/x': 'sometimes'})


# -- runs over DDS --------------------------------------------------------------------------
@contextlib.contextmanager
def _busy_loops(n=4):
    """``n`` busy Python loops beside the test (each ended by its own pid)."""
    procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                              stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
             for _ in range(n)]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
            p.wait()


def _run(tmp_path, *args, timeout=600):
    from aeroservo_sim.testing.ros import ros_env
    env = ros_env(0, tmp_path)
    env.pop('ROS_DOMAIN_ID')                   # run picks a free domain itself
    from aeroservo_sim.testing import SOURCE_ROOT
    done = subprocess.run([CLI, 'run', *args, '--json'], env=env, cwd=SOURCE_ROOT,
                          capture_output=True, text=True, timeout=timeout)
    return done.returncode, done.stdout, done.stderr


def _params(tmp_path, **plant):
    path = tmp_path / 'params.yaml'
    body = ''.join(f'    {k}: {json.dumps(v)}\n' for k, v in plant.items())
    path.write_text(f'/**/plant_node:\n  ros__parameters:\n{body}')
    return str(path)


def _distinct_steps(bag):
    """Distinct steps per recorded per-step topic of a bag read back (``'/sensors'``: ...)."""
    out = {}
    for key, td in bag.topics.items():
        if key == 'clock':
            out[td.topic] = len(np.unique(td.stamps))
        elif key == 'region':
            out[td.topic] = len(td) + td.duplicates
        elif key in ('sensors', 'nonlinear_parameters', 'state', 'actuator_command'):
            k = bag.recording()['last_step'] + (key != 'actuator_command')
            out[td.topic] = len({int(t) for t in td.tags if 0 <= t < k})
    return out


@pytest.mark.ros
@pytest.mark.process
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_lockstep_recording_beside_four_busy_loops_holds_every_step(tmp_path, storage):
    from aeroservo_sim.bags.reader import read_bag
    bag_dir = tmp_path / 'run.bag'
    params = _params(tmp_path, publish_state=True)
    with _busy_loops(4):
        code, out, err = _run(tmp_path, '--mode', 'lockstep', '--duration', '5.0',
                              '--params', params, '--record', str(bag_dir),
                              '--storage', storage)
    assert code == 0, out + err
    summary = json.loads(out)
    status = summary['status']
    assert status['state'] == 'finished' and status['steps'] == 5000
    waits = status['reader_waits']
    assert waits['waits'] >= 5000 // waits['window'] - 1 and waits['timeouts'] == 0
    assert waits['readers'] == ['/recorder_node']
    bag = read_bag(bag_dir)
    n = 5001                                    # steps 0 ... 5000
    # every step, exactly: the distinct steps of each topic, and the messages
    assert len(np.unique(bag['clock'].stamps)) == n
    assert np.allclose(np.unique(bag['clock'].values), np.arange(n) * 0.001)
    for key in ('sensors', 'nonlinear_parameters', 'state'):
        tags = bag[key].tags
        assert sorted(set(tags.tolist())) == list(range(n)), key
    # only the first request can go twice (before any answer, lockstep.first_retry): the
    # repeats of step 0 are the only extra messages, on every topic alike
    repeats = int(np.sum(bag['sensors'].tags == 0)) - 1 + bag['sensors'].duplicates
    for key in ('clock', 'sensors', 'nonlinear_parameters', 'region', 'state'):
        assert len(bag[key]) + bag[key].duplicates == n + repeats, key
    assert sorted(set(bag['actuator_command'].tags.tolist()) & set(range(n - 1))) \
        == list(range(n - 1))
    # the recorder's account says so, in the metadata and in run's summary
    for account in (bag.recording(), summary['recording']):
        assert account['complete'] is True and account['source'] == 'recorder'
        assert account['last_step'] == 5000 and not any(account['missed'].values())
        assert account['expected']['/state'] == n
    assert bag.custom_data['aeroservo_sim.complete'] == 'true'


@pytest.mark.ros
@pytest.mark.process
def test_a_realtime_recording_counts_the_steps_it_missed(tmp_path):
    from aeroservo_sim.bags.reader import read_bag
    bag_dir = tmp_path / 'rt.bag'
    with _busy_loops(4):
        code, out, err = _run(tmp_path, '--mode', 'realtime', '--duration', '3.0',
                              '--params', _params(tmp_path, publish_state=True),
                              '--record', str(bag_dir))
    assert code == 0, out + err
    summary = json.loads(out)
    assert 'reader_waits' not in summary['status']          # realtime never waits
    bag = read_bag(bag_dir)
    account = summary['recording']
    assert account == {**bag.recording(), 'source': 'recorder'}
    assert account['last_step'] >= summary['status']['steps']
    assert set(account['expected']) == {'/sensors', '/nonlinear_parameters', '/region',
                                        '/state', '/actuator_command'}
    recorded = _distinct_steps(bag)
    for topic, expected in account['expected'].items():
        assert account['recorded'][topic] == recorded[topic], topic
        assert account['missed'][topic] == expected - recorded[topic], topic
    lost = any(account['missed'].values())
    assert account['complete'] is (not lost)
    assert bag.custom_data['aeroservo_sim.complete'] == ('false' if lost else 'true')
    # the bag's content says the same (the account of a bag without the recorder's)
    import dataclasses
    bare = dataclasses.replace(bag, custom_data={
        k: v for k, v in bag.custom_data.items() if k != 'aeroservo_sim.recorder'})
    from_content = bare.recording()
    assert from_content['source'] == 'content'
    for key in ('last_step', 'expected', 'recorded', 'missed', 'complete'):
        assert from_content[key] == account[key], key
    # analyze says it
    from aeroservo_sim.testing import SOURCE_ROOT
    shown = subprocess.run([CLI, 'analyze', str(bag_dir)], capture_output=True, text=True,
                           cwd=SOURCE_ROOT, timeout=300)
    assert shown.returncode == 0, shown.stderr
    line = next(x for x in shown.stdout.splitlines() if x.startswith('recording: '))
    assert line.startswith('recording: INCOMPLETE' if lost else 'recording: complete'), line


@pytest.mark.ros
@pytest.mark.process
def test_a_stopped_recorder_is_given_up_on_and_the_run_ends(tmp_path):
    """A recorder that acknowledges nothing (SIGSTOP) holds the plant for reader_ack_timeout
    once, then the plant goes on, counts and says it, and the run finishes.
    """
    from std_msgs.msg import String
    from aeroservo_sim.nodes import qos
    from aeroservo_sim.testing import SOURCE_ROOT, wait_for
    from aeroservo_sim.testing.ros import Probe, isolated_domain, ros_env
    bag_dir = tmp_path / 'stopped.bag'
    with isolated_domain() as domain, Probe(domain) as probe:
        statuses = probe.subscribe(String, 'plant_status', qos.STATUS)
        env = ros_env(domain, tmp_path)
        run = subprocess.Popen(
            [CLI, 'run', '--mode', 'lockstep', '--duration', '20.0', '--domain', str(domain),
             '--params', _params(tmp_path, reader_ack_timeout=1.0), '--record',
             str(bag_dir), '--json'], env=env, cwd=SOURCE_ROOT, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, start_new_session=True)
        stopped = None
        try:
            def running():
                return any(json.loads(m.data).get('steps', 0) > 0 for m in list(statuses))
            assert wait_for(running, 120), 'the run did not start'
            pid = _recorder_pid(run.pid)
            os.kill(pid, signal.SIGSTOP)
            stopped = pid

            def given_up():
                for m in list(statuses):
                    waits = json.loads(m.data).get('reader_waits') or {}
                    if waits.get('timeouts'):
                        return waits
                return None
            waits = wait_for(given_up, 120)
            assert waits, 'the plant never gave up waiting for the stopped recorder'
        finally:
            if stopped:
                os.kill(stopped, signal.SIGCONT)
        out, err = run.communicate(timeout=300)
    assert run.returncode == 0, out + err
    summary = json.loads(out)
    final = summary['status']
    assert final['state'] == 'finished' and final['steps'] == 20000
    assert final['reader_waits']['timeouts'] == 1
    assert final['reader_waits']['given_up_at'] == waits['given_up_at']
    account = summary['recording']
    assert account['complete'] is (not any(account['missed'].values()))


def _recorder_pid(launcher_pid):
    """The pid of the recorder_node child of the ``run`` process ``launcher_pid``."""
    for pid in os.listdir('/proc'):
        if not pid.isdigit():
            continue
        try:
            with open(f'/proc/{pid}/stat') as f:
                ppid = int(f.read().rsplit(')', 1)[1].split()[1])
            with open(f'/proc/{pid}/cmdline', 'rb') as f:
                cmd = f.read()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == launcher_pid and b'recorder_node' in cmd:
            return int(pid)
    raise AssertionError(f'no recorder_node child of {launcher_pid}')
