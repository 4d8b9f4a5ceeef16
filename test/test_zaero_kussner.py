"""ZAERO's gust-loads example (``test/data/zaero_kussner``): its FORM=FREE modal file read,
and the deck imported as far as the importer's cards allow.
"""
import os
import shutil

import numpy as np
import pytest

from aeroservo_sim.cli import main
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


def test_deck_stops_at_its_first_unsupported_card():
    with pytest.raises(BulkError) as exc:
        import_zaero(DECK)
    text = str(exc.value)
    assert '\n' not in text
    assert text.startswith(DECK + ': CPFACT (line 223)')     # ATTACH (line 217) is read
    assert 'is not supported by this importer' in text


def test_import_verb_one_line(capsys, tmp_path):
    code = main(['import-zaero', DECK, '-o', str(tmp_path / 'out')])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and 'kussner.inp' in err[0] and 'CPFACT (line 223)' in err[0]
    assert not (tmp_path / 'out').exists()


def test_other_fem_forms_are_refused(tmp_path):
    d = tmp_path / 'deck'
    shutil.copytree(DATA, d)
    text = (d / 'kussner.inp').read_text().replace('FORM=FREE', 'FORM=IDEAS')
    (d / 'kussner.inp').write_text(text)
    with pytest.raises(BulkError, match='ASSIGN FEM: ASSIGN FEM FORM=IDEAS is not supported'):
        import_zaero(str(d / 'kussner.inp'))
