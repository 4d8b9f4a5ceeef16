"""The ROS test harness: :class:`Probe`, an in-test node, and (re-exported from
:mod:`aeroservo_sim.testing.processes`) the helpers for nodes in separate processes.

Each test gets its own ROS domain (:func:`isolated_domain`; the suite's fixture
``ros_domain``), so tests that run at the same time, or again right after, do not hear each
other; discovery is limited to this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).

Example::

    def test_talker(ros_domain, tmp_path):
        cmd = python_cmd(module='aeroservo_sim.nodes.plant_node')
        with ros_process(cmd, ros_domain, tmp_path) as proc, Probe(ros_domain) as probe:
            got = probe.subscribe(Float64MultiArray, 'sensors', qos.MEASUREMENT)
            assert wait_for(lambda: len(got) >= 3, 10.0), proc.logs()
        assert_clean_exit(proc)
"""

from ..nodes.background import BackgroundNode, call_service
from . import python_cmd, wait_for
from .processes import (DOMAIN_RANGE, WHEEL_BOOTSTRAP_VARIABLES, RosProcess, assert_clean_exit,
                        controller_process, graph_cli, isolated_domain, node_process, paused_at,
                        later_reports, plant_process, quiet, ros_env, ros_process, run_cli,
                        statuses)

__all__ = ['Probe', 'DOMAIN_RANGE', 'WHEEL_BOOTSTRAP_VARIABLES', 'RosProcess',
           'assert_clean_exit', 'controller_process', 'graph_cli', 'isolated_domain',
           'node_process',
           'paused_at', 'plant_process', 'python_cmd', 'quiet', 'ros_env', 'ros_process',
           'run_cli', 'statuses', 'later_reports', 'wait_for']


class Probe(BackgroundNode):
    """An in-test node on ``domain_id`` in its own rclpy Context, spun in a background thread.

    Use as a context manager.  Entities can be created while it spins.  A fresh Context per
    probe means the test process never touches rclpy's default context and signal handlers,
    and any number of probes (also on different domains) can coexist.

    Parameters
    ----------
    domain_id : int
        ROS domain.
    name : str
        Node name.
    """

    def __init__(self, domain_id, name='probe'):
        super().__init__(name, domain_id, localhost=True)
        self.domain_id, self.name = domain_id, name
        self._clients = {}
        # the plant's services get their clients now, before a plant starts: a server answers
        # a client only once it has matched the client's response reader (rmw_fastrtps waits
        # 100 ms for that, then drops the answer), and a plant that starts later learns these
        # readers with the probe itself, before it has made its services
        from lifecycle_msgs.srv import ChangeState, GetState
        from std_srvs.srv import SetBool, Trigger
        for srv_type, service in ((SetBool, 'pause'), (Trigger, 'step'), (Trigger, 'reset'),
                                  (ChangeState, 'change_state'), (GetState, 'get_state')):
            self.client(srv_type, f'/plant_node/{service}')

    def client(self, srv_type, name):
        """The probe's client of a service (made once, then reused)."""
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        return self._clients[key]

    def subscribe(self, msg_type, topic, qos=10):
        """Subscribe and return the list that received messages are appended to."""
        received = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def publisher(self, msg_type, topic, qos=10):
        """Create a publisher; see :meth:`wait_for_subscribers` before the first publish."""
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for_publishers(self, topic, n=1, timeout=10.0):
        """Wait until ``topic`` has at least ``n`` publishers in the graph."""
        return wait_for(lambda: self.node.count_publishers(topic) >= n, timeout)

    def wait_for_subscribers(self, topic, n=1, timeout=10.0):
        """Wait until ``topic`` has at least ``n`` subscribers in the graph."""
        return wait_for(lambda: self.node.count_subscribers(topic) >= n, timeout)

    def call(self, srv_type, name, request=None, timeout=10.0, resend=None):
        """Call a service and return the response.

        ``resend`` [s]: send the request again after so long without an answer (idempotent
        services only). A service can be "available" to a client whose response reader the
        server has not matched yet; the first answer is then lost (seen under load).

        Raises
        ------
        TimeoutError
            If the service is not available or does not answer within ``timeout`` [s].
        """
        request = request if request is not None else srv_type.Request()
        response = call_service(self.client(srv_type, name), request, timeout, resend)
        if response is None:
            raise TimeoutError(f'service {name} did not answer within {timeout} s')
        return response

    def pause(self, paused, node='/plant_node', timeout=20.0):
        """Pause (True) or resume (False) a plant through its ``pause`` service (resent
        every 2 s without an answer: pausing is idempotent); the SetBool response.
        """
        from std_srvs.srv import SetBool
        return self.call(SetBool, f'{node}/pause', SetBool.Request(data=bool(paused)),
                         timeout=timeout, resend=2.0)

    def get_parameters(self, node_name, names, timeout=10.0):
        """Read parameters of another node through its ``get_parameters`` service.

        Returns
        -------
        dict
            ``{name: python value}`` (None for an undeclared parameter).
        """
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        response = self.call(GetParameters, f'{node_name}/get_parameters',
                             GetParameters.Request(names=list(names)), timeout)
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}

    def set_parameters(self, node_name, values, timeout=10.0):
        """Set parameters of another node; return ``{name: (successful, reason)}``."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        params = [Parameter(n, value=v).to_parameter_msg() for n, v in values.items()]
        response = self.call(SetParameters, f'{node_name}/set_parameters',
                             SetParameters.Request(parameters=params), timeout)
        return {n: (r.successful, r.reason) for n, r in zip(values, response.results)}
