"""Nastran SOL 145 import (issue 23, items 3 and 4): the structure assembled and solved here,
the doublet-lattice Q_hh and the PK flutter, against MSC Nastran's own output for the BAH wing.

Reference: MSC Nastran 2008 (``MSC.NASTRAN 6/19/08``) run of ``bah_plane_qhh.bdf`` from the
pyNastran repository (models/aero/bah_plane/, commit 1d25a92442a76cd1b24bfd0bd4008644b79322b2,
BSD-3-Clause), vendored with its f06 and OP4 in ``examples/nastran_bah/`` (README there):
the REAL EIGENVALUES table of the f06 (page 17), subcase 2's FLUTTER SUMMARY (PK, M 0.2,
density ratio 1 of 1.225 kg/m^3), and the QHH matrices of ``OUTPUT4 QHH`` (30 complex 10 x 10
matrices: MKAERO1 card by card, Mach by Mach, k by k).
"""
import os
import re

import numpy as np
import pytest

from aeroservo_sim.cli import main
from aeroservo_sim.importers import sol145
from aeroservo_sim.importers.bulk import BulkError
from aeroservo_sim.importers.nastran import read_op4, read_op4_all
from aeroservo_sim.structure import fem
from aeroservo_sim.testing import SOURCE_ROOT

BAH = os.path.join(SOURCE_ROOT, 'examples', 'nastran_bah')
DECK = os.path.join(BAH, 'bah_plane_qhh.bdf')
OP4 = os.path.join(BAH, 'bah_plane_qhh.op4')
F06 = os.path.join(BAH, 'bah_plane_qhh.f06')

#: MSC's REAL EIGENVALUES (CYCLES column) of the 8 EIGR modes [Hz].
MSC_HZ = [1.643088e-08, 2.861679e-07, 2.454016, 3.753996, 8.702604, 9.002153, 14.50673,
          22.15914]


@pytest.fixture(scope='module')
def bah():
    return sol145.solve(DECK)


def _f06_point(subcase_mach, point):
    """Velocity, damping, frequency of one FLUTTER SUMMARY point (a mode's branch)."""
    lines = open(F06).read().splitlines()
    head = re.compile(rf'POINT =\s+{point}\s+MACH NUMBER =\s+{subcase_mach:.4f}')
    i = next(n for n, ln in enumerate(lines) if head.search(ln))
    rows = []
    for ln in lines[i + 4:]:
        parts = ln.split()
        if len(parts) != 7:
            break
        rows.append([float(p) for p in parts])
    return np.array(rows)[:, [2, 3, 4]]


# --- the structure, on problems with closed-form answers ---------------------------------

def _cantilever(n, coupled, offset=0.0):
    L, E, A, Iy = 2.0, 70e9, 1e-3, 1e-7
    grids = [fem.Grid(i + 1, np.array([L * i / n, 0.0, 0.0])) for i in range(n + 1)]
    w = np.array([0.0, 0.0, offset])
    beams = [fem.Beam(i + 1, i + 1, i + 2, np.array([0.0, 1.0, 0.0]), E, E / 2.6, A, Iy, Iy,
                      2 * Iy, wa=w, wb=w, rho=2700.0) for i in range(n)]
    s = fem.Structure(grids, beams=beams, spc=[(1, '123456')], coupled_mass=coupled)
    return s, L, E, A, Iy


def test_cantilever_bending_converges_to_euler_bernoulli():
    """First bending frequency (1.875104^2 / (2 pi)) sqrt(E I / (rho A L^4)) (e.g. Blevins,
    Formulas for Natural Frequency and Mode Shape, table 8-1): coupled mass within 0.01 % on
    20 elements, lumped within 0.5 %.
    """
    for coupled, tol in ((True, 1e-4), (False, 5e-3)):
        s, L, E, A, Iy = _cantilever(20, coupled)
        m = fem.modes(fem.assemble(s), 2)
        exact = 1.875104 ** 2 / (2 * np.pi) * np.sqrt(E * Iy / (2700.0 * A * L ** 4))
        np.testing.assert_allclose(m.frequency, [exact, exact], rtol=tol)
        np.testing.assert_allclose(m.mass, 1.0)


