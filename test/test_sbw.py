"""The imported strut-braced wing (config/models/sbw) against the seed's Table 1.

Chen & Sulaeman, AIAA J. 41(9), 2003, Table 1 (M = 0.53, sea level, ZONA6 aerodynamics):
natural frequencies nominal 2.08 / 2.79 Hz, strut buckled 1.93 / 2.11 Hz, wing buckled
0.70 / 1.95 Hz; flutter with the strut-buckled modes nominal 251 m/s (3.92 Hz), strut buckled
170 m/s (3.75 Hz), wing buckled "very low". Here: 15 strut-buckled modes (the seed used 20),
doublet-lattice aerodynamics, 8-lag Roger fit; the strut's beam spline transfers bending only
(see the README on the strut-root torsional inertia of the buckled model).
"""
import os

import numpy as np
import pytest

from aeroservo_sim.model.database import RuntimeDatabase
from aeroservo_sim.analysis.flutter import flutter_point
from aeroservo_sim.model.schema import load_model
from aeroservo_sim.model.statespace import state_names

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SBW = os.path.join(ROOT, 'config', 'models', 'sbw', 'sbw.yaml')
SPEEDS = np.linspace(50.0, 350.0, 31)     # refined by Brent's method at the crossing


@pytest.fixture(scope='module')
def sbw():
    return load_model(SBW)


def _frequencies(model, region):
    reg = model.regions[model.region_names.index(region)]
    lam = np.linalg.eigvals(np.linalg.solve(reg.M, reg.K)).real
    return np.sort(np.sqrt(np.abs(lam)) / (2 * np.pi))


def test_model_loads_and_has_four_sub_systems(sbw):
    assert sbw.n == 15
    assert sbw.region_names == ['nominal', 'strut_buckled', 'wing_buckled',
                                'wing_and_strut_buckled']
    assert sbw.grid_shape == (2, 2)
    # the deck's thresholds, 2.1e6 lbf (wing) and 1.26e5 lbf (strut), in N (seed: 9.34e6 N,
    # 5.60e5 N)
    assert sbw.nonlinear_parameters[0].breakpoints[0] == pytest.approx(9.34e6, rel=1e-3)
    assert sbw.nonlinear_parameters[1].breakpoints[0] == pytest.approx(5.60e5, rel=1e-3)
    assert sbw.density == pytest.approx(1.2251, rel=1e-4)
    assert sbw.speeds == [pytest.approx(198.12)]
    assert sbw.aero.reference_length == pytest.approx(32.31 / 2 * 0.3048)


def test_runtime_database_and_state_count(sbw):
    db = RuntimeDatabase(sbw, 1e-3, speeds=[198.12])
    sub = db.get(198.12)
    # 15 coordinates, 15 rates, 8 lags x 15, 8 gust lag states for each of 9 gust stations
    # (the importer's default: at most pi b / k_max = 3.1 m apart over 22.6 m)
    assert sbw.aero.n_gust_columns == 9
    assert sub.n_states == len(state_names(sbw)) == 30 + 8 * 15 + 8 * 9
    assert sub.Ad.shape == (4, 222, 222)
    assert sub.n_inputs == 3 * 9
    assert np.all(np.isfinite(sub.Ad))


def test_natural_frequencies_table_1(sbw):
    # strut buckled: the modes' own (buckled.f06: 1.9328, 2.1103 Hz)
    f = _frequencies(sbw, 'strut_buckled')
    assert f[0] == pytest.approx(0.0, abs=1e-6)          # rigid plunge (SUPORT)
    np.testing.assert_allclose(f[1:3], [1.93, 2.11], rtol=0.003)
    # nominal and wing buckled: Rayleigh-Ritz in the 15-mode basis, upper bounds of the
    # full structure's. Measured 2.094 / 2.916 Hz (+0.7 % / +4.5 %) and 0.794 / 2.235 Hz
    # (+13 % / +15 %): the strut-buckled basis represents the wing-buckled structure poorly.
    fn = _frequencies(sbw, 'nominal')[1:3]
    fw = _frequencies(sbw, 'wing_buckled')[1:3]
    assert np.all(fn >= np.array([2.08, 2.79]) * 0.999)
    np.testing.assert_allclose(fn, [2.08, 2.79], rtol=0.05)
    assert np.all(fw >= np.array([0.70, 1.95]))
    np.testing.assert_allclose(fw, [0.70, 1.95], rtol=0.17)


