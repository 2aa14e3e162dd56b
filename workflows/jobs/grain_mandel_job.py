"""Job ``grain-mandel``: Mandel's problem at the grain scale, against the continuum Mandel run of the same
sample's own drained parameters.

Sample: free grains in a walled box (``fluid_start.compacted_packing``, width W = 2a, height H).  The box is
confined first: the side walls are held at a constant total stress ``sigma_c`` (``Walls`` stress control,
frictionless), the top wall at the same stress, the bottom wall fixed; the packing is preloaded along the test's
own path (top to ``sigma_c + preload_ratio q`` and back, the sides at ``sigma_c``: the test runs on the
reloading branch) and brought to rest (``fluid_start.equilibrate``, the unbalanced-force ratio recorded) before
the fluid is sealed in.  At t = 0 the top wall becomes a rigid dead-loaded platen (``ramped_dead_load``, the
body of ``fluid_free.dead_load_top``: uniform displacement) under ``sigma_c + q``, the load raised linearly over
``ramp_transits`` shear-wave transits (fast against t_c, slow against the platen's own mode: a step load rang to
1.7 p0 on the 300-grain sample and slid its contacts; the continuum gets the same ramp); the side walls stay at
constant total force and are drained
(p = 0 in the pores on them), top and bottom sealed.  In increments from the confined state this is Mandel's
problem (Mandel 1953; Abousleiman et al. 1996): a slab |x| <= a between rigid frictionless plates pushed by 2F
= 2 q a, drained sides where sigma_xx = 0 (in Mandel's solution sigma_xx = 0 everywhere and u_x is uniform along
the sides, so rigid side walls at constant force are consistent with it).

Drained parameters of the same packing (dry copies, ``drained_step``): a step dq on the top wall along Mandel's
drained path (sides at constant stress) gives the plane-strain Young's modulus and Poisson ratio of the 2D
skeleton, ``E' = dq / eps_yy``, ``nu' = -eps_xx / eps_yy``, hence ``G = E' / (2 (1 + nu'))`` and the in-plane
bulk modulus ``K2D = E' / (2 (1 - nu'))`` (``lam = K2D - G``; the solver's plane-strain law); the same step
gives ``b = d(pore area) / d(box area)``.  The steps are dq = q (the drained end state) and q / 2 (the undrained
skeleton's share of the vertical load); their difference is the secant nonlinearity carried into the time
tolerance.  The permeability k is the network's Darcy permeability across the slab (x), phi the pore area over
the box area, M = Kf / phi.  A third dry step, a pure shear (top +q/2, sides -q/2: the undrained skeleton's
path), gives the shear modulus on that path and its volume change e_v (dilatancy, which the linear continuum
leaves out); the undrained centre pressure it implies, ``(q/2 + K2D e_v) / (1 + K2D / M')``, is recorded beside
p0 (``undrained_centre_shear_over_p0``).

Grain model against Biot.  The model's stress side carries the full pore pressure (alpha = 1) while its fluid
side stores ``zeta = b tr(eps) + p / M`` (``undrained_job``): not Biot's symmetric form.  Multiplying the
mass balance by 1 / b maps it onto a symmetric Biot material with

    alpha = 1,   M' = b M,   k' = k / b,

the same p, the same consolidation coefficient ``c = (k / mu) / (b / K_v + 1 / M)`` (K_v = lam + 2G) and
Skempton's ``B = M' / (K3D + M')``; the continuum run gets that set (``grain_mandel_results.material``).

Time scales: the run's viscosity sets ``t_c = a^2 / c = consolidation_transits * t_s`` with the shear-wave
transit ``t_s = a / sqrt(G / rho_bulk)`` (the slowest wave of the skeleton; rho_bulk = grain mass / box area), so
the grains stay quasi-static (ratio recorded); the run lasts ``t_end_tc`` t_c.  The DEM step is the coupling's
stable step (``fluid_setup.add_fluid``).

Measured: the centre pressure p_c(t), the area-weighted mean pore pressure over the central strip
|x - x_mid| <= centre_band a (the continuum's p averaged over the same strip), and lateral profiles p(x) at
``profiles`` times, and the sample-mean pressure.  Checks and tolerances: ``grain_mandel_results``.

Measured (a busy 2-core machine): 300 grains, seeds 1 / 2 / 3 (~2 min a run): nu' = 0.46 / 0.32 / 0.31 (2D;
nu = 0.31 / 0.24 / 0.24, the 3D ratio of the plane-strain law); grain centre peaks 0.98 / 1.11 / 1.37 p0 against
the continuum's 1.06 / 1.08 / 1.09 p0; 600 grains, seed 1 (5.3 min): 1.22 against 1.085 p0.  The sample-mean
pressure follows the continuum's slab mean within 1-5 % of p0, and the late decay of the centre pressure runs
parallel to the continuum's, but the centre strip's undrained pressure right after the load is off p0 by -20 to
+40 % (seed 3: 1.38 p0 in the strip at a sample mean of 1.03 p0): the undrained load of a few hundred grains is
not shared uniformly under the rigid platen (force chains, a looser layer along the walls), and a pressure
heterogeneity on the strip's scale lives ~t_c / 4, as long as the Mandel-Cryer peak itself.  The dry shear step
does not predict it (its dilatancy moves the undrained centre pressure by +1 to +7 %).
"""
from __future__ import annotations

