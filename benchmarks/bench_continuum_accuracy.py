"""What accuracy costs: error against wall time for mesh size, step size and time scheme (Terzaghi, Mandel).

Error measure: the relative L2 pressure error ``||p_h - p|| / ||p||`` (vertex values weighted by the
lumped P1 mass, i.e. a quadrature of the L2 norm) at the evaluation times T = c t / L^2 in {0.01, 0.03, 0.1,
0.3, 1} (L = h for Terzaghi, a for Mandel), the maximum over those times.  Exact solutions from
:mod:`continuum.analytic` (series; erfc images at early times for Terzaghi).

Schemes: ``be-uniform`` (backward Euler, n uniform steps), ``bdf2-uniform`` (BDF2, n uniform steps; both factor
once), ``bdf2-graded`` (BDF2 with geometrically growing steps landing on the evaluation times, growth factor
swept; the solver's default step cap and early-time cure).  Uniform-step output times are snapped up to the
step grid so the steps stay uniform.  Wall time = building the problem + assembly + factorisations + steps,
one run per point (a sweep, not a timing benchmark: the figures are ratios between runs in this process).

Claim checked: reaching 1e-3 takes >= 5 times less wall time than uniform-step backward Euler on the
same mesh.  ``be_needed_s`` is the cheapest BE run reaching 1e-3; when none of the swept BE runs reaches it,
the BE cost is extrapolated from the fitted error ~ n^-p and time ~ n lines (marked ``extrapolated``).
Observed orders: BE and BDF2 in time (uniform sweeps on the finest mesh), P2-P1 in space (finest steps).

Prints a table, saves ``benchmarks/results/continuum_accuracy.png``, and prints one JSON object last.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

EVAL_T = np.array([0.01, 0.03, 0.1, 0.3, 1.0])


def _lumped_weights(mesh):
    m = mesh.mesh
    p, t = m.p, m.t
    a = p[:, t[1]] - p[:, t[0]]
    b = p[:, t[2]] - p[:, t[0]]
    area = 0.5 * np.abs(a[0] * b[1] - a[1] * b[0])
    w = np.zeros(m.nvertices)
    for k in range(3):
        np.add.at(w, t[k], area / 3.0)
    return w


def terzaghi_case(ny, grading):
    from continuum import BiotMaterial, BiotProblem, Displacement, Drained, Traction, analytic, meshes

    h, q = 10.0, 1.0
    mat = BiotMaterial.from_lame(2.0, 3.0, alpha=0.6, M=16.0, permeability=1.5, viscosity=1.0)

    def build():
        mesh = meshes.column(h, width=1.0, nx=1, ny=ny, grading=grading)
        bcs = [Displacement("bottom", 1, 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
               Traction("top", normal=-q), Drained("top", 0.0)]
        return BiotProblem(mesh, materials={"all": mat}, bcs=bcs)

    def exact(points, t):
        return analytic.terzaghi_pressure(points[:, 1], t, mat, q, h)

    return build, exact, h**2 / mat.c


def mandel_case(nx, grading):
    from continuum import BiotMaterial, BiotProblem, Displacement, Drained, RigidPlate, analytic, meshes

    a, b, F = 1.0, 0.1, 1.0
    mat = BiotMaterial.from_lame(0.5, 0.75, alpha=0.6, M=4.705882, permeability=1.5, viscosity=1.0,
                                 allow_textbook=True)
    roots = analytic.mandel_roots(mat, 200)

    def build():
        mesh = meshes.mandel_slab(a, b, nx=nx, ny=max(2, nx // 10), grading=grading)
        bcs = [Displacement("left", 0, 0.0), Displacement("bottom", 1, 0.0), Drained("right", 0.0),
               RigidPlate("top", force=-F, component=1)]
        return BiotProblem(mesh, materials={"all": mat}, bcs=bcs)

    def exact(points, t):
        return analytic.mandel_pressure(points[:, 0], t, mat, F, a, roots=roots)

    return build, exact, a**2 / mat.c


def run_point(case, scheme, n=None, growth=None, dt0_tc=None):
    from continuum import solve

    build, exact, tc = case
    if n is not None:
        # output times exactly on the solver's uniform grid (bit-identical floats): an output time off the grid
        # would insert a tiny step and a BDF2 step ratio far beyond 1 + sqrt(2)
        k = np.unique(np.clip(np.ceil(EVAL_T * n - 1e-9).astype(int), 1, n))
        times = np.linspace(0.0, tc, n + 1)[k]
        kw = dict(n_steps=n)
    else:
        times = EVAL_T * tc
        kw = dict(growth=growth, dt0=None if dt0_tc is None else dt0_tc * tc)
    t0 = time.perf_counter()
    problem = build()
    sol = solve(problem, times=times, scheme="backward-euler" if scheme == "be-uniform" else "bdf2", **kw)
    wall = time.perf_counter() - t0
    w = _lumped_weights(problem.mesh)
    errs = []
    for i, t in enumerate(sol.times):
        pe = exact(sol.points, t)
        errs.append(np.sqrt(np.sum(w * (sol.pressure[i] - pe) ** 2) / np.sum(w * pe**2)))
    return dict(scheme=scheme, n=n, growth=growth, dt0_tc=dt0_tc, err=float(np.max(errs)),
                err_by_T=[float(e) for e in errs], T=[float(t / tc) for t in sol.times], wall_s=wall,
                n_steps=int(sol.stats["n_steps"]), n_dofs=int(sol.stats["n_dofs"]),
                n_fact=int(sol.stats["n_factorisations"]))


def _at_T(row, T):
    """The error of a run at the evaluation time nearest T (uniform runs snap T up to their step grid)."""
    i = int(np.argmin(np.abs(np.asarray(row["T"]) - T)))
    return row["err_by_T"][i]


def _fit(xs, ys):
    xs, ys = np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float))
    k, c = np.polyfit(xs, ys, 1)
    return float(k), float(c)


def sweep(name, case_fn, sizes, grading, be_list, n_list, growths, dt0s, n_space_steps):
    rows = []
    finest = sizes[-1]
    out = {"meshes": {}}
    for size in sizes:
        case = case_fn(size, grading)
        res = []
        for n in be_list:
            res.append(run_point(case, "be-uniform", n=n))
        for n in n_list:
            res.append(run_point(case, "bdf2-uniform", n=n))
        for g in growths:
            for d in dt0s:
                res.append(run_point(case, "bdf2-graded", growth=g, dt0_tc=None if d <= 0 else d))
        for r in res:
            r.update(case=name, size=size)
        rows += res
        out["meshes"][size] = _claim(res)
    # observed orders: time on the finest mesh (points above the spatial error floor), space at fine steps.
    # The max over T in [0.01, 1] is dominated by the non-smooth start (the load step), which reduces the
    # order of any scheme there; the orders are therefore fitted on the error at T = 0.3 (smooth solution).
    fine = [r for r in rows if r["size"] == finest]
    orders = {}
    for sch in ("be-uniform", "bdf2-uniform"):
        pts = sorted([(r["n"], _at_T(r, 0.3)) for r in fine if r["scheme"] == sch], key=lambda x: x[0])
        floor = min(e for _, e in pts)
        use = [(n, e) for n, e in pts if e > 3 * floor] or pts[:2]
        if len(use) >= 2:
            orders[sch] = -_fit([n for n, _ in use], [e for _, e in use])[0]
    sp = []
    for size in sizes:
        r = run_point(case_fn(size, 1.0), "bdf2-uniform", n=n_space_steps)
        sp.append((size, _at_T(r, 0.3)))
    orders["space_p2p1_uniform_mesh"] = -_fit([s for s, _ in sp], [e for _, e in sp])[0]
    out["orders"] = orders
    out["space_sweep"] = sp
    return rows, out


def _claim(res, target=1e-3):
    def cheapest(scheme):
        ok = [r for r in res if r["scheme"] == scheme and r["err"] <= target]
        return min(ok, key=lambda r: r["wall_s"]) if ok else None

    be = cheapest("be-uniform")
    best = min([r for r in (cheapest("bdf2-graded"), cheapest("bdf2-uniform")) if r is not None],
               key=lambda r: r["wall_s"], default=None)
    info = {"target": target,
            "best": best and {k: best[k] for k in ("scheme", "n", "growth", "dt0_tc", "err", "wall_s")}}
    if be is not None:
        info.update(be_needed_s=be["wall_s"], be_n=be["n"], extrapolated=False)
    else:
        pts = sorted([(r["n"], r["err"], r["wall_s"]) for r in res if r["scheme"] == "be-uniform"])
        k, c = _fit([p[0] for p in pts[-3:]], [p[1] for p in pts[-3:]])
        n_need = float(np.exp((np.log(target) - c) / k)) if k < 0 else np.inf
        kt, ct = _fit([p[0] for p in pts[-3:]], [p[2] for p in pts[-3:]])
        if k > -0.5 or n_need > 20 * pts[-1][0]:
            # the BE error has levelled off on the spatial error floor of this mesh: 1e-3 is out of reach
            info.update(be_needed_s=None, be_n=None, extrapolated=True, note="BE levels off above 1e-3 "
                        "(spatial error floor of this mesh)")
            return info
        info.update(be_needed_s=float(np.exp(ct) * n_need ** kt), be_n=n_need, extrapolated=True)
    if best is not None and info.get("be_needed_s"):
        info["ratio_be_over_best"] = info["be_needed_s"] / best["wall_s"]
    return info


def plot(rows, png, sizes_t, sizes_m):
    """Error against wall time, one panel per case; uniform sweeps as lines, graded runs as markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, name, sizes in ((axs[0], "terzaghi", sizes_t), (axs[1], "mandel", sizes_m)):
        for si, size in enumerate(sizes):
            for sch, mk, ls in (("be-uniform", "o", "-"), ("bdf2-uniform", "s", "--"), ("bdf2-graded", "^", "none")):
                sel = [r for r in rows if r["case"] == name and r["size"] == size and r["scheme"] == sch]
                key = (lambda r: r["n"]) if sch != "bdf2-graded" else (lambda r: r["wall_s"])
                pts = [(r["wall_s"], r["err"]) for r in sorted(sel, key=key)]
                if pts:
                    ax.loglog(*zip(*pts), marker=mk, ls=ls, color=f"C{si}", ms=4, label=f"{sch}, mesh {size}")
        ax.axhline(1e-3, ls=":", c="k", lw=0.8)
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("max rel. L2 pressure error, T in [0.01, 1]")
        ax.set_title(name)
        ax.legend(fontsize=6)
    Path(png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--terzaghi-ny", type=int, nargs="+", default=[20, 40, 80])
    ap.add_argument("--mandel-nx", type=int, nargs="+", default=[20, 40, 80])
    ap.add_argument("--grading", type=float, default=3.0, help="mesh grading towards the drained face")
    ap.add_argument("--be-steps", type=int, nargs="+",
                    default=[25, 50, 100, 200, 400, 800, 1600, 3200, 6400, 12800])
    ap.add_argument("--steps", type=int, nargs="+", default=[25, 50, 100, 200, 400, 800, 1600, 3200],
                    help="uniform BDF2 step counts")
    ap.add_argument("--growth", type=float, nargs="+", default=[1.05, 1.1, 1.2, 1.4])
    ap.add_argument("--dt0", type=float, nargs="+", default=[0.0, 1e-4],
                    help="first step of the graded runs in units of L^2/c (0 = solver default, first output / 8)")
    ap.add_argument("--space-steps", type=int, default=1600)
    ap.add_argument("--png", default=str(ROOT / "benchmarks" / "results" / "continuum_accuracy.png"))
    ap.add_argument("--quick", action="store_true", help="a small sweep (smoke test)")
    ap.add_argument("--replot", metavar="OUTPUT", help="redraw the PNG from a saved run's stdout (last JSON line)")
    args = ap.parse_args(argv)
    if args.replot:
        data = json.loads(Path(args.replot).read_text().strip().splitlines()[-1])
        plot(data["rows"], args.png, sorted({r["size"] for r in data["rows"] if r["case"] == "terzaghi"}),
             sorted({r["size"] for r in data["rows"] if r["case"] == "mandel"}))
        return
    if args.quick:
        args.terzaghi_ny, args.mandel_nx, args.steps, args.growth = [10, 20], [10, 20], [25, 100, 400], [1.2]
        args.be_steps, args.dt0 = [25, 100, 400], [0.0]
        args.space_steps = 400

    # warm-up (imports, first assembly)
    run_point(terzaghi_case(4, 1.0), "bdf2-uniform", n=10)
    t0 = time.perf_counter()
    rows_t, out_t = sweep("terzaghi", terzaghi_case, args.terzaghi_ny, args.grading, args.be_steps, args.steps,
                          args.growth, args.dt0, args.space_steps)
    rows_m, out_m = sweep("mandel", mandel_case, args.mandel_nx, args.grading, args.be_steps, args.steps,
                          args.growth, args.dt0, args.space_steps)
    rows = rows_t + rows_m
    print(f"{'case':9s} {'mesh':>5s} {'scheme':13s} {'n':>6s} {'growth':>6s} {'dt0/tc':>7s} {'steps':>6s} "
          f"{'DOFs':>6s} {'err':>10s} {'wall s':>8s}")
    for r in rows:
        print(f"{r['case']:9s} {r['size']:5d} {r['scheme']:13s} {str(r['n'] or '-'):>6s} "
              f"{str(r['growth'] or '-'):>6s} {str(r['dt0_tc'] or '-'):>7s} {r['n_steps']:6d} {r['n_dofs']:6d} "
              f"{r['err']:10.3e} {r['wall_s']:8.3f}")
    summary = {"terzaghi": out_t, "mandel": out_m, "sweep_wall_s": time.perf_counter() - t0}
    for name, out in (("terzaghi", out_t), ("mandel", out_m)):
        for size, c in out["meshes"].items():
            best = c.get("best")
            ratio = c.get("ratio_be_over_best")
            if c.get("be_needed_s") is None:
                print(f"{name} mesh {size}: {c.get('note', 'BE does not reach 1e-3')}; best "
                      f"{best['scheme'] + ' ' + format(best['wall_s'], '.3f') + ' s' if best else 'none reached 1e-3'}")
                continue
            print(f"{name} mesh {size}: 1e-3 by BE uniform needs {c['be_needed_s']:.3f} s"
                  f"{' (extrapolated)' if c.get('extrapolated') else ''}; best "
                  f"{best['scheme'] + ' ' + format(best['wall_s'], '.3f') + ' s' if best else 'none reached 1e-3'}"
                  f"{'; ratio ' + format(ratio, '.1f') + 'x' if ratio else ''}")
        print(f"{name} observed orders (error at T = 0.3): "
              + ", ".join(f"{k} {v:.2f}" for k, v in out["orders"].items()))
    ratios = [c["ratio_be_over_best"] for o in (out_t, out_m) for c in o["meshes"].values()
              if c.get("ratio_be_over_best")]
    summary["min_ratio_be_over_best"] = min(ratios) if ratios else None
    summary["claim_5x_met"] = bool(ratios) and min(ratios) >= 5.0
    print(f"claim (1e-3 at >= 5x less wall time than uniform BE, meshes where BE reaches it): "
          f"{'met' if summary['claim_5x_met'] else 'NOT met'}, min ratio "
          f"{summary['min_ratio_be_over_best'] if ratios else float('nan'):.1f}x")
    try:
        plot(rows, args.png, args.terzaghi_ny, args.mandel_nx)
        summary["png"] = args.png
    except Exception as exc:  # the figure must not cost the numbers
        print(f"figure not written: {exc}")
    summary["rows"] = rows
    print(json.dumps(summary, default=lambda o: o if not isinstance(o, (np.floating, np.integer)) else o.item()))


if __name__ == "__main__":
    main()
