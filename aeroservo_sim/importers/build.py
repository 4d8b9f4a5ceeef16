"""Assemble a project model (YAML + .npz) from a ZAERO deck and its Nastran files.

Any ZAERO deck of the cards :mod:`.zaero` reads: an NLFLTR deck gives the regions of its table
(any switches along one or two parameters), a deck without NLFLTR (a linear flutter deck such
as ZAERO's HA145E) one region ``linear``; modes at any generalized mass. See
``docs/user/zaero_import.md``.

The pipeline, for the strut-braced wing of Chen & Sulaeman (2003), sec. VI (the deck
``strutwing.inp`` with ``buckled.f06``, ``nominal.kgg``, ``wbuckled.kgg``, ``buckled.mgh``):

1. structure: grids and coordinate systems from the f06 bulk-data echo, the modes Phi (unit
   modal mass) from its eigenvector tables, the g-set stiffness matrices from the OP4 files
   named by ``ASSIGN MATRIX``; the generalized stiffness of each sub-system is Phi^T K Phi
   (the ``NLSYSM`` cards: BASE = the modes' own, a matrix name = that K projected);
2. aerodynamics: boxes of the CAERO7 macroelements, the doublet-lattice AIC at the MKAEROZ
   Mach number and reduced frequencies (plus k = 0), the splines (SPLINE1 surface, SPLINE2
   beam, SPLINE3 and ATTACH rigid), Q_hh(ik) and the gust column Q_hG(ik);
3. the nonlinear parameters of ``NLFLTR`` (forces K_nominal Phi xi at the named grids,
   seed eq. 10) and its table of sub-systems, the outputs of ``MLDPRNT``, the trim cases of
   ``MLDTRIM`` / ``DMI``, the gust of ``DGUST``, the flight condition of ``FIXMDEN``;
4. everything converted to SI **here and only here** (:class:`Units`), written as a model
   file whose matrices live in one ``.npz`` next to it.

Generalized coordinates are the deck's (its trim vectors apply as they are); with SI units
the generalized mass is ``(slug ft^2 -> kg m^2) I = 1.3558 I`` for the SBW's unit modal mass,
``diag(GM) (slinch in^2 -> kg m^2)`` for HA145E's.
"""
import json
import os
import time
from dataclasses import dataclass, field

import numpy as np

from ..inputs import limits
from .bulk import BulkError
from .free_format import read_free_modes
from .nastran import read_f06, read_op4
from .zaero import NOT_SUPPORTED, read_deck, resolve

__all__ = ['Units', 'ImportResult', 'import_zaero', 'structural_grids']

FT = 0.3048              # m
SLUG = 14.593902937      # kg
LBF = 4.4482216152605    # N
SLINCH = LBF / 0.0254    # kg: lbf s^2 / in (ZAERO's SLIN)
LBM = 0.45359237         # kg


@dataclass(frozen=True)
class Units:
    """The deck's mass and length units (ZAERO AEROZ FMMUNIT / FMLUNIT) and their SI factors.

    The only place where a unit is converted: length, mass, force, density, velocity,
    generalized mass/stiffness/force (mass length^2), and the GAF (length^3: F = q Q xi).
    """

    mass: str = 'SLUG'
    length: str = 'FT'

    @property
    def L(self):
        return {'FT': FT, 'IN': 0.0254, 'M': 1.0}[self.length]

    @property
    def Mass(self):
        # ZAERO: 'SLUG' with FT, 'SLIN' (slinch, lbf s^2/in) with IN, 'KG' with M; N/M means
        # newtons and m
        return {'SLUG': SLUG, 'SLIN': SLINCH, 'LBM': LBM, 'KG': 1.0, 'N': 1.0}[self.mass]

    @property
    def F(self):
        return self.Mass * self.L            # mass length / s^2

    def length_si(self, x):
        return np.asarray(x, float) * self.L

    def velocity_si(self, v):
        return np.asarray(v, float) * self.L

    def density_si(self, rho):
        return np.asarray(rho, float) * self.Mass / self.L ** 3

    def force_si(self, f):
        return np.asarray(f, float) * self.F

    def generalized_si(self, g):
        """Generalized mass, stiffness or force of the deck's coordinates (mass length^2)."""
        return np.asarray(g, float) * self.Mass * self.L ** 2

    def gaf_si(self, q):
        """GAF (length^3, so that q Q is a generalized force)."""
        return np.asarray(q) * self.L ** 3

    def acceleration_si(self, a):
        return np.asarray(a, float) * self.L

    @classmethod
    def from_aeroz(cls, card):
        mass = (card.text(4) or 'SLUG').replace('/', '')
        length = card.text(5) or 'FT'
        if mass == 'N':
            mass = 'KG'
        if length not in ('FT', 'IN', 'M') or mass not in ('SLUG', 'SLIN', 'LBM', 'KG'):
            raise BulkError(f'units {mass}/{length} are not supported (SLUG, SLIN, LBM or '
                            'N; FT, IN or M)',
                            card.source, card.where(4))
        return cls(mass, length)


@dataclass
class ImportResult:
    """What :func:`import_zaero` produced: the model dict, the arrays, a report, timings."""

    model: dict
    arrays: dict
    report: dict
    timings: dict = field(default_factory=dict)
    #: what the import's picture draws (:func:`.pictures.geometry_of_zaero`): grids, the
    #: f06's element cards, boxes, the splines (points -> g-set operator), modes, units
    geometry: dict = None


def structural_grids(f06, systems):
    """GridSet of the f06's eigenvector grids (positions and displacement axes in basic)."""
    from ..aero.splines import GridSet
    cards = {c.integer(1): c for c in f06.cards if c.name == 'GRID'}
    pos, axes = [], []
    for gid in f06.grids:
        c = cards.get(gid)
        if c is None:
            raise BulkError(f'grid {gid} of the eigenvectors has no GRID card in the echo',
                            getattr(f06, 'source', 'the modal file'), 'GRID')
        cp, cd = c.integer(2, 0), c.integer(6, 0)
        for cid, fld in ((cp, 2), (cd, 6)):
            if cid not in systems:
                raise BulkError(f'coordinate system {cid} is not defined', c.source,
                                c.where(fld))
        pos.append(systems[cp].to_basic([c.real(i, 0.0) for i in (3, 4, 5)]))
        axes.append(systems[cd].axes)
    return GridSet(f06.grids, np.array(pos), np.array(axes))


def _dof(grids, gid, component):
    """g-set index of ``component`` (1..6) of grid ``gid``."""
    return 6 * grids.index(gid) + component - 1


_COMPONENT = {'T1': 1, 'T2': 2, 'T3': 3, 'R1': 4, 'R2': 5, 'R3': 6}


def _clean_rigid(K, eigenvalues, tol=1e-6):
    """Symmetrize a projected stiffness; zero the rows/columns of the rigid-body modes
    (eigenvalue 0 in the f06) whose projected energy is round-off.
    """
    K = 0.5 * (K + K.T)
    scale = np.max(np.abs(np.diag(K)))
    for i, lam in enumerate(eigenvalues):
        if lam == 0.0 and np.max(np.abs(K[i])) < tol * scale:
            K[i, :] = 0.0
            K[:, i] = 0.0
    return K


@dataclass
class RfaRequest:
    """The rational approximation a deck asks for (``MINSTAT``, ``AEROLAG``, ``APCONST``).

    Attributes
    ----------
    method : {'roger', 'minimum-state'}
        ZAERO: ``MINSTAT`` with ITMAX (its third field) blank or 0 is Roger's method, ITMAX > 0 the
        (modified) minimum-state method with that many iterations (the cropped-wing ASE
        example's output says so for its two MINSTAT cards).
    roots : ndarray
        ``AEROLAG``'s roots, or ZAERO's default when R1 is blank or 0
        (:func:`~aeroservo_sim.aero.rfa.zaero_lag_roots`).
    constraints : Constraints or None
        ``APCONST`` (MINSTAT's APCID), its indices moved from the deck's k list to the
        fitted one (which adds k = 0 and the gap points); an exact point at the deck's first
        k is taken at the added k = 0.
    gust_constraints : Constraints or None
        The gust column's where they differ (``free_terms``: the deck's zeros kept there).
    iterations : int
    source : str
        What was read, for the report.
    """

    method: str
    roots: np.ndarray
    constraints: object
    iterations: int
    source: str
    gust_constraints: object = None
    gust_roots: np.ndarray = None

    def describe(self):
        cons = '' if self.constraints is None else f', {self.constraints.as_dict()}'
        if self.gust_constraints is not None:
            cons += f', gust column {self.gust_constraints.as_dict()}'
        states = f'{self.roots.size} lags' + (' per mode' if self.method == 'roger' else '')
        if self.gust_roots is not None:
            states += f', {self.gust_roots.size} for the gust column'
        return f'{self.method} ({states}{cons}; {self.source})'


