"""Calibration recovers known contact parameters from a curve the model itself produced.

Target: the biaxial deviator curve (24 geometric axial strains 2e-4..4e-2) of a 100-grain packing with
k_n = 1e7 N/m, mu = 0.5; the fit starts 20-25 % off.  ``calibrate`` matches a small-strain feature
(mean q at eps <= 2e-3, pins k_n) and a plastic feature (mean q at eps >= 1e-2, pins mu); see its module
docstring.

Tolerances, from the sensitivity of the features and their scatter in this packing (scans of
k_n = 0.8..1.25e7 x mu = 0.4..0.6, each with three packings perturbed by 1e-12 relative):
* k_n: at the small-strain points q varies as k_n^0.25..0.74, with a scatter about that trend of 1.6-3.9 %
  (grain rearrangements during the re-equilibration, which jump as k_n changes) -> k_n is resolved to
  0.04 / 0.3 ~ 13 %: tolerance 15 %.  (The features can match at a second point near k_n = 0.9e7, mu = 0.525,
  which the calibrations started from below reach: inside this resolution.)
* mu: the plastic feature varies as mu^1..3, its chaotic scatter is 5-7 % (1e-12 perturbations; single
  post-peak points scatter by 5-10 %) -> mu is resolved to 0.07 / 1 ~ 7 %: tolerance 10 %;
* feature residual at the result: the iteration stops where the features agree to within their own
  scatter (<= 7 %): bound 0.1.
"""
import numpy as np
import pytest

from grainscale.calibration import calibrate, load_curve, model_curve, save_curve
from grainscale.contacts import ContactModel
from grainscale.gsd import GSD
from grainscale.packing import Packing, make_packing

KN_TOL, MU_TOL, FEATURE_TOL = 0.15, 0.10, 0.1
STRAINS = np.geomspace(2e-4, 0.04, 24)


@pytest.fixture(scope="module")
def setup():
    base = ContactModel(kn=1e7, friction=0.5)
    pk = make_packing(100, GSD.lognormal(1e-3, 0.2), seed=3, model=base, stress_pa=1e5)
    return base, pk, model_curve(pk, base, {}, STRAINS, 1e5, samples=400)


def _check(res):
    assert res.params["kn"] == pytest.approx(1e7, rel=KN_TOL)
    assert res.params["friction"] == pytest.approx(0.5, rel=MU_TOL)
    assert res.feature_residual < FEATURE_TOL


def test_recovers_kn_and_friction(setup, tmp_path):
    base, pk, q = setup
    save_curve(tmp_path / "target.csv", STRAINS, q)
    s2, q2 = load_curve(tmp_path / "target.csv")
    res = calibrate(pk, s2, q2, base, {"kn": 1.25e7, "friction": 0.4}, samples=400)
    _check(res)


@pytest.mark.parametrize("seed, guess", [(1, {"kn": 1.25e7, "friction": 0.4}),
                                         (2, {"kn": 0.8e7, "friction": 0.6})])
def test_recovery_robust_to_rounding(setup, seed, guess):
    """Another host's rounding, emulated: the calibration runs on the packing perturbed by 1e-12 relative
    (the target stays the unperturbed one), so the chaotic part of every trial curve decorrelates from it;
    started from above and from below the true parameters."""
    base, pk, q = setup
    rng = np.random.default_rng(seed)
    pert = Packing(pk.pos * (1 + 1e-12 * rng.standard_normal(pk.pos.shape)), pk.radius, pk.box, pk.density)
    res = calibrate(pert, STRAINS, q, base, guess, samples=400)
    _check(res)


def test_rejects_unidentifiable_pair(setup):
    base, pk, q = setup
    with pytest.raises(ValueError, match="not separately identifiable"):
        calibrate(pk, STRAINS, q, base, {}, fit=("kn", "ks_ratio"))
