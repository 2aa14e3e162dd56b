r"""RVE protocol along a bed point's stress path: a periodic cell prepared as the bed's sediment, brought to the
point's state by its history, then drained uniaxial-strain (oedometric) increments -> E_oed, K0, b, M, B, k.

Preparation (:class:`SedimentPreparation`, the same grain model and compaction as the grain columns of
``workflows.jobs.fluid_setup.dense_packing``): random sequential addition, isotropic compaction with the
column's friction, contact stiffness, damping and radii (``rve_setup.random_periodic_packing``) to
``sigma_iso = min(compaction stress, smallest sigma'_v,max)``.

History (2D, compression positive, vertical = y, lateral width of the cell fixed: ``eps_xx = 0``):

1. uniaxial-strain (K0) loading to ``sigma'_v,max`` (the preconsolidation stress): vertical strain only,
2. unloading to ``sigma'_v = sigma'_v,max / OCR``.

Each target is reached by Newton corrections of the vertical strain (:func:`uniaxial_to`, as
``rve_setup._newton_stress``): the strain is ramped at most ``strain_rate`` per step (quasi-static), the cell
held fixed and the packing relaxed (PFC local damping, unbalanced-force ratio below ``relax_tol``) after each
correction, until ``|sigma_yy - target| <= stress_rtol target``.  Every recorded state is a static equilibrium
at a fixed cell, so ``eps_xx = 0`` holds exactly and the stresses are not those of a moving servo.

Increments at the state (drained: dry rigid grains), a stress step ``d sigma'_v = +-increment``:

* constrained modulus ``E_oed = d sigma'_v / d eps_v`` (``eps_v = eps_yy = -dA/A``, the measured stress change),
* ``K0 = sigma'_h / sigma'_v`` at the state (``sigma_xx / sigma_yy``) and its increment ratio
  ``d sigma'_h / d sigma'_v`` (``dk0``),
* storage factor ``b = -d V_p / -d A``: the pore area lost per unit area strain, ``V_p`` the pore area of the
  regular-triangulation network with the contact lenses added back (``rve_setup.pore_porosity``; the void the
  ``FluidEffect`` fills), the network rebuilt at both states (``V_p = A - A_solid + A_lens`` does not depend on the
  triangulation, so ``b = 1 - dA_lens/dA``),
* Biot modulus of the rigid-grain fluid model ``M = Kf / phi`` (``phi = V_p / A``, EQUATIONS.md),
* undrained Skempton coefficient under uniaxial strain of that model: the stress side carries the full pore
  pressure (chord rule, ``alpha = 1``) while a strain ``eps`` expels ``b eps`` of fluid, so ``p = b M eps``,
  ``d sigma = E_oed eps + p`` and

      B = b M / (E_oed + b M)

  (as ``workflows.jobs.multiscale_columns.derived``; the continuum column takes the equivalent Biot material
  ``alpha = 1``, ``M' = b M``, ``k' = k / b``).  A symmetric Biot material with ``alpha = b`` would give
  ``B = b M / (E_oed + b^2 M) -> 1/b > 1`` for ``M >> E_oed``, which rigid grains cannot do.  Also measured by
  a sealed step (:func:`undrained_increment`, ``skempton_b_measured`` = dp / d sigma_yy of a 1e-6 strain with
  the pore fluid): 0.99936-0.99941 against the formula's 0.99946-0.99952 (150-1000 grains; 1 - B is set by the
  small-strain modulus, ~20 % above the increment's), and its ``dp / (M eps)`` equals the drained b within
  0.3 % (1000 grains; 0-2 % at 200).  The shortfall 1 - b is the O(sqrt(p/kn)) undrained deficit of ``upscaling.rve`` (13 % at kn/p = 100),
* the permeability tensor of the state (``upscaling.permeability.packing_permeability``, the column's residual
  aperture).

Branches at each level: *reloading* (the state after unloading from sigma'_v,max; its loading increment
``+increment`` stays on that branch while ``sigma'_v + increment <= sigma'_v,max``), its *unloading* increment
(``-increment``), and *virgin* (the state where the first K0 loading passes the level, the increment loading
past it: normally consolidated, OCR = 1).  Virgin states within a factor ~2 of the isotropic compaction keep
its memory (K0 = 1 at the isotropic stress; measured 0.86-0.89 after K0 loading by a factor 1.3, 0.55-0.72
after a factor 10, 200-1000 grains).  For elastoplastic granular media the virgin branch is softer (contacts
slide, the fabric changes) than the reloading branch (Wood 1990, ch. 3; Lambe & Whitman 1969, ch. 11); Jaky's
``K0 = 1 - sin phi'`` is the lateral-stress ratio of normally consolidated sediment, and an overconsolidated
one pushes more sideways, ``K0_oc = K0_nc OCR^sin phi'`` (Mayne & Kulhawy 1982).

:func:`stress_path_sample` runs one seed (top-level, plain data: picklable for a process pool or Dask);
:func:`run_stress_path_ensemble` maps it over seeds through a ``runner(fn, tasks)``; ``upscaling.tables`` makes
the stress-dependent tables with spreads.

References: Wood 1990, *Soil Behaviour and Critical State Soil Mechanics*; Jaky 1944; Wang 2000, ch. 2; PFC2D
manual (servo, local damping).
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass
from typing import Callable, Sequence

import numpy as np

from .rve_setup import (RVESettings, _newton_stress, _ramp, cell_stress, clone, pore_porosity,
                        random_periodic_packing, relax)

log = logging.getLogger(__name__)

__all__ = ["SedimentPreparation", "StressPathSettings", "prepare_sediment", "uniaxial_to",
           "oedometric_increment", "undrained_increment", "state_properties", "stress_path_sample", "stress_path_record", "make_stress_path_tasks",
           "run_stress_path_ensemble", "BRANCHES", "QUANTITIES"]

BRANCHES = ("reloading", "unloading", "virgin")
QUANTITIES = ("effective_stress_pa", "constrained_modulus_pa", "k0", "dk0", "storage_factor", "porosity",
              "biot_modulus_pa", "skempton_b", "skempton_b_measured", "storage_factor_undrained", "permeability_m2",
              "preconsolidation_pa", "solid_fraction")


@dataclass(frozen=True)
class SedimentPreparation:
    """The bed sediment's grain model and compaction (no defaults: built from the column's settings,
    ``workflows.jobs.upscaling_job.column_sediment``, so the RVE and the columns cannot drift apart).

    kn (N/m per m), ks_ratio, friction (Coulomb, of the tests), compaction_friction (during the isotropic
    compaction), radius (m, mean), polydispersity (radii uniform in r (1 +- this)), density (kg/m^3), damping (PFC
    local damping), compaction_stress_pa (isotropic compaction), packing_fraction0 (solid fraction of the random
    placement)."""
    kn: float
    ks_ratio: float
    friction: float
    compaction_friction: float
    radius: float
    polydispersity: float
    density: float
    damping: float
    compaction_stress_pa: float
    packing_fraction0: float

    def __post_init__(self):
        for name in ("kn", "radius", "density", "compaction_stress_pa"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"SedimentPreparation.{name} = {v}; expected a finite value > 0 (SI)")
        if not (0 <= self.damping < 1):
            raise ValueError(f"SedimentPreparation.damping = {self.damping}; expected 0 <= damping < 1")
        if not (0 < self.packing_fraction0 < 0.8):
            raise ValueError(f"SedimentPreparation.packing_fraction0 = {self.packing_fraction0}; expected (0, 0.8)")

    @classmethod
    def from_packing_section(cls, packing: dict, damping: float, placement_fraction: float,
                             ks_ratio: float | None = None) -> "SedimentPreparation":
        """From a column's ``[packing]`` keys (``fluid_setup.PACKING``): the compaction uses the contacts' own
        friction, as ``dense_packing`` does; ``ks_ratio`` defaults to ``ContactModel``'s (the columns pass none)."""
        from grainscale.contacts import ContactModel

        return cls(kn=float(packing["normal_stiffness_n_per_m"]),
                   ks_ratio=float(ContactModel().ks_ratio if ks_ratio is None else ks_ratio),
                   friction=float(packing["friction"]), compaction_friction=float(packing["friction"]),
                   radius=float(packing["radius_m"]), polydispersity=float(packing["polydispersity"]),
                   density=float(packing["density_kg_m3"]), damping=float(damping),
                   compaction_stress_pa=float(packing["compaction_stress_pa"]),
                   packing_fraction0=float(placement_fraction))

    def rve_settings(self, relax_tol: float, ramp_steps: int = 100) -> RVESettings:
        return RVESettings(kn=self.kn, ks_ratio=self.ks_ratio, friction=self.friction, density=self.density,
                           damping=self.damping, relax_tol=relax_tol, ramp_steps=ramp_steps, relax_max_steps=50000)


