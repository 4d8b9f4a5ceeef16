"""Launch the node graph as separate processes where ``ros2 launch`` is not available.

:class:`NodeProcesses` starts plant_node, controller_node and disturbance_node (and optionally
the recorder) with ``python -m``; :class:`StatusWatcher` follows the plant's status from a small
in-process node; :func:`run_graph` is one whole run as ``aeroservo-sim run`` and ``demo`` make
it: start, wait until connected, release the paused plant, follow it to its end, stop
everything cleanly (SIGINT, then SIGTERM, then SIGKILL), and report a :class:`RunOutcome`.
"""
import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from .. import defaults
from ..inputs.errors import InputError
from ..runtime import startup
from ..runtime.domains import reserve_domain
from ..runtime.parameters import NODE_PARAMETERS
from ..runtime.runs import RunFilter, new_run_id
from ..vocabulary import CUSTOM_PREFIX, END_STATES

__all__ = ['NodeProcesses', 'StatusWatcher', 'RunRequest', 'RunOutcome', 'run_graph',
           'wait_for_run', 'check_params_file', 'namespace_of', 'NODES']

NODES = {
    'plant_node': 'aeroservo_sim.nodes.plant_node',
    'controller_node': 'aeroservo_sim.nodes.controller_node',
    'disturbance_node': 'aeroservo_sim.nodes.disturbance_node',
    'recorder_node': 'aeroservo_sim.nodes.recorder_node',
}


#: The prefix of an rclpy log line: ``[ERROR] [1712345678.123456789] [controller_node]: ``.
_ROS_LOG_PREFIX = re.compile(r'^\[(ERROR|FATAL)\] \[[0-9.]+\] \[[^\]]*\]: ')

#: Seconds a node has after SIGINT to exit by itself before the launcher escalates (SIGTERM,
#: then SIGKILL). A node bounds its own teardown well within it
#: (:data:`aeroservo_sim.nodes.spin.TEARDOWN_LIMIT_S` per part, and a backstop), so that on a
#: loaded machine its close (a recorder's bag) and the DDS teardown still fit.
STOP_GRACE_S = 20.0

#: The lines a node's log holds when its bounded teardown ended it
#: (:func:`aeroservo_sim.nodes.spin._bounded`): its own watchdog's message, or faulthandler's
#: header ("Timeout (0:00:07)!") before the stacks it dumps.
_TEARDOWN_EXPIRED = re.compile(r'^(\[[^\]]+\] .* did not end within [0-9.]+ s: exiting without it'
                               r'|Timeout \([0-9:.]+\)!)')


def namespace_of(text):
    """A ROS namespace as ``/a/b`` ('' for none); InputError for an invalid one."""
    import re
    text = (text or '').strip()
    if text in ('', '/'):
        return ''
    ns = '/' + text.strip('/')
    if not re.fullmatch(r'(/[A-Za-z_][A-Za-z0-9_]*)+', ns) or '__' in ns:
        raise InputError('a namespace is one or more names of letters, digits and _, each '
                         f'starting with a letter or _, separated by /; got {text!r}',
                         '--namespace')
    return ns


def _ros_value(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_ros_value(v) for v in value) + ']'
    if isinstance(value, str):
        return json.dumps(value)      # rcl reads -p values as YAML: a JSON string is one
    return repr(value)


