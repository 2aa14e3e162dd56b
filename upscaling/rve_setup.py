"""Preparing RVEs for the tests of ``upscaling.rve``: settings, periodic packings, clones, quasi-static relaxation.

* :func:`random_periodic_packing`: random sequential addition in a periodic cell (optionally in alternating
  fine/coarse layers), compaction with soft contacts (kn = 100 p) by strain control with velocity quenching,
  Newton corrections of the isotropic strain to the target stress, then the target stiffness, an affine
  unloading in steps of at most half the mean overlap (:func:`_newton_stress`; secant modulus from the overlaps,
  ``K ~ sigma_m / (2 <delta/l>)`` for linear springs), a reset of the shear history (unloading leaves contacts at
  the Coulomb limit) and a final relaxation.
* :func:`hex_packing_rve`: the regular hexagonal packing (verification against ``upscaling.lattice_theory``).
* :func:`clone`: an independent copy (grains, cell, contact history) with new effects, so every test starts from
  the same state; :func:`relax`: PFC local damping until the unbalanced-force ratio is below a tolerance.
* :func:`save_rve` / :func:`load_rve`: a prepared RVE as .npz.

References: PFC2D manual (servo, local damping, unbalanced-force ratio); Kruyt & Rothenburg 1998 (periodic DEM).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from grainscale.contacts import ContactModel
from grainscale.integrate import LocalDamping
from grainscale.simulation import Simulation
from grainscale.state import Grains, PeriodicCell
from grainscale.stress import love_weber

log = logging.getLogger(__name__)

__all__ = ["RVESettings", "hex_packing_rve", "random_periodic_packing", "clone", "relax", "cell_stress",
           "pore_porosity", "save_rve", "load_rve"]


@dataclass
class RVESettings:
    """Knobs of the RVE tests (contact model, relaxation, loading)."""
    kn: float = 1.0e9                 # contact normal stiffness, Pa (N/m per m); kn/p ~ 1e4: rigid grains
    ks_ratio: float = 0.5
    friction: float = 0.5
    density: float = 2650.0           # kg/m^3
    damping: float = 0.7              # PFC local damping for the quasi-static relaxation
    safety: float = 0.15              # dt = safety sqrt(m_min/k_max)
    ramp_steps: int = 100             # steps over which each strain increment is applied
    relax_tol: float = 1e-5           # unbalanced-force ratio at equilibrium (1e-5: K within 0.03 % of 1e-6)
    relax_chunk: int = 100
    relax_max_steps: int = 20000
    amplitudes: tuple = (1e-6, 2e-6)  # two strain amplitudes (linearity check): ~1 % of the overlap p/kn
    n_points: int = 1                 # load increments between successive amplitudes (curve points)
    linear_tol: float = 0.05          # max relative difference of the two amplitudes' values
    parallel: bool = False            # the DEM's parallel kernels (numba threads)

    def __post_init__(self):
        if len(self.amplitudes) < 1 or any(not (0 < a < 0.05) for a in self.amplitudes):
            raise ValueError(f"amplitudes = {self.amplitudes}; expected strains in (0, 0.05)")
        self.amplitudes = tuple(sorted(float(a) for a in self.amplitudes))
        if self.n_points < 1:
            raise ValueError(f"n_points = {self.n_points}; expected >= 1")
        if not (0 < self.relax_tol < 1):
            raise ValueError(f"relax_tol = {self.relax_tol}; expected 0 < relax_tol < 1 (force ratio)")
        if self.ramp_steps < 1:
            raise ValueError(f"ramp_steps = {self.ramp_steps}; expected >= 1")

    def model(self) -> ContactModel:
        return ContactModel(kn=self.kn, ks_ratio=self.ks_ratio, friction=self.friction)


# ------------------------------------------------------------------------------------------------ packings
def _sim(grains, cell, settings: RVESettings, effects=(), model=None, dt=None) -> Simulation:
    return Simulation(grains, cell, model or settings.model(), effects=effects, gravity=None,
                      damping=LocalDamping(settings.damping), dt=dt, safety=settings.safety,
                      parallel=settings.parallel)


def hex_packing_rve(nx: int, ny: int, radius: float, settings: RVESettings | None = None,
                    overlap: float = 1e-4) -> Simulation:
    """A periodic hexagonal packing of ``nx * ny`` equal disks (``ny`` even), pre-compressed by a relative
    ``overlap`` (spacing ``d = 2 R (1 - overlap)``).  Already in equilibrium (every grain a centre of symmetry)."""
    settings = settings or RVESettings()
    if ny % 2 or nx < 2 or ny < 2:
        raise ValueError(f"hex lattice {nx} x {ny}; expected nx >= 2 and an even ny >= 2 (periodic rows)")
    if not (0 < overlap < 0.05):
        raise ValueError(f"overlap = {overlap}; expected 0 < overlap < 0.05 (fraction of the diameter)")
    d = 2.0 * radius * (1.0 - overlap)
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    pos = np.column_stack([((ix + 0.5 * (iy % 2)) * d).ravel(), (iy * d * math.sqrt(3) / 2).ravel()])
    pos += np.array([0.25 * d, 0.25 * d])
    cell = PeriodicCell(h=np.diag([nx * d, ny * d * math.sqrt(3) / 2]))
    g = Grains.create(pos, np.full(len(pos), radius), density=settings.density)
    sim = _sim(g, cell, settings)
    sim.step(1)
    return sim


def _layered_rsa(n, W, H, r_mean, poly, layers, layer_ratio, rng):
    """Random sequential addition in a W x H box, optionally in horizontal layers of alternating size."""
    from grainscale.pore_network import rsa_disks

    if layers <= 0:
        return rsa_disks(n, [0.0, W, 0.0, H], r_mean, poly, seed=int(rng.integers(2 ** 31)))
    pos, rad = [], []
    # fine and coarse layers of equal thickness holding equal solid areas: n_f + n_c = n grains with
    # n_f rf^2 = n_c rc^2, rc = layer_ratio rf, and the solid area of n grains of radius r_mean
    q = layer_ratio ** 2
    n_f = n * q / (1.0 + q)
    n_c = n / (1.0 + q)
    rf = r_mean * math.sqrt((1.0 + q) / (2.0 * q))
    rc = layer_ratio * rf
    band = H / (2 * layers)
    nf_layer = max(1, int(round(n_f / layers)))
    nc_layer = max(1, int(round(n_c / layers)))
    for k in range(2 * layers):
        r, m = (rf, nf_layer) if k % 2 == 0 else (rc, nc_layer)
        p, rr = rsa_disks(m, [0.0, W, k * band, (k + 1) * band], r, poly, seed=int(rng.integers(2 ** 31)))
        pos.append(p)
        rad.append(rr)
    return np.concatenate(pos), np.concatenate(rad)


def random_periodic_packing(n_grains: int, seed: int = 0, radius: float = 1e-4, polydispersity: float = 0.3,
                            confining_pa: float = 1e5, settings: RVESettings | None = None, layers: int = 0,
                            layer_ratio: float = 2.0, compaction_friction: float | None = 0.1,
                            packing_fraction0: float = 0.45, aspect: float = 1.0, max_steps: int = 60000,
                            tol: float | None = None, reset_shear: bool = True) -> Simulation:
    """A random packing in a periodic cell compacted isotropically to ``confining_pa`` (Pa) and relaxed.

    Random sequential addition (``grainscale.pore_network.rsa_disks``) at ``packing_fraction0`` in a cell of
    aspect ratio ``aspect`` (height/width); radii uniform in ``radius (1 +- polydispersity)``.  ``layers > 0``
    makes ``2 layers`` horizontal bands alternating fine and coarse grains (size ratio ``layer_ratio``): a
    layered, anisotropic packing.  The cell servo (``grainscale.periodic``) compacts with friction
    ``compaction_friction`` (default 0.1; None: ``settings.friction``; lower values give denser packings, 0 gives packings
    that may unjam at fixed volume), then the contacts get ``settings.friction`` and the packing is relaxed at
    fixed cell to ``tol`` (default ``settings.relax_tol``).
    """
    settings = settings or RVESettings()
    if n_grains < 4:
        raise ValueError(f"n_grains = {n_grains}; expected >= 4")
    if not (confining_pa > 0):
        raise ValueError(f"confining_pa = {confining_pa} Pa; expected > 0 Pa")
    rng = np.random.default_rng(seed)
    solid = n_grains * math.pi * radius ** 2 * (1.0 + polydispersity ** 2 / 3.0)
    frac = packing_fraction0
    for attempt in range(8):
        W = math.sqrt(solid / frac / aspect)
        H = aspect * W
        try:
            pos, rad = _layered_rsa(n_grains, W, H, radius, polydispersity, layers, layer_ratio, rng)
            break
        except ValueError:        # random sequential addition jammed: a looser start
            frac *= 0.9
    else:
        raise ValueError(f"packing_fraction0 = {packing_fraction0}: random placement of {n_grains} grains failed "
                         f"down to {frac:.3g}; expected a looser start (0.05-0.5)")
    g = Grains.create(pos, rad, density=settings.density)
    cell = PeriodicCell(h=np.diag([W, H]))
    mu0 = settings.friction if compaction_friction is None else compaction_friction
    # compaction with soft contacts (kn = 100 p: overlaps ~1e-2 of a diameter, a well-jammed, stable packing),
    # then the target stiffness and an affine unloading to the target stress (overlaps -> p/kn)
    kn_prep = min(settings.kn, 100.0 * confining_pa)
    sim = _sim(g, cell, settings, model=ContactModel(kn=kn_prep, ks_ratio=settings.ks_ratio, friction=mu0))
    steps = 0
    tol = settings.relax_tol if tol is None else tol
    sig_m = lambda s: 0.5 * float(np.trace(love_weber(s)))  # noqa: E731
    # phase 1: strain-controlled isotropic compression, fast (1e-4 per step) while the packing is loose, then
    # slow (1e-5 per step, 1e-3 of the overlap) until it carries the target stress.  Fluctuating velocities are
    # quenched after every chunk: local damping does not act on free-flying grains, and a granular gas heated by
    # the compression would carry the stress by collisions instead of by a static contact network
    for rate, until, chunk in ((1e-4, 0.05, 10), (1e-5, 1.0, 10)):
        while steps < max_steps and sig_m(sim) < until * confining_pa:
            cell.hdot[:] = -(rate / sim.dt) * cell.h
            sim.step(chunk)
            steps += chunk
            sim.grains.vel[:] = 0.0
            sim.grains.omega[:] = 0.0
    cell.hdot[:] = 0.0
    n, _ = relax(sim, 10 * tol, settings.relax_chunk, settings.relax_max_steps, warn=False)
    steps += n
    steps += _newton_stress(sim, confining_pa, 0.05, None, 10 * tol, settings)
    # phase 2: the target contact model (stiffness, friction; new time step), unloaded to the target stress
    sim = clone(sim, settings=settings, model=settings.model(), dt=None)
    steps += _newton_stress(sim, confining_pa, 0.02, None, 10 * tol, settings)
    if reset_shear:
        # unloading by a factor ~100 leaves many contacts at the Coulomb limit (|Fs| = mu Fn): a shear increment
        # would make them slide at once.  Clearing the shear history and relaxing again lets the packing build
        # only the tangential forces its equilibrium needs (PFC practice for a clean elastic start)
        sim.hist[:, 0] = 0.0
        sim._compute_forces()
        n, _ = relax(sim, 10 * tol, settings.relax_chunk, settings.relax_max_steps, warn=False)
        steps += n + _newton_stress(sim, confining_pa, 0.02, None, 10 * tol, settings)
    out = sim
    n_relax, ratio = relax(out, tol, settings.relax_chunk, settings.relax_max_steps)
    log.info("periodic packing: %d grains, %d compaction + %d relaxation steps, unbalanced ratio %.2e, "
             "mean stress %.4g Pa (target %.4g)", n_grains, steps, n_relax, ratio,
             0.5 * np.trace(love_weber(out)), confining_pa)
    return out


_SAME = object()


def clone(sim: Simulation, effects=(), settings: RVESettings | None = None, model=None, dt=_SAME) -> Simulation:
    """An independent copy of a dry periodic simulation (grains, cell, contact history), with new effects
    (and optionally a new contact model; ``dt=None`` then recomputes the step from its stiffness)."""
    g = Grains.from_state_dict(sim.grains.state_dict())
    cell = PeriodicCell.from_state_dict(sim.boundary.state_dict())
    new = Simulation(g, cell, model or sim.model, effects=(), gravity=None, damping=sim.damping,
                     dt=sim.dt if dt is _SAME else dt, safety=sim.safety, parallel=sim.parallel)
    state = {k: v for k, v in sim.state_dict().items() if not k.startswith("effect/")}
    state["dt"] = new.dt
    new.load_state_dict(state)
    if model is not None:
        # forces of the new model at the loaded state (relaxed: velocities ~ 0, so the incremental shear
        # history is unchanged to that order)
        new._compute_forces()
    new.effects = list(effects)
    for e in new.effects:
        e.setup(new)
    return new


def _newton_stress(sim, target, rtol, K_guess, tol, settings, max_iter=16) -> int:
    """Affine isotropic strain corrections (ramped, relaxed) until the mean stress is within rtol of target.

    Secant modulus from the last two states (first guess from the overlaps, :func:`_overlap_modulus`).  An
    unloading step removes at most half of the mean overlap ratio, so that the contact network is unloaded
    gradually instead of opened at once.  Returns the steps taken."""
    cell = sim.boundary
    K_est, prev, steps = (K_guess if K_guess is not None else None), None, 0
    for _ in range(max_iter):
        sm, area = 0.5 * float(np.trace(love_weber(sim))), cell.area
        if abs(sm - target) <= rtol * target:
            break
        K_ov, ratio = _overlap_modulus(sim)
        if prev is not None and abs(prev[1] - area) > 0:
            K_sec = (sm - prev[0]) / ((prev[1] - area) / area)
            K_est = K_sec if K_sec > 0 else K_ov
        elif K_est is None:
            K_est = K_ov
        prev = (sm, area)
        de = 0.5 * (target - sm) / K_est                  # linear strain increment, compression positive
        de = float(np.clip(de, -0.5 * ratio if ratio > 0 else -1e-3, 0.02))
        log.debug("newton: sigma_m %.4g Pa (target %.4g), K_est %.4g Pa, strain %.3g", sm, target, K_est, de)
        _ramp(sim, -de * np.eye(2), settings.ramp_steps)
        n, _ = relax(sim, tol, settings.relax_chunk, settings.relax_max_steps, warn=False)
        steps += n + settings.ramp_steps
    return steps


def _overlap_modulus(sim) -> float:
    """Secant bulk modulus of a linear-spring packing from its overlaps, and the mean overlap ratio: stress is
    homogeneous of degree one in the overlaps, and an affine linear strain e changes each by ``e |l|``, so
    ``K ~ sigma_m / (2 <delta/|l|>)`` (force-weighted mean); exact while no contact opens."""
    cl = sim.contacts()
    g = sim.grains
    L = np.sqrt((cl.branch ** 2).sum(1))
    delta = g.radius[cl.i] + g.radius[cl.j] - L
    f = np.maximum(cl.normal_force, 0.0)
    ratio = float((f * delta / L).sum() / max(f.sum(), 1e-300))
    sm = 0.5 * float(np.trace(love_weber(sim)))
    return (sm / (2.0 * ratio) if ratio > 0 and sm > 0 else 0.25 * sim.model.kn), ratio


def relax(sim: Simulation, tol: float = 1e-4, chunk: int = 100, max_steps: int = 20000,
          warn: bool = True) -> tuple[int, float]:
    """Step until the unbalanced-force ratio is below ``tol``; returns (steps, final ratio).  A relaxation that
    stops at ``max_steps`` above ``tol`` is logged as a warning (``warn``) or at debug level (intermediate
    states of the packing's preparation)."""
    steps = 0
    ratio = sim.unbalanced_force_ratio()
    while ratio > tol and steps < max_steps:
        sim.step(chunk)
        steps += chunk
        ratio = sim.unbalanced_force_ratio()
    if ratio > tol:
        (log.warning if warn else log.debug)("relaxation stopped at %d steps with unbalanced-force ratio %.2e > "
                                             "%.2e", steps, ratio, tol)
    return steps, ratio


def cell_stress(sim: Simulation) -> np.ndarray:
    """Total average stress of the cell (Pa, compression positive): contacts (Love-Weber) + fluid."""
    return love_weber(sim) + sim.cell_stress_extra


def pore_porosity(sim: Simulation, fluid=None) -> float:
    """Porosity = pore area of the network / cell area (the phi of ``M = Kf/phi``)."""
    if fluid is not None:
        return float(fluid.geo.area.sum() / sim.boundary.area)
    from .permeability import network_from_packing

    g = network_from_packing(sim.grains.pos, sim.grains.radius, sim.boundary.h, 1e-3)
    return float(g.pore_volume.sum() / sim.boundary.area)


def _ramp(sim: Simulation, dE: np.ndarray, steps: int) -> None:
    cell = sim.boundary
    T = steps * sim.dt
    cell.hdot[:] = (np.asarray(dE) / T) @ cell.h
    sim.step(steps)
    cell.hdot[:] = 0.0


def save_rve(sim: Simulation, path) -> None:
    """Save a prepared (dry, periodic) RVE to ``path`` (.npz): grains, cell and contact history."""
    state = {k: np.asarray(v) for k, v in sim.state_dict().items() if not k.startswith("effect/")}
    m = sim.model
    state["model"] = np.array([m.kn, m.ks_ratio, m.friction, m.restitution])
    state["safety"] = np.array(sim.safety)
    np.savez(path, **{k.replace("/", "__"): v for k, v in state.items()})


def load_rve(path, settings: RVESettings | None = None) -> Simulation:
    """Load an RVE saved by :func:`save_rve` (damping and parallel mode from ``settings``)."""
    settings = settings or RVESettings()
    with np.load(path) as z:
        d = {k.replace("__", "/"): z[k] for k in z.files}
    kn, ksr, mu, e = (float(x) for x in d.pop("model"))
    safety = float(d.pop("safety"))
    g = Grains.from_state_dict({k[len("grains/"):]: v for k, v in d.items() if k.startswith("grains/")})
    cell = PeriodicCell.from_state_dict({k[len("cell/"):]: v for k, v in d.items() if k.startswith("cell/")})
    model = ContactModel(kn=kn, ks_ratio=ksr, friction=mu, restitution=e)
    sim = Simulation(g, cell, model, gravity=None, damping=LocalDamping(settings.damping), dt=float(d["dt"]),
                     safety=safety, parallel=settings.parallel)
    sim.load_state_dict({k: (v.item() if v.ndim == 0 else v) for k, v in d.items()})
    return sim
