"""Test helpers for nodes started as separate processes talking over real DDS (no rclpy in this
module: :mod:`aeroservo_sim.testing.ros` adds the in-test probe node).

Each test gets its own ROS domain (:func:`isolated_domain`; the suite's fixture
``ros_domain``), so tests that run at the same time, or again right after, do not hear each
other; discovery is limited to this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).

* :func:`ros_process` starts ``python -m module`` / a script / ``python -c code`` in that domain,
  logs stdout and stderr to files and always stops it (SIGINT, SIGTERM, SIGKILL).
* :class:`Probe` is an in-test node in a fresh rclpy Context on that domain, spun in a
  background thread, to subscribe, publish, call services and read parameters.
* :func:`wait_for` polls a predicate.

An example test is in :mod:`aeroservo_sim.testing.ros`.
"""
import contextlib
import itertools
import os
import signal
import subprocess
import sys
import time

from ..runtime.domains import reserve_domain
from . import CONNER, SOURCE_ROOT, python_cmd, wait_for


__all__ = [
    'DOMAIN_RANGE', 'RosProcess', 'assert_clean_exit', 'isolated_domain',
    'python_cmd', 'ros_env', 'ros_process', 'wait_for', 'quiet', 'node_process', 'statuses',
    'later_reports',
    'plant_process', 'controller_process', 'paused_at', 'run_cli', 'graph_cli',
]

#: Domain ids handed out to tests (bench/ros_baselines.py uses 60..99; 0 is the default).
DOMAIN_RANGE = range(1, 60)
_counter = itertools.count()


@contextlib.contextmanager
def isolated_domain():
    """Reserve a ROS domain id no other harness user on this machine holds.

    The id starts from a pid- and call-derived offset and is held
    (``runtime.domains.reserve_domain``: an ``flock`` in ``$TMPDIR/aeroservo_ros_domains``)
    until the block exits, so parallel
    pytest runs and back-to-back tests never share a domain.

    Yields
    ------
    int
        A domain id in :data:`DOMAIN_RANGE`.
    """
    start = (os.getpid() * 7 + next(_counter)) % len(DOMAIN_RANGE)
    with reserve_domain(DOMAIN_RANGE, start) as domain_id:
        yield domain_id


#: Variables the PyPI ROS 2 wheels set when an interpreter starts (their libraries on
#: LD_LIBRARY_PATH); a child that runs another venv's interpreter must not inherit them.
#: What the environment of one distribution says that another must not inherit: the wheels'
#: library path and bootstrap flag, and ``ROS_DISTRO`` (a ROS install's setup, or
#: ``make ... ROS_DISTRO=jazzy``, which exports it to the suite).
WHEEL_BOOTSTRAP_VARIABLES = ('LD_LIBRARY_PATH', '_ROS_WHEELS_BOOTSTRAP_COMPLETE', 'ROS_DISTRO')


def ros_env(domain_id, log_dir=None, extra=None, foreign=False):
    """Environment for a child process on ``domain_id``, localhost-only discovery.

    Parameters
    ----------
    domain_id : int
        ROS_DOMAIN_ID of the child.
    log_dir : str or path, optional
        Where rcl writes its log files (ROS_LOG_DIR), instead of ``~/.ros/log``.
    extra : dict, optional
        More variables (override the above).
    foreign : bool
        The child runs another venv's interpreter (another ROS 2 distribution): leave out
        :data:`WHEEL_BOOTSTRAP_VARIABLES`, so that it loads its own libraries.

    Returns
    -------
    dict
    """
    env = dict(os.environ)
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated; conflicts with the discovery range
    for name in WHEEL_BOOTSTRAP_VARIABLES if foreign else ():
        env.pop(name, None)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_STATIC_PEERS='', PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0',
               PYTHONPATH=os.pathsep.join(filter(None, [SOURCE_ROOT, env.get('PYTHONPATH')])))
    if log_dir is not None:
        env['ROS_LOG_DIR'] = os.path.join(str(log_dir), 'ros_log')
    env.update(extra or {})
    return env


class RosProcess:
    """A child process with its output in ``<log_dir>/<name>.out`` / ``.err``.

    Parameters
    ----------
    cmd : list of str
        Command line.
    env : dict
        Environment (see :func:`ros_env`).
    log_dir : str or path
        Folder for the output files.
    name : str
        Base name of the output files.
    """

    def __init__(self, cmd, env, log_dir, name):
        self.cmd, self.env, self.name = cmd, env, name
        os.makedirs(str(log_dir), exist_ok=True)
        self.out_path = os.path.join(str(log_dir), f'{name}.out')
        self.err_path = os.path.join(str(log_dir), f'{name}.err')
        self.proc = None

    def start(self):
        """Start the process in its own session (signals reach only it and its children)."""
        with open(self.out_path, 'wb') as out, open(self.err_path, 'wb') as err:
            self.proc = subprocess.Popen(self.cmd, env=self.env, stdout=out, stderr=err,
                                         stdin=subprocess.DEVNULL, start_new_session=True)
        return self

    @property
    def alive(self):
        """True while the process runs."""
        return self.proc is not None and self.proc.poll() is None

    @property
    def returncode(self):
        """Exit code (negative: killed by that signal), None while running."""
        return self.proc.poll()

    def stdout(self):
        """Everything written to stdout so far."""
        with open(self.out_path, errors='replace') as f:
            return f.read()

    def stderr(self):
        """Everything written to stderr so far (rclpy logging goes here)."""
        with open(self.err_path, errors='replace') as f:
            return f.read()

    def logs(self, tail=3000):
        """The last ``tail`` characters of stdout and stderr, for assertion messages."""
        return (f'--- {self.name} (rc={self.returncode}) stdout:\n{self.stdout()[-tail:]}'
                f'\n--- stderr:\n{self.stderr()[-tail:]}')

    def stop(self, timeout=5.0):
        """SIGINT, then SIGTERM, then SIGKILL the process group; return the exit code.

        Parameters
        ----------
        timeout : float
            Wait after SIGINT [s]; SIGTERM gets 2 s more before SIGKILL.
        """
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0),
                          (signal.SIGKILL, 5.0)):
            if not self.alive:
                break
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(wait)
            except subprocess.TimeoutExpired:
                pass
        return self.proc.wait()


