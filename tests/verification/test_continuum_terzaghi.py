"""Terzaghi consolidation of a column against the series solution (continuum.analytic).

Set: BENCHMARKS.md (MOOSE porous_flow): h = 10 m, lambda = 2, G = 3, alpha = 0.6, M = 16, k/mu = 1.5, q = 1.
Tolerances: the accuracy target is a relative L2 pressure error <= 1e-3 at Tv = 0.01, 0.1 and 1; the settlement is held
to the same 1e-3.  The column is 1D-like (one element across), P2-P1 with 160 cells over the height, default scheme
(BDF2, early-time cure "auto") with steps growing by 1.07 from dt0 = t(Tv = 0.01) / 500.
"""
import numpy as np
import pytest
from skfem import BilinearForm, asm

from continuum import (BiotMaterial, BiotProblem, Displacement, Drained, Traction, analytic, meshes, solve)

H, Q = 10.0, 1.0
TV = np.array([0.01, 0.1, 1.0])


def material():
    return BiotMaterial.from_lame(lam=2.0, G=3.0, alpha=0.6, M=16.0, permeability=1.5, viscosity=1.0)


def column_problem(mat, ny=160, nx=1, width=0.5):
    mesh = meshes.column(H, width=width, nx=nx, ny=ny)
    bcs = [Displacement("bottom", "all", 0.0), Displacement("left", "x", 0.0), Displacement("right", "x", 0.0),
           Traction("top", normal=-Q), Drained("top")]
    return BiotProblem(mesh, {"all": mat}, bcs)


def rel_l2(sol, i, mat, t):
    M = asm(BilinearForm(lambda u, v, w: u * v), sol.system.pb)
    pe = analytic.terzaghi_pressure(sol.system.pb.doflocs[1], t, mat, Q, H)
    e = sol.p_dofs[i] - pe
    return float(np.sqrt(e @ M @ e / (pe @ M @ pe)))


@pytest.fixture(scope="module")
def terzaghi_solution():
    mat = material()
    times = np.concatenate([[0.0], TV * H ** 2 / mat.c])
    sol = solve(column_problem(mat), times, dt0=times[1] / 500, growth=1.07)
    return mat, times, sol


def test_undrained_initial_state(terzaghi_solution):
    mat, times, sol = terzaghi_solution
    # Wang 2000 sec. 3.4: p(0+) = alpha M q / (lam + 2G + alpha^2 M) = 0.69767442 (BENCHMARKS.md); the undrained
    # P2-P1 state is exact for this 1D problem up to the linear solve (1e-10)
    assert np.allclose(sol.pressure[0], 0.69767442, atol=1e-8)
    top = sol.points[:, 1] == H
    s0 = Q * H / (mat.constrained_modulus + mat.alpha ** 2 * mat.M)
    assert -sol.displacement[0][top, 1].mean() == pytest.approx(s0, rel=1e-9)


@pytest.mark.parametrize("i", [1, 2, 3])
def test_pressure_l2_error(terzaghi_solution, i):
    mat, times, sol = terzaghi_solution
    # accuracy target: relative L2 pressure error <= 1e-3 at Tv = 0.01, 0.1, 1 (measured 3.7e-4, 2.8e-4, 5.2e-4)
    assert rel_l2(sol, i, mat, times[i]) <= 1e-3


@pytest.mark.parametrize("i", [1, 2, 3])
def test_settlement(terzaghi_solution, i):
    mat, times, sol = terzaghi_solution
    top = sol.points[:, 1] == H
    s = -sol.displacement[i][top, 1].mean()
    # analytic settlement s0 + (s_inf - s0) U(Tv); tolerance 1e-3 relative (as the pressure; measured <= 5e-5)
    assert s == pytest.approx(analytic.terzaghi_settlement(times[i], mat, Q, H), rel=1e-3)


def test_degree_of_consolidation_landmarks():
    # BENCHMARKS.md: U = 50 % at Tv = 0.197 and 90 % at Tv = 0.848 (3 quoted digits -> 1e-3 in Tv)
    mat = material()
    tc = H ** 2 / mat.c
    assert analytic.terzaghi_degree(0.197 * tc, mat, H) == pytest.approx(0.5, abs=1e-3)
    assert analytic.terzaghi_degree(0.848 * tc, mat, H) == pytest.approx(0.9, abs=1e-3)


def test_short_and_long_time_forms_agree():
    # the image (erfc) form and the Fourier series are two exact forms of the same solution: 1e-9 agreement
    mat = material()
    z = np.linspace(0, H, 41)
    t = 0.04 * H ** 2 / mat.c
    p_img = analytic.terzaghi_pressure(z, t, mat, Q, H)
    import continuum.analytic as an
    k = np.arange(1, 2001)[:, None]
    m = 2 * k - 1
    p0 = an.terzaghi_p0(mat, Q)
    series = 4 * p0 / np.pi * ((-1.0) ** (k - 1) / m * np.cos(m * np.pi * z / (2 * H))
                                * np.exp(-(m ** 2) * np.pi ** 2 * 0.04 / 4)).sum(0)
    assert np.allclose(p_img, series, atol=1e-9)


def test_volume_balance_closed(terzaghi_solution):
    mat, times, sol = terzaghi_solution
    # the consistent boundary flux closes the discrete fluid balance to round-off (direct solve, 1e-10)
    assert np.max(sol.volume_balance["relative"]) < 1e-8
