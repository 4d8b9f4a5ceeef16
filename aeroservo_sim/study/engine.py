"""Running a study on Dask distributed: locally on all cores, or on a cluster.

One execution path for both: a :class:`distributed.Client`, on a
:class:`distributed.LocalCluster` of worker processes with one thread each (the default,
one per core) or on an existing scheduler (``scheduler='tcp://HOST:PORT'`` or
``scheduler_file=...``, as written by ``dask scheduler --scheduler-file``). The engine sends
batches of neighbouring cases as tasks (:func:`~.runner.run_cases`), keeps a bounded number
in flight, and stores the rows as they come back (:class:`~.results.ResultStore`: part files
written atomically, at least every ``flush_seconds``). A worker that dies takes only its
running tasks with it; the scheduler runs them again elsewhere. On a stop request
(:meth:`StudyEngine.request_stop`, which the command line calls on SIGINT and SIGTERM) or a
``KeyboardInterrupt``, the rows received so far are stored, the tasks are cancelled and the
table is written; a later run computes only the cases not yet stored.

Results do not depend on where a case ran, nor on the batching: each case is simulated on
its own by the same compiled kernel from the same inputs.

Workers of a LocalCluster are spawned with glibc's malloc thresholds raised
(``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_``; Dask's default trim threshold makes a
case cost a worker 1.5x its CPU time elsewhere, see :func:`_worker_malloc_environ`). Workers
started by hand (``dask worker``) get the same speed with those two variables in their
environment, e.g. ``MALLOC_MMAP_THRESHOLD_=67108864 MALLOC_TRIM_THRESHOLD_=268435456``.
They also run without Dask's statistical profiler and with slower housekeeping timers
(:data:`WORKER_CONFIG`: a tenth of a worker's CPU time went to its event loop otherwise).
"""
import json
import math
import os
import threading
import time
from dataclasses import dataclass, field

from ..inputs import limits

__all__ = ['StudyEngine', 'StudyReport', 'make_client', 'probe_scheduler',
           'scheduler_address_of']


@dataclass
class StudyReport:
    """What a run of a study did."""

    name: str
    out: str
    table: str
    total: int
    reused: int = 0
    computed: int = 0
    failed: int = 0
    missing: int = 0
    ignored: int = 0
    set_aside: list = field(default_factory=list)
    interrupted: bool = False
    wall_s: float = 0.0
    compute_s: float = 0.0
    workers: int = 0
    task_errors: list = field(default_factory=list)

    @property
    def rate(self):
        """Cases computed per second of this run (after the cluster was up)."""
        return self.computed / self.compute_s if self.compute_s > 0 else 0.0

    @property
    def complete(self):
        return self.reused + self.computed == self.total

    def as_dict(self):
        return {'name': self.name, 'out': self.out, 'table': self.table, 'cases': self.total,
                'reused': self.reused, 'computed': self.computed, 'failed': self.failed,
                'missing': self.missing, 'ignored_rows': self.ignored,
                'set_aside': self.set_aside, 'interrupted': self.interrupted,
                'complete': self.complete, 'wall_s': self.wall_s,
                'compute_s': self.compute_s, 'cases_per_s': self.rate,
                'workers': self.workers, 'task_errors': self.task_errors}


def _package_root():
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def scheduler_address_of(scheduler_file):
    """The ``address`` of a scheduler file (``dask scheduler --scheduler-file``): a small JSON
    object, read with a bound.

    Raises
    ------
    InputError
        Naming the file: unreadable, too large, not JSON, or without an address.
    """
    from ..inputs import limits, safeyaml
    from ..inputs.errors import InputError
    text = safeyaml.read_text(scheduler_file, limits.PARAMETER_FILE_BYTES, InputError,
                              'scheduler file')
    try:
        address = json.loads(text).get('address')
    except (ValueError, AttributeError):
        address = None
    if not isinstance(address, str) or not address:
        raise InputError('not a Dask scheduler file (a JSON object with an address)',
                         scheduler_file)
    return address


def probe_scheduler(address, timeout):
    """Connect to the Dask scheduler at ``address`` and complete its handshake within
    ``timeout`` seconds of wall time, then close the connection.

    ``distributed.Client`` bounds the TCP connection by its ``timeout`` but waits for the
    handshake without one, so a server that accepts and never answers (a wrong port, a
    stopped process, a firewall that accepts) would hang a study forever; this bounds both.

    Raises
    ------
    TimeoutError
        No handshake within ``timeout``.
    OSError
        The connection was refused or reset until ``timeout``.
    """
    import asyncio
    from distributed.comm import connect

    async def probe():
        comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout)
        await comm.close()
    try:
        asyncio.run(probe())
    except asyncio.TimeoutError:
        raise TimeoutError(f'no answer within {timeout:g} s') from None


