"""Model files: the reader that validates a model file into the dataclasses of
:mod:`aeroservo_sim.model.system` (the nonlinear aeroelastic system split into sub-linear
systems, the regions).

:func:`load_model` reads the file; :func:`model_from_dict` validates its sections in order, one
function each, and every error names the file and the field.

A model file (YAML, read with :mod:`aeroservo_sim.inputs.safeyaml`: no anchors or aliases, no
duplicate keys, at most 16 MB) describes, in SI units:

``name``, ``description``
    Free text; the ``name`` (at most 200 characters) may not hold path separators, NUL or
    control characters.
``parameters``
    Named numbers (or expressions of earlier ones) that other entries may use, e.g.
    ``K_beta: 3.9`` and ``delta0: radians(2.12)``. A named parameter can be swept
    (``aeroservo-sim flutter --sweep K_beta=0:5:101``).
``coordinates``
    List of ``{name, unit, description}``: the generalized coordinates xi.
``structure``
    ``M``, ``B``, ``K``: generalized mass, damping and stiffness (n x n). Any matrix here or
    in ``regions`` may instead be a reference into a numpy ``.npz`` file next to the model:
    ``K: {npz: sbw_arrays.npz, array: K_nominal}`` (loaded without pickle, shape-checked,
    part of the content hash).
``aerodynamics``
    ``type: theodorsen`` with ``semichord``, ``elastic_axis`` (a), ``hinge`` (c) and
    ``dofs`` mapping ``plunge``/``pitch``/``flap`` to coordinate names; or ``type: tabulated``
    with ``file`` (.npz, .mat or .yaml holding ``k``, ``Qhh`` and optionally ``Qhg``) and
    ``reference_length``. ``gust: true`` adds the gust column; for Theodorsen,
    ``gust_model: uniform`` (default: the gust over the whole chord at once) or ``sears``
    (the gust convected over the chord from the leading edge: Kussner's lift; plunge and
    pitch only; its fit then holds A1 = A2 = 0 of the gust column unless
    ``rfa.gust_constraints`` says otherwise). ``rfa`` sets ``lag_roots``,
    ``k_max`` and ``n_k`` (Theodorsen only). ``type: none`` for a structure in vacuum.
    Optional (tabulated): ``gust_stations``, the distances [m] aft of the gust's reference
    point (first 0, non-decreasing) of the stations the gust column is split into, the table's
    ``Qhg`` then one column per station (n_k, n, n_stations); each station's inputs are the
    gust at its own delay, exactly (:mod:`aeroservo_sim.model.gust_stations`).
    Optional (tabulated): ``verification``, a table file with ``k_verify``, ``Qhh_verify``
    (and ``Qhg_verify``) on a dense grid, against which the fits are verified at load time
    (:func:`aeroservo_sim.aero.verification.verify_fit`; not part of the content hash: it
    does not change the dynamics); ``fit_report``, the importer's verification (kept as is).
``flight``
    ``density`` [kg/m^3]; ``speed`` [m/s], the airspeed of a run unless one is given (the
    plant node's and ``aeroservo-sim run``'s default); ``speeds`` [m/s], the airspeeds whose
    sub-systems the run-time database builds in advance (the run airspeed is one of them);
    optional ``flutter_scan: [start, stop, count]`` [m/s], the default airspeeds of a flutter
    scan.
``initial``
    The initial condition of a run unless one is given: ``{name: value}`` with names of
    coordinates or their rates (``alpha_dot``) [m, rad, per s]; at rest without it.
``inputs``
    External generalized forces: ``{name, unit, force: {coordinate: coefficient}}``. Every
    coefficient vector (``force``, ``coefficients``, ``rate_coefficients``, ``offset_force``)
    may also be a plain list in coordinate order or an ``{npz, array}`` reference.
``nonlinear_parameters``
    ``{name, unit, coefficients: {coordinate: c}, rate_coefficients: {...}, breakpoints}``:
    V = c . xi + c_rate . xi'. Breakpoints (strictly increasing) split V's axis into cells;
    several parameters make a grid whose cells are the regions.
``scheme``
    ``switch`` (default: one sub-system per cell) or ``interpolate`` (breakpoints are grid
    nodes, one sub-system per node, matrices interpolated linearly between nodes).
``regions``
    One entry per cell (or node) of the grid: ``{name, cell: [i, j, ...]}`` with optional
    overrides ``M``, ``B``, ``K`` and an ``offset_force: {coordinate: value}`` (the affine
    term on the right-hand side, e.g. +-K_beta delta0 for freeplay).
``nominal_region``
    The region that is the linear system without the nonlinearity (flutter sweeps use it).
``outputs``
    ``{name, unit, kind, coefficients, label}`` with kind ``displacement``, ``velocity``,
    ``acceleration`` or ``load`` (``coefficients . (K_r xi - offset_r)``: modal superposition
    of the elastic forces); ``label`` (optional) is what plots and summaries show (``wing tip
    vertical acceleration (grid 63)``), ``name`` the machine id of topics and CSV columns.
    Default: the displacement of every coordinate.
``limits``
    ``{coordinate: bound}``: a run whose coordinate exceeds its bound is ``divergent``.
``trim`` (optional)
    Static loads of a free flying aircraft: ``aero_per_alpha`` (generalized force per unit
    dynamic pressure and radian of rigid angle of attack, N m/Pa per rad), ``gravity_per_g``
    (generalized force of the inertial load at one g of load factor, N m) and ``cases``:
    ``{name, load_factor, alpha [rad], modal}`` with the trimmed coordinates ``modal``.
``gusts`` (optional)
    Named discrete gusts: ``{name, amplitude [m/s], length [m], delay [s], description}``.
``mode_shapes`` (optional; an imported model)
    ``{npz, shapes, grids}``: the structural mode shapes at the grids, ``shapes`` an array
    (6 x number of grids, n) of the ``npz`` file, six rows per grid (T1 T2 T3 R1 R2 R3 in the
    grid's displacement system, grids in the order of the array ``grids``), one column per
    coordinate. A nonlinearity overlay (:mod:`aeroservo_sim.model.overlay`) turns grid
    displacements and springs between them into modal terms with them.

A file with a top-level ``base`` is a nonlinearity overlay, read by
:func:`aeroservo_sim.model.overlay.overlay_model` into an ordinary multi-region model.

Limits (:mod:`aeroservo_sim.inputs.limits`, each with its reason): at most 500 coordinates, 1000
regions, 32 lag roots, 1000 reduced frequencies, 64 ``flight.speeds``, airspeeds up to
1000 m/s, and 256 MB of sub-systems per airspeed; expressions of at most 1000 characters and
100 levels, computed in floats (a result that is not a finite real number is an error).
"""
import hashlib
import json
import math
import os
import unicodedata

