"""The ``continuum`` job on its four built-in scenes, run small through ``workflows.api.run_scene``.

Checks the results.h5 contract of docs/DEVELOPING.md (root attributes, /continuum datasets and shapes, material
attributes, /checks), the XDMF pair (meshio 5.3.5 puts the .h5 in the current folder: it must land in OUT), the
report, and one analytic comparison per scene.  Tolerances are those of the reduced meshes used here, with the
measured values (when this test was written) in the comments; the full-size figures are in tests/verification
and benchmarks/results/continuum.md.
"""
import json

import h5py
import numpy as np
import pytest

from workflows.api import run_scene
from workflows.schema import SceneError

SMALL = {
    # terzaghi: ny 40 instead of 80 (error measured 1.5e-3 at 40 cells, 14:27 UTC; bound 5e-3)
    "terzaghi": ({"ny": 40, "n_out": 12}, "terzaghi_pressure_rel_l2", 5e-3),
    # mandel: 20 cells across instead of 40 (peak error measured 1.7e-4; bound 5e-3, the accuracy target 0.5 %)
    "mandel": ({"nx": 20, "ny": 2, "n_out": 40}, "mandel_centre_peak_rel", 5e-3),
    # cryer: the scene's own 512-tet octant (peak error measured 0.83 % with 40 steps; the accuracy target is 2 %)
    "cryer": ({"n_steps": 40, "n_out": 40}, "cryer_centre_overshoot_rel", 2e-2),
    # layered bed: coarser layers; the final settlement is the drained 1D value within 5 % (measured 0.9995)
    "layered-bed": ({"nx": 4, "ny_per_layer": 4, "n_out": 12}, "layered_settlement_consolidation", None),
}


def _check_layout(f, dim):
    # DEVELOPING.md: root attributes and the /continuum datasets with their shapes
    for key in ("grain2biot_version", "job", "scene_json", "created_utc", "status"):
        assert key in f.attrs, key
    assert f.attrs["status"] == "complete" and f.attrs["job"] == "continuum"
    json.loads(f.attrs["scene_json"])
    g = f["continuum"]
    nt, = g["time_s"].shape
    npts, d = g["points"].shape
    assert d == dim
    assert g["pressure"].shape == (nt, npts)
    assert g["displacement"].shape == (nt, npts, dim)
    assert np.all(np.diff(g["time_s"][()]) > 0)
    for name, grp in g["material"].items():
        for key in ("K_pa", "G_pa", "lambda_pa", "alpha", "M_pa", "permeability_m2", "viscosity_pa_s"):
            assert key in grp.attrs, (name, key)
        # K is the drained bulk modulus of the solver's law: lam + G in plane strain, lam + 2G/3 in 3D
        K, G, lam = grp.attrs["K_pa"], grp.attrs["G_pa"], grp.attrs["lambda_pa"]
        assert K == pytest.approx(lam + G if dim == 2 else lam + 2 * G / 3, rel=1e-12)
    for name, grp in f.get("checks", {}).items():
        for key in ("value", "tolerance", "passed"):
            assert key in grp.attrs, (name, key)


