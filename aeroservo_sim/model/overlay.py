"""A nonlinearity overlay: regions added to an imported linear model by a small model file.

An overlay names its ``base`` (a one-region model file, e.g. what ``import-nastran`` writes)
and adds what makes it nonlinear: nonlinear parameters (linear combinations of grid
displacements, or of the coordinates as in any model file) and, per region, stiffness
changes (springs between grid components in physical terms, or a modal ``delta_K``). Reading
it gives an ordinary multi-region model, validated as any model file is
(:func:`aeroservo_sim.model.schema.model_from_dict`); every command takes it as ``--model``.

Fields (SI units; numbers may be expressions of ``parameters``, those of the base first):

``base``
    The base model file, relative to the overlay. It has one region and, for grid
    displacements, ``mode_shapes`` (:class:`~aeroservo_sim.model.system.ModeShapes`).
``name``, ``description``, ``parameters``
    As in a model file (the overlay's parameters follow the base's; one of the base's may be
    given a new value here).
``springs``
    Springs of every region (a mount, say): see below.
``nonlinear_parameters``
    ``{name, unit, breakpoints}`` and ``displacements: [{grid, component, coefficient}]``
    (component 1 to 6 or ``T1`` ... ``R3``, coefficient default 1): V = sum c u(grid,
    component) = (sum c phi_row) . xi; and/or ``coefficients`` / ``rate_coefficients`` by
    coordinate (a member force of a ZAERO import, say), added.
``regions``
    One per cell: ``{name, cell, springs, delta_K, offset_force}``. The region's stiffness is
    the base's plus the springs' ``Phi^T dK Phi`` plus ``delta_K`` (n x n, modal); its
    offset force the springs' plus ``offset_force`` (by coordinate).
``nominal_region``, ``flight``, ``initial``, ``limits``
    As in a model file; ``flight`` keys replace the base's.
``outputs``
    Appended to the base's (the coordinates' displacements if the base has none);
    an output may have ``displacements`` as a nonlinear parameter does.

A spring ``{name, stiffness, parameter | displacements, zero_force_at}`` acts on a stretch s,
the named nonlinear parameter (``parameter``, one without rate terms) or a combination of grid
displacements (one entry: a spring to the ground; ``{grid: 2, component: R2}`` with
``{grid: 1, component: R2, coefficient: -1}``: between two grids). Its force is
``k (s - s0)`` with ``s0 = zero_force_at`` (default 0): modal stiffness ``k w w^T`` and
offset force ``k s0 w``, where ``s = w . xi``. A piecewise-linear spring is a spring per
region whose ``zero_force_at`` makes the force continuous at the breakpoints: with ``k1``
inside ``|s| < d`` and ``k2`` outside, ``s0 = +-d (1 - k1 / k2)``.
"""
import copy
import dataclasses
import os

import numpy as np

from ..inputs import limits, safeyaml
from ..inputs.errors import ModelError
from ..inputs.fields import FieldReader
from .system import COMPONENTS

__all__ = ['overlay_model', 'OVERLAY_KEYS']

OVERLAY_KEYS = {'base', 'name', 'description', 'parameters', 'springs', 'nonlinear_parameters',
                'regions', 'nominal_region', 'flight', 'initial', 'limits', 'outputs'}


class _Reader(FieldReader):
    error = ModelError


