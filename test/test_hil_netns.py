"""Hardware in the loop across hosts (issue 17 B): plant and controller on two computers.

The two computers are network namespaces of this machine joined by a link with faults
(aeroservo_sim.testing.netns: a veth pair, or a TAP pair with
aeroservo_sim.testing.link_emulator for delay, jitter, loss and partitions, since this kernel
has no netem). Each computer gets the environment a user sets on a real bench
(docs/hil_across_hosts.md). The claims tested:

1. discovery across the link with the documented settings (and not with LOCALHOST alone), and
   the link is the only path between them (shared memory does not bypass it);
2. lockstep across the link is bit-identical to the offline run, with 5 % loss and
   2 ms +- 1 ms delay each way, best effort with resends;
3. realtime across a slow link: the measured loop delay (the plant's command age) and the
   closed-loop flutter analysis with that delay (``flutter --controller --delays``) predict
   what the run does: stable over a 1 ms link, unstable over a 4.5 ms one;
4. a partition of a few seconds in realtime: the stale-command policy acts and the status
   says so, the run goes on, and the commands are used again once the link is back.

Every test needs root (skips with the reason otherwise). Timeouts follow the runs' progress
(``hil_analysis.wait_progress``), not fixed budgets.
"""
import contextlib
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from aeroservo_sim.runtime.cdr import decode_array
from aeroservo_sim.testing import CONNER, SOURCE_ROOT as ROOT
from aeroservo_sim.testing.hil_analysis import (envelope, growth_rate, oscillation_frequency,
                                                samples, wait_progress, window)
from aeroservo_sim.testing.netns import LOOP_PRIORITY, HilBench, unavailable
from aeroservo_sim.testing import python_cmd, wait_for
from aeroservo_sim.testing.ros import isolated_domain

pytestmark = [pytest.mark.ros, pytest.mark.process]

DT = 1e-3
G = [[0.0, -0.8, -0.3, 0.0]]        # the gain law of test_nodes [N m/rad]
ACTUATED = os.path.join(ROOT, 'config', 'models', 'conner_actuated.yaml')
LQG = os.path.join(ROOT, 'config', 'controllers', 'flutter_suppression.yaml')
#: The longest a run may go without any progress before a test fails [s] (discovery takes up
#: to ~4 s on this machine under load, see docs/ros_notes.md; a lockstep step with resends
#: a few tens of milliseconds).
STALL = 20.0


@pytest.fixture(scope='module')
def hil():
    reason = unavailable()
    if reason:
        pytest.skip(reason)


@pytest.fixture
def domain():
    with isolated_domain() as domain_id:
        yield domain_id


def node_cmd(node, **params):
    args = ['--ros-args']
    for key, value in params.items():
        args += ['-p', f'{key}:={value}']
    return python_cmd(module=f'aeroservo_sim.nodes.{node}', args=args)


#: What the plant computer's monitor follows.
GRAPH = ['/sensors', '/actuator_command', '/state', '/plant_status']


def start_graph(bench, domain, tmp_path, plant, controller, discovery='static_peers'):
    """Plant node on the plant computer, controller node on the controller computer."""
    p = bench.process('plant', node_cmd('plant_node', database=tmp_path / 'db.npz', **plant),
                      bench.env('plant', domain, tmp_path, discovery=discovery), tmp_path,
                      'plant')
    c = bench.process('controller', node_cmd('controller_node', **controller),
                      bench.env('controller', domain, tmp_path, discovery=discovery),
                      tmp_path, 'controller')
    return p, c


def wait_connected(monitor, procs, sensor_readers=1):
    """Until the plant computer's monitor sees the controller's command publisher and
    ``sensor_readers`` sensors subscriptions (the controller's, monitors') across the link,
    and the plant's status (or a node dies).
    """
    def ready():
        if not all(p.alive for p in [*procs, monitor]):
            raise AssertionError('a process exited:\n' +
                                 '\n'.join(p.logs() for p in [*procs, monitor]))
        return monitor.count('pub', '/actuator_command') >= 1 and \
            monitor.count('sub', '/sensors') >= sensor_readers and monitor.last()
    assert wait_for(ready, 3 * STALL, 0.1), '\n'.join(p.logs() for p in [*procs, monitor])


