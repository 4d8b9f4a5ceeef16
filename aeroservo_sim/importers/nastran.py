"""Nastran output files: ASCII OP4 matrices and the f06 tables of a modal analysis.

* OP4 (``OUTPUT4``, formatted): a header ``NCOL NROW NF NTYPE NAME FORMAT``, then per
  column records ``ICOL IROW NW`` followed by NW values from row IROW on; a record with
  ICOL > NCOL ends the matrix (MSC Nastran DMAP Programmer's Guide, OUTPUT4). Real single and
  double precision, dense (non-BIGMAT) records, several strings per column.
* f06: the sorted bulk-data echo (cards after ``S O R T E D   B U L K   D A T A   E C H O``),
  the ``R E A L   E I G E N V A L U E S`` table and the ``R E A L   E I G E N V E C T O R``
  tables (grid points, T1 ... R3 in each grid's displacement coordinate system).

Numbers stay in the file's own units; conversion to SI happens in :mod:`.build` only.
"""
import re

import numpy as np

from ..inputs import limits
from .bulk import BulkError, parse_number, read_cards, read_lines

__all__ = ['read_op4', 'read_op4_all', 'read_f06', 'ModalResults']


def _read_text(path, limit, what):
    return read_lines(path, limit, what)


def _numbers(line, width=16):
    """Fixed-width E-format values of one OP4 line (``1P,5E16.9``: five of 16 columns)."""
    out = []
    for i in range(0, len(line.rstrip()), width):
        chunk = line[i:i + width].strip()
        if chunk:
            out.append(parse_number(chunk))
    return out


def read_op4(path, expected_shape=None, name=None):
    """Read the first (or the named) matrix of an ASCII OP4 file.

    Parameters
    ----------
    path : str
    expected_shape : tuple of int, optional
        ``(rows, cols)``; a different size raises :class:`BulkError`.
    name : str, optional
        Matrix name in the header; default the first matrix.

    Returns
    -------
    matrix : ndarray (rows, cols)
        Real (NTYPE 1, 2) or complex (NTYPE 3, 4: each record's values are real and
        imaginary parts in turn, NW counting both).
    header_name : str
    """
    for mat, mname in read_op4_all(path, name=name, first=True):
        if expected_shape is not None and mat.shape != tuple(expected_shape):
            raise BulkError(f'has shape {mat.shape} but should be {tuple(expected_shape)}',
                            str(path), mname)
        return mat, mname
    raise BulkError(f'no matrix named {name!r}', str(path))


