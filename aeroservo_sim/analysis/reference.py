"""An independent reference integrator: scipy ``solve_ivp`` with events at region boundaries.

Integrates the continuous piecewise-linear system ``x' = A_r x + B_r u + c_r`` region by
region (DOP853 with tight tolerances), stopping at every boundary crossing and restarting in
the new region. Used by the convergence study, the tests and the benchmarks; it is slow.
"""
import numpy as np
from scipy.integrate import solve_ivp

__all__ = ['reference_solution']


def reference_solution(sub, x0, t_eval, u=None, rtol=1e-12, atol=1e-14, method='DOP853',
                       max_step=np.inf):
    """States at ``t_eval`` of the continuous switched system (the grid of ``sub``).

    Parameters
    ----------
    sub : SubSystems
        Uses its continuous matrices A, B, c, the map Cv and the breakpoints.
    x0 : ndarray (n_states,)
    t_eval : ndarray
        Increasing output times, starting at 0.
    u : ndarray (n_inputs,), ndarray (n_steps, n_inputs), or callable, optional
        Constant inputs (default zero); inputs held over each step of ``sub.dt`` (row k over
        ``[k dt, (k + 1) dt)``, as the discrete system holds them: the integration restarts
        where the held input changes); or a function ``u(t)`` for continuous forcing (e.g. a
        gust).
    rtol, atol : float
    method : str
    max_step : float
        Largest integrator step [s] (set it below the shortest input feature).

    Returns
    -------
    X : ndarray (len(t_eval), n_states)
    n_events : int
    """
    from ..model.regions import RegionGrid
    if u is None:
        u = np.zeros(sub.B.shape[2])
    t_eval = np.asarray(t_eval, float)
    t_end = float(t_eval[-1])
    held = not callable(u) and np.ndim(u) == 2
    if held:
        U = np.asarray(u, float)
        change = np.flatnonzero(np.any(np.diff(U, axis=0) != 0, axis=1)) + 1
        edges = [k * sub.dt for k in np.concatenate([[0], change])] + [t_end]
        segments = [(a, b, (lambda _t, u0=U[int(round(a / sub.dt))]: u0))
                    for a, b in zip(edges[:-1], edges[1:]) if b > a]
    else:
        u_of_t = u if callable(u) else (lambda _t, u0=np.asarray(u, float): u0)
        segments = [(0.0, t_end, u_of_t)]
    grid = RegionGrid.of(sub)
    x = np.asarray(x0, float).copy()
    r = grid.index(sub.Cv @ x)
    out = np.empty((t_eval.size, x.size))
    filled, n_events = 0, 0
    if t_eval[0] <= 0.0:
        out[0], filled = x, 1
    for t, t_stop, u_of_t in segments:
        while True:
            A, B, c = sub.A[r], sub.B[r], sub.c[r]
            events, owners = [], []
            for i in range(len(grid.breakpoints)):
                for edge, direction in zip(grid.bounds(r, i), (-1.0, 1.0)):
                    if np.isfinite(edge):
                        def ev(_t, y, i=i, b=edge):
                            return sub.Cv[i] @ y - b
                        ev.terminal = True
                        ev.direction = direction
                        events.append(ev)
                        owners.append(i)
            sol = solve_ivp(lambda tt, y: A @ y + B @ u_of_t(tt) + c, (t, t_stop), x,
                            method=method, rtol=rtol, atol=atol, events=events or None,
                            dense_output=True, max_step=max_step)
            stop = sol.t[-1]
            todo = t_eval[filled:]
            take = todo[(todo > t) & (todo <= stop)] if sol.status == 1 else \
                todo[(todo > t) & (todo <= t_stop)]
            if take.size:
                out[filled:filled + take.size] = sol.sol(take).T
                filled += take.size
            if sol.status != 1:
                x = sol.y[:, -1].copy()
                break
            t, x = stop, sol.y[:, -1].copy()
            n_events += 1
            hit = next(k for k in range(len(events)) if sol.t_events[k].size)
            # step into the neighbouring cell in the direction of the crossing
            r = grid.neighbour(r, owners[hit], events[hit].direction)
    if filled != t_eval.size:
        raise RuntimeError(f'the reference integrator filled {filled} of {t_eval.size} times')
    return out, n_events


def convergence_study(model, speed, dts, duration, x0=None, disturbances=None,
                      sample_every=0.008, modes=('step', 'event')):
    """Error of the switched discrete system against :func:`reference_solution`.

    Parameters
    ----------
    model : Model
    speed : float
    dts : sequence of float
        Time steps to test; ``sample_every`` must be a multiple of each.
    duration : float
    x0 : ndarray, optional
        Initial state (default zero).
    disturbances : list, optional
        Gusts / pilot inputs; held over each step at the step's midpoint.
    sample_every : float
        Interval [s] of the comparison instants.
    modes : sequence of {'step', 'event'}

    Returns
    -------
    dict
        ``{mode: [max error of the coordinates / their largest magnitude, per dt]}`` and
        ``'events'``: the crossings in the reference.
    """
    from ..model.database import build_subsystems
    from ..engine.disturbances import input_history
    from ..engine.switched import SwitchedSystem
    n = model.n
    sub = build_subsystems(model, speed, min(dts))
    x0 = np.zeros(sub.n_states) if x0 is None else np.asarray(x0, float)
    t_q = np.arange(0.0, duration + 1e-12, sample_every)

    def u_of_t(t):
        return input_history(model, disturbances, np.array([t]), sub.inputs)[0]

    X_ref, n_events = reference_solution(sub, x0, t_q, u=u_of_t if disturbances else None,
                                         max_step=sample_every / 8)
    scale = np.abs(X_ref[:, :n]).max()
    out = {'events': n_events, 'dts': list(map(float, dts))}
    for mode in modes:
        errors = []
        for dt in dts:
            s = build_subsystems(model, speed, dt)
            eng = SwitchedSystem(s, mode)
            steps = int(round(duration / dt))
            every = int(round(sample_every / dt))
            t = (np.arange(steps) + 0.5) * dt
            U = input_history(model, disturbances, t, s.inputs)
            x, r, err = x0.copy(), eng.region_of(x0), 0.0
            for k in range(steps):
                x, r = eng.step(x, U[k], r)
                if (k + 1) % every == 0:
                    err = max(err, np.abs(x[:n] - X_ref[(k + 1) // every, :n]).max())
            errors.append(err / scale)
        out[mode] = errors
    return out


def observed_order(dts, errors):
    """Least-squares slope of log(error) against log(dt)."""
    return float(np.polyfit(np.log(dts), np.log(errors), 1)[0])
