"""Serialized (CDR) forms of the hot-path messages, without building message objects.

rclpy turns every received ``std_msgs/Float64MultiArray`` into Python objects (the array, its
layout and one object per dimension): ~10-15 us per message on the development machine,
more than the plant's step itself. The lockstep loop therefore moves its per-step messages
as serialized bytes: ``create_subscription(..., raw=True)`` hands the callback the CDR bytes,
``publisher.publish(bytes)`` sends bytes, and this module reads and writes exactly the bytes
that ``rclpy.serialization.serialize_message`` would (checked byte for byte in
test/test_cdr.py). Pure Python: no rclpy import.

Format (OMG CDR, XCDR1, as rmw_fastrtps writes it): a 4-byte encapsulation header
(``00 01 00 00`` little endian, ``00 00 00 00`` big endian), then the fields, each primitive
aligned to its size relative to the end of the header; a string is a uint32 length that
counts the terminating NUL, the bytes and the NUL; a sequence is a uint32 count and the
elements.

``Float64MultiArray`` = ``layout`` (sequence of ``MultiArrayDimension {string label; uint32
size; uint32 stride}``, ``uint32 data_offset``), ``float64[] data``. ``Int32`` = ``int32``.
``rosgraph_msgs/Clock`` = ``builtin_interfaces/Time {int32 sec; uint32 nanosec}``.
"""
import math
import struct

import numpy as np

__all__ = ['ArrayEncoder', 'ArrayReader', 'RUN_TAG', 'STEP_TAG', 'decode_array',
           'encode_clock', 'encode_int32', 'run_dimension', 'sim_time_parts']

#: Label prefix of the lockstep step tag (the second layout dimension; see nodes.arrays).
STEP_TAG = 'step='
_STEP_TAG = STEP_TAG.encode()
#: Label prefix of the run tag (the last layout dimension of a run's messages; nodes.arrays).
RUN_TAG = 'run='
_RUN_TAG = RUN_TAG.encode()

_LE = b'\x00\x01\x00\x00'          # CDR little endian encapsulation, options 0
_U32 = struct.Struct('<I')
_UNIT_DIM_TAIL = struct.pack('<II', 1, 1)     # size 1, stride 1 of the tag dimension
_CLOCK = struct.Struct('<iI')
_INT32 = struct.Struct('<i')
_MAX_DIMS = 32


def _string(text, offset):
    """CDR bytes of a string field starting at ``offset``; returns (bytes, new offset)."""
    raw = text.encode('utf-8') + b'\x00'
    out = _U32.pack(len(raw)) + raw
    end = offset + len(out)
    pad = -end % 4
    return out + b'\x00' * pad, end + pad


def run_dimension(run_id):
    """CDR bytes of the run tag's layout dimension (``'run=<id>'``, size 1, stride 1); b''
    for no run. A dimension starts 4-aligned and ends so: its bytes do not depend on where.
    """
    if not run_id:
        return b''
    return _string(f'{RUN_TAG}{run_id}', 0)[0] + _UNIT_DIM_TAIL


