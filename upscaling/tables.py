"""Stress-dependent tables of the stress-path RVE protocol (``upscaling.stress_path``): mean and spread over RVE
seeds per stress level and branch, and their results.h5 layout.

Layout (``/upscaling/tables``; top level = the reloading branch, subgroups ``virgin`` and ``unloading`` with the
same names; n stress levels, dim = 2):

* ``effective_stress_pa`` (n): sigma'_v of the state (the measured, relaxed value; seed mean),
* ``constrained_modulus_pa`` (n): ``E_oed = d sigma'_v / d eps_v`` over the increment,
* ``k0`` (n): ``sigma'_h / sigma'_v`` at the state; ``dk0`` (n): ``d sigma'_h / d sigma'_v`` over the increment,
* ``storage_factor`` (n): b, pore area lost per unit volumetric strain,
* ``porosity`` (n): network pore area / cell area; ``solid_fraction`` (n): grain area / cell area,
* ``biot_modulus_pa`` (n): ``M = Kf / phi`` (rigid grains),
* ``skempton_b`` (n): ``B = b M / (E_oed + b M)`` (uniaxial strain, the formula of ``upscaling.stress_path``);
  ``skempton_b_measured`` (n): dp / d sigma_yy of a sealed 1e-6 strain step; ``storage_factor_undrained`` (n):
  its dp / (M eps),
* ``permeability_m2`` (n, dim, dim); ``target_stress_pa`` (n): the requested levels,

each with a ``*_std`` twin (sample standard deviation over seeds, ddof = 1; 0 for one seed).  Group attrs:
``preconsolidation_pa`` and ``ocr`` (scalars when the same for every level, else arrays of n), ``rve_grains``,
``rve_seeds``, ``increment_pa``, ``isotropic_pa``, ``branch``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

__all__ = ["StressPathTables", "summarize_stress_path", "write_stress_tables", "read_stress_tables",
           "to_stress_table", "TABLE_NAMES", "SUBGROUPS"]

TABLE_NAMES = ("effective_stress_pa", "constrained_modulus_pa", "k0", "dk0", "storage_factor", "porosity",
               "solid_fraction", "biot_modulus_pa", "skempton_b", "skempton_b_measured", "storage_factor_undrained",
               "permeability_m2")
SUBGROUPS = ("virgin", "unloading")       # the reloading branch is the top level
UNITS = {"effective_stress_pa": "Pa", "constrained_modulus_pa": "Pa", "biot_modulus_pa": "Pa",
         "permeability_m2": "m^2", "target_stress_pa": "Pa"}


@dataclass
class StressPathTables:
    """Per branch ("reloading", "virgin", "unloading"): {name: mean array, name + "_std": array}; ``attrs`` of the
    group (preconsolidation, ocr, RVE size and seeds, increment)."""
    branches: dict = field(default_factory=dict)
    attrs: dict = field(default_factory=dict)

    def __getitem__(self, branch: str) -> dict:
        return self.branches[branch]


def _scalar_or_array(x):
    x = np.asarray(x, dtype=np.float64)
    return float(x[0]) if np.allclose(x, x[0], rtol=1e-12, atol=0) else x


def summarize_stress_path(samples: Sequence[dict]) -> StressPathTables:
    """Mean and sample std (ddof = 1) over the seeds of :func:`upscaling.stress_path.stress_path_sample`
    results (the same levels and settings in each)."""
    if not samples:
        raise ValueError("summarize_stress_path: no samples; expected at least one seed's result")
    levels = np.asarray(samples[0]["levels"])
    for s in samples[1:]:
        if not np.array_equal(np.asarray(s["levels"]), levels):
            raise ValueError(f"summarize_stress_path: seed {s['seed']} has levels {s['levels']}, expected "
                             f"{levels.tolist()} (the same stress levels in every sample)")
    branches = {}
    for b in ("reloading", "virgin", "unloading"):
        if b not in samples[0]:
            continue
        t = {}
        for name in TABLE_NAMES:
            a = np.asarray([np.asarray(s[b][name], dtype=np.float64) for s in samples])   # (seeds, n, ...)
            t[name] = a.mean(axis=0)
            t[name + "_std"] = a.std(axis=0, ddof=1) if len(samples) > 1 else np.zeros_like(a[0])
        t["target_stress_pa"] = levels.copy()
        branches[b] = t
    smax = np.asarray(samples[0]["preconsolidation"], dtype=np.float64)
    attrs = {"preconsolidation_pa": _scalar_or_array(smax), "ocr": _scalar_or_array(smax / levels),
             "rve_grains": int(samples[0]["n_grains"]), "rve_seeds": len(samples),
             "seeds": [int(s["seed"]) for s in samples], "increment_pa": float(samples[0]["increment_pa"]),
             "isotropic_pa": float(samples[0]["isotropic_pa"])}
    return StressPathTables(branches=branches, attrs=attrs)


def _writer(dest, prefix):
    """(put(name, array, unit), attrs(path, **kw)) for an h5py group or a ``workflows.results.ResultsStore``."""
    if hasattr(dest, "put") and hasattr(dest, "check"):            # ResultsStore: paths from its root
        return (lambda path, arr, unit: dest.put(f"{prefix}/{path}", arr, unit=unit),
                lambda path, **kw: dest.attrs(f"{prefix}/{path}".rstrip("/"), **kw))

    def put(path, arr, unit):
        full = f"{prefix}/{path}".strip("/")
        if full in dest:
            del dest[full]
        ds = dest.create_dataset(full, data=arr)
        if unit:
            ds.attrs["unit"] = unit

    def attrs(path, **kw):
        full = f"{prefix}/{path}".strip("/")
        node = dest.require_group(full) if full else dest
        for k, v in kw.items():
            node.attrs[k] = v
    return put, attrs


def write_stress_tables(dest, tables: StressPathTables, prefix: str = "/upscaling/tables") -> None:
    """Write ``tables`` under ``prefix`` of ``dest`` (an h5py File/Group, ``prefix`` relative to it, or a
    ``ResultsStore``); the reloading branch at the top level, the others in subgroups."""
    put, attrs = _writer(dest, prefix.rstrip("/"))
    for b, t in tables.branches.items():
        sub = "" if b == "reloading" else b
        for name, arr in t.items():
            base = name[:-4] if name.endswith("_std") else name
            put(f"{sub}/{name}".strip("/"), np.asarray(arr, dtype=np.float64), UNITS.get(base, "-"))
        if b == "virgin":            # normally consolidated: sigma'_v,max is the state's own stress
            attrs(sub, branch=b, ocr=1.0, preconsolidation_pa=_scalar_or_array(t["target_stress_pa"]))
        elif sub:
            attrs(sub, branch=b)
    attrs("", **tables.attrs, branch="reloading")


def read_stress_tables(group) -> StressPathTables:
    """The tables of an h5py group written by :func:`write_stress_tables` (e.g. ``f["/upscaling/tables"]``)."""
    def branch(g):
        return {k: g[k][()] for k in g if not hasattr(g[k], "keys")}

    out = {"reloading": branch(group)}
    for b in SUBGROUPS:
        if b in group:
            out[b] = branch(group[b])
    return StressPathTables(branches=out, attrs={k: group.attrs[k] for k in group.attrs if k != "branch"})


def to_stress_table(tables: StressPathTables, source: str = "upscaling.stress_path"):
    """The reloading branch (with the virgin one) as a ``continuum.tables.StressTable`` (its validation: levels
    increasing, 0 < b <= 1, 0 < dk0 < 1, k symmetric positive definite)."""
    from continuum.tables import QUANTITIES, StressTable

    def one(t, virgin, pc, ocr, name):
        std = {q: t[q + "_std"] for q in QUANTITIES if q + "_std" in t}
        return StressTable(t["effective_stress_pa"], t["constrained_modulus_pa"], t["k0"], t["storage_factor"],
                           t["porosity"], t["biot_modulus_pa"], t["permeability_m2"], dk0=t["dk0"], std=std,
                           virgin=virgin, preconsolidation_pa=pc, ocr=ocr, source=name)

    vir = tables.branches.get("virgin")
    v = None if vir is None else one(vir, None, _scalar_or_array(vir["target_stress_pa"]), 1.0, source + "/virgin")
    return one(tables["reloading"], v, tables.attrs["preconsolidation_pa"], tables.attrs["ocr"], source)
