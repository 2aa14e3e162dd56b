r"""The hand-over from grain tests to a continuum column: RVE stress tables plus platen-layer ratios -> the layered
stress-dependent continuum (``continuum.consolidate_column``) and its band.

Layers (bottom up, ``t`` = the platen-layer thickness of ``upscaling.boundary_layers``):

    [0, t]:        the RVE table with E_oed scaled by r_bottom   (the grains on the fixed base)
    [t, H - t]:    the RVE table                                  (the interior: what a periodic cell measures)
    [H - t, H]:    the RVE table with E_oed scaled by r_top       (the grains under the loaded platen)

Consolidation coefficient of the prediction (schedule only, at the initial stress): with the grain model's storage
``b`` (pore area lost per unit volumetric strain) and ``M = Kf / phi``,

    c = (k / mu) / (b / E_oed + 1 / M),      Tc = H^2 / c,      s_final = sum_layers int d sigma' / E_oed.

Band: the same column with the tables moved by ``-n`` and ``+n`` seed standard deviations
(``continuum.tables.StressTable.shifted``; E_oed, M and k multiplicatively, b and phi additively) and the boundary
ratios by ``-n`` / ``+n`` of theirs: the spread of one sample of the RVE's size carried through the continuum.
``boundary_share``: the part of the final settlement that the platen layers add over an interior-only column (a
real seabed has no platen).
"""
from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["scaled_table", "column_layers", "consolidation_coefficient", "schedule", "column_prediction"]


def scaled_table(table, ratio: float):
    """``table`` with its constrained modulus (both branches, and their spreads) times ``ratio`` > 0."""
    if not (ratio > 0 and math.isfinite(ratio)):
        raise ValueError(f"boundary-layer ratio = {ratio}; expected a finite ratio > 0")
    std = dict(table.std)
    if "constrained_modulus_pa" in std:
        std["constrained_modulus_pa"] = std["constrained_modulus_pa"] * ratio
    virgin = scaled_table(table.virgin, ratio) if table.virgin is not None else None
    return dataclasses.replace(table, constrained_modulus_pa=table.constrained_modulus_pa * ratio, std=std,
                               virgin=virgin, source=f"{table.source} x {ratio:.4g}")


def column_layers(table, height_m: float, thickness_m: float, r_bottom: float, r_top: float) -> list:
    """[(z0, z1, StressTable)] bottom up: the platen layers and the interior (module docstring)."""
    H, t = float(height_m), float(thickness_m)
    if not (0 < t < H / 3):
        raise ValueError(f"platen layers of {t:.4g} m in a column of {H:.4g} m: expected 0 < t < H / 3")
    return [(0.0, t, scaled_table(table, r_bottom)), (t, H - t, table), (H - t, H, scaled_table(table, r_top))]


def consolidation_coefficient(table, sigma_pa: float, sigma_max_pa: float, viscosity_pa_s: float) -> float:
    """c = (k_yy / mu) / (b / E_oed + 1 / M) (m^2/s) of the table at sigma'_v with the history sigma'_max."""
    p = table.properties(np.array([float(sigma_pa)]), np.array([float(sigma_max_pa)]))
    k = float(p["permeability_m2"][0, -1, -1])
    E, b, M = (float(p[n][0]) for n in ("constrained_modulus_pa", "storage_factor", "biot_modulus_pa"))
    return (k / viscosity_pa_s) / (b / E + 1.0 / M)


def schedule(table, height_m: float, base_pa: float, peak_pa: float, viscosity_pa_s: float, t_end_tc: float,
             profile_tv, n_out: int) -> dict:
    """The predicted c and Tc = H^2 / c, the output times (0, geometric from 1e-4 Tc to t_end_tc Tc, and the
    profile times ``profile_tv`` Tc) of a column of ``height_m``."""
    c = consolidation_coefficient(table, base_pa, peak_pa, viscosity_pa_s)
    Tc = float(height_m) ** 2 / c
    t_end = float(t_end_tc) * Tc
    prof = np.asarray(sorted(profile_tv), float) * Tc
    prof = prof[prof <= t_end * (1 + 1e-12)]
    geo = np.geomspace(1e-4 * Tc, t_end, int(n_out))
    return dict(c_m2_s=c, Tc_s=Tc, t_end_s=t_end, time_s=np.unique(np.concatenate([[0.0], geo, prof])),
                profile_time_s=prof)


