"""Doublet-lattice aerodynamics on wing macroelements (boxes, AIC matrices), via ``panelaero``.

Each CAERO7 macroelement is divided into boxes (spanwise strips x chordwise boxes). A box
carries a horseshoe / doublet line on its quarter chord, its load point at the middle of the
quarter-chord line and its collocation (downwash) point at the middle of the three-quarter
chord line. The aerodynamic influence matrix relates the pressure coefficient jump of every
box to the normalwash at every collocation point:

    Cp = Q_jj(M, k) w,       w_j = -(dh_j/dx + i (omega / U) h_j)

with h the displacement along the box normal N (so that a box pitched nose up by alpha has
w = +alpha and a positive Cp: a force q Cp A along +N). The steady part is the vortex lattice,
the oscillatory increment Rodden's doublet-lattice kernel with the parabolic approximation,
both from DLR's ``panelaero`` (Voss, 2020), whose reduced frequency is omega / U in 1/length,
not omega b / U: :func:`aic` takes ``k`` in the model's convention and a reference length.

Symmetry about the xz plane (ZAERO's XZSYM = YES, Nastran's symmetric half model) is done
here, not in panelaero: the mirror image of every box is built explicitly, ordered so that its
normal is the mirror of the original's, and for symmetric motion (equal normalwash on a box
and its image) the half-model matrix is ``Q_RR + Q_RL``.

References
----------
E. Albano and W. P. Rodden, "A Doublet-Lattice Method for Calculating Lift Distributions on
Oscillating Surfaces in Subsonic Flows", AIAA J. 7(2), 1969.
W. P. Rodden, J. P. Giesing and T. P. Kalman, "Refinement of the Nonplanar Aspects of the
Subsonic Doublet-Lattice Lifting Surface Method", J. Aircraft 9(1), 1972.
A. Voss, panelaero (DLR), https://github.com/DLR-AE/PanelAero.
"""
import logging
from dataclasses import dataclass

import numpy as np

__all__ = ['Boxes', 'boxes_from_macroelements', 'aic', 'rectangular_wing', 'HAVE_PANELAERO']

try:
    from panelaero import DLM as _DLM
    HAVE_PANELAERO = True
except ImportError:       # optional: the shipped models carry their tabulated forces
    _DLM = None
    HAVE_PANELAERO = False


@dataclass
class Boxes:
    """Aerodynamic boxes, in one consistent length unit.

    Attributes
    ----------
    corners : ndarray (n, 4, 3)
        Leading edge inboard, trailing edge inboard, trailing edge outboard, leading edge
        outboard.
    load : ndarray (n, 3)
        Load points (middle of the quarter-chord line).
    collocation : ndarray (n, 3)
        Downwash points (middle of the three-quarter-chord line).
    normal : ndarray (n, 3)
        Unit normals.
    area, chord : ndarray (n,)
    label : ndarray (n,) of str
        The macroelement each box belongs to.
    strip : ndarray (n,) of int
        Spanwise strip index within its macroelement.
    """

    corners: np.ndarray
    load: np.ndarray
    collocation: np.ndarray
    normal: np.ndarray
    area: np.ndarray
    chord: np.ndarray
    label: np.ndarray
    strip: np.ndarray

    @property
    def n(self):
        return self.area.size

    def select(self, labels):
        return np.isin(self.label, list(labels))

    def mirrored(self):
        """The mirror images in y, ordered so that the normals are mirrored too."""
        c = self.corners.copy()
        c[:, :, 1] *= -1.0
        c = c[:, [3, 2, 1, 0], :]         # swap inboard and outboard edges
        out = _from_corners(c, self.label, self.strip)
        return out

    def aerogrid(self):
        """The dictionary panelaero expects."""
        c = self.corners
        p1 = c[:, 0] + 0.25 * (c[:, 1] - c[:, 0])
        p3 = c[:, 3] + 0.25 * (c[:, 2] - c[:, 3])
        return {'offset_j': self.collocation.copy(), 'offset_l': 0.5 * (p1 + p3),
                'offset_k': self.load.copy(), 'offset_P1': p1, 'offset_P3': p3,
                'N': self.normal.copy(), 'A': self.area.copy(), 'l': self.chord.copy(),
                'n': self.n}


