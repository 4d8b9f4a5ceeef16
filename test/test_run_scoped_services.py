"""Only the run's own clients steer it (issue 27 item 2): the services that steer a run are
named by the run (``plant_node/run_<id>/pause``, :mod:`aeroservo_sim.nodes.run_services`), the
plain ones refuse in a run whose ``run_id`` was given (counted and named in the status), and
the graph verbs choose the run by its id. Two plants of two runs on one domain and one
namespace, over real DDS.
"""
import os

import pytest

pytest.importorskip('rclpy', reason='needs ROS 2 (rclpy)')
pytestmark = pytest.mark.ros

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter, parameter_value_to_python
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from aeroservo_sim.nodes import qos
from aeroservo_sim.nodes.run_services import run_scope, run_service
from aeroservo_sim.testing import CONNER, python_cmd, wait_for
from aeroservo_sim.testing.ros import Probe, graph_cli, ros_process, statuses

A, B = 'aaaa11112222', 'bbbb33334444'
NS = 'bench'


def test_run_scope_names():
    assert run_scope('cb013b751ba4') == 'run_cb013b751ba4'      # a token may not start 0-9
    assert run_scope('bench-a.1') == 'run_bench_a_1'
    assert run_service('/w/plant_node', 'x1', 'pause') == '/w/plant_node/run_x1/pause'


def _node(node, domain, tmp_path, run_id, **params):
    args = ['--ros-args', '-r', f'__ns:=/{NS}', '-p', f'run_id:={run_id}']
    for key, value in params.items():
        args += ['-p', f'{key}:={value}']
    return ros_process(python_cmd(module=f'aeroservo_sim.nodes.{node}', args=args),
                       domain, tmp_path, name=f'{node}_{run_id}')


def _plant(domain, tmp_path, run_id):
    """A plant of run ``run_id`` in /bench: realtime at 100 Hz without a controller (the
    command held), light on a loaded machine; its status every 0.2 s.
    """
    return _node('plant_node', domain, tmp_path, run_id, model=CONNER, mode='realtime',
                 dt=0.01, status_period=0.2,
                 database=os.path.join(str(tmp_path), f'{run_id}.npz'))


