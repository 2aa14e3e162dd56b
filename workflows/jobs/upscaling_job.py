"""Job ``rve``: representative-volume tests on grain packings -> effective Biot parameters with spreads.

Sections: ``[packing]`` (random periodic packing, or the regular hexagonal one), ``[contacts]`` (linear springs
+ Coulomb), ``[rve]`` (RVE sizes, seeds, strain amplitudes, tests, relaxation), ``[fluid]`` (pore fluid).
Every (size, seed) pair is one sample (``upscaling.ensemble.rve_sample``: packing + the RVE suite of
``upscaling.rve``), run through ``workflows.ensemble.run_ensemble`` (local process pool, or Dask with
``--scheduler``).

Writes (results.h5 contract):

* ``/upscaling`` attrs ``K_pa``, ``G_pa``, ``alpha``, ``M_pa``, ``B``, ``Ku_pa``, ``permeability_m2`` (2x2),
  ``porosity``, each with ``*_std`` (sample standard deviation over the seeds at the main size, ``[packing]
  grains``), ``n_samples``, ``viscosity_pa_s``, ``fluid_bulk_modulus_pa``, ``convention``; parameters not measured
  are -1 and listed in ``missing``.
* ``/upscaling/curves/<test>/<curve>``: the measured curves of the first seed at the main size (columns in the
  dataset's ``columns`` attribute); ``/upscaling/samples/values_<test>`` (samples x amplitudes).
* ``/upscaling/convergence/<parameter>``: rows (grains, mean, std, suite wall s, samples) per RVE size.
* ``/upscaling/tables`` (``[rve] protocol = "stress-path"`` or ``"both"``): the stress-path protocol of
  ``upscaling.stress_path`` (a periodic cell prepared as the grain columns' sediment, K0 loading to the
  preconsolidation stress, unloading, drained oedometric increments) as stress-dependent tables with spreads
  over the seeds (layout in ``upscaling.tables``), the history of every seed and level under
  ``/upscaling/tables/history``, and checks ``stress_path_*``.  The default protocol is the small-strain
  isotropic suite (everything above); its results paths keep their names.
* ``/checks``: Biot's identities ``Ku = K + alpha^2 M`` and ``B = alpha M/Ku`` (2 %), rigid grains
  ``alpha = 1`` (1 %) and ``M = Kf/phi`` (2 %), the permeability symmetric positive definite, and the linear
  regime of every test (the two amplitudes within 5 %).
"""
from __future__ import annotations

import json
import logging

import numpy as np

from workflows.jobs.rve_stress_path import column_sediment, report_tables, scene_sediment  # noqa: F401
from workflows.report import pyplot
from workflows.schema import Key, Section

log = logging.getLogger(__name__)

JOB_NAME = "rve"

TEST_NAMES = ("K", "G", "Ku", "alpha", "M", "k")

PACKING = Section("packing", [
    Key("grains", "int", 500, "grains in the main RVE (the size whose mean goes to /upscaling)", lo=4, hi=10 ** 6),
    Key("arrangement", "str", "random", "random periodic packing, or the regular hexagonal packing (verification)",
        choices=("random", "hex")),
    Key("radius_m", "float", 1e-4, "mean grain radius", unit="m", lo=0.0, lo_open=True),
    Key("polydispersity", "float", 0.3, "radii uniform in radius (1 +- polydispersity)", lo=0.0, hi=0.9),
    Key("confining_stress_pa", "float", 1e5, "isotropic stress the packing is compacted to", unit="Pa", lo=0.0,
        lo_open=True),
    Key("compaction_friction", "float", 0.1, "contact friction during compaction (lower: denser)", lo=0.0, hi=10.0),
    Key("layers", "int", 0, "0: uniform; n > 0: 2n horizontal layers alternating fine/coarse (anisotropic)",
        lo=0, hi=100),
    Key("layer_ratio", "float", 2.0, "coarse/fine radius ratio of a layered packing", lo=1.0, hi=10.0),
    Key("initial_packing_fraction", "float", 0.5, "solid fraction of the random placement before compaction",
        lo=0.05, hi=0.55),
], doc="the packings the RVE tests run on (periodic cell)")

