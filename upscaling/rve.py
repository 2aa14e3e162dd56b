r"""Representative-volume (RVE) tests on a DEM packing in a periodic cell -> K, G, Ku, B, Ks (alpha), M, k.

The RVEs themselves (settings, periodic packings, clones, relaxation) come from :mod:`upscaling.rve_setup`
and are re-exported here.  Every test starts from the same relaxed state (a clone of the prepared simulation),
applies a homogeneous strain or a fluid load in small increments, relaxes to static equilibrium after each increment (PFC local
damping until the unbalanced-force ratio is below ``relax_tol``), and records the cell's average stress
(Love-Weber of the contacts plus the fluid's part, ``sim.cell_stress_extra``; compression positive) and the mean
pore pressure.  The fitted value is the least-squares slope through the start point.  Each test runs at two
amplitudes (``amplitudes``); when their fitted values differ by more than ``linear_tol`` (5 %) the result carries
a warning (not in the linear regime) that the job writes into results.h5.

Strains are imposed through the cell matrix: over ``ramp_steps`` steps ``hdot = D h0`` with ``D = dE / T``, so
``h = (I + dE) h0`` exactly at the end; grains follow the affine field and relax their fluctuations.

Tests (2D, per unit thickness, plane strain; ``sigma_m = (sigma_xx + sigma_yy)/2``, ``eps_v = -dA/A0``, both
compression positive):

* drained isotropic compression:   ``K = d sigma_m / d eps_v`` (dry packing = drained for rigid grains)
* drained shear (pure shear, ``eps_xx = +a``, ``eps_yy = -a``): ``G = -(d sigma_xx - d sigma_yy)/(2 (eps_xx -
  eps_yy))`` (compression-positive sigma; ``sigma = lambda tr eps I + 2 G eps`` in tension-positive form)
* undrained isotropic compression (sealed cell with pore fluid): ``Ku = d sigma_m / d eps_v``,
  ``B = dp / d sigma_m``
* unjacketed loading: confining stress and pore pressure raised together by ``dp`` (the fluid held at the
  reservoir pressure, i.e. drained), cell servo on the total stress: ``1/Ks = d eps_v / dp``,
  ``alpha = 1 - K/Ks`` (Wang 2000, sec. 2.5)
* isochoric fluid injection (cell fixed): a fluid volume ``dVf`` (per unit thickness) injected into a subset of
  pores and left to equilibrate: ``M = dp / dzeta``, ``zeta = dVf / A`` (Wang 2000, eq. 2.41), and the total
  stress change per unit pressure at fixed strain, which is ``alpha``
* steady Darcy flow in x and y on the pore network of the current packing: the 2x2 permeability
  (``upscaling.permeability``; periodic, no inlet/outlet faces)

Rigid grains with the chord-rule fluid force (EQUATIONS.md): ``alpha = 1``, ``M = Kf/phi``,
``Ku = K + Kf/phi``, ``B = (Kf/phi)/Ku``, with ``phi`` the pore area of the network over the cell area.
Soft contacts make the grains overlap (overlap ~ p/kn of a diameter); a compression then shrinks the cell by
more than the pore space (the overlap lenses grow), so the undrained pore pressure falls short of the
rigid-grain value by O(sqrt(p/kn)): measured 13 % at kn/p = 100 and 0.8-1.1 % at kn/p = 1e4, the default
regime (``RVESettings.kn`` = 1e9 Pa for p = 1e5 Pa).  The stress side (chord rule) keeps alpha = 1 exactly.

Static fluid tests use a viscosity that equilibrates the pressure within a few tens of steps
(:func:`quasi_static_viscosity`): the static parameters do not depend on it.  The strain amplitudes are ~1 % of
the overlap ratio p/kn (1e-6, 2e-6 by default): frictional contacts of such packings start sliding at
strains of ~10 % of the overlap ratio (G then differs by 15-25 % between 1e-5 and 2e-5).

References: Wang 2000, *Theory of Linear Poroelasticity*, ch. 2; Catalano, Chareyre & Barthelemy 2014
(DEM-PFV Biot coefficients); Kruyt & Rothenburg 1998 (periodic DEM moduli); PFC2D manual (servo, damping).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from grainscale.contacts import ContactModel
from grainscale.integrate import LocalDamping
from grainscale.simulation import Simulation
from grainscale.state import Grains

from .rve_setup import (RVESettings, _ramp, cell_stress, clone, hex_packing_rve, load_rve,  # noqa: F401
                        pore_porosity, random_periodic_packing, relax, save_rve)

log = logging.getLogger(__name__)

__all__ = ["RVESettings", "RVETestResult", "hex_packing_rve", "random_periodic_packing", "clone", "relax",
           "cell_stress", "drained_compression", "drained_shear", "undrained_compression", "unjacketed",
           "isochoric_injection", "darcy_permeability", "pore_porosity", "quasi_static_viscosity", "TESTS",
           "run_suite", "save_rve", "load_rve", "walled_drained_compression"]

@dataclass
class RVETestResult:
    """One RVE test: the fitted ``value`` of ``parameter`` (at the smallest amplitude), the values at each
    amplitude, the measured curves (name -> array; one row per recorded state), the linearity flag, a warning
    text (empty when fine), the DEM steps taken and the wall time."""
    name: str
    parameter: str
    value: float
    values: list = field(default_factory=list)
    amplitudes: list = field(default_factory=list)
    curves: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    linear: bool = True
    warning: str = ""
    steps: int = 0
    wall_s: float = 0.0

    @property
    def spread(self) -> float:
        """Relative difference of the values at the two amplitudes (0 with one amplitude)."""
        v = [x for x in self.values if np.isfinite(x)]
        if len(v) < 2 or v[0] == 0:
            return 0.0
        return float(abs(v[-1] - v[0]) / abs(v[0]))


def _fit_slope(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y - y0 against x - x0 through the first point."""
    dx = x[1:] - x[0]
    dy = y[1:] - y[0]
    den = float(dx @ dx)
    return float(dx @ dy) / den if den > 0 else float("nan")


