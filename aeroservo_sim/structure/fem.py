"""Stiffness and mass of stick and beam models, rigid elements eliminated, real modes.

The g-set has six degrees of freedom per grid (grids in increasing id), each in the grid's
displacement coordinate system (Nastran's CD): T1 T2 T3 R1 R2 R3. Elements:

* :class:`Beam` (CBAR / CBEAM of uniform section): axial, torsion, and bending in the two
  planes of the element frame (x from end A to end B, plane 1 holding the orientation vector
  v, z = x cross v, y = z cross x, as Nastran defines it); I1 is the bending of plane 1 (v
  along y), I2 of plane 2; Timoshenko shear flexibility ``12 E I / (G K A L^2)`` where the
  shear factor K is given, Euler-Bernoulli where it is blank (Nastran's rule); rigid offsets
  at both ends (the element runs between the offset points). Mass ``rho A + nsm`` per length:
  lumped (half at each end, translations) or coupled (Nastran's ``PARAM,COUPMASS``: the
  consistent axial and bending mass, without rotary or torsional inertia).
* :class:`Rod` (CROD): axial and torsion; mass lumped or coupled ([2 1; 1 2] / 6) in all three
  translations.
* :class:`Spring`, :class:`ScalarMass` (CELAS1/2, CMASS1/2): between two components, or one
  and the ground.
* :class:`PointMass` (CONM2): mass and inertia about its centre of gravity at an offset from
  the grid, ``M = T^T diag(m, m, m, I_cg) T`` with ``T`` the rigid offset.
* :class:`Rigid` (RBE2, RBAR): dependent components written as exact linear combinations of
  independent ones (the rigid-body motion of the element) and eliminated, ``u_g = T u_n``,
  ``K_n = T^T K_g T`` (chains of rigid elements resolved in any order).

Single-point constraints remove components of the n-set; components with neither stiffness
nor mass (a grid no element touches) are removed as Nastran's AUTOSPC does. Modes: the
generalized eigenproblem ``K phi = omega^2 M phi`` solved as ``M phi = mu (K - s M) phi``
with a small negative shift s (so that ``K - s M`` is positive definite with rigid-body modes
and massless components, whose ``mu = 0`` are the infinite roots), ``omega^2 = s + 1 / mu``;
shapes scaled to unit modal mass (``NORM=MASS``) or unit largest component (``MAX``).

References
----------
MSC Nastran Quick Reference Guide (CBAR, PBAR, CBEAM, CONM2, RBE2, RBAR, PARAM COUPMASS);
J. S. Przemieniecki, Theory of Matrix Structural Analysis, McGraw-Hill, 1968, ch. 5 and 11
(the beam stiffness with shear deformation, the consistent mass).
"""
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.sparse as sp

__all__ = ['Grid', 'Beam', 'Rod', 'Spring', 'ScalarMass', 'PointMass', 'Rigid', 'Structure',
           'Assembly', 'Modes', 'assemble', 'modes', 'StructureError']


class StructureError(ValueError):
    """A structural model that cannot be assembled; ``where`` names the element."""

    def __init__(self, message, where=None):
        self.where = where
        super().__init__(message)


@dataclass
class Grid:
    """A grid: ``xyz`` in basic, ``axes`` its displacement system (rows x, y, z in basic)."""

    id: int
    xyz: np.ndarray
    axes: np.ndarray = field(default_factory=lambda: np.eye(3))


@dataclass
class Beam:
    """A bar or beam; ``v`` the orientation vector and ``wa``, ``wb`` the offsets, in basic."""

    id: int
    ga: int
    gb: int
    v: np.ndarray
    E: float
    G: float
    A: float
    I1: float
    I2: float
    J: float
    wa: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wb: np.ndarray = field(default_factory=lambda: np.zeros(3))
    K1: float = None
    K2: float = None
    rho: float = 0.0
    nsm: float = 0.0
    where: str = None


@dataclass
class Rod:
    id: int
    ga: int
    gb: int
    E: float
    G: float
    A: float
    J: float
    rho: float = 0.0
    nsm: float = 0.0
    where: str = None


@dataclass
class Spring:
    """Scalar spring ``k`` between components ``(grid, 1..6)``; a grid of 0 is the ground."""

    id: int
    k: float
    a: tuple
    b: tuple = (0, 0)
    where: str = None


