"""Fast DDS shared-memory segments left by dead processes, and their removal.

Every Fast DDS participant on this machine maps a segment in ``/dev/shm``:
``fastdds_<16 hex>`` (Fast DDS 3, Kilted) or ``fastrtps_<16 hex>`` (Fast DDS 2, Jazzy), 512 kB
by default and 16 MiB with the recorded graph's profile. Beside each is a lock file, the same
name with ``_el`` (or ``_sl``), which the owner holds with ``flock`` while it is alive. A
process that ends normally removes both. One killed with SIGKILL (a node the launcher or a test
had to kill, an out-of-memory kill) leaves both behind, and nothing removes them: a day of test
runs here left 11 GB of them in ``/dev/shm``, a ``tmpfs`` in memory.

:func:`sweep_zombie_segments` removes the segments whose lock nobody holds, as ``fastdds shm
clean`` does (the ``fastdds`` tool does not come with the PyPI wheels). A segment younger
than ``min_age`` is left alone: a participant being made has its segment a moment before it
locks it. The ports (``fastdds_port<N>``, under 1 MB each, reused by number) are shared
between live processes, most without a lock file to tell, and are left alone.

Run as ``python -m aeroservo_sim.runtime.shm`` to sweep ``/dev/shm`` and print what it did.
Nothing here imports rclpy.
"""
import fcntl
import os
import re
import sys
import time

__all__ = ['SHM_DIR', 'sweep_zombie_segments', 'main']

SHM_DIR = '/dev/shm'
_LOCK = re.compile(r'^(fastdds|fastrtps)_[0-9a-f]{16}_(el|sl)$')


def _held(path):
    """Whether some process holds the lock file ``path`` (flock), or it cannot be tested."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return False
    except OSError:
        return True                        # not ours to judge (another user's, say)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)                       # closing also releases the probe's own lock
    return False


def sweep_zombie_segments(directory=SHM_DIR, min_age=60.0, now=None):
    """Remove the Fast DDS segments of dead processes from ``directory``.

    Parameters
    ----------
    directory : str
        The shared-memory folder (``/dev/shm`` on Linux).
    min_age : float
        Leave segments modified less than this many seconds ago.
    now : float, optional
        The time to compare with (``time.time()``).

    Returns
    -------
    dict
        ``removed`` (segment names), ``freed_bytes``, ``in_use`` (segments whose owner is
        alive, or too young to tell).
    """
    now = time.time() if now is None else now
    removed, freed, in_use = [], 0, 0
    try:
        names = os.listdir(directory)
    except FileNotFoundError:
        names = []
    for lock in sorted(n for n in names if _LOCK.match(n)):
        segment = os.path.join(directory, lock[:-3])
        lock_path = os.path.join(directory, lock)
        try:
            info = os.stat(segment)
        except FileNotFoundError:
            info = None
        young = info is not None and now - info.st_mtime < min_age
        if young or _held(lock_path):
            in_use += 1
            continue
        for path in (segment, lock_path):
            try:
                os.remove(path)
            except FileNotFoundError:
                pass
            except OSError:
                break
        else:
            removed.append(lock[:-3])
            freed += info.st_size if info is not None else 0
    return {'removed': removed, 'freed_bytes': freed, 'in_use': in_use}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    directory = argv[0] if argv else SHM_DIR
    result = sweep_zombie_segments(directory)
    print(f'{directory}: removed {len(result["removed"])} Fast DDS segments of dead processes '
          f'({result["freed_bytes"] / 1e6:.1f} MB); {result["in_use"]} in use')
    return 0


if __name__ == '__main__':
    sys.exit(main())
