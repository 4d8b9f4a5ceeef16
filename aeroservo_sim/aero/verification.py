"""How far a rational function approximation may be trusted: checked against the forces it
was not fitted to, and the reduced frequencies it needs to be fitted to.

A fit reproduces its tabulated points well by construction (least squares); between them it
is unconstrained. :func:`verify_fit` compares any fit (an object with ``evaluate(p)``, ``p =
i k``: Roger's of :mod:`.rfa`, a minimum-state fit) with a reference table on a dense grid of
reduced frequencies that were not fitted (:func:`verification_grid`), and says where the fit
is worse than a threshold. :func:`fill_gaps` adds fitting frequencies where a tabulated list
leaves a gap too wide for the fit to be held in it.

References
----------
S. H. Tiffany and W. M. Adams, "Nonlinear Programming Extensions to Rational Function
Approximation Methods for Unsteady Aerodynamic Forces", NASA TP-2776, 1988 (the fit's error
is judged over the frequency range of interest, not at the fitted points only).
M. Karpel, "Design for Active Flutter Suppression and Gust Alleviation Using State-Space
Aeroelastic Modeling", J. Aircraft 19(3), 1982 (the gust and flutter frequencies the fit must
hold).
"""
from dataclasses import dataclass, field

import numpy as np

__all__ = ['DEFAULT_THRESHOLD', 'GAP_TRIGGER', 'GAP_MAX_RATIO', 'FitReport', 'verify_fit',
           'fill_gaps', 'verification_grid']

#: The largest acceptable matrix-norm misfit, relative to the forces at the same k.
#: A relative error eps of the aerodynamic matrix acts on the aeroelastic eigenvalues like a
#: change of dynamic pressure by eps, so 5 % is about 2.5 % of flutter speed
#: (U ~ sqrt(q)): the order of the spread between doublet-lattice codes on the same
#: geometry, and the few-percent level of the fits Tiffany and Adams (1988) call good. Above
#: it the fit, not the aerodynamic theory, sets the model's error.
DEFAULT_THRESHOLD = 0.05

#: A gap between consecutive positive tabulated k is filled when k_{i+1} / k_i exceeds this.
GAP_TRIGGER = 2.5
#: ... with geometric points so that no ratio within the gap exceeds this.
GAP_MAX_RATIO = 2.0

#: The floor of the per-k norm (a fraction of the table's largest), so that a force that
#: passes through zero does not make a tiny absolute misfit look large.
_NORM_FLOOR = 0.01


@dataclass
class FitReport:
    """The misfit of one fit against a reference table on a dense grid.

    Attributes
    ----------
    name : str
        What was fitted (``'Qhh'``, ``'Qhg'``).
    k : ndarray (n_k,)
        The reduced frequencies of the reference table.
    term_error : ndarray (rows, cols)
        Per term: ``max_k |fit_ij - Q_ij| / max_k |Q_ij|`` (absolute where ``Q_ij`` is zero):
        the measure of :attr:`~aeroservo_sim.aero.rfa.RogerRFA.element_error`, on the grid.
    norm_error : ndarray (n_k,)
        Per k: ``||fit(ik) - Q(ik)||_2 / max(||Q(ik)||_2, 0.01 max_k ||Q||_2)``, the misfit
        relative to the forces **at that k** (spectral norm; a flutter or gust frequency
        where the forces are small is judged on its own forces, not on the high-k apparent
        mass).
    threshold : float
        The limit of ``norm_error``.
    worst : float
        ``max norm_error``; ``worst_k`` its reduced frequency.
    worst_term : float
        ``max term_error``; ``worst_term_index`` (i, j), ``worst_term_k`` where it occurs.
    bad_ranges : list of (float, float)
        The closed k intervals (first and last grid point of each run of consecutive points)
        where ``norm_error > threshold``.
    """

    name: str
    k: np.ndarray
    term_error: np.ndarray
    norm_error: np.ndarray
    threshold: float
    worst: float
    worst_k: float
    worst_term: float
    worst_term_index: tuple
    worst_term_k: float
    bad_ranges: list = field(default_factory=list)

    @property
    def ok(self):
        """Whether the fit is within the threshold everywhere on the grid."""
        return not self.bad_ranges

    def warning(self):
        """One line naming the k ranges of a fit worse than the threshold (None if it is not)."""
        if self.ok:
            return None
        ranges = ', '.join(f'k = {lo:.3g}' if lo == hi else f'{lo:.3g} <= k <= {hi:.3g}'
                           for lo, hi in self.bad_ranges)
        return (f'{self.name} fit: misfit above {100 * self.threshold:.0f} % of the forces for '
                f'{ranges} (worst {100 * self.worst:.0f} % at k = {self.worst_k:.3g}, '
                f'{len(self.k)} verification frequencies)')

    def as_dict(self, per_k=True):
        """The report as plain numbers (JSON and YAML safe); the per-k errors unless
        ``per_k`` is False.
        """
        out = {'name': self.name, 'threshold': float(self.threshold),
               'n_k': int(len(self.k)), 'k_min': float(self.k.min()),
               'k_max': float(self.k.max()),
               'worst_norm_error': float(self.worst), 'worst_k': float(self.worst_k),
               'worst_term_error': float(self.worst_term),
               'worst_term': [int(i) for i in self.worst_term_index],
               'worst_term_k': float(self.worst_term_k),
               'bad_k_ranges': [[float(lo), float(hi)] for lo, hi in self.bad_ranges],
               'warning': self.warning()}
        if per_k:
            out['k'] = [float(x) for x in self.k]
            out['norm_error'] = [float(x) for x in self.norm_error]
        return out


