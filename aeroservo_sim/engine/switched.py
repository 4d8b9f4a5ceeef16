"""Time integration of the switched (piecewise-linear) discrete system.

Each step ``x[k+1] = Ad_r x[k] + Bd_r u[k] + cd_r`` with the sub-system r chosen from the
nonlinear parameters ``v = Cv x`` (Chen & Sulaeman, sec. III). Switching modes:

``step``
    The region is chosen from ``v[k]`` at the start of each step and kept for the whole step,
    as in the seed paper. A boundary crossed inside a step is noticed one step late, so the
    error is first order in dt.
``event``
    After each step the region of ``v[k+1]`` is checked; if a boundary was crossed, the
    crossing instant is located inside the step on the old sub-system's exact solution (its
    Taylor series, evaluated to round-off, from the stored continuous matrices), and the step
    is finished from there with the new sub-system (again exactly). Several crossings within one
    step are handled in turn. With inputs held over the step this leaves no switching error
    beyond round-off and the root tolerance, so the error converges at least like dt^2.

For ``scheme: interpolate`` models the matrices are interpolated (multi-)linearly between the
grid nodes at ``v[k]`` every step (clipped to the node range); ``switching`` does not apply.
"""
import numpy as np

from ..model.regions import RegionGrid

__all__ = ['SwitchedSystem', 'SWITCHING_MODES']

SWITCHING_MODES = ('step', 'event')
_MAX_EVENTS_PER_STEP = 8
_TAYLOR_TOL = 1e-15
_TAYLOR_MAX = 40