CONTACTS = Section("contacts", [
    Key("normal_stiffness_n_per_m", "float", 1e9, "contact normal stiffness per unit thickness (N/m per m)",
        unit="N/m/m", lo=0.0, lo_open=True),
    Key("stiffness_ratio", "float", 0.5, "ks / kn", lo=0.0, lo_open=True, hi=10.0),
    Key("friction", "float", 0.5, "Coulomb friction coefficient", lo=0.0, hi=10.0),
    Key("density_kg_m3", "float", 2650.0, "grain density", unit="kg/m^3", lo=0.0, lo_open=True),
], doc="linear spring + Coulomb contacts (PFC model)")

RVE = Section("rve", [
    Key("sizes", "ints", [], "RVE sizes (grains) for the convergence study; [] = only [packing] grains", lo=4),
    Key("seeds", "ints", [0, 1, 2], "packing seeds per size (the spread is over these)", lo=0),
    Key("strain_amplitudes", "floats", [1e-6, 2e-6], "two strain amplitudes (linear-regime check); ~1 % of the "
        "overlap p/kn", lo=0.0, lo_open=True, hi=0.05, length=2),
    Key("points", "int", 1, "load increments between amplitudes (curve points)", lo=1, hi=20),
    Key("tests", "strs", list(TEST_NAMES), "RVE tests: K, G, Ku (and B), alpha (unjacketed), M, k",
        check=lambda v: None if set(v) <= set(TEST_NAMES) and v else
        "a non-empty subset of " + ", ".join(TEST_NAMES)),
    Key("relax_tol", "float", 1e-5, "unbalanced-force ratio of a relaxed state", lo=0.0, lo_open=True, hi=0.1),
    Key("ramp_steps", "int", 100, "DEM steps per load increment", lo=1),
    Key("linear_tol", "float", 0.05, "max relative difference of the two amplitudes' values", lo=0.0, lo_open=True),
    Key("damping", "float", 0.7, "PFC local damping of the quasi-static relaxation", lo=0.0, hi=0.99),
    Key("workers", "int", 0, "local processes (0: one per core)", lo=0),
    Key("protocol", "str", "small-strain", "small-strain: the isotropic suite above; stress-path: the periodic cell "
        "prepared as the columns' sediment, K0 loading to the preconsolidation, unloading, drained oedometric "
        "increments -> /upscaling/tables; both", choices=("small-strain", "stress-path", "both")),
    Key("sediment", "str", "column", "stress-path grain model and compaction: the grain columns' "
        "(fluid_setup [packing] defaults) or this scene's [packing] and [contacts]", choices=("column", "scene")),
    Key("stress_levels_pa", "floats", [1.0e5], "stress-path: effective vertical stresses of the table", unit="Pa",
        lo=0.0, lo_open=True),
    Key("preconsolidation_pa", "float", 0.0, "stress-path: sigma'_v,max of every level (0: ocr x level)", unit="Pa",
        lo=0.0),
    Key("ocr", "float", 1.3, "stress-path: overconsolidation ratio sigma'_v,max / sigma'_v (1.3: the multiscale "
        "column, preloaded 1.5 x 2e4 Pa above 1e5 Pa)", lo=1.0, hi=100.0),
    Key("increment_pa", "float", 2.0e4, "stress-path: drained oedometric stress increment (loading and unloading)",
        unit="Pa", lo=0.0, lo_open=True),
    Key("isotropic_pa", "float", 0.0, "stress-path: isotropic compaction stress before the K0 loading (0: the "
        "sediment's compaction stress, at most the smallest level)", unit="Pa", lo=0.0),
    Key("grains", "int", 0, "stress-path: grains per periodic cell (0: [packing] grains)", lo=0, hi=10 ** 6),
], doc="representative-volume tests and the ensemble")

FLUID = Section("fluid", [
    Key("bulk_modulus_pa", "float", 2.2e9, "pore-fluid bulk modulus Kf", unit="Pa", lo=0.0, lo_open=True),
    Key("viscosity_pa_s", "float", 1e-3, "pore-fluid viscosity (for the permeability hand-over)", unit="Pa s",
        lo=0.0, lo_open=True),
    Key("residual_aperture_m", "float", 0.0, "throat residual aperture (0: 1e-3 of the mean radius)", unit="m",
        lo=0.0),
], doc="pore fluid of the undrained, unjacketed, injection and Darcy tests")

