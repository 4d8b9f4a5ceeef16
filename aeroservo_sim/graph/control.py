"""Talk to a running graph: the plant's pause / step / reset services and any node's
parameters, for the verbs ``aeroservo-sim pause | resume | step | reset | param`` (users
without the ros2 command line).

:class:`GraphControl` is a small node in its own context (:class:`~aeroservo_sim.nodes.
background.BackgroundNode`) on the domain of ``ROS_DOMAIN_ID``, in the graph's namespace.
Idempotent calls (pause, resume, parameters) are resent until answered; a step or a reset is
sent once.

The services that steer a run are named by the run (``plant_node/run_<id>/pause``,
:mod:`aeroservo_sim.nodes.run_services`): the run id is ``run_id`` (``--run-id``) or, when
one run is visible in the namespace, the one its latched ``plant_info`` (and its status)
carries; with several runs and none chosen, :class:`SeveralRuns` names them.
"""
import json
import os
import threading
import time

from std_msgs.msg import String

from ..inputs.errors import InputError
from ..nodes import qos
from ..nodes.background import BackgroundNode, call_service
from ..nodes.run_services import run_service
from .launcher import namespace_of

__all__ = ['GraphControl', 'NoAnswer', 'RUN_SCOPED_NODES', 'SeveralRuns', 'parse_value']

#: Wall time [s] after which an unanswered idempotent request is sent again.
RESEND = 1.0

#: Wall time [s] a verb without a run id listens for the runs in the namespace, at least
#: (from its start; and half a second after the first run heard); longer (up to the timeout)
#: while the graph shows more plants than runs heard. A participant that missed the verb's
#: first announcements finds it at its next periodic one (Fast DDS: every 3 s), so a shorter
#: wait can miss a second run. Measured on a loaded 2-core machine: the first of two plants
#: heard 0.3-2.3 s after the start, the second mostly 0.1-0.2 s after it, once more than 2 s.
SETTLE = 3.5

#: The nodes whose parameter services are named by the run (the others' by the node only:
#: their parameters are read-only all, nothing to steer).
RUN_SCOPED_NODES = ('plant_node',)


class NoAnswer(RuntimeError):
    """A node did not answer in time: the graph is not running there (domain, namespace)."""


class SeveralRuns(RuntimeError):
    """More than one run in the namespace and none chosen (``--run-id``)."""


def parse_value(text):
    """A parameter value typed on the command line, read as YAML (``ros2 param set`` does the
    same): ``20`` an integer, ``20.0`` a float, ``true``, ``[1, 2]``, anything else a string.
    """
    import yaml
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return text if value is None or isinstance(value, dict) else value


