"""Pore-network geometry: exact area bookkeeping, zero net force of a uniform pressure, throat conductance,
validity checks (grainscale.pore_network / pore_geometry / fluid_forces)."""
import math

import numpy as np
import pytest

from grainscale.fluid_forces import pressure_forces
from grainscale.pore_geometry import PoreGeometry, check_validity, lens_area
from grainscale.pore_network import build_network, hex_lattice, rsa_disks

R = 1e-4


def _geometry(net, pos, rad, box=None, h=None, w0=1e-7):
    geo = PoreGeometry(net, rad, w0=w0, v_floor=0.0)
    geo.update_positions(pos, wallpos=box, h=h, image=None if h is None else np.zeros((len(rad), 2), np.int64))
    geo.update_areas()
    geo.update_conductances(1e-3)
    return geo


def _union_area_in_box(pos, rad, box):
    """Independent reference: area of the grains inside the box, pairwise overlaps and wall overlaps removed
    (brute force over pairs; valid when no three disks share a point)."""
    a = np.pi * (rad ** 2).sum()
    n = len(rad)
    for i in range(n):
        d = np.linalg.norm(pos[i + 1:] - pos[i], axis=1)
        for k in np.nonzero(d < rad[i] + rad[i + 1:])[0]:
            a -= lens_area(d[k], rad[i], rad[i + 1 + k])
        if box is not None:
            for hd in (pos[i, 0] - box[0], box[1] - pos[i, 0], pos[i, 1] - box[2], box[3] - pos[i, 1]):
                if hd < rad[i]:
                    al = math.acos(hd / rad[i])
                    a -= rad[i] ** 2 * (al - math.sin(al) * math.cos(al))
    return a


def _packings():
    box = np.array([0, 40 * R, 0, 30 * R])
    p1, r1 = rsa_disks(160, box, R, seed=3)
    # overlapping grains (radii inflated 4 %) and grains pushed 3 % of a radius into the walls
    p2, r2 = rsa_disks(160, box, R, seed=4, overlap=0.04)
    p2 = p2.copy()
    near = p2[:, 1] - r2 < 0.2 * R
    p2[near, 1] = 0.97 * r2[near]
    ph, rh, bh = hex_lattice(8, 7, R)
    return [("rsa", p1, r1, box), ("overlap", p2, r2, box), ("hex", ph, rh, bh)]


@pytest.mark.parametrize("case", [0, 1, 2])
def test_pore_areas_sum_to_box_minus_grains(case):
    name, pos, rad, box = _packings()[case]
    net = build_network(pos, rad, walls=box)
    geo = _geometry(net, pos, rad, box)
    expected = (box[1] - box[0]) * (box[3] - box[2]) - _union_area_in_box(pos, rad, box)
    # exact up to rounding: sectors sum to pi r^2 around each grain, half lenses added on both sides of an
    # edge, segments beyond a wall cut exactly; 1e-12 relative allows for summation rounding of ~1e3 terms
    assert abs(geo.raw_area_sum - expected) <= 1e-12 * expected, (name, geo.raw_area_sum, expected)


def test_periodic_pore_areas_and_tiling():
    box = np.array([0, 40 * R, 0, 30 * R])
    pos, rad = rsa_disks(160, box, R, seed=5)
    h = np.array([[40 * R, 5 * R], [0.0, 30 * R]])     # a sheared cell
    f = pos @ np.linalg.inv(np.diag([40 * R, 30 * R])).T
    pos = f @ h.T
    net = build_network(pos, rad, cell=h)
    geo = _geometry(net, pos, rad, h=h)
    cell_area = np.linalg.det(h)
    # the folded triangles tile the cell exactly (1e-12: rounding of ~300 triangle areas)
    assert abs(geo.tri_area.sum() - cell_area) <= 1e-12 * cell_area
    # no wall in a periodic cell: pore area = cell - union of grains (the shear made a few overlap: lenses by
    # minimum image), same tolerance
    hinv = np.linalg.inv(h)
    union = np.pi * (rad ** 2).sum()
    for i in range(len(rad)):
        s = (pos[i + 1:] - pos[i]) @ hinv.T
        d = np.linalg.norm((s - np.round(s)) @ h.T, axis=1)
        for k in np.nonzero(d < rad[i] + rad[i + 1:])[0]:
            union -= lens_area(d[k], rad[i], rad[i + 1 + k])
    expected = cell_area - union
    assert abs(geo.raw_area_sum - expected) <= 1e-12 * expected
    # Euler for a torus: pores = 2 * vertices, throats = 3 * vertices (exact counts)
    assert net.n_pores == 2 * len(rad) and net.n_throats == 3 * len(rad)


