"""Effective Biot properties of a representative volume, with spreads, identity checks and hand-over.

:class:`EffectiveProperties` holds what the RVE tests measure (``upscaling.rve``):

=========  =============================================================================  ============
field      meaning (2D, per unit thickness, plane strain)                                 unit
=========  =============================================================================  ============
K          drained in-plane bulk modulus ``K2D = lambda + G``: ``dsigma_m = K deps_v``     Pa
G          drained shear modulus                                                          Pa
alpha      Biot coefficient ``alpha = 1 - K/Ks`` (unjacketed test)                        -
M          Biot modulus: ``dp = M dzeta`` at zero volumetric strain (isochoric injection)   Pa
B          Skempton coefficient ``B = dp/dsigma_m`` undrained                             -
Ku         undrained bulk modulus                                                         Pa
k          permeability tensor (2, 2), symmetric positive definite                        m^2
phi        porosity (pore area / cell area)                                               -
=========  =============================================================================  ============

each with ``*_std`` (the standard deviation over ``n_samples`` independent samples: seeds of the packing).

Biot's identities between independent tests (Wang 2000, *Theory of Linear Poroelasticity*, ch. 2; Cheng 2016,
*Poroelasticity*, ch. 3), written for the 2D in-plane bulk modulus, which they hold for unchanged because they
only involve the isotropic parts (``sigma_m``, ``eps_v``, ``p``, ``zeta``) of the constitutive law
``sigma_m = K eps_v - alpha p`` (tension positive), ``p = M (zeta - alpha eps_v)``:

    Ku = K + alpha^2 M                  (undrained: zeta = 0)
    B  = alpha M / Ku                   (undrained: p = -alpha M eps_v, sigma_m = Ku eps_v)

For rigid grains (EQUATIONS.md; Catalano, Chareyre & Barthelemy 2014): ``alpha = 1``, ``M = Kf/phi``,
``Ku = K + Kf/phi``, ``B = (Kf/phi)/(K + Kf/phi)``.

Hand-over to the continuum: :meth:`EffectiveProperties.to_continuum_material` gives the keyword arguments of
``continuum.BiotMaterial`` with the 2D convention ``K2D = lambda + G`` (``lambda = K - G``).
"""
from __future__ import annotations

import dataclasses
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["EffectiveProperties", "biot_identity_errors", "rigid_grain_errors", "rigid_grain_biot",
           "UPSCALING_ATTRS"]

# the attributes written on /upscaling (results.h5 contract): name in the file -> field of EffectiveProperties
UPSCALING_ATTRS = {"K_pa": "K", "G_pa": "G", "alpha": "alpha", "M_pa": "M", "B": "B", "Ku_pa": "Ku",
                   "permeability_m2": "permeability", "porosity": "porosity"}

_SCALARS = ("K", "G", "alpha", "M", "B", "Ku", "porosity")


def _nan22():
    return np.full((2, 2), np.nan)


