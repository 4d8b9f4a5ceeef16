"""``aeroservo-sim flutter``: linear flutter speed and frequency of every region, a parameter
sweep, or the sampled closed loop with a controller and a transport delay.
"""
import json

from .. import defaults
from ..inputs.errors import InputError
from .common import add_model_options, load_model_arg, print_json_or_table, progress_bar
from .validators import analysis_delay, check_speeds, delay_list, name_range, range_spec, time_step

__all__ = ['register', 'cmd_flutter']

def register(sub):
    f = sub.add_parser('flutter', help='linear flutter speed and frequency of every region')
    add_model_options(f)
    f.add_argument('--speeds', type=range_spec, metavar='START:STOP:N',
                   help="airspeeds to scan [m/s] (default: the model's flight.flutter_scan, "
                        'else 1:60 in 0.25 m/s steps)')
    f.add_argument('--sweep', type=name_range, metavar='NAME=START:STOP:N',
                   help='sweep a model parameter (e.g. K_beta=0:5:101), nominal region')
    f.add_argument('--controller', metavar='FILE_OR_CLASS',
                   help='close the loop (a linear controller: zero, gain or state_space '
                        'file): the sampled closed loop at --dt')
    f.add_argument('--dt', type=time_step, default=1e-3,
                   help='sample time of the closed loop [s] (1e-3; 1e-6 to 0.1)')
    f.add_argument('--delay', type=analysis_delay, default=0, metavar='STEPS',
                   help='transport delay of the command in the closed loop [steps] (at most '
                        '1000)')
    f.add_argument('--no-pk', action='store_true',
                   help='skip the p-k solution on the tabulated forces (without the fit) '
                        'that is printed beside the state-space flutter')
    f.add_argument('--delays', type=delay_list, metavar='D1,D2,...',
                   help='closed-loop flutter speed for each delay [steps] (nominal region)')
    f.set_defaults(func=cmd_flutter)
    return f


def cmd_flutter(args):
    from ..analysis.flutter import flutter_analysis, parameter_sweep
    from .common import check_png
    check_png(args.plot)
    model = load_model_arg(args)
    speeds = check_speeds(args.speeds) if args.speeds is not None else (
        model.flutter_scan if model.flutter_scan is not None else defaults.FLUTTER_SPEEDS)
    if args.sweep:
        return _sweep(args, model, speeds, parameter_sweep)
    if args.controller:
        return _closed_loop(args, model, speeds)
    results = flutter_analysis(model, speeds)
    pk = _pk(model, results, speeds) if not args.no_pk else None
    if args.plot:
        from ..analysis.plots import flutter_figure
        flutter_figure(results, args.plot, title=f'{model.name}: eigenvalues vs airspeed',
                       pk=None if pk is None else [p for p, _ in pk])
    regions = [r.as_dict() for r in results]
    warnings = list(model.aero.fit_warnings)    # fits worse than 5 % on the dense grid
    if pk is not None:
        for r, (_, row) in zip(regions, pk):
            r['pk'] = row
            if not row['agrees']:
                warnings.append(_disagreement(r['name'], r, row))
    if args.json:
        print(json.dumps({'model': model.name, 'regions': regions, 'warnings': warnings}))
    else:
        for line in warnings:
            print(f'warning: {line}')
        pk_head = '' if pk is None else f' {"p-k [m/s]":>10s} {"p-k [Hz]":>9s}'
        print(f'{"region":>22s} {"first instability [m/s]":>24s} {"frequency [Hz]":>15s} '
              f'{"kind":>10s} {"flutter [m/s]":>14s} {"at [Hz]":>8s}' + pk_head)
        for r in regions:
            u = 'none in range' if r['flutter_speed'] is None else f'{r["flutter_speed"]:.3f}'
            tail = '' if pk is None else (f' {_fixed(r["pk"]["flutter_speed"], 2):>10s} '
                                          f'{_fixed(r["pk"]["flutter_frequency"], 3):>9s}')
            print(f'{r["name"]:>22s} {u:>24s} {_fixed(r["flutter_frequency"], 3):>15s} '
                  f'{r["kind"]:>10s} {_fixed(r["oscillatory_speed"], 2):>14s} '
                  f'{_fixed(r["oscillatory_frequency"], 3):>8s}' + tail)
        if pk is not None:
            print('flutter: the state space with the rational fit; p-k: the tabulated forces '
                  'without a fit (flagged above where they differ by more than 2 %)')
    return 0


