"""The run-time database of the preface phase (Chen & Sulaeman, sec. III and Fig. 1).

For each airspeed, every sub-linear system's continuous and discrete matrices, output
matrices and the nonlinear-parameter map are computed once and stored in one ``.npz`` file
(plain arrays, no pickle) with metadata: the model's content hash, dt, the airspeeds and the
format version, and the SHA-256 digest of each airspeed's arrays. Loading checks the
metadata (a JSON object with the fields it needs, each of the right type), every array's shape
from its header before reading it, then every airspeed's arrays against their digest (one
airspeed in memory at a time; again whenever an airspeed is read later), so a file whose
content was changed after it was written (an array forged with NaN) is refused; a database of
another dt or format version of the same model is rebuilt (or refused, with ``strict=True``);
a file that holds another model's database, or no database at all, is refused unless told to
overwrite it (:meth:`RuntimeDatabase.open`), so nothing already written is lost. Airspeeds
missing from the file are built on demand, so a running plant can change speed; at most
:data:`~aeroservo_sim.inputs.limits.CACHE_SPEEDS` airspeeds (and
:data:`~aeroservo_sim.inputs.limits.CACHE_BYTES`) are held in memory, the least recently used
dropped first (read again from the file, or rebuilt, when asked for again); the file keeps
every airspeed it holds.
"""
import json
import math
import os
import tempfile
import time
import zipfile
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from ..inputs import limits
from .discretize import zoh
from ..inputs.errors import DatabaseError
from ..inputs.safearrays import npz_array
from .statespace import aeroelastic_systems, force_column, input_names, state_names

__all__ = ['SubSystems', 'RuntimeDatabase', 'build_subsystems', 'with_static_load',
           'FORMAT_VERSION']

#: 2: the metadata carries the SHA-256 digest of each airspeed's arrays (``digests``),
#: checked when they are read; a version-1 file is rebuilt (or refused with ``strict``).
FORMAT_VERSION = 2
_ARRAYS = ('A', 'B', 'c', 'Ad', 'Bd', 'cd', 'C', 'D', 'y0', 'Cv')


@dataclass
class SubSystems:
    """All sub-linear systems of a model at one airspeed and time step.

    Arrays are stacked over regions (first axis): ``Ad (n_regions, n_states, n_states)``,
    ``Bd (n_regions, n_states, n_inputs)``, ``cd (n_regions, n_states)``, the continuous
    ``A``, ``B``, ``c`` (for event location inside a step), outputs ``C``, ``D``, ``y0``, and
    ``Cv (n_params, n_states)`` giving the nonlinear parameters.
    """

    speed: float
    dt: float
    scheme: str
    breakpoints: list
    grid_shape: tuple
    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    cd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    y0: np.ndarray
    Cv: np.ndarray
    states: list
    inputs: list
    outputs: list
    regions: list

    @property
    def n_states(self):
        return self.Ad.shape[1]

    @property
    def n_inputs(self):
        return self.Bd.shape[2]


def build_subsystems(model, speed, dt):
    """Discretize every region of ``model`` at ``speed`` [m/s] with step ``dt`` [s]."""
    parts = {k: [] for k in _ARRAYS if k != 'Cv'}
    for s in aeroelastic_systems(model, speed):          # (the regions' shared terms once)
        Ad, Bd, cd = zoh(s.A, s.B, s.c, dt)
        for key, val in (('A', s.A), ('B', s.B), ('c', s.c), ('Ad', Ad), ('Bd', Bd), ('cd', cd),
                         ('C', s.C), ('D', s.D), ('y0', s.y0)):
            parts[key].append(val)
    arrays = {k: np.stack(v) for k, v in parts.items()}          # (new, C-contiguous arrays)
    # the names and the parameter rows are the same in every region: the last system's
    return SubSystems(float(speed), float(dt), model.scheme,
                      [p.breakpoints.copy() for p in model.nonlinear_parameters],
                      model.grid_shape, Cv=s.Cv, states=s.states, inputs=s.inputs,
                      outputs=s.outputs, regions=model.region_names, **arrays)