def make_client(scheduler=None, scheduler_file=None, workers=None,
                timeout=limits.SCHEDULER_TIMEOUT):
    """A Dask client: on ``scheduler`` (an address), on ``scheduler_file``, or on a new
    LocalCluster of ``workers`` processes (default: all cores) with one thread each.

    An existing scheduler is first probed (:func:`probe_scheduler`): connection and
    handshake within ``timeout`` seconds [s], then the client's own connection within
    ``timeout`` again, so an unreachable or silent scheduler ends the call within about
    twice ``timeout``.

    Returns
    -------
    client, cluster
        ``cluster`` is None for an existing scheduler (it is not ours to close).
    """
    import logging
    import dask
    from distributed import Client, LocalCluster
    if scheduler and scheduler_file:
        raise ValueError('give a scheduler address or a scheduler file, not both')
    if scheduler or scheduler_file:
        probe_scheduler(scheduler or scheduler_address_of(scheduler_file), timeout)
    if scheduler:
        return Client(scheduler, timeout=timeout), None
    if scheduler_file:
        return Client(scheduler_file=scheduler_file, timeout=timeout), None
    n = workers or os.cpu_count() or 1
    # (the scheduler's HTTP server on a free local port: 8787 may be another user's)
    path = os.environ.get('PYTHONPATH', '')
    root = _package_root()
    env = {'PYTHONPATH': root + (os.pathsep + path if path else ''),
           'NUMBA_NUM_THREADS': '1', 'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1'}
    # (the workers' logs are silenced but for the critical: a case that fails comes back
    # through its future, and a worker shut down with the cluster after Ctrl-C logs the
    # broken heartbeat as an error with a traceback of no use to the user)
    with dask.config.set({'distributed.nanny.pre-spawn-environ': _worker_malloc_environ(),
                          **WORKER_CONFIG}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address='127.0.0.1:0', silence_logs=logging.CRITICAL,
                               env=env)
    return Client(cluster, timeout=timeout), cluster


#: Dask settings of the LocalCluster's processes (workers and nannies; the scheduler too): the
#: statistical profiler off (it samples the running task's stack every 10 ms on the worker's
#: event loop), the memory monitor every second instead of every 100 ms, the system monitor
#: (the dashboard's CPU and network plots) every 2 s and the event loop's tick every second.
#: Measured on the freeplay study, the worker's main thread used 0.29-0.42 s of CPU beside the
#: task thread's 2.8-3.3 s with Dask's defaults, 0.12-0.19 s with these (session 10). Workers
#: started by hand get the same with ``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False``
#: ``DASK_DISTRIBUTED__WORKER__MEMORY__MONITOR_INTERVAL=1s`` in their environment.
WORKER_CONFIG = {'distributed.worker.profile.enabled': False,
                 'distributed.worker.memory.monitor-interval': '1s',
                 'distributed.admin.system-monitor.interval': '2s',
                 'distributed.admin.tick.interval': '1s'}

#: glibc's malloc thresholds in the LocalCluster's workers [bytes]: temporaries up to
#: ``MMAP_THRESHOLD`` come from the heap, and up to ``TRIM_THRESHOLD`` of free memory stays
#: there (see :func:`_worker_malloc_environ`).
MALLOC_MMAP_THRESHOLD = 64 << 20
MALLOC_TRIM_THRESHOLD = 256 << 20


def _worker_malloc_environ():
    """Dask's variables set before a worker is spawned, with glibc's malloc thresholds
    raised (:data:`MALLOC_MMAP_THRESHOLD`, :data:`MALLOC_TRIM_THRESHOLD`).

    Dask sets ``MALLOC_TRIM_THRESHOLD_=65536`` by default, to hand freed memory back to the
    system at once. Setting it also fixes glibc's mmap threshold at 128 KiB, so every array of
    a case (a state history of 1.8 MB, the FFT buffers of the summary) is a fresh mapping
    whose pages fault in one by one: measured, a freeplay case costs a worker 1.5x the CPU
    time it costs a plain process (11 against 7.5 ms; the outputs and the summary 1.7x). A
    worker of a study holds a bounded working set (one case's state history at a time), so
    keeping freed memory costs little.
    """
    import dask
    out = dict(dask.config.get('distributed.nanny.pre-spawn-environ', default={}) or {})
    out.update({'MALLOC_MMAP_THRESHOLD_': MALLOC_MMAP_THRESHOLD,
                'MALLOC_TRIM_THRESHOLD_': MALLOC_TRIM_THRESHOLD})
    return out