def _finish(name, parameter, values, amps, curves, settings, steps, t0, extra=None) -> RVETestResult:
    res = RVETestResult(name=name, parameter=parameter, value=float(values[0]), values=[float(v) for v in values],
                        amplitudes=list(amps), curves=curves, extra=extra or {}, steps=steps,
                        wall_s=time.perf_counter() - t0)
    if len(values) > 1 and res.spread > settings.linear_tol:
        res.linear = False
        res.warning = (f"{name}: {parameter} differs by {100 * res.spread:.1f} % between strain amplitudes "
                       f"{amps[0]:.2g} and {amps[-1]:.2g} (> {100 * settings.linear_tol:.0f} %): not in the linear "
                       f"regime; use smaller amplitudes or a higher confining stress")
        log.warning(res.warning)
    return res


def _strain_test(sim, settings, dE_unit, measure, effects_factory=None):
    """One clone, loaded along ``a * dE_unit`` through the amplitudes in increasing order (``n_points``
    increments between successive amplitudes), relaxed after each increment.  Returns (rows, index of the row of
    each amplitude, steps)."""
    s = clone(sim, effects=effects_factory() if effects_factory else ())
    steps, _ = relax(s, settings.relax_tol, settings.relax_chunk, settings.relax_max_steps)
    h0 = s.boundary.h.copy()
    rows = [measure(s, h0)]
    at = []
    prev = 0.0
    for a in sorted(settings.amplitudes):
        for _ in range(settings.n_points):
            _ramp(s, (a - prev) / settings.n_points * dE_unit, settings.ramp_steps)
            n, _ = relax(s, settings.relax_tol, settings.relax_chunk, settings.relax_max_steps)
            steps += n + settings.ramp_steps
            rows.append(measure(s, h0))
        prev = a
        at.append(len(rows) - 1)
    return np.array(rows), at, steps


def _secants(x, y, at):
    """Least-squares slopes through the start point of the rows up to each amplitude."""
    return [_fit_slope(x[: i + 1], y[: i + 1]) for i in at]


def _mech_row(s, h0, fluid=None):
    A0 = float(np.linalg.det(h0))
    F = s.boundary.h @ np.linalg.inv(h0)
    sig = cell_stress(s)
    p = fluid.mean_pressure() if fluid is not None else 0.0
    return [-(s.boundary.area - A0) / A0, F[0, 0] - 1.0, F[1, 1] - 1.0, sig[0, 0], sig[1, 1], sig[0, 1],
            0.5 * (sig[0, 0] + sig[1, 1]), p]


