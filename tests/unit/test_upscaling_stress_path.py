"""The stress-path RVE protocol (upscaling.stress_path, upscaling.tables, the rve job's stress-path protocol):
its history (K0 loading at zero lateral strain to the preconsolidation stress, unloading to sigma'_max / OCR), the
physics of the increments (virgin K0 against Jaky, the reloading branch stiffer than the virgin one, the storage
factor below 1) and the tables' layout.

Small periodic cells (200 grains, two seeds): the protocol and the physical orderings, not the accuracy of a
large RVE (the seed spread of E_oed at 200 grains is ~5-8 %, much smaller than the 20-40 % gap between the
branches that the tests rely on)."""
import dataclasses
import math

import h5py
import numpy as np
import pytest

LEVEL = 1.0e5          # effective vertical stress of the tested state (Pa)
OCR = 2.0
ISO = 1.0e4            # isotropic compaction: K0 loading by a factor 10 reaches the virgin K0 regime
INC = 1.0e4            # increment: the reloading step (1e5 -> 1.1e5) stays below sigma'_max = 2e5


@pytest.fixture(scope="module")
def samples():
    from upscaling.stress_path import run_stress_path_ensemble
    from workflows.jobs.upscaling_job import column_sediment

    return run_stress_path_ensemble([0, 1], prep=column_sediment(), n_grains=200, stress_levels_pa=[LEVEL],
                                    increment_pa=INC, ocr=OCR, isotropic_pa=ISO, settings={"relax_tol": 1e-4})


def test_column_sediment_is_the_columns_grain_model():
    """The RVE's grain model and compaction are read from the column's settings: a walled column made by
    fluid_setup.dense_packing has the same contacts, damping and radii."""
    from workflows.jobs.fluid_setup import dense_packing
    from workflows.jobs.upscaling_job import column_sediment

    prep = column_sediment()
    sim = dense_packing(grains=30)
    m = sim.model
    assert (prep.kn, prep.ks_ratio, prep.friction, prep.compaction_friction) == (m.kn, m.ks_ratio, m.friction,
                                                                                 m.friction)
    assert prep.damping == sim.damping.a
    r = sim.grains.radius
    # radii uniform in r (1 +- polydispersity): every sampled radius inside that interval
    assert r.min() >= prep.radius * (1 - prep.polydispersity) and r.max() <= prep.radius * (1 + prep.polydispersity)
    rho = sim.grains.mass / (math.pi * r ** 2)
    assert np.allclose(rho, prep.density, rtol=1e-12)


def test_history_k0_loading_and_unloading(samples):
    from upscaling.stress_path import StressPathSettings

    tol = StressPathSettings().stress_rtol          # the servo tolerance of a history target
    for s in samples:
        h = s["history"][0]                         # columns: stage, sxx, syy, eps_xx, eps_yy, porosity
        stages = h[:, 0].astype(int).tolist()
        assert stages == [0, 1, 1, 2]               # isotropic, K0 to the level (virgin), K0 to sigma'_max, unload
        # uniaxial strain: the lateral width is never changed (exactly zero lateral strain)
        assert np.all(h[:, 3] == 0.0)
        # the vertical strain grows while loading and recovers partly on unloading
        assert h[2, 4] < h[1, 4] < 0.0 and h[2, 4] < h[3, 4] < 0.0
        # the virgin path never went beyond a target by more than the tolerance (else a "virgin" state would be a
        # reloading one)
        assert s["virgin_overshoot"] <= tol
        assert abs(h[2, 2] - OCR * LEVEL) <= tol * OCR * LEVEL
        assert abs(h[3, 2] - LEVEL) <= tol * LEVEL
        # porosity recorded: K0 loading compacts the pore space; the unloading rebound (elastic) recovers less than
        # the loading took (plastic compaction)
        phi = h[:, 5]
        assert np.all((phi > 0) & (phi < 1))
        assert phi[2] < phi[1] < phi[0] and phi[2] < phi[3] < phi[0]


