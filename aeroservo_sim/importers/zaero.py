"""ZAERO input decks (and the Nastran bulk data they assign): the cards the NLFLTR module reads.

The deck's own units are kept here (ZAERO's ``AEROZ`` FMMUNIT / FMLUNIT say which); every
conversion to SI happens once, in :mod:`.build`.

Cards read (ZAERO 9.x User's Manual, Bulk Data section; Nastran Quick Reference Guide for
GRID and CORD2R):

``ASSIGN`` (executive control), ``AEROZ`` (ACSID, XZSYM, FLIP, FMMUNIT, FMLUNIT, REFC, REFB,
REFS, REFX/Y/Z), ``MKAEROZ`` (IDMK, MACH, ..., reduced frequencies k = omega (REFC/2) / V),
``FIXMDEN`` (density, units, velocities), ``FLUTTER``, ``AEROLAG`` (number of lags and
optional values), ``CAERO7`` (a wing macroelement: NSPAN and NCHORD are numbers of division
*points*, LSPAN an AEFACT of spanwise percentages), ``AEFACT``, ``PANLST3`` (all boxes of the
named macroelements), ``PANLST1`` (MACROID and the corner boxes of a rectangle of its boxes),
``PANLST2`` (MACROID and box ids, with THRU), ``SET1`` (with THRU), ``SPLINE1`` (surface
spline: EID, MODEL, CP, SETK, SETG, DZ; the plane is the xy plane of CP, without CP the plane
of the boxes it splines), ``SPLINE2`` (beam
spline: EID, MODEL, SETK, SETG,
DZ, EPS, CP, CURV; the beam axis is the y axis of CP), ``SPLINE3`` (EID, MODEL, CP, SETK,
SETG), ``ATTACH`` (EID, MODEL, SETK, IDGRID: the boxes move rigidly with one grid),
``CORD2R``, ``GRID``, ``DMI`` / ``DMIL`` (real column matrices), ``MLDTRIM`` (SETID,
gravity, load factor, ..., DMI name of the modal trim vector; then trim variables and values),
``DGUST`` (ID, type, LG, WG/V, X0, TMAX, DT), ``NLFLTR`` (nonlinear parameters and the table
of NLSYSM ids over their breakpoints), ``NLSYSM``, ``MLDPRNT``.
"""
import os
import re
from dataclasses import dataclass, field

import numpy as np

from ..inputs import limits
from .bulk import BulkError, read_cards, read_lines, split_sections

__all__ = ['ZaeroDeck', 'read_deck', 'Macroelement', 'Spline', 'CoordinateSystem',
           'NonlinearTable', 'read_bulk_file']


@dataclass
class CoordinateSystem:
    """A rectangular system: ``origin`` and rows of ``axes`` = unit x, y, z in basic."""

    cid: int
    origin: np.ndarray
    axes: np.ndarray

    def to_basic(self, p):
        """Position given in this system -> basic."""
        return self.origin + np.asarray(p, float) @ self.axes

    def vector_to_basic(self, v):
        return np.asarray(v, float) @ self.axes

    def to_local(self, p):
        return (np.asarray(p, float) - self.origin) @ self.axes.T


BASIC = CoordinateSystem(0, np.zeros(3), np.eye(3))


def cord2r(card, systems):
    """The CORD2R card as a :class:`CoordinateSystem` (A origin, B on +z, C in the xz plane)."""
    cid = card.integer(1, required=True)
    rid = card.integer(2, 0)
    vals = [card.real(i, required=True) for i in range(3, 12)]
    ref = systems.get(rid)
    if ref is None:
        raise BulkError(f'reference system {rid} is not defined (before this card)',
                        card.source, card.where(2))
    a, b, c = (ref.to_basic(vals[3 * i:3 * i + 3]) for i in range(3))
    z = b - a
    if np.linalg.norm(z) == 0:
        raise BulkError('points A and B coincide', card.source, card.where(6))
    z /= np.linalg.norm(z)
    x = (c - a) - np.dot(c - a, z) * z
    if np.linalg.norm(x) < 1e-12 * max(1.0, np.linalg.norm(c - a)):
        raise BulkError('point C lies on the z axis', card.source, card.where(9))
    x /= np.linalg.norm(x)
    return CoordinateSystem(cid, a, np.array([x, np.cross(z, x), z]))