_COLS = "eps_v, eps_xx, eps_yy, sigma_xx_pa, sigma_yy_pa, sigma_xy_pa, sigma_m_pa, pressure_pa"


# ------------------------------------------------------------------------------------------------ tests
def drained_compression(sim: Simulation, settings: RVESettings | None = None) -> RVETestResult:
    """Drained isotropic compression: K (= K2D, Pa).  Curves: rows of ``_COLS`` per amplitude."""
    settings = settings or RVESettings()
    t0 = time.perf_counter()
    rows, at, steps = _strain_test(sim, settings, -np.eye(2), _mech_row)
    vals = _secants(rows[:, 0], rows[:, 6], at)
    curves = {"curve": rows}
    return _finish("drained_compression", "K", vals, settings.amplitudes, curves, settings, steps, t0,
                   {"columns": _COLS})


def drained_shear(sim: Simulation, settings: RVESettings | None = None) -> RVETestResult:
    """Drained pure shear (extension in x, compression in y): G (Pa), ``G = tau / gamma`` with
    ``tau = -(sigma_xx - sigma_yy)/2`` (compression-positive sigma) and ``gamma = eps_xx - eps_yy``.

    (A central difference over both shear senses was tried: it does not reduce the amplitude dependence, which
    comes from contacts that slide, not from an even-order elastic term.)"""
    settings = settings or RVESettings()
    t0 = time.perf_counter()
    rows, at, steps = _strain_test(sim, settings, np.diag([1.0, -1.0]), _mech_row)
    vals = _secants(rows[:, 1] - rows[:, 2], -(rows[:, 3] - rows[:, 4]) / 2.0, at)
    curves = {"curve": rows}
    return _finish("drained_shear", "G", vals, settings.amplitudes, curves, settings, steps, t0,
                   {"columns": _COLS})


def quasi_static_viscosity(sim: Simulation, bulk_modulus: float, diffusion_steps: float = 20.0,
                           residual_aperture: float | None = None, pressure_every: int = 5) -> float:
    """A viscosity (Pa s) that equilibrates the pore pressure in about ``diffusion_steps`` DEM steps.

    K, Ku, B, M and alpha are static (drained or undrained limits) and do not depend on the viscosity; the
    RVE tests use this one so that every recorded state is pressure-equilibrated, and a local pressure
    difference never stiffens the explicit DEM beyond its step.  Two time scales are bounded: the hydraulic
    diffusion across the cell, ``L^2 mu / (k M)`` (``M = Kf/phi``, ``k`` the network's smallest principal
    permeability), and the exchange time of each pore with its neighbours, ``V_i / (Kf sum_j C_ij)`` (pores
    closed by touching grains exchange only through the residual apertures).  The permeability test uses the
    fluid's real viscosity.
    """
    from .permeability import network_from_packing, periodic_permeability

    g = sim.grains
    w0 = 1e-3 * float(g.radius.mean()) if residual_aperture is None else float(residual_aperture)
    graph = network_from_packing(g.pos, g.radius, sim.boundary.h, 1.0, w0)
    k = periodic_permeability(graph)
    phi = float(graph.pore_volume.sum() / graph.area)
    kmin = float(np.linalg.eigvalsh(k).min())
    M = bulk_modulus / phi
    T = diffusion_steps * sim.dt
    mu_global = T * kmin * M / float(sim.boundary.area)
    csum = np.zeros(graph.n_pores)
    np.add.at(csum, graph.conns[:, 0], graph.conductance)
    np.add.at(csum, graph.conns[:, 1], graph.conductance)
    V = np.maximum(graph.pore_volume, 1e-300)
    mu_local = max(T, 2 * pressure_every * sim.dt) * bulk_modulus * float((csum / V).min())
    return min(mu_global, mu_local)


# static tests: the pressure solve every few steps and conductances/validity rarely (their results do not depend
# on the transient); a caller's fluid_kw overrides these
QUASI_STATIC_FLUID = {"pressure_every": 5, "conductance_every": 20, "check_every": 100}


