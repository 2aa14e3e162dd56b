"""Declarative scene schema: sections, keys, types, ranges and units.

A scene is a TOML document.  Each top-level table is a *section*; a section's presence switches the physics it
names on, and a missing section means off.  Every key is declared once, with its type, default, admissible range
and SI unit, so that validation errors can always say *which* key was wrong, *what* value it had and *what* was
expected::

    scene key [continuum] permeability_m2 = -1e-12: expected a number > 0 (m^2)

Sections may be nested (``[continuum.layers]``) through ``Key(kind="section")`` and lists of tables through
``Key(kind="table-list")``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

__all__ = ["SceneError", "Key", "Section", "validate_section", "REQUIRED"]


class SceneError(ValueError):
    """A scene that cannot run: names the key, the bad value and what was expected."""

    def __init__(self, where: str, value: Any = None, expected: str = "", *, message: str | None = None):
        self.where = where
        self.value = value
        self.expected = expected
        if message is None:
            message = f"scene key {where} = {value!r}: expected {expected}"
        super().__init__(message)


_TYPES = {
    "float": (int, float),
    "int": (int,),
    "str": (str,),
    "bool": (bool,),
    "floats": (list, tuple),
    "ints": (list, tuple),
    "strs": (list, tuple),
    "dict": (dict,),
    "section": (dict,),
    "table-list": (list,),
}


@dataclass(frozen=True)
class Key:
    """One scene key.

    kind: "float" | "int" | "str" | "bool" | "floats" | "ints" | "strs" | "dict" | "section" | "table-list".
    lo, hi: inclusive bounds unless ``lo_open``/``hi_open``; ``choices`` for strings; ``unit`` is printed in errors.
    ``default=REQUIRED`` makes the key mandatory within its section.  ``check`` is an extra validator returning
    an error text (expected ...) or None.
    """

    name: str
    kind: str
    default: Any = None
    doc: str = ""
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: Sequence[str] | None = None
    sub: "Section | None" = None
    check: Callable[[Any], str | None] | None = None
    length: int | None = None
    allow_prefix: Sequence[str] = ()

    def expected(self) -> str:
        if self.choices is not None:
            text = "one of " + ", ".join(repr(c) for c in self.choices)
            if self.allow_prefix:
                text += " or a value starting with " + " / ".join(repr(p) for p in self.allow_prefix)
            return text
        noun = {"float": "a number", "int": "an integer", "str": "a string", "bool": "true or false",
                "floats": "a list of numbers", "ints": "a list of integers", "strs": "a list of strings",
                "dict": "a table", "section": "a table", "table-list": "a list of tables"}[self.kind]
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {self.lo:g}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {self.hi:g}")
        if self.length is not None:
            parts.append(f"of length {self.length}")
        text = noun + (" " + " and ".join(parts) if parts else "")
        if self.unit:
            text += f" ({self.unit})"
        return text


REQUIRED = object()


@dataclass(frozen=True)
class Section:
    """A scene section: a name, a one-line doc and its keys."""

    name: str
    keys: Sequence[Key]
    doc: str = ""
    open_keys: bool = False  # a free-form table (e.g. user metadata): any key accepted

    def key(self, name: str) -> Key:
        for k in self.keys:
            if k.name == name:
                return k
        raise KeyError(name)

    def defaults(self) -> dict:
        return {k.name: k.default for k in self.keys if k.default is not REQUIRED and k.kind != "section"}


def _in_range(key: Key, x: float) -> bool:
    if isinstance(x, float) and not math.isfinite(x):
        return False
    if key.lo is not None and (x <= key.lo if key.lo_open else x < key.lo):
        return False
    if key.hi is not None and (x >= key.hi if key.hi_open else x > key.hi):
        return False
    return True


def _check_value(key: Key, value: Any, where: str) -> Any:
    kinds = _TYPES[key.kind]
    # bool is an int in Python: reject it where a number is asked for, and ints where a bool is asked for
    if key.kind in ("float", "int") and isinstance(value, bool):
        raise SceneError(where, value, key.expected())
    if not isinstance(value, kinds):
        raise SceneError(where, value, key.expected())
    if key.kind == "float":
        value = float(value)
        if not _in_range(key, value):
            raise SceneError(where, value, key.expected())
    elif key.kind == "int":
        if not _in_range(key, value):
            raise SceneError(where, value, key.expected())
    elif key.kind == "str":
        if key.choices is not None and value not in key.choices and not any(
            value.startswith(p) for p in key.allow_prefix
        ):
            raise SceneError(where, value, key.expected())
    elif key.kind in ("floats", "ints", "strs"):
        elem = {"floats": (int, float), "ints": (int,), "strs": (str,)}[key.kind]
        if any(isinstance(v, bool) or not isinstance(v, elem) for v in value):
            raise SceneError(where, value, key.expected())
        if key.length is not None and len(value) != key.length:
            raise SceneError(where, value, key.expected())
        if key.kind == "floats":
            value = [float(v) for v in value]
        if key.kind in ("floats", "ints") and not all(_in_range(key, v) for v in value):
            raise SceneError(where, value, key.expected())
        value = list(value)
    elif key.kind == "section":
        value = validate_section(key.sub, value, prefix=where.strip("[]").split("]")[0] + "." + key.name)
    elif key.kind == "table-list":
        out = []
        for i, item in enumerate(value):
            if not isinstance(item, dict):
                raise SceneError(f"{where}[{i}]", item, "a table")
            out.append(validate_section(key.sub, item, prefix=f"{where.strip('[]').split(']')[0]}.{key.name}[{i}]"))
        value = out
    if key.check is not None:
        problem = key.check(value)
        if problem:
            raise SceneError(where, value, problem)
    return value


def validate_section(section: Section, data: dict, prefix: str | None = None) -> dict:
    """Check ``data`` against ``section``; return a new dict with defaults filled in."""
    name = prefix or section.name
    if not isinstance(data, dict):
        raise SceneError(f"[{name}]", data, "a table")
    known = {k.name: k for k in section.keys}
    if not section.open_keys:
        for k in data:
            if k not in known:
                hint = ", ".join(sorted(known)) or "(none)"
                raise SceneError(f"[{name}] {k}", data[k], f"a known key of [{name}]: {hint}",
                                 message=f"scene key [{name}] {k} is unknown; known keys: {hint}")
    out: dict = dict(data) if section.open_keys else {}
    for key in section.keys:
        where = f"[{name}] {key.name}"
        if key.name in data:
            out[key.name] = _check_value(key, data[key.name], where)
        elif key.default is REQUIRED:
            raise SceneError(where, None, key.expected(),
                             message=f"scene key {where} is required: expected {key.expected()}")
        elif key.kind == "section":
            if key.default is not None:
                out[key.name] = validate_section(key.sub, {}, prefix=f"{name}.{key.name}")
        else:
            out[key.name] = key.default
    return out


# re-export the sentinel under a readable name
Key.REQUIRED = REQUIRED  # type: ignore[attr-defined]
