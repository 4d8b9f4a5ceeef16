"""Benchmarks of the core stepping (issue "Performance").

Every function returns a dict; ``python bench/core.py`` prints a table, ``--json`` prints JSON
(``--quick`` shortens the baseline and the scaling runs). Timings are wall-clock, warm (numba
compiled and cached first), best of ``repeat``.

Case: the Conner freeplay airfoil at 17.447 m/s, 30 s simulated, dt = 1 ms, event switching,
a one-cycle flap oscillation of 20 deg at 3 Hz from rest (the README example).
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

from aeroservo_sim.engine import kernels  # noqa: E402
from aeroservo_sim.model.database import RuntimeDatabase, SubSystems  # noqa: E402
from aeroservo_sim.model.discretize import zoh  # noqa: E402
from aeroservo_sim.model.schema import load_model  # noqa: E402
from aeroservo_sim.engine.simulate import input_rows, one_cycle_flap  # noqa: E402
from aeroservo_sim.engine.switched import SwitchedSystem  # noqa: E402

MODEL = os.path.join(ROOT, 'config', 'models', 'conner_freeplay.yaml')
SPEED = 17.447
DURATION = 30.0
DT = 1e-3
U_FLUTTER = 23.9
AMPLITUDE = np.radians(20.0)
FREQUENCY = 3.0

_CACHE = {}


def _setup(speeds=(SPEED,)):
    if 'model' not in _CACHE:
        _CACHE['model'] = load_model(MODEL)
    m = _CACHE['model']
    key = tuple(round(float(u), 9) for u in speeds)
    if key not in _CACHE:
        _CACHE[key] = RuntimeDatabase(m, DT, speeds=list(speeds))
    return m, _CACHE[key]


def _case(speed=SPEED, duration=DURATION):
    m, db = _setup((speed,))
    sub = db.get(speed)
    n = int(round(duration / DT))
    U = input_rows(m, [one_cycle_flap(m, AMPLITUDE, FREQUENCY)], sub, n, DT)
    return m, sub, np.zeros(sub.n_states), U


def _best(f, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return min(times), out


# ------------------------------------------------------------------------------------------
def core_steps_per_s(repeat=3, switching='event', samples=15, min_sample_s=0.25):
    """Compiled kernel (kernels.run), warm.

    The headline ``core_steps_per_s`` is the median over ``samples`` samples, each running the
    30 s case back to back for at least ``min_sample_s`` (one run takes only 7-18 ms, so a
    best-of or a median of single runs swings with one scheduler hiccup); the best single run
    is kept as ``core_steps_per_s_best``.
    """
    m, sub, x0, U = _case()
    kernels.run(sub, x0, U[:10], switching, m.limits)          # compile / load the cache
    wall, out = _best(lambda: kernels.run(sub, x0, U, switching, m.limits), repeat)
    reps = max(1, int(np.ceil(min_sample_s / max(wall, 1e-6))))
    rates = []
    for _ in range(samples):
        t0 = time.perf_counter()
        for _ in range(reps):
            kernels.run(sub, x0, U, switching, m.limits)
        rates.append(reps * U.shape[0] / (time.perf_counter() - t0))
    times = []
    for _ in range(10):                       # the spread, for a shared / loaded machine
        t0 = time.perf_counter()
        kernels.run(sub, x0, U, switching, m.limits)
        times.append(time.perf_counter() - t0)
    return {'core_steps_per_s': float(np.median(rates)),
            'core_steps_per_s_best': U.shape[0] / wall, 'core_wall_s': wall,
            'core_sample_runs': reps, 'core_samples': samples,
            'core_steps_per_s_median_of_10': U.shape[0] / float(np.median(times)),
            'core_steps_per_s_worst_of_10': U.shape[0] / max(times),
            'core_events': out[4], 'core_switching': switching, 'steps': U.shape[0]}


def numpy_steps_per_s(repeat=1, switching='event'):
    """The reference path: SwitchedSystem.step per step (as Simulator does; no outputs)."""
    m, sub, x0, U = _case()

    def go():
        eng = SwitchedSystem(sub, switching)
        x, r = x0.copy(), eng.region_of(x0)
        for k in range(U.shape[0]):
            x, r = eng.step(x, U[k], r)
        return x
    wall, _ = _best(go, repeat)
    from aeroservo_sim.engine.simulate import simulate
    db = _setup((SPEED,))[1]
    dist = [one_cycle_flap(m, AMPLITUDE, FREQUENCY)]
    wall_sim, _ = _best(lambda: simulate(m, SPEED, DURATION, DT, disturbances=dist,
                                         database=db, switching=switching), repeat)
    return {'numpy_steps_per_s': U.shape[0] / wall, 'numpy_wall_s': wall,
            'simulate_steps_per_s': U.shape[0] / wall_sim}


def _solve_ivp_run(sub, x0, U, method='DOP853', rtol=1e-8, atol=1e-10):
    """Independent baseline: solve_ivp of dx/dt = A_r x + B_r u + c_r with u held per step
    (:func:`aeroservo_sim.analysis.reference.reference_solution`: restarted where the held input
    changes and at every region boundary). Returns the states on the dt grid and the number
    of events.
    """
    from aeroservo_sim.analysis.reference import reference_solution
    t_grid = np.arange(U.shape[0] + 1) * sub.dt
    return reference_solution(sub, x0, t_grid, u=U, rtol=rtol, atol=atol, method=method)


def baseline_solve_ivp_steps_per_s(method='DOP853', rtol=1e-8, atol=1e-10, duration=DURATION):
    """solve_ivp baseline of the same piecewise-linear system (one run; it is slow)."""
    m, sub, x0, U = _case(duration=duration)
    wall, (X, events) = _best(lambda: _solve_ivp_run(sub, x0, U, method, rtol, atol), 1)
    return {'baseline_solve_ivp_steps_per_s': U.shape[0] / wall, 'baseline_wall_s': wall,
            'baseline_method': method, 'baseline_rtol': rtol, 'baseline_atol': atol,
            'baseline_events': events, '_X': X}


def core_vs_baseline(repeat=3, method='DOP853', rtol=1e-8, atol=1e-10, duration=DURATION):
    """Throughput of both in the same run, RMS difference of beta on the 1 ms grid."""
    core = core_steps_per_s(repeat)
    base = baseline_solve_ivp_steps_per_s(method, rtol, atol, duration)
    m, sub, x0, U = _case(duration=duration)
    Xc = kernels.run(sub, x0, U, 'event', m.limits)[0]
    Xb = base.pop('_X')
    j = sub.states.index('beta')
    d = Xc[:, j] - Xb[:, j]
    rms = float(np.sqrt(np.mean(d ** 2)))
    beta_rms = float(np.sqrt(np.mean(Xc[:, j] ** 2)))
    # the first second alone (before phase drift of the LCO accumulates)
    n1 = int(round(1.0 / DT)) + 1
    rms1 = float(np.sqrt(np.mean(d[:n1] ** 2)))
    out = dict(core)
    out.update(base)
    out.update({'core_vs_baseline_rms_diff': rms,
                'core_vs_baseline_rms_diff_rel': rms / beta_rms,
                'core_vs_baseline_rms_diff_first_1s': rms1,
                'core_vs_baseline_max_diff': float(np.abs(d).max()),
                'beta_rms': beta_rms,
                'speedup_vs_baseline': out['core_steps_per_s']
                / out['baseline_solve_ivp_steps_per_s']})
    if duration != DURATION:          # compare throughput per simulated step on the same case
        out['baseline_duration_s'] = duration
    return out


def baseline_tolerance_study(rtols=(1e-6, 1e-8, 1e-10), duration=5.0, method='DOP853'):
    """Baseline wall time and RMS difference of beta vs the compiled path over ``duration``."""
    m, sub, x0, U = _case(duration=duration)
    Xc = kernels.run(sub, x0, U, 'event', m.limits)[0]
    j = sub.states.index('beta')
    rows = []
    for rt in rtols:
        t0 = time.perf_counter()
        Xb, ev = _solve_ivp_run(sub, x0, U, method, rt, rt * 1e-2)
        wall = time.perf_counter() - t0
        d = Xc[:, j] - Xb[:, j]
        rows.append({'rtol': rt, 'atol': rt * 1e-2, 'wall_s': wall,
                     'steps_per_s': U.shape[0] / wall,
                     'rms_diff_beta': float(np.sqrt(np.mean(d ** 2))),
                     'max_diff_beta': float(np.abs(d).max()), 'events': ev})
    return {'baseline_tolerance_study': rows, 'baseline_tolerance_duration_s': duration}


# ------------------------------------------------------------------------------------------
def sweep_speeds(n=64):
    """The Fig. 7 sweep: n airspeeds from 0.1 to 1.05 U_f."""
    return np.linspace(0.1, 1.05, n) * U_FLUTTER


def sweep(n_speeds=64, backend='threads', repeat=3, workers=None):
    """Stepping of the whole sweep (databases prebuilt), and build + stepping in total."""
    m = _setup()[0]
    speeds = sweep_speeds(n_speeds)
    t0 = time.perf_counter()
    db = RuntimeDatabase(m, DT, speeds=speeds)
    build = time.perf_counter() - t0
    subs = [db.get(u) for u in speeds]
    nsteps = int(round(DURATION / DT))
    dist = [one_cycle_flap(m, AMPLITUDE, FREQUENCY)]
    Us = [input_rows(m, dist, s, nsteps, DT) for s in subs]
    x0 = np.zeros(subs[0].n_states)
    kernels.run_many(subs[:2], x0, [u[:10] for u in Us[:2]], 'event', m.limits,
                     backend=backend, workers=workers)        # warm (compile / thread pool)
    wall, res = _best(lambda: kernels.run_many(subs, x0, Us, 'event', m.limits,
                                               backend=backend, workers=workers), repeat)
    steps = sum(r[3] for r in res)
    return {'sweep_wall_s': wall, 'sweep_cases': len(speeds), 'sweep_backend': backend,
            'sweep_db_build_s': build, 'sweep_total_s': build + wall,
            'sweep_steps': int(steps), 'sweep_steps_per_s': steps / wall,
            'sweep_diverged': int(sum(r[2] == kernels.STATUS_DIVERGED for r in res)),
            'sweep_speed_range': [float(speeds[0]), float(speeds[-1])]}


def sweep_serial_reference(n_speeds=64):
    """The same sweep with backend='serial' (one core) for the parallel efficiency."""
    out = sweep(n_speeds, 'serial', repeat=1)
    return {'sweep_serial_wall_s': out['sweep_wall_s']}


def db_times(repeat=3):
    """RuntimeDatabase build for the model's speeds and reload of the saved file."""
    m = _setup()[0]
    t_build, db = _best(lambda: RuntimeDatabase(m, DT), repeat)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, 'db.npz')
        db.save(path)
        t_load, db2 = _best(lambda: RuntimeDatabase.load(path, m, DT, strict=True), repeat)
        size = os.path.getsize(path)
    return {'db_build_s': t_build, 'db_reload_s': t_load, 'db_speeds': len(db.speeds),
            'db_file_bytes': size}


