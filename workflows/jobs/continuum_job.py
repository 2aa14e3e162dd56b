"""Job ``continuum``: Biot consolidation on scikit-fem (Terzaghi, Mandel, Cryer, layered bed, custom mesh).

Scene section ``[continuum]`` (all SI):

- ``problem``: ``terzaghi`` (1D column, drained loaded top), ``mandel`` (quarter slab, rigid plates, drained
  sides), ``cryer`` (3D octant of a sphere under confining load, drained surface), ``layered-bed`` (stacked
  layers of contrasting stiffness and permeability under a surface load, drained top), ``custom`` (a mesh file
  with ``[[continuum.bcs]]`` tables).
- geometry: ``height_m``, ``width_m`` (column / bed), ``a_m``, ``b_m`` (Mandel half-width / half-height),
  ``radius_m`` (Cryer); resolution ``nx``, ``ny``, ``ny_per_layer``, ``nrefs`` (sphere refinements), ``grading``.
- time: ``scheme`` (bdf2 | backward-euler), ``t_end_s`` (0 = a multiple ``t_end_tc`` of the consolidation time
  L^2/c), ``n_out`` output times geometrically spaced from ``t_first_tc`` t_end, or linearly
  (``output_spacing``), or explicit ``output_times_s``; ``first_step`` (the solver's early-time cure),
  ``dt0_s``, ``growth``, ``dt_max_tc`` (step cap in units of L^2/c; needed for layered beds, where the
  solver's default cap from the volume-mean c is set by the fast layers), ``n_steps``, ``linear_solver``.
- load: ``load_pa`` (compressive, > 0; Mandel: the plate force per unit length is ``load_pa * a_m``).
- material: ``bulk_modulus_pa`` (the drained bulk modulus of the solver's law: K2D = lam + G in 2D plane strain,
  K3D = lam + 2G/3 in 3D, the same meaning as ``K_pa`` in results.h5), ``shear_modulus_pa``, ``biot_alpha``,
  ``biot_modulus_pa``, ``permeability_m2``, ``viscosity_pa_s``, ``allow_textbook``; or
  ``material = "upscaled:PATH/results.h5"`` (reads the ``/upscaling`` attributes ``K_pa``, ``G_pa``, ``alpha``,
  ``M_pa``, ``permeability_m2``, ``viscosity`` of an upscaling run).  ``[[continuum.layers]]`` tables (bottom up)
  give per-layer ``thickness_m`` and material keys for ``layered-bed``.

Writes ``/continuum/time_s, points, pressure, displacement``, ``/continuum/cells``,
``/continuum/material/<region>`` attributes, the analytic solution under ``/continuum/analytic`` (Terzaghi
series, Mandel series from :mod:`continuum.analytic`, Cryer from :mod:`continuum.analytic_cryer`), the fluid
volume balance (layered bed), ``/checks/<name>`` and ``OUT/continuum.xdmf``.

Checks and their sources: Terzaghi relative L2 pressure error over the output times (accuracy target: <= 1e-3 at
T = 0.01..1 for the verification mesh; the scene's coarse mesh is held to ``check_tolerance``), Mandel
centre-pressure peak vs the exact peak, Cryer centre-pressure overshoot vs the exact one (target: within 2 %),
layered bed: volume balance (target: 1e-8 relative), the pressure within its physical bounds 0 <= p <= eta q
(1D maximum principle; target: 2 %), and the late-time settlement against the drained 1D oedometer settlement
``sum_i q h_i / (lam_i + 2 G_i)`` (exact for laterally confined layers at t -> oo).
"""
from __future__ import annotations

import logging
import math
from pathlib import Path

import h5py
import numpy as np

from workflows.jobs._continuum_checks import consistent_material, mesh_file
from workflows.report import pyplot
from workflows.schema import Key, REQUIRED, Section

log = logging.getLogger(__name__)

PROBLEMS = ("terzaghi", "mandel", "cryer", "layered-bed", "custom")
MESHES = ("auto", "column", "mandel-slab", "sphere-octant", "layered-bed")
MESH_SUFFIXES = (".msh", ".vtk", ".vtu", ".xdmf", ".med", ".mesh", ".inp")


def _mesh_check(v):
    if v in MESHES or v.lower().endswith(MESH_SUFFIXES):
        return None
    return "one of " + ", ".join(repr(m) for m in MESHES) + " or a mesh file path (" + ", ".join(MESH_SUFFIXES) + ")"


def _material_check(v):
    if v == "" or v.startswith("upscaled:"):
        return None
    return "'' (use the material keys) or 'upscaled:PATH/results.h5'"


_POS = dict(lo=0.0, lo_open=True)

MATERIAL_KEYS = [
    Key("bulk_modulus_pa", "float", 4.0e8, "drained bulk modulus of the solver's law (K2D = lam + G in 2D, "
        "K3D = lam + 2G/3 in 3D)", unit="Pa", **_POS),
    Key("shear_modulus_pa", "float", 2.0e8, "drained shear modulus", unit="Pa", **_POS),
    Key("biot_alpha", "float", 1.0, "Biot coefficient", unit="-", lo=0.0, lo_open=True, hi=1.0),
    Key("biot_modulus_pa", "float", 2.2e9 / 0.4, "Biot modulus M (1/M = storage)", unit="Pa", **_POS),
    Key("permeability_m2", "float", 1e-12, "intrinsic permeability", unit="m^2", **_POS),
    Key("viscosity_pa_s", "float", 1e-3, "fluid viscosity", unit="Pa s", **_POS),
]

