"""Job ``undrained-loading``: a sealed sample loaded by a stress step; Skempton's B and the undrained constrained
modulus against the theory built from the same sample's own drained (dry) response, for two pore fluids.

Sample: the laterally periodic column of ``grainscale.periodic_column`` (width W fixed: uniaxial strain, free
grains between a fixed bottom platen and a dead-loaded top platen), compacted to the base stress, preloaded to
``base + preload_ratio * load`` and unloaded (the load step stays on the nearly elastic reloading branch), with
its pore fluid sealed at both platens (``ColumnFluid(top="sealed")``).  The dead load is raised by q at t = 0
and held.

Theory.  The model's stress side carries the full pore pressure: a uniform p puts no net force on a grain (the
chords around it close) and pushes the platen with p W, so the total vertical stress is ``sigma = sigma' + p``
(alpha = 1).  Its fluid side stores ``m = V (1 + p / Kf)`` per pore; a sealed sample keeps sum m, so with the
total pore area V_p = phi A

    p = Kf (V_p0 - V_p) / V_p0 = (Kf / phi) b eps = M b eps,

where ``b = -dV_p / dA`` is the pore area lost per unit area lost (the rest of the area change is solid area
lost in the contact overlaps, b < 1) and eps = s / H the vertical strain.  The skeleton takes
``sigma' = E_oed eps`` (drained constrained modulus), so a step q gives

    q = (E_oed + b M) eps  ->  E_u = q / eps = E_oed + b M,    B = p / q = b M / (E_oed + b M).

This is the uniaxial-strain form of Skempton's ``B = alpha M / (K + alpha^2 M)`` (Biot 1941; Skempton 1954;
Wang 2000, ch. 3) with the constrained modulus in place of K and b in place of alpha^2: in Biot's poroelasticity
one coefficient alpha appears on both sides because both derive from one strain energy (Betti reciprocity:
the fluid volume a strain expels equals the stress a pressure exerts).  In the grain model the two sides are
separate mechanisms: the pressure acts on the whole pore boundary (alpha = 1, the unjacketed response is zero
because a uniform pressure changes no contact), while the strain expels only the pore share b of the area
change (the overlaps take the rest).  So the storage term is b M, once, not alpha^2 M; using alpha^2 = 1 gives
``M / (E_oed + M)``, recorded as ``B_alpha2``: its relative difference from B is ``(1 - b) / b (1 - B_alpha2)``,
large only where B is well below 1 (the soft fluid).

The theory's E_oed and b are those of a dry copy of the sample under a dead-load step equal to the
effective-stress step the undrained skeleton takes, ``(1 - B) q`` (the skeleton is frictional: its secant
modulus depends on the step), found by fixed-point iteration from the full step q, with the step not below
``min_step_ratio * q`` (smaller dry steps are not resolved against the base state's own relaxation; for water
(1 - B) q is a few Pa, and B is insensitive to E_oed there: dB = B (1 - B) dE / E).  Each dry step is relaxed
until the platen stresses are within ``relax_tol`` of the step and the platen moves less than ``relax_tol`` of
its settlement per block.  (A strain-controlled dry step, an affine compression at fixed platens, relaxes ~10 %
softer than the dead-load path at the gassy fluid's strain: the path is the dead load's.)

Measurement: after ``hold_transits`` compression-wave transits ``t_u = H / sqrt(E_u / rho_bulk)`` (E_u the
theory's, rho_bulk = grain mass / area), the mean over the last quarter of the hold of the slab-mean pressures
(``ColumnFluid.slab_pressures``) and of the settlement: ``B_measured = mean p / q``, ``E_u,measured = q / (s / H)``.
The equilibrium of a sealed sample does not depend on the viscosity; it only sets how fast the pressure
equalises between the pores (unequalised pores make the sample stiffer).  The run's viscosity is chosen so that
``H^2 / c = equalisation_transits * t_u`` (c = (k / mu) / (b / E_oed + 1 / M)); the DEM step is the coupling's
stable step without drainage credit (that of the scene's viscosity: a sealed sample never drains), and the local
damping is relative to rest (a sealed sample does not creep; the column's rigid modes need damping against rest
to die out).  The skeleton's own rearrangement runs at the drained wave speed: with water the hold is only ~0.4
drained transits ``H / sqrt(E_oed / rho_bulk)`` (recorded as ``hold_over_drained_transit``), and the skeleton
still carries more than its relaxed share (mean p / q on the shipped sample: 0.9957 at 16, 0.9984 at 64
undrained transits against B = 0.9994): B and E_u of water come out below the theory by a few 1e-3 and ~1 %.

Checks: ``skempton_b_<fluid>`` = |B_measured / B_theory - 1| and ``undrained_modulus_<fluid>`` =
|E_u,measured / E_u,theory - 1|, each ``<= [undrained] tolerance``.
"""
from __future__ import annotations

