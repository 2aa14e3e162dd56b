"""Hard cases of the grain-scale fluid jobs end in a clear error naming the scene key, not in a run that looks
finished (exit 0) or unstable (exit 3): a compaction that reaches its step cap without jamming, and a
consolidation whose step budget cannot reach its end time (a very low permeability)."""
import pytest

from workflows.jobs import fluid_job as J
from workflows.jobs.fluid_start import compacted_packing
from workflows.schema import SceneError


def test_compaction_that_does_not_jam_is_a_scene_error():
    # kn = 1e10 N/m under 1e5 Pa: overlap p / kn = 1e-5 of a diameter (the scenes: 1e-2); the servo walls do not
    # close on such grains (in the consolidation scene they ran to the 4e5-step cap, then the column carried 5.5 x
    # the load in its pore pressure).  A 40-grain box with a 1e4-step cap reaches the cap the same way.
    pk = J.PACKING.defaults()
    pk.update(grains=40, normal_stiffness_n_per_m=1e10)
    with pytest.raises(SceneError) as e:
        compacted_packing(pk, max_steps=10000)
    msg = str(e.value)
    assert "[packing] normal_stiffness_n_per_m" in msg and "1e+10" in msg and "did not jam" in msg


def test_default_stiffness_compacts_within_the_same_cap():
    # the same box at the scenes' kn = 100 x the compaction stress jams well within the cap (no error)
    pk = J.PACKING.defaults()
    pk.update(grains=40)
    sim = compacted_packing(pk, max_steps=10000)
    assert sim.unbalanced_force_ratio() < 1e-2


def test_step_budget_shortfall_names_the_key_and_the_reach():
    # 100 steps of 1e-7 s against Tc = 1 s reach Tv = 1e-5 of t_end_tc = 1: a budget error, not an instability
    with pytest.raises(SceneError) as e:
        J.check_step_budget(1.0, 1.0, 1e-7, 100, 1e-15, {"residual_aperture_m": 1e-7})
    msg = str(e.value)
    assert "[consolidation] max_steps = 100" in msg and "Tv = 1e-05" in msg and "unstable" in msg
    J.check_step_budget(1.0, 1.0, 1e-2, 100, 1e-15, {})       # 100 x 1e-2 s = Tc: enough, no error


def test_low_permeability_consolidation_stops_before_running():
    # [fluid] residual_aperture_m = 1e-7 on a small column: the network permeability falls by orders of magnitude,
    # Tc grows beyond max_steps x dt, and the job refuses before the coupled run (the data it would give are
    # finite but reach only a tiny Tv; reported before as "unstable run")
    pk = J.PACKING.defaults()
    pk.update(grains=60, aspect=2.0)
    fd = J.FLUID.defaults()
    fd["residual_aperture_m"] = 1e-7
    with pytest.raises(SceneError) as e:
        J.run_consolidation(pk, fd, 2e4, 1.0, 2000, preload_ratio=0.0)
    assert "[consolidation] max_steps = 2000" in str(e.value)
