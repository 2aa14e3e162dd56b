"""DEM speed and memory benchmark.

Dense, jammed packings of disks (triangular lattice, radii r(1 +- 3 %), spacing 2r(1 - 0.5 %), periodic cell,
local damping, random velocities so that contacts evolve), linear spring + Coulomb with tangential history and
a Verlet skin.  For each size: particle-steps and contact-steps per CPU second (process_time) and per wall
second, serial (1 thread, the fused serial loop) and parallel (numba prange, 1 and 2 threads), speed-up of
2 threads over the serial run (wall time), bytes per grain (all arrays the simulation holds, contacts included).
``--million``: a 1 M-disk packing that fits and steps (a few timed steps).  ``--layers omp,workqueue,tbb``
(or ``all``): the 2-thread speed-up under each numba threading layer, one subprocess per layer (a layer that
does not load is reported unavailable).  The cached second-run compile time is measured in a subprocess that
imports grainscale, builds a small simulation and runs one step.

Bars (against the reference codes of BENCHMARKS.md): >= 13.5 M contact-steps per CPU second (5 x Yade's 2.7 M), speed-up
>= 1.6 on two cores, <= 1 KB per grain, cached compile < 2 s.

    python benchmarks/bench_dem.py --sizes 10000,100000 --steps 100 --threads 1,2 [--million]
    python benchmarks/bench_dem.py --sizes 2000,10000 --steps 200 --repeats 5 --layers all

Prints a table and, as its last line, one JSON object with the figures.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

# Threading layer and OpenMP waiting: grainscale.threads.choose_layer (called in main() before numba launches its
# layer) puts omp first and sets a short bounded spin (GOMP_SPINCOUNT) unless OMP_WAIT_POLICY or GOMP_SPINCOUNT
# is set; --omp-wait below overrides the spin for this run.  --layers compares the layers: numba fixes its layer
# at the first parallel launch, so each layer runs in its own subprocess with NUMBA_THREADING_LAYER set.
import numba  # noqa: E402
import numpy as np  # noqa: E402

from grainscale.contacts import ContactModel  # noqa: E402
from grainscale.integrate import LocalDamping  # noqa: E402
from grainscale.packing import lattice_packing  # noqa: E402
from grainscale.simulation import Simulation  # noqa: E402
from grainscale.state import Grains, PeriodicCell  # noqa: E402
from grainscale.threads import active_layer, choose_layer  # noqa: E402

LAYERS = ("omp", "workqueue", "tbb")


def make_sim(n, parallel, seed=0):
    pos, rad, W, H = lattice_packing(n, 1e-3, 0.03, seed=seed, compression=0.005)
    g = Grains.create(pos, rad)
    g.vel[:] = np.random.default_rng(seed).normal(0, 2e-3, g.vel.shape)
    return Simulation(g, PeriodicCell.rectangle(W, H), ContactModel(kn=1e7, friction=0.5), gravity=None,
                      damping=LocalDamping(0.1), parallel=parallel)


def time_steps(sims, steps, repeats):
    """Interleaved timing of several simulations (name -> (sim, threads)): each repeat steps every variant
    once, so that all variants see the same machine load.  Returns name -> (median wall s, median CPU s,
    median contacts, list of wall s) and the 1-minute load averages before each repeat."""
    for sim, thr in sims.values():
        if thr:
            numba.set_num_threads(thr)
        sim.step(5)                   # JIT warm (compiled on first use) and list built
    rec = {k: ([], [], []) for k in sims}
    loads = []
    for _ in range(repeats):
        loads.append(os.getloadavg()[0])
        for k, (sim, thr) in sims.items():
            if thr:
                numba.set_num_threads(thr)
            w0, c0 = time.perf_counter(), time.process_time()
            sim.step(steps)
            rec[k][0].append(time.perf_counter() - w0)
            rec[k][1].append(time.process_time() - c0)
            rec[k][2].append(sim.n_contacts)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return {k: (statistics.median(w), statistics.median(c), statistics.median(n), w)
            for k, (w, c, n) in rec.items()}, loads


def compile_time():
    code = ("import time; t=time.perf_counter(); import numpy as np; "
            "from grainscale.packing import lattice_packing; from grainscale.state import Grains, PeriodicCell; "
            "from grainscale.simulation import Simulation; from grainscale.contacts import ContactModel; "
            "from grainscale.integrate import LocalDamping; "
            "p,r,W,H=lattice_packing(100,1e-3,0.03,compression=0.005); "
            "s=Simulation(Grains.create(p,r), PeriodicCell.rectangle(W,H), ContactModel(), gravity=None, "
            "damping=LocalDamping(0.1)); s.step(2); print(time.perf_counter()-t, time.process_time())")
    out = []
    for _ in range(2):   # first run fills the cache if needed; the second is the cached figure
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        out.append([float(x) for x in r.stdout.strip().splitlines()[-1].split()])
    return out[-1]      # (wall s, CPU s) of the cached run


def compare_layers(a, layers):
    """2-thread speed-up per threading layer: this script in a subprocess per layer (NUMBA_THREADING_LAYER)."""
    out = {}
    for layer in layers:
        cmd = [sys.executable, os.path.abspath(__file__), "--sizes", a.sizes, "--steps", str(a.steps),
               "--repeats", str(a.repeats), "--threads", "2", "--no-compile", "--omp-wait", a.omp_wait, "--auto"]
        env = dict(os.environ, NUMBA_THREADING_LAYER=layer)
        r = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if r.returncode != 0:
            out[layer] = {"available": False, "error": r.stderr.strip().splitlines()[-1:]}
            continue
        f = json.loads(r.stdout.strip().splitlines()[-1])
        out[layer] = {"available": True, "layer_in_use": f["threading_layer"],
                      "gomp_spincount": f["gomp_spincount"], "omp_wait_policy": f["omp_wait_policy"],
                      "sizes": {n: {"serial_ms": o["serial"]["ms_per_step_wall"],
                                    "parallel2_ms": o["parallel2"]["ms_per_step_wall"],
                                    "speedup_2_threads": o["speedup_2_threads"],
                                    "speedup_auto": o["speedup_auto"],
                                    "loadavg_1min": o["loadavg_1min"]} for n, o in f["sizes"].items()}}
    print(f"{'layer':>10} {'in use':>10} {'grains':>8} {'serial ms':>10} {'2-thr ms':>9} {'speed-up':>9} "
          f"{'auto':>6}  load (1 min)")
    for layer, o in out.items():
        if not o["available"]:
            print(f"{layer:>10} {'unavailable':>10}  {' '.join(o['error'])}")
            continue
        for n, x in o["sizes"].items():
            print(f"{layer:>10} {o['layer_in_use']:>10} {n:>8} {x['serial_ms']:>10.3f} {x['parallel2_ms']:>9.3f} "
                  f"{x['speedup_2_threads']:>9.2f} {x['speedup_auto']:>6.2f}  "
                  f"{', '.join(f'{v:.2f}' for v in x['loadavg_1min'])}")
    print(json.dumps({"layers": out, "cpu_count_numba": numba.config.NUMBA_NUM_THREADS}))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10000,100000", help="comma-separated numbers of grains")
    ap.add_argument("--steps", type=int, default=100, help="steps per timed repeat")
    ap.add_argument("--repeats", type=int, default=3, help="timed repeats (median)")
    ap.add_argument("--threads", default="1,2", help="thread counts of the parallel runs")
    ap.add_argument("--million", action="store_true", help="also build and step a 1 M-disk packing")
    ap.add_argument("--no-compile", action="store_true", help="skip the cached-compile subprocess")
    ap.add_argument("--omp-wait", default="default", choices=("default", "passive", "active"),
                    help="OpenMP waiting of idle threads: the library default (a short bounded spin, see "
                         "grainscale.threads), passive (sleep at once) or active (spin without bound)")
    ap.add_argument("--auto", action="store_true", help="also time Simulation(parallel='auto'), the measured "
                                                        "serial/parallel choice")
    ap.add_argument("--layers", default="", help="compare numba threading layers (comma-separated, or 'all'): "
                                                 "2-thread speed-up per layer, one subprocess each")
    a = ap.parse_args(argv)
    if a.omp_wait != "default":       # before numba's OpenMP layer loads (first parallel call)
        os.environ["OMP_WAIT_POLICY"] = a.omp_wait.upper()
        os.environ.pop("GOMP_SPINCOUNT", None)
    if a.layers:
        return compare_layers(a, LAYERS if a.layers == "all" else [x for x in a.layers.split(",") if x])
    choose_layer()                    # before numba.set_num_threads launches the threading layer
    sizes = [int(s) for s in a.sizes.split(",") if s]
    threads = [int(t) for t in a.threads.split(",") if t]
    maxthr = numba.config.NUMBA_NUM_THREADS
    rows, fig = [], {"sizes": {}}
    fig["threading_layer"] = None
    for n in sizes:
        sims = {"serial": (make_sim(n, parallel=False), 0)}
        for t in threads:
            if t > maxthr:
                continue
            numba.set_num_threads(t)                 # the parallel simulation takes one grain block per thread
            sims[f"parallel{t}"] = (make_sim(n, parallel=True), t)
        numba.set_num_threads(maxthr)
        if a.auto:
            # the measured choice (grainscale.threads): serial unless parallel is >= 5 % faster at this size
            sims["auto"] = (make_sim(n, parallel="auto"), maxthr)
        N = sims["serial"][0].grains.n
        bpg = sims["serial"][0].nbytes() / N
        bpg_par = max(s.nbytes() for k, (s, _) in sims.items() if k != "serial") / N if len(sims) > 1 \
            else float("nan")
        res, loads = time_steps(sims, a.steps, a.repeats)
        fig["threading_layer"] = active_layer()
        del sims
        out = {}
        for k, (w, c, nc, ws) in res.items():
            st = a.steps
            out[k] = {"ms_per_step_wall": 1e3 * w / st,
                      "ms_per_step_wall_repeats": [1e3 * x / st for x in ws],
                      "particle_steps_per_cpu_s": N * st / c,
                      "contact_steps_per_cpu_s": nc * st / c,
                      "contact_steps_per_wall_s": nc * st / w,
                      "contacts": nc}
            rows.append((N, k, out[k]))
        if "parallel2" in out:
            out["speedup_2_threads"] = out["serial"]["ms_per_step_wall"] / out["parallel2"]["ms_per_step_wall"]
            out["cpu_efficiency_2_threads"] = (out["parallel2"]["contact_steps_per_cpu_s"]
                                               / out["serial"]["contact_steps_per_cpu_s"])
        else:
            out["speedup_2_threads"] = out["cpu_efficiency_2_threads"] = float("nan")
        if "auto" in out:
            out["speedup_auto"] = out["serial"]["ms_per_step_wall"] / out["auto"]["ms_per_step_wall"]
        out["loadavg_1min"] = loads + [os.getloadavg()[0]]
        out["bytes_per_grain_serial"] = bpg
        out["bytes_per_grain_parallel"] = bpg_par
        fig["sizes"][str(N)] = out
    fig["omp_wait_policy"] = os.environ.get("OMP_WAIT_POLICY")
    fig["gomp_spincount"] = os.environ.get("GOMP_SPINCOUNT")
    print(f"{'grains':>8} {'variant':>10} {'layer':>9} {'ms/step':>9} {'Mpart-st/cpu-s':>15} {'Mcont-st/cpu-s':>15} "
          f"{'Mcont-st/wall-s':>16} {'contacts':>9}")
    for N, k, o in rows:
        lay = "-" if k == "serial" else str(fig["threading_layer"])
        print(f"{N:>8} {k:>10} {lay:>9} {o['ms_per_step_wall']:>9.3f} {o['particle_steps_per_cpu_s'] / 1e6:>15.2f} "
              f"{o['contact_steps_per_cpu_s'] / 1e6:>15.2f} {o['contact_steps_per_wall_s'] / 1e6:>16.2f} "
              f"{o['contacts']:>9}")
    for N, o in fig["sizes"].items():
        print(f"{N:>8}: speed-up 2 threads / serial (wall, medians) = {o['speedup_2_threads']:.2f}; CPU efficiency "
              f"2 threads / serial (contact-steps per CPU s) = {o['cpu_efficiency_2_threads']:.2f}; 1-min load "
              f"average during the repeats {', '.join(f'{x:.2f}' for x in o['loadavg_1min'])}; bytes per grain "
              f"serial {o['bytes_per_grain_serial']:.0f}, parallel {o['bytes_per_grain_parallel']:.0f}")
    print(f"threading layer {fig['threading_layer']}, OMP_WAIT_POLICY={fig['omp_wait_policy']}, "
          f"GOMP_SPINCOUNT={fig['gomp_spincount']}")
    if a.million:
        t0 = time.perf_counter()
        sim = make_sim(1_000_000, parallel=False)
        tb = time.perf_counter() - t0
        res, _ = time_steps({"serial": (sim, 0)}, 5, 1)
        w, c, nc = res["serial"][:3]
        fig["million"] = {"build_s": tb, "ms_per_step_wall": 1e3 * w / 5, "contacts": nc,
                          "contact_steps_per_cpu_s": nc * 5 / c, "bytes_per_grain": sim.nbytes() / sim.grains.n,
                          "mib_total": sim.nbytes() / 2 ** 20}
        print(f"1M disks: built in {tb:.1f} s, {1e3 * w / 5:.1f} ms/step serial, {nc} contacts, "
              f"{sim.nbytes() / 2 ** 20:.0f} MiB ({sim.nbytes() / sim.grains.n:.0f} B/grain)")
        del sim
    if not a.no_compile:
        w, c = compile_time()
        fig["cached_compile_s"] = w
        fig["cached_compile_cpu_s"] = c
        print(f"cached second-run import + build + step: {w:.2f} s wall, {c:.2f} s CPU")
    fig["cpu_count_numba"] = maxthr
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
