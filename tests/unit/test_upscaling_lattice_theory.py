"""Closed forms of upscaling.lattice_theory checked against independent computations."""
import math

import numpy as np
import pytest

from upscaling import lattice_theory as lt


def hex_branches(d):
    return d * np.array([[1.0, 0.0], [0.5, math.sqrt(3) / 2], [-0.5, math.sqrt(3) / 2]])


@pytest.mark.parametrize("ks_ratio", [0.0, 0.25, 1.0])
def test_hex_closed_form_equals_affine_sum_over_contacts(ks_ratio):
    # the closed form (sqrt3/2 kn, sqrt3/4 (kn+ks)) vs the contact sum of affine_stiffness, which uses no
    # hexagonal identities: agreement to round-off, and the lattice is isotropic (C11 - C12 = 2 C33)
    kn, d = 1e7, 3e-4
    C = lt.affine_stiffness(hex_branches(d), kn, ks_ratio * kn, area=math.sqrt(3) / 2 * d * d)
    th = lt.hex_packing_moduli(kn, ks_ratio * kn)
    assert (C[0, 0] + C[0, 1]) / 2 == pytest.approx(th["K"], rel=1e-12)
    assert C[2, 2] == pytest.approx(th["G"], rel=1e-12)
    assert C[0, 0] - C[0, 1] == pytest.approx(2 * C[2, 2], rel=1e-12)
    assert abs(C[0, 2]) < 1e-9 * C[0, 0] and abs(C[1, 2]) < 1e-9 * C[0, 0]
    assert th["nu"] == pytest.approx(th["lam"] / (2 * (th["lam"] + th["G"])), rel=1e-12)


def test_hex_porosity_dense():
    # touching hexagonal disks: phi = 1 - pi/(2 sqrt 3) = 0.0931 (textbook packing fraction 0.9069)
    assert lt.hex_packing_porosity(1.0) == pytest.approx(1 - math.pi / (2 * math.sqrt(3)), rel=1e-14)


def test_affine_network_permeability_of_square_lattice_cell():
    # one cell of a square lattice: two throats (x and y) of conductance g, area L^2 -> k = mu g (= w^3/(12 L))
    w, L, mu = 1e-5, 1e-4, 1e-3
    g = lt.parallel_plate_conductance(w, L, mu)
    k = lt.affine_network_permeability([g, g], [[L, 0], [0, L]], L * L, mu)
    assert np.allclose(k, lt.square_lattice_permeability(w, L) * np.eye(2), rtol=1e-12)


def test_kozeny_carman_fit_recovers_c_and_band():
    # synthetic data on an exact KC trend with c = 0.02, then one point off by x2: c within the geometric
    # mean shift, band = max/min ratio = 2 exactly
    phi = np.linspace(0.1, 0.4, 6)
    k = lt.kozeny_carman(phi, 2e-4, c=0.02)
    fit = lt.fit_kozeny_carman(phi, k, 2e-4)
    assert fit["c"] == pytest.approx(0.02, rel=1e-12) and fit["band"] == pytest.approx(1.0)
    assert fit["exponent"] == pytest.approx(1.0, rel=1e-9)
    k[0] *= 2
    assert lt.fit_kozeny_carman(phi, k, 2e-4)["band"] == pytest.approx(2.0, rel=1e-12)


def test_bad_input_names_parameter():
    with pytest.raises(ValueError, match="kn"):
        lt.hex_packing_moduli(-1.0)
    with pytest.raises(ValueError, match="porosity"):
        lt.kozeny_carman(1.2, 1e-4)
