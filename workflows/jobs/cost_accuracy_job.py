"""Job ``cost-accuracy``: what accuracy costs in time across the scales of the multiscale column.

The reference is the ``multiscale`` job's column (``multiscale_job``: a packing, its measured parameters, the
continuum column on them, the grain-scale column).  Each knob is varied alone from the reference setting (the
first value of each list) and the cross-check is recomputed:

* grain scale: ``pressure_every`` (the fluid's pressure solve every n DEM steps): the grain column is rerun;
* parameters ("grains per RVE" and "number of seeds"): the parameters are measured again, the same way as the
  multiscale job's ``parameters`` stage (drained load step + Darcy solve on a walled packing: our representative
  volume for the column), on fresh packings (seeds the column does not use): ``parameter_grains`` grains with
  one seed, or ``parameter_seeds`` seeds (their mean) at the column's grain count; the continuum runs on them
  with the reference column's geometry; the cost is the wall time of making and measuring the packings; the
  knob's reference is its largest value.  This is the situation of a bed-scale model, whose parameters come from
  volumes other than the bed itself: the knob's error is that of the estimate, sample scatter included;
* continuum: ``continuum_ny`` (cells along the column) and ``continuum_growth`` (time-step growth).

(The reference of the continuum knobs and of ``pressure_every`` is the first value of each list.)  Error of a
setting: its cross-check errors (settlement, fraction of s_final over Tv >= tv_min; pressure, fraction
of the load), and the change ``d`` of each against the reference.  Error budget of the cross-check (stated
model): ``e_total = e_ref + sum over knobs of d_knob`` (a conservative bound: the knobs' errors add; the root of
the sum of squares is given beside it), where ``e_ref`` is the reference's own cross-check error (the scales'
model difference) and ``d_knob`` the change from moving that knob to its cheapest setting.  Accuracy bought per
second of a knob: ``d_knob / (wall_ref - wall_cheapest)``, the error its reference setting removes per second it
costs; the knob with the largest value is reported as the best buy.

Writes ``/cost_accuracy/runs`` (knob id, value, wall s, settlement err, pressure err; knob ids 0 pressure_every,
1 continuum ny, 2 continuum growth, 3 parameter grains, 4 parameter seeds), ``/cost_accuracy/<knob>``,
``/cost_accuracy/budget`` and attrs on ``/cost_accuracy`` (budget figures, ``best_knob``).
"""
from __future__ import annotations

import logging
import time

import numpy as np

from workflows.jobs.fluid_setup import FLUID, PACKING
from workflows.jobs.multiscale_columns import (_slab_pressures, compare, continuum_column, continuum_times, derived,
                                               grain_column, make_packing, measure_parameters, schedule)
from workflows.jobs.multiscale_job import CONT, MULTI, _preload_pa, _stage, stage_packing, stage_parameters, wall_load
from workflows.report import pyplot
from workflows.schema import Key, Section

log = logging.getLogger(__name__)

COST = Section("cost_accuracy", [
    Key("pressure_every", "ints", [1, 2, 4], "grain-scale pressure solve every n DEM steps", lo=1),
    Key("continuum_ny", "ints", [80, 20, 5], "continuum cells along the column", lo=2),
    Key("continuum_growth", "floats", [1.2, 1.6, 2.2], "continuum step growth", lo=1.0, hi=2.3),
    Key("parameter_grains", "ints", [], "grains of the fresh packings the parameters are measured on (grains per "
        "RVE), one seed each; [] = skip this knob; its reference is the largest value", lo=10, hi=200000),
    Key("parameter_seeds", "ints", [], "number of fresh packings (seeds) the parameters are averaged over, at the "
        "column's grain count; [] = skip this knob; its reference is the largest value", lo=1, hi=64),
], doc="knobs swept by the cost-accuracy study (the first of each list is the reference; for the parameter knobs "
       "the largest)")

KNOBS = {0: "pressure_every", 1: "continuum_ny", 2: "continuum_growth", 3: "parameter_grains",
         4: "parameter_seeds"}
LABELS = {0: "grain pressure_every", 1: "continuum ny", 2: "continuum growth", 3: "parameter grains (RVE size)",
          4: "parameter seeds"}


def _parameters_on(s, par_ref, grains, seeds, seed0):
    """Parameters measured on ``seeds`` fresh packings of ``grains`` grains (mean), with the reference column's
    geometry (H, H_box, W, dt) so that the continuum column is the same column."""
    m = s["multiscale"]
    pk = dict(s["packing"], grains=int(grains))
    vals = [measure_parameters(make_packing(pk, seed0 + i, _preload_pa(m)), pk, s["fluid"], m["load_pa"],
                               m["stiffness_layers"], m["oedometric_increments"]) for i in range(int(seeds))]
    out = dict(par_ref)
    layer_keys = [k for k in vals[0] if k.startswith("E_layer")]
    for key in ["E_oed_pa", "permeability_m2", "porosity", "M_pa", "volume_coupling"] + layer_keys:
        out[key] = float(np.mean([v[key] for v in vals]))
    return out


