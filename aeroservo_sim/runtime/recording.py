"""The recorder node's parameters, checked once: :class:`RecorderConfig`.

``recorder_node`` declares the :data:`~aeroservo_sim.runtime.parameters.RECORDER` table and
builds its configuration with :meth:`RecorderConfig.from_parameters`, which checks the values
(bag folder, storage, the run's parameters as JSON, mode and lockstep reliability) and resolves
the defaults that come from the run's parameters; :class:`StepLedger` keeps the account of
the steps a recording holds and misses of each per-step topic. Plain Python: no rclpy.
"""
import json
import os
from dataclasses import dataclass, field

from ..inputs.errors import InputError
from .cdr import STEP_TAG
from ..vocabulary import MODES, RELIABILITIES, STORAGES

__all__ = ['RecorderConfig', 'StepLedger', 'StepSet', 'region_tagged_topic', 'step_of']

_STEP_TAG = STEP_TAG.encode()


def region_tagged_topic(region_topic):
    """The topic of the plant's region tagged with its step and run (a Float64MultiArray of
    one value, ``region`` in its layout): ``region`` -> ``region_tagged``. A recorder of a run
    records it as that run's ``region`` (``std_msgs/Int32`` has room for no tag, so two
    graphs' ``/region`` on one domain cannot be told apart).
    """
    return f'{region_topic}_tagged'


def step_of(raw):
    """The step tag of a serialized Float64MultiArray (``step=<k>`` in its layout), or None
    (a byte search, about 0.5 us).
    """
    at = raw.find(_STEP_TAG, 8)
    if at < 0:
        return None
    end = raw.find(b'\0', at)
    digits = bytes(raw[at + len(_STEP_TAG):end])
    return int(digits) if digits.isdigit() else None


class StepSet:
    """A set of step indices, one byte per step (an hour at 1 kHz: 3.6 MB), grown as steps
    come; a step far beyond those seen (more than four times as far, and a million steps) is
    kept apart in a plain set, so that no forged tag makes the array huge.
    """

    def __init__(self):
        self._bits = bytearray(1024)
        self._far = set()
        self.max = None

    def add(self, k):
        if k < 0:
            return
        bits = self._bits
        if k >= len(bits):
            if k > 4 * len(bits) + (1 << 20):
                self._far.add(k)
                self.max = k if self.max is None else max(self.max, k)
                return
            bits.extend(bytes(max(k + 1, 2 * len(bits)) - len(bits)))
        bits[k] = 1
        self.max = k if self.max is None else max(self.max, k)

    def count(self, n=None):
        """How many steps of 0 ... n - 1 (all: None) are in the set."""
        if n is None:
            return self._bits.count(1) + len(self._far)
        return self._bits[:max(n, 0)].count(1) + sum(1 for k in self._far if k < n)

    def __bool__(self):
        return self.max is not None


