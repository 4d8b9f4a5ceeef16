"""Studies (issue 17 A): STUDY.yaml, cases, the worker task, the resumable Parquet table, the
Dask engine locally and on a scheduler with two ``dask worker`` processes, interruption and
resume, plots.

The reference for "the same results" is the study run on a LocalCluster; every other way of
running it (a scheduler file, a tcp address, a killed worker, Ctrl-C and a restart) must give
the identical table, row by row and bit by bit. The worker task itself is checked against the
project's one definition of a run (``simulate`` + ``summarize``).
"""
import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from aeroservo_sim.analysis.response import settled_slice
from aeroservo_sim.cli import main
from aeroservo_sim.study import cases as study_cases
from aeroservo_sim.study.spec import StudyError, load_study, study_from_dict

from aeroservo_sim.testing import CONNER, SOURCE_ROOT as ROOT, TEST_DATA as DATA

HAVE_ARROW = importlib.util.find_spec('pyarrow') is not None
HAVE_DASK = HAVE_ARROW and importlib.util.find_spec('distributed') is not None
needs_arrow = pytest.mark.skipif(not HAVE_ARROW, reason='needs pyarrow: pip install .[study]')
needs_dask = pytest.mark.skipif(not HAVE_DASK, reason='needs distributed and pyarrow: '
                                                      'pip install .[study]')
if HAVE_ARROW:
    import pyarrow as pa

BAD = os.path.join(DATA, 'bad_studies')
EXPECTED = json.load(open(os.path.join(BAD, 'expected.json')))
PY = sys.executable
ENV = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''),
           OPENBLAS_NUM_THREADS='1')

# The study that the engine tests run in every way: 2 freeplay gaps x 15 airspeeds x 6
# random samples (initial flap angle and a 1-cosine gust of random amplitude), 4 s each.
MIXED = {
    'name': 'mixed', 'model': CONNER, 'duration': 4.0, 'seed': 42,
    'outputs': ['beta', 'hinge_moment'],
    'fixed': {'gust.length': 2.0, 'gust.delay': 0.1},
    'grid': {'delta0': ['radians(1.0)', 'radians(2.12)'],
             'speed_ratio': {'start': 0.2, 'stop': 0.95, 'num': 15}},
    'random': {'samples': 6, 'variables': {'initial.beta': {'uniform': [0.0, 0.1]},
                                            'gust.amplitude': {'uniform': [0.0, 1.0]}}},
}
N_MIXED = 2 * 15 * 6


def write_study(folder, data, name='study.yaml'):
    import yaml
    path = os.path.join(str(folder), name)
    with open(path, 'w') as f:
        yaml.safe_dump(data, f)
    return path


def rows_equal(a, b):
    """Tables equal row by row (NaN equal to NaN), the same columns in the same order."""
    assert a.schema.names == b.schema.names
    ra, rb = a.to_pylist(), b.to_pylist()
    assert len(ra) == len(rb)
    for x, y in zip(ra, rb):
        for k in x:
            u, v = x[k], y[k]
            if isinstance(u, float) and isinstance(v, float) and math.isnan(u):
                assert math.isnan(v), (k, x['case_index'])
            else:
                assert u == v, (k, x['case_index'], u, v)
    return True


def cli(*args, timeout=120):
    return subprocess.run([PY, '-m', 'aeroservo_sim.cli', 'study', *args], env=ENV,
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout)