@dataclass
class ScalarMass:
    id: int
    m: float
    a: tuple
    b: tuple = (0, 0)
    where: str = None


@dataclass
class PointMass:
    """Concentrated mass at ``offset`` (basic) from grid ``g``; ``inertia`` about its centre of
    gravity, basic axes (3 x 3, products of inertia with Nastran's sign already applied).
    """

    id: int
    g: int
    m: float
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    where: str = None


@dataclass
class Rigid:
    """A rigid element: grids and components (strings of digits 1-6).

    ``independent``: [(grid, components)] that together fix the rigid-body motion (six
    components); ``dependent``: [(grid, components)] that follow it.
    """

    id: int
    independent: list
    dependent: list
    where: str = None


@dataclass
class Structure:
    grids: list
    beams: list = field(default_factory=list)
    rods: list = field(default_factory=list)
    springs: list = field(default_factory=list)
    scalar_masses: list = field(default_factory=list)
    point_masses: list = field(default_factory=list)
    rigids: list = field(default_factory=list)
    spc: list = field(default_factory=list)          # [(grid, components)]
    coupled_mass: bool = False
    wtmass: float = 1.0


@dataclass
class Assembly:
    """g-set matrices and the reduction to the analysis set: ``u_g = T u_a``."""

    ids: list
    K_gg: sp.csr_matrix
    M_gg: sp.csr_matrix
    T: sp.csr_matrix
    K: np.ndarray
    M: np.ndarray
    removed: dict

    @property
    def n_g(self):
        return 6 * len(self.ids)


@dataclass
class Modes:
    """Real modes: ``frequency`` [Hz], ``eigenvalue`` (omega^2), g-set ``shapes`` (n_g, n),
    generalized ``mass`` and ``stiffness``.
    """

    eigenvalue: np.ndarray
    frequency: np.ndarray
    shapes: np.ndarray
    mass: np.ndarray
    stiffness: np.ndarray


def _skew(d):
    return np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])


def _offset(d):
    """(6, 6): basic motion of a point at ``d`` from a grid rigidly attached to it."""
    T = np.eye(6)
    T[:3, 3:] = -_skew(d)
    return T


def _to_basic(axes):
    R = np.asarray(axes, float).T
    return scipy.linalg.block_diag(R, R)


def _components(c, where):
    s = str(c or '').strip()
    if not s or any(ch not in '123456' for ch in s) or len(set(s)) != len(s):
        raise StructureError(f'components {c!r} are not distinct digits 1 to 6', where)
    return [int(ch) for ch in s]


class _Indexer:
    def __init__(self, grids):
        self.grids = {g.id: g for g in grids}
        self.ids = sorted(self.grids)
        self.pos = {g: i for i, g in enumerate(self.ids)}

    def grid(self, gid, where):
        try:
            return self.grids[gid]
        except KeyError:
            raise StructureError(f'grid {gid} is not defined (no GRID card)', where) from None

    def dofs(self, gid, where):
        self.grid(gid, where)
        i = self.pos[gid]
        return np.arange(6 * i, 6 * i + 6)

    def dof(self, gid, c, where):
        if not 1 <= int(c) <= 6:
            raise StructureError(f'component {c} of grid {gid} is not 1 to 6', where)
        return self.dofs(gid, where)[int(c) - 1]


