r"""The hand-over from grain tests to a continuum column: RVE stress tables plus platen-layer ratios -> the layered
stress-dependent continuum (``continuum.consolidate_column``) and its band.

Layers (bottom up, ``t`` = the platen-layer thickness of ``upscaling.boundary_layers``):

    [0, t]:        the RVE table with E_oed scaled by r_bottom   (the grains on the fixed base)
    [t, H - t]:    the RVE table                                  (the interior: what a periodic cell measures)
    [H - t, H]:    the RVE table with E_oed scaled by r_top       (the grains under the loaded platen)

Consolidation coefficient of the prediction (schedule only, at the initial stress): with the grain model's storage
``b`` (pore area lost per unit volumetric strain) and ``M = Kf / phi``,

    c = (k / mu) / (b / E_oed + 1 / M),      Tc = H^2 / c,      s_final = sum_layers int d sigma' / E_oed.

Band: the 95 % prediction interval of *one* column (each validation column is one sample of the sediment, as
each RVE cell is).  The two independent sources are carried through the continuum separately and added in
quadrature,

    s_band = s_mid -/+ sqrt((s(table -/+ n_t sd) - s_mid)^2 + (s(ratios -/+ n_b sd) - s_mid)^2),

the tables moved by ``n_t`` seed standard deviations (``continuum.tables.StressTable.shifted``; E_oed, M and k
multiplicatively, b and phi additively) with the platen ratios held, then the ratios by ``n_b`` of theirs with
the tables held (in compliance, ``1/r -/+ n sd / r^2``: the settlement is linear in it).  ``n`` of a source with ``m`` seeds is the Student-t prediction factor for one new sample,
``t_{0.975, m-1} sqrt(1 + 1/m)`` (3.04 for 5 seeds, 4.97 for 3; 0 for one seed: no spread known), and the
tables' spread is scaled by ``sqrt(N_rve / N_interior)``, sampling noise going as ``1 / sqrt(N)`` with the grains
``N_interior`` of the column's interior (the RVE measures the spread of cells of ``N_rve`` grains).
``boundary_share``: the part of the final settlement that the platen layers add over an interior-only column (a
real seabed has no platen).
"""
from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["scaled_table", "column_layers", "consolidation_coefficient", "schedule", "column_prediction",
           "prediction_factor", "prediction_run", "quadrature_band"]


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
                      rve_seeds: int = 1, rve_grains: int = 0, column_grains: int = 0, runner=None) -> dict:
    """The continuum prediction of a laterally periodic column of ``height_m`` under a step load ``load_pa`` on
    ``base_pa`` (preconsolidated to ``peak_pa``): settlement at ``times`` (s), slab-mean excess pressures of
    ``slabs`` equal slabs at ``profile_times`` (s, among ``times``) and the band.

    ``boundary``: ``upscaling.boundary_layers.summarize_boundary_layers``; ``cont``: ``ny``, ``rtol``,
    ``growth``; ``rve_seeds``, ``rve_grains``, ``column_grains``: the band's factors (module docstring; a grain
    count of 0 leaves the tables' spread unscaled); ``runner(fn, tasks)``: how the five continuum runs (the
    prediction and the band's four) are mapped (default serial; e.g. ``workflows.ensemble.run_ensemble``)."""
    H = float(height_m)
    times = np.unique(np.concatenate([[0.0], np.asarray(times, float), np.asarray(profile_times, float)]))
    prof = np.asarray(profile_times, float)
    c = consolidation_coefficient(table, base_pa, peak_pa, viscosity_pa_s)
    edges = np.linspace(0.0, H, int(slabs) + 1)

    def std(key):
        v = boundary.get(key + "_std", math.nan)
        return 0.0 if not math.isfinite(v) else float(v)

    rb, rt = boundary["r_bottom"], boundary["r_top"]
    t_lay = float(boundary["thickness_m"])
    n_t = prediction_factor(rve_seeds)
    if rve_grains > 0 and column_grains > 0:
        n_t *= math.sqrt(float(rve_grains) / (float(column_grains) * (H - 2.0 * t_lay) / H))
    n_b = prediction_factor(int(boundary.get("n_seeds", 1)))
    cases = [(table, rb, rt), (table.shifted(-n_t), rb, rt), (table.shifted(n_t), rb, rt),
             (table, _ratio_shift(rb, std("r_bottom"), -n_b), _ratio_shift(rt, std("r_top"), -n_b)),
             (table, _ratio_shift(rb, std("r_bottom"), n_b), _ratio_shift(rt, std("r_top"), n_b))]
    kw = dict(ny=int(cont["ny"]), self_weight=False, surcharge_pa=base_pa, preconsolidation_pa=peak_pa,
              viscosity_pa_s=viscosity_pa_s, growth=float(cont["growth"]), rtol=float(cont["rtol"]))
    tasks = [dict(layers=column_layers(tab, H, t_lay, b, t), height_m=H, load_pa=load_pa, times=times,
                  edges=edges, profile_times=prof, options=kw) for tab, b, t in cases]
    mid, *shifted = (runner or _serial)(prediction_run, tasks)
    pairs = [shifted[0:2], shifted[2:4]]                  # (lower, upper) of the tables and of the ratios
    band = quadrature_band(mid["settlement_m"], [(a["settlement_m"], b["settlement_m"]) for a, b in pairs])
    p_band = quadrature_band(mid["pressure_pa"], [(a["pressure_pa"], b["pressure_pa"]) for a, b in pairs])
    s_final = _final_settlement(table, boundary, H, load_pa, base_pa, peak_pa)
    s_int = _final_settlement(table, dict(boundary, r_bottom=1.0, r_top=1.0), H, load_pa, base_pa, peak_pa)
    return dict(time_s=mid["time_s"], settlement_m=mid["settlement_m"], band_m=band, profile_time_s=prof,
                slab_edges_m=edges, pressure_pa=mid["pressure_pa"], pressure_band_pa=p_band,
                c_m2_s=c, Tc_s=H * H / c, height_m=H, s_final_m=s_final, s_interior_m=s_int,
                boundary_share=(s_final - s_int) / s_final,
                iterations=mid["iterations"], band_factor_tables=float(n_t),
                band_factor_ratios=float(n_b))