def run_cost(ctx) -> None:
    s = ctx.scene
    m, cfg, ca = s["multiscale"], s["continuum"], s["cost_accuracy"]
    state = ctx.checkpoint_load() or {}
    pstate = _stage(ctx, state, "packing", lambda: stage_packing(ctx))
    par = {k: float(v) for k, v in _stage(ctx, state, "parameters", lambda: stage_parameters(ctx, pstate)).items()}
    sch = schedule(par, m)
    tol, load = m["tolerance"], m["load_pa"]
    rows = []   # knob id, value, wall s, settlement err, pressure err
    grains = {}
    for pe in ctx.progress(ca["pressure_every"], desc="grain-scale knob"):
        fluid = dict(s["fluid"], pressure_every=int(pe))

        def fn(fluid=fluid, pe=pe):
            from grainscale.errors import InstabilityError

            t0 = time.perf_counter()
            try:
                g = grain_column(pstate, s["packing"], fluid, load, par, sch, m["slabs"])
            except InstabilityError as exc:    # a knob setting past the coupling's stability: recorded, not fatal
                log.warning("cost-accuracy: pressure_every = %d went unstable: %s", pe, exc)
                return {"unstable": 1.0, "wall": time.perf_counter() - t0}
            g["wall"] = time.perf_counter() - t0
            return g
        grains[pe] = _stage(ctx, state, f"grain_pe{pe}", fn)
    ref_g = grains[ca["pressure_every"][0]]
    if "unstable" in ref_g:
        raise ValueError(f"[cost_accuracy] pressure_every = {ca['pressure_every'][0]}: the reference setting went "
                         "unstable; expected a stable first value (1)")
    times = continuum_times(par, sch, cfg)
    hist = wall_load(ref_g, m)          # every continuum run carries the reference column's wall load
    conts = {}
    for knob, vals in (("ny", ca["continuum_ny"]), ("growth", ca["continuum_growth"])):
        for v in ctx.progress(vals, desc=f"continuum {knob}"):
            t0 = time.perf_counter()
            kw = {"ny": int(v)} if knob == "ny" else {"growth": float(v)}
            _, sol, settle, s_final = continuum_column(par, load, cfg, times=times, load_history=hist, **kw)
            conts[(knob, v)] = (sol, settle, s_final, time.perf_counter() - t0)
    ref_sol, ref_settle, ref_sf, _ = conts[("ny", ca["continuum_ny"][0])]
    for pe, g in grains.items():
        if "unstable" in g:
            rows.append([0, pe, float(g["wall"]), -1.0, -1.0])    # -1: unstable (no error to measure)
            continue
        cs, cp, _ = compare(g, ref_sol.times, ref_settle, _slab_pressures(ref_sol, par["W_m"]), par, ref_sf, load, tol,
                            m["tv_min"])
        rows.append([0, pe, float(g["wall"]), cs.value, cp.value])
    for (knob, v), (sol, settle, sf, wall) in conts.items():
        cs, cp, _ = compare(ref_g, sol.times, settle, _slab_pressures(sol, par["W_m"]), par, sf, load, tol, m["tv_min"])
        rows.append([1 if knob == "ny" else 2, v, wall, cs.value, cp.value])
    # parameter knobs: fresh packings; the reference of these knobs is their largest value (most grains, most
    # seeds), stored first so that every knob's reference row leads its block
    n_ref = int(s["packing"]["grains"])
    for kid, key in ((3, "parameter_grains"), (4, "parameter_seeds")):
        for v in ctx.progress(sorted(ca[key], reverse=True), desc=key.replace("_", " ")):
            g_n, n_s = (v, 1) if kid == 3 else (n_ref, v)

            def fn(g_n=g_n, n_s=n_s):
                t0 = time.perf_counter()
                p = _parameters_on(s, par, g_n, n_s, ctx.seed + 1000)
                p["wall"] = time.perf_counter() - t0
                return p
            p = {k: float(x) for k, x in _stage(ctx, state, f"{key}_{v}", fn).items()}
            _, sol, settle, sf = continuum_column(p, load, cfg, times=times, load_history=hist)
            cs, cp, _ = compare(ref_g, sol.times, settle, _slab_pressures(sol, par["W_m"]), par, sf, load, tol,
                                m["tv_min"])
            rows.append([kid, v, p["wall"], cs.value, cp.value])
    arr = np.array(rows, float)
    res = ctx.results
    res.put("/cost_accuracy/runs", arr, columns="knob (0 pressure_every, 1 continuum ny, 2 continuum growth, "
            "3 parameter grains, 4 parameter seeds), value, wall s, settlement err, pressure err")
    res.attrs("/multiscale", **par, **derived(par))
    budget = error_budget(arr)
    for kid, name in KNOBS.items():
        sub = arr[arr[:, 0] == kid]
        if not len(sub):
            continue
        ref = sub[0]
        dse = np.where(sub[:, 3] >= 0, np.abs(sub[:, 3] - ref[3]), -1.0)
        dpe = np.where(sub[:, 4] >= 0, np.abs(sub[:, 4] - ref[4]), -1.0)
        res.put(f"/cost_accuracy/{name}", np.column_stack([sub[:, 1], sub[:, 2], dse, dpe]),
                columns="value, wall s, |d settlement err|, |d pressure err| vs the reference (-1: unstable)")
    res.put("/cost_accuracy/budget", budget["rows"], columns="knob id, cheapest value, d settlement err, "
            "d pressure err, wall s saved, settlement err removed per second of the reference setting (-1: saves no "
            "time)")
    res.attrs("/cost_accuracy", **{k: v for k, v in budget.items() if k != "rows"})
    ref_cs = arr[0, 3]
    res.check("cost_accuracy_reference_settlement", float(ref_cs), tol, bool(ref_cs <= tol),
              "reference setting's settlement cross-check error", comparison="<=")
    res.flush()


