"""The plant node's publishers and the messages it sends on them.

:class:`PlantPublishers` creates the plant's publishers (per-step outputs, ``/clock``, status,
description, diagnostics, and the optional named JointState topics) and writes on them: the
per-step messages serialized (:mod:`aeroservo_sim.runtime.cdr`: no message objects on the hot
path), the status and diagnostics, the resend of a lockstep request, and the wait for the
readers' acknowledgements before a bounded run's process ends.
"""
import json
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.qos_overriding_options import QoSOverridingOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Int32, String

from ..runtime.cdr import ArrayEncoder, encode_clock, encode_int32
from ..runtime.diagnostics import diagnose
from ..runtime.recording import region_tagged_topic
from . import qos
from .arrays import sim_time_msg

__all__ = ['PlantPublishers']


class PlantPublishers:
    """The plant's publishers, created for one configured core.

    Parameters
    ----------
    node : rclpy.node.Node
        The plant node (it creates the publishers and answers the graph queries).
    cfg : aeroservo_sim.runtime.parameters.PlantConfig
    core : aeroservo_sim.runtime.plant.PlantCore
        What is published.
    own : callable
        ``own(entity)``: the node's record of what configure created (destroyed on cleanup).
    """

    def __init__(self, node, cfg, core, own):
        self.node, self.core, self.sim = node, core, core.sim
        t = cfg.topics
        measurement = qos.for_mode(cfg.mode, 'measurement', cfg.lockstep_reliability)
        # every topic's QoS can be overridden as in ROS 2 (qos_overrides.<topic>.publisher.*)
        override = QoSOverridingOptions.with_default_policies

        def publisher(msg_type, topic, profile):
            return own(node.create_publisher(msg_type, topic, profile,
                                             qos_overriding_options=override()))
        self.pub_sensors = publisher(Float64MultiArray, t['sensors_topic'], measurement)
        self.pub_params = publisher(Float64MultiArray, t['parameters_topic'], measurement)
        self.pub_region = publisher(Int32, t['region_topic'], measurement)
        # the region again, tagged with the step and the run (Int32 has room for neither):
        # what a recorder of this run records as the region, so that another graph's
        # /region on the same domain never enters its bag (lockstep and realtime)
        self.pub_region_tagged = (
            publisher(Float64MultiArray, region_tagged_topic(t['region_topic']), measurement)
            if cfg.mode != 'freerun' else None)
        self.pub_state = (publisher(Float64MultiArray, t['state_topic'], measurement)
                          if cfg.publish_state else None)
        self.pub_status = publisher(String, t['status_topic'], qos.STATUS)
        self.pub_info = publisher(String, t['info_topic'], qos.METADATA)
        self.pub_clock = (publisher(Clock, '/clock', qos.CLOCK_WRITER) if not cfg.realtime
                          else None)
        self.pub_diagnostics = publisher(DiagnosticArray, '/diagnostics', qos.STATUS)
        self._named = None
        if cfg.named_topics:                    # JointState: names and a stamp per sample
            self._named = {key: publisher(JointState, f'{t[key]}_named', measurement)
                           for key in ('sensors_topic', 'parameters_topic', 'state_topic')}
            self._named_readers = [(key, pub.handle.get_subscription_count)
                                   for key, pub in self._named.items()]
        # the matched-reader counts of the per-step publishers (see _publish_all)
        self._sensors_handle = self.pub_sensors.handle     # publish_raw without the wrapper
        self._params_readers = self.pub_params.handle.get_subscription_count
        self._region_readers = self.pub_region.handle.get_subscription_count
        self._region_tagged_readers = (self.pub_region_tagged.handle.get_subscription_count
                                       if self.pub_region_tagged is not None else None)
        self._state_readers = (self.pub_state.handle.get_subscription_count
                               if self.pub_state is not None else None)
        self._clock_readers = (self.pub_clock.handle.get_subscription_count
                               if self.pub_clock is not None else None)
        # The per-step messages travel serialized (cdr.py: no message objects on the hot
        # path), in nodes.arrays.make_array's layout; in lockstep and realtime the sensors
        # carry the step index they belong to (nodes.arrays.step_tag).
        model, sub = core.model, self.sim.sub
        self._tag_steps = cfg.mode != 'freerun'
        # ... and every one its run (cdr.run_dimension): a second graph on the domain keeps out
        run = core.run_id
        self._enc_sensors = ArrayEncoder(','.join(sub.outputs), len(sub.outputs), run)
        self._enc_params = ArrayEncoder(','.join(q.name for q in model.nonlinear_parameters),
                                        len(sub.Cv), run)
        self._enc_state = ArrayEncoder(','.join(sub.states), sub.n_states, run)
        self._enc_region = ArrayEncoder('region', 1, run)
        self._sensors_raw = None           # the last sensors sent (resent as they are)

    def info(self):
        """The latched description (``plant_info``)."""
        self.pub_info.publish(String(data=json.dumps(self.core.info())))

    def outputs(self):
        """The outputs of the current step (``/clock`` first, then sensors, ...)."""
        try:
            self._publish_all()
        except Exception:
            # Ctrl-C: rclpy's signal handler may shut the context down in the middle of a
            # callback; publishing then fails, and there is nothing left to publish to
            if self.node.context.ok():
                raise

    def _publish_all(self):
        sim = self.sim
        # /clock goes first: a recorder stamps the other topics with the latest /clock. Each
        # per-step topic but the sensors is written only while it has a subscriber: every
        # publication costs 4-6 us of CPU in the lockstep loop even with no reader (cold
        # caches; bench/ros_plant.py), and these topics are volatile, so an unmatched
        # publication reaches nobody anyway. The count is the DDS writer's own (0.2 us).
        if self.pub_clock is not None and self._clock_readers():
            self.pub_clock.publish(encode_clock(sim.t))
        y = self.core.outputs()
        # tagged in lockstep (the protocol) and realtime (the command's age); the parameters
        # and the state too, so that a recorder counts the steps it missed of each
        tag = sim.k if self._tag_steps else None
        self._sensors_raw = raw = self._enc_sensors.encode(y.tolist(), tag)
        self._sensors_handle.publish_raw(raw)
        if self._params_readers():
            self.pub_params.publish(self._enc_params.encode(sim.parameters().tolist(), tag))
        if self._region_readers():
            self.pub_region.publish(encode_int32(int(sim.region)))
        if self._region_tagged_readers is not None and self._region_tagged_readers():
            self.pub_region_tagged.publish(self._enc_region.encode([float(sim.region)], tag))
        if self.pub_state is not None and self._state_readers():
            self.pub_state.publish(self._enc_state.encode(sim.x.tolist(), tag))
        if self._named is not None:
            self._publish_named(y)

    def _publish_named(self, y):
        """sensor_msgs/JointState of the sensors, nonlinear parameters and state, stamped
        with sim time (the plant's /clock) or, in realtime, the node's clock.
        """
        # (the matched-reader counts first: with no reader of any, nothing else is done, so
        # the option costs the lockstep loop three calls of about a microsecond per step)
        wanted = [key for key, readers in self._named_readers if readers()]
        if not wanted:
            return
        sim, model = self.sim, self.core.model
        stamp = (sim_time_msg(sim.t) if self.pub_clock is not None
                 else self.node.get_clock().now().to_msg())
        n = model.n
        for key in wanted:
            if key == 'sensors_topic':
                names, position, velocity = sim.sub.outputs, y.tolist(), []
            elif key == 'parameters_topic':
                names = [q.name for q in model.nonlinear_parameters]
                position, velocity = sim.parameters().tolist(), []
            else:
                names = model.coordinate_names
                position, velocity = sim.x[:n].tolist(), sim.x[n:2 * n].tolist()
            msg = JointState(name=names, position=position, velocity=velocity)
            msg.header.stamp = stamp
            self._named[key].publish(msg)

    def resend(self):
        """The last sensors again, as they were sent (a lockstep resend)."""
        self.pub_sensors.publish(self._sensors_raw)

    def sensor_readers(self):
        """How many readers the sensors topic has matched."""
        return self.pub_sensors.get_subscription_count()

    def status(self, status, previous):
        """The plant_status JSON object, and its ``/diagnostics`` entry (``previous``: the
        status of the report before, whose counters the new ones are compared with).
        """
        self.pub_status.publish(String(data=json.dumps(status)))
        level, message, values = diagnose(status, previous)
        model = self.core.model
        entry = DiagnosticStatus(
            level=bytes([level]), name=f'{self.node.get_fully_qualified_name()}: simulation',
            message=message, hardware_id=f'{model.name} ({model.content_hash})',
            values=[KeyValue(key=k, value=v) for k, v in values])
        array = DiagnosticArray(status=[entry])
        array.header.stamp = self.node.get_clock().now().to_msg()
        self.pub_diagnostics.publish(array)

    def foreign_publishers(self, command_topic):
        """Other nodes publishing on the plant's own topics (a second plant, a forged status;
        by the graph), and the publishers of the command topic when there is more than one:
        ``['/ns/node: /topic', ...]``.
        """
        node = self.node
        me = (node.get_namespace(), node.get_name())
        own = [p.topic_name for p in (self.pub_status, self.pub_info, self.pub_sensors,
                                      self.pub_params, self.pub_region, self.pub_clock)
               if p is not None]
        out = []
        for topic in own:
            for e in node.get_publishers_info_by_topic(topic):
                if (e.node_namespace, e.node_name) != me:
                    out.append(f'{_node_of(e)}: {topic}')
        commands = node.get_publishers_info_by_topic(command_topic)
        if len(commands) > 1:
            out += [f'{_node_of(e)}: {command_topic}' for e in commands]
        return sorted(set(out))

    def readers_of_nodes(self, names):
        """The nodes among ``names`` with a reader of the sensors topic (``['/ns/name']``)."""
        found = []
        for e in self.node.get_subscriptions_info_by_topic(self.pub_sensors.topic_name):
            if e.node_name in names:
                found.append(_node_of(e))
        return found

    def wait_for_acks(self, deadline):
        """Wait until every reliable reader of the per-step writers (``/clock``, sensors,
        parameters, region, state) has acknowledged all they hold, or the wall time
        ``deadline`` (``time.perf_counter()``) passes; best-effort readers are not waited
        for (DDS keeps no acknowledgements of theirs). Returns the topics not acknowledged
        in time (``[]``: all were).
        """
        late = []
        for pub in (self.pub_clock, self.pub_sensors, self.pub_params, self.pub_region,
                    self.pub_region_tagged, self.pub_state):
            if pub is None or pub.get_subscription_count() == 0:
                continue
            remaining = max(deadline - time.perf_counter(), 0.0)
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9))):
                late.append(pub.topic_name)
        return late

    def flush(self, deadline):
        """Let every reliable reader acknowledge what we published before the process ends.

        A reader that lags (a recorder, a probe on a loaded machine) would otherwise lose the
        last steps' sensors and state with the writer; the status alone is not enough.
        """
        logger = self.node.get_logger()
        for pub in (self.pub_status, self.pub_clock, self.pub_sensors, self.pub_params,
                    self.pub_region, self.pub_region_tagged, self.pub_state):
            if pub is None or pub.get_subscription_count() == 0:
                continue
            remaining = max(deadline - time.monotonic(), 0.0)
            try:
                if not pub.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9))):
                    logger.warning(f'{pub.topic_name}: not every reader '
                                   'acknowledged the last messages before exit')
            except Exception as exc:  # noqa: BLE001 - not supported by every RMW
                logger.debug(f'wait_for_all_acked: {exc!r}')
                time.sleep(min(0.2, remaining))


def _node_of(endpoint):
    """``/ns/name`` of a graph endpoint's node; DDS can know an endpoint a moment before the
    node that owns it (rmw reports ``_NODE_NAME_UNKNOWN_`` until then).
    """
    if endpoint.node_name.startswith('_NODE_NAME_UNKNOWN'):
        return 'a node not yet named'
    return f'{endpoint.node_namespace.rstrip("/")}/{endpoint.node_name}'
