"""A free plunging airfoil entering a gust: the gust in stations against Kussner's exact
solution (docs/figures/gust_stations_kussner.png; issue 22 item 4).

The exact Volterra solution from Wagner's and Kussner's functions, the 2-D airfoil with its
gust in 4, 16 and 32 Kussner-Schwarz stations (each fed its delay), and one fitted Sears
column; the gust front rises over half a semichord. The models and the reference are those
of ``test/test_gust_stations.py``. Run from the repository root, about half a minute:
``python docs/gust_stations_figure.py``.
"""
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, 'test'))        # the test's models and reference

from aeroservo_sim.analysis.plots import _figure, save  # noqa: E402
from aeroservo_sim.engine.simulate import simulate  # noqa: E402
from aeroservo_sim.model.schema import model_from_dict  # noqa: E402
from test_gust_stations import RISE, RampGust, _ramp_reference, station_airfoil  # noqa: E402
from test_wagner_kussner import B, RHO, SPEED, plunge_model  # noqa: E402

MU = (5, 100)


def load_factor(model, gust, dt):
    res = simulate(model, SPEED, 30 * B / SPEED, dt=dt, disturbances=[gust], backend='numpy')
    a = -res.y[:, res.outputs.index('h_ddot')]
    return res.t * SPEED / B, model.regions[0].M[0, 0] * a / (2 * np.pi * RHO * SPEED * B)


def main(path):
    dt = 0.025 * B / SPEED
    gust = RampGust(1.0, RISE * B / SPEED, SPEED)
    fig, axes = _figure(len(MU), 1, figsize=(8, 7), sharex=True)
    with tempfile.TemporaryDirectory() as tmp:
        for ax, mu in zip(axes, MU):
            s_ref, K_ref = _ramp_reference(mu)
            ax.plot(s_ref, K_ref, color='k', lw=2.0, label='exact (Wagner, Kussner: Volterra)')
            for n, color in ((4, 'C1'), (16, 'C2'), (32, 'C0')):
                raw, _ = station_airfoil(Path(tmp), mu, n)
                s, K = load_factor(model_from_dict(raw, '<airfoil>', tmp), gust, dt)
                ax.plot(s, K, color=color, lw=1.0, label=f'{n} gust stations, each its delay')
            s, K = load_factor(plunge_model(mu, gust_lag_roots=np.geomspace(0.02, 2.0, 8)),
                               gust, dt)
            ax.plot(s, K, color='C3', lw=1.0, ls='--', label='one fitted Sears column, 8 lags')
            ax.set_xlim(0, 30)
            ax.set_ylabel(f'mu = {mu}: mu a / 2\n(load / quasi-steady)', fontsize=9)
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8, loc='lower right')
        axes[-1].set_xlabel('s = U t / b [semichords] (the gust front at the leading edge at '
                            f's = 0, risen by s = {RISE:g})')
        fig.suptitle('A free plunging airfoil entering a gust: the gust in stations converges '
                     "to Kussner's exact solution", fontsize=10)
        save(fig, path)
    return path


if __name__ == '__main__':
    print(main(os.path.join(ROOT, 'docs', 'figures', 'gust_stations_kussner.png')))