def test_offsets_carry_the_beam_rigidly():
    """A cantilever whose element runs at an offset of 0.3 m from its grids (both ends, the
    clamp through the offset too) is the same cantilever moved: the same frequencies; the
    grids then move by the rigid offset, u_grid = u_axis - theta x w: the axis (at +0.3 m in
    z) does not stretch, so the tip grid moves axially by -0.3 theta_y.
    """
    s0 = _cantilever(8, True)[0]
    s1 = _cantilever(8, True, offset=0.3)[0]
    f0 = fem.modes(fem.assemble(s0), 6).frequency
    m1 = fem.modes(fem.assemble(s1), 6)
    np.testing.assert_allclose(m1.frequency, f0, rtol=1e-9)
    shapes = m1.shapes.reshape(9, 6, -1)          # grid, component, mode
    for j in range(2):                            # the first bending pair (I1 = I2)
        tip = shapes[-1, :, j]
        assert abs(tip[4]) + abs(tip[5]) > 0.1
        np.testing.assert_allclose(tip[0], -0.3 * tip[4], atol=1e-9 * abs(tip).max())


def test_spring_mass_rigid_element_and_offset_inertia():
    """A CELAS2-like spring k on grid 1, a CONM2 at grid 2 held by an RBE2 to grid 1 at an
    offset: plunge omega^2 = k / m; the pitch about grid 1 with a rotational spring kr sees
    the inertia I_cg + m d^2.
    """
    k, kr, m, icg, d = 4.0e5, 3.0e6, 100.0, 20.0, 1.5
    grids = [fem.Grid(1, np.zeros(3)), fem.Grid(2, np.array([d, 0.0, 0.0]))]
    s = fem.Structure(grids, springs=[fem.Spring(1, k, (1, 3)), fem.Spring(2, kr, (1, 5))],
                      point_masses=[fem.PointMass(1, 2, m, inertia=np.diag([1.0, icg, 1.0]))],
                      rigids=[fem.Rigid(1, [(1, '123456')], [(2, '123456')])],
                      spc=[(1, '1246')])
    a = fem.assemble(s)
    w2 = np.sort(fem.modes(a).eigenvalue)
    # coupled 2x2: [[m, -m d], [-m d, I + m d^2]] with K = diag(k, kr) (z up, pitch +y)
    M = np.array([[m, -m * d], [-m * d, icg + m * d * d]])
    ref = np.sort(np.linalg.eigvals(np.linalg.solve(M, np.diag([k, kr]))).real)
    np.testing.assert_allclose(w2, ref, rtol=1e-10)


def test_rigid_chain_in_any_order_and_double_dependency_error():
    grids = [fem.Grid(i, np.array([float(i), 0.0, 0.0])) for i in (1, 2, 3)]
    chain = [fem.Rigid(2, [(2, '123456')], [(3, '123456')]),
             fem.Rigid(1, [(1, '123456')], [(2, '123456')])]
    s = fem.Structure(grids, springs=[fem.Spring(1, 10.0, (1, 3))],
                      point_masses=[fem.PointMass(1, 3, 2.0)], rigids=chain,
                      spc=[(1, '12456')])
    w2 = fem.modes(fem.assemble(s)).eigenvalue
    np.testing.assert_allclose(w2, [5.0], rtol=1e-12)
    s.rigids.append(fem.Rigid(3, [(1, '123456')], [(3, '3')], where='RBE2 (line 9)'))
    with pytest.raises(fem.StructureError, match='dependent in two rigid elements'):
        fem.assemble(s)


# --- the cards, on small decks with closed-form answers ------------------------------------