import logging
import math
import time

import numpy as np

from workflows.jobs.fluid_setup import FLUID, PACKING, SEDIMENT_DAMPING
from workflows.report import pyplot, report_checks
from workflows.schema import Key, Section

log = logging.getLogger(__name__)

UNDRAINED = Section("undrained", [
    Key("load_pa", "float", 1e4, "stress step on the top platen above the base (compaction) stress", unit="Pa",
        lo=0.0, lo_open=True),
    Key("preload_ratio", "float", 2.0, "preload above the base stress before the test, in units of load_pa",
        lo=0.0, hi=100.0),
    Key("across_diameters", "float", 12.0, "sample width in mean grain diameters (periodic in x)", lo=2.0,
        hi=1000.0),
    Key("gassy_bulk_modulus_pa", "float", 1e6, "bulk modulus of the second, soft (gassy) pore fluid; the first is "
        "[fluid] bulk_modulus_pa", unit="Pa", lo=0.0, lo_open=True),
    Key("hold_transits", "float", 16.0, "load held for this many undrained compression-wave transits",
        lo=1.0, hi=1e4),
    Key("equalisation_transits", "float", 4.0, "the run's H^2 / c in undrained wave transits (sets the viscosity "
        "of the run; the sealed equilibrium does not depend on it)", lo=0.0, lo_open=True, hi=1e3),
    Key("slabs", "int", 4, "horizontal slabs of the pressure profiles", lo=1, hi=200),
    Key("profiles", "int", 40, "pressure profiles over the hold", lo=4, hi=10000),
    Key("records", "int", 200, "settlement records over the hold", lo=10, hi=100000),
    Key("min_step_ratio", "float", 0.05, "smallest dry step of the theory, in units of load_pa: a smaller one is "
        "not resolved against the base state's own relaxation (6 Pa steps on the shipped sample gave E_oed from "
        "6e7 to 1.3e8 Pa on successive iterations; 80 Pa and more agree within 7 %)", lo=0.0, lo_open=True, hi=1.0),
    Key("relax_tol", "float", 1e-3, "dry steps: platen stress within this of the step, platen motion per block "
        "within this of the settlement", lo=0.0, lo_open=True, hi=0.1),
    Key("tolerance", "float", 0.03, "tolerance of |B_measured / B_theory - 1| and |E_u,measured / E_u,theory - 1|",
        lo=0.0, lo_open=True, hi=1.0),
], doc="sealed sample under a stress step: Skempton's B and the undrained modulus against b M / (E_oed + b M)")

SECTIONS = [PACKING, FLUID, UNDRAINED]
REQUIRED = ("packing", "fluid", "undrained")
JOB_NAME = "undrained-loading"