@dataclass
class StressPathSettings:
    """Knobs of the protocol: ``stress_rtol`` (servo tolerance of a history target, relative), ``increment_rtol``
    (of an increment's end, relative to the increment; the moduli use the measured stress change),
    ``relax_tol`` (unbalanced-force ratio of an equilibrium state), ``strain_rate`` (largest strain per DEM step
    of a ramp), ``max_iter`` (Newton corrections per target), ``approach`` (fraction of the estimated strain to
    the target taken per correction), ``max_step`` (largest stress change of one correction, relative to the
    current stress: a K0 loading from an isotropic state stiffens 3-fold as the lateral stress builds up, and a
    longer step overshoots), ``max_strain`` (largest strain of one correction: an unjammed start has no
    modulus to go by), ``undrained_strain`` (vertical strain of the sealed step)."""
    stress_rtol: float = 0.005
    increment_rtol: float = 0.05
    relax_tol: float = 1e-5
    strain_rate: float = 2e-6
    max_iter: int = 40
    approach: float = 0.8
    max_step: float = 0.25
    max_strain: float = 2e-3
    undrained_strain: float = 1e-6

    def __post_init__(self):
        for name, lo, hi in (("stress_rtol", 0, 0.2), ("increment_rtol", 0, 0.5), ("relax_tol", 0, 0.1),
                             ("strain_rate", 0, 1e-3)):
            v = getattr(self, name)
            if not (lo < v <= hi):
                raise ValueError(f"StressPathSettings.{name} = {v}; expected {lo} < {name} <= {hi}")
        if not (0 < self.undrained_strain <= 1e-3):
            raise ValueError(f"StressPathSettings.undrained_strain = {self.undrained_strain}; expected (0, 1e-3]")
        if not (0 < self.approach <= 1 and 0 < self.max_step <= 1 and 0 < self.max_strain <= 0.05):
            raise ValueError(f"StressPathSettings approach = {self.approach}, max_step = {self.max_step}, "
                             f"max_strain = {self.max_strain}; expected (0, 1], (0, 1] and (0, 0.05]")
        if self.max_iter < 1:
            raise ValueError(f"StressPathSettings.max_iter = {self.max_iter}; expected >= 1")


