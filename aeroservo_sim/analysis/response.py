"""Post-processing of a response: RMS, dominant frequency and the type of motion.

Settled part
    Transients are skipped by keeping only ``t >= settle_time``; by default the second half of
    the run (``settle_time = t_end / 2``). Pass ``settle_time`` to override.
RMS
    Root mean square about the mean over the settled part, per signal.
Dominant frequency
    The peak of the Hann-windowed, zero-padded spectrum of the reference signal (the first
    nonlinear parameter, else the first coordinate) over the settled part, refined by a
    parabola through the three highest bins.
Commands
    Per command channel (:func:`command_summary`): the RMS about zero over the settled part
    (the control effort: an offset is effort too), the peak ``|u|`` and the time at the
    saturation limit over the whole run.
Classification (the five motions of Conner et al. 1997, and rest), in this order:
    ``rest``       nothing ever moved: every signal is exactly zero throughout (a run started
                   at rest without a disturbance); not a decay, which needs a motion to decay;
    ``divergent``  the run was stopped by the divergence check, or the oscillation amplitude
                   (standard deviation) of the last tenth of the settled part exceeds twice that
                   of its first tenth, or (``unstable``) the whole settled part lies in one
                   sub-system that is linearly unstable at the run's airspeed and the motion
                   grows (a slow divergence that has not reached the bounds yet: the
                   strut-braced wing after its strut buckles);
    ``decay``      that amplitude ratio is below 0.5, or the settled motion is smaller than
                   ``1e-9`` times the run's initial motion (it has died out);
    ``harmonic_lco`` a stationary oscillation in which, for every coordinate that moves
                   (standard deviation above 1e-6 of the largest), the fundamental
                   (the reference's spectral peak +-15 %) holds at least 99 % of the variance
                   (on the Conner airfoil the 11 Hz LCO gives 0.997 or more, the non-harmonic
                   5 Hz LCO 0.95 ... 0.98);
    ``periodic_lco`` otherwise, if the signal repeats: the normalized misfit
                   ``||s(t + P) - s(t)|| / ||s||`` is below 0.1 for some period P that is a
                   multiple (1 ... 8) of the fundamental period;
    ``chaotic``    otherwise.
"""
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.fft import rfft

__all__ = ['ResponseSummary', 'summarize', 'settled_slice', 'dominant_frequency', 'classify',
           'REGIMES', 'summary_from_arrays', 'region_report', 'command_summary', 'CommandLog']

REGIMES = ('rest', 'decay', 'periodic_lco', 'chaotic', 'harmonic_lco', 'divergent')
HARMONIC_FRACTION = 0.99
PERIODIC_MISFIT = 0.10
DECAY_RATIO = 0.5
GROWTH_RATIO = 2.0


@dataclass
class ResponseSummary:
    regime: str
    rms: dict
    frequency: float
    steps: int
    settle_time: float
    harmonic_fraction: float
    periodic_misfit: float
    region_switches: int
    status: str

    def as_dict(self):
        return {'regime': self.regime, 'rms': self.rms, 'frequency': self.frequency,
                'steps': self.steps, 'settle_time': self.settle_time,
                'harmonic_fraction': self.harmonic_fraction,
                'periodic_misfit': self.periodic_misfit,
                'region_switches': self.region_switches, 'status': self.status}


def settled_slice(t, settle_time=None):
    """Index slice of the settled part: ``t >= settle_time`` (default: the second half)."""
    t = np.asarray(t)
    if settle_time is None:
        settle_time = t[0] + 0.5 * (t[-1] - t[0])
    start = int(np.searchsorted(t, settle_time - 1e-12))
    return slice(min(start, max(len(t) - 2, 0)), len(t))


@lru_cache(maxsize=8)
def _hann(size):
    """``np.hanning(size)``, computed once per length (read-only)."""
    w = np.hanning(size)
    w.flags.writeable = False
    return w


@lru_cache(maxsize=8)
def _frequencies(size, dt):
    """``np.fft.rfftfreq(size, dt)``, computed once per length and step (read-only)."""
    f = np.fft.rfftfreq(size, dt)
    f.flags.writeable = False
    return f