BEAM_DECK = """\
SOL 145
CEND
SPC = 1
METHOD = 10
BEGIN BULK
$ a cantilever of 10 CBEAMs along the y axis of a CORD1R system (x of basic rotated)
GRID    900             0.      0.      0.
GRID    901             0.      0.      1.
GRID    902             1.      0.      0.
CORD1R  5       900     901     902
GRID,1,5,0.,0.,0.
GRID,2,5,0.,0.2,0.
GRID,3,5,0.,0.4,0.
GRID,4,5,0.,0.6,0.
GRID,5,5,0.,0.8,0.
GRID,6,5,0.,1.0,0.
GRID,7,5,0.,1.2,0.
GRID,8,5,0.,1.4,0.
GRID,9,5,0.,1.6,0.
GRID,10,5,0.,1.8,0.
GRID,11,5,0.,2.0,0.
CBEAM,1,7,1,2,1.,0.,0.
CBEAM,2,7,2,3,1.,0.,0.
CBEAM,3,7,3,4,1.,0.,0.
CBEAM,4,7,4,5,1.,0.,0.
CBEAM,5,7,5,6,1.,0.,0.
CBEAM,6,7,6,7,1.,0.,0.
CBEAM,7,7,7,8,1.,0.,0.
CBEAM,8,7,8,9,1.,0.,0.
CBEAM,9,7,9,10,1.,0.,0.
CBEAM,10,7,10,11,1.,0.,0.
PBEAM,7,3,1.e-3,1.e-7,1.e-7,,2.e-7
MAT1,3,70.e9,,0.3,2700.
SPC1,1,123456,1
SPC1,1,123456,900,THRU,902
PARAM,COUPMASS,1
EIGRL,10,,,4
ENDDATA
"""

SPRING_DECK = """\
SOL 145
CEND
METHOD = 10
SUBCASE 1
  SPC = 100
BEGIN BULK
GRID    1               0.      0.      0.
GRID*   2                               1.              0.              *G2
*G2     0.
CROD    1       4       1       2
PROD    4       3       2.e-4
MAT1    3       70.e9           0.3
CONM2   5       2       -1      50.     1.      0.      0.
CELAS2  6       4.e5    2       2
CELAS1  7       8       2       3
PELAS   8       9.e5
CMASS1  9       10      2       3
PMASS   10      25.
CMASS2  11      5.      2       1       0
SPC     1       1       123456  0.      2       456     0.
SPC1    2       3       1
SPCADD  100     1       2
EIGR    10      LAN                             5
ENDDATA
"""


def test_cbeam_pbeam_cord1r_eigrl_deck(tmp_path):
    """Ten CBEAMs along the y axis of a CORD1R system (PBEAM: K1 = K2 = 1.0 by default, so
    Timoshenko), coupled mass (PARAM,COUPMASS,1), EIGRL: the first bending pair within
    0.02 % of Euler-Bernoulli (the shear flexibility of L / r = 200 lowers it by ~1e-4).
    """
    path = tmp_path / 'beam.bdf'
    path.write_text(BEAM_DECK)
    deck = sol145.read_deck(str(path))
    _, a, m = sol145.structural_modes(deck, deck.subcases[0])
    exact = 1.875104 ** 2 / (2 * np.pi) * np.sqrt(70e9 * 1e-7 / (2700.0 * 1e-3 * 2.0 ** 4))
    assert m.frequency.size == 4
    np.testing.assert_allclose(m.frequency[:2], exact, rtol=2e-4)
    assert m.frequency[0] < exact


def test_rod_springs_scalar_masses_spc_deck(tmp_path):
    """CROD / PROD / MAT1 axially, CELAS2 and CELAS1 / PELAS across, CONM2 (CID -1 at the
    grid itself), CMASS1 / PMASS and CMASS2 (grounded), SPC with SPC1 through SPCADD in a
    subcase, a large-field GRID*, EIGR: omega^2 = E A / (L m_x), k2 / m, k3 / (m + m3).
    """
    path = tmp_path / 'springs.bdf'
    path.write_text(SPRING_DECK)
    deck = sol145.read_deck(str(path))
    _, a, m = sol145.structural_modes(deck, deck.subcases[0])
    np.testing.assert_allclose(m.eigenvalue, sorted([4e5 / 50.0, 9e5 / 75.0,
                                                      70e9 * 2e-4 / 1.0 / 55.0]), rtol=1e-10)