def _rfa_section(request):
    """The model file's ``aerodynamics.rfa``: method, roots, constraints, iterations."""
    out = {'method': request.method, 'lag_roots': [float(r) for r in request.roots]}
    if request.constraints is not None:
        out['constraints'] = request.constraints.as_dict()
    if request.gust_constraints is not None:
        out['gust_constraints'] = request.gust_constraints.as_dict()
    if request.gust_roots is not None:
        out['gust_lag_roots'] = [float(r) for r in request.gust_roots]
    if request.method == 'minimum-state':
        out['iterations'] = request.iterations
    return out


def rfa_request(deck, deck_path, k_deck, k_fit, method=None, lags=None, free_terms=False,
                gust_lags=None):
    """Read the deck's request for a rational approximation.

    ``method`` overrides MINSTAT's; ``lags`` AEROLAG's count (with ZAERO's default roots);
    ``free_terms`` frees A1 and A2 where APCONST holds them at zero (DA1, DA2 = -1);
    ``gust_lags`` gives the gust column its own lag roots (Roger, ZAERO's default spacing).
    """
    from ..aero.rfa import Constraints, zaero_lag_roots
    ms = deck.first('MINSTAT', required=False)
    itmax = (ms.integer(3) or 0) if ms is not None else 0
    lagid = ms.integer(2) if ms is not None else None
    lag_cards = [c for c in deck.all('AEROLAG') if lagid is None or c.integer(1) == lagid]
    lag = lag_cards[0] if lag_cards else None
    if ms is not None and lagid is not None and lag is None:
        raise BulkError(f'MINSTAT {ms.integer(1)} names AEROLAG {lagid}, which the deck does '
                        'not have', deck_path, 'MINSTAT LAGID')
    nlag = lag.integer(2, 4) if lag is not None else 4
    given = [abs(v) for v in lag.reals(3)] if lag is not None else []
    k_max = float(np.max(k_deck))
    if lags is not None:
        nlag, given = int(lags), []
    if given and any(v > 0 for v in given):
        if len(given) != nlag:
            raise BulkError(f'AEROLAG {lag.integer(1)} gives {len(given)} roots for NLAG '
                            f'{nlag}', deck_path, 'AEROLAG')
        roots, how = np.array(given), 'AEROLAG roots'
    else:
        roots, how = zaero_lag_roots(k_max, nlag), "ZAERO's default roots 1.7 k_max (i/(n+1))^2"
    constraints = gust_constraints = None
    apcid = ms.integer(4) if ms is not None else None
    if apcid:
        hits = [c for c in deck.all('APCONST') if c.integer(1) == apcid]
        if not hits:
            raise BulkError(f'MINSTAT names APCONST {apcid}, which the deck does not have',
                            deck_path, 'MINSTAT APCID')
        ap = hits[0]
        if (ap.integer(5, 1), ap.integer(6, 1)) != (1, 1):
            raise BulkError('APCONST with more than one row or column partition is not '
                            'supported', deck_path, f'APCONST {apcid} fields NRP, NCP')
        das = []
        for index in (2, 3, 4):
            v = ap.integer(index, 0)
            if v > 0:
                if v > len(k_deck):
                    raise BulkError(f'index {v} beyond the {len(k_deck)} reduced frequencies '
                                    'of MKAEROZ', deck_path, f'APCONST {apcid} DA{index - 2}')
                # the deck's first k stands for the steady forces where the fitted list has
                # k = 0 (the importer adds it; ZAERO's lists here start at 0.02): matching at
                # 0.02 gives the free plunge a spurious aerodynamic spring (an aperiodic root
                # at the scan's first speed), matching at 0 keeps the statics exact
                kv = 0.0 if (v == 1 and k_fit[0] == 0.0) else k_deck[v - 1]
                v = int(np.argmin(abs(k_fit - kv))) + 1
            das.append(v)
        constraints = Constraints(*das)
        if free_terms and any(v == -1 for v in das[1:]):
            # Q_hh gets its damping and apparent-mass terms; the gust column keeps the deck's
            gust_constraints = constraints
            constraints = Constraints(das[0], *(0 if v == -1 else v for v in das[1:]))
    chosen = method or ('minimum-state' if itmax > 0 else 'roger')
    source = (f'MINSTAT {ms.integer(1)}, ITMAX {itmax or "blank"}' if ms is not None
              else 'no MINSTAT') + f', AEROLAG {nlag}, {how}'
    asked = [f'{method}' if method and method != ('minimum-state' if itmax > 0 else 'roger')
             else '', f'{int(lags)} lags' if lags is not None else '',
             'A1, A2 free' if free_terms else '']
    if any(asked):
        source += '; asked on the command line: ' + ', '.join(a for a in asked if a)
    gust_roots = None
    if gust_lags is not None:
        if chosen != 'roger':
            raise BulkError("--gust-lags is for Roger's method (the minimum-state method "
                            'shares its lag states)', deck_path, 'MINSTAT')
        gust_roots = zaero_lag_roots(k_max, int(gust_lags))
        source += f'; gust column: {int(gust_lags)} lags'
    return RfaRequest(chosen, roots, constraints, itmax or 100, source, gust_constraints,
                      gust_roots)


@dataclass
class _Sources:
    """What the deck and its files hold, read and cross-checked (stage 1)."""

    deck: object            # the ZAERO deck (:func:`.zaero.read_deck`)
    f06: object             # the modal f06 (:func:`.nastran.read_f06`)
    fem_file: str           # its name as the deck gives it
    units: Units
    matrices: dict          # MNAME -> (path, g-set matrix) of ASSIGN MATRIX
    grids: object           # :class:`~aeroservo_sim.aero.splines.GridSet`

    @property
    def phi(self):
        """The modes (g-set DOF x modes, as the modal file gives them)."""
        return self.f06.shapes

    @property
    def gm(self):
        """The generalized masses of the modes (deck units; 1 for unit modal mass)."""
        return self.f06.generalized_mass


@dataclass
class _Structure:
    """The sub-systems and the nonlinear parameters, in the deck's units (stage 2).

    A deck without NLFLTR has one sub-system (``None``: the modes' own stiffness), no
    parameters and one cell ``()``.
    """

    nlsysm: dict            # NLSYSM id -> stiffness name (BASE or an MNAME)
    stiff: dict             # NLSYSM id -> generalized stiffness Phi^T K Phi
    table: object           # the NLFLTR table of sub-systems (None: a linear deck)
    KPhi: np.ndarray        # force recovery K_nominal Phi (g-set DOF x modes), or None
    params: list            # (name, row, unit kind 'force'|'length'|'angle') per parameter
    switches: tuple         # the switching breakpoints along each parameter (deck units)
    cell_system: dict       # grid cell -> NLSYSM id
    nominal_cell: tuple = (0, 0)    # the cell where every parameter is zero
    names: dict = None      # cell -> region name
    labels: list = None     # parameter labels (model file names)


#: Gust stations of an import unless asked otherwise: ``'auto'``, :func:`auto_gust_stations`.
GUST_STATIONS = 'auto'


def auto_gust_stations(boxes, reference_length, k_max):
    """The default number of gust stations: spaced at most ``pi b / k_max`` apart along the
    flow, so that the phase lag left inside a station is at most half a wave at the highest
    tabulated k.

    At least two stations, at most ``limits.GUST_STATIONS``. The strut-braced wing: 22.6 m at
    k_max = 5, b = 4.92 m, 9 stations; its 2.5 g gust then comes within 3 % RMS of the
    frequency-domain reference at the tip, where one fitted column was 14-19 % off
    (``test_frequency_reference``), and 4, 8 or 16 stations give
    the same to 0.1 %.
    """
    x = boxes.collocation[:, 0]
    span = float(x.max() - x.min())
    n = int(np.ceil(k_max * span / (np.pi * reference_length))) + 1
    return int(min(max(n, 2), limits.GUST_STATIONS))


