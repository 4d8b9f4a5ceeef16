"""Benchmark of a graph's start (issue 24 item 3): where the seconds between ``aeroservo-sim
run`` and the plant's first step go, and the time to the first step.

Each run is ``aeroservo-sim run --mode lockstep --duration 1`` (or ``--mode realtime
--duration 2``) as a user types it, in a new process, with ``$AEROSERVO_START_TRACE`` set:
the CLI, the launcher and every node append time stamps of their start-up to one file
(:mod:`aeroservo_sim.runtime.startup`, the machine's monotonic clock), from which the
breakdown is read:

``cli_start``        the ``aeroservo-sim`` process to its ``main()`` (interpreter, CLI imports)
``cli_parse``        the verbs' parsers (their imports)
``launcher_setup``   ``run_graph``: checks, the run's ROS domain
``watcher``          the run's own status node (rclpy imports, init, discovery set-up)
``spawn``            starting the node processes (``Popen``)
per node             ``interpreter`` (spawn to the package's first line), ``imports``,
                     ``rclpy_init``, ``node`` (its constructor: parameters, the plant's model,
                     database and compiled step, publishers, subscriptions)
plant                ``model``, ``database``, ``simulator`` (numba: cache load or compile)
``plant_seen``       the plant made to the launcher seeing it up (before: its first status,
                     published every 0.5 s; after: its latched ``plant_info`` or its first
                     status, whichever first; realtime: its first status)
``resume``           the launcher's pause(false) call, sent to answered
``first_step``       the plant resumed to its first step
``run``              first step to the plant's end status (the steps: ~0.15 s in lockstep)
``end``              the end status to the process's exit (teardown)

``time_to_first_step`` is the launch of ``aeroservo-sim run`` to the first step,
``end_to_end`` to the process's exit. Node start-ups run in parallel, so the breakdown's
per-node parts overlap; the critical path is the plant's.

``--pyc``: Python may cache bytecode (``PYTHONDONTWRITEBYTECODE`` unset; the bytecode in
``PYC_DIR``, outside the trees), as in a user's shell; a shell that sets it (as the sessions'
here) compiles every module of the package in every process, ~0.1 s per node.
``--warmup N`` runs per tree and mode first, not counted (the caches filled).
``--cold``: the runs also without caches: a fresh ``HOME`` (no run-time database in
``~/.cache/aeroservo_sim``) and a fresh ``NUMBA_CACHE_DIR`` (the kernels compiled again).
``--before DIR``: the same runs on the package in DIR (e.g. ``git archive HEAD`` unpacked,
with the trace's marks only), alternating with this tree round by round: the baseline of the
same run. ``--imports``: each node module's import time alone (``python -X importtime``,
sequential, on an idle graph).

``python bench/start.py [--rounds 5] [--before DIR] [--cold] [--imports] [--json FILE]``
"""
import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from aeroservo_sim.runtime import startup  # noqa: E402

RUNS = {'lockstep': ['--mode', 'lockstep', '--duration', '1'],
        'realtime': ['--mode', 'realtime', '--duration', '2']}
NODE_NAMES = {'PlantNode': 'plant_node', 'ControllerNode': 'controller_node',
              'DisturbanceNode': 'disturbance_node', 'RecorderNode': 'recorder_node'}
MAIN = 'import sys; from aeroservo_sim.cli import main; sys.exit(main())'


#: ``--pyc``: where the runs' bytecode goes (``PYTHONPYCACHEPREFIX``, outside the trees).
PYC_DIR = os.path.join(tempfile.gettempdir(), f'aeroservo_bench_start_pyc_{os.getuid()}')
PYC = False


def _env(source, cold_dir=None):
    env = dict(os.environ)
    env.pop('AEROSERVO_START_TRACE', None)
    env['PYTHONPATH'] = os.path.abspath(source)
    if PYC:            # bytecode cached as in a user's shell (this one may forbid it)
        env.pop('PYTHONDONTWRITEBYTECODE', None)
        env['PYTHONPYCACHEPREFIX'] = PYC_DIR
    if cold_dir:
        env['HOME'] = cold_dir
        env['NUMBA_CACHE_DIR'] = os.path.join(cold_dir, 'numba')
    return env


def one_run(source, mode, cold=False, timeout=120.0):
    """One ``aeroservo-sim run`` of ``source``'s package: its marks and the breakdown."""
    work = tempfile.mkdtemp(prefix='aeroservo_start_')
    trace = os.path.join(work, 'trace.txt')
    cold_dir = os.path.join(work, 'home') if cold else None
    if cold_dir:
        os.makedirs(cold_dir)
    env = _env(source, cold_dir)
    env[startup.ENV] = trace
    load = os.getloadavg()[0]
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, '-c', MAIN, 'run', *RUNS[mode], '--json'], env=env,
                       cwd=work, capture_output=True, text=True, timeout=timeout)
    t_exit = time.monotonic()
    marks = startup.read(trace)
    try:
        outcome = json.loads(p.stdout)
    except ValueError:
        outcome = {'reason': f'no JSON (status {p.returncode}): {p.stderr.strip()[-300:]}'}
    shutil.rmtree(work, ignore_errors=True)
    res = breakdown(marks, t0, t_exit)
    res.update(mode=mode, cold=cold, loadavg=load, reason=outcome.get('reason'),
               steps=(outcome.get('status') or {}).get('steps'), exit_code=p.returncode)
    return res