@dataclass
class Macroelement:
    """A CAERO7 wing macroelement: leading-edge root/tip points and chords in basic."""

    wid: int
    label: str
    root: np.ndarray
    root_chord: float
    tip: np.ndarray
    tip_chord: float
    span_fractions: np.ndarray      # 0 ... 1, NSPAN points
    chord_fractions: np.ndarray     # 0 ... 1, NCHORD points

    @property
    def n_boxes(self):
        return (self.span_fractions.size - 1) * (self.chord_fractions.size - 1)


@dataclass
class Spline:
    """SPLINE1 (``kind='surface'``, the plane = xy of ``cp``), SPLINE2 (``kind='beam'``,
    axis = y of ``cp``) or SPLINE3 (``kind='rigid'``).

    ``labels`` are the macroelements it covers; ``boxes`` maps a label to the box ids it
    takes of that macroelement (ZAERO numbers a CAERO7's boxes from its WID, chordwise first),
    or is None for all boxes of every label (PANLST3).
    """

    eid: int
    kind: str
    labels: list
    grids: list
    cp: int = 0
    boxes: dict = None
    dz: float = 0.0
    source: str = ''


@dataclass
class NonlinearTable:
    """NLFLTR: one or two nonlinear parameters and the NLSYSM id at each (row, column)
    breakpoint; with one parameter the table has one column (a dummy breakpoint).

    ``parameters`` holds, per parameter, its terms ``[(kind, grid, scale), ...]`` (a
    parameter may be a sum of terms: the freeplay example's beta = R2(2) - R2(1)).
    """

    setid: int
    flutter_id: int
    mldstat: int
    dgust: int
    mldtime: int
    mldprnt: int
    parameters: list            # [[(kind, grid, scale), ...], ...] e.g. [[('FORCET1', 1, 1.)]]
    interpolation: str
    column_breakpoints: np.ndarray
    row_breakpoints: np.ndarray
    systems: np.ndarray         # (n_rows, n_cols) NLSYSM ids


@dataclass
class ZaeroDeck:
    """The parsed deck (deck units). Build with :func:`read_deck`."""

    path: str
    assigns: list
    cards: list
    systems: dict
    aefact: dict
    sets: dict
    macroelements: list
    splines: list
    dmi: dict
    nlfltr: list                 # NLFLTR cards; parsed by nonlinear_tables()
    case_control: list = field(default_factory=list)
    unsupported_splines: list = field(default_factory=list)   # cards of NOT_SUPPORTED
    cpfact: list = field(default_factory=list)    # CPFACT as CpFactor (or why it is not read)

    def box_ids(self):
        """The box id of each box, in the order of the macroelements' boxes (a CAERO7's from
        its WID, chordwise first).
        """
        if not self.macroelements:
            return np.zeros(0, int)
        return np.concatenate([m.wid + np.arange(m.n_boxes) for m in self.macroelements])

    def panel_mask(self, boxes, labels, ids):
        """The boxes of a panel list ``(labels, {label: box ids} or None)``."""
        mask = boxes.select(labels)
        if ids is not None:
            mask &= np.array([bool(lab in ids and b in ids[lab])
                              for lab, b in zip(boxes.label, self.box_ids())])
        return mask

    def pressure_weights(self, boxes, kind):
        """The CPFACT factor of each box (1 where none applies) for the forces of ``kind``
        (``'FEM'``: the structural modes', ``'GUST'``: the gust's).
        """
        w = np.ones(boxes.n)
        for f in self.cpfact:
            if isinstance(f, BulkError):
                raise f
            if f.kind == kind:
                for labels, ids in f.panels:
                    w[self.panel_mask(boxes, labels, ids)] *= f.factor
        return w

    def first(self, name, required=True):
        hits = [c for c in self.cards if c.name == name]
        if not hits:
            if required:
                raise BulkError(f'the deck has no {name} card', self.path)
            return None
        return hits[0]

    def all(self, name):
        return [c for c in self.cards if c.name == name]

    def nonlinear_tables(self):
        """The NLFLTR cards as :class:`NonlinearTable` (two force-type parameters)."""
        return [_nlfltr(c) for c in self.nlfltr]

    def assigned(self, key):
        """Files assigned by ``ASSIGN key=...``: list of (file, options dict)."""
        return [(f, o) for k, f, o in self.assigns if k == key.upper()]


