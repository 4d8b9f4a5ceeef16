"""Nastran SOL 145 decks: executive and case control, stick and beam structures, DLM flutter.

:func:`read_deck` reads a deck (``INCLUDE`` files followed, bounded as the ZAERO reader
bounds them) into cards grouped by name, the executive control's ``SOL`` and the case
control's subcases (``SUBCASE``, ``METHOD``, ``FMETHOD``, ``SPC``, ``SDAMP``, a global value
holding in each subcase that does not set its own). :func:`structure_of` turns the bulk
data into :class:`aeroservo_sim.structure.fem.Structure` (GRID, CORD2R / CORD1R, CBAR / PBAR,
CBEAM / PBEAM, CROD / PROD / CONROD, CELAS1 / CELAS2 / PELAS, CMASS1 / CMASS2 / PMASS,
CONM2, RBE2, RBAR, SPC / SPC1 / SPCADD, MAT1, PARAM COUPMASS / WTMASS), which assembles K
and M and solves the modes EIGR / EIGRL ask. :func:`solve` adds the doublet lattice (AERO,
CAERO1 / PAERO1 / AEFACT, SPLINE1 / SPLINE2 with SET1, MKAERO1 / MKAERO2), the modal
aerodynamic matrices Q_hh(M, ik) and each subcase's FLUTTER (PK / PKNL at the FLFACT
densities, Mach numbers and velocities, TABDMP1 modal damping where SDAMP selects it).

Any other bulk-data card (an element it does not assemble, such as CQUAD4) is an error that
names the card, its line and the file: a structure silently missing a part would give
wrong modes.
"""
import os
import re
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from ..inputs import limits
from ..structure import fem
from . import zaero
from .bulk import BulkError, split_sections

__all__ = ['Sol145Deck', 'read_deck', 'structure_of', 'solve', 'Sol145Result',
           'flutter_summary', 'SUPPORTED']

#: The bulk-data cards read.
SUPPORTED = frozenset({
    'GRID', 'CORD2R', 'CORD1R', 'CBAR', 'PBAR', 'CBEAM', 'PBEAM', 'CROD', 'PROD', 'CONROD',
    'CELAS1', 'CELAS2', 'PELAS', 'CONM2', 'CMASS1', 'CMASS2', 'PMASS', 'RBE2', 'RBAR', 'SPC',
    'SPC1', 'SPCADD', 'MAT1', 'EIGR', 'EIGRL', 'AERO', 'CAERO1', 'PAERO1', 'AEFACT',
    'SPLINE1', 'SPLINE2', 'SET1', 'AELIST', 'MKAERO1', 'MKAERO2', 'FLUTTER', 'FLFACT',
    'TABDMP1', 'PARAM'})

_SUPPORTED_TEXT = ('stick and beam models: GRID, CORD2R/CORD1R, CBAR, CBEAM, CROD, CONROD, '
                   'CELAS1/2, CMASS1/2, CONM2, RBE2, RBAR')


@dataclass
class Subcase:
    id: int
    method: int = None
    fmethod: int = None
    spc: int = None
    sdamp: int = None


@dataclass
class Sol145Deck:
    path: str
    sol: str
    subcases: list
    cards: dict = field(default_factory=dict)      # name -> list of Card

    def by_id(self, name, ident, ref=None):
        """The card ``name`` whose field 2 is ``ident``; BulkError naming ``ref`` if none."""
        for c in self.cards.get(name, ()):
            if c.integer(1) == ident:
                return c
        where = ref.where(0) if ref is not None else None
        raise BulkError(f'no {name} with id {ident}', ref.source if ref else self.path, where)

    def first(self, name):
        got = self.cards.get(name)
        return got[0] if got else None


_CASE = re.compile(r'^\s*([A-Z0-9]+)(?:\s*\(.*?\))?\s*=\s*(\S+)', re.IGNORECASE)


def _case_control(case, path):
    glob = Subcase(0)
    subs, current = [], glob
    for n, raw in case:
        s = raw.split('$')[0].strip()
        if not s:
            continue
        up = s.upper()
        if up.startswith('SUBCASE'):
            try:
                current = Subcase(int(up.split()[1]))
            except (IndexError, ValueError):
                raise BulkError('SUBCASE without an integer id', path, f'line {n}') from None
            subs.append(current)
            continue
        m = _CASE.match(s)
        if not m:
            continue
        key, value = m.group(1).upper(), m.group(2)
        attr = {'METHOD': 'method', 'FMETHOD': 'fmethod', 'SPC': 'spc',
                'SDAMP': 'sdamp'}.get(key)
        if key == 'MPC':
            raise BulkError('MPC sets are not supported (rigid elements are)', path,
                            f'case control line {n}')
        if attr is None:
            continue
        try:
            setattr(current, attr, int(value))
        except ValueError:
            raise BulkError(f'{key} = {value!r} is not a set id', path,
                            f'case control line {n}') from None
    if not subs:
        subs = [Subcase(1)]
    for sc in subs:
        for attr in ('method', 'fmethod', 'spc', 'sdamp'):
            if getattr(sc, attr) is None:
                setattr(sc, attr, getattr(glob, attr))
    return subs


def read_deck(path):
    """Read a SOL 145 deck: executive and case control, and the bulk data with its INCLUDEs.

    Raises
    ------
    BulkError
        One line naming the file and the card (and line): SOL not 145, an INCLUDE that cannot
        be read, a card this importer does not read.
    """
    path = str(path)
    budget = [limits.DECK_TOTAL_BYTES]
    lines = zaero._deck_lines(path, budget, 'Nastran deck')
    executive, case, bulk = split_sections(lines)
    sol = None
    for n, raw in executive:
        s = raw.split('$')[0].strip().upper()
        if s.startswith('SOL '):
            sol = s.split()[1]
            if sol not in ('145', 'SEFLUTR'):
                raise BulkError(f'SOL {sol} is not read: import-nastran reads SOL 145 '
                                '(flutter)', path, f'SOL (line {n})')
    if not bulk:
        raise BulkError('no BEGIN BULK: the deck has no bulk data', path)
    subcases = _case_control(case, path)
    cards = zaero._bulk_cards(bulk, path, budget, (os.path.realpath(path),))
    grouped = {}
    for c in cards:
        if c.name not in SUPPORTED:
            what = ('an element import-nastran does not assemble' if c.name.startswith('C')
                    else 'a card import-nastran does not read')
            raise BulkError(f'{c.name} is {what} ({_SUPPORTED_TEXT})', c.source,
                            f'{c.name} (line {c.line})')
        grouped.setdefault(c.name, []).append(c)
    return Sol145Deck(path, sol or '145', subcases, grouped)


# --- the structure ------------------------------------------------------------------------

def _ids(card, start, stop=None):
    """Integers from field ``start`` on (to ``stop``), ``THRU`` ranges expanded, blanks
    skipped.
    """
    out, i, n = [], start, len(card.fields) if stop is None else stop
    while i <= n:
        t = card.text(i)
        if t is None:
            i += 1
            continue
        if t == 'THRU':
            lo, hi = out[-1], card.integer(i + 1, required=True)
            if hi < lo or hi - lo > 10 ** 7:
                raise BulkError(f'THRU range {lo} to {hi} is empty or too long', card.source,
                                card.where(i + 1))
            out.extend(range(lo + 1, hi + 1))
            i += 2
            continue
        out.append(card.integer(i))
        i += 1
    return out