@pytest.mark.parametrize("scene", list(SMALL))
def test_builtin_scene_runs_and_matches_analytic(scene, tmp_path):
    over, check, tol = SMALL[scene]
    out = tmp_path / scene
    path = run_scene(scene, out, overrides={"continuum": over}, progress=False)
    assert path == out / "results.h5"
    dim = 3 if scene == "cryer" else 2
    with h5py.File(path, "r") as f:
        _check_layout(f, dim)
        value = float(f["checks"][check].attrs["value"])
        if tol is not None:
            assert value <= tol, (check, value)
        g = f["continuum"]
        if scene == "terzaghi":
            # numerical against analytic pressure stored alongside, at the last output time (Tv = 1)
            p, pa = g["pressure"][-1], g["analytic/pressure"][-1]
            assert np.linalg.norm(p - pa) / np.linalg.norm(pa) < 2e-2
            assert "settlement_m" in g and "settlement_m" in g["analytic"]
        elif scene in ("mandel", "cryer"):
            # the Mandel-Cryer rise: the centre pressure exceeds its first value
            pc = g["centre_pressure"][()]
            assert pc.max() > pc[0] * (1.3 if scene == "cryer" else 1.01)
            assert "curve_centre_pressure" in g["analytic"]
        else:
            # the fluid volume balance is recorded per step; 1e-8 is the target (measured 9.4e-9 on this
            # reduced mesh and 2.3e-8 on the scene's own: the bound here is 1e-6, the 1e-8 target is
            # the core's to meet and is reported by the scene's check)
            assert "residual_rel" in g["volume_balance"]
            assert float(f["checks/layered_volume_balance_rel"].attrs["value"]) < 1e-6
            assert 0.95 <= value <= 1.001
            # pressure within its physical bounds 0 <= p <= eta q to 2 % (the target; measured 4e-4)
            assert float(f["checks/layered_pressure_within_bounds"].attrs["value"]) < 0.02
            # three materials, one per layer, the clay 1e6 times less permeable than the sand
            ks = sorted(float(m.attrs["permeability_m2"]) for m in g["material"].values())
            assert len(ks) == 3 and ks[-1] / ks[0] == pytest.approx(1e6)
    # XDMF with its heavy data beside it, and the report with at least one figure
    assert (out / "continuum.xdmf").is_file() and (out / "continuum.h5").is_file()
    assert (out / "report" / "index.html").is_file()
    assert list((out / "report").glob("*.png"))


def test_scene_errors_name_key_and_range(tmp_path):
    # DEVELOPING.md: out-of-range values raise SceneError naming the key, the value and the range with its unit
    with pytest.raises(SceneError, match=r"\[continuum\] permeability_m2.*> 0.*m\^2"):
        run_scene("terzaghi", tmp_path / "bad", overrides={"continuum": {"permeability_m2": -1.0}}, progress=False)
    with pytest.raises(SceneError, match=r"\[continuum\] mesh"):
        run_scene("terzaghi", tmp_path / "bad2", overrides={"continuum": {"mesh": "cube"}}, progress=False)


def test_upscaled_material_reader(tmp_path):
    # the reader of an upscaling run's /upscaling attributes (K_pa is the solver-law K: K2D in 2D)
    from workflows.jobs.continuum_job import read_upscaled

    path = tmp_path / "results.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("upscaling")
        g.attrs.update(K_pa=5.0, G_pa=3.0, alpha=0.6, M_pa=16.0, permeability_m2=1.5, viscosity=1.0)
    mat = read_upscaled(path, dim=2)
    assert mat.K == pytest.approx(5.0) and mat.lam == pytest.approx(2.0) and mat.M == pytest.approx(16.0)
    # and a scene using it runs: the Terzaghi set read back gives the Terzaghi solution
    res = run_scene("terzaghi", tmp_path / "up", overrides={"continuum": {"material": f"upscaled:{path}",
                                                                            "ny": 20, "n_out": 8}}, progress=False)
    with h5py.File(res, "r") as f:
        assert float(f["continuum/material/all"].attrs["lambda_pa"]) == pytest.approx(2.0)
        assert float(f["checks/terzaghi_pressure_rel_l2"].attrs["value"]) < 1e-2
    with h5py.File(tmp_path / "empty.h5", "w"):
        pass
    with pytest.raises(ValueError, match="no /upscaling group"):
        read_upscaled(tmp_path / "empty.h5", dim=2)