def _assigns(executive, path):
    out = []
    for n, ln in executive:
        s = ln.split('$')[0].strip()
        if not s.upper().startswith('ASSIGN'):
            continue
        body = s[6:].strip()
        key, _, rest = body.partition('=')
        parts = [p.strip() for p in rest.split(',')]
        if not parts or not parts[0]:
            raise BulkError('ASSIGN without a file name', path, f'line {n}')
        opts = {}
        for p in parts[1:]:
            k, _, v = p.partition('=')
            opts[k.strip().upper()] = v.strip()
        out.append((key.strip().upper(), parts[0], opts))
    return out


def _set1(card, start=2):
    sid = card.integer(1, required=True)
    ids, i = [], start
    raw = [card.raw(j) for j in range(start, len(card.fields) + 1)]
    while i - start < len(raw):
        v = raw[i - start]
        if v is None:
            i += 1
            continue
        if v.upper() == 'THRU':
            lo = ids[-1] if ids else None
            hi = card.integer(i + 1, required=True)
            if lo is None or hi < lo:
                raise BulkError(f'THRU needs an increasing range, got {lo} THRU {hi}',
                                card.source, card.where(i))
            ids.extend(range(lo + 1, hi + 1))
            i += 2
            continue
        ids.append(card.integer(i, required=True))
        i += 1
    return sid, ids


def _caero7(card, aefact):
    wid = card.integer(1, required=True)
    label = card.text(2, required=True)
    acoord = card.integer(3, 0)
    if acoord != 0:
        raise BulkError('only ACOORD = 0 (basic) is supported', card.source, card.where(3))
    nspan = card.integer(4, required=True)
    nchord = card.integer(5, required=True)
    lspan = card.integer(6, 0)
    if nspan < 2 or nchord < 2:
        raise BulkError(f'NSPAN and NCHORD count division points and must be >= 2, got '
                        f'{nspan}, {nchord}', card.source, card.where(4))
    root = np.array([card.real(i, 0.0) for i in (9, 10, 11)])
    rch = card.real(12, required=True)
    lrchd = card.integer(13, 0)
    tip = np.array([card.real(i, 0.0) for i in (17, 18, 19)])
    tch = card.real(20, required=True)
    ltchd = card.integer(21, 0)
    if lrchd or ltchd:
        raise BulkError('non-uniform chordwise divisions (LRCHD/LTCHD) are not supported',
                        card.source, card.where(13))
    if lspan:
        if lspan not in aefact:
            raise BulkError(f'AEFACT {lspan} is not defined', card.source, card.where(6))
        span = np.asarray(aefact[lspan], float) / 100.0
        if span.size != nspan:
            raise BulkError(f'AEFACT {lspan} has {span.size} values but NSPAN is {nspan}',
                            card.source, card.where(6))
    else:
        span = np.linspace(0.0, 1.0, nspan)
    if np.any(np.diff(span) <= 0) or abs(span[0]) > 1e-9 or abs(span[-1] - 1) > 1e-9:
        raise BulkError('spanwise divisions must increase from 0 to 100 %', card.source,
                        card.where(6))
    if not (rch > 0 and tch > 0):
        raise BulkError('chords must be > 0', card.source, card.where(12))
    return Macroelement(wid, label, root, rch, tip, tch, span, np.linspace(0.0, 1.0, nchord))


@dataclass
class CpFactor:
    """A CPFACT card as the importer applies it: the boxes' pressures of ``kind`` (``FEM``,
    the structural modes'; ``GUST``, the gust's) times ``factor`` at every Mach number and
    reduced frequency, on the boxes of its panel lists (``(labels, ids or None)`` each).
    """

    kind: str
    factor: float
    panels: list