def coordinate_systems(deck):
    """CORD2R and CORD1R systems (in any order of the deck) and grid positions in basic."""
    systems = {0: zaero.BASIC}
    grids = {}
    pending = list(deck.cards.get('CORD2R', []))
    cord1 = []
    for c in deck.cards.get('CORD1R', []):
        for j in (0, 4):
            if c.raw(1 + j):
                cord1.append((c, j))
    gcards = {}
    for c in deck.cards.get('GRID', []):
        gid = c.integer(1, required=True)
        if gid in gcards:
            raise BulkError(f'grid {gid} defined twice (also line {gcards[gid].line})',
                            c.source, c.where(1))
        gcards[gid] = c
    gpending = dict(gcards)
    progress = True
    while progress and (pending or cord1 or gpending):
        progress = False
        for c in list(pending):
            if c.integer(2, 0) in systems:
                cs = zaero.cord2r(c, systems)
                systems[cs.cid] = cs
                pending.remove(c)
                progress = True
        for c, j in list(cord1):
            g = [c.integer(2 + j + i, required=True) for i in range(3)]
            if all(x in grids for x in g):
                a, b, cc = (grids[x] for x in g)
                z = b - a
                x = (cc - a) - np.dot(cc - a, z) / np.dot(z, z) * z
                if np.linalg.norm(z) == 0 or np.linalg.norm(x) == 0:
                    raise BulkError('the three grids are collinear', c.source, c.where(2 + j))
                z, x = z / np.linalg.norm(z), x / np.linalg.norm(x)
                cid = c.integer(1 + j, required=True)
                systems[cid] = zaero.CoordinateSystem(cid, a, np.array([x, np.cross(z, x), z]))
                cord1.remove((c, j))
                progress = True
        for gid, c in list(gpending.items()):
            cp = c.integer(2, 0)
            if cp in systems:
                grids[gid] = systems[cp].to_basic([c.real(i, 0.0) for i in (3, 4, 5)])
                del gpending[gid]
                progress = True
    for c in pending:
        raise BulkError(f'reference system {c.integer(2, 0)} is not defined', c.source,
                        c.where(2))
    for c, j in cord1:
        raise BulkError('its grids are not all defined', c.source, c.where(2 + j))
    for gid, c in gpending.items():
        raise BulkError(f'coordinate system {c.integer(2, 0)} is not defined', c.source,
                        c.where(2))
    return systems, grids, gcards


def _system(systems, cid, card, index):
    try:
        return systems[cid]
    except KeyError:
        raise BulkError(f'coordinate system {cid} is not defined', card.source,
                        card.where(index)) from None


def _material(deck, mid, ref, index):
    c = deck.by_id('MAT1', mid, ref)
    E, G, nu = c.real(2), c.real(3), c.real(4)
    if E is None and G is None:
        raise BulkError('E and G both blank', c.source, c.where(2))
    if G is None:
        G = E / (2 * (1 + nu)) if nu is not None else 0.0
    if E is None:
        E = 2 * G * (1 + (nu or 0.0))
    return SimpleNamespace(E=E, G=G, rho=c.real(5, 0.0))


def _param(deck, name, default=None):
    for c in deck.cards.get('PARAM', ()):
        if c.text(1) == name:
            v = c.raw(2)
            try:
                return c.real(2)
            except BulkError:
                return v.upper()
    return default


def _beam(deck, c, kind, systems, grids, gcards):
    where = f'{c.source}: {c.name} (line {c.line})'
    eid, pid = c.integer(1, required=True), c.integer(2, c.integer(1))
    ga, gb = c.integer(3, required=True), c.integer(4, required=True)
    for g, i in ((ga, 3), (gb, 4)):
        if g not in grids:
            raise BulkError(f'grid {g} is not defined', c.source, c.where(i))
    offt = (c.text(8) or 'GGG')
    if offt not in ('GGG', 'BGG'):
        raise BulkError(f'OFFT {offt} is not supported (GGG, BGG)', c.source, c.where(8))
    if c.raw(9) or c.raw(10):
        raise BulkError('pin flags are not supported', c.source, c.where(9))
    if kind == 'CBEAM' and (c.raw(17) or c.raw(18)):
        raise BulkError('warping (SA, SB) is not supported', c.source, c.where(17))

    def cd(g):
        return _system(systems, gcards[g].integer(6, 0), gcards[g], 6)
    x1 = c.raw(5)
    if x1 and c.raw(6) is None and c.raw(7) is None and re.fullmatch(r'[+-]?\d+', x1):
        g0 = c.integer(5)
        if g0 not in grids:
            raise BulkError(f'orientation grid {g0} is not defined', c.source, c.where(5))
        v = grids[g0] - grids[ga]
    else:
        v = np.array([c.real(i, 0.0) for i in (5, 6, 7)])
        if offt[0] == 'G':
            v = cd(ga).vector_to_basic(v)
    wa = cd(ga).vector_to_basic([c.real(i, 0.0) for i in (11, 12, 13)])
    wb = cd(gb).vector_to_basic([c.real(i, 0.0) for i in (14, 15, 16)])
    p = deck.by_id('PBAR' if kind == 'CBAR' else 'PBEAM', pid, c)
    mat = _material(deck, p.integer(2, required=True), p, 2)
    A, I1, I2 = p.real(3, 0.0), p.real(4, 0.0), p.real(5, 0.0)
    if kind == 'CBAR':
        J, nsm, I12 = p.real(6, 0.0), p.real(7, 0.0), p.real(19, 0.0)
        K1, K2 = p.real(17), p.real(18)
    else:
        I12, J, nsm = p.real(6, 0.0), p.real(7, 0.0), p.real(8, 0.0)
        pos = 17
        while p.text(pos) in ('YES', 'YESA', 'NO'):
            so = p.text(pos)
            if so != 'YESA':
                vals = [p.real(pos + i) for i in (2, 3, 4, 5, 6)]
                for v0, vb in zip((A, I1, I2, I12, J), vals):
                    if vb is not None and abs(vb - v0) > 1e-6 * max(abs(v0), 1e-300):
                        raise BulkError('a tapered PBEAM (section varying along the beam) is '
                                        'not assembled', p.source, p.where(pos))
            pos += 16 if so == 'YES' else 8
        K1, K2 = p.real(pos, 1.0), p.real(pos + 1, 1.0)
    if I12:
        raise BulkError('a product of inertia I12 is not supported', p.source, p.where(6))
    return fem.Beam(eid, ga, gb, v, mat.E, mat.G, A, I1, I2, J, wa, wb, K1 or None,
                    K2 or None, mat.rho, nsm, where)


