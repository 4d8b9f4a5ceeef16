"""The strut-braced wing's import before and after the dense-grid verification (issue 22).

``python bench/import_zaero.py [--before TREE] [--out docs/bench_import_session8.json]``
runs ``import_zaero`` on the vendored deck in child processes, one after the other on the
same machine: the tree ``--before`` (a ``git worktree`` of the previous commit: fitting
frequencies only, panelaero's full-span AIC) and this tree with and without the gap fill
(fitting plus 41 verification frequencies, the half model's rows). It reports the wall times
and stage timings, and the misfit of Roger's fit (8 lag roots 0.05 ... 2.5, the shipped
model's) at the fitted points and on the dense grid, with and without the gap fill.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DECK = os.path.join(ROOT, 'test', 'data', 'zaero_nlfltr', 'case2_strut_braced_wing',
                    'strutwing.inp')
ROOTS = np.geomspace(0.05, 2.5, 8)

_CHILD = '''
import json, sys, time, numpy as np
from aeroservo_sim.importers.build import import_zaero
kw = {} if sys.argv[3] == 'old' else {'gap_fill': sys.argv[3] == 'fill'}
t0 = time.perf_counter()
r = import_zaero(sys.argv[1], bending_only=['STRUT'], **kw)
wall = time.perf_counter() - t0
np.savez(sys.argv[2], **{k: v for k, v in r.arrays.items() if k[0] in 'kQ'})
print(json.dumps({'wall_s': wall, 'timings': r.timings}))
'''


def run(tree, mode, npz):
    env = dict(os.environ, PYTHONPATH=tree)
    out = subprocess.run([sys.executable, '-c', _CHILD, DECK, npz, mode], env=env,
                         cwd=tempfile.gettempdir(), capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def figures(npz):
    """Worst per-k norm and element errors of Roger's fit at the fitted k and on the grid."""
    sys.path.insert(0, ROOT)
    from aeroservo_sim.aero.rfa import roger_fit
    from aeroservo_sim.aero.verification import verify_fit
    z = np.load(npz)
    out = {'k_fitted': z['k'].tolist()}
    for key in ('Qhh', 'Qhg'):
        fit = roger_fit(z['k'], z[key], ROOTS)
        for where, k, Q in (('fitted', z['k'], z[key]),
                            ('dense', z['k_verify'], z[f'{key}_verify'])):
            r = verify_fit(fit, k, Q)
            out[f'{key}_{where}'] = {'worst_norm_error': r.worst, 'worst_k': r.worst_k,
                                     'worst_element_error': r.worst_term,
                                     'worst_element_k': r.worst_term_k,
                                     'bad_k_ranges': r.bad_ranges}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--before', default='/tmp/imp_before')
    ap.add_argument('--out', default=os.path.join(ROOT, 'docs', 'bench_import_session8.json'))
    args = ap.parse_args()
    res = {'machine_cpus': os.cpu_count(), 'load_average_at_start': os.getloadavg(),
           'date': time.strftime('%Y-%m-%d %H:%M')}
    with tempfile.TemporaryDirectory() as d:
        res['before'] = run(args.before, 'old', os.path.join(d, 'old.npz'))
        for mode in ('fill', 'nofill'):
            npz = os.path.join(d, f'{mode}.npz')
            res[mode] = run(ROOT, mode, npz)
            res[mode]['roger_8_lags'] = figures(npz)
    res['load_average_at_end'] = os.getloadavg()
    with open(args.out, 'w') as f:
        json.dump(res, f, indent=1)
    print(json.dumps(res, indent=1))


if __name__ == '__main__':
    main()