@pytest.mark.process
def test_two_runs_in_one_namespace_are_steered_apart(ros_domain, tmp_path):
    def verb(*args):
        p = graph_cli(ros_domain, tmp_path, *args, '--namespace', NS)
        return p.returncode, p.stdout.strip(), p.stderr.strip()

    plant = f'/{NS}/plant_node'
    with Probe(ros_domain, name='foreign') as probe:
        received = probe.subscribe(String, f'/{NS}/plant_status', qos.STATUS)

        def of(run_id, since=0):
            return [s for s in statuses(list(received)[since:]) if s.get('run_id') == run_id]

        def speed(run_id):
            response = probe.call(GetParameters, run_service(plant, run_id, 'get_parameters'),
                                  GetParameters.Request(names=['speed']), timeout=20.0,
                                  resend=2.0)
            return parameter_value_to_python(response.values[0])

        with _plant(ros_domain, tmp_path, A) as pa, _plant(ros_domain, tmp_path, B) as pb:
            assert wait_for(lambda: of(A) and of(B), 60.0), pa.logs() + pb.logs()

            # no run chosen, two runs there: refused, naming both (exit 1, one line)
            code, out, err = verb('pause')
            assert code == 1 and A in err and B in err and '--run-id' in err, (out, err)
            assert len(err.splitlines()) == 1, err

            # run A's id: A pauses, B steps on (as both plants report it)
            code, out, err = verb('pause', '--run-id', A)
            assert code == 0 and out.startswith('paused at step'), (out, err)
            mark = len(received)

            def apart():
                a, b = of(A, mark), of(B, mark)
                return (len(a) >= 3 and all(s['state'] == 'paused' for s in a)
                        and len({s['steps'] for s in a}) == 1
                        and len(b) >= 3 and all(s['state'] == 'running' for s in b)
                        and b[-1]['steps'] > b[0]['steps'])
            assert wait_for(apart, 30.0), (of(A, mark)[-3:], of(B, mark)[-3:])

            # a foreign node's call of the plain service: refused, naming the run's service
            response = probe.call(SetBool, f'{plant}/pause', SetBool.Request(data=False),
                                  timeout=20.0, resend=2.0)
            assert not response.success and 'refused' in response.message, response.message
            assert any(f'{plant}/run_{r}/pause' in response.message for r in (A, B))
            # ... counted and named in the plant's status; A is still paused
            mark = len(received)
            assert wait_for(lambda: any(s['refused_calls'].get(f'{plant}/pause', 0) >= 1
                                        for s in of(A, mark) + of(B, mark)), 20.0)
            assert all(s['state'] == 'paused' for s in of(A, mark))
            # ... and so is a lifecycle transition asked of a run's plain plant
            deactivate = ChangeState.Request()
            deactivate.transition.id = Transition.TRANSITION_DEACTIVATE
            assert not probe.call(ChangeState, f'{plant}/change_state', deactivate,
                                  timeout=20.0, resend=2.0).success
            mark = len(received)

            def b_runs_on():
                b = of(B, mark)
                return (len(b) >= 2 and all(s['state'] == 'running' for s in b)
                        and b[-1]['steps'] > b[0]['steps'])
            assert wait_for(lambda: any(s['refused_calls'].get(f'{plant}/change_state', 0)
                                        for s in of(A, mark) + of(B, mark)), 20.0)
            assert wait_for(b_runs_on, 20.0), of(B, mark)[-3:]

            # a foreign node sets B's speed under B's name: A's does not change
            before = speed(A)
            ok = probe.call(SetParameters, run_service(plant, B, 'set_parameters'),
                            SetParameters.Request(parameters=[
                                Parameter('speed', value=20.0).to_parameter_msg()]),
                            timeout=20.0, resend=2.0).results[0]
            assert ok.successful, ok.reason
            assert speed(B) == 20.0 and speed(A) == before != 20.0
            # ... and the plain parameter service refuses a set (and still reads)
            plain = probe.call(SetParameters, f'{plant}/set_parameters',
                               SetParameters.Request(parameters=[
                                   Parameter('speed', value=7.0).to_parameter_msg()]),
                               timeout=20.0, resend=2.0).results[0]
            assert not plain.successful and 'refused' in plain.reason, plain.reason
            assert speed(A) == before and speed(B) == 20.0
            # the verbs read the chosen run's parameter
            code, out, err = verb('param', 'get', 'plant_node', 'speed', '--run-id', A)
            assert code == 0 and float(out) == before, (out, err)
            assert pa.alive and pb.alive


@pytest.mark.process
def test_the_controller_and_disturbance_services_are_named_by_the_run(ros_domain, tmp_path):
    """Given its run, a node refuses the plain service and serves the run-scoped one; its
    parameters (read-only all) keep rclpy's services.
    """
    with Probe(ros_domain, name='foreign') as probe, \
            _node('controller_node', ros_domain, tmp_path, A, mode='realtime') as ctrl, \
            _node('disturbance_node', ros_domain, tmp_path, A, dt=0.01) as dist:
        for node, service in (('controller_node', 'reset'), ('disturbance_node', 'fire_gust')):
            path = f'/{NS}/{node}'
            plain = probe.call(Trigger, f'{path}/{service}', timeout=30.0, resend=2.0)
            assert not plain.success and run_service(path, A, service) in plain.message, \
                plain.message + ctrl.logs() + dist.logs()
            scoped = probe.call(Trigger, run_service(path, A, service), timeout=30.0,
                                resend=2.0)     # (a lost first answer: sent again)
            assert scoped.success, scoped.message
            got = probe.call(GetParameters, f'{path}/get_parameters',
                             GetParameters.Request(names=['run_id']), timeout=30.0, resend=2.0)
            assert parameter_value_to_python(got.values[0]) == A
