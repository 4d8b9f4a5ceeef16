"""Run-time changes at sim times, known before the run: airspeed steps and ramps, pauses.

A schedule is a list of entries in the words of the command line::

    5.0:speed=20          at t = 5 s the airspeed becomes 20 m/s            (--at)
    3.0:pause             at t = 3 s the run pauses                          (--at)
    2:4:speed=10:20       from t = 2 s to 4 s the airspeed ramps from 10 to 20 m/s (--ramp)

or a YAML file with the same entries under ``changes`` (``--schedule FILE``)::

    changes:
      - 2:4:speed=10:20
      - 5.0:speed=20

Every time is turned into a step once, ``k = round(t / dt)`` (the nearest step), and a change
of step ``k`` is applied before the sensors of step ``k`` are computed: ``y[k]`` and
``x[k+1]`` are those of the new airspeed. Offline (:func:`aeroservo_sim.engine.simulate.
simulate`) and in the plant node (:class:`aeroservo_sim.runtime.plant.PlantCore`) the same
:meth:`RunSchedule.at` is asked at every step, so a lockstep run with a schedule equals the
offline run bit for bit; a realtime run applies the change at the same step, whose wall time
is the run's start plus ``k dt`` (the commands there arrive when they arrive, so that run is
not reproducible anyway).

A ramp is a staircase: the airspeed of the straight line at every ``RAMP_INTERVAL`` of sim
time from its start, and the end value at its end (each level is another airspeed's set of
sub-systems, built when first used: about 1 ms each for the Conner airfoil). A pause stops
the graph's plant at its step until it is resumed (``aeroservo-sim resume``); offline nothing
waits, so a pause changes no number. Disturbances keep the airspeed the run started with.

Plain Python, no ROS.
"""
import math
from dataclasses import dataclass

from ..inputs import limits, safeyaml
from ..inputs.errors import InputError

__all__ = ['Change', 'Entry', 'RunSchedule', 'parse_entry', 'parse_at', 'parse_ramp',
           'load_schedule_file', 'SCHEDULABLE', 'RAMP_INTERVAL', 'MAX_CHANGES']

#: The parameters a schedule can change: name -> (unit, lowest excluded, highest included).
SCHEDULABLE = {'speed': ('m/s', 0.0, limits.MAX_SPEED)}
#: Sim time [s] between two levels of a ramp.
RAMP_INTERVAL = 0.01
#: Changes a schedule may hold once its ramps are expanded (a guard on memory).
MAX_CHANGES = 100_000
#: Bytes of a schedule file.
FILE_BYTES = 1 << 20


@dataclass(frozen=True)
class Change:
    """One change at one step: ``name`` (``speed`` or ``pause``) to ``value`` (None for a
    pause) at step ``step`` (sim time ``step * dt``).
    """

    step: int
    name: str
    value: float = None


@dataclass(frozen=True)
class Entry:
    """One entry of a schedule as the user wrote it: a change at ``start`` (``end`` None) or
    a ramp from ``start`` to ``end`` (``value`` then ``(from, to)``).
    """

    start: float
    name: str
    value: object = None
    end: float = None

    @property
    def text(self):
        """The entry in the command-line syntax (as :func:`parse_entry` reads it)."""
        if self.name == 'pause':
            return f'{_exact(self.start)}:pause'
        if self.end is None:
            return f'{_exact(self.start)}:{self.name}={_exact(self.value)}'
        return (f'{_exact(self.start)}:{_exact(self.end)}:{self.name}='
                f'{_exact(self.value[0])}:{_exact(self.value[1])}')

    def as_dict(self):
        """A JSON object: ``{"at": t, "pause": true}``, ``{"at": t, "speed": U}`` or
        ``{"ramp": [t0, t1], "speed": [U0, U1]}``.
        """
        if self.name == 'pause':
            return {'at': self.start, 'pause': True}
        if self.end is None:
            return {'at': self.start, self.name: self.value}
        return {'ramp': [self.start, self.end], self.name: list(self.value)}