def column_prediction(table, boundary: dict, height_m: float, load_pa: float, base_pa: float, peak_pa: float,
                      times, profile_times, slabs: int, cont: dict, viscosity_pa_s: float,
                      band_std: float = 2.0) -> dict:
    """The continuum prediction of a laterally periodic column of ``height_m`` under a step load ``load_pa`` on
    ``base_pa`` (preconsolidated to ``peak_pa``): settlement at ``times`` (s), slab-mean excess pressures of
    ``slabs`` equal slabs at ``profile_times`` (s, among ``times``) and the band.

    ``boundary``: ``upscaling.boundary_layers.summarize_boundary_layers``; ``cont``: ``ny``, ``rtol``,
    ``growth``."""
    from continuum.nonlinear_column import consolidate_column

    H = float(height_m)
    times = np.unique(np.concatenate([[0.0], np.asarray(times, float), np.asarray(profile_times, float)]))
    prof = np.asarray(profile_times, float)
    c = consolidation_coefficient(table, base_pa, peak_pa, viscosity_pa_s)
    edges = np.linspace(0.0, H, int(slabs) + 1)

    def one(tab, rb, rt):
        lay = column_layers(tab, H, boundary["thickness_m"], rb, rt)
        res = consolidate_column(lay, H, load_pa, times, ny=int(cont["ny"]), self_weight=False,
                                 surcharge_pa=base_pa, preconsolidation_pa=peak_pa, viscosity_pa_s=viscosity_pa_s,
                                 growth=float(cont["growth"]), rtol=float(cont["rtol"]))
        return res

    def std(key):
        v = boundary.get(key + "_std", math.nan)
        return 0.0 if not math.isfinite(v) else float(v)

    rb, rt = boundary["r_bottom"], boundary["r_top"]
    mid = one(table, rb, rt)
    soft = one(table.shifted(-band_std), max(1e-3, rb - band_std * std("r_bottom")),
               max(1e-3, rt - band_std * std("r_top")))
    stiff = one(table.shifted(band_std), rb + band_std * std("r_bottom"), rt + band_std * std("r_top"))
    it = np.asarray(mid.times)
    at_prof = np.searchsorted(it, prof)
    band = np.vstack([np.minimum(soft.settlement, stiff.settlement), np.maximum(soft.settlement, stiff.settlement)])
    s_final = _final_settlement(table, boundary, H, load_pa, base_pa, peak_pa)
    s_int = _final_settlement(table, dict(boundary, r_bottom=1.0, r_top=1.0), H, load_pa, base_pa, peak_pa)
    return dict(time_s=it, settlement_m=np.asarray(mid.settlement), band_m=band, profile_time_s=prof,
                slab_edges_m=edges, pressure_pa=mid.slab_mean_pressure(edges)[at_prof],
                pressure_band_pa=np.stack([soft.slab_mean_pressure(edges)[at_prof],
                                           stiff.slab_mean_pressure(edges)[at_prof]]),
                c_m2_s=c, Tc_s=H * H / c, height_m=H, s_final_m=s_final, s_interior_m=s_int,
                boundary_share=(s_final - s_int) / s_final,
                iterations=np.asarray(mid.iterations, float), band_std=float(band_std))


def _final_settlement(table, boundary, H, load_pa, base_pa, peak_pa) -> float:
    """The drained settlement of the layered column: sum over layers of t_i * strain(base -> base + q)."""
    s = 0.0
    for z0, z1, tab in column_layers(table, H, boundary["thickness_m"], boundary["r_bottom"], boundary["r_top"]):
        s += (z1 - z0) * float(tab.strain_between(np.array([base_pa]), np.array([base_pa + load_pa]),
                                                  np.array([peak_pa]))[0])
    return s
