"""Mandel's problem (quarter slab, rigid frictionless plate) against the analytic solution (continuum.analytic).

Set: BENCHMARKS.md (MOOSE = PETSc ex53): a = 1, b = 0.1, lambda = 0.5, G = 0.75, alpha = 0.6, M = 4.705882,
k/mu = 1.5, F = 1 (force on each half-width a; total 2F), a textbook set with B = 1.048 > 1 (allow_textbook).
Tolerances: the accuracy target puts the centre-pressure peak (the Mandel-Cryer rise) within 0.5 % of the exact peak at
the right time; displacements are held to 1 % of their magnitude.
"""
import numpy as np
import pytest

from continuum import BiotMaterial, BiotProblem, Displacement, Drained, RigidPlate, analytic, meshes, solve

A, B_, F = 1.0, 0.1, 1.0


def material(**kw):
    base = dict(lam=0.5, G=0.75, alpha=0.6, M=4.705882352941177, permeability=1.5, viscosity=1.0,
                allow_textbook=True)
    base.update(kw)
    return BiotMaterial.from_lame(**base)


def mandel_problem(mat, nx=32, ny=2):
    mesh = meshes.mandel_slab(A, B_, nx=nx, ny=ny)
    bcs = [Displacement("left", "x", 0.0), Displacement("bottom", "y", 0.0), RigidPlate("top", force=-F),
           Drained("right")]
    return BiotProblem(mesh, {"all": mat}, bcs)


@pytest.fixture(scope="module")
def mandel():
    mat = material()
    t_peak, p_peak = analytic.mandel_peak(mat, F, A)
    tc = A ** 2 / mat.c
    times = np.unique(np.concatenate([[0.0], np.linspace(0.5, 1.5, 11) * t_peak, [0.1 * tc, 0.5 * tc]]))
    sol = solve(mandel_problem(mat), times, dt0=t_peak / 200, growth=1.1)
    return mat, times, sol, t_peak, p_peak


def test_analytic_mandel_values():
    mat = material()
    # Cheng 2016 sec. 7.8: p(x, 0+) = F B (1 + nu_u) / (3a); BENCHMARKS.md B = 1.048035, nu_u = 0.372627
    assert analytic.mandel_p0(mat, F, A) == pytest.approx(1.048035 * 1.372627 / 3, rel=2e-6)
    # the series at t -> 0+ reproduces p0 away from the drained side (200 terms: 1e-3)
    p = analytic.mandel_pressure(np.array([0.0, 0.5]), 1e-9, mat, F, A, n_terms=2000)
    assert np.allclose(p, analytic.mandel_p0(mat, F, A), rtol=1e-3)
    # the Mandel-Cryer rise: the centre peak exceeds p0 (BENCHMARKS.md)
    t_peak, p_peak = analytic.mandel_peak(mat, F, A)
    assert p_peak > 1.03 * analytic.mandel_p0(mat, F, A)


def test_undrained_response(mandel):
    mat, times, sol, _, _ = mandel
    p0 = analytic.mandel_p0(mat, F, A)
    # the undrained state is uniform: exact for P2-P1 up to the solve (1e-9 relative)
    assert np.allclose(sol.pressure[0], p0, rtol=1e-9)
    # plate displacement at 0+: u_y(b) = -F (1 - nu_u) b / (2 G a) (Abousleiman et al. 1996)
    assert sol.plate_displacement["top"][0] == pytest.approx(-F * (1 - mat.nu_u) * B_ / (2 * mat.G * A), rel=1e-9)


def test_centre_pressure_peak_value_and_time(mandel):
    mat, times, sol, t_peak, p_peak = mandel
    i0 = int(np.argmin(np.linalg.norm(sol.points, axis=1)))
    pc = sol.pressure[:, i0]
    sel = (times >= 0.5 * t_peak * (1 - 1e-12)) & (times <= 1.5 * t_peak * (1 + 1e-12))
    tt, pp = times[sel], pc[sel]
    j = int(np.argmax(pp))
    # parabola through the three samples around the numerical maximum
    c2, c1, c0 = np.polyfit(tt[j - 1:j + 2], pp[j - 1:j + 2], 2)
    t_num, p_num = -c1 / (2 * c2), c0 - c1 ** 2 / (4 * c2)
    # accuracy target: peak within 0.5 % (measured ~0.02 %); time within 5 % (the peak is flat: 1 % of its height
    # spans about +-20 % in time)
    assert p_num == pytest.approx(p_peak, rel=5e-3)
    assert t_num == pytest.approx(t_peak, rel=5e-2)


@pytest.mark.parametrize("which", [3, -2, -1])
def test_displacements(mandel, which):
    mat, times, sol, _, _ = mandel
    t = times[which]
    x, y = sol.points[:, 0], sol.points[:, 1]
    ux, uy = analytic.mandel_displacement(x, y, t, mat, F, A)
    # 1 % of the largest magnitude (measured ~3e-4)
    assert np.max(np.abs(sol.displacement[which][:, 0] - ux)) <= 1e-2 * np.max(np.abs(ux))
    assert np.max(np.abs(sol.displacement[which][:, 1] - uy)) <= 1e-2 * np.max(np.abs(uy))
    assert sol.plate_displacement["top"][which] == pytest.approx(uy.min(), rel=1e-2)


def test_pressure_profile_late(mandel):
    mat, times, sol, _, p_peak = mandel
    pe = analytic.mandel_pressure(sol.points[:, 0], times[-1], mat, F, A)
    # 1 % of the peak pressure (measured ~1e-4)
    assert np.max(np.abs(sol.pressure[-1] - pe)) <= 1e-2 * p_peak
