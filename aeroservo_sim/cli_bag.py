"""``aeroservo-sim analyze BAG``: summary (or ``--json``) and a figure of a recorded run.

Needs no ROS: bags are read with ``rosbags`` (:mod:`aeroservo_sim.bag`).
"""
import json
import os

import numpy as np

from .errors import InputError

__all__ = ['register', 'cmd_analyze', 'bag_figure']


def register(sub):
    """Add the ``analyze`` command to an argparse sub-parser collection."""
    from .cli import nonnegative_float
    a = sub.add_parser('analyze', help='summarize a recorded bag (same keys as simulate '
                                       '--json) and optionally plot it')
    a.add_argument('bag', metavar='BAG', help='rosbag2 folder written by run --record')
    a.add_argument('--json', action='store_true', help='print one JSON object')
    a.add_argument('--plot', metavar='PNG', help='write time histories, phase planes and '
                                                 'spectra to PNG')
    a.add_argument('--settle-time', type=nonnegative_float, default=None, metavar='T',
                   help='start of the settled part [s] (default: second half of the run)')
    a.set_defaults(func=cmd_analyze)
    return a


def _shown(values, unit):
    """Plot units: degrees for angles, mm for metres."""
    values = np.asarray(values, float)
    if unit == 'rad':
        return np.degrees(values), 'deg'
    if unit == 'm':
        return values * 1e3, 'mm'
    return values, unit


def _rate_unit(unit):
    return {'deg': 'deg/s', 'mm': 'mm/s'}.get(unit, f'{unit}/s' if unit else '1/s')


def bag_figure(series, summary, path, title=''):
    """One PNG: time histories (left), phase planes (middle), power spectra (right).

    Parameters
    ----------
    series : dict
        :func:`aeroservo_sim.bag.bag_series` output.
    summary : dict
        :func:`aeroservo_sim.bag.analyze_bag` output (regime, frequency, settle time).
    path : str
        Output PNG (written atomically).
    """
    from scipy.signal import welch
    from .plots import _plt, save
    plt = _plt()
    t, names, units = series['t'], series['names'], series['units']
    sig, rates = series['signals'], series['rates']
    settle = summary.get('settle_time', t[0])
    settled = t >= settle - 1e-12
    rows = max(len(names), 3)
    fig, axes = plt.subplots(rows, 3, figsize=(15, 3.0 * rows + 0.8),
                             gridspec_kw={'width_ratios': [1.7, 1, 1]})
    axes = np.atleast_2d(axes)
    shown = {n: _shown(sig[:, i], units.get(n, '')) for i, n in enumerate(names)}
    shown_rate = {n: _shown(rates[n], units.get(n, ''))[0] for n in names}
    # -- time histories, region switches shaded -------------------------------------------
    region = series.get('region')
    for i in range(rows):
        ax = axes[i, 0]
        if i >= len(names):
            ax.axis('off')
            continue
        n = names[i]
        vals, u = shown[n]
        ax.plot(t, vals, lw=0.7, color='C0')
        ax.axvline(settle, color='0.4', ls=':', lw=1.0)
        ax.set_ylabel(f'{n} [{u}]' if u else n)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.set_title('time histories (dotted: start of the settled part)', fontsize=10)
        if i == len(names) - 1:
            ax.set_xlabel('time t [s]')
        if region is not None and i == len(names) - 1:
            ax.text(0.01, 0.02, f'{summary.get("region_switches", 0)} region switches',
                    transform=ax.transAxes, fontsize=8, color='0.3')
    # -- phase planes ------------------------------------------------------------------------
    planes = []
    if 'beta' in names:
        planes.append(('beta', 'beta_dot'))
    if 'alpha' in names and 'h' in names:
        planes.append(('h', 'alpha'))
    if 'alpha' in names:
        planes.append(('alpha', 'alpha_dot'))
    for n in names:
        if len(planes) >= rows:
            break
        if (n, f'{n}_dot') not in planes:
            planes.append((n, f'{n}_dot'))
    for i in range(rows):
        ax = axes[i, 1]
        if i >= len(planes):
            ax.axis('off')
            continue
        xn, yn = planes[i]
        xv, xu = shown[xn]
        if yn.endswith('_dot'):
            yv, yu = shown_rate[xn], _rate_unit(xu)
            ylabel = f'd{xn}/dt [{yu}]'
        else:
            yv, yu = shown[yn]
            ylabel = f'{yn} [{yu}]'
        ax.plot(xv[~settled], yv[~settled], lw=0.4, color='0.7', label='transient')
        ax.plot(xv[settled], yv[settled], lw=0.6, color='C3', label='settled')
        ax.set_xlabel(f'{xn} [{xu}]')
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.set_title('phase planes', fontsize=10)
            ax.legend(fontsize=7, loc='upper right')
    # -- spectra of the settled part ---------------------------------------------------------
    dt = float(series['dt'])
    f0 = summary.get('frequency') or 0.0
    fmax = min(0.5 / dt, max(50.0, 4 * f0))
    for i in range(rows):
        ax = axes[i, 2]
        if i >= len(names):
            ax.axis('off')
            continue
        n = names[i]
        vals, u = shown[n]
        x = vals[settled]
        if x.size >= 16 and np.any(x != x[0]):
            f, pxx = welch(x - x.mean(), fs=1.0 / dt, nperseg=min(x.size, 4096))
            sel = (f > 0) & (f <= fmax)
            p = np.maximum(pxx[sel], 1e-300)
            ax.semilogy(f[sel], p, lw=0.8, color='C0')
            ax.set_ylim(p.max() * 1e-10, p.max() * 10)    # ten decades below the peak
        if f0 > 0:
            ax.axvline(f0, color='C3', ls='--', lw=0.8, label=f'{f0:.2f} Hz')
            ax.legend(fontsize=7, loc='upper right')
        ax.set_xlim(0, fmax)
        ax.set_ylabel(f'PSD {n} [{u}²/Hz]' if u else f'PSD {n}')
        ax.grid(alpha=0.3, which='both')
        if i == 0:
            ax.set_title('power spectral density (settled part)', fontsize=10)
        if i == len(names) - 1:
            ax.set_xlabel('frequency [Hz]')
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    save(fig, path)


