"""The bad-input corpus (test/data/bad): every malformed file gives a message that names the
file and the field, exit status 2 from the CLI, no traceback, and no partial output; and every
case does so in one line, within seconds and under a 2 GB address-space limit (issue 14: no
hang, no unbounded memory).
"""
import json
import os
import resource
import shutil
import subprocess
import sys

import numpy as np
import pytest

from aeroservo_sim.cli import main
from aeroservo_sim.model.database import RuntimeDatabase
from aeroservo_sim.inputs.errors import DatabaseError, InputError

from aeroservo_sim.testing import CONNER, SOURCE_ROOT, TEST_DATA as DATA

BAD = os.path.join(DATA, 'bad')
#: The line a controller file naming a class prints before its module is imported.
NOTE = 'aeroservo-sim: note: the controller file '

EXPECTED = json.load(open(os.path.join(BAD, 'expected.json')))


def run_cli(capsys, *args):
    code = main(list(args))
    err = capsys.readouterr().err
    return code, err


@pytest.mark.parametrize('name, needle', EXPECTED['models'])
def test_bad_model(capsys, tmp_path, name, needle):
    path = os.path.join(BAD, name)
    out = tmp_path / 'run.csv'
    code, err = run_cli(capsys, 'simulate', '--model', path, '--speed', '10', '--duration',
                        '0.01', '--out', str(out))
    assert code == 2
    assert name in err                        # the file
    assert needle in err                      # the field / what is wrong
    assert 'Traceback' not in err
    assert not out.exists() and os.listdir(tmp_path) == []


@pytest.mark.parametrize('name, needle', EXPECTED['controllers'])
def test_bad_controller(capsys, tmp_path, monkeypatch, name, needle):
    monkeypatch.syspath_prepend(DATA)          # user_law, for the class controllers
    path = os.path.join(BAD, name)
    code, err = run_cli(capsys, 'simulate', '--model', CONNER, '--speed', '10',
                        '--duration', '0.01', '--controller', path)
    # a file that loads but whose law fails when it runs is the law's failure: exit 1
    assert code == (1 if 'failed at step' in needle else 2)
    assert name in err and needle.replace(name, path) in err, err
    assert 'Traceback' not in err


@pytest.mark.parametrize('name, needle', EXPECTED['parameters'])
def test_bad_parameter_file(capsys, tmp_path, name, needle):
    path = os.path.join(BAD, name)
    code, err = run_cli(capsys, 'run', '--params', path, '--record', str(tmp_path / 'bag'))
    assert code == 2
    assert name in err and needle in err, err
    assert 'Traceback' not in err
    assert not (tmp_path / 'bag').exists()        # nothing started, nothing written


def test_shipped_parameter_file_is_valid():
    from aeroservo_sim.graph.launcher import check_params_file
    from aeroservo_sim.testing import SOURCE_ROOT as ROOT
    check_params_file(os.path.join(ROOT, 'config', 'aeroservo_sim.yaml'))


def test_corpus_is_large_enough():
    assert sum(len(v) for v in EXPECTED.values()) >= 120
    # every file of the folder is a case (or a table, array or generator a case uses)
    named = {c[0] for v in EXPECTED.values() for c in v if isinstance(c[0], str)}
    for name in os.listdir(BAD):
        if name.startswith(('model_', 'ctrl_', 'params_', 'db_')):
            assert name in named, f'{name} has no expected message in expected.json'


# -- the generated cases: too large to keep in the repository ----------------------------------
def _generate(name, folder):
    """The path of generated case ``name`` (written into ``folder``)."""
    if name.startswith('/'):
        return name                                     # /dev/zero as it is
    path = os.path.join(str(folder), name)
    with open(path, 'wb') as f:
        if name == 'model_245mb.yaml':                  # a 245 MB matrix (sparse on disk)
            f.write(b'coordinates: [{name: q}]\nstructure:\n  K: [[')
            f.truncate(245 * 2 ** 20)
        elif name == 'model_260k_values.yaml':          # 520 kB of YAML, 260 000 values
            f.write(b'coordinates: [' + b','.join([b'0'] * 260_000) + b']\n')
        elif name == 'ctrl_17mb.yaml':
            f.write(b'type: gain\nG: [[')
            f.truncate(17 * 2 ** 20)
        elif name == 'params_2mb.yaml':
            f.write(b'plant_node:\n  ros__parameters:\n    model: "')
            f.truncate(2 * 2 ** 20)
        else:
            raise AssertionError(name)
    return path


