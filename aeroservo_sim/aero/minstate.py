"""Karpel's minimum-state rational approximation of tabulated generalized aerodynamic forces.

``Q(p) ~ A0 + A1 p + A2 p^2 + D (p I - R)^-1 E p``, ``R = -diag(gamma)``, ``p = s b / U``:
one set of ``n_a`` aerodynamic lag states for the whole matrix (all modes and the gust
column together), where Roger's form needs ``n_a`` per column. With D fixed the fit is linear
in A0, A1, A2 and E column by column; with E fixed, linear in A0, A1, A2 and D row by row.
Karpel's method alternates the two until the misfit stops falling (ZAERO's "D-E and E-D
iterations"); :class:`~aeroservo_sim.aero.rfa.Constraints` hold terms at zero or make the fit
exact at chosen k in every sub-problem, and optional weights scale each element's misfit.

References
----------
M. Karpel, "Design for Active Flutter Suppression and Gust Alleviation Using State-Space
Aeroelastic Modeling", J. Aircraft 19(3), 1982.
M. Karpel and S. T. Hoadley, "Physically Weighted Approximations of Unsteady Aerodynamic
Forces Using the Minimum-State Method", NASA TP-3025, 1991.
S. H. Tiffany and W. M. Adams, "Nonlinear Programming Extensions to Rational Function
Approximation Methods for Unsteady Aerodynamic Forces", NASA TP-2776, 1988.
"""
import numpy as np

# (scipy.linalg is imported where it is used: the plant node imports this module with the
# model's fits, ~0.18 s of its start for a Roger fit that never calls lstsq; bench/start.py)
from .rfa import Constraints, checked_table, roger_fit

__all__ = ['MinimumStateRFA', 'ColumnView', 'minimum_state_fit']


class MinimumStateRFA:
    """A fitted minimum-state approximation.

    Attributes
    ----------
    A : ndarray (3, n_rows, n_cols)
        A0, A1, A2.
    D : ndarray (n_rows, n_lag)
    E : ndarray (n_lag, n_cols)
    lag_roots : ndarray (n_lag,)
        ``gamma`` > 0 (``R = -diag(gamma)``).
    k : ndarray
        The reduced frequencies fitted.
    element_error : ndarray (n_rows, n_cols)
        Per term: the largest misfit over the table over the largest ``|Q_ij|``.
    max_error : float
        The largest absolute misfit.
    history : list of float
        The weighted least-squares cost after each D-E / E-D iteration.
    """

    def __init__(self, A, D, E, lag_roots, k, element_error, max_error, history, table=None):
        self.A, self.D, self.E = A, D, E
        self.table = table
        self.lag_roots = np.asarray(lag_roots, dtype=float)
        self.k = k
        self.element_error = element_error
        self.max_error = max_error
        self.history = history

    @property
    def terms(self):
        """A0, A1, A2 as one array (3, r, c)."""
        return self.A

    @property
    def n_lag_states(self):
        """Aerodynamic lag states: one per root, for the whole matrix."""
        return self.lag_roots.size

    def lag_form(self):
        """``(roots, D, E)`` of ``D (p I - R)^-1 E p``."""
        return self.lag_roots, self.D, self.E

    def evaluate(self, p):
        """Evaluate at reduced Laplace values ``p`` (array) -> (len(p), r, c)."""
        p = np.atleast_1d(np.asarray(p, dtype=complex))
        return _evaluate(self.A, self.D, self.E, self.lag_roots, p)


class ColumnView:
    """Some columns of a minimum-state fit, seen as a fit of their own (Q_hh, or the gust
    column, of a fit of both side by side): ``evaluate``, ``terms``, the errors and the roots;
    ``fit`` is the whole, whose lag states the columns share.
    """

    def __init__(self, fit, columns):
        self.fit = fit
        self.columns = columns
        self.lag_roots = fit.lag_roots
        self.k = fit.k
        self.element_error = fit.element_error[:, columns]
        self.max_error = float(np.abs(fit.evaluate(1j * fit.k)[:, :, columns]
                                      - fit.table[:, :, columns]).max())

    @property
    def terms(self):
        """A0, A1, A2 of these columns (3, r, len(columns))."""
        return self.fit.A[:, :, self.columns]

    def evaluate(self, p):
        """These columns of the fit at reduced Laplace values ``p``."""
        return self.fit.evaluate(p)[:, :, self.columns]


