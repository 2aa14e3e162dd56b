"""Error budget of the blind chain against wall time: what each knob of the prediction costs and how much of the
blind error it can explain.

From a finished ``blind`` run (``--results``, default ``runs/blind/results.h5``: its tables, platen ratios and
columns; no grain simulation is rerun):

* continuum knobs (measured here): the prediction rerun with cells along the column ``--ny``, Picard tolerances
  ``--rtol`` and step growths ``--growth``, each varied from the scene's values with the others held.  Error:
  the largest difference to a reference run (``--ref-ny``, ``--ref-rtol``, ``--ref-growth``) in settlement
  (fraction of the predicted final settlement, over the column record times with Tv >= 0.02) and in slab
  pressure (fraction of the load, at the profile times).  Wall: median of ``--repeats`` (the first run warms up).
* sampling terms of the run (from its records): the standard error of the tables' mean E_oed over the RVE seeds
  (``sd / sqrt(n)``: what the prediction's settlement can be off by because the RVE seeds are few), of the platen
  ratios over the platen-layer seeds (carried into settlement through the platen layers' share of the
  compliance), and of the columns' mean settlement over the columns (the comparison's own noise), each with the
  stage wall time that buys it (``wall_upscaling_s``, ``wall_columns_s``).

The column's DEM step (``benchmarks/bench_column_step.py``) and the RVE size (``benchmarks/bench_rve_size.py``)
have their own benchmarks.  Prints a table; the last line is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _inputs(path):
    import h5py

    from continuum.tables import StressTable

    with h5py.File(path, "r") as f:
        scene = json.loads(f.attrs["scene_json"])
        ba = dict(f["upscaling/boundary_layers"].attrs)
        g = f["multiscale/blind"]
        a = dict(g.attrs)
        cols = g["settlement_grain_m"][()]
        t = g["time_s"][()]
        prof = g["profile_time_s"][()]
        E_std = f["upscaling/tables/constrained_modulus_pa_std"][()]
        E = f["upscaling/tables/constrained_modulus_pa"][()]
    bl = dict(r_bottom=ba["r_bottom"], r_top=ba["r_top"], r_bottom_std=ba.get("r_bottom_std", math.nan),
              r_top_std=ba.get("r_top_std", math.nan), thickness_m=ba["thickness_m"], seeds=list(ba["seeds"]))
    return scene, StressTable.from_results(path), bl, a, cols, t, prof, E, E_std


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default="runs/blind/results.h5")
    ap.add_argument("--ny", type=int, nargs="+", default=[10, 20, 40, 80])
    ap.add_argument("--rtol", type=float, nargs="+", default=[1e-3, 1e-5, 1e-8])
    ap.add_argument("--growth", type=float, nargs="+", default=[1.1, 1.2, 1.5])
    ap.add_argument("--ref-ny", type=int, default=160)
    ap.add_argument("--ref-rtol", type=float, default=1e-10)
    ap.add_argument("--ref-growth", type=float, default=1.05)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)

    from upscaling.handover import prediction_run, column_layers

    scene, table, bl, a, cols, t, prof, E, E_std = _inputs(args.results)
    b, fl, cont = scene["blind"], scene["fluid"], scene["continuum"]
    base = float(scene["packing"]["compaction_stress_pa"])
    q = float(b["load_pa"])
    peak = base + float(b["preload_ratio"]) * q
    H = float(np.mean(a["column_heights_m"]))
    Tc = float(a["Tc_s"])
    times = np.unique(np.concatenate([[0.0], np.geomspace(1e-4 * Tc, t[-1], int(cont["n_out"])), prof]))
    edges = np.linspace(0.0, H, int(b["slabs"]) + 1)
    layers = column_layers(table, H, bl["thickness_m"], bl["r_bottom"], bl["r_top"])
    sel = a["c_m2_s"] * t / H ** 2 >= float(b["tv_min"])

    def run(ny, rtol, growth, repeats):
        opts = dict(ny=ny, self_weight=False, surcharge_pa=base, preconsolidation_pa=peak,
                    viscosity_pa_s=fl["viscosity_pa_s"], growth=growth, rtol=rtol)
        walls, out = [], None
        for _ in range(repeats):
            t0 = time.perf_counter()
            out = prediction_run(layers, H, q, times, edges, prof, opts)
            walls.append(time.perf_counter() - t0)
        return out, statistics.median(walls)

    run(int(cont["ny"]), float(cont["rtol"]), float(cont["growth"]), 1)          # warm-up (imports, assembly)
    ref, ref_wall = run(args.ref_ny, args.ref_rtol, args.ref_growth, 1)
    s_ref = np.interp(t, ref["time_s"], ref["settlement_m"])
    s_final = float(a["s_final_m"])
    rows = []
    grid = ([("ny", v, dict(ny=v)) for v in args.ny] + [("rtol", v, dict(rtol=v)) for v in args.rtol]
            + [("growth", v, dict(growth=v)) for v in args.growth])
    print(f"{'knob':>8} {'value':>8} {'wall s':>8} {'ds/s_final':>11} {'dp/q':>9}")
    for knob, v, kw in grid:
        par = {**dict(ny=int(cont["ny"]), rtol=float(cont["rtol"]), growth=float(cont["growth"])), **kw}
        out, wall = run(par["ny"], par["rtol"], par["growth"], args.repeats)
        ds = float(np.max(np.abs(np.interp(t, out["time_s"], out["settlement_m"]) - s_ref)[sel])) / s_final
        dp = float(np.max(np.abs(out["pressure_pa"] - ref["pressure_pa"]))) / q
        rows.append(dict(knob=knob, value=v, wall_s=wall, settlement_error=ds, pressure_error=dp))
        print(f"{knob:>8} {v:8.3g} {wall:8.2f} {ds:11.2e} {dp:9.2e}")

    # sampling terms of the run: standard errors of what the seeds measured, carried into the final settlement
    n_rve, n_b, n_col = len(b["rve_seeds"]), len(bl["seeds"]), cols.shape[0]
    se_E = float(np.max(E_std / E)) / math.sqrt(n_rve)
    t_lay = bl["thickness_m"]
    comp = {"interior": (H - 2 * t_lay), "r_bottom": t_lay / bl["r_bottom"], "r_top": t_lay / bl["r_top"]}
    total = sum(comp.values())
    se_r = math.sqrt(sum((comp[k] / total * bl[k + "_std"] / bl[k]) ** 2 for k in ("r_bottom", "r_top")
                         if math.isfinite(bl[k + "_std"]))) / math.sqrt(n_b)
    late = cols[:, sel][:, -1]
    se_col = float(np.std(late, ddof=1) / np.mean(late)) / math.sqrt(n_col) if n_col > 1 else math.nan
    sampling = [dict(term="RVE seeds (E_oed mean)", seeds=n_rve, settlement_error=se_E * (comp["interior"] / total),
                     wall_s=float(a.get("wall_upscaling_s", math.nan))),
                dict(term="platen-layer seeds (ratios)", seeds=n_b, settlement_error=se_r,
                     wall_s=float(a.get("wall_upscaling_s", math.nan))),
                dict(term="validation columns (their mean)", seeds=n_col, settlement_error=se_col,
                     wall_s=float(a.get("wall_columns_s", math.nan)))]
    print(f"\n{'sampling term':>32} {'seeds':>6} {'s.e. of settlement':>19} {'stage wall s':>13}")
    for r in sampling:
        print(f"{r['term']:>32} {r['seeds']:6d} {r['settlement_error']:19.2e} {r['wall_s']:13.1f}")
    print(json.dumps({"results": str(args.results), "reference": dict(ny=args.ref_ny, rtol=args.ref_rtol,
                      growth=args.ref_growth, wall_s=ref_wall), "continuum": rows, "sampling": sampling}))


if __name__ == "__main__":
    main()
