"""The seed's fluid validation tests (issue 4) on small packings, against their analytic expectations.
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
    # rigid grains: Biot alpha = 1 (EQUATIONS.md); the tolerance is 2 %
    assert abs(out["slope"] - 1.0) <= 0.02
    # the effective (contact) stress is unchanged by a uniform pressure: within 2 % of the compaction stress
    eff = out["eff_stress"].mean(axis=1)
    assert np.all(np.abs(eff - eff[0]) <= 0.02 * eff[0])


def test_inflow_outflow_plateaus_and_return():
    pk, fd = _cfg(150)
    out = J.run_inflow_outflow(pk, fd, [1e-5, -1e-5], 200, 300)
    # plateau dp = M dVf / V with M = Kf / phi (rigid skeleton): issue tolerance 2 %
    assert abs(out["plateaus"][0] - out["expected"][0]) <= 0.02 * out["expected"][0]
    # outflow returns the sample to its start: within 1 % of the plateau (issue)
    assert abs(out["plateaus"][1]) <= 0.01 * out["expected"][0]


def test_uniaxial_pressurization_matches_1d_diffusion():
    pk, fd = _cfg(200, aspect=0.3)
    out = J.run_uniaxial(pk, fd, 1e4, 0.5, 1000)
    # width-averaged p(x,t) vs the 1D series with D = k M / mu measured on the same network: issue bar 5 %
    assert out["l2"] <= 0.05, out["l2"]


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
