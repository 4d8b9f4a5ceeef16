"""Arrays from user files (.npz, .mat): header first, then the data.

``np.load`` on an .npz file reads an array when it is asked for; its size is whatever the
array's header says, and a compressed member of a few kilobytes can claim gigabytes. Here the
header (shape, dtype) is read and checked before the data: no Python objects (pickles are
never loaded), a size limit (:data:`~aeroservo_sim.inputs.limits.ARRAY_BYTES`), and, where the
caller knows it, the exact shape. MATLAB files are checked the same way with
``scipy.io.whosmat`` (a cell array, a struct or text is refused before ``loadmat``). No rclpy.
"""
import io
import math
import zipfile

import numpy as np

from . import limits
from .errors import InputError

__all__ = ['open_npz', 'npz_array', 'mat_arrays', 'dtype_kind_name']


def dtype_kind_name(dtype):
    """A person's word for a numpy dtype: 'text', 'a record (structured dtype)', ..."""
    kind = np.dtype(dtype).kind
    return {'U': 'text', 'S': 'bytes', 'O': 'Python objects', 'V': 'a record (structured dtype)',
            'M': 'dates', 'm': 'time spans', 'b': 'booleans'}.get(kind, str(dtype))


def open_npz(blob, source, error=InputError, field=None):
    """The ``NpzFile`` of ``blob`` (the file's bytes), loaded without pickle.

    Raises
    ------
    InputError
        (or ``error``) if the bytes are not a numpy .npz archive.
    """
    if not blob.startswith(b'PK'):
        raise error('not an .npz file (a numpy zip archive)', source, field)
    try:
        return np.load(io.BytesIO(blob), allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - any reader failure on a user file is reported
        raise error(f'not a readable .npz file ({type(exc).__name__}: {exc})', source,
                    field) from None


def _header(z, key):
    names = z.zip.namelist()
    member = key + '.npy' if key + '.npy' in names else key
    with z.zip.open(member) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise ValueError(f'unsupported .npy format version {version}')
    return tuple(shape), np.dtype(dtype)


def npz_array(z, key, source, error=InputError, field=None, shape=None, kinds=None,
              max_bytes=limits.ARRAY_BYTES, load=True):
    """Array ``key`` of the open archive ``z``, checked from its header before it is read.

    Parameters
    ----------
    z : numpy.lib.npyio.NpzFile
    key : str
    source : str
        The file, for messages.
    error : type, optional
    field : str, optional
        The field of the message (default: ``key``).
    shape : tuple, optional
        The exact shape required.
    kinds : str, optional
        numpy dtype kinds allowed (``'fiu'`` real, ``'fiuc'`` real or complex).
    max_bytes : int, optional
    load : bool, optional
        False: check the header only.

    Returns
    -------
    ndarray
        (None with ``load=False``)

    Raises
    ------
    InputError
        (or ``error``) naming the file and the field.
    """
    field = key if field is None else field
    try:
        got, dtype = _header(z, key)
    except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile, SyntaxError) as exc:
        raise error(f'array {key!r} is unreadable ({type(exc).__name__}: {exc})', source,
                    field) from None
    if dtype.hasobject:
        raise error(f'array {key!r} holds Python objects (pickles are not loaded)', source,
                    field)
    if kinds is not None and dtype.kind not in kinds:
        raise error(f'array {key!r} holds {dtype_kind_name(dtype)}; expected numbers', source,
                    field)
    if shape is not None and got != tuple(shape):
        raise error(f'array {key!r} has shape {got} ({dtype}) but should be {tuple(shape)}',
                    source, field)
    nbytes = math.prod(got) * dtype.itemsize
    if nbytes > max_bytes:
        raise error(f'array {key!r} has shape {got}: {nbytes / limits.MIB:.0f} MB, more than '
                    f'the limit of {max_bytes // limits.MIB} MB', source, field)
    if not load:
        return None
    try:
        return z[key]
    except Exception as exc:  # noqa: BLE001 - a truncated or corrupt member
        raise error(f'array {key!r} is unreadable ({type(exc).__name__}: {exc})', source,
                    field) from None


_MAT_NUMERIC = {'double', 'single', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32',
                'int64', 'uint64'}


def mat_arrays(blob, keys, source, error=InputError, max_bytes=limits.ARRAY_BYTES):
    """The numeric arrays ``keys`` (those present) of a MATLAB .mat file's bytes.

    Each variable's class and size are read first (``scipy.io.whosmat``): a cell array, a
    struct, text or a sparse matrix is refused, and so is one larger than ``max_bytes``.
    """
    from scipy.io import loadmat, whosmat
    try:
        info = {name: (tuple(shape), cls) for name, shape, cls in whosmat(io.BytesIO(blob))}
    except Exception as exc:  # noqa: BLE001 - any reader failure on a user file is reported
        raise error(f'not a readable .mat file ({type(exc).__name__}: {exc})', source) from None
    present = [k for k in keys if k in info]
    for key in present:
        shape, cls = info[key]
        if cls not in _MAT_NUMERIC:
            what = {'cell': 'a cell array', 'struct': 'a struct', 'char': 'text',
                    'sparse': 'a sparse matrix', 'object': 'an object'}.get(cls, f'a {cls}')
            raise error(f'is {what}; expected a numeric array', source, key)
        nbytes = math.prod(shape) * 16
        if nbytes > max_bytes:
            raise error(f'has shape {shape}: {nbytes / limits.MIB:.0f} MB, more than the limit '
                        f'of {max_bytes // limits.MIB} MB', source, key)
    if not present:
        return {}
    try:
        data = loadmat(io.BytesIO(blob), variable_names=present)
    except Exception as exc:  # noqa: BLE001
        raise error(f'not a readable .mat file ({type(exc).__name__}: {exc})', source) from None
    return {k: data[k] for k in present if k in data}