def _spc_sets(deck, sid, ref):
    out = []
    adds = [c for c in deck.cards.get('SPCADD', ()) if c.integer(1) == sid]
    sids = [sid] + [s for a in adds for s in _ids(a, 2)]
    found = bool(adds)
    for s in sids:
        for c in deck.cards.get('SPC1', ()):
            if c.integer(1) == s:
                found = True
                comps = c.text(2, required=True)
                out += [(g, comps) for g in _ids(c, 3)]
        for c in deck.cards.get('SPC', ()):
            if c.integer(1) == s:
                found = True
                for j in (2, 5):
                    if c.raw(j):
                        if c.real(j + 2, 0.0) != 0.0:
                            raise BulkError('an enforced displacement is not supported (a '
                                            'flutter analysis has none)', c.source,
                                            c.where(j + 2))
                        out.append((c.integer(j), c.text(j + 1, required=True)))
    if not found:
        raise BulkError(f'SPC = {sid} selects no SPC / SPC1 / SPCADD card', deck.path,
                        ref)
    return out


def structure_of(deck, spc=None):
    """The :class:`~aeroservo_sim.structure.fem.Structure` of a deck's bulk data."""
    systems, grids, gcards = coordinate_systems(deck)
    glist = []
    for gid in sorted(grids):
        c = gcards[gid]
        glist.append(fem.Grid(gid, grids[gid], _system(systems, c.integer(6, 0), c, 6).axes))
    s = fem.Structure(glist)
    s.coupled_mass = float(_param(deck, 'COUPMASS', -1) or -1) > 0
    s.wtmass = float(_param(deck, 'WTMASS', 1.0))
    for kind in ('CBAR', 'CBEAM'):
        for c in deck.cards.get(kind, ()):
            s.beams.append(_beam(deck, c, kind, systems, grids, gcards))
    for c in deck.cards.get('CROD', []) + deck.cards.get('CONROD', []):
        where = f'{c.source}: {c.name} (line {c.line})'
        if c.name == 'CROD':
            p = deck.by_id('PROD', c.integer(2, c.integer(1)), c)
            ga, gb = c.integer(3, required=True), c.integer(4, required=True)
            mat = _material(deck, p.integer(2, required=True), p, 2)
            A, J, nsm = p.real(3, 0.0), p.real(4, 0.0), p.real(6, 0.0)
        else:
            ga, gb = c.integer(2, required=True), c.integer(3, required=True)
            mat = _material(deck, c.integer(4, required=True), c, 4)
            A, J, nsm = c.real(5, 0.0), c.real(6, 0.0), c.real(8, 0.0)
        s.rods.append(fem.Rod(c.integer(1), ga, gb, mat.E, mat.G, A, J, mat.rho, nsm, where))
    for name, prop, cls in (('CELAS', 'PELAS', fem.Spring), ('CMASS', 'PMASS', fem.ScalarMass)):
        for c in deck.cards.get(name + '1', ()):
            pid = c.integer(2, c.integer(1))
            value = None
            for p in deck.cards.get(prop, ()):
                for j in ((1, 5) if prop == 'PELAS' else (1, 3, 5, 7)):
                    if p.integer(j) == pid:
                        value = p.real(j + 1, required=True)
            if value is None:
                raise BulkError(f'no {prop} with id {pid}', c.source, c.where(2))
            s_ = cls(c.integer(1), value, (c.integer(3, 0), c.integer(4, 0)),
                     (c.integer(5, 0), c.integer(6, 0)), f'{c.source}: {c.name} (line {c.line})')
            (s.springs if name == 'CELAS' else s.scalar_masses).append(s_)
        for c in deck.cards.get(name + '2', ()):
            s_ = cls(c.integer(1), c.real(2, required=True), (c.integer(3, 0), c.integer(4, 0)),
                     (c.integer(5, 0), c.integer(6, 0)), f'{c.source}: {c.name} (line {c.line})')
            (s.springs if name == 'CELAS' else s.scalar_masses).append(s_)
    for c in deck.cards.get('CONM2', ()):
        gid, cid = c.integer(2, required=True), c.integer(3, 0)
        if gid not in grids:
            raise BulkError(f'grid {gid} is not defined', c.source, c.where(2))
        x = np.array([c.real(i, 0.0) for i in (5, 6, 7)])
        i11, i21, i22, i31, i32, i33 = (c.real(i, 0.0) for i in range(9, 15))
        inertia = np.array([[i11, -i21, -i31], [-i21, i22, -i32], [-i31, -i32, i33]])
        if cid == -1:
            offset = x - grids[gid]
        else:
            cs = _system(systems, cid, c, 3)
            offset = cs.vector_to_basic(x)
            inertia = cs.axes.T @ inertia @ cs.axes
        s.point_masses.append(fem.PointMass(c.integer(1), gid, c.real(4, required=True), offset,
                                            inertia, f'{c.source}: CONM2 (line {c.line})'))
    for c in deck.cards.get('RBE2', ()):
        where = f'{c.source}: RBE2 (line {c.line})'
        gn, cm = c.integer(2, required=True), c.text(3, required=True)
        last = len(c.fields)
        if last >= 4 and c.raw(last) and '.' in c.raw(last):
            last -= 1                                   # ALPHA
        gms = _ids(c, 4, last)
        s.rigids.append(fem.Rigid(c.integer(1), [(gn, '123456')], [(g, cm) for g in gms],
                                  where))
    for c in deck.cards.get('RBAR', ()):
        where = f'{c.source}: RBAR (line {c.line})'
        ga, gb = c.integer(2, required=True), c.integer(3, required=True)
        cna, cnb, cma, cmb = (c.text(i) or '' for i in (4, 5, 6, 7))
        if not cma and not cmb:
            cma = ''.join(d for d in '123456' if d not in cna)
            cmb = ''.join(d for d in '123456' if d not in cnb)
        ind = [(g, x) for g, x in ((ga, cna), (gb, cnb)) if x]
        dep = [(g, x) for g, x in ((ga, cma), (gb, cmb)) if x]
        s.rigids.append(fem.Rigid(c.integer(1), ind, dep, where))
    for gid, c in gcards.items():
        if c.raw(7):
            s.spc.append((gid, c.text(7)))
    if spc is not None:
        s.spc += _spc_sets(deck, spc, f'SPC = {spc} (case control)')
    return s


def eigen_method(deck, sid):
    """(n, f_low, f_high, norm) of the EIGR / EIGRL card ``sid``."""
    for c in deck.cards.get('EIGRL', ()):
        if c.integer(1) == sid:
            return c.integer(4), c.real(2), c.real(3), c.text(8) or 'MASS'
    for c in deck.cards.get('EIGR', ()):
        if c.integer(1) == sid:
            method = c.text(2) or 'LAN'
            norm = c.text(9) or 'MASS'
            if norm not in ('MASS', 'MAX'):
                raise BulkError(f'NORM {norm} is not supported (MASS, MAX)', c.source,
                                c.where(9))
            return c.integer(6) or c.integer(5), c.real(3), c.real(4), norm if method else norm
    raise BulkError(f'METHOD = {sid} selects no EIGR / EIGRL card', deck.path, 'case control')


def _wrap(exc, where):
    w = str(exc.where) if getattr(exc, 'where', None) else where
    return BulkError(str(exc), w)


def structural_modes(deck, subcase):
    """(Structure, Assembly, Modes) of one subcase (its SPC and METHOD)."""
    if subcase.method is None:
        raise BulkError('no METHOD in the case control: the modes need an EIGR / EIGRL',
                        deck.path, f'SUBCASE {subcase.id}')
    s = structure_of(deck, subcase.spc)
    n, lo, hi, norm = eigen_method(deck, subcase.method)
    try:
        a = fem.assemble(s)
        m = fem.modes(a, n, lo, hi, norm)
    except fem.StructureError as exc:
        raise _wrap(exc, deck.path) from None
    return s, a, m


