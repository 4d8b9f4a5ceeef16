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
importable: on PYTHONPATH, or, for a controller file, a ``module.py`` next to the file) and
constructed with ``n_outputs``, ``n_inputs``, ``dt`` and the ``options`` mapping of the file,
if any. A law that names its channels rather than hard-coding indices declares a ``channels``
parameter (or a class attribute ``channels = None``) and gets a :class:`Channels`: the plant's
sensor and input names and units, in the order of ``y`` and ``u``::

    class PitchFeedback:
        def __init__(self, n_outputs, n_inputs, dt, channels, gain=-0.05):
            self.pitch = channels.output('alpha_dot')      # the index of y by name
"""
import importlib
import importlib.util
import inspect
import math
import os
import sys
import weakref
from typing import NamedTuple

import numpy as np

from ..inputs import limits, safeyaml
from ..inputs.errors import InputError
from ..model.regions import RegionGrid

__all__ = ['ZeroController', 'GainController', 'StateSpaceController', 'ScheduledGain',
           'LoopImperfections', 'load_controller', 'check_command', 'controller_name',
           'ControllerError', 'step_law', 'Channel', 'Channels', 'CONTROLLER_TYPES',
           'LawTimeout', 'TimedLaw']

CONTROLLER_TYPES = ('zero', 'gain', 'state_space', 'scheduled_gain', 'class')
LOOP_KEYS = ('delay_steps', 'sensor_noise', 'noise_seed', 'command_limit', 'rate_limit',
             'sensor_bandwidth')


class Channel(NamedTuple):
    """One sensor or input of the plant: ``(name, unit)``."""

    name: str
    unit: str


class Channels:
    """The plant's sensors (``outputs``, the entries of ``y``) and inputs (``inputs``, the
    entries of the command ``u``), each a list of :class:`Channel` ``(name, unit)`` in vector
    order: what a control law gets to look its channels up by name.

    Built from the model offline (:meth:`from_model`) and from the plant's latched
    ``plant_info`` in the controller node (:meth:`from_info`): the same names in both.

    Parameters
    ----------
    outputs, inputs : sequence of (str, str)
        ``(name, unit)`` of every sensor and every input, in order.
    """

    def __init__(self, outputs, inputs):
        self.outputs = [Channel(str(n), str(u)) for n, u in outputs]
        self.inputs = [Channel(str(n), str(u)) for n, u in inputs]

    @classmethod
    def from_model(cls, model):
        """The channels of a :class:`~aeroservo_sim.model.system.Model`."""
        return cls([(o.name, o.unit) for o in model.outputs],
                   [(i.name, i.unit) for i in model.inputs])

    @classmethod
    def from_info(cls, info):
        """The channels of a ``plant_info`` object (its ``sensors`` and ``inputs``)."""
        return cls([(s['name'], s.get('unit', '')) for s in info['sensors']],
                   [(i['name'], i.get('unit', '')) for i in info['inputs']])

    def output(self, name):
        """The index in ``y`` of the sensor ``name``.

        Raises
        ------
        InputError
            Naming the sensors the plant has, for a name it does not have.
        """
        return self._index(self.outputs, name, 'sensor')

    def input(self, name):
        """The index in ``u`` of the input ``name`` (InputError for an unknown one)."""
        return self._index(self.inputs, name, 'input')

    @staticmethod
    def _index(channels, name, what):
        for i, c in enumerate(channels):
            if c.name == name:
                return i
        raise InputError(f'the plant has no {what} {name!r}; its {what}s are '
                         f'{[c.name for c in channels]}', 'channels')

    def __repr__(self):
        return f'Channels(outputs={self.outputs!r}, inputs={self.inputs!r})'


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
        if u is None:                   # (np.asarray(None, float) is a NaN)
            raise TypeError('None')
        arr = np.asarray(u, dtype=float)
    except (TypeError, ValueError):
        raise _command_error(f'returned {_shown(u)}; expected {n_inputs} number(s), one per '
                             'model input', law, source) from None
    if arr.size != n_inputs:
        raise _command_error(f'returned {arr.size} value(s); expected {n_inputs}, one per '
                             'model input', law, source)
    if not all(map(math.isfinite, arr.ravel().tolist())):   # (0.25 us; np.isfinite 1 us)
        raise _command_error(f'returned {_shown(arr.ravel().tolist())}: NaN or Inf', law,
                             source)
    return arr.reshape(n_inputs)


def _command_error(message, law, source):
    """The InputError of :func:`check_command`, naming the law's class and file (built only
    when there is an error: the check runs every step).
    """
    law = law.law if isinstance(law, TimedLaw) else law
    name = controller_name(law)
    if source is None:
        try:
            source = _LAW_FILES.get(law)
        except TypeError:
            source = None
    if source:
        return InputError(message, source, f'class {name}: step()')
    return InputError(message, name, 'step()')


class ControllerError(Exception):
    """A control law failed during a run: it raised (SystemExit included), or returned a
    command that is not ``n_inputs`` finite numbers. The run ends with it, offline and in the
    graph; the message names the law, the step, the sim time and the cause.

    Attributes
    ----------
    law : str
        ``module:Class`` of the law (and its controller file, if any).
    step : int
        The step whose sensors the law was answering.
    time : float
        Its sim time [s].
    error : str
        ``ExceptionType: message`` (what the law raised, or the bad command's InputError).
    where : str or None
        The line of the law's code that raised (``file:line in function: source``; the
        innermost frame outside the Python library), None for a bad command.
    """

    def __init__(self, law, step, time, error, where=None):
        self.law, self.step, self.time, self.error, self.where = law, step, time, error, where
        text = f'the control law {law} failed at step {step}, t = {time:.6g} s: {error}'
        super().__init__(text + (f' (at {where})' if where else ''))

    def as_dict(self):
        return {'law': self.law, 'step': self.step, 'sim_time': self.time,
                'error': self.error, 'where': self.where}


def _law_label(law, source):
    """``module:Class (file)`` of a law; a law wrapped in :class:`LoopImperfections` by the
    inner law's class and the file (a :class:`TimedLaw` by the law it times).
    """
    law = law.law if isinstance(law, TimedLaw) else law
    inner = law.inner if isinstance(law, LoopImperfections) else law
    source = source or getattr(law, 'source', None)
    if not source:
        try:
            source = _LAW_FILES.get(inner)
        except TypeError:            # not weakly referable, or unhashable
            source = None
    name = controller_name(inner)
    return f'{name} ({source})' if source else name


def _raise_site(tb):
    """``file:line in function: source`` of the innermost frame of ``tb`` outside the
    Python library and site-packages (the law's own line), else the innermost frame.
    """
    import sysconfig
    import traceback
    frames = traceback.extract_tb(tb)[1:] or traceback.extract_tb(tb)   # not step_law's own
    if not frames:
        return None
    library = tuple(os.path.realpath(sysconfig.get_paths()[k]) for k in ('stdlib', 'purelib',
                                                                         'platlib'))
    own = [f for f in frames if not os.path.realpath(f.filename).startswith(library)
           and f.name != TimedLaw._overran.__name__]          # not the timer's handler
    f = (own or frames)[-1]
    return f'{f.filename}:{f.lineno} in {f.name}' + (f': {f.line.strip()}' if f.line else '')


def step_law(law, t, y, n_inputs, k, source=None):
    """``law.step(t, y)`` checked (:func:`check_command`): the command of step ``k``.

    The one call of a control law in a run, offline (:func:`aeroservo_sim.engine.simulate.
    simulate`) and in the controller node.

    Raises
    ------
    ControllerError
        The law raised anything but KeyboardInterrupt (a ``SystemExit`` of the law's does not
        end the process), or returned a bad command.
    """
    try:
        u = law.step(t, y)
    except KeyboardInterrupt:
        raise
    except InputError as exc:
        if not isinstance(law.law if isinstance(law, TimedLaw) else law, LoopImperfections):
            raise ControllerError(_law_label(law, source), k, t, _exception_text(exc),
                                  _raise_site(exc.__traceback__)) from None
        # the inner law's bad command (LoopImperfections checks it)
        raise ControllerError(_law_label(law, source), k, t, exc.message) from None
    except BaseException as exc:  # noqa: BLE001 - a user's law: SystemExit is its failure too
        raise ControllerError(_law_label(law, source), k, t, _exception_text(exc),
                              _raise_site(exc.__traceback__)) from None
    try:
        return check_command(u, n_inputs, law, source)
    except InputError as exc:
        raise ControllerError(_law_label(law, source), k, t, exc.message) from None


class LawTimeout(Exception):
    """A control law's ``step`` ran longer than its :class:`TimedLaw` allows."""


class TimedLaw:
    """A control law whose every ``step`` must return within ``seconds`` of wall time
    (``simulate --law-timeout``): a step that runs longer is interrupted by SIGALRM, and
    :func:`step_law` turns the :class:`LawTimeout` into the run's :class:`ControllerError`
    naming the law, the step and the sim time.

    Needs the main thread (signals are delivered there). A wall-clock timer set by someone
    else (``signal.alarm``) is kept: it is restored after each step with the time it had left,
    and if it expires during a step its own handler runs. A step costs a few microseconds
    more (two ``setitimer`` and two ``signal.signal`` calls). A law stuck inside C code that
    never returns to Python (a BLAS call on a huge matrix) is interrupted once it does.

    Parameters
    ----------
    law : object
        The control law (``reset()``, ``step(t, y)``); its other attributes are reached
        through this object.
    seconds : float
        Wall time [s] allowed per step, > 0.
    """

    def __init__(self, law, seconds):
        import signal
        import threading
        if not (seconds > 0 and math.isfinite(seconds)):
            raise InputError(f'must be a positive number of seconds, got {seconds!r}',
                             '--law-timeout')
        if threading.current_thread() is not threading.main_thread():
            raise InputError('a step timeout needs the main thread (SIGALRM)', '--law-timeout')
        self.law, self.seconds = law, float(seconds)
        self._signal = signal
        self._deadline = None
        self._outer = None

    def __getattr__(self, name):             # command_limit, linear_form, source, channels ...
        if name == 'law':
            raise AttributeError(name)
        return getattr(self.law, name)

    def reset(self):
        return self.law.reset()

    def _overran(self, signum, frame):
        import time
        if self._deadline is not None and time.monotonic() >= self._deadline - 1e-4:
            raise LawTimeout(f'step() ran longer than the step timeout of {self.seconds:g} s')
        outer = self._outer                    # someone else's timer came first: theirs
        if callable(outer):
            return outer(signum, frame)
        self._signal.signal(signum, outer if outer is not None else self._signal.SIG_DFL)
        self._signal.raise_signal(signum)

    def step(self, t, y):
        import time
        signal = self._signal
        start = time.monotonic()
        self._deadline = start + self.seconds
        self._outer = signal.signal(signal.SIGALRM, self._overran)
        before, _ = signal.setitimer(signal.ITIMER_REAL, self.seconds)
        if 0 < before < self.seconds:
            signal.setitimer(signal.ITIMER_REAL, before)
        try:
            return self.law.step(t, y)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._outer)
            self._deadline = None
            if before > 0:                     # the outer timer, with the time it had left
                signal.setitimer(signal.ITIMER_REAL,
                                 max(before - (time.monotonic() - start), 1e-6))


