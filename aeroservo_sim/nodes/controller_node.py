"""controller_node: answers every sensor message with an actuator command.

The control law is any :mod:`aeroservo_sim.controllers` controller: ``zero``, a controller
YAML file (static gain matrix G or discrete state-space Ac, Bc, Cc, Dc), or a user class named
``module:Class``. The sensor and command sizes and dt come from the plant's latched
``plant_info`` topic, so the controller is built when the plant is seen.
The controller's time is ``k * dt`` for the k-th sensor message since start or reset, which
in lockstep is exactly the plant's sim time.
"""
import json
import math

import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from ..controllers import load_controller
from ..errors import InputError
from . import qos
from .rosutil import array_view_from_msg, declare, make_array, run_node

__all__ = ['ControllerNode', 'main']


class ControllerNode(Node):
    """Closes the loop over topics."""

    def __init__(self, **kwargs):
        super().__init__('controller_node', **kwargs)
        p = {}
        p['controller'] = declare(self, 'controller', 'zero',
                                  "control law: 'zero', a controller YAML file, or "
                                  "'module:Class'", read_only=True)
        p['mode'] = declare(self, 'mode', 'lockstep',
                            'QoS to match the plant: realtime | lockstep | freerun',
                            read_only=True)
        for topic, default in (('sensors_topic', 'sensors'), ('info_topic', 'plant_info'),
                               ('command_topic', 'actuator_command')):
            p[topic] = declare(self, topic, default, f'topic name ({default})', read_only=True)
        self.params = p
        self.controller = None
        self.info = None
        self.k = 0
        self.rejected = 0
        self.pub = self.create_publisher(Float64MultiArray, p['command_topic'],
                                         qos.for_mode(p['mode'], 'command'))
        self.create_subscription(String, p['info_topic'], self._on_info, qos.METADATA)
        self.create_subscription(Float64MultiArray, p['sensors_topic'], self._on_sensors,
                                 qos.for_mode(p['mode'], 'measurement'))
        self.create_service(Trigger, '~/reset', self._srv_reset)

    def _on_info(self, msg):
        try:
            info = json.loads(msg.data)
            n_y, n_u, dt = len(info['sensors']), len(info['inputs']), float(info['dt'])
        except (ValueError, KeyError, TypeError) as exc:
            self.get_logger().error(f'unusable plant_info message: {exc}')
            return
        if self.info is not None and (n_y, n_u, dt) == self._shape:
            return
        try:
            self.controller = load_controller(self.params['controller'], n_y, n_u, dt)
        except InputError as exc:
            self.get_logger().error(f'cannot build the controller: {exc}')
            self.exit_code = 2
            self.context.try_shutdown()
            return
        self.controller.reset()
        self.info, self._shape, self.dt = info, (n_y, n_u, dt), dt
        self._msg = make_array(np.zeros(n_u), [i['name'] for i in info['inputs']])
        self.get_logger().info(f'controller {self.params["controller"]!r}: {n_y} sensors -> '
                               f'{n_u} command(s), dt = {dt} s')

    def _on_sensors(self, msg):
        if self.controller is None:
            return
        y = array_view_from_msg(msg, self._shape[0])   # no copy: rclpy does not reuse msg
        if y is None:
            self.rejected += 1
            self.get_logger().warning(f'rejected a sensor message of {len(msg.data)} values',
                                      throttle_duration_sec=1.0)
            return
        try:
            u = np.asarray(self.controller.step(self.k * self.dt, y), float).reshape(-1)
        except Exception as exc:  # a user's control law must not take the node down
            self.get_logger().error(f'controller step failed: {exc!r}',
                                    throttle_duration_sec=1.0)
            return
        self.k += 1
        values = u.tolist()     # for a few values faster than np.isfinite + rosutil.set_data
        if len(values) != self._shape[1] or not all(map(math.isfinite, values)):
            self.get_logger().warning('the control law returned a bad command; not sent',
                                      throttle_duration_sec=1.0)
            return
        self._msg.data = values
        self.pub.publish(self._msg)

    def _srv_reset(self, request, response):
        if self.controller is not None:
            self.controller.reset()
        self.k = 0
        response.success = True
        response.message = 'controller reset'
        return response


def main(args=None):
    run_node(ControllerNode, args)


if __name__ == '__main__':
    main()
