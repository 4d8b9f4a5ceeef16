"""plant_node: steps the switched discrete aeroservoelastic system and publishes its outputs.

Modes (parameter ``mode``, fixed at start):

``realtime``
    Steps at 1/dt of wall-clock time, in a dedicated thread that sleeps to absolute deadlines
    (``realtime_timing: thread``, the default) or from an rclpy timer (``timer``). The latest
    actuator command is held; overruns and period jitter are measured and reported in the
    status. After a late wake-up the steps owed are run at once (``overrun_policy:
    catch_up``, up to ``catch_up_limit``), so sim time stays locked to the wall clock; with
    ``skip`` one step per wake-up, as an rcl timer. The thread runs on the node's ``cpus``,
    with SCHED_FIFO ``realtime_priority + 1`` (when set): above the process's other threads.
``lockstep``
    Each step waits for the controller's command for that step: the plant publishes the
    sensors of step k, the controller answers, the plant steps
    (:mod:`aeroservo_sim.runtime.lockstep`). Deterministic, as fast as the loop allows, and on
    sim time (``/clock`` is published).
``freerun``
    No controller; steps as fast as possible (in batches), publishing every step and ``/clock``.

The logic is :class:`aeroservo_sim.runtime.plant.PlantCore` (simulator, inputs, schedule,
status) and :class:`aeroservo_sim.runtime.lockstep.LockstepProtocol`; this node is the ROS
glue. See the README for topics, parameters and services.
"""
import json
import os
import sys
import threading
import time

import numpy as np

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos_overriding_options import QoSOverridingOptions
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int32, String
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from ..inputs.errors import InputError
from ..runtime import lockstep as ls
from ..runtime.diagnostics import diagnose
from ..runtime.parameters import PLANT, PlantConfig
from ..runtime.plant import PlantCore
from ..runtime.timing import freeze_heap, periodic
from . import qos
from .arrays import all_finite, array_from_msg, sim_time_msg
from ..runtime.cdr import ArrayEncoder, ArrayReader, encode_clock, encode_int32
from .params import apply_node_scheduling, declare_all
from .spin import ends_quietly, run_node

__all__ = ['PlantNode', 'main']

_FREERUN_BATCH = 200
#: Wall time [s] a bounded run's end waits at most for its reliable readers to acknowledge the
#: last messages (a loaded recorder can be a second or more behind; 2 s was once too short).
FLUSH_LIMIT_S = 5.0


