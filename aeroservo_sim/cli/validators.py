"""argparse ``type=`` validators shared by the verbs (the ros2cli way: small functions that
raise ``ArgumentTypeError`` with what was expected, so argparse prints one line and exits 2).
"""
import argparse
import os

import numpy as np

from ..inputs import limits
from ..inputs.errors import InputError

__all__ = ['finite_float', 'positive_float', 'nonnegative_float', 'nonnegative_int',
           'positive_int', 'int_list', 'range_spec', 'name_value', 'name_range', 'initial_item',
           'amplitude_frequency', 'gust_spec', 'cpu_list', 'existing_file',
           'macroelement_label', 'domain_id', 'airspeed', 'time_step', 'analysis_delay',
           'delay_list', 'check_speeds', 'check_run_size', 'scheduled_change',
           'scheduled_ramp', 'node_name']


def node_name(text):
    """A ROS node name: a letter or ``_``, then letters, digits and ``_`` (no namespace)."""
    import re
    if not re.fullmatch(r'[A-Za-z_][A-Za-z0-9_]{0,254}', text):
        raise argparse.ArgumentTypeError(f'{text!r} is no ROS node name (a letter or _, then '
                                         'letters, digits, _; no namespace)')
    return text


def scheduled_change(text):
    """``--at T:NAME=VALUE`` or ``T:pause`` (:func:`aeroservo_sim.engine.schedule.parse_at`)."""
    from ..engine.schedule import parse_at
    try:
        return parse_at(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(exc.message) from None


def scheduled_ramp(text):
    """``--ramp T0:T1:NAME=FROM:TO`` (:func:`aeroservo_sim.engine.schedule.parse_ramp`)."""
    from ..engine.schedule import parse_ramp
    try:
        return parse_ramp(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(exc.message) from None


def finite_float(text):
    """A finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f'value must be finite, got {text!r}')
    return value


def positive_float(text):
    """A finite number > 0."""
    value = finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f'value must be a positive number, got {text!r}')
    return value


def nonnegative_float(text):
    """A finite number >= 0."""
    value = finite_float(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f'value must be >= 0, got {text!r}')
    return value


def airspeed(text):
    """An airspeed [m/s]: finite, > 0 and at most ``limits.MAX_SPEED``."""
    value = positive_float(text)
    if value > limits.MAX_SPEED:
        raise argparse.ArgumentTypeError(
            f'airspeed must be at most {limits.MAX_SPEED:g} m/s, got {text!r}')
    return value


def time_step(text):
    """A time step [s] from ``limits.MIN_DT`` to ``limits.MAX_DT``."""
    value = positive_float(text)
    if not limits.MIN_DT <= value <= limits.MAX_DT:
        raise argparse.ArgumentTypeError(f'time step must be from {limits.MIN_DT:g} to '
                                         f'{limits.MAX_DT:g} s, got {text!r}')
    return value


def check_speeds(speeds, option='--speeds'):
    """Refuse airspeeds that are not > 0 and at most ``limits.MAX_SPEED`` [m/s]."""
    speeds = np.asarray(speeds, float)
    if np.any(speeds <= 0) or np.any(speeds > limits.MAX_SPEED):
        raise InputError(f'airspeeds must be > 0 and at most {limits.MAX_SPEED:g} m/s, got '
                         f'{speeds.min():g} to {speeds.max():g}', option)
    return speeds


def check_run_size(duration, dt, model=None, option='--duration'):
    """Refuse an offline run of more than ``limits.STEPS`` steps, or one whose time
    histories would take more than ``limits.RESULT_BYTES`` of memory (with ``model``).

    Raises
    ------
    InputError
        Naming ``option``.
    """
    steps = duration / dt
    if not steps <= limits.STEPS:
        raise InputError(f'{duration:g} s at dt = {dt:g} s is {steps:.3g} steps; at most '
                         f'{limits.STEPS:.0e} steps per run (about 15 min of computing)',
                         option)
    if model is not None:
        from ..model.statespace import input_names, state_names
        columns = (len(state_names(model)) + len(model.outputs) + len(input_names(model))
                   + len(model.nonlinear_parameters) + 2)
        nbytes = 2 * 8 * columns * (steps + 1)     # the histories and one working copy
        if nbytes > limits.RESULT_BYTES:
            raise InputError(f'{steps:.3g} steps of {columns} signals need '
                             f'{nbytes / 2 ** 30:.1f} GB of memory; at most '
                             f'{limits.RESULT_BYTES / 2 ** 30:.0f} GB: shorten the run or '
                             'raise --dt', option)
    return steps


def nonnegative_int(text):
    """A whole number >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'value must be a whole number >= 0, got {text!r}') \
            from None
    if value < 0:
        raise argparse.ArgumentTypeError(f'value must be a whole number >= 0, got {text!r}')
    return value


def positive_int(text):
    """A whole number >= 1."""
    value = nonnegative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'value must be a positive integer, got {text!r}')
    return value


def int_list(text):
    """``D1,D2,...``: whole numbers >= 0."""
    return [nonnegative_int(p) for p in text.split(',') if p.strip()]