def test_virgin_k0_in_the_jaky_band(samples):
    """Jaky's K0 = 1 - sin(phi') for normally consolidated sediment.  2D assemblies of frictional disks
    (interparticle friction 0.2-0.5) reach macroscopic friction angles of about 15-30 degrees (disks roll, so
    phi' is low; Rothenburg & Bathurst 1989, Estrada et al. 2008); the loose band takes 10-35 degrees, which also
    covers the seed noise of a 200-grain cell.  The overconsolidated state pushes more sideways:
    K0_oc = K0_nc OCR^sin(phi') (Mayne & Kulhawy 1982), between OCR^sin(10 deg) and OCR^sin(35 deg)."""
    lo, hi = 1 - math.sin(math.radians(35)), 1 - math.sin(math.radians(10))
    for s in samples:
        k0_nc = s["virgin"]["k0"][0]
        assert lo <= k0_nc <= hi, k0_nc
        ratio = s["reloading"]["k0"][0] / k0_nc
        assert OCR ** math.sin(math.radians(10)) <= ratio <= OCR ** math.sin(math.radians(35)), ratio


def test_reloading_stiffer_than_virgin(samples):
    """Elastoplastic granular media: on first loading contacts slide and the fabric changes, so the constrained
    modulus of the virgin branch is below the reloading one at the same stress (Wood 1990, ch. 3)."""
    for s in samples:
        E_re, E_vi, E_un = (s[b]["constrained_modulus_pa"][0] for b in ("reloading", "virgin", "unloading"))
        assert E_re > 0 and E_vi > 0 and E_un > 0
        assert E_re > E_vi
        # storage factor: the solid area is fixed and the contact lenses grow under compression, so the pore
        # area lost is a fraction 0 < b < 1 of the area lost; the undrained B of the rigid-grain model lies in (0, 1)
        for b in ("reloading", "virgin"):
            assert 0 < s[b]["storage_factor"][0] < 1
            assert 0 < s[b]["skempton_b"][0] < 1
        # the sealed step: the grain model's B is below 1 (alpha = 1: 1 - B = E/(E + b M), not the symmetric
        # alpha = b form's B = 1/b > 1); E is there the small-strain modulus of a 1e-6 step, between the
        # increment's and twice it on a reloading branch, so 1 - B lies within a factor 2 of the formula's.  Its
        # pore pressure per strain, b_u M, again has 0 < b_u < 1 (the lenses grow)
        r = s["reloading"]
        assert 1 - 2 * (1 - r["skempton_b"][0]) < r["skempton_b_measured"][0] < 1
        assert 0 < r["storage_factor_undrained"][0] < 1
        k = s["reloading"]["permeability_m2"][0]
        assert np.all(np.linalg.eigvalsh(k) > 0)


REQUIRED = ("effective_stress_pa", "constrained_modulus_pa", "k0", "storage_factor", "porosity", "biot_modulus_pa",
            "permeability_m2")


def test_tables_layout_and_continuum_reader(samples, tmp_path):
    from upscaling.tables import read_stress_tables, summarize_stress_path, to_stress_table, write_stress_tables

    tab = summarize_stress_path(samples)
    path = tmp_path / "t.h5"
    with h5py.File(path, "w") as f:
        write_stress_tables(f, tab)
    with h5py.File(path) as f:
        g = f["/upscaling/tables"]
        for grp in (g, g["virgin"]):
            for name in REQUIRED:
                shape = (1, 2, 2) if name == "permeability_m2" else (1,)
                assert grp[name].shape == shape and grp[name + "_std"].shape == shape, name
        for a in ("preconsolidation_pa", "ocr", "rve_grains", "rve_seeds", "increment_pa"):
            assert a in g.attrs, a
        assert float(g.attrs["ocr"]) == OCR and int(g.attrs["rve_seeds"]) == 2 and int(g.attrs["rve_grains"]) == 200
        back = read_stress_tables(g)
    # the mean of the two seeds, written and read back
    E = [s["reloading"]["constrained_modulus_pa"][0] for s in samples]
    assert back["reloading"]["constrained_modulus_pa"][0] == pytest.approx(np.mean(E), rel=1e-12)
    assert back["reloading"]["constrained_modulus_pa_std"][0] == pytest.approx(np.std(E, ddof=1), rel=1e-12)
    from continuum.tables import StressTable

    st = StressTable.from_results(path)            # the continuum's reader takes the layout
    assert st.virgin is not None and st.constrained_modulus_pa[0] == pytest.approx(np.mean(E), rel=1e-12)
    direct = to_stress_table(tab)                  # and the in-memory hand-over gives the same table
    assert direct.constrained_modulus_pa[0] == st.constrained_modulus_pa[0]
    assert direct.virgin.k0[0] == st.virgin.k0[0] and float(direct.ocr) == OCR


