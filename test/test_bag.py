"""Recording (recorder_node) and analysis from bags (aeroservo_sim.bags, ``analyze``).

Real processes over real DDS on an isolated domain (aeroservo_sim.testing.ros).  The graph is
started by hand (plant paused, controller, recorder), and the plant is unpaused once the
recorder reports ``recording`` on its latched ``recorder_status`` topic, so that the bag holds
every step from the first.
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
from aeroservo_sim.testing.ros import Probe, assert_clean_exit, python_cmd, ros_process, wait_for
from aeroservo_sim.testing import SOURCE_ROOT as ROOT
from aeroservo_sim.testing.ros import isolated_domain

SPEED = 17.447
PER_STEP = ('clock', 'sensors', 'nonlinear_parameters', 'region', 'actuator_command')
def _graph(domain, tmp, out, duration, storage='mcap'):
    from aeroservo_sim.nodes.recorder_node import fastdds_environment
    # the recorder's large shared-memory buffers for every node: a starved recorder must not
    # overflow them (see recorder_node)
    env = fastdds_environment()
    plant = ros_process(python_cmd(module='aeroservo_sim.nodes.plant_node', args=[
        '--ros-args', '-p', f'duration:={duration}', '-p', 'start_paused:=true',
        '-p', f'speed:={SPEED}']), domain, tmp, name='plant', env=env)
    ctrl = ros_process(python_cmd(module='aeroservo_sim.nodes.controller_node', args=[
        '--ros-args', '-p', 'use_sim_time:=true']), domain, tmp, name='controller', env=env)
    run = {'mode': 'lockstep', 'duration': duration, 'speed': SPEED, 'start_paused': True}
    # the run parameters exactly as launcher.run_graph passes them (an unquoted JSON object)
    rec = ros_process(python_cmd(module='aeroservo_sim.nodes.recorder_node', args=[
        '--ros-args', '-p', f'output:={out}', '-p', f'storage:={storage}',
        '-p', 'use_sim_time:=true', '-p', f'run_parameters:={json.dumps(run)}']),
        domain, tmp, name='recorder', env=env)
    return plant, ctrl, rec


def _start(probe, procs, timeout=40.0):
    """Wait for the recorder to be matched, then unpause the plant."""
    status = probe.subscribe(String, 'recorder_status', qos.METADATA)
    ok = wait_for(lambda: status and json.loads(status[-1].data)['state'] == 'recording',
                  timeout, 0.05)
    assert ok, '\n'.join(p.logs() for p in procs)
    resp = probe.pause(False)
    assert resp.success


def _analyze(*args):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [
        ROOT, os.environ.get('PYTHONPATH')])))
    return subprocess.run([sys.executable, '-m', 'aeroservo_sim.cli', 'analyze',
                           *map(str, args)], env=env, capture_output=True, text=True, timeout=60)


@pytest.fixture(scope='module')
def lockstep_bag(tmp_path_factory):
    """A 3 s lockstep run recorded to mcap: (bag folder, last plant status, logs folder)."""
    tmp = tmp_path_factory.mktemp('lockstep')
    out = tmp / 'run.bag'
    with isolated_domain() as domain, Probe(domain) as probe:
        pstatus = probe.subscribe(String, 'plant_status', qos.STATUS)
        plant, ctrl, rec = _graph(domain, tmp, out, 3.0)
        with plant as p, ctrl as c, rec as r:
            _start(probe, (p, c, r))
            p.proc.wait(60)
            assert p.returncode == 0, p.logs()
            time.sleep(0.3)   # the recorder drains what is in flight
        assert_clean_exit(r)
        assert_clean_exit(c)
    last = json.loads(pstatus[-1].data)
    assert last['state'] == 'finished'
    return out, last, tmp


_SEGMENT_SIZE = """
import glob, os, rclpy
from std_msgs.msg import Int32
rclpy.init()
node = rclpy.create_node('shm_probe')
node.create_publisher(Int32, 'shm_probe', 1).publish(Int32(data=1))
mine = {line.split()[-1] for line in open('/proc/self/maps')    # fastrtps_*: Fast DDS 2
        if line.split()[-1].startswith(('/dev/shm/fastdds_', '/dev/shm/fastrtps_'))
        and '_port' not in line}
