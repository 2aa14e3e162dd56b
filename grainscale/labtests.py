"""Laboratory tests on a DEM packing in a box of four servo walls (PFC-style biaxial and oedometer).

Biaxial (plane strain, 2D): side walls hold the confining stress sigma_c by servo; top and bottom walls
move at a constant axial strain rate (load), reverse for unloading, forward again (load-unload cycles).
Recorded: axial strain eps_a = (H0 - H)/H0, deviator q = sigma_yy - sigma_xx (wall stresses, compression
positive), volumetric (areal) strain eps_v = (A0 - A)/A0 (contraction positive), mean stress
p = (sigma_xx + sigma_yy)/2.

Oedometer (K0): rigid side walls and bottom, the top wall is stress-controlled through a sequence of
effective vertical stresses (loading, unloading, reloading); at each level the packing is brought to
equilibrium and the void ratio ``e = (A - A_s)/A_s`` (A_s the solid area) recorded.  Compression index
``C_c = -de/dlog10(sigma'_v)`` on the virgin loading branch; recompression index C_r on the unload-reload
branch (least-squares slopes).  K0 = sigma_xx/sigma_yy is recorded too.

Quasi-static loading needs a small inertial number ``I = eps_dot d sqrt(rho/p)`` (GDR MiDi 2004);
``strain_rate`` defaults to I = 1e-3.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from .contacts import ContactModel
from .integrate import LocalDamping
from .packing import Packing, compact
from .simulation import Simulation
from .state import Grains

log = logging.getLogger(__name__)


@dataclass
class BiaxialResult:
    axial_strain: np.ndarray
    deviator_stress_pa: np.ndarray
    volumetric_strain: np.ndarray
    mean_stress_pa: np.ndarray
    lateral_stress_pa: np.ndarray
    confining_stress_pa: float
    sim: Simulation | None = field(default=None, repr=False)

    @property
    def peak_deviator_pa(self) -> float:
        return float(self.deviator_stress_pa.max())

    @property
    def peak_friction_angle_deg(self) -> float:
        """Mobilised friction angle at peak: sin(phi) = q/(sigma_1 + sigma_3) = q / (q + 2 sigma_3)."""
        k = int(np.argmax(self.deviator_stress_pa))
        q, s3 = self.deviator_stress_pa[k], self.lateral_stress_pa[k]
        return math.degrees(math.asin(q / (q + 2 * s3)))


def _sim_from_packing(pk: Packing, model: ContactModel, damping=0.7, gravity=False) -> Simulation:
    g = Grains.create(pk.pos, pk.radius, density=pk.density)
    walls = pk.walls()
    rmed = float(np.median(pk.radius))
    walls.max_speed = 0.05 * rmed / (0.15 * math.sqrt(float(g.mass.min()) / model.kn))
    return Simulation(g, walls, model, gravity=(0.0, -9.81) if gravity else None, damping=LocalDamping(damping))


def default_strain_rate(pk: Packing, stress_pa: float, inertial_number=1e-3) -> float:
    d = 2.0 * float(np.median(pk.radius))
    return inertial_number / (d * math.sqrt(pk.density / stress_pa))


def biaxial(pk: Packing, model: ContactModel, confining_pa: float = 1e5, cycles=(0.05,),
            strain_rate: float | None = None, samples: int = 200, damping: float = 0.7,
            sim: Simulation | None = None, progress=None, reference=None, record_start: bool = True
            ) -> BiaxialResult:
    """Biaxial compression at constant confining stress.  ``cycles``: axial strain turning points, e.g.
    (0.02, 0.01, 0.05) = load to 2 %, unload to 1 %, reload to 5 %.

    ``reference = (H0, A0)``: height and area the strains refer to (default: the sample at the start), so that
    a test can be run segment by segment (checkpoints); ``record_start`` records the starting point.
    ``progress``: optional callable ``progress(steps_done, steps_total)`` called after every recorded sample."""
    if not (confining_pa > 0):
        raise ValueError(f"confining stress = {confining_pa} Pa; expected > 0 Pa")
    if any(not (0 <= c < 0.5) for c in cycles):
        raise ValueError(f"biaxial cycles = {list(cycles)}; expected axial strains in [0, 0.5)")
    if sim is None:
        sim = _sim_from_packing(pk, model, damping)
        compact(sim, confining_pa, mode="isotropic", tol=0.01, ratio_tol=1e-2)
    wl = sim.boundary
    rate = strain_rate or default_strain_rate(pk, confining_pa)
    H0, A0 = (wl.height, wl.area) if reference is None else map(float, reference)
    wl.set_stress_control(0, confining_pa)
    wl.set_stress_control(1, confining_pa)
    start = (H0 - wl.height) / H0
    total = sum(abs(b - a) for a, b in zip((start,) + tuple(cycles[:-1]), cycles))
    steps_total = max(int(total / (rate * sim.dt)), samples)
    every = max(1, steps_total // samples)
    ea, q, ev, p, s3 = [], [], [], [], []

    def record():
        s = wl.stress()
        sxx = 0.5 * (s[0] + s[1])
        syy = 0.5 * (s[2] + s[3])
        ea.append((H0 - wl.height) / H0)
        q.append(syy - sxx)
        ev.append((A0 - wl.area) / A0)
        p.append(0.5 * (sxx + syy))
        s3.append(sxx)

    if record_start:
        record()
    current = (H0 - wl.height) / H0
    done = 0
    for target in cycles:
        sign = 1.0 if target > current else -1.0
        while sign * (target - ((H0 - wl.height) / H0)) > 0:
            v = sign * rate * wl.height / 2.0
            wl.set_velocity(2, v)        # bottom moves up when loading
            wl.set_velocity(3, -v)       # top moves down
            sim.step(every)
            done += every
            record()
            if progress is not None:
                progress(done, steps_total)
        current = target
    wl.set_velocity(2, 0.0)
    wl.set_velocity(3, 0.0)
    return BiaxialResult(np.array(ea), np.array(q), np.array(ev), np.array(p), np.array(s3), confining_pa, sim)


@dataclass
class OedometerResult:
    effective_stress_pa: np.ndarray
    void_ratio: np.ndarray
    k0: np.ndarray
    branch: np.ndarray          # 0 = virgin loading, 1 = unloading, 2 = reloading
    compression_index: float
    recompression_index: float
    sim: Simulation | None = field(default=None, repr=False)


def _slope(x, y):
    if len(x) < 2:
        return float("nan")
    A = np.vstack([x, np.ones_like(x)]).T
    return float(np.linalg.lstsq(A, y, rcond=None)[0][0])


def oedometer_levels(stresses_pa, unload_to_pa=None):
    """[(stress, branch)] for loading through ``stresses_pa``, unloading to ``unload_to_pa``, reloading."""
    st = [float(s) for s in stresses_pa]
    if any(s <= 0 for s in st) or any(b <= a for a, b in zip(st, st[1:])):
        raise ValueError(f"oedometer stresses = {st} Pa; expected positive and increasing")
    levels = [(s, 0) for s in st]
    if unload_to_pa:
        down = [s for s in reversed(st[:-1]) if s >= unload_to_pa]
        levels += [(s, 1) for s in down]
        levels += [(s, 2) for s in reversed(down[:-1])] + [(st[-1], 2)]
    return levels


def oedometer_level(sim: Simulation, stress_pa: float, tol=0.01, ratio_tol=1e-2, max_steps=200000, progress=None):
    """Bring the K0 sample to ``stress_pa`` on the top wall; returns (sigma'_v, void ratio, K0).
    ``progress`` is handed to :func:`~grainscale.packing.compact`."""
    wl = sim.boundary
    solid = float(np.pi * (sim.grains.radius ** 2).sum())
    compact(sim, stress_pa, mode="vertical", tol=tol, ratio_tol=ratio_tol, max_steps=max_steps, progress=progress)
    ws = wl.stress()
    sv = 0.5 * (ws[2] + ws[3])
    return sv, (wl.area - solid) / solid, 0.5 * (ws[0] + ws[1]) / sv


def oedometer_indices(sig, e, br):
    """C_c from the upper half of the virgin branch (normally consolidated part), C_r from unload-reload."""
    sig, e, br = map(np.asarray, (sig, e, br))
    virgin = br == 0
    lv = np.log10(sig[virgin])
    half = max(2, int(np.ceil(virgin.sum() / 2)))
    cc = -_slope(lv[-half:], e[virgin][-half:])
    un = br >= 1
    cr = -_slope(np.log10(sig[un]), e[un]) if un.any() else float("nan")
    return cc, cr


def oedometer(pk: Packing, model: ContactModel, stresses_pa=(2e4, 5e4, 1e5, 2e5, 4e5, 8e5),
              unload_to_pa: float | None = 1e5, damping: float = 0.7, tol: float = 0.01,
              ratio_tol: float = 1e-2, max_steps_per_level: int = 200000, sim: Simulation | None = None,
              progress=None) -> OedometerResult:
    """K0 compression through ``stresses_pa`` (increasing), then unload to ``unload_to_pa`` and reload to the
    last level (recompression branch)."""
    levels = oedometer_levels(stresses_pa, unload_to_pa)
    if sim is None:
        sim = _sim_from_packing(pk, model, damping)
    sig, e, k0, br = [], [], [], []
    for n, (s, b) in enumerate(levels):
        a, b_e, c = oedometer_level(sim, s, tol, ratio_tol, max_steps_per_level)
        sig.append(a)
        e.append(b_e)
        k0.append(c)
        br.append(b)
        if progress is not None:
            progress(n + 1, len(levels))
    cc, cr = oedometer_indices(sig, e, br)
    return OedometerResult(*map(np.asarray, (sig, e, k0, br)), cc, cr, sim)
