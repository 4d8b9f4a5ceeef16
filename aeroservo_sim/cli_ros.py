"""The ROS side of the command line: ``run`` (the node graph), ``analyze`` and ``demo``."""
import json
import os
import sys

from .errors import InputError

__all__ = ['register', 'cmd_run']


def register(sub):
    from .cli import positive_float, nonnegative_float
    r = sub.add_parser('run', help='start plant, controller and disturbance nodes '
                                   '(separate processes) and wait for the end')
    r.add_argument('--mode', choices=('realtime', 'lockstep', 'freerun'), default='lockstep')
    r.add_argument('--duration', type=positive_float, default=10.0, metavar='SIM_SECONDS',
                   help='sim time to run [s] (10)')
    r.add_argument('--speed', type=positive_float, default=None, metavar='U',
                   help='airspeed [m/s] (default: the params file, else 17.447)')
    r.add_argument('--params', metavar='FILE', help='ros__parameters YAML for the nodes')
    r.add_argument('--model', metavar='FILE', help='model file for the plant')
    r.add_argument('--controller', metavar='SPEC',
                   help="'zero', a controller YAML file, or 'module:Class'")
    r.add_argument('--initial', action='append', metavar='NAME=VALUE',
                   help='initial coordinate or rate [m, rad]')
    r.add_argument('--gust', type=nonnegative_float, default=None, metavar='W0',
                   help='fire a 1-cosine gust of W0 m/s at t = 1 s')
    r.add_argument('--record', metavar='DIR', help='record a rosbag2 to DIR')
    r.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                   help='bag storage format (mcap)')
    r.add_argument('--cpus', metavar='LIST',
                   help="pin plant and controller to these CPUs (taskset -c syntax, e.g. 1); "
                        "in lockstep one shared CPU is fastest")
    r.add_argument('--lockstep-reliability', choices=('reliable', 'best_effort'),
                   help='lockstep QoS (default: the params file, else reliable); best_effort '
                        'is faster, losses are recovered by tagged resends')
    r.add_argument('--log-dir', metavar='DIR', help='write each node log to DIR')
    r.add_argument('--json', action='store_true', help='print the final status as JSON')
    r.set_defaults(func=cmd_run)

    d = sub.add_parser('demo', help='the main job in one command: the 3-node closed loop on the '
                                    'Conner airfoil over DDS, recorded, summarized and plotted')
    d.add_argument('--duration', type=positive_float, default=10.0, metavar='SIM_SECONDS',
                   help='sim time [s] (10)')
    d.add_argument('--speed', type=positive_float, default=17.447, metavar='U',
                   help='airspeed [m/s] (17.447: the nearly harmonic 11 Hz LCO)')
    d.add_argument('--out', default='out/demo', metavar='DIR',
                   help='folder for the bag, the plot and the node logs (out/demo)')
    d.set_defaults(func=cmd_demo)


def _overrides(args):
    plant = {'mode': args.mode, 'duration': float(args.duration), 'start_paused': True}
    ctrl = {'mode': args.mode}
    dist = {}
    if args.speed is not None:
        plant['speed'] = dist['speed'] = float(args.speed)
    if args.model:
        if not os.path.isfile(args.model):
            raise InputError('no such model file', args.model)
        plant['model'] = os.path.abspath(args.model)
    if args.controller:
        ctrl['controller'] = args.controller
    if args.initial:
        plant['initial'] = list(args.initial)
    if args.gust:
        dist['gust_amplitude'] = float(args.gust)
    if getattr(args, 'cpus', None):
        from .nodes.rosutil import check_cpus, parse_cpus
        try:
            check_cpus(parse_cpus(args.cpus))
        except ValueError as exc:
            raise InputError(str(exc), '--cpus') from None
        plant['cpus'] = ctrl['cpus'] = args.cpus
    if getattr(args, 'lockstep_reliability', None):
        plant['lockstep_reliability'] = args.lockstep_reliability
    if args.mode != 'realtime':
        # the controller keeps its own time (k dt) and needs no /clock subscription on the
        # critical path of the loop; the disturbance node follows the plant's /clock
        dist['use_sim_time'] = True
    return {'plant_node': plant, 'controller_node': ctrl, 'disturbance_node': dist}


NODE_NAMES = ('plant_node', 'controller_node', 'disturbance_node', 'recorder_node')


def check_params_file(path):
    """Validate a ``ros__parameters`` file before any node starts; InputError names the file
    and the field. Parameter names are checked against the shipped config/aeroservo_sim.yaml.
    """
    import yaml
    if not os.path.isfile(path):
        raise InputError('no such parameter file', path)
    try:
        with open(path, 'rb') as f:
            data = yaml.safe_load(f.read().decode('utf-8'))
    except UnicodeDecodeError:
        raise InputError('not a text (UTF-8) YAML file', path) from None
    except yaml.YAMLError as exc:
        raise InputError(f'YAML does not parse: {exc}', path) from None
    if not isinstance(data, dict) or not data:
        raise InputError('expected node names mapping to {ros__parameters: {...}}', path)
    known = _known_parameters()
    for node, body in data.items():
        if node not in NODE_NAMES and node not in ('/**', '**'):
            raise InputError(f'unknown node {node!r}; nodes are {list(NODE_NAMES)}', path, node)
        if not isinstance(body, dict) or set(body) != {'ros__parameters'} \
                or not isinstance(body['ros__parameters'], dict):
            raise InputError('expected exactly one key ros__parameters with a mapping',
                             path, str(node))
        names = known.get(node)
        for key, value in body['ros__parameters'].items():
            field = f'{node}.ros__parameters.{key}'
            if names is not None and key not in names and key != 'use_sim_time':
                raise InputError(f'unknown parameter; {node} has {sorted(names)}', path, field)
            if isinstance(value, float) and value != value or value in (float('inf'),
                                                                        float('-inf')):
                raise InputError('must be finite', path, field)
            if isinstance(value, dict) or value is None:
                raise InputError(f'must be a number, string, boolean or list, got {value!r}',
                                 path, field)
    return data