@dataclass
class _Aerodynamics:
    """The doublet-lattice GAFs and their Roger fit, in the deck's units (stage 3)."""

    mach: float
    k: np.ndarray           # reduced frequencies, k = omega b / V (with k = 0)
    b: float                # reference semichord REFC / 2
    boxes: object           # :class:`~aeroservo_sim.aero.dlm.Boxes`
    Qhh: np.ndarray
    Qhg: np.ndarray
    roots: np.ndarray       # Roger lag roots
    fit: object
    fit_g: object
    k_deck: np.ndarray = None       # the deck's MKAEROZ list (with k = 0)
    k_added: np.ndarray = None      # fitting frequencies added in its gaps (fill_gaps)
    k_verify: np.ndarray = None     # the dense verification grid (verification_grid)
    Qhh_verify: np.ndarray = None
    Qhg_verify: np.ndarray = None
    verification: dict = None       # 'Qhh', 'Qhg' -> FitReport on the dense grid
    at_fitted: dict = None          # 'Qhh', 'Qhg' -> FitReport at the fitting frequencies
    request: object = None          # the RfaRequest the fits follow
    stations: np.ndarray = None     # gust stations aft of the first (deck units), or None
    x_ref: float = 0.0              # the gust's reference point along x (deck units)


def import_zaero(deck_path, progress=None, bending_only=(), gap_fill=True, rfa=None, lags=None,
                 free_terms=False, gust_lags=None, gust_stations=GUST_STATIONS):
    """Read the deck and its files; compute the GAFs; return the model and its arrays.

    The stages, each a function: read the deck and its files (:func:`_read_sources`), the
    sub-systems and nonlinear parameters (:func:`_structure`), the aerodynamics
    (:func:`_aerodynamics`: doublet lattice, splines, GAFs, Roger fit), the flight condition,
    trim, gust, outputs and limits (:func:`_sections`), then everything in SI as arrays
    (:func:`_arrays`), the model file (:func:`_model`) and the report (:func:`_report`).

    Parameters
    ----------
    deck_path : str
    progress : callable, optional
        ``progress(stage)`` with the name of each stage as it starts.
    bending_only : iterable of str
        Labels of CAERO7 macroelements whose beam spline transfers bending only (no twist):
        see the README on the strut of the strut-braced wing.
    gap_fill : bool
        Add fitting frequencies where the deck's k list leaves a gap
        (:func:`~aeroservo_sim.aero.verification.fill_gaps`: consecutive positive k with a
        ratio above 2.5 get geometric points so that no ratio exceeds 2); False keeps the
        deck's list only. Either way the fits are verified on a dense grid (the report's
        ``fit_verification``, with a warning per fit worse than 5 %).
    rfa : {'roger', 'minimum-state'}, optional
        The rational approximation; default the deck's (:func:`rfa_request`).
    lags : int, optional
        Lag roots (Roger: per mode; minimum-state: in all), ZAERO's default spacing; default
        AEROLAG's.
    free_terms : bool
        Fit A1 and A2 of Q_hh where the deck's APCONST holds them at zero.
    gust_lags : int, optional
        Roger: lag roots of the gust column's own (default AEROLAG's, shared with Q_hh).
    gust_stations : int or 'auto'
        Split the gust column into this many stations along the flow, each fed the gust with
        its own delay (:mod:`aeroservo_sim.model.gust_stations`; default ``'auto'``,
        :func:`auto_gust_stations`); 0: one fitted column, its phase lag inside the fit.

    Returns
    -------
    ImportResult
    """
    say = progress or (lambda stage: None)
    bending_only = {str(b).upper() for b in bending_only}
    timings = {}
    t0 = time.perf_counter()
    say('read')
    src = _read_sources(deck_path)
    timings['read_s'] = time.perf_counter() - t0
    t1 = time.perf_counter()
    st = _structure(src, deck_path)
    timings['structure_s'] = time.perf_counter() - t1
    aero = _aerodynamics(src, deck_path, bending_only, say, timings, gap_fill,
                         (rfa, lags, free_terms, gust_lags), gust_stations)
    sections = _sections(src, st, aero.x_ref)
    arrays = _arrays(src, st, aero, sections, deck_path)
    model = _model(deck_path, src, st, aero, sections)
    report = _report(deck_path, src, st, aero, sections, bending_only)
    timings['total_s'] = time.perf_counter() - t0
    geometry = {'title': _picture_title(deck_path, src, aero), 'grids': src.grids,
                'cards': src.f06.cards, 'boxes': aero.boxes, 'units': src.units,
                'spline': _spline_function(src, deck_path, aero.boxes, bending_only),
                'phi': src.phi, 'modes': src.f06.modes,
                'frequencies_hz': src.f06.frequencies_hz}
    return ImportResult(model, arrays, report, timings, geometry)


def _picture_title(deck_path, src, aero):
    splines = ', '.join(sorted({f'{s.kind} spline on {"/".join(s.labels)}'
                                for s in src.deck.splines}))
    return (f'{os.path.basename(deck_path)} (ZAERO) with {src.fem_file}: '
            f'{len(src.grids.ids)} grids, {aero.boxes.n} boxes (half model); {splines}')


def _read_sources(deck_path):
    """Stage 1: the deck, its modal data (``ASSIGN FEM``: an MSC f06, or ZAERO's free format
    with ``FORM=FREE``, :mod:`.free_format`), units (``AEROZ``) and the g-set matrices of
    ``ASSIGN MATRIX``, checked against each other (g-set size). The modes are those of the
    modal file with eigenvectors, at any generalized mass.
    """
    probe = read_deck(deck_path)
    fem = probe.assigned('FEM')
    if not fem:
        raise BulkError('no ASSIGN FEM= (the modal f06) in the executive control', deck_path,
                        'ASSIGN FEM')
    fem_file, fem_opts = fem[0]
    form = fem_opts.get('FORM', 'MSC').upper()
    if form not in ('MSC', 'NASTRAN', 'FREE'):
        raise BulkError(f'ASSIGN FEM FORM={fem_opts.get("FORM")} is not supported (MSC f06 or '
                        'FREE)', deck_path, 'ASSIGN FEM')
    if probe.unsupported_splines:          # the first card the model would silently lose
        c = probe.unsupported_splines[0]
        raise BulkError(f'{c.name} is not supported by this importer '
                        f'({NOT_SUPPORTED[c.name]})', c.source, c.where(1))
    for f in probe.cpfact:                # a CPFACT form the importer does not apply
        if isinstance(f, BulkError):
            raise f
    _mkaeroz(probe)                       # a supersonic deck stops before its modal file
    probe.first('FIXMDEN')                # the flight condition (a trim-only deck has none)
    for key in ('FEM', 'MATRIX'):         # every file the deck assigns, before reading any
        for fname, _opts in probe.assigned(key)[:1 if key == 'FEM' else None]:
            if not os.path.exists(resolve(probe, fname)):   # (devices: the bounded reader)
                raise BulkError(f'{fname!r} does not exist (relative to the deck\'s folder)',
                                deck_path, f'ASSIGN {key}={fname}')
    f06 = (read_free_modes if form == 'FREE' else read_f06)(resolve(probe, fem_file))
    deck = read_deck(deck_path, [c for c in f06.cards if c.name == 'CORD2R'])
    units = Units.from_aeroz(deck.first('AEROZ'))
    matrices = {}
    for fname, opts in deck.assigned('MATRIX'):
        mname = opts.get('MNAME')
        if not mname:
            raise BulkError(f'ASSIGN MATRIX={fname} has no MNAME', deck_path, 'ASSIGN MATRIX')
        matrices[mname.upper()] = (resolve(deck, fname), read_op4(resolve(deck, fname))[0])
    grids = structural_grids(f06, deck.systems)
    ndof = grids.n_dof
    for mname, (path, mat) in matrices.items():
        # a g-set matrix (stiffness, M_gg Phi) must fit the structure; other matrices (a
        # control law's ABCD of an ASE deck) are not used here
        if mat.shape[0] != ndof and mname in _gset_names(deck):
            raise BulkError(f'has {mat.shape[0]} rows but the structure has {ndof} '
                            f'g-set DOF ({len(grids.ids)} grids x 6)', path, mname)
    matrices = {n: v for n, v in matrices.items() if v[1].shape[0] == ndof}
    return _Sources(deck, f06, fem_file, units, matrices, grids)


def _gset_names(deck):
    """The ASSIGN MATRIX names the import uses as g-set matrices: NLSYSM stiffnesses, the
    force-recovery matrix of ALTER (default NOMKGG), and M_gg Phi (SMGH).
    """
    alter = deck.first('ALTER', required=False)
    names = {(c.text(16) or 'BASE') for c in deck.all('NLSYSM')} | {'SMGH'}
    names.add(alter.text(6) if alter is not None else 'NOMKGG')
    return names