import logging
import math
import time

import numpy as np

from workflows.jobs.fluid_setup import FLUID, PACKING, SEDIMENT_DAMPING
from workflows.schema import Key, SceneError, Section

log = logging.getLogger(__name__)

GRAIN_MANDEL = Section("grain_mandel", [
    Key("load_pa", "float", 1e4, "vertical stress step on the top platen above the confining stress", unit="Pa",
        lo=0.0, lo_open=True),
    Key("preload_ratio", "float", 2.0, "drained preload along the test's path before sealing, in units of load_pa",
        lo=0.0, hi=100.0),
    Key("consolidation_transits", "float", 150.0, "t_c = a^2 / c in shear-wave transits a / sqrt(G / rho_bulk) "
        "(sets the run's viscosity; the grains stay quasi-static when it is large)", lo=10.0, hi=1e5),
    Key("t_end_tc", "float", 0.3, "duration of the run in units of t_c = a^2 / c", lo=0.0, lo_open=True, hi=10.0),
    Key("records", "int", 120, "centre-pressure records over the run", lo=20, hi=100000),
    Key("profiles", "int", 4, "lateral pressure profiles p(x) over the run", lo=1, hi=100),
    Key("bins", "int", 8, "bins across the width of the lateral profiles", lo=2, hi=200),
    Key("centre_band", "float", 0.25, "half-width of the central strip of the centre pressure, in units of a",
        lo=0.0, lo_open=True, hi=1.0),
    Key("ramp_transits", "float", 5.0, "the load is raised linearly over this many shear-wave transits (fast "
        "against t_c, slow against the platen's mode: a step load rang to 1.7 p0 and slid the skeleton)",
        lo=0.0, hi=1e4),
    Key("settle_transits", "float", 8.0, "records before this many shear-wave transits are left out of the peak "
        "search", lo=0.0, hi=1e4),
    Key("relax_tol", "float", 2e-3, "dry steps: wall displacements change by less than this per block",
        lo=0.0, lo_open=True, hi=0.1),
    Key("fem_nx", "int", 32, "continuum run: cells across the half-width a", lo=4, hi=2000),
    Key("hold_grains", "bool", False, "fix every grain (no two-way coupling: the control run without the "
        "Mandel-Cryer rise)"),
    Key("peak_tolerance", "float", 0.02, "tolerance of |p_peak,grain - p_peak,continuum| / p0", lo=0.0,
        lo_open=True, hi=1.0),
], doc="Mandel's problem at the grain scale: free grains, drained sides, dead-loaded rigid platen")

SECTIONS = [PACKING, FLUID, GRAIN_MANDEL]
REQUIRED = ("packing", "fluid", "grain_mandel")
JOB_NAME = "grain-mandel"
TOP, LEFT, RIGHT = 3, 0, 1


