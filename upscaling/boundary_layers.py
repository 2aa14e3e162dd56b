r"""Boundary layers of a loaded column: the compliance of the grains next to its platens, measured on packings of
their own (never on the column a prediction is compared with).

A periodic cell sees no platen; a column does.  The grains that touch a flat rigid platen cannot interlock with it
as they do with each other, so the first few grain layers under a loaded platen, and above a fixed base, are
softer than the interior although their porosity is no higher.  This module measures that softening on laterally
periodic columns (``grainscale.periodic_column``) of the same sediment, prepared the same way:

1. a dry load step ``q`` on the top platen (dead load, relaxed to rest), every grain's vertical displacement
   ``u_y`` recorded;
2. the displacement field fitted by least squares with a continuous piecewise-linear function on the layer edges
   ``0 < t_b < H - t_t < H`` (hat functions; the platens' values are known: 0 at the base and the measured
   settlement at the top) -- exact for a piecewise-linear field and robust to single rattlers;
3. the oedometric modulus of each layer ``E_i = q / eps_i``, ``eps_i = -(u_{i+1} - u_i) / (z_{i+1} - z_i)``, and the
   boundary ratios ``r_bottom = E_bottom / E_interior`` and ``r_top = E_top / E_interior``.

The layer thickness is given in mean grain diameters (the boundary layer is a grain-scale feature: it does not
grow with the column).  The ratios, with their spread over seeds, go to the continuum as layers of the interior
table scaled by ``r`` (``upscaling.handover``).  Their series sum reproduces the measured settlement exactly.
"""
from __future__ import annotations

import logging
import math
from typing import Callable, Sequence

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["piecewise_layer_moduli", "column_state", "platen_layer_test", "boundary_layer_sample", "summarize_boundary_layers"]


def piecewise_layer_moduli(y, uy, edges, settlement, load_pa) -> np.ndarray:
    """Oedometric moduli (Pa) of the layers between ``edges`` (m, increasing from the fixed base 0 to the top
    platen) from a drained load step ``load_pa``: ``y`` the grains' heights above the base before the step,
    ``uy`` their vertical displacements (m), ``settlement`` the top platen's (m, downward positive)."""
    y = np.asarray(y, float)
    uy = np.asarray(uy, float)
    e = np.asarray(edges, float)
    if e.ndim != 1 or e.size < 2 or np.any(np.diff(e) <= 0):
        raise ValueError(f"edges = {e.tolist()} m: expected increasing layer edges from the base to the top")
    n = e.size - 1
    u = np.zeros(n + 1)
    u[-1] = -float(settlement)
    if n > 1:
        # hat function of edge j: 1 at e[j], 0 at e[j-1] and e[j+1], linear between
        N = np.zeros((y.size, n + 1))
        for j in range(n + 1):
            if j > 0:
                m = (y >= e[j - 1]) & (y <= e[j])
                N[m, j] = (y[m] - e[j - 1]) / (e[j] - e[j - 1])
            if j < n:
                m = (y >= e[j]) & (y <= e[j + 1])
                N[m, j] = (e[j + 1] - y[m]) / (e[j + 1] - e[j])
        counts = (N[:, 1:-1] > 0.25).sum(axis=0)
        if np.any(counts < 3):
            raise ValueError(f"boundary layers: fewer than 3 grains near a layer edge (edges {e.tolist()} m); "
                             f"expected thicker layers")
        rhs = uy - N[:, -1] * u[-1]
        u[1:-1] = np.linalg.lstsq(N[:, 1:-1], rhs, rcond=None)[0]
    strain = -np.diff(u) / np.diff(e)
    if np.any(strain <= 0):
        raise ValueError(f"boundary layers: a layer did not compress in the dry load step (strains "
                         f"{np.array2string(strain, precision=3)}); expected thicker layers or a larger load")
    return float(load_pa) / strain


