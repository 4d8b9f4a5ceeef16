"""Stepping speed of the strut-braced wing with each rational form (issue 22 item 2).

The shipped model (Roger, 8 lags per mode: 158 states) beside the same tables with the
minimum-state form (32 lag states for Q_hh and the gust column together, A2 = 0: 62 states),
each
stepped 10 s at 198.12 m/s from the 2.5 g trim with the deck's gust, by the compiled kernel;
the database is built first and not timed. The baseline is the shipped model in the same run.

Run from the repository root: ``python bench/rfa_forms.py [--json FILE]``.
"""
import argparse
import json
import os
import shutil
import sys
import tempfile
import time

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from aeroservo_sim.aero.rfa import zaero_lag_roots  # noqa: E402
from aeroservo_sim.analysis.trim import trimmed_simulation  # noqa: E402
from aeroservo_sim.engine.disturbances import OneMinusCosineGust  # noqa: E402
from aeroservo_sim.model.database import RuntimeDatabase  # noqa: E402
from aeroservo_sim.model.schema import load_model  # noqa: E402
from aeroservo_sim.model.statespace import state_names  # noqa: E402

SBW = os.path.join(ROOT, 'config', 'models', 'sbw', 'sbw.yaml')
U, DT, T = 198.12, 1e-3, 10.0


def _minimum_state_copy(folder):
    d = os.path.join(folder, 'sbw')
    shutil.copytree(os.path.dirname(SBW), d)
    path = os.path.join(d, 'sbw.yaml')
    with open(path) as f:
        raw = yaml.safe_load(f)
    raw['aerodynamics']['rfa'] = {
        'method': 'minimum-state', 'lag_roots': zaero_lag_roots(5.0, 32).tolist(),
        # A2 of Q_hh held at zero: with it free the fit makes M - q (b/U)^2 A2 indefinite
        'constraints': {'da0': 1, 'da2': -1},
        'gust_constraints': {'da0': 1, 'da1': -1, 'da2': -1}}
    with open(path, 'w') as f:
        yaml.safe_dump(raw, f)
    return path


def _measure(path, rounds=3):
    model = load_model(path)
    g = model.gusts[0]
    gust = OneMinusCosineGust(g['amplitude'], g['length'], U, g['delay'])
    db = RuntimeDatabase(model, DT, [U])
    trimmed_simulation(model, U, '2.5g', 0.1, DT, disturbances=[gust], database=db)  # warm
    best = float('inf')
    for _ in range(rounds):
        t0 = time.perf_counter()
        r = trimmed_simulation(model, U, '2.5g', T, DT, disturbances=[gust], database=db)
        best = min(best, time.perf_counter() - t0)
    steps = len(r.t) - 1
    checked = model.aero.verification or {}
    return {'states': len(state_names(model)), 'steps': steps, 'seconds': best,
            'steps_per_s': steps / best, 'method': model.aero.method, 'status': r.status,
            'dense_grid_error': {k: round(v.as_dict()['worst_norm_error'], 4)
                                 for k, v in checked.items()}}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--json', metavar='FILE')
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = {'roger (shipped, baseline)': _measure(SBW),
               'minimum-state 32': _measure(_minimum_state_copy(tmp))}
    for name, r in out.items():
        print(f'{name:28s} {r["states"]:4d} states  {r["steps_per_s"]:10.0f} steps/s '
              f'({r["steps"]} steps in {r["seconds"]:.3f} s, {r["status"]}); dense-grid '
              f'error {r["dense_grid_error"]}')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(out, f, indent=1)


if __name__ == '__main__':
    main()
