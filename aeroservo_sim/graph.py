"""Start the node graph as separate processes where ``ros2 launch`` is not available.

:class:`Graph` starts plant_node, controller_node and disturbance_node (and optionally the
recorder) with ``python -m``, watches the plant's status topic from a small in-process node,
and stops everything cleanly (SIGINT, then SIGTERM, then SIGKILL) at the end or on Ctrl-C.
"""
import json
import os
import signal
import subprocess
import sys
import threading
import time

from std_msgs.msg import String
from std_srvs.srv import SetBool

from .nodes import qos
from .nodes.rosutil import BackgroundNode

__all__ = ['Graph', 'NODES']

NODES = {
    'plant_node': 'aeroservo_sim.nodes.plant_node',
    'controller_node': 'aeroservo_sim.nodes.controller_node',
    'disturbance_node': 'aeroservo_sim.nodes.disturbance_node',
    'recorder_node': 'aeroservo_sim.nodes.recorder_node',
}


def _ros_value(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_ros_value(v) for v in value) + ']'
    if isinstance(value, str):
        return json.dumps(value)      # rcl reads -p values as YAML: a JSON string is one
    return repr(value)


class Graph:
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
    """

    def __init__(self, overrides, params_file=None, nodes=('plant_node', 'controller_node',
                                                           'disturbance_node'),
                 log_dir=None, env=None):
        self.overrides = overrides
        self.params_file = params_file
        self.nodes = list(nodes)
        self.log_dir = log_dir
        self.env = dict(os.environ, **(env or {}))
        self.procs = {}
        self._logs = []

    def command(self, name):
        cmd = [sys.executable, '-m', NODES[name], '--ros-args']
        if self.params_file:
            cmd += ['--params-file', self.params_file]
        for key, value in (self.overrides.get(name) or {}).items():
            cmd += ['-p', f'{key}:={_ros_value(value)}']
        return cmd

    def start(self):
        for name in self.nodes:
            out = None
            if self.log_dir:
                os.makedirs(self.log_dir, exist_ok=True)
                out = open(os.path.join(self.log_dir, f'{name}.log'), 'w')
                self._logs.append(out)
            self.procs[name] = subprocess.Popen(
                self.command(name), env=self.env, stdout=out, stderr=subprocess.STDOUT
                if out else None, stdin=subprocess.DEVNULL, start_new_session=True)
        return self

    def alive(self, name):
        p = self.procs.get(name)
        return p is not None and p.poll() is None

    def stop(self, timeout=10.0, first=None):
        """SIGINT every process (``first`` before the others), escalate if it lingers."""
        order = ([first] if first in self.procs else []) + \
            [n for n in self.procs if n != first]
        for name in order:
            self._signal(name, signal.SIGINT)
            if name == first:
                self._wait(name, timeout)
        for name in order:
            if not self._wait(name, timeout):
                self._signal(name, signal.SIGTERM)
                if not self._wait(name, 3.0):
                    self._signal(name, signal.SIGKILL)
                    self._wait(name, 3.0)
        for f in self._logs:
            f.close()
        return {name: p.returncode for name, p in self.procs.items()}

    def _signal(self, name, sig):
        p = self.procs[name]
        if p.poll() is None:
            try:
                os.killpg(p.pid, sig)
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


class StatusWatcher(BackgroundNode):
    """Follows ``plant_status`` and ``recorder_status`` (JSON) from an in-process node."""

    def __init__(self, topic='plant_status'):
        super().__init__('aeroservo_sim_run')
        self.latest = None
        self.recorder = None
        self.received = threading.Event()
        self.node.create_subscription(String, topic, self._on_status, qos.STATUS)
        self.node.create_subscription(String, 'recorder_status', self._on_recorder,
                                      qos.METADATA)
        self._pause = self.node.create_client(SetBool, '/plant_node/pause')

    def _on_recorder(self, msg):
        try:
            self.recorder = json.loads(msg.data)
        except ValueError:
            pass

    def _on_status(self, msg):
        try:
            self.latest = json.loads(msg.data)
        except ValueError:
            return
        self.received.set()

    def resume(self, timeout=30.0):
        """Unpause the plant (started paused so that nothing is missed); True on success."""
        if not self._pause.wait_for_service(timeout_sec=timeout):
            return False
        future = self._pause.call_async(SetBool.Request(data=False))
        t0 = time.monotonic()
        while not future.done() and time.monotonic() - t0 < timeout:
            time.sleep(0.01)
        return future.done() and future.result().success


def wait_for_run(graph, watcher, duration, progress=None, connect_timeout=60.0):
    """Wait for the plant's first status, unpause it, then block until it finishes,
    diverges, stops or exits; return the last status and the reason."""
    t0 = time.monotonic()
    while watcher.latest is None:
        if not graph.alive('plant_node'):
            return None, 'plant_node exited before it started'
        if time.monotonic() - t0 > connect_timeout:
            return None, f'no status from plant_node within {connect_timeout:.0f} s'
        time.sleep(0.05)
    while 'recorder_node' in graph.procs and (watcher.recorder or {}).get('state') != 'recording':
        if not graph.alive('recorder_node'):
            return watcher.latest, 'recorder_node exited before it was ready'
        if time.monotonic() - t0 > connect_timeout:
            return watcher.latest, 'recorder_node not ready'
        time.sleep(0.05)
    if not watcher.resume():
        return watcher.latest, 'could not start the plant (pause service)'
    last_print = 0.0
    while True:
        status = watcher.latest
        if not graph.alive('plant_node'):
            return status, 'plant_node exited'
        if status is None and time.monotonic() - t0 > connect_timeout:
            return None, f'no status from plant_node within {connect_timeout:.0f} s'
        if status is not None:
            if progress and time.monotonic() - last_print > 0.5:
                progress(status)
                last_print = time.monotonic()
            if status['state'] in ('finished', 'diverged', 'stopped'):
                if status['state'] == 'finished':      # it exits by itself: let it
                    graph.wait('plant_node', 5.0)
                return status, status['state']
        time.sleep(0.05)