print(max((os.stat(p).st_size for p in mine if os.path.exists(p)), default=0))
"""


def test_the_recorders_fastdds_profile_is_read_by_this_fast_dds(ros_domain):
    # Fast DDS 2 (Jazzy) reads its profile from FASTRTPS_DEFAULT_PROFILES_FILE only, Fast DDS 3
    # (Kilted) from FASTDDS_DEFAULT_PROFILES_FILE: a profile under the other name is ignored
    # without a word, and every node keeps the default 512 kB shared-memory segment (Jazzy
    # lost 121 /clock and 36 /region samples of a loaded 10 s lockstep recording that way).
    # A process given fastdds_environment() maps the profile's 16 MiB segment.
    from aeroservo_sim.nodes.recorder_node import fastdds_environment
    base = {k: v for k, v in os.environ.items() if not k.endswith('DEFAULT_PROFILES_FILE')}
    base.update(ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')

    def segment(env):
        out = subprocess.run([sys.executable, '-c', _SEGMENT_SIZE], env=env, timeout=60,
                             capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        assert 'XMLPARSER' not in out.stderr and 'deprecated' not in out.stderr, out.stderr
        return int(out.stdout.split()[-1])
    profile = fastdds_environment()
    assert len(profile) == 1, profile
    assert segment({**base, **profile}) >= 16 * 2**20
    assert 0 < segment(base) < 16 * 2**20          # the default: what the check tells apart


def test_recorded_lockstep_run_equals_offline_simulation(lockstep_bag):
    from aeroservo_sim.bags.reader import read_bag
    from aeroservo_sim.model.schema import load_model
    from aeroservo_sim.engine.simulate import simulate
    out, last, _ = lockstep_bag
    bag = read_bag(out)
    steps = last['steps']
    assert steps == 3000
    # every per-step topic: one message per step, including step 0 (the initial state)
    for topic in PER_STEP:
        assert len(bag[topic]) == steps + 1, (topic, bag.message_counts)
    assert bag.message_counts['/plant_info'] == 1
    assert bag.message_counts['/plant_status'] >= 1
    model = load_model(os.path.join(ROOT, 'config', 'models', 'conner_freeplay.yaml'))
    # the zero controller in lockstep reproduces the offline run.  The plant's Simulator is the
    # numpy path of simulate(), but its database may come from the cache and simulate() may
    # dispatch to a compiled kernel: compare to 1e-9, not bit for bit (measured: ~4e-15).
    ref = simulate(model, SPEED, 3.0, 1e-3, initial={'alpha': 0.01})
    sensors = bag['sensors']
    assert sensors.channels == list(ref.outputs)
    np.testing.assert_allclose(sensors.t, ref.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sensors.values, ref.y, rtol=0, atol=1e-9)
    np.testing.assert_allclose(bag['nonlinear_parameters'].values[:, 0], ref.v[:, 0],
                               rtol=0, atol=1e-9)
    assert np.array_equal(bag['region'].values, ref.region)
    np.testing.assert_allclose(bag['clock'].values, ref.t, atol=1e-9)
    assert np.all(bag['actuator_command'].values == 0.0)
    # metadata: model hash and run parameters in custom_data, in plant_info, run_parameters
    assert bag.model_hash == model.content_hash
    assert bag.custom_data['aeroservo_sim.model_hash'] == model.content_hash
    assert json.loads(bag.custom_data['aeroservo_sim.run_parameters'])['duration'] == 3.0
    assert bag.plant_info['model_hash'] == model.content_hash
    assert bag.run_parameters == {'mode': 'lockstep', 'duration': 3.0, 'speed': SPEED,
                                  'start_paused': True}
    assert bag.storage == 'mcap' and bag.time_source == 'sim'


def test_analyze_cli_matches_simulate_json(lockstep_bag, tmp_path):
    from aeroservo_sim.analysis.response import summarize
    from aeroservo_sim.model.schema import load_model
    from aeroservo_sim.engine.simulate import simulate
    out, _, _ = lockstep_bag
    png = tmp_path / 'bag.png'
    res = _analyze(out, '--json', '--plot', png)
    assert res.returncode == 0, res.stderr
    got = json.loads(res.stdout)
    model = load_model(os.path.join(ROOT, 'config', 'models', 'conner_freeplay.yaml'))
    want = summarize(simulate(model, SPEED, 3.0, 1e-3, initial={'alpha': 0.01})).as_dict()
    simulate_keys = set(want) | {'speed', 'dt', 'switching', 'events', 'diverged_at'}
    assert simulate_keys <= set(got)
    assert got['regime'] == want['regime']
    assert set(got['rms']) == set(want['rms']) == {'h', 'alpha', 'beta'}
    for name, value in want['rms'].items():
        assert got['rms'][name] == pytest.approx(value, rel=1e-9)
    assert got['frequency'] == pytest.approx(want['frequency'], rel=1e-9)
    assert got['steps'] == want['steps'] == 3000
    assert got['region_switches'] == want['region_switches']
    assert png.stat().st_size > 20000
    # the text form
    res = _analyze(out)
    assert res.returncode == 0 and f'regime: {want["regime"]}' in res.stdout, res.stderr


def test_analyze_cli_rejects_non_bags(tmp_path):
    (tmp_path / 'notabag').mkdir()
    for path, words in ((tmp_path / 'notabag', 'no metadata.yaml'),
                        (tmp_path / 'missing', 'no such bag folder')):
        res = _analyze(path)
        assert res.returncode == 2, res.stderr
        assert 'Traceback' not in res.stderr and words in res.stderr
        assert str(path) in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_corrupt_and_incomplete_bags_are_input_errors(lockstep_bag, tmp_path):
    import shutil
    from aeroservo_sim.bags.reader import read_bag
    from aeroservo_sim.bags.report import analyze_bag
    from aeroservo_sim.inputs.errors import InputError
    out, _, _ = lockstep_bag
    bad = tmp_path / 'truncated'
    shutil.copytree(out, bad)
    mcap = next(bad.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    with pytest.raises(InputError, match='corrupt') as exc:
        read_bag(bad)
    assert str(bad) in str(exc.value)
    # a bag without the sensors topic
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore
    empty = tmp_path / 'nosensors'
    with Writer(empty, version=9) as w:
        w.add_connection('/region', 'std_msgs/msg/Int32',
                         typestore=get_typestore(Stores.ROS2_KILTED))
    with pytest.raises(InputError, match='no sensors topic'):
        analyze_bag(empty)


def test_existing_bag_folder_is_not_overwritten(ros_domain, tmp_path):
    out = tmp_path / 'exists'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    cmd = python_cmd(module='aeroservo_sim.nodes.recorder_node',
                     args=['--ros-args', '-p', f'output:={out}'])
    with ros_process(cmd, ros_domain, tmp_path, name='recorder') as rec:
        assert wait_for(lambda: not rec.alive, 20.0), rec.logs()
    assert rec.returncode == 2, rec.logs()
    assert 'exists already' in rec.stderr() and 'Traceback' not in rec.stderr()
    assert os.listdir(out) == ['keep.txt']


@pytest.mark.parametrize('storage, how', [('mcap', 'sigint_all'), ('sqlite3', 'sigint_all'),
                                          ('mcap', 'plant_killed_then_sigterm')])
def test_interrupted_run_leaves_a_readable_bag(ros_domain, tmp_path, storage, how):
    from aeroservo_sim.bags.reader import read_bag
    from aeroservo_sim.bags.report import analyze_bag
    out = tmp_path / 'cut.bag'
    with Probe(ros_domain) as probe:
        rstatus = probe.subscribe(String, 'recorder_status', qos.METADATA)
        plant, ctrl, rec = _graph(ros_domain, tmp_path, out, 60.0, storage)

        def recorded():        # the recorder's own count: under load it lags the plant's steps
            s = json.loads(rstatus[-1].data) if rstatus else {}
            return s.get('counts', {}).get('/sensors', 0)
        with plant as p, ctrl as c, rec as r:
            _start(probe, (p, c, r))
            assert wait_for(lambda: recorded() > 300, 60.0, 0.05), p.logs() + r.logs()
            if how == 'sigint_all':   # Ctrl-C in a terminal: the whole graph at once
                for proc in (p, c, r):
                    os.killpg(proc.proc.pid, signal.SIGINT)
            else:                     # the plant dies, the recorder is told to stop
                os.killpg(p.proc.pid, signal.SIGKILL)
                p.proc.wait(10)
                os.killpg(r.proc.pid, signal.SIGTERM)
            r.proc.wait(15)
        assert_clean_exit(r)
    assert (out / 'metadata.yaml').is_file()
    bag = read_bag(out)
    assert bag.storage == storage
    n = len(bag['sensors'])
    assert n > 300 and sum(bag.message_counts.values()) > n
    # cut anywhere: the per-step topics differ by at most a step or two
    for topic in PER_STEP:
        assert abs(len(bag[topic]) - n) <= 2, bag.message_counts
    summary = analyze_bag(out)
    assert summary['steps'] >= n - 3 and set(summary['rms']) == {'h', 'alpha', 'beta'}