# -- 0. the link itself ------------------------------------------------------------------------

ECHO = '''
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("0.0.0.0", 7777))
while True:
    data, peer = s.recvfrom(100)
    s.sendto(data, peer)
'''
PING = '''
import json, socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.settimeout(0.05)
rtt, lost = [], 0
for i in range(int(sys.argv[2])):
    t = time.perf_counter()
    s.sendto(str(i).encode(), (sys.argv[1], 7777))
    try:
        while s.recvfrom(100)[0] != str(i).encode():
            pass
        rtt.append(time.perf_counter() - t)
    except socket.timeout:
        lost += 1
print(json.dumps({"rtt": rtt, "lost": lost}))
'''


def test_emulated_link_imposes_its_delay_and_loss(hil, tmp_path):
    # a UDP echo across the link: the round trip is twice the one-way delay (plus the
    # emulator's own lag, well under a millisecond), and a round trip is lost with
    # probability 1 - (1 - p)^2. Echo and ping run at the loop's SCHED_FIFO priority, as
    # the nodes of a HIL bench do: on a loaded machine a normal process waits for its turn
    # for milliseconds, which is the machine's lag, not the link's
    n, delay, loss = 400, 0.003, 0.1
    fifo = ['chrt', '-f', str(LOOP_PRIORITY)]
    with HilBench(seed=1) as bench:
        bench.process('controller', [*fifo, sys.executable, '-c', ECHO], dict(os.environ),
                      tmp_path, 'echo')
        bench.impair(delay=delay, loss=loss)
        out = subprocess.run(['ip', 'netns', 'exec', bench.ns['plant'], *fifo, sys.executable,
                              '-c', PING, bench.address['controller'], str(n)],
                             capture_output=True, text=True, timeout=120)
        stats = bench.stats()
    result = json.loads(out.stdout)
    rtt = np.array(result['rtt'])
    assert np.median(rtt) == pytest.approx(2 * delay, abs=1e-3)
    assert rtt.min() >= 2 * delay
    expected = 1 - (1 - loss) ** 2                       # 0.19
    assert abs(result['lost'] / n - expected) < 4 * np.sqrt(expected * (1 - expected) / n)
    assert stats['ab']['dropped'] > 0 and stats['ba']['dropped'] > 0


# -- 1. discovery -------------------------------------------------------------------------------

TALKER = '''
import sys
from rclpy.node import Node
from std_msgs.msg import Int32
from aeroservo_sim.nodes.spin import spin


class Talker(Node):
    def __init__(self):
        super().__init__('talker')
        self.pub = self.create_publisher(Int32, 'chatter', 10)
        self.k = 0
        self.create_timer(0.01, self.tick)

    def tick(self):
        self.pub.publish(Int32(data=self.k))
        self.k += 1


spin(Talker, args=sys.argv)
'''
LISTENER = '''
import sys, time
from rclpy.node import Node
from std_msgs.msg import Int32
from aeroservo_sim.nodes.spin import spin


class Listener(Node):
    def __init__(self):
        super().__init__('listener')
        self.n = 0
        self.create_subscription(Int32, 'chatter', self.on_message, 10)
        self.create_timer(0.1, lambda: print(self.n, flush=True))

    def on_message(self, msg):
        self.n += 1


spin(Listener, args=sys.argv)
'''

#: (discovery, FASTDDS_BUILTIN_TRANSPORTS, connects across the link)
DISCOVERY = [('static_peers', 'UDPv4', True),            # the recommended setting
             ('static_peers', None, True),               # Fast DDS's default transports
             ('localhost_static_peers', 'UDPv4', True),  # this host and the named peer only
             ('multicast', None, True),                  # the ROS default: SUBNET
             ('localhost', None, False)]                 # this host only


def _received(proc):
    out = proc.stdout().split()
    return int(out[-1]) if out else 0


