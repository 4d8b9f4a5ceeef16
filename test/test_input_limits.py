"""Limits on input (issue 14) below the command line: the safe YAML reader, expressions,
model dimensions, the run-time database (another model's file, strict mode, the bounded
in-memory cache, headers checked before data), the cache file name, and the one check of a
control law's command.
"""
import copy
import dataclasses
import json
import os
import zipfile

import numpy as np
import pytest

from aeroservo_sim.inputs import limits, safeyaml
from aeroservo_sim.engine.controllers import LoopImperfections, ZeroController, check_command
from aeroservo_sim.model.database import RuntimeDatabase, build_subsystems
from aeroservo_sim.inputs.errors import DatabaseError, InputError, ModelError
from aeroservo_sim.inputs.expressions import evaluate
from aeroservo_sim.model.schema import load_model, model_from_dict
from aeroservo_sim.runtime.parameters import PLANT, PlantConfig
from aeroservo_sim.runtime.plant import PlantCore, database_path
from aeroservo_sim.testing import CONNER

DT = 1e-3


# -- the YAML reader ---------------------------------------------------------------------------
def test_safe_yaml_reads_what_safe_load_reads():
    import yaml
    text = open(CONNER).read() + ('extra: [1, -2, 3.5, 1e5, .inf, 0x10, 010, true, ~, "s", '
                                  '2024-01-02]\n')
    assert safeyaml.load(text) == yaml.safe_load(text)


@pytest.mark.parametrize('text, needle', [
    ('a: &x [1]\nb: *x\n', "a: line 1: anchors (&x)"),
    ('a: 1\nb:\n  c: 2\n  c: 3\n', "b.c: line 4: duplicate key 'c' (first at line 3)"),
    ('a: ' + '9' * 310, 'an integer of 310 digits'),
    ('a: ' + '[' * 65 + ']' * 65, 'nested more than 64 levels deep'),
    ('a: {<<: {b: 1}}', 'merge keys (<<) are not allowed'),
    ('a: !!python/name:os.system x', 'is not allowed'),
    ('? [1, 2]\n: 3\n', 'a mapping key must be a plain value'),
    ('a: 1\n---\nb: 2\n', 'expected one YAML document'),
    ('a: [1, 2', 'YAML does not parse at line 2'),
])
def test_safe_yaml_refuses_naming_line_and_field(text, needle):
    with pytest.raises(InputError, match='^f.yaml: ') as exc:
        safeyaml.load(text, 'f.yaml')
    assert needle in str(exc.value)
    assert '\n' not in str(exc.value)


def test_safe_yaml_bounds_the_number_of_values():
    ok = '[' + ','.join(['0'] * (limits.YAML_NODES - 1)) + ']'
    assert len(safeyaml.load(ok)) == limits.YAML_NODES - 1
    with pytest.raises(InputError, match=f'more than {limits.YAML_NODES} values'):
        safeyaml.load(ok[:-1] + ',0,0]')


def test_bounded_read_of_a_pipe_and_a_folder(tmp_path):
    fifo = tmp_path / 'fifo'
    os.mkfifo(fifo)                       # no writer: read at once as empty, no hang
    assert safeyaml.read_bytes(str(fifo), 100) == b''
    with pytest.raises(InputError, match='it is a folder'):
        safeyaml.read_bytes(str(tmp_path), 100)
    big = tmp_path / 'big'
    big.write_bytes(b'x' * 101)
    with pytest.raises(InputError, match='larger than'):
        safeyaml.read_bytes(str(big), 100)
    assert safeyaml.read_bytes(str(big), 101) == b'x' * 101


# -- expressions ---------------------------------------------------------------------------------
@pytest.mark.parametrize('text, value', [
    ('radians(2.12)', np.radians(2.12)), ('-K * 2', -7.8), ('(-2)**3', -8.0), ('2**0.5', 2 ** 0.5),
    ('2**-1', 0.5), ('abs(-3) + pi', 3 + np.pi), ('1e308 / 10', 1e307),
    ('(' * 30 + '1' + ')' * 30, 1.0), ('1' + '+1' * 90, 91.0), ('-' * 90 + '1', 1.0),
])
def test_expressions_still_evaluate(text, value):
    assert evaluate(text, {'K': 3.9}) == pytest.approx(value)


