"""Permeability of random packings: the Kozeny-Carman trend with porosity, anisotropy of layered packings, and
the walled permeameter against the periodic cell.

Validation band (stated here and in upscaling/lattice_theory.py): unconsolidated random disk packings (random
sequential addition, porosity 0.48-0.80, 300 grains, throat law w^3/(12 mu L) with a residual aperture of 1e-3 of
the radius) follow k = c phi^3 d^2/(1 - phi)^2 with every sample within a factor 3 band (max/min of k over the
fitted trend; measured 2.1) while k itself spans two orders of magnitude; c is within a factor 10 below
Carman's 3D value 1/(16*5) = 0.0125 (measured 0.0036: 2D flow between disks is more tortuous than Carman's
capillaries), and a free power law in phi^3/(1-phi)^2 has an exponent between 0.8 and 1.6 (measured 1.2: the
network's throats narrow faster than the porosity as the packing densifies).  Compacted packings with touching
grains (porosity < 0.25) conduct through residual apertures only and are outside this band.
"""
import math

import numpy as np
import pytest

from grainscale.pore_network import rsa_disks
from upscaling import lattice_theory as lt
from upscaling import rve
from upscaling.permeability import packing_permeability, walled_packing_permeability
from upscaling.rve_setup import _layered_rsa

R, N, W0 = 1e-4, 300, 1e-7


def box_for(frac, poly=0.3, n=N):
    return math.sqrt(n * math.pi * R ** 2 * (1 + poly ** 2 / 3) / frac)


def test_random_packings_follow_kozeny_carman():
    phi, k, d = [], [], []
    for frac in (0.2, 0.3, 0.4, 0.5):
        for seed in (0, 1):
            W = box_for(frac)
            pos, rad = rsa_disks(N, [0, W, 0, W], R, 0.3, seed=seed)
            kk, det = packing_permeability(pos, rad, np.diag([W, W]), 1e-3, residual_aperture=W0)
            assert np.all(np.linalg.eigvalsh(kk) > 0)
            phi.append(det["porosity"])
            k.append(0.5 * np.trace(kk))
            d.append(2 * rad.mean())
    fit = lt.fit_kozeny_carman(phi, k, d)
    assert max(k) / min(k) > 20                      # the trend is tested over a wide range of k
    assert fit["band"] < 3.0
    assert lt.CARMAN_C / 10 < fit["c"] < lt.CARMAN_C
    assert 0.8 < fit["exponent"] < 1.6


def test_layered_packing_is_anisotropic_along_its_layers():
    # alternating fine/coarse layers (radius ratio 3): flow along the layers sees the layers in parallel
    # (arithmetic mean), across them in series (harmonic mean), so k_xx > k_yy (Wiener bounds); a uniform
    # random packing of the same grains is isotropic within sampling noise (a factor 1.5)
    rng = np.random.default_rng(0)
    W = box_for(0.35, poly=0.1, n=400)
    pos, rad = _layered_rsa(400, W, W, R, 0.1, 4, 3.0, rng)
    k, _ = packing_permeability(pos, rad, np.diag([W, W]), 1e-3, residual_aperture=W0)
    assert np.all(np.linalg.eigvalsh(k) > 0) and abs(k[0, 1] - k[1, 0]) < 1e-12 * k[0, 0]
    assert k[0, 0] / k[1, 1] > 1.5                   # measured 3.1
    pos, rad = rsa_disks(400, [0, W, 0, W], R, 0.1, seed=0)
    k, _ = packing_permeability(pos, rad, np.diag([W, W]), 1e-3, residual_aperture=W0)
    assert 1 / 1.5 < k[0, 0] / k[1, 1] < 1.5


@pytest.mark.parametrize("frac", [0.3, 0.5])
def test_walled_permeameter_compares_with_periodic_cell(frac):
    # the same grains as a walled sample (permeameter: inlet/outlet walls, sealed sides) and as a periodic cell:
    # the walls add a grain-free band and sealed faces, so the walled k is lower, by 10-35 % at 300 grains
    # (measured 12-30 %); the comparison shows the size of the boundary effect the periodic RVE avoids
    W = box_for(frac)
    pos, rad = rsa_disks(N, [0, W, 0, W], R, 0.3, seed=0)
    k, _ = packing_permeability(pos, rad, np.diag([W, W]), 1e-3, residual_aperture=W0)
    for i, direction in enumerate("xy"):
        kw = walled_packing_permeability(pos, rad, [0, W, 0, W], 1e-3, W0, direction)
        assert 0.6 < kw / k[i, i] < 1.0, (direction, kw, k[i, i])


def test_walled_drained_compression_compares_with_periodic_rve():
    # the comparison the periodic RVE is preferred to: a 100-grain walled sample (servo-wall compaction, then
    # strain-controlled walls) has a lower-density boundary layer along its walls (porosity 0.22 against 0.175
    # in the periodic cell), hence a softer K: measured 0.78-0.88 of the periodic K at 100 grains.  The band
    # 0.6-1.1 says "the same material, softened by its walls"
    st = rve.RVESettings()
    walled = rve.walled_drained_compression(100, seed=0, settings=st)
    periodic = [rve.drained_compression(rve.random_periodic_packing(100, seed=s, settings=st), st).value
                for s in (0, 1)]
    assert walled.linear
    assert 0.6 < walled.value / np.mean(periodic) < 1.1