def prepare_sediment(prep: SedimentPreparation, n_grains: int, seed: int, isotropic_pa: float,
                     relax_tol: float = 1e-4):
    """A periodic cell of ``n_grains`` compacted isotropically to ``isotropic_pa`` as the column's sediment is
    (``random_periodic_packing`` with the preparation's friction during compaction, no reset of the shear
    history: the column keeps its compaction's tangential forces)."""
    st = prep.rve_settings(relax_tol)
    sim = random_periodic_packing(int(n_grains), seed=int(seed), radius=prep.radius,
                                  polydispersity=prep.polydispersity, confining_pa=float(isotropic_pa),
                                  settings=st, compaction_friction=prep.compaction_friction,
                                  packing_fraction0=prep.packing_fraction0, reset_shear=False)
    # a packing compacted with soft contacts and unloaded to the target stiffness can unjam at fixed volume
    # (mean stress 0; 1 of 6 seeds of 200 grains at 1e4 Pa): compressed again to the isotropic stress
    for _ in range(3):
        sm = 0.5 * float(np.trace(cell_stress(sim)))
        if abs(sm - isotropic_pa) <= 0.05 * isotropic_pa:
            return sim
        log.info("stress path: seed %d, isotropic state at %.4g Pa (target %.4g): compressed again", seed, sm,
                 isotropic_pa)
        _newton_stress(sim, float(isotropic_pa), 0.02, None, 10 * relax_tol, st)
        relax(sim, relax_tol, 100, 50000)
    raise RuntimeError(f"prepare_sediment: seed {seed}, {n_grains} grains: the isotropic state carries "
                       f"{sm:.4g} Pa, expected {isotropic_pa:.4g} Pa +- 5 %; expected a jammed packing (try "
                       f"another seed or more grains)")


