"""Wagner and Kussner: the indicial aerodynamics of the project's rational fits in the time
domain, against references that owe nothing to the fits.

The references are the exact indicial functions of thin-airfoil theory, computed here from
their transforms (no table is fitted):

* Wagner's function phi(s), the lift after a step in downwash over the whole chord (a step in
  angle of attack, realised as a step in plunge velocity ``h' = U alpha0``), is the indicial
  response of Theodorsen's C(p) = K1(p) / (K0(p) + K1(p));
* Kussner's function psi(s), the lift of a sharp-edged gust whose front reaches the leading
  edge at s = 0, is that of Sears' function referenced to the leading edge,
  S_le(p) = exp(-p) / (p (K0(p) + K1(p))).

Each is evaluated by the Bromwich integral folded onto the branch cut of K0, K1 along the
negative real axis, ``f(s) = 1 + (1/pi) int_0^inf exp(-x s) Im[H(x e^{i pi})] / x dx``, and
cross-checked by the Fourier sine integral ``f(s) = (2/pi) int_0^inf Re H(ik) sin(ks) / k dk``
(two representations, agreeing to 1e-9). s = U t / b is the distance travelled in semichords.

The classical closed forms and their own error against these exact functions (measured here,
s <= 100): R. T. Jones' phi(s) = 1 - 0.165 e^{-0.0455 s} - 0.335 e^{-0.3 s}, within 0.0096
(about 1 %; 0.0083 on s <= 60; it decays exponentially where the exact function goes as
1 - 1/s); Sears & Sparks' psi(s) = 1 - 0.5 e^{-0.13 s} - 0.5 e^{-s}, within 0.095 at s < 1
(largest at s = 0.2: the exact psi rises like sqrt(s)) and 0.040 beyond (4 %, at s = 1).

The free plunging airfoil entering a sharp-edged gust (Bisplinghoff, Ashley & Halfman 1955,
sec. 10-3) is the Volterra equation, with a = z'' / (w0 / U) (z up, per semichord) and the mass
ratio mu = m / (pi rho b^2),

    (mu + 1) a(s) + 2 int_0^s phi(s - sigma) a(sigma) d sigma = 2 psi(s),

solved by the trapezoidal rule; the load factor relative to the quasi-steady gust load
2 pi rho U b w0 is ``mu a / 2`` (Kussner's gust alleviation factor at its peak).

References
----------
H. Wagner, "Ueber die Entstehung des dynamischen Auftriebes von Tragfluegeln", ZAMM 5, 1925.
H. G. Kussner, "Schwingungen von Flugzeugfluegeln", Luftfahrtforschung 4, 1929.
W. R. Sears, J. Aeronautical Sciences 8(3), 1941; W. R. Sears and B. O. Sparks, "On the
reaction of an elastic wing to vertical gusts", J. Aeronautical Sciences 9(2), 1941.
R. T. Jones, "The unsteady lift of a wing of finite aspect ratio", NACA Report 681, 1940.
R. L. Bisplinghoff, H. Ashley and R. L. Halfman, *Aeroelasticity*, 1955, sec. 5-7 and 10-3.
"""
import numpy as np
import pytest
from scipy import signal
from scipy.integrate import quad
from scipy.interpolate import CubicSpline
from scipy.special import ive, kve

from aeroservo_sim.aero.theodorsen import sears_function, theodorsen_function
from aeroservo_sim.engine.simulate import simulate
from aeroservo_sim.inputs.errors import ModelError
from aeroservo_sim.model.schema import model_from_dict


def _bessel_on_cut(x):
    """K0 + K1 and K1 at p = x e^{i pi}, both times e^{-x} (no overflow)."""
    k0, k1 = kve(0, x) * np.exp(-2 * x), kve(1, x) * np.exp(-2 * x)
    i0, i1 = ive(0, x), ive(1, x)
    K0 = k0 - 1j * np.pi * i0          # K0(x e^{i pi}) = K0(x) - i pi I0(x)
    K1 = -k1 - 1j * np.pi * i1         # K1(x e^{i pi}) = -K1(x) - i pi I1(x)
    return K0 + K1, K1


