"""ZAERO's gust-loads example (``test/data/zaero_kussner``): its FORM=FREE modal file read,
and the deck imported as far as the importer's cards allow.
"""
import os
import shutil

import numpy as np
import pytest

from aeroservo_sim.importers.build import import_zaero
from aeroservo_sim.importers.bulk import BulkError
from aeroservo_sim.importers.free_format import read_free_modes

DATA = os.path.join(os.path.dirname(__file__), 'data', 'zaero_kussner')
DECK = os.path.join(DATA, 'kussner.inp')
FRE = os.path.join(DATA, 'kussner.fre')


def test_free_format_modes_of_the_example():
    # kussner.fre: "1 1" / grid 1 at the origin / omega 0, GM 0.0012566 (the other mass
    # ratios commented out with $) / grid 1 plunging: T3 = 1
    modes = read_free_modes(FRE)
    assert modes.grids == [1]
    np.testing.assert_array_equal(modes.eigenvalues, [0.0])
    np.testing.assert_array_equal(modes.generalized_mass, [0.0012566])
    np.testing.assert_array_equal(modes.shapes[:, 0], [0, 0, 1, 0, 0, 0])
    grid = modes.cards[0]
    assert grid.name == 'GRID' and grid.integer(1) == 1 and grid.line == 2
    assert [grid.real(i) for i in (3, 4, 5)] == [0.0, 0.0, 0.0]
    # the deck's mass ratio 5 is m / (pi rho c^2 dy) of its root strip (dy = 0.1 ft, c = 2 ft,
    # rho = 0.0002 slug/ft^3); the commented masses give 15 and 100 (and 10, 30)
    assert 0.0012566 / (np.pi * 0.0002 * 2.0 ** 2 * 0.1) == pytest.approx(5.0, rel=1e-4)


def test_free_format_two_modes_two_grids(tmp_path):
    f = tmp_path / 'two.fre'
    f.write_text('2 2\n7 1. 0. 0.\n3 0. 1. 0.\n$ frequencies\n10. 2.\n20. 4.\n'
                 '3 0 0 1 0 0 0\n7 0 0 2 0 0 0\n7 0 0 0 1 0 0\n3 0 0 0 0 1 0\n')
    m = read_free_modes(f)
    assert m.grids == [3, 7]                           # g-set order: by id, as the f06's
    np.testing.assert_allclose(m.eigenvalues, [100.0, 400.0])
    np.testing.assert_allclose(m.frequencies_hz, [10 / (2 * np.pi), 20 / (2 * np.pi)])
    np.testing.assert_array_equal(m.shapes[:, 0], [0, 0, 1, 0, 0, 0, 0, 0, 2, 0, 0, 0])
    np.testing.assert_array_equal(m.shapes[:, 1], [0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0])


@pytest.mark.parametrize('text, message', [
    ('1 1\n1 0. 0. 0.\n0. .001\n1 0. 0. 1. 0. 0.\n', r'line 4: a mode 1 shape .* needs 7'),
    ('1 1\n1 0. 0. 0.\n0. .001\n', 'ends before a mode 1 shape'),
    ('1 1\n1 0. 0. 0.\n0. 0.\n1 0 0 1 0 0 0\n', r'line 3: generalized mass of mode 1'),
    ('1 1\n1 0. 0. 0.\n0. .001\n2 0 0 1 0 0 0\n', r'line 4: mode 1 names grid 2'),
    ('1 1\n1 0. 0. 0.\n0. .001\n1 0 0 1 0 0 0\n1 0 0 1 0 0 0\n', r'line 5: has 1 records'),
    ('1 1\n1 0. x 0.\n', r"line 2: 'x' is not a number"),
])
def test_free_format_errors_name_the_line(tmp_path, text, message):
    f = tmp_path / 'bad.fre'
    f.write_text(text)
    with pytest.raises(BulkError, match=message):
        read_free_modes(f)