# --- aerodynamics -------------------------------------------------------------------------

@dataclass
class AeroModel:
    boxes: object          # aero.dlm.Boxes in the aerodynamic frame
    frame: object          # AERO's ACSID (CoordinateSystem)
    reference_length: float
    rhoref: float
    symmetric: bool
    box_ids: np.ndarray
    panels: list           # (CAERO1 card, first box index, n boxes, LE root, normal)
    velocity: float = 1.0


def _fractions(deck, card, n_index, l_index):
    n = card.integer(n_index)
    if n:
        return np.linspace(0.0, 1.0, n + 1)
    lid = card.integer(l_index)
    if not lid:
        raise BulkError('neither a number of divisions nor an AEFACT', card.source,
                        card.where(n_index))
    f = np.array(deck.by_id('AEFACT', lid, card).reals(2))
    if f.size < 2 or np.any(np.diff(f) <= 0):
        raise BulkError(f'AEFACT {lid} is not an increasing list of fractions', card.source,
                        card.where(l_index))
    return (f - f[0]) / (f[-1] - f[0])


def aero_model(deck, systems):
    from ..aero import dlm
    aero = deck.first('AERO')
    if aero is None:
        raise BulkError('no AERO card (reference chord, density, symmetry)', deck.path)
    frame = _system(systems, aero.integer(1, 0), aero, 1)
    symxz, symxy = aero.integer(5, 0), aero.integer(6, 0)
    if symxz == -1 or symxy != 0:
        raise BulkError('antisymmetric or ground-effect (SYMXY) aerodynamics are not supported',
                        aero.source, aero.where(5))
    macros, panels, ids, start = [], [], [], 0
    for c in deck.cards.get('CAERO1', ()):
        p = deck.by_id('PAERO1', c.integer(2, required=True), c)
        if any(p.raw(i) for i in range(2, 8)):
            raise BulkError('bodies (PAERO1 B1 ...) are not supported', p.source, p.where(2))
        cp = _system(systems, c.integer(3, 0), c, 3)
        span = _fractions(deck, c, 4, 6)
        chord = _fractions(deck, c, 5, 7)
        p1 = frame.to_local(cp.to_basic([c.real(i, 0.0) for i in (9, 10, 11)]))
        p4 = frame.to_local(cp.to_basic([c.real(i, 0.0) for i in (13, 14, 15)]))
        macros.append(SimpleNamespace(root=p1, root_chord=c.real(12, 0.0), tip=p4,
                                      tip_chord=c.real(16, 0.0), span_fractions=span,
                                      chord_fractions=chord, label=str(c.integer(1))))
        n = (span.size - 1) * (chord.size - 1)
        panels.append((c, start, n))
        ids += list(range(c.integer(1), c.integer(1) + n))
        start += n
    if not macros:
        raise BulkError('no CAERO1 panel', deck.path)
    boxes = dlm.boxes_from_macroelements(macros)
    return AeroModel(boxes, frame, 0.5 * aero.real(3, required=True),
                     aero.real(4, 1.0), symxz == 1, np.array(ids), panels,
                     aero.real(2, 1.0) or 1.0)


def spline_operator(deck, am, grid_set, systems):
    """``ops(points_aero) -> (n_boxes, 3, n_dof)`` in the aerodynamic frame, per SPLINE1/2."""
    from ..aero import splines
    index = {int(b): i for i, b in enumerate(am.box_ids)}
    plan = []
    owner = {}
    warnings = []
    for c in deck.cards.get('SPLINE1', []) + deck.cards.get('SPLINE2', []):
        usage = (c.text(12) if c.name == 'SPLINE2' else c.text(8)) or 'BOTH'
        if usage not in ('BOTH', 'FORCE', 'DISP'):
            raise BulkError(f'USAGE {usage} is not BOTH, FORCE or DISP', c.source, c.where(8))
        b1, b2 = c.integer(3, required=True), c.integer(4, required=True)
        rows = []
        for b in range(b1, b2 + 1):
            if b not in index:
                raise BulkError(f'box {b} is not a box of any CAERO1', c.source, c.where(3))
            if index[b] in owner:
                raise BulkError(f'box {b} is also on {owner[index[b]]}', c.source, c.where(3))
            owner[index[b]] = f'{c.name} {c.integer(1)}'
            rows.append(index[b])
        setg = c.integer(5, required=True)
        gids = _ids(deck.by_id('SET1', setg, c), 2)
        for g in gids:
            if g not in grid_set.ids:
                raise BulkError(f'SET1 {setg} grid {g} is not defined', c.source, c.where(5))
        if c.real(6, 0.0) and c.name == 'SPLINE1':
            raise BulkError('DZ (smoothing) other than 0 is not supported', c.source,
                            c.where(6))
        if c.real(6, 0.0):
            warnings.append(f'{c.name} {c.integer(1)} (line {c.line}): DZ = {c.real(6):g} '
                            '(smoothing) is not applied: the beam spline interpolates its '
                            'grids exactly (the same where they move as a straight line)')
        if c.name == 'SPLINE2':
            for i in (9, 10):
                if c.real(i, 0.0) != 0.0:
                    raise BulkError('rotational attachment flexibility (DTHX, DTHY) other than '
                                    '0 is not supported', c.source, c.where(i))
            frame = _system(systems, c.integer(8, 0), c, 8)
            plan.append(('beam', np.array(rows), gids, frame, c))
        else:
            plan.append(('surface', np.array(rows), gids, None, c))
    A = am.frame.axes

    def ops(points):
        G = np.zeros((points.shape[0], 3, grid_set.n_dof))
        basic = am.frame.to_basic(points) if points.ndim == 2 else points
        for kind, rows, gids, frame, c in plan:
            try:
                if kind == 'beam':
                    g = splines.beam_spline(grid_set, gids, frame, basic[rows])
                else:
                    r0 = rows[0]
                    nrm = am.frame.vector_to_basic(am.boxes.normal[r0])
                    x = am.frame.vector_to_basic([1.0, 0.0, 0.0])
                    x = x - np.dot(x, nrm) * nrm
                    x /= np.linalg.norm(x)
                    plane = SimpleNamespace(origin=am.frame.to_basic(am.boxes.load[r0]),
                                            axes=np.array([x, np.cross(nrm, x), nrm]))
                    g = splines.surface_spline(grid_set, gids, plane, basic[rows])
            except ValueError as exc:
                raise BulkError(str(exc), c.source, f'{c.name} (line {c.line})') from None
            G[rows] = np.einsum('ij,mjd->mid', A, g)
        return G
    return ops, [int(am.box_ids[i]) for i in range(am.boxes.n) if i not in owner], warnings


def aero_tables(deck):
    """{Mach: sorted k} of MKAERO1 / MKAERO2."""
    out = {}
    for c in deck.cards.get('MKAERO1', ()):
        ms = [c.real(i) for i in range(1, 9) if c.raw(i)]
        ks = [c.real(i) for i in range(9, 17) if c.raw(i)]
        for m in ms:
            out.setdefault(m, set()).update(ks)
    for c in deck.cards.get('MKAERO2', ()):
        for j in range(1, len(c.fields), 2):
            if c.raw(j):
                out.setdefault(c.real(j), set()).add(c.real(j + 1, required=True))
    return {m: np.array(sorted(k)) for m, k in out.items()}


