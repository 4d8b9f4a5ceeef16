"""``aeroservo-sim run``: the node graph as separate processes, followed to its end
(:func:`aeroservo_sim.graph.launcher.run_graph`).
"""
import json
import sys

from .. import defaults
from ..vocabulary import MODES, RELIABILITIES, STORAGES
from .common import (add_controller_argument, add_duration_argument, add_schedule_arguments,
                     add_speed_argument, add_start_arguments, check_output, initial_items,
                     named_gust,
                     print_outcome, run_schedule, show_progress, stop_signals)
from .validators import cpu_list, domain_id, node_name

__all__ = ['register', 'cmd_run']


def register(sub):
    r = sub.add_parser('run', help='start plant, controller and disturbance nodes '
                                   '(separate processes) and wait for the end')
    r.add_argument('--mode', choices=MODES, default=defaults.MODE)
    add_duration_argument(r)
    add_speed_argument(r, "the params file's, else the model's flight.speed")
    r.add_argument('--params', metavar='FILE', help='ros__parameters YAML for the nodes')
    r.add_argument('--model', metavar='FILE', help='model file for the plant')
    add_controller_argument(r)
    add_start_arguments(r)
    add_schedule_arguments(r)
    r.add_argument('--record', metavar='DIR', help='record a rosbag2 to DIR')
    r.add_argument('--storage', choices=STORAGES, default='mcap',
                   help='bag storage format (mcap)')
    r.add_argument('--cpus', type=cpu_list, metavar='LIST',
                   help="pin plant and controller to these CPUs (taskset -c syntax, e.g. 1); "
                        "in lockstep one shared CPU is fastest")
    r.add_argument('--lockstep-reliability', choices=RELIABILITIES,
                   help='lockstep QoS (default: the params file, else reliable); best_effort '
                        'is faster, losses are recovered by tagged resends')
    r.add_argument('--wait-for-reader', action='append', metavar='NODE', dest='wait_for_reader',
                   type=node_name,
                   help='lockstep: also wait for the acknowledgements of this node\'s readers '
                        '(as for the recorder: a lossless record; repeatable)')
    r.add_argument('--namespace', default='', metavar='NS',
                   help='run the graph in namespace NS (several graphs on one ROS domain: '
                        'one namespace each; /clock becomes /NS/clock)')
    r.add_argument('--domain', type=domain_id, metavar='ID',
                   help='ROS domain of the run (default: $ROS_DOMAIN_ID if set, else a free '
                        'one, 0 first: two runs side by side never share a domain)')
    r.add_argument('--log-dir', metavar='DIR',
                   help='keep each node log in DIR (default: a temporary folder, kept only '
                        'when the run fails)')
    r.add_argument('--json', action='store_true', help='print the final status as JSON')
    r.set_defaults(func=cmd_run)
    return r


def _gust(args):
    """``(amplitude, length, delay)`` of ``--gust`` (a named gust from the plant's model)."""
    if args.gust is None:
        return None, None, None
    if isinstance(args.gust, str):
        from ..model.schema import load_model
        return named_gust(load_model(_model_file(args)), args.gust)
    return tuple(args.gust)


def _model_file(args):
    """The plant's model file: ``--model``, else the ``--params`` file's ``plant_node``
    ``model`` (a ``/**`` entry if there is none for the node), else the shipped one.
    """
    from ..graph.launcher import check_params_file
    from ..defaults import default_model
    if args.model:
        return args.model
    found = {}
    for key, body in (check_params_file(args.params) if args.params else {}).items():
        node = str(key).rsplit('/', 1)[-1]
        if node in ('plant_node', '**') and body['ros__parameters'].get('model'):
            found[node] = str(body['ros__parameters']['model'])
    return found.get('plant_node') or found.get('**') or default_model()


def cmd_run(args):
    from ..graph.launcher import RunRequest, run_graph
    check_output(args.record, '--record', folder=True, new=True)
    amplitude, length, delay = _gust(args)
    # checked here (one line, exit 2); the plant reads the entries again at its own dt
    schedule = run_schedule(args, defaults.DT, args.duration)
    request = RunRequest(
        mode=args.mode, duration=args.duration, speed=args.speed, params=args.params,
        model=args.model, controller=args.controller, initial=initial_items(args), gust=amplitude,
        gust_length=length, gust_delay=delay, trim=args.trim, trim_source=args.trim_source,
        record=args.record, storage=args.storage, cpus=args.cpus,
        lockstep_reliability=args.lockstep_reliability, log_dir=args.log_dir,
        wait_for_readers=args.wait_for_reader,
        namespace=args.namespace, domain=args.domain,
        schedule=' '.join(schedule.texts()) if schedule else '')
    with stop_signals():
        outcome = run_graph(request, None if args.json else show_progress(args.duration))
    if args.json:
        print(json.dumps(outcome.as_dict()))
    else:
        sys.stderr.write('\n')
        print_outcome(outcome)
    return outcome.exit_code
