"""The layout of ``results.h5`` and of a run folder, read from real runs: the source of ``docs/RESULTS.md``.

:func:`layout` walks one run folder: every group and dataset of ``results.h5`` (path, kind, shape, dtype, the
names of its attributes, its ``unit`` and ``doc`` attributes where the writer gave them; a second name of a
dataset, an HDF5 hard link, is an ``alias``) and the other files of the folder.  Numbered parts of names
(``snap/03``, ``layer2``, ``E_layer2_pa``, ``seed1_level0``, ``paraview/pack_0004.vtk``) are folded (``<k>``,
``<i>``, ``*``), so the
layout of a scene does not depend on its sizes.  :func:`results_markdown` writes the tables and
:func:`parse_results_markdown` reads them back (the layout test compares the two on reduced runs).

Meanings and units come from the writers' ``doc`` / ``unit`` attributes first, then from
``workflows.results_meanings`` (the writers' code read once, for the datasets that carry none).
"""
from __future__ import annotations

import re
from pathlib import Path

import h5py

from .results_meanings import meaning_of

__all__ = ["REDUCED", "layout", "results_markdown", "parse_results_markdown", "fold"]

# --set overrides that shrink every built-in scene (grains, steps, cells, output times) without changing which
# datasets it writes: the layout test runs these (tests/unit/test_workflows_results_layout.py)
REDUCED: dict[str, dict] = {
    "biaxial": {"packing": {"grains": 120}, "biaxial": {"cycles": [0.004, 0.002, 0.006], "samples": 20}},
    "blind": {"blind": {"column_grains": 120, "across_diameters": 6.0, "column_seeds": [100, 101], "rve_grains": 60,
                        "rve_seeds": [0, 1], "boundary_grains": 120, "boundary_seeds": [200, 201],
                        "boundary_layer_diameters": 2.0, "stress_levels": 2, "t_end_tc": 0.3,
                        "profile_tv": [0.05, 0.1, 0.3], "records": 20},
              "continuum": {"ny": 10, "n_out": 12}},
    "consolidation": {"packing": {"grains": 100}, "consolidation": {"t_end_tc": 0.3}},
    "consistency": {"packing": {"grains": 100}, "continuum": {"ny": 10},
                    "multiscale": {"t_end_tc": 0.3, "profile_tv": [0.05, 0.1, 0.3]}},
    "cost-accuracy": {"packing": {"grains": 60}, "continuum": {"ny": 5},
                      "cost_accuracy": {"pressure_every": [1], "continuum_ny": [5, 3], "continuum_growth": [2.2],
                                        "parameter_grains": [40], "parameter_seeds": [1]},
                      "multiscale": {"t_end_tc": 0.3, "profile_tv": [0.05, 0.1, 0.3]}},
    "crosscheck": {"packing": {"grains": 100}, "continuum": {"ny": 10}, "multiscale": {
        "spread_seeds": [0], "t_end_tc": 0.3, "profile_tv": [0.05, 0.1, 0.3]}},
    "cryer": {"continuum": {"nrefs": 2, "n_out": 10, "n_steps": 10}},
    "drainage": {"drainage": {"size": 10, "pressure_steps": 20}},
    "fracture-tension": {"packing": {"grains": 100}, "tension": {"steps_per_stage": 100}},
    "gas-invasion": {"packing": {"grains": 150}, "gas": {"steps": 1500}},
    "grain-mandel": {"packing": {"grains": 80}, "grain_mandel": {"consolidation_transits": 30.0, "t_end_tc": 0.3,
                                                               "records": 20, "profiles": 1, "fem_nx": 6}},
    "inflow-outflow": {"packing": {"grains": 100}, "inflow_outflow": {"injection_steps": 60, "rest_steps": 60}},
    "isochoric-pressurization": {"packing": {"grains": 100}, "isochoric": {"steps_per_stage": 200}},
    "layered-bed": {"continuum": {"nx": 2, "ny_per_layer": 4, "n_out": 8}},
    "layered-seafloor": {"seafloor": {"grains": 20, "n_out": 8}},
    "mandel": {"continuum": {"nx": 10, "n_out": 10}},
    "multiscale": {"packing": {"grains": 100}, "continuum": {"ny": 10},
                   "multiscale": {"t_end_tc": 0.3, "profile_tv": [0.05, 0.1, 0.3]}},
    "oedometer": {"packing": {"grains": 150}},
    "pack": {"packing": {"grains": 150}},
    "regime-map": {"regime": {"radii_m": [1e-4, 1e-3], "stresses_pa": [1e3, 1e5], "grains": 40, "steps": 300,
                              "rate_factors": [10.0], "workers": 1}},
    "rve": {"packing": {"grains": 40}, "rve": {"sizes": [], "seeds": [0, 1], "workers": 1}},
    "rve-stress-path": {"packing": {"grains": 60}, "rve": {"seeds": [0, 1], "stress_levels_pa": [5.0e4, 1.0e5],
                                                          "workers": 1}},
    "terzaghi": {"continuum": {"ny": 10, "n_out": 8}},
    "undrained-loading": {"packing": {"grains": 100}, "undrained": {"across_diameters": 8.0, "hold_transits": 4.0,
                                                                    "profiles": 8, "records": 20}},
    "uniaxial-pressurization": {"packing": {"grains": 100}, "uniaxial": {"n_steps": 200}},
    "upscaled-seafloor": {"bed": {"rve_grains": 150, "rve_seeds": [0, 1, 2], "stress_levels": 2,
                                  "min_stress_pa": 2e4, "isotropic_ratio": 0.5},
                          "continuum": {"ny": 12, "n_out": 12, "growth": 1.2}},
}

