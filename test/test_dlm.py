"""Doublet-lattice aerodynamics and splines against published values and properties."""
import copy
import os
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip('panelaero')

from aeroservo_sim.aero.dlm import aic, boxes_from_macroelements, rectangular_wing  # noqa: E402
from aeroservo_sim.aero.gaf import generalized_forces, gust_column  # noqa: E402
from aeroservo_sim.aero.splines import GridSet, beam_spline, rigid_spline  # noqa: E402
from aeroservo_sim.aero.theodorsen import theodorsen_function  # noqa: E402
from aeroservo_sim.analysis.flutter import flutter_point  # noqa: E402
from aeroservo_sim.importers.zaero import read_deck  # noqa: E402
from aeroservo_sim.model.schema import model_from_dict  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONNER_DECK = os.path.join(ROOT, 'test', 'data', 'zaero_nlfltr', 'case1_conner_freeplay',
                           'freeplay.inp')


def lift_slope(ar, n_span, n_chord, mach=0.0):
    boxes = rectangular_wing(ar / 2, 1.0, n_span, n_chord)
    Q = aic(boxes, mach, [0.0], 0.5)[0]
    return float((boxes.area @ (Q @ np.ones(boxes.n))).real / boxes.area.sum())


def test_rectangular_wing_lift_slope_aspect_ratio_2():
    # Converged lifting-surface value for the flat rectangular wing of aspect ratio 2 at
    # M = 0: C_L_alpha = 2.474 per rad (kernel-function result, R. T. Medan, NASA TM
    # X-62,327, 1974; vortex-lattice results converge to it). The lattice converges as 1/N,
    # so the Richardson extrapolation of a 10 x 5 and a 20 x 10 lattice is compared (measured
    # 2.476, +0.07 %); the 20 x 10 lattice alone gives 2.525 (+2 %).
    coarse, fine = lift_slope(2.0, 10, 5), lift_slope(2.0, 20, 10)
    assert fine == pytest.approx(2.474, rel=0.025)
    assert 2 * fine - coarse == pytest.approx(2.474, rel=0.005)
    assert coarse > fine > 2.474               # monotone convergence from above


def test_prandtl_glauert_trend():
    # compressibility raises the lift slope; for AR = 2 far less than 1/beta (M = 0.5:
    # 1/beta = 1.155): the Prandtl-Glauert similarity gives C_La(M) = C_La(A beta, 0)/beta
    lo, hi = lift_slope(2.0, 10, 5), lift_slope(2.0, 10, 5, mach=0.5)
    beta = np.sqrt(1 - 0.25)
    assert hi > lo
    assert hi == pytest.approx(lift_slope(2.0 * beta, 10, 5) / beta, rel=0.01)


def test_symmetric_half_model_equals_the_full_span():
    half = rectangular_wing(1.5, 1.0, 6, 4)
    c = rectangular_wing(3.0, 1.0, 12, 4).corners.copy()
    c[:, :, 1] -= 1.5
    full = boxes_from_macroelements([SimpleNamespace(
        label='W', root=np.array([0, -1.5, 0.0]), root_chord=1.0,
        tip=np.array([0, 1.5, 0.0]), tip_chord=1.0, span_fractions=np.linspace(0, 1, 13),
        chord_fractions=np.linspace(0, 1, 5))])
    k = [0.0, 0.7]
    Qh = aic(half, 0.3, k, 0.5, symmetric=True)
    Qf = aic(full, 0.3, k, 0.5, symmetric=False)
    right = full.collocation[:, 1] > 0
    for i in range(2):
        cp_half = Qh[i] @ np.ones(half.n)
        cp_full = (Qf[i] @ np.ones(full.n))[right]
        np.testing.assert_allclose(np.sort_complex(cp_half), np.sort_complex(cp_full),
                                   rtol=1e-9, atol=1e-12)


