r"""Steady Darcy flow on a pore network -> the 2x2 permeability tensor.

A network is pores (centres ``x_i``) joined by throats ``t = (a, b)`` with conductances ``g_t`` (per unit thickness,
m^3/(Pa s) per m: ``Q_t = g_t (p_a - p_b)``, the volume flow from a to b per unit thickness) and, in a periodic
cell ``h`` (columns = cell vectors), an integer image shift ``s_t`` so that the throat runs from ``x_a`` to
``x_b + h s_t`` (branch ``l_t = x_b + h s_t - x_a``).

Periodic cell (the RVE way; no inlet or outlet faces): a mean pressure gradient ``G`` is imposed by writing
``p_i = G . x_i + q_i`` with ``q`` periodic.  Mass balance in every pore,
``sum_t (+-) g_t (q_a - q_b - G . l_t) = 0``, is the graph-Laplacian system

    L q = B G,        B_i = sum_{t: a=i} g_t l_t - sum_{t: b=i} g_t l_t,

singular by constants on each connected cluster (one pore per cluster is pinned).  The mean (Darcy) flux is
``u = (1/A) sum_t Q_t l_t`` (Hill's lemma for the network; A = det h) and ``k`` follows from ``u = -(k/mu) G`` for
``G = e_x`` and ``e_y``:

    k = (mu/A) [ sum_t g_t l_t l_t^T - B^T L^+ B ],

a Schur complement: symmetric positive semi-definite by construction, and below the affine bound
``(mu/A) sum_t g_t l_t l_t^T`` (:func:`upscaling.lattice_theory.affine_network_permeability`).  The measured
``k`` is reported with its asymmetry ``|k - k^T| / |k|`` (round-off only) and symmetrised.

Walled sample (comparison, as in a lab permeameter): pressure ``dp`` on the inlet pores, 0 on the outlet pores,
sealed sides; ``k = mu Q L / (W dp)`` with Q the steady flow through the sample, L its length along the flow and
W its width.

The conductance law is the network's (EQUATIONS.md: parallel plates ``w^3/(12 mu L)``); closed forms for regular
lattices are in :mod:`upscaling.lattice_theory`.  Lattice builders here make the test networks.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components

log = logging.getLogger(__name__)

__all__ = ["NetworkGraph", "periodic_permeability", "walled_permeability", "dirichlet_flow",
           "square_lattice", "triangular_lattice", "honeycomb_lattice", "from_pore_network", "network_from_packing",
           "packing_permeability", "walled_packing_permeability"]


@dataclass
class NetworkGraph:
    """A pore network as plain arrays (what the permeability solver needs and nothing else).

    pos (Np, 2) m; conns (Nt, 2) int pore indices; conductance (Nt,) m^3/(Pa s) per m (as computed with
    ``viscosity``); shift (Nt, 2) int image of pore b (zeros when not periodic); cell (2, 2) m or None;
    pore_volume (Np,) m^2 per unit thickness (optional, for porosity); viscosity Pa s used for ``conductance``.
    """
    pos: np.ndarray
    conns: np.ndarray
    conductance: np.ndarray
    viscosity: float
    shift: np.ndarray | None = None
    cell: np.ndarray | None = None
    pore_volume: np.ndarray | None = None

    def __post_init__(self):
        self.pos = np.ascontiguousarray(self.pos, dtype=np.float64).reshape(-1, 2)
        self.conns = np.ascontiguousarray(self.conns, dtype=np.int64).reshape(-1, 2)
        self.conductance = np.ascontiguousarray(self.conductance, dtype=np.float64).reshape(-1)
        nt = len(self.conns)
        if self.shift is None:
            self.shift = np.zeros((nt, 2), dtype=np.int64)
        self.shift = np.ascontiguousarray(self.shift, dtype=np.int64).reshape(-1, 2)
        if len(self.conductance) != nt or len(self.shift) != nt:
            raise ValueError(f"conns has {nt} throats, conductance {len(self.conductance)}, shift {len(self.shift)};"
                             f" expected equal lengths")
        if nt and (self.conns.min() < 0 or self.conns.max() >= len(self.pos)):
            raise ValueError(f"conns index range [{self.conns.min()}, {self.conns.max()}]; expected within "
                             f"[0, {len(self.pos) - 1}] (pore indices)")
        if np.any(~np.isfinite(self.conductance)) or np.any(self.conductance < 0):
            raise ValueError(f"conductance min {self.conductance.min() if nt else 0}; expected finite values >= 0 "
                             f"m^3/(Pa s)")
        if not (self.viscosity > 0):
            raise ValueError(f"viscosity = {self.viscosity} Pa s; expected > 0 Pa s")
        if self.cell is not None:
            self.cell = np.asarray(self.cell, dtype=np.float64).reshape(2, 2)
            if not np.linalg.det(self.cell) > 0:
                raise ValueError(f"cell = {self.cell.tolist()} m; expected a positive determinant")

    @property
    def n_pores(self) -> int:
        return len(self.pos)

    @property
    def area(self) -> float:
        if self.cell is None:
            lo, hi = self.pos.min(axis=0), self.pos.max(axis=0)
            return float(np.prod(hi - lo))
        return float(np.linalg.det(self.cell))

    def branch(self) -> np.ndarray:
        """Throat branch vectors ``x_b + h s - x_a`` (Nt, 2)."""
        a, b = self.conns[:, 0], self.conns[:, 1]
        l = self.pos[b] - self.pos[a]
        if self.cell is not None:
            l = l + self.shift @ self.cell.T
        return l

    def laplacian(self) -> sp.csr_matrix:
        a, b = self.conns[:, 0], self.conns[:, 1]
        g = self.conductance
        n = self.n_pores
        rows = np.concatenate([a, b, a, b])
        cols = np.concatenate([a, b, b, a])
        vals = np.concatenate([g, g, -g, -g])
        return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


def _pinned_solve(L: sp.csr_matrix, rhs: np.ndarray, conns: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Solve the singular Laplacian system, pinning one pore per connected cluster (q = 0 there)."""
    n = L.shape[0]
    live = g > 0
    adj = sp.csr_matrix((np.ones(int(live.sum())), (conns[live, 0], conns[live, 1])), shape=(n, n))
    ncomp, labels = connected_components(adj, directed=False)
    _, first = np.unique(labels, return_index=True)
    free = np.ones(n, dtype=bool)
    free[first] = False
    q = np.zeros_like(rhs)
    if free.any():
        Lff = L[free][:, free].tocsc()
        lu = spla.splu(Lff)
        q[free] = lu.solve(np.ascontiguousarray(rhs[free]))
    return q


