"""Benchmark of the coupled flow part per pore-step: geometry (pore areas), conductances, assembly + solve,
pressure forces; on random packings of 1k / 10k / 100k grains with water (Kf = 2.2 GPa) at the DEM step.

Modes: conductances refreshed every step, or every 100 steps; solvers compared in one table (CG warm-started and
preconditioned by the built-in supernodal Cholesky factor = the default "cholesky-pcg", the same preconditioned by
SuperLU's LU factor "lu-pcg" (both refresh intervals, same process), Jacobi CG, a direct factorisation every
step).  Grains move by a small random velocity each step (quasi-static DEM-like motion, 1e-5 radius per step),
outside the timed part.

    python benchmarks/bench_flow.py --sizes 1000 10000 100000 --steps 200

Times are CPU (process_time: the machine is shared) and wall, per pore-step: means over the timed steps (any
refactorisation inside them included) and medians.  The "baseline" rows run the same solver code on the network
in Qhull's numbering with SuperLU's MMD ordering, in the same process: they isolate what the spatial numbering and
the nested-dissection ordering bring (everything else is the same in both).  The forces are the chord rule plus
the throat shear, as in FluidEffect.  The coupled step is timed for the current model and, in the same process,
for the model without the throat shear and with PFC damping (rows "previous").  Prints a table, the speed bars
(CPU time at the largest size: 0.3 us per pore-step with conductances refreshed every 100 steps, 0.8 us refreshed
every step) and, as the last line, one JSON object with the figures.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from grainscale.fluid_flow import FlowSolver  # noqa: E402
from grainscale.fluid_forces import pressure_forces  # noqa: E402
from grainscale.pore_geometry import PoreGeometry  # noqa: E402
from grainscale.pore_network import build_network, rsa_disks  # noqa: E402

R = 1e-4
KF = 2.2e9
FACTOR_PCG = ("cholesky-pcg", "lu-pcg")      # factor-preconditioned CG: timed at every refresh interval
MU = 1e-3


def packing(n, seed=0, phi=0.5):
    L = np.sqrt(n * np.pi * R * R / phi)
    box = np.array([0.0, L, 0.0, L])
    pos, rad = rsa_disks(n, box, R, seed=seed, polydispersity=0.2, max_tries=2000)
    return box, pos, rad


def run(box, pos, rad, steps, refresh, solver, dt=1e-7, drained=True, seed=1, warm=5, spatial_sort=True,
        ordering="auto"):
    """One timed run: ``steps`` pore-steps after ``warm`` untimed ones.  Per step, wall (perf_counter) and CPU
    (process_time) time of each stage; returns means (refactorisations included, amortised) and medians.  With
    conductances refreshed every ``refresh`` > 1 steps the timed window starts at a refresh (``warm`` raised to
    ``refresh``), so that it holds whole refresh periods, each with the refactorisation its refresh causes (a
    window that ended a few steps after a refresh would count the stale factor's extra iterations but not the
    factorisation that replaces it)."""
    if refresh > 1:
        warm = max(warm, refresh)
    t0 = time.perf_counter()
    net = build_network(pos, rad, walls=box, spatial_sort=spatial_sort)
    t_net = time.perf_counter() - t0
    geo = PoreGeometry(net, rad, w0=1e-3 * R, v_floor=1e-4 * R * R)
    geo.update_positions(pos, wallpos=box)
    geo.update_areas()
    geo.update_conductances(MU)
    n = net.n_pores
    fs = FlowSolver(n, net.th_tri, KF, MU, solver=solver, xy=geo.centroids(), ordering=ordering)
    fixed = np.zeros(n, dtype=np.bool_)
    if drained:
        fixed[net.wall_pores(3)] = True
    pf = np.zeros(n)
    src = np.zeros(n)
    p = np.zeros(n)
    m = geo.area.copy()
    V_old = geo.area.copy()
    F = np.zeros((len(rad), 2))
    WF = np.zeros((4, 2))
    rng = np.random.default_rng(seed)
    vel = rng.normal(size=pos.shape) * 1e-5 * R / dt
    x = pos.copy()
    stages = ("geometry", "conductance", "solve", "forces")
    wall = np.zeros((steps, 4))
    cpu = np.zeros((steps, 4))
    iters = []
    t_first_factor = 0.0
    for k in range(steps + warm):
        x += vel * dt
        if k == warm:
            fs.n_factor = 0
        tw = [time.perf_counter()]
        tc = [time.process_time()]
        geo.update_positions(x, wallpos=box)
        geo.update_areas()
        tw.append(time.perf_counter())
        tc.append(time.process_time())
        if k % refresh == 0:
            geo.update_conductances(MU)
        tw.append(time.perf_counter())
        tc.append(time.process_time())
        fs.step(dt, p, m, V_old, geo.area, geo.cond, fixed, pf, src, horizon=refresh - k % refresh)
        V_old[:] = geo.area
        tw.append(time.perf_counter())
        tc.append(time.process_time())
        F[:] = 0.0
        pressure_forces(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, net.edge_wall, p, F, WF, False,
                        net.vwall)      # chord rule + throat shear, as FluidEffect
        tw.append(time.perf_counter())
        tc.append(time.process_time())
        if k == 0:
            t_first_factor = fs._t_factor
        if k >= warm:
            wall[k - warm] = np.diff(tw)
            cpu[k - warm] = np.diff(tc)
            iters.append(fs.last_iters)
    # the factor's fill and the cost of one application of it (the only stage whose cost per pore is expected to
    # grow with n: nnz(L) / n ~ log n for a planar graph), outside the timed steps
    fill = sweep_ns = None
    fac = getattr(fs, "_fac", None)
    if hasattr(fac, "solve_dot"):
        r = rng.normal(size=n)
        z = np.zeros(n)
        ts = []
        for _ in range(7):
            t0 = time.process_time()
            fac.solve_dot(r, z)
            ts.append(time.process_time() - t0)
        fill = fac.nnz / n
        sweep_ns = float(np.median(ts)) / fac.nnz * 1e9
    us = 1e6 / n
    out = dict(grains=len(rad), pores=n, solver=solver, refresh=refresh, steps=steps,
               spatial_sort=bool(spatial_sort), ordering=fs.ordering if solver != "direct" else "mmd",
               wall_mean=float(wall.sum(1).mean() * us), wall_median=float(np.median(wall.sum(1)) * us),
               cpu_mean=float(cpu.sum(1).mean() * us), cpu_median=float(np.median(cpu.sum(1)) * us),
               parts_cpu_mean={s: float(cpu[:, i].mean() * us) for i, s in enumerate(stages)},
               iters=float(np.mean(iters)), factorisations=fs.n_factor, first_factor_s=t_first_factor,
               order_s=fs.t_order, build_s=t_net, factor_nnz_per_pore=fill, sweep_ns_per_nnz=sweep_ns)
    out["us_per_pore_step"] = out["cpu_mean"]
    out["ms_per_step"] = out["cpu_mean"] * n * 1e-3
    return out


def coupled(n=1000, steps=300, repeats=5, fluid_kw=None, seed=0, throat_shear=True):
    """ms per coupled DEM + fluid step against the dry DEM step on the same compacted packing (same process,
    same dt: the DEM's own, or the smaller step that ``add_fluid`` sets when the fluid coupling needs it, for both
    runs).  ``throat_shear=False`` with ``fluid_kw["damping_reference"] = "rest"``: the model without the throat
    shear and with damping relative to rest (the baseline of their cost).  Returns dict."""
    from workflows.jobs.fluid_job import FLUID, add_fluid, dense_packing

    sim = dense_packing(grains=n, seed=seed)
    state = sim.state_dict()
    damping = sim.damping
    dt_dem = sim.dt

    def timed():
        # CPU time (the machine is shared), median and minimum of the repeats (ms per step)
        ts = []
        for _ in range(repeats):
            t0 = time.process_time()
            sim.step(steps)
            ts.append((time.process_time() - t0) / steps * 1e3)
        return float(np.median(ts)), float(np.min(ts))

    fd = FLUID.defaults()
    fd.update(fluid_kw or {})
    fl = add_fluid(sim, fd, boundary={"y_max": "drained"}, throat_shear=throat_shear)
    dt = sim.dt                      # <= dt_dem: the fluid coupling's stable step when it is smaller
    sim.step(20)
    it0, nf0 = fl.solver.total_iters, fl.solver.n_factor
    wet, wet_min = timed()
    pores, rebuilds = fl.net.n_pores, fl.n_rebuilds
    iters = (fl.solver.total_iters - it0) / (steps * repeats)
    factorisations = fl.solver.n_factor - nf0
    # the dry run: same packing, same step, no fluid
    sim.effects.remove(fl)
    sim.load_state_dict(state)
    sim.damping = damping
    sim.dt = dt
    sim._forces_valid = False
    sim.step(20)
    dry, dry_min = timed()
    return dict(grains=n, pores=pores, dry_ms=dry, coupled_ms=wet, coupled_min_ms=wet_min, dry_min_ms=dry_min,
                fluid_ms=wet - dry, fluid_us_per_pore_step=(wet - dry) * 1e3 / pores, iters_per_step=iters,
                factorisations=factorisations, steps=steps * repeats, rebuilds=rebuilds, dt_s=dt, dt_dem_s=dt_dem,
                yade_ms="2.3-3.1")


def accuracy(grains=200, t_end_tc=1.0, seed=0):
    """Consolidation errors against wall time over the knobs, Terzaghi for the load the wall applied: the
    settlement error (max |s - s_Terzaghi| / s_inf for Tv >= 0.02), the deep pressure after loading (|p_deep0 -
    p_ana0| / q, the scene's check: the two plateaus) and the largest deviation of the deep pressure curve
    (Tv >= 0.02, fraction of the load)."""
    from workflows.jobs.fluid_job import FLUID, PACKING, run_consolidation

    base = FLUID.defaults()
    base["residual_aperture_m"] = 1e-5
    knobs = [("baseline", {}), ("conductance_every=10", {"conductance_every": 10}),
             ("conductance_every=100", {"conductance_every": 100}), ("pressure_every=5", {"pressure_every": 5}),
             ("solver_rtol=1e-3", {"solver_rtol": 1e-3}), ("rebuild_tol=0.2", {"rebuild_tol": 0.2}),
             ("grains x2", {"_grains": 2 * grains})]
    rows = []
    for name, kw in knobs:
        fd = dict(base)
        fd.update({k: v for k, v in kw.items() if not k.startswith("_")})
        pk = PACKING.defaults()
        pk.update(grains=kw.get("_grains", grains), aspect=2.0)
        t0 = time.perf_counter()
        out = run_consolidation(pk, fd, 2e4, t_end_tc, 60000, seed=seed)
        wall = time.perf_counter() - t0
        rows.append(dict(knob=name, grains=pk["grains"], err=out["err"],
                         deep_p_err=abs(out["p_deep0"] - out["p_ana0"]) / 2e4, p_curve_err=out["p_curve_err"],
                         wall_s=wall))
        print(f"accuracy {name:>22s}: settlement error {out['err']:.4f} of s_inf, deep p error "
              f"{rows[-1]['deep_p_err']:.4f}, p curve {out['p_curve_err']:.4f}, wall {wall:.1f} s", flush=True)
    return rows


def _fmt(v, spec):
    return "-" if v is None else format(v, spec)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--refresh", type=int, nargs="+", default=[1, 100], help="conductance refresh intervals")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the baseline (Qhull numbering, MMD ordering) lu-pcg rows run in the same process")
    ap.add_argument("--solvers", nargs="+", default=["cholesky-pcg", "lu-pcg", "jacobi-pcg", "direct"])
    ap.add_argument("--direct-max", type=int, default=10000, help="largest size for the direct solver")
    ap.add_argument("--jacobi-max", type=int, default=10000, help="largest size for Jacobi CG")
    ap.add_argument("--coupled", type=int, default=1000, help="grains of the coupled-step benchmark (0 = skip)")
    ap.add_argument("--accuracy", action="store_true", help="only the consolidation accuracy-cost table")
    ap.add_argument("--plot", default="", help="with --accuracy: save error-vs-wall-time plot to this PNG")
    ap.add_argument("--acc-grains", type=int, default=200, help="with --accuracy: grains of the reference column")
    a = ap.parse_args(argv)
    if a.accuracy:
        acc = accuracy(grains=a.acc_grains)
        print()
        print("| knob | grains | settlement error / s_inf | deep p after loading | deep p curve | wall s |")
        print("|---|---|---|---|---|---|")
        for r in acc:
            print(f"| {r['knob']} | {r['grains']} | {r['err']:.4f} | {r['deep_p_err']:.4f} | {r['p_curve_err']:.4f} "
                  f"| {r['wall_s']:.1f} |")
        if a.plot:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            fig, ax = plt.subplots(figsize=(6.5, 4))
            for r in acc:
                ax.plot(r["wall_s"], 100 * r["err"], "o")
                ax.annotate(r["knob"], (r["wall_s"], 100 * r["err"]), fontsize=8, xytext=(4, 2),
                            textcoords="offset points")
            ax.set_xlabel("wall time (s)")
            ax.set_ylabel("settlement error, % of final settlement")
            ax.set_title("consolidation: error against cost over the knobs")
            fig.savefig(a.plot, dpi=110, bbox_inches="tight")
        print(json.dumps({"bench": "flow-accuracy", "rows": acc}))
        return
    # JIT warm-up on a small problem
    box, pos, rad = packing(200)
    for sv in a.solvers:
        run(box, pos, rad, 3, 1, sv, warm=1)
    run(box, pos, rad, 3, 1, "lu-pcg", warm=1, spatial_sort=False, ordering="mmd")
    variants = [("cholesky-pcg", True, "auto", "new")]
    if not a.no_baseline:
        variants.append(("lu-pcg", False, "mmd", "baseline"))
    variants += [(sv, True, "auto", "new") for sv in a.solvers if sv != "cholesky-pcg"]
    rows = []
    for n in a.sizes:
        box, pos, rad = packing(n)
        for sv, srt, order, tag in variants:
            if sv == "direct" and n > a.direct_max or sv == "jacobi-pcg" and n > a.jacobi_max:
                continue
            for refresh in a.refresh:
                if sv not in FACTOR_PCG and refresh != 1:
                    continue
                steps = a.steps if sv in FACTOR_PCG else max(10, a.steps // 10)
                la = os.getloadavg()[0]
                r = run(box, pos, rad, steps, refresh, sv, spatial_sort=srt, ordering=order)
                r.update(variant=tag, load=(la, os.getloadavg()[0]))
                rows.append(r)
                pp = r["parts_cpu_mean"]
                print(f"{n:>7d} {r['pores']:>7d} {sv:>10s} {tag:>8s} refresh={refresh:<4d} CPU {r['cpu_mean']:7.3f} "
                      f"(median {r['cpu_median']:.3f}) wall {r['wall_mean']:7.3f} (median {r['wall_median']:.3f}) "
                      f"us/pore-step; geom {pp['geometry']:.3f} cond {pp['conductance']:.3f} solve {pp['solve']:.3f} "
                      f"forces {pp['forces']:.3f}; CG iters {r['iters']:.2f}, factorisations {r['factorisations']}, "
                      f"first factor {r['first_factor_s']:.2f} s; load {la:.2f}-{r['load'][1]:.2f}", flush=True)
    cpl = []
    if a.coupled:
        for ce, model, sv in ((1, "current", "cholesky-pcg"), (100, "current", "cholesky-pcg"),
                              (1, "current", "lu-pcg"), (100, "current", "lu-pcg"),
                              (1, "previous", "lu-pcg"), (100, "previous", "lu-pcg")):
            prev = model == "previous"
            c = coupled(a.coupled, fluid_kw={"residual_aperture_m": 1e-5, "conductance_every": ce,
                                             "damping_reference": "rest" if prev else "neighbours",
                                             "solver": sv},
                        throat_shear=not prev)
            c["solver"] = sv
            c["conductance_every"] = ce
            c["model"] = model
            cpl.append(c)
            print(f"coupled {c['grains']} grains / {c['pores']} pores, {model} model, {sv}, conductances every {ce}: "
                  f"{c['coupled_ms']:.3f} ms per coupled step, CPU median (min {c['coupled_min_ms']:.3f}; "
                  f"{c['iters_per_step']:.2f} CG iterations per step, {c['factorisations']} factorisations in "
                  f"{c['steps']} steps; dry DEM {c['dry_ms']:.3f} ms; fluid part "
                  f"{c['fluid_ms']:.3f} ms = {c['fluid_us_per_pore_step']:.3f} us/pore-step; dt {c['dt_s']:.3g} s, "
                  f"DEM's own {c['dt_dem_s']:.3g} s); Yade 2.3-3.1 ms",
                  flush=True)
    print()
    print("| grains | pores | solver | variant | conductances every | CPU us/pore-step (mean) | CPU median | "
          "wall mean | wall median | geometry | conductance | solve | forces | CG iters | factorisations | "
          "first factor s | factor nnz / pore | sweep ns / nnz | load |")
    print("|" + "---|" * 19)
    for r in rows:
        pp = r["parts_cpu_mean"]
        print(f"| {r['grains']} | {r['pores']} | {r['solver']} | {r['variant']} | {r['refresh']} | "
              f"{r['cpu_mean']:.3f} | {r['cpu_median']:.3f} | {r['wall_mean']:.3f} | {r['wall_median']:.3f} | "
              f"{pp['geometry']:.3f} | {pp['conductance']:.3f} | {pp['solve']:.3f} | {pp['forces']:.3f} | "
              f"{r['iters']:.2f} | {r['factorisations']} | {r['first_factor_s']:.2f} | "
              f"{_fmt(r['factor_nnz_per_pore'], '.1f')} | {_fmt(r['sweep_ns_per_nnz'], '.2f')} | "
              f"{r['load'][0]:.1f}-{r['load'][1]:.1f} |")
    bars = {}
    new_rows = [r for r in rows if r["solver"] == "cholesky-pcg" and r["variant"] == "new"]
    for refresh, bar in ((100, 0.3), (1, 0.8)):
        rr = sorted((r for r in new_rows if r["refresh"] == refresh), key=lambda r: r["grains"])
        if not rr:
            continue
        big = rr[-1]
        vals = [r["cpu_mean"] for r in rr]
        bars[f"refresh_{refresh}"] = dict(largest_grains=big["grains"], cpu_us=big["cpu_mean"], bar_us=bar,
                                          met=big["cpu_mean"] <= bar, linear_ratio_max_over_min=max(vals) / min(vals),
                                          linear_met=max(vals) / min(vals) <= 1.2)
        # where the non-linearity sits: each stage's cost per pore-step, largest size over smallest, and the two
        # factors of the solve's growth (fill per pore, time per nonzero of a factor application)
        lo = rr[0]
        bars[f"refresh_{refresh}"]["stage_ratio_largest_over_smallest"] = {
            k: big["parts_cpu_mean"][k] / lo["parts_cpu_mean"][k] for k in ("geometry", "solve", "forces")}
        if big["factor_nnz_per_pore"] and lo["factor_nnz_per_pore"]:
            bars[f"refresh_{refresh}"]["fill_ratio"] = big["factor_nnz_per_pore"] / lo["factor_nnz_per_pore"]
            bars[f"refresh_{refresh}"]["sweep_ns_per_nnz_ratio"] = big["sweep_ns_per_nnz"] / lo["sweep_ns_per_nnz"]
        base = [b for b in rows if b["variant"] == "baseline" and b["refresh"] == refresh]
        for b in base:
            nr = next(r for r in rr if r["grains"] == b["grains"])
            bars[f"refresh_{refresh}"][f"speedup_vs_baseline_{b['grains']}"] = b["cpu_mean"] / nr["cpu_mean"]
        # the built-in factor against SuperLU's, same process, same network and schedule rule
        for b in rows:
            if b["solver"] == "lu-pcg" and b["variant"] == "new" and b["refresh"] == refresh:
                nr = next(r for r in rr if r["grains"] == b["grains"])
                bars[f"refresh_{refresh}"][f"speedup_vs_superlu_{b['grains']}"] = b["cpu_mean"] / nr["cpu_mean"]
    print()
    for k, v in bars.items():
        print(f"bar {k}: {v}")
    if cpl:
        print()
        print("| coupled step | solver | grains | pores | conductances every | coupled ms (CPU median) | min | "
              "CG iters / step | factorisations | dry DEM ms | fluid ms | Yade ms |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for c in cpl:
            print(f"| {c['model']} | {c['solver']} | {c['grains']} | {c['pores']} | {c['conductance_every']} | "
                  f"{c['coupled_ms']:.3f} | "
                  f"{c['coupled_min_ms']:.3f} | {c['iters_per_step']:.2f} | {c['factorisations']} / {c['steps']} | "
                  f"{c['dry_ms']:.3f} | {c['fluid_ms']:.3f} | 2.3-3.1 |")
    print(json.dumps({"bench": "flow", "rows": rows, "coupled": cpl, "bars": bars}))


if __name__ == "__main__":
    main()
