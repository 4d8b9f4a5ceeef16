"""Splines: structural grid displacements -> displacements at aerodynamic points.

Each spline is a linear operator ``u(P) = G u_g``: the translation (3 components, basic
frame) at points P from the g-set displacements of its structural grids (6 per grid, each in
the grid's displacement coordinate system, as Nastran writes eigenvectors). So G has shape
(n_points, 3, n_gdof) and anything linear in the mode shapes (normal displacement, its slope
along the flow) follows by matrix products.

``beam_spline`` (ZAERO/Nastran SPLINE2): the beam axis is the y axis of the spline's
coordinate system. At each grid the displacement along the system's z axis, the bending slope
(rotation about x) and the twist (rotation about y) are read; the deflection of the axis is the
cubic Hermite interpolant of the values and slopes (exact for a beam loaded only at the grids,
piecewise cubic), the twist is interpolated linearly (a torsion bar loaded at the grids), and
a point at chordwise offset x from the axis moves by ``w(y) - theta(y) x`` along z.

``rigid_spline`` (SPLINE3 as a rigid attachment): the rigid-body motion (translation t and
small rotation r about the grids' centroid) that fits the grids' translations and rotations in
least squares; ``u(P) = t + r x (P - c)``. It reproduces any rigid-body motion exactly.

``surface_spline`` (ZAERO/Nastran SPLINE1, the infinite-plate or thin-plate surface spline of
Harder and Desmarais): the displacement normal to the spline plane (the xy plane of its
coordinate system) is ``w(x, y) = a0 + a1 x + a2 y + sum_i F_i r_i^2 ln r_i^2`` with r_i the
distance in the plane to grid i, the F_i (point forces on an infinite plate) and the a's fixed
by the grids' normal translations and force and moment equilibrium (sum F_i = sum F_i x_i =
sum F_i y_i = 0). Only the grids' normal translations enter (as in Nastran); slopes follow
from the spline itself.

References
----------
R. L. Harder and R. N. Desmarais, "Interpolation Using Surface Splines", J. Aircraft 9(2), 1972.
MSC Nastran Aeroelastic Analysis User's Guide, ch. 2.3 (splines: SPLINE2 beam spline).
"""
import numpy as np
from scipy.interpolate import CubicHermiteSpline

__all__ = ['GridSet', 'beam_spline', 'rigid_spline', 'surface_spline', 'normal_operators']


class GridSet:
    """Structural grids: positions (basic) and displacement systems, in g-set order.

    Parameters
    ----------
    ids : list of int
        Grid ids in g-set order (6 DOF each).
    positions : ndarray (n, 3)
        Basic coordinates.
    displacement_axes : ndarray (n, 3, 3)
        Rows = the grid's displacement system x, y, z axes in basic (identity for basic).
    """

    def __init__(self, ids, positions, displacement_axes):
        self.ids = list(ids)
        self.positions = np.asarray(positions, float)
        self.axes = np.asarray(displacement_axes, float)
        self._index = {g: i for i, g in enumerate(self.ids)}

    @property
    def n_dof(self):
        return 6 * len(self.ids)

    def index(self, gid):
        try:
            return self._index[gid]
        except KeyError:
            raise KeyError(f'grid {gid} is not in the structural model') from None

    def basic_operator(self, gid):
        """(6, n_dof): basic translations and rotations of grid ``gid`` from the g-set."""
        i = self.index(gid)
        T = np.zeros((6, self.n_dof))
        R = self.axes[i].T                      # local components -> basic
        T[:3, 6 * i:6 * i + 3] = R
        T[3:, 6 * i + 3:6 * i + 6] = R
        return T


