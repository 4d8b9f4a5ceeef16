"""``aeroservo-sim sweep``: RMS amplitudes and regimes over airspeed (the seed's Fig. 7)."""
import json

import numpy as np

from .. import defaults
from ..inputs.errors import InputError
from ..vocabulary import SWITCHING_MODES
from .common import add_model_options, check_png, load_model_arg, progress_bar
from .validators import (amplitude_frequency, check_run_size, check_speeds, positive_float,
                         positive_int, range_spec, time_step)

__all__ = ['register', 'cmd_sweep']


def register(sub):
    w = sub.add_parser('sweep', help='RMS amplitudes and regimes over airspeed (Fig. 7)')
    add_model_options(w)
    w.add_argument('--speeds', type=range_spec, required=True, metavar='START:STOP:N',
                   help='airspeeds [m/s], or ratios U/U_F with --relative')
    w.add_argument('--relative', action='store_true',
                   help='speeds are fractions of the nominal linear flutter speed')
    w.add_argument('--duration', type=positive_float, default=30.0, help='per run [s] (30)')
    w.add_argument('--dt', type=time_step, default=defaults.DT,
                   help=f'time step [s] ({defaults.DT:g}; 1e-6 to 0.1)')
    w.add_argument('--one-cycle', type=amplitude_frequency, default=(0.35, 3.0),
                   metavar='AMP[:FREQ]',
                   help="each run's initial disturbance, from rest: a one-cycle flap "
                        "oscillation (default 0.35 rad at 3 Hz, the seed's)")
    w.add_argument('--switching', choices=SWITCHING_MODES, default=defaults.SWITCHING)
    w.add_argument('--processes', type=positive_int, default=None,
                   help='worker processes (all cores)')
    w.set_defaults(func=cmd_sweep)
    return w


def cmd_sweep(args):
    from ..analysis.flutter import flutter_point
    from ..analysis.plots import response_sweep_figure
    from ..analysis.sweep import experiment_rms, response_sweep
    check_png(args.plot)
    check_run_size(args.duration, args.dt)
    model = load_model_arg(args)
    check_run_size(args.duration, args.dt, model)
    u_f, _, _ = flutter_point(model, model.nominal_region, np.arange(1.0, 80.0, 0.25))
    if u_f is None:
        raise InputError('the nominal region has no flutter speed below 80 m/s, '
                         'so --relative has no reference', '--relative')
    speeds = check_speeds(args.speeds * u_f if args.relative else args.speeds)
    show = None if args.json else progress_bar('sweep')
    rows = response_sweep(model, speeds, args.duration, args.dt, args.one_cycle[0],
                          args.one_cycle[1], args.switching, processes=args.processes,
                          progress=show)
    if args.plot:
        units = {c.name: c.unit for c in model.coordinates}
        response_sweep_figure(rows, args.plot, u_f, experiment_rms(), model.coordinate_names,
                              units)
    if args.json:
        print(json.dumps({'flutter_speed': u_f, 'points': rows}))
    else:
        names = model.coordinate_names
        print(f'linear flutter speed U_F = {u_f:.3f} m/s')
        print(f'{"U [m/s]":>8s} {"U/U_F":>6s} {"regime":>13s} {"f [Hz]":>7s} '
              + ' '.join(f'{"rms " + n:>12s}' for n in names))
        for r in rows:
            print(f'{r["speed"]:8.3f} {r["speed"] / u_f:6.3f} {r["regime"]:>13s} '
                  f'{r["frequency"]:7.3f} ' + ' '.join(f'{r["rms"][n]:12.4e}' for n in names))
    return 0