def _voigt_modulus(sim) -> float:
    """Affine (Voigt) uniaxial-strain modulus of the contact network, ``(1/A) sum (kn n_y^4 + ks n_x^2 n_y^2)
    |l|^2``: an upper bound of the relaxed modulus, so a first Newton step from it undershoots."""
    cl = sim.contacts()
    n, L2 = cl.normal, (cl.branch ** 2).sum(1)
    kn, ks = sim.model.kn, sim.model.kn * sim.model.ks_ratio
    E = float(((kn * n[:, 1] ** 4 + ks * n[:, 0] ** 2 * n[:, 1] ** 2) * L2).sum() / sim.boundary.area)
    return E if E > 0 else kn


def uniaxial_to(sim, target_pa: float, rtol: float, ps: StressPathSettings, E_guess: float | None = None) -> dict:
    """Newton corrections of the vertical strain (lateral width fixed) until the relaxed ``sigma_yy`` is within
    ``rtol`` of ``target_pa``, approached from one side: each correction aims at the near edge of the band, takes
    ``ps.approach`` of the estimated strain and at most ``ps.max_step`` of the current stress, with the
    modulus of the previous correction (the first from the affine upper bound, so it falls short).  A virgin
    loading that overshot its target would end on a reloading branch.  Returns ``{"steps", "iterations",
    "sigma_yy", "overshoot"}`` (overshoot: the largest excursion beyond the target, relative, >= 0); raises when
    the target is not reached in ``ps.max_iter`` corrections."""
    cell = sim.boundary
    steps, prev, E_est, over = 0, None, E_guess, 0.0
    tol = abs(rtol * target_pa)
    sv = float(cell_stress(sim)[1, 1])
    d = 1.0 if target_pa > sv else -1.0                 # loading (+1) or unloading (-1)
    aim = target_pa - d * 0.5 * tol
    for it in range(ps.max_iter + 1):
        sv, hyy = float(cell_stress(sim)[1, 1]), float(cell.h[1, 1])
        over = max(over, d * (sv - target_pa) / abs(target_pa))
        if abs(sv - target_pa) <= tol:
            return {"steps": steps, "iterations": it, "sigma_yy": sv, "overshoot": max(over, 0.0)}
        if it == ps.max_iter:
            break
        if prev is not None and abs(prev[1] - hyy) > 0:
            E_sec = (sv - prev[0]) / ((prev[1] - hyy) / hyy)
            E_est = E_sec if E_sec > 0 else _voigt_modulus(sim)
        elif E_est is None:
            E_est = _voigt_modulus(sim)
        prev = (sv, hyy)
        gap = aim - sv
        cap = ps.max_step * max(abs(sv), 0.05 * abs(target_pa))
        dsig = float(np.clip(ps.approach * gap, -cap, cap))
        de = float(np.clip(dsig / E_est, -ps.max_strain, ps.max_strain))   # vertical strain, compression +
        n_ramp = max(100, int(math.ceil(abs(de) / ps.strain_rate)))
        _ramp(sim, np.diag([0.0, -de]), n_ramp)
        n, _ = relax(sim, ps.relax_tol, 100, 50000, warn=False)
        steps += n + n_ramp
    raise RuntimeError(f"uniaxial_to: sigma_yy = {sv:.6g} Pa after {ps.max_iter} corrections, target "
                       f"{target_pa:.6g} Pa +- {tol:.3g} Pa (stress_rtol); expected convergence: raise max_iter "
                       f"or relax_tol")


def _state_row(sim, h_ref) -> list:
    s = cell_stress(sim)
    h = sim.boundary.h
    return [float(s[0, 0]), float(s[1, 1]), float(h[0, 0] / h_ref[0, 0] - 1.0), float(h[1, 1] / h_ref[1, 1] - 1.0),
            pore_porosity(sim)]


HISTORY_COLUMNS = "stage (0 isotropic, 1 K0 loading, 2 unloading), sigma_xx_pa, sigma_yy_pa, eps_xx, eps_yy, porosity"


def state_properties(sim, viscosity: float, residual_aperture: float, Kf: float) -> dict:
    """K0, porosity (network pore area / cell area), solid fraction, M = Kf/phi and the permeability tensor."""
    from .permeability import packing_permeability

    s = cell_stress(sim)
    g = sim.grains
    k, det = packing_permeability(g.pos, g.radius, sim.boundary.h, viscosity, residual_aperture)
    phi = float(det["porosity"])
    return {"effective_stress_pa": float(s[1, 1]), "k0": float(s[0, 0] / s[1, 1]), "porosity": phi,
            "solid_fraction": float(math.pi * (g.radius ** 2).sum() / sim.boundary.area),
            "biot_modulus_pa": float(Kf / phi), "permeability_m2": 0.5 * (k + k.T)}


