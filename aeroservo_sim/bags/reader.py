"""Read and analyze the rosbag2 folders written by ``recorder_node`` (no ROS needed).

Reading uses the pure-Python ``rosbags`` library only (no rclpy), so bags can be analyzed on a
machine without ROS 2.

:func:`read_bag` returns a :class:`BagData`: per topic a :class:`TopicData` with the message
times ``t`` [s] (the bag timestamps: sim time in lockstep / freerun, system time in realtime
mode), the values as a NumPy array (``(N, m)`` for Float64MultiArray, ``(N,)`` for Int32 and
Clock) or a list (String; JSON decoded where possible), and the channel names (the layout
label, else ``plant_info``).  On the plant's own topics, exact duplicates (same time stamp,
same bytes: the plant's resend of its first lockstep request) are dropped and counted.
Commands (``actuator_command``, ``gust``, ``pilot_command``) come from other processes and
are stamped with the latest ``/clock`` at their arrival: the stamp may be one step late.

:func:`analyze_bag` computes the same summary as ``aeroservo-sim simulate --json`` from the
recorded sensors: the coordinates are the displacement sensors named like the model's
coordinates, the reference signal is the first nonlinear parameter, region switches come from
the ``region`` topic.
"""
import json
import os
from dataclasses import dataclass, field

import numpy as np

from ..runtime.cdr import decode_array
from ..inputs.errors import InputError
from ..vocabulary import CUSTOM_PREFIX, RECORDING_SIDECAR

__all__ = ['BagData', 'TopicData', 'read_bag', 'analyze_bag', 'analyze_bag_report', 'bag_series',
           'recover_bag', 'CUSTOM_PREFIX']

_ARRAY = 'std_msgs/msg/Float64MultiArray'
# Topics of the plant, whose exact duplicates (same stamp and bytes) are resends of a lockstep
# request.  Not the commands: a command is stamped with the latest /clock when it arrives, and
# the plant's next /clock may overtake it (another publisher), so two equal commands (the zero
# controller) can share a stamp without being duplicates.
_DEDUP = ('/clock', 'clock', 'sensors', 'nonlinear_parameters', 'region', 'state')
# The plant's topics with one message per step (after its /clock of that step).
_PER_STEP = ('sensors', 'nonlinear_parameters', 'region', 'state')


@dataclass
class TopicData:
    """The messages of one topic.

    Attributes
    ----------
    topic : str
        Topic name as recorded (``'/sensors'``).
    msgtype : str
        ROS message type (``'std_msgs/msg/Float64MultiArray'``).
    t : ndarray (N,)
        Bag time stamps [s].
    stamps : ndarray (N,) of int64
        Bag time stamps [ns].
    values : ndarray or list
        ``(N, m)`` float64 for arrays, ``(N,)`` int for Int32, ``(N,)`` float [s] for Clock,
        a list of str / decoded JSON for String.
    channels : list of str
        Channel names of an array topic (``[]`` if unknown).
    duplicates : int
        Exact duplicates dropped.
    """

    topic: str
    msgtype: str
    t: np.ndarray
    stamps: np.ndarray
    values: object
    channels: list = field(default_factory=list)
    duplicates: int = 0

    def __len__(self):
        return len(self.stamps)

    def channel(self, name):
        """The column of channel ``name`` of an array topic."""
        if name not in self.channels:
            raise KeyError(f'{self.topic} has no channel {name!r}; it has {self.channels}')
        return self.values[:, self.channels.index(name)]