class StudyEngine:
    """Runs one study into one results folder (see the module docstring).

    Parameters
    ----------
    spec : StudySpec
    out : str
        The results folder.
    scheduler, scheduler_file : str, optional
        An existing Dask scheduler; default: a LocalCluster.
    workers : int, optional
        Processes of the LocalCluster (default: all cores).
    batch : int, optional
        Cases per task (default: about eight tasks per worker thread, at most 64 cases and
        1e6 steps, and shorter ones at the end, so that the last ones end together: see
        :meth:`_batch_size`).
    flush_seconds : float
        Rows received are stored at least this often.
    progress : callable, optional
        ``progress(stored, total, computed, elapsed_s)`` after each task.
    csv : str, optional
        Also write the table as CSV to this path.
    connect_timeout : float
        Wall time [s] to reach an existing scheduler (connection and handshake, see
        :func:`make_client`); default :data:`~aeroservo_sim.inputs.limits.SCHEDULER_TIMEOUT`.
    """

    def __init__(self, spec, out, scheduler=None, scheduler_file=None, workers=None,
                 batch=None, flush_seconds=5.0, progress=None, csv=None,
                 connect_timeout=limits.SCHEDULER_TIMEOUT):
        from .results import ResultStore
        self.spec = spec
        self.out = str(out)
        self.scheduler, self.scheduler_file = scheduler, scheduler_file
        self.workers = workers
        self.batch = batch
        self.flush_seconds = float(flush_seconds)
        self.progress = progress
        self.csv = csv
        self.connect_timeout = float(connect_timeout)
        self.store = ResultStore(self.out, spec)
        self._stop = threading.Event()

    def _context(self):
        from .runner import StudyContext
        s = self.spec
        return StudyContext(model=s.model, duration=s.duration, dt=s.dt,
                            switching=s.switching, settle_time=s.settle_time,
                            outputs=list(s.outputs), seed=s.seed,
                            controllers=dict(s.controllers))

    def plan(self, done):
        """Ids of all the study's cases, and the indices of those not in ``done``."""
        from .cases import case_at, grid_axes
        axes, fp = grid_axes(self.spec), self.spec.fingerprint
        all_ids, todo = set(), []
        for i in range(self.spec.n_cases):
            cid = case_at(self.spec, i, axes, fp)['case_id']
            all_ids.add(cid)
            if cid not in done:
                todo.append(i)
        return all_ids, todo

    def _cases(self, indices):
        from .cases import case_at, grid_axes
        axes, fp = grid_axes(self.spec), self.spec.fingerprint
        for i in indices:
            yield case_at(self.spec, i, axes, fp)

    def _batch_size(self, pending, threads, left=None):
        """Cases in the next task: ``batch`` if given; else about an eighth of a worker
        thread's share of the ``pending`` cases of the run, at most 64 cases and 1e6 steps,
        and near the end (``left`` cases not yet sent) a thread's share of those over two,
        down to a quarter of that size: the last tasks are short and end together (with one
        size throughout, a worker could idle for as long as the other's last task of 64 cases,
        0.3 s of a 3 s study).
        """
        if self.batch:
            return int(self.batch)
        steps = max(1, int(round(self.spec.duration / self.spec.dt)))
        cap = max(1, min(64, int(1e6 // steps)))
        threads = max(threads, 1)
        size = max(1, min(cap, math.ceil(pending / (8 * threads))))
        if left is None:
            return size
        return max(math.ceil(size / 4), min(size, math.ceil(left / (2 * threads))))

    def run(self):
        """Compute the missing cases and write the table; returns a :class:`StudyReport`."""
        t_start = time.perf_counter()
        spec = self.spec
        done = self.store.done_ids()
        all_ids, todo = self.plan(done)
        report = StudyReport(spec.name, self.out, os.path.join(self.out, 'results.parquet'),
                             spec.n_cases, reused=spec.n_cases - len(todo),
                             set_aside=list(self.store.set_aside))
        if todo:
            try:
                self._compute(todo, report)
            finally:
                self._finish(all_ids, report, t_start)
        else:
            self._finish(all_ids, report, t_start)
        return report

    def _finish(self, all_ids, report, t_start):
        table = self.store.table(all_ids)
        report.ignored = self.store.ignored
        report.set_aside = list(self.store.set_aside)
        failed = sum(1 for s in table.column('status').to_pylist() if s == 'error')
        report.failed = failed
        report.missing = report.total - table.num_rows
        report.wall_s = time.perf_counter() - t_start
        extra = {'aeroservo_study.reference_speed': json.dumps(self.spec.reference_speed),
                 'aeroservo_study.reference_kind': self.spec.reference_kind,
                 'aeroservo_study.seed': str(self.spec.seed),
                 'aeroservo_study.versions': json.dumps(_client_versions())}
        self.store.write_table(table, complete=report.missing == 0, csv_path=self.csv,
                               extra=extra)

    def request_stop(self):
        """Stop at the next moment that is safe (from a signal handler): the rows received
        are stored, the tasks cancelled, the table written; :meth:`run` returns with
        ``interrupted`` set.
        """
        self._stop.set()

    def _compute(self, todo, report):
        from distributed import wait
        from .runner import run_cases
        try:
            client, cluster = make_client(self.scheduler, self.scheduler_file, self.workers,
                                          self.connect_timeout)
        except (OSError, TimeoutError) as exc:
            from ..inputs.errors import InputError
            where = self.scheduler or self.scheduler_file
            if where is None:
                raise
            raise InputError(f'cannot reach the Dask scheduler within {self.connect_timeout:g} '
                             f's ({type(exc).__name__}: {exc})', where) from None
        ctx = self._context()
        buffer = []
        futures = {}
        try:
            threads = sum(client.nthreads().values()) or 1
            report.workers = len(client.nthreads())
            cases = self._cases(todo)
            sent = [0]
            stored = report.reused
            t0 = time.perf_counter()
            last_flush = t0

            def submit():
                size = self._batch_size(len(todo), threads, len(todo) - sent[0])
                part = []
                for c in cases:
                    part.append(c)
                    if len(part) == size:
                        break
                if not part:
                    return False
                sent[0] += len(part)
                key = f'aeroservo-study-{self.spec.fingerprint}-{part[0]["case_id"]}'
                fut = client.submit(run_cases, ctx, part, key=key, pure=False)
                futures[fut.key] = fut
                return True

            for _ in range(2 * threads + 2):
                if not submit():
                    break
            while futures and not self._stop.is_set():
                # short waits, so that a stop request is seen within a fraction of a second
                try:
                    done, _ = wait(list(futures.values()), timeout=0.2,
                                   return_when='FIRST_COMPLETED')
                except TimeoutError:             # none finished yet
                    done = ()
                for fut in done:
                    futures.pop(fut.key, None)
                    try:
                        rows = fut.result()
                    except Exception as exc:     # KilledWorker (a task that killed 3 workers)
                        report.task_errors.append(f'{type(exc).__name__}: {exc}'[:300])
                        rows = []
                    fut.release()
                    buffer.extend(rows)
                    report.computed += len(rows)
                    stored += len(rows)
                now = time.perf_counter()
                report.compute_s = now - t0
                if buffer and now - last_flush >= self.flush_seconds:
                    self.store.write_part(buffer)
                    buffer = []
                    last_flush = now
                if not done:
                    continue
                if self.progress:
                    self.progress(stored, report.total, report.computed, now - t0)
                # keep about two tasks per worker thread in flight (workers may come and go)
                nthreads = client.nthreads()
                report.workers = max(report.workers, len(nthreads))
                want = 2 * sum(nthreads.values()) + 2
                while len(futures) < want and submit():
                    pass
            report.interrupted = self._stop.is_set()
        except KeyboardInterrupt:                # the engine used from Python: Ctrl-C
            report.interrupted = True
        finally:
            self.store.write_part(buffer)
            if report.interrupted:
                _silence_dask_logs()
            if futures:
                try:
                    client.cancel(list(futures.values()))
                except Exception:  # pragma: no cover - a scheduler already gone
                    pass
            try:
                client.close()
                if cluster is not None:
                    cluster.close()
            except Exception:  # pragma: no cover - shutting down after an interrupt
                pass


def _silence_dask_logs():
    """Silence distributed's and tornado's loggers entirely, for the shutdown of an
    interrupted study's cluster (and what is left of the process: their threads may still log
    once the cluster is closed).

    Cancelling running tasks and closing the client makes them log the connections that break
    on the way: tracebacks of no use here (the user is told what was kept). Some of it is
    logged as *critical* (the in-process scheduler's "Closed comm ... while trying to write",
    with a traceback, when it reports to the client that has just closed: seen on a loaded
    machine), so the level is above critical, on every logger of theirs that exists (one with
    a level of its own does not follow its parent's).
    """
    import logging
    names = [n for n in list(logging.root.manager.loggerDict)
             if n.split('.')[0] in ('distributed', 'tornado')]
    for name in {'distributed', 'tornado', *names}:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _client_versions():
    import platform
    import numpy as np
    from .. import __version__
    out = {'aeroservo_sim': __version__, 'numpy': np.__version__,
           'python': platform.python_version()}
    for name in ('dask', 'distributed', 'pyarrow', 'numba', 'scipy'):
        try:
            out[name] = __import__(name).__version__
        except ImportError:  # pragma: no cover - optional packages
            out[name] = None
    return out