def verify_fit(fit, k, Q, threshold=DEFAULT_THRESHOLD, name='Q'):
    """The misfit of ``fit`` against the reference forces ``Q`` at reduced frequencies ``k``.

    Parameters
    ----------
    fit : object
        Anything with ``evaluate(p) -> (len(p), rows, cols)`` complex at ``p = i k``.
    k : array_like (n_k,)
        Reduced frequencies, >= 0; for a verification, not (only) the fitted ones
        (:func:`verification_grid`).
    Q : array_like (n_k, rows, cols), complex
        The reference forces at ``k`` (the aerodynamic theory the fit approximates).
    threshold : float
        Limit of the per-k matrix-norm error (default :data:`DEFAULT_THRESHOLD`, 5 %).
    name : str
        What the fit is of, for the report and its warning.

    Returns
    -------
    FitReport
    """
    k = np.asarray(k, dtype=float)
    Q = np.asarray(Q, dtype=complex)
    if k.ndim != 1 or k.size == 0 or np.any(k < 0) or not np.all(np.isfinite(k)):
        raise ValueError(f'k must be a non-empty vector of reduced frequencies >= 0, got '
                         f'shape {k.shape}')
    if Q.ndim != 3 or Q.shape[0] != k.size:
        raise ValueError(f'Q has shape {Q.shape} but should be ({k.size}, rows, cols)')
    if not threshold > 0:
        raise ValueError(f'threshold must be positive, got {threshold}')
    F = np.asarray(fit.evaluate(1j * k))
    if F.shape != Q.shape:
        raise ValueError(f'the fit gives shape {F.shape} but the table has {Q.shape}')
    diff = F - Q
    misfit = np.abs(diff)
    scale = np.abs(Q).max(axis=0)
    term = np.where(scale > 0, misfit.max(axis=0) / np.where(scale > 0, scale, 1.0),
                    misfit.max(axis=0))
    ref = np.linalg.norm(Q, ord=2, axis=(1, 2))
    floor = _NORM_FLOOR * ref.max() if ref.max() > 0 else 1.0
    norm_error = np.linalg.norm(diff, ord=2, axis=(1, 2)) / np.maximum(ref, floor)
    w = int(np.argmax(norm_error))
    ij = np.unravel_index(int(np.argmax(term)), term.shape)
    kt = int(np.argmax(misfit[(slice(None),) + ij]))
    return FitReport(name, k, term, norm_error, float(threshold), float(norm_error[w]),
                     float(k[w]), float(term[ij]), tuple(int(i) for i in ij), float(k[kt]),
                     _runs(k, norm_error > threshold))


def _runs(k, mask):
    """(first k, last k) of each run of consecutive True in ``mask`` (k sorted)."""
    order = np.argsort(k)
    k, mask = k[order], mask[order]
    out, start = [], None
    for i, bad in enumerate(mask):
        if bad and start is None:
            start = i
        if start is not None and (not bad or i == mask.size - 1):
            stop = i if bad else i - 1
            out.append((float(k[start]), float(k[stop])))
            start = None
    return out


def fill_gaps(k, trigger=GAP_TRIGGER, max_ratio=GAP_MAX_RATIO):
    """Fitting frequencies where a tabulated list leaves a gap.

    The rule: consecutive positive k with ``k_{i+1} / k_i > trigger`` (2.5) get geometric
    points in between, as few as make no ratio exceed ``max_ratio`` (2). k = 0 (the steady
    point) starts no gap. For ZAERO's strut-braced-wing deck (0.02, 0.5, 1.0, ..., 5.0) this
    fills 0.02 -> 0.5 (ratio 25: four points, 0.038 ... 0.263, ratio 1.9) where the gust
    (k ~ 0.13) and the buckled-wing flutter are, and leaves 0.5 -> 1.0 (ratio 2) and the
    rest alone. A fit is unconstrained between its points: a ratio of 25 lets it wander by
    tens of percent where the deck has no data (:func:`verify_fit` shows it).

    Parameters
    ----------
    k : array_like (n_k,)
        Reduced frequencies, increasing.
    trigger, max_ratio : float
        ``trigger >= max_ratio > 1``.

    Returns
    -------
    k_filled : ndarray
        ``k`` with the added points, increasing.
    added : ndarray
        The added points alone.
    """
    k = np.asarray(k, dtype=float)
    if not (trigger >= max_ratio > 1.0):
        raise ValueError(f'need trigger >= max_ratio > 1, got {trigger} and {max_ratio}')
    if k.ndim != 1 or np.any(np.diff(k) <= 0):
        raise ValueError('reduced frequencies k must be a strictly increasing vector')
    added = []
    for lo, hi in zip(k[:-1], k[1:]):
        if lo > 0 and hi / lo > trigger:
            n = int(np.ceil(np.log(hi / lo) / np.log(max_ratio)))
            added.extend(np.geomspace(lo, hi, n + 1)[1:-1])
    added = np.array(added, dtype=float)
    return np.union1d(k, added), added


def verification_grid(k, count=40):
    """A dense grid of reduced frequencies over the range of ``k``: ``k = 0`` (if ``k`` has
    it) and ``count`` values geometric from the smallest positive k to the largest (the
    flutter and gust frequencies of a wing sit at the low end, where a linear grid would be
    thin); the interior points are not fitting points in general.
    """
    k = np.asarray(k, dtype=float)
    kpos = k[k > 0]
    if kpos.size == 0 or count < 2:
        raise ValueError('the verification grid needs a positive reduced frequency and '
                         'count >= 2')
    grid = np.geomspace(kpos.min(), kpos.max(), int(count))
    return np.concatenate([[0.0], grid]) if np.any(k == 0) else grid
