"""Recovery of an unfinished recording: a bag whose recorder was killed before it closed it.

A SIGKILLed ``recorder_node`` leaves its storage file without summary or index and no
``metadata.yaml``; what its checkpoints put into the file (the mcap's complete chunks, the
sqlite3 transactions committed) and the description it kept beside it
(``aeroservo_recording.json``) are enough for :func:`recover_bag` to write a complete bag.
"""
import itertools
import json
import os

from ..vocabulary import CUSTOM_PREFIX, RECORDING_SIDECAR
from .reader import bag_error

__all__ = ['recover_bag']


_MAGIC = b'\x89MCAP0\r\n'


def _bounded_decompress(compression, data, size):
    """A chunk's records decompressed, at most ``size`` + 1 bytes of output (a chunk whose
    frame claims more than its header is no bomb to this reader).
    """
    if compression == '':
        return data
    if compression == 'lz4':
        from lz4.frame import LZ4FrameDecompressor
        return LZ4FrameDecompressor().decompress(data, max_length=size + 1)
    if compression == 'zstd':
        try:
            from compression import zstd
        except ImportError:                              # Python < 3.14: rosbags' backport
            from backports import zstd
        return zstd.ZstdDecompressor().decompress(data, max_length=size + 1)
    raise ValueError(f'chunk compression {compression!r} is not supported')


def _records(buf, pos, end):
    """``(opcode, content)`` of the records in ``buf[pos:end]`` up to a truncated one."""
    import struct
    while pos + 9 <= end:
        op = buf[pos]
        length = struct.unpack_from('<Q', buf, pos + 1)[0]
        if pos + 9 + length > end:
            return                                       # truncated: the end of the recording
        yield op, bytes(buf[pos + 9:pos + 9 + length])
        pos += 9 + length


def _mcap_records(f):
    """``(opcode, content)`` of the records of the open mcap file ``f`` (chunks opened), read
    one record at a time, up to the first truncated or damaged one: what a recorder killed
    before its summary left. Memory is bounded by one record
    (:data:`~aeroservo_sim.inputs.limits.BAG_RECORD_BYTES`).
    """
    import struct
    import zlib
    from ..inputs import limits
    if f.read(len(_MAGIC)) != _MAGIC:
        raise ValueError('not an mcap file (no magic)')
    offset = len(_MAGIC)
    first = True
    while True:
        head = f.read(9)
        if len(head) < 9:
            return                                       # the end (or a truncated header)
        op, length = head[0], struct.unpack_from('<Q', head, 1)[0]
        if op == 0 or length > limits.BAG_RECORD_BYTES:
            if not first:
                # past good records: where a killed writer's last write stopped (a file
                # extended with zeros, a header half written): the recording ends here
                return
            if op == 0:
                raise ValueError(f'no mcap record at byte {offset} (opcode 0x00): not a '
                                 'recording, or damaged from there on')
            raise ValueError(f'a record at byte {offset} claims {length} bytes, more than '
                             f'{limits.BAG_RECORD_BYTES // limits.MIB} MB')
        first = False
        body = f.read(length)
        if len(body) < length:
            return                                       # truncated: the end of the recording
        offset += 9 + length
        if op != 0x06:                                   # not a chunk
            yield op, body
            continue
        ulen = struct.unpack_from('<Q', body, 16)[0]
        crc = struct.unpack_from('<I', body, 24)[0]
        clen = struct.unpack_from('<I', body, 28)[0]
        compression = body[32:32 + clen].decode()
        rlen = struct.unpack_from('<Q', body, 32 + clen)[0]
        if ulen > limits.BAG_RECORD_BYTES:
            raise ValueError(f'a chunk at byte {offset - 9 - length} claims {ulen} bytes '
                             f'uncompressed, more than {limits.BAG_RECORD_BYTES // limits.MIB}'
                             ' MB')
        inner = _bounded_decompress(compression, body[40 + clen:40 + clen + rlen], ulen)
        if len(inner) != ulen or (crc and zlib.crc32(inner) != crc):
            return                                       # a damaged chunk: stop before it
        yield from _records(inner, 0, len(inner))


def _mcap_contents(path):
    """Connections ``{id: (topic, msgtype, qos)}`` as they come, and messages ``(id, stamp,
    data)``, streamed: yields ``('channel', id, (topic, msgtype, qos))`` before the messages
    of that channel, then ``('message', id, (stamp, data))``.
    """
    import struct
    from rosbags.rosbag2.metadata import parse_qos

    def string(b, pos):
        n = struct.unpack_from('<I', b, pos)[0]
        return b[pos + 4:pos + 4 + n].decode(), pos + 4 + n
    schemas = {}
    with open(path, 'rb') as f:
        for op, body in _mcap_records(f):
            if op == 0x03:                               # schema
                sid = struct.unpack_from('<H', body, 0)[0]
                schemas[sid], _ = string(body, 2)
            elif op == 0x04:                             # channel
                cid, sid = struct.unpack_from('<HH', body, 0)
                topic, pos = string(body, 4)
                _, pos = string(body, pos)               # message encoding (cdr)
                end = pos + 4 + struct.unpack_from('<I', body, pos)[0]
                pos, qos = pos + 4, []
                while pos < end:
                    key, pos = string(body, pos)
                    value, pos = string(body, pos)
                    if key == 'offered_qos_profiles':
                        qos = parse_qos(value)
                yield 'channel', cid, (topic, schemas.get(sid, ''), qos)
            elif op == 0x05:                             # message
                cid = struct.unpack_from('<H', body, 0)[0]
                stamp = struct.unpack_from('<Q', body, 6)[0]
                yield 'message', cid, (stamp, body[22:])


