"""RVE tests on a random periodic packing: Biot's identities between independent tests and rigid-grain theory.

Expected values (EQUATIONS.md): with rigid grains and the chord-rule fluid force, alpha = 1 within 1 %,
M = Kf/phi within 2 %, and between independent tests Ku = K + alpha^2 M and B = alpha M / Ku within 2 %.
The packing is in the rigid-grain regime, kn/p = 1e4 (overlaps ~1e-4 of a diameter): the undrained test then
sees the pore area change by the cell's area change up to the overlap lenses, an O(sqrt(p/kn)) effect that was
measured at 0.9-1.1 % here (and 13 % at kn/p = 100, where the rigid-grain relations no longer hold).
"""
import numpy as np
import pytest

from upscaling import rve

KF = 2.2e9


@pytest.fixture(scope="module")
def packing():
    st = rve.RVESettings(relax_tol=1e-5, n_points=1)
    return rve.random_periodic_packing(150, seed=3, settings=st), st


@pytest.fixture(scope="module")
def suite(packing):
    sim, st = packing
    return rve.run_suite(sim, tests=("K", "G", "Ku", "alpha", "M", "k"), settings=st,
                         fluid_kw={"bulk_modulus": KF}, viscosity=1e-3)


def test_biot_identities_between_independent_tests(suite):
    p, res = suite
    e = p.identity_errors()
    assert e["Ku"] <= 0.02, (p.Ku, p.K + p.alpha ** 2 * p.M)
    assert e["B"] <= 0.02, (p.B, p.alpha * p.M / p.Ku)
    assert 0 < p.B <= 1


def test_rigid_grain_alpha_and_M(suite):
    p, res = suite
    assert abs(p.alpha - 1.0) <= 0.01                           # unjacketed test
    assert abs(res["M"].extra["alpha"][0] - 1.0) <= 0.01        # stress per unit pressure at fixed strain
    assert p.M == pytest.approx(KF / p.porosity, rel=0.02)
    # and the rigid-grain undrained values built from the drained K
    assert p.Ku == pytest.approx(p.K + KF / p.porosity, rel=0.02)
    assert p.B == pytest.approx((KF / p.porosity) / (p.K + KF / p.porosity), rel=0.02)


def test_linear_regime_and_spd_permeability(suite):
    p, res = suite
    for name, r in res.items():
        assert r.linear, r.warning                 # amplitudes 1e-6, 2e-6 = 1-2 % of the overlap p/kn
    assert p.permeability_is_spd(1e-8)
    assert 0.5 < p.permeability[0, 0] / p.permeability[1, 1] < 2   # a random packing: nearly isotropic
    assert 0.1 < p.porosity < 0.3 and p.K > 0 and 0 < p.G < p.K   # dense disk packing


def test_large_strain_amplitudes_are_flagged(packing):
    # at strains 10-50 times the overlap ratio contacts slide: the two amplitudes' G differ by > 5 % and the
    # result carries the warning (measured 17-25 % at 1e-5 / 2e-5 on such packings)
    sim, st = packing
    big = rve.RVESettings(relax_tol=1e-5, n_points=1, amplitudes=(1e-5, 5e-5))
    r = rve.drained_shear(sim, big)
    assert not r.linear and "linear regime" in r.warning


def test_tests_leave_the_prepared_packing_untouched(packing):
    # every test runs on a clone: the prepared state (positions, cell) is unchanged
    sim, st = packing
    pos, h = sim.grains.pos.copy(), sim.boundary.h.copy()
    rve.drained_compression(sim, st)
    assert np.array_equal(sim.grains.pos, pos) and np.array_equal(sim.boundary.h, h)
