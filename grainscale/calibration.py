"""Calibration of contact parameters (k_n or k_s/k_n, and mu) to a target biaxial stress-strain curve.

A 100-grain DEM curve is a chaotic function of its inputs beyond the peak: a relative change of 1e-8 in k_n
(or 1e-12 in the grain positions, i.e. another host's rounding) moves single post-peak points by 5-10 %,
while the start of the curve moves by less than 1e-3.  A point-by-point misfit minimised over all parameters
at once therefore has a noise floor that hides the weak k_n dependence, and its minimiser drifts by tens of
percent with the rounding.  The fit here matches one robust feature per parameter instead:

* small-strain feature  ``F_e = ln mean q(eps_k),  eps_k <= elastic_strain``  (default 2e-3): the start of
  the loading curve, set by the contact stiffness (at the quasi-static inertial number I = 1e-3 the first
  per-mille of strain combines the elastic response with the stress wave of the starting walls, impedance
  ~ sqrt(k_n)), nearly independent of mu: measured ``dF_e/dln k_n ~ 0.3-0.7``, ``dF_e/dln mu ~ 0.1-0.3``;
* plastic feature  ``F_p = ln mean q(eps_k),  eps_k >= plastic_strain``  (default 1e-2): the mobilised
  strength, set by mu (``dF_p/dln mu ~ 1-3``); averaging the post-peak points damps their chaotic scatter.

The elastic feature pins one stiffness parameter: k_n or k_s/k_n (a deviator curve alone cannot separate the
two).  The features are matched by a chord (simplified Newton) iteration in log-parameters,
``x <- x + G^-1 (F_target - F(x))``, with ``G`` the central-difference Jacobian taken with steps of +-
``jacobian_step`` (0.15 in ln: wide enough to average over the small jumps that grain rearrangements put into
the curve as a parameter changes).  A step is accepted only if it lowers ``max|F - F_target|`` (halved up to
twice otherwise); where none does, the Jacobian is retaken with 1.5 x wider steps (twice at most).  Stops when
the residual is below ``ftol`` (2e-3, well under the features' scatter), the step below ``xatol`` or after
``maxiter`` steps: 10-30 DEM runs per calibration.

Each trial runs the biaxial test on the same packing, first re-equilibrated with the trial contacts to a
tight tolerance (wall stresses within 1e-3, unbalanced-force ratio below 1e-4): a loose preparation (1e-2)
leaves wall-stress errors and residual motions of 1-2 kPa that dominate the small-strain feature.

Reported ``misfit``: the relative RMS misfit of the deviator at the target's strains,
``sqrt(mean((q_model - q_target)^2)) / max|q_target|``; ``feature_residual``: ``max|F - F_target|``.
The target is a CSV with columns ``axial_strain, deviator_stress_pa`` (``load_curve``).
"""
from __future__ import annotations

import csv
import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .contacts import ContactModel
from .labtests import _sim_from_packing, biaxial
from .packing import Packing, compact

log = logging.getLogger(__name__)

PARAMS = ("kn", "ks_ratio", "friction")
STIFFNESS = ("kn", "ks_ratio")
PREP_TOL = 1e-3          # wall-stress tolerance of the re-equilibration before each trial
PREP_RATIO_TOL = 1e-4    # unbalanced-force ratio of the re-equilibration


def load_curve(path):
    rows = list(csv.DictReader(Path(path).read_text().splitlines()))
    if not rows or "axial_strain" not in rows[0] or "deviator_stress_pa" not in rows[0]:
        raise ValueError(f"{path}: expected CSV columns 'axial_strain,deviator_stress_pa'")
    return (np.array([float(r["axial_strain"]) for r in rows]),
            np.array([float(r["deviator_stress_pa"]) for r in rows]))


def save_curve(path, strain, q):
    with open(path, "w") as f:
        f.write("axial_strain,deviator_stress_pa\n")
        for a, b in zip(strain, q):
            f.write(f"{a:.9g},{b:.9g}\n")


@dataclass
class CalibrationResult:
    params: dict
    misfit: float
    evaluations: int
    curve: tuple
    feature_residual: float = float("nan")


def model_curve(pk: Packing, base: ContactModel, params: dict, strains, confining_pa, damping: float = 0.7,
                **biax):
    """Deviator at ``strains`` of a biaxial test on ``pk`` with the contacts ``base`` updated by ``params``."""
    m = replace(base, **params)
    sim = _sim_from_packing(pk, m, damping)
    compact(sim, confining_pa, mode="isotropic", tol=PREP_TOL, ratio_tol=PREP_RATIO_TOL, check_every=100)
    res = biaxial(pk, m, confining_pa=confining_pa, cycles=(float(np.max(strains)),), sim=sim, **biax)
    return np.interp(strains, res.axial_strain, res.deviator_stress_pa)


