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
from .validators import (airspeed, gust_spec, initial_item, positive_float, scheduled_change,
                         scheduled_ramp)

__all__ = ['DEFAULT_MODEL', 'atomic_write', 'check_png', 'check_output', 'progress_bar',
           'load_model_arg',
           'add_model_options', 'add_speed_argument', 'add_duration_argument',
           'add_controller_argument', 'add_start_arguments', 'add_schedule_arguments',
           'run_schedule', 'add_graph_arguments', 'add_graph_verb',
           'talk_to_graph', 'initial_items', 'named_gust',
           'print_json_or_table', 'print_rms', 'print_regions',
           'print_bag_summary', 'show_progress', 'print_outcome', 'stop_signals',
           'print_commands']

#: How the default model is shown in help texts (the file itself is found from any working
#: directory by :func:`aeroservo_sim.defaults.default_model`).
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


def _writable_folder(folder, option, path):
    """Refuse ``folder`` (which exists) unless a file can be created in it: a probe file is
    created and removed (as root, permissions say nothing: a read-only mount, /proc).
    """
    if not os.path.isdir(folder):
        raise InputError(f'cannot write {path!r}: {folder} is not a folder', option)
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix='.aeroservo-probe-')
    except OSError as exc:
        raise InputError(f'cannot write {path!r}: the folder {folder} is not writable '
                         f'({exc.strerror or exc})', option) from None
    os.close(fd)
    os.unlink(probe)


def check_output(path, option, suffixes=(), folder=False, new=False):
    """Refuse an output path of ``option`` before any work starts (one line, exit status 2):
    the one check of every ``--out``, ``--plot``, ``--csv``, ``--record`` and ``--output``.

    Parameters
    ----------
    path : str or None
        The path given (None: the option was not given, nothing to check).
    option : str
        The option, named in the message.
    suffixes : tuple of str, optional
        Allowed extensions of a file (``('.png',)``), case-insensitive.
    folder : bool, optional
        ``path`` is a folder the verb writes into, created if missing (``study --out``,
        ``run --record``): an existing one must be a folder, a missing one must be creatable
        (its nearest existing parent a writable folder). Otherwise ``path`` is a file: not a
        folder, not a device (an existing file is replaced atomically, so it must be a regular
        file), in an existing folder that is writable.
    new : bool, optional
        The folder must not exist yet (a bag folder).

    Raises
    ------
    InputError
        Naming the option and the path.
    """
    if not path:
        return
    if suffixes and not path.lower().endswith(tuple(suffixes)):
        raise InputError(f'must be a {" or ".join(suffixes)} file, got {path!r}', option)
    full = os.path.abspath(path)
    if folder:
        if os.path.lexists(full):
            if new:
                raise InputError(f'{path!r} exists already; choose a new folder', option)
            if not os.path.isdir(full):
                raise InputError(f'{path!r} exists and is not a folder', option)
            _writable_folder(full, option, path)
            return
        parent = os.path.dirname(full)
        while not os.path.lexists(parent) and parent != os.path.dirname(parent):
            parent = os.path.dirname(parent)
        _writable_folder(parent, option, path)
        return
    if os.path.isdir(full):
        raise InputError(f'{path!r} is a folder; give a file name', option)
    if os.path.lexists(full) and not os.path.isfile(full):
        raise InputError(f'{path!r} exists and is not a regular file (a device, pipe or '
                         'socket)', option)
    parent = os.path.dirname(full)
    if not os.path.lexists(parent):
        raise InputError(f'cannot write {path!r}: the folder {parent} does not exist', option)
    _writable_folder(parent, option, path)


def check_png(path, option='--plot'):
    """Refuse a plot path that is not a .png in an existing, writable folder
    (:func:`check_output`).
    """
    check_output(path, option, ('.png',))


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
    parser.add_argument('--model', default=None, metavar='FILE',
                        help=f'model file (YAML; default the shipped {DEFAULT_MODEL})')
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
                        help="close the loop: 'zero', a controller YAML file or 'module:Class' "
                             '(a file naming a class, and module:Class, import that Python '
                             'module and run its code: use only files you trust)')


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


def add_schedule_arguments(parser):
    """``--at``, ``--ramp``, ``--schedule`` (run, simulate): run-time changes at sim times
    (:mod:`aeroservo_sim.engine.schedule`), in the order given.
    """
    parser.add_argument('--at', dest='schedule_entries', type=scheduled_change,
                        action='append', metavar='T:speed=U|T:pause',
                        help='at sim time T [s] set the airspeed to U [m/s], or pause the graph '
                             '(repeatable; at the nearest step)')
    parser.add_argument('--ramp', dest='schedule_entries', type=scheduled_ramp,
                        action='append', metavar='T0:T1:speed=U0:U1',
                        help='ramp the airspeed from U0 to U1 [m/s] between sim times T0 and T1 '
                             '[s] (repeatable)')
    parser.add_argument('--schedule', metavar='FILE',
                        help="a schedule YAML file: entries as --at / --ramp take them, under "
                             "'changes' (the command line's entries follow the file's)")


def run_schedule(args, dt, duration):
    """The :class:`~aeroservo_sim.engine.schedule.RunSchedule` of ``--schedule``, ``--at``
    and ``--ramp`` (None without any).

    Raises
    ------
    InputError
        For a bad file or entry, overlapping changes, or one after the end of the run.
    """
    from ..engine.schedule import RunSchedule, load_schedule_file
    entries = load_schedule_file(args.schedule) if args.schedule else []
    entries += args.schedule_entries or []
    if not entries:
        return None
    schedule = RunSchedule(entries, dt)
    schedule.check_duration(duration)
    if any(c.name == 'pause' for c in schedule.at(0)):
        raise InputError('a pause at t = 0 is a paused start; schedule it later', '--at')
    return schedule