def validate(scene: dict) -> None:
    pk, gm = scene["packing"], scene["grain_mandel"]
    if not float(gm["load_pa"]) < float(pk["compaction_stress_pa"]):
        raise SceneError("[grain_mandel] load_pa", gm["load_pa"], message=(
            f"[grain_mandel] load_pa = {gm['load_pa']:g} Pa; expected 0 < load_pa < [packing] compaction_stress_pa "
            f"= {pk['compaction_stress_pa']:g} Pa (a step small against the confinement keeps the skeleton on "
            f"its nearly elastic reloading branch)"))
    if not float(pk["aspect"]) <= 2.0:
        raise SceneError("[packing] aspect", pk["aspect"], message=(
            f"[packing] aspect = {pk['aspect']:g}; expected <= 2 (height / width of the slab: a taller box has "
            f"too few grains across its drainage length a = W / 2)"))


def confined_sample(packing: dict, sigma_c: float, preload_pa: float, seed: int):
    """Compacted packing with its side walls and top wall at ``sigma_c`` (stress control), bottom fixed,
    preloaded on the top to ``sigma_c + preload_pa`` and back; not yet at rest."""
    from grainscale.integrate import LocalDamping
    from workflows.jobs.fluid_start import compacted_packing

    sim = compacted_packing(packing, seed=seed)
    wl = sim.boundary
    sim.damping = LocalDamping(SEDIMENT_DAMPING)
    for w in (LEFT, RIGHT, TOP):
        wl.set_stress_control(w, sigma_c)
    wl.set_velocity(2, 0.0)
    for target in ((sigma_c + preload_pa, sigma_c) if preload_pa > 0 else (sigma_c,)):
        wl.set_stress_control(TOP, target)
        _settle(sim, 2e-3)
    return sim


def _settle(sim, tol: float, block: int = 1000, max_blocks: int = 80) -> int:
    """Step until the box's width and height change by less than ``tol`` of their change per block."""
    wl = sim.boundary
    w0, h0 = wl.width, wl.height
    prev = None
    for k in range(int(max_blocks)):
        sim.step(int(block))
        d = np.array([wl.width - w0, wl.height - h0])
        if prev is not None and np.all(np.abs(d - prev) <= tol * np.maximum(np.abs(d), 1e-9 * wl.height)):
            return k + 1
        prev = d
    log.warning("dry step: walls still moving after %d blocks", max_blocks)
    return int(max_blocks)


def drained_step(sim, dq: float, tol: float, shear: bool = False) -> dict:
    """Dry step on a copy of ``sim``: ``dq`` (Pa) on the top wall, the side walls at constant stress (Mandel's
    drained path), or with ``shear`` a pure shear, top +dq and sides -dq (the undrained skeleton's path).  Returns
    the strains (compression positive), the pore-area coupling b and E', nu', G, K2D of the top step (module
    docstring), or G = dq / (e_yy - e_xx) and the volumetric strain of the shear step.  Restores ``sim``."""
    from workflows.jobs.fluid_start import pore_probe, probe_area

    wl = sim.boundary
    state = sim.state_dict()
    W0, H0, A0 = wl.width, wl.height, wl.area
    probe = pore_probe(sim)
    vp0 = probe_area(probe)
    s0 = {w: float(wl.target_stress[w]) for w in (LEFT, RIGHT, TOP)}
    steps = {TOP: float(dq), LEFT: -float(dq) if shear else 0.0, RIGHT: -float(dq) if shear else 0.0}
    for w, d in steps.items():
        wl.set_stress_control(w, s0[w] + d)
    blocks = _settle(sim, tol)
    ds = float(wl.stress()[TOP]) - s0[TOP]                # the step reached (servo error included)
    e_yy, e_xx = (H0 - wl.height) / H0, (W0 - wl.width) / W0   # compression positive
    b = (vp0 - probe_area(probe)) / (A0 - wl.area) if abs(A0 - wl.area) > 0 else float("nan")
    sim.load_state_dict(state)
    sim._forces_valid = False
    for w in steps:
        wl.set_stress_control(w, s0[w])
    out = dict(step_pa=ds, e_xx=e_xx, e_yy=e_yy, blocks=blocks)
    if shear:
        out.update(G_pa=ds / (e_yy - e_xx), volumetric_strain=e_xx + e_yy)
    else:
        E, nu = ds / e_yy, -e_xx / e_yy
        out.update(b=b, E_ps_pa=E, nu_ps=nu, G_pa=E / (2.0 * (1.0 + nu)), K2D_pa=E / (2.0 * (1.0 - nu)))
    return out