def _quasi_static_kw(sim, fluid_kw: dict) -> dict:
    kw = dict(QUASI_STATIC_FLUID)
    kw.update(fluid_kw)
    if kw.get("viscosity") in (None, "quasi-static"):
        kw["viscosity"] = quasi_static_viscosity(sim, kw.get("bulk_modulus", 2.2e9),
                                                 residual_aperture=kw.get("residual_aperture"),
                                                 pressure_every=kw.get("pressure_every", 1))
    return kw


def _fluid_factory(fluid_kw: dict):
    from grainscale.fluid_effect import FluidEffect

    kw = dict(fluid_kw)
    return lambda: [FluidEffect(**kw)]


def undrained_compression(sim: Simulation, fluid_kw: dict, settings: RVESettings | None = None) -> RVETestResult:
    """Undrained (sealed) isotropic compression with pore fluid: Ku (Pa); ``extra["B"]`` per amplitude."""
    settings = settings or RVESettings()
    t0 = time.perf_counter()
    fac = _fluid_factory(_quasi_static_kw(sim, fluid_kw))
    rows, at, steps = _strain_test(sim, settings, -np.eye(2), lambda s, h0: _mech_row(s, h0, s.effects[0]), fac)
    ku = _secants(rows[:, 0], rows[:, 6], at)
    B = _secants(rows[:, 6], rows[:, 7], at)
    curves = {"curve": rows}
    res = _finish("undrained_compression", "Ku", ku, settings.amplitudes, curves, settings, steps, t0,
                  {"columns": _COLS, "B": B})
    if len(B) > 1 and abs(B[-1] - B[0]) > settings.linear_tol * abs(B[0]):
        res.linear = False
        res.warning += f" B differs by {100 * abs(B[-1] - B[0]) / abs(B[0]):.1f} % between amplitudes."
    return res


class _Reservoir:
    """Holds every pore at ``pressure`` (Pa): a drained sample in a periodic cell (test helper effect).

    Runs after the FluidEffect in ``after_positions`` and resets its pressures and contents; the fluid's
    ``add_forces`` then loads the grains with the reservoir pressure."""
    name = "reservoir"

    def __init__(self, fluid, pressure):
        self.fluid = fluid
        self.pressure = float(pressure)

    def setup(self, sim):
        self.fluid.set_uniform_pressure(self.pressure)

    def after_positions(self, sim, dt):
        self.fluid.set_uniform_pressure(self.pressure)

    def add_forces(self, sim):
        pass

    def state_dict(self):
        return {"pressure": self.pressure}

    def load_state_dict(self, d):
        self.pressure = float(d["pressure"])


def unjacketed(sim: Simulation, fluid_kw: dict, K: float, settings: RVESettings | None = None,
               pressure_pa: float | None = None) -> RVETestResult:
    """Unjacketed loading: confining stress and (drained) pore pressure raised together by ``dp``.

    ``1/Ks = d eps_v / dp`` (value reported: alpha = 1 - K/Ks; ``extra["inv_Ks"]`` per amplitude, 1/Pa).
    The loads are ``dp = amplitude * K`` (the pressure that would give the strain amplitude on the dry frame)
    unless ``pressure_pa`` (for the largest amplitude) is given.  The cell servo holds the total stress.
    """
    from grainscale.fluid_effect import FluidEffect

    settings = settings or RVESettings()
    t0 = time.perf_counter()
    fluid = FluidEffect(**_quasi_static_kw(sim, fluid_kw))
    res = _Reservoir(fluid, 0.0)
    s = clone(sim, effects=[fluid, res])
    steps, _ = relax(s, settings.relax_tol, settings.relax_chunk, settings.relax_max_steps)
    cell = s.boundary
    s0 = cell_stress(s)
    h0 = cell.h.copy()
    rows = [_mech_row(s, h0, fluid)]
    at = []
    cell.stress_control[0, 0] = cell.stress_control[1, 1] = True
    cell.max_strain_rate = 2e-6 / s.dt
    cell.servo_gain = 0.2
    amax = settings.amplitudes[-1]
    prev = 0.0
    for a in settings.amplitudes:
        dp_a = a * K if pressure_pa is None else pressure_pa * a / amax
        for k in range(1, settings.n_points + 1):
            dp = prev + (dp_a - prev) * k / settings.n_points
            res.pressure = dp
            fluid.set_uniform_pressure(dp)
            cell.target_stress[:] = np.diag([s0[0, 0] + dp, s0[1, 1] + dp])
            n, _ = relax(s, settings.relax_tol, settings.relax_chunk, settings.relax_max_steps)
            extra = 0      # and until the servo holds the total stress (1e-3 of the load)
            while extra < settings.relax_max_steps and \
                    abs(0.5 * np.trace(cell_stress(s) - s0) - dp) > 1e-3 * dp:
                s.step(settings.relax_chunk)
                extra += settings.relax_chunk
            steps += n + extra
            rows.append(_mech_row(s, h0, fluid))
        prev = dp_a
        at.append(len(rows) - 1)
    rows = np.array(rows)
    inv_ks = _secants(rows[:, 7], rows[:, 0], at)
    alphas = [1.0 - K * v for v in inv_ks]
    out = _finish("unjacketed", "alpha", alphas, settings.amplitudes, {"curve": rows}, settings, steps, t0,
                  {"columns": _COLS, "inv_Ks": inv_ks})
    # alpha ~ 1: the linearity criterion is on 1 - alpha's absolute change (1 % of alpha)
    if not out.linear and abs(alphas[-1] - alphas[0]) < 0.01:
        out.linear, out.warning = True, ""
    return out


