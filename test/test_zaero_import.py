"""Readers of the ZAERO / Nastran deck family, units, and the import-zaero command."""
import os
import shutil

import numpy as np
import pytest

from aeroservo_sim.cli import main
from aeroservo_sim.importers.build import FT, LBF, SLUG, Units
from aeroservo_sim.importers.bulk import BulkError, parse_number, read_cards
from aeroservo_sim.importers.nastran import read_f06, read_op4
from aeroservo_sim.importers.zaero import read_deck

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SBW = os.path.join(ROOT, 'test', 'data', 'zaero_nlfltr', 'case2_strut_braced_wing')
DECK = os.path.join(SBW, 'strutwing.inp')


@pytest.mark.parametrize('text, value', [
    ('1.26+05', 1.26e5), ('+1.26+05', 1.26e5), ('-3.6-05', -3.6e-5), ('.07692', 0.07692),
    ('+.07692', 0.07692), ('7.', 7.0), ('2.377E-3', 2.377e-3), ('1.332E9', 1.332e9),
    ('1.5D2', 150.0), ('-650.', -650.0), ('15', 15.0)])
def test_nastran_numbers(text, value):
    assert parse_number(text) == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize('text', ['', 'abc', '1.2.3', '--1'])
def test_bad_numbers_raise(text):
    with pytest.raises(BulkError):
        parse_number(text, 'deck.inp', 'CARD field 3')


def test_small_field_continuation_and_large_field_dmil():
    lines = [
        'NLFLTR  10      0       101     1       10      33      1       1   ',
        '        4       FORCET1 1       1.                                 ',
        'DMIL    MODALG25                       1               1+0.000000000E+00+CONT   ',
        '+CONT   -5.789515686E+01-1.399510765E+01+6.287665367E+00+1.841790962E+01+CONT',
        'AEFACT,100,0.,0.1,0.5',
        '$ a comment line',
        'SET1         170       1    THRU      50  $ trailing comment']
    cards = read_cards(list(enumerate(lines, 1)), 'x.inp')
    assert [c.name for c in cards] == ['NLFLTR', 'DMIL', 'AEFACT', 'SET1']
    nl = cards[0]
    assert nl.integer(1) == 10 and nl.text(10) == 'FORCET1' and nl.integer(11) == 1
    dmil = cards[1]
    assert dmil.text(1) == 'MODALG25' and dmil.integer(2) == 1 and dmil.integer(3) == 1
    np.testing.assert_allclose(dmil.reals(4), [0.0, -57.89515686, -13.99510765, 6.287665367,
                                               18.41790962])
    assert cards[2].reals(2) == [0.0, 0.1, 0.5]
    assert cards[3].raw(3) == 'THRU'


def test_op4_stiffness_is_symmetric_432_square():
    K, name = read_op4(os.path.join(SBW, 'nominal.kgg'), expected_shape=(432, 432))
    assert name == 'SKGG'
    np.testing.assert_array_equal(K, K.T)
    assert K[0, 0] == pytest.approx(4.541939993e8)      # first value of the file
    assert K[1, 0] == pytest.approx(2.190187429e8)


def test_op4_wrong_size_and_truncation(tmp_path):
    with pytest.raises(BulkError, match='shape'):
        read_op4(os.path.join(SBW, 'nominal.kgg'), expected_shape=(431, 431))
    text = open(os.path.join(SBW, 'buckled.mgh')).read().splitlines()
    bad = tmp_path / 'cut.mgh'
    bad.write_text('\n'.join(text[:200]) + '\n')
    with pytest.raises(BulkError, match='ends'):
        read_op4(str(bad))


def test_op4_small_written_by_hand(tmp_path):
    # 3 x 2 real matrix, column 2 stored from row 2 only; end record column 3
    p = tmp_path / 'm.op4'
    p.write_text('       2       3       2       2A       1P,5E16.9\n'
                 '       1       1       3\n'
                 ' 1.000000000E+00 2.000000000E+00 3.000000000E+00\n'
                 '       2       2       2\n'
                 ' 5.000000000E+00-6.000000000E+00\n'
                 '       3       1       1\n'
                 ' 0.000000000E+00\n')
    M, name = read_op4(str(p))
    np.testing.assert_array_equal(M, [[1, 0], [2, 5], [3, -6]])
    assert name == 'A'


def test_f06_modes_and_grids():
    r = read_f06(os.path.join(SBW, 'buckled.f06'))
    assert r.shapes.shape == (432, 15) and len(r.grids) == 72
    assert r.grids[0] == 1 and r.grids[-1] == 8041
    # buckled.f06 eigenvalue table: 1.932836 and 2.110310 Hz, unit generalized mass
    np.testing.assert_allclose(r.frequencies_hz[1:3], [1.932836, 2.110310], rtol=1e-6)
    np.testing.assert_allclose(r.generalized_mass, 1.0)
    assert r.shapes[2, 0] == pytest.approx(-1.143947e-2)   # rigid plunge, grid 1 T3