def _exception_text(exc):
    text = ' '.join(str(exc).split())
    if len(text) > 300:
        text = text[:297] + '...'
    return f'{type(exc).__name__}: {text}' if text else type(exc).__name__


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


def load_controller(spec, n_outputs, n_inputs, dt, channels=None):
    """Build a controller from ``'zero'``, a YAML file, or ``'module:Class'``.

    Parameters
    ----------
    spec : str
        ``zero``, a path to a controller YAML file, or ``package.module:ClassName``.
    n_outputs, n_inputs : int
        Sensor and command vector lengths of the plant.
    dt : float
        Plant time step [s].
    channels : Channels, optional
        The plant's sensor and input names and units, for a user class that asks for them
        (a ``channels`` parameter of its constructor, or a class attribute ``channels``).

    Raises
    ------
    InputError
        Naming the file and field, or the class, that is wrong.
    """
    if spec in (None, '', 'zero'):
        return ZeroController(n_outputs, n_inputs, dt)
    if os.path.isfile(spec) or spec.endswith(('.yaml', '.yml')):
        return _from_file(spec, n_outputs, n_inputs, dt, channels)
    if ':' in spec:
        return _from_class(spec, n_outputs, n_inputs, dt, {}, channels)
    raise InputError("expected 'zero', a controller .yaml file or 'module:Class'", spec)


