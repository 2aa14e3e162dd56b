"""Grain-size distributions (GSD): sieve tables, lognormal and uniform laws; sampling of radii.

Sieve table (CSV with columns ``size_m, passing``): cumulative fraction passing (0-1, or 0-100 %) against
the sieve opening, taken as the grain *diameter*; fractions are by solid mass = area in 2D (constant
density).  Sampling by number: bin k between sizes d_k < d_{k+1} holds the area fraction
``Delta P_k``; a disk of diameter d has area ``pi d^2 / 4``, so the number fraction of bin k is
``Delta P_k / dbar_k^2`` (normalised), dbar_k the geometric mean of the bin; within a bin the diameter is
drawn log-uniformly.  (Standard conversion between mass- and number-based distributions; the 2D area weight
replaces the 3D volume weight d^3.)

Lognormal: ``ln r ~ N(ln median, sigma^2)`` (number-based), clipped to [median/clip, median*clip].
Uniform: r uniform in [r_min, r_max] (number-based).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class GSD:
    kind: str                          # "sieve" | "lognormal" | "uniform" | "mono"
    params: dict = field(default_factory=dict)

    # ---------------------------------------------------------------- constructors
    @classmethod
    def lognormal(cls, median_m: float, sigma: float, clip: float = 4.0) -> "GSD":
        if not (median_m > 0):
            raise ValueError(f"lognormal median = {median_m} m; expected > 0 m")
        if not (0 <= sigma <= 2):
            raise ValueError(f"lognormal sigma = {sigma}; expected 0 <= sigma <= 2 (of ln r)")
        if not (clip > 1):
            raise ValueError(f"lognormal clip = {clip}; expected > 1 (ratio to the median)")
        return cls("lognormal", {"median_m": float(median_m), "sigma": float(sigma), "clip": float(clip)})

    @classmethod
    def uniform(cls, r_min_m: float, r_max_m: float) -> "GSD":
        if not (0 < r_min_m <= r_max_m):
            raise ValueError(f"uniform radii r_min = {r_min_m} m, r_max = {r_max_m} m; expected 0 < r_min <= r_max")
        return cls("uniform", {"r_min_m": float(r_min_m), "r_max_m": float(r_max_m)})

    @classmethod
    def mono(cls, radius_m: float) -> "GSD":
        if not (radius_m > 0):
            raise ValueError(f"radius = {radius_m} m; expected > 0 m")
        return cls("mono", {"radius_m": float(radius_m)})

    @classmethod
    def sieve(cls, sizes_m, passing) -> "GSD":
        d = np.asarray(sizes_m, dtype=float)
        p = np.asarray(passing, dtype=float)
        if d.ndim != 1 or d.shape != p.shape or len(d) < 2:
            raise ValueError(f"sieve table needs >= 2 rows of (size_m, passing); got {len(d)}")
        order = np.argsort(d)
        d, p = d[order], p[order]
        if p.max() > 1.0 + 1e-9:
            p = p / 100.0
        if not (d[0] > 0):
            raise ValueError(f"sieve size {d[0]} m; expected > 0 m")
        if np.any(np.diff(p) < -1e-12) or p.min() < 0 or p.max() > 1 + 1e-9:
            raise ValueError("sieve 'passing' must be non-decreasing in size and within 0-1 (or 0-100 %)")
        if p[-1] <= p[0]:
            raise ValueError("sieve table has no mass between its smallest and largest sizes")
        return cls("sieve", {"sizes_m": d.tolist(), "passing": p.tolist()})

    @classmethod
    def from_csv(cls, path) -> "GSD":
        """Sieve table from CSV: header ``size_m,passing`` (passing in 0-1 or %)."""
        rows = list(csv.DictReader(Path(path).read_text().splitlines()))
        if not rows or "size_m" not in rows[0] or "passing" not in rows[0]:
            raise ValueError(f"{path}: expected CSV columns 'size_m,passing'")
        return cls.sieve([float(r["size_m"]) for r in rows], [float(r["passing"]) for r in rows])

    @classmethod
    def from_spec(cls, spec) -> "GSD":
        """From a scene value: a number (mono radius), or a dict {distribution = ..., ...}."""
        if isinstance(spec, (int, float)):
            return cls.mono(float(spec))
        spec = dict(spec)
        kind = spec.pop("distribution", "lognormal")
        if kind == "lognormal":
            return cls.lognormal(spec.get("median", spec.get("median_m")), spec.get("sigma", 0.2),
                                 spec.get("clip", 4.0))
        if kind == "uniform":
            return cls.uniform(spec.get("min", spec.get("r_min_m")), spec.get("max", spec.get("r_max_m")))
        if kind == "mono":
            return cls.mono(spec.get("radius", spec.get("radius_m")))
        if kind == "sieve":
            if "csv" in spec:
                return cls.from_csv(spec["csv"])
            return cls.sieve(spec["sizes_m"], spec["passing"])
        raise ValueError(f"radius distribution = {kind!r}; expected 'lognormal', 'uniform', 'mono' or 'sieve'")

    # ---------------------------------------------------------------- sampling
    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n radii (m)."""
        if n < 0:
            raise ValueError(f"n = {n} grains; expected >= 0")
        p = self.params
        if self.kind == "mono":
            return np.full(n, p["radius_m"])
        if self.kind == "uniform":
            return rng.uniform(p["r_min_m"], p["r_max_m"], n)
        if self.kind == "lognormal":
            r = p["median_m"] * np.exp(p["sigma"] * rng.standard_normal(n))
            return np.clip(r, p["median_m"] / p["clip"], p["median_m"] * p["clip"])
        d = np.asarray(p["sizes_m"])
        P = np.asarray(p["passing"])
        dP = np.diff(P)
        dbar = np.sqrt(d[:-1] * d[1:])
        w = dP / dbar ** 2
        w = w / w.sum()
        k = rng.choice(len(w), size=n, p=w)
        u = rng.random(n)
        diam = d[k] * (d[k + 1] / d[k]) ** u
        return 0.5 * diam

    def median_radius(self) -> float:
        return float(np.median(self.sample(2000, np.random.default_rng(0))))


def passing_curve(radius: np.ndarray, sizes_m: np.ndarray) -> np.ndarray:
    """Area (= mass) fraction of grains with diameter below each size: the sieve curve of a sample."""
    d = 2.0 * np.asarray(radius)
    area = d ** 2
    tot = area.sum()
    return np.array([area[d <= s].sum() / tot for s in np.asarray(sizes_m)])