def read_op4_all(path, name=None, first=False):
    """Every matrix of an ASCII OP4 file (or those named ``name``), in file order.

    Nastran's ``OUTPUT4`` of a list of matrices (QHH of each Mach number and reduced
    frequency) writes them one after the other under the same name.

    Returns
    -------
    list of (ndarray, str)
        Each matrix (real or complex) and its header name.
    """
    lines = _read_text(path, limits.MATRIX_FILE_BYTES, 'OP4 matrix file')
    out = []
    i = 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        head = lines[i]
        # fixed columns (4I8, A8, format): "     432     432       1       2SKGG    1P,5E16.9"
        try:
            ncol, nrow, form, ntype = (int(head[8 * j:8 * j + 8]) for j in range(4))
        except ValueError:
            raise BulkError('the OP4 header does not start with four 8-column integers '
                            '(NCOL NROW NF NTYPE)', str(path), f'line {i + 1}') from None
        mname = head[32:40].strip() or f'matrix at line {i + 1}'
        fmt = re.search(r'(\d+)E(\d+)\.(\d+)', head)
        width = int(fmt.group(2)) if fmt else 16
        if nrow < 0:
            raise BulkError('BIGMAT (sparse) OP4 records are not supported; write the matrix '
                            'with OUTPUT4 in the dense form', str(path), f'{mname} header')
        if ntype not in (1, 2, 3, 4):
            raise BulkError(f'OP4 type {ntype} is not 1 to 4 (real or complex, single or '
                            'double)', str(path), f'{mname} NTYPE')
        cplx = ntype in (3, 4)
        per = 16 if cplx else 8
        if ncol < 1 or nrow < 1 or per * nrow * ncol > limits.ARRAY_BYTES:
            raise BulkError(f'declares a {nrow} x {ncol} matrix; expected at least 1 x 1 and at '
                            f'most {limits.ARRAY_BYTES // limits.MIB} MB of values',
                            str(path), f'{mname} header')
        mat = np.zeros((nrow, ncol), complex if cplx else float)
        i += 1
        while True:
            if i >= len(lines):
                raise BulkError('the file ends inside the matrix (no end record)', str(path),
                                mname)
            rec = lines[i].split()
            try:
                icol, irow, nw = (int(p) for p in rec[:3])
            except ValueError:
                raise BulkError(f'expected a column record "ICOL IROW NW" at line {i + 1}',
                                str(path), mname) from None
            i += 1
            values = []
            while len(values) < nw:
                if i >= len(lines):
                    raise BulkError(f'column {icol} ends early', str(path), mname)
                try:
                    values.extend(_numbers(lines[i], width))
                except BulkError:
                    raise BulkError(f'a value at line {i + 1} is not a number', str(path),
                                    f'{mname} column {icol}') from None
                i += 1
            if icol > ncol:
                break
            if cplx:
                if nw % 2:
                    raise BulkError(f'column {icol}: a complex record has an odd number of '
                                    f'values ({nw})', str(path), mname)
                vals = np.asarray(values[:nw]).reshape(-1, 2) @ np.array([1.0, 1j])
            else:
                vals = values[:nw]
            n = len(vals)
            if icol < 1 or irow < 1 or irow - 1 + n > nrow:
                raise BulkError(f'record column {icol} rows {irow}..{irow + n - 1} lies '
                                f'outside the {nrow} x {ncol} matrix', str(path), mname)
            mat[irow - 1:irow - 1 + n, icol - 1] = vals
        if name is None or mname.upper() == name.upper():
            if not np.all(np.isfinite(mat)):
                raise BulkError('contains NaN or Inf', str(path), mname)
            out.append((mat, mname))
            if first:
                return out
    return out


class ModalResults:
    """What :func:`read_f06` finds.

    Attributes
    ----------
    cards : list of Card
        The sorted bulk-data echo.
    eigenvalues : ndarray (n_modes,)
        omega^2 [rad^2/s^2].
    generalized_mass : ndarray (n_modes,)
        As the table gives it (unit or not: the importer keeps the modes as they are).
    modes : list of int
        The mode numbers of the table whose eigenvectors the file prints (the model's modes).
    grids : list of int
        Grid ids of the eigenvector tables, in g-set order (sorted by id).
    shapes : ndarray (n_grids * 6, n_modes)
        Eigenvectors, T1 T2 T3 R1 R2 R3 of each grid in its displacement coordinate system.
    """

    def __init__(self, cards, eigenvalues, generalized_mass, grids, shapes, modes=None):
        self.cards = cards
        self.modes = list(modes) if modes is not None else list(range(1, len(eigenvalues) + 1))
        self.eigenvalues = eigenvalues
        self.generalized_mass = generalized_mass
        self.grids = grids
        self.shapes = shapes

    @property
    def frequencies_hz(self):
        return np.sqrt(np.maximum(self.eigenvalues, 0.0)) / (2 * np.pi)


#: The column ruler above the bulk-data echo: ``COUNT        .   1  ..   2  ..   3``.
_ECHO_RULER = re.compile(r'COUNT\s+\.\s+1\s+\.\.\s+2\s+\.\.\s+3')


