"""Read the rosbag2 folders written by ``recorder_node``: topics and metadata (no ROS needed).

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

The analysis of a bag is :mod:`aeroservo_sim.bags.report`, the per-step series it reads
:mod:`aeroservo_sim.bags.align`, the recovery of an unfinished one
:mod:`aeroservo_sim.bags.recovery`.
"""
import json
import os
from dataclasses import dataclass, field

import numpy as np

from ..runtime.cdr import STEP_TAG, decode_array
from ..inputs.errors import InputError
from ..vocabulary import CUSTOM_PREFIX

__all__ = ['BagData', 'TopicData', 'read_bag', 'bag_error']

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
    tags : ndarray (N,) of int64 or None
        The step tag of each message of an array topic (the step whose sensors it carries,
        or, on ``actuator_command``, answers; -1: untagged); None for other types.
    """

    topic: str
    msgtype: str
    t: np.ndarray
    stamps: np.ndarray
    values: object
    channels: list = field(default_factory=list)
    duplicates: int = 0
    tags: np.ndarray = None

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
    def controller(self):
        """The run's controller as ``aeroservo-sim run`` recorded it (spec, type, options,
        file, sha256, command_limit, rate_limit), or None.
        """
        value = self.run_parameters.get('controller')
        if value is None:
            value = _json_or_text(self.custom_data.get(CUSTOM_PREFIX + 'controller', ''))
        return value if isinstance(value, dict) else None

    @property
    def disturbance_schedule(self):
        """The disturbances ``aeroservo-sim run`` scheduled (a list; [] if not recorded)."""
        value = self.run_parameters.get('disturbance_schedule')
        if value is None:
            value = _json_or_text(self.custom_data.get(CUSTOM_PREFIX + 'disturbance_schedule',
                                                       ''))
        return value if isinstance(value, list) else []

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

    def recording(self):
        """The account of the steps the recording holds and missed per topic.

        The recorder's own (``aeroservo_sim.recorder`` in the metadata, ``source``
        ``'recorder'``), else one made from the bag's content (``'content'``: a recovered
        bag, or one of an older recorder): see
        :meth:`aeroservo_sim.runtime.recording.StepLedger.report`. Topics are named as
        recorded (``'/sensors'``).

        Returns
        -------
        dict
            ``last_step``, ``expected``, ``recorded``, ``missed`` (per topic), ``complete``,
            ``unpublished``, ``source``.
        """
        try:
            recorder = json.loads(self.custom_data.get(CUSTOM_PREFIX + 'recorder') or '{}')
        except ValueError:
            recorder = {}
        steps = recorder.get('steps') if isinstance(recorder, dict) else None
        if isinstance(steps, dict) and isinstance(steps.get('missed'), dict):
            return {**steps, 'source': 'recorder'}
        from ..runtime.recording import StepLedger
        kinds = {'clock': 'clock', 'sensors': 'tagged', 'nonlinear_parameters': 'tagged',
                 'state': 'tagged', 'region': 'counted', 'actuator_command': 'command'}
        present = {key: td for key, td in self.topics.items() if key in kinds and len(td)}
        ledger = StepLedger({td.topic: kinds[key] for key, td in present.items()})
        ledger.published.update(td.topic for td in present.values())
        dt = (self.plant_info or {}).get('dt')
        if isinstance(dt, (int, float)) and dt > 0:
            ledger.dt_ns = dt * 1e9
        for key, td in present.items():
            if kinds[key] == 'clock':
                for stamp in np.round(np.asarray(td.values, float) * 1e9).astype(np.int64):
                    ledger.clock(td.topic, int(stamp))
            elif kinds[key] == 'counted':
                ledger.counts[td.topic] = len(td) + td.duplicates
            else:
                for tag in td.tags:
                    ledger.message(td.topic, step=int(tag) if tag >= 0 else None)
        last = self.status()
        if last is not None:
            ledger.plant_status(last.get('steps'))
        return {**ledger.report(), 'source': 'content'}


# -- reading -------------------------------------------------------------------------------
def bag_error(path, what):
    """The :class:`~aeroservo_sim.inputs.errors.InputError` of a bag, naming its folder or file."""
    return InputError(what, str(path))


def _custom_data(path):
    from ..inputs import limits, safeyaml
    try:
        meta = safeyaml.load_file(os.path.join(path, 'metadata.yaml'), limits.BAG_METADATA_BYTES,
                                  what='bag metadata file')
        info = meta['rosbag2_bagfile_information']
    except Exception as exc:  # unreadable YAML: the Reader reports it
        raise bag_error(path, f'unreadable metadata.yaml: {exc}') from None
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


def _tags(raw):
    """The step tag of each serialized Float64MultiArray (-1: untagged), as
    :func:`aeroservo_sim.runtime.cdr.decode_array` reads it, by a byte search (the label
    ``step=<k>`` of the second layout dimension; about 0.5 us a message).
    """
    out = np.full(len(raw), -1, dtype=np.int64)
    key = STEP_TAG.encode()
    for i, r in enumerate(raw):
        at = r.find(key, 8)
        if at < 0:
            continue
        end = r.find(b'\0', at)
        digits = r[at + len(key):end]
        if digits.isdigit():
            out[i] = int(digits)
    return out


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
        raise bag_error(path, 'no such bag folder')
    if not os.path.isdir(path):
        raise bag_error(path, 'not a bag folder (give the folder that holds metadata.yaml)')
    if not os.path.isfile(os.path.join(path, 'metadata.yaml')):
        raise bag_error(path, 'not a rosbag2 folder: no metadata.yaml (an unfinished '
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
        raise bag_error(path, f'unreadable or corrupt bag ({type(exc).__name__}: {exc})') \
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
            raise bag_error(path, exc.message) from None
        except Exception as exc:
            raise bag_error(path, f'cannot decode the messages on {topic} '
                                   f'({type(exc).__name__}: {exc})') from None
        topics[key_of(topic)] = TopicData(topic, types[topic], st * 1e-9, st, values,
                                          channels, int((~keep).sum()),
                                          _tags(msgs) if types[topic] == _ARRAY else None)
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

