"""Linear analysis of the digital closed loop (plant sub-system + controller + delay).

The loop is the one the simulation and the ROS graph run: a zero-order hold at the plant's dt,
``y[k] = C x[k]`` (sensors without feedthrough of the command), a discrete controller
``xc[k+1] = Ac xc + Bc y``, ``u[k] = Cc xc + Dc y`` and a transport delay of ``d`` steps
(``u_applied[k] = u[k - d]``). Its state matrix, in ``[x, xc, u[k-1] ... u[k-d]]``, gives the
closed-loop eigenvalues ``z``; the equivalent continuous eigenvalues are ``ln(z) / dt``. The
closed-loop flutter speed is the first airspeed where ``max |z|`` exceeds 1.

References
----------
G. F. Franklin, J. D. Powell and M. L. Workman, Digital Control of Dynamic Systems, 3rd ed.,
1998, ch. 4 and 8 (sampled-data loops, delays as states).
"""
import numpy as np

from ..model.database import build_subsystems
from .flutter import first_instability

__all__ = ['closed_loop_matrix', 'closed_loop_eigenvalues', 'closed_loop_flutter',
           'delay_sweep']


def closed_loop_matrix(sub, region, controller, delay_steps=0):
    """State matrix of the sampled closed loop of one region.

    Parameters
    ----------
    sub : SubSystems
    region : int
    controller : object with ``linear_form()`` -> (Ac, Bc, Cc, Dc)
    delay_steps : int
        Transport delay of the command, in steps.
    """
    if not hasattr(controller, 'linear_form'):
        raise ValueError('closed-loop eigenvalues need a linear controller (zero, gain, '
                         'state_space); this one has no linear_form()')
    Ac, Bc, Cc, Dc = (np.atleast_2d(m) for m in controller.linear_form())
    nc_in = Cc.shape[0]                       # command channels = the model's input channels
    Ad, Bd, C, D = sub.Ad[region], sub.Bd[region][:, :nc_in], sub.C[region], \
        sub.D[region][:, :nc_in]
    if np.any(D):
        raise ValueError('the sensors feed the command through (D != 0): the sampled loop '
                         'would be algebraic; use sensors without feedthrough')
    n, m, d = Ad.shape[0], Ac.shape[0], int(delay_steps)
    size = n + m + d * nc_in
    M = np.zeros((size, size))
    xs, cs = slice(0, n), slice(n, n + m)
    # the command computed from the present sensors and controller state
    Ku_x = Dc @ C                             # (nu, n)
    Ku_c = Cc                                 # (nu, m)
    M[cs, xs] = Bc @ C
    M[cs, cs] = Ac
    M[xs, xs] = Ad
    if d == 0:
        M[xs, xs] += Bd @ Ku_x
        M[xs, cs] = Bd @ Ku_c
    else:
        first = slice(n + m, n + m + nc_in)
        last = slice(n + m + (d - 1) * nc_in, n + m + d * nc_in)
        M[xs, last] = Bd                     # the oldest command is applied
        M[first, xs] = Ku_x
        M[first, cs] = Ku_c
        for j in range(1, d):
            M[n + m + j * nc_in:n + m + (j + 1) * nc_in,
              n + m + (j - 1) * nc_in:n + m + j * nc_in] = np.eye(nc_in)
    return M


def closed_loop_eigenvalues(model, speed, dt, controller, region=None, delay_steps=0):
    """Discrete closed-loop eigenvalues z of a region (default the nominal one)."""
    region = model.nominal_region if region is None else region
    sub = build_subsystems(model, speed, dt)
    return np.linalg.eigvals(closed_loop_matrix(sub, region, controller, delay_steps))


def closed_loop_flutter(model, dt, controller, speeds=None, region=None, delay_steps=0):
    """First airspeed at which the sampled closed loop goes unstable.

    Returns
    -------
    speed, frequency : float or None
        [m/s] and [Hz] (the unstable eigenvalue's angle / (2 pi dt)); None if stable over
        ``speeds`` (default 1 ... 60 m/s in 0.5 m/s steps).
    """
    speeds = np.arange(1.0, 60.0 + 1e-9, 0.5) if speeds is None else np.asarray(speeds, float)

    def growth(u):
        z = closed_loop_eigenvalues(model, u, dt, controller, region, delay_steps)
        return float(np.max(np.abs(z))) - 1.0

    ucrit = first_instability(growth, speeds, xtol=1e-5, rtol=4 * np.finfo(float).eps)
    if ucrit is None:
        return None, None
    z = closed_loop_eigenvalues(model, ucrit * (1 + 1e-7), dt, controller, region, delay_steps)
    crit = z[np.argmax(np.abs(z))]
    return ucrit, float(abs(np.angle(crit)) / (2 * np.pi * dt))


def delay_sweep(model, dt, controller, delays, speeds=None, region=None):
    """Closed-loop flutter speed and frequency for each transport delay (in steps)."""
    out = []
    for d in delays:
        u, f = closed_loop_flutter(model, dt, controller, speeds, region, int(d))
        first = float(np.asarray(speeds if speeds is not None else [1.0], float)[0])
        out.append({'delay_steps': int(d), 'delay_s': int(d) * dt, 'flutter_speed': u,
                    'flutter_frequency': f,
                    'unstable_at_lowest_speed': u is not None and u <= first})
    return out
