"""Bond breakage under fluid pressure, and gas invading a water-saturated packing -- capillary invasion versus
fracturing (seed quarterly report, Subtasks 4.2 and 4.3).

``fracture-tension``: one compacted packing, in two versions: every touching contact bonded ("tension",
``grainscale.fracture.bonded_copy``) and unbonded ("no tension").  On each, at fixed walls (isochoric):
(a) uniform pressurization in stages (seed Figure 8: wall stress against fluid pressure; with rigid grains the
slope is Biot's alpha = 1 and a uniform pressure puts no net force on any grain, so no bond may break: both
are checks), and (b) pressure applied locally, at an injector in the centre with drained side walls, raised in
stages: the seepage force breaks bonds; the count per stage, the map and the orientation of broken bonds, and
the network permeability (steady Darcy, x) and mean throat conductance before and after.

results.h5: ``/grainscale/fracture/tension/<material>/...`` (material ``tension`` / ``no_tension``) and ``/checks/...``.
"""
from __future__ import annotations

import math
import time

import numpy as np

from workflows.jobs.fluid_setup import FLUID, PACKING, add_fluid, dense_packing, network_permeability
from workflows.report import pyplot, report_checks
from workflows.schema import Key, Section

TENSION = Section("tension", [
    Key("bond_normal_strength_n_per_m", "float", 4.0, "bond tensile strength Tn", unit="N/m", lo=0.0,
        lo_open=True),
    Key("bond_shear_strength_n_per_m", "float", 4.0, "bond shear strength Ts", unit="N/m", lo=0.0, lo_open=True),
    Key("bond_gap_m", "float", 0.0, "pairs with a surface gap up to this are bonded", unit="m", lo=0.0),
    Key("uniform_stages_pa", "floats", [2e4, 4e4, 6e4, 8e4, 1e5], "uniform pore pressure of each stage",
        unit="Pa"),
    Key("injection_stages_pa", "floats", [2e4, 4e4, 6e4, 8e4, 1e5], "injector pressure of each stage (side "
        "walls drained at 0 Pa)", unit="Pa"),
    Key("steps_per_stage", "int", 800, "DEM steps of each stage", lo=1),
    Key("injector_radius", "float", 1.5, "injector: pores within this many mean radii of the centre", lo=0.1),
    Key("tolerance", "float", 0.02, "relative tolerance on d sigma / d p = 1 (uniform stages)", lo=0.0),
    Key("layers", "int", 0, "horizontal bands of alternating bond strength (0: homogeneous)", lo=0, hi=100),
    Key("weak_layer_factor", "float", 0.25, "bond strengths in the odd (weak) bands, fraction of the others",
        lo=0.0, lo_open=True, hi=1.0),
], doc="isochoric pressurization of a bonded and an unbonded version of one packing")

MATERIALS = ("tension", "no_tension")


# ---------------------------------------------------------------------------------------------- fracture-tension
def _uniform_stages(sim, fluid, stages):
    wl = sim.boundary
    s0 = wl.stress().copy()
    fl = add_fluid(sim, fluid)
    ps, ss = [0.0], [s0]
    for p in stages:
        fl.set_uniform_pressure(p)
        sim._forces_valid = False
        sim.step(int(fluid["_steps"]))
        ps.append(fl.mean_pressure())
        ss.append(wl.stress().copy())
    sim.effects.remove(fl)
    sim._forces_valid = False
    return np.asarray(ps), np.asarray(ss)