import numpy as np

from ..inputs import limits, safeyaml
from ..inputs.errors import ModelError
from ..inputs.fields import FieldReader
from ..inputs.safearrays import dtype_kind_name, mat_arrays, npz_array, open_npz
from .system import (Aerodynamics, Coordinate, InputChannel, Model, NonlinearParameter, Output,
                     Region)

__all__ = ['load_model', 'model_from_dict', 'FORMAT_KEYS']

FORMAT_KEYS = {'name', 'description', 'parameters', 'coordinates', 'structure', 'aerodynamics',
               'flight', 'initial', 'inputs', 'nonlinear_parameters', 'scheme', 'regions',
               'nominal_region', 'outputs', 'limits', 'trim', 'gusts', 'mode_shapes'}
OUTPUT_KINDS = ('displacement', 'velocity', 'acceleration', 'load')


def load_model(path, parameters=None):
    """Read and validate a model file.

    Parameters
    ----------
    path : str
        YAML model file.
    parameters : dict, optional
        Named parameters to override.

    Returns
    -------
    Model

    Raises
    ------
    ModelError
        Naming the file and the field, for anything malformed.
    """
    path = str(path)
    raw = safeyaml.load_file(path, limits.MODEL_FILE_BYTES, ModelError, 'model file')
    if raw is None:
        raise ModelError('the file is empty', path)
    if not isinstance(raw, dict):
        raise ModelError(f'expected a mapping at the top level, got {type(raw).__name__}', path)
    if parameters:
        raw = dict(raw)
        merged = dict(raw.get('parameters') or {})
        merged.update(parameters)
        raw['parameters'] = merged
    return model_from_dict(raw, path, base_dir=os.path.dirname(os.path.abspath(path)))


class _Reader(FieldReader):
    """Field-by-field validation with messages that name the file and field."""

    error = ModelError

    def __init__(self, source, names, base_dir='.'):
        super().__init__(source, names)
        self.base_dir = base_dir
        self.array_bytes = {}       # npz file -> its bytes (content hash)
        self._npz = {}

    def array_ref(self, value, field, shape):
        """An ``{npz: file, array: name}`` reference, loaded and shape-checked."""
        self.mapping(value, field, required=('npz', 'array'), allowed={'npz', 'array'})
        name = self.text(value['npz'], field + '.npz')
        key = self.text(value['array'], field + '.array')
        path = os.path.join(self.base_dir, name)
        if path not in self._npz:
            try:
                blob = safeyaml.read_bytes(path, limits.TABLE_FILE_BYTES, ModelError,
                                           'array file')
                self._npz[path] = open_npz(blob, path, ModelError)
            except ModelError as exc:
                self.fail(field + '.npz', f'{name!r}: {exc.message}')
            self.array_bytes[path] = blob
        z = self._npz[path]
        if key not in z.files:
            self.fail(field + '.array', f'{name!r} has no array {key!r}; it has '
                                        f'{sorted(z.files)}')
        try:
            a = npz_array(z, key, path, ModelError, shape=shape, kinds='fiu')
        except ModelError as exc:
            self.fail(field, f'{exc.message} in {name!r} (real numbers of shape '
                             f'{tuple(shape)})')
        a = np.asarray(a, float)
        if not np.all(np.isfinite(a)):
            self.fail(field, f'array {key!r} in {name!r} contains NaN or Inf')
        return a.copy()

    def vector(self, value, field, length=None):
        if not isinstance(value, (list, tuple)):
            self.fail(field, f'expected a list of numbers, got {type(value).__name__}')
        if length is not None and len(value) != length:
            self.fail(field, f'has {len(value)} entries; expected {length}')
        return np.array([self.number(v, f'{field}[{i}]') for i, v in enumerate(value)])

    def matrix(self, value, field, n):
        if isinstance(value, dict):
            return self.array_ref(value, field, (n, n))
        if not isinstance(value, (list, tuple)):
            self.fail(field, f'expected a {n} x {n} matrix (list of rows), '
                             f'got {type(value).__name__}')
        if len(value) != n:
            self.fail(field, f'has the wrong number of rows; expected {n} instead of '
                             f'{len(value)}')
        rows = []
        for i, row in enumerate(value):
            if not isinstance(row, (list, tuple)) or len(row) != n:
                got = len(row) if isinstance(row, (list, tuple)) else type(row).__name__
                self.fail(f'{field}[{i}]', f'row has {got} entries; expected {n}')
            rows.append([self.number(v, f'{field}[{i}][{j}]') for j, v in enumerate(row)])
        return np.array(rows)

    def by_coordinate(self, value, field, names):
        if isinstance(value, dict) and 'npz' in value:
            return self.array_ref(value, field, (len(names),))
        if isinstance(value, (list, tuple)):
            return self.vector(value, field, len(names))
        self.mapping(value, field)
        out = np.zeros(len(names))
        for key, v in value.items():
            if key not in names:
                self.fail(field, f'unknown coordinate {key!r}; coordinates are {names}')
            out[names.index(key)] = self.number(v, f'{field}.{key}')
        return out


def _content_hash(raw, extra_bytes=b''):
    canon = json.dumps(raw, sort_keys=True, default=str).encode()
    return hashlib.sha256(canon + extra_bytes).hexdigest()[:16]