# ------------------------------------------------------------------------------------------
# the study file
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize('name, needle', EXPECTED['studies'])
def test_bad_study_file(capsys, tmp_path, name, needle):
    out = tmp_path / 'out'
    code = main(['study', os.path.join(BAD, name), '--out', str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert name in err and needle in err, err
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert not out.exists()                     # nothing started, nothing written


def test_bad_options(capsys, tmp_path):
    study = write_study(tmp_path, MIXED)
    with pytest.raises(SystemExit) as exc:
        main(['study', study, '--scheduler', 'localhost:8786'])
    assert exc.value.code == 2
    assert 'tcp://HOST:PORT' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(['study', study, '--workers', '0'])
    assert 'positive integer' in capsys.readouterr().err
    assert main(['study', study, '--scheduler-file', str(tmp_path / 'none.json')]) == 2
    assert 'no such scheduler file' in capsys.readouterr().err


def test_shipped_studies():
    fc = load_study(os.path.join(ROOT, 'config', 'studies', 'freeplay_clearance.yaml'))
    assert fc.n_cases == 30 * 40 and fc.samples == 0
    # speed_ratio is U / U_F of the nominal region: the validated 23.83 m/s
    assert fc.reference_speed == pytest.approx(23.83, abs=0.01)
    assert fc.variables['delta0'].values[0] == pytest.approx(np.radians(0.1))
    mc = load_study(os.path.join(ROOT, 'config', 'studies', 'turbulence_monte_carlo.yaml'))
    assert mc.n_cases == 300 and mc.grid_size == 3
    assert [v.name for v in mc.random] == ['turbulence.intensity', 'turbulence.seed']


def test_dry_run_json(capsys, tmp_path):
    assert main(['study', write_study(tmp_path, MIXED), '--dry-run', '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['cases'] == N_MIXED and info['grid_points'] == 30 and info['samples'] == 6


# ------------------------------------------------------------------------------------------
# cases
# ------------------------------------------------------------------------------------------
def test_case_order_and_resolution(conner):
    spec = study_from_dict(dict(MIXED), 'mixed.yaml')
    cs = list(study_cases.iter_cases(spec))
    assert len(cs) == N_MIXED == len({c['case_id'] for c in cs})
    assert [c['case_index'] for c in cs] == list(range(N_MIXED))
    # model parameters outermost, the samples of a grid point innermost
    assert all(c['inputs']['delta0'] == np.radians(1.0) for c in cs[:N_MIXED // 2])
    assert all(c['inputs']['delta0'] == np.radians(2.12) for c in cs[N_MIXED // 2:])
    assert [c['sample_index'] for c in cs[:8]] == list(range(6)) + [0, 1]
    first = [c for c in cs if c['sample_index'] == 0][:15]
    ratios = [c['inputs']['speed_ratio'] for c in first]
    assert ratios == pytest.approx(np.linspace(0.2, 0.95, 15), abs=1e-15)
    for c in cs[:20]:
        assert c['inputs']['speed'] == c['inputs']['speed_ratio'] * spec.reference_speed
        assert 0 <= c['inputs']['initial.beta'] < 0.1
    assert list(cs[0]['inputs']) == study_cases.input_columns(spec)


def test_case_ids_and_draws_are_stable():
    a = study_from_dict(dict(MIXED), 'a.yaml')
    b = study_from_dict(dict(MIXED), 'b.yaml')           # another file, the same study
    ids = [c['case_id'] for c in study_cases.iter_cases(a)]
    assert ids == [c['case_id'] for c in study_cases.iter_cases(b)]
    # more samples and another grid point keep the earlier cases' draws (and ids)
    more = dict(MIXED, random=dict(MIXED['random'], samples=9))
    c = study_from_dict(more, 'c.yaml')
    old = {x['case_id']: x['inputs'] for x in study_cases.iter_cases(a)}
    new = {x['case_id']: x['inputs'] for x in study_cases.iter_cases(c)}
    assert set(old) <= set(new) and all(new[k] == v for k, v in old.items())
    # another seed draws other values; another duration makes other cases
    d = study_from_dict(dict(MIXED, seed=43), 'd.yaml')
    assert study_cases.case_at(d, 0)['inputs']['initial.beta'] != \
        study_cases.case_at(a, 0)['inputs']['initial.beta']
    e = study_from_dict(dict(MIXED, duration=5.0), 'e.yaml')
    assert study_cases.case_at(e, 0)['inputs'] == study_cases.case_at(a, 0)['inputs']
    assert study_cases.case_at(e, 0)['case_id'] != ids[0]


# ------------------------------------------------------------------------------------------
# the worker task against the project's one definition of a run
# ------------------------------------------------------------------------------------------
def _context(spec):
    from aeroservo_sim.study.runner import StudyContext
    return StudyContext(spec.model, spec.duration, spec.dt, spec.switching, spec.settle_time,
                        list(spec.outputs), spec.seed, dict(spec.controllers))


def _oracle(spec, case, base_dir):
    """Simulate + summarize of one case, built by hand from its inputs."""
    from aeroservo_sim.analysis.response import summarize
    from aeroservo_sim.engine.controllers import load_controller
    from aeroservo_sim.engine.disturbances import OneMinusCosineGust, Turbulence
    from aeroservo_sim.engine.simulate import one_cycle_flap, simulate
    from aeroservo_sim.model.schema import load_model
    x = case['inputs']
    params = {k: x[k] for k in ('delta0', 'K_beta') if k in x}
    model = load_model(CONNER, parameters=params or None)
    u = x['speed']
    dist = []
    if 'one_cycle.amplitude' in x:
        dist.append(one_cycle_flap(model, x['one_cycle.amplitude'],
                                   x.get('one_cycle.frequency', 3.0)))
    if 'gust.amplitude' in x:
        dist.append(OneMinusCosineGust(x['gust.amplitude'], x['gust.length'], u,
                                       x.get('gust.delay', 0.0)))
    if 'turbulence.seed' in x:
        dist.append(Turbulence(x['turbulence.spectrum'], x['turbulence.intensity'],
                               x['turbulence.scale_length'], u, spec.dt,
                               x['turbulence.seed']))
    ctrl = None
    if 'controller' in x:
        name = x['controller']
        ctrl = load_controller(name if name == 'zero' else os.path.join(base_dir, name), 4, 1,
                               spec.dt)
    init = {k[8:]: v for k, v in x.items() if k.startswith('initial.')}
    res = simulate(model, u, spec.duration, spec.dt, initial=init, disturbances=dist,
                   controller=ctrl)
    return model, res, summarize(res, spec.settle_time)


def test_run_cases_equal_simulate(tmp_path):
    from aeroservo_sim.study.runner import run_cases
    (tmp_path / 'gain.yaml').write_text('type: gain\nG: [[0.0, -0.5, 0.0, 0.0]]\n')
    data = {'name': 'oracle', 'model': CONNER, 'duration': 2.0, 'seed': 3,
            'outputs': ['beta', 'hinge_moment'],
            'fixed': {'turbulence.spectrum': 'von_karman', 'turbulence.scale_length': 5.0,
                      'one_cycle.amplitude': 0.2},
            'grid': {'K_beta': [3.9, 2.0], 'speed': [8.0, 17.447]},
            'random': {'samples': 2, 'variables': {
                'turbulence.intensity': {'uniform': [0.1, 1.0]},
                'turbulence.seed': {'integers': [0, 1000]},
                'initial.alpha_dot': {'normal': [0.0, 0.1]}}}}
    spec = load_study(write_study(tmp_path, data))
    closed = dict(data, grid={'K_beta': [2.0], 'speed': [17.447],
                              'controller': ['zero', 'gain.yaml']})
    spec_c = load_study(write_study(tmp_path, closed, 'closed.yaml'))
    cs, cs_c = list(study_cases.iter_cases(spec)), list(study_cases.iter_cases(spec_c))
    rows = run_cases(_context(spec), cs) + run_cases(_context(spec_c), cs_c)
    assert len(rows) == 12
    for case, row in zip(cs + cs_c, rows):
        model, res, s = _oracle(spec, case, str(tmp_path))
        assert row['status'] == res.status == 'ok'
        assert row['regime'] == s.regime and row['frequency'] == s.frequency
        assert row['rms.beta'] == s.rms['beta'] and row['rms.h'] == s.rms['h']
        assert row['region_switches'] == s.region_switches and row['events'] == res.events
        beta = res.y[:, res.outputs.index('beta')]
        assert row['peak.beta'] == np.max(np.abs(beta))
        assert row['model_hash'] == model.content_hash
        assert row['backend'] == ('numpy' if 'controller' in case['inputs'] else 'compiled')
    assert rows[0]['model_hash'] != rows[-1]['model_hash']        # K_beta 3.9 and 2.0
    assert rows[-1]['rms.beta'] != rows[-2]['rms.beta']            # the gain acts


def test_freeplay_rows_are_simulate_and_summarize_column_by_column(tmp_path):
    # the shipped freeplay clearance study's kind of case (one-cycle flap, event switching,
    # every regime on the grid: decay, harmonic and periodic LCO, chaos, divergence): every
    # summary column of the worker's row is that of simulate + summarize, bit for bit
    from aeroservo_sim.study.runner import run_cases, summary_columns
    data = {'name': 'freeplay', 'model': CONNER, 'duration': 6.0, 'seed': 5,
            'switching': 'event', 'outputs': ['beta', 'alpha', 'hinge_moment'],
            'reference_speed': 'flutter',
            'fixed': {'one_cycle.amplitude': 0.35, 'one_cycle.frequency': 3.0},
            'grid': {'delta0': ['radians(0.1)', 'radians(1.0)', 'radians(3.0)'],
                     'speed_ratio': [0.3, 0.59, 0.83, 0.96, 1.05]}}
    spec = load_study(write_study(tmp_path, data))
    cases = list(study_cases.iter_cases(spec))
    rows = run_cases(_context(spec), cases)
    assert len({r['regime'] for r in rows}) >= 3
    names = [name for name, _ in summary_columns(spec.model, spec.outputs)]
    for case, row in zip(cases, rows):
        model, res, s = _oracle(spec, case, str(tmp_path))
        sl = settled_slice(res.t, spec.settle_time)
        want = {'regime': s.regime, 'status': s.status, 'error': None, 'frequency': s.frequency,
                'region_switches': s.region_switches, 'events': res.events,
                'steps': s.steps, 'diverged_at': res.diverged_at,
                'settle_time': s.settle_time, 'harmonic_fraction': s.harmonic_fraction,
                'periodic_misfit': s.periodic_misfit}
        want.update({f'rms.{k}': v for k, v in s.rms.items()})
        for name in spec.outputs:
            y = res.y[:, res.outputs.index(name)]
            want[f'peak.{name}'] = float(np.max(np.abs(y)))
            want[f'amplitude.{name}'] = float(0.5 * (y[sl].max() - y[sl].min()))
        assert sorted(want) == sorted(names)
        for name in names:
            assert repr(row[name]) == repr(want[name]), (name, case['inputs'])
        assert row['backend'] == 'compiled'


def test_database_once_per_variant_and_speed():
    from aeroservo_sim.study import runner
    data = {'model': CONNER, 'duration': 0.5,
            'grid': {'delta0': [0.02, 0.03], 'speed': [9.0],
                     'initial.beta': [0.01, 0.05, 0.1]}}
    spec = study_from_dict(data, 'db.yaml')
    runner._DATABASES.clear()
    runner._VARIANTS.clear()
    rows = runner.run_cases(_context(spec), list(study_cases.iter_cases(spec)))
    assert len(rows) == 6 and all(r['status'] == 'ok' for r in rows)
    assert len(runner._VARIANTS) == 2 and len(runner._DATABASES) == 2
    assert all(db.speeds == [9.0] for db in runner._DATABASES.values())


def test_a_refused_case_is_a_row_not_a_crash():
    from aeroservo_sim.study.runner import run_cases
    data = {'model': CONNER, 'duration': 0.5, 'grid': {'delta0': [-0.01, 0.03],
                                                       'speed': [9.0]}}
    spec = study_from_dict(data, 'err.yaml')
    bad, good = run_cases(_context(spec), list(study_cases.iter_cases(spec)))
    assert bad['status'] == 'error' and 'breakpoints' in bad['error']
    assert good['status'] == 'ok' and good['regime'] in ('rest', 'decay', 'periodic_lco',
                                                         'harmonic_lco', 'chaotic')


# ------------------------------------------------------------------------------------------
# the results store
# ------------------------------------------------------------------------------------------
def _rows(spec, n):
    from aeroservo_sim.study.runner import run_cases
    return run_cases(_context(spec), list(study_cases.iter_cases(spec, 0, n)))


@needs_arrow
def test_store_resume_and_damage(tmp_path):
    from aeroservo_sim.study.results import ResultStore
    spec = study_from_dict(dict(MIXED, duration=0.5), 'store.yaml')
    rows = _rows(spec, 6)
    store = ResultStore(tmp_path / 'out', spec)
    p1 = store.write_part(rows[:3])
    p2 = store.write_part(rows[3:])
    store.write_part(rows[:1])                         # a duplicate (a task run twice)
    (tmp_path / 'out' / 'parts' / '.part-x.parquet.1234.tmp').write_bytes(b'half a file')
    again = ResultStore(tmp_path / 'out', spec)
    assert again.done_ids() == {r['case_id'] for r in rows}
    assert not any(n.endswith('.tmp') for n in os.listdir(tmp_path / 'out' / 'parts'))
    t = again.table()
    assert t.num_rows == 6 and t.column('case_index').to_pylist() == list(range(6))
    # a damaged part is set aside (kept, never used): its cases count as missing
    with open(p2, 'r+b') as f:
        f.seek(20)
        f.write(b'\0' * 64)
    third = ResultStore(tmp_path / 'out', spec)
    assert third.done_ids() == {r['case_id'] for r in rows[:3]}
    assert third.set_aside == [p2 + '.bad'] and os.path.exists(p2 + '.bad')
    assert os.path.exists(p1)


@needs_dask
def test_store_refuses_another_study(tmp_path, capsys):
    from aeroservo_sim.study.results import ResultStore
    spec = study_from_dict(dict(MIXED, duration=0.5), 'one.yaml')
    ResultStore(tmp_path / 'out', spec)
    other = study_from_dict(dict(MIXED, duration=0.6), 'two.yaml')
    with pytest.raises(StudyError) as exc:
        ResultStore(tmp_path / 'out', other)
    assert 'study.json' in str(exc.value) and 'settings.duration' in str(exc.value)
    study = write_study(tmp_path, dict(MIXED, duration=0.6))
    assert main(['study', study, '--out', str(tmp_path / 'out'), '--quiet']) == 2
    assert 'settings differ: duration' in capsys.readouterr().err


# ------------------------------------------------------------------------------------------
# the engine: LocalCluster, a scheduler with two dask worker processes, interruptions
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def local_run(tmp_path_factory):
    """The mixed study on a LocalCluster of two worker processes: the reference table."""
    from aeroservo_sim.study.engine import StudyEngine
    from aeroservo_sim.study.results import read_table
    folder = tmp_path_factory.mktemp('local')
    spec = load_study(write_study(folder, MIXED))
    report = StudyEngine(spec, folder / 'out', workers=2).run()
    return spec, report, read_table(str(folder / 'out'))


@pytest.mark.cluster
@needs_dask
def test_local_cluster(local_run):
    from aeroservo_sim.study.runner import run_cases
    spec, report, table = local_run
    assert report.complete and report.computed == N_MIXED and report.workers == 2
    assert table.num_rows == N_MIXED and report.failed == 0
    assert table.column('case_index').to_pylist() == list(range(N_MIXED))
    regimes = set(table.column('regime').to_pylist())
    assert {'decay', 'harmonic_lco'} <= regimes           # the map spans both sides
    # rows computed on the cluster equal the worker task run here, in another batching
    sample = list(study_cases.iter_cases(spec))[::37]
    here = pa.Table.from_pylist(run_cases(_context(spec), sample), schema=table.schema)
    picked = table.take([c['case_index'] for c in sample])
    assert rows_equal(picked, here)
    meta = table.schema.metadata
    assert meta[b'aeroservo_study.complete'] == b'true'
    import distributed
    assert json.loads(meta[b'aeroservo_study.versions'])['distributed'] == \
        distributed.__version__
    assert set(table.column('seed').to_pylist()) == {42}


@pytest.mark.cluster
@needs_dask
def test_second_run_computes_nothing(local_run, tmp_path):
    from aeroservo_sim.study.engine import StudyEngine
    spec, report, table = local_run
    again = StudyEngine(spec, report.out, workers=1).run()
    assert (again.reused, again.computed, again.missing) == (N_MIXED, 0, 0)


@pytest.mark.cluster
@needs_dask
def test_local_workers_keep_freed_memory():
    # Dask spawns workers with MALLOC_TRIM_THRESHOLD_=65536, which fixes glibc's mmap
    # threshold at 128 KiB: every array of a case then faults in afresh (1.5x the CPU time
    # per case). The LocalCluster's workers get both thresholds raised, Dask's other
    # variables kept, and the client's own Dask configuration is left as it was.
    import dask
    import distributed  # noqa: F401 - (registers its configuration defaults)
    from aeroservo_sim.study import engine
    # They also run without Dask's statistical profiler and with slower housekeeping timers
    # (engine.WORKER_CONFIG), which the client's configuration does not keep either.
    before = dask.config.get('distributed.nanny.pre-spawn-environ')
    kept = {k: dask.config.get(k) for k in engine.WORKER_CONFIG}
    client, cluster = engine.make_client(workers=1)
    try:
        got = client.run(lambda: {k: os.environ.get(k) for k in (
            'MALLOC_MMAP_THRESHOLD_', 'MALLOC_TRIM_THRESHOLD_', 'OMP_NUM_THREADS')})
        config = client.run(lambda: {k: dask.config.get(k) for k in engine.WORKER_CONFIG})
    finally:
        client.close()
        cluster.close()
    (env,) = got.values()
    assert env == {'MALLOC_MMAP_THRESHOLD_': str(engine.MALLOC_MMAP_THRESHOLD),
                   'MALLOC_TRIM_THRESHOLD_': str(engine.MALLOC_TRIM_THRESHOLD),
                   'OMP_NUM_THREADS': '1'}
    assert list(config.values()) == [engine.WORKER_CONFIG]
    assert dask.config.get('distributed.nanny.pre-spawn-environ') == before
    assert {k: dask.config.get(k) for k in engine.WORKER_CONFIG} == kept


@pytest.fixture(scope='module')
def dask_cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes (no nanny: a killed worker stays
    dead), started from the command line as on a cluster.
    """
    folder = tmp_path_factory.mktemp('cluster')
    sched_file = str(folder / 'scheduler.json')
    dask = os.path.join(os.path.dirname(PY), 'dask')
    procs = [subprocess.Popen([dask, 'scheduler', '--scheduler-file', sched_file,
                               '--port', '0', '--no-dashboard', '--host', '127.0.0.1'],
                              env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(300):
            if os.path.exists(sched_file) and os.path.getsize(sched_file) > 0:
                break
            time.sleep(0.05)
        for _ in range(2):
            procs.append(subprocess.Popen(
                [dask, 'worker', '--scheduler-file', sched_file, '--nthreads', '1',
                 '--no-nanny', '--no-dashboard', '--host', '127.0.0.1'],
                env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client
        with Client(scheduler_file=sched_file, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
            address = c.scheduler.address
        yield sched_file, address, procs
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.mark.cluster
@needs_dask
def test_cluster_by_address(local_run, dask_cluster, tmp_path):
    from aeroservo_sim.study.results import read_table
    _, address, _ = dask_cluster
    study = write_study(tmp_path, MIXED)
    r = cli(study, '--scheduler', address, '--out', str(tmp_path / 'out'), '--json')
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info['computed'] == N_MIXED and info['workers'] == 2
    table = read_table(str(tmp_path / 'out'))
    assert sum(info['regimes'].values()) == N_MIXED
    assert info['regimes']['decay'] == table.column('regime').to_pylist().count('decay')
    assert rows_equal(read_table(str(tmp_path / 'out')), local_run[2])


@pytest.mark.cluster
@needs_dask
def test_cluster_worker_killed_mid_study(local_run, dask_cluster, tmp_path):
    from aeroservo_sim.study.results import read_table
    sched_file, _, procs = dask_cluster
    victim = procs[1]
    study = write_study(tmp_path, MIXED)
    parts = tmp_path / 'out' / 'parts'
    run = subprocess.Popen([PY, '-m', 'aeroservo_sim.cli', 'study', study, '--scheduler-file',
                            sched_file, '--out', str(tmp_path / 'out'), '--batch', '2',
                            '--flush', '0.05', '--json'], env=ENV, cwd=ROOT,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (parts.exists() and any(n.endswith('.parquet') for n in os.listdir(parts))):
        assert time.monotonic() < deadline and run.poll() is None
        time.sleep(0.01)
    assert victim.poll() is None
    victim.send_signal(signal.SIGKILL)                  # mid-study: the table is not done
    stored_then = len(os.listdir(parts))
    out, err = run.communicate(timeout=120)
    assert run.returncode == 0, err
    info = json.loads(out)
    assert info['complete'] and info['computed'] == N_MIXED and info['missing'] == 0
    assert stored_then < len(os.listdir(parts))          # it went on after the kill
    assert victim.wait(timeout=5) == -signal.SIGKILL
    assert rows_equal(read_table(str(tmp_path / 'out')), local_run[2])


@pytest.mark.process
@pytest.mark.cluster
@needs_dask
@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM], ids=['ctrl-c', 'sigterm'])
def test_interrupt_and_resume(local_run, tmp_path, stop):
    from aeroservo_sim.study.results import read_table
    study = write_study(tmp_path, MIXED)
    out = tmp_path / 'out'
    parts = out / 'parts'
    args = [PY, '-m', 'aeroservo_sim.cli', 'study', study, '--out', str(out), '--workers',
            '2', '--batch', '2', '--flush', '0.05']
    run = subprocess.Popen(args, env=ENV, cwd=ROOT, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (parts.exists() and len([n for n in os.listdir(parts)
                                       if n.endswith('.parquet')]) >= 2):
        assert time.monotonic() < deadline and run.poll() is None
        time.sleep(0.01)
    run.send_signal(stop)                               # Ctrl-C, or a batch system's stop
    _, err = run.communicate(timeout=60)
    assert run.returncode == 130, err
    assert 'run the same command again' in err and 'Traceback' not in err
    first = {n: (parts / n).read_bytes() for n in os.listdir(parts)}
    partial = read_table(str(out))
    assert 0 < partial.num_rows < N_MIXED
    assert partial.schema.metadata[b'aeroservo_study.complete'] == b'false'
    r = subprocess.run(args + ['--json'], env=ENV, cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info['reused'] == partial.num_rows and info['computed'] == N_MIXED - partial.num_rows
    for n, data in first.items():                        # nothing written was lost or changed
        assert (parts / n).read_bytes() == data
    assert rows_equal(read_table(str(out)), local_run[2])


# ------------------------------------------------------------------------------------------
# plots and progress
# ------------------------------------------------------------------------------------------
@needs_arrow
def test_map_cells_worst_case():
    from aeroservo_sim.study.plots import SEVERITY, map_cells
    t = pa.table({'x': [1.0, 1.0, 2.0, 2.0, 1.0], 'y': [5.0, 5.0, 5.0, 6.0, 6.0],
                  'regime': ['decay', 'chaotic', 'divergent', 'error', 'harmonic_lco'],
                  'amplitude.b': [0.1, 0.3, 9.0, float('nan'), 0.2]})
    xs, ys, sev, amp = map_cells(t, 'x', 'y', 'amplitude.b')
    assert xs.tolist() == [1.0, 2.0] and ys.tolist() == [5.0, 6.0]
    assert sev[0, 0] == SEVERITY.index('chaotic') and amp[0, 0] == 0.3
    assert sev[0, 1] == SEVERITY.index('divergent') and np.isnan(amp[0, 1])
    assert sev[1, 1] == len(SEVERITY)                      # only an error
    assert sev[1, 0] == SEVERITY.index('harmonic_lco')


def test_exceedance():
    from aeroservo_sim.study.plots import exceedance
    levels, prob = exceedance([3.0, 1.0, float('nan'), 2.0, 4.0])
    assert levels.tolist() == [1.0, 2.0, 3.0, 4.0]
    assert prob.tolist() == [1.0, 0.75, 0.5, 0.25]


@pytest.mark.cluster
@needs_dask
def test_study_figures(local_run, tmp_path):
    from aeroservo_sim.study.plots import study_figure
    spec, _, table = local_run
    cells = study_figure(table, spec, str(tmp_path / 'map.png'))
    # stability map over speed_ratio x delta0 (the two numeric grid axes) ...
    assert cells['x'].size == 15 and cells['y'].size == 2
    assert (cells['severity'] >= 0).all()
    assert np.nanmax(cells['amplitude']) == pytest.approx(
        max(a for a, r in zip(table.column('amplitude.beta').to_pylist(),
                              table.column('regime').to_pylist()) if r != 'divergent'))
    spec.plot = {'kind': 'exceedance', 'outputs': ['beta'], 'by': 'delta0'}
    curves = study_figure(table, spec, str(tmp_path / 'exc.png'))
    assert sorted(g for _, g in curves) == sorted(set(table.column('delta0').to_pylist()))
    assert sum(c[0].size for c in curves.values()) == N_MIXED
    from matplotlib.image import imread
    assert imread(str(tmp_path / 'map.png')).shape[1] > 1000


def test_progress_line():
    import io
    from aeroservo_sim.study.progress import ProgressBar, format_seconds
    bar = ProgressBar('s', reused=100, stream=io.StringIO())
    text = bar.line(stored=600, total=1100, computed=500, elapsed=5.0)
    assert '600/1100 (100 resumed)' in text and '100.0 cases/s' in text and 'ETA 5s' in text
    assert format_seconds(3725) == '1h02m' and format_seconds(65) == '1m05s'
    assert format_seconds(None) == '--'
