"""Benchmarks of the strut-braced wing: where the time goes in the import, and the stepping.

``python bench/sbw.py [--json] [--skip-import]`` prints the timings of each stage of
``import-zaero`` on the vendored deck (read, doublet lattice, splines, GAF assembly, Roger
fit), the model load and run-time database build at the cruise speed, and the state count.
The stepping part (compiled and numpy steps per second against a gemv of the same size) is
:func:`stepping` below.
"""
import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from aeroservo_sim.model.database import RuntimeDatabase  # noqa: E402
from aeroservo_sim.model.schema import load_model  # noqa: E402

DECK = os.path.join(ROOT, 'test', 'data', 'zaero_nlfltr', 'case2_strut_braced_wing',
                    'strutwing.inp')
MODEL = os.path.join(ROOT, 'config', 'models', 'sbw', 'sbw.yaml')
SPEED = 198.12
DT = 1e-3


def import_timings():
    """Stage timings [s] of the import, and the model's load and database build after it."""
    from aeroservo_sim.importers.build import import_zaero, write_model
    t0 = time.perf_counter()
    res = import_zaero(DECK, bending_only=['STRUT'])
    with tempfile.TemporaryDirectory() as d:
        t1 = time.perf_counter()
        path = write_model(res, d, 'sbw.yaml')
        t2 = time.perf_counter()
        model = load_model(path)                  # includes the Roger fits of the model
        t3 = time.perf_counter()
        db = RuntimeDatabase(model, DT, speeds=[SPEED])
        t4 = time.perf_counter()
    out = dict(res.timings)
    out.update({'write_s': t2 - t1, 'load_model_s': t3 - t2, 'database_build_s': t4 - t3,
                'pipeline_total_s': t4 - t0, 'n_states': db.get(SPEED).n_states,
                'n_boxes': res.report['n_boxes'], 'n_k': len(res.report['k'])})
    return out


def load_and_build():
    t0 = time.perf_counter()
    model = load_model(MODEL)
    t1 = time.perf_counter()
    db = RuntimeDatabase(model, DT, speeds=[SPEED])
    t2 = time.perf_counter()
    sub = db.get(SPEED)
    return {'load_model_s': t1 - t0, 'database_build_s': t2 - t1, 'n_states': sub.n_states,
            'n_regions': sub.Ad.shape[0], 'n_inputs': sub.n_inputs}


def _median_rate(fn, steps, min_seconds=0.25, repeats=15):
    """Median steps/s over ``repeats`` samples, each running ``fn`` back to back for at least
    ``min_seconds`` (so one short run or one scheduler hiccup does not set the figure).
    """
    fn()                                                   # warm (compile, caches)
    t0 = time.perf_counter()
    fn()
    one = max(time.perf_counter() - t0, 1e-6)
    reps = max(1, int(np.ceil(min_seconds / one)))
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        rates.append(reps * steps / (time.perf_counter() - t0))
    return float(np.median(rates)), float(np.min(rates)), float(np.max(rates))


def gemv_limit(n, steps=20000):
    """The machine's matrix-vector limit at size n: a compiled loop of BLAS gemv (numba's
    np.dot on a C-contiguous n x n matrix), and numpy's ``A @ x`` in a Python loop.
    """
    from aeroservo_sim.engine import kernels
    rng = np.random.default_rng(0)
    A = np.ascontiguousarray(rng.normal(size=(n, n)) / (2 * np.sqrt(n)))
    x = rng.normal(size=n)
    out = {}
    if kernels.HAVE_NUMBA:
        import numba

        @numba.njit(cache=False)
        def loop(A, x, steps):
            y = x.copy()
            for _ in range(steps):          # the state update's form: y = A y + b
                y = np.dot(A, y) + x
            return y[0]
        med, lo, hi = _median_rate(lambda: loop(A, x, steps), steps)
        out['gemv_compiled_per_s'] = med
    def py():
        y = x
        for _ in range(2000):
            y = A @ y + x
    out['gemv_numpy_loop_per_s'] = _median_rate(py, 2000)[0]
    return out


def stepping(model_path=MODEL, speed=SPEED, duration=10.0, trim='-1g'):
    """Compiled (kernels.run, a whole run in one call) and numpy (Python loop of
    SwitchedSystem steps) steps per second, and the gemv limit of the same size.
    """
    from aeroservo_sim.engine import kernels
    from aeroservo_sim.engine.disturbances import OneMinusCosineGust
    from aeroservo_sim.engine.simulate import Simulator, input_rows
    from aeroservo_sim.engine.switched import SwitchedSystem
    model = load_model(model_path)
    db = RuntimeDatabase(model, DT, speeds=[speed])
    sim = Simulator(db, speed, 'event', backend='numpy')
    dist = []
    x0 = np.zeros(sim.sub.n_states)
    if model.trim and trim:
        from aeroservo_sim.analysis.trim import free_trim, trim_case
        t = free_trim(model, speed, trim_case(model, trim)['load_factor'])
        sim.apply_static_load(t.load)
        x0[:model.n] = t.xi
        g = model.gusts[0]
        dist = [OneMinusCosineGust(g['amplitude'], g['length'], speed, g['delay'])]
    sub = sim.sub
    n = int(round(duration / DT))
    U = input_rows(model, dist, sub, n, DT)
    out = {'model': model.name, 'n_states': sub.n_states, 'steps': n}
    if kernels.HAVE_NUMBA:
        med, lo, hi = _median_rate(lambda: kernels.run(sub, x0, U, 'event', model.limits), n)
        out.update({'compiled_steps_per_s': med, 'compiled_min': lo, 'compiled_max': hi})
    eng = SwitchedSystem(sub, 'event')
    m = min(n, 3000)

    def py():
        x, r = x0.copy(), eng.region_of(x0)
        for k in range(m):
            x, r = eng.step(x, U[k], r)
    out['numpy_steps_per_s'] = _median_rate(py, m, repeats=5)[0]
    out.update(gemv_limit(sub.n_states))
    if 'compiled_steps_per_s' in out and 'gemv_compiled_per_s' in out:
        # against the faster of the two gemv loops (the stricter limit)
        limit = max(out['gemv_compiled_per_s'], out['gemv_numpy_loop_per_s'])
        out['gemv_limit_per_s'] = limit
        out['compiled_vs_gemv'] = out['compiled_steps_per_s'] / limit
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument('--json', action='store_true')
    p.add_argument('--skip-import', action='store_true', help='only load and build')
    p.add_argument('--skip-stepping', action='store_true')
    args = p.parse_args(argv)
    out = {'shipped_model': load_and_build()}
    if not args.skip_stepping:
        out['stepping_sbw'] = stepping()
        out['stepping_conner'] = stepping(
            os.path.join(ROOT, 'config', 'models', 'conner_freeplay.yaml'), 17.447, 30.0, None)
    if not args.skip_import:
        out['import'] = import_timings()
    if args.json:
        print(json.dumps(out))
    else:
        for section, vals in out.items():
            print(section)
            for k, v in vals.items():
                print(f'  {k:>20s}: {v:.3f}' if isinstance(v, float) else f'  {k:>20s}: {v}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
