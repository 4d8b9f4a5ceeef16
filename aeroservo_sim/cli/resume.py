"""``aeroservo-sim resume``: the paused plant of a running graph runs on (its ``pause``
service with false).
"""
from .common import add_graph_verb, talk_to_graph

__all__ = ['register', 'cmd_resume']


def register(sub):
    return add_graph_verb(sub, 'resume', 'resume the paused plant of a running graph', cmd_resume)


def cmd_resume(args):
    return talk_to_graph(args, lambda graph: (True, graph.pause(False)))