class NodeProcesses:
    """The processes of one run.

    Parameters
    ----------
    overrides : dict
        ``{node_name: {parameter: value}}`` passed as ``-p name:=value``.
    params_file : str, optional
        A ``ros__parameters`` YAML passed to every node.
    nodes : sequence of str
        Which nodes to start.
    log_dir : str, optional
        Folder for each node's stdout/stderr (default: inherit the terminal).
    env : dict, optional
        Extra environment (e.g. ROS_DOMAIN_ID).
    namespace : str, optional
        Namespace of every node (``-r __ns:=/NS``); ``/clock`` is remapped to ``/NS/clock``
        too, so that graphs in several namespaces of one domain keep their sim times apart.

    Every node's output goes to ``<log_dir>/<node>.log`` (a temporary folder without
    ``log_dir``, removed after a clean run): the run's terminal shows its progress, and a
    node that fails is named with its first error line (:meth:`describe_exit`).
    """

    def __init__(self, overrides, params_file=None, nodes=('plant_node', 'controller_node',
                                                           'disturbance_node'),
                 log_dir=None, env=None, namespace=''):
        import tempfile
        self.overrides = overrides
        self.params_file = params_file
        self.nodes = list(nodes)
        self.own_logs = log_dir is None      # a temporary folder, removed after a clean run
        self.log_dir = log_dir or tempfile.mkdtemp(prefix='aeroservo_run_')
        self.env = dict(os.environ, **(env or {}))
        self.env['PYTHONSAFEPATH'] = '1'    # python -m without the working directory first
        self.namespace = namespace_of(namespace)
        self.procs = {}
        self.started = False                 # the plant was released (wait_for_run)
        self.forced = {}                     # {name: signal name} of the nodes stop() forced
        self.interrupted = set()             # the nodes sent their SIGINT (once each)
        self._logs = []

    def command(self, name):
        cmd = [sys.executable, '-m', NODES[name], '--ros-args']
        if self.namespace:
            cmd += ['-r', f'__ns:={self.namespace}', '-r', f'/clock:={self.namespace}/clock']
        if self.params_file:
            cmd += ['--params-file', self.params_file]
        for key, value in (self.overrides.get(name) or {}).items():
            cmd += ['-p', f'{key}:={_ros_value(value)}']
        return cmd

    def log_path(self, name):
        return os.path.join(self.log_dir, f'{name}.log')

    def start(self):
        os.makedirs(self.log_dir, exist_ok=True)
        for name in self.nodes:
            out = open(self.log_path(name), 'w')
            self._logs.append(out)
            self.procs[name] = subprocess.Popen(
                self.command(name), env=self.env, stdout=out, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, start_new_session=True)
            startup.mark('launcher', f'spawned {name} {self.procs[name].pid}')
        return self

    def first_error(self, name):
        """The first line of a node's log that reports an error (its one-line InputError,
        the last line of a traceback, an rclpy [ERROR]), or ''.
        """
        try:
            with open(self.log_path(name), errors='replace') as f:
                lines = [line.rstrip() for line in f]
        except OSError:
            return ''
        if any(line.startswith('Traceback') for line in lines):
            tail = [line for line in lines if line and not line.startswith(' ')]
            return tail[-1] if tail else ''
        logged = [line for line in lines if line.startswith(('[ERROR]', '[FATAL]'))]
        for line in logged + lines:
            if 'error' in line.lower() or '[FATAL]' in line:
                # without rclpy's '[ERROR] [stamp] [node]: ' (the node is named already)
                return _ROS_LOG_PREFIX.sub('', line.strip(), count=1)
        return ''

    def describe_exit(self, name):
        """``'plant_node exited with status 2: <its first error line>'`` and the like."""
        code = self.procs[name].poll()
        how = (f'was killed by signal {-code}' if code is not None and code < 0 else
               f'exited with status {code}')
        error = self.first_error(name)
        return f'{name} {how}' + (f': {error}' if error else '')

    def cleanup(self, keep=False):
        """Remove the temporary log folder unless ``keep`` (a failed run keeps its logs)."""
        import shutil
        if self.own_logs and not keep:
            shutil.rmtree(self.log_dir, ignore_errors=True)

    def alive(self, name):
        p = self.procs.get(name)
        return p is not None and p.poll() is None

    def stop(self, timeout=None, first=None):
        """SIGINT every process (``first`` before the others), escalate if it lingers.

        Each node has ``timeout`` s (:data:`STOP_GRACE_S`) to exit by itself; one that does
        not gets SIGUSR1 first (a node's faulthandler writes every thread's stack to its log:
        where it hung), then SIGTERM and SIGKILL. The nodes forced so are in ``forced``.
        """
        timeout = STOP_GRACE_S if timeout is None else timeout
        order = ([first] if first in self.procs else []) + \
            [n for n in self.procs if n != first]
        for name in order:
            self.interrupt(name)
            if name == first:
                self._wait(name, timeout)
        for name in order:
            if not self._wait(name, timeout):
                self.forced[name] = 'SIGUSR1'    # (what ends a node without faulthandler)
                self._signal(name, signal.SIGUSR1, group=False)
                if self._wait(name, 0.5):
                    continue
                self.forced[name] = 'SIGTERM'
                self._signal(name, signal.SIGTERM)
                if not self._wait(name, 3.0):
                    self.forced[name] = 'SIGKILL'
                    self._signal(name, signal.SIGKILL)
                    self._wait(name, 3.0)
        for f in self._logs:
            f.close()
        return {name: p.returncode for name, p in self.procs.items()}

    def teardown_note(self, name, grace=None):
        """Why a node's end after a complete run was not its own clean exit, or None: the
        launcher forced it (it did not exit within the grace), or its bounded teardown ended
        it (:func:`aeroservo_sim.nodes.spin._bounded`).
        """
        grace = STOP_GRACE_S if grace is None else grace
        if name in self.forced:
            return (f'{name} did not exit within {grace:g} s of SIGINT and was stopped with '
                    f'{self.forced[name]}')
        try:
            with open(self.log_path(name), errors='replace') as f:
                expired = next((line.strip() for line in f
                                if _TEARDOWN_EXPIRED.match(line)), None)
        except OSError:
            return None
        if expired is None:
            return None
        code = self.procs[name].returncode
        if expired.startswith('Timeout'):
            return (f'{name} hung in its teardown and was ended by its watchdog (status '
                    f'{code}; the stacks are in its log)')
        return f'{name}: {expired.split("] ", 1)[-1]}'

    def interrupt(self, name):
        """SIGINT to a node, once: a second one, arriving while its Python interpreter
        finalises (its handlers back to the default), would kill it (status -2).
        """
        if name in self.procs and name not in self.interrupted:
            self.interrupted.add(name)
            self._signal(name, signal.SIGINT)

    def _signal(self, name, sig, group=True):
        p = self.procs[name]
        if p.poll() is None:
            try:
                if group:
                    os.killpg(p.pid, sig)
                else:
                    os.kill(p.pid, sig)
            except ProcessLookupError:
                pass

    def wait(self, name, timeout):
        """Wait up to ``timeout`` s for a process to exit by itself."""
        return self._wait(name, timeout)

    def _wait(self, name, timeout):
        try:
            self.procs[name].wait(timeout)
            return True
        except subprocess.TimeoutExpired:
            return False