@dataclass
class BagData:
    """Everything :func:`read_bag` read from a bag folder.

    Attributes
    ----------
    path : str
        The bag folder.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    topics : dict of str to TopicData
        Keyed by topic name without the leading ``/`` (``'sensors'``, ``'clock'``, ...);
        every topic of the bag, also those without messages.
    plant_info : dict or None
        The plant's description (the recorded latched ``plant_info`` message, else the
        metadata's custom_data).
    run_parameters : dict
        The run's parameters (the ``run_parameters`` message, else custom_data).
    custom_data : dict
        The rosbag2 metadata ``custom_data`` (str to str).
    message_counts : dict
        Messages per topic (as stored, before dropping duplicates).
    """

    path: str
    storage: str
    topics: dict
    plant_info: object
    run_parameters: dict
    custom_data: dict
    message_counts: dict

    def __getitem__(self, name):
        return self.topics[name.lstrip('/')]

    def __contains__(self, name):
        return name.lstrip('/') in self.topics

    @property
    def model_hash(self):
        """Content hash of the plant's model (None if not recorded)."""
        info = self.plant_info or {}
        return info.get('model_hash') or self.custom_data.get(CUSTOM_PREFIX + 'model_hash') \
            or None

    @property
    def time_source(self):
        """``'sim'`` (``/clock``) or ``'system'`` (realtime mode) time stamps."""
        return self.custom_data.get(CUSTOM_PREFIX + 'time_source') or (
            'sim' if 'clock' in self.topics and len(self.topics['clock']) else 'system')

    def status(self):
        """The last ``plant_status`` of the recorded run (a dict; statuses of another run
        are left out), None if none was recorded.
        """
        st = self.topics.get('plant_status')
        values = [v for v in (st.values if st is not None else []) if isinstance(v, dict)]
        run_id = self.custom_data.get(CUSTOM_PREFIX + 'run_id')
        if run_id:
            values = [v for v in values if v.get('run_id') == run_id]
        return values[-1] if values else None


# -- reading -------------------------------------------------------------------------------
def _bag_error(path, what):
    return InputError(what, str(path))


def _custom_data(path):
    from ..inputs import limits, safeyaml
    try:
        meta = safeyaml.load_file(os.path.join(path, 'metadata.yaml'), limits.BAG_METADATA_BYTES,
                                  what='bag metadata file')
        info = meta['rosbag2_bagfile_information']
    except Exception as exc:  # unreadable YAML: the Reader reports it
        raise _bag_error(path, f'unreadable metadata.yaml: {exc}') from None
    custom = info.get('custom_data') if isinstance(info, dict) else None
    return {str(k): str(v) for k, v in (custom or {}).items()}, info


def _json_or_text(text):
    try:
        return json.loads(text)
    except ValueError:
        return text


def _decode(topic, msgtype, raw, typestore):
    """Values of one topic from its serialized messages (vectorized where the layout allows)."""
    n = len(raw)
    if msgtype == _ARRAY and n:
        # the package's own CDR reader (aeroservo_sim.runtime.cdr, checked against rclpy's): it also
        # takes what rclpy writes for an empty array, which rosbags refuses (a size mismatch)
        first, _, label = decode_array(raw[0], label=True)
        m = int(first.size)
        lengths = {len(r) for r in raw}
        values = None
        if len(lengths) == 1 and raw[0][1] == 1 and m:   # one layout, little-endian CDR
            # data (a float64 sequence) is the last field: the last 8 m bytes of each message
            length = lengths.pop()
            block = np.frombuffer(b''.join(raw), dtype=np.uint8).reshape(n, length)
            values = block[:, length - 8 * m:].copy().view('<f8').reshape(n, m)
            if not np.array_equal(values[0], first):
                values = None
        if values is None:  # varying layouts / lengths: one by one
            rows = [np.asarray(decode_array(r)[0], float) for r in raw]
            if len({r.size for r in rows}) != 1:
                raise InputError(f'messages of different lengths on {topic}', None)
            values = np.vstack(rows)
        return values, (label.split(',') if label else [])
    if msgtype == _ARRAY:
        return np.zeros((0, 0)), []
    if msgtype == 'std_msgs/msg/Int32':
        values = np.array([typestore.deserialize_cdr(r, msgtype).data for r in raw]
                          if raw and raw[0][1] != 1 else
                          [int.from_bytes(r[4:8], 'little', signed=True) for r in raw],
                          dtype=np.int64)
        return values, []
    if msgtype == 'rosgraph_msgs/msg/Clock':
        vals = []
        for r in raw:
            c = typestore.deserialize_cdr(r, msgtype).clock
            vals.append(c.sec + 1e-9 * c.nanosec)
        return np.array(vals, float), []
    if msgtype == 'std_msgs/msg/String':
        return [_json_or_text(typestore.deserialize_cdr(r, msgtype).data) for r in raw], []
    return [typestore.deserialize_cdr(r, msgtype) for r in raw], []


