"""Offline time simulation of a model: initial conditions, disturbances, optional controller.

The loop is the one the ROS graph runs in lockstep, so both give the same numbers:

    y[k] = C_r x[k] + D_r u_y[k] + y0_r      (u_y = [u_c[k-1] + pilot(t[k]), gust(t[k])])
    u_c[k] = controller.step(t[k], y[k])     (zero without a controller)
    u[k] = [u_c[k] + pilot[k], gust[k]]      (pilot[k], gust[k]: at t[k] + dt/2)
    x[k+1] = step(x[k], u[k])                (switched discrete system)

Disturbances (gusts, turbulence, pilot inputs) are known functions of time, so the inputs a
step holds are sampled at the middle of the step, ``t[k] + dt/2``: the held value is then the
step's midpoint value, and a smooth disturbance costs only O(dt^2) error (sampling at
``t[k]``, the plain zero-order hold, would cost O(dt)). Controller commands are genuinely held
(a digital controller with a zero-order hold), as in the ROS loop.

The outputs see the inputs at their own instant (``input_rows(..., where='instant')``): the
disturbances at ``t[k]``, the command still held from step k - 1 (``y[k]`` is what the
controller answers). An acceleration output ``C_acc x + D u`` is then the derivative of the
matching velocity output to O(dt^2); with the step's midpoint inputs instead it was off by
``D u' dt / 2``, first order (13 % of the tip peak in the strut-braced wing's 2.5 g gust at
dt = 1 ms: the gust angle's direct force). The step's inputs are ``result.u``.
"""
from dataclasses import dataclass, field

import numpy as np

from .controllers import step_law
from ..model.database import RuntimeDatabase, with_static_load
from .disturbances import PilotInput, input_history
from ..model.regions import diverged
from ..model.statespace import static_trim
from .switched import SwitchedSystem
from ..vocabulary import BACKENDS

__all__ = ['SimulationResult', 'Simulator', 'simulate', 'initial_state', 'one_cycle_flap',
           'input_rows', 'result_from_run', 'BACKENDS']