def run_tension_material(base, bonded, packing, fluid, cfg):
    """Both stagings on one material.  Returns a dict of arrays and scalars."""
    from grainscale.bonds import bond_state
    from grainscale.fracture import PointInjectionFluid, broken_bonds, mean_conductance

    t0 = time.perf_counter()
    steps = int(cfg["steps_per_stage"])
    sim, nb = _copy(base, bonded, cfg)
    nlay = int(cfg.get("layers", 0))
    b0 = bond_state(sim)
    # (a) uniform stages (on a copy, so that (b) starts from the same state)
    state = sim.state_dict()
    fl_u = dict(fluid, _steps=steps)
    p_u, s_u = _uniform_stages(sim, fl_u, cfg["uniform_stages_pa"])
    broken_u = int(broken_bonds(b0["i"], b0["j"], sim)[0].sum()) if nb else 0
    sim.load_state_dict(state)
    sim.grains.vel[:] = 0.0
    sim._forces_valid = False
    # (b) local injection, side walls drained
    wl = sim.boundary
    rmean = float(sim.grains.radius.mean())
    centre = np.array([0.5 * (wl.pos[0] + wl.pos[1]), 0.5 * (wl.pos[2] + wl.pos[3])])
    w0 = fluid.get("residual_aperture_m", 0.0) or 1e-3 * rmean
    fl = PointInjectionFluid(centre, cfg["injector_radius"] * rmean, 0.0, bulk_modulus=fluid["bulk_modulus_pa"],
                             viscosity=fluid["viscosity_pa_s"], residual_aperture=w0, solver=fluid.get("solver",
                             "cholesky-pcg"), boundary={"x_min": "drained", "x_max": "drained"},
                             drained_pressure={"x_min": 0.0, "x_max": 0.0}, rebuild_tol=fluid.get("rebuild_tol",
                                                                                                    0.05))
    sim.effects.append(fl)
    fl.setup(sim)
    sim._forces_valid = False
    dts = fl.stable_dt(sim, safety=fluid.get("dt_safety", 0.3))
    sim.dt = min(sim.dt, dts)
    k0 = network_permeability(fl, axis=0)[0]
    c0 = mean_conductance(fl.geo)
    rec = {"p_inj": [0.0], "p_mean": [0.0], "wall_stress": [wl.stress().copy()], "broken": [0]}
    for p in cfg["injection_stages_pa"]:
        fl.injection_pressure = float(p)
        fl._apply_boundary_values(sim.time)
        sim.step(steps)
        rec["p_inj"].append(float(p))
        rec["p_mean"].append(fl.mean_pressure())
        rec["wall_stress"].append(wl.stress().copy())
        rec["broken"].append(int(broken_bonds(b0["i"], b0["j"], sim)[0].sum()) if nb else 0)
    fl.geo.update_conductances(fl.mu)
    k1 = network_permeability(fl, axis=0)[0]
    c1 = mean_conductance(fl.geo)
    out = {k: np.asarray(v) for k, v in rec.items()}
    if nb:
        _, mid, ang = broken_bonds(b0["i"], b0["j"], sim)
    else:
        mid, ang = np.zeros((0, 2)), np.zeros(0)
    if nlay and nb:
        # broken bonds per band type, against the bonds each band type had (midpoint band)
        def band_of(y):
            return np.clip(((y - wl.pos[2]) / (wl.pos[3] - wl.pos[2]) * nlay).astype(int), 0, nlay - 1)
        p = sim.grains.pos
        b_all = band_of(0.5 * (p[b0["i"], 1] + p[b0["j"], 1])) % 2 == 1
        b_brk = band_of(mid[:, 1]) % 2 == 1 if len(mid) else np.zeros(0, bool)
        out.update(bonds_weak=int(b_all.sum()), bonds_strong=int((~b_all).sum()), broken_weak=int(b_brk.sum()),
                   broken_strong=int((~b_brk).sum()), layers=nlay)
    slope = float(np.polyfit(p_u, s_u.mean(axis=1), 1)[0])
    out.update(uniform_p=p_u, uniform_wall_stress=s_u, uniform_slope=slope, uniform_broken=broken_u,
               broken_mid=mid, broken_angle=ang, bonds_initial=nb, k_before=k0, k_after=k1, cond_before=c0,
               cond_after=c1, injector_x=float(centre[0]), injector_y=float(centre[1]),
               grain_pos=sim.grains.pos.copy(), grain_radius=sim.grains.radius.copy(), box=wl.pos.copy(),
               n_rebuilds=fl.n_rebuilds, run_time_s=time.perf_counter() - t0)
    return out


def _copy(base, bonded, cfg):
    from grainscale.fracture import bonded_copy

    return bonded_copy(base, bonded, cfg["bond_normal_strength_n_per_m"], cfg["bond_shear_strength_n_per_m"],
                       gap=cfg["bond_gap_m"], layers=int(cfg.get("layers", 0)),
                       weak_factor=cfg.get("weak_layer_factor", 1.0))


def run_fracture_tension(ctx):
    s = ctx.scene
    cfg = s.get("tension", TENSION.defaults())
    base = dense_packing(**s["packing"], seed=ctx.seed)
    store = ctx.results
    for mat in ctx.progress(MATERIALS, total=2, desc="materials"):
        out = run_tension_material(base, mat == "tension", s["packing"], s["fluid"], cfg)
        grp = f"/grainscale/fracture/tension/{mat}"
        for k, v in out.items():
            if isinstance(v, np.ndarray):
                store.put(f"{grp}/{k}", v)
            else:
                store.attrs(grp, **{k: float(v)})
        err = abs(out["uniform_slope"] - 1.0)
        store.check(f"fracture_{mat}_uniform_slope", err, cfg["tolerance"], err <= cfg["tolerance"],
                    f"d sigma_wall / d p = {out['uniform_slope']:.4f} under uniform pressure, expected alpha = 1",
                    comparison="<=")
        if mat == "tension":
            store.check("fracture_uniform_no_breakage", float(out["uniform_broken"]), 0.0,
                        out["uniform_broken"] == 0, "bonds broken by a uniform pore pressure (chord rule: none)",
                        comparison="<=")
        store.flush()


