"""The nonlinear aeroelastic system as data: coordinates, sub-linear systems (regions) on a grid
of nonlinear parameters, aerodynamics, inputs and outputs (Chen & Sulaeman 2003, sec. II).

These are the dataclasses a model file is read into; :func:`aeroservo_sim.model.schema.
load_model` builds and validates them (the file format is described there). Every quantity is
in SI units: m, rad, kg, N, s.

References
----------
P. C. Chen and E. Sulaeman, "Nonlinear response of aeroservoelastic systems using discrete
state-space approach", AIAA Journal 41(9), 2003.
"""
from dataclasses import dataclass, field

import numpy as np

from ..inputs.errors import ModelError

__all__ = ['Model', 'Coordinate', 'NonlinearParameter', 'Region', 'Output', 'InputChannel',
           'Aerodynamics', 'ModeShapes', 'COMPONENTS']


@dataclass
class Coordinate:
    """One generalized coordinate xi_i.

    Attributes
    ----------
    name : str
    unit : str
        ``m``, ``rad`` or ``-`` (a modal coordinate).
    description : str
    """

    name: str
    unit: str
    description: str = ''


@dataclass
class InputChannel:
    """An external generalized force: ``u`` times ``force`` acts on the coordinates.

    Attributes
    ----------
    name : str
    unit : str
    force : ndarray, shape (n,)
        The generalized force of a unit input on each coordinate.
    """

    name: str
    unit: str
    force: np.ndarray


@dataclass
class NonlinearParameter:
    """A nonlinear parameter V = c . xi + c_rate . xi' and the breakpoints along its axis.

    Attributes
    ----------
    name : str
    unit : str
    coefficients : ndarray, shape (n,)
        c, on xi.
    rate_coefficients : ndarray, shape (n,)
        c_rate, on xi'.
    breakpoints : ndarray
        Strictly increasing: cell boundaries (``switch``) or grid nodes (``interpolate``).
    """

    name: str
    unit: str
    coefficients: np.ndarray       # on xi
    rate_coefficients: np.ndarray  # on xi'
    breakpoints: np.ndarray


@dataclass
class Region:
    """One sub-linear system: a cell (or node) of the grid of nonlinear parameters.

    Attributes
    ----------
    name : str
    cell : tuple of int
        Its index along each nonlinear parameter (``()`` for a linear model).
    M, B, K : ndarray, shape (n, n)
        Generalized mass, damping and stiffness.
    offset_force : ndarray, shape (n,)
        The affine term on the right-hand side (e.g. +-K_beta delta0 for freeplay).
    """

    name: str
    cell: tuple
    M: np.ndarray
    B: np.ndarray
    K: np.ndarray
    offset_force: np.ndarray


@dataclass
class Output:
    """One output y = coefficients . q, where q depends on ``kind``.

    Attributes
    ----------
    name : str
    unit : str
    kind : {'displacement', 'velocity', 'acceleration', 'load'}
        q is xi, xi', xi'' or the elastic force K_r xi - offset_r of the current region.
    coefficients : ndarray, shape (n,)
    label : str
        What a person reads (``wing tip vertical acceleration (grid 63)``): the model
        file's ``label``, else the name. ``name`` stays the machine id (topics, CSV
        columns, JSON keys).
    """

    name: str
    unit: str
    kind: str
    coefficients: np.ndarray
    label: str = ''

    def __post_init__(self):
        self.label = self.label or self.name

    @property
    def title(self):
        """``label [unit]``: the axis label of a plot."""
        return f'{self.label} [{self.unit}]' if self.unit else self.label


