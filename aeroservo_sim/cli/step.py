"""``aeroservo-sim step N``: N single steps of the paused plant of a running graph (its
``step`` service); in lockstep each step has its controller's answer, and the verb returns
when the plant has paused again.
"""
from .common import add_graph_verb, talk_to_graph
from .validators import positive_int

__all__ = ['register', 'cmd_step']


def register(sub):
    p = add_graph_verb(sub, 'step', 'single steps of the paused plant of a running graph',
                       cmd_step)
    p.add_argument('steps', type=positive_int, nargs='?', default=1, metavar='N',
                   help='how many steps (1)')
    return p


def cmd_step(args):
    return talk_to_graph(args, lambda graph: (True, graph.step(args.steps)))