def breakdown(marks, t0, t_exit):
    """The phases of one run from its marks (seconds; None where a mark is missing)."""
    names = {}                                    # pid -> node name
    for _, pid, who, what in marks:
        if who == 'launcher' and what.startswith('spawned '):
            _, name, child = what.split(' ')
            names[int(child)] = name
    at = {}
    for t, pid, who, what in marks:
        if who == 'node':                         # the package's first line: by pid
            key = (names.get(pid, 'cli'), what)
        else:
            key = (NODE_NAMES.get(who, who), what)
        at.setdefault(key, t)                     # the first of each

    def t(who, what):
        return at.get((who, what))

    def span(a, b):
        return None if a is None or b is None else b - a

    spawned = {name: tt for (who, what), tt in at.items() if who == 'launcher'
               and what.startswith('spawned ') for name in [what.split(' ')[1]]}
    reserved, made = t('launcher', 'domain reserved'), t('launcher', 'watcher made')
    first_spawn, last_spawn = min(spawned.values(), default=None), max(spawned.values(),
                                                                       default=None)
    # (before the change the watcher was made before the nodes were spawned, after it after)
    watcher_first = made is not None and first_spawn is not None and made < first_spawn
    res = {
        'cli_start': span(t0, t('cli', 'main')),
        'cli_parse': span(t('cli', 'main'), t('cli', 'parsed')),
        'launcher_setup': span(t('cli', 'parsed'), reserved),
        'watcher': span(reserved if watcher_first else last_spawn, made),
        'spawn': span(made if watcher_first else reserved, last_spawn),
        'plant_seen': span(t('plant_node', 'node made'), t('launcher', 'first status')),
        'wait_to_resume': span(t('launcher', 'first status'), t('launcher', 'resume')),
        'resume': span(t('launcher', 'resume'), t('launcher', 'resumed')),
        'first_step': span(t('plant', 'resumed'), t('plant', 'first step')),
        'run': span(t('plant', 'first step'), t('launcher', 'end status finished')),
        'end': span(t('launcher', 'end status finished'), t_exit),
        'end_plant_exit': span(t('launcher', 'end status finished'),
                               t('launcher', 'plant exited')),
        'end_stop_nodes': span(t('launcher', 'plant exited'), t('launcher', 'nodes stopped')),
        'end_watcher': span(t('launcher', 'nodes stopped'), t('launcher', 'watcher closed')),
        'end_outcome': span(t('launcher', 'watcher closed'), t('launcher', 'outcome')),
        'time_to_first_step': span(t0, t('plant', 'first step')),
        'end_to_end': t_exit - t0,
    }
    for name, ts in spawned.items():
        node = {'interpreter': span(ts, t(name, 'interpreter up')),
                'imports': span(t(name, 'interpreter up'), t(name, 'imported')),
                'rclpy_init': span(t(name, 'imported'), t(name, 'rclpy initialized')),
                'node': span(t(name, 'rclpy initialized'), t(name, 'node made')),
                'ready': span(t0, t(name, 'node made'))}
        if name == 'plant_node':
            node.update(model=span(t('plant', 'core start'), t('plant', 'database ready')),
                        simulator=span(t('plant', 'database ready'),
                                       t('plant', 'simulator ready')))
        # its end: the spin's end to its close and executor shutdown, the DDS teardown, exit
        node.update(end_close=span(t(name, 'spin ended'), t(name, 'teardown')),
                    end_destroy=span(t(name, 'teardown'), t(name, 'torn down')),
                    end_exit=span(t(name, 'exiting'), t('launcher', 'plant exited')
                                  if name == 'plant_node' else None))
        res[name] = node
    return res


def _median(rows, *path):
    vals = []
    for r in rows:
        for p in path:
            r = (r or {}).get(p)
        if isinstance(r, (int, float)):
            vals.append(r)
    return statistics.median(vals) if vals else None


def summary(rows):
    """Medians of every phase over ``rows``."""
    out = {}
    keys = [k for k, v in rows[0].items() if isinstance(v, (int, float))
            and not isinstance(v, bool) and k not in ('exit_code', 'steps')]
    for k in keys:
        out[k] = _median(rows, k)
    for node in NODE_NAMES.values():
        if any(node in r for r in rows):
            out[node] = {k: _median(rows, node, k) for k in
                         next(r[node] for r in rows if node in r)}
    out['runs'] = len(rows)
    out['failed'] = sum(r['reason'] != 'finished' for r in rows)
    return out