def _on_cut(which, x):
    total, K1 = _bessel_on_cut(x)
    if which == 'wagner':
        return K1 / total
    return 1.0 / (-x * total)          # exp(-p) / (p (K0 + K1)) with p = -x


def indicial(which, s):
    """Wagner's (``'wagner'``) or Kussner's (``'kussner'``) function at s > 0, exactly."""
    f = lambda x: np.imag(_on_cut(which, x)) / x * np.exp(-x * s)  # noqa: E731
    return 1.0 + quad(f, 0, np.inf, limit=200)[0] / np.pi


def indicial_fourier(which, s):
    """The same by the Fourier sine integral of Re H(ik) (the second representation)."""
    H = theodorsen_function if which == 'wagner' else sears_function
    g = lambda k: (np.real(H(k)) - np.exp(-k)) / k if k > 0 else 0.0  # noqa: E731
    low = quad(g, 0, 4, weight='sin', wvar=s, limit=400)[0]
    high = quad(g, 4, np.inf, weight='sin', wvar=s, limlst=400)[0]
    return 2 / np.pi * (low + high + np.arctan(s))     # int e^{-k} sin(ks)/k = arctan s


S_MAX = 100.0
_U = np.linspace(0.0, np.sqrt(S_MAX), 121)      # nodes in sqrt(s): psi rises like sqrt(s)
_SPLINES = {w: CubicSpline(_U, [indicial(w, u * u) if u > 0 else (0.5 if w == 'wagner' else 0.0)
                                for u in _U]) for w in ('wagner', 'kussner')}


def exact(which, s):
    """The exact function on 0 <= s <= 100 (a cubic spline in sqrt(s), within 1e-6)."""
    return _SPLINES[which](np.sqrt(np.asarray(s, float)))


def jones_wagner(s):
    return 1 - 0.165 * np.exp(-0.0455 * s) - 0.335 * np.exp(-0.3 * s)


def sears_sparks_kussner(s):
    return 1 - 0.5 * np.exp(-0.13 * s) - 0.5 * np.exp(-s)


def plunge_in_gust(mu, phi, psi, s_end, h=0.05):
    """Kussner's problem: ``(s, mu a / 2)`` of the free plunging airfoil in a sharp-edged gust
    (the Volterra equation of the module docstring, trapezoidal rule, step h).
    """
    s = np.arange(0.0, s_end + h / 2, h)
    P, Ps = phi(s), psi(s)
    a = np.zeros(s.size)
    a[0] = 2 * Ps[0] / (mu + 1)
    for i in range(1, s.size):
        conv = h * (0.5 * P[i] * a[0] + np.dot(P[i - 1:0:-1], a[1:i]))
        a[i] = (2 * Ps[i] - 2 * conv) / (mu + 1 + h * P[0])
    return s, mu * a / 2


# --- the references themselves ------------------------------------------------------------

@pytest.mark.parametrize('which', ['wagner', 'kussner'])
@pytest.mark.parametrize('s', [0.01, 0.5, 2.0, 10.0, 60.0])
def test_exact_functions_two_representations_agree(which, s):
    assert indicial(which, s) == pytest.approx(indicial_fourier(which, s), abs=1e-7)
    assert exact(which, s) == pytest.approx(indicial(which, s), abs=1e-6)


def test_exact_functions_limits():
    # phi(0+) = 1/2 (the circulation's half at once), psi(0+) = 0 (the gust has not entered);
    # both tend to 1 as 1 - 1/s (the k ln k of C(k) and S(k) at small k)
    assert indicial('wagner', 1e-6) == pytest.approx(0.5, abs=1e-5)
    assert indicial('kussner', 1e-6) == pytest.approx(0.0, abs=2e-3)
    for which in ('wagner', 'kussner'):
        assert 1 - indicial(which, 1000.0) == pytest.approx(1e-3, rel=0.05)
        assert np.all(np.diff(exact(which, np.linspace(0, S_MAX, 500))) > 0)


