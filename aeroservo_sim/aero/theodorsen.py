"""Theodorsen's unsteady aerodynamics of a 2-D airfoil with a trailing-edge flap.

Generalized coordinates follow Theodorsen: plunge ``h`` positive down [m], pitch ``alpha``
positive nose up [rad], flap ``beta`` relative to the airfoil, trailing edge down [rad].
Forces are per unit span: lift-direction force ``P`` positive down (like ``h``), moments about
the elastic axis and the hinge positive like ``alpha`` and ``beta``.

In the frequency domain, with reduced frequency ``k = omega b / U`` and ``p = i k``, the forces
are ``F = q_inf Q(p) xi`` with ``q_inf = rho U^2 / 2``; ``Q`` depends on ``k`` only.

The gust column comes in two models (``gust_model``): ``uniform``, the gust over the whole
chord at once as an equivalent plunge velocity (no penetration), and ``sears``, a sinusoidal
gust convected over the chord, Sears' function referenced to the leading edge, whose indicial
counterpart is Kussner's function.

References
----------
T. Theodorsen, "General Theory of Aerodynamic Instability and the Mechanism of Flutter",
NACA Report 496, 1935.
W. R. Sears, "Some Aspects of Non-Stationary Airfoil Theory and Its Practical Application",
J. Aeronautical Sciences 8(3), 1941.
R. L. Bisplinghoff, H. Ashley and R. L. Halfman, *Aeroelasticity*, Addison-Wesley, 1955,
sec. 5-7 (Sears' function, Kussner's function).
"""
import numpy as np

# scipy.special is imported where it is used: a process that imports this module (with the
# model schema's table builders) and evaluates no function of it does not pay for it

__all__ = ['theodorsen_function', 'sears_function', 'theodorsen_constants', 'airfoil_gaf',
           'AirfoilGeometry', 'GUST_MODELS']

#: The gust columns :func:`airfoil_gaf` can give (``aerodynamics.gust_model``).
GUST_MODELS = ('uniform', 'sears')


def theodorsen_function(k):
    """Theodorsen's lift deficiency function C(k) = F + iG, exact (Hankel functions).

    Parameters
    ----------
    k : float or array_like
        Reduced frequency ``omega b / U`` (k >= 0).

    Returns
    -------
    complex or ndarray of complex
        ``H1(k) / (H1(k) + i H0(k))`` with Hankel functions of the second kind; C(0) = 1.
    """
    k = np.asarray(k, dtype=float)
    if np.any(k < 0):
        raise ValueError('reduced frequency k must be >= 0')
    from scipy.special import hankel2
    out = np.ones(k.shape, dtype=complex)
    pos = k > 0
    h1 = hankel2(1, k[pos])
    h0 = hankel2(0, k[pos])
    out[pos] = h1 / (h1 + 1j * h0)
    return out if out.ndim else complex(out)


def sears_function(k, reference='leading_edge'):
    """Sears' function: the lift of a thin airfoil in a convected sinusoidal gust.

    The gust ``w_g = w0 exp(i omega (t - x_ref / U))`` [upward], with ``x_ref`` the distance
    travelled aft of the reference point, gives the lift (upward, per unit span)
    ``L = 2 pi rho U b w0 S(k) exp(i omega t)``, acting at the quarter chord for every k.

    Parameters
    ----------
    k : float or array_like
        Reduced frequency ``omega b / U`` (k >= 0).
    reference : {'leading_edge', 'mid_chord'}
        Where the gust phase is taken: at the leading edge (where a gust front arrives at
        ``s = 0``: the frequency-domain counterpart of Kussner's indicial function) or at
        mid-chord (Sears' own). They differ by the travel over a semichord:
        ``S_le(k) = S_mid(k) exp(-i k)``.

    Returns
    -------
    complex or ndarray of complex
        ``S_mid(k) = C(k) (J0(k) - i J1(k)) + i J1(k)``; S(0) = 1.

    References
    ----------
    W. R. Sears, J. Aeronautical Sciences 8(3), 1941; Bisplinghoff, Ashley and Halfman (1955),
    sec. 5-7.
    """
    if reference not in ('leading_edge', 'mid_chord'):
        raise ValueError(f"reference must be 'leading_edge' or 'mid_chord', got {reference!r}")
    from scipy.special import j0, j1
    k = np.asarray(k, dtype=float)
    C = np.asarray(theodorsen_function(k))
    S = C * (j0(k) - 1j * j1(k)) + 1j * j1(k)
    if reference == 'leading_edge':
        S = S * np.exp(-1j * k)
    return S if S.ndim else complex(S)


