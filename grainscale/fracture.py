"""Fracturing of a granular packing by pore fluid: bonded copies of a packing, point injection, broken-bond maps,
the outcome classification of gas invasion and the dimensionless numbers of the regime map.

Single fluid (seed quarterly report, Subtask 4.2).  A "tension" material is the packing with every touching contact
bonded (PFC contact bonds, ``grainscale.bonds``: a bond carries tension and shear up to its strengths ``T_n``, ``T_s``
in N/m, then breaks for good); the "no tension" material is the same packing without bonds.  ``bonded_copy`` makes
either from one compacted packing (same positions, radii, walls), so the two differ only by the bonds.

Layering: ``layer_bonds`` splits the box into horizontal bands and weakens the bonds of every other band by a
factor (a layered rock: weak and strong beds).

Point injection: ``PointInjectionFluid`` is a ``FluidEffect`` whose pores within ``radius`` of a point are held
at an injection pressure ``p_inj(t)`` (Dirichlet, like a drained wall but local).  With drained outer walls the
steady seepage from the injector loads the grains with the pressure gradient (the chord rule of
``fluid_forces``: a non-uniform pressure gives a net force ``sum_t p_t rot90(c_t)`` on a grain), which is what
breaks bonds; a uniform pressure gives no net force on any grain and breaks nothing (Biot alpha = 1).

Two fluids (seed quarterly report, Subtask 4.3; Holtzman & Juanes 2010, PRE 82, 046305; Holtzman, Szulczewski & Juanes
2012, PRL 108, 264504; Jain & Juanes 2009, JGR 114, B08101).  Dimensionless numbers, as defined here:

* fracturing number ``N_f = gamma / (mu_c sigma' d)``: capillary force per unit length of a meniscus
  (``gamma``) over the frictional resistance of a grain contact under effective stress ``sigma'`` (force per unit
  length ``sigma' d`` times the friction ``mu_c``); the published form carries geometric factors that could not
  be read here (EQUATIONS.md), so only the trend and the location of the boundary in ``N_f`` are claimed;
* modified capillary number ``Ca* = (mu_w u d / k) / delta_pc``: the viscous pressure drop of the displaced
  water over one grain diameter at the injection Darcy velocity ``u`` against the spread (standard deviation)
  of the throat entry pressures, the quantity that decides between capillary and viscous fingering (Holtzman &
  Juanes 2010 use a ratio of this kind).

Outcome classification (a stated, measurable criterion): a gas-invaded throat (both pores gas) is "opened" when
its current aperture exceeds ``(1 + f)`` times its initial aperture.  The invasion is classified as
**fracturing** when (i) at least ``min_opened`` of the invaded throats are opened and (ii) the opened throats
connected to the injector (through opened throats only) reach a distance from the injector of at least
``reach`` times the extent of the whole invaded cluster; otherwise it is **capillary invasion** ("none" when
nothing beyond the injector was invaded).  Defaults ``f = 0.5``, ``min_opened = 0.3``, ``reach = 0.3``.  In the
regime-map sweep (benchmarks/results/fracture.md) the opened fraction is bimodal (<= 0.17 or >= 0.47) and the
reach of the fracturing runs >= 0.47, so the outcome is not sensitive to these thresholds there.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from .fluid_effect import FluidEffect

log = logging.getLogger(__name__)

__all__ = ["bonded_copy", "layer_bonds", "PointInjectionFluid", "broken_bonds", "fracturing_number",
           "modified_capillary_number", "classify_invasion", "mean_conductance"]


def bonded_copy(sim, bonded: bool, normal_strength: float = 10.0, shear_strength: float = 10.0, gap: float = 0.0,
                relax_steps: int = 500, layers: int = 0, weak_factor: float = 1.0):
    """A new ``Simulation`` with the grains and walls of ``sim`` (positions, radii, walls copied; velocities zero)
    and the same contact parameters, with every pair whose surface gap is <= ``gap`` (m) bonded when ``bonded``
    (strengths in N/m), weakened in alternate bands when ``layers`` > 0 (``layer_bonds``).  Walls are fixed.
    Bonds that break while the copy relaxes are gone.  Returns (sim, number of intact bonds after relaxing)."""
    from .contacts import ContactModel
    from .integrate import LocalDamping
    from .simulation import Simulation
    from .state import Grains, Walls

    if bonded and not (normal_strength > 0 and shear_strength > 0):
        raise ValueError(f"bond strengths = ({normal_strength}, {shear_strength}) N/m; expected > 0 N/m")
    g0 = sim.grains
    m0 = sim.model
    g = Grains.create(g0.pos.copy(), g0.radius.copy(), density=float(g0.mass[0] / (math.pi * g0.radius[0] ** 2)))
    w = Walls.box(*sim.boundary.pos)
    w.max_speed = sim.boundary.max_speed
    model = ContactModel(kn=m0.kn, ks_ratio=m0.ks_ratio, friction=m0.friction, restitution=m0.restitution,
                         bond_normal_strength=float(normal_strength) if bonded else None,
                         bond_shear_strength=float(shear_strength) if bonded else None, wall_kn=m0.wall_kn,
                         skin=m0.skin)
    new = Simulation(g, w, model, gravity=(0.0, 0.0), damping=LocalDamping(0.7), dt=sim.dt)
    # carry the shear history of the copied contacts over (same grain pairs), so the copy is at rest as it is
    n = g.n
    k_old = np.minimum(sim.a, sim.b).astype(np.int64) * n + np.maximum(sim.a, sim.b)
    k_new = np.minimum(new.a, new.b).astype(np.int64) * n + np.maximum(new.a, new.b)
    order = np.argsort(k_old)
    pos = np.clip(np.searchsorted(k_old[order], k_new), 0, max(len(k_old) - 1, 0))
    if len(k_old):
        hit = k_old[order][pos] == k_new
        # shear force sign convention follows (i, j) order: flip where the pair is listed the other way round
        src = order[pos[hit]]
        flip = np.where(sim.a[src] == new.a[hit], 1.0, -1.0)
        new.hist[hit, 0] = flip * sim.hist[src, 0]
    # bonded in the copied state (the cement forms at rest, under the contact forces of the compaction), then
    # relaxed until the unbalanced-force ratio is below 1e-3; bonds whose contact already carries more shear than
    # the shear strength break at once
    nb = new.bond_contacts(gap=gap) if bonded else 0
    if nb and layers:
        layer_bonds(new, layers, weak_factor)
    for _ in range(20):
        new.step(int(relax_steps))
        if new.unbalanced_force_ratio() < 1e-3:
            break
    new.grains.vel[:] = 0.0
    new.grains.omega[:] = 0.0
    return new, new.n_bonds


def layer_bonds(sim, layers: int, weak_factor: float):
    """Layering: split the box height into ``layers`` horizontal bands; bonds whose midpoint lies in an odd
    band get ``weak_factor`` times their strengths.  Returns the band index of every grain pair in the pair
    list (``sim.a``, ``sim.b``) and the weak flag of each band."""
    if int(layers) < 1:
        raise ValueError(f"layers = {layers}; expected an integer >= 1")
    if not 0 < weak_factor <= 1:
        raise ValueError(f"weak_factor = {weak_factor}; expected 0 < factor <= 1")
    wl = sim.boundary
    p = sim.grains.pos
    y = 0.5 * (p[sim.a, 1] + p[sim.b, 1])
    band = np.clip(((y - wl.pos[2]) / (wl.pos[3] - wl.pos[2]) * layers).astype(int), 0, layers - 1)
    weak = band % 2 == 1
    if sim.n_bonds:
        c = sim._bcol
        sim.hist[weak, c] *= weak_factor
        sim.hist[weak, c + 1] *= weak_factor
    return band, np.arange(layers) % 2 == 1


class PointInjectionFluid(FluidEffect):
    """``FluidEffect`` with the pores whose centroid lies within ``radius`` (m) of ``point`` held at the injection
    pressure ``injection_pressure`` (Pa, a number or a function of time).  The injector is re-found after each
    network rebuild.  Everything else is ``FluidEffect`` (walls sealed or drained as given)."""

    def __init__(self, point, radius, injection_pressure=0.0, **kw):
        super().__init__(**kw)
        self.point = np.asarray(point, dtype=float).reshape(2)
        if not radius > 0:
            raise ValueError(f"injector radius = {radius} m; expected > 0 m")
        self.inj_radius = float(radius)
        self.injection_pressure = injection_pressure
        self.injector = np.zeros(0, dtype=np.int64)

    def _setup_boundary(self):
        self.injector = np.zeros(0, dtype=np.int64)     # the old one indexes the previous network
        super()._setup_boundary()
        self._mark_injector(self.geo.centroids())

    def _mark_injector(self, c):
        d = np.hypot(c[:, 0] - self.point[0], c[:, 1] - self.point[1])
        inj = np.nonzero(d <= self.inj_radius)[0]
        if inj.size == 0:
            inj = np.array([int(np.argmin(d))])
        self.injector = inj
        self.fixed[inj] = True
        self._apply_boundary_values(self.sim.time)

    def _apply_boundary_values(self, t):
        super()._apply_boundary_values(t)
        if self.injector.size:
            v = self.injection_pressure
            self.p_fixed[self.injector] = float(v(t)) if callable(v) else float(v)

    def injected_volume(self) -> float:
        """Fluid that entered through the injector minus what left through drained walls (m^2 per m), i.e. the
        negative of ``drained_volume`` (the injector is a Dirichlet boundary like a drained wall)."""
        return -self.drained_volume


def broken_bonds(initial_i, initial_j, sim):
    """Pairs bonded at the start (``initial_i``, ``initial_j``) that are no longer bonded in ``sim``.
    Returns (broken mask over the initial pairs, midpoints (nb, 2), orientation of the branch vector in
    [0, pi) (nb,))."""
    from .bonds import bond_state

    st = bond_state(sim)
    n = sim.grains.n
    now = set((np.minimum(st["i"], st["j"]) * n + np.maximum(st["i"], st["j"])).tolist())
    i0 = np.asarray(initial_i, dtype=np.int64)
    j0 = np.asarray(initial_j, dtype=np.int64)
    key = np.minimum(i0, j0) * n + np.maximum(i0, j0)
    broken = np.array([k not in now for k in key.tolist()], dtype=bool)
    p = sim.grains.pos
    mid = 0.5 * (p[i0[broken]] + p[j0[broken]])
    d = p[j0[broken]] - p[i0[broken]]
    ang = np.mod(np.arctan2(d[:, 1], d[:, 0]), math.pi)
    return broken, mid, ang


def mean_conductance(geo) -> float:
    """Mean throat conductance ``w^3 / (12 mu L)`` (m^2/(Pa s) per m of thickness) of the current geometry."""
    return float(np.mean(geo.cond))


def fracturing_number(surface_tension, friction, effective_stress, grain_diameter):
    """``N_f = gamma / (mu_c sigma' d)`` (module docstring).  All inputs SI; arrays broadcast."""
    g = np.asarray(surface_tension, dtype=float)
    mu = np.asarray(friction, dtype=float)
    s = np.asarray(effective_stress, dtype=float)
    d = np.asarray(grain_diameter, dtype=float)
    if np.any(mu <= 0) or np.any(s <= 0) or np.any(d <= 0):
        raise ValueError("fracturing_number: friction, effective_stress (Pa) and grain_diameter (m) must be > 0")
    out = g / (mu * s * d)
    return float(out) if out.ndim == 0 else out


def modified_capillary_number(viscosity, darcy_velocity, grain_diameter, permeability, entry_pressure_spread):
    """``Ca* = (mu u d / k) / delta_pc`` (module docstring)."""
    if not (permeability > 0 and entry_pressure_spread > 0):
        raise ValueError(f"permeability = {permeability} m^2, entry_pressure_spread = {entry_pressure_spread} Pa; "
                         "expected both > 0")
    return float(viscosity * abs(darcy_velocity) * grain_diameter / permeability / entry_pressure_spread)


def classify_invasion(th_tri, gas_pore, injector, aperture0, aperture, centroids, f=0.5, reach=0.3,
                      min_opened=0.3):
    """Classify a gas invasion (module docstring).  ``th_tri`` (Nth,2) pores of each throat; ``gas_pore`` (Np,)
    bool; ``injector`` pore indices; ``aperture0``/``aperture`` initial/current throat apertures (m);
    ``centroids`` (Np,2).  Returns a dict: ``regime`` ("fracturing" / "capillary invasion" / "none"),
    ``opened_fraction`` (of the invaded throats), ``opened_reach`` and ``invaded_reach`` (m), ``opened`` (Nth,)
    bool mask of opened invaded throats."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    th_tri = np.asarray(th_tri)
    gas = np.asarray(gas_pore, dtype=bool)
    inv = gas[th_tri[:, 0]] & gas[th_tri[:, 1]]
    opened = inv & (np.asarray(aperture) > (1.0 + f) * np.asarray(aperture0))
    n = gas.size
    inj = np.asarray(injector, dtype=np.int64)
    c0 = np.asarray(centroids)[inj].mean(axis=0) if inj.size else np.zeros(2)
    dist = np.hypot(centroids[:, 0] - c0[0], centroids[:, 1] - c0[1])
    invaded_reach = float(dist[gas].max()) if gas.any() else 0.0
    res = {"opened": opened, "opened_fraction": float(opened.sum() / max(inv.sum(), 1)),
           "invaded_reach": invaded_reach, "opened_reach": 0.0, "regime": "none"}
    injm = np.zeros(n, dtype=bool)
    injm[inj] = True
    if not (gas & ~injm).any():
        return res
    # connected component of the opened-throat graph (plus the injector pores joined together) holding the injector
    a = np.r_[th_tri[opened, 0], inj[:-1]] if inj.size > 1 else th_tri[opened, 0]
    b = np.r_[th_tri[opened, 1], inj[1:]] if inj.size > 1 else th_tri[opened, 1]
    g = coo_matrix((np.ones(a.size), (a, b)), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    if inj.size and opened.any():
        mine = (lab == lab[inj[0]]) & ~injm      # pores reached through opened throats, beyond the injector
        res["opened_reach"] = float(dist[mine].max()) if mine.any() else 0.0
    frac = res["opened_reach"] / invaded_reach if invaded_reach > 0 else 0.0
    frac_ok = frac >= reach and res["opened_fraction"] >= min_opened
    res["regime"] = "fracturing" if frac_ok else "capillary invasion"
    res["reach_ratio"] = float(frac)
    return res