def oedometric_increment(sim, increment_pa: float, ps: StressPathSettings) -> dict:
    """A drained uniaxial-strain stress step ``+-increment_pa`` on a clone of ``sim``: E_oed, dk0 and b."""
    s = clone(sim)
    A0, s0, Vp0 = s.boundary.area, cell_stress(s), pore_porosity(s) * s.boundary.area
    hyy0 = float(s.boundary.h[1, 1])
    info = uniaxial_to(s, float(s0[1, 1]) + increment_pa, ps.increment_rtol * abs(increment_pa)
                       / (float(s0[1, 1]) + increment_pa), ps)
    s1, A1, Vp1 = cell_stress(s), s.boundary.area, pore_porosity(s) * s.boundary.area
    eps = -(float(s.boundary.h[1, 1]) - hyy0) / hyy0
    dsv = float(s1[1, 1] - s0[1, 1])
    if not (eps * dsv > 0):
        raise RuntimeError(f"oedometric increment {increment_pa:+.4g} Pa: strain {eps:.3g} and stress change "
                           f"{dsv:.4g} Pa of opposite signs (an unstable packing)")
    return {"constrained_modulus_pa": dsv / eps, "dk0": float(s1[0, 0] - s0[0, 0]) / dsv,
            "storage_factor": (Vp0 - Vp1) / (A0 - A1), "strain": eps, "stress_change_pa": dsv,
            "steps": info["steps"]}


def undrained_increment(sim, strain: float, fluid: dict, ps: StressPathSettings) -> dict:
    """A sealed (undrained) uniaxial-strain step of vertical strain ``strain`` (compression positive) on a clone
    of ``sim`` with the pore fluid (``grainscale.fluid_effect.FluidEffect``, the quasi-static viscosity of
    ``upscaling.rve``): ``B = dp / d sigma_yy`` (total stress) and the undrained storage factor ``dp / (M eps)``,
    M = Kf/phi, to compare with the drained b of the pore areas."""
    from .rve import _fluid_factory, _quasi_static_kw

    # the pressure solved every step: a pressure held over several steps gains energy in this stiff coupling
    # (Kf / kn ~ 200; fluid_setup.PRESSURE_INTERVAL_LIMIT)
    kw = _quasi_static_kw(sim, {"bulk_modulus": fluid["bulk_modulus"], "pressure_every": 1,
                                "residual_aperture": fluid["residual_aperture"]})
    s = clone(sim, effects=_fluid_factory(kw)())
    fl = s.effects[0]
    s.dt = min(s.dt, fl.stable_dt(s, safety=0.3))      # the fluid stiffens the coupled step (Kf >> kn here)
    relax(s, ps.relax_tol, 100, 50000)
    s0, p0, phi = float(cell_stress(s)[1, 1]), fl.mean_pressure(), pore_porosity(s, fl)
    _ramp(s, np.diag([0.0, -float(strain)]), max(100, int(math.ceil(abs(strain) / ps.strain_rate))))
    relax(s, ps.relax_tol, 100, 50000)
    dp, ds = fl.mean_pressure() - p0, float(cell_stress(s)[1, 1]) - s0
    return {"skempton_b_measured": dp / ds, "storage_factor_undrained": dp / (fl.kf / phi * float(strain))}


def _branch_entry(sim, increment_pa, ps, fluid, sigma_max) -> dict:
    out = state_properties(sim, fluid["viscosity"], fluid["residual_aperture"], fluid["bulk_modulus"])
    out.update(oedometric_increment(sim, increment_pa, ps))
    bM = out["storage_factor"] * out["biot_modulus_pa"]
    out["skempton_b"] = bM / (out["constrained_modulus_pa"] + bM)
    out.update(undrained_increment(sim, ps.undrained_strain, fluid, ps))
    out["preconsolidation_pa"] = float(sigma_max)
    return out