def test_closed_form_approximations_own_error():
    # the stated errors of the classical fits, measured (module docstring)
    s = np.linspace(0.0, S_MAX, 4001)
    assert np.abs(jones_wagner(s) - exact('wagner', s)).max() < 0.0100       # 0.0096
    early = s < 1
    err = np.abs(sears_sparks_kussner(s) - exact('kussner', s))
    assert err[early].max() < 0.10 and err[~early].max() < 0.042            # 0.095, 0.040


# --- Wagner: the project's Roger fit of Theodorsen's forces in the time domain -------------

def _lag_step_response(A, roots, D, E, column, s):
    """Q's row 0 ``(A0 xi + A1 xi' + D x)`` for ``xi' = 1`` from s = 0 on (a ramp in xi),
    with the lag states ``x' = E xi' - diag(roots) x`` integrated by ``scipy.signal.lsim``.
    """
    sys = signal.StateSpace(-np.diag(roots), E[:, [column]], D[[0]], [[0.0]])
    _, lag, _ = signal.lsim(sys, np.ones_like(s), s)
    return A[0][0, column] * s + A[1][0, column] + lag


def test_wagner_from_the_shipped_fit(conner):
    # The Conner model's 4-lag Roger fit of Theodorsen's forces (k = 0 ... 3, 61 points):
    # the plunge force after a step in plunge velocity is -4 pi q (h' b / U) phi(s) for s > 0.
    A, _, roots, D, E_h, _ = conner.aero.rational_form()
    b = conner.aero.reference_length
    s = np.linspace(0.0, 60.0, 2401)
    phi_fit = -_lag_step_response(A, roots, D, E_h, 0, s) / (4 * np.pi)
    err = np.abs(phi_fit - exact('wagner', s))
    # measured 0.0031 (at s = 60, where the fit's slowest lag, 0.05, has decayed and the exact
    # function still rises as 1 - 1/s); Jones' closed form is 0.0083 off on the same range
    assert np.abs(jones_wagner(s) - exact('wagner', s)).max() > 0.008
    assert err.max() < 0.005
    assert phi_fit[0] == pytest.approx(0.5, abs=1e-3)
    # the apparent mass is exact: A2 of Q_hh[h, h] is -2 pi (times b^2 / b^2)
    assert A[2][0, 0] == pytest.approx(-2 * np.pi, rel=2e-4)
    assert b == pytest.approx(0.127)


# --- Kussner: the Sears gust column and the free plunging airfoil --------------------------

RHO, B, SPEED = 1.225, 0.5, 50.0


def plunge_model(mu, gust_model='sears', gust_lag_roots=None):
    """One plunge coordinate, free (K = 0), m = mu pi rho b^2, Theodorsen with a gust column."""
    rfa = {'k_max': 3.0, 'n_k': 61}
    if gust_lag_roots is not None:
        rfa['gust_lag_roots'] = list(gust_lag_roots)
    return model_from_dict({
        'name': f'plunge_mu{mu}',
        'coordinates': [{'name': 'h', 'unit': 'm', 'description': 'plunge, positive down'}],
        'structure': {'M': [[mu * np.pi * RHO * B * B]], 'K': [[0.0]]},
        'aerodynamics': {'type': 'theodorsen', 'semichord': B, 'elastic_axis': 0.0,
                         'dofs': {'plunge': 'h'}, 'gust': True, 'gust_model': gust_model,
                         'rfa': rfa},
        'flight': {'density': RHO, 'speed': SPEED},
        'outputs': [{'name': 'h_ddot', 'unit': 'm/s^2', 'kind': 'acceleration',
                     'coefficients': {'h': 1}}]})


