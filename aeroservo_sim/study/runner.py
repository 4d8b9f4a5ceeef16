"""Worker side of a study: simulate and summarize a batch of cases.

:func:`run_cases` is the task a worker runs (locally or on a Dask cluster). It keeps, per
worker process, one model variant per distinct set of model parameters
(``Model.with_parameters``) and one run-time database per variant and time step; each
database builds the sub-systems of an airspeed once (``RuntimeDatabase.get``). So a
database is built once per distinct (model variant, airspeed, dt) on a worker, not per case.
The cases without a controller run one after the other on the compiled kernel, as
``simulate`` runs them (``kernels.run``), each summarized right after its run: its state
history is still in the cache, and its memory serves the next case (a worker holds one case's
state history at a time). Cases with a controller run through ``simulate(controller=...)``.
A case that cannot be run (a parameter value the model refuses, say) gives a row with
``status = 'error'`` and the message, instead of stopping the study.

Each row holds the case's inputs, the summary (:func:`aeroservo_sim.analysis.response.summarize`:
regime, RMS about the mean of every coordinate over the settled part, dominant frequency,
region switches; plus the located boundary crossings and, per chosen output, the peak
``max |y|`` over the whole run and the half peak-to-peak amplitude over the settled part), and
provenance: the model variant's content hash, the study seed and the versions of the packages
on the worker that computed it.
"""
import os
import platform
import tempfile
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

__all__ = ['StudyContext', 'run_cases', 'summary_columns', 'PROVENANCE_COLUMNS']

PROVENANCE_COLUMNS = ('model_hash', 'seed', 'backend', 'version.aeroservo_sim',
                      'version.numpy', 'version.scipy', 'version.numba', 'version.python')
_CACHE_SIZE = 64


@dataclass
class StudyContext:
    """What a worker needs besides the cases (sent with every task; small)."""

    model: object
    duration: float
    dt: float
    switching: str
    settle_time: float
    outputs: list
    seed: int
    controllers: dict = field(default_factory=dict)


def summary_columns(model, outputs):
    """The summary columns (name, type) of a model's rows, in order."""
    cols = [('regime', 'str'), ('status', 'str'), ('error', 'str'), ('frequency', 'float')]
    cols += [(f'rms.{c}', 'float') for c in model.coordinate_names]
    cols += [(f'peak.{o}', 'float') for o in outputs]
    cols += [(f'amplitude.{o}', 'float') for o in outputs]
    cols += [('region_switches', 'int'), ('events', 'int'), ('steps', 'int'),
             ('diverged_at', 'float'), ('settle_time', 'float'),
             ('harmonic_fraction', 'float'), ('periodic_misfit', 'float')]
    return cols


# -- per-process caches --------------------------------------------------------------------
_VARIANTS = OrderedDict()
_DATABASES = OrderedDict()
_CONTROLLER_FILES = {}


def _lru(cache, key, make):
    hit = cache.get(key)
    if hit is None:
        hit = make()
        cache[key] = hit
        if len(cache) > _CACHE_SIZE:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return hit


def _variant(model, params):
    if not params:
        return model
    key = (model.content_hash, tuple(sorted(params.items())))
    return _lru(_VARIANTS, key, lambda: model.with_parameters(**params))


def _database(model, dt):
    from ..model.database import RuntimeDatabase
    return _lru(_DATABASES, (model.content_hash, float(dt)),
                lambda: RuntimeDatabase(model, dt, speeds=[]))


@lru_cache(maxsize=1)
def _versions():
    """The versions of the packages on this worker (read once per process; do not change)."""
    import scipy
    from .. import __version__
    try:
        import numba
        nb = numba.__version__
    except ImportError:  # pragma: no cover - numba is an optional extra
        nb = ''
    return {'version.aeroservo_sim': __version__, 'version.numpy': np.__version__,
            'version.scipy': scipy.__version__, 'version.numba': nb,
            'version.python': platform.python_version()}


def _controller(ctx, spec, model):
    """A fresh controller for ``spec``; files come as text in the context (a remote worker
    need not see the client's files) and are written once to a private temporary file.
    """
    from ..engine.controllers import load_controller
    text = ctx.controllers.get(spec, '')
    if not text:
        return load_controller(spec, len(model.outputs), len(model.inputs), ctx.dt)
    path = _CONTROLLER_FILES.get((spec, text))
    if path is None or not os.path.exists(path):
        fd, path = tempfile.mkstemp(prefix='aeroservo_study_ctrl_', suffix='.yaml')
        with os.fdopen(fd, 'w', encoding='utf-8') as f:
            f.write(text)
        _CONTROLLER_FILES[(spec, text)] = path
    return load_controller(path, len(model.outputs), len(model.inputs), ctx.dt)


# -- one case ----------------------------------------------------------------------------
class _Prepared:
    __slots__ = ('case', 'model', 'sub', 'db', 'speed', 'disturbances', 'x0', 'controller',
                 'row')

    def __init__(self, case):
        self.case = case
        self.row = None


