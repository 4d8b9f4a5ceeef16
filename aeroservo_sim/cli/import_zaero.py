"""``aeroservo-sim import-zaero DECK -o FOLDER``: a ZAERO deck to a model file (NLFLTR: its
regions; a linear flutter deck: one region; see docs/user/zaero_import.md).

Bad input (a missing file, a malformed card, a matrix of the wrong size) gives one line that
names the file and the card or field, and exit status 2 (raised as :class:`InputError`, which
the CLI's ``main`` prints).
"""
import json
import os
import sys

from .common import check_output
from .validators import existing_file, macroelement_label, nonnegative_int, positive_int

__all__ = ['register', 'cmd_import_zaero']


def register(subparsers):
    """Add the ``import-zaero`` verb to the CLI's subparsers."""
    p = subparsers.add_parser(
        'import-zaero', help='import a ZAERO deck (with its Nastran f06 / OP4 or free-format '
                             'modal files) as a model: doublet-lattice GAFs, the NLFLTR '
                             'sub-systems (one linear region without NLFLTR), trim, gust')
    p.add_argument('deck', type=existing_file, help='the ZAERO input (.inp)')
    p.add_argument('-o', '--output', required=True, metavar='FOLDER',
                   help='folder for the model YAML and its arrays.npz (created)')
    p.add_argument('--name', default=None, metavar='FILE',
                   help='model file name (default: <deck>.yaml)')
    p.add_argument('--bending-only', type=macroelement_label, action='append', default=[],
                   metavar='LABEL',
                   help='CAERO7 macroelement whose beam spline transfers bending but not '
                        'twist (repeatable; the shipped strut-braced wing uses STRUT)')
    p.add_argument('--no-gap-fill', dest='gap_fill', action='store_false',
                   help="fit the deck's MKAEROZ reduced frequencies only (default: add "
                        'geometric points where consecutive k differ by a ratio above 2.5, '
                        'so that none exceeds 2)')
    p.add_argument('--rfa', choices=('roger', 'minimum-state'), default=None,
                   help="the rational approximation (default: the deck's MINSTAT: Roger's "
                        'method where its ITMAX is blank, else the minimum-state method)')
    p.add_argument('--lags', type=positive_int, default=None, metavar='N',
                   help="lag roots (Roger: per mode; minimum-state: in all), spaced as ZAERO's "
                        "default (default: the deck's AEROLAG)")
    p.add_argument('--free-terms', action='store_true',
                   help="fit A1 and A2 of Q_hh where the deck's APCONST holds them at zero "
                        '(the gust column keeps them at zero)')
    p.add_argument('--gust-lags', type=positive_int, default=None, metavar='N',
                   help="Roger's method: the gust column's own lag roots, ZAERO's spacing "
                        "(default: Q_hh's)")
    p.add_argument('--gust-stations', type=nonnegative_int, default=None, metavar='N',
                   help='split the gust column into N stations along the flow, each fed the '
                        'gust with its own delay x / U, exactly (default: spaced at most '
                        'pi b / k_max apart, at least 2; 0: one fitted column, its phase lag '
                        'inside the fit)')
    p.add_argument('--no-picture', dest='picture', action='store_false',
                   help='do not draw the import picture (<name>_import.png: grids, boxes and '
                        'the first modes through the splines)')
    p.add_argument('--json', action='store_true', help='print the import report as JSON')
    p.set_defaults(func=cmd_import_zaero)


def cmd_import_zaero(args):
    from ..inputs.errors import InputError
    from ..importers.build import GUST_STATIONS, import_zaero, write_model
    from ..importers.bulk import BulkError
    check_output(args.output, '--output', folder=True)
    from ..inputs import limits
    if args.gust_stations is not None and args.gust_stations > limits.GUST_STATIONS:
        raise InputError(f'at most {limits.GUST_STATIONS} gust stations, got '
                         f'{args.gust_stations}', '--gust-stations')
    stem = os.path.splitext(os.path.basename(args.deck))[0]
    name = args.name or f'{stem}.yaml'
    show = None if args.json or not sys.stderr.isatty() else (
        lambda stage: sys.stderr.write(f'import-zaero: {stage}\n'))
    try:
        result = import_zaero(args.deck, progress=show, bending_only=args.bending_only,
                              gap_fill=args.gap_fill, rfa=args.rfa, lags=args.lags,
                              free_terms=args.free_terms, gust_lags=args.gust_lags,
                              gust_stations=(GUST_STATIONS if args.gust_stations is None
                                             else args.gust_stations))
    except BulkError:
        raise
    except (ValueError, KeyError) as exc:
        raise InputError(str(exc).strip("'"), args.deck) from None
    except ImportError as exc:
        raise InputError(str(exc), 'import-zaero') from None
    path = write_model(result, args.output, name)
    report = dict(result.report, model=path, timings=result.timings)
    if args.picture:
        import time
        from ..importers import pictures
        t0 = time.perf_counter()
        report['picture'] = pictures.import_picture(
            pictures.geometry_of_zaero(result),
            pictures.picture_path(args.output, os.path.splitext(name)[0]))
        result.timings['picture_s'] = time.perf_counter() - t0
    fv = result.report['fit_verification']
    for line in fv['warnings']:
        sys.stderr.write(f'import-zaero: warning: {line}\n')
    if args.json:
        print(json.dumps(report))
    else:
        r = result.report
        print(f'wrote {path} ({r["n_modes"]} modes, {r["n_boxes"]} boxes, M = {r["mach"]}, '
              f'{len(r["k"])} reduced frequencies, {r["lag_states"]} aerodynamic lag states)')
        print(f'rational fit: {r["rfa"]}')
        print(f'gust: {r["gust"]}')
        added = fv['gap_fill']['added_k']
        print(('gap fill: added k = ' + ', '.join(f'{x:.4g}' for x in added)
               + f' to the deck\'s {len(fv["gap_fill"]["deck_k"])} ({fv["gap_fill"]["rule"]})')
              if added else 'gap fill: none (the deck\'s reduced frequencies only)')
        print(f'fit: largest element error {r["rfa_max_element_error"]:.3f} (Q_hh), '
              f'{r["rfa_gust_max_element_error"]:.3f} (gust column) at the fitted k')
        for key in ('Qhh', 'Qhg'):
            v = fv[key]
            print(f'verified on {v["n_k"]} k from {v["k_min"]:g} to {v["k_max"]:g}: '
                  f'{v["name"]} worst {100 * v["worst_norm_error"]:.1f} % of ||Q|| at '
                  f'k = {v["worst_k"]:.3g} ({100 * v["worst_norm_error_at_fitted_k"]:.1f} % '
                  f'at the fitted k), largest element error {v["worst_term_error"]:.3f}')
        if args.picture:
            print(f'picture: {report["picture"]} (grids, boxes, the first modes through the '
                  'splines: look at it before trusting the model)')
        print('timings [s]: ' + ', '.join(f'{k} {v:.2f}' for k, v in result.timings.items()))
    return 0