def _structure(src, deck_path):
    """Stage 2: the generalized stiffness of each sub-system (``NLSYSM``: BASE = the modes'
    own, a matrix name = Phi^T K Phi), the nonlinear parameters of ``NLFLTR`` (forces
    K_nominal Phi xi at the named grids, seed eq. 10, or grid displacements Phi xi, each a
    sum of terms) and its table of sub-systems. A deck without NLFLTR is one linear system.
    """
    deck, matrices, ndof, phi = src.deck, src.matrices, src.grids.n_dof, src.phi
    lam, gm = src.f06.eigenvalues, src.gm
    base = np.diag(lam * gm)                    # Phi^T K Phi of the modes, any modal mass
    nlsysm = {}
    for c in deck.all('NLSYSM'):
        sid = c.integer(1, required=True)
        kname = (c.text(16) or 'BASE')
        nlsysm[sid] = kname
    # the force-recovery stiffness: ALTER ... SKGH = NOMKGG * SPHI
    alter = deck.first('ALTER', required=False)
    krec_name = alter.text(6) if alter is not None else 'NOMKGG'
    KPhi = matrices[krec_name][1] @ phi if krec_name in matrices else None
    tables = deck.nonlinear_tables()
    if not tables:
        return _Structure({None: 'BASE'}, {None: base}, None, KPhi, [], (), {(): None}, (),
                          {(): 'linear'}, [])
    table = tables[0]
    used = {int(x) for x in np.unique(table.systems)}
    stiff = {}
    for sid in sorted(used):
        if sid not in nlsysm:
            raise BulkError(f'the NLFLTR table names NLSYSM {sid}, which the deck does not '
                            'have', deck_path, f'NLFLTR {table.setid}')
    for sid, kname in nlsysm.items():
        if kname == 'BASE':
            stiff[sid] = base
        else:
            if kname not in matrices:
                raise BulkError(f'NLSYSM {sid} names stiffness {kname!r}, which no ASSIGN '
                                f'MATRIX provides', deck_path, f'NLSYSM {sid}')
            path, Kgg = matrices[kname]
            if Kgg.shape != (ndof, ndof):
                raise BulkError(f'has shape {Kgg.shape} but should be ({ndof}, {ndof})', path,
                                kname)
            stiff[sid] = _clean_rigid(phi.T @ Kgg @ phi, lam)
    params = []
    for terms in table.parameters:
        row, kinds, parts = np.zeros(phi.shape[1]), set(), []
        for kind, gid, scale in terms:
            comp = _COMPONENT.get(kind[-2:])
            if comp is None or kind[:-2] not in ('FORCE', 'GRIDX'):
                raise BulkError(f'nonlinear parameter {kind} is not supported (FORCEc, GRIDXc '
                                'with c = T1..R3)', deck_path, f'NLFLTR {table.setid}')
            if gid not in src.grids.ids:
                raise BulkError(f'nonlinear parameter {kind} names grid {gid}, which the '
                                'modes do not have', deck_path, f'NLFLTR {table.setid}')
            dof = _dof(src.grids, gid, comp)
            if kind.startswith('FORCE'):
                if KPhi is None:
                    raise BulkError(f'nonlinear parameter {kind} needs the force-recovery '
                                    f'stiffness {krec_name!r} (ASSIGN MATRIX)', deck_path,
                                    f'NLFLTR {table.setid}')
                row = row + KPhi[dof] * scale
                kinds.add('force')
            else:
                row = row + phi[dof] * scale
                kinds.add('angle' if comp > 3 else 'length')
            sign = '' if not parts else ('_plus_' if scale >= 0 else '_minus_')
            parts.append(f'{sign}{kind.lower()}_{gid}')
        if len(kinds) != 1:
            raise BulkError('a nonlinear parameter sums terms of one kind (forces, '
                            'translations or rotations)', deck_path, f'NLFLTR {table.setid}')
        params.append((''.join(parts), row, kinds.pop()))
    switches, cell_system, nominal, params = _switches(table, deck_path, params)
    names, labels = _region_names(table, cell_system, params)
    return _Structure(nlsysm, stiff, table, KPhi, params, switches, cell_system, nominal,
                      names, labels)


def _segments(values):
    """Index ranges of a breakpoint list between its switches (repeated values)."""
    cuts = [i + 1 for i in range(len(values) - 1) if values[i + 1] == values[i]]
    bounds = [0] + cuts + [len(values)]
    return [range(a, b) for a, b in zip(bounds[:-1], bounds[1:])], \
        [float(values[i]) for i in cuts]


def _switches(table, deck_path, params):
    """The NLFLTR table's switches along each parameter (a repeated value in the LINEAR
    table is a switch between sub-systems) and the sub-system of each cell between them.

    Any number of switches along each of the one or two parameters; a parameter whose
    breakpoints never switch (the dummy column of a one-parameter table) is dropped. Between
    two switches the table must name one NLSYSM (the switched, piecewise-linear system of
    the seed's method); a LINEAR blend of two sub-systems is refused.
    """
    axes = [table.row_breakpoints, table.column_breakpoints][:max(len(params), 1)]
    if len(params) == 1 and table.systems.shape[1] != 1 and not np.all(
            table.systems == table.systems[:, :1]):
        raise BulkError('a table of one parameter has one column of NLSYSM ids', deck_path,
                        f'NLFLTR {table.setid}')
    for i, b in enumerate(axes):
        if np.any(np.diff(b) < 0):
            raise BulkError(f'the breakpoints of parameter {i + 1} must not decrease, got '
                            f'{list(b)}', deck_path, f'NLFLTR {table.setid}')
    segs, sw = zip(*(_segments(list(b)) for b in axes))
    keep = [i for i in range(len(axes)) if sw[i]]
    if not keep:
        raise BulkError('the NLFLTR table never switches (no repeated breakpoint): a LINEAR '
                        'blend of sub-systems is not supported', deck_path,
                        f'NLFLTR {table.setid}')
    cell_system = {}
    shape = [len(segs[i]) for i in keep]
    for cell in np.ndindex(*shape):
        rows = segs[0][cell[keep.index(0)]] if 0 in keep else range(table.systems.shape[0])
        cols = (segs[1][cell[keep.index(1)]] if 1 in keep else range(table.systems.shape[1])) \
            if len(axes) > 1 else range(table.systems.shape[1])
        block = table.systems[np.ix_(list(rows), list(cols))]
        if np.any(block != block.flat[0]):
            raise BulkError(f'between two switches the table names NLSYSM '
                            f'{sorted(set(block.ravel().tolist()))}: a LINEAR blend of '
                            'sub-systems is not supported (repeat a breakpoint to switch)',
                            deck_path, f'NLFLTR {table.setid}')
        cell_system[tuple(int(c) for c in cell)] = int(block.flat[0])
    # the nominal cell: where every parameter is zero (the structure's own modes)
    nominal = tuple(int(np.searchsorted(sw[i], 0.0, side='right')) for i in keep)
    return tuple(tuple(sw[i]) for i in keep), cell_system, nominal, [params[i] for i in keep]


#: The strut-braced wing's names (Chen & Sulaeman 2003, sec. VI): its parameters FORCET1 at
#: grids 1 (the wing) and 8001 (the strut) and the cells of their one switch each.
_SBW_PARAMETERS = ('forcet1_1', 'forcet1_8001')
_REGION_NAMES = {(0, 0): 'nominal', (0, 1): 'strut_buckled', (1, 0): 'wing_buckled',
                 (1, 1): 'wing_and_strut_buckled'}
_PARAMETER_LABELS = ('wing_axial_force', 'strut_axial_force')


def _region_names(table, cell_system, params):
    """Region and parameter names: from the NLSYSM ids (``nlsysm<id>``; a sub-system of
    several cells gets the cell's indices, ``nlsysm<id>_<i>_<j>``) and the parameters' cards
    (``forcet1_1``, ``gridxr2_2_minus_gridxr2_1``); the strut-braced wing keeps the seed's
    names (:data:`_REGION_NAMES`).
    """
    pnames = tuple(n for n, _row, _kind in params)
    if pnames == _SBW_PARAMETERS and set(cell_system) == set(_REGION_NAMES):
        return dict(_REGION_NAMES), list(_PARAMETER_LABELS)
    count = {}
    for sid in cell_system.values():
        count[sid] = count.get(sid, 0) + 1
    names = {cell: f'nlsysm{sid}' if count[sid] == 1 else
             f'nlsysm{sid}_' + '_'.join(str(c) for c in cell)
             for cell, sid in cell_system.items()}
    return names, list(pnames)


