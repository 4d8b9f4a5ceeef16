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
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from ..model.discretize import zoh
from ..model.gust_stations import station_delays, station_rows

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
    the filter's gain is set so that the sampled output has exactly the intensity sigma. The
    record is computed whole, vectorized (the state recursion as first-order filters in the
    Schur basis, ``scipy.signal.lfilter``: about 1 ms for 10 000 samples), and the filter
    design is shared by all records of the same spectrum, ``L_w / U`` and dt.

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
        self.speed = float(speed)          # (the frozen field's convection: gust stations)
        self._filter = _forming_filter(spectrum, float(scale_length) / float(speed), float(dt))
        self._gain = intensity / self._filter.sigma
        self._cache = np.zeros((0, 3))

    def _extend(self, count):
        """The first ``count`` samples, from the filter state history ``x_k`` (``x_0 = 0``,
        ``x_{k+1} = Ad x_k + Bd n_k``).

        The recursion runs in the Schur basis ``y = Q^H x``, one component at a time from the
        last: ``y_i[k+1] = S_ii y_i[k] + b_i n_k + sum_{j>i} S_ij y_j[k]`` is a first-order
        filter of a known input (``scipy.signal.lfilter``). Every other operation is
        elementwise in a fixed order, so sample k does not depend on ``count`` (a longer cache
        repeats the shorter one exactly) nor on the BLAS.
        """
        from scipy.signal import lfilter
        noise = np.random.default_rng(self.seed).standard_normal(count)
        f = self._filter
        S, Q, b = f.S, f.Q, f.b
        m = S.shape[0]
        Y = np.zeros((m, count), complex)
        for i in range(m - 1, -1, -1):
            drive = b[i] * noise
            for j in range(i + 1, m):
                drive = drive + S[i, j] * Y[j]
            Y[i] = lfilter([0.0, 1.0], [1.0, -S[i, i]], drive)
        X = np.zeros((m, count))
        for r in range(m):
            acc = Q[r, 0] * Y[0]
            for i in range(1, m):
                acc = acc + Q[r, i] * Y[i]
            X[r] = acc.real
        out = np.empty((count, 3))
        for q in range(3):
            acc = f.out_n[q] * noise
            for r in range(m):
                acc = acc + f.out_x[q, r] * X[r]
            out[:, q] = acc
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


class _FormingFilter(NamedTuple):
    """A turbulence forming filter of unit-variance white noise, discretized (ZOH) at dt.

    ``S, Q, b``: the complex Schur form ``Ad = Q S Q^H`` and ``b = Q^H Bd``; ``out_x (3, m)``
    and ``out_n (3,)``: the rows giving ``(w, w', w'')`` from the state and the noise sample;
    ``sigma``: the RMS of the sampled output ``w``.
    """

    S: np.ndarray
    Q: np.ndarray
    b: np.ndarray
    out_x: np.ndarray
    out_n: np.ndarray
    sigma: float


@lru_cache(maxsize=64)
def _forming_filter(spectrum, T, dt):
    """The forming filter of ``spectrum`` for the time scale ``T = L_w / U`` [s] at ``dt``
    (cached: the cases of a Monte Carlo share it; the arrays are read-only).
    """
    from scipy.linalg import schur, solve_discrete_lyapunov    # (here: nodes start without it)
    from scipy.signal import tf2ss
    if spectrum == 'dryden':     # (1 + sqrt(3) T s) / (1 + T s)^2
        num, den = [np.sqrt(3) * T, 1.0], [T * T, 2 * T, 1.0]
    else:                        # (1 + 2.7478 T s + 0.3398 T^2 s^2) / (1 + 2.9958 T s + ...)
        num = [0.3398 * T * T, 2.7478 * T, 1.0]
        den = [0.1539 * T ** 3, 1.9754 * T * T, 2.9958 * T, 1.0]
    A, B, C, D = tf2ss(num, den)
    Ad, Bd, _ = zoh(A, B, np.zeros(A.shape[0]), dt)
    P = solve_discrete_lyapunov(Ad, Bd @ Bd.T)
    var = float((C @ P @ C.T).ravel()[0] + (D @ D.T).ravel()[0])
    b, c, d = B.ravel(), C.ravel(), float(D.ravel()[0])
    # w = C x + D n, w' = C (A x + B n), w'' = C A (A x + B n)
    out_x = np.array([c, c @ A, c @ A @ A])
    out_n = np.array([d, c @ b, c @ A @ b])
    # the complex Schur form: a Dryden filter's double pole makes Ad defective, which a real
    # form may turn into a 2 x 2 block
    S, Q = schur(Ad.astype(complex), output='complex')
    arrays = (S, Q, Q.conj().T @ Bd.ravel(), out_x, out_n)
    for a in arrays:
        a.setflags(write=False)
    return _FormingFilter(*arrays, float(np.sqrt(var)))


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
            return _windowed(on, tau, lambda s: a * np.sin(2 * np.pi * self.frequency * s))
        on = (tau >= 0) & (tau < self.duration)
        if self.shape == 'sine':
            return _windowed(on, tau, lambda s: a * np.sin(2 * np.pi * self.frequency * s))
        rate = (self.frequency_end - self.frequency) / self.duration
        return _windowed(on, tau, lambda s: a * np.sin(
            2 * np.pi * (self.frequency * s + 0.5 * rate * s * s)))


def _windowed(on, tau, f):
    """``np.where(on, f(tau), 0.0)``, with the elementwise ``f`` evaluated only where ``on``
    (a one-cycle flap of 1/3 s in a 10 s run: 3 % of the samples). The same values: each
    element of an elementwise expression (products, sums, ``np.sin``) does not depend on the
    others (tested); outside the window +0.0, as ``np.where`` gives.
    """
    if tau.ndim == 0:
        return np.where(on, f(tau), 0.0)
    out = np.zeros(tau.shape)
    idx = np.flatnonzero(on)
    if idx.size:
        out.flat[idx] = f(tau.ravel()[idx])
    return out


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

    Pilot inputs add onto their channel; gusts add onto the gust velocity and its derivatives,
    at each gust station of the model with its delay (the station's distance over the gust's
    airspeed, :mod:`aeroservo_sim.model.gust_stations`).
    """
    U = np.zeros((len(t), len(input_names)))
    for d in disturbances or []:
        if d.kind == 'gust':
            if 'gust_velocity' not in input_names:
                raise ValueError('the model has no gust input (set aerodynamics.gust: true)')
            j = input_names.index('gust_velocity')
            delays = station_delays(model, getattr(d, 'speed', None))   # [0]: one column
            U[:, j:j + 3 * delays.size] += station_rows(d.sample, t, delays)
        else:
            if d.channel not in input_names:
                raise ValueError(f'unknown input channel {d.channel!r}; the model has '
                                 f'{[i.name for i in model.inputs]}')
            U[:, input_names.index(d.channel)] += d.sample(t)
    return U
