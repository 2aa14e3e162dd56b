"""RVE size study of the stress-path protocol (upscaling.stress_path): does the periodic cell's E_oed, K0, b,
porosity and k change between RVE sizes by more than their spread over seeds?

Each sample is one seed of :func:`upscaling.stress_path.stress_path_sample` with the grain columns' sediment
(``workflows.jobs.upscaling_job.column_sediment``) at one stress level (default the multiscale column's state:
isotropic compaction at 1e5 Pa, K0 loading to 1.3e5 Pa, unloading to 1e5 Pa, drained increments of 2e4 Pa).
Per size: mean, sample std (ddof = 1) and standard error over seeds; between the two sizes (the first and
the last of ``--sizes``): the difference of the means, its standard error ``sqrt(s1^2/n1 + s2^2/n2)`` and the
ratio of the two (|t| > ~2.8 for 3 + 3 seeds, ~2.3 for 5 + 5: the difference exceeds what the seed spread
explains at 95 %, Welch).

Prints a table; the last line is one JSON object with the figures.  Timings are wall times of this run (a shared
machine gives only indicative ones).
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

QUANT = (("reloading", "constrained_modulus_pa", "E_oed reload (Pa)"),
         ("unloading", "constrained_modulus_pa", "E_oed unload (Pa)"),
         ("virgin", "constrained_modulus_pa", "E_oed virgin (Pa)"),
         ("reloading", "k0", "K0 reload"), ("virgin", "k0", "K0 virgin"),
         ("reloading", "storage_factor", "b reload"), ("reloading", "storage_factor_undrained", "b sealed step"),
         ("reloading", "skempton_b_measured", "B sealed step"), ("reloading", "porosity", "porosity"),
         ("reloading", "kxx", "k_xx (m^2)"), ("reloading", "kyy", "k_yy (m^2)"))


def _value(sample, branch, name):
    d = sample[branch]
    if name in ("kxx", "kyy"):
        k = np.asarray(d["permeability_m2"][0])
        return float(k[0, 0] if name == "kxx" else k[1, 1])
    return float(d[name][0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 3000])
    ap.add_argument("--seeds", type=int, default=3, help="seeds 0 .. n-1 per size")
    ap.add_argument("--level", type=float, default=1e5, help="sigma'_v of the state (Pa)")
    ap.add_argument("--ocr", type=float, default=1.3)
    ap.add_argument("--increment", type=float, default=2e4, help="stress increment (Pa)")
    ap.add_argument("--aperture", type=float, default=1e-5, help="residual aperture (m; the multiscale column's)")
    ap.add_argument("--relax-tol", type=float, default=1e-5)
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from upscaling.stress_path import run_stress_path_ensemble
    from workflows.ensemble import run_ensemble
    from workflows.jobs.upscaling_job import column_sediment

    prep = column_sediment()
    runner = lambda fn, tasks: run_ensemble(fn, tasks, workers=args.workers)  # noqa: E731
    seeds = list(range(args.seeds))
    stats, walls = {}, {}
    for n in args.sizes:
        t0 = time.perf_counter()
        samples = run_stress_path_ensemble(seeds, runner, prep=prep, n_grains=n, stress_levels_pa=[args.level],
                                           increment_pa=args.increment, ocr=args.ocr,
                                           fluid={"residual_aperture": args.aperture},
                                           settings={"relax_tol": args.relax_tol})
        walls[n] = {"total_s": time.perf_counter() - t0, "per_sample_s": [s["wall_s"] for s in samples]}
        stats[n] = {}
        for branch, name, label in QUANT:
            v = np.array([_value(s, branch, name) for s in samples])
            stats[n][label] = {"values": v.tolist(), "mean": float(v.mean()),
                               "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0}
    print(f"stress path at sigma'_v = {args.level:.4g} Pa, OCR {args.ocr}, increment {args.increment:.4g} Pa, "
          f"seeds {seeds}")
    print(f"{'quantity':<20}" + "".join(f"{f'{n} grains mean':>18}{'std':>11}" for n in args.sizes)
          + f"{'diff':>11}{'diff/se':>9}{'diff/std':>9}")
    a, b = args.sizes[0], args.sizes[-1]
    comp = {}
    for _, _, label in QUANT:
        sa, sb = stats[a][label], stats[b][label]
        diff = sb["mean"] - sa["mean"]
        se = math.sqrt(sa["std"] ** 2 / args.seeds + sb["std"] ** 2 / args.seeds)
        t = diff / se if se > 0 else float("nan")
        rel = diff / sa["mean"]
        comp[label] = {"diff_rel": rel, "t": t, "diff_over_std": diff / sa["std"] if sa["std"] > 0 else float("nan")}
        row = "".join(f"{stats[n][label]['mean']:>18.5g}{stats[n][label]['std']:>11.3g}" for n in args.sizes)
        print(f"{label:<20}{row}{100 * rel:>10.1f}%{t:>9.2f}{comp[label]['diff_over_std']:>9.2f}")
    for n in args.sizes:
        print(f"{n} grains: {walls[n]['total_s']:.1f} s for {args.seeds} seeds "
              f"(per sample {np.mean(walls[n]['per_sample_s']):.1f} s, {args.workers} workers)")
    print(json.dumps({"sizes": args.sizes, "seeds": seeds, "level_pa": args.level, "ocr": args.ocr,
                      "increment_pa": args.increment, "stats": stats, "comparison": comp, "wall": walls},
                     default=float))


if __name__ == "__main__":
    main()
