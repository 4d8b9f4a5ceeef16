"""disturbance_node: gusts, turbulence and pilot commands from the core's disturbance models.

Two ways to deliver them (parameter ``delivery``):

``schedule`` (the default)
    The disturbances are known in advance (a 1-cosine gust, seeded turbulence, a pilot input
    shape), so the node publishes their *description* on the latched ``disturbance_schedule``
    topic (JSON: ``{run_id, disturbances: [...]}``, the mappings of
    :func:`aeroservo_sim.engine.disturbances.disturbance_from_dict`), and the plant evaluates
    them at each step's midpoint exactly as ``simulate`` does: deterministic in every mode, a
    lockstep run with a gust is the offline run bit for bit, and a realtime plant gets them
    without a transport delay. ``~/run_<id>/fire_gust`` adds a 1-cosine gust from the current
    sim time and publishes the schedule again.
``stream``
    On every ``/clock`` message (the plant's sim time in lockstep and freerun mode; with
    ``use_sim_time`` false and a realtime plant, a wall-clock timer at ``rate``) it evaluates
    the disturbances at that time and publishes ``gust`` = [w, w_dot, w_ddot] and
    ``pilot_command`` (one value per plant input), as an external source of disturbances would.
"""
import json

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from ..engine.disturbances import disturbance_from_dict
from ..inputs.errors import InputError
from ..runtime.parameters import DISTURBANCE
from ..runtime.runs import RunFilter
from . import qos
from .arrays import make_array
from .params import declare_all
from .run_services import RunServices
from .spin import run_node

__all__ = ['DisturbanceNode', 'main']


