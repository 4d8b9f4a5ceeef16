"""``aeroservo-sim param get|set NODE NAME [VALUE]``: a parameter of a node of a running graph
(rclpy's parameter services; the plant's under its run's name, ``--run-id`` or the one run
there), for users without the ros2 command line.
"""
import json

from .common import add_graph_verb, talk_to_graph

__all__ = ['register', 'cmd_param']


def register(sub):
    p = add_graph_verb(sub, 'param', 'get or set a parameter of a node of a running graph',
                       cmd_param)
    p.add_argument('action', choices=('get', 'set'))
    p.add_argument('node', metavar='NODE', help='e.g. plant_node (in the --namespace)')
    p.add_argument('name', metavar='NAME', help='e.g. speed')
    p.add_argument('value', nargs='?', metavar='VALUE',
                   help='set: the new value, read as YAML (20.0, true, [0.0])')
    return p


def cmd_param(args):
    from ..graph.control import parse_value
    from ..inputs.errors import InputError
    if (args.action == 'set') != (args.value is not None):
        raise InputError('set takes a VALUE, get takes none', 'param')

    def action(graph):
        if args.action == 'get':
            return True, json.dumps(graph.get(args.node, args.name))
        ok, reason = graph.set(args.node, args.name, parse_value(args.value))
        value = graph.get(args.node, args.name) if ok else None
        return ok, (f'{args.node} {args.name} = {json.dumps(value)}' if ok else
                    f'{args.node} refused {args.name} = {args.value}: {reason}')
    return talk_to_graph(args, action)
