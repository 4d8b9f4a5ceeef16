"""``aeroservo-sim demo``: the main job in one command: the closed loop on the Conner airfoil
over DDS, recorded, summarized and plotted (``run --record``, then ``analyze --plot``).
"""
import os
import sys
import time

from .common import (add_duration_argument, add_speed_argument, check_output, named_gust,
                     print_bag_summary, print_outcome, show_progress, stop_signals)

__all__ = ['register', 'cmd_demo', 'CASES']

#: The demo cases: model file (relative to the package's share or source tree), airspeed,
#: trim case, named gust, a line for the user.
CASES = {
    'conner': dict(model=None, speed=17.447, trim=None, gust=None,
                   text='Conner airfoil with freeplay'),
    'sbw': dict(model=('models', 'sbw', 'sbw.yaml'), speed=None, trim='-1g', gust='dgust33',
                text='strut-braced wing at its -1 g trim with the delayed 1-cosine gust'),
}


def register(sub):
    d = sub.add_parser('demo', help='the main job in one command: the 3-node closed loop on the '
                                    'Conner airfoil over DDS, recorded, summarized and plotted')
    add_duration_argument(d)
    d.add_argument('--case', choices=sorted(CASES), default='conner',
                   help='conner: the freeplay airfoil at 17.447 m/s (the nearly harmonic 11 Hz '
                        "LCO); sbw: the strut-braced wing at -1 g with the deck's gust "
                        "(its strut buckles at about 2.2 s)")
    add_speed_argument(d, "the case's")
    d.add_argument('--out', default='out/demo', metavar='DIR',
                   help='folder for the bag, the plot and the node logs (out/demo)')
    d.set_defaults(func=cmd_demo)
    return d


def cmd_demo(args):
    from ..bags.report import analyze_bag_report
    from ..graph.launcher import RunRequest, run_graph
    check_output(args.out, '--out', folder=True)
    # keep the demo's DDS traffic on this machine unless the user chose otherwise
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    stamp = time.strftime('%Y%m%d-%H%M%S')
    os.makedirs(args.out, exist_ok=True)
    bag = os.path.join(args.out, f'bag_{stamp}')
    png = os.path.join(args.out, f'demo_{stamp}.png')
    case = CASES[args.case]
    model_file = _case_model(case['model'])
    gust = _named_gust(model_file, case['gust'])
    speed = args.speed or case['speed']
    print(f'aeroservo-sim demo: plant, controller and disturbance nodes in lockstep over DDS, '
          f'{case["text"]}' + (f' at {speed:g} m/s' if speed else '')
          + f' for {args.duration:g} s of sim time, recorded (output in {args.out})')
    request = RunRequest(mode='lockstep', duration=args.duration, speed=speed,
                         model=model_file, trim=case['trim'], gust=gust[0],
                         gust_length=gust[1], gust_delay=gust[2],
                         record=bag, log_dir=os.path.join(args.out, f'logs_{stamp}'))
    with stop_signals():
        outcome = run_graph(request, show_progress(args.duration))
    sys.stderr.write('\n')
    print_outcome(outcome)
    if outcome.exit_code != 0:
        return outcome.exit_code
    print()
    out, info = analyze_bag_report(bag, None, png)
    print_bag_summary(out, info, png)
    print(f'bag:  {bag}  (ros2 bag info {bag} in a ROS 2 install)')
    return 0


def _case_model(parts):
    """The model file of a demo case (None: the plant's default, the Conner model)."""
    if parts is None:
        return None
    from ..defaults import default_model
    return os.path.join(os.path.dirname(os.path.dirname(default_model())), *parts)


def _named_gust(model_file, name):
    if name is None:
        return None, None, None
    from ..model.schema import load_model
    return named_gust(load_model(model_file), name)