def isochoric_injection(sim: Simulation, fluid_kw: dict, settings: RVESettings | None = None,
                        injected_fraction: float = 1.0, seed: int = 0) -> RVETestResult:
    """Isochoric fluid injection (cell fixed): M (Pa) from ``dp / dzeta``; ``extra["alpha"]`` the total
    stress change per unit pressure at fixed strain, and ``extra["porosity"]`` the network porosity.

    The injected volume up to each amplitude is ``amplitude * A`` (``zeta`` = the strain amplitude), injected at
    a constant rate over ``ramp_steps`` into a random ``injected_fraction`` of the pores (in proportion to their
    areas; 1 = every pore, the default: the fluid then needs no flow to equilibrate), then left to equilibrate
    by flow (pressure spread below 1e-3 of its rise) and mechanically."""
    settings = settings or RVESettings()
    t0 = time.perf_counter()
    fac = _fluid_factory(_quasi_static_kw(sim, fluid_kw))
    rng = np.random.default_rng(seed)
    s = clone(sim, effects=fac())
    fluid = s.effects[0]
    steps, _ = relax(s, settings.relax_tol, settings.relax_chunk, settings.relax_max_steps)
    A = s.boundary.area
    phi = pore_porosity(s, fluid)
    h0 = s.boundary.h.copy()
    v0 = fluid.total_fluid()
    rows = [[0.0] + _mech_row(s, h0, fluid)]
    at = []
    prev = 0.0
    for a in settings.amplitudes:
        for _ in range(settings.n_points):
            npore = fluid.net.n_pores
            sel = rng.random(npore) < injected_fraction if injected_fraction < 1 else np.ones(npore, bool)
            if not sel.any():
                sel[rng.integers(npore)] = True
            rate = (a - prev) / settings.n_points * A / (settings.ramp_steps * s.dt)
            w = fluid.geo.area * sel
            fluid.source[:] = rate * w / w.sum()
            s.step(settings.ramp_steps)
            fluid.source[:] = 0.0
            extra = 0
            while extra < settings.relax_max_steps:
                p = fluid.p
                # the area-weighted mean pressure is exact whatever the spread (fluid content is conserved);
                # the spread only loads the grains: 1e-3 of the rise is enough
                if np.ptp(p) <= 1e-3 * max(abs(float(p.mean())), 1e-12):
                    break
                s.step(settings.relax_chunk)
                extra += settings.relax_chunk
            n, _ = relax(s, settings.relax_tol, settings.relax_chunk, settings.relax_max_steps)
            log.debug("injection: %d steps to equilibrate the pressure, %d to relax", extra, n)
            steps += n + extra + settings.ramp_steps
            rows.append([(fluid.total_fluid() - v0) / A] + _mech_row(s, h0, fluid))
        prev = a
        at.append(len(rows) - 1)
    rows = np.array(rows)
    M = _secants(rows[:, 0], rows[:, 8], at)
    alpha = _secants(rows[:, 8], rows[:, 7], at)
    return _finish("isochoric_injection", "M", M, settings.amplitudes, {"curve": rows}, settings, steps, t0,
                   {"columns": "zeta, " + _COLS, "alpha": alpha, "porosity": phi})


