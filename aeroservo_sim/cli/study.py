"""``aeroservo-sim study STUDY.yaml``: the argparse layer over :class:`~.engine.StudyEngine`.

Exit status: 0 when every case is stored (failed cases are rows with ``status: error``,
counted in the report), 1 when cases are still missing after the run (a task that kept
killing its workers), 2 for bad input (one line naming the file and the field), 130 when
interrupted (Ctrl-C or SIGTERM: what was received is stored; run the same command again to
resume). An existing scheduler that cannot be reached, or accepts and never answers, is exit 2
naming its address within about twice ``--connect-timeout`` (10 s by default).
"""
import argparse
import json
import os
import re
import signal
import sys

from ..inputs import limits
from ..inputs.errors import InputError

__all__ = ['register', 'cmd_study', 'positive_int', 'scheduler_address', 'positive_seconds']

_ADDRESS = re.compile(r'^(tcp|tls|inproc|ucx|ws|wss)://[^\s/]+(:\d+)?/?$')


def positive_int(text):
    """Argparse type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'value must be a positive integer, got {text!r}') \
            from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'value must be a positive integer, got {text!r}')
    return value


def positive_seconds(text):
    """Argparse type: a number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'value must be a number of seconds, got {text!r}') \
            from None
    if not value > 0 or value != value or value == float('inf'):
        raise argparse.ArgumentTypeError(f'value must be a positive number, got {text!r}')
    return value


def scheduler_address(text):
    """Argparse type: a Dask scheduler address such as ``tcp://10.0.0.5:8786``."""
    if not _ADDRESS.match(text):
        raise argparse.ArgumentTypeError(
            f'expected a scheduler address such as tcp://HOST:PORT, got {text!r}')
    return text


def register(sub):
    """Add the ``study`` command to an argparse sub-parser collection."""
    p = sub.add_parser(
        'study', help='a grid / random sample of cases (freeplay clearance, gust and '
                      'turbulence Monte Carlo), locally or on a Dask cluster; resumable',
        description='Simulate and summarize every case of STUDY.yaml into one Parquet table '
                    '(OUT/results.parquet), on all local cores or on a Dask distributed '
                    'cluster. Interrupted studies resume: running the same command again '
                    'computes only the missing cases. Angles in radians in the study file '
                    '(radians(2.12) is allowed), degrees on the plots.')
    p.add_argument('study', metavar='STUDY.yaml', help='the study file')
    p.add_argument('--out', metavar='DIR',
                   help='results folder (default out/studies/<name>)')
    where = p.add_mutually_exclusive_group()
    where.add_argument('--workers', type=positive_int, metavar='N',
                       help='local worker processes, one thread each (default: all cores)')
    where.add_argument('--scheduler', type=scheduler_address, metavar='tcp://HOST:PORT',
                       help='run on this Dask scheduler (started with dask scheduler; '
                            'workers with dask worker, aeroservo_sim installed on them)')
    where.add_argument('--scheduler-file', metavar='FILE',
                       help='run on the Dask scheduler described by FILE (dask scheduler '
                            '--scheduler-file FILE)')
    p.add_argument('--connect-timeout', type=positive_seconds,
                   default=limits.SCHEDULER_TIMEOUT, metavar='SECONDS',
                   help='wall time to reach --scheduler / --scheduler-file: the connection '
                        'and the scheduler\'s handshake, then the client\'s own connection, '
                        'each within it; unreachable or silent: exit 2, naming the address, '
                        f'within about twice it ({limits.SCHEDULER_TIMEOUT:g} s)')
    p.add_argument('--batch', type=positive_int, metavar='N',
                   help='cases per task (default: about four tasks per worker)')
    p.add_argument('--flush', type=positive_seconds, default=5.0, metavar='SECONDS',
                   help='store the rows received at least this often (5 s)')
    p.add_argument('--plot', metavar='PNG', help='write the study figure (stability map or '
                                                 'exceedance curves)')
    p.add_argument('--csv', metavar='FILE', help='also write the table as CSV')
    p.add_argument('--dry-run', action='store_true',
                   help='check the study file, print the number of cases and stop')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.set_defaults(func=cmd_study)
    return p


