"""The gust with its delays: the gust column split into stations along the flow.

A gust frozen in the air reaches a box at ``x`` (aft of the reference point) ``x / U`` after
the reference point, so the gust column of the doublet lattice carries the phase lag
``exp(-i k x / b)`` of every box. That factor is a pure delay: no rational function of p
holds it over a wide k range, and it is the reason a fitted gust column fits worst. Split
into stations ``x_j``, each column ``Q_j(ik)`` (the forces of the boxes nearest station j,
with their phase relative to ``x_j`` only) is smooth, fits like Q_hh, and

    Q_hG(ik) = sum_j Q_j(ik) exp(-i k x_j / b)                       (exact)

so station j's inputs are the gust delayed by ``tau_j = x_j / U``. In the time domain the
delay is applied to the inputs, not fitted: offline and for the plant's schedule the
disturbances are functions of time, sampled at ``t - tau_j`` (exact); a gust streamed to the
plant step by step is delayed on the step grid (:class:`DelayLine`: whole steps exactly,
the fraction of a step by linear interpolation).

The station inputs of a model are ``gust_velocity``, ``gust_velocity_dot``,
``gust_velocity_ddot`` (station 0, the reference point) then the same names with ``.s1``,
``.s2`` ... (:func:`gust_input_names`).

References
----------
W. P. Rodden and E. H. Johnson, MSC/Nastran Aeroelastic Analysis User's Guide (1994), ch. 2
(the gust's phase lag at each box).
M. Karpel, "Time-domain aeroservoelastic modeling using weighted unsteady aerodynamic
forces", J. Guidance 13(1), 1990 (gust delays kept out of the rational approximation).
"""
import numpy as np

__all__ = ['GUST_INPUTS', 'gust_input_names', 'station_delays', 'station_rows', 'DelayLine',
           'combined_column']

#: The gust's inputs at its reference point: velocity [m/s] and its two time derivatives.
GUST_INPUTS = ('gust_velocity', 'gust_velocity_dot', 'gust_velocity_ddot')


def gust_input_names(n_columns):
    """The gust's input names: three for a fitted column, three per station."""
    names = list(GUST_INPUTS)
    for s in range(1, n_columns):
        names += [f'{g}.s{s}' for g in GUST_INPUTS]
    return names


def station_delays(model, speed):
    """The delays ``x_j / U`` [s] of the gust's stations (``[0.0]`` for a fitted column)."""
    stations = model.aero.gust_stations
    if stations is None:
        return np.zeros(1)
    if speed is None:
        raise ValueError('a gust on a model with gust stations needs its airspeed (speed)')
    return np.asarray(stations, float) / float(speed)


def station_rows(sample, t, delays):
    """The gust inputs (len(t), 3 n_stations) of a gust ``sample(t) -> (w, w', w'')`` at
    times ``t``: station j's three columns sampled at ``t - delays[j]``.
    """
    t = np.asarray(t, float)
    out = np.empty((t.size, 3 * len(delays)))
    for j, tau in enumerate(delays):
        w, wd, wdd = sample(t - tau if tau else t)
        out[:, 3 * j] = w
        out[:, 3 * j + 1] = wd
        out[:, 3 * j + 2] = wdd
    return out


def combined_column(Qs, k, reference_length, stations):
    """``sum_j Q_j(ik) exp(-i k x_j / b)`` (n_k, n, 1): the gust column at the reference point
    of a table of station columns ``Qs`` (n_k, n, n_stations).
    """
    k = np.asarray(k, float)
    phase = np.exp(-1j * np.outer(k, np.asarray(stations, float)) / reference_length)
    return np.einsum('knj,kj->kn', Qs, phase)[:, :, None]


class DelayLine:
    """The gust of each station from a gust streamed step by step (the plant's ``gust``
    topic): station j's value at step k is the streamed value of step ``k - tau_j / dt``,
    whole steps exactly, a fraction of a step by linear interpolation between its two
    neighbours. Before the first value the line holds zeros (the air at rest).

    Parameters
    ----------
    delays : array_like (n_stations,)
        Seconds, >= 0.
    dt : float
        The step [s].
    """

    def __init__(self, delays, dt):
        d = np.asarray(delays, float) / float(dt)
        if np.any(d < 0) or not np.all(np.isfinite(d)):
            raise ValueError(f'gust station delays must be finite and >= 0, got {delays}')
        self.whole = np.floor(d).astype(int)
        self.frac = d - self.whole
        self.size = int(self.whole.max()) + 2
        self.reset()

    def reset(self):
        self.buffer = np.zeros((self.size, 3))
        self.head = 0          # the row of the latest value

    def push(self, gust):
        """Store the current step's gust ``(w, w', w'')`` and return the stations' values
        (n_stations, 3) for this step.
        """
        self.head = (self.head + 1) % self.size
        self.buffer[self.head] = gust
        a = self.buffer[(self.head - self.whole) % self.size]
        b = self.buffer[(self.head - self.whole - 1) % self.size]
        f = self.frac[:, None]
        return (1.0 - f) * a + f * b
