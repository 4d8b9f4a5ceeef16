"""recorder_node: records the plant's topics into a rosbag2 folder (mcap or sqlite3).

Written with the pure-Python ``rosbags`` library, so no rosbag2 install is needed, and read by
``ros2 bag info`` / ``ros2 bag play`` of a real install (CDR payloads, rosbag2 metadata v9,
message definitions and RIHS01 type hashes in the storage).

Recording
    Every subscription is *raw* (``create_subscription(..., raw=True)``): the callback gets the
    serialized CDR bytes exactly as they travelled, and writes them into the bag at once -- no
    deserialization, no re-serialization, ~10 us of Python per message.
Timestamps
    Sim time: the latest ``/clock`` received (the plant publishes ``/clock`` before the outputs
    of each step, so a step's sensors carry that step's time).  In ``realtime`` mode, where
    there is no ``/clock``, the system clock (``time.time_ns()``, what ``ros2 bag record``
    uses) -- also when ``use_sim_time`` is true.  Messages before the first ``/clock``
    (``plant_info``, the status while paused) are stamped 0 in sim time.
QoS
    Reliability and durability of the plant's profile for the ``mode`` (``qos.for_mode``,
    ``qos.METADATA``, ``qos.STATUS``, ``qos.CLOCK``, ``qos.COMMAND``), with a deep keep-last
    reader history (``history_depth``): the depth is not part of QoS matching, and a deep
    reader queue rides out recorder stalls without losing samples.  In lockstep the per-step
    readers keep all: a sample they acknowledged stays until it is written, and the plant
    waits for those acknowledgements every ``reader_ack_window`` steps, so a lockstep
    recording is lossless whatever the load (``runtime.lockstep.ReaderWait``).
    ``plant_info`` is transient-local, so the latched description is recorded even if the
    recorder starts late.
Metadata
    ``custom_data`` of the rosbag2 metadata (``metadata.yaml``, and the mcap file's ``rosbag2``
    metadata record) carries ``aeroservo_sim.model_hash``, ``aeroservo_sim.controller`` and
    ``aeroservo_sim.disturbance_schedule`` (where the run parameters say: ``aeroservo-sim run``
    gives the controller's spec, options and file hash, and the gust schedule),
    ``aeroservo_sim.run_parameters``
    (JSON), ``aeroservo_sim.plant_info`` (JSON), ``aeroservo_sim.mode``,
    ``aeroservo_sim.time_source`` and ``aeroservo_sim.recorder`` (JSON: per-topic counts,
    and ``steps``: the steps recorded and missed of each per-step topic,
    :class:`~aeroservo_sim.runtime.recording.StepLedger`), with the verdict apart in
    ``aeroservo_sim.missed_steps`` (JSON, per topic) and ``aeroservo_sim.complete``
    (``true`` only if no topic missed a step).
    The same information is also in the bag as messages: the latched ``plant_info`` and a
    ``run_parameters`` std_msgs/String (JSON) written when the bag is opened.
Shutdown
    The writer is closed (chunk index, summary, ``metadata.yaml``) in ``destroy_node``, which
    runs on every way out of the spin: SIGINT and SIGTERM (rclpy's handlers shut the context
    down), the plant going away (nothing changes for the recorder), or an exception.  Only
    SIGKILL leaves an unfinished bag: every ``CHECKPOINT`` (0.5 s) what was recorded is put
    into the file (the mcap chunk closed and flushed, the sqlite3 transaction committed), and
    the description is kept beside it (``aeroservo_recording.json``), so
    :func:`aeroservo_sim.bags.recovery.recover_bag` (run by ``aeroservo-sim run`` and ``analyze``)
    rebuilds a complete bag that loses at most the last half second.
Errors
    An existing ``output`` folder is never overwritten: one-line error, exit status 2.
"""
import json
import os
import struct
import sys
import tempfile
import time

from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int32, String

