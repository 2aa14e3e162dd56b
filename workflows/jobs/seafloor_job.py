"""Job ``layered-seafloor``: a bed-scale section of layered sediment on a shipped gmsh mesh.

A coarse and a fine packing, each measured as in the multiscale job's ``parameters`` stage (``multiscale_job.
measure_parameters``: E_oed from a drained load step, k from a Darcy solve, M = Kf/phi), give the Biot materials of
the regions ``coarse`` / ``fine`` of ``workflows/scenes/layered-seafloor.msh`` (``write_seafloor_mesh`` regenerates
it); loading: a gas overpressure at the base with a drained top, or a sedimentation load growing on the top.
Fields go to ``OUT/continuum.xdmf`` (ParaView).  Check: the late-time pressure against the steady flow through the
layers in series (harmonic mean of the layer permeabilities).
"""
from __future__ import annotations

import logging
import math

import numpy as np

from workflows.jobs.fluid_setup import FLUID, PACKING
from workflows.jobs.multiscale_columns import make_packing, measure_parameters
from workflows.jobs.multiscale_job import MULTI, _preload_pa, _scene_file_path, _stage, _xdmf
from workflows.report import pyplot
from workflows.schema import Key, Section

log = logging.getLogger(__name__)

SEAFLOOR_MESH = "layered-seafloor.msh"
SEAFLOOR_LAYERS = [("coarse", 1.0), ("fine", 1.0), ("coarse", 1.0), ("fine", 1.0)]    # bottom up, m

SEAFLOOR = Section("seafloor", [
    Key("mesh", "str", SEAFLOOR_MESH, "gmsh mesh with regions 'coarse', 'fine' and boundaries top/bottom/left/"
        "right (a built-in scene's mesh is looked up beside the built-in scenes)"),
    Key("grains", "int", 150, "grains per layer packing", lo=10, hi=200000),
    Key("coarse_radius_m", "float", 2e-4, "mean grain radius of the coarse layers", unit="m", lo=0.0, lo_open=True),
    Key("fine_radius_m", "float", 5e-5, "mean grain radius of the fine layers", unit="m", lo=0.0, lo_open=True),
    Key("loading", "str", "gas", "'gas': overpressure at the base, drained top; 'sedimentation': a load growing "
        "at a constant rate on the drained top", choices=("gas", "sedimentation")),
    Key("gas_overpressure_pa", "float", 1e4, "base pore overpressure (loading = gas)", unit="Pa", lo=0.0,
        lo_open=True),
    Key("sedimentation_rate_pa_s", "float", 0.1, "load rate on the top (loading = sedimentation)", unit="Pa/s",
        lo=0.0, lo_open=True),
    Key("t_end_tc", "float", 3.0, "duration in units of the series consolidation time (sum h_i/sqrt(c_i))^2",
        lo=0.0, lo_open=True),
    Key("n_out", "int", 30, "output times (geometric)", lo=2, hi=2000),
], doc="a layered bed section, each layer kind upscaled from its own packing")


def seafloor_mesh_meshio(width=4.0, layers=SEAFLOOR_LAYERS, nx=16, ny_per_layer=6):
    """The shipped mesh, as a meshio.Mesh with gmsh physical groups (regenerate: ``write_seafloor_mesh``)."""
    import meshio

    from continuum import meshes

    tm = meshes.layered_bed(width, [h for _, h in layers], nx=nx, ny_per_layer=ny_per_layer)
    m = tm.mesh
    kinds = sorted({k for k, _ in layers})
    tag_of = {k: i + 1 for i, k in enumerate(kinds)}
    ctag = np.zeros(m.nelements, np.int64)
    for i, (k, _) in enumerate(layers):
        ctag[tm.regions[f"layer{i}"]] = tag_of[k]
    lines, ltag, field = [], [], {k: np.array([tag_of[k], 2]) for k in kinds}
    for j, b in enumerate(("bottom", "top", "left", "right")):
        f = tm.boundaries[b]
        lines.append(m.facets[:, f].T)
        ltag.append(np.full(len(f), 10 + j))
        field[b] = np.array([10 + j, 1])
    pts = np.hstack([m.p.T, np.zeros((m.nvertices, 1))])
    return meshio.Mesh(pts, [("triangle", m.t.T.astype(np.int64)), ("line", np.vstack(lines).astype(np.int64))],
                       cell_data={"gmsh:physical": [ctag, np.concatenate(ltag)],
                                  "gmsh:geometrical": [ctag, np.concatenate(ltag)]}, field_data=field)


