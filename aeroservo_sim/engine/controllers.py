"""Control laws that close the loop, offline or in the controller node.

Every controller has the same small interface, so a law prototyped offline runs unchanged
in the ROS graph::

    class MyLaw:
        def __init__(self, n_outputs, n_inputs, dt, **options): ...
        def reset(self): ...                        # back to the initial controller state
        def step(self, t, y):                       # t [s], y sensor vector (n_outputs,)
            return u                                # command vector (n_inputs,)

Built in: ``zero``; ``gain`` (a static gain matrix G, u = G y, the seed's eq. 5 closure);
``state_space`` (discrete Ac, Bc, Cc, Dc at the plant's dt). A controller file (YAML) names
the type and its matrices::

    type: gain
    G: [[0.0, -2.0, 0.0, 0.0]]

A user class is named explicitly as ``module:Class`` (imported only then; the module must be
importable, e.g. on PYTHONPATH) and constructed with ``n_outputs``, ``n_inputs``, ``dt`` and
the ``options`` mapping of the file, if any.
"""
import importlib
import math
import os
import weakref

import numpy as np

from ..inputs import limits, safeyaml
from ..inputs.errors import InputError
from ..model.regions import RegionGrid

__all__ = ['ZeroController', 'GainController', 'StateSpaceController', 'ScheduledGain',
           'LoopImperfections', 'load_controller', 'check_command', 'controller_name',
           'CONTROLLER_TYPES']

CONTROLLER_TYPES = ('zero', 'gain', 'state_space', 'scheduled_gain', 'class')
LOOP_KEYS = ('delay_steps', 'sensor_noise', 'noise_seed', 'command_limit', 'rate_limit',
             'sensor_bandwidth')


class ScheduledGain:
    """A gain matrix scheduled on a nonlinear parameter measured by the sensors (seed eq. 5).

    ``v = c . y``; the gain ``G_i`` of the interval of ``v`` between ``breakpoints`` is used
    (``len(gains) == len(breakpoints) + 1``), e.g. one gain inside a freeplay band and another
    outside it.
    """

    def __init__(self, coefficients, breakpoints, gains, n_outputs, n_inputs, dt=None,
                 source='<scheduled_gain>'):
        self.c = np.asarray(coefficients, float).reshape(-1)
        self.breakpoints = np.asarray(breakpoints, float).reshape(-1)
        self.gains = [np.atleast_2d(np.asarray(g, float)) for g in gains]
        if self.c.size != n_outputs:
            raise InputError(f'has {self.c.size} entries; expected {n_outputs} (one per sensor)',
                             source, 'coefficients')
        if np.any(np.diff(self.breakpoints) <= 0) or not np.all(np.isfinite(self.breakpoints)):
            raise InputError('must be finite and strictly increasing', source, 'breakpoints')
        if len(self.gains) != self.breakpoints.size + 1:
            raise InputError(f'needs {self.breakpoints.size + 1} gains for '
                             f'{self.breakpoints.size} breakpoints', source, 'gains')
        for i, g in enumerate(self.gains):
            if g.shape != (n_inputs, n_outputs) or not np.all(np.isfinite(g)):
                raise InputError(f'has shape {g.shape} but should be ({n_inputs}, {n_outputs}) '
                                 f'and finite', source, f'gains[{i}]')
        self._grid = RegionGrid([self.breakpoints], (self.breakpoints.size + 1,))

    def reset(self):
        pass

    def gain_for(self, y):
        return self.gains[self._grid.index([float(self.c @ y)])]

    def step(self, t, y):
        return self.gain_for(y) @ y