def parameters(sim, q: float, kf: float, tol: float) -> dict:
    """The sample's drained parameters (module docstring): steps q and q / 2, k across the slab, phi, M; and
    the pure-shear step q / 2 (the undrained skeleton's path) with the undrained centre pressure it implies."""
    from workflows.jobs.fluid_setup import network_permeability
    from workflows.jobs.fluid_start import pore_probe, probe_area

    full, half = drained_step(sim, q, tol), drained_step(sim, 0.5 * q, tol)
    shear = drained_step(sim, 0.5 * q, tol, shear=True)
    probe = pore_probe(sim)
    wl = sim.boundary
    phi = probe_area(probe) / wl.area
    k, _, _ = network_permeability(probe, axis=0)
    a = 0.5 * wl.width
    rho = float(sim.grains.mass.sum()) / wl.area
    G, K, b = full["G_pa"], full["K2D_pa"], full["b"]
    Kv = K + G
    M = kf / phi
    # undrained (t = 0+) centre pressure of a skeleton whose shear s = q / 2 changes its volume by e_v (dilatancy):
    # e_v + (q / 2 - p) / K2D = p / M'  ->  p = (q / 2 + K2D e_v) / (1 + K2D / M')
    p0_shear = (0.5 * q + K * shear["volumetric_strain"]) / (1.0 + K / (b * M))
    return dict(G_pa=G, K2D_pa=K, E_ps_pa=full["E_ps_pa"], nu_ps=full["nu_ps"], b=b, porosity=phi,
                shear_step_modulus_pa=shear["G_pa"], shear_step_volumetric_strain=shear["volumetric_strain"],
                undrained_centre_shear_pa=p0_shear,
                permeability_m2=k, M_pa=M, constrained_modulus_pa=Kv, a_m=a, height_m=wl.height,
                rho_bulk_kg_m2=rho, shear_transit_s=a / math.sqrt(G / rho), half=half, full=full,
                storage_per_viscosity=b / Kv + 1.0 / M)


def _centre_pressure(fl, band: float) -> float:
    wl = fl.sim.boundary
    xm, a = 0.5 * (wl.pos[0] + wl.pos[1]), 0.5 * wl.width
    x = fl.geo.centroids()[:, 0]
    sel = np.abs(x - xm) <= band * a
    w = fl.geo.area[sel]
    return float((fl.p[sel] * w).sum() / w.sum())


def _profile(fl, bins: int) -> np.ndarray:
    wl = fl.sim.boundary
    x = (fl.geo.centroids()[:, 0] - wl.pos[0]) / wl.width
    idx = np.clip((x * bins).astype(int), 0, bins - 1)
    w = np.bincount(idx, fl.geo.area, bins)
    return np.bincount(idx, fl.geo.area * fl.p, bins) / np.maximum(w, 1e-300)


def ramped_dead_load(sim, base: float, q: float, t_ramp: float, cb, n_steps: int, wall_mass: float,
                     damping: float = 0.3) -> None:
    """The top wall as a dead-loaded rigid platen (``fluid_free.dead_load_top``: a body of mass ``wall_mass`` kg/m,
    PFC local damping ``damping`` on its net force) under ``base + q min(1, t / t_ramp)`` Pa, t from the call;
    ``cb`` after every step."""
    wl = sim.boundary
    wl.set_velocity(TOP, 0.0)
    v, t0 = 0.0, sim.time
    for _ in range(int(n_steps)):
        target = base + q * min(1.0, (sim.time - t0) / t_ramp) if t_ramp > 0 else base + q
        F = (float(wl.stress()[TOP]) - target) * wl.width
        F -= damping * abs(F) * np.sign(v) if v != 0.0 else 0.0
        v += F / wall_mass * sim.dt
        wl.vel[TOP] = float(np.clip(v, -wl.max_speed, wl.max_speed))
        sim.step(1)
        cb()


