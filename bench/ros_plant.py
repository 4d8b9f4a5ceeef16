"""Benchmarks of the real plant / controller nodes over DDS, with same-run baselines.

``realtime``
    ``plant_node`` with ``mode:=realtime`` (1 kHz) as a separate process; the figures come
    from its ``plant_status`` JSON: achieved rate (steps per wall second between two status
    messages), missed periods (``missed`` counter over the same window, divided by the
    periods that elapsed: periods whose step never ran; the plant catches up after a late
    wake-up, see ``runtime.timing.StepSchedule``), missed wake-ups (periods in which the stepping
    thread did not wake, what the bare timer and the sleep loop count as missed), steps
    caught up (run in a later period's wake-up), late
    periods (``overruns``: intervals longer than 1.5 periods, the same way), period jitter
    p50 / p99 / max (the plant's own statistics, over every period since its timer started).
``bare_timer``
    The baseline for ``realtime``: a separate process with a bare rclpy timer at the same
    period, publishing the same messages as the plant (sensors every period; nonlinear
    parameters and region while they have subscribers, as the plant; same Float64MultiArray
    sizes, same QoS), with the same executor, measured the same way (it publishes the same
    status fields).
``sleep_loop``
    The machine's floor for ``realtime``: a plain Python loop in its own process, no ROS,
    sleeping to absolute deadlines like the plant's stepping thread, with the same CPU pinning
    and priority and the same statistics.
``lockstep``
    ``plant_node`` and ``controller_node`` with ``mode:=lockstep`` as two processes; steps
    per second from the plant status over a window after a warm-up.
``loop``
    ``plant_node`` and a gain ``controller_node`` in realtime mode with SCHED_FIFO: the loop
    delay (the plant's ``command_age``, in steps); its baseline is a bare best-effort
    ping-pong of the same sizes (the mean of ``floor(rtt / dt)``: the age of a loop with
    those round trips and no processing).
``bare_pingpong``
    The baseline for ``lockstep``: ``bench/ros_baselines.measure_bare_pingpong`` with
    ``n_out`` = number of sensors and ``n_in`` = number of commands (one topic each way).

Each graph runs on its own ``ROS_DOMAIN_ID`` in 100..119 (flock-reserved, same protocol as
``aeroservo_sim.testing.ros``), with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``. Lockstep and
ping-pong runs are interleaved (``rounds``) so that both see the same machine load.

Usage::

    python bench/ros_plant.py [--quick] [--json] [--only realtime|lockstep|loop]
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HERE = os.path.dirname(os.path.abspath(__file__))
for _p in (ROOT, HERE):
    if _p not in sys.path:
        sys.path.insert(0, _p)

import rclpy  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from std_msgs.msg import Float64MultiArray, Int32, String  # noqa: E402

import ros_baselines  # noqa: E402
from aeroservo_sim.nodes import qos as qos_profiles  # noqa: E402
from aeroservo_sim.nodes.background import BackgroundNode  # noqa: E402
from aeroservo_sim.runtime.domains import reserve_domain as _reserve  # noqa: E402

__all__ = ['measure_realtime', 'measure_bare_timer_like_plant', 'measure_lockstep',
           'measure_lockstep_vs_pingpong', 'measure_realtime_loop', 'run_all']

MODEL = os.path.join(ROOT, 'config', 'models', 'conner_freeplay.yaml')
GAIN = [[0.0, -0.8, -0.3, 0.0]]          # as test/test_nodes.py
N_SENSORS, N_PARAMS, N_COMMANDS = 4, 1, 1  # the Conner model (checked against plant_info)
DOMAINS = range(100, 120)


def reserve_domain():
    """Reserve a free domain id in 100..119 (``runtime.domains.reserve_domain``)."""
    return _reserve(DOMAINS, os.getpid())


def _work_dir():
    path = os.path.join(tempfile.gettempdir(), f'aeroservo_bench_{os.getuid()}')
    os.makedirs(path, exist_ok=True)
    return path


def _env(domain_id, extra=None):
    env = dict(os.environ)
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0',
               ROS_LOG_DIR=os.path.join(_work_dir(), 'ros_log'),
               PYTHONPATH=os.pathsep.join(filter(None, [ROOT, env.get('PYTHONPATH')])))
    env.update(extra or {})
    return env


class _Proc:
    """A child process in its own session, output to a log file, always stopped."""

    def __init__(self, cmd, env, name):
        self.name = name
        self.log = os.path.join(_work_dir(), f'{name}_{os.getpid()}.log')
        with open(self.log, 'wb') as f:
            self.proc = subprocess.Popen(cmd, env=env, stdout=f, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, start_new_session=True)

    def tail(self, n=2000):
        with open(self.log, errors='replace') as f:
            return f'--- {self.name}:\n' + f.read()[-n:]

    def stop(self):
        return ros_baselines._stop(self.proc)


def _node_cmd(module, params):
    args = ['--ros-args']
    for k, v in params.items():
        args += ['-p', f'{k}:={v}']
    return [sys.executable, '-m', module, *args]


def _plant_params(mode, model=None, **extra):
    model = model or MODEL
    name = os.path.splitext(os.path.basename(model))[0]
    p = {'model': model, 'mode': mode,
         'database': os.path.join(_work_dir(), f'{name}_dt0.001.npz')}
    p.update(extra)
    return p


class StatusListener(BackgroundNode):
    """Subscribe to a status topic (JSON String) on a domain, in a background thread.

    ``samples`` is a list of ``(receipt perf_counter, dict)``.
    """

    def __init__(self, domain_id, topic='plant_status'):
        super().__init__('bench_status_listener', domain_id, localhost=True)
        self.domain_id, self.topic = domain_id, topic
        self.samples = []
        self.node.create_subscription(
            String, self.topic,
            lambda m: self.samples.append((time.perf_counter(), json.loads(m.data))),
            qos_profiles.STATUS)

    def wait(self, predicate, timeout, procs=()):
        """Wait until ``predicate(last status)`` holds; return the (t, status) sample."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.samples and predicate(self.samples[-1][1]):
                return self.samples[-1]
            for p in procs:
                if p.proc.poll() is not None:
                    raise RuntimeError(f'{p.name} exited early:\n{p.tail()}')
            time.sleep(0.01)
        raise RuntimeError(f'timed out waiting for {self.topic}:\n'
                           + '\n'.join(p.tail() for p in procs))