@pytest.mark.parametrize('link', ['emulated', 'veth'])
def test_discovery_settings_across_the_link(hil, tmp_path, link):
    # one talker on the plant computer and one listener on the controller computer per
    # setting, each pair on its own domain, all at once over the same link
    with HilBench(link) as bench, contextlib.ExitStack() as domains:
        pairs = []
        for i, (discovery, transports, connects) in enumerate(DISCOVERY):
            domain = domains.enter_context(isolated_domain())
            log = tmp_path / f'{i}_{discovery}'
            env = {side: bench.env(side, domain, log, discovery=discovery,
                                   transports=transports) for side in bench.SIDES}
            bench.process('plant', python_cmd(code=TALKER), env['plant'], log, 'talker')
            listener = bench.process('controller', python_cmd(code=LISTENER),
                                     env['controller'], log, 'listener')
            pairs.append((discovery, transports, connects, listener))
        t0 = time.monotonic()
        connected = {}

        def positives_connected():
            for discovery, transports, connects, listener in pairs:
                if listener not in connected and _received(listener) > 0:
                    connected[listener] = time.monotonic() - t0
            return all(lst in connected for *_, c, lst in pairs if c)
        assert wait_for(positives_connected, 3 * STALL, 0.1), \
            [(d, t, _received(lst)) for d, t, _, lst in pairs]
        # the negative case has twice as long as the slowest positive one, and 5 s at least
        time.sleep(max(0.0, t0 + max(5.0, 2 * max(connected.values())) - time.monotonic()))
        for discovery, transports, connects, listener in pairs:
            assert (_received(listener) > 0) == connects, (discovery, transports,
                                                          listener.logs())
        if link == 'emulated':
            # with the default transports (UDPv4 + shared memory) the two namespaces still
            # talk only through the link: a partition stops the traffic, healing resumes it
            listener = pairs[1][3]
            bench.partition()
            time.sleep(0.5)                              # what was in flight
            during = _received(listener)
            time.sleep(1.0)
            assert _received(listener) == during, 'traffic bypassed the partitioned link'
            bench.heal()
            assert wait_for(lambda: _received(listener) > during + 20, STALL, 0.1)


# -- 2. lockstep across the link ----------------------------------------------------------------

