"""The plant node's logic without ROS: the simulator, its inputs, the realtime schedule, the
status it reports, and pause / reset / single step.

:class:`PlantCore` is what the plant node wraps (``aeroservo_sim.nodes.plant_node``): the
node turns messages into calls (``set_command``, ``set_gust``, ...), calls :meth:`advance` or
:meth:`due` from its timers or stepping thread, and publishes what :meth:`status` and
:meth:`info` return. Plain Python: tested without DDS.
"""
import math
import os
import time

import numpy as np

from ..defaults import default_model
from ..model.database import RuntimeDatabase
from ..inputs.errors import InputError
from ..model.schema import load_model
from ..engine.schedule import Change, RunSchedule
from ..engine.simulate import Simulator, initial_state
from .parameters import parse_initial
from . import startup
from .runs import Admission, new_run_id
from .timing import JitterStats, StepSchedule

__all__ = ['PlantCore', 'check_schedule', 'database_path']


def database_path(model, dt):
    """The cached database of ``model`` at ``dt`` in ``~/.cache/aeroservo_sim/``.

    The file name comes from the model's content hash and dt only (never from the model's
    ``name``, a user's string), so it stays inside the cache folder.
    """
    return os.path.join(os.path.expanduser('~'), '.cache', 'aeroservo_sim',
                        f'{model.content_hash}_dt{float(dt):g}.npz')