class LoopImperfections:
    """Wraps a controller with what a real loop adds: sensor dynamics and noise, command
    limits and a transport delay.

    Order each step: ``y + noise`` -> sensor dynamics (a first-order lag of bandwidth
    ``sensor_bandwidth`` Hz, discretized exactly: ``yf = a yf + (1 - a) y`` with
    ``a = exp(-2 pi f dt)``) -> inner law -> deflection limit (clip to +-``command_limit``) ->
    rate limit (at most ``rate_limit * dt`` from the previous command) -> delay line of
    ``delay_steps`` steps -> command. The noise is Gaussian with standard deviation
    ``sensor_noise`` (one per sensor, or one for all), seeded (``noise_seed``), so runs are
    reproducible; ``reset`` restarts the noise sequence. The sensor lag is part of
    :meth:`linear_form`; limits and noise are not.
    """

    def __init__(self, inner, n_outputs, n_inputs, dt, delay_steps=0, sensor_noise=None,
                 noise_seed=0, command_limit=None, rate_limit=None, sensor_bandwidth=None,
                 source='<controller>'):
        delay_steps = _whole(delay_steps, source, 'delay_steps', 0, limits.DELAY_STEPS)
        noise = np.zeros(n_outputs) if sensor_noise is None else _per_sensor(
            sensor_noise, n_outputs, source, 'sensor_noise', positive=False)
        seed = _whole(noise_seed, source, 'noise_seed', 0, 2 ** 63 - 1)
        command_limit = _limit(command_limit, source, 'command_limit')
        rate_limit = _limit(rate_limit, source, 'rate_limit')
        self.inner, self.n_inputs, self.dt = inner, n_inputs, dt
        self.source = source
        self.delay_steps, self.noise, self.seed = delay_steps, noise, seed
        self.command_limit, self.rate_limit = command_limit, rate_limit
        self.lag = None
        if sensor_bandwidth is not None:
            f = _per_sensor(sensor_bandwidth, n_outputs, source, 'sensor_bandwidth',
                            positive=True, unit='Hz')
            self.lag = np.exp(-2 * np.pi * f * dt)
        self.n_outputs = n_outputs
        self.reset()

    def reset(self):
        self.inner.reset()
        self.rng = np.random.default_rng(self.seed)
        self.previous = np.zeros(self.n_inputs)
        self.line = [np.zeros(self.n_inputs) for _ in range(self.delay_steps)]
        self.filtered = np.zeros(self.n_outputs)

    def linear_form(self):
        """Linear form of the sensor lag followed by the inner law (limits and noise left out;
        the delay is a separate argument of the closed-loop analysis).
        """
        Ac, Bc, Cc, Dc = (np.atleast_2d(m) for m in self.inner.linear_form())
        if self.lag is None:
            return Ac, Bc, Cc, Dc
        a = np.diag(self.lag)
        b = np.eye(self.n_outputs) - a
        m, ny = Ac.shape[0], self.n_outputs
        A = np.zeros((m + ny, m + ny))
        A[:m, :m], A[:m, m:], A[m:, m:] = Ac, Bc @ a, a
        B = np.vstack([Bc @ b, b])
        C = np.hstack([Cc, Dc @ a])
        return A, B, C, Dc @ b

    def step(self, t, y):
        if np.any(self.noise):
            y = y + self.noise * self.rng.standard_normal(y.shape)
        if self.lag is not None:
            self.filtered = self.lag * self.filtered + (1 - self.lag) * y
            y = self.filtered
        u = check_command(self.inner.step(t, y), self.n_inputs, self.inner, self.source)
        if self.command_limit is not None:
            u = np.clip(u, -self.command_limit, self.command_limit)
        if self.rate_limit is not None:
            du = self.rate_limit * self.dt
            u = np.clip(u, self.previous - du, self.previous + du)
        self.previous = u
        if self.delay_steps:
            self.line.append(u)
            u = self.line.pop(0)
        return u


def _shown(value):
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + '...'


