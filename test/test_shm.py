"""Fast DDS segments of dead processes (aeroservo_sim.runtime.shm): the sweep removes those
whose lock nobody holds, and nothing else.
"""
import fcntl
import os
import signal
import subprocess
import sys
import time

import pytest

from aeroservo_sim.runtime.shm import SHM_DIR, main, sweep_zombie_segments
from aeroservo_sim.testing import SOURCE_ROOT

pytestmark = [pytest.mark.ros, pytest.mark.process]

HEX = '0123456789abcdef'


def _segment(folder, name, size, age=3600.0):
    for path, n in ((folder / name, size), (folder / f'{name}_el', 0)):
        path.write_bytes(b'\0' * n)
        t = time.time() - age
        os.utime(path, (t, t))
    return folder / name


def test_only_unlocked_old_segments_are_removed(tmp_path):
    dead = _segment(tmp_path, f'fastdds_{HEX}', 4096)
    dead2 = _segment(tmp_path, f'fastrtps_{HEX[::-1]}', 1000)       # Fast DDS 2 (Jazzy)
    alive = _segment(tmp_path, f'fastdds_{"1" * 16}', 2048)
    young = _segment(tmp_path, f'fastdds_{"2" * 16}', 2048, age=1.0)
    others = [tmp_path / 'fastdds_port7411', tmp_path / 'sem.fastdds_port7411_mutex',
              tmp_path / 'unrelated_el', tmp_path / f'fastdds_{HEX}x_el']
    for path in others:
        path.write_bytes(b'x')
    with open(f'{alive}_el', 'rb') as held:                 # a live owner holds its lock
        fcntl.flock(held, fcntl.LOCK_EX)
        out = sweep_zombie_segments(str(tmp_path), min_age=60.0)
    assert sorted(out['removed']) == sorted([dead.name, dead2.name])
    assert out['freed_bytes'] == 4096 + 1000 and out['in_use'] == 2
    for path in (dead, dead2):
        assert not path.exists() and not os.path.exists(f'{path}_el')
    for path in (alive, young, *others):
        assert path.exists(), path
    # and once the owner is gone, the old segment goes too
    assert sweep_zombie_segments(str(tmp_path), min_age=60.0)['removed'] == [alive.name]
    assert sweep_zombie_segments(str(tmp_path / 'missing')) == \
        {'removed': [], 'freed_bytes': 0, 'in_use': 0}


PARTICIPANT = '''
import sys, rclpy
rclpy.init()
node = rclpy.create_node('shm_owner')
print('up', flush=True)
sys.stdin.read()
'''


@pytest.mark.skipif(not os.path.isdir(SHM_DIR), reason=f'no {SHM_DIR}')
def test_a_killed_participant_leaves_its_segment_and_the_sweep_removes_it(ros_domain):
    # real Fast DDS: a live participant's segment is locked and kept; SIGKILL leaves it behind
    # (no destructor ran), and then it is a zombie that the sweep removes
    def segments():
        return {n for n in os.listdir(SHM_DIR)
                if n.startswith(('fastdds_', 'fastrtps_')) and len(n.split('_')[1]) == 16
                and not n.endswith(('_el', '_sl'))}
    before = segments()
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONPATH=SOURCE_ROOT)
    proc = subprocess.Popen([sys.executable, '-c', PARTICIPANT], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, env=env, text=True)
    try:
        assert proc.stdout.readline().strip() == 'up'
        mine = segments() - before
        assert mine, 'the participant made no shared-memory segment'
        assert not set(sweep_zombie_segments(min_age=0.0)['removed']) & mine   # alive: kept
        assert mine <= segments()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    assert mine <= segments()                                  # left behind by the kill
    assert mine <= set(sweep_zombie_segments(min_age=0.0)['removed'])
    assert not mine & segments()


def test_the_module_runs_as_a_command(tmp_path, capsys):
    _segment(tmp_path, f'fastdds_{HEX}', 2_000_000)
    assert main([str(tmp_path)]) == 0
    assert 'removed 1 Fast DDS segments of dead processes (2.0 MB); 0 in use' in \
        capsys.readouterr().out
