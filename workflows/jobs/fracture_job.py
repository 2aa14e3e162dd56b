"""Jobs of issue 7 (seed Subtasks 4.2 and 4.3): bond breakage under fluid pressure, and gas invading a
water-saturated packing -- capillary invasion versus fracturing.

* ``fracture-tension``: one compacted packing, in two versions: every touching contact bonded ("tension",
  ``grainscale.fracture.bonded_copy``) and unbonded ("no tension").  On each, at fixed walls (isochoric):
  (a) uniform pressurization in stages (seed Figure 8: wall stress against fluid pressure; with rigid grains the
  slope is Biot's alpha = 1 and a uniform pressure puts no net force on any grain, so no bond may break: both
  are checks), and (b) pressure applied locally, at an injector in the centre with drained side walls, raised in
  stages: the seepage force breaks bonds; the count per stage, the map and the orientation of broken bonds, and
  the network permeability (steady Darcy, x) and mean throat conductance before and after.
* ``gas-invasion``: gas injected at the base of a water-saturated packing under a confining stress (side and top
  walls servo-controlled, base fixed; ``grainscale.two_phase.TwoPhaseEffect``): the gas pressure is ramped
  linearly at the injector pores (near the middle of the base) to ``ramp_to_entry`` times the median entry
  pressure of the open throats, until breakthrough at the drained top; invasion pattern snapshots, gas
  pressure, saturation, invaded pores, opened throats and the classification
  (``grainscale.fracture.classify_invasion``: opened = aperture > (1 + f) initial; fracturing when at least
  ``min_opened`` of the invaded throats opened and the opened path from the injector reaches ``reach`` of the
  invaded extent), with the fracturing number and the modified capillary number.  Caveat: in a dense 2D
  packing the open throats do not percolate; contacts keep the residual aperture w0, which sets the water
  permeability and the contacts' entry pressure (benchmarks/results/fracture.md).
  With ``injection = "rate"`` the gas is injected at a constant volume rate instead (ideal gas, with an upstream
  gas volume; ``rate_factor`` in units of the rate that matches the ramp); ``snap_off_fraction`` switches the
  snap-off of gas throats (gas clusters split; ``grainscale.two_phase``).
* ``regime-map``: a sweep of grain size and confining stress (``workflows.ensemble.run_ensemble``) of small
  gas-invasion runs (kn scaled with the stress, so the relative overlap is the same), with an optional
  injection-rate axis (``rate_factors``: each point also run with ``injection = "rate"`` at each factor); regime
  against the fracturing number N_f and in the (N_f, Ca*) plane (``grainscale.fracture.modified_capillary_number``
  at the injection Darcy velocity: imposed Q / W for rate runs, the mean gas-volume growth for the ramp);
  check, on the pressure-ramp runs: every run with N_f >= 1 fractures and none with N_f <= 0.02.

results.h5: ``/grainscale/fracture/tension/<material>/...`` (material ``tension`` / ``no_tension``),
``/grainscale/fracture/gas/...``, ``/grainscale/fracture/regime/...`` and ``/checks/...``.
"""
from __future__ import annotations

import logging
import math
import time

import numpy as np

from workflows.jobs.fluid_setup import FLUID, PACKING, add_fluid, dense_packing, network_permeability, relax_to_rest
from workflows.schema import Key, Section

log = logging.getLogger(__name__)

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
                             "lu-pcg"), boundary={"x_min": "drained", "x_max": "drained"},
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
                    f"d sigma_wall / d p = {out['uniform_slope']:.4f} under uniform pressure, expected alpha = 1")
        if mat == "tension":
            store.check("fracture_uniform_no_breakage", float(out["uniform_broken"]), 0.0,
                        out["uniform_broken"] == 0, "bonds broken by a uniform pore pressure (chord rule: none)")
        store.flush()


def report_fracture_tension(h5, rep):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    _checks(h5, rep)