@pytest.mark.parametrize('text, needle', [
    ('9**9**9', 'not a finite real number'), ('10**10**10', 'not a finite real number'),
    ('2**2**2**2**2', 'not a finite real number'), ('(-8)**0.5', 'not a real number'),
    ('(-8)**(1/3)', 'not a real number'), ('0**-1', 'divides by zero'), ('1/0', 'divides'),
    ('sqrt(-1)', 'not a finite real number'), ('exp(1e3)', 'not a finite'),
    ('1e308 * 10', 'not a finite'), ('1' * 400, 'too large'), ('+'.join(['1'] * 600), 'at most'),
    ('-' * 150 + '1', 'levels deep'), ('1' + '+1' * 150, 'levels deep'),
])
def test_expressions_are_bounded(text, needle):
    with pytest.raises(ValueError, match=needle.replace('(', r'\(')):
        evaluate(text, {})


# -- model limits ----------------------------------------------------------------------------------
def test_the_shipped_models_keep_their_names(conner):
    assert conner.name == 'conner_freeplay'
    assert load_model(os.path.join(os.path.dirname(CONNER), 'sbw', 'sbw.yaml')).name == \
        'strutwing'


@pytest.mark.parametrize('change, field, needle', [
    (lambda r: r.update(coordinates=[{'name': f'q{i}'} for i in range(501)]),
     'coordinates', 'at most 500'),
    (lambda r: r['nonlinear_parameters'].append(
        {'name': 'v2', 'coefficients': {'h': 1.0},
         'breakpoints': [float(i) for i in range(400)]}), 'nonlinear_parameters',
     'has 1203 cells'),
    (lambda r: r.update(name='a\tb'), 'name', 'control characters'),
    (lambda r: r.update(name='x' * 201), 'name', 'at most 200'),
    (lambda r: r.update(description={'a': 1}), 'description', 'expected text'),
    (lambda r: r['aerodynamics']['rfa'].update(n_k=61.5), 'aerodynamics.rfa.n_k', 'whole'),
    (lambda r: r['flight'].update(speeds=[5.0, 2000.0]), 'flight.speeds[1]', 'at most'
     if False else '<= 1000'),
])
def test_model_dimensions_are_bounded(conner, change, field, needle):
    raw = copy.deepcopy(conner.raw)
    change(raw)
    with pytest.raises(ModelError) as exc:
        model_from_dict(raw, 'm.yaml', os.path.dirname(CONNER))
    assert f'm.yaml: {field}: ' in str(exc.value) and needle in str(exc.value), str(exc.value)


def test_a_model_whose_database_would_not_fit_in_memory(tmp_path):
    n = 300
    np.savez(tmp_path / 'big.npz', I=np.eye(n))
    ref = {'npz': 'big.npz', 'array': 'I'}
    raw = {'coordinates': [{'name': f'q{i}'} for i in range(n)], 'structure': {'M': ref,
                                                                               'K': ref},
           'nonlinear_parameters': [{'name': 'v', 'coefficients': {'q0': 1.0},
                                     'breakpoints': [float(i) for i in range(49)]}],
           'regions': [{'name': f'r{i}', 'cell': [i]} for i in range(50)]}
    with pytest.raises(ModelError, match=r'm.yaml: regions: the run-time database would need '
                                         r'\d+ MB per airspeed \(50 regions of 600 states\)'):
        model_from_dict(raw, 'm.yaml', str(tmp_path))


