"""Figures of a study: a stability map and exceedance curves of peak values.

Stability map
    Over two grid variables (e.g. freeplay ``delta0`` x ``speed_ratio``): left, the regime of
    each cell; right, the LCO amplitude (half peak-to-peak over the settled part) of one
    output. Where a cell holds several cases (random samples, other grid variables) it shows
    the worst: the most severe regime (decay < periodic LCO < harmonic LCO < chaotic <
    divergent) and the largest amplitude. Divergent cells are black on the amplitude panel.
Exceedance curves
    For each chosen output, the fraction of cases whose peak ``max |y|`` reaches a level,
    ``P(peak >= level)`` against the level (log scale), one curve per value of ``by``.
    Estimated empirically: with n peaks sorted ascending, ``P = (n - i) / n`` at the i-th.
"""
import numpy as np

__all__ = ['SEVERITY', 'map_cells', 'exceedance', 'stability_map_figure',
           'exceedance_figure', 'study_figure', 'variable_unit']

#: Regimes from benign to severe; ``error`` (a case that could not run) is shown apart.
SEVERITY = ('decay', 'periodic_lco', 'harmonic_lco', 'chaotic', 'divergent')
_COLORS = ('#4daf4a', '#377eb8', '#984ea3', '#ff7f00', '#e41a1c', '#999999')
_UNITS = {'speed': 'm/s', 'speed_ratio': '-', 'one_cycle.amplitude': 'rad',
          'one_cycle.frequency': 'Hz', 'gust.amplitude': 'm/s', 'gust.length': 'm',
          'gust.delay': 's', 'turbulence.intensity': 'm/s', 'turbulence.scale_length': 'm'}


def variable_unit(spec, name):
    """The unit of a study variable or output column name ('' when unknown)."""
    units = dict((spec.plot or {}).get('units') or {})
    if name in units:
        return units[name]
    if name in _UNITS:
        return _UNITS[name]
    coords = {c.name: c.unit for c in spec.model.coordinates}
    outs = {o.name: o.unit for o in spec.model.outputs}
    if name.startswith('initial.'):
        q = name[len('initial.'):]
        if q in coords:
            return coords[q]
        if q.endswith('_dot') and q[:-4] in coords:
            return coords[q[:-4]] + '/s'
    for prefix in ('peak.', 'amplitude.'):
        if name.startswith(prefix) and name[len(prefix):] in outs:
            return outs[name[len(prefix):]]
    if name.startswith('rms.') and name[4:] in coords:
        return coords[name[4:]]
    return ''


def _shown(values, unit):
    values = np.asarray(values, float)
    if unit == 'rad':
        return np.degrees(values), 'deg'
    if unit == 'rad/s':
        return np.degrees(values), 'deg/s'
    return values, unit


def map_cells(table, x, y, amplitude):
    """The cells of a stability map.

    Parameters
    ----------
    table : pyarrow.Table
    x, y : str
        Columns of the two axes.
    amplitude : str
        The amplitude column (e.g. ``amplitude.beta``).

    Returns
    -------
    xs, ys : ndarray
        The distinct values of the axes, ascending.
    severity : ndarray (len(ys), len(xs)) int
        Index into :data:`SEVERITY` of the worst regime of each cell; -1 for an empty cell,
        ``len(SEVERITY)`` for a cell whose cases all failed (``error``).
    amp : ndarray (len(ys), len(xs))
        The largest amplitude of the cell's non-divergent cases (NaN if none).
    """
    xv = np.asarray(table.column(x).to_numpy(zero_copy_only=False), float)
    yv = np.asarray(table.column(y).to_numpy(zero_copy_only=False), float)
    reg = table.column('regime').to_pylist()
    av = np.asarray(table.column(amplitude).to_numpy(zero_copy_only=False), float)
    xs, ix = np.unique(xv, return_inverse=True)
    ys, iy = np.unique(yv, return_inverse=True)
    sev = np.full((ys.size, xs.size), -1, dtype=int)
    amp = np.full((ys.size, xs.size), np.nan)
    err = len(SEVERITY)
    for i in range(len(reg)):
        r, c = iy[i], ix[i]
        s = SEVERITY.index(reg[i]) if reg[i] in SEVERITY else err
        if s != err and (sev[r, c] in (-1, err) or s > sev[r, c]):
            sev[r, c] = s
        elif s == err and sev[r, c] == -1:
            sev[r, c] = err
        if reg[i] not in ('divergent', 'error') and np.isfinite(av[i]):
            amp[r, c] = av[i] if not np.isfinite(amp[r, c]) else max(amp[r, c], av[i])
    return xs, ys, sev, amp


def exceedance(values):
    """Empirical exceedance: ``levels`` ascending and ``P(value >= level)`` at each.

    NaN values (a case without a peak) are left out.
    """
    v = np.sort(np.asarray(values, float))
    v = v[np.isfinite(v)]
    n = v.size
    return v, (n - np.arange(n)) / n if n else np.zeros(0)