def periodic_permeability(net: NetworkGraph, return_details: bool = False):
    """The 2x2 permeability (m^2) of a periodic network (see the module docstring).

    With ``return_details`` also a dict: ``flux`` (2, 2) mean fluxes (column j for ``G = e_j``, m/s per Pa/m),
    ``pressure`` (Np, 2) periodic parts, ``throat_flow`` (Nt, 2), ``asymmetry``, ``affine`` (the upper bound).
    """
    if net.cell is None:
        raise ValueError("periodic_permeability needs net.cell (the periodic cell, m); got None")
    l = net.branch()
    g = net.conductance
    a, b = net.conns[:, 0], net.conns[:, 1]
    n = net.n_pores
    gl = g[:, None] * l
    B = np.zeros((n, 2))
    np.add.at(B, a, gl)
    np.subtract.at(B, b, gl)
    L = net.laplacian()
    q = _pinned_solve(L, B, net.conns, g)            # columns: G = e_x, e_y
    # Q_t = g (q_a - q_b - G.l) for each G
    Q = g[:, None] * (q[a] - q[b] - l)                 # (Nt, 2): G = e_j -> -l_j term
    A = net.area
    flux = np.einsum("tk,tj->kj", l, Q) / A              # flux[:, j] = mean u for G = e_j
    k = -net.viscosity * flux
    nrm = np.linalg.norm(k)
    asym = float(np.linalg.norm(k - k.T) / nrm) if nrm > 0 else 0.0
    if asym > 1e-8:
        log.warning("periodic permeability asymmetric by %.2e relative (expected round-off only)", asym)
    ksym = 0.5 * (k + k.T)
    if not return_details:
        return ksym
    affine = net.viscosity / A * np.einsum("t,ti,tj->ij", g, l, l)
    return ksym, {"flux": flux, "pressure": q, "throat_flow": Q, "asymmetry": asym, "affine": affine,
                  "raw": k}


