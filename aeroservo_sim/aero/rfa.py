"""Roger's rational function approximation of tabulated generalized aerodynamic forces.

``Q(p) ~ A0 + A1 p + A2 p^2 + sum_j A_{j+3} p / (p + gamma_j)``, ``p = s b / U`` the reduced
Laplace variable and ``gamma_j`` the (positive) lag roots. The real matrices A are fitted by
linear least squares to the complex table at ``p = i k``, one element at a time with a shared
basis; with ``k = 0`` in the table, the steady term A0 is held to Q(0) exactly unless
:class:`Constraints` say otherwise (ZAERO's ``APCONST``: a term set to zero, or the fit made
exact at a tabulated k).

Every fit here and in :mod:`aeroservo_sim.aero.minstate` has the same two views:
``evaluate(p)`` and the state-space form ``terms`` (A0, A1, A2) plus :meth:`RogerRFA.lag_form`
``(roots, D, E)`` with ``Q(p) = A0 + A1 p + A2 p^2 + D (p I - R)^-1 E p``, ``R = -diag(roots)``.

References
----------
K. L. Roger, "Airplane Math Modeling Methods for Active Control Design", AGARD-CP-228, 1977.
S. H. Tiffany and W. M. Adams, "Nonlinear Programming Extensions to Rational Function
Approximation Methods for Unsteady Aerodynamic Forces", NASA TP-2776, 1988.
"""
import numpy as np

__all__ = ['RogerRFA', 'roger_fit', 'default_lag_roots', 'zaero_lag_roots', 'Constraints',
           'constrained_lstsq', 'checked_table']


class Constraints:
    """Constraints on the polynomial terms of a fit, as ZAERO's ``APCONST`` gives them.

    Parameters
    ----------
    da0, da1, da2 : int or None
        For A0, A1, A2 in turn: ``None`` or ``0``, free; ``-1``, the term is zero; ``m > 0``,
        the fit is exact at the m-th tabulated reduced frequency (1-based): its real part for
        A0 and A2, its imaginary part for A1 (Tiffany and Adams, NASA TP-2776, sec. 3).

    References
    ----------
    ZONA Technology, ZAERO Theoretical Manual, ch. 9 (APCONST, MINSTAT).
    """

    def __init__(self, da0=None, da1=None, da2=None):
        vals = []
        for name, v in (('da0', da0), ('da1', da1), ('da2', da2)):
            if v is not None and (int(v) != v or v < -1):
                raise ValueError(f'{name} must be -1, 0 or a positive index, got {v!r}')
            vals.append(None if v in (None, 0) else int(v))
        self.da = tuple(vals)

    @property
    def zero_terms(self):
        """Indices of the polynomial terms held at zero."""
        return [t for t, v in enumerate(self.da) if v == -1]

    def matches(self, n_k):
        """``(term, k index, part)`` of each exactness condition; part 'real' or 'imag'."""
        out = []
        for t, v in enumerate(self.da):
            if v is not None and v > 0:
                if v > n_k:
                    raise ValueError(f'APCONST asks for an exact fit at reduced frequency {v} '
                                     f'of a table of {n_k}')
                out.append((t, v - 1, 'imag' if t == 1 else 'real'))
        return out

    def as_dict(self):
        return dict(zip(('da0', 'da1', 'da2'), (0 if v is None else v for v in self.da)))

    def __repr__(self):
        return f'Constraints({self.as_dict()})'


def constrained_lstsq(G, Y, C=None, d=None):
    """Least squares ``min ||G x - y||`` for each column of Y subject to ``C x = d``.

    Parameters
    ----------
    G : ndarray (m, t)
    Y : ndarray (m, r)
    C : ndarray (c, t), optional
    d : ndarray (c, r), optional

    Returns
    -------
    ndarray (t, r)
        Solved in the null space of C (``x = x_p + N z``): the constraints hold to rounding.
    """
    if C is None or C.shape[0] == 0:
        return np.linalg.lstsq(G, Y, rcond=None)[0]
    xp = np.linalg.lstsq(C, d, rcond=None)[0]
    _, sv, vt = np.linalg.svd(C)
    rank = int(np.sum(sv > sv[0] * 1e-12)) if sv.size else 0
    N = vt[rank:].T
    z = np.linalg.lstsq(G @ N, Y - G @ xp, rcond=None)[0]
    return xp + N @ z


