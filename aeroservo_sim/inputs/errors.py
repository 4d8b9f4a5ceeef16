"""Errors raised for bad input: each names the file and the field it is about."""

__all__ = ['InputError', 'ModelError', 'DatabaseError']


class InputError(ValueError):
    """Bad user input: a file, field or command-line value that cannot be used.

    Parameters
    ----------
    message : str
        What is wrong and what was expected.
    source : str, optional
        The file (or topic, or option) the value came from.
    field : str, optional
        The dotted path of the field inside that source, e.g. ``structure.K``.
    """

    def __init__(self, message, source=None, field=None):
        self.message = message
        self.source = source
        self.field = field
        where = ''
        if source and field:
            where = f'{source}: {field}: '
        elif source or field:
            where = f'{source or field}: '
        # one line, whatever a file's keys or values hold (a message is printed as one line)
        super().__init__((where + str(message)).replace('\r', '\\r').replace('\n', '\\n'))


class ModelError(InputError):
    """A model file is malformed."""


class DatabaseError(InputError):
    """A run-time database file is unusable (corrupt, other model, other version)."""