def test_lockstep_across_a_lossy_slow_link_is_bit_identical(hil, domain, tmp_path, conner):
    from aeroservo_sim.engine.controllers import GainController
    from aeroservo_sim.engine.simulate import simulate
    T = 0.5
    gain = tmp_path / 'gain.yaml'
    gain.write_text(f'type: gain\nG: {G}\n')
    with HilBench(seed=17) as bench:
        bench.impair(delay=0.002, jitter=0.001, loss=0.05)      # each way
        at_plant = bench.monitor('plant', domain, tmp_path, arrays=['state', 'actuator_command'],
                                 status=['plant_status'], graph=GRAPH, name='plant_monitor')
        at_controller = bench.monitor('controller', domain, tmp_path, arrays=['sensors'],
                                      graph=['/sensors'], name='controller_monitor')
        p, c = start_graph(bench, domain, tmp_path,
                           # a held command (a timeout) would end the bit identity: the
                           # resends recover the losses, so the timeout is only a last resort
                           dict(model=CONNER, mode='lockstep', duration=T,
                                start_paused='true', publish_state='true',
                                lockstep_reliability='best_effort', status_period=0.1,
                                command_timeout=30.0, max_timeouts=0),
                           dict(controller=gain))
        wait_connected(at_plant, [p, c], sensor_readers=2)
        # ... and the controller computer's monitor knows the plant's sensors writer too (the
        # plant knowing the reader is not enough: over the lossy link the reader's side of
        # discovery can come later, and it drops what arrives before; seen: steps 0-354)
        assert wait_for(lambda: at_controller.count('pub', '/sensors') >= 1, STALL), \
            at_controller.logs()
        assert wait_for(lambda: at_plant.count('sub', '/state') >= 1, STALL)
        at_plant.pause(False)
        t_run = time.monotonic()
        assert wait_progress(lambda: at_plant.last().get('steps'), lambda: not p.alive,
                             STALL), p.logs() + c.logs()
        t_run = time.monotonic() - t_run
        assert p.returncode == 0, p.logs()
        # the monitors may still be taking the backlog
        wait_progress(lambda: len(at_plant.poll().arrays['state']), lambda: False, 1.0)
        at_plant.stop()
        at_controller.stop()
        link = bench.stats()
    offline = simulate(conner, 17.447, T, DT, initial={'alpha': 0.01},
                       controller=GainController(G))
    last = at_plant.status[-1]
    assert last['state'] == 'finished' and last['steps'] == offline.steps
    assert last['timeouts'] == 0
    # the faults happened, both ways, and were recovered by resends
    assert link['ab']['dropped'] > 0 and link['ba']['dropped'] > 0, link
    assert last['resends'] > 0
    # the final state and every state the plant computer recorded, in order: bit for bit
    states = [decode_array(raw)[0] for _, raw in at_plant.arrays['state']]
    np.testing.assert_array_equal(states[-1], offline.x[-1])
    k = 0
    for x in states:
        while k < len(offline.x) and not np.array_equal(offline.x[k], x):
            k += 1
        assert k < len(offline.x), 'a recorded state is not the offline run'
    assert len(states) >= 0.95 * (offline.steps + 1)      # best effort, also locally
    # the sensors that reached the controller computer across the lossy link, and the
    # commands that came back, are the offline run's of the same step, bit for bit
    ks, ys = samples(at_controller.arrays['sensors'], decode_array)
    # (a best-effort monitor behind a 5 % lossy link on a loaded machine: half at least, so
    # that the comparison below is not vacuous)
    assert len(ks) >= 0.5 * (offline.steps + 1)
    np.testing.assert_array_equal(ys, offline.y[ks])
    kc, us = samples(at_plant.arrays['actuator_command'], decode_array)
    print(f'\nlockstep across the link: {offline.steps} steps in {t_run:.1f} s, '
          f'{last["resends"]} resends, {last["duplicates"]} duplicates; frames lost '
          f'{link["ab"]["dropped"]} of {link["ab"]["dropped"] + link["ab"]["forwarded"]} '
          f'plant->controller, {link["ba"]["dropped"]} of '
          f'{link["ba"]["dropped"] + link["ba"]["forwarded"]} back; received bit-identical: '
          f'{len(states)} states, {len(ks)} sensors at the controller, {len(kc)} commands')
    used = kc < offline.steps       # (the answer to the final sensors is never applied)
    assert np.count_nonzero(used) >= 0.9 * offline.steps
    np.testing.assert_array_equal(us[used, 0], offline.u[kc[used], 0])


# -- 3. realtime: loop delay and the flutter boundary ---------------------------------------------

def _linear_actuated(tmp_path):
    """The actuated airfoil with a negligible freeplay: the linear closed loop of the
    analysis in the time domain (as test_closed_loop's tiny_freeplay).
    """
    text = open(ACTUATED).read()
    assert 'delta0: radians(2.12)' in text
    path = tmp_path / 'actuated_linear.yaml'
    path.write_text(text.replace('delta0: radians(2.12)', 'delta0: 1.0e-7'))
    return str(path)


def _flutter_cli(model, delays):
    out = subprocess.run([sys.executable, '-m', 'aeroservo_sim.cli', 'flutter', '--model',
                          model, '--controller', LQG, '--delays',
                          ','.join(map(str, delays)), '--speeds', '1:45:89', '--json'],
                         capture_output=True, text=True, cwd=ROOT, timeout=300,
                         env=dict(os.environ, PYTHONPATH=ROOT))
    assert out.returncode == 0, out.stderr
    return {row['delay_steps']: row for row in json.loads(out.stdout)['delays']}


def _phase_age(sts, start, stop):
    """The plant's command age over a stretch of sim time: median of the per-status means."""
    means = [s['command_age_mean'] for s in sts if start <= s['sim_time'] <= stop
             and s['command_age_mean'] is not None and s['state'] == 'running']
    assert len(means) >= 3, sts
    return float(np.median(means)), max(s['command_age_max'] for s in sts
                                        if start <= s['sim_time'] <= stop
                                        and s['command_age_max'] is not None)


