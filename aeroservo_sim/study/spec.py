"""STUDY.yaml: a grid and/or random sample of simulation cases, parsed and validated.

A study file (YAML, read with ``yaml.safe_load``; unknown keys are refused, every error names
the file and the field) describes, in SI units with angles in radians (an entry may be an
expression such as ``radians(2.12)``, evaluated as in model files):

``name``, ``description``
    Free text; ``name`` names the default output folder ``out/studies/<name>``.
``model``
    The model file, relative to the study file.
``duration``, ``dt``, ``switching``, ``settle_time``
    Simulated time per case [s], time step [s] (``1e-3``), ``event`` or ``step`` switching,
    start of the settled part for RMS and regime [s] (default: the second half of each run).
``outputs``
    Model outputs whose peak ``max |y|`` over the run (and half peak-to-peak amplitude over
    the settled part) go into the table (default: all of them).
``reference_speed``
    ``flutter`` (default): the linear flutter speed of the model's nominal region, computed
    once, so that ``speed_ratio`` means U/U_F; or a number [m/s].
``seed``
    Seed of the random sample (an integer; recorded in every row).
``fixed``, ``grid``, ``random``
    The case variables (each named in one of the three at most):

    - ``fixed``: ``NAME: value``, the same in every case;
    - ``grid``: ``NAME: [v1, v2, ...]`` or ``NAME: {start, stop, num}`` (evenly spaced,
      both ends included); the cases are the Cartesian product;
    - ``random``: ``samples: N`` and ``variables: {NAME: DISTRIBUTION}`` with a distribution
      ``{uniform: [low, high]}``, ``{normal: [mean, std]}``, ``{integers: [low, high]}``
      (``low <= n < high``) or ``{choice: [a, b, ...]}``; N independent draws at every grid
      point.

    Names: ``speed`` [m/s] or ``speed_ratio`` [U/U_ref] (exactly one of the two, somewhere);
    any model parameter by its name (``delta0`` [rad], ``K_beta`` [N m/rad], ...);
    ``initial.<state>`` (a coordinate or its rate, e.g. ``initial.beta`` [rad],
    ``initial.alpha_dot`` [rad/s]); ``one_cycle.amplitude`` [rad] and ``one_cycle.frequency``
    [Hz] (the seed's one-cycle flap oscillation; frequency 3 Hz unless given);
    ``gust.amplitude`` [m/s], ``gust.length`` [m], ``gust.delay`` [s] (a 1-cosine gust);
    ``turbulence.spectrum`` (``dryden`` or ``von_karman``), ``turbulence.intensity`` [m/s],
    ``turbulence.scale_length`` [m], ``turbulence.seed`` (an integer); ``controller``
    (``zero``, a controller file relative to the study file, or ``module:Class``).
``plot``
    Optional: ``{kind: map, x: NAME, y: NAME, amplitude: OUTPUT}`` (a stability map) or
    ``{kind: exceedance, outputs: [...], by: NAME}`` (exceedance curves of the peaks), with
    ``units: {NAME: unit}`` for model parameters on the axes (``rad`` is shown in degrees).

Limits: at most :data:`MAX_CASES` cases, :data:`MAX_GRID_VALUES` values per grid axis, and
``duration / dt`` at most :data:`MAX_STEPS` steps per case.
"""
import hashlib
import json
import math
import os
from dataclasses import dataclass, field

import yaml

from ..inputs.errors import InputError
from ..inputs.fields import FieldReader

__all__ = ['StudyError', 'StudySpec', 'Variable', 'load_study', 'study_from_dict',
           'STUDY_KEYS', 'DISTRIBUTIONS', 'MAX_CASES', 'MAX_GRID_VALUES', 'MAX_STEPS',
           'EVENT_VARIABLES', 'SPECTRA']

STUDY_KEYS = ('name', 'description', 'model', 'duration', 'dt', 'switching', 'settle_time',
              'outputs', 'reference_speed', 'seed', 'fixed', 'grid', 'random', 'plot')
DISTRIBUTIONS = ('uniform', 'normal', 'integers', 'choice')
SPECTRA = ('dryden', 'von_karman')
MAX_CASES = 2_000_000
MAX_GRID_VALUES = 100_000
MAX_STEPS = 2_000_000
#: The disturbance and initial-condition variables (``initial.<state>`` besides these).
EVENT_VARIABLES = ('one_cycle.amplitude', 'one_cycle.frequency', 'gust.amplitude',
                   'gust.length', 'gust.delay', 'turbulence.spectrum', 'turbulence.intensity',
                   'turbulence.scale_length', 'turbulence.seed')
