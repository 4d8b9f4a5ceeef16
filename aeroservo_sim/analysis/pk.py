"""Flutter by the p-k method on the tabulated forces, without a rational fit.

The state-space flutter of :mod:`aeroservo_sim.analysis.flutter` solves the model as the time
integration sees it: the forces through their rational approximation. The p-k method here
solves the same structure with the tabulated ``Q(ik)`` itself, interpolated in k, so the two
side by side tell whether a flutter point is the aerodynamics' or the fit's.

For each airspeed U and each structural mode, the reduced frequency k is iterated until it
matches the root it gives (Hassig's p-k): with ``Q(ik) = Q_R + i Q_I`` and ``q = rho U^2 / 2``,

    (M s^2 + (B - q (b / U) Q_I / k) s + K - q Q_R) xi = 0,  k = Im(s) b / U,

whose roots are exact where the damping is zero (at a flutter point) and the classical p-k
approximation elsewhere. Modes are followed along the speed scan by the correlation of their
eigenvectors (the modal assurance criterion), so branches do not swap where frequencies
coalesce.

References
----------
H. J. Hassig, "An Approximate True Damping Solution of the Flutter Equation by Determinant
Iteration", J. Aircraft 8(11), 1971.
W. P. Rodden and E. H. Johnson, MSC/NASTRAN Aeroelastic Analysis User's Guide, sec. 2.6
(the PK method), 1994.
R. J. Allemang, "The Modal Assurance Criterion", Sound and Vibration 37(8), 2003.
"""
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, interp1d

__all__ = ['PKResult', 'pk_flutter', 'pk_beside_fit', 'table_interpolator', 'INTERPOLATIONS',
           'AGREEMENT']

#: The largest relative difference in flutter speed or frequency between the state space
#: (with the fit) and the p-k method (without it) that ``flutter`` does not flag.
AGREEMENT = 0.02

#: How the table is interpolated in k: ``linear`` (as MSC Nastran's PK method does by
#: default; never overshoots in a wide gap of the table) or ``cubic`` (not-a-knot cubic spline
#: of the real and imaginary parts of each term). Beyond the table both extend its end
#: intervals linearly.
INTERPOLATIONS = ('linear', 'cubic')


@dataclass
class PKResult:
    """The p-k solution of one region over a speed scan.

    Attributes
    ----------
    region : str
    speeds : ndarray (n_speeds,)
        Airspeeds [m/s].
    modes : ndarray (n_modes,) of int
        The structural modes followed (indices of the generalized eigenproblem ``K - w^2 M``,
        in rising frequency; rigid-body modes, of zero frequency, are left out).
    frequency : ndarray (n_speeds, n_modes)
        Frequency of each mode's root [Hz].
    damping : ndarray (n_speeds, n_modes)
        Damping ratio ``-Re(s) / |s|`` of each mode's root (negative: unstable).
    converged : ndarray (n_speeds, n_modes) of bool
        Whether the k iteration met its tolerance.
    flutter_speed, flutter_frequency : float or None
        The lowest airspeed [m/s] where a mode's damping crosses zero, and its frequency [Hz]
        (linear between the scan's speeds); None where stable over the scan.
    flutter_mode : int or None
        The structural mode (index as in ``modes``) that flutters.
    """

    region: str
    speeds: np.ndarray
    modes: np.ndarray
    frequency: np.ndarray
    damping: np.ndarray
    converged: np.ndarray
    flutter_speed: float = None
    flutter_frequency: float = None
    flutter_mode: int = None


def table_interpolator(k, Q, interpolation='linear'):
    """A function ``k -> Q(ik)`` interpolating a complex table in the reduced frequency.

    Parameters
    ----------
    k : ndarray (n_k,)
        Tabulated reduced frequencies, increasing.
    Q : ndarray (n_k, n, m) complex
    interpolation : {'linear', 'cubic'}

    Returns
    -------
    callable
        ``f(kk)`` giving the (n, m) complex matrix at ``kk``; beyond the table the end
        intervals extend it linearly (a cubic's end polynomial would run away: a mode of
        57 Hz at 30 m/s sits at k = 59 on a table that ends at 5).
    """
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f'interpolation must be one of {INTERPOLATIONS}, got '
                         f'{interpolation!r}')
    k = np.asarray(k, dtype=float)
    Q = np.asarray(Q, dtype=complex)
    line = interp1d(k, Q, axis=0, fill_value='extrapolate', assume_sorted=True)
    if interpolation == 'linear' or k.size < 4:
        return line
    re, im = CubicSpline(k, Q.real, axis=0), CubicSpline(k, Q.imag, axis=0)
    lo, hi = k[0], k[-1]
    return lambda kk: re(kk) + 1j * im(kk) if lo <= kk <= hi else line(kk)