def _cpu_seconds(proc):
    """User + system CPU time of a process, all threads [s] (Linux /proc; None elsewhere)."""
    try:
        with open(f'/proc/{proc.proc.pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return None


def _window(listener, duration, warmup, procs, timeout=60.0, cpu=None):
    """Status samples at the start and end of a measurement window of ``duration`` s.

    With a dict ``cpu``, also fills ``cpu[name]`` with each process's CPU seconds in the
    window.
    """
    first = listener.wait(lambda s: s['steps'] > 0, timeout, procs)
    time.sleep(warmup)
    n0 = len(listener.samples)
    start = listener.wait(lambda s: len(listener.samples) > n0, 10.0, procs)
    cpu0 = {p.name: _cpu_seconds(p) for p in procs}
    time.sleep(duration)
    n1 = len(listener.samples)
    end = listener.wait(lambda s: len(listener.samples) > n1, 10.0, procs)
    if cpu is not None:
        for p in procs:
            c1 = _cpu_seconds(p)
            cpu[p.name] = None if c1 is None or cpu0[p.name] is None else c1 - cpu0[p.name]
    return first, start, end


def _realtime_stats(start, end, dt):
    (t0, s0), (t1, s1) = start, end
    wall = t1 - t0
    # the plant's 'missed' are periods whose step never ran (it catches up after a late
    # wake-up, overrun_policy); 'missed_wakeups' the periods without a wake-up, which is what
    # a bare timer and the sleep loop count as missed (they do not catch up)
    wakeups = s1.get('missed_wakeups', s1['missed']) - s0.get('missed_wakeups', s0['missed'])
    return {'rate_hz': (s1['steps'] - s0['steps']) / wall,
            'missed_fraction': (s1['missed'] - s0['missed']) / (wall / dt),
            'missed_wakeup_fraction': wakeups / (wall / dt),
            'caught_up_fraction': (s1.get('caught_up', 0) - s0.get('caught_up', 0)) / (wall / dt),
            'overruns': s1['overruns'] - s0['overruns'],
            'late_fraction': (s1['overruns'] - s0['overruns']) / (wall / dt),
            'jitter_us': {'p50': s1['jitter_p50_us'], 'p99': s1['jitter_p99_us'],
                          'max': s1['jitter_max_us']},
            'window_s': wall, 'steps': s1['steps'] - s0['steps'],
            'steps_never_run': s1['missed'] - s0['missed'],
            'caught_up': s1.get('caught_up', 0) - s0.get('caught_up', 0)}


# ---------------------------------------------------------------------------------------------
def measure_realtime(duration=60.0, dt=1e-3, warmup=1.0, status_period=0.5, env=None,
                     priority=0, cpus='', timing='thread', model=None, plant_extra=None):
    """The plant node alone in realtime mode; see the module docstring.

    ``priority`` is the plant's ``realtime_priority`` (SCHED_FIFO; 0: normal scheduling).

    Returns
    -------
    dict
        ``rate_hz``, ``missed_fraction`` (periods without a step), ``late_fraction`` (intervals
        longer than 1.5 periods, ``overruns`` of them), ``jitter_us`` {p50, p99, max},
        ``window_s``, ``steps``, ``loadavg`` (1 min, at the end).
    """
    cmd = _node_cmd('aeroservo_sim.nodes.plant_node', _plant_params(
        'realtime', model, dt=dt, status_period=status_period, realtime_priority=priority,
        cpus=f'"{cpus}"', realtime_timing=timing, **(plant_extra or {})))
    out, plant = _realtime_run(cmd, 'rt_plant', 'plant_status', duration, dt, warmup, env)
    out.update(priority=priority, cpus=cpus, timing=timing,
               fifo_refused='SCHED_FIFO priority' in _tail_of(plant))
    return out


def _realtime_run(cmd, name, topic, duration, dt, warmup, env):
    """Run one timed process on its own domain; its statistics over the window, and it."""
    with reserve_domain() as domain_id, StatusListener(domain_id, topic) as listener:
        proc = _Proc(cmd, _env(domain_id, env), name)
        try:
            _, start, end = _window(listener, duration, warmup, [proc])
        finally:
            rc = proc.stop()
    out = _realtime_stats(start, end, dt)
    out.update(exit_code=rc, loadavg=os.getloadavg()[0], period_s=dt, duration_s=duration)
    return out, proc


def _tail_of(proc):
    try:
        return proc.tail(100000)
    except OSError:
        return ''


def measure_bare_timer_like_plant(duration=60.0, dt=1e-3, warmup=1.0, status_period=0.5,
                                  env=None, priority=0, cpus=''):
    """The realtime baseline: a bare timer process publishing the plant's messages, with the
    same scheduling (``priority``) as the plant it is compared with.
    """
    cmd = [sys.executable, os.path.abspath(__file__), '--bare-timer-peer',
           '--period', repr(dt), '--status-period', repr(status_period),
           '--priority', str(priority), '--cpus', cpus]
    out, _ = _realtime_run(cmd, 'bare_timer', 'bare_status', duration, dt, warmup, env)
    out.update(priority=priority, cpus=cpus)
    return out


def run_bare_timer_peer(period, status_period, priority=0, cpus=''):
    """The bare timer process (runs until SIGINT): the plant's publications, nothing else.

    Jitter statistics are kept exactly as the plant node keeps them (1 us histogram), and
    like the plant it writes the parameters and region only while they have a subscriber.
    """
    from aeroservo_sim.runtime.timing import JitterStats
    from aeroservo_sim.runtime.scheduling import apply_scheduling
    from aeroservo_sim.nodes.arrays import make_array, set_data
    from aeroservo_sim.nodes.spin import spin

    def make_node():
        node = rclpy.create_node('bare_timer')
        from aeroservo_sim.runtime.scheduling import parse_cpus
        # as the plant's cpus and realtime_priority parameters
        for problem in apply_scheduling(parse_cpus(cpus), priority):
            node.get_logger().warning(problem)
        pubs = [node.create_publisher(Float64MultiArray, name, qos_profiles.MEASUREMENT)
                for name in ('sensors', 'nonlinear_parameters')]
        pub_region = node.create_publisher(Int32, 'region', qos_profiles.MEASUREMENT)
        pub_status = node.create_publisher(String, 'bare_status', qos_profiles.STATUS)
        msgs = [make_array(np.zeros(N_SENSORS)), make_array(np.zeros(N_PARAMS))]
        region = Int32()
        y = np.zeros(N_SENSORS)
        stats = JitterStats(period)
        st = {'steps': 0}

        def tick():
            stats.tick(time.perf_counter())
            y[0] = st['steps']
            set_data(msgs[0], y)
            pubs[0].publish(msgs[0])
            if pubs[1].handle.get_subscription_count():
                set_data(msgs[1], y[:N_PARAMS])
                pubs[1].publish(msgs[1])
            if pub_region.handle.get_subscription_count():
                region.data = st['steps'] % 3
                pub_region.publish(region)
            st['steps'] += 1

        def status():
            pub_status.publish(String(data=json.dumps(
                {'steps': st['steps'], **stats.summary()})))

        node.create_timer(status_period, status)
        node.create_timer(period, tick)
        return node

    spin(make_node)


def measure_sleep_loop(duration=60.0, dt=1e-3, priority=0, cpus=''):
    """The machine's floor for realtime: a plain Python loop (no ROS, its own process) that
    sleeps to absolute deadlines as the plant's stepping thread does, with the same
    scheduling, measured with the same statistics (``runtime.timing.JitterStats``).
    """
    cmd = [sys.executable, os.path.abspath(__file__), '--sleep-loop', '--period', repr(dt),
           '--duration', repr(duration), '--priority', str(priority), '--cpus', cpus]
    out = subprocess.run(cmd, capture_output=True, text=True, env=_env(0),
                         timeout=duration + 60)
    if out.returncode != 0:
        raise RuntimeError(f'sleep loop failed: {out.stderr[-2000:]}')
    res = json.loads(out.stdout.splitlines()[-1])
    res.update(priority=priority, cpus=cpus, duration_s=duration,
               loadavg=os.getloadavg()[0])
    return res


def run_sleep_loop(period, duration, priority=0, cpus=''):
    """The loop of :func:`measure_sleep_loop`; prints one JSON line."""
    from aeroservo_sim.runtime.timing import JitterStats, periodic
    from aeroservo_sim.runtime.scheduling import apply_scheduling, parse_cpus
    problems = apply_scheduling(parse_cpus(cpus), priority)
    stats = JitterStats(period)
    end = time.perf_counter() + duration
    for now in periodic(period, lambda: time.perf_counter() < end):
        stats.tick(now)
    s = stats.summary()
    periods = s['ticks'] + s['missed']
    print(json.dumps({'missed_fraction': s['missed'] / periods,
                      'late_fraction': s['overruns'] / periods,
                      'jitter_us': {'p50': s['jitter_p50_us'], 'p99': s['jitter_p99_us'],
                                    'max': s['jitter_max_us']},
                      'rate_hz': s['ticks'] / (stats.last - stats.first),
                      'refused': problems}))


def measure_lockstep(duration=10.0, controller='zero', warmup=1.0, publish_state=False,
                     status_period=0.2, env=None, cpus='', reliability='reliable', model=None,
                     plant_extra=None, reader=None):
    """Plant + controller processes in lockstep; steps per second over the window.

    Parameters
    ----------
    controller : str
        ``'zero'`` or ``'gain'`` (the static gain of test/test_nodes.py) or a controller spec.
    env : dict, optional
        Extra environment for both processes (e.g. ``AEROSERVO_EXECUTOR``).
    cpus : str
        The nodes' ``cpus`` parameter (both processes), '' for no pinning.
    reliability : str
        The plant's ``lockstep_reliability``.
    model : str, optional
        Model file (default: the Conner model).
    plant_extra : dict, optional
        More plant parameters (e.g. ``named_topics``, ``trim``).
    reader : (msg_type, topic), optional
        Subscribe to this topic from the bench during the run (a plotting tool).
    """
    if controller == 'gain':
        spec = os.path.join(_work_dir(), 'gain.yaml')
        with open(spec, 'w') as f:
            f.write(f'type: gain\nG: {GAIN}\n')
    else:
        spec = controller
    with reserve_domain() as domain_id, StatusListener(domain_id) as listener:
        if reader is not None:       # best effort: matches a reliable or best-effort writer
            listener.node.create_subscription(reader[0], reader[1], lambda m: None,
                                              qos_profile_sensor_data)
        plant = _Proc(_node_cmd('aeroservo_sim.nodes.plant_node', _plant_params(
            'lockstep', model, status_period=status_period,
            publish_state=str(bool(publish_state)).lower(), cpus=f'"{cpus}"',
            lockstep_reliability=reliability, **(plant_extra or {}))), _env(domain_id, env),
            'ls_plant')
        ctrl = _Proc(_node_cmd('aeroservo_sim.nodes.controller_node',
                               {'controller': spec, 'mode': 'lockstep', 'cpus': f'"{cpus}"'}),
                     _env(domain_id, env), 'ls_controller')
        cpu = {}
        try:
            first, (t0, s0), (t1, s1) = _window(listener, duration, warmup, [plant, ctrl],
                                                cpu=cpu)
        finally:
            rc_plant, rc_ctrl = plant.stop(), ctrl.stop()
    wall = t1 - t0
    steps = max(s1['steps'] - s0['steps'], 1)
    per_step = {f'{name[3:]}_cpu_us_per_step': None if c is None else 1e6 * c / steps
                for name, c in cpu.items()}
    return {'steps_per_s': (s1['steps'] - s0['steps']) / wall, 'window_s': wall, **per_step,
            'steps': s1['steps'] - s0['steps'], 'timeouts': s1['timeouts'],
            'resends': s1['resends'], 'duplicates': s1['duplicates'],
            'cpus': cpus, 'reliability': reliability,
            'rejected': s1['rejected'], 'controller': controller,
            'publish_state': publish_state, 'exit_codes': [rc_plant, rc_ctrl],
            'loadavg': os.getloadavg()[0]}


#: Lockstep configurations: (name, nodes' cpus, lockstep_reliability). PIN is replaced by
#: the last CPU of this machine (plant and controller share it; the bench process and the
#: status listener stay free to use the others).
LOCKSTEP_CONFIGS = (('default', '', 'reliable'),
                    ('pinned', 'PIN', 'reliable'),
                    ('pinned_best_effort', 'PIN', 'best_effort'))
HEADLINE = 'pinned_best_effort'


def _pin_cpu():
    return str(max(os.sched_getaffinity(0)))


def pingpong_like(config, duration, cpus):
    """The bare ping-pong for a lockstep configuration: same QoS, same CPU pinning (this
    process and its peer, which inherits the affinity).
    """
    from aeroservo_sim.runtime.scheduling import apply_scheduling, parse_cpus
    allowed = os.sched_getaffinity(0)
    _, pin, reliability = config
    if pin:
        apply_scheduling(parse_cpus(cpus))
    try:
        return ros_baselines.measure_bare_pingpong(duration, n_out=N_SENSORS, n_in=N_COMMANDS,
                                                   qos=reliability, executor='events')
    finally:
        if pin:
            apply_scheduling(allowed)


def measure_lockstep_vs_pingpong(rounds=3, duration=10.0, controllers=('gain', 'zero'),
                                 configs=LOCKSTEP_CONFIGS, log=print):
    """Per configuration, interleave bare ping-pongs and lockstep runs; medians and ratios.

    Every round measures, for each configuration in turn, the bare ping-pong of that
    configuration and then the lockstep graph with each controller, so that a figure and its
    baseline see the same machine load.
    """
    pin = _pin_cpu()
    rows = []
    for i in range(rounds):
        row = {'loadavg': os.getloadavg()[0]}
        for config in configs:
            name, cpus, reliability = config
            cpus = pin if cpus == 'PIN' else cpus
            log(f'  round {i + 1}/{rounds}, {name}: bare ping-pong {N_SENSORS}->{N_COMMANDS} '
                f'doubles ({reliability}{", CPU " + cpus if cpus else ""})')
            pp = pingpong_like(config, duration, cpus)
            row[f'{name}/bare_pingpong_hz'] = pp['round_trips_per_s']
            row[f'{name}/bare_pingpong_rtt_us'] = pp['rtt_us']
            for c in controllers:
                log(f'  round {i + 1}/{rounds}, {name}: lockstep plant + {c} controller')
                ls = measure_lockstep(duration, controller=c, cpus=cpus,
                                      reliability=reliability)
                for key in ('steps_per_s', 'timeouts', 'resends', 'duplicates',
                            'plant_cpu_us_per_step', 'controller_cpu_us_per_step'):
                    row[f'{name}/lockstep_{c}_{key}'] = ls[key]
        rows.append(row)
    med = lambda key: float(np.median([r[key] for r in rows]))  # noqa: E731
    out = {'rounds': rows, 'lockstep_pin_cpu': int(pin), 'lockstep_configs': {}}
    for name, cpus, reliability in configs:
        cfg = {'cpus': pin if cpus == 'PIN' else cpus, 'reliability': reliability,
               'bare_pingpong_hz': med(f'{name}/bare_pingpong_hz')}
        for c in controllers:
            cfg[f'lockstep_{c}_hz'] = med(f'{name}/lockstep_{c}_steps_per_s')
            cfg[f'lockstep_{c}_vs_pingpong'] = float(np.median(
                [r[f'{name}/lockstep_{c}_steps_per_s'] / r[f'{name}/bare_pingpong_hz']
                 for r in rows]))
            for key in ('plant_cpu_us_per_step', 'controller_cpu_us_per_step'):
                vals = [r[f'{name}/lockstep_{c}_{key}'] for r in rows]
                cfg[f'lockstep_{c}_{key}'] = (None if None in vals
                                              else float(np.median(vals)))
            cfg[f'lockstep_{c}_timeouts'] = int(sum(r[f'{name}/lockstep_{c}_timeouts']
                                                   for r in rows))
            cfg[f'lockstep_{c}_resends'] = int(sum(r[f'{name}/lockstep_{c}_resends']
                                                  for r in rows))
        out['lockstep_configs'][name] = cfg
    name = HEADLINE if HEADLINE in out['lockstep_configs'] else configs[0][0]
    head = out['lockstep_configs'][name]
    out['lockstep_config'] = name
    out['lockstep_hz'] = head[f'lockstep_{controllers[0]}_hz']
    out['bare_pingpong_hz'] = head['bare_pingpong_hz']
    out['lockstep_vs_pingpong'] = head[f'lockstep_{controllers[0]}_vs_pingpong']
    out['lockstep_controller'] = controllers[0]
    return out


#: Realtime configurations: (name, cpus, realtime_priority); PIN = the last CPU.
REALTIME_CONFIGS = (('default', '', 0), ('pinned_fifo', 'PIN', 80))
REALTIME_HEADLINE = 'pinned_fifo'
_RT_KEYS = ('rate_hz', 'missed_fraction', 'missed_wakeup_fraction', 'caught_up_fraction',
            'late_fraction', 'overruns')


def measure_realtime_vs_bare(duration=60.0, rounds=1, configs=REALTIME_CONFIGS, log=print):
    """Per configuration: the bare timer, then the plant in realtime mode, with the same CPU
    pinning and scheduling priority (``rounds`` times, same run).
    """
    pin = _pin_cpu()
    per = {}
    rows = []
    for i in range(rounds):
        for name, cpus, priority in configs:
            cpus = pin if cpus == 'PIN' else cpus
            how = ''.join(filter(None, [f', CPU {cpus}' if cpus else '',
                                        f', SCHED_FIFO {priority}' if priority else '']))
            log(f'  round {i + 1}/{rounds}, {name}: bare timer ({duration:g} s{how})')
            bare = measure_bare_timer_like_plant(duration, priority=priority, cpus=cpus)
            log(f'  round {i + 1}/{rounds}, {name}: plant realtime ({duration:g} s)')
            rt = measure_realtime(duration, priority=priority, cpus=cpus)
            log(f'  round {i + 1}/{rounds}, {name}: plain Python sleep loop ({duration:g} s)')
            floor = measure_sleep_loop(duration, priority=priority, cpus=cpus)
            rows.append({'config': name, 'bare': bare, 'plant': rt, 'sleep_loop': floor})
            per.setdefault(name, []).append((bare, rt, floor))
    out = {'rounds': rows, 'realtime_configs': {}}
    for name, pairs in per.items():
        med = lambda f: float(np.median([f(*t) for t in pairs]))  # noqa: E731
        cfg = {'cpus': pairs[0][1]['cpus'], 'priority': pairs[0][1]['priority'],
               'fifo_refused': any(r['fifo_refused'] for _, r, _ in pairs)}
        for who, idx, keys in (('rt', 1, _RT_KEYS), ('bare_timer', 0, _RT_KEYS),
                               ('sleep_loop', 2, ('rate_hz', 'missed_fraction',
                                                  'late_fraction'))):
            for key in keys:
                cfg[f'{who}_{key}'] = med(lambda *t: t[idx][key])
            for q in ('p50', 'p99', 'max'):
                cfg[f'{who}_jitter_{q}_us'] = med(lambda *t: t[idx]['jitter_us'][q])
        cfg['rt_jitter_p99_vs_bare'] = med(lambda b, r, _: r['jitter_us']['p99']
                                           / max(b['jitter_us']['p99'], 1e-9))
        out['realtime_configs'][name] = cfg
    name = REALTIME_HEADLINE
    if name not in out['realtime_configs'] or out['realtime_configs'][name]['fifo_refused']:
        name = configs[0][0]          # no SCHED_FIFO permission: the normal figures
    out['realtime_config'] = name
    head = out['realtime_configs'][name]
    out.update({k: v for k, v in head.items()
                if k.startswith(('rt_', 'bare_timer_', 'sleep_loop_'))})
    return out


def measure_realtime_loop(duration=10.0, priority=0, warmup=1.0, status_period=0.2, log=print):
    """The realtime closed loop's delay on this machine: plant and gain controller in
    realtime mode (1 kHz), both with ``realtime_priority`` = ``priority``, on localhost.

    The figure is the plant's ``command_age``: the steps between the sensors a command was
    computed from and the step that applies it, 0 when the answer comes within the period
    (the median of the per-status means over the window, and the largest age seen). Its
    baseline, measured just before in the same run: a bare best-effort ping-pong of the same
    message sizes, as the age a loop with those round trips and no processing would have
    (the mean of ``floor(rtt / dt)``). The HIL test's flutter-boundary experiment needs this
    delay plus the link's round trip to stay well under the LQG law's limit of 6 steps.
    """
    dt = 1e-3
    log(f'  bare ping-pong {N_SENSORS}->{N_COMMANDS} doubles (best effort, {duration:g} s)')
    pp = ros_baselines.measure_bare_pingpong(duration, n_out=N_SENSORS, n_in=N_COMMANDS,
                                             qos='best_effort', executor='events', period=dt)
    spec = os.path.join(_work_dir(), 'gain.yaml')
    with open(spec, 'w') as f:
        f.write(f'type: gain\nG: {GAIN}\n')
    log(f'  plant + gain controller, realtime ({duration:g} s'
        f'{f", SCHED_FIFO {priority}" if priority else ""})')
    with reserve_domain() as domain_id, StatusListener(domain_id) as listener:
        env = _env(domain_id)
        plant = _Proc(_node_cmd('aeroservo_sim.nodes.plant_node', _plant_params(
            'realtime', dt=dt, status_period=status_period, realtime_priority=priority)), env,
            'loop_plant')
        ctrl = _Proc(_node_cmd('aeroservo_sim.nodes.controller_node',
                               {'controller': spec, 'mode': 'realtime',
                                'realtime_priority': priority}), env, 'loop_controller')
        try:
            listener.wait(lambda s: s.get('command_age') is not None, 60.0, [plant, ctrl])
            _, (t0, _), (t1, _) = _window(listener, duration, warmup, [plant, ctrl])
        finally:
            rc = [plant.stop(), ctrl.stop()]
            fifo_refused = 'realtime_priority:' in _tail_of(plant) + _tail_of(ctrl)
    window = [s for t, s in listener.samples if t0 < t <= t1]
    means = [s['command_age_mean'] for s in window if s['command_age_mean'] is not None]
    maxes = [s['command_age_max'] for s in window if s['command_age_max'] is not None]
    return {'loop_delay_steps': float(np.median(means)) if means else None,
            'loop_delay_mean_steps': float(np.mean(means)) if means else None,
            'loop_delay_max_steps': max(maxes) if maxes else None,
            'loop_bare_delay_steps': pp['rtt_mean_periods'],
            'loop_bare_rtt_us': pp['rtt_us'], 'loop_statuses': len(means),
            'loop_priority': priority, 'loop_fifo_refused': fifo_refused,
            'loop_exit_codes': rc}


def machine():
    import importlib.metadata as md
    out = {'cpus': os.cpu_count(), 'python': platform.python_version(),
           'processor': platform.processor() or platform.machine(),
           'loadavg': list(os.getloadavg()),
           'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')}
    for dist in ('rclpy', 'numpy'):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = None
    return out


