"""The bulk-data field rules of importers/bulk.py, one test per rule.

The rules are those of the MSC Nastran Quick Reference Guide, "Bulk Data Entry Format" (small,
large and free field; continuations), which the ZAERO User's Manual follows.
"""
import os

import pytest

from aeroservo_sim.importers.bulk import BulkError, read_cards

HERE = os.path.dirname(os.path.abspath(__file__))


def cards_of(*lines):
    return read_cards(list(enumerate(lines, 1)), 'deck.bdf')


def test_small_field_ten_8_column_fields():
    (c,) = cards_of('GRID    1       0       0.      2.286   0.      0       123456  7')
    assert c.name == 'GRID' and c.integer(1) == 1 and c.real(4) == 2.286
    assert c.integer(7) == 123456 and c.integer(8) == 7


def test_small_field_continuation_marker_dropped_and_blank_fields_kept():
    (c,) = cards_of('CONM2   100     1       0       7864.8  0.      0.      0.              '
                    '+CONM1',
                    '+CONM1                  2.E5')
    assert c.fields[:7] == ['100', '1', '0', '7864.8', '0.', '0.', '0.']
    assert c.raw(8) is None and c.raw(9) is None and c.raw(10) is None
    assert c.real(11) == 2.e5


def test_large_field_star_card_and_star_continuation():
    (c,) = cards_of('GRID*   7               0               1.126           2.286           *G7',
                    '*G7     0.                                      123456')
    assert c.name == 'GRID'
    assert [c.integer(1), c.integer(2)] == [7, 0]
    assert [c.real(3), c.real(4), c.real(5)] == [1.126, 2.286, 0.]
    assert c.raw(6) is None and c.integer(7) == 123456


def test_large_card_with_small_field_continuation():
    """A ``+`` line after a large-field card is a small-field continuation (8 fields)."""
    (c,) = cards_of('GRID*   7               0               1.126           2.286           +G7',
                    '+G7     0.              123456')
    assert c.real(5) == 0. and c.integer(7) == 123456


def test_free_field_commas_and_short_lines_padded():
    (c, d) = cards_of('MKAERO1,0.,.2, , , , , , ,+MK100',
                      '+MK100,0.001,0.05,0.10',
                      'SPC1,101,1246,1')
    assert c.reals(1, 8) == [0., .2] and c.reals(9) == [0.001, 0.05, 0.10]
    assert d.integer(1) == 101 and d.integer(3) == 1


def test_free_field_field_10_is_the_continuation_marker():
    """The ZAERO cropped-wing example (pyNastran's zaero examples, flutter/case2/crop.inp,
    lines 110-112): a comma continuation line whose field 10 is the marker ``+S2``; the
    reader had read it as a grid id ("SET1 field 18: '+S2' is not an integer").
    """
    (c,) = cards_of(
        'SET1    103     10101   10102   10103   10104   10201   10202   10203    +S1',
        '+S1,10204,10301,10302,10303,10304,10401,10402,10403,+S2',
        '+S2     10404')
    ids = [c.integer(i) for i in range(1, len(c.fields) + 1)]
    assert ids == [103, 10101, 10102, 10103, 10104, 10201, 10202, 10203, 10204, 10301, 10302,
                   10303, 10304, 10401, 10402, 10403, 10404]


def test_free_field_short_first_line_padded_before_its_continuation():
    (c,) = cards_of('SET1,5,1,2', '+,3,4')
    assert c.fields == ['5', '1', '2', None, None, None, None, None, '3', '4']


def test_free_field_large_lines_hold_four_fields():
    (c,) = cards_of('GRID*,7,,1.126,2.286,*', '*,0.,,123456')
    assert c.integer(1) == 7 and c.real(4) == 2.286 and c.real(5) == 0.
    assert c.integer(7) == 123456


def test_free_field_line_with_more_than_ten_fields_is_an_error():
    with pytest.raises(BulkError, match=r'line 1.*more than 10 fields'):
        cards_of('SET1,5,1,2,3,4,5,6,7,8,9,10')


def test_automatic_continuation_blank_first_field():
    (c,) = cards_of('SET1    5       1       2       3       4       5       6       7',
                    '        8       9',
                    ',10,11')
    assert [c.integer(i) for i in range(1, 25) if c.raw(i)] == [5, 1, 2, 3, 4, 5, 6, 7, 8, 9,
                                                                10, 11]


def test_tabs_move_to_the_next_8_column_field():
    """The BAH deck's FLFACT 3 (pyNastran models/aero/bah_plane/bah_plane_qhh.bdf): tabs
    between the values.
    """
    (c,) = cards_of('FLFACT  3       4774.30\t4815.56\t4856.29\t4897.02\t4937.21\t4976.87'
                    '\t5016.52 +FLFA',
                    '+FLFA   5055.64\t5074.94')
    assert c.reals(2) == [4774.30, 4815.56, 4856.29, 4897.02, 4937.21, 4976.87, 5016.52,
                          5055.64, 5074.94]


def test_comments_and_mixed_fixed_and_free_lines():
    (c, d) = cards_of('CONM2,10,16,0,153.68,0.,0.,0.$ AERODYNAMIC MODULE',
                      '$ a comment',
                      'SPLINE2 801     601     601     800     1001    0.      1.      0'
                      '       +SPL100',
                      '+SPL100,0.,0.,,BOTH')
    assert c.real(4) == 153.68 and len(c.fields) == 7
    assert d.name == 'SPLINE2' and d.real(9) == 0. and d.text(12) == 'BOTH'


def test_a_continuation_before_any_card_names_its_line():
    with pytest.raises(BulkError, match=r'line 1.*follows no card'):
        cards_of('+C1     1       2')


ZAERO_EXAMPLES = os.path.join(HERE, '..', '..', 'shared', 'reference', 'zaero_examples')


@pytest.mark.skipif(not os.path.isdir(ZAERO_EXAMPLES),
                    reason='the ZAERO examples tree of ../shared is not on this machine')
def test_every_zaero_example_deck_reads_card_by_card():
    """Each deck of the ZAERO examples (pyNastran, BSD-3) splits into cards without error."""
    from aeroservo_sim.importers.zaero import read_bulk_file
    decks = [os.path.join(d, f) for d, _, fs in os.walk(ZAERO_EXAMPLES) for f in fs
             if f.endswith('.inp')]
    assert len(decks) >= 20
    for deck in decks:
        _, _, cards = read_bulk_file(deck)
        assert cards, deck