def test_flutter_table_1(sbw):
    # The deck's Roger fit (8 lags, ZAERO's roots) with A1, A2 of Q_hh freed, on the deck's k
    # list with its gap filled; verified on 41 k within 0.5 % (test_fit_report_on_the_dense_
    # grid). Measured: nominal 255.85 m/s, 3.930 Hz (seed 251 m/s, 3.92 Hz: +1.9 %, +0.3 %);
    # strut buckled 171.10 m/s, 3.729 Hz (seed 170 m/s, 3.75 Hz: +0.6 %, -0.6 %); wing buckled
    # 236.14 m/s, 2.687 Hz, where the seed says "very low" (the shipped model before issue 22
    # said 105 m/s, 0.53 Hz: an artifact of the unverified fit in the deck's gap 0.02 < k <
    # 0.5). The seed's own fit had the same sparse list (and ZONA6, 20 modes).
    u, f, kind = flutter_point(sbw, 0, SPEEDS)
    assert kind == 'flutter'                 # no static divergence first (the free plunge's
    assert u == pytest.approx(251.0, rel=0.05) and f == pytest.approx(3.92, rel=0.05)
    assert u > 198.12                        # zero root stays at zero): stable at cruise
    u, f, kind = flutter_point(sbw, 1, SPEEDS)
    assert kind == 'flutter'
    assert u == pytest.approx(170.0, rel=0.05) and f == pytest.approx(3.75, rel=0.05)
    assert u < 198.12       # the cruise speed lies beyond the strut-buckled flutter speed
    u, f, _ = flutter_point(sbw, 2, SPEEDS)
    assert u == pytest.approx(236.1, rel=0.01) and f == pytest.approx(2.69, rel=0.01)


def test_table_1_fit_and_pk_without_fit_agree(sbw):
    # p-k on the tabulated forces (no rational fit) beside the state space with the fit:
    # measured 255.03 / 3.930, 170.88 / 3.727, 235.29 / 2.688 (within 0.4 %)
    from aeroservo_sim.analysis.pk import pk_flutter
    for region in (0, 1, 2):
        u, f, _ = flutter_point(sbw, region, SPEEDS)
        pk = pk_flutter(sbw, region, np.linspace(SPEEDS[0], SPEEDS[-1], 100))
        assert pk.flutter_speed == pytest.approx(u, rel=0.01)
        assert pk.flutter_frequency == pytest.approx(f, rel=0.01)


def test_roger_fit_report_is_bounded(sbw):
    err = sbw.aero.rfa.element_error
    # measured: largest 0.22 (a small off-diagonal term), median 0.02
    assert err.max() < 0.25 and np.median(err) < 0.03
    # the fit reproduces the tabulated dominant (diagonal) terms closely
    assert np.max(np.diag(err)) < 0.1
    A = sbw.aero.rfa
    back = A.evaluate(1j * sbw.aero.table_k)
    np.testing.assert_allclose(back[0], sbw.aero.table_Q[0], atol=1e-9)   # A0 held exact