def _sqlite_contents(path):
    """As :func:`_mcap_contents`, of a sqlite3 storage file (messages read by a cursor)."""
    import sqlite3
    from rosbags.rosbag2.metadata import parse_qos
    con = sqlite3.connect(f'file:{path}?mode=ro', uri=True)
    try:
        for cid, name, msgtype, qos in list(con.execute(
                'SELECT id, name, type, offered_qos_profiles FROM topics ORDER BY id')):
            yield 'channel', cid, (name, msgtype, parse_qos(qos) if qos else [])
        for cid, stamp, data in con.execute('SELECT topic_id, timestamp, data FROM messages '
                                            'ORDER BY id'):
            yield 'message', cid, (stamp, data)
    finally:
        con.close()


def recover_bag(path):
    """Rebuild a complete bag from a recording that ended without closing (a SIGKILLed
    recorder): what its checkpoints put into the storage file, with the description it kept
    beside it. The incomplete storage file stays, renamed ``*.incomplete``.

    Parameters
    ----------
    path : str or path-like
        The bag folder.

    Returns
    -------
    dict or None
        None for a complete bag (``metadata.yaml`` present); else ``{'messages': N,
        'end_time_s': t, 'storage': 'mcap' | 'sqlite3'}``.

    Raises
    ------
    InputError
        Naming the folder, if there is nothing to recover.
    """
    import glob
    import shutil
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    path = os.path.abspath(str(path))
    if os.path.isfile(os.path.join(path, 'metadata.yaml')):
        return None
    files = glob.glob(os.path.join(path, '*.mcap')) + glob.glob(os.path.join(path, '*.db3'))
    if not os.path.isdir(path) or not files:
        raise bag_error(path, 'no recording to recover here (no metadata.yaml and no .mcap or '
                               '.db3 file)')
    storage = files[0]
    mcap = storage.endswith('.mcap')
    contents = (_mcap_contents if mcap else _sqlite_contents)(storage)
    try:                           # the first record read before anything is written
        first = next(contents, None)
    except Exception as exc:  # noqa: BLE001 - any damage is reported, naming the file
        raise bag_error(storage, f'cannot recover the recording ({type(exc).__name__}: '
                                  f'{exc})') from None
    custom = {}
    try:
        with open(os.path.join(path, RECORDING_SIDECAR)) as f:
            custom = {str(k): str(v) for k, v in json.load(f).items()}
    except (OSError, ValueError, AttributeError):
        pass
    typestore = get_typestore(Stores.ROS2_KILTED)
    # written beside, under the bag's own name (metadata.yaml names its storage file), then
    # moved in; one record at a time (bounded memory, whatever the file's size)
    work = os.path.join(path, '.recovering')
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    tmp = os.path.join(work, os.path.basename(path))
    writer = Writer(tmp, version=Writer.VERSION_LATEST,
                    storage_plugin=StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3)
    writer.open()
    count = end = 0
    try:
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        writer.set_custom_data(CUSTOM_PREFIX + 'recovered', 'true')
        conns = {}
        items = itertools.chain([first] if first else [], contents)
        try:
            for kind, cid, item in items:
                if kind == 'channel':
                    if cid not in conns:
                        topic, msgtype, qos = item
                        conns[cid] = writer.add_connection(topic, msgtype, typestore=typestore,
                                                           offered_qos_profiles=qos)
                elif cid in conns:
                    stamp, data = item
                    writer.write(conns[cid], stamp, data)
                    count += 1
                    end = max(end, stamp)
        except Exception as exc:  # noqa: BLE001 - any damage is reported, naming the file
            raise bag_error(storage, f'cannot recover the recording ({type(exc).__name__}: '
                                      f'{exc})') from None
    except BaseException:
        writer.close()
        shutil.rmtree(work, ignore_errors=True)
        raise
    writer.close()
    os.replace(storage, storage + '.incomplete')
    for name in os.listdir(tmp):
        os.replace(os.path.join(tmp, name), os.path.join(path, name))
    shutil.rmtree(work, ignore_errors=True)
    return {'messages': count, 'end_time_s': end * 1e-9,
            'storage': 'mcap' if mcap else 'sqlite3'}
