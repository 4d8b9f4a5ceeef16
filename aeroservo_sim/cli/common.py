"""What several verbs share: output files written atomically, plot paths, progress bars, the
options two verbs take (declared once each, with one type and range: the ros2cli way of
``add_*_arguments`` helpers), and printing a response summary. No verb imports another; they all
import this.
"""
import contextlib
import json
import os
import sys
import tempfile

import numpy as np

from .. import defaults
from ..inputs import limits
from ..inputs.errors import InputError
from ..vocabulary import TRIM_SOURCES
from .validators import airspeed, gust_spec, initial_item, positive_float

__all__ = ['DEFAULT_MODEL', 'atomic_write', 'check_png', 'progress_bar', 'load_model_arg',
           'add_model_options', 'add_speed_argument', 'add_duration_argument',
           'add_controller_argument', 'add_start_arguments', 'initial_items', 'named_gust',
           'print_json_or_table', 'print_rms', 'print_regions',
           'print_bag_summary', 'show_progress', 'print_outcome', 'stop_signals']

DEFAULT_MODEL = os.path.join('config', 'models', 'conner_freeplay.yaml')


def atomic_write(path, writer):
    """Write ``path`` through ``writer(tmp_path)``, then rename: an error leaves no partial
    file and keeps an old one intact.
    """
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise InputError('the output folder does not exist', path)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix='.' + os.path.basename(path), suffix='.tmp')
    os.close(fd)
    try:
        writer(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def check_png(path, option='--plot'):
    """Refuse a plot path that is not a .png in an existing folder."""
    if not path:
        return
    if not path.lower().endswith('.png'):
        raise InputError(f'the plot must be a .png file, got {path!r}', option)
    if not os.path.isdir(os.path.dirname(os.path.abspath(path))):
        raise InputError('the output folder does not exist', path)


def progress_bar(label):
    """A text progress bar on stderr: ``show(done, total)``."""
    def show(done, total):
        width = 30
        filled = int(width * done / total)
        sys.stderr.write(f'\r{label} [{"#" * filled}{"." * (width - filled)}] {done}/{total}')
        if done == total:
            sys.stderr.write('\n')
        sys.stderr.flush()
    return show


def add_model_options(parser):
    """``--model``, ``--json``, ``--plot``: the options every offline verb has."""
    parser.add_argument('--model', default=DEFAULT_MODEL, metavar='FILE',
                        help=f'model file (YAML; default {DEFAULT_MODEL})')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--plot', metavar='PNG', help='write a figure')


def add_speed_argument(parser, default):
    """``--speed U`` [m/s] (run, simulate, demo): > 0 and at most ``limits.MAX_SPEED``, as the
    plant node's ``speed`` parameter; None when not given (``default`` says whose airspeed is
    used then).
    """
    parser.add_argument('--speed', type=airspeed, default=None, metavar='U',
                        help=f'airspeed [m/s], at most {limits.MAX_SPEED:g} (default: {default})')


def add_duration_argument(parser):
    """``--duration`` [s] of sim time (run, simulate, demo)."""
    parser.add_argument('--duration', type=positive_float, default=defaults.RUN_DURATION,
                        metavar='SIM_SECONDS',
                        help=f'sim time to run [s] ({defaults.RUN_DURATION:g})')


def add_controller_argument(parser):
    """``--controller`` (run, simulate): the controller that closes the loop."""
    parser.add_argument('--controller', metavar='SPEC',
                        help="close the loop: 'zero', a controller YAML file or 'module:Class'")


def add_start_arguments(parser):
    """``--initial``, ``--gust``, ``--trim``, ``--trim-source`` (run, simulate): where a run
    starts and what disturbs it, in the words of the plant and disturbance nodes' parameters.
    """
    parser.add_argument('--initial', type=initial_item, action='append',
                        metavar='NAME=VALUE|rest',
                        help="initial coordinate or rate, e.g. alpha=0.035 [m, rad, per s] "
                             "(repeatable); 'rest' to start at rest (default: the model's "
                             "initial condition)")
    parser.add_argument('--gust', type=gust_spec, default=None,
                        metavar='W0[:LENGTH[:DELAY]]|NAME',
                        help='a 1-cosine gust of peak W0 [m/s] over LENGTH [m] from t = DELAY '
                             f'[s] (defaults {defaults.GUST_LENGTH:g} m, '
                             f'{defaults.GUST_DELAY:g} s), or a gust named in the model (e.g. '
                             'dgust33)')
    parser.add_argument('--trim', metavar='CASE',
                        help="start from the model's trim case (e.g. 2.5g, -1g: a free-aircraft "
                             'static aeroelastic trim) with its loads acting throughout')
    parser.add_argument('--trim-source', choices=TRIM_SOURCES, default=TRIM_SOURCES[0],
                        help="trim state: computed here (default) or the case's stored vector")


def initial_items(args):
    """The ``--initial`` items as the plant node's ``initial`` parameter (None: not given);
    ``rest`` and ``model`` stand alone.

    Raises
    ------
    InputError
        For ``rest`` or ``model`` beside other items.
    """
    items = args.initial
    if items and len(items) > 1 and {'rest', 'model'} & set(items):
        raise InputError(f"'rest' and 'model' stand alone, got {items}", '--initial')
    return items


def named_gust(model, name):
    """``(amplitude, length, delay)`` of the gust ``name`` in the model's ``gusts``.

    Raises
    ------
    InputError
        Naming ``--gust``, for a gust the model does not have.
    """
    named = {g['name']: g for g in (model.gusts or [])}
    if name not in named:
        raise InputError(f'unknown gust {name!r}; the model has {sorted(named) or "none"}',
                         '--gust')
    g = named[name]
    return g['amplitude'], g['length'], g['delay']


def load_model_arg(args, **params):
    """The model of ``--model``, with named parameters replaced."""
    from ..model.schema import load_model
    return load_model(args.model, parameters=params or None)


def print_json_or_table(args, out, rows, keys):
    """``out`` as JSON with ``--json``, else ``rows`` as a table of ``keys``."""
    if args.json:
        print(json.dumps(out))
        return
    print(' '.join(f'{k:>20s}' for k in keys))
    for row in rows:
        cells = []
        for k in keys:
            v = row[k]
            cells.append(f'{"-" if v is None else (f"{v:.3f}" if isinstance(v, float) else v):>20}')
        print(' '.join(cells))


def print_rms(rms, units):
    """One line per coordinate: RMS in degrees for angles, else in the coordinate's unit."""
    for name, value in rms.items():
        unit = units.get(name, '')
        shown = f'{np.degrees(value):.4f} deg' if unit == 'rad' else f'{value:.6g} {unit}'
        print(f'RMS {name}: {shown}')


def print_regions(out):
    """The region line of a run's summary (:func:`aeroservo_sim.analysis.response.region_report`
    fields in ``out``), when the run switched regions at all.

    The growth rate is the final region's linear system's: a limit cycle ends in a region
    that is unstable by itself, and the switching bounds it, so the line says "as a linear
    system" and leaves the run's regime to the regime line.
    """
    if out.get('first_switch_time') is None:
        return
    rate = out['final_region_growth_rate']
    print(f'regions: first switch at {out["first_switch_time"]:.4f} s '
          f'({out["initial_region"]} -> {out["first_switch_to"]}); final region '
          f'{out["final_region"]}, growth rate {rate:.4g} 1/s'
          f' ({"unstable" if rate > 0 else "stable"} as a linear system)')


def print_bag_summary(out, info, plot=None, as_json=False):
    """The analysis of a bag (:func:`aeroservo_sim.bags.report.analyze_bag_report`) as text or
    JSON.
    """
    if as_json:
        print(json.dumps(out))
        return
    units = {c['name']: c.get('unit', '') for c in info.get('coordinates', [])}
    print(f'bag: {out["bag"]} (model {info.get("model", "?")}, hash '
          f'{out.get("model_hash") or "?"})')
    print(f'regime: {out["regime"]}  ({out["steps"]} steps, status {out["status"]}, '
          f'{out["region_switches"]} region switches)')
    print_regions(out)
    print(f'dominant frequency: {out["frequency"]:.3f} Hz (of {out["reference"]})')
    print_rms(out['rms'], units)
    if plot:
        print(f'plot: {plot}')


def show_progress(duration):
    """A one-line progress display of the plant's status on stderr."""
    def progress(status):
        sys.stderr.write(f'\rt = {status["sim_time"]:8.3f} / {duration:g} s sim, '
                         f'{status["steps"]} steps, {status["state"]}, '
                         f'region {status["region"]}   ')
        sys.stderr.flush()
    return progress


def print_outcome(outcome):
    """How the run ended, for a person (a failure on stderr, with the folder of the logs)."""
    if not outcome.succeeded and not outcome.interrupted:
        print(f'aeroservo-sim run: error: {outcome.reason}', file=sys.stderr)
        if outcome.log_dir:
            print(f'  node logs: {outcome.log_dir}', file=sys.stderr)
    print(f'run ended: {outcome.reason}')
    status = outcome.status
    if status:
        print(f'  {status["steps"]} steps, sim time {status["sim_time"]:.3f} s, '
              f'state {status["state"]}, rejected {status["rejected"]}, '
              f'timeouts {status["timeouts"]}')
    if outcome.record:
        print(f'  bag: {outcome.record}')


@contextlib.contextmanager
def stop_signals():
    """While the block runs, SIGTERM and SIGHUP end it as Ctrl-C does (KeyboardInterrupt,
    with 'terminated' or 'hung up' as its message): a run stops every node it started (they
    are in their own process groups) and closes its bag.
    """
    import signal

    def stop(signum, frame):
        raise KeyboardInterrupt('terminated' if signum == signal.SIGTERM else 'hung up')
    old = {s: signal.signal(s, stop) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