def beam_spline(grids, grid_ids, frame, points, twist=True, slopes=True):
    """Beam spline operator (see the module docstring).

    Parameters
    ----------
    grids : GridSet
    grid_ids : list of int
        The spline's structural grids (at least two distinct stations along the axis).
    frame : CoordinateSystem-like
        ``origin`` and ``axes`` (rows x, y, z in basic); the beam axis is its y axis.
    points : ndarray (m, 3)
        Basic coordinates of the aerodynamic points.

    Returns
    -------
    ndarray (m, 3, n_dof)
    """
    axes = np.asarray(frame.axes, float)
    origin = np.asarray(frame.origin, float)
    loc = (np.asarray([grids.positions[grids.index(g)] for g in grid_ids]) - origin) @ axes.T
    order = np.argsort(loc[:, 1])
    ids = [grid_ids[i] for i in order]
    loc = loc[order]
    y = loc[:, 1]
    if np.any(np.diff(y) <= 1e-9 * max(1.0, np.ptp(y))):
        raise ValueError(f'beam spline grids {ids} have coincident stations along the axis')
    ng = len(ids)
    # rows: w, theta_x (slope dw/dy), theta_y (twist) at each grid, in the spline frame
    W = np.zeros((ng, grids.n_dof))
    S = np.zeros((ng, grids.n_dof))
    TH = np.zeros((ng, grids.n_dof))
    for i, g in enumerate(ids):
        B = grids.basic_operator(g)
        w, rx, ry = axes[2] @ B[:3], axes[0] @ B[3:], axes[1] @ B[3:]
        W[i] = w + (ry * loc[i, 0] if twist else 0.0)   # axis: grid's w plus twist x offset
        S[i] = rx if slopes else 0.0
        TH[i] = ry if twist else 0.0
    p = (np.asarray(points, float) - origin) @ axes.T
    yp = np.clip(p[:, 1], y[0], y[-1])
    beyond = p[:, 1] - yp               # linear extrapolation past the end stations
    G = np.zeros((p.shape[0], 3, grids.n_dof))
    eye = np.eye(ng)
    # cubic Hermite basis functions: value and slope at each station
    hv = CubicHermiteSpline(y, eye, np.zeros((ng, ng)))(yp)          # (m, ng)
    hs = CubicHermiteSpline(y, np.zeros((ng, ng)), eye)(yp)
    dv = CubicHermiteSpline(y, eye, np.zeros((ng, ng))).derivative()(yp)
    ds = CubicHermiteSpline(y, np.zeros((ng, ng)), eye).derivative()(yp)
    lin = np.array([np.interp(yp, y, eye[i]) for i in range(ng)]).T  # (m, ng)
    w_axis = hv @ W + hs @ S + beyond[:, None] * (dv @ W + ds @ S)
    twist = lin @ TH
    wz = w_axis - p[:, 0:1] * twist
    G[:] = wz[:, None, :] * axes[2][None, :, None]
    return G


def rigid_spline(grids, grid_ids, points):
    """Least-squares rigid-body operator from the grids' translations and rotations.

    Returns
    -------
    ndarray (m, 3, n_dof)
    """
    pos = np.asarray([grids.positions[grids.index(g)] for g in grid_ids])
    c = pos.mean(axis=0)
    rows, ops = [], []
    for g, x in zip(grid_ids, pos):
        B = grids.basic_operator(g)
        d = x - c
        # u_g = t + r x d = t - [d]x r ; rotations r_g = r
        skew = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
        rows.append(np.hstack([np.eye(3), -skew]))
        ops.append(B[:3])
        rows.append(np.hstack([np.zeros((3, 3)), np.eye(3)]))
        ops.append(B[3:])
    A = np.vstack(rows)                       # (6 n, 6)
    Bop = np.vstack(ops)                      # (6 n, n_dof)
    tr = np.linalg.lstsq(A, Bop, rcond=None)[0]   # (6, n_dof): t and r
    pts = np.asarray(points, float) - c
    G = np.empty((pts.shape[0], 3, grids.n_dof))
    t, r = tr[:3], tr[3:]
    for m, d in enumerate(pts):
        G[m] = t + np.cross(r.T, d).T         # r x d for every column
    return G


def _plate_kernel(d2):
    """r^2 ln r^2 of squared distances (0 at r = 0)."""
    out = np.zeros_like(d2)
    pos = d2 > 0
    out[pos] = d2[pos] * np.log(d2[pos])
    return out


