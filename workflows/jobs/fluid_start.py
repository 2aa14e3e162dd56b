"""Equilibrated starts for the sealed grain-scale fluid tests: a packing brought to rest before its fluid is
sealed, the compaction checked, a drained oedometric step of any wall, and the stated rest criterion.

Why rest matters.  A sealed sample's pore pressure follows its pore area, ``dp = Kf dVp / Vp`` (fluid mass
balance at fixed content).  With a fixed box the pore area changes only through the contact lenses
(``Vp = A_box - sum pi r^2 + Lambda Vp``, ``Lambda`` the lens fraction of the pore area), so any residual
creep of the skeleton after sealing is read as a pressure.  A test over a pressure range ``dP`` that must not
drift by more than ``1e-3 dP`` needs, over its whole duration,

    |dVp / Vp| <= eps = 1e-3 dP / Kf          (7e-9 for dP = 15 kPa in water; the water is 2.2 GPa stiff).

The criterion (``rest_criterion``) bounds the creep still to come by the imbalance left at sealing, whatever
the test's duration (creep stops where the forces balance):

* unbalanced-force ratio ``r = <|F_net|> / <f_n>``: rebalancing a grain takes an overlap change of its
  contacts ``d delta / delta ~ r``; a lens (two disks, overlap delta) has area ``~ delta^(3/2)``, so
  ``dVp / Vp <= 1.5 Lambda r``; required ``r <= eps / (1.5 Lambda)``;
* kinetic energy ``K`` (J per m of depth): were all of it stored in the (linear) contacts of elastic energy
  ``E_el = sum kn delta^2 / 2``, the overlaps would change by ``d delta / delta = K / (2 E_el)``; required
  ``K <= 2 E_el eps / (1.5 Lambda)``.

``equilibrate`` reaches it in two phases: strong local damping (a = 0.95, reference rest; the walls as the test
has them) until the ratio is 10 x below the bound, then ``settle_steps`` steps at the test's own damping (the
coupled runs take the damping relative to the neighbours, which releases collective motion the strong damping
held), checked again; the pair is repeated (at most ``rounds`` times) until the bound holds.  Both figures are
returned as reached (``unbalanced_force_ratio_at_sealing``,
``kinetic_energy_at_sealing_j_per_m``, the latter before the velocities are zeroed); a start that misses the
bound is logged as a warning naming what was reached, and the test's ``sealed_drift`` check measures the
drift itself.  On a 150-grain packing of the fluid scenes ``dense_packing`` leaves r = 5e-4 (a sealed sample
then pressurises itself by 15 kPa in 500 steps); after ``equilibrate`` r = 6e-8 and the drift is 0.2 Pa.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from workflows.schema import SceneError

log = logging.getLogger(__name__)

__all__ = ["check_step_budget", "RestState", "lens_fraction", "rest_criterion", "equilibrate", "compacted_packing",
           "drained_modulus_wall", "pore_probe"]

STRONG_DAMPING = 0.95


@dataclass
class RestState:
    """What the start reached before sealing, and the bounds it was held to."""
    unbalanced_force_ratio: float
    kinetic_energy_j_per_m: float
    ratio_bound: float
    energy_bound_j_per_m: float
    lens_fraction: float
    steps: int

    @property
    def met(self) -> bool:
        return self.unbalanced_force_ratio <= self.ratio_bound and self.kinetic_energy_j_per_m <= \
            self.energy_bound_j_per_m

    def attrs(self) -> dict:
        return {"unbalanced_force_ratio_at_sealing": self.unbalanced_force_ratio,
                "kinetic_energy_at_sealing_j_per_m": self.kinetic_energy_j_per_m,
                "rest_ratio_bound": self.ratio_bound, "rest_energy_bound_j_per_m": self.energy_bound_j_per_m,
                "lens_fraction": self.lens_fraction, "rest_steps": float(self.steps)}


def pore_probe(sim):
    """A geometry-only ``FluidEffect`` on the current packing (not attached): its ``geo.area`` is the pore area
    the fluid would see.  ``probe_area(probe)`` re-reads it after the grains moved."""
    from grainscale.fluid_effect import FluidEffect

    probe = FluidEffect(residual_aperture=1e-3 * float(sim.grains.radius.mean()))
    probe.setup(sim)
    return probe


def probe_area(probe) -> float:
    probe._update_geo_positions(probe.geo)
    probe.geo.update_areas()
    return float(probe.geo.area.sum())


def lens_fraction(sim) -> float:
    """Lambda = (Vp - (A_box - sum pi r^2)) / Vp: the contact lenses' share of the network's pore area."""
    vp = probe_area(pore_probe(sim))
    g = sim.grains
    return max(0.0, (vp - (sim.boundary.area - float(np.pi * (g.radius ** 2).sum()))) / vp)


def rest_criterion(sim, kf: float, pressure_range: float, lam: float | None = None):
    """(ratio bound, kinetic-energy bound in J/m, Lambda) for a test over ``pressure_range`` Pa in a fluid of
    bulk modulus ``kf`` (module docstring).  Lambda is floored at 1e-3 (a nearly lens-free packing would
    otherwise get an unbounded ratio)."""
    lam = lens_fraction(sim) if lam is None else lam
    eps = 1e-3 * abs(pressure_range) / kf
    lam_eff = max(lam, 1e-3)
    return eps / (1.5 * lam_eff), 2.0 * sim.elastic_energy() * eps / (1.5 * lam_eff), lam


def equilibrate(sim, kf: float, pressure_range: float, damping_reference: str = "neighbours",
                test_damping: float = 0.7, settle_steps: int = 3000, max_strong_steps: int = 40000,
                block: int = 500, rounds: int = 4) -> RestState:
    """Bring ``sim`` to rest for a sealed test over ``pressure_range`` Pa (module docstring); the walls keep
    their modes.  Leaves the test's damping on ``sim`` and the grains at rest; returns what was reached."""
    from grainscale.integrate import LocalDamping

    r_max, k_max, lam = rest_criterion(sim, kf, pressure_range)
    steps = 0
    for _ in range(int(rounds)):
        sim.damping = LocalDamping(STRONG_DAMPING)
        strong = 0
        while strong < max_strong_steps:
            sim.step(block)
            strong += block
            if sim.unbalanced_force_ratio() <= 0.1 * r_max:
                break
        sim.damping = LocalDamping(test_damping, reference=damping_reference)
        sim.step(int(settle_steps))
        steps += strong + int(settle_steps)
        r, ke = sim.unbalanced_force_ratio(), sim.kinetic_energy()
        k_max = 2.0 * sim.elastic_energy() * 1e-3 * abs(pressure_range) / kf / (1.5 * max(lam, 1e-3))
        state = RestState(r, ke, r_max, k_max, lam, steps)
        if state.met:
            break
    sim.grains.vel[:] = 0.0
    sim.grains.omega[:] = 0.0
    if not state.met:
        log.warning("start not at rest after %d steps: unbalanced-force ratio %.3g (bound %.3g), kinetic energy "
                    "%.3g J/m (bound %.3g J/m) for a %.3g Pa test in Kf = %.3g Pa; the sealed pressure may drift "
                    "(see the sealed_drift check)", steps, r, r_max, ke, k_max, pressure_range, kf)
    else:
        log.info("start at rest after %d steps: unbalanced-force ratio %.3g (bound %.3g), kinetic energy %.3g J/m "
                 "(bound %.3g)", steps, r, r_max, ke, k_max)
    return state


