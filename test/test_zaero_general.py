"""ZAERO decks in general: the surface spline (SPLINE1), panel lists (PANLST1/2/3), NLFLTR
tables of any breakpoints and one or two parameters, and the region names they give.
"""
import numpy as np
import pytest
from scipy.interpolate import RBFInterpolator

from aeroservo_sim.aero.splines import GridSet, surface_spline
from aeroservo_sim.importers.build import _region_names, _switches, _SBW_PARAMETERS
from aeroservo_sim.importers.bulk import BulkError, read_cards
from aeroservo_sim.importers.zaero import BASIC, _nlfltr, read_deck


def _grids(n, seed=0):
    rng = np.random.default_rng(seed)
    pos = np.c_[rng.uniform(0, 3, n), rng.uniform(0, 5, n), np.zeros(n)]
    return GridSet(list(range(1, n + 1)), pos, np.tile(np.eye(3), (n, 1, 1))), rng


def test_surface_spline_is_the_thin_plate_spline():
    # Harder & Desmarais's infinite plate: w = a0 + a1 x + a2 y + sum F_i r_i^2 ln r_i^2,
    # the thin-plate spline with a linear polynomial (scipy's RBFInterpolator, degree 1)
    g, rng = _grids(15)
    w = rng.normal(size=15)
    u = np.zeros(g.n_dof)
    u[2::6] = w                                      # T3 of each grid
    u[3::6] = rng.normal(size=15)                    # rotations do not enter
    pts = np.c_[rng.uniform(-1, 4, 30), rng.uniform(-1, 6, 30), np.zeros(30)]
    G = surface_spline(g, g.ids, BASIC, pts)
    ref = RBFInterpolator(g.positions[:, :2], w, kernel='thin_plate_spline', degree=1)(
        pts[:, :2])
    np.testing.assert_allclose(G[:, 2] @ u, ref, rtol=1e-9, atol=1e-9)
    assert np.all(G[:, :2] == 0.0)                   # along the plane's normal only
    # it interpolates the grids and holds any plane exactly
    np.testing.assert_allclose(surface_spline(g, g.ids, BASIC, g.positions)[:, 2] @ u, w,
                               atol=1e-10)
    u[2::6] = 1 + 2 * g.positions[:, 0] - 3 * g.positions[:, 1]
    np.testing.assert_allclose(G[:, 2] @ u, 1 + 2 * pts[:, 0] - 3 * pts[:, 1], atol=1e-10)


def test_surface_spline_refuses_grids_on_a_line():
    pos = np.c_[np.arange(4.0), 2 * np.arange(4.0), np.zeros(4)]
    g = GridSet([1, 2, 3, 4], pos, np.tile(np.eye(3), (4, 1, 1)))
    with pytest.raises(ValueError, match='do not span a plane'):
        surface_spline(g, g.ids, BASIC, pos)


DECK = '''BEGIN BULK
AEROZ   0       YES     NO      SLIN    IN      1.0     4.0     4.0
CAERO7  101     WING    0       4       4                               +CA1
+CA1    0.      0.      0.      1.0     0       0                       +CA2
+CA2    0.      3.      0.      1.0     0       0
PANLST1 11      101     105     109
PANLST2 12      101     101     THRU    103
PANLST3 13      WING
SET1    1       1       THRU    4
SPLINE1 7       WING            11      1       0.0
SPLINE1 8       WING            12      1       0.0
SPLINE2 9       WING    13      1       0.0
ENDDATA
'''


def test_panel_lists_select_box_ids(tmp_path):
    # CAERO7 101: 3 strips x 3 chordwise boxes, ids 101..109 chordwise first
    f = tmp_path / 'd.inp'
    f.write_text(DECK)
    deck = read_deck(str(f))
    s1, s2, s3 = deck.splines
    assert (s1.kind, s2.kind, s3.kind) == ('surface', 'surface', 'beam')
    # PANLST1 corners 105 (strip 1, box 1) and 109 (strip 2, box 2): the rectangle between
    assert s1.boxes == {'WING': {105, 106, 108, 109}}
    assert s2.boxes == {'WING': {101, 102, 103}}
    assert s3.boxes is None and s3.labels == ['WING']
    assert s1.grids == [1, 2, 3, 4] and s1.source == 'SPLINE1 (line 10)'