@dataclass
class EffectiveProperties:
    """Effective Biot parameters of one RVE or the mean of an ensemble (then ``*_std`` are the spreads).

    Unknown (not measured) values are NaN.  ``permeability`` is (2, 2) in m^2.  ``Kf``/``viscosity`` record the
    pore fluid the fluid tests used (Pa, Pa s), so that the hand-over carries the viscosity with ``k``.
    """

    K: float = np.nan
    G: float = np.nan
    alpha: float = np.nan
    M: float = np.nan
    B: float = np.nan
    Ku: float = np.nan
    permeability: np.ndarray = field(default_factory=_nan22)
    porosity: float = np.nan
    K_std: float = 0.0
    G_std: float = 0.0
    alpha_std: float = 0.0
    M_std: float = 0.0
    B_std: float = 0.0
    Ku_std: float = 0.0
    permeability_std: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))
    porosity_std: float = 0.0
    n_samples: int = 1
    Kf: float = np.nan
    viscosity: float = np.nan
    Ks: float = np.nan

    def __post_init__(self):
        self.permeability = np.asarray(self.permeability, dtype=np.float64).reshape(2, 2).copy()
        self.permeability_std = np.asarray(self.permeability_std, dtype=np.float64).reshape(2, 2).copy()
        for name in _SCALARS + ("Kf", "viscosity", "Ks"):
            setattr(self, name, float(getattr(self, name)))
        if int(self.n_samples) < 1:
            raise ValueError(f"n_samples = {self.n_samples}; expected an integer >= 1")
        self.n_samples = int(self.n_samples)

    # -- derived ----------------------------------------------------------------------------------------------
    @property
    def lam(self) -> float:
        """Lame's lambda of the 2D (plane-strain) convention ``K2D = lambda + G`` (Pa)."""
        return self.K - self.G

    @property
    def poisson_ratio(self) -> float:
        """Plane-strain Poisson ratio ``nu = lambda / (2 (lambda + G)) = (K - G) / (2 K)``."""
        return (self.K - self.G) / (2.0 * self.K)

    def identity_errors(self) -> dict[str, float]:
        """Relative misfits of Biot's identities (see :func:`biot_identity_errors`)."""
        return biot_identity_errors(self.K, self.alpha, self.M, self.Ku, self.B)

    def rigid_grain_errors(self, Kf: float | None = None) -> dict[str, float]:
        """Relative misfits against the rigid-grain theory (``alpha = 1``, ``M = Kf/phi``)."""
        Kf = self.Kf if Kf is None else Kf
        return rigid_grain_errors(self.alpha, self.M, Kf, self.porosity)

    def permeability_is_spd(self, rtol: float = 1e-6) -> bool:
        """Whether ``permeability`` is symmetric (to rtol of its norm) and positive definite."""
        k = self.permeability
        if not np.all(np.isfinite(k)):
            return False
        nrm = np.linalg.norm(k)
        if nrm == 0 or np.linalg.norm(k - k.T) > rtol * nrm:
            return False
        return bool(np.all(np.linalg.eigvalsh(0.5 * (k + k.T)) > 0))

    # -- ensembles --------------------------------------------------------------------------------------------
    @classmethod
    def from_samples(cls, samples: Sequence["EffectiveProperties"]) -> "EffectiveProperties":
        """Mean and spread (sample standard deviation, ddof = 1; 0 for one sample) over samples.

        NaN entries (a test not run on a sample) are left out of that parameter's mean.
        """
        samples = list(samples)
        if not samples:
            raise ValueError("samples is empty; expected at least one EffectiveProperties")
        kw: dict = {}
        for name in _SCALARS:
            v = np.array([getattr(s, name) for s in samples], dtype=np.float64)
            kw[name], kw[name + "_std"] = _mean_std(v)
        ks = np.array([s.permeability for s in samples])
        mean = np.full((2, 2), np.nan)
        std = np.zeros((2, 2))
        for i in range(2):
            for j in range(2):
                mean[i, j], std[i, j] = _mean_std(ks[:, i, j])
        kw["permeability"], kw["permeability_std"] = mean, std
        for name in ("Kf", "viscosity", "Ks"):
            kw[name] = _mean_std(np.array([getattr(s, name) for s in samples], dtype=np.float64))[0]
        kw["n_samples"] = len(samples)
        return cls(**kw)

    # -- results.h5 -------------------------------------------------------------------------------------------
    def to_attrs(self) -> dict:
        """The ``/upscaling`` attributes of results.h5: ``K_pa``, ``G_pa``, ... each with ``*_std``."""
        out: dict = {}
        for attr, name in UPSCALING_ATTRS.items():
            v = getattr(self, name)
            s = getattr(self, name + "_std")
            out[attr] = np.asarray(v, dtype=np.float64) if name == "permeability" else float(v)
            out[attr + "_std"] = np.asarray(s, dtype=np.float64) if name == "permeability" else float(s)
        out.update(n_samples=int(self.n_samples), fluid_bulk_modulus_pa=float(self.Kf),
                   viscosity_pa_s=float(self.viscosity), Ks_pa=float(self.Ks),
                   convention="2D per unit thickness, plane strain; K_pa = K2D = lambda + G")
        return out

    def finite_attrs(self) -> dict:
        """:meth:`to_attrs` without what was not measured (the results store refuses NaN, and no stand-in value
        is written): a non-finite value (its test not run) is left out and named in ``missing``; a spread is
        left out when its value is, when it is not finite, and for every parameter when ``n_samples < 2`` (one
        sample has no spread); the spreads left out are named in ``spread_not_measured`` with the reason in
        ``spread_note``.  :meth:`from_attrs` reads what is absent back as NaN.
        """
        out = self.to_attrs()
        missing = [k for k, v in out.items() if isinstance(v, (float, np.ndarray)) and not k.endswith("_std")
                   and not np.all(np.isfinite(v))]
        few = self.n_samples < 2
        no_spread = [k + "_std" for k in UPSCALING_ATTRS
                     if few or k in missing or not np.all(np.isfinite(out[k + "_std"]))]
        for k in missing + no_spread:
            del out[k]
        out["missing"] = json.dumps(missing)
        if no_spread:
            out["spread_not_measured"] = json.dumps(no_spread)
            out["spread_note"] = (f"n_samples = {self.n_samples}: one sample has no spread" if few else
                                  "no spread where the parameter was not measured")
        return out

    @classmethod
    def from_attrs(cls, attrs) -> "EffectiveProperties":
        """Inverse of :meth:`to_attrs` / :meth:`finite_attrs` (a dict or an h5py AttributeManager); an absent
        value or spread is NaN (files of earlier versions wrote -1 for the names listed in ``missing``)."""
        attrs = dict(attrs)
        missing = attrs.get("missing", "[]")
        missing = set(json.loads(missing.decode() if isinstance(missing, bytes) else missing))
        kw: dict = {}

        def val(key, default):
            if key not in attrs:
                return default
            v = np.asarray(attrs[key], dtype=np.float64)
            if key in missing:
                v = np.where(v == -1.0, np.nan, v)
            return v if v.ndim else float(v)

        for attr, name in UPSCALING_ATTRS.items():
            kw[name] = val(attr, _nan22() if name == "permeability" else np.nan)
            kw[name + "_std"] = val(attr + "_std", _nan22() if name == "permeability" else np.nan)
        kw["Kf"] = val("fluid_bulk_modulus_pa", np.nan)
        kw["viscosity"] = val("viscosity_pa_s", np.nan)
        kw["Ks"] = val("Ks_pa", np.nan)
        kw["n_samples"] = int(attrs.get("n_samples", 1))
        return cls(**kw)

    @classmethod
    def from_results(cls, path: str | Path, group: str = "upscaling") -> "EffectiveProperties":
        """Read ``/upscaling`` of a results.h5 written by the ``rve`` job."""
        import h5py

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"{path} does not exist: expected the results.h5 of an 'rve' run")
        with h5py.File(path, "r") as f:
            if group not in f:
                raise ValueError(f"{path} has no /{group} group; expected the results.h5 of an 'rve' run")
            return cls.from_attrs(f[group].attrs)

    # -- hand-over --------------------------------------------------------------------------------------------
    def to_continuum_material(self, viscosity: float | None = None, isotropic_permeability: bool = True) -> dict:
        """Keyword arguments of ``continuum.BiotMaterial.from_moduli`` (SI; ``dim=2``: ``K = K2D = lam + G``).

        ``BiotMaterial`` takes a scalar permeability: the mean of the principal values (``trace/2``) is passed
        (``isotropic_permeability=False`` passes the 2x2 tensor instead, for a solver that takes one).  A measured
        alpha above 1 by less than 1 % (rigid grains: alpha = 1 up to measurement noise) is passed as 1, since
        the continuum requires ``alpha <= 1``.
        """
        mu = self.viscosity if viscosity is None else float(viscosity)
        for name in ("K", "G", "alpha", "M"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"EffectiveProperties.{name} = {v}; expected a measured value > 0 "
                                 f"before handing it to the continuum")
        if not self.permeability_is_spd(rtol=1e-3):
            raise ValueError(f"EffectiveProperties.permeability = {self.permeability.tolist()} m^2; expected a "
                             f"measured symmetric positive definite 2x2 tensor")
        if not (np.isfinite(mu) and mu > 0):
            raise ValueError(f"viscosity = {mu} Pa s; expected > 0 Pa s (pass it, or measure with a fluid)")
        alpha = self.alpha
        if 1.0 < alpha <= 1.01:
            log.info("alpha = %.5f measured; passed to the continuum as 1 (rigid grains, noise < 1 %%)", alpha)
            alpha = 1.0
        k = 0.5 * float(np.trace(self.permeability)) if isotropic_permeability else self.permeability.copy()
        out = {"K": self.K, "G": self.G, "alpha": alpha, "M": self.M, "permeability": k, "viscosity": mu, "dim": 2}
        if np.isfinite(self.porosity) and 0 < self.porosity < 1:
            out["phi"] = self.porosity
        return out

    def to_biot_material(self, viscosity: float | None = None):
        """A ``continuum.material.BiotMaterial`` built from :meth:`to_continuum_material` (checked)."""
        from continuum.material import BiotMaterial

        return BiotMaterial.from_moduli(**self.to_continuum_material(viscosity))

    def summary(self) -> str:
        k = self.permeability
        return (f"K={self.K:.4g}+-{self.K_std:.2g} Pa, G={self.G:.4g}+-{self.G_std:.2g} Pa, "
                f"alpha={self.alpha:.4g}+-{self.alpha_std:.2g}, M={self.M:.4g}+-{self.M_std:.2g} Pa, "
                f"B={self.B:.4g}+-{self.B_std:.2g}, Ku={self.Ku:.4g} Pa, phi={self.porosity:.4g}, "
                f"k=[[{k[0, 0]:.3g}, {k[0, 1]:.3g}], [{k[1, 0]:.3g}, {k[1, 1]:.3g}]] m^2 (n={self.n_samples})")

    def replace(self, **kw) -> "EffectiveProperties":
        return dataclasses.replace(self, **kw)


