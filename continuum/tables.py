"""Stress-dependent material tables of the nonlinear continuum (tables of the vertical effective stress).

A :class:`StressTable` holds, at n levels of the vertical effective stress sigma'_v (compression positive, Pa):
the constrained (oedometric) tangent modulus ``E_oed = d sigma'_v / d eps_v``, the lateral-stress ratio
``k0 = sigma'_h / sigma'_v`` (and optionally its increment ratio ``dk0 = d sigma'_h / d sigma'_v``), the storage
factor b (pore volume lost per unit volumetric strain, 0 < b <= 1; the stress side keeps the rigid-grain Biot
alpha = 1), the porosity phi, the Biot modulus M (1/M = storage at fixed strain) and the intrinsic permeability
tensor k (n, dim, dim), each with an optional ``*_std`` twin (spread over RVE seeds) used by :meth:`shifted`.

Branches.  The top-level arrays are the reloading (unload/reload) branch; an optional ``virgin`` table is the
first-loading branch.  With the largest effective stress a material point has seen, sigma'_max (a history
variable), the reloading branch applies below sigma'_max and the virgin branch at and above it (Wood 1990, ch. 3).

Interpolation (between the table levels; outside the range the end values are held, with a warning logged
once per branch and side; nothing is extrapolated):

* E_oed, M and the permeability scale s = tr(k) / dim: linear in (log sigma', log value), i.e. a power law
  per interval, so positive by construction and exact for the power laws of soil mechanics (m_v ~ 1/sigma');
* k0, dk0, b, phi and the permeability shape k / s: linear in log sigma' (k / s stays positive definite).

Strain of a stress change on one branch: with the compliance integral Phi(sigma) = int_{sigma_1}^sigma ds/E_oed(s)
(closed form per interval: E = E_i (s/s_i)^m gives (s_i/E_i) ln(r) exprel((1 - m) ln r), r = s/s_i; linear
beyond the ends), a vertical strain increment e (compression positive) moves sigma'_v to Phi^-1(Phi(sigma'_n) + e)
on the reloading branch up to sigma'_max and on the virgin branch beyond (:meth:`StressTable.update_stress`).
This integrates d sigma' / d eps = E_oed(sigma') exactly for the interpolated table.

HDF5 layout (``/upscaling/tables``, written by ``upscaling.tables`` and by :func:`write_tables`): datasets
``effective_stress_pa`` (n), ``constrained_modulus_pa``, ``k0``, ``storage_factor``, ``porosity``,
``biot_modulus_pa`` (n), ``permeability_m2`` (n, dim, dim), optional ``dk0``, each with a ``*_std`` twin;
subgroup ``virgin`` with the same names; attributes ``preconsolidation_pa`` and ``ocr`` (scalars, or arrays of
n).  Other datasets and subgroups are ignored.  Consecutive levels within 1 % of one another are one level
(the mean values; e.g. the virgin branch of a fixed preconsolidation stress is one constant level).

References: Wood 1990, *Soil Behaviour and Critical State Soil Mechanics*; Davis & Raymond 1965,
Geotechnique 15(2):161-173 (m_v ~ 1/sigma', k ~ m_v).
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.special import exprel

from continuum.errors import MaterialError

log = logging.getLogger(__name__)

#: relative distance beyond a table's end stress held without a warning (twice the RVE servo's stress_rtol, 5e-3)
EDGE_RTOL = 1e-2

__all__ = ["StressTable", "write_tables", "QUANTITIES", "TABLE_GROUP"]

TABLE_GROUP = "/upscaling/tables"
QUANTITIES = ("constrained_modulus_pa", "k0", "dk0", "storage_factor", "porosity", "biot_modulus_pa",
              "permeability_m2")
_LOGLOG = ("constrained_modulus_pa", "biot_modulus_pa")
_UNITS = {"effective_stress_pa": "Pa", "constrained_modulus_pa": "Pa", "biot_modulus_pa": "Pa",
          "permeability_m2": "m^2"}
LEVEL_RTOL = 0.01  # levels closer than this (relative) are one level
B_NOISE = 0.02   # b up to 2 % above 1 is sampling noise of a finite packing: passed as 1 (warning)


def _arr(x):
    return None if x is None else np.asarray(x, dtype=np.float64)


@dataclass
class StressTable:
    """Material of the nonlinear continuum as tables of sigma'_v [Pa] (see the module docstring).

    ``permeability_m2`` may be (n,) (a scalar, isotropic), or (n, dim, dim).  ``virgin``: the first-loading
    branch (a StressTable without its own virgin) or None (one branch).  ``preconsolidation_pa`` / ``ocr``: the
    history of the measured samples (scalar or per level), used as the default initial sigma'_max of a bed.
    ``source`` names the table in messages (file and group)."""

    effective_stress_pa: np.ndarray
    constrained_modulus_pa: np.ndarray
    k0: np.ndarray
    storage_factor: np.ndarray
    porosity: np.ndarray
    biot_modulus_pa: np.ndarray
    permeability_m2: np.ndarray
    dk0: np.ndarray | None = None
    std: dict = field(default_factory=dict)
    virgin: "StressTable | None" = None
    preconsolidation_pa: object = None
    ocr: object = None
    viscosity_pa_s: float | None = None
    source: str = "StressTable"

    def __post_init__(self):
        for name in ("effective_stress_pa", *QUANTITIES):
            setattr(self, name, _arr(getattr(self, name)))
        k = self.permeability_m2
        if k is not None and k.ndim == 1:
            self.permeability_m2 = k[:, None, None]
        self.std = {kk: _arr(v) for kk, v in (self.std or {}).items() if v is not None}
        if "permeability_m2" in self.std and self.std["permeability_m2"].ndim == 1:
            self.std["permeability_m2"] = self.std["permeability_m2"][:, None, None]
        self._validate()
        self._collapse_duplicates()
        self._prepare()
        self._warned = set()

    # ------------------------------------------------------------------ construction and checks
    @classmethod
    def constant(cls, constrained_modulus_pa, permeability_m2, *, k0=0.5, storage_factor=1.0, porosity=0.4,
                 biot_modulus_pa=1e12, stress_range_pa=(1.0, 1e9), virgin=None, **kw) -> "StressTable":
        """A table with the same values at two levels (a linear material over ``stress_range_pa``)."""
        s = np.asarray(stress_range_pa, float)
        two = lambda v: np.full(2, float(v))  # noqa: E731
        k = np.asarray(permeability_m2, float)
        k = np.broadcast_to(k, (2,) + k.shape).copy()
        return cls(s, two(constrained_modulus_pa), two(k0), two(storage_factor), two(porosity),
                   two(biot_modulus_pa), k, virgin=virgin, **kw)

    def _err(self, name, i, v, expected):
        raise MaterialError(f"{self.source}/{name}[{i}] = {v!r}: expected {expected}")

    def _validate(self):
        s = self.effective_stress_pa
        if s is None or s.ndim != 1 or s.size < 1:
            raise MaterialError(f"{self.source}/effective_stress_pa = {s!r}: expected a 1D array of n >= 1 "
                                f"stress levels (Pa)")
        n = s.size
        for i, v in enumerate(s):
            if not (np.isfinite(v) and v > 0):
                self._err("effective_stress_pa", i, float(v), "a finite stress > 0 Pa (compression positive)")
        for name in QUANTITIES:
            a = getattr(self, name)
            if a is None:
                if name == "dk0":
                    continue
                raise MaterialError(f"{self.source}/{name} missing: expected an array of {n} values")
            if a.shape[0] != n or (name != "permeability_m2" and a.ndim != 1):
                raise MaterialError(f"{self.source}/{name} has shape {a.shape}: expected ({n},)"
                                    + (" or (n, dim, dim)" if name == "permeability_m2" else ""))
        checks = {"constrained_modulus_pa": (0.0, np.inf, "a finite modulus > 0 Pa"),
                  "biot_modulus_pa": (0.0, np.inf, "a finite modulus > 0 Pa"),
                  "k0": (0.0, np.inf, "a finite ratio > 0 (sigma'_h / sigma'_v)"),
                  "dk0": (0.0, 1.0, "0 < dk0 < 1 (d sigma'_h / d sigma'_v; a positive shear modulus)"),
                  "porosity": (0.0, 1.0, "0 < porosity < 1"),
                  "storage_factor": (0.0, 1.0 + B_NOISE, f"0 < b <= 1 (pore volume lost per unit volumetric "
                                                         f"strain; up to {B_NOISE:g} above 1 taken as noise)")}
        for name, (lo, hi, text) in checks.items():
            a = getattr(self, name)
            if a is None:
                continue
            bad = ~(np.isfinite(a) & (a > lo) & ((a < hi) if np.isfinite(hi) else True))
            if name == "storage_factor":
                bad = ~(np.isfinite(a) & (a > lo) & (a <= hi))
            if np.any(bad):
                i = int(np.nonzero(bad)[0][0])
                self._err(name, i, float(a[i]), text)
        if np.any(self.storage_factor > 1.0):
            log.warning("%s/storage_factor up to %.4g > 1 (sampling noise): taken as 1", self.source,
                        float(self.storage_factor.max()))
            self.storage_factor = np.minimum(self.storage_factor, 1.0)
        if self.dk0 is None and np.any(self.k0 >= 1.0):
            i = int(np.nonzero(self.k0 >= 1.0)[0][0])
            self._err("k0", i, float(self.k0[i]), "k0 < 1 when no dk0 is given (k0 is then also the increment "
                      "ratio d sigma'_h / d sigma'_v, which needs a positive shear modulus)")
        k = self.permeability_m2
        if k.ndim != 3 or k.shape[1] != k.shape[2]:
            raise MaterialError(f"{self.source}/permeability_m2 has shape {k.shape}: expected (n,) or (n, dim, dim)")
        for i in range(n):
            ki = k[i]
            ok = np.all(np.isfinite(ki)) and np.allclose(ki, ki.T, rtol=1e-6, atol=0.0)
            if ok:
                ok = np.linalg.eigvalsh(0.5 * (ki + ki.T)).min() > 0
            if not ok:
                self._err("permeability_m2", i, ki.tolist(), "a finite symmetric positive definite tensor (m^2)")
        for name, a in self.std.items():
            if not np.all(np.isfinite(a) & (a >= 0)):
                i = int(np.nonzero(~(np.isfinite(a) & (a >= 0)))[0][0]) if a.ndim == 1 else 0
                raise MaterialError(f"{self.source}/{name}_std[{i}]: expected finite spreads >= 0")
        if self.virgin is not None:
            if not isinstance(self.virgin, StressTable):
                raise MaterialError(f"{self.source}/virgin = {self.virgin!r}: expected a StressTable or None")
            if self.virgin.permeability_m2.shape[1] != k.shape[1]:
                raise MaterialError(f"{self.source}/virgin/permeability_m2 is {self.virgin.permeability_m2.shape[1]}D,"
                                    f" the reloading branch {k.shape[1]}D: expected the same dimension")

    def _collapse_duplicates(self):
        """Check the stress axis and merge repeated levels: consecutive levels within LEVEL_RTOL of the first of
        their group are one level (their mean values; e.g. the virgin states of one preconsolidation stress,
        reached within the 0.5 % servo tolerance of ``upscaling.stress_path``); the groups must increase."""
        s = self.effective_stress_pa
        grp = np.zeros(s.size, int)
        start = s[0]
        for i in range(1, s.size):
            if abs(s[i] / start - 1.0) <= LEVEL_RTOL:
                grp[i] = grp[i - 1]
            elif s[i] > start:
                grp[i] = grp[i - 1] + 1
                start = s[i]
            else:
                self._err("effective_stress_pa", i, float(s[i]), f"levels increasing along the table (the "
                          f"previous level is {float(s[i - 1])!r} Pa): a monotone stress axis")
        if grp[-1] == s.size - 1:
            return
        cnt = np.bincount(grp)

        def mean(a):
            out = np.zeros((cnt.size,) + a.shape[1:])
            np.add.at(out, grp, a)
            return out / cnt.reshape((-1,) + (1,) * (a.ndim - 1))
        log.info("%s: %d levels form %d stress levels (within %g of one another: one level, mean values)",
                 self.source, s.size, cnt.size, LEVEL_RTOL)
        for name in ("effective_stress_pa", *QUANTITIES):
            if getattr(self, name) is not None:
                setattr(self, name, mean(getattr(self, name)))
        self.std = {k: mean(v) for k, v in self.std.items()}

    @property
    def dim(self) -> int:
        return int(self.permeability_m2.shape[1])

    @property
    def n_levels(self) -> int:
        return int(self.effective_stress_pa.size)

    # ------------------------------------------------------------------ interpolation
    def _prepare(self):
        s = self.effective_stress_pa
        self._ls = np.log(s)
        k = self.permeability_m2
        self._kscale = np.einsum("nii->n", k) / k.shape[1]
        self._kshape = k / self._kscale[:, None, None]
        E = self.constrained_modulus_pa
        if s.size > 1:
            m = np.diff(np.log(E)) / np.diff(self._ls)
            Lr = np.diff(self._ls)
            seg = s[:-1] / E[:-1] * Lr * exprel((1.0 - m) * Lr)
            self._m = m
            self._phi = np.concatenate([[0.0], np.cumsum(seg)])
        else:
            self._m = np.zeros(0)
            self._phi = np.zeros(1)

    def _warn(self, sigma):
        """Warn once per side when a stress lies beyond the table by more than ``EDGE_RTOL`` (a table's end levels
        are measured states, within the protocol's servo tolerance of their targets: a stress that close is
        held at the end value without a warning)."""
        s = self.effective_stress_pa
        for side, mask in (("below", sigma < s[0] * (1 - EDGE_RTOL)), ("above", sigma > s[-1] * (1 + EDGE_RTOL))):
            if side not in self._warned and np.any(mask):
                self._warned.add(side)
                v = float(np.min(sigma) if side == "below" else np.max(sigma))
                log.warning("%s: sigma'_v = %.4g Pa %s the table range [%.4g, %.4g] Pa: the %s end values are held "
                            "(clamped; not extrapolated; warned once)", self.source, v, side, s[0], s[-1],
                            "lowest" if side == "below" else "highest")

    def _locate(self, sigma):
        """(interval index i, weight t in [0, 1]) in log sigma, clamped to the table."""
        ls = np.log(np.clip(sigma, self.effective_stress_pa[0], self.effective_stress_pa[-1]))
        if self.n_levels == 1:
            return np.zeros(ls.shape, int), np.zeros(ls.shape)
        i = np.clip(np.searchsorted(self._ls, ls, side="right") - 1, 0, self.n_levels - 2)
        t = (ls - self._ls[i]) / (self._ls[i + 1] - self._ls[i])
        return i, np.clip(t, 0.0, 1.0)

    def _interp(self, a, i, t, loglog):
        if self.n_levels == 1:
            return np.broadcast_to(a[0], i.shape + a.shape[1:]).copy()
        tt = t.reshape(t.shape + (1,) * (a.ndim - 1))
        if loglog:
            la = np.log(a)
            return np.exp(la[i] + tt * (la[i + 1] - la[i]))
        return a[i] + tt * (a[i + 1] - a[i])

    def evaluate(self, sigma) -> dict:
        """Values of this branch at sigma'_v (array, Pa): dict with constrained_modulus_pa, k0, dk0 (k0 when
        the table has none), storage_factor, porosity, biot_modulus_pa and permeability_m2 (..., dim, dim)."""
        sigma = np.asarray(sigma, float)
        self._warn(sigma)
        i, t = self._locate(sigma)
        out = {name: self._interp(getattr(self, name), i, t, name in _LOGLOG)
               for name in ("constrained_modulus_pa", "k0", "storage_factor", "porosity", "biot_modulus_pa")}
        out["dk0"] = self._interp(self.dk0, i, t, False) if self.dk0 is not None else out["k0"]
        out["permeability_m2"] = (self._interp(self._kscale, i, t, True)[..., None, None]
                                  * self._interp(self._kshape, i, t, False))
        return out

    def compliance(self, sigma):
        """Phi(sigma) = int_{s_1}^sigma ds / E_oed(s) [-] of this branch (E held constant beyond the ends)."""
        sigma = np.asarray(sigma, float)
        self._warn(sigma)
        s, E, phi = self.effective_stress_pa, self.constrained_modulus_pa, self._phi
        out = np.where(sigma < s[0], (sigma - s[0]) / E[0], phi[-1] + (sigma - s[-1]) / E[-1])
        inside = (sigma >= s[0]) & (sigma <= s[-1])
        if self.n_levels > 1 and np.any(inside):
            x = sigma[inside]
            i = np.clip(np.searchsorted(s, x, side="right") - 1, 0, self.n_levels - 2)
            Lr = np.log(x / s[i])
            out[inside] = phi[i] + s[i] / E[i] * Lr * exprel((1.0 - self._m[i]) * Lr)
        return out

    def inverse_compliance(self, phi_value):
        """sigma with Phi(sigma) = phi_value (the inverse of :meth:`compliance`; monotone)."""
        f = np.asarray(phi_value, float)
        s, E, phi = self.effective_stress_pa, self.constrained_modulus_pa, self._phi
        out = np.where(f < 0.0, s[0] + f * E[0], s[-1] + (f - phi[-1]) * E[-1])
        inside = (f >= 0.0) & (f <= phi[-1])
        if self.n_levels > 1 and np.any(inside):
            x = f[inside]
            i = np.clip(np.searchsorted(phi, x, side="right") - 1, 0, self.n_levels - 2)
            y = (x - phi[i]) * E[i] / s[i]
            a = 1.0 - self._m[i]
            ay = a * y
            small = np.abs(ay) < 1e-10
            Lr = np.where(small, y * (1.0 - 0.5 * ay), np.log1p(np.where(small, 0.0, ay)) / np.where(small, 1.0, a))
            out[inside] = s[i] * np.exp(Lr)
        return out

    # ------------------------------------------------------------------ two branches
    def branch(self, sigma, sigma_max):
        """Boolean array: True where the virgin branch applies (sigma >= sigma_max and a virgin table)."""
        sigma = np.asarray(sigma, float)
        if self.virgin is None:
            return np.zeros(sigma.shape, bool)
        return sigma >= np.asarray(sigma_max, float) * (1.0 - 1e-12)

    def properties(self, sigma, sigma_max) -> dict:
        """Values at sigma'_v with the history sigma'_max: reloading branch below sigma'_max, virgin above."""
        sigma = np.asarray(sigma, float)
        out = self.evaluate(sigma)
        v = self.branch(sigma, sigma_max)
        if np.any(v):
            ov = self.virgin.evaluate(sigma[v])
            for k in out:
                out[k][v] = ov[k]
        return out

    def update_stress(self, sigma_n, sigma_max_n, strain):
        """sigma'_v after a vertical strain increment ``strain`` (compression positive) from sigma'_n with the
        history sigma'_max,n: d sigma' / d eps = E_oed integrated exactly, reloading up to sigma'_max and virgin
        beyond (unloading always reloading)."""
        s_n = np.asarray(sigma_n, float)
        e = np.asarray(strain, float)
        target = self.compliance(s_n) + e
        if self.virgin is None:
            return self.inverse_compliance(target)
        smax = np.maximum(np.asarray(sigma_max_n, float), s_n)
        cap = self.compliance(smax)
        out = self.inverse_compliance(np.minimum(target, cap))
        over = target > cap
        if np.any(over):
            V = self.virgin
            out[over] = V.inverse_compliance(V.compliance(smax[over]) + (target - cap)[over])
        return out

    def strain_between(self, sigma_a, sigma_b, sigma_max):
        """Vertical strain (compression positive) of a monotone stress change sigma_a -> sigma_b from the history
        sigma_max (the two-branch integral of d sigma / E_oed)."""
        a, b = np.asarray(sigma_a, float), np.asarray(sigma_b, float)
        if self.virgin is None:
            return self.compliance(b) - self.compliance(a)
        m = np.maximum(np.asarray(sigma_max, float), a)
        lo = np.minimum(b, m)
        up = self.compliance(lo) - self.compliance(a)
        V = self.virgin
        return up + np.where(b > m, V.compliance(np.maximum(b, m)) - V.compliance(m), 0.0)

    def initial_max(self, sigma0):
        """Default initial sigma'_max of a bed at sigma'_v0: max(sigma0, preconsolidation_pa) when that is one
        number, else ocr * sigma0 when ocr is one number (>= 1), else sigma0 (normally consolidated)."""
        s0 = np.asarray(sigma0, float)
        pc, ocr = self.preconsolidation_pa, self.ocr
        if pc is not None and np.size(pc) == 1 and float(np.ravel(pc)[0]) > 0:
            return np.maximum(s0, float(np.ravel(pc)[0]))
        if ocr is not None and np.size(ocr) == 1 and float(np.ravel(ocr)[0]) >= 1:
            return s0 * float(np.ravel(ocr)[0])
        return s0.copy()

    # ------------------------------------------------------------------ band
    def shifted(self, n_std: float) -> "StressTable":
        """The table moved by ``n_std`` spreads: positive quantities (E_oed, M, k) multiplicatively,
        v exp(n s / v) (so they stay positive; v + n s to first order), bounded ones (k0, dk0, b, phi)
        additively, v + n s, clipped into their ranges.  Missing spreads count as 0.  The virgin branch moves
        too."""
        kw = {}
        for name in QUANTITIES:
            v = getattr(self, name)
            s = self.std.get(name)
            if v is None or s is None:
                continue
            if name in _LOGLOG:
                kw[name] = v * np.exp(n_std * s / v)
            elif name == "permeability_m2":
                sc = np.einsum("nii->n", s) / s.shape[1]
                kw[name] = v * np.exp(n_std * sc / self._kscale)[:, None, None]
            else:
                hi = 1.0 - 1e-6 if name in ("porosity", "dk0") else (1.0 if name == "storage_factor" else np.inf)
                kw[name] = np.clip(v + n_std * s, 1e-6, hi)
        virgin = self.virgin.shifted(n_std) if self.virgin is not None else None
        return dataclasses.replace(self, **kw, virgin=virgin, source=f"{self.source} shifted {n_std:+g} std")

    # ------------------------------------------------------------------ files
    @classmethod
    def from_results(cls, path, group: str = TABLE_GROUP) -> "StressTable":
        """Read the tables of a results.h5 (path) or an open h5py group (``group`` ignored then)."""
        import h5py

        if hasattr(path, "keys"):
            return cls._from_group(path, f"{getattr(path.file, 'filename', '?')}:{path.name}")
        p = Path(path)
        if not p.is_file():
            raise MaterialError(f"table file {str(p)!r}: no such file (expected a results.h5 with {group})")
        with h5py.File(p, "r") as f:
            if group not in f:
                raise MaterialError(f"{p}: no group {group} (expected the stress-dependent tables of a stress-path "
                                    f"upscaling run)")
            return cls._from_group(f[group], f"{p}:{group}")

    @classmethod
    def _from_group(cls, g, source, top=True) -> "StressTable":
        def get(name):
            return g[name][()] if name in g and not hasattr(g[name], "keys") else None
        if get("effective_stress_pa") is None:
            raise MaterialError(f"{source}/effective_stress_pa missing: expected the stress levels (Pa)")
        std = {n: get(n + "_std") for n in QUANTITIES if get(n + "_std") is not None}
        virgin = cls._from_group(g["virgin"], source + "/virgin", top=False) if top and "virgin" in g else None
        attrs = dict(g.attrs)
        visc = attrs.get("viscosity_pa_s")
        return cls(get("effective_stress_pa"), *(get(n) for n in ("constrained_modulus_pa", "k0", "storage_factor",
                                                                  "porosity", "biot_modulus_pa", "permeability_m2")),
                   dk0=get("dk0"), std=std, virgin=virgin, preconsolidation_pa=attrs.get("preconsolidation_pa"),
                   ocr=attrs.get("ocr"), viscosity_pa_s=None if visc is None else float(visc), source=source)


def write_tables(h5group, table: StressTable) -> None:
    """Write ``table`` into an h5py group with the layout of the module docstring (the virgin branch in the
    subgroup ``virgin``; ``*_std`` twins written as zeros when the table has no spread)."""
    def put(g, name, arr):
        if name in g:
            del g[name]
        ds = g.create_dataset(name, data=np.asarray(arr, np.float64))
        base = name[:-4] if name.endswith("_std") else name
        ds.attrs["unit"] = _UNITS.get(base, "-")

    def branch(g, t):
        put(g, "effective_stress_pa", t.effective_stress_pa)
        for name in QUANTITIES:
            a = getattr(t, name)
            if a is None:
                continue
            put(g, name, a)
            put(g, name + "_std", t.std.get(name, np.zeros_like(a)))
        for k, v in (("preconsolidation_pa", t.preconsolidation_pa), ("ocr", t.ocr),
                     ("viscosity_pa_s", t.viscosity_pa_s)):
            if v is not None:
                g.attrs[k] = v
    branch(h5group, table)
    h5group.attrs["branch"] = "reloading"
    if table.virgin is not None:
        vg = h5group.require_group("virgin")
        branch(vg, table.virgin)
        vg.attrs["branch"] = "virgin"
