"""The hand-written CDR of the hot-path messages against rclpy's own (de)serialization,
and the step-tag helpers of nodes.arrays.
"""
import struct

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
pytestmark = pytest.mark.ros

from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int32

from aeroservo_sim.runtime import cdr
from aeroservo_sim.nodes.arrays import make_array, set_step_tag, sim_time_msg, step_tag

labels = st.lists(st.text(st.characters(blacklist_characters=',\x00',
                                        blacklist_categories=('Cs',)), min_size=1,
                          max_size=6), min_size=0, max_size=9)
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


def _message(names, data, tag):
    """Random values for the channels, as nodes.arrays.make_array builds the message."""
    values = data.draw(st.lists(floats, min_size=len(names), max_size=len(names)))
    msg = make_array(np.array(values, float), names or None, tagged=tag is not None)
    if tag is not None:
        set_step_tag(msg, tag)
    return values, msg


tags = st.one_of(st.none(), st.integers(0, 2**63))


@settings(max_examples=300, deadline=None)
@given(labels, st.data(), tags)
def test_encoder_writes_what_rclpy_reads(names, data, tag):
    values, msg = _message(names, data, tag)
    raw = cdr.ArrayEncoder(msg.layout.dim[0].label, len(values)).encode(values, tag)
    back = deserialize_message(raw, Float64MultiArray)
    assert len(raw) == len(serialize_message(msg))      # (rclpy's padding bytes are random)
    assert back.layout == msg.layout
    np.testing.assert_array_equal(np.array(back.data), np.array(values, float))


@settings(max_examples=300, deadline=None)
@given(labels, st.data(), tags)
def test_decoder_reads_what_rclpy_writes(names, data, tag):
    values, msg = _message(names, data, tag)
    got, got_tag = cdr.decode_array(serialize_message(msg))
    np.testing.assert_array_equal(got, np.array(values, float))
    assert got_tag == tag == step_tag(msg)


def _same_reading(reader, raw):
    """reader.read(raw) gives decode_array(raw)'s values and tag, or its ValueError."""
    try:
        expected = cdr.decode_array(raw)
    except ValueError as exc:
        with pytest.raises(ValueError, match=str(exc)):
            reader.read(raw)
        return None
    got = reader.read(raw)
    np.testing.assert_array_equal(got[0], expected[0])
    assert got[0].dtype == np.float64 and got[1] == expected[1]
    return got


@settings(max_examples=300, deadline=None)
@given(labels, labels, st.data(), tags)
def test_reader_reads_as_decode_array(names, other, data, tag):
    # messages of the reader's layout (the fast path) and of another one (the fallback), as
    # rclpy writes them, and damaged by a flipped byte or a cut
    values, msg = _message(names, data, tag)
    raw = serialize_message(msg)
    reader = cdr.ArrayReader(msg.layout.dim[0].label, len(values))
    assert _same_reading(reader, raw)[1] == tag
    label = ','.join(other)
    assert _same_reading(cdr.ArrayReader(label, len(other) or 1), raw) is not None
    i = data.draw(st.integers(0, len(raw) - 1))
    flipped = bytearray(raw)
    flipped[i] ^= data.draw(st.integers(1, 255))
    _same_reading(reader, bytes(flipped))
    _same_reading(reader, raw[:data.draw(st.integers(0, len(raw) - 1))])


def test_reader_takes_its_fast_path_for_its_own_layout(monkeypatch):
    enc = cdr.ArrayEncoder('flap_moment', 1)
    reader = cdr.ArrayReader('flap_moment', 1)
    messages = [enc.encode([0.5], k) for k in (0, 7, 10, 99999, 2**63)] + [enc.encode([0.5])]
    msg = make_array([0.5], ['flap_moment'], tagged=True)
    set_step_tag(msg, 3)
    messages.append(serialize_message(msg))                 # rclpy's bytes as well
    monkeypatch.setattr(cdr, 'decode_array', None)          # the fallback would fail
    assert [reader.read(m)[1] for m in messages] == [0, 7, 10, 99999, 2**63, None, 3]
    assert all(reader.read(m)[0].tolist() == [0.5] for m in messages)


def test_decoder_tags_only_the_step_convention():
    for dims, expected in (([], None), (['a'], None), (['a', 'step=12'], 12),
                           (['a', 'step='], None), (['a', 'step=1x'], None),
                           (['a', 'stop=3'], None), (['a', 'step=3', 'c'], None)):
        msg = Float64MultiArray(data=[1.0])
        msg.layout.dim = [make_array([0.0], None).layout.dim[0] for _ in dims]
        for d, label in zip(msg.layout.dim, dims):
            d.label = label
        assert cdr.decode_array(serialize_message(msg))[1] == expected, dims
        assert step_tag(msg) == expected, dims


def test_decoder_reads_big_endian():
    # the same message as another machine might send it: encapsulation 00 00, big endian
    label = b'a,b\x00'
    body = (struct.pack('>I', 1) + struct.pack('>I', len(label)) + label
            + struct.pack('>II', 2, 2) + struct.pack('>I', 0) + struct.pack('>I', 2))
    body += b'\x00' * (-len(body) % 8) + struct.pack('>2d', 1.5, -2.25)
    values, tag = cdr.decode_array(b'\x00\x00\x00\x00' + body)
    assert values.tolist() == [1.5, -2.25] and tag is None


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=120))
def test_decoder_never_fails_other_than_value_error(raw):
    try:
        values, tag = cdr.decode_array(raw)
    except ValueError:
        return
    assert values.dtype == np.float64 and (tag is None or tag >= 0)


def test_truncated_and_overlong_messages_are_refused():
    raw = serialize_message(make_array([1.0, 2.0, 3.0], ['a', 'b', 'c'], tagged=True))
    for cut in range(len(raw)):
        with pytest.raises(ValueError):
            cdr.decode_array(raw[:cut])
    bogus = bytearray(raw)
    bogus[4:8] = struct.pack('<I', 10**6)            # a million dimensions announced
    with pytest.raises(ValueError):
        cdr.decode_array(bytes(bogus))


@pytest.mark.parametrize('t', [0.0, 0.001, 12.345, 1e5 + 1e-9, 2e9])
def test_clock_and_int32_bytes(t):
    assert cdr.encode_clock(t) == serialize_message(Clock(clock=sim_time_msg(t)))
    for r in (0, 1, -5, 2**31 - 1):
        assert cdr.encode_int32(r) == serialize_message(Int32(data=r))
    for bad in (float('nan'), -1.0, 2.0**31):
        with pytest.raises(ValueError):
            cdr.encode_clock(bad)