SECTIONS = [PACKING, CONTACTS, RVE, FLUID]
REQUIRED = ("packing", "contacts", "rve", "fluid")


def _tasks(scene: dict, seed0: int) -> tuple[list[dict], list[int]]:
    from upscaling.ensemble import make_tasks

    pk, ct, rv, fl = scene["packing"], scene["contacts"], scene["rve"], scene["fluid"]
    sizes = sorted(set(list(rv["sizes"]) + [pk["grains"]]))
    seeds = [seed0 + s for s in rv["seeds"]]
    settings = {"kn": ct["normal_stiffness_n_per_m"], "ks_ratio": ct["stiffness_ratio"], "friction": ct["friction"],
                "density": ct["density_kg_m3"], "damping": rv["damping"], "amplitudes": tuple(rv["strain_amplitudes"]),
                "n_points": rv["points"], "relax_tol": rv["relax_tol"], "ramp_steps": rv["ramp_steps"],
                "linear_tol": rv["linear_tol"]}
    hexa = pk["arrangement"] == "hex"
    packing = ({"radius": pk["radius_m"], "overlap": pk["confining_stress_pa"] / ct["normal_stiffness_n_per_m"]}
               if hexa else
               {"radius": pk["radius_m"], "polydispersity": pk["polydispersity"],
                "confining_pa": pk["confining_stress_pa"], "layers": pk["layers"], "layer_ratio": pk["layer_ratio"],
                "compaction_friction": pk["compaction_friction"],
                "packing_fraction0": pk["initial_packing_fraction"]})
    fluid = {"bulk_modulus": fl["bulk_modulus_pa"]}
    if fl["residual_aperture_m"] > 0:
        fluid["residual_aperture"] = fl["residual_aperture_m"]
    tasks = make_tasks(sizes, seeds if not hexa else seeds[:1], packing=packing, settings=settings, fluid=fluid,
                       tests=list(rv["tests"]), viscosity=fl["viscosity_pa_s"], hex_lattice=hexa)
    return tasks, sizes


def run(ctx) -> None:
    from workflows.jobs.rve_stress_path import run_stress_path

    protocol = ctx.scene["rve"]["protocol"]
    if protocol in ("small-strain", "both"):
        _small_strain(ctx)
    if protocol in ("stress-path", "both"):
        run_stress_path(ctx)
    ctx.results.flush()