def model_from_dict(raw, source='<model>', base_dir='.'):
    """Validate a model given as a dict (the parsed YAML). See the module docstring.

    The sections are read in a fixed order (the first problem is the one reported), each by
    its own function; a later section may use what an earlier one gave (the coordinate
    names, the named parameters in expressions).

    Parameters
    ----------
    raw : dict
        The parsed model file.
    source : str
        The file it came from (named in every error).
    base_dir : str
        The folder array and table files are read from.

    Returns
    -------
    Model

    Raises
    ------
    ModelError
        Naming the file and the field, for anything malformed.
    """
    if isinstance(raw, dict) and 'base' in raw:           # a nonlinearity overlay
        from .overlay import overlay_model
        return overlay_model(raw, source, base_dir, model_from_dict)
    r = _Reader(source, {}, base_dir)
    r.mapping(raw, 'top level', required=('coordinates', 'structure'), allowed=FORMAT_KEYS)
    model_name = _model_name(r, raw.get('name', os.path.basename(source)))
    description = _description(r, raw.get('description', ''))
    params = _parameters(r, raw.get('parameters') or {})
    coords = _coordinates(r, raw['coordinates'])
    names = [c.name for c in coords]
    M, B, K = _structure(r, raw['structure'], len(names))
    density, speeds, run_speed, scan = _flight(r, raw.get('flight') or {})
    initial = _initial(r, raw.get('initial') or {}, names)
    aero, aero_bytes = _aerodynamics(r, raw.get('aerodynamics') or {'type': 'none'}, names,
                                     base_dir)
    _verification(r, raw.get('aerodynamics') or {}, aero, names, base_dir)
    inputs = _inputs(r, raw.get('inputs') or [], names)
    scheme = raw.get('scheme', 'switch')
    if scheme not in ('switch', 'interpolate'):
        r.fail('scheme', f"must be 'switch' or 'interpolate', got {scheme!r}")
    nlps = _nonlinear_parameters(r, raw.get('nonlinear_parameters') or [], names, scheme)
    shape, n_cells = _grid(r, nlps, scheme)
    regions = _regions(r, raw.get('regions'), names, shape, n_cells, M, B, K)
    nominal = _nominal_region(r, raw.get('nominal_region', regions[0].name), regions)
    outputs = _outputs(r, raw.get('outputs'), coords)
    bounds = _limits(r, raw.get('limits') or {}, names)
    _check_database_size(r, len(names), aero, inputs, outputs, regions)
    trim = _trim(r, raw.get('trim'), names)
    gusts = _gusts(r, raw.get('gusts'))
    shapes = _mode_shapes(r, raw.get('mode_shapes'), len(names))
    content_hash = _content_hash(raw, aero_bytes + b''.join(
        r.array_bytes[k] for k in sorted(r.array_bytes)))
    return Model(source=source, name=model_name, description=description, parameters=params,
                 coordinates=coords, aero=aero, density=density, speeds=speeds, inputs=inputs,
                 nonlinear_parameters=nlps, scheme=scheme, regions=regions,
                 nominal_region=nominal, outputs=outputs, limits=bounds, trim=trim,
                 flutter_scan=scan, gusts=gusts, speed=run_speed, initial=initial,
                 content_hash=content_hash, raw=raw, base_dir=base_dir,
                 reader=model_from_dict, mode_shapes=shapes)


def _mode_shapes(r, value, n):
    """``mode_shapes``: ``{npz, shapes, grids}``, the (6 n_grids, n) shapes at the grids and
    the grid ids (unique whole numbers), or None without the section.
    """
    if value is None:
        return None
    from .system import ModeShapes
    r.mapping(value, 'mode_shapes', required=('npz', 'shapes', 'grids'),
              allowed={'npz', 'shapes', 'grids'})
    ids = r.array_ref({'npz': value['npz'], 'array': value['grids']}, 'mode_shapes.grids',
                      None)
    if ids.ndim != 1 or ids.size == 0 or np.any(ids != np.round(ids)) \
            or np.unique(ids).size != ids.size:
        r.fail('mode_shapes.grids', 'expected a vector of unique grid ids (whole numbers)')
    phi = r.array_ref({'npz': value['npz'], 'array': value['shapes']}, 'mode_shapes.shapes',
                      (6 * ids.size, n))
    return ModeShapes([int(g) for g in ids], phi)


def _model_name(r, value):
    """The model ``name``: text without path separators or control characters."""
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        r.fail('name', f'expected text, got {type(value).__name__}')
    name = str(value)
    if not name.strip():
        r.fail('name', 'expected a non-empty string')
    if len(name) > limits.NAME_CHARS:
        r.fail('name', f'has {len(name)} characters; at most {limits.NAME_CHARS}')
    bad = sorted({c for c in name if c in '/\\' or unicodedata.category(c) == 'Cc'})
    if bad:
        r.fail('name', f'may not contain path separators or control characters, got '
                       f'{"".join(bad)!r}')
    return name


def _description(r, value):
    """The free-text ``description`` (a number is shown as its text; a list is refused)."""
    if isinstance(value, (dict, list)):
        r.fail('description', f'expected text, got a {type(value).__name__}')
    return str(value)


def _parameters(r, praw):
    """The named ``parameters``, in order: each may use the earlier ones (``r.names``)."""
    params = {}
    r.mapping(praw, 'parameters')
    for key, value in praw.items():
        if not isinstance(key, str) or not key.isidentifier():
            r.fail('parameters', f'parameter name {key!r} is not an identifier')
        params[key] = r.number(value, f'parameters.{key}')
        r.names = params
    return params


def _coordinates(r, craw):
    """The ``coordinates``: a non-empty list of ``{name, unit, description}``, names unique."""
    if not isinstance(craw, list) or not craw:
        r.fail('coordinates', 'expected a non-empty list of {name, unit}')
    if len(craw) > limits.COORDINATES:
        r.fail('coordinates', f'has {len(craw)} coordinates; at most {limits.COORDINATES} are '
                              'allowed')
    coords = []
    for i, c in enumerate(craw):
        r.mapping(c, f'coordinates[{i}]', required=('name',), allowed={'name', 'unit',
                                                                         'description'})
        name = r.text(c['name'], f'coordinates[{i}].name')
        if name in [x.name for x in coords]:
            r.fail(f'coordinates[{i}].name', f'duplicate coordinate {name!r}')
        coords.append(Coordinate(name, str(c.get('unit', '')), str(c.get('description', ''))))
    return coords


#: Relative tolerance of a stiffness matrix's symmetry: ``max |K - K^T|`` at most this times
#: ``max |K|``. A structural stiffness is symmetric (Maxwell-Betti reciprocity); the
#: importer's ``Phi^T K Phi`` is symmetric to 1e-15, a matrix typed with four significant
#: digits to 1e-4 of its largest entry. A non-symmetric K is refused rather than
#: symmetrized: a transposed or mistyped entry changes the physics, and averaging it with its
#: mirror would hide the mistake (python-control and scipy refuse a bad matrix too).
SYMMETRY_RTOL = 1e-3


def _check_symmetric(r, A, field, what):
    """Refuse a matrix that is not symmetric within :data:`SYMMETRY_RTOL`, naming the worst
    entry.
    """
    scale = float(np.max(np.abs(A))) if A.size else 0.0
    diff = np.abs(A - A.T)
    worst = float(np.max(diff)) if A.size else 0.0
    if worst > SYMMETRY_RTOL * scale:
        i, j = np.unravel_index(int(np.argmax(diff)), A.shape)
        r.fail(field, f'{what} must be symmetric: [{i}][{j}] = {A[i, j]:.6g} but [{j}][{i}] = '
                      f'{A[j, i]:.6g} (asymmetry {worst / scale:.3g} of the largest entry; at '
                      f'most {SYMMETRY_RTOL:g})')