# Tolerance (the 3 %), and what it must hold (the terms are recorded by the run):
# * the skeleton's nonlinearity between the dry step the theory uses and the undrained path: the theory's E_oed
#   and b are the secant values over the same effective-stress step (1 - B) q, so what is left is the fixed
#   point's last change of B (``fixed_point_change``, < 1e-4 for the gassy fluid) and, for water, the floor of
#   the dry step (min_step_ratio q instead of (1 - B) q: B moves by B (1 - B) dE / E < 1e-3 for any E within 2x);
# * the storage law's nonlinearity the linear B drops: p = Kf (V0 / V - 1), relative b eps / phi
#   (``storage_nonlinearity``: 0.4 % for the gassy fluid at the shipped sizes, 5e-6 for water);
# * the residual loading transient (``transient_spread``: spread of mean p over the last quarter of the hold);
# * for water, the skeleton's unfinished rearrangement (module docstring): the skeleton's share of the load
#   is (1 - B) q ~ 6e-4 q relaxed, a few 1e-3 q at 16 transits, which moves B by that and, through b, E_u by
#   ~1 %;
# * the sampling noise of the grain count does not enter: the theory is the same sample's, dry; it enters only
#   through the dry steps' stop criterion (``relax_tol`` = 1e-3 of the settlement).
# Their sum is below 2 %; 3 % is the target.  A wrong storage term (alpha^2 = 1 in place of b) moves the
# gassy B by (1 - b) / b (1 - B_alpha2) ~ 7 %: outside.
FLUIDS = ("water", "gassy")


def column_spec(s: dict) -> dict:
    pk, u = s["packing"], s["undrained"]
    return dict(grains=int(pk["grains"]), across=float(u["across_diameters"]), radius_m=pk["radius_m"],
                polydispersity=pk["polydispersity"], compaction_stress_pa=pk["compaction_stress_pa"],
                normal_stiffness_n_per_m=pk["normal_stiffness_n_per_m"], friction=pk["friction"],
                density_kg_m3=pk["density_kg_m3"], damping=SEDIMENT_DAMPING)


def fluid_specs(s: dict) -> dict:
    """``{label: fluid dict}`` of the two pore fluids (``periodic_column.attach_fluid`` keywords)."""
    fl = s["fluid"]
    base = dict(viscosity=fl["viscosity_pa_s"], residual_aperture=fl["residual_aperture_m"] or
                1e-3 * s["packing"]["radius_m"], solver=fl["solver"], dt_safety=fl["dt_safety"],
                damping_reference=fl["damping_reference"], rtol=fl["solver_rtol"])
    return {"water": dict(base, bulk_modulus=fl["bulk_modulus_pa"]),
            "gassy": dict(base, bulk_modulus=s["undrained"]["gassy_bulk_modulus_pa"])}


def prepared_column(s: dict, seed: int):
    """The dry sample: compacted to the base stress, preloaded and unloaded, at rest."""
    from grainscale.periodic_column import column_packing, overconsolidate

    base = float(s["packing"]["compaction_stress_pa"])
    u = s["undrained"]
    sim = column_packing(**column_spec(s), seed=int(seed))
    return overconsolidate(sim, base, base + float(u["preload_ratio"]) * float(u["load_pa"]))


def _probe(sim, fluid: dict):
    """Pore geometry of ``sim`` (a ``ColumnFluid`` set up on it, not attached)."""
    from grainscale.column_fluid import ColumnFluid

    pr = ColumnFluid(bulk_modulus=fluid["bulk_modulus"], viscosity=fluid["viscosity"],
                     residual_aperture=fluid["residual_aperture"])
    pr.setup(sim)
    return pr


def dry_step(sim, dq: float, fluid: dict, tol: float = 1e-3, block_steps: int = 200, max_blocks: int = 2000):
    """E_oed = dq / (s / H) and b = pore area lost / area lost of a dry copy of ``sim`` under the dead-load
    step ``dq`` (Pa), relaxed until the platen stress is within ``tol dq`` of its load and the platen moved less
    than ``tol s`` in a block (module docstring).  Returns (E_oed, b, settlement, blocks)."""
    from grainscale.periodic_column import copy_column

    c = copy_column(sim)
    pl = c.effects[0]
    pr = _probe(c, fluid)
    H0, Wd = pl.height, pl.width
    vp0 = float(pr.geo.area.sum())
    pl.load_pa += float(dq)
    for k in range(int(max_blocks)):
        y0 = float(pl.y[1])
        c.step(int(block_steps))
        s = H0 - pl.height
        if (abs(pl.stress()[1] - pl.load_pa) <= tol * dq and abs(pl.y[1] - y0) <= tol * abs(s)
                and abs(pl.stress()[0] - pl.load_pa) <= tol * dq):
            break
    else:
        log.warning("dry step %.4g Pa: not at rest after %d blocks", dq, max_blocks)
    pr._track_images()
    pr._update_geo_positions(pr.geo)
    pr.geo.update_areas()
    b = (vp0 - float(pr.geo.area.sum())) / (s * Wd)
    return dq / (s / H0), b, s, k + 1


