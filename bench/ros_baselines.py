"""Measured ROS 2 baselines that the node-graph benchmarks are compared against.

``bare_timer``
    A bare rclpy timer at 1 kHz publishing a 32-double Float64MultiArray: period jitter
    (``|interval - period|``), missed periods and achieved rate, per executor.
``timer_max_rate``
    Callbacks per second of a zero-period timer: the executor's own overhead ceiling.
``bare_pingpong``
    Lockstep ping-pong between two processes: A publishes ``n_out`` doubles, B answers with
    ``n_in`` doubles on receipt, A sends the next ping on receipt of the answer.  Round trips
    per second, per executor and reliability.

Definitions (timer): ``interval_i = t_i - t_{i-1}`` of successive callbacks; jitter is
``|interval_i - period|`` (p50 / p99 / max, us); ``missed = (expected - intervals) /
expected`` with ``expected = round((t_last - t_first) / period)``: the periods that had no
callback (rcl timers keep to absolute deadlines and skip the periods they overran, so a
callback 0.6 periods late is followed by one on time and no period goes without); ``late``
is the fraction of intervals > 1.5 periods.

Usage::

    python bench/ros_baselines.py [--quick] [--json]          # all baselines
    python bench/ros_baselines.py --peer --domain 42 ...        # (the ping-pong peer, internal)

The functions :func:`measure_bare_timer`, :func:`measure_timer_max_rate` and
:func:`measure_bare_pingpong` return plain dicts, for ``bench/run.py``.
"""
import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import rclpy  # noqa: E402
from rclpy.executors import Executor  # noqa: E402
from rclpy.task import Future  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from aeroservo_sim.nodes import qos as qos_profiles  # noqa: E402
from aeroservo_sim.nodes.arrays import make_array  # noqa: E402
from aeroservo_sim.nodes.spin import make_executor  # noqa: E402
from aeroservo_sim.runtime.domains import reserve_domain as _reserve  # noqa: E402
from aeroservo_sim.runtime.timing import percentiles_us as _percentiles_us  # noqa: E402
from aeroservo_sim.runtime.timing import timer_stats  # noqa: E402

__all__ = ['measure_bare_pingpong', 'measure_bare_timer', 'measure_timer_max_rate', 'run_all']

EXECUTORS = ('events', 'single')
QOS = {'reliable': qos_profiles.LOCKSTEP_RELIABLE,
       'best_effort': qos_profiles.LOCKSTEP_BEST_EFFORT}
_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def reserve_domain():
    """Reserve a free domain id in 60..99 for this run (``runtime.domains.reserve_domain``)."""
    return _reserve(range(60, 100), os.getpid())


def _init(domain_id=None):
    """Initialise a fresh rclpy Context (localhost discovery) and return it."""
    os.environ.update(_ENV)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    return context


def _spin_until(executor, future, timeout):
    """Spin until ``future`` is done or ``timeout`` [s] passes (both executor kinds)."""
    deadline = time.monotonic() + timeout
    while not future.done() and time.monotonic() < deadline:
        executor.spin_until_future_complete(future, min(0.5, deadline - time.monotonic()))


def measure_bare_timer(duration=60.0, period=1e-3, n_values=32, executor='events', warmup=0.5):
    """Measure a bare timer publishing a Float64MultiArray every ``period``.

    Parameters
    ----------
    duration : float
        Measured time [s] (after ``warmup``).
    period : float
        Timer period [s].
    n_values : int
        Doubles per published message.
    executor : {'events', 'single'}
        Executor kind (see ``nodes.spin.make_executor``).
    warmup : float
        Discarded start-up time [s].

    Returns
    -------
    dict
        See :func:`timer_stats`, plus the settings.
    """
    with reserve_domain() as domain_id:
        return _bare_timer(domain_id, duration, period, n_values, executor, warmup)


def _bare_timer(domain_id, duration, period, n_values, executor, warmup):
    context = _init(domain_id)
    try:
        node = rclpy.create_node('bare_timer', context=context)
        pub = node.create_publisher(Float64MultiArray, 'bare_timer', qos_profiles.MEASUREMENT)
        msg = make_array(np.zeros(n_values))
        ex = make_executor(context, executor)
        done = ex.create_future() if not isinstance(ex, Executor) else Future()
        stamps = []
        t_start = time.perf_counter() + warmup

        def tick():
            now = time.perf_counter()
            msg.data[0] = now
            pub.publish(msg)
            if now >= t_start:
                stamps.append(now)
                if now - t_start >= duration:
                    done.set_result(True)

        node.create_timer(period, tick)
        ex.add_node(node)
        _spin_until(ex, done, warmup + duration + 5.0)
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    result = timer_stats(stamps, period)
    result.update(executor=executor, period_s=period, n_values=n_values, duration_s=duration)
    return result