_TEXT_VARIABLES = ('turbulence.spectrum', 'controller')
_INT_VARIABLES = ('turbulence.seed',)
_PLOT_KEYS = {'map': {'kind', 'x', 'y', 'amplitude', 'units'},
              'exceedance': {'kind', 'outputs', 'by', 'units'}}


class StudyError(InputError):
    """A study file is malformed (names the file and the field)."""


@dataclass
class Variable:
    """One case variable: where it is set (``fixed``, ``grid``, ``random``) and how.

    ``values`` holds the fixed value (one entry) or the grid values; ``distribution`` and
    ``arguments`` the random draw.
    """

    name: str
    where: str
    values: list = None
    distribution: str = None
    arguments: list = None

    @property
    def kind(self):
        """``float``, ``int`` or ``str``: the column type in the results table."""
        if self.name in _TEXT_VARIABLES:
            return 'str'
        if self.name in _INT_VARIABLES:
            return 'int'
        return 'float'


@dataclass
class StudySpec:
    """A parsed, validated study. Build with :func:`load_study`."""

    source: str
    name: str
    description: str
    model_path: str
    model: object
    duration: float
    dt: float
    switching: str
    settle_time: float
    outputs: list
    reference_speed: float
    reference_kind: str
    seed: int
    variables: dict
    samples: int
    plot: dict
    controllers: dict = field(default_factory=dict)
    text: str = ''

    @property
    def grid(self):
        """The grid variables, in file order."""
        return [v for v in self.variables.values() if v.where == 'grid']

    @property
    def random(self):
        """The random variables, sorted by name (their draw order)."""
        return sorted((v for v in self.variables.values() if v.where == 'random'),
                      key=lambda v: v.name)

    @property
    def grid_size(self):
        return math.prod(len(v.values) for v in self.grid)

    @property
    def n_cases(self):
        return self.grid_size * max(self.samples, 1)

    def settings(self):
        """What every case's result depends on besides its own inputs (JSON-able)."""
        return {'model_hash': self.model.content_hash, 'duration': self.duration,
                'dt': self.dt, 'switching': self.switching, 'settle_time': self.settle_time,
                'outputs': list(self.outputs), 'reference_speed': self.reference_speed,
                'seed': self.seed,
                'controllers': {k: hashlib.sha256(v.encode()).hexdigest()[:16]
                                for k, v in sorted(self.controllers.items())}}

    @property
    def fingerprint(self):
        """Hash of :meth:`settings`: a results folder holds the cases of one fingerprint."""
        canon = json.dumps(self.settings(), sort_keys=True).encode()
        return hashlib.sha256(canon).hexdigest()[:16]


def load_study(path):
    """Read and validate a study file.

    Parameters
    ----------
    path : str
        The STUDY.yaml file.

    Returns
    -------
    StudySpec

    Raises
    ------
    StudyError
        Naming the file and the field, for anything malformed (a bad model file raises the
        model's :class:`~aeroservo_sim.inputs.errors.ModelError`, naming that file).
    """
    path = str(path)
    try:
        with open(path, 'rb') as f:
            data = f.read()
    except OSError as exc:
        raise StudyError(f'cannot read the study file ({exc.strerror})', path) from None
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError:
        raise StudyError('not a text (UTF-8) YAML file', path) from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise StudyError(f'YAML does not parse{where}: {getattr(exc, "problem", exc)}',
                         path) from None
    if raw is None:
        raise StudyError('the file is empty', path)
    return study_from_dict(raw, path, base_dir=os.path.dirname(os.path.abspath(path)),
                           text=text)


class _Reader(FieldReader):
    error = StudyError


