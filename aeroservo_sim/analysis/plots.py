"""Figures a person reads: labelled axes, SI units, degrees for angles."""
import os
import re

import numpy as np

__all__ = ['flutter_figure', 'parameter_sweep_figure', 'time_history_figure',
           'response_sweep_figure', 'delay_sweep_figure', 'bag_figure', 'save']

_ANGLE_UNITS = ('rad',)
#: Tick labels of 1e4 and more get a common factor (``1e5`` at the axis end): six-digit labels
#: run into each other on the bag figure's narrow panels.
_SCILIMITS = (-3, 4)


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _figure(*args, **kwargs):
    """``plt.subplots`` with constrained layout: room for the suptitle, titles, offset texts
    (``1e7``) and legends, recomputed at each draw (``tight_layout`` once drew the bag figure's
    suptitle over its column titles).
    """
    return _plt().subplots(*args, layout='constrained', **kwargs)


def _suptitle(fig, text, fontsize=11):
    """The figure's title, wrapped onto more lines where one would be wider than the figure
    (a layout engine makes room for its height, never for its width).
    """
    import textwrap
    title = fig.suptitle(text, fontsize=fontsize)
    room = 0.96 * fig.bbox.width
    renderer = fig.canvas.get_renderer()
    chars = len(text)
    while chars > 20 and title.get_window_extent(renderer).width > room:
        chars = int(chars * 0.9)
        title.set_text(textwrap.fill(text, chars))
    return title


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


def _ylabel(name, unit, width=30):
    """``name [unit]`` wrapped onto lines of ``width`` characters (an output's label, ``wing
    tip vertical acceleration (grid 63)``, is longer than a panel is high).
    """
    import textwrap
    text = f'{name} [{unit}]' if unit else name
    return textwrap.fill(text, width) if len(text) > width else text


def _display(values, unit):
    """Angles in degrees on plots; everything else as is."""
    if unit == 'rad':
        return np.degrees(values), 'deg'
    if unit == 'rad/s':
        return np.degrees(values), 'deg/s'
    return values, unit


def flutter_figure(results, path, title='', max_frequency=None, pk=None):
    """Frequency and damping ratio vs airspeed for each region, flutter points marked; with
    ``pk`` (a :class:`~aeroservo_sim.analysis.pk.PKResult` per region) the p-k branches on the
    tabulated forces as lines beside the state space's roots (dots).
    """
    plt = _plt()
    fig, (ax_f, ax_z) = _figure(2, 1, figsize=(8, 7), sharex=True)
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
        if pk is not None and pk[i] is not None:
            ax_f.plot(pk[i].speeds, pk[i].frequency, '-', lw=0.7, color=c, alpha=0.8)
            ax_z.plot(pk[i].speeds, pk[i].damping, '-', lw=0.7, color=c, alpha=0.8)
    if pk is not None:
        ax_f.plot([], [], '-', color='0.4', lw=0.7,
                  label='lines: p-k on the tabulated forces (no fit)')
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
    save(fig, path)


def parameter_sweep_figure(name, points, path, unit=''):
    """Flutter speed and frequency vs a structural parameter (the seed's Fig. 6)."""
    v = np.array([p['value'] for p in points])
    u = np.array([np.nan if p['flutter_speed'] is None else p['flutter_speed'] for p in points])
    f = np.array([np.nan if p['flutter_frequency'] is None else p['flutter_frequency']
                  for p in points])
    fig, (ax_u, ax_f) = _figure(2, 1, figsize=(7, 6.5), sharex=True)
    ax_u.plot(v, u, 'o-', ms=3)
    ax_u.set_ylabel('flutter speed [m/s]')
    ax_f.plot(v, f, 'o-', ms=3, color='C3')
    ax_f.set_ylabel('flutter frequency [Hz]')
    ax_f.set_xlabel(f'{name} [{unit}]' if unit else name)
    ax_u.set_title(f'Linear flutter speed and frequency vs {name}')
    for ax in (ax_u, ax_f):
        ax.grid(alpha=0.3)
    save(fig, path)


