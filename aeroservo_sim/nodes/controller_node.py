"""controller_node: answers every sensor message with an actuator command.

The control law is any :mod:`aeroservo_sim.engine.controllers` controller: ``zero``, a controller
YAML file (static gain matrix G or discrete state-space Ac, Bc, Cc, Dc), or a user class named
``module:Class``. The sensor and command sizes and dt come from the plant's latched
``plant_info`` topic, so the controller is built when the plant is seen.
The controller's time is ``k * dt`` for the k-th sensor message since start or reset, which
in lockstep is exactly the plant's sim time.

In lockstep and realtime the sensors carry their step index
(:func:`~aeroservo_sim.nodes.arrays.step_tag`) and the command echoes it (in realtime the plant
reads the command's age from it). In lockstep a repeated tag (the plant resent a request whose
answer it did not get) is answered with the cached command, so the control law never steps
twice for one step.
The sensors subscription is created when ``plant_info`` arrives, with the plant's
``lockstep_reliability``.

A law that raises (SystemExit included) or returns a command that is not one finite number
per model input ends the node with status 1, after one error line naming the law, the step
(the plant's, from the tag), its sim time, the error and the law's line that raised
(:class:`~aeroservo_sim.engine.controllers.ControllerError`): ``aeroservo-sim run`` reports
that line as the reason its run ended.
"""
import json
import time

from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from ..engine.controllers import Channels, ControllerError, load_controller, step_law
from ..inputs.errors import InputError
from ..runtime.lockstep import ReaderWait
from ..runtime.parameters import CONTROLLER, PLANT
from ..runtime.runs import MAX_MESSAGE_BYTES, Admission, RunFilter
from . import qos
from ..runtime.cdr import ArrayEncoder, ArrayReader
from .arrays import all_finite
from .params import apply_node_scheduling, declare_all
from .run_services import RunServices
from .spin import ends_quietly, run_node

__all__ = ['ControllerNode', 'main']


