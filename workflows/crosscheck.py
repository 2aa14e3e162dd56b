"""Cross-scale checks: the grain-scale and the continuum consolidation of the same column on common times.

Pure functions over arrays (no I/O), used by the ``multiscale`` / ``crosscheck`` jobs and their tests.

Settlement: the continuum settlement history ``s_c(t)`` is interpolated (linearly in t) onto the
grain-scale record times ``t_g``; the error is

    e_s = max_{t_g : Tv(t_g) >= Tv_min} |s_g(t_g) - s_c(t_g)| / s_final,       Tv = c t / H^2,  Tv_min = 0.02

with ``s_final`` the final (drained) settlement of the continuum column, ``q sum_i h_i / (lambda_i + 2 G_i)``
(plane strain; exact for a laterally confined column).  Pore pressure: the grain-scale pressure binned over the
column height (area-weighted pore pressures per horizontal slab) at several times, against the continuum pressure
at the slab centres at the same times:

    e_p = max_{times, slabs} |p_g - p_c| / q.

Both pass when ``e <= tolerance`` (2 %); :class:`CrossCheck` carries that comparison (``"<="``) for the record
``/checks/<name>``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CrossCheck", "settlement_error", "pressure_error", "common_times", "interp_history"]

DEFAULT_TOLERANCE = 0.02
TV_MIN = 0.02


@dataclass
class CrossCheck:
    """One comparison: the error, the tolerance it is held to, the verdict and the per-point differences."""
    name: str
    value: float
    tolerance: float
    passed: bool
    difference: np.ndarray        # signed differences (grain - continuum), normalised
    selected: np.ndarray          # bool mask of the points that enter the max
    detail: str = ""
    comparison: str = "<="        # passed = value <= tolerance (workflows.results.ResultsStore.check)


def _as1(x, name):
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected a non-empty finite array; got {a.size} values "
                         f"({np.count_nonzero(~np.isfinite(a))} not finite)")
    return a


def interp_history(t_from, y_from, t_to):
    """``y_from(t_from)`` interpolated linearly onto ``t_to``; times outside the range raise ValueError."""
    t_from = _as1(t_from, "t_from")
    y_from = _as1(y_from, "y_from")
    t_to = _as1(t_to, "t_to")
    if np.any(np.diff(t_from) <= 0):
        raise ValueError("t_from: expected strictly increasing times (s)")
    span = max(abs(t_from[-1]), 1e-300)
    if t_to.min() < t_from[0] - 1e-9 * span or t_to.max() > t_from[-1] * (1 + 1e-9):
        raise ValueError(f"t_to = [{t_to.min():.4g}, {t_to.max():.4g}] s: expected within the history's "
                         f"[{t_from[0]:.4g}, {t_from[-1]:.4g}] s")
    return np.interp(t_to, t_from, y_from)


def common_times(t_a, t_b):
    """The times of ``t_a`` that lie inside the span of ``t_b`` (where both histories are defined)."""
    t_a = _as1(t_a, "t_a")
    t_b = _as1(t_b, "t_b")
    return t_a[(t_a >= t_b.min()) & (t_a <= t_b.max())]


def settlement_error(t_grain, s_grain, t_cont, s_cont, s_final, c, H, *, tv_min=TV_MIN,
                     tolerance=DEFAULT_TOLERANCE) -> CrossCheck:
    """max |s_g - s_c| / s_final over the grain-scale times with Tv = c t / H^2 >= tv_min (see module doc).

    t_*: times (s); s_*: settlements (m, positive down); s_final (m) > 0; c (m^2/s) > 0; H (m) > 0 drainage length.
    """
    t_grain = _as1(t_grain, "t_grain")
    s_grain = _as1(s_grain, "s_grain")
    if t_grain.shape != s_grain.shape:
        raise ValueError(f"s_grain: {s_grain.size} values for {t_grain.size} times; expected equal")
    for name, v in (("s_final", s_final), ("c", c), ("H", H)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} = {v!r}: expected a finite value > 0")
    inside = (t_grain >= np.min(t_cont)) & (t_grain <= np.max(t_cont) * (1 + 1e-9))
    sc = np.full_like(t_grain, np.nan)
    sc[inside] = interp_history(t_cont, s_cont, t_grain[inside])
    Tv = c * t_grain / H ** 2
    sel = inside & (Tv >= tv_min)
    diff = np.where(inside, (s_grain - np.nan_to_num(sc)) / s_final, 0.0)
    if not sel.any():
        raise ValueError(f"no grain-scale time with Tv >= {tv_min} inside the continuum history: the run is "
                         f"too short (last Tv = {Tv.max():.3g})")
    value = float(np.max(np.abs(diff[sel])))
    return CrossCheck("crosscheck_settlement", value, float(tolerance), value <= tolerance, diff, sel,
                      f"max |s_grain - s_continuum| / s_final over {int(sel.sum())} times with Tv >= {tv_min}; "
                      f"s_final = {s_final:.4g} m")


def pressure_error(p_grain, p_cont, load, *, tolerance=DEFAULT_TOLERANCE) -> CrossCheck:
    """max |p_g - p_c| / q over matching (times, slabs) arrays of pore pressure (Pa); slabs where the grain
    scale has no pore (NaN) are left out."""
    pg = np.asarray(p_grain, dtype=float)
    pc = np.asarray(p_cont, dtype=float)
    if pg.shape != pc.shape or pg.size == 0:
        raise ValueError(f"p_grain {pg.shape} and p_cont {pc.shape}: expected equal, non-empty shapes")
    if not (np.isfinite(load) and load > 0):
        raise ValueError(f"load = {load!r}: expected a finite load > 0 Pa")
    if not np.all(np.isfinite(pc)):
        raise ValueError("p_cont: expected finite continuum pressures")
    sel = np.isfinite(pg)
    if not sel.any():
        raise ValueError("p_grain: no finite grain-scale pressure to compare")
    diff = np.where(sel, (np.nan_to_num(pg) - pc) / load, 0.0)
    value = float(np.max(np.abs(diff[sel])))
    return CrossCheck("crosscheck_pressure", value, float(tolerance), value <= tolerance, diff, sel,
                      f"max |p_grain - p_continuum| / q over {pg.shape[0]} times x {pg.shape[-1]} slabs; "
                      f"q = {load:.4g} Pa")