def measure_timer_max_rate(duration=2.0, executor='events'):
    """Count callbacks per second of a timer with a (near) zero period.

    Parameters
    ----------
    duration : float
        Measured time [s].
    executor : {'events', 'single'}
        Executor kind.

    Returns
    -------
    dict
        ``rate_hz`` and the settings.
    """
    with reserve_domain() as domain_id:
        return _timer_max_rate(domain_id, duration, executor)


def _timer_max_rate(domain_id, duration, executor):
    context = _init(domain_id)
    try:
        node = rclpy.create_node('timer_max_rate', context=context)
        ex = make_executor(context, executor)
        done = ex.create_future() if not isinstance(ex, Executor) else Future()
        count = [0]
        t0 = [None]

        def tick():
            now = time.perf_counter()
            if t0[0] is None:
                t0[0] = now
            count[0] += 1
            if now - t0[0] >= duration:
                done.set_result(now - t0[0])

        node.create_timer(1e-9, tick)
        ex.add_node(node)
        _spin_until(ex, done, duration + 5.0)
        elapsed = done.result() if done.done() else duration
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return {'rate_hz': count[0] / elapsed, 'executor': executor, 'duration_s': duration}


def _start_peer(domain_id, n_in, qos, executor):
    cmd = [sys.executable, os.path.abspath(__file__), '--peer', '--domain', str(domain_id),
           '--n-in', str(n_in), '--qos', qos, '--executor', executor]
    env = dict(os.environ, **_ENV, ROS_DOMAIN_ID=str(domain_id))
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)


