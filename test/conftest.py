"""Fixtures of the suite, and its markers.

The tiers (the README says which to run when): ``make test-core`` runs what is marked none of
``ros``, ``cluster``, ``process``, ``fuzz`` and ``lint`` (the numerics, in seconds);
``make test`` runs everything. The markers are honest by construction: a test without
``ros``, ``cluster`` or ``process`` that starts a child process, or imports rclpy (and so could
start a DDS participant), fails and says which marker it lacks (:func:`_tier_guard`).
"""
import multiprocessing
import os
import subprocess
import sys

import pytest

from aeroservo_sim.testing import CONNER


#: The tests of ``make test-core`` (AEROSERVO_TIER=core selects them).
CORE_TIER = 'not ros and not cluster and not process and not fuzz and not lint'


#: The markers of tests that may start child processes or DDS participants.
SPAWNING_MARKERS = ('ros', 'cluster', 'process')


def pytest_configure(config):
    config.addinivalue_line('markers', 'ros: needs ROS 2 (rclpy, Fast DDS): nodes over real DDS')
    config.addinivalue_line('markers', 'cluster: starts a Dask cluster (scheduler and workers)')
    config.addinivalue_line('markers', 'process: starts child processes (the CLI, a pool of '
                                       'workers, a network namespace)')
    config.addinivalue_line('markers', 'fuzz: random inputs by the hundred (hypothesis, '
                                       'mutation fuzzing)')
    config.addinivalue_line('markers', 'lint: ruff over the tree (pycodestyle, pyflakes, pep257)')
    if os.environ.get('AEROSERVO_TIER') == 'core' and not config.option.markexpr:
        config.option.markexpr = CORE_TIER
    config.addinivalue_line('markers', 'slow: takes more than ~30 s; runs with AEROSERVO_SLOW=1')
    config.addinivalue_line('markers', 'numba: needs the compiled kernel (numba)')


def _sweep_dead_segments():
    """Sweep the Fast DDS segments of dead processes (nodes that a test or the launcher had to
    SIGKILL leave theirs in /dev/shm: a day of runs left 11 GB), before and after the suite.
    """
    from aeroservo_sim.runtime.shm import sweep_zombie_segments
    sweep_zombie_segments()


def _refuse_children_for_the_whole_run():
    """The core tier starts no child process at all, in fixtures of any scope too."""
    def refuse(*args, **kwargs):
        raise AssertionError('the core tier (make test-core) starts a child process: mark the '
                             'test process, cluster or ros (test/conftest.py)')
    subprocess.Popen._execute_child = refuse
    multiprocessing.process.BaseProcess.start = refuse
    os.fork = os.posix_spawn = refuse


def pytest_sessionstart(session):
    _sweep_dead_segments()
    if os.environ.get('AEROSERVO_TIER') == 'core':
        _refuse_children_for_the_whole_run()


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


@pytest.fixture(autouse=True)
def _tier_guard(request, monkeypatch):
    """Fail a test that starts a child process or imports rclpy without saying so by a marker
    (``ros``, ``cluster`` or ``process``), so that ``make test-core`` never starts one.
    """
    marks = {m.name for m in request.node.iter_markers()}
    if marks & set(SPAWNING_MARKERS):
        yield
        return
    nodeid = request.node.nodeid

    def refuse(*args, **kwargs):
        raise AssertionError(f'{nodeid} starts a child process: mark it process, cluster or '
                             'ros (test/conftest.py)')
    monkeypatch.setattr(subprocess.Popen, '_execute_child', refuse)
    monkeypatch.setattr(multiprocessing.process.BaseProcess, 'start', refuse)
    monkeypatch.setattr(os, 'fork', refuse)
    monkeypatch.setattr(os, 'posix_spawn', refuse)
    had_rclpy = 'rclpy' in sys.modules
    if had_rclpy:       # collected beside the ros tests: a participant starts in Context.init
        import rclpy.context

        def no_participant(*args, **kwargs):
            raise AssertionError(f'{nodeid} starts a DDS participant: mark it ros '
                                 '(test/conftest.py)')
        monkeypatch.setattr(rclpy.context.Context, 'init', no_participant)
    yield
    if not had_rclpy and 'rclpy' in sys.modules:
        pytest.fail(f'{nodeid} imports rclpy: mark it ros (test/conftest.py)')