class SwitchedSystem:
    """Steps one set of :class:`~aeroservo_sim.model.database.SubSystems`.

    Parameters
    ----------
    subsystems : SubSystems
    switching : {'event', 'step'}
        See the module docstring.
    """

    def __init__(self, subsystems, switching='event'):
        if switching not in SWITCHING_MODES:
            raise ValueError(f"switching must be one of {SWITCHING_MODES}, got {switching!r}")
        self.sub = subsystems
        self.switching = switching
        self.interpolate = subsystems.scheme == 'interpolate'
        self.events = 0
        self.grid = RegionGrid.of(subsystems)
        self._bp = self.grid.breakpoints
        self._shape = self.grid.shape
        if self.interpolate:
            self._strides = np.array([int(np.prod(self._shape[i + 1:]))
                                      for i in range(len(self._shape))], dtype=int)

    # -- regions -------------------------------------------------------------------------
    def region_of(self, x):
        """Region index of state ``x`` (switch scheme) or of the nearest grid node."""
        v = self.sub.Cv @ x
        if self.interpolate:
            return self.grid.nearest_node(v)
        return self.grid.index(v)

    # -- stepping ------------------------------------------------------------------------
    def step(self, x, u, region=None):
        """Advance one step.

        Parameters
        ----------
        x : ndarray (n_states,)
        u : ndarray (n_inputs,)
            Inputs held over the step.
        region : int, optional
            The region of ``x`` if already known.

        Returns
        -------
        x_next : ndarray
        region : int
            The region of ``x_next``.
        """
        s = self.sub
        if self.interpolate:
            Ad, Bd, cd = self._interpolated(s.Cv @ x)
            x1 = Ad @ x + Bd @ u + cd
            return x1, self.region_of(x1)
        r = self.region_of(x) if region is None else region
        x1 = s.Ad[r] @ x + s.Bd[r] @ u + s.cd[r]
        r1 = self.grid.index(s.Cv @ x1)
        if r1 == r or self.switching == 'step':
            return x1, r1
        return self.event_step(x, u, r)

    def _interpolated(self, v):
        s = self.sub
        weights = {0: 1.0}
        for i, bp in enumerate(self._bp):
            vi = min(max(v[i], bp[0]), bp[-1])
            j = min(int(np.searchsorted(bp, vi, side='right')) - 1, bp.size - 2)
            w = (vi - bp[j]) / (bp[j + 1] - bp[j])
            new = {}
            for flat, wt in weights.items():
                for dj, wj in ((0, 1.0 - w), (1, w)):
                    if wj:
                        key = flat + (j + dj) * self._strides[i]
                        new[key] = new.get(key, 0.0) + wt * wj
            weights = new
        Ad = sum(w * s.Ad[k] for k, w in weights.items())
        Bd = sum(w * s.Bd[k] for k, w in weights.items())
        cd = sum(w * s.cd[k] for k, w in weights.items())
        return Ad, Bd, cd

    def _taylor(self, r, x, u, t_max):
        """Vectors w_j with x(t) = x + sum_j t^j/j! w_j on region r, converged for t <= t_max."""
        s = self.sub
        A = s.A[r]
        w = A @ x + s.B[r] @ u + s.c[r]
        terms = [w]
        scale = max(np.abs(x).max(), np.abs(w).max() * t_max, 1e-300)
        fact = t_max
        for j in range(2, _TAYLOR_MAX):
            w = A @ w
            fact *= t_max / j
            terms.append(w)
            if np.abs(w).max() * fact <= _TAYLOR_TOL * scale:
                break
        return terms

    @staticmethod
    def _evaluate(x, terms, t):
        out = x.copy()
        coef = 1.0
        for j, w in enumerate(terms, start=1):
            coef *= t / j
            out += coef * w
        return out

    def event_step(self, x, u, r):
        """The step from ``x`` in region ``r`` across one or more region boundaries, located
        inside the step (see the module docstring); returns ``(x_next, region)``.
        """
        s = self.sub
        remaining = s.dt
        for _ in range(_MAX_EVENTS_PER_STEP):
            terms = self._taylor(r, x, u, remaining)
            x_end = self._evaluate(x, terms, remaining)
            v0 = s.Cv @ x
            v_end = s.Cv @ x_end
            r_end = self.grid.index(v_end)
            if r_end == r:
                return x_end, r
            tau, param, step = self._first_crossing(x, terms, remaining, v0, v_end, r)
            if tau is None:          # a crossing and a re-crossing within the step
                return x_end, r_end
            self.events += 1
            x = self._evaluate(x, terms, tau)
            # the new region follows from the direction of the crossing, not from v(tau),
            # which round-off may leave a hair on either side of the boundary
            r = self.grid.neighbour(r, param, step)
            remaining -= tau
            if remaining <= 0:
                return x, r
        return x_end, r_end

    def _first_crossing(self, x, terms, t_end, v0, v_end, r):
        """Earliest time in (0, t_end] at which a nonlinear parameter leaves region r's cell:
        ``(tau, parameter, +1 or -1)`` or ``(None, None, None)``.
        """
        s = self.sub
        best = (None, None, None)
        for i in range(len(self._bp)):
            lo, hi = self.grid.bounds(r, i)
            if lo <= v_end[i] < hi:
                continue
            target, step = (hi, 1) if v_end[i] >= hi else (lo, -1)
            coeffs = [s.Cv[i] @ w for w in terms]

            def f(t, coeffs=coeffs, v=v0[i], target=target):
                out, c = v - target, 1.0
                for j, a in enumerate(coeffs, start=1):
                    c *= t / j
                    out += c * a
                return out

            tau = _root(f, 0.0, t_end)
            if tau is not None and (best[0] is None or tau < best[0]):
                best = (tau, i, step)
        return best


def _root(f, a, b):
    """The root of f in (a, b] where f changes sign, or None (Brent's method, to round-off)."""
    fa, fb = f(a), f(b)
    if fa == 0.0:                  # starting on the boundary just crossed: look just after it
        a = a + 1e-9 * (b - a)
        fa = f(a)
    if fb == 0.0:
        return b
    if fa * fb > 0:
        return None
    from scipy.optimize import brentq      # (here: scipy.optimize costs a node ~0.35 s to import)
    return brentq(f, a, b, xtol=1e-18, rtol=4 * np.finfo(float).eps, maxiter=200)
