"""Regular hexagonal packing of equal disks vs the closed-form moduli of that lattice.

Derivation (linear springs k_n, k_s; affine deformation, exact for this Bravais lattice; particle spins
vanish by symmetry since sum_k t_k.eps.n_k = 0 over the 6 contacts): lattice spacing d = 2R, area per disk
A_p = (sqrt 3 / 2) d^2; a contact k with normal n_k, tangent t_k carries f = k_n d (n.eps.n) n + k_s d (t.eps.n) t;
sigma = (1/(2 A_p)) sum_{k=1..6} d f_k (x) n_k (each contact shared by two disks), d^2/(2 A_p) = 1/sqrt 3.
Isotropic strain e I: sigma = sqrt(3) k_n e I = 2 K e  ->  K_2D = (lambda + G) = sqrt(3)/2 k_n.
Pure shear diag(e, -e): sigma_xx = (e/sqrt 3) sum_k [k_n cos(2 th) cos^2 th + k_s sin^2(2 th)/2] =
(sqrt 3 / 2)(k_n + k_s) e = 2 G e  ->  G = sqrt(3)/4 (k_n + k_s); lambda = sqrt(3)/4 (k_n - k_s), so that
nu_2D = lambda/(lambda + 2G) = (k_n - k_s)/(3 k_n + k_s) (the known result for this lattice).
Simple shear gamma: sigma_xy = G gamma as well (isotropy of the 6-fold lattice).
"""
import math

import numpy as np
import pytest

from grainscale.contacts import ContactModel
from grainscale.simulation import Simulation
from grainscale.state import Grains, PeriodicCell
from grainscale.stress import love_weber

KN, KS = 1e7, 4e6


def _lattice(pre=1e-5):
    R = 1e-3
    d = 2 * R * (1 - pre)        # a small preload keeps every contact closed under the test strain
    nx, ny = 8, 8
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    pos = np.stack([((ii + 0.5 * (jj % 2)) * d).ravel(), (jj * d * math.sqrt(3) / 2).ravel()], 1) + 1e-4
    cell = PeriodicCell.rectangle(nx * d, ny * d * math.sqrt(3) / 2)
    g = Grains.create(pos, np.full(len(pos), R))
    g.fixed[:] = True     # affine motion only
    sim = Simulation(g, cell, ContactModel(kn=KN, ks_ratio=KS / KN, friction=10.0), gravity=None)
    return sim


def _response(L, eps=1e-7):
    sim = _lattice()
    s0 = love_weber(sim)
    L = np.asarray(L, float)
    sim.boundary.hdot = (eps / sim.dt) * L @ sim.boundary.h
    # grains spin with the rigid rotation of the affine field, omega = (L_yx - L_xy)/2, as they would
    # in the free lattice (by symmetry); fixed grains keep their prescribed spin
    sim.grains.omega[:] = 0.5 * (L[1, 0] - L[0, 1]) * eps / sim.dt
    sim.step(1)
    return love_weber(sim) - s0


K = math.sqrt(3) / 2 * KN
G = math.sqrt(3) / 4 * (KN + KS)


def test_bulk_modulus():
    ds = _response([[-1, 0], [0, -1]])           # compression e = -1e-7 (compression-positive stress)
    # sigma_xx = 2 K e; preload/strain corrections are O(1e-5): tolerance 1e-3
    assert ds[0, 0] == pytest.approx(2 * K * 1e-7, rel=1e-3)
    assert ds[1, 1] == pytest.approx(2 * K * 1e-7, rel=1e-3)


def test_shear_modulus_pure_and_simple():
    ds = _response([[-1, 0], [0, 1]])
    assert ds[0, 0] == pytest.approx(2 * G * 1e-7, rel=1e-3)
    assert ds[1, 1] == pytest.approx(-2 * G * 1e-7, rel=1e-3)
    ds = _response([[0, 1], [0, 0]])               # simple shear gamma = 1e-7: |sigma_xy| = G gamma
    assert abs(ds[0, 1]) == pytest.approx(G * 1e-7, rel=1e-3)
