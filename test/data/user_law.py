"""A user control law for the tests: the documented interface, no ROS."""
import numpy as np


class PitchDamper:
    """Flap command proportional to the pitch rate estimated by a backward difference."""

    def __init__(self, n_outputs, n_inputs, dt, gain=-0.05, channel=1):
        self.dt, self.gain, self.channel, self.n_inputs = dt, gain, channel, n_inputs
        self.reset()

    def reset(self):
        self.previous = None

    def step(self, t, y):
        rate = 0.0 if self.previous is None else (y[self.channel] - self.previous) / self.dt
        self.previous = y[self.channel]
        return np.full(self.n_inputs, self.gain * rate)


class Broken:
    """A law that fails from its first step: raises (``mode='raise'``) or returns NaN."""

    def __init__(self, n_outputs, n_inputs, dt, mode='raise'):
        self.n_inputs, self.mode = n_inputs, mode

    def reset(self):
        pass

    def step(self, t, y):
        if self.mode == 'raise':
            raise RuntimeError('this law fails from its first step')
        return np.full(self.n_inputs, np.nan)


class WrongLength:
    """A broken law for the bad-input tests: two commands for a plant that takes one."""

    def __init__(self, n_outputs, n_inputs, dt):
        self.n_inputs = n_inputs

    def reset(self):
        pass

    def step(self, t, y):
        return [0.0] * (self.n_inputs + 1)


class Sleepy:
    """A law that hangs (sleeps ``seconds``) from step ``at_step`` on: for the step timeout."""

    def __init__(self, n_outputs, n_inputs, dt, seconds=60.0, at_step=3):
        self.n_inputs, self.seconds, self.at_step = n_inputs, seconds, at_step
        self.reset()

    def reset(self):
        self.k = 0

    def step(self, t, y):
        import time
        if self.k >= self.at_step:
            time.sleep(self.seconds)
        self.k += 1
        return [0.0] * self.n_inputs
