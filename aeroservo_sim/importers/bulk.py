"""Bulk-data syntax shared by Nastran and ZAERO decks: fields, continuations, numbers.

A card is a list of fields (strings, or None for a blank field) with the card name first.
The forms read here are those of the MSC/Nastran Quick Reference Guide, "Bulk Data Entry
Format", and of the ZAERO User's Manual (which follows it):

* small field: ten 8-column fields; field 1 the name, fields 2-9 data, field 10 the
  continuation marker;
* large field: a name ending with ``*`` (Nastran) or one of :data:`LARGE_FIELD_CARDS`
  (ZAERO's ``DMIL``), an 8-column name and four 16-column data fields per line;
* free field: fields separated by commas, in the same places as the fixed fields: field 1
  the name (or the continuation marker), fields 2-9 data (2-5 on a large-field line, a name
  ending with ``*`` or a continuation starting with ``*``), field 10 the continuation marker;
  a short line is padded with blank fields, more than ten fields on a line is an error;
* continuation: a following line whose first field starts with ``+`` (small field), ``*``
  (large field) or is blank (automatic continuation; the width of the card's own lines)
  continues the card (the markers themselves are not checked, as ZAERO does not require them
  to match); fixed- and free-field lines may be mixed within a card;
* tabs: a tab moves to the next multiple of 8 columns (on fixed-field lines);
* comments: everything after ``$``.

Numbers follow Nastran's real-number rules: ``1.26+05`` and ``-3.6-05`` are 1.26e5 and
-3.6e-5 (an exponent without ``E``), ``7.`` and ``.5`` are accepted, ``D`` is an exponent.
"""
import re

from ..inputs import safeyaml
from ..inputs.errors import InputError

__all__ = ['BulkError', 'Card', 'parse_number', 'read_cards', 'split_sections',
           'read_lines', 'LARGE_FIELD_CARDS']

#: ZAERO cards written with 16-column data fields without the ``*`` marker.
LARGE_FIELD_CARDS = frozenset({'DMIL'})

_NASTRAN_EXP = re.compile(r'^([+-]?(?:\d+\.?\d*|\.\d+))([+-]\d+)$')


class BulkError(InputError):
    """A deck, card or field that cannot be read; names the file, the card and the field."""


def read_lines(path, limit, what='file'):
    """The lines of the text file ``path``: a regular file of at most ``limit`` bytes
    (:mod:`aeroservo_sim.inputs.limits`), refused before it is read otherwise (a device such
    as ``/dev/zero``, a pipe, a folder); bytes that are not UTF-8 are replaced, as Nastran's
    and ZAERO's readers ignore them.

    Raises
    ------
    BulkError
        Naming the file: missing, unreadable, not a regular file, or too large.
    """
    data = safeyaml.read_bytes(path, limit, BulkError, what, regular=True)
    return data.decode('utf-8', errors='replace').splitlines()


def parse_number(text, source=None, where=None):
    """A Nastran real or integer field as a float.

    Parameters
    ----------
    text : str
        The field, e.g. ``'1.26+05'``, ``'-3.6-05'``, ``'2.377E-3'``, ``'7.'``, ``'+.07692'``.
    source, where : str, optional
        File and ``CARD field n`` for the error message.

    Returns
    -------
    float

    Raises
    ------
    BulkError
        If the field is blank or not a number.
    """
    s = (text or '').strip().upper().replace('D', 'E')
    if not s:
        raise BulkError('blank field where a number is required', source, where)
    m = _NASTRAN_EXP.match(s)
    if m:
        s = f'{m.group(1)}E{m.group(2)}'
    try:
        return float(s)
    except ValueError:
        raise BulkError(f'{text.strip()!r} is not a number', source, where) from None


class Card:
    """One bulk-data card: ``name``, data ``fields`` (index 1 = field 2 of the card).

    Parameters
    ----------
    name : str
    fields : list of str or None
        All fields after the name, continuations appended (field 10 markers removed).
    source : str
        The file.
    line : int
        Line number (1-based) of the card's first line.
    """

    def __init__(self, name, fields, source, line):
        self.name = name
        self.fields = fields
        self.source = source
        self.line = line

    def __repr__(self):
        return f'Card({self.name!r}, {self.fields!r})'

    def where(self, index):
        return f'{self.name} (line {self.line}) field {index + 1}'

    def raw(self, index):
        """Field ``index`` (1 = the first data field) as stripped text, None if blank."""
        if index < 1 or index > len(self.fields):
            return None
        v = self.fields[index - 1]
        return v if v else None

    def text(self, index, default=None, required=False):
        v = self.raw(index)
        if v is None:
            if required:
                raise BulkError('missing required field', self.source, self.where(index))
            return default
        return v.upper()

    def real(self, index, default=None, required=False):
        v = self.raw(index)
        if v is None:
            if required:
                raise BulkError('missing required number', self.source, self.where(index))
            return default
        return parse_number(v, self.source, self.where(index))

    def integer(self, index, default=None, required=False):
        v = self.raw(index)
        if v is None:
            if required:
                raise BulkError('missing required integer', self.source, self.where(index))
            return default
        try:
            return int(v)
        except ValueError:
            raise BulkError(f'{v!r} is not an integer', self.source, self.where(index)) \
                from None

    def reals(self, start, stop=None):
        """The non-blank fields from ``start`` (to ``stop``) as floats."""
        stop = len(self.fields) if stop is None else stop
        return [parse_number(self.fields[i - 1], self.source, self.where(i))
                for i in range(start, stop + 1) if i <= len(self.fields) and self.fields[i - 1]]