class StatusWatcher:
    """Follows ``plant_status`` and ``recorder_status`` (JSON) from an in-process node, and
    releases the paused plant through its ``pause`` service.

    ``info`` is the run's latched ``plant_info`` (the plant is configured: model, database
    and services are up; it arrives however late the watcher matches, where the volatile
    status comes every ``status_period``); ``changed`` is set by every message of the run
    (:meth:`wait_for_message`), so that the launcher waits on messages, not on a poll.
    """

    def __init__(self, namespace='', domain_id=None, run_id=''):
        from std_msgs.msg import String
        from std_srvs.srv import SetBool
        from ..nodes import qos
        from ..nodes.background import BackgroundNode
        self._bg = BackgroundNode('aeroservo_sim_run', domain_id)
        node = self._bg.node
        self.runs = RunFilter(run_id)        # statuses of another run are counted, not used
        self.latest = None
        self.recorder = None
        self.info = None
        self.received = threading.Event()
        self.changed = threading.Event()
        ns = namespace_of(namespace)
        node.create_subscription(String, f'{ns}/plant_status', self._on_status, qos.STATUS)
        node.create_subscription(String, f'{ns}/recorder_status', self._on_recorder,
                                 qos.METADATA)
        node.create_subscription(String, f'{ns}/plant_info', self._on_info,
                                 qos.METADATA_READER)
        self._SetBool = SetBool
        # the run's own pause service (named by the run: nodes.run_services)
        from ..nodes.run_services import run_service
        self._pause = node.create_client(SetBool, run_service(f'{ns}/plant_node', run_id, 'pause')
                                         if run_id else f'{ns}/plant_node/pause')

    def _on_recorder(self, msg):
        try:
            recorder = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(recorder, dict) and recorder.get('run_id') in (self.runs.run_id, None):
            self.recorder = recorder
            self.changed.set()

    def _on_info(self, msg):
        try:
            info = json.loads(msg.data)
        except ValueError:
            return
        # only this run's plant (the run id is always given by run_graph; the status filter
        # counts the foreign ones)
        if isinstance(info, dict) and self.runs.run_id and info.get('run_id') == self.runs.run_id:
            self.info = info
            self.changed.set()

    def _on_status(self, msg):
        try:
            status = json.loads(msg.data)
            run_id = status.get('run_id')
        except (ValueError, AttributeError):
            return
        if not self.runs.accept(run_id, 1):
            return
        self.latest = status
        self.received.set()
        self.changed.set()

    @property
    def plant_up(self):
        """The run's plant is configured: its latched description or a status of its run
        arrived (whichever first: a latched sample reaches a reader that matched after it was
        written only at the writer's next heartbeat, Fast DDS: up to 3 s, measured 1.6-2 s;
        the status comes every ``status_period``). Not the pause service: on a domain and
        namespace shared with another graph the service seen may be the other plant's (a run
        then released the other graph's plant and never its own).
        """
        return self.info is not None or self.latest is not None

    def wait_for_message(self, timeout):
        """Block until the next message of the run (or ``timeout`` s); clear the event."""
        self.changed.wait(timeout)
        self.changed.clear()

    def resume(self, timeout=30.0, resend=0.5):
        """Unpause the plant (started paused so that nothing is missed); True on success.

        The request goes again every ``resend`` s without an answer (unpausing is
        idempotent): a service is "available" as soon as the client sees it, possibly before
        the plant has matched the client's response reader, and that first answer is lost.
        No request goes again once a status says the plant runs: a resend must not undo a
        pause that the run's schedule made in the meantime.
        """
        from ..nodes.background import call_service

        def running():
            status = self.latest or {}
            return status.get('state') not in (None, 'paused') or status.get('steps', 0) > 0
        response = call_service(self._pause, self._SetBool.Request(data=False), timeout,
                                resend, done=running)
        return response is True or (response is not None and response.success)

    def stop_following_status(self):
        """Unsubscribe from ``plant_status`` (the run's end status is here).

        The plant's last act is to wait until every reader of its status acknowledged it
        (``PlantPublishers.flush``); a reader acknowledges at the writer's next heartbeat
        (Fast DDS: every 3 s; measured 2.5 s of a 1 s run's wall time). A reader that leaves
        is waited for no longer: the plant exits at once.
        """
        node = self._bg.node
        for sub in list(node.subscriptions):
            if sub.topic_name.rsplit('/', 1)[-1] == 'plant_status':
                try:
                    node.destroy_subscription(sub)
                except Exception:  # noqa: BLE001 - gone with the context already
                    pass

    def close(self):
        self._bg.close()


