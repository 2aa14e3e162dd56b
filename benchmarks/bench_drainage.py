"""Drainage benchmark: invasion percolation with trapping and pressure-stepped drainage on seeded cubic
lattices, against OpenPNM 3.6.4's figures (BENCHMARKS.md) and in-process baselines.

    python benchmarks/bench_drainage.py --sizes 40 100 --steps 25 100 --repeats 3

* IP + trapping (heap of throat ranks + backward union-find) and stepped drainage (one sort, forward and
  backward union-find) at each size; stepped at each step count, OpenPNM-like ``step`` semantics and the
  step-independent ``continuous`` one.  JIT warmed on a small network first; medians of ``--repeats``.
* Baselines on the smallest size, same process: plain-Python heapq + union-find IP and relabelling per step
  with scipy csgraph (OpenPNM's method), both checked equal to ours (sequence, trapped set, saturations).
* Peak memory per size in a fresh subprocess: tracemalloc peak (numpy allocations) and ru_maxrss (the whole
  process, numba allocations included).
* If ``import openpnm`` works, OpenPNM runs side by side on the smallest size and invasion sequences are
  compared; otherwise that is skipped.
Prints a table, then one JSON object as the last line.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from grainscale.drainage.invasion import invasion_percolation  # noqa: E402
from grainscale.drainage.lattice import lattice_network  # noqa: E402
from grainscale.drainage.reference import ip_python, stepped_relabel  # noqa: E402
from grainscale.drainage.stepped import default_pressures, stepped_drainage  # noqa: E402

OPENPNM = {"ip_100": 9.3, "ip_40": 0.52, "stepped_25_100": 23.0, "stepped_100_100": 82.0, "peak_gb": 1.1}


def timed(fn, repeats):
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        cpus.append(time.process_time() - c)
        walls.append(time.perf_counter() - w)
    return float(np.median(walls)), float(np.median(cpus)), out


def trapped_sat(net, mask):
    return float(net.pore_volume[mask].sum() / net.pore_volume.sum())


def memory_probe(n, steps):
    tracemalloc.start()
    net = lattice_network((n, n, n), seed=0)
    invasion_percolation(net)
    for k in steps:
        stepped_drainage(net, k)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({"tracemalloc_peak_mb": peak / 2**20, "maxrss_mb": rss / 2**20}))


def try_openpnm(n, net_ours, ip_ours):
    """OpenPNM's IP on the same throats and entry pressures, compared with our IP *without* trapping (OpenPNM
    applies trapping afterwards).  Untested here: openpnm is not installed on this machine."""
    try:
        import openpnm as op
    except Exception as exc:   # not installed: skip cleanly
        return {"available": False, "reason": f"{type(exc).__name__}: {exc}"}
    pn = op.network.Cubic(shape=[n, n, n])
    # map our throats onto OpenPNM's by their pore pairs (both number pores in C order of (x, y, z))
    key = {tuple(sorted(map(int, c))): t for t, c in enumerate(net_ours.throat_conns)}
    perm = np.array([key[tuple(sorted(map(int, c)))] for c in pn["throat.conns"]])
    phase = op.phase.Phase(network=pn)
    phase["throat.entry_pressure"] = net_ours.entry_pressure()[perm]
    alg = op.algorithms.InvasionPercolation(network=pn, phase=phase)
    inlets = np.flatnonzero(net_ours.inlet)
    alg.set_inlet_BC(pores=inlets)
    w = time.perf_counter()
    alg.run()
    t = time.perf_counter() - w
    seq = np.asarray(alg["pore.invasion_sequence"])
    theirs = np.argsort(seq, kind="stable")
    ours = np.argsort(np.where(ip_ours.pore_seq_untrapped < 0, np.iinfo(np.int64).max, ip_ours.pore_seq_untrapped),
                      kind="stable")
    keep_t = ~np.isin(theirs, inlets)
    keep_o = ~np.isin(ours, inlets)
    return {"available": True, "ip_s": t, "same_sequence": bool(np.array_equal(theirs[keep_t], ours[keep_o]))}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[40, 100], help="cube edge lengths (pores)")
    ap.add_argument("--steps", type=int, nargs="+", default=[25, 100], help="pressure step counts")
    ap.add_argument("--sizes2d", type=int, nargs="*", default=[], help="square lattice edges (2D), e.g. 1000")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-baseline", action="store_true", help="skip the in-process baselines")
    ap.add_argument("--no-memory", action="store_true", help="skip the memory subprocesses")
    ap.add_argument("--memory-probe", type=int, default=0, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.memory_probe:
        memory_probe(a.memory_probe, a.steps)
        return

    # warm the JIT (and numba's on-disk cache) on a small network, every code path
    warm = lattice_network((8, 8, 8), seed=1)
    invasion_percolation(warm)
    stepped_drainage(warm, 5)
    stepped_drainage(warm, 5, trapping_mode="continuous")

    load0 = os.getloadavg()
    res = {"sizes": {}, "load_average_start": load0, "openpnm_3_6_4": OPENPNM}
    rows = []
    for n in a.sizes:
        net = lattice_network((n, n, n), seed=0)
        entry = {"pores": net.n_pores, "throats": net.n_throats}
        w, c, ip = timed(lambda: invasion_percolation(net), a.repeats)
        entry["ip"] = {"wall_s": w, "cpu_s": c, "trapped_saturation": trapped_sat(net, ip.trapped)}
        rows.append((f"{n}^3", "IP + trapping", "-", w, c, trapped_sat(net, ip.trapped)))
        for k in a.steps:
            for mode in ("step", "continuous"):
                w, c, st = timed(lambda: stepped_drainage(net, k, trapping_mode=mode), a.repeats)
                entry[f"stepped_{mode}_{k}"] = {"wall_s": w, "cpu_s": c,
                                                "trapped_saturation": float(st.trapped_saturation[-1])}
                rows.append((f"{n}^3", f"stepped ({mode})", k, w, c, float(st.trapped_saturation[-1])))
        if n == min(a.sizes) and not a.no_baseline:
            pc = net.entry_pressure()
            w, c, (order_py, trapped_py) = timed(lambda: ip_python(net, pc, net.inlet, net.outlet), 1)
            entry["baseline_ip_python"] = {"wall_s": w, "cpu_s": c,
                                           "same_sequence": bool(np.array_equal(order_py, ip.order)),
                                           "same_trapped": bool(np.array_equal(trapped_py, ip.trapped))}
            rows.append((f"{n}^3", "baseline: IP plain Python", "-", w, c, trapped_sat(net, trapped_py)))
            for k in a.steps:
                P = default_pressures(pc, k)
                w, c, (sw, tr) = timed(lambda: stepped_relabel(net, pc, P, net.inlet, net.outlet), 1)
                ours = stepped_drainage(net, P)
                entry[f"baseline_relabel_{k}"] = {
                    "wall_s": w, "cpu_s": c, "same_trapped": bool(np.array_equal(tr, ours.trapped)),
                    "max_saturation_difference": float(np.abs(sw - ours.wetting_saturation).max())}
                rows.append((f"{n}^3", "baseline: relabel per step", k, w, c, trapped_sat(net, tr)))
            entry["openpnm"] = try_openpnm(n, net, ip)
        if not a.no_memory:
            out = subprocess.run([sys.executable, __file__, "--memory-probe", str(n), "--steps", *map(str, a.steps)],
                                 capture_output=True, text=True, check=True)
            entry["memory"] = json.loads(out.stdout.strip().splitlines()[-1])
        res["sizes"][str(n)] = entry
        del net
    for n in a.sizes2d:
        net = lattice_network((n, n), seed=0)
        entry = {"pores": net.n_pores, "throats": net.n_throats}
        w, c, ip = timed(lambda: invasion_percolation(net), a.repeats)
        entry["ip"] = {"wall_s": w, "cpu_s": c, "trapped_saturation": trapped_sat(net, ip.trapped)}
        rows.append((f"{n}^2", "IP + trapping", "-", w, c, trapped_sat(net, ip.trapped)))
        for k in a.steps:
            w, c, st = timed(lambda: stepped_drainage(net, k), a.repeats)
            entry[f"stepped_step_{k}"] = {"wall_s": w, "cpu_s": c,
                                          "trapped_saturation": float(st.trapped_saturation[-1])}
            rows.append((f"{n}^2", "stepped (step)", k, w, c, float(st.trapped_saturation[-1])))
        res["sizes"][f"{n}x{n}"] = entry
        del net
    res["load_average_end"] = os.getloadavg()

    print(f"load average at start {load0[0]:.2f}, at end {res['load_average_end'][0]:.2f} "
          f"(2 cores: wall time > CPU time means the machine was shared)")
    print(f"{'size':>7} {'case':<28} {'steps':>5} {'wall s':>8} {'cpu s':>8} {'trapped Sw':>10}")
    for n, case, k, w, c, s in rows:
        print(f"{n:>7} {case:<28} {k!s:>5} {w:8.3f} {c:8.3f} {s:10.4f}")
    for n, e in res["sizes"].items():
        if "memory" in e:
            print(f"{n}^3 peak memory: tracemalloc {e['memory']['tracemalloc_peak_mb']:.0f} MB, "
                  f"maxrss {e['memory']['maxrss_mb']:.0f} MB (OpenPNM 1.1 GB)")
        if "baseline_ip_python" in e:
            b = e["baseline_ip_python"]
            print(f"{n}^3 baseline checks: IP sequence equal {b['same_sequence']}, trapped equal "
                  f"{b['same_trapped']}; relabel trapped equal "
                  f"{[e[f'baseline_relabel_{k}']['same_trapped'] for k in a.steps]}; openpnm {e['openpnm']}")
    big = res["sizes"].get("100")
    if big:
        ratios = {"ip_vs_openpnm": OPENPNM["ip_100"] / big["ip"]["wall_s"]}
        for k, ref in ((25, OPENPNM["stepped_25_100"]), (100, OPENPNM["stepped_100_100"])):
            if f"stepped_step_{k}" in big:
                ratios[f"stepped_{k}_vs_openpnm"] = ref / big[f"stepped_step_{k}"]["wall_s"]
        res["ratios_wall"] = ratios
        print("100^3 speed-up vs OpenPNM 3.6.4 (wall): " + ", ".join(f"{k} {v:.1f}x" for k, v in ratios.items()))
    print(json.dumps(res))


if __name__ == "__main__":
    main()