def test_bad_input_names_the_value():
    from upscaling.stress_path import stress_path_sample
    from workflows.jobs.upscaling_job import column_sediment

    prep = dataclasses.asdict(column_sediment())
    with pytest.raises(ValueError, match="preconsolidation_pa"):
        stress_path_sample(prep, 50, 0, [1e5, 2e5], 1e4, preconsolidation_pa=1.5e5)
    with pytest.raises(ValueError, match="ocr"):
        stress_path_sample(prep, 50, 0, [1e5], 1e4, ocr=0.5)
    with pytest.raises(ValueError, match="stress_levels_pa"):
        stress_path_sample(prep, 50, 0, [1e5, 1.001e5], 1e4, ocr=1.3)


def test_rve_job_stress_path_protocol(tmp_path):
    """The rve job with [rve] protocol = "stress-path" writes /upscaling/tables and its checks."""
    from workflows.api import run_scene

    path = run_scene("rve-stress-path", tmp_path, overrides={
        "packing": {"grains": 150}, "rve": {"seeds": [0, 1], "workers": 1, "stress_levels_pa": [1e5]}},
        progress=False)
    with h5py.File(path) as f:
        g = f["/upscaling/tables"]
        for name in REQUIRED:
            assert name in g and name + "_std" in g and name in g["virgin"], name
        assert g["permeability_m2"].shape == (1, 2, 2)
        assert "K_pa" not in f["upscaling"].attrs          # the small-strain suite did not run
        assert "stress_path_modulus_positive" in f["checks"]
        assert bool(f["checks/stress_path_modulus_positive"].attrs["passed"])
    assert (tmp_path / "report" / "index.html").exists()
    from continuum.tables import StressTable

    st = StressTable.from_results(path)            # the job's layout is the continuum's table format
    assert st.n_levels == 1 and st.virgin is not None


def test_reload_path_reaches_each_level_and_softens_towards_the_preconsolidation():
    """``reload_from_pa``: the states of one reloading path (unloaded from sigma'_max = 2.5e5 Pa to 1e5, then
    reloaded to 2e5).  Each level is reached within the servo tolerance (0.5 %), the path's history records the
    unloading and every reload stop, and the reload tangent near sigma'_max is softer than the state unloaded
    straight to the same stress: after a stress reversal a granular packing is stiffest and softens as the
    stress moves away from the reversal point (Masing's rule; Hardin & Drnevich 1972).  The effect at 2e5 Pa is
    ~25 % on 200 grains, against a seed spread of ~5 % of E_oed: a 5 % margin cannot be crossed by noise."""
    from upscaling.stress_path import stress_path_sample
    from workflows.jobs.upscaling_job import column_sediment

    prep = dataclasses.asdict(column_sediment())
    kw = dict(stress_levels_pa=[1e5, 2e5], increment_pa=2.5e4, preconsolidation_pa=2.5e5, isotropic_pa=1e3,
              branches=("reloading",), settings={"relax_tol": 1e-4})
    straight = stress_path_sample(prep, 200, 0, **kw)
    reload = stress_path_sample(prep, 200, 0, reload_from_pa=1e5, **kw)
    for r in (straight, reload):
        sv = np.array(r["reloading"]["effective_stress_pa"])
        assert np.allclose(sv, [1e5, 2e5], rtol=5e-3)
    # history columns: phase 2 = unloading, 3 = a reload stop; the 2e5 state has both
    assert reload["history"][1][-2][0] == 2.0 and reload["history"][1][-1][0] == 3.0
    E_s = straight["reloading"]["constrained_modulus_pa"]
    E_r = reload["reloading"]["constrained_modulus_pa"]
    assert E_r[0] == pytest.approx(E_s[0], rel=1e-12)            # the same state at the bed's own stress
    assert E_r[1] < 0.95 * E_s[1]