def test_row_engine_matches_panelaero():
    # the half model's rows with cached geometry (aic's default) against panelaero's
    # calc_Qjjs on the full span; a swept wing with a dihedral strut below it exercises the
    # planar, near and far nonplanar branches of the kernel
    wing = SimpleNamespace(label='W', root=np.zeros(3), root_chord=2.0,
                           tip=np.array([1.5, 4.0, 0.3]), tip_chord=1.0,
                           span_fractions=np.linspace(0, 1, 7),
                           chord_fractions=np.linspace(0, 1, 4))
    strut = SimpleNamespace(label='S', root=np.array([0.5, 0.0, -1.0]), root_chord=0.5,
                            tip=np.array([0.8, 2.0, -0.05]), tip_chord=0.5,
                            span_fractions=np.linspace(0, 1, 5), chord_fractions=[0, 0.5, 1])
    boxes = boxes_from_macroelements([wing, strut])
    k = [0.0, 0.05, 0.4, 2.0]
    rows = aic(boxes, 0.53, k, 1.0)
    ref = aic(boxes, 0.53, k, 1.0, engine='panelaero')
    for i in range(len(k)):
        np.testing.assert_allclose(rows[i], ref[i], rtol=0, atol=1e-11 * np.abs(ref[i]).max())
    with pytest.raises(ValueError, match='engine'):
        aic(boxes, 0.53, k, 1.0, engine='fast')


def _conner_tables(n_chord_points, k):
    """DLM forces of the Conner section from the case1 deck geometry (CAERO7 of 13 strips up
    to 100 m span, pressures kept on the 0.1 m root strip only, as its CPFACT cards do), with
    the chordwise division replaced by ``n_chord_points``.
    """
    deck = read_deck(CONNER_DECK)
    mac = copy.copy(deck.macroelements[0])
    mac.chord_fractions = np.linspace(0, 1, n_chord_points)
    boxes = boxes_from_macroelements([mac])
    b, xea, xh = 0.127, -0.0635, 0.0635          # a = -0.5, hinge c = 0.5 (the deck's LE -b)

    def fields(p):                               # h down, alpha nose up, beta TE down
        x = p[:, 0]
        return (np.stack([-np.ones_like(x), -(x - xea), -(x - xh) * (x > xh)], 1),
                np.stack([0 * x, -np.ones_like(x), -1.0 * (x > xh)], 1))
    Hl, _ = fields(boxes.load)
    Hc, Dc = fields(boxes.collocation)
    w = np.where(boxes.strip == 0, 1.0 / 0.1, 0.0)       # per unit span of the root strip
    Q = aic(boxes, 0.0, k, b)
    return (generalized_forces(Q, k, b, boxes, Hl, Hc, Dc, np.eye(3), w),
            gust_column(Q, k, b, boxes, Hl, np.eye(3), x0=0.0, weights=w))


K_CONNER = np.array([0.0, 0.05, 0.1, 0.2, 0.35, 0.6, 1.0])


@pytest.fixture(scope='module')
def conner_dlm():
    return _conner_tables(13, K_CONNER)


def _flutter_with(conner, Qhh, Qhg, tmp_path):
    np.savez(tmp_path / 'dlm.npz', k=K_CONNER, Qhh=Qhh, Qhg=Qhg)
    raw = copy.deepcopy(conner.raw)
    raw['aerodynamics'] = {'type': 'tabulated', 'file': 'dlm.npz', 'reference_length': 0.127,
                           'rfa': {'lag_roots': [0.05, 0.2, 0.6, 1.5]}}
    m = model_from_dict(raw, str(tmp_path / 'm.yaml'), str(tmp_path))
    return flutter_point(m, m.nominal_region, np.arange(10.0, 35.0, 0.5))


def test_conner_dlm_flutter_approaches_theodorsen(conner, conner_dlm, tmp_path):
    # The project's Theodorsen flutter of the Conner section: 23.83 m/s, 6.15 Hz (README;
    # the seed's U_F = 23.9 m/s). With the deck's high-aspect-ratio wing at M = 0 and 12
    # chordwise boxes the DLM gives 23.97 m/s (+0.6 %), 6.38 Hz (+3.6 %); 40 boxes (the
    # deck's own division, test below): 23.89 m/s, 6.36 Hz.
    u0, f0, _ = flutter_point(conner, conner.nominal_region, np.arange(10.0, 35.0, 0.5))
    u, f, kind = _flutter_with(conner, *conner_dlm, tmp_path)
    assert kind == 'flutter'
    assert u == pytest.approx(u0, rel=0.02)
    assert f == pytest.approx(f0, rel=0.05)


def test_conner_dlm_steady_terms_are_2d(conner_dlm):
    # k = 0: lift slope 2 pi per unit span (Q_h,alpha = -2 pi * 2b ... per q), thin airfoil
    Qhh, _ = conner_dlm
    b = 0.127
    assert Qhh[0, 0, 1].real == pytest.approx(-2 * np.pi * 2 * b, rel=0.01)
    # pitch moment about the quarter chord vanishes in steady flow (thin-airfoil theory)
    assert abs(Qhh[0, 1, 1].real) < 1e-3 * abs(Qhh[0, 0, 1].real) * b


