"""Open vs closed loop on the actuated Conner airfoil with freeplay (figures for the README).

python docs/closed_loop.py        # about a minute on 2 cores
"""
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from aeroservo_sim.analysis.plots import _plt, save  # noqa: E402
from aeroservo_sim.model.schema import load_model  # noqa: E402
from aeroservo_sim.analysis.sweep import response_sweep  # noqa: E402

MODEL = os.path.join(ROOT, 'config', 'models', 'conner_actuated.yaml')
CTRL = os.path.join(ROOT, 'config', 'controllers', 'flutter_suppression.yaml')
FIG = os.path.join(ROOT, 'docs', 'figures')
U_F = 23.83


def main():
    model = load_model(MODEL)
    ratios = np.round(np.arange(0.3, 1.21, 0.05), 3)
    speeds = ratios * U_F
    rows = {}
    for label, ctrl in (('open loop', None), ('closed loop (LQG)', CTRL)):
        rows[label] = response_sweep(model, speeds, 20.0, 1e-3, one_cycle=np.radians(20),
                                     controller=ctrl, processes=2)
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for (label, rr), marker in zip(rows.items(), ('s--', 'o-')):
        for ax, name, scale, unit in zip(axes, ('h', 'alpha', 'beta'), (100, 180 / np.pi,
                                                                         180 / np.pi),
                                         ('cm', 'deg', 'deg')):
            vals = np.array([r['rms'][name] * scale if r['regime'] != 'divergent' else np.nan
                             for r in rr])
            ax.semilogy(ratios, np.maximum(vals, 1e-6), marker, ms=4, label=label)
            ax.set_ylabel(f'RMS {name} [{unit}]')
            ax.grid(alpha=0.3, which='both')
        div = [x for x, r in zip(ratios, rr) if r['regime'] == 'divergent']
        if div:
            axes[0].axvline(min(div), color='C0' if label == 'open loop' else 'C1', lw=0.8,
                            ls=':', label=f'{label}: divergent from {min(div):.2f} U_F')
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel(f'U / U_F (open-loop U_F = {U_F} m/s)')
    axes[0].set_title('Actuated Conner airfoil with freeplay: open vs closed loop\n'
                      '(20 s runs from a one-cycle flap oscillation; decayed runs at the floor)')
    fig.tight_layout()
    save(fig, os.path.join(FIG, 'closed_loop_rms.png'))
    summary = {label: [{'u_over_uf': float(x), 'regime': r['regime'],
                        'frequency': r['frequency'], 'rms': r['rms']}
                       for x, r in zip(ratios, rr)] for label, rr in rows.items()}
    with open(os.path.join(FIG, 'closed_loop_rms.json'), 'w') as f:
        json.dump(summary, f, indent=1)
    for label, rr in rows.items():
        print(label, [(float(x), r['regime']) for x, r in zip(ratios, rr)])


if __name__ == '__main__':
    main()