def test_an_npz_array_is_checked_from_its_header_before_it_is_read(conner, tmp_path):
    # a member that claims 8 TB: refused from its header, nothing allocated
    with zipfile.ZipFile(tmp_path / 'bomb.npz', 'w') as zf:
        with zf.open('K.npy', 'w') as f:
            np.lib.format.write_array_header_1_0(f, {'descr': '<f8', 'fortran_order': False,
                                                     'shape': (10 ** 6, 10 ** 6)})
    raw = copy.deepcopy(conner.raw)
    raw['structure']['K'] = {'npz': 'bomb.npz', 'array': 'K'}
    with pytest.raises(ModelError, match=r"structure.K: array 'K' has shape \(1000000, "
                                         r"1000000\) \(float64\) but should be \(3, 3\)"):
        model_from_dict(raw, 'm.yaml', str(tmp_path))


# -- the run-time database ---------------------------------------------------------------------
def test_another_models_database_is_refused_unless_told(conner, tmp_path):
    path = str(tmp_path / 'db.npz')
    RuntimeDatabase.open(path, conner, DT, speeds=[10.0])
    before = open(path, 'rb').read()
    other = conner.with_parameters(K_beta=2.0)
    with pytest.raises(DatabaseError, match=r"db.npz: model_hash: is '[0-9a-f]{16}' \(model "
                                            r"'conner_freeplay'\) but .*refusing to overwrite"):
        RuntimeDatabase.open(path, other, DT)
    assert open(path, 'rb').read() == before                 # nothing written is lost
    db = RuntimeDatabase.open(path, other, DT, overwrite=True)
    assert db.rebuilt
    assert json.loads(str(np.load(path)['meta']))['model_hash'] == other.content_hash
    # a stale database of the same model (another dt) is derived data: rebuilt, no question
    RuntimeDatabase.open(path, other, 2e-3)
    assert RuntimeDatabase.load(path, other, 2e-3, strict=True).dt == 2e-3


def test_strict_uses_the_file_as_it_is(conner, tmp_path):
    path = str(tmp_path / 'db.npz')
    with pytest.raises(DatabaseError, match='db.npz: no such database file'):
        RuntimeDatabase.open(path, conner, DT, strict=True)
    assert not os.path.exists(path)
    RuntimeDatabase.open(path, conner, DT, speeds=[10.0])
    before = open(path, 'rb').read()
    with pytest.raises(DatabaseError, match='db.npz: dt: is 0.001 but the model needs 0.002'):
        RuntimeDatabase.open(path, conner, 2e-3, strict=True)
    db = RuntimeDatabase.open(path, conner, DT, speeds=[12.5], strict=True)
    assert 12.5 in db.speeds and open(path, 'rb').read() == before    # built, never written


def test_a_tampered_database_is_refused_from_its_headers(conner, tmp_path):
    path = str(tmp_path / 'db.npz')
    RuntimeDatabase.open(path, conner, DT, speeds=[10.0])
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays['s0_Ad'] = np.zeros((3, 5, 5))                  # the model's hash, wrong shapes
    np.savez(path, **arrays)
    with pytest.raises(DatabaseError, match=r"db.npz: s0_Ad: array 's0_Ad' has shape "
                                            r'\(3, 5, 5\) \(float64\) but should be \(3, 22, 22\)'):
        RuntimeDatabase.load(path, conner, DT, strict=True)