class SharpEdgedGust:
    """A gust front reaching the leading edge at t = 0: w rises to w0 over one time step
    (the ramp a zero-order hold of w and w' can carry; w' = w0 / dt on the first step).
    """

    kind = 'gust'

    def __init__(self, amplitude, dt):
        self.amplitude, self.dt = float(amplitude), float(dt)

    def sample(self, t):
        t = np.asarray(t, float)
        w = self.amplitude * np.clip(t / self.dt, 0.0, 1.0)
        wd = np.where((t >= 0) & (t < self.dt * (1 - 1e-9)), self.amplitude / self.dt, 0.0)
        return w, wd, np.zeros_like(t)


def _gust_step_response(model, s):
    """Kussner psi of the model's fitted gust column: its lift after a unit step in w_g / U."""
    _, G, roots, D, _, E_g = model.aero.rational_form()          # (the one gust column)
    lag = D[0] @ (E_g[:, 0][:, None] * np.exp(-np.outer(roots, s)))
    return -(G[0][0, 0] + lag) / (4 * np.pi * model.aero.reference_length)


def test_sears_gust_column_is_kussner():
    s = np.linspace(0.0, 60.0, 1201)
    sears = plunge_model(15)
    assert sears.aero.settings['gust_model'] == 'sears'
    psi_fit = _gust_step_response(sears, s)
    err = np.abs(psi_fit - exact('kussner', s))
    # the default 4 lags (0.05 ... 1.5) with A1 = A2 = 0: psi_fit(0) = 0.113 where the exact
    # psi rises from 0 like sqrt(s) (the fit's 1.8 % misfit over k <= 3 sits at high k);
    # from s = 2 on within 0.0172 (8 lags 0.02 ... 2: 0.091 and 0.0060)
    assert psi_fit[0] == pytest.approx(0.113, abs=0.005)
    assert err.max() < 0.12 and err[s >= 2].max() < 0.019
    # the gust column of the fit matches Sears' function at its tabulated points
    assert sears.aero.rfa_gust.element_error.max() < 0.02
    np.testing.assert_array_equal(sears.aero.rfa_gust.terms[1:], 0.0)
    # the uniform column (the default) is Wagner's indicial response instead: no penetration
    uniform = _gust_step_response(plunge_model(15, 'uniform'), s[1:])
    assert np.abs(uniform - exact('wagner', s[1:])).max() < 0.015          # 0.0129
    assert np.abs(uniform - exact('kussner', s[1:]))[s[1:] < 1].max() > 0.3


# Peak gust alleviation factors mu a / 2 of the exact Volterra solution (measured; h = 0.05
# against h = 0.1 they move by 1e-3), of the same equation with the closed-form phi and psi,
# and of the project's state-space simulation with the default and with 8 gust lags.
KUSSNER_PEAKS = {5: (0.3519, 0.3642), 15: (0.5158, 0.5216), 100: (0.7547, 0.7678)}


@pytest.mark.parametrize('mu', [5, 15, 100])
def test_kussner_reference_and_closed_forms(mu):
    s, K = plunge_in_gust(mu, lambda x: exact('wagner', x), lambda x: exact('kussner', x), 80)
    s2, K2 = plunge_in_gust(mu, lambda x: exact('wagner', x), lambda x: exact('kussner', x),
                            80, h=0.025)
    ref, closed = KUSSNER_PEAKS[mu]
    assert K.max() == pytest.approx(ref, abs=5e-4)
    assert K2.max() == pytest.approx(K.max(), abs=1e-3)          # converged in the step
    sj, Kj = plunge_in_gust(mu, jones_wagner, sears_sparks_kussner, 80)
    # the classical closed forms overstate the peak by 1 to 3.5 %
    assert Kj.max() == pytest.approx(closed, abs=5e-4)
    assert 0.01 < Kj.max() / K.max() - 1 < 0.04
    # the quasi-steady limit: the peak approaches 1 as mu grows, never exceeds it
    assert K.max() < mu / (mu + 1)