def _stop(proc, timeout=5.0):
    """SIGINT, then SIGTERM, then SIGKILL; return the exit code."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            break
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            pass
    return proc.wait()


def measure_bare_pingpong(duration=10.0, n_out=8, n_in=1, qos='reliable', executor='events',
                          warmup=0.5, resend_after=0.05, connect_timeout=10.0, period=None):
    """Measure lockstep round trips per second between this process and a peer process.

    Parameters
    ----------
    duration : float
        Measured time [s] (after ``warmup``).
    n_out, n_in : int
        Doubles in a ping (A -> B) and in an answer (B -> A).
    qos : {'reliable', 'best_effort'}
        Reliability of both topics (keep-last 1, volatile; ``qos.LOCKSTEP_*``).
    executor : {'events', 'single'}
        Executor kind, in both processes.
    warmup : float
        Discarded start-up time [s].
    resend_after : float
        Resend the current ping if no answer came within this time [s]: a lost message
        under best effort, or a first ping sent before discovery completed in both
        directions (``resends_startup``; ``resends_measured`` during the measurement).
    connect_timeout : float
        Maximum wait for the peer's endpoints [s].
    period : float, optional
        A realtime loop's period [s]: then also ``rtt_mean_periods``, the mean of
        ``floor(rtt / period)``, the command age (in steps) of a loop with these round trips
        and no processing.

    Returns
    -------
    dict
        ``round_trips_per_s``, ``rtt_us`` {p50, p99, max}, ``round_trips``,
        ``resends_startup``, ``resends_measured``, ``connect_s`` (until both endpoints were
        matched), ``peer_exit_code`` and the settings.
    """
    with reserve_domain() as domain_id:
        out, rtt = _pingpong(domain_id, duration, n_out, n_in, qos, executor, warmup,
                             resend_after, connect_timeout)
    if period is not None:
        out['rtt_mean_periods'] = float(np.mean(np.floor(np.asarray(rtt) / period)))
    return out


def _pingpong(domain_id, duration, n_out, n_in, qos, executor, warmup, resend_after,
              connect_timeout):
    peer = _start_peer(domain_id, n_in, qos, executor)
    context = _init(domain_id)
    try:
        node = rclpy.create_node('pingpong_a', context=context)
        pub = node.create_publisher(Float64MultiArray, 'ping', QOS[qos])
        msg = make_array(np.zeros(n_out))
        ex = make_executor(context, executor)
        done = ex.create_future() if not isinstance(ex, Executor) else Future()
        st = {'seq': 0, 'sent': 0.0, 't_start': None, 'resends': 0,
              'resends_measured': 0, 'rtt': []}

        def send():
            msg.data[0] = float(st['seq'])
            st['sent'] = time.perf_counter()
            pub.publish(msg)

        def on_pong(reply):
            if reply.data[0] != st['seq']:
                return  # an answer to a resent ping
            now = time.perf_counter()
            if st['t_start'] is None:
                st['t_start'] = now + warmup
            elif now >= st['t_start']:
                st['rtt'].append(now - st['sent'])
                if now - st['t_start'] >= duration:
                    done.set_result(now - st['t_start'])
                    return
            st['seq'] += 1
            send()

        def watchdog():
            if time.perf_counter() - st['sent'] > resend_after and not done.done():
                st['resends'] += 1
                st['resends_measured'] += st['t_start'] is not None
                send()

        sub = node.create_subscription(Float64MultiArray, 'pong', on_pong, QOS[qos])
        t0 = time.perf_counter()
        while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
            if time.perf_counter() - t0 > connect_timeout or peer.poll() is not None:
                raise RuntimeError('ping-pong peer did not connect: '
                                   + peer.stderr.read().decode(errors='replace')[-2000:])
            time.sleep(0.01)
        connect_s = time.perf_counter() - t0
        node.create_timer(resend_after / 2, watchdog)
        ex.add_node(node)
        send()
        _spin_until(ex, done, warmup + duration + 10.0)
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        peer_rc = _stop(peer)
    rtt = st['rtt']
    elapsed = done.result() if done.done() else float('nan')
    return {
        'round_trips_per_s': len(rtt) / elapsed, 'rtt_us': _percentiles_us(rtt),
        'round_trips': len(rtt), 'resends_startup': st['resends'] - st['resends_measured'],
        'resends_measured': st['resends_measured'],
        'connect_s': connect_s, 'peer_exit_code': peer_rc, 'executor': executor, 'qos': qos,
        'n_out': n_out, 'n_in': n_in, 'duration_s': duration,
    }, rtt


def run_peer(domain_id, n_in, qos, executor):
    """Run the ping-pong peer B until SIGINT / SIGTERM: answer every ping at once."""
    from aeroservo_sim.nodes.spin import spin

    def make_node():
        node = rclpy.create_node('pingpong_b')
        pub = node.create_publisher(Float64MultiArray, 'pong', QOS[qos])
        reply = make_array(np.zeros(n_in))

        def on_ping(ping):
            reply.data[0] = ping.data[0]
            pub.publish(reply)

        node.create_subscription(Float64MultiArray, 'ping', on_ping, QOS[qos])
        return node

    os.environ.update(_ENV, ROS_DOMAIN_ID=str(domain_id), AEROSERVO_EXECUTOR=executor)
    spin(make_node)


def run_all(quick=False, timer_duration=None, pingpong_duration=None, log=print):
    """Run every baseline and return one dict (the ``--json`` output)."""
    timer_duration = timer_duration or (5.0 if quick else 60.0)
    pingpong_duration = pingpong_duration or (3.0 if quick else 10.0)
    out = {'machine': {'cpus': os.cpu_count(), 'python': platform.python_version(),
                       'loadavg_at_start': os.getloadavg(),
                       'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')},
           'bare_timer': {}, 'timer_max_rate': {}, 'bare_pingpong': {}}
    for kind in EXECUTORS:
        log(f'bare_timer {kind} ({timer_duration:g} s)')
        out['bare_timer'][kind] = measure_bare_timer(timer_duration, executor=kind)
        out['timer_max_rate'][kind] = measure_timer_max_rate(2.0, executor=kind)
    out['bare_timer']['best'] = min(EXECUTORS,
                                    key=lambda k: out['bare_timer'][k]['jitter_us']['p99'])
    for kind in EXECUTORS:
        for qos in QOS:
            log(f'bare_pingpong {kind}/{qos} ({pingpong_duration:g} s)')
            out['bare_pingpong'][f'{kind}/{qos}'] = measure_bare_pingpong(
                pingpong_duration, qos=qos, executor=kind)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--quick', action='store_true', help='5 s timer, 3 s ping-pong runs')
    parser.add_argument('--timer-duration', type=float, help='seconds per timer run (60)')
    parser.add_argument('--pingpong-duration', type=float, help='seconds per ping-pong run (10)')
    parser.add_argument('--peer', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--domain', type=int, help=argparse.SUPPRESS)
    parser.add_argument('--n-in', type=int, default=1, help=argparse.SUPPRESS)
    parser.add_argument('--qos', choices=sorted(QOS), default='reliable', help=argparse.SUPPRESS)
    parser.add_argument('--executor', choices=EXECUTORS, default='events',
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.peer:
        run_peer(args.domain, args.n_in, args.qos, args.executor)
        return 0
    log = (lambda s: print(s, file=sys.stderr, flush=True)) if args.json else print
    out = run_all(args.quick, args.timer_duration, args.pingpong_duration, log)
    print(json.dumps(out, indent=None if args.json else 2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