def study_from_dict(raw, source='<study>', base_dir='.', text=''):
    """Validate a study given as a dict (the parsed YAML). See the module docstring."""
    from ..model.schema import load_model
    r = _Reader(source)
    r.mapping(raw, 'top level', allowed=STUDY_KEYS, required=('model', 'duration'))
    name = r.text(raw.get('name', os.path.splitext(os.path.basename(source))[0]), 'name')
    if not all(c.isalnum() or c in '-_.' for c in name):
        r.fail('name', f'may hold letters, digits and - _ . only (it names a folder), '
                       f'got {name!r}')
    model_path = os.path.join(base_dir, r.text(raw['model'], 'model'))
    try:
        model = load_model(model_path)
    except InputError as exc:                 # names the model file and its field
        r.fail('model', str(exc))
    duration = r.number(raw['duration'], 'duration', positive=True)
    dt = r.number(raw.get('dt', 1e-3), 'dt', positive=True)
    if duration / dt > MAX_STEPS:
        r.fail('duration', f'{duration / dt:.0f} steps per case; at most {MAX_STEPS}')
    if duration / dt < 10:
        r.fail('duration', f'must be at least 10 time steps (dt = {dt}), got {duration}')
    switching = raw.get('switching', 'event')
    if switching not in ('event', 'step'):
        r.fail('switching', f"must be 'event' or 'step', got {switching!r}")
    settle = raw.get('settle_time')
    if settle is not None:
        settle = r.number(settle, 'settle_time', nonnegative=True)
        if not settle < duration:
            r.fail('settle_time', f'must be below the duration {duration}, got {settle}')
    names = [o.name for o in model.outputs]
    outputs = raw.get('outputs', names)
    if not isinstance(outputs, list) or not outputs:
        r.fail('outputs', f'expected a non-empty list of model outputs {names}')
    for i, o in enumerate(outputs):
        if o not in names:
            r.fail(f'outputs[{i}]', f'unknown output {o!r}; the model has {names}')
    if len(set(outputs)) != len(outputs):
        r.fail('outputs', 'lists an output twice')
    seed = r.integer(raw.get('seed', 0), 'seed')
    if seed < 0:
        r.fail('seed', f'must be >= 0, got {seed}')
    variables, samples = _variables(r, raw, model)
    controllers = _controllers(r, variables, model, dt, base_dir)
    ref = raw.get('reference_speed', 'flutter')
    if ref == 'flutter':
        ref_speed = None
        if any(v.name == 'speed_ratio' for v in variables.values()):
            ref_speed = _flutter_speed(r, model)
    else:
        ref_speed = r.number(ref, 'reference_speed', positive=True)
    spec = StudySpec(source=source, name=name, description=str(raw.get('description', '')),
                     model_path=model_path, model=model, duration=duration, dt=dt,
                     switching=switching, settle_time=settle, outputs=list(outputs),
                     reference_speed=ref_speed,
                     reference_kind='flutter' if ref == 'flutter' else 'given', seed=seed,
                     variables=variables, samples=samples, plot=None,
                     controllers=controllers, text=text)
    spec.plot = _plot(r, raw.get('plot'), spec)
    if spec.n_cases > MAX_CASES:
        r.fail('grid', f'{spec.n_cases} cases; a study may have at most {MAX_CASES} '
                       f'(split it into several studies)')
    return spec


def _flutter_speed(r, model):
    import numpy as np
    from ..analysis.flutter import flutter_point
    u_f, _, _ = flutter_point(model, model.nominal_region, np.arange(1.0, 120.0, 0.25))
    if u_f is None:
        r.fail('reference_speed', 'the nominal region has no flutter speed below 120 m/s; '
                                  'give reference_speed in m/s')
    return float(u_f)


def _check_name(r, name, field, model):
    states = _state_names(model)
    if name in ('speed', 'speed_ratio', 'controller') or name in EVENT_VARIABLES:
        if name in model.parameters:
            r.fail(field, f'the model parameter {name!r} has the name of a study variable')
        return
    if name.startswith('initial.'):
        state = name[len('initial.'):]
        if state not in states:
            r.fail(field, f'unknown initial condition {state!r}; use a coordinate or its '
                          f'rate: {states}')
        return
    if name not in model.parameters:
        r.fail(field, f'unknown variable {name!r}; use speed, speed_ratio, a model '
                      f'parameter {sorted(model.parameters)}, initial.<state>, '
                      f'{", ".join(EVENT_VARIABLES)} or controller')


def _state_names(model):
    names = model.coordinate_names
    return names + [n + '_dot' for n in names]


def _value(r, var, value, field):
    """One value of a variable, checked for its kind and range."""
    if var.kind == 'str':
        v = r.text(value, field)
        if var.name == 'turbulence.spectrum' and v not in SPECTRA:
            r.fail(field, f'must be one of {list(SPECTRA)}, got {v!r}')
        return v
    if var.kind == 'int':
        v = r.integer(value, field)
        if not 0 <= v < 2 ** 63:
            r.fail(field, f'must be >= 0, got {v}')
        return v
    positive = var.name in ('speed', 'speed_ratio', 'one_cycle.frequency', 'gust.length',
                            'turbulence.intensity', 'turbulence.scale_length')
    nonneg = var.name in ('gust.delay',)
    return r.number(value, field, positive=positive, nonnegative=nonneg)


