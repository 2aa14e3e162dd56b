"""Speed of the continuum Biot solver: Terzaghi on a square, P2-P1, end to end.

Case (BENCHMARKS.md): the MOOSE Terzaghi set (lambda = 2, G = 3, alpha = 0.6, 1/M = 0.0625, k/mu = 1.5, q = 1) on
a 10 x 10 square, drained top loaded by q, rollers on the sides and base.  Taylor-Hood P2-P1 on an nx x nx
MeshTri of squares split in two has ``2 (2 nx + 1)^2 + (nx + 1)^2`` DOFs; nx = 128 gives the 148,739 DOFs of the
peers' figure (FEniCSx 0.5.2: 5.1 s; a plain scikit-fem script: 5.8 s on the 2-core machine).  "End to end" =
mesh + assembly + factorisation + 20 time steps.

Two solvers run in this process, one after the other, medians of ``--repeat`` runs after a warm-up:

* ``ours``: ``continuum.solve`` (SuperLU in symmetric mode, factor reused while dt is unchanged);
* ``plain``: the baseline, a plain scikit-fem script written here the way a user would (assemble the blocks,
  ``condense``, ``scipy.sparse.linalg.splu`` with scipy's defaults, 20 backward-Euler solves).

Options: ``--nx``, ``--steps``, ``--repeat``; ``--big`` adds a ~1 M-DOF 2D solve (wall time and peak RSS; must fit
in 24 GB); ``--3d`` adds a ~200k-DOF 3D problem on the iterative path.  Prints a table; the last line is one JSON
object with the figures.
"""
from __future__ import annotations

import argparse
import gc
import json
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

H = 10.0
LAM, G, ALPHA, MINV, MOB, Q = 2.0, 3.0, 0.6, 0.0625, 1.5, 1.0


def n_dofs_p2p1(nx: int) -> int:
    return 2 * (2 * nx + 1) ** 2 + (nx + 1) ** 2


def _times(steps: int):
    # 20 uniform steps up to T_v = c t / h^2 = 0.5 (c = 13.95 m^2/s for this set)
    c = 13.95348837
    t_end = 0.5 * H**2 / c
    return np.linspace(0.0, t_end, steps + 1)[1:]


# --------------------------------------------------------------------------------------------- plain baseline
def run_plain(nx: int, steps: int) -> dict:
    """A plain scikit-fem Terzaghi solve (the in-process baseline)."""
    from skfem import (Basis, BilinearForm, ElementTriP1, ElementTriP2, ElementVector, FacetBasis, LinearForm,
                       MeshTri, asm)
    from skfem.helpers import div, dot, grad
    from skfem.models.elasticity import linear_elasticity

    t0 = time.perf_counter()
    x = np.linspace(0.0, H, nx + 1)
    m = MeshTri.init_tensor(x, x).with_boundaries({
        "top": lambda p: np.isclose(p[1], H), "bottom": lambda p: np.isclose(p[1], 0.0),
        "sides": lambda p: np.isclose(p[0], 0.0) | np.isclose(p[0], H)})
    eu = ElementVector(ElementTriP2())
    bu = Basis(m, eu)
    bp = Basis(m, ElementTriP1(), quadrature=bu.quadrature)

    @BilinearForm
    def coupling(u, q, w):
        return q * div(u)

    @BilinearForm
    def mass(p, q, w):
        return p * q

    @BilinearForm
    def lap(p, q, w):
        return dot(grad(p), grad(q))

    @LinearForm
    def load(v, w):
        return -Q * v[1]

    A = asm(linear_elasticity(LAM, G), bu)
    B = asm(coupling, bu, bp)
    Mp = asm(mass, bp)
    Lp = asm(lap, bp)
    f = asm(load, FacetBasis(m, eu, facets=m.boundaries["top"]))
    times = _times(steps)
    dt = times[0]
    K = sp.bmat([[A, -ALPHA * B.T], [-ALPHA * B, -(MINV * Mp + dt * MOB * Lp)]], format="csr")
    D = np.concatenate([bu.get_dofs("bottom").nodal["u^2"], bu.get_dofs("sides").nodal["u^1"],
                        bp.get_dofs("top").all() + bu.N])
    I = np.setdiff1d(np.arange(K.shape[0]), D)
    Kc = K[I][:, I].tocsc()
    t_asm = time.perf_counter() - t0
    t1 = time.perf_counter()
    lu = spla.splu(Kc)
    t_fac = time.perf_counter() - t1
    t2 = time.perf_counter()
    x = np.zeros(K.shape[0])
    Cold = -(MINV * Mp)
    for _ in times:
        rhs = np.concatenate([f, Cold @ x[bu.N:] - ALPHA * B @ x[:bu.N]])
        x[I] = lu.solve(rhs[I])
    t_steps = time.perf_counter() - t2
    return dict(n_dofs=int(K.shape[0]), assembly_s=t_asm, factor_s=t_fac, per_step_s=t_steps / len(times),
                wall_s=time.perf_counter() - t0, p_base=float(x[bu.N:][np.argmin(bp.doflocs[1])]))