def zaero_lag_roots(k_max, count):
    """ZAERO's default lag roots (``AEROLAG`` without roots): ``1.7 k_max (i / (n + 1))^2``.

    Read off ZAERO's own output: the cropped-wing ASE example (k_max 1.0) prints 0.0472 ...
    1.1806 for 5 roots and 0.01405 ... 1.405 for 10; the GAFA example (k_max 0.3) 0.002267
    ... 0.44427 for 14 (``zaero_examples/ase``).
    """
    i = np.arange(1, count + 1)
    return 1.7 * k_max * (i / (count + 1.0)) ** 2


def default_lag_roots(k_max, count=4):
    """Lag roots spread geometrically over the fitted reduced-frequency range.

    Parameters
    ----------
    k_max : float
        Highest reduced frequency of the table.
    count : int
        How many lag roots.

    Returns
    -------
    ndarray
        ``count`` roots spaced geometrically from ``k_max / 60`` to ``k_max / 2``: within the
        fitted range of k, as Tiffany and Adams advise (for Theodorsen's forces fitted up to
        k = 3 this gives 0.05 ... 1.5 and a misfit below 1 % of each term).
    """
    return np.geomspace(k_max / 60.0, k_max / 2.0, count)


class RogerRFA:
    """A fitted Roger approximation.

    Attributes
    ----------
    A : ndarray (3 + n_lag, n_rows, n_cols)
        ``A[0]``, ``A[1]``, ``A[2]`` the steady, damping and apparent-mass terms, ``A[3 + j]``
        the lag term of root ``lag_roots[j]``.
    lag_roots : ndarray (n_lag,)
    k : ndarray
        The reduced frequencies fitted.
    element_error : ndarray (n_rows, n_cols)
        Per term ``Q_ij``: the largest misfit over the table divided by the largest ``|Q_ij|``
        (or absolute where the term is zero).
    max_error : float
        The largest absolute misfit over all terms and points.
    """

    def __init__(self, A, lag_roots, k, element_error, max_error):
        self.A = A
        self.lag_roots = np.asarray(lag_roots, dtype=float)
        self.k = k
        self.element_error = element_error
        self.max_error = max_error

    def evaluate(self, p):
        """Evaluate the approximation at reduced Laplace values ``p`` (array) -> (len(p), r, c)."""
        p = np.atleast_1d(np.asarray(p, dtype=complex))
        basis = _basis(p, self.lag_roots)
        return np.einsum('pt,trc->prc', basis, self.A)

    @property
    def terms(self):
        """A0, A1, A2 as one array (3, r, c)."""
        return self.A[:3]

    @property
    def n_lag_states(self):
        """Aerodynamic lag states of the state-space form: one per root and column."""
        return self.lag_roots.size * self.A.shape[2]

    def lag_form(self):
        """``(roots, D, E)`` of ``D (p I - R)^-1 E p``: root j's block is ``A_{3+j}`` times
        ``p / (p + gamma_j)`` on every column (``R`` repeats each root once per column).
        """
        c = self.A.shape[2]
        roots = np.repeat(self.lag_roots, c)
        D = np.concatenate(list(self.A[3:]), axis=1) if self.lag_roots.size else \
            np.zeros((self.A.shape[1], 0))
        E = np.tile(np.eye(c), (self.lag_roots.size, 1))
        return roots, D, E


