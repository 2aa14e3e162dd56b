"""Oedometric column of stress-table materials: geostatic start under buoyant self-weight, then a surface load.

Geometry: a laterally confined column 0 <= z <= H (z up, base fixed, frictionless side walls, drained top, or
drained top and base), one table or layers ``[(z0, z1, table), ...]`` (bottom up, covering [0, H]).

Initial (geostatic) state (Terzaghi 1943; Lambe & Whitman 1969 ch. 8): the buoyant unit weight
gamma'(sigma') = (1 - phi(sigma')) (rho_s - rho_w) g, with the table's porosity at the current stress, gives

    d sigma'_v0 / dz = -gamma'(sigma'_v0),   sigma'_v0(H) = surcharge,

integrated from the top down (RK45, rtol 1e-10; exact for constant porosity: sigma'_v0 = surcharge +
gamma' (H - z)), with the excess pore pressure 0 (hydrostatic); the lateral stress K0 sigma'_v0 it implies does
not enter the incremental law and is not computed.  The initial state balances the self-weight and
the surcharge, so the solver (:mod:`continuum.nonlinear`) works with the excess fields: u from the geostatic
state, p the excess over hydrostatic, and the surface load (a number or a function of t, compressive positive)
applied at t = 0+.  sigma'_max,0 = the table's preconsolidation stress or OCR unless given.

Outputs (:class:`ColumnResult`): settlement(t) (downward positive), the excess pressure along the column p(z, t)
(vertices of the side x = 0), sigma'_v(z, t) and sigma'_max(z, t) per cell row (means over the row's integration
points), the Picard iteration counts and residuals per step, and slab means of p (exact for the P1 field).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from continuum import meshes
from continuum.boundary import Displacement, Drained, Traction
from continuum.errors import MaterialError
from continuum.nonlinear import NonlinearSolution, TableProblem, solve_nonlinear
from continuum.tables import StressTable

log = logging.getLogger(__name__)

__all__ = ["consolidate_column", "ColumnResult", "geostatic_stress"]

G_EARTH = 9.81


@dataclass
class ColumnResult:
    """Column histories at ``times``: ``settlement`` (nt,) [m, downward positive], ``z_nodes`` (nz,) and
    ``pressure`` (nt, nz) [Pa, excess], ``z_cells`` (nr,) and ``sigma_v`` / ``sigma_max`` (nt, nr) [Pa],
    ``sigma_v0`` (nr,), per step ``step_times``, ``iterations`` and ``residuals``; ``solution`` holds the full
    fields."""

    times: np.ndarray
    settlement: np.ndarray
    z_nodes: np.ndarray
    pressure: np.ndarray
    z_cells: np.ndarray
    sigma_v: np.ndarray
    sigma_max: np.ndarray
    sigma_v0: np.ndarray
    step_times: np.ndarray
    iterations: np.ndarray
    residuals: list
    stats: dict = field(default_factory=dict)
    solution: NonlinearSolution | None = field(default=None, repr=False)

    def slab_mean_pressure(self, edges) -> np.ndarray:
        """Mean excess pressure over the slabs between ``edges`` (m, increasing) at every output: (nt, nslabs);
        exact for the piecewise-linear pressure along the column."""
        edges = np.asarray(edges, float)
        if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
            raise ValueError(f"edges = {edges!r}: expected increasing slab edges (m)")
        zs = np.union1d(self.z_nodes, edges)
        zs = zs[(zs >= edges[0]) & (zs <= edges[-1])]
        out = np.empty((len(self.times), len(edges) - 1))
        for i, p in enumerate(self.pressure):
            pz = np.interp(zs, self.z_nodes, p)
            cum = np.concatenate([[0.0], np.cumsum(0.5 * (pz[1:] + pz[:-1]) * np.diff(zs))])
            ce = np.interp(edges, zs, cum)
            out[i] = np.diff(ce) / np.diff(edges)
        return out


def _layers(table, height):
    if isinstance(table, StressTable):
        return [(0.0, float(height), table)]
    lay = sorted([(float(a), float(b), t) for a, b, t in table], key=lambda x: x[0])
    z = 0.0
    for i, (a, b, t) in enumerate(lay):
        if not isinstance(t, StressTable):
            raise MaterialError(f"layers[{i}] table = {t!r}: expected a continuum.StressTable")
        if abs(a - z) > 1e-9 * height or not b > a:
            raise MaterialError(f"layers[{i}] = ({a}, {b}): expected contiguous layers (z0 < z1, m) from 0 to "
                                f"height_m = {height} m, bottom up; the previous layer ends at {z} m")
        z = b
    if abs(z - height) > 1e-9 * height:
        raise MaterialError(f"layers end at z = {z} m: expected them to cover [0, height_m = {height}] m")
    return lay


def geostatic_stress(layers, height, surcharge_pa=0.0, grain_density_kg_m3=2650.0, fluid_density_kg_m3=1000.0,
                     gravity_m_s2=G_EARTH, self_weight=True, initial_max=None):
    """sigma'_v0(z) [Pa] (a vectorised callable) of the layers [(z0, z1, table)] under the buoyant self-weight
    (1 - phi(sigma')) (rho_s - rho_w) g and the surcharge; the porosity branch follows sigma'_max,0 =
    ``initial_max(sigma)`` (default the table's)."""
    if not self_weight:
        return lambda z: np.full(np.shape(z), float(surcharge_pa))
    drho = float(grain_density_kg_m3) - float(fluid_density_kg_m3)
    if not drho > 0:
        raise MaterialError(f"grain_density_kg_m3 = {grain_density_kg_m3!r}: expected > fluid_density_kg_m3 = "
                            f"{fluid_density_kg_m3!r} kg/m^3 (a bed that sinks)")
    pieces, s_top = [], float(surcharge_pa)
    for z0, z1, t in sorted(layers, key=lambda x: -x[1]):          # top layer first
        def rhs(z, s, t=t):
            smax = t.initial_max(s) if initial_max is None else np.maximum(initial_max(s), s)
            phi = t.properties(s, smax)["porosity"]
            return [-(1.0 - phi[0]) * drho * gravity_m_s2]
        sol = solve_ivp(rhs, (z1, z0), [s_top], dense_output=True, rtol=1e-10, atol=1e-6 * max(s_top, 1.0))
        pieces.append((z0, z1, sol.sol))
        s_top = float(sol.y[0, -1])

    def sigma0(z):
        z = np.asarray(z, float)
        out = np.empty(z.shape)
        for z0, z1, f in pieces:
            m = (z >= z0 - 1e-12 * height) & (z <= z1 + 1e-12 * height)
            if np.any(m):
                out[m] = f(np.clip(z[m], z0, z1))[0]
        return out
    return sigma0


def consolidate_column(table, height_m, load_pa, times, *, ny=40, nx=1, width_m=None, self_weight=True,
                       surcharge_pa=0.0, grain_density_kg_m3=2650.0, fluid_density_kg_m3=1000.0,
                       gravity_m_s2=G_EARTH, viscosity_pa_s=None, preconsolidation_pa=None, ocr=None,
                       drainage="top", dt0=None, growth=1.1, dt_max="auto", n_steps=None, scheme="bdf2",
                       rtol=1e-8, max_iterations=300, progress=None) -> ColumnResult:
    """One-dimensional consolidation of a column of stress-table material under a surface load.

    table: a StressTable, or layers [(z0, z1, table), ...] bottom up covering [0, height_m] (each layer gets
    cells in proportion to its thickness, at least 2).  load_pa: compressive surface load [Pa] from t = 0+ (a
    number, or a callable of t [s]).  times: output times [s] (0 = the undrained state).  ny, nx: cells along
    and across the column (width default height_m / ny: square cells).  self_weight: start from the geostatic
    profile of the buoyant self-weight (grain and fluid densities, g) plus ``surcharge_pa``; False: a uniform
    sigma'_v0 = surcharge_pa.  preconsolidation_pa / ocr: the initial sigma'_max = max(sigma'_v0, pc) or
    ocr sigma'_v0 (default: the tables' attributes).  viscosity_pa_s: default the table's or 1e-3.  drainage:
    "top" or "both" (top and base).  Time stepping and ``rtol`` as :func:`continuum.nonlinear.solve_nonlinear`.
    """
    H = float(height_m)
    if not (np.isfinite(H) and H > 0):
        raise MaterialError(f"height_m = {height_m!r}: expected > 0 m")
    if drainage not in ("top", "both"):
        raise ValueError(f"drainage = {drainage!r}: expected 'top' or 'both'")
    lay = _layers(table, H)
    ny = int(ny)
    if len(lay) == 1:
        mesh = meshes.column(H, width=width_m or H / ny, nx=nx, ny=ny)
        tables = {"all": lay[0][2]}
    else:
        nys = [max(2, int(round(ny * (b - a) / H))) for a, b, _ in lay]
        mesh = meshes.layered_bed(width_m or H / ny, [b - a for a, b, _ in lay], nx=nx, ny_per_layer=nys)
        tables = {f"layer{i}": t for i, (_, _, t) in enumerate(lay)}
    if callable(load_pa):
        load = load_pa
        normal = lambda t: -float(load(t))  # noqa: E731
    else:
        q = float(load_pa)
        if not np.isfinite(q):
            raise MaterialError(f"load_pa = {load_pa!r}: expected a finite load (Pa, compressive positive)")
        normal = -q
    bcs = [Displacement("bottom", "all", 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
           Traction("top", normal=normal), Drained("top")]
    if drainage == "both":
        bcs.append(Drained("bottom"))
    if preconsolidation_pa is not None:
        pc = float(preconsolidation_pa)
        init_max = lambda s: np.maximum(s, pc)  # noqa: E731
    elif ocr is not None:
        o = float(ocr)
        if not o >= 1:
            raise MaterialError(f"ocr = {ocr!r}: expected >= 1 (overconsolidation ratio)")
        init_max = lambda s: o * np.asarray(s, float)  # noqa: E731
    else:
        init_max = None
    s0 = geostatic_stress(lay, H, surcharge_pa, grain_density_kg_m3, fluid_density_kg_m3, gravity_m_s2,
                          self_weight, init_max)
    visc = viscosity_pa_s or next((t.viscosity_pa_s for _, _, t in lay if t.viscosity_pa_s), None) or 1e-3
    problem = TableProblem(mesh, tables, bcs, initial_stress=s0,
                           initial_max=None if init_max is None else (lambda z: init_max(s0(z))),
                           viscosity_pa_s=visc)
    sol = solve_nonlinear(problem, times, scheme=scheme, dt0=dt0, growth=growth, n_steps=n_steps, dt_max=dt_max,
                          rtol=rtol, max_iterations=max_iterations, progress=progress)
    return _column_result(sol, mesh, H)


def _column_result(sol: NonlinearSolution, mesh, H) -> ColumnResult:
    pts = sol.points
    top = np.isclose(pts[:, 1], H, rtol=0, atol=1e-9 * H)
    settle = -sol.displacement[:, top, 1].mean(axis=1)
    side = np.isclose(pts[:, 0], pts[:, 0].min(), rtol=0, atol=1e-9 * H)
    order = np.argsort(pts[side, 1])
    z_nodes = pts[side, 1][order]
    pressure = sol.pressure[:, side][:, order]
    zc = mesh.mesh.p[1, mesh.mesh.t].mean(axis=0)
    rows = np.unique(np.round(mesh.mesh.p[1], 12))
    ri = np.clip(np.searchsorted(rows, zc) - 1, 0, len(rows) - 2)
    cnt = np.bincount(ri, minlength=len(rows) - 1)

    def rowmean(a):
        return np.stack([np.bincount(ri, weights=r, minlength=len(cnt)) / np.maximum(cnt, 1) for r in a])
    return ColumnResult(times=sol.times, settlement=settle, z_nodes=z_nodes, pressure=pressure,
                        z_cells=0.5 * (rows[1:] + rows[:-1]), sigma_v=rowmean(sol.sigma_v),
                        sigma_max=rowmean(sol.sigma_max), sigma_v0=rowmean(sol.sigma_v0[None])[0],
                        step_times=sol.step_times, iterations=sol.iterations, residuals=sol.residuals,
                        stats=sol.stats, solution=sol)