def read_bag(path):
    """Read a bag folder written by ``recorder_node`` (or any rosbag2 of these types).

    Parameters
    ----------
    path : str or path-like
        The bag folder (the one holding ``metadata.yaml``).

    Returns
    -------
    BagData

    Raises
    ------
    InputError
        Naming the path: no such folder, not a bag folder, unreadable / truncated / corrupt.
    """
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    path = os.fspath(path)
    if not os.path.exists(path):
        raise _bag_error(path, 'no such bag folder')
    if not os.path.isdir(path):
        raise _bag_error(path, 'not a bag folder (give the folder that holds metadata.yaml)')
    if not os.path.isfile(os.path.join(path, 'metadata.yaml')):
        raise _bag_error(path, 'not a rosbag2 folder: no metadata.yaml (an unfinished '
                               'recording, or not a bag)')
    custom, info = _custom_data(path)
    typestore = get_typestore(Stores.ROS2_KILTED)
    raw, stamps, types, counts = {}, {}, {}, {}
    try:
        with Reader(path) as reader:
            for conn in reader.connections:
                raw.setdefault(conn.topic, [])
                stamps.setdefault(conn.topic, [])
                types[conn.topic] = conn.msgtype
            for conn, stamp, data in reader.messages():
                raw[conn.topic].append(bytes(data))
                stamps[conn.topic].append(stamp)
    except InputError:
        raise
    except Exception as exc:  # rosbags raises ReaderError, struct.error, sqlite3 errors, ...
        raise _bag_error(path, f'unreadable or corrupt bag ({type(exc).__name__}: {exc})') \
            from None
    # a graph in a namespace (run --namespace NS) records /NS/sensors, /NS/clock, ...: the
    # topics are keyed without it, as for a graph without one
    namespace = custom.get(CUSTOM_PREFIX + 'namespace', '').strip('/')

    def key_of(topic):
        name = topic.lstrip('/')
        if namespace and name.startswith(namespace + '/'):
            name = name[len(namespace) + 1:]
        return name
    # A lossless recording of a lockstep or freerun plant (reliable /clock) has one message
    # per step on every per-step topic: the i-th belongs to the i-th /clock, whatever order the
    # recorder's executor took them in after a stall (it stamps with the latest /clock it has
    # taken, which can then be a later step's). Such topics are stamped by their index.
    clock = next((t for t in raw if key_of(t) == 'clock'), None)
    by_index = {}
    if clock is not None and raw[clock]:
        ticks = np.sort(np.asarray(stamps[clock], dtype=np.int64))
        if np.all(np.diff(ticks) > 0):
            # (a run stopped by a signal may end one or two steps short on some topics)
            by_index = {t: ticks[:len(raw[t])] for t in raw
                        if key_of(t) in _PER_STEP and len(ticks) - 2 <= len(raw[t])
                        <= len(ticks)}
    topics = {}
    for topic, msgs in raw.items():
        counts[topic] = len(msgs)
        st = np.asarray(stamps[topic], dtype=np.int64)
        if topic in by_index:
            st = by_index[topic].copy()
        # exact duplicates (same stamp, same bytes) right after each other
        keep = np.ones(len(msgs), bool)
        for i in range(1, len(msgs) if key_of(topic) in _DEDUP and topic not in by_index
                       else 0):
            if st[i] == st[i - 1] and msgs[i] == msgs[i - 1]:
                keep[i] = False
        if not keep.all():
            msgs = [m for m, k in zip(msgs, keep) if k]
            st = st[keep]
        try:
            values, channels = _decode(topic, types[topic], msgs, typestore)
        except InputError as exc:
            raise _bag_error(path, exc.message) from None
        except Exception as exc:
            raise _bag_error(path, f'cannot decode the messages on {topic} '
                                   f'({type(exc).__name__}: {exc})') from None
        topics[key_of(topic)] = TopicData(topic, types[topic], st * 1e-9, st, values,
                                          channels, int((~keep).sum()))
    plant_info = None
    run_id = custom.get(CUSTOM_PREFIX + 'run_id')
    if 'plant_info' in topics and topics['plant_info'].values:
        # the run's own description (a forged or foreign plant_info may be recorded too)
        infos = [v for v in topics['plant_info'].values if isinstance(v, dict)]
        own = [v for v in infos if v.get('run_id') == run_id] if run_id else infos
        plant_info = (own or [None])[-1]
    elif custom.get(CUSTOM_PREFIX + 'plant_info'):
        plant_info = _json_or_text(custom[CUSTOM_PREFIX + 'plant_info'])
    if not isinstance(plant_info, dict):
        plant_info = None
    run_parameters = {}
    if 'run_parameters' in topics and topics['run_parameters'].values:
        run_parameters = topics['run_parameters'].values[-1]
    elif custom.get(CUSTOM_PREFIX + 'run_parameters'):
        run_parameters = _json_or_text(custom[CUSTOM_PREFIX + 'run_parameters'])
    if not isinstance(run_parameters, dict):
        run_parameters = {}
    # channel names from plant_info where a layout carried none
    if plant_info:
        names = {'sensors': [s['name'] for s in plant_info.get('sensors', [])],
                 'nonlinear_parameters': [q['name'] for q in
                                          plant_info.get('nonlinear_parameters', [])],
                 'state': list(plant_info.get('states', []))}
        for key, chans in names.items():
            td = topics.get(key)
            if td is not None and not td.channels and td.values.ndim == 2 \
                    and len(chans) == td.values.shape[1]:
                td.channels = chans
    return BagData(path, str(info.get('storage_identifier', '')), topics, plant_info,
                   run_parameters, custom, counts)