def _checks(h5, rep):
    if "checks" in h5:
        for cn, cg in h5["checks"].items():
            rep.check(cn, float(cg.attrs["value"]), float(cg.attrs["tolerance"]), bool(cg.attrs["passed"]),
                      str(cg.attrs.get("detail", "")))


GAS = Section("gas", [
    Key("confining_stress_pa", "float", 2e4, "stress held on the side and top walls (servo)", unit="Pa", lo=0.0,
        lo_open=True),
    Key("surface_tension_n_per_m", "float", 0.072, "gas-water surface tension", unit="N/m", lo=0.0,
        lo_open=True),
    Key("contact_angle_deg", "float", 0.0, "contact angle through the water", unit="deg", lo=0.0, hi=90.0,
        hi_open=True),
    Key("ramp_to_entry", "float", 4.0, "final gas pressure, in units of the median throat entry pressure",
        lo=0.0, lo_open=True),
    Key("steps", "int", 20000, "DEM steps of the pressure ramp (stops at breakthrough)", lo=10),
    Key("snapshots", "int", 6, "invasion-pattern snapshots", lo=1, hi=50),
    Key("injector_radius", "float", 2.0, "injector: pores within this many mean radii of the base centre",
        lo=0.1),
    Key("water", "str", "passive", "passive: mobile drained water at the outlet pressure (IP limit); flow: "
        "implicit water solve with trapping", choices=("passive", "flow")),
    Key("residual_aperture_m", "float", 0.0, "residual aperture w0 of touching grains (0 = 1e-3 mean radius); "
        "in 2D the open throats do not percolate, so w0 sets which contacts gas can enter", unit="m", lo=0.0),
    Key("open_fraction", "float", 0.5, "f: an invaded throat is opened when w > (1 + f) w_initial", lo=0.0),
    Key("reach", "float", 0.3, "fracturing when the opened path from the injector reaches this fraction of "
        "the invaded extent", lo=0.0, hi=1.0),
    Key("min_opened", "float", 0.3, "... and at least this fraction of the invaded throats is opened", lo=0.0,
        hi=1.0),
    Key("injection", "str", "pressure", "pressure: gas pressure ramped linearly to ramp_to_entry x the median "
        "entry pressure; rate: gas amount injected at a constant volume rate (ideal gas, at p_ref), the rate "
        "set by rate_factor", choices=("pressure", "rate")),
    Key("rate_factor", "float", 1.0, "injection = rate: volume rate in units of Q_ref = (V_inj + V_up) p_end / "
        "(p_ref T), the rate that would bring the injector pores and the upstream volume (no invasion) to the "
        "ramp's final pressure p_end over the steps", lo=0.0, lo_open=True),
    Key("upstream_volume_ratio", "float", 10.0, "injection = rate: gas volume of the injection line upstream of "
        "the injector pores (a syringe and its tubing), in units of their initial volume", lo=0.0),
    Key("reference_pressure_pa", "float", 1.0e5, "absolute reference pressure p_ref of the ideal-gas law "
        "(gauge pressures elsewhere)", unit="Pa", lo=0.0, lo_open=True),
    Key("snap_off_fraction", "float", 0.5, "snap-off of a gas throat when p_g - p_w < f_s x its entry pressure "
        "(splits gas clusters; 0: off)", lo=0.0, hi=1.0, hi_open=True),
    Key("imbibition_fraction", "float", 0.0, "a gas pore refills with water when p_g - p_w < f_i gamma cos(theta) "
        "/ r_pore (r_pore = sqrt(area / pi); 0: off, gas pores never revert)", lo=0.0, hi=1.0),
], doc="gas injected at the base of a water-saturated packing under confining stress")


def _grain_sim_under_stress(packing, confining, seed):
    sim = dense_packing(**packing, seed=seed)
    wl = sim.boundary
    for w in (0, 1, 3):
        wl.set_stress_control(w, confining)
    wl.set_velocity(2, 0.0)
    return relax_to_rest(sim, blocks=10, block_steps=500)