def _cpfact(c, panlst):
    """CPFACT (SETID, IDMK, SYM, ALL, FEM or GUST, ALL, real and imaginary factor, then the
    PANLST ids): the one form read, a real factor for all modes at all k; any other names
    its field.
    """
    kind = c.text(5).upper()
    if kind not in ('FEM', 'GUST'):
        raise BulkError(f"CPFACT: only the FEM and GUST forms are read, got {c.text(5)!r}",
                        c.source, c.where(5))
    for i in (4, 6):
        if c.text(i).upper() != 'ALL':
            raise BulkError(f"CPFACT: only ALL is read in field {i + 1}, got {c.text(i)!r}",
                            c.source, c.where(i))
    re_, im = c.real(7, 1.0), c.real(8, 0.0)
    if im != 0.0:
        raise BulkError(f'CPFACT: a complex factor ({re_:g}, {im:g}) is not applied (real '
                        'factors only)', c.source, c.where(8))
    panels = []
    for i in range(9, len(c.fields) + 1):
        if not c.raw(i):
            continue
        sid = c.integer(i)
        if sid not in panlst:
            raise BulkError(f'panel list (PANLST1/2/3) {sid} is not defined', c.source,
                            c.where(i))
        if isinstance(panlst[sid], BulkError):
            raise panlst[sid]
        panels.append(panlst[sid])
    if not panels:
        raise BulkError('CPFACT names no panel list', c.source, c.where(9))
    return CpFactor(kind, re_, panels)


def _panel_lists(cards, macros):
    """PANLST1 (SETID, MACROID, BOX1, BOX2: the boxes of the rectangle with corners BOX1 and
    BOX2), PANLST2 (SETID, MACROID, box ids with THRU) and PANLST3 (SETID, labels: all boxes)
    -> {SETID: (labels, {label: set of box ids} or None)}. Box ids of a CAERO7 run from its
    WID, chordwise first then strip by strip.
    """
    by_wid = {m.wid: m for m in macros}
    out = {}
    for c in cards:
        if c.name == 'PANLST3':
            out[c.integer(1, required=True)] = (
                [c.text(i) for i in range(2, len(c.fields) + 1) if c.raw(i)], None)
        elif c.name in ('PANLST1', 'PANLST2'):
            sid, wid = c.integer(1, required=True), c.integer(2, required=True)
            m = by_wid.get(wid)
            if m is None:                 # raised if a SPLINE1/2/3 uses it (not a SPLINE0)
                out[sid] = BulkError(f'MACROID {wid} is not a CAERO7 of the deck', c.source,
                                     c.where(2))
                continue
            nchord = m.chord_fractions.size - 1
            first, last = m.wid, m.wid + m.n_boxes - 1
            if c.name == 'PANLST1':
                b1 = c.integer(3, required=True)
                b2 = c.integer(4, b1)
                ids = set()
                for b in (b1, b2):
                    if not first <= b <= last:
                        raise BulkError(f'box {b} is not a box of CAERO7 {wid} ({first}-{last})',
                                        c.source, c.where(3))
                (s1, c1), (s2, c2) = (divmod(b - first, nchord) for b in (b1, b2))
                for s_ in range(min(s1, s2), max(s1, s2) + 1):
                    for c_ in range(min(c1, c2), max(c1, c2) + 1):
                        ids.add(first + s_ * nchord + c_)
            else:
                _sid, raw = _set1(c, start=3)
                ids = set(raw)
                bad = sorted(b for b in ids if not first <= b <= last)
                if bad:
                    raise BulkError(f'boxes {bad[:5]} are not boxes of CAERO7 {wid} '
                                    f'({first}-{last})', c.source, c.where(3))
            entry = out.get(sid, ([], {}))
            if isinstance(entry, BulkError):
                continue
            labels, boxes = entry
            if boxes is None:
                raise BulkError(f'panel list {sid} is defined twice', c.source, c.where(1))
            if m.label not in labels:
                labels.append(m.label)
            boxes.setdefault(m.label, set()).update(ids)
            out[sid] = (labels, boxes)
    return out