def _structure(r, sraw, n):
    """``structure``: M (symmetric positive definite), B (zero if absent) and K, n x n each."""
    s = r.mapping(sraw, 'structure', required=('M', 'K'), allowed={'M', 'B', 'K'})
    M = r.matrix(s['M'], 'structure.M', n)
    K = r.matrix(s['K'], 'structure.K', n)
    B = r.matrix(s['B'], 'structure.B', n) if 'B' in s else np.zeros((n, n))
    if not np.allclose(M, M.T, rtol=1e-9, atol=0):
        r.fail('structure.M', 'mass matrix must be symmetric')
    if np.any(np.linalg.eigvalsh(0.5 * (M + M.T)) <= 0):
        r.fail('structure.M', 'mass matrix must be positive definite')
    _check_symmetric(r, K, 'structure.K', 'stiffness matrix')
    return M, B, K


def _flight(r, fraw):
    """``flight``: ``(density, speeds, speed, flutter_scan)``; the run airspeed ``speed`` is
    added to ``speeds`` (the airspeeds built in advance) when it is not one of them.
    """
    f = r.mapping(fraw, 'flight', allowed={'density', 'speed', 'speeds', 'flutter_scan'})
    scan = None
    if 'flutter_scan' in f:
        sv = r.vector(f['flutter_scan'], 'flight.flutter_scan', 3)
        if not (0 < sv[0] < sv[1] <= limits.MAX_SPEED and 2 <= sv[2] <= limits.FLUTTER_SCAN_POINTS
                and sv[2] == int(sv[2])):
            r.fail('flight.flutter_scan', f'expected [start > 0, stop > start (at most '
                                          f'{limits.MAX_SPEED:g} m/s), count >= 2 (at most '
                                          f'{limits.FLUTTER_SCAN_POINTS})], got {sv.tolist()}')
        scan = np.linspace(sv[0], sv[1], int(sv[2]))
    density = r.number(f.get('density', 1.225), 'flight.density', positive=True)
    if isinstance(f.get('speeds'), list) and len(f['speeds']) > limits.SPEEDS:
        r.fail('flight.speeds', f'lists {len(f["speeds"])} airspeeds; at most {limits.SPEEDS} '
                                '(the airspeeds the run-time database holds in memory)')
    speeds = list(r.vector(f['speeds'], 'flight.speeds')) if 'speeds' in f else []
    for i, u in enumerate(speeds):
        if not 0 < u <= limits.MAX_SPEED:
            r.fail(f'flight.speeds[{i}]', f'airspeed must be > 0 and <= {limits.MAX_SPEED:g} '
                                          f'm/s, got {u}')
    run_speed = None
    if 'speed' in f:
        run_speed = r.number(f['speed'], 'flight.speed', positive=True)
        if run_speed > limits.MAX_SPEED:
            r.fail('flight.speed', f'airspeed must be <= {limits.MAX_SPEED:g} m/s, got '
                                   f'{run_speed}')
        if not any(abs(u - run_speed) <= 1e-9 * run_speed for u in speeds):
            speeds.append(run_speed)
    return density, speeds, run_speed, scan


def _initial(r, iraw, names):
    """``initial``: ``{name: value}`` of coordinates and their rates (``alpha_dot``)."""
    rates = names + [f'{q}_dot' for q in names]
    initial = {}
    for key, value in r.mapping(iraw, 'initial').items():
        if key not in rates:
            r.fail(f'initial.{key}', f'unknown coordinate or rate; use one of {rates}')
        initial[key] = r.number(value, f'initial.{key}')
    return initial


def _inputs(r, iraw, names):
    """``inputs``: external generalized forces ``{name, unit, force}``."""
    if not isinstance(iraw, list):
        r.fail('inputs', f'expected a list of {{name, unit, force}}, got {type(iraw).__name__}')
    inputs = []
    for i, inp in enumerate(iraw):
        field_ = f'inputs[{i}]'
        r.mapping(inp, field_, required=('name', 'force'), allowed={'name', 'unit', 'force'})
        inputs.append(InputChannel(r.text(inp['name'], field_ + '.name'), str(inp.get('unit', '')),
                                   r.by_coordinate(inp['force'], field_ + '.force', names)))
    return inputs


def _nonlinear_parameters(r, nraw, names, scheme):
    """``nonlinear_parameters``: V = c . xi + c_rate . xi' with strictly increasing
    breakpoints (at least two for ``scheme: interpolate``).
    """
    if not isinstance(nraw, list):
        r.fail('nonlinear_parameters', 'expected a list')
    nlps = []
    for i, p in enumerate(nraw):
        field_ = f'nonlinear_parameters[{i}]'
        r.mapping(p, field_, required=('name', 'breakpoints'),
                  allowed={'name', 'unit', 'coefficients', 'rate_coefficients', 'breakpoints'})
        coef = r.by_coordinate(p.get('coefficients') or {}, field_ + '.coefficients', names)
        rate = r.by_coordinate(p.get('rate_coefficients') or {}, field_ + '.rate_coefficients',
                               names)
        if not np.any(coef) and not np.any(rate):
            r.fail(field_ + '.coefficients', 'the parameter must depend on the state')
        if isinstance(p['breakpoints'], list) and len(p['breakpoints']) > limits.REGIONS:
            r.fail(field_ + '.breakpoints', f'has {len(p["breakpoints"])} breakpoints; the grid '
                                            f'may have at most {limits.REGIONS} cells')
        bps = r.vector(p['breakpoints'], field_ + '.breakpoints')
        if bps.size == 0 or (scheme == 'interpolate' and bps.size < 2):
            r.fail(field_ + '.breakpoints', 'needs at least one breakpoint '
                                            '(two nodes for scheme: interpolate)')
        if np.any(np.diff(bps) <= 0):
            r.fail(field_ + '.breakpoints', f'must be strictly increasing, got {bps.tolist()}')
        nlps.append(NonlinearParameter(r.text(p['name'], field_ + '.name'),
                                       str(p.get('unit', '')), coef, rate, bps))
    return nlps


def _grid(r, nlps, scheme):
    """The grid of the nonlinear parameters: its shape (cells or nodes along each) and size."""
    extra = 1 if scheme == 'switch' else 0
    shape = tuple(p.breakpoints.size + extra for p in nlps)
    n_cells = math.prod(shape)
    if n_cells > limits.REGIONS:
        r.fail('nonlinear_parameters', f'the grid {list(shape)} has {n_cells} cells; at most '
                                       f'{limits.REGIONS} sub-linear systems are allowed')
    return shape, n_cells


