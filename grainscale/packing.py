"""Packings of disks: random placement, settling under gravity, compaction by servo walls (seed quarterly
report, Subtask 4.1).

1. radii from a grain-size distribution (``gsd.GSD``), reproducible from the seed;
2. random sequential placement without overlap, largest grains first, in a box of the final width and a
   loose height (a packing fraction of ~0.45 in 2D is reachable by random sequential addition); layered
   packings place each layer's grains in their own horizontal band (alternating grain-size layers);
3. settling under gravity with PFC local damping until the unbalanced-force ratio
   ``mean|F_net| / mean|F_contact|`` is below a tolerance (PFC's equilibrium criterion) and the grains are
   at rest;
4. compaction by servo walls to a target stress: "isotropic" (all four walls) or "vertical" (top wall,
   rigid side walls: K0 conditions), until the wall stresses are within a tolerance of the target and the
   packing is in equilibrium again.

Saved and reloaded with ``io.save_packing`` / ``io.load_packing``.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .contacts import ContactModel
from .gsd import GSD
from .integrate import LocalDamping
from .simulation import Simulation
from .state import Grains, Walls

log = logging.getLogger(__name__)


@dataclass
class Packing:
    pos: np.ndarray
    radius: np.ndarray
    box: np.ndarray                 # [x_min, x_max, y_min, y_max] (m)
    density: float = 2650.0
    seed: int = 0
    meta: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.radius)

    def grains(self) -> Grains:
        return Grains.create(self.pos, self.radius, density=self.density)

    def walls(self, **kw) -> Walls:
        return Walls(pos=np.asarray(self.box, dtype=float).copy(), **kw)

    def porosity(self) -> float:
        A = (self.box[1] - self.box[0]) * (self.box[3] - self.box[2])
        return 1.0 - float(np.pi * (self.radius ** 2).sum()) / A


@njit(cache=True, error_model="numpy")
def _rsa(radius, x0, x1, y0, y1, seed, max_tries, cell, nx, ny, head, nxt, pos):
    """Random sequential addition in [x0,x1]x[y0,y1]; grains in the given order; returns #placed."""
    np.random.seed(seed)
    rmax = radius.max()
    for i in range(radius.shape[0]):
        r = radius[i]
        m = int(math.ceil((r + rmax) / cell))
        ok = False
        for t in range(max_tries):
            x = x0 + r + (x1 - x0 - 2 * r) * np.random.random()
            y = y0 + r + (y1 - y0 - 2 * r) * np.random.random()
            cx = min(int((x - x0) / cell), nx - 1)
            cy = min(int((y - y0) / cell), ny - 1)
            clash = False
            for gy in range(max(cy - m, 0), min(cy + m, ny - 1) + 1):
                if clash:
                    break
                for gx in range(max(cx - m, 0), min(cx + m, nx - 1) + 1):
                    q = head[gy * nx + gx]
                    while q >= 0:
                        dx = pos[q, 0] - x
                        dy = pos[q, 1] - y
                        s = radius[q] + r
                        if dx * dx + dy * dy < s * s:
                            clash = True
                            break
                        q = nxt[q]
                    if clash:
                        break
            if not clash:
                pos[i, 0] = x
                pos[i, 1] = y
                c = cy * nx + cx
                nxt[i] = head[c]
                head[c] = i
                ok = True
                break
        if not ok:
            return i
    return radius.shape[0]


def random_placement(radius, box, rng, max_tries=2000) -> np.ndarray:
    """Non-overlapping random centres for the given radii (placed in the given order) inside box.

    Raises ValueError naming the box when it is too small to hold them."""
    x0, x1, y0, y1 = map(float, box)
    radius = np.ascontiguousarray(radius, dtype=float)
    cell = 2.0 * float(np.median(radius))
    nx = max(1, int((x1 - x0) / cell))
    ny = max(1, int((y1 - y0) / cell))
    cell = max((x1 - x0) / nx, (y1 - y0) / ny)
    head = -np.ones(nx * ny, np.int64)
    nxt = -np.ones(len(radius), np.int64)
    pos = np.zeros((len(radius), 2))
    seed = int(rng.integers(0, 2 ** 31 - 1))
    placed = _rsa(radius, x0, x1, y0, y1, seed, max_tries, cell, nx, ny, head, nxt, pos)
    if placed < len(radius):
        raise ValueError(f"random placement: box {list(box)} m holds only {placed} of {len(radius)} grains; "
                         f"expected a larger box (packing fraction too high for random addition)")
    return pos


