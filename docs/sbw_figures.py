"""Figures of the strut-braced wing (docs/figures/sbw_*.png): V-g / V-f of the sub-systems.

Run from the repository root: ``python docs/sbw_figures.py``.
"""
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from aeroservo_sim.analysis.flutter import flutter_analysis  # noqa: E402
from aeroservo_sim.model.schema import load_model  # noqa: E402
from aeroservo_sim.analysis.plots import _plt, save  # noqa: E402

SEED = {'nominal': (251.0, 3.92), 'strut_buckled': (170.0, 3.75), 'wing_buckled': None}


def flutter_vg(path):
    model = load_model(os.path.join(ROOT, 'config', 'models', 'sbw', 'sbw.yaml'))
    results = flutter_analysis(model, model.flutter_scan, regions=[0, 1, 2])
    plt = _plt()
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    for j, res in enumerate(results):
        ax_f, ax_g = axes[0, j], axes[1, j]
        keep = np.nanmax(res.frequency, axis=0) < 9.0   # structural branches, not lag roots
        f, z = res.frequency[:, keep], res.damping[:, keep]
        ax_f.plot(res.speeds, f, '.', ms=2)
        ax_g.plot(res.speeds, -2 * z, '.', ms=2)      # g = -2 zeta (V-g convention)
        ax_g.axhline(0, color='k', lw=0.6)
        u, fr = res.oscillatory_speed, res.oscillatory_frequency
        text = f'{res.region}'
        if res.kind == 'divergence':
            ax_g.axvline(res.flutter_speed, color='k', ls='--', lw=0.8)
            text += f'\ndivergence {res.flutter_speed:.0f} m/s'
        if u is not None:
            ax_g.axvline(u, color='r', ls='--', lw=0.8)
            ax_f.plot([u], [fr], 'r*', ms=10)
            text += f'\nflutter {u:.0f} m/s, {fr:.2f} Hz'
        if SEED[res.region]:
            us, fs = SEED[res.region]
            ax_f.plot([us], [fs], 'ks', mfc='none', ms=9)
            text += f'\nseed (ZONA6) {us:.0f} m/s, {fs:.2f} Hz'
        else:
            text += '\nseed: "very low"'
        ax_f.set_title(text, fontsize=9)
        ax_f.set_ylim(0, 8)
        ax_g.set_ylim(-0.6, 0.3)
        ax_g.set_xlabel('airspeed [m/s]')
        for ax in (ax_f, ax_g):
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel('frequency [Hz]')
    axes[1, 0].set_ylabel('structural damping g = -2 zeta')
    fig.suptitle('Strut-braced wing, M = 0.53, sea level: 15 strut-buckled modes, '
                 'doublet lattice, 8-lag Roger fit (star: here, square: seed Table 1)',
                 fontsize=10)
    fig.tight_layout()
    save(fig, path)
    return results




def transients(path13, path14, speed=198.12):
    """The seed's Figs 13 (2.5 g) and 14 (-1 g): trim + 1-cosine gust, 0-10 s at 1 ms."""
    from aeroservo_sim.engine.disturbances import OneMinusCosineGust
    from aeroservo_sim.analysis.trim import trimmed_simulation
    model = load_model(os.path.join(ROOT, 'config', 'models', 'sbw', 'sbw.yaml'))
    gust = model.gusts[0]
    g = OneMinusCosineGust(gust['amplitude'], gust['length'], speed, gust['delay'])
    thresholds = [p.breakpoints[0] for p in model.nonlinear_parameters]
    plt = _plt()
    runs = {}
    for case, path, fig_no in (('2.5g', path13, 13), ('-1g', path14, 14)):
        r = trimmed_simulation(model, speed, case, 10.0, 1e-3, disturbances=[g])
        runs[case] = r
        y = {n: r.y[:, i] for i, n in enumerate(r.outputs)}
        fig, ax = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
        for a, key, thr, label in ((ax[0], 'forcet1_1', thresholds[0], 'wing axial force'),
                                   (ax[1], 'forcet1_8001', thresholds[1], 'strut axial force')):
            a.plot(r.t, y[key] / 1e6, lw=0.9)
            a.axhline(thr / 1e6, color='r', ls='--', lw=0.8, label='buckling force')
            a.set_ylabel(f'{label} [MN]')
            a.legend(fontsize=8, loc='upper left')
        ax[2].plot(r.t, y['gridgt3_63'], lw=0.8, label='wing tip (grid 63)')
        ax[2].plot(r.t, y['gridgt3_43'], lw=0.8, label='wing-strut junction (grid 43)')
        ax[2].set_ylabel('vertical acceleration [m/s^2]')
        ax[2].legend(fontsize=8, loc='upper left')
        ax[3].plot(r.t, y['strut_elongation'] * 1e3, lw=0.8)
        ax[3].set_ylabel('strut elongation 8035-8041 [mm]')
        ax[3].set_xlabel('time [s]')
        switched = np.nonzero(r.region != r.region[0])[0]
        note = (f'first switch at {r.t[switched[0]]:.3f} s' if switched.size else
                'no switch: nominal throughout')
        for a in ax:
            a.grid(alpha=0.3)
            if switched.size:
                a.axvline(r.t[switched[0]], color='k', ls=':', lw=0.8)
        alpha = np.degrees(r.meta['trim']['alpha'])
        ax[0].set_title(f'Seed Fig. {fig_no}: {case} trim (alpha {alpha:.3f} deg) + 1-cosine gust '
                        f'{gust["amplitude"]:.2f} m/s, {gust["length"]:.0f} m, 1 s delay, '
                        f'{speed:g} m/s\n{note}; status {r.status}', fontsize=9)
        fig.tight_layout()
        save(fig, path)
    return runs


if __name__ == '__main__':
    out = os.path.join(ROOT, 'docs', 'figures')
    if '--transients-only' not in sys.argv:
        for r in flutter_vg(os.path.join(out, 'sbw_flutter.png')):
            print(r.as_dict())
    for case, r in transients(os.path.join(out, 'sbw_fig13_2.5g.png'),
                              os.path.join(out, 'sbw_fig14_-1g.png')).items():
        sw = np.nonzero(r.region != r.region[0])[0]
        print(case, r.status, r.diverged_at, None if not sw.size else r.t[sw[0]])