@pytest.mark.parametrize('mu, lags, peak_tol, history_tol', [
    # default gust lags (Q_hh's 0.05 ... 1.5): peaks measured within 1.1 % (mu 5), 0.3 %
    # (15), 1.0 % (100); the history's largest gap, 0.026 - 0.031, is at s = 0 where the
    # fit's psi(0) = 0.11 enters at once
    (5, None, 0.015, 0.035), (15, None, 0.015, 0.035), (100, None, 0.015, 0.035),
    # 8 gust lags 0.02 ... 2: peaks within 0.2 %, histories within 0.013
    (5, np.geomspace(0.02, 2.0, 8), 0.004, 0.015),
    (15, np.geomspace(0.02, 2.0, 8), 0.004, 0.015),
    (100, np.geomspace(0.02, 2.0, 8), 0.004, 0.015),
])
def test_kussner_state_space_simulation(mu, lags, peak_tol, history_tol):
    model = plunge_model(mu, gust_lag_roots=lags)
    dt = 0.025 * B / SPEED                                   # 0.025 semichords a step
    w0 = 1.0
    res = simulate(model, SPEED, 80 * B / SPEED, dt=dt, disturbances=[SharpEdgedGust(w0, dt)],
                   backend='numpy')
    assert res.status == 'ok'
    m = model.regions[0].M[0, 0]
    K_sim = m * (-res.y[:, res.outputs.index('h_ddot')]) / (2 * np.pi * RHO * SPEED * B * w0)
    s_sim = res.t * SPEED / B
    s, K_ref = plunge_in_gust(mu, lambda x: exact('wagner', x), lambda x: exact('kussner', x),
                              80)
    assert K_sim.max() == pytest.approx(K_ref.max(), rel=peak_tol)
    assert s_sim[K_sim.argmax()] == pytest.approx(s[K_ref.argmax()], rel=0.1)
    assert np.abs(np.interp(s, s_sim, K_sim) - K_ref).max() < history_tol


def test_gust_model_is_checked():
    with pytest.raises(ModelError, match=r"aerodynamics\.gust_model: must be one of"):
        plunge_model(5, 'penetrating')
    conner_like = {
        'coordinates': [{'name': 'h'}, {'name': 'beta'}],
        'structure': {'M': [[1.0, 0.0], [0.0, 1.0]], 'K': [[1.0, 0.0], [0.0, 1.0]]},
        'aerodynamics': {'type': 'theodorsen', 'semichord': 0.127, 'elastic_axis': -0.5,
                         'hinge': 0.5, 'dofs': {'plunge': 'h', 'flap': 'beta'}, 'gust': True,
                         'gust_model': 'sears'},
        'flight': {'density': 1.225, 'speed': 10.0}}
    with pytest.raises(ModelError, match=r"gust_model: 'sears' gives plunge and pitch"):
        model_from_dict(conner_like)
    with pytest.raises(ValueError, match='flap hinge moment'):
        from aeroservo_sim.aero.theodorsen import AirfoilGeometry, airfoil_gaf
        airfoil_gaf([0.1], AirfoilGeometry(0.127, -0.5, 0.5), gust_model='sears')


def test_sears_function_properties():
    k = np.linspace(0.0, 5.0, 51)
    S_le = sears_function(k)
    S_mid = sears_function(k, 'mid_chord')
    assert S_le[0] == 1.0
    np.testing.assert_allclose(S_le, S_mid * np.exp(-1j * k), rtol=1e-14)
    # |S| falls monotonically (the chord averages the gust out) and like 1/sqrt(2 pi k)
    assert np.all(np.diff(np.abs(S_mid)) < 0)
    assert abs(sears_function(200.0)) * np.sqrt(2 * np.pi * 200.0) == pytest.approx(1, abs=0.01)