def _flfact(deck, sid, ref, index):
    c = deck.by_id('FLFACT', sid, ref)
    if c.text(3) == 'THRU':
        f1, fn, n = c.real(2, required=True), c.real(4, required=True), c.integer(5)
        fmid = c.real(6)
        if not n or n < 2:
            raise BulkError('THRU needs a number of values NF of at least 2', c.source,
                            c.where(5))
        i = np.arange(n)
        if fmid is None or fmid == 0.5 * (f1 + fn):
            return f1 + (fn - f1) * i / (n - 1)
        return (f1 * (fmid - fn) * (n - 1) + fn * (f1 - fmid) * i) / \
            ((fmid - fn) * (n - 1) + (f1 - fmid) * i)
    vals = c.reals(2)
    if not vals:
        raise BulkError('no values', c.source, c.where(2))
    return np.array(vals)


def _damping(deck, sdamp, freq_hz):
    """Modal damping g (Nastran's structural damping) at each frequency; B = g omega."""
    if sdamp is None:
        return np.zeros_like(freq_hz), 'none'
    c = deck.by_id('TABDMP1', sdamp, None)
    kind = c.text(2) or 'G'
    vals = []
    i = 9
    while i <= len(c.fields) and c.text(i) != 'ENDT':
        vals.append((c.real(i, required=True), c.real(i + 1, required=True)))
        i += 2
    f, g = np.array(vals).T
    v = np.interp(freq_hz, f, g)
    if kind == 'CRIT':
        v = 2 * v
    elif kind == 'Q':
        v = 1.0 / v
    return v, f'TABDMP1 {sdamp} ({kind})'


@dataclass
class FlutterCase:
    subcase: int
    sid: int
    method: str
    density: float
    mach: float
    velocities: np.ndarray
    result: object          # analysis.pk.PKResult
    flutter_speed: float = None
    flutter_frequency: float = None
    flutter_mode: int = None


#: A mode whose damping ratio stays within this of zero over the whole scan carries no
#: aerodynamic force (an in-plane mode of a planar wing): its sign is round-off, not flutter.
INERT = 1e-6


def _crossing(res):
    """The lowest airspeed where an elastic mode's damping ratio goes from stable (> 0) to
    unstable (<= 0), linear between scan points: (speed, frequency, index into ``res.modes``)
    or Nones. Modes whose damping stays within :data:`INERT` of zero are left out.
    """
    best = (None, None, None)
    for j in range(res.damping.shape[1]):
        z = res.damping[:, j]
        if np.abs(z).max() < INERT:
            continue
        hits = np.flatnonzero((z[:-1] > 0) & (z[1:] <= 0))
        if hits.size:
            i = hits[0]
            t = z[i] / (z[i] - z[i + 1])
            v = res.speeds[i] + t * (res.speeds[i + 1] - res.speeds[i])
            if best[0] is None or v < best[0]:
                f = res.frequency[i, j] + t * (res.frequency[i + 1, j] - res.frequency[i, j])
                best = (float(v), float(f), j)
    return best


@dataclass
class Sol145Result:
    deck: object
    structure: object
    assembly: object
    modes: object
    aero: object
    grid_set: object
    qhh: dict                 # Mach -> (k, Q (n_k, n, n))
    cases: list
    unsplined: list
    timings: dict
    damping: str = 'none'
    warnings: list = field(default_factory=list)
    #: ``forces(mach, k) -> Q_hh (n_k, n, n)``: the same doublet lattice, splines and modes at
    #: other reduced frequencies (the model file's k = 0 and its verification grid)
    forces: object = None


def solve(path, progress=None, machs=None):
    """Import a SOL 145 deck and run its flutter cases.

    Parameters
    ----------
    path : str
    progress : callable, optional
        ``progress(stage)`` between stages.
    machs : iterable of float, optional
        Mach numbers of the aerodynamic tables to compute (default: the MKAERO Mach numbers
        the FLUTTER cases use, or all where there is none).

    Returns
    -------
    Sol145Result
    """
    import time
    from ..aero import dlm, gaf, splines
    from ..analysis import pk
    say = progress or (lambda stage: None)
    t = {}
    t0 = time.perf_counter()
    deck = read_deck(path)
    sc0 = deck.subcases[0]
    s, a, m = structural_modes(deck, sc0)
    t['structure'] = time.perf_counter() - t0
    say(f'{a.K.shape[0]} degrees of freedom, {m.frequency.size} modes')
    lmodes = _param(deck, 'LMODES')
    nm = m.frequency.size if not lmodes else min(int(lmodes), m.frequency.size)
    phi = m.shapes[:, :nm]
    systems, grids, gcards = coordinate_systems(deck)
    gs = splines.GridSet(a.ids, [grids[g] for g in a.ids],
                         [g.axes for g in sorted(s.grids, key=lambda g: g.id)])
    am = aero_model(deck, systems)
    ops, unsplined, warnings = spline_operator(deck, am, gs, systems)
    if unsplined:
        warnings.append(f'{len(unsplined)} boxes are on no spline (they do not move): '
                        f'{unsplined[:10]}')
    H_load, H_col, D_col = splines.normal_operators(am.boxes, ops)
    tables = aero_tables(deck)
    if not tables:
        raise BulkError('no MKAERO1 / MKAERO2: no reduced frequencies', deck.path)
    plans = []
    for sc in deck.subcases:
        if sc.fmethod is None:
            continue
        f = deck.by_id('FLUTTER', sc.fmethod, None)
        meth = f.text(2, 'PK')
        if meth not in ('PK', 'PKNL'):
            raise BulkError(f'flutter method {meth} is not supported (PK, PKNL)', f.source,
                            f.where(2))
        if (f.text(6) or 'L') not in ('L', 'S'):
            raise BulkError('IMETH must be L or S', f.source, f.where(6))
        rho = _flfact(deck, f.integer(3, required=True), f, 3)
        mach = _flfact(deck, f.integer(4, required=True), f, 4)
        vel = _flfact(deck, f.integer(5, required=True), f, 5)
        for mm in mach:
            if not any(abs(mm - mk) < 1e-9 for mk in tables):
                raise BulkError(f'Mach {mm:g} is not an MKAERO Mach number ({sorted(tables)})',
                                f.source, f.where(4))
        if meth == 'PKNL':
            if not (rho.size == mach.size == vel.size):
                raise BulkError('PKNL needs as many densities, Mach numbers and velocities',
                                f.source, f.where(3))
            points = [(r, mm, np.array([v])) for r, mm, v in zip(rho, mach, vel)]
        else:
            points = [(r, mm, np.sort(np.unique(np.abs(vel)))) for r in rho for mm in mach]
        plans.append((sc, f, meth, points))
    wanted = sorted({p[1] for _, _, _, pts in plans for p in pts}) if machs is None \
        else sorted(machs)
    if not wanted:
        wanted = sorted(tables)
    qhh = {}
    t1 = time.perf_counter()
    for mach in wanted:
        key = next(mk for mk in tables if abs(mk - mach) < 1e-9)
        k = tables[key]
        if key >= 1.0:
            raise BulkError(f'Mach {key:g} is supersonic: the doublet-lattice method is '
                            'subsonic', deck.path, 'MKAERO1')
        say(f'doublet lattice at M = {key:g}: {am.boxes.n} boxes, {k.size} reduced '
            'frequencies')
        Qjj = dlm.aic(am.boxes, key, k, am.reference_length, symmetric=am.symmetric)
        qhh[key] = (k, gaf.generalized_forces(Qjj, k, am.reference_length, am.boxes,
                                              H_load, H_col, D_col, phi))
    t['aerodynamics'] = time.perf_counter() - t1
    t2 = time.perf_counter()
    cases = []
    damp_text = 'none'
    omega = 2 * np.pi * m.frequency[:nm]
    for sc, f, meth, points in plans:
        g, damp_text = _damping(deck, sc.sdamp, m.frequency[:nm])
        M = np.diag(m.mass[:nm])
        K = np.diag(m.stiffness[:nm])
        B = np.diag(g * omega * m.mass[:nm])
        for rho_ratio, mach, vel in points:
            key = next(mk for mk in qhh if abs(mk - mach) < 1e-9)
            k, Q = qhh[key]
            density = rho_ratio * am.rhoref
            model = SimpleNamespace(
                aero=SimpleNamespace(table_k=k, table_Q=Q, reference_length=am.reference_length,
                                     verify_k=None, kind='tabulated'),
                region_names=['deck'], regions=[SimpleNamespace(M=M, B=B, K=K, name='deck')],
                density=density, source=deck.path)
            if vel.size < 2:
                raise BulkError('the p-k scan needs two or more velocities', f.source,
                                f.where(5))
            res = pk.pk_flutter(model, 0, vel, interpolation='linear' if
                                (f.text(6) or 'L') == 'L' else 'cubic')
            fc = FlutterCase(sc.id, f.integer(1), meth, density, key, vel, res)
            fc.flutter_speed, fc.flutter_frequency, fc.flutter_mode = _crossing(res)
            cases.append(fc)
    t['flutter'] = time.perf_counter() - t2
    t['total'] = time.perf_counter() - t0

    def forces(mach, k):
        k = np.atleast_1d(np.asarray(k, float))
        Qjj = dlm.aic(am.boxes, mach, k, am.reference_length, symmetric=am.symmetric)
        return gaf.generalized_forces(Qjj, k, am.reference_length, am.boxes, H_load, H_col,
                                      D_col, phi)
    return Sol145Result(deck, s, a, m, am, gs, qhh, cases, unsplined, t, damp_text,
                        warnings=warnings, forces=forces)