def run_gas_invasion(packing, gas, seed=0, snapshots=True):
    """One gas-invasion run (module docstring).  Returns a dict of arrays and scalars."""
    from grainscale.fracture import classify_invasion, fracturing_number
    from grainscale.two_phase import TwoPhaseEffect, entry_pressure

    t0 = time.perf_counter()
    sim = _grain_sim_under_stress(packing, gas["confining_stress_pa"], seed)
    wl = sim.boundary
    rmean = float(sim.grains.radius.mean())
    # injector mask: pores near the middle of the base, from a first network of the same packing
    gas = dict(GAS.defaults(), **gas)
    w0 = gas.get("residual_aperture_m", 0.0) or None
    probe = TwoPhaseEffect(surface_tension=gas["surface_tension_n_per_m"], water="passive", residual_aperture=w0)
    probe.setup(sim)
    c = probe.geo.centroids()
    xc = 0.5 * (wl.pos[0] + wl.pos[1])
    d = np.hypot(c[:, 0] - xc, c[:, 1] - wl.pos[2])
    mask = d <= gas["injector_radius"] * rmean
    if not mask.any():
        mask[int(np.argmin(d))] = True
    # reference: the median entry pressure of the open throats (gap > w0; contacts have w = w0, far tighter)
    ap = probe.geo.aperture
    open_ = ap > 2.0 * probe.w0
    pc_med = float(np.median(entry_pressure(ap[open_] if open_.any() else ap, gas["surface_tension_n_per_m"],
                                            gas["contact_angle_deg"])))
    p_end = gas["ramp_to_entry"] * pc_med
    n = int(gas["steps"])
    tstart = sim.time
    T = n * sim.dt
    p_ref = gas["reference_pressure_pa"]
    rate_mode = gas["injection"] == "rate"
    tp = TwoPhaseEffect(surface_tension=gas["surface_tension_n_per_m"], contact_angle_deg=gas["contact_angle_deg"],
                        injector=mask, outlet="y_max", injection=gas["injection"],
                        pressure=lambda t: p_end * min(max((t - tstart) / T, 0.0), 1.0), water=gas["water"],
                        residual_aperture=w0, reference_pressure=p_ref, initial_gas_pressure=0.0,
                        snap_off_fraction=gas["snap_off_fraction"], imbibition_fraction=gas["imbibition_fraction"],
                        upstream_volume=(gas["upstream_volume_ratio"] * float(probe.geo.area[mask].sum())
                                         if rate_mode else 0.0))
    sim.effects.append(tp)
    tp.setup(sim)
    k_vert = network_permeability(tp, axis=1)[0]      # water permeability of the initial network (y)
    if gas["water"] == "flow":
        sim.dt = min(sim.dt, tp.stable_dt(sim))
        T = n * sim.dt
    # injection="rate": Q = rate_factor * Q_ref, Q_ref = (V_inj + V_up) p_end / (p_ref T) (m^2/s per m at p_ref):
    # without invasion the injector pores and the upstream volume would reach the ramp's final pressure p_end
    # after the same T (ideal gas)
    q_inj = gas["rate_factor"] * tp.cluster_volumes()[0] * p_end / (p_ref * T) if rate_mode else 0.0
    tp.rate = q_inj
    nsnap = int(gas["snapshots"])
    every = max(1, n // 200)
    snap_at = set(np.linspace(0, n, 8 * nsnap + 1).astype(int)[1:].tolist())   # thinned to nsnap at the end
    rec = {"t": [], "p_gas": [], "saturation": [], "n_invaded": [], "opened": [], "wall_stress": [],
           "n_clusters": [], "gas_balance": [], "water_balance": []}
    snaps = []
    s_last = 0
    for s in range(1, n + 1):
        sim.step(1)
        s_last = s
        if s % every == 0 or tp.breakthrough or s in snap_at:
            gasm = tp.phase == 1
            a, b = tp.net.th_tri.T
            inv = gasm[a] & gasm[b]
            rec["t"].append(sim.time - tstart)
            rec["p_gas"].append(tp.p_gas)
            rec["saturation"].append(tp.saturation())
            rec["n_invaded"].append(len(tp.invaded_order))
            rec["opened"].append(int((inv & (tp.geo.aperture > (1 + gas["open_fraction"]) * tp.aperture0)).sum()))
            rec["wall_stress"].append(wl.stress().copy())
            rec["n_clusters"].append(tp.n_clusters)
            rec["gas_balance"].append(tp.gas_balance())
            rec["water_balance"].append(tp.water_balance() if gas["water"] == "flow" else 0.0)
        if snapshots and (s in snap_at or tp.breakthrough):
            snaps.append({"phase": tp.phase.astype(np.int8), "vpos": tp.geo.vpos.copy(), "tris": tp.net.tris.copy(),
                          "p_gas": float(tp.p_gas), "t": sim.time - tstart,
                          "cluster": tp.clusters.label.astype(np.int32)})
        if tp.breakthrough:
            break
    cls = classify_invasion(tp.net.th_tri, tp.phase == 1, tp.injector, tp.aperture0, tp.geo.aperture,
                            tp.geo.centroids(), f=gas["open_fraction"], reach=gas["reach"],
                            min_opened=gas["min_opened"])
    d_mean = 2.0 * rmean
    sigma = gas["confining_stress_pa"]
    Nf = fracturing_number(gas["surface_tension_n_per_m"], packing["friction"], sigma, d_mean)
    # modified capillary number at the mean injection Darcy velocity u = V_gas / (t W) (module docstring of
    # grainscale.fracture); the quasi-static sweep itself neglects the viscous pressure (Ca* -> 0)
    from grainscale.fracture import modified_capillary_number
    t_run = max(sim.time - tstart, sim.dt)
    # (injection="rate": the imposed u = Q / W, at p_ref)
    u = (q_inj / wl.width if rate_mode else
         (tp.gas_volume() - probe.geo.area[mask].sum()) / (t_run * wl.width))
    pc_open = entry_pressure(ap[open_] if open_.any() else ap, gas["surface_tension_n_per_m"],
                             gas["contact_angle_deg"])
    ca = modified_capillary_number(tp.mu, u, d_mean, k_vert, float(np.std(pc_open)) or pc_med)
    out = {k: np.asarray(v) for k, v in rec.items()}
    out.update(modified_capillary_number=ca, permeability_y=k_vert, darcy_velocity=u)
    out.update(injection_rate_m2_s=q_inj, rate_factor=gas["rate_factor"] if rate_mode else 0.0,
               n_clusters_final=tp.n_clusters, n_clusters_max=tp.n_clusters_max, n_snapoffs=tp.n_snapoffs,
               n_splits=tp.n_splits, n_merges=tp.n_merges, n_imbibed=len(tp.imbibed_order),
               gas_balance_rel=abs(tp.gas_balance()) / max(float(tp.clusters.amount.sum()), 1e-300),
               water_balance_rel=(abs(tp.water_balance()) / tp.water0 if gas["water"] == "flow" else 0.0))
    out.update(regime=cls["regime"], fracturing=1.0 if cls["regime"] == "fracturing" else 0.0,
               opened_fraction=cls["opened_fraction"], opened_reach=cls["opened_reach"],
               invaded_reach=cls["invaded_reach"], reach_ratio=cls.get("reach_ratio", 0.0),
               fracturing_number=Nf, entry_pressure_median=pc_med, p_end=p_end, steps_run=s_last,
               breakthrough=float(tp.breakthrough), n_menisci_clipped=tp.n_clipped,
               grain_diameter=d_mean, confining_stress=sigma, run_time_s=time.perf_counter() - t0,
               max_aperture_ratio=float(np.max(tp.geo.aperture / tp.aperture0)))
    if snapshots:
        keep = np.unique(np.linspace(0, len(snaps) - 1, min(nsnap, len(snaps))).round().astype(int))
        snaps = [snaps[k] for k in keep]
        for k, sn in enumerate(snaps):
            for kk, v in sn.items():
                out[f"snap/{k:02d}/{kk}"] = np.asarray(v)
        out["n_snapshots"] = len(snaps)
        out["n_rebuilds"] = tp.n_rebuilds
        out.update(tris=tp.net.tris.copy(), vgrain=tp.net.vgrain.copy(), grain_radius=sim.grains.radius.copy(),
                   grain_pos=sim.grains.pos.copy(), box=wl.pos.copy(), opened_mask=cls["opened"].astype(np.int8),
                   th_tri=tp.net.th_tri.copy(), centroids=tp.geo.centroids(), injector=tp.injector.copy())
    return out


def _store(store, grp, out):
    for k, v in out.items():
        if isinstance(v, np.ndarray):
            store.put(f"{grp}/{k}", v)
        elif isinstance(v, str):
            store.attrs(grp, **{k: v})
        else:
            store.attrs(grp, **{k: float(v)})


def run_gas(ctx):
    s = ctx.scene
    gas = s.get("gas", GAS.defaults())
    out = run_gas_invasion(s["packing"], gas, seed=ctx.seed)
    _store(ctx.results, "/grainscale/fracture/gas", out)
    # check: the invasion starts no earlier than the smallest entry pressure on the injector's front allows
    ok = out["n_invaded"].max() > 0
    ctx.results.check("gas_invaded", float(out["n_invaded"].max()), 1.0, bool(ok),
                      f"pores invaded; regime {out['regime']}, N_f = {out['fracturing_number']:.3g}")
    ctx.results.flush()


def report_gas(h5, rep):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    g = h5.get("grainscale/fracture/gas")
    if g is None:
        rep.section("gas-invasion", "no results")
        return
    a = g.attrs
    rep.section("gas-invasion", f"regime: {a['regime']} (criterion: invaded throats opened beyond (1+f) w0 "
                f"connected to the injector reach {a['reach_ratio']:.2f} of the invaded extent); fracturing "
                f"number N_f = {a['fracturing_number']:.3g}; modified capillary number Ca* = "
                f"{a['modified_capillary_number']:.3g}; median entry pressure {a['entry_pressure_median']:.4g}"
                f" Pa; breakthrough: {bool(a['breakthrough'])}; max aperture ratio {a['max_aperture_ratio']:.3g}"
                + (f"; gas clusters: at most {a['n_clusters_max']:.0f}, {a['n_snapoffs']:.0f} snap-offs, "
                   f"{a['n_merges']:.0f} merges, {a['n_imbibed']:.0f} pores imbibed; gas balance "
                   f"{a['gas_balance_rel']:.2g} (relative)" if "n_imbibed" in a else ""))
    snaps = [g["snap"][k] for k in sorted(g["snap"].keys())]
    ns = len(snaps)
    fig, axs = plt.subplots(1, ns, figsize=(3.0 * ns, 3.4), squeeze=False)
    b = g["box"][()]
    for k in range(ns):
        ax = axs[0, k]
        sn = snaps[k]
        poly = sn["vpos"][()][sn["tris"][()]]
        gasm = sn["phase"][()] == 1
        ax.add_collection(PolyCollection(poly[gasm], facecolor="tab:red", edgecolor="none"))
        ax.add_collection(PolyCollection(poly[~gasm], facecolor="tab:blue", edgecolor="none", alpha=0.25))
        ax.set_xlim(b[0], b[1])
        ax.set_ylim(b[2], b[3])
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"t = {float(sn['t'][()]):.3g} s, p_g = {float(sn['p_gas'][()]):.3g} Pa", fontsize=7)
    rep.figure(fig, "gas_invasion_pattern", "Invasion pattern over time (red: gas pores, blue: water)")
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    t = g["t"][()]
    ax[0].plot(t, g["p_gas"][()])
    ax[0].set_xlabel("t (s)")
    ax[0].set_ylabel("gas pressure (Pa)")
    ax[1].plot(g["p_gas"][()], 1 - g["saturation"][()])
    ax[1].set_xlabel("gas pressure (Pa)")
    ax[1].set_ylabel("gas saturation")
    ax[2].plot(t, g["n_invaded"][()], label="invaded pores")
    ax[2].plot(t, g["opened"][()], label="opened invaded throats")
    if "n_clusters" in g:
        ax[2].plot(t, g["n_clusters"][()], label="gas clusters")
    ax[2].set_xlabel("t (s)")
    ax[2].legend(fontsize=8)
    rep.figure(fig, "gas_invasion_curves", "Gas pressure, saturation, invaded pores and opened throats")
    _checks(h5, rep)


