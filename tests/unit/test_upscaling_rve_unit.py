"""Pieces of upscaling.rve: settings validation, save/load of a prepared RVE, the linear-regime bookkeeping."""
import numpy as np
import pytest

from upscaling import rve


def test_settings_validation_names_the_parameter():
    with pytest.raises(ValueError, match="amplitudes"):
        rve.RVESettings(amplitudes=(0.1, 0.2))
    with pytest.raises(ValueError, match="relax_tol"):
        rve.RVESettings(relax_tol=0.0)
    with pytest.raises(ValueError, match="tests"):
        rve.run_suite(rve.hex_packing_rve(4, 4, 1e-4, rve.RVESettings(kn=1e7)), tests=("K", "E"))


def test_save_load_round_trip_gives_the_same_modulus(tmp_path):
    # a reloaded RVE is the same mechanical state: the drained K is bit-identical (deterministic DEM)
    st = rve.RVESettings(kn=1e7, amplitudes=(1e-6, 2e-6))
    sim = rve.hex_packing_rve(4, 4, 1e-4, st)
    rve.save_rve(sim, tmp_path / "rve.npz")
    back = rve.load_rve(tmp_path / "rve.npz", st)
    assert np.array_equal(back.grains.pos, sim.grains.pos) and np.array_equal(back.boundary.h, sim.boundary.h)
    assert rve.drained_compression(back, st).values == rve.drained_compression(sim, st).values


def test_spread_and_warning_of_a_non_linear_result():
    st = rve.RVESettings(linear_tol=0.05)
    r = rve._finish("t", "K", [100.0, 90.0], (1e-6, 2e-6), {}, st, 0, 0.0)
    # |90 - 100| / 100 = 10 % > 5 %: flagged, with the numbers in the text
    assert r.spread == pytest.approx(0.1) and not r.linear and "10.0 %" in r.warning
    r = rve._finish("t", "K", [100.0, 97.0], (1e-6, 2e-6), {}, st, 0, 0.0)
    assert r.linear and r.warning == ""