class GraphControl(BackgroundNode):
    """A client of one graph.

    Parameters
    ----------
    namespace : str
        The graph's namespace ('' for none), as ``aeroservo-sim run --namespace`` takes it.
    timeout : float
        Wall time [s] to wait for each answer.
    run_id : str, optional
        The run to steer; none: the one run visible in the namespace (:meth:`run`).
    """

    def __init__(self, namespace='', timeout=10.0, run_id=None):
        self.namespace = namespace_of(namespace)         # InputError for a bad one
        self.timeout = float(timeout)
        self.run_id = run_id or None
        self._started = time.monotonic()
        super().__init__(f'aeroservo_sim_cli_{os.getpid()}')
        self._clients = {}
        self._statuses = {}           # run id -> its plant's latest status
        self._runs = set()            # run ids heard (plant_info, plant_status)
        self._status_changed = threading.Condition()
        # the plant's status: the end of lockstep single steps is seen there
        self.node.create_subscription(String, self.name('plant_status'), self._on_status,
                                      qos.STATUS)
        # the runs in the namespace: their plants' latched descriptions
        self.node.create_subscription(String, self.name('plant_info'), self._on_info,
                                      qos.METADATA_READER)

    def name(self, relative):
        """An absolute name in the graph's namespace (an absolute one is kept)."""
        return relative if relative.startswith('/') else f'{self.namespace}/{relative}'

    def _on_status(self, msg):
        try:
            status = json.loads(msg.data)
            run_id = str(status['run_id']) if status.get('run_id') else None
        except (ValueError, KeyError, TypeError, AttributeError):
            return
        with self._status_changed:
            self._statuses[run_id] = status
            if run_id:
                self._runs.add(run_id)
            self._status_changed.notify_all()

    def _on_info(self, msg):
        try:
            run_id = json.loads(msg.data).get('run_id')
        except (ValueError, AttributeError):
            return
        if run_id:
            with self._status_changed:
                self._runs.add(str(run_id))
                self._status_changed.notify_all()

    def _plants(self):
        """Plants in the namespace, as the graph shows them (their writers of plant_info
        and plant_status).
        """
        return max(self.node.count_publishers(self.name('plant_info')),
                   self.node.count_publishers(self.name('plant_status')))

    def run(self):
        """The run the verbs steer: ``run_id``, else the one run in the namespace.

        Raises
        ------
        NoAnswer
            No run heard within the timeout.
        SeveralRuns
            More than one run heard (their ids named).
        """
        if self.run_id:
            return self.run_id
        deadline = self._started + self.timeout
        with self._status_changed:
            while not self._runs:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise NoAnswer(f'the plant did not answer within {self.timeout:g} s (no '
                                   f'plant_info or status heard): {self._where()}')
                self._status_changed.wait(left)
            settle = max(self._started + SETTLE, time.monotonic() + 0.5)
            while time.monotonic() < deadline and (time.monotonic() < settle
                                                   or len(self._runs) < self._plants()):
                self._status_changed.wait(0.05)
            runs = sorted(self._runs)
        if len(runs) > 1:
            raise SeveralRuns(f'{len(runs)} runs in namespace {self.namespace or "/"}: '
                              f'{", ".join(runs)}; choose one with --run-id')
        self.run_id = runs[0]
        return self.run_id

    def service(self, node, service):
        """The absolute name of ``node``'s ``service`` of the run (:meth:`run`)."""
        return self.name(run_service(node, self.run(), service))

    def _parameter_service(self, node, service):
        """The parameter service ``service`` of ``node``: named by the run for the plant
        (:data:`RUN_SCOPED_NODES`), else rclpy's (by the node's name).
        """
        if node.rstrip('/').rsplit('/', 1)[-1] in RUN_SCOPED_NODES:
            return self.service(node, service)
        return self.name(f'{node}/{service}')

    def call(self, srv_type, service, request, resend=None):
        """The response of ``service`` (absolute name), or :class:`NoAnswer`."""
        key = (srv_type, service)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, service)
        response = call_service(self._clients[key], request, self.timeout, resend)
        if response is None:
            raise NoAnswer(f'{service} did not answer within {self.timeout:g} s: '
                           f'{self._where()}')
        return response

    def _where(self):
        run = f'run {self.run_id}' if self.run_id else 'the graph'
        return (f'is {run} running on ROS domain {os.environ.get("ROS_DOMAIN_ID", "0")}'
                f'{f" in namespace {self.namespace}" if self.namespace else ""}?')

    # -- the plant's services ---------------------------------------------------------------
    def pause(self, paused, node='plant_node'):
        """Pause (True) or resume (False) the plant; its answer (``paused at step k, ...``)."""
        from std_srvs.srv import SetBool
        return self.call(SetBool, self.service(node, 'pause'), SetBool.Request(data=paused),
                         RESEND).message

    def reset(self, node='plant_node'):
        """Back to the initial state (the schedule starts over); the plant's answer."""
        from std_srvs.srv import Trigger
        return self.call(Trigger, self.service(node, 'reset'), Trigger.Request()).message

    def step(self, n, node='plant_node'):
        """``n`` single steps of a paused plant; the last answer. In lockstep the plant answers
        at once and runs the steps with its controller: this waits until it has paused again.
        """
        from std_srvs.srv import Trigger
        message = ''
        for _ in range(n):
            response = self.call(Trigger, self.service(node, 'step'), Trigger.Request())
            if not response.success:
                raise InputError(response.message, 'step')
            message = response.message
        if message.startswith('stepping to step '):         # lockstep
            target = int(message.rsplit(' ', 1)[1])
            status = self.wait_status(lambda s: s.get('steps', -1) >= target
                                      and s.get('state') != 'running')
            message = f'{status["state"]} at step {status["steps"]}, t = ' \
                      f'{status["sim_time"]:.6f} s'
        return message

    def wait_status(self, predicate):
        """The first status of the run's plant (JSON object) that satisfies ``predicate``, or
        NoAnswer.
        """
        run_id = self.run()
        deadline = time.monotonic() + self.timeout
        with self._status_changed:
            while self._statuses.get(run_id) is None or not predicate(self._statuses[run_id]):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise NoAnswer(f'the plant did not report the end of its steps within '
                                   f'{self.timeout:g} s')
                self._status_changed.wait(left)
            return self._statuses[run_id]

    # -- parameters -------------------------------------------------------------------------
    def get(self, node, name):
        """The value of parameter ``name`` of ``node`` (InputError: not declared)."""
        from rcl_interfaces.msg import ParameterType
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        response = self.call(GetParameters, self._parameter_service(node, 'get_parameters'),
                             GetParameters.Request(names=[name]), RESEND)
        if not response.values or response.values[0].type == ParameterType.PARAMETER_NOT_SET:
            raise InputError(f'{node} has no parameter {name!r}', 'param')
        return parameter_value_to_python(response.values[0])

    def set(self, node, name, value):
        """Set parameter ``name`` of ``node`` to ``value`` (a number given as an integer is
        sent as the double the parameter is); returns ``(successful, reason)``.
        """
        from rcl_interfaces.msg import ParameterType
        from rcl_interfaces.srv import DescribeParameters, SetParameters
        from rclpy.parameter import Parameter
        described = self.call(DescribeParameters,
                              self._parameter_service(node, 'describe_parameters'),
                              DescribeParameters.Request(names=[name]), RESEND).descriptors
        kind = described[0].type if described else ParameterType.PARAMETER_NOT_SET
        if kind == ParameterType.PARAMETER_NOT_SET:
            raise InputError(f'{node} has no parameter {name!r}', 'param')
        value = _as_type(value, kind)
        response = self.call(SetParameters, self._parameter_service(node, 'set_parameters'),
                             SetParameters.Request(parameters=[
                                 Parameter(name, value=value).to_parameter_msg()]), RESEND)
        result = response.results[0]
        return result.successful, result.reason


def _as_type(value, kind):
    """``value`` in the declared type where that is a widening (int to double, a word)."""
    from rcl_interfaces.msg import ParameterType as T
    is_int = isinstance(value, int) and not isinstance(value, bool)
    if kind == T.PARAMETER_DOUBLE and is_int:
        return float(value)
    if kind == T.PARAMETER_DOUBLE_ARRAY and isinstance(value, list):
        return [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                for v in value]
    if kind == T.PARAMETER_STRING and not isinstance(value, str):
        return str(value).lower() if isinstance(value, bool) else str(value)
    if kind == T.PARAMETER_STRING_ARRAY and isinstance(value, list):
        return [str(v) for v in value]
    return value
