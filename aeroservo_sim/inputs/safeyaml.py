"""One YAML reader for every user file: models, controllers, parameter files, tables, bags.

``yaml.safe_load`` constructs no Python objects, but it still expands aliases (a "billion
laughs" document of a few hundred bytes becomes gigabytes once ``str()`` or ``json.dumps``
walks it), keeps the last of duplicate keys silently (a second ``structure:`` replaces the
first), hands a 5000-digit integer to ``int()`` (ValueError), recurses once per nesting level
and holds a node object of ~500 bytes per value. This reader builds the plain values (dict,
list, str, int, float, bool, None, datetime) directly from the parser's events (libyaml's
when installed), one event at a time, and refuses, naming the line and the field:

* anchors and aliases (``&name``, ``*name``) and merge keys (``<<``);
* a duplicate key (both lines named);
* an integer of more than :data:`~aeroservo_sim.inputs.limits.INT_DIGITS` digits;
* more than :data:`~aeroservo_sim.inputs.limits.YAML_NODES` values or
  :data:`~aeroservo_sim.inputs.limits.YAML_DEPTH` levels of nesting;
* a tag other than the standard scalar ones (``!!python/object``: no constructor exists);
* a second document.

Files are read with a size limit checked before parsing (:func:`read_bytes`). No rclpy.
"""
import fcntl
import os
import re
import stat

import yaml
from yaml.events import (AliasEvent, DocumentStartEvent, MappingEndEvent, MappingStartEvent,
                         ScalarEvent, SequenceEndEvent, SequenceStartEvent, StreamEndEvent)
from yaml.nodes import ScalarNode

from . import limits
from .errors import InputError

__all__ = ['load', 'load_file', 'read_bytes', 'read_text']

_Parser = getattr(yaml, 'CSafeLoader', None) or yaml.SafeLoader
_TAG = 'tag:yaml.org,2002:'
_STR, _INT, _MERGE = _TAG + 'str', _TAG + 'int', _TAG + 'merge'
_COLLECTION_TAGS = (None, '!', _TAG + 'seq', _TAG + 'map')
# plain decimal numbers, resolved as PyYAML's YAML 1.1 resolver does (int, float) but without
# its per-value regular expressions: most values of a model are these
_DECIMAL_INT = re.compile(r'[-+]?(?:0|[1-9][0-9]*)\Z').match
_DECIMAL_FLOAT = re.compile(r'[-+]?[0-9]+\.[0-9]*(?:[eE][-+][0-9]+)?\Z').match


class _Constructor(yaml.constructor.SafeConstructor):
    """The safe scalar constructors (bool, int, float, null, timestamp, binary)."""


_CONSTRUCTOR = _Constructor()
_SCALARS = _Constructor.yaml_constructors


def read_bytes(path, limit, error=InputError, what='file', regular=False):
    """The bytes of ``path``, refused beyond ``limit`` before they are all read.

    A regular file's size is checked first; anything else (``/dev/zero``, a pipe) is read up
    to ``limit + 1`` bytes, or with ``regular`` refused at once. A FIFO is opened without
    waiting for a writer.

    Parameters
    ----------
    path : str
    limit : int
        Bytes.
    error : type, optional
        The :class:`~aeroservo_sim.inputs.errors.InputError` subclass to raise.
    what : str, optional
        What the file is, for the message (``'model file'``).
    regular : bool, optional
        Refuse anything but a regular file (a device, a pipe, a socket), as the importers do:
        a deck and the files it names are files on disk.

    Raises
    ------
    InputError
        (or ``error``) naming the file: unreadable, a folder, not a regular file (with
        ``regular``), or larger than ``limit``.
    """
    path = str(path)
    too_big = (f'the {what} is larger than {limit // limits.MIB} MB, the limit for a '
               f'{what} (see the README, "Safety of inputs")')
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as exc:
        raise error(f'cannot read the {what} ({exc.strerror})', path) from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise error(f'cannot read the {what} (it is a folder)', path)
        if regular and not stat.S_ISREG(st.st_mode):
            raise error(f'cannot read the {what}: not a regular file (a device, pipe or '
                        'socket)', path)
        if stat.S_ISREG(st.st_mode) and st.st_size > limit:
            raise error(too_big, path)
        flags = fcntl.fcntl(fd, fcntl.F_GETFL)
        fcntl.fcntl(fd, fcntl.F_SETFL, flags & ~os.O_NONBLOCK)
        with os.fdopen(fd, 'rb', closefd=False) as f:
            # a regular file: its size (+ 1, to see it grow), not a buffer of the limit
            data = f.read(st.st_size + 1 if stat.S_ISREG(st.st_mode) else limit + 1)
            if stat.S_ISREG(st.st_mode) and len(data) > st.st_size:
                data += f.read(limit + 1 - len(data))
    except OSError as exc:
        raise error(f'cannot read the {what} ({exc.strerror})', path) from None
    finally:
        os.close(fd)
    if len(data) > limit:
        raise error(too_big, path)
    return data