def _beam_local(b, L):
    """(12, 12) stiffness and (consistent) mass per unit mass-per-length in the element frame."""
    k = np.zeros((12, 12))
    EA, GJ = b.E * b.A / L, b.G * b.J / L
    for i, j, s in ((0, 0, EA), (0, 6, -EA), (6, 6, EA), (3, 3, GJ), (3, 9, -GJ), (9, 9, GJ)):
        k[i, j] = k[j, i] = s

    def plane(EI, K, sign):
        phi = 0.0 if not K else 12.0 * EI / (b.G * K * b.A * L * L)
        c = EI / ((1.0 + phi) * L ** 3)
        s = sign
        return c * np.array([
            [12, s * 6 * L, -12, s * 6 * L],
            [s * 6 * L, (4 + phi) * L * L, -s * 6 * L, (2 - phi) * L * L],
            [-12, -s * 6 * L, 12, -s * 6 * L],
            [s * 6 * L, (2 - phi) * L * L, -s * 6 * L, (4 + phi) * L * L]])

    for idx, EI, K, sign in (([1, 5, 7, 11], b.E * b.I1, b.K1, 1.0),
                             ([2, 4, 8, 10], b.E * b.I2, b.K2, -1.0)):
        k[np.ix_(idx, idx)] += plane(EI, K, sign)
    m = np.zeros((12, 12))
    for i, j, s in ((0, 0, 2), (0, 6, 1), (6, 6, 2)):
        m[i, j] = m[j, i] = s * L / 6.0
    for idx, sign in (([1, 5, 7, 11], 1.0), ([2, 4, 8, 10], -1.0)):
        s = sign
        m[np.ix_(idx, idx)] += L / 420.0 * np.array([
            [156, s * 22 * L, 54, -s * 13 * L],
            [s * 22 * L, 4 * L * L, s * 13 * L, -3 * L * L],
            [54, s * 13 * L, 156, -s * 22 * L],
            [-s * 13 * L, -3 * L * L, -s * 22 * L, 4 * L * L]])
    return k, m


def _frame(x, v, where):
    x = x / np.linalg.norm(x)
    v = np.asarray(v, float)
    z = np.cross(x, v)
    if np.linalg.norm(z) <= 1e-9 * max(np.linalg.norm(v), 1e-300):
        raise StructureError('the orientation vector is parallel to the element axis', where)
    z /= np.linalg.norm(z)
    return np.vstack([x, np.cross(z, x), z])


def _two_node(ix, ga, gb, wa, wb, where):
    """Element end points in basic and the map from the two grids' 12 dofs to the ends'
    basic motions (offsets included).
    """
    A, B = ix.grid(ga, where), ix.grid(gb, where)
    pa, pb = A.xyz + wa, B.xyz + wb
    T = np.zeros((12, 12))
    T[:6, :6] = _offset(wa) @ _to_basic(A.axes)
    T[6:, 6:] = _offset(wb) @ _to_basic(B.axes)
    if np.linalg.norm(pb - pa) <= 0:
        raise StructureError(f'ends A and B coincide (grids {ga}, {gb})', where)
    return pa, pb, T, np.concatenate([ix.dofs(ga, where), ix.dofs(gb, where)])


def _rigid_rows(ix, r):
    """{dependent g-dof: {independent g-dof: coefficient}} of one rigid element."""
    ref = ix.grid(r.independent[0][0], r.where).xyz
    # rigid motion (t at ref, theta) -> each grid's local dofs
    motion = {}
    for gid, _ in list(r.independent) + list(r.dependent):
        g = ix.grid(gid, r.where)
        motion[gid] = _to_basic(g.axes).T @ _offset(g.xyz - ref)
    rows, cols = [], []
    for gid, comps in r.independent:
        for c in _components(comps, r.where):
            rows.append(motion[gid][c - 1])
            cols.append(ix.dof(gid, c, r.where))
    S = np.array(rows)
    if S.shape != (6, 6) or np.linalg.matrix_rank(S) < 6:
        raise StructureError('the independent components do not fix the rigid-body motion '
                             '(six independent components are needed)', r.where)
    Sinv = np.linalg.inv(S)
    out = {}
    for gid, comps in r.dependent:
        for c in _components(comps, r.where):
            d = ix.dof(gid, c, r.where)
            if d in cols:
                raise StructureError(f'component {c} of grid {gid} is both independent and '
                                     'dependent', r.where)
            coef = motion[gid][c - 1] @ Sinv
            out[d] = {cols[j]: coef[j] for j in range(6) if abs(coef[j]) > 1e-14}
    return out


def _elimination(n_g, rigids, ix):
    dep = {}
    owner = {}
    for r in rigids:
        for d, row in _rigid_rows(ix, r).items():
            if d in dep:
                raise StructureError(f'grid {ix.ids[d // 6]} component {d % 6 + 1} is '
                                     f'dependent in two rigid elements ({owner[d]} and '
                                     f'{r.where})', r.where)
            dep[d], owner[d] = row, r.where
    resolved = {}

    def resolve(d, chain):
        if d in resolved:
            return resolved[d]
        if d in chain:
            raise StructureError('rigid elements form a closed loop of dependencies', owner[d])
        out = {}
        for j, c in dep[d].items():
            for jj, cc in (resolve(j, chain | {d}).items() if j in dep else ((j, 1.0),)):
                out[jj] = out.get(jj, 0.0) + c * cc
        resolved[d] = out
        return out

    for d in dep:
        resolve(d, frozenset())
    independent = [d for d in range(n_g) if d not in dep]
    col = {d: i for i, d in enumerate(independent)}
    r, c, v = [], [], []
    for d in range(n_g):
        for j, coef in (resolved[d].items() if d in dep else ((d, 1.0),)):
            r.append(d)
            c.append(col[j])
            v.append(coef)
    T = sp.csr_matrix((v, (r, c)), shape=(n_g, len(independent)))
    return T, independent, set(dep)


