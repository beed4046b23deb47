"""Load ``torch.save``d array files without running anything they contain; save them atomically.

The official GABRIL datasets are pickles (``torch.save``) of dicts of numpy arrays, and the CARLA
``gaze.pt`` is a pickled Python list of tuples. A pickle can call any function while it loads, so
:func:`safe_load` uses torch's restricted unpickler (``weights_only=True``) and allows only what a
numpy array needs:

- ``numpy._core.multiarray._reconstruct`` (also under its numpy 1.x name ``numpy.core.multiarray``),
  ``numpy.ndarray`` and ``numpy.dtype``: an array;
- ``numpy._core.multiarray.scalar`` (and the 1.x name): a numpy scalar such as ``np.float64(3.0)``;
- the dtype classes of the bool, integer and float dtypes (``numpy.dtypes.UInt8DType``,
  ``Float32DType`` ...): the unpickler must ``BUILD`` the dtype object.

This list was found by saving dicts of arrays of every numeric dtype (and numpy scalars, and
big-endian, Fortran-order and strided arrays) with torch 2.13 and numpy 2.4 and adding what the
unpickler asked for. Object, string and complex dtypes are not allowed. Plain Python containers and
scalars (dict, list, tuple, int, float, bool, str, None) and torch tensors need nothing extra.

After loading, the result is checked again (:func:`_check_plain`): only those containers, dict keys
that are str or int, numeric/bool numpy arrays and scalars, and tensors (converted to numpy) pass.
"""

from __future__ import annotations

import os
import pickle
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DataFormatError, DataNotFoundError

__all__ = ["safe_load", "load_array_dict", "atomic_save", "atomic_write_text", "allowed_globals"]

# bool, signed/unsigned ints of every width, float16/32/64 (and the platform long double).
_DTYPE_CODES = "?bBhHiIlLqQefdg"
_ALLOWED_KINDS = frozenset("biuf")


def _multiarray() -> Any:
    """numpy's ``multiarray`` module under numpy 2 (``numpy._core``) or 1.x (``numpy.core``)."""
    try:
        from numpy._core import multiarray
    except ImportError:  # numpy < 1.26 has no numpy._core alias
        from numpy.core import multiarray  # type: ignore[no-redef]
    return multiarray


def allowed_globals() -> list[Any]:
    """The only globals a data file may reference: what a plain numeric numpy array needs.

    Entries are objects or ``(object, "dotted.name")`` pairs, as ``torch.serialization.safe_globals``
    takes them. The pairs let files written under numpy 1.x (``numpy.core.multiarray._reconstruct``)
    and numpy 2.x (``numpy._core.multiarray._reconstruct``) both load.
    """
    ma = _multiarray()
    out: list[Any] = [np.ndarray, np.dtype]
    for name in ("_reconstruct", "scalar"):
        fn = getattr(ma, name)
        out += [(fn, f"numpy.core.multiarray.{name}"), (fn, f"numpy._core.multiarray.{name}")]
    # The dtype *classes* (numpy.dtypes.UInt8DType ...) must be allowed for the BUILD opcode.
    out += sorted({type(np.dtype(c)) for c in _DTYPE_CODES}, key=lambda t: t.__name__)
    return out


def safe_load(path: str | os.PathLike) -> Any:
    """Load a ``torch.save``d file that may hold only arrays, numbers, strings, lists, tuples and dicts.

    Raises:
        DataNotFoundError: the file does not exist.
        DataFormatError: the file asks for any other class or function (it is refused and nothing in it
            runs), or it is truncated / corrupt / not a torch file.
    """
    import torch

    p = Path(path)
    if not p.is_file():
        raise DataNotFoundError(f"{p}: no such file; check the path (or the --data-root / GABRIL_BENCH_DATA setting)")
    try:
        with torch.serialization.safe_globals(allowed_globals()):
            obj = torch.load(p, weights_only=True, map_location="cpu")
    except pickle.UnpicklingError as exc:
        raise DataFormatError(
            f"{p}: not a plain array file ({_refusal_reason(exc)}); it was refused and nothing in it was "
            "executed. Data files may hold only numeric numpy arrays, numbers, strings, lists, tuples and "
            "dicts; re-save it in that form if you made it yourself"
        ) from None
    except Exception as exc:  # torch raises RuntimeError, OSError, EOFError, KeyError ... for damaged files
        raise DataFormatError(
            f"{p}: cannot be read as a torch.save file, it looks truncated or corrupt "
            f"({type(exc).__name__}: {_first_line(exc)}); re-download or re-create it"
        ) from None
    return _check_plain(obj, p, "")