def _targets(levels, preconsolidation_pa, ocr):
    """Sorted levels and their sigma'_v,max."""
    levels = np.sort(np.asarray(levels, dtype=np.float64).reshape(-1))
    if levels.size == 0 or not np.all(np.isfinite(levels) & (levels > 0)):
        raise ValueError(f"stress_levels_pa = {levels.tolist()}; expected a non-empty list of stresses > 0 Pa")
    if levels.size > 1 and np.any(np.diff(levels) <= 0.02 * levels[1:]):
        raise ValueError(f"stress_levels_pa = {levels.tolist()}; expected levels at least 2 % apart (each is "
                         f"reached within the servo tolerance; tables need increasing stresses)")
    if preconsolidation_pa:
        if not np.all(levels <= preconsolidation_pa * (1 + 1e-12)):
            raise ValueError(f"preconsolidation_pa = {preconsolidation_pa} Pa below a stress level "
                             f"{levels.max()} Pa; expected every level <= the preconsolidation stress")
        return levels, np.full(levels.shape, float(preconsolidation_pa))
    if not (ocr >= 1):
        raise ValueError(f"ocr = {ocr}; expected an overconsolidation ratio >= 1")
    return levels, levels * float(ocr)


def stress_path_sample(prep: dict, n_grains: int, seed: int, stress_levels_pa: Sequence[float],
                       increment_pa: float, preconsolidation_pa: float = 0.0, ocr: float = 1.0,
                       isotropic_pa: float = 0.0, fluid: dict | None = None, settings: dict | None = None,
                       branches=BRANCHES, reload_from_pa: float = 0.0) -> dict:
    """One seed of the protocol at every stress level.  ``prep``: the fields of :class:`SedimentPreparation`;
    ``preconsolidation_pa`` (> 0: the same sigma'_v,max for every level) or else ``ocr`` (sigma'_v,max = ocr *
    level); ``isotropic_pa``: the isotropic compaction stress (0: the preparation's compaction stress, capped at
    the smallest level); ``fluid``: ``bulk_modulus`` (Pa), ``viscosity`` (Pa s), ``residual_aperture`` (m; 0 =
    1e-3 of the mean radius).

    One K0 loading path runs from the isotropic state through the levels (the virgin states) and the
    preconsolidation stresses in increasing order; each reloading state is a clone unloaded from its
    sigma'_v,max, or, with ``reload_from_pa`` > 0 (one ``preconsolidation_pa`` for all levels), the states of one
    reloading path: unloaded from sigma'_v,max to ``reload_from_pa`` (<= the smallest level), then reloaded level
    by level -- the history of a bed point under a surface load on an overconsolidated bed, whose reloading
    stiffness falls as the stress approaches sigma'_v,max again (hysteresis: a state unloaded straight to a level
    is stiffer, just past its reversal).  Returns plain data: ``{branch: {quantity: list per level}}``, ``history`` (per level, the rows
    of ``HISTORY_COLUMNS`` of its reloading state), ``virgin_overshoot`` (the largest relative excursion of the
    virgin path beyond a target), ``isotropic_pa``, ``wall_s``, ``n_grains``, ``seed``."""
    t0 = time.perf_counter()
    pp = SedimentPreparation(**prep)
    ps = StressPathSettings(**(settings or {}))
    levels, smax = _targets(stress_levels_pa, preconsolidation_pa, ocr)
    if not (increment_pa > 0):
        raise ValueError(f"increment_pa = {increment_pa} Pa; expected > 0 Pa")
    iso = float(isotropic_pa) if isotropic_pa else float(min(pp.compaction_stress_pa, levels.min()))
    if not (0 < iso <= levels.min() * (1 + ps.stress_rtol)):
        raise ValueError(f"isotropic_pa = {isotropic_pa} Pa; expected 0 < isotropic_pa <= the smallest stress "
                         f"level {levels.min():.6g} Pa (the virgin path starts there)")
    fl = {"bulk_modulus": 2.2e9, "viscosity": 1e-3, "residual_aperture": 0.0, **(fluid or {})}
    fl["residual_aperture"] = fl["residual_aperture"] or 1e-3 * pp.radius
    sim = prepare_sediment(pp, n_grains, seed, iso, ps.relax_tol)
    h_ref = sim.boundary.h.copy()
    rows = [[0.0] + _state_row(sim, h_ref)]
    out = {b: [None] * len(levels) for b in branches}
    hist = [None] * len(levels)
    over = 0.0
    for stop in np.unique(np.concatenate([levels, smax])):
        info = uniaxial_to(sim, float(stop), ps.stress_rtol, ps)         # K0 loading along the virgin path
        over = max(over, info["overshoot"])
        rows.append([1.0] + _state_row(sim, h_ref))
        if "virgin" in branches and np.any(levels == stop):
            entry = _branch_entry(sim, increment_pa, ps, fl, stop)
            for i in np.flatnonzero(levels == stop):
                out["virgin"][i] = entry
        for i in np.flatnonzero(smax == stop) if not reload_from_pa else ():
            s = clone(sim)
            r = list(rows)
            if levels[i] < stop * (1 - ps.stress_rtol):                   # unloading to sigma'_v,max / OCR
                uniaxial_to(s, float(levels[i]), ps.stress_rtol, ps)
                r.append([2.0] + _state_row(s, h_ref))
            hist[i] = np.asarray(r)
            if "reloading" in branches:
                out["reloading"][i] = _branch_entry(s, increment_pa, ps, fl, stop)
            if "unloading" in branches:
                out["unloading"][i] = _branch_entry(s, -increment_pa, ps, fl, stop)
    if reload_from_pa:
        _reload_path(sim, levels, float(reload_from_pa), increment_pa, ps, fl, float(smax[0]), rows, h_ref, out,
                     hist, branches)
    res = {"n_grains": int(sim.grains.n), "seed": int(seed), "isotropic_pa": iso, "increment_pa": float(increment_pa),
           "levels": levels.tolist(), "preconsolidation": smax.tolist(), "history": hist,
           "history_columns": HISTORY_COLUMNS, "virgin_overshoot": over, "prep": asdict(pp),
           "wall_s": time.perf_counter() - t0}
    for b in branches:
        res[b] = {q: [e[q] for e in out[b]] for q in out[b][0]}
    log.info("stress path: %d grains, seed %d, %d levels in %.1f s", res["n_grains"], seed, len(levels),
             res["wall_s"])
    return res