def _structural_modes(M, K):
    """Frequencies [rad/s] and shapes of ``K - w^2 M``, rigid-body modes left out."""
    w2, shapes = np.linalg.eig(np.linalg.solve(M, K))
    w2, shapes = w2.real, shapes.real
    order = np.argsort(w2)
    w2, shapes = w2[order], shapes[:, order]
    scale = max(abs(w2).max(), 1e-30)
    elastic = np.flatnonzero(w2 > 1e-8 * scale)
    return np.arange(w2.size)[elastic], np.sqrt(w2[elastic]), shapes[:, elastic]


def _mac(shapes, b):
    """The modal assurance criterion of each column of ``shapes`` with ``b``."""
    num = np.abs(b.conj() @ shapes) ** 2
    return num / ((np.abs(shapes) ** 2).sum(axis=0) * np.vdot(b, b).real)


def _roots(M, B, K, Q, q, b, speed, k, k_floor):
    """Eigenvalues and displacement eigenvectors of the p-k matrix at reduced frequency k."""
    n = M.shape[0]
    kk = max(k, k_floor)
    Qk = Q(kk)
    Keff = K - q * Qk.real
    Beff = B - q * (b / speed) * Qk.imag / kk
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -np.linalg.solve(M, Keff)
    A[n:, n:] = -np.linalg.solve(M, Beff)
    lam, vec = np.linalg.eig(A)
    return lam, vec[:n]


def _follow(M, B, K, Q, q, b, speed, lam_prev, shape_prev, k_floor, tol, max_iter):
    """Iterate k for one mode from its root at the previous speed; returns (root, shape, ok)."""
    k = abs(lam_prev.imag) * b / speed
    lam = lam_prev
    shape = shape_prev
    for _ in range(max_iter):
        roots, shapes = _roots(M, B, K, Q, q, b, speed, k, k_floor)
        upper = np.flatnonzero(roots.imag >= 0)
        mac = _mac(shapes[:, upper], shape_prev)
        # the best-correlated root; among near-equal correlations, the nearest one
        near = abs(roots[upper] - lam) / max(abs(lam), 1e-9)
        pick = upper[np.argmax(mac - 1e-3 * near)]
        lam, shape = roots[pick], shapes[:, pick]
        k_new = abs(lam.imag) * b / speed
        if abs(k_new - k) <= tol * max(k_new, k_floor):
            return lam, shape, True
        k = k_new
    return lam, shape, False


def _crossing(speeds, damping, frequency):
    """The first zero crossing of any mode's damping: (speed, frequency, mode) or Nones."""
    best = (None, None, None)
    for j in range(damping.shape[1]):
        g = damping[:, j]
        hits = np.flatnonzero((g[:-1] > 0) & (g[1:] <= 0))
        if not hits.size:
            continue
        i = hits[0]
        t = g[i] / (g[i] - g[i + 1])
        v = speeds[i] + t * (speeds[i + 1] - speeds[i])
        if best[0] is None or v < best[0]:
            f = frequency[i, j] + t * (frequency[i + 1, j] - frequency[i, j])
            best = (float(v), float(f), j)
    return best


def _table(model, which):
    """``(k, Q)`` of the table the p-k method interpolates."""
    aero = model.aero
    if which not in ('auto', 'fitted', 'verification'):
        raise ValueError(f"table must be 'auto', 'fitted' or 'verification', got {which!r}")
    dense = getattr(aero, 'verify_k', None)
    if which == 'verification' and dense is None:
        raise ValueError(f'{model.source}: the model has no verification table')
    if which == 'verification' or (which == 'auto' and dense is not None
                                   and (aero.table_k is None or dense.size > aero.table_k.size)):
        return dense, aero.verify_Q
    if aero.table_k is None or aero.table_Q is None:
        raise ValueError(f'{model.source}: the p-k method needs tabulated forces '
                         f'(aerodynamics type {aero.kind!r} has none)')
    return aero.table_k, aero.table_Q


