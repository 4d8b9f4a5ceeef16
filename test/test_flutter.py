"""Linear flutter of the sub-linear systems against published values."""
import numpy as np
import pytest

from aeroservo_sim.analysis.flutter import flutter_analysis, flutter_point, parameter_sweep
from aeroservo_sim.model.schema import model_from_dict


def test_conner_nominal_flutter_speed(conner):
    # Chen & Sulaeman (2003), sec. V: U_F = 23.9 m/s without freeplay (Conner et al. 1997).
    results = {r.region: r for r in flutter_analysis(conner)}
    nominal = results['flap_above']
    assert nominal.kind == 'flutter'
    assert nominal.flutter_speed == pytest.approx(23.9, rel=0.03)
    # the two outer regions differ only by the offset moment: same eigenvalues
    assert results['flap_below'].flutter_speed == pytest.approx(nominal.flutter_speed,
                                                                rel=1e-9)
    # with no hinge stiffness (inside the freeplay band) the section flutters far lower
    assert results['freeplay'].flutter_speed < 0.5 * nominal.flutter_speed


def test_conner_abrupt_frequency_change_with_flap_stiffness(conner):
    # Chen & Sulaeman (2003), Fig. 6: the flutter frequency changes abruptly from high to low
    # as K_beta rises through about 1.2 N m/rad (Tang et al. find it slightly higher).
    values = np.arange(1.0, 1.61, 0.05)
    points = parameter_sweep(conner, 'K_beta', values)
    f = np.array([p['flutter_frequency'] for p in points])
    jumps = np.diff(f)
    i = int(np.argmin(jumps))
    assert jumps[i] < -3.0                       # a drop of more than 3 Hz between neighbours
    assert 1.15 <= values[i] and values[i + 1] <= 1.40
    assert f[0] > 10.0 and f[-1] < 7.0           # high branch ~11 Hz, low branch ~6 Hz
    # away from the jump the frequency varies smoothly (< 0.3 Hz per 0.05 N m/rad)
    assert np.all(np.abs(np.delete(jumps, i)) < 0.3)


def test_hodges_pierce_pitch_plunge_flutter():
    # Hodges & Pierce, Introduction to Structural Dynamics and Aeroelasticity (2002), ch. 5:
    # a = -1/5, x_theta = 0.1, mu = 20, r^2 = 6/25, sigma = 2/5 flutters at
    # U / (b omega_theta) ~ 2.17 with Theodorsen aerodynamics.
    mu, r2, sigma, x_theta, a = 20.0, 6 / 25, 0.4, 0.1, -0.2
    b, rho, w_theta = 0.5, 1.2, 30.0
    m = mu * np.pi * rho * b * b
    raw = {
        'coordinates': [{'name': 'h'}, {'name': 'alpha'}],
        'structure': {'M': [[m, m * x_theta * b], [m * x_theta * b, m * r2 * b * b]],
                      'K': [[m * (sigma * w_theta) ** 2, 0], [0, m * r2 * b * b * w_theta ** 2]]},
        'aerodynamics': {'type': 'theodorsen', 'semichord': b, 'elastic_axis': a,
                         'dofs': {'plunge': 'h', 'pitch': 'alpha'},
                         'rfa': {'k_max': 2.0, 'lag_roots': [0.05, 0.2, 0.6, 1.2]}},
        'flight': {'density': rho}}
    model = model_from_dict(raw)
    u, f, kind = flutter_point(model, 0, np.linspace(5, 60, 221))
    assert kind == 'flutter'
    assert u / (b * w_theta) == pytest.approx(2.17, rel=0.02)


def test_flutter_speed_is_a_sign_change_of_damping(conner):
    # property: just below the flutter speed every eigenvalue is stable, just above one is not
    u, _, _ = flutter_point(conner, conner.nominal_region, np.arange(1, 40, 0.5))
    from aeroservo_sim.analysis.flutter import eigenvalues
    assert np.max(eigenvalues(conner, u * 0.999, conner.nominal_region).real) < 0
    assert np.max(eigenvalues(conner, u * 1.001, conner.nominal_region).real) > 0