def _nominal_region(r, nominal, regions):
    """The index of ``nominal_region`` (default: the first region)."""
    region_names = [x.name for x in regions]
    if nominal not in region_names:
        r.fail('nominal_region', f'unknown region {nominal!r}; regions are {region_names}')
    return region_names.index(nominal)


def _limits(r, lraw, names):
    """``limits``: a positive divergence bound per named coordinate (inf for the others)."""
    bounds = np.full(len(names), np.inf)
    for key, v in (r.mapping(lraw, 'limits')).items():
        if key not in names:
            r.fail('limits', f'unknown coordinate {key!r}; coordinates are {names}')
        bounds[names.index(key)] = r.number(v, f'limits.{key}', positive=True)
    return bounds


def _check_database_size(r, n, aero, inputs, outputs, regions):
    """Refuse a model whose run-time database of one airspeed would not fit in memory."""
    states = 2 * n + aero.n_lag_states
    n_in = len(inputs) + 3 * aero.n_gust_columns
    per_region = 2 * states * (states + n_in + 1) + len(outputs) * (states + n_in + 1)
    nbytes = 8 * len(regions) * per_region
    if nbytes > limits.DATABASE_BYTES_PER_SPEED:
        r.fail('regions', f'the run-time database would need {nbytes / limits.MIB:.0f} MB per '
                          f'airspeed ({len(regions)} regions of {states} states); at most '
                          f'{limits.DATABASE_BYTES_PER_SPEED // limits.MIB} MB: use fewer '
                          'coordinates, lag roots or regions')


def _trim(r, traw, names):
    """The optional ``trim`` section (static loads of a free aircraft; see the docstring)."""
    if traw is None:
        return None
    r.mapping(traw, 'trim', allowed={'aero_per_alpha', 'gravity_per_g', 'cases'})
    out = {'aero_per_alpha': None, 'gravity_per_g': None, 'cases': []}
    for key in ('aero_per_alpha', 'gravity_per_g'):
        if key in traw:
            out[key] = r.by_coordinate(traw[key], f'trim.{key}', names)
    seen = set()
    for i, c in enumerate(traw.get('cases') or []):
        f = f'trim.cases[{i}]'
        r.mapping(c, f, required=('name', 'load_factor'),
                  allowed={'name', 'load_factor', 'alpha', 'modal', 'description'})
        name = r.text(c['name'], f + '.name')
        if name in seen:
            r.fail(f + '.name', f'duplicate trim case {name!r}')
        seen.add(name)
        out['cases'].append({
            'name': name, 'load_factor': r.number(c['load_factor'], f + '.load_factor'),
            'alpha': r.number(c['alpha'], f + '.alpha') if 'alpha' in c else None,
            'modal': r.by_coordinate(c['modal'], f + '.modal', names) if 'modal' in c else None,
            'description': str(c.get('description', ''))})
    return out


def _gusts(r, graw):
    """The optional ``gusts`` section: named 1-cosine gusts."""
    if graw is None:
        return None
    if not isinstance(graw, list):
        r.fail('gusts', 'expected a list of {name, amplitude, length, delay}')
    out = []
    for i, g in enumerate(graw):
        f = f'gusts[{i}]'
        r.mapping(g, f, required=('name', 'amplitude', 'length'),
                  allowed={'name', 'amplitude', 'length', 'delay', 'description'})
        out.append({'name': r.text(g['name'], f + '.name'),
                    'amplitude': r.number(g['amplitude'], f + '.amplitude'),
                    'length': r.number(g['length'], f + '.length', positive=True),
                    'delay': r.number(g.get('delay', 0.0), f + '.delay', nonnegative=True),
                    'description': str(g.get('description', ''))})
    return out


def _regions(r, rraw, names, shape, n_cells, M, B, K):
    n = len(names)
    if rraw is None:
        if n_cells != 1:
            r.fail('regions', f'the grid of nonlinear parameters has {n_cells} cells; '
                              'list one region for each')
        return [Region('linear', (), M, B, K, np.zeros(n))]
    if not isinstance(rraw, list):
        r.fail('regions', 'expected a list of regions')
    regions, seen = [None] * n_cells, {}
    for i, reg in enumerate(rraw):
        field_ = f'regions[{i}]'
        r.mapping(reg, field_, required=('name',),
                  allowed={'name', 'cell', 'M', 'B', 'K', 'offset_force'})
        cell = reg.get('cell', [])
        if not isinstance(cell, list) or len(cell) != len(shape) or not all(
                isinstance(c, int) and not isinstance(c, bool) and 0 <= c < s
                for c, s in zip(cell, shape)):
            r.fail(field_ + '.cell', f'expected {len(shape)} cell indices within grid shape '
                                     f'{list(shape)}, got {cell!r}')
        flat = int(np.ravel_multi_index(tuple(cell), shape)) if shape else 0
        if flat in seen:
            r.fail(field_ + '.cell', f'cell {cell} is already region {seen[flat]!r}')
        name = r.text(reg['name'], field_ + '.name')
        seen[flat] = name
        if 'K' in reg:
            region_K = r.matrix(reg['K'], field_ + '.K', n)
            _check_symmetric(r, region_K, field_ + '.K', 'stiffness matrix')
        regions[flat] = Region(
            name, tuple(cell),
            r.matrix(reg['M'], field_ + '.M', n) if 'M' in reg else M,
            r.matrix(reg['B'], field_ + '.B', n) if 'B' in reg else B,
            region_K if 'K' in reg else K,
            r.by_coordinate(reg.get('offset_force') or {}, field_ + '.offset_force', names))
    missing = [list(np.unravel_index(i, shape)) for i, x in enumerate(regions) if x is None]
    if missing:
        r.fail('regions', f'no region for cell(s) {missing} of the grid {list(shape)}')
    if len({x.name for x in regions}) != len(regions):
        r.fail('regions', 'region names must be unique')
    return regions