def place_grains(n, gsd: GSD | list, rng, width=None, aspect=1.0, loose_fraction=0.42, layers=None):
    """Radii and loose non-overlapping positions.  ``layers``: list of (GSD, fraction of grains), placed
    bottom to top in bands (repeating the list if ``layers`` is given with a repeat count in meta)."""
    bands = [(gsd, 1.0)] if layers is None else list(layers)
    fr = np.array([f for _, f in bands], dtype=float)
    fr = fr / fr.sum()
    counts = np.floor(fr * n).astype(int)
    counts[-1] = n - counts[:-1].sum()
    radii = [g.sample(int(c), rng) for (g, _), c in zip(bands, counts)]
    area = sum(float(np.pi * (r ** 2).sum()) for r in radii)
    if width is None:
        # final (dense, ~0.82) sample of aspect height/width = aspect
        width = math.sqrt(area / 0.82 / aspect)
    rmax = max(float(r.max()) for r in radii if len(r))
    if width < 4 * rmax:
        raise ValueError(f"packing width = {width:.3g} m; expected >= 4 largest radii ({4 * rmax:.3g} m)")
    pos_all, rad_all = [], []
    y = 0.0
    for r in radii:
        if len(r) == 0:
            continue
        band_h = max(float(np.pi * (r ** 2).sum()) / (loose_fraction * width), 2.2 * float(r.max()))
        order = np.argsort(-r, kind="stable")
        r = r[order]
        for attempt in range(6):
            try:
                p = random_placement(r, (0.0, width, y, y + band_h), rng)
                break
            except ValueError:
                band_h *= 1.25
        else:
            raise ValueError(f"could not place {len(r)} grains in a band of width {width:.3g} m")
        pos_all.append(p)
        rad_all.append(r)
        y += band_h
    pos = np.concatenate(pos_all)
    rad = np.concatenate(rad_all)
    # spatial order (rows of cells) for cache locality of the DEM kernels
    c = 2.0 * float(np.median(rad))
    key = np.floor(pos[:, 1] / c) * (width / c + 1) + pos[:, 0] / c
    order = np.argsort(key, kind="stable")
    return pos[order], rad[order], float(width), float(y)


def settle(sim: Simulation, tol: float = 1e-2, max_steps: int = 200000, check_every: int = 200,
           v_tol_ratio: float = 1e-3, progress=None) -> int:
    """Step until the unbalanced-force ratio < tol and max speed < v_tol_ratio * r_med / (safety dt-scale).

    Returns the number of steps taken (raises nothing when max_steps is reached; logs a warning).
    ``progress``: optional callable ``progress(steps_done, None, "settling")`` called every ``check_every`` steps
    (the total is open: the loop stops on equilibrium)."""
    g = sim.grains
    rmed = float(np.median(g.radius))
    v_tol = v_tol_ratio * rmed / sim.dt_crit
    steps = 0
    while steps < max_steps:
        sim.step(check_every)
        steps += check_every
        if progress is not None:
            progress(steps, None, "settling")
        vmax = float(np.sqrt((g.vel ** 2).sum(1)).max()) if g.n else 0.0
        if sim.n_contacts > 0 and sim.unbalanced_force_ratio() < tol and vmax < v_tol:
            return steps
    log.warning("settle: stopped after %d steps, unbalanced ratio %.3g", steps, sim.unbalanced_force_ratio())
    return steps


def compact(sim: Simulation, stress_pa: float, mode: str = "isotropic", tol: float = 0.01,
            ratio_tol: float = 1e-2, max_steps: int = 400000, check_every: int = 200, progress=None) -> int:
    """Servo walls to ``stress_pa`` ("isotropic": four walls; "vertical": top wall, sides fixed).

    ``progress``: optional callable ``progress(steps_done, None, "compacting")`` called every ``check_every``
    steps (the total is open: the loop stops when the wall stresses reach the target)."""
    wl = sim.boundary
    if not isinstance(wl, Walls):
        raise ValueError("compact: the simulation needs Walls as its boundary")
    if not (stress_pa > 0):
        raise ValueError(f"compaction stress = {stress_pa} Pa; expected > 0 Pa")
    g = sim.grains
    # bring the top wall down onto the grains
    top = float((g.pos[:, 1] + g.radius).max())
    wl.pos[3] = min(wl.pos[3], top + 0.5 * float(np.median(g.radius)))
    active = [0, 1, 2, 3] if mode == "isotropic" else [3]
    if mode not in ("isotropic", "vertical"):
        raise ValueError(f"compaction mode = {mode!r}; expected 'isotropic' or 'vertical'")
    for w in range(4):
        if w in active:
            wl.set_stress_control(w, stress_pa)
        else:
            wl.set_velocity(w, 0.0)
    steps = 0
    while steps < max_steps:
        sim.step(check_every)
        steps += check_every
        if progress is not None:
            progress(steps, None, "compacting")
        s = wl.stress()
        err = max(abs(s[w] - stress_pa) / stress_pa for w in active)
        if err < tol and sim.unbalanced_force_ratio() < ratio_tol:
            break
    else:
        log.warning("compact: stopped after %d steps", steps)
    return steps


