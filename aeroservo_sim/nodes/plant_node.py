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
    sensors of step k, the controller answers, the plant steps. Deterministic, as fast as the
    loop allows, and on sim time (``/clock`` is published).
``freerun``
    No controller; steps as fast as possible (in batches), publishing every step and ``/clock``.

See the README for topics, parameters and services.
"""
import json
import os
import sys
import threading
import time

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int32, String
from std_srvs.srv import SetBool, Trigger

from ..database import RuntimeDatabase
from ..errors import InputError
from ..model import load_model
from ..simulate import BACKENDS, Simulator, initial_state
from . import qos
from .cdr import ArrayEncoder, ArrayReader, encode_clock, encode_int32
from .rosutil import (JitterStats, StepSchedule, all_finite, array_from_msg, declare,
                      declare_scheduling, ends_quietly, freeze_heap, periodic, run_node)

__all__ = ['PlantNode', 'main', 'MODES']

MODES = ('realtime', 'lockstep', 'freerun')
_FREERUN_BATCH = 200


def _default_model():
    try:
        from ament_index_python.packages import get_package_share_directory
        share = get_package_share_directory('aeroservo_sim')
        path = os.path.join(share, 'config', 'models', 'conner_freeplay.yaml')
        if os.path.exists(path):
            return path
    except Exception:  # no ament index outside a ROS 2 install: use the source tree
        pass
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return os.path.join(here, 'config', 'models', 'conner_freeplay.yaml')


class PlantNode(Node):
    """The plant: core :class:`~aeroservo_sim.simulate.Simulator` behind ROS topics."""

    def __init__(self, **kwargs):
        super().__init__('plant_node', **kwargs)
        # -- parameters ---------------------------------------------------------------------
        p = {}
        p['model'] = declare(self, 'model', '', 'model file (YAML); empty: the shipped '
                             'conner_freeplay.yaml', read_only=True) or _default_model()
        p['database'] = declare(self, 'database', '',
                                'run-time database file (.npz); built if missing or stale; '
                                'empty: next to the cache folder ~/.cache/aeroservo_sim',
                                read_only=True)
        p['dt'] = declare(self, 'dt', 0.001, 'time step [s]', read_only=True,
                          range=(1e-5, 0.1))
        p['speed'] = declare(self, 'speed', 17.447,
                             'airspeed [m/s]; may change at run time (database switched)',
                             range=(0.1, 500.0))
        p['mode'] = declare(self, 'mode', 'lockstep', 'realtime | lockstep | freerun',
                            read_only=True)
        p['switching'] = declare(self, 'switching', 'event', 'region switching: event | step',
                                 read_only=True)
        p['backend'] = declare(self, 'backend', 'auto',
                               'stepping arithmetic: auto | numpy | compiled (numba; auto: '
                               'compiled where available)', read_only=True)
        p['initial'] = declare(self, 'initial', ['alpha=0.01'],
                               'initial coordinates/rates as NAME=VALUE [m, rad, per s]',
                               read_only=True)
        p['duration'] = declare(self, 'duration', 0.0,
                                'stop after this sim time [s] and exit; 0: run until stopped',
                                range=(0.0, 1e7))
        p['publish_state'] = declare(self, 'publish_state', False,
                                     'also publish the full state vector')
        p['status_period'] = declare(self, 'status_period', 0.5,
                                     'wall time between status messages [s]',
                                     range=(0.01, 60.0))
        p['command_timeout'] = declare(self, 'command_timeout', 1.0,
                                       'lockstep: wall time to wait for a command [s]',
                                       range=(0.001, 3600.0))
        p['timeout_policy'] = declare(self, 'timeout_policy', 'hold',
                                      'lockstep on timeout: hold (last command) | stop')
        p['lockstep_reliability'] = declare(
            self, 'lockstep_reliability', 'reliable',
            'lockstep QoS of sensors, parameters, region, state and command: reliable | '
            'best_effort (faster; losses recovered by tagged resends)', read_only=True)
        p['resend_timeout'] = declare(
            self, 'resend_timeout', 0.02,
            'lockstep, best_effort: resend the step-tagged sensors after this wall time '
            'without an answer (to a controller that tags its commands) [s]',
            range=(0.001, 3600.0))
        p['stale_command_timeout'] = declare(
            self, 'stale_command_timeout', 0.05,
            'realtime: a command older than this [s] is replaced by safe_command',
            range=(0.0, 3600.0))
        p['safe_command'] = declare(self, 'safe_command', [0.0],
                                    'command used when commands are stale (one per input)')
        p['start_paused'] = declare(self, 'start_paused', False, 'wait for pause(false)')
        p['realtime_timing'] = declare(
            self, 'realtime_timing', 'thread',
            'realtime: thread (a stepping thread sleeping to absolute deadlines) | timer (an '
            'rclpy timer)', read_only=True)
        p['overrun_policy'] = declare(
            self, 'overrun_policy', 'catch_up',
            'realtime, after a late wake-up: catch_up (run the steps owed at once: sim time '
            'stays locked to the wall clock) | skip (one step per wake-up, as an rcl timer)',
            read_only=True)
        p['catch_up_limit'] = declare(
            self, 'catch_up_limit', 200, 'realtime, catch_up: most steps run in one wake-up; '
            'beyond it the owed steps are dropped (missed: sim time falls behind)',
            integer=True, range=(1, 100000), read_only=True)
        for topic, default in (('sensors_topic', 'sensors'),
                               ('parameters_topic', 'nonlinear_parameters'),
                               ('region_topic', 'region'), ('state_topic', 'state'),
                               ('status_topic', 'plant_status'), ('info_topic', 'plant_info'),
                               ('command_topic', 'actuator_command'),
                               ('gust_topic', 'gust'), ('pilot_topic', 'pilot_command')):
            p[topic] = declare(self, topic, default, f'topic name ({default})', read_only=True)
        self.params = p
        if p['mode'] not in MODES:
            raise InputError(f'must be one of {MODES}, got {p["mode"]!r}', 'plant_node', 'mode')
        if p['timeout_policy'] not in ('hold', 'stop'):
            raise InputError("must be 'hold' or 'stop'", 'plant_node', 'timeout_policy')
        if p['backend'] not in BACKENDS:
            raise InputError(f'must be one of {BACKENDS}, got {p["backend"]!r}', 'plant_node',
                             'backend')
        if p['realtime_timing'] not in ('thread', 'timer'):
            raise InputError(f"must be 'thread' or 'timer', got {p['realtime_timing']!r}",
                             'plant_node', 'realtime_timing')
        if p['overrun_policy'] not in StepSchedule.POLICIES:
            raise InputError(f'must be one of {StepSchedule.POLICIES}, got '
                             f'{p["overrun_policy"]!r}', 'plant_node', 'overrun_policy')
        if p['lockstep_reliability'] not in qos.RELIABILITIES:
            raise InputError(f'must be one of {qos.RELIABILITIES}, got '
                             f'{p["lockstep_reliability"]!r}', 'plant_node',
                             'lockstep_reliability')
        self._priority = declare_scheduling(self)[1]
        # -- core objects -------------------------------------------------------------------
        self.model = load_model(p['model'])
        db_path = p['database'] or os.path.join(
            os.path.expanduser('~'), '.cache', 'aeroservo_sim',
            f'{self.model.name}_{self.model.content_hash}_dt{p["dt"]:g}.npz')
        t0 = time.perf_counter()
        self.database = RuntimeDatabase.open(db_path, self.model, p['dt'], speeds=[p['speed']])
        self.get_logger().info(f'database {db_path}: {len(self.database.speeds)} airspeed(s), '
                               f'ready in {1e3 * (time.perf_counter() - t0):.1f} ms')
        try:
            self.sim = Simulator(self.database, p['speed'], p['switching'], backend=p['backend'])
        except (ValueError, RuntimeError) as exc:     # compiled: no numba, not a switch model
            raise InputError(str(exc), 'plant_node', 'backend') from None
        initial = {}
        for item in p['initial']:
            name, _, value = item.partition('=')
            try:
                initial[name.strip()] = float(value)
            except ValueError:
                raise InputError(f'expected NAME=VALUE, got {item!r}', 'plant_node',
                                 'initial') from None
        try:
            self.sim.reset(initial_state(self.model, self.sim.sub.states, initial))
        except ValueError as exc:
            raise InputError(str(exc), 'plant_node', 'initial') from None
        self.nc = self.sim.n_control
        self.n_inputs = self.sim.sub.n_inputs
        self._u = np.zeros(self.n_inputs)          # the inputs, refilled every step
        self._u_control = self._u[:self.nc]
        self._u_gust = self._u[self.nc:self.nc + 3]
        self.command = np.zeros(self.nc)
        self.pilot = np.zeros(self.nc)
        self.gust = np.zeros(3)
        safe = np.asarray(p['safe_command'], float)
        self.safe_command = safe if safe.size == self.nc else np.zeros(self.nc)
        self.has_gust = self.model.aero.has_gust
        self.counters = {'rejected': 0, 'timeouts': 0, 'stale': 0, 'resends': 0,
                         'duplicates': 0}
        self.paused = bool(p['start_paused'])
        self._last_warning = {}
        self.finished = False
        self._last_command_wall = None
        self._jitter = JitterStats(p['dt'])
        self._schedule = StepSchedule(p['dt'], p['overrun_policy'], p['catch_up_limit'])
        labels = self.sim.sub.outputs
        # -- publishers and subscriptions ---------------------------------------------------
        measurement = qos.for_mode(p['mode'], 'measurement', p['lockstep_reliability'])
        self.pub_sensors = self.create_publisher(Float64MultiArray, p['sensors_topic'],
                                                 measurement)
        self.pub_params = self.create_publisher(Float64MultiArray, p['parameters_topic'],
                                                measurement)
        self.pub_region = self.create_publisher(Int32, p['region_topic'], measurement)
        self.pub_state = (self.create_publisher(Float64MultiArray, p['state_topic'],
                                                measurement)
                          if p['publish_state'] else None)
        self.pub_status = self.create_publisher(String, p['status_topic'], qos.STATUS)
        self.pub_info = self.create_publisher(String, p['info_topic'], qos.METADATA)
        self.pub_clock = (self.create_publisher(Clock, '/clock', qos.CLOCK)
                          if p['mode'] != 'realtime' else None)
        # the matched-reader counts of the per-step publishers (see _publish_all)
        self._sensors_handle = self.pub_sensors.handle     # publish_raw without the wrapper
        self._params_readers = self.pub_params.handle.get_subscription_count
        self._region_readers = self.pub_region.handle.get_subscription_count
        self._state_readers = (self.pub_state.handle.get_subscription_count
                               if self.pub_state is not None else None)
        self._clock_readers = (self.pub_clock.handle.get_subscription_count
                               if self.pub_clock is not None else None)
        self.sub_command = self.create_subscription(
            Float64MultiArray, p['command_topic'], self._on_command,
            qos.for_mode(p['mode'], 'command', p['lockstep_reliability']), raw=True)
        self.create_subscription(Float64MultiArray, p['pilot_topic'], self._on_pilot,
                                 qos.COMMAND)
        self.create_subscription(Float64MultiArray, p['gust_topic'], self._on_gust, qos.COMMAND)
        self.create_service(Trigger, '~/reset', self._srv_reset)
        self.create_service(SetBool, '~/pause', self._srv_pause)
        self.create_service(Trigger, '~/step', self._srv_step)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.lockstep = p['mode'] == 'lockstep'
        # The per-step messages travel serialized (cdr.py: no message objects on the hot
        # path); the layout is rosutil.make_array's. In lockstep the sensors carry the step
        # index they belong to (rosutil.step_tag).
        self._enc_sensors = ArrayEncoder(','.join(labels), len(labels))
        self._enc_params = ArrayEncoder(
            ','.join(q.name for q in self.model.nonlinear_parameters), len(self.sim.sub.Cv))
        self._enc_state = ArrayEncoder(','.join(self.sim.sub.states), self.sim.sub.n_states)
        # commands in the layout the controller node writes them (others are read as well)
        self._cmd_reader = ArrayReader(','.join(i.name for i in self.model.inputs), self.nc)
        self._y_next = None                # outputs computed with the last step, not yet sent
        self._sensors_raw = None           # the last sensors sent (resent as they are)
        self._publish_info()
        # -- timers -------------------------------------------------------------------------
        self.create_timer(p['status_period'], self._publish_status)
        mode = p['mode']
        self._waiting = False
        self._answered = True
        self._peer_tags = False       # the controller tags its commands: resends are safe
        # reliable QoS delivers every message once matched: resend only at start-up there
        self._resend = p['lockstep_reliability'] == 'best_effort'
        self._started = mode != 'lockstep'
        # the realtime thread steps while the executor serves commands, services and
        # parameters: everything that reads or changes the simulator holds this lock
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._stepper = None
        if mode == 'realtime' and p['realtime_timing'] == 'timer':
            self.create_timer(p['dt'], self._on_tick)
        elif mode == 'realtime':
            self._stepper = threading.Thread(target=self._realtime_loop, daemon=True,
                                             name='plant_realtime')
        elif mode == 'freerun':
            self.create_timer(1e-4, self._on_freerun)
        else:
            self._start_timer = self.create_timer(0.05, self._lockstep_start)
            self._watchdog = self.create_timer(
                min(0.05, p['command_timeout'] / 4, p['resend_timeout'] / 2),
                self._lockstep_watchdog)
        self.get_logger().info(f'{self.model.name} at {self.sim.speed} m/s, dt = {p["dt"]} s, '
                               f'{mode} mode, {len(self.model.regions)} regions')
        if self._stepper is not None:
            # a callback of the executor thread holding the GIL delays the stepper by at most
            # this long (the default is 5 ms, five periods)
            sys.setswitchinterval(min(sys.getswitchinterval(), 2e-4))
            freeze_heap()         # before the first period: a full collection takes ~30 ms
            self._stepper.start()

    def destroy_node(self):
        stepper = getattr(self, '_stepper', None)     # (also after a failed __init__)
        if stepper is not None:
            self._stop.set()
            if stepper.is_alive() and stepper is not threading.current_thread():
                stepper.join(2.0)
        super().destroy_node()

    # -- publishing ---------------------------------------------------------------------------
    def _publish_info(self):
        info = {
            'model': self.model.name, 'model_file': os.path.abspath(self.params['model']),
            'model_hash': self.model.content_hash, 'dt': self.params['dt'],
            'mode': self.params['mode'],
            'lockstep_reliability': self.params['lockstep_reliability'],
            'sensors': [{'name': o.name, 'unit': o.unit, 'kind': o.kind}
                        for o in self.model.outputs],
            'inputs': [{'name': i.name, 'unit': i.unit} for i in self.model.inputs],
            'nonlinear_parameters': [{'name': q.name, 'unit': q.unit}
                                     for q in self.model.nonlinear_parameters],
            'regions': self.model.region_names, 'states': self.sim.sub.states,
            'coordinates': [{'name': c.name, 'unit': c.unit} for c in self.model.coordinates],
        }
        self.pub_info.publish(String(data=json.dumps(info)))

    def _inputs(self):
        # one preallocated vector, refilled in place (the Simulator keeps no reference to it)
        np.add(self.command, self.pilot, out=self._u_control)
        if self.has_gust:
            self._u_gust[:] = self.gust
        return self._u

    def _publish_outputs(self):
        # Preallocated messages. /clock goes first: a recorder stamps the other topics with
        # the latest /clock. For these few values tolist() + the data setter is faster than
        # rosutil.set_data (0.3 vs 0.7 us).
        try:
            self._publish_all()
        except Exception:
            # Ctrl-C: rclpy's signal handler may shut the context down in the middle of a
            # callback; publishing then fails, and there is nothing left to publish to
            if self.context.ok():
                raise

    def _publish_all(self):
        sim = self.sim
        # Each per-step topic but the sensors is written only while it has a subscriber: every
        # publication costs 4-6 us of CPU in the lockstep loop even with no reader (cold caches;
        # bench/ros_plant.py), and these topics are volatile, so an unmatched publication
        # reaches nobody anyway. The count is the DDS writer's own (0.2 us to read).
        if self.pub_clock is not None and self._clock_readers():
            self.pub_clock.publish(encode_clock(sim.t))
        y, self._y_next = self._y_next, None      # from the step just taken, if any
        if y is None:
            y = sim.outputs(self._inputs())
        self._sensors_raw = raw = self._enc_sensors.encode(
            y.tolist(), sim.k if self.lockstep else None)
        self._sensors_handle.publish_raw(raw)
        if self._params_readers():
            self.pub_params.publish(self._enc_params.encode(sim.parameters().tolist()))
        if self._region_readers():
            self.pub_region.publish(encode_int32(int(sim.region)))
        if self.pub_state is not None and self._state_readers():
            self.pub_state.publish(self._enc_state.encode(sim.x.tolist()))

    def status(self):
        jitter = self._jitter
        p50, p99 = jitter.percentile([50, 99])     # 1 us histogram: O(1) per tick
        return {'state': ('diverged' if self.sim.status == 'diverged' else
                          'stopped' if self.sim.status != 'ok' else
                          'finished' if self.finished else
                          'paused' if self.paused else 'running'),
                'sim_time': self.sim.t, 'steps': self.sim.k, 'speed': self.sim.speed,
                'region': self.model.region_names[self.sim.region],
                'jitter_p50_us': p50, 'jitter_p99_us': p99, 'jitter_max_us': jitter.max_us,
                'periods': jitter.count, 'overruns': jitter.overruns,
                # realtime: periods whose step never ran, steps run late (overrun_policy), and
                # wake-ups that never came (what an rcl timer would have missed)
                'missed': self._schedule.missed, 'caught_up': self._schedule.caught_up,
                'missed_wakeups': jitter.missed, **self.counters}

    @ends_quietly
    def _publish_status(self):
        try:
            with self._lock:
                status = self.status()
            self.pub_status.publish(String(data=json.dumps(status)))
        except Exception:
            if self.context.ok():      # see _publish_outputs: only a shutdown is forgiven
                raise

    # -- stepping -----------------------------------------------------------------------------
    def _advance(self):
        """One step with the current inputs; False once the run cannot go on."""
        if self.sim.status != 'ok' or self.finished:
            return False
        # the step and the outputs of the new state with the same inputs, in one compiled call
        self._y_next = self.sim.step_outputs(self._inputs())
        if self._y_next is None:
            self.get_logger().error(f'diverged at t = {self.sim.t:.4f} s '
                                    f'(a coordinate passed its limit); stepping stopped')
            self._publish_status()
            return False
        duration = self.params['duration']
        if duration > 0 and self.sim.t >= duration - 1e-12:
            self.finished = True
        return True

    def _finish_if_done(self):
        if self.finished:
            self._publish_outputs()
            self._publish_status()
            self._flush(deadline=time.monotonic() + 2.0)
            self.get_logger().info(f'finished: {self.sim.k} steps, t = {self.sim.t:.4f} s')
            self.context.try_shutdown()     # ends the spin: the process exits with status 0

    def _flush(self, deadline):
        """Let every reliable reader acknowledge what we published before the process ends.

        A reader that lags (a recorder, a probe on a loaded machine) would otherwise lose the
        last steps' sensors and state with the writer; the status alone is not enough.
        """
        pubs = [self.pub_status, self.pub_sensors, self.pub_params, self.pub_region,
                self.pub_state]
        for pub in pubs:
            if pub is None or pub.get_subscription_count() == 0:
                continue
            remaining = max(deadline - time.monotonic(), 0.0)
            try:
                if not pub.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9))):
                    self.get_logger().warning(f'{pub.topic_name}: not every reader '
                                              'acknowledged the last messages before exit')
            except Exception as exc:  # not supported by every RMW
                self.get_logger().debug(f'wait_for_all_acked: {exc!r}')
                time.sleep(min(0.2, remaining))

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
            for now, k in periodic(self.params['dt'],
                                   lambda: not self._stop.is_set() and self.context.ok(),
                                   index=True):
                with self._lock:
                    self._tick(now, k)
        except Exception as exc:  # a dead stepping thread must not leave a silent node
            if self.context.ok():
                self.get_logger().error(f'realtime stepping stopped: {exc!r}')
                self.exit_code = 1
                self.context.try_shutdown()

    def _tick(self, now, period=None):
        """A realtime wake-up at ``now``, serving deadline ``period`` when it is known (the
        stepping thread; an rclpy timer's wake-ups are placed by their time)."""
        self._jitter.tick(now, period)
        steps = self._schedule.due(now, not (self.paused or self.finished
                                             or self.sim.status != 'ok'), period)
        if not steps:
            return
        stale = self.params['stale_command_timeout']
        if stale > 0 and self._last_command_wall is not None \
                and now - self._last_command_wall > stale:
            if not np.array_equal(self.command, self.safe_command):
                self.counters['stale'] += 1
                self.get_logger().warning(f'no command for {stale} s: using safe_command')
            self.command = self.safe_command.copy()
            self._last_command_wall = None
        for _ in range(steps):       # more than one: catching up after a late wake-up
            if not self._advance():
                break
            self._publish_outputs()
        self._finish_if_done()

    @ends_quietly
    def _on_freerun(self):
        if self.paused:
            return
        for _ in range(_FREERUN_BATCH):
            if not self._advance():
                break
            self._publish_outputs()
            if self.finished:
                break
        self._finish_if_done()

    # lockstep: publish y[k], wait for u[k], step, publish y[k+1], ...
    def _lockstep_start(self):
        # matched both ways: our sensors reach a subscriber, and a command publisher reaches us
        if self.pub_sensors.get_subscription_count() == 0 \
                or self.sub_command.get_publisher_count() == 0:
            return
        self._start_timer.cancel()
        self._started = True
        self._answered = False
        self.get_logger().info('controller connected: lockstep running')
        if not self.paused:
            self._request()

    def _request(self):
        self._publish_outputs()
        self._waiting = True
        self._wait_since = self._sent = time.perf_counter()

    @ends_quietly
    def _lockstep_watchdog(self):
        if not self._waiting or self.paused:
            return
        now = time.perf_counter()
        if not self._answered:
            if now - self._sent > 0.2:
                # discovery completes on the two sides at different moments, so the very first
                # request can be lost although both sides look matched: ask again (the
                # controller has not answered anything yet, so nothing is counted twice)
                self._request()
            return
        if self._resend and self._peer_tags \
                and now - self._sent > self.params['resend_timeout']:
            # best effort: the request or its answer was lost, or is late: send the same
            # tagged sensors again; the controller answers a repeated tag from its cache
            try:
                self.pub_sensors.publish(self._sensors_raw)
            except Exception:
                if self.context.ok():
                    raise
                return
            self._sent = now
            self.counters['resends'] += 1
        if now - self._wait_since < self.params['command_timeout']:
            return
        self.counters['timeouts'] += 1
        if self.params['timeout_policy'] == 'stop':
            self.get_logger().error(f'no command within {self.params["command_timeout"]} s '
                                    f'at step {self.sim.k}: stopping (timeout_policy stop)')
            self._waiting = False
            self.sim.status = 'timeout'
            self._publish_status()
            return
        self.get_logger().warning(f'no command within {self.params["command_timeout"]} s at '
                                  f'step {self.sim.k}: holding the last command')
        self._lockstep_step()

    def _lockstep_step(self):
        self._waiting = False
        if self._advance():
            if self.finished:
                self._finish_if_done()
                return
            self._request()

    # -- callbacks ----------------------------------------------------------------------------
    def _reject(self, topic, reason):
        """Count a bad message and warn (at most once a second per topic)."""
        self.counters['rejected'] += 1
        now = time.monotonic()
        if now - self._last_warning.get(topic, -1e9) >= 1.0:
            self._last_warning[topic] = now
            self.get_logger().warning(f'rejected a message on {topic}: {reason} '
                                      f'({self.counters["rejected"]} rejected so far)')

    @ends_quietly
    def _on_command(self, raw):
        try:
            u, tag = self._cmd_reader.read(raw)    # a read-only view of the received bytes
        except ValueError as exc:
            self._reject(self.params['command_topic'], f'malformed message: {exc}')
            return
        if len(u) != self.nc or not all_finite(u):
            self._reject(self.params['command_topic'],
                         f'expected {self.nc} finite value(s), got {len(u)}'
                         f'{"" if len(u) != self.nc else " containing NaN or Inf"}')
            return
        if tag is not None:
            self._peer_tags = True
            if self.lockstep and tag != self.sim.k:
                self.counters['duplicates'] += 1    # the answer to an earlier (resent) request
                return
        self.command = u
        self._answered = True
        self._last_command_wall = time.perf_counter()
        if self.lockstep and self._waiting and not self.paused:
            self._lockstep_step()

    def _on_pilot(self, msg):
        u = array_from_msg(msg, self.nc)
        if u is None:
            self._reject(self.params['pilot_topic'], f'expected {self.nc} finite values')
            return
        self.pilot = u

    def _on_gust(self, msg):
        g = array_from_msg(msg, 3)
        if g is None or not self.has_gust:
            self._reject(self.params['gust_topic'],
                         'expected 3 finite values (w, w_dot, w_ddot)' if self.has_gust
                         else 'the model has no gust input')
            return
        self.gust = g

    def _on_set_parameters(self, params):
        with self._lock:
            return self._set_parameters(params)

    def _set_parameters(self, params):
        for prm in params:
            if prm.name == 'speed':
                try:
                    self.sim.set_speed(float(prm.value))
                    self._y_next = None          # other sub-systems: other outputs
                except (ValueError, TypeError) as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                self.get_logger().info(f'airspeed now {self.sim.speed} m/s')
            elif prm.name in self.params:
                self.params[prm.name] = prm.value
        return SetParametersResult(successful=True)

    def _srv_reset(self, request, response):
        with self._lock:
            return self._reset(response)

    def _reset(self, response):
        self.sim.reset()
        self._y_next = None
        self.command = np.zeros(self.nc)
        self.finished = False
        response.success = True
        response.message = 'state reset to the initial condition'
        if self.lockstep and not self.paused and self._started:
            self._request()
        return response

    def _srv_pause(self, request, response):
        with self._lock:
            return self._pause(request, response)

    def _pause(self, request, response):
        was = self.paused
        self.paused = bool(request.data)
        response.success = True
        response.message = (f'{"paused" if self.paused else "running"} at step {self.sim.k}, '
                            f't = {self.sim.t:.6f} s')
        if was and not self.paused and self.lockstep and self._started:
            self._request()
        return response

    def _srv_step(self, request, response):
        with self._lock:
            return self._single_step(response)

    def _single_step(self, response):
        if not self.paused:
            response.success = False
            response.message = 'pause first: single steps are taken while paused'
            return response
        ok = self._advance()
        self._publish_outputs()
        response.success = ok
        response.message = f'step {self.sim.k}, t = {self.sim.t:.6f} s'
        return response


def main(args=None):
    run_node(PlantNode, args)


if __name__ == '__main__':
    main()
