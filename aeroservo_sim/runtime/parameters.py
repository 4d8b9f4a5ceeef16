"""The ROS parameters of every node, as one table each: name, default, type, description,
range, choices, read-only.

A parameter that can change at run time changes the run (the plant's ``speed``, ``duration``,
the lockstep timeouts and policy, ``stale_command_timeout``, ``safe_command``); every other one
is read-only, so ``ros2 param set`` refuses a change that would have no effect.

The nodes declare exactly these (:func:`aeroservo_sim.nodes.params.declare_all`), the CLI
checks a ``--params`` file against them, ``config/aeroservo_sim.yaml`` lists them with these
defaults (checked by ``test_defaults``), and :class:`PlantConfig` validates the plant's values
once, naming the parameter in the error; the parameter tables of the documentation
(``docs/reference/parameters.md``) are :func:`markdown_tables` (``python -m
aeroservo_sim.runtime.parameters``, checked by ``test_defaults``). Plain Python: no rclpy.
"""
import math
from dataclasses import dataclass, field

from .. import defaults
from ..inputs import limits
from ..inputs.errors import InputError
from ..vocabulary import BACKENDS, MODES, RELIABILITIES, STORAGES, SWITCHING_MODES, TRIM_SOURCES
from .timing import StepSchedule

__all__ = ['ParameterSpec', 'NODE_PARAMETERS', 'PLANT', 'CONTROLLER', 'DISTURBANCE', 'RECORDER',
           'PlantConfig', 'parse_initial', 'TIMEOUT_POLICIES', 'REALTIME_TIMINGS',
           'markdown_tables']