def with_static_load(model, sub, force):
    """The sub-systems ``sub`` with a constant generalized load ``force`` (n,) added to every
    region's affine term (continuous ``c`` and discrete ``cd``, and the acceleration outputs'
    ``y0``): trim or gravity loads that act throughout a run (Chen & Sulaeman eq. 1, P_0).
    """
    c, cd, y0 = sub.c.copy(), sub.cd.copy(), sub.y0.copy()
    n = model.n
    acc = [i for i, o in enumerate(model.outputs) if o.kind == 'acceleration']
    for r in range(len(model.regions)):
        col = force_column(model, sub.speed, r, force)
        c[r] += col
        cd[r] += zoh(sub.A[r], col[:, None], np.zeros(col.size), sub.dt)[1][:, 0]
        for i in acc:               # an acceleration output sees the load too
            y0[r, i] += model.outputs[i].coefficients @ col[n:2 * n]
    return replace(sub, c=c, cd=cd, y0=y0)


class RuntimeDatabase:
    """Sub-systems of one model and dt at several airspeeds, stored in one file.

    Parameters
    ----------
    model : Model
    dt : float
        Time step [s].
    speeds : iterable of float, optional
        Airspeeds to build now (default: the model's ``flight.speeds``).
    max_speeds : int, optional
        Airspeeds held in memory (least recently used dropped first).
    max_bytes : int, optional
        Bytes of sub-systems held in memory (at least one airspeed is always held).
    """

    def __init__(self, model, dt, speeds=None, max_speeds=limits.CACHE_SPEEDS,
                 max_bytes=limits.CACHE_BYTES):
        if not dt > 0:
            raise ValueError(f'time step dt must be > 0 s, got {dt}')
        self.model = model
        self.dt = float(dt)
        self.max_speeds, self.max_bytes = int(max_speeds), int(max_bytes)
        self._sets = OrderedDict()         # airspeed key -> SubSystems, least recent first
        self._bytes = {}
        self._stored = {}                  # airspeed key -> index in self._file
        self._file = self._file_meta = None
        self.build_seconds = 0.0
        self.rebuilt = False
        self.mismatch = None               # load(): why the file was not used (_Found)
        for speed in (model.speeds if speeds is None else speeds):
            self.get(speed)

    @property
    def speeds(self):
        """Every airspeed the database has: held in memory or in its file."""
        return sorted(set(self._sets) | set(self._stored))

    @property
    def cached_speeds(self):
        """The airspeeds held in memory, least recently used first."""
        return list(self._sets)

    def metadata(self):
        return {'format_version': FORMAT_VERSION, 'model_hash': self.model.content_hash,
                'model_name': self.model.name, 'dt': self.dt, 'speeds': self.speeds,
                'regions': self.model.region_names, 'states': state_names(self.model),
                'inputs': input_names(self.model)}

    def get(self, speed):
        """The sub-systems at ``speed``: held, read from the file, or built now."""
        key = _key(speed)
        sub = self._sets.get(key)
        if sub is not None:
            self._sets.move_to_end(key)
            return sub
        sub = self._fetch(key)
        self._hold(key, sub)
        return sub

    def _hold(self, key, sub):
        """Keep ``sub`` in memory as the most recently used (dropping the least)."""
        self._sets[key] = sub
        self._sets.move_to_end(key)
        self._bytes[key] = sum(getattr(sub, k).nbytes for k in _ARRAYS)
        self._evict()

    def _fetch(self, key):
        """The sub-systems of ``key`` from the file if it holds them, else built."""
        sub = self._read_set(key) if key in self._stored else None
        return self._build(key) if sub is None else sub

    def _build(self, key):
        t0 = time.perf_counter()
        sub = build_subsystems(self.model, key, self.dt)
        self.build_seconds += time.perf_counter() - t0
        return sub

    def _evict(self):
        while len(self._sets) > max(1, self.max_speeds) or (
                len(self._sets) > 1 and sum(self._bytes.values()) > self.max_bytes):
            key, _ = self._sets.popitem(last=False)
            del self._bytes[key]

    def _read_set(self, key):
        """One airspeed's arrays from the file (None if the file no longer holds them)."""
        try:
            with np.load(self._file, allow_pickle=False) as z:
                if _meta_text(z, self._file) != self._file_meta:
                    raise DatabaseError('changed since it was opened', self._file)
                meta = json.loads(self._file_meta)
                arrays = _read_arrays(z, self._stored[key], self.model, self._file,
                                      digest=meta['digests'][self._stored[key]])
        except (DatabaseError, OSError, ValueError, zipfile.BadZipFile):
            self._stored.clear()            # the file was replaced: build instead
            return None
        return _subsystems(self.model, key, self.dt, arrays)

    def save(self, path):
        """Write the database atomically (a crash mid-write leaves any old file intact).

        Every airspeed is written, those held in memory and those only in the file the
        database was loaded from, one array at a time.
        """
        self._save(str(path), {})

    def _save(self, path, extra):
        """:meth:`save` with the sub-systems ``extra`` ({key: SubSystems}) written too."""
        speeds = sorted(set(self.speeds) | set(extra))
        meta = dict(self.metadata(), speeds=speeds)
        folder = os.path.dirname(os.path.abspath(path))
        tmp = None
        try:
            os.makedirs(folder, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=folder, suffix='.npz.tmp')
            with os.fdopen(fd, 'wb') as f, zipfile.ZipFile(f, 'w', zipfile.ZIP_STORED,
                                                           allowZip64=True) as zf:
                digests = []
                for i, key in enumerate(speeds):
                    sub = extra.get(key) or self._sets.get(key) or self._fetch(key)
                    arrays = {name: getattr(sub, name) for name in _ARRAYS}
                    for name, array in arrays.items():
                        _write_member(zf, f's{i}_{name}', array)
                    digests.append(_digest(arrays))
                # (last: the digests are known once the arrays are written, one at a time)
                _write_member(zf, 'meta', np.array(json.dumps(dict(meta, digests=digests))))
            os.replace(tmp, path)
        except OSError as exc:
            raise DatabaseError(f'cannot write the database ({exc.strerror or exc})',
                                path) from None
        finally:
            if tmp is not None and os.path.exists(tmp):
                os.unlink(tmp)

    @classmethod
    def load(cls, path, model, dt, strict=False, **cache):
        """Load a database for ``model`` and ``dt``.

        Returns the database of the file when it matches (its airspeeds are read when first
        asked for); otherwise (missing file, another model, dt or format version, not a
        database) builds afresh, or with ``strict=True`` raises :class:`DatabaseError` naming
        the file and the mismatching field. ``cache``: ``max_speeds``, ``max_bytes`` of the
        in-memory cache (see the class).
        """
        found = _inspect(path, model, dt)
        if found.problem is not None:
            if strict:
                raise found.problem
            db = cls._rebuilt(model, dt, **cache)
            db.mismatch = found
            return db
        db = cls(model, dt, speeds=(), **cache)
        db._attach(path, found)
        db.mismatch = None
        return db

    @classmethod
    def _rebuilt(cls, model, dt, **cache):
        db = cls(model, dt, **cache)
        db.rebuilt = True
        return db

    @classmethod
    def open(cls, path, model, dt, speeds=None, overwrite=False, strict=False, **cache):
        """Load ``path`` if it matches, else build; add missing ``speeds``; save if changed.

        Parameters
        ----------
        path : str
        model : Model
        dt : float
        speeds : iterable of float, optional
            Airspeeds needed now (default: the model's ``flight.speeds``).
        overwrite : bool, optional
            Replace a file that holds another model's database, or no database at all. Without
            it such a file is refused (a database of the same model at another dt or format
            version is rebuilt and replaced either way: it is derived data of this model).
        strict : bool, optional
            Use the file as it is: refuse a missing or mismatching one, and never write it
            (airspeeds it lacks are built in memory).
        **cache
            ``max_speeds``, ``max_bytes`` of the in-memory cache (see the class).

        Raises
        ------
        DatabaseError
            Naming the file and the field.
        """
        path = str(path)
        found = _inspect(path, model, dt)
        if found.problem is not None:
            if strict:
                raise found.problem
            if found.kind in ('unreadable', 'model') and not overwrite:
                p = found.problem
                raise DatabaseError(f'{p.message}: refusing to overwrite it (give another '
                                    'database file, remove this one, or allow overwriting: '
                                    'database_overwrite)', path, p.field)
        db = cls(model, dt, speeds=(), **cache)
        if found.problem is None:
            db._attach(path, found)
        else:
            db.rebuilt, db.mismatch = True, found
        wanted = list(model.speeds if speeds is None else speeds)
        if db.rebuilt:
            wanted = list(model.speeds) + wanted
        # build what the file lacks, saving in batches the size of the in-memory cache so
        # that every airspeed asked for is in the file (none is lost to the cache's bound)
        new, saved = {}, False

        def save():
            db._save(path, new)
            db._attach(path, _inspect(path, model, dt))
            for k, sub in new.items():
                db._hold(k, sub)
            new.clear()
            return True

        for speed in wanted:
            key = _key(speed)
            if key in new or key in db._sets or key in db._stored:
                continue
            new[key] = db._build(key)
            if not strict and len(new) >= max(1, db.max_speeds):
                saved = save()
        if not strict and (new or (not saved and (db.rebuilt or found.kind == 'missing'))):
            saved = save()
        for key, sub in new.items():          # strict: built in memory only
            db._hold(key, sub)
        for speed in wanted:                  # what the caller needs now, held in memory
            db.get(speed)
        return db

    def _attach(self, path, found):
        """Read airspeeds not held in memory from ``path`` (its ``_inspect`` result)."""
        if found.problem is not None:
            raise found.problem
        self._file, self._file_meta = str(path), found.meta_text
        self._stored = {round(float(u), 9): i for i, u in enumerate(found.meta['speeds'])}


