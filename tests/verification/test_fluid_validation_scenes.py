"""The seed's fluid validation tests on small packings, against their analytic expectations.
The full-size scenes are workflows/scenes/{isochoric-pressurization,inflow-outflow,uniaxial-pressurization,
consolidation}.toml; these run the same functions (workflows.jobs.fluid_job) on fewer grains."""
import numpy as np

from workflows.jobs import fluid_job as J


def _cfg(grains, aspect=1.0):
    pk = J.PACKING.defaults()
    pk.update(grains=grains, aspect=aspect)
    fd = J.FLUID.defaults()
    fd["residual_aperture_m"] = 1e-5
    return pk, fd


def test_isochoric_wall_stress_rises_by_alpha_dp():
    pk, fd = _cfg(150)
    out = J.run_isochoric(pk, fd, [3e4, 6e4, 9e4], 400)
    # rigid grains: Biot alpha = 1 (EQUATIONS.md); the scene's tolerance is 2 %
    assert abs(out["slope"] - 1.0) <= 0.02
    # the effective (contact) stress is unchanged by a uniform pressure: within 2 % of the compaction stress
    eff = out["eff_stress"].mean(axis=1)
    assert np.all(np.abs(eff - eff[0]) <= 0.02 * eff[0])
    # started at rest (fluid_start.equilibrate): the sealed sample holds its pressure to 1e-3 of the range, so each
    # stage reaches its target (2 %, the scene's tolerance; an unrested start reaches 64.9 kPa for 20 kPa)
    assert out["sealed_drift"] <= 1e-3
    assert np.all(np.abs(out["p"][1:] - out["targets"]) <= 0.02 * out["targets"])


def test_inflow_outflow_plateaus_and_return():
    pk, fd = _cfg(150)
    out = J.run_inflow_outflow(pk, fd, [1e-5, -1e-5], 200, 300)
    # plateau dp = M dVf / V with M = Kf / phi (rigid skeleton): the scene's tolerance, 2 %
    assert abs(out["plateaus"][0] - out["expected"][0]) <= 0.02 * out["expected"][0]
    # outflow returns the sample to its start: within 1 % of the plateau (the scene's tolerance)
    assert abs(out["plateaus"][1]) <= 0.01 * out["expected"][0]


def test_uniaxial_pressurization_matches_1d_diffusion():
    pk, fd = _cfg(200, aspect=0.3)
    out = J.run_uniaxial(pk, fd, 1e4, 0.5, 1000)
    # width-averaged p(x,t) vs the 1D series with D = k M / mu measured on the same network: the scene's bar, 5 %
    assert out["l2"] <= 0.05, out["l2"]


def test_consolidation_column_matches_terzaghi():
    # The shipped `consolidation` scene (200 grains, 2:1 column, load 2e4 Pa on 1e5 Pa, preload 1.5 x the load,
    # w0 = 1e-5 m), seed 0, against Terzaghi with E_oed, b and k measured on the same packing, for the load the
    # servo wall applied (superposed step solutions).  The bars: settlement error <= 5 % of s_inf for
    # Tv >= 0.02 (measured 4.3 %; seeds 1, 2: 2.4 %, 3.2 %), deep pore pressure right after loading within 2.5 %
    # of the load (measured 0.4 %; seeds 1, 2: 0.3 %, 1.1 %; with PFC's damping, which holds load against the
    # creeping column, and without the throat shear it is 2.3 % below).
    pk = J.PACKING.defaults()
    pk.update(grains=200, aspect=2.0)
    fd = J.FLUID.defaults()
    fd["residual_aperture_m"] = 1e-5
    out = J.run_consolidation(pk, fd, 2e4, 1.0, 60000, seed=0, preload_ratio=1.5)
    assert out["err"] <= 0.05, out["err"]
    dp = abs(out["p_deep0"] - out["p_ana0"]) / out["load"]
    assert dp <= 0.025, dp
    # the servo brings the step load: the PI wall overshoots it (by 4.9 % at most here, 2.5-3.5 % on seeds 1, 2;
    # bound 6 %, a regression bound), and the top-wall stress is within 1 % of base + load from Tv = 0.03 on
    # (1.04 % at Tv = 0.02, 0.45 % from 0.03; seeds 1, 2: 0.51 %, 0.64 %)
    assert out["sigma_total"].max() - 1.2e5 <= 0.06 * 2e4
    sel = out["Tv"] >= 0.03
    assert abs(out["sigma_total"][sel] - 1.2e5).max() <= 0.01 * 2e4


def test_terzaghi_band_pressure():
    # Terzaghi's band-averaged deep pressure: 1 at Tv -> 0; at late times the first mode alone,
    # (8/pi^2)-type decay: p/p0 = (2/M) <sin(M z)> exp(-M^2 Tv) with M = pi/2 (1e-6: higher modes ~ exp(-9 M^2 Tv))
    import math
    Tv = 2.0
    zs = np.linspace(0.85, 1.0, 31)
    ref = (4 / math.pi) * np.sin(math.pi / 2 * zs).mean() * math.exp(-(math.pi / 2) ** 2 * Tv)
    assert abs(J.terzaghi_pressure([Tv], 0.85, 1.0)[0] - ref) <= 1e-6
    assert abs(J.terzaghi_pressure([1e-4], 0.85, 1.0)[0] - 1.0) <= 1e-6


