"""External disturbances: discrete gusts, continuous turbulence and pilot inputs.

Every disturbance gives its value at sim time t [s]. Gusts give the vertical gust velocity
``w_g`` [m/s, upward] and its first two time derivatives (the model's gust inputs); pilot inputs
give the value of one input channel (e.g. the flap hinge moment, or an actuator command).

References
----------
FAR 25.341 (discrete 1-cosine gust); MIL-HDBK-1797 / MIL-F-8785C (Dryden and von Karman
turbulence spectra; the von Karman form is the usual 3rd-order rational approximation).
"""
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from ..model.discretize import zoh

__all__ = ['OneMinusCosineGust', 'Turbulence', 'PilotInput', 'disturbance_from_dict',
           'PILOT_SHAPES', 'input_history']

PILOT_SHAPES = ('step', 'doublet', 'sine', 'chirp', 'one_cycle')


@dataclass
class OneMinusCosineGust:
    """Discrete 1-cosine gust ``w = w0/2 (1 - cos(2 pi s / L))`` for ``0 <= s <= L``.

    Parameters
    ----------
    amplitude : float
        Peak gust velocity w0 [m/s], upward positive.
    length : float
        Gust length L [m] (the full 1-cosine wave; "25 chords" in FAR 25).
    delay : float
        Time [s] before the gust front reaches the reference point. ``distance_ahead`` [m]
        may be given instead: delay = distance / U (the seed's strut-braced wing used 198 m at
        198 m/s, a 1 s delay).
    speed : float
        Airspeed U [m/s], which turns distance along the gust into time.
    """

    amplitude: float
    length: float
    speed: float
    delay: float = 0.0

    kind = 'gust'

    def sample(self, t):
        """``(w, w_dot, w_ddot)`` at time(s) t."""
        t = np.asarray(t, float)
        duration = self.length / self.speed
        tau = t - self.delay
        inside = (tau >= 0) & (tau <= duration)
        om = 2 * np.pi * self.speed / self.length
        w = np.where(inside, 0.5 * self.amplitude * (1 - np.cos(om * tau)), 0.0)
        wd = np.where(inside, 0.5 * self.amplitude * om * np.sin(om * tau), 0.0)
        wdd = np.where(inside, 0.5 * self.amplitude * om * om * np.cos(om * tau), 0.0)
        return w, wd, wdd


class Turbulence:
    """Continuous vertical turbulence, Dryden or von Karman, seeded and reproducible.

    White noise drives the spectrum's forming filter, discretized with a zero-order hold at dt;
    the filter's gain is set so that the sampled output has exactly the intensity sigma.

    Parameters
    ----------
    spectrum : {'dryden', 'von_karman'}
    intensity : float
        RMS gust velocity sigma_w [m/s].
    scale_length : float
        Turbulence scale length L_w [m].
    speed : float
        Airspeed U [m/s].
    dt : float
        Sample time [s].
    seed : int
        Random seed: the same seed gives the same sequence.
    """

    kind = 'gust'

    def __init__(self, spectrum, intensity, scale_length, speed, dt, seed=0):
        if spectrum not in ('dryden', 'von_karman'):
            raise ValueError(f"spectrum must be 'dryden' or 'von_karman', got {spectrum!r}")
        for name, v in (('intensity', intensity), ('scale_length', scale_length),
                        ('speed', speed), ('dt', dt)):
            if not v > 0:
                raise ValueError(f'{name} must be > 0, got {v}')
        self.spectrum, self.intensity, self.dt, self.seed = spectrum, intensity, dt, int(seed)
        T = scale_length / speed
        if spectrum == 'dryden':     # (1 + sqrt(3) T s) / (1 + T s)^2
            num, den = [np.sqrt(3) * T, 1.0], [T * T, 2 * T, 1.0]
        else:                        # (1 + 2.7478 T s + 0.3398 T^2 s^2) / (1 + 2.9958 T s + ...)
            num = [0.3398 * T * T, 2.7478 * T, 1.0]
            den = [0.1539 * T ** 3, 1.9754 * T * T, 2.9958 * T, 1.0]
        from scipy.signal import tf2ss
        A, B, C, D = tf2ss(num, den)
        Ad, Bd, _ = zoh(A, B, np.zeros(A.shape[0]), dt)
        P = solve_discrete_lyapunov(Ad, Bd @ Bd.T)
        var = float((C @ P @ C.T).ravel()[0] + (D @ D.T).ravel()[0])
        self._A, self._B, self._C, self._D = A, B.ravel(), C.ravel(), float(D.ravel()[0])
        self._Ad, self._Bd = Ad, Bd.ravel()
        self._gain = intensity / np.sqrt(var)
        self._cache = np.zeros((0, 3))

    def _extend(self, count):
        noise = np.random.default_rng(self.seed).standard_normal(count)
        x = np.zeros(self._Ad.shape[0])
        out = np.empty((count, 3))
        for k in range(count):
            n = noise[k]
            xdot = self._A @ x + self._B * n
            out[k] = (self._C @ x + self._D * n, self._C @ xdot, self._C @ (self._A @ xdot))
            x = self._Ad @ x + self._Bd * n
        self._cache = out * self._gain

    def sample(self, t):
        """``(w, w_dot, w_ddot)`` at time(s) t (the sample of the step containing t)."""
        k = np.floor(np.asarray(t, float) / self.dt + 1e-9).astype(int)
        k = np.maximum(k, 0)
        need = int(np.max(k)) + 1 if k.size else 1
        if need > len(self._cache):
            self._extend(max(need, 2 * len(self._cache), 1024))
        vals = self._cache[k]
        return vals[..., 0], vals[..., 1], vals[..., 2]


