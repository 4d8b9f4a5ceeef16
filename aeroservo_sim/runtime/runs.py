"""Which run a message belongs to: several graphs on one ROS domain keep apart (plain logic).

Every node of a run started by ``aeroservo-sim run`` gets the same ``run_id`` parameter; the
plant makes one when it has none and carries it in ``plant_info`` and ``plant_status`` (and
the recorder in the bag's metadata). A node follows the messages of its own run and counts
the others as *foreign*: a second plant's description, a forged status. A node started by
hand (no ``run_id``) follows the first plant it hears, and another plant only once the first
is gone (a restarted plant), never while two are publishing.

The messages a run's nodes send on the per-step and input topics carry the run too: a last
layout dimension ``'run=<id>'`` of every ``Float64MultiArray`` (:mod:`aeroservo_sim.runtime.cdr`),
the ``run_id`` of every JSON message. :class:`Admission` decides, per message, whether a node
takes it, and counts and names (by the run id it carried) what it kept out.

This protects against mistakes (two runs on one domain, a stray publisher), not against an
attacker on the network: on an untrusted network that is DDS Security's job (SROS2).
"""
import uuid

__all__ = ['Admission', 'MAX_MESSAGE_BYTES', 'RunFilter', 'new_run_id']

#: Largest serialized message [bytes] a node decodes on an input topic (commands, gusts,
#: pilot commands, schedules, sensors): 64 kB is some 8000 doubles, far above any model
#: here; a larger message is refused before it is decoded (one of 10^7 doubles stalled a
#: realtime plant 645 ms).
MAX_MESSAGE_BYTES = 65536


def new_run_id():
    """A fresh run id: 12 hexadecimal digits."""
    return uuid.uuid4().hex[:12]


class RunFilter:
    """Accept or refuse messages by the run id they carry.

    Parameters
    ----------
    run_id : str, optional
        This node's run; empty: follow the first one heard.
    """

    def __init__(self, run_id=''):
        self.run_id = run_id or None
        self.fixed = bool(run_id)
        self.foreign = 0              # messages of another run, refused

    def accept(self, message_run_id, publishers=1):
        """True for a message of this node's run (see the module docstring).

        Parameters
        ----------
        message_run_id : str or None
            The run id the message carries (None: a plant that does not say).
        publishers : int
            Publishers of the topic now (graph query): a different run is followed only
            when its plant is the only one.
        """
        if self.run_id is None:
            self.run_id = message_run_id
            return True
        if message_run_id == self.run_id:
            return True
        if not self.fixed and publishers <= 1:     # the plant followed is gone: a restart
            self.run_id = message_run_id
            return True
        self.foreign += 1
        return False


class Admission:
    """Which messages a node of a run takes, and what it kept out (per topic).

    Parameters
    ----------
    run_id : str or None
        The node's run.
    fixed : bool
        The run was given (``aeroservo-sim run`` sets ``run_id``): then a message without a
        run id is foreign as well. A node started by hand takes those (a user's publisher).
    """

    def __init__(self, run_id, fixed):
        self.run_id = run_id or None
        self.fixed = bool(fixed)
        self.kept_out = {}            # topic -> count
        self._runs = {}               # topic -> {run id carried (or 'none'): count}

    def accept(self, topic, message_run_id):
        """True if a message on ``topic`` carrying ``message_run_id`` (None: none) is the
        run's; else it is counted as kept out.
        """
        if message_run_id == self.run_id and message_run_id is not None:
            return True
        if message_run_id is None and not self.fixed:
            return True
        self.refuse(topic, message_run_id)
        return False

    def refuse(self, topic, message_run_id=None, why=None):
        """Count a message kept out of the run (``why``: instead of the run id it carried,
        e.g. ``'too large'``).
        """
        self.kept_out[topic] = self.kept_out.get(topic, 0) + 1
        key = why or (f'run {message_run_id}' if message_run_id else 'no run id')
        runs = self._runs.setdefault(topic, {})
        runs[key] = runs.get(key, 0) + 1

    @property
    def total(self):
        """Messages kept out, on every topic."""
        return sum(self.kept_out.values())

    def report(self):
        """``{topic: {'count': n, 'from': {what they carried: n}}}`` of what was kept out."""
        return {t: {'count': n, 'from': dict(sorted(self._runs[t].items()))}
                for t, n in sorted(self.kept_out.items())}