def test_custom_problem_from_gmsh_file(tmp_path):
    # a gmsh 2.2 .msh with physical groups (written here with meshio) and [[continuum.bcs]] tables: the custom
    # path must reproduce the built-in Terzaghi column, so the Terzaghi series is the expected pressure
    import meshio
    import skfem

    from continuum import BiotMaterial, analytic

    m = skfem.MeshTri.init_tensor(np.linspace(0, 1, 3), np.linspace(0, 10, 41))
    p, t = m.p.T, m.t.T
    bf = m.boundary_facets()
    f = m.facets[:, bf].T
    mid = p[f].mean(axis=1)
    tag = np.select([np.isclose(mid[:, 1], 0), np.isclose(mid[:, 1], 10)], [1, 2], 3)
    meshio.Mesh(p, [("triangle", t), ("line", f)],
                cell_data={"gmsh:physical": [np.full(len(t), 10), tag],
                           "gmsh:geometrical": [np.full(len(t), 10), tag]},
                field_data={"soil": np.array([10, 2]), "bottom": np.array([1, 1]), "top": np.array([2, 1]),
                            "sides": np.array([3, 1])}).write(tmp_path / "col.msh", file_format="gmsh22",
                                                               binary=False)
    scene = tmp_path / "custom.toml"
    scene.write_text(f'''
[run]
job = "continuum"
name = "custom"
[continuum]
problem = "custom"
mesh = "{tmp_path / 'col.msh'}"
n_out = 6
load_pa = 1.0
bulk_modulus_pa = 5.0
shear_modulus_pa = 3.0
biot_alpha = 0.6
biot_modulus_pa = 16.0
permeability_m2 = 1.5
viscosity_pa_s = 1.0
[[continuum.bcs]]
kind = "displacement"
tag = "bottom"
component = "y"
[[continuum.bcs]]
kind = "displacement"
tag = "sides"
component = "x"
[[continuum.bcs]]
kind = "traction"
tag = "top"
value = -1.0
[[continuum.bcs]]
kind = "drained"
tag = "top"
''')
    res = run_scene(scene, tmp_path / "out", progress=False)
    mat = BiotMaterial.from_lame(2.0, 3.0, alpha=0.6, M=16.0, permeability=1.5, viscosity=1.0)
    with h5py.File(res, "r") as f:
        _check_layout(f, 2)
        g = f["continuum"]
        assert list(g["material"]) == ["all"]
        t_end = g["time_s"][-1]
        # output times reach Tv = 1 (t_end_tc = 1, L = 10 m): the last is h^2 / c
        assert t_end == pytest.approx(100.0 / mat.c, rel=1e-12)
        pa = analytic.terzaghi_pressure(g["points"][:, 1], t_end, mat, 1.0, 10.0)
        # 40 uniform cells, Tv = 1: the built-in column measured ~1.5e-3 at this resolution (graded); bound 1e-2
        assert np.linalg.norm(g["pressure"][-1] - pa) / np.linalg.norm(pa) < 1e-2


def test_upscaled_reader_takes_rve_tensor_and_rigid_grain_alpha(tmp_path):
    # what an `rve` run writes: a 2x2 permeability and a measured alpha a hair above 1 (rigid grains, noise).
    # The hand-over rules (upscaling.properties.to_continuum_material): scalar k = trace/2, alpha within 1 %
    # above 1 passed as exactly 1; K_pa is K2D = lambda + G.
    from upscaling.properties import EffectiveProperties
    from workflows.jobs.continuum_job import read_upscaled

    props = EffectiveProperties(K=2.0e8, G=4.0e7, alpha=1.0007, M=1.2e10, B=0.98, Ku=1.22e10,
                                permeability=[[1.2e-18, 1e-20], [1e-20, 0.8e-18]], porosity=0.18,
                                Kf=2.2e9, viscosity=1e-3)
    path = tmp_path / "results.h5"
    with h5py.File(path, "w") as f:
        f.create_group("upscaling").attrs.update(props.finite_attrs())
    mat = read_upscaled(path, dim=2)
    assert mat.alpha == 1.0
    assert mat.permeability == pytest.approx(1.0e-18, rel=1e-12)
    assert mat.K == pytest.approx(2.0e8) and mat.lam == pytest.approx(2.0e8 - 4.0e7)
    with pytest.raises(ValueError, match="3D mesh"):
        read_upscaled(path, dim=3)