class ControllerNode(Node):
    """Closes the loop over topics."""

    def __init__(self, **kwargs):
        super().__init__('controller_node', **kwargs)
        self.params = p = declare_all(self, CONTROLLER)
        apply_node_scheduling(self, p['cpus'], p['realtime_priority'])
        self.controller = None
        self.lockstep = p['mode'] == 'lockstep'
        self._sub = None
        self._reliability = None
        self._last_tag = None      # the step tag of the last answered request
        self.info = None
        self.k = 0
        self.rejected = 0
        self.pub = self.create_publisher(Float64MultiArray, p['command_topic'],
                                         qos.for_mode(p['mode'], 'command'))
        self._publish_raw = self.pub.handle.publish_raw    # bytes, without the wrapper
        # lockstep: the commands' readers (a recorder) acknowledge every window of steps
        # before the next answer goes out, as the plant's writers do (ReaderWait): the
        # command writer's keep-last history never drops a command a reader has not got
        spec = {s.name: s.default for s in PLANT}
        self._acks = (ReaderWait(spec['reader_ack_window'], spec['reader_ack_timeout'],
                                 'controller')
                      if self.lockstep else None)
        self._awaited = set(spec['wait_for_readers']) - {''}
        self._runs = RunFilter(p['run_id'])      # the run this controller follows
        self.create_subscription(String, p['info_topic'], self._on_info, qos.METADATA_READER)
        # ~/run_<id>/reset (RunServices): bound now for a given run, else when the plant's run
        # is heard (the parameters are rclpy's: read-only all, nothing to steer)
        self._run_services = RunServices(self, {'reset': (Trigger, self._srv_reset)})
        self._run_services.bind(p['run_id'], True)

    def _on_info(self, msg):
        try:
            info = json.loads(msg.data)
            n_y, n_u, dt = len(info['sensors']), len(info['inputs']), float(info['dt'])
            sensor_names = ','.join(str(s['name']) for s in info['sensors'])
            input_names = ','.join(str(i['name']) for i in info['inputs'])
            reliability = info.get('lockstep_reliability', 'reliable')
            measurement = qos.for_mode(self.params['mode'], 'measurement', reliability)
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            self.get_logger().error(f'unusable plant_info message: {exc}')
            return
        publishers = self.count_publishers(self.params['info_topic'])
        if not self._runs.accept(info.get('run_id'), publishers):
            self.get_logger().warning(
                f'ignored the plant_info of another run ({info.get("run_id")!r}; following '
                f'{self._runs.run_id!r}; {self._runs.foreign} ignored)',
                throttle_duration_sec=1.0)
            return
        self._run_services.bind(self._runs.run_id, self._runs.fixed)
        if reliability != self._reliability:   # the plant's QoS: a mismatch would not match
            if self._sub is not None:
                self.destroy_subscription(self._sub)
            self._sub = self.create_subscription(Float64MultiArray,
                                                 self.params['sensors_topic'],
                                                 self._on_sensors, measurement, raw=True)
            self._reliability = reliability
        if self.info is not None and (n_y, n_u, dt) == self._shape \
                and self._reader.run_id == (self._runs.run_id or None):
            return
        try:
            self.controller = load_controller(self.params['controller'], n_y, n_u, dt,
                                              Channels.from_info(info))
        except InputError as exc:
            self.get_logger().error(f'cannot build the controller: {exc}')
            self.exit_code = 2
            self.context.try_shutdown()
            return
        self.controller.reset()
        self.info, self._shape, self.dt = info, (n_y, n_u, dt), dt
        # commands go out serialized (cdr.py), in nodes.arrays.make_array's layout
        # ... carrying the run (cdr.run_dimension); sensors of another run are kept out
        run = self._runs.run_id
        self._encoder = ArrayEncoder(input_names, n_u, run)
        self._reader = ArrayReader(sensor_names, n_y, run)  # (any other layout is read too)
        self._admission = Admission(run, self._runs.fixed)
        self._last = None               # the last command sent (CDR bytes)
        self._last_tag = None
        self.get_logger().info(f'controller {self.params["controller"]!r}: {n_y} sensors -> '
                               f'{n_u} command(s), dt = {dt} s')

    @ends_quietly
    def _on_sensors(self, raw):
        if self.controller is None:
            return
        topic = self.params['sensors_topic']
        if len(raw) > MAX_MESSAGE_BYTES:             # refused before it is decoded
            self._admission.refuse(topic, why='too large')
            return
        try:
            y, tag, run = self._reader.read_run(raw)  # a read-only view of the received bytes
        except ValueError as exc:
            y, tag, why = None, None, f'malformed ({exc})'
        else:
            if not self._admission.accept(topic, run):      # another graph's plant
                self.get_logger().warning(
                    f'kept out sensors of another run ({run!r}; {self._admission.total} so '
                    'far)', throttle_duration_sec=1.0)
                return
            why = f'{len(y)} values' if len(y) != self._shape[0] else 'NaN or Inf'
        if y is None or len(y) != self._shape[0] or not all_finite(y):
            self.rejected += 1
            self.get_logger().warning(f'rejected a sensor message: {why}, expected '
                                      f'{self._shape[0]} finite values',
                                      throttle_duration_sec=1.0)
            return
        # the tag is echoed in lockstep and realtime (there the plant reads the command's age
        # from it); only in lockstep is a repeated tag a resend, answered from the cache
        if self.lockstep and tag is not None and tag == self._last_tag:
            self._publish_raw(self._last)    # a resent request: the same answer again
            return
        try:
            # a writable copy: a user's law may work on its input in place; the one call and
            # check of the law (controllers.step_law, as offline) names the law's class
            u = step_law(self.controller, self.k * self.dt, y.copy(), self._shape[1],
                         self.k if tag is None else tag)
        except ControllerError as exc:
            self._law_failed(exc)
            return
        self.k += 1
        if self._acks is not None and tag is not None and self._acks.due(tag):
            self._wait_for_acks(tag)
        values = u.tolist()
        # tagged with the request's step (untagged for a plant that does not tag)
        self._last, self._last_tag = self._encoder.encode(values, tag), tag
        self._publish_raw(self._last)

    def _wait_for_acks(self, tag):
        """Wait (bounded) until every reliable reader of the commands has acknowledged
        them all; one that does not is given up on, said once.
        """
        readers = [e.node_name for e in self.get_subscriptions_info_by_topic(
            self.pub.topic_name) if e.node_name in self._awaited]
        if not readers:      # only a recorder is waited for (as the plant does: without one,
            self._acks.skipped(tag)     # an acknowledgement can take a heartbeat period, 3 s)
            return
        t0 = time.perf_counter()
        ok = self.pub.wait_for_all_acked(Duration(nanoseconds=int(self._acks.timeout * 1e9)))
        warning = self._acks.waited(tag, time.perf_counter() - t0, ok, readers)
        if warning:
            self.get_logger().warning(warning)

    def _law_failed(self, exc):
        """The law raised or returned a bad command: the run ends with its error (logged in
        one line, which ``aeroservo-sim run`` reports), and the node exits with status 1.
        """
        if self.controller is None:
            return
        self.controller = None            # (messages already queued are not answered)
        self.get_logger().error(str(exc))
        self.exit_code = 1
        self.context.try_shutdown()

    def _srv_reset(self, request, response):
        if self.controller is not None:
            self.controller.reset()
        self.k = 0
        self._last_tag = None
        response.success = True
        response.message = 'controller reset'
        return response


def main(args=None):
    run_node(ControllerNode, args)


if __name__ == '__main__':
    main()
