"""Field-by-field reading of a parsed input file, with errors that name the file and field.

One home for the checks every input file shares (a mapping with its allowed and required
keys, a finite number or expression, a whole number, a non-empty string); the model reader
(:mod:`.model`) and the study reader (:mod:`.study.spec`) add their own kinds of field.
"""
import math

from .errors import InputError
from .expressions import evaluate

__all__ = ['FieldReader']


class FieldReader:
    """Checks of one source's fields; each failure raises ``error(message, source, field)``.

    Parameters
    ----------
    source : str
        The file (or other source) the values came from.
    names : dict, optional
        Names an expression in a number field may use (see :mod:`.expressions`).
    """

    #: The :class:`~.errors.InputError` subclass raised.
    error = InputError

    def __init__(self, source, names=None):
        self.source = source
        self.names = {} if names is None else names

    def fail(self, field, message):
        raise self.error(message, self.source, field)

    def mapping(self, value, field, required=(), allowed=None):
        """``value`` itself, a mapping with every key of ``required`` and none outside
        ``allowed`` (if given).
        """
        if not isinstance(value, dict):
            self.fail(field, f'expected a mapping, got {type(value).__name__}')
        for key in required:
            if key not in value:
                self.fail(field, f'missing key {key!r}')
        if allowed is not None:
            unknown = sorted(set(map(str, value)) - set(allowed))
            if unknown:
                self.fail(field, f'unknown key(s) {unknown}; allowed: {sorted(allowed)}')
        return value

    def number(self, value, field, positive=False, nonnegative=False):
        """A finite float: a number or an expression in :attr:`names`."""
        try:
            x = evaluate(value, self.names)
        except (ValueError, ZeroDivisionError, OverflowError) as exc:
            self.fail(field, str(exc))
        if not math.isfinite(x):
            self.fail(field, f'must be finite, got {x}')
        if positive and not x > 0:
            self.fail(field, f'must be > 0, got {x}')
        if nonnegative and not x >= 0:
            self.fail(field, f'must be >= 0, got {x}')
        return x

    def integer(self, value, field):
        """A whole number (not a bool) that fits in 64 bits."""
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(field, f'expected a whole number, got {value!r}')
        if not -2 ** 63 <= value < 2 ** 63:
            self.fail(field, f'must fit in 64 bits, got {value}')
        return int(value)

    def text(self, value, field):
        """A non-empty string."""
        if not isinstance(value, str) or not value.strip():
            self.fail(field, f'expected a non-empty string, got {value!r}')
        return value
