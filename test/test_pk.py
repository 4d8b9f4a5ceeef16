"""The p-k method on the tabulated forces (no rational fit), beside the state-space flutter."""
import numpy as np
import pytest

from aeroservo_sim.aero.theodorsen import AirfoilGeometry, airfoil_gaf
from aeroservo_sim.analysis.flutter import flutter_analysis
from aeroservo_sim.analysis.pk import pk_flutter, table_interpolator
from aeroservo_sim.model.schema import load_model
from aeroservo_sim.testing import SOURCE_ROOT

SBW = f'{SOURCE_ROOT}/config/models/sbw/sbw.yaml'


def _exact_theodorsen(model):
    """Theodorsen's forces of the Conner section at any k, in the model's coordinates."""
    a = model.raw['aerodynamics']
    geom = AirfoilGeometry(model.aero.reference_length, float(a['elastic_axis']),
                           float(a['hinge']))
    return lambda k: airfoil_gaf([k], geom)[0][0]


@pytest.fixture(scope='module')
def sbw():
    return load_model(SBW)


def test_conner_pk_on_exact_theodorsen_is_the_state_space_flutter(conner):
    # Theodorsen's C(k) itself (no table, no fit) against the project's Roger fit in the state
    # space: 23.83 m/s, 6.15 Hz (README, Validation). The fit's misfit is below 1 % per term.
    speeds = np.arange(2.0, 40.0, 0.5)
    exact = pk_flutter(conner, 'flap_below', speeds, gaf=_exact_theodorsen(conner))
    fit = flutter_analysis(conner, speeds, regions=[0])[0]
    assert exact.flutter_speed == pytest.approx(23.83, rel=5e-3)
    assert exact.flutter_frequency == pytest.approx(6.15, rel=5e-3)
    assert exact.flutter_speed == pytest.approx(fit.flutter_speed, rel=5e-3)
    assert exact.flutter_frequency == pytest.approx(fit.flutter_frequency, rel=5e-3)
    assert exact.converged.all()


def test_the_pk_flutter_point_solves_the_flutter_determinant(conner):
    # At zero damping the p-k root is exact: det(K - w^2 M + i w B - q Q(ik)) = 0 with
    # k = w b / U (the K-method condition), to the scan's linear interpolation.
    gaf = _exact_theodorsen(conner)
    res = pk_flutter(conner, 'flap_below', np.arange(20.0, 28.0, 0.05), gaf=gaf)
    U, w = res.flutter_speed, 2 * np.pi * res.flutter_frequency
    reg, b = conner.regions[0], conner.aero.reference_length
    q = 0.5 * conner.density * U ** 2
    D = reg.K - w ** 2 * reg.M + 1j * w * reg.B - q * gaf(w * b / U)
    s = np.linalg.svd(D, compute_uv=False)
    assert s[-1] / s[0] < 1e-7          # 3e-9 measured
    # and a frequency 1 % off flutter does not (2e-4 measured)
    D = reg.K - (1.01 * w) ** 2 * reg.M + 1.01j * w * reg.B - q * gaf(1.01 * w * b / U)
    s = np.linalg.svd(D, compute_uv=False)
    assert s[-1] / s[0] > 1e-5


def test_modes_are_followed_without_swapping_branches(conner):
    # Conner's pitch and plunge frequencies coalesce towards flutter: each branch changes
    # smoothly from one speed to the next (no jump of the order of the modes' separation).
    res = pk_flutter(conner, 'flap_below', np.arange(1.0, 30.0, 0.25))
    jumps = np.abs(np.diff(res.frequency, axis=0)).max(axis=0)
    assert jumps.max() < 0.1, jumps
    # the branches start at the structural modes
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(conner.regions[0].M,
                                                   conner.regions[0].K)).real)
    assert res.frequency[0] == pytest.approx(np.sqrt(w2) / (2 * np.pi), rel=0.05)


def test_interpolations_reproduce_the_table_at_its_points(sbw):
    k, Q = sbw.aero.table_k, sbw.aero.table_Q
    for how in ('linear', 'cubic'):
        f = table_interpolator(k, Q, how)
        for i in (1, 2, 5, len(k) - 1):
            assert np.allclose(f(k[i]), Q[i], rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match='interpolation'):
        table_interpolator(k, Q, 'spline')