def _evaluate(A, D, E, roots, p):
    poly = A[0][None] + p[:, None, None] * A[1][None] + (p * p)[:, None, None] * A[2][None]
    lag = p[:, None] / (p[:, None] + roots[None, :])            # (n_p, n_a)
    return poly + np.einsum('ia,pa,aj->pij', D, lag, E)


def _poly_basis(k):
    p = 1j * k
    return np.stack([np.ones_like(p), p, p * p], axis=1)      # (n_k, 3)


def _solve(poly, lagcols, target, weight, constraints, allowed):
    """One linear sub-problem: ``target ~ poly @ a + lagcols @ x`` (complex, per k and
    element), ``a`` the polynomial terms of each element, ``x`` shared by the elements.

    Each element's terms are eliminated in closed form (they are affine in ``x``: the
    constrained least squares of three unknowns, in the null space of the exact-point rows),
    which leaves one small least-squares problem in ``x``.

    Parameters
    ----------
    poly : (n_k, 3) complex
    lagcols : (n_el, n_k, n_a) complex
        The lag basis of each element.
    target : (n_el, n_k) complex
    weight : (n_el, n_k) real
    constraints : Constraints
        Its exact points (its zero terms are in ``allowed``).
    allowed : (n_el, 3) bool
        Which polynomial terms each element has (False: held at zero).

    Returns
    -------
    a : (n_el, 3) real
    x : (n_a,) real
    """
    n_el, n_k, n_a = lagcols.shape
    mask = allowed.astype(float)[:, None, :]                  # (n_el, 1, 3)

    def ri(z):                       # complex rows (..., n_k, m) -> real (..., 2 n_k, m)
        return np.concatenate([z.real, z.imag], axis=-2)
    w = weight[:, :, None]
    P = ri(w * poly[None]) * mask                             # (n_el, 2 n_k, 3)
    L = ri(w * lagcols)                                       # (n_el, 2 n_k, n_a)
    y = ri((weight * target)[:, :, None])[:, :, 0]            # (n_el, 2 n_k)
    pick = [(i, part) for t, i, part in constraints.matches(n_k)]
    if pick:
        Ca = np.array([poly[i].real if p == 'real' else poly[i].imag for i, p in pick])
        Ca = Ca[None] * mask                                  # (n_el, c, 3)
        Cx = np.stack([lagcols[:, i].real if p == 'real' else lagcols[:, i].imag
                       for i, p in pick], axis=1)             # (n_el, c, n_a)
        d = np.stack([target[:, i].real if p == 'real' else target[:, i].imag
                      for i, p in pick], axis=1)              # (n_el, c)
        Ca_pinv = np.linalg.pinv(Ca)                          # (n_el, 3, c)
        _, sv, vt = np.linalg.svd(Ca)                         # vt: (n_el, 3, 3)
        rank = np.sum(sv > 1e-12 * np.maximum(sv[:, :1], 1e-300), axis=1)
        # the null space of each element's rows, as columns (zero columns past its size)
        N = np.swapaxes(vt, 1, 2) * (np.arange(3)[None, None, :] >= rank[:, None, None])
        alpha0 = np.einsum('efc,ec->ef', Ca_pinv, d)
        alpha1 = -Ca_pinv @ Cx                                # (n_el, 3, n_a)
    else:
        N = np.broadcast_to(np.eye(3), (n_el, 3, 3))
        alpha0 = np.zeros((n_el, 3))
        alpha1 = np.zeros((n_el, 3, n_a))
    NPNp = N @ np.linalg.pinv(P @ N) if N.shape[2] else np.zeros((n_el, 3, 2 * n_k))
    M1 = np.eye(3)[None] - NPNp @ P                           # (n_el, 3, 3)
    c0 = np.einsum('efg,eg->ef', M1, alpha0) + np.einsum('efk,ek->ef', NPNp, y)
    c1 = M1 @ alpha1 - NPNp @ L                               # (n_el, 3, n_a)
    G = (P @ c1 + L).reshape(-1, n_a)
    r0 = (np.einsum('ekf,ef->ek', P, c0) - y).reshape(-1)
    from scipy.linalg import lstsq
    # gelsy (complete orthogonal factorization): a tenth of gelsd's time on these shapes
    x = lstsq(G, -r0, lapack_driver='gelsy', check_finite=False)[0] if n_a else np.zeros(0)
    a = (c0 + c1 @ x) * allowed
    return a, x