@pytest.mark.parametrize("case", [0, 1, 2])
def test_uniform_pressure_point_contact_walls(case):
    # default convention: every grain (wall-touching ones too) gets zero net force from a uniform pressure,
    # and each wall exactly p times its length (1e-12: rounding)
    name, pos, rad, box = _packings()[case]
    net = build_network(pos, rad, walls=box)
    geo = _geometry(net, pos, rad, box)
    p0 = 2.5e5
    F = np.zeros((len(rad), 2))
    WF = np.zeros((4, 2))
    pressure_forces(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, net.edge_wall,
                    np.full(net.n_pores, p0), F, WF)
    assert np.abs(F).max() <= 1e-12 * p0 * rad.max()
    W, H = box[1] - box[0], box[3] - box[2]
    expect = np.array([[-H, 0], [H, 0], [0, -W], [0, W]]) * p0
    assert np.abs(WF - expect).max() <= 1e-12 * p0 * max(W, H)


@pytest.mark.parametrize("case", [0, 1, 2])
def test_uniform_pressure_no_net_force_on_interior_grains(case):
    # dry_walls=True: the wall segment under a grain pushed into the wall is dry
    name, pos, rad, box = _packings()[case]
    net = build_network(pos, rad, walls=box)
    geo = _geometry(net, pos, rad, box)
    p0 = 3.7e5
    F = np.zeros((len(rad), 2))
    WF = np.zeros((4, 2))
    pressure_forces(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, net.edge_wall,
                    np.full(net.n_pores, p0), F, WF, True)
    touching_wall = ((pos[:, 0] - rad <= box[0]) | (pos[:, 0] + rad >= box[1]) |
                     (pos[:, 1] - rad <= box[2]) | (pos[:, 1] + rad >= box[3]))
    scale = p0 * rad[:, None]
    # chords of an interior grain close exactly (bit-identical shared edge directions): 1e-12 relative
    # (rounding) to p r, the size of one pore's push
    assert np.all(np.abs(F[~touching_wall]) <= 1e-12 * scale[~touching_wall]), name
    # each wall carries p times its length (dry chords of wall-overlapping grains go through the grains)
    W, H = box[1] - box[0], box[3] - box[2]
    F_tot_x = WF[1, 0] + F[touching_wall, 0][pos[touching_wall, 0] + rad[touching_wall] >= box[1]].sum()
    assert abs(WF[0, 0] + p0 * H) <= 1e-12 * p0 * H
    assert abs(F_tot_x - p0 * H) <= 1e-12 * p0 * H
    # bottom wall with grains pushed into it: wall load + push of those grains towards it = p W exactly
    into = pos[:, 1] - rad < box[2]
    assert abs(-WF[2, 1] - F[into, 1].sum() - p0 * W) <= 1e-10 * p0 * W


def test_periodic_uniform_pressure_zero_force_on_all_grains():
    box = np.array([0, 30 * R, 0, 30 * R])
    pos, rad = rsa_disks(120, box, R, seed=7)
    h = np.diag([30 * R, 30 * R])
    net = build_network(pos, rad, cell=h)
    geo = _geometry(net, pos, rad, h=h)
    F = np.zeros((len(rad), 2))
    pressure_forces(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, net.edge_wall,
                    np.full(net.n_pores, 1e6), F, np.zeros((4, 2)))
    # every grain is interior in a periodic cell: 1e-12 relative to p r (rounding)
    assert np.abs(F).max() <= 1e-12 * 1e6 * R


def test_lens_area_against_closed_form():
    # two equal disks at distance d: 2 r^2 acos(d/2r) - (d/2) sqrt(4 r^2 - d^2) (textbook); rounding only
    r, d = 1.0, 1.3
    ref = 2 * r * r * math.acos(d / (2 * r)) - 0.5 * d * math.sqrt(4 * r * r - d * d)
    assert abs(lens_area(d, r, r) - ref) <= 1e-14
    assert lens_area(2.0001, 1.0, 1.0) == 0.0


def test_single_throat_parallel_plate_conductance():
    # two grains across a known gap in a hexagonal neighbourhood: the throat on their edge has aperture
    # gap + w0 and conductance w^3 / (12 mu L) with L the distance between the two pore centroids
    pos, rad, box = hex_lattice(5, 5, R, gap=0.1 * R)
    net = build_network(pos, rad, walls=box)
    w0 = 2e-7
    geo = _geometry(net, pos, rad, box, w0=w0)
    gv = net.vgrain[net.th_verts]
    i = np.nonzero((gv[:, 0] >= 0) & (gv[:, 1] >= 0))[0][5]
    a, b = gv[i]
    gap = np.linalg.norm(pos[a] - pos[b]) - rad[a] - rad[b]
    c = geo.centroids()
    L = np.linalg.norm(c[net.th_tri[i, 0]] - c[net.th_tri[i, 1]])
    mu = 1e-3
    assert abs(geo.aperture[i] - (gap + w0)) <= 1e-15
    # flux through the throat for dp = 1 kPa against plane Poiseuille q = w^3 dp / (12 mu L) (rounding)
    dp = 1e3
    q_ref = (gap + w0) ** 3 * dp / (12 * mu * L)
    assert abs(geo.cond[i] * dp - q_ref) <= 1e-12 * q_ref