def _outputs(r, oraw, coords):
    names = [c.name for c in coords]
    if oraw is None:
        return [Output(c.name, c.unit, 'displacement', np.eye(len(names))[i])
                for i, c in enumerate(coords)]
    if not isinstance(oraw, list) or not oraw:
        r.fail('outputs', 'expected a non-empty list of outputs')
    outs = []
    for i, o in enumerate(oraw):
        field_ = f'outputs[{i}]'
        r.mapping(o, field_, required=('name', 'coefficients'),
                  allowed={'name', 'unit', 'kind', 'coefficients', 'label'})
        kind = o.get('kind', 'displacement')
        if kind not in OUTPUT_KINDS:
            r.fail(field_ + '.kind', f'must be one of {list(OUTPUT_KINDS)}, got {kind!r}')
        outs.append(Output(r.text(o['name'], field_ + '.name'), str(o.get('unit', '')), kind,
                           r.by_coordinate(o['coefficients'], field_ + '.coefficients', names),
                           r.text(o['label'], field_ + '.label') if 'label' in o else ''))
    if len({o.name for o in outs}) != len(outs):
        r.fail('outputs', 'output names must be unique')
    return outs


def _aerodynamics(r, a, names, base_dir):
    """``aerodynamics``: the force table (Theodorsen's or a file's) and its Roger fit.

    Returns
    -------
    aero : Aerodynamics
    table_bytes : bytes
        The table file's content (part of the content hash; empty without a file).
    """
    from ..aero.fits import fit_forces
    from ..aero.rfa import default_lag_roots
    r.mapping(a, 'aerodynamics', allowed={'type', 'semichord', 'elastic_axis', 'hinge', 'dofs',
                                          'gust', 'gust_model', 'rfa', 'file',
                                          'reference_length', 'verification', 'fit_report',
                                          'gust_stations'})
    kind = a.get('type', 'none')
    if kind == 'none':
        return Aerodynamics('none', 1.0), b''
    gust = bool(a.get('gust', False))
    rfa_cfg = r.mapping(a.get('rfa') or {}, 'aerodynamics.rfa',
                        allowed={'lag_roots', 'k_max', 'n_k', 'method', 'constraints',
                                 'gust_constraints', 'gust_lag_roots', 'iterations'})
    extra = b''
    if 'gust_model' in a and kind != 'theodorsen':
        r.fail('aerodynamics.gust_model', 'needs type: theodorsen (a table brings its own gust '
                                          'column)')
    stations = _gust_stations(r, a, kind)
    if kind == 'theodorsen':
        k, Q, Qg, ref, k_max = _theodorsen_table(r, a, rfa_cfg, names)
    elif kind == 'tabulated':
        k, Q, Qg, ref, k_max, extra = _tabulated_table(r, a, names, base_dir,
                                                       1 if stations is None else stations.size)
    else:
        r.fail('aerodynamics.type', f"must be 'theodorsen', 'tabulated' or 'none', got {kind!r}")
    if 'lag_roots' in rfa_cfg:
        roots = rfa_cfg['lag_roots']
        if isinstance(roots, list) and len(roots) > limits.LAG_ROOTS:
            r.fail('aerodynamics.rfa.lag_roots', f'has {len(roots)} lag roots; at most '
                                                 f'{limits.LAG_ROOTS}')
        roots = r.vector(roots, 'aerodynamics.rfa.lag_roots')
    else:
        roots = default_lag_roots(k_max)
    if gust and Qg is None:
        r.fail('aerodynamics.gust', 'gust: true needs a gust column Qhg in the table')
    method, constraints, gust_constraints, iterations = _rfa_choice(r, rfa_cfg)
    if a.get('gust_model') == 'sears' and gust_constraints is None:
        # Sears' function is bounded and vanishes as k grows (Kussner's psi(0) = 0): no
        # p or p^2 term, which would make a sharp-edged gust an impulse
        from ..aero.rfa import Constraints
        gust_constraints = Constraints(da0=1, da1=-1, da2=-1)
    gust_roots = None
    if 'gust_lag_roots' in rfa_cfg:
        gust_roots = rfa_cfg['gust_lag_roots']
        if isinstance(gust_roots, list) and len(gust_roots) > limits.LAG_ROOTS:
            r.fail('aerodynamics.rfa.gust_lag_roots', f'has {len(gust_roots)} lag roots; at most '
                                                      f'{limits.LAG_ROOTS}')
        gust_roots = r.vector(gust_roots, 'aerodynamics.rfa.gust_lag_roots')
    try:
        rfa, rfa_g = fit_forces(k, Q, Qg if gust else None, roots, method, constraints,
                                iterations, gust_constraints, gust_roots)
    except ValueError as exc:
        r.fail('aerodynamics.rfa', str(exc))
    settings = {'lag_roots': list(map(float, roots)), 'k_max': float(k_max), 'method': method}
    if 'gust_model' in a:
        settings['gust_model'] = a['gust_model']
    if constraints is not None:
        settings['constraints'] = constraints.as_dict()
    if gust_constraints is not None:
        settings['gust_constraints'] = gust_constraints.as_dict()
    if gust_roots is not None:
        settings['gust_lag_roots'] = list(map(float, gust_roots))
    aero = Aerodynamics(kind, ref, rfa, rfa_g, k, Q, Qg, settings, method)
    aero.gust_stations = stations if gust else None
    return aero, extra


def _gust_stations(r, a, kind):
    """``aerodynamics.gust_stations``: the distances [m] aft of the gust's reference point of
    the stations the table's gust columns belong to (first 0, non-decreasing), or None.
    """
    if 'gust_stations' not in a:
        return None
    field_ = 'aerodynamics.gust_stations'
    if kind != 'tabulated':
        r.fail(field_, 'needs type: tabulated (a table with one gust column per station)')
    if not a.get('gust', False):
        r.fail(field_, 'needs gust: true')
    raw = a['gust_stations']
    if isinstance(raw, list) and len(raw) > limits.GUST_STATIONS:
        r.fail(field_, f'has {len(raw)} stations; at most {limits.GUST_STATIONS}')
    x = r.vector(raw, field_)
    if x.size == 0 or x[0] != 0.0 or np.any(np.diff(x) < 0):
        r.fail(field_, 'must start at 0 (the reference point) and not decrease, got '
                       f'{x.tolist()}')
    return x


def _rfa_choice(r, cfg):
    """``rfa.method`` (default ``roger``), ``rfa.constraints`` (``{da0, da1, da2}``, as
    ZAERO's APCONST: -1 zero, 0 free, m > 0 exact at the m-th k), ``rfa.gust_constraints``
    (the gust column's, where they differ) and ``rfa.iterations`` (the minimum-state
    method's D-E / E-D iterations, default 100).
    """
    from ..aero.fits import RFA_METHODS
    from ..aero.rfa import Constraints
    method = cfg.get('method', 'roger')
    if method not in RFA_METHODS:
        r.fail('aerodynamics.rfa.method', f'must be one of {list(RFA_METHODS)}, got {method!r}')
    constraints = _constraints(r, cfg, 'constraints', Constraints)
    gust_constraints = _constraints(r, cfg, 'gust_constraints', Constraints)
    iterations = r.number(cfg.get('iterations', 100), 'aerodynamics.rfa.iterations',
                          positive=True)
    if iterations != int(iterations) or iterations > limits.RFA_ITERATIONS:
        r.fail('aerodynamics.rfa.iterations', f'must be a whole number from 1 to '
                                              f'{limits.RFA_ITERATIONS}, got {iterations:g}')
    return method, constraints, gust_constraints, int(iterations)


