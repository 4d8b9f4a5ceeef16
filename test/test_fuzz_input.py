"""Fuzzing the input path (issue 14): random YAML documents, random mutations of the shipped
model and controller files, and random expressions from a small grammar (``**`` towers, deep
nesting, huge literals) end in success or an :class:`~aeroservo_sim.inputs.errors.InputError`
naming the file and field: never another exception, a hang or more than 1 GB of memory.

Each property runs in a forked child process (a hang, even inside C code such as a huge
integer power, is ended by the parent's timeout and reported), with its address space
limited to what it had plus 1 GB, and a deadline per example.
"""
import contextlib
import copy
import math
import os
import resource
import signal
import time
import traceback

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aeroservo_sim.inputs import safeyaml
from aeroservo_sim.engine.controllers import load_controller
from aeroservo_sim.inputs.errors import InputError
from aeroservo_sim.inputs.expressions import evaluate
from aeroservo_sim.model.schema import load_model, model_from_dict
from aeroservo_sim.model.system import Model
from aeroservo_sim.testing import CONNER

pytestmark = [pytest.mark.fuzz, pytest.mark.process]

#: examples per property (FUZZ_EXAMPLES=2000 for a longer search; ~40 s)
EXAMPLES = int(os.environ.get('FUZZ_EXAMPLES', 100))
FUZZ = settings(max_examples=EXAMPLES, deadline=2000, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
CHILD_SECONDS = 20 + EXAMPLES // 10
GIGABYTE = 2 ** 30
BASE_DIR = os.path.dirname(CONNER)


@contextlib.contextmanager
def at_most_one_more_gigabyte():
    """Limit this process's address space to what it has now plus 1 GB (restored after): a
    runaway allocation fails as MemoryError, which the properties report.
    """
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open('/proc/self/status') as f:
        size = int(f.read().split('VmSize:')[1].split()[0]) * 1024
    limit = size + GIGABYTE
    if hard != resource.RLIM_INFINITY and hard < limit:
        limit = hard
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def in_child(prop, *args):
    """Run ``prop(*args)`` in a forked child; fail with its traceback, or if it hangs."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:                                           # the child
        os.close(read)
        code, report = 0, b''
        try:
            with at_most_one_more_gigabyte():
                prop(*args)
        except BaseException:                              # noqa: BLE001 - reported below
            code, report = 1, traceback.format_exc().encode()[-30000:]
        os.write(write, report)
        os._exit(code)
    os.close(write)
    deadline = time.monotonic() + CHILD_SECONDS
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            os.close(read)
            pytest.fail(f'{prop.__name__} did not finish within {CHILD_SECONDS} s: a hang')
        time.sleep(0.02)
    with os.fdopen(read, 'rb') as f:
        report = f.read().decode(errors='replace')
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0, (
        f'{prop.__name__} failed (status {status}):\n{report}')


@pytest.fixture(scope='module')
def conner_raw():
    return load_model(CONNER).raw


# -- strategies --------------------------------------------------------------------------------
_NUMBERS = st.one_of(
    st.integers(-10 ** 6, 10 ** 6).map(str),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.integers(1, 450).map(lambda n: '9' * n),                     # up to 450-digit literals
    st.sampled_from(['0', '0.0', '1e308', '1e400', '2', '10', '0.5', '.5', '1_000']))
_NAMES = st.sampled_from(['K_beta', 'delta0', 'pi', 'unknown', '__import__', 'x.y'])


def _expressions():
    atom = st.one_of(_NUMBERS, _NAMES)
    binary = st.sampled_from(['+', '-', '*', '/', '**', '%', '//', ' if 1 else '])
    function = st.sampled_from(['sqrt', 'exp', 'sin', 'tan', 'radians', 'abs', 'log', 'eval'])
    tree = st.recursive(atom, lambda sub: st.one_of(
        st.tuples(sub, binary, sub).map(lambda t: f'{t[0]} {t[1]} {t[2]}'),
        st.tuples(sub, binary, sub).map(lambda t: f'({t[0]}){t[1]}({t[2]})'),
        sub.map(lambda s: f'-{s}'),
        st.tuples(function, sub).map(lambda t: f'{t[0]}({t[1]})')), max_leaves=25)
    towers = st.tuples(st.integers(2, 12), st.integers(2, 6)).map(
        lambda t: '**'.join([str(t[0])] * t[1]))
    chains = st.tuples(st.sampled_from(['+', '-', '*', '**']), st.integers(2, 3000)).map(
        lambda t: t[0].join(['1'] * t[1]))
    unary = st.integers(1, 3000).map(lambda n: '-' * n + '1')
    nested = st.integers(1, 300).map(lambda n: '(' * n + '1' + ')' * n)
    junk = st.text(alphabet='0123456789+-*/().eE_ jpi', max_size=60)
    return st.one_of(tree, towers, chains, unary, nested, junk)


EXPRESSIONS = _expressions()
_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-2 ** 70, 2 ** 70), st.integers(0, 450).map(
        lambda n: int('9' * n) if n else 0),
    st.floats(), st.text(max_size=20), EXPRESSIONS,
    st.sampled_from(['/etc/passwd', '../../..', 'a\x00b', 'tab\there', '', ' ']))
VALUES = st.recursive(_SCALARS, lambda sub: st.one_of(
    st.lists(sub, max_size=6), st.dictionaries(st.text(max_size=8), sub, max_size=5)),
    max_leaves=30)


def _paths(value, prefix=()):
    """Every path of keys / indices into a nested value (to choose one to mutate)."""
    out = [prefix]
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out += _paths(v, prefix + (i,))
    return out


def _mutate(raw, choice, value):
    """``raw`` with the value at one of its paths (chosen by ``choice``) replaced."""
    raw = copy.deepcopy(raw)
    paths = _paths(raw)[1:]
    path = paths[choice % len(paths)]
    node = raw
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return raw


def _ok_or_input_error(call):
    try:
        return call()
    except InputError as exc:
        message = str(exc)
        assert message and '\n' not in message.strip(), message
        return exc


# -- properties ----------------------------------------------------------------------------------
def test_an_expression_is_a_finite_float_or_a_value_error():
    in_child(_an_expression_is_a_finite_float_or_a_value_error)


@FUZZ
@given(text=EXPRESSIONS)
def _an_expression_is_a_finite_float_or_a_value_error(text):
    try:
        value = evaluate(text, {'K_beta': 3.9, 'delta0': 0.037})
    except ValueError as exc:
        assert str(exc)
        return
    assert isinstance(value, float) and math.isfinite(value)


def test_a_model_parameter_expression_loads_or_is_refused(conner_raw):
    in_child(_a_model_parameter_expression_loads_or_is_refused, conner_raw)


@FUZZ
@given(text=EXPRESSIONS)
def _a_model_parameter_expression_loads_or_is_refused(conner_raw, text):
    raw = copy.deepcopy(conner_raw)
    raw['parameters']['K_beta'] = text
    result = _ok_or_input_error(lambda: model_from_dict(raw, 'fuzz.yaml', BASE_DIR))
    assert isinstance(result, (Model, InputError))
    if isinstance(result, InputError):
        assert 'fuzz.yaml: parameters.K_beta: ' in str(result)


def test_a_mutated_model_file_loads_or_is_refused(conner_raw, tmp_path):
    in_child(_a_mutated_model_file_loads_or_is_refused, conner_raw, tmp_path)


@FUZZ
@given(choice=st.integers(0, 10 ** 6), value=VALUES)
def _a_mutated_model_file_loads_or_is_refused(conner_raw, tmp_path, choice, value):
    raw = _mutate(conner_raw, choice, value)
    path = tmp_path / 'fuzz.yaml'
    try:
        path.write_text(yaml.safe_dump(raw, allow_unicode=True))
    except (yaml.YAMLError, UnicodeEncodeError):
        return                                   # not a document a person could write
    result = _ok_or_input_error(lambda: load_model(str(path)))
    assert isinstance(result, (Model, InputError))
    if isinstance(result, InputError):
        assert str(result).startswith(str(path))


_YAML_PIECES = st.sampled_from([
    'name: ', 'coordinates:', 'structure:', 'parameters:', ' K_beta: ', '  - ', '- ', ': ', '\n',
    '  ', '[', ']', '{', '}', ', ', '&a ', '*a', '&b [*a, *a]', '<<: ', '!!python/object ',
    '!!str ', '!!binary ', '? ', '---\n', '"', "'", '#', '9' * 400, '1e400', '.nan', '2024-13-45',
    '9**9**9', '(-8)**0.5', 'radians(2)', '{name: q}', '[[1, 0], [0, 1]]', '~', 'true', '\\0',
    '\t', '%YAML 1.1\n', '|\n', '>\n'])


def test_random_yaml_text_parses_or_is_refused():
    in_child(_random_yaml_text_parses_or_is_refused)


@FUZZ
@given(pieces=st.lists(_YAML_PIECES, max_size=40), tail=st.text(max_size=30))
def _random_yaml_text_parses_or_is_refused(pieces, tail):
    text = ''.join(pieces) + tail
    data = _ok_or_input_error(lambda: safeyaml.load(text, 'fuzz.yaml'))
    if isinstance(data, dict):
        result = _ok_or_input_error(lambda: model_from_dict(data, 'fuzz.yaml', BASE_DIR))
        assert isinstance(result, (Model, InputError))


_CONTROLLER = {'type': 'gain', 'G': [[0.0, -0.8, -0.3, 0.0]], 'delay_steps': 2,
               'sensor_noise': 0.001, 'noise_seed': 1, 'command_limit': 0.5, 'rate_limit': 10.0,
               'sensor_bandwidth': 100.0}


def test_a_mutated_controller_file_loads_or_is_refused(tmp_path):
    in_child(_a_mutated_controller_file_loads_or_is_refused, tmp_path)


@FUZZ
@given(choice=st.integers(0, 10 ** 6), value=VALUES)
def _a_mutated_controller_file_loads_or_is_refused(tmp_path, choice, value):
    raw = _mutate(_CONTROLLER, choice, value)
    path = tmp_path / 'ctrl.yaml'
    try:
        path.write_text(yaml.safe_dump(raw, allow_unicode=True))
    except (yaml.YAMLError, UnicodeEncodeError):
        return
    law = _ok_or_input_error(lambda: load_controller(str(path), 4, 1, 1e-3))
    if not isinstance(law, InputError):
        law.reset()
        u = _ok_or_input_error(lambda: law.step(0.0, np.zeros(4)))
        assert isinstance(u, InputError) or np.shape(u) == (1,)