def nastran_damping(zeta):
    """Nastran's DAMPING column g (positive: unstable) from a damping ratio (negative:
    unstable): ``p = omega (g / 2 + i)``, so ``g = -2 zeta / sqrt(1 - zeta^2)``.
    """
    zeta = np.asarray(zeta, float)
    return -2 * zeta / np.sqrt(np.maximum(1 - zeta ** 2, 1e-300))


def flutter_summary(result):
    """The flutter cases as Nastran's FLUTTER SUMMARY tables (text)."""
    lines = []
    b = result.aero.reference_length
    for case in result.cases:
        r = case.result
        for j, mode in enumerate(r.modes):
            lines.append('')
            lines.append(f'{"FLUTTER  SUMMARY":^100}')
            lines.append(f'       SUBCASE = {case.subcase}   FLUTTER {case.sid}   '
                         f'MODE = {mode + 1}   MACH NUMBER = {case.mach:.4f}   DENSITY = '
                         f'{case.density:.4E}   METHOD = {case.method}')
            lines.append('')
            lines.append('       KFREQ            1./KFREQ         VELOCITY            DAMPING'
                         '         FREQUENCY            COMPLEX   EIGENVALUE')
            for i, v in enumerate(r.speeds):
                f = r.frequency[i, j]
                w = 2 * np.pi * f
                kf = w * b / v
                g = nastran_damping(r.damping[i, j])
                re_ = 0.5 * g * w
                inv = f'{1 / kf:16.7E}' if kf > 0 else f'{"inf":>16}'
                lines.append(f'    {kf:10.4f}   {inv}  {v:16.7E}  {g:16.7E}  {f:16.7E}  '
                             f'{re_:16.7E}  {w:16.7E}')
        if case.flutter_speed is not None:
            lines.append(f'  flutter: subcase {case.subcase}, M {case.mach:g}, density '
                         f'{case.density:g}: mode {r.modes[case.flutter_mode] + 1} crosses '
                         f'zero damping at {case.flutter_speed:.1f} (velocity unit of the '
                         f'deck) and {case.flutter_frequency:.3f} Hz')
        else:
            lines.append(f'  flutter: subcase {case.subcase}, M {case.mach:g}, density '
                         f'{case.density:g}: no zero crossing of the elastic modes over '
                         f'{r.speeds[0]:g} to {r.speeds[-1]:g}')
        already = [int(r.modes[j]) + 1 for j in range(r.modes.size)
                   if r.damping[0, j] < -INERT]
        if already:
            lines.append(f'  unstable from the first velocity of the scan: modes {already}')
    return '\n'.join(lines)