def _small_strain(ctx) -> None:
    """The small-strain isotropic suite (``upscaling.rve.run_suite``) over sizes x seeds -> /upscaling attrs."""
    from upscaling.ensemble import convergence_table, summarize
    from upscaling.properties import EffectiveProperties
    from workflows.ensemble import run_ensemble

    scene = ctx.scene
    tasks, sizes = _tasks(scene, ctx.seed)
    main = scene["packing"]["grains"]
    workers = scene["rve"]["workers"] or None
    log.info("rve: %d samples (sizes %s, seeds %s)", len(tasks), sizes, scene["rve"]["seeds"])
    samples = run_ensemble(_sample, tasks, scheduler=ctx.scheduler, workers=workers, progress=ctx.progress)
    # the requested size of each sample (a hexagonal lattice rounds the grain count)
    for t, s in zip(tasks, samples):
        s["n_grains"] = t["n_grains"]
    summary = summarize(samples)
    props: EffectiveProperties = summary[main]["properties"]
    props.viscosity = float(scene["fluid"]["viscosity_pa_s"])
    props.Kf = float(scene["fluid"]["bulk_modulus_pa"])
    res = ctx.results
    res.attrs("/upscaling", **props.finite_attrs(), main_grains=int(main), sizes=list(map(int, sizes)),
              tests=json.dumps(list(scene["rve"]["tests"])))
    # curves of the first sample at the main size; per-sample values
    first = next(s for s in samples if s["n_grains"] == main)
    for test, curves in first["curves"].items():
        cols = first["extra"].get(test, {}).get("columns", "")
        for name, arr in curves.items():
            res.put(f"/upscaling/curves/{test}/{name}", np.asarray(arr, dtype=np.float64), columns=cols)
    main_samples = [s for s in samples if s["n_grains"] == main]
    for test in first["values"]:
        vals = np.array([s["values"][test] for s in main_samples], dtype=np.float64)
        res.put(f"/upscaling/samples/values_{test}", vals, seeds=[s["seed"] for s in main_samples],
                linear=[bool(s["linear"].get(test, True)) for s in main_samples],
                warnings=json.dumps([s["test_warning"].get(test, "") for s in main_samples]))
        res.attrs(f"/upscaling/curves/{test}", values=[float(v) for v in first["values"][test]],
                  linear=bool(first["linear"].get(test, True)), warning=first["test_warning"].get(test, ""))
    res.put("/upscaling/samples/wall_s", np.array([[s["n_grains"], s["seed"], s["wall_s"]["packing"],
                                                    s["wall_s"]["suite"]] for s in samples]),
            columns="grains, seed, packing wall s, suite wall s")
    # RVE-size convergence; NaN: not measured (the test not run, or the std of one sample)
    nan_means = "not measured: the test was not run, or a std over fewer than two samples"

    def spread(n, v):
        return v if summary[n]["n"] > 1 else np.nan

    for name in ("K", "G", "alpha", "M", "B", "Ku", "porosity"):
        rows = [[n, getattr(summary[n]["properties"], name),
                 spread(n, getattr(summary[n]["properties"], name + "_std")), summary[n]["wall_s"], summary[n]["n"]]
                for n in sizes]
        res.put(f"/upscaling/convergence/{name}", np.array(rows, dtype=np.float64), nan_means=nan_means,
                columns="grains, mean, std, suite wall s, samples")
    rows = [[n, summary[n]["properties"].permeability[0, 0], spread(n, summary[n]["properties"].permeability_std[0, 0]),
             summary[n]["properties"].permeability[1, 1], spread(n, summary[n]["properties"].permeability_std[1, 1]),
             summary[n]["wall_s"], summary[n]["n"]] for n in sizes]
    res.put("/upscaling/convergence/permeability", np.array(rows, dtype=np.float64), nan_means=nan_means,
            columns="grains, k_xx mean, k_xx std, k_yy mean, k_yy std, suite wall s, samples")
    _checks(res, props, summary[main]["warnings"], scene["rve"]["tests"])
    if scene["packing"]["arrangement"] == "hex":
        _hex_checks(res, props, scene)
    header, table = convergence_table(summary)
    log.info("rve: %s", props.summary())


def _sample(**kw):
    from upscaling.ensemble import rve_sample

    return rve_sample(**kw)


def _checks(res, p, warnings, tests) -> None:
    e = p.identity_errors()
    if np.isfinite(e["Ku"]):
        res.check("biot_identity_Ku", e["Ku"], 0.02, e["Ku"] <= 0.02,
                  f"|Ku - (K + alpha^2 M)|/Ku: Ku = {p.Ku:.5g} Pa, K + alpha^2 M = {p.K + p.alpha ** 2 * p.M:.5g} Pa",
                  comparison="<=")
    if np.isfinite(e["B"]):
        res.check("biot_identity_B", e["B"], 0.02, e["B"] <= 0.02,
                  f"|B - alpha M/Ku|/B: B = {p.B:.5g}, alpha M/Ku = {p.alpha * p.M / p.Ku:.5g}", comparison="<=")
    r = p.rigid_grain_errors()
    if np.isfinite(r["alpha"]):
        res.check("rigid_grains_alpha", r["alpha"], 0.01, r["alpha"] <= 0.01, f"|alpha - 1|, alpha = {p.alpha:.6g}",
                  comparison="<=")
    if np.isfinite(r["M"]):
        res.check("rigid_grains_M", r["M"], 0.02, r["M"] <= 0.02,
                  f"|M - Kf/phi|/(Kf/phi): M = {p.M:.5g} Pa, Kf/phi = {p.Kf / p.porosity:.5g} Pa", comparison="<=")
    if "k" in tests:
        res.check("permeability_spd", 0.0 if p.permeability_is_spd(1e-6) else 1.0, 0.0, p.permeability_is_spd(1e-6),
                  f"k = {np.array2string(p.permeability, precision=4)} m^2", comparison="<=")
    res.check("linear_regime", float(len(warnings)), 0.0, not warnings,
              " | ".join(warnings) if warnings else "every test: the two strain amplitudes within linear_tol",
              comparison="<=")