LAYER = Section("continuum.layers", [Key("name", "str", "", "layer name (default layer<i>)"),
                                     Key("thickness_m", "float", REQUIRED, "layer thickness", unit="m", **_POS),
                                     Key("ny", "int", 0, "cells across the layer (0 = ny_per_layer)", lo=0),
                                     *MATERIAL_KEYS], doc="one layer of a layered bed, bottom up")

BC = Section("continuum.bcs", [
    Key("kind", "str", REQUIRED, "boundary condition kind",
        choices=("displacement", "traction", "drained", "flux", "rigid-plate")),
    Key("tag", "str", REQUIRED, "boundary tag (gmsh physical group name)"),
    Key("component", "str", "all", "displacement component", choices=("x", "y", "z", "all")),
    Key("value", "float", 0.0, "displacement (m), normal traction (Pa, tension > 0), pressure (Pa), outward flux "
        "(m/s) or plate force (N/m in 2D, N in 3D)"),
], doc="a boundary condition of a custom problem")

CONTINUUM = Section("continuum", [
    Key("problem", "str", "layered-bed", "which problem", choices=PROBLEMS),
    Key("mesh", "str", "auto", "mesh generator or a mesh file", check=_mesh_check),
    Key("height_m", "float", 10.0, "column / bed height", unit="m", **_POS),
    Key("width_m", "float", 1.0, "column / bed width", unit="m", **_POS),
    Key("a_m", "float", 1.0, "Mandel slab half-width", unit="m", **_POS),
    Key("b_m", "float", 0.1, "Mandel slab half-height", unit="m", **_POS),
    Key("radius_m", "float", 1.0, "Cryer sphere radius", unit="m", **_POS),
    Key("nx", "int", 2, "cells across (x)", lo=1, hi=4096),
    Key("ny", "int", 40, "cells along y", lo=1, hi=4096),
    Key("ny_per_layer", "int", 8, "cells across each layer of a layered bed", lo=1, hi=4096),
    Key("nrefs", "int", 3, "refinements of the Cryer octant (8^nrefs tets)", lo=0, hi=5),
    Key("grading", "float", 1.0, "mesh grading towards the drained face (first/last cell size)", unit="-",
        lo=1.0, hi=1000.0),
    Key("scheme", "str", "bdf2", "time scheme", choices=("bdf2", "backward-euler")),
    Key("t_end_s", "float", 0.0, "end time (0 = t_end_tc consolidation times)", unit="s", lo=0.0),
    Key("t_end_tc", "float", 1.0, "end time in units of L^2/c when t_end_s = 0", unit="-", **_POS),
    Key("t_first_tc", "float", 1e-3, "first output time in units of the end time", unit="-", lo=0.0,
        lo_open=True, hi=1.0),
    Key("n_out", "int", 20, "number of output times (geometric)", lo=1, hi=10000),
    Key("output_spacing", "str", "geometric", "spacing of the n_out output times", choices=("geometric", "linear")),
    Key("first_step", "str", "auto", "early-time cure of the solver: 'auto' (stabilise small steps at drained "
        "boundaries) or 'plain'", choices=("auto", "plain")),
    Key("output_times_s", "floats", [], "explicit output times (overrides n_out)", unit="s", lo=0.0, lo_open=True),
    Key("dt0_s", "float", 0.0, "first step (0 = solver default)", unit="s", lo=0.0),
    Key("growth", "float", 1.2, "geometric step growth factor", unit="-", lo=1.0, hi=10.0),
    Key("dt_max_tc", "float", 0.0, "cap of the growing steps in units of L^2/c (0 = the solver's default)",
        unit="-", lo=0.0),
    Key("n_steps", "int", 0, "number of uniform steps (0 = graded steps)", lo=0),
    Key("linear_solver", "str", "auto", "linear solver", choices=("auto", "direct", "iterative")),
    Key("load_pa", "float", 1.0e5, "applied compressive load", unit="Pa", **_POS),
    *MATERIAL_KEYS,
    Key("material", "str", "", "'' or 'upscaled:PATH/results.h5' (a file with /upscaling/tables runs the "
        "stress-dependent column, continuum.consolidate_column)", check=_material_check),
    Key("self_weight", "bool", True, "stress tables: start from the geostatic state of the buoyant self-weight"),
    Key("grain_density_kg_m3", "float", 2650.0, "stress tables: grain density for the buoyant unit weight",
        unit="kg/m^3", lo=1000.0, lo_open=True),
    Key("allow_textbook", "bool", False, "admit published textbook sets that fail the consistency check"),
    Key("check_tolerance", "float", 0.0, "tolerance of the main analytic check (0 = the problem's default)",
        unit="-", lo=0.0),
    Key("layers", "table-list", [], "layers of a layered bed, bottom up", sub=LAYER),
    Key("bcs", "table-list", [], "boundary conditions of a custom problem", sub=BC),
], doc="Biot consolidation (scikit-fem P2-P1)")

