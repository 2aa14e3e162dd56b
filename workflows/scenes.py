"""Scene files: loading, built-in scenes, ``--set`` overrides and resolution against the job's schema.

Resolution turns a raw TOML document into the *resolved scene*: every section the job may read is validated (unknown
keys and out-of-range values are :class:`~workflows.schema.SceneError`), defaults are filled in for the sections
that are present, and ``[run]`` is completed.  Sections that are absent stay absent: their physics is off.
"""
from __future__ import annotations

import copy
import importlib.resources
import json
import tomllib
from pathlib import Path
from typing import Any

from .registry import get_job
from .schema import Key, REQUIRED, SceneError, Section, validate_section

__all__ = ["RUN_SECTION", "DEFAULT_SCENE", "builtin_scenes", "load_scene", "resolve_scene", "apply_overrides",
           "scene_description"]

DEFAULT_SCENE = "blind"

RUN_SECTION = Section(
    "run",
    [
        Key("job", "str", REQUIRED, "which job runs this scene (see `grain2biot scenes`)"),
        Key("name", "str", "run", "a name for the run, used in reports"),
        Key("description", "str", "", "one line shown by `grain2biot scenes`"),
        Key("seed", "int", 0, "random seed for everything stochastic in the run", lo=0),
        Key("report", "bool", True, "write OUT/report/index.html"),
        Key("checkpoint_every_s", "float", 60.0, "wall-clock seconds between checkpoints", unit="s", lo=0.0),
        Key("extends", "str", "", "'' = none; else a built-in scene name or a .toml path (relative: beside this "
            "file) whose sections this scene starts from, key by key overridden by its own"),
    ],
    doc="what runs, and how it is named and seeded",
)


def _scene_dir():
    return importlib.resources.files("workflows") / "scenes"


def builtin_scenes() -> dict[str, str]:
    """Built-in scene name -> one-line description."""
    out = {}
    for entry in sorted(_scene_dir().iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            out[entry.name[:-5]] = data.get("run", {}).get("description", "")
    return out


def scene_description(name: str) -> str:
    return builtin_scenes().get(name, "")


def load_scene(scene: str | Path | None) -> tuple[dict, str]:
    """Raw scene dict and its origin (a path or ``builtin:NAME``).

    ``scene`` is a path to a TOML file, the name of a built-in scene, or None for the default scene.
    """
    raw, origin = _load_one(DEFAULT_SCENE if scene is None else scene)
    return _extended(raw, origin, depth=0), origin


def _extended(raw: dict, origin: str, depth: int) -> dict:
    """``raw`` on top of the scene its ``[run] extends`` names (recursively): sections merged key by key."""
    base_name = raw.get("run", {}).get("extends", "")
    if not base_name:
        return raw
    if depth >= 8:
        raise SceneError("[run] extends", base_name, "a chain of at most 8 scenes without a cycle")
    ref = Path(base_name)
    if ref.suffix == ".toml" and not ref.is_absolute() and not origin.startswith("builtin:"):
        ref = Path(origin).parent / ref
    base, base_origin = _load_one(str(ref) if ref.suffix == ".toml" else base_name)
    base = _extended(base, base_origin, depth + 1)
    merged = copy.deepcopy(base)
    for sec, values in raw.items():
        if isinstance(values, dict):
            merged.setdefault(sec, {}).update(values)
        else:
            merged[sec] = values
    merged["run"].pop("extends", None)
    return merged


def _load_one(scene: str | Path) -> tuple[dict, str]:
    path = Path(scene)
    names = builtin_scenes()
    # a built-in name wins over a folder of that name in the working directory (e.g. a run folder ``blind/``)
    if path.suffix == ".toml" or path.is_file() or (path.exists() and str(scene) not in names):
        if not path.exists():
            raise SceneError("scene", str(scene), "an existing .toml file or a built-in scene name",
                             message=f"scene file {scene!s} does not exist")
        return _read_toml(path), str(path.resolve())
    if str(scene) not in names:
        raise SceneError("scene", str(scene), "a .toml path or one of the built-in scenes: " + ", ".join(names),
                         message=f"no scene file or built-in scene called {scene!r}; built-in scenes: "
                                 + ", ".join(names))
    text = (_scene_dir() / f"{scene}.toml").read_text()
    return tomllib.loads(text), f"builtin:{scene}"


def _read_toml(path: Path) -> dict:
    """A scene file's TOML document; a SceneError naming the file when it is no UTF-8 TOML text."""
    try:
        text = path.read_bytes().decode("utf-8")
    except IsADirectoryError:
        raise SceneError("scene", str(path), "a .toml file", message=f"scene file {path}: is a folder, expected a "
                         ".toml file") from None
    except OSError as exc:
        raise SceneError("scene", str(path), "a readable .toml file",
                         message=f"scene file {path}: cannot be read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise SceneError("scene", str(path), "a UTF-8 TOML text file", message=f"scene file {path}: not a text "
                         f"file (byte {exc.start} is not UTF-8); expected a TOML scene") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError("scene", str(path), "valid TOML", message=f"scene file {path}: not valid TOML: {exc}") \
            from None


def _parse_value(text: str) -> Any:
    """A ``--set`` value: parsed as a TOML value when it can be, else taken as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(raw: dict, overrides: list[str] | dict | None) -> dict:
    """Apply ``section.key=value`` overrides (CLI ``--set``) or a nested dict of overrides."""
    data = copy.deepcopy(raw)
    if not overrides:
        return data
    if isinstance(overrides, dict):
        for sec, values in overrides.items():
            if isinstance(values, dict):
                target = data.setdefault(sec, {})
                for k, v in values.items():
                    target[k] = v
            else:
                data[sec] = values
        return data
    for item in overrides:
        if "=" not in item:
            raise SceneError("--set", item, "SECTION.KEY=VALUE")
        lhs, rhs = item.split("=", 1)
        parts = lhs.strip().split(".")
        if len(parts) < 2:
            raise SceneError("--set", item, "SECTION.KEY=VALUE (with a section)")
        node = data
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise SceneError("--set", item, f"{'.'.join(parts[:-1])} to be a table")
        node[parts[-1]] = _parse_value(rhs.strip())
    return data


def resolve_scene(raw: dict) -> dict:
    """Validate a raw scene against [run] and its job's sections; fill defaults.  Returns a new dict."""
    if "run" not in raw:
        raise SceneError("[run] job", None, "a [run] section with job = ...",
                         message="scene has no [run] section: add [run] with job = \"...\"")
    run = validate_section(RUN_SECTION, raw["run"])
    job = get_job(run["job"])
    sections = {s.name: s for s in job.sections}
    resolved = {"run": run}
    for name, value in raw.items():
        if name == "run":
            continue
        if name not in sections:
            raise SceneError(f"[{name}]", "...", f"a section of job {job.name!r}: " + ", ".join(sorted(sections)),
                             message=f"scene section [{name}] is not used by job {job.name!r}; its sections are: "
                                     + ", ".join(sorted(sections)))
        resolved[name] = validate_section(sections[name], value)
    for name in job.required:
        if name not in resolved:
            # a required section may be given empty: defaults fill it
            resolved[name] = validate_section(sections[name], {})
    return resolved


def to_json(resolved: dict) -> str:
    return json.dumps(resolved, indent=2, sort_keys=True, default=str)