@dataclass
class Aerodynamics:
    """Aerodynamic model after its rational fit (``rfa`` is None for ``type: none``).

    Attributes
    ----------
    kind : {'theodorsen', 'tabulated', 'none'}
    reference_length : float
        b [m] of the reduced frequency k = omega b / U.
    rfa, rfa_gust : fit or None
        The rational function approximation of Q_hh(ik) and of the gust column Q_hG(ik)
        (:func:`aeroservo_sim.aero.rfa.roger_fit`, or for ``method`` ``minimum-state`` the
        two :class:`~aeroservo_sim.aero.minstate.ColumnView` of one fit of both); ``rfa_gust``
        None without a gust input.
    table_k, table_Q, table_Qg : ndarray or None
        The tabulated reduced frequencies and forces the fit was made to.
    settings : dict
        ``lag_roots`` and ``k_max`` as used.
    method : {'roger', 'minimum-state'}
        The rational approximation (:mod:`aeroservo_sim.aero.rfa`,
        :mod:`aeroservo_sim.aero.minstate`).
    verify_k, verify_Q, verify_Qg : ndarray or None
        The dense verification table of ``aerodynamics.verification`` (forces the fit was
        not made to), if the model file has one.
    fit_report : dict
        ``aerodynamics.fit_report`` as the file stores it (the importer's verification).
    verification : dict
        ``'Qhh'`` / ``'Qhg'`` -> :class:`~aeroservo_sim.aero.verification.FitReport` of the
        fits this model built, against the verification table, computed at load time.
    gust_stations : ndarray or None
        ``aerodynamics.gust_stations``: the distances [m] aft of the gust's reference point
        (the first, 0) of the stations the gust column is split into, one column of the table
        each (the forces of the boxes nearest that station, with their phase relative to it).
        Station j meets the gust ``x_j / U`` later: the inputs of the gust are then three per
        station, each the gust at its own delay (:mod:`aeroservo_sim.model.gust_stations`).
        None: one fitted gust column, its phase lag inside the fit.
    """

    kind: str
    reference_length: float
    rfa: object = None
    rfa_gust: object = None
    table_k: np.ndarray = None
    table_Q: np.ndarray = None
    table_Qg: np.ndarray = None
    settings: dict = field(default_factory=dict)
    method: str = 'roger'
    verify_k: np.ndarray = None
    verify_Q: np.ndarray = None
    verify_Qg: np.ndarray = None
    fit_report: dict = field(default_factory=dict)
    verification: dict = field(default_factory=dict)
    gust_stations: np.ndarray = None

    @property
    def fit_warnings(self):
        """One line per fit worse than its threshold on the verification grid: from the
        load-time verification if the model has a verification table, else the file's.
        """
        if self.verification:
            return [r.warning() for r in self.verification.values() if not r.ok]
        return list(self.fit_report.get('warnings') or [])

    @property
    def lag_roots(self):
        """The Roger lag roots (none without aerodynamics)."""
        return np.zeros(0) if self.rfa is None else self.rfa.lag_roots

    @property
    def has_gust(self):
        """Whether the model has the gust input."""
        return self.rfa_gust is not None

    @property
    def n_gust_columns(self):
        """Columns of the gust (one per station; 1 for a fitted column; 0 without)."""
        if not self.has_gust:
            return 0
        return 1 if self.gust_stations is None else len(self.gust_stations)

    def rational_form(self):
        """The fit in state-space form, Roger's and the minimum-state alike.

        Returns
        -------
        A_hh : ndarray (3, n, n)
            A0, A1, A2 of Q_hh.
        A_hg : ndarray (3, n, n_g) or None
            Those of the gust's columns (:attr:`n_gust_columns`: one, or one per station).
        roots : ndarray (n_a,)
            The lag root of each aerodynamic lag state.
        D : ndarray (n, n_a)
            ``Q(p) = A0 + A1 p + A2 p^2 + D (p I - R)^-1 [E_h  E_g] p``, ``R = -diag(roots)``.
        E_h : ndarray (n_a, n)
        E_g : ndarray (n_a, n_g) or None
        """
        if self.method == 'minimum-state':
            whole = self.rfa.fit
            n = self.rfa.terms.shape[2]
            roots, D, E = whole.lag_form()
            gust = self.has_gust
            return (whole.A[:, :, :n], whole.A[:, :, n:] if gust else None, roots, D,
                    E[:, :n], E[:, n:] if gust else None)
        rh, Dh, Eh = self.rfa.lag_form()
        n = Dh.shape[0]
        if not self.has_gust:
            return self.rfa.terms, None, rh, Dh, Eh, None
        rg, Dg, Eg = self.rfa_gust.lag_form()
        E_h = np.concatenate([Eh, np.zeros((rg.size, n))])
        E_g = np.concatenate([np.zeros((rh.size, Eg.shape[1])), Eg])
        return (self.rfa.terms, self.rfa_gust.terms, np.concatenate([rh, rg]),
                np.concatenate([Dh, Dg], axis=1), E_h, E_g)

    @property
    def n_lag_states(self):
        """Aerodynamic lag states of the state space (0 without aerodynamics)."""
        if self.rfa is None:
            return 0
        if self.method == 'minimum-state':
            return self.rfa.fit.n_lag_states
        return self.rfa.n_lag_states + (self.rfa_gust.n_lag_states if self.has_gust else 0)

    def lag_state_names(self, coordinates):
        """Names of the lag states: Roger's ``lag{j}_{coordinate}`` then ``lag{j}_gust``, the
        minimum-state's ``lag{a}``.
        """
        if self.rfa is None:
            return []
        if self.method == 'minimum-state':
            return [f'lag{a}' for a in range(self.n_lag_states)]
        out = [f'lag{j}_{q}' for j in range(self.lag_roots.size) for q in coordinates]
        if self.has_gust:
            suffix = [''] if self.gust_stations is None else \
                [str(s) for s in range(len(self.gust_stations))]
            out += [f'lag{j}_gust{s}' for j in range(self.rfa_gust.lag_roots.size)
                    for s in suffix]
        return out


