"""One set of run defaults (aeroservo_sim.defaults, the model file, the node parameter tables)
shared by the CLI, the nodes, the launch file and config/aeroservo_sim.yaml.
"""
import os

import pytest
import yaml

from aeroservo_sim import defaults
from aeroservo_sim.cli import build_parser
from aeroservo_sim.runtime.parameters import NODE_PARAMETERS, markdown_tables
from aeroservo_sim.testing import SOURCE_ROOT

SHIPPED = os.path.join(SOURCE_ROOT, 'config', 'aeroservo_sim.yaml')


def test_the_shipped_parameter_file_has_the_declared_defaults():
    with open(SHIPPED) as f:
        shipped = yaml.safe_load(f)
    for node, body in shipped.items():
        node = node.strip('/*') or node
        specs = {s.name: s for s in NODE_PARAMETERS[node]}
        for name, value in body['ros__parameters'].items():
            assert name in specs, f'{node}.{name} is not a parameter of {node}'
            want = specs[name].default
            assert value == want, f'{node}.{name}: the file says {value!r}, the node {want!r}'
        # every parameter but the topic names is listed
        listed = set(body['ros__parameters'])
        assert {n for n in specs if not n.endswith('_topic')} <= listed, node


def test_the_documented_parameter_tables_are_the_declared_ones():
    # the reference page of the docs; regenerate with: python -m aeroservo_sim.runtime.parameters
    with open(os.path.join(SOURCE_ROOT, 'docs', 'reference', 'parameters.md')) as f:
        page = f.read()
    begin, end = '<!-- parameters:begin -->\n', '<!-- parameters:end -->'
    block = page[page.index(begin) + len(begin):page.index(end)]
    assert block == markdown_tables() + '\n'
    for specs in NODE_PARAMETERS.values():
        assert all(f'`{s.name}`' in block for s in specs)


def test_the_cli_and_the_nodes_use_the_same_defaults():
    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices
    simulate = sub['simulate'].parse_args([])
    run = sub['run'].parse_args([])
    assert simulate.dt == defaults.DT and simulate.switching == defaults.SWITCHING
    assert simulate.duration == run.duration == defaults.RUN_DURATION
    assert run.mode == defaults.MODE
    # no airspeed and no initial condition of their own: the model's (as the plant's 0 and
    # 'model')
    assert simulate.speed is None and run.speed is None
    assert simulate.initial is None and run.initial is None
    plant = {s.name: s.default for s in NODE_PARAMETERS['plant_node']}
    assert plant['dt'] == defaults.DT and plant['switching'] == defaults.SWITCHING
    assert plant['mode'] == defaults.MODE and plant['backend'] == defaults.BACKEND
    assert plant['speed'] == 0.0 and plant['initial'] == ['model']
    dist = {s.name: s.default for s in NODE_PARAMETERS['disturbance_node']}
    assert dist['gust_length'] == defaults.GUST_LENGTH
    assert dist['gust_delay'] == defaults.GUST_DELAY


def test_the_launch_file_takes_its_defaults_from_the_package():
    with open(os.path.join(SOURCE_ROOT, 'launch', 'aeroservo_sim.launch.py')) as f:
        text = f.read()
    assert 'from aeroservo_sim import defaults' in text
    assert '17.447' not in text            # the airspeed is the model's


def test_simulate_and_run_start_from_the_models_initial_condition(conner):
    # 'simulate --speed 30' once started at rest (regime decay, nothing moved) while 'run
    # --speed 30' started at alpha = 0.01 and diverged: now both start where the model says
    from aeroservo_sim.analysis.response import summarize
    from aeroservo_sim.cli.simulate import initial_condition
    from aeroservo_sim.engine.simulate import simulate
    args = build_parser().parse_args(['simulate', '--speed', '30'])
    start = initial_condition(args, conner)
    assert start == {'alpha': 0.01} == conner.initial
    res = simulate(conner, 30.0, 2.0, defaults.DT, initial=start)
    assert res.status == 'diverged' and 0.3 < res.diverged_at < 1.0
    # at rest with nothing to disturb it: 'rest', never 'decay'
    rest = simulate(conner, 30.0, 1.0, defaults.DT, initial={})
    assert summarize(rest).regime == 'rest'


# -- the options run, simulate and demo share: declared once (cli/common.py), one type and range

def _verbs():
    return build_parser()._subparsers._group_actions[0].choices


def _action(verb, option):
    return next(a for a in _verbs()[verb]._actions if option in a.option_strings)


