"""A pitch-rate feedback on the Conner airfoil that finds its channels by name.

The flap hinge moment is commanded in proportion to the pitch rate::

    u[flap_moment] = gain * alpha_dot

The law gets the plant's sensor and input names and units (``channels``, an
:class:`aeroservo_sim.engine.controllers.Channels`) before its first step, so it holds no
index: a model with other sensors in another order runs it unchanged. It measures the pitch
rate where the model has a rate sensor (an output of ``kind: velocity``, e.g. ``alpha_dot``;
see docs/user/controllers.md) and otherwise estimates it from the pitch angle by a backward
difference over one step. The same object runs offline and in the controller node::

    aeroservo-sim simulate --controller examples/pitch_feedback.yaml --json
    aeroservo-sim run --controller examples/pitch_feedback.yaml --duration 5

(the controller file names ``pitch_feedback:PitchFeedback``; the module is found next to it).
"""
import numpy as np


class PitchFeedback:
    """``u[command] = gain * d(angle)/dt``.

    Parameters
    ----------
    n_outputs, n_inputs : int
        Sensor and command vector lengths.
    dt : float
        Plant time step [s].
    channels : aeroservo_sim.engine.controllers.Channels
        The plant's sensors and inputs, ``(name, unit)`` in vector order.
    gain : float
        Command per unit pitch rate [N m / (rad/s)].
    rate : str
        The rate sensor used when the plant has it [rad/s].
    angle : str
        The pitch angle sensor differenced otherwise [rad].
    command : str
        The input commanded.
    """

    def __init__(self, n_outputs, n_inputs, dt, channels, gain=-0.05, rate='alpha_dot',
                 angle='alpha', command='flap_moment'):
        names = [c.name for c in channels.outputs]
        self.dt, self.gain, self.n_inputs = dt, float(gain), n_inputs
        self.command = channels.input(command)
        if rate in names:                         # measured: a kind: velocity output
            self.rate, self.angle = channels.output(rate), None
            self._check_unit(channels.outputs[self.rate], 'rad/s')
        else:                                     # estimated from the angle
            self.rate, self.angle = None, channels.output(angle)
            self._check_unit(channels.outputs[self.angle], 'rad')
        self.reset()

    @staticmethod
    def _check_unit(channel, unit):
        if channel.unit != unit:
            raise ValueError(f'sensor {channel.name} is in {channel.unit!r}, expected {unit!r}')

    def reset(self):
        self.previous = None
        self.u = np.zeros(self.n_inputs)

    def step(self, t, y):
        if self.rate is not None:
            rate = y[self.rate]
        else:
            angle = y[self.angle]
            rate = 0.0 if self.previous is None else (angle - self.previous) / self.dt
            self.previous = angle
        self.u[self.command] = self.gain * rate
        return self.u.copy()