def _pk(model, results, speeds):
    """The p-k method beside the fit, where the model has tabulated forces."""
    from ..analysis.pk import pk_beside_fit
    if model.aero.table_k is None:
        return None
    return pk_beside_fit(model, results, speeds)


def _disagreement(name, r, row):
    if row['speed_difference'] is None:
        which = 'the fit' if r['oscillatory_speed'] is not None else 'the p-k method'
        return (f'{name}: only {which} finds flutter in the scan (the fit and the tabulated '
                'forces disagree)')
    return (f'{name}: the fit\'s flutter {r["oscillatory_speed"]:.1f} m/s, '
            f'{r["oscillatory_frequency"]:.2f} Hz differs from the p-k on the tabulated '
            f'forces, {row["flutter_speed"]:.1f} m/s, {row["flutter_frequency"]:.2f} Hz, by '
            f'{100 * row["speed_difference"]:+.1f} % / {100 * row["frequency_difference"]:+.1f} '
            '% (more than 2 %): the fit is not to be trusted there')


def _fixed(value, digits):
    return '-' if value is None else f'{value:.{digits}f}'


def _sweep(args, model, speeds, parameter_sweep):
    name, values = args.sweep
    if name not in model.parameters:
        raise InputError(f'unknown parameter {name!r}; the model has '
                         f'{sorted(model.parameters)}', '--sweep')
    show = None if args.json else progress_bar(f'sweep {name}')
    points = parameter_sweep(model, name, values, speeds, progress=show)
    out = {'parameter': name, 'region': model.region_names[model.nominal_region],
           'points': points}
    if args.plot:
        from ..analysis.plots import parameter_sweep_figure
        parameter_sweep_figure(name, points, args.plot)
    if args.json:
        print(json.dumps(out))
    else:
        print(f'{name:>12s} {"flutter speed [m/s]":>20s} {"frequency [Hz]":>15s}')
        for p in points:
            u = '-' if p['flutter_speed'] is None else f'{p["flutter_speed"]:.3f}'
            f = '-' if p['flutter_frequency'] is None else f'{p["flutter_frequency"]:.3f}'
            print(f'{p["value"]:12.4g} {u:>20s} {f:>15s}')
    return 0


def _closed_loop(args, model, speeds):
    from ..analysis.closedloop import closed_loop_flutter, delay_sweep
    from ..engine.controllers import Channels, load_controller
    ctrl = load_controller(args.controller, len(model.outputs), len(model.inputs), args.dt,
                           Channels.from_model(model))
    try:
        if args.delays is not None:
            rows = delay_sweep(model, args.dt, ctrl, args.delays, speeds)
            out = {'controller': args.controller, 'dt': args.dt, 'delays': rows}
            if args.plot:
                from ..analysis.plots import delay_sweep_figure
                delay_sweep_figure(rows, args.plot)
            print_json_or_table(args, out, rows, ('delay_steps', 'flutter_speed',
                                                  'flutter_frequency'))
            return 0
        regions = []
        for r, reg in enumerate(model.regions):
            u, f = closed_loop_flutter(model, args.dt, ctrl, speeds, r, args.delay)
            regions.append({'name': reg.name, 'flutter_speed': u, 'flutter_frequency': f})
    except ValueError as exc:
        raise InputError(str(exc), args.controller) from None
    out = {'model': model.name, 'controller': args.controller, 'dt': args.dt,
           'delay_steps': args.delay, 'regions': regions}
    print_json_or_table(args, out, regions, ('name', 'flutter_speed', 'flutter_frequency'))
    return 0