def wait_for_run(graph, watcher, duration, progress=None, connect_timeout=60.0,
                 disturbances=0, first_status=False):
    """Wait until the plant is up (its latched ``plant_info``, or a status), unpause it, then
    block until it finishes, diverges, stops or exits, or another node dies; return the last
    status and the reason (which names the node and its first error line when one exits
    before its time). Each wait wakes on the watcher's messages (and every 50 ms to see
    whether a node died), not on a fixed poll.

    ``first_status``: wait for the plant's first status instead (``status_period`` after it
    is up). A lockstep plant waits for its controller by itself; a realtime one steps
    whether or not a controller is connected, and this wait leaves the controller that
    long to connect before the first steps, as before the start was made faster.
    """
    t0 = time.monotonic()

    def dead():
        return next((n for n in graph.nodes if not graph.alive(n)), None)

    def until(ready, why, poll=0.05):
        """None once ``ready()``, else why not: a node died, or ``why`` (timed out)."""
        while True:
            watcher.changed.clear()          # (before the test: a message now wakes the wait)
            if ready():
                return None
            if dead():
                return f'{graph.describe_exit(dead())} before the run started'
            if time.monotonic() - t0 > connect_timeout:
                return why
            watcher.changed.wait(poll)
    failed = until(lambda: watcher.latest is not None if first_status else watcher.plant_up,
                   f'no status from plant_node within {connect_timeout:.0f} s')
    if failed:
        return watcher.latest, failed
    startup.mark('launcher', 'first status')
    if 'recorder_node' in graph.procs:
        failed = until(lambda: (watcher.recorder or {}).get('state') == 'recording',
                       'recorder_node not ready')
    if disturbances and not failed:     # the disturbance schedule, before the first step
        failed = until(lambda: (watcher.latest or {}).get('disturbances', 0) >= disturbances,
                       'the plant did not get the disturbance schedule')
    if failed:
        return watcher.latest, failed
    startup.mark('launcher', 'resume')
    if not watcher.resume():
        if dead():
            return watcher.latest, f'{graph.describe_exit(dead())} before the run started'
        return watcher.latest, 'could not start the plant (pause service)'
    startup.mark('launcher', 'resumed')
    graph.started = True
    last_print = 0.0
    while True:
        status = watcher.latest
        if status is not None and status['state'] in END_STATES:
            startup.mark('launcher', f'end status {status["state"]}')
            # the plant's last act waits until its readers acknowledged its last messages,
            # which a reader does at the writer's next heartbeat (Fast DDS: every 3 s; 2.5 s
            # of a 1 s run's wall time). The watcher, the controller and the disturbance node
            # need none of them: they leave (a reader that leaves is not waited for), and the
            # plant exits at once. With a recorder the controller and the disturbance node
            # stay until the recording is complete (their last messages may still be on the
            # way to it); a recorder and other readers are waited for as before.
            watcher.stop_following_status()
            if 'recorder_node' not in graph.procs:
                for name in ('controller_node', 'disturbance_node'):
                    graph.interrupt(name)
            if status['state'] == 'finished':      # it exits by itself: let it
                graph.wait('plant_node', 5.0)
            startup.mark('launcher', 'plant exited')
            return status, status['state']
        gone = dead()
        if gone:
            time.sleep(0.2)                        # its last status may still be on the way
            status = watcher.latest
            if gone == 'plant_node' and status is not None and status['state'] in END_STATES:
                return status, status['state']
            return status, graph.describe_exit(gone)
        if progress and status is not None and time.monotonic() - last_print > 0.5:
            progress(status)
            last_print = time.monotonic()
        watcher.wait_for_message(0.05)