def theodorsen_constants(c):
    """Theodorsen's geometric constants T1 ... T13 for a hinge at ``c`` semichords (T9 needs a).

    Parameters
    ----------
    c : float
        Hinge position in semichords aft of mid-chord (-1 < c < 1).

    Returns
    -------
    dict
        Keys 'T1', 'T3', 'T4', 'T5', 'T7', 'T8', 'T10', 'T11', 'T12'.
    """
    s = np.sqrt(1.0 - c * c)
    phi = np.arccos(c)
    return {
        'T1': -s * (2 + c * c) / 3 + c * phi,
        'T3': (-(1 / 8 + c * c) * phi ** 2 + c * s * phi * (7 + 2 * c * c) / 4
               - (1 - c * c) * (5 * c * c + 4) / 8),
        'T4': -phi + c * s,
        'T5': -(1 - c * c) - phi ** 2 + 2 * c * s * phi,
        'T7': -(1 / 8 + c * c) * phi + c * s * (7 + 2 * c * c) / 8,
        'T8': -s * (2 * c * c + 1) / 3 + c * phi,
        'T10': s + phi,
        'T11': phi * (1 - 2 * c) + s * (2 - c),
        'T12': s * (2 + c) - phi * (2 * c + 1),
    }


class AirfoilGeometry:
    """Semichord ``b`` [m], elastic axis ``a`` and hinge ``c`` [semichords from mid-chord]."""

    def __init__(self, b, a, c=None):
        if not b > 0:
            raise ValueError('semichord b must be > 0')
        if not -1 < a < 1:
            raise ValueError('elastic axis a must be within (-1, 1) semichords')
        if c is not None and not (-1 < c < 1):
            raise ValueError('hinge c must be within (-1, 1) semichords')
        self.b, self.a, self.c = float(b), float(a), (None if c is None else float(c))

    def matrices(self):
        """Non-circulatory and circulatory coefficient matrices for (h, alpha, beta).

        Returns
        -------
        Mnc, Bnc, Knc : ndarray (3, 3)
            ``F_nc = -rho b^2 (Mnc xi'' + U Bnc xi' + U^2 Knc xi)``.
        s_circ : ndarray (3,)
            ``F_c = rho U^2 C(k) s_circ (r1 . xi' b/U + r0 . xi b)``, i.e. the circulatory
            force per unit of ``Q U / b``.
        r1, r0 : ndarray (3,)
            ``Q = r1 . xi' + U r0 . xi`` (the 3/4-chord downwash).
        """
        b, a = self.b, self.a
        c = 0.5 if self.c is None else self.c
        t = theodorsen_constants(c)
        T1, T3, T4, T5 = t['T1'], t['T3'], t['T4'], t['T5']
        T7, T8, T10, T11, T12 = t['T7'], t['T8'], t['T10'], t['T11'], t['T12']
        T9 = (np.sqrt(1 - c * c) ** 3 / 3 + a * T4) / 2
        T13 = (-T7 - (c - a) * T1) / 2
        pi = np.pi
        Mnc = np.array([
            [pi, -pi * b * a, -T1 * b],
            [-pi * a * b, pi * b * b * (1 / 8 + a * a), -(T7 + (c - a) * T1) * b * b],
            [-T1 * b, 2 * T13 * b * b, -(T3 / pi) * b * b]])
        Bnc = np.array([
            [0.0, pi, -T4],
            [0.0, pi * (0.5 - a) * b, (T1 - T8 - (c - a) * T4 + T11 / 2) * b],
            [0.0, (-2 * T9 - T1 + T4 * (a - 0.5)) * b, -(T4 * T11 / (2 * pi)) * b]])
        Knc = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, T4 + T10], [0.0, 0.0, (T5 - T4 * T10) / pi]])
        s_circ = np.array([-2 * pi, 2 * pi * b * (a + 0.5), -b * T12])
        r1 = np.array([1.0, b * (0.5 - a), b * T11 / (2 * pi)])
        r0 = np.array([0.0, 1.0, T10 / pi])
        return Mnc, Bnc, Knc, s_circ, r1, r0


