"""The layout of the vector topics (``std_msgs/Float64MultiArray``) and the lockstep step tag.

Array convention
----------------
Every vector topic is a ``std_msgs/Float64MultiArray`` with exactly one layout dimension::

    layout.data_offset = 0
    layout.dim[0].label  = 'h,alpha,beta'   # channel names joined by ',' ('' if unnamed)
    layout.dim[0].size   = len(data)
    layout.dim[0].stride = len(data)

The layout is built once (:func:`make_array`) and the message is reused: in the hot loop only
``msg.data`` changes (:func:`set_data`, or ``msg.data = values.tolist()``).  Receivers check the
length and finiteness with :func:`array_from_msg` and may read the names with
:func:`labels_from_msg`.  The per-step messages travel as CDR bytes in the same layout
(:mod:`aeroservo_sim.runtime.cdr`).

Lockstep step tags
------------------
In lockstep mode the plant's ``sensors`` and the controller's ``actuator_command`` carry the
step index k they belong to, in a second, unit layout dimension (the array shape becomes
``(n, 1)``: the data are unchanged)::

    layout.dim[1].label = 'step=1234'
    layout.dim[1].size  = 1
    layout.dim[1].stride = 1

A controller answers the sensors of step k with a command tagged k (:func:`step_tag`,
:func:`set_step_tag`). The tags make resends safe: a resent request is answered from a cache
instead of stepping the control law twice, and a late duplicate answer is recognised by the
plant (:mod:`aeroservo_sim.runtime.lockstep`). Untagged commands (a controller that does not
know the convention) are accepted as the answer to the current step.
"""
import array
import math

import numpy as np
from builtin_interfaces.msg import Time
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from ..runtime.cdr import RUN_TAG, STEP_TAG, sim_time_parts   # the tags' label prefixes

__all__ = ['make_array', 'set_step_tag', 'step_tag', 'set_data', 'labels_from_msg',
           'array_from_msg', 'all_finite', 'sim_time_msg']


def make_array(values, labels=None, *, tagged=False, run_id=None):
    """Build a Float64MultiArray whose single layout dimension names its channels.

    Parameters
    ----------
    values : array_like
        The data; flattened to float64.
    labels : sequence of str or str, optional
        Channel names, joined with ``','`` into ``dim[0].label`` (a str is used as is).
        None leaves the label empty.
    tagged : bool, optional
        Add the unit dimension of the lockstep step tag (``'step=0'``; see
        :func:`set_step_tag`).
    run_id : str, optional
        Add the last, unit dimension of the run tag (``'run=<id>'``).

    Returns
    -------
    std_msgs.msg.Float64MultiArray
        ``dim[0].size == dim[0].stride == len(data)``, ``data_offset == 0``.

    Raises
    ------
    ValueError
        If the number of labels differs from the number of values, or a label contains ','.
    """
    data = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    if labels is None:
        label = ''
    elif isinstance(labels, str):
        label = labels
    else:
        labels = [str(x) for x in labels]
        if len(labels) != data.size:
            raise ValueError(f'{len(labels)} labels for {data.size} values')
        if any(',' in x for x in labels):
            raise ValueError(f'a channel label must not contain a comma: {labels}')
        label = ','.join(labels)
    dims = [MultiArrayDimension(label=label, size=data.size, stride=data.size)]
    if tagged:
        dims.append(MultiArrayDimension(label=f'{STEP_TAG}0', size=1, stride=1))
    if run_id:
        dims.append(MultiArrayDimension(label=f'{RUN_TAG}{run_id}', size=1, stride=1))
    msg = Float64MultiArray(layout=MultiArrayLayout(dim=dims, data_offset=0))
    set_data(msg, data)
    return msg


def set_step_tag(msg, k):
    """Set the lockstep step tag of a message made with ``make_array(..., tagged=True)``."""
    msg.layout.dim[1].label = f'{STEP_TAG}{k}'
    return msg


def step_tag(msg):
    """Return the lockstep step tag of a Float64MultiArray, or None if it has none.

    A tag is a second layout dimension of size 1 labelled ``'step=<k>'`` with k >= 0 (the run
    tag may follow, :mod:`aeroservo_sim.runtime.cdr`); anything
    else (no second dimension, another label, a malformed number) counts as untagged.
    """
    dims = msg.layout.dim
    if len(dims) == 3 and dims[2].label.startswith(RUN_TAG):
        dims = dims[:2]                           # the run tag follows
    if len(dims) != 2:
        return None
    label = dims[1].label
    if not label.startswith(STEP_TAG):
        return None
    digits = label[len(STEP_TAG):]
    return int(digits) if digits.isdigit() and digits.isascii() else None


def set_data(msg, values):
    """Replace ``msg.data`` with float64 values (the fastest assignment, about 0.4 us).

    Parameters
    ----------
    msg : std_msgs.msg.Float64MultiArray
        The message to fill (its layout is left alone).
    values : array_like
        The new data, flattened to float64.

    Returns
    -------
    std_msgs.msg.Float64MultiArray
        ``msg``.
    """
    data = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    msg.data = array.array('d', data.tobytes())
    return msg


def labels_from_msg(msg):
    """Return the channel names of a message built by :func:`make_array` (``[]`` if none).

    Parameters
    ----------
    msg : std_msgs.msg.Float64MultiArray
        The message.

    Returns
    -------
    list of str
    """
    dims = msg.layout.dim
    return dims[0].label.split(',') if dims and dims[0].label else []


def array_from_msg(msg, n=None, *, topic=None, strict=False):
    """Return ``msg.data`` as a float64 ndarray after checking its length and finiteness.

    Parameters
    ----------
    msg : std_msgs.msg.Float64MultiArray
        The received message.
    n : int, optional
        Required number of values; None accepts any length.
    topic : str, optional
        Topic name used in the error message.
    strict : bool, optional
        Raise ValueError on a bad message instead of returning None.

    Returns
    -------
    numpy.ndarray or None
        A fresh (not shared with the message) 1-D array, or None if the message is bad and
        ``strict`` is false.

    Raises
    ------
    ValueError
        If ``strict`` and the length is not ``n`` or a value is NaN or infinite.
    """
    values = np.frombuffer(msg.data, dtype=np.float64)
    if n is not None and values.size != n:
        reason = f'expected {n} values, got {values.size}'
    elif not np.isfinite(values).all():
        reason = f'non-finite value in {values.tolist()}'
    else:
        return values.copy()
    if strict:
        raise ValueError(f'bad message on {topic or "a topic"}: {reason}')
    return None


_isfinite = math.isfinite


def all_finite(values):
    """True if no value of a float64 array is NaN or infinite (fast for a few values)."""
    if len(values) <= 16:
        return all(map(_isfinite, values.tolist()))
    return bool(np.isfinite(values).all())


def sim_time_msg(t_seconds):
    """Convert a simulation time in seconds into a ``builtin_interfaces/Time``.

    Parameters
    ----------
    t_seconds : float
        Time since the start of the simulation [s], >= 0; rounded to the nanosecond.

    Returns
    -------
    builtin_interfaces.msg.Time
    """
    sec, nanosec = sim_time_parts(t_seconds)
    return Time(sec=sec, nanosec=nanosec)