def test_conner_dlm_gust_column_against_sears(conner_dlm):
    # Sears' function S(k) for a sinusoidal gust referenced at mid-chord:
    # lift = 2 pi rho U b w_g S(k), so Q_hG (force down per q and w_g/U) = -4 pi b S(k).
    # The seed's Fig. 5 compares ZONA6 with it. Measured DLM / Sears: 1.000 at k = 0,
    # 1.009 at 0.05, 1.019 at 0.1, 1.04 at 0.2, 1.07 at 0.35, 1.11 at 0.6, 1.16 at 1.0.
    from scipy.special import jv
    _, Qhg = conner_dlm
    k = K_CONNER
    S = (jv(0, k) - 1j * jv(1, k)) * theodorsen_function(k) + 1j * jv(1, k)
    ratio = Qhg[:, 0, 0] / (-4 * np.pi * 0.127 * S)
    low = k <= 0.2
    np.testing.assert_allclose(np.abs(ratio[low]), 1.0, atol=0.05)
    assert np.all(np.abs(ratio) < 1.2)


@pytest.mark.slow
def test_conner_dlm_with_the_decks_40_chordwise_boxes(conner, tmp_path):
    # the deck's own NCHORD = 41 (40 boxes, hinge on a box edge): 23.89 m/s, 6.36 Hz
    u0, f0, _ = flutter_point(conner, conner.nominal_region, np.arange(10.0, 35.0, 0.5))
    u, f, _ = _flutter_with(conner, *_conner_tables(41, K_CONNER), tmp_path)
    assert u == pytest.approx(u0, rel=0.02) and f == pytest.approx(f0, rel=0.05)


# -- splines ---------------------------------------------------------------------------
def _beam_grids(rng):
    """Grids along a swept line, with random displacement systems."""
    n = 6
    pos = np.column_stack([np.linspace(0, 5, n), np.linspace(0, 10, n), 0.1 * rng.random(n)])
    axes = []
    for _ in range(n):
        q, _r = np.linalg.qr(rng.normal(size=(3, 3)))
        axes.append(q.T * np.sign(np.linalg.det(q)))
    return GridSet(list(range(1, n + 1)), pos, np.array(axes))


def _frame(sweep=np.arctan2(1.0, 2.0)):
    """Spline system: y axis along the swept beam line of :func:`_beam_grids`."""
    c, s = np.cos(sweep), np.sin(sweep)
    return SimpleNamespace(origin=np.zeros(3),
                           axes=np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]))


def _rigid_field(grids, t, r, c):
    u = np.zeros(grids.n_dof)
    for i in range(len(grids.ids)):
        d = grids.positions[i] - c
        trans = t + np.cross(r, d)
        u[6 * i:6 * i + 3] = grids.axes[i] @ trans      # into the grid's displacement system
        u[6 * i + 3:6 * i + 6] = grids.axes[i] @ r
    return u


def test_splines_reproduce_rigid_body_motion_exactly():
    rng = np.random.default_rng(7)
    grids = _beam_grids(rng)
    frame = _frame()
    pts = np.column_stack([rng.uniform(-2, 7, 40), rng.uniform(0, 10, 40), np.zeros(40)])
    t, r, c = rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.01, np.array([1.0, 2.0, 0.0])
    u = _rigid_field(grids, t, r, c)
    exact = t + np.cross(r, pts - c)
    G = beam_spline(grids, grids.ids, frame, pts)          # normal (frame z) component only
    np.testing.assert_allclose(np.einsum('mkd,d->mk', G, u)[:, 2], exact[:, 2], atol=1e-12)
    R = rigid_spline(grids, grids.ids, pts)
    np.testing.assert_allclose(np.einsum('mkd,d->mk', R, u), exact, atol=1e-12)


def test_beam_spline_interpolates_the_grids():
    rng = np.random.default_rng(3)
    grids = _beam_grids(rng)
    frame = _frame()
    u = rng.normal(size=grids.n_dof)                      # any (non-rigid) deformation
    G = beam_spline(grids, grids.ids, frame, grids.positions)
    w_grid = np.array([frame.axes[2] @ (grids.basic_operator(g) @ u)[:3] for g in grids.ids])
    np.testing.assert_allclose(np.einsum('mkd,d->mk', G, u) @ frame.axes[2], w_grid,
                               atol=1e-12)
