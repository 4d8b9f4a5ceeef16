"""ZAERO's free-format modal file (``ASSIGN FEM=file,FORM=FREE``).

The file holds, as free-field numbers (blank-separated, ``$`` starts a comment, blank lines
ignored):

1. the number of grid points and of modes: ``NGRID NMODE``;
2. per grid point its id and position in the basic system: ``ID X Y Z`` (NGRID lines);
3. per mode its circular frequency [rad/s] and generalized mass: ``OMEGA GM`` (NMODE lines);
4. per mode, per grid point, its id and the mode shape in the basic system:
   ``ID T1 T2 T3 R1 R2 R3`` (NMODE x NGRID lines).

This is the layout of ZAERO's example ``kussner.fre`` (one grid, one plunge mode) and of the
``.zaero`` file that OptiStruct writes for ZAERO (``PARAM,ZAERO``: number of grids and modes,
the grids' ids and coordinates, each mode's circular frequency and generalized mass, the
grids' translations and rotations, all in the basic system).

Numbers stay in the file's own units; conversion to SI happens in :mod:`.build` only.

References
----------
ZONA Technology, ZAERO User's Manual, Executive Control ``ASSIGN`` (FORM = FREE).
Altair OptiStruct Reference Guide, ``PARAM, ZAERO``.
"""
import numpy as np

from ..inputs import limits
from .bulk import BulkError, Card, parse_number, read_lines
from .nastran import ModalResults

__all__ = ['read_free_modes']


def _records(path):
    """The non-comment lines as ``(line number, fields)``."""
    lines = read_lines(path, limits.FEM_FILE_BYTES, 'modal file')
    out = []
    for n, ln in enumerate(lines, start=1):
        fields = ln.split('$')[0].replace(',', ' ').split()
        if fields:
            out.append((n, fields))
    return out


def read_free_modes(path):
    """Read a ZAERO free-format modal file into the f06 reader's :class:`ModalResults`.

    Parameters
    ----------
    path : str

    Returns
    -------
    ModalResults
        ``cards`` holds one GRID card per grid point (basic system, as the f06 echo would),
        ``eigenvalues`` omega^2, ``generalized_mass`` as given (not normalized), ``shapes``
        T1 ... R3 of each grid in the basic system.

    Raises
    ------
    BulkError
        Naming the file and the line, for a missing, extra or malformed record.
    """
    src = str(path)
    recs = _records(path)
    pos = 0

    def take(count, what):
        nonlocal pos
        if pos >= len(recs):
            raise BulkError(f'ends before {what}', src)
        n, fields = recs[pos]
        pos += 1
        if len(fields) != count:
            raise BulkError(f'{what} needs {count} numbers, got {len(fields)}', src,
                            f'line {n}')
        return n, [parse_number(v, src, f'line {n}') for v in fields]

    n, (ngrid, nmode) = take(2, 'the header NGRID NMODE')
    if ngrid != int(ngrid) or nmode != int(nmode) or ngrid < 1 or nmode < 1:
        raise BulkError(f'NGRID and NMODE must be positive whole numbers, got {ngrid:g} and '
                        f'{nmode:g}', src, f'line {n}')
    ngrid, nmode = int(ngrid), int(nmode)
    cards, ids = [], []
    for _ in range(ngrid):
        n, (gid, x, y, z) = take(4, 'a grid point ID X Y Z')
        if gid != int(gid) or int(gid) in ids:
            raise BulkError(f'grid id {gid:g} is not a new whole number', src, f'line {n}')
        ids.append(int(gid))
        cards.append(Card('GRID', [str(int(gid)), '0', repr(x), repr(y), repr(z), '0'], src, n))
    omega, gmass = np.zeros(nmode), np.zeros(nmode)
    for j in range(nmode):
        n, (om, gm) = take(2, f'mode {j + 1} OMEGA GM')
        if not gm > 0:
            raise BulkError(f'generalized mass of mode {j + 1} must be > 0, got {gm:g}', src,
                            f'line {n}')
        omega[j], gmass[j] = om, gm
    order = sorted(ids)
    shapes = np.zeros((6 * ngrid, nmode))
    for j in range(nmode):
        seen = set()
        for _ in range(ngrid):
            n, vals = take(7, f'a mode {j + 1} shape ID T1 T2 T3 R1 R2 R3')
            gid = int(vals[0])
            if vals[0] != gid or gid not in ids or gid in seen:
                raise BulkError(f'mode {j + 1} names grid {vals[0]:g}, which is not a grid '
                                'point of the file or is given twice', src, f'line {n}')
            seen.add(gid)
            g = order.index(gid)
            shapes[6 * g:6 * g + 6, j] = vals[1:]
    if pos < len(recs):
        raise BulkError(f'has {len(recs) - pos} records after the last mode shape', src,
                        f'line {recs[pos][0]}')
    return ModalResults(cards, omega ** 2, gmass, order, shapes)