def error_budget(arr: np.ndarray) -> dict:
    """The cross-check error budget of ``/cost_accuracy/runs`` rows (module docstring): for each knob its
    cheapest stable setting's error changes ``d`` and the wall time it saves; totals linear and root-sum-square;
    the knob whose reference setting removes the most settlement error per second."""
    rows = []
    ref0 = arr[0]
    for kid in KNOBS:
        sub = arr[(arr[:, 0] == kid) & (arr[:, 3] >= 0)]
        if len(sub) < 2:
            continue
        ref = sub[0]
        cheap = sub[1 + int(np.argmin(sub[1:, 2]))]
        ds, dp = abs(cheap[3] - ref[3]), abs(cheap[4] - ref[4])
        saved = ref[2] - cheap[2]
        per_s = ds / saved if saved > 0 else -1.0      # -1: the cheapest setting saves no time
        rows.append([kid, cheap[1], ds, dp, saved, per_s])
    rows = np.array(rows, float).reshape(-1, 6)
    out = dict(rows=rows, reference_settlement_err=float(ref0[3]), reference_pressure_err=float(ref0[4]))
    if len(rows):
        out.update(budget_settlement_linear=float(ref0[3] + rows[:, 2].sum()),
                   budget_settlement_rss=float(ref0[3] + np.sqrt((rows[:, 2] ** 2).sum())),
                   budget_pressure_linear=float(ref0[4] + rows[:, 3].sum()),
                   budget_pressure_rss=float(ref0[4] + np.sqrt((rows[:, 3] ** 2).sum())),
                   cheapest_wall_saved_s=float(rows[:, 4].sum()))
        out["best_knob"] = KNOBS[int(rows[int(np.argmax(rows[:, 5])), 0])]
    return out


def report_cost(h5, rep) -> None:
    plt = pyplot()

    if "cost_accuracy/runs" not in h5:
        rep.section("Cost-accuracy", "no /cost_accuracy results")
        return
    arr = h5["cost_accuracy/runs"][()]
    rep.section("Accuracy against cost", "Each knob varied alone from the reference (first row of each); "
                "error -1: the setting went unstable.")
    rep.table("Runs", ["knob", "value", "wall s", "settlement err", "pressure err"],
              [[LABELS[int(r[0])], r[1], r[2], r[3], r[4]] for r in arr])
    if "cost_accuracy/budget" in h5:
        b = h5["cost_accuracy/budget"][()]
        a = h5["cost_accuracy"].attrs
        rep.table("Error budget (each knob at its cheapest setting)",
                  ["knob", "cheapest value", "d settlement err", "d pressure err", "wall s saved",
                   "settlement err per s"], [[LABELS[int(r[0])], r[1], r[2], r[3], r[4], r[5]] for r in b])
        if "budget_settlement_linear" in a:
            rep.table("Budget totals", ["quantity", "value"], [
                ["reference settlement err", float(a["reference_settlement_err"])],
                ["all knobs cheapest: settlement err (linear / rss)",
                 f"{float(a['budget_settlement_linear']):.4g} / {float(a['budget_settlement_rss']):.4g}"],
                ["reference pressure err", float(a["reference_pressure_err"])],
                ["all knobs cheapest: pressure err (linear / rss)",
                 f"{float(a['budget_pressure_linear']):.4g} / {float(a['budget_pressure_rss']):.4g}"],
                ["best accuracy per second", str(a.get("best_knob", "-"))]])
    fig, ax = plt.subplots(figsize=(6, 4))
    for k, n in LABELS.items():
        sub = arr[(arr[:, 0] == k) & (arr[:, 3] >= 0)]
        if len(sub):
            ax.plot(sub[:, 2], sub[:, 3], "o-", label=n)
    ax.set_xscale("log")
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel("settlement cross-check error")
    ax.legend()
    rep.figure(fig, "cost_accuracy", "Cross-check settlement error against wall time per knob.")


SECTIONS = [PACKING, FLUID, MULTI, CONT, COST]
JOBS = {"cost-accuracy": (SECTIONS, ("packing", "fluid", "multiscale", "continuum", "cost_accuracy"), run_cost,
                          report_cost)}