def _mkaeroz(deck):
    """The MKAEROZ the (first) FIXMDEN names (else the first) and its Mach number, which
    must be subsonic (the doublet-lattice method).
    """
    fix = deck.first('FIXMDEN', required=False)
    idmk = fix.integer(2) if fix is not None else None
    mk = next((c for c in deck.all('MKAEROZ') if c.integer(1) == idmk), None) \
        or deck.first('MKAEROZ')
    mach = mk.real(2, required=True)
    if not 0.0 <= mach < 1.0:
        raise BulkError(f'Mach {mach:g} is not subsonic: the doublet-lattice method is for '
                        '0 <= M < 1 (supersonic ZONA7 is not available)', mk.source,
                        mk.where(2))
    kz = np.array(mk.reals(9))
    if kz.size == 0 or np.any(kz < 0) or np.any(np.diff(kz) <= 0):
        raise BulkError(f'the reduced frequencies must be >= 0 and increasing, got '
                        f'{kz.tolist()} (negative k are not supported)', mk.source,
                        mk.where(9))
    return mk, mach


def _aerodynamics(src, deck_path, bending_only, say, timings, gap_fill=True,
                  rfa=(None, None, False, None), gust_stations=0):
    """Stage 3: the doublet-lattice AIC of the CAERO7 boxes at the MKAEROZ Mach number and
    reduced frequencies (plus k = 0, plus the points :func:`~aeroservo_sim.aero.verification.
    fill_gaps` adds in the list's gaps unless ``gap_fill`` is False), the splines, Q_hh(ik),
    the gust column Q_hG(ik) and their Roger fit (lag roots of ``AEROLAG``); the same forces
    on a dense grid of ``VERIFY_COUNT`` reduced frequencies over the deck's range, and
    both fits verified against them (:func:`~aeroservo_sim.aero.verification.verify_fit`).
    One AIC computation covers both grids (the geometry once, :func:`~aeroservo_sim.aero.dlm.
    aic`). Adds ``dlm_s``, ``spline_s``, ``gaf_s``, ``rfa_s`` and ``verify_s`` to
    ``timings``.

    References
    ----------
    E. Albano and W. P. Rodden, "A doublet-lattice method for calculating lift distributions
    on oscillating surfaces in subsonic flows", AIAA Journal 7(2), 1969.
    K. L. Roger, "Airplane math modeling methods for active control design", AGARD CP-228,
    1977.
    """
    from ..aero.dlm import aic, boxes_from_macroelements
    from ..aero.gaf import generalized_forces, gust_column
    from ..aero.fits import fit_forces
    from ..aero.verification import fill_gaps, verification_grid, verify_fit
    deck, phi, lam = src.deck, src.phi, src.f06.eigenvalues
    nm = phi.shape[1]
    say('dlm')
    t2 = time.perf_counter()
    mk, mach = _mkaeroz(deck)
    kz = np.array(mk.reals(9))
    aeroz = deck.first('AEROZ')
    refc = aeroz.real(6, required=True)
    b = refc / 2.0                                        # ZAERO: k = omega (REFC/2) / V
    if aeroz.text(2, 'YES') != 'YES':
        raise BulkError('only XZSYM = YES (symmetric half model) is supported', deck_path,
                        'AEROZ field 3')
    k_deck = np.concatenate([[0.0], kz]) if kz[0] > 0 else kz
    k, k_added = fill_gaps(k_deck) if gap_fill else (k_deck, np.zeros(0))
    k_verify = verification_grid(k_deck, VERIFY_COUNT)
    # one AIC for the fitting and the verification frequencies (shared ones computed once)
    k_all, where = np.unique(np.concatenate([k, k_verify]), return_inverse=True)
    boxes = boxes_from_macroelements(deck.macroelements)
    Qjj = aic(boxes, mach, k_all, b, symmetric=True)
    timings['dlm_s'] = time.perf_counter() - t2
    say('spline')
    t3 = time.perf_counter()
    H_load, H_col, D_col = _spline_operators(src, deck_path, boxes, bending_only)
    timings['spline_s'] = time.perf_counter() - t3
    t4 = time.perf_counter()
    # rigid translations (the SUPORT plunge): zero eigenvalue, no rotation at any grid
    translations = [i for i in range(nm) if lam[i] == 0.0 and np.max(np.abs(
        phi.reshape(-1, 6, nm)[:, 3:, i])) < 1e-9 * np.max(np.abs(phi[:, i]))]
    w_fem, w_gust = (deck.pressure_weights(boxes, kind) if deck.cpfact else None
                     for kind in ('FEM', 'GUST'))
    Qhh_all = generalized_forces(Qjj, k_all, b, boxes, H_load, H_col, D_col, phi,
                                 weights=w_fem, translations=translations)
    stations = None
    if gust_stations == 'auto':
        gust_stations = auto_gust_stations(boxes, b, float(np.max(k_deck)))
    if gust_stations:
        from ..aero.gaf import gust_station_positions, station_columns
        xs, nearest = gust_station_positions(boxes, gust_stations)
        Qhg_all = station_columns(Qjj, k_all, b, boxes, H_load, phi, xs, nearest, w_gust)
        stations = xs - xs[0]                       # deck units, aft of the first station
    else:
        Qhg_all = gust_column(Qjj, k_all, b, boxes, H_load, phi, x0=0.0, weights=w_gust)
    fitted, verify = where[:k.size], where[k.size:]
    Qhh, Qhg = Qhh_all[fitted], Qhg_all[fitted]
    timings['gaf_s'] = time.perf_counter() - t4
    t5 = time.perf_counter()
    request = rfa_request(deck, deck_path, kz, k, *rfa)
    if stations is not None:
        # a station's column has no delay to hide: exact where Q_hh is (its steady force), A1
        # free (the noncirculatory force of a downwash that starts at once, where one column
        # spread over the planform has none), A2 zero (a downwash has no p^2 force: a term
        # there would make the acceleration jump with w_g'' where a 1-cosine gust begins)
        from ..aero.rfa import Constraints
        da0 = request.constraints.da[0] if request.constraints is not None else None
        request.gust_constraints = Constraints(da0, 0, -1)
    roots = request.roots
    try:
        fit, fit_g = fit_forces(k, Qhh, Qhg, roots, request.method, request.constraints,
                                request.iterations, request.gust_constraints,
                                request.gust_roots)
    except ValueError as exc:             # too few reduced frequencies for the fit, say
        raise BulkError(f'the rational fit: {exc}', mk.source, mk.where(9)) from None
    timings['rfa_s'] = time.perf_counter() - t5
    t6 = time.perf_counter()
    Qhh_verify, Qhg_verify = Qhh_all[verify], Qhg_all[verify]
    verification = {'Qhh': verify_fit(fit, k_verify, Qhh_verify, name='Q_hh'),
                    'Qhg': verify_fit(fit_g, k_verify, Qhg_verify, name='Q_hG (gust)')}
    at_fitted = {'Qhh': verify_fit(fit, k, Qhh, name='Q_hh'),
                 'Qhg': verify_fit(fit_g, k, Qhg, name='Q_hG (gust)')}
    timings['verify_s'] = time.perf_counter() - t6
    return _Aerodynamics(mach, k, b, boxes, Qhh, Qhg, roots, fit, fit_g, k_deck, k_added,
                         k_verify, Qhh_verify, Qhg_verify, verification, at_fitted, request,
                         stations, float(xs[0]) if stations is not None else 0.0)


#: Reduced frequencies of the dense verification grid (geometric over the deck's range).
VERIFY_COUNT = 40


def _fit_report(aero):
    """The verification of the fits (the model file's ``aerodynamics.fit_report`` and the
    import report's ``fit_verification``): the gap fill, per fit its dense-grid figures and
    its worst per-k error at the fitting frequencies, and the warnings.
    """
    from ..aero.verification import GAP_MAX_RATIO, GAP_TRIGGER
    out = {'gap_fill': {'rule': f'consecutive positive k with ratio > {GAP_TRIGGER} get '
                                f'geometric points, no ratio above {GAP_MAX_RATIO}',
                        'deck_k': [float(x) for x in aero.k_deck],
                        'added_k': [float(x) for x in aero.k_added]}}
    for key, rep in aero.verification.items():
        d = rep.as_dict(per_k=False)
        d['worst_norm_error_at_fitted_k'] = aero.at_fitted[key].worst
        out[key] = d
    out['warnings'] = [r.warning() for r in aero.verification.values() if not r.ok]
    return out


