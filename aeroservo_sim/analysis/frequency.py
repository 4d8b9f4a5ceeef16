"""The linear gust response of one region in the frequency domain, from the tabulated forces.

The time integration sees the aerodynamics through their rational (Roger) approximation; this
module solves the same structure with the tabulated ``Q_hh(ik)`` and ``Q_hG(ik)`` themselves,
interpolated linearly in k, frequency by frequency, so the two side by side tell whether a
gust response is the aerodynamics' or the fit's (as :mod:`aeroservo_sim.analysis.pk` does for
flutter).

For each frequency omega of an FFT grid, with ``k = omega b / U`` and ``q = rho U^2 / 2``,

    Z(omega) X(omega) = q Q_hG(ik) W_g(omega) / U,
    Z(omega) = -omega^2 M + i omega B + K - q Q_hh(ik),

the model's convention (:mod:`aeroservo_sim.model.statespace`: the gust column is the force
per unit gust angle ``w_g / U``, and the travel of the gust front from the aerodynamic origin
to each box, ``exp(-i k x / b)``, is inside ``Q_hG``). ``W_g`` is the Fourier transform of the
gust velocity at that origin, delay, length and amplitude as the simulation applies them; the
transform convention is ``e^{+i omega t}`` harmonic motion (``s = i omega``, as the table's
``Q(ik)`` and numpy's FFT). The coordinates come back in the time domain by the inverse FFT,
``xi(t_n) = irfft(X)_n / dt``, and the outputs from them exactly as the model defines them:
displacement ``w . xi``, velocity ``w . xi'``, acceleration ``w . xi''`` (``-omega^2 X``), load
``w . K_r xi``, all as deviations from the state before the gust (the trim of a trimmed run).

Rigid-body coordinates (no stiffness and no steady aerodynamic force, such as the free plunge
of the strut-braced wing) make ``Z(0)`` singular: their displacement after a gust is a step.
For them the unknown is the rate ``V = i omega X``, finite at omega = 0 (the column of Z is
divided by ``i omega``; at omega = 0 its limit, which the first interval of the linear table
gives exactly), and the displacement is its running integral in time (the trapezoidal rule),
from rest before the gust, as the time simulation integrates the free coordinate.

The record is periodic: it must be long enough for the response to decay before it wraps
around (``record``; by default eight gust durations past the end of the requested window);
:attr:`FrequencyResponse.wraparound` says how much is left at the record's end.

References
----------
R. L. Bisplinghoff, H. Ashley and R. L. Halfman, Aeroelasticity, Addison-Wesley, 1955,
ch. 10 (the response to a discrete gust by Fourier superposition of the harmonic solution).
F. M. Hoblit, Gust Loads on Aircraft: Concepts and Applications, AIAA Education Series, 1988,
ch. 2 and 4 (frequency-response gust analysis; the 1-cosine gust).
W. P. Rodden and E. H. Johnson, MSC/NASTRAN Aeroelastic Analysis User's Guide, 1994, ch. 5
(dynamic aeroelastic response: linear interpolation of the tabulated Q(ik) in k, the gust's
phase lag at each box inside the gust column).
"""
from dataclasses import dataclass, field

import numpy as np
from scipy.fft import irfft, next_fast_len, rfftfreq, rfft

from .pk import table_interpolator

__all__ = ['FrequencyResponse', 'gust_response', 'gust_transform', 'aero_table',
           'TABLES', 'ResponseDifference', 'response_difference', 'signal_histories']

#: Which table the frequency-domain solution interpolates: ``auto`` (the model's dense
#: verification table ``aero.verify_k / verify_Q / verify_Qg`` where it has one, else the
#: fitted table), ``table`` (the table the Roger fit was made to), ``verify`` (the dense
#: verification table; an error without one).
TABLES = ('auto', 'table', 'verify')


@dataclass
class FrequencyResponse:
    """A gust response computed in the frequency domain (named signals, as SimulationResult).

    Attributes
    ----------
    t : ndarray (n_t,)
        Times [s] of the requested window, from 0 at ``dt``.
    y : ndarray (n_t, n_outputs)
        The model's outputs, deviations from the state before the gust (their units).
    x : ndarray (n_t, 3 n)
        Coordinates, rates and accelerations ``[xi, xi', xi'']``.
    outputs, coordinates : list of str
    speed : float
        Airspeed [m/s].
    region : str
    table : {'table', 'verify'}
        The table interpolated.
    k_max : float
        Its highest reduced frequency; above it the end interval extends linearly.
    rigid : list of int
        The coordinates solved for their rate (rigid-body, free).
    record : float
        Length of the periodic FFT record [s].
    wraparound : float
        Largest ``|y|`` over the last tenth of the record over the largest ``|y|`` in the
        window, the largest over the outputs: what has not decayed when the record wraps
        around, or a precursor before t = 0 (interpolated forces are not exactly causal)
        that the periodic record puts there (outputs of the free displacement, which keep
        a step, are left out).
    omega : ndarray (n_w,)
        The FFT frequencies [rad/s].
    meta : dict
    """

    t: np.ndarray
    y: np.ndarray
    x: np.ndarray
    outputs: list
    coordinates: list
    speed: float
    region: str
    table: str
    k_max: float
    rigid: list
    record: float
    wraparound: float
    omega: np.ndarray
    meta: dict = field(default_factory=dict)

    def output(self, name):
        """Time history of one output by name."""
        return self.y[:, self.outputs.index(name)]


