"""The ``upscaled-seafloor`` job end to end at a tiny size: RVE tables of two sediment kinds -> a layered bed under
self-weight and a surface load -> results.h5, checks and report; and its scene errors.

Tiny size: 150-grain RVE cells, 3 seeds per kind, 2 stress levels from 20 kPa (a 150-grain cell jammed at a few
hundred Pa can unjam: the lowest level and the jamming stress are raised, the table holds its values above the
seabed's top 1.7 m), a 12-cell column.  The checks and the expectations below hold for any tables (they compare
the continuum with independent computations from the tables it ran on), so the small cells' noise does not enter
them; only the cross-kind comparison reads the noise, through the tables' own seed spreads.
"""
import h5py
import numpy as np
import pytest

TINY = {"bed": {"rve_grains": 150, "rve_seeds": [0, 1, 2], "stress_levels": 2, "min_stress_pa": 2e4,
                "isotropic_ratio": 0.5},
        "continuum": {"ny": 12, "n_out": 12, "growth": 1.2}}


@pytest.fixture(scope="module")
def bed(tmp_path_factory):
    from workflows.api import run_scene

    out = tmp_path_factory.mktemp("upscaled_seafloor")
    path = run_scene("upscaled-seafloor", out, overrides=TINY, progress=False)
    return out, path


def _tables(f):
    from continuum.tables import StressTable

    return {k: StressTable.from_results(f["upscaling/tables"][k]) for k in ("coarse", "fine")}


def test_checks_pass_and_the_report_is_written(bed):
    out, path = bed
    with h5py.File(path) as f:
        for name in ("seafloor_drained_settlement", "seafloor_undrained_pressure", "seafloor_geostatic_stress"):
            a = f["checks"][name].attrs
            assert bool(a["passed"]), (name, a["value"], a["tolerance"], a["detail"])
    assert (out / "report" / "upscaled_seafloor.png").exists()


def test_undrained_settlement_and_drained_history(bed):
    _, path = bed
    with h5py.File(path) as f:
        g = f["multiscale/seafloor"]
        tab = _tables(f)
        zc, s0, m0 = g["z_cells_m"][()], g["sigma_v0_pa"][()], g["sigma_max_initial_pa"][()]
        lay, s, q = g["layer_index"][()], g["settlement_m"][()], float(g.attrs["load_pa"])
        ocr, smax_end = float(g.attrs["ocr"]), g["sigma_max_final_pa"][()]
        p_end = np.max(np.abs(f["multiscale/seafloor"]["pressure_pa"][()][-1]))
        edges = [0.0]
        for zi in zc:                          # the cell rows tile [0, H] with these centres
            edges.append(2.0 * zi - edges[-1])
        h = np.diff(edges)
        assert edges[-1] == pytest.approx(float(g.attrs["height_m"]), rel=1e-12)
        # undrained (t = 0+) uniaxial strain q / (E_oed + b M) of the tables, summed over the cell rows: the P1
        # pressure spreads the jump of B at the interface over the two rows next to it (~1e-5 q against the
        # skeleton's (1 - B) q ~ 4e-4 q there): 2 % of the undrained settlement
        s_u = 0.0
        for i, t in enumerate((tab["coarse"], tab["fine"])):
            r = lay == i
            p = t.properties(s0[r], m0[r])
            s_u += float(np.sum(h[r] * q / (p["constrained_modulus_pa"] + p["storage_factor"] * p["biot_modulus_pa"])))
        assert s[0] == pytest.approx(s_u, rel=0.02)
        # consolidation only compresses: the settlement never falls (to the Picard tolerance, 1e-8 of it)
        assert np.all(np.diff(s) >= -1e-8 * s[-1])
        assert np.allclose(m0, ocr * s0, rtol=1e-12)
        # the end state: sigma'_v = sigma'_v0 + q - p_end; sigma'_max = max(ocr sigma'_v0, that) (a row mean: the
        # row holding the kink sigma'_v0 = q / (ocr - 1) averages the max and is left out); the variable-step BDF2
        # overshoot can leave sigma'_max above it on the virgin branch (continuum.nonlinear: 0.5 % of the
        # settlement at growth 1.3; the drained check bounds its effect at 1.6e-4 here): 1e-2 q
        se = np.interp(edges, zc, s0, left=np.nan, right=np.nan)
        se[0], se[-1] = 2 * s0[0] - se[1], 2 * s0[-1] - se[-2]
        kink = q / (ocr - 1.0)
        away = (np.minimum(se[:-1], se[1:]) > kink) | (np.maximum(se[:-1], se[1:]) < kink)
        assert away.sum() >= len(zc) - 1
        expect = np.maximum(ocr * s0, s0 + q)[away]
        assert np.all(smax_end[away] >= expect - p_end - 1e-9 * q)
        assert np.max(smax_end[away] - expect) <= 1e-2 * q