def _dmi(cards, path):
    """DMI headers with DMIL (or DMI) column entries -> {name: ndarray (rows, cols)}."""
    out = {}
    for h in [c for c in cards if c.name == 'DMI' and c.raw(2) == '0']:
        name = h.text(1, required=True)
        rows, cols = h.integer(7, required=True), h.integer(8, required=True)
        tin = h.integer(4, 1)
        if tin not in (1, 2):
            raise BulkError('only real DMI matrices (TIN 1 or 2) are supported', path,
                            h.where(4))
        mat = np.zeros((rows, cols))
        for c in cards:
            if c.name in ('DMIL', 'DMI') and c.text(1) == name and c.raw(2) != '0':
                j = c.integer(2, required=True)
                i = c.integer(3, required=True)
                vals = c.reals(4)
                if not 1 <= j <= cols or i < 1 or i - 1 + len(vals) > rows:
                    raise BulkError(f'entries of column {j} from row {i} do not fit the '
                                    f'{rows} x {cols} matrix', path, c.where(2))
                mat[i - 1:i - 1 + len(vals), j - 1] = vals
        out[name] = mat
    return out


def _nlfltr(card):
    """NLFLTR: SETID, FLUTTER, ..., MLDPRNT (fields 1-8); from field 9 two parameter blocks
    of 8 fields (an integer, then terms TYPE GRID SCALE until NONE or the block's end; a
    block without terms is no parameter: the freeplay example's second block); then INTERP
    and up to seven column breakpoints (the second parameter's; one dummy with one
    parameter), then one 8-field line per row breakpoint (the first parameter's): its value
    and the NLSYSM id at each column breakpoint. The leading integer of a parameter block is
    not interpreted.
    """
    f = card
    setid = f.integer(1, required=True)
    params = []
    i = 9
    for _block in range(2):
        if not (f.raw(i) or '').lstrip('+').isdigit():
            break
        terms, j = [], i + 1
        while j + 1 < i + 8:
            kind = f.text(j)
            if kind is None or kind.upper() == 'NONE':
                break
            terms.append((kind.upper(), f.integer(j + 1, required=True), f.real(j + 2, 1.0)))
            j += 3
        if terms:
            params.append(terms)
        i += 8
    interp = f.text(i, required=True)
    if interp.upper() != 'LINEAR':
        raise BulkError(f'interpolation {interp!r} is not supported (LINEAR)', card.source,
                        card.where(i))
    cols = np.array(f.reals(i + 1, i + 7))
    if cols.size == 0:
        raise BulkError('the table has no column breakpoints', card.source, card.where(i + 1))
    rows, table = [], []
    i += 8
    while i <= len(f.fields):
        vals = [f.raw(j) for j in range(i, i + 8)]
        if vals[0] is None:
            break
        rows.append(f.real(i, required=True))
        ids = [f.integer(j, required=True) for j in range(i + 1, i + 1 + cols.size)]
        table.append(ids)
        i += 8
    if not 1 <= len(params) <= 2 or not rows:
        raise BulkError(f'expected one or two nonlinear parameters and a table, got '
                        f'{len(params)} parameters and {len(rows)} rows', card.source,
                        card.where(9))
    return NonlinearTable(setid, f.integer(3, 0), f.integer(5, 0), f.integer(6, 0),
                          f.integer(7, 0), f.integer(8, 0), params, interp, cols,
                          np.array(rows), np.array(table))


_SPLINES = 'SPLINE1, SPLINE2, SPLINE3, ATTACH'
_BODIES = 'bodies: the doublet lattice has lifting surfaces (CAERO7) only'
_CORRECTIONS = 'aerodynamic corrections are not applied'
_TRANSONIC = 'transonic aerodynamics (ZTAIC, ZTRAN) are not available'
#: Cards whose effect the imported model would lack: the importer refuses the deck at the
#: first of them (one line naming the card and its line).
NOT_SUPPORTED = {'SPLINE0': _SPLINES, 'BODY7': _BODIES, 'PBODY7': _BODIES,
                 'WT1AJJ': _CORRECTIONS, 'WT2AJJ': _CORRECTIONS,
                 'WTUCP': _CORRECTIONS, 'CELLWNG': _TRANSONIC, 'CELLBOX': _TRANSONIC,
                 'INPCFD': _TRANSONIC}