# --- the BAH wing against MSC Nastran ----------------------------------------------------

def test_bah_eigenvalues_match_msc(bah):
    """Issue 23 asks 1 %; the measured difference is below 1e-6 relative (the same beam
    theory, the printed 7 digits): pinned at 1e-5 for the elastic modes.
    """
    f = bah.modes.frequency
    assert f.size == 8
    assert np.all(np.abs(f[:2]) < 1e-3)           # rigid plunge and pitch
    np.testing.assert_allclose(f[2:], MSC_HZ[2:], rtol=1e-5)
    np.testing.assert_allclose(bah.modes.mass, 1.0, rtol=1e-12)   # NORM=MASS as MSC's


def test_bah_subcase2_flutter_matches_msc(bah):
    """MSC: the 3.75 Hz branch crosses zero damping at 394.0 m/s, 3.178 Hz (linear between
    its 392.1 and 406.6 m/s points). Issue 23 asks 5 %; measured -0.19 % and +0.02 % (MSC's
    flutter basis has two residual vectors besides the 8 modes, LMODES 10): pinned at 1 %.
    """
    case = next(c for c in bah.cases if c.subcase == 2)
    assert case.mach == 0.2 and case.density == pytest.approx(1.225)
    assert case.result.modes[case.flutter_mode] == 3       # mode 4, 3.754 Hz
    assert case.flutter_speed == pytest.approx(394.0, rel=0.01)
    assert case.flutter_frequency == pytest.approx(3.178, rel=0.01)


def test_bah_subcase2_vg_of_every_elastic_branch(bah):
    """The whole V-g and V-f of modes 3 to 8 against the f06 (POINT 3 to 8 of subcase 2, 30
    velocities each). Measured largest differences: damping g 0.0022, 0.0045, 0, 0.0002,
    0.0015, 0.0004; frequency 0.63 %, 0.27 %, 0, 0.16 %, 0.30 %, 0.12 % (mode 3 at the
    highest speeds; MSC's basis has two residual vectors more). Pinned at 0.007 and 1 %.
    """
    case = next(c for c in bah.cases if c.subcase == 2)
    assert list(case.result.modes) == [2, 3, 4, 5, 6, 7]
    for j, point in enumerate(range(3, 9)):
        msc = _f06_point(0.2, point)
        np.testing.assert_allclose(case.velocities, msc[:, 0], rtol=1e-6)
        g = sol145.nastran_damping(case.result.damping[:, j])
        np.testing.assert_allclose(g, msc[:, 1], atol=7e-3, err_msg=f'mode {point}')
        np.testing.assert_allclose(case.result.frequency[:, j], msc[:, 2], rtol=1e-2,
                                   err_msg=f'mode {point}')


def test_bah_qhh_matches_msc_element_by_element(bah):
    """Q_hh of the 8 modes against MSC's OP4 at all 30 (Mach, k): elastic modes with a sign
    each, the rigid pair rotated by the orthogonal 2 x 2 that fits the elastic-rigid terms.
    Measured: largest element difference 1.5e-5 of the matrix's largest element (the OP4's
    10 digits and the same Rodden kernel); pinned at 1e-4.
    """
    cmp = sol145.compare_qhh(bah, OP4)
    assert len(cmp['points']) == 30
    assert cmp['elastic'] == [2, 3, 4, 5, 6, 7]
    assert cmp['worst'] < 1e-4 and cmp['elastic_worst'] < 1e-4
    r = cmp['rotation']
    np.testing.assert_allclose(r @ r.T, np.eye(2), atol=1e-12)


def test_bah_import_is_fast(bah):
    assert bah.timings['total'] < 60.0


