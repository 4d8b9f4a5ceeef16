"""The grid of nonlinear parameters: which sub-linear system (region) a state is in, and when
a run has diverged.

Region lookup
    Each nonlinear parameter ``v_i`` has strictly increasing breakpoints; they split its axis
    into cells (``scheme: switch``), and the cells of all parameters form a grid whose flat
    index (C order, as ``numpy.ravel_multi_index``) is the region. A value exactly on a
    breakpoint belongs to the cell above it (``searchsorted(side='right')``); NaN belongs to
    the last cell (it compares False with every breakpoint). :class:`RegionGrid` is the one
    definition; the compiled kernel's ``kernels._cell`` is its jitted twin, tested against it.
Divergence
    :func:`diverged` is the one test that ends a run: a non-finite state, a state component
    beyond :data:`DIVERGENCE_BOUND` in magnitude, or a generalized coordinate beyond its
    ``limits`` (the model's ``limits`` section). ``kernels._diverged`` is its jitted twin.

References
----------
P. C. Chen and E. Sulaeman, "Nonlinear Response of Aeroservoelastic Systems Using Discrete
State-Space Approach", AIAA Journal 41(9), 2003, sec. II (the m x n grid of nonlinear
parameter values) and III (the switching at each step).
"""
from bisect import bisect_right

import numpy as np

__all__ = ['RegionGrid', 'locate_region', 'diverged', 'diverged_rows', 'DIVERGENCE_BOUND']

#: Largest magnitude of any state component before a run counts as diverged. Far beyond any
#: physical response in SI units, and small enough that x @ x cannot overflow.
DIVERGENCE_BOUND = 1e12


class RegionGrid:
    """The cells of the nonlinear-parameter grid.

    Parameters
    ----------
    breakpoints : sequence of array_like
        Strictly increasing breakpoints of each nonlinear parameter.
    shape : tuple of int
        Cells along each parameter (``len(breakpoints[i]) + 1`` for ``scheme: switch``).
        A model without nonlinear parameters has the empty shape and the single region 0.
    """

    def __init__(self, breakpoints, shape):
        self.breakpoints = [np.asarray(b, float).ravel() for b in breakpoints]
        self.shape = tuple(int(s) for s in shape)
        if len(self.shape) != len(self.breakpoints):
            raise ValueError(f'{len(self.breakpoints)} parameters but a grid of shape '
                             f'{self.shape}')
        # Python floats: bisect on a list is several times faster than numpy for a few values
        self._bp = [b.tolist() for b in self.breakpoints]
        self.size = int(np.prod(self.shape)) if self.shape else 1

    @classmethod
    def of(cls, model_or_subsystems):
        """The grid of a :class:`~aeroservo_sim.model.system.Model` or
        :class:`~aeroservo_sim.model.database.SubSystems`.
        """
        obj = model_or_subsystems
        if hasattr(obj, 'nonlinear_parameters'):
            return cls([p.breakpoints for p in obj.nonlinear_parameters], obj.grid_shape)
        return cls(obj.breakpoints, obj.grid_shape)

    def index(self, v):
        """Flat region index of the nonlinear parameter values ``v`` (a sequence of floats).

        Parameters
        ----------
        v : sequence of float or ndarray
            One value per nonlinear parameter.

        Returns
        -------
        int
        """
        flat = 0
        shape = self.shape
        for i, bp in enumerate(self._bp):
            flat = flat * shape[i] + bisect_right(bp, v[i])
        return flat

    def cell(self, region):
        """The cell indices of a flat region index (one per parameter)."""
        return tuple(int(c) for c in np.unravel_index(region, self.shape)) if self.shape \
            else ()

    def bounds(self, region, i):
        """``(lo, hi)``: the interval of parameter ``i`` inside ``region``'s cell (the value
        belongs to the cell for ``lo <= v < hi``; infinite at the ends of the axis).
        """
        c = self.cell(region)[i]
        bp = self.breakpoints[i]
        lo = bp[c - 1] if c > 0 else -np.inf
        hi = bp[c] if c < bp.size else np.inf
        return lo, hi

    def neighbour(self, region, i, step):
        """The flat index of the cell ``step`` (+1 or -1) along parameter ``i`` from
        ``region``.
        """
        cell = list(self.cell(region))
        cell[i] += int(step)
        if not 0 <= cell[i] < self.shape[i]:
            raise ValueError(f'no cell {cell} in the grid {list(self.shape)}')
        return int(np.ravel_multi_index(tuple(cell), self.shape))

    def nearest_node(self, v):
        """Flat index of the grid node nearest to ``v`` (``scheme: interpolate``, where the
        breakpoints are the nodes).
        """
        idx = [int(np.argmin(np.abs(bp - v[i]))) for i, bp in enumerate(self.breakpoints)]
        return int(np.ravel_multi_index(idx, self.shape)) if idx else 0


def locate_region(model, v):
    """Flat region index of the nonlinear parameter values ``v`` of ``model`` (switch
    scheme); see :class:`RegionGrid`.
    """
    return RegionGrid.of(model).index(v)


def diverged(x, limits=()):
    """True if the state ``x`` ends a run: see the module docstring.

    Parameters
    ----------
    x : ndarray (n_states,)
    limits : array_like (n_coords,), optional
        Bounds of the first ``n_coords`` states (the generalized coordinates); ``inf`` for
        none. Empty: only non-finite values and :data:`DIVERGENCE_BOUND` stop the run.

    Returns
    -------
    bool
    """
    a = np.abs(x)
    if not a.max(initial=0.0) <= DIVERGENCE_BOUND:        # (NaN compares False)
        return True
    n = len(limits)
    return bool(n and np.any(a[:n] > limits))


def diverged_rows(X, limits=()):
    """:func:`diverged` of every row of ``X`` (n_rows, n_states): a boolean array."""
    A = np.abs(np.asarray(X, float))
    bad = ~(A.max(axis=1, initial=0.0) <= DIVERGENCE_BOUND)
    n = len(limits)
    if n:
        bad |= np.any(A[:, :n] > np.asarray(limits, float), axis=1)
    return bad