def _exact_rows(basis, Qflat, constraints, free):
    """The equality rows ``C x = d`` of the constraints' exact points, over the free terms."""
    C, d = [], []
    for term, i, part in constraints.matches(basis.shape[0]):
        if term not in free:
            continue
        C.append(basis[i].real if part == 'real' else basis[i].imag)
        d.append(Qflat[i].real if part == 'real' else Qflat[i].imag)
    if not C:
        return None, None
    return np.array(C), np.array(d)


def _basis(p, lag_roots):
    cols = [np.ones_like(p), p, p * p] + [p / (p + g) for g in lag_roots]
    return np.stack(cols, axis=1)


def checked_table(k, Q, lag_roots):
    """``(k, Q, lag_roots)`` as arrays, checked once for every fit: k increasing from >= 0, Q of
    shape (n_k, rows, cols), the roots positive and distinct (ValueError naming which).
    """
    k = np.asarray(k, dtype=float)
    Q = np.asarray(Q, dtype=complex)
    lag_roots = np.asarray(lag_roots, dtype=float)
    if k.ndim != 1 or Q.ndim != 3 or Q.shape[0] != k.size:
        raise ValueError(f'Q has shape {Q.shape} but should be ({k.size}, rows, cols)')
    if np.any(np.diff(k) <= 0) or k[0] < 0:
        raise ValueError('reduced frequencies k must be >= 0 and strictly increasing')
    if np.any(lag_roots <= 0) or np.unique(lag_roots).size != lag_roots.size:
        raise ValueError('lag roots must be positive and distinct')
    return k, Q, lag_roots


def roger_fit(k, Q, lag_roots, constraints=None):
    """Fit Roger's form to tabulated forces.

    Parameters
    ----------
    k : array_like (n_k,)
        Reduced frequencies, increasing, >= 0.
    Q : array_like (n_k, n_rows, n_cols), complex
        Tabulated generalized aerodynamic forces at ``p = i k``.
    lag_roots : array_like (n_lag,)
        Positive, distinct lag roots.
    constraints : Constraints, optional
        Terms held at zero or exact points; default: A0 exact at k = 0 when the table has it.

    Returns
    -------
    RogerRFA
    """
    k, Q, lag_roots = checked_table(k, Q, lag_roots)
    n_terms = 3 + lag_roots.size
    if 2 * k.size < n_terms:
        raise ValueError(f'{k.size} reduced frequencies are too few to fit {n_terms} terms')
    basis = _basis(1j * k, lag_roots)                       # (n_k, n_terms)
    if constraints is None:
        constraints = Constraints(da0=1 if k[0] == 0.0 else None)
    rows = np.concatenate([basis.real, basis.imag])         # (2 n_k, n_terms)
    rhs = np.concatenate([Q.real, Q.imag]).reshape(2 * k.size, -1)
    free = [t for t in range(n_terms) if t not in constraints.zero_terms]
    A = np.zeros((n_terms,) + Q.shape[1:])
    if constraints.da == (1, None, None) and k[0] == 0.0:
        # A0 exact at k = 0 is A0 = Q(0): the static aeroelastic behaviour is exact
        A[0] = Q[0].real
        rhs_free = rhs - np.outer(rows[:, 0], A[0].ravel())
        sol = np.linalg.lstsq(rows[:, 1:], rhs_free, rcond=None)[0]
        A[1:] = sol.reshape((n_terms - 1,) + Q.shape[1:])
    else:
        C, d = _exact_rows(basis[:, free], Q.reshape(k.size, -1), constraints, free)
        A[free] = constrained_lstsq(rows[:, free], rhs, C, d).reshape((len(free),)
                                                                       + Q.shape[1:])
    misfit = np.abs(np.einsum('pt,trc->prc', basis, A) - Q)
    scale = np.abs(Q).max(axis=0)
    element_error = np.where(scale > 0, misfit.max(axis=0) / np.where(scale > 0, scale, 1.0),
                             misfit.max(axis=0))
    return RogerRFA(A, lag_roots, k, element_error, float(misfit.max()))
