"""The ``continuum`` job with ``material = "upscaled:PATH"`` whose file holds /upscaling/tables: the nonlinear
column runs and its drained end state matches the two-branch strain integral (the job's own check)."""
import h5py
import numpy as np

from continuum import StressTable, write_tables
from workflows.api import run_scene


def test_tables_material_runs_nonlinear_column(tmp_path):
    s = np.geomspace(1e3, 1e6, 8)
    one = np.ones(8)
    virgin = StressTable(s, s / 0.01, 0.5 * one, one, 0.4 * one, 1e12 * one, 1e-12 * one)
    table = StressTable(s, 2e7 * (s / 1e4) ** 0.5, 0.4 * one, 0.9 * one, 0.4 * one, 1e12 * one, 1e-12 * one,
                        virgin=virgin, preconsolidation_pa=3e4)
    path = tmp_path / "up.h5"
    with h5py.File(path, "w") as f:
        write_tables(f.require_group("/upscaling/tables"), table)
    res = run_scene("terzaghi", tmp_path / "out", overrides={"continuum": {
        "material": f"upscaled:{path}", "ny": 10, "n_out": 6, "t_end_tc": 4.0, "height_m": 1.0,
        "load_pa": 1e5}}, progress=False)
    with h5py.File(res, "r") as f:
        g = f["continuum"]
        assert g.attrs["material"] == "stress-tables"
        nt = g["time_s"].shape[0]
        assert g["pressure"].shape[0] == nt and g["nonlinear/sigma_v_pa"].shape[0] == nt
        # t_end = 4 slowest consolidation times: U > 0.999 (Terzaghi), so the settlement is the drained
        # two-branch integral within the check's 1 %
        c = f["checks/nonlinear_final_settlement_rel"].attrs
        assert bool(c["passed"]) and float(c["value"]) < 0.01
        # the geostatic start: sigma'_v0 grows with depth by the buoyant unit weight (1 - phi)(rho_s - rho_w) g
        z, s0 = g["nonlinear/z_cells_m"][()], g["nonlinear/sigma_v0_pa"][()]
        assert np.allclose(np.diff(s0) / np.diff(z), -(1 - 0.4) * 1650.0 * 9.81, rtol=1e-6)