def _edges(values):
    v = np.asarray(values, float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def stability_map_figure(table, spec, path, x, y, amplitude_output):
    """Regime and LCO amplitude over ``x`` and ``y`` (see the module docstring)."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch
    from ..analysis.plots import _plt, _suptitle, save
    plt = _plt()
    col = f'amplitude.{amplitude_output}'
    xs, ys, sev, amp = map_cells(table, x, y, col)
    xd, xu = _shown(xs, variable_unit(spec, x))
    yd, yu = _shown(ys, variable_unit(spec, y))
    ad, au = _shown(amp, variable_unit(spec, col))
    fig, (ax_r, ax_a) = plt.subplots(1, 2, figsize=(13, 5.2), constrained_layout=True)
    cmap = ListedColormap(_COLORS)
    shown = np.ma.masked_less(sev, 0)
    ax_r.pcolormesh(_edges(xd), _edges(yd), shown, cmap=cmap, vmin=-0.5,
                    vmax=len(_COLORS) - 0.5)
    present = sorted(set(sev[sev >= 0].ravel().tolist()))
    names = list(SEVERITY) + ['error']
    ax_r.legend(handles=[Patch(color=_COLORS[i], label=names[i].replace('_', ' '))
                         for i in present], loc='upper center', fontsize=8,
                bbox_to_anchor=(0.5, -0.11), ncol=len(present), frameon=False)
    ax_r.set_title('regime (worst case of each cell)')
    div = np.ma.masked_where(sev != SEVERITY.index('divergent'), np.ones_like(amp))
    ax_a.pcolormesh(_edges(xd), _edges(yd), div, cmap=ListedColormap(['black']))
    mesh = ax_a.pcolormesh(_edges(xd), _edges(yd), np.ma.masked_invalid(ad), cmap='viridis')
    fig.colorbar(mesh, ax=ax_a, label=f'{amplitude_output} LCO amplitude [{au}]')
    ax_a.set_title(f'{amplitude_output}: half peak-to-peak, settled part (black: divergent)')
    for ax in (ax_r, ax_a):
        ax.set_xlabel(f'{x} [{xu}]' if xu else x)
        ax.set_ylabel(f'{y} [{yu}]' if yu else y)
    _suptitle(fig, f'study {spec.name}: {table.num_rows} cases, {spec.duration:g} s each', 12)
    save(fig, path)
    return {'x': xs, 'y': ys, 'severity': sev, 'amplitude': amp}


def exceedance_figure(table, spec, path, outputs, by=None):
    """Exceedance curves of the peaks of ``outputs``, one curve per value of ``by``."""
    from ..analysis.plots import _plt, _suptitle, save
    plt = _plt()
    ok = [r != 'error' for r in table.column('regime').to_pylist()]
    groups = [(None, np.asarray(ok))]
    if by is not None:
        bv = table.column(by).to_pylist()
        groups = [(g, np.array([b == g and k for b, k in zip(bv, ok)]))
                  for g in sorted(set(bv))]
    beside = len(groups) > 4       # many curves: the key beside the axes, not over the curves
    width = (7.0 if beside else 5.5) * len(outputs)
    fig, axes = plt.subplots(1, len(outputs), figsize=(width, 4.6), constrained_layout=True,
                             squeeze=False)
    curves = {}
    for ax, name in zip(axes[0], outputs):
        col = f'peak.{name}'
        vals = np.asarray(table.column(col).to_numpy(zero_copy_only=False), float)
        unit = variable_unit(spec, col)
        for g, sel in groups:
            levels, prob = exceedance(vals[sel])
            shown, su = _shown(levels, unit)
            label = f'{by} = {g:.4g}' if isinstance(g, float) else \
                (f'{by} = {g}' if by else f'{levels.size} cases')
            ax.step(shown, prob, where='post', label=label)
            curves[(name, g)] = (levels, prob)
        ax.set_yscale('log')
        ax.set_xlabel(f'peak |{name}| over the run [{_shown([0.0], unit)[1]}]')
        ax.set_ylabel('fraction of cases exceeding')
        ax.grid(True, which='both', alpha=0.3)
        if beside:
            ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1.0),
                      borderaxespad=0.0)
        else:
            ax.legend(fontsize=8)
    _suptitle(fig, f'study {spec.name}: exceedance of peak values ({table.num_rows} cases)',
              12)
    save(fig, path)
    return curves


def study_figure(table, spec, path):
    """The study's figure: as its ``plot`` section says, else a stability map over two
    numeric grid variables (the airspeed on x if it is one), else exceedance curves of the
    first two outputs by the first grid variable.
    """
    plot = spec.plot
    if plot is None:
        numeric = [v.name for v in spec.grid if v.kind == 'float' and len(v.values) > 1]
        if len(numeric) >= 2:
            speed = [n for n in numeric if n in ('speed', 'speed_ratio')]
            x = speed[0] if speed else numeric[1]
            y = next(n for n in numeric if n != x)
            plot = {'kind': 'map', 'x': x, 'y': y, 'amplitude': spec.outputs[0]}
        else:
            by = next((v.name for v in spec.grid), None)
            plot = {'kind': 'exceedance', 'outputs': spec.outputs[:2], 'by': by}
    if plot['kind'] == 'map':
        return stability_map_figure(table, spec, path, plot['x'], plot['y'],
                                    plot['amplitude'])
    return exceedance_figure(table, spec, path, plot['outputs'], plot.get('by'))
