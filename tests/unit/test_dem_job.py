"""The DEM jobs (pack, biaxial, oedometer) run small scenes end to end, write the /grainscale layout, and a
killed run resumes from its checkpoint to the same result."""
import h5py
import numpy as np
import pytest

from workflows import api

SMALL = ["packing.grains=80", "packing.max_steps=60000"]


def test_biaxial_job_writes_curves_and_resumes(tmp_path, monkeypatch):
    import grainscale.labtests as L
    over = SMALL + ["biaxial.cycles=[0.01, 0.005, 0.012]", "biaxial.samples=30"]
    ref = api.run_scene("biaxial", tmp_path / "ref", over, progress=False)
    with h5py.File(ref) as f:
        for k in ("axial_strain", "deviator_stress_pa", "volumetric_strain"):
            assert f[f"grainscale/biaxial/{k}"].shape[0] > 10
        assert "grainscale/contacts/final/normal_force_n_per_m" in f
        assert bool(f["checks/dem_love_weber_vs_walls"].attrs["passed"])
        q_ref = f["grainscale/biaxial/deviator_stress_pa"][()]
    # a run killed during the second load segment keeps the checkpoint of the first; --resume continues from
    # there and finishes with the same curve, bit for bit (the DEM state is restored exactly)
    real = L.biaxial
    calls = []

    def boom(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(L, "biaxial", boom)
    with pytest.raises(KeyboardInterrupt):
        api.run_scene("biaxial", tmp_path / "killed", over, progress=False)
    assert (tmp_path / "killed" / "checkpoint.h5").exists()
    monkeypatch.setattr(L, "biaxial", real)
    res = api.run_scene(None, tmp_path / "killed", resume=True, progress=False)
    with h5py.File(res) as f:
        np.testing.assert_array_equal(f["grainscale/biaxial/deviator_stress_pa"][()], q_ref)
        assert f.attrs["status"] == "complete"


def test_pack_and_oedometer_jobs(tmp_path):
    p = api.run_scene("pack", tmp_path / "pack", SMALL, progress=False)
    with h5py.File(p) as f:
        assert f["grainscale/final/pos"].shape == (80, 2)
        assert 0.05 < f["grainscale/final"].attrs["porosity"] < 0.4
    o = api.run_scene("oedometer", tmp_path / "oed", SMALL + ["oedometer.stresses_pa=[1e4, 4e4, 1e5]",
                                                            "oedometer.unload_to_pa=4e4"], progress=False)
    with h5py.File(o) as f:
        e = f["grainscale/oedometer/void_ratio"][()]
        assert len(e) == 5 and e[2] < e[0]
        assert np.isfinite(f["grainscale/oedometer/compression_index"][()])


def test_oedometer_resumes_after_a_level(tmp_path, monkeypatch):
    import grainscale.labtests as L
    over = SMALL + ["oedometer.stresses_pa=[1e4, 3e4, 6e4]", "oedometer.unload_to_pa=3e4"]
    ref = api.run_scene("oedometer", tmp_path / "ref", over, progress=False)
    with h5py.File(ref) as f:
        e_ref = f["grainscale/oedometer/void_ratio"][()]
    real = L.oedometer_level
    calls = []

    def boom(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(L, "oedometer_level", boom)
    with pytest.raises(KeyboardInterrupt):
        api.run_scene("oedometer", tmp_path / "killed", over, progress=False)
    monkeypatch.setattr(L, "oedometer_level", real)
    res = api.run_scene(None, tmp_path / "killed", resume=True, progress=False)
    with h5py.File(res) as f:
        # levels 0-1 from the checkpoint, the rest recomputed from the restored state: identical
        np.testing.assert_array_equal(f["grainscale/oedometer/void_ratio"][()], e_ref)
