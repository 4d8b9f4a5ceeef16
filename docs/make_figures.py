"""Regenerate the README's validation figures into docs/figures/ (about a minute).

python docs/make_figures.py
"""
import json
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from aeroservo_sim.engine.disturbances import OneMinusCosineGust  # noqa: E402
from aeroservo_sim.model.schema import load_model  # noqa: E402
from aeroservo_sim.analysis.plots import save, time_history_figure, _plt  # noqa: E402
from aeroservo_sim.analysis.reference import convergence_study, observed_order  # noqa: E402
from aeroservo_sim.engine.simulate import one_cycle_flap, simulate  # noqa: E402

FIG = os.path.join(ROOT, 'docs', 'figures')
CONNER = os.path.join(ROOT, 'config', 'models', 'conner_freeplay.yaml')


def cli(*args):
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, '-m', 'aeroservo_sim.cli', *args], env=env,
                          check=True, capture_output=True, text=True).stdout


def time_histories(model):
    for speed in (6.453, 10.3, 17.447):
        res = simulate(model, speed, 8.0, 1e-3,
                       disturbances=[one_cycle_flap(model, np.radians(20), 3.0)])
        units = {c.name: c.unit for c in model.coordinates}
        series = [(n, units[n], res.coordinate(n)) for n in res.coordinates]
        time_history_figure(res.t, series, os.path.join(FIG, f'time_history_{speed:g}.png'),
                            title=f'Conner airfoil with freeplay, U = {speed:g} m/s',
                            regions=(res.region, res.regions))


def convergence():
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5))
    dts = [0.002, 0.001, 0.0005, 0.00025]
    table = {}
    for path, label, T in ((CONNER, 'freeplay', 0.6),
                           (os.path.join(ROOT, 'test', 'data', 'conner_preload.yaml'),
                            'preloaded freeplay', 0.3)):
        model = load_model(path)
        gust = OneMinusCosineGust(2.0, 6.35, 17.447, 0.05)
        res = convergence_study(model, 17.447, dts, T, disturbances=[gust])
        for mode, marker in (('step', 's--'), ('event', 'o-')):
            p = observed_order(dts, res[mode])
            ax.loglog(np.array(dts) * 1e3, res[mode], marker,
                      label=f'{label}, {mode} switching (order {p:.2f})')
            table[f'{label}/{mode}'] = {'errors': res[mode], 'order': p}
    ax.loglog([0.25, 2], [2e-6, 2e-6 * 64], 'k:', lw=0.8, label='slope 2')
    ax.loglog([0.25, 2], [2e-3, 2e-3 * 8], 'k-.', lw=0.8, label='slope 1')
    ax.set_xlabel('time step dt [ms]')
    ax.set_ylabel('max error of h, alpha, beta / max magnitude [-]')
    ax.set_title('Convergence against solve_ivp (DOP853, rtol 1e-12) with events\n'
                 'U = 17.447 m/s, 1-cosine gust 2 m/s over 25 semichords')
    ax.grid(alpha=0.3, which='both')
    ax.legend(fontsize=7)
    fig.tight_layout()
    save(fig, os.path.join(FIG, 'convergence.png'))
    with open(os.path.join(FIG, 'convergence.json'), 'w') as f:
        json.dump({'dts': dts, **table}, f, indent=1)


if __name__ == '__main__':
    os.makedirs(FIG, exist_ok=True)
    model = load_model(CONNER)
    cli('flutter', '--plot', os.path.join(FIG, 'flutter.png'))
    cli('flutter', '--sweep', 'K_beta=0.1:5:99',
        '--plot', os.path.join(FIG, 'flutter_vs_kbeta.png'))
    time_histories(model)
    convergence()
    cli('sweep', '--speeds', '0.1:1.05:60', '--relative',
        '--plot', os.path.join(FIG, 'rms_vs_speed.png'))
    print('figures written to', FIG)
