"""Linear flutter analysis of the sub-linear systems (eigenvalues of the state matrix).

For each region the eigenvalues of A(U) are computed over a range of airspeeds (the "p method"
on the Roger state-space). The flutter speed is the first airspeed where an eigenvalue crosses
into the right half-plane, refined by Brent's method on the largest real part; its frequency
is the imaginary part of that eigenvalue. A real eigenvalue crossing is reported as static
divergence (frequency 0).
"""
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .. import defaults
from ..model.statespace import aeroelastic_system

__all__ = ['FlutterResult', 'eigenvalues', 'growth_rate', 'RIGID_BODY_TOLERANCE',
           'first_instability', 'flutter_point', 'flutter_analysis',
           'parameter_sweep', 'modal_table']

_OSC = 1e-6  # rad/s: eigenvalues with a smaller imaginary part count as non-oscillatory
#: rad/s: eigenvalues of smaller modulus are rigid-body modes of a free structure (a free
#: plunge has a zero eigenvalue at every airspeed; round-off must not make it a divergence)
RIGID_BODY_TOLERANCE = 1e-7


def growth_rate(lam):
    """Largest real part of the eigenvalues ``lam``, rigid-body (|lambda| ~ 0) ones left out."""
    lam = np.asarray(lam)
    keep = np.abs(lam) > RIGID_BODY_TOLERANCE
    return float(np.max(lam[keep].real)) if np.any(keep) else -np.inf


@dataclass
class FlutterResult:
    """Flutter of one region: ``flutter_speed`` [m/s] and ``flutter_frequency`` [Hz] (None if
    stable over the range), plus the modal frequencies [Hz] and damping ratios over speed.
    """

    region: str
    flutter_speed: float
    flutter_frequency: float
    kind: str                  # 'flutter', 'divergence' or 'none'
    speeds: np.ndarray
    frequency: np.ndarray      # (n_speeds, n_modes) Hz, NaN-padded
    damping: np.ndarray        # (n_speeds, n_modes) damping ratio -Re/|lambda|
    oscillatory_speed: float = None      # first oscillatory instability (flutter proper)
    oscillatory_frequency: float = None

    def as_dict(self):
        return {'name': self.region, 'flutter_speed': self.flutter_speed,
                'flutter_frequency': self.flutter_frequency, 'kind': self.kind,
                'oscillatory_speed': self.oscillatory_speed,
                'oscillatory_frequency': self.oscillatory_frequency}


def eigenvalues(model, speed, region):
    """Eigenvalues of the region's state matrix at ``speed``."""
    return np.linalg.eigvals(aeroelastic_system(model, speed, region).A)


def first_instability(growth, speeds, xtol=1e-6, rtol=1e-10):
    """First airspeed where ``growth(u)`` turns positive, refined by Brent's method.

    Parameters
    ----------
    growth : callable
        ``growth(u) -> float``, positive when unstable (largest real part, or ``|z| - 1``).
    speeds : iterable of float
        Increasing airspeeds to scan.

    Returns
    -------
    float or None
        The crossing, the first speed if already unstable there, None if stable throughout.
    """
    prev = None
    for u in speeds:
        if growth(u) > 0:
            return float(u) if prev is None else brentq(growth, prev, u, xtol=xtol, rtol=rtol)
        prev = u
    return None


def flutter_point(model, region, speeds, oscillatory=False):
    """First instability of ``region`` over the increasing ``speeds``.

    Parameters
    ----------
    oscillatory : bool
        Only oscillatory roots (flutter proper); a real root crossing (static divergence)
        is then ignored.

    Returns
    -------
    speed, frequency, kind : float or None, float or None, str
    """
    def growth(u):
        lam = eigenvalues(model, u, region)
        if oscillatory:
            lam = lam[np.abs(lam.imag) > _OSC]
        return growth_rate(lam)
    ucrit = first_instability(growth, speeds)
    if ucrit is None:
        return None, None, 'none'
    # just past the crossing (far enough that a diverging real root has left the
    # rigid-body tolerance around zero)
    lam = eigenvalues(model, ucrit * (1 + 1e-6), region)
    if oscillatory:
        lam = lam[np.abs(lam.imag) > _OSC]
    lam = lam[np.abs(lam) > RIGID_BODY_TOLERANCE]
    crit = lam[np.argmax(lam.real)]
    if abs(crit.imag) < _OSC:
        return ucrit, 0.0, 'divergence'
    return ucrit, float(abs(crit.imag) / (2 * np.pi)), 'flutter'


def modal_table(model, region, speeds):
    """Frequencies [Hz] and damping ratios of the oscillatory eigenvalues over ``speeds``,
    sorted by frequency at each speed (rows NaN-padded to the largest count).
    """
    rows_f, rows_z = [], []
    for u in speeds:
        lam = eigenvalues(model, u, region)
        osc = lam[lam.imag > _OSC]
        osc = osc[np.argsort(osc.imag)]
        rows_f.append(osc.imag / (2 * np.pi))
        rows_z.append(-osc.real / np.abs(osc))
    width = max(len(r) for r in rows_f)
    pad = np.full((len(speeds), width), np.nan)
    f, z = pad.copy(), pad.copy()
    for i, (rf, rz) in enumerate(zip(rows_f, rows_z)):
        f[i, :len(rf)] = rf
        z[i, :len(rz)] = rz
    return f, z


def flutter_analysis(model, speeds=None, regions=None):
    """Flutter speed and frequency of each region.

    Parameters
    ----------
    model : Model
    speeds : array_like, optional
        Increasing airspeeds [m/s] to scan; default :data:`aeroservo_sim.defaults.FLUTTER_SPEEDS`
        (1 to 60 m/s in 0.25 m/s steps).
    regions : list of int, optional
        Which regions (default all).

    Returns
    -------
    list of FlutterResult
    """
    speeds = defaults.FLUTTER_SPEEDS if speeds is None else np.asarray(speeds, float)
    if speeds.ndim != 1 or speeds.size < 2 or np.any(np.diff(speeds) <= 0) or speeds[0] <= 0:
        raise ValueError('speeds must be positive and strictly increasing (at least two)')
    out = []
    for r in (range(len(model.regions)) if regions is None else regions):
        u, f, kind = flutter_point(model, r, speeds)
        uo, fo = (u, f) if kind != 'divergence' else flutter_point(model, r, speeds, True)[:2]
        freq, damp = modal_table(model, r, speeds)
        out.append(FlutterResult(model.regions[r].name, u, f, kind, speeds, freq, damp, uo, fo))
    return out


def parameter_sweep(model, name, values, speeds=None, region=None, progress=None):
    """Flutter speed and frequency of one region as a named model parameter varies.

    Parameters
    ----------
    model : Model
    name : str
        A parameter of the model file's ``parameters`` section (e.g. ``K_beta``).
    values : array_like
    speeds : array_like, optional
        As in :func:`flutter_analysis`.
    region : int, optional
        Default: the model's ``nominal_region``.
    progress : callable, optional
        Called with (done, total).

    Returns
    -------
    list of dict
        ``{'value', 'flutter_speed', 'flutter_frequency'}`` per value.
    """
    speeds = defaults.FLUTTER_SPEEDS if speeds is None else np.asarray(speeds, float)
    region = model.nominal_region if region is None else region
    points = []
    for i, v in enumerate(values):
        m = model.with_parameters(**{name: float(v)})
        u, f, _ = flutter_point(m, region, speeds)
        points.append({'value': float(v), 'flutter_speed': u, 'flutter_frequency': f})
        if progress:
            progress(i + 1, len(values))
    return points
