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
import os

import numpy as np
import yaml

from .errors import InputError

__all__ = ['ZeroController', 'GainController', 'StateSpaceController', 'load_controller',
           'CONTROLLER_TYPES']

CONTROLLER_TYPES = ('zero', 'gain', 'state_space')


class ZeroController:
    """Commands zero: the open loop."""

    def __init__(self, n_outputs, n_inputs, dt=None):
        self.n_inputs = n_inputs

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

    def reset(self):
        self.xc = np.zeros(self.Ac.shape[0])

    def step(self, t, y):
        u = self.Cc @ self.xc + self.Dc @ y
        self.xc = self.Ac @ self.xc + self.Bc @ y
        return u


def _matrix(data, key, source):
    if key not in data:
        raise InputError(f'missing key {key!r}', source, key)
    try:
        m = np.array(data[key], dtype=float)
    except (TypeError, ValueError):
        raise InputError('must be a matrix of numbers (list of rows)', source, key) from None
    if m.ndim > 2:
        raise InputError('must be a matrix (list of rows)', source, key)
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
    try:
        with open(path, 'rb') as f:
            text = f.read().decode('utf-8')
        data = yaml.safe_load(text)
    except OSError as exc:
        raise InputError(f'cannot read the controller file ({exc.strerror})', path) from None
    except UnicodeDecodeError:
        raise InputError('not a text (UTF-8) YAML file', path) from None
    except yaml.YAMLError as exc:
        raise InputError(f'YAML does not parse: {exc}', path) from None
    if not isinstance(data, dict):
        raise InputError('expected a mapping with a type', path)
    kind = data.get('type')
    allowed = {'zero': {'type'}, 'gain': {'type', 'G'},
               'state_space': {'type', 'Ac', 'Bc', 'Cc', 'Dc'},
               'class': {'type', 'class', 'options'}}
    if kind not in allowed:
        raise InputError(f"must be one of {sorted(allowed)}, got {kind!r}", path, 'type')
    unknown = sorted(set(data) - allowed[kind])
    if unknown:
        raise InputError(f'unknown key(s) {unknown} for type {kind}', path)
    if kind == 'zero':
        return ZeroController(n_outputs, n_inputs, dt)
    if kind == 'gain':
        return GainController(_matrix(data, 'G', path), n_outputs, n_inputs, dt, source=path)
    if kind == 'state_space':
        mats = [_matrix(data, k, path) for k in ('Ac', 'Bc', 'Cc', 'Dc')]
        return StateSpaceController(*mats, n_outputs=n_outputs, n_inputs=n_inputs, dt=dt,
                                    source=path)
    options = data.get('options') or {}
    if not isinstance(options, dict):
        raise InputError('must be a mapping', path, 'options')
    if not isinstance(data.get('class'), str):
        raise InputError("must name the class as 'module:Class'", path, 'class')
    return _from_class(data['class'], n_outputs, n_inputs, dt, options)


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