def aero_table(model, table='auto'):
    """``(name, k, Q_hh, Q_hG)`` of the table to interpolate (see :data:`TABLES`).

    Raises
    ------
    ValueError
        For an unknown choice, a model without tabulated forces or without a gust column, or
        ``verify`` on a model without a verification table.
    """
    if table not in TABLES:
        raise ValueError(f'table must be one of {TABLES}, got {table!r}')
    name, k, Q, Qg = _station_table(model, table)
    if Qg.shape[2] > 1:             # a gust split into stations: the column at its reference
        from ..model.gust_stations import combined_column
        Qg = combined_column(Qg, k, model.aero.reference_length, model.aero.gust_stations)
    return name, k, Q, Qg


def _station_table(model, table):
    aero = model.aero
    dense = [getattr(aero, f, None) for f in ('verify_k', 'verify_Q', 'verify_Qg')]
    if table == 'verify' or (table == 'auto' and all(a is not None for a in dense)):
        if any(a is None for a in dense):
            raise ValueError(f'{model.source}: the model has no verification table '
                             '(aerodynamics verify_k, verify_Q, verify_Qg)')
        return ('verify', *(np.asarray(a) for a in dense))
    if aero.table_k is None or aero.table_Q is None:
        raise ValueError(f'{model.source}: the frequency-domain response needs tabulated '
                         f'forces (aerodynamics type {aero.kind!r} has none)')
    if aero.table_Qg is None:
        raise ValueError(f'{model.source}: the model has no gust column Q_hG (set '
                         'aerodynamics.gust: true)')
    return 'table', np.asarray(aero.table_k), np.asarray(aero.table_Q), \
        np.asarray(aero.table_Qg)


def gust_transform(gust, omega, dt=None):
    """Fourier transform ``W_g(omega) = int w_g(t) e^{-i omega t} dt`` [m] of a gust.

    Parameters
    ----------
    gust : OneMinusCosineGust or object with ``sample(t) -> (w, w', w'')``
        A 1-cosine gust is transformed exactly,

            W_g = -(w0 T / 2) sinc(x) / (x^2 - 1) e^{-i omega (t_d + T / 2)},
            x = omega T / (2 pi),

        with the gust duration ``T = L / U`` and its delay ``t_d`` (the removable
        singularities at x = 0 and 1 taken by ``sinc(x) / (x^2 - 1) = -sinc(x - 1) /
        (x (x + 1))``); any other gust by the FFT of its samples at ``dt`` (as the
        simulation samples it: at the step midpoints, held over the step).
    omega : ndarray
        Frequencies [rad/s], those of ``rfftfreq(n, dt)`` for a sampled gust.
    dt : float, optional
        Sample time [s] of a sampled gust.

    References
    ----------
    F. M. Hoblit, Gust Loads on Aircraft, AIAA, 1988, sec. 4.2 (the 1-cosine gust).
    """
    omega = np.asarray(omega, float)
    from ..engine.disturbances import OneMinusCosineGust
    if isinstance(gust, OneMinusCosineGust):
        T = gust.length / gust.speed
        x = omega * T / (2 * np.pi)
        with np.errstate(divide='ignore', invalid='ignore'):
            shape = np.where(x < 0.5, np.sinc(x) / (x * x - 1),
                             -np.sinc(x - 1) / (x * (x + 1)))
        return -0.5 * gust.amplitude * T * shape * np.exp(-1j * omega * (gust.delay + 0.5 * T))
    if dt is None:
        raise ValueError('a sampled gust needs the sample time dt')
    n = 2 * (omega.size - 1)
    t = np.arange(n) * dt
    w = np.asarray(gust.sample(t + 0.5 * dt)[0], float)
    return rfft(w) * dt


def _region_index(model, region):
    if region is None:
        return model.nominal_region
    return model.region_names.index(region) if isinstance(region, str) else int(region)


