"""A run is one graph, and survives other graphs, dead nodes and a stray working directory:
``aeroservo-sim run`` over real DDS, with forged messages, killed nodes and signals.
"""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
pytestmark = pytest.mark.ros

from std_msgs.msg import String

from aeroservo_sim.nodes import qos
from aeroservo_sim.testing import SOURCE_ROOT, wait_for
from aeroservo_sim.testing.ros import Probe, isolated_domain, ros_env

CLI = os.path.join(os.path.dirname(sys.executable), 'aeroservo-sim')   # the console script


def _cli_env(tmp_path, domain=None):
    env = ros_env(domain if domain is not None else 0, tmp_path)
    if domain is None:
        env.pop('ROS_DOMAIN_ID')             # run picks a free domain itself
    return env


def _start_run(tmp_path, *args, domain=None, cwd=None):
    return subprocess.Popen([CLI, 'run', *args], env=_cli_env(tmp_path, domain),
                            cwd=cwd or SOURCE_ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _pids_with(needle):
    """Processes whose command line contains ``needle``."""
    out = []
    for pid in os.listdir('/proc'):
        if not pid.isdigit():
            continue
        try:
            with open(f'/proc/{pid}/cmdline', 'rb') as f:
                cmd = f.read().replace(b'\0', b' ').decode(errors='replace')
        except OSError:
            continue
        if needle in cmd and int(pid) != os.getpid():
            out.append(int(pid))
    return out


def test_two_runs_side_by_side_get_their_own_domains(tmp_path, conner):
    runs = [_start_run(tmp_path, '--speed', str(u), '--duration', '1.0', '--json')
            for u in (6.453, 17.447)]
    outs = [json.loads(p.communicate(timeout=300)[0]) for p in runs]
    assert [p.returncode for p in runs] == [0, 0], outs
    assert outs[0]['domain'] != outs[1]['domain']
    assert [o['status']['speed'] for o in outs] == [6.453, 17.447]
    assert all(o['status']['steps'] == 1000 and o['status']['state'] == 'finished'
               for o in outs)
    assert outs[0]['run_id'] != outs[1]['run_id']


def test_forged_status_and_plant_info_are_ignored_and_named(tmp_path, conner):
    from aeroservo_sim.bags.reader import read_bag
    bag = tmp_path / 'run.bag'
    forged_info = {'run_id': 'forged', 'model': 'forged', 'model_hash': 'f0f0',
                   'dt': 0.001, 'mode': 'lockstep', 'sensors': [{'name': f's{i}'}
                                                                for i in range(7)],
                   'inputs': [{'name': 'u'}], 'lockstep_reliability': 'reliable'}
    with isolated_domain() as domain, Probe(domain, name='forger') as probe:
        status_pub = probe.publisher(String, 'plant_status', qos.STATUS)
        info_pub = probe.publisher(String, 'plant_info', qos.METADATA)
        info_pub.publish(String(data=json.dumps(forged_info)))     # latched, before the run
        # 10 s of lockstep (a few seconds of wall time): long enough for the plant to learn
        # the forger's node name on a loaded machine, not only its endpoints
        run = _start_run(tmp_path, '--domain', str(domain), '--duration', '10.0', '--json',
                         '--record', str(bag))
        forged = {'state': 'finished', 'run_id': 'forged', 'sim_time': 99.0, 'steps': 7,
                  'speed': 1.0, 'region': 'x', 'rejected': 0, 'timeouts': 0}
        t_end = time.monotonic() + 120
        while run.poll() is None and time.monotonic() < t_end:
            status_pub.publish(String(data=json.dumps(forged)))
            time.sleep(0.05)
        out, err = run.communicate(timeout=60)
    assert run.returncode == 0, out + err
    summary = json.loads(out)
    final = summary['status']
    assert final['state'] == 'finished' and final['steps'] == 10000  # the plant's own end
    assert summary['foreign_status'] > 0
    assert any('forger' in p for p in final['foreign_publishers']), final['foreign_publishers']
    b = read_bag(bag)
    assert b.model_hash == conner.content_hash                       # not the forged one
    assert len(b['sensors']) >= 10001 and np.asarray(b['sensors'].values).shape[1] == 4


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_a_complete_run_exits_0_after_a_burst_of_parameter_calls(tmp_path, mode):
    """Issue 27 item 7: a burst of parameter-service calls in flight while the run ends must
    not abort the teardown (seen before: signal 6 from ``executor.shutdown()``, "Failed to
    clear the on new request callback for service"). The calls go on, unanswered ones piling
    up, until the run has ended: every node must still exit 0.
    """
    from rcl_interfaces.msg import Parameter, ParameterValue
    from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
    with isolated_domain() as domain, Probe(domain, name='burster') as probe:
        get = probe.client(GetParameters, '/plant_node/get_parameters')
        listing = probe.client(ListParameters, '/plant_node/list_parameters')
        setting = probe.client(SetParameters, '/plant_node/set_parameters')
        bogus = Parameter(name='no_such_parameter',
                          value=ParameterValue(type=3, double_value=1.0))
        # long enough that the probe finds the plant's services while it runs (a loaded
        # fresh-clone run: a 3 s lockstep run, 1-2 s of wall time since the plant no longer
        # waits a heartbeat at its end, was over before the probe discovered them)
        run = _start_run(tmp_path, '--domain', str(domain), '--mode', mode,
                         '--duration', '30.0' if mode == 'lockstep' else '5.0', '--json')
        found, t_found = False, time.monotonic() + 120
        while not found and run.poll() is None and time.monotonic() < t_found:
            found = get.wait_for_service(timeout_sec=0.5)
        assert found, ('the plant never offered its services' if run.poll() is None else
                       f'the run ended before its services were discovered: {run.returncode}')
        calls, t_end = 0, time.monotonic() + 240
        while run.poll() is None and time.monotonic() < t_end:
            for _ in range(20):
                get.call_async(GetParameters.Request(names=['speed']))
                listing.call_async(ListParameters.Request())
                setting.call_async(SetParameters.Request(parameters=[bogus]))
                calls += 3
            time.sleep(0.002)
        out, err = run.communicate(timeout=120)
    assert calls > 1000
    assert run.returncode == 0, err[-3000:]
    summary = json.loads(out)
    assert summary['succeeded'] and summary['status']['state'] == 'finished'
    assert set(summary['exit_codes'].values()) == {0}, summary['exit_codes']
    assert 'Failed to clear' not in err


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_a_killed_recorder_leaves_a_readable_bag(tmp_path, mode):
    # SIGKILL of the recorder mid-run: the run says so (non-zero), and the bag is rebuilt
    # from the recorder's last checkpoint (every 0.5 s): rosbags reads it, and at most the
    # last second is lost
    from aeroservo_sim.bags.reader import read_bag
    bag = tmp_path / f'{mode}.bag'
    with isolated_domain() as domain, Probe(domain) as probe:
        rec_status = probe.subscribe(String, 'recorder_status', qos.METADATA)
        duration = '30.0' if mode == 'realtime' else '1000.0'
        run = _start_run(tmp_path, '--domain', str(domain), '--mode', mode, '--duration',
                         duration, '--json', '--record', str(bag))

        def counts():
            if not rec_status:
                return 0
            s = json.loads(rec_status[-1].data)
            return s['counts'].get('/sensors', 0) if s['state'] == 'recording' else 0
        assert wait_for(lambda: counts() > 2000, 120.0), run.stderr.read() if run.poll() else ''
        before = counts()
        time.sleep(1.2)                    # recorded 1.2 s before the kill: checkpointed
        recorders = [p for p in _pids_with(str(bag)) if p in _pids_with('recorder_node')]
        assert len(recorders) == 1
        recorder = recorders[0]
        os.kill(recorder, signal.SIGKILL)
        out, err = run.communicate(timeout=120)
    assert run.returncode == 1, out + err
    summary = json.loads(out)
    assert 'recorder_node was killed by signal 9' in summary['reason']
    assert summary['recovered'] and summary['record'] == str(bag), summary['reason']
    b = read_bag(bag)
    n = len(b['sensors'])
    assert n >= before, (n, before)
    assert (bag / f'{bag.name}.mcap.incomplete').exists()
    assert b.custom_data.get('aeroservo_sim.recovered') == 'true'
    assert b.plant_info and b.plant_info['model'] == 'conner_freeplay'


def test_a_killed_plant_is_named_and_the_run_fails(tmp_path):
    with isolated_domain() as domain, Probe(domain) as probe:
        status = probe.subscribe(String, 'plant_status', qos.STATUS)
        run = _start_run(tmp_path, '--domain', str(domain), '--mode', 'realtime',
                         '--duration', '30', '--json')
        assert wait_for(lambda: status and json.loads(status[-1].data)['steps'] > 500, 120.0)
        pids = [p for p in _pids_with('aeroservo_sim.nodes.plant_node')
                if f'ROS_DOMAIN_ID={domain}' in open(f'/proc/{p}/environ', 'rb').read()
                .replace(b'\0', b' ').decode(errors='replace')]
        assert len(pids) == 1
        os.kill(pids[0], signal.SIGKILL)
        out, err = run.communicate(timeout=120)
    assert run.returncode == 1
    assert 'plant_node was killed by signal 9' in json.loads(out)['reason']


@pytest.mark.parametrize('sig, code', [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_or_sighup_to_run_stops_every_node_and_closes_the_bag(tmp_path, sig, code):
    bag = tmp_path / 'signal.bag'
    with isolated_domain() as domain, Probe(domain) as probe:
        rec_status = probe.subscribe(String, 'recorder_status', qos.METADATA)
        plant_status = probe.subscribe(String, 'plant_status', qos.STATUS)
        run = _start_run(tmp_path, '--domain', str(domain), '--mode', 'realtime',
                         '--duration', '60', '--record', str(bag))
        assert wait_for(lambda: rec_status and json.loads(rec_status[-1].data)['state']
                        == 'recording', 120.0)
        # the run has started (the plant stepping), not just the graph: a signal before the
        # start leaves no bag by design (seen under load: the resume had not been answered)
        assert wait_for(lambda: plant_status and json.loads(plant_status[-1].data)['state']
                        == 'running' and json.loads(plant_status[-1].data)['steps'] > 0,
                        120.0)
        time.sleep(1.0)
        run.send_signal(sig)
        run.communicate(timeout=60)
    assert run.returncode == code
    assert not _pids_with(str(bag)), 'a node outlived the run'
    assert wait_for(lambda: not [p for p in _pids_with('aeroservo_sim.nodes.')
                                 if f'ROS_DOMAIN_ID={domain}' in open(
                                     f'/proc/{p}/environ', 'rb').read().replace(
                                     b'\0', b' ').decode(errors='replace')], 10.0)
    assert (bag / 'metadata.yaml').exists()                # closed, not recovered
    assert not (bag / f'{bag.name}.mcap.incomplete').exists()


def test_nodes_do_not_import_from_the_working_directory(tmp_path):
    # a yaml.py in the folder a user runs from is not executed by the nodes (nor the CLI)
    marker = tmp_path / 'executed'
    (tmp_path / 'yaml.py').write_text(f'open({str(marker)!r}, "w").write("x")\n'
                                      'raise ImportError("not the real yaml")\n')
    run = _start_run(tmp_path, '--duration', '0.3', '--json', cwd=str(tmp_path))
    out, err = run.communicate(timeout=300)
    assert run.returncode == 0, out + err
    assert not marker.exists()


def test_this_fast_dds_has_no_security_plugins(tmp_path):
    # what the README says: SROS2 is the answer on an untrusted network, and these PyPI
    # builds of Fast DDS cannot do it
    keystore = tmp_path / 'keystore'
    (keystore / 'enclaves' / 'x').mkdir(parents=True)
    env = dict(ros_env(99, tmp_path), ROS_SECURITY_KEYSTORE=str(keystore),
               ROS_SECURITY_ENABLE='true', ROS_SECURITY_STRATEGY='Enforce')
    p = subprocess.run([sys.executable, '-c', 'import rclpy; rclpy.init(args=["--ros-args", '
                        '"--enclave", "/x"]); rclpy.create_node("s")'],
                       env=env, capture_output=True, text=True, timeout=60)
    if p.returncode == 0:
        pytest.skip('this Fast DDS has its security plugins')
    assert "doesn't have the security libraries" in p.stderr, p.stderr
