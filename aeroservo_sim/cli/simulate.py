"""``aeroservo-sim simulate``: the time response at one airspeed, offline (no ROS)."""
import json
import sys

import numpy as np

from .. import defaults
from ..inputs.errors import InputError
from ..runtime.parameters import parse_initial
from ..vocabulary import SWITCHING_MODES
from .common import (add_controller_argument, add_duration_argument, add_model_options,
                     add_schedule_arguments, add_speed_argument, add_start_arguments,
                     atomic_write, check_output, check_png, run_schedule,
                     initial_items, load_model_arg, named_gust, print_commands, print_regions,
                     print_rms)
from .validators import (amplitude_frequency, check_run_size, nonnegative_float, positive_float,
                         time_step)

__all__ = ['register', 'cmd_simulate', 'initial_condition', 'run_speed']


def register(sub):
    s = sub.add_parser('simulate', help='time response at one airspeed')
    add_model_options(s)
    add_speed_argument(s, "the model's flight.speed")
    add_duration_argument(s)
    s.add_argument('--dt', type=time_step, default=defaults.DT,
                   help=f'time step [s] ({defaults.DT:g}; 1e-6 to 0.1)')
    add_start_arguments(s)
    s.add_argument('--at-rest', dest='initial', action='append_const', const='rest',
                   help='deprecated: the same as --initial rest')
    s.add_argument('--one-cycle', type=amplitude_frequency, metavar='AMP[:FREQ]',
                   help='one-cycle flap oscillation of AMP rad at FREQ Hz (default 3 Hz)')
    s.add_argument('--switching', choices=SWITCHING_MODES, default=defaults.SWITCHING,
                   help='region switching at step boundaries or at the located event')
    add_controller_argument(s)
    s.add_argument('--law-timeout', type=positive_float, default=None, metavar='SECONDS',
                   help="wall time a controller's step may take [s] (default: no limit); a "
                        'step that runs longer ends the run (exit 1) with one line naming '
                        'the law, the step and the sim time')
    add_schedule_arguments(s)
    s.add_argument('--settle-time', type=nonnegative_float, metavar='T0',
                   help='start of the settled part for RMS [s] (default: half the run)')
    s.add_argument('--out', metavar='FILE', help='write the time histories (.csv or .npz)')
    s.set_defaults(func=cmd_simulate)
    return s


def run_speed(args, model):
    """``--speed``, else the model's ``flight.speed``."""
    speed = args.speed if args.speed is not None else model.speed
    if speed is None:
        raise InputError("the model has no flight.speed; give --speed", '--speed')
    return speed


def initial_condition(args, model):
    """The ``--initial`` items read as the plant node reads its ``initial`` parameter
    (:func:`~aeroservo_sim.runtime.parameters.parse_initial`): the model's initial condition
    unless given.
    """
    return parse_initial(initial_items(args) or ['model'], model, '--initial', None)


def _disturbances(args, model, speed):
    from ..engine.disturbances import OneMinusCosineGust
    from ..engine.simulate import one_cycle_flap
    out = []
    if args.one_cycle:
        out.append(one_cycle_flap(model, *args.one_cycle))
    if args.gust:
        if not model.aero.has_gust:
            raise InputError('the model has no gust input (aerodynamics.gust: true)', '--gust')
        amp, length, delay = (named_gust(model, args.gust) if isinstance(args.gust, str)
                              else args.gust)
        out.append(OneMinusCosineGust(amp, length, speed, delay))
    return out