def _from_corners(c, label, strip):
    p1 = c[:, 0] + 0.25 * (c[:, 1] - c[:, 0])
    p3 = c[:, 3] + 0.25 * (c[:, 2] - c[:, 3])
    q1 = c[:, 0] + 0.75 * (c[:, 1] - c[:, 0])
    q3 = c[:, 3] + 0.75 * (c[:, 2] - c[:, 3])
    cross = np.cross(c[:, 2] - c[:, 0], c[:, 3] - c[:, 1])
    norm = np.linalg.norm(cross, axis=1)
    if np.any(norm <= 0):
        raise ValueError('degenerate aerodynamic box (zero area)')
    chord = 0.5 * (np.linalg.norm(c[:, 1] - c[:, 0], axis=1)
                   + np.linalg.norm(c[:, 2] - c[:, 3], axis=1))
    return Boxes(c, 0.5 * (p1 + p3), 0.5 * (q1 + q3), cross / norm[:, None], 0.5 * norm, chord,
                 np.asarray(label), np.asarray(strip))


def boxes_from_macroelements(macroelements):
    """Boxes of CAERO7-like macroelements (``root``, ``root_chord``, ``tip``, ``tip_chord``,
    ``span_fractions``, ``chord_fractions``, ``label``; chords along +x), box order: strip by
    strip from the root, leading edge to trailing edge within a strip (ZAERO's order).
    """
    corners, labels, strips = [], [], []
    for m in macroelements:
        eta = np.asarray(m.span_fractions, float)
        xi = np.asarray(m.chord_fractions, float)
        for s in range(eta.size - 1):
            le = [m.root + e * (m.tip - m.root) for e in eta[s:s + 2]]
            ch = [m.root_chord + e * (m.tip_chord - m.root_chord) for e in eta[s:s + 2]]
            for c in range(xi.size - 1):
                pin = [le[0] + np.array([f * ch[0], 0, 0]) for f in xi[c:c + 2]]
                pout = [le[1] + np.array([f * ch[1], 0, 0]) for f in xi[c:c + 2]]
                corners.append([pin[0], pin[1], pout[1], pout[0]])
                labels.append(m.label)
                strips.append(s)
    return _from_corners(np.array(corners, float), labels, strips)


def aic(boxes, mach, k, reference_length, symmetric=True, engine='rows'):
    """Pressure-coefficient influence matrices Q_jj at reduced frequencies k.

    Parameters
    ----------
    boxes : Boxes
    mach : float
        Mach number (< 1).
    k : array_like
        Reduced frequencies ``omega * reference_length / U`` (>= 0).
    reference_length : float
        The length that makes k dimensionless (ZAERO: REFC / 2), in the boxes' unit.
    symmetric : bool
        Half model with its mirror image (symmetric motion) if True.
    engine : {'rows', 'panelaero'}
        How a symmetric half model is solved. ``'panelaero'``: panelaero's ``calc_Qjjs`` on
        the full span (2n boxes), then ``Q_RR + Q_RL`` of the inverse. ``'rows'`` (default):
        the same kernel (panelaero's ``kernelfunction``, parabolic, Laschka's integrals) for
        the n receiving points of the half only, the geometry computed once for all k, and
        ``Q = -(A_RR + A_RL)^-1`` (n x n): a mirror-symmetric span has
        ``A = [[A_RR, A_RL], [A_RL, A_RR]]``, whose inverse has the same structure, so for
        equal normalwash on a box and its image the two are the same matrices (to
        round-off; the suite checks it against panelaero), two to three times faster.
        Without symmetry both are panelaero's.

    Returns
    -------
    ndarray (len(k), n, n) complex
    """
    if not HAVE_PANELAERO:
        raise ImportError('the doublet-lattice method needs panelaero (pip install panelaero)')
    if not 0 <= mach < 1:
        raise ValueError(f'the doublet-lattice method is subsonic: Mach must be in [0, 1), '
                         f'got {mach}')
    k = np.atleast_1d(np.asarray(k, float))
    n = boxes.n
    full = boxes
    if symmetric:
        m = boxes.mirrored()
        full = Boxes(np.concatenate([boxes.corners, m.corners]),
                     np.concatenate([boxes.load, m.load]),
                     np.concatenate([boxes.collocation, m.collocation]),
                     np.concatenate([boxes.normal, m.normal]),
                     np.concatenate([boxes.area, m.area]),
                     np.concatenate([boxes.chord, m.chord]),
                     np.concatenate([boxes.label, m.label]),
                     np.concatenate([boxes.strip, m.strip]))
    if engine not in ('rows', 'panelaero'):
        raise ValueError(f"engine must be 'rows' or 'panelaero', got {engine!r}")
    grid = full.aerogrid()
    level = logging.getLogger().level
    logging.getLogger().setLevel(logging.ERROR)   # panelaero warns on every mirrored box
    try:
        with np.errstate(all='ignore'):
            if symmetric and engine == 'rows':
                Q = _symmetric_rows(grid, n, float(mach), k / float(reference_length))
            else:
                Q = _DLM.calc_Qjjs(grid, [float(mach)], k / float(reference_length))[0]
                if symmetric:
                    Q = Q[:, :n, :n] + Q[:, :n, n:]
    finally:
        logging.getLogger().setLevel(level)
    if not np.all(np.isfinite(Q)):
        raise ValueError('the doublet-lattice AIC has non-finite entries (boxes overlap?)')
    return Q