def write_seafloor_mesh(path):
    import meshio

    meshio.write(str(path), seafloor_mesh_meshio(), file_format="gmsh22", binary=False)


def validate(scene: dict) -> None:
    """The mesh file exists, before the grain-scale stages (``grain2biot check`` and ``run``)."""
    from types import SimpleNamespace

    from workflows.schema import SceneError

    name = scene["seafloor"]["mesh"]
    if not _scene_file_path(SimpleNamespace(scene=scene), name).is_file():
        raise SceneError("[seafloor] mesh", name, "an existing gmsh mesh file", message=f"scene key [seafloor] "
                         f"mesh = {name!r}: no such file (looked beside the scene file and the built-in scenes)")


def run_seafloor(ctx) -> None:
    """Upscale a coarse and a fine packing, solve the layered section on the shipped gmsh mesh, write XDMF."""
    from continuum import BiotMaterial, BiotProblem, Displacement, Drained, Traction, meshes
    from continuum.timestepping import solve

    s = ctx.scene
    sf = s["seafloor"]
    state = ctx.checkpoint_load() or {}
    par = {}
    for i, kind in enumerate(ctx.progress(("coarse", "fine"), total=2, desc="seafloor: upscaling packings")):
        pk = dict(s["packing"], grains=sf["grains"], radius_m=sf[f"{kind}_radius_m"])
        fluid = dict(s["fluid"], residual_aperture_m=1e-3 * sf[f"{kind}_radius_m"])
        def fn(pk=pk, fluid=fluid, i=i):
            m = s["multiscale"]
            return measure_parameters(make_packing(pk, ctx.seed + i, _preload_pa(m)), pk, fluid, m["load_pa"],
                                      increments=m["oedometric_increments"])
        par[kind] = {k: float(v) for k, v in _stage(ctx, state, f"par_{kind}", fn).items()}
    mesh = meshes.from_meshio(_scene_file_path(ctx, sf["mesh"]))
    mats = {}
    for kind, p in par.items():
        E = p["E_oed_pa"]
        mats[kind] = BiotMaterial.from_moduli(K=0.75 * E, G=0.25 * E, alpha=1.0, M=p["M_pa"],
                                              permeability=p["permeability_m2"], viscosity=p["viscosity_pa_s"], dim=2)
    ys = mesh.mesh.p[1]
    H = float(ys.max() - ys.min())
    # layer thicknesses from the mesh: each region's share of the area / width (rectangular section)
    W = float(np.ptp(mesh.mesh.p[0]))
    area = {k: float(mesh.element_sizes()[idx].sum()) for k, idx in mesh.regions.items()}
    tc = sum((area[k] / W) / math.sqrt(mats[k].c) for k in mats) ** 2
    times = np.concatenate([[0.0], np.geomspace(1e-4 * tc, sf["t_end_tc"] * tc, sf["n_out"])])
    if sf["loading"] == "gas":
        pg = sf["gas_overpressure_pa"]
        bcs = [Displacement("bottom", 1, 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
               Drained("bottom", pg), Drained("top", 0.0)]
    else:
        rate = sf["sedimentation_rate_pa_s"]
        bcs = [Displacement("bottom", 1, 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
               Traction("top", normal=lambda t: -rate * t), Drained("top", 0.0)]
    problem = BiotProblem(mesh, materials=mats, bcs=bcs)
    bar = ctx.progress(range(len(times)), total=len(times), desc="seafloor: continuum")
    sol = solve(problem, times, initial="rest", dt_max=0.02 * tc, progress=lambda *a: next(bar, None))
    res = ctx.results
    res.put("/continuum/time_s", np.asarray(sol.times, float), unit="s")
    res.put("/continuum/points", np.asarray(sol.points, float), unit="m")
    res.put("/continuum/pressure", np.asarray(sol.pressure, float), unit="Pa")
    res.put("/continuum/displacement", np.asarray(sol.displacement, float), unit="m")
    res.put("/continuum/cells", np.asarray(mesh.mesh.t.T, np.int64), cell_type="triangle")
    for kind, mat in mats.items():
        res.attrs(f"/continuum/material/{kind}", **mat.as_attrs())
        res.attrs(f"/seafloor/{kind}", **par[kind])
    res.attrs("/seafloor", tc_s=tc, loading=sf["loading"], height_m=H, width_m=W)
    if sf["loading"] == "gas":
        # late time: steady flow through layers in series; p(y) piecewise linear with slopes ~ 1/k_i.
        # Check the pressure at mid-width along the height against it (exact for the steady state).
        order = [(k, h) for k, h in SEAFLOOR_LAYERS]
        R = sum(h / mats[k].permeability for k, h in order)
        y_e, p_e, y0, p0 = [0.0], [pg], 0.0, pg
        for k, h in order:
            p0 -= pg * (h / mats[k].permeability) / R
            y0 += h
            y_e.append(y0)
            p_e.append(p0)
        yq = np.linspace(0.0, H, 41)
        x = np.column_stack([np.full(len(yq), W / 2), yq])
        p_num = np.asarray(sol.pressure_at(x, -1), float)
        p_ex = np.interp(yq, y_e, p_e)
        err = float(np.max(np.abs(p_num - p_ex)) / pg)
        res.put("/seafloor/steady_pressure", np.column_stack([yq, p_num, p_ex]), columns="y m, p solved, p steady")
        tol = 0.01
        res.check("seafloor_steady_gas_pressure", err, tol, err <= tol,
                  "late-time pressure vs the series-resistance steady profile, fraction of the overpressure "
                  "(needs t_end_tc >> 1)", comparison="<=")
    _xdmf(ctx, dict(points=np.asarray(sol.points, float), cells=np.asarray(mesh.mesh.t.T, np.int64),
                    time_s=np.asarray(sol.times, float), pressure=np.asarray(sol.pressure, float),
                    displacement=np.asarray(sol.displacement, float)))
    res.flush()


def report_seafloor(h5, rep) -> None:
    plt = pyplot()

    if "seafloor" not in h5:
        rep.section("Layered seafloor", "no /seafloor results")
        return
    rows = []
    for kind in ("coarse", "fine"):
        a = h5[f"seafloor/{kind}"].attrs
        rows.append([kind, a["E_oed_pa"], a["permeability_m2"], a["porosity"], a["M_pa"]])
    rep.section("Layered seafloor", "Each layer kind upscaled from its own packing; fields in OUT/continuum.xdmf.")
    rep.table("Layer parameters", ["layer", "E_oed (Pa)", "k (m^2)", "porosity", "M (Pa)"], rows)
    if "seafloor/steady_pressure" in h5:
        d = h5["seafloor/steady_pressure"][()]
        fig, ax = plt.subplots(figsize=(5, 4))
        ax.plot(d[:, 1], d[:, 0], "-", label="solved, last time")
        ax.plot(d[:, 2], d[:, 0], "--", label="steady series solution")
        ax.set_xlabel("pore pressure (Pa)")
        ax.set_ylabel("height (m)")
        ax.legend()
        rep.figure(fig, "seafloor_pressure", "Gas overpressure at the base: late-time pore pressure profile.")


JOBS = {"layered-seafloor": ([PACKING, FLUID, MULTI, SEAFLOOR],
                              ("packing", "fluid", "multiscale", "seafloor"), run_seafloor, report_seafloor)}