def read_f06(path):
    """Read the bulk-data echo, eigenvalues and real eigenvectors of a Nastran f06.

    The modes are those whose eigenvectors the file prints (each with its row of the
    eigenvalue table, which may list more modes); their generalized masses as printed.

    Returns
    -------
    ModalResults

    Raises
    ------
    BulkError
        If a table is missing or inconsistent (naming the file and the table).
    """
    lines = _read_text(path, limits.FEM_FILE_BYTES, 'modal f06 file')
    src = str(path)
    echo = []
    in_echo = False
    title = 'S O R T E D   B U L K   D A T A   E C H O'
    titled = any(title in ln for ln in lines)
    for n, ln in enumerate(lines, start=1):
        # the echo's title, or without one its column ruler (HA144's f06: ECHO = SORTED
        # printed without the title)
        if title in ln if titled else _ECHO_RULER.search(ln):
            in_echo = True
            continue
        if in_echo:
            m = re.match(r'^\s+\d+-\s{8}(.*)$', ln)
            if m:
                card = m.group(1)
                if card.strip().upper().startswith('ENDDATA'):
                    in_echo = False
                    continue
                echo.append((n, card))
            elif 'ENDDATA' in ln or 'TOTAL COUNT' in ln:
                in_echo = False
    cards = read_cards(echo, src)
    # eigenvalue table
    eig, gmass = {}, {}
    for n, ln in enumerate(lines):
        if 'R E A L   E I G E N V A L U E S' in ln:
            for row in lines[n + 1:]:
                p = row.split()
                if len(p) == 7 and p[0].isdigit():
                    mode = int(p[0])
                    eig[mode] = parse_number(p[2], src, 'eigenvalue table')
                    gmass[mode] = parse_number(p[5], src, 'eigenvalue table')
                elif eig and (row.startswith('1') or not row.strip()):
                    break
            break
    if not eig:
        raise BulkError('no REAL EIGENVALUES table', src)
    # eigenvector tables (each mode may span several pages)
    vectors = {}
    mode = None
    for n, ln in enumerate(lines):
        m = re.search(r'R E A L   E I G E N V E C T O R   N O \.\s+(\d+)', ln)
        if m:
            mode = int(m.group(1))
            vectors.setdefault(mode, {})
            continue
        if mode is None:
            continue
        p = ln.split()
        if len(p) == 8 and p[0].isdigit() and p[1] == 'G':
            try:
                vectors[mode][int(p[0])] = [parse_number(v) for v in p[2:]]
            except BulkError:
                raise BulkError(f'line {n + 1} has a value that is not a number', src,
                                f'eigenvector {mode}') from None
    if not vectors:
        raise BulkError('no REAL EIGENVECTOR tables', src)
    # the modes are those with printed eigenvectors: an f06 often prints the eigenvalue
    # table of every mode extracted but the vectors of some only (ZAERO's HA145E example:
    # 37 eigenvalues, the vectors of modes 1-4); each must have its row in the table
    modes = sorted(vectors)
    missing = [m for m in modes if m not in eig]
    if missing:
        raise BulkError(f'eigenvectors of modes {missing} have no row in the REAL EIGENVALUES '
                        f'table (modes {min(eig)}-{max(eig)})', src, 'eigenvectors')
    if any(not gmass[m] > 0 for m in modes):
        bad = [m for m in modes if not gmass[m] > 0]
        raise BulkError(f'modes {bad} have eigenvectors but a generalized mass that is not '
                        '> 0', src, 'REAL EIGENVALUES')
    grids = sorted(vectors[modes[0]])
    shapes = np.zeros((6 * len(grids), len(modes)))
    for j, md in enumerate(modes):
        if sorted(vectors[md]) != grids:
            raise BulkError(f'eigenvector {md} has other grid points than eigenvector 1', src,
                            f'eigenvector {md}')
        for g, gid in enumerate(grids):
            shapes[6 * g:6 * g + 6, j] = vectors[md][gid]
    out = ModalResults(cards, np.array([eig[m] for m in modes]),
                       np.array([gmass[m] for m in modes]), grids, shapes, modes)
    out.source = src
    return out
