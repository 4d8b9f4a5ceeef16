"""Fixtures of the suite, and its markers: ``ros`` (real rclpy and DDS in separate processes;
skipped where rclpy is missing) and ``slow``.
"""
import os

import pytest

from aeroservo_sim.testing import CONNER


def pytest_configure(config):
    config.addinivalue_line('markers', 'ros: needs ROS 2 (rclpy, Fast DDS): nodes over real DDS')
    config.addinivalue_line('markers', 'slow: takes more than ~30 s; runs with AEROSERVO_SLOW=1')
    config.addinivalue_line('markers', 'numba: needs the compiled kernel (numba)')


def _sweep_dead_segments():
    """Sweep the Fast DDS segments of dead processes (nodes that a test or the launcher had to
    SIGKILL leave theirs in /dev/shm: a day of runs left 11 GB), before and after the suite.
    """
    from aeroservo_sim.runtime.shm import sweep_zombie_segments
    sweep_zombie_segments()


def pytest_sessionstart(session):
    _sweep_dead_segments()


def pytest_sessionfinish(session, exitstatus):
    _sweep_dead_segments()


@pytest.fixture(scope='session')
def conner():
    """The shipped Conner freeplay model."""
    from aeroservo_sim.model.schema import load_model
    return load_model(CONNER)


@pytest.fixture
def ros_domain():
    """An isolated ROS domain id for one test (held until the test ends)."""
    pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
    from aeroservo_sim.testing.ros import isolated_domain
    with isolated_domain() as domain_id:
        yield domain_id


@pytest.fixture(scope='module')
def gain_file(tmp_path_factory):
    """A controller file of :data:`aeroservo_sim.testing.GAIN`."""
    from aeroservo_sim.testing import GAIN
    path = tmp_path_factory.mktemp('ctrl') / 'gain.yaml'
    path.write_text(f'type: gain\nG: {GAIN}\n')
    return str(path)


def pytest_collection_modifyitems(config, items):
    """Tests marked slow run only with AEROSERVO_SLOW=1 (see the README)."""
    if os.environ.get('AEROSERVO_SLOW'):
        return
    skip = pytest.mark.skip(reason='slow: set AEROSERVO_SLOW=1 to run')
    for item in items:
        if 'slow' in item.keywords:
            item.add_marker(skip)
