"""Wrap detection (union-find with periodic offsets) on tiny periodic lattices, checked by hand and against a
plain BFS that assigns periodic images (grainscale.drainage.reference.clusters_bfs)."""
import numpy as np
import pytest

from grainscale.drainage.lattice import lattice_network
from grainscale.drainage.reference import clusters_bfs
from grainscale.drainage.stepped import stepped_drainage
from grainscale.drainage.unionfind import wrapping_clusters


def _pid(shape, *ij):
    return int(np.ravel_multi_index(ij, shape))


def _throat(net, a, b):
    c = net.throat_conns
    hit = np.flatnonzero(((c[:, 0] == a) & (c[:, 1] == b)) | ((c[:, 0] == b) & (c[:, 1] == a)))
    return hit


def test_row_wraps_only_with_its_boundary_throat():
    # Hand case: on a 3x3 periodic lattice the row y = 0 is a ring around x only with the throat (2,0)-(0,0)
    # that carries shift (+1, 0); a 2x2 block is a cycle of net shift 0 and does not wrap.
    shape = (3, 3)
    net = lattice_network(shape, seed=0, periodic=True)
    row = [_pid(shape, i, 0) for i in range(3)]
    member = np.zeros(9, dtype=bool)
    member[row] = True
    root, wraps = wrapping_clusters(9, net.throat_conns, net.throat_shift, member)
    assert wraps[row].all() and len(set(root[row])) == 1
    wrap_t = _throat(net, row[2], row[0])
    keep = np.ones(net.n_throats, dtype=bool)
    keep[wrap_t] = False
    root, wraps = wrapping_clusters(9, net.throat_conns[keep], net.throat_shift[keep], member)
    assert not wraps[row].any() and len(set(root[row])) == 1
    block = [_pid(shape, 0, 0), _pid(shape, 1, 0), _pid(shape, 0, 1), _pid(shape, 1, 1)]
    member = np.zeros(9, dtype=bool)
    member[block] = True
    _, wraps = wrapping_clusters(9, net.throat_conns, net.throat_shift, member)
    assert not wraps.any()


def test_diagonal_staircase_wraps():
    # Hand case: the staircase (0,0)-(1,0)-(1,1)-(2,1)-(2,2)-(0,2)->(0,0) closes through the x- and the y-boundary:
    # net shift (1, 1) != 0, so it wraps although it wraps neither row nor column alone.
    shape = (3, 3)
    net = lattice_network(shape, seed=0, periodic=True)
    path = [(0, 0), (1, 0), (1, 1), (2, 1), (2, 2), (0, 2)]
    ids = [_pid(shape, *p) for p in path]
    sel = np.zeros(net.n_throats, dtype=bool)
    for a, b in zip(ids, ids[1:] + ids[:1]):
        sel[_throat(net, a, b)] = True
    assert sel.sum() == 6
    member = np.zeros(9, dtype=bool)
    member[ids] = True
    _, wraps = wrapping_clusters(9, net.throat_conns[sel], net.throat_shift[sel], member)
    assert wraps[ids].all()
    # the open chain (drop one throat) does not
    sel[_throat(net, ids[-1], ids[0])] = False
    _, wraps = wrapping_clusters(9, net.throat_conns[sel], net.throat_shift[sel], member)
    assert not wraps.any()


def test_two_pore_axis_wraps():
    # Hand case: 2 pores along a periodic axis are joined twice (shift 0 and shift 1): a wrapping cycle.
    net = lattice_network((2, 2), seed=0, periodic=True)
    assert net.n_throats == 8
    member = np.zeros(4, dtype=bool)
    member[[0, 2]] = True          # pores (0,0) and (1,0): two x-throats between them
    _, wraps = wrapping_clusters(4, net.throat_conns, net.throat_shift, member)
    assert wraps[[0, 2]].all()


@pytest.mark.parametrize("shape", [(4, 4), (3, 3, 3), (5, 3)])
def test_wrap_matches_bfs_on_random_subsets(shape):
    # Independent check: the BFS-with-images reference labels the same clusters and the same wrapping ones.
    net = lattice_network(shape, seed=1, periodic=True)
    rng = np.random.default_rng(7)
    for p in (0.3, 0.5, 0.6, 0.75):
        for _ in range(10):
            member = rng.random(net.n_pores) < p
            root, wraps = wrapping_clusters(net.n_pores, net.throat_conns, net.throat_shift, member)
            for pores, w in clusters_bfs(net, member):
                assert len(set(root[pores])) == 1
                assert np.all(wraps[pores] == w)
            assert np.all(root[~member] == -1)


def test_wrap_access_opens_a_ring_only():
    # Hand case for stepped access "from infinity": on a 3x3 periodic lattice give the row y = 0 (its three
    # x-throats, one across the boundary) entry pressure 100 Pa and all others 1000 Pa.  At 500 Pa that ring
    # wraps and is invaded (3 of 9 equal-volume pores: Sw = 6/9); at 50 Pa nothing is; at 2000 Pa all is.
    shape = (3, 3)
    net = lattice_network(shape, seed=0, periodic=True)
    net.pore_volume[:] = 1.0
    pc = np.full(net.n_throats, 1000.0)
    row = [_pid(shape, i, 0) for i in range(3)]
    for a, b in ((0, 1), (1, 2), (2, 0)):
        pc[_throat(net, row[a], row[b])] = 100.0
    res = stepped_drainage(net, [50.0, 500.0, 2000.0], pc, access="wrap", trapping="none")
    np.testing.assert_allclose(res.wetting_saturation, [1.0, 6 / 9, 0.0], atol=1e-15)
    # the same ring without its boundary throat is a chain: never accessible at 500 Pa
    pc[_throat(net, row[2], row[0])] = 1000.0
    res = stepped_drainage(net, [500.0], pc, access="wrap", trapping="none")
    assert res.wetting_saturation[0] == 1.0


@pytest.mark.parametrize("per", [False, True])
def test_bucketed_and_csr_backward_sweeps_agree(per):
    # Two implementations of the reverse-time sweep (pore adjacency vs throats bucketed by the endpoint added
    # last) must give identical disconnection keys, ties included (keys rounded to force equal values).
    from grainscale.drainage.network import adjacency
    from grainscale.drainage.unionfind import backward_sweep, backward_sweep_buckets

    net = lattice_network((9, 8, 7), seed=2, periodic=per)
    rng = np.random.default_rng(5)
    key = np.round(rng.random(net.n_pores) * 50).astype(float)
    key[rng.random(net.n_pores) < 0.05] = -np.inf
    key[rng.random(net.n_pores) < 0.05] = np.inf
    order = np.argsort(key, kind="stable").astype(np.int32)
    conns = np.ascontiguousarray(net.throat_conns)
    shifts = net.throat_shift if per else np.zeros((1, 1), dtype=np.int64)
    target = np.zeros(net.n_pores, bool) if per else net.outlet
    a = np.empty(net.n_pores)
    b = np.empty(net.n_pores)
    indptr, nbr, thr = adjacency(conns, net.n_pores)
    backward_sweep(order, key, indptr, nbr, thr, conns, shifts, target, per, a)
    backward_sweep_buckets(order, key, conns, shifts, target, per, b)
    np.testing.assert_array_equal(a, b)
    assert np.all(a <= np.where(np.isneginf(key), np.inf, key))    # pd <= own key (a maximin over paths)
