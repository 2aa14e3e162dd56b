"""The DEM time loop: grains + boundary + contact model + the effects a scene switches on.

One step (velocity Verlet, kick-drift-kick; see ``integrate``):

1. half kick of velocities with the forces of the previous step (and local/viscous damping);
2. drift: positions (+ the affine field of a periodic cell), walls, cell matrix;
3. ``effect.after_positions(sim, dt)`` for each effect (a fluid updates its geometry and pressures here);
4. neighbour list rebuilt if the displacements since the last build exceed the skin (history carried over);
5. forces: gravity, contacts (Cundall & Strack 1979; bonds only when the model has them), walls,
   then ``effect.add_forces(sim)``;
6. servo: walls / cell velocities from their stress errors;
7. second half kick; stability check (non-finite values, overlap ratio, step length) -> InstabilityError.

Only what a scene names is allocated: no bond columns without bonds, no rolling column without rolling
resistance, no per-contact gather buffers in serial mode; effects allocate their own arrays in ``setup``.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numba
import numpy as np

from . import contacts as C
from . import integrate as I
from . import neighbours as NB
from . import periodic as PER
from . import threads as T
from . import walls as W
from .errors import InstabilityError
from .state import Grains, PeriodicCell, Walls

log = logging.getLogger(__name__)


@runtime_checkable
class Effect(Protocol):
    name: str

    def setup(self, sim) -> None: ...

    def after_positions(self, sim, dt) -> None: ...

    def add_forces(self, sim) -> None: ...

    def state_dict(self) -> dict: ...

    def load_state_dict(self, d) -> None: ...


@dataclass
class ContactList:
    i: np.ndarray          # (M,) int
    j: np.ndarray          # (M,) int
    normal_force: np.ndarray   # (M,) N/m, repulsive positive
    shear_force: np.ndarray    # (M,) N/m, along t = (-n_y, n_x)
    branch: np.ndarray     # (M, 2) m, x_j - x_i (minimum image)
    normal: np.ndarray     # (M, 2)
    force_on_j: np.ndarray     # (M, 2) N/m
    bonded: np.ndarray     # (M,) bool


class Simulation:
    """A 2D DEM of disks.  See the module docstring for the step; the public attributes are
    ``grains, boundary, model, dt, time, step_count, effects, wall_force, energy``."""

    def __init__(self, grains: Grains, boundary: Walls | PeriodicCell | None = None,
                 contact_model: C.ContactModel | None = None, effects=(), gravity=(0.0, -9.81),
                 damping: I.LocalDamping | I.ViscousDamping | None = None, dt: float | None = None,
                 safety: float = 0.15, parallel: bool = False, max_overlap_ratio: float = 0.9):
        self.grains = grains
        self.boundary = boundary
        self.model = contact_model if contact_model is not None else C.ContactModel()
        self.effects = list(effects)
        self.gravity = np.zeros(2) if gravity is None else np.asarray(gravity, dtype=np.float64).reshape(2)
        self.damping = damping
        if not (0 < safety <= 1):
            raise ValueError(f"safety = {safety}; expected 0 < safety <= 1 (fraction of sqrt(m_min/k_max))")
        self.safety = float(safety)
        if parallel == "auto":      # the faster path for this size class, by measurement (grainscale.threads)
            parallel = T.parallel_pays(grains.n)
        elif parallel not in (True, False):
            raise ValueError(f"parallel = {parallel!r}; expected True, False or 'auto'")
        T.choose_layer()           # threading layer (omp first) before numba.get_num_threads launches it
        self.parallel = bool(parallel)
        self.max_overlap_ratio = float(max_overlap_ratio)
        self.time = 0.0
        self.step_count = 0
        self.n_rebuilds = 0
        self.wall_force = boundary.force if isinstance(boundary, Walls) else np.zeros((4, 2))
        self.cell_stress_extra = np.zeros((2, 2))   # stress added by effects in a periodic cell (Pa)
        self.energy = {"friction": 0.0, "viscous": 0.0, "damping": 0.0, "wall_work": 0.0, "cell_work": 0.0}
        self._par = self.model.params()
        self._stats = np.zeros(8)
        self._wstats = np.zeros(4)
        self._kout = np.zeros(3)
        self._nchunk = 4 * max(1, numba.get_num_threads()) if self.parallel else 1
        self._rolling = self.model.rolling
        self._bonded = self.model.bonded
        self._bcol = self.model.bond_column()
        self._nh = self.model.hist_columns()
        self._kw = float(self.model.wall_kn if self.model.wall_kn is not None else self.model.kn)
        if isinstance(boundary, Walls) and boundary.stiffness is not None:
            self._kw = float(boundary.stiffness)
        n = grains.n
        rmed = float(np.median(grains.radius)) if n else 0.0
        self.skin = self.model.skin * rmed
        if self._bonded and self.model.bond_normal_strength:
            # a bonded pair must stay listed until it breaks in tension at delta = -T_n/k_n
            self.skin = max(self.skin, 1.5 * self.model.bond_normal_strength / self.model.kn)
        self.dt_crit = I.critical_dt(grains.mass, grains.inertia, grains.radius, max(self.model.kn, self._kw),
                                     self.model.ks, self.model.beta)
        if dt is None:
            dt = self.safety * self.dt_crit
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt = {dt} s; expected a finite value > 0 s")
        self.dt = float(dt)
        # neighbour list state
        self.a = np.zeros(0, np.int32)
        self.b = np.zeros(0, np.int32)
        self.hist = np.zeros((0, self._nh))
        self.fn = np.zeros(0)
        self._vref = np.zeros((0, 2))     # neighbour-mean velocities (relative local damping)
        self._vcount = np.zeros(0)
        self._disp = np.zeros((n, 2))
        self._wall_moved = 0.0
        self._strain_moved = 0.0
        self._cand = np.zeros(0, np.int64)
        self._cf = None      # parallel gather buffers, only in parallel mode with rolling or bonds
        # parallel plain frictional contacts run by grain blocks (no gather buffers)
        self._blocks = self.parallel and not self._rolling and not self._bonded
        # one grain block per thread: numba hands each thread one contiguous share of prange(nblk), so more
        # blocks per thread would only add straddling pairs (run serially) without balancing anything
        self._nblk = max(1, numba.get_num_threads())
        self._boff = None
        self._off = None
        self._ent = None
        self._forces_valid = False
        self._rebuild()
        for e in self.effects:
            e.setup(self)

    # ------------------------------------------------------------------ geometry helpers
    @property
    def periodic(self) -> bool:
        return isinstance(self.boundary, PeriodicCell)

    def _cellmats(self):
        if self.periodic:
            cell = self.boundary
            hinv = cell.hinv
            return True, cell.h, hinv, cell.hdot @ hinv
        return False, _EYE, _ZERO, _ZERO   # hinv = 0: the kernels' minimum image is then the identity

    def _rebuild(self):
        g = self.grains
        h = None
        if self.periodic:
            self.boundary.wrap(g.pos)
            h = self.boundary.h
        if isinstance(self.boundary, Walls):
            out = W.outside(g.pos, g.radius, self.boundary.pos, tol=0.0)
            if len(out):
                k = int(out[0])
                raise InstabilityError(
                    f"grain {k} left the box (centre {g.pos[k].tolist()} m outside walls {self.boundary.pos.tolist()})",
                    grain=k, step=self.step_count, dt=self.dt, dt_crit=self.dt_crit,
                    hint="reduce dt/safety, wall speed, or stiffness ratio; check initial overlaps")
        if self._blocks:
            # parallel search, pairs directly in grain-block order (no sort)
            a, b, self._boff = NB.build_pairs_blocks(g.pos, g.radius, self.skin, self._nblk, h=h)
        else:
            a, b = NB.build_pairs(g.pos, g.radius, self.skin, h=h, parallel=self.parallel)
        hist = np.empty((len(a), self._nh))
        if len(self.a):
            if self.parallel:
                NB.transfer_history_parallel(self.a, self.b, self.hist, a, b, g.n, hist)
            else:
                NB.transfer_history(self.a, self.b, self.hist, a, b, g.n, hist)
        else:
            hist[:] = 0.0
        self.a, self.b, self.hist = a, b, hist
        self.fn = np.zeros(len(a))
        if self.parallel and not self._blocks:
            self._cf = np.zeros((len(a), 4))
            self._off, self._ent = NB.grain_csr(a, b, g.n)
        if isinstance(self.boundary, Walls):
            self._cand = W.candidates(g.pos, g.radius, self.boundary.pos, self.skin)
        self._disp[:] = 0.0
        self._wall_moved = 0.0
        self._strain_moved = 0.0
        self.n_rebuilds += 1

    def _need_rebuild(self, maxdisp):
        if self.periodic:
            # affine relative motion of a listed pair is at most |L| * (2 r_max + skin) per unit time
            extra = self._strain_moved * (2.0 * float(self.grains.radius.max()) + self.skin)
            return 2.0 * maxdisp + extra >= self.skin
        return 2.0 * maxdisp >= self.skin or maxdisp + self._wall_moved >= self.skin

    # ------------------------------------------------------------------ bonds
    def bond_contacts(self, normal_strength=None, shear_strength=None, gap=0.0) -> int:
        """Bond every listed pair whose gap is <= gap (m).  Strengths in N/m (default: the model's)."""
        if not self._bonded:
            raise ValueError("bond_contacts: the contact model has no bonds; set bond_normal_strength / "
                             "bond_shear_strength (N/m) in ContactModel")
        tn = normal_strength if normal_strength is not None else (self.model.bond_normal_strength or 1e300)
        ts = shear_strength if shear_strength is not None else (self.model.bond_shear_strength or 1e300)
        g = self.grains
        d = g.pos[self.b] - g.pos[self.a]
        if self.periodic:
            d = self.boundary.min_image(d)
        gapv = np.sqrt((d ** 2).sum(1)) - g.radius[self.a] - g.radius[self.b]
        sel = gapv <= gap
        self.hist[sel, self._bcol] = tn
        self.hist[sel, self._bcol + 1] = ts
        return int(sel.sum())

    @property
    def n_bonds(self) -> int:
        if not self._bonded:
            return 0
        return int((self.hist[:, self._bcol] > 0).sum())

    # ------------------------------------------------------------------ forces
    def _compute_forces(self):
        g = self.grains
        gx, gy = float(self.gravity[0]), float(self.gravity[1])
        if self.parallel:
            I.reset_forces_parallel(g.force, g.torque, g.mass, gx, gy)
        else:
            I.reset_forces(g.force, g.torque, g.mass, gx, gy)
        periodic, h, hinv, L = self._cellmats()
        st = self._stats
        args = (g.pos, g.vel, g.omega, g.radius, g.mass, self.a, self.b, self.hist, self.fn, self._par,
                periodic, h, hinv, L, self.dt, g.force, g.torque, st, self._rolling)
        if self._bonded:
            if self.parallel:
                C.forces_bonded_parallel(*args, self._bcol, self._cf, self._off, self._ent, self._nchunk)
            else:
                C.forces_bonded_serial(*args, self._bcol)
        elif self._blocks:
            C.forces_blocks_parallel(g.pos, g.vel, g.omega, g.radius, g.mass, self.a, self.b, self.hist, self.fn,
                                     self._par, h, hinv, L, self.dt, g.force, g.torque, st, self._boff, self._nblk)
        elif self.parallel:
            C.forces_parallel(*args, self._cf, self._off, self._ent, self._nchunk)
        else:
            C.forces_serial(*args)
        self.energy["friction"] += st[0]
        self.energy["viscous"] += st[1]
        if isinstance(self.boundary, Walls):
            wl = self.boundary
            W.wall_forces(g.pos, g.vel, g.radius, g.mass, self._cand, wl.pos, wl.vel, self._kw,
                          self._par[3], g.force, wl.force, wl.n_contacts, self._wstats)
            self.energy["viscous"] += self._wstats[1] * self.dt
        for e in self.effects:
            e.add_forces(self)
        self._forces_valid = True

    # ------------------------------------------------------------------ stepping
    def _fused_ok(self) -> bool:
        return ((not self.parallel or self._blocks) and not self.effects and not self._relative_damping()
                and not (self.periodic and self.boundary.stress_control.any()))

    def _relative_damping(self) -> bool:
        return isinstance(self.damping, I.LocalDamping) and self.damping.reference == "neighbours"

    def _step_fused(self, n: int) -> None:
        g = self.grains
        a = self.damping.a if isinstance(self.damping, I.LocalDamping) else 0.0
        c = self.damping.c if isinstance(self.damping, I.ViscousDamping) else 0.0
        has_walls = isinstance(self.boundary, Walls)
        if has_walls:
            wl = self.boundary
            wpos, wvel, wforce, wcount = wl.pos, wl.vel, wl.force, wl.n_contacts
            wmode = np.array([1 if m == "stress" else 0 for m in wl.mode], dtype=np.int64)
            wtarget, walpha, wmax = wl.target_stress, float(wl.servo_alpha), float(wl.max_speed)
        else:
            wpos, wvel, wforce, wcount = _Z4.copy(), _Z4.copy(), np.zeros((4, 2)), np.zeros(4, np.int64)
            wmode, wtarget, walpha, wmax = np.zeros(4, np.int64), _Z4, 0.0, 0.0
        periodic = self.periodic
        h = self.boundary.h if periodic else np.eye(2)   # run_fused sets hinv = 0 when not periodic
        hdot = self.boundary.hdot if periodic else np.zeros((2, 2))
        moved = np.array([self._wall_moved, self._strain_moved, 0.0])
        en = np.array([self.energy[k] for k in ("friction", "viscous", "damping", "wall_work", "cell_work")])
        rmin = float(g.radius.min())
        rmax = float(g.radius.max())
        left = int(n)
        while left > 0:
            args = (left, g.pos, g.vel, g.force, g.radius, g.mass, g.inertia, g.theta, g.omega, g.torque, g.fixed,
                    self._disp, self.a, self.b, self.hist, self.fn, self._par, periodic, h, hdot, self.dt,
                    float(self.gravity[0]), float(self.gravity[1]), a, c, has_walls, self._cand, wpos, wvel, wmode,
                    wtarget, walpha, wmax, self._kw, wforce, wcount, self.skin, moved, self._stats, self._wstats,
                    self._kout, en, self._rolling, self._bonded, self._bcol, self.max_overlap_ratio, rmin, rmax)
            if self.parallel:
                done, status = I.run_fused_parallel(*args, self._boff, self._nblk, self._nchunk)
            else:
                done, status = I.run_fused(*args)
            left -= done
            self.step_count += done
            self.time += moved[2]
            moved[2] = 0.0
            for k, v in zip(("friction", "viscous", "damping", "wall_work", "cell_work"), en):
                self.energy[k] = float(v)
            if status == 2:
                self._check(self._kout)
                raise InstabilityError("DEM run went unstable (step length)", step=self.step_count)
            if status == 1:
                self._rebuild()
                moved[0] = 0.0
                moved[1] = 0.0
            else:
                self._wall_moved, self._strain_moved = float(moved[0]), float(moved[1])
        if periodic:
            self.boundary.wrap(g.pos)

    def step(self, n: int = 1) -> None:
        if not self._forces_valid:
            self._compute_forces()
        if self._fused_ok():
            self._step_fused(n)
            return
        g = self.grains
        dt = self.dt
        hdt = 0.5 * dt
        a = self.damping.a if isinstance(self.damping, I.LocalDamping) else 0.0
        c = self.damping.c if isinstance(self.damping, I.ViscousDamping) else 0.0
        if not self._forces_valid:
            self._compute_forces()
        ko = self._kout
        for _ in range(int(n)):
            # 1. half kick
            self._half_kick(hdt, a, c, ko)
            # 2. drift
            periodic, h, hinv, L = self._cellmats()
            if self.parallel:
                md2 = I.drift_parallel(g.pos, g.vel, g.theta, g.omega, self._disp, dt, periodic, L, self._nchunk)
            else:
                md2 = I.drift(g.pos, g.vel, g.theta, g.omega, self._disp, dt, periodic, L)
            if isinstance(self.boundary, Walls):
                wl = self.boundary
                # work done by the walls on the grains (force on wall is the reaction)
                self.energy["wall_work"] -= float((wl.force[:, 0] * np.where(np.arange(4) < 2, wl.vel, 0.0)).sum()
                                                  + (wl.force[:, 1] * np.where(np.arange(4) >= 2, wl.vel, 0.0)).sum()) * dt
                wl.pos += wl.vel * dt
                self._wall_moved += float(np.abs(wl.vel).max()) * dt
            elif periodic:
                cell = self.boundary
                self.energy["cell_work"] -= float(np.sum(cell.stress * L)) * cell.area * dt
                self._strain_moved += float(np.abs(L).max()) * dt
                PER.advance_cell(cell, dt)
            self.time += dt
            self.step_count += 1
            # 3. effects that follow the positions
            for e in self.effects:
                e.after_positions(self, dt)
            # 4. neighbour list
            maxdisp = math.sqrt(md2)
            if not math.isfinite(maxdisp):
                self._raise_nonfinite("position")
            if self._need_rebuild(maxdisp):
                self._rebuild()
            elif periodic:
                self.boundary.wrap(g.pos)
            # 5. forces
            self._compute_forces()
            # 6. servo
            if isinstance(self.boundary, Walls):
                W.servo(self.boundary, self._kw, dt)
            elif periodic and self.boundary.stress_control.any():
                from .stress import love_weber
                self.boundary.stress = love_weber(self) + self.cell_stress_extra
                PER.servo_cell(self.boundary, self.boundary.stress, self.model.kn, dt)
            # 7. second half kick
            self._half_kick(hdt, a, c, ko)
            self._check(ko)

    def _half_kick(self, hdt, a, c, ko):
        """v += (F + damping) / m * hdt (and the spins), the damping's dissipated energy booked."""
        g = self.grains
        if a > 0.0 and self._relative_damping():
            # serial: the neighbour mean is a scatter over the pair list (O(N), a few % of a fluid-coupled step)
            if self._vref.shape[0] != g.n:
                self._vref = np.zeros((g.n, 2))
                self._vcount = np.zeros(g.n)
            I.neighbour_velocity(self.a, self.b, self.fn, g.vel, self._vcount, self._vref)
            I.kick(g.vel, g.omega, g.force, g.torque, g.mass, g.inertia, g.fixed, hdt, a, c, ko, self._vref)
        elif self.parallel:
            I.kick_parallel(g.vel, g.omega, g.force, g.torque, g.mass, g.inertia, g.fixed, hdt, a, c, ko,
                            self._nchunk)
        else:
            I.kick(g.vel, g.omega, g.force, g.torque, g.mass, g.inertia, g.fixed, hdt, a, c, ko)
        self.energy["damping"] += ko[0]

    def _check(self, ko):
        st = self._stats
        ratio = max(st[2], self._wstats[2] if isinstance(self.boundary, Walls) else 0.0)
        vmax = math.sqrt(ko[1]) if ko[1] >= 0 else float("nan")
        rmin = float(self.grains.radius.min()) if self.grains.n else 1.0
        bad_v = not math.isfinite(vmax) or vmax * self.dt > 0.5 * rmin
        if not math.isfinite(ratio) or ratio > self.max_overlap_ratio or bad_v:
            if st[2] >= self._wstats[2] or not isinstance(self.boundary, Walls):
                k = int(st[3])
                grain = int(self.a[k]) if 0 <= k < len(self.a) else int(ko[2])
            else:
                grain = int(self._wstats[3])
            if bad_v and math.isfinite(ratio) and ratio <= self.max_overlap_ratio:
                grain = int(ko[2])
            raise InstabilityError(
                "DEM run went unstable" + (" (non-finite values)" if not (math.isfinite(ratio) and math.isfinite(vmax)) else ""),
                step=self.step_count, time=self.time, grain=grain, max_overlap_ratio=float(ratio),
                max_speed=float(vmax), dt=self.dt, dt_crit=self.dt_crit, dt_over_dt_crit=self.dt / self.dt_crit,
                hint="reduce dt (safety) or stiffness, add damping, or remove initial overlaps")

    def _raise_nonfinite(self, what):
        bad = np.nonzero(~np.isfinite(self.grains.pos).all(1))[0]
        raise InstabilityError(f"non-finite {what}", step=self.step_count, grain=int(bad[0]) if len(bad) else -1,
                               dt=self.dt, dt_crit=self.dt_crit, dt_over_dt_crit=self.dt / self.dt_crit)

    # ------------------------------------------------------------------ queries
    def critical_dt(self) -> float:
        return self.dt_crit

    def contacts(self, touching_only: bool = True) -> ContactList:
        g = self.grains
        if not self._forces_valid:
            self._compute_forces()
        h = self.boundary.h if self.periodic else None
        d, n, fb = C.contact_vectors(g.pos, g.radius, self.a, self.b, self.hist, self.fn, h)
        dist = np.sqrt((d ** 2).sum(1))
        bonded = (self.hist[:, self._bcol] > 0) if self._bonded else np.zeros(len(self.a), bool)
        sel = ((dist < g.radius[self.a] + g.radius[self.b]) | bonded) if touching_only else np.ones(len(self.a), bool)
        return ContactList(i=self.a[sel].astype(np.int64), j=self.b[sel].astype(np.int64),
                           normal_force=self.fn[sel].copy(), shear_force=self.hist[sel, 0].copy(),
                           branch=d[sel], normal=n[sel], force_on_j=fb[sel], bonded=bonded[sel])

    @property
    def n_contacts(self) -> int:
        return int(self._stats[4])

    def unbalanced_force_ratio(self) -> float:
        """mean |net force on a free grain| / mean |contact normal force| (PFC's equilibrium ratio)."""
        if not self._forces_valid:
            self._compute_forces()
        g = self.grains
        free = ~g.fixed
        if not free.any():
            return 0.0
        num = float(np.sqrt((g.force[free] ** 2).sum(1)).mean())
        touching = self.fn > 0
        den = float(self.fn[touching].mean()) if touching.any() else 0.0
        if den == 0.0:
            return math.inf if num > 0 else 0.0
        return num / den

    def kinetic_energy(self) -> float:
        g = self.grains
        return float(0.5 * (g.mass * (g.vel ** 2).sum(1)).sum() + 0.5 * (g.inertia * g.omega ** 2).sum())

    def elastic_energy(self) -> float:
        e = float(self._stats[5])
        if isinstance(self.boundary, Walls):
            e += float(self._wstats[0])
        return e

    def nbytes(self) -> int:
        """Memory held by the simulation's arrays (grains, pair list, history, buffers)."""
        tot = self.grains.nbytes()
        for v in (self.a, self.b, self.hist, self.fn, self._disp, self._cand, self._cf, self._off, self._ent,
                  self._boff):
            if v is not None:
                tot += v.nbytes
        return tot

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        d = {"grains/" + k: v for k, v in self.grains.state_dict().items()}
        d.update({"time": self.time, "step_count": self.step_count, "dt": self.dt,
                  "pairs_a": self.a.copy(), "pairs_b": self.b.copy(), "hist": self.hist.copy(), "fn": self.fn.copy(),
                  "disp": self._disp.copy(), "wall_moved": self._wall_moved, "strain_moved": self._strain_moved,
                  "cand": self._cand.copy(), "n_rebuilds": self.n_rebuilds})
        for k, v in self.energy.items():
            d["energy/" + k] = v
        if self.boundary is not None:
            kind = "walls" if isinstance(self.boundary, Walls) else "cell"
            for k, v in self.boundary.state_dict().items():
                d[f"{kind}/{k}"] = v
        for e in self.effects:
            for k, v in e.state_dict().items():
                d[f"effect/{e.name}/{k}"] = v
        return d

    def load_state_dict(self, d: dict) -> None:
        gd = {k[len("grains/"):]: v for k, v in d.items() if k.startswith("grains/")}
        for k, v in gd.items():
            getattr(self.grains, k)[...] = v
        self.time = float(d["time"])
        self.step_count = int(d["step_count"])
        self.dt = float(d["dt"])
        self.a = np.ascontiguousarray(d["pairs_a"], dtype=np.int32)
        self.b = np.ascontiguousarray(d["pairs_b"], dtype=np.int32)
        self.hist = np.ascontiguousarray(d["hist"], dtype=np.float64).reshape(len(self.a), self._nh)
        self.fn = np.ascontiguousarray(d["fn"], dtype=np.float64)
        self._disp = np.ascontiguousarray(d["disp"], dtype=np.float64).reshape(-1, 2)
        self._wall_moved = float(d["wall_moved"])
        self._strain_moved = float(d["strain_moved"])
        self._cand = np.ascontiguousarray(d["cand"], dtype=np.int64)
        self.n_rebuilds = int(d["n_rebuilds"])
        for k in self.energy:
            self.energy[k] = float(d["energy/" + k])
        if isinstance(self.boundary, Walls):
            wd = Walls.from_state_dict({k[6:]: v for k, v in d.items() if k.startswith("walls/")})
            for f in ("pos", "vel", "target_stress", "force"):
                getattr(self.boundary, f)[...] = getattr(wd, f)
            self.boundary.mode = wd.mode
            self.wall_force = self.boundary.force
        elif self.periodic:
            cd = PeriodicCell.from_state_dict({k[5:]: v for k, v in d.items() if k.startswith("cell/")})
            for f in ("h", "hdot", "target_stress", "stress_control", "stress"):
                getattr(self.boundary, f)[...] = getattr(cd, f)
        for e in self.effects:
            pre = f"effect/{e.name}/"
            e.load_state_dict({k[len(pre):]: v for k, v in d.items() if k.startswith(pre)})
        if self._blocks:
            order, self._boff = NB.block_order(self.a, self.b, self.grains.n, self._nblk)
            self.a, self.b = self.a[order], self.b[order]
            self.hist, self.fn = np.ascontiguousarray(self.hist[order]), np.ascontiguousarray(self.fn[order])
        elif self.parallel:
            self._cf = np.zeros((len(self.a), 4))
            self._off, self._ent = NB.grain_csr(self.a, self.b, self.grains.n)
        # forces of the saved state are in grains/force; recompute the diagnostics without touching history
        self._forces_valid = True


_Z4 = np.zeros(4)
_EYE = np.eye(2)
_ZERO = np.zeros((2, 2))