def test_panel_list_of_another_macroelement_names_the_card(tmp_path):
    f = tmp_path / 'd.inp'
    f.write_text(DECK.replace('PANLST2 12      101 ', 'PANLST2 12      201 '))
    with pytest.raises(BulkError, match=r'PANLST2 \(line 7\) field 3: MACROID 201 is not a '
                                        'CAERO7'):
        read_deck(str(f))


def _table(lines):
    return _nlfltr(read_cards(list(enumerate(lines, 1)), 'x.inp')[0])


# the freeplay example's NLFLTR 1 (nlfltr/case1/freeplay.inp): one parameter, the flap angle
# relative to the pitch angle, two switches at -/+0.037 rad
FREEPLAY = [
    'NLFLTR  1       0       101     1       0       33      1       1       +NL1',
    '+NL1    6       GRIDXR2 2       1.      GRIDXR2 1       -1.     NONE    +NL2',
    '+NL2    1                                                               +NL3',
    '+NL3    LINEAR  0.                                                      +NL4',
    '+NL4    -100.   101                                                     +NL5',
    '+NL5    -0.037  101                                                     +NL6',
    '+NL6    -0.037  111                                                     +NL7',
    '+NL7    +0.037  111                                                     +NL8',
    '+NL8    +0.037  100                                                     +NL9',
    '+NL9    +100.   100']
# the strut-braced wing's NLFLTR 10 (nlfltr/case2/strutwing.inp)
SBW = [
    'NLFLTR  10      0       101     1       10      33      1       1   ',
    '        4       FORCET1 1       1.                                 ',
    '        4       FORCET1 8001    1.                                ',
    '        LINEAR        0.+1.26+05+1.26+05+1.26+06                 ',
    '        0.           400     400     600     600                ',
    '        +2.10+06     400     400     600     600               ',
    '        +2.10+06     300     300     600     600              ',
    '        +2.10+07     300     300     600     600             ']


def test_one_parameter_table_with_two_switches():
    t = _table(FREEPLAY)
    assert t.parameters == [[('GRIDXR2', 2, 1.0), ('GRIDXR2', 1, -1.0)]]
    params = [('gridxr2_2_minus_gridxr2_1', None, 'angle')]
    switches, cells, nominal, kept = _switches(t, 'x.inp', params)
    assert switches == ((-0.037, 0.037),)
    assert cells == {(0,): 101, (1,): 111, (2,): 100}
    assert nominal == (1,)                      # beta = 0 lies in the freeplay gap
    names, labels = _region_names(t, cells, kept)
    assert names == {(0,): 'nlsysm101', (1,): 'nlsysm111', (2,): 'nlsysm100'}
    assert labels == ['gridxr2_2_minus_gridxr2_1']


def test_the_strut_braced_wing_keeps_the_seeds_names():
    t = _table(SBW)
    params = [(n, None, 'force') for n in _SBW_PARAMETERS]
    switches, cells, nominal, kept = _switches(t, 'x.inp', params)
    assert switches == ((2.1e6,), (1.26e5,))
    assert cells == {(0, 0): 400, (0, 1): 600, (1, 0): 300, (1, 1): 600}
    assert nominal == (0, 0)
    names, labels = _region_names(t, cells, kept)
    assert names == {(0, 0): 'nominal', (0, 1): 'strut_buckled', (1, 0): 'wing_buckled',
                     (1, 1): 'wing_and_strut_buckled'}
    assert labels == ['wing_axial_force', 'strut_axial_force']
    # the same table with other parameters: names from the NLSYSM ids (600 holds two cells)
    other = [('forcet1_2', None, 'force'), ('forcet1_9', None, 'force')]
    names, labels = _region_names(t, cells, _switches(t, 'x.inp', other)[3])
    assert names == {(0, 0): 'nlsysm400', (0, 1): 'nlsysm600_0_1', (1, 0): 'nlsysm300',
                     (1, 1): 'nlsysm600_1_1'}


