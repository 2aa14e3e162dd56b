"""Permeability of regular pore networks against their closed forms (upscaling.lattice_theory).

Closed forms (derived in upscaling/lattice_theory.py): for periodic lattices whose pores are centres of symmetry,
the affine pressure field is exact, so k = (mu/A) sum_t g_t l_t l_t^T with g = w^3/(12 mu L):
square w^3/(12 L), triangular sqrt(3) w^3/(12 L), honeycomb (pore network of a hexagonal packing) w^3/(12 d).
The solver does not know this (it solves the full Laplacian), so agreement is to round-off: rtol 1e-9.
"""
import math

import numpy as np
import pytest

from upscaling import lattice_theory as lt
from upscaling.permeability import (NetworkGraph, honeycomb_lattice, periodic_permeability, square_lattice,
                                    triangular_lattice, walled_permeability)

W, L, MU = 2e-5, 1e-4, 1e-3


def test_square_lattice_matches_closed_form():
    k = periodic_permeability(square_lattice(7, 5, L, W, viscosity=MU))
    kt = lt.square_lattice_permeability(W, L)
    assert np.allclose(k, kt * np.eye(2), rtol=1e-9, atol=1e-9 * kt)


def test_triangular_lattice_matches_closed_form():
    k = periodic_permeability(triangular_lattice(6, 6, L, W, viscosity=MU))
    kt = lt.triangular_lattice_permeability(W, L)
    assert np.allclose(k, kt * np.eye(2), rtol=1e-9, atol=1e-9 * kt)


def test_honeycomb_pore_network_of_hex_packing_matches_closed_form():
    d = 2e-4
    k = periodic_permeability(honeycomb_lattice(5, 4, d, W, viscosity=MU))
    kt = lt.hex_packing_permeability(radius=0.5 * d - 0.5 * W, spacing=d)  # gap = W, no residual
    assert kt == pytest.approx(W ** 3 / (12 * d), rel=1e-12)
    assert np.allclose(k, kt * np.eye(2), rtol=1e-9, atol=1e-9 * kt)


def test_layered_rotated_lattice_gives_the_rotated_anisotropic_tensor():
    # layered medium: x-throats and y-throats of different apertures -> k = diag(wx^3, wy^3)/(12 L); rotating the
    # lattice by 30 deg must rotate the tensor, R k R^T (off-diagonals appear); tolerance: round-off
    wx, wy, th = 3e-5, 1e-5, math.radians(30)
    k = periodic_permeability(square_lattice(6, 6, L, wx, wy, viscosity=MU, rotation=th))
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    kt = R @ np.diag([wx ** 3, wy ** 3]) / (12 * L) @ R.T
    assert np.allclose(k, kt, rtol=1e-9, atol=1e-9 * np.abs(kt).max())
    assert abs(k[0, 1]) > 0.1 * k[1, 1]  # genuinely anisotropic off-diagonal


def test_random_conductances_spd_and_between_rigorous_bounds():
    # random apertures on a square lattice: k must be SPD; k_xx is bounded above by the affine estimate
    # (Thomson's principle) and below by the parallel-rows-in-series network (Rayleigh monotonicity: cutting the
    # y-throats can only lower the flow), whose k_xx is mu * mean over rows of the harmonic mean of g_x.
    nx = ny = 12
    net = square_lattice(nx, ny, L, W, viscosity=MU)
    rng = np.random.default_rng(3)
    net.conductance = net.conductance * rng.lognormal(0.0, 0.8, size=net.conductance.size)
    k, det = periodic_permeability(net, return_details=True)
    assert det["asymmetry"] < 1e-10
    assert np.all(np.linalg.eigvalsh(k) > 0)
    assert np.all(np.linalg.eigvalsh(det["affine"] - k) > -1e-12 * np.abs(k).max())
    gx = net.conductance.reshape(ny, nx, 2)[:, :, 0]     # bond 0 = x-throat of each cell, row-major (j, i)
    lower = MU * np.mean(1.0 / np.mean(1.0 / gx, axis=1))
    assert lower < k[0, 0] < det["affine"][0, 0]
    # mass balance in every pore for G = e_x (round-off)
    Q = det["throat_flow"][:, 0]
    div = np.zeros(net.n_pores)
    np.add.at(div, net.conns[:, 0], Q)
    np.subtract.at(div, net.conns[:, 1], Q)
    assert np.abs(div).max() < 1e-9 * np.abs(Q).max()


def test_walled_permeameter_matches_periodic_on_square_lattice():
    # cut the periodic wrap: inlet = first column, outlet = last column, sealed sides; each row is a chain of
    # nx-1 throats in series: k = mu g exactly (closed form), the same as the periodic value
    nx, ny = 8, 5
    per = square_lattice(nx, ny, L, W, viscosity=MU)
    keep = np.all(per.shift == 0, axis=1)
    walled = NetworkGraph(pos=per.pos, conns=per.conns[keep], conductance=per.conductance[keep], viscosity=MU)
    col = np.arange(per.n_pores) % nx
    k = walled_permeability(walled, np.where(col == 0)[0], np.where(col == nx - 1)[0],
                            length=(nx - 1) * L, width=ny * L)
    assert k == pytest.approx(lt.square_lattice_permeability(W, L), rel=1e-10)


def test_bad_network_input_names_the_parameter():
    with pytest.raises(ValueError, match="conductance"):
        NetworkGraph(pos=np.zeros((2, 2)), conns=[[0, 1]], conductance=[-1.0], viscosity=MU)
    with pytest.raises(ValueError, match="cell"):
        periodic_permeability(NetworkGraph(pos=np.zeros((2, 2)), conns=[[0, 1]], conductance=[1.0], viscosity=MU))


def test_pore_network_of_periodic_hex_packing_matches_closed_form():
    # the real pore network (grainscale.pore_network: regular triangulation, pore_geometry conductances) of a
    # periodic hexagonal packing with a gap: k = w^3/(12 d), w = gap + w0 (lattice_theory); porosity from pore
    # areas = 1 - pi R^2/((sqrt3/2) d^2). Exact geometry -> round-off tolerance (1e-9)
    from upscaling.permeability import packing_permeability

    r, gap, w0 = 1e-4, 2e-6, 1e-6
    d = 2 * r + gap
    nx, ny = 8, 6
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    pos = np.column_stack([((ix + 0.5 * (iy % 2)) * d).ravel(), (iy * d * np.sqrt(3) / 2).ravel()])
    pos += [0.3 * d, 0.2 * d]
    h = np.diag([nx * d, ny * d * np.sqrt(3) / 2])
    k, det = packing_permeability(pos, np.full(len(pos), r), h, MU, residual_aperture=w0)
    kt = lt.hex_packing_permeability(r, d, w0)
    assert np.allclose(k, kt * np.eye(2), rtol=1e-9, atol=1e-9 * kt)
    assert det["porosity"] == pytest.approx(lt.hex_packing_porosity(r, d), rel=1e-9)
