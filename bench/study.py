"""Benchmark of studies (issue 17 A.5): cases per second of ``aeroservo-sim study`` against
``sweep`` (``response_sweep``) on the same cases, and the scaling from one Dask worker to two.

Cases: the Conner freeplay airfoil, 10 s each at dt = 1 ms, event switching, from the
sweep's default one-cycle flap oscillation (0.35 rad at 3 Hz), over a grid of ``N_DELTA``
freeplay half-widths (0.1 ... 3 deg) x ``N_SPEED`` airspeeds (0.1 ... 1.05 U_F): 10 000 by
default. All three are measured in the same run, one after the other:

* ``study`` on a LocalCluster of 2 worker processes (one thread each) and of 1;
* ``response_sweep`` (its compiled path: numba threads over both cores) once per freeplay
  value, over the same airspeeds, with the same initial disturbance.

Rates are cases per second of computing; the study's are taken after its cluster is up and
warm (a short freeplay study and a short turbulence study first: numba's cache, scipy.signal;
the start-up, 2-5 s, is reported apart). The CPU time the workers (or the sweep's
process) got is measured too: ``cpu_share`` is that time over wall time x processes (or
cores), which tells a slow run on a machine busy with other work from a slow program. The
rows of the study and of the sweep are compared: the same case gives the same regime and RMS
bit for bit. ``python bench/study.py [--cases N] [--json]``; ``--cases 1000`` for a quick run.

``--shipped`` measures instead (issue 26 item 6) the two shipped studies against the kernel they
run on, all in one run:

* the kernel baseline on one core, in this process: ``kernels.run`` alone on the README case
  of ``bench/core.py`` (the Conner airfoil at 17.447 m/s, 30 s, a 20 deg one-cycle flap
  oscillation; median of ``KERNEL_SAMPLES`` runs) and on ``KERNEL_CASES`` cases of the
  freeplay clearance study (input histories built outside the timing);
* where a freeplay case's time goes (:func:`case_parts`: sub-systems, input histories, kernel,
  outputs, summary, row; each part the best of ``PART_REPEATS`` runs, on ``PART_CASES``
  cases), in this process;
* ``config/studies/freeplay_clearance.yaml`` (1200 deterministic cases of 10 s) and
  ``config/studies/turbulence_monte_carlo.yaml`` (300 turbulence records of 10 s) on a
  LocalCluster of 2 workers, warm: cases/s, steps/s (the steps the rows report), CPU share
  and steps per second of worker CPU.

``--before DIR`` runs the same measurements on the package in DIR too (e.g. a ``git worktree``
of the last commit), each tree in its own process, alternating round by round.
``python bench/study.py --shipped --before /tmp/study_before --rounds 2 --json``.
"""
import argparse
import json
import os
import shutil
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# (--before: the package measured may come from another tree; the study files stay this one's)
SOURCE = os.environ.get('AEROSERVO_BENCH_SOURCE') or ROOT
if SOURCE not in sys.path:
    sys.path.insert(0, SOURCE)

# one BLAS thread, as in the study's workers: the kernel baseline and the parts of a case are
# measured in this process as a worker computes them
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import numpy as np  # noqa: E402

MODEL = os.path.join(ROOT, 'config', 'models', 'conner_freeplay.yaml')
SHIPPED = {'deterministic': os.path.join(ROOT, 'config', 'studies', 'freeplay_clearance.yaml'),
           'turbulence': os.path.join(ROOT, 'config', 'studies', 'turbulence_monte_carlo.yaml')}
KERNEL_SAMPLES = 15
KERNEL_CASES = 60
PART_CASES = 40
PART_REPEATS = 5


def study_data(n_delta, n_speed, duration=10.0):
    return {'name': 'bench', 'model': MODEL, 'duration': duration, 'dt': 1e-3,
            'outputs': ['beta'], 'seed': 1,
            'fixed': {'one_cycle.amplitude': 0.35, 'one_cycle.frequency': 3.0},
            'grid': {'delta0': {'start': 'radians(0.1)', 'stop': 'radians(3.0)',
                                'num': n_delta},
                     'speed_ratio': {'start': 0.1, 'stop': 1.05, 'num': n_speed}}}


# The workers are warmed by a short study of each kind: the freeplay cases load numba's cache,
# a turbulence case imports scipy.signal (its shaping filters), 0.35-0.45 s of a worker's CPU
# once, which would otherwise fall in the turbulence study's ~1.6 s (session 10).
WARM_TURBULENCE = {'name': 'warm_turbulence', 'model': MODEL, 'duration': 1.0, 'dt': 1e-3,
                   'outputs': ['beta'], 'seed': 1,
                   'fixed': {'turbulence.spectrum': 'dryden', 'turbulence.scale_length': 10.0,
                             'turbulence.intensity': 0.1, 'turbulence.seed': 3},
                   'grid': {'speed_ratio': [0.4, 0.6]}}