def overlay_model(raw, source, base_dir, read):
    """The model of an overlay file's content ``raw`` (see the module docstring).

    Parameters
    ----------
    raw : dict
        The parsed overlay.
    source : str
        The overlay file (named in every error about its fields).
    base_dir : str
        Its folder (``base`` is relative to it).
    read : callable
        ``read(raw, source, base_dir)``, the model file reader
        (:func:`aeroservo_sim.model.schema.model_from_dict`).

    Returns
    -------
    Model
        Its ``source`` the overlay, ``raw`` the overlay's content (so that
        ``with_parameters`` reads the overlay again).
    """
    r = _Reader(source)
    r.mapping(raw, 'top level', required=('base', 'nonlinear_parameters', 'regions'),
              allowed=OVERLAY_KEYS)
    base_path = os.path.join(base_dir, r.text(raw['base'], 'base'))
    if not os.path.isfile(base_path):
        r.fail('base', f'no model file {raw["base"]!r} (relative to the overlay)')
    braw = safeyaml.load_file(base_path, limits.MODEL_FILE_BYTES, ModelError, 'model file')
    if not isinstance(braw, dict):
        raise ModelError('expected a mapping at the top level', base_path)
    if 'base' in braw:
        r.fail('base', f'{raw["base"]!r} is an overlay itself; name the model it adds to')
    bdir = os.path.dirname(os.path.abspath(base_path))
    base = read(braw, base_path, bdir)             # the base's own errors name the base file
    if len(base.regions) != 1:
        r.fail('base', f'{raw["base"]!r} has {len(base.regions)} regions; an overlay adds '
                       'regions to a one-region (linear) model')
    # parameters: the base's, then the overlay's (one of the base's may get a new value)
    r.names = dict(base.parameters)
    own = r.mapping(raw.get('parameters') or {}, 'parameters')
    for key, value in own.items():
        if not isinstance(key, str) or not key.isidentifier():
            r.fail('parameters', f'parameter name {key!r} is not an identifier')
        r.names = dict(r.names, **{key: r.number(value, f'parameters.{key}')})
    overridden = {k: r.names[k] for k in own if k in base.parameters}
    if overridden:
        braw = dict(braw, parameters=dict(braw.get('parameters') or {}, **overridden))
        base = read(braw, base_path, bdir)
    names = base.coordinate_names
    n = len(names)
    reg0 = base.regions[0]

    def combination(entry, field):
        """``displacements`` and ``coefficients`` of ``entry`` as one modal row vector."""
        w = np.zeros(n)
        if 'displacements' in entry:
            w += _displacements(r, entry['displacements'], field + '.displacements',
                                base, raw['base'])
        if 'coefficients' in entry:
            w += _by_coordinate(r, entry['coefficients'], field + '.coefficients', names)
        return w

    # the nonlinear parameters
    nraw = raw['nonlinear_parameters']
    if not isinstance(nraw, list) or not nraw:
        r.fail('nonlinear_parameters', 'expected a non-empty list')
    nlps, rows = [], {}
    for i, p in enumerate(nraw):
        f = f'nonlinear_parameters[{i}]'
        r.mapping(p, f, required=('name', 'breakpoints'),
                  allowed={'name', 'unit', 'displacements', 'coefficients',
                           'rate_coefficients', 'breakpoints'})
        pname = r.text(p['name'], f + '.name')
        w = combination(p, f)
        if not np.any(w) and not p.get('rate_coefficients'):
            r.fail(f + ('.displacements' if 'displacements' in p else '.coefficients'),
                   'the parameter must depend on the state (these grid components do not '
                   'move in any mode)' if 'displacements' in p else
                   'the parameter must depend on the state')
        out = {'name': pname, 'unit': str(p.get('unit', '')), 'coefficients': w.tolist(),
               'breakpoints': p['breakpoints']}
        if 'rate_coefficients' in p:
            out['rate_coefficients'] = p['rate_coefficients']
        else:
            rows[pname] = w             # a spring may act on it (``parameter``)
        nlps.append(out)

    def springs(value, field):
        """Modal stiffness and offset force of a list of springs."""
        dK, f0 = np.zeros((n, n)), np.zeros(n)
        if not isinstance(value, list):
            r.fail(field, 'expected a list of springs')
        for j, s in enumerate(value):
            fs = f'{field}[{j}]'
            r.mapping(s, fs, required=('stiffness',),
                      allowed={'name', 'stiffness', 'parameter', 'displacements',
                               'coefficients', 'zero_force_at'})
            if ('parameter' in s) == ('displacements' in s or 'coefficients' in s):
                r.fail(fs, "give the stretch as 'parameter: <nonlinear parameter>' or as "
                           "'displacements' (or 'coefficients'), one of them")
            if 'parameter' in s:
                if s['parameter'] not in rows:
                    r.fail(fs + '.parameter', f'{s["parameter"]!r} is not a nonlinear parameter '
                                              f'without rate terms (they are {sorted(rows)})')
                w = rows[s['parameter']]
            else:
                w = combination(s, fs)
            k = r.number(s['stiffness'], fs + '.stiffness')
            s0 = r.number(s.get('zero_force_at', 0.0), fs + '.zero_force_at')
            dK += k * np.outer(w, w)
            f0 += k * s0 * w
        return dK, f0

    common_K, common_f = springs(raw.get('springs') or [], 'springs')
    rraw = raw['regions']
    if not isinstance(rraw, list) or not rraw:
        r.fail('regions', 'expected a non-empty list of regions')
    regions = []
    for i, reg in enumerate(rraw):
        f = f'regions[{i}]'
        r.mapping(reg, f, required=('name', 'cell'),
                  allowed={'name', 'cell', 'springs', 'delta_K', 'offset_force'})
        dK, f0 = springs(reg.get('springs') or [], f + '.springs')
        if 'delta_K' in reg:
            dK = dK + _matrix(r, reg['delta_K'], f + '.delta_K', n)
        if 'offset_force' in reg:
            f0 = f0 + _by_coordinate(r, reg['offset_force'], f + '.offset_force', names)
        K = reg0.K + common_K + dK
        regions.append({'name': reg['name'], 'cell': reg['cell'], 'K': K.tolist(),
                        'offset_force': (reg0.offset_force + common_f + f0).tolist()})
    # the merged model file: the base's content with the overlay's sections
    merged = copy.deepcopy(braw)
    merged['name'] = raw.get('name', os.path.splitext(os.path.basename(source))[0])
    if 'description' in raw:
        merged['description'] = raw['description']
    merged['parameters'] = dict(merged.get('parameters') or {}, **own)
    merged['nonlinear_parameters'] = nlps
    merged['regions'] = regions
    merged.pop('scheme', None)
    if 'nominal_region' in raw:
        merged['nominal_region'] = raw['nominal_region']
    if 'flight' in raw:
        merged['flight'] = dict(merged.get('flight') or {},
                                **r.mapping(raw['flight'], 'flight'))
    for key in ('initial', 'limits'):
        if key in raw:
            merged[key] = raw[key]
    if 'outputs' in raw:
        extra = raw['outputs']
        if not isinstance(extra, list):
            r.fail('outputs', 'expected a list of outputs')
        outs = braw.get('outputs') or [
            {'name': c, 'unit': u, 'kind': 'displacement', 'coefficients': {c: 1.0}}
            for c, u in zip(names, (c.unit for c in base.coordinates))]
        outs = list(outs)
        for i, o in enumerate(extra):
            f = f'outputs[{i}]'
            r.mapping(o, f, required=('name',),
                      allowed={'name', 'unit', 'kind', 'coefficients', 'displacements',
                               'label'})
            o = dict(o)
            if 'displacements' in o:
                o['coefficients'] = combination(o, f).tolist()
                del o['displacements']
            outs.append(o)
        merged['outputs'] = outs
    model = read(merged, source, bdir)
    return dataclasses.replace(model, raw=raw, base_dir=base_dir)