# ------------------------------------------------------------------------------------------
def synthetic_subsystems(n, dt=DT, seed=0, n_inputs=2):
    """A random stable switched system with n states and 3 regions on v = x[0] (+-0.05).

    Lightly damped oscillators (frequencies 5 ... 60 Hz, damping 2 %) mixed by a random
    orthogonal change of coordinates; the regions differ in the stiffness seen by x[0] (a
    freeplay-like band) and in an offset, as in the Conner model.
    """
    rng = np.random.default_rng(seed)
    k = n // 2
    w = 2 * np.pi * rng.uniform(5, 60, k)
    blocks = np.zeros((n, n))
    for i in range(k):
        z = 0.02
        blocks[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0, 1], [-w[i] ** 2, -2 * z * w[i]]]
    if n % 2:
        blocks[-1, -1] = -50.0
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    A0 = Q @ blocks @ Q.T
    B = rng.normal(size=(n, n_inputs))
    delta = 0.05
    e0 = np.zeros(n)
    e0[0] = 1.0
    kick = 0.3 * A0[:, 0].copy()           # extra stiffness along x[0] outside the band
    As, cs = [], []
    for r, off in ((0, delta), (1, 0.0), (2, -delta)):
        A = A0 + (np.outer(kick, e0) if r != 1 else 0.0)
        c = -kick * off if r != 1 else np.zeros(n)
        As.append(A)
        cs.append(c)
    # keep only stable variants
    for A in As:
        if np.max(np.linalg.eigvals(A).real) >= 0:
            return synthetic_subsystems(n, dt, seed + 1, n_inputs)
    parts = [zoh(A, B, c, dt) for A, c in zip(As, cs)]
    nr = 3
    return SubSystems(
        speed=1.0, dt=dt, scheme='switch', breakpoints=[np.array([-delta, delta])],
        grid_shape=(3,), A=np.stack(As), B=np.stack([B] * nr), c=np.stack(cs),
        Ad=np.stack([p[0] for p in parts]), Bd=np.stack([p[1] for p in parts]),
        cd=np.stack([p[2] for p in parts]), C=np.stack([np.eye(n)] * nr),
        D=np.zeros((nr, n, n_inputs)), y0=np.zeros((nr, n)), Cv=e0[None, :],
        states=[f'x{i}' for i in range(n)], inputs=[f'u{i}' for i in range(n_inputs)],
        outputs=[f'x{i}' for i in range(n)], regions=['below', 'band', 'above'])


