"""Jobs for the seed's four validation scenes of the pore fluid coupled to the grains (seed quarterly report,
Subtask 4.1, Figures 4-7).  Each builds a compacted packing (random placement + servo-wall compaction,
``grainscale.packing.compact``), adds ``grainscale.fluid_effect.FluidEffect`` and checks an analytic expectation:

* ``isochoric-pressurization``: fixed walls, pore pressure raised in stages (uniform injection); the total wall
  stress rises by ``alpha dp`` with ``alpha = 1`` (rigid grains, EQUATIONS.md: Biot with incompressible grains)
  while the effective (contact) stress is unchanged.  Check: fitted slope d sigma_wall / d p within 2 % of 1.
* ``inflow-outflow``: sealed sample with fixed walls (grains held: a rigid skeleton, the seed's "rigid grains"
  storage) fed then drained through the bottom wall in volume steps;
  each plateau ``dp = M dVf / V`` with ``M = Kf / phi`` (rigid grains, fixed walls: the pore volume is fixed), and
  the outflow returns the sample to its start.  Checks: plateaus within 2 %, return within 1 % of the peak.
  With ``[inflow_outflow] grains_free = true`` (the shipped scene) the grains are free and the top wall holds a
  constant total stress: ``dp = dVf / (S V)``, ``S = phi / Kf + b / E_oed`` (``fluid_free``), the sample brought
  to rest before sealing (``fluid_start``); checks ``plateau_storage`` (plateaus and return, the scene's
  tolerance) and ``sealed_drift`` (the sealed sample at rest over the test's duration, <= 1e-3 of the plateaus).
* ``uniaxial-pressurization``: grains held fixed, pressure stepped on the x_min face; width-averaged p(x, t)
  against the 1D diffusion series ``p/p1 = 1 - sum 4/((2n+1) pi) sin((2n+1) pi x/(2L)) exp(-(2n+1)^2 pi^2 D t/(4L^2))``
  (sealed far end), ``D = k M / mu`` with k from a steady Darcy solve on the same network and ``M = Kf / phi``.
  Check: relative L2 error <= 5 %.
* ``consolidation``: the packing is first preloaded to ``base + preload_ratio * load`` and unloaded
  (``overconsolidate``: the test then runs on the nearly elastic reloading branch); drained top, step load on the
  top wall (load-controlled by a PI servo whose gain is set by the contact stiffness of the wall's grains),
  Terzaghi with ``c = (k/mu) / (b/E_oed + 1/M)`` from E_oed measured by a drained load step on the same packing
  and k from a steady Darcy solve.  ``b = d(pore area) / d(box area)`` is measured in
  the same dry step: the network's pore area is the void (overlap lenses added back), so a compression shrinks the
  box by more than the pore space (the lenses grow; ~11 % at kn/p = 100, upscaling.rve), while the fluid force
  (chord rule + throat shear) keeps alpha = 1 on the stress side.  The fluid expelled per unit strain is
  therefore b, not 1.  Terzaghi is superposed over the load the servo wall applied (``terzaghi_history``; the PI
  wall overshoots the step by up to 5 % for a few hundred steps).  Checks: settlement error <= 5 % of the final
  settlement for Tv >= 0.02; deep pore pressure (area average over the lowest 15 % of the drainage length) right
  after loading within 2.5 % of the load of Terzaghi's, "right after" being the window where Terzaghi's
  band-averaged pressure for the step is still >= 0.99 B q (Tv < ~0.06), and the two plateaus (maxima) in it
  compared.  The whole pressure curve (``p_analytic``) is stored and its largest deviation over Tv >= 0.02
  reported (``p_curve_err``), and the step-load references too (``analytic_step``, ``p_analytic_step``,
  ``err_step``).

Every packing is compacted with its result checked (``fluid_start.compacted_packing``: a compaction that does not
jam is a scene error), and a consolidation whose step budget cannot reach ``t_end_tc`` is refused before it runs
(``check_step_budget``).

The coupled runs take their local damping relative to the neighbours' mean velocity (``[fluid]
damping_reference``, set by ``add_fluid``): PFC's rule holds part of the load against a creeping column.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from workflows.jobs.consolidation_periodic import PERIODIC_KEYS, run_periodic_job, with_periodic
from workflows.jobs.consolidation_reference import (diffusion_1d, load_history, profile_against_terzaghi,
                                                    terzaghi_degree, terzaghi_history, terzaghi_pressure)
from workflows.jobs.fluid_setup import (FLUID, PACKING, PRESSURE_INTERVAL_LIMIT, add_fluid, dense_packing,
                                        drained_oedometric_modulus, fix_walls_and_rest, load_top,
                                        network_permeability, overconsolidate, relax_to_rest)
from workflows.jobs.fluid_free import (consolidation_wall_mass, dead_load_top, inflow_outflow_free_checks,
                                       run_inflow_outflow_free)
from workflows.jobs.fluid_start import check_step_budget, compacted_packing, equilibrate
from workflows.report import pyplot, report_checks
from workflows.schema import Key, Section

log = logging.getLogger(__name__)

# the building blocks and references live in fluid_setup and consolidation_reference; re-exported here for the
# scripts that import them from this module
__all__ = ["JOBS", "run_isochoric", "run_inflow_outflow", "run_uniaxial", "run_consolidation", "ISO", "INOUT",
           "UNI", "CONS", "run_inflow_outflow_free", "check_step_budget", "FLUID", "PACKING",
           "PRESSURE_INTERVAL_LIMIT", "add_fluid", "dense_packing",
           "drained_oedometric_modulus", "fix_walls_and_rest", "load_top", "network_permeability", "overconsolidate",
           "relax_to_rest", "diffusion_1d", "load_history", "terzaghi_degree", "terzaghi_history", "terzaghi_pressure"]

ISO = Section("isochoric", [
    Key("stages_pa", "floats", [2e4, 4e4, 6e4, 8e4, 1e5], "pore pressure of each stage", unit="Pa"),
    Key("steps_per_stage", "int", 1500, "DEM steps to relax each stage", lo=1),
    Key("tolerance", "float", 0.02, "relative tolerance on d sigma / d p = 1", lo=0.0),
])
INOUT = Section("inflow_outflow", [
    Key("volume_steps", "floats", [1e-6, 1e-6, -1e-6, -1e-6], "injected fluid per step, fraction of pore area",
        unit="-"),
    Key("injection_steps", "int", 400, "DEM steps over which each volume is injected", lo=1),
    Key("rest_steps", "int", 600, "DEM steps of each plateau", lo=1),
    Key("tolerance", "float", 0.02, "relative tolerance of the plateaus", lo=0.0),
    Key("grains_free", "bool", False, "free grains, top wall at constant stress (plateau dp = dVf / (S V), "
        "S = phi / Kf + b / E_oed); false: grains held (rigid skeleton, dp = Kf dVf / Vp)"),
    Key("preload_pa", "float", 3e4, "free grains: preload above the compaction stress before the test (the "
        "test then runs on an unloading/reloading branch)", unit="Pa", lo=0.0),
])
UNI = Section("uniaxial", [
    Key("pressure_pa", "float", 1e4, "pressure step on the x_min face", unit="Pa"),
    Key("t_end_tc", "float", 0.5, "duration in units of L^2 / D", lo=0.0, lo_open=True),
    Key("n_steps", "int", 2000, "time steps (grains fixed, so the step is the flow's)", lo=10),
    Key("tolerance", "float", 0.05, "relative L2 tolerance", lo=0.0),
])
CONS = Section("consolidation", [
    Key("load_pa", "float", 2e4, "step load on the top wall", unit="Pa", lo=0.0, lo_open=True),
    Key("t_end_tc", "float", 1.0, "duration in units of H^2 / c", lo=0.0, lo_open=True),
    Key("max_steps", "int", 60000, "cap on DEM steps", lo=100),
    Key("tolerance", "float", 0.05, "settlement error tolerance (fraction of the final settlement)", lo=0.0),
    Key("preload_ratio", "float", 1.5, "preload above the base stress before the test, in units of the load "
        "(0 = none: the test then starts on the virgin compression branch)", lo=0.0, hi=100.0),
    Key("pressure_tolerance", "float", 0.025, "deep pore pressure after loading vs B * load, fraction of the "
        "load", lo=0.0),
    Key("load_control", "str", "servo", "how the top wall applies the load: a PI servo (load_top) or a dead load "
        "(a wall body pushed by the load, fluid_free.dead_load_top)", choices=("servo", "dead")),
] + PERIODIC_KEYS)


# ---------------------------------------------------------------------------------------------- the four runs
def run_isochoric(packing: dict, fluid: dict, stages_pa, steps_per_stage, seed=0):
    sim = compacted_packing(packing, seed=seed)
    wl = sim.boundary
    p_range = float(np.max(np.abs(stages_pa)))
    rest = equilibrate(sim, float(fluid["bulk_modulus_pa"]), p_range,
                       damping_reference=fluid.get("damping_reference", "neighbours"))
    fl = add_fluid(sim, fluid)
    # the sealed sample at rest over the test's duration: its pressure must stay within 1e-3 of the stages' range
    p_hold = fl.mean_pressure()
    sim.step(int(steps_per_stage) * len(stages_pa))
    drift = abs(fl.mean_pressure() - p_hold) / p_range
    s0 = wl.stress().copy()
    out = {"p": [0.0], "wall_stress": [s0], "eff_stress": [s0]}
    for ps in stages_pa:
        fl.set_uniform_pressure(ps)
        sim._forces_valid = False
        sim.step(int(steps_per_stage))
        pm = fl.mean_pressure()
        s = wl.stress().copy()
        # effective (contact) part: total minus the fluid load on the walls, p times the wall lengths
        out["p"].append(pm)
        out["wall_stress"].append(s)
        out["eff_stress"].append(s - pm)
    out = {k: np.asarray(v) for k, v in out.items()}
    mean_s = out["wall_stress"].mean(axis=1)
    slope = float(np.polyfit(out["p"], mean_s, 1)[0])
    out["slope"] = slope
    out["porosity"] = float(fl.geo.area.sum() / wl.area)
    out["n_rebuilds"] = fl.n_rebuilds
    out["targets"] = np.asarray(stages_pa, float)
    out["sealed_drift"] = drift
    out.update(rest.attrs(), grains_free=True)
    return out


def run_inflow_outflow(packing: dict, fluid: dict, volume_steps, injection_steps, rest_steps, seed=0,
                       rigid=True):
    sim = compacted_packing(packing, seed=seed)
    if rigid:
        # a rigid skeleton (grains held): the pore volume is fixed, so the storage is exactly phi / Kf
        sim.grains.fixed[:] = True
        sim.grains.vel[:] = 0.0
    fl = add_fluid(sim, fluid, boundary={"y_min": "fed"})
    Vp = float(fl.geo.area.sum())
    phi = Vp / sim.boundary.area
    M = fl.kf / phi
    rate = {"q": 0.0}
    fl.fed_flux["y_min"] = lambda t: rate["q"]
    probe = np.linspace(0, fl.net.n_pores - 1, 4).astype(int)
    th = int(np.argmax(fl.geo.cond))
    rec = {"t": [], "p_mean": [], "p_probe": [], "V_probe": [], "q_throat": [], "injected": []}

    t0 = sim.time

    def record():
        rec["t"].append(sim.time - t0)
        rec["p_mean"].append(fl.mean_pressure())
        rec["p_probe"].append(fl.p[probe].copy())
        rec["V_probe"].append(fl.geo.area[probe].copy())
        i, j = fl.net.th_tri[th]
        rec["q_throat"].append(fl.geo.cond[th] * (fl.p[i] - fl.p[j]))
        rec["injected"].append(fl.source_volume)

    record()
    plateaus = []
    expected = []
    cum = 0.0
    for dv in volume_steps:
        vol = dv * Vp
        rate["q"] = vol / (injection_steps * sim.dt)
        for _ in range(injection_steps // 10):
            sim.step(10)
            record()
        rate["q"] = 0.0
        for _ in range(rest_steps // 10):
            sim.step(10)
            record()
        cum += vol
        plateaus.append(fl.mean_pressure())
        expected.append(M * cum / sim.boundary.area)
    rec = {k: np.asarray(v) for k, v in rec.items()}
    rec.update(plateaus=np.asarray(plateaus), expected=np.asarray(expected), M=M, phi=phi,
               spread=float(fl.p.max() - fl.p.min()))
    return rec


def run_uniaxial(packing: dict, fluid: dict, pressure_pa, t_end_tc, n_steps, seed=0):
    sim = compacted_packing(packing, seed=seed)
    sim.grains.fixed[:] = True
    sim.grains.vel[:] = 0.0
    at_sealing = dict(unbalanced_force_ratio_at_sealing=sim.unbalanced_force_ratio(),
                      kinetic_energy_at_sealing_j_per_m=sim.kinetic_energy())
    fl = add_fluid(sim, fluid, boundary={"x_min": "drained"}, drained_pressure={"x_min": 0.0})
    k, L_eff, x_in = network_permeability(fl, axis=0)
    phi = float(fl.geo.area.sum() / sim.boundary.area)
    M = fl.kf / phi
    D = k * M / fl.mu
    L = float(sim.boundary.pos[1] - x_in)
    T = L * L / D
    fl.drained_pressure["x_min"] = pressure_pa
    sim.dt = t_end_tc * T / n_steps
    c = fl.geo.centroids()
    nb = 12
    edges = np.linspace(x_in, sim.boundary.pos[1], nb + 1)
    which = np.clip(np.searchsorted(edges, c[:, 0]) - 1, 0, nb - 1)
    xb = 0.5 * (edges[1:] + edges[:-1]) - x_in
    out_t = t_end_tc * T * np.array([0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0])
    prof = []
    times = []
    k_out = 0
    t0 = sim.time
    for s in range(n_steps):
        sim.step(1)
        while k_out < len(out_t) and sim.time - t0 >= out_t[k_out] * (1 - 1e-9):
            w = fl.geo.area
            num = np.bincount(which, weights=w * fl.p, minlength=nb)
            den = np.bincount(which, weights=w, minlength=nb)
            prof.append(num / den / pressure_pa)
            times.append(sim.time - t0)
            k_out += 1
    prof = np.asarray(prof)
    times = np.asarray(times)
    ana = diffusion_1d(xb, times, L, D)
    l2 = float(np.sqrt(((prof - ana) ** 2).sum() / (ana ** 2).sum()))
    return dict(x=xb, t=times, profile=prof, analytic=ana, l2=l2, k=k, D=D, L=L, M=M, phi=phi, T=T, **at_sealing)


def run_consolidation(packing: dict, fluid: dict, load_pa, t_end_tc, max_steps, seed=0, preload_ratio=1.5,
                      load_control="servo", n_bands=10):
    sim = compacted_packing(packing, seed=seed)
    wl = sim.boundary
    base = packing["compaction_stress_pa"]
    overconsolidate(sim, base, base + preload_ratio * load_pa)
    # oedometric modulus: a drained (dry) load step of the same size on a copy of the state
    state = sim.state_dict()
    E_oed, b = drained_oedometric_modulus(sim, base, load_pa, volume_coupling=True)
    sim.load_state_dict(state)
    sim._forces_valid = False
    at_sealing = dict(unbalanced_force_ratio_at_sealing=sim.unbalanced_force_ratio(),
                      kinetic_energy_at_sealing_j_per_m=sim.kinetic_energy())
    fl = add_fluid(sim, fluid, boundary={"y_max": "drained"}, drained_pressure={"y_max": 0.0})
    k, L_eff, y_in = network_permeability(fl, axis=1)
    phi = float(fl.geo.area.sum() / wl.area)
    M = fl.kf / phi
    H_box = float(wl.pos[3] - wl.pos[2])
    # drainage length: from the base to the centroid layer of the drained (Dirichlet) top pores
    top = fl.fixed
    H = float(np.average(fl.geo.centroids()[top, 1], weights=fl.geo.area[top]) - wl.pos[2])
    # storage: the pore area lost per unit strain is b (not 1: overlap lenses), fluid compressibility 1/M
    c = (k / fl.mu) / (b / E_oed + 1.0 / M)
    Tc = H * H / c
    s_inf = load_pa * H_box / E_oed
    B = b * M / (b * M + E_oed)
    y0 = wl.pos[3]
    y_deep = wl.pos[2] + 0.15 * H
    rec = {"t": [], "settle": [], "p_deep": [], "sigma_total": [], "pore_area": [], "box_area": []}
    check_step_budget(t_end_tc, Tc, sim.dt, max_steps, k, fluid)
    n = min(max_steps, int(math.ceil(t_end_tc * Tc / sim.dt)))
    every = max(1, n // 400)
    top_load = np.zeros(n)          # the load the wall applied, every step
    count = [0]

    t0 = sim.time

    def cb():
        top_load[count[0]] = wl.stress()[3] - base
        count[0] += 1
        if (count[0] - 1) % every:
            return
        rec["t"].append(sim.time - t0)
        rec["settle"].append(y0 - wl.pos[3])
        deep = fl.geo.centroids()[:, 1] < y_deep      # recomputed: the network may have been rebuilt
        rec["p_deep"].append(float(np.average(fl.p[deep], weights=fl.geo.area[deep])))
        rec["sigma_total"].append(float(wl.stress()[3]))
        rec["pore_area"].append(float(fl.geo.area.sum()))
        rec["box_area"].append(float(wl.area))

    # pressure profile: area-averaged p in n_bands depth bands of the drainage length, every record
    z_edges = np.linspace(0.0, H, n_bands + 1)          # z from the drained face (top) down
    profile = []

    def cb_profile():
        cb()
        if (count[0] - 1) % every == 0:
            cc = fl.geo.centroids()
            z = (wl.pos[2] + H) - cc[:, 1]
            which = np.clip(np.searchsorted(z_edges, z) - 1, 0, n_bands - 1)
            num = np.bincount(which, weights=fl.geo.area * fl.p, minlength=n_bands)
            den = np.bincount(which, weights=fl.geo.area, minlength=n_bands)
            profile.append(num / np.maximum(den, 1e-300))

    if load_control == "dead":
        E_u = E_oed + b * M
        dead_load_top(sim, base + load_pa, cb_profile, n, consolidation_wall_mass(sim, E_u))
    else:
        load_top(sim, base + load_pa, cb_profile, n, every=1)
    rec = {kk: np.asarray(v) for kk, v in rec.items()}
    Tv = rec["t"] / Tc
    Tv_load = (np.arange(n) + 1.0) * sim.dt / Tc
    # Terzaghi for the load the wall applied (terzaghi_history; the step-load figures are kept as *_step):
    # instantaneous (undrained) settlement s_u = q H / (E_oed + b M), then Terzaghi between s_u and s_inf
    s_u = load_pa * H_box / (E_oed + b * M)
    q_now = load_history(Tv_load, top_load)(Tv)
    ana = (s_u * q_now + (s_inf - s_u) * terzaghi_history(Tv, Tv_load, top_load, terzaghi_degree)) / load_pa
    ana_step = s_u + (s_inf - s_u) * terzaghi_degree(Tv)
    sel = Tv >= 0.02

    def max_dev(x, ref, scale):
        return float(np.max(np.abs(x[sel] - ref[sel])) / scale) if sel.any() else float("nan")

    err, err_step = max_dev(rec["settle"], ana, s_inf), max_dev(rec["settle"], ana_step, s_inf)
    # deep pressure: Terzaghi averaged over the same band (the lowest 15 % of the drainage length)
    def band(x):
        return terzaghi_pressure(x, 0.85, 1.0)

    p_ana = B * terzaghi_history(Tv, Tv_load, top_load, band)
    p_ana_step = B * load_pa * band(Tv)
    # "right after loading": the window in which Terzaghi's deep pressure for the step is still >= 99 % of B q
    # (Tv < ~0.06); both the DEM pressure and the applied-load solution rise over the loading transient, so the
    # plateaus (maxima) in that window are compared
    early = (Tv > 0.0) & (p_ana_step >= 0.99 * B * load_pa)
    p_deep0 = float(rec["p_deep"][early].max()) if early.any() else float("nan")
    p_ana0 = float(p_ana[early].max()) if early.any() else float("nan")
    prof, zc, p_prof_ana, tz_settle, tz_press = profile_against_terzaghi(
        profile, z_edges, H, Tv, Tv_load, top_load, B, load_pa, load_control, rec["settle"], s_u, s_inf, ana)
    return dict(rec, Tv=Tv, analytic=ana, p_profile=prof, p_profile_analytic=p_prof_ana, z_band=zc,
                terzaghi_settlement=tz_settle, terzaghi_pressure=tz_press, **at_sealing, p_analytic=p_ana,
                analytic_step=ana_step, p_analytic_step=p_ana_step,
                Tv_load=Tv_load, top_load=top_load, err=err, err_step=err_step, E_oed=E_oed, k=k, M=M, phi=phi,
                c=c, Tc=Tc, s_inf=s_inf, B=B, p_deep0=p_deep0, p_ana0=p_ana0,
                p_curve_err=max_dev(rec["p_deep"], p_ana, load_pa), load=load_pa, H=H, volume_coupling=b,
                preload_ratio=preload_ratio, tv_early_end=float(Tv[early].max()) if early.any() else 0.0)


def _store_run(ctx, name, out, checks):
    store = ctx.results
    for k, v in out.items():
        if isinstance(v, np.ndarray):
            store.put(f"/grainscale/fluid/{name}/{k}", v)
        elif isinstance(v, (int, float, np.floating, np.integer)):
            store.attrs(f"/grainscale/fluid/{name}", **{k: float(v)})
    for c in checks:
        store.check(*c, comparison="<=")
    store.flush()


def _run_iso(ctx):
    s = ctx.scene
    c = s.get("isochoric", ISO.defaults())
    out = run_isochoric(s["packing"], s["fluid"], c["stages_pa"], c["steps_per_stage"], seed=ctx.seed)
    err = abs(out["slope"] - 1.0)
    tol = c["tolerance"]
    checks = [("isochoric_wall_stress_slope", err, tol, err <= tol,
               f"fitted d sigma_wall/d p = {out['slope']:.4f}, expected alpha = 1"),
              ("sealed_drift", out["sealed_drift"], 1e-3, out["sealed_drift"] <= 1e-3,
               "sealed sample at rest over the test's duration: |drift| / largest stage pressure")]
    # each stage reaches its target: at fixed walls a uniform pressure leaves the contacts unchanged (alpha = 1),
    # so the pressure stays where the injection set it, up to the drift the rest criterion bounds (1e-3 of the
    # range); the scene's tolerance applies
    for k, (pt, pm) in enumerate(zip(out["targets"], out["p"][1:])):
        e = abs(pm - pt) / abs(pt)
        checks.append((f"isochoric_stage_{k + 1}", e, tol, e <= tol,
                       f"stage {k + 1}: mean pore pressure {pm:.6g} Pa vs target {pt:.6g} Pa"))
    _store_run(ctx, "isochoric", out, checks)
    ctx.results.attrs("/grainscale/fluid/isochoric", grains_free=True)
    ctx.results.attrs("/checks/sealed_drift", comparison="<=")
    ctx.results.flush()


def _run_inout(ctx):
    s = ctx.scene
    c = s.get("inflow_outflow", INOUT.defaults())
    if c.get("grains_free", False):
        return _run_inout_free(ctx, c)
    out = run_inflow_outflow(s["packing"], s["fluid"], c["volume_steps"], c["injection_steps"], c["rest_steps"],
                             seed=ctx.seed)
    pl, ex = out["plateaus"], out["expected"]
    peak = float(np.abs(ex).max())
    nz = np.abs(ex) > 1e-12 * peak
    err = float(np.max(np.abs(pl[nz] - ex[nz]) / np.abs(ex[nz]))) if nz.any() else 0.0
    ret = float(abs(pl[-1]) / peak)
    _store_run(ctx, "inflow_outflow", out, [
        ("inflow_plateaus_rel", err, c["tolerance"], err <= c["tolerance"], "plateau mean p vs M dVf / V"),
        ("outflow_return_rel", ret, 0.01, ret <= 0.01, "final pressure / peak plateau")])


def _run_inout_free(ctx, c):
    s = ctx.scene
    out = run_inflow_outflow_free(s["packing"], s["fluid"], c["volume_steps"], c["injection_steps"],
                                  c["rest_steps"], seed=ctx.seed, preload_pa=c["preload_pa"])
    _store_run(ctx, "inflow_outflow", out, inflow_outflow_free_checks(out, c["tolerance"]))
    ctx.results.attrs("/grainscale/fluid/inflow_outflow", grains_free=True)
    for name in ("sealed_drift", "plateau_storage"):
        ctx.results.attrs(f"/checks/{name}", comparison="<=")
    ctx.results.flush()


def _run_uni(ctx):
    s = ctx.scene
    c = s.get("uniaxial", UNI.defaults())
    out = run_uniaxial(s["packing"], s["fluid"], c["pressure_pa"], c["t_end_tc"], c["n_steps"], seed=ctx.seed)
    _store_run(ctx, "uniaxial", out, [("uniaxial_l2_rel", out["l2"], c["tolerance"], out["l2"] <= c["tolerance"],
                                       f"width-averaged p(x,t) vs 1D diffusion, D = {out['D']:.4g} m^2/s")])
    ctx.results.attrs("/grainscale/fluid/uniaxial", grains_free=False)   # grains held (rigid skeleton)
    ctx.results.flush()


def _run_cons(ctx):
    s = ctx.scene
    c = s.get("consolidation", CONS.defaults())
    if c.get("column", "walled") == "periodic":
        return run_periodic_job(ctx, c)
    out = run_consolidation(s["packing"], s["fluid"], c["load_pa"], c["t_end_tc"], c["max_steps"], seed=ctx.seed,
                            preload_ratio=c["preload_ratio"], load_control=c.get("load_control", "servo"))
    dp = abs(out["p_deep0"] - out["p_ana0"]) / out["load"]
    tol_p = c["pressure_tolerance"]
    _store_run(ctx, "consolidation", out, [
        ("consolidation_settlement_err", out["err"], c["tolerance"], out["err"] <= c["tolerance"],
         "max |s - s_Terzaghi| / s_inf over Tv >= 0.02 (Terzaghi for the load the wall applied)"),
        ("consolidation_deep_pressure", dp, tol_p, dp <= tol_p,
         f"deep pore pressure after loading (max over Tv <= {out['tv_early_end']:.3f}, where Terzaghi's is still "
         f">= 0.99 B q) vs Terzaghi's for the load the wall applied (max {out['p_ana0'] / out['load']:.4f} q), "
         f"B = {out['B']:.4f}")])
    ctx.results.attrs("/grainscale/fluid/consolidation", grains_free=True)
    # unit-named aliases of the records (the short names stay: scripts read them)
    for short, name, unit in (("t", "time_s", "s"), ("settle", "settlement_m", "m"), ("p_deep", "deep_pressure_pa",
                              "Pa"), ("sigma_total", "top_total_stress_pa", "Pa"), ("pore_area", "pore_area_m2",
                              "m^2"), ("box_area", "box_area_m2", "m^2"), ("p_analytic", "deep_pressure_terzaghi_pa",
                              "Pa"), ("analytic", "settlement_terzaghi_m", "m")):
        ctx.results.put(f"/grainscale/fluid/consolidation/{name}", out[short], unit=unit, doc=f"= {short}")
    ctx.results.flush()
    log.info("consolidation (%s load): settlement and p(z, t) in %d depth bands against Terzaghi over Tv >= 0.02: "
             "max %.2f %% of the final settlement, %.2f %% of the load (reported, not checks: the 3 %% target is not "
             "met)", c.get("load_control", "servo"), out["p_profile"].shape[1] if out["p_profile"].ndim == 2 else 0,
             100 * out["terzaghi_settlement"], 100 * out["terzaghi_pressure"])
    log.info("consolidation: against the step load instead: settlement %.2f %%, deep plateau %+.2f %% of B q; deep "
             "pressure curve over Tv >= 0.02: max deviation %.2f %% of the load (reported, not checks)",
             100 * out["err_step"], 100 * (out["p_deep0"] / (out["B"] * out["load"]) - 1.0), 100 * out["p_curve_err"])


def _report(name, plots):
    """Report builder: ``plots`` = [(x key, [y keys], title)]; 2D y arrays (nt, nx) against x (nx) are drawn as
    one line per row, the second key dashed (the analytic solution)."""
    def report(h5, rep):
        plt = pyplot()

        g = h5.get(f"grainscale/fluid/{name}")
        if g is None:
            rep.section(name, "no results")
            return
        rep.section(name, ", ".join(f"{k} = {v:.4g}" for k, v in g.attrs.items() if isinstance(v, float)))
        for xk, yks, title in plots:
            if xk not in g or not all(y in g for y in yks):
                continue
            fig, ax = plt.subplots(figsize=(6.5, 4))
            x = g[xk][()]
            for n, yk in enumerate(yks):
                y = g[yk][()]
                style = "-" if n == 0 else "--"
                if y.ndim == 2 and y.shape[0] != len(x):
                    for r, row in enumerate(y):
                        ax.plot(x, row, style, color=f"C{r % 10}", label=yk if r == 0 else None)
                else:
                    ax.plot(x, y, style, label=yk)
            ax.set_xlabel(xk)
            ax.set_title(title)
            ax.legend(fontsize=8)
            rep.figure(fig, f"{name}_{yks[0]}", title)
        report_checks(h5, rep)
    return report


JOBS = {
    "isochoric-pressurization": ([PACKING, FLUID, ISO], ("packing", "fluid"), _run_iso,
                                 _report("isochoric", [("p", ["wall_stress"], "total wall stress vs pore pressure "
                                                        "(Fig. 4); slope 1 expected"),
                                                       ("p", ["eff_stress"], "effective wall stress vs p")])),
    "inflow-outflow": ([PACKING, FLUID, INOUT], ("packing", "fluid"), _run_inout,
                       _report("inflow_outflow", [("t", ["p_probe"], "pressure at four pores (Fig. 5)"),
                                                  ("t", ["q_throat"], "pore-to-pore flow in one throat"),
                                                  ("t", ["V_probe"], "pore volumes"),
                                                  ("t", ["injected"], "injected volume")])),
    "uniaxial-pressurization": ([PACKING, FLUID, UNI], ("packing", "fluid"), _run_uni,
                                _report("uniaxial", [("x", ["profile", "analytic"],
                                                      "p(x,t)/p1, network (solid) vs 1D diffusion (dashed), Fig. 6")])),
    "consolidation": ([PACKING, FLUID, CONS], ("packing", "fluid"), _run_cons, with_periodic(
        _report("consolidation", [("Tv", ["settle", "analytic"], "settlement vs Terzaghi (Fig. 7)"),
                                  ("Tv", ["p_deep", "p_analytic"], "deep pore pressure vs Terzaghi (band average)"),
                                  ("settle", ["sigma_total"], "total stress vs settlement")]))),
}