def _hex_checks(res, p, scene) -> None:
    """The regular hexagonal packing against the lattice's closed forms (upscaling.lattice_theory), with the
    first-order pre-load terms of its overlap p/kn; tolerance 1e-3 (the terms left out are second order)."""
    from upscaling.lattice_theory import hex_packing_moduli, hex_packing_permeability

    ct = scene["contacts"]
    kn = ct["normal_stiffness_n_per_m"]
    ov = scene["packing"]["confining_stress_pa"] / kn
    th = hex_packing_moduli(kn, ct["stiffness_ratio"] * kn, preload_ratio=ov / (1 - ov))
    for name, th_v in (("K", th["K"]), ("G", th["G"])):
        v = getattr(p, name)
        if np.isfinite(v):
            e = abs(v / th_v - 1)
            res.check(f"hex_closed_form_{name}", e, 1e-3, e <= 1e-3,
                      f"{name} = {v:.6g} Pa, lattice closed form {th_v:.6g} Pa (overlap ratio {ov:.3g})",
                      comparison="<=")
    if np.all(np.isfinite(p.permeability)):
        r = scene["packing"]["radius_m"]
        w0 = scene["fluid"]["residual_aperture_m"] or 1e-3 * r
        kt = hex_packing_permeability(r, 2 * r * (1 - ov), w0)
        e = float(np.abs(p.permeability - kt * np.eye(2)).max() / kt)
        res.check("hex_closed_form_k", e, 1e-6, e <= 1e-6, f"k_xx = {p.permeability[0, 0]:.6g} m^2, closed form "
                  f"w^3/(12 d) = {kt:.6g} m^2", comparison="<=")