def _short_deck(tmp_path):
    """The deck with MKAEROZ cut to k = 0, 0.04, 0.1, 0.2 (the doublet lattice of its 520
    boxes costs seconds per reduced frequency).
    """
    d = tmp_path / 'deck'
    shutil.copytree(DATA, d)
    lines = (d / 'kussner.inp').read_text().splitlines()
    i = next(n for n, line in enumerate(lines) if line.startswith('MKAEROZ'))
    lines[i + 1:i + 5] = ['+AE     0.00    0.04    .1      .2']
    (d / 'kussner.inp').write_text('\n'.join(lines) + '\n')
    return str(d / 'kussner.inp')


def test_cpfact_keeps_the_root_strip_two_dimensional(tmp_path, monkeypatch):
    # CPFACT 90 (FEM) and 91 (GUST) zero the pressures of boxes 41-520 (PANLST1 1): only the
    # root strip (0.1 ft of a 100 ft half span, 40 chordwise boxes) carries force, a 2-D
    # section. Against Theodorsen's plunge force 2 pi k^2 - 4 pi i k C(k) (per unit plunge
    # and span, times the strip's dy and the mode's 1 ft squared) and the steady lift 2 pi c dy
    # per radian (measured: -1.0 %, the doublet lattice's, and 1.1 % / 1.7 % at k = 0.04, 0.1)
    from aeroservo_sim.aero.theodorsen import theodorsen_function
    from aeroservo_sim.importers import build
    monkeypatch.setattr(build, 'VERIFY_COUNT', 3)
    result = import_zaero(_short_deck(tmp_path), lags=1)        # (4 k: 4 terms at most)
    a = result.arrays
    ft = 0.3048
    dy, c, phi = 0.1 * ft, 2.0 * ft, ft
    assert a['aero_per_alpha'][0] == pytest.approx(2 * np.pi * c * dy * phi, rel=0.015)
    k = a['k']
    assert k.tolist() == [0.0, 0.04, 0.1, 0.2]
    theodorsen = phi ** 2 * dy * (2 * np.pi * k[1:] ** 2
                                  - 4j * np.pi * k[1:] * theodorsen_function(k[1:]))
    err = np.abs(a['Qhh'][1:, 0, 0] - theodorsen) / np.abs(theodorsen)
    assert err.max() < 0.03, err
    # without the factors the whole 3-D wing's pressure would load the plunge: many times more
    assert result.report['n_boxes'] == 520


#: the deck's k to 2 (the doublet lattice on this deck is within 5 % of Theodorsen there and
#: 9-25 % off beyond k = 2.8, where the outer boxes, 25 ft wide and 0.05 ft long, are far
#: wider than the wavelength): MKAEROZ cut to these
KUSSNER_K = '+AE     0.00    0.04    .1      .2      .4      .6      1.0     1.5     +K1\n' \
            '+K1     2.0'


