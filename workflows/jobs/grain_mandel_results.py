"""Continuum side, checks, results and report of the ``grain-mandel`` job (``grain_mandel_job``).

Continuum: the quarter slab [0, a] x [0, H / 2] of ``continuum.meshes.mandel_slab`` (symmetry left and bottom,
drained right, rigid plate on top pushed by F = q a per half-width), P2-P1 BDF2 (``continuum.solve``), with the
sample's own set mapped onto a symmetric Biot material (``grain_mandel_job``):

    K = K2D, G, alpha = 1, M' = b Kf / phi, k' = k / b, mu = the run's viscosity.

Both centre pressures are means over the same central strip |x| <= centre_band a (the continuum's by the
trapezoid rule on its vertex values, which are uniform in y); the analytic series (``continuum.analytic``) over
the strip is stored beside them as a check of the finite elements.  The load is the grain run's: raised linearly
over ``t_r`` (``ramp_transits``), the plate force ``-q a min(1, t / t_r)`` and the series by Duhamel's integral of
the step response.  ``p0 = q B (1 + nu_u) / 3`` is the undrained
(t = 0+) centre pressure of that material (Mandel; Cheng 2016 sec. 7.8), the normalisation of every curve.

Peaks: the same procedure on both curves: a parabola through the records within [0.6, 1.4] t_max (t_max the
record maximum of a 5-record running mean), its vertex (p_peak, t_peak); records before ``settle_transits``
shear-wave transits are left out on both (the sudden load's platen mode: with the damping against rest it rings
for ~4 transits, up to 1.3 p0 on the 150-grain sample).

Checks (tolerances derived here):

* ``mandel_peak`` = |p_peak,grain - p_peak,continuum| / p0 <= ``[grain_mandel] peak_tolerance`` (2 %:
  the continuum overshoot of the shipped sample's parameters is 6.4 % of p0, so 2 % is a third of the effect).
* ``mandel_peak_time`` = |t_peak,grain - t_peak,continuum| <= dt_rec + dt_par + dt_noise, the terms: the record
  spacing dt_rec (the curves are known at the records only); the drained parameters' secant nonlinearity dt_par =
  |t_peak(q / 2 step) - t_peak(q step)| of the analytic centre peak for the two dry steps' parameter sets (the
  skeleton takes between q / 2 and q of the load over the run); and the flatness of the peak under the records'
  noise dt_noise = sqrt(2 sigma_p / kappa), sigma_p the rms residual of the grain records about their parabola
  and kappa the continuum parabola's curvature (a noise sigma_p moves the vertex of a parabola of curvature kappa
  by about that much).
* ``mandel_cryer_rise`` = p_peak,grain / p0 >= 1.02 (a rise above the undrained value, which a
  one-way coupled model, grains held, does not show).
"""
from __future__ import annotations

import logging
import math

import numpy as np

from workflows.report import pyplot, report_checks

log = logging.getLogger(__name__)

ROOT = "/grainscale/fluid/grain_mandel"
RISE = 1.02


def material(par: dict, mu: float, which: str | None = None):
    """The symmetric Biot material of the sample's set (module docstring); ``which="half"``: the q / 2 step's."""
    from continuum import BiotMaterial

    p = par if which is None else dict(par, **par[which])
    return BiotMaterial.from_moduli(K=p["K2D_pa"], G=p["G_pa"], alpha=1.0, M=p["b"] * par["M_pa"],
                                    permeability=par["permeability_m2"] / p["b"], viscosity=mu, dim=2)


def _strip_mean(x, p, x_hi, n=65):
    """Mean of p(x) (vertex values, x >= 0 ascending) over [0, x_hi] (trapezoid rule on a fine grid)."""
    xs = np.linspace(0.0, x_hi, n)
    return float(np.trapezoid(np.interp(xs, x, p), xs) / x_hi)


