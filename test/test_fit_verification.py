"""A rational fit verified on a dense grid (aero/verification.py), the importer's gap fill,
and the verification in the import report, the model file and the flutter verb (issue 22).
"""
import json
import os

import numpy as np
import pytest

from aeroservo_sim.aero.rfa import roger_fit
from aeroservo_sim.aero.theodorsen import AirfoilGeometry, airfoil_gaf
from aeroservo_sim.aero.verification import (DEFAULT_THRESHOLD, fill_gaps, verification_grid,
                                             verify_fit)
from aeroservo_sim.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DECK = os.path.join(ROOT, 'test', 'data', 'zaero_nlfltr', 'case2_strut_braced_wing',
                    'strutwing.inp')
#: The strut-braced-wing deck's MKAEROZ list with the importer's k = 0.
SBW_K = [0.0, 0.02, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0]


class _Table:
    """A 'fit' that is a given function of p (for known answers)."""

    def __init__(self, fn):
        self.fn = fn

    def evaluate(self, p):
        return self.fn(np.atleast_1d(p))


def _theodorsen(k):
    return airfoil_gaf(k, AirfoilGeometry(1.0, -0.4), dofs=('h', 'alpha'))[0]


def test_known_misfit_gives_its_size_and_range():
    k = verification_grid(SBW_K, 40)
    Q = _theodorsen(k)
    exact = verify_fit(_Table(lambda p: _theodorsen(p.imag)), k, Q)
    assert exact.worst == 0.0 and exact.ok and exact.warning() is None
    # 10 % too large for 0.1 < k < 0.3 only: the per-k norm error is exactly 0.1 there
    bump = _Table(lambda p: _theodorsen(p.imag) * np.where(
        (p.imag > 0.1) & (p.imag < 0.3), 1.1, 1.0)[:, None, None])
    rep = verify_fit(bump, k, Q, name='Q_hh')
    inside = (k > 0.1) & (k < 0.3)
    np.testing.assert_allclose(rep.norm_error[inside], 0.1, rtol=1e-12)
    assert np.all(rep.norm_error[~inside] == 0.0)
    assert rep.bad_ranges == [(k[inside].min(), k[inside].max())]
    assert rep.worst == pytest.approx(0.1) and 0.1 < rep.worst_k < 0.3
    assert 'Q_hh fit' in rep.warning() and '10 %' in rep.warning()
    np.testing.assert_allclose(rep.term_error, 0.1 * np.abs(Q[inside]).max(axis=0)
                               / np.abs(Q).max(axis=0), rtol=1e-12)
    d = rep.as_dict()
    assert json.loads(json.dumps(d)) == d and len(d['norm_error']) == k.size
    with pytest.raises(ValueError, match='shape'):
        verify_fit(bump, k, Q[:, :1])


def test_sparse_roger_fit_is_worse_between_its_points_than_at_them():
    # Roger's fit of Theodorsen's forces at the SBW deck's first frequencies (the gap
    # 0.02 -> 0.5), with as many lags as the table nearly interpolates: 0.09 % at the points,
    # 8.4 % at k = 0.12 between them (measured); the gap filled, 1.1 %
    k_tab = np.array(SBW_K[:6])
    roots = np.geomspace(0.05, 1.0, 6)
    fit = roger_fit(k_tab, _theodorsen(k_tab), roots)
    at_points = verify_fit(fit, k_tab, _theodorsen(k_tab))
    k = verification_grid(k_tab, 40)
    dense = verify_fit(fit, k, _theodorsen(k))
    assert at_points.worst_term == pytest.approx(fit.element_error.max(), rel=1e-9)
    assert at_points.ok and not dense.ok
    assert dense.worst > 10 * at_points.worst
    assert all(0.02 < lo <= hi < 0.5 for lo, hi in dense.bad_ranges)   # in the gap
    k_fill, added = fill_gaps(k_tab)
    refit = verify_fit(roger_fit(k_fill, _theodorsen(k_fill), roots), k, _theodorsen(k))
    assert added.size == 4 and refit.ok and refit.worst < dense.worst / 3


def test_gap_rule_fills_the_sbw_gap_only():
    k, added = fill_gaps(SBW_K)
    np.testing.assert_allclose(added, 0.02 * 25.0 ** (np.arange(1, 5) / 5))
    ratios = k[2:] / k[1:-1]
    assert ratios.max() <= 2.0 + 1e-12
    assert set(SBW_K) <= set(k) and k.size == len(SBW_K) + 4
    same, none = fill_gaps([0.0, 0.1, 0.2, 0.45, 0.9])          # ratios 2, 2.25, 2
    assert none.size == 0 and same.size == 5
    with pytest.raises(ValueError):
        fill_gaps([0.1, 0.05])
    with pytest.raises(ValueError):
        fill_gaps(SBW_K, trigger=1.5, max_ratio=2.0)


def test_verification_grid():
    g = verification_grid(SBW_K, 40)
    assert g.size == 41 and g[0] == 0.0 and g[1] == 0.02 and g[-1] == 5.0
    np.testing.assert_allclose(np.diff(np.log(g[1:])), np.log(250) / 39)
    assert DEFAULT_THRESHOLD == 0.05


# --- the strut-braced wing, imported twice (panelaero DLM: tens of seconds each) ---------