class DisturbanceNode(Node):
    """Publishes the disturbance inputs of the plant (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('disturbance_node', **kwargs)
        # -- parameters ---------------------------------------------------------------------
        self.params = p = declare_all(self, DISTURBANCE)
        self.schedule = p['delivery'] == 'schedule'
        # -- core objects -------------------------------------------------------------------
        self.specs = self._configured(p)
        self.inputs = None              # the plant's input names (plant_info)
        self.speed = p['speed'] or None
        self.made = []                  # the disturbance objects of stream delivery
        self.t = 0.0
        self._runs = RunFilter(p['run_id'])
        # -- publishers and subscriptions ---------------------------------------------------
        self.pub_gust = self.create_publisher(Float64MultiArray, p['gust_topic'], qos.COMMAND)
        self.pub_pilot = self.create_publisher(Float64MultiArray, p['pilot_topic'], qos.COMMAND)
        self.pub_schedule = self.create_publisher(String, p['schedule_topic'], qos.METADATA)
        self.create_subscription(Clock, '/clock', self._on_clock, qos.CLOCK)
        self.create_subscription(String, p['info_topic'], self._on_info, qos.METADATA_READER)
        # ~/run_<id>/fire_gust (RunServices): bound now for a given run, else when the plant's
        # run is heard (the parameters are rclpy's: read-only all, nothing to steer)
        self._run_services = RunServices(self, {'fire_gust': (Trigger, self._srv_fire)})
        self._run_services.bind(p['run_id'], True)
        self._seen_clock = False
        if self.schedule and not self._needs_inputs():
            self._publish_schedule()
        # -- timers -------------------------------------------------------------------------
        # on sim time the disturbances follow /clock only: before the first /clock, sim time
        # is 0 and does not run on with the wall clock
        self._wall = (None if self.schedule or self.get_parameter('use_sim_time').value
                      else self.create_timer(1.0 / p['rate'], self._on_wall))
        if self.speed:
            self._make()

    @staticmethod
    def _configured(p):
        """The disturbances the parameters describe (disturbance_from_dict mappings)."""
        specs = []
        if p['gust_amplitude']:
            specs.append({'type': 'gust', 'amplitude': p['gust_amplitude'],
                          'length': p['gust_length'], 'delay': p['gust_delay']})
        if p['turbulence'] != 'none':
            specs.append({'type': 'turbulence', 'spectrum': p['turbulence'],
                          'intensity': p['turbulence_intensity'],
                          'scale_length': p['turbulence_scale'], 'seed': p['seed']})
        if p['pilot_shape'] != 'none':
            specs.append({'type': 'pilot', 'channel': p['pilot_channel'],
                          'shape': p['pilot_shape'], 'amplitude': p['pilot_amplitude'],
                          'start': p['pilot_start'], 'duration': p['pilot_duration'],
                          'frequency': p['pilot_frequency'],
                          'frequency_end': p['pilot_frequency_end']})
        # what the core refuses is named now, not later in the plant
        for spec in specs:
            try:
                s = dict(spec, channel='u') if spec['type'] == 'pilot' else spec
                disturbance_from_dict(s, 100.0, p['dt'])
            except (ValueError, TypeError) as exc:
                raise InputError(str(exc), 'disturbance_node', spec['type']) from None
        return specs

    def _needs_inputs(self):
        return any(s['type'] == 'pilot' for s in self.specs)

    def _resolved(self):
        """The specs with pilot channels as the plant's input names (None if not known)."""
        out = []
        for spec in self.specs:
            if spec['type'] == 'pilot':
                if self.inputs is None or not 0 <= spec['channel'] < len(self.inputs):
                    return None
                spec = dict(spec, channel=self.inputs[spec['channel']])
            out.append(spec)
        return out

    def _publish_schedule(self):
        specs = self._resolved()
        if specs is not None:
            self.pub_schedule.publish(String(data=json.dumps(
                {'run_id': self._runs.run_id or self.params['run_id'] or None,
                 'disturbances': specs})))

    def _make(self):
        """The disturbance objects for stream delivery, at the known airspeed."""
        specs = self._resolved()
        if specs is not None and self.speed:
            self.made = [disturbance_from_dict(s, self.speed, self.params['dt']) for s in specs]

    # -- callbacks ----------------------------------------------------------------------------
    def _on_info(self, msg):
        try:
            info = json.loads(msg.data)
            inputs = [str(i['name']) for i in info['inputs']]
            speed = float(info.get('speed') or 0.0)
        except (ValueError, KeyError, TypeError, AttributeError):
            self.get_logger().error('unusable plant_info message')
            return
        if not self._runs.accept(info.get('run_id'),
                                 self.count_publishers(self.params['info_topic'])):
            self.get_logger().warning(f'ignored the plant_info of another run '
                                      f'({info.get("run_id")!r})', throttle_duration_sec=1.0)
            return
        self._run_services.bind(self._runs.run_id, self._runs.fixed)
        self.inputs = inputs
        if self.params['speed'] == 0 and speed > 0:
            self.speed = speed                           # the plant's airspeed
        if self.schedule:
            self._publish_schedule()
        else:
            self._make()

    def _on_clock(self, msg):
        self._seen_clock = True
        self.publish_at(msg.clock.sec + 1e-9 * msg.clock.nanosec)

    def _on_wall(self):
        if self._seen_clock:
            self._wall.cancel()
            return
        self.publish_at(self.t + 1.0 / self.params['rate'])

    def publish_at(self, t):
        """Stream delivery: evaluate and publish the disturbances at sim time t [s]."""
        self.t = t
        if self.schedule or not self.made:
            return
        gusts = [d for d in self.made if d.kind == 'gust']
        if gusts:
            total = np.zeros(3)
            for g in gusts:
                total += np.array([float(np.asarray(v)) for v in g.sample(t)])
            msg = make_array(total, ['w', 'w_dot', 'w_ddot'], run_id=self._runs.run_id)
            self.pub_gust.publish(msg)
        pilots = [d for d in self.made if d.kind != 'gust']
        if pilots and self.inputs:
            u = np.zeros(len(self.inputs))
            for d in pilots:
                u[self.inputs.index(d.channel)] += float(d.sample(t))
            self.pub_pilot.publish(make_array(u, self.inputs, run_id=self._runs.run_id))

    def _srv_fire(self, request, response):
        p = self.params
        amplitude = p['gust_amplitude'] or 1.0
        self.specs.append({'type': 'gust', 'amplitude': amplitude, 'length': p['gust_length'],
                           'delay': self.t})
        if self.schedule:
            self._publish_schedule()
        else:
            self._make()
        response.success = True
        response.message = (f'1-cosine gust of {amplitude} m/s over {p["gust_length"]} m at '
                            f't = {self.t:.4f} s')
        return response


def main(args=None):
    run_node(DisturbanceNode, args)


if __name__ == '__main__':
    main()