class StepLedger:
    """The steps a recording holds of each per-step topic, and so those it missed.

    A plant publishes, for each step k = 0 ... K of a run, one message on each of its per-step
    topics (``/clock`` outside realtime, sensors, nonlinear parameters, region, state where
    published), and its controller answers steps 0 ... K - 1 with a command each. Sensors,
    parameters, state and commands carry their step's tag, ``/clock`` its step's time: their
    distinct steps are counted (a lockstep resend, recorded again, is no second step). The
    region (``std_msgs/Int32``) carries nothing: its messages are counted. The last step K is
    the largest of the plant's last status (``steps``) and the tags seen.

    Parameters
    ----------
    topics : dict of str to str
        ``{topic: kind}`` of the per-step topics, kind ``'tagged'`` (sensors, parameters,
        state), ``'command'`` (one step fewer is expected), ``'clock'`` or ``'counted'``.
    """

    KINDS = ('tagged', 'command', 'clock', 'counted')

    def __init__(self, topics):
        bad = {t: k for t, k in topics.items() if k not in self.KINDS}
        if bad:
            raise ValueError(f'unknown per-step topic kinds {bad}; kinds: {self.KINDS}')
        self.kinds = dict(topics)
        self.steps = {t: StepSet() for t, k in topics.items() if k != 'counted'}
        self.clock_stamps = {t: set() for t, k in topics.items() if k == 'clock'}
        self.dt_ns = None           # the plant's step [ns] (plant_info): /clock -> step
        self.counts = dict.fromkeys(topics, 0)
        self.published = set()      # topics a publisher was matched on at some time
        self.plant_steps = None     # ``steps`` of the plant's last status
        self.untagged = 0           # tagged-topic messages without a tag (counted apart)

    def message(self, topic, raw=None, step=None):
        """A message recorded on ``topic`` (its bytes, or its ``step`` when known)."""
        self.counts[topic] += 1
        kind = self.kinds[topic]
        if kind == 'counted':
            return
        if step is None and kind != 'clock':
            step = step_of(raw)
        if step is None:
            self.untagged += 1
            return
        self.steps[topic].add(step)

    def clock(self, topic, stamp_ns):
        """A ``/clock`` message at ``stamp_ns`` [ns]: each step has a time of its own (the
        step ``round(stamp / dt)`` once ``dt_ns`` is known, else the stamp itself).
        """
        self.counts[topic] += 1
        if self.dt_ns:
            self.steps[topic].add(int(round(stamp_ns / self.dt_ns)))
        else:
            self.clock_stamps[topic].add(stamp_ns)

    def plant_status(self, steps):
        """The plant said it is at step ``steps``."""
        if isinstance(steps, int) and steps >= 0:
            self.plant_steps = steps

    def last_step(self):
        """K: the run's last step, as far as the recording knows (None: nothing known)."""
        seen = [s.max for t, s in self.steps.items() if s and self.kinds[t] != 'clock']
        known = seen + ([self.plant_steps] if self.plant_steps is not None else [])
        return max(known) if known else None

    def report(self):
        """``{'last_step', 'expected', 'recorded', 'missed', 'complete', 'unpublished'}``:
        per topic the steps expected (K + 1; K for the command), recorded (distinct steps,
        or messages of a counted topic) and missed (expected - recorded, at least 0);
        ``complete`` only if no topic missed a step; ``unpublished``: the topics no publisher
        was ever matched on (not expected).
        """
        last = self.last_step()
        expected, recorded, missed = {}, {}, {}
        for topic, kind in self.kinds.items():
            if topic not in self.published and not self.counts[topic]:
                continue
            n = 0 if last is None else last + (0 if kind == 'command' else 1)
            if kind == 'counted':
                got = self.counts[topic]
            elif kind == 'clock':
                got = self.steps[topic].count() + len(self.clock_stamps[topic])
            else:
                got = self.steps[topic].count(n)
            expected[topic], recorded[topic] = n, got
            missed[topic] = max(n - got, 0)
        return {'last_step': last, 'expected': expected, 'recorded': recorded,
                'missed': missed, 'complete': last is not None and not any(missed.values()),
                'unpublished': sorted(t for t in self.kinds if t not in expected)}


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder node's parameters, validated once (:meth:`from_parameters`).

    Attributes
    ----------
    output : str
        The bag folder to create: absolute, ``~`` expanded; it does not exist yet.
    storage : {'mcap', 'sqlite3'}
        The bag's storage.
    mode : {'realtime', 'lockstep', 'freerun'}
        The plant's mode (QoS and time source): the ``mode`` parameter, else
        ``run_parameters['mode']``, else ``'lockstep'``.
    lockstep_reliability : {'reliable', 'best_effort'}
        The plant's lockstep reliability: the parameter, else
        ``run_parameters['lockstep_reliability']``, else ``'reliable'``.
    run_parameters : dict
        The run's parameters (the ``run_parameters`` JSON object), stored in the bag.
    run_id : str
        The run the recorder belongs to (empty: the first plant's).
    history_depth : int
        Reader history depth of every subscription.
    topics : dict of str to str
        The topic parameters (``sensors_topic``, ..., ``recorder_status_topic``) and their
        names as given (not yet resolved).
    """

    output: str
    storage: str
    mode: str
    lockstep_reliability: str
    run_parameters: dict
    run_id: str
    history_depth: int
    topics: dict = field(default_factory=dict)

    @property
    def sim_time(self):
        """True where the bag is stamped with sim time (``/clock``): every mode but realtime."""
        return self.mode != 'realtime'

    @classmethod
    def from_parameters(cls, values, node='recorder_node'):
        """Check the declared values (``{name: value}``) and resolve the defaults.

        Parameters
        ----------
        values : dict
            The values of the recorder's parameters (``declare_all(node, RECORDER)``).
        node : str, optional
            The node's name, used in the errors.

        Returns
        -------
        RecorderConfig

        Raises
        ------
        InputError
            Naming the parameter (or, for an existing bag folder, the folder): no ``output``
            given, an ``output`` that exists already, a ``storage`` not in ``STORAGES``, a
            ``run_parameters`` that is not a JSON object, a ``mode`` or
            ``lockstep_reliability`` (given or from the run's parameters) not among the
            allowed words.
        """
        if not values['output']:
            raise InputError('no bag folder given (parameter output)', node, 'output')
        output = os.path.abspath(os.path.expanduser(values['output']))
        if os.path.exists(output):
            raise InputError('the bag folder exists already; not overwriting it', output)
        if values['storage'] not in STORAGES:
            raise InputError(f'must be one of {STORAGES}, got {values["storage"]!r}', node,
                             'storage')
        try:
            run_parameters = json.loads(values['run_parameters'] or '{}')
        except ValueError as exc:
            raise InputError(f'not JSON: {exc}', node, 'run_parameters') from None
        if not isinstance(run_parameters, dict):
            raise InputError('must be a JSON object', node, 'run_parameters')
        mode = values['mode'] or run_parameters.get('mode') or 'lockstep'
        if mode not in MODES:
            raise InputError(f'must be one of {MODES}, got {mode!r}', node, 'mode')
        reliability = (values['lockstep_reliability']
                       or run_parameters.get('lockstep_reliability') or 'reliable')
        if reliability not in RELIABILITIES:
            raise InputError(f'must be one of {RELIABILITIES}, got {reliability!r}', node,
                             'lockstep_reliability')
        return cls(output=output, storage=values['storage'], mode=mode,
                   lockstep_reliability=reliability, run_parameters=run_parameters,
                   run_id=values['run_id'], history_depth=values['history_depth'],
                   topics={k: v for k, v in values.items() if k.endswith('_topic')})
