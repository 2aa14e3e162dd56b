"""Multiscale workflow benchmark: wall time of each stage of the default column (packing, parameters, continuum,
grain scale) and the cross-check errors, for the exact (direct), the SuperLU-preconditioned ("lu-pcg") and the
default Cholesky-preconditioned ("cholesky-pcg") grain-scale pressure solves (run in the same process); plus the
continuum's cost against its resolution.

    python benchmarks/bench_multiscale.py --grains 200 --repeats 2

JIT is warmed up on a small column before timing; medians of the repeats.  Last line: one JSON object.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def one(scene, mj, solver):
    from workflows.crosscheck import pressure_error, settlement_error

    pk, m, cfg = scene["packing"], scene["multiscale"], scene["continuum"]
    fluid = dict(scene["fluid"], solver=solver)
    pst, t_pack = timed(lambda: mj.make_packing(pk, scene["run"]["seed"], mj._preload_pa(m)))
    par, t_par = timed(lambda: mj.measure_parameters(pst, pk, fluid, m["load_pa"], m["stiffness_layers"],
                                                     m["oedometric_increments"]))
    sch = mj.schedule(par, m)
    times = mj.continuum_times(par, sch, cfg)
    # as the scene: the grain column first, the continuum under its wall's load
    g, t_grain = timed(lambda: mj.grain_column(pst, pk, fluid, m["load_pa"], par, sch, m["slabs"]))
    (prob, sol, settle, sf), t_cont = timed(lambda: mj.continuum_column(par, m["load_pa"], cfg, times=times,
                                                                        load_history=mj.wall_load(g, m)))
    d = mj.derived(par)
    cs = settlement_error(g["time_s"], g["settlement_m"], sol.times, settle, sf, d["c_m2_s"], par["H_m"])
    y = g["slab_centre_m"]
    cp = pressure_error(g["pressure_profiles_pa"], mj._slab_pressures(sol, par["W_m"])(g["profile_time_s"], y),
                        m["load_pa"])
    return dict(packing_s=t_pack, parameters_s=t_par, continuum_s=t_cont, grainscale_s=t_grain,
                settlement_err=cs.value, pressure_err=cp.value, steps=g["steps"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grains", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--ny", type=int, nargs="+", default=[5, 10, 20, 40, 80], help="continuum cells for the "
                    "resolution sweep")
    a = ap.parse_args()
    import workflows.jobs.multiscale_job as mj
    from workflows.api import resolve

    scene = resolve("multiscale", {"packing": {"grains": a.grains}})
    warm = resolve("multiscale", {"packing": {"grains": 40}, "multiscale": {"max_steps": 300}})
    solvers = ("direct", "lu-pcg", "cholesky-pcg")
    for solver in solvers:
        one(warm, mj, solver)
    res = {}
    for solver in solvers:
        runs = [one(scene, mj, solver) for _ in range(a.repeats)]
        res[solver] = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        res[solver]["spread_settlement_err"] = float(np.ptp([r["settlement_err"] for r in runs]))
    print(f"multiscale column, {a.grains} grains, median of {a.repeats}")
    print(f"{'solver':12s} {'packing s':>10s} {'param s':>8s} {'contin s':>9s} {'grain s':>8s} {'settle err':>11s} "
          f"{'press err':>10s}")
    for s, r in res.items():
        print(f"{s:12s} {r['packing_s']:10.2f} {r['parameters_s']:8.2f} {r['continuum_s']:9.2f} "
              f"{r['grainscale_s']:8.2f} {r['settlement_err']:11.4f} {r['pressure_err']:10.4f}")
    ratio = res["direct"]["grainscale_s"] / res["lu-pcg"]["grainscale_s"]
    ratio_c = res["direct"]["grainscale_s"] / res["cholesky-pcg"]["grainscale_s"]
    print(f"grain-scale time direct / lu-pcg: {ratio:.2f}, direct / cholesky-pcg: {ratio_c:.2f}")
    # continuum resolution: error of the continuum settlement vs the finest, against its cost
    pk, m, cfg = scene["packing"], scene["multiscale"], scene["continuum"]
    pst = mj.make_packing(pk, 0, mj._preload_pa(m))
    par = mj.measure_parameters(pst, pk, scene["fluid"], m["load_pa"])
    sch = mj.schedule(par, m)
    times = mj.continuum_times(par, sch, cfg)
    cres = []
    for ny in sorted(a.ny):
        (_, sol, settle, sf), t = timed(lambda: mj.continuum_column(par, m["load_pa"], cfg, ny=ny, times=times))
        cres.append((ny, t, settle))
    ref = cres[-1][2]
    print(f"{'ny':>4s} {'wall s':>8s} {'max |s - s_finest| / s_final':>30s}")
    rows = []
    for ny, t, s in cres:
        e = float(np.max(np.abs(s - ref)) / ref[-1])
        rows.append({"ny": ny, "wall_s": t, "settlement_dev": e})
        print(f"{ny:4d} {t:8.3f} {e:30.2e}")
    print(json.dumps({"grains": a.grains, "repeats": a.repeats, "stages": res, "direct_over_lupcg": ratio,
                      "direct_over_choleskypcg": ratio_c,
                      "continuum_ny": rows}))


if __name__ == "__main__":
    main()