def test_realtime_loop_delay_sets_the_flutter_boundary(hil, domain, tmp_path):
    # The LQG law of examples/design_flutter_suppression.py at 26 m/s, above the open-loop
    # flutter speed (23.8 m/s). The analysis (closed_loop_eigenvalues, linear airfoil) at
    # 26 m/s: stable with a loop delay of up to 6 steps, unstable from 7 on (a ~50 Hz
    # controller mode). Over a 1 ms link (each way) the loop delay is ~3 steps (the round trip
    # and under a step of processing: DDS, emulator, control law) and stable (boundary
    # 31.1 m/s); over a 4.5 ms link it is ~10 and unstable at every speed. One run: the link
    # slows down mid-run, as a real one may.
    from aeroservo_sim.analysis.closedloop import closed_loop_eigenvalues
    from aeroservo_sim.engine.controllers import load_controller
    from aeroservo_sim.model.schema import load_model
    U, slow_at = 26.0, 2.5
    fast, slow = 0.001, 0.0045                 # one-way delays [s]
    model_file = _linear_actuated(tmp_path)
    model = load_model(model_file)
    law = load_controller(LQG, len(model.outputs), len(model.inputs), DT)

    def root(d):
        z = closed_loop_eigenvalues(model, U, DT, law, delay_steps=d)
        z = z[np.argmax(np.abs(z))]
        return np.log(np.abs(z)) / DT, abs(np.angle(z)) / (2 * np.pi * DT)

    with HilBench(seed=3) as bench:
        bench.impair(delay=fast)
        mon = bench.monitor('plant', domain, tmp_path, arrays=['sensors'],
                            status=['plant_status'], graph=GRAPH)
        p, c = start_graph(bench, domain, tmp_path,
                           dict(model=model_file, mode='realtime', speed=U,
                                start_paused='true', status_period=0.1,
                                realtime_priority=LOOP_PRIORITY),
                           dict(controller=LQG, mode='realtime',
                                realtime_priority=LOOP_PRIORITY))
        wait_connected(mon, [p, c], sensor_readers=2)
        mon.pause(False)

        def steps():
            return mon.last().get('steps')

        def running():
            return mon.last()['state'] == 'running'
        # commands applied (the loop is closed), then the fast stretch
        assert wait_progress(steps, lambda: mon.last().get('command_age') is not None,
                             STALL), p.logs() + c.logs()
        assert wait_progress(steps, lambda: mon.last()['sim_time'] >= slow_at or not running(),
                             STALL)
        fast_end = mon.last()['sim_time']
        age_fast, _ = _phase_age(mon.status, 0.3, fast_end)
        link = bench.stats()
        if root(round(age_fast) + 2)[0] >= 0:
            # the machine's own lag (DDS, Python, scheduling) puts the fast loop within 2
            # steps of the limit, where a loaded loop's jitter decides, not its median (docs/
            # hil_across_hosts.md): not a fault of this code, and the comparison with a
            # constant-delay analysis is void (seen once on a CI machine: 7.4 steps, 2-3 here)
            mon.stop()
            pytest.skip(f'this machine is too slow for the experiment: its loop delay over '
                        f'a {1e3 * fast:g} ms link is {age_fast:.1f} steps (the round trip: '
                        f'{2 * fast / DT:g}; the emulated link lagged '
                        f'{1e3 * link["mean_lag_s"]:.2f} ms on average), within 2 steps of '
                        f'the analysis\' limit at {U} m/s (unstable from 7 steps on)')
        assert running(), (mon.last(), p.logs())      # the stable loop ran on
        bench.impair(delay=slow)
        switched = mon.last()['sim_time']
        # unstable: the plant diverges and stops (offline with the same delay: in 3 s)
        assert wait_progress(steps, lambda: not running() or
                             mon.last()['sim_time'] > switched + 10.0, STALL)
        mon.stop()
        sts = mon.status
    end = sts[-1]
    assert end['state'] == 'diverged', (end, p.logs())
    # the measured loop delays: never shorter than the link's round trip, and the slow
    # link's longer round trip is added whole (the machine's own lag is there in both)
    age_fast, max_fast = _phase_age(sts, 0.3, switched)
    age_slow, _ = _phase_age(sts, switched + 0.2, end['sim_time'])
    for age, one_way in ((age_fast, fast), (age_slow, slow)):
        assert age >= 2 * one_way / DT - 0.5, (age, one_way, link)
    assert age_slow - age_fast == pytest.approx(2 * (slow - fast) / DT, abs=2.5), \
        (age_fast, age_slow, link)
    d_fast, d_slow = round(age_fast), round(age_slow)
    # what the analysis predicts for those delays: the user's command line gives the
    # boundary (the slow loop has none: unstable at every speed) ...
    rows = _flutter_cli(model_file, [d_fast, d_slow])
    assert not rows[d_fast]['unstable_at_lowest_speed'], rows
    assert rows[d_slow]['unstable_at_lowest_speed'], rows
    # ... and the least-damped closed-loop root at U: stable with the fast loop's delay,
    # unstable with the slow one's
    sigma_a, f_a = root(d_fast)
    sigma_b, f_b = root(d_slow)
    assert sigma_a < 0 < sigma_b, (sigma_a, sigma_b)
    # and the run did it: the flutter mode decayed over the fast link, at the rate and
    # frequency of that root
    k, y = samples(mon.arrays['sensors'], decode_array)
    names = [o.name for o in model.outputs]
    alpha, delta = names.index('alpha'), names.index('delta')
    k_switch = int(round(switched / DT))
    ka, ya = window(k, y, 300, k_switch)
    rate_a = growth_rate(*envelope(ka, ya[:, alpha], 100), DT)
    assert rate_a < 0 and rate_a == pytest.approx(sigma_a, rel=0.5), (rate_a, sigma_a)
    assert oscillation_frequency(ka, ya[:, alpha], DT) == pytest.approx(f_a, rel=0.1)
    # over the slow link the controller mode grew, at the analysis' rate and frequency,
    # until the servo's rate limit (then the flutter mode took over and diverged)
    kb, yb = window(k, y, k_switch, k_switch + 1000)
    centres, peaks = envelope(kb, yb[:, delta], 20)
    saturation = law.rate_limit / (2 * np.pi * f_b)
    low, high = 3 * np.median(peaks[:5]), 0.3 * saturation
    rate_b = growth_rate(centres, peaks, DT, low, high)
    assert rate_b == pytest.approx(sigma_b, rel=0.5), (rate_b, sigma_b)
    rising = (centres >= centres[np.argmax(peaks >= low)]) & (peaks <= high)
    k_rise = window(kb, yb, centres[rising][0] - 10, centres[rising][-1] + 10)
    # (the delay of a realtime loop jitters by a step or so on a loaded machine, and the
    # controller mode's frequency moves with it: the band of the analysis within one step)
    f_band = [root(d)[1] for d in (d_slow - 1, d_slow, d_slow + 1)]
    f_rise = oscillation_frequency(k_rise[0], k_rise[1][:, delta], DT)
    assert 0.9 * min(f_band) <= f_rise <= 1.1 * max(f_band), (f_rise, f_band)
    print(f'\nloop delay {age_fast:.2f} steps (max {max_fast}) over {1e3 * fast:g} ms, '
          f'{age_slow:.2f} over {1e3 * slow:g} ms; flutter boundary with {d_fast} steps: '
          f'{rows[d_fast]["flutter_speed"]} m/s, with {d_slow}: unstable at every speed '
          f'({rows[d_slow]["flutter_frequency"]:.1f} Hz); at {U} m/s decay {rate_a:.2f}/s '
          f'(analysis {sigma_a:.2f}/s, {f_a:.2f} Hz), growth {rate_b:.1f}/s (analysis '
          f'{sigma_b:.1f}/s, {f_b:.1f} Hz)')


