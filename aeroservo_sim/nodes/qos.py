"""The QoS profiles of the aeroservo_sim node graph, as named choices.

Compatibility rules that shape these choices (DDS request/offer):

* a RELIABLE subscription does not match a BEST_EFFORT publisher (the reverse matches);
* a TRANSIENT_LOCAL subscription does not match a VOLATILE publisher (the reverse matches,
  but then gets no history).

So a topic uses the *same* profile on both sides; subscribers that must accept anything (a
recorder, ``ros2 topic echo``) use ``rclpy.qos.qos_profile_sensor_data`` (best effort,
volatile), which matches every publisher here except METADATA's history.
Figures quoted below are from ``bench/ros_baselines.py`` on the 2-core development machine
(see docs/ros_notes.md).
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = [
    'CLOCK', 'CLOCK_RECORD', 'CLOCK_WRITER', 'COMMAND', 'LOCKSTEP', 'LOCKSTEP_BEST_EFFORT',
    'LOCKSTEP_HISTORY', 'LOCKSTEP_RELIABLE', 'MEASUREMENT', 'METADATA', 'METADATA_READER',
    'RELIABILITIES',
    'STATUS', 'STREAM', 'for_mode',
]

# Sensor outputs, nonlinear parameters and state in realtime mode: a newer sample supersedes
# an older one, so a lost or late sample is better dropped than retransmitted (a retransmit
# arrives after the next sample anyway).  Depth 5 as qos_profile_sensor_data: absorbs a short
# subscriber stall without queuing stale data for long.
MEASUREMENT = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST, depth=5,
    durability=DurabilityPolicy.VOLATILE)

# Actuator commands, pilot inputs and gusts: each one is applied to a specific step and is not
# superseded by a periodic resend, so it is retransmitted if lost (RELIABLE).  Depth 1: at
# most one command per step is in flight, and if a sender ever runs ahead the receiver should
# see the newest command (zero-order hold) rather than a queue of stale ones; KEEP_LAST never
# blocks the publisher (KEEP_ALL could, on a stalled subscriber).
COMMAND = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST, depth=1,
    durability=DurabilityPolicy.VOLATILE)

# Lockstep ping-pong (plant sensors -> controller command -> plant step ...): exactly one
# message in flight per direction, so the loop itself needs depth 1. RELIABLE by default
# (LOCKSTEP): every subscriber matches it, and a recorder gets every step: the writer keeps the
# last LOCKSTEP_HISTORY samples (a few hundred kB at most), so a recorder that stalls for a
# moment (a chunk written, a busy CPU) catches up instead of losing the steps that a depth-1
# writer would have overwritten before they were acknowledged (seen: 1.5 % of a 10 s
# strut-braced-wing run lost in 14-71 ms gaps). A keep-last history never blocks the writer,
# so the history alone only narrows the window (seen: 9222 of 10001 steps of a loaded 10 s
# run): the lossless guarantee is the plant's. While a reader of a node in its
# wait_for_readers (the recorder) is matched, it waits every reader_ack_window (400) steps for
# every reliable reader's acknowledgements (Publisher.wait_for_all_acked; best-effort readers
# are not waited for), so no writer holds more than 400 unacknowledged steps and none leaves
# the history unread; the recorder's lockstep readers keep all, so what they acknowledged stays
# until it is written (runtime.lockstep.ReaderWait; docs/user/recording.md). Each wait is
# bounded (reader_ack_timeout): a dead recorder is given up on, counted and said.
# BEST_EFFORT (plant parameter lockstep_reliability: best_effort) skips the acknowledgement
# traffic: 1.4-1.7x the round trips/s of reliable when plant and controller share a CPU
# (bench/ros_plant.py), no gain when they do not. A lost message is recovered by the plant's
# resend of the step-tagged request (nodes.arrays.step_tag), which a tagging controller answers from
# its cache, so the loop stays deterministic.
LOCKSTEP_HISTORY = 1000

LOCKSTEP_RELIABLE = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_HISTORY,
    durability=DurabilityPolicy.VOLATILE)

LOCKSTEP_BEST_EFFORT = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST, depth=1,
    durability=DurabilityPolicy.VOLATILE)

# The lockstep default: losing nothing matters more than a speed-up that does not hold up.
LOCKSTEP = LOCKSTEP_RELIABLE

# Freerun outputs for a recorder: every step is published as fast as the plant steps; RELIABLE
# with a deep keep-last history rides out recorder stalls of ~100 steps without ever blocking
# the plant (drops beyond that show up as gaps in the step counter; the freerun plant does not
# wait for its recorder as the lockstep one does). Realtime (MEASUREMENT): never waits either;
# the recorder counts the steps it missed per topic (runtime.recording.StepLedger).
STREAM = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST, depth=100,
    durability=DurabilityPolicy.VOLATILE)

# Latched metadata (channel names, units, model info as JSON): a late-joining subscriber gets
# the last message.  Depth 1: only the current description matters.  Subscribers MUST be
# transient local too (this profile or METADATA_READER): a VOLATILE subscriber matches but
# receives no history.
METADATA = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST, depth=1,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)

# Its readers keep more: where several graphs share a domain, the latched samples of every
# run's writer arrive together, and a reader of depth 1 keeps only the last (Jazzy's
# controller lost its own plant's description to another run's that way, and its plant a
# foreign schedule it should have counted). Depth 16 matches METADATA writers and keeps the
# descriptions of 16 writers for the callback, which picks its own run's.
METADATA_READER = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST, depth=16,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)

# Status / diagnostics at a few Hz: every report should arrive; depth 10 covers a few seconds
# of a slow subscriber.
STATUS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST, depth=10,
    durability=DurabilityPolicy.VOLATILE)

# /clock readers: as rclcpp::ClockQoS and the subscription of rclpy's TimeSource
# (use_sim_time): best effort, depth 1 -- only the latest time matters.  Nodes must not rely
# on seeing every tick; step-synchronous data travels on the LOCKSTEP topics.
CLOCK = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST, depth=1,
    durability=DurabilityPolicy.VOLATILE)

# The plant's /clock writer: RELIABLE with the lockstep history, which every CLOCK reader
# still matches (a best-effort reader takes what it gets, without acknowledgements, and is not
# waited for), while the recorder reads it reliably (CLOCK_RECORD) and so stamps every step
# with its own sim time: with a best-effort /clock a recorder that lagged stamped several steps
# alike (seen: 2.4 % of the ticks of a loaded 10 s lockstep run). In lockstep it is one of the
# writers whose acknowledgements the plant waits for (see LOCKSTEP_RELIABLE).
CLOCK_WRITER = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_HISTORY,
    durability=DurabilityPolicy.VOLATILE)

CLOCK_RECORD = CLOCK_WRITER

_BY_MODE = {
    ('realtime', 'measurement'): MEASUREMENT,
    ('realtime', 'command'): COMMAND,
    ('lockstep', 'measurement'): LOCKSTEP,
    ('lockstep', 'command'): LOCKSTEP,
    ('freerun', 'measurement'): STREAM,
    ('freerun', 'command'): COMMAND,
}


RELIABILITIES = ('reliable', 'best_effort')


def for_mode(mode, role, reliability='reliable'):
    """Return the profile of a plant topic for a simulation mode.

    Parameters
    ----------
    mode : {'realtime', 'lockstep', 'freerun'}
        The plant's ``mode`` parameter.
    role : {'measurement', 'command'}
        ``'measurement'`` for plant outputs (sensors, parameters, state), ``'command'`` for
        actuator commands into the plant.
    reliability : {'reliable', 'best_effort'}
        The plant's ``lockstep_reliability``: in lockstep mode ``'best_effort'`` gives
        :data:`LOCKSTEP_BEST_EFFORT` for both roles; ignored in the other modes.

    Returns
    -------
    rclpy.qos.QoSProfile

    Raises
    ------
    ValueError
        On an unknown mode or role.
    """
    if reliability not in RELIABILITIES:
        raise ValueError(f'lockstep reliability must be one of {RELIABILITIES}, '
                         f'got {reliability!r}')
    if mode == 'lockstep' and reliability == 'best_effort' and role in ('measurement',
                                                                       'command'):
        return LOCKSTEP_BEST_EFFORT
    try:
        return _BY_MODE[(mode, role)]
    except KeyError:
        raise ValueError(f'no QoS for mode {mode!r} and role {role!r}; modes: realtime, '
                         'lockstep, freerun; roles: measurement, command') from None