def compacted_packing(packing: dict, seed: int = 0, max_steps: int = 400000):
    """``fluid_setup.dense_packing`` with its compaction checked: a packing whose servo walls did not reach the
    compaction stress with the forces balanced (``grainscale.packing.compact`` stopped at its step cap) is no
    start for a test (a loose skeleton collapses under the fluid: the consolidation column then carried 5.5 x
    the load in its pore pressure), so this raises a ``SceneError`` naming the keys."""
    from grainscale.contacts import ContactModel
    from grainscale.integrate import LocalDamping
    from grainscale.packing import compact
    from grainscale.pore_network import rsa_disks
    from grainscale.simulation import Simulation
    from grainscale.state import Grains, Walls
    from workflows.jobs.fluid_setup import fix_walls_and_rest

    pk = dict(packing)
    n, R, pd = int(pk["grains"]), float(pk["radius_m"]), float(pk["polydispersity"])
    aspect, p_c = float(pk["aspect"]), float(pk["compaction_stress_pa"])
    kn = float(pk["normal_stiffness_n_per_m"])
    # the same construction as dense_packing (RSA at 0.45, servo walls), with the compaction's result kept
    A = n * math.pi * R * R * (1 + pd ** 2 / 3) / 0.45
    W = math.sqrt(A / aspect)
    box = np.array([0.0, W, 0.0, W * aspect])
    pos, rad = rsa_disks(n, box, R, polydispersity=pd, seed=seed, max_tries=5000)
    g = Grains.create(pos, rad, density=pk["density_kg_m3"])
    w = Walls.box(*box)
    sim = Simulation(g, w, ContactModel(kn=kn, friction=pk["friction"]), gravity=(0.0, 0.0),
                     damping=LocalDamping(0.7))
    w.max_speed = 0.05 * R / sim.dt
    steps = compact(sim, p_c, max_steps=max_steps)
    s = w.stress()
    err = float(np.max(np.abs(s - p_c)) / p_c)
    ufr = sim.unbalanced_force_ratio()
    if steps >= max_steps and not (err < 0.01 and ufr < 1e-2):
        raise SceneError("[packing] normal_stiffness_n_per_m", kn, message=(
            f"the compaction did not jam within its cap of {max_steps} steps: wall stress off the target "
            f"[packing] compaction_stress_pa = {p_c:g} Pa by {100 * err:.1f} %, unbalanced-force ratio {ufr:.2g} "
            f"(needs < 0.01).  [packing] normal_stiffness_n_per_m = {kn:g} N/m makes the contacts' overlap under "
            f"that stress p / kn = {p_c / kn:.2g} of a diameter (the shipped scenes: 1e-2, kn = 100 x the "
            f"compaction stress); the servo walls do not close on grains that stiff within the budget.  Use a kn "
            f"nearer {100 * p_c:.3g} N/m, or raise the compaction stress"))
    return fix_walls_and_rest(sim)