def _wait_for_recording(watcher, status, timeout=15.0, stall=1.0):
    """Before the recorder is stopped: until its account (``recorder_status``) holds the
    plant's last step on every per-step topic, or its message counts have not moved for
    ``stall`` s (a realtime recording that lost steps), at most ``timeout`` s. What the plant's
    writers had acknowledged may still be in the recorder's queues when the run ends (seen:
    the last 66 steps of a loaded 5 s lockstep run lost with the SIGINT). True if complete.
    """
    steps = (status or {}).get('steps')
    now = time.monotonic()
    t_end, since, counts = now + timeout, now, None
    while time.monotonic() < t_end:
        recorder = watcher.recorder or {}
        account = recorder.get('steps') or {}
        if account.get('complete') and account.get('last_step') == steps:
            return True
        if recorder.get('counts') != counts:
            counts, since = recorder.get('counts'), time.monotonic()
        elif time.monotonic() - since > stall:
            return False
        watcher.wait_for_message(0.1)
    return False


def check_params_file(path):
    """Validate a ``ros__parameters`` file before any node starts; InputError names the file
    and the field. Parameter names are checked against the nodes' parameter tables
    (:mod:`aeroservo_sim.runtime.parameters`).
    """
    from ..inputs import limits, safeyaml
    if not os.path.isfile(path):
        raise InputError('no such parameter file', path)
    data = safeyaml.load_file(path, limits.PARAMETER_FILE_BYTES, InputError, 'parameter file')
    if not isinstance(data, dict) or not data:
        raise InputError('expected node names mapping to {ros__parameters: {...}}', path)
    for key, body in data.items():
        # 'plant_node', '/**/plant_node', '/ns/plant_node' (rcl's node-name patterns), '/**'
        node = str(key).rsplit('/', 1)[-1]
        if node not in NODES and key not in ('/**', '**'):
            raise InputError(f'unknown node {node!r}; nodes are {list(NODES)}', path, str(key))
        if not isinstance(body, dict) or set(body) != {'ros__parameters'} \
                or not isinstance(body['ros__parameters'], dict):
            raise InputError('expected exactly one key ros__parameters with a mapping',
                             path, str(key))
        specs = NODE_PARAMETERS.get(node)
        names = None if specs is None else {s.name for s in specs}
        for key, value in body['ros__parameters'].items():
            where = f'{node}.ros__parameters.{key}'
            if names is not None and key not in names and key != 'use_sim_time':
                raise InputError(f'unknown parameter; {node} has {sorted(names)}', path, where)
            if isinstance(value, float) and value != value or value in (float('inf'),
                                                                        float('-inf')):
                raise InputError('must be finite', path, where)
            if isinstance(value, dict) or value is None:
                raise InputError(f'must be a number, string, boolean or list, got {value!r}',
                                 path, where)
    return data