def cmd_analyze(args):
    from .bag import analyze_bag, bag_series, read_bag
    if args.plot and not args.plot.lower().endswith('.png'):
        raise InputError(f'the plot must be a .png file, got {args.plot!r}', '--plot')
    if args.plot and not os.path.isdir(os.path.dirname(os.path.abspath(args.plot))):
        raise InputError('the output folder does not exist', args.plot)
    bag = read_bag(args.bag)
    out = analyze_bag(args.bag, args.settle_time, bag=bag)
    info = bag.plant_info or {}
    units = {c['name']: c.get('unit', '') for c in info.get('coordinates', [])}
    if args.plot:
        series = bag_series(bag)
        speed = f' at U = {out["speed"]:g} m/s' if out.get('speed') is not None else ''
        title = (f'{info.get("model", "recorded run")}{speed}: {out["regime"]}, '
                 f'{out["frequency"]:.2f} Hz  ({os.path.basename(os.path.abspath(args.bag))}, '
                 f'{out["steps"]} steps, model {out.get("model_hash") or "?"})')
        bag_figure(series, out, args.plot, title)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f'bag: {out["bag"]} (model {info.get("model", "?")}, hash '
          f'{out.get("model_hash") or "?"})')
    print(f'regime: {out["regime"]}  ({out["steps"]} steps, status {out["status"]}, '
          f'{out["region_switches"]} region switches)')
    print(f'dominant frequency: {out["frequency"]:.3f} Hz (of {out["reference"]})')
    for name, value in out['rms'].items():
        unit = units.get(name, '')
        shown = f'{np.degrees(value):.4f} deg' if unit == 'rad' else f'{value:.6g} {unit}'
        print(f'RMS {name}: {shown}')
    if args.plot:
        print(f'plot: {args.plot}')
    return 0