def analysis_delay(text):
    """A loop delay [steps] of the closed-loop analysis: 0 to ``limits.ANALYSIS_DELAY``."""
    value = nonnegative_int(text)
    if value > limits.ANALYSIS_DELAY:
        raise argparse.ArgumentTypeError(f'delay must be at most {limits.ANALYSIS_DELAY} steps '
                                         f'(each adds a state per input), got {text!r}')
    return value


def delay_list(text):
    """``D1,D2,...``: loop delays [steps], each as :func:`analysis_delay`."""
    return [analysis_delay(p) for p in text.split(',') if p.strip()]


def range_spec(text):
    """``START:STOP:N`` -> ndarray of N values from START to STOP inclusive."""
    parts = text.split(':')
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f'expected START:STOP:N, got {text!r}')
    try:
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected START:STOP:N with numbers, got {text!r}') \
            from None
    if count < 1 or not (np.isfinite(start) and np.isfinite(stop)):
        raise argparse.ArgumentTypeError(f'N must be a positive integer, got {parts[2]!r}')
    if count > limits.SCAN_POINTS:
        raise argparse.ArgumentTypeError(f'N must be at most {limits.SCAN_POINTS}, got '
                                         f'{parts[2]!r}')
    if count > 1 and stop <= start:
        raise argparse.ArgumentTypeError(f'STOP must be greater than START in {text!r}')
    return np.linspace(start, stop, count)


def name_value(text):
    """``NAME=VALUE`` with a finite number."""
    if '=' not in text:
        raise argparse.ArgumentTypeError(f'expected NAME=VALUE, got {text!r}')
    name, _, value = text.partition('=')
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{value!r} in {text!r} is not a number') from None
    if not np.isfinite(number):
        raise argparse.ArgumentTypeError(f'value must be finite in {text!r}')
    return name.strip(), number


def initial_item(text):
    """One ``--initial`` item, in the words of the plant node's ``initial`` parameter
    (:func:`aeroservo_sim.runtime.parameters.parse_initial`): ``rest``, ``model`` (the model
    file's initial condition) or ``NAME=VALUE`` with a finite number; returned stripped.
    """
    item = text.strip()
    if item in ('rest', 'model'):
        return item
    if '=' not in item:
        raise argparse.ArgumentTypeError(f"expected 'rest', 'model' or NAME=VALUE, got {text!r}")
    name_value(item)
    return item


def name_range(text):
    """``NAME=START:STOP:N``."""
    if '=' not in text:
        raise argparse.ArgumentTypeError(f'expected NAME=START:STOP:N, got {text!r}')
    name, _, spec = text.partition('=')
    return name.strip(), range_spec(spec)


def amplitude_frequency(text):
    """``AMPLITUDE[:FREQUENCY]`` (frequency default 3 Hz)."""
    parts = text.split(':')
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected AMPLITUDE[:FREQUENCY], got {text!r}') \
            from None
    if len(values) > 2 or not all(np.isfinite(values)) or (len(values) == 2 and values[1] <= 0):
        raise argparse.ArgumentTypeError(f'expected AMPLITUDE[:FREQUENCY_HZ > 0], got {text!r}')
    return values[0], (values[1] if len(values) == 2 else 3.0)


def gust_spec(text):
    """``AMPLITUDE[:LENGTH[:DELAY]]`` for a 1-cosine gust [m/s, m, s] (missing: the run
    defaults ``defaults.GUST_LENGTH`` and ``defaults.GUST_DELAY``), or the name of one of the
    model's ``gusts`` (a name starts with a letter).
    """
    if text[:1].isalpha():
        return text
    parts = text.split(':')
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected AMPLITUDE[:LENGTH[:DELAY]], got {text!r}') \
            from None
    if len(values) not in (1, 2, 3) or not all(np.isfinite(values)) \
            or (len(values) >= 2 and values[1] <= 0) or (len(values) == 3 and values[2] < 0):
        raise argparse.ArgumentTypeError(
            f'expected AMPLITUDE[:LENGTH[:DELAY]] with LENGTH > 0 and DELAY >= 0, got {text!r}')
    from .. import defaults
    return values + [defaults.GUST_LENGTH, defaults.GUST_DELAY][len(values) - 1:]


def cpu_list(text):
    """A CPU list in ``taskset -c`` syntax, with CPUs this machine has; returned as given."""
    from ..runtime.scheduling import check_cpus, parse_cpus
    try:
        check_cpus(parse_cpus(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def existing_file(text):
    """Argparse type: a readable file."""
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError(f'no such file: {text!r}')
    return text


def macroelement_label(text):
    """Argparse type: a CAERO7 label (letters, digits, underscore)."""
    t = text.strip().upper()
    if not t or not t.replace('_', '').isalnum():
        raise argparse.ArgumentTypeError(f'expected a CAERO7 label such as STRUT, got {text!r}')
    return t


def domain_id(text):
    """A ROS domain id, 0 .. 232 (0 .. 101 keep Fast DDS's ports below the ephemeral range)."""
    value = nonnegative_int(text)
    if value > 232:
        raise argparse.ArgumentTypeError(f'a ROS domain id is 0 .. 232, got {text!r}')
    return value