# The spectra are scipy.fft's rfft: pocketfft, as numpy.fft (the same values, tested), with its
# plans kept (the last 16 per thread), where numpy.fft makes the plan anew on every call: a
# third of the time at the lengths of a settled part, rarely a product of small primes.
def dominant_frequency(signal, dt):
    """Dominant frequency [Hz] of ``signal`` sampled at ``dt`` (0 for a constant signal)."""
    s = np.asarray(signal, float) - np.mean(signal)
    if s.size < 4 or not np.any(s):
        return 0.0
    nfft = 1 << int(np.ceil(np.log2(4 * s.size)))
    spec = np.abs(rfft(s * _hann(s.size), nfft))
    spec[0] = 0.0
    i = int(np.argmax(spec))
    if 0 < i < spec.size - 1:
        a, b, c = np.log(spec[i - 1:i + 2] + 1e-300)
        denom = a - 2 * b + c
        shift = 0.5 * (a - c) / denom if denom != 0 else 0.0
    else:
        shift = 0.0
    return float((i + shift) / (nfft * dt))


def _harmonic_fraction(s, dt, f0):
    """The share of the variance of ``s`` within +-15 % of ``f0`` (its Hann spectrum)."""
    return _harmonic_fractions([s], dt, f0)[0]


def _harmonic_fractions(signals, dt, f0):
    """:func:`_harmonic_fraction` of each of ``signals`` (equal lengths), in one transform.

    Where the settled part's length has a large prime factor (5001 samples: 3 x 1667, a
    Bluestein transform 7x the cost of one of 5000) and the band is narrow, the band's bins
    are summed as a direct DFT and the whole spectrum's by Parseval's theorem
    (:func:`_band_fractions`), else from the FFT as before: the two agree to rounding (to
    1e-12 relative, 1e-15 absolute: tested against numpy.fft's spectrum; the regime of every
    freeplay study case is the transform's). Measured on the freeplay clearance study's
    cases, the summary costs 0.95 ms a case instead of 1.15.
    """
    rows = [s - s.mean() for s in signals]
    out = [0.0] * len(rows)
    live = [i for i, s in enumerate(rows) if f0 > 0 and np.any(s)]
    if not live:
        return out
    size = rows[live[0]].size
    w = _hann(size)
    block = np.empty((len(live), size))
    for j, i in enumerate(live):
        np.multiply(rows[i], w, out=block[j])
    f = _frequencies(size, dt)
    band = (f > 0.85 * f0) & (f < 1.15 * f0)
    k = np.flatnonzero(band)
    fast = _band_fractions(block, k) if _direct_band(size, k) else None
    if fast is not None:
        for j, i in enumerate(live):
            out[i] = fast[j]
        return out
    spec = np.abs(rfft(block, axis=-1)) ** 2
    for j, i in enumerate(live):
        out[i] = float(spec[j][band].sum() / spec[j][1:].sum())
    return out


#: The direct band sum (:func:`_band_fractions`): twiddles in blocks of this many bins, used
#: for bands of at most ``_BAND_BLOCKS`` blocks of a length whose largest prime factor exceeds
#: ``_SMOOTH`` (pocketfft's Bluestein case), of at most ``_DIRECT_MAX`` samples (the blocks
#: kept: at most 8, 4 MB each at that length; a study's cases touch a few).
_BAND_BLOCK = 16
_BAND_BLOCKS = 3
_SMOOTH = 64
_DIRECT_MAX = 1 << 14


@lru_cache(maxsize=16)
def _largest_prime_factor(n):
    p, big = 2, 1
    while p * p <= n:
        while n % p == 0:
            big, n = p, n // p
        p += 1
    return max(big, n)


def _direct_band(size, k):
    """Whether the band of bins ``k`` (contiguous) of a ``size``-sample spectrum is summed
    directly (:func:`_band_fractions`) rather than from the transform.
    """
    if size > _DIRECT_MAX or _largest_prime_factor(size) <= _SMOOTH:
        return False
    return k.size == 0 or k[-1] // _BAND_BLOCK - k[0] // _BAND_BLOCK < _BAND_BLOCKS


@lru_cache(maxsize=8)
def _twiddles(size, block):
    """``[cos | sin](2 pi k n / size)`` for the ``_BAND_BLOCK`` bins ``k`` of ``block``,
    ``n < size`` (size, 2 _BAND_BLOCK), read-only; ``k n`` reduced modulo ``size`` exactly.
    """
    k = np.arange(block * _BAND_BLOCK, (block + 1) * _BAND_BLOCK, dtype=np.int64)
    angle = (2 * np.pi / size) * (np.multiply.outer(np.arange(size, dtype=np.int64), k) % size)
    T = np.concatenate([np.cos(angle), np.sin(angle)], axis=1)
    T.flags.writeable = False
    return T