SECTIONS = [CONTINUUM]
REQUIRED = ("continuum",)

DEFAULT_TOL = {"terzaghi": 1e-3, "mandel": 5e-3, "cryer": 2e-2, "layered-bed": 1e-8, "custom": 0.0}


# ------------------------------------------------------------------------------------------------- materials
def read_upscaled(path, dim: int, allow_textbook=False):
    """BiotMaterial from an upscaling run's ``/upscaling`` attributes (K_pa, G_pa, alpha, M_pa,
    permeability_m2, viscosity); K_pa is the drained bulk modulus of the solver's law (K2D in 2D)."""
    from continuum import BiotMaterial

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"[continuum] material = 'upscaled:{path}': no such file (expected an upscaling run's "
                         f"results.h5)")
    with h5py.File(path, "r") as f:
        if "upscaling" not in f:
            raise ValueError(f"[continuum] material = 'upscaled:{path}': the file has no /upscaling group")
        a = f["upscaling"].attrs
        need = ("K_pa", "G_pa", "alpha", "M_pa", "permeability_m2")
        missing = [k for k in need if k not in a]
        if missing:
            raise ValueError(f"[continuum] material = 'upscaled:{path}': /upscaling lacks attributes {missing}")
        visc = float(a["viscosity"]) if "viscosity" in a else float(a.get("viscosity_pa_s", 1e-3))
        tensor = np.ndim(a["permeability_m2"]) == 2
    if tensor:
        # an `rve` run: its 2x2 permeability and measured alpha go through the upscaling hand-over rules
        # (scalar k = trace/2; alpha within 1 % above 1 is rigid-grain noise and passed as 1)
        from upscaling.properties import EffectiveProperties

        kw = EffectiveProperties.from_results(path).to_continuum_material()
        if dim != kw.pop("dim", 2):
            raise ValueError(f"[continuum] material = 'upscaled:{path}': upscaled 2D (plane-strain) moduli cannot "
                             f"be used on a {dim}D mesh")
        return BiotMaterial.from_moduli(**kw, allow_textbook=allow_textbook)
    with h5py.File(path, "r") as f:
        a = f["upscaling"].attrs
        return BiotMaterial.from_moduli(float(a["K_pa"]), float(a["G_pa"]), alpha=float(a["alpha"]),
                                        M=float(a["M_pa"]), permeability=float(a["permeability_m2"]),
                                        viscosity=visc, dim=dim, allow_textbook=allow_textbook)


def _material(keys: dict, dim: int, allow_textbook: bool, origin: str = "", where: str = "[continuum]"):
    from continuum import BiotMaterial

    spec = keys.get("material", "")
    if spec:
        p = Path(spec[len("upscaled:"):])
        if not p.is_absolute() and not p.exists() and origin and not origin.startswith("builtin:"):
            p = Path(origin).parent / p
        return read_upscaled(p, dim, allow_textbook)
    mat = BiotMaterial.from_moduli(keys["bulk_modulus_pa"], keys["shear_modulus_pa"], alpha=keys["biot_alpha"],
                                   M=keys["biot_modulus_pa"], permeability=keys["permeability_m2"],
                                   viscosity=keys["viscosity_pa_s"], dim=dim, allow_textbook=allow_textbook,
                                   check=False)
    return consistent_material(mat, keys, where, allow_textbook)


_MESH_OF = {"terzaghi": ("auto", "column"), "mandel": ("auto", "mandel-slab"), "cryer": ("auto", "sphere-octant"),
            "layered-bed": ("auto", "layered-bed")}


def validate(scene: dict) -> None:
    """What ``build`` needs before the first step: the mesh fits the problem (a custom mesh file exists and
    reads), layers are given, every material passes the consistency check (``grain2biot check`` and ``run``)."""
    from workflows.schema import SceneError

    cfg = scene["continuum"]
    origin = scene["run"].get("origin", "")
    kind, tb = cfg["problem"], cfg["allow_textbook"]
    if kind in _MESH_OF and cfg["mesh"] not in _MESH_OF[kind]:
        raise SceneError("[continuum] mesh", cfg["mesh"], f"{' or '.join(map(repr, _MESH_OF[kind]))} for problem "
                         f"{kind!r}")
    if kind == "layered-bed":
        if not cfg["layers"]:
            raise SceneError("[continuum] layers", [], "at least one [[continuum.layers]] table for problem "
                             "'layered-bed'")
        for i, ly in enumerate(cfg["layers"]):
            _material(ly, 2, tb, origin, where=f"[continuum.layers[{i}]]")
    elif kind == "custom":
        if cfg["mesh"] in MESHES:
            raise SceneError("[continuum] mesh", cfg["mesh"], "a mesh file path for problem 'custom'")
        from continuum import meshes

        _material(cfg, meshes.from_meshio(mesh_file(cfg, origin)).dim, tb, origin)
    elif tables_path(cfg, origin) is not None:   # stress tables: read (and so checked) by continuum.StressTable
        from continuum import StressTable

        if kind != "terzaghi":
            raise SceneError("[continuum] problem", kind, "'terzaghi' (the column) for a material file with "
                             "/upscaling/tables")
        StressTable.from_results(tables_path(cfg, origin))
    else:
        _material(cfg, 3 if kind == "cryer" else 2, tb, origin)


