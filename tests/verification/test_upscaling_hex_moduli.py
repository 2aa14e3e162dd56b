"""A periodic hexagonal packing of equal disks in the DEM gives the lattice's closed-form moduli.

Closed form (upscaling/lattice_theory.py, affine homogenisation, exact for this lattice): K2D = (sqrt3/2) kn,
G = (sqrt3/4)(kn + ks), to first order in the pre-load F/(kn d) = overlap/d, whose terms are
K: +(sqrt3/2) F/d (derived) and G: -(3 sqrt3/4) F/d.  The RVE tests (upscaling.rve) know none of this: they
impose strains on the periodic cell, relax with the DEM and fit the Love-Weber stress.
"""
import math

import pytest

from upscaling import lattice_theory as lt
from upscaling import rve

KN = 1e7


def measure(overlap, ks_ratio):
    # strain amplitudes 1 % and 2 % of the overlap: far below sliding (ks |t.eps.n| d << mu Fn)
    st = rve.RVESettings(kn=KN, ks_ratio=ks_ratio, friction=0.5, amplitudes=(0.01 * overlap, 0.02 * overlap),
                         relax_tol=1e-8)
    sim = rve.hex_packing_rve(6, 6, 1e-4, st, overlap=overlap)
    return rve.drained_compression(sim, st), rve.drained_shear(sim, st)


@pytest.mark.parametrize("ks_ratio", [0.5, 1.0])
def test_hex_packing_moduli_match_closed_form(ks_ratio):
    ov = 1e-4
    K, G = measure(ov, ks_ratio)
    d_ratio = ov / (1 - ov)                      # overlap / spacing
    th0 = lt.hex_packing_moduli(KN, ks_ratio * KN)
    th1 = lt.hex_packing_moduli(KN, ks_ratio * KN, preload_ratio=d_ratio)
    # the leading-order closed form within 3 overlap ratios (its neglected pre-load terms are 1-2 overlap ratios)
    assert K.value == pytest.approx(th0["K"], rel=3 * ov)
    assert G.value == pytest.approx(th0["G"], rel=3 * ov)
    # with the first-order pre-load terms: within 2e-5 (second order in the overlap, plus the finite amplitude
    # and the relaxation residual, measured ~1e-6)
    assert K.value == pytest.approx(th1["K"], rel=2e-5)
    assert G.value == pytest.approx(th1["G"], rel=2e-5)
    # linear regime: the two amplitudes agree (affine lattice: to round-off, well inside the 5 % criterion)
    assert K.linear and G.linear and K.spread < 1e-4 and G.spread < 1e-4


def test_hex_lattice_error_shrinks_with_the_preload():
    # the deviation from the leading-order closed form is a pre-load effect: 10x smaller overlap, ~10x smaller
    # deviation (between 7x and 13x allows for the second-order and amplitude terms)
    errs = []
    for ov in (1e-4, 1e-5):
        K, G = measure(ov, 0.5)
        th = lt.hex_packing_moduli(KN, 0.5 * KN)
        errs.append((abs(K.value / th["K"] - 1), abs(G.value / th["G"] - 1)))
    for i in range(2):
        assert 7 < errs[0][i] / errs[1][i] < 13
    assert math.isfinite(errs[1][0]) and errs[1][0] < 2e-5