def _spline_operators(src, deck_path, boxes, bending_only):
    """The load and normalwash operators of the boxes (:func:`~aeroservo_sim.aero.splines.
    normal_operators`) through the deck's splines: each box belongs to exactly one spline
    (SPLINE1 surface, SPLINE2 beam, twist-free for the ``bending_only`` macroelements, or
    SPLINE3 rigid), over all boxes of its macroelements (PANLST3) or the box ids it lists
    (PANLST1, PANLST2).
    """
    from ..aero.splines import normal_operators
    return normal_operators(boxes, _spline_function(src, deck_path, boxes, bending_only))


def _spline_function(src, deck_path, boxes, bending_only):
    """``spline_ops(points) -> (n_boxes, 3, n_dof)``: the translations at one point per box
    (``points`` (n_boxes, 3)) through the box's spline (see :func:`_spline_operators`).
    """
    from ..aero.splines import beam_spline, rigid_spline, surface_spline
    deck, grids = src.deck, src.grids
    owner = np.full(boxes.n, -1)
    for s_i, s in enumerate(deck.splines):
        mask = deck.panel_mask(boxes, s.labels, s.boxes)
        if np.any(owner[mask] >= 0):
            raise BulkError(f'boxes of {s.labels} are splined twice', deck_path,
                            s.source or f'SPLINE {s.eid}')
        owner[mask] = s_i
    if np.any(owner < 0):
        missing = sorted(set(boxes.label[owner < 0]))
        raise BulkError(f'{int(np.sum(owner < 0))} boxes of macroelements {missing} have no '
                        'spline', deck_path, 'SPLINE1/2/3')
    for s in deck.splines:
        if s.kind == 'surface' and s.dz != 0.0:
            raise BulkError(f'SPLINE1 DZ = {s.dz:g} is not supported (DZ = 0: the spline '
                            'interpolates the grids)', deck_path, s.source)

    frames = {s_i: (_box_plane(boxes, owner == s_i) if s.cp == 0 else deck.systems[s.cp])
              for s_i, s in enumerate(deck.splines) if s.kind == 'surface'}

    def spline_ops(points):
        G = np.zeros((boxes.n, 3, grids.n_dof))
        for s_i, s in enumerate(deck.splines):
            mask = owner == s_i
            if not np.any(mask):
                continue
            try:
                if s.kind == 'beam':
                    twist = not any(lab in bending_only for lab in s.labels)
                    G[mask] = beam_spline(grids, s.grids, deck.systems[s.cp], points[mask],
                                          twist=twist)
                elif s.kind == 'surface':
                    G[mask] = surface_spline(grids, s.grids, frames[s_i], points[mask])
                else:
                    G[mask] = rigid_spline(grids, s.grids, points[mask])
            except (KeyError, ValueError) as exc:
                raise BulkError(str(exc).strip("'"), deck_path, s.source) from None
        return G

    return spline_ops


def _box_plane(boxes, mask):
    """The plane of the boxes ``mask`` (a SPLINE1 without CP: Nastran's rule, the plane of
    the aerodynamic panels): z their mean normal, x the basic x axis in the plane.
    """
    from .zaero import CoordinateSystem
    z = boxes.normal[mask].mean(axis=0)
    z /= np.linalg.norm(z)
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    return CoordinateSystem(0, boxes.load[mask][0], np.array([x, np.cross(z, x), z]))


def _sections(src, st, x_ref=0.0):
    """Stage 4: the flight condition of ``FIXMDEN`` (its own units), the trim cases, the gust
    (its delay counted at the gust's reference point ``x_ref``, deck units), the outputs and
    the divergence limits, each with the arrays it adds (in SI).
    """
    deck, units, grids, phi = src.deck, src.units, src.grids, src.phi
    fix = deck.first('FIXMDEN')
    rho = fix.real(3, required=True)
    fu = Units((fix.text(4) or units.mass).replace('/', '') or units.mass,
               fix.text(5) or units.length)
    speeds = fix.reals(9)
    mgh = next((m for n_, (p_, m) in src.matrices.items()
                if m.shape == (grids.n_dof, phi.shape[1])), None)
    trim, gravity_note = _trim_section(deck, grids, phi, mgh, units, src.gm)
    gust = _gust_section(deck, units, speeds, x_ref)
    outputs = _outputs(deck, grids, phi, st.KPhi, units, st.table)
    limits = _limits(grids, phi, src.f06.eigenvalues, units, deck)
    return {'density': float(fu.density_si(rho)),
            'speeds': [float(v) for v in fu.velocity_si(speeds)],
            'speed': float(fu.velocity_si(speeds[0])),
            'trim': trim, 'trim_arrays': trim.pop('_arrays'), 'gravity': gravity_note,
            'gusts': gust, 'outputs': outputs['list'], 'output_arrays': outputs.pop('_arrays'),
            'limits': limits}


_NPZ = 'arrays.npz'


def _ref(array):
    """A model file's reference to one array of the ``.npz`` written beside it."""
    return {'npz': _NPZ, 'array': array}


def _stiffness_name(sid):
    return 'K_modes' if sid is None else f'K_nlsysm{sid}'


_PARAMETER_UNITS = {'force': 'N', 'length': 'm', 'angle': 'rad'}


def _parameter_si(units, kind, x):
    """A parameter's row or breakpoints in SI: forces, translations (lengths) or angles."""
    return {'force': units.force_si, 'length': units.length_si,
            'angle': lambda v: np.asarray(v, float)}[kind](x)


def _arrays(src, st, aero, sections, deck_path):
    """Stage 5: every array of the ``.npz`` in SI (:class:`Units`), the GAFs first."""
    units = src.units
    k, boxes = aero.k, aero.boxes
    arrays = {'k': k, 'Qhh': units.gaf_si(aero.Qhh), 'Qhg': units.gaf_si(aero.Qhg),
              'k_verify': aero.k_verify, 'Qhh_verify': units.gaf_si(aero.Qhh_verify),
              'Qhg_verify': units.gaf_si(aero.Qhg_verify),
              'M': units.generalized_si(np.diag(src.gm)),
              'phi': src.phi, 'box_area': boxes.area, 'box_load': boxes.load,
              'box_normal': boxes.normal}
    for sid, K in st.stiff.items():
        arrays[_stiffness_name(sid)] = units.generalized_si(K)
    for name, row, kind in st.params:
        arrays[f'parameter_{name}'] = _parameter_si(units, kind, row)
    arrays.update(sections['trim_arrays'])
    # steady load per radian of rigid angle of attack (normalwash N_z on every box) per unit
    # dynamic pressure: the gust column at k = 0 (the gust angle w_g / U is an incidence)
    if k[0] != 0.0:
        raise BulkError('the tabulated forces need k = 0 for the steady column', deck_path,
                        'MKAEROZ')
    # (of a gust split into stations: their sum, every station's phase 1 at k = 0)
    arrays['aero_per_alpha'] = arrays['Qhg'][0].sum(axis=1).real.copy()
    arrays.update(sections['output_arrays'])
    return arrays