def test_units_are_converted_in_one_place():
    u = Units('SLUG', 'FT')
    assert u.length_si(1.0) == pytest.approx(0.3048)
    assert u.density_si(2.377e-3) == pytest.approx(1.2251, rel=1e-4)   # sea level
    assert u.force_si(1.26e5) == pytest.approx(5.605e5, rel=1e-3)      # seed: 5.60e5 N
    assert u.force_si(2.1e6) == pytest.approx(9.34e6, rel=1e-3)        # seed: 9.34e6 N
    assert u.generalized_si(1.0) == pytest.approx(SLUG * FT ** 2)       # 1 slug ft^2
    assert LBF == pytest.approx(SLUG * FT)


def test_deck_cards():
    deck = read_deck(DECK)
    assert [m.label for m in deck.macroelements] == ['WINGIB', 'WINGOB', 'STRUT', 'OFFSET']
    # NSPAN, NCHORD count division points: 16 x 14 + 6 x 7 + 15 x 3 + 3 x 3 boxes
    assert [m.n_boxes for m in deck.macroelements] == [224, 42, 45, 9]
    assert [s.kind for s in deck.splines] == ['beam', 'beam', 'beam', 'rigid']
    assert deck.splines[0].grids == list(range(1, 51)) and deck.splines[0].cp == 70
    table = deck.nonlinear_tables()[0]
    assert table.parameters == [[('FORCET1', 1, 1.0)], [('FORCET1', 8001, 1.0)]]   # terms each
    np.testing.assert_array_equal(table.systems[:, 0], [400, 400, 300, 300])
    g25 = deck.dmi['MODALG25'].ravel()
    assert g25.size == 15 and g25[1] == pytest.approx(-57.89515686)
    # the -1 g vector is -0.4 times the 2.5 g one (trim linear in the load factor)
    np.testing.assert_allclose(deck.dmi['MODALGN1'].ravel(), -0.4 * g25, rtol=5e-5, atol=1e-6)


def test_trim_vectors_give_the_strut_forces():
    # K_nominal Phi xi at grid 8001 T1: about -2.95e5 lbf at 2.5 g and +1.18e5 lbf at -1 g,
    # 94 % of the 1.26e5 lbf buckling force (the deck's NLFLTR threshold)
    f06 = read_f06(os.path.join(SBW, 'buckled.f06'))
    K, _ = read_op4(os.path.join(SBW, 'nominal.kgg'))
    deck = read_deck(DECK)
    row = (K @ f06.shapes)[6 * f06.grids.index(8001)]
    p25 = row @ deck.dmi['MODALG25'].ravel()
    pn1 = row @ deck.dmi['MODALGN1'].ravel()
    assert p25 == pytest.approx(-2.947e5, rel=1e-3)
    assert pn1 == pytest.approx(1.1787e5, rel=1e-3)
    assert pn1 / 1.26e5 == pytest.approx(0.935, abs=0.002)


def _run(argv, capsys):
    code = main(argv)
    return code, capsys.readouterr()


def test_import_missing_file_exits_2(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(['import-zaero', str(tmp_path / 'nope.inp'), '-o', str(tmp_path / 'out')])
    assert exc.value.code == 2
    assert 'no such file' in capsys.readouterr().err


def _copy_deck(tmp_path):
    dst = tmp_path / 'deck'
    shutil.copytree(SBW, dst)
    return dst


def test_import_malformed_card_names_file_and_card(capsys, tmp_path):
    d = _copy_deck(tmp_path)
    text = (d / 'strutwing.inp').read_text().replace(
        'CAERO7  1600    WINGOB          7       8', 'CAERO7  1600    WINGOB          x7      8')
    (d / 'strutwing.inp').write_text(text)
    code, out = _run(['import-zaero', str(d / 'strutwing.inp'), '-o', str(tmp_path / 'o')],
                     capsys)
    assert code == 2
    err = out.err.strip().splitlines()
    assert len(err) == 1 and 'strutwing.inp' in err[0] and 'CAERO7' in err[0]
    assert 'Traceback' not in out.err
    assert not (tmp_path / 'o').exists()


def test_import_wrong_op4_size_exits_2(capsys, tmp_path):
    d = _copy_deck(tmp_path)
    lines = (d / 'wbuckled.kgg').read_text().splitlines()
    lines[0] = '     431     431' + lines[0][16:]
    (d / 'wbuckled.kgg').write_text('\n'.join(lines) + '\n')
    code, out = _run(['import-zaero', str(d / 'strutwing.inp'), '-o', str(tmp_path / 'o')],
                     capsys)
    assert code == 2
    assert 'wbuckled.kgg' in out.err and len(out.err.strip().splitlines()) == 1