def add_graph_arguments(parser):
    """``--namespace``, ``--run-id``, ``--timeout`` (param, pause, resume, step, reset): the
    running graph a verb talks to, on the ROS domain of ``ROS_DOMAIN_ID``.
    """
    parser.add_argument('--namespace', default='', metavar='NS',
                        help="the graph's namespace (as given to aeroservo-sim run "
                             '--namespace); the domain is $ROS_DOMAIN_ID')
    parser.add_argument('--run-id', default=None, metavar='ID',
                        help='the run to steer (its plant_info and status carry it); '
                             'default: the one run in the namespace')
    parser.add_argument('--timeout', type=positive_float, default=10.0, metavar='SECONDS',
                        help='wall time to wait for the node to answer [s] (10)')


def add_graph_verb(sub, name, help, func):
    """A verb that talks to a running graph: its parser, with :func:`add_graph_arguments`,
    calling ``func(args)``.
    """
    parser = sub.add_parser(name, help=help)
    add_graph_arguments(parser)
    parser.set_defaults(func=func)
    return parser


def talk_to_graph(args, action):
    """``action(graph)`` on a :class:`~aeroservo_sim.graph.control.GraphControl` of the
    graph in ``--namespace`` (the run of ``--run-id``, or the one run there); its answer
    printed. Exit status 0, or 1 when no node answered (or the node refused, or several runs
    are there and ``--run-id`` chose none: their ids named), with one line on stderr.
    """
    from ..graph.control import GraphControl, NoAnswer, SeveralRuns
    try:
        with GraphControl(args.namespace, args.timeout, args.run_id) as graph:
            ok, text = action(graph)
    except (NoAnswer, SeveralRuns) as exc:
        ok, text = False, str(exc)
    if not ok:
        print(f'aeroservo-sim {args.command}: error: {text}', file=sys.stderr)
        return 1
    print(text)
    return 0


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
    """The model of ``--model`` (the shipped model without it), with named parameters
    replaced.
    """
    from ..model.schema import load_model
    if args.model is None:
        args.model = defaults.default_model()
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


def print_rms(rms, units, labels=None):
    """One line per coordinate: RMS in degrees for angles, else in the coordinate's unit;
    a signal with a label (a model output's) by its label.
    """
    for name, value in rms.items():
        unit = units.get(name, '')
        shown = f'{np.degrees(value):.4f} deg' if unit == 'rad' else f'{value:.6g} {unit}'
        print(f'RMS {(labels or {}).get(name, name)}: {shown}'.rstrip())


def print_commands(commands):
    """One line per command channel: RMS, peak and the time at the saturation limit."""
    for name, c in (commands or {}).items():
        if c.get('peak') is None:
            print(f'command {name}: not recorded')
            continue
        unit = f' {c["unit"]}' if c.get('unit') else ''
        rms = 'n/a' if c['rms'] is None else f'{c["rms"]:.4g}'
        at = ('' if c.get('time_at_limit') is None else
              f', {c["time_at_limit"]:.3f} s at the limit {c["limit"]:.4g}{unit}')
        print(f'command {name}: RMS {rms}{unit}, peak {c["peak"]:.4g}{unit}{at}')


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
    units = {s['name']: s.get('unit', '') for s in info.get('sensors', [])}
    units.update({c['name']: c.get('unit', '') for c in info.get('coordinates', [])})
    print(f'bag: {out["bag"]} (model {info.get("model", "?")}, hash '
          f'{out.get("model_hash") or "?"})')
    print(f'regime: {out["regime"]}  ({out["steps"]} steps, status {out["status"]}, '
          f'{out["region_switches"]} region switches)')
    print_regions(out)
    print(f'dominant frequency: {out["frequency"]:.3f} Hz (of {out["reference"]})')
    print(f'recording: {recording_text(out.get("recording"))}')
    print_rms(out['rms'], units, out.get('labels'))
    print_commands(out.get('commands'))
    if plot:
        print(f'plot: {plot}')


def recording_text(steps):
    """What a recording holds (:meth:`aeroservo_sim.bags.reader.BagData.recording`), in a
    line: complete, or the steps it missed per topic.
    """
    if not steps:
        return 'no account of its steps'
    if steps.get('last_step') is None:
        return 'INCOMPLETE: no step recorded'
    n = steps['last_step'] + 1
    if steps.get('complete'):
        return f'complete (every one of the {n} steps on every per-step topic)'
    missed = ', '.join(f'{topic.lstrip("/")} {count} of {steps["expected"][topic]}'
                       for topic, count in steps['missed'].items() if count)
    return f'INCOMPLETE: steps missed: {missed}'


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
    for note in (getattr(outcome, 'teardown', None) or {}).values():   # results all kept
        print(f'  note: {note}; the run is complete (node logs: {outcome.log_dir})')
    status = outcome.status
    if status:
        print(f'  {status["steps"]} steps, sim time {status["sim_time"]:.3f} s, '
              f'state {status["state"]}, rejected {status["rejected"]}, '
              f'timeouts {status["timeouts"]}')
    if outcome.record:
        print(f'  bag: {outcome.record}')
        print(f'  recording: {recording_text(outcome.recording)}')
    waits = (status or {}).get('reader_waits') or {}
    if waits.get('timeouts'):
        print(f'  the plant stopped waiting for {", ".join(waits["readers"]) or "its readers"} '
              f'at step {waits["given_up_at"]} (no acknowledgement within the '
              'reader_ack_timeout)')
    print_commands(outcome.commands)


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
