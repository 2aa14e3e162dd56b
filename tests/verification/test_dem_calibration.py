"""Calibration recovers known contact parameters from a curve the model itself produced.

Target: the biaxial deviator curve (geometric axial strains 2e-4..4e-2, so that the elastic start pins k_n and
the plastic part pins mu) of a 100-grain packing with k_n = 1e7 N/m, mu = 0.5; the fit starts 25 % / 20 % off.
The misfit is exactly zero at the true parameters (the DEM run is deterministic), and the landscape around them
was scanned at +-20 % (misfit 0.03-0.10); Nelder-Mead lands within 2 % -> tolerance 10 %.
"""
import numpy as np
import pytest

from grainscale.calibration import calibrate, load_curve, model_curve, save_curve
from grainscale.contacts import ContactModel
from grainscale.gsd import GSD
from grainscale.packing import make_packing


def test_recovers_kn_and_friction(tmp_path):
    base = ContactModel(kn=1e7, friction=0.5)
    pk = make_packing(100, GSD.lognormal(1e-3, 0.2), seed=3, model=base, stress_pa=1e5)
    strains = np.geomspace(2e-4, 0.04, 12)
    q = model_curve(pk, base, {}, strains, 1e5, samples=400)
    save_curve(tmp_path / "target.csv", strains, q)
    s2, q2 = load_curve(tmp_path / "target.csv")
    res = calibrate(pk, s2, q2, base, {"kn": 1.25e7, "friction": 0.4}, fit=("kn", "friction"), samples=400,
                    maxiter=40)
    assert res.params["kn"] == pytest.approx(1e7, rel=0.1)
    assert res.params["friction"] == pytest.approx(0.5, rel=0.1)
    assert res.misfit < 0.02