def theory(sim, q: float, fluid: dict, tol: float, min_ratio: float = 0.05, iterations: int = 6) -> dict:
    """B, E_u and the dry E_oed, b of the effective-stress step max((1 - B), min_ratio) q, by fixed-point
    iteration from the step q (module docstring); also phi, M, k, rho_bulk, the undrained and drained transit
    times and B_alpha2."""
    from grainscale.column_fluid import darcy_permeability

    pl = sim.effects[0]
    H, Wd = pl.height, pl.width
    pr = _probe(sim, fluid)
    phi = float(pr.geo.area.sum()) / (H * Wd)
    k = darcy_permeability(pr)
    M = float(fluid["bulk_modulus"]) / phi
    dq, hist = q, []
    for _ in range(int(iterations)):
        E, b, s, blocks = dry_step(sim, dq, fluid, tol)
        B = b * M / (E + b * M)
        hist.append((dq, E, b, B))
        if len(hist) > 1 and abs(hist[-1][3] - hist[-2][3]) <= 1e-4:
            break
        dq = max(1.0 - B, float(min_ratio)) * q
        if len(hist) > 1 and dq == hist[-1][0]:
            break
    rho = float(sim.grains.mass.sum()) / (H * Wd)
    Eu = E + b * M
    return dict(B=B, E_u_pa=Eu, E_oed_pa=E, b=b, porosity=phi, M_pa=M, permeability_m2=k, H_m=H, W_m=Wd,
                rho_bulk_kg_m2=rho, t_u_s=H / math.sqrt(Eu / rho), t_d_s=H / math.sqrt(E / rho),
                B_alpha2=M / (E + M),
                effective_step_pa=hist[-1][0], fixed_point_change=abs(hist[-1][3] - hist[-2][3]) if len(hist) > 1
                else 1.0, iterations=len(hist), history=np.asarray(hist))


def undrained_test(sim, q: float, fluid: dict, u: dict) -> dict:
    """The sealed load step on a copy of ``sim`` with the theory of the same sample; returns records,
    measured and theory values (module docstring)."""
    from grainscale.periodic_column import attach_fluid, consolidation_column, copy_column

    th = theory(sim, q, fluid, float(u["relax_tol"]), float(u["min_step_ratio"]))
    # the run's viscosity: H^2 / c = equalisation_transits * t_u
    store = th["b"] / th["E_oed_pa"] + 1.0 / th["M_pa"]
    mu = float(u["equalisation_transits"]) * th["t_u_s"] * th["permeability_m2"] / (th["H_m"] ** 2 * store)
    probe = copy_column(sim)
    attach_fluid(probe, **fluid)                        # the stable step at the scene's viscosity (no drainage)
    c = copy_column(sim)
    ufr = float(sim.unbalanced_force_ratio())
    c.dt = probe.dt
    T = float(u["hold_transits"]) * th["t_u_s"]
    n_prof = int(u["profiles"])
    res = consolidation_column(c, q, dict(fluid, viscosity=mu), T, profile_times=np.linspace(0.0, T, n_prof + 1)[1:],
                               slabs=int(u["slabs"]), records=int(u["records"]), top="sealed")
    t_p, p = res["profile_time_s"], res["pressure_profiles_pa"]
    win_p = t_p >= 0.75 * T
    win_s = res["time_s"] >= 0.75 * T
    p_mean = p.mean(axis=1)
    B_m = float(p_mean[win_p].mean()) / q
    s_m = float(res["settlement_m"][win_s].mean())
    Eu_m = q / (s_m / th["H_m"])
    eps = s_m / th["H_m"]
    # the residual transient: spread of the mean pressure over the window, relative to its mean
    transient = float(np.ptp(p_mean[win_p]) / max(abs(p_mean[win_p].mean()), 1e-300))
    return dict(theory=th, res=res, mean_pressure_pa=p_mean, B_measured=B_m, settlement_window_m=s_m,
                E_u_measured_pa=Eu_m, viscosity_run_pa_s=mu, hold_s=T, hold_over_transit=T / th["t_u_s"],
                hold_over_drained_transit=T / th["t_d_s"],
                unbalanced_force_ratio_at_sealing=ufr, storage_nonlinearity=th["b"] * eps / th["porosity"],
                transient_spread=transient)


