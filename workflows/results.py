"""The results store (``OUT/results.h5``) and checkpoints (``OUT/checkpoint.h5``), both written atomically.

``results.h5`` is the single source of truth of a run: reports are rebuilt from it alone.  Writes go to a temporary
file in the same folder, are flushed and fsync'ed, then renamed over the old file (``os.replace`` is atomic on
POSIX), so a run killed at any moment leaves either the previous complete file or the new one, never a torn one.

Every dataset may carry a ``unit`` (SI, ``"-"`` for a ratio) and a ``doc`` (one line: what it holds); the
results layout (``docs/RESULTS.md``, ``python -m workflows.docs --results``) is generated from them.  An alias
(:meth:`ResultsStore.alias`) is an HDF5 hard link: a second name of the same dataset, for names that carry their
unit next to older ones.  A check (:meth:`ResultsStore.check`) records how its value is compared with its
tolerance (``comparison``: ``<=``, ``<``, ``>=``, ``>`` or ``range`` with ``lower`` / ``upper``).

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

__all__ = ["ResultsStore", "atomic_h5", "save_flat", "load_flat", "NonFiniteError", "COMPARISONS"]

# how a check's value is held against its tolerance: the verdict is ``value <op> tolerance``
COMPARISONS = {"<=": lambda v, t: v <= t, "<": lambda v, t: v < t, ">=": lambda v, t: v >= t,
               ">": lambda v, t: v > t}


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
        self._links: dict[str, str] = {}

    # -- writing ---------------------------------------------------------------------------------------------
    def put(self, path: str, value, unit: str | None = None, doc: str | None = None, nan_means: str | None = None,
            **attrs) -> None:
        """Store dataset ``path`` (e.g. ``/continuum/pressure``) with its ``unit`` (SI; ``"-"`` for a ratio),
        a one-line ``doc`` and optional further attributes.  NaN is refused unless ``nan_means`` says what it
        stands for (e.g. "not measured: one sample has no spread"), which is then stored with it."""
        path = "/" + path.strip("/")
        arr = np.asarray(value)
        if arr.dtype.kind == "U":
            arr = arr.astype(h5py.string_dtype())
        if nan_means is None:
            _check_finite(path, arr)
        else:
            attrs["nan_means"] = str(nan_means)
        self._data[path] = arr
        self._links.pop(path, None)
        if unit is not None:
            attrs["unit"] = unit
        if doc is not None:
            attrs["doc"] = doc
        if attrs:
            self.attrs(path, **attrs)

    def alias(self, new: str, old: str) -> None:
        """``new`` as a second name of the dataset ``old`` (an HDF5 hard link: same data, same attributes)."""
        new, old = "/" + new.strip("/"), "/" + old.strip("/")
        if old not in self._data:
            raise KeyError(f"alias {new} -> {old}: {old} is not a dataset of this store")
        self._data.pop(new, None)
        self._links[new] = old

    def attrs(self, path: str, **attrs) -> None:
        """Set attributes on a group or dataset (groups are created as needed)."""
        path = "/" + path.strip("/") if path != "/" else "/"
        for k, v in attrs.items():
            if isinstance(v, (float, np.floating)) or (isinstance(v, np.ndarray) and v.dtype.kind == "f"):
                _check_finite(f"{path}@{k}", v)
        self._attrs.setdefault(path, {}).update({k: _attr_value(v) for k, v in attrs.items()})

    def check(self, name: str, value: float, tolerance: float, passed: bool, detail: str = "",
              comparison: str | tuple[float, float] | None = None) -> None:
        """Record a pass/fail check under ``/checks/<name>`` with how it compared (attribute ``comparison``).

        ``comparison``: ``"<="``, ``"<"``, ``">="``, ``">"`` (the verdict is ``value <op> tolerance``) or a range
        ``(lower, upper)`` (``lower <= value <= upper``; written as ``comparison = "range"``, ``lower``,
        ``upper``).  A caller that gives none gets the one of ``<=`` and ``>=`` that agrees with its verdict
        (``<=`` when both do), marked ``comparison_inferred = True``.  A verdict that contradicts the comparison
        is logged as a warning: the check's code and its record disagree.
        """
        extra: dict[str, Any] = {}
        if comparison is None:
            agrees_ge = bool(value >= tolerance) == bool(passed) and bool(value <= tolerance) != bool(passed)
            comparison = ">=" if agrees_ge else "<="
            extra["comparison_inferred"] = True
        if isinstance(comparison, (tuple, list)):
            lo, hi = map(float, comparison)
            agrees = (lo <= value <= hi) == bool(passed)
            extra.update(lower=lo, upper=hi)
            comparison = "range"
        elif comparison in COMPARISONS:
            agrees = bool(COMPARISONS[comparison](value, tolerance)) == bool(passed)
        else:
            raise ValueError(f"check {name}: comparison = {comparison!r}; expected one of "
                             f"{sorted(COMPARISONS)} or a (lower, upper) range")
        if not agrees:
            log.warning("check %s: verdict %s contradicts value %.4g %s tolerance %.4g", name, passed, value,
                        comparison, tolerance)
        self.attrs(f"/checks/{name}", value=float(value), tolerance=float(tolerance), passed=bool(passed),
                   detail=detail, comparison=comparison, **extra)
        (log.info if passed else log.warning)("check %s: value %.4g %s tolerance %.4g -> %s %s", name, value,
                                               comparison, tolerance, "PASS" if passed else "FAIL", detail)

    def get(self, path: str):
        path = "/" + path.strip("/")
        return self._data[self._links.get(path, path)]

    def __contains__(self, path: str) -> bool:
        path = "/" + path.strip("/")
        return path in self._data or path in self._links

    def load_existing(self) -> None:
        """Read an existing results.h5 back into the buffer (used when a run resumes)."""
        if not self.path.exists():
            return

        seen: dict[Any, str] = {}

        def visit(name, link):
            key = "/" + name
            if not isinstance(link, h5py.HardLink):
                return
            obj = f[name]
            addr = h5py.h5o.get_info(obj.id).addr
            if isinstance(obj, h5py.Dataset) and addr in seen:     # a second name of a dataset: an alias
                self._links[key] = seen[addr]
                return
            seen[addr] = key
            if isinstance(obj, h5py.Dataset):
                self._data[key] = obj[()]
            if obj.attrs:
                self._attrs.setdefault(key, {}).update(dict(obj.attrs))

        with h5py.File(self.path, "r") as f:
            self._attrs["/"].update(dict(f.attrs))
            f.visititems_links(visit)

    def flush(self) -> None:
        def writer(f: h5py.File) -> None:
            for key, arr in self._data.items():
                f.create_dataset(key, data=arr, compression="gzip" if arr.size > 4096 else None)
            for new, old in self._links.items():
                if new in f:
                    del f[new]
                f[new] = f[old]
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