def step_cost_scaling(sizes=(8, 16, 32, 64, 128, 200), steps=30000, repeat=3,
                      numpy_steps=2000):
    """Ns per step vs state size for random stable 3-region systems (event and step switching).

    The input is a 2 s burst of random steps then zero, so the motion crosses the band many
    times and then decays through it; the numpy reference is timed over ``numpy_steps``.
    """
    rows = []
    for n in sizes:
        sub = synthetic_subsystems(n)
        rng = np.random.default_rng(1)
        U = np.zeros((steps, sub.n_inputs))
        U[:2000] = rng.normal(size=(2000, sub.n_inputs)) * 20.0
        x0 = np.zeros(n)
        row = {'n': n}
        for sw in ('event', 'step'):
            kernels.run(sub, x0, U[:10], sw)
            wall, out = _best(lambda: kernels.run(sub, x0, U, sw), repeat)
            row[f'ns_per_step_{sw}'] = wall / steps * 1e9
            if sw == 'event':
                row['events'] = out[4]
        # the same window as the numpy timing below (the burst: most events per step)
        wall, _ = _best(lambda: kernels.run(sub, x0, U[:numpy_steps], 'event'), repeat)
        row['ns_per_step_event_window'] = wall / numpy_steps * 1e9
        eng = SwitchedSystem(sub, 'event')
        x, r = x0.copy(), eng.region_of(x0)
        t0 = time.perf_counter()
        for k in range(numpy_steps):
            x, r = eng.step(x, U[k], r)
        row['ns_per_step_numpy_event'] = (time.perf_counter() - t0) / numpy_steps * 1e9
        row['ns_per_event'] = ((row['ns_per_step_event'] - row['ns_per_step_step']) * steps
                               / max(row['events'], 1))
        row['flops_per_step'] = 2 * n * (n + sub.n_inputs + 1)
        row['gflops_step'] = row['flops_per_step'] / row['ns_per_step_step']
        rows.append(row)
    return {'step_cost_scaling': rows}