def _model(deck_path, src, st, aero, sections):
    """Stage 6: the model file's content (the format of :mod:`aeroservo_sim.model.schema`),
    its matrices as references into the ``.npz``.
    """
    units, fem_file, nm = src.units, src.fem_file, src.phi.shape[1]
    modes = src.f06.modes
    names = [f'mode{m}' for m in modes]
    freqs = src.f06.frequencies_hz
    speed = sections['speed']
    kind = 'ZAERO NLFLTR' if st.table is not None else 'ZAERO, linear: no NLFLTR'
    mass = ['unit modal mass' if g == 1.0 else f'generalized mass {g:.6g}' for g in src.gm]
    model = {
        'name': os.path.splitext(os.path.basename(deck_path))[0],
        'description': f'Imported from {os.path.basename(deck_path)} ({kind}) by '
                       f'aeroservo-sim import-zaero: {nm} modes of {fem_file}, doublet-lattice '
                       f'GAFs at M = {aero.mach}, {aero.request.describe()}'
                       + (f', the gust in {aero.stations.size} stations' if aero.stations
                          is not None else '') + '. SI units.',
        'coordinates': [{'name': n, 'unit': '-', 'description':
                         f'mode {modes[i]} of {fem_file} ({freqs[i]:.3f} Hz), {mass[i]} '
                         f'in {units.mass}-{units.length}'} for i, n in enumerate(names)],
        'structure': {'M': _ref('M'),
                      'K': _ref(_stiffness_name(st.cell_system[st.nominal_cell]))},
        'aerodynamics': {'type': 'tabulated', 'file': _NPZ,
                         'reference_length': float(units.length_si(aero.b)), 'gust': True,
                         'rfa': _rfa_section(aero.request),
                         'verification': _NPZ, 'fit_report': _fit_report(aero)},
        'flight': {'density': sections['density'],
                   # the deck's flight speed: the airspeed of a run unless one is given
                   'speed': speed,
                   'speeds': sections['speeds'],
                   # default flutter scan: a quarter to 1.75 times the flight speed
                   'flutter_scan': [round(speed * 0.25, 1), round(speed * 1.75, 1), 301]},
        'nonlinear_parameters': [],
        'regions': [],
        'nominal_region': st.names[st.nominal_cell],
        'outputs': sections['outputs'],
        'limits': sections['limits'],
        'trim': sections['trim'],
        'gusts': sections['gusts'],
    }
    if not model['outputs']:
        del model['outputs']          # no MLDPRNT: the schema's default, every coordinate
    if aero.stations is not None:
        model['aerodynamics']['gust_stations'] = [float(units.length_si(x))
                                                  for x in aero.stations]
    for (name, row, kind), bps, label in zip(st.params, _breakpoints(st, units), st.labels):
        model['nonlinear_parameters'].append({
            'name': label, 'unit': _PARAMETER_UNITS[kind], 'coefficients':
            _ref(f'parameter_{name}'), 'breakpoints': [float(bp) for bp in bps]})
    for cell, sid in st.cell_system.items():
        model['regions'].append({'name': st.names[cell], 'cell': list(cell),
                                 'K': _ref(_stiffness_name(sid))})
    return model


def _breakpoints(st, units):
    """The switching breakpoints of each nonlinear parameter, in SI."""
    return [_parameter_si(units, kind, np.asarray(sw, float))
            for (_n, _row, kind), sw in zip(st.params, st.switches)]


def _report(deck_path, src, st, aero, sections, bending_only):
    """Stage 7: the import report (written into the model file's header)."""
    units = src.units
    return {
        'deck': os.path.basename(deck_path), 'units': f'{units.mass}/{units.length}',
        'n_modes': src.phi.shape[1], 'n_boxes': int(aero.boxes.n), 'mach': aero.mach,
        'k': aero.k.tolist(),
        'reference_length_m': float(units.length_si(aero.b)),
        'lag_roots': [float(r) for r in aero.roots],
        'rfa': aero.request.describe(),
        'lag_states': int(aero.fit.n_lag_states + aero.fit_g.n_lag_states
                          if aero.request.method == 'roger' else aero.roots.size),
        'gust': (f'{aero.stations.size} stations, {units.length_si(aero.stations[-1]):.3g} m '
                 'from the first to the last, each fed its delay' if aero.stations is not None
                 else 'one fitted column (its phase lag inside the fit)'),
        'rfa_max_element_error': float(aero.fit.element_error.max()),
        'rfa_gust_max_element_error': float(aero.fit_g.element_error.max()),
        'fit_verification': _fit_report(aero),
        'regions': {st.names[c]: (f'NLSYSM {sid} ({st.nlsysm[sid]})' if sid is not None
                                  else "the modes' own stiffness (no NLFLTR)")
                    for c, sid in st.cell_system.items()},
        **_breakpoint_report(st, units),
        'gravity': sections['gravity'],
        'frequencies_hz': src.f06.frequencies_hz.tolist(),
        'bending_only_splines': sorted(bending_only),
    }


def _breakpoint_report(st, units):
    """The report's breakpoints: ``breakpoints_N`` (one per force parameter, the seed's form)
    or ``breakpoints`` ({parameter: [values] with its unit}).
    """
    bps = _breakpoints(st, units)
    if st.params and all(k == 'force' for _n, _r, k in st.params) and all(
            b.size == 1 for b in bps):
        return {'breakpoints_N': [float(b[0]) for b in bps]}
    return {'breakpoints': {lab: [float(x) for x in b] + [_PARAMETER_UNITS[k]]
                            for lab, b, (_n, _r, k) in zip(st.labels, bps, st.params)}}


def _trim_section(deck, grids, phi, mgh, units, gm=None):
    """Trim cases (MLDTRIM + DMI), the steady aero column is added by the caller's model
    (``aero_per_alpha`` = Re Q_hG(0)); the gravity column from M_gg Phi.
    """
    g_dmi = deck.dmi
    arrays, cases = {}, []
    note = 'no M_gg Phi matrix: no gravity column'
    if mgh is not None:
        # rigid plunge: the f06 mode whose shape is a pure translation; M_gg Phi's column
        # of the same mode gives M_gg R for the unit translation R, so the inertial load of
        # one g is -g Phi^T M_gg R_z for every mode. Columns of buckled.mgh do not all match
        # the f06 modes (signs, mixed pairs): only the rigid one is used, after checking it.
        gm = np.ones(phi.shape[1]) if gm is None else np.asarray(gm, float)
        C = (phi.T @ mgh) / gm[None, :]                   # the identity for the f06 modes
        rigid = [i for i in range(phi.shape[1]) if abs(C[i, i] - 1) < 1e-6
                 and np.allclose(C[:, i], np.eye(phi.shape[1])[i], atol=1e-6)]
        rz = np.zeros(grids.n_dof)
        for j, gid in enumerate(grids.ids):
            rz[6 * j:6 * j + 3] = grids.axes[j] @ np.array([0.0, 0.0, 1.0])
        plunge = [i for i in rigid if np.allclose(phi[:, i], (phi[:, i] @ rz) / (rz @ rz) * rz,
                                                 atol=1e-9)]
        if plunge:
            i = plunge[0]
            scale = (phi[:, i] @ rz) / (rz @ rz)          # phi_i = scale * R_z
            Mrz = mgh[:, i] / scale                       # M_gg R_z
            mldtrim = deck.first('MLDTRIM', required=False)
            g0 = mldtrim.real(2, 32.2) if mldtrim is not None else 32.2
            col = -g0 * (phi.T @ Mrz)                     # per g of load factor
            arrays['gravity_per_g'] = units.generalized_si(col)
            note = (f'from column {i + 1} of M_gg Phi (the rigid plunge, matching f06 mode '
                    f'{i + 1} to {abs(C[i, i] - 1):.1e}); g = {g0} {units.length}/s^2; '
                    f'half-aircraft mass {Mrz @ rz:.1f} {units.mass}')
    for c in deck.all('MLDTRIM'):
        name = c.text(5)
        n = c.real(3, required=True)
        alpha = None
        for j in range(9, len(c.fields), 2):
            if c.text(j) == 'ALPHA':
                alpha = np.radians(c.real(j + 1, required=True))
        case = {'name': f'{n:g}g', 'load_factor': float(n),
                'description': f'MLDTRIM {c.integer(1)}: DMI {name}, ALPHA in degrees '
                               f'converted to rad'}
        if alpha is not None:
            case['alpha'] = float(alpha)
        if name in g_dmi:
            arrays[f'trim_{name}'] = g_dmi[name].ravel()
            case['modal'] = {'npz': 'arrays.npz', 'array': f'trim_{name}'}
        cases.append(case)
    out = {'aero_per_alpha': {'npz': 'arrays.npz', 'array': 'aero_per_alpha'}, 'cases': cases}
    if 'gravity_per_g' in arrays:
        out['gravity_per_g'] = {'npz': 'arrays.npz', 'array': 'gravity_per_g'}
    out['_arrays'] = arrays
    return out, note


def _limits(grids, phi, eigenvalues, units, deck):
    """Divergence bounds of the elastic coordinates: the value at which the mode alone moves
    some grid by a quarter of the reference span (REFB / 4) normal to the wing plane; none for
    rigid-body modes (a free plunge drifts after a gust without diverging).
    """
    out = {}
    for i in range(phi.shape[1]):
        if eigenvalues[i] == 0.0:
            continue
        refb = deck.first('AEROZ').real(7, required=True)   # (a rigid-body model needs none)
        t3 = max(abs((grids.basic_operator(g) @ phi[:, i])[2]) for g in grids.ids)
        out[f'mode{i + 1}'] = float(0.25 * refb / t3)
    return out