def minimum_state_fit(k, Q, lag_roots, constraints=None, weights=None, max_iter=100,
                      tol=1e-6, E0=None, zero_terms=None):
    """Fit the minimum-state form to tabulated forces.

    Parameters
    ----------
    k : array_like (n_k,)
        Reduced frequencies, increasing, >= 0.
    Q : array_like (n_k, n_rows, n_cols) complex
        The table at ``p = i k`` (for a model: Q_hh and the gust column side by side).
    lag_roots : array_like (n_lag,)
        Positive, distinct.
    constraints : Constraints, optional
        Default: A0 exact at k = 0 when the table has it.
    weights : array_like (n_k, n_rows, n_cols), optional
        Of each element's absolute misfit; default uniform (ZAERO's "uniform weighting"; on
        the strut-braced wing it gave a matrix-norm misfit of 3 % with 16 lag states, where
        weighting each element by one over its largest ``|Q_ij|`` gave 14 % after 300
        iterations). Karpel and Hoadley's physical weighting is a ``weights`` a user makes.
    max_iter : int
        D-E / E-D iterations (ZAERO's ``ITMAX``).
    tol : float
        Stop when the cost falls by less than this fraction in one iteration.
    zero_terms : dict, optional
        ``{column: [term, ...]}``: polynomial terms (0, 1, 2 for A0, A1, A2) held at zero in
        some columns beyond the constraints' (e.g. A1 and A2 of a gust column, whose force
        does not grow with k as an apparent mass does).
    E0 : ndarray (n_lag, n_cols), optional
        The start; default the rank-one part of each root's term in Roger's fit with the same
        roots (the leading right singular vector of ``A_{3+a}``, scaled by its singular value),
        or each lag on one column in turn where the table has too few k for that fit.

    Returns
    -------
    MinimumStateRFA
    """
    k, Q, roots = checked_table(k, Q, lag_roots)
    n_k, r, c = Q.shape
    n_a = roots.size
    if constraints is None:
        constraints = Constraints(da0=1 if k[0] == 0.0 else None)
    scale = np.abs(Q).max(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    if weights is None:
        W = np.ones(Q.shape)
    else:
        W = np.asarray(weights, dtype=float)
        if W.shape != Q.shape or not np.all(np.isfinite(W)) or np.any(W < 0):
            raise ValueError(f'weights must be finite, >= 0 and of shape {Q.shape}')
    poly = _poly_basis(k)
    lag = (1j * k)[:, None] / ((1j * k)[:, None] + roots[None, :])    # (n_k, n_a)
    allowed = np.ones((r, c, 3), bool)                  # the terms of each element
    allowed[:, :, constraints.zero_terms] = False
    for col, terms in (zero_terms or {}).items():
        allowed[:, col, list(terms)] = False
    if E0 is None:
        E = np.zeros((n_a, c))
        if 2 * n_k >= 3 + n_a:
            start = roger_fit(k, Q, roots, constraints)
            for a in range(n_a):
                _, sv, vt = np.linalg.svd(start.A[3 + a])
                E[a] = np.sqrt(sv[0]) * vt[0]
        else:                       # too few k for Roger's start: each lag on one column
            E[np.arange(n_a), np.arange(n_a) % c] = 1.0
    else:
        E = np.array(E0, dtype=float)
    A = np.zeros((3, r, c))
    D = np.zeros((r, n_a))
    history = []
    for _ in range(max_iter):
        # E fixed: each row i gives A[:, i, :] and D[i]
        for i in range(r):
            cols = lag[None, :, :] * E.T[:, None, :]             # (c, n_k, n_a)
            a, D[i] = _solve(poly, cols, Q[:, i, :].T, W[:, i, :].T, constraints,
                             allowed[i])
            A[:, i, :] = a.T
        # D fixed: each column j gives A[:, :, j] and E[:, j]
        for j in range(c):
            cols = lag[None, :, :] * D[:, None, :]               # (r, n_k, n_a)
            a, E[:, j] = _solve(poly, cols, Q[:, :, j].T, W[:, :, j].T, constraints,
                                allowed[:, j])
            A[:, :, j] = a.T
        cost = float(np.sum((W * np.abs(_evaluate(A, D, E, roots, 1j * k) - Q)) ** 2))
        history.append(cost)
        if len(history) > 1 and history[-2] - cost <= tol * history[-2]:
            break
    misfit = np.abs(_evaluate(A, D, E, roots, 1j * k) - Q)
    element_error = misfit.max(axis=0) / scale
    return MinimumStateRFA(A, D, E, roots, k, element_error, float(misfit.max()), history, Q)