def _strip_comment(line):
    i = line.find('$')
    return line if i < 0 else line[:i]


def _fixed_fields(line, large):
    line = line.rstrip('\n').rstrip()
    if large:
        data = [line[8 + 16 * i:8 + 16 * (i + 1)] for i in range(4)]
    else:
        data = [line[8 + 8 * i:8 + 8 * (i + 1)] for i in range(8)]
    return line[:8], [d.strip() or None for d in data]


def _free_fields(text, large, source, lineno):
    """Field 1 and the data fields of a comma-separated line, padded to the line's width
    (8 data fields, 4 on a large-field line); field 10 (the continuation marker) dropped.
    """
    parts = [p.strip() or None for p in text.rstrip().split(',')]
    width = 4 if large else 8
    data = parts[1:]
    if len(data) > width + 1 and any(data[width + 1:]):
        raise BulkError(f'{(parts[0] or "a continuation")!s} has more than {width + 2} fields '
                        f'on one free-field line (field {width + 2} is the continuation '
                        'marker: continue on the next line)', source, f'line {lineno}')
    data = data[:width]
    return parts[0] or '', data + [None] * (width - len(data))


def _is_continuation(first):
    return not first or first[0] in '+*'


def split_sections(lines):
    """Split a deck into (executive, case control, bulk) lists of (line number, text).

    Executive control ends at ``CEND``, case control at ``BEGIN BULK``; a file with neither
    is all bulk data (an f06 echo, a free-standing include).
    """
    upper = [ln.strip().upper() for ln in lines]
    cend = next((i for i, s in enumerate(upper) if s.startswith('CEND')), None)
    begin = next((i for i, s in enumerate(upper) if s.startswith('BEGIN BULK')
                  or s.startswith('BEGIN ')), None)
    numbered = list(enumerate(lines, start=1))
    if cend is None and begin is None:
        return [], [], numbered
    if begin is None:
        return numbered[:cend], numbered[cend + 1:], []
    start_case = cend + 1 if cend is not None else 0
    return (numbered[:cend] if cend is not None else [], numbered[start_case:begin],
            numbered[begin + 1:])


def read_cards(numbered_lines, source):
    """Cards of the bulk-data section.

    Parameters
    ----------
    numbered_lines : iterable of (int, str)
        Line numbers and texts (see :func:`split_sections`).
    source : str
        File name for error messages.

    Returns
    -------
    list of Card
        In file order, ``ENDDATA`` excluded.
    """
    cards = []
    current = None
    large = False                          # the width of the current card's own lines
    for lineno, raw in numbered_lines:
        text = _strip_comment(raw)
        if not text.strip():
            continue
        if text.strip().upper().startswith('ENDDATA'):
            break
        free = ',' in text
        if free:
            first = text.split(',', 1)[0].strip()
        else:
            text = text.expandtabs(8)
            first = text[:8].strip()
        if current is not None and _is_continuation(first):
            wide = (first.startswith('*') or (not first and large)
                    or current.name in LARGE_FIELD_CARDS)
            if free:
                _, data = _free_fields(text, wide, source, lineno)
            else:
                _, data = _fixed_fields(text, wide)
            current.fields.extend(data)
            continue
        if _is_continuation(first):
            raise BulkError(f'a continuation line ({first or "blank first field"!s}) '
                            'follows no card', source, f'line {lineno}')
        name = first.upper()
        if not re.match(r'^[A-Z][A-Z0-9]*\*?$', name):
            raise BulkError(f'cannot read the card name {first!r}', source, f'line {lineno}')
        large = name.endswith('*') or name in LARGE_FIELD_CARDS
        if free:
            _, data = _free_fields(text, large, source, lineno)
        else:
            _, data = _fixed_fields(text, large)
        current = Card(name.rstrip('*'), data, source, lineno)
        cards.append(current)
    for c in cards:                       # trailing blanks carry no information
        while c.fields and c.fields[-1] is None:
            c.fields.pop()
    return cards