def _gust_section(deck, units, speeds, x_ref=0.0):
    out = []
    for c in deck.all('DGUST'):
        kind = c.text(2)
        if kind != 'OMCOS':
            continue
        lg = c.real(3, required=True)
        wg_v = c.real(4, required=True)
        x0 = c.real(5, 0.0)
        v = speeds[0] if speeds else 1.0
        refc = deck.first('AEROZ').real(6, required=True)
        out.append({
            'name': f'dgust{c.integer(1)}',
            'amplitude': float(units.velocity_si(wg_v * v)),
            'length': float(units.length_si(25.0 * refc)),
            'delay': float((x_ref - x0) / v),       # X0: where the gust front starts
            'description': f'DGUST {c.integer(1)} OMCOS: LG = {lg}, WG/V = {wg_v}, X0 = {x0} '
                           f'{units.length} at V = {v} {units.length}/s; length taken as 25 '
                           f'REFC (the seed\'s 25-chord gust); see NOTES on LG'})
    return out


def _outputs(deck, grids, phi, KPhi, units, table):
    """MLDPRNT outputs: FORCEc (K Phi rows), GRIDXc displacement, GRIDGc acceleration, in the
    grid's displacement system as ZAERO prints them.
    """
    arrays, outs = {}, []
    seen = {}
    for c in deck.all('MLDPRNT'):
        for j in range(9, len(c.fields), 2):
            kind, gid = c.text(j), c.integer(j + 1)
            if kind is None or gid is None or (kind, gid) in seen:
                continue
            seen[(kind, gid)] = True
            comp = _COMPONENT.get(kind[-2:])
            if comp is None:
                raise BulkError(f'output {kind} is not supported', c.source, c.where(j))
            dof = _dof(grids, gid, comp)
            name = f'{kind.lower()}_{gid}'
            if kind.startswith('FORCE'):
                if KPhi is None:
                    raise BulkError(f'output {kind} needs the force-recovery stiffness (ALTER '
                                    '... NOMKGG: ASSIGN MATRIX)', c.source, c.where(j))
                arrays[f'out_{name}'] = units.force_si(KPhi[dof])
                outs.append({'name': name, 'unit': 'N', 'kind': 'displacement',
                             'label': output_label(deck, grids, kind, gid),
                             'coefficients': {'npz': 'arrays.npz', 'array': f'out_{name}'}})
            elif kind.startswith('GRIDX') or kind.startswith('GRIDG'):
                rot = comp > 3
                row = phi[dof] if rot else units.length_si(phi[dof])
                arrays[f'out_{name}'] = row
                acc = kind.startswith('GRIDG')
                outs.append({'name': name, 'unit': ('rad' if rot else 'm') + (
                    '/s^2' if acc else ''), 'kind': 'acceleration' if acc else 'displacement',
                    'label': output_label(deck, grids, kind, gid),
                    'coefficients': {'npz': 'arrays.npz', 'array': f'out_{name}'}})
            else:
                raise BulkError(f'output {kind} is not supported', c.source, c.where(j))
    # strut elongation (the seed's Figs 13-14): the change of length between the two GRIDXT1
    # grids (both in the strut's CD system, x along the strut): T1(last) - T1(first); the
    # rigid plunge cancels, unlike in the absolute GRIDXT1 values.
    gridx = [g for k, g in seen if k == 'GRIDXT1']
    if len(gridx) == 2:
        first, last = gridx
        row = phi[_dof(grids, last, 1)] - phi[_dof(grids, first, 1)]
        arrays['out_strut_elongation'] = units.length_si(row)
        outs.append({'name': 'strut_elongation', 'unit': 'm', 'kind': 'displacement',
                     'label': f'strut elongation (grid {last} - grid {first})',
                     'coefficients': {'npz': 'arrays.npz', 'array': 'out_strut_elongation'}})
    return {'list': outs, '_arrays': arrays}


#: The strut-braced wing's outputs as the seed names them (Chen & Sulaeman 2003, Figs 12-14);
#: every other deck's from :func:`output_label`'s rule.
_SBW_OUTPUT_LABELS = {
    ('FORCET1', 1): 'wing axial force (grid 1)',
    ('FORCET1', 8001): 'strut axial force (grid 8001)',
    ('GRIDGT3', 63): 'wing tip vertical acceleration (grid 63)',
    ('GRIDGT3', 43): 'wing-strut junction vertical acceleration (grid 43)',
    ('GRIDXT1', 8035): 'strut axial displacement (grid 8035)',
    ('GRIDXT1', 8041): 'strut axial displacement (grid 8041)',
}
_QUANTITY = {'FORCE': ('force', 'moment'), 'GRIDX': ('displacement', 'rotation'),
             'GRIDG': ('acceleration', 'angular acceleration')}


def _direction(axis):
    """A word for a unit vector in basic: vertical, fore-aft, spanwise, or None."""
    for i, word in ((2, 'vertical'), (0, 'fore-aft'), (1, 'spanwise')):
        if abs(axis[i]) > 0.999:
            return word
    return None


def output_label(deck, grids, kind, gid):
    """What a person reads for an MLDPRNT output (the model file's ``label``).

    The strut-braced wing's outputs have the seed's names (:data:`_SBW_OUTPUT_LABELS`); any
    other: the component (the CAERO7 label of the first spline holding the grid, ``tip`` or
    ``root`` where the grid is the spline's outermost or innermost in y), the direction
    (``vertical``, ``fore-aft``, ``spanwise`` where the grid's displacement axis is one of
    basic's, else ``T1 (displacement system)``), the quantity and the grid: ``WING tip vertical
    acceleration (grid 63)``.
    """
    if len(deck.macroelements) == 4 and (kind, gid) in _SBW_OUTPUT_LABELS and {
            m.label for m in deck.macroelements} == {'WINGIB', 'WINGOB', 'STRUT', 'OFFSET'}:
        return _SBW_OUTPUT_LABELS[(kind, gid)]
    comp = _COMPONENT.get(kind[-2:], 1)
    quantity = _QUANTITY.get(kind[:-2], (kind.lower(), kind.lower()))[comp > 3]
    i = grids.index(gid)
    axis = grids.axes[i][(comp - 1) % 3]
    word = _direction(axis)
    if word is None:                      # an axis of the grid's own displacement system
        word = f'{kind[-2:]} (displacement system)'
    if comp > 3:
        word = {'vertical': 'about z', 'fore-aft': 'about x', 'spanwise': 'about y'}.get(
            word, word)
        text = f'{quantity} {word}'
    else:
        text = f'{word} {quantity}'
    where = ''
    for sp in deck.splines:
        if gid in sp.grids:
            ys = [grids.positions[grids.index(g)][1] for g in sp.grids if g in grids.ids]
            y = grids.positions[i][1]
            end = ' tip' if y >= max(ys) and len(ys) > 1 else (
                ' root' if y <= min(ys) and len(ys) > 1 else '')
            where = f'{"/".join(sp.labels)}{end} '
            break
    return f'{where}{text} (grid {gid})'


def write_model(result, folder, name='model.yaml'):
    """Write ``result`` as ``folder/name`` and ``folder/arrays.npz`` (atomically each)."""
    return write_model_files(folder, name, result.arrays, _yaml_text(result))


def write_model_files(folder, name, arrays, text):
    """Write a model file's ``text`` as ``folder/name`` and its ``arrays`` as
    ``folder/arrays.npz``, each atomically (a failure leaves no partial file; every importer
    writes its model this way). Returns the model file's path.
    """
    import tempfile
    os.makedirs(folder, exist_ok=True)
    for fname, writer in (('arrays.npz', lambda f: np.savez_compressed(f, **arrays)),
                          (name, lambda f: f.write(text.encode()))):
        fd, tmp = tempfile.mkstemp(dir=folder, suffix='.tmp')
        try:
            with os.fdopen(fd, 'wb') as f:
                writer(f)
            os.chmod(tmp, 0o644)
            os.replace(tmp, os.path.join(folder, fname))
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return os.path.join(folder, name)


def _yaml_text(result):
    import yaml
    head = ('# Generated by aeroservo-sim import-zaero: do not edit by hand; re-run the importer.\n'
            f'# Import report: {json.dumps(result.report)}\n')
    return head + yaml.safe_dump(result.model, sort_keys=False, width=100)
