"""Calibration of contact parameters (k_n, k_s/k_n, mu) to a target biaxial stress-strain curve.

Objective: the relative root-mean-square misfit of the deviator stress at the target's axial strains,
``J = sqrt(mean((q_model(eps_k) - q_target(eps_k))^2)) / max|q_target|``, over log-parameters
(k_n, k_s/k_n and mu are positive, and k_n spans decades).  Minimised with scipy's Nelder-Mead (derivative
free: a DEM curve is not smooth in its parameters at the scale of finite-difference steps).

The target is a CSV with columns ``axial_strain, deviator_stress_pa`` (``load_curve``).
"""
from __future__ import annotations

import csv
import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from .contacts import ContactModel
from .labtests import biaxial
from .packing import Packing

log = logging.getLogger(__name__)

PARAMS = ("kn", "ks_ratio", "friction")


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


def model_curve(pk: Packing, base: ContactModel, params: dict, strains, confining_pa, **biax):
    m = replace(base, **params)
    res = biaxial(pk, m, confining_pa=confining_pa, cycles=(float(np.max(strains)),), **biax)
    return np.interp(strains, res.axial_strain, res.deviator_stress_pa)


def calibrate(pk: Packing, target_strain, target_q, base: ContactModel, guess: dict,
              fit=PARAMS, confining_pa: float = 1e5, maxiter: int = 60, xatol: float = 0.01,
              **biax) -> CalibrationResult:
    """Fit the parameters named in ``fit`` (subset of kn, ks_ratio, friction), starting from ``guess``."""
    for k in fit:
        if k not in PARAMS:
            raise ValueError(f"calibrate: fit parameter {k!r}; expected one of {PARAMS}")
        if not (guess.get(k, getattr(base, k)) > 0):
            raise ValueError(f"calibrate: initial {k} = {guess.get(k)}; expected > 0")
    target_strain = np.asarray(target_strain, float)
    target_q = np.asarray(target_q, float)
    scale = float(np.abs(target_q).max()) or 1.0
    x0 = np.log([guess.get(k, getattr(base, k)) for k in fit])
    nev = [0]

    def J(x):
        nev[0] += 1
        p = dict(zip(fit, np.exp(x)))
        try:
            q = model_curve(pk, base, p, target_strain, confining_pa, **biax)
        except Exception as exc:   # an unstable trial point is simply a bad point
            log.info("calibration trial %s failed: %s", p, exc)
            return 10.0
        return float(np.sqrt(np.mean((q - target_q) ** 2)) / scale)

    res = minimize(J, x0, method="Nelder-Mead",
                   options={"maxiter": maxiter, "xatol": xatol, "fatol": 1e-4, "initial_simplex":
                            np.vstack([x0] + [x0 + 0.25 * np.eye(len(x0))[i] for i in range(len(x0))])})
    best = dict(zip(fit, np.exp(res.x).tolist()))
    q = model_curve(pk, base, best, target_strain, confining_pa, **biax)
    return CalibrationResult(best, float(res.fun), nev[0], (target_strain, q))