@dataclass
class PilotInput:
    """A pilot (or test) command on one input channel.

    Parameters
    ----------
    channel : str
        The model input it drives (e.g. ``flap_moment``).
    shape : {'step', 'doublet', 'sine', 'chirp', 'one_cycle'}
    amplitude : float
        In the channel's unit.
    start : float
        Start time [s].
    duration : float
        Width of each doublet half, or length of the sine / chirp [s]; ignored by step and
        one_cycle (which lasts one period).
    frequency : float
        Hz, for sine and one_cycle; the start frequency of a chirp.
    frequency_end : float
        Hz, the end frequency of a (linear) chirp.
    """

    channel: str
    shape: str
    amplitude: float
    start: float = 0.0
    duration: float = 1.0
    frequency: float = 1.0
    frequency_end: float = 10.0

    kind = 'pilot'

    def __post_init__(self):
        if self.shape not in PILOT_SHAPES:
            raise ValueError(f'pilot input shape must be one of {PILOT_SHAPES}, got '
                             f'{self.shape!r}')

    def sample(self, t):
        t = np.asarray(t, float)
        tau = t - self.start
        a = self.amplitude
        if self.shape == 'step':
            return np.where(tau >= 0, a, 0.0)
        if self.shape == 'doublet':
            d = self.duration
            return np.where((tau >= 0) & (tau < d), a,
                            np.where((tau >= d) & (tau < 2 * d), -a, 0.0))
        if self.shape == 'one_cycle':
            period = 1.0 / self.frequency
            on = (tau >= 0) & (tau < period)
            return np.where(on, a * np.sin(2 * np.pi * self.frequency * tau), 0.0)
        on = (tau >= 0) & (tau < self.duration)
        if self.shape == 'sine':
            return np.where(on, a * np.sin(2 * np.pi * self.frequency * tau), 0.0)
        rate = (self.frequency_end - self.frequency) / self.duration
        phase = 2 * np.pi * (self.frequency * tau + 0.5 * rate * tau * tau)
        return np.where(on, a * np.sin(phase), 0.0)


def disturbance_from_dict(spec, speed, dt):
    """Build a disturbance from a mapping such as ``{'type': 'gust', 'amplitude': 1, ...}``.

    Types: ``gust`` (1-cosine: amplitude, length, delay or distance_ahead), ``turbulence``
    (spectrum, intensity, scale_length, seed), ``pilot`` (channel, shape, amplitude, start,
    duration, frequency, frequency_end).
    """
    spec = dict(spec)
    kind = spec.pop('type', None)
    if kind == 'gust':
        if 'distance_ahead' in spec:
            spec['delay'] = float(spec.pop('distance_ahead')) / speed
        return OneMinusCosineGust(speed=speed, **spec)
    if kind == 'turbulence':
        return Turbulence(speed=speed, dt=dt, **spec)
    if kind == 'pilot':
        return PilotInput(**spec)
    raise ValueError(f"disturbance type must be 'gust', 'turbulence' or 'pilot', got {kind!r}")


def input_history(model, disturbances, t, input_names):
    """The model inputs (n_steps, n_inputs) produced by ``disturbances`` at times ``t``.

    Pilot inputs add onto their channel; gusts add onto the gust velocity and its derivatives.
    """
    U = np.zeros((len(t), len(input_names)))
    for d in disturbances or []:
        if d.kind == 'gust':
            if 'gust_velocity' not in input_names:
                raise ValueError('the model has no gust input (set aerodynamics.gust: true)')
            j = input_names.index('gust_velocity')
            w, wd, wdd = d.sample(t)
            U[:, j] += w
            U[:, j + 1] += wd
            U[:, j + 2] += wdd
        else:
            if d.channel not in input_names:
                raise ValueError(f'unknown input channel {d.channel!r}; the model has '
                                 f'{[i.name for i in model.inputs]}')
            U[:, input_names.index(d.channel)] += d.sample(t)
    return U