def _band_fractions(block, k):
    """The share of each row's spectrum ``|rfft(row)|^2`` (bins 1 ... size // 2) in bins
    ``k`` (contiguous), without the transform: the band's bins as a direct DFT, their sum by
    Parseval's theorem (``sum_n y_n^2 = (1/N) sum_k |Y_k|^2`` over all N bins, the negative ones
    the conjugates of the positive). None where a row's mean bin ``Y_0`` holds over half its
    energy (the difference would cancel) or the spectrum is zero: the FFT decides those.
    """
    n = block.shape[1]
    energy = np.einsum('ij,ij->i', block, block) * n
    y0 = block.sum(axis=1)
    total = energy - y0 * y0
    if n % 2 == 0:
        yn = block[:, ::2].sum(axis=1) - block[:, 1::2].sum(axis=1)
        total = total + yn * yn
    total = 0.5 * total
    if not np.all(y0 * y0 <= 0.5 * energy) or not np.all(total > 0):
        return None
    if k.size == 0:
        return [0.0] * block.shape[0]
    first, last = k[0] // _BAND_BLOCK, k[-1] // _BAND_BLOCK
    band = np.zeros(block.shape[0])
    for b in range(first, last + 1):
        P = block @ _twiddles(n, b)
        lo = max(k[0] - b * _BAND_BLOCK, 0)
        hi = min(k[-1] + 1 - b * _BAND_BLOCK, _BAND_BLOCK)
        re, im = P[:, lo:hi], P[:, _BAND_BLOCK + lo:_BAND_BLOCK + hi]
        band += (re * re + im * im).sum(axis=1)
    return [float(b / t) for b, t in zip(band, total)]


def _periodic_misfit(s, dt, f0):
    """The least ``||s(t + P) - s(t)|| / ||s(t)||`` over periods P of 1 ... 8 fundamental
    periods, each searched +-3 samples about its nominal lag.
    """
    s = s - s.mean()
    norm = np.linalg.norm(s)
    if f0 <= 0 or norm == 0:
        return float('inf')
    best = float('inf')
    diff = np.empty(s.size)
    for L in _lags(s.size, dt, f0):
        b = s[:-L]
        e = np.subtract(s[L:], b, out=diff[:b.size])
        # np.linalg.norm of a vector is sqrt(x.dot(x)) (both roots correctly rounded); a zero
        # ||b|| gives inf or NaN there, which never lowers the least
        bb = float(b.dot(b))
        if bb > 0.0:
            best = min(best, math.sqrt(float(e.dot(e))) / math.sqrt(bb))
    return best


def _lags(size, dt, f0):
    """The lags [samples] the periodic test tries, in order: 1 ... 8 fundamental periods
    (while shorter than half the signal), each searched +-3 samples about its nominal lag (the
    period is only known to +-1 bin).
    """
    for m in range(1, 9):
        lag = int(round(m / (f0 * dt)))
        if lag >= size // 2:
            return
        yield from range(max(lag - 3, 1), lag + 4)


