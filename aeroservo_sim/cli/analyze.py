"""``aeroservo-sim analyze BAG``: summary (or ``--json``) and a figure of a recorded run.

Needs no ROS: bags are read with ``rosbags`` (:mod:`aeroservo_sim.bags`).
"""
from .common import check_png, print_bag_summary
from .validators import nonnegative_float

__all__ = ['register', 'cmd_analyze']


def register(sub):
    a = sub.add_parser('analyze', help='summarize a recorded bag (same keys as simulate '
                                       '--json) and optionally plot it')
    a.add_argument('bag', metavar='BAG', help='rosbag2 folder written by run --record')
    a.add_argument('--json', action='store_true', help='print one JSON object')
    a.add_argument('--plot', metavar='PNG', help='write time histories, phase planes and '
                                                 'spectra to PNG')
    a.add_argument('--settle-time', type=nonnegative_float, default=None, metavar='T',
                   help='start of the settled part [s] (default: second half of the run)')
    a.set_defaults(func=cmd_analyze)
    return a


def cmd_analyze(args):
    from ..bags.report import analyze_bag_report
    check_png(args.plot)
    out, info = analyze_bag_report(args.bag, args.settle_time, args.plot)
    print_bag_summary(out, info, args.plot, as_json=args.json)
    return 0
