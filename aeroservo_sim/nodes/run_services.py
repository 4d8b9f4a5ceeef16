"""Services that steer a run, under the run's name: only the run's own clients steer it.

A DDS service request goes to every matched server, and an rclpy service callback learns
nothing of its caller: two graphs on one domain and namespace would both take a
``/plant_node/pause``. So the services that steer a run (the plant's ``pause``, ``step``,
``reset``, the controller's ``reset``, the disturbance node's ``fire_gust`` and the plant's
parameter services) are served under the run's name,
``~/run_<run id>/<service>`` (:func:`run_service`; e.g.
``/plant_node/run_cb013b751ba4/pause``): a client names the run it steers, as the run's
messages carry it. ``aeroservo-sim pause | resume | step | reset | param`` read the run id
from the latched ``plant_info`` (:class:`aeroservo_sim.graph.control.GraphControl`), the
launcher knows its own.

The plain names (``~/pause``, ``~/set_parameters``, ...) stay, as :class:`Admission
<aeroservo_sim.runtime.runs.Admission>` treats a message without a run id: a node of a run
started by ``aeroservo-sim run`` (``run_id`` given) refuses a call there (success false, the
message naming the run-scoped service to call), counts it and names the service
(:attr:`RunServices.refused`, the plant's status ``refused_calls``); a node started by hand
(no ``run_id``) serves them as before (``ros2 service call``, ``ros2 param set``). The
parameter services that only read (``get_parameters``, ``list_parameters``,
``describe_parameters``, ``get_parameter_types``) answer under the plain names always; under
the run's name are only those :data:`PARAMETER_SERVICES` marks.

Like the run ids of messages, this keeps mistakes apart (two benches on one network), not an
attacker: that is DDS Security's job (SROS2).
"""
import re
import time
import weakref
from functools import partial

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import (DescribeParameters, GetParameters, GetParameterTypes,
                                ListParameters, SetParameters, SetParametersAtomically)
from rclpy.parameter_service import ParameterService
from rclpy.qos import qos_profile_parameters

__all__ = ['PARAMETER_SERVICES', 'RunServices', 'run_scope', 'run_service']

#: rclpy's parameter services: (name, type, ParameterService callback, steers the node,
#: served under the run's name too). Under the run's name: what ``aeroservo-sim param`` calls
#: (a set, and the reads that must be of the run's node); every endpoint more is discovered
#: by every participant of the domain, in the first seconds of a run.
PARAMETER_SERVICES = (
    ('describe_parameters', DescribeParameters, '_describe_parameters_callback', False, True),
    ('get_parameters', GetParameters, '_get_parameters_callback', False, True),
    ('get_parameter_types', GetParameterTypes, '_get_parameter_types_callback', False, False),
    ('list_parameters', ListParameters, '_list_parameters_callback', False, False),
    ('set_parameters', SetParameters, '_set_parameters_callback', True, True),
    ('set_parameters_atomically', SetParametersAtomically,
     '_set_parameters_atomically_callback', True, False),
)


def run_scope(run_id):
    """The name token of a run: ``run_<id>`` (a ROS name token cannot start with a digit;
    any character a name cannot hold becomes ``_``).
    """
    token = re.sub(r'[^0-9A-Za-z]+', '_', str(run_id)).strip('_')
    return f'run_{token}'


def run_service(node, run_id, service):
    """The name of ``node``'s (a name or a path, e.g. ``/wing1/plant_node``) ``service`` of
    run ``run_id``: ``<node>/run_<id>/<service>``.
    """
    return f'{node}/{run_scope(run_id)}/{service}'


class _ParameterCallbacks(ParameterService):
    """rclpy's parameter service callbacks (the same in rclpy 7 and 9), without the services
    that :class:`~rclpy.parameter_service.ParameterService` makes under the node's name.
    """

    def __init__(self, node):         # (no super().__init__: it would create the services)
        self._node_weak_ref = weakref.ref(node)