def _known_parameters():
    import yaml
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    shipped = os.path.join(here, 'config', 'aeroservo_sim.yaml')
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = os.path.join(get_package_share_directory('aeroservo_sim'), 'config',
                                 'aeroservo_sim.yaml')
        shipped = installed if os.path.exists(installed) else shipped
    except Exception:  # outside a ROS 2 install
        pass
    if not os.path.exists(shipped):
        return {}
    with open(shipped) as f:
        base = yaml.safe_load(f)
    topics = {'sensors_topic', 'parameters_topic', 'region_topic', 'state_topic',
              'status_topic', 'info_topic', 'command_topic', 'gust_topic', 'pilot_topic'}
    return {node: set(body['ros__parameters']) | topics for node, body in base.items()}


def cmd_run(args):
    from .graph import Graph, StatusWatcher, wait_for_run
    if args.params:
        check_params_file(args.params)
    if args.controller and args.controller.endswith(('.yaml', '.yml')) \
            and not os.path.isfile(args.controller):
        raise InputError('no such controller file', args.controller)
    overrides = _overrides(args)
    nodes = ['plant_node', 'controller_node', 'disturbance_node']
    if args.mode == 'freerun':
        nodes.remove('controller_node')
    if args.record:
        if os.path.exists(args.record):
            raise InputError('the bag folder exists already; choose a new one', args.record)
        nodes.append('recorder_node')
        overrides['recorder_node'] = {'output': os.path.abspath(args.record),
                                      'storage': args.storage, 'use_sim_time': True,
                                      'mode': args.mode,
                                      'run_parameters': json.dumps(overrides['plant_node'])}
    env = None
    if args.record:
        # larger Fast DDS shared-memory buffers for every node: a recorder starved of CPU
        # otherwise loses samples (measured: ~180 of 60001 steps in a 60 s run)
        from .nodes.recorder_node import fastdds_environment
        env = fastdds_environment()
    graph = Graph(overrides, args.params, nodes, log_dir=args.log_dir, env=env)
    watcher = StatusWatcher()
    quiet = args.json

    def progress(status):
        if not quiet:
            sys.stderr.write(f'\rt = {status["sim_time"]:8.3f} / {args.duration:g} s sim, '
                             f'{status["steps"]} steps, {status["state"]}, '
                             f'region {status["region"]}   ')
            sys.stderr.flush()

    graph.start()
    try:
        status, why = wait_for_run(graph, watcher, args.duration, progress)
    except KeyboardInterrupt:
        status, why = watcher.latest, 'interrupted'
    finally:
        codes = graph.stop(first='plant_node')
        watcher.close()
    if not quiet:
        sys.stderr.write('\n')
    summary = {'reason': why, 'status': status, 'exit_codes': codes,
               'record': os.path.abspath(args.record) if args.record else None}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f'run ended: {why}')
        if status:
            print(f'  {status["steps"]} steps, sim time {status["sim_time"]:.3f} s, '
                  f'state {status["state"]}, rejected {status["rejected"]}, '
                  f'timeouts {status["timeouts"]}')
        if args.record:
            print(f'  bag: {args.record}')
    bad = status is None or why in ('interrupted',) or why.startswith('no status')
    return 1 if bad and why != 'interrupted' else (130 if why == 'interrupted' else 0)


def cmd_demo(args):
    """run --record, then analyze --plot: what a new user sees first."""
    import argparse
    import time
    from .cli_bag import cmd_analyze
    # keep the demo's DDS traffic on this machine unless the user chose otherwise
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    stamp = time.strftime('%Y%m%d-%H%M%S')
    os.makedirs(args.out, exist_ok=True)
    bag = os.path.join(args.out, f'bag_{stamp}')
    png = os.path.join(args.out, f'demo_{stamp}.png')
    print(f'aeroservo-sim demo: plant, controller and disturbance nodes in lockstep over DDS, '
          f'Conner airfoil with freeplay at {args.speed:g} m/s for {args.duration:g} s of sim '
          f'time; recording to {bag}')
    run = argparse.Namespace(mode='lockstep', duration=args.duration, speed=args.speed,
                             params=None, model=None, controller=None, initial=None, gust=None,
                             record=bag, storage='mcap',
                             log_dir=os.path.join(args.out, f'logs_{stamp}'), json=False)
    code = cmd_run(run)
    if code != 0:
        print(f'the run failed (exit {code}); node logs in {run.log_dir}', file=sys.stderr)
        return code
    print()
    code = cmd_analyze(argparse.Namespace(bag=bag, json=False, plot=png, settle_time=None))
    print(f'bag:  {bag}  (ros2 bag info {bag} in a ROS 2 install)')
    return code
