"""``aeroservo-sim import-nastran DECK [-o FOLDER]``: a Nastran SOL 145 deck, solved here.

The structure is assembled from the deck (stick and beam models), its modes solved, the
doublet-lattice Q_hh computed at the deck's MKAERO points and every subcase's FLUTTER run by
the PK method; the modes and a FLUTTER SUMMARY like Nastran's are printed, and with ``-o`` a
V-g plot (``<deck>_vg.png``), the summary (``<deck>_flutter.txt``), the arrays
(``<deck>_modal.npz``: frequencies, shapes, Q_hh per Mach), the report (JSON) and a model
file of the package (``<deck>.yaml`` with ``arrays.npz``: one linear region, Q_hh at one Mach
number, Roger's fit, the mode shapes at the grids for a nonlinearity overlay) that
``flutter``, ``simulate`` and the nodes take are written.
``--op4`` compares Q_hh with Nastran's own (``OUTPUT4 QHH``) element by element.

Bad input (a missing file, a card it does not read, an INCLUDE it cannot read) gives one line
that names the file, the card and its line, and exit status 2.
"""
import json
import os
import sys

from .common import check_output
from .validators import existing_file, positive_int

__all__ = ['register', 'cmd_import_nastran']


def register(subparsers):
    """Add the ``import-nastran`` verb to the CLI's subparsers."""
    p = subparsers.add_parser(
        'import-nastran', help='import a Nastran SOL 145 deck (stick/beam structure, doublet '
                               'lattice): its modes, Q_hh and PK flutter, solved here')
    p.add_argument('deck', type=existing_file, help='the Nastran input (.bdf / .dat)')
    p.add_argument('-o', '--output', default=None, metavar='FOLDER',
                   help='folder for the V-g plot, the flutter summary, the arrays and the '
                        'report (created)')
    p.add_argument('--op4', type=existing_file, default=None, metavar='FILE',
                   help="Nastran's OUTPUT4 of QHH (ASCII) to compare Q_hh with, element by "
                        'element')
    p.add_argument('--mach', type=float, default=None,
                   help='Mach number of the model file written with -o (default: that of the '
                        'first FLUTTER case finding a flutter point)')
    p.add_argument('--lags', type=positive_int, default=4, metavar='N',
                   help="lag roots of the model file's Roger fit, fitted over k <= 0.5 "
                        '(default 4)')
    p.add_argument('--no-picture', dest='picture', action='store_false',
                   help='with -o: do not draw the import picture (<deck>_import.png: grids, '
                        'boxes and the first modes through the splines)')
    p.add_argument('--json', action='store_true', help='print the import report as JSON')
    p.set_defaults(func=cmd_import_nastran)


def cmd_import_nastran(args):
    import numpy as np
    from ..importers import sol145
    from ..inputs.errors import InputError
    if args.output:
        check_output(args.output, '--output', folder=True)
    show = None if args.json or not sys.stderr.isatty() else (
        lambda stage: sys.stderr.write(f'import-nastran: {stage}\n'))
    try:
        result = sol145.solve(args.deck, progress=show)
        cmp = sol145.compare_qhh(result, args.op4) if args.op4 else None
    except InputError:
        raise
    except (ValueError, KeyError) as exc:
        raise InputError(str(exc).strip("'"), args.deck) from None
    except ImportError as exc:
        raise InputError(str(exc), 'import-nastran') from None
    m = result.modes
    report = {
        'deck': os.path.basename(args.deck), 'subcases': len(result.deck.subcases),
        'dof': int(result.assembly.K.shape[0]),
        'frequencies_hz': m.frequency.tolist(),
        'generalized_mass': m.mass.tolist(),
        'n_boxes': int(result.aero.boxes.n), 'symmetric': result.aero.symmetric,
        'reference_length': result.aero.reference_length,
        'machs': sorted(result.qhh), 'damping': result.damping,
        'flutter': [{'subcase': c.subcase, 'flutter': c.sid, 'method': c.method,
                     'mach': c.mach, 'density': c.density, 'speed': c.flutter_speed,
                     'frequency_hz': c.flutter_frequency,
                     'mode': None if c.flutter_mode is None
                     else int(c.result.modes[c.flutter_mode]) + 1} for c in result.cases],
        'warnings': result.warnings, 'timings': result.timings}
    if cmp is not None:
        report['qhh_vs_op4'] = {'points': len(cmp['points']), 'worst': cmp['worst'],
                                'elastic_worst': cmp['elastic_worst'],
                                'signs': cmp['signs'].tolist(),
                                'elastic_modes': [i + 1 for i in cmp['elastic']]}
    summary = sol145.flutter_summary(result)
    if args.output:
        os.makedirs(args.output, exist_ok=True)
        stem = os.path.splitext(os.path.basename(args.deck))[0]
        out = {'vg': os.path.join(args.output, f'{stem}_vg.png'),
               'summary': os.path.join(args.output, f'{stem}_flutter.txt'),
               'arrays': os.path.join(args.output, f'{stem}_modal.npz'),
               'report': os.path.join(args.output, f'{stem}_report.json')}
        try:
            out['model'] = sol145.write_model(result, args.output, f'{stem}.yaml', args.mach,
                                              args.lags)
        except (ValueError, KeyError) as exc:
            raise InputError(str(exc).strip("'"), args.deck) from None
        sol145.plot_vg(result, out['vg'])
        if args.picture:
            import time
            from ..importers import pictures
            t0 = time.perf_counter()
            out['picture'] = pictures.import_picture(pictures.geometry_of_sol145(result),
                                                     pictures.picture_path(args.output, stem))
            result.timings['picture'] = time.perf_counter() - t0
        with open(out['summary'], 'w') as f:
            f.write(summary + '\n')
        arrays = {'frequency_hz': m.frequency, 'shapes_g': m.shapes,
                  'grid_ids': np.array(result.assembly.ids)}
        for mach, (k, Q) in result.qhh.items():
            arrays[f'k_M{mach:g}'] = k
            arrays[f'Qhh_M{mach:g}'] = Q
        np.savez_compressed(out['arrays'], **arrays)
        report['files'] = out
        with open(out['report'], 'w') as f:
            json.dump(report, f, indent=1)
    for w in result.warnings:
        sys.stderr.write(f'import-nastran: warning: {w}\n')
    if args.json:
        print(json.dumps(report))
        return 0
    print(f'{report["deck"]}: {report["dof"]} degrees of freedom, {m.frequency.size} modes, '
          f'{report["n_boxes"]} boxes')
    print('   MODE   FREQUENCY [Hz]   GENERALIZED MASS')
    for i, (f, gm) in enumerate(zip(m.frequency, m.mass)):
        print(f'   {i + 1:4d}   {f:14.6f}   {gm:16.6E}')
    print(summary)
    if cmp is not None:
        print(f'Q_hh against {os.path.basename(args.op4)}: {len(cmp["points"])} (Mach, k) '
              f'points, modes {[i + 1 for i in cmp["elastic"]]} (signs '
              f'{cmp["signs"].astype(int).tolist()}) and the rigid pair (rotated): largest '
              f'element difference {100 * cmp["worst"]:.4f} % of the largest element')
    if args.output:
        print('wrote ' + ', '.join(report['files'].values()))
    print('timings [s]: ' + ', '.join(f'{k} {v:.2f}' for k, v in result.timings.items()))
    return 0