# -- analysis -------------------------------------------------------------------------------
def _aligned(base, other):
    """Indices (into base, into other) of the samples with equal stamps."""
    _, ib, io = np.intersect1d(base.stamps, other.stamps, assume_unique=False,
                               return_indices=True)
    return ib, io


def bag_series(bag):
    """The analysis inputs of a bag: time, coordinates, reference, region, rates.

    Returns
    -------
    dict
        ``t`` (N,) [s], ``names`` (coordinates), ``units`` {name: unit}, ``signals`` (N, m),
        ``ref`` (N,) and ``ref_name``, ``region`` (N,) or None, ``region_names``,
        ``rates`` {name: (N,)} (from the recorded state if any, else numerical derivatives),
        The signals are the sensors named like the model's coordinates (displacements), or
        every sensor where none is (loads and accelerations, as the strut-braced wing's).
        ``dt``, ``time_axis`` ('stamps' or 'samples').

    Raises
    ------
    InputError
        No sensor messages, or no coordinates among the sensors.
    """
    path = bag.path
    if 'sensors' not in bag.topics:
        raise _bag_error(path, 'the bag has no sensors topic (/sensors); recorded topics: '
                               + ', '.join(sorted(bag.topics)))
    sensors = bag.topics['sensors']
    if len(sensors) < 4:
        raise _bag_error(path, f'the bag has {len(sensors)} sensor message(s) on /sensors; '
                               'at least 4 are needed for an analysis')
    info = bag.plant_info
    if not info:
        raise _bag_error(path, 'the bag has no plant_info (sensor kinds and the model\'s '
                               'coordinates are unknown)')
    kinds = {s['name']: s.get('kind') for s in info.get('sensors', [])}
    sensor_units = {s['name']: s.get('unit', '') for s in info.get('sensors', [])}
    coords = [c['name'] for c in info.get('coordinates', [])]
    units = {c['name']: c.get('unit', '') for c in info.get('coordinates', [])}
    names = [c for c in coords if c in sensors.channels and kinds.get(c) == 'displacement']
    if not names:        # sensors that are not coordinates (loads, accelerations): those
        names = list(sensors.channels)
    if not names:
        raise _bag_error(path, f'the sensors have no channel names (model coordinates '
                               f'{coords})')
    units = {n: units.get(n) or sensor_units.get(n, '') for n in names}
    dt = float(info.get('dt') or 0) or None
    if bag.time_source == 'sim':
        t = sensors.t
        time_axis = 'stamps'
    else:   # realtime: wall-clock stamps jitter; the plant publishes once per step
        t = np.arange(len(sensors)) * (dt or float(np.median(np.diff(sensors.t))))
        time_axis = 'samples'
    if dt is None:
        dt = float(np.median(np.diff(t)))
    signals = np.column_stack([sensors.channel(n) for n in names])
    ref, ref_name = signals[:, 0], names[0]
    params = bag.topics.get('nonlinear_parameters')
    if params is not None and len(params) and params.values.shape[1]:
        if time_axis == 'stamps':
            ib, ip = _aligned(sensors, params)
        else:
            ib = ip = np.arange(min(len(sensors), len(params)))
        if len(ib) >= 4:
            keep = ib
            t, signals = t[keep], signals[keep]
            ref = params.values[ip, 0]
            ref_name = params.channels[0] if params.channels else 'nonlinear parameter 0'
            sensors_idx = keep
        else:
            sensors_idx = np.arange(len(sensors))
    else:
        sensors_idx = np.arange(len(sensors))
    region = None
    reg = bag.topics.get('region')
    if reg is not None and len(reg):
        if time_axis == 'stamps':
            _, ir, ia = np.intersect1d(sensors.stamps[sensors_idx], reg.stamps,
                                       return_indices=True)
            if len(ir) == len(sensors_idx):
                region = reg.values[ia]
        elif len(reg) >= len(sensors_idx):
            region = reg.values[:len(sensors_idx)]
    rates = {}
    state = bag.topics.get('state')
    if state is not None and len(state) and time_axis == 'stamps':
        _, ir, ia = np.intersect1d(sensors.stamps[sensors_idx], state.stamps,
                                   return_indices=True)
        if len(ir) == len(sensors_idx):
            for n in names:
                if f'{n}_dot' in state.channels:
                    rates[n] = state.channel(f'{n}_dot')[ia]
    for i, n in enumerate(names):
        if n not in rates:
            rates[n] = np.gradient(signals[:, i], t)
    return {'t': t, 'names': names, 'units': units, 'signals': signals, 'ref': ref,
            'ref_name': ref_name, 'region': region,
            'region_names': list(info.get('regions', [])), 'rates': rates, 'dt': dt,
            'time_axis': time_axis}


