"""Parameter declaration: every parameter with a default, a type, a description and (for
numbers) a range, as ``ros2 param describe`` shows them; and the scheduling parameters.
"""
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.parameter import Parameter

from ..inputs.errors import InputError
from ..runtime.scheduling import apply_scheduling, parse_cpus

__all__ = ['declare', 'declare_all', 'apply_node_scheduling']


def declare(node, name, default, description, *, read_only=False, range=None, integer=False):
    """Declare a statically typed parameter with a descriptor and return its value.

    Numbers are doubles unless ``integer`` is true, so ``declare(node, 'dt', 1, ...)`` is a
    DOUBLE parameter, and an integer override such as ``-p speed:=17`` is accepted for it
    (rclpy alone rejects it with InvalidParameterTypeException).

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    name : str
        Parameter name.
    default : bool, int, float, str or list of one of those
        Default value; it fixes the parameter type.  A list must not be empty.
    description : str
        Human-readable description, shown by ``ros2 param describe``.
    read_only : bool, optional
        Refuse changes after start-up.
    range : tuple of (lo, hi), optional
        Inclusive bounds, checked by rclpy on declaration and on every change.
    integer : bool, optional
        Declare an INTEGER parameter (``default`` and ``range`` are cast to int).

    Returns
    -------
    object
        The value after command-line / YAML overrides.
    """
    is_number = isinstance(default, (int, float)) and not isinstance(default, bool)
    if integer:
        default = int(default)
    elif is_number:
        default = float(default)
        _coerce_integer_override(node, name)
    elif range is not None:
        raise ValueError(f'parameter {name}: a range needs a numeric default, got {default!r}')
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if range is not None:
        lo, hi = range
        if integer:
            descriptor.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        else:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return node.declare_parameter(name, default, descriptor).value


def _coerce_integer_override(node, name):
    """Turn an INTEGER override of a DOUBLE parameter into a DOUBLE one (``speed:=17``)."""
    overrides = getattr(node, '_parameter_overrides', {})
    override = overrides.get(name)
    if override is not None and override.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(override.value))


def declare_all(node, specs):
    """Declare every parameter of a table (:mod:`aeroservo_sim.runtime.parameters`) and
    return ``{name: value}``.

    Raises
    ------
    aeroservo_sim.inputs.errors.InputError
        For a value out of its declared range or of the wrong type (naming the node and the
        parameter), instead of rclpy's exception and traceback.
    """
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)
    values = {}
    for spec in specs:
        try:
            values[spec.name] = declare(node, spec.name, spec.default, spec.description,
                                        read_only=spec.read_only, range=spec.range,
                                        integer=spec.integer)
        except InvalidParameterValueException:
            lo, hi = spec.range if spec.range else (None, None)
            got = node._parameter_overrides.get(spec.name)
            got = got.value if got is not None else '?'
            raise InputError(f'must be within [{lo}, {hi}], got {got!r}', node.get_name(),
                             spec.name) from None
        except InvalidParameterTypeException as exc:
            kind = type(spec.default).__name__
            kind = 'integer' if spec.integer else ('number' if kind == 'float' else kind)
            raise InputError(f'must be a {kind} ({exc.args[-1] if exc.args else exc})',
                             node.get_name(), spec.name) from None
        if spec.choices is not None:
            spec.check(values[spec.name], node.get_name())
    return values


def apply_node_scheduling(node, cpus_text, priority):
    """Apply a node's ``cpus`` and ``realtime_priority`` parameters to its process.

    Returns
    -------
    cpus : set of int
    priority : int
        The SCHED_FIFO priority in effect (0 if refused: then a warning is logged).

    Raises
    ------
    aeroservo_sim.inputs.errors.InputError
        On a malformed CPU list, an unavailable CPU or a priority out of range (the node's
        name and the parameter are named).
    """
    name = node.get_name()
    if not 0 <= priority <= 99:
        raise InputError(f'must be 0 (normal) or 1..99 (SCHED_FIFO), got {priority}', name,
                         'realtime_priority')
    try:
        cpus = parse_cpus(cpus_text)
    except ValueError as exc:
        raise InputError(str(exc), name, 'cpus') from None
    try:
        problems = apply_scheduling(cpus, priority)
    except ValueError as exc:
        raise InputError(str(exc), name, 'cpus') from None
    for problem in problems:
        node.get_logger().warning(f'realtime_priority: {problem}')
    if cpus or (priority and not problems):
        node.get_logger().info(
            'scheduling: ' + ', '.join(filter(None, [
                f'CPUs {sorted(cpus)}' if cpus else '',
                f'SCHED_FIFO {priority}' if priority and not problems else ''])))
    return cpus, (0 if problems else priority)
