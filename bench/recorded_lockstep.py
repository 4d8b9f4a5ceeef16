"""What a lossless lockstep recording costs: steps/s of ``aeroservo-sim run --mode lockstep``
without a recorder (the baseline), with ``--record`` (the plant waits for the recorder's
acknowledgements every ``reader_ack_window`` steps: ``runtime.lockstep.ReaderWait``), and with
``--record`` but no waits (``wait_for_readers: ['']``: the keep-last history alone, as before
issue 24), interleaved in rounds so that all three see the same machine load.

The rate is the plant's, from its status (about every 0.5 s): steps per wall second between
the first status after the start and the last one before the end; the end-to-end wall time of
the run (start, stepping, the plant's wait for the last acknowledgements, teardown) beside it:
a recorder that is not waited for does part of its work after the stepping. Each recorded run
also gives its recording's account (steps missed per topic) and the plant's waits (number,
total time).

Usage::

    python bench/recorded_lockstep.py [--duration S] [--rounds N] [--window W] [--json]
"""
import argparse
import json
import os
import platform
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from aeroservo_sim.graph.launcher import RunRequest, run_graph  # noqa: E402

__all__ = ['measure', 'run_all']

CASES = ('no_recorder', 'recorder_waits', 'recorder_no_waits')


def measure(case, duration, folder, window=None):
    """One lockstep run of ``case`` (:data:`CASES`; ``window``: the plant's
    ``reader_ack_window``, None: its default); returns its figures.
    """
    samples = []

    def progress(status):
        if status.get('state') == 'running' and status.get('steps'):
            samples.append((time.monotonic(), status['steps']))
    params = None
    lines = (["wait_for_readers: ['']"] if case == 'recorder_no_waits' else []) + (
        [f'reader_ack_window: {int(window)}'] if window else [])
    if lines:
        params = os.path.join(folder, f'{case}.yaml')
        with open(params, 'w') as f:
            f.write('/**/plant_node:\n  ros__parameters:\n'
                    + ''.join(f'    {line}\n' for line in lines))
    bag = os.path.join(folder, f'{case}_{len(os.listdir(folder))}') \
        if case != 'no_recorder' else None
    t0 = time.monotonic()
    outcome = run_graph(RunRequest(mode='lockstep', duration=duration, record=bag,
                                   params=params), progress)
    wall = time.monotonic() - t0
    rate = None
    if len(samples) >= 2:
        (t0, k0), (t1, k1) = samples[0], samples[-1]
        rate = (k1 - k0) / (t1 - t0) if t1 > t0 else None
    status = outcome.status or {}
    rec = outcome.recording or {}
    return {'case': case, 'steps_per_s': rate, 'wall_s': wall, 'reason': outcome.reason,
            'steps': status.get('steps'), 'reader_waits': status.get('reader_waits'),
            'complete': rec.get('complete'),
            'missed': {k: v for k, v in (rec.get('missed') or {}).items() if v}}


def run_all(duration=10.0, rounds=3, window=None):
    """``rounds`` interleaved rounds of every case; the median rate of each."""
    import numpy as np
    runs = []
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(rounds):
            for case in CASES:
                runs.append(measure(case, duration, folder, window))
    out = {'machine': platform.node(), 'cpus': os.cpu_count(), 'duration': duration,
           'window': window,
           'rounds': rounds, 'runs': runs, 'median_steps_per_s': {}, 'median_wall_s': {}}
    for case in CASES:
        rates = [r['steps_per_s'] for r in runs if r['case'] == case and r['steps_per_s']]
        out['median_steps_per_s'][case] = float(np.median(rates)) if rates else None
        walls = [r['wall_s'] for r in runs if r['case'] == case]
        out['median_wall_s'][case] = float(np.median(walls))
    base = out['median_steps_per_s']['no_recorder']
    out['relative_to_no_recorder'] = {c: (v / base if v and base else None)
                                      for c, v in out['median_steps_per_s'].items()}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=10.0, help='sim time of each run [s]')
    ap.add_argument('--rounds', type=int, default=3)
    ap.add_argument('--window', type=int, default=None,
                    help="the plant's reader_ack_window (default: the parameter's)")
    ap.add_argument('--json', action='store_true')
    args = ap.parse_args(argv)
    out = run_all(args.duration, args.rounds, args.window)
    if args.json:
        print(json.dumps(out))
        return
    for r in out['runs']:
        waits = r['reader_waits'] or {}
        rate = f'{r["steps_per_s"]:8.0f}' if r['steps_per_s'] else '       -'
        print(f'{r["case"]:18s} {rate} steps/s {r["wall_s"]:5.1f} s end to end  {r["reason"]:9s} '
              f'complete {r["complete"]}  '
              f'waits {waits.get("waits", 0)} ({waits.get("wait_s", 0):.3f} s)  '
              f'missed {r["missed"] or "-"}')
    for case, v in out['median_steps_per_s'].items():
        rel = out['relative_to_no_recorder'][case]
        print(f'median {case:18s} {v or 0:8.0f} steps/s  ({rel or 0:.2f} x no recorder), '
              f'{out["median_wall_s"][case]:.1f} s end to end')


if __name__ == '__main__':
    main()
