"""Static aeroelastic trim of a free flying aircraft at a load factor (the seed's P_0).

At load factor n the inertial and gravity loads of the accelerating aircraft are ``n G``
(``G``: the model's ``trim.gravity_per_g``, the generalized force of one g) and the rigid
incidence alpha adds ``q Q_alpha alpha`` (``trim.aero_per_alpha``). In equilibrium

    (K_r - q A0) xi = q Q_alpha alpha + n G

with A0 = Q(0) the steady aerodynamic stiffness. The rigid-body coordinates (zero rows and
columns in K_r and A0: the free plunge of the strut-braced wing) have no stiffness; their
equations are the force balance that fixes alpha, and their own values are set to zero
(the datum). The load ``P0 = q Q_alpha alpha + n G`` then acts unchanged through a
transient (:meth:`Simulator.apply_static_load`), so the trimmed state is an equilibrium of
the equations of motion and a gust or a switch moves the response away from it.

References
----------
W. P. Rodden and E. H. Johnson, MSC/Nastran Aeroelastic Analysis User's Guide, ch. 3
(static aeroelasticity of a free aircraft, inertia relief).
P. C. Chen and E. Sulaeman, AIAA J. 41(9), 2003, sec. VI (trim at 2.5 g and -1 g).
"""
from dataclasses import dataclass

import numpy as np

from ..model.statespace import _aero_terms, parameter_rows

__all__ = ['TrimSolution', 'free_trim', 'trim_load', 'rigid_coordinates', 'trim_case',
           'trimmed_simulation', 'trim_state']


@dataclass
class TrimSolution:
    """``xi`` (n,), ``alpha`` [rad], the constant load ``load`` (n,) and the region index."""

    xi: np.ndarray
    alpha: float
    load: np.ndarray
    region: int
    load_factor: float
    speed: float


def _columns(model, where):
    t = model.trim or {}
    qa, g = t.get('aero_per_alpha'), t.get('gravity_per_g')
    if qa is None or g is None:
        raise ValueError(f'{where} needs the model\'s trim.aero_per_alpha and '
                         f'trim.gravity_per_g')
    return np.asarray(qa, float), np.asarray(g, float)


def rigid_coordinates(model, region):
    """Indices of coordinates without stiffness (zero K row and column) in ``region``."""
    K = model.regions[region].K
    scale = max(np.max(np.abs(K)), 1e-300)
    return [i for i in range(model.n)
            if np.max(np.abs(K[i])) <= 1e-12 * scale and np.max(np.abs(K[:, i])) <= 1e-12 * scale]


def trim_load(model, speed, load_factor, alpha):
    """``P0 = q Q_alpha alpha + n G`` [generalized forces]."""
    qa, g = _columns(model, 'trim_load')
    q = 0.5 * model.density * speed ** 2
    return q * qa * float(alpha) + float(load_factor) * g


def free_trim(model, speed, load_factor, region=None):
    """Trim ``model`` at ``speed`` [m/s] and load factor ``load_factor`` [g].

    Parameters
    ----------
    region : int, optional
        Use this region's stiffness; by default the first region whose trim lies in itself.

    Returns
    -------
    TrimSolution

    Raises
    ------
    ValueError
        Without trim columns, without a rigid-body coordinate to balance, or if no region's
        trim lies in its own region.
    """
    from ..model.regions import locate_region
    qa, g = _columns(model, 'free_trim')
    if not speed > 0:
        raise ValueError(f'airspeed must be > 0 m/s, got {speed}')
    q = 0.5 * model.density * speed ** 2
    A0 = _aero_terms(model, speed)[0] / q          # q A0 -> A0
    Cv = parameter_rows(model)[:, :model.n]
    candidates = range(len(model.regions)) if region is None else [region]
    for r in candidates:
        K = model.regions[r].K
        rigid = rigid_coordinates(model, r)
        if not rigid:
            raise ValueError('a free trim needs a rigid-body coordinate (no stiffness), e.g. '
                             'the plunge of a SUPORT')
        free = [i for i in range(model.n) if i not in rigid]
        # unknowns: xi[free] and alpha; equations: all n rows
        Amat = np.zeros((model.n, len(free) + 1))
        Amat[:, :len(free)] = (K - q * A0)[:, free]
        Amat[:, -1] = -q * qa
        rhs = load_factor * g
        sol, res, rank, _ = np.linalg.lstsq(Amat, rhs, rcond=None)
        if rank < Amat.shape[1]:
            raise ValueError('the trim equations are singular (alpha does not balance the '
                             'rigid-body load)')
        xi = np.zeros(model.n)
        xi[free] = sol[:-1]
        alpha = float(sol[-1])
        if region is not None or locate_region(model, Cv @ xi) == r:
            return TrimSolution(xi, alpha, trim_load(model, speed, load_factor, alpha), r,
                                float(load_factor), float(speed))
    raise ValueError(f'no trim at {speed} m/s and {load_factor} g lies in its own region')


def trim_case(model, name):
    """The model's trim case ``name`` (``trim.cases``), or a ValueError listing the names."""
    cases = (model.trim or {}).get('cases') or []
    for c in cases:
        if c['name'] == name:
            return c
    raise ValueError(f'unknown trim case {name!r}; the model has '
                     f'{[c["name"] for c in cases] or "none"}')


def trimmed_simulation(model, speed, case, duration, dt=1e-3, disturbances=None,
                       source='computed', switching='event', database=None, backend='auto'):
    """A transient from a trimmed state with the trim loads acting throughout (the seed's
    Figs 13-14).

    Parameters
    ----------
    case : str
        A trim case of the model (e.g. ``'2.5g'``).
    source : {'computed', 'deck'}
        ``computed``: :func:`free_trim` at ``speed``; ``deck``: the case's own ``modal``
        vector and ``alpha`` (e.g. ZAERO's DMI trim vector), the load from that alpha.

    Returns
    -------
    SimulationResult
        ``meta['trim']`` holds the load factor, alpha [rad], source and region.
    """
    from ..engine.simulate import simulate
    x0, load, meta = trim_state(model, speed, case, source)
    res = simulate(model, speed, duration, dt, disturbances=disturbances, x0=x0,
                   trim_force=load, switching=switching, database=database, backend=backend)
    res.meta['trim'] = meta
    return res


def trim_state(model, speed, case, source='computed'):
    """The initial state and the constant load of a trimmed run (one definition for
    :func:`trimmed_simulation` and the plant node's ``trim`` parameter).

    Returns
    -------
    x0 : ndarray (n_states,)
        The trimmed coordinates, all rates and lag states zero.
    load : ndarray (n,)
        The trim load that acts throughout the run.
    meta : dict
        ``case``, ``load_factor``, ``alpha`` [rad], ``source``.
    """
    from ..model.statespace import state_names
    c = trim_case(model, case)
    if source == 'computed':
        t = free_trim(model, speed, c['load_factor'])
        xi, alpha, load = t.xi, t.alpha, t.load
    elif source == 'deck':
        if c.get('modal') is None or c.get('alpha') is None:
            raise ValueError(f'trim case {case!r} has no modal vector or alpha')
        xi, alpha = np.asarray(c['modal'], float), float(c['alpha'])
        load = trim_load(model, speed, c['load_factor'], alpha)
    else:
        raise ValueError(f"source must be 'computed' or 'deck', got {source!r}")
    x0 = np.zeros(len(state_names(model)))
    x0[:model.n] = xi
    return x0, load, {'case': case, 'load_factor': c['load_factor'], 'alpha': alpha,
                      'source': source}