def plot_vg(result, path):
    """A V-g and V-f figure (PNG) of every flutter case."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    cases = result.cases
    fig, axes = plt.subplots(2, len(cases), figsize=(6 * len(cases), 7), squeeze=False,
                             sharex='col')
    for col, case in enumerate(cases):
        r = case.result
        ax_g, ax_f = axes[0, col], axes[1, col]
        for j, mode in enumerate(r.modes):
            label = f'mode {mode + 1} ({result.modes.frequency[mode]:.2f} Hz)'
            # a real root (zeta -> 1) has g -> infinity: clipped to the axis' range
            ax_g.plot(r.speeds, np.clip(nastran_damping(r.damping[:, j]), -1.0, 1.0), '.-',
                      label=label)
            ax_f.plot(r.speeds, r.frequency[:, j], '.-', label=label)
        ax_g.axhline(0.0, color='k', lw=0.8)
        if case.flutter_speed is not None:
            ax_g.plot([case.flutter_speed], [0.0], 'kx', ms=10,
                      label=f'flutter {case.flutter_speed:.1f} m/s, '
                            f'{case.flutter_frequency:.3f} Hz')
            ax_f.plot([case.flutter_speed], [case.flutter_frequency], 'kx', ms=10)
        ax_g.set_title(f'subcase {case.subcase}: FLUTTER {case.sid} ({case.method}), '
                       f'M {case.mach:g}, rho {case.density:g} kg/m^3', fontsize=9)
        ax_g.set_ylabel('damping g (Nastran; > 0 unstable; clipped to +-1)')
        ax_f.set_ylabel('frequency [Hz]')
        ax_f.set_xlabel('velocity [m/s]')
        ax_g.grid(True, alpha=0.3)
        ax_f.grid(True, alpha=0.3)
        ax_g.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def nastran_qhh_order(deck):
    """The (Mach, k) of each Q_hh Nastran writes, in its order: MKAERO1 card by card, Mach
    by Mach, k by k; then MKAERO2's pairs.
    """
    out = []
    for c in deck.cards.get('MKAERO1', ()):
        ms = [c.real(i) for i in range(1, 9) if c.raw(i)]
        ks = [c.real(i) for i in range(9, 17) if c.raw(i)]
        out += [(m, k) for m in ms for k in ks]
    for c in deck.cards.get('MKAERO2', ()):
        out += [(c.real(j), c.real(j + 1)) for j in range(1, len(c.fields), 2) if c.raw(j)]
    return out


def compare_qhh(result, op4_path, modes=None):
    """Our Q_hh against Nastran's OP4 (``OUTPUT4 QHH``), element by element.

    The elastic modes both share (default: those of nonzero frequency among ours) are
    compared after a sign per mode (both sets are unit modal mass, ``NORM=MASS``, so only
    the sign of a shape is free): mode signs are chosen one by one, the first shared mode
    positive, each next one so that its coupling terms with the modes already signed agree
    best with Nastran's, summed over every k. The rigid-body modes (degenerate: any rotation
    of the two within their plane is a valid pair) are mapped by the orthogonal 2 x 2 (or
    n x n) rotation that best fits Nastran's elastic-rigid coupling terms (orthogonal
    Procrustes); their own block is then a check, not a fit.

    Returns
    -------
    dict
        ``points`` [(Mach, k)], ``elastic`` (indices), ``signs``, ``rotation``, per point the
        largest element difference relative to the largest element of Nastran's matrix
        (``rel_max``), and ``worst`` (its maximum), ``elastic_worst`` (the elastic block
        alone), ``ours`` and ``nastran`` (the normalized shared matrices, (n_points, n, n)).
    """
    from .nastran import read_op4_all
    mats = [m for m, _ in read_op4_all(op4_path, name='QHH')]
    order = nastran_qhh_order(result.deck)
    if len(mats) != len(order):
        raise BulkError(f'{len(mats)} QHH matrices, but the MKAERO cards give {len(order)} '
                        '(Mach, k) points', str(op4_path))
    freq = result.modes.frequency
    n = result.qhh[next(iter(result.qhh))][1].shape[1]
    elastic = [i for i in range(n) if freq[i] > 1e-3] if modes is None else list(modes)
    rigid = [i for i in range(n) if freq[i] <= 1e-3]
    pts, ours, theirs = [], [], []
    for (mach, k), Qn in zip(order, mats):
        key = next((m for m in result.qhh if abs(m - mach) < 1e-9), None)
        if key is None:
            continue
        kk, Q = result.qhh[key]
        j = int(np.argmin(np.abs(kk - k)))
        pts.append((mach, k))
        ours.append(Q[j][:n, :n])
        theirs.append(Qn[:n, :n])
    ours, theirs = np.array(ours), np.array(theirs)
    signs = np.ones(n)
    done = [elastic[0]]
    for i in elastic[1:]:
        agree = sum(np.sum((ours[:, i, j] * np.conj(theirs[:, i, j])
                            + ours[:, j, i] * np.conj(theirs[:, j, i])).real * signs[j])
                    for j in done)
        signs[i] = -1.0 if agree < 0 else 1.0
        done.append(i)
    T = np.diag(signs)
    rotation = None
    if rigid:
        # Nastran's Q[e, r] = S Q_ours[e, r] C: C from the coupling terms, both directions
        a = np.concatenate([np.concatenate([(T[np.ix_(elastic, elastic)] @ ours[p][np.ix_(
            elastic, rigid)]) for p in range(len(pts))]).real, np.concatenate([(
                T[np.ix_(elastic, elastic)] @ ours[p][np.ix_(elastic, rigid)])
                for p in range(len(pts))]).imag])
        b = np.concatenate([np.concatenate([theirs[p][np.ix_(elastic, rigid)]
                                            for p in range(len(pts))]).real,
                            np.concatenate([theirs[p][np.ix_(elastic, rigid)]
                                            for p in range(len(pts))]).imag])
        u, _, vt = np.linalg.svd(a.T @ b)
        rotation = u @ vt
        T[np.ix_(rigid, rigid)] = rotation
    shared = rigid + elastic
    norm_ours = np.array([(T.T @ q @ T)[np.ix_(shared, shared)] for q in ours])
    norm_theirs = theirs[:, shared][:, :, shared]
    scale = np.abs(norm_theirs).max(axis=(1, 2))
    rel = np.abs(norm_ours - norm_theirs).max(axis=(1, 2)) / scale
    ne = len(rigid)
    el = np.abs(norm_ours[:, ne:, ne:] - norm_theirs[:, ne:, ne:]).max(axis=(1, 2)) / \
        np.abs(norm_theirs[:, ne:, ne:]).max(axis=(1, 2))
    return {'points': pts, 'elastic': elastic, 'rigid': rigid, 'signs': signs[elastic],
            'rotation': rotation, 'rel_max': rel, 'worst': float(rel.max()),
            'elastic_rel_max': el, 'elastic_worst': float(el.max()), 'ours': norm_ours,
            'nastran': norm_theirs}


#: The model file's Roger fit takes the table's points up to this reduced frequency: the
#: flutter (k = omega b / U = 0.10 for the BAH wing at 393 m/s, 3.18 Hz) and the rigid-body
#: short period (p ~ 0.04 b / U) are there. Fitted over the whole table (to k = 10) four lags
#: cannot follow the wing-to-tail downwash lag (its phase turns by about 7.5 k: the tail sits
#: 15 m = 7.5 b aft) and miss the low-k forces by tens of percent; see the theory page.
FIT_K_MAX = 0.5

#: Reduced frequencies of the dense verification grid written with the model file.
VERIFY_COUNT = 40


def fit_lag_roots(k_fit, count):
    """The model file's lag roots: geometric from ``k_fit / 16`` to ``1.2 k_fit``."""
    return np.geomspace(k_fit / 16.0, 1.2 * k_fit, count)