def _symmetric_rows(grid, n, mach, k):
    """Q_jj of the half model (the first ``n`` of the ``2 n`` boxes of ``grid``, the rest
    their mirror images) at panelaero's reduced frequencies ``k`` (omega / U).

    panelaero's ``calc_Ajj`` (parabolic) restricted to the receiving points of the half,
    with everything that does not depend on k (box geometry, the planar and nonplanar
    conditions, the parabolic F and alpha) computed once; the oscillatory kernel is
    panelaero's own ``kernelfunction``. Steady part: panelaero's vortex lattice.
    """
    from panelaero import VLM
    import copy
    steady = VLM.calc_Ajj(aerogrid=copy.deepcopy(grid), Ma=mach)[0][:n]      # (n, 2n)
    g = _KernelGeometry(grid, n)
    out = np.empty((k.size, n, n), complex)
    for i, ki in enumerate(k):
        A = steady + (g.oscillatory(ki, mach) if ki != 0.0 else 0.0)
        out[i] = -np.linalg.inv(A[:, :n] + A[:, n:])
    return out


class _KernelGeometry:
    """The k-independent part of panelaero's ``DLM.calc_Ajj`` (parabolic) for the receiving
    points ``0 .. rows - 1`` against every sending box (Rodden, Giesing and Kalman 1972; the
    formulas and their conditions are panelaero's, line by line).
    """

    def __init__(self, grid, rows):
        Pr = grid['offset_j'][:rows]
        Pm, Pp, Ps = grid['offset_P1'], grid['offset_P3'], grid['offset_l']
        half = 0.5 * ((Pp[:, 2] - Pm[:, 2]) ** 2.0 + (Pp[:, 1] - Pm[:, 1]) ** 2.0) ** 0.5
        e = np.repeat(np.abs(half)[None, :], rows, axis=0)
        e2 = e ** 2.0
        self.chord = np.repeat(np.asarray(grid['l'], float)[None, :], rows, axis=0)
        xsr = Pr[:, 0][:, None] - Ps[:, 0][None, :]
        ysr = Pr[:, 1][:, None] - Ps[:, 1][None, :]
        zsr = Pr[:, 2][:, None] - Ps[:, 2][None, :]
        sinG = (Pp[:, 2] - Pm[:, 2]) / (2.0 * half)
        cosG = (Pp[:, 1] - Pm[:, 1]) / (2.0 * half)
        self.tanLambda = (Pp[:, 0] - Pm[:, 0]) / (2.0 * half)
        gamma = np.arcsin(sinG)
        self.gamma_sr = gamma[None, :] - gamma[:rows, None]
        ybar = ysr * cosG + zsr * sinG
        zbar = zsr * cosG - ysr * sinG
        ybar2, zbar2 = ybar ** 2.0, zbar ** 2.0
        ratio = 2.0 * e * np.abs(zbar) / (ybar2 + zbar2 - e2)
        i0 = np.abs(zbar) / e <= 0.001
        ia = (np.abs(ratio) <= 0.3) & (np.abs(zbar) / e > 0.001)
        ir = (np.abs(ratio) > 0.3) & (np.abs(zbar) / e > 0.001)
        alpha = np.zeros(e.shape)
        series = 0.0
        for m in range(2, 8):
            series += (-1.0) ** m / (2.0 * m - 1.0) * ratio[ia] ** (2.0 * m - 4.0)
        alpha[ia] = 4.0 * e[ia] ** 4.0 / (ybar2[ia] + zbar2[ia] - e2[ia]) ** 2.0 * series
        F = np.zeros(e.shape)
        F[i0] = 2.0 * e[i0] / (ybar2[i0] - e2[i0])
        F[ia] = (2.0 * e[ia] / (ybar2[ia] + zbar2[ia] - e2[ia])
                 * (1.0 - alpha[ia] * zbar2[ia] / e2[ia]))
        F[ir] = 1.0 / np.abs(zbar[ir]) * np.arctan2(2.0 * e[ir] * np.abs(zbar[ir]),
                                                    (ybar2[ir] + zbar2[ir] - e2[ir]))
        self.ib = (np.abs(1.0 / ratio) <= 0.1) & (np.abs(zbar) / e > 0.001)
        self.ic = (np.abs(1.0 / ratio) > 0.1) & (np.abs(zbar) / e > 0.001)
        alpha[i0] = ((2.0 * e2[i0]) / (ybar2[i0] - e2[i0])) ** 2.0
        alpha[ir] = ((1.0 - F[ir] * (ybar2[ir] + zbar2[ir] - e2[ir]) / (2.0 * e[ir]))
                     / zbar2[ir] * e2[ir])
        self.alpha, self.F = alpha, F
        self.xsr, self.ybar, self.zbar, self.e, self.e2 = xsr, ybar, zbar, e, e2
        self.ybar2, self.zbar2 = ybar2, zbar2
        self.logterm = np.log(((ybar - e) ** 2.0 + zbar2) / ((ybar + e) ** 2.0 + zbar2))

    def oscillatory(self, k, mach):
        """The doublet-lattice increment D1 + D2 (rows x all boxes) at k = omega / U."""
        kern = _DLM.kernelfunction
        args = (self.xsr, self.ybar, self.zbar, self.gamma_sr, self.tanLambda)
        e, e2, y, y2, z2 = self.e, self.e2, self.ybar, self.ybar2, self.zbar2
        P1m, P2m = kern(*args, -e, k, mach, method='Laschka')
        P1p, P2p = kern(*args, +e, k, mach, method='Laschka')
        P1s, P2s = kern(*args, 0, k, mach, method='Laschka')
        A1 = (P1m - 2.0 * P1s + P1p) / (2.0 * e2)
        B1 = (P1p - P1m) / (2.0 * e)
        C1 = P1s
        A2 = (P2m - 2.0 * P2s + P2p) / (2.0 * e2)
        B2 = (P2p - P2m) / (2.0 * e)
        C2 = P2s
        chord, F = self.chord, self.F
        D = chord / (np.pi * 8.0) * (((y2 - z2) * A1 + y * B1 + C1) * F
                                     + (0.5 * B1 + y * A1) * self.logterm + 2.0 * e * A1)
        ib, ic = self.ib, self.ic
        y, z2, e_, c_ = y[ib], z2[ib], e[ib], chord[ib]
        r2 = y ** 2.0 + z2
        a2, b2, c2 = A2[ib], B2[ib], C2[ib]
        D[ib] += c_ / (16.0 * np.pi * z2) * (
            (r2 * a2 + y * b2 + c2) * F[ib]
            + 1.0 / ((y + e_) ** 2.0 + z2)
            * ((r2 * y + (y ** 2.0 - z2) * e_) * a2 + (r2 + y * e_) * b2 + (y + e_) * c2)
            - 1.0 / ((y - e_) ** 2.0 + z2)
            * ((r2 * y - (y ** 2.0 - z2) * e_) * a2 + (r2 - y * e_) * b2 + (y - e_) * c2))
        y, z2, e_, e2_, c_ = self.ybar[ic], self.zbar2[ic], e[ic], e2[ic], chord[ic]
        r2 = y ** 2.0 + z2
        a2, b2, c2 = A2[ic], B2[ic], C2[ic]
        D[ic] += c_ * e_ / (8.0 * np.pi * (r2 - e2_)) * (
            (2.0 * (r2 + e2_) * (e2_ * a2 + c2) + 4.0 * y * e2_ * b2)
            / (((y + e_) ** 2.0 + z2) * ((y - e_) ** 2.0 + z2))
            - self.alpha[ic] / e2_ * (r2 * a2 + y * b2 + c2))
        return D


def rectangular_wing(semispan, chord, n_span, n_chord):
    """Boxes of a flat rectangular half wing (leading edge on x = 0, root at y = 0)."""
    from types import SimpleNamespace
    m = SimpleNamespace(label='WING', root=np.zeros(3), root_chord=float(chord),
                        tip=np.array([0.0, float(semispan), 0.0]), tip_chord=float(chord),
                        span_fractions=np.linspace(0, 1, n_span + 1),
                        chord_fractions=np.linspace(0, 1, n_chord + 1))
    return boxes_from_macroelements([m])
