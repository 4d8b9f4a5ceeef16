"""The picture of an import: what an aeroelastician looks at before trusting a model.

One PNG per import (``import-zaero``, ``import-nastran``): on top the structural grids (dots,
their beams, rods and rigid elements as lines) and the aerodynamic boxes, in 3-D and in plan
view; below, one row per mode, the mode shape at the grids (structure) beside the same mode as
the splines carry it onto the boxes (aerodynamics), both at one scale and one colour scale
(the vertical displacement of the mode scaled to a largest translation of 1), so that a spline
that misses a part, twists the wrong way or leaves boxes behind is seen at once.

Positions are in metres (the ZAERO deck's length unit converted by
:class:`~aeroservo_sim.importers.build.Units`; a Nastran deck's taken as SI), in the basic
system of the deck; the deformation is drawn at a tenth of the model's largest extent.

:func:`geometry_of_zaero` and :func:`geometry_of_sol145` collect what is drawn
(:class:`ImportGeometry`), :func:`draw_import` draws it (a matplotlib figure, for the tests)
and :func:`import_picture` writes the PNG.
"""
from dataclasses import dataclass, field

import numpy as np

__all__ = ['ImportGeometry', 'geometry_of_zaero', 'geometry_of_sol145', 'draw_import',
           'import_picture', 'picture_path', 'MODES_SHOWN']

#: Modes drawn: the first elastic ones (rigid-body modes, 0 Hz, are named in the title).
MODES_SHOWN = 4
#: The drawn deformation: this fraction of the model's largest extent.
DEFORMATION = 0.1
#: A mode is rigid below this frequency [Hz].
RIGID_HZ = 1e-3


@dataclass
class ImportGeometry:
    """What the picture shows (positions in m, basic system).

    Attributes
    ----------
    title : str
    grid_ids : list of int
    grids : ndarray (n, 3)
    lines : list of (int, int)
        Index pairs into ``grids``: beams, rods, rigid elements.
    boxes : ndarray (m, 4, 3)
        Box corners (leading edge inboard, trailing edge inboard, trailing edge outboard,
        leading edge outboard).
    modes : list of int
        The modes drawn (1-based numbers of the deck's modes).
    frequencies_hz : list of float
    grid_motion : ndarray (n_modes, n, 3)
        Translation of each grid in each mode drawn (basic; any scale).
    box_motion : ndarray (n_modes, m, 4, 3)
        Translation of each box corner in the same mode and scale, through the splines.
    rigid : list of int
        The rigid-body modes left out.
    """

    title: str
    grid_ids: list
    grids: np.ndarray
    lines: list
    boxes: np.ndarray
    modes: list = field(default_factory=list)
    frequencies_hz: list = field(default_factory=list)
    grid_motion: np.ndarray = None
    box_motion: np.ndarray = None
    rigid: list = field(default_factory=list)


def picture_path(folder, stem):
    """Where an import writes its picture: ``FOLDER/<stem>_import.png``."""
    import os
    return os.path.join(folder, f'{stem}_import.png')


def _chosen(freqs, count):
    rigid = [i for i, f in enumerate(freqs) if abs(f) < RIGID_HZ]
    elastic = [i for i in range(len(freqs)) if i not in rigid][:count]
    return elastic or list(range(min(count, len(freqs)))), rigid


def _grid_translations(axes, phi):
    """Basic translations (modes, n, 3) of g-set shapes ``phi`` (6 n, modes) whose grids
    have displacement systems ``axes`` (n, 3, 3: rows the system's axes in basic).
    """
    n = axes.shape[0]
    local = phi.reshape(n, 6, -1)[:, :3, :]                  # (n, 3, modes)
    return np.einsum('nji,njm->mni', axes, local)


def _element_lines(index, pairs):
    out = []
    for a, b in pairs:
        if a in index and b in index and a != b:
            out.append((index[a], index[b]))
    return sorted(set(out))