def _args(kind, path, tmp):
    """The command line of one case (an offline verb: nothing is started)."""
    if kind == 'ctrl':
        return ['simulate', '--model', CONNER, '--speed', '10', '--duration', '0.01',
                '--controller', path]
    if kind == 'params':
        return ['run', '--params', path, '--record', os.path.join(str(tmp), 'bag')]
    return ['simulate', '--model', path, '--speed', '10', '--duration', '0.01', '--out',
            os.path.join(str(tmp), 'run.csv')]


def _kind(name):
    return name.split('_')[0] if not name.startswith('/') else 'model'


@pytest.mark.parametrize('name, needle', EXPECTED['generated'])
def test_generated_case(capsys, tmp_path, name, needle):
    path = _generate(name, tmp_path)
    code, err = run_cli(capsys, *_args(_kind(name), path, tmp_path))
    assert code == 2, err
    assert path in err and needle in err, err
    assert 'Traceback' not in err
    assert sorted(os.listdir(tmp_path)) == ([] if path.startswith('/dev') else [name])


#: The verbs that take ``--model`` (an options case of another verb is given as it is).
_MODEL_VERBS = ('flutter', 'simulate', 'sweep', 'run')


def _option_args(args):
    """``args`` of an options case, with the shipped model for a verb that takes one."""
    if args[0] not in _MODEL_VERBS:
        return list(args)
    return [args[0], '--model', CONNER, *args[1:]]


@pytest.mark.parametrize('args, needle', EXPECTED['options'])
def test_bad_option(capsys, monkeypatch, args, needle):
    monkeypatch.syspath_prepend(DATA)
    try:
        code, err = run_cli(capsys, *_option_args(args))
    except SystemExit as exc:                # argparse: one line, exit status 2
        code, err = exc.code, capsys.readouterr().err
    assert code == (1 if 'failed at step' in needle else 2), err
    assert needle in err, err
    assert 'Traceback' not in err and len(err.strip().splitlines()) == 1, err


# -- every case bounded: one line, exit 2, seconds, < 2 GB --------------------------------------
_GUARDED_RUNNER = r"""
import contextlib, io, json, signal, sys, time
from aeroservo_sim.cli import main
results = []
for case in json.load(sys.stdin):
    print('START', case['id'], file=sys.__stderr__, flush=True)
    signal.alarm(CASE_SECONDS)         # a hang (even inside C) ends the process: SIGALRM
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(case['args'])
        except SystemExit as exc:
            code = exc.code
        except BaseException as exc:          # reported, not raised: the test names the case
            code, _ = 'raised', err.write(f'Traceback: {type(exc).__name__}: {exc}')
    signal.alarm(0)
    results.append({'id': case['id'], 'code': code, 'err': err.getvalue(),
                    'seconds': time.perf_counter() - t0})
print(json.dumps(results))
"""
ADDRESS_SPACE = 2 * 2 ** 30
CASE_SECONDS = 30


def _all_cases(tmp):
    cases = []
    for section in ('models', 'controllers', 'parameters', 'generated'):
        for name, needle in EXPECTED[section]:
            path = _generate(name, tmp) if section == 'generated' else os.path.join(BAD, name)
            cases.append({'id': name, 'args': _args(_kind(name), path, tmp), 'needle': needle,
                          'file': path})
    for args, needle in EXPECTED['options']:
        cases.append({'id': ' '.join(args), 'args': _option_args(args), 'needle': needle,
                      'file': None})
    return cases


def _limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


@pytest.fixture(scope='module')
def guarded(tmp_path_factory):
    """Every case through the CLI in one child process limited to 2 GB of address space."""
    tmp = tmp_path_factory.mktemp('guarded')
    cases = _all_cases(tmp)
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1', PYTHONPATH=os.pathsep.join(
        [SOURCE_ROOT, DATA, os.environ.get('PYTHONPATH', '')]))
    runner = _GUARDED_RUNNER.replace('CASE_SECONDS', str(CASE_SECONDS))
    p = subprocess.run([sys.executable, '-c', runner], input=json.dumps(cases),
                       capture_output=True, text=True, env=env, timeout=900,
                       preexec_fn=_limit_memory, cwd=str(tmp))
    started = [line for line in p.stderr.splitlines() if line.startswith('START ')]
    assert p.returncode == 0, (f'the child ended ({p.returncode}) in case '
                               f'{started[-1][6:] if started else "?"}: {p.stderr[-2000:]}')
    results = {r['id']: r for r in json.loads(p.stdout)}
    return {c['id']: dict(c, **results[c['id']]) for c in cases}


