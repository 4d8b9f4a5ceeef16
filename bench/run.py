"""Run every benchmark of issue "Performance": the core (bench/core.py) and the ROS node graph
(bench/ros_plant.py, with its same-run baselines from bench/ros_baselines.py).

Usage::

    python bench/run.py [--quick] [--json] [--skip-core] [--skip-ros]

Prints a table (with the targets), or with ``--json`` ONE JSON object on stdout (progress goes
to stderr). ``--quick`` (about 6 minutes): 5 s solve_ivp baseline, one sweep repeat, 2 rounds
of 4 s lockstep / ping-pong runs per configuration, 2 rounds of 15 s realtime runs per
configuration. The full run takes about 25 minutes (3 interleaved rounds of 60 s realtime
runs, 5 rounds of 6 s lockstep runs, the whole of ``bench/core.py``); its figures are
medians over the rounds, ratios medians of the per-round ratios. The lockstep and realtime
figures are measured in several configurations (``bench/ros_plant.py``: LOCKSTEP_CONFIGS,
REALTIME_CONFIGS), each against a baseline with the same QoS, CPU pinning and scheduling; the
headline keys (``lockstep_hz``, ``rt_*``) are those of the configuration named by
``lockstep_config`` / ``realtime_config``.
"""
import argparse
import json
import os
import platform
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
for _p in (ROOT, HERE):
    if _p not in sys.path:
        sys.path.insert(0, _p)

import core  # noqa: E402
import ros_plant  # noqa: E402

TARGETS = {
    'core_steps_per_s': ('>=', 2e6),
    'speedup_vs_baseline': ('>=', 100),
    'sweep_wall_s': ('<=', 2.0),
    'db_reload_s': ('<=', 0.05),
    'rt_jitter_p99_vs_bare': ('<=', 1.2),
    'rt_missed_fraction': ('<=', 0.005),
    'lockstep_vs_pingpong': ('>=', 0.8),
    'lockstep_hz': ('>=', 5000.0),
}


def run_core(quick, log):
    if not quick:
        log('core: bench/core.py run_all')
        return core.run_all(quick=False)
    res = {'machine': core.machine()}
    log('core: kernel vs solve_ivp (5 s)')
    res.update(core.core_vs_baseline(duration=5.0))
    log('core: sweep')
    res.update(core.sweep(backend='threads', repeat=1))
    log('core: database build / reload')
    res.update(core.db_times(repeat=1))
    return res


def run_all(quick=False, skip_core=False, skip_ros=False, log=print):
    t0 = time.perf_counter()
    out = {'quick': quick}
    if not skip_core:
        res = run_core(quick, log)
        out['machine_core'] = res.pop('machine')
        out.update(res)
    if not skip_ros:
        out.update(ros_plant.run_all(quick=quick, log=log))
    import importlib.metadata as md
    try:
        rclpy_version = md.version('rclpy')
    except md.PackageNotFoundError:
        rclpy_version = None
    out['machine'] = {'cpus': os.cpu_count(), 'python': platform.python_version(),
                      'rclpy': rclpy_version, 'platform': platform.platform(),
                      'loadavg_end': list(os.getloadavg())}
    out['wall_s'] = time.perf_counter() - t0
    return out


def table(res):
    lines = []
    for k, v in res.items():
        if isinstance(v, (list, dict)):
            continue
        mark = ''
        if k in TARGETS and isinstance(v, (int, float)):
            op, lim = TARGETS[k]
            ok = v >= lim if op == '>=' else v <= lim
            mark = f'   target {op} {lim:g}: {"met" if ok else "NOT met"}'
        lines.append(f'{k:36s} {v:>14.6g}{mark}' if isinstance(v, float)
                     else f'{k:36s} {v!s:>14}{mark}')
    for group in ('machine', 'machine_ros', 'machine_core'):
        for k, v in res.get(group, {}).items():
            lines.append(f'{group}.{k:24s} {v!s:>14}')
    for name, cfg in res.get('lockstep_configs', {}).items():
        lines.append(f'lockstep {name:20s}: ' + ', '.join(
            f'{k} {v:.3g}' if isinstance(v, float) else f'{k} {v}' for k, v in cfg.items()))
    for name, cfg in res.get('realtime_configs', {}).items():
        lines.append(f'realtime {name:20s}: ' + ', '.join(
            f'{k} {v:.4g}' if isinstance(v, float) else f'{k} {v}' for k, v in cfg.items()))
    for i, row in enumerate(res.get('realtime_rounds', []), 1):
        for who in ('bare', 'plant', 'sleep_loop'):
            if who not in row:
                continue
            r = row[who]
            lines.append(f'realtime round {i} {row["config"]} {who:10s}: rate {r["rate_hz"]:.1f} '
                         f'Hz, jitter p50 {r["jitter_us"]["p50"]:.1f} / p99 '
                         f'{r["jitter_us"]["p99"]:.1f} / max {r["jitter_us"]["max"]:.0f} us, '
                         f'missed {100 * r["missed_fraction"]:.2f} %'
                         + (f' (wake-ups {100 * r["missed_wakeup_fraction"]:.2f} %, caught up '
                            f'{100 * r["caught_up_fraction"]:.2f} %)'
                            if 'caught_up_fraction' in r else '')
                         + f', late (> 1.5 periods) '
                         f'{100 * r["late_fraction"]:.2f} %, load {r["loadavg"]:.2f}')
    return '\n'.join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--json', action='store_true', help='print one JSON object')
    ap.add_argument('--quick', action='store_true', help='short runs (about 5 minutes)')
    ap.add_argument('--skip-core', action='store_true')
    ap.add_argument('--skip-ros', action='store_true')
    args = ap.parse_args(argv)
    log = (lambda s: print(s, file=sys.stderr, flush=True)) if args.json else \
        (lambda s: print(s, flush=True))
    res = run_all(args.quick, args.skip_core, args.skip_ros, log)
    if args.json:
        print(json.dumps(res, default=float))
    else:
        print(table(res))
    return 0


if __name__ == '__main__':
    sys.exit(main())