def continuum(par: dict, res: dict, q: float, gm: dict) -> dict:
    """FE run of Mandel's slab with the sample's set on the grain run's record and profile times."""
    from continuum import BiotProblem, Displacement, Drained, RigidPlate, analytic, meshes, solve

    mat = material(par, res["viscosity_pa_s"])
    a, half_h = par["a_m"], 0.5 * par["height_m"]
    band = float(gm["centre_band"]) * a
    t_rec, t_prof = res["t"], res["profile_time_s"]
    t_r = float(res["ramp_s"])
    times = np.unique(np.concatenate([[0.0], t_rec, t_prof] + ([[t_r]] if t_r > 0 else [])))
    mesh = meshes.mandel_slab(a, half_h, nx=int(gm["fem_nx"]), ny=2)
    force = (lambda t: -q * a * min(1.0, t / t_r)) if t_r > 0 else -q * a
    bcs = [Displacement("left", "x", 0.0), Displacement("bottom", "y", 0.0), RigidPlate("top", force=force),
           Drained("right")]
    sol = solve(BiotProblem(mesh, {"all": mat}, bcs), times, dt0=times[1] / 8, growth=1.1)
    row = np.abs(sol.points[:, 1]) <= 1e-9 * half_h
    order = np.argsort(sol.points[row, 0])
    xr = sol.points[row, 0][order]
    pr = sol.pressure[:, row][:, order]
    idx = {float(t): i for i, t in enumerate(times)}
    pc = np.array([_strip_mean(xr, pr[idx[float(t)]], band) for t in t_rec])
    pm = np.array([_strip_mean(xr, pr[idx[float(t)]], a) for t in t_rec])
    roots = analytic.mandel_roots(mat, 200)
    xs = np.linspace(0.0, band, 65)

    def strip(t):
        return float(np.trapezoid(analytic.mandel_pressure(xs, t, mat, q * a, a, roots=roots), xs) / band)

    # the ramp by Duhamel's integral of the step response: p(t) = (1 / t_r) int_{max(0, t - t_r)}^t p_step(s) ds
    gx, gw = np.polynomial.legendre.leggauss(16)

    def ramped(t):
        if t_r <= 0:
            return strip(t)
        lo = max(0.0, t - t_r)
        s_ = lo + 0.5 * (t - lo) * (gx + 1.0)
        return 0.5 * (t - lo) * float(np.dot(gw, [strip(v) for v in s_])) / t_r

    pa = np.array([ramped(t) for t in t_rec])
    # profiles: bin means over the full width (bins of the grain profiles, |x - x_mid| folded onto [0, a])
    bins = int(gm["bins"])
    edges = np.linspace(-a, a, bins + 1)
    prof = np.zeros((len(t_prof), bins))
    for i, t in enumerate(t_prof):
        for j in range(bins):
            xx = np.linspace(edges[j], edges[j + 1], 33)
            prof[i, j] = float(np.mean(np.interp(np.abs(xx), xr, pr[idx[float(t)]])))
    t_full, _ = analytic.mandel_peak(mat, q * a, a)
    t_half, _ = analytic.mandel_peak(material(par, res["viscosity_pa_s"], "half"), q * a, a)
    return dict(material=mat, p0=float(analytic.mandel_p0(mat, q * a, a)), centre=pc, mean=pm, analytic=pa,
                profile_x=0.5 * (edges[1:] + edges[:-1]), profiles=prof, t_peak_param_spread=abs(t_half - t_full),
                fe_steps=int(sol.stats.get("n_steps", 0)))


def peak(t, p, t_min: float = 0.0) -> dict:
    """Vertex of a parabola through the records within [0.6, 1.4] t_max (module docstring), records before
    ``t_min`` left out; rms residual."""
    keep = np.asarray(t, float) >= t_min
    if keep.sum() < 3:                       # a run shorter than the settling time: all records
        keep[:] = True
    t, p = np.asarray(t, float)[keep], np.asarray(p, float)[keep]
    sm = np.convolve(p, np.ones(5) / 5.0, mode="same")
    sm[:2], sm[-2:] = p[:2], p[-2:]
    i = int(np.argmax(sm))
    sel = (t >= 0.6 * t[i]) & (t <= 1.4 * t[i])
    if sel.sum() < 3:
        sel = np.zeros(len(t), bool)
        sel[max(i - 1, 0):i + 2] = True
    c2, c1, c0 = np.polyfit(t[sel], p[sel], 2)
    rms = float(np.sqrt(np.mean((np.polyval([c2, c1, c0], t[sel]) - p[sel]) ** 2)))
    if c2 < 0:
        tp = float(np.clip(-c1 / (2 * c2), t[sel].min(), t[sel].max()))
        pp = float(np.polyval([c2, c1, c0], tp))
    else:                                   # no maximum inside: the record maximum
        tp, pp = float(t[i]), float(p[i])
    return dict(t=tp, p=pp, curvature=float(-2.0 * c2), rms=rms, window=(float(t[sel].min()), float(t[sel].max())))


