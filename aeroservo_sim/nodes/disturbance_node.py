"""disturbance_node: gusts and pilot commands from the core's disturbance models, on sim time.

On every ``/clock`` message (the plant's sim time in lockstep and freerun mode; with
``use_sim_time`` false and a realtime plant, a wall-clock timer at ``rate``) it evaluates the
configured disturbances at that time and publishes ``gust`` = [w, w_dot, w_ddot] and
``pilot_command`` (one value per plant input). The ``~/fire_gust`` service fires a 1-cosine gust
now, with the ``gust_amplitude`` and ``gust_length`` parameters.
"""
import json

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from ..disturbances import OneMinusCosineGust, PilotInput, Turbulence
from ..errors import InputError
from . import qos
from .rosutil import declare, make_array, run_node

__all__ = ['DisturbanceNode', 'main']


class DisturbanceNode(Node):
    """Publishes disturbance inputs for the plant."""

    def __init__(self, **kwargs):
        super().__init__('disturbance_node', **kwargs)
        p = {}
        p['speed'] = declare(self, 'speed', 17.447, 'airspeed [m/s] (turns gust length into '
                             'time)', range=(0.1, 500.0))
        p['gust_amplitude'] = declare(self, 'gust_amplitude', 0.0,
                                      'peak of the 1-cosine gust [m/s] (0: none)',
                                      range=(-100.0, 100.0))
        p['gust_length'] = declare(self, 'gust_length', 6.35,
                                   'gust length [m] (6.35 m = 25 semichords of the Conner '
                                   'airfoil)', range=(1e-3, 1e4))
        p['gust_delay'] = declare(self, 'gust_delay', 1.0, 'sim time of the gust start [s]',
                                  range=(0.0, 1e6))
        p['turbulence'] = declare(self, 'turbulence', 'none', 'none | dryden | von_karman')
        p['turbulence_intensity'] = declare(self, 'turbulence_intensity', 0.1,
                                            'RMS gust velocity [m/s]', range=(0.0, 100.0))
        p['turbulence_scale'] = declare(self, 'turbulence_scale', 50.0,
                                        'turbulence scale length [m]', range=(0.01, 1e5))
        p['seed'] = declare(self, 'seed', 0, 'random seed of the turbulence', integer=True,
                            range=(0, 2 ** 31 - 1))
        p['pilot_shape'] = declare(self, 'pilot_shape', 'none',
                                   'none | step | doublet | sine | chirp | one_cycle')
        p['pilot_channel'] = declare(self, 'pilot_channel', 0, 'index of the plant input',
                                     integer=True, range=(0, 63))
        p['pilot_amplitude'] = declare(self, 'pilot_amplitude', 0.0,
                                       'in the channel unit', range=(-1e6, 1e6))
        p['pilot_start'] = declare(self, 'pilot_start', 0.0, 'start time [s]', range=(0.0, 1e6))
        p['pilot_duration'] = declare(self, 'pilot_duration', 1.0, '[s]', range=(0.0, 1e6))
        p['pilot_frequency'] = declare(self, 'pilot_frequency', 1.0, '[Hz]', range=(0.0, 1e4))
        p['pilot_frequency_end'] = declare(self, 'pilot_frequency_end', 10.0, 'chirp end [Hz]',
                                           range=(0.0, 1e4))
        p['dt'] = declare(self, 'dt', 0.001, 'turbulence sample time [s]', read_only=True,
                          range=(1e-5, 0.1))
        p['rate'] = declare(self, 'rate', 1000.0,
                            'publish rate [Hz] when there is no /clock', range=(1.0, 1e5))
        for topic, default in (('gust_topic', 'gust'), ('pilot_topic', 'pilot_command'),
                               ('info_topic', 'plant_info')):
            p[topic] = declare(self, topic, default, f'topic name ({default})', read_only=True)
        self.params = p
        self.n_inputs = None
        self.gusts = []
        if p['gust_amplitude']:
            self.gusts.append(OneMinusCosineGust(p['gust_amplitude'], p['gust_length'],
                                                 p['speed'], p['gust_delay']))
        if p['turbulence'] != 'none':
            try:
                self.gusts.append(Turbulence(p['turbulence'], p['turbulence_intensity'],
                                             p['turbulence_scale'], p['speed'], p['dt'],
                                             p['seed']))
            except ValueError as exc:
                raise InputError(str(exc), 'disturbance_node', 'turbulence') from None
        self.pilot = None
        if p['pilot_shape'] != 'none':
            try:
                self.pilot = PilotInput('channel', p['pilot_shape'], p['pilot_amplitude'],
                                        p['pilot_start'], p['pilot_duration'],
                                        p['pilot_frequency'], p['pilot_frequency_end'])
            except ValueError as exc:
                raise InputError(str(exc), 'disturbance_node', 'pilot_shape') from None
        self.t = 0.0
        self.pub_gust = self.create_publisher(Float64MultiArray, p['gust_topic'], qos.COMMAND)
        self.pub_pilot = self.create_publisher(Float64MultiArray, p['pilot_topic'], qos.COMMAND)
        self.create_subscription(Clock, '/clock', self._on_clock, qos.CLOCK)
        self.create_subscription(String, p['info_topic'], self._on_info, qos.METADATA)
        self.create_service(Trigger, '~/fire_gust', self._srv_fire)
        self._gust_msg = make_array(np.zeros(3), ['w', 'w_dot', 'w_ddot'])
        self._seen_clock = False
        # on sim time the disturbances follow /clock only: before the first /clock, sim time
        # is 0 and does not run on with the wall clock
        self._wall = (None if self.get_parameter('use_sim_time').value
                      else self.create_timer(1.0 / p['rate'], self._on_wall))

    def _on_info(self, msg):
        try:
            self.n_inputs = len(json.loads(msg.data)['inputs'])
        except (ValueError, KeyError, TypeError):
            self.get_logger().error('unusable plant_info message')

    def _on_clock(self, msg):
        self._seen_clock = True
        self.publish_at(msg.clock.sec + 1e-9 * msg.clock.nanosec)

    def _on_wall(self):
        if self._seen_clock:
            self._wall.cancel()
            return
        self.publish_at(self.t + 1.0 / self.params['rate'])

    def publish_at(self, t):
        """Evaluate and publish the disturbances at sim time t [s]."""
        self.t = t
        if self.gusts:
            total = np.zeros(3)
            for g in self.gusts:
                total += np.array([float(np.asarray(v)) for v in g.sample(t)])
            self._gust_msg.data = total.tolist()
            self.pub_gust.publish(self._gust_msg)
        if self.pilot is not None and self.n_inputs:
            u = np.zeros(self.n_inputs)
            if self.params['pilot_channel'] < self.n_inputs:
                u[self.params['pilot_channel']] = float(self.pilot.sample(t))
            self.pub_pilot.publish(make_array(u, [f'u{i}' for i in range(self.n_inputs)]))

    def _srv_fire(self, request, response):
        p = self.params
        amplitude = p['gust_amplitude'] or 1.0
        self.gusts.append(OneMinusCosineGust(amplitude, p['gust_length'], p['speed'], self.t))
        response.success = True
        response.message = (f'1-cosine gust of {amplitude} m/s over {p["gust_length"]} m at '
                            f't = {self.t:.4f} s')
        return response


def main(args=None):
    run_node(DisturbanceNode, args)


if __name__ == '__main__':
    main()