class PlantCore:
    """The simulator behind the plant node.

    Parameters
    ----------
    config : aeroservo_sim.runtime.parameters.PlantConfig
    log : callable, optional
        ``log(level, message)`` for what the node should log (default: ignore).
    """

    def __init__(self, config, log=None):
        self.config = c = config
        self.log = log or (lambda level, message: None)
        self.model_file = c.model or default_model()
        startup.mark('plant', 'core start')
        self.model = load_model(self.model_file)
        speed = c.speed or self.model.speed
        if not speed:
            raise InputError("the model has no flight.speed: give the airspeed", 'plant_node',
                             'speed')
        try:
            # run-time changes at sim times (engine.schedule): applied in advance(), as offline
            self.changes = RunSchedule.from_text(c.schedule, c.dt)
        except InputError as exc:
            raise InputError(str(exc), 'plant_node', 'schedule') from None
        if any(ch.name == 'pause' for ch in self.changes.at(0)):
            raise InputError('a pause at t = 0 is start_paused; schedule a pause later',
                             'plant_node', 'schedule')
        db_path = c.database or database_path(self.model, c.dt)
        t0 = time.perf_counter()
        # the cache folder is ours (file names from content hashes): a stale file there is
        # replaced; a user's file holding another model's database is kept unless told
        self.database = RuntimeDatabase.open(db_path, self.model, c.dt,
                                             speeds=[speed, *self.changes.speeds()],
                                             overwrite=c.database_overwrite or not c.database,
                                             strict=c.database_strict)
        self.database_file = db_path
        self.database_ms = 1e3 * (time.perf_counter() - t0)
        startup.mark('plant', 'database ready')
        x0, load, self.trim = None, None, None
        if c.trim:                        # the trim loads act throughout, from the trim state
            from ..analysis.trim import trim_state
            try:
                x0, load, self.trim = trim_state(self.model, speed, c.trim, c.trim_source)
            except ValueError as exc:
                raise InputError(str(exc), 'plant_node', 'trim') from None
        try:
            self.sim = Simulator(self.database, speed, c.switching, backend=c.backend,
                                 static_load=load)
        except (ValueError, RuntimeError) as exc:     # compiled: no numba, not a switch model
            raise InputError(str(exc), 'plant_node', 'backend') from None
        startup.mark('plant', 'simulator ready')     # (the compiled step loaded or compiled)
        startup.mark_first_call(self.sim, 'step_outputs', 'plant', 'first step')
        if x0 is None:
            initial = parse_initial(c.initial, self.model)
            try:
                x0 = initial_state(self.model, self.sim.sub.states, initial)
            except ValueError as exc:
                raise InputError(str(exc), 'plant_node', 'initial') from None
        self.sim.reset(x0)
        self.nc = self.sim.n_control
        self.n_inputs = self.sim.sub.n_inputs
        self.has_gust = self.model.aero.has_gust
        self._u = np.zeros(self.n_inputs)          # the inputs, refilled every step
        self._u_control = self._u[:self.nc]
        ng = self.model.aero.n_gust_columns
        self._u_gust = self._u[self.nc:self.nc + 3 * max(ng, 1)]
        # a gust split into stations: the streamed gust delayed for each (gust_stations)
        self._gust_line = None
        self._gust_line_k = None
        if self.model.aero.gust_stations is not None:
            self._make_gust_line()
        self.command = np.zeros(self.nc)
        self.pilot = np.zeros(self.nc)
        self.gust = np.zeros(3)
        safe = np.asarray(c.safe_command, float)
        self.safe_command = safe if safe.size == self.nc else np.zeros(self.nc)
        self.counters = {'rejected': 0, 'stale': 0}
        # the command held over each step, for the run's command statistics (RMS, peak, time
        # at the limit: analyze's figures, in the final status, with or without a recording)
        from ..analysis.response import CommandLog
        self.command_log = CommandLog(self.nc)
        self._command_summary = None
        self.paused = bool(c.start_paused)
        self.finished = False
        self.stopped = None               # why stepping stopped (timeout), None while it may go on
        self.last_command_wall = None
        # realtime: the step tag of the command held (None: untagged, none yet, or stale), its
        # age in steps when applied (last; max and mean since the previous status), and
        # command_stale while safe_command stands in for a silent controller
        self.command_tag = None
        self.command_stale = False
        self._age, self._age_max, self._age_sum, self._age_n = None, None, 0, 0
        self.jitter = JitterStats(c.dt)
        self.schedule = StepSchedule(c.dt, c.overrun_policy, c.catch_up_limit)
        self.y_next = None                # outputs computed with the last step, not yet sent
        self.run_id = c.run_id or new_run_id()
        # what this run takes on its input topics, and what it kept out (runs.Admission)
        self.admission = Admission(self.run_id, bool(c.run_id))
        # disturbances known in advance (disturbance_schedule: gusts, turbulence, pilot
        # inputs), evaluated here at each step's midpoint (and at its instant for the sensors)
        # as simulate() does, so a lockstep run with them is the offline run bit for bit
        self.scheduled = []
        self._rows = {}                   # where -> (rows, first step): the steps', the outputs'
        self.foreign_publishers = []      # other nodes publishing on the plant's own topics
        self.start_speed = self.sim.speed
        self.pause_at = None              # lockstep single steps: the step to pause at again
        self.on_change = None             # the node's on_change(changes): a scheduled change
        self._apply_changes()             # (those of step 0, before its outputs)

    # -- inputs ---------------------------------------------------------------------------
    def inputs(self, where='midpoint'):
        """The input vector of step k: the scheduled disturbances' row (if any) + command +
        pilot, then the gust (one array, refilled in place; the Simulator keeps no reference
        to it). The order of the sums is simulate()'s: a lockstep run equals it exactly.

        ``where``: ``'midpoint'``, the inputs held over the step; ``'instant'``, those its
        outputs see (the scheduled disturbances at t_k; :mod:`aeroservo_sim.engine.simulate`).
        """
        row = self._scheduled_row(where)
        gust = self.gust if self._gust_line is None else self._station_gust()
        if row is None:
            np.add(self.command, self.pilot, out=self._u_control)
            if self.has_gust:
                self._u_gust[:] = gust
            return self._u
        np.add(row[:self.nc], self.command, out=self._u_control)
        self._u_control += self.pilot
        if self.has_gust:
            np.add(row[self.nc:self.nc + self._u_gust.size], gust, out=self._u_gust)
        return self._u

    def _make_gust_line(self):
        from ..model.gust_stations import DelayLine, station_delays
        self._gust_line = DelayLine(station_delays(self.model, self.sim.speed), self.config.dt)
        self._gust_line_k = None

    def _station_gust(self):
        """The streamed gust at each station for the current step (pushed once per step:
        the step's inputs and its outputs' see the same value).
        """
        if self._gust_line_k != self.sim.k:
            self._gust_line_k = self.sim.k
            self._gust_now = self._gust_line.push(self.gust).ravel()
        return self._gust_now

    def set_schedule(self, specs):
        """Disturbances known in advance, as :func:`aeroservo_sim.engine.disturbances.
        disturbance_from_dict` takes them (``ValueError`` for a bad one).
        """
        from ..engine.disturbances import disturbance_from_dict
        check_schedule(specs)
        made = [disturbance_from_dict(s, self.sim.speed, self.config.dt) for s in specs]
        for d in made:
            if d.kind == 'gust' and not self.has_gust:
                raise ValueError('the model has no gust input')
            if d.kind != 'gust' and d.channel not in self.sim.sub.inputs:
                raise ValueError(f'unknown input channel {d.channel!r}')
        self.scheduled = made
        self._rows = {}

    def _scheduled_row(self, where='midpoint'):
        """The scheduled inputs of the current step (None without a schedule), sampled at
        its midpoint or its instant (``where``): for a run of known duration the whole history
        at once, with the arithmetic of simulate().
        """
        if not self.scheduled:
            return None
        from ..engine.simulate import input_rows
        k = self.sim.k
        rows, first = self._rows.get(where, (None, 0))
        if rows is None or not first <= k < first + len(rows):
            dt = self.config.dt
            if self.config.duration > 0:
                n = int(round(self.config.duration / dt))
                rows, first = input_rows(self.model, self.scheduled, self.sim.sub, n, dt,
                                         extra=1, where=where), 0
            else:
                from ..engine.disturbances import input_history
                block = 10_000
                first = k - k % block
                t = (np.arange(first, first + block) + (0.5 if where == 'midpoint' else 0.0)) \
                    * dt
                rows = input_history(self.model, self.scheduled, t, self.sim.sub.inputs)
            self._rows[where] = rows, first
            if not first <= k < first + len(rows):
                return np.zeros(self.n_inputs)
        return rows[k - first]

    def set_command(self, u, now, tag=None):
        """A valid actuator command (``nc`` finite values) received at wall time ``now``,
        answering the sensors of step ``tag`` (None: untagged).
        """
        self.command = u
        self.last_command_wall = now
        if not self.config.lockstep:
            self.command_tag = tag
            if self.command_stale:
                self.command_stale = False
                self.log('info', 'commands again: safe_command no longer used')

    # -- stepping ---------------------------------------------------------------------------
    @property
    def can_step(self):
        return self.sim.status == 'ok' and not self.finished and self.stopped is None

    def advance(self):
        """One step with the current inputs; False once the run cannot go on."""
        if not self.can_step:
            return False
        if self.command_tag is not None and self.config.realtime:
            self._note_age(self.sim.k - self.command_tag)
        self.command_log.add(self.sim.k, self.command)
        # the step and the outputs of the new state with the same inputs, in one compiled call
        self.y_next = self.sim.step_outputs(self.inputs())
        if self.y_next is not None and self.scheduled:
            # the sensors see the disturbances at their instant (a gust), as simulate()
            self.y_next = self.sim.outputs(self.inputs('instant'))
        if self.y_next is None:
            self.log('error', f'diverged at t = {self.sim.t:.4f} s (a coordinate passed its '
                              'limit); stepping stopped')
            return False
        if self.changes:
            self._apply_changes()
        if self.pause_at is not None and self.sim.k >= self.pause_at:
            self.pause_at = None
            self.paused = True
            if self.on_change is not None:
                self.on_change(())
        duration = self.config.duration
        if duration > 0 and self.sim.t >= duration - 1e-12:
            self.finished = True
        return True

    def _apply_changes(self):
        """The scheduled changes of the current step, before its outputs (as
        :func:`aeroservo_sim.engine.simulate.simulate`); the node hears of them through
        ``on_change``.
        """
        changes = self.changes.at(self.sim.k)
        if not changes:
            return
        for change in changes:
            if change.name == 'speed':
                self.set_speed(change.value)
            elif change.name == 'pause':
                self.paused = True
        if self.on_change is not None:
            self.on_change(changes)

    def _note_age(self, age):
        self._age = age
        self._age_max = age if self._age_max is None else max(self._age_max, age)
        self._age_sum += age
        self._age_n += 1

    def outputs(self):
        """The sensors of the current state: those computed with the last step, or now."""
        y, self.y_next = self.y_next, None
        return y if y is not None else self.sim.outputs(self.inputs('instant'))

    def due(self, now, period=None):
        """A realtime wake-up at wall time ``now`` (serving deadline ``period`` when known):
        the number of steps to run now (``overrun_policy``), after replacing a stale command
        by ``safe_command``.
        """
        self.jitter.tick(now, period)
        steps = self.schedule.due(now, not self.paused and self.can_step, period)
        if not steps:
            return 0
        stale = self.config.stale_command_timeout
        if stale > 0 and self.last_command_wall is not None \
                and now - self.last_command_wall > stale:
            if not np.array_equal(self.command, self.safe_command):
                self.counters['stale'] += 1
                self.log('warning', f'no command for {stale} s: using safe_command')
            self.command = self.safe_command.copy()
            self.last_command_wall = None
            self.command_tag = self._age = None
            self.command_stale = True
        return steps

    # -- services ---------------------------------------------------------------------------
    def reset(self):
        """Back to the initial state, exactly; the command to zero; a schedule starts over
        (from the airspeed the run started with).
        """
        self.sim.reset()
        self.y_next = None
        self.pause_at = None
        if self._gust_line is not None:
            self._make_gust_line()
        if self.changes:
            self.set_speed(self.start_speed)
            if self.on_change is not None:        # (the node's speed parameter follows)
                self.on_change((Change(0, 'speed', self.start_speed),))
            self._apply_changes()
        self.command = np.zeros(self.nc)
        self.command_log.clear()
        self._command_summary = None
        self.command_tag = self._age = None
        self.finished = False
        self.stopped = None
        return 'state reset to the initial condition'

    def pause(self, paused):
        """Pause (True) or resume (False); returns (was_paused, message)."""
        was = self.paused
        self.paused = bool(paused)
        if was and not self.paused:
            startup.mark('plant', 'resumed')
        return was, (f'{"paused" if self.paused else "running"} at step {self.sim.k}, '
                     f't = {self.sim.t:.6f} s')

    def run_steps(self, n=1):
        """Run ``n`` more steps, then pause again: the lockstep single step, each step with
        its controller's answer (the loop runs as usual). While such steps are still being
        run, ``n`` more are added. Returns (success, message).
        """
        if self.pause_at is not None:
            self.pause_at += n
        elif not self.paused:
            return False, 'pause first: single steps are taken while paused'
        else:
            self.pause_at = self.sim.k + n
            self.paused = False
        return True, f'stepping to step {self.pause_at}'

    def single_step(self):
        """One step while paused: (success, message)."""
        if not self.paused:
            return False, 'pause first: single steps are taken while paused'
        ok = self.advance()
        return ok, f'step {self.sim.k}, t = {self.sim.t:.6f} s'

    def set_speed(self, speed):
        """Switch to another airspeed's sub-systems, keeping the state."""
        speed = float(speed)
        if not speed > 0:
            raise ValueError(f'airspeed must be > 0 m/s, got {speed}')
        self.sim.set_speed(speed)
        self.y_next = None                 # other sub-systems: other outputs
        if self._gust_line is not None:    # other delays (the streamed gust's history restarts)
            self._make_gust_line()

    # -- reports ----------------------------------------------------------------------------
    @property
    def state(self):
        """The run state (:data:`aeroservo_sim.vocabulary.RUN_STATES`)."""
        if self.sim.status == 'diverged':
            return 'diverged'
        if self.stopped is not None:
            return self.stopped
        if self.sim.status != 'ok':
            return 'stopped'
        if self.finished:
            return 'finished'
        return 'paused' if self.paused else 'running'

    def status(self, extra=None, window=False):
        """The plant_status JSON object; ``window``: start a new window of the command-age
        statistics (max, mean) after this report.
        """
        jitter = self.jitter
        age_mean = self._age_sum / self._age_n if self._age_n else None
        age = {'command_age': self._age, 'command_age_max': self._age_max,
               'command_age_mean': age_mean, 'command_stale': self.command_stale}
        if window:
            self._age_max, self._age_sum, self._age_n = None, 0, 0
        p50, p99 = jitter.percentile([50, 99])     # 1 us histogram: O(1) per tick
        return {'state': self.state, 'run_id': self.run_id, 'sim_time': self.sim.t,
                'steps': self.sim.k,
                'speed': self.sim.speed, 'region': self.model.region_names[self.sim.region],
                'jitter_p50_us': p50, 'jitter_p99_us': p99, 'jitter_max_us': jitter.max_us,
                'periods': jitter.count, 'overruns': jitter.overruns,
                # realtime: periods whose step never ran, steps run late (overrun_policy), and
                # wake-ups that never came (what an rcl timer would have missed)
                'missed': self.schedule.missed, 'caught_up': self.schedule.caught_up,
                'missed_wakeups': jitter.missed, 'paused_periods': self.schedule.paused,
                # realtime: age [steps] of the command applied (step - its tag; None: none,
                # untagged or stale), the largest and mean since the previous status
                'foreign_publishers': self.foreign_publishers,
                'kept_out': self.admission.total, 'kept_out_topics': self.admission.report(),
                'disturbances': len(self.scheduled),
                **self._final_commands(),
                **age, **self.counters, **(extra or {})}

    def _final_commands(self):
        """``{'commands': summary}`` once the run has ended (finished, diverged, stopped):
        per command channel RMS of the second half, peak and time at ``command_limit``, as
        :func:`~aeroservo_sim.analysis.response.command_summary` gives them from a bag.
        """
        if self.state in ('running', 'paused'):
            return {}
        if self._command_summary is None:
            limit = self.config.command_limit or None
            inputs = self.model.inputs[:self.nc]
            self._command_summary = self.command_log.summary(
                self.config.dt, [i.name for i in inputs], limit,
                {i.name: i.unit for i in inputs})
        return {'commands': self._command_summary}

    def info(self):
        """The plant_info JSON object (latched): what a controller or recorder needs."""
        c, m = self.config, self.model
        return {
            'run_id': self.run_id, 'trim': self.trim,
            'model': m.name, 'model_file': os.path.abspath(self.model_file),
            'model_hash': m.content_hash, 'dt': c.dt, 'mode': c.mode, 'speed': self.sim.speed,
            'lockstep_reliability': c.lockstep_reliability,
            'sensors': [{'name': o.name, 'unit': o.unit, 'kind': o.kind, 'label': o.label}
                        for o in m.outputs],
            'inputs': [{'name': i.name, 'unit': i.unit} for i in m.inputs],
            'nonlinear_parameters': [{'name': q.name, 'unit': q.unit}
                                     for q in m.nonlinear_parameters],
            'regions': m.region_names, 'states': self.sim.sub.states,
            'coordinates': [{'name': q.name, 'unit': q.unit} for q in m.coordinates],
        }