def evaluate(par, res, cont, q, gm) -> dict:
    """Peaks, tolerances and the checks (module docstring)."""
    p0 = cont["p0"]
    t_min = float(gm["settle_transits"]) * par["shear_transit_s"]
    g, c = peak(res["t"], res["pc"], t_min), peak(res["t"], cont["centre"], t_min)
    dt_rec = float(np.median(np.diff(res["t"])))
    kappa = max(c["curvature"], 1e-300)
    dt_noise = math.sqrt(2.0 * g["rms"] / kappa)
    tol_t = dt_rec + cont["t_peak_param_spread"] + dt_noise
    e_p = abs(g["p"] - c["p"]) / p0
    e_t = abs(g["t"] - c["t"])
    tc = res["t_c_s"]
    tol_p = float(gm["peak_tolerance"])
    checks = [
        ("mandel_peak", e_p, tol_p, e_p <= tol_p, "<=",
         f"centre-strip peak: grain {g['p'] / p0:.4f} p0 vs continuum {c['p'] / p0:.4f} p0 (p0 = q B (1 + nu_u) / 3 "
         f"= {p0:.5g} Pa); nu' = {par['nu_ps']:.3f} (2D), nu = {cont['material'].nu:.3f} (3D)"),
        ("mandel_peak_time", e_t, tol_t, e_t <= tol_t, "<=",
         f"t_peak: grain {g['t'] / tc:.4f} t_c vs continuum {c['t'] / tc:.4f} t_c; tolerance = record spacing "
         f"{dt_rec / tc:.4f} + parameter spread {cont['t_peak_param_spread'] / tc:.4f} + peak flatness under noise "
         f"{dt_noise / tc:.4f} (t_c units)"),
        ("mandel_cryer_rise", g["p"] / p0, RISE, g["p"] / p0 >= RISE, ">=",
         f"grain centre peak / undrained p0 (Mandel-Cryer rise; grains_free = {not gm['hold_grains']})"),
    ]
    return dict(grain=g, cont=c, dt_rec=dt_rec, dt_noise=dt_noise, tol_t=tol_t, checks=checks)


def write_results(ctx, par, res, cont, q, gm, extra) -> None:
    st = ctx.results
    ev = evaluate(par, res, cont, q, gm)
    p0, mat, rest = cont["p0"], cont["material"], res["rest"]
    t = res["t"]
    st.put(f"{ROOT}/time_s", t, unit="s", doc="time since the load step")
    st.put(f"{ROOT}/centre_pressure_pa", res["pc"], unit="Pa",
           doc="grain run: area-weighted mean pore pressure over the central strip |x - x_mid| <= centre_band a")
    st.put(f"{ROOT}/centre_pressure_over_p0", res["pc"] / p0, unit="-", doc="grain centre pressure / p0")
    st.put(f"{ROOT}/continuum_centre_pressure_pa", cont["centre"], unit="Pa",
           doc="continuum Mandel run (P2-P1) of the sample's set: mean over the same strip, same times")
    st.put(f"{ROOT}/continuum_centre_pressure_over_p0", cont["centre"] / p0, unit="-",
           doc="continuum centre pressure / p0")
    st.put(f"{ROOT}/analytic_centre_pressure_pa", cont["analytic"], unit="Pa",
           doc="Mandel's series for the same set and strip (check of the finite elements)")
    st.put(f"{ROOT}/mean_pressure_pa", res["pm"], unit="Pa", doc="grain run: area-weighted mean pore pressure of "
           "the whole sample")
    st.put(f"{ROOT}/continuum_mean_pressure_pa", cont["mean"], unit="Pa", doc="continuum: mean pressure of the slab")
    st.put(f"{ROOT}/top_stress_pa", res["top"], unit="Pa", doc="total stress on the top platen (contacts + fluid)")
    st.put(f"{ROOT}/width_change_m", res["width"], unit="m", doc="box width minus its width at the load step")
    st.put(f"{ROOT}/height_change_m", res["height"], unit="m", doc="box height minus its height at the load step")
    st.put(f"{ROOT}/profile_time_s", res["profile_time_s"], unit="s", doc="times of the lateral profiles")
    st.put(f"{ROOT}/profile_x_m", cont["profile_x"], unit="m", doc="bin centres across the width, from the middle")
    st.put(f"{ROOT}/profile_pressure_pa", res["profiles_pa"], unit="Pa",
           doc="grain run: area-weighted mean pore pressure per bin (rows: profile times)")
    st.put(f"{ROOT}/continuum_profile_pressure_pa", cont["profiles"], unit="Pa",
           doc="continuum: mean pressure per bin (rows: profile times)")
    g, c = ev["grain"], ev["cont"]
    st.attrs(ROOT, load_pa=q, p0_pa=p0, grains_free=not bool(gm["hold_grains"]), shear_modulus_pa=par["G_pa"],
             bulk_modulus_2d_pa=par["K2D_pa"], plane_strain_young_pa=par["E_ps_pa"], poisson_ratio_2d=par["nu_ps"],
             poisson_ratio_3d=mat.nu, undrained_poisson_ratio_3d=mat.nu_u, skempton_b=mat.B, biot_alpha=1.0,
             storage_factor=par["b"], biot_modulus_pa=par["M_pa"], biot_modulus_symmetric_pa=par["b"] * par["M_pa"],
             permeability_m2=par["permeability_m2"], permeability_symmetric_m2=par["permeability_m2"] / par["b"],
             porosity=par["porosity"], half_width_m=par["a_m"], height_m=par["height_m"],
             rho_bulk_kg_m2=par["rho_bulk_kg_m2"], consolidation_coefficient_m2_s=mat.c,
             half_step_shear_modulus_pa=par["half"]["G_pa"], half_step_bulk_modulus_2d_pa=par["half"]["K2D_pa"],
             half_step_poisson_ratio_2d=par["half"]["nu_ps"], half_step_storage_factor=par["half"]["b"],
             viscosity_run_pa_s=res["viscosity_pa_s"], consolidation_time_s=res["t_c_s"],
             shear_transit_s=par["shear_transit_s"], consolidation_over_transit=res["t_c_s"] / par["shear_transit_s"],
             dt_s=res["dt_s"], steps=int(res["steps"]), run_wall_s=res["wall_s"], wall_mass_kg_m=res["wall_mass_kg_m"],
             drained_volume_m2=res["drained_volume_m2"], network_rebuilds=res["n_rebuilds"],
             peak_grain_over_p0=g["p"] / p0, peak_continuum_over_p0=c["p"] / p0,
             peak_time_grain_tc=g["t"] / res["t_c_s"], peak_time_continuum_tc=c["t"] / res["t_c_s"],
             peak_time_tolerance_s=ev["tol_t"], record_spacing_s=ev["dt_rec"], peak_noise_time_s=ev["dt_noise"],
             peak_time_parameter_spread_s=cont["t_peak_param_spread"], grain_record_noise_pa=g["rms"],
             fe_vs_analytic_over_p0=float(np.max(np.abs(cont["centre"] - cont["analytic"])) / p0),
             centre_band=float(gm["centre_band"]), settle_time_s=float(gm["settle_transits"]) * par["shear_transit_s"],
             shear_step_modulus_pa=par["shear_step_modulus_pa"],
             shear_step_volumetric_strain=par["shear_step_volumetric_strain"],
             undrained_centre_shear_over_p0=par["undrained_centre_shear_pa"] / p0,
             early_grain_over_p0=float(np.interp(2.0 * float(gm["settle_transits"]) * par["shear_transit_s"], t,
                                                 res["pc"])) / p0,
             **rest.attrs(), **extra)
    for name, value, tol, passed, cmp, detail in ev["checks"]:
        st.check(name, value, tol, passed, detail, comparison=cmp)
        log.info("grain-mandel %s: %.4g (%s %.4g) %s", name, value, cmp, tol, "PASS" if passed else "FAIL")
    st.flush()