def make_packing(n: int, gsd: GSD, seed: int = 0, model: ContactModel | None = None, width=None,
                 aspect: float = 1.0, stress_pa: float | None = 1e5, mode: str = "isotropic",
                 layers=None, density: float = 2650.0, gravity: float = 9.81, settle_tol: float = 5e-2,
                 max_steps: int = 400000, damping: float = 0.7, gravity_boost: float = 10.0,
                 return_sim: bool = False, progress=None):
    """Place, settle and compact ``n`` grains; returns a ``Packing`` (and the Simulation if asked).
    ``progress`` is handed to :func:`settle` and :func:`compact`.

    Settling runs first under ``gravity_boost`` times gravity (local damping slows a free fall to
    (1 - a) g, so the deposit would otherwise take ~10^5 steps), then under plain gravity until the
    unbalanced-force ratio is below ``settle_tol``.  The boost only shortens the fall: the weight stress
    rho g H is far below a compaction stress, which then sets the state."""
    if n < 1:
        raise ValueError(f"grains = {n}; expected >= 1")
    rng = np.random.default_rng(seed)
    model = model or ContactModel()
    pos, rad, W, H = place_grains(n, gsd, rng, width=width, aspect=aspect, layers=layers)
    g = Grains.create(pos, rad, density=density)
    rmax = float(rad.max())
    walls = Walls.box(0.0, W, 0.0, H + 2 * rmax)
    walls.max_speed = 0.05 * float(np.median(rad)) / (0.15 * math.sqrt(float(g.mass.min()) / model.kn))
    sim = Simulation(g, walls, model, gravity=(0.0, -gravity * gravity_boost), damping=LocalDamping(damping))
    n_settle = settle(sim, tol=settle_tol, max_steps=max_steps, progress=progress)
    if gravity_boost != 1.0:
        sim.gravity[:] = (0.0, -gravity)
        n_settle += settle(sim, tol=settle_tol, max_steps=max_steps, progress=progress)
    n_comp = 0
    if stress_pa:
        n_comp = compact(sim, stress_pa, mode=mode, max_steps=max_steps, progress=progress)
    pk = Packing(pos=g.pos.copy(), radius=g.radius.copy(), box=walls.pos.copy(), density=density, seed=seed,
                 meta={"settle_steps": n_settle, "compaction_steps": n_comp,
                       "compaction_stress_pa": float(stress_pa or 0.0), "mode": mode,
                       "unbalanced_force_ratio": sim.unbalanced_force_ratio(), "gsd": gsd.kind})
    return (pk, sim) if return_sim else pk


def lattice_packing(n: int, radius: float = 1e-3, polydispersity: float = 0.03, seed: int = 0,
                    compression: float = 0.0):
    """Dense triangular-lattice packing (for benchmarks and RVE tests): n ~ grains, radii
    ``r (1 +- polydispersity)``, lattice spacing ``2 r (1 - compression)``; returns (pos, radius, width, height)
    of a periodic rectangle."""
    rng = np.random.default_rng(seed)
    nx = max(2, int(round(math.sqrt(n / (math.sqrt(3) / 2)) )))
    ny = max(2, int(round(n / nx)))
    ny += ny % 2
    d = 2.0 * radius * (1.0 - compression)
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    x = (ii + 0.5 * (jj % 2) + 0.25) * d
    y = (jj + 0.5) * d * math.sqrt(3) / 2
    pos = np.stack([x.ravel(), y.ravel()], 1)
    rad = radius * (1.0 + polydispersity * rng.uniform(-1, 1, len(pos)))
    return pos, rad, nx * d, ny * d * math.sqrt(3) / 2