# --- complex OP4 ------------------------------------------------------------------------

def test_complex_op4_written_by_hand(tmp_path):
    p = tmp_path / 'q.op4'
    p.write_text('       2       2       1       4QHH     1P,5E16.9\n'
                 '       1       1       4\n'
                 ' 1.000000000E+00-2.000000000E+00 3.000000000E+00 4.000000000E-01\n'
                 '       2       2       2\n'
                 '-5.000000000E+00 6.000000000E+00\n'
                 '       3       1       1\n'
                 ' 1.000000000E+00\n'
                 '       2       2       1       4QHH     1P,5E16.9\n'
                 '       1       1       2\n'
                 ' 7.000000000E+00 0.000000000E+00\n'
                 '       3       1       1\n'
                 ' 1.000000000E+00\n')
    mats = read_op4_all(str(p))
    assert len(mats) == 2
    np.testing.assert_array_equal(mats[0][0], [[1 - 2j, 0], [3 + 0.4j, -5 + 6j]])
    assert mats[1][0][0, 0] == 7
    q, name = read_op4(str(p))
    assert name == 'QHH' and q.dtype == complex
    p.write_text(p.read_text().replace('       1       1       4\n', '       1       1       3\n'))
    with pytest.raises(BulkError):
        read_op4_all(str(p))


# --- bad input: one line naming the card, its line and the file ---------------------------

def _deck_copy(tmp_path, edit=None, structure_edit=None):
    for f in os.listdir(BAH):
        if f.endswith(('.bdf', '.inc')):
            text = open(os.path.join(BAH, f)).read()
            if f == 'bah_plane_qhh.bdf' and edit:
                text = edit(text)
            if f == 'structure_bah.inc' and structure_edit:
                text = structure_edit(text)
            (tmp_path / f).write_text(text)
    return str(tmp_path / 'bah_plane_qhh.bdf')


def test_an_element_not_assembled_names_card_line_and_file(tmp_path, capsys):
    deck = _deck_copy(tmp_path, structure_edit=lambda t: t.replace(
        '$ BAR ELEMENTS\n', '$ BAR ELEMENTS\nCQUAD4,900,1,1,2,7,8\n'))
    code = main(['import-nastran', deck])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    line = open(tmp_path / 'structure_bah.inc').read().splitlines().index(
        'CQUAD4,900,1,1,2,7,8') + 1
    assert 'structure_bah.inc' in err[0] and f'CQUAD4 (line {line})' in err[0]
    assert 'does not assemble' in err[0] and 'Traceback' not in err[0]


def test_an_unreadable_include_names_the_include_card(tmp_path, capsys):
    deck = _deck_copy(tmp_path, edit=lambda t: t.replace("'aero_bah.inc'", "'nope.inc'"))
    code = main(['import-nastran', deck])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert 'bah_plane_qhh.bdf' in err[0] and 'INCLUDE (line ' in err[0] and 'nope.inc' in err[0]


def test_other_solution_sequences_and_methods_are_refused(tmp_path):
    with pytest.raises(BulkError, match=r'SOL \(line 3\).*SOL 101'):
        sol145.read_deck(_deck_copy(tmp_path, edit=lambda t: t.replace('SOL 145', 'SOL 101')))
    deck = _deck_copy(tmp_path, edit=lambda t: t.replace('FLUTTER, 502, PK', 'FLUTTER, 502, KE'))
    with pytest.raises(BulkError, match='FLUTTER.*KE is not supported'):
        sol145.solve(deck)