def _key(speed):
    """The cache key of an airspeed (rounded to 1e-9 m/s), refused unless finite and > 0."""
    speed = float(speed)
    if not speed > 0 or not math.isfinite(speed):
        raise ValueError(f'airspeed must be a finite number > 0 m/s, got {speed}')
    return round(speed, 9)


@dataclass
class _Found:
    """What a database file holds: ``kind`` 'match', 'missing', 'unreadable', 'version',
    'model' or 'dt', the DatabaseError describing a mismatch, and the metadata.
    """

    kind: str
    problem: DatabaseError = None
    meta: dict = None
    meta_text: str = None


def _inspect(path, model, dt):
    path = str(path)
    if not os.path.exists(path):
        return _Found('missing', DatabaseError('no such database file', path))
    try:
        with open(path, 'rb') as f:
            magic = f.read(4)
    except OSError as exc:
        return _Found('unreadable', DatabaseError(f'cannot read the database ({exc.strerror})',
                                                  path))
    if not magic.startswith(b'PK'):
        return _Found('unreadable', DatabaseError('is not a run-time database (not a numpy '
                                                  '.npz archive)', path))
    try:
        with np.load(path, allow_pickle=False) as z:
            text = _meta_text(z, path)
            meta = _check_meta(text, path)
            if meta['format_version'] == FORMAT_VERSION and meta['model_hash'] == \
                    model.content_hash and meta['dt'] == float(dt):
                _check_layout(meta, model, path)
                for i in range(len(meta['speeds'])):       # headers first: shapes, no data
                    _read_arrays(z, i, model, path, headers_only=True)
                for i in range(len(meta['speeds'])):       # then the content, one airspeed
                    _read_arrays(z, i, model, path, digest=meta['digests'][i])   # at a time
    except DatabaseError as exc:
        return _Found('unreadable', exc)
    except Exception as exc:  # noqa: BLE001 - not a numpy archive at all
        return _Found('unreadable', DatabaseError(
            f'is not a run-time database ({type(exc).__name__}: {exc})', path))
    for field, want, kind in (('format_version', FORMAT_VERSION, 'version'),
                              ('model_hash', model.content_hash, 'model'),
                              ('dt', float(dt), 'dt')):
        if meta[field] != want:
            what = (f' (model {meta["model_name"]!r})' if field == 'model_hash'
                    and isinstance(meta.get('model_name'), str) else '')
            return _Found(kind, DatabaseError(f'is {meta[field]!r}{what} but the model needs '
                                              f'{want!r}', path, field), meta, text)
    return _Found('match', None, meta, text)