def test_trim_and_gravity_sections(sbw):
    cases = {c['name']: c for c in sbw.trim['cases']}
    assert set(cases) == {'2.5g', '-1g'}
    assert cases['2.5g']['alpha'] == pytest.approx(np.radians(7.155))
    assert cases['-1g']['alpha'] == pytest.approx(np.radians(-2.86199))
    strut = sbw.nonlinear_parameters[1].coefficients
    # -1 g trim: 1.1787e5 lbf = 5.243e5 N, 94 % of the 5.60e5 N threshold
    assert strut @ cases['-1g']['modal'] == pytest.approx(5.243e5, rel=1e-3)
    assert strut @ cases['2.5g']['modal'] == pytest.approx(-1.3108e6, rel=1e-3)
    # gravity acts on the rigid plunge only (elastic modes are mass-orthogonal to it):
    # 0.011439 x 7641.7 slug x 32.2 ft/s^2 = 2815 lbf ft per g = 3817 N m
    g = sbw.trim['gravity_per_g']
    assert g[0] == pytest.approx(3817.0, rel=2e-3)
    assert np.max(np.abs(g[1:])) < 1e-6 * g[0]
    # steady lift per radian of the half aircraft (wing and strut) from the plunge column,
    # on the wing area 2119 ft^2: measured C_La = 5.68 /rad; DATCOM's formula for the wing
    # alone (A = 11.1, half-chord sweep 27 deg, M = 0.53) gives 5.30 /rad (+7 %: the strut)
    lift = -sbw.trim['aero_per_alpha'][0] / (1.143947e-2 * 0.3048)
    assert lift / (2119 * 0.3048 ** 2) == pytest.approx(5.30, rel=0.15)


@pytest.mark.slow
def test_shipped_model_matches_a_fresh_import(tmp_path):
    # config/models/sbw is generated: a fresh import of the vendored deck reproduces it
    from aeroservo_sim.importers.build import import_zaero
    deck = os.path.join(ROOT, 'test', 'data', 'zaero_nlfltr', 'case2_strut_braced_wing',
                        'strutwing.inp')
    result = import_zaero(deck, bending_only=['STRUT'], free_terms=True)
    fresh = result.arrays
    with np.load(os.path.join(ROOT, 'config', 'models', 'sbw', 'arrays.npz')) as z:
        assert sorted(z.files) == sorted(fresh)
        for key in z.files:
            np.testing.assert_allclose(z[key], fresh[key], rtol=1e-10, atol=1e-12,
                                       err_msg=key)
    # and the fit it asks for (the deck's Roger fit, A1 and A2 of Q_hh freed)
    import yaml
    with open(SBW) as f:
        shipped = yaml.safe_load(f)['aerodynamics']['rfa']
    assert shipped == result.model['aerodynamics']['rfa']


def _copy_model(tmp_path):
    import shutil
    d = tmp_path / 'sbw'
    shutil.copytree(os.path.dirname(SBW), d)
    return d


def test_npz_references_are_hashed_and_shape_checked(sbw, tmp_path):
    import yaml
    from aeroservo_sim.inputs.errors import ModelError
    d = _copy_model(tmp_path)
    with np.load(d / 'arrays.npz') as z:
        arrays = {k: z[k] for k in z.files}
    arrays['K_nlsysm400'] = arrays['K_nlsysm400'] * 1.0001
    np.savez(d / 'arrays.npz', **arrays)
    changed = load_model(str(d / 'sbw.yaml'))
    assert changed.content_hash != sbw.content_hash          # a stale database is rebuilt
    raw = yaml.safe_load((d / 'sbw.yaml').read_text())
    raw['regions'][1]['K'] = {'npz': 'arrays.npz', 'array': 'M_missing'}
    (d / 'bad.yaml').write_text(yaml.safe_dump(raw))
    with pytest.raises(ModelError, match=r"bad\.yaml: regions\[1\]\.K\.array: .*no array"):
        load_model(str(d / 'bad.yaml'))
    raw['regions'][1]['K'] = {'npz': 'arrays.npz', 'array': 'phi'}      # (432, 15)
    (d / 'bad.yaml').write_text(yaml.safe_dump(raw))
    with pytest.raises(ModelError, match=r"regions\[1\]\.K: .*shape \(432, 15\).*\(15, 15\)"):
        load_model(str(d / 'bad.yaml'))
    np.savez(d / 'obj.npz', K=np.array([{'a': 1}], dtype=object))
    raw['regions'][1]['K'] = {'npz': 'obj.npz', 'array': 'K'}
    (d / 'bad.yaml').write_text(yaml.safe_dump(raw))
    with pytest.raises(ModelError, match=r"regions\[1\]\.K"):
        load_model(str(d / 'bad.yaml'))