def _constraints(r, cfg, key, Constraints):
    """``rfa.constraints`` or ``rfa.gust_constraints``: ``{da0, da1, da2}`` or None."""
    if key not in cfg:
        return None
    c = r.mapping(cfg[key], f'aerodynamics.rfa.{key}', allowed={'da0', 'da1', 'da2'})
    vals = {}
    for name, v in c.items():
        v = r.number(v, f'aerodynamics.rfa.{key}.{name}')
        if v != int(v) or not -1 <= v <= limits.REDUCED_FREQUENCIES:
            r.fail(f'aerodynamics.rfa.{key}.{name}', 'must be -1 (zero), 0 (free) or the index '
                                                   f'of a k, got {v:g}')
        vals[name] = int(v)
    return Constraints(**vals)


def _verification(r, a, aero, names, base_dir):
    """``aerodynamics.verification`` and ``fit_report``: the dense table (``k_verify``,
    ``Qhh_verify``, ``Qhg_verify``) on ``aero`` and the fits this model built verified
    against it (the warnings reflect the model as loaded); the stored report kept as
    metadata.
    """
    from ..aero.verification import verify_fit
    if 'fit_report' in a:
        aero.fit_report = dict(r.mapping(a['fit_report'], 'aerodynamics.fit_report'))
    if 'verification' not in a:
        return
    if aero.kind != 'tabulated':
        r.fail('aerodynamics.verification', 'needs type: tabulated')
    path = os.path.join(base_dir, r.text(a['verification'], 'aerodynamics.verification'))
    try:
        k, Q, Qg, _ = _read_gaf_table(path, len(names),
                                      ('k_verify', 'Qhh_verify', 'Qhg_verify'),
                                      max(aero.n_gust_columns, 1))
    except ModelError as exc:
        r.fail('aerodynamics.verification', str(exc))
    aero.verify_k, aero.verify_Q, aero.verify_Qg = k, Q, Qg
    try:
        aero.verification['Qhh'] = verify_fit(aero.rfa, k, Q, name='Q_hh')
        if aero.rfa_gust is not None and Qg is not None:
            aero.verification['Qhg'] = verify_fit(aero.rfa_gust, k, Qg, name='Q_hG (gust)')
    except ValueError as exc:
        r.fail('aerodynamics.verification', str(exc))


def _theodorsen_table(r, a, rfa_cfg, names):
    """``type: theodorsen``: the airfoil's forces at ``rfa.n_k`` reduced frequencies from 0 to
    ``rfa.k_max``, embedded in the model's coordinates (zeros where a coordinate has none).

    Returns ``(k, Q, Qg, reference_length, k_max)``.

    References
    ----------
    T. Theodorsen, "General theory of aerodynamic instability and the mechanism of flutter",
    NACA Report 496, 1935.
    """
    from ..aero.theodorsen import GUST_MODELS, AirfoilGeometry, airfoil_gaf
    r.mapping(a, 'aerodynamics', required=('semichord', 'elastic_axis', 'dofs'))
    b = r.number(a['semichord'], 'aerodynamics.semichord', positive=True)
    ea = r.number(a['elastic_axis'], 'aerodynamics.elastic_axis')
    hinge = r.number(a['hinge'], 'aerodynamics.hinge') if 'hinge' in a else None
    try:
        geom = AirfoilGeometry(b, ea, hinge)
    except ValueError as exc:
        r.fail('aerodynamics', str(exc))
    dofs = r.mapping(a['dofs'], 'aerodynamics.dofs', allowed={'plunge', 'pitch', 'flap'})
    which = {'plunge': 'h', 'pitch': 'alpha', 'flap': 'beta'}
    theo = []
    for coord in names:
        hits = [which[k] for k, v in dofs.items() if v == coord]
        theo.append(hits[0] if hits else None)
    for key, v in dofs.items():
        if v not in names:
            r.fail(f'aerodynamics.dofs.{key}', f'unknown coordinate {v!r}; coordinates '
                                               f'are {names}')
    if 'flap' in dofs and hinge is None:
        r.fail('aerodynamics.hinge', 'a flap needs the hinge position c')
    k_max = r.number(rfa_cfg.get('k_max', 3.0), 'aerodynamics.rfa.k_max', positive=True)
    n_k = r.number(rfa_cfg.get('n_k', 61), 'aerodynamics.rfa.n_k', positive=True)
    if not 2 <= n_k <= limits.REDUCED_FREQUENCIES or n_k != int(n_k):
        r.fail('aerodynamics.rfa.n_k', f'must be a whole number from 2 to '
                                       f'{limits.REDUCED_FREQUENCIES}, got {n_k:g}')
    n_k = int(n_k)
    if 16 * n_k * len(names) ** 2 > limits.ARRAY_BYTES:
        r.fail('aerodynamics.rfa.n_k', f'{n_k} reduced frequencies of a {len(names)}-'
                                       'coordinate force table need more than '
                                       f'{limits.ARRAY_BYTES // limits.MIB} MB')
    k = np.linspace(0.0, k_max, n_k)
    present = [t for t in theo if t is not None]
    gust_model = a.get('gust_model', 'uniform')
    if gust_model not in GUST_MODELS:
        r.fail('aerodynamics.gust_model', f'must be one of {list(GUST_MODELS)}, got '
                                          f'{gust_model!r}')
    if gust_model == 'sears' and 'flap' in dofs:
        r.fail('aerodynamics.gust_model', "'sears' gives plunge and pitch forces only (the "
                                          "flap hinge moment of a penetrating gust is not "
                                          "modelled); use 'uniform' with a flap")
    Qs, Qgs = airfoil_gaf(k, geom, present, gust_model)
    # embed in the model's coordinates (coordinates without aerodynamics get zeros)
    pos = [i for i, t in enumerate(theo) if t is not None]
    Q = np.zeros((k.size, len(names), len(names)), complex)
    Q[np.ix_(range(k.size), pos, pos)] = Qs
    Qg = np.zeros((k.size, len(names), 1), complex)
    Qg[:, pos, :] = Qgs
    return k, Q, Qg, b, k_max