class RunServices:
    """The services of a node that steer its run, under the run's name and the plain one.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    services : dict
        ``{name: (srv_type, callback)}``: e.g. ``{'pause': (SetBool, node._srv_pause)}``.
    parameters : bool
        Also rclpy's parameter services (the node is made with
        ``start_parameter_services=False``).
    refused : dict, optional
        ``{plain service name: calls refused}``, shared by the node's RunServices (counted
        across a lifecycle plant's configurations).

    The plain services are made now; :meth:`bind` makes the run-scoped ones once the run is
    known (again for another run), :meth:`close` destroys them all.
    """

    def __init__(self, node, services=None, parameters=False, refused=None):
        self.node = node
        self.run_id = None
        self.fixed = False
        self.refused = refused if refused is not None else {}
        self._entries = {}            # name -> (srv_type, callback, steers, scoped, qos)
        for name, (srv_type, callback) in (services or {}).items():
            self._entries[name] = (srv_type, callback, True, True, None)
        if parameters:
            callbacks = _ParameterCallbacks(node)
            for name, srv_type, attr, steers, scoped in PARAMETER_SERVICES:
                self._entries[name] = (srv_type, getattr(callbacks, attr), steers, scoped,
                                       qos_profile_parameters)
        self._scoped = []
        self._last_warning = 0.0
        self._plain = [self._create(name, f'~/{name}', partial(self._plain_call, name))
                       for name in self._entries]

    def _create(self, service, name, callback):
        srv_type, _, _, _, qos = self._entries[service]
        if qos is not None:
            return self.node.create_service(srv_type, name, callback, qos_profile=qos)
        return self.node.create_service(srv_type, name, callback)

    def name(self, service):
        """The absolute run-scoped name of ``service`` (None before :meth:`bind`)."""
        if self.run_id is None:
            return None
        return run_service(self.node.get_fully_qualified_name(), self.run_id, service)

    def bind(self, run_id, fixed):
        """Serve under run ``run_id`` (``fixed``: the node's run was given, ``run_id``: the
        plain names refuse); no-op for the run already bound, or None.
        """
        if not run_id or (run_id == self.run_id and bool(fixed) == self.fixed):
            return
        if run_id != self.run_id:
            self._destroy(self._scoped)
            self._scoped = [self._create(name, run_service('~', run_id, name), entry[1])
                            for name, entry in self._entries.items() if entry[3]]
        self.run_id, self.fixed = run_id, bool(fixed)

    def close(self):
        """Destroy every service made here."""
        self._destroy(self._scoped + self._plain)
        self._scoped, self._plain = [], []

    def _destroy(self, services):
        for service in services:
            try:
                self.node.destroy_service(service)
            except Exception:  # noqa: BLE001 - already gone with the context
                pass

    @property
    def total_refused(self):
        return sum(self.refused.values())

    def _plain_call(self, name, request, response):
        _, callback, steers, _, _ = self._entries[name]
        if not (steers and self.fixed):
            return callback(request, response)
        plain = f'{self.node.get_fully_qualified_name()}/{name}'
        self.refused[plain] = self.refused.get(plain, 0) + 1
        scoped = name if self._entries[name][3] else 'set_parameters'
        reason = (f'refused: {self.node.get_fully_qualified_name()} is of run {self.run_id}; '
                  f'call {self.name(scoped)} (aeroservo-sim <verb> --run-id {self.run_id})')
        now = time.monotonic()
        if now - self._last_warning >= 1.0:
            self._last_warning = now
            self.node.get_logger().warning(
                f'refused a call of {plain} (not named by run {self.run_id}; '
                f'{self.total_refused} refused so far)')
        if hasattr(response, 'results'):                 # SetParameters
            response.results = [SetParametersResult(successful=False, reason=reason)
                                for _ in request.parameters]
        elif hasattr(response, 'result'):                # SetParametersAtomically
            response.result = SetParametersResult(successful=False, reason=reason)
        else:                                            # std_srvs Trigger, SetBool
            response.success, response.message = False, reason
        return response