TIMEOUT_POLICIES = ('hold', 'stop')
REALTIME_TIMINGS = ('thread', 'timer')


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter.

    Attributes
    ----------
    name : str
    default : bool, int, float, str or list
        Fixes the type (numbers are doubles unless ``integer``).
    description : str
        What ``ros2 param describe`` shows; units in brackets.
    read_only : bool
        Fixed after start-up.
    range : tuple, optional
        Inclusive ``(lo, hi)`` for numbers.
    integer : bool
    choices : tuple of str, optional
        The allowed words of a string parameter (checked when the node reads it).
    """

    name: str
    default: object
    description: str
    read_only: bool = False
    range: tuple = None
    integer: bool = False
    choices: tuple = None

    def check(self, value, node):
        """The value if it is allowed, else :class:`InputError` naming node and parameter."""
        if self.choices is not None and value not in self.choices:
            raise InputError(f'must be one of {list(self.choices)}, got {value!r}', node,
                             self.name)
        if self.range is not None and not self.range[0] <= value <= self.range[1]:
            raise InputError(f'must be within [{self.range[0]}, {self.range[1]}], got '
                             f'{value!r}', node, self.name)
        return value


_RUN_ID = ParameterSpec('run_id', '', 'the run this node belongs to (aeroservo-sim run sets '
                        "it): messages of another run are ignored and counted; empty: the "
                        "plant makes one, the other nodes follow the first plant's",
                        read_only=True)


def _topics(*pairs):
    return [ParameterSpec(key, name, f'topic name ({name})', read_only=True)
            for key, name in pairs]


_SCHEDULING = [
    ParameterSpec('cpus', '', "CPUs for every thread of this node's process, as taskset -c: "
                  "'0', '0,1', '0-3'; empty: unchanged", read_only=True),
    ParameterSpec('realtime_priority', 0, 'SCHED_FIFO priority 1..99 for every thread of the '
                  'process (needs CAP_SYS_NICE); 0: normal scheduling', read_only=True,
                  integer=True, range=(0, 99)),
]

PLANT = [
    ParameterSpec('model', '', 'model file (YAML); empty: the shipped conner_freeplay.yaml',
                  read_only=True),
    ParameterSpec('database', '', 'run-time database file (.npz); built if missing or stale; '
                  'empty: in the cache folder ~/.cache/aeroservo_sim', read_only=True),
    ParameterSpec('database_overwrite', False, 'replace a database file that holds another '
                  "model's database (or no database); false: such a file is refused, so "
                  'nothing written is lost (a stale database of the same model is always '
                  'rebuilt)', read_only=True),
    ParameterSpec('database_strict', False, 'use the database file as it is: refuse a missing '
                  'one or one of another model, dt or format version instead of rebuilding '
                  'it, and never write it', read_only=True),
    ParameterSpec('dt', defaults.DT, 'time step [s]', read_only=True, range=(1e-5, 0.1)),
    ParameterSpec('speed', 0.0, "airspeed [m/s]; 0: the model's flight.speed; may change at "
                  'run time (sub-systems switched)', range=(0.0, limits.MAX_SPEED)),
    ParameterSpec('mode', defaults.MODE, ' | '.join(MODES), read_only=True, choices=MODES),
    ParameterSpec('switching', defaults.SWITCHING, 'region switching: '
                  + ' | '.join(SWITCHING_MODES), read_only=True, choices=SWITCHING_MODES),
    ParameterSpec('backend', defaults.BACKEND, 'stepping arithmetic: auto | numpy | compiled '
                  '(numba; auto: compiled where available)', read_only=True, choices=BACKENDS),
    ParameterSpec('initial', ['model'], "initial condition: 'model' (the model file's "
                  "initial entry), 'rest', or NAME=VALUE items [m, rad, per s]",
                  read_only=True),
    ParameterSpec('trim', '', "start from the model's trim case (e.g. -1g: a free-aircraft "
                  'static aeroelastic trim) with its loads acting throughout; empty: none',
                  read_only=True),
    ParameterSpec('trim_source', 'computed', "trim state: computed at the run's airspeed, or "
                  "the case's stored vector (deck)", read_only=True,
                  choices=TRIM_SOURCES),
    ParameterSpec('duration', 0.0, 'stop after this sim time [s] and exit; 0: run until '
                  'stopped', range=(0.0, 1e7)),
    ParameterSpec('schedule', '', 'run-time changes at sim times, applied at the nearest step: '
                  'entries separated by spaces (T:speed=U [m/s], T:pause, T0:T1:speed=U0:U1 '
                  'a ramp; T [s]), or a schedule YAML file; empty: none', read_only=True),
    ParameterSpec('publish_state', False, 'also publish the full state vector',
                  read_only=True),
    ParameterSpec('named_topics', False, 'also publish sensors, nonlinear parameters and state '
                  'as sensor_msgs/JointState (channel names, a time stamp) on sensors_named, '
                  'nonlinear_parameters_named and state_named, for plotting tools',
                  read_only=True),
    ParameterSpec('lifecycle', False, 'a managed (lifecycle) node: configure loads the model and '
                  'builds the database, activate steps, deactivate pauses; false: configured '
                  'and activated at start', read_only=True),
    ParameterSpec('status_period', 0.5, 'wall time between status messages [s]',
                  range=(0.01, 60.0), read_only=True),
    ParameterSpec('command_timeout', 1.0, 'lockstep: wall time to wait for a command [s]',
                  range=(0.001, 3600.0)),
    ParameterSpec('timeout_policy', 'hold', 'lockstep on timeout: hold (last command) | stop',
                  choices=TIMEOUT_POLICIES),
    ParameterSpec('max_timeouts', 10, 'lockstep: end the run (state timeout) after this many '
                  'command timeouts in a row, also before the first answer; 0: hold for ever',
                  integer=True, range=(0, 1_000_000)),
    ParameterSpec('lockstep_reliability', 'reliable', 'lockstep QoS of sensors, parameters, '
                  'region, state and command: reliable | best_effort (faster; losses '
                  'recovered by tagged resends)', read_only=True, choices=RELIABILITIES),
    ParameterSpec('wait_for_readers', ['recorder_node'], 'lockstep: while a reader of these '
                  'nodes is matched to the sensors, wait for every reliable reader to '
                  "acknowledge each reader_ack_window steps (a lossless recording); ['']: never",
                  read_only=True),
    ParameterSpec('reader_ack_window', 400, 'lockstep: steps between the waits for the readers '
                  '(well below the writers\' history of 1000)', read_only=True, integer=True,
                  range=(1, 900)),
    ParameterSpec('reader_ack_timeout', 10.0, 'lockstep: longest wait for the readers; one that '
                  'runs out gives up waiting for the rest of the run (counted) [s]',
                  read_only=True, range=(0.001, 3600.0)),
    ParameterSpec('resend_timeout', 0.02, 'lockstep, best_effort: resend the step-tagged '
                  'sensors after this wall time without an answer (to a controller that tags '
                  'its commands) [s]', range=(0.001, 3600.0)),
    ParameterSpec('stale_command_timeout', 0.05, 'realtime: a command older than this [s] is '
                  'replaced by safe_command; 0: never', range=(0.0, 3600.0)),
    ParameterSpec('safe_command', [0.0], 'command used when commands are stale (one per '
                  'input)'),
    ParameterSpec('command_limit', 0.0, "the controller's command limit |u| <= limit, for "
                  "the time at the limit in the run's command statistics (0: none known)",
                  range=(0.0, 1e9), read_only=True),
    ParameterSpec('start_paused', False, 'wait for pause(false)', read_only=True),
    ParameterSpec('realtime_timing', 'thread', 'realtime: thread (a stepping thread sleeping '
                  'to absolute deadlines) | timer (an rclpy timer)', read_only=True,
                  choices=REALTIME_TIMINGS),
    ParameterSpec('overrun_policy', 'catch_up', 'realtime, after a late wake-up: catch_up (run '
                  'the steps owed at once: sim time stays locked to the wall clock) | skip '
                  '(one step per wake-up, as an rcl timer)', read_only=True,
                  choices=StepSchedule.POLICIES),
    _RUN_ID,
    ParameterSpec('catch_up_limit', 200, 'realtime, catch_up: most steps run in one wake-up; '
                  'beyond it the owed steps are dropped (missed: sim time falls behind)',
                  read_only=True, integer=True, range=(1, 100000)),
    *_SCHEDULING,
    *_topics(('sensors_topic', 'sensors'), ('parameters_topic', 'nonlinear_parameters'),
             ('region_topic', 'region'), ('state_topic', 'state'),
             ('status_topic', 'plant_status'), ('info_topic', 'plant_info'),
             ('command_topic', 'actuator_command'), ('gust_topic', 'gust'),
             ('pilot_topic', 'pilot_command'), ('schedule_topic', 'disturbance_schedule')),
]

CONTROLLER = [
    ParameterSpec('controller', 'zero', "control law: 'zero', a controller YAML file, or "
                  "'module:Class'", read_only=True),
    ParameterSpec('mode', defaults.MODE, 'QoS to match the plant: ' + ' | '.join(MODES),
                  read_only=True, choices=MODES),
    _RUN_ID,
    *_SCHEDULING,
    *_topics(('sensors_topic', 'sensors'), ('info_topic', 'plant_info'),
             ('command_topic', 'actuator_command')),
]

DISTURBANCE = [
    ParameterSpec('delivery', 'schedule', 'schedule (the disturbances described on the latched '
                  'disturbance_schedule topic, evaluated by the plant at each step: '
                  'deterministic) | stream (samples on gust / pilot_command at each /clock)',
                  read_only=True, choices=('schedule', 'stream')),
    ParameterSpec('speed', 0.0, "airspeed [m/s] (turns gust length into time); 0: the "
                  "plant's (from plant_info)", range=(0.0, limits.MAX_SPEED), read_only=True),
    ParameterSpec('gust_amplitude', 0.0, 'peak of the 1-cosine gust [m/s] (0: none)',
                  range=(-100.0, 100.0), read_only=True),
    ParameterSpec('gust_length', defaults.GUST_LENGTH, 'gust length [m] (6.35 m = 25 '
                  'semichords of the Conner airfoil)', range=(1e-3, 1e4), read_only=True),
    ParameterSpec('gust_delay', defaults.GUST_DELAY, 'sim time of the gust start [s]',
                  range=(0.0, 1e6), read_only=True),
    ParameterSpec('turbulence', 'none', 'none | dryden | von_karman',
                  choices=('none', 'dryden', 'von_karman'), read_only=True),
    ParameterSpec('turbulence_intensity', 0.1, 'RMS gust velocity [m/s]', range=(0.0, 100.0),
                  read_only=True),
    ParameterSpec('turbulence_scale', 50.0, 'turbulence scale length [m]', range=(0.01, 1e5),
                  read_only=True),
    ParameterSpec('seed', 0, 'random seed of the turbulence', integer=True,
                  range=(0, 2 ** 31 - 1), read_only=True),
    ParameterSpec('pilot_shape', 'none', 'none | step | doublet | sine | chirp | one_cycle',
                  choices=('none', 'step', 'doublet', 'sine', 'chirp', 'one_cycle'),
                  read_only=True),
    ParameterSpec('pilot_channel', 0, 'index of the plant input', integer=True, range=(0, 63),
                  read_only=True),
    ParameterSpec('pilot_amplitude', 0.0, 'in the channel unit', range=(-1e6, 1e6), read_only=True),
    ParameterSpec('pilot_start', 0.0, 'start time [s]', range=(0.0, 1e6), read_only=True),
    ParameterSpec('pilot_duration', 1.0, '[s]', range=(0.0, 1e6), read_only=True),
    ParameterSpec('pilot_frequency', 1.0, '[Hz]', range=(0.0, 1e4), read_only=True),
    ParameterSpec('pilot_frequency_end', 10.0, 'chirp end [Hz]', range=(0.0, 1e4), read_only=True),
    ParameterSpec('dt', defaults.DT, 'turbulence sample time [s]', read_only=True,
                  range=(1e-5, 0.1)),
    ParameterSpec('rate', 1000.0, 'publish rate [Hz] when there is no /clock',
                  range=(1.0, 1e5), read_only=True),
    _RUN_ID,
    *_topics(('gust_topic', 'gust'), ('pilot_topic', 'pilot_command'),
             ('info_topic', 'plant_info'), ('schedule_topic', 'disturbance_schedule')),
]

RECORDER = [
    ParameterSpec('output', '', 'bag folder to create; must not exist', read_only=True),
    ParameterSpec('storage', 'mcap', 'bag storage: ' + ' | '.join(STORAGES), read_only=True,
                  choices=STORAGES),
    ParameterSpec('mode', '', "the plant's mode (QoS and time source): realtime | lockstep | "
                  "freerun; empty: run_parameters['mode'], else lockstep", read_only=True,
                  choices=('',) + MODES),
    ParameterSpec('lockstep_reliability', '', "the plant's lockstep_reliability (reliable | "
                  "best_effort); empty: run_parameters['lockstep_reliability'], else reliable",
                  read_only=True, choices=('',) + RELIABILITIES),
    ParameterSpec('run_parameters', '{}', "JSON object: the run's parameters, stored in the bag",
                  read_only=True),
    _RUN_ID,
    ParameterSpec('history_depth', 10000, 'reader history depth of every subscription',
                  read_only=True, integer=True, range=(1, 10_000_000)),
    *_topics(('sensors_topic', 'sensors'), ('parameters_topic', 'nonlinear_parameters'),
             ('region_topic', 'region'), ('state_topic', 'state'),
             ('status_topic', 'plant_status'), ('info_topic', 'plant_info'),
             ('command_topic', 'actuator_command'), ('gust_topic', 'gust'),
             ('pilot_topic', 'pilot_command'), ('clock_topic', '/clock'),
             ('recorder_status_topic', 'recorder_status'),
             ('schedule_topic', 'disturbance_schedule')),
]

#: Every node's table, by node name.
NODE_PARAMETERS = {'plant_node': PLANT, 'controller_node': CONTROLLER,
                   'disturbance_node': DISTURBANCE, 'recorder_node': RECORDER}


def _markdown_value(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list):
        return '[' + ', '.join(_markdown_value(v) for v in value) + ']'
    if isinstance(value, str):
        return f"'{value}'" if value == '' else value
    return repr(value)


def markdown_tables():
    """The parameter tables of ``docs/reference/parameters.md``: one per node, a row per
    parameter, topic names folded into one row.
    """
    out = []
    for node, specs in NODE_PARAMETERS.items():
        out += [f'**{node}**', '', '| parameter | default | run time | meaning |',
                '|---|---|---|---|']
        topics = [s for s in specs if s.name.endswith('_topic')]
        for spec in specs:
            if spec in topics:
                continue
            allowed = ''
            if spec.range is not None:
                lo, hi = ((str(int(v)) for v in spec.range) if spec.integer else
                          (f'{v:g}' for v in spec.range))
                allowed = f' (range {lo} ... {hi})'
            text = spec.description.replace('|', '\\|')
            out.append(f'| `{spec.name}` | `{_markdown_value(spec.default)}` | '
                       f'{"" if spec.read_only else "**changeable**"} | {text}{allowed} |')
        if topics:
            names = ', '.join(f'`{s.name}` ({s.default})' for s in topics)
            out.append(f'| topic names | | | {names} |')
        out.append('')
    return '\n'.join(out)


if __name__ == '__main__':
    print(markdown_tables())


def parse_initial(items, model, node='plant_node', name='initial'):
    """The initial condition ``{name: value}`` from the ``initial`` parameter's items.

    ``['model']`` (the default): the model file's ``initial`` entry; ``['rest']``: at rest;
    else ``NAME=VALUE`` items (coordinates or their rates).
    """
    items = [str(i).strip() for i in items if str(i).strip()]
    if items == ['model'] or not items:
        return dict(model.initial)
    if items == ['rest']:
        return {}
    out = {}
    for item in items:
        key, sep, value = item.partition('=')
        try:
            if not sep or not math.isfinite(float(value)):
                raise ValueError
            out[key.strip()] = float(value)
        except ValueError:
            raise InputError(f"expected 'model', 'rest' or NAME=VALUE items (VALUE a finite "
                             f"number), got {item!r}", node, name) from None
    return out


@dataclass
class PlantConfig:
    """The plant node's parameters, validated once (:meth:`from_values`)."""

    model: str
    database: str
    database_overwrite: bool
    database_strict: bool
    dt: float
    speed: float
    mode: str
    switching: str
    backend: str
    initial: list
    trim: str
    trim_source: str
    duration: float
    schedule: str
    publish_state: bool
    named_topics: bool
    lifecycle: bool
    status_period: float
    command_timeout: float
    timeout_policy: str
    max_timeouts: int
    lockstep_reliability: str
    resend_timeout: float
    wait_for_readers: list
    reader_ack_window: int
    reader_ack_timeout: float
    stale_command_timeout: float
    safe_command: list
    command_limit: float
    start_paused: bool
    realtime_timing: str
    overrun_policy: str
    catch_up_limit: int
    run_id: str
    cpus: str
    realtime_priority: int
    topics: dict = field(default_factory=dict)

    @property
    def lockstep(self):
        return self.mode == 'lockstep'

    @property
    def realtime(self):
        return self.mode == 'realtime'

    @classmethod
    def from_values(cls, values, node='plant_node'):
        """Validate the declared values (``{name: value}``); :class:`InputError` names the
        parameter that is wrong.
        """
        specs = {s.name: s for s in PLANT}
        checked = {name: specs[name].check(value, node) for name, value in values.items()
                   if name in specs}
        missing = set(specs) - set(checked)
        if missing:
            raise InputError(f'missing parameters {sorted(missing)}', node)
        topics = {k: v for k, v in checked.items() if k.endswith('_topic')}
        rest = {k: v for k, v in checked.items() if not k.endswith('_topic')}
        return cls(topics=topics, **rest)