class ArrayEncoder:
    """Serialize ``Float64MultiArray`` messages of fixed channel names and length.

    The layout is the one of :func:`~aeroservo_sim.nodes.arrays.make_array`: one dimension
    labelled with the channel names, with ``tag`` a second, unit dimension labelled
    ``'step=<k>'``, and with ``run_id`` a last, unit dimension labelled ``'run=<id>'``.

    Parameters
    ----------
    label : str
        ``dim[0].label`` (channel names joined by ``','``).
    n : int
        Number of values.
    run_id : str, optional
        The run the messages belong to (empty: none).
    """

    def __init__(self, label, n, run_id=''):
        self.n = int(n)
        self._values = struct.Struct(f'<{self.n}d')
        dim0, offset = _string(label, 4)
        dim0 += struct.pack('<II', self.n, self.n)
        offset += 8
        self._offset = offset                      # after dim[0], relative to the body
        self._run = run = run_dimension(run_id)
        count = _U32.pack(self.n)
        # untagged: dims, dim[0], [run], data_offset, data count, padding to 8 for the doubles
        plain_end = offset + len(run) + 8
        ndim = 1 + bool(run)
        self._plain = (_LE + _U32.pack(ndim) + dim0 + run + _U32.pack(0) + count
                       + b'\x00' * (-plain_end % 8))
        self._tagged_head = _LE + _U32.pack(ndim + 1) + dim0
        self._count = count

    def _after_tag(self, text_length):
        """Where the constant bytes after a tag text of this length start (past its
        alignment padding), and the size of the whole message.
        """
        end = self._offset + 4 + text_length
        at = end + -end % 4                    # size, stride, [run], data_offset, data count
        tail = 16 + len(self._run)
        return 4 + at, 4 + at + tail + -(at + tail) % 8 + 8 * self.n

    def encode(self, values, tag=None):
        """CDR bytes of the message with ``values`` (a sequence of n floats) and a step tag.

        Parameters
        ----------
        values : sequence of float
            Exactly n values (a list is fastest).
        tag : int, optional
            Step index for ``dim[1]``; None: untagged (one dimension).
        """
        data = self._values.pack(*values)
        if tag is None:
            return self._plain + data
        text = b'%s%d\x00' % (_STEP_TAG, tag)
        end = self._offset + 4 + len(text)
        pad = -end % 4
        end += pad + 16 + len(self._run)    # size, stride, [run], data_offset, data count
        return b''.join((self._tagged_head, _U32.pack(len(text)), text, b'\x00' * pad,
                         _UNIT_DIM_TAIL, self._run, b'\x00\x00\x00\x00', self._count,
                         b'\x00' * (-end % 8), data))


class ArrayReader:
    """:func:`decode_array` for the messages of one layout (channel names and length), as
    :class:`ArrayEncoder` and ``rclpy.serialization`` write them: the constant bytes are
    compared and the tag and the values read at known offsets (1.4 us instead of 2.0 here).
    Anything else, another layout or malformed bytes, goes to :func:`decode_array`, with its
    results and errors.

    Parameters
    ----------
    label : str
        ``dim[0].label`` of the expected messages.
    n : int
        Their number of values.
    run_id : str, optional
        Their run (empty: none); :meth:`read_run` also says the run of every message.
    """

    def __init__(self, label, n, run_id=''):
        enc = ArrayEncoder(label, n, run_id)
        self.run_id = run_id or None
        self.n = enc.n
        self._nbytes = 8 * enc.n
        # the constant bytes: padding is left out, as rclpy does not zero it
        self._plain = enc._plain[:len(enc._plain) - (-(enc._offset + 8) % 8)]
        self._plain_size = len(enc._plain) + self._nbytes
        self._head = enc._tagged_head
        self._text_at = len(enc._tagged_head) + 4
        self._tag_at = self._text_at + len(_STEP_TAG)
        self._tail = _UNIT_DIM_TAIL + enc._run + b'\x00\x00\x00\x00' + enc._count
        self._enc = enc
        self._known = {}          # tag text length -> (offset of self._tail, message size)

    def read(self, raw):
        """``(values, tag)`` as :func:`decode_array` returns them."""
        return self.read_run(raw)[:2]

    def read_run(self, raw):
        """``(values, tag, run)`` as ``decode_array(raw, run=True)`` returns them."""
        size = len(raw)
        if size >= self._text_at and raw.startswith(self._head):
            (length,) = _U32.unpack_from(raw, self._text_at - 4)
            known = self._known.get(length)
            if known is None and 1 < length - len(_STEP_TAG) <= 21:
                known = self._known[length] = self._enc._after_tag(length)
            if known is not None and size == known[1]:
                end = self._text_at + length
                digits = raw[self._tag_at:end - 1]
                if raw.startswith(_STEP_TAG, self._text_at) and raw[end - 1] == 0 \
                        and digits.isdigit() and raw.startswith(self._tail, known[0]):
                    return (np.frombuffer(raw, dtype='<f8', count=self.n,
                                          offset=size - self._nbytes), int(digits),
                            self.run_id)
        elif size == self._plain_size and raw.startswith(self._plain):
            return (np.frombuffer(raw, dtype='<f8', count=self.n, offset=size - self._nbytes),
                    None, self.run_id)
        return decode_array(raw, run=True)