@dataclass
class RunRequest:
    """One run of the node graph, as ``aeroservo-sim run`` takes it.

    ``speed`` None: the params file's, else the model's ``flight.speed``. ``initial`` None:
    the model's initial condition. ``gust`` a 1-cosine gust amplitude [m/s] (its length and
    start time ``gust_length``, ``gust_delay``; None: the defaults), scheduled in the plant by
    the disturbance node. ``trim`` a trim case of the model. ``schedule`` the plant's
    run-time changes (its ``schedule`` parameter: entries separated by spaces).
    """

    mode: str = defaults.MODE
    duration: float = defaults.RUN_DURATION
    speed: float = None
    params: str = None
    model: str = None
    controller: str = None
    initial: list = None
    gust: float = None
    gust_length: float = None
    gust_delay: float = None
    trim: str = None
    trim_source: str = 'computed'
    schedule: str = ''
    record: str = None
    storage: str = 'mcap'
    cpus: str = None
    lockstep_reliability: str = None
    wait_for_readers: list = None      # nodes a lockstep plant waits for, beside its recorder
    log_dir: str = None
    namespace: str = ''
    domain: int = None
    run_id: str = field(default_factory=new_run_id)

    def overrides(self):
        """``{node: {parameter: value}}`` for the nodes of this run."""
        plant = {'mode': self.mode, 'duration': float(self.duration), 'start_paused': True,
                 'run_id': self.run_id}
        ctrl = {'mode': self.mode, 'run_id': self.run_id}
        dist = {'run_id': self.run_id}
        if self.speed is not None:
            plant['speed'] = dist['speed'] = float(self.speed)
        if self.model:
            if not os.path.isfile(self.model):
                raise InputError('no such model file', self.model)
            plant['model'] = os.path.abspath(self.model)
        if self.controller:
            ctrl['controller'] = self.controller
            from ..engine.controllers import describe_controller
            limit = describe_controller(self.controller)['command_limit']
            if limit:        # the time at the limit in the plant's final command statistics
                plant['command_limit'] = float(limit)
        if self.initial:
            plant['initial'] = list(self.initial)
        if self.gust:
            dist['gust_amplitude'] = float(self.gust)
            if self.gust_length is not None:
                dist['gust_length'] = float(self.gust_length)
            if self.gust_delay is not None:
                dist['gust_delay'] = float(self.gust_delay)
        if self.trim:
            plant['trim'] = self.trim
            plant['trim_source'] = self.trim_source
        if self.schedule:
            plant['schedule'] = self.schedule
        if self.cpus:
            plant['cpus'] = ctrl['cpus'] = self.cpus
        if self.lockstep_reliability:
            plant['lockstep_reliability'] = self.lockstep_reliability
        if self.wait_for_readers:
            plant['wait_for_readers'] = ['recorder_node', *self.wait_for_readers]
        if self.mode != 'realtime':
            # the controller keeps its own time (k dt) and needs no /clock subscription on the
            # critical path of the loop; the disturbance node follows the plant's /clock
            dist['use_sim_time'] = True
        return {'plant_node': plant, 'controller_node': ctrl, 'disturbance_node': dist}

    def recorded(self):
        """The run parameters a bag records: the plant's, the controller
        (:func:`~aeroservo_sim.engine.controllers.describe_controller`: spec, options, the
        file's SHA-256) and the disturbance schedule the disturbance node is given.
        """
        from ..engine.controllers import describe_controller
        dist = self.overrides()['disturbance_node']
        schedule = []
        if 'gust_amplitude' in dist:
            schedule.append({'type': 'one_minus_cosine', 'amplitude': dist['gust_amplitude'],
                             'length': dist.get('gust_length', defaults.GUST_LENGTH),
                             'delay': dist.get('gust_delay', defaults.GUST_DELAY)})
        return {**self.overrides()['plant_node'],
                'controller': describe_controller(self.controller if self.mode != 'freerun'
                                                  else None),
                'disturbance_schedule': schedule}

    def disturbances(self):
        """How many disturbances the plant must have scheduled before it starts."""
        return 1 if self.gust else 0

    def nodes(self):
        names = ['plant_node', 'controller_node', 'disturbance_node']
        if self.mode == 'freerun':
            names.remove('controller_node')
        if self.record:
            names.append('recorder_node')
        return names


