"""Free-grain (two-way coupled) variants of the sealed fluid tests, started at rest (``fluid_start``).

``inflow-outflow`` with free grains: the sample is sealed except the fed base, the side walls and the base are
fixed and the top wall is held at constant total stress (``Walls`` stress control at the stress the sample
carries at sealing).  Fluid mass balance and the skeleton (alpha = 1 on the stress side: the top wall's total
stress is constant, so the effective stress drops by the pore pressure) give the plateau

    dp = dVf / (S V),   S = phi / Kf + b / E_oed,

V the box area (2D: area per unit depth), dVf the injected volume, ``b = d(pore area) / d(box area)`` (the
fluid expelled per unit volumetric strain; < 1 as the overlap lenses change, ``fluid_setup``) and E_oed the
drained oedometric modulus of the constant-stress wall.  The skeleton is far softer than water here
(b / E_oed ~ 2e-7 / Pa against phi / Kf ~ 1e-10 / Pa), so S is the skeleton's: a rigid-skeleton plateau
``Kf dVf / Vp`` would be ~2000 x larger.  E_oed and b are measured on the sample's own drained response along
the test's path: before sealing, the constant-stress wall is unloaded (dry) by each plateau's pressure
(estimated from a first small drained step), and the secant storage of each stage,
``s_k = (Vp_k - Vp_0) / (V p_k)``, gives the prediction ``p_k = dVf_k / (V (phi / Kf + s_k))``.  A DEM packing
is not elastic (contacts slide), so a modulus from one step does not predict the others; the path replica
does, to second order in the correction of the estimate.  The packing is preloaded first (``overconsolidate``,
``preload_pa`` above the compaction stress) so that the test runs on an unloading/reloading branch: a packing
unloaded from its virgin compaction state collapsed (on one of three 150-grain seeds the dry top wall moved in
by 1.2 % under a 5 kPa unloading).

Measured (150-600 grains, kn = 100 x the compaction stress): the sealed sample at rest drifts by ~1e-8 of the
plateaus over the test; b = 0.88, E_oed ~ 4-5 MPa, so the plateaus are ~2000 x below the rigid-skeleton
``Kf dVf / Vp``.  The wet plateaus differ from the dry path's prediction by a few % (the wet skeleton a little
stiffer or softer than the dry one on the same path; the pressure is uniform to 1e-7 of the plateau, and a 8x
longer rest changes nothing), more at larger amplitude: seeds 0-2 of 150 grains give 0.5-3.8 % at 0.5 kPa
plateaus, 1.5-6.8 % (returns 3-9 % of the peak) at 2.5 kPa; seed 0 at 0.5 kPa: 3.4 % on 300 grains, 2.6 % on 600.

The top wall is held by ``hold_stress`` (a feed-forward of the injection plus a proportional term on the sealed
sample's undrained stiffness), not by the PFC servo: sized for the contacts, that servo is unstable on a sealed
sample (the fluid makes it ~100 x stiffer) and, slowed down, lags the injection by tens of kPa.
"""
from __future__ import annotations

import logging

import numpy as np

from workflows.jobs.fluid_setup import add_fluid, overconsolidate
from workflows.jobs.fluid_start import (compacted_packing, drained_modulus_wall, drained_path, equilibrate, pore_probe,
                                        probe_area)

log = logging.getLogger(__name__)

__all__ = ["run_inflow_outflow_free", "inflow_outflow_free_checks", "hold_stress", "dead_load_top",
           "consolidation_wall_mass"]

TOP = 3


def hold_stress(sim, wall: int, target: float, n_steps: int, E_u: float, area_rate: float = 0.0,
                reduction: float = 0.5, every: int = 10, cb=None):
    """Hold ``wall`` at the total stress ``target`` on a sealed sample for ``n_steps``: its outward speed is
    ``area_rate / L`` (feed-forward: the box area the injection needs, ``dVf / (S E_oed)`` per second) plus
    ``reduction (sigma - target) H / (E_u dt)`` (closes the fraction ``reduction`` of the stress error per step
    on the undrained stiffness ``E_u``).  Without the feed-forward a servo lags the injection by (undrained
    pressure rise per step) / reduction: 66 kPa against 2.5 kPa plateaus on the 150-grain sample, enough to slide
    contacts far beyond the test's path.  ``cb`` is called every ``every`` steps."""
    wl = sim.boundary
    sign = 1.0 if wall in (1, 3) else -1.0
    wl.set_velocity(wall, 0.0)
    for s in range(int(n_steps)):
        L = wl.width if wall >= 2 else wl.height
        H = wl.height if wall >= 2 else wl.width
        err = float(wl.stress()[wall]) - target
        v = area_rate / L + reduction * err * H / (E_u * sim.dt)
        wl.vel[wall] = sign * float(np.clip(v, -wl.max_speed, wl.max_speed))
        sim.step(1)
        if cb is not None and (s + 1) % every == 0:
            cb()