def _exact(x):
    """A float as the shortest text that reads back as the same float (``5``, ``17.447``)."""
    text = repr(float(x))
    return text[:-2] if text.endswith('.0') else text


def _time(text, source):
    try:
        t = float(text)
    except ValueError:
        raise InputError(f'expected a sim time [s], got {text!r}', source) from None
    if not (math.isfinite(t) and t >= 0):
        raise InputError(f'a sim time must be finite and >= 0 s, got {text!r}', source)
    return t


def _value(name, text, source):
    if name not in SCHEDULABLE:
        raise InputError(f"cannot schedule {name!r}; a schedule changes {sorted(SCHEDULABLE)} "
                         "or pauses ('T:pause')", source)
    unit, lo, hi = SCHEDULABLE[name]
    try:
        v = float(text)
    except ValueError:
        raise InputError(f'{name} must be a number [{unit}], got {text!r}', source) from None
    if not (math.isfinite(v) and lo < v <= hi):
        raise InputError(f'{name} must be > {lo:g} and at most {hi:g} {unit}, got {text!r}',
                         source)
    return v


def parse_at(text, source=None):
    """``T:NAME=VALUE`` or ``T:pause`` (``--at``) as an :class:`Entry`."""
    source = source or text
    head, eq, value = text.partition('=')
    parts = head.split(':')
    if not eq and len(parts) == 2 and parts[1].strip() == 'pause':
        return Entry(_time(parts[0], source), 'pause')
    if not eq or len(parts) != 2 or ':' in value:
        raise InputError("expected T:NAME=VALUE (e.g. 5.0:speed=20) or T:pause", source)
    name = parts[1].strip()
    return Entry(_time(parts[0], source), name, _value(name, value, source))


def parse_ramp(text, source=None):
    """``T0:T1:NAME=FROM:TO`` (``--ramp``) as an :class:`Entry`."""
    source = source or text
    head, eq, values = text.partition('=')
    parts, ends = head.split(':'), values.split(':')
    if not eq or len(parts) != 3 or len(ends) != 2:
        raise InputError('expected T0:T1:NAME=FROM:TO (e.g. 2:4:speed=10:20)', source)
    t0, t1, name = _time(parts[0], source), _time(parts[1], source), parts[2].strip()
    if not t1 > t0:
        raise InputError(f'a ramp ends after it starts, got {t0:g} to {t1:g} s', source)
    return Entry(t0, name, (_value(name, ends[0], source), _value(name, ends[1], source)), t1)


def parse_entry(text, source=None):
    """One entry in either syntax: a ramp has two times before its name."""
    if not isinstance(text, str):
        raise InputError(f'expected an entry such as 5.0:speed=20, got {text!r}', source)
    text = text.strip()
    ramp = text.partition('=')[0].count(':') == 2
    return (parse_ramp if ramp else parse_at)(text, source)


def load_schedule_file(path):
    """The entries of a schedule file (YAML: a list of entries under ``changes``).

    Raises
    ------
    InputError
        Naming the file and the entry that is wrong.
    """
    data = safeyaml.load_file(path, FILE_BYTES, InputError, 'schedule file')
    if not isinstance(data, dict) or set(map(str, data)) - {'changes', 'description'}:
        raise InputError("expected a mapping with 'changes' (and optionally 'description')",
                         path)
    changes = data.get('changes') or []
    if not isinstance(changes, list):
        raise InputError('must be a list of entries such as 5.0:speed=20', path, 'changes')
    return [parse_entry(text, f'{path}: changes[{i}]') for i, text in enumerate(changes)]