def _from_file(path, n_outputs, n_inputs, dt, channels=None):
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
    inner = _base_from_file(data, kind, path, n_outputs, n_inputs, dt, channels)
    loop = {k: data[k] for k in LOOP_KEYS if k in data}
    if not loop:
        return inner
    return LoopImperfections(inner, n_outputs, n_inputs, dt, source=path, **loop)


def _base_from_file(data, kind, path, n_outputs, n_inputs, dt, channels=None):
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
    folder = os.path.dirname(os.path.abspath(path))
    _announce_import(path, data['class'], folder)       # before the module's code runs
    law = _from_class(data['class'], n_outputs, n_inputs, dt, options, channels, folder=folder)
    _remember_file(law, path)
    return law


#: (controller file, ``module:Class``) already announced by :func:`_announce_import`.
_ANNOUNCED = set()


def _announce_import(path, spec, folder):
    """One line on stderr (once per file and class in a process), before the import: the
    controller file ``path`` imports a module and runs its class, which is code, not data.

    Printed rather than asked for with a flag: a controller file reaches a run by several
    ways (``simulate``, ``flutter``, ``run``, the controller node's ``controller``
    parameter, a study's ``controllers``), and the line shows in each (on the terminal, in
    the node's log) without changing any of them; a class named on the command line as
    ``module:Class`` is the user's own choice and is not announced.
    """
    key = (os.path.abspath(path), spec)
    if key in _ANNOUNCED:
        return
    _ANNOUNCED.add(key)
    module_name, _, class_name = spec.partition(':')
    first = module_name.split('.')[0]
    where = None
    try:
        found = importlib.util.find_spec(first) if first else None   # (runs no module code)
        where = found.origin if found is not None else None
    except (ImportError, ValueError):
        pass
    if where is None and first and os.path.isfile(os.path.join(folder, first + '.py')):
        where = os.path.join(folder, first + '.py')
    sys.stderr.write(f'aeroservo-sim: note: the controller file {path} imports module '
                     f'{module_name!r} ({where or "not found"}) and runs its class '
                     f'{class_name}: a controller file that names a class runs code; load '
                     'only files you trust\n')
    sys.stderr.flush()


