"""``aeroservo-sim analyze BAG``: summary (or ``--json``) and a figure of a recorded run.

Needs no ROS: bags are read with ``rosbags`` (:mod:`aeroservo_sim.bags`).
"""
from .common import atomic_write, check_output, check_png, print_bag_summary
from .validators import nonnegative_float

__all__ = ['register', 'cmd_analyze']


def register(sub):
    a = sub.add_parser('analyze', help='summarize a recorded bag (same keys as simulate '
                                       '--json) and optionally plot it')
    a.add_argument('bag', metavar='BAG', help='rosbag2 folder written by run --record')
    a.add_argument('--json', action='store_true', help='print one JSON object')
    a.add_argument('--plot', metavar='PNG', help='write time histories, phase planes and '
                                                 'spectra to PNG')
    a.add_argument('--out', metavar='FILE',
                   help='write the aligned time histories (coordinates, rates, reference, '
                        'region, commands; SI units): .csv, .npz or .parquet')
    a.add_argument('--settle-time', type=nonnegative_float, default=None, metavar='T',
                   help='start of the settled part [s] (default: second half of the run)')
    a.set_defaults(func=cmd_analyze)
    return a


def cmd_analyze(args):
    import os
    from ..bags.reader import read_bag
    from ..bags.report import analyze_bag_report, export_series
    check_png(args.plot)
    check_output(args.out, '--out', OUT_KINDS)
    kind = os.path.splitext(args.out)[1].lower() if args.out else None
    out, info = analyze_bag_report(args.bag, args.settle_time, args.plot)
    if args.out:
        bag = read_bag(args.bag)
        atomic_write(args.out, lambda tmp: export_series(bag, tmp, kind))
        out['out'] = os.path.abspath(args.out)
    print_bag_summary(out, info, args.plot, as_json=args.json)
    return 0


#: What ``--out`` writes, by the file's extension.
OUT_KINDS = ('.csv', '.npz', '.parquet')
