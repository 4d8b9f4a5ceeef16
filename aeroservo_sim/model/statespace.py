"""Continuous state-space of each sub-linear system (Chen & Sulaeman eq. 2-4).

With Roger's approximation ``Q(p) = A0 + A1 p + A2 p^2 + sum_j A_{3+j} p/(p + gamma_j)``, the
equations of motion of region r at airspeed U, ``q = rho U^2 / 2``,

    M_r xi'' + B_r xi' + K_r xi = q Q(p) xi + q Q_g(p) w_g/U + F u_f + f0_r

become ``x' = A x + B u + c`` with the states

    x = [xi, xi', x_1 ... x_nlag, g_1 ... g_nlag]

where the aerodynamic lag states obey ``x_j' = xi' - (gamma_j U / b) x_j`` (n each) and, with
a gust column, ``g_j' = w_g'/U - (gamma_j U / b) g_j`` (one each; one per root and station for
a gust split into stations). The inputs are ``u = [u_f (external forces), w_g, w_g', w_g'']``
(three per station, each at its delay: :mod:`aeroservo_sim.model.gust_stations`) and the
affine term c carries the region's offset force (e.g. the freeplay offset moment). Outputs
``y = C x + D u + y0``.

References
----------
M. Karpel, "Design for Active Flutter Suppression and Gust Alleviation Using State-Space
Aeroelastic Modeling", J. Aircraft 19(3), 1982.
"""
from dataclasses import dataclass

import numpy as np

__all__ = ['ContinuousSystem', 'aeroelastic_system', 'aeroelastic_systems', 'state_names',
           'input_names', 'parameter_rows', 'static_trim', 'force_column']