def _import(module_name, spec, folder=None):
    """The module of a user law: importable as it is, else (for a controller file) the
    ``module.py`` (or package) in the file's ``folder``.
    """
    try:
        return importlib.import_module(module_name)
    except ImportError as exc:
        missing = getattr(exc, 'name', None)
        first = module_name.split('.')[0]
        if folder is not None and missing == first and (
                os.path.isfile(os.path.join(folder, first + '.py'))
                or os.path.isdir(os.path.join(folder, first))):
            sys.path.insert(0, folder)
            try:
                return importlib.import_module(module_name)
            except ImportError as inner:
                exc = inner
            finally:
                if folder in sys.path:
                    sys.path.remove(folder)
        where = (f'put {first}.py next to the controller file (in {folder})' if folder
                 else f'name it in a controller file (type: class) with {first}.py next to it')
        raise InputError(f'cannot import module {module_name!r} ({exc}): put the folder that '
                         'holds it on PYTHONPATH (aeroservo-sim run passes PYTHONPATH on to '
                         f'the nodes), or {where}', spec) from None


def _wants_channels(cls):
    """Whether a user class takes the :class:`Channels`: a ``channels`` parameter of its
    constructor (``'argument'``), a class attribute ``channels`` (``'attribute'``), or
    neither (None: the old signature, ``(n_outputs, n_inputs, dt, **options)``).
    """
    try:
        if 'channels' in inspect.signature(cls).parameters:
            return 'argument'
    except (TypeError, ValueError):       # no signature to read (a builtin, a C type)
        pass
    return 'attribute' if hasattr(cls, 'channels') else None