def _meta_text(z, path):
    if 'meta' not in z.files:
        raise DatabaseError('has no metadata', path, 'meta')
    meta = npz_array(z, 'meta', path, DatabaseError, kinds='U', shape=(),
                     max_bytes=limits.BAG_METADATA_BYTES)
    return str(meta)


def _check_meta(text, path):
    """The metadata as a dict with the fields of :meth:`RuntimeDatabase.metadata`, each of
    its type; DatabaseError naming the field otherwise.
    """
    try:
        meta = json.loads(text)
    except ValueError:
        raise DatabaseError('metadata is not valid JSON', path, 'meta') from None
    if not isinstance(meta, dict):
        kind = {list: 'list', str: 'string', bool: 'boolean', int: 'number', float: 'number',
                type(None): 'null'}.get(type(meta), type(meta).__name__)
        raise DatabaseError(f'metadata must be a JSON object, got a JSON {kind}', path, 'meta')
    if 'format_version' not in meta:
        raise DatabaseError('missing', path, 'meta.format_version')
    if meta['format_version'] != FORMAT_VERSION:
        return meta                         # another version: its fields may differ
    number = (int, float)
    for field, kind, what in (('model_hash', str, 'a string'), ('dt', number, 'a number'),
                              ('speeds', list, 'a list of airspeeds'),
                              ('states', list, 'a list of names'),
                              ('inputs', list, 'a list of names'),
                              ('regions', list, 'a list of names')):
        if field not in meta:
            raise DatabaseError('missing', path, f'meta.{field}')
        if not isinstance(meta[field], kind) or isinstance(meta[field], bool):
            raise DatabaseError(f'must be {what}, got {type(meta[field]).__name__}', path,
                                f'meta.{field}')
    for field in ('states', 'inputs', 'regions'):
        if not all(isinstance(x, str) for x in meta[field]):
            raise DatabaseError('must be a list of names (strings)', path, f'meta.{field}')
    for i, u in enumerate(meta['speeds']):
        if isinstance(u, bool) or not isinstance(u, number) or not (math.isfinite(u) and u > 0):
            raise DatabaseError(f'must be an airspeed > 0, got {u!r}', path, f'meta.speeds[{i}]')
    digests = meta.get('digests')
    if not isinstance(digests, list) or len(digests) != len(meta['speeds']) or not all(
            isinstance(d, str) and len(d) == 64 for d in digests):
        raise DatabaseError('must be one SHA-256 digest (64 hex digits) per airspeed', path,
                            'meta.digests')
    return meta