#: An ``INCLUDE`` card: the name, then the file (quoted or not) on the same line.
_INCLUDE = re.compile(r"^INCLUDE(?:\s+|\s*,\s*)(?:'([^']*)'|\"([^\"]*)\"|(\S.*?))\s*$",
                      re.IGNORECASE)


def read_bulk_file(path):
    """All cards of a file (sections split at CEND / BEGIN BULK when present), with the
    cards of the files its bulk data's ``INCLUDE`` cards name in their place.

    ``INCLUDE file`` (or ``INCLUDE 'file'``, Nastran's form) names a file relative to the
    folder of the file holding the card; each included file is bulk data only (its own
    ``INCLUDE`` cards are followed, at most :data:`~aeroservo_sim.inputs.limits.INCLUDE_DEPTH`
    deep). Each file is a regular file of at most :data:`~aeroservo_sim.inputs.limits.
    DECK_FILE_BYTES`, and the deck with all it includes at most :data:`~aeroservo_sim.inputs.
    limits.DECK_TOTAL_BYTES`.

    Raises
    ------
    BulkError
        Naming the file, or the ``INCLUDE`` card and its line for a file it cannot include
        (missing, unreadable, a folder or device, too large, or including itself).
    """
    path = str(path)
    budget = [limits.DECK_TOTAL_BYTES]
    lines = _deck_lines(path, budget, 'ZAERO deck')
    executive, case, bulk = split_sections(lines)
    return executive, case, _bulk_cards(bulk, path, budget, (os.path.realpath(path),))


def _deck_lines(path, budget, what):
    lines = read_lines(path, limits.DECK_FILE_BYTES, what)
    budget[0] -= sum(len(ln) + 1 for ln in lines)
    if budget[0] < 0:
        raise BulkError(f'the deck with the files it includes is larger than '
                        f'{limits.DECK_TOTAL_BYTES // limits.MIB} MB, the limit (see the '
                        'README, "Safety of inputs")', path)
    return lines


def _bulk_cards(numbered, path, budget, chain):
    """The cards of bulk-data lines ``numbered`` of ``path``, ``INCLUDE`` cards replaced by
    the cards of the files they name; ``chain`` the real paths of the including files.
    """
    cards, segment = [], []
    for lineno, raw in numbered:
        text = raw.split('$')[0].rstrip()
        if text.strip().upper().startswith('ENDDATA'):
            segment.append((lineno, raw))
            break
        if not text.upper().startswith('INCLUDE'):          # the card name from column 1
            segment.append((lineno, raw))
            continue
        cards += read_cards(segment, path)
        segment = []
        where = f'INCLUDE (line {lineno})'
        m = _INCLUDE.match(text)
        name = next((g for g in m.groups() if g is not None), '') if m else ''
        if not name.strip():
            raise BulkError('INCLUDE names no file', path, where)
        target = os.path.join(os.path.dirname(os.path.abspath(path)), name.strip())
        if os.path.realpath(target) in chain:
            raise BulkError(f'{name.strip()!r} includes itself (through {len(chain)} '
                            'file(s))', path, where)
        if len(chain) > limits.INCLUDE_DEPTH:
            raise BulkError(f'INCLUDE nested more than {limits.INCLUDE_DEPTH} deep', path,
                            where)
        try:
            lines = _deck_lines(target, budget, 'included file')
        except BulkError as exc:
            raise BulkError(f'cannot include {name.strip()!r}: {exc.message}', path,
                            where) from None
        try:
            cards += _bulk_cards(list(enumerate(lines, start=1)), target, budget,
                                 chain + (os.path.realpath(target),))
        except BulkError as exc:                  # the included file's own error, in context
            raise BulkError(str(exc), path, where) from None
    return cards + read_cards(segment, path)