@dataclass
class RunOutcome:
    """How a run ended: the last plant status, why, each node's exit code, the bag."""

    reason: str
    status: dict = None
    exit_codes: dict = field(default_factory=dict)
    record: str = None
    log_dir: str = None
    recovered: dict = None
    domain: int = None
    run_id: str = None
    foreign_status: int = 0
    commands: dict = None
    kept_out: dict = None
    recording: dict = None             # the steps the bag holds and missed (BagData.recording)
    teardown: dict = None              # {node: note} of the nodes whose end after the run hung

    @property
    def succeeded(self):
        """The plant reached the end of its run (``finished``, or ``diverged``: a result) and
        every node exited cleanly, or hung only in its teardown after the complete run
        (``teardown``: the results are all there; the run's summary says so).
        """
        excused = self.teardown or {}
        return (self.reason in ('finished', 'diverged') and self.recovered is None
                and all(code == 0 or name in excused
                        for name, code in self.exit_codes.items()))

    @property
    def exit_code(self):
        """0 for a run that succeeded; 130, 143, 129 if interrupted by SIGINT, SIGTERM,
        SIGHUP; else 1.
        """
        if self.interrupted:
            return {'interrupted': 130, 'terminated': 143, 'hung up': 129}[self.reason]
        return 0 if self.succeeded else 1

    @property
    def interrupted(self):
        return self.reason in ('interrupted', 'terminated', 'hung up')

    def as_dict(self):
        return {'reason': self.reason, 'status': self.status, 'exit_codes': self.exit_codes,
                'record': self.record, 'succeeded': self.succeeded, 'logs': self.log_dir,
                'recovered': self.recovered, 'domain': self.domain, 'run_id': self.run_id,
                'foreign_status': self.foreign_status, 'commands': self.commands,
                'kept_out': self.kept_out, 'recording': self.recording,
                'teardown': self.teardown}


def _kept_out(status, bag):
    """What the run's plant and recorder kept out of the run (messages of another graph, or
    too large), per node and topic: ``{'plant_node': {topic: {'count', 'from'}}, ...}``.
    """
    out = {'plant_node': (status or {}).get('kept_out_topics') or {}}
    if bag is not None:
        import yaml
        try:
            with open(os.path.join(bag, 'metadata.yaml')) as f:
                custom = yaml.safe_load(f)['rosbag2_bagfile_information']['custom_data'] or {}
            recorder = json.loads(custom.get(CUSTOM_PREFIX + 'recorder') or '{}')
        except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
            recorder = {}
        out['recorder_node'] = recorder.get('kept_out') or {}
    return out


def _recording(bag):
    """The account of the steps a run's bag holds and missed per topic
    (:meth:`aeroservo_sim.bags.reader.BagData.recording`), or None without a readable bag.
    """
    if bag is None:
        return None
    from ..bags.reader import BagData, read_bag
    import yaml
    try:           # the recorder's account, from the metadata alone (no second read of the bag)
        with open(os.path.join(bag, 'metadata.yaml')) as f:
            custom = yaml.safe_load(f)['rosbag2_bagfile_information']['custom_data'] or {}
        steps = BagData(bag, '', {}, None, {}, {str(k): str(v) for k, v in custom.items()},
                        {}).recording()
        if steps['source'] == 'recorder':
            return steps
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        pass
    try:
        return read_bag(bag).recording()
    except InputError:
        return None


def _recorded_commands(bag):
    """The command summary of a recorded run (RMS, peak, time at the limit per channel, as
    ``analyze``), or None without a bag or with one that cannot be analyzed.
    """
    if bag is None:
        return None
    from ..bags.report import analyze_bag
    try:
        return analyze_bag(bag)['commands']
    except InputError:
        return None


@contextlib.contextmanager
def _run_domain(domain):
    """The ROS domain of a run: ``domain`` if given, else ``$ROS_DOMAIN_ID`` if set, else a
    free one (0 first, so that ``ros2`` tools see a run of their default domain) held for the
    run by the same reservation the test suite and the benchmarks use: two runs side by side
    never share a domain.
    """
    if domain is not None:
        yield int(domain)
    elif os.environ.get('ROS_DOMAIN_ID', '').strip():
        yield int(os.environ['ROS_DOMAIN_ID'])
    else:
        with reserve_domain(range(0, 102)) as free:
            yield free