#: Most disturbances a schedule may hold.
MAX_SCHEDULED = 64
#: Largest magnitude of any number in a schedule entry (amplitudes [m/s, rad], times [s],
#: lengths [m], frequencies [Hz]).
MAX_SCHEDULE_VALUE = 1e6
# fields that must be >= 0, and > 0, where an entry has them
_NON_NEGATIVE = ('delay', 'start', 'duration', 'intensity', 'frequency', 'frequency_end',
                 'distance_ahead', 'seed')
_POSITIVE = ('length', 'scale_length')


def check_schedule(specs):
    """Check a schedule's entries before any is used (``ValueError`` naming entry and field):
    a list of at most :data:`MAX_SCHEDULED` mappings whose numbers are finite, at most
    :data:`MAX_SCHEDULE_VALUE` in magnitude, and in their range (times, lengths, intensities,
    frequencies not negative; lengths positive).
    """
    if not isinstance(specs, list):
        raise ValueError('expected a list of disturbances')
    if len(specs) > MAX_SCHEDULED:
        raise ValueError(f'{len(specs)} disturbances, at most {MAX_SCHEDULED}')
    for i, spec in enumerate(specs):
        if not isinstance(spec, dict):
            raise ValueError(f'disturbance {i}: expected a mapping, got {type(spec).__name__}')
        for key, value in spec.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                continue
            where = f'disturbance {i} ({spec.get("type", "?")}), {key}'
            if not math.isfinite(value) or abs(value) > MAX_SCHEDULE_VALUE:
                raise ValueError(f'{where}: must be finite and at most {MAX_SCHEDULE_VALUE:g} '
                                 f'in magnitude, got {value}')
            if key in _NON_NEGATIVE and value < 0:
                raise ValueError(f'{where}: must be >= 0, got {value}')
            if key in _POSITIVE and value <= 0:
                raise ValueError(f'{where}: must be > 0, got {value}')