def read_text(path, limit, error=InputError, what='file'):
    """:func:`read_bytes` decoded as UTF-8 (refused, naming the file, if it is not)."""
    data = read_bytes(path, limit, error, what)
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError:
        raise error('not a text (UTF-8) YAML file', str(path)) from None


def load_file(path, limit=limits.MODEL_FILE_BYTES, error=InputError, what='YAML file'):
    """Read and parse one YAML file with the limits of this module.

    Returns
    -------
    object
        The document's value (None for an empty file).

    Raises
    ------
    InputError
        (or ``error``) naming the file, the field and the line.
    """
    return load(read_text(path, limit, error, what), str(path), error)


def load(text, source='<yaml>', error=InputError):
    """Parse one YAML document (a str) with the limits of this module.

    Parameters
    ----------
    text : str
    source : str, optional
        The file name, for messages.
    error : type, optional
        The :class:`~aeroservo_sim.inputs.errors.InputError` subclass to raise.

    Returns
    -------
    object
        dict, list, str, int, float, bool, None or datetime, nested (None for no document).
    """
    parser = _Parser(text)
    try:
        return _build(parser, source, error)
    except yaml.YAMLError as exc:
        raise error(_parse_message(exc), source) from None
    except RecursionError:               # not reached (the build is iterative); kept as a guard
        raise error('YAML nests too deeply', source) from None
    finally:
        parser.dispose()


def _parse_message(exc):
    mark = getattr(exc, 'problem_mark', None)
    where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
    problem = getattr(exc, 'problem', None)
    if problem is None and isinstance(exc, yaml.reader.ReaderError):
        problem = f'unacceptable character #x{exc.character:04x} at position {exc.position}'
    text = ' '.join(str(problem if problem is not None else exc).split())
    return f'YAML does not parse{where}: {text}'


class _Frame:
    """An open list or mapping: its value, its field path, and the pending key."""

    __slots__ = ('value', 'path', 'key', 'key_line', 'lines')

    def __init__(self, value, path):
        self.value, self.path = value, path
        self.key, self.key_line, self.lines = _NO_KEY, None, {}

    def child_path(self):
        if isinstance(self.value, list):
            return f'{self.path}[{len(self.value)}]'
        if self.key is _NO_KEY:          # the key itself
            return self.path
        return _join(self.path, self.key)


def _join(path, key):
    """``path.key``, or ``path[key!r]`` for a key that is not a plain word."""
    text = str(key)
    if isinstance(key, str) and text and text.isprintable() and not any(c in text for c in
                                                                       ' .[]\'"'):
        return f'{path}.{text}' if path else text
    return f'{path}[{key!r}]'


_NO_KEY = object()