class RunSchedule:
    """The changes of a run by step.

    Parameters
    ----------
    entries : sequence of Entry
        In the order given; changes of one step are applied in this order.
    dt : float
        The run's time step [s].

    Raises
    ------
    InputError
        Two entries changing the same parameter over one time (a change inside a ramp,
        overlapping ramps, two changes at one step), or too many changes.
    """

    def __init__(self, entries, dt):
        self.entries = list(entries)
        self.dt = float(dt)
        _check_overlaps(self.entries, self.dt)
        self._by_step = {}
        count = 0
        for entry in self.entries:
            for change in self._expand(entry):
                self._by_step.setdefault(change.step, []).append(change)
                count += 1
                if count > MAX_CHANGES:
                    raise InputError(f'more than {MAX_CHANGES} changes (a ramp changes the '
                                     f'airspeed every {RAMP_INTERVAL:g} s)', entry.text)
        self._by_step = {k: tuple(v) for k, v in self._by_step.items()}
        self.last_step = max(self._by_step, default=-1)

    @classmethod
    def from_text(cls, text, dt):
        """A schedule from the plant node's ``schedule`` parameter: entries separated by
        spaces, or a schedule YAML file (a name ending in .yaml or .yml).
        """
        text = (text or '').strip()
        if text.endswith(('.yaml', '.yml')) and ' ' not in text:
            return cls(load_schedule_file(text), dt)
        return cls([parse_entry(t) for t in text.split()], dt)

    def _step(self, t):
        return int(round(t / self.dt))

    def _expand(self, entry):
        if entry.end is None:
            return [Change(self._step(entry.start), entry.name, entry.value)]
        (v0, v1), t0, t1 = entry.value, entry.start, entry.end
        n = max(1, math.ceil((t1 - t0) / RAMP_INTERVAL - 1e-9))
        if n > MAX_CHANGES:
            raise InputError(f'more than {MAX_CHANGES} changes (a ramp changes the airspeed '
                             f'every {RAMP_INTERVAL:g} s)', entry.text)
        out = []
        for j in range(n + 1):
            t = t1 if j == n else t0 + j * RAMP_INTERVAL
            v = v1 if j == n else v0 + (v1 - v0) * (t - t0) / (t1 - t0)
            out.append(Change(self._step(t), entry.name, v))
        return out

    def at(self, k):
        """The changes of step ``k`` (an empty tuple for most steps)."""
        return self._by_step.get(k, ())

    def speeds(self):
        """The airspeeds of the steps (not the ramps' levels): worth building in advance."""
        return sorted({e.value for e in self.entries if e.name == 'speed' and e.end is None})

    def check_duration(self, duration, source='--at'):
        """Refuse an entry that starts after the end of a run of ``duration`` [s]."""
        for e in self.entries:
            if self._step(e.start) > self._step(duration):
                raise InputError(f'{e.text}: starts after the end of the run ({duration:g} s)',
                                 source)

    def texts(self):
        """The entries in the command-line syntax (the plant node's ``schedule``)."""
        return [e.text for e in self.entries]

    def as_list(self):
        """The entries as JSON objects (:meth:`Entry.as_dict`), for summaries and metadata."""
        return [e.as_dict() for e in self.entries]

    def __bool__(self):
        return bool(self._by_step)

    def __len__(self):
        return len(self.entries)


def _check_overlaps(entries, dt):
    by_name = {}
    for e in entries:
        if e.name != 'pause':
            by_name.setdefault(e.name, []).append(e)
    for items in by_name.values():
        for i, a in enumerate(items):
            for b in items[i + 1:]:
                a1 = a.start if a.end is None else a.end
                b1 = b.start if b.end is None else b.end
                same = a.end is None and b.end is None and \
                    round(a.start / dt) == round(b.start / dt)
                if same or max(a.start, b.start) < min(a1, b1) or \
                        (a.end is not None and a.start < b.start < a1) or \
                        (b.end is not None and b.start < a.start < b1):
                    raise InputError(f'{b.text} changes {b.name} while {a.text} does', 'schedule')