def test_pressures_drain_through_the_top(bed):
    _, path = bed
    with h5py.File(path) as f:
        g = f["multiscale/seafloor"]
        z, p, p0, B = g["z_nodes_m"][()], g["pressure_pa"][()], g["pressure_initial_pa"][()], g["undrained_b"][()]
        q, H = float(g.attrs["load_pa"]), float(g.attrs["height_m"])
        band, s = g["settlement_band_m"][()], g["settlement_m"][()]
    top = np.isclose(z, H)
    # drained top: p = 0 there at every t > 0 (a Dirichlet value).  Between 0 and the largest undrained pressure
    # (the maximum principle of 1D diffusion, heterogeneous or not: p flows from the fine layer's higher B q into
    # the coarse one's, never above the largest), up to the P2-P1 overshoot at a steep front, below 3 % of q
    # (continuum.nonlinear; the 12-cell column resolves the early front in the fine layer by 1-2 cells)
    assert np.all(p[:, top] == 0.0)
    assert np.all(p <= p0.max() + 0.03 * q) and np.all(p >= -0.03 * q)
    assert np.all(p0 / q > 0.99) and np.all(B < 1.0)
    # the pressures fall with time at every node (a step load, monotone dissipation)
    assert np.all(np.diff(p, axis=0) <= 1e-6 * q)
    assert np.all(band[0] <= s + 1e-15) and np.all(s <= band[1] + 1e-15)


def test_kinds_differ_by_the_square_of_their_radius(bed):
    # The grain model has no length but the radius (contact stiffness per unit length, apertures 1e-3 R): E_oed
    # of the two kinds agrees and k scales as R^2, up to the packings' noise (independent seeds).  At the common
    # lowest level (20 kPa for both): |ln(ratio)| within 3 standard errors of the difference of two seed means.
    _, path = bed
    with h5py.File(path) as f:
        c, fi = f["upscaling/tables/coarse"], f["upscaling/tables/fine"]
        m = int(c.attrs["rve_seeds"])
        rc, rf = float(c.attrs["radius_m"]), float(fi.attrs["radius_m"])
        assert c["effective_stress_pa"][0] == pytest.approx(fi["effective_stress_pa"][0], rel=0.02)
        for name, power in (("constrained_modulus_pa", 0), ("permeability_m2", 2)):
            a, b = c[name][()][0], fi[name][()][0]
            sa, sb = c[name + "_std"][()][0], fi[name + "_std"][()][0]
            if name == "permeability_m2":
                a, b, sa, sb = a[1, 1], b[1, 1], sa[1, 1], sb[1, 1]
            se = np.sqrt((sa / a) ** 2 + (sb / b) ** 2) / np.sqrt(m)
            assert abs(np.log(b / a * (rc / rf) ** power)) <= 3 * se, (name, a, b, se)


@pytest.mark.parametrize("over,text", [
    ({"layer_thickness_m": [2.0, -1.0]}, r"\[bed\] layer_thickness_m = \[2\.0, -1\.0\]: expected .*> 0.*\(m\)"),
    ({"layer_thickness_m": [2.0]}, r"\[bed\] layer_thickness_m = \[2\.0\]: expected one thickness \(m\) per layer"),
    ({"layers": ["coarse", "sand"]}, r"\[bed\] layers = \['coarse', 'sand'\]: expected kinds among .*'sand'"),
    ({"kind_radius_m": [2e-4]}, r"\[bed\] kind_radius_m = \[0\.0002\]: expected one radius \(m\) per kind"),
    ({"rve_seeds": [0, 1]}, r"\[bed\] rve_seeds = \[0, 1\]: expected at least 3 distinct seeds"),
    ({"fluid_density_kg_m3": 3000.0}, r"\[bed\] fluid_density_kg_m3 = 3000\.0: expected a density below .*kg/m\^3"),
    ({"ocr": 0.5}, r"\[bed\] ocr = 0\.5: expected a number >= 1"),
    ({"load_pa": 0.0}, r"\[bed\] load_pa = 0\.0: expected a number > 0 \(Pa\)"),
    ({"min_stress_pa": 1e6}, r"\[bed\] min_stress_pa = 1000000\.0: expected a stress below .* Pa, the largest"),
], ids=["thickness<0", "thickness-count", "kind", "radius-count", "seeds", "density", "ocr", "load", "min-stress"])
def test_scene_errors_name_key_value_and_range(over, text):
    from workflows.api import check_scene
    from workflows.schema import SceneError

    with pytest.raises(SceneError, match=text):
        check_scene("upscaled-seafloor", overrides={"bed": over})


def test_packing_radius_is_per_kind():
    from workflows.api import check_scene
    from workflows.schema import SceneError

    with pytest.raises(SceneError, match=r"\[packing\] radius_m is unknown"):
        check_scene("upscaled-seafloor", overrides={"packing": {"radius_m": 1e-4}})
