"""The ``consolidation`` scene's periodic column (``[consolidation] column = "periodic"``,
workflows.jobs.consolidation_periodic): Terzaghi's slab reference, and a small free-grain column under a dead load
(150 grains, 8 diameters across, to Tv = 0.3: ~5 s)."""
import numpy as np
import pytest

from workflows.jobs.consolidation_periodic import TV_MIN, _against_terzaghi, run_periodic_consolidation
from workflows.jobs.consolidation_reference import terzaghi_degree, terzaghi_pressure
from workflows.jobs.fluid_job import CONS, FLUID, PACKING

Q = 2e4


def test_slab_reference_orientation_and_mass():
    # the slabs are numbered from the sealed base (slab 0) up; Terzaghi's z runs down from the drained top.  The
    # slab average over the whole column is 1 - U(Tv) (Terzaghi: U = 1 - mean p / p0), the base slab holds the
    # most pressure; series of 200 terms, 31 points per slab: the mean agrees to the midpoint rule's ~1e-4
    par = dict(Tc_s=1.0, H_m=1.0, B=1.0, E_oed_pa=1.0, volume_coupling=1.0, M_pa=1e12, s_final_m=1.0)
    t = np.array([0.0, 0.05, 0.1, 0.3, 1.0])
    e = np.linspace(0.0, 1.0, 6)
    exact = np.stack([terzaghi_pressure(t, 1 - e[i + 1], 1 - e[i]) for i in range(5)], axis=1)
    out = dict(time_s=t, settlement_m=terzaghi_degree(t), profile_time_s=t, pressure_profiles_pa=Q * exact)
    r = _against_terzaghi(out, par, Q, 5)
    assert np.allclose(r["pressure_terzaghi_pa"][1:].mean(axis=1) / Q, 1.0 - terzaghi_degree(t[1:]), atol=2e-3)
    assert np.all(np.diff(r["pressure_terzaghi_pa"][2:], axis=1) < 0)          # decreasing towards the drained top
    assert r["terzaghi_pressure"] == 0.0
    # s_u = q H / (E + b M) = 2e4 / (1 + 1e12): the exact degree is the reference up to s_u, far below 1e-6
    assert r["terzaghi_settlement"] < 1e-6


@pytest.fixture(scope="module")
def column():
    pk = {**PACKING.defaults(), "grains": 150}
    fd = {**FLUID.defaults(), "residual_aperture_m": 1e-5}
    cfg = {**CONS.defaults(), "column": "periodic", "across_diameters": 8.0, "t_end_tc": 0.3, "records": 20,
           "slabs": 3, "load_pa": Q, "preload_ratio": 1.5}
    return run_periodic_consolidation(pk, fd, cfg, seed=0)


def test_dead_load_and_stress_strain(column):
    r = column
    # a dead load: the total vertical stress is base + q exactly from the first sample on
    assert r["total_stress_pa"][0] == r["base_pa"]
    assert np.allclose(r["total_stress_pa"][1:], r["base_pa"] + Q, rtol=0, atol=1e-9 * Q)
    # effective = total - mean pore pressure; the strain grows as the pressure drains (monotone to the step's
    # noise: settlement records of a quasi-static column fall back by < 1e-3 of s_final between records)
    eps = r["vertical_strain"]
    assert np.all(np.diff(eps) > -1e-3 * r["s_final_m"] / r["H_m"])
    assert r["grains"] == 150 and r["unbalanced_force_ratio_at_start"] < 1e-3      # relax's rest criterion


def test_undrained_share_and_fluid_balance(column):
    r = column
    # right after the load the fluid carries B q (B = bM / (bM + E_oed) ~ 0.999): the base slab within the walled
    # scene's 2.5 % of q (a slab of ~50 pores; the wave has crossed the column ~Tc / t_wave x Tv times)
    assert r["Tc_over_t_wave"] > 10
    assert r["deep_pressure_early"] <= 0.025
    # the fluid is conserved: content change + drained volume = 0 to the solver tolerance (1e-6 of max |p|)
    assert abs(r["fluid_balance_m2"]) <= 1e-6 * r["drained_volume_m2"]
    # what drained is the pore area lost, b W s (b from the dry step of the same size; the fluid's own
    # compression Vp p / Kf is < 1e-5 of it); the column reaches ~0.6 of the step, where the secant b of the
    # pore area differs from the step's by its curvature: a 10 % band
    ratio = r["drained_volume_m2"] / (r["volume_coupling"] * r["W_m"] * r["settlement_m"][-1])
    assert abs(ratio - 1.0) <= 0.10


def test_settlement_and_pressure_against_terzaghi(column):
    r = column
    # 150 grains, 3 slabs of ~50 pores: Terzaghi for the column's own parameters, over Tv >= 0.02.  The
    # full-size target is 3 %; a column of 150 grains has the platen layers (4-5 diameters each) over half its
    # height and a pressure sampling noise of ~1/sqrt(50 pores) of the local scatter: 5 % of s_final and 8 % of q
    assert (r["Tv"] >= TV_MIN).sum() >= 15
    assert r["terzaghi_settlement"] <= 0.05
    assert r["terzaghi_pressure"] <= 0.08
    # Terzaghi's degree at the end (Tv = 0.3, U = 0.618) sets the settlement to within the same 5 %
    assert abs(r["settlement_m"][-1] / r["s_final_m"] - terzaghi_degree(0.3)) <= 0.05


def test_column_key_is_validated():
    from workflows.schema import SceneError, validate_section

    assert validate_section(CONS, {})["column"] == "walled"           # the walled box stays the default
    with pytest.raises(SceneError) as e:
        validate_section(CONS, {"column": "cylinder"})
    assert "[consolidation] column" in str(e.value) and "periodic" in str(e.value)
    with pytest.raises(SceneError) as e:
        validate_section(CONS, {"across_diameters": 1.0})
    assert "[consolidation] across_diameters" in str(e.value)