def _need_packages():
    missing = []
    for name in ('distributed', 'pyarrow'):
        try:
            __import__(name)
        except ImportError:
            missing.append(name)
    if missing:
        raise InputError(f'needs {", ".join(missing)}: pip install aeroservo_sim[study]',
                         'study')


def cmd_study(args):
    """Run the ``study`` command; returns the exit status."""
    from ..study.spec import load_study
    from .common import check_output
    check_output(args.plot, '--plot', ('.png',))
    check_output(args.csv, '--csv', ('.csv',))
    check_output(args.out, '--out', folder=True)
    if args.scheduler_file and not os.path.isfile(args.scheduler_file):
        raise InputError('no such scheduler file', args.scheduler_file)
    spec = load_study(args.study)
    out = args.out or os.path.join('out', 'studies', spec.name)
    check_output(out, '--out', folder=True)
    if args.dry_run:
        info = {'name': spec.name, 'cases': spec.n_cases, 'grid_points': spec.grid_size,
                'samples': spec.samples, 'fingerprint': spec.fingerprint, 'out': out,
                'reference_speed': spec.reference_speed}
        print(json.dumps(info) if args.json else
              f'study {spec.name}: {spec.n_cases} cases ({spec.grid_size} grid points x '
              f'{max(spec.samples, 1)} samples), results in {out}')
        return 0
    _need_packages()
    from ..study.engine import StudyEngine
    from ..study.progress import ProgressBar
    engine = StudyEngine(spec, out, scheduler=args.scheduler,
                         scheduler_file=args.scheduler_file, workers=args.workers,
                         batch=args.batch, flush_seconds=args.flush, csv=args.csv,
                         connect_timeout=args.connect_timeout)
    if not args.quiet and not args.json:
        engine.progress = ProgressBar(spec.name, reused=len(engine.store.done_ids()))
    def stop(signum, frame):
        # the first Ctrl-C / SIGTERM stops at a safe moment; a second one interrupts at once
        signal.signal(signal.SIGINT, signal.default_int_handler)
        engine.request_stop()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        report = engine.run()
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
    from collections import Counter
    from ..study.results import read_table
    out_dict = report.as_dict()
    table = read_table(report.table)
    out_dict['regimes'] = dict(Counter(table.column('regime').to_pylist()))
    if args.plot and not report.interrupted:
        from ..study.plots import study_figure
        study_figure(table, spec, args.plot)
        out_dict['plot'] = args.plot
    _print_report(args, spec, report, out_dict)
    if report.interrupted:
        return 130
    return 0 if report.missing == 0 else 1


def _print_report(args, spec, report, out_dict):
    if args.json:
        print(json.dumps(out_dict))
        return
    stream = sys.stderr if report.interrupted else sys.stdout
    state = 'interrupted' if report.interrupted else ('complete' if report.complete
                                                       else 'incomplete')
    if report.computed or report.workers:
        how = (f'{report.reused} resumed, {report.computed} computed in '
               f'{report.compute_s:.1f} s: {report.rate:.1f} cases/s on {report.workers} '
               f'workers')
    else:
        how = 'all stored before; nothing to compute'
    print(f'study {spec.name}: {state}; {report.reused + report.computed} of {report.total} '
          f'cases stored ({how}), {report.failed} failed', file=stream)
    print(f'table: {report.table}', file=stream)
    if out_dict.get('regimes'):
        print('regimes: ' + ', '.join(f'{k} {v}' for k, v in sorted(out_dict['regimes'].items())),
              file=stream)
    if report.set_aside:
        print(f'set aside (unreadable or foreign): {", ".join(report.set_aside)}', file=stream)
    if report.task_errors:
        print(f'{len(report.task_errors)} tasks failed, first: {report.task_errors[0]}',
              file=stream)
    if report.interrupted:
        print('run the same command again to compute the missing cases', file=stream)