def darcy_permeability(sim: Simulation, viscosity: float = 1e-3, residual_aperture: float | None = None,
                       gradients=(1e3, 2e3)) -> RVETestResult:
    """Steady Darcy flow in x and y across the periodic cell: the 2x2 permeability (m^2).

    ``residual_aperture`` defaults to the FluidEffect's (1e-3 of the mean radius).  Curves: mean flux (m/s)
    against the imposed gradient (Pa/m) in x and y; the network is linear, so both gradients give the same k
    (the linearity check then only guards the solver).
    """
    from .permeability import network_from_packing, periodic_permeability

    t0 = time.perf_counter()
    g = sim.grains
    w0 = 1e-3 * float(g.radius.mean()) if residual_aperture is None else float(residual_aperture)
    graph = network_from_packing(g.pos, g.radius, sim.boundary.h, viscosity, w0)
    k, det = periodic_permeability(graph, return_details=True)
    flux = det["flux"]                                  # per unit gradient
    gr = np.asarray(gradients, dtype=np.float64)
    curves = {"gradient_pa_per_m": gr, "flux_x_m_per_s": -np.outer(gr, flux[:, 0]),
              "flux_y_m_per_s": -np.outer(gr, flux[:, 1])}
    phi = float(graph.pore_volume.sum() / graph.area)
    ev = np.linalg.eigvalsh(k)
    res = RVETestResult(name="darcy", parameter="permeability", value=float(0.5 * np.trace(k)),
                        values=[float(0.5 * np.trace(k))] * len(gr), amplitudes=list(gr), curves=curves,
                        extra={"k": k, "porosity": phi, "asymmetry": det["asymmetry"], "affine": det["affine"],
                               "anisotropy": float(ev.max() / ev.min()) if ev.min() > 0 else float("inf"),
                               "n_pores": graph.n_pores, "residual_aperture_m": w0},
                        wall_s=time.perf_counter() - t0)
    if not (ev.min() > 0):
        res.warning = f"darcy: permeability not positive definite (eigenvalues {ev.tolist()} m^2)"
        res.linear = False
        log.warning(res.warning)
    return res


TESTS = ("K", "G", "Ku", "alpha", "M", "k")


def run_suite(sim: Simulation, tests=TESTS, settings: RVESettings | None = None, fluid_kw: dict | None = None,
              viscosity: float = 1e-3, residual_aperture: float | None = None):
    """Run the RVE tests named in ``tests`` (subset of ``TESTS``: "K", "G", "Ku" (with B), "alpha", "M", "k")
    on ``sim``; returns ``(EffectiveProperties, {test name: RVETestResult})``.

    ``fluid_kw``: FluidEffect keywords for the fluid tests (``bulk_modulus`` Pa; the viscosity of the static
    fluid tests is chosen by :func:`quasi_static_viscosity` unless given); ``viscosity`` (Pa s) is the fluid's
    for the permeability.  Unmeasured parameters are NaN.  "alpha" needs "K".
    """
    from .properties import EffectiveProperties

    settings = settings or RVESettings()
    unknown = set(tests) - set(TESTS)
    if unknown:
        raise ValueError(f"tests = {list(tests)}; unknown {sorted(unknown)}, expected a subset of {list(TESTS)}")
    fluid_kw = dict(fluid_kw or {"bulk_modulus": 2.2e9})
    if residual_aperture is not None:
        fluid_kw.setdefault("residual_aperture", residual_aperture)
    out: dict[str, RVETestResult] = {}
    kw: dict = {"Kf": float(fluid_kw.get("bulk_modulus", 2.2e9)), "viscosity": float(viscosity)}
    if "K" in tests or "alpha" in tests:
        out["K"] = drained_compression(sim, settings)
        kw["K"] = out["K"].value
    if "G" in tests:
        out["G"] = drained_shear(sim, settings)
        kw["G"] = out["G"].value
    if "Ku" in tests:
        out["Ku"] = undrained_compression(sim, fluid_kw, settings)
        kw["Ku"] = out["Ku"].value
        kw["B"] = out["Ku"].extra["B"][0]
    if "M" in tests:
        out["M"] = isochoric_injection(sim, fluid_kw, settings)
        kw["M"] = out["M"].value
        kw["porosity"] = out["M"].extra["porosity"]
    if "alpha" in tests:
        out["alpha"] = unjacketed(sim, fluid_kw, kw["K"], settings)
        kw["alpha"] = out["alpha"].value
        inv = out["alpha"].extra["inv_Ks"][0]
        kw["Ks"] = 1.0 / inv if inv > 0 else float("inf")
    if "k" in tests:
        out["k"] = darcy_permeability(sim, viscosity, residual_aperture if residual_aperture is not None
                                      else fluid_kw.get("residual_aperture"))
        kw["permeability"] = out["k"].extra["k"]
        kw.setdefault("porosity", out["k"].extra["porosity"])
    if "porosity" not in kw:
        kw["porosity"] = pore_porosity(sim)
    return EffectiveProperties(**kw), out