def _build(parser, source, error):
    stack, result, documents, nodes = [], None, 0, 0

    def here():
        return stack[-1].child_path() if stack else ''

    def fail(event, message, path=None):
        line = event.start_mark.line + 1
        path = (here() if path is None else path) or 'top level'
        if len(path) > 100:              # nested too deeply to show in full
            path = path[:97] + '...'
        raise error(f'line {line}: {message}', source, path)

    get_event = parser.get_event
    while True:
        event = get_event()
        kind = type(event)
        if kind is ScalarEvent:
            nodes += 1
            if event.anchor is not None or nodes > limits.YAML_NODES:
                _refuse_node(event, nodes, fail)
            text = event.value
            if event.tag is None and event.implicit[0] and text and text[0] in _NUMERIC:
                if _DECIMAL_INT(text) and len(text) <= limits.INT_DIGITS:
                    value = int(text)
                elif _DECIMAL_FLOAT(text):
                    value = float(text)
                else:
                    value = _scalar(event, fail, parser)
            else:
                value = _scalar(event, fail, parser)
        elif kind is SequenceStartEvent or kind is MappingStartEvent:
            nodes += 1
            if event.anchor is not None or nodes > limits.YAML_NODES:
                _refuse_node(event, nodes, fail)
            if event.tag not in _COLLECTION_TAGS:
                fail(event, f'tag {event.tag!r} is not allowed')
            if len(stack) >= limits.YAML_DEPTH:
                fail(event, f'nested more than {limits.YAML_DEPTH} levels deep')
            stack.append(_Frame([] if kind is SequenceStartEvent else {}, here()))
            continue
        elif kind is SequenceEndEvent or kind is MappingEndEvent:
            value = stack.pop().value
        elif kind is AliasEvent:
            fail(event, f'aliases (*{event.anchor}) are not allowed: write the value out')
        elif kind is StreamEndEvent or event is None:
            return result
        elif kind is DocumentStartEvent:
            documents += 1
            if documents > 1:
                fail(event, 'expected one YAML document, found a second (---)')
            continue
        else:                            # stream start, document end
            continue
        if not stack:
            result = value
            continue
        top = stack[-1]
        if top.value.__class__ is list:
            top.value.append(value)
        elif top.key is _NO_KEY:
            if isinstance(value, (dict, list)):
                fail(event, 'a mapping key must be a plain value, not a list or mapping',
                     top.path)
            if value in top.lines:
                path = _join(top.path, value)
                fail(event, f'duplicate key {value!r} (first at line {top.lines[value]}): '
                            'each key may appear once', path)
            top.key = value
            top.lines[value] = event.start_mark.line + 1
        else:
            top.value[top.key] = value
            top.key = _NO_KEY


_NUMERIC = frozenset('0123456789+-')


def _refuse_node(event, nodes, fail):
    if event.anchor is not None:
        fail(event, f'anchors (&{event.anchor}) and aliases are not allowed: write the value '
                    'out')
    fail(event, f'more than {limits.YAML_NODES} values in one file; large arrays belong in an '
                '.npz file')


def _scalar(event, fail, parser):
    tag, text = event.tag, event.value
    if tag is None or tag == '!':
        tag = parser.resolve(ScalarNode, text, event.implicit)
    if tag == _STR:
        return text
    if tag == _MERGE:
        fail(event, 'merge keys (<<) are not allowed')
    if tag == _INT and len(text.replace('_', '').lstrip('+-')) > limits.INT_DIGITS:
        fail(event, f'an integer of {len(text)} digits: more than {limits.INT_DIGITS} exceeds '
                    'the largest double')
    construct = _SCALARS.get(tag)
    if construct is None or tag in _NOT_SCALAR_TAGS:
        fail(event, f'tag {tag!r} is not allowed')
    try:
        return construct(_CONSTRUCTOR, ScalarNode(tag, text, event.start_mark, event.end_mark))
    except (ValueError, TypeError, OverflowError, yaml.YAMLError) as exc:
        fail(event, f'cannot read {text[:40]!r} as {tag.rsplit(":", 1)[-1]} '
                    f'({" ".join(str(exc).split())[:120]})')


_NOT_SCALAR_TAGS = {_TAG + k for k in ('seq', 'map', 'set', 'omap', 'pairs')}