def test_cli_writes_summary_and_vg_plot(tmp_path, capsys):
    out = tmp_path / 'o'
    code = main(['import-nastran', DECK, '-o', str(out), '--op4', OP4])
    text = capsys.readouterr().out
    assert code == 0
    assert 'FLUTTER  SUMMARY' in text and 'mode 4 crosses zero damping at 393.' in text
    assert (out / 'bah_plane_qhh_vg.png').stat().st_size > 10000
    assert 'KFREQ' in (out / 'bah_plane_qhh_flutter.txt').read_text()
    arrays = np.load(out / 'bah_plane_qhh_modal.npz')
    assert arrays['Qhh_M0.2'].shape == (15, 8, 8)
    # the model file the rest of the package takes: the p-k on its table is the import's
    from aeroservo_sim.analysis.pk import pk_flutter
    from aeroservo_sim.model.schema import load_model
    model = load_model(str(out / 'bah_plane_qhh.yaml'))
    assert [c.name for c in model.coordinates] == ['mode1', 'mode2', 'mode3', 'mode4',
                                                   'mode6', 'mode7', 'mode8']   # 5: in-plane
    res = pk_flutter(model, 0, np.linspace(30.0, 450.0, 30))
    assert res.flutter_speed == pytest.approx(393.25, rel=1e-3)


def test_spline1_carries_rigid_motion_as_spline2_does(tmp_path):
    """The BAH wing's SPLINE2 replaced by a SPLINE1 (infinite-plate spline) on all 16 wing
    grids: both reproduce a rigid-body motion exactly, so the normal displacement, its value
    at the collocation points and its slope of the two rigid modes agree to round-off (the
    elastic ones differ: a plate through the grids is not a beam; no MSC answer for it).
    """
    from aeroservo_sim.aero import splines
    deck2 = _deck_copy(tmp_path)
    (tmp_path / 'interface_bah.inc').write_text(
        open(os.path.join(BAH, 'interface_bah.inc')).read().replace(
            'SPLINE2,801,601,601,800,1001,0.,1.,0,+SPL100\n+SPL100,0.,0.,,BOTH',
            'SPLINE1,801,601,601,800,1003\nSET1,1003,1,THRU,16'))
    out = []
    for path in (DECK, deck2):
        d = sol145.read_deck(path)
        s, a, m = sol145.structural_modes(d, d.subcases[0])
        systems, grids, _ = sol145.coordinate_systems(d)
        gs = splines.GridSet(a.ids, [grids[i] for i in a.ids],
                             [g.axes for g in sorted(s.grids, key=lambda g: g.id)])
        am = sol145.aero_model(d, systems)
        ops, unsplined, _ = sol145.spline_operator(d, am, gs, systems)
        assert not unsplined
        out.append((splines.normal_operators(am.boxes, ops), m.shapes[:, :2]))
    (h2, rigid), (h1, _) = out
    for a, b in zip(h2, h1):
        np.testing.assert_allclose(b @ rigid, a @ rigid, atol=1e-10 * np.abs(a @ rigid).max())


# --- the model file in the time domain: the Roger fit of a free aircraft -----------------

@pytest.fixture(scope='module')
def bah_model(bah, tmp_path_factory):
    from aeroservo_sim.model.schema import load_model
    folder = tmp_path_factory.mktemp('bah_model')
    return load_model(sol145.write_model(bah, str(folder)))


def test_bah_model_state_space_flutter_matches_pk_and_msc(bah_model):
    """The state space of the written model (Roger, 4 lags over k <= 0.5, A0 = Q(0), slope at
    k = 0.001 exact) against the p-k on its tables (the 41-point verification grid) and MSC's
    394.0 m/s, 3.178 Hz (f06, subcase 2). Measured: 398.6 m/s, 3.171 Hz against the p-k's
    393.3 m/s, 3.179 Hz (+1.3 %, -0.3 %) and MSC's (+1.2 %, -0.2 %); before the fix 62.7 m/s,
    2.37 Hz, and a real root unstable from the first speed. Pinned: 2 % (the ``flutter``
    command's agreement limit) against the p-k, 5 % (issue 23) against MSC; nothing unstable
    below it on 5 to 450 m/s (the first instability is the flutter itself).
    """
    from aeroservo_sim.analysis.flutter import flutter_analysis
    from aeroservo_sim.analysis.pk import pk_flutter
    speeds = np.linspace(5.0, 450.0, 179)
    fr = flutter_analysis(bah_model, speeds)[0]
    pk = pk_flutter(bah_model, 0, np.linspace(30.0, 450.0, 30))
    assert fr.kind == 'flutter' and fr.oscillatory_speed == fr.flutter_speed
    assert fr.flutter_speed == pytest.approx(pk.flutter_speed, rel=0.02)
    assert fr.flutter_frequency == pytest.approx(pk.flutter_frequency, rel=0.02)
    assert fr.flutter_speed == pytest.approx(394.0, rel=0.05)
    assert fr.flutter_frequency == pytest.approx(3.178, rel=0.05)