def column_state(sim) -> dict:
    """Solid fraction (grain area / column area) and K0 = sigma_xx / sigma_yy (Love-Weber, contacts) of a column at
    rest: the state a periodic RVE of the same preparation is checked against."""
    from grainscale.stress import love_weber

    pl = sim.effects[0]
    solid = float(np.sum(np.pi * sim.grains.radius ** 2)) / (float(pl.height) * float(pl.width))
    sig = love_weber(sim)
    return {"solid_fraction": solid, "k0": float(sig[0, 0] / sig[1, 1])}


def platen_layer_test(sim, load_pa: float, thickness_m: float) -> dict:
    """The dry load step of a copy of the column ``sim`` (``grainscale.periodic_column``, at rest under its base
    load) and the moduli of its bottom, interior and top layers of thickness ``thickness_m`` (module doc)."""
    from grainscale.periodic_column import copy_column, relax

    if not (load_pa > 0):
        raise ValueError(f"[blind] load_pa = {load_pa} Pa; expected > 0 Pa")
    c = copy_column(sim)
    pl = c.effects[0]
    H = float(pl.height)
    t = float(thickness_m)
    if not (0 < t < H / 3):
        raise ValueError(f"[blind] boundary_layer_diameters: a layer of {t:.4g} m in a column of {H:.4g} m; "
                         f"expected a layer thinner than a third of the column")
    yb, y0 = float(pl.y[0]), float(pl.y[1])
    state = column_state(c)
    z0 = c.grains.pos[:, 1] - yb
    uy0 = c.grains.pos[:, 1].copy()
    pl.load_pa += float(load_pa)
    relax(c)
    s = y0 - float(pl.y[1])
    E = piecewise_layer_moduli(z0, c.grains.pos[:, 1] - uy0, [0.0, t, H - t, H], s, load_pa)
    return dict(E_bottom_pa=float(E[0]), E_interior_pa=float(E[1]), E_top_pa=float(E[2]),
                r_bottom=float(E[0] / E[1]), r_top=float(E[2] / E[1]), E_column_pa=float(load_pa * H / s),
                height_m=H, thickness_m=t, settlement_m=float(s), **state)


def boundary_layer_sample(column: dict, seed: int, base_pa: float, peak_pa: float, load_pa: float,
                          thickness_diameters: float) -> dict:
    """One seed (top-level, plain data: picklable for a process pool or Dask): a laterally periodic column of
    ``column`` (the keyword arguments of ``grainscale.periodic_column.column_packing``), compacted to ``base_pa``,
    preloaded to ``peak_pa`` and unloaded (``overconsolidate``), then :func:`platen_layer_test`."""
    from grainscale.periodic_column import column_packing, overconsolidate

    sim = column_packing(**dict(column, compaction_stress_pa=base_pa), seed=int(seed))
    overconsolidate(sim, base_pa, peak_pa)
    d = 2.0 * float(sim.grains.radius.mean())
    out = platen_layer_test(sim, load_pa, thickness_diameters * d)
    out["seed"] = int(seed)
    return out


def summarize_boundary_layers(samples: Sequence[dict]) -> dict:
    """Mean and sample std (ddof = 1; NaN for one seed) of the ratios and moduli over seeds."""
    if not samples:
        raise ValueError("summarize_boundary_layers: no samples")
    out = {"n_seeds": len(samples), "seeds": [int(s["seed"]) for s in samples]}
    for key in ("r_bottom", "r_top", "E_bottom_pa", "E_interior_pa", "E_top_pa", "E_column_pa", "thickness_m",
                "solid_fraction", "k0"):
        v = np.array([s[key] for s in samples], float)
        out[key] = float(v.mean())
        out[key + "_std"] = float(v.std(ddof=1)) if v.size > 1 else math.nan
    return out


def run_boundary_layers(seeds: Sequence[int], runner: Callable | None = None, **common) -> list[dict]:
    """:func:`boundary_layer_sample` over ``seeds`` through ``runner(fn, tasks)`` (default: serial)."""
    tasks = [dict(common, seed=int(s)) for s in seeds]
    if runner is None:
        return [boundary_layer_sample(**t) for t in tasks]
    return list(runner(boundary_layer_sample, tasks))