def _from_class(spec, n_outputs, n_inputs, dt, options, channels=None, folder=None):
    module_name, _, class_name = spec.partition(':')
    if not module_name or not class_name:
        raise InputError("expected 'module:Class'", spec)
    module = _import(module_name, spec, folder)
    cls = getattr(module, class_name, None)
    if cls is None:
        raise InputError(f'module {module_name!r} has no {class_name!r}', spec)
    wants = _wants_channels(cls)
    if wants and channels is None:
        raise InputError('the controller class asks for the channels (names and units), which '
                         'this command does not give it', spec)
    if wants == 'argument':
        if 'channels' in options:
            raise InputError("'channels' is given by the plant, not by the options", spec)
        options = dict(options, channels=channels)
    try:
        ctrl = cls(n_outputs=n_outputs, n_inputs=n_inputs, dt=dt, **options)
    except TypeError as exc:
        raise InputError(f'cannot construct the controller: {exc}', spec) from None
    except InputError as exc:     # the law's own lookup (Channels.output): a channel it lacks
        raise InputError(f'cannot construct the controller: {exc.message}', spec) from None
    except ValueError as exc:     # the law's own check of its options or channels
        raise InputError(f'cannot construct the controller: {exc}', spec) from None
    if wants == 'attribute':
        ctrl.channels = channels              # before the first step
    for method in ('reset', 'step'):
        if not callable(getattr(ctrl, method, None)):
            raise InputError(f'the controller class has no {method}() method', spec)
    return ctrl


def describe_controller(spec):
    """What a run records of its controller (the bag's metadata): ``{'spec', 'type',
    'options', 'file', 'sha256', 'command_limit', 'rate_limit'}``.

    ``spec`` as :func:`load_controller` takes it. For a controller file: its type, its
    ``options`` and loop keys (``command_limit``, ``delay_steps``, ...; matrices left out),
    and the SHA-256 of its bytes; for ``module:Class``: the module's file and its SHA-256
    where the module can be found without importing it. Nothing here raises for a file that
    cannot be read: the field is then None (the run itself reports the error).
    """
    import hashlib
    out = {'spec': spec or 'zero', 'type': None, 'options': {}, 'file': None, 'sha256': None,
           'command_limit': None, 'rate_limit': None}
    if spec in (None, '', 'zero'):
        out['type'] = 'zero'
        return out
    path = spec if os.path.isfile(spec) else None
    if path is None and ':' in spec:
        out['type'] = 'class'
        import importlib.util
        try:
            found = importlib.util.find_spec(spec.partition(':')[0])
            path = found.origin if found is not None and found.has_location else None
        except (ImportError, ValueError):
            path = None
    if path is None:
        return out
    out['file'] = os.path.abspath(path)
    try:
        with open(path, 'rb') as f:
            data = f.read(limits.CONTROLLER_FILE_BYTES + 1)
    except OSError:
        return out
    out['sha256'] = hashlib.sha256(data).hexdigest()
    if out['type'] == 'class':
        return out
    try:
        content = safeyaml.load_file(path, limits.CONTROLLER_FILE_BYTES, InputError,
                                     'controller file')
    except InputError:
        return out
    if isinstance(content, dict):
        out['type'] = content.get('type')
        out['options'] = {k: content[k] for k in ('class', 'options', *LOOP_KEYS)
                          if k in content}
        for key in ('command_limit', 'rate_limit'):
            value = content.get(key)
            out[key] = float(value) if isinstance(value, (int, float)) and not isinstance(
                value, bool) else None
    return out