def report(h5, rep) -> None:
    plt = pyplot()

    from upscaling.properties import EffectiveProperties

    if "upscaling" not in h5:
        rep.section("Upscaling", "no /upscaling group in results.h5")
        return
    g = h5["upscaling"]
    if "tables" in g:
        report_tables(g["tables"], rep)
    if "K_pa" not in g.attrs:
        return
    p = EffectiveProperties.from_attrs(g.attrs)
    rep.section("Effective Biot parameters",
                "2D, per unit thickness, plane strain; K = K2D = lambda + G.  Mean +- sample standard deviation "
                f"over {p.n_samples} packing seeds at {int(g.attrs.get('main_grains', 0))} grains.")
    rows = []
    for label, v, s, unit in (("K (drained, 2D)", p.K, p.K_std, "Pa"), ("G", p.G, p.G_std, "Pa"),
                              ("Ku (undrained)", p.Ku, p.Ku_std, "Pa"), ("B (Skempton)", p.B, p.B_std, "-"),
                              ("alpha (Biot)", p.alpha, p.alpha_std, "-"), ("M (Biot modulus)", p.M, p.M_std, "Pa"),
                              ("porosity", p.porosity, p.porosity_std, "-"),
                              ("k_xx", p.permeability[0, 0], p.permeability_std[0, 0], "m^2"),
                              ("k_yy", p.permeability[1, 1], p.permeability_std[1, 1], "m^2"),
                              ("k_xy", p.permeability[0, 1], p.permeability_std[0, 1], "m^2")):
        rows.append([label, v, s, abs(s / v) if np.isfinite(v) and v else float("nan"), unit])
    rep.table("Fitted values", ["parameter", "mean", "std", "rel. spread", "unit"], rows)
    e = p.identity_errors()
    th = {"M = Kf/phi": p.Kf / p.porosity if p.porosity > 0 else float("nan"),
          "Ku = K + Kf/phi": p.K + p.Kf / p.porosity if p.porosity > 0 else float("nan")}
    rep.table("Biot identities and rigid-grain theory", ["relation", "measured", "expected", "rel. error"],
              [["Ku = K + alpha^2 M", p.Ku, p.K + p.alpha ** 2 * p.M, e["Ku"]],
               ["B = alpha M / Ku", p.B, p.alpha * p.M / p.Ku, e["B"]],
               ["alpha = 1 (rigid grains)", p.alpha, 1.0, abs(p.alpha - 1)],
               ["M = Kf/phi", p.M, th["M = Kf/phi"], abs(p.M / th["M = Kf/phi"] - 1)],
               ["Ku = K + Kf/phi", p.Ku, th["Ku = K + Kf/phi"], abs(p.Ku / th["Ku = K + Kf/phi"] - 1)]])
    # curves
    if "curves" in g:
        tests = list(g["curves"])
        fig, axes = plt.subplots(1, max(1, len(tests)), figsize=(4 * max(1, len(tests)), 3.4), squeeze=False)
        for ax, test in zip(axes[0], tests):
            for name, ds in g["curves"][test].items():
                a = ds[()]
                cols = [c.strip() for c in str(ds.attrs.get("columns", "")).split(",")]
                if test == "k":
                    if name.startswith("flux"):
                        ax.plot(g["curves"][test]["gradient_pa_per_m"][()], a[:, 0], "o-", label=f"{name} x")
                        ax.plot(g["curves"][test]["gradient_pa_per_m"][()], a[:, 1], "s--", label=f"{name} y")
                    ax.set_xlabel("pressure gradient (Pa/m)")
                    ax.set_ylabel("mean flux (m/s)")
                    continue
                x, y, xl, yl = _curve_axes(test, a, cols)
                ax.plot(x, y, "o-", label=name)
                ax.set_xlabel(xl)
                ax.set_ylabel(yl)
            ax.set_title(test)
            ax.legend(fontsize=7)
        fig.tight_layout()
        rep.figure(fig, "rve_curves", "Measured RVE curves (first seed, main size): stress or pressure against "
                                      "the imposed strain or fluid content; the fitted slope is the parameter.")
    # convergence
    if "convergence" in g:
        conv = g["convergence"]
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.5))
        rows = []
        for name in ("K", "G", "M", "Ku", "porosity"):
            if name not in conv:
                continue
            c = conv[name][()]
            ok = (c[:, 1] > 0) & np.isfinite(c[:, 2])          # NaN std: not measured (one seed)
            if not ok.any():
                continue
            rel = np.maximum(c[ok, 2] / c[ok, 1], 1e-7)      # log axis: a zero spread at 1e-7
            a1.plot(c[ok, 0], rel, "o-", label=name)
            a2.plot(c[ok, 3], rel, "o-", label=name)
            for r in c[ok]:
                rows.append([name, int(r[0]), r[1], r[2], r[2] / r[1], r[3], int(r[4])])
        if not rows:            # no spread measured (one seed per size): nothing to draw
            plt.close(fig)
            return
        for ax, xl in ((a1, "grains in the RVE"), (a2, "suite wall time per sample (s)")):
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(xl)
            ax.set_ylabel("relative spread (std/mean)")
            ax.legend(fontsize=7)
        fig.tight_layout()
        rep.figure(fig, "rve_convergence", "RVE-size convergence: the spread over seeds against RVE size and "
                                           "against the cost of one sample (what accuracy costs in time).")
        rep.table("RVE-size convergence", ["parameter", "grains", "mean", "std", "rel. spread", "suite wall s",
                                           "samples"], rows)


def _curve_axes(test, a, cols):
    def col(name):
        return cols.index(name) if name in cols else None

    if test == "M":
        return a[:, 0], a[:, col("pressure_pa") or 8], "fluid content zeta (-)", "pore pressure (Pa)"
    if test == "G":
        return (a[:, col("eps_xx")] - a[:, col("eps_yy")], -(a[:, col("sigma_xx_pa")] - a[:, col("sigma_yy_pa")]) / 2,
                "eps_xx - eps_yy", "shear stress (Pa)")
    if test == "alpha":
        return a[:, col("pressure_pa")], a[:, col("eps_v")], "confining = pore pressure increment (Pa)", "eps_v"
    return a[:, col("eps_v")], a[:, col("sigma_m_pa")], "eps_v (compression +)", "sigma_m (Pa)"
