"""Cryer's sphere: the analytic solution (continuum.analytic_cryer) and the 3D P2-P1 solver against it.

Expected values:
- p(0, 0+) = B q (Skempton's undrained response to an isotropic load) - exact in the closed form.
- The centre-pressure overshoot for incompressible constituents (alpha = 1, B = 1) and drained Poisson ratio
  0 to 0.1 is "about 1.5" (BENCHMARKS.md, citing Cryer 1963 / Cheng 2016 Sec. 7; the bound 1.4-1.6 is that
  statement's precision, not a published number).
- The series (roots of the characteristic equation) must equal an independent numerical Laplace inversion
  (fixed Talbot) of the same transform to ~1e-7 (Talbot with 48 nodes is accurate to ~1e-9 here).
- FE: the accuracy target puts the centre-pressure overshoot within 2 % of the exact peak.
"""
import time

import numpy as np
import pytest

from continuum.analytic_cryer import CryerSolution, sphere_octant, talbot_inverse


def _incompressible(nu, K=1.0, mobility=1.0):
    G = 3.0 * K * (1.0 - 2.0 * nu) / (2.0 * (1.0 + nu))
    return CryerSolution(K=K, G=G, alpha=1.0, M=1e12, mobility=mobility)


def test_cryer_initial_value_is_skempton():
    # a compressible set (alpha = 0.6, M = 16, K = 4, G = 3: the MOOSE/Terzaghi constants) so that B != 1
    s = CryerSolution(K=4.0, G=3.0, alpha=0.6, M=16.0, mobility=1.5, load=2.0)
    B = 0.6 * 16.0 / (4.0 + 0.36 * 16.0)
    assert s.p0 == pytest.approx(B * 2.0, rel=1e-14)
    # initial value theorem on the Laplace transform: lim_{s->oo} s p~(0, s) = B q
    big = 1e14
    assert (big * s.laplace_centre_pressure(big)).real == pytest.approx(B * 2.0, rel=1e-6)
    # and the time-domain value at t -> 0+: the rise is ~ sqrt(t) so at t = 1e-12 t_c it is within 1e-4
    tc = s.radius**2 / s.c
    assert s.centre_pressure([1e-12 * tc])[0] == pytest.approx(B * 2.0, rel=1e-4)


@pytest.mark.parametrize("nu", [0.0, 0.1])
def test_cryer_overshoot_about_one_and_a_half(nu):
    s = _incompressible(nu)
    t_pk, p_pk = s.peak()
    ratio = p_pk / s.p0
    # Cryer (1963) / BENCHMARKS.md: about 1.5 for common sets; Mandel's 2D rise is far smaller (~1.1)
    assert 1.4 < ratio < 1.6, ratio
    # the peak is a true maximum of the independently inverted transform (Talbot) on either side
    tp = talbot_inverse(s.laplace_centre_pressure, [0.9 * t_pk, t_pk, 1.1 * t_pk])
    assert tp[1] == pytest.approx(p_pk, rel=1e-7) and tp[0] < p_pk and tp[2] < p_pk
    # and it comes before the first mode dominates: c t / R^2 well below 0.2 (e^-(xi_1^2) 0.2 already ~0.4)
    assert t_pk * s.c / s.radius**2 < 0.2
    # p decays to zero in the long run, and stays positive
    assert abs(s.centre_pressure([3.0 / s.c])[0]) < 1e-3 * s.p0


def test_cryer_series_equals_laplace_inversion():
    s = CryerSolution(K=4.0, G=3.0, alpha=0.6, M=16.0, mobility=1.5)
    tc = s.radius**2 / s.c
    ts = tc * np.array([1e-3, 1e-2, 0.03, 0.1, 0.3, 1.0])
    series = s.centre_pressure(ts)
    talbot = talbot_inverse(s.laplace_centre_pressure, ts)
    np.testing.assert_allclose(series, talbot, rtol=1e-7, atol=1e-8 * s.p0)


def test_cryer_field_consistency():
    s = _incompressible(0.2)
    ts = np.array([0.01, 0.1]) / s.c
    # drained surface p(R, t) = 0; the field's r -> 0 limit equals the centre formula
    assert np.all(np.abs(s.pressure(s.radius, ts)) < 1e-10)
    np.testing.assert_allclose(s.pressure(1e-9, ts), s.centre_pressure(ts), rtol=1e-8)
    # surface displacement: undrained start -q R/(3 Ku) (Ku = K + alpha^2 M), drained end -q R/(3 K);
    # a compressible set so that the undrained value is not ~0; at t = 1e-12 R^2/c the drained skin
    # (~sqrt(c t)) changes the mean pressure by ~1e-5 relative
    s = CryerSolution(K=4.0, G=3.0, alpha=0.6, M=16.0, mobility=1.5)
    u = s.surface_displacement([1e-12 / s.c, 50.0 / s.c])
    assert u[1] == pytest.approx(-s.load * s.radius / (3 * s.K), rel=1e-8)
    assert u[0] == pytest.approx(-s.load * s.radius / (3 * s.Ku), rel=1e-4)


def test_sphere_octant_mesh():
    tm = sphere_octant(2.0, 3)
    m = tm.mesh
    r = np.linalg.norm(m.p, axis=0)
    outer = np.unique(m.facets[:, tm.boundaries["outer"]])
    # every vertex of the curved face lies on the sphere; no vertex outside it
    np.testing.assert_allclose(r[outer], 2.0, rtol=1e-12)
    assert r.max() <= 2.0 * (1 + 1e-12)
    for axis, name in enumerate(("x0", "y0", "z0")):
        assert np.all(np.abs(m.p[axis, np.unique(m.facets[:, tm.boundaries[name]])]) < 1e-12)