def _variables(r, raw, model):
    variables = {}

    def add(name, where, field):
        name = str(name)
        _check_name(r, name, field, model)
        if name in variables:
            r.fail(field, f'{name!r} is already set in {variables[name].where}')
        var = Variable(name, where)
        variables[name] = var
        return var

    fixed = raw.get('fixed') or {}
    r.mapping(fixed, 'fixed')
    for name, value in fixed.items():
        var = add(name, 'fixed', f'fixed.{name}')
        var.values = [_value(r, var, value, f'fixed.{name}')]
    grid = raw.get('grid') or {}
    r.mapping(grid, 'grid')
    for name, value in grid.items():
        field = f'grid.{name}'
        var = add(name, 'grid', field)
        var.values = _grid_values(r, var, value, field)
    rnd = raw.get('random') or {}
    r.mapping(rnd, 'random', allowed=('samples', 'variables'))
    samples = r.integer(rnd.get('samples', 0), 'random.samples')
    if samples < 0:
        r.fail('random.samples', f'must be >= 0, got {samples}')
    rvars = rnd.get('variables') or {}
    r.mapping(rvars, 'random.variables')
    if rvars and samples < 1:
        r.fail('random.samples', 'must be >= 1 when random variables are given')
    for name, value in rvars.items():
        field = f'random.variables.{name}'
        var = add(name, 'random', field)
        _distribution(r, var, value, field)
    speeds = [n for n in ('speed', 'speed_ratio') if n in variables]
    if len(speeds) != 1:
        r.fail('grid', 'set exactly one of speed [m/s] and speed_ratio [U/U_ref] (in fixed, '
                       f'grid or random), got {speeds or "neither"}')
    if 'one_cycle.frequency' in variables and 'one_cycle.amplitude' not in variables:
        r.fail('fixed', 'one_cycle.frequency needs one_cycle.amplitude')
    gust = [n for n in variables if n.startswith('gust.')]
    if gust and not {'gust.amplitude', 'gust.length'} <= set(gust):
        r.fail('fixed', f'a gust needs gust.amplitude and gust.length, got {sorted(gust)}')
    turb = [n for n in variables if n.startswith('turbulence.')]
    need = {'turbulence.spectrum', 'turbulence.intensity', 'turbulence.scale_length',
            'turbulence.seed'}
    if turb and not need <= set(turb):
        r.fail('fixed', f'turbulence needs {sorted(need)}, got {sorted(turb)}')
    if (gust or turb) and not model.aero.has_gust:
        r.fail('fixed', f'the model {model.source} has no gust input (aerodynamics.gust: '
                        f'true)')
    if 'one_cycle.amplitude' in variables and not model.inputs:
        r.fail('fixed', 'the model has no input channel for a one-cycle flap oscillation')
    return variables, samples


def _grid_values(r, var, value, field):
    if isinstance(value, dict):
        r.mapping(value, field, allowed=('start', 'stop', 'num'),
                  required=('start', 'stop', 'num'))
        if var.kind != 'float':
            r.fail(field, f'{var.name} takes a list of values, not start/stop/num')
        start = r.number(value['start'], f'{field}.start')
        stop = r.number(value['stop'], f'{field}.stop')
        num = r.integer(value['num'], f'{field}.num')
        if not 1 <= num <= MAX_GRID_VALUES:
            r.fail(f'{field}.num', f'must be within 1..{MAX_GRID_VALUES}, got {num}')
        if num > 1 and not stop > start:
            r.fail(f'{field}.stop', f'must be greater than start ({start}), got {stop}')
        step = (stop - start) / (num - 1) if num > 1 else 0.0
        values = [start + i * step for i in range(num - 1)] + [stop] if num > 1 else [start]
        return [_value(r, var, v, field) for v in values]
    if not isinstance(value, list) or not value:
        r.fail(field, 'expected a non-empty list of values or {start, stop, num}')
    if len(value) > MAX_GRID_VALUES:
        r.fail(field, f'{len(value)} values; at most {MAX_GRID_VALUES}')
    values = [_value(r, var, v, f'{field}[{i}]') for i, v in enumerate(value)]
    if len(set(values)) != len(values):
        r.fail(field, 'lists a value twice')
    return values