# -- 4. partition in realtime ---------------------------------------------------------------------

def test_realtime_partition_uses_safe_command_and_recovers(hil, domain, tmp_path, gain_file):
    outage = 3.0
    with HilBench(seed=4) as bench:
        bench.impair(delay=0.0005)
        mon = bench.monitor('plant', domain, tmp_path, status=['plant_status'], graph=GRAPH)
        p, c = start_graph(bench, domain, tmp_path,
                           dict(model=CONNER, mode='realtime', start_paused='true',
                                status_period=0.1, stale_command_timeout=0.05,
                                realtime_priority=LOOP_PRIORITY),
                           dict(controller=gain_file, mode='realtime',
                                realtime_priority=LOOP_PRIORITY))
        wait_connected(mon, [p, c])
        mon.pause(False)

        def steps():
            return mon.last().get('steps')
        assert wait_progress(steps, lambda: mon.last().get('command_age') is not None,
                             STALL), p.logs() + c.logs()
        assert wait_progress(steps, lambda: mon.last()['sim_time'] > 1.0, STALL)
        before = mon.last()
        assert before['stale'] == 0 and not before['command_stale']
        bench.partition()
        cut, t_cut = len(mon.status), time.monotonic()
        diag_cut = len(mon.poll().diagnostics)
        assert wait_progress(steps, lambda: mon.last()['command_stale'], STALL)
        t_stale = time.monotonic() - t_cut
        while time.monotonic() - t_cut < outage:
            time.sleep(0.05)
        during = mon.poll().status[cut:]
        diag_during = mon.diagnostics[diag_cut:]
        bench.heal()
        t_heal = time.monotonic()
        assert wait_progress(steps, lambda: not mon.last()['command_stale'] and
                             mon.last()['command_age'] is not None, STALL), p.logs()
        t_heal = time.monotonic() - t_heal
        recovered = len(mon.status)
        assert wait_progress(steps, lambda: len(mon.poll().status) >= recovered + 10, STALL)
        after = mon.status[recovered + 1:]
        diag_after = mon.diagnostics[-5:]
        assert p.alive and c.alive
    # during the outage: the policy acted once (counted) and the status said so the whole
    # time, while the plant ran on with sim time locked to the wall clock
    stale_part = [s for s in during if s['command_stale']]
    assert len(stale_part) >= 0.8 * (len(during) - 2), during
    assert all(s['state'] == 'running' and s['command_age'] is None for s in stale_part)
    assert during[-1]['stale'] == 1
    advanced = during[-1]['sim_time'] - during[0]['sim_time']
    assert advanced >= 0.8 * (outage - 0.5), during
    assert during[-1]['missed'] == before['missed']
    # after it: the controller's commands are used again, as young as before the outage
    assert all(not s['command_stale'] and s['stale'] == 1 for s in after)
    ages = [s['command_age_mean'] for s in after if s['command_age_mean'] is not None]
    assert len(ages) >= 0.8 * len(after) and np.median(ages) <= before['command_age_max'] + 3
    log = p.stderr()
    assert 'using safe_command' in log and 'commands again' in log
    print(f'\npartition of {outage} s: stale reported {t_stale:.2f} s after the cut, sim time '
          f'advanced {advanced:.2f} s during it, commands used again {t_heal:.2f} s after '
          f'the heal (status every 0.1 s); command age before {before["command_age_mean"]}, '
          f'after (median) {np.median(ages):.2f} steps')
    # /diagnostics says so too: WARN with the reason during the outage, OK after it
    warned = [d for d in diag_during if d['diag'] == 1 and 'stale' in d['message']]
    assert len(warned) >= 0.8 * (len(diag_during) - 2), diag_during
    assert diag_after and all(d['diag'] == 0 for d in diag_after), diag_after


@pytest.fixture(scope='module')
def gain_file(tmp_path_factory):
    path = tmp_path_factory.mktemp('ctrl') / 'gain.yaml'
    path.write_text(f'type: gain\nG: {G}\n')
    return str(path)


def test_namespaces_of_a_killed_run_are_swept(hil):
    # a namespace with our prefix whose making process is gone (a SIGKILLed test run) is
    # removed at the next start; one of a live process (a parallel run) is left alone
    from aeroservo_sim.testing.netns import PREFIX, sweep_stale
    dead = 4194303                      # above any pid in use (pid_max is at most 2^22)
    names = [f'{PREFIX}{dead}-0-plant', f'{PREFIX}{os.getpid()}-999-plant']
    for name in names:
        subprocess.run(['ip', 'netns', 'add', name], check=True)
    try:
        removed = sweep_stale()
        listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
        assert names[0] in removed and names[0] not in listed
        assert names[1] not in removed and names[1] in listed
    finally:
        for name in names:
            subprocess.run(['ip', 'netns', 'del', name], capture_output=True)
