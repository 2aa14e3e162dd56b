"""The results store (``OUT/results.h5``) and checkpoints (``OUT/checkpoint.h5``), both written atomically.

``results.h5`` is the single source of truth of a run: reports are rebuilt from it alone.  Writes go to a temporary
file in the same folder, are flushed and fsync'ed, then renamed over the old file (``os.replace`` is atomic on
POSIX), so a run killed at any moment leaves either the previous complete file or the new one, never a torn one.

Checkpoints hold a flat dict of arrays and scalars (nested dicts are flattened with ``/``); a resumed run reads the
last one back.  Non-finite values are refused on the way in: a NaN never reaches a file silently.
"""
from __future__ import annotations

import json
import logging
import os
import tempfile
from pathlib import Path
from typing import Any

import h5py
import numpy as np

log = logging.getLogger(__name__)

__all__ = ["ResultsStore", "atomic_h5", "save_flat", "load_flat", "NonFiniteError"]


class NonFiniteError(RuntimeError):
    """A result or checkpoint value that is NaN or infinite."""


def atomic_h5(path: Path, writer) -> None:
    """Call ``writer(h5file)`` on a temporary file and move it over ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            writer(f)
            f.flush()
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _check_finite(name: str, value: Any) -> None:
    arr = np.asarray(value)
    if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise NonFiniteError(f"refusing to write {name}: {bad} non-finite value(s) (NaN/inf)")


def _attr_value(v: Any) -> Any:
    if isinstance(v, (dict, list, tuple)) and not (isinstance(v, (list, tuple)) and v and
                                                     all(isinstance(x, (int, float)) for x in v)):
        return json.dumps(v, default=str)
    if v is None:
        return "none"
    return v


class ResultsStore:
    """In-memory buffer of datasets and attributes, flushed atomically to ``OUT/results.h5``."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._data: dict[str, np.ndarray] = {}
        self._attrs: dict[str, dict[str, Any]] = {"/": {}}

    # -- writing ---------------------------------------------------------------------------------------------
    def put(self, path: str, value, **attrs) -> None:
        """Store dataset ``path`` (e.g. ``/continuum/pressure``) with optional attributes."""
        path = "/" + path.strip("/")
        arr = np.asarray(value)
        if arr.dtype.kind == "U":
            arr = arr.astype(h5py.string_dtype())
        _check_finite(path, arr)
        self._data[path] = arr
        if attrs:
            self.attrs(path, **attrs)

    def attrs(self, path: str, **attrs) -> None:
        """Set attributes on a group or dataset (groups are created as needed)."""
        path = "/" + path.strip("/") if path != "/" else "/"
        for k, v in attrs.items():
            if isinstance(v, (float, np.floating)) or (isinstance(v, np.ndarray) and v.dtype.kind == "f"):
                _check_finite(f"{path}@{k}", v)
        self._attrs.setdefault(path, {}).update({k: _attr_value(v) for k, v in attrs.items()})

    def check(self, name: str, value: float, tolerance: float, passed: bool, detail: str = "") -> None:
        """Record a pass/fail check under ``/checks/<name>``."""
        self.attrs(f"/checks/{name}", value=float(value), tolerance=float(tolerance), passed=bool(passed),
                   detail=detail)
        (log.info if passed else log.warning)("check %s: value %.4g, tolerance %.4g -> %s %s", name, value,
                                               tolerance, "PASS" if passed else "FAIL", detail)

    def get(self, path: str):
        return self._data["/" + path.strip("/")]

    def __contains__(self, path: str) -> bool:
        return "/" + path.strip("/") in self._data

    def load_existing(self) -> None:
        """Read an existing results.h5 back into the buffer (used when a run resumes)."""
        if not self.path.exists():
            return

        def visit(name, obj):
            key = "/" + name
            if isinstance(obj, h5py.Dataset):
                self._data[key] = obj[()]
            if obj.attrs:
                self._attrs.setdefault(key, {}).update(dict(obj.attrs))

        with h5py.File(self.path, "r") as f:
            self._attrs["/"].update(dict(f.attrs))
            f.visititems(visit)

    def flush(self) -> None:
        def writer(f: h5py.File) -> None:
            for key, arr in self._data.items():
                f.create_dataset(key, data=arr, compression="gzip" if arr.size > 4096 else None)
            for key, attrs in self._attrs.items():
                node = f if key == "/" else f.require_group(key) if key not in f else f[key]
                for k, v in attrs.items():
                    node.attrs[k] = v

        atomic_h5(self.path, writer)
        log.debug("wrote %s (%d datasets)", self.path, len(self._data))


def flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    """A nested dict as one level with '/'-joined keys (the layout ``save_flat`` writes and checkpoints nest:
    ``Simulation.state_dict`` keys such as ``grains/pos`` come back from a checkpoint as nested dicts)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}/{k}" if prefix else str(k)
        if isinstance(v, dict):
            out.update(flatten(v, key))
        else:
            out[key] = v
    return out


def save_flat(path: Path, state: dict) -> None:
    """Atomically save a (nested) dict of arrays/scalars/strings as HDF5."""
    flat = flatten(state)
    for k, v in flat.items():
        if not isinstance(v, str) and v is not None:
            _check_finite(f"checkpoint {k}", v)

    def writer(f):
        for k, v in flat.items():
            if v is None:
                f.attrs[k.replace("/", "__")] = "__none__"
            elif isinstance(v, str):
                f.attrs[k.replace("/", "__")] = v
            else:
                f.create_dataset(k, data=np.asarray(v))

    atomic_h5(path, writer)


def load_flat(path: Path) -> dict:
    """Load what :func:`save_flat` wrote back into a nested dict (arrays; 0-d arrays become scalars)."""
    out: dict = {}

    def put(key: str, value):
        node = out
        parts = key.split("/")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value

    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                v = obj[()]
                put(name, v.item() if getattr(v, "ndim", 1) == 0 else v)

        f.visititems(visit)
        for k, v in f.attrs.items():
            put(k.replace("__", "/"), None if v == "__none__" else (v.decode() if isinstance(v, bytes) else v))
    return out
