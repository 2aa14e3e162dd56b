"""EffectiveProperties: ensemble statistics, Biot identity checks, results.h5 round trip, continuum hand-over."""
import numpy as np
import pytest

from upscaling.properties import (EffectiveProperties, biot_identity_errors, rigid_grain_biot,
                                  rigid_grain_errors)

KF, PHI, K, G = 2.2e9, 0.2, 3.0e8, 1.5e8


def rigid():
    th = rigid_grain_biot(K, KF, PHI)
    return EffectiveProperties(K=K, G=G, alpha=th["alpha"], M=th["M"], B=th["B"], Ku=th["Ku"],
                               permeability=np.diag([2e-12, 1e-12]), porosity=PHI, Kf=KF, viscosity=1e-3)


def test_identity_errors_zero_for_consistent_set_and_detect_a_1_percent_misfit():
    p = rigid()
    e = p.identity_errors()
    assert e["Ku"] < 1e-14 and e["B"] < 1e-14          # algebraic identities of the rigid-grain set
    # a Ku measured 1 % too high: Ku identity misfit ~ 0.0099 (= 0.01/1.01), B identity misfit ~ 0.01
    e = biot_identity_errors(p.K, p.alpha, p.M, 1.01 * p.Ku, p.B)
    assert e["Ku"] == pytest.approx(0.01 / 1.01, rel=1e-9)
    assert e["B"] == pytest.approx(1 - 1 / 1.01, rel=1e-9)
    r = rigid_grain_errors(1.005, 1.02 * KF / PHI, KF, PHI)
    assert r["alpha"] == pytest.approx(0.005) and r["M"] == pytest.approx(0.02)


def test_from_samples_mean_and_sample_std_skipping_nan():
    rng = np.random.default_rng(0)
    Ks = 3e8 * (1 + 0.05 * rng.standard_normal(5))
    samples = [rigid().replace(K=k, permeability=np.eye(2) * k * 1e-20) for k in Ks]
    samples[2] = samples[2].replace(G=np.nan)           # G not measured on one sample
    ens = EffectiveProperties.from_samples(samples)
    assert ens.n_samples == 5
    assert ens.K == pytest.approx(Ks.mean(), rel=1e-12) and ens.K_std == pytest.approx(Ks.std(ddof=1), rel=1e-12)
    assert ens.G == pytest.approx(G) and ens.G_std == 0.0   # the four finite G are equal
    assert ens.permeability_std[0, 0] == pytest.approx(Ks.std(ddof=1) * 1e-20, rel=1e-9)


def test_results_attrs_round_trip_with_missing_values(tmp_path):
    from workflows.results import ResultsStore
    import h5py

    p = rigid().replace(G=np.nan)
    store = ResultsStore(tmp_path / "results.h5")
    store.attrs("/upscaling", **p.finite_attrs())           # the store refuses NaN: missing -> absent + list
    store.flush()
    with h5py.File(tmp_path / "results.h5") as f:
        a = f["upscaling"].attrs
        for key in ("K_pa", "alpha", "M_pa", "B", "permeability_m2", "porosity"):
            assert key in a
        # G not measured: absent and listed; one sample: no spread at all, listed with the reason (never -1)
        assert "G_pa" not in a and "G_pa" in a["missing"]
        assert not any(k.endswith("_std") for k in a) and "K_pa_std" in a["spread_not_measured"]
        assert a["permeability_m2"].shape == (2, 2)
    q = EffectiveProperties.from_results(tmp_path / "results.h5")
    assert np.isnan(q.G) and q.K == p.K and np.array_equal(q.permeability, p.permeability)
    assert np.isnan(q.K_std) and np.all(np.isnan(q.permeability_std))


def test_continuum_handover_uses_K2D_equals_lambda_plus_G():
    from continuum.material import BiotMaterial

    p = rigid()
    kw = p.to_continuum_material()
    m = BiotMaterial.from_moduli(**kw)
    # 2D convention: lambda = K2D - G; the material's K2D must be the measured K exactly
    assert m.lam == pytest.approx(K - G, rel=1e-14) and m.K2D == pytest.approx(K, rel=1e-14)
    assert m.permeability == pytest.approx(1.5e-12)     # trace/2 of diag(2e-12, 1e-12)
    assert m.Ku2D == pytest.approx(p.Ku, rel=1e-12)       # the 2D undrained modulus is K2D + alpha^2 M


def test_handover_refuses_unmeasured_or_non_spd():
    with pytest.raises(ValueError, match="G"):
        rigid().replace(G=np.nan).to_continuum_material()
    with pytest.raises(ValueError, match="permeability"):
        rigid().replace(permeability=np.array([[1e-12, 2e-12], [2e-12, 1e-12]])).to_continuum_material()