def dirichlet_flow(net: NetworkGraph, fixed: np.ndarray, values: np.ndarray):
    """Steady pressures with ``p[fixed] = values`` and sealed elsewhere; returns (p (Np,), Q_t (Nt,)).

    Shifts are ignored (a walled, non-periodic network).  Pores not connected to a fixed pore get p = NaN.
    """
    fixed = np.asarray(fixed, dtype=np.int64)
    values = np.broadcast_to(np.asarray(values, dtype=np.float64), fixed.shape)
    n = net.n_pores
    if fixed.size == 0:
        raise ValueError("dirichlet_flow needs at least one fixed pore; got none")
    L = net.laplacian().tocsr()
    is_fixed = np.zeros(n, dtype=bool)
    is_fixed[fixed] = True
    p = np.full(n, np.nan)
    p[fixed] = values
    # pores in clusters without a fixed pore are undetermined: leave them out
    live = net.conductance > 0
    adj = sp.csr_matrix((np.ones(int(live.sum())), (net.conns[live, 0], net.conns[live, 1])), shape=(n, n))
    _, labels = connected_components(adj, directed=False)
    good = np.isin(labels, np.unique(labels[fixed]))
    free = good & ~is_fixed
    if free.any():
        Lff = L[free][:, free].tocsc()
        rhs = -L[free][:, is_fixed] @ p[is_fixed]
        p[free] = spla.splu(Lff).solve(np.ascontiguousarray(rhs))
    a, b = net.conns[:, 0], net.conns[:, 1]
    Q = net.conductance * (np.nan_to_num(p[a]) - np.nan_to_num(p[b]))
    return p, Q


def walled_permeability(net: NetworkGraph, inlet, outlet, length: float, width: float,
                        pressure_drop: float = 1.0) -> float:
    """``k = mu Q L / (W dp)`` (m^2) from a permeameter test on a walled network.

    inlet, outlet: pore indices held at ``dp`` and 0 (Pa); length: distance between the inlet and outlet faces
    along the flow (m); width: the sample width across the flow (m).
    """
    for name, v, unit in (("length", length, "m"), ("width", width, "m"), ("pressure_drop", pressure_drop, "Pa")):
        if not (v > 0):
            raise ValueError(f"{name} = {v} {unit}; expected > 0 {unit}")
    inlet = np.asarray(inlet, dtype=np.int64)
    outlet = np.asarray(outlet, dtype=np.int64)
    if np.intersect1d(inlet, outlet).size:
        raise ValueError("inlet and outlet pores overlap; expected disjoint sets of pore indices")
    fixed = np.concatenate([inlet, outlet])
    vals = np.concatenate([np.full(inlet.size, pressure_drop), np.zeros(outlet.size)])
    p, Q = dirichlet_flow(net, fixed, vals)
    is_in = np.zeros(net.n_pores, dtype=bool)
    is_in[inlet] = True
    a, b = net.conns[:, 0], net.conns[:, 1]
    # flow leaving the inlet set
    out_of_inlet = float(Q[is_in[a] & ~is_in[b]].sum() - Q[is_in[b] & ~is_in[a]].sum())
    return net.viscosity * out_of_inlet * length / (width * pressure_drop)