def _worker_cpu(client):
    """CPU seconds used so far by each worker process (user + system)."""
    def cpu():
        import psutil
        t = psutil.Process().cpu_times()
        return t.user + t.system
    return sum(client.run(cpu).values())


def run_study(spec, workers, folder, tag=''):
    """The study on a new LocalCluster of ``workers`` processes, reached by its address
    (the ``--scheduler`` path), warmed up first (numba's cache loaded in every worker).
    """
    from aeroservo_sim.study.engine import StudyEngine, make_client
    from aeroservo_sim.study.results import read_table
    from aeroservo_sim.study.spec import study_from_dict
    t0 = time.perf_counter()
    client, cluster = make_client(workers=workers)
    startup = time.perf_counter() - t0
    try:
        for i, data in enumerate((dict(study_data(2, 2), duration=1.0), WARM_TURBULENCE)):
            warm = study_from_dict(data, spec.source)
            StudyEngine(warm, os.path.join(folder, f'warm{i}_{workers}w{tag}'),
                        scheduler=cluster.scheduler_address).run()
        out = os.path.join(folder, f'study_{workers}w{tag}')
        cpu0 = _worker_cpu(client)
        report = StudyEngine(spec, out, scheduler=cluster.scheduler_address).run()
        cpu = _worker_cpu(client) - cpu0
    finally:
        client.close()
        cluster.close()
    assert report.complete and report.failed == 0, report.as_dict()
    return {'workers': workers, 'cases_per_s': report.rate, 'compute_s': report.compute_s,
            'startup_s': startup, 'worker_cpu_s': cpu,
            'cpu_share': cpu / (report.compute_s * workers),
            'cases_per_cpu_s': report.computed / cpu}, read_table(out)


def run_sweep(spec):
    """response_sweep over the same airspeeds, once per freeplay value (its compiled path,
    numba threads on every core), in this process.
    """
    from aeroservo_sim.analysis.sweep import response_sweep
    deltas = spec.variables['delta0'].values
    speeds = [r * spec.reference_speed for r in spec.variables['speed_ratio'].values]
    response_sweep(spec.model, speeds[:2], 1.0, spec.dt, 0.35, 3.0)        # warm
    rows = []
    c0 = os.times()
    t0 = time.perf_counter()
    for d in deltas:
        model = spec.model.with_parameters(delta0=d)
        for row in response_sweep(model, speeds, spec.duration, spec.dt, 0.35, 3.0):
            row['delta0'] = d
            rows.append(row)
    wall = time.perf_counter() - t0
    c1 = os.times()
    cpu = (c1.user - c0.user) + (c1.system - c0.system)
    n = os.cpu_count() or 1
    return {'cases_per_s': len(rows) / wall, 'wall_s': wall, 'cpu_s': cpu,
            'cpu_share': cpu / (wall * n), 'cases_per_cpu_s': len(rows) / cpu}, rows


def same_rows(a, b):
    """Two tables equal row by row (NaN equal to NaN)."""
    def key(v):
        return 'nan' if isinstance(v, float) and v != v else v
    return a.num_rows == b.num_rows and all(
        {k: key(v) for k, v in x.items()} == {k: key(v) for k, v in y.items()}
        for x, y in zip(a.to_pylist(), b.to_pylist()))


def compare(table, rows):
    """Cases where the study's row and the sweep's agree exactly (regime, RMS, frequency)."""
    same = 0
    t = table.to_pylist()
    for a, b in zip(t, rows):
        assert a['delta0'] == b['delta0'] and a['speed'] == b['speed']
        if a['regime'] == b['regime'] and a['frequency'] == b['frequency'] and \
                all(a[f'rms.{k}'] == v for k, v in b['rms'].items()):
            same += 1
    return same


