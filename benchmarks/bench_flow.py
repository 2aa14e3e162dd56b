"""Benchmark of the coupled flow part per pore-step: geometry (pore areas), conductances, assembly + solve,
pressure forces; on random packings of 1k / 10k / 100k grains with water (Kf = 2.2 GPa) at the DEM step.

Modes: conductances refreshed every step, or every 100 steps; solvers compared in one table (SuperLU-factor
preconditioned CG warm-started = the default, Jacobi CG, a direct factorisation every step).  Grains move by a
small random velocity each step (quasi-static DEM-like motion, 1e-5 radius per step), outside the timed part.

    python benchmarks/bench_flow.py --sizes 1000 10000 100000 --steps 200

Prints a table and, as the last line, one JSON object with the figures.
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
MU = 1e-3


def packing(n, seed=0, phi=0.5):
    L = np.sqrt(n * np.pi * R * R / phi)
    box = np.array([0.0, L, 0.0, L])
    pos, rad = rsa_disks(n, box, R, seed=seed, polydispersity=0.2, max_tries=2000)
    return box, pos, rad


def run(box, pos, rad, steps, refresh, solver, dt=1e-7, drained=True, seed=1, warm=5):
    t0 = time.perf_counter()
    net = build_network(pos, rad, walls=box)
    t_net = time.perf_counter() - t0
    geo = PoreGeometry(net, rad, w0=1e-3 * R, v_floor=1e-4 * R * R)
    geo.update_positions(pos, wallpos=box)
    geo.update_areas()
    geo.update_conductances(MU)
    n = net.n_pores
    fs = FlowSolver(n, net.th_tri, KF, MU, solver=solver)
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
    tim = {"geometry": 0.0, "conductance": 0.0, "solve": 0.0, "forces": 0.0}
    iters = []
    for k in range(steps + warm):
        x += vel * dt
        if k == warm:
            tim = {kk: 0.0 for kk in tim}
            iters = []
            fs.n_factor = 0
        a = time.perf_counter()
        geo.update_positions(x, wallpos=box)
        geo.update_areas()
        b = time.perf_counter()
        if k % refresh == 0:
            geo.update_conductances(MU)
        c = time.perf_counter()
        fs.step(dt, p, m, V_old, geo.area, geo.cond, fixed, pf, src)
        V_old[:] = geo.area
        d = time.perf_counter()
        F[:] = 0.0
        pressure_forces(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, net.edge_wall, p, F, WF)
        e = time.perf_counter()
        tim["geometry"] += b - a
        tim["conductance"] += c - b
        tim["solve"] += d - c
        tim["forces"] += e - d
        iters.append(fs.last_iters)
    tot = sum(tim.values())
    per = {kk: v / steps / n * 1e6 for kk, v in tim.items()}
    return dict(grains=len(rad), pores=n, us_per_pore_step=tot / steps / n * 1e6, parts=per,
                iters=float(np.mean(iters)), factorisations=fs.n_factor, build_s=t_net,
                ms_per_step=tot / steps * 1e3)


def coupled(n=1000, steps=300, repeats=3, fluid_kw=None, seed=0):
    """ms per coupled DEM + fluid step against the dry DEM step on the same compacted packing (same process,
    same dt).  Returns dict."""
    from workflows.jobs.fluid_job import FLUID, add_fluid, dense_packing

    sim = dense_packing(grains=n, seed=seed)
    state = sim.state_dict()
    dt = sim.dt

    def timed():
        best = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            sim.step(steps)
            best.append((time.perf_counter() - t0) / steps * 1e3)
        return float(np.median(best))

    sim.step(20)
    dry = timed()
    sim.load_state_dict(state)
    fd = FLUID.defaults()
    fd.update(fluid_kw or {})
    fl = add_fluid(sim, fd, boundary={"y_max": "drained"})
    sim.dt = dt                      # same step as the dry run (cost per step is what is compared)
    sim.step(20)
    wet = timed()
    return dict(grains=n, pores=fl.net.n_pores, dry_ms=dry, coupled_ms=wet, fluid_ms=wet - dry,
                fluid_us_per_pore_step=(wet - dry) * 1e3 / fl.net.n_pores, iters=fl.solver.last_iters,
                rebuilds=fl.n_rebuilds, yade_ms="2.3-3.1")


def accuracy(grains=120, t_end_tc=0.6, seed=0):
    """Consolidation error (max |s - s_Terzaghi| / s_inf for Tv >= 0.02) against wall time over the knobs."""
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
        rows.append(dict(knob=name, grains=pk["grains"], err=out["err"], deep_p_err=abs(out["p_deep0"] / 2e4 - 1),
                         wall_s=wall))
        print(f"accuracy {name:>22s}: settlement error {out['err']:.4f} of s_inf, deep p error "
              f"{rows[-1]['deep_p_err']:.4f}, wall {wall:.1f} s", flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--solvers", nargs="+", default=["lu-pcg", "jacobi-pcg", "direct"])
    ap.add_argument("--direct-max", type=int, default=10000, help="largest size for the direct solver")
    ap.add_argument("--jacobi-max", type=int, default=10000, help="largest size for Jacobi CG")
    ap.add_argument("--coupled", type=int, default=1000, help="grains of the coupled-step benchmark (0 = skip)")
    ap.add_argument("--accuracy", action="store_true", help="only the consolidation accuracy-cost table")
    ap.add_argument("--plot", default="", help="with --accuracy: save error-vs-wall-time plot to this PNG")
    a = ap.parse_args(argv)
    if a.accuracy:
        acc = accuracy()
        print()
        print("| knob | grains | settlement error / s_inf | deep p error | wall s |")
        print("|---|---|---|---|---|")
        for r in acc:
            print(f"| {r['knob']} | {r['grains']} | {r['err']:.4f} | {r['deep_p_err']:.4f} | {r['wall_s']:.1f} |")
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
    for s in a.solvers:
        run(box, pos, rad, 3, 1, s, warm=1)
    rows = []
    for n in a.sizes:
        box, pos, rad = packing(n)
        for s in a.solvers:
            if s == "direct" and n > a.direct_max or s == "jacobi-pcg" and n > a.jacobi_max:
                continue
            for refresh in (1, 100):
                if s != "lu-pcg" and refresh == 100:
                    continue
                steps = a.steps if s == "lu-pcg" else max(10, a.steps // 10)
                r = run(box, pos, rad, steps, refresh, s)
                r.update(solver=s, refresh=refresh, steps=steps)
                rows.append(r)
                print(f"{n:>7d} {r['pores']:>7d} {s:>11s} refresh={refresh:<4d} {r['us_per_pore_step']:8.3f} us/pore-step "
                      f"({r['ms_per_step']:8.3f} ms/step; geom {r['parts']['geometry']:.3f} cond "
                      f"{r['parts']['conductance']:.3f} solve {r['parts']['solve']:.3f} forces "
                      f"{r['parts']['forces']:.3f}; CG iters {r['iters']:.1f}, factorisations {r['factorisations']})",
                      flush=True)
    cpl = []
    if a.coupled:
        for ce in (1, 100):
            c = coupled(a.coupled, fluid_kw={"residual_aperture_m": 1e-5, "conductance_every": ce})
            c["conductance_every"] = ce
            cpl.append(c)
            print(f"coupled {c['grains']} grains / {c['pores']} pores, conductances every {ce}: "
                  f"{c['coupled_ms']:.3f} ms per coupled step (dry DEM {c['dry_ms']:.3f} ms; fluid part "
                  f"{c['fluid_ms']:.3f} ms = {c['fluid_us_per_pore_step']:.3f} us/pore-step); Yade 2.3-3.1 ms",
                  flush=True)
    print()
    print("| grains | pores | solver | conductances every | us/pore-step | ms/step | geometry | conductance | solve | forces | CG iters | factorisations |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        pp = r["parts"]
        print(f"| {r['grains']} | {r['pores']} | {r['solver']} | {r['refresh']} | {r['us_per_pore_step']:.3f} | "
              f"{r['ms_per_step']:.3f} | {pp['geometry']:.3f} | {pp['conductance']:.3f} | {pp['solve']:.3f} | "
              f"{pp['forces']:.3f} | {r['iters']:.1f} | {r['factorisations']} |")
    if cpl:
        print()
        print("| coupled step | grains | pores | conductances every | coupled ms | dry DEM ms | fluid ms | Yade ms |")
        print("|---|---|---|---|---|---|---|---|")
        for c in cpl:
            print(f"| | {c['grains']} | {c['pores']} | {c['conductance_every']} | {c['coupled_ms']:.3f} | "
                  f"{c['dry_ms']:.3f} | {c['fluid_ms']:.3f} | 2.3-3.1 |")
    print(json.dumps({"bench": "flow", "rows": rows, "coupled": cpl}))


if __name__ == "__main__":
    main()