def analyze_bag(path, settle_time=None, bag=None):
    """Summary of a recorded run, with the keys of ``aeroservo-sim simulate --json``.

    Parameters
    ----------
    path : str or path-like
        The bag folder.
    settle_time : float, optional
        Start of the settled part [s] (default: the second half of the run).
    bag : BagData, optional
        An already read bag (then ``path`` is only used in messages).

    Returns
    -------
    dict
        ``regime``, ``rms`` (by coordinate name, in the coordinate's unit), ``frequency``
        [Hz], ``steps``, ``settle_time``, ``harmonic_fraction``, ``periodic_misfit``,
        ``region_switches``, ``status`` (as ``summary_from_arrays``), and ``speed``, ``dt``,
        ``switching``, ``events`` (None: not recorded), ``diverged_at``; plus ``bag``,
        ``model_hash``, ``reference``, ``messages`` (per topic), ``duplicates``,
        ``time_axis``.

    Raises
    ------
    InputError
        See :func:`read_bag`; also a bag without sensor messages or coordinates.
    """
    from ..analysis.response import summary_from_arrays
    bag = bag if bag is not None else read_bag(path)
    s = bag_series(bag)
    last = bag.status() or {}
    status = 'diverged' if last.get('state') == 'diverged' else 'ok'
    rp = bag.run_parameters
    speed = last.get('speed', rp.get('speed'))
    regions = _region_report(bag, s, speed)
    summary = summary_from_arrays(s['t'], s['signals'], s['names'], s['ref'], status,
                                  settle_time, s['region'],
                                  regions.pop('unstable_regions', ()))
    out = summary.as_dict()
    out.update(regions)
    out.update({
        'speed': None if speed is None else float(speed), 'dt': s['dt'],
        'switching': rp.get('switching', 'event'), 'events': None,
        'diverged_at': float(last['sim_time']) if status == 'diverged' else None,
        'bag': os.path.abspath(bag.path), 'model_hash': bag.model_hash,
        'reference': s['ref_name'], 'time_axis': s['time_axis'],
        'messages': {k.lstrip('/'): v for k, v in bag.message_counts.items()},
        'duplicates': {k: v.duplicates for k, v in bag.topics.items() if v.duplicates},
    })
    return out