def _check_layout(meta, model, path):
    """The stored states, inputs and regions are the model's."""
    for field, want in (('states', state_names(model)), ('inputs', input_names(model)),
                        ('regions', model.region_names)):
        if meta[field] != want:
            raise DatabaseError(f'has {len(meta[field])} entries that are not the model\'s '
                                f'{len(want)}', path, f'meta.{field}')


def _shapes(model):
    nr, ns = len(model.regions), len(state_names(model))
    ni, no, npar = len(input_names(model)), len(model.outputs), len(model.nonlinear_parameters)
    return {'A': (nr, ns, ns), 'Ad': (nr, ns, ns), 'B': (nr, ns, ni), 'Bd': (nr, ns, ni),
            'c': (nr, ns), 'cd': (nr, ns), 'C': (nr, no, ns), 'D': (nr, no, ni),
            'y0': (nr, no), 'Cv': (npar, ns)}


def _digest(arrays):
    """SHA-256 (hex) of one airspeed's arrays: each array's name, dtype, shape and bytes (C
    order), in the order of ``_ARRAYS``.
    """
    import hashlib
    h = hashlib.sha256()
    for key in _ARRAYS:
        a = np.ascontiguousarray(arrays[key])
        h.update(f'{key}:{a.dtype.str}:{a.shape};'.encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _read_arrays(z, i, model, path, headers_only=False, digest=None):
    """The arrays of the ``i``-th airspeed, each shape-checked from its header first; read,
    with ``digest``, they must match the digest the metadata carries.
    """
    shapes = _shapes(model)
    out = {}
    for key in _ARRAYS:
        name = f's{i}_{key}'
        if name not in z.files:
            raise DatabaseError('is incomplete', path, name)
        if headers_only:
            npz_array(z, name, path, DatabaseError, shape=shapes[key], kinds='f', load=False)
            continue
        out[key] = npz_array(z, name, path, DatabaseError, shape=shapes[key], kinds='f')
    if headers_only:
        return out
    if digest is not None and _digest(out) != digest:
        bad = [k for k in _ARRAYS if not np.all(np.isfinite(out[k]))]
        raise DatabaseError('the arrays do not match the digest in the metadata (changed '
                            'after they were written'
                            + (f'; s{i}_{bad[0]} holds NaN or Inf' if bad else '') + ')',
                            path, f'meta.digests[{i}]')
    return out


def _subsystems(model, speed, dt, arrays):
    return SubSystems(float(speed), float(dt), model.scheme,
                      [p.breakpoints.copy() for p in model.nonlinear_parameters],
                      model.grid_shape, states=state_names(model), inputs=input_names(model),
                      outputs=[o.name for o in model.outputs], regions=model.region_names,
                      **arrays)


def _write_member(zf, name, array):
    """One array into the open zip ``zf``, as ``np.savez`` writes it (no pickle)."""
    with zf.open(name + '.npy', 'w', force_zip64=True) as out:
        np.lib.format.write_array(out, np.asanyarray(array), allow_pickle=False)