def run_graph(request, progress=None):
    """Run the graph of ``request`` to its end; returns a :class:`RunOutcome`.

    Raises
    ------
    InputError
        For a bad params file, controller file, model file or an existing bag folder (before
        any node starts).
    """
    startup.mark('launcher', 'run_graph')
    if request.params:
        check_params_file(request.params)
    if request.controller and request.controller.endswith(('.yaml', '.yml')) \
            and not os.path.isfile(request.controller):
        raise InputError('no such controller file', request.controller)
    overrides = request.overrides()
    env = None
    if request.record:
        if os.path.exists(request.record):
            raise InputError('the bag folder exists already; choose a new one', request.record)
        overrides['recorder_node'] = {'output': os.path.abspath(request.record),
                                      'storage': request.storage, 'use_sim_time': True,
                                      'mode': request.mode, 'run_id': request.run_id,
                                      'run_parameters': json.dumps(request.recorded())}
        # larger Fast DDS shared-memory buffers for every node: a recorder starved of CPU
        # otherwise loses samples (measured: ~180 of 60001 steps in a 60 s run)
        from ..nodes.recorder_node import fastdds_environment
        env = fastdds_environment()
    with _run_domain(request.domain) as domain:
        env = dict(env or {}, ROS_DOMAIN_ID=str(domain))
        graph = NodeProcesses(overrides, request.params, request.nodes(),
                              log_dir=request.log_dir, env=env, namespace=request.namespace)
        startup.mark('launcher', 'domain reserved')
        # the nodes first: their start-up (imports, the plant's database and compiled step)
        # is the longest part of a run's start, and the watcher's own start overlaps it (what
        # it needs is latched, or periodic: plant_info, recorder_status, plant_status)
        graph.start()
        watcher = None
        try:
            watcher = StatusWatcher(request.namespace, domain, request.run_id)
            startup.mark('launcher', 'watcher made')
            status, why = wait_for_run(graph, watcher, request.duration, progress,
                                       disturbances=request.disturbances(),
                                       first_status=request.mode == 'realtime')
            if request.record and why in ('finished', 'diverged'):
                _wait_for_recording(watcher, status)
        except KeyboardInterrupt as exc:
            status, why = getattr(watcher, 'latest', None), str(exc) or 'interrupted'
        finally:
            codes = graph.stop(first='plant_node')
            startup.mark('launcher', 'nodes stopped')
            if watcher is not None:
                watcher.close()
            startup.mark('launcher', 'watcher closed')
    foreign = watcher.runs.foreign if watcher is not None else 0
    # After a complete run (the plant's end status seen): a node whose teardown hung (forced
    # by stop(), or ended by its own watchdog) is noted, and the run still succeeds, its
    # results are all there (a recorder stopped before its bag was closed leaves a bag to
    # recover, and that fails the run as before); a node that exited with an error of its own
    # fails the run, named with its first error line.
    teardown = {}
    if why in ('finished', 'diverged'):
        for name in codes:
            note = graph.teardown_note(name)
            if note:
                teardown[name] = note
        for name, code in codes.items():       # a node that did not stop cleanly says so
            if code not in (0, None) and name not in teardown:
                why = graph.describe_exit(name)
                break
    bag = recovered = None
    if request.record and not graph.started:
        import shutil                   # the folder this run made, with nothing of a run in it
        shutil.rmtree(request.record, ignore_errors=True)
    elif request.record and os.path.isdir(request.record):
        from ..bags.recovery import recover_bag
        try:                            # a recorder that died left an unfinished bag
            recovered = recover_bag(request.record)
        except InputError as exc:
            why = f'{why}; the bag could not be recovered: {exc}'
        if recovered is not None:
            why = (f'{why}; the bag was recovered from its last checkpoint '
                   f'({recovered["messages"]} messages, to t = {recovered["end_time_s"]:.3f} s)')
        if os.path.isfile(os.path.join(request.record, 'metadata.yaml')):
            bag = os.path.abspath(request.record)       # only a bag that was written
    outcome = RunOutcome(why, status, codes, bag, graph.log_dir, recovered, domain,
                         request.run_id, foreign,
                         _recorded_commands(bag) or (status or {}).get('commands'),
                         _kept_out(status, bag), _recording(bag), teardown or None)
    graph.cleanup(keep=not outcome.succeeded or bool(teardown))
    if graph.own_logs and outcome.succeeded and not teardown:
        outcome.log_dir = None
    startup.mark('launcher', 'outcome')
    return outcome
