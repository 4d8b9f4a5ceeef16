"""Time stamps of a graph's start, for ``bench/start.py``: where the seconds between
``aeroservo-sim run`` and the first step go.

Off unless ``$AEROSERVO_START_TRACE`` names a file: then :func:`mark` appends one line
``<CLOCK_MONOTONIC s> <pid> <who> <what>`` to it (one ``write`` of an ``O_APPEND`` file, so
the processes of a run can share it). The monotonic clock is the machine's, the same in every
process. Nothing here runs per step: the plant's first step is marked by a wrapper that
removes itself (:func:`mark_first_call`).
"""
import os
import time

__all__ = ['ENV', 'enabled', 'mark', 'mark_first_call', 'read']

#: The environment variable naming the trace file.
ENV = 'AEROSERVO_START_TRACE'


def enabled():
    return bool(os.environ.get(ENV))


def mark(who, what):
    """Append ``who what`` with the time now to the trace file (nothing when tracing is off)."""
    path = os.environ.get(ENV)
    if not path:
        return
    line = f'{time.monotonic():.6f} {os.getpid()} {who} {what}\n'.encode()
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)
        finally:
            os.close(fd)
    except OSError:
        pass                  # a trace is never worth a failed run


def mark_first_call(obj, name, who, what):
    """Mark ``who what`` when the method ``obj.name`` is first called (tracing only): an
    instance attribute wraps it once and deletes itself, so later calls are the method's own.
    """
    if not enabled():
        return
    method = getattr(obj, name)
    done = []

    def first(*args, **kwargs):
        result = method(*args, **kwargs)
        if not done:              # (a caller that kept the wrapper marks only once too)
            done.append(True)
            mark(who, what)
            obj.__dict__.pop(name, None)
        return result
    setattr(obj, name, first)


def read(path):
    """The marks of a trace file: a list of ``(t, pid, who, what)``, in time order."""
    rows = []
    try:
        with open(path) as f:
            for line in f:
                parts = line.rstrip('\n').split(' ', 3)
                if len(parts) == 4:
                    rows.append((float(parts[0]), int(parts[1]), parts[2], parts[3]))
    except OSError:
        return []
    return sorted(rows)