def test_more_breakpoints_and_switches_in_two_parameters():
    lines = SBW[:3] + [
        '        LINEAR        0.     10.     10.     20.     20.     30.',
        '        0.           400     400     600     600     700     700',
        '        5.           400     400     600     600     700     700',
        '        5.           300     300     500     500     800     800',
        '        9.           300     300     500     500     800     800']
    t = _table(lines)
    params = [('a', None, 'force'), ('b', None, 'force')]
    switches, cells, nominal, _ = _switches(t, 'x.inp', params)
    assert switches == ((5.0,), (10.0, 20.0))
    assert cells == {(0, 0): 400, (0, 1): 600, (0, 2): 700, (1, 0): 300, (1, 1): 500,
                     (1, 2): 800}


def test_a_linear_blend_of_sub_systems_is_refused():
    lines = SBW[:4] + ['        0.           400     600     600     600',
                       '        +2.10+06     400     400     600     600',
                       '        +2.10+06     300     300     600     600',
                       '        +2.10+07     300     300     600     600']
    t = _table(lines)
    with pytest.raises(BulkError, match=r'NLFLTR 10: between two switches the table names '
                                        r'NLSYSM \[400, 600\]: a LINEAR blend'):
        _switches(t, 'x.inp', [('a', None, 'force'), ('b', None, 'force')])


def test_attach_moves_its_boxes_with_one_grid(tmp_path):
    f = tmp_path / 'd.inp'
    f.write_text(DECK.replace('SPLINE2 9       WING    13      1       0.0',
                              'ATTACH  9       WING    13      3'))
    s = read_deck(str(f)).splines[2]
    assert (s.kind, s.grids, s.boxes, s.source) == ('rigid', [3], None, 'ATTACH (line 12)')


def test_a_surface_spline_without_cp_lies_in_its_boxes_plane():
    # a vertical fin (the HA144 example's FIN: SPLINE1 without CP on grids of the xz plane)
    from aeroservo_sim.aero.dlm import boxes_from_macroelements
    from aeroservo_sim.importers.build import _box_plane
    from aeroservo_sim.importers.zaero import Macroelement
    fin = Macroelement(1, 'FIN', np.zeros(3), 2.0, np.array([1.0, 0.0, 3.0]), 1.0,
                       np.linspace(0, 1, 4), np.linspace(0, 1, 3))
    boxes = boxes_from_macroelements([fin])
    frame = _box_plane(boxes, np.ones(boxes.n, bool))
    np.testing.assert_allclose(abs(frame.axes[2] @ [0.0, 1.0, 0.0]), 1.0)
    np.testing.assert_allclose(frame.axes[0], [1.0, 0.0, 0.0], atol=1e-12)
    pos = np.array([[0.0, 0, 0], [2, 0, 0], [1, 0, 3], [2, 0, 3], [1, 0, 1.5]])
    g = GridSet([1, 2, 3, 4, 5], pos, np.tile(np.eye(3), (5, 1, 1)))
    u = np.zeros(g.n_dof)
    u[1::6] = 0.1 + 0.2 * pos[:, 0] - 0.3 * pos[:, 2]        # T2: normal to the fin
    G = surface_spline(g, g.ids, frame, boxes.collocation)
    x, z = boxes.collocation[:, 0], boxes.collocation[:, 2]
    np.testing.assert_allclose(G[:, 1] @ u, 0.1 + 0.2 * x - 0.3 * z, atol=1e-12)