def _free_coordinates(model, ridx, Q0):
    """Coordinates with no stiffness and no steady aerodynamic force: rigid-body, free."""
    from .trim import rigid_coordinates
    scale = max(np.max(np.abs(Q0)), 1e-300)
    return [i for i in rigid_coordinates(model, ridx)
            if np.max(np.abs(Q0[:, i])) <= 1e-9 * scale]


def _harmonic_solution(model, speed, reg, gaf, gaf_g, omega, rigid, chunk=2048):
    """``X(omega)`` per unit ``W_g`` (n_w, n); the ``rigid`` columns are rates ``i omega X``."""
    n = model.n
    q = 0.5 * model.density * speed ** 2
    b = model.aero.reference_length
    M, B, K = reg.M, reg.B, reg.K
    out = np.empty((omega.size, n), complex)
    floor = 1e-9 * max(omega[-1], 1.0)
    for lo in range(0, omega.size, chunk):
        w = np.maximum(omega[lo:lo + chunk], floor)   # omega = 0: the rate columns' limit
        k = w * b / speed
        Z = (-w[:, None, None] ** 2 * M + 1j * w[:, None, None] * B + K
             - q * gaf(k))
        if rigid:
            Z[:, :, rigid] /= 1j * w[:, None, None]
        rhs = (q / speed) * gaf_g(k)[:, :, 0]
        out[lo:lo + chunk] = np.linalg.solve(Z, rhs[:, :, None])[:, :, 0]
    return out