# ------------------------------------------------------------------------------------------------- problems
def build(cfg: dict, origin: str = ""):
    """(problem, info) for the resolved [continuum] section; info holds what the analytic comparison needs."""
    from continuum import (BiotProblem, Displacement, Drained, Flux, RigidPlate, Traction, meshes)

    kind = cfg["problem"]
    q = cfg["load_pa"]
    tb = cfg["allow_textbook"]
    info = {"problem": kind, "load_pa": q}
    mesh_kind = cfg["mesh"]
    if kind == "terzaghi":
        if mesh_kind not in ("auto", "column"):
            raise ValueError(f"[continuum] mesh = {mesh_kind!r}: problem 'terzaghi' needs 'auto' or 'column'")
        mesh = meshes.column(cfg["height_m"], width=cfg["width_m"], nx=cfg["nx"], ny=cfg["ny"],
                             grading=cfg["grading"])
        mat = _material(cfg, 2, tb, origin)
        bcs = [Displacement("bottom", 1, 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
               Traction("top", normal=-q), Drained("top", 0.0)]
        materials = {"all": mat}
        info.update(L=cfg["height_m"], c=mat.c)
    elif kind == "mandel":
        if mesh_kind not in ("auto", "mandel-slab"):
            raise ValueError(f"[continuum] mesh = {mesh_kind!r}: problem 'mandel' needs 'auto' or 'mandel-slab'")
        mesh = meshes.mandel_slab(cfg["a_m"], cfg["b_m"], nx=cfg["nx"], ny=cfg["ny"], grading=cfg["grading"])
        mat = _material(cfg, 2, tb, origin)
        force = q * cfg["a_m"]  # plate force on the quarter (per unit length): 2F = 2 q a on the full slab
        bcs = [Displacement("left", 0, 0.0), Displacement("bottom", 1, 0.0), Drained("right", 0.0),
               RigidPlate("top", force=-force, component=1)]
        materials = {"all": mat}
        info.update(L=cfg["a_m"], c=mat.c, force=force)
    elif kind == "cryer":
        if mesh_kind not in ("auto", "sphere-octant"):
            raise ValueError(f"[continuum] mesh = {mesh_kind!r}: problem 'cryer' needs 'auto' or 'sphere-octant'")
        from continuum.analytic_cryer import sphere_octant

        mesh = sphere_octant(cfg["radius_m"], cfg["nrefs"])
        mat = _material(cfg, 3, tb, origin)
        bcs = [Displacement("x0", 0, 0.0), Displacement("y0", 1, 0.0), Displacement("z0", 2, 0.0),
               Traction("outer", normal=-q), Drained("outer", 0.0)]
        materials = {"all": mat}
        info.update(L=cfg["radius_m"], c=mat.c)
    elif kind == "layered-bed":
        if mesh_kind not in ("auto", "layered-bed"):
            raise ValueError(f"[continuum] mesh = {mesh_kind!r}: problem 'layered-bed' needs 'auto' or 'layered-bed'")
        layers = cfg["layers"]
        if not layers:
            raise ValueError("[continuum] layers = []: problem 'layered-bed' needs at least one "
                             "[[continuum.layers]] table")
        th = [ly["thickness_m"] for ly in layers]
        nys = [ly["ny"] or cfg["ny_per_layer"] for ly in layers]
        mesh = meshes.layered_bed(cfg["width_m"], th, nx=cfg["nx"], ny_per_layer=nys)
        materials, names = {}, []
        for i, ly in enumerate(layers):
            materials[f"layer{i}"] = _material(ly, 2, tb, origin, where=f"[continuum.layers[{i}]]")
            names.append(ly["name"] or f"layer{i}")
        bcs = [Displacement("bottom", 1, 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
               Traction("top", normal=-q), Drained("top", 0.0)]
        # the slowest layer sets the time scale: t_c = (sum h_i / sqrt(c_i))^2 (series diffusion times)
        tc = sum(h / math.sqrt(m.c) for h, m in zip(th, materials.values())) ** 2
        info.update(L=sum(th), c=sum(th) ** 2 / tc, thicknesses=th, names=names)
        mat = None
    else:  # custom
        if mesh_kind in MESHES:
            raise ValueError(f"[continuum] mesh = {mesh_kind!r}: problem 'custom' needs a mesh file path")
        mesh = meshes.from_meshio(mesh_file(cfg, origin))
        mat = _material(cfg, mesh.dim, tb, origin)
        materials = {"all": mat}
        comp = {"x": 0, "y": 1, "z": 2, "all": "all"}
        bcs = []
        for b in cfg["bcs"]:
            k, tag, v = b["kind"], b["tag"], b["value"]
            if k == "displacement":
                bcs.append(Displacement(tag, comp[b["component"]], v))
            elif k == "traction":
                bcs.append(Traction(tag, normal=v))
            elif k == "drained":
                bcs.append(Drained(tag, v))
            elif k == "flux":
                bcs.append(Flux(tag, v))
            else:
                bcs.append(RigidPlate(tag, force=v, component=1 if b["component"] in ("all", "y") else
                                      comp[b["component"]]))
        ext = np.ptp(mesh.mesh.p, axis=1).max()
        info.update(L=float(ext), c=mat.c)
    return BiotProblem(mesh, materials=materials, bcs=bcs), info


def output_times(cfg: dict, info: dict) -> np.ndarray:
    if cfg["output_times_s"]:
        return np.unique(np.asarray(cfg["output_times_s"], float))
    t_end = cfg["t_end_s"] or cfg["t_end_tc"] * info["L"] ** 2 / info["c"]
    if cfg["n_out"] == 1:
        return np.array([t_end])
    if cfg["output_spacing"] == "linear":
        return np.linspace(0.0, t_end, cfg["n_out"] + 1)[1:]
    return np.geomspace(cfg["t_first_tc"] * t_end, t_end, cfg["n_out"])


# ------------------------------------------------------------------------------------------------- analytic
def _analytic(ctx, sol, info, problem, cfg):
    """Write the analytic solution and the checks; returns nothing."""
    store = ctx.results
    kind = info["problem"]
    tol = cfg["check_tolerance"] or DEFAULT_TOL[kind]
    t = np.asarray(sol.times, float)
    pts = np.asarray(sol.points)
    q = info["load_pa"]
    if kind == "terzaghi":
        from continuum import analytic

        mat = next(iter(problem.materials.values()))
        h = cfg["height_m"]
        pa = np.array([analytic.terzaghi_pressure(pts[:, 1], ti, mat, q, h) for ti in t])
        store.put("/continuum/analytic/pressure", pa, unit="Pa", source="Terzaghi series (continuum.analytic)")
        err_t = np.linalg.norm(sol.pressure - pa, axis=1) / np.maximum(np.linalg.norm(pa, axis=1), 1e-300)
        Tv = mat.c * t / h**2
        sel = (Tv >= 0.01 - 1e-12) & (Tv <= 1.0 + 1e-12)
        err = float(np.max(err_t[sel])) if np.any(sel) else float(np.max(err_t))
        store.put("/continuum/analytic/pressure_rel_l2", err_t)
        top = np.isclose(pts[:, 1], h)
        settle = -sol.displacement[:, top, 1].mean(axis=1)
        sa = np.asarray(analytic.terzaghi_settlement(t, mat, q, h), float)
        store.put("/continuum/settlement_m", settle, unit="m")
        store.put("/continuum/analytic/settlement_m", sa, unit="m")
        store.check("terzaghi_pressure_rel_l2", err, tol, err <= tol,
                    "max over output times with 0.01 <= Tv <= 1 of ||p - p_exact|| / ||p_exact||", comparison="<=")
        serr = float(np.max(np.abs(settle - sa)) / abs(sa[-1]))
        store.check("terzaghi_settlement_rel", serr, max(tol, 1e-3), serr <= max(tol, 1e-3),
                    "max |s - s_exact| / s_exact(t_end)", comparison="<=")
    elif kind == "mandel":
        from continuum import analytic

        mat = next(iter(problem.materials.values()))
        a = cfg["a_m"]
        centre = int(np.argmin(np.linalg.norm(pts, axis=1)))
        pc = sol.pressure[:, centre]
        store.put("/continuum/centre_pressure", pc, unit="Pa")
        F = info["force"]
        roots = analytic.mandel_roots(mat, 200)
        pa = np.array([analytic.mandel_pressure(pts[:, 0], ti, mat, F, a, roots=roots) for ti in t])
        store.put("/continuum/analytic/pressure", pa, unit="Pa", source="Mandel series (continuum.analytic)")
        ta = np.geomspace(t[0], t[-1], 400)
        store.put("/continuum/analytic/curve_time_s", ta, unit="s")
        store.put("/continuum/analytic/curve_centre_pressure",
                  np.array([float(analytic.mandel_pressure(0.0, ti, mat, F, a, roots=roots)) for ti in ta]), unit="Pa")
        t_pk, p_pk = analytic.mandel_peak(mat, F, a)
        store.attrs("/continuum/analytic", peak_time_s=t_pk, peak_pressure_pa=p_pk)
        i = int(np.argmax(pc))
        err = abs(pc[i] - p_pk) / p_pk
        store.check("mandel_centre_peak_rel", err, tol, err <= tol,
                    f"max over output times of the centre pressure vs exact peak {p_pk:.6g} Pa at {t_pk:.4g} s "
                    "(output times must resolve the peak)", comparison="<=")
    elif kind == "cryer":
        from continuum.analytic_cryer import CryerSolution

        mat = next(iter(problem.materials.values()))
        an = CryerSolution.from_material(mat, radius=cfg["radius_m"], load=q)
        centre = int(np.argmin(np.linalg.norm(pts, axis=1)))
        pc = sol.pressure[:, centre]
        store.put("/continuum/centre_pressure", pc, unit="Pa")
        store.put("/continuum/analytic/centre_pressure", an.centre_pressure(t), unit="Pa",
                  source="Cryer (continuum.analytic_cryer)")
        ta = np.geomspace(t[0], t[-1], 400)
        store.put("/continuum/analytic/curve_time_s", ta, unit="s")
        store.put("/continuum/analytic/curve_centre_pressure", an.centre_pressure(ta), unit="Pa")
        t_pk, p_pk = an.peak()
        store.attrs("/continuum/analytic", peak_time_s=t_pk, peak_pressure_pa=p_pk, p0_pa=an.p0,
                    overshoot_ratio=p_pk / an.p0)
        ratio_num = float(pc.max() / an.p0)
        err = abs(pc.max() - p_pk) / p_pk
        store.check("cryer_centre_overshoot_rel", err, tol, err <= tol,
                    f"numerical peak/B q = {ratio_num:.4f} vs exact {p_pk / an.p0:.4f}", comparison="<=")
    elif kind == "layered-bed":
        th = info["thicknesses"]
        Kv = [m.constrained_modulus for m in problem.materials.values()]
        Kvu = [m.constrained_modulus + m.alpha**2 * m.M for m in problem.materials.values()]
        s_drained = sum(q * h / k for h, k in zip(th, Kv))
        s_undrained = sum(q * h / k for h, k in zip(th, Kvu))
        H = sum(th)
        top = np.isclose(pts[:, 1], H)
        settle = -sol.displacement[:, top, 1].mean(axis=1)
        store.put("/continuum/settlement_m", settle, unit="m")
        store.attrs("/continuum/analytic", settlement_drained_m=s_drained, settlement_undrained_m=s_undrained,
                    source="1D oedometer: sum q h_i / (lam_i + 2 G_i) (drained), with lam_u (undrained)")
        vb = _volume_balance(sol)
        if vb is not None:
            store.put("/continuum/volume_balance/residual_rel", vb["residual_rel"])
            for k in ("t", "dt", "storage_change", "inflow_flux", "inflow_drained", "residual"):
                if k in vb:
                    store.put(f"/continuum/volume_balance/{k}", vb[k],
                              unit="s" if k in ("t", "dt") else "m^3 (per m thickness in 2D)")
            step = float(np.max(np.abs(vb["residual_rel"])))
            if "cumulative_relative" in vb:
                store.put("/continuum/volume_balance/cumulative_relative", vb["cumulative_relative"])
                # the closure target (same measure as tests/verification/test_continuum_hardcases.py):
                # |storage change - volume in through the boundaries| summed over the run / total volume moved
                err = float(np.max(vb["cumulative_relative"]))
                store.check("layered_volume_balance_rel", err, tol, err <= tol,
                            "max over time of |sum of (storage change - boundary inflow)| / total volume moved; "
                            f"worst single step relative to the largest step volume: {step:.3g}", comparison="<=")
            else:
                store.check("layered_volume_balance_rel", step, tol, step <= tol,
                            "worst step of |storage change - boundary inflow| / largest step volume", comparison="<=")
        # physical bounds (maximum principle of 1D consolidation: the pressure never exceeds its undrained value
        # eta_i q, eta = alpha M / (lam + 2G + alpha^2 M), and never goes negative); the target is 2 %
        p0 = max(m.loading_efficiency for m in problem.materials.values()) * q
        over = float(max(np.max(sol.pressure) / p0 - 1.0, -np.min(sol.pressure) / p0, 0.0))
        store.check("layered_pressure_within_bounds", over, 0.02, over <= 0.02,
                    f"max(p/p0 - 1, -p/p0) over all vertices and output times, p0 = {p0:.6g} Pa", comparison="<=")
        # settlement between the undrained and drained bounds, and close to drained at the end when t_end >> t_c
        frac = (settle[-1] - s_undrained) / (s_drained - s_undrained)
        store.check("layered_settlement_consolidation", float(frac), 0.05, bool(0.95 <= frac <= 1.0 + 1e-3),
                    "degree of consolidation (s - s_u)/(s_d - s_u) at t_end; expected within 5 % of 1 "
                    "when t_end >= 2 t_c", comparison=(0.95, 1.0 + 1e-3))


def _volume_balance(sol):
    """The solver's fluid volume balance (sol.volume_balance or stats), normalised; None if not provided."""
    vb = getattr(sol, "volume_balance", None)
    if vb is None:
        vb = sol.stats.get("volume_balance") if isinstance(sol.stats, dict) else None
    if vb is None:
        return None
    if isinstance(vb, dict):
        if not vb:
            return None
        out = {k: np.asarray(v, float) for k, v in vb.items() if np.ndim(v) <= 1 and k != "residual_rel"}
        if "relative" in vb:  # continuum.timestepping: |storage rate - inflow| / scale per step
            out["residual_rel"] = np.atleast_1d(np.asarray(vb["relative"], float))
        elif "residual_rel" in vb:
            out["residual_rel"] = np.atleast_1d(np.asarray(vb["residual_rel"], float))
        elif "residual" in vb:
            scale = max(np.max(np.abs(out.get("storage_m3", 1.0))), 1e-300)
            out["residual_rel"] = np.atleast_1d(np.asarray(vb["residual"], float)) / scale
        else:
            return None
        return out
    arr = np.atleast_1d(np.asarray(vb, float))
    return {"residual_rel": arr}


# ------------------------------------------------------------------------------------------------- run
def tables_path(cfg: dict, origin: str = ""):
    """The results.h5 of ``material = 'upscaled:PATH'`` when it holds stress tables (/upscaling/tables)."""
    spec = cfg.get("material", "")
    if not spec:
        return None
    p = Path(spec[len("upscaled:"):])
    if not p.is_absolute() and not p.exists() and origin and not origin.startswith("builtin:"):
        p = Path(origin).parent / p
    if p.is_file():
        with h5py.File(p, "r") as f:
            if "upscaling/tables" in f:
                return p
    return None


def run(ctx) -> None:
    from continuum import solve

    cfg = ctx.scene["continuum"]
    origin = ctx.scene["run"].get("origin", "")
    tables = tables_path(cfg, origin)
    if tables is not None:   # stress-dependent tables: the nonlinear column (workflows.jobs.continuum_tables)
        from workflows.jobs.continuum_tables import run_tables
        return run_tables(ctx, cfg, tables)
    problem, info = build(cfg, origin)
    times = output_times(cfg, info)
    kw = dict(times=times, scheme=cfg["scheme"], growth=cfg["growth"], linear_solver=cfg["linear_solver"],
              first_step=cfg["first_step"])
    if cfg["dt0_s"] > 0:
        kw["dt0"] = cfg["dt0_s"]
    if cfg["n_steps"] > 0:
        kw["n_steps"] = cfg["n_steps"]
    if cfg["dt_max_tc"] > 0:
        kw["dt_max"] = cfg["dt_max_tc"] * info["L"] ** 2 / info["c"]
    log.info("continuum: %s, %d output times up to %.4g s", info["problem"], len(times), times[-1])
    import inspect

    if "progress" in inspect.signature(solve).parameters:  # a solver that reports its steps: show a bar
        bar = ctx.progress(range(len(times)), total=len(times), desc=f"continuum {info['problem']}")
        sol = solve(problem, progress=lambda *a: _advance(bar), **kw)
    else:
        sol = solve(problem, **kw)
    store = ctx.results
    mesh = problem.mesh
    store.put("/continuum/time_s", np.asarray(sol.times, float), unit="s")
    store.put("/continuum/points", np.asarray(sol.points, float), unit="m")
    store.put("/continuum/pressure", np.asarray(sol.pressure, float), unit="Pa")
    store.put("/continuum/displacement", np.asarray(sol.displacement, float), unit="m")
    store.put("/continuum/cells", np.asarray(mesh.mesh.t.T, np.int64), cell_type="triangle" if mesh.dim == 2
              else "tetra")
    region_of = np.zeros(mesh.mesh.nelements, np.int64)
    for i, name in enumerate(problem.region_names):
        if name != "all":
            region_of[mesh.regions[name]] = i
    store.put("/continuum/cell_region", region_of, names=list(problem.region_names))
    stats = {k: v for k, v in dict(sol.stats).items() if np.isscalar(v) or isinstance(v, str)}
    stats.update(problem=info["problem"], dim=mesh.dim, scheme=cfg["scheme"])
    store.attrs("/continuum", **stats)
    for name, mat in problem.materials.items():
        store.attrs(f"/continuum/material/{name}", **mat.as_attrs())
        if info.get("names") and name.startswith("layer"):
            store.attrs(f"/continuum/material/{name}", layer_name=info["names"][int(name[5:])])
    _analytic(ctx, sol, info, problem, cfg)
    _write_xdmf(ctx, sol, mesh)
    store.flush()


def _advance(bar):
    try:
        next(bar)
    except StopIteration:
        pass


def _write_xdmf(ctx, sol, mesh):
    pts = np.asarray(sol.points, float)
    dim = pts.shape[1]
    pts3 = np.hstack([pts, np.zeros((len(pts), 3 - dim))]) if dim < 3 else pts
    cells = [("triangle" if dim == 2 else "tetra", np.asarray(mesh.mesh.t.T, np.int64))]
    with ctx.xdmf("continuum") as w:
        w.write_points_cells(pts3, cells)
        for i, t in enumerate(sol.times):
            u = np.asarray(sol.displacement[i], float)
            u3 = np.hstack([u, np.zeros((len(u), 3 - dim))]) if dim < 3 else u
            w.write_data(float(t), point_data={"pressure": np.asarray(sol.pressure[i], float), "displacement": u3})


# ------------------------------------------------------------------------------------------------- report
def report(h5: h5py.File, rep) -> None:
    plt = pyplot()

    if "continuum" not in h5:
        rep.section("Continuum", "no /continuum group in results.h5")
        return
    g = h5["continuum"]
    kind = g.attrs.get("problem", "")
    kind = kind.decode() if isinstance(kind, bytes) else str(kind)
    t = g["time_s"][()]
    pts = g["points"][()]
    p = g["pressure"][()]
    u = g["displacement"][()]
    rep.section(f"Continuum: {kind}", f"{len(t)} output times from {t[0]:.4g} s to {t[-1]:.4g} s; "
                f"{pts.shape[0]} vertices, dim {pts.shape[1]}; scheme {g.attrs.get('scheme', '?')}")
    rows = [[name] + [float(grp.attrs[k]) for k in ("K_pa", "G_pa", "lambda_pa", "alpha", "M_pa",
                                                     "permeability_m2", "viscosity_pa_s")]
            for name, grp in g["material"].items()]
    rep.table("Materials", ["region", "K Pa", "G Pa", "lambda Pa", "alpha", "M Pa", "k m^2", "mu Pa s"], rows)
    an = g.get("analytic")
    sel = np.unique(np.linspace(0, len(t) - 1, min(6, len(t))).astype(int))
    if kind in ("terzaghi", "layered-bed"):
        # pressure profiles along the centre line x = mid
        xs = pts[:, 0]
        xm = xs[np.argmin(np.abs(xs - 0.5 * (xs.min() + xs.max())))]
        line = np.isclose(xs, xm)
        order = np.argsort(pts[line, 1])
        z = pts[line, 1][order]
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for k, i in enumerate(sel):
            ax.plot(p[i, line][order], z, "o", ms=3, color=f"C{k}", label=f"t = {t[i]:.3g} s")
            if an is not None and "pressure" in an:
                ax.plot(an["pressure"][i, line][order], z, "-", color=f"C{k}")
        ax.set_xlabel("pore pressure (Pa)")
        ax.set_ylabel("height (m)")
        ax.legend(fontsize=7)
        ax.set_title("pressure profiles: FE (markers)" + (", analytic (lines)" if an is not None and
                                                          "pressure" in an else ""))
        rep.figure(fig, "pressure_profiles", "Pore pressure along the column at several times")
        if "settlement_m" in g:
            fig, ax = plt.subplots(figsize=(6, 4))
            ax.semilogx(t, g["settlement_m"][()], "o", ms=3, label="FE")
            if an is not None and "settlement_m" in an:
                ax.semilogx(t, an["settlement_m"][()], "-", label="analytic")
            if an is not None and "settlement_drained_m" in an.attrs:
                ax.axhline(an.attrs["settlement_drained_m"], ls="--", c="k", lw=0.8, label="drained (1D)")
                ax.axhline(an.attrs["settlement_undrained_m"], ls=":", c="k", lw=0.8, label="undrained (1D)")
            ax.set_xlabel("time (s)")
            ax.set_ylabel("settlement (m)")
            ax.legend()
            rep.figure(fig, "settlement", "Top settlement against time")
    if kind in ("mandel", "cryer") and "centre_pressure" in g:
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.semilogx(t, g["centre_pressure"][()], "o", ms=3, label="FE")
        if an is not None and "curve_time_s" in an:
            ax.semilogx(an["curve_time_s"][()], an["curve_centre_pressure"][()], "-", label="analytic")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("centre pressure (Pa)")
        ax.legend()
        ax.set_title("Mandel-Cryer effect: centre pressure")
        rep.figure(fig, "centre_pressure", "Centre pressure, numerical against analytic")
    if kind == "mandel" and an is not None and "pressure" in an:
        yline = np.isclose(pts[:, 1], pts[:, 1].min())
        order = np.argsort(pts[yline, 0])
        fig, ax = plt.subplots(figsize=(6, 4))
        for k, i in enumerate(sel):
            ax.plot(pts[yline, 0][order], p[i, yline][order], "o", ms=3, color=f"C{k}", label=f"t = {t[i]:.3g} s")
            ax.plot(pts[yline, 0][order], an["pressure"][i, yline][order], "-", color=f"C{k}")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("pressure (Pa)")
        ax.legend(fontsize=7)
        rep.figure(fig, "mandel_profiles", "Pressure across the slab: FE (markers), Mandel series (lines)")
    if kind == "layered-bed" and "cells" in g and pts.shape[1] == 2:
        import matplotlib.tri as mtri

        tri = mtri.Triangulation(pts[:, 0], pts[:, 1], g["cells"][()])
        idx = sel[[0, len(sel) // 2, -1]] if len(sel) >= 3 else sel
        fig, axs = plt.subplots(1, len(idx), figsize=(4 * len(idx), 4), squeeze=False)
        for ax, i in zip(axs[0], idx):
            cs = ax.tricontourf(tri, p[i], levels=20)
            fig.colorbar(cs, ax=ax, label="p (Pa)")
            ax.set_title(f"t = {t[i]:.3g} s")
            ax.set_aspect("auto")
        rep.figure(fig, "layered_pressure", "Pore pressure in the layered bed")
        fig, ax = plt.subplots(figsize=(4, 4))
        cs = ax.tricontourf(tri, -u[-1, :, 1], levels=20)
        fig.colorbar(cs, ax=ax, label="settlement (m)")
        ax.set_title(f"vertical displacement at t = {t[-1]:.3g} s")
        rep.figure(fig, "layered_displacement", "Downward displacement at the end")
        if "volume_balance" in g:
            vb = g["volume_balance"]["residual_rel"][()]
            fig, ax = plt.subplots(figsize=(6, 3.5))
            ax.semilogy(np.arange(len(vb)), np.maximum(np.abs(vb), 1e-18), "o-", ms=3)
            ax.axhline(1e-8, ls="--", c="r", label="1e-8 (target)")
            ax.set_xlabel("step / output")
            ax.set_ylabel("|volume balance residual| (relative)")
            ax.legend()
            rep.figure(fig, "volume_balance", "Fluid volume balance: storage change against boundary outflow")