from ..inputs.errors import InputError
from ..runtime.parameters import RECORDER
from ..runtime.recording import RecorderConfig, StepLedger, region_tagged_topic, step_of
from ..runtime.cdr import decode_array, encode_clock, encode_int32, run_dimension
from ..runtime.runs import Admission, RunFilter
from ..vocabulary import CUSTOM_PREFIX, RECORDING_SIDECAR as SIDECAR, STORAGES
from . import qos
from .params import declare_all
from .spin import run_node

__all__ = ['RecorderNode', 'main', 'STORAGES', 'CUSTOM_PREFIX']

RUN_PARAMETERS_TOPIC = 'run_parameters'
#: Wall time [s] between checkpoints of the recording (see RecorderNode._checkpoint).
CHECKPOINT = 0.5

#: Environment variable: set to 0 to keep Fast DDS's default shared-memory buffers.
SHM_ENV = 'AEROSERVO_RECORDER_SHM'

# Fast DDS profile of a recorded graph's processes (fastdds_environment): the default
# shared-memory port of a participant queues 512 messages; a recorder starved of CPU for a
# few tens of ms (2 cores, plant and controller each busy with the lockstep ping-pong)
# overflows it, and the plant's keep-last-1 writers cannot resend what was dropped: measured
# 555 of 5000 steps lost on every topic in a 5 s lockstep run, none with this profile.
_FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>aeroservo_recorder_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <port_queue_capacity>65536</port_queue_capacity>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="aeroservo_recorder" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>aeroservo_recorder_shm</transport_id>
      </userTransports>
      <useBuiltinTransports>true</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="aeroservo_writer" is_default_profile="true">
    <times>
      <{heartbeat}><sec>0</sec><nanosec>{heartbeat_ns}</nanosec></{heartbeat}>
    </times>
  </data_writer>
</profiles>
"""

#: Heartbeat period [s] of every reliable writer in a recorded graph (Fast DDS: 3 s). A reader
#: acknowledges, and asks again for what it lost, when a heartbeat comes: with 3 s, a sample
#: that a loaded recorder dropped had left the writer's 1000-step history before it was asked
#: for, and the plant's wait for the last acknowledgements before it exits (2 s) ran out
#: before any came (seen: the last 40 steps of /clock, /region and /nonlinear_parameters of a
#: loaded 3 s lockstep recording lost).
HEARTBEAT_PERIOD = 0.05


def fastdds_profile(variable):
    """The profile's XML for the Fast DDS that reads ``variable`` (its tag names differ: 2.x
    ``heartbeatPeriod``, 3.x ``heartbeat_period``; an unknown tag voids the whole profile).
    """
    tag = 'heartbeatPeriod' if variable == PROFILES_VARIABLES[1] else 'heartbeat_period'
    return _FASTDDS_PROFILE.replace('{heartbeat}', tag).replace(
        '{heartbeat_ns}', str(int(HEARTBEAT_PERIOD * 1e9)))

_TYPES = {
    Float64MultiArray: 'std_msgs/msg/Float64MultiArray',
    Int32: 'std_msgs/msg/Int32',
    String: 'std_msgs/msg/String',
    Clock: 'rosgraph_msgs/msg/Clock',
}


def _bag_qos(profile):
    """Rosbags ``Qos`` (the offered profile written into the metadata) of an rclpy profile."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def duration(d):
        sec, nsec = divmod(int(d.nanoseconds), 1_000_000_000)
        return QosTime(sec, nsec)

    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               duration(profile.deadline), duration(profile.lifespan),
               QosLiveliness(int(profile.liveliness)),
               duration(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def _deep(profile, depth, keep_all=False):
    """The same profile with a keep-last history of ``depth`` (compatible with the original),
    or with ``keep_all`` a keep-all one.
    """
    if keep_all:
        return QoSProfile(history=HistoryPolicy.KEEP_ALL,
                          reliability=profile.reliability, durability=profile.durability,
                          deadline=profile.deadline, lifespan=profile.lifespan,
                          liveliness=profile.liveliness,
                          liveliness_lease_duration=profile.liveliness_lease_duration)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=profile.reliability, durability=profile.durability,
                      deadline=profile.deadline, lifespan=profile.lifespan,
                      liveliness=profile.liveliness,
                      liveliness_lease_duration=profile.liveliness_lease_duration)