def _displacements(r, value, field, base, base_name):
    """The modal row of ``[{grid, component, coefficient}]``: ``sum c phi[grid, component]``."""
    shapes = base.mode_shapes
    if shapes is None:
        r.fail(field, f'the base {base_name!r} has no mode_shapes (grid displacements need '
                      'the mode shapes at the grids: re-import it, or give coefficients by '
                      'coordinate)')
    if not isinstance(value, list) or not value:
        r.fail(field, 'expected a non-empty list of {grid, component, coefficient}')
    w = np.zeros(shapes.phi.shape[1])
    for j, d in enumerate(value):
        fd = f'{field}[{j}]'
        r.mapping(d, fd, required=('grid', 'component'),
                  allowed={'grid', 'component', 'coefficient'})
        g = r.integer(d['grid'], fd + '.grid')
        if g not in shapes.grids:
            r.fail(fd + '.grid', f'grid {g} is not in the mode shapes of {base_name!r}')
        c = d['component']
        if not (c in COMPONENTS or (isinstance(c, int) and not isinstance(c, bool)
                                    and 1 <= c <= 6)):
            r.fail(fd + '.component', f'expected 1 to 6 or one of {list(COMPONENTS)}, got '
                                      f'{c!r}')
        w += r.number(d.get('coefficient', 1.0), fd + '.coefficient') * shapes.row(g, c)
    return w


def _by_coordinate(r, value, field, names):
    """A vector by coordinate: a mapping ``{coordinate: value}`` or a list in order."""
    if isinstance(value, list):
        if len(value) != len(names):
            r.fail(field, f'has {len(value)} entries; expected {len(names)}')
        return np.array([r.number(v, f'{field}[{i}]') for i, v in enumerate(value)])
    r.mapping(value, field)
    out = np.zeros(len(names))
    for key, v in value.items():
        if key not in names:
            r.fail(field, f'unknown coordinate {key!r}; coordinates are {names}')
        out[names.index(key)] = r.number(v, f'{field}.{key}')
    return out


def _matrix(r, value, field, n):
    """A modal n x n matrix given as a list of rows, symmetric."""
    if not isinstance(value, list) or len(value) != n or not all(
            isinstance(row, list) and len(row) == n for row in value):
        r.fail(field, f'expected a {n} x {n} matrix (list of rows)')
    a = np.array([[r.number(v, f'{field}[{i}][{j}]') for j, v in enumerate(row)]
                  for i, row in enumerate(value)])
    if not np.allclose(a, a.T, rtol=1e-9, atol=1e-12 * max(np.abs(a).max(), 1e-300)):
        r.fail(field, 'must be symmetric (a stiffness change)')
    return a