def report_fracture_tension(h5, rep):
    plt = pyplot()

    g = h5.get("grainscale/fracture/tension")
    if g is None:
        rep.section("fracture-tension", "no results")
        return
    rows = []
    for mat in MATERIALS:
        if mat in g:
            a = g[mat].attrs
            if "bonds_weak" in a:
                rep.table(f"{mat}: broken bonds by layer type ({int(a['layers'])} bands)",
                          ["bands", "bonds", "broken", "broken fraction"],
                          [["weak", int(a["bonds_weak"]), int(a["broken_weak"]),
                            f"{a['broken_weak'] / max(a['bonds_weak'], 1):.3f}"],
                           ["strong", int(a["bonds_strong"]), int(a["broken_strong"]),
                            f"{a['broken_strong'] / max(a['bonds_strong'], 1):.3f}"]])
            rows.append([mat, int(a["bonds_initial"]), int(g[mat]["broken"][-1]), f"{a['k_before']:.3e}",
                         f"{a['k_after']:.3e}", f"{a['cond_before']:.3e}", f"{a['cond_after']:.3e}",
                         f"{a['uniform_slope']:.4f}"])
    rep.section("fracture-tension", "Isochoric pressurization of one packing, bonded (tension) and unbonded "
                "(no tension): uniform stages (Fig. 8) and injection at the centre with drained side walls.")
    rep.table("materials", ["material", "bonds", "broken (injection)", "k before (m^2)", "k after (m^2)",
                            "mean C before", "mean C after", "uniform d sigma/d p"], rows)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for n, mat in enumerate(MATERIALS):
        if mat not in g:
            continue
        m = g[mat]
        ax[0].plot(m["uniform_p"][()], m["uniform_wall_stress"][()].mean(axis=1), "o-" if n == 0 else "s--",
                   label=f"{mat}, uniform")
        ax[0].plot(m["p_inj"][()], m["wall_stress"][()][:, 2:].mean(axis=1), "^-" if n == 0 else "v--",
                   label=f"{mat}, injection (top/bottom walls)")
        ax[1].plot(m["p_inj"][()], m["broken"][()], "o-", label=mat)
    ax[0].set_xlabel("fluid pressure (Pa): uniform p, or injector p")
    ax[0].set_ylabel("mean wall stress (Pa)")
    ax[0].legend(fontsize=7)
    ax[1].set_xlabel("injector pressure (Pa)")
    ax[1].set_ylabel("broken bonds")
    ax[1].legend(fontsize=8)
    rep.figure(fig, "fracture_tension_stress", "Wall stress against fluid pressure (seed Fig. 8) and broken bonds")
    if "tension" in g:
        m = g["tension"]
        fig, ax = plt.subplots(1, 2, figsize=(10, 4.5))
        from matplotlib.collections import PatchCollection
        from matplotlib.patches import Circle

        pos, r = m["grain_pos"][()], m["grain_radius"][()]
        ax[0].add_collection(PatchCollection([Circle(p, rr) for p, rr in zip(pos, r)], facecolor="0.85",
                                             edgecolor="0.6", lw=0.3))
        mid = m["broken_mid"][()]
        if len(mid):
            ang = m["broken_angle"][()]
            L = float(r.mean())
            for (x, y), a in zip(mid, ang):
                # a broken bond is drawn as a crack: perpendicular to its branch vector
                dx, dy = -math.sin(a) * L, math.cos(a) * L
                ax[0].plot([x - dx, x + dx], [y - dy, y + dy], "r-", lw=1.2)
        ax[0].plot(m.attrs["injector_x"], m.attrs["injector_y"], "b*", ms=12)
        if "layers" in m.attrs:
            nl = int(m.attrs["layers"])
            bx = m["box"][()]
            for k in range(1, nl, 2):
                ax[0].axhspan(bx[2] + k * (bx[3] - bx[2]) / nl, bx[2] + (k + 1) * (bx[3] - bx[2]) / nl,
                              color="tab:orange", alpha=0.15, lw=0)
        b = m["box"][()]
        ax[0].set_xlim(b[0], b[1])
        ax[0].set_ylim(b[2], b[3])
        ax[0].set_aspect("equal")
        ax[0].set_title("broken bonds (red: crack faces), injector (star)")
        if len(mid):
            ax[1].hist(np.degrees(m["broken_angle"][()]), bins=12, range=(0, 180))
        ax[1].set_xlabel("branch-vector orientation of broken bonds (deg from x)")
        rep.figure(fig, "fracture_tension_map", "Map and orientation of bonds broken by local injection")
    report_checks(h5, rep)


JOBS = {
    "fracture-tension": ([PACKING, FLUID, TENSION], ("packing", "fluid"), run_fracture_tension,
                         report_fracture_tension),
}
