"""Figures a person reads: labelled axes, SI units, degrees for angles."""
import os

import numpy as np

__all__ = ['flutter_figure', 'parameter_sweep_figure', 'time_history_figure',
           'response_sweep_figure', 'delay_sweep_figure', 'bag_figure', 'save']

_ANGLE_UNITS = ('rad',)


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def save(fig, path):
    """Save atomically: a failed write leaves no partial PNG behind."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, '.' + os.path.basename(path) + '.tmp')
    try:
        fig.savefig(tmp, dpi=110, format='png')
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
        _plt().close(fig)


def _display(values, unit):
    """Angles in degrees on plots; everything else as is."""
    if unit == 'rad':
        return np.degrees(values), 'deg'
    if unit == 'rad/s':
        return np.degrees(values), 'deg/s'
    return values, unit


def flutter_figure(results, path, title='', max_frequency=None):
    """Frequency and damping ratio vs airspeed for each region, flutter points marked."""
    plt = _plt()
    fig, (ax_f, ax_z) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for i, res in enumerate(results):
        c = colors[i % len(colors)]
        ax_f.plot(res.speeds, res.frequency, '.', ms=2.5, color=c)
        ax_z.plot(res.speeds, res.damping, '.', ms=2.5, color=c)
        label = res.region if res.flutter_speed is None else \
            f'{res.region}: U_F = {res.flutter_speed:.2f} m/s, {res.flutter_frequency:.2f} Hz'
        osc = getattr(res, 'oscillatory_speed', None)
        if res.kind == 'divergence':
            label = f'{res.region}: divergence {res.flutter_speed:.1f} m/s' + (
                '' if osc is None else f', flutter {osc:.1f} m/s, '
                                       f'{res.oscillatory_frequency:.2f} Hz')
            if osc is not None:
                ax_z.axvline(osc, color=c, ls=':', lw=0.8)
        ax_f.plot([], [], 'o', color=c, label=label)
        if res.flutter_speed is not None:
            ax_z.axvline(res.flutter_speed, color=c, ls='--', lw=0.8)
    ax_f.set_ylabel('frequency [Hz]')
    if max_frequency:
        ax_f.set_ylim(0, max_frequency)
    ax_f.legend(fontsize=8)
    ax_z.axhline(0, color='k', lw=0.6)
    ax_z.set_ylim(-0.3, 0.5)
    ax_z.set_ylabel('damping ratio [-]')
    ax_z.set_xlabel('airspeed U [m/s]')
    ax_f.set_title(title or 'Linear flutter analysis of the sub-linear systems')
    for ax in (ax_f, ax_z):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save(fig, path)


def parameter_sweep_figure(name, points, path, unit=''):
    """Flutter speed and frequency vs a structural parameter (the seed's Fig. 6)."""
    plt = _plt()
    v = np.array([p['value'] for p in points])
    u = np.array([np.nan if p['flutter_speed'] is None else p['flutter_speed'] for p in points])
    f = np.array([np.nan if p['flutter_frequency'] is None else p['flutter_frequency']
                  for p in points])
    fig, (ax_u, ax_f) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    ax_u.plot(v, u, 'o-', ms=3)
    ax_u.set_ylabel('flutter speed [m/s]')
    ax_f.plot(v, f, 'o-', ms=3, color='C3')
    ax_f.set_ylabel('flutter frequency [Hz]')
    ax_f.set_xlabel(f'{name} [{unit}]' if unit else name)
    ax_u.set_title(f'Linear flutter speed and frequency vs {name}')
    for ax in (ax_u, ax_f):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save(fig, path)


def time_history_figure(t, series, path, title='', regions=None):
    """Stacked time histories; ``series`` is a list of (name, unit, values)."""
    plt = _plt()
    rows = len(series) + (1 if regions is not None else 0)
    fig, axes = plt.subplots(rows, 1, figsize=(9, 1.9 * rows + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (name, unit, values) in zip(axes, series):
        vals, u = _display(np.asarray(values), unit)
        ax.plot(t, vals, lw=0.8)
        ax.set_ylabel(f'{name} [{u}]' if u else name)
        ax.grid(alpha=0.3)
    if regions is not None:
        ax = axes[-1]
        ax.step(t, regions[0], where='post', lw=0.8, color='C2')
        ax.set_yticks(range(len(regions[1])))
        ax.set_yticklabels(regions[1], fontsize=7)
        ax.set_ylabel('region')
    axes[-1].set_xlabel('time t [s]')
    axes[0].set_title(title)
    fig.tight_layout()
    save(fig, path)


def response_sweep_figure(rows, path, flutter_speed, experiment=None, coordinates=None,
                          units=None):
    """RMS amplitude and frequency vs U/U_F with the measured points (the seed's Fig. 7)."""
    plt = _plt()
    coordinates = coordinates or list(rows[0]['rms'])
    units = units or {}
    ratio = np.array([r['speed'] for r in rows]) / flutter_speed
    fig, axes = plt.subplots(len(coordinates) + 1, 1, figsize=(8, 2.3 * (len(coordinates) + 1)),
                             sharex=True)
    markers = {'rest': '.', 'decay': 'v', 'periodic_lco': 's', 'chaotic': 'x', 'harmonic_lco': 'o',
               'divergent': '^'}
    for ax, name in zip(axes, coordinates):
        unit = units.get(name, '')
        vals = np.array([r['rms'][name] if r['regime'] != 'divergent' else np.nan
                         for r in rows])
        if unit == 'rad':
            vals, shown = np.degrees(vals), 'deg'
        elif unit == 'm':
            vals, shown = vals * 100, 'cm'
        else:
            shown = unit
        ax.plot(ratio, vals, '-', color='C0', lw=0.8, label='present (discrete state-space)')
        for regime, m in markers.items():
            sel = np.array([r['regime'] == regime for r in rows])
            if sel.any():
                ax.plot(ratio[sel], vals[sel], m, color='C0', ms=4, mfc='none')
        if experiment and name in experiment:
            ex, ey, eu = experiment[name]
            ax.plot(ex, ey, 'D', color='C3', ms=4, label=f'experiment, Conner et al. 1997 [{eu}]')
        ax.set_ylabel(f'RMS {name} [{shown}]')
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc='upper left')
    ax = axes[-1]
    freqs = np.array([r['frequency'] if r['regime'] not in ('decay', 'rest') else np.nan
                      for r in rows])
    for regime, m in markers.items():
        sel = np.array([r['regime'] == regime for r in rows])
        if sel.any():
            ax.plot(ratio[sel], freqs[sel], m, ms=4, label=regime.replace('_', ' '))
    ax.set_ylabel('frequency [Hz]')
    ax.set_xlabel(f'U / U_F  (U_F = {flutter_speed:.2f} m/s)')
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    axes[0].set_title('RMS amplitude after transients vs airspeed')
    fig.tight_layout()
    save(fig, path)


def delay_sweep_figure(rows, path, open_loop=None):
    """Closed-loop flutter speed vs transport delay."""
    plt = _plt()
    d = np.array([r['delay_steps'] for r in rows])
    dt = rows[0]['delay_s'] / rows[0]['delay_steps'] if rows[0]['delay_steps'] else None
    u = np.array([np.nan if r['flutter_speed'] is None else r['flutter_speed'] for r in rows])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(d, u, 'o-')
    if open_loop:
        ax.axhline(open_loop, color='k', ls='--', lw=0.8, label=f'open loop {open_loop:.2f} m/s')
        ax.legend()
    ax.set_xlabel('transport delay [steps]' + (f' (1 step = {dt * 1e3:g} ms)' if dt else ''))
    ax.set_ylabel('closed-loop flutter speed [m/s]')
    ax.set_title('Closed-loop stability boundary vs loop delay')
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save(fig, path)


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
        :func:`aeroservo_sim.bags.reader.bag_series` output.
    summary : dict
        :func:`aeroservo_sim.bags.reader.analyze_bag` output (regime, frequency, settle time).
    path : str
        Output PNG (written atomically).
    """
    from scipy.signal import welch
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