def test_the_in_memory_cache_is_bounded_and_the_file_keeps_every_airspeed(conner, tmp_path):
    path = str(tmp_path / 'db.npz')
    speeds = [5.0, 6.0, 7.0, 8.0, 9.0]
    db = RuntimeDatabase.open(path, conner, DT, speeds=speeds, max_speeds=2)
    assert len(db.cached_speeds) == 2 and set(speeds) <= set(db.speeds)
    again = RuntimeDatabase.load(path, conner, DT, strict=True, max_speeds=2)
    assert again.speeds == db.speeds and again.cached_speeds == []
    for u in speeds:                                        # read back, not rebuilt
        np.testing.assert_array_equal(again.get(u).Ad, build_subsystems(conner, u, DT).Ad)
    assert again.build_seconds == 0.0 and again.cached_speeds == [8.0, 9.0]
    # a new airspeed is saved with every one the file held, not only those in memory
    RuntimeDatabase.open(path, conner, DT, speeds=[11.0], max_speeds=2)
    assert RuntimeDatabase.load(path, conner, DT, strict=True).speeds == sorted(
        set(db.speeds) | {11.0})
    # repeated airspeeds, a cache of one: each saved once, none lost
    other = str(tmp_path / 'other.npz')
    RuntimeDatabase.open(other, conner, DT, speeds=[5.0, 6.0, 5.0], max_speeds=1)
    assert RuntimeDatabase.load(other, conner, DT, strict=True).speeds == sorted(
        set(conner.speeds) | {5.0, 6.0})
    # a byte budget: at least one airspeed is always held
    small = RuntimeDatabase(conner, DT, speeds=speeds, max_bytes=1)
    assert small.cached_speeds == [9.0]
    many = RuntimeDatabase(conner, DT, speeds=[1.0 + 0.1 * i for i in range(100)])
    assert len(many.cached_speeds) == limits.CACHE_SPEEDS


def test_the_cache_file_is_named_by_the_content_hash_only(conner):
    cache = os.path.join(os.path.expanduser('~'), '.cache', 'aeroservo_sim')
    for name in ('../../../evil', '/etc/passwd', 'a\x00b'):
        path = database_path(dataclasses.replace(conner, name=name), DT)
        assert os.path.dirname(path) == cache
        assert os.path.basename(path) == f'{conner.content_hash}_dt0.001.npz'


def _plant(tmp_path, **values):
    v = {s.name: s.default for s in PLANT}
    v.update(model=CONNER, database=str(tmp_path / 'db.npz'), **values)
    return PlantCore(PlantConfig.from_values(v))


def test_the_plant_reaches_strict_and_overwrite(conner, tmp_path):
    with pytest.raises(DatabaseError, match='db.npz: no such database file'):
        _plant(tmp_path, database_strict=True)
    other = conner.with_parameters(K_beta=2.0)
    RuntimeDatabase.open(str(tmp_path / 'db.npz'), other, DT, speeds=[10.0])
    with pytest.raises(InputError, match='db.npz: model_hash: .*database_overwrite'):
        _plant(tmp_path)
    core = _plant(tmp_path, database_overwrite=True)
    assert core.database.rebuilt
    assert _plant(tmp_path, database_strict=True).database.build_seconds == 0.0


# -- a control law's command -------------------------------------------------------------------
class _TwoCommands:
    def reset(self):
        pass

    def step(self, t, y):
        return [0.0, 1.0]


def test_one_check_of_the_command_names_the_class_and_file():
    law = _TwoCommands()
    with pytest.raises(InputError, match=r'test_input_limits:_TwoCommands: step\(\): returned 2 '
                                         r'value\(s\); expected 1'):
        check_command(law.step(0.0, None), 1, law)
    loop = LoopImperfections(law, 4, 1, DT, delay_steps=2, source='ctrl.yaml')
    with pytest.raises(InputError, match=r'ctrl.yaml: class test_input_limits:_TwoCommands: '
                                         r'step\(\)'):
        loop.step(0.0, np.zeros(4))
    with pytest.raises(InputError, match='returned'):
        check_command('abc', 1, law)
    np.testing.assert_array_equal(check_command([[2.0]], 1, ZeroController(4, 1)), [2.0])


def test_the_kernels_pack_cache_does_not_keep_dropped_airspeeds_alive(conner):
    import gc
    from aeroservo_sim.engine import kernels
    db = RuntimeDatabase(conner, DT, speeds=[5.0, 6.0], max_speeds=1)
    sub = db.get(7.0)
    key = id(sub)
    assert kernels.pack(sub) is kernels.pack(sub)            # cached while alive
    db.get(8.0)                                              # 7.0 dropped by the database
    del sub
    gc.collect()
    assert key not in kernels._PACK_CACHE
