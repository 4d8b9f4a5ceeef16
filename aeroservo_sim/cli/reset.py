"""``aeroservo-sim reset``: the plant of a running graph back to its initial state (its
``reset`` service; a schedule starts over).
"""
from .common import add_graph_verb, talk_to_graph

__all__ = ['register', 'cmd_reset']


def register(sub):
    return add_graph_verb(sub, 'reset', 'reset the plant of a running graph to its initial '
                          'state', cmd_reset)


def cmd_reset(args):
    return talk_to_graph(args, lambda graph: (True, graph.reset()))
