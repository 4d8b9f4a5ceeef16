"""Generalized aerodynamic forces from box AICs and mode shapes: Q_hh(ik), Q_hG(ik).

With h_m the normal displacement of mode m at the boxes (load points ``H``, collocation points
``Hc``, slope along the flow ``Dc``) and Q_jj the pressure-coefficient AIC at reduced frequency
k = omega b / U,

    w(m)    = -(Dc phi_m + i (k / b) Hc phi_m)                      (normalwash per unit xi_m)
    Q_hh    = H^T diag(A) Q_jj W                                      F = q Q_hh xi
    w_gust  = (N . e_z) exp(-i (k / b) (x_j - x0))                    per unit w_g / U
    Q_hG    = H^T diag(A) Q_jj w_gust                                 F = q Q_hG w_g / U

The gust is a vertical (upward positive) gust frozen in the air and moving with it along +x;
w_g is its value at the reference station x0 (a box further aft meets it (x_j - x0) / U later).

References
----------
W. P. Rodden and E. H. Johnson, MSC/Nastran Aeroelastic Analysis User's Guide (1994),
ch. 2 (the aerodynamic/structural interconnection, generalized aerodynamic forces, gust).
"""
import numpy as np

__all__ = ['generalized_forces', 'gust_column', 'gust_station_positions', 'station_columns']


def generalized_forces(Qjj, k, reference_length, boxes, H_load, H_col, D_col, phi,
                       weights=None, translations=()):
    """Q_hh(ik) (n_k, n_modes, n_modes) of the mode shapes ``phi`` (n_dof, n_modes).

    ``weights`` (n_boxes,) scale the boxes' pressures (ZAERO's CPFACT: 0 to drop a box).
    ``translations``: indices of rigid-translation modes, whose slope is exactly zero (the
    splined difference quotient leaves ~1e-9 of round-off, and a round-off steady force on a
    free plunge gives it a spurious root of order sqrt(q * 1e-10)).
    """
    k = np.atleast_1d(np.asarray(k, float))
    A = boxes.area if weights is None else boxes.area * weights
    Hl = H_load @ phi                       # (n_boxes, n_modes)
    Hc = H_col @ phi
    Dc = D_col @ phi
    Dc[:, list(translations)] = 0.0
    left = (Hl * A[:, None]).T              # (n_modes, n_boxes)
    out = np.empty((k.size, phi.shape[1], phi.shape[1]), complex)
    for i, ki in enumerate(k):
        W = -(Dc + 1j * (ki / reference_length) * Hc)
        out[i] = left @ (Qjj[i] @ W)
    return out


def gust_column(Qjj, k, reference_length, boxes, H_load, phi, x0=0.0, weights=None):
    """Q_hG(ik) (n_k, n_modes, 1): generalized force per unit gust angle w_g / U."""
    k = np.atleast_1d(np.asarray(k, float))
    A = boxes.area if weights is None else boxes.area * weights
    left = ((H_load @ phi) * A[:, None]).T
    nz = boxes.normal[:, 2]
    x = boxes.collocation[:, 0] - x0
    out = np.empty((k.size, phi.shape[1], 1), complex)
    for i, ki in enumerate(k):
        w = nz * np.exp(-1j * (ki / reference_length) * x)
        out[i, :, 0] = left @ (Qjj[i] @ w)
    return out


def gust_station_positions(boxes, count):
    """``count`` gust stations [box x units] equally spaced from the first to the last
    collocation point along the flow, and the station of each box (the nearest).
    """
    x = boxes.collocation[:, 0]
    lo, hi = float(x.min()), float(x.max())
    count = int(count)
    if count < 1:
        raise ValueError(f'gust stations: need at least one, got {count}')
    if count == 1 or hi == lo:
        return np.array([lo]), np.zeros(x.size, dtype=int)
    stations = np.linspace(lo, hi, count)
    nearest = np.clip(np.rint((x - lo) / (stations[1] - lo)).astype(int), 0, count - 1)
    return stations, nearest


def station_columns(Qjj, k, reference_length, boxes, H_load, phi, stations, nearest,
                    weights=None):
    """The gust column split into stations, Q_j(ik) (n_k, n_modes, n_stations): the forces of
    the boxes of station j (``nearest == j``) per unit gust angle, each box with its phase
    relative to the station, ``exp(-i (k / b) (x_box - x_j))``. Summed with the stations'
    own lags, ``sum_j Q_j exp(-i (k / b) (x_j - x0))``, they are :func:`gust_column` at x0.
    """
    k = np.atleast_1d(np.asarray(k, float))
    A = boxes.area if weights is None else boxes.area * weights
    left = ((H_load @ phi) * A[:, None]).T
    nz = boxes.normal[:, 2]
    rel = boxes.collocation[:, 0] - np.asarray(stations, float)[nearest]
    member = np.zeros((nz.size, len(stations)))
    member[np.arange(nz.size), nearest] = 1.0
    out = np.empty((k.size, phi.shape[1], len(stations)), complex)
    for i, ki in enumerate(k):
        w = (nz * np.exp(-1j * (ki / reference_length) * rel))[:, None] * member
        out[i] = left @ (Qjj[i] @ w)
    return out