def read_deck(path, extra_cards=()):
    """Read a ZAERO input deck.

    Parameters
    ----------
    path : str
        The ``.inp`` file.
    extra_cards : iterable of Card
        Cards from elsewhere (the f06 bulk-data echo: GRID, CORD2R) made available for
        coordinate systems.

    Returns
    -------
    ZaeroDeck
    """
    path = str(path)
    executive, case, cards = read_bulk_file(path)
    if not cards:
        raise BulkError('no bulk data (BEGIN BULK ... ENDDATA) in the deck', path)
    systems = {0: BASIC}
    for c in list(extra_cards) + cards:
        if c.name == 'CORD2R':
            cs = cord2r(c, systems)
            systems[cs.cid] = cs
        elif c.name in ('CORD1R', 'CORD2C', 'CORD2S', 'CORD1C', 'CORD1S'):
            raise BulkError(f'{c.name} is not supported (only CORD2R)', c.source, c.where(1))
    aefact = {}
    for c in cards:
        if c.name == 'AEFACT':
            aefact[c.integer(1, required=True)] = c.reals(2)
    sets = dict(_set1(c) for c in cards if c.name == 'SET1')
    macros = [_caero7(c, aefact) for c in cards if c.name == 'CAERO7']
    panlst = _panel_lists(cards, macros)
    splines, unsupported, cpfact = [], [], []
    for c in cards:
        if c.name in ('SPLINE1', 'SPLINE2', 'SPLINE3'):
            eid = c.integer(1, required=True)
            kf, gf = (3, 4) if c.name == 'SPLINE2' else (4, 5)
            setk, setg = c.integer(kf, required=True), c.integer(gf, required=True)
            if setk not in panlst:
                raise BulkError(f'panel list (PANLST1/2/3) {setk} is not defined', c.source,
                                c.where(kf))
            if isinstance(panlst[setk], BulkError):
                raise panlst[setk]
            if setg not in sets:
                raise BulkError(f'SET1 {setg} is not defined', c.source, c.where(gf))
            cpf = {'SPLINE1': 3, 'SPLINE2': 7, 'SPLINE3': None}[c.name]
            cp = c.integer(cpf, 0) if cpf else 0
            if cp not in systems:
                raise BulkError(f'coordinate system {cp} is not defined', c.source,
                                c.where(cpf))
            dz = c.real(6, 0.0) if c.name == 'SPLINE1' else 0.0
            if dz < 0:
                raise BulkError(f'DZ must be >= 0, got {dz}', c.source, c.where(6))
            labels, boxes = panlst[setk]
            kind = {'SPLINE1': 'surface', 'SPLINE2': 'beam', 'SPLINE3': 'rigid'}[c.name]
            splines.append(Spline(eid, kind, labels, sets[setg], cp, boxes, dz,
                                  f'{c.name} (line {c.line})'))
        elif c.name == 'ATTACH':
            # EID, MODEL, SETK, IDGRID: the boxes move rigidly with one grid
            eid, setk, gid = (c.integer(i, required=True) for i in (1, 3, 4))
            if setk not in panlst:
                raise BulkError(f'panel list (PANLST1/2/3) {setk} is not defined', c.source,
                                c.where(3))
            if isinstance(panlst[setk], BulkError):
                raise panlst[setk]
            labels, boxes = panlst[setk]
            splines.append(Spline(eid, 'rigid', labels, [gid], 0, boxes, 0.0,
                                  f'ATTACH (line {c.line})'))
        elif c.name == 'CPFACT':
            try:                  # (raised by the import, not by reading the deck's geometry)
                cpfact.append(_cpfact(c, panlst))
            except BulkError as exc:
                cpfact.append(exc)
        elif c.name in NOT_SUPPORTED:
            unsupported.append(c)
    labels = {m.label for m in macros}
    for s in splines:
        for lab in s.labels:
            if lab not in labels:
                raise BulkError(f'the panel list names {lab!r}, which no CAERO7 defines', path,
                                f'SPLINE {s.eid}')
    nl = [c for c in cards if c.name == 'NLFLTR']
    return ZaeroDeck(path, _assigns(executive, path), cards, systems, aefact, sets, macros,
                     splines, _dmi(cards, path), nl, case, unsupported, cpfact)


def resolve(deck, filename):
    """A file named in the deck, relative to the deck's folder."""
    return os.path.join(os.path.dirname(os.path.abspath(deck.path)), filename)