@pytest.mark.parametrize('region, speed, frequency', [
    # p-k on the deck's own table, interpolated linearly in k (no fit). The state-space
    # model with the importer's Roger fit gives 254.1 / 3.94, 175.7 / 3.73 and 105.2 / 0.53:
    # the wing-buckled point is the fit's, not the aerodynamics' (issue 22: 229 m/s, 2.67 Hz
    # after import with a dense MKAEROZ list; p-k on that table about 234 m/s).
    ('nominal', 254.9, 3.93),
    ('strut_buckled', 170.9, 3.73),
    ('wing_buckled', 234.3, 2.69),
])
def test_sbw_pk_on_the_table(sbw, region, speed, frequency):
    res = pk_flutter(sbw, region, np.arange(50.0, 300.0, 5.0))
    assert res.flutter_speed == pytest.approx(speed, rel=0.01)
    assert res.flutter_frequency == pytest.approx(frequency, rel=0.01)
    cubic = pk_flutter(sbw, region, np.arange(50.0, 300.0, 5.0), interpolation='cubic')
    assert cubic.flutter_speed == pytest.approx(res.flutter_speed, rel=0.01)


def test_a_fit_that_misses_the_gap_is_flagged_by_pk(sbw):
    # What `flutter` flags: the importer's fit before issue 22 (8 geometric lags from 0.05 to
    # 2.5, the deck's k list only) put the wing-buckled flutter at 105 m/s, 0.53 Hz; the p-k
    # on the same table says 234 m/s. Refit the shipped table the old way and compare.
    import dataclasses
    from aeroservo_sim.aero.rfa import roger_fit
    deck = np.isin(sbw.aero.table_k, [0, 0.02, 0.5, 1, 1.5, 2, 2.5, 3, 3.5, 4, 4.5, 5])
    k, Q = sbw.aero.table_k[deck], sbw.aero.table_Q[deck]
    old = roger_fit(k, Q, np.geomspace(0.05, 2.5, 8))
    model = dataclasses.replace(sbw, aero=dataclasses.replace(sbw.aero, rfa=old, rfa_gust=None,
                                                              table_k=k, table_Q=Q))
    speeds = np.arange(50.0, 300.0, 5.0)
    fit = flutter_analysis(model, speeds, regions=[2])[0]
    pk = pk_flutter(model, 'wing_buckled', speeds)
    assert fit.oscillatory_speed == pytest.approx(105.2, rel=0.03)
    assert pk.flutter_speed == pytest.approx(234.3, rel=0.01)
    # the shipped fit agrees with its p-k within 1 %
    fit = flutter_analysis(sbw, speeds, regions=[2])[0]
    pk = pk_flutter(sbw, 'wing_buckled', speeds)
    assert fit.oscillatory_speed == pytest.approx(pk.flutter_speed, rel=0.01)


def test_bad_input_is_named(conner):
    with pytest.raises(ValueError, match='increasing'):
        pk_flutter(conner, 0, [10.0, 5.0])
    import dataclasses
    bare = dataclasses.replace(conner, aero=dataclasses.replace(conner.aero, table_k=None,
                                                                 table_Q=None))
    with pytest.raises(ValueError, match='tabulated forces'):
        pk_flutter(bare, 0, [5.0, 10.0])


def test_flutter_cli_prints_pk_beside_the_fit_and_flags_a_bad_fit(tmp_path, capsys):
    import json
    import yaml
    from aeroservo_sim.cli import main
    from aeroservo_sim.testing import CONNER
    assert main(['flutter', '--model', CONNER, '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    for r in out['regions']:
        assert r['pk']['agrees'], r          # the 4-lag fit of Theodorsen's forces: < 0.3 %
        assert abs(r['pk']['speed_difference']) < 0.005
    assert out['warnings'] == []
    # one lag root: the fit's flutter is 13 % low (20.8 against 23.8 m/s) and is flagged
    with open(CONNER) as f:
        raw = yaml.safe_load(f)
    raw['aerodynamics']['rfa']['lag_roots'] = [2.5]
    bad = tmp_path / 'badfit.yaml'
    bad.write_text(yaml.safe_dump(raw))
    assert main(['flutter', '--model', str(bad)]) == 0
    text = capsys.readouterr().out
    assert 'flap_below: the fit\'s flutter 20.8 m/s' in text and 'p-k' in text
    assert main(['flutter', '--model', str(bad), '--no-pk', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert 'pk' not in out['regions'][0] and out['warnings'] == []