def quadrature_band(mid, pairs) -> np.ndarray:
    """(2, ...) lower and upper band about ``mid``: the deviations of each independent source's (lower, upper)
    pair of runs from ``mid`` added in quadrature, below and above ``mid`` separately."""
    mid = np.asarray(mid, float)
    lo2, hi2 = np.zeros_like(mid), np.zeros_like(mid)
    for a, b in pairs:
        d = np.stack([np.asarray(a, float) - mid, np.asarray(b, float) - mid])
        lo2 += np.minimum(d.min(axis=0), 0.0) ** 2
        hi2 += np.maximum(d.max(axis=0), 0.0) ** 2
    return np.stack([mid - np.sqrt(lo2), mid + np.sqrt(hi2)])


def _serial(fn, tasks):
    return [fn(**t) for t in tasks]


def _ratio_shift(r: float, sd: float, n: float) -> float:
    """A platen ratio moved by ``n`` spreads in compliance (``1/r -/+ n sd / r^2``, the delta method): the
    settlement is linear in the layer's compliance, and the soft side stays positive (the stiff side is capped at
    1e3, a rigid layer)."""
    c = 1.0 / r - n * sd / (r * r)
    return 1e3 if c <= 1e-3 else 1.0 / c


def prediction_run(layers, height_m, load_pa, times, edges, profile_times, options) -> dict:
    """One continuum column (``continuum.consolidate_column``) reduced to what the comparison reads: settlement
    at ``times``, slab-mean pressures of the slabs between ``edges`` at ``profile_times`` (among ``times``), the
    Picard iterations per step.  Top-level: picklable for a process pool."""
    from continuum.nonlinear_column import consolidate_column

    res = consolidate_column(layers, height_m, load_pa, times, **options)
    it = np.asarray(res.times, float)
    at_prof = np.searchsorted(it, np.asarray(profile_times, float))
    return dict(time_s=it, settlement_m=np.asarray(res.settlement, float),
                pressure_pa=np.asarray(res.slab_mean_pressure(edges), float)[at_prof],
                iterations=np.asarray(res.iterations, float))


def prediction_factor(seeds: int, level: float = 0.95) -> float:
    """Student-t factor of a two-sided ``level`` prediction interval for one new sample from ``seeds`` samples
    (mean -/+ factor x sample sd): ``t_{(1+level)/2, seeds-1} sqrt(1 + 1/seeds)``; 0 for one seed."""
    from scipy.stats import t as student_t

    m = int(seeds)
    if m < 2:
        return 0.0
    return float(student_t.ppf(0.5 * (1.0 + level), m - 1) * math.sqrt(1.0 + 1.0 / m))


def _final_settlement(table, boundary, H, load_pa, base_pa, peak_pa) -> float:
    """The drained settlement of the layered column: sum over layers of t_i * strain(base -> base + q)."""
    s = 0.0
    for z0, z1, tab in column_layers(table, H, boundary["thickness_m"], boundary["r_bottom"], boundary["r_top"]):
        s += (z1 - z0) * float(tab.strain_between(np.array([base_pa]), np.array([base_pa + load_pa]),
                                                  np.array([peak_pa]))[0])
    return s