@contextlib.contextmanager
def ros_process(cmd, domain_id, log_dir, *, name='proc', env=None, stop_timeout=5.0,
                foreign=False):
    """Run ``cmd`` on ``domain_id`` for the duration of the block, then stop it.

    Parameters
    ----------
    cmd : list of str
        Command line (see :func:`python_cmd`).
    domain_id : int
        ROS domain of the child.
    log_dir : str or path
        Folder for ``<name>.out``, ``<name>.err`` and rcl's log files.
    name : str
        Name of the output files.
    env : dict, optional
        Extra environment variables.
    stop_timeout : float
        Grace period after SIGINT before escalating [s].
    foreign : bool
        ``cmd`` runs another venv's interpreter (see :func:`ros_env`).

    Yields
    ------
    RosProcess
        Started; stopped (``returncode`` set) after the block.
    """
    proc = RosProcess(cmd, ros_env(domain_id, log_dir, env, foreign), log_dir, name).start()
    try:
        yield proc
    finally:
        proc.stop(stop_timeout)


def assert_clean_exit(proc, codes=(0,)):
    """Assert that a stopped process exited with one of ``codes`` and printed no traceback."""
    assert proc.returncode in codes, proc.logs()
    assert 'Traceback' not in proc.stderr(), proc.logs()


def quiet(received, still=0.3, timeout=20.0):
    """Wait until no more messages arrive in ``received`` for ``still`` seconds (a probe may
    still be taking the backlog of a run that has ended).
    """
    t_end = time.monotonic() + timeout
    n = -1
    while len(received) != n and time.monotonic() < t_end:
        n = len(received)
        time.sleep(still)


def statuses(received):
    """The JSON objects of received ``std_msgs/String`` status messages."""
    import json
    return [json.loads(m.data) for m in list(received)]


def later_reports(received, n=3, timeout=20.0):
    """The next ``n`` status reports (JSON objects) received after this call: what the node
    itself says happened meanwhile, where a test would otherwise sleep and assume (a loaded
    machine can deliver nothing during a sleep, and such a check cannot fail). Raises
    AssertionError if fewer than ``n`` arrive within ``timeout`` seconds.
    """
    import time
    start = len(received)
    deadline = time.monotonic() + timeout
    while len(received) < start + n and time.monotonic() < deadline:
        time.sleep(0.01)
    got = statuses(list(received)[start:start + n])
    assert len(got) == n, f'{len(got)} of {n} status reports within {timeout:g} s'
    return got


def node_process(node, domain_id, log_dir, *, env=None, name=None, **params):
    """:func:`ros_process` of one of the package's nodes with ``-p key:=value`` parameters.

    Parameters
    ----------
    node : {'plant_node', 'controller_node', 'disturbance_node', 'recorder_node'}
    domain_id : int
    log_dir : str or path
    env : dict, optional
        Extra environment variables.
    name : str, optional
        Name of the output files (default: the node's name without ``_node``).
    **params
        Parameter overrides (values as they are written on a command line).
    """
    args = ['--ros-args']
    for key, value in params.items():
        args += ['-p', f'{key}:={value}']
    return ros_process(python_cmd(module=f'aeroservo_sim.nodes.{node}', args=args), domain_id,
                       log_dir, name=name or node.replace('_node', ''), env=env)


def plant_process(domain_id, tmp_path, model=CONNER, **params):
    """The plant node on ``domain_id`` with its database in ``tmp_path`` and the full state
    published (``publish_state``), plus ``params``.
    """
    return node_process('plant_node', domain_id, tmp_path, model=model,
                        database=os.path.join(str(tmp_path), 'db.npz'), publish_state='true',
                        **params)


def controller_process(domain_id, tmp_path, spec, **params):
    """The controller node on ``domain_id`` with the control law ``spec``, plus ``params``."""
    return node_process('controller_node', domain_id, tmp_path, controller=spec, **params)


def paused_at(message):
    """The step of a pause service's answer (``'paused at step 123, t = ...'``)."""
    import re
    return int(re.search(r'step (\d+)', message).group(1))


def run_cli(log_dir, *args, timeout=300, env=None):
    """``aeroservo-sim ARGS`` in an isolated domain of its own (a subprocess); returns the
    ``subprocess.CompletedProcess`` (text output).
    """
    with isolated_domain() as domain_id:
        full = ros_env(domain_id, log_dir, env)
        return subprocess.run([sys.executable, '-m', 'aeroservo_sim.cli', *args], env=full,
                              cwd=SOURCE_ROOT, capture_output=True, text=True, timeout=timeout)


def graph_cli(domain_id, log_dir, *args, timeout=60):
    """``aeroservo-sim ARGS`` on ``domain_id`` (a graph running there: ``pause``, ``step``,
    ``param`` ...), a subprocess; returns the text ``subprocess.CompletedProcess``.
    """
    return subprocess.run([sys.executable, '-m', 'aeroservo_sim.cli', *args],
                          env=ros_env(domain_id, log_dir), cwd=SOURCE_ROOT,
                          capture_output=True, text=True, timeout=timeout)