def test_the_decks_airfoil_enters_a_gust_as_kussner_says(tmp_path, monkeypatch):
    # ZAERO's own Kussner example, imported with the gust in 40 stations (one per chordwise
    # box) and the minimum-state fit (8 lags, ZAERO's spacing; Q_hh's A1, A2 free: the
    # apparent mass), the free plunging airfoil entering a gust whose front rises over half a
    # semichord, against the exact Volterra solution (test_gust_stations). Mass ratios are
    # Bisplinghoff's mu = m / (pi rho b^2 dy) (the deck's GM 0.0012566 is mu = 20 so; its
    # "mass ratio 5" is m / (pi rho c^2 dy)). Measured: peaks +11.4 % (mu 5: the light airfoil
    # peaks as the front leaves the trailing edge, on the last stations' steps), +2.4 %
    # (15), +0.9 % (100); histories within 0.049, 0.055, 0.059 of the exact mu a / 2 (the
    # doublet lattice's root strip: steady lift -1 %, Q_hh 1-5 % off Theodorsen to k = 2)
    from test_gust_stations import RampGust, _ramp_reference
    from aeroservo_sim.engine.simulate import simulate
    from aeroservo_sim.importers import build
    from aeroservo_sim.model.schema import model_from_dict
    monkeypatch.setattr(build, 'VERIFY_COUNT', 3)
    d = tmp_path / 'deck'
    shutil.copytree(DATA, d)
    lines = (d / 'kussner.inp').read_text().splitlines()
    i = next(n for n, line in enumerate(lines) if line.startswith('MKAEROZ'))
    lines[i + 1:i + 5] = KUSSNER_K.splitlines()
    (d / 'kussner.inp').write_text('\n'.join(lines) + '\n')
    result = import_zaero(str(d / 'kussner.inp'), rfa='minimum-state', lags=8,
                          free_terms=True, gust_stations=40)
    out = build.write_model(result, str(tmp_path / 'model'), 'kussner.yaml')
    raw = result.model
    assert raw['aerodynamics']['gust_stations'][1] == pytest.approx(0.05 * 0.3048)
    ft = 0.3048
    b, U, rho = 1.0 * ft, 100.0 * ft, raw['flight']['density']
    dy, phi = 0.1 * ft, ft                       # the root strip; the plunge mode's 1 ft
    gust = RampGust(1.0, 0.5 * b / U, U)
    peaks = {5: 0.13, 15: 0.03, 100: 0.012}
    for mu, peak_tol in peaks.items():
        raw['structure']['M'] = [[mu * np.pi * rho * b * b * dy * phi * phi]]
        model = model_from_dict(raw, out, os.path.dirname(out))
        dt = 0.025 * b / U
        res = simulate(model, U, 80 * b / U, dt=dt, disturbances=[gust], backend='numpy')
        assert res.status == 'ok'
        a = res.y[:, res.outputs.index('gridgt3_1')]            # grid 1 T3: up
        K = (mu * np.pi * rho * b * b * dy) * a / (2 * np.pi * rho * U * b * dy)
        s_ref, K_ref = _ramp_reference(mu)
        assert K.max() == pytest.approx(K_ref.max(), rel=peak_tol), mu
        assert np.abs(np.interp(s_ref, res.t * U / b, K) - K_ref).max() < 0.065, mu


@pytest.mark.parametrize('field, value, message', [
    (5, 'AESURFZ', "only the FEM and GUST forms are read, got 'AESURFZ'"),
    (6, '3', "only ALL is read in field 7, got '3'"),
    (8, '0.5', 'a complex factor (0, 0.5) is not applied'),
])
def test_other_cpfact_forms_name_the_field(tmp_path, field, value, message):
    d = tmp_path / 'deck'
    shutil.copytree(DATA, d)
    lines = (d / 'kussner.inp').read_text().splitlines()
    i = next(n for n, line in enumerate(lines) if line.startswith('CPFACT'))
    cells = [lines[i][j:j + 8] for j in range(0, 80, 8)]
    cells[field] = f'{value:<8}'
    lines[i] = ''.join(cells)
    (d / 'kussner.inp').write_text('\n'.join(lines) + '\n')
    with pytest.raises(BulkError) as exc:
        import_zaero(str(d / 'kussner.inp'))
    assert str(exc.value).startswith(f'{d / "kussner.inp"}: CPFACT (line 223)'), exc.value
    assert message in str(exc.value)


def test_other_fem_forms_are_refused(tmp_path):
    d = tmp_path / 'deck'
    shutil.copytree(DATA, d)
    text = (d / 'kussner.inp').read_text().replace('FORM=FREE', 'FORM=IDEAS')
    (d / 'kussner.inp').write_text(text)
    with pytest.raises(BulkError, match='ASSIGN FEM: ASSIGN FEM FORM=IDEAS is not supported'):
        import_zaero(str(d / 'kussner.inp'))