def encode_int32(value):
    """CDR bytes of a ``std_msgs/Int32``."""
    return _LE + _INT32.pack(value)


def sim_time_parts(t_seconds):
    """``(sec, nanosec)`` of a ``builtin_interfaces/Time`` for a sim time in seconds (>= 0,
    rounded to 1 ns); ValueError if it is negative, not finite or beyond the int32 seconds.
    """
    if not t_seconds >= 0.0 or math.isinf(t_seconds):
        raise ValueError(f'sim time must be finite and >= 0, got {t_seconds}')
    sec, nanosec = divmod(round(t_seconds * 1e9), 1_000_000_000)
    if sec >= 2**31:
        raise ValueError(f'sim time {t_seconds} s does not fit builtin_interfaces/Time')
    return sec, nanosec


def encode_clock(t_seconds):
    """CDR bytes of a ``rosgraph_msgs/Clock`` at ``t_seconds`` (see :func:`sim_time_parts`)."""
    return _LE + _CLOCK.pack(*sim_time_parts(t_seconds))


def decode_array(raw, label=False, run=False):
    """Read a serialized ``Float64MultiArray``: its data, its lockstep step tag and its run.

    Parameters
    ----------
    raw : bytes
        The CDR bytes (encapsulation header included), as a raw subscription receives them.
    label : bool
        Also return ``dim[0].label`` (the channel names joined by ``','``).
    run : bool
        Also return the run tag (last).

    Returns
    -------
    values : numpy.ndarray
        The data, float64 (a read-only view of ``raw`` for little-endian messages).
    tag : int or None
        The step tag: a second layout dimension labelled ``'step=<digits>'``, followed by
        nothing or by the run tag; None otherwise.
    run : str or None
        With ``run``: the run tag, a last (second or third) unit dimension labelled
        ``'run=<id>'``; None otherwise.

    Raises
    ------
    ValueError
        If the bytes are not a well-formed ``Float64MultiArray`` (unknown encapsulation,
        truncated, a length that runs past the end, more than 32 dimensions).
    """
    size = len(raw)
    if size < 12 or raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError('not a CDR-encoded Float64MultiArray')
    little = raw[1] == 1
    u32 = _U32 if little else struct.Struct('>I')
    body = 4
    pos = 4
    (ndim,) = u32.unpack_from(raw, pos)
    pos += 4
    if ndim > _MAX_DIMS:
        raise ValueError(f'{ndim} layout dimensions')
    tag = run_id = None
    label0 = ''
    for i in range(ndim):
        if pos + 4 > size:
            raise ValueError('truncated layout')
        (length,) = u32.unpack_from(raw, pos)
        pos += 4
        start = pos
        pos += length
        if pos > size:
            raise ValueError('a dimension label runs past the end')
        if i == 0 and label and length:
            label0 = bytes(raw[start:pos - 1]).decode('utf-8', errors='replace')
        if i == 1 and ndim in (2, 3) and length > len(_STEP_TAG) + 1 \
                and raw.startswith(_STEP_TAG, start):
            digits = raw[start + len(_STEP_TAG):pos - 1]
            if digits.isdigit() and raw[pos - 1] == 0:
                tag = int(digits)
        if i == ndim - 1 and i and length > len(_RUN_TAG) + 1 \
                and raw.startswith(_RUN_TAG, start) and raw[pos - 1] == 0:
            run_id = bytes(raw[start + len(_RUN_TAG):pos - 1]).decode('utf-8', 'replace')
        pos += -(pos - body) % 4 + 8        # align, size, stride
    pos += 4                                # data_offset
    if pos + 4 > size:
        raise ValueError('truncated layout')
    (n,) = u32.unpack_from(raw, pos)
    pos += 4
    if n:
        pos += -(pos - body) % 8
    if pos + 8 * n > size:
        raise ValueError(f'{n} values announced, {max(size - pos, 0) // 8} present')
    values = np.frombuffer(raw, dtype='<f8' if little else '>f8', count=n, offset=pos)
    if not little:
        values = values.astype(np.float64)
    if ndim == 3 and run_id is None:
        tag = None                          # three dimensions: only step, then run
    out = (values, tag) + ((label0,) if label else ()) + ((run_id,) if run else ())
    return out
