"""``aeroservo-sim pause``: pause the plant of a running graph (its run's ``pause`` service,
``plant_node/run_<id>/pause``: ``--run-id``, or the one run in the namespace).
"""
from .common import add_graph_verb, talk_to_graph

__all__ = ['register', 'cmd_pause']


def register(sub):
    return add_graph_verb(sub, 'pause', 'pause the plant of a running graph', cmd_pause)


def cmd_pause(args):
    return talk_to_graph(args, lambda graph: (True, graph.pause(True)))