def _f06_lines(cards, index):
    """Element lines of the f06's bulk-data echo: CBAR / CBEAM / CROD / CONROD / CBUSH ends,
    CQUAD4 / CTRIA3 edges, RBE2 / RBAR independent-dependent pairs.
    """
    pairs = []
    for c in cards:
        try:
            if c.name in ('CQUAD4', 'CTRIA3', 'CQUAD8', 'CTRIA6'):
                n = 4 if c.name.startswith('CQUAD') else 3
                corner = [c.integer(3 + i) for i in range(n)]
                pairs += [(corner[i], corner[(i + 1) % n]) for i in range(n)]
            elif c.name in ('CBAR', 'CBEAM', 'CROD', 'CBUSH', 'CELAS1'):
                pairs.append((c.integer(3), c.integer(4)))
            elif c.name == 'CONROD':
                pairs.append((c.integer(2), c.integer(3)))
            elif c.name == 'RBAR':
                pairs.append((c.integer(2), c.integer(3)))
            elif c.name == 'RBE2':
                gn = c.integer(2)
                for j in range(4, len(c.fields) + 1):
                    try:
                        g = c.integer(j)
                    except Exception:          # THRU, a real ALPHA: not a grid
                        continue
                    if g:
                        pairs.append((gn, g))
        except Exception:                      # a card the echo holds in another form
            continue
    return _element_lines(index, pairs)


def geometry_of_zaero(result, count=MODES_SHOWN):
    """:class:`ImportGeometry` of :func:`~aeroservo_sim.importers.build.import_zaero`'s
    result (its ``geometry``: grids, f06 cards, boxes, splines, modes, units).
    """
    g = result.geometry
    grids, units, boxes = g['grids'], g['units'], g['boxes']
    freqs = list(np.asarray(g['frequencies_hz'], float))
    chosen, rigid = _chosen(freqs, count)
    phi = np.asarray(g['phi'], float)[:, chosen]
    index = {gid: i for i, gid in enumerate(grids.ids)}
    motion = _grid_translations(grids.axes, phi)
    corners = np.empty((len(chosen), boxes.n, 4, 3))
    for c in range(4):
        G = g['spline'](boxes.corners[:, c])                  # (m, 3, n_dof)
        corners[:, :, c, :] = np.einsum('mkd,dj->jmk', G, phi)
    return ImportGeometry(
        g['title'], list(grids.ids), units.length_si(grids.positions),
        _f06_lines(g['cards'], index), units.length_si(boxes.corners),
        [int(g['modes'][i]) for i in chosen], [freqs[i] for i in chosen], motion, corners,
        [int(g['modes'][i]) for i in rigid])


def geometry_of_sol145(result, count=MODES_SHOWN):
    """:class:`ImportGeometry` of :func:`~aeroservo_sim.importers.sol145.solve`'s result: the
    assembled structure's grids and elements, the CAERO1 boxes (the AERO card's frame turned
    to basic) and the modes through the deck's SPLINE1 / SPLINE2.
    """
    import os
    from . import sol145
    gs, am, m, s = result.grid_set, result.aero, result.modes, result.structure
    freqs = list(np.asarray(m.frequency, float))
    chosen, rigid = _chosen(freqs, count)
    phi = np.asarray(m.shapes, float)[:, chosen]
    index = {gid: i for i, gid in enumerate(gs.ids)}
    pairs = [(b.ga, b.gb) for b in s.beams] + [(r.ga, r.gb) for r in s.rods]
    def grid(g):                      # (grid, components) of a rigid element
        return g[0] if isinstance(g, (tuple, list)) else g
    for r in s.rigids:
        for a in r.independent:
            pairs += [(grid(a), grid(d)) for d in r.dependent]
    systems = sol145.coordinate_systems(result.deck)[0]
    ops = sol145.spline_operator(result.deck, am, gs, systems)[0]
    corners = np.empty((len(chosen), am.boxes.n, 4, 3))
    for c in range(4):
        G = ops(am.boxes.corners[:, c])                       # aero frame
        corners[:, :, c, :] = am.frame.vector_to_basic(np.einsum('mkd,dj->jmk', G, phi))
    basic = am.frame.to_basic(am.boxes.corners.reshape(-1, 3)).reshape(am.boxes.corners.shape)
    title = (f'{os.path.basename(result.deck.path)} (Nastran SOL 145, assembled here): '
             f'{len(gs.ids)} grids, {am.boxes.n} boxes' +
             (', symmetric half model' if am.symmetric else ''))
    return ImportGeometry(title, list(gs.ids), gs.positions, _element_lines(index, pairs),
                          basic, [i + 1 for i in chosen], [freqs[i] for i in chosen],
                          _grid_translations(gs.axes, phi), corners, [i + 1 for i in rigid])


