"""grainscale.fracture: dimensionless numbers and the outcome classification on hand-made networks."""
import numpy as np
import pytest

from grainscale.fracture import classify_invasion, fracturing_number, modified_capillary_number


def test_fracturing_number_value():
    # N_f = gamma / (mu sigma' d): 0.072 / (0.3 * 1e4 * 2e-4) = 0.12 exactly (hand computation)
    assert fracturing_number(0.072, 0.3, 1e4, 2e-4) == pytest.approx(0.12, rel=1e-14)
    # fine grains / low stress give the larger number (the fracturing side of the published trend)
    assert fracturing_number(0.072, 0.3, 1e3, 2e-5) > fracturing_number(0.072, 0.3, 1e5, 2e-3)
    with pytest.raises(ValueError, match="effective_stress"):
        fracturing_number(0.072, 0.3, 0.0, 2e-4)


def test_modified_capillary_number_value():
    # (mu u d / k) / dpc = (1e-3 * 1e-3 * 2e-4 / 1e-12) / 1e3 = 0.2 (hand computation)
    assert modified_capillary_number(1e-3, 1e-3, 2e-4, 1e-12, 1e3) == pytest.approx(0.2, rel=1e-14)


def _chain(n=10):
    # pores 0..n-1 on a line (x = pore index), throat k joins pores k and k+1; the injector is pore 0
    th = np.column_stack([np.arange(n - 1), np.arange(1, n)])
    cen = np.column_stack([np.arange(n, dtype=float), np.zeros(n)])
    return th, cen


def test_classification_fracturing_vs_capillary():
    th, cen = _chain()
    gas = np.zeros(10, bool)
    gas[:8] = True                  # pores 0..7 invaded: throats 0..6 invaded, extent 7
    w0 = np.ones(9)
    # all invaded throats doubled (> 1.5 w0): opened path reaches 7 of 7 -> fracturing
    w = np.where(np.arange(9) < 7, 2.0, 1.0)
    r = classify_invasion(th, gas, [0], w0, w, cen)
    assert r["regime"] == "fracturing" and r["opened_fraction"] == 1.0 and r["opened_reach"] == 7.0
    # only the two throats next to the injector opened: reach 2/7 < 0.3 -> capillary (fraction 2/7 < 0.3 too)
    w = np.where(np.arange(9) < 2, 2.0, 1.0)
    r = classify_invasion(th, gas, [0], w0, w, cen)
    assert r["regime"] == "capillary invasion" and r["opened_reach"] == 2.0
    # opened throats far from the injector but not connected to it: reach 0 -> capillary
    w = np.where((np.arange(9) >= 4) & (np.arange(9) < 7), 2.0, 1.0)
    r = classify_invasion(th, gas, [0], w0, w, cen)
    assert r["regime"] == "capillary invasion" and r["opened_reach"] == 0.0
    # apertures up by exactly the threshold (1 + f) are not opened (strict inequality)
    r = classify_invasion(th, gas, [0], w0, np.full(9, 1.5), cen)
    assert r["opened_fraction"] == 0.0
    # nothing beyond the injector invaded
    g1 = np.zeros(10, bool)
    g1[0] = True
    assert classify_invasion(th, g1, [0], w0, w0, cen)["regime"] == "none"
