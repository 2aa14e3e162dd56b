"""Two horizontal platens as a DEM effect: a fixed bottom platen and a rigid, massive top platen under a dead load.

For a column that is periodic in x (``PeriodicCell`` of fixed width W, tall enough that its y-periodicity never
acts): the platens are the lines ``y = y_bottom`` and ``y = y_top``; the grains between them.

Contact (the wall law of ``grainscale.walls``, reused: ``wall_forces`` with the side walls at -inf / +inf): linear
spring ``F = k_w delta``, ``delta = r - |y - y_platen|``, plus the normal dashpot ``c = 2 beta sqrt(m k_w)``,
frictionless; ``k_w`` the model's wall stiffness (``ContactModel.wall_kn``, default k_n), which the simulation's
critical step already includes.

Top platen (mass M per unit thickness, kg/m): ``M y'' = F_grains + F_fluid - q W`` with the dead load ``q`` (Pa,
compression positive) times the width: a constant force, no servo.  Its motion is damped like a grain's, PFC
local damping ``F_d = -a |F| sign(v)`` (Cundall 1987).  It is integrated by leapfrog inside the DEM step
(``after_positions``: ``v <- v + dt (F + F_d) / M``, ``y <- y + dt v`` with F the force of the last evaluation),
which is the velocity Verlet of the grains written on half-step velocities: the contact dashpot sees the platen
at the same half-step velocity as the grains.  ``max_speed`` clips |v| (a compaction aid; default none).

Other effects add their force on a platen to ``external`` (``external[0]`` bottom, ``external[1]`` top, (2, 2)
N/m): the platens reset it in their ``add_forces``, so such effects must come after the platens in
``Simulation.effects`` (``ColumnFluid`` checks).

Candidate grains (within ``r + skin`` of a platen) are refreshed with the simulation's neighbour list and
whenever the top platen has moved half a skin since the last refresh: a grain moves less than half a skin
between neighbour rebuilds, so no contact is missed.
"""
from __future__ import annotations

import math

import numpy as np

from . import walls as W
from .errors import InstabilityError

__all__ = ["Platens"]


