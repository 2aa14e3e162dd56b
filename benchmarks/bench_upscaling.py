"""Benchmark of the RVE suite (upscaling.rve.run_suite: K, G, Ku/B, alpha, M, k) and what accuracy costs.

1. Speed: the full suite on one RVE of ``--grains`` grains (default 2000), JIT warmed up on a small RVE first,
   median of ``--repeats``; the packing's preparation is timed separately (it is not part of the suite).  With
   ``--parallel`` the DEM uses its parallel kernels (numba threads; set NUMBA_NUM_THREADS=2 for two cores).
2. Accuracy against cost: for ``--sizes`` and ``--seeds``, the spread (std/mean over seeds) of each parameter
   against the grains in the RVE and the suite's wall time per sample.

Prints tables; the last line is one JSON object with the figures.
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from upscaling import rve  # noqa: E402
from upscaling.ensemble import convergence_table, run_rve_ensemble, summarize  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grains", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--parallel", action="store_true")
    ap.add_argument("--cache", default="", help="npz file to save/load the prepared RVE")
    ap.add_argument("--sizes", type=int, nargs="*", default=[100, 200, 400])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--skip-convergence", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    st = rve.RVESettings(relax_tol=1e-5, n_points=1, parallel=args.parallel)
    # JIT warm-up on a small RVE (every kernel the suite uses, fluid included)
    t = time.perf_counter()
    rve.run_suite(rve.random_periodic_packing(30, seed=0, settings=st), settings=st)
    warm = time.perf_counter() - t
    # the RVE
    t = time.perf_counter()
    if args.cache and os.path.exists(args.cache):
        sim = rve.load_rve(args.cache, st)
    else:
        sim = rve.random_periodic_packing(args.grains, seed=1, settings=st)
        if args.cache:
            rve.save_rve(sim, args.cache)
    prep = time.perf_counter() - t
    times, per_test = [], []
    for _ in range(args.repeats):
        t = time.perf_counter()
        props, res = rve.run_suite(sim, settings=st)
        times.append(time.perf_counter() - t)
        per_test.append({k: r.wall_s for k, r in res.items()})
    med = statistics.median(times)
    print(f"RVE suite on {sim.grains.n} grains ({'parallel' if args.parallel else 'serial'} DEM, "
          f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'default')}); JIT warm-up {warm:.1f} s, "
          f"packing {prep:.1f} s")
    print(f"{'test':8s} {'wall s':>8s} {'DEM steps':>10s}  value")
    for k, r in res.items():
        print(f"{k:8s} {per_test[-1][k]:8.2f} {r.steps:10d}  {r.value:.6g}")
    print(f"{'suite':8s} {med:8.2f}   (median of {args.repeats})")
    e = props.identity_errors()
    rg = props.rigid_grain_errors()
    print(f"identities: Ku {e['Ku']:.4f}, B {e['B']:.4f}; rigid grains: |alpha-1| {rg['alpha']:.2e}, "
          f"M {rg['M']:.2e}; phi {props.porosity:.4f}")
    out = {"grains": int(sim.grains.n), "suite_s": med, "packing_s": prep, "jit_warmup_s": warm,
           "per_test_s": per_test[-1], "parallel": args.parallel,
           "values": {"K_pa": props.K, "G_pa": props.G, "Ku_pa": props.Ku, "B": props.B, "alpha": props.alpha,
                      "M_pa": props.M, "porosity": props.porosity, "k_xx_m2": float(props.permeability[0, 0]),
                      "k_yy_m2": float(props.permeability[1, 1])},
           "identity_errors": e, "rigid_grain_errors": rg}
    if not args.skip_convergence:
        samples = run_rve_ensemble(args.sizes, list(range(args.seeds)), settings={"relax_tol": 1e-5, "n_points": 1})
        summ = summarize(samples)
        header, rows = convergence_table(summ)
        print("\naccuracy against cost: spread over %d seeds" % args.seeds)
        print(" | ".join(f"{h:>12s}" for h in header))
        for r in rows:
            print(" | ".join(f"{x:12.4g}" if isinstance(x, float) else f"{str(x):>12s}" for x in r))
        out["convergence"] = {str(n): {"wall_s": summ[n]["wall_s"], "packing_s": summ[n]["packing_s"],
                                       **{p: [getattr(summ[n]["properties"], p),
                                              getattr(summ[n]["properties"], p + "_std")]
                                          for p in ("K", "G", "M", "Ku", "B", "alpha", "porosity")},
                                       "k_xx": [float(summ[n]["properties"].permeability[0, 0]),
                                                float(summ[n]["properties"].permeability_std[0, 0])]}
                              for n in summ}
    print(json.dumps(out, default=float))


if __name__ == "__main__":
    main()