def _region_report(bag, series, speed):
    """The region report of :func:`aeroservo_sim.analysis.response.region_report` for a bag,
    when its model file (plant_info) can be read; ``{}`` otherwise.
    """
    info = bag.plant_info or {}
    region = series.get('region')
    if region is None or not len(region) or speed is None or not info.get('model_file'):
        return {}
    from ..analysis.response import region_report
    from ..inputs.errors import InputError as _InputError
    from ..model.schema import load_model
    try:
        model = load_model(info['model_file'])
    except _InputError:
        return {}
    if model.content_hash != info.get('model_hash'):
        return {}                        # the file has changed since: no claim about it
    return region_report(model, series['t'], np.asarray(region, int), float(speed))


def analyze_bag_report(path, settle_time=None, plot=None):
    """:func:`analyze_bag`, and with ``plot`` the figure of time histories, phase planes and
    spectra (:func:`aeroservo_sim.analysis.plots.bag_figure`). Returns ``(summary, plant_info)``.
    """
    recovered = None
    if os.path.isdir(path) and not os.path.isfile(os.path.join(path, 'metadata.yaml')):
        recovered = recover_bag(path)     # an unfinished recording (a SIGKILLed recorder)
    bag = read_bag(path)
    out = analyze_bag(path, settle_time, bag=bag)
    if recovered is not None:
        out['recovered'] = recovered
    info = bag.plant_info or {}
    if plot:
        from ..analysis.plots import bag_figure
        speed = f' at U = {out["speed"]:g} m/s' if out.get('speed') is not None else ''
        title = (f'{info.get("model", "recorded run")}{speed}: {out["regime"]}, '
                 f'{out["frequency"]:.2f} Hz  ({os.path.basename(os.path.abspath(path))}, '
                 f'{out["steps"]} steps, model {out.get("model_hash") or "?"})')
        bag_figure(bag_series(bag), out, plot, title)
    return out, info


# -- recovery of an unfinished recording ----------------------------------------------------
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
        raise _bag_error(path, 'no recording to recover here (no metadata.yaml and no .mcap or '
                               '.db3 file)')
    storage = files[0]
    mcap = storage.endswith('.mcap')
    try:
        channels, messages = (_mcap_contents if mcap else _sqlite_contents)(storage)
    except Exception as exc:  # noqa: BLE001 - any damage is reported, naming the file
        raise _bag_error(storage, f'cannot recover the recording ({type(exc).__name__}: '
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