def _mean_std(v: np.ndarray) -> tuple[float, float]:
    v = v[np.isfinite(v)]
    if v.size == 0:
        return np.nan, 0.0
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0


def biot_identity_errors(K: float, alpha: float, M: float, Ku: float, B: float) -> dict[str, float]:
    """Relative misfits of ``Ku = K + alpha^2 M`` and ``B = alpha M / Ku`` (Wang 2000, eqs. 2.50-2.54).

    Returns ``{"Ku": |Ku - (K + alpha^2 M)| / Ku, "B": |B - alpha M / Ku| / B}`` (NaN where an input is missing).
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        e_ku = abs(Ku - (K + alpha ** 2 * M)) / abs(Ku)
        e_b = abs(B - alpha * M / Ku) / abs(B)
    return {"Ku": float(e_ku), "B": float(e_b)}


def rigid_grain_errors(alpha: float, M: float, Kf: float, porosity: float) -> dict[str, float]:
    """Relative misfits against rigid grains: ``|alpha - 1|`` and ``|M - Kf/phi| / (Kf/phi)`` (EQUATIONS.md)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        m_th = Kf / porosity
        return {"alpha": float(abs(alpha - 1.0)), "M": float(abs(M - m_th) / m_th)}


def rigid_grain_biot(K: float, Kf: float, porosity: float) -> dict[str, float]:
    """The rigid-grain Biot parameters: ``alpha = 1``, ``M = Kf/phi``, ``Ku = K + M``, ``B = M/Ku``."""
    if not (0 < porosity < 1):
        raise ValueError(f"porosity = {porosity}; expected 0 < porosity < 1")
    if not (Kf > 0 and K > 0):
        raise ValueError(f"K = {K} Pa, Kf = {Kf} Pa; expected both > 0")
    M = Kf / porosity
    return {"alpha": 1.0, "M": M, "Ku": K + M, "B": M / (K + M)}


def mean_std_curves(values: Iterable[float]) -> tuple[float, float]:
    """Mean and sample standard deviation of finite values (helper for reports)."""
    return _mean_std(np.asarray(list(values), dtype=np.float64))