def _distribution(r, var, value, field):
    r.mapping(value, field, allowed=DISTRIBUTIONS)
    if len(value) != 1:
        r.fail(field, f'expected one distribution of {list(DISTRIBUTIONS)}, got '
                      f'{sorted(value) or "none"}')
    (dist, args), = value.items()
    var.distribution = dist
    f = f'{field}.{dist}'
    if not isinstance(args, list):
        r.fail(f, f'expected a list of arguments, got {type(args).__name__}')
    if dist == 'choice':
        if not args:
            r.fail(f, 'expected a non-empty list of values')
        var.arguments = [_value(r, var, a, f'{f}[{i}]') for i, a in enumerate(args)]
        return
    if len(args) != 2:
        r.fail(f, f'expected two numbers, got {len(args)}')
    if dist == 'integers':
        if var.kind != 'int':
            r.fail(f, f'{var.name} is not an integer variable')
        lo, hi = (r.integer(a, f'{f}[{i}]') for i, a in enumerate(args))
        if not 0 <= lo < hi:
            r.fail(f, f'needs 0 <= low < high, got {args}')
        var.arguments = [lo, hi]
        return
    if var.kind != 'float':
        r.fail(f, f'{var.name} takes choice or integers, not {dist}')
    a, b = (r.number(x, f'{f}[{i}]') for i, x in enumerate(args))
    if dist == 'uniform' and not b > a:
        r.fail(f, f'needs low < high, got {args}')
    if dist == 'normal' and not b > 0:
        r.fail(f, f'needs a standard deviation > 0, got {b}')
    var.arguments = [a, b]


def _controllers(r, variables, model, dt, base_dir):
    """Every controller named: checked now (errors name its file), files read as text."""
    from ..engine.controllers import load_controller
    var = variables.get('controller')
    if var is None:
        return {}
    names = var.values if var.values is not None else var.arguments
    texts = {}
    for spec in names:
        if spec == 'zero' or (':' in spec and not spec.endswith(('.yaml', '.yml'))):
            try:
                load_controller(spec, len(model.outputs), len(model.inputs), dt)
            except InputError as exc:
                r.fail(f'{var.where}.controller', str(exc))
            texts[spec] = ''
            continue
        path = os.path.join(base_dir, spec)
        try:
            load_controller(path, len(model.outputs), len(model.inputs), dt)
        except InputError as exc:             # names the controller file and its field
            r.fail(f'{var.where}.controller', str(exc))
        with open(path, encoding='utf-8') as f:
            texts[spec] = f.read()
    return texts


def _plot(r, raw, spec):
    if raw is None:
        return None
    r.mapping(raw, 'plot', required=('kind',))
    kind = raw['kind']
    if kind not in _PLOT_KEYS:
        r.fail('plot.kind', f'must be one of {sorted(_PLOT_KEYS)}, got {kind!r}')
    r.mapping(raw, 'plot', allowed=_PLOT_KEYS[kind])
    numeric = [v.name for v in spec.variables.values() if v.kind == 'float']
    out = {'kind': kind}
    units = raw.get('units') or {}
    r.mapping(units, 'plot.units')
    for k, u in units.items():
        r.text(u, f'plot.units.{k}')
    out['units'] = {str(k): str(u) for k, u in units.items()}
    if kind == 'map':
        for axis in ('x', 'y'):
            name = raw.get(axis)
            if name not in numeric:
                r.fail(f'plot.{axis}', f'must be a numeric study variable {numeric}, '
                                       f'got {name!r}')
            out[axis] = name
        amp = raw.get('amplitude', spec.outputs[0])
        if amp not in spec.outputs:
            r.fail('plot.amplitude', f'must be one of the study outputs {spec.outputs}, '
                                     f'got {amp!r}')
        out['amplitude'] = amp
    else:
        outs = raw.get('outputs', spec.outputs)
        if not isinstance(outs, list) or not outs or any(o not in spec.outputs for o in outs):
            r.fail('plot.outputs', f'must be a list of the study outputs {spec.outputs}')
        out['outputs'] = outs
        by = raw.get('by')
        if by is not None and by not in spec.variables:
            r.fail('plot.by', f'must be a study variable {sorted(spec.variables)}, got {by!r}')
        out['by'] = by
    return out