def drained_modulus_wall(sim, wall: int, dstress: float, max_blocks: int = 60, block: int = 1000):
    """Drained oedometric modulus of a dry stress step ``dstress`` (Pa, + = more compression) on ``wall`` (0-3),
    the other walls fixed: ``E_oed = dstress / strain``, and ``b = d(pore area) / d(box area)`` over the step
    (pore area of the fluid's network, ``pore_probe``).  The wall is servoed (``Walls`` stress control) to its
    current stress plus ``dstress`` in blocks of ``block`` steps until its displacement changes by < 0.2 % per
    block.  Moves ``sim``: restore its state afterwards."""
    wl = sim.boundary
    ax = 0 if wall < 2 else 1
    L0 = wl.width if ax == 0 else wl.height
    probe = pore_probe(sim)
    vp0, a0 = probe_area(probe), float(wl.area)
    s0 = float(wl.stress()[wall])
    wl.set_stress_control(wall, s0 + dstress)
    prev = None
    for _ in range(int(max_blocks)):
        sim.step(int(block))
        d = L0 - (wl.width if ax == 0 else wl.height)
        if prev is not None and abs(d - prev) <= 2e-3 * abs(d):
            break
        prev = d
    wl.set_velocity(wall, 0.0)
    ds = float(wl.stress()[wall]) - s0          # the stress change reached (servo lag included)
    strain = (L0 - (wl.width if ax == 0 else wl.height)) / L0
    b = (vp0 - probe_area(probe)) / (a0 - float(wl.area))
    return ds / strain, b


def drained_path(sim, wall: int, stresses, max_blocks: int = 60, block: int = 1000, ramp_steps: int = 0):
    """The drained (dry) response of ``sim`` along a path of stress changes on ``wall`` (Pa from its current
    stress, + = more compression), the other walls fixed: for each, the wall is servoed there until its
    displacement changes by < 0.2 % per block, and the box area and the network's pore area are recorded.
    Returns (box areas, pore areas) after each stage, and the start's (A0, Vp0).  Moves ``sim``."""
    wl = sim.boundary
    ax = 0 if wall < 2 else 1
    probe = pore_probe(sim)
    vp0, a0 = probe_area(probe), float(wl.area)
    s0 = float(wl.stress()[wall])
    L0 = wl.width if ax == 0 else wl.height
    areas, pores = [], []
    last = 0.0
    for ds in stresses:
        # the target moves linearly from the previous stage over ramp_steps (as a test's injection does), then holds
        n_r = max(1, int(ramp_steps) // 10)
        for r in range(1, n_r + 1):
            wl.set_stress_control(wall, s0 + last + (float(ds) - last) * r / n_r)
            if ramp_steps:
                sim.step(10)
        last = float(ds)
        prev = None
        for _ in range(int(max_blocks)):
            sim.step(int(block))
            d = L0 - (wl.width if ax == 0 else wl.height)
            if prev is not None and abs(d - prev) <= 2e-3 * max(abs(d), 1e-12 * L0):
                break
            prev = d
        areas.append(float(wl.area))
        pores.append(probe_area(probe))
    wl.set_velocity(wall, 0.0)
    return np.asarray(areas), np.asarray(pores), a0, vp0


def check_step_budget(t_end_tc, Tc, dt, max_steps, k, fluid):
    """Refuse a consolidation whose step budget cannot reach ``t_end_tc``: ``max_steps`` DEM steps of ``dt`` cover
    Tv = max_steps dt / Tc only.  (Run anyway, the column would stop far before any Terzaghi comparison window
    and the checks would have no samples; that is a budget, not an instability.)"""
    tv_reach = max_steps * dt / Tc
    if tv_reach >= t_end_tc:
        return
    need = int(math.ceil(t_end_tc * Tc / dt))
    w0 = fluid.get("residual_aperture_m", 0.0)
    raise SceneError("[consolidation] max_steps", max_steps, message=(
        f"step budget too small: [consolidation] max_steps = {max_steps} DEM steps of {dt:.3g} s reach only Tv = "
        f"{tv_reach:.3g} of [consolidation] t_end_tc = {t_end_tc:g} (consolidation time H^2 / c = {Tc:.3g} s, "
        f"network permeability k = {k:.3g} m^2 from [fluid] residual_aperture_m = {w0:g} m); the run would "
        f"not be unstable, only unfinished.  Raise max_steps to >= {need} (the run then takes that many steps), "
        f"or lower t_end_tc, or raise [fluid] residual_aperture_m (k grows steeply with the aperture: the shipped "
        f"scene's 1e-5 m gives Tc ~ 2e4 steps)"))