class PlantNode(LifecycleNode):
    """The plant: :class:`~aeroservo_sim.runtime.plant.PlantCore` behind ROS topics.

    A lifecycle node: with ``lifecycle: false`` (the default) it configures and activates
    itself at start; with ``true`` a manager drives it (configure: load the model and build
    the database; activate: step; deactivate: pause; cleanup / shutdown: release).
    """

    def __init__(self, **kwargs):
        super().__init__('plant_node', **kwargs)
        # -- parameters ---------------------------------------------------------------------
        self.cfg = PlantConfig.from_values(declare_all(self, PLANT))
        self.core = None
        self._entities = []                # what configure creates and cleanup destroys
        self._stepper = None
        self._lock = threading.RLock()   # the realtime thread and the executor share the core
        self._stop = threading.Event()
        self._last_warning = {}
        self._diagnosed = None
        self._own_change = False
        self._configure_error = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if not self.cfg.lifecycle:         # unmanaged: through the states at once
            self.trigger_configure()
            if self._configure_error is not None:
                raise self._configure_error    # one line and exit 2 (run_node)
            self.trigger_activate()

    # -- lifecycle ----------------------------------------------------------------------------
    def on_configure(self, state):
        try:
            self._configure()
        except InputError as exc:
            self._configure_error = exc
            if self.cfg.lifecycle:
                self.get_logger().error(f'configure failed: {exc}')
            self._release()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        self._activate()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state):
        with self._lock:
            self.core.pause(True)
        self._publish_status()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state):
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state):
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _configure(self):
        """Load the model, build the database and create the interfaces (paused)."""
        cfg = self.cfg
        self._priority = apply_node_scheduling(self, cfg.cpus, cfg.realtime_priority)[1]
        # -- core objects -------------------------------------------------------------------
        self.core = core = PlantCore(cfg, log=self._log)
        core.paused = True                 # until activated
        self.sim = core.sim
        if cfg.speed != self.sim.speed:          # 0: the model's flight.speed, now shown as is
            self._own_change = True
            self.set_parameters([Parameter('speed', Parameter.Type.DOUBLE, self.sim.speed)])
            self._own_change = False
        self.get_logger().info(f'database {core.database_file}: '
                               f'{len(core.database.speeds)} airspeed(s), ready in '
                               f'{core.database_ms:.1f} ms')
        self.lockstep = cfg.lockstep
        self._tag_steps = cfg.mode != 'freerun'
        self.protocol = ls.LockstepProtocol(
            cfg.command_timeout, cfg.resend_timeout, cfg.timeout_policy,
            best_effort=cfg.lockstep_reliability == 'best_effort',
            max_timeouts=cfg.max_timeouts)
        # -- publishers and subscriptions ---------------------------------------------------
        self._create_interfaces(cfg)
        self._publish_info()
        # -- timers -------------------------------------------------------------------------
        # All on the steady clock, whatever use_sim_time says: the plant is the source of
        # /clock, so timers on sim time would wait for a clock that only they can advance.
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        timer = self._own(self.create_timer(cfg.status_period, self._publish_status,
                                            clock=steady))
        if cfg.realtime and cfg.realtime_timing == 'timer':
            self._own(self.create_timer(cfg.dt, self._on_tick, clock=steady))
        elif cfg.realtime:
            self._stop.clear()
            self._stepper = threading.Thread(target=self._realtime_loop, daemon=True,
                                             name='plant_realtime')
        elif cfg.mode == 'freerun':
            self._own(self.create_timer(1e-4, self._on_freerun, clock=steady))
        else:
            self._start_timer = self._own(self.create_timer(0.05, self._lockstep_start,
                                                            clock=steady))
            self._own(self.create_timer(min(0.05, cfg.command_timeout / 4,
                                            cfg.resend_timeout / 2),
                                        self._lockstep_watchdog, clock=steady))
        del timer
        self.get_logger().info(f'{core.model.name} at {self.sim.speed} m/s, dt = {cfg.dt} s, '
                               f'{cfg.mode} mode, {len(core.model.regions)} regions')
        if self._stepper is not None:
            # a callback of the executor thread holding the GIL delays the stepper by at most
            # this long (the default is 5 ms, five periods)
            sys.setswitchinterval(min(sys.getswitchinterval(), 2e-4))
            freeze_heap()         # before the first period: a full collection takes ~30 ms
            self._stepper.start()

    def _activate(self):
        """Start stepping (unless ``start_paused`` outside a lifecycle manager)."""
        if self.cfg.start_paused and not self.cfg.lifecycle:
            return
        with self._lock:
            was, _ = self.core.pause(False)
            if was and self.lockstep and self.protocol.started:
                self._request()

    def _release(self):
        """Stop stepping and destroy what :meth:`_configure` made."""
        stepper, self._stepper = self._stepper, None
        if stepper is not None:
            self._stop.set()
            if stepper.is_alive() and stepper is not threading.current_thread():
                stepper.join(2.0)
        with self._lock:
            for kind, entity in reversed(self._entities):
                try:
                    if kind == 'timer':
                        entity.cancel()
                    getattr(self, f'destroy_{kind}')(entity)
                except Exception:  # noqa: BLE001 - already gone with the context
                    pass
            self._entities = []
            self.core = None

    def _own(self, entity):
        kind = {'Publisher': 'publisher', 'Subscription': 'subscription', 'Service': 'service',
                'Timer': 'timer'}[type(entity).__name__]
        self._entities.append((kind, entity))
        return entity

    def _log(self, level, message):
        # one call site per severity: rclpy's logger refuses a site that changes severity
        logger = self.get_logger()
        if level == 'error':
            logger.error(message)
        elif level == 'warning':
            logger.warning(message)
        else:
            logger.info(message)

    def _create_interfaces(self, cfg):
        t = cfg.topics
        measurement = qos.for_mode(cfg.mode, 'measurement', cfg.lockstep_reliability)
        # every topic's QoS can be overridden as in ROS 2 (qos_overrides.<topic>.publisher.*)
        override = QoSOverridingOptions.with_default_policies

        def publisher(msg_type, topic, profile):
            return self._own(self.create_publisher(msg_type, topic, profile,
                                                   qos_overriding_options=override()))
        self.pub_sensors = publisher(Float64MultiArray, t['sensors_topic'], measurement)
        self.pub_params = publisher(Float64MultiArray, t['parameters_topic'], measurement)
        self.pub_region = publisher(Int32, t['region_topic'], measurement)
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
        self._state_readers = (self.pub_state.handle.get_subscription_count
                               if self.pub_state is not None else None)
        self._clock_readers = (self.pub_clock.handle.get_subscription_count
                               if self.pub_clock is not None else None)
        self.sub_command = self._own(self.create_subscription(
            Float64MultiArray, t['command_topic'], self._on_command,
            qos.for_mode(cfg.mode, 'command', cfg.lockstep_reliability), raw=True,
            qos_overriding_options=override()))
        self._own(self.create_subscription(Float64MultiArray, t['pilot_topic'], self._on_pilot,
                                           qos.COMMAND, qos_overriding_options=override()))
        self._own(self.create_subscription(Float64MultiArray, t['gust_topic'], self._on_gust,
                                           qos.COMMAND, qos_overriding_options=override()))
        self._own(self.create_subscription(String, t['schedule_topic'], self._on_schedule,
                                           qos.METADATA))
        self._own(self.create_service(Trigger, '~/reset', self._srv_reset))
        self._own(self.create_service(SetBool, '~/pause', self._srv_pause))
        self._own(self.create_service(Trigger, '~/step', self._srv_step))
        # The per-step messages travel serialized (cdr.py: no message objects on the hot
        # path), in nodes.arrays.make_array's layout; in lockstep the sensors carry the step
        # index they belong to (nodes.arrays.step_tag).
        model, sub = self.core.model, self.sim.sub
        self._enc_sensors = ArrayEncoder(','.join(sub.outputs), len(sub.outputs))
        self._enc_params = ArrayEncoder(','.join(q.name for q in model.nonlinear_parameters),
                                        len(sub.Cv))
        self._enc_state = ArrayEncoder(','.join(sub.states), sub.n_states)
        # commands in the layout the controller node writes them (others are read as well)
        self._cmd_reader = ArrayReader(','.join(i.name for i in model.inputs), self.core.nc)
        self._sensors_raw = None           # the last sensors sent (resent as they are)

    def destroy_node(self):
        stepper = getattr(self, '_stepper', None)     # (also after a failed __init__)
        if stepper is not None:
            self._stop.set()
            if stepper.is_alive() and stepper is not threading.current_thread():
                stepper.join(2.0)
        super().destroy_node()

    # -- publishing ---------------------------------------------------------------------------
    def _publish_info(self):
        self.pub_info.publish(String(data=json.dumps(self.core.info())))

    def _publish_outputs(self):
        try:
            self._publish_all()
        except Exception:
            # Ctrl-C: rclpy's signal handler may shut the context down in the middle of a
            # callback; publishing then fails, and there is nothing left to publish to
            if self.context.ok():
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
        # tagged in lockstep (the protocol) and realtime (the command's age)
        self._sensors_raw = raw = self._enc_sensors.encode(
            y.tolist(), sim.k if self._tag_steps else None)
        self._sensors_handle.publish_raw(raw)
        if self._params_readers():
            self.pub_params.publish(self._enc_params.encode(sim.parameters().tolist()))
        if self._region_readers():
            self.pub_region.publish(encode_int32(int(sim.region)))
        if self.pub_state is not None and self._state_readers():
            self.pub_state.publish(self._enc_state.encode(sim.x.tolist()))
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
                 else self.get_clock().now().to_msg())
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

    def status(self, window=False):
        """The plant_status JSON object (``window``: the report that ends a window of the
        command-age statistics).
        """
        return self.core.status(self.protocol.counters(), window)

    @ends_quietly
    def _publish_status(self):
        try:
            foreign = self._foreign_publishers()
            with self._lock:
                if self.core is None:
                    return
                self.core.foreign_publishers = foreign
                status = self.status(window=True)
            self.pub_status.publish(String(data=json.dumps(status)))
            self._publish_diagnostics(status)
        except Exception:
            if self.context.ok():      # see _publish_outputs: only a shutdown is forgiven
                raise

    def _foreign_publishers(self):
        """Other nodes publishing on the plant's own topics (a second plant, a forged status;
        by the graph), and the publishers of the command topic when there is more than one:
        ``['/ns/node: /topic', ...]``.
        """
        me = (self.get_namespace(), self.get_name())
        own = [p.topic_name for p in (self.pub_status, self.pub_info, self.pub_sensors,
                                      self.pub_params, self.pub_region, self.pub_clock)
               if p is not None]
        out = []
        for topic in own:
            for e in self.get_publishers_info_by_topic(topic):
                if (e.node_namespace, e.node_name) != me:
                    out.append(f'{_node_of(e)}: {topic}')
        commands = self.get_publishers_info_by_topic(self.sub_command.topic_name)
        if len(commands) > 1:
            out += [f'{_node_of(e)}: {self.sub_command.topic_name}' for e in commands]
        return sorted(set(out))

    def _publish_diagnostics(self, status):
        level, message, values = diagnose(status, self._diagnosed)
        self._diagnosed = status
        entry = DiagnosticStatus(
            level=bytes([level]), name=f'{self.get_fully_qualified_name()}: simulation',
            message=message, hardware_id=f'{self.core.model.name} ({self.core.model.content_hash})',
            values=[KeyValue(key=k, value=v) for k, v in values])
        array = DiagnosticArray(status=[entry])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diagnostics.publish(array)

    # -- stepping -----------------------------------------------------------------------------
    def _advance(self):
        """One step; on divergence the status goes out at once (and a bounded run ends)."""
        if self.core.advance():
            return True
        if self.sim.status == 'diverged':
            self._publish_status()
            if self.cfg.duration > 0:
                self._publish_outputs()
                self._end_run(0)
        return False

    def _finish_if_done(self):
        if self.core.finished:
            self._publish_outputs()
            self._publish_status()
            self.get_logger().info(f'finished: {self.sim.k} steps, t = {self.sim.t:.4f} s')
            self._end_run(0)

    def _end_run(self, code):
        """A bounded run is over (``duration`` > 0: finished, diverged, timed out): let the
        readers take the last messages, then end the process with ``code`` (a launch file
        shuts the graph down with it). A run without a duration stays up for reset.
        """
        if self.cfg.duration <= 0:
            return
        self._flush(deadline=time.monotonic() + FLUSH_LIMIT_S)
        self.exit_code = code
        self.context.try_shutdown()         # ends the spin: the process exits with code

    def _flush(self, deadline):
        """Let every reliable reader acknowledge what we published before the process ends.

        A reader that lags (a recorder, a probe on a loaded machine) would otherwise lose the
        last steps' sensors and state with the writer; the status alone is not enough.
        """
        for pub in (self.pub_status, self.pub_clock, self.pub_sensors, self.pub_params,
                    self.pub_region, self.pub_state):
            if pub is None or pub.get_subscription_count() == 0:
                continue
            remaining = max(deadline - time.monotonic(), 0.0)
            try:
                if not pub.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9))):
                    self.get_logger().warning(f'{pub.topic_name}: not every reader '
                                              'acknowledged the last messages before exit')
            except Exception as exc:  # noqa: BLE001 - not supported by every RMW
                self.get_logger().debug(f'wait_for_all_acked: {exc!r}')
                time.sleep(min(0.2, remaining))

    # realtime ------------------------------------------------------------------------------
    @ends_quietly
    def _on_tick(self):       # (no argument: rclpy would pass a TimerInfo)
        with self._lock:
            self._tick(time.perf_counter())

    def _realtime_loop(self):
        """The realtime stepping thread: sleep to the next absolute deadline, tick, repeat.

        A wake-up that comes more than a period late skips the deadlines it missed (as rcl
        timers do; the jitter statistics count them); ``_tick`` then runs the steps those
        periods owe (``overrun_policy``).
        """
        if self._priority:
            # one above the process's other threads (executor, DDS), which share its CPUs and
            # its SCHED_FIFO priority: none of them delays a wake-up by running on
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO,
                                      os.sched_param(min(self._priority + 1, 99)))
            except OSError as exc:
                self.get_logger().warning(f'stepping thread priority: {exc}')
        try:
            for now, k in periodic(self.cfg.dt,
                                   lambda: not self._stop.is_set() and self.context.ok(),
                                   index=True):
                with self._lock:
                    self._tick(now, k)
        except Exception as exc:  # noqa: BLE001 - a dead stepping thread must not be silent
            if self.context.ok():
                self.get_logger().error(f'realtime stepping stopped: {exc!r}')
                self.exit_code = 1
                self.context.try_shutdown()

    def _tick(self, now, period=None):
        """A realtime wake-up at ``now``, serving deadline ``period`` when it is known (the
        stepping thread; an rclpy timer's wake-ups are placed by their time).
        """
        for _ in range(self.core.due(now, period)):   # more than one: catching up
            if not self._advance():
                break
            self._publish_outputs()
        self._finish_if_done()

    # freerun -------------------------------------------------------------------------------
    @ends_quietly
    def _on_freerun(self):
        if self.core.paused:
            return
        for _ in range(_FREERUN_BATCH):
            if not self._advance():
                break
            self._publish_outputs()
            if self.core.finished:
                break
        self._finish_if_done()

    # lockstep: publish y[k], wait for u[k], step, publish y[k+1], ... ------------------------
    def _lockstep_start(self):
        # matched both ways: our sensors reach a subscriber, and a command publisher reaches us
        if self.pub_sensors.get_subscription_count() == 0 \
                or self.sub_command.get_publisher_count() == 0:
            return
        self._start_timer.cancel()
        self.get_logger().info('controller connected: lockstep running')
        if self.protocol.start(time.perf_counter(), self.core.paused):
            self._request()

    def _request(self):
        self._publish_outputs()
        self.protocol.requested(time.perf_counter())

    @ends_quietly
    def _lockstep_watchdog(self):
        action = self.protocol.tick(time.perf_counter(), self.core.paused)
        if action == ls.REQUEST:
            self._request()
        elif action == ls.RESEND:
            # best effort: the request or its answer was lost, or is late: send the same
            # tagged sensors again; the controller answers a repeated tag from its cache
            try:
                self.pub_sensors.publish(self._sensors_raw)
            except Exception:
                if self.context.ok():
                    raise
                return
            self.protocol.resent(time.perf_counter())
        elif action == ls.STOP:
            p = self.protocol
            why = ('timeout_policy stop' if p.timeout_policy == 'stop'
                   else f'{p.in_a_row} timeouts in a row, max_timeouts')
            self.get_logger().error(f'no command within {self.cfg.command_timeout} s at '
                                    f'step {self.sim.k}: stopping ({why})')
            self.core.stopped = 'timeout'
            self._publish_status()
            self._end_run(1)
        elif action == ls.HOLD:
            self.get_logger().warning(f'no command within {self.cfg.command_timeout} s at '
                                      f'step {self.sim.k}: holding the last command')
            self._lockstep_step()

    def _lockstep_step(self):
        self.protocol.stepped()
        if self._advance():
            if self.core.finished:
                self._finish_if_done()
                return
            self._request()

    # -- callbacks ----------------------------------------------------------------------------
    def _reject(self, topic, reason):
        """Count a bad message and warn (at most once a second per topic)."""
        self.core.counters['rejected'] += 1
        now = time.monotonic()
        if now - self._last_warning.get(topic, -1e9) >= 1.0:
            self._last_warning[topic] = now
            self.get_logger().warning(f'rejected a message on {topic}: {reason} '
                                      f'({self.core.counters["rejected"]} rejected so far)')

    @ends_quietly
    def _on_command(self, raw):
        topic, nc = self.cfg.topics['command_topic'], self.core.nc
        try:
            u, tag = self._cmd_reader.read(raw)    # a read-only view of the received bytes
        except ValueError as exc:
            self._reject(topic, f'malformed message: {exc}')
            return
        if len(u) != nc or not all_finite(u):
            self._reject(topic, f'expected {nc} finite value(s), got {len(u)}'
                                f'{"" if len(u) != nc else " containing NaN or Inf"}')
            return
        if self.lockstep and self.protocol.command(tag, self.sim.k) == ls.DUPLICATE:
            return
        if not self.lockstep and tag is not None:
            self.protocol.peer_tags = True
        self.core.set_command(u, time.perf_counter(), tag)
        if self.lockstep and self.protocol.should_step(self.core.paused):
            self._lockstep_step()

    def _on_pilot(self, msg):
        u = array_from_msg(msg, self.core.nc)
        if u is None:
            self._reject(self.cfg.topics['pilot_topic'],
                         f'expected {self.core.nc} finite values')
            return
        self.core.pilot = u

    def _on_gust(self, msg):
        g = array_from_msg(msg, 3)
        if g is None or not self.core.has_gust:
            self._reject(self.cfg.topics['gust_topic'],
                         'expected 3 finite values (w, w_dot, w_ddot)' if self.core.has_gust
                         else 'the model has no gust input')
            return
        self.core.gust = g

    def _on_schedule(self, msg):
        """The disturbances known in advance (disturbance_node, delivery: schedule)."""
        topic = self.cfg.topics['schedule_topic']
        try:
            data = json.loads(msg.data)
            run_id, specs = data.get('run_id'), data['disturbances']
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            self._reject(topic, f'not a schedule ({exc!r})')
            return
        with self._lock:
            if self.core is None:
                return
            if run_id not in (None, '', self.core.run_id):
                self._reject(topic, f'a schedule of another run ({run_id!r})')
                return
            try:
                self.core.set_schedule(specs)
            except (ValueError, TypeError) as exc:
                self._reject(topic, f'unusable disturbances: {exc}')
                return
        self.get_logger().info(f'{len(specs)} scheduled disturbance(s): '
                               + ', '.join(s.get('type', '?') for s in specs))

    def _on_set_parameters(self, params):
        if getattr(self, '_own_change', False) or not hasattr(self, 'cfg'):
            return SetParametersResult(successful=True)    # declaration, or our own update
        with self._lock:
            for prm in params:
                if prm.name == 'speed' and self.core is not None:
                    try:
                        self.core.set_speed(prm.value)
                    except (ValueError, TypeError) as exc:
                        return SetParametersResult(successful=False, reason=str(exc))
                    self.get_logger().info(f'airspeed now {self.sim.speed} m/s')
                    self._publish_info()                  # the latched description follows
                elif hasattr(self.cfg, prm.name):
                    spec = next((s for s in PLANT if s.name == prm.name), None)
                    if spec is not None and spec.choices and prm.value not in spec.choices:
                        return SetParametersResult(
                            successful=False,
                            reason=f'{prm.name} must be one of {list(spec.choices)}')
                    setattr(self.cfg, prm.name, prm.value)
                    if self.core is not None and prm.name == 'safe_command':
                        safe = np.asarray(prm.value, float)
                        if safe.size != self.core.nc or not np.all(np.isfinite(safe)):
                            return SetParametersResult(
                                successful=False, reason=f'safe_command needs '
                                f'{self.core.nc} finite value(s)')
                        self.core.safe_command = safe
                    if self.core is not None and prm.name in (
                            'command_timeout', 'resend_timeout', 'timeout_policy',
                            'max_timeouts'):
                        setattr(self.protocol, prm.name, prm.value)
            return SetParametersResult(successful=True)

    def _srv_reset(self, request, response):
        with self._lock:
            response.message = self.core.reset()
            response.success = True
            if self.lockstep and not self.core.paused and self.protocol.started:
                self._request()
            return response

    def _srv_pause(self, request, response):
        with self._lock:
            was, response.message = self.core.pause(request.data)
            response.success = True
            if was and not self.core.paused and self.lockstep and self.protocol.started:
                self._request()
            return response

    def _srv_step(self, request, response):
        with self._lock:
            response.success, response.message = self.core.single_step()
            if response.success or self.core.paused:
                self._publish_outputs()
            return response


def _node_of(endpoint):
    """``/ns/name`` of a graph endpoint's node; DDS can know an endpoint a moment before the
    node that owns it (rmw reports ``_NODE_NAME_UNKNOWN_`` until then).
    """
    if endpoint.node_name.startswith('_NODE_NAME_UNKNOWN'):
        return 'a node not yet named'
    return f'{endpoint.node_namespace.rstrip("/")}/{endpoint.node_name}'


def main(args=None):
    run_node(PlantNode, args)


if __name__ == '__main__':
    main()