def _recorded_topics(cfg):
    """``(parameter, message type, profile of the publisher)`` of every recorded topic, the
    per-step topics first.
    """
    measurement = qos.for_mode(cfg.mode, 'measurement', cfg.lockstep_reliability)
    command = qos.for_mode(cfg.mode, 'command', cfg.lockstep_reliability)
    topics = [('clock_topic', Clock, qos.CLOCK_RECORD)] if cfg.sim_time else []
    return topics + [('sensors_topic', Float64MultiArray, measurement),
                     ('parameters_topic', Float64MultiArray, measurement),
                     ('region_topic', Int32, measurement),
                     ('state_topic', Float64MultiArray, measurement),
                     ('command_topic', Float64MultiArray, command),
                     ('gust_topic', Float64MultiArray, qos.COMMAND),
                     ('pilot_topic', Float64MultiArray, qos.COMMAND),
                     ('status_topic', String, qos.STATUS),
                     ('info_topic', String, qos.METADATA),
                     ('schedule_topic', String, qos.METADATA)]


#: The per-step topics whose steps a recording accounts for (runtime.recording.StepLedger).
LEDGER_KINDS = {'clock_topic': 'clock', 'sensors_topic': 'tagged', 'parameters_topic': 'tagged',
                'state_topic': 'tagged', 'region_topic': 'counted', 'command_topic': 'command'}