def _limits(points):
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = max(float(np.max(hi - lo)), 1e-12)
    mid = 0.5 * (lo + hi)
    half = np.maximum(0.5 * (hi - lo), 0.04 * span) * 1.05
    return mid - half, mid + half


def _frame(ax, lo, hi, ticks=True):
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    span = hi - lo
    ax.set_box_aspect((span[0], span[1], max(span[2], 0.3 * max(span[0], span[1]))),
                      zoom=1.15)
    ax.view_init(elev=24, azim=-58)
    if ticks:
        ax.set_xlabel('x [m]', fontsize=8, labelpad=1)
        ax.set_ylabel('y [m]', fontsize=8, labelpad=1)
        ax.set_zlabel('z [m]', fontsize=8, labelpad=1)
        ax.tick_params(labelsize=6, pad=0)
        ax.locator_params(nbins=4)
    else:
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])


def _draw_structure(ax, pos, lines, color='C0', values=None, norm=None, cmap=None,
                    points=True, line_color='0.35', width=0.9):
    from mpl_toolkits.mplot3d.art3d import Line3DCollection
    if lines:
        seg = np.array([[pos[a], pos[b]] for a, b in lines])
        ax.add_collection3d(Line3DCollection(seg, colors=line_color, linewidths=width))
    if not points:
        return None
    kw = dict(c=values, cmap=cmap, norm=norm, edgecolors='k', linewidths=0.3, s=16) \
        if values is not None else dict(color=color, s=9)
    sc = ax.scatter(pos[:, 0], pos[:, 1], pos[:, 2], depthshade=False, **kw)
    sc.set_gid('grids')
    return sc