def test_bah_model_rigid_body_roots_are_a_double_zero_and_the_short_period(bah_model):
    """At 200 m/s: every root in the closed left half-plane; the two slowest a double zero
    (no gravity in the model: altitude, and a climb along the flight path at constant pitch
    attitude, give no force), measured -6e-10 and -4.9e-4 rad/s (p = s b / U ~ -5e-6: the
    O(k^2) left of the slope fitted at k = 0.001; MSC's PK has +0.0087 1/s at 30 m/s, POINT 1),
    pinned below 2e-3 rad/s and not growing; the short period stable and
    heavily damped, p = s b / U = -0.038 +- 0.040i at 30 m/s in the fit's state space (MSC's PK
    POINT 2 at 30 m/s: s = -0.645 +- 0.564i, p = -0.043 +- 0.038i). Before the fix two real
    roots at p = +0.18 and +0.09 at every speed.
    """
    from aeroservo_sim.analysis.flutter import eigenvalues
    b = bah_model.aero.reference_length
    lam = eigenvalues(bah_model, 200.0, 0)
    assert lam.real.max() < 1e-6
    slow = lam[np.argsort(np.abs(lam))]
    assert np.abs(slow[:2]).max() < 2e-3 and slow[:2].real.max() < 1e-6
    lam30 = eigenvalues(bah_model, 30.0, 0) * b / 30.0
    sp = lam30[(np.abs(lam30.imag) > 0.02) & (np.abs(lam30.imag) < 0.06)]
    assert sp.size == 2
    np.testing.assert_allclose(sp[0].real, -0.043, atol=0.006)
    np.testing.assert_allclose(abs(sp[0].imag), 0.038, atol=0.006)


def test_bah_model_fit_is_verified_between_its_points(bah_model):
    """The dense-grid verification the model file carries (41 k over 0 to 10): within the
    fitted range (k <= 0.5) the per-k matrix-norm error is below 1 % (measured 0.56 %);
    beyond it the fit is not the forces (the warning says so: the high-k range is where the
    structural modes sit at low airspeed, where the dynamic pressure is small).
    """
    rep = bah_model.aero.verification['Qhh']
    k = rep.k
    assert k.size == 41 and k[0] == 0.0 and k[-1] == pytest.approx(10.0)
    assert rep.norm_error[k <= 0.5].max() < 0.01
    assert not rep.ok and rep.bad_ranges[0][0] > 0.5


def test_bah_model_simulates_stably_at_200_m_s(bah_model):
    """``simulate`` at 200 m/s (half the flutter speed) from the first two elastic modes
    displaced: the elastic coordinates decay (measured: to 10 % in 3 s), the rates stay
    bounded; the rigid plunge drifts at most linearly (the double zero: a climb along the
    flight path, no gravity in the model).
    """
    from aeroservo_sim.engine.simulate import simulate
    r = simulate(bah_model, 200.0, 3.0, dt=1e-3, initial={'mode3': 0.1, 'mode4': 0.1})
    assert r.status == 'ok'
    n = bah_model.n
    x, t = r.x, r.t
    late, early = t >= 2.5, t <= 0.5
    assert np.abs(x[late, 2:n]).max() < 0.3 * 0.1
    assert np.abs(x[late, n:2 * n]).max() <= 1.5 * np.abs(x[early, n:2 * n]).max()