def report(h5, rep) -> None:
    plt = pyplot()
    g = h5.get(ROOT.strip("/"))
    if g is None:
        rep.section("grain-scale Mandel", "no results")
        return
    a = g.attrs
    p0, tc = float(a["p0_pa"]), float(a["consolidation_time_s"])
    rep.section("Grain-scale Mandel", f"free grains (grains_free = {bool(a['grains_free'])}), drained sides, dead "
                f"load q = {float(a['load_pa']):.4g} Pa; continuum Mandel run with the sample's own set (nu' = "
                f"{float(a['poisson_ratio_2d']):.3f}, t_c / shear transit = {float(a['consolidation_over_transit']):.0f})")
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    t = g["time_s"][()] / tc
    ax.plot(t, g["centre_pressure_over_p0"][()], "-", color="C0", label="grains")
    ax.plot(t, g["continuum_centre_pressure_over_p0"][()], "--", color="k", label="continuum (P2-P1)")
    if "mean_pressure_pa" in g:
        ax.plot(t, g["mean_pressure_pa"][()] / p0, ":", color="C0", label="grains: sample mean")
        ax.plot(t, g["continuum_mean_pressure_pa"][()] / p0, ":", color="k", label="continuum: slab mean")
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.set_xlabel("t / t_c  (t_c = a^2 / c)")
    ax.set_ylabel("centre-strip pressure / p0")
    ax.legend(fontsize=8)
    x = g["profile_x_m"][()] / float(a["half_width_m"])
    for i, tp in enumerate(g["profile_time_s"][()]):
        bx.plot(x, g["profile_pressure_pa"][i] / p0, "o-", color=f"C{i}", ms=3, label=f"t = {tp / tc:.3f} t_c")
        bx.plot(x, g["continuum_profile_pressure_pa"][i] / p0, "--", color=f"C{i}")
    bx.set_xlabel("x / a")
    bx.set_ylabel("p / p0 (markers: grains, dashed: continuum)")
    bx.legend(fontsize=7)
    rep.figure(fig, "grain_mandel_pressure", "centre pressure and lateral profiles, grains vs continuum")
    rep.table("Grain-scale Mandel", ["quantity", "grains", "continuum"],
              [["peak / p0", float(a["peak_grain_over_p0"]), float(a["peak_continuum_over_p0"])],
               ["t_peak / t_c", float(a["peak_time_grain_tc"]), float(a["peak_time_continuum_tc"])]])
    report_checks(h5, rep)