def kernel_baseline(spec):
    """Steps per second of ``kernels.run`` alone on one core (see the module docstring)."""
    from aeroservo_sim.engine import kernels
    from aeroservo_sim.engine.simulate import input_rows, one_cycle_flap
    from aeroservo_sim.model.database import RuntimeDatabase
    from aeroservo_sim.study import runner
    from aeroservo_sim.study.cases import iter_cases
    model = spec.model
    db = RuntimeDatabase(model, 1e-3, speeds=[17.447])
    sub = db.get(17.447)
    n = 30000
    U = input_rows(model, [one_cycle_flap(model, np.radians(20.0), 3.0)], sub, n, 1e-3)
    x0 = np.zeros(sub.n_states)
    kernels.run(sub, x0, U[:10], 'event', model.limits)                # load numba's cache
    walls, cpus = [], []
    for _ in range(KERNEL_SAMPLES):
        c0, t0 = time.process_time(), time.perf_counter()
        kernels.run(sub, x0, U, 'event', model.limits)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    ctx = runner.StudyContext(spec.model, spec.duration, spec.dt, spec.switching,
                              spec.settle_time, list(spec.outputs), spec.seed)
    cases = list(iter_cases(spec))
    cases = cases[::max(1, len(cases) // KERNEL_CASES)][:KERNEL_CASES]
    nsteps = int(round(spec.duration / spec.dt))
    runs = []
    for case in cases:
        prep = runner._prepare(ctx, case)
        Uc = input_rows(prep.model, prep.disturbances, prep.sub, nsteps, spec.dt)
        runs.append((prep.sub, prep.x0, Uc, prep.model))
    steps = 0
    c0, t0 = time.process_time(), time.perf_counter()
    for sub_c, x0_c, Uc, m in runs:
        steps += kernels.run(sub_c, x0_c, Uc, spec.switching, m.limits, m.n)[3]
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {'core_case_steps_per_s': n / float(np.median(walls)),
            'core_case_steps_per_cpu_s': n / float(np.median(cpus)),
            'study_cases_steps_per_s': steps / wall, 'study_cases_steps_per_cpu_s': steps / cpu,
            'study_cases': len(runs), 'study_cases_cpu_share': cpu / wall}


def case_parts(spec, n_cases=PART_CASES, repeats=PART_REPEATS):
    """Where a freeplay case's time goes, in this process [ms per case]: each part of
    ``runner.run_cases``'s compiled path timed alone on ``n_cases`` cases of the study (spread
    over its grid), the best of ``repeats`` runs of each (a figure the machine's other load
    hardly moves), summed over the cases. Parts: the sub-systems of the case's airspeed and
    gap (``build_subsystems``), the input histories, the kernel (``kernels.run``), the
    outputs (``result_from_run``), the summary (``summarize``) and the rest of the row.
    """
    import inspect
    from aeroservo_sim.analysis.response import summarize
    from aeroservo_sim.engine import kernels
    from aeroservo_sim.engine import simulate as sim
    from aeroservo_sim.model.database import build_subsystems
    from aeroservo_sim.study import runner
    from aeroservo_sim.study.cases import iter_cases
    # (the instants' input history of the outputs, where the tree has it)
    instant = 'U_out' in inspect.signature(sim.result_from_run).parameters
    ctx = runner.StudyContext(spec.model, spec.duration, spec.dt, spec.switching,
                              spec.settle_time, list(spec.outputs), spec.seed)
    cases = list(iter_cases(spec))
    cases = cases[7::max(1, len(cases) // n_cases)][:n_cases]
    nsteps = int(round(spec.duration / spec.dt))
    runner.run_cases(ctx, cases[:2])                                   # numba's cache, plans
    best = {}

    def timed(part, f):
        t = float('inf')
        for _ in range(repeats):
            t0 = time.perf_counter()
            out = f()
            t = min(t, time.perf_counter() - t0)
        best[part] = best.get(part, 0.0) + t
        return out

    for case in cases:
        p = runner._prepare(ctx, case)
        timed('build_subsystems', lambda: build_subsystems(p.model, p.speed, spec.dt))
        rows = timed('inputs', lambda: [
            sim.input_rows(p.model, p.disturbances, p.sub, nsteps, spec.dt, extra=1,
                           **({'where': w} if instant else {}))
            for w in (('midpoint', 'instant') if instant else ('midpoint',))])
        out = timed('kernel', lambda: kernels.run(p.sub, p.x0, rows[0][:nsteps],
                                                  spec.switching, p.model.limits, p.model.n))
        res = timed('result_from_run', lambda: sim.result_from_run(
            p.model, p.sub, rows[0], out, spec.switching, p.speed, spec.dt, *rows[1:]))
        timed('summarize', lambda: summarize(res, spec.settle_time))
        timed('row', lambda: runner._row(ctx, p, res, 'compiled'))
    best['row'] -= best['summarize']                   # (the row's own work, beside it)
    out = {k: v / len(cases) * 1e3 for k, v in best.items()}
    out['total'] = sum(out.values())
    out['cases'] = len(cases)
    return out


def run_shipped(workers=2):
    """The kernel baseline, then both shipped studies on ``workers`` processes."""
    from aeroservo_sim.study.spec import load_study
    specs = {k: load_study(v) for k, v in SHIPPED.items()}
    out = {'source': SOURCE, 'loadavg_before': os.getloadavg(),
           'kernel': kernel_baseline(specs['deterministic']),
           'parts_ms_per_case': case_parts(specs['deterministic'])}
    folder = tempfile.mkdtemp(prefix='aeroservo_bench_shipped_')
    try:
        for name, spec in specs.items():
            res, table = run_study(spec, workers, folder, f'_{name}')
            steps = sum(table.column('steps').to_pylist())
            res.update({'cases': spec.n_cases, 'steps': steps,
                        'steps_per_s': steps / res['compute_s'],
                        'steps_per_worker_cpu_s': steps / res['worker_cpu_s']})
            out[name] = res
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    out['loadavg_after'] = os.getloadavg()
    kernel = out['kernel']['core_case_steps_per_s']
    det, turb = out['deterministic'], out['turbulence']
    out.update({'deterministic_vs_kernel_x_workers': det['steps_per_s'] / (kernel * workers),
                'turbulence_vs_deterministic_cases': turb['cases_per_s'] / det['cases_per_s']})
    return out


def _shipped_in(source, workers):
    """:func:`run_shipped` in a new process on the package of ``source`` (None: this one)."""
    import subprocess
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)
    if source:
        env['AEROSERVO_BENCH_SOURCE'] = os.path.abspath(source)
    cmd = [sys.executable, os.path.abspath(__file__), '--shipped', '--json',
           '--workers', str(workers)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def shipped_main(args):
    """``--shipped``: one measurement here, or (``--before``) rounds alternating two trees."""
    if not args.before:
        rounds = [run_shipped(args.workers) for _ in range(args.rounds)]
        out = rounds[0] if len(rounds) == 1 else {'rounds': rounds}
    else:
        pairs = []
        for _ in range(args.rounds):             # alternating: the machine's load wanders
            pairs.append({'before': _shipped_in(args.before, args.workers),
                          'after': _shipped_in(None, args.workers)})
        out = {'rounds': pairs}
        for tree in ('before', 'after'):
            rs = [p[tree] for p in pairs]
            out[tree] = {
                'kernel_core_case_steps_per_s': _median(rs, 'kernel', 'core_case_steps_per_s'),
                'kernel_study_cases_steps_per_s': _median(rs, 'kernel',
                                                          'study_cases_steps_per_s'),
                'deterministic_cases_per_s': _median(rs, 'deterministic', 'cases_per_s'),
                'deterministic_steps_per_s': _median(rs, 'deterministic', 'steps_per_s'),
                'deterministic_steps_per_worker_cpu_s': _median(
                    rs, 'deterministic', 'steps_per_worker_cpu_s'),
                'deterministic_cpu_share': _median(rs, 'deterministic', 'cpu_share'),
                'turbulence_cases_per_s': _median(rs, 'turbulence', 'cases_per_s'),
                'turbulence_cases_per_worker_cpu_s': _median(rs, 'turbulence',
                                                             'cases_per_cpu_s'),
                'turbulence_cpu_share': _median(rs, 'turbulence', 'cpu_share'),
                'deterministic_vs_kernel_x_workers': float(np.median(
                    [r['deterministic_vs_kernel_x_workers'] for r in rs])),
                'turbulence_vs_deterministic_cases': float(np.median(
                    [r['turbulence_vs_deterministic_cases'] for r in rs])),
                'parts_ms_per_case': {k: _median(rs, 'parts_ms_per_case', k)
                                      for k in rs[0]['parts_ms_per_case']}}
    out['workers'] = args.workers
    out['cpus'] = os.cpu_count()
    if args.json:
        print(json.dumps(out))
        return 0
    runs = [('this', r) for r in out.get('rounds', [out])] if not args.before else \
        [(tree, pair[tree]) for pair in out['rounds'] for tree in ('before', 'after')]
    for tree, r in runs:
        det, turb = r['deterministic'], r['turbulence']
        print(f"{tree:6s}: kernel {r['kernel']['core_case_steps_per_s']:.3g} steps/s on one "
              f"core; freeplay clearance {det['steps_per_s']:.3g} steps/s "
              f"({det['cases_per_s']:.1f} cases/s, CPU share {det['cpu_share']:.2f}) on "
              f"{args.workers} workers; turbulence Monte Carlo {turb['cases_per_s']:.1f} "
              f"cases/s (CPU share {turb['cpu_share']:.2f})")
        parts = r['parts_ms_per_case']
        print('        a freeplay case [ms, best of %d each]: ' % PART_REPEATS + ', '.join(
            f'{k} {v:.3f}' for k, v in parts.items() if k != 'cases'))
    return 0


def _median(rounds, group, key):
    return float(np.median([r[group][key] for r in rounds]))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--cases', type=int, default=10000,
                   help='about this many cases (a square grid; 10000)')
    p.add_argument('--rounds', type=int, default=1,
                   help='interleaved rounds of the three measurements (medians; 1)')
    p.add_argument('--json', action='store_true')
    p.add_argument('--shipped', action='store_true',
                   help='the two shipped studies against the kernel (see the docstring)')
    p.add_argument('--before', metavar='DIR',
                   help='with --shipped: also measure the package in DIR, alternating')
    p.add_argument('--workers', type=int, default=2,
                   help='with --shipped: LocalCluster processes (2)')
    args = p.parse_args(argv)
    if args.shipped:
        return shipped_main(args)
    from aeroservo_sim.study.spec import study_from_dict
    n = max(2, int(round(np.sqrt(args.cases))))
    spec = study_from_dict(study_data(n, n), os.path.join(ROOT, 'bench', 'study.yaml'))
    folder = tempfile.mkdtemp(prefix='aeroservo_bench_study_')
    rounds = []
    try:
        for r in range(args.rounds):             # interleaved: the machine's load wanders
            load0 = os.getloadavg()
            two, table = run_study(spec, 2, folder, f'_{r}')
            one, table1 = run_study(spec, 1, folder, f'_{r}')
            sweep, rows = run_sweep(spec)
            rounds.append({'study_2w': two, 'study_1w': one, 'sweep': sweep,
                           'loadavg_before': load0, 'loadavg_after': os.getloadavg(),
                           'scaling': two['cases_per_s'] / one['cases_per_s'],
                           'study_vs_sweep': two['cases_per_s'] / sweep['cases_per_s'],
                           'rows_equal_1w_2w': same_rows(table, table1),
                           'rows_equal_to_sweep': compare(table, rows)})
    finally:
        shutil.rmtree(folder, ignore_errors=True)

    def med(f):
        return float(np.median([f(x) for x in rounds]))
    out = {'cases': spec.n_cases, 'duration_s': spec.duration, 'dt': spec.dt,
           'cpus': os.cpu_count(), 'rounds': rounds,
           'study_2w_cases_per_s': med(lambda x: x['study_2w']['cases_per_s']),
           'study_1w_cases_per_s': med(lambda x: x['study_1w']['cases_per_s']),
           'sweep_cases_per_s': med(lambda x: x['sweep']['cases_per_s']),
           'scaling_1_to_2_workers': med(lambda x: x['scaling']),
           'study_2w_vs_sweep': med(lambda x: x['study_vs_sweep']),
           'cpu_share_2w': med(lambda x: x['study_2w']['cpu_share']),
           'cpu_share_1w': med(lambda x: x['study_1w']['cpu_share']),
           'rows_equal_1w_2w': all(x['rows_equal_1w_2w'] for x in rounds),
           'rows_equal_to_sweep': min(x['rows_equal_to_sweep'] for x in rounds)}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f'{spec.n_cases} cases of {spec.duration:g} s (Conner freeplay, dt = 1 ms), '
          f'{os.cpu_count()} cpus, {len(rounds)} interleaved rounds (medians)')
    for i, x in enumerate(rounds):
        t, o, w = x['study_2w'], x['study_1w'], x['sweep']
        print(f'round {i}: load {x["loadavg_before"][0]:.2f} -> {x["loadavg_after"][0]:.2f}; '
              f'study 2 workers {t["cases_per_s"]:.1f}/s (CPU share {t["cpu_share"]:.2f}), '
              f'1 worker {o["cases_per_s"]:.1f}/s ({o["cpu_share"]:.2f}), sweep '
              f'{w["cases_per_s"]:.1f}/s ({w["cpu_share"]:.2f}); scaling '
              f'{x["scaling"]:.2f}x, study/sweep {x["study_vs_sweep"]:.2f}x')
    print(f'study, 2 workers : {out["study_2w_cases_per_s"]:8.1f} cases/s')
    print(f'study, 1 worker  : {out["study_1w_cases_per_s"]:8.1f} cases/s')
    print(f'sweep (2 threads): {out["sweep_cases_per_s"]:8.1f} cases/s')
    print(f'scaling 1 -> 2 workers: {out["scaling_1_to_2_workers"]:.2f}x; study / sweep: '
          f'{out["study_2w_vs_sweep"]:.2f}x; rows equal to the sweep: '
          f'{out["rows_equal_to_sweep"]}/{spec.n_cases}; 1 vs 2 workers identical: '
          f'{out["rows_equal_1w_2w"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