def assemble(s):
    """K and M of the analysis set of :class:`Structure` ``s``.

    Returns
    -------
    Assembly
    """
    ix = _Indexer(s.grids)
    n_g = 6 * len(ix.ids)
    rk, ck, vk, rm, cm, vm = [], [], [], [], [], []

    def add(rows, cols, vals, d, mat):
        rr, cc = np.meshgrid(d, d, indexing='ij')
        rows.append(rr.ravel())
        cols.append(cc.ravel())
        vals.append(np.asarray(mat).ravel())

    for b in s.beams:
        pa, pb, T, d = _two_node(ix, b.ga, b.gb, b.wa, b.wb, b.where)
        L = float(np.linalg.norm(pb - pa))
        lam = _frame(pb - pa, b.v, b.where)
        R = scipy.linalg.block_diag(lam, lam, lam, lam) @ T
        k, m = _beam_local(b, L)
        add(rk, ck, vk, d, R.T @ k @ R)
        mu = b.rho * b.A + b.nsm
        if mu:
            if s.coupled_mass:
                add(rm, cm, vm, d, mu * R.T @ m @ R)
            else:
                lump = np.diag([1, 1, 1, 0, 0, 0, 1, 1, 1, 0, 0, 0]) * 0.5 * mu * L
                add(rm, cm, vm, d, T.T @ lump @ T)
    for r in s.rods:
        pa, pb, T, d = _two_node(ix, r.ga, r.gb, np.zeros(3), np.zeros(3), r.where)
        L = float(np.linalg.norm(pb - pa))
        e = (pb - pa) / L
        k = np.zeros((12, 12))
        ax = np.outer(e, e) * r.E * r.A / L
        tw = np.outer(e, e) * r.G * r.J / L
        for blk, val in (((slice(0, 3), slice(0, 3)), ax), ((slice(0, 3), slice(6, 9)), -ax),
                         ((slice(6, 9), slice(0, 3)), -ax), ((slice(6, 9), slice(6, 9)), ax),
                         ((slice(3, 6), slice(3, 6)), tw), ((slice(3, 6), slice(9, 12)), -tw),
                         ((slice(9, 12), slice(3, 6)), -tw), ((slice(9, 12), slice(9, 12)), tw)):
            k[blk] = val
        add(rk, ck, vk, d, T.T @ k @ T)
        mu = r.rho * r.A + r.nsm
        if mu:
            w = np.array([[2, 1], [1, 2]]) / 6.0 if s.coupled_mass else np.eye(2) / 2.0
            m = np.zeros((12, 12))
            for i in range(2):
                for j in range(2):
                    m[6 * i:6 * i + 3, 6 * j:6 * j + 3] = w[i, j] * mu * L * np.eye(3)
            add(rm, cm, vm, d, T.T @ m @ T)
    for kind, items, rows, cols, vals in (('spring', s.springs, rk, ck, vk),
                                          ('mass', s.scalar_masses, rm, cm, vm)):
        for e in items:
            value = e.k if kind == 'spring' else e.m
            ends = [ix.dof(g, c, e.where) for g, c in (e.a, e.b) if g]
            if not ends:
                raise StructureError('connects no grid', e.where)
            if len(ends) == 1:
                add(rows, cols, vals, ends, [[value]])
            else:
                add(rows, cols, vals, ends, value * np.array([[1.0, -1.0], [-1.0, 1.0]]))
    for p in s.point_masses:
        g = ix.grid(p.g, p.where)
        m6 = np.zeros((6, 6))
        m6[:3, :3] = p.m * np.eye(3)
        m6[3:, 3:] = p.inertia
        T = _offset(p.offset) @ _to_basic(g.axes)
        add(rm, cm, vm, ix.dofs(p.g, p.where), T.T @ m6 @ T)

    def matrix(rows, cols, vals):
        if not rows:
            return sp.csr_matrix((n_g, n_g))
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                     np.concatenate(cols))), shape=(n_g, n_g))

    K_gg = matrix(rk, ck, vk)
    M_gg = matrix(rm, cm, vm) * float(s.wtmass)
    T, independent, dependent = _elimination(n_g, s.rigids, ix)
    col = {d: i for i, d in enumerate(independent)}
    removed = {'spc': [], 'autospc': []}
    keep = np.ones(len(independent), bool)
    for gid, comps in s.spc:
        where = f'SPC on grid {gid}'
        for c in _components(comps, where):
            d = ix.dof(gid, c, where)
            if d in dependent:
                raise StructureError(f'grid {gid} component {c} is constrained but dependent '
                                     'on a rigid element', where)
            keep[col[d]] = False
            removed['spc'].append((gid, c))
    Kn = (T.T @ K_gg @ T).toarray()
    Mn = (T.T @ M_gg @ T).toarray()
    scale_k = max(np.abs(Kn).max(), 1e-300)
    scale_m = max(np.abs(Mn).max(), 1e-300)
    empty = (np.abs(Kn).max(axis=1) <= 1e-12 * scale_k) & \
        (np.abs(Mn).max(axis=1) <= 1e-12 * scale_m)
    for i in np.flatnonzero(empty & keep):
        d = independent[i]
        removed['autospc'].append((ix.ids[d // 6], d % 6 + 1))
    keep &= ~empty
    Ta = T[:, np.flatnonzero(keep)]
    return Assembly(ix.ids, K_gg, M_gg, sp.csr_matrix(Ta), Kn[np.ix_(keep, keep)],
                    Mn[np.ix_(keep, keep)], removed)


def modes(assembly, n=None, f_low=None, f_high=None, norm='MASS', shift=None):
    """The lowest real modes of an :class:`Assembly`.

    Parameters
    ----------
    n : int, optional
        How many (Nastran's ND); all in the frequency range if None.
    f_low, f_high : float, optional
        Frequency range [Hz] (EIGR F1 / F2, EIGRL V1 / V2).
    norm : {'MASS', 'MAX'}
    shift : float, optional
        The (negative) shift s of ``K - s M`` [rad^2/s^2]; default ``-(2 pi 0.1 Hz)^2``.

    Returns
    -------
    Modes
    """
    K, M = assembly.K, assembly.M
    if K.shape[0] == 0:
        raise StructureError('no degree of freedom is left after the constraints')
    s = -(2 * np.pi * 0.1) ** 2 if shift is None else float(shift)
    try:
        mu, vec = scipy.linalg.eigh(M, K - s * M)
    except np.linalg.LinAlgError:
        raise StructureError('the stiffness has a mechanism that carries no mass, or a '
                             'negative stiffness (K - s M is not positive definite)') from None
    order = np.argsort(mu)[::-1]
    mu, vec = mu[order], vec[:, order]
    finite = mu > 1e-12 * max(mu.max(), 1e-300)
    lam = s + 1.0 / mu[finite]
    vec = vec[:, finite]
    lam = np.where(np.abs(lam) < 1e-9 * max(np.abs(lam).max(), 1.0), 0.0, lam)
    freq = np.sqrt(np.maximum(lam, 0.0)) / (2 * np.pi)
    sel = np.ones(lam.size, bool)
    if f_low is not None:
        sel &= freq >= f_low - 1e-9
    if f_high is not None:
        sel &= freq <= f_high + 1e-9
    idx = np.flatnonzero(sel)
    if n is not None:
        idx = idx[:int(n)]
    lam, freq, vec = lam[idx], freq[idx], vec[:, idx]
    mass = np.einsum('ij,ik,kj->j', vec, M, vec)
    if norm.upper() == 'MAX':
        scale = vec[np.argmax(np.abs(vec), axis=0), np.arange(vec.shape[1])]
    else:
        scale = np.sqrt(mass)
    vec = vec / scale
    mass = np.einsum('ij,ik,kj->j', vec, M, vec)
    stiff = np.einsum('ij,ik,kj->j', vec, K, vec)
    return Modes(lam, freq, assembly.T @ vec, mass, stiff)