@dataclass
class ContinuousSystem:
    """``x' = A x + B u + c``, ``y = C x + D u + y0``, and the nonlinear parameters
    ``v = Cv x``.
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    C: np.ndarray
    D: np.ndarray
    y0: np.ndarray
    Cv: np.ndarray
    states: list
    inputs: list
    outputs: list
    speed: float
    region: str


def state_names(model):
    """Names of the states, in order (coordinates, rates, aerodynamic lag states: Roger's
    per root and coordinate then per root for the gust, or the minimum-state's ``lag{a}``).
    """
    names = list(model.coordinate_names)
    return names + [f'{q}_dot' for q in names] + model.aero.lag_state_names(names)


def input_names(model):
    """Names of the inputs: external forces, then gust velocity and its two derivatives."""
    names = [i.name for i in model.inputs]
    if model.aero.has_gust:
        from .gust_stations import gust_input_names
        names += gust_input_names(model.aero.n_gust_columns)
    return names


def parameter_rows(model):
    """Rows ``Cv`` (n_params x n_states) giving the nonlinear parameters from the state."""
    ns = len(state_names(model))
    n = model.n
    Cv = np.zeros((len(model.nonlinear_parameters), ns))
    for i, p in enumerate(model.nonlinear_parameters):
        Cv[i, :n] = p.coefficients
        Cv[i, n:2 * n] = p.rate_coefficients
    return Cv


def _aero_terms(model, speed, form=None):
    """The polynomial terms of Q_hh as forces: ``(q A0, q (b/U) A1, q (b/U)^2 A2, q)``
    (zeros and None without aerodynamics). ``form``: ``model.aero.rational_form()`` if the
    caller has it.
    """
    n = model.n
    aero = model.aero
    if aero.rfa is None:
        zero = np.zeros((n, n))
        return zero, zero, zero, None
    q = 0.5 * model.density * speed ** 2
    b = aero.reference_length
    A = (aero.rational_form() if form is None else form)[0]
    return q * A[0], q * (b / speed) * A[1], q * (b / speed) ** 2 * A[2], q


class _SpeedTerms:
    """What every region's state space at one airspeed shares (:func:`_speed_terms`)."""

    __slots__ = ('Qs', 'Qd', 'Qm', 'q', 'G', 'roots', 'Dlag', 'E_h', 'E_g', 'qD', 'Cv',
                 'states', 'inputs', 'outputs')


def _speed_terms(model, speed):
    """The terms of :func:`aeroelastic_system` that do not depend on the region, computed
    once for all the regions of an airspeed (the rational form, the aerodynamic forces, the
    names and the parameter rows), with the same arithmetic.
    """
    n = model.n
    aero = model.aero
    t = _SpeedTerms()
    if aero.rfa is not None:
        form = aero.rational_form()
        t.Qs, t.Qd, t.Qm, t.q = _aero_terms(model, speed, form)
        _, t.G, t.roots, t.Dlag, t.E_h, t.E_g = form
        t.qD = t.q * t.Dlag if t.roots.size else None
    else:
        t.Qs, t.Qd, t.Qm, t.q = _aero_terms(model, speed)
        t.G, t.roots, t.Dlag, t.E_h, t.E_g = None, np.zeros(0), np.zeros((n, 0)), \
            np.zeros((0, n)), None
        t.qD = None
    t.Cv = parameter_rows(model)
    t.states, t.inputs = state_names(model), input_names(model)
    t.outputs = [o.name for o in model.outputs]
    return t


def aeroelastic_system(model, speed, region):
    """Assemble the continuous state-space of one sub-linear system.

    Parameters
    ----------
    model : Model
    speed : float
        Airspeed U [m/s], > 0.
    region : int or str
        Region index or name.

    Returns
    -------
    ContinuousSystem
    """
    if not speed > 0:
        raise ValueError(f'airspeed must be > 0 m/s, got {speed}')
    ridx = model.region_names.index(region) if isinstance(region, str) else int(region)
    return _region_system(model, speed, ridx, _speed_terms(model, speed))


def aeroelastic_systems(model, speed):
    """:func:`aeroelastic_system` of every region at ``speed`` [m/s], in region order: the
    same systems, the terms the regions share computed once (their ``Cv`` and name lists are
    one object, shared).
    """
    if not speed > 0:
        raise ValueError(f'airspeed must be > 0 m/s, got {speed}')
    terms = _speed_terms(model, speed)
    return [_region_system(model, speed, r, terms) for r in range(len(model.regions))]


def _region_system(model, speed, ridx, terms):
    """:func:`aeroelastic_system` of region ``ridx`` from the airspeed's shared ``terms``."""
    reg = model.regions[ridx]
    n = model.n
    aero = model.aero
    gust = aero.has_gust
    b = aero.reference_length
    Qs, Qd, Qm, q = terms.Qs, terms.Qd, terms.Qm, terms.q
    G, roots, E_h, E_g = terms.G, terms.roots, terms.E_h, terms.E_g
    na = roots.size
    Mbar = reg.M - Qm
    Bbar = reg.B - Qd
    Kbar = reg.K - Qs
    Minv = np.linalg.inv(Mbar)
    ns = 2 * n + na
    nf = len(model.inputs)
    ng = aero.n_gust_columns                    # one per station, or the fitted column
    nu = nf + 3 * ng
    A = np.zeros((ns, ns))
    Bm = np.zeros((ns, nu))
    c = np.zeros(ns)
    A[:n, n:2 * n] = np.eye(n)
    # accelerations: Minv (-Kbar xi - Bbar xi' + q D x_a + gust + forces + offset)
    acc = np.zeros((n, ns))
    acc[:, :n] = -Minv @ Kbar
    acc[:, n:2 * n] = -Minv @ Bbar
    if na:
        acc[:, 2 * n:] = Minv @ terms.qD
    acc_u = np.zeros((n, nu))
    for i, inp in enumerate(model.inputs):
        acc_u[:, i] = Minv @ inp.force
    if gust:
        gq = q / speed                          # force per unit w_g (m/s)
        for j in range(ng):                     # station j's w_g, w_g', w_g'' (its delay's)
            col = nf + 3 * j
            acc_u[:, col] = Minv @ (gq * G[0][:, j])
            acc_u[:, col + 1] = Minv @ (gq * (b / speed) * G[1][:, j])
            acc_u[:, col + 2] = Minv @ (gq * (b / speed) ** 2 * G[2][:, j])
    A[n:2 * n] = acc
    Bm[n:2 * n] = acc_u
    acc_c = Minv @ reg.offset_force
    c[n:2 * n] = acc_c
    # lag states: x_a' = -(U/b) gamma x_a + E_h xi' + E_g w_g' / U
    lags = slice(2 * n, ns)
    A[lags, n:2 * n] = E_h
    A[lags, lags] = np.diag(-roots * speed / b)
    if gust:
        Bm[lags, nf + 1:nf + 3 * ng:3] = E_g / speed
    C, D, y0 = _outputs(model, reg, acc, acc_u, acc_c, ns, nu)
    return ContinuousSystem(A, Bm, c, C, D, y0, terms.Cv, terms.states, terms.inputs,
                            terms.outputs, float(speed), reg.name)


def _outputs(model, reg, acc, acc_u, acc_c, ns, nu):
    n = model.n
    no = len(model.outputs)
    C = np.zeros((no, ns))
    D = np.zeros((no, nu))
    y0 = np.zeros(no)
    for i, o in enumerate(model.outputs):
        w = o.coefficients
        if o.kind == 'displacement':
            C[i, :n] = w
        elif o.kind == 'velocity':
            C[i, n:2 * n] = w
        elif o.kind == 'acceleration':
            C[i] = w @ acc
            D[i] = w @ acc_u
            y0[i] = w @ acc_c
        else:  # load: elastic restoring force of the region, by modal superposition
            C[i, :n] = w @ reg.K
            y0[i] = -w @ reg.offset_force
    return C, D, y0


def static_trim(model, speed, force=None, region=None):
    """Static aeroelastic solution ``(K_r - q A0) xi = F + f0_r`` consistent with its region.

    Parameters
    ----------
    model : Model
    speed : float
    force : array_like (n,), optional
        Static generalized load (e.g. gravity, trim); zero by default.
    region : int, optional
        Force a region instead of searching for the consistent one.

    Returns
    -------
    xi : ndarray (n,)
    region : int

    Raises
    ------
    ValueError
        If no region's solution lies inside that region (e.g. beyond divergence).
    """
    force = np.zeros(model.n) if force is None else np.asarray(force, float)
    Qs = _aero_terms(model, speed)[0]
    Cv = parameter_rows(model)[:, :model.n]
    candidates = range(len(model.regions)) if region is None else [region]
    from .regions import locate_region
    for r in candidates:
        reg = model.regions[r]
        xi = np.linalg.solve(reg.K - Qs, force + reg.offset_force)
        if region is not None or locate_region(model, Cv @ xi) == r:
            return xi, r
    raise ValueError(f'no static aeroelastic solution at {speed} m/s lies in its own region')


def force_column(model, speed, region, force):
    """State-derivative column ``[0, M_bar^-1 F, 0]`` of a constant generalized load F."""
    reg = model.regions[region]
    Qm = _aero_terms(model, speed)[2]
    col = np.zeros(len(state_names(model)))
    col[model.n:2 * model.n] = np.linalg.solve(reg.M - Qm, np.asarray(force, float))
    return col