class RecorderNode(Node):
    """Subscribes to the plant graph's topics and writes every message into a rosbag2."""

    def __init__(self, **kwargs):
        super().__init__('recorder_node', **kwargs)
        self.writer = None
        self._closed = False
        # -- parameters ---------------------------------------------------------------------
        self.cfg = cfg = RecorderConfig.from_parameters(declare_all(self, RECORDER))
        # -- core objects: the bag, with a connection per topic ------------------------------
        self.plant_info = None
        self.stamp = 0                   # ns; the latest /clock in sim time
        self.state = 'waiting'
        self._ready_since = None
        self._runs = RunFilter(cfg.run_id)
        # messages of another graph on the domain are kept out, counted and named (_of_run)
        self._admission = Admission(cfg.run_id, bool(cfg.run_id))
        self._run_dim = run_dimension(cfg.run_id)
        topics = _recorded_topics(cfg)
        # A recorder of a run (run_id given: `aeroservo-sim run`) records only that run's
        # graph, also where another graph shares the domain and namespace: /clock and the
        # region carry no run (rosgraph_msgs/Clock, std_msgs/Int32), so in lockstep it writes
        # /clock itself at the sim time of each of its run's sensor steps (t = k dt, what the
        # plant's /clock says), and it records the region from the plant's run-tagged twin
        # (region_tagged), written to the bag as the plant's std_msgs/Int32 /region
        self._own_clock = bool(cfg.run_id) and cfg.mode == 'lockstep' and cfg.sim_time
        self._tagged_region = bool(cfg.run_id) and cfg.mode != 'freerun'
        kinds = dict(LEDGER_KINDS, **({'region_topic': 'tagged'} if self._tagged_region
                                      else {}))
        self._clock_conn, self._clock_tag = None, None
        self.ledger = StepLedger({self._resolve(cfg.topics[key]): kinds[key]
                                  for key, _, _ in topics if key in kinds})
        self._open_bag(topics)
        # -- subscriptions (raw CDR bytes straight into the writer) and recorder_status -----
        self._required = self._subscribe(topics)
        self.pub_status = self.create_publisher(String, cfg.topics['recorder_status_topic'],
                                                qos.METADATA)
        # -- timers: on wall time (sim time may not run yet) ---------------------------------
        wall = RosClock(clock_type=ClockType.STEADY_TIME)
        self._status_timer = self.create_timer(0.05, self._check_ready, clock=wall)
        self.create_timer(0.5, self._publish_status, clock=wall)
        self.create_timer(CHECKPOINT, self._checkpoint, clock=wall)
        self._publish_status()
        self.get_logger().info(
            f'recording {len(topics)} topics to {cfg.output} ({cfg.storage}, {cfg.mode} mode, '
            f'{"sim" if cfg.sim_time else "system"} time stamps)')

    def _open_bag(self, topics):
        """Create the bag, a connection per topic (and ``/run_parameters``), its description,
        and the ``run_parameters`` message.
        """
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.errors import WriterError
        from rosbags.typesys import Stores, get_typestore
        cfg = self.cfg
        typestore = get_typestore(Stores.ROS2_KILTED)
        plugin = StoragePlugin.MCAP if cfg.storage == 'mcap' else StoragePlugin.SQLITE3
        writer = Writer(cfg.output, version=Writer.VERSION_LATEST, storage_plugin=plugin)
        try:
            writer.open()
        except (WriterError, OSError) as exc:
            raise InputError(f'cannot create the bag: {exc}', cfg.output) from None
        self.writer = writer
        self.connections = {}
        for key, msg_type, profile in topics:
            name = self._resolve(cfg.topics[key])
            self.connections[name] = writer.add_connection(
                name, _TYPES[msg_type], typestore=typestore,
                offered_qos_profiles=[_bag_qos(profile)])
        run_conn = writer.add_connection(
            '/' + RUN_PARAMETERS_TOPIC, _TYPES[String], typestore=typestore,
            offered_qos_profiles=[_bag_qos(qos.METADATA)])
        self.connections[run_conn.topic] = run_conn
        self._write_custom()
        writer.write(run_conn, 0 if cfg.sim_time else time.time_ns(),
                     serialize_message(String(data=json.dumps(cfg.run_parameters))))

    def _subscribe(self, topics):
        """A raw subscription per topic; returns ``[(name, subscription)]`` of those that must
        be matched before recording (the plant's per-step topics).
        """
        write, now, required = self.writer.write, time.time_ns, []
        self._ledger_subs = []
        for key, msg_type, profile in topics:
            name = self._resolve(self.cfg.topics[key])
            conn = self.connections[name]
            counted = self.ledger.message if key in LEDGER_KINDS else None
            if key == 'clock_topic' and self._own_clock:
                self._clock_conn = conn          # written from the run's sensor steps
                continue
            if key == 'region_topic' and self._tagged_region:
                name = self._resolve(region_tagged_topic(self.cfg.topics[key]))
                msg_type = Float64MultiArray
                callback = self._region_callback(conn, write, now)
            elif key == 'clock_topic':
                callback = self._clock_callback(conn)
            elif key == 'info_topic':
                callback = self._info_callback(conn)
            elif key == 'sensors_topic' and self._own_clock:
                callback = self._writer_callback(conn, write, now, self._sensors_of_run,
                                                 counted)
            elif msg_type is Float64MultiArray:
                callback = self._writer_callback(conn, write, now, self._array_of_run, counted)
            elif key == 'status_topic':
                callback = self._writer_callback(conn, write, now, self._status_of_run)
            elif key == 'schedule_topic':
                callback = self._writer_callback(conn, write, now, self._json_of_run)
            else:       # region (Int32) in freerun or of a recorder without a run: nothing
                # in the message says its run
                callback = self._writer_callback(conn, write, now, None, counted)
            # lockstep: the per-step readers keep all (an acknowledged sample is one the
            # history holds until it is written; a full history acknowledges nothing more,
            # and the plant waits: nodes.qos, LOCKSTEP_RELIABLE)
            keep_all = self.cfg.mode == 'lockstep' and key in LEDGER_KINDS
            sub = self.create_subscription(msg_type, name, callback,
                                           _deep(profile, self.cfg.history_depth, keep_all),
                                           raw=True)
            if key in ('sensors_topic', 'parameters_topic', 'region_topic', 'clock_topic'):
                required.append((name, sub))
            if key in LEDGER_KINDS:
                self._ledger_subs.append((conn.topic, sub))   # (the bag's topic)
        return required

    def _resolve(self, topic):
        return self.resolve_topic_name(topic)

    def _writer_callback(self, conn, write, now, of_run=None, counted=None):
        """Write the raw message, stamped with sim time (the latest /clock) or the system clock;
        with ``of_run``, only a message that ``of_run(topic, data)`` says is the run's; with
        ``counted``, ``counted(topic, data)`` accounts for its step (the ledger).
        """
        topic, sim_time = conn.topic, self.cfg.sim_time
        if of_run is None:
            def on_message(data):
                write(conn, self.stamp if sim_time else now(), data)
                if counted is not None:
                    counted(topic, data)
        else:
            def on_message(data):
                if of_run(topic, data):
                    write(conn, self.stamp if sim_time else now(), data)
                    if counted is not None:
                        counted(topic, data)
        return on_message

    def _array_of_run(self, topic, data):
        """A Float64MultiArray of this run: its last layout dimension is the run's tag
        (a byte search, ~0.3 us; the run a foreign one carried is read for its name).
        """
        if not self._follow():
            return True
        if data.find(self._run_dim, 8) > 0:
            return True
        try:
            run_id = decode_array(data, run=True)[2]
        except ValueError:
            run_id = None
        return self._admission.accept(topic, run_id)

    def _sensors_of_run(self, topic, data):
        """:meth:`_array_of_run` for the sensors; in lockstep a new step of the run also
        writes its ``/clock`` (t = k dt) first, and stamps what follows with it.
        """
        if not self._array_of_run(topic, data):
            return False
        tag = step_of(data)
        if tag is not None and tag != self._clock_tag and self.plant_info is not None:
            t = tag * float(self.plant_info['dt'])
            self.stamp = round(t * 1e9)
            self.writer.write(self._clock_conn, self.stamp, encode_clock(t))
            self.ledger.clock(self._clock_conn.topic, self.stamp)
            self._clock_tag = tag
        return True

    def _region_callback(self, conn, write, now):
        """The run's region from its run-tagged twin, written as the plant's Int32."""
        topic, sim_time = conn.topic, self.cfg.sim_time

        def on_region(data):
            if not self._array_of_run(topic, data):
                return
            try:
                value = decode_array(data)[0]
                region = int(value[0])
            except (ValueError, IndexError, OverflowError):
                self._admission.refuse(topic, why='malformed')
                return
            write(conn, self.stamp if sim_time else now(), encode_int32(region))
            self.ledger.message(topic, data)
        return on_region

    def _follow(self):
        """False while a recorder started by hand has heard no plant yet (it takes all);
        else its run (given, or the plant's it follows) is the admission's.
        """
        admission = self._admission
        if not admission.fixed and admission.run_id != self._runs.run_id:
            admission.run_id = self._runs.run_id
            self._run_dim = run_dimension(admission.run_id)
        return admission.run_id is not None

    def _json_of_run(self, topic, data):
        """A JSON message (status, schedule) whose ``run_id`` is this run's."""
        if not self._follow():
            return True
        try:
            run_id = json.loads(deserialize_message(data, String).data).get('run_id') or None
        except (ValueError, TypeError, AttributeError):
            run_id = None
        return self._admission.accept(topic, run_id)

    def _status_of_run(self, topic, data):
        """A plant status of this run (:meth:`_json_of_run`); its ``steps`` tell the ledger
        how far the run has gone.
        """
        try:
            status = json.loads(deserialize_message(data, String).data)
        except (ValueError, TypeError, AttributeError):
            status = None
        if not isinstance(status, dict):
            return self._json_of_run(topic, data)
        if self._follow() and not self._admission.accept(topic, status.get('run_id') or None):
            return False
        self.ledger.plant_status(status.get('steps'))
        return True

    def _clock_callback(self, conn):
        write, ledger, topic = self.writer.write, self.ledger, conn.topic
        unpack_le = struct.Struct('<iI').unpack_from
        unpack_be = struct.Struct('>iI').unpack_from

        def on_clock(data):
            # CDR: 4-byte encapsulation header (byte 1: 1 = little endian), int32 sec,
            # uint32 nanosec
            sec, nsec = (unpack_le if data[1] & 1 else unpack_be)(data, 4)
            self.stamp = sec * 1_000_000_000 + nsec
            write(conn, self.stamp, data)
            ledger.clock(topic, self.stamp)
        return on_clock

    def _info_callback(self, conn):
        def on_info(data):
            try:
                info = json.loads(deserialize_message(data, String).data)
                run_id = info.get('run_id')
            except (ValueError, TypeError, AttributeError) as exc:
                self.get_logger().warning(f'plant_info is not a JSON object: {exc}')
                self._admission.refuse(conn.topic, why='not JSON')
                return
            publishers = self.count_publishers(self._resolve(self.cfg.topics['info_topic']))
            if not self._runs.accept(run_id, publishers):
                self._admission.refuse(conn.topic, run_id)
                self.get_logger().warning(f'ignored the plant_info of another run ({run_id!r}): '
                                          'the metadata stay those of this run')
                return
            self.writer.write(conn, self.stamp if self.cfg.sim_time else time.time_ns(), data)
            self.plant_info = info
            if isinstance(info.get('dt'), (int, float)) and info['dt'] > 0:
                self.ledger.dt_ns = info['dt'] * 1e9      # /clock stamps -> steps
            self._write_custom()
            self.get_logger().info(f'plant_info: model {self.plant_info.get("model")!r}, '
                                   f'hash {self.plant_info.get("model_hash")}')
        return on_info

    def _check_ready(self):
        """'recording' once the plant's per-step publishers are matched and plant_info is in
        (plus 0.2 s: matching completes on the two sides at different moments).
        """
        self._note_publishers()
        matched = all(sub.get_publisher_count() > 0 for _, sub in self._required)
        if not (matched and self.plant_info is not None):
            self._ready_since = None
            return
        now = time.monotonic()
        if self._ready_since is None:
            self._ready_since = now
        elif now - self._ready_since >= 0.2:
            self._status_timer.cancel()
            self.state = 'recording'
            self.get_logger().info('matched to the plant: recording (recorder_status)')
            self._publish_status()

    def status(self):
        """The recorder's state, output and per-topic counts (the recorder_status JSON), and
        the account of the steps recorded and missed so far (``steps``:
        :meth:`~aeroservo_sim.runtime.recording.StepLedger.report`).
        """
        return {'state': self.state, 'run_id': self.cfg.run_id or None,
                'output': self.cfg.output, 'storage': self.cfg.storage,
                'mode': self.cfg.mode, 'sim_time_ns': self.stamp,
                'matched': {name: sub.get_publisher_count() for name, sub in self._required},
                'counts': self.counts(), 'kept_out': self._admission.report(),
                'steps': self.ledger.report()}

    def _note_publishers(self):
        """The ledger's topics with a publisher matched now (expected in the account)."""
        for name, sub in self._ledger_subs:
            if name not in self.ledger.published and sub.get_publisher_count() > 0:
                self.ledger.published.add(name)
        if self._clock_conn is not None:           # our /clock: one per sensor step
            sensors = self._resolve(self.cfg.topics['sensors_topic'])
            if sensors in self.ledger.published:
                self.ledger.published.add(self._clock_conn.topic)

    def _publish_status(self):
        if not self._closed:
            self._note_publishers()
            self.pub_status.publish(String(data=json.dumps(self.status())))

    def _write_custom(self):
        info = self.plant_info or {}
        custom = {'model_hash': str(info.get('model_hash', '')),
                  'model': str(info.get('model', '')),
                  'run_parameters': json.dumps(self.cfg.run_parameters),
                  'plant_info': json.dumps(info) if info else '',
                  'mode': self.cfg.mode, 'time_source': 'sim' if self.cfg.sim_time else 'system',
                  'namespace': self.get_namespace(), 'run_id': str(info.get('run_id', ''))}
        # what aeroservo-sim run says of the controller and the disturbances (launcher)
        for key in ('controller', 'disturbance_schedule'):
            if key in self.cfg.run_parameters:
                custom[key] = json.dumps(self.cfg.run_parameters[key])
        for key, value in custom.items():
            self.writer.set_custom_data(CUSTOM_PREFIX + key, value)
        # the same, next to the storage file, written atomically: a recording killed before
        # it could write metadata.yaml keeps its description (bags.recovery.recover_bag reads it)
        sidecar = os.path.join(self.cfg.output, SIDECAR)
        tmp = sidecar + '.tmp'
        with open(tmp, 'w') as f:
            json.dump({CUSTOM_PREFIX + k: v for k, v in custom.items()}, f)
        os.replace(tmp, sidecar)

    def _checkpoint(self):
        """Put what has been recorded so far into the file (at most ``CHECKPOINT`` s of it is
        held in memory): the pending mcap chunk is closed and flushed, or the sqlite3
        transaction committed. A SIGKILL then loses at most the last checkpoint period, and
        :func:`aeroservo_sim.bags.recovery.recover_bag` rebuilds a complete bag from the rest.
        """
        storage = getattr(self.writer, 'storage', None)
        if storage is None or self._closed:
            return
        chunk = getattr(storage, 'chunk', None)
        if chunk is not None and hasattr(storage, 'close_chunk'):        # mcap
            if chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
        elif hasattr(storage, 'conn'):                                   # sqlite3
            storage.conn.commit()

    def counts(self):
        """Messages written so far, per topic."""
        w = self.writer
        return {c.topic: w.counts[c.id] for c in w.connections}

    def close(self):
        """Finish the bag (idempotent): storage index and summary, then ``metadata.yaml``."""
        if self.writer is None or self._closed:
            return
        self._closed = True
        counts = self.counts()
        steps = self.ledger.report()
        self.writer.set_custom_data(CUSTOM_PREFIX + 'recorder', json.dumps(
            {'counts': counts, 'closed_wall_time': time.time(),
             'kept_out': self._admission.report(), 'steps': steps}))
        # the verdict on its own, where a reader of metadata.yaml looks first
        self.writer.set_custom_data(CUSTOM_PREFIX + 'missed_steps', json.dumps(steps['missed']))
        self.writer.set_custom_data(CUSTOM_PREFIX + 'complete',
                                    'true' if steps['complete'] else 'false')
        t0 = time.perf_counter()
        self.writer.close()
        # print, not the ROS logger: the context is shut down by now (no /rosout)
        print(f'[recorder_node] bag closed in {1e3 * (time.perf_counter() - t0):.0f} ms: '
              f'{self.cfg.output}, {sum(counts.values())} messages ('
              + ', '.join(f'{k} {v}' for k, v in counts.items() if v) + ')'
              + (f'; kept out {self._admission.total} of other runs' if self._admission.total
                 else '')
              + ('; complete: every step of every per-step topic' if steps['complete'] else
                 '; no step recorded' if steps['last_step'] is None else
                 '; INCOMPLETE, steps missed: ' + ', '.join(
                     f'{k} {v} of {steps["expected"][k]}' for k, v in steps['missed'].items()
                     if v)),
              file=sys.stderr, flush=True)

    def destroy_node(self):
        try:
            self.close()
        finally:
            super().destroy_node()


