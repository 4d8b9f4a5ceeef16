"""``aeroservo-sim run``: the node graph as separate processes, followed to its end
(:func:`aeroservo_sim.graph.launcher.run_graph`).
"""
import json
import sys

from .. import defaults
from ..inputs.errors import InputError
from ..vocabulary import MODES, RELIABILITIES, STORAGES
from .common import print_outcome, show_progress
from .common import stop_signals
from .validators import cpu_list, domain_id, gust_spec, positive_float

__all__ = ['register', 'cmd_run']


def register(sub):
    r = sub.add_parser('run', help='start plant, controller and disturbance nodes '
                                   '(separate processes) and wait for the end')
    r.add_argument('--mode', choices=MODES, default=defaults.MODE)
    r.add_argument('--duration', type=positive_float, default=defaults.RUN_DURATION,
                   metavar='SIM_SECONDS', help=f'sim time to run [s] ({defaults.RUN_DURATION:g})')
    r.add_argument('--speed', type=positive_float, default=None, metavar='U',
                   help="airspeed [m/s] (default: the params file, else the model's "
                        "flight.speed)")
    r.add_argument('--params', metavar='FILE', help='ros__parameters YAML for the nodes')
    r.add_argument('--model', metavar='FILE', help='model file for the plant')
    r.add_argument('--controller', metavar='SPEC',
                   help="'zero', a controller YAML file, or 'module:Class'")
    r.add_argument('--initial', action='append', metavar='NAME=VALUE',
                   help="initial coordinate or rate [m, rad]; 'rest' to start at rest "
                        "(default: the model's initial condition)")
    r.add_argument('--gust', type=gust_spec, default=None, metavar='W0[:LENGTH[:DELAY]]|NAME',
                   help='a 1-cosine gust of W0 m/s over LENGTH m from t = DELAY s (defaults '
                        f'{defaults.GUST_LENGTH:g} m, {defaults.GUST_DELAY:g} s), or a gust '
                        'named in the model (e.g. dgust33)')
    r.add_argument('--trim', metavar='CASE',
                   help="start from the model's trim case (e.g. -1g) with its loads acting "
                        'throughout')
    r.add_argument('--trim-source', choices=('computed', 'deck'), default='computed',
                   help="trim state: computed here (default) or the case's stored vector")
    r.add_argument('--record', metavar='DIR', help='record a rosbag2 to DIR')
    r.add_argument('--storage', choices=STORAGES, default='mcap',
                   help='bag storage format (mcap)')
    r.add_argument('--cpus', type=cpu_list, metavar='LIST',
                   help="pin plant and controller to these CPUs (taskset -c syntax, e.g. 1); "
                        "in lockstep one shared CPU is fastest")
    r.add_argument('--lockstep-reliability', choices=RELIABILITIES,
                   help='lockstep QoS (default: the params file, else reliable); best_effort '
                        'is faster, losses are recovered by tagged resends')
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
    """``(amplitude, length, delay)`` of ``--gust`` (a named gust from the model file)."""
    if args.gust is None:
        return None, None, None
    if isinstance(args.gust, str):
        from ..model.schema import load_model
        from ..runtime.plant import default_model
        model = load_model(args.model or default_model())
        named = {g['name']: g for g in (model.gusts or [])}
        if args.gust not in named:
            raise InputError(f'unknown gust {args.gust!r}; the model has '
                             f'{sorted(named) or "none"}', '--gust')
        g = named[args.gust]
        return g['amplitude'], g['length'], g['delay']
    return tuple(args.gust)


def cmd_run(args):
    from ..graph.launcher import RunRequest, run_graph
    amplitude, length, delay = _gust(args)
    request = RunRequest(
        mode=args.mode, duration=args.duration, speed=args.speed, params=args.params,
        model=args.model, controller=args.controller, initial=args.initial, gust=amplitude,
        gust_length=length, gust_delay=delay, trim=args.trim, trim_source=args.trim_source,
        record=args.record, storage=args.storage, cpus=args.cpus,
        lockstep_reliability=args.lockstep_reliability, log_dir=args.log_dir,
        namespace=args.namespace, domain=args.domain)
    with stop_signals():
        outcome = run_graph(request, None if args.json else show_progress(args.duration))
    if args.json:
        print(json.dumps(outcome.as_dict()))
    else:
        sys.stderr.write('\n')
        print_outcome(outcome)
    return outcome.exit_code
