"""The strut-braced wing's 2.5 g gust response, time domain against frequency domain
(docs/figures/sbw_gust_frequency_reference.png; issue 22, item 5).

The time integration (the shipped model: the switched discrete state space with its 8-lag
Roger fit, the gust in 9 stations each fed its delay, from the trim) against the
frequency-domain response of the nominal region from the tabulated forces
(:func:`aeroservo_sim.analysis.frequency.gust_response`: the model's dense verification
table where it has one, else its 12-point table, interpolated linearly).
Run from the repository root, a few seconds: ``python docs/frequency_reference_figure.py``.
"""
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from aeroservo_sim.analysis.frequency import (gust_response, response_difference,  # noqa: E402
                                              signal_histories)
from aeroservo_sim.analysis.plots import _figure, save  # noqa: E402
from aeroservo_sim.analysis.trim import trimmed_simulation  # noqa: E402
from aeroservo_sim.engine.disturbances import OneMinusCosineGust  # noqa: E402
from aeroservo_sim.model.schema import load_model  # noqa: E402

SBW = os.path.join(ROOT, 'config', 'models', 'sbw', 'sbw.yaml')
SPEED = 198.12                 # m/s, the deck's NLFLTR speed
#: the four signals (grid 63: the wing tip) and their panels: (key, label, unit, scale)
SIGNALS = {'strut_force': 'forcet1_8001', 'wing_force': 'forcet1_1',
           'tip_deflection': ('gridgt3_63', 'elastic'), 'tip_acceleration': 'gridgt3_63'}
PANELS = (('strut_force', 'strut axial force', 'MN', 1e-6),
          ('wing_force', 'wing axial force', 'MN', 1e-6),
          ('tip_deflection', 'tip deflection (elastic)', 'm', 1.0),
          ('tip_acceleration', 'tip vertical acceleration', 'm/s$^2$', 1.0))


def figure(path, duration=10.0, dt=1e-3):
    model = load_model(SBW)
    g = model.gusts[0]
    gust = OneMinusCosineGust(g['amplitude'], g['length'], SPEED, g['delay'])
    ref = gust_response(model, SPEED, gust, duration, dt, region='nominal')
    sim = trimmed_simulation(model, SPEED, '2.5g', duration, dt, disturbances=[gust])
    a = signal_histories(model, sim, SIGNALS, ref.rigid)
    b = signal_histories(model, ref, SIGNALS, ref.rigid, datum=False)
    table = ('dense verification table' if ref.table == 'verify' else
             f'the {ref.meta["n_k"]}-point table')
    fig, axes = _figure(4, 1, figsize=(9, 10.5), sharex=True)
    diffs = {}
    for ax, (key, label, unit, scale) in zip(axes, PANELS):
        d = diffs[key] = response_difference(a[key], b[key])
        ax.plot(sim.t, a[key] * scale, lw=1.1, color='C0',
                label='time domain: shipped model (8-lag Roger fit, the gust in 9 stations)')
        ax.plot(ref.t, b[key] * scale, lw=1.1, ls='--', color='C3',
                label=f'frequency domain: {table}, linear in k')
        ax.set_ylabel(f'{label}\n[{unit}]', fontsize=9)
        ax.set_title(f'{label}: difference RMS {100 * d.rms:.0f} % of the reference RMS; '
                     f'max {100 * d.peak_max:+.0f} %, min {100 * d.peak_min:+.0f} %',
                     fontsize=9)
        ax.grid(alpha=0.3)
        ax.axvline(gust.delay, color='k', lw=0.6, ls=':')
    axes[0].legend(fontsize=8, loc='lower right')
    axes[-1].set_xlabel(f'time [s] (gust front at the first gust station at {gust.delay:.3f} s, '
                        'dotted)')
    fig.suptitle(f'Strut-braced wing, 2.5 g trim + 1-cosine gust {g["amplitude"]:.2f} m/s, '
                 f'{g["length"]:.0f} m, {SPEED:g} m/s: deviations from the trim\n'
                 'acceptance (issue 22): RMS difference <= 10 %, peaks within 10 %'
                 + ('' if ref.table == 'verify' else '\n(a sparse table\'s reference '
                    'leads the gust, not causal: the acceptance needs a dense table)'),
                 fontsize=10)
    save(fig, path)
    return ref, diffs


if __name__ == '__main__':
    ref, diffs = figure(os.path.join(ROOT, 'docs', 'figures',
                                     'sbw_gust_frequency_reference.png'))
    print(f'reference: {ref.table} table, record {ref.record:.1f} s, wraparound '
          f'{100 * ref.wraparound:.2f} %')
    for key, d in diffs.items():
        print(f'{key:17s} {d}')
