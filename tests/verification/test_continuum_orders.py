"""Observed orders of accuracy, from error curves fitted in log-log (least squares).

Time: Terzaghi column (BENCHMARKS.md set), fixed mesh, uniform steps n = 8..64 to T = 0.2 h^2/c; the error is
measured against a 2048-step BDF2 solution on the same mesh (so the spatial error cancels).  With a smooth load
q(t) = sin^2(pi t / 2T), the expected orders are 1 (backward Euler) and 2 (BDF2) (Hairer & Wanner II); the
tolerance 0.15 on the fitted slope covers the pre-asymptotic range (measured 0.98 and 1.96).  With a step load
BDF2 started by one backward-Euler step keeps (at least) order 1.8 (measured 2.10 over n = 8..64).
Space: Taylor-Hood P2-P1 gives O(h^2) for the P1 pressure in L2, and here O(h^2) for the displacement (its error
is driven by the pressure through the coupling); measured slopes 1.98 and 2.00, tolerance 0.15.
"""
import numpy as np
import pytest
from skfem import Basis, Functional

from continuum import BiotMaterial, BiotProblem, Displacement, Drained, Traction, analytic, meshes, solve

H = 10.0


def material():
    return BiotMaterial.from_lame(lam=2.0, G=3.0, alpha=0.6, M=16.0, permeability=1.5, viscosity=1.0)


def problem(mat, ny, load):
    mesh = meshes.column(H, width=0.5, nx=1, ny=ny)
    bcs = [Displacement("bottom", "all", 0.0), Displacement("left", "x", 0.0), Displacement("right", "x", 0.0),
           Traction("top", normal=load), Drained("top")]
    return BiotProblem(mesh, {"all": mat}, bcs)


def slope(x, y):
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


@pytest.mark.parametrize("scheme, smooth, expected, tol", [
    ("backward-euler", True, 1.0, 0.15),
    ("bdf2", True, 2.0, 0.15),
    ("bdf2", False, 2.0, 0.2),
])
def test_time_order(scheme, smooth, expected, tol):
    mat = material()
    T = 0.2 * H ** 2 / mat.c
    load = (lambda t: -np.sin(0.5 * np.pi * min(t / T, 1.0)) ** 2) if smooth else -1.0
    pr = problem(mat, 20, load)
    ref = solve(pr, [T], n_steps=2048, first_step="plain").p_dofs[-1]
    ns = np.array([8, 16, 32, 64])
    errs = [np.linalg.norm(solve(pr, [T], scheme=scheme, n_steps=int(n), first_step="plain").p_dofs[-1] - ref)
            / np.linalg.norm(ref) for n in ns]
    order = -slope(ns, errs)
    if smooth:
        assert order == pytest.approx(expected, abs=tol)
    else:
        assert order >= expected - tol


def test_space_order():
    mat = material()
    T = 0.1 * H ** 2 / mat.c
    hs, ep, eu = [], [], []
    for ny in (4, 8, 16, 32):
        sol = solve(problem(mat, ny, -1.0), [T], n_steps=800, first_step="plain")
        pb6 = Basis(sol.system.pb.mesh, sol.system.pb.elem, intorder=6)
        ub6 = Basis(sol.system.ub.mesh, sol.system.ub.elem, intorder=6)

        @Functional
        def perr(w):
            return (w["ph"] - analytic.terzaghi_pressure(w.x[1], T, mat, 1.0, H)) ** 2

        @Functional
        def uerr(w):
            return (w["uh"][1] - analytic.terzaghi_displacement(w.x[1], T, mat, 1.0, H)) ** 2

        ep.append(np.sqrt(perr.assemble(pb6, ph=pb6.interpolate(sol.p_dofs[-1]))))
        eu.append(np.sqrt(uerr.assemble(ub6, uh=ub6.interpolate(sol.u_dofs[-1]))))
        hs.append(H / ny)
    assert slope(hs, ep) == pytest.approx(2.0, abs=0.15)
    assert slope(hs, eu) == pytest.approx(2.0, abs=0.15)