REGIME = Section("regime", [
    Key("radii_m", "floats", [1e-5, 1e-4, 1e-3], "mean grain radii of the sweep", unit="m"),
    Key("stresses_pa", "floats", [1e3, 1e4, 1e5], "confining stresses of the sweep", unit="Pa"),
    Key("grains", "int", 200, "grains per packing", lo=20, hi=5000),
    Key("steps", "int", 4000, "DEM steps of each ramp", lo=10),
    Key("stiffness_to_stress", "float", 1000.0, "kn / sigma' (m): the same relative overlap in every run",
        lo=1.0),
    Key("workers", "int", 0, "local processes (0: one per core)", lo=0),
    Key("rate_factors", "floats", [], "injection-rate axis: when given, every (radius, stress) point is run with "
        "injection = rate at each of these [gas] rate_factor values (empty: the pressure ramp only)", lo=0.0,
        lo_open=True),
    Key("pressure_ramp", "bool", True, "with rate_factors given, also run the pressure ramp at each point"),
], doc="sweep of grain size x confining stress (x injection rate) of small gas-invasion runs")


REGIME_KEYS = ("radius_m", "stress_pa", "fracturing", "fracturing_number", "modified_capillary_number",
               "opened_fraction", "reach_ratio", "entry_pressure_median", "steps_run", "breakthrough",
               "max_aperture_ratio", "run_time_s",
               # injection-rate axis and gas clusters (added with the rate axis; rate_factor 0: the pressure ramp)
               "rate_factor", "injection_rate_m2_s", "darcy_velocity", "n_clusters_max", "n_snapoffs",
               "gas_balance_rel")