def surface_spline(grids, grid_ids, frame, points, dz=0.0):
    """Infinite-plate surface spline operator (see the module docstring).

    Parameters
    ----------
    grids : GridSet
    grid_ids : list of int
        The spline's structural grids: at least three, not all on one line of the plane, no
        two at the same point of the plane.
    frame : CoordinateSystem-like
        ``origin`` and ``axes`` (rows x, y, z in basic); the spline plane is its xy plane and
        w is along its z axis.
    points : ndarray (m, 3)
        Basic coordinates of the aerodynamic points (projected on the plane).
    dz : float
        A smoothing term added to the diagonal of the kernel matrix of the normalized
        coordinates (the grids scaled by their largest extent in the plane); 0 (default)
        interpolates the grids exactly. Not Nastran's DZ scaling: the importer takes DZ = 0
        only.

    Returns
    -------
    ndarray (m, 3, n_dof)

    References
    ----------
    R. L. Harder and R. N. Desmarais, "Interpolation Using Surface Splines", J. Aircraft 9(2),
    1972, pp. 189-191.
    """
    axes = np.asarray(frame.axes, float)
    origin = np.asarray(frame.origin, float)
    xy = ((np.asarray([grids.positions[grids.index(g)] for g in grid_ids]) - origin)
          @ axes.T)[:, :2]
    n = xy.shape[0]
    scale = max(float(np.ptp(xy, axis=0).max()), 1e-300)
    u = xy / scale                       # dimensionless: the kernel's log is scale-free
    if n < 3 or np.linalg.matrix_rank(np.hstack([np.ones((n, 1)), u]), tol=1e-9) < 3:
        raise ValueError(f'surface spline grids {list(grid_ids)} do not span a plane (at least '
                         'three grids not on one line)')
    d2 = ((u[:, None, :] - u[None, :, :]) ** 2).sum(-1)
    off = d2 + np.eye(n)
    if np.any(off < 1e-18):
        raise ValueError(f'surface spline grids {list(grid_ids)}: two grids lie at the same '
                         'point of the spline plane')
    A = np.zeros((n + 3, n + 3))
    P = np.hstack([np.ones((n, 1)), u])
    A[:3, 3:] = P.T
    A[3:, :3] = P
    A[3:, 3:] = _plate_kernel(d2) + float(dz) / scale ** 2 * np.eye(n)
    # rows: normal translation of each grid from the g-set
    W = np.zeros((n, grids.n_dof))
    for i, g in enumerate(grid_ids):
        W[i] = axes[2] @ grids.basic_operator(g)[:3]
    rhs = np.vstack([np.zeros((3, grids.n_dof)), W])
    coef = np.linalg.solve(A, rhs)                     # a0, a1, a2, F_1..F_n per g-set DOF
    p = ((np.asarray(points, float) - origin) @ axes.T)[:, :2] / scale
    dp = ((p[:, None, :] - u[None, :, :]) ** 2).sum(-1)
    E = np.hstack([np.ones((p.shape[0], 1)), p, _plate_kernel(dp)])   # (m, n + 3)
    w = E @ coef                                        # (m, n_dof)
    return w[:, None, :] * axes[2][None, :, None]


def normal_operators(boxes, spline_ops, eps=1e-3):
    """Normal displacement at load and collocation points and its slope along +x.

    Parameters
    ----------
    boxes : Boxes
    spline_ops : callable
        ``spline_ops(points, mask) -> (m, 3, n_dof)`` for the boxes selected by ``mask``.
    eps : float
        Half step of the central difference along x, as a fraction of the box chord.

    Returns
    -------
    H_load, H_col, D_col : ndarray (n_boxes, n_dof)
        ``N . u`` at the load points, at the collocation points, and ``d(N . u)/dx`` there.
    """
    n = boxes.n
    out = []
    for pts in (boxes.load, boxes.collocation):
        out.append(np.einsum('mk,mkd->md', boxes.normal, spline_ops(pts)))
    h = (eps * boxes.chord)[:, None]
    ex = np.zeros((n, 3))
    ex[:, 0] = 1.0
    plus = np.einsum('mk,mkd->md', boxes.normal, spline_ops(boxes.collocation + h * ex))
    minus = np.einsum('mk,mkd->md', boxes.normal, spline_ops(boxes.collocation - h * ex))
    out.append((plus - minus) / (2 * h))
    return tuple(out)