def load_array_dict(path: str | os.PathLike) -> dict[str, Any]:
    """:func:`safe_load` a file whose top level must be a dict with str keys."""
    obj = safe_load(path)
    if not isinstance(obj, dict) or not all(isinstance(k, str) for k in obj):
        raise DataFormatError(
            f"{path}: expected a dict of arrays with str keys at the top level, got {type(obj).__name__}; "
            "check that this is the right file"
        )
    return obj


def _check_plain(obj: Any, path: Path, where: str) -> Any:
    """Second line of defence after the restricted unpickler: accept only plain data, tensors -> numpy."""
    if obj is None or isinstance(obj, (bool, int, float, str, bytes)):
        return obj
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in _ALLOWED_KINDS:
            _refuse(path, where, f"a numpy array of dtype {obj.dtype}")
        return obj
    if isinstance(obj, np.generic):
        if obj.dtype.kind not in _ALLOWED_KINDS:
            _refuse(path, where, f"a numpy scalar of dtype {obj.dtype}")
        return obj
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, (str, int)):
                _refuse(path, where, f"a dict key of type {type(k).__name__}")
            out[k] = _check_plain(v, path, f"{where}[{k!r}]")
        return out
    if isinstance(obj, (list, tuple)):
        items = [_check_plain(v, path, f"{where}[{i}]") for i, v in enumerate(obj)]
        return items if isinstance(obj, list) else tuple(items)
    import torch

    if type(obj) is torch.Tensor:
        return obj.detach().cpu().numpy()
    _refuse(path, where, f"an object of type {type(obj).__module__}.{type(obj).__qualname__}")
    raise AssertionError  # unreachable


def _refuse(path: Path, where: str, what: str) -> None:
    raise DataFormatError(
        f"{path}: not a plain array file: it holds {what} at {where or 'the top level'}; only numeric numpy "
        "arrays, numbers, strings, lists, tuples and dicts are accepted"
    )


def _refusal_reason(exc: BaseException) -> str:
    """The useful part of torch's long weights-only message: which global/class was refused."""
    text = str(exc)
    for pattern, fmt in (
        (r"GLOBAL (\S+) whose module", "it asks for {}, whose module is blocked"),
        (r"GLOBAL (\S+) was not an allowed global", "it asks for {}, which is not allowed"),
        (r"but got (<class '[^']+'>)", "it asks to build {}, which is not allowed"),
        (r"unrecognized function (\S+)", "it asks to call {}, which is not allowed"),
    ):
        m = re.search(pattern, text)
        if m:
            return fmt.format(m.group(1))
    m = re.search(r"Unsupported operand (\d+)", text)
    if m:
        return (f"it uses pickle opcode {m.group(1)}, which the restricted loader does not support; files saved with "
                "torch.save's default pickle protocol 2 load")
    m = re.search(r"WeightsUnpickler error:\s*(.+)", text)
    return m.group(1).strip()[:200] if m else _first_line(exc)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:200] if text else "no details"


# ----------------------------------------------------------------------------------- writing
def atomic_save(obj: Any, path: str | os.PathLike) -> Path:
    """``torch.save`` ``obj`` to ``path`` via a temporary file in the same folder and ``os.replace``.

    A reader never sees a half-written file, and a crash leaves the old file (if any) in place.
    """
    import torch

    return _atomic(Path(path), lambda f: torch.save(obj, f))


def atomic_write_text(text: str, path: str | os.PathLike) -> Path:
    """Write a text file atomically (same scheme as :func:`atomic_save`)."""
    return _atomic(Path(path), lambda f: f.write(text.encode("utf-8")))


def _atomic(path: Path, write) -> Path:
    from ..atomic import atomic_write_stream  # the one atomic writer of the package

    return atomic_write_stream(path, write)