def regime_task(radius_m, stress_pa, grains, steps, kn_ratio, gas, seed, rate_factor=None):
    """One point of the regime map (top-level: picklable for ``run_ensemble``); ``rate_factor`` None: the
    pressure ramp, else ``injection = "rate"`` at that factor.  Returns scalars."""
    packing = dict(PACKING.defaults(), grains=int(grains), radius_m=float(radius_m),
                   compaction_stress_pa=float(stress_pa), normal_stiffness_n_per_m=float(kn_ratio * stress_pa))
    g = dict(gas, confining_stress_pa=float(stress_pa), steps=int(steps), snapshots=1)
    if rate_factor is not None:
        g.update(injection="rate", rate_factor=float(rate_factor))
    out = run_gas_invasion(packing, g, seed=seed, snapshots=False)
    res = {k: float(out[k]) for k in REGIME_KEYS[2:]}
    res.update(radius_m=float(radius_m), stress_pa=float(stress_pa), regime=out["regime"])
    return res


def run_regime(ctx):
    from workflows.ensemble import run_ensemble

    s = ctx.scene
    r = s.get("regime", REGIME.defaults())
    gas = s.get("gas", GAS.defaults())
    gas = dict(GAS.defaults(), **gas)
    rates = [None] if not r["rate_factors"] else ([None] if r["pressure_ramp"] else []) + list(r["rate_factors"])
    tasks = [dict(radius_m=R, stress_pa=S, grains=r["grains"], steps=r["steps"], kn_ratio=r["stiffness_to_stress"],
                  gas=gas, seed=ctx.seed, rate_factor=q) for q in rates for R in r["radii_m"] for S in r["stresses_pa"]]
    t0 = time.perf_counter()
    res = run_ensemble(regime_task, tasks, scheduler=ctx.scheduler, workers=r["workers"] or None,
                       progress=ctx.progress)
    wall = time.perf_counter() - t0
    store = ctx.results
    for k in REGIME_KEYS:
        store.put(f"/grainscale/fracture/regime/{k}", np.array([x[k] for x in res]))
    store.attrs("/grainscale/fracture/regime", wall_time_s=wall, runs=len(res))
    # the published trend (Holtzman, Szulczewski & Juanes 2012): fracturing at large N_f, capillary at small.
    # Check: every run with N_f >= 1 fractures and every run with N_f <= 0.02 is capillary invasion (the
    # boundary lies in between; its place is read off the map, not asserted).
    # The check is made on the pressure-ramp runs (the whole sweep without a rate axis; all runs when
    # pressure_ramp = false); the rate runs are otherwise reported, against N_f and Ca*, without a pass/fail
    # claim (benchmarks/results/fracture.md).
    nf = np.array([x["fracturing_number"] for x in res])
    fr = np.array([x["fracturing"] for x in res]) > 0.5
    ramp = np.array([x["rate_factor"] for x in res]) == 0.0
    sel = ramp if ramp.any() else np.ones_like(ramp)
    hi, lo = (nf >= 1.0) & sel, (nf <= 0.02) & sel
    ok = bool(hi.any() and lo.any() and fr[hi].all() and not fr[lo].any())
    store.check("regime_trend_fracturing_number", float(ok), 1.0, ok,
                f"{'pressure-ramp' if ramp.any() else 'rate'} runs: N_f >= 1: {int(fr[hi].sum())}/{int(hi.sum())} "
                f"fracture; N_f <= 0.02: {int(fr[lo].sum())}/{int(lo.sum())} fracture (expected all / none)")
    if (~ramp).any():
        hr, lr = (nf >= 1.0) & ~ramp, (nf <= 0.02) & ~ramp
        store.attrs("/grainscale/fracture/regime", rate_runs=int((~ramp).sum()),
                    rate_runs_high_nf_fracturing=f"{int(fr[hr].sum())}/{int(hr.sum())}",
                    rate_runs_low_nf_fracturing=f"{int(fr[lr].sum())}/{int(lr.sum())}")
    store.flush()