def imports(source, modules=('aeroservo_sim.nodes.plant_node',
                             'aeroservo_sim.nodes.controller_node',
                             'aeroservo_sim.nodes.disturbance_node',
                             'aeroservo_sim.cli'),
            heavy=('numpy', 'scipy', 'numba', 'matplotlib', 'rclpy', 'yaml', 'dask',
                   'pandas', 'pyarrow', 'rosbag2_py', 'mcap')):
    """Each module's import time alone (``-X importtime``, the median of 3), and the heavy
    packages it pulls in (cumulative microseconds of each top-level import).
    """
    out = {}
    for mod in modules:
        totals, seen = [], {}
        for _ in range(3):
            p = subprocess.run([sys.executable, '-X', 'importtime', '-c', f'import {mod}'],
                               env=_env(source), capture_output=True, text=True)
            total, pulled = 0, {}
            for line in p.stderr.splitlines():
                if not line.startswith('import time:') or '|' not in line:
                    continue
                try:
                    _, cum, name = line.split('|')
                    cum = int(cum)
                except ValueError:
                    continue
                if name.strip() == mod:
                    total = cum
                top = name.strip().split('.')[0]
                if name.strip() == top and top in heavy:
                    pulled[top] = max(pulled.get(top, 0), cum)
            totals.append(total)
            for k, v in pulled.items():
                seen.setdefault(k, []).append(v)
        out[mod] = {'total_s': statistics.median(totals) / 1e6,
                    'pulls': {k: statistics.median(v) / 1e6 for k, v in sorted(seen.items())}}
    return out


def fmt(v):
    return '     -' if v is None else f'{v:6.3f}'


def table(result):
    lines = []
    for label, s in result['summaries'].items():
        lines.append(f'== {label}: {s["runs"]} runs ({s["failed"]} failed), median load '
                     f'{s["loadavg"]:.2f}')
        lines.append(f'   time to first step {fmt(s["time_to_first_step"])} s, end to end '
                     f'{fmt(s["end_to_end"])} s')
        for k in ('cli_start', 'cli_parse', 'launcher_setup', 'watcher', 'spawn',
                  'plant_seen', 'wait_to_resume', 'resume', 'first_step', 'run', 'end',
                  'end_plant_exit', 'end_stop_nodes', 'end_watcher', 'end_outcome'):
            lines.append(f'   {k:20s} {fmt(s.get(k))}')
        for node in NODE_NAMES.values():
            if node in s:
                lines.append(f'   {node:20s} ' + ', '.join(f'{k} {fmt(v).strip()}'
                                                        for k, v in s[node].items()))
    for mod, r in result.get('imports', {}).items():
        lines.append(f'import {mod}: {r["total_s"]:.3f} s; ' + ', '.join(
            f'{k} {v:.3f}' for k, v in r['pulls'].items()))
    return '\n'.join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--rounds', type=int, default=5)
    ap.add_argument('--modes', default='lockstep,realtime')
    ap.add_argument('--before', metavar='DIR', help='the package tree before the change')
    ap.add_argument('--cold', action='store_true', help='also without caches')
    ap.add_argument('--imports', action='store_true', help='also each node import alone')
    ap.add_argument('--pyc', action='store_true', help='let Python cache bytecode')
    ap.add_argument('--warmup', type=int, default=1, help='uncounted runs first')
    ap.add_argument('--json', metavar='FILE', help='write every run and the medians here')
    args = ap.parse_args(argv)
    global PYC
    PYC = args.pyc
    trees = ([('before', args.before)] if args.before else []) + [('after', ROOT)]
    modes = [m for m in args.modes.split(',') if m]
    rows = {}
    for _ in range(args.warmup):
        for tree, source in trees:
            for mode in modes:
                one_run(source, mode)
    load0 = os.getloadavg()
    for i in range(args.rounds):         # interleaved: the machine's load wanders
        for tree, source in trees:
            for mode in modes:
                for cold in ((False, True) if args.cold else (False,)):
                    r = one_run(source, mode, cold)
                    label = f'{tree} {mode}{" cold" if cold else ""}'
                    rows.setdefault(label, []).append(r)
                    print(f'round {i + 1} {label}: first step {fmt(r["time_to_first_step"])}'
                          f' s, end to end {r["end_to_end"]:.3f} s, load {r["loadavg"]:.2f}, '
                          f'{r["reason"]}', file=sys.stderr, flush=True)
    result = {'rounds': args.rounds, 'pyc': args.pyc, 'loadavg_start': load0,
              'loadavg_end': os.getloadavg(),
              'cpus': os.cpu_count(), 'python': sys.version.split()[0],
              'summaries': {k: summary(v) for k, v in rows.items()}, 'runs': rows}
    if args.imports:
        result['imports'] = {tree: imports(source) for tree, source in trees}
        result['imports'] = {f'{tree} {mod}': r for tree, d in result['imports'].items()
                             for mod, r in d.items()}
    print(table(result))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