def mandel_run(sim, q: float, fluid: dict, par: dict, gm: dict, rest_range: float) -> dict:
    """The coupled run (module docstring) on ``sim`` (moved); returns the records."""
    from workflows.jobs.fluid_free import consolidation_wall_mass
    from workflows.jobs.fluid_setup import add_fluid
    from workflows.jobs.fluid_start import equilibrate

    kf = float(fluid["bulk_modulus_pa"])
    rest = equilibrate(sim, kf, rest_range, damping_reference=fluid.get("damping_reference", "neighbours"))
    tc = float(gm["consolidation_transits"]) * par["shear_transit_s"]
    mu = tc * par["permeability_m2"] / (par["a_m"] ** 2 * par["storage_per_viscosity"])
    fl = add_fluid(sim, dict(fluid, viscosity_pa_s=mu), boundary={"x_min": "drained", "x_max": "drained"})
    wl = sim.boundary
    if gm["hold_grains"]:
        sim.grains.fixed[:] = True
    E_u = par["constrained_modulus_pa"] + par["b"] * par["M_pa"]
    mass = consolidation_wall_mass(sim, E_u)
    T = float(gm["t_end_tc"]) * tc
    t_ramp = float(gm["ramp_transits"]) * par["shear_transit_s"]
    n = int(math.ceil(T / sim.dt))
    n_rec, n_prof, bins, band = int(gm["records"]), int(gm["profiles"]), int(gm["bins"]), float(gm["centre_band"])
    every = max(1, n // n_rec)
    prof_steps = set(int(round(n * (j + 1) / n_prof)) for j in range(n_prof))
    rec = {"t": [], "pc": [], "pm": [], "top": [], "width": [], "height": []}
    prof_t, prof = [], []
    t0, W0, H0 = sim.time, wl.width, wl.height
    count = [0]

    def cb():
        count[0] += 1
        c = count[0]
        if c % every == 0:
            rec["t"].append(sim.time - t0)
            rec["pc"].append(_centre_pressure(fl, band))
            rec["pm"].append(fl.mean_pressure())
            rec["top"].append(float(wl.stress()[TOP]))
            rec["width"].append(wl.width - W0)
            rec["height"].append(wl.height - H0)
        if c in prof_steps:
            prof_t.append(sim.time - t0)
            prof.append(_profile(fl, bins))

    wall0 = time.perf_counter()
    ramped_dead_load(sim, float(wl.target_stress[TOP]), q, t_ramp, cb, n, mass)
    out = {k: np.asarray(v) for k, v in rec.items()}
    out.update(profile_time_s=np.asarray(prof_t), profiles_pa=np.asarray(prof), viscosity_pa_s=mu, t_c_s=tc,
               dt_s=sim.dt, steps=n, ramp_s=t_ramp, wall_s=time.perf_counter() - wall0, rest=rest, wall_mass_kg_m=mass,
               drained_volume_m2=float(fl.drained_volume), n_rebuilds=int(fl.n_rebuilds))
    return out


def run(ctx) -> None:
    from workflows.jobs import grain_mandel_results as gr

    s = ctx.scene
    validate(s)
    pk, fl, gm = s["packing"], s["fluid"], s["grain_mandel"]
    q, sigma_c = float(gm["load_pa"]), float(pk["compaction_stress_pa"])
    t0 = time.perf_counter()
    sim = confined_sample(pk, sigma_c, float(gm["preload_ratio"]) * q, ctx.seed)
    par = parameters(sim, q, float(fl["bulk_modulus_pa"]), float(gm["relax_tol"]))
    t_prep = time.perf_counter() - t0
    log.info("grain-mandel: G = %.4g Pa, K2D = %.4g Pa, nu' = %.4f, b = %.4f, k = %.4g m^2, phi = %.4f", par["G_pa"],
             par["K2D_pa"], par["nu_ps"], par["b"], par["permeability_m2"], par["porosity"])
    res = mandel_run(sim, q, dict(fl), par, gm, 0.5 * q)
    cont = gr.continuum(par, res, q, gm)
    gr.write_results(ctx, par, res, cont, q, gm, dict(preparation_wall_s=t_prep, n_grains=int(sim.grains.n),
                                                      total_wall_s=time.perf_counter() - t0))


def report(h5, rep) -> None:
    from workflows.jobs import grain_mandel_results as gr

    gr.report(h5, rep)