def time_history_figure(t, series, path, title='', regions=None, commands=None,
                        command_summary=None, settle_time=None, changes=None):
    """Stacked time histories; ``series`` is a list of (name, unit, values).

    Parameters
    ----------
    t : ndarray (N,)
    series : list of (str, str, ndarray)
        The coordinates (name, unit, values), each with its RMS over the settled part.
    path : str
        Output PNG.
    title : str
    regions : (ndarray, list of str), optional
        The active region of each step and the region names: a timeline at the bottom.
    commands : list of (str, str, ndarray), optional
        The controller's command channels: their time histories below the coordinates and
        their power spectra (settled part) beside them.
    command_summary : dict, optional
        :func:`aeroservo_sim.analysis.response.command_summary` of ``commands``: RMS, peak and
        the time at the limit in each command's legend.
    settle_time : float, optional
        Start of the settled part (default: half the run).
    changes : list of (float, str), optional
        Run-time changes (an airspeed change: ``(t, 'U = 10.3 m/s')``), marked on every
        time history.
    """
    t = np.asarray(t, float)
    commands = list(commands or [])
    settle = t[0] + 0.5 * (t[-1] - t[0]) if settle_time is None else settle_time
    settled = t >= settle - 1e-12
    rows = len(series) + len(commands) + (1 if regions is not None else 0)
    cols = 2 if commands else 1
    fig, axes = _figure(rows, cols, figsize=(9 + 3.5 * (cols - 1), 1.9 * rows + 0.6),
                        squeeze=False, gridspec_kw={'width_ratios': [3, 1.2][:cols]})
    left = axes[:, 0]
    for ax in left[1:]:
        ax.sharex(left[0])
    for ax, (name, unit, values) in zip(left, series):
        vals, u = _display(np.asarray(values), unit)
        rms = float(np.std(vals[settled])) if settled.any() else float('nan')
        ax.plot(t, vals, lw=0.8, label=f'RMS {rms:.3g}{" " + u if u else ""} (settled)')
        # a panel is 1.9 in high: some 22 characters of a label on a line
        ax.set_ylabel(_ylabel(name, u, 22), fontsize=9 if len(name) > 12 else None)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc='upper right')
    for i, (name, unit, values) in enumerate(commands):
        ax = left[len(series) + i]
        _command_panel(ax, t, name, unit, values, (command_summary or {}).get(name))
        _command_spectrum(axes[len(series) + i, 1], name, unit, values, settled,
                          float(np.median(np.diff(t))) if len(t) > 1 else 1.0)
    if cols > 1:
        for i in list(range(len(series))) + ([rows - 1] if regions is not None else []):
            axes[i, 1].axis('off')
    if regions is not None:
        _region_timeline(left[-1], t, regions[0], regions[1])
    for ax in left:
        if ax is not left[-1]:
            ax.tick_params(labelbottom=False)
    _mark_changes(left, changes)
    left[-1].set_xlabel('time t [s]')
    left[0].set_title(title)
    save(fig, path)


def _command_panel(ax, t, name, unit, values, summary):
    """A command's time history; its RMS, peak and time at the limit in the legend, the
    limit as dashed lines.
    """
    vals, u = _display(np.asarray(values, float), unit)
    factor = _display(np.ones(1), unit)[0][0]          # SI -> the unit shown
    label = 'command'
    if summary and summary.get('peak') is not None:
        su = f' {u}' if u else ''
        rms = summary['rms']
        label = (f'RMS {rms * factor:.3g}{su}, ' if rms is not None else '') + \
            f'peak {summary["peak"] * factor:.3g}{su}'
        if summary.get('limit') is not None:
            lim = summary['limit'] * factor
            label += f', {summary["time_at_limit"]:.3g} s at +-{lim:.3g}{su}'
            ax.axhline(lim, color='C3', ls='--', lw=0.7)
            ax.axhline(-lim, color='C3', ls='--', lw=0.7)
    ax.plot(t, vals, lw=0.8, color='C1', label=label)
    ax.set_ylabel(f'{name} [{u}]' if u else name)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='upper right')
    ax.ticklabel_format(axis='y', style='sci', scilimits=_SCILIMITS)


def _command_spectrum(ax, name, unit, values, settled, dt):
    """The power spectral density of a command over the settled part."""
    from scipy.signal import welch
    vals, u = _display(np.asarray(values, float), unit)
    x = vals[settled]
    x = x[np.isfinite(x)]
    if x.size >= 16 and np.any(x != x[0]):
        f, pxx = welch(x - x.mean(), fs=1.0 / dt, nperseg=min(x.size, 4096))
        sel = f > 0
        p = np.maximum(pxx[sel], 1e-300)
        ax.semilogy(f[sel], p, lw=0.8, color='C1')
        ax.set_ylim(p.max() * 1e-10, p.max() * 10)
        ax.set_xlim(0, min(0.5 / dt, 100.0))
    else:
        ax.text(0.5, 0.5, 'constant command', transform=ax.transAxes, ha='center',
                va='center', fontsize=8, color='0.4')
    ax.set_ylabel(f'PSD [{_psd_unit(u)}]')
    ax.set_xlabel('frequency [Hz]')
    ax.set_title('command spectrum (settled)', fontsize=9)
    ax.grid(alpha=0.3, which='both')


