"""Reading files a user brings without running anything they carry.

A pickle names functions that the reader calls while it reads (``os.system`` as easily as
``numpy.ndarray``), and ``np.load(allow_pickle=True)`` and ``torch.load(weights_only=False)`` hand that to
the file. The formats osdbench reads that hold pickles at all (TRACE's ``outputs`` dict inside its
``.npz``, NVIDIA poselib's ``.npy``, SportsPose's ``.pkl`` calibration) hold only arrays, numbers,
strings and plain containers, so here a pickle is read with exactly those allowed (the "restricting
globals" recipe of Python's :mod:`pickle` documentation) and anything else is refused before it runs:

* :func:`load_numpy`: a ``.npy`` array or a ``.npz`` archive (a dict of its members); plain arrays are
  read with ``allow_pickle=False``, an object member through the restricted reader;
* :func:`load_pickle`: a ``.pkl`` file through the restricted reader;
* :class:`UnsafeFileError`: the one line naming the file, the field, what it tried to load and the fix.

Checkpoints are read with ``torch.load(weights_only=True)`` where they are read
(``osdbench.training.runner.read_checkpoint``).
"""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path

import numpy as np

#: (module, name) a pickle may name: numpy's array and scalar reconstruction (numpy 1 and 2 spell the
#: private module differently) and the plain containers; nothing that can call out of numpy
ALLOWED_GLOBALS = frozenset({
    ("numpy", "ndarray"), ("numpy", "dtype"),
    *((m, n) for m in ("numpy.core.multiarray", "numpy._core.multiarray") for n in ("_reconstruct", "scalar")),
    *((m, "_frombuffer") for m in ("numpy.core.numeric", "numpy._core.numeric")),
    ("collections", "OrderedDict"), ("builtins", "set"), ("builtins", "frozenset"), ("builtins", "slice"),
    ("builtins", "complex"), ("_codecs", "encode"),  # protocol 2's bytes
})


class UnsafeFileError(ValueError):
    """A file carries a pickle that names something other than arrays and plain containers; not loaded."""


def _allowed(module: str, name: str) -> bool:
    return (module, name) in ALLOWED_GLOBALS or (module == "numpy.dtypes" and name.endswith("DType"))


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file, where: str):
        super().__init__(file)
        self.where = where

    def find_class(self, module, name):
        if _allowed(module, name):
            return super().find_class(module, name)
        raise UnsafeFileError(f"{self.where}: holds a pickled {module}.{name}, which osdbench does not load (a "
                              "pickle can run code); save plain arrays instead, e.g. np.savez(path, joints=array)")


def restricted_load(file, where: str):
    """Unpickle ``file`` (a binary stream) allowing only :data:`ALLOWED_GLOBALS`; ``where`` names the file and
    field in the error."""
    try:
        return _RestrictedUnpickler(file, where).load()
    except UnsafeFileError:
        raise
    except Exception as e:  # noqa: BLE001 - a damaged pickle: one line, not a traceback
        raise ValueError(f"{where}: not a readable pickle ({type(e).__name__}: {e}); save it again") from None


def _read_member(fp, where: str) -> np.ndarray:
    """One seekable ``.npy`` stream: plain data by numpy's own reader (``allow_pickle=False``), an object array
    by the restricted unpickler."""
    version = np.lib.format.read_magic(fp)
    if version == (1, 0):
        _shape, _fortran, dtype = np.lib.format.read_array_header_1_0(fp)
    elif version == (2, 0):
        _shape, _fortran, dtype = np.lib.format.read_array_header_2_0(fp)
    else:  # (3, 0): utf-8 field names; numpy has no public reader of that header
        _shape, _fortran, dtype = np.lib.format._read_array_header(fp, version)
    if not dtype.hasobject:
        fp.seek(0)
        return np.lib.format.read_array(fp, allow_pickle=False)
    obj = restricted_load(fp, where)
    return obj if isinstance(obj, np.ndarray) else np.asarray(obj, dtype=object)


def load_numpy(path: str | Path) -> np.ndarray | dict[str, np.ndarray]:
    """A ``.npy`` file's array, or a ``.npz`` archive's members as a dict (name -> array), read with nothing
    in them run. ``ValueError`` (one line naming the file) when the file is not numpy's format;
    :class:`UnsafeFileError` when a pickle inside names anything but arrays and plain containers."""
    path = Path(path)
    try:
        if zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as z:
                out = {}
                for member in z.namelist():
                    key = member[:-4] if member.endswith(".npy") else member
                    out[key] = _read_member(io.BytesIO(z.read(member)), f"{path}: field {key!r}")
                return out
        with open(path, "rb") as f:
            return _read_member(f, f"{path}: field 'array'")
    except (UnsafeFileError, IsADirectoryError, PermissionError, FileNotFoundError):
        raise
    except ValueError as e:
        if str(e).startswith(str(path)):
            raise
        raise ValueError(f"{path}: not a numpy .npy / .npz file ({e}); save it with np.save or np.savez") from None
    except (OSError, zipfile.BadZipFile, EOFError) as e:
        raise ValueError(f"{path}: not a readable numpy .npy / .npz file ({type(e).__name__}: {e}); save it "
                         "again with np.save or np.savez") from None


def load_pickle(path: str | Path):
    """A ``.pkl`` file's content with nothing in it run (:func:`restricted_load`)."""
    path = Path(path)
    with open(path, "rb") as f:
        return restricted_load(f, str(path))