def _reload_path(sim, levels, reload_from, increment_pa, ps, fl, sigma_max, rows, h_ref, out, hist, branches):
    """The reloading states of one path (``stress_path_sample``, ``reload_from_pa``): ``sim`` at sigma'_v,max."""
    if not (0 < reload_from <= levels.min() * (1 + ps.stress_rtol)):
        raise ValueError(f"reload_from_pa = {reload_from} Pa; expected 0 < reload_from_pa <= the smallest stress "
                         f"level {levels.min():.6g} Pa")
    s = clone(sim)
    uniaxial_to(s, reload_from, ps.stress_rtol, ps)                     # unloading to the bed's stress
    r = list(rows) + [[2.0] + _state_row(s, h_ref)]
    for i in np.argsort(levels):
        if levels[i] > float(cell_stress(s)[1, 1]) * (1 + ps.stress_rtol):
            uniaxial_to(s, float(levels[i]), ps.stress_rtol, ps)         # reloading along the bed's path
            r.append([3.0] + _state_row(s, h_ref))
        hist[i] = np.asarray(r)
        if "reloading" in branches:
            out["reloading"][i] = _branch_entry(s, increment_pa, ps, fl, sigma_max)    # increments act on clones
        if "unloading" in branches:
            out["unloading"][i] = _branch_entry(s, -increment_pa, ps, fl, sigma_max)


def make_stress_path_tasks(seeds: Sequence[int], **common) -> list[dict]:
    """One task per seed: keyword dicts for :func:`stress_path_sample` (``prep`` may be a SedimentPreparation)."""
    if not seeds:
        raise ValueError("seeds = []; expected at least one RVE seed")
    if isinstance(common.get("prep"), SedimentPreparation):
        common["prep"] = asdict(common["prep"])
    return [dict(common, seed=int(s)) for s in seeds]


def stress_path_record(**kw) -> dict:
    """:func:`stress_path_sample` (same arguments) with the ragged per-level histories reduced to their row
    counts ``history_rows``: the plain arrays an ensemble returns and a checkpoint or results file stores (the
    histories are the protocol's record, not the tables')."""
    out = stress_path_sample(**kw)
    hist = out.pop("history")
    out.pop("history_columns", None)
    out["history_rows"] = [int(len(h)) for h in hist]
    return out


def _serial(fn, tasks):
    return [fn(**t) for t in tasks]


def run_stress_path_ensemble(seeds: Sequence[int], runner: Callable | None = None, **common) -> list[dict]:
    """:func:`stress_path_sample` over seeds with ``runner(fn, tasks) -> list`` (default serial; workflows pass
    ``workflows.ensemble.run_ensemble`` for a process pool or Dask)."""
    return (runner or _serial)(stress_path_sample, make_stress_path_tasks(seeds, **common))
