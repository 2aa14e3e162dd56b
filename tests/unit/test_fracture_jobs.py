"""The built-in scenes fracture-tension, gas-invasion and regime-map end to end at small sizes: results.h5
layout, the physical checks, the report."""
import h5py
import numpy as np
import pytest

from workflows.api import run_scene


def test_fracture_tension_scene(tmp_path):
    h5 = run_scene("fracture-tension", tmp_path / "o", ["packing.grains=120", "tension.steps_per_stage=300",
                                                        "tension.uniform_stages_pa=[5e4, 1e5]",
                                                        "tension.injection_stages_pa=[5e4, 1e5]"], progress=False)
    with h5py.File(h5, "r") as f:
        assert f.attrs["status"] == "complete"
        t, u = f["grainscale/fracture/tension/tension"], f["grainscale/fracture/tension/no_tension"]
        # same packing: same grains, bonds only in the tension version
        assert t.attrs["bonds_initial"] > 50 and u.attrs["bonds_initial"] == 0
        assert t["wall_stress"].shape == (3, 4) and t["broken"].shape == (3,)
        # uniform pressure: slope alpha = 1 within 2 % and no bond broken (checks; see fracture_tension_job docstring)
        for name in ("fracture_tension_uniform_slope", "fracture_no_tension_uniform_slope",
                     "fracture_uniform_no_breakage"):
            assert bool(f["checks"][name].attrs["passed"]), name
        # local injection breaks bonds at 1e5 Pa with strengths 10 N/m, 4 in the weak beds (scene file); the
        # seepage force near the injector is ~ dp * d ~ 1e5 Pa * 2e-4 m = 20 N/m
        assert t["broken"][-1] > 0 and t["broken"][0] == 0
        assert np.all(np.diff(t["broken"][()]) >= 0)     # bonds break for good
        assert t.attrs["k_before"] > 0 and t.attrs["k_after"] > 0
    assert (tmp_path / "o" / "report" / "fracture_tension_map.png").exists()


def test_gas_invasion_scene(tmp_path):
    h5 = run_scene("gas-invasion", tmp_path / "o", ["packing.grains=200", "gas.steps=3000"], progress=False)
    with h5py.File(h5, "r") as f:
        g = f["grainscale/fracture/gas"]
        assert g.attrs["regime"] in ("fracturing", "capillary invasion")
        n = g["n_invaded"][()]
        assert n[-1] > 0 and np.all(np.diff(n) >= 0)       # drainage: invaded pores never revert
        sat = g["saturation"][()]        # not monotonic: gas pores change volume as grains move
        assert 0 < sat[-1] < 1 and sat[-1] < sat[0]
        assert int(g.attrs["n_snapshots"]) >= 1
    assert (tmp_path / "o" / "report" / "gas_invasion_pattern.png").exists()


def test_regime_map_scene(tmp_path):
    # 2 x 2 corners of the sweep: N_f = 1.2, 0.12 (fine) and 0.012, 0.0012 (coarse); the scene's own check
    # (N_f >= 1 fractures, N_f <= 0.02 does not) must pass.  At 120 grains one coarse run misclassifies (three
    # invaded throats, one opened at the wall), so 200 grains as in the scene.
    # The rate axis (rate_factors = [30]: each point again with injection = "rate") doubles the runs; the check
    # is made on the ramp runs.  Every run books its gas exactly (sum of cluster amounts = start + injected, with
    # snap-offs, merges and rebuilds in between): relative balance <= 1e-12 (rounding of ~4e3 additions).
    h5 = run_scene("regime-map", tmp_path / "o", ["regime.radii_m=[1e-5, 1e-3]", "regime.stresses_pa=[1e4, 1e5]",
                                                  "regime.grains=200", "regime.steps=4000", "regime.workers=2",
                                                  "regime.rate_factors=[30.0]"],
                   progress=False)
    with h5py.File(h5, "r") as f:
        g = f["grainscale/fracture/regime"]
        assert g["fracturing_number"].shape == (8,)
        assert bool(f["checks/regime_trend_fracturing_number"].attrs["passed"])
        rf = g["rate_factor"][()]
        assert sorted(rf.tolist()) == [0.0] * 4 + [30.0] * 4
        rate = rf > 0
        # rate runs: Ca* from the imposed Darcy velocity u = Q / W > 0; ramp runs have no imposed rate
        assert np.all(g["injection_rate_m2_s"][()][rate] > 0) and np.all(g["injection_rate_m2_s"][()][~rate] == 0)
        assert np.all(g["modified_capillary_number"][()][rate] > 0)
        assert np.all(g["gas_balance_rel"][()] <= 1e-12)
    assert (tmp_path / "o" / "report" / "regime_map.png").exists()


@pytest.mark.parametrize("spatial_sort", [False, True])
def test_hard_case_high_capillary_pressure_soft_contacts(monkeypatch, spatial_sort):
    # Hard case: gas pressure far above the confining stress against soft contacts (kn = 1e5 N/m: the
    # confining stress alone gives overlaps of 0.01 r; a gas pressure p pushes a grain with ~2 p r, an overlap of
    # ~2 p r / kn = 0.4 r at 2e4 Pa).  Water "flow": the displaced water must flow out through the throats, which
    # is what holds the grains back.  Expected: the run completes (no InstabilityError: overlap ratio < 0.9,
    # finite speeds) under two pore numberings (Qhull's and the Hilbert order of the fluid network), i.e. its
    # stability does not hang on rounding; the gas pressure reaches > 5x the confining stress; gas and water
    # are booked to rounding.  (With "passive" water, the invasion-percolation limit, nothing resists a grain
    # that the gas pushes into a gas-filled region: at this pressure such runs stop with the diagnosed overlap,
    # see benchmarks/results/fracture.md.)
    import grainscale.pore_network as pn
    import grainscale.two_phase as tp
    from workflows.jobs.fluid_job import PACKING
    from workflows.jobs.gas_invasion_job import GAS, run_gas_invasion

    if spatial_sort:
        orig = pn.build_network
        monkeypatch.setattr(tp, "build_network", lambda *a, **k: orig(*a, **dict(k, spatial_sort=True)))
    pk = dict(PACKING.defaults(), grains=150, radius_m=1e-5, compaction_stress_pa=5e3, normal_stiffness_n_per_m=1e5)
    out = run_gas_invasion(pk, dict(GAS.defaults(), confining_stress_pa=5e3, steps=3000, ramp_to_entry=6.0,
                                    water="flow"), seed=0, snapshots=False)
    assert np.all(np.isfinite(out["p_gas"]))
    assert out["p_gas"].max() > 5 * 5e3
    # gas booked exactly through the run (imposed pressure: the amount change of the injector's cluster is booked
    # as injected; snap-offs and rebuilds in between): rounding, 1e-12 relative; water likewise (flow mode)
    assert out["gas_balance_rel"] <= 1e-12
    assert out["water_balance_rel"] <= 1e-10