_FOLD = [(re.compile(r"(?<=/)\d+(?=/|$)"), "<k>"), (re.compile(r"layer\d+"), "layer<i>"),
         (re.compile(r"seed\d+"), "seed<i>"), (re.compile(r"level\d+"), "level<i>")]
_SKIP_FILES = ("report/", "checkpoint.h5")


def fold(name: str) -> str:
    """``name`` with its numbered parts folded: ``snap/03`` -> ``snap/<k>``, ``layer2`` -> ``layer<i>`` (and
    ``seed<i>``, ``level<i>``)."""
    for rx, rep in _FOLD:
        name = rx.sub(rep, name)
    return name


def _attr_text(v) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def layout(out: Path) -> dict:
    """The layout of one run folder: ``{"files": [...], "paths": {path: entry}}`` (module docstring)."""
    out = Path(out)
    files = sorted({re.sub(r"(?<=[_-])\d+(?=[._])", "*", str(p.relative_to(out))) for p in out.rglob("*") if p.is_file()
                    and not str(p.relative_to(out)).startswith(_SKIP_FILES)})
    paths: dict[str, dict] = {}
    with h5py.File(out / "results.h5", "r") as f:
        first: dict[int, str] = {}

        def entry(name, obj, alias_of=None):
            key = fold("/" + name if name else "/")
            e = paths.setdefault(key, {"kind": "group", "attrs": set(), "shape": "", "dtype": "", "unit": "",
                                       "doc": "", "alias_of": ""})
            e["attrs"] |= {fold(a) for a in obj.attrs}
            if isinstance(obj, h5py.Dataset):
                e.update(kind="alias" if alias_of else "dataset", shape=str(tuple(obj.shape)),
                         dtype=str(obj.dtype) if obj.dtype.kind != "O" else "str",
                         unit=_attr_text(obj.attrs.get("unit", "")), doc=_attr_text(obj.attrs.get("doc", "")),
                         alias_of=fold(alias_of) if alias_of else "")

        entry("", f)

        def visit(name, link):
            if not isinstance(link, h5py.HardLink):
                return
            obj = f[name]
            addr = h5py.h5o.get_info(obj.id).addr
            alias_of = first.get(addr) if isinstance(obj, h5py.Dataset) else None
            first.setdefault(addr, "/" + name)
            entry(name, obj, alias_of)

        f.visititems_links(visit)
        job = _attr_text(f.attrs.get("job", ""))
    return {"files": files, "paths": paths, "job": job}


def _row(path: str, e: dict) -> str:
    unit, meaning = e["unit"], e["doc"]
    if e["kind"] == "alias":
        meaning = f"alias of `{e['alias_of']}` (the same dataset)" + (f": {meaning}" if meaning else "")
    if not unit or not meaning:
        u2, m2 = meaning_of(path)
        unit, meaning = unit or u2, meaning or m2
    unit, meaning = unit.replace("|", "\\|"), meaning.replace("|", "\\|")     # a literal | in a table cell
    attrs = ", ".join(f"`{a}`" for a in sorted(e["attrs"] - {"unit", "doc"}))
    return f"| `{path}` | {e['kind']} | {e['shape']} | {e['dtype']} | {unit} | {meaning} | {attrs} |"


def results_markdown(layouts: dict[str, dict], header: str = "") -> str:
    """``docs/RESULTS.md`` from ``{scene: layout}``."""
    lines = [header.rstrip(), ""] if header else []
    for scene in sorted(layouts):
        lay = layouts[scene]
        lines += [f"## `{scene}` (job `{lay['job']}`)", "",
                  "Files: " + ", ".join(f"`{x}`" for x in lay["files"]), "",
                  "| path | kind | shape | dtype | unit | meaning | attributes |", "|---|---|---|---|---|---|---|"]
        lines += [_row(p, lay["paths"][p]) for p in sorted(lay["paths"])]
        lines.append("")
    return "\n".join(lines) + "\n"


_SCENE = re.compile(r"^## `([^`]+)`")
_ROW = re.compile(r"^\| `(/[^`]*)` \| (\w+) \|.*\| ([^|]*) \|$")


def parse_results_markdown(text: str) -> dict[str, dict]:
    """What :func:`results_markdown` wrote, read back: ``{scene: {"files": set, "paths": {path: (kind, attrs)}}}``."""
    out: dict[str, dict] = {}
    cur = None
    for line in text.splitlines():
        m = _SCENE.match(line)
        if m:
            cur = out.setdefault(m.group(1), {"files": set(), "paths": {}})
            continue
        if cur is None:
            continue
        if line.startswith("Files: "):
            cur["files"] = set(re.findall(r"`([^`]+)`", line))
            continue
        m = _ROW.match(line)
        if m:
            cur["paths"][m.group(1)] = (m.group(2), frozenset(re.findall(r"`([^`]+)`", m.group(3))))
    return out


def layout_key(lay: dict) -> dict:
    """A layout in the form :func:`parse_results_markdown` gives (attribute names without unit / doc)."""
    return {"files": set(lay["files"]),
            "paths": {p: (e["kind"], frozenset(e["attrs"] - {"unit", "doc"})) for p, e in lay["paths"].items()}}
