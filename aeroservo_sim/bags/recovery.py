"""Recovery of an unfinished recording: a bag whose recorder was killed before it closed it.

A SIGKILLed ``recorder_node`` leaves its storage file without summary or index and no
``metadata.yaml``; what its checkpoints put into the file (the mcap's complete chunks, the
sqlite3 transactions committed) and the description it kept beside it
(``aeroservo_recording.json``) are enough for :func:`recover_bag` to write a complete bag.
"""
import json
import os

from ..vocabulary import CUSTOM_PREFIX, RECORDING_SIDECAR
from .reader import bag_error

__all__ = ['recover_bag']


def _mcap_records(data):
    """``(opcode, content)`` of the records of an mcap file (chunks opened) up to the first
    truncated one: what a recorder killed before its summary left.
    """
    import struct
    import zlib
    out = []

    def records(buf, pos, end):
        while pos + 9 <= end:
            op = buf[pos]
            length = struct.unpack_from('<Q', buf, pos + 1)[0]
            if pos + 9 + length > end:
                return                                   # truncated: the end of the recording
            yield op, bytes(buf[pos + 9:pos + 9 + length])
            pos += 9 + length
    magic = b'\x89MCAP0\r\n'
    if not data.startswith(magic):
        raise ValueError('not an mcap file (no magic)')
    for op, body in records(data, len(magic), len(data)):
        if op != 0x06:                                   # not a chunk
            out.append((op, body))
            continue
        ulen = struct.unpack_from('<Q', body, 16)[0]
        crc = struct.unpack_from('<I', body, 24)[0]
        clen = struct.unpack_from('<I', body, 28)[0]
        compression = body[32:32 + clen].decode()
        rlen = struct.unpack_from('<Q', body, 32 + clen)[0]
        inner = body[40 + clen:40 + clen + rlen]
        if compression:
            from rosbags.rosbag2.storage_mcap import DECOMPRESSORS   # (rosbags' own)
            if compression not in DECOMPRESSORS:
                raise ValueError(f'chunk compression {compression!r} is not supported')
            inner = DECOMPRESSORS[compression](inner, ulen)
        if len(inner) != ulen or (crc and zlib.crc32(inner) != crc):
            break                                        # a damaged chunk: stop before it
        out.extend(records(inner, 0, len(inner)))
    return out


def _mcap_contents(path):
    """Connections ``{id: (topic, msgtype, qos)}`` and messages ``[(id, stamp, data)]``."""
    import struct
    from rosbags.rosbag2.metadata import parse_qos

    def string(b, pos):
        n = struct.unpack_from('<I', b, pos)[0]
        return b[pos + 4:pos + 4 + n].decode(), pos + 4 + n
    with open(path, 'rb') as f:
        data = f.read()
    schemas, channels, messages = {}, {}, []
    for op, body in _mcap_records(data):
        if op == 0x03:                                   # schema
            sid = struct.unpack_from('<H', body, 0)[0]
            schemas[sid], _ = string(body, 2)
        elif op == 0x04:                                 # channel
            cid, sid = struct.unpack_from('<HH', body, 0)
            topic, pos = string(body, 4)
            _, pos = string(body, pos)                   # message encoding (cdr)
            end = pos + 4 + struct.unpack_from('<I', body, pos)[0]
            pos, qos = pos + 4, []
            while pos < end:
                key, pos = string(body, pos)
                value, pos = string(body, pos)
                if key == 'offered_qos_profiles':
                    qos = parse_qos(value)
            channels[cid] = (topic, schemas.get(sid, ''), qos)
        elif op == 0x05:                                 # message
            cid = struct.unpack_from('<H', body, 0)[0]
            stamp = struct.unpack_from('<Q', body, 6)[0]
            messages.append((cid, stamp, body[22:]))
    return channels, messages


def _sqlite_contents(path):
    import sqlite3
    from rosbags.rosbag2.metadata import parse_qos
    con = sqlite3.connect(f'file:{path}?mode=ro', uri=True)
    try:
        channels = {}
        for cid, name, msgtype, qos in con.execute(
                'SELECT id, name, type, offered_qos_profiles FROM topics'):
            channels[cid] = (name, msgtype, parse_qos(qos) if qos else [])
        messages = list(con.execute('SELECT topic_id, timestamp, data FROM messages '
                                    'ORDER BY id'))
    finally:
        con.close()
    return channels, messages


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
    try:
        channels, messages = (_mcap_contents if mcap else _sqlite_contents)(storage)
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
    # moved in
    work = os.path.join(path, '.recovering')
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    tmp = os.path.join(work, os.path.basename(path))
    writer = Writer(tmp, version=Writer.VERSION_LATEST,
                    storage_plugin=StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3)
    writer.open()
    try:
        conns = {cid: writer.add_connection(topic, msgtype, typestore=typestore,
                                            offered_qos_profiles=qos)
                 for cid, (topic, msgtype, qos) in sorted(channels.items())}
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        writer.set_custom_data(CUSTOM_PREFIX + 'recovered', 'true')
        end = 0
        for cid, stamp, data in messages:
            if cid in conns:
                writer.write(conns[cid], stamp, data)
                end = max(end, stamp)
    finally:
        writer.close()
    os.replace(storage, storage + '.incomplete')
    for name in os.listdir(tmp):
        os.replace(os.path.join(tmp, name), os.path.join(path, name))
    shutil.rmtree(work, ignore_errors=True)
    return {'messages': len(messages), 'end_time_s': end * 1e-9,
            'storage': 'mcap' if mcap else 'sqlite3'}