def model_of(result, mach=None, lags=4, k_fit=FIT_K_MAX):
    """The imported deck as a model of the package (:mod:`aeroservo_sim.model.schema`): one
    linear region, the modal M, B, K, the doublet-lattice Q_hh(ik) at one Mach number as a
    tabulated table with Roger's fit.

    The fit (``lags`` roots, :func:`fit_lag_roots`) takes the table's points up to ``k_fit``
    and the steady Q(0), computed by the doublet lattice at k = 0 (a free aircraft's plunge
    column is exactly zero there), with ``A0 = Q(0)`` and the imaginary part exact at the
    lowest positive k (APCONST ``da0 = 1, da1 = 2``): the low-frequency slope is then the
    table's, so a pitch angle and the plunge rate that cancels it give no force and the
    rigid-body roots are a double zero and the short period (an unconstrained slope leaves a
    real root of either sign in proportion to its error). The whole table, on a dense grid of
    ``VERIFY_COUNT`` k over the deck's range, is the model's verification table (what the
    p-k method interpolates, and the fit is checked against).

    The deck's numbers are taken as SI (m, kg, s), as the BAH deck is; Nastran decks carry no
    unit, so a deck in other units needs converting first.

    Parameters
    ----------
    mach : float, optional
        Default: the Mach number of the first FLUTTER case that finds a flutter point, else
        of the first case, else the lowest tabulated.

    Returns
    -------
    (dict, dict)
        The model file's content and its arrays (``arrays.npz``).
    """
    if mach is None:
        found = [c for c in result.cases if c.flutter_speed is not None] or result.cases
        mach = found[0].mach if found else min(result.qhh)
    key = next((m for m in result.qhh if abs(m - mach) < 1e-9), None)
    if key is None:
        raise BulkError(f'no aerodynamic table at Mach {mach:g} (tables at '
                        f'{sorted(result.qhh)})', result.deck.path)
    from ..aero.rfa import Constraints, roger_fit
    from ..aero.verification import verification_grid, verify_fit
    k, Q = result.qhh[key]
    k_verify, Q_verify = None, None
    if result.forces is not None:
        k_verify = verification_grid(np.concatenate([[0.0], k]) if k[0] > 0 else k,
                                     VERIFY_COUNT)
        Q_verify = result.forces(key, k_verify)
    if k[0] > 0:
        # the steady term: the doublet lattice at k = 0 where it can be computed, else the
        # lowest k of the table standing for it (MSC's decks start at k = 0.001)
        Q0 = Q_verify[:1] if Q_verify is not None else Q[:1].real.astype(complex)
        k = np.concatenate([[0.0], k])
        Q = np.concatenate([Q0, Q])
    sel = k <= k_fit * (1 + 1e-12)
    need = min(k.size, (lags + 4) // 2 + 1)      # enough points for the terms of the fit
    if np.count_nonzero(sel) < need:
        sel = np.arange(k.size) < need
    m = result.modes
    nm = Q.shape[1]
    case = next((c for c in result.cases if abs(c.mach - key) < 1e-9), None)
    density = case.density if case else result.aero.rhoref
    g, _ = _damping(result.deck, None if case is None else next(
        (s.sdamp for s in result.deck.subcases if s.id == case.subcase), None),
        m.frequency[:nm])
    omega = 2 * np.pi * m.frequency[:nm]
    # a mode with no aerodynamic force (an in-plane mode of a planar wing: terms of round-off,
    # 1e-20 of the others) and no damping is a decoupled neutral oscillator: left out, as its
    # round-off sign would read as flutter at any speed
    big = np.abs(Q).max()
    keep = [i for i in range(nm) if g[i] > 0 or max(np.abs(Q[:, i, :]).max(),
                                                    np.abs(Q[:, :, i]).max()) >= 1e-12 * big]
    dropped = [i + 1 for i in range(nm) if i not in keep]
    Q = Q[:, keep][:, :, keep]
    k_table, Q_table = k, Q
    k, Q = k[sel], Q[sel]
    roots = fit_lag_roots(float(k[-1]), lags)
    constraints = Constraints(da0=1, da1=2) if k[0] == 0.0 and k.size > 1 else None
    fit = roger_fit(k, Q, roots, constraints)
    if Q_verify is None:
        k_verify, Q_verify = k_table, Q_table
    else:
        Q_verify = Q_verify[:, keep][:, :, keep]
    report = verify_fit(fit, k_verify, Q_verify, name='Q_hh')
    d = report.as_dict(per_k=False)
    d['worst_norm_error_at_fitted_k'] = verify_fit(fit, k, Q, name='Q_hh').worst
    d['fitted_k'] = [float(x) for x in k]
    lo = k_verify <= k[-1] * (1 + 1e-12)
    d['worst_norm_error_within_fitted_range'] = float(report.norm_error[lo].max())
    fit_report = {'Qhh': d, 'warnings': [report.warning()] if not report.ok else []}
    arrays = {'k': k, 'Qhh': Q, 'M': np.diag(m.mass[keep]), 'K': np.diag(m.stiffness[keep]),
              'B': np.diag((g * omega * m.mass[:nm])[keep]), 'phi': m.shapes[:, keep],
              'grid_ids': np.array(result.assembly.ids), 'k_verify': k_verify,
              'Qhh_verify': Q_verify}
    arrays['K'][np.abs(arrays['K']) < 1e-9 * np.abs(arrays['K']).max()] = 0.0
    speeds = case.velocities if case else np.array([1.0, 100.0])
    v_run = float(case.flutter_speed or speeds[len(speeds) // 2]) if case else 100.0
    name = os.path.splitext(os.path.basename(result.deck.path))[0]
    ref = {'npz': 'arrays.npz'}

    def arr(a):
        return dict(ref, array=a)
    model = {
        'name': name,
        'description': f'Imported from {os.path.basename(result.deck.path)} (Nastran SOL 145) '
                       f'by aeroservo-sim import-nastran: {nm} modes of the structure '
                       f'assembled from the deck, doublet-lattice Q_hh at M = {key:g}, '
                       f"Roger's fit with {lags} lag roots over k <= {k[-1]:g}, A0 = Q(0) and "
                       'the slope at the lowest k exact (the rigid-body modes), verified on '
                       f'{k_verify.size} k to {k_verify[-1]:g}. The '
                       "deck's units taken as SI."
                       + (f' Left out: mode(s) {dropped}, with neither aerodynamic force nor '
                          'damping (decoupled neutral oscillators).' if dropped else ''),
        'coordinates': [{'name': f'mode{i + 1}', 'unit': '-',
                         'description': f'mode {i + 1} ({m.frequency[i]:.3f} Hz), generalized '
                                        f'mass {m.mass[i]:.6g}'} for i in keep],
        'structure': {'M': arr('M'), 'B': arr('B'), 'K': arr('K')},
        'aerodynamics': {'type': 'tabulated', 'file': 'arrays.npz',
                         'reference_length': float(result.aero.reference_length),
                         'gust': False,
                         'rfa': dict({'method': 'roger',
                                      'lag_roots': [float(r) for r in roots]},
                                     **({'constraints': constraints.as_dict()}
                                        if constraints is not None else {})),
                         'verification': 'arrays.npz', 'fit_report': fit_report},
        'flight': {'density': float(density), 'speed': round(v_run, 3),
                   'speeds': [round(v_run, 3)],
                   'flutter_scan': [float(speeds[0]), float(speeds[-1]), 301]},
        # the shapes at the grids (six rows per grid, in its CD system): what a nonlinearity
        # overlay takes grid displacements and springs from (docs: nonlinearity overlay)
        'mode_shapes': {'npz': 'arrays.npz', 'shapes': 'phi', 'grids': 'grid_ids'},
    }
    return model, arrays


def write_model(result, folder, name=None, mach=None, lags=4):
    """Write :func:`model_of` as ``folder/<name>.yaml`` and ``folder/arrays.npz`` (each
    atomically: a failure leaves no partial file). Returns the model file's path.
    """
    import json
    import yaml
    model, arrays = model_of(result, mach, lags)
    name = name or f'{model["name"]}.yaml'
    report = {'deck': os.path.basename(result.deck.path),
              'frequencies_hz': [round(f, 6) for f in result.modes.frequency.tolist()],
              'flutter': [[c.subcase, c.mach, c.flutter_speed, c.flutter_frequency]
                          for c in result.cases]}
    text = ('# Generated by aeroservo-sim import-nastran: do not edit by hand; re-run the '
            f'importer.\n# Import report: {json.dumps(report)}\n'
            + yaml.safe_dump(model, sort_keys=False, width=100))
    from .build import write_model_files
    return write_model_files(folder, name, arrays, text)