# --------------------------------------------------------------------------------------------- ours
def terzaghi_problem(nx: int, ny: int | None = None, width: float = H):
    from continuum import BiotMaterial, BiotProblem, Displacement, Drained, Traction, meshes

    mat = BiotMaterial.from_lame(LAM, G, alpha=ALPHA, M=1.0 / MINV, permeability=MOB, viscosity=1.0,
                                 allow_textbook=True)
    mesh = meshes.column(H, width=width, nx=nx, ny=ny or nx)
    bcs = [Displacement("bottom", 1, 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
           Traction("top", normal=-Q), Drained("top", pressure=0.0)]
    region = next(iter(mesh.regions))
    return BiotProblem(mesh, materials={region: mat}, bcs=bcs)


def run_ours(nx: int, steps: int, linear_solver: str = "auto", scheme: str = "backward-euler") -> dict:
    from continuum import solve

    t0 = time.perf_counter()
    problem = terzaghi_problem(nx)
    times = _times(steps)
    sol = solve(problem, times=times, scheme=scheme, n_steps=steps, linear_solver=linear_solver)
    wall = time.perf_counter() - t0
    st = dict(sol.stats)
    base = int(np.argmin(sol.points[:, 1] + 1e-9 * sol.points[:, 0]))
    return dict(n_dofs=int(st.get("n_dofs", 0)), assembly_s=float(st.get("assembly_s", np.nan)),
                factor_s=float(st.get("factor_s", np.nan)),
                per_step_s=float(st.get("solve_s", np.nan)) / max(steps, 1), wall_s=wall,
                p_base=float(sol.pressure[-1, base]), linear_solver=str(st.get("linear_solver", linear_solver)),
                n_factorisations=int(st.get("n_factorisations", -1)))


def _median_runs(fn, repeat, *args, **kw):
    fn(*args, **kw) if repeat > 1 else None  # warm-up (imports, numba/JIT caches, page faults)
    runs = []
    for _ in range(repeat):
        gc.collect()
        runs.append(fn(*args, **kw))
    out = {k: (statistics.median([r[k] for r in runs]) if isinstance(runs[0][k], float) else runs[0][k])
           for k in runs[0]}
    out["walls_s"] = [r["wall_s"] for r in runs]
    return out


def _peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kB -> GB on Linux


def run_big(n_target: int = 1_000_000) -> dict:
    """A ~1 M-DOF 2D solve (column, 5 steps): wall time and peak RSS of this process."""
    nx = int(round((-10 + np.sqrt(100 + 36 * (n_target - 3))) / 18))
    t0 = time.perf_counter()
    r = run_ours(nx, 5)
    r["wall_s"] = time.perf_counter() - t0
    r["peak_rss_gb"] = _peak_rss_gb()
    r["nx"] = nx
    return r


def run_3d(n_target: int = 200_000) -> dict:
    """A ~200k-DOF 3D Terzaghi column (box3d, P2-P1 tets) on the iterative path: undrained start + 2 steps."""
    from continuum import BiotMaterial, BiotProblem, Displacement, Drained, Traction, meshes, solve

    # box3d(nx, ny, nz) of cubes split into 6 tets: P2 nodes (2n+1)^3 -> 3 (2n+1)^3 + (n+1)^3 DOFs
    n = 1
    while 3 * (2 * n + 1) ** 3 + (n + 1) ** 3 < n_target:
        n += 1
    mat = BiotMaterial.from_lame(LAM, G, alpha=ALPHA, M=1.0 / MINV, permeability=MOB, viscosity=1.0,
                                 allow_textbook=True)
    t0 = time.perf_counter()
    mesh = meshes.box3d(H, H, H, nx=n, ny=n, nz=n)
    bcs = [Displacement("bottom", 2, 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
           Displacement("front", 1, 0.0), Displacement("back", 1, 0.0), Traction("top", normal=-Q),
           Drained("top", pressure=0.0)]
    problem = BiotProblem(mesh, materials={next(iter(mesh.regions)): mat}, bcs=bcs)
    sol = solve(problem, times=_times(2), scheme="bdf2", n_steps=2, linear_solver="iterative")
    st = dict(sol.stats)
    return dict(n=n, n_dofs=int(st.get("n_dofs", 0)), wall_s=time.perf_counter() - t0,
                peak_rss_gb=_peak_rss_gb(), linear_solver=str(st.get("linear_solver", "iterative")),
                iterations=st.get("iterations", None))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nx", type=int, default=128, help="cells per side (128 -> 148,739 DOFs)")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--big", action="store_true", help="also a ~1M-DOF 2D solve (wall time, peak RSS)")
    ap.add_argument("--3d", dest="three_d", action="store_true", help="also a ~200k-DOF 3D iterative solve")
    ap.add_argument("--skip-plain", action="store_true", help="do not run the plain scikit-fem baseline")
    args = ap.parse_args(argv)

    res = {"case": "terzaghi-square-P2P1", "nx": args.nx, "n_dofs": n_dofs_p2p1(args.nx), "steps": args.steps,
           "repeat": args.repeat, "peer_fenicsx_s": 5.1, "peer_plain_skfem_doc_s": 5.8}
    rows = []
    ours = _median_runs(run_ours, args.repeat, args.nx, args.steps)
    res["ours"] = ours
    rows.append(("ours (continuum.solve)", ours))
    if not args.skip_plain:
        plain = _median_runs(run_plain, args.repeat, args.nx, args.steps)
        res["plain"] = plain
        rows.append(("plain scikit-fem (baseline)", plain))
        res["speedup_vs_plain"] = plain["wall_s"] / ours["wall_s"]
        # same physics: the base pressure of the two solves must agree (else the timing compares different work)
        res["p_base_rel_diff"] = abs(ours["p_base"] - plain["p_base"]) / abs(plain["p_base"])
    res["meets_bar_5p1s"] = bool(ours["wall_s"] <= 5.1)

    print(f"Terzaghi square P2-P1, nx = {args.nx}, {res['n_dofs']:,} DOFs, {args.steps} steps, "
          f"median of {args.repeat}")
    print(f"{'solver':32s} {'wall s':>8s} {'asm s':>8s} {'factor s':>9s} {'s/step':>8s}")
    for name, r in rows:
        print(f"{name:32s} {r['wall_s']:8.2f} {r['assembly_s']:8.2f} {r['factor_s']:9.2f} {r['per_step_s']:8.3f}")
    if "speedup_vs_plain" in res:
        print(f"ours / plain wall-time ratio: {1 / res['speedup_vs_plain']:.2f} "
              f"(speed-up {res['speedup_vs_plain']:.2f}x); base-pressure agreement {res['p_base_rel_diff']:.1e}")
    print(f"bar (FEniCSx 0.5.2, 5.1 s): {'met' if res['meets_bar_5p1s'] else 'NOT met'}")
    if args.big:
        big = run_big()
        res["big"] = big
        print(f"big 2D: {big['n_dofs']:,} DOFs, {big['wall_s']:.1f} s, peak RSS {big['peak_rss_gb']:.2f} GB, "
              f"solver {big['linear_solver']}")
    if args.three_d:
        r3 = run_3d()
        res["3d"] = r3
        print(f"3D: {r3['n_dofs']:,} DOFs, {r3['wall_s']:.1f} s, peak RSS {r3['peak_rss_gb']:.2f} GB, "
              f"solver {r3['linear_solver']}")
    print(json.dumps(res, default=float))


if __name__ == "__main__":
    main()