def _region_timeline(ax, t, region, names):
    """The active region of each step, one row per region."""
    ax.step(t, region, where='post', lw=0.8, color='C2')
    ax.set_yticks(range(len(names)))
    ax.set_yticklabels(names, fontsize=7)
    ax.set_ylim(-0.5, len(names) - 0.5)
    ax.set_ylabel('region')
    ax.grid(alpha=0.3)


def _mark_changes(axes, changes):
    """Dotted vertical lines at run-time changes; their labels in the first panel's legend."""
    if not changes:
        return
    for i, (when, label) in enumerate(changes):
        for j, ax in enumerate(axes):
            ax.axvline(when, color='C4', ls='-.', lw=0.9,
                       label=f'{label} at {when:.3f} s' if j == 0 else None)
    axes[0].legend(fontsize=7, loc='upper right')


def response_sweep_figure(rows, path, flutter_speed, experiment=None, coordinates=None,
                          units=None):
    """RMS amplitude and frequency vs U/U_F with the measured points (the seed's Fig. 7)."""
    coordinates = coordinates or list(rows[0]['rms'])
    units = units or {}
    ratio = np.array([r['speed'] for r in rows]) / flutter_speed
    fig, axes = _figure(len(coordinates) + 1, 1, figsize=(8, 2.3 * (len(coordinates) + 1)),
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
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    # the key of the regime markers of every panel, below them: not over the points
    fig.legend(handles, labels, loc='outside lower center', ncol=len(labels), fontsize=8,
               title='regime', title_fontsize=8)
    axes[0].set_title('RMS amplitude after transients vs airspeed')
    save(fig, path)


def delay_sweep_figure(rows, path, open_loop=None):
    """Closed-loop flutter speed vs transport delay."""
    d = np.array([r['delay_steps'] for r in rows])
    dt = rows[0]['delay_s'] / rows[0]['delay_steps'] if rows[0]['delay_steps'] else None
    u = np.array([np.nan if r['flutter_speed'] is None else r['flutter_speed'] for r in rows])
    fig, ax = _figure(figsize=(7, 4.5))
    ax.plot(d, u, 'o-')
    if open_loop:
        ax.axhline(open_loop, color='k', ls='--', lw=0.8, label=f'open loop {open_loop:.2f} m/s')
        ax.legend()
    ax.set_xlabel('transport delay [steps]' + (f' (1 step = {dt * 1e3:g} ms)' if dt else ''))
    ax.set_ylabel('closed-loop flutter speed [m/s]')
    ax.set_title('Closed-loop stability boundary vs loop delay')
    ax.grid(alpha=0.3)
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
    """The unit of a time derivative: deg -> deg/s, m/s -> m/s^2, m/s^2 -> m/s^3."""
    if unit in ('', '-'):
        return '1/s'
    per_second = re.fullmatch(r'(.+)/s(?:\^(\d+))?', unit)
    if per_second:
        return f'{per_second[1]}/s^{int(per_second[2] or 1) + 1}'
    return f'{unit}/s'


def _psd_unit(unit):
    """The unit of a power spectral density: deg -> deg²/Hz, m/s^2 -> (m/s^2)²/Hz."""
    if unit in ('', '-'):
        return '1/Hz'
    return f'{unit}²/Hz' if unit.isalnum() else f'({unit})²/Hz'


def bag_figure(series, summary, path, title=''):
    """One PNG: time histories (left), phase planes (middle), power spectra (right).

    Parameters
    ----------
    series : dict
        :func:`aeroservo_sim.bags.align.bag_series` output.
    summary : dict
        :func:`aeroservo_sim.bags.report.analyze_bag` output (regime, frequency, settle time).
    path : str
        Output PNG (written atomically).
    """
    from scipy.signal import welch
    t, names, units = series['t'], series['names'], series['units']
    sig, rates = series['signals'], series['rates']
    labels = series.get('labels') or {}          # what a person reads (the model's labels)
    settle = summary.get('settle_time', t[0])
    settled = t >= settle - 1e-12
    rows = max(len(names), 3)
    commands = series.get('commands') or {}
    command_names = list(commands.get('names') or [])
    region = series.get('region')
    extra = len(command_names) + (1 if region is not None else 0)
    fig, axes = _figure(rows + extra, 3, figsize=(15, 3.0 * rows + 2.2 * extra + 0.8),
                        gridspec_kw={'width_ratios': [1.7, 1, 1],
                                     'height_ratios': [3.0] * rows + [2.2] * extra})
    axes = np.atleast_2d(axes)
    shown = {n: _shown(sig[:, i], units.get(n, '')) for i, n in enumerate(names)}
    shown_rate = {n: _shown(rates[n], units.get(n, ''))[0] for n in names}
    # -- time histories, region switches shaded -------------------------------------------
    for i in range(rows):
        ax = axes[i, 0]
        if i >= len(names):
            ax.axis('off')
            continue
        n = names[i]
        vals, u = shown[n]
        rms = float(np.std(vals[settled])) if settled.any() else float('nan')
        ax.plot(t, vals, lw=0.7, color='C0',
                label=f'RMS {rms:.3g}{" " + u if u else ""} (settled)')
        ax.legend(fontsize=7, loc='upper right')
        ax.axvline(settle, color='0.4', ls=':', lw=1.0)
        ax.set_ylabel(_ylabel(labels.get(n, n), u, 34), fontsize=9 if n in labels else None)
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis='y', style='sci', scilimits=_SCILIMITS)
        if i == 0:
            ax.set_title('time histories (dotted: start of the settled part)', fontsize=10)
        if i == len(names) - 1 and not extra:
            ax.set_xlabel('time t [s]')
        if region is not None and i == len(names) - 1:
            switches = summary.get('region_switches', 0)
            ax.text(0.01, 0.02, f'{switches} region switch' + ('' if switches == 1 else 'es'),
                    transform=ax.transAxes, fontsize=8, color='0.3',
                    bbox=dict(facecolor='white', edgecolor='none', alpha=0.8, pad=1.5))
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
            ylabel = f'd{xn}/dt [{yu}]' if xn not in labels else f'its rate [{yu}]'
        else:
            yv, yu = shown[yn]
            ylabel = f'{yn} [{yu}]'
        ax.plot(xv[~settled], yv[~settled], lw=0.4, color='0.7', label='transient')
        ax.plot(xv[settled], yv[settled], lw=0.6, color='C3', label='settled')
        # narrower than the panel: the x offset text (``1e4``) sits at its right end
        ax.set_xlabel(_ylabel(labels.get(xn, xn), xu, 34), fontsize=9 if xn in labels else None)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis='both', style='sci', scilimits=_SCILIMITS)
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
        ax.set_ylabel(f'PSD {n} [{_psd_unit(u)}]' if n not in labels else
                      f'PSD [{_psd_unit(u)}]')
        ax.grid(alpha=0.3, which='both')
        if i == 0:
            ax.set_title('power spectral density (settled part)', fontsize=10)
        if i == len(names) - 1:
            ax.set_xlabel('frequency [Hz]')
    # -- commands (time history, spectrum), the region timeline, run-time changes -----------
    dt_series = float(series['dt'])
    for j, name in enumerate(command_names):
        i = rows + j
        _command_panel(axes[i, 0], t, name, commands['units'].get(name, ''),
                       commands['values'][:, j], (summary.get('commands') or {}).get(name))
        _command_spectrum(axes[i, 2], name, commands['units'].get(name, ''),
                          commands['values'][:, j], settled, dt_series)
        axes[i, 1].axis('off')
    if region is not None:
        _region_timeline(axes[-1, 0], t, region, series.get('region_names') or [])
        axes[-1, 1].axis('off')
        axes[-1, 2].axis('off')
    if extra:
        axes[-1, 0].set_xlabel('time t [s]')
        used = [axes[i, 0] for i in range(rows + extra) if axes[i, 0].axison]
        for ax in used[1:]:
            ax.sharex(used[0])
    speeds = series.get('speeds') or []
    changes = [(when, f'U = {u:g} m/s') for when, u in speeds[1:]]
    _mark_changes([axes[i, 0] for i in range(rows + extra) if axes[i, 0].axison], changes)
    _suptitle(fig, title, fontsize=11)
    save(fig, path)