def _predict(sim, fluid, volume_steps, vp, phi, ramp_steps=0):
    """Plateau pressures predicted from the sample's drained response along the test path (module docstring):
    a first drained step of 2 % of the wall's stress gives E_oed, b and the plateau estimates, the path replica
    the secant storage of each stage.  Restores ``sim``."""
    from grainscale.integrate import LocalDamping

    kf = float(fluid["bulk_modulus_pa"])
    wl = sim.boundary
    V = float(wl.area)
    cum = np.cumsum(np.asarray(volume_steps, float) * vp)
    state = sim.state_dict()
    damping = sim.damping
    # the test's damping (relative to the neighbours): with PFC's (rest) the dry path matched the wet one worse
    # (on one 150-grain sample: 5.9 % against 3.8 % on the outflow plateau)
    sim.damping = LocalDamping(0.7, reference=fluid.get("damping_reference", "neighbours"))
    s_top = float(wl.stress()[TOP])
    E0, b0 = drained_modulus_wall(sim, TOP, -0.02 * s_top)
    sim.load_state_dict(state)
    sim._forces_valid = False
    S0 = phi / kf + b0 / E0
    p_est = cum / (V * S0)
    nz = np.abs(p_est) > 1e-9 * np.abs(p_est).max()
    areas, pores, a0, vp0 = drained_path(sim, TOP, -p_est, ramp_steps=ramp_steps)
    sim.load_state_dict(state)
    sim._forces_valid = False
    sim.damping = damping
    s = np.where(nz, (pores - vp0) / (V * np.where(nz, p_est, 1.0)), b0 / E0)
    strain = (a0 - areas) / a0
    E_k = np.where(nz, -p_est / np.where(nz, strain, 1.0), E0)
    b_k = np.where(nz, (pores - vp0) / np.where(nz, areas - a0, 1.0), b0)
    pred = np.where(nz, cum / (V * (phi / kf + s)), 0.0)
    return dict(drained_box_area=areas - a0, drained_pore_area=pores - vp0, expected=pred,
                expected_single_step=cum / (V * S0), E_oed=E0, b=b0, E_oed_stages=E_k, b_stages=b_k,
                storage=S0, storage_stages=phi / kf + s, expected_rigid=kf * cum / vp)


def run_inflow_outflow_free(packing: dict, fluid: dict, volume_steps, injection_steps, rest_steps, seed=0,
                            preload_pa=3e4):
    """``inflow-outflow`` with free grains and the top wall at constant stress (module docstring)."""
    from grainscale.integrate import LocalDamping

    kf = float(fluid["bulk_modulus_pa"])
    sim = compacted_packing(packing, seed=seed)
    base = float(packing["compaction_stress_pa"])
    overconsolidate(sim, base, base + preload_pa)
    wl = sim.boundary
    sim.damping = LocalDamping(0.7)
    first = equilibrate(sim, kf, 1e-3 * base)          # fixed walls; the bound is set again below
    vp = probe_area(pore_probe(sim))
    phi = vp / float(wl.area)
    pred = _predict(sim, fluid, volume_steps, vp, phi)
    p_range = float(np.abs(pred["expected"]).max())
    wl.set_stress_control(TOP, float(wl.stress()[TOP]))
    rest = equilibrate(sim, kf, p_range, damping_reference=fluid.get("damping_reference", "neighbours"))
    rest.steps += first.steps
    fl = add_fluid(sim, fluid, boundary={"y_min": "fed"})
    E_u = pred["E_oed"] + pred["b"] * kf / phi
    s_top = float(wl.stress()[TOP])
    n_test = len(volume_steps) * (int(injection_steps) + int(rest_steps))
    p_hold = fl.mean_pressure()
    hold_stress(sim, TOP, s_top, n_test, E_u)
    drift = abs(fl.mean_pressure() - p_hold) / p_range
    rate = {"q": 0.0}
    fl.fed_flux["y_min"] = lambda t: rate["q"]
    pos0 = sim.grains.pos.copy()
    rec = {"t": [], "p_mean": [], "top_stress": [], "box_area": [], "injected": []}
    t0, p_start = sim.time, fl.mean_pressure()

    def record():
        rec["t"].append(sim.time - t0)
        rec["p_mean"].append(fl.mean_pressure() - p_start)
        rec["top_stress"].append(float(wl.stress()[TOP]))
        rec["box_area"].append(float(wl.area))
        rec["injected"].append(fl.source_volume)

    record()
    plateaus, box_pl, pore_pl, spread = [], [], [], []
    a_start, vp_start = float(wl.area), float(fl.geo.area.sum())
    for dv in volume_steps:
        rate["q"] = dv * vp / (injection_steps * sim.dt)
        hold_stress(sim, TOP, s_top, injection_steps, E_u, rate["q"] / (pred["storage"] * pred["E_oed"]),
                    cb=record)
        rate["q"] = 0.0
        hold_stress(sim, TOP, s_top, rest_steps, E_u, cb=record)
        plateaus.append(fl.mean_pressure() - p_start)
        spread.append(float(fl.p.max() - fl.p.min()))
        box_pl.append(float(wl.area) - a_start)
        pore_pl.append(float(fl.geo.area.sum()) - vp_start)
    rec = {k: np.asarray(v) for k, v in rec.items()}
    moved = float(np.sqrt(((sim.grains.pos - pos0) ** 2).sum(1)).max())
    rec.update(pred, plateaus=np.asarray(plateaus), plateau_box_area=np.asarray(box_pl),
               plateau_pore_area=np.asarray(pore_pl), plateau_spread=np.asarray(spread), phi=phi, sealed_drift=drift,
               pressure_range=p_range,
               max_grain_displacement_m=moved, grains_free=True, **rest.attrs())
    return rec