@dataclass
class SimulationResult:
    """Named time histories, as python-control's TimeResponseData: t, x, y, u, v, region."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    region: np.ndarray
    states: list
    outputs: list
    inputs: list
    parameters: list
    regions: list
    coordinates: list
    speed: float
    dt: float
    switching: str
    status: str = 'ok'
    diverged_at: float = None
    events: int = 0
    meta: dict = field(default_factory=dict)

    @property
    def command(self):
        """The controller's command of each step (N, n_control): the control channels of
        ``u`` without the pilot inputs (zeros for a run without a controller); None where
        the result does not say.
        """
        return self.meta.get('command')

    def coordinate(self, name):
        """Time history of a generalized coordinate (or any state) by name."""
        return self.x[:, self.states.index(name)]

    @property
    def steps(self):
        return len(self.t) - 1


def initial_state(model, states, values=None, trim_force=None, speed=None):
    """Initial state from named values (coordinates or rates, e.g. ``alpha_dot``) and/or a
    static aeroelastic trim solution for a generalized load ``trim_force`` at ``speed``.
    """
    x0 = np.zeros(len(states))
    if trim_force is not None:
        xi, _ = static_trim(model, speed, trim_force)
        x0[:model.n] = xi
    for name, value in (values or {}).items():
        if name not in states[:2 * model.n]:
            raise ValueError(f'unknown initial condition {name!r}; use a coordinate or its '
                             f'rate: {states[:2 * model.n]}')
        if not np.isfinite(value):
            raise ValueError(f'initial condition {name} must be finite, got {value}')
        x0[states.index(name)] = float(value)
    return x0


def one_cycle_flap(model, amplitude, frequency=5.0, channel=None):
    """The seed's initial disturbance: a one-cycle flap oscillation of ``amplitude`` [rad].

    Realized as a one-cycle sine on an input channel (default the first: the hinge moment of
    the Conner model, the servo command of the actuated one) whose amplitude would hold the flap
    at ``amplitude`` statically (``u = amplitude / (K^-1 f)_flap`` with the nominal stiffness
    K and the channel's force column f), at ``frequency`` [Hz].
    """
    if channel is None:
        channel = model.inputs[0].name if model.inputs else None
    if channel is None:
        raise ValueError('the model has no input channel to apply a one-cycle flap oscillation')
    f = next(i.force for i in model.inputs if i.name == channel)
    K = model.regions[model.nominal_region].K
    static = np.linalg.solve(K, f)                 # coordinates per unit of the channel
    dofs = ((model.raw or {}).get('aerodynamics') or {}).get('dofs') or {}
    names = model.coordinate_names
    flap = names.index(dofs['flap']) if dofs.get('flap') in names else \
        int(np.argmax(np.abs(static)))
    return PilotInput(channel, 'one_cycle', amplitude / static[flap], 0.0, frequency=frequency)


def input_rows(model, disturbances, sub, nsteps, dt, extra=0, where='midpoint'):
    """The input history (nsteps + extra, n_inputs) of a run's disturbances.

    Parameters
    ----------
    where : {'midpoint', 'instant'}
        ``midpoint``: sampled at ``t_k + dt/2``, the inputs held over step k; ``instant``: at
        ``t_k``, the inputs the outputs of step k see (see the module docstring).
    """
    if where not in ('midpoint', 'instant'):
        raise ValueError(f"where must be 'midpoint' or 'instant', got {where!r}")
    t = np.arange(nsteps + extra) * dt
    return input_history(model, disturbances, t + 0.5 * dt if where == 'midpoint' else t,
                         sub.inputs)


def result_from_run(model, sub, U, out, switching, speed, dt, U_out):
    """A :class:`SimulationResult` from a :func:`aeroservo_sim.engine.kernels.run` result.

    ``U`` holds the inputs of every step and one more row; ``U_out`` (as long) the inputs the
    outputs see, the disturbances at the steps' instants (``input_rows(..., where='instant')``,
    see the module docstring). The outputs are computed here, vectorized per region.
    """
    from .kernels import STATUS_DIVERGED, STATUS_NAMES
    X, R, status, last, events = out
    t = np.arange(len(U)) * dt
    keep = last + 1
    Uk = U[:keep]
    Y = _outputs_by_region(sub, X, R, U_out[:keep])
    return SimulationResult(
        t=t[:keep], x=X, y=Y, u=Uk, v=_parameters_of(sub.Cv, X), region=R, states=sub.states,
        outputs=sub.outputs, inputs=sub.inputs,
        parameters=[p.name for p in model.nonlinear_parameters], regions=model.region_names,
        coordinates=model.coordinate_names, speed=float(speed), dt=float(dt),
        switching=switching, status=STATUS_NAMES[status],
        diverged_at=(float(t[last]) if status == STATUS_DIVERGED else None), events=events,
        meta={'command': np.zeros((keep, len(model.inputs)))})


def _outputs_by_region(sub, X, R, W):
    """``y[k] = C_r x[k] + D_r w[k] + y0_r`` of every row, as the product of each region's
    rows ``(X_r C_r^T + W_r D_r^T) + y0_r`` gives it (BLAS).

    The rows of a region are gathered by index (``np.take``: the same rows in the same order
    as a boolean mask, so the same products, in half the time). When every output reads one
    state and no input (displacements, velocities, the load of one coordinate: ``C_r`` has at
    most one nonzero column, the same in every region visited, and ``D_r = 0``), no product is
    formed: a dot product whose terms are exact zeros but ``c x_j`` is ``c x_j`` rounded once
    in any order of the sum, and the zero input term adds nothing, for the finite states of a
    run (the divergence test stops a run at a non-finite or ``|x| > 1e12`` state) and finite
    inputs. OpenBLAS sums from +0, so a -0 product comes out +0 (the ``+ 0.0``): the same bits
    (tested). With numba those outputs are one compiled pass over the rows
    (``kernels._one_state_outputs``), else a few array operations per output
    (:func:`_single_state_column`): the same operations, the same bits (tested).
    """
    Y = np.empty((len(X), len(sub.outputs)))
    counts = np.bincount(R)
    present = np.flatnonzero(counts)
    cols = _single_state_outputs(sub, present)
    if cols is not None and np.isfinite(W).all():
        from . import kernels
        if kernels.HAVE_NUMBA and len(X):              # (one pass over the rows, compiled)
            idx = np.asarray(cols, dtype=np.int64)
            coef = np.ascontiguousarray(sub.C[:, np.arange(idx.size), idx], dtype=float)
            kernels._one_state_outputs(np.ascontiguousarray(X), np.asarray(R, np.int64),
                                       idx, coef, np.ascontiguousarray(sub.y0, float), Y)
            return Y
        for i, j in enumerate(cols):
            _single_state_column(_per_row(sub.C[:, i, j], present, R), X[:, j],
                                 _per_row(sub.y0[:, i], present, R), Y[:, i])
        return Y
    for r in present:
        if counts[r] == len(R):
            Y[:] = (np.ascontiguousarray(X) @ sub.C[r].T + np.ascontiguousarray(W) @ sub.D[r].T
                    + sub.y0[r])
            break
        idx = np.flatnonzero(R == r)
        Y[idx] = (np.take(X, idx, axis=0) @ sub.C[r].T + np.take(W, idx, axis=0) @ sub.D[r].T
                  + sub.y0[r])
    return Y


def _parameters_of(Cv, X):
    """The nonlinear parameters ``X @ Cv.T`` of a run's states ``X`` (from
    :func:`~aeroservo_sim.engine.kernels.run`: every row after the first passed the divergence
    test, so is finite).

    A parameter that reads one state (``Cv`` has one nonzero in its row: the flap angle of a
    freeplay) is ``c x_j`` without the product, the same bits as :func:`_outputs_by_region`'s
    single-state outputs give (the other terms are exact zeros; ``+ 0.0`` turns a -0 into the
    +0 that BLAS gives), when the first state is finite too; otherwise the product.
    """
    Cv = np.asarray(Cv, float)
    nz = Cv != 0
    if len(X) == 0 or np.any(nz.sum(axis=1) > 1) or not np.isfinite(X[0]).all():
        return X @ Cv.T
    V = np.empty((len(X), Cv.shape[0]))
    for i, row in enumerate(nz):
        if not row.any():
            V[:, i] = 0.0
            continue
        j = int(np.argmax(row))
        np.multiply(Cv[i, j], X[:, j], out=V[:, i])
        np.add(V[:, i], 0.0, out=V[:, i])
    return V


def _single_state_column(c, x, y0, out):
    """``out[:] = c * x + 0.0 + y0`` (``c``, ``y0``: one number or one per row), the same bits
    in fewer passes: ``1.0 * x`` is ``x`` (a product by one is exact, -0 included), and a zero
    ``y0`` of either sign adds nothing to a sum that is never -0 (the ``+ 0.0`` made it +0).
    """
    if np.ndim(c) == 0 and c == 1.0:
        np.add(x, 0.0, out=out)
    else:
        np.multiply(c, x, out=out)
        np.add(out, 0.0, out=out)
    if not (np.ndim(y0) == 0 and y0 == 0.0):
        np.add(out, y0, out=out)


def _per_row(values, regions, R):
    """``values[R]``: a region's value on every row, one number if ``regions`` share it (a
    zero of either sign: added to a sum that is never -0, the same).
    """
    first = values[regions[0]]
    return first if np.all(values[regions] == first) else np.take(values, R)


def _single_state_outputs(sub, regions):
    """The state each output reads in ``regions`` (its one nonzero column of ``C_r``, the same
    in all of them; 0 for an output that is zero), or None if an output reads several states
    or an input.
    """
    if np.any(sub.D[regions]):
        return None
    used = np.any(sub.C[regions] != 0, axis=0)             # (n_outputs, n_states)
    if np.any(used.sum(axis=1) > 1):
        return None
    return [int(np.argmax(row)) for row in used]


def _check_backend(backend):
    if backend not in BACKENDS:
        raise ValueError(f'backend must be one of {BACKENDS}, got {backend!r}')


def _compiled(sub, backend):
    """Whether ``backend`` steps ``sub`` on the compiled path (the rule of ``auto``)."""
    _check_backend(backend)
    if backend == 'numpy':
        return False
    from . import kernels
    if backend == 'compiled':
        return True               # (kernels refuses a non-switch model and a missing numba)
    return kernels.HAVE_NUMBA and sub.scheme == 'switch'


class Simulator:
    """A stepping engine bound to one airspeed; the ROS plant node uses this too.

    Parameters
    ----------
    database : RuntimeDatabase
    speed : float
    switching : {'event', 'step'}
    x0 : ndarray, optional
    backend : {'auto', 'numpy', 'compiled'}
        How :meth:`step` computes: ``numpy`` is the reference (``SwitchedSystem``);
        ``compiled`` is the numba kernel of :mod:`aeroservo_sim.engine.kernels` (``scheme: switch``
        only), exactly the states of ``kernels.run`` and the numpy path's to round-off with
        the same regions (about 3 us per step instead of 11 on the Conner airfoil); ``auto``
        is ``compiled`` where it applies and numba is importable, else ``numpy``.
    static_load : array_like (n,), optional
        A constant generalized load (trim, gravity) acting on every region at every airspeed
        (see :meth:`apply_static_load`).
    """

    def __init__(self, database, speed, switching='event', x0=None, backend='auto',
                 static_load=None):
        _check_backend(backend)
        self.database = database
        self.model = database.model
        self.switching = switching
        self.backend = backend
        self.static_load = None if static_load is None else np.asarray(static_load, float)
        self._events_before = 0
        self.set_speed(speed)
        self.x0 = np.zeros(self.sub.n_states) if x0 is None else np.asarray(x0, float).copy()
        self.reset()

    def set_speed(self, speed):
        """Switch to the sub-systems of another airspeed (built on demand); the state and the
        static load are kept.
        """
        self.speed = float(speed)
        sub = self.database.get(speed)
        if self.static_load is not None:
            sub = with_static_load(self.model, sub, self.static_load)
        self._use(sub)
        if hasattr(self, 'x'):
            self.region = self.engine.region_of(self.x)

    def _use(self, sub):
        """Bind the sub-systems (and the compiled stepper, if that is the backend)."""
        if hasattr(self, 'engine'):              # keep counting the crossings across a switch
            self._events_before = self.events
        self.sub = sub
        self.engine = SwitchedSystem(sub, self.switching)
        self.grid = self.engine.grid
        self._stepper = None
        if _compiled(sub, self.backend):
            from . import kernels
            # (Stepper refuses a model that is not 'switch', and a missing numba)
            self._stepper = kernels.Stepper(sub, self.switching, self.model.limits)
        self.n_control = len(self.model.inputs)
        self._limits = self.model.limits

    def apply_static_load(self, force):
        """Add a constant generalized load (trim, gravity) to every region's affine term, at
        this airspeed and any later one (:meth:`set_speed`).
        """
        force = np.asarray(force, float)
        self.static_load = force if self.static_load is None else self.static_load + force
        self._use(with_static_load(self.model, self.sub, force))

    def reset(self, x0=None):
        if x0 is not None:
            self.x0 = np.asarray(x0, float).copy()
        self.x = self.x0.copy()
        self.k = 0
        self.region = self.engine.region_of(self.x)
        self.status = 'ok'

    @property
    def t(self):
        return self.k * self.sub.dt

    @property
    def events(self):
        """Region boundary crossings located inside steps so far."""
        stepper = self._stepper.events if self._stepper is not None else 0
        return self._events_before + self.engine.events + stepper

    def outputs(self, u):
        """Sensor outputs y for the current state with inputs u."""
        r = self.region
        if self._stepper is not None:         # the arithmetic of step_outputs
            return self._stepper.outputs(self.x, u, r)
        s = self.sub
        return s.C[r] @ self.x + s.D[r] @ u + s.y0[r]

    def step_outputs(self, u):
        """:meth:`step`, then the outputs of the new state with the same inputs: y, or None
        if the step diverged. Equal to ``step(u)`` followed by ``outputs(u)``; compiled, both
        in one call.
        """
        if self._stepper is None or self.status != 'ok':
            return self.outputs(u) if self.step(u) == 'ok' else None
        return self._step_compiled(u)

    def _step_compiled(self, u):
        x1, r1, y = self._stepper.step_outputs(self.x, u, self.region)
        if x1 is None:
            self.status = 'diverged'
            return None
        self.x, self.region = x1, r1
        self.k += 1
        return y

    def parameters(self):
        """Nonlinear parameter values of the current state."""
        return self.sub.Cv @ self.x

    def step(self, u):
        """Advance one step with inputs u held; returns the status ('ok' or 'diverged')."""
        if self.status != 'ok':
            return self.status
        if self._stepper is not None:
            self._step_compiled(u)
            return self.status
        x1, r1 = self.engine.step(self.x, u, self.region)
        if diverged(x1, self._limits):
            self.status = 'diverged'
            return self.status
        self.x, self.region = x1, r1
        self.k += 1
        return self.status


def _apply_changes(sim, changes):
    """The scheduled changes of a step (:meth:`aeroservo_sim.engine.schedule.RunSchedule.at`)
    on a :class:`Simulator`: airspeeds; a pause waits for nothing offline.
    """
    for change in changes:
        if change.name == 'speed':
            sim.set_speed(change.value)


def simulate(model, speed, duration, dt=1e-3, initial=None, switching='event',
             disturbances=None, controller=None, database=None, x0=None, trim_force=None,
             backend='auto', schedule=None):
    """Simulate ``model`` at ``speed`` [m/s] for ``duration`` [s].

    Parameters
    ----------
    model : Model
    speed : float
    duration : float
    dt : float
        Time step [s].
    initial : dict, optional
        Initial coordinates / rates by name, e.g. ``{'alpha': 0.035}`` [m, rad, per second].
    switching : {'event', 'step'}
    disturbances : list, optional
        Gusts, turbulence and pilot inputs (see :mod:`aeroservo_sim.engine.disturbances`).
    controller : object, optional
        ``reset()`` and ``step(t, y) -> u`` (one value per model input channel).
    database : RuntimeDatabase, optional
        Reuse a database (must have the same dt).
    x0 : ndarray, optional
        The full initial state (overrides ``initial``).
    trim_force : array_like, optional
        A constant generalized load (trim, gravity; one value per coordinate) that acts
        throughout the run; the run starts from its static aeroelastic trim solution.

    backend : {'auto', 'numpy', 'compiled'}
        ``numpy``: the reference arithmetic, the :class:`Simulator` loop with
        ``SwitchedSystem`` steps. ``compiled``: the numba kernel of
        :mod:`aeroservo_sim.engine.kernels`, a whole run in one call without a controller, one call
        per step with one (equal to the numpy loop to round-off, about 1e-13 relative, with
        the same regions). ``auto``: compiled where numba is available and the scheme is
        ``switch``, else numpy. The ROS plant node steps a :class:`Simulator` with the same
        choice (its ``backend`` parameter), so a lockstep ROS run reproduces the offline run
        of the same backend bit for bit.
    schedule : aeroservo_sim.engine.schedule.RunSchedule, optional
        Airspeed steps and ramps at sim times, applied at their step before its outputs, as
        the plant node applies them (a lockstep run with the same schedule is this run bit for
        bit); pauses change nothing offline. ``result.speed`` is the airspeed at the start.

    Returns
    -------
    SimulationResult
        Truncated at divergence, with ``status = 'diverged'`` (no overflow, no NaN).

    Raises
    ------
    aeroservo_sim.engine.controllers.ControllerError
        The controller raised, or returned a command that is not one finite number per
        model input (naming the law, the step and its sim time): there is no result.
    """
    _check_backend(backend)
    if not duration > 0:
        raise ValueError(f'duration must be > 0 s, got {duration}')
    db = database if database is not None else RuntimeDatabase(model, dt, speeds=[speed])
    if abs(db.dt - dt) > 1e-15:
        raise ValueError(f'the database was built for dt = {db.dt}, not {dt}')
    sub = db.get(speed)
    if trim_force is not None:                 # the load acts during the run as well
        sub = with_static_load(model, sub, trim_force)
    if x0 is None:
        x0 = initial_state(model, sub.states, initial, trim_force, speed)
    nsteps = int(round(duration / dt))
    U = input_rows(model, disturbances, sub, nsteps, dt, extra=1)
    W = input_rows(model, disturbances, sub, nsteps, dt, extra=1, where='instant')
    if controller is None and not schedule and _compiled(sub, backend):
        from . import kernels                  # the whole run in one compiled call
        out = kernels.run(sub, x0, U[:nsteps], switching, model.limits, model.n, 'compiled')
        return result_from_run(model, sub, U, out, switching, speed, dt, W)
    sim = Simulator(db, speed, switching, backend=backend, static_load=trim_force)
    sim.reset(x0)
    states = sim.sub.states
    t = np.arange(nsteps + 1) * dt
    nc = sim.n_control
    X = np.empty((nsteps + 1, len(states)))
    Y = np.empty((nsteps + 1, len(sim.sub.outputs)))
    R = np.empty(nsteps + 1, dtype=np.int64)
    command = np.zeros((nsteps + 1, nc))         # the controller's command of each step
    X[0], R[0] = sim.x, sim.region
    if controller is not None:
        controller.reset()
    u_ctrl = np.zeros(nc)
    last = nsteps
    for k in range(nsteps + 1):
        if schedule:
            _apply_changes(sim, schedule.at(k))
        u = W[k].copy()                           # the outputs' inputs: at t[k]
        u[:nc] += u_ctrl
        y = sim.outputs(u)
        Y[k] = y
        u = U[k].copy()                           # the step's: at t[k] + dt/2
        u[:nc] += u_ctrl
        if k == nsteps:
            command[k] = u_ctrl                   # (held: no command is computed for it)
            U[k] = u                              # the step's inputs, as every row's
            break
        if controller is not None:
            u_ctrl = step_law(controller, t[k], y, nc, k)   # ControllerError: the run ends
            command[k] = u_ctrl
            u = U[k].copy()
            u[:nc] += u_ctrl
            U[k] = u
        if sim.step(u) != 'ok':
            last = k
            break
        X[k + 1], R[k + 1] = sim.x, sim.region
    keep = last + 1
    return SimulationResult(
        t=t[:keep], x=X[:keep], y=Y[:keep], u=U[:keep], v=X[:keep] @ sim.sub.Cv.T,
        region=R[:keep], states=states, outputs=sim.sub.outputs, inputs=sim.sub.inputs,
        parameters=[p.name for p in model.nonlinear_parameters], regions=model.region_names,
        coordinates=model.coordinate_names, speed=float(speed), dt=float(dt),
        switching=switching, status=sim.status,
        diverged_at=(float(t[last]) if sim.status == 'diverged' else None),
        events=sim.events, meta={'command': command[:keep]})
