"""Compiled stepping of the switched system: whole simulations in one call.

:func:`run` advances a :class:`~aeroservo_sim.model.database.SubSystems` set over an input history
with the semantics of :meth:`aeroservo_sim.engine.switched.SwitchedSystem.step` applied repeatedly
(region chosen from ``v = Cv x``; ``'step'`` or ``'event'`` switching) and the divergence test
:func:`aeroservo_sim.model.regions.diverged`. :func:`run_many` runs a batch of cases (an
airspeed sweep) on all cores. :class:`Stepper` takes one step per call, for loops that must
see every step (``Simulator(backend='compiled')``: the ROS plant, a closed loop in Python).

Event switching, as in ``switched.py``: after a step whose end lies in another region, the step
is redone on the old region's Taylor series (``w_1 = A x + B u + c``, ``w_{j+1} = A w_j``,
``x(t) = x + sum_j t^j/j! w_j``, truncated adaptively with the same rule and constants as
``SwitchedSystem._taylor``); the crossing time is the root of the nonlinear parameter's
polynomial, found by the same Brent iteration as ``scipy.optimize.brentq`` (re-implemented, same
tolerances ``xtol = 1e-18``, ``rtol = 4 eps``, at most 200 iterations); the state there is
evaluated, the region switched, and the rest of the step taken from there, up to 8 crossings
per step. The arithmetic is the reference's up to the order of summation inside the
matrix-vector products (numpy calls BLAS), i.e. results agree to round-off amplified by the
dynamics (about 1e-13 relative on the Conner airfoil over 30 s) with identical region sequences.

Scope of the compiled path
    ``scheme: switch`` with any number of nonlinear parameters (grid cells, C order as
    ``numpy.ravel_multi_index``). ``scheme: interpolate`` models, ``backend='numpy'``, or a
    missing numba (``HAVE_NUMBA`` is False) use the numpy path, which is the reference
    ``SwitchedSystem`` itself plus the same divergence test and bookkeeping, so it equals
    :func:`aeroservo_sim.engine.simulate.simulate` with ``backend='numpy'`` exactly.

One definition, jitted twins
    The region lookup (``_cell``) and the divergence test (``_diverged``) are jitted twins of
    :class:`aeroservo_sim.model.regions.RegionGrid` and
    :func:`aeroservo_sim.model.regions.diverged`;
    ``test_kernels`` checks them against those on random and edge-case inputs.

Round-off sensitivity
    Where the vector field is discontinuous across a boundary and the motion slides along it
    (a crossing immediately followed by a re-crossing), whether the re-crossing is found
    depends on the sign of the round-off in ``v(tau) - boundary``; there the two paths can
    take different (equally valid) region sequences. The Conner freeplay model has a
    continuous vector field (the hinge moment is continuous at +-delta) and is not affected.

Differences from the reference in pathological cases only
    If the root function is NaN (a state that has already blown up), ``brentq`` raises
    ``ValueError``; the compiled path treats it as "no crossing found" and the divergence check
    then stops the run. If Brent does not converge in 200 iterations (never seen; the
    reference raises ``RuntimeError``) the last iterate is used.

Status codes: ``STATUS_OK = 0``, ``STATUS_DIVERGED = 1`` (``STATUS_NAMES[code]`` gives the
``SimulationResult.status`` string).
"""
import os
import weakref

import numpy as np

from . import switched as _sw
from ..model.regions import diverged
from ..vocabulary import BACKENDS, BATCH_BACKENDS, SWITCHING_MODES

try:  # the import guard: everything below works without numba (slowly)
    import numba
    from numba import njit, prange
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised in a subprocess by the tests
    numba = None
    HAVE_NUMBA = False

    def njit(*args, **kwargs):
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda f: f

    prange = range

__all__ = ['run', 'run_many', 'Stepper', 'pack', 'HAVE_NUMBA', 'STATUS_OK', 'STATUS_DIVERGED',
           'STATUS_NAMES', 'BACKENDS', 'BATCH_BACKENDS']

STATUS_OK = 0
STATUS_DIVERGED = 1
STATUS_NAMES = ('ok', 'diverged')

# The reference's constants (switched._MAX_EVENTS_PER_STEP, _TAYLOR_TOL, _TAYLOR_MAX, the
# brentq tolerances of switched._root and regions.DIVERGENCE_BOUND), written out because numba
# bakes globals into its on-disk cache, which is keyed on this file only; test_kernels checks
# they still equal the reference's.
_MAX_EVENTS = 8
_TAYLOR_TOL = 1e-15
_TAYLOR_MAX = 40
_XTOL = 1e-18
_RTOL = 4 * np.finfo(float).eps
_MAXITER = 200
_BIG = 1e12