def machine():
    import platform
    out = {'cpus': os.cpu_count(), 'python': platform.python_version(),
           'numba': kernels.HAVE_NUMBA and kernels.numba.__version__,
           'numpy': np.__version__, 'processor': platform.processor() or platform.machine()}
    try:
        out['loadavg_1min'] = os.getloadavg()[0]
    except OSError:
        pass
    try:
        import numba
        out['numba_threading_layer'] = numba.threading_layer()
    except Exception:
        pass
    return out


def in_subprocess(name, env=None, **kwargs):
    """Run benchmark function ``name`` in a fresh interpreter with extra environment ``env``
    (e.g. ``OPENBLAS_NUM_THREADS=1``, which must be set before numpy is imported).
    """
    import subprocess
    code = (f'import json, sys; sys.path.insert(0, {os.path.dirname(__file__)!r}); '
            f'import core; print("@@" + json.dumps(core.{name}(**{kwargs!r}), default=float))')
    full = dict(os.environ, **(env or {}))
    full['PYTHONPATH'] = ROOT + os.pathsep + full.get('PYTHONPATH', '')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=full, check=True).stdout
    return json.loads(out.split('@@', 1)[1])


def run_all(quick=False):
    res = {'machine': machine()}
    res.update(core_vs_baseline(duration=5.0 if quick else DURATION))
    res['core_steps_per_s_step_switching'] = core_steps_per_s(switching='step')[
        'core_steps_per_s']
    res.update(numpy_steps_per_s())
    res['speedup_vs_numpy'] = res['core_steps_per_s'] / res['numpy_steps_per_s']
    res.update(sweep(backend='threads'))
    proc = sweep(backend='processes', repeat=1 if quick else 2)
    res['sweep_wall_s_processes'] = proc['sweep_wall_s']
    res.update(sweep_serial_reference())
    res.update(db_times())
    one = {'OPENBLAS_NUM_THREADS': '1'}
    blas1 = in_subprocess('db_times', one)
    res['db_build_s_blas1'] = blas1['db_build_s']
    res['db_reload_s_blas1'] = blas1['db_reload_s']
    sw1 = in_subprocess('sweep', one, repeat=1 if quick else 3)
    res['sweep_db_build_s_blas1'] = sw1['sweep_db_build_s']
    res['sweep_wall_s_blas1'] = sw1['sweep_wall_s']
    res['sweep_total_s_blas1'] = sw1['sweep_total_s']
    res.update(step_cost_scaling(steps=5000 if quick else 30000))
    if not quick:
        res.update(baseline_tolerance_study())
    res['machine']['loadavg_1min_end'] = os.getloadavg()[0]
    return res


