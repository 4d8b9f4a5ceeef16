"""``aeroservo-sim pause``: pause the plant of a running graph (its ``pause`` service)."""
from .common import add_graph_verb, talk_to_graph

__all__ = ['register', 'cmd_pause']


def register(sub):
    return add_graph_verb(sub, 'pause', 'pause the plant of a running graph', cmd_pause)


def cmd_pause(args):
    return talk_to_graph(args, lambda graph: (True, graph.pause(True)))