def _feature_masks(fit, strains, elastic_strain, plastic_strain):
    masks = []
    for k in fit:
        m = strains <= elastic_strain if k in STIFFNESS else strains >= plastic_strain
        if not m.any():
            what = f"<= elastic_strain = {elastic_strain}" if k in STIFFNESS else \
                f">= plastic_strain = {plastic_strain}"
            raise ValueError(f"calibrate: no target point with axial strain {what} (needed to fit {k})")
        masks.append(m)
    return masks


def _check(fit, guess, base, target_q):
    for k in fit:
        if k not in PARAMS:
            raise ValueError(f"calibrate: fit parameter {k!r}; expected one of {PARAMS}")
        if not (guess.get(k, getattr(base, k)) > 0):
            raise ValueError(f"calibrate: initial {k} = {guess.get(k)}; expected > 0")
    if len(set(fit)) != len(fit) or sum(k in STIFFNESS for k in fit) > 1:
        raise ValueError(f"calibrate: fit = {tuple(fit)}; expected at most one of {STIFFNESS} (both set the "
                         "small-strain stiffness and are not separately identifiable from a deviator curve) "
                         "plus 'friction'")
    if not np.all(np.isfinite(target_q)):
        raise ValueError("calibrate: target deviator stress has non-finite values")


def _jacobian(features, x, h):
    """Central differences with steps +-h in ln(parameter); features must grow with their own parameter."""
    n = len(x)
    G = np.column_stack([(features(x + h * e)[0] - features(x - h * e)[0]) / (2 * h) for e in np.eye(n)])
    if np.any(np.diag(G) <= 0) or abs(np.linalg.det(G)) < 1e-3 * np.prod(np.abs(np.diag(G))):
        raise RuntimeError(f"calibrate: feature Jacobian {G.round(3).tolist()} at {np.exp(x).tolist()} has a "
                           "non-positive diagonal or is singular; the target does not constrain the fit")
    return G


def calibrate(pk: Packing, target_strain, target_q, base: ContactModel, guess: dict,
              fit=("kn", "friction"), confining_pa: float = 1e5, maxiter: int = 12, xatol: float = 0.005,
              ftol: float = 2e-3, elastic_strain: float = 2e-3, plastic_strain: float = 1e-2,
              jacobian_step: float = 0.15, **biax) -> CalibrationResult:
    """Fit the parameters named in ``fit`` (one of kn / ks_ratio, and/or friction), starting from ``guess``,
    by matching the small-strain and plastic features of the target curve (module docstring)."""
    fit = tuple(fit)
    target_strain = np.asarray(target_strain, float)
    target_q = np.asarray(target_q, float)
    _check(fit, guess, base, target_q)
    masks = _feature_masks(fit, target_strain, elastic_strain, plastic_strain)
    means = np.array([target_q[m].mean() for m in masks])
    if np.any(means <= 0):
        raise ValueError(f"calibrate: mean target deviator over a feature window = {means.tolist()} Pa; "
                         "expected > 0 Pa (compression positive)")
    f_target = np.log(means)
    nev = [0]

    def features(x):
        nev[0] += 1
        q = model_curve(pk, base, dict(zip(fit, np.exp(x))), target_strain, confining_pa, **biax)
        means = np.array([q[m].mean() for m in masks])
        return np.log(np.maximum(means, 1e-12 * float(np.abs(target_q).max()))), q

    x = np.log([guess.get(k, getattr(base, k)) for k in fit])
    f, q = features(x)
    r = np.abs(f - f_target).max()
    h, G = jacobian_step, _jacobian(features, x, jacobian_step)
    for it in range(maxiter):
        if r < ftol:
            break
        step = np.clip(np.linalg.solve(G, f_target - f), -0.3, 0.3)   # at most a factor 1.35 per step
        for lam in (1.0, 0.5, 0.25):          # backtracking: accept only a step that lowers the residual
            try:
                fn, qn = features(x + lam * step)
            except Exception as exc:            # an unstable trial point is simply a bad point
                log.info("calibration trial %s failed: %s", dict(zip(fit, np.exp(x + lam * step))), exc)
                continue
            rn = np.abs(fn - f_target).max()
            if rn < r:
                break
        else:                                   # no descent: a jump spoilt the Jacobian; retake it wider
            if h > 2 * jacobian_step:
                break
            h *= 1.5
            G = _jacobian(features, x, h)
            continue
        x, f, q, r = x + lam * step, fn, qn, rn
        log.info("calibration step %d: %s, feature residual %.3g", it, dict(zip(fit, np.exp(x))), r)
        if np.abs(lam * step).max() < xatol:
            break
    misfit = float(np.sqrt(np.mean((q - target_q) ** 2)) / (float(np.abs(target_q).max()) or 1.0))
    return CalibrationResult(dict(zip(fit, np.exp(x).tolist())), misfit, nev[0], (target_strain, q), float(r))
