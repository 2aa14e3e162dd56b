"""Building blocks of the grain-scale fluid jobs (``fluid_job``, ``multiscale_job``, the fracture jobs,
``seafloor_job``): the scene sections of the packing and the fluid, a compacted packing in a walled box, a
preloaded (overconsolidated) state, the fluid attached with a stable step, the network's Darcy permeability,
the drained oedometric modulus of a dry load step, and the load-controlled top wall (a PI servo).

* ``dense_packing``: random sequential addition at ~0.45, servo walls to the compaction stress, walls fixed, the
  packing relaxed and started from rest (no gravity).
* ``add_fluid``: a ``grainscale.fluid_effect.FluidEffect`` with the ``[fluid]`` keys, the DEM step reduced to the
  coupling's stable step where that is smaller (``FluidEffect.stable_dt``), a warning when the pressure is held
  over intervals the coupling cannot take (``FluidEffect.interval_omega_t`` above ``PRESSURE_INTERVAL_LIMIT``),
  and the local damping taken relative to the neighbours (``[fluid] damping_reference``).
* ``network_permeability``: a steady Darcy solve between two opposite walls, ``k = Q mu L_eff / (dp W)``.
* ``drained_oedometric_modulus``: ``E_oed = load / strain`` of a dry load step, and the pore-area coupling b.
* ``load_top``: the top wall's velocity from the stress error (PI), ``v = gain W / (k_total dt) (e + sum e /
  integral_steps)``.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from workflows.schema import Key, Section

log = logging.getLogger(__name__)

__all__ = ["PACKING", "FLUID", "PRESSURE_INTERVAL_LIMIT", "dense_packing", "fix_walls_and_rest", "relax_to_rest",
           "overconsolidate", "add_fluid", "column_fluid_spec", "network_permeability", "drained_oedometric_modulus",
           "load_top"]


PACKING = Section("packing", [
    Key("grains", "int", 300, "number of grains", lo=10, hi=200000),
    Key("radius_m", "float", 1e-4, "mean grain radius", unit="m", lo=0.0, lo_open=True),
    Key("polydispersity", "float", 0.2, "radii uniform in r (1 +- this)", lo=0.0, hi=0.9),
    Key("aspect", "float", 1.0, "box height / width", lo=0.05, hi=20.0),
    Key("compaction_stress_pa", "float", 1e5, "isotropic compaction stress", unit="Pa", lo=0.0, lo_open=True),
    Key("normal_stiffness_n_per_m", "float", 1e7, "contact normal stiffness kn", unit="N/m", lo=0.0,
        lo_open=True),
    Key("friction", "float", 0.3, "Coulomb friction coefficient", lo=0.0, hi=10.0),
    Key("density_kg_m3", "float", 2650.0, "grain density", unit="kg/m^3", lo=0.0, lo_open=True),
], doc="random placement + servo-wall compaction (gravity off)")

FLUID = Section("fluid", [
    Key("bulk_modulus_pa", "float", 2.2e9, "fluid bulk modulus Kf", unit="Pa", lo=0.0, lo_open=True),
    Key("viscosity_pa_s", "float", 1e-3, "fluid viscosity", unit="Pa s", lo=0.0, lo_open=True),
    Key("residual_aperture_m", "float", 0.0, "residual aperture w0 (0 = 1e-3 mean radius)", unit="m", lo=0.0),
    Key("solver", "str", "cholesky-pcg", "linear solver",
        choices=("cholesky-pcg", "lu-pcg", "cholmod-pcg", "jacobi-pcg", "direct")),
    Key("pressure_every", "int", 1, "pressure solve every n mechanical steps (held in between; a held pressure "
        "gains energy every interval: 4-8 run, 16 went unstable on the consolidation column)", lo=1),
    Key("conductance_every", "int", 1, "conductances refreshed every m pressure solves", lo=1),
    Key("rebuild_tol", "float", 0.05, "regular-Delaunay violation that triggers a rebuild", lo=0.0),
    Key("solver_rtol", "float", 1e-6, "pressure solve tolerance, relative to max |p|", lo=0.0, lo_open=True,
        hi=1.0),
    Key("dt_safety", "float", 0.3, "fraction of the fluid-coupling critical step", lo=0.01, hi=1.0),
    Key("damping_reference", "str", "neighbours", "local damping of the coupled run relative to: the mean velocity "
        "of each grain's touching neighbours, or rest (PFC)", choices=("neighbours", "rest")),
], doc="pore fluid on the regular-triangulation network")


SEDIMENT_DAMPING = 0.7        # PFC local damping of the columns' sediment (dense_packing; upscaling.stress_path reads it)
PLACEMENT_FRACTION = 0.45     # solid fraction of the random placement before compaction (the same)


def dense_packing(grains=300, radius_m=1e-4, polydispersity=0.2, aspect=1.0, compaction_stress_pa=1e5,
                  normal_stiffness_n_per_m=1e7, friction=0.3, density_kg_m3=2650.0, seed=0):
    """A compacted packing in a walled box: RSA at ~0.45 then servo walls to the stress (no gravity).
    Returns the Simulation (walls fixed afterwards)."""
    from grainscale.contacts import ContactModel
    from grainscale.integrate import LocalDamping
    from grainscale.packing import compact
    from grainscale.pore_network import rsa_disks
    from grainscale.simulation import Simulation
    from grainscale.state import Grains, Walls

    R = radius_m
    A = grains * math.pi * R * R * (1 + polydispersity ** 2 / 3) / PLACEMENT_FRACTION
    W = math.sqrt(A / aspect)
    box = np.array([0.0, W, 0.0, W * aspect])
    pos, rad = rsa_disks(grains, box, R, polydispersity=polydispersity, seed=seed, max_tries=5000)
    g = Grains.create(pos, rad, density=density_kg_m3)
    w = Walls.box(*box)
    model = ContactModel(kn=normal_stiffness_n_per_m, friction=friction)
    sim = Simulation(g, w, model, gravity=(0.0, 0.0), damping=LocalDamping(SEDIMENT_DAMPING))
    w.max_speed = 0.05 * R / sim.dt
    compact(sim, compaction_stress_pa)
    return fix_walls_and_rest(sim)


def fix_walls_and_rest(sim, blocks: int = 20, block_steps: int = 200, ratio: float = 1e-3):
    """Stop all four walls, relax in blocks of ``block_steps`` until the unbalanced-force ratio is below
    ``ratio`` (at most ``blocks``), then start from rest: a fluid added later sees no residual motion."""
    for k in range(4):
        sim.boundary.set_velocity(k, 0.0)
    return relax_to_rest(sim, blocks, block_steps, ratio)


def relax_to_rest(sim, blocks: int = 20, block_steps: int = 200, ratio: float = 1e-3):
    """Step in blocks until the unbalanced-force ratio is below ``ratio`` (at most ``blocks`` blocks), then zero
    the grain velocities and spins.  The walls keep their modes (servo or fixed)."""
    for _ in range(int(blocks)):
        sim.step(int(block_steps))
        if sim.unbalanced_force_ratio() < ratio:
            break
    sim.grains.vel[:] = 0.0
    sim.grains.omega[:] = 0.0
    return sim


def overconsolidate(sim, base_pa: float, peak_pa: float, steps: int = 3000):
    """Preload the top wall of a packing made by ``dense_packing`` to ``peak_pa``, unload to ``base_pa`` (servo
    of ``load_top``, ``steps`` DEM steps each), fix the walls, relax and start from rest.

    Why: a freshly compacted packing sits on its virgin compression branch, where a small load increment makes
    contacts slide and the skeleton contract at constant effective stress; under undrained loading that
    contraction pressurises the pore fluid beyond the load (observed: deep pressure 1.09-1.15 x the load on the
    default consolidation packing), which no elastic theory (Terzaghi, Biot) describes.  On the reloading branch
    below a previous peak the skeleton responds nearly elastically, as in a laboratory oedometer test on a
    preconsolidated sample."""
    if peak_pa <= base_pa:
        return sim
    load_top(sim, peak_pa, None, steps)
    load_top(sim, base_pa, None, steps)
    return fix_walls_and_rest(sim)


PRESSURE_INTERVAL_LIMIT = 1.0   # omega T above which a held pressure was measured to lose accuracy (stable_dt)


def column_fluid_spec(fluid: dict, radius_m: float) -> dict:
    """The ``[fluid]`` section as the keyword arguments of ``grainscale.periodic_column.attach_fluid``: the
    residual aperture 1e-3 of the mean radius when the section leaves it 0 (as ``add_fluid``)."""
    return dict(bulk_modulus=fluid["bulk_modulus_pa"], viscosity=fluid["viscosity_pa_s"],
                residual_aperture=fluid.get("residual_aperture_m", 0.0) or 1e-3 * float(radius_m))


def add_fluid(sim, fluid: dict, **kw):
    """Attach a FluidEffect to an existing Simulation (calls setup), set a stable step and the reference of its
    local damping (``fluid["damping_reference"]``, default "neighbours": a creeping, consolidating skeleton is not
    held back by the damping; ``grainscale.integrate``)."""
    from grainscale.fluid_effect import FluidEffect
    from grainscale.integrate import LocalDamping

    r = float(sim.grains.radius.mean())
    w0 = fluid.get("residual_aperture_m", 0.0) or 1e-3 * r
    fl = FluidEffect(bulk_modulus=fluid["bulk_modulus_pa"], viscosity=fluid["viscosity_pa_s"], residual_aperture=w0,
                     solver=fluid.get("solver", "cholesky-pcg"), pressure_every=fluid.get("pressure_every", 1),
                     conductance_every=fluid.get("conductance_every", 1), rebuild_tol=fluid.get("rebuild_tol", 0.05),
                     rtol=fluid.get("solver_rtol", 1e-6), **kw)
    if isinstance(sim.damping, LocalDamping):
        sim.damping = LocalDamping(sim.damping.a, reference=fluid.get("damping_reference", "neighbours"))
    sim.effects.append(fl)
    fl.setup(sim)
    sim._forces_valid = False
    dts = fl.stable_dt(sim, safety=fluid.get("dt_safety", 0.3))
    if dts < sim.dt:
        log.info("fluid: DEM step reduced from %.3g s to %.3g s (fluid-coupling stiffness)", sim.dt, dts)
        sim.dt = dts
    if fl.pressure_every > 1:
        wt = fl.interval_omega_t(sim)
        if wt > PRESSURE_INTERVAL_LIMIT:
            log.warning("fluid.pressure_every = %d: the fluid coupling over one interval has omega T = %.2f "
                        "(> %.1f: the held pressure gains energy faster than the damping takes it; measured on "
                        "the consolidation column: 1.16 lost accuracy, 1.34 went unstable); use a smaller "
                        "pressure_every", fl.pressure_every, wt, PRESSURE_INTERVAL_LIMIT)
    return fl


def network_permeability(fl, axis=0):
    """Steady Darcy permeability (m^2) of the current network along ``axis``: p = 1 on the pores at the low
    wall, 0 at the high wall, others sealed; ``k = Q mu L_eff / (dp W)`` with L_eff the distance between the
    centroid layers of the two sets of boundary pores.  Also returns (L_eff, x_in)."""
    from grainscale.network_darcy import wall_to_wall_flow

    lo, hi = (0, 1) if axis == 0 else (2, 3)
    Q, x_in, x_out = wall_to_wall_flow(fl.net, fl.geo, lo, hi, axis)
    wp = fl.sim.boundary.pos
    Wd = (wp[3] - wp[2]) if axis == 0 else (wp[1] - wp[0])
    L_eff = x_out - x_in
    return Q * fl.mu * L_eff / (1.0 * Wd), L_eff, x_in


def drained_oedometric_modulus(sim, base_pa: float, load_pa: float, volume_coupling: bool = False,
                               increments: int = 1):
    """E_oed = load / vertical strain of a dry load step ``base -> base + load`` on the top wall of ``sim``.

    The load is raised in ``increments`` equal steps, each held in blocks of 1000 steps until the settlement
    changes by less than 0.2 % per block (at most 60 blocks; with the PI servo of ``load_top`` about 3).  One
    increment is the seed's "drained load step"; in a consolidation the skeleton takes up the load gradually as
    the fluid drains, and a gradual dry loading slides fewer contacts than a sudden one: on the default
    consolidation packing 10 increments give a 2.5 % stiffer modulus, which matches the final settlement of the
    coupled column to 0.2 % (the multiscale job uses 10; the ``consolidation`` scene keeps the single step, its
    Terzaghi check being stated for "a drained load step").  Moves ``sim``: pass a copy or restore its state
    afterwards.

    ``volume_coupling=True`` returns ``(E_oed, b)`` with ``b = -d(pore area) / -d(box area)`` over the same step,
    the pore area of the fluid's pore network (``FluidEffect`` geometry, the void with the overlap lenses added
    back) on the network of the start state: the fluid volume expelled per unit volumetric strain (< 1: the
    contact lenses grow under the load).
    """
    wl = sim.boundary
    H0 = wl.height
    probe = None
    if volume_coupling:
        from grainscale.fluid_effect import FluidEffect

        probe = FluidEffect(residual_aperture=1e-3 * float(sim.grains.radius.mean()))
        probe.setup(sim)              # geometry only: not attached to sim.effects
        vp0, a0 = float(probe.geo.area.sum()), float(wl.area)
    for i in range(1, int(increments) + 1):
        prev = None
        for _ in range(60):
            load_top(sim, base_pa + load_pa * i / increments, None, 1000)
            s_now = H0 - wl.height
            if prev is not None and abs(s_now - prev) <= 2e-3 * abs(s_now):
                break
            prev = s_now
    E_oed = load_pa / ((H0 - wl.height) / H0)
    if probe is None:
        return E_oed
    probe._update_geo_positions(probe.geo)
    probe.geo.update_areas()
    b = (vp0 - float(probe.geo.area.sum())) / (a0 - float(wl.area))
    return E_oed, b


def load_top(sim, target_pa, cb, n_steps, k_total=None, every=100, gain=0.2, integral_steps=50.0):
    """Load control of the top wall (a PI servo): its velocity from the stress error ``e = sigma - target``,

        v = gain W / (k_total dt) * (e + (1 / integral_steps) * sum over past steps of e),

    ``k_total`` (N/m) the stiffness the wall sees (default: the contact stiffness of one row of grains).  The
    proportional part closes a fraction ``gain`` of the gap per step; the integral part removes the steady lag
    of a purely proportional servo while the sample keeps settling (under consolidation that lag was 5 % of the
    load for most of the run, so the load applied was not the step load of Terzaghi's solution).  The integral
    is clamped so that it alone never asks for more than the wall's ``max_speed`` (no wind-up).  It overshoots
    the target by 2.5-5 % for a few hundred steps after a step (the integral gathers the loading transient);
    starting the integral only near the target removes the overshoot but brings the wall to the load 2-3 x
    later, which measured worse on the multiscale cross-check, so the checks compare with Terzaghi's solution
    for the load the wall applied (``terzaghi_history``)."""
    wl = sim.boundary
    wl.set_velocity(3, 0.0)
    W = wl.width
    if k_total is None:
        k_total = sim.model.kn * max(1, int(W / (2 * float(sim.grains.radius.mean())))) / W * W
    kp = gain * W / (k_total * sim.dt)
    i_max = wl.max_speed / kp if integral_steps > 0 else 0.0
    acc = 0.0
    for s in range(int(n_steps)):
        err = wl.stress()[3] - target_pa
        if integral_steps > 0:
            acc = min(i_max, max(-i_max, acc + err / integral_steps))
        v = kp * (err + acc)
        wl.vel[3] = float(np.clip(v, -wl.max_speed, wl.max_speed))
        sim.step(1)
        if cb is not None and s % every == 0:
            cb()


# ---------------------------------------------------------------------------------------------- job glue