def cmd_simulate(args):
    from ..analysis.response import region_report, summarize
    from ..engine.controllers import Channels, ControllerError, TimedLaw, load_controller
    from ..engine.simulate import simulate
    check_png(args.plot)
    check_output(args.out, '--out', ('.csv', '.npz'))
    check_run_size(args.duration, args.dt)
    model = load_model_arg(args)
    check_run_size(args.duration, args.dt, model)
    speed = run_speed(args, model)
    ctrl = (load_controller(args.controller, len(model.outputs), len(model.inputs), args.dt,
                            Channels.from_model(model)) if args.controller else None)
    if args.law_timeout is not None:
        if ctrl is None:
            raise InputError('a step timeout needs a --controller', '--law-timeout')
        ctrl = TimedLaw(ctrl, args.law_timeout)
    schedule = run_schedule(args, args.dt, args.duration)
    if schedule and args.trim:
        raise InputError('--trim runs take no schedule (--at, --ramp, --schedule)', '--trim')
    try:
        if args.trim:
            from ..analysis.trim import trimmed_simulation
            if args.initial or args.controller:
                raise InputError('--trim starts from the trimmed state; it takes no --initial '
                                 'or --controller', '--trim')
            result = trimmed_simulation(model, speed, args.trim, args.duration, args.dt,
                                        disturbances=_disturbances(args, model, speed),
                                        source=args.trim_source, switching=args.switching)
        else:
            result = simulate(model, speed, args.duration, args.dt,
                              initial=initial_condition(args, model), switching=args.switching,
                              disturbances=_disturbances(args, model, speed), controller=ctrl,
                              schedule=schedule)
    except ControllerError as exc:       # the law failed: no result (not a regime), exit 1
        print(f'aeroservo-sim simulate: error: {exc}', file=sys.stderr)
        return 1
    except InputError:
        raise
    except ValueError as exc:
        field = '--initial' if 'initial' in str(exc) else ('--trim' if args.trim else None)
        raise InputError(str(exc), field) from None
    regions = region_report(model, result.t, result.region, result.speed)
    summary = summarize(result, args.settle_time, regions.pop('unstable_regions'))
    if summary.regime == 'rest':
        print('aeroservo-sim simulate: warning: nothing moved (started at rest with no '
              'disturbance): give --initial, --one-cycle or --gust', file=sys.stderr)
    out = summary.as_dict()
    out.update({'speed': speed, 'dt': args.dt, 'switching': args.switching,
                'events': result.events, 'diverged_at': result.diverged_at, **regions})
    out['commands'] = _commands(result, model, ctrl, summary.settle_time)
    out['outputs'] = output_summary(result, model, summary.settle_time)
    if 'trim' in result.meta:
        out['trim'] = result.meta['trim']
    if schedule:
        out['schedule'] = schedule.as_list()      # applied at the nearest step (exactly)
    if args.out:
        atomic_write(args.out, lambda tmp: _write_result(result, tmp, args.out))
    if args.plot:
        from ..analysis.plots import time_history_figure
        units = {c.name: c.unit for c in model.coordinates}
        series = _plotted(result, model, units)
        commands = [(i.name, i.unit, result.command[:, j]) for j, i in enumerate(model.inputs)]
        time_history_figure(result.t, series, args.plot,
                            title=f'{model.name} at U = {speed:g} m/s: {summary.regime}',
                            regions=(result.region, result.regions), commands=commands,
                            command_summary=out['commands'], settle_time=summary.settle_time)
    if args.json:
        print(json.dumps(out))
    else:
        print(f'regime: {summary.regime}  ({result.steps} steps, status {result.status})')
        print_regions(out)
        print(f'dominant frequency: {summary.frequency:.3f} Hz')
        print_rms(summary.rms, {c.name: c.unit for c in model.coordinates})
        for o in out['outputs'].values():
            print(f'RMS {o["label"]}: {o["rms"]:.6g} {o["unit"]}'.rstrip()
                  + f' (peak {o["peak"]:.6g})')
        print_commands(out['commands'])
    return 0


def _declared(model):
    """The model's outputs other than the default displacement of each coordinate."""
    coords = {c.name for c in model.coordinates}
    return [(i, o) for i, o in enumerate(model.outputs)
            if not (o.name in coords and o.kind == 'displacement')]


def output_summary(result, model, settle_time):
    """``{name: {label, unit, kind, rms, peak}}`` of the model's declared outputs (the
    ``outputs`` of its file; none for the default, each coordinate's displacement): the RMS
    about the mean over the settled part (as the coordinates'), the largest magnitude of the
    run, in the output's unit; ``label`` what a person reads (the model file's ``label``).
    """
    t = np.asarray(result.t)
    settled = t >= (settle_time if settle_time is not None else t[0]) - 1e-12
    out = {}
    for i, o in _declared(model):
        y = np.asarray(result.y[:, i], float)
        tail = y[settled] if settled.any() else y
        out[o.name] = {'label': o.label, 'unit': o.unit, 'kind': o.kind,
                       'rms': float(np.std(tail)) if tail.size else None,
                       'peak': float(np.max(np.abs(y))) if y.size else None}
    return out


def _plotted(result, model, units):
    """The plot's panels: the coordinates with a physical unit (not modal ones, ``-``), then
    the declared outputs by their labels; every coordinate where that leaves none (a modal
    model without outputs).
    """
    coords = [(n, units[n], result.coordinate(n)) for n in result.coordinates]
    series = [c for c in coords if c[1] != '-'] + [
        (o.label, o.unit, result.y[:, i]) for i, o in _declared(model)]
    return series or coords


def _commands(result, model, ctrl, settle_time):
    """The command summary (:func:`~aeroservo_sim.analysis.response.command_summary`) of the
    controller's commands, its ``command_limit`` the saturation limit.
    """
    from ..analysis.response import command_summary
    names = [i.name for i in model.inputs]
    if result.command is None:
        return {}
    return command_summary(result.t, result.command, names, settle_time,
                           getattr(ctrl, 'command_limit', None),
                           {i.name: i.unit for i in model.inputs})


def _write_result(result, tmp, name):
    cols = {'t': result.t}
    for i, s in enumerate(result.coordinates):
        cols[s] = result.x[:, i]
    for i, s in enumerate(result.outputs):
        cols[f'y_{s}'] = result.y[:, i]
    for i, s in enumerate(result.parameters):
        cols[f'v_{s}'] = result.v[:, i]
    cols['region'] = result.region
    for i, s in enumerate(result.inputs):           # every input: commands, pilot, gust
        cols[f'u_{s}'] = result.u[:, i]
    if result.command is not None:                  # the controller's own command
        for i, s in enumerate(result.inputs[:result.command.shape[1]]):
            cols[f'command_{s}'] = result.command[:, i]
    if name.lower().endswith('.npz'):
        with open(tmp, 'wb') as f:
            np.savez(f, states=np.array(result.states), x=result.x, **cols)
    else:
        header = ','.join(cols)
        np.savetxt(tmp, np.column_stack(list(cols.values())), delimiter=',', header=header,
                   comments='')