def validate(scene: dict) -> None:
    fl, u = scene["fluid"], scene["undrained"]
    if not u["gassy_bulk_modulus_pa"] < fl["bulk_modulus_pa"]:
        raise ValueError(f"[undrained] gassy_bulk_modulus_pa = {u['gassy_bulk_modulus_pa']} Pa; expected below "
                         f"[fluid] bulk_modulus_pa = {fl['bulk_modulus_pa']} Pa (the soft fluid of the pair)")


def run(ctx) -> None:
    s = ctx.scene
    validate(s)
    u = s["undrained"]
    q = float(u["load_pa"])
    t0 = time.perf_counter()
    sim = prepared_column(s, ctx.seed)
    t_prep = time.perf_counter() - t0
    out = {}
    for label, fluid in ctx.progress(list(fluid_specs(s).items()), desc="undrained fluids"):
        out[label] = undrained_test(sim, q, fluid, u)
    write_results(ctx, out, q, float(u["tolerance"]), dict(preparation_wall_s=t_prep, n_grains=int(sim.grains.n),
                                                              total_wall_s=time.perf_counter() - t0))


def write_results(ctx, out: dict, q: float, tol: float, extra: dict) -> None:
    st = ctx.results
    root = "/grainscale/fluid/undrained"
    st.attrs(root, load_pa=q, grains_free=True, **extra)
    for label, o in out.items():
        g, th, res = f"{root}/{label}", o["theory"], o["res"]
        st.put(f"{g}/time_s", res["time_s"], unit="s", doc="time since the load step")
        st.put(f"{g}/settlement_m", res["settlement_m"], unit="m", doc="top-platen settlement since the load step")
        st.put(f"{g}/profile_time_s", res["profile_time_s"], unit="s", doc="times of the slab pressures")
        st.put(f"{g}/slab_pressure_pa", res["pressure_profiles_pa"], unit="Pa",
               doc="area-weighted mean pore pressure per slab (rows: profile times; columns: slabs bottom up)")
        st.put(f"{g}/slab_centre_m", res["slab_centre_m"], unit="m", doc="slab centres above the bottom platen")
        st.put(f"{g}/mean_pressure_pa", o["mean_pressure_pa"], unit="Pa", doc="mean of the slab pressures")
        st.put(f"{g}/dry_step_history", th["history"], unit="Pa, Pa, -, -",
               doc="fixed point of the theory, per iteration (columns): dry step max(1 - B, min_step_ratio) q, "
               "its E_oed, b and the B they give")
        Eu_th = th["E_u_pa"]
        st.attrs(g, B_theory=th["B"], B_measured=o["B_measured"], B_alpha2=th["B_alpha2"], E_oed_pa=th["E_oed_pa"],
                 storage_factor=th["b"], biot_modulus_pa=th["M_pa"], bulk_modulus_pa=th["M_pa"] * th["porosity"],
                 porosity=th["porosity"], permeability_m2=th["permeability_m2"], height_m=th["H_m"],
                 width_m=th["W_m"], undrained_modulus_theory_pa=Eu_th,
                 undrained_modulus_measured_pa=o["E_u_measured_pa"], effective_step_pa=th["effective_step_pa"],
                 fixed_point_change=th["fixed_point_change"], transit_time_s=th["t_u_s"],
                 hold_s=o["hold_s"], hold_over_transit=o["hold_over_transit"],
                 hold_over_drained_transit=o["hold_over_drained_transit"], drained_transit_time_s=th["t_d_s"],
                 viscosity_run_pa_s=o["viscosity_run_pa_s"], storage_nonlinearity=o["storage_nonlinearity"],
                 transient_spread=o["transient_spread"], grains_free=True,
                 unbalanced_force_ratio_at_sealing=o["unbalanced_force_ratio_at_sealing"], dt_s=res["dt_s"],
                 steps=int(res["steps"]), wall_s=res["wall_s"], drained_volume_m2=res["drained_volume_m2"],
                 fluid_balance_m2=res["fluid_balance_m2"])
        eb = abs(o["B_measured"] / th["B"] - 1.0)
        st.check(f"skempton_b_{label}", eb, tol, eb <= tol,
                 f"B = mean p / q = {o['B_measured']:.5f} vs b M / (E_oed + b M) = {th['B']:.5f} (alpha^2 in place "
                 f"of b: {th['B_alpha2']:.5f}); E_oed = {th['E_oed_pa']:.4g} Pa, b = {th['b']:.4f}, "
                 f"M = {th['M_pa']:.4g} Pa; hold {o['hold_over_transit']:.1f} transits", comparison="<=")
        eu = abs(o["E_u_measured_pa"] / Eu_th - 1.0)
        st.check(f"undrained_modulus_{label}", eu, tol, eu <= tol,
                 f"E_u = q / (s / H) = {o['E_u_measured_pa']:.5g} Pa vs E_oed + b M = {Eu_th:.5g} Pa",
                 comparison="<=")
        log.info("undrained %s: B %.5f vs %.5f (alpha^2: %.5f), E_u %.5g vs %.5g Pa, %d steps, %.1f s", label,
                 o["B_measured"], th["B"], th["B_alpha2"], o["E_u_measured_pa"], Eu_th, res["steps"], res["wall_s"])
    st.flush()


