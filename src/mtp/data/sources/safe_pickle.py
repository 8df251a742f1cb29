"""Pickles read as data: an unpickler that builds only NumPy arrays and plain containers.

``pickle.load`` runs whatever callables a file names (``os.system``, ``subprocess.Popen``, …). Dataset
files that are pickles (ScenarioNet's scenario descriptions) are read with :func:`load_data_pickle`
instead: its ``find_class`` resolves only the names in ``ALLOWED`` — NumPy's array reconstruction,
``collections`` containers and ``builtins`` value types — and refuses every other global before
anything is called, so a crafted file raises :class:`UnsafePickle` and runs nothing. Protocol 0-2
pickles name Python 2's modules (``__builtin__.list``) and store bytes as
``_codecs.encode(text, "latin1")``: the names are mapped as pickle itself maps them, and that one
call is allowed for str to latin-1 only.
"""
from __future__ import annotations

import _compat_pickle
import builtins
import collections
import io
import pickle
from pathlib import Path

import numpy as np

try:
    from numpy._core import multiarray as _multiarray   # NumPy 2
    from numpy._core import numeric as _numeric
except ImportError:   # pragma: no cover - NumPy 1
    from numpy.core import multiarray as _multiarray
    from numpy.core import numeric as _numeric

def _latin1_bytes(text, encoding="latin1", errors="strict"):
    """What protocol <= 2 pickles call for ``bytes`` (``_codecs.encode(text, "latin1")``), for str
    and latin-1 only: no other codec (a name codecs would look up) is ever reached."""
    if not isinstance(text, str) or str(encoding).lower().replace("_", "-") not in ("latin1", "latin-1") \
            or errors != "strict":
        raise UnsafePickle(f"_codecs.encode({type(text).__name__}, {encoding!r}): only str to latin-1 bytes is data")
    return text.encode("latin-1")


ALLOWED = {
    ("_codecs", "encode"): _latin1_bytes,     # bytes in protocol <= 2 pickles
    ("numpy.core.multiarray", "_reconstruct"): _multiarray._reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): _multiarray._reconstruct,
    ("numpy.core.multiarray", "scalar"): _multiarray.scalar,
    ("numpy._core.multiarray", "scalar"): _multiarray.scalar,
    ("numpy.core.numeric", "_frombuffer"): _numeric._frombuffer,     # arrays in protocol 5 pickles
    ("numpy._core.numeric", "_frombuffer"): _numeric._frombuffer,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    ("collections", "defaultdict"): collections.defaultdict,
    ("collections", "OrderedDict"): collections.OrderedDict,
    **{("builtins", n): getattr(builtins, n) for n in ("int", "float", "str", "bool", "bytes", "complex", "list",
                                                       "dict", "tuple", "set", "frozenset")},
}
# Every NumPy scalar dtype class a dtype may be rebuilt from (numpy.dtypes.Float64DType, …).
for _name in dir(np.dtypes):
    if _name.endswith("DType"):
        ALLOWED[("numpy.dtypes", _name)] = getattr(np.dtypes, _name)


class UnsafePickle(pickle.UnpicklingError):
    pass


class DataUnpickler(pickle.Unpickler):
    def __init__(self, file, where: str):
        super().__init__(file)
        self.where = where

    def find_class(self, module: str, name: str):
        # Protocol 0-2 pickles (Python 2, or Python 3 with protocol <= 2) name Python 2's modules
        # (__builtin__.list, copy_reg): mapped the way pickle's own find_class maps them, then checked.
        if (module, name) in _compat_pickle.NAME_MAPPING:
            module, name = _compat_pickle.NAME_MAPPING[(module, name)]
        elif module in _compat_pickle.IMPORT_MAPPING:
            module = _compat_pickle.IMPORT_MAPPING[module]
        try:
            return ALLOWED[(module, name)]
        except KeyError:
            raise UnsafePickle(f"{self.where}: refused to load: the pickle asks for {module}.{name}, which is not "
                               "data (only NumPy arrays and plain containers are allowed); nothing was run") from None

    def load(self):
        try:
            return super().load()
        except UnsafePickle as e:
            if str(e).startswith(f"{self.where}:"):
                raise
            raise UnsafePickle(f"{self.where}: refused to load: {e}; nothing was run") from None

    def persistent_load(self, pid):
        raise UnsafePickle(f"{self.where}: refused to load: the pickle uses persistent ids")


def load_data_pickle(path) -> object:
    """The object a data pickle holds, built by :class:`DataUnpickler`; any other pickle is refused."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e})") from e
    try:
        return DataUnpickler(io.BytesIO(data), str(path)).load()
    except UnsafePickle:
        raise
    except Exception as e:   # truncated or not a pickle: UnpicklingError, EOFError, ValueError, …
        raise ValueError(f"{path}: not a readable pickle ({type(e).__name__}: {e})") from e