def test_validity_detects_inverted_and_non_delaunay():
    box = np.array([0, 30 * R, 0, 30 * R])
    pos, rad = rsa_disks(100, box, R, seed=9)
    net = build_network(pos, rad, walls=box)
    geo = _geometry(net, pos, rad, box)
    ok, ninv, worst = geo.validity(1e-6)
    # a fresh regular triangulation: no inverted triangle, no violation beyond rounding
    assert ok and ninv == 0 and worst <= 1e-9
    # move a grain across the opposite edge of one of its triangles -> that triangle inverts
    t = int(np.nonzero((net.vgrain[net.tris] >= 0).all(axis=1))[0][0])
    v0, v1, v2 = net.tris[t]
    g = net.vgrain[v0]
    p2 = pos.copy()
    mid = 0.5 * (pos[net.vgrain[v1]] + pos[net.vgrain[v2]])
    p2[g] = mid + 0.2 * (mid - pos[g])
    geo.update_positions(p2, wallpos=box)
    ok, ninv, worst = geo.validity(0.05)
    assert not ok and ninv >= 1


def _tri_set(net, pos):
    """Triangles as sets of vertex identities independent of numbering: grain index, or the rounded position of a
    wall point."""
    out = set()
    for t in net.tris:
        ids = []
        for v in t:
            g = int(net.vgrain[v])
            ids.append(("g", g) if g >= 0 else ("w", int(net.vwall[v]), round(float(net.vwall_s[v]), 12)))
        out.add(frozenset(ids))
    return out


@pytest.mark.parametrize("case", [0, 1, 2])
def test_spatial_sort_renumbers_only(case):
    # spatial_sort=True renumbers pores, throats and vertices (Hilbert order): the triangulation (as sets of
    # grains / wall points), the pore areas and the uniform-pressure balance must be those of the plain build
    # (exact for the sets; areas to 1e-12: summation order; forces: same 1e-12 bars as above)
    name, pos, rad, box = _packings()[case]
    net0 = build_network(pos, rad, walls=box)
    net1 = build_network(pos, rad, walls=box, spatial_sort=True)
    assert _tri_set(net0, pos) == _tri_set(net1, pos), name
    assert net0.n_throats == net1.n_throats
    geo0 = _geometry(net0, pos, rad, box)
    geo1 = _geometry(net1, pos, rad, box)
    assert abs(geo1.raw_area_sum - geo0.raw_area_sum) <= 1e-12 * geo0.raw_area_sum
    assert np.allclose(np.sort(geo1.area), np.sort(geo0.area), rtol=1e-12, atol=0)
    assert np.allclose(np.sort(geo1.cond), np.sort(geo0.cond), rtol=1e-12, atol=0)
    F = np.zeros((len(rad), 2))
    WF = np.zeros((4, 2))
    p0 = 2.5e5
    pressure_forces(net1.tris, net1.tshift, geo1.vpos, geo1.vrad, net1.vgrain, geo1.h, net1.edge_wall,
                    np.full(net1.n_pores, p0), F, WF)
    assert np.abs(F).max() <= 1e-12 * p0 * rad.max()
    # locality: consecutive pores are neighbours in space.  Hilbert order on ~300 pores: the mean step between
    # consecutive centroids is about one pore size (~R); Qhull's order jumps across the box (~10 R here)
    c = geo1.centroids()
    step = np.linalg.norm(np.diff(c, axis=0), axis=1).mean()
    assert step <= 2.5 * R, step


def test_spatial_sort_periodic_same_tiling():
    box = np.array([0, 30 * R, 0, 30 * R])
    pos, rad = rsa_disks(120, box, R, seed=7)
    h = np.diag([30 * R, 30 * R])
    net = build_network(pos, rad, cell=h, spatial_sort=True)
    geo = _geometry(net, pos, rad, h=h)
    # same checks as the plain periodic build: exact tiling (1e-12) and zero force of a uniform pressure
    assert abs(geo.tri_area.sum() - 900 * R * R) <= 1e-12 * 900 * R * R
    assert net.n_pores == 2 * len(rad) and net.n_throats == 3 * len(rad)
    F = np.zeros((len(rad), 2))
    pressure_forces(net.tris, net.tshift, geo.vpos, geo.vrad, net.vgrain, geo.h, net.edge_wall,
                    np.full(net.n_pores, 1e6), F, np.zeros((4, 2)))
    assert np.abs(F).max() <= 1e-12 * 1e6 * R