def _quote_json_parameter(argv, name='run_parameters'):
    """Make ``-p run_parameters:={...}`` a string override.

    rcl parses the value of ``-p name:=value`` as YAML, so an unquoted JSON object is a YAML
    mapping, which is no parameter value: rcl_init fails ("Couldn't parse parameter override
    rule").  Quote it as a YAML double-quoted scalar (a JSON string literal is one).
    """
    out = list(argv)
    prefix = f'{name}:='
    for i in range(1, len(out)):
        value = out[i][len(prefix):]
        if out[i - 1] in ('-p', '--param') and out[i].startswith(prefix) \
                and value.lstrip()[:1] in ('{', '['):
            out[i] = prefix + json.dumps(value)
    return out


def fastdds_environment():
    """Environment that gives a process the recorder's large shared-memory buffers.

    The recorder applies it to itself; a graph that records should give it to *every* node
    (the sender's segment matters as well as the receiver's queue): with the recorder alone,
    180 of 60000 steps were lost in a 60 s lockstep run, none with all nodes.

    Returns
    -------
    dict
        ``{variable: path}`` (:func:`profiles_variable`), or ``{}`` if not applicable (a
        profile of the user's, another RMW, ``$AEROSERVO_RECORDER_SHM=0``).
    """
    env = dict(os.environ)
    path = _use_big_shm_buffers(env)
    return {profiles_variable(env): path} if path else {}