def _number(value, source, field):
    """A real number (not a bool, not text) as a float."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)):
        raise InputError(f'must be a number, got {_shown(value)}', source, field)
    try:
        return float(value)
    except OverflowError:
        raise InputError('is too large a number', source, field) from None


def _whole(value, source, field, lo, hi):
    """A whole number in [lo, hi] (an integral float such as 2.0 is accepted)."""
    x = _number(value, source, field)
    if not (math.isfinite(x) and x == int(x) and lo <= x <= hi):
        raise InputError(f'must be a whole number from {lo} to {hi}, got {_shown(value)}',
                         source, field)
    return int(value)


def _limit(value, source, field):
    """``command_limit`` / ``rate_limit``: None or a finite number > 0."""
    if value is None:
        return None
    x = _number(value, source, field)
    if not (math.isfinite(x) and x > 0):
        raise InputError(f'must be > 0, got {_shown(value)}', source, field)
    return x


def _per_sensor(value, n_outputs, source, field, positive, unit=''):
    """One finite number for all sensors or a list of one per sensor; >= 0 (or > 0)."""
    values = value if isinstance(value, (list, tuple, np.ndarray)) else [value]
    if len(values) not in (1, n_outputs):
        raise InputError(f'has {len(values)} values; expected one, or one per sensor '
                         f'({n_outputs})', source, field)
    x = np.array([_number(v, source, f'{field}[{i}]' if len(values) > 1 else field)
                  for i, v in enumerate(values)])
    bad = ~np.isfinite(x) | ((x <= 0) if positive else (x < 0))
    if np.any(bad):
        unit = f' {unit}' if unit else ''
        raise InputError(f'must be finite and {"> 0" if positive else ">= 0"}{unit} (one per '
                         'sensor or one for all)', source, field)
    return np.broadcast_to(x, (n_outputs,)).copy()


#: The controller file a user's law object came from (``type: class``), for its messages;
#: weak, so the law's lifetime is its owner's
_LAW_FILES = weakref.WeakKeyDictionary()


def _remember_file(law, path):
    try:
        _LAW_FILES[law] = path
    except TypeError:          # not weakly referable, or unhashable: named by its class only
        pass


def controller_name(law):
    """``module:Class`` of a control law object (how it is named on the command line)."""
    cls = type(law)
    return f'{cls.__module__}:{cls.__qualname__}'


def check_command(u, n_inputs, law, source=None):
    """The command returned by ``law.step`` as a float vector of ``n_inputs`` values.

    The one check of a control law's answer, offline
    (:func:`aeroservo_sim.engine.simulate.simulate`,
    :class:`LoopImperfections`) and in the controller node.

    Parameters
    ----------
    u : array_like
        What ``step`` returned.
    n_inputs : int
        Commands the plant takes (its model inputs).
    law : object
        The control law (its class is named in the error).
    source : str, optional
        The controller file the law came from.

    Raises
    ------
    InputError
        Naming the law's class (and file): not numbers, or not ``n_inputs`` of them.
    """
    try:
        arr = np.asarray(u, dtype=float)
    except (TypeError, ValueError):
        raise _command_error(f'returned {_shown(u)}; expected {n_inputs} number(s), one per '
                             'model input', law, source) from None
    if arr.size != n_inputs:
        raise _command_error(f'returned {arr.size} value(s); expected {n_inputs}, one per '
                             'model input', law, source)
    return arr.reshape(n_inputs)


def _command_error(message, law, source):
    """The InputError of :func:`check_command`, naming the law's class and file (built only
    when there is an error: the check runs every step).
    """
    name = controller_name(law)
    if source is None:
        try:
            source = _LAW_FILES.get(law)
        except TypeError:
            source = None
    if source:
        return InputError(message, source, f'class {name}: step()')
    return InputError(message, name, 'step()')


class ZeroController:
    """Commands zero: the open loop."""

    def __init__(self, n_outputs, n_inputs, dt=None):
        self.n_inputs = n_inputs
        self.n_outputs = n_outputs

    def linear_form(self):
        """Discrete ``(Ac, Bc, Cc, Dc)`` of this (linear) law, for closed-loop analysis."""
        return (np.zeros((0, 0)), np.zeros((0, self.n_outputs)), np.zeros((self.n_inputs, 0)),
                np.zeros((self.n_inputs, self.n_outputs)))

    def reset(self):
        pass

    def step(self, t, y):
        return np.zeros(self.n_inputs)


class GainController:
    """``u = G y`` with a static gain matrix ``G`` (n_inputs x n_outputs)."""

    def __init__(self, G, n_outputs=None, n_inputs=None, dt=None, source='G'):
        G = np.atleast_2d(np.asarray(G, float))
        if n_outputs is not None and G.shape != (n_inputs, n_outputs):
            raise InputError(f'has shape {G.shape} but should be ({n_inputs}, {n_outputs}) '
                             f'(inputs x sensors)', source, 'G')
        if not np.all(np.isfinite(G)):
            raise InputError('contains NaN or Inf', source, 'G')
        self.G = G

    def linear_form(self):
        ny = self.G.shape[1]
        return (np.zeros((0, 0)), np.zeros((0, ny)), np.zeros((self.G.shape[0], 0)), self.G)

    def reset(self):
        pass

    def step(self, t, y):
        return self.G @ y


class StateSpaceController:
    """Discrete controller ``xc[k+1] = Ac xc + Bc y``, ``u = Cc xc + Dc y``."""

    def __init__(self, Ac, Bc, Cc, Dc, n_outputs=None, n_inputs=None, dt=None, source='<ss>'):
        Ac, Bc, Cc, Dc = (np.atleast_2d(np.asarray(m, float)) for m in (Ac, Bc, Cc, Dc))
        nc = Ac.shape[0]
        ny = Bc.shape[1] if n_outputs is None else n_outputs
        nu = Cc.shape[0] if n_inputs is None else n_inputs
        for name, m, shape in (('Ac', Ac, (nc, nc)), ('Bc', Bc, (nc, ny)), ('Cc', Cc, (nu, nc)),
                               ('Dc', Dc, (nu, ny))):
            if m.shape != shape:
                raise InputError(f'has shape {m.shape} but should be {shape}', source, name)
            if not np.all(np.isfinite(m)):
                raise InputError('contains NaN or Inf', source, name)
        self.Ac, self.Bc, self.Cc, self.Dc = Ac, Bc, Cc, Dc
        self.reset()

    def linear_form(self):
        return self.Ac, self.Bc, self.Cc, self.Dc

    def reset(self):
        self.xc = np.zeros(self.Ac.shape[0])

    def step(self, t, y):
        u = self.Cc @ self.xc + self.Dc @ y
        self.xc = self.Ac @ self.xc + self.Bc @ y
        return u


def _matrix(data, key, source, field=None):
    field = key if field is None else field
    if isinstance(data, dict) and key not in data:
        raise InputError(f'missing key {key!r}', source, field)
    value = data[key]
    if isinstance(value, str) or (isinstance(value, list) and any(
            isinstance(v, (str, dict)) or (isinstance(v, list) and any(
                isinstance(w, (str, dict, list)) for w in v)) for v in value)):
        raise InputError('must be a matrix of numbers (list of rows)', source, field)
    try:
        m = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError('must be a matrix of numbers (list of rows)', source, field) from None
    if m.ndim > 2:
        raise InputError('must be a matrix (list of rows)', source, field)
    return np.atleast_2d(m)


def load_controller(spec, n_outputs, n_inputs, dt):
    """Build a controller from ``'zero'``, a YAML file, or ``'module:Class'``.

    Parameters
    ----------
    spec : str
        ``zero``, a path to a controller YAML file, or ``package.module:ClassName``.
    n_outputs, n_inputs : int
        Sensor and command vector lengths of the plant.
    dt : float
        Plant time step [s].

    Raises
    ------
    InputError
        Naming the file and field, or the class, that is wrong.
    """
    if spec in (None, '', 'zero'):
        return ZeroController(n_outputs, n_inputs, dt)
    if os.path.isfile(spec) or spec.endswith(('.yaml', '.yml')):
        return _from_file(spec, n_outputs, n_inputs, dt)
    if ':' in spec:
        return _from_class(spec, n_outputs, n_inputs, dt, {})
    raise InputError("expected 'zero', a controller .yaml file or 'module:Class'", spec)


def _from_file(path, n_outputs, n_inputs, dt):
    data = safeyaml.load_file(path, limits.CONTROLLER_FILE_BYTES, InputError,
                              'controller file')
    if not isinstance(data, dict):
        raise InputError('expected a mapping with a type', path)
    kind = data.get('type')
    allowed = {'zero': {'type'}, 'gain': {'type', 'G'},
               'state_space': {'type', 'Ac', 'Bc', 'Cc', 'Dc'},
               'scheduled_gain': {'type', 'coefficients', 'breakpoints', 'gains'},
               'class': {'type', 'class', 'options'}}
    allowed = {k: v | set(LOOP_KEYS) | {'description'} for k, v in allowed.items()}
    if not isinstance(kind, str) or kind not in allowed:
        raise InputError(f"must be one of {sorted(allowed)}, got {_shown(kind)}", path, 'type')
    unknown = sorted(set(map(str, data)) - allowed[kind])
    if unknown:
        raise InputError(f'unknown key(s) {unknown} for type {kind}', path)
    inner = _base_from_file(data, kind, path, n_outputs, n_inputs, dt)
    loop = {k: data[k] for k in LOOP_KEYS if k in data}
    if not loop:
        return inner
    return LoopImperfections(inner, n_outputs, n_inputs, dt, source=path, **loop)


def _base_from_file(data, kind, path, n_outputs, n_inputs, dt):
    if kind == 'zero':
        return ZeroController(n_outputs, n_inputs, dt)
    if kind == 'gain':
        return GainController(_matrix(data, 'G', path), n_outputs, n_inputs, dt, source=path)
    if kind == 'state_space':
        mats = [_matrix(data, k, path) for k in ('Ac', 'Bc', 'Cc', 'Dc')]
        return StateSpaceController(*mats, n_outputs=n_outputs, n_inputs=n_inputs, dt=dt,
                                    source=path)
    if kind == 'scheduled_gain':
        for key in ('coefficients', 'breakpoints', 'gains'):
            if key not in data:
                raise InputError(f'missing key {key!r}', path, key)
        if not isinstance(data['gains'], list) or not data['gains']:
            raise InputError('expected a list of gain matrices', path, 'gains')
        gains = [_matrix(data['gains'], i, path, f'gains[{i}]')
                 for i in range(len(data['gains']))]
        return ScheduledGain(_matrix(data, 'coefficients', path).ravel(),
                             _matrix(data, 'breakpoints', path).ravel(), gains,
                             n_outputs, n_inputs, dt, source=path)
    options = data.get('options') or {}
    if not isinstance(options, dict):
        raise InputError('must be a mapping', path, 'options')
    if not isinstance(data.get('class'), str):
        raise InputError("must name the class as 'module:Class'", path, 'class')
    law = _from_class(data['class'], n_outputs, n_inputs, dt, options)
    _remember_file(law, path)
    return law


def _from_class(spec, n_outputs, n_inputs, dt, options):
    module_name, _, class_name = spec.partition(':')
    if not module_name or not class_name:
        raise InputError("expected 'module:Class'", spec)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise InputError(f'cannot import module {module_name!r} ({exc})', spec) from None
    cls = getattr(module, class_name, None)
    if cls is None:
        raise InputError(f'module {module_name!r} has no {class_name!r}', spec)
    try:
        ctrl = cls(n_outputs=n_outputs, n_inputs=n_inputs, dt=dt, **options)
    except TypeError as exc:
        raise InputError(f'cannot construct the controller: {exc}', spec) from None
    for method in ('reset', 'step'):
        if not callable(getattr(ctrl, method, None)):
            raise InputError(f'the controller class has no {method}() method', spec)
    return ctrl
