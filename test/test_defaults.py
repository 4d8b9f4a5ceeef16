"""One set of run defaults (aeroservo_sim.defaults, the model file, the node parameter tables)
shared by the CLI, the nodes, the launch file and config/aeroservo_sim.yaml.
"""
import os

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


def test_the_readme_parameter_tables_are_the_declared_ones():
    # regenerate with: python -m aeroservo_sim.runtime.parameters
    with open(os.path.join(SOURCE_ROOT, 'README.md')) as f:
        readme = f.read()
    begin, end = '<!-- parameters:begin -->\n', '<!-- parameters:end -->'
    block = readme[readme.index(begin) + len(begin):readme.index(end)]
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