# ------------------------------------------------------------------------------------------------ walled sample
def walled_drained_compression(n_grains: int, seed: int = 0, radius: float = 1e-4, polydispersity: float = 0.3,
                               confining_pa: float = 1e5, settings: RVESettings | None = None,
                               kn_prep_ratio: float = 100.0) -> RVETestResult:
    """Comparison: drained isotropic compression of a walled sample (``grainscale.packing``: placement, settling,
    servo-wall compaction), K from the wall stresses (mean of the four walls) against the area strain.

    The sample is compacted with soft contacts (kn = ``kn_prep_ratio`` p, as for the periodic RVE), then given
    the target stiffness and unloaded by the servo walls to the confining stress; the four walls then move
    inward in strain control.  Walls add a boundary layer of lower density and cut contacts, so K differs from
    the periodic RVE's by an amount that shrinks with sample size.
    """
    from grainscale.gsd import GSD
    from grainscale.packing import compact, make_packing

    settings = settings or RVESettings()
    t0 = time.perf_counter()
    kn0 = min(settings.kn, kn_prep_ratio * confining_pa)
    model0 = ContactModel(kn=kn0, ks_ratio=settings.ks_ratio, friction=settings.friction)
    gsd = GSD.uniform(radius * (1 - polydispersity), radius * (1 + polydispersity))
    _, sim0 = make_packing(n_grains, gsd, seed=seed, model=model0, stress_pa=confining_pa, return_sim=True)
    # the target stiffness, no gravity; servo walls back to the confining stress, then strain control
    g = Grains.from_state_dict(sim0.grains.state_dict())
    walls = sim0.boundary
    sim = Simulation(g, walls, settings.model(), gravity=None, damping=LocalDamping(settings.damping),
                     safety=settings.safety)
    walls.max_speed = 1e-5 * radius / sim.dt
    steps = compact(sim, confining_pa, tol=0.02, ratio_tol=10 * settings.relax_tol, max_steps=200000)
    for w in range(4):
        walls.set_velocity(w, 0.0)
    n, _ = relax(sim, settings.relax_tol, settings.relax_chunk, settings.relax_max_steps)
    steps += n
    A0 = walls.area
    rows = [[0.0, float(walls.stress().mean())]]
    at, prev = [], 0.0
    for a in settings.amplitudes:
        de = a - prev
        T = settings.ramp_steps * sim.dt
        vx, vy = 0.5 * de * walls.width / T, 0.5 * de * walls.height / T
        for w, v in enumerate((vx, -vx, vy, -vy)):
            walls.set_velocity(w, v)
        sim.step(settings.ramp_steps)
        for w in range(4):
            walls.set_velocity(w, 0.0)
        n, _ = relax(sim, settings.relax_tol, settings.relax_chunk, settings.relax_max_steps)
        steps += n + settings.ramp_steps
        rows.append([-(walls.area - A0) / A0, float(walls.stress().mean())])
        prev = a
        at.append(len(rows) - 1)
    rows = np.array(rows)
    vals = _secants(rows[:, 0], rows[:, 1], at)
    return _finish("walled_drained_compression", "K", vals, settings.amplitudes, {"curve": rows}, settings, steps,
                   t0, {"columns": "eps_v, sigma_m_pa (walls)", "porosity": float(1 - np.pi * (g.radius ** 2).sum() / A0)})