def airfoil_gaf(k, geometry, dofs=('h', 'alpha', 'beta'), gust_model='uniform'):
    """Generalized aerodynamic forces Q(ik) of the airfoil, and the gust column.

    Parameters
    ----------
    k : array_like
        Reduced frequencies ``omega b / U``.
    geometry : AirfoilGeometry
    dofs : sequence of {'h', 'alpha', 'beta'}
        Which Theodorsen coordinates the model has, in the model's order.
    gust_model : {'uniform', 'sears'}
        ``uniform``: the gust over the whole chord at once, treated as an equivalent plunge
        velocity (no gust penetration: Sears' effect is neglected). ``sears``: the gust
        convected over the chord, its phase at the leading edge (:func:`sears_function`):
        the lift ``-4 pi b S_le(k)`` per unit ``w_g / U`` acting at the quarter chord, so that
        a sharp-edged gust whose front reaches the leading edge at ``s = 0`` gives Kussner's
        lift. Plunge and pitch only: the flap hinge moment of a penetrating gust needs the
        chordwise pressure, which is not modelled (a flap in ``dofs`` is refused).

    Returns
    -------
    Q : ndarray (len(k), n, n) complex
        ``F = q_inf Q xi`` for the chosen coordinates.
    Qg : ndarray (len(k), n, 1) complex
        Force per unit gust angle ``w_g / U`` (upward gust) on the chosen coordinates.

    Raises
    ------
    ValueError
        An unknown ``gust_model``, or ``sears`` with the flap among ``dofs``.
    """
    if gust_model not in GUST_MODELS:
        raise ValueError(f'gust_model must be one of {GUST_MODELS}, got {gust_model!r}')
    if gust_model == 'sears' and 'beta' in dofs:
        raise ValueError("gust_model 'sears' gives plunge and pitch forces only: the flap "
                         "hinge moment of a penetrating gust is not modelled")
    k = np.atleast_1d(np.asarray(k, dtype=float))
    order = {'h': 0, 'alpha': 1, 'beta': 2}
    idx = [order[d] for d in dofs]
    Mnc, Bnc, Knc, s_circ, r1, r0 = geometry.matrices()
    b = geometry.b
    p = 1j * k[:, None, None]
    C = theodorsen_function(k)[:, None, None]
    full = 2.0 * (-(Mnc * p ** 2 + b * Bnc * p + b * b * Knc)
                  + C * s_circ[None, :, None] * (r1[None, None, :] * p + b * r0[None, None, :]))
    if gust_model == 'sears':
        # the whole lift of the penetrating gust at the quarter chord: s_circ's h and alpha
        # rows are exactly the lift -2 pi and its moment about the elastic axis
        gust = 2.0 * b * sears_function(k)[:, None, None] * s_circ[None, :, None]
    else:
        gust = 2.0 * b * (-Mnc[None, :, 0:1] * p + C * s_circ[None, :, None])
    return full[:, idx][:, :, idx], gust[:, idx, :]