def gust_response(model, speed, gust, duration, dt=1e-3, region=None, table='auto',
                  record=None):
    """The linear response of one region to a gust, in the frequency domain (no rational fit).

    Parameters
    ----------
    model : Model
        With tabulated forces and a gust column.
    speed : float
        Airspeed U [m/s], > 0.
    gust : OneMinusCosineGust or object with ``sample(t)``
        The gust as the time simulation takes it (:func:`gust_transform`).
    duration : float
        Length [s] of the window returned, from t = 0.
    dt : float
        Time step [s] of the FFT grid (and of the window).
    region : int or str, optional
        The region whose structure is solved; the model's nominal region by default.
    table : {'auto', 'table', 'verify'}
        See :data:`TABLES`.
    record : float, optional
        Length [s] of the zero-padded periodic record; by default ``duration`` plus eight
        gust durations (or plus ``duration`` for a gust without a length), rounded up to a
        fast FFT size.

    Returns
    -------
    FrequencyResponse

    Raises
    ------
    ValueError
        For a speed, duration, step or record that is not positive, a record shorter than
        ``duration``, or no table to interpolate (:func:`aero_table`).
    """
    for name, v in (('speed', speed), ('duration', duration), ('dt', dt)):
        if not v > 0:
            raise ValueError(f'{name} must be > 0, got {v}')
    ridx = _region_index(model, region)
    reg = model.regions[ridx]
    name, k_tab, Q_tab, Qg_tab = aero_table(model, table)
    gaf = table_interpolator(k_tab, Q_tab, 'linear')
    gaf_g = table_interpolator(k_tab, Qg_tab, 'linear')
    if record is None:
        length = getattr(gust, 'length', None)
        pad = 8.0 * length / speed if length else duration
        record = duration + pad + getattr(gust, 'delay', 0.0)
    if not record >= duration:
        raise ValueError(f'record must be at least duration = {duration} s, got {record}')
    nt = next_fast_len(int(np.ceil(record / dt)) + 1, real=True)
    nt += nt % 2
    omega = 2 * np.pi * rfftfreq(nt, dt)
    rigid = _free_coordinates(model, ridx, np.asarray(gaf(np.zeros(1)))[0])
    H = _harmonic_solution(model, speed, reg, gaf, gaf_g, omega, rigid)
    X = H * gust_transform(gust, omega, dt)[:, None]
    iw = 1j * omega[:, None]
    elastic = np.ones(model.n, bool)
    elastic[rigid] = False
    # displacements, rates, accelerations: elastic columns hold X, rigid ones V = i omega X
    disp = np.where(elastic, X, 0.0)
    rate = np.where(elastic, iw * X, X)
    acc = iw * rate
    xi, xd, xdd = (irfft(S, n=nt, axis=0) / dt for S in (disp, rate, acc))
    for i in rigid:                       # from rest: the running integral of the rate
        xi[1:, i] = np.cumsum(0.5 * (xd[1:, i] + xd[:-1, i])) * dt
    Y = np.empty((nt, len(model.outputs)))
    steps = []
    for j, o in enumerate(model.outputs):
        w = np.asarray(o.coefficients, float)
        if o.kind == 'displacement':
            Y[:, j] = xi @ w
            if np.any(w[rigid] != 0):
                steps.append(j)
        elif o.kind == 'velocity':
            Y[:, j] = xd @ w
        elif o.kind == 'acceleration':
            Y[:, j] = xdd @ w
        else:                             # load: the region's elastic restoring force
            Y[:, j] = xi @ (w @ reg.K)
    nw = int(round(duration / dt)) + 1
    tail = slice(nt - max(nt // 10, 1), nt)
    peak = np.max(np.abs(Y[:nw]), axis=0)
    late = np.max(np.abs(Y[tail]), axis=0)
    ratios = [late[j] / peak[j] for j in range(Y.shape[1])
              if j not in steps and peak[j] > 0]
    return FrequencyResponse(
        t=np.arange(nw) * dt, y=Y[:nw], x=np.hstack([xi[:nw], xd[:nw], xdd[:nw]]),
        outputs=[o.name for o in model.outputs], coordinates=list(model.coordinate_names),
        speed=float(speed), region=reg.name, table=name, k_max=float(k_tab[-1]),
        rigid=list(rigid), record=float(nt * dt), wraparound=float(max(ratios, default=0.0)),
        omega=omega, meta={'n_fft': nt, 'n_k': int(k_tab.size)})


@dataclass
class ResponseDifference:
    """How far a response ``y`` is from a reference ``y_ref`` on the same times.

    Attributes
    ----------
    rms : float
        RMS of ``y - y_ref`` over the RMS of ``y_ref``.
    peak_max, peak_min : float
        ``max(y) / max(y_ref) - 1`` and ``min(y) / min(y_ref) - 1``: the relative error of
        the largest positive and the largest negative excursion (e.g. the strut's rebound and
        its tension peak).
    ref_max, ref_min : float
        ``max(y_ref)`` and ``min(y_ref)``.
    """

    rms: float
    peak_max: float
    peak_min: float
    ref_max: float
    ref_min: float

    @property
    def worst_peak(self):
        """The larger of ``|peak_max|`` and ``|peak_min|``."""
        return max(abs(self.peak_max), abs(self.peak_min))

    def __str__(self):
        return (f'RMS {100 * self.rms:.1f} %, max {100 * self.peak_max:+.1f} %, '
                f'min {100 * self.peak_min:+.1f} %')


def response_difference(y, y_ref):
    """:class:`ResponseDifference` of ``y`` from ``y_ref`` (equal shapes, 1-D).

    Raises
    ------
    ValueError
        For different shapes, or a reference that is zero throughout.
    """
    y, y_ref = np.asarray(y, float), np.asarray(y_ref, float)
    if y.shape != y_ref.shape or y.ndim != 1:
        raise ValueError(f'y has shape {y.shape} but should be {y_ref.shape} (1-D)')
    scale = np.sqrt(np.mean(y_ref ** 2))
    if not scale > 0:
        raise ValueError('the reference response is zero throughout')
    hi, lo = float(y_ref.max()), float(y_ref.min())
    return ResponseDifference(float(np.sqrt(np.mean((y - y_ref) ** 2)) / scale),
                              float(y.max() / hi - 1) if hi > 0 else float('nan'),
                              float(y.min() / lo - 1) if lo < 0 else float('nan'), hi, lo)


def signal_histories(model, result, signals, rigid=(), datum=True):
    """Named time histories of a run or a :class:`FrequencyResponse`, to compare the two.

    Parameters
    ----------
    model : Model
    result : SimulationResult or FrequencyResponse
        With ``y``, ``outputs`` and ``x`` (coordinates first).
    signals : dict
        ``label -> output name`` (that output), or ``label -> (output name, 'elastic')``: the
        output's coefficients on the coordinates, the ``rigid`` ones left out (e.g. the
        elastic deflection of the point whose acceleration the output is).
    rigid : sequence of int
        Coordinates left out of the ``elastic`` signals (:attr:`FrequencyResponse.rigid`).
    datum : bool
        Deviations from the first sample (the trim of a trimmed run); a frequency-domain
        response is one already.

    Returns
    -------
    dict
        ``label -> ndarray (n_t,)``.
    """
    y, xi = result.y, result.x[:, :model.n]
    if datum:
        y, xi = y - y[0], xi - xi[0]
    by_name = {o.name: o for o in model.outputs}
    out = {}
    for label, spec in signals.items():
        if isinstance(spec, str):
            out[label] = y[:, result.outputs.index(spec)]
            continue
        name, part = spec
        if part != 'elastic':
            raise ValueError(f"signal {label!r}: the part must be 'elastic', got {part!r}")
        w = np.array(by_name[name].coefficients, float)
        w[list(rigid)] = 0.0
        out[label] = xi @ w
    return out
