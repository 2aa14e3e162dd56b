"""The built-in scene ``drainage`` end to end (small sizes): results.h5 layout, checks, report, scene errors."""
import h5py
import numpy as np
import pytest

from workflows.api import run_scene
from workflows.schema import SceneError

CURVES = ("capillary_pressure_pa", "wetting_saturation", "connected_wetting_fraction", "interfacial_length_m",
          "menisci", "menisci_percolating")


@pytest.mark.parametrize("overrides", [
    ["drainage.size=12"],
    ["drainage.network=\"lattice2d\"", "drainage.size=20", "drainage.algorithm=\"stepped\"",
     "drainage.pressure_spacing=\"log\""],
    ["drainage.size=10", "drainage.algorithm=\"ip\"", "drainage.pressure_steps=30"],
    ["drainage.network=\"packing\"", "drainage.size=120"],     # via grainscale.network_export
    ["drainage.size=10", "drainage.residual_gas_fraction=0.1", "drainage.residual_trapped_fraction=0.05"],
])
def test_drainage_scene_writes_curves_and_report(tmp_path, overrides):
    h5path = run_scene("drainage", tmp_path / "out", overrides, progress=False)
    with h5py.File(h5path, "r") as f:
        assert f.attrs["status"] == "complete" and f.attrs["job"] == "drainage"
        for variant in ("infinite-acting", "conventional"):
            g = f[f"drainage/{variant}"]
            n = g["wetting_saturation"].shape[0]
            for key in CURVES:
                assert g[key].shape == (n,)
            sw = g["wetting_saturation"][()]
            # drainage: saturation never rises; fractions in [0, 1]; menisci on the cluster <= all menisci
            assert np.all(np.diff(sw) <= 1e-12) and 0.0 <= sw.min() and sw.max() <= 1.0
            assert np.all(g["menisci_percolating"][()] <= g["menisci"][()])
            c = g["connected_wetting_fraction"][()]
            assert np.all((c >= 0) & (c <= 1 + 1e-12))
            assert 0.0 < g.attrs["trapped_wetting_saturation"] < 1.0
        if "algorithm=\"ip\"" not in " ".join(overrides):
            for name, grp in f["checks"].items():
                assert bool(grp.attrs["passed"]), name
    assert (tmp_path / "out" / "report" / "drainage_task5.png").exists()
    assert (tmp_path / "out" / "report" / "drainage_pc_sw.png").exists()


def test_scene_errors_name_the_key(tmp_path):
    with pytest.raises(SceneError, match=r"\[drainage\] boundary"):
        run_scene("drainage", tmp_path / "o", ["drainage.boundary=\"open\""], progress=False)
    with pytest.raises(SceneError, match=r"\[drainage\] contact_angle_deg"):
        run_scene("drainage", tmp_path / "o", ["drainage.contact_angle_deg=95.0"], progress=False)