# -- regular test networks ----------------------------------------------------------------------------------------
def _periodic_lattice(basis: np.ndarray, sites: np.ndarray, bonds, nx: int, ny: int, cond, viscosity,
                      rotation: float = 0.0) -> NetworkGraph:
    """Periodic lattice: ``basis`` (2,2) columns = primitive vectors, ``sites`` (ns, 2) fractional coordinates,
    ``bonds`` list of (site_a, site_b, (di, dj)) neighbour cell offsets, conductance ``cond(bond_index)``."""
    if nx < 1 or ny < 1:
        raise ValueError(f"lattice size {nx} x {ny}; expected at least 1 x 1 cells")
    R = np.array([[math.cos(rotation), -math.sin(rotation)], [math.sin(rotation), math.cos(rotation)]])
    basis = R @ basis
    ns = len(sites)
    idx = lambda i, j, s: ((j % ny) * nx + (i % nx)) * ns + s  # noqa: E731
    pos, conns, shift, g = [], [], [], []
    for j in range(ny):
        for i in range(nx):
            for s in range(ns):
                pos.append(basis @ (np.array([i, j]) + sites[s]))
    for j in range(ny):
        for i in range(nx):
            for bi, (sa, sb, (di, dj)) in enumerate(bonds):
                ii, jj = i + di, j + dj
                conns.append((idx(i, j, sa), idx(ii, jj, sb)))
                shift.append((ii // nx, jj // ny))
                g.append(cond(bi))
    cell = basis @ np.diag([nx, ny])
    return NetworkGraph(pos=np.array(pos), conns=np.array(conns), conductance=np.array(g, dtype=float),
                        viscosity=viscosity, shift=np.array(shift), cell=cell)


def square_lattice(nx: int, ny: int, spacing: float, aperture_x: float, aperture_y: float | None = None,
                   viscosity: float = 1e-3, rotation: float = 0.0) -> NetworkGraph:
    """Periodic square network of parallel-plate throats (x-throats and y-throats may differ: a layered,
    anisotropic medium with ``k_xx = w_x^3/(12 L)``, ``k_yy = w_y^3/(12 L)``), optionally rotated (rad)."""
    wy = aperture_x if aperture_y is None else aperture_y
    gx = aperture_x ** 3 / (12 * viscosity * spacing)
    gy = wy ** 3 / (12 * viscosity * spacing)
    return _periodic_lattice(spacing * np.eye(2), np.zeros((1, 2)), [(0, 0, (1, 0)), (0, 0, (0, 1))], nx, ny,
                             lambda b: gx if b == 0 else gy, viscosity, rotation)


def triangular_lattice(nx: int, ny: int, spacing: float, aperture: float, viscosity: float = 1e-3) -> NetworkGraph:
    """Periodic triangular network (6 neighbours) of parallel-plate throats of one aperture."""
    basis = spacing * np.array([[1.0, 0.5], [0.0, math.sqrt(3) / 2]])
    g = aperture ** 3 / (12 * viscosity * spacing)
    return _periodic_lattice(basis, np.zeros((1, 2)), [(0, 0, (1, 0)), (0, 0, (0, 1)), (0, 0, (-1, 1))], nx, ny,
                             lambda b: g, viscosity)


def honeycomb_lattice(nx: int, ny: int, grain_spacing: float, aperture: float,
                      viscosity: float = 1e-3) -> NetworkGraph:
    """The pore network of a hexagonal packing with grain spacing d: pores at the triangle centres (a honeycomb,
    throat length ``d/sqrt(3)``), one throat per grain pair of aperture ``aperture``."""
    d = grain_spacing
    basis = d * np.array([[1.0, 0.5], [0.0, math.sqrt(3) / 2]])
    sites = np.array([[1 / 3, 1 / 3], [2 / 3, 2 / 3]])      # centroids of the up and down triangles
    Lt = d / math.sqrt(3)
    g = aperture ** 3 / (12 * viscosity * Lt)
    # up triangle (0) of cell (i,j) touches down triangles (1) of cells (i,j), (i-1,j), (i,j-1)
    bonds = [(0, 1, (0, 0)), (0, 1, (-1, 0)), (0, 1, (0, -1))]
    return _periodic_lattice(basis, sites, bonds, nx, ny, lambda b: g, viscosity)


def from_pore_network(network, viscosity: float | None = None) -> NetworkGraph:
    """Adapt a ``grainscale.pore_network`` network object to a :class:`NetworkGraph`.

    Reads what the network exposes under the usual names (pore centres, throat pore pairs, conductances, image
    shifts, periodic cell, pore volumes); see :mod:`grainscale.pore_network`.
    """
    def pick(*names, required=True):
        for nm in names:
            if hasattr(network, nm):
                v = getattr(network, nm)
                return v() if callable(v) and not isinstance(v, np.ndarray) else v
        if required:
            raise AttributeError(f"pore network {type(network).__name__} has none of {names}")
        return None

    pos = pick("pore_pos", "pore_centres", "pore_centers", "centres", "pore_xy")
    conns = pick("throat_conns", "throat_pores", "conns", "throats")
    g = pick("conductance", "throat_conductance", "conductances")
    shift = pick("throat_shift", "shift", "throat_image", required=False)
    cell = pick("cell_h", "cell", "h", required=False)
    vol = pick("pore_volume", "pore_area", "volume", required=False)
    mu = viscosity if viscosity is not None else pick("viscosity", required=False)
    if mu is None:
        raise ValueError("viscosity is None; expected the fluid viscosity (Pa s) the conductances were made with")
    return NetworkGraph(pos=pos, conns=conns, conductance=g, viscosity=float(mu), shift=shift,
                        cell=None if cell is None else np.asarray(getattr(cell, "h", cell)), pore_volume=vol)


def network_from_packing(pos, radius, cell, viscosity: float, residual_aperture: float = 0.0,
                         network=None) -> NetworkGraph:
    """The pore network of a periodic packing (``grainscale.pore_network``) as a :class:`NetworkGraph`.

    Pores are the triangles of the regular triangulation, at their centroids; throats carry the parallel-plate
    conductance of ``grainscale.pore_geometry`` (aperture = gap + ``residual_aperture``, length = centroid
    distance), with the centroid-to-centroid image shift ``th_shift``; pore areas give the porosity.
    ``cell`` is a ``PeriodicCell`` or its (2, 2) matrix h (m).  A prebuilt ``network`` may be passed.
    """
    from grainscale.pore_geometry import PoreGeometry
    from grainscale.pore_network import build_network

    pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 2)
    radius = np.ascontiguousarray(radius, dtype=np.float64).reshape(-1)
    h = np.asarray(getattr(cell, "h", cell), dtype=np.float64).reshape(2, 2)
    if not (residual_aperture >= 0):
        raise ValueError(f"residual_aperture = {residual_aperture} m; expected >= 0 m")
    net = build_network(pos, radius, cell=h) if network is None else network
    if not net.periodic:
        raise ValueError("network_from_packing: expected a periodic pore network (cell = h)")
    geo = PoreGeometry(net, radius, float(residual_aperture), v_floor=0.0)
    geo.update_positions(pos, h=h, image=np.zeros((len(pos), 2), dtype=np.int64))
    geo.update_areas()
    geo.update_conductances(float(viscosity))
    # centroids in absolute coordinates: vertex positions plus their images; the throat's image shift th_shift
    # takes pore 1's centroid into pore 0's frame
    cen = geo.centroids()
    return NetworkGraph(pos=cen, conns=net.th_tri, conductance=geo.cond.copy(), viscosity=float(viscosity),
                        shift=net.th_shift, cell=h, pore_volume=geo.area.copy())


def packing_permeability(pos, radius, cell, viscosity: float = 1e-3, residual_aperture: float = 0.0,
                         network=None) -> tuple[np.ndarray, dict]:
    """Permeability tensor (m^2) of a periodic packing and details (porosity from pore areas, asymmetry, the
    affine bound, the network graph)."""
    graph = network_from_packing(pos, radius, cell, viscosity, residual_aperture, network)
    k, det = periodic_permeability(graph, return_details=True)
    det["porosity"] = float(graph.pore_volume.sum() / graph.area)
    det["graph"] = graph
    return k, det


def walled_packing_permeability(pos, radius, box, viscosity: float = 1e-3, residual_aperture: float = 0.0,
                                direction: str = "x") -> float:
    """Permeameter comparison on a walled sample: ``k`` (m^2) along ``direction`` ("x" or "y").

    The pore network of the box (``grainscale.pore_network`` with wall points), the pores on the inlet wall
    (x_min or y_min) held at dp, those on the outlet wall at 0, the two other walls sealed;
    ``k = mu Q L / (W dp)`` with L, W the box length along and across the flow.  The inlet and outlet pores lie
    about half a pore inside the walls, so on a finite sample this estimate is biased high by roughly a pore
    size over L, besides the walls' own effect on the packing next to them.
    """
    from grainscale.pore_geometry import PoreGeometry
    from grainscale.pore_network import build_network

    if direction not in ("x", "y"):
        raise ValueError(f"direction = {direction!r}; expected 'x' or 'y'")
    box = np.asarray(getattr(box, "pos", box), dtype=np.float64).reshape(4)
    radius = np.ascontiguousarray(radius, dtype=np.float64).reshape(-1)
    net = build_network(pos, radius, walls=box)
    geo = PoreGeometry(net, radius, float(residual_aperture), v_floor=0.0)
    geo.update_positions(np.ascontiguousarray(pos, dtype=np.float64), wallpos=box)
    geo.update_areas()
    geo.update_conductances(float(viscosity))
    graph = NetworkGraph(pos=geo.centroids(), conns=net.th_tri, conductance=geo.cond.copy(),
                         viscosity=float(viscosity), pore_volume=geo.area.copy())
    w_in, w_out = (0, 1) if direction == "x" else (2, 3)
    inlet, outlet = net.wall_pores(w_in), net.wall_pores(w_out)
    both = np.intersect1d(inlet, outlet)
    if both.size:
        raise ValueError(f"the sample is too thin along {direction}: {both.size} pores touch both the inlet and the "
                         f"outlet wall; expected a box several grains long")
    Lx, Ly = box[1] - box[0], box[3] - box[2]
    length, width = (Lx, Ly) if direction == "x" else (Ly, Lx)
    return walled_permeability(graph, inlet, outlet, length=length, width=width)