def _cryer_fe(nrefs, n_steps, linear_solver="direct", first_step="plain"):
    from continuum import BiotMaterial, BiotProblem, Displacement, Drained, Traction, solve

    # the cryer.toml set: incompressible constituents, nu = 0.071 -> exact overshoot 1.488
    mat = BiotMaterial.from_moduli(1e8, 1.2e8, alpha=1.0, M=5.5e9, permeability=1e-13, viscosity=1e-3, dim=3)
    exact = CryerSolution.from_material(mat, radius=1.0, load=1e5)
    tm = sphere_octant(1.0, nrefs)
    bcs = [Displacement("x0", 0, 0.0), Displacement("y0", 1, 0.0), Displacement("z0", 2, 0.0),
           Traction("outer", normal=-1e5), Drained("outer", 0.0)]
    problem = BiotProblem(tm, {"all": mat}, bcs)
    # uniform steps up to 0.15 R^2/c (the peak is at 0.058 R^2/c).  first_step="plain" here: the plain scheme's
    # early overshoot (20 % above the exact maximum at the first output on nrefs = 3) stays at the drained surface,
    # far from the centre.  The default cure ("auto") now fades with c t/h^2 (continuum.timestepping); before
    # that it damped the Mandel-Cryer peak by 8.8 % on nrefs = 3 and 2.5 % on nrefs = 4
    times = np.linspace(0.0, 0.15 / mat.c, n_steps + 1)[1:]
    sol = solve(problem, times=times, n_steps=n_steps, first_step=first_step, linear_solver=linear_solver)
    centre = int(np.argmin(np.linalg.norm(sol.points, axis=1)))
    return sol, sol.pressure[:, centre], exact


def test_cryer_fe_centre_overshoot_within_two_percent():
    t0 = time.perf_counter()
    sol, pc, exact = _cryer_fe(nrefs=3, n_steps=60)
    t_pk, p_pk = exact.peak()
    i = int(np.argmax(pc))
    # accuracy target: Cryer centre-pressure overshoot within 2 % of the exact peak.  Measured: +0.9 % on
    # this 512-tet octant (3,072 DOFs), +0.1 % on 4,096 tets (nrefs = 4, 22 s) - the error converges.
    assert abs(pc[i] / p_pk - 1.0) < 0.02, (pc[i] / exact.p0, p_pk / exact.p0)
    # the peak is where it should be: within one output spacing (2.5 % of 0.15 R^2/c ~ 6 % of t_peak) + 5 %
    assert abs(sol.times[i] / t_pk - 1.0) < 0.12
    # and the whole curve follows the exact one (max deviation relative to the peak; ~3 % expected here,
    # dominated by the coarse mesh at the earliest times)
    dev = np.max(np.abs(pc - exact.centre_pressure(sol.times))) / p_pk
    assert dev < 0.06, dev
    assert time.perf_counter() - t0 < 60


def test_cryer_fe_iterative_path_matches_direct():
    # the block-preconditioned iterative solver (continuum.iterative) inside the 3D time loop gives the direct
    # solution: its true-residual tolerance 1e-10 bounds the difference far below 1e-6 of the peak
    sol_d, pc_d, _ = _cryer_fe(nrefs=2, n_steps=10, linear_solver="direct")
    sol_i, pc_i, _ = _cryer_fe(nrefs=2, n_steps=10, linear_solver="iterative")
    assert sol_i.stats["linear_solver"] == "iterative"
    np.testing.assert_allclose(pc_i, pc_d, rtol=0, atol=1e-6 * np.max(np.abs(pc_d)))
    np.testing.assert_allclose(sol_i.displacement, sol_d.displacement, rtol=0,
                               atol=1e-6 * np.max(np.abs(sol_d.displacement)))


def test_cryer_fe_default_cure_keeps_overshoot_within_two_percent():
    # the same target with the DEFAULT scheme (first_step="auto"): the early-time cure must not damp the Mandel-Cryer
    # peak by more than 2 %.  Measured: -1.5 % on this 512-tet octant (3,072 DOFs; -8.8 % with a
    # cure kept on while c dt/h^2 is small), -0.0 % on nrefs = 4 (20,604 DOFs, 17 s)
    sol, pc, exact = _cryer_fe(nrefs=3, n_steps=60, first_step="auto")
    t_pk, p_pk = exact.peak()
    i = int(np.argmax(pc))
    assert sol.stats["n_stabilised_steps"] > 0      # the cure did act (c dt/h^2 ~ 0.04-0.13 here)
    assert abs(pc[i] / p_pk - 1.0) < 0.02, (pc[i] / exact.p0, p_pk / exact.p0)
    # the peak time within one output spacing + 5 % as for the plain scheme (measured 1.03 t_peak)
    assert abs(sol.times[i] / t_pk - 1.0) < 0.12
    # after the cure has faded (t >= t_peak / 2) the curve follows the exact one as the plain scheme's does
    # (6 % as above; measured 2.4 %).  Earlier the cure is visible: 0.19 p0 too high at the first output
    late = sol.times >= 0.5 * t_pk
    dev = np.max(np.abs(pc - exact.centre_pressure(sol.times))[late]) / p_pk
    assert dev < 0.06, dev
