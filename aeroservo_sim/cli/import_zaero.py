"""``aeroservo-sim import-zaero DECK -o FOLDER``: a ZAERO NLFLTR deck to a model file.

Bad input (a missing file, a malformed card, a matrix of the wrong size) gives one line that
names the file and the card or field, and exit status 2 (raised as :class:`InputError`, which
the CLI's ``main`` prints).
"""
import json
import os
import sys

from .validators import existing_file, macroelement_label

__all__ = ['register', 'cmd_import_zaero']


def register(subparsers):
    """Add the ``import-zaero`` verb to the CLI's subparsers."""
    p = subparsers.add_parser(
        'import-zaero', help='import a ZAERO NLFLTR deck (with its Nastran f06 / OP4 files) '
                             'as a model: doublet-lattice GAFs, sub-systems, trim, gust')
    p.add_argument('deck', type=existing_file, help='the ZAERO input (.inp)')
    p.add_argument('-o', '--output', required=True, metavar='FOLDER',
                   help='folder for the model YAML and its arrays.npz (created)')
    p.add_argument('--name', default=None, metavar='FILE',
                   help='model file name (default: <deck>.yaml)')
    p.add_argument('--bending-only', type=macroelement_label, action='append', default=[],
                   metavar='LABEL',
                   help='CAERO7 macroelement whose beam spline transfers bending but not '
                        'twist (repeatable; the shipped strut-braced wing uses STRUT)')
    p.add_argument('--json', action='store_true', help='print the import report as JSON')
    p.set_defaults(func=cmd_import_zaero)


def cmd_import_zaero(args):
    from ..inputs.errors import InputError
    from ..importers.build import import_zaero, write_model
    from ..importers.bulk import BulkError
    stem = os.path.splitext(os.path.basename(args.deck))[0]
    name = args.name or f'{stem}.yaml'
    show = None if args.json or not sys.stderr.isatty() else (
        lambda stage: sys.stderr.write(f'import-zaero: {stage}\n'))
    try:
        result = import_zaero(args.deck, progress=show, bending_only=args.bending_only)
    except BulkError:
        raise
    except (ValueError, KeyError) as exc:
        raise InputError(str(exc).strip("'"), args.deck) from None
    except ImportError as exc:
        raise InputError(str(exc), 'import-zaero') from None
    path = write_model(result, args.output, name)
    report = dict(result.report, model=path, timings=result.timings)
    if args.json:
        print(json.dumps(report))
    else:
        r = result.report
        print(f'wrote {path} ({r["n_modes"]} modes, {r["n_boxes"]} boxes, M = {r["mach"]}, '
              f'{len(r["k"])} reduced frequencies, {len(r["lag_roots"])} lags)')
        print(f'Roger fit: largest element error {r["rfa_max_element_error"]:.3f} (Q_hh), '
              f'{r["rfa_gust_max_element_error"]:.3f} (gust column)')
        print('timings [s]: ' + ', '.join(f'{k} {v:.2f}' for k, v in result.timings.items()))
    return 0
