"""Undrained loading of a sealed sample with free grains (``workflows.jobs.undrained_job``): Skempton's B and the
undrained constrained modulus against ``B = b M / (E_oed + b M)`` and ``E_u = E_oed + b M`` from the same sample's
dry response (alpha = 1 on the stress side, b on the storage side), for water and a soft gassy water; the soft
fluid's B tells the storage term b from alpha^2 = 1."""
import pytest

from workflows.jobs import undrained_job as U

Q = 1e4
# 150 grains, 15 rows: the shipped scene's sediment, smaller (the water run's step is set by the tightest pore,
# ~2e-8 s here; 1070 steps hold it 16 transits)
SCENE = {"packing": dict(grains=150, radius_m=1e-4, polydispersity=0.2, compaction_stress_pa=1e5,
                         normal_stiffness_n_per_m=1e7, friction=0.3, density_kg_m3=2650.0),
         "fluid": dict(bulk_modulus_pa=2.2e9, viscosity_pa_s=1e-3, residual_aperture_m=0.0, solver="direct",
                       dt_safety=0.3, damping_reference="rest", solver_rtol=1e-6),
         "undrained": dict(U.UNDRAINED.defaults(), across_diameters=10.0)}
# the 3 %; what it holds (the job's tolerance comment, each term measured by the run and asserted small
# below): the fixed point of the dry step, the storage law's nonlinearity b eps / phi, the residual transient and,
# for water, the skeleton's unfinished rearrangement (~1 % on E_u, a few 1e-3 on B)
TOL = 0.03


@pytest.fixture(scope="module")
def runs():
    sim = U.prepared_column(SCENE, seed=1)
    return {label: U.undrained_test(sim, Q, fluid, SCENE["undrained"])
            for label, fluid in U.fluid_specs(SCENE).items()}


@pytest.mark.parametrize("label", ["water", "gassy"])
def test_skempton_b_and_undrained_modulus_against_theory(runs, label):
    o = runs[label]
    th, res = o["theory"], o["res"]
    # sealed: nothing drains, the fluid content is conserved to the solver's rounding
    assert res["drained_volume_m2"] == 0.0
    assert abs(res["fluid_balance_m2"]) <= 1e-10 * th["porosity"] * th["H_m"] * th["W_m"]
    assert o["hold_over_transit"] >= 16.0
    # the pieces the tolerance holds are small against it (each a fraction of 3 %)
    assert o["storage_nonlinearity"] <= 0.01 and o["transient_spread"] <= 0.02
    assert th["fixed_point_change"] <= 0.01
    assert abs(o["B_measured"] / th["B"] - 1.0) <= TOL, (o["B_measured"], th["B"])
    assert abs(o["E_u_measured_pa"] / th["E_u_pa"] - 1.0) <= TOL, (o["E_u_measured_pa"], th["E_u_pa"])


def test_soft_fluid_tells_the_storage_term(runs):
    w, g = runs["water"], runs["gassy"]
    # theory: with water b M >> E_oed, B -> 1; with the soft fluid b M ~ E_oed, B well below 1 -- and so measured
    assert w["theory"]["B"] > 0.99 and g["theory"]["B"] < 0.6
    assert w["B_measured"] > 0.98 and g["B_measured"] < 0.6
    # the B ratio of the two fluids is the theory's (the same skeleton, two storages)
    ratio = (g["B_measured"] / w["B_measured"]) / (g["theory"]["B"] / w["theory"]["B"])
    assert abs(ratio - 1.0) <= 2 * TOL
    # a wrong storage term, alpha^2 = 1 in place of b: M / (E_oed + M) differs from b M / (E_oed + b M) by
    # (1 - b) / b (1 - B_alpha2); for the soft fluid that is beyond the tolerance, and the measurement rejects it
    th = g["theory"]
    gap = (1.0 - th["b"]) / th["b"] * (1.0 - th["B_alpha2"])
    assert th["B_alpha2"] / th["B"] - 1.0 == pytest.approx(gap, rel=1e-9)
    assert gap > 2 * TOL
    assert abs(g["B_measured"] / th["B_alpha2"] - 1.0) > TOL
    # for water the two storage terms are indistinguishable (B ~ 1 either way): only the soft fluid tests b
    assert abs(w["theory"]["B_alpha2"] / w["theory"]["B"] - 1.0) < 0.1 * TOL


def test_soft_fluid_stiffer_than_water_is_refused():
    bad = dict(SCENE, undrained=dict(SCENE["undrained"], gassy_bulk_modulus_pa=3e9))
    with pytest.raises(ValueError, match=r"\[undrained\] gassy_bulk_modulus_pa = 3000000000.0 Pa"):
        U.validate(bad)
