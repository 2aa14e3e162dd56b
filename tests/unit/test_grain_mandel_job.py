"""The ``grain-mandel`` job on a small sample: the Mandel-Cryer rise of the centre pressure with free grains, its
absence with the grains held, the sample-mean pressure against the continuum, and the scene's input errors.

What a small run can check honestly (150 grains, a ~ 9 diameters, t_c = 200 shear-wave transits, run to 0.1 t_c):
* free grains: after the load is on (``settle_time_s``) the centre pressure rises in time, by more than its
  record noise, to a peak above 1.02 p0 (check ``mandel_cryer_rise``; Mandel's solution for the sample's own set
  puts it at ~1.09 p0 near 0.07 t_c): the Mandel-Cryer effect, which needs the skeleton to shed load from the
  drained sides onto the centre;
* the sample-mean pressure follows the continuum's slab mean (the fluid volume balance of the sample: B-theory of
  its undrained response and its drainage) within the sample's own parameter uncertainty: the secant spread of
  the dry steps (K2D and G of the q / 2 and q steps) plus the shear-volume coupling of the dry pure-shear step,
  which the linear continuum leaves out (all recorded by the run);
* held grains (every grain fixed, the fluid still coupled to the walls): the platen squeezes the pores next to it
  while the load goes on, and afterwards the pressure only drains away: no rise in time, ``mandel_cryer_rise``
  fails (the test that fails when the coupling is lost).
The 2 % peak and the peak-time checks need the shipped size; they are recorded here, not asserted.
"""
import h5py
import numpy as np
import pytest

from workflows.api import check_scene, run_scene
from workflows.schema import SceneError

SMALL = ["packing.grains=150", "grain_mandel.consolidation_transits=200", "grain_mandel.t_end_tc=0.1",
         "grain_mandel.records=60", "grain_mandel.profiles=2", "grain_mandel.fem_nx=12", "run.report=false"]


def _run(tmp_path, extra=()):
    h5 = run_scene("grain-mandel", tmp_path / "o", SMALL + list(extra), progress=False)
    with h5py.File(h5) as f:
        g = f["grainscale/fluid/grain_mandel"]
        return ({k: g[k][()] for k in g}, dict(g.attrs),
                {k: dict(v.attrs) for k, v in f["checks"].items()})


def _rise_in_time(d, a):
    """Rise of the centre pressure after the load is on: max over the later records minus the first record after
    ``settle_time_s``, in units of p0; and the record noise (rms about the peak parabola) in the same units."""
    t, p = d["time_s"], d["centre_pressure_over_p0"]
    after = t >= a["settle_time_s"]
    return float(p[after].max() - p[after][0]), a["grain_record_noise_pa"] / a["p0_pa"]


def test_free_grains_show_the_mandel_cryer_rise(tmp_path):
    d, a, checks = _run(tmp_path)
    assert a["grains_free"]
    # quasi-static: the consolidation time is the scene's multiple of the shear-wave transit
    assert a["consolidation_over_transit"] == pytest.approx(200.0, rel=1e-9)
    # the Mandel-Cryer rise (module docstring): in time, beyond the record noise, and above 1.02 p0
    rise, noise = _rise_in_time(d, a)
    assert rise > 3.0 * noise and rise > 0.01
    assert checks["mandel_cryer_rise"]["passed"], checks["mandel_cryer_rise"]["detail"]
    assert a["settle_time_s"] < a["peak_time_grain_tc"] * a["consolidation_time_s"] < d["time_s"][-1]
    # sample-mean pressure vs the continuum's slab mean after the load is on (module docstring)
    tol = (abs(a["half_step_bulk_modulus_2d_pa"] / a["bulk_modulus_2d_pa"] - 1)
           + abs(a["half_step_shear_modulus_pa"] / a["shear_modulus_pa"] - 1)
           + abs(a["undrained_centre_shear_over_p0"] - 1))
    after = d["time_s"] >= a["settle_time_s"]
    err = np.max(np.abs(d["mean_pressure_pa"][after] - d["continuum_mean_pressure_pa"][after])) / a["p0_pa"]
    assert err <= tol, (err, tol)
    # the continuum run of the same set agrees with Mandel's series to 1 % of p0 (12 cells across a; the
    # verification test holds 32 cells to 0.5 % of the peak)
    assert a["fe_vs_analytic_over_p0"] <= 1e-2
    # p0 is B-theory of the sample: q B (1 + nu_u) / 3 with B, nu_u of the measured set (M' = b Kf / phi)
    assert a["p0_pa"] == pytest.approx(a["load_pa"] * a["skempton_b"] * (1 + a["undrained_poisson_ratio_3d"]) / 3,
                                       rel=1e-9)
    for name in ("mandel_peak", "mandel_peak_time"):
        assert name in checks and np.isfinite(checks[name]["value"])


def test_held_grains_show_no_rise(tmp_path):
    d, a, checks = _run(tmp_path, ["grain_mandel.hold_grains=true"])
    assert not a["grains_free"]
    # after the load is on the pressure only drains away: no rise in time beyond the record noise (a one-way
    # picture), and no Mandel-Cryer peak
    rise, noise = _rise_in_time(d, a)
    assert rise <= 3.0 * noise + 1e-3
    assert not checks["mandel_cryer_rise"]["passed"]


@pytest.mark.parametrize("override, key, needle", [
    ("grain_mandel.load_pa=2e5", "[grain_mandel] load_pa", "compaction_stress_pa"),
    ("grain_mandel.consolidation_transits=2", "consolidation_transits", "10"),
    ("packing.aspect=5", "[packing] aspect", "<= 2"),
])
def test_bad_input_names_the_key(override, key, needle):
    with pytest.raises(SceneError) as e:
        check_scene("grain-mandel", [override])
    msg = str(e.value)
    assert key in msg and needle in msg