def report(h5, rep) -> None:
    plt = pyplot()
    root = h5.get("grainscale/fluid/undrained")
    if root is None:
        rep.section("undrained loading", "no results")
        return
    q = float(root.attrs["load_pa"])
    rep.section("Undrained loading", f"sealed sample, stress step q = {q:.4g} Pa; B and E_u against b M / "
                "(E_oed + b M) and E_oed + b M from the sample's own dry steps")
    fig, ax = plt.subplots(figsize=(7, 4))
    rows = []
    for n, label in enumerate(k for k in FLUIDS if k in root):
        g = root[label]
        a = g.attrs
        t = g["profile_time_s"][()] / float(a["transit_time_s"])
        ax.plot(t, g["mean_pressure_pa"][()] / q, "-", color=f"C{n}", label=f"{label}: mean p / q")
        for j, col in enumerate(np.asarray(g["slab_pressure_pa"][()]).T):
            ax.plot(t, col / q, ":", color=f"C{n}", lw=0.7, label=f"{label}: slabs" if j == 0 else None)
        ax.axhline(float(a["B_theory"]), color=f"C{n}", ls="--", label=f"{label}: B = bM/(E_oed+bM)")
        ax.axhline(float(a["B_alpha2"]), color=f"C{n}", ls="-.", lw=0.8, label=f"{label}: M/(E_oed+M) (alpha^2)")
        rows.append([label, float(a["bulk_modulus_pa"]), float(a["B_theory"]), float(a["B_measured"]),
                     float(a["B_alpha2"]), float(a["undrained_modulus_theory_pa"]),
                     float(a["undrained_modulus_measured_pa"]), float(a["hold_over_transit"])])
    ax.set_xlabel("t / undrained wave transit (each fluid's)")
    ax.set_ylabel("p / q")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    rep.figure(fig, "undrained_pressure", "pore pressure over the load vs time, with the theory's B")
    rep.table("B and E_u", ["fluid", "Kf (Pa)", "B theory", "B measured", "B with alpha^2", "E_u theory (Pa)",
                            "E_u measured (Pa)", "hold / transit"], rows)
    report_checks(h5, rep)