def _tabulated_table(r, a, names, base_dir, gust_columns=1):
    """``type: tabulated``: the forces of a table file (:func:`_read_gaf_table`).

    Returns ``(k, Q, Qg, reference_length, k_max, file_bytes)``; ``Qg`` None without a gust
    column.
    """
    r.mapping(a, 'aerodynamics', required=('file', 'reference_length'))
    ref = r.number(a['reference_length'], 'aerodynamics.reference_length', positive=True)
    path = os.path.join(base_dir, r.text(a['file'], 'aerodynamics.file'))
    try:
        k, Q, Qg, extra = _read_gaf_table(path, len(names), gust_columns=gust_columns)
    except ModelError as exc:     # name the model file and field, then the table's problem
        r.fail('aerodynamics.file', str(exc))
    return k, Q, Qg, ref, float(k[-1]), extra


def _read_gaf_table(path, n, names=('k', 'Qhh', 'Qhg'), gust_columns=1):
    """Read a tabulated GAF file: .npz / .mat (keys k, Qhh, Qhg) or .yaml (real/imag lists);
    ``names`` other keys for the three (the verification table's ``k_verify`` ...).

    Every array is checked before it is used: numbers (not text, records or a MATLAB cell
    array), finite, ``k`` a non-empty vector of at most ``REDUCED_FREQUENCIES`` values,
    ``Qhh`` exactly (n_k, n, n) and ``Qhg`` exactly (n_k, n, gust_columns) (one column, or one
    per gust station); only a .mat file may hold
    ``k`` as a 1 x n_k or n_k x 1 matrix and ``Qhg`` as (n_k, n) (MATLAB has no 1-D arrays and
    drops trailing singleton dimensions).
    """
    ext = os.path.splitext(path)[1].lower()
    if ext not in ('.npz', '.mat', '.yaml', '.yml'):
        raise ModelError(f'unknown table format {ext!r}; use .npz, .mat or .yaml', path)
    blob = safeyaml.read_bytes(path, limits.TABLE_FILE_BYTES, ModelError, 'aerodynamic table')
    keys = ('k', 'Qhh', 'Qhg')
    label = dict(zip(keys, names))                # our name -> the file's
    if ext == '.npz':
        z = open_npz(blob, path, ModelError)
        with z:
            data = {key: npz_array(z, label[key], path, ModelError, kinds='fiuc')
                    for key in keys if label[key] in z.files}
    elif ext == '.mat':
        found = mat_arrays(blob, tuple(names), path, ModelError)
        data = {key: found[label[key]] for key in keys if label[key] in found}
    elif tuple(names) != keys:
        raise ModelError(f'a table of {", ".join(names)} must be .npz or .mat', path)
    else:
        data = _yaml_table(blob, path)
    for key in ('k', 'Qhh'):
        if key not in data:
            raise ModelError(f'missing array {label[key]!r}', path, label[key])
    for key, arr in data.items():
        arr = np.asarray(arr)
        if arr.dtype.kind not in ('fiu' if key == 'k' else 'fiuc'):
            raise ModelError(f'holds {dtype_kind_name(arr.dtype)}; expected '
                             f'{"real" if key == "k" else "real or complex"} numbers', path,
                             label[key])
        data[key] = arr
    k = data['k']
    matlab = ext == '.mat'              # MATLAB has no 1-D arrays: a row or a column vector
    if k.ndim != 1 and not (matlab and k.ndim == 2 and 1 in k.shape):
        raise ModelError(f'must be a vector of reduced frequencies (shape (n_k,)'
                         f'{", or 1 x n_k or n_k x 1 in a .mat file" if matlab else ""}), got '
                         f'shape {k.shape}', path, label['k'])
    k = k.astype(float).ravel()
    if k.size == 0:
        raise ModelError('is empty: the table needs reduced frequencies', path, label['k'])
    if k.size > limits.REDUCED_FREQUENCIES:
        raise ModelError(f'has {k.size} reduced frequencies; at most '
                         f'{limits.REDUCED_FREQUENCIES}', path, label['k'])
    Q = _table_shape(data['Qhh'], (k.size, n, n), path, label['Qhh'], matlab)
    Qg = (_table_shape(data['Qhg'], (k.size, n, gust_columns), path, label['Qhg'], matlab)
          if 'Qhg' in data else None)
    for key, arr in (('k', k), ('Qhh', Q), ('Qhg', Qg)):
        if arr is not None and not np.all(np.isfinite(arr)):
            raise ModelError('contains NaN or Inf', path, label[key])
    return k, Q, Qg, blob


def _table_shape(arr, shape, path, key, matlab=False):
    """``arr`` as a complex array of exactly ``shape``; in a .mat file (``matlab``) MATLAB's
    dropped trailing singleton dimensions (a (n_k, n, 1) array reads as (n_k, n)) are
    restored, nothing is cut off. An .npz or .yaml table has the exact shape.
    """
    def trimmed(s):
        s = tuple(s)
        while matlab and len(s) > 2 and s[-1] == 1:
            s = s[:-1]
        return s
    if arr.shape != shape and trimmed(arr.shape) != trimmed(shape):
        raise ModelError(f'has shape {arr.shape} but should be {shape}', path, key)
    return arr.astype(complex).reshape(shape)


def _yaml_table(blob, path):
    """The arrays of a .yaml table: ``k: [...]``, ``Qhh: {real: [...], imag: [...]}``."""
    try:
        text = blob.decode('utf-8')
    except UnicodeDecodeError:
        raise ModelError('not a text (UTF-8) YAML file', path) from None
    y = safeyaml.load(text, path, ModelError)
    if not isinstance(y, dict):
        raise ModelError('expected a mapping with k, Qhh', path)
    data = {}
    if 'k' in y:
        data['k'] = _numbers(y['k'], path, 'k')
    for key in ('Qhh', 'Qhg'):
        if key in y:
            part = y[key]
            if not isinstance(part, dict) or set(part) != {'real', 'imag'}:
                raise ModelError('expected a mapping {real: [...], imag: [...]}', path, key)
            real = _numbers(part['real'], path, f'{key}.real')
            imag = _numbers(part['imag'], path, f'{key}.imag')
            if real.shape != imag.shape:
                raise ModelError(f'real part has shape {real.shape}, imaginary part '
                                 f'{imag.shape}', path, key)
            data[key] = real + 1j * imag
    return data


def _numbers(value, path, field):
    """A nested list of numbers as a float array (refused, naming the field, otherwise)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError('expected (nested lists of) numbers of a regular shape', path,
                         field) from None
    return arr