#: The six components of a grid, in the order of a ``mode_shapes`` array's rows.
COMPONENTS = ('T1', 'T2', 'T3', 'R1', 'R2', 'R3')


@dataclass
class ModeShapes:
    """The structural mode shapes at the grids of an imported model (``mode_shapes``).

    Attributes
    ----------
    grids : list of int
        Grid ids, in the order of the rows.
    phi : ndarray, shape (6 * len(grids), n)
        Six rows per grid (T1 T2 T3 R1 R2 R3, :data:`COMPONENTS`, in the grid's displacement
        system), one column per coordinate: the physical displacement is ``phi @ xi``.
    """

    grids: list
    phi: np.ndarray

    def row(self, grid, component):
        """The row of ``grid``'s component (1 to 6, or ``'T1'`` ... ``'R3'``); KeyError for
        a grid that is not there.
        """
        c = COMPONENTS.index(component) + 1 if isinstance(component, str) else component
        return self.phi[6 * self.grids.index(grid) + c - 1]


@dataclass
class Model:
    """A parsed, validated model. Build with :func:`aeroservo_sim.model.schema.load_model`.

    Attributes
    ----------
    source : str
        The model file (or ``'<model>'``).
    name, description : str
    parameters : dict
        The named numbers of the file's ``parameters`` section.
    coordinates : list of Coordinate
    aero : Aerodynamics
    density : float
        Air density [kg/m^3].
    speeds : list of float
        Airspeeds [m/s] whose sub-systems the run-time database builds in advance.
    inputs : list of InputChannel
    nonlinear_parameters : list of NonlinearParameter
    scheme : {'switch', 'interpolate'}
    regions : list of Region
        In the grid's C order (cell or node index flattened).
    nominal_region : int
        Index of the linear system without the nonlinearity.
    outputs : list of Output
    limits : ndarray, shape (n,)
        Divergence bound of each coordinate (inf: none).
    content_hash : str
        Of the file's content and every array file it reads.
    raw : dict
        The parsed file, as read (for :meth:`with_parameters`).
    speed : float or None
        The airspeed [m/s] of a run unless one is given.
    initial : dict
        The initial condition of a run unless one is given.
    trim : dict or None
    gusts : list of dict or None
    flutter_scan : ndarray or None
        The default airspeeds [m/s] of a flutter scan.
    base_dir : str
        The folder array and table files are read from.
    reader : callable
        ``reader(raw, source, base_dir)`` that read this model
        (:func:`aeroservo_sim.model.schema.model_from_dict`); :meth:`with_parameters` reads
        the changed file with it.
    mode_shapes : ModeShapes or None
        The mode shapes at the grids (an imported model's ``mode_shapes``).
    """

    source: str
    name: str
    description: str
    parameters: dict
    coordinates: list
    aero: Aerodynamics
    density: float
    speeds: list
    inputs: list
    nonlinear_parameters: list
    scheme: str
    regions: list
    nominal_region: int
    outputs: list
    limits: np.ndarray
    content_hash: str
    raw: dict = field(repr=False, default=None)
    speed: float = None
    initial: dict = field(default_factory=dict)
    trim: dict = None
    gusts: list = None
    flutter_scan: np.ndarray = None
    base_dir: str = '.'
    reader: object = field(repr=False, compare=False, default=None)
    mode_shapes: ModeShapes = field(repr=False, default=None)

    @property
    def n(self):
        """Number of generalized coordinates."""
        return len(self.coordinates)

    @property
    def coordinate_names(self):
        return [c.name for c in self.coordinates]

    @property
    def region_names(self):
        return [r.name for r in self.regions]

    @property
    def grid_shape(self):
        """Cells (switch) or nodes (interpolate) along each nonlinear parameter."""
        extra = 1 if self.scheme == 'switch' else 0
        return tuple(p.breakpoints.size + extra for p in self.nonlinear_parameters)

    def with_parameters(self, **values):
        """The same model with named parameters replaced (for sweeps).

        Raises
        ------
        ModelError
            For a name that is not one of the model's ``parameters``.
        """
        for name in values:
            if name not in self.parameters:
                raise ModelError(f'unknown parameter {name!r}; the model has '
                                 f'{sorted(self.parameters)}', self.source, 'parameters')
        raw = dict(self.raw)
        params = dict(raw.get('parameters') or {})
        params.update({k: float(v) for k, v in values.items()})
        raw['parameters'] = params
        return self.reader(raw, self.source, base_dir=self.base_dir)