def _prepare(ctx, case):
    from ..engine.disturbances import OneMinusCosineGust, Turbulence
    from ..engine.simulate import initial_state, one_cycle_flap
    p = _Prepared(case)
    inputs = case['inputs']
    params = {k: v for k, v in inputs.items() if k in ctx.model.parameters}
    model = _variant(ctx.model, params)
    speed = float(inputs['speed'])
    db = _database(model, ctx.dt)
    sub = db.get(speed)
    dist = []
    if 'one_cycle.amplitude' in inputs:
        dist.append(one_cycle_flap(model, inputs['one_cycle.amplitude'],
                                   inputs.get('one_cycle.frequency', 3.0)))
    if 'gust.amplitude' in inputs:
        dist.append(OneMinusCosineGust(inputs['gust.amplitude'], inputs['gust.length'], speed,
                                       inputs.get('gust.delay', 0.0)))
    if 'turbulence.intensity' in inputs:
        dist.append(Turbulence(inputs['turbulence.spectrum'], inputs['turbulence.intensity'],
                               inputs['turbulence.scale_length'], speed, ctx.dt,
                               seed=inputs['turbulence.seed']))
    initial = {k[len('initial.'):]: v for k, v in inputs.items() if k.startswith('initial.')}
    p.model, p.sub, p.db, p.speed, p.disturbances = model, sub, db, speed, dist
    p.x0 = initial_state(model, sub.states, initial)
    p.controller = _controller(ctx, inputs['controller'], model) \
        if 'controller' in inputs else None
    return p


def _row(ctx, p, result, backend):
    from ..analysis.response import settled_slice, summarize
    s = summarize(result, ctx.settle_time)
    case = p.case
    row = {'case_id': case['case_id'], 'case_index': case['case_index'],
           'grid_index': case['grid_index'], 'sample_index': case['sample_index']}
    row.update(case['inputs'])
    row.update({'regime': s.regime, 'status': s.status, 'error': None,
                'frequency': s.frequency})
    for name, value in s.rms.items():
        row[f'rms.{name}'] = value
    sl = settled_slice(result.t, ctx.settle_time)
    for name in ctx.outputs:
        y = result.y[:, result.outputs.index(name)]
        row[f'peak.{name}'] = float(np.max(np.abs(y)))
        ys = y[sl]
        row[f'amplitude.{name}'] = float(0.5 * (ys.max() - ys.min()))
    row.update({'region_switches': s.region_switches, 'events': int(result.events),
                'steps': s.steps, 'diverged_at': result.diverged_at,
                'settle_time': s.settle_time, 'harmonic_fraction': s.harmonic_fraction,
                'periodic_misfit': s.periodic_misfit})
    row.update(_provenance(ctx, p.model, backend))
    return row


def _provenance(ctx, model, backend):
    out = {'model_hash': model.content_hash, 'seed': ctx.seed, 'backend': backend}
    out.update(_versions())
    return out


def _error_row(ctx, case, exc, model=None):
    row = {'case_id': case['case_id'], 'case_index': case['case_index'],
           'grid_index': case['grid_index'], 'sample_index': case['sample_index']}
    row.update(case['inputs'])
    row.update({'regime': 'error', 'status': 'error',
                'error': f'{type(exc).__name__}: {exc}'[:500]})
    row.update(_provenance(ctx, model if model is not None else ctx.model, ''))
    return row


def run_cases(ctx, cases):
    """Simulate and summarize ``cases`` (a list of :class:`~.cases.Case`); the Dask task.

    Parameters
    ----------
    ctx : StudyContext
    cases : list of Case

    Returns
    -------
    list of dict
        One row per case, in the order given.
    """
    from ..engine import kernels
    from ..engine.simulate import simulate
    nsteps = int(round(ctx.duration / ctx.dt))
    prepared = []
    for case in cases:
        try:
            prepared.append(_prepare(ctx, case))
        except Exception as exc:        # a case the model refuses: reported, not fatal
            p = _Prepared(case)
            p.row = _error_row(ctx, case, exc)
            prepared.append(p)
    compiled = kernels.HAVE_NUMBA
    batch = []
    for p in prepared:
        if p.row is not None:
            continue
        if p.controller is None and compiled and p.model.scheme == 'switch':
            batch.append(p)
            continue
        try:                              # closed loop (or no numba): one case at a time
            res = simulate(p.model, p.speed, ctx.duration, ctx.dt, switching=ctx.switching,
                           disturbances=p.disturbances, controller=p.controller,
                           database=p.db, x0=p.x0)
            p.row = _row(ctx, p, res, 'numpy' if p.controller is not None else 'auto')
        except Exception as exc:
            p.row = _error_row(ctx, p.case, exc, p.model)
    for p in batch:
        _run_compiled(ctx, p, nsteps)
    return [p.row for p in prepared]


def _run_compiled(ctx, p, nsteps):
    """One case on the compiled kernel as ``simulate`` runs it (``kernels.run``), then its
    outputs and its row at once: the state history (1.8 MB for a 10 s freeplay case) is
    summarized while it is still in the cache, and its memory serves the next case.
    """
    from ..engine import kernels
    from ..engine.simulate import input_rows, result_from_run
    try:
        U, W = (input_rows(p.model, p.disturbances, p.sub, nsteps, ctx.dt, extra=1,
                           where=where) for where in ('midpoint', 'instant'))
        out = kernels.run(p.sub, p.x0, U[:nsteps], ctx.switching, p.model.limits, p.model.n,
                          'compiled')
        res = result_from_run(p.model, p.sub, U, out, ctx.switching, p.speed, ctx.dt, W)
        p.row = _row(ctx, p, res, 'compiled')
    except Exception as exc:
        p.row = _error_row(ctx, p.case, exc, p.model)