@pytest.mark.parametrize('option, verbs', [
    ('--speed', ('run', 'simulate', 'demo')), ('--duration', ('run', 'simulate', 'demo')),
    ('--initial', ('run', 'simulate')), ('--gust', ('run', 'simulate')),
    ('--trim', ('run', 'simulate')), ('--trim-source', ('run', 'simulate')),
    ('--controller', ('run', 'simulate'))])
def test_a_shared_option_is_the_same_in_every_verb(option, verbs):
    first = _action(verbs[0], option)
    for verb in verbs[1:]:
        other = _action(verb, option)
        assert (other.type, other.choices, other.default, other.metavar) == \
               (first.type, first.choices, first.default, first.metavar), (verb, option)


@pytest.mark.parametrize('argv', [['--initial', 'rest'], ['--initial', 'alpha=0.02',
                                                           '--initial', 'h_dot=-1e-3']])
def test_run_and_simulate_read_initial_alike(argv, conner):
    from aeroservo_sim.cli.simulate import initial_condition
    from aeroservo_sim.runtime.parameters import parse_initial
    run, simulate = (_verbs()[v].parse_args(argv) for v in ('run', 'simulate'))
    assert run.initial == simulate.initial == argv[1::2]
    # what run hands the plant node is what simulate starts from
    assert parse_initial(run.initial, conner) == initial_condition(simulate, conner)


def test_simulate_at_rest_is_initial_rest(conner):
    from aeroservo_sim.cli.simulate import initial_condition
    args = _verbs()['simulate'].parse_args(['--at-rest'])
    assert args.initial == ['rest'] and initial_condition(args, conner) == {}


def test_rest_stands_alone(conner):
    from aeroservo_sim.cli.simulate import initial_condition
    from aeroservo_sim.inputs.errors import InputError
    args = _verbs()['simulate'].parse_args(['--initial', 'rest', '--initial', 'alpha=0.1'])
    with pytest.raises(InputError, match="--initial: 'rest' and 'model' stand alone"):
        initial_condition(args, conner)


@pytest.mark.parametrize('verb', ['run', 'simulate'])
@pytest.mark.parametrize('item', ['alpha', 'alpha=nan', 'alpha=1e999', 'alpha=x'])
def test_a_bad_initial_item_exits_2(verb, item, capsys):
    with pytest.raises(SystemExit) as exc:
        _verbs()[verb].parse_args(['--initial', item])
    assert exc.value.code == 2
    assert 'argument --initial' in capsys.readouterr().err


def test_the_plant_node_refuses_a_nonfinite_initial_value(conner):
    from aeroservo_sim.inputs.errors import InputError
    from aeroservo_sim.runtime.parameters import parse_initial
    with pytest.raises(InputError, match='plant_node: initial: .*finite'):
        parse_initial(['alpha=nan'], conner)


@pytest.mark.parametrize('verb', ['run', 'simulate', 'demo'])
def test_one_airspeed_limit_in_every_verb(verb, capsys):
    from aeroservo_sim.inputs import limits
    parser = _verbs()[verb]
    assert parser.parse_args(['--speed', f'{limits.MAX_SPEED:g}']).speed == limits.MAX_SPEED
    for bad in (f'{limits.MAX_SPEED * 1.001:g}', '0', '-3', 'inf'):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(['--speed', bad])
        assert exc.value.code == 2, (verb, bad)
    assert 'at most 1000 m/s' in capsys.readouterr().err


def test_the_node_speed_parameters_have_the_cli_limit():
    from aeroservo_sim.inputs import limits
    for node in ('plant_node', 'disturbance_node'):
        speed = next(s for s in NODE_PARAMETERS[node] if s.name == 'speed')
        assert speed.range == (0.0, limits.MAX_SPEED), node


def test_run_finds_a_named_gust_in_the_params_files_model(tmp_path):
    # 'run --params FILE --gust NAME' once looked the gust up in the shipped Conner model
    # whatever model the params file gave the plant
    from aeroservo_sim.cli.run import _gust
    sbw = os.path.join(SOURCE_ROOT, 'config', 'models', 'sbw', 'sbw.yaml')
    params = tmp_path / 'p.yaml'
    params.write_text(f'plant_node:\n  ros__parameters:\n    model: {sbw}\n')
    args = _verbs()['run'].parse_args(['--params', str(params), '--gust', 'dgust33'])
    amplitude, length, delay = _gust(args)
    assert amplitude > 0 and length > 0 and delay >= 0


def test_the_flutter_scan_default_is_one_read_only_array():
    import numpy as np
    assert defaults.FLUTTER_SPEEDS[0] == 1.0 and defaults.FLUTTER_SPEEDS[-1] == 60.0
    assert np.all(np.diff(defaults.FLUTTER_SPEEDS) == 0.25)
    assert not defaults.FLUTTER_SPEEDS.flags.writeable