class Platens:
    """Fixed bottom platen and dead-loaded top platen (module docstring).  ``load_pa`` (Pa, compression
    positive) and ``max_speed`` (m/s, None = no clip) may be changed between steps; ``mass`` (kg/m) default:
    the mass of one row of grains across the width."""

    name = "platens"

    def __init__(self, y_bottom: float, y_top: float, width: float, load_pa: float = 0.0, mass: float | None = None,
                 damping: float = 0.7, max_speed: float | None = None):
        if not (y_top > y_bottom):
            raise ValueError(f"platens: y_top = {y_top} m <= y_bottom = {y_bottom} m; expected y_top > y_bottom")
        if not (width > 0):
            raise ValueError(f"platens: width = {width} m; expected > 0 m")
        if not (0.0 <= damping < 1.0):
            raise ValueError(f"platens: damping = {damping}; expected 0 <= a < 1 (PFC local damping)")
        if mass is not None and not (mass > 0):
            raise ValueError(f"platens: mass = {mass} kg/m; expected > 0 kg/m")
        self.y = np.array([float(y_bottom), float(y_top)])
        self.width = float(width)
        self.load_pa = float(load_pa)
        self.mass = mass
        self.damping = float(damping)
        self.max_speed = max_speed
        self.vel = 0.0                              # top platen velocity (m/s, +y)
        self.contact_force = np.zeros((4, 2))       # force of the grains on [-, -, bottom, top] (wall_forces layout)
        self.external = np.zeros((2, 2))            # other effects' force on [bottom, top] (N/m)
        self.n_contacts = np.zeros(4, dtype=np.int64)
        self.work_load = 0.0                        # work of the dead load (J/m)
        self._stats = np.zeros(4)
        self._cand = np.zeros(0, np.int64)
        self._seen_rebuilds = -1
        self._y_refresh = math.nan

    # ------------------------------------------------------------------ Effect protocol
    def setup(self, sim) -> None:
        g = sim.grains
        if self.mass is None:
            d = 2.0 * float(g.radius.mean())
            self.mass = float(g.mass.mean()) * max(1.0, self.width / d)
        self._kw = float(sim._kw)
        self._beta = float(sim._par[3])
        self._refresh(sim)

    def wall_pos(self) -> np.ndarray:
        """[x_min, x_max, y_bottom, y_top] in the layout of ``grainscale.walls`` (sides at -inf / +inf)."""
        return np.array([-math.inf, math.inf, self.y[0], self.y[1]])

    def _refresh(self, sim) -> None:
        g = sim.grains
        self._cand = W.candidates(g.pos, g.radius, self.wall_pos(), sim.skin)
        self._seen_rebuilds = sim.n_rebuilds
        self._y_refresh = float(self.y[1])

    def net_force(self) -> float:
        """Net vertical force on the top platen (N/m, +y): grains + other effects - dead load."""
        return float(self.contact_force[3, 1] + self.external[1, 1] - self.load_pa * self.width)

    def after_positions(self, sim, dt) -> None:
        f = self.net_force()
        v = self.vel
        if self.damping > 0.0 and v != 0.0:
            f -= self.damping * abs(f) * math.copysign(1.0, v)
        v += dt * f / self.mass
        if self.max_speed is not None:
            v = max(-self.max_speed, min(self.max_speed, v))
        self.vel = v
        self.y[1] += v * dt
        self.work_load += -self.load_pa * self.width * v * dt
        if not math.isfinite(self.y[1]):
            raise InstabilityError("top platen position is not finite", step=sim.step_count, dt=sim.dt)

    def add_forces(self, sim) -> None:
        g = sim.grains
        if sim.n_rebuilds != self._seen_rebuilds or abs(self.y[1] - self._y_refresh) > 0.5 * sim.skin:
            self._refresh(sim)
        self.external[:] = 0.0
        W.wall_forces(g.pos, g.vel, g.radius, g.mass, self._cand, self.wall_pos(), np.array([0.0, 0.0, 0.0, self.vel]),
                      self._kw, self._beta, g.force, self.contact_force, self.n_contacts, self._stats)
        sim.energy["viscous"] += self._stats[1] * sim.dt
        if not (self._stats[2] <= sim.max_overlap_ratio):
            k = int(self._stats[3])
            raise InstabilityError("a grain overlaps a platen beyond the limit", step=sim.step_count, grain=k,
                                   max_overlap_ratio=float(self._stats[2]), dt=sim.dt,
                                   hint="reduce the load, the platen speed (max_speed) or dt")

    # ------------------------------------------------------------------ queries
    @property
    def height(self) -> float:
        return float(self.y[1] - self.y[0])

    def stress(self) -> np.ndarray:
        """Normal stress of the grains on [bottom, top] (Pa, compression positive)."""
        return np.array([-self.contact_force[2, 1], self.contact_force[3, 1]]) / self.width

    def outside(self, pos) -> np.ndarray:
        """Grains whose centre is below the bottom or above the top platen."""
        y = np.asarray(pos)[:, 1]
        return np.nonzero((y < self.y[0]) | (y > self.y[1]))[0]

    def elastic_energy(self) -> float:
        return float(self._stats[0])

    def state_dict(self) -> dict:
        return {"y": self.y.copy(), "vel": self.vel, "load_pa": self.load_pa, "mass": float(self.mass),
                "contact_force": self.contact_force.copy(), "external": self.external.copy(),
                "work_load": self.work_load}

    def load_state_dict(self, d) -> None:
        self.y[:] = np.asarray(d["y"], float)
        self.vel = float(d["vel"])
        self.load_pa = float(d["load_pa"])
        self.mass = float(d["mass"])
        self.contact_force[:] = np.asarray(d["contact_force"], float)
        self.external[:] = np.asarray(d["external"], float)
        self.work_load = float(d["work_load"])
        self._seen_rebuilds = -1
