"""Karpel's minimum-state approximation, against what it was not fitted to."""
import numpy as np
import pytest

from aeroservo_sim.aero.fits import fit_forces
from aeroservo_sim.aero.minstate import minimum_state_fit
from aeroservo_sim.aero.rfa import Constraints, roger_fit, zaero_lag_roots
from aeroservo_sim.aero.verification import verify_fit
from aeroservo_sim.model.schema import load_model
from aeroservo_sim.testing import SOURCE_ROOT

SBW = f'{SOURCE_ROOT}/config/models/sbw/sbw.yaml'


@pytest.fixture(scope='module')
def sbw():
    return load_model(SBW)


def test_zaero_default_roots_are_zaeros():
    # ZAERO's own output (zaero_examples/ase: cropase.out, gafa.out)
    np.testing.assert_allclose(zaero_lag_roots(1.0, 5),
                               [0.047222, 0.18889, 0.425, 0.75556, 1.1806], rtol=1e-4)
    np.testing.assert_allclose(zaero_lag_roots(1.0, 10)[[0, -1]], [0.01405, 1.405], rtol=1e-3)
    np.testing.assert_allclose(zaero_lag_roots(0.3, 14)[[0, -1]], [0.0022667, 0.44427],
                               rtol=1e-4)


def test_one_lag_per_root_is_rogers_form_where_all_columns_share_a_lag():
    # Theodorsen's forces share C(k) over all columns: n_a lag states do what Roger's n_a
    # lags per column do (the Conner table, 61 k, 4 roots: 0.0122 both)
    conner = load_model(f'{SOURCE_ROOT}/config/models/conner_freeplay.yaml')
    k, Q = conner.aero.table_k, conner.aero.table_Q
    roots = np.geomspace(0.05, 1.5, 4)
    ms = minimum_state_fit(k, Q, roots)
    rg = roger_fit(k, Q, roots)
    assert ms.n_lag_states == 4 and rg.n_lag_states == 12
    assert ms.element_error.max() == pytest.approx(rg.element_error.max(), rel=1e-6)
    assert ms.history[-1] <= ms.history[0] * (1 + 1e-12)


def test_constraints_hold_exactly(sbw):
    k, Q = sbw.aero.table_k, sbw.aero.table_Q
    ms = minimum_state_fit(k, Q, zaero_lag_roots(5.0, 8), Constraints(1, -1, -1))
    assert np.all(ms.A[1] == 0) and np.all(ms.A[2] == 0)
    np.testing.assert_allclose(ms.evaluate(0j)[0], Q[0].real, atol=1e-12)
    # the real part exact at a tabulated k (the deck's DA0 = 1 at k = 0.02: index 2 here)
    ms = minimum_state_fit(k, Q, zaero_lag_roots(5.0, 8), Constraints(2))
    np.testing.assert_allclose(ms.evaluate(1j * k[1])[0].real, Q[1].real, atol=1e-10)
    with pytest.raises(ValueError, match='exact fit at reduced frequency 99'):
        minimum_state_fit(k, Q, [0.1, 1.0], Constraints(99))


def test_sbw_minimum_state_verified_off_its_points(sbw):
    # Fitted on the 16 k of the shipped table, verified on the 41 k of the importer's dense
    # DLM grid it never saw. Measured with 32 lag states for Q_hh and the 9 gust stations'
    # columns together (62 states against Roger's 222): Q_hh 4.1 %, gust 12.8 % (A2 of Q_hh
    # free: the apparent mass is the deck's); Roger with 8 lags per mode and station: Q_hh
    # 0.5 %, gust 2.2 % (one fitted gust column, its phase lag inside the fit: 90 %).
    a = sbw.aero
    fit, fit_g = fit_forces(a.table_k, a.table_Q, a.table_Qg, zaero_lag_roots(5.0, 32),
                            'minimum-state', Constraints(1, 0, 0), 100, Constraints(1, -1, -1))
    assert fit.fit.n_lag_states == 32
    hh = verify_fit(fit, a.verify_k, a.verify_Q).as_dict()
    hg = verify_fit(fit_g, a.verify_k, a.verify_Qg).as_dict()
    assert hh['worst_norm_error'] < 0.05
    assert hg['worst_norm_error'] < 0.15
    rg = verify_fit(a.rfa_gust, a.verify_k, a.verify_Qg).as_dict()
    assert rg['worst_norm_error'] < 0.03          # the stations' columns have no delay to fit


def test_a_minimum_state_model_loads_and_steps(sbw, tmp_path):
    # the model file asks for it: 2 n + 16 states, and the state space is the fit's
    import shutil
    import yaml
    d = tmp_path / 'sbw'
    shutil.copytree(f'{SOURCE_ROOT}/config/models/sbw', d)
    raw = yaml.safe_load((d / 'sbw.yaml').read_text())
    raw['aerodynamics']['rfa'] = {'method': 'minimum-state',
                                  'lag_roots': zaero_lag_roots(5.0, 16).tolist(),
                                  'constraints': {'da0': 1},
                                  'gust_constraints': {'da0': 1, 'da1': -1, 'da2': -1}}
    (d / 'sbw.yaml').write_text(yaml.safe_dump(raw))
    m = load_model(str(d / 'sbw.yaml'))
    from aeroservo_sim.model.statespace import aeroelastic_system, state_names
    sys = aeroelastic_system(m, 198.12, 0)
    assert sys.A.shape == (2 * 15 + 16, 2 * 15 + 16)
    assert state_names(m)[-1] == 'lag15'
    # frequency response of the lag block = the fit: A0 + D (pI - R)^-1 E p at p = i k
    kk = 0.3
    p = 1j * kk
    roots, D, E = m.aero.rfa.fit.lag_form()
    direct = m.aero.rfa.fit.evaluate(p)[0]
    rebuilt = (m.aero.rfa.fit.A[0] + p * m.aero.rfa.fit.A[1] + p * p * m.aero.rfa.fit.A[2]
               + D @ np.linalg.solve(p * np.eye(roots.size) + np.diag(roots), E) * p)
    np.testing.assert_allclose(direct, rebuilt, rtol=1e-8, atol=1e-12)
    with pytest.raises(Exception, match='rfa.method'):
        raw['aerodynamics']['rfa']['method'] = 'karpel'
        (d / 'sbw.yaml').write_text(yaml.safe_dump(raw))
        load_model(str(d / 'sbw.yaml'))