@pytest.fixture(scope='module')
def imports(tmp_path_factory):
    """The CLI's reports, stderr and model folders for the deck with and without gap fill."""
    out = {}
    mp = pytest.MonkeyPatch()
    for label, extra in (('filled', []), ('deck', ['--no-gap-fill'])):
        d = tmp_path_factory.mktemp(label)
        import io
        import sys
        err, txt = io.StringIO(), io.StringIO()
        mp.setattr(sys, 'stderr', err)
        mp.setattr(sys, 'stdout', txt)
        try:
            code = main(['import-zaero', DECK, '--bending-only', 'STRUT', '-o', str(d),
                         '--name', 'sbw.yaml', '--json'] + extra)
        finally:
            mp.undo()
        assert code == 0
        out[label] = (json.loads(txt.getvalue()), err.getvalue(), d)
    return out


@pytest.mark.slow
def test_sbw_report_carries_the_dense_grid_and_the_gap_fill(imports):
    report, err, d = imports['filled']
    fv = report['fit_verification']
    assert fv['gap_fill']['added_k'] == pytest.approx(list(fill_gaps(SBW_K)[1]))
    assert report['k'] == pytest.approx(list(fill_gaps(SBW_K)[0]))
    for key in ('Qhh', 'Qhg'):
        assert fv[key]['n_k'] == 41 and fv[key]['k_max'] == 5.0
    deck_report = imports['deck'][0]['fit_verification']
    assert deck_report['gap_fill']['added_k'] == []
    # the deck's list alone: Q_hh misfits in the gap, unseen at the tabulated points
    qd = deck_report['Qhh']
    assert qd['warning'] and 0.02 < qd['worst_k'] < 0.5
    assert qd['worst_norm_error'] > 2 * qd['worst_norm_error_at_fitted_k']
    assert any(w.startswith('Q_hh fit') for w in deck_report['warnings'])
    assert 'warning: Q_hh fit' in imports['deck'][1]
    # filled: the gap's misfit falls; the gust's stations fit within the threshold everywhere
    # (one fitted column's reach into the gap shrank with the filling: 90 % off beyond it)
    gap = [x for x in fv['Qhh']['bad_k_ranges'] if x[0] < 0.5 and x[1] > 0.02]
    assert not gap or fv['Qhh']['worst_norm_error'] < qd['worst_norm_error']
    assert fv['Qhg']['bad_k_ranges'] == [] and fv['Qhg']['worst_norm_error'] < 0.05
    assert err.count('import-zaero: warning:') == len(fv['warnings'])


@pytest.mark.slow
def test_sbw_model_file_holds_the_table_and_verifies_at_load(imports):
    import yaml
    from aeroservo_sim.inputs.errors import ModelError
    from aeroservo_sim.model.schema import load_model
    report, _, d = imports['deck']
    path = d / 'sbw.yaml'
    raw = yaml.safe_load(path.read_text())
    assert raw['aerodynamics']['verification'] == 'arrays.npz'
    assert raw['aerodynamics']['fit_report']['warnings'] == report['fit_verification'][
        'warnings']
    head = path.read_text().splitlines()[1]
    assert json.loads(head.split(': ', 1)[1])['fit_verification'] == report['fit_verification']
    model = load_model(str(path))
    a = model.aero
    assert a.verify_k.size == 41 and a.verify_Q.shape == (41, 15, 15)
    assert a.verify_Qg.shape == (41, 15, a.n_gust_columns) and a.n_gust_columns == 9
    # the load-time verification is of the fits this model built, on the stored table
    again = verify_fit(a.rfa, a.verify_k, a.verify_Q)
    assert a.verification['Qhh'].worst == pytest.approx(again.worst)
    assert a.fit_report == raw['aerodynamics']['fit_report']
    assert a.fit_warnings == [r.warning() for r in a.verification.values() if not r.ok]
    # a wrong-shaped verification table names the model file, the field and the array
    with np.load(d / 'arrays.npz') as z:
        arrays = {key: z[key] for key in z.files}
    arrays['Qhh_verify'] = arrays['Qhh_verify'][:, :3]
    np.savez(d / 'bad.npz', **arrays)
    raw['aerodynamics']['verification'] = 'bad.npz'
    (d / 'bad.yaml').write_text(yaml.safe_dump(raw))
    with pytest.raises(ModelError, match=r'bad\.yaml: aerodynamics\.verification: .*Qhh_verify'):
        load_model(str(d / 'bad.yaml'))


@pytest.mark.slow
def test_flutter_prints_the_fit_warnings(imports, capsys):
    _, _, d = imports['deck']
    from aeroservo_sim.model.schema import load_model
    expected = load_model(str(d / 'sbw.yaml')).aero.fit_warnings
    assert expected
    assert main(['flutter', '--model', str(d / 'sbw.yaml'), '--speeds', '150:250:3']) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[:len(expected)] == [f'warning: {w}' for w in expected]
    assert main(['flutter', '--model', str(d / 'sbw.yaml'), '--speeds', '150:250:3',
                 '--json']) == 0
    # (the fit's warnings first, then the scan's: where the fit and p-k on the tables disagree)
    assert json.loads(capsys.readouterr().out)['warnings'][:len(expected)] == expected