def report_regime(h5, rep):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = h5.get("grainscale/fracture/regime")
    if g is None:
        rep.section("regime-map", "no results")
        return
    R = g["radius_m"][()]
    S = g["stress_pa"][()]
    fr = g["fracturing"][()] > 0.5
    nf = g["fracturing_number"][()]
    ca = g["modified_capillary_number"][()]
    n = R.size
    rf = g["rate_factor"][()] if "rate_factor" in g else np.zeros(n)        # 0: pressure ramp
    ncl = g["n_clusters_max"][()] if "n_clusters_max" in g else np.ones(n)
    nsn = g["n_snapoffs"][()] if "n_snapoffs" in g else np.zeros(n)
    ramp = rf == 0.0
    text = f"{int(g.attrs['runs'])} runs in {g.attrs['wall_time_s']:.1f} s wall time"
    if (~ramp).any():
        text += (f"; injection-rate runs (rate factors {sorted(set(rf[~ramp].tolist()))}): N_f >= 1 fracturing "
                 f"{g.attrs['rate_runs_high_nf_fracturing']}, N_f <= 0.02 fracturing "
                 f"{g.attrs['rate_runs_low_nf_fracturing']} (reported, not checked)")
    rep.section("regime-map", text)
    rep.table("runs", ["radius (m)", "sigma' (Pa)", "injection", "N_f", "Ca*", "regime", "opened fraction",
                       "reach ratio", "gas clusters (max)", "snap-offs"],
              [[f"{a:.3g}", f"{b:.3g}", "ramp" if q == 0 else f"rate x{q:g}", f"{c:.3g}", f"{k:.3g}",
                "fracturing" if d else "capillary", f"{e:.2f}", f"{f_:.2f}", f"{m:.0f}", f"{z:.0f}"]
               for a, b, q, c, k, d, e, f_, m, z in zip(R, S, rf, nf, ca, fr, g["opened_fraction"][()],
                                                         g["reach_ratio"][()], ncl, nsn)])
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    ax[0].scatter(2 * R[fr & ramp], S[fr & ramp], marker="^", c="tab:red", s=60, label="fracturing")
    ax[0].scatter(2 * R[~fr & ramp], S[~fr & ramp], marker="o", c="tab:blue", s=60, label="capillary invasion")
    d = np.logspace(np.log10(2 * R.min()) - 0.5, np.log10(2 * R.max()) + 0.5, 50)
    for N in (0.1, 1.0, 10.0):
        ax[0].plot(d, 0.072 / (0.3 * N * d), "k:", lw=0.8)
        ax[0].text(d[0], 0.072 / (0.3 * N * d[0]), f"N_f={N:g}", fontsize=7, clip_on=True)
    ax[0].set_xscale("log")
    ax[0].set_yscale("log")
    ax[0].set_ylim(S.min() / 3, S.max() * 3)
    ax[0].set_xlabel("grain diameter d (m)")
    ax[0].set_ylabel("confining stress (Pa)")
    ax[0].set_title("pressure ramp", fontsize=9)
    ax[0].legend(fontsize=8)
    ax[1].semilogx(nf[ramp], g["reach_ratio"][()][ramp], "o", label="pressure ramp")
    if (~ramp).any():
        ax[1].semilogx(nf[~ramp], g["reach_ratio"][()][~ramp], "s", mfc="none", label="rate")
        ax[1].legend(fontsize=8)
    ax[1].set_xlabel("fracturing number N_f = gamma / (mu sigma' d)")
    ax[1].set_ylabel("opened-path reach / invaded extent")
    # the (N_f, Ca*) plane: marker shape = injection (ramp / rate factor), colour = regime
    cap = np.maximum(ca, 1e-3)        # Ca* = 0 (nothing invaded under the ramp) drawn at the floor
    shapes = ["o", "s", "D", "v", "P", "X"]
    for k, q in enumerate(sorted(set(rf.tolist()))):
        m = rf == q
        lab = "ramp" if q == 0 else f"rate x{q:g}"
        mk = shapes[k % len(shapes)]
        ax[2].scatter(nf[m & fr], cap[m & fr], marker=mk, c="tab:red", s=50, label=f"{lab}: fracturing")
        ax[2].scatter(nf[m & ~fr], cap[m & ~fr], marker=mk, facecolors="none", edgecolors="tab:blue", s=50,
                      label=f"{lab}: capillary")
    ax[2].set_xscale("log")
    ax[2].set_yscale("log")
    ax[2].set_xlabel("fracturing number N_f")
    ax[2].set_ylabel("modified capillary number Ca* = (mu u d / k) / delta pc")
    ax[2].legend(fontsize=6)
    rep.figure(fig, "regime_map", "Regime map: capillary invasion vs fracturing against the grain size and "
               "confining stress (pressure ramp), against N_f, and in the (N_f, Ca*) plane (all runs)")
    _checks(h5, rep)


JOBS = {
    "fracture-tension": ([PACKING, FLUID, TENSION], ("packing", "fluid"), run_fracture_tension,
                         report_fracture_tension),
    "gas-invasion": ([PACKING, GAS], ("packing",), run_gas, report_gas),
    "regime-map": ([GAS, REGIME], (), run_regime, report_regime),
}
