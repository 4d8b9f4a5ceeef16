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
    sim time (``/clock`` is published). While a reader of a ``wait_for_readers`` node (the
    recorder) is matched, every ``reader_ack_window`` steps the plant waits for its reliable
    readers' acknowledgements (at most ``reader_ack_timeout``): a lossless recording.
``freerun``
    No controller; steps as fast as possible (in batches), publishing every step and ``/clock``.

The logic is :class:`aeroservo_sim.runtime.plant.PlantCore` (simulator, inputs, schedule,
status) and :class:`aeroservo_sim.runtime.lockstep.LockstepProtocol`; this node is the ROS
glue: its lifecycle, subscriptions, services and parameters. The stepping drivers are
:mod:`aeroservo_sim.nodes.plant_drivers`, the publishers
:mod:`aeroservo_sim.nodes.plant_publishers`.
See the README for topics, parameters and services.
"""
import json
import threading
import time

import numpy as np

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger

from ..inputs.errors import InputError
from ..runtime import lockstep as ls
from ..runtime.cdr import ArrayReader, decode_array
from ..runtime.parameters import PLANT, PlantConfig
from ..runtime.plant import PlantCore
from ..runtime.runs import MAX_MESSAGE_BYTES
from . import qos
from .arrays import all_finite
from .params import apply_node_scheduling, declare_all
from .plant_drivers import make_driver
from .plant_publishers import PlantPublishers
from .run_services import RunServices
from .spin import ends_quietly, run_node

__all__ = ['PlantNode', 'main']


class PlantNode(LifecycleNode):
    """The plant: :class:`~aeroservo_sim.runtime.plant.PlantCore` behind ROS topics.

    A lifecycle node: with ``lifecycle: false`` (the default) it configures and activates
    itself at start; with ``true`` a manager drives it (configure: load the model and build
    the database; activate: step; deactivate: pause; cleanup / shutdown: release).
    Configure makes the core, its publishers
    (:class:`~aeroservo_sim.nodes.plant_publishers.PlantPublishers`) and the mode's stepping
    driver (:func:`~aeroservo_sim.nodes.plant_drivers.make_driver`).
    """

    def __init__(self, **kwargs):
        # the parameter services are RunServices': the ones that set under the run's name
        super().__init__('plant_node', start_parameter_services=False, **kwargs)
        self.refused = {}                  # calls of the plain services refused (a run's)
        self._parameter_services = RunServices(self, parameters=True, refused=self.refused)
        self._controls = None              # pause, step, reset (RunServices, configure)
        # -- parameters ---------------------------------------------------------------------
        self.cfg = PlantConfig.from_values(declare_all(self, PLANT))
        self._parameter_services.bind(self.cfg.run_id, True)   # (none given: at configure)
        # a run's plain plant (lifecycle: false, run_id given) configures and activates
        # itself: a transition asked of it from outside is refused, as its plain services are
        change_state = getattr(self, '_service_change_state', None)
        if change_state is not None and not self.cfg.lifecycle and self.cfg.run_id:
            change_state.callback = self._refuse_transition
        self.core = None
        self.out = None                    # the publishers (PlantPublishers)
        self.driver = None                 # the stepping driver of the mode
        self._entities = []                # what configure creates and cleanup destroys
        self.lock = threading.RLock()    # the realtime thread and the executor share the core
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
        with self.lock:
            self.core.pause(True)
        self.publish_status()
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
        priority = apply_node_scheduling(self, cfg.cpus, cfg.realtime_priority)[1]
        # -- core objects -------------------------------------------------------------------
        self.core = core = PlantCore(cfg, log=self._log)
        core.paused = True                 # until activated
        core.on_change = self._on_changes  # the schedule's changes, and pauses of run_steps
        self.sim = core.sim
        if cfg.speed != self.sim.speed:          # 0: the model's flight.speed, now shown as is
            self._own_change = True
            self.set_parameters([Parameter('speed', Parameter.Type.DOUBLE, self.sim.speed)])
            self._own_change = False
        self.get_logger().info(f'database {core.database_file}: '
                               f'{len(core.database.speeds)} airspeed(s), ready in '
                               f'{core.database_ms:.1f} ms')
        self.lockstep = cfg.lockstep
        self.protocol = ls.LockstepProtocol(
            cfg.command_timeout, cfg.resend_timeout, cfg.timeout_policy,
            best_effort=cfg.lockstep_reliability == 'best_effort',
            max_timeouts=cfg.max_timeouts)
        # lockstep with a recorder: the waits that keep its recording lossless (ReaderWait)
        self.reader_wait = ls.ReaderWait(cfg.reader_ack_window, cfg.reader_ack_timeout)
        # commands in the layout the controller node writes them (others are read as well)
        self._cmd_reader = ArrayReader(','.join(i.name for i in core.model.inputs), core.nc,
                                       core.run_id)
        # -- publishers and subscriptions ---------------------------------------------------
        self.out = PlantPublishers(self, cfg, core, self._own)
        self._subscribe(cfg)
        self.out.info()
        # -- timers -------------------------------------------------------------------------
        # All on the steady clock, whatever use_sim_time says: the plant is the source of
        # /clock, so timers on sim time would wait for a clock that only they can advance.
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self.driver = make_driver(self, core, self.out, priority)
        self._own(self.create_timer(cfg.status_period, self.publish_status, clock=steady))
        self.driver.create_timers(steady, self._own)
        self.get_logger().info(f'{core.model.name} at {self.sim.speed} m/s, dt = {cfg.dt} s, '
                               f'{cfg.mode} mode, {len(core.model.regions)} regions')
        self.driver.start()

    def _activate(self):
        """Start stepping (unless ``start_paused`` outside a lifecycle manager)."""
        if self.cfg.start_paused and not self.cfg.lifecycle:
            return
        with self.lock:
            was, _ = self.core.pause(False)
            if was:
                self.driver.resume()

    def _release(self):
        """Stop stepping and destroy what :meth:`_configure` made."""
        if self.driver is not None:
            self.driver.stop()
        with self.lock:
            if self._controls is not None:
                self._controls.close()
                self._controls = None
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

    def _subscribe(self, cfg):
        """The subscriptions (command, pilot, gust, schedule) and the services."""
        t = cfg.topics
        # every topic's QoS can be overridden as in ROS 2 (qos_overrides.<topic>.subscription.*)
        override = QoSOverridingOptions.with_default_policies
        self.sub_command = self._own(self.create_subscription(
            Float64MultiArray, t['command_topic'], self._on_command,
            qos.for_mode(cfg.mode, 'command', cfg.lockstep_reliability), raw=True,
            qos_overriding_options=override()))
        # raw as well: a message's size is checked before it is decoded (runs.MAX_MESSAGE_BYTES)
        self._own(self.create_subscription(Float64MultiArray, t['pilot_topic'], self._on_pilot,
                                           qos.COMMAND, raw=True,
                                           qos_overriding_options=override()))
        self._own(self.create_subscription(Float64MultiArray, t['gust_topic'], self._on_gust,
                                           qos.COMMAND, raw=True,
                                           qos_overriding_options=override()))
        self._own(self.create_subscription(String, t['schedule_topic'], self._on_schedule,
                                           qos.METADATA_READER, raw=True))
        # under the run's name (~/run_<id>/pause); the plain ones refuse in a given run
        self._controls = RunServices(self, {'reset': (Trigger, self._srv_reset),
                                            'pause': (SetBool, self._srv_pause),
                                            'step': (Trigger, self._srv_step)},
                                     refused=self.refused)
        self._controls.bind(self.core.run_id, bool(cfg.run_id))
        self._parameter_services.bind(self.core.run_id, bool(cfg.run_id))

    def destroy_node(self):
        driver = getattr(self, 'driver', None)     # (also after a failed __init__)
        if driver is not None:
            driver.stop()
        super().destroy_node()

    # -- status -------------------------------------------------------------------------------
    def status(self, window=False):
        """The plant_status JSON object (``window``: the report that ends a window of the
        command-age statistics).
        """
        extra = self.protocol.counters()
        extra['refused_calls'] = dict(self.refused)     # plain service names, refused
        if self.lockstep:
            extra['reader_waits'] = self.reader_wait.counters()
        return self.core.status(extra, window)

    @ends_quietly
    def publish_status(self):
        """Publish the status and its diagnostics now (also the status timer's callback)."""
        try:
            foreign = self.out.foreign_publishers(self.sub_command.topic_name)
            with self.lock:
                if self.core is None:
                    return
                self.core.foreign_publishers = foreign
                status = self.status(window=True)
            previous, self._diagnosed = self._diagnosed, status
            self.out.status(status, previous)
        except Exception:
            if self.context.ok():      # see PlantPublishers.outputs: only a shutdown is forgiven
                raise

    # -- callbacks ----------------------------------------------------------------------------
    def _reject(self, topic, reason, count=True):
        """Count a bad message and warn (at most once a second per topic); ``count`` false:
        counted already (kept out of the run, ``core.admission``).
        """
        if count:
            self.core.counters['rejected'] += 1
        now = time.monotonic()
        if now - self._last_warning.get(topic, -1e9) >= 1.0:
            self._last_warning[topic] = now
            self.get_logger().warning(
                f'rejected a message on {topic}: {reason} ({self.core.counters["rejected"]} '
                f'rejected, {self.core.admission.total} kept out so far)')

    def _admitted(self, topic, raw, run_id=False):
        """False (counted, named, warned) for a message too large to decode, or, given its
        ``run_id``, of another run or none in a run started by ``aeroservo-sim run``.
        """
        admission = self.core.admission
        if run_id is False:
            if len(raw) <= MAX_MESSAGE_BYTES:
                return True
            admission.refuse(topic, why='too large')
            reason = f'{len(raw)} bytes, at most {MAX_MESSAGE_BYTES}'
        elif admission.accept(topic, run_id):
            return True
        else:
            reason = f'not of this run ({"run " + run_id if run_id else "no run id"})'
        self._reject(topic, f'kept out: {reason}', count=False)
        return False

    def _read_array(self, topic, raw, n, reader=None):
        """The values and step tag of a raw Float64MultiArray of this run with ``n`` finite
        values, or None (rejected and counted).
        """
        if not self._admitted(topic, raw):
            return None
        try:
            values, tag, run_id = (reader.read_run(raw) if reader is not None
                                   else decode_array(raw, run=True))
        except ValueError as exc:
            self._reject(topic, f'malformed message: {exc}')
            return None
        if not self._admitted(topic, raw, run_id):
            return None
        if len(values) != n or not all_finite(values):
            self._reject(topic, f'expected {n} finite value(s), got {len(values)}'
                                f'{"" if len(values) != n else " containing NaN or Inf"}')
            return None
        return values, tag

    @ends_quietly
    def _on_command(self, raw):
        read = self._read_array(self.cfg.topics['command_topic'], raw, self.core.nc,
                                self._cmd_reader)     # a read-only view of the received bytes
        if read is None:
            return
        u, tag = read
        if self.lockstep and self.protocol.command(tag, self.sim.k) == ls.DUPLICATE:
            return
        if not self.lockstep and tag is not None:
            self.protocol.peer_tags = True
        self.core.set_command(u, time.perf_counter(), tag)
        if self.lockstep and self.protocol.should_step(self.core.paused):
            self.driver.step()

    @ends_quietly
    def _on_pilot(self, raw):
        read = self._read_array(self.cfg.topics['pilot_topic'], raw, self.core.nc)
        if read is not None:
            self.core.pilot = read[0].copy()

    @ends_quietly
    def _on_gust(self, raw):
        read = self._read_array(self.cfg.topics['gust_topic'], raw, 3)  # (w, w_dot, w_ddot)
        if read is None:
            return
        if not self.core.has_gust:
            self._reject(self.cfg.topics['gust_topic'], 'the model has no gust input')
            return
        self.core.gust = read[0].copy()

    @ends_quietly
    def _on_schedule(self, raw):
        """The disturbances known in advance (disturbance_node, delivery: schedule): of this
        run only (a schedule without a run id is foreign to a run of ``aeroservo-sim run``),
        every entry checked before any is used (``PlantCore.set_schedule``).
        """
        topic = self.cfg.topics['schedule_topic']
        if self.core is None or not self._admitted(topic, raw):
            return
        try:
            data = json.loads(deserialize_message(raw, String).data)
            run_id, specs = data.get('run_id') or None, data['disturbances']
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            self._reject(topic, f'not a schedule ({exc!r})')
            return
        with self.lock:
            if self.core is None or not self._admitted(topic, raw, run_id):
                return
            try:
                self.core.set_schedule(specs)
            except (ValueError, TypeError) as exc:
                self._reject(topic, f'unusable disturbances: {exc}')
                return
        self.get_logger().info(f'{len(specs)} scheduled disturbance(s): '
                               + ', '.join(s.get('type', '?') for s in specs))

    def _on_changes(self, changes):
        """A scheduled change (or the end of lockstep single steps) was applied by the core,
        with the lock held: the ``speed`` parameter and the latched description follow it; a
        pause is reported at once.
        """
        speeds = [c.value for c in changes if c.name == 'speed']
        if speeds:
            self._own_change = True
            self.set_parameters([Parameter('speed', Parameter.Type.DOUBLE, self.sim.speed)])
            self._own_change = False
            self.out.info()
            self.get_logger().info(f'scheduled: airspeed now {self.sim.speed} m/s at step '
                                   f'{self.sim.k}', throttle_duration_sec=1.0)
        if self.core.paused:
            if any(c.name == 'pause' for c in changes):
                self.get_logger().info(f'scheduled: paused at step {self.sim.k}, t = '
                                       f'{self.sim.t:.6f} s')
            self.publish_status()

    def _on_set_parameters(self, params):
        if getattr(self, '_own_change', False) or not hasattr(self, 'cfg'):
            return SetParametersResult(successful=True)    # declaration, or our own update
        with self.lock:
            for prm in params:
                if prm.name == 'speed' and self.core is not None:
                    try:
                        self.core.set_speed(prm.value)
                    except (ValueError, TypeError) as exc:
                        return SetParametersResult(successful=False, reason=str(exc))
                    self.get_logger().info(f'airspeed now {self.sim.speed} m/s')
                    self.out.info()                       # the latched description follows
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

    def _refuse_transition(self, request, response):
        """``change_state`` of a run's plain plant: refused, counted and named."""
        name = f'{self.get_fully_qualified_name()}/change_state'
        self.refused[name] = self.refused.get(name, 0) + 1
        transition = request.transition.label or request.transition.id
        self.get_logger().warning(
            f'refused the lifecycle transition {transition!r} ({name}): a plant of run '
            f'{self.cfg.run_id} with lifecycle: false starts and stops itself '
            f'({self.refused[name]} refused)', throttle_duration_sec=1.0)
        response.success = False
        return response

    def _srv_reset(self, request, response):
        with self.lock:
            response.message = self.core.reset()
            response.success = True
            self.driver.restarted()        # step 0 again: its outputs go out again
            if not self.core.paused:
                self.driver.resume()
            return response

    def _srv_pause(self, request, response):
        with self.lock:
            was, response.message = self.core.pause(request.data)
            response.success = True
            if was and not self.core.paused:
                self.driver.resume()
            return response

    def _srv_step(self, request, response):
        with self.lock:
            if self.lockstep:     # the loop runs one more step: with its controller's answer
                was = self.core.paused
                response.success, response.message = self.core.run_steps(1)
                if response.success and was:
                    self.driver.resume()
                return response
            response.success, response.message = self.core.single_step()
            if response.success or self.core.paused:
                self.driver.publish()
            return response


def main(args=None):
    run_node(PlantNode, args)


if __name__ == '__main__':
    main()