_IDS = ([c[0] for s in ('models', 'controllers', 'parameters', 'generated') for c in EXPECTED[s]]
        + [' '.join(a) for a, _ in EXPECTED['options']])


@pytest.mark.process
@pytest.mark.parametrize('case', _IDS)
def test_every_case_ends_in_one_line_within_seconds_and_bounded_memory(guarded, case):
    r = guarded[case]
    assert r['code'] == (1 if 'failed at step' in r['needle'] else 2), r
    # (a controller file naming a class announces the import first: a note, not an error)
    lines = [ln for ln in r['err'].strip().splitlines() if not ln.startswith(NOTE)]
    assert len(lines) == 1 and 'Traceback' not in r['err'], r['err']
    assert r['needle'].replace(os.path.basename(r['file'] or '?'), r['file'] or '?') in lines[0] \
        or r['needle'] in lines[0], lines[0]
    if r['file'] is not None:
        assert r['file'] in lines[0]
    assert 'out of memory' not in lines[0]
    # a generous guard (the target is well under a second; CI machines are shared)
    assert r['seconds'] < 10.0, r


# -- run-time databases ------------------------------------------------------------------------
@pytest.mark.parametrize('name, needle', EXPECTED['databases'])
def test_bad_database(conner, tmp_path, name, needle):
    path = str(tmp_path / name)
    shutil.copy(os.path.join(BAD, name), path)
    before = open(path, 'rb').read()
    with pytest.raises(DatabaseError) as exc:
        RuntimeDatabase.load(path, conner, 1e-3, strict=True)
    assert name in str(exc.value) and needle in str(exc.value)
    # not strict: a file that holds no database of this model is not overwritten ...
    with pytest.raises(DatabaseError, match='refusing to overwrite it') as exc:
        RuntimeDatabase.open(path, conner, 1e-3)
    assert needle in str(exc.value)
    assert open(path, 'rb').read() == before
    # ... unless told to
    RuntimeDatabase.open(path, conner, 1e-3, overwrite=True)
    assert RuntimeDatabase.load(path, conner, 1e-3, strict=True).speeds == conner.speeds


def test_bad_database_through_the_plant(tmp_path):
    # the plant node's core: one InputError naming the file and field (the node prints it in
    # one line and exits 2), and database_overwrite reaches RuntimeDatabase.open
    from aeroservo_sim.runtime.parameters import PLANT, PlantConfig
    from aeroservo_sim.runtime.plant import PlantCore
    path = str(tmp_path / 'db_meta_list.npz')
    shutil.copy(os.path.join(BAD, 'db_meta_list.npz'), path)
    values = {s.name: s.default for s in PLANT}
    values.update(model=CONNER, database=path)
    with pytest.raises(InputError, match=r'db_meta_list.npz: meta: metadata must be a JSON '
                                         r'object.*database_overwrite'):
        PlantCore(PlantConfig.from_values(values))
    values['database_overwrite'] = True
    core = PlantCore(PlantConfig.from_values(values))
    assert core.database_file == path and os.path.getsize(path) > 10_000


def test_database_of_another_model_or_version(conner, tmp_path):
    path = str(tmp_path / 'db.npz')
    RuntimeDatabase.open(path, conner, 1e-3)
    other = conner.with_parameters(K_beta=2.0)
    with pytest.raises(DatabaseError, match=r'db.npz: model_hash'):
        RuntimeDatabase.load(path, other, 1e-3, strict=True)
    # a database written by another format version
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays['meta']))
    meta['format_version'] = 99
    arrays['meta'] = np.array(json.dumps(meta))
    old = str(tmp_path / 'v99.npz')
    np.savez(old, **arrays)
    with pytest.raises(DatabaseError, match=r'v99.npz: format_version'):
        RuntimeDatabase.load(old, conner, 1e-3, strict=True)
    # not strict: rebuilt, and the file written again is valid
    db = RuntimeDatabase.open(old, conner, 1e-3)
    assert RuntimeDatabase.load(old, conner, 1e-3, strict=True).speeds == db.speeds