def run_all(quick=False, only=None, log=print):
    """Every ROS plant benchmark; one flat-ish dict (see bench/run.py)."""
    out = {'machine_ros': machine()}
    if only in (None, 'lockstep'):
        log('lockstep vs bare ping-pong')
        # many short interleaved rounds: the machine's speed wanders by 10-30 % within
        # minutes, and the median of per-round ratios follows a figure and its baseline
        res = measure_lockstep_vs_pingpong(rounds=2 if quick else 5,
                                           duration=4.0 if quick else 6.0, log=log)
        out['lockstep_rounds'] = res.pop('rounds')
        out.update(res)
    if only in (None, 'realtime'):
        d = 15.0 if quick else 60.0
        log(f'realtime plant vs bare timer ({d:g} s each)')
        res = measure_realtime_vs_bare(d, rounds=2 if quick else 3, log=log)
        out['realtime_rounds'] = res.pop('rounds')
        out.update(res)
    if only in (None, 'loop'):
        log('realtime loop delay vs bare ping-pong')
        out.update(measure_realtime_loop(5.0 if quick else 20.0, priority=80, log=log))
    out['machine_ros']['loadavg_end'] = list(os.getloadavg())
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--json', action='store_true')
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--only', choices=('realtime', 'lockstep', 'loop'))
    ap.add_argument('--bare-timer-peer', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--sleep-loop', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--duration', type=float, default=60.0, help=argparse.SUPPRESS)
    ap.add_argument('--period', type=float, default=1e-3, help=argparse.SUPPRESS)
    ap.add_argument('--status-period', type=float, default=0.5, help=argparse.SUPPRESS)
    ap.add_argument('--priority', type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument('--cpus', default='', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.bare_timer_peer:
        run_bare_timer_peer(args.period, args.status_period, args.priority, args.cpus)
        return 0
    if args.sleep_loop:
        run_sleep_loop(args.period, args.duration, args.priority, args.cpus)
        return 0
    log = (lambda s: print(s, file=sys.stderr, flush=True)) if args.json else print
    out = run_all(args.quick, args.only, log)
    print(json.dumps(out, indent=None if args.json else 1, default=float))
    return 0


if __name__ == '__main__':
    sys.exit(main())