# ------------------------------------------------------------------------------------------
# packing: SubSystems -> plain contiguous arrays
# ------------------------------------------------------------------------------------------
_LANE = 8     # state vectors are padded to a multiple of this (one AVX-512 / two AVX2 ops)


class Packed:
    """The arrays the kernel reads, built once per SubSystems (see :func:`pack`)."""

    __slots__ = ('GT', 'HT', 'cvi', 'cvv', 'cvn', 'bp', 'nbp', 'shape', 'dt', 'ns', 'nsp', 'nu',
                 'nr', 'npar')

    def __init__(self, sub):
        Ad, Bd, cd = (np.asarray(getattr(sub, k), float) for k in ('Ad', 'Bd', 'cd'))
        A, B, c = (np.asarray(getattr(sub, k), float) for k in ('A', 'B', 'c'))
        nr, ns = Ad.shape[:2]
        nu = Bd.shape[2]
        nsp = -(-ns // _LANE) * _LANE
        # G = [Ad | Bd | cd] and H = [A | B | c], stored transposed (column j contiguous) and
        # zero-padded to nsp rows, so that y = G z, z = [x, u, 1], runs as blocks of _LANE
        # independent accumulators (vectorized; each element summed left to right over j).
        G = np.concatenate([Ad, Bd, cd[:, :, None]], axis=2)
        H = np.concatenate([A, B, c[:, :, None]], axis=2)
        self.GT = np.zeros((nr, ns + nu + 1, nsp))
        self.HT = np.zeros((nr, ns + nu + 1, nsp))
        self.GT[:, :, :ns] = G.transpose(0, 2, 1)
        self.HT[:, :, :ns] = H.transpose(0, 2, 1)
        # the nonlinear parameters v = Cv x as sparse rows (the zero terms of the dense dot
        # product add exact zeros, so leaving them out changes nothing for finite states)
        Cv = np.asarray(sub.Cv, float).reshape(-1, ns)
        bps = [np.asarray(b, float).ravel() for b in sub.breakpoints]
        self.npar = len(bps)
        rows = max(self.npar, 1)
        nnz = [np.flatnonzero(Cv[i]) for i in range(self.npar)]
        width = max([v.size for v in nnz] + [1])
        self.cvi = np.zeros((rows, width), dtype=np.int64)
        self.cvv = np.zeros((rows, width))
        self.cvn = np.zeros(rows, dtype=np.int64)
        for i, idx in enumerate(nnz):
            self.cvi[i, :idx.size] = idx
            self.cvv[i, :idx.size] = Cv[i, idx]
            self.cvn[i] = idx.size
        width = max([b.size for b in bps] + [1])
        self.bp = np.full((rows, width), np.inf)
        self.nbp = np.zeros(rows, dtype=np.int64)
        for i, b in enumerate(bps):
            self.bp[i, :b.size] = b
            self.nbp[i] = b.size
        self.shape = np.ones(rows, dtype=np.int64)
        self.shape[:len(sub.grid_shape)] = sub.grid_shape
        self.dt, self.ns, self.nsp, self.nu, self.nr = float(sub.dt), ns, nsp, nu, nr


def pack(sub):
    """The kernel's arrays for ``sub`` (cached on the object's id while it is alive: the
    cache holds ``sub`` weakly, so the database's bounded cache of airspeeds stays the bound).
    """
    key = id(sub)
    hit = _PACK_CACHE.get(key)
    if hit is not None and hit[0]() is sub:
        return hit[1]
    p = Packed(sub)
    if len(_PACK_CACHE) > 256:
        _PACK_CACHE.clear()
    _PACK_CACHE[key] = (weakref.ref(sub, lambda _, k=key: _PACK_CACHE.pop(k, None)), p)
    return p


_PACK_CACHE = {}


# ------------------------------------------------------------------------------------------
# compiled kernels (plain Python functions when numba is missing)
# ------------------------------------------------------------------------------------------
_JIT = dict(cache=True, fastmath=False, nogil=True, error_model='numpy')


@njit(**_JIT)
def _mv(MT, r, z, m, nsp, out):
    """out[:nsp] = M[r][:, :m] @ z[:m], M stored transposed (MT[r, j, i] = M[r, i, j]).

    Column-oriented (a sequence of axpys over the contiguous, zero-padded columns, which LLVM
    vectorizes without reassociation), four columns per pass; each element is summed over j
    in plain left-to-right order, as a naive dot product.
    """
    for i in range(nsp):
        out[i] = MT[r, 0, i] * z[0]
    j = 1
    while j + 4 <= m:
        z0 = z[j]
        z1 = z[j + 1]
        z2 = z[j + 2]
        z3 = z[j + 3]
        M0 = MT[r, j]
        M1 = MT[r, j + 1]
        M2 = MT[r, j + 2]
        M3 = MT[r, j + 3]
        for i in range(nsp):
            out[i] = (((out[i] + M0[i] * z0) + M1[i] * z1) + M2[i] * z2) + M3[i] * z3
        j += 4
    while j < m:
        zj = z[j]
        Mj = MT[r, j]
        for i in range(nsp):
            out[i] += Mj[i] * zj
        j += 1


@njit(**_JIT)
def _param(cvi, cvv, cvn, p, x):
    """The nonlinear parameter p of state x (sparse row of Cv)."""
    v = 0.0
    for q in range(cvn[p]):
        v += cvv[p, q] * x[cvi[p, q]]
    return v


@njit(**_JIT)
def _cell(bp, nbp, shape, npar, cvi, cvv, cvn, x):
    """Flat region index of state x (a value on a breakpoint belongs to the cell above)."""
    flat = 0
    for p in range(npar):
        v = _param(cvi, cvv, cvn, p, x)
        idx = 0
        while idx < nbp[p] and not (v < bp[p, idx]):   # searchsorted(side='right'), NaN last
            idx += 1
        flat = flat * shape[p] + idx
    return flat


@njit(**_JIT)
def _diverged(x, ns, limits, ncoord):
    """regions.diverged: a non-finite state, |x_i| > DIVERGENCE_BOUND, or a coordinate beyond
    its limit.
    """
    for i in range(ns):
        a = abs(x[i])
        if not (a <= _BIG):          # also catches NaN and inf
            return True
        if i < ncoord and a > limits[i]:
            return True
    return False


@njit(**_JIT)
def _taylor(HT, r, z, ns, nu, nsp, t_max, terms):
    """Fill terms[0:nt] with w_1..w_nt (as SwitchedSystem._taylor); returns nt."""
    _mv(HT, r, z, ns + nu + 1, nsp, terms[0])
    xmax = 0.0
    wmax = 0.0
    for i in range(ns):
        a = abs(z[i])
        if a > xmax:
            xmax = a
        a = abs(terms[0, i])
        if a > wmax:
            wmax = a
    scale = max(xmax, wmax * t_max, 1e-300)
    fact = t_max
    nt = 1
    for j in range(2, _TAYLOR_MAX):
        _mv(HT, r, terms[nt - 1], ns, nsp, terms[nt])       # w = A @ w
        fact *= t_max / j
        wmax = 0.0
        for i in range(ns):
            a = abs(terms[nt, i])
            if a > wmax:
                wmax = a
        nt += 1
        if wmax * fact <= _TAYLOR_TOL * scale:
            break
    return nt


@njit(**_JIT)
def _evaluate(x, terms, nt, t, ns, out):
    for i in range(ns):
        out[i] = x[i]
    coef = 1.0
    for j in range(nt):
        coef *= t / (j + 1)
        for i in range(ns):
            out[i] += coef * terms[j, i]


@njit(**_JIT)
def _poly(coeffs, nt, v, target, t):
    out = v - target
    c = 1.0
    for j in range(nt):
        c *= t / (j + 1)
        out += c * coeffs[j]
    return out


@njit(**_JIT)
def _brentq(coeffs, nt, v, target, xa, xb):
    """scipy.optimize.brentq's iteration (Zeros/brentq.c) on the parameter polynomial."""
    xpre = xa
    xcur = xb
    xblk = 0.0
    fblk = 0.0
    spre = 0.0
    scur = 0.0
    fpre = _poly(coeffs, nt, v, target, xpre)
    fcur = _poly(coeffs, nt, v, target, xcur)
    if fpre * fcur > 0:
        return np.nan
    if fpre == 0:
        return xpre
    if fcur == 0:
        return xcur
    for _ in range(_MAXITER):
        if fpre * fcur < 0:
            xblk = xpre
            fblk = fpre
            spre = xcur - xpre
            scur = spre
        if abs(fblk) < abs(fcur):
            xpre = xcur
            xcur = xblk
            xblk = xpre
            fpre = fcur
            fcur = fblk
            fblk = fpre
        delta = (_XTOL + _RTOL * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:                       # interpolate
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:                                  # extrapolate
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):
                spre = scur
                scur = stry
            else:
                spre = sbis
                scur = sbis
        else:
            spre = sbis
            scur = sbis
        xpre = xcur
        fpre = fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
        fcur = _poly(coeffs, nt, v, target, xcur)
        if np.isnan(fcur):
            return np.nan
    return xcur


@njit(**_JIT)
def _root(coeffs, nt, v, target, a, b):
    """switched._root: the crossing in (a, b], or NaN for none."""
    fa = _poly(coeffs, nt, v, target, a)
    fb = _poly(coeffs, nt, v, target, b)
    if fa == 0.0:                  # starting on the boundary just crossed: look just after it
        a = a + 1e-9 * (b - a)
        fa = _poly(coeffs, nt, v, target, a)
    if fb == 0.0:
        return b
    if fa * fb > 0:
        return np.nan
    if np.isnan(fa) or np.isnan(fb):
        return np.nan
    return _brentq(coeffs, nt, v, target, a, b)


@njit(**_JIT)
def _sub_index(flat, shape, npar, p):
    """Cell index along parameter p of the flat region index (C order)."""
    for q in range(npar - 1, p, -1):
        flat //= shape[q]
    return flat % shape[p]


@njit(**_JIT)
def _replace_index(flat, shape, npar, p, new):
    stride = 1
    for q in range(npar - 1, p, -1):
        stride *= shape[q]
    old = (flat // stride) % shape[p]
    return flat + (new - old) * stride


@njit(**_JIT)
def _event_step(HT, cvi, cvv, cvn, bp, nbp, shape, npar, dt, z, ns, nu, nsp, r, out, terms,
                tmp, xe, coeffs, v0, ve, counter):
    """SwitchedSystem.event_step from state z[:ns] (z[ns:] holds u, 1); result in out.

    z[:ns] is overwritten (it carries the state at the last crossing). Returns the region;
    counter[0] counts the crossings.
    """
    remaining = dt
    r_end = r
    for _ in range(_MAX_EVENTS):
        nt = _taylor(HT, r, z, ns, nu, nsp, remaining, terms)
        _evaluate(z, terms, nt, remaining, ns, xe)
        for p in range(npar):
            v0[p] = _param(cvi, cvv, cvn, p, z)
            ve[p] = _param(cvi, cvv, cvn, p, xe)
        r_end = _cell(bp, nbp, shape, npar, cvi, cvv, cvn, xe)
        if r_end == r:
            for i in range(ns):
                out[i] = xe[i]
            return r
        # first crossing: the earliest parameter leaving region r's cell
        best = np.nan
        best_p = -1
        best_cell = -1
        for p in range(npar):
            ci = _sub_index(r, shape, npar, p)
            lo = bp[p, ci - 1] if ci > 0 else -np.inf
            hi = bp[p, ci] if ci < nbp[p] else np.inf
            if lo <= ve[p] and ve[p] < hi:
                continue
            if ve[p] >= hi:
                target = hi
                nc = ci + 1
            else:
                target = lo
                nc = ci - 1
            for j in range(nt):
                coeffs[j] = _param(cvi, cvv, cvn, p, terms[j])
            tau = _root(coeffs, nt, v0[p], target, 0.0, remaining)
            if not np.isnan(tau) and (best_p < 0 or tau < best):
                best = tau
                best_p = p
                best_cell = nc
        if best_p < 0:                     # a crossing and a re-crossing within the step
            for i in range(ns):
                out[i] = xe[i]
            return r_end
        counter[0] += 1
        _evaluate(z, terms, nt, best, ns, tmp)
        for i in range(ns):
            z[i] = tmp[i]
        r = _replace_index(r, shape, npar, best_p, best_cell)
        remaining -= best
        if remaining <= 0:
            for i in range(ns):
                out[i] = z[i]
            return r
    for i in range(ns):
        out[i] = xe[i]
    return r_end


@njit(**_JIT)
def _run_kernel(GT, HT, cvi, cvv, cvn, bp, nbp, shape, npar, dt, x0, U, nsteps, event, limits,
                ncoord, X, R, r0=-1):
    """The simulation loop (Simulator.step semantics). Returns (status, last, events).

    The run starts in region ``r0``, or with ``r0 = -1`` in the region of ``x0`` (a single
    step of :class:`Stepper` passes the region it is in: after a crossing at the very end of
    a step that is the region crossed into, which v(x) may leave a hair on the other side).
    """
    ns = x0.shape[0]
    nu = U.shape[1]
    nsp = GT.shape[2]
    m = ns + nu + 1
    z = np.empty(m)            # [x, u, 1]
    ze = np.empty(m)           # its copy for the event step
    x1 = np.empty(nsp)
    terms = np.empty((_TAYLOR_MAX, nsp))
    tmp = np.empty(nsp)
    xe = np.empty(nsp)
    coeffs = np.empty(_TAYLOR_MAX)
    v0 = np.empty(max(npar, 1))
    ve = np.empty(max(npar, 1))
    counter = np.zeros(1, dtype=np.int64)
    for i in range(ns):
        z[i] = x0[i]
        X[0, i] = x0[i]
    z[m - 1] = 1.0
    r = _cell(bp, nbp, shape, npar, cvi, cvv, cvn, z) if r0 < 0 else r0
    R[0] = r
    status = 0
    last = nsteps
    for k in range(nsteps):
        for j in range(nu):
            z[ns + j] = U[k, j]
        _mv(GT, r, z, m, nsp, x1)
        r1 = _cell(bp, nbp, shape, npar, cvi, cvv, cvn, x1)
        if event and r1 != r:
            for i in range(m):
                ze[i] = z[i]
            r1 = _event_step(HT, cvi, cvv, cvn, bp, nbp, shape, npar, dt, ze, ns, nu, nsp, r,
                             x1, terms, tmp, xe, coeffs, v0, ve, counter)
        if _diverged(x1, ns, limits, ncoord):
            status = 1
            last = k
            break
        for i in range(ns):
            z[i] = x1[i]
            X[k + 1, i] = x1[i]
        R[k + 1] = r1
        r = r1
    return status, last, counter[0]


@njit(**_JIT)
def _fill_z(z, x, u):
    """Z = [x, u, 1]."""
    ns = x.shape[0]
    nu = u.shape[0]
    for i in range(ns):
        z[i] = x[i]
    for j in range(nu):
        z[ns + j] = u[j]
    z[ns + nu] = 1.0


@njit(**_JIT)
def _outputs(OT, r, x, u, z, y):
    """Y = C[r] x + D[r] u + y0[r], as one product with [C | D | y0] (see :func:`_mv`)."""
    _fill_z(z, x, u)
    _mv(OT, r, z, z.shape[0], OT.shape[2], y)


@njit(**_JIT)
def _one_state_outputs(X, R, cols, coef, y0, Y):
    """``Y[k, i] = coef[R[k], i] * X[k, cols[i]] + 0.0 + y0[R[k], i]``: the outputs that each
    read one state (``simulate._outputs_by_region``), row by row in one pass, the same
    operations in the same order as its numpy twin (``simulate._single_state_column``).
    """
    for k in range(X.shape[0]):
        r = R[k]
        for i in range(cols.shape[0]):
            Y[k, i] = coef[r, i] * X[k, cols[i]] + 0.0 + y0[r, i]


@njit(**_JIT)
def _step_outputs(GT, HT, cvi, cvv, cvn, bp, nbp, shape, npar, dt, x0, u, event, limits,
                  ncoord, X, R, r0, OT, z, y):
    """One step of :func:`_run_kernel` from x0 in region r0 with inputs u (into X[1], R[1]),
    then the outputs of the new state with the same inputs into y. Returns (status, events).
    """
    status, _, events = _run_kernel(GT, HT, cvi, cvv, cvn, bp, nbp, shape, npar, dt, x0,
                                    u.reshape((1, u.shape[0])), 1, event, limits, ncoord, X, R,
                                    r0)
    if status == 0:
        _outputs(OT, R[1], X[1], u, z, y)
    return status, events


@njit(cache=True, fastmath=False, parallel=True, nogil=True, error_model='numpy')
def _run_batch(GT, HT, cvi, cvv, cvn, bp, nbp, shape, npar, dt, X0, U, nsteps, event, limits,
               ncoord, X, R, out):
    """Cases i in prange: arrays stacked over the first axis; out[i] = (status, last, events)."""
    for i in prange(X0.shape[0]):
        s, last, ev = _run_kernel(GT[i], HT[i], cvi[i], cvv[i], cvn[i], bp[i], nbp[i], shape,
                                  npar, dt[i], X0[i], U[i], nsteps[i], event, limits, ncoord,
                                  X[i], R[i], -1)
        out[i, 0] = s
        out[i, 1] = last
        out[i, 2] = ev


# ------------------------------------------------------------------------------------------
# Python entry points
# ------------------------------------------------------------------------------------------
def _limits_array(limits, n_coords, ns):
    if limits is None:
        return np.zeros(1), 0
    lim = np.atleast_1d(np.asarray(limits, float))
    n = lim.size if n_coords is None else int(n_coords)
    if not 0 <= n <= ns:
        raise ValueError(f'n_coords must be within 0..{ns}, got {n}')
    lim = np.broadcast_to(lim, (n,)).astype(float)
    return (lim if n else np.zeros(1)), n


def _check(sub, x0, U, switching):
    if switching not in SWITCHING_MODES:
        raise ValueError(f'switching must be one of {SWITCHING_MODES}, got {switching!r}')
    ns, nu = sub.n_states, sub.n_inputs
    x0 = np.ascontiguousarray(np.asarray(x0, float).reshape(-1))
    if x0.shape != (ns,):
        raise ValueError(f'x0 has shape {x0.shape} but should be ({ns},)')
    U = np.ascontiguousarray(np.asarray(U, float))
    if U.ndim == 1 and nu == 1:
        U = U[:, None]
    if U.ndim != 2 or U.shape[1] != nu:
        raise ValueError(f'U has shape {U.shape} but should be (n_steps, {nu})')
    return x0, U


def _use_compiled(sub, backend):
    if backend not in BACKENDS:
        raise ValueError(f'backend must be one of {BACKENDS}, got {backend!r}')
    if backend == 'numpy' or sub.scheme != 'switch':
        if backend == 'compiled':
            raise ValueError("the compiled path steps 'switch' models only")
        return False
    if backend == 'compiled' and not HAVE_NUMBA:
        raise RuntimeError('numba is not importable; use backend="numpy" or "auto"')
    return HAVE_NUMBA


def run(sub, x0, U, switching='event', limits=None, n_coords=None, backend='auto'):
    """Simulate the switched system ``sub`` from ``x0`` with inputs ``U[k]`` held over step k.

    Parameters
    ----------
    sub : SubSystems
    x0 : ndarray (n_states,)
    U : ndarray (n_steps, n_inputs)
        One row per step (``simulate``'s input history without its last row).
    switching : {'event', 'step'}
    limits : array_like, optional
        Divergence limits of the first ``n_coords`` states (``model.limits``); without them
        only non-finite values and ``|x| > 1e12`` stop the run.
    n_coords : int, optional
        How many leading states ``limits`` applies to (default ``len(limits)``; a scalar
        limit is broadcast).
    backend : {'auto', 'numpy', 'compiled'}
        ``auto``: compiled when numba is importable and the scheme is ``switch``.

    Returns
    -------
    X : ndarray (last_step + 1, n_states)
        States; truncated like ``simulate`` when the run diverged.
    R : ndarray (last_step + 1,) int64
        Region of each state.
    status_code : int
        ``STATUS_OK`` or ``STATUS_DIVERGED`` (names in ``STATUS_NAMES``).
    last_step : int
        Steps completed: ``n_steps``, or the index k of the step that diverged (``simulate``'s
        ``diverged_at = k dt``).
    events : int
        Boundary crossings located (``SwitchedSystem.events``).
    """
    x0, U = _check(sub, x0, U, switching)
    lim, nc = _limits_array(limits, n_coords, sub.n_states)
    if not _use_compiled(sub, backend):
        return _run_python(sub, x0, U, switching, lim, nc)
    p = pack(sub)
    n = U.shape[0]
    X = np.empty((n + 1, p.ns))
    R = np.empty(n + 1, dtype=np.int64)
    status, last, events = _run_kernel(p.GT, p.HT, p.cvi, p.cvv, p.cvn, p.bp, p.nbp, p.shape,
                                       p.npar, p.dt, x0, U, n, switching == 'event', lim, nc,
                                       X, R)
    keep = last + 1
    return X[:keep], R[:keep], int(status), int(last), int(events)


class Stepper:
    """Single steps on the compiled path, for loops that take one step at a time (the plant
    node, a closed loop with a controller in Python): ``Simulator(backend='compiled')``.

    A sequence of single steps gives exactly the states and regions of one :func:`run` over
    the same inputs. About 3-4 us per call on the Conner airfoil (~2 us of it numba's
    dispatch of the arguments) against ~11 us for the numpy step, whose Python event step
    (~135 us) dominates its average. The outputs ``y = C x +
    D u + y0`` are compiled as well (:meth:`outputs`, and :meth:`step_outputs` in the same
    call as the step), always with the same arithmetic, so a loop that mixes the two agrees
    bit for bit.

    Parameters
    ----------
    sub : SubSystems
        ``scheme: switch``.
    switching : {'event', 'step'}
    limits, n_coords
        As for :func:`run`.
    """

    def __init__(self, sub, switching='event', limits=None, n_coords=None):
        if not HAVE_NUMBA:
            raise RuntimeError('numba is not importable; use the numpy path')
        if sub.scheme != 'switch':
            raise ValueError("the compiled path steps 'switch' models only")
        if switching not in SWITCHING_MODES:
            raise ValueError(f'switching must be one of {SWITCHING_MODES}, got {switching!r}')
        p = pack(sub)
        lim, nc = _limits_array(limits, n_coords, sub.n_states)
        self.n_states, self.n_inputs = p.ns, p.nu
        self._head = (p.GT, p.HT, p.cvi, p.cvv, p.cvn, p.bp, p.nbp, p.shape, p.npar, p.dt)
        self._tail = (switching == 'event', lim, nc)
        # [C | D | y0] per region, transposed and zero-padded as GT
        out = np.concatenate([np.asarray(sub.C, float), np.asarray(sub.D, float),
                              np.asarray(sub.y0, float)[:, :, None]], axis=2)
        nr, ny = out.shape[:2]
        self.n_outputs = ny
        self._OT = np.zeros((nr, out.shape[2], -(-ny // _LANE) * _LANE))
        self._OT[:, :, :ny] = out.transpose(0, 2, 1)
        # work arrays, reused by every call (the results handed out are copies)
        self._X = np.empty((2, p.ns))
        self._R = np.empty(2, dtype=np.int64)
        self._z = np.empty(p.ns + p.nu + 1)
        self._y = np.empty(self._OT.shape[2])
        self.events = 0                            # boundary crossings located so far
        # compile (or load from numba's cache) now: the first call takes 0.1-2 s, too long for
        # the first step of a realtime loop
        self.step_outputs(np.zeros(p.ns), np.zeros(p.nu), 0)
        self.outputs(np.zeros(p.ns), np.zeros(p.nu), 0)
        self.events = 0

    def _checked(self, x, u):
        # (the compiled code reads them unchecked: a wrong length must not get that far)
        if type(x) is not np.ndarray or type(u) is not np.ndarray:
            x, u = np.asarray(x, float), np.asarray(u, float)
        if x.shape != (self.n_states,) or u.shape != (self.n_inputs,):
            raise ValueError(f'x and u have shapes {x.shape} and {u.shape} but should be '
                             f'({self.n_states},) and ({self.n_inputs},)')
        return x, u

    def step(self, x, u, region):
        """The state after one step from ``x`` in ``region`` with inputs ``u``: ``(x_next,
        region_next)``, or ``(None, -1)`` if it diverged.
        """
        x1, r1, _ = self.step_outputs(x, u, region)
        return x1, r1

    def step_outputs(self, x, u, region):
        """:meth:`step` and the outputs of the new state with the same inputs, in one
        compiled call: ``(x_next, region_next, y_next)``, or ``(None, -1, None)``.
        """
        x, u = self._checked(x, u)
        status, events = _step_outputs(*self._head, x, u, *self._tail, self._X, self._R,
                                       region, self._OT, self._z, self._y)
        self.events += events
        if status != STATUS_OK:
            return None, -1, None
        return self._X[1].copy(), int(self._R[1]), self._y[:self.n_outputs].copy()

    def outputs(self, x, u, region):
        """``y = C x + D u + y0`` of ``region`` (the arithmetic of :meth:`step_outputs`)."""
        x, u = self._checked(x, u)
        _outputs(self._OT, region, x, u, self._z, self._y)
        return self._y[:self.n_outputs].copy()


def _run_python(sub, x0, U, switching, lim, nc):
    """The numpy path: the reference SwitchedSystem with the divergence test of regions."""
    eng = _sw.SwitchedSystem(sub, switching)
    n = U.shape[0]
    X = np.empty((n + 1, sub.n_states))
    R = np.empty(n + 1, dtype=np.int64)
    x = x0.copy()
    r = eng.region_of(x)
    X[0], R[0] = x, r
    status, last = STATUS_OK, n
    lim = lim[:nc]
    for k in range(n):
        x1, r1 = eng.step(x, U[k], r)
        if diverged(x1, lim):
            status, last = STATUS_DIVERGED, k
            break
        x, r = x1, r1
        X[k + 1], R[k + 1] = x, r
    return X[:last + 1], R[:last + 1], status, last, int(eng.events)


def _batch_key(p):
    return (p.ns, p.nu, p.nr, p.npar, p.bp.shape, p.cvi.shape, tuple(p.shape))


def run_many(subs, x0s, Us, switching='event', limits=None, n_coords=None, backend='threads',
             workers=None):
    """Run many cases (e.g. an airspeed sweep); returns a list of :func:`run` results.

    Parameters
    ----------
    subs : list of SubSystems
    x0s : list of ndarray, or one ndarray (n_states,) used for every case
    Us : list of ndarray (n_steps_i, n_inputs), or one array used for every case
    switching, limits, n_coords
        As in :func:`run` (shared by all cases).
    backend : {'threads', 'processes', 'serial'}
        ``threads`` (default, fastest measured): one ``parallel=True`` kernel with ``prange``
        over the cases (cases of equal array shapes are stacked; numba's thread pool, dynamic
        chunks of one case). ``processes``: a process pool of ``workers`` running :func:`run`
        per case (results pickled back). ``serial``: :func:`run` in a loop. Without numba or
        for ``interpolate`` models every backend runs the Python path case by case.
    workers : int, optional
        Threads / processes (default: all cores, ``os.cpu_count()``).

    Returns
    -------
    list of (X, R, status_code, last_step, events)
        The arrays of the ``threads`` backend are views into one block per group of cases.
    """
    if backend not in BATCH_BACKENDS:
        raise ValueError(f'backend must be one of {BATCH_BACKENDS}, got {backend!r}')
    subs = list(subs)
    nc = len(subs)
    if isinstance(x0s, np.ndarray) and x0s.ndim == 1:
        x0s = [x0s] * nc
    if isinstance(Us, np.ndarray) and Us.ndim == 2:
        Us = [Us] * nc
    x0s, Us = list(x0s), list(Us)
    if not len(x0s) == len(Us) == nc:
        raise ValueError(f'{nc} sub-system sets, {len(x0s)} initial states, {len(Us)} inputs')
    checked = [_check(s, x, u, switching) for s, x, u in zip(subs, x0s, Us)]
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    compiled = HAVE_NUMBA and all(s.scheme == 'switch' for s in subs)
    if backend == 'serial' or not compiled or nc <= 1:
        return [run(s, x, u, switching, limits, n_coords) for s, (x, u) in zip(subs, checked)]
    if backend == 'processes':
        return _run_processes(subs, checked, switching, limits, n_coords, workers)
    results = [None] * nc
    packs = [pack(s) for s in subs]
    groups = {}
    for i, p in enumerate(packs):
        groups.setdefault(_batch_key(p), []).append(i)
    for idx in groups.values():
        _threads_group(idx, packs, checked, switching, limits, n_coords, workers, results)
    return results


def _threads_group(idx, packs, checked, switching, limits, n_coords, workers, results):
    ps = [packs[i] for i in idx]
    p0 = ps[0]
    lim, ncoord = _limits_array(limits, n_coords, p0.ns)
    nsteps = np.array([checked[i][1].shape[0] for i in idx], dtype=np.int64)
    nmax = int(nsteps.max())
    U = np.zeros((len(idx), nmax, p0.nu))
    for j, i in enumerate(idx):
        U[j, :nsteps[j]] = checked[i][1]
    X0 = np.stack([checked[i][0] for i in idx])
    GT = np.stack([p.GT for p in ps])
    HT = np.stack([p.HT for p in ps])
    cvi = np.stack([p.cvi for p in ps])
    cvv = np.stack([p.cvv for p in ps])
    cvn = np.stack([p.cvn for p in ps])
    bp = np.stack([p.bp for p in ps])
    nbp = np.stack([p.nbp for p in ps])
    dt = np.array([p.dt for p in ps])
    X = np.empty((len(idx), nmax + 1, p0.ns))
    R = np.empty((len(idx), nmax + 1), dtype=np.int64)
    out = np.zeros((len(idx), 3), dtype=np.int64)
    old = numba.get_num_threads()
    numba.set_num_threads(max(1, min(workers, numba.config.NUMBA_NUM_THREADS)))
    try:
        with numba.parallel_chunksize(1):
            _run_batch(GT, HT, cvi, cvv, cvn, bp, nbp, p0.shape, p0.npar, dt, X0, U, nsteps,
                       switching == 'event', lim, ncoord, X, R, out)
    finally:
        numba.set_num_threads(old)
    for j, i in enumerate(idx):
        keep = int(out[j, 1]) + 1
        results[i] = (X[j, :keep], R[j, :keep], int(out[j, 0]), int(out[j, 1]),
                      int(out[j, 2]))


def _one_case(args):
    sub, x0, U, switching, limits, n_coords = args
    return run(sub, x0, U, switching, limits, n_coords)


def _run_processes(subs, checked, switching, limits, n_coords, workers):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    # fork: the children inherit the imported, already compiled kernels; they only run the
    # serial kernel, so the parent's thread pool (if any) is never used in a child
    ctx = mp.get_context('fork' if 'fork' in mp.get_all_start_methods() else 'spawn')
    jobs = [(s, x, u, switching, limits, n_coords) for s, (x, u) in zip(subs, checked)]
    chunk = max(1, len(jobs) // (4 * workers))
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        return list(pool.map(_one_case, jobs, chunksize=chunk))