def pk_flutter(model, region, speeds, interpolation='linear', gaf=None, tol=1e-7,
               max_iter=60, table='auto'):
    """Flutter of one region by the p-k method on the tabulated forces (no rational fit).

    Parameters
    ----------
    model : Model
        With tabulated or Theodorsen aerodynamics (``model.aero.table_k``, ``table_Q``).
    region : int or str
        Region index or name.
    speeds : array_like
        Airspeeds [m/s], increasing; the first should be low enough that the roots are
        near the structural modes (they start there).
    interpolation : {'linear', 'cubic'}
        Of the table in k (:func:`table_interpolator`).
    gaf : callable, optional
        ``k -> Q(ik)`` (n, n) to use instead of the table (an exact function, such as
        Theodorsen's, for a check of the table's interpolation).
    table : {'auto', 'fitted', 'verification'}
        Which table: the one the fit was made to, or the dense verification table of an
        imported model (``model.aero.verify_k``); ``auto`` takes the denser.
    tol : float
        Relative tolerance on k of the iteration.
    max_iter : int
        Iterations per mode and speed.

    Returns
    -------
    PKResult
    """
    aero = model.aero
    if gaf is None:
        k_tab, Q_tab = _table(model, table)
        gaf = table_interpolator(k_tab, Q_tab, interpolation)
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or speeds.size < 2 or not np.all(np.diff(speeds) > 0) \
            or not speeds[0] > 0:
        raise ValueError('speeds must be two or more increasing airspeeds > 0 m/s')
    ridx = model.region_names.index(region) if isinstance(region, str) else int(region)
    reg = model.regions[ridx]
    M, B, K = reg.M, reg.B, reg.K
    b = aero.reference_length
    modes, omega, shapes = _structural_modes(M, K)
    k_floor = 1e-4 * (float(np.max(aero.table_k)) if aero.table_k is not None else 1.0)
    k_floor = max(k_floor, 1e-6)
    n_s, n_m = speeds.size, modes.size
    frequency = np.zeros((n_s, n_m))
    damping = np.zeros((n_s, n_m))
    converged = np.zeros((n_s, n_m), bool)
    lam = 1j * omega.astype(complex)
    current = [shapes[:, j].astype(complex) for j in range(n_m)]
    for i, U in enumerate(speeds):
        q = 0.5 * model.density * U ** 2
        for j in range(n_m):
            root, shape, ok = _follow(M, B, K, gaf, q, b, U, lam[j], current[j], k_floor,
                                      tol, max_iter)
            lam[j], current[j] = root, shape
            frequency[i, j] = abs(root.imag) / (2 * np.pi)
            damping[i, j] = -root.real / max(abs(root), 1e-300)
            converged[i, j] = ok
    v, f, j = _crossing(speeds, damping, frequency)
    return PKResult(reg.name, speeds, modes, frequency, damping, converged, v, f, j)


def pk_beside_fit(model, results, speeds, points=100):
    """The p-k solution of each region beside the state-space results, and whether they agree.

    Parameters
    ----------
    model : Model
    results : list of FlutterResult
        :func:`aeroservo_sim.analysis.flutter.flutter_analysis` of the same model.
    speeds : array_like
        The scan; the p-k method runs on ``points`` speeds evenly over its range.
    points : int

    Returns
    -------
    list of (PKResult, dict)
        The dict: ``flutter_speed``, ``flutter_frequency`` (p-k), ``speed_difference``,
        ``frequency_difference`` (relative to the p-k's), ``agrees`` (both within
        :data:`AGREEMENT`, or both stable over the scan).
    """
    speeds = np.asarray(speeds, dtype=float)
    scan = np.linspace(speeds[0], speeds[-1], min(points, speeds.size))
    out = []
    for res in results:
        pk = pk_flutter(model, res.region, scan)
        fit_u = getattr(res, 'oscillatory_speed', None)
        fit_f = getattr(res, 'oscillatory_frequency', None)
        row = {'flutter_speed': pk.flutter_speed, 'flutter_frequency': pk.flutter_frequency,
               'speed_difference': None, 'frequency_difference': None}
        if pk.flutter_speed is None or fit_u is None:
            row['agrees'] = pk.flutter_speed is None and fit_u is None
        else:
            du = (fit_u - pk.flutter_speed) / pk.flutter_speed
            df = (fit_f - pk.flutter_frequency) / pk.flutter_frequency
            row.update(speed_difference=du, frequency_difference=df,
                       agrees=bool(abs(du) <= AGREEMENT and abs(df) <= AGREEMENT))
        out.append((pk, row))
    return out
