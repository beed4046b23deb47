"""Safe loading: plain arrays load; anything that would run code or is damaged is refused."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from gabril_bench.data.safe_load import allowed_globals, atomic_save, load_array_dict, safe_load
from gabril_bench.errors import DataFormatError, DataNotFoundError

DTYPES = [np.uint8, np.int8, np.int16, np.uint16, np.int32, np.uint32, np.int64, np.uint64,
          np.float16, np.float32, np.float64, np.bool_]


class _Evil:
    """Unpickling this would run a shell command that creates a marker file."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


class _Custom:
    def __init__(self):
        self.x = 1


def test_dict_of_arrays_of_every_numeric_dtype_round_trips(tmp_path):
    data = {np.dtype(dt).name: (np.arange(6) % 2).astype(dt).reshape(2, 3) for dt in DTYPES}
    data["big_endian"] = np.arange(3, dtype=">f4")
    data["fortran"] = np.asfortranarray(np.arange(12.0).reshape(3, 4))
    data["strided"] = np.arange(16.0).reshape(4, 4)[::2]
    data["scalar"] = np.float64(2.5)
    data["int_scalar"] = np.int64(7)
    path = tmp_path / "a.pt"
    torch.save(data, path)
    out = load_array_dict(path)
    assert set(out) == set(data)
    for k, v in data.items():
        if k != "big_endian":  # numpy itself unpickles that in native byte order
            assert np.asarray(out[k]).dtype == np.asarray(v).dtype, k
        np.testing.assert_array_equal(out[k], v)


def test_plain_python_structures_load(tmp_path):
    data = [(0.5, 0.5, 0), (0.1, 0.2, 1)]
    torch.save(data, tmp_path / "g.pt")
    assert safe_load(tmp_path / "g.pt") == data
    mixed = {"actions": np.zeros((2, 7), np.float32), "timestamps": [0.0, 0.05], "none": None, "s": "x", "f": 1.5}
    torch.save(mixed, tmp_path / "m.pt")
    out = safe_load(tmp_path / "m.pt")
    assert out["timestamps"] == [0.0, 0.05] and out["none"] is None and out["s"] == "x" and out["f"] == 1.5


def test_tensors_come_back_as_numpy(tmp_path):
    torch.save({"t": torch.arange(4)}, tmp_path / "t.pt")
    out = safe_load(tmp_path / "t.pt")
    assert isinstance(out["t"], np.ndarray) and out["t"].tolist() == [0, 1, 2, 3]


def test_legacy_numpy_core_name_loads(tmp_path):
    """Files written under numpy 1.x say ``numpy.core.multiarray``; they must load too."""
    path = tmp_path / "legacy.pt"
    torch.save({"a": np.arange(5, dtype=np.uint8), "s": np.float32(1.5)}, path, _use_new_zipfile_serialization=False)
    raw = path.read_bytes()
    assert b"numpy._core.multiarray" in raw
    path.write_bytes(raw.replace(b"numpy._core.multiarray", b"numpy.core.multiarray"))
    out = safe_load(path)
    assert out["a"].tolist() == [0, 1, 2, 3, 4] and float(out["s"]) == 1.5


@pytest.mark.parametrize("zipfile", [True, False])
def test_malicious_pickle_is_refused_and_not_executed(tmp_path, zipfile):
    marker = tmp_path / "PWNED"
    path = tmp_path / "evil.pt"
    torch.save({"observations": np.zeros(3, np.uint8), "x": _Evil(marker)}, path,
               _use_new_zipfile_serialization=zipfile)
    with pytest.raises(DataFormatError) as err:
        safe_load(path)
    msg = str(err.value)
    assert str(path) in msg and "not a plain array file" in msg and "not" in msg and "executed" in msg
    assert "system" in msg
    assert not marker.exists()
    torch.load(path, weights_only=False)  # control: an unrestricted load does run it, so the check above means something
    assert marker.exists()


def test_unexpected_class_is_refused(tmp_path):
    path = tmp_path / "c.pt"
    torch.save({"c": _Custom()}, path)
    with pytest.raises(DataFormatError, match="not a plain array file"):
        safe_load(path)


def test_object_arrays_are_refused(tmp_path):
    path = tmp_path / "o.pt"
    torch.save({"o": np.array([1, None], dtype=object)}, path)
    with pytest.raises(DataFormatError, match="not a plain array file"):
        safe_load(path)


@pytest.mark.parametrize("zipfile", [True, False])
@pytest.mark.parametrize("fraction", [0.0, 0.3, 0.9, 0.995])
def test_truncated_file(tmp_path, zipfile, fraction):
    path = tmp_path / "t.pt"
    torch.save({"a": np.zeros((50, 84, 84), np.uint8)}, path, _use_new_zipfile_serialization=zipfile)
    raw = path.read_bytes()
    path.write_bytes(raw[: int(len(raw) * fraction)])
    with pytest.raises(DataFormatError) as err:
        safe_load(path)
    assert str(path) in str(err.value)


def test_garbage_and_missing(tmp_path):
    (tmp_path / "g.pt").write_bytes(b"this is not a torch file at all")
    with pytest.raises(DataFormatError, match="g.pt"):
        safe_load(tmp_path / "g.pt")
    with pytest.raises(DataNotFoundError):
        safe_load(tmp_path / "nope.pt")


def test_load_array_dict_wants_a_dict(tmp_path):
    torch.save([1, 2], tmp_path / "l.pt")
    with pytest.raises(DataFormatError, match="dict"):
        load_array_dict(tmp_path / "l.pt")


def test_allowlist_is_small():
    names = {g[1] if isinstance(g, tuple) else f"{g.__module__}.{g.__qualname__}" for g in allowed_globals()}
    assert not any("os" == n.split(".")[0] or "builtins" in n or "subprocess" in n for n in names)
    assert "numpy.core.multiarray._reconstruct" in names and "numpy._core.multiarray._reconstruct" in names


def test_atomic_save_leaves_no_temp_files(tmp_path):
    path = tmp_path / "sub" / "x.pt"
    atomic_save({"a": np.ones(3)}, path)
    atomic_save({"a": np.zeros(3)}, path)  # overwrite
    assert load_array_dict(path)["a"].tolist() == [0, 0, 0]
    assert [p.name for p in path.parent.iterdir()] == ["x.pt"]
