"""Cost and accuracy of the consolidation step of a blind validation column (``grainscale.periodic_column``):
the DEM step as a fraction of the contact critical step (``--fractions``) and the pressure-solve interval
(``--pressure-every``), against the preparation's step (0.15 dt_crit, a solve every step) on the same column.

One column of the default ``blind`` scene (``--grains`` grains, seed ``--seed``) is prepared once (compaction,
preload, unload) and consolidated from copies under the scene's load to ``--tv`` of ``--tc`` (the default
scene's predicted H^2 / c, ``/multiscale/blind`` attribute ``Tc_s``).  Per variant: wall time
(median of ``--repeats``, the JIT warmed up by a first short run), steps, and the largest difference to the
reference of the settlement (fraction of the reference's final settlement, over Tv >= 0.02) and of the slab
pressures (fraction of the load).  Prints a table; the last line is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grains", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--tv", type=float, default=0.35, help="duration in units of Tc = H^2 / c")
    ap.add_argument("--tc", type=float, default=0.0179, help="Tc of the column (s; the default scene's prediction)")
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.15, 0.3, 0.5])
    ap.add_argument("--pressure-every", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from grainscale.periodic_column import column_packing, consolidation_column, copy_column, overconsolidate
    from workflows.jobs.blind_job import column_spec, fluid_spec, stresses
    from workflows.scenes import load_scene, resolve_scene

    s = resolve_scene(load_scene("blind")[0])
    s["blind"]["column_grains"] = args.grains
    st = stresses(s)
    sim = column_packing(**dict(column_spec(s), compaction_stress_pa=st["base"]), seed=args.seed)
    overconsolidate(sim, st["base"], st["peak"])
    Tc, t_end = args.tc, args.tv * args.tc
    prof = [f * Tc for f in (0.05, 0.1, 0.2, 0.3) if f <= args.tv]
    consolidation_column(copy_column(sim), st["load"], fluid_spec(s), 0.01 * t_end, records=5)   # JIT warm-up

    variants = [(0.15, 1)] + [(f, n) for f in args.fractions for n in args.pressure_every if (f, n) != (0.15, 1)]
    runs = {}
    for f, n in variants:
        walls = []
        for _ in range(max(1, args.repeats)):
            c = copy_column(sim)
            t0 = time.perf_counter()
            out = consolidation_column(c, st["load"], dict(fluid_spec(s), pressure_every=n), t_end,
                                       profile_times=prof, slabs=5, records=100, dt_fraction=f)
            walls.append(time.perf_counter() - t0)
        runs[(f, n)] = (out, statistics.median(walls))
    ref, ref_wall = runs[(0.15, 1)]
    s_ref = float(ref["settlement_m"][-1])
    t = np.linspace(0.02 * Tc, 0.999 * t_end, 400)
    rows = []
    print(f"{'dt/dt_crit':>10} {'p every':>8} {'steps':>7} {'wall s':>8} {'x ref':>6} {'ds/s':>9} {'dp/q':>9}")
    for (f, n), (out, wall) in runs.items():
        ds = float(np.max(np.abs(np.interp(t, out["time_s"], out["settlement_m"])
                                 - np.interp(t, ref["time_s"], ref["settlement_m"])))) / s_ref
        dp = float(np.nanmax(np.abs(out["pressure_profiles_pa"] - ref["pressure_profiles_pa"]))) / st["load"]
        rows.append(dict(dt_fraction=f, pressure_every=n, steps=int(out["steps"]), wall_s=wall,
                         wall_ratio=wall / ref_wall, settlement_diff=ds, pressure_diff=dp))
        print(f"{f:10.2f} {n:8d} {out['steps']:7d} {wall:8.2f} {wall / ref_wall:6.2f} {ds:9.2e} {dp:9.2e}")
    print(json.dumps({"grains": args.grains, "seed": args.seed, "tv": args.tv, "rows": rows}))


if __name__ == "__main__":
    main()
