"""``aeroservo-sim simulate``: the time response at one airspeed, offline (no ROS)."""
import json
import os
import sys

import numpy as np

from .. import defaults
from ..inputs.errors import InputError
from ..vocabulary import SWITCHING_MODES
from .common import (add_model_options, atomic_write, check_png, load_model_arg, print_regions,
                     print_rms)
from .validators import (airspeed, amplitude_frequency, check_run_size, gust_spec, name_value,
                         nonnegative_float, positive_float, time_step)

__all__ = ['register', 'cmd_simulate', 'initial_condition', 'run_speed']


def register(sub):
    s = sub.add_parser('simulate', help='time response at one airspeed')
    add_model_options(s)
    s.add_argument('--speed', type=airspeed, metavar='U',
                   help="airspeed [m/s] (default: the model's flight.speed; at most 1000)")
    s.add_argument('--duration', type=positive_float, default=defaults.RUN_DURATION,
                   metavar='T', help=f'simulated time [s] ({defaults.RUN_DURATION:g})')
    s.add_argument('--dt', type=time_step, default=defaults.DT,
                   help=f'time step [s] ({defaults.DT:g}; 1e-6 to 0.1)')
    start = s.add_mutually_exclusive_group()
    start.add_argument('--initial', type=name_value, action='append', metavar='NAME=VALUE',
                       help="initial coordinate or rate, e.g. alpha=0.035 (m, rad, per s); "
                            "default: the model's initial condition")
    start.add_argument('--at-rest', action='store_true',
                       help="start at rest instead of the model's initial condition")
    s.add_argument('--one-cycle', type=amplitude_frequency, metavar='AMP[:FREQ]',
                   help='one-cycle flap oscillation of AMP rad at FREQ Hz (default 3 Hz)')
    s.add_argument('--gust', type=gust_spec, metavar='W0[:LENGTH[:DELAY]]|NAME',
                   help='1-cosine gust: peak [m/s], gust length [m], delay [s] (defaults '
                        f'{defaults.GUST_LENGTH:g} m, {defaults.GUST_DELAY:g} s); or a gust '
                        'named in the model (e.g. dgust33)')
    s.add_argument('--trim', metavar='CASE',
                   help="start from the model's trim case (e.g. 2.5g, -1g: a free-aircraft "
                        "static aeroelastic trim) with its loads acting throughout")
    s.add_argument('--trim-source', choices=('computed', 'deck'), default='computed',
                   help="trim state: computed here (default) or the case's stored vector")
    s.add_argument('--switching', choices=SWITCHING_MODES, default=defaults.SWITCHING,
                   help='region switching at step boundaries or at the located event')
    s.add_argument('--controller', metavar='FILE_OR_CLASS',
                   help="close the loop: 'zero', a controller YAML file or 'module:Class'")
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
    """``--initial`` items, ``--at-rest``, else the model's initial condition (as the plant
    node's default).
    """
    if getattr(args, 'at_rest', False):
        return {}
    if args.initial:
        return dict(args.initial)
    return dict(model.initial)


def _disturbances(args, model, speed):
    from ..engine.disturbances import OneMinusCosineGust
    from ..engine.simulate import one_cycle_flap
    out = []
    if args.one_cycle:
        out.append(one_cycle_flap(model, *args.one_cycle))
    if args.gust:
        if not model.aero.has_gust:
            raise InputError('the model has no gust input (aerodynamics.gust: true)', '--gust')
        if isinstance(args.gust, str):
            named = {g['name']: g for g in (model.gusts or [])}
            if args.gust not in named:
                raise InputError(f'unknown gust {args.gust!r}; the model has '
                                 f'{sorted(named) or "none"}', '--gust')
            g = named[args.gust]
            amp, length, delay = g['amplitude'], g['length'], g['delay']
        else:
            amp, length, delay = args.gust
        out.append(OneMinusCosineGust(amp, length, speed, delay))
    return out


def cmd_simulate(args):
    from ..analysis.response import region_report, summarize
    from ..engine.controllers import load_controller
    from ..engine.simulate import simulate
    check_png(args.plot)
    if args.out and os.path.splitext(args.out)[1].lower() not in ('.csv', '.npz'):
        raise InputError(f'the output must be .csv or .npz, got {args.out!r}', '--out')
    check_run_size(args.duration, args.dt)
    model = load_model_arg(args)
    check_run_size(args.duration, args.dt, model)
    speed = run_speed(args, model)
    ctrl = (load_controller(args.controller, len(model.outputs), len(model.inputs), args.dt)
            if args.controller else None)
    try:
        if args.trim:
            from ..analysis.trim import trimmed_simulation
            if args.initial or args.controller or args.at_rest:
                raise InputError('--trim starts from the trimmed state; it takes no --initial, '
                                 '--at-rest or --controller', '--trim')
            result = trimmed_simulation(model, speed, args.trim, args.duration, args.dt,
                                        disturbances=_disturbances(args, model, speed),
                                        source=args.trim_source, switching=args.switching)
        else:
            result = simulate(model, speed, args.duration, args.dt,
                              initial=initial_condition(args, model), switching=args.switching,
                              disturbances=_disturbances(args, model, speed), controller=ctrl)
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
    if 'trim' in result.meta:
        out['trim'] = result.meta['trim']
    if args.out:
        atomic_write(args.out, lambda tmp: _write_result(result, tmp, args.out))
    if args.plot:
        from ..analysis.plots import time_history_figure
        units = {c.name: c.unit for c in model.coordinates}
        series = [(n, units[n], result.coordinate(n)) for n in result.coordinates]
        time_history_figure(result.t, series, args.plot,
                            title=f'{model.name} at U = {speed:g} m/s: {summary.regime}',
                            regions=(result.region, result.regions))
    if args.json:
        print(json.dumps(out))
    else:
        print(f'regime: {summary.regime}  ({result.steps} steps, status {result.status})')
        print_regions(out)
        print(f'dominant frequency: {summary.frequency:.3f} Hz')
        print_rms(summary.rms, {c.name: c.unit for c in model.coordinates})
    return 0


def _write_result(result, tmp, name):
    cols = {'t': result.t}
    for i, s in enumerate(result.coordinates):
        cols[s] = result.x[:, i]
    for i, s in enumerate(result.outputs):
        cols[f'y_{s}'] = result.y[:, i]
    for i, s in enumerate(result.parameters):
        cols[f'v_{s}'] = result.v[:, i]
    cols['region'] = result.region
    if name.lower().endswith('.npz'):
        with open(tmp, 'wb') as f:
            np.savez(f, states=np.array(result.states), x=result.x, **cols)
    else:
        header = ','.join(cols)
        np.savetxt(tmp, np.column_stack(list(cols.values())), delimiter=',', header=header,
                   comments='')