def _outline(ax, corners):
    """The undeformed boxes' outline (the planform's edges), thin and grey."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection
    seg = np.concatenate([corners[:, [0, 1]], corners[:, [1, 2]], corners[:, [2, 3]],
                          corners[:, [3, 0]]])
    ax.add_collection3d(Line3DCollection(seg, colors='0.8', linewidths=0.3))


def _draw_boxes(ax, corners, values=None, norm=None, cmap=None, alpha=0.85):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    poly = Poly3DCollection(list(corners), linewidths=0.3, edgecolors='0.3')
    if values is None:
        poly.set_facecolor((0.6, 0.75, 0.95, 0.35))
    else:
        poly.set_array(values)
        poly.set_cmap(cmap)
        poly.set_norm(norm)
        poly.set_alpha(alpha)
    poly.set_gid('boxes')
    ax.add_collection3d(poly)
    return poly


def draw_import(geom):
    """The figure of :class:`ImportGeometry` ``geom`` (see the module docstring).

    Artists a test can count: in each 3-D axes a scatter of the grids and a collection of the
    boxes (``gid`` ``'grids'`` and ``'boxes'``).
    """
    import matplotlib.colors as mcolors
    from ..analysis.plots import _plt, _suptitle
    plt = _plt()
    nm = len(geom.modes)
    fig = plt.figure(figsize=(12, 4.3 * (1 + nm) + 0.4), layout='constrained')
    gs = fig.add_gridspec(1 + nm, 3, width_ratios=[1, 1, 0.04])
    pos, corners = geom.grids, geom.boxes
    every = np.vstack([pos, corners.reshape(-1, 3)])
    lo, hi = _limits(every)
    extent = float(np.max(hi - lo))
    # -- the model: grids, elements, boxes ------------------------------------------------
    ax = fig.add_subplot(gs[0, 0], projection='3d')
    _draw_boxes(ax, corners)
    _draw_structure(ax, pos, geom.lines)
    _frame(ax, lo, hi)
    ax.set_title(f'{len(geom.grid_ids)} structural grids (dots; lines: elements) and '
                 f'{corners.shape[0]} aerodynamic boxes', fontsize=9)
    plan = fig.add_subplot(gs[0, 1:])
    for c in corners:
        plan.fill(c[:, 0], c[:, 1], facecolor=(0.6, 0.75, 0.95, 0.35), edgecolor='0.45',
                  lw=0.3)
    for a, b in geom.lines:
        plan.plot(pos[[a, b], 0], pos[[a, b], 1], color='0.35', lw=0.9)
    plan.plot(pos[:, 0], pos[:, 1], '.', color='C0', ms=4, label='structural grid')
    plan.fill([], [], facecolor=(0.6, 0.75, 0.95, 0.35), edgecolor='0.45',
              label='aerodynamic box')
    plan.set_aspect('equal', adjustable='datalim')
    plan.set_xlabel('x [m] (basic)')
    plan.set_ylabel('y [m] (span)')
    plan.grid(alpha=0.3)
    plan.legend(fontsize=7, loc='best')
    plan.set_title('plan view (x-y)', fontsize=9)
    # -- the modes: structure | aerodynamics, one scale and one colour scale per mode ------
    cmap = plt.get_cmap('coolwarm')
    norm = mcolors.Normalize(-1.0, 1.0)
    for row, (mode, f) in enumerate(zip(geom.modes, geom.frequencies_hz), start=1):
        gm, bm = geom.grid_motion[row - 1], geom.box_motion[row - 1]
        peak = max(float(np.abs(gm).max()), float(np.abs(bm).max()), 1e-300)
        gm, bm = gm / peak, bm / peak
        scale = DEFORMATION * extent
        dpos, dcorners = pos + scale * gm, corners + scale * bm
        mlo, mhi = _limits(np.vstack([every, dpos, dcorners.reshape(-1, 3)]))
        left = fig.add_subplot(gs[row, 0], projection='3d')
        _draw_structure(left, pos, geom.lines, points=False, line_color='0.7', width=0.7)
        _draw_structure(left, dpos, geom.lines, values=gm[:, 2], norm=norm, cmap=cmap,
                        line_color='k', width=1.2)
        _frame(left, mlo, mhi, ticks=False)
        left.set_title(f'mode {mode} ({f:.3f} Hz): structure, at the grids (largest vertical '
                       f'translation {np.abs(gm[:, 2]).max():.2f})', fontsize=9)
        right = fig.add_subplot(gs[row, 1], projection='3d')
        _outline(right, corners)
        _draw_boxes(right, dcorners, values=bm[:, :, 2].mean(axis=1), norm=norm, cmap=cmap)
        _frame(right, mlo, mhi, ticks=False)
        right.set_title(f'mode {mode}: through the splines, on the boxes (largest vertical '
                        f'translation {np.abs(bm[:, :, 2]).max():.2f})', fontsize=9)
        cb = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), cax=fig.add_subplot(
            gs[row, 2]))
        cb.set_label('vertical displacement [-]', fontsize=8)
        cb.ax.tick_params(labelsize=7)
    rigid = (f'; rigid-body modes {geom.rigid} (0 Hz) not drawn' if geom.rigid else '')
    _suptitle(fig, f'{geom.title}. Modes scaled to a largest translation of 1 (colour: its '
                   f'vertical part), drawn at {DEFORMATION:g} of the largest extent '
                   f'({extent:.3g} m){rigid}', fontsize=10)
    return fig


def import_picture(geom, path):
    """Write :func:`draw_import` of ``geom`` as a PNG (atomically); returns ``path``."""
    from ..analysis.plots import save
    save(draw_import(geom), path)
    return path
