"""The rational fit of a model's forces, by the method it asks for: one entry point for the
model reader and the importers.

``roger``: :func:`aeroservo_sim.aero.rfa.roger_fit` of Q_hh and of the gust column, each with
its own lag states (n per root for Q_hh, one per root for the gust).
``minimum-state``: :func:`aeroservo_sim.aero.minstate.minimum_state_fit` of both side by side,
one set of lag states for the whole matrix, seen as two column views.
"""
import numpy as np

from .minstate import ColumnView, minimum_state_fit
from .rfa import roger_fit

__all__ = ['RFA_METHODS', 'fit_forces']

#: The rational approximations a model may ask for (``aerodynamics.rfa.method``).
RFA_METHODS = ('roger', 'minimum-state')


def fit_forces(k, Q, Qg, roots, method='roger', constraints=None, iterations=100,
               gust_constraints=None, gust_roots=None):
    """Fit Q_hh and the gust column.

    Parameters
    ----------
    k : ndarray (n_k,)
    Q : ndarray (n_k, n, n) complex
    Qg : ndarray (n_k, n, n_g) complex or None
        The gust column, or one column per gust station.
    roots : array_like
        Lag roots (> 0).
    method : {'roger', 'minimum-state'}
    constraints : Constraints, optional
    iterations : int
        The minimum-state method's D-E / E-D iterations.
    gust_constraints : Constraints, optional
        The gust column's, where they differ from Q_hh's (Roger: its own fit; minimum-state:
        only its zero terms can differ, the exact points are Q_hh's).
    gust_roots : array_like, optional
        Roger only: the gust column's own lag roots (default ``roots``). Its phase turns with
        the gust's travel over the wing, which wants more lags than Q_hh.

    Returns
    -------
    fit, fit_gust
        Each with ``evaluate(p)``, ``terms`` and the errors; ``fit_gust`` None without Qg.
    """
    if method == 'roger':
        return (roger_fit(k, Q, roots, constraints),
                roger_fit(k, Qg, roots if gust_roots is None else gust_roots,
                          gust_constraints or constraints) if Qg is not None else None)
    if method != 'minimum-state':
        raise ValueError(f'method must be one of {RFA_METHODS}, got {method!r}')
    if gust_roots is not None:
        raise ValueError('the minimum-state method shares its lag roots between Q_hh and the '
                         "gust column: gust lag roots are for Roger's method")
    n = Q.shape[1]
    ng = 0 if Qg is None else Qg.shape[2]        # one gust column, or one per station
    zero = {n + j: gust_constraints.zero_terms for j in range(ng)} \
        if (ng and gust_constraints) else None
    whole = minimum_state_fit(k, Q if Qg is None else np.concatenate([Q, Qg], axis=2), roots,
                              constraints, max_iter=iterations, zero_terms=zero)
    return (ColumnView(whole, slice(0, n)),
            ColumnView(whole, slice(n, n + ng)) if Qg is not None else None)