#: Where Fast DDS 3 (Kilted and later) and Fast DDS 2 (Jazzy, Humble) read an XML profile.
PROFILES_VARIABLES = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE')


def profiles_variable(environ=os.environ):
    """The environment variable that this installation's Fast DDS reads its XML profiles from.

    Fast DDS 2.x (Jazzy: ``ros-fastrtps`` 2.14) reads only ``FASTRTPS_DEFAULT_PROFILES_FILE``
    and ignores the other; 3.x (Kilted: ``ros-fastdds`` 3.2) reads
    ``FASTDDS_DEFAULT_PROFILES_FILE`` and warns on every node's start about the old name.
    By the installed wheel, else by ``$ROS_DISTRO`` (a ROS install from source or packages).
    """
    from importlib import metadata
    new, old = PROFILES_VARIABLES
    for name, variable in (('ros-fastdds', new), ('ros-fastrtps', old)):
        try:
            metadata.version(name)
            return variable
        except metadata.PackageNotFoundError:
            continue
    return old if environ.get('ROS_DISTRO', '') in ('humble', 'iron', 'jazzy') else new


def _use_big_shm_buffers(environ=os.environ):
    """Point Fast DDS at :func:`fastdds_profile` for this process (before rclpy.init), unless
    the user has a profile of their own, another RMW is chosen, or ``$AEROSERVO_RECORDER_SHM``
    is 0. One file per Fast DDS major version: a Jazzy and a Kilted node can share a graph.
    """
    if environ.get(SHM_ENV, '1') == '0' or any(environ.get(v) for v in PROFILES_VARIABLES) \
            or not environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp').startswith(
                'rmw_fastrtps'):
        return None
    variable = profiles_variable(environ)
    profile = fastdds_profile(variable)
    major = 2 if variable == PROFILES_VARIABLES[1] else 3
    path = os.path.join(tempfile.gettempdir(),
                        f'aeroservo_recorder_fastdds{major}_{os.getuid()}.xml')
    try:
        with open(path) as f:
            current = f.read()
    except OSError:
        current = None
    if current != profile:
        tmp = f'{path}.{os.getpid()}.tmp'
        with open(tmp, 'w') as f:
            f.write(profile)
        os.replace(tmp, path)
    environ[variable] = path
    return path


def _no_python_signal_exceptions():
    """Keep SIGINT / SIGTERM from raising inside a bag write (before rclpy.init).

    rclpy's handlers (installed by ``rclpy.init``, which this leaves alone) shut the context
    down and then chain to the handler found at init time; for SIGINT that is Python's
    ``default_int_handler``, which raises KeyboardInterrupt wherever the main thread is, e.g.
    half-way through writing a record into the mcap chunk (measured: a bag whose index points
    past its data, "Truncated record").  With a no-op handler underneath, a signal only ends
    the spin, and one arriving while the bag is being closed (after rclpy restored these
    handlers) is ignored; SIGKILL remains the way to force an end.
    """
    import signal

    def ignore(signum, frame):
        pass
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, ignore)


def main(args=None):
    _use_big_shm_buffers()
    _no_python_signal_exceptions()
    if args is None:
        sys.argv = _quote_json_parameter(sys.argv)
    else:
        args = _quote_json_parameter(args)
    run_node(RecorderNode, args)


if __name__ == '__main__':
    main()