def classify(t, ref, status='ok', settle_time=None, initial_scale=None, signals=None,
             unstable=False, spread=None):
    """Classify the motion of the reference signal ``ref`` (see the module docstring).

    ``signals`` (N, m), the coordinates, enter the harmonic test (default: ``ref`` alone).
    ``spread`` (m,), optional: their standard deviations over the settled part, if known
    (:func:`summary_from_arrays` has them as the RMS), to tell which coordinates move; the
    decision is the one the exact spread gives (see :func:`_moving`).

    Returns
    -------
    regime, frequency, harmonic_fraction, periodic_misfit
    """
    t = np.asarray(t, float)
    ref = np.asarray(ref, float)
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    if status == 'diverged':
        return 'divergent', dominant_frequency(ref, dt), 0.0, float('inf')
    group = ref[:, None] if signals is None else np.asarray(signals, float).reshape(len(t), -1)
    if not np.any(ref) and not np.any(group):
        return 'rest', 0.0, 0.0, float('inf')
    sl = settled_slice(t, settle_time)
    s = ref[sl]
    tenth = max(s.size // 10, 2)
    first, last = np.std(s[:tenth]), np.std(s[-tenth:])
    scale = initial_scale if initial_scale is not None else max(np.abs(ref).max(), 1e-300)
    f0 = dominant_frequency(s, dt)
    if last > GROWTH_RATIO * first and last > 1e-9 * scale:
        return 'divergent', f0, 0.0, float('inf')
    if unstable and last > first and last > 1e-9 * scale:
        return 'divergent', f0, 0.0, float('inf')
    if last < DECAY_RATIO * first or np.std(s) <= 1e-9 * scale:
        return 'decay', f0, 0.0, float('inf')
    moving = _moving(group[sl], spread)
    hf = min(_harmonic_fractions([group[sl, i] for i in moving], dt, f0))
    pm = _periodic_misfit(s, dt, f0)
    if hf >= HARMONIC_FRACTION:
        return 'harmonic_lco', f0, hf, pm
    if pm < PERIODIC_MISFIT:
        return 'periodic_lco', f0, hf, pm
    return 'chaotic', f0, hf, pm


def _moving(settled, spread=None):
    """The coordinates (columns of ``settled``) that move: a standard deviation above 1e-6 of
    the largest (one that hardly moves, an actuator at rest, says nothing about the waveform).

    The standard deviations are numpy's along the first axis (sums row by row). Others of the
    same columns (``spread``: each column's own, summed pairwise) decide alike wherever each
    is farther from the threshold than the two can differ: each is within ``n eps max|x|``
    (the mean's rounding) plus ``n eps s`` (the squares') of the true value, for ``n`` samples.
    """
    if spread is not None and len(spread) == settled.shape[1]:
        s = np.asarray(spread, float)
        top = s.max() if s.size else 0.0
        if top > 0:
            n = settled.shape[0]
            peak = np.array([np.abs(settled[:, i]).max() for i in range(s.size)])
            err = 4 * n * np.finfo(float).eps * (peak + s)       # twice the bound: both ways
            if np.all(np.abs(s - 1e-6 * top) > err + 1e-6 * err.max()):
                return [i for i in range(s.size) if s[i] > 1e-6 * top]
    # (a contiguous copy first: the same sums in the same order, without numpy's slow inner
    # loop over a strided view's few columns)
    exact = np.std(np.ascontiguousarray(settled), axis=0)
    return [i for i in range(exact.size) if exact[i] > 1e-6 * exact.max()]


def summary_from_arrays(t, signals, names, ref, status='ok', settle_time=None,
                        region=None, unstable_regions=()):
    """Summary from plain arrays (used for bags as well as offline results).

    Parameters
    ----------
    t : ndarray (N,)
    signals : ndarray (N, m)
        The signals whose RMS is reported (the coordinates).
    names : list of str
        Their names (the JSON keys).
    ref : ndarray (N,)
        The reference signal for frequency and classification.
    region : ndarray (N,), optional
        Active region per sample, to count region switches.
    unstable_regions : collection of int
        Regions whose linear system is unstable at the run's airspeed (see ``classify``'s
        ``unstable``).
    """
    t = np.asarray(t, float)
    signals = np.asarray(signals, float).reshape(len(t), -1)
    sl = settled_slice(t, settle_time)
    tail = np.asarray(region)[sl] if region is not None and len(region) else np.zeros(0, int)
    unstable = bool(tail.size) and np.all(tail == tail[0]) and int(tail[0]) in unstable_regions
    rms = {n: float(np.std(signals[sl, i])) for i, n in enumerate(names)}
    spread = list(rms.values()) if len(rms) == signals.shape[1] else None   # (one per column)
    regime, f0, hf, pm = classify(t, ref, status, settle_time, signals=signals,
                                  unstable=unstable, spread=spread)
    switches = int(np.count_nonzero(np.diff(region))) if region is not None and len(region) else 0
    return ResponseSummary(regime, rms, f0, len(t) - 1, float(t[sl.start]), hf,
                           (None if not np.isfinite(pm) else pm), switches, status)


def summarize(result, settle_time=None, unstable_regions=()):
    """Summary of a :class:`~aeroservo_sim.engine.simulate.SimulationResult` (``unstable_regions``:
    see :func:`summary_from_arrays`).
    """
    n = len(result.coordinates)
    ref = result.v[:, 0] if result.v.shape[1] else result.x[:, 0]
    return summary_from_arrays(result.t, result.x[:, :n], result.coordinates, ref,
                               result.status, settle_time, result.region, unstable_regions)


def region_report(model, t, region, speed):
    """First region switch, the final region and its linear growth rate [1/s] at ``speed``
    (rigid-body roots left out), and the regions unstable at ``speed``.
    """
    from .flutter import eigenvalues, growth_rate
    region = np.asarray(region)
    sw = np.nonzero(region != region[0])[0]
    final = int(region[-1])
    rates = {int(r): growth_rate(eigenvalues(model, speed, int(r)))
             for r in np.unique(region)}
    return {'initial_region': model.region_names[int(region[0])],
            'first_switch_time': float(t[sw[0]]) if sw.size else None,
            'first_switch_to': model.region_names[int(region[sw[0]])] if sw.size else None,
            'final_region': model.region_names[final],
            'final_region_growth_rate': rates[final],
            'unstable_regions': sorted(r for r, g in rates.items() if g > 0)}


class CommandLog:
    """The command applied at each step of a running plant, kept for :func:`command_summary`
    at the end of a run (the same figures ``analyze`` gives from a bag, without one).

    Rows are stored in blocks of :attr:`BLOCK` steps: adding one is O(1) and allocates only
    once per block; a 1 kHz hour of one channel is 29 MB.

    Parameters
    ----------
    n : int
        Command channels.
    """

    BLOCK = 8192

    def __init__(self, n):
        self.n = n
        self.clear()

    def clear(self):
        """Forget every row (a reset of the run)."""
        self._blocks, self._fill, self._first = [], self.BLOCK, None

    def add(self, k, u):
        """The command ``u`` held over step ``k`` (steps are added in order, once each)."""
        if self._first is None:
            self._first = k
        if self._fill == self.BLOCK:
            self._blocks.append(np.empty((self.BLOCK, self.n)))
            self._fill = 0
        self._blocks[-1][self._fill] = u
        self._fill += 1

    def __len__(self):
        return max(len(self._blocks) - 1, 0) * self.BLOCK + (self._fill if self._blocks else 0)

    def values(self):
        """``(first step, ndarray (N, n))`` of the rows added."""
        if not self._blocks:
            return 0, np.zeros((0, self.n))
        rows = np.concatenate(self._blocks)[:len(self)]
        return self._first, rows

    def summary(self, dt, names, limit=None, units=None):
        """:func:`command_summary` of the rows added, at times ``k dt``."""
        first, rows = self.values()
        t = (first + np.arange(len(rows))) * dt
        return command_summary(t, rows, names, None, limit, units)


def command_summary(t, commands, names, settle_time=None, limit=None, units=None):
    """RMS, peak and time at the limit of each command channel.

    Parameters
    ----------
    t : ndarray (N,)
    commands : ndarray (N, m)
        The controller's command of each step (NaN: a step without a recorded command).
    names : list of str
        The channels (the model's inputs).
    settle_time : float, optional
        Start of the part the RMS is taken over (default: the second half, as the RMS of the
        coordinates).
    limit : float, optional
        The command's saturation limit ``|u| <= limit`` (a controller's ``command_limit``);
        None: no limit known, ``time_at_limit`` is None.
    units : dict, optional
        ``{name: unit}``.

    Returns
    -------
    dict
        ``{name: {'rms', 'peak', 'time_at_limit', 'limit', 'unit', 'samples'}}``: RMS about
        zero of the settled part, ``max |u|`` and the time [s] with ``|u|`` at the limit
        (within 1e-9 relative) over the whole run, ``samples`` the steps with a command.
    """
    t = np.asarray(t, float)
    u = np.asarray(commands, float).reshape(len(t), -1 if len(t) else len(names))
    sl = settled_slice(t, settle_time) if len(t) else slice(0, 0)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    units = units or {}
    out = {}
    for i, name in enumerate(names):
        col = u[:, i]
        have = np.isfinite(col)
        tail = col[sl][np.isfinite(col[sl])]
        at = None
        if limit is not None:
            at = float(np.count_nonzero(np.abs(col[have]) >= limit * (1 - 1e-9)) * dt)
        out[name] = {'rms': float(np.sqrt(np.mean(tail ** 2))) if tail.size else None,
                     'peak': float(np.max(np.abs(col[have]))) if have.any() else None,
                     'time_at_limit': at, 'limit': limit, 'unit': units.get(name, ''),
                     'samples': int(have.sum())}
    return out