def test_terzaghi_history_superposes_step_solutions():
    import math
    Tv = np.array([0.01, 0.05, 0.2, 1.0])
    # a single step at Tv = 0.004 of size 3: exactly 3 U(Tv - 0.004) (one increment, same series)
    t_load = np.linspace(0.004, 2.0, 500)
    out = J.terzaghi_history(Tv, t_load, np.full(500, 3.0), J.terzaghi_degree)
    assert np.allclose(out, 3.0 * J.terzaghi_degree(Tv - 0.004), rtol=0, atol=1e-14)
    # a linear ramp 0 -> 1 over Tv_r = 0.02, then held: for Tv > Tv_r the closed form
    # U_r = 1 - sum 2/M^4 (exp(-M^2 (Tv - Tv_r)) - exp(-M^2 Tv)) / Tv_r; the ramp sampled every 1e-5 and taken
    # in increments of 1e-5 reproduces it to the discretisation, ~(increment) * dU/dTv <= 1e-3
    Tr = 0.02
    t_load = np.arange(1, 200001) * 1e-5
    q = np.minimum(t_load / Tr, 1.0)
    num = J.terzaghi_history(Tv[1:], t_load, q, J.terzaghi_degree, max_increments=100000)
    m = (2 * np.arange(200) + 1) * math.pi / 2
    ref = 1.0 - np.array([np.sum(2 / m ** 4 * (np.exp(-m * m * (t - Tr)) - np.exp(-m * m * t))) / Tr
                          for t in Tv[1:]])
    assert np.allclose(num, ref, rtol=0, atol=1e-3), (num, ref)


def test_analytic_helpers():
    # Terzaghi degree of consolidation: 50 % at Tv = 0.197 and 90 % at Tv = 0.848 (BENCHMARKS.md; 3 digits)
    U = J.terzaghi_degree([0.197, 0.848])
    assert abs(U[0] - 0.5) <= 2e-3 and abs(U[1] - 0.9) <= 2e-3
    # 1D diffusion series at early time equals the half-space solution erfc(x / (2 sqrt(D t))) (1e-6)
    from math import erfc, sqrt
    x = np.array([0.05, 0.1, 0.2])
    p = J.diffusion_1d(x, [1e-3], 1.0, 1.0)[0]
    ref = np.array([erfc(xi / (2 * sqrt(1e-3))) for xi in x])
    assert np.allclose(p, ref, atol=1e-6)


def test_free_grain_inflow_plateau_is_the_storage_plateau():
    # Free grains, top wall at constant total stress, started at rest (workflows.jobs.fluid_start): one volume step
    # in (5e-4 of the pore area, a ~0.5 kPa plateau), one out.  Expectations:
    # (1) the sealed sample at rest holds its pressure over the test's duration to 1e-3 of the plateau (the rest
    #     criterion bounds the creep-induced drift Kf dVp / Vp below that);
    # (2) the plateau is dVf / (S V), S = phi / Kf + b / E_oed from the sample's own drained path.  Bound 12 %: the
    #     seed-to-seed spread (sd) of E_oed of a 150-grain packing for a 5 kPa step (4.43, 3.99, 5.08 MPa on seeds
    #     0-2), the size of the contact-network noise by which two load paths of one sample (wet, dry) can differ;
    #     3 % is the 300-grain scene's check (plateau_storage);
    # (3) the grains are free: a held skeleton gives the rigid plateau Kf dVf / Vp, which S puts ~2000 x higher
    #     here: the plateau must lie below 10 x the storage share phi / (Kf S) of the rigid one, and grains moved.
    pk, fd = _cfg(150)
    out = J.run_inflow_outflow_free(pk, fd, [5e-4, -5e-4], 400, 1000)
    assert out["sealed_drift"] <= 1e-3, out["sealed_drift"]
    assert out["unbalanced_force_ratio_at_sealing"] <= out["rest_ratio_bound"]
    assert abs(out["plateaus"][0] - out["expected"][0]) <= 0.12 * out["expected"][0], out["plateaus"]
    # the return to 0 after equal volumes in and out: within the same 12 % of the plateau
    assert abs(out["plateaus"][1]) <= 0.12 * out["expected"][0], out["plateaus"]
    share = out["phi"] / (fd["bulk_modulus_pa"] * out["storage"])
    assert 0 < out["plateaus"][0] <= 10 * share * out["expected_rigid"][0]
    assert np.isfinite(out["E_oed"]) and out["E_oed"] > 0
    assert out["max_grain_displacement_m"] > 0.0