def dead_load_top(sim, target_pa: float, cb, n_steps: int, wall_mass: float, damping: float = 0.3):
    """A dead load on the top wall: the wall is a body of mass ``wall_mass`` (kg per m of depth) pushed down by
    ``target_pa`` over its width and up by the sample (contacts and fluid, ``Walls.stress``), with PFC local damping
    ``damping`` on its net force; ``cb`` after every step.  No servo: the load is the target from the first step,
    exactly, so Terzaghi's step-load solution applies without a load history.  ``consolidation_wall_mass`` sizes
    the mass."""
    wl = sim.boundary
    wl.set_velocity(TOP, 0.0)
    v = 0.0
    for _ in range(int(n_steps)):
        F = (float(wl.stress()[TOP]) - target_pa) * wl.width
        F -= damping * abs(F) * np.sign(v) if v != 0.0 else 0.0
        v += F / wall_mass * sim.dt
        wl.vel[TOP] = float(np.clip(v, -wl.max_speed, wl.max_speed))
        sim.step(1)
        if cb is not None:
            cb()


def consolidation_wall_mass(sim, E_u: float) -> float:
    """Mass of the dead-load wall: stable on the stiffest response it can meet, the undrained pore layer next to it
    (stiffness ``E_u W / (2 r)`` per m of depth: a wall step first compresses the pores one grain diameter deep),
    with ``omega dt = 1`` (explicit limit 2): ``m = E_u W dt^2 / (2 r)``.  Heavier walls apply the load later: with
    ``omega dt = 0.5`` and damping 0.7 the 200-grain column carried only 23 % of the load at Tv = 0.012 (and
    overshot by 11 % at Tv = 0.05); with these, the load is on by Tv ~ 0.012 and overshoots by ~11 % (the column's
    undrained mode), which dominates the pressure error early on (measured on the consolidation scene: settlement
    within 3.8 % of the final settlement, p(z, t) within 20 % of the load over Tv >= 0.02)."""
    wl = sim.boundary
    r = float(sim.grains.radius.mean())
    return E_u * wl.width / (2.0 * r) * sim.dt ** 2


def inflow_outflow_free_checks(out: dict, tol: float) -> list:
    """The checks of the free-grain ``inflow-outflow``: ``plateau_storage`` (the worst plateau against
    dVf / (S V) and the return to 0 after equal volumes in and out, as a fraction of the peak; ``tol``), the same two
    under the rigid scene's names, and ``sealed_drift`` (<= 1e-3)."""
    pl, ex = out["plateaus"], out["expected"]
    peak = float(np.abs(ex).max())
    nz = np.abs(ex) > 1e-9 * peak
    err = float(np.max(np.abs(pl[nz] - ex[nz]) / np.abs(ex[nz]))) if nz.any() else 0.0
    ret = float(abs(pl[-1]) / peak) if not nz[-1] else 0.0
    worst = max(err, ret)
    return [
        ("plateau_storage", worst, tol, worst <= tol,
         f"plateaus vs dVf / (S V), S = phi/Kf + b/E_oed from the drained path (worst {err:.4f}), and the return "
         f"to 0 ({ret:.4f} of the peak); E_oed = {out['E_oed']:.4g} Pa, b = {out['b']:.4f}"),
        ("inflow_plateaus_rel", err, tol, err <= tol, "plateau mean p vs dVf / (S V) (free grains)"),
        ("outflow_return_rel", ret, tol, ret <= tol, "final pressure / peak plateau (free grains)"),
        ("sealed_drift", out["sealed_drift"], 1e-3, out["sealed_drift"] <= 1e-3,
         f"sealed sample at rest over the test's duration: |drift| / {out['pressure_range']:.4g} Pa")]