def _table(res):
    lines = []
    targets = {'core_steps_per_s': ('>=', 2e6), 'speedup_vs_baseline': ('>=', 100),
               'sweep_wall_s': ('<=', 2.0), 'db_reload_s': ('<=', 0.05)}
    for k, v in res.items():
        if isinstance(v, (list, dict)):
            continue
        mark = ''
        if k in targets:
            op, lim = targets[k]
            ok = v >= lim if op == '>=' else v <= lim
            mark = f'   target {op} {lim:g}: {"met" if ok else "NOT met"}'
        lines.append(f'{k:40s} {v:>14.6g}{mark}' if isinstance(v, float)
                     else f'{k:40s} {v!s:>14}{mark}')
    for k, v in res['machine'].items():
        lines.append(f'machine.{k:32s} {v!s:>14}')
    if 'step_cost_scaling' in res:
        lines.append('')
        lines.append(f'{"n":>5} {"ns/step step":>13} {"GFLOP/s":>8} {"ns/step event":>14} '
                     f'{"events":>7} {"ns/event":>9} {"burst: compiled":>16} {"numpy":>9}')
        for r in res['step_cost_scaling']:
            lines.append(f'{r["n"]:5d} {r["ns_per_step_step"]:13.0f} {r["gflops_step"]:8.2f} '
                         f'{r["ns_per_step_event"]:14.0f} {r["events"]:7d} '
                         f'{r["ns_per_event"]:9.0f} {r["ns_per_step_event_window"]:16.0f} '
                         f'{r["ns_per_step_numpy_event"]:9.0f}')
    if 'baseline_tolerance_study' in res:
        lines.append('')
        lines.append(f'solve_ivp {res.get("baseline_method", "DOP853")} tolerance study over '
                     f'{res["baseline_tolerance_duration_s"]} s:')
        for r in res['baseline_tolerance_study']:
            lines.append(f'  rtol {r["rtol"]:8.0e}  wall {r["wall_s"]:8.3f} s  '
                         f'steps/s {r["steps_per_s"]:10.0f}  rms diff beta {r["rms_diff_beta"]:.2e}'
                         f'  max {r["max_diff_beta"]:.2e}')
    return '\n'.join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--json', action='store_true', help='print JSON instead of a table')
    ap.add_argument('--quick', action='store_true', help='short baseline and scaling runs')
    args = ap.parse_args(argv)
    res = run_all(quick=args.quick)
    if args.json:
        print(json.dumps(res, indent=1, default=float))
    else:
        print(_table(res))
    return res


if __name__ == '__main__':
    main()
