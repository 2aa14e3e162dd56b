"""The ``rve`` job end to end: scene -> results.h5 (/upscaling attrs with spreads, curves, checks) -> report,
and the hand-over of the measured parameters to a continuum BiotMaterial."""
import h5py
import numpy as np
import pytest


@pytest.fixture(scope="module")
def rve_run(tmp_path_factory):
    from workflows.api import run_scene

    out = tmp_path_factory.mktemp("rve")
    # small samples (40 grains, two seeds): the contract and the checks, not the accuracy of a large RVE
    path = run_scene("rve", out, overrides={"packing": {"grains": 40},
                                            "rve": {"sizes": [], "seeds": [0, 1], "workers": 1}}, progress=False)
    return out, path


def test_results_contract(rve_run):
    out, path = rve_run
    with h5py.File(path) as f:
        a = f["upscaling"].attrs
        for key in ("K_pa", "G_pa", "alpha", "M_pa", "B", "permeability_m2", "porosity"):
            assert key in a and key + "_std" in a, key
        assert a["permeability_m2"].shape == (2, 2) and a["permeability_m2_std"].shape == (2, 2)
        assert int(a["n_samples"]) == 2
        # the spread is a sample std over two different seeds: > 0 for the drained K
        assert a["K_pa_std"] > 0
        assert "curves" in f["upscaling"] and "K" in f["upscaling/curves"]
        # the job's checks: identities 2 %, alpha 1 %, M 2 %, SPD, linear regime
        for name in ("biot_identity_Ku", "biot_identity_B", "rigid_grains_alpha", "rigid_grains_M",
                     "permeability_spd"):
            assert bool(f["checks"][name].attrs["passed"]), (name, f["checks"][name].attrs["detail"])
        # the linear-regime check is recorded either way (a 40-grain packing may slide at 2e-6); when it fails
        # its detail carries the warning of the test that was not linear
        lin = f["checks"]["linear_regime"].attrs
        assert bool(lin["passed"]) == (float(lin["value"]) == 0)
        if not bool(lin["passed"]):
            assert "linear regime" in str(lin["detail"])
    assert (out / "report" / "index.html").exists()
    assert (out / "report" / "rve_curves.png").exists()


def test_handover_to_continuum_material(rve_run):
    from upscaling.properties import EffectiveProperties

    out, path = rve_run
    p = EffectiveProperties.from_results(path)
    m = p.to_biot_material()
    # K2D = lambda + G: the material's 2D bulk modulus is the measured K; its M is the measured M
    assert m.K2D == pytest.approx(p.K, rel=1e-12) and m.M == pytest.approx(p.M, rel=1e-12)
    assert m.permeability == pytest.approx(0.5 * np.trace(p.permeability), rel=1e-12)


def test_scene_errors_name_the_key():
    from workflows.api import check_scene
    from workflows.schema import SceneError

    with pytest.raises(SceneError, match=r"\[rve\] tests"):
        check_scene("rve", overrides={"rve": {"tests": ["K", "X"]}})
    with pytest.raises(SceneError, match=r"\[rve\] strain_amplitudes"):
        check_scene("rve", overrides={"rve": {"strain_amplitudes": [1e-6]}})


def test_hex_arrangement_matches_lattice_closed_forms(tmp_path):
    # the job's verification path: a 6x6 periodic hexagonal packing (overlap p/kn = 1e-2) against
    # lattice_theory's K, G with the first-order pre-load terms (tolerance 1e-3; measured ~1e-6) and the
    # honeycomb network's k = w0^3/(12 d) (round-off)
    from workflows.api import run_scene

    path = run_scene("rve", tmp_path, overrides={
        "packing": {"grains": 36, "arrangement": "hex"}, "contacts": {"normal_stiffness_n_per_m": 1e7},
        "rve": {"seeds": [0], "tests": ["K", "G", "k"], "workers": 1}, "fluid": {"residual_aperture_m": 1e-6}},
        progress=False)
    with h5py.File(path) as f:
        for name in ("hex_closed_form_K", "hex_closed_form_G", "hex_closed_form_k"):
            assert bool(f["checks"][name].attrs["passed"]), f["checks"][name].attrs["detail"]
        assert "alpha" in str(f["upscaling"].attrs["missing"])     # not measured -> listed as missing
