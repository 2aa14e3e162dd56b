"""Tagged meshes for the Biot solver: built-in generators and gmsh/meshio import.

A :class:`TaggedMesh` holds a scikit-fem P1-geometry mesh (``MeshTri`` in 2D, ``MeshTet`` in 3D), named regions
(element index arrays, for per-region materials) and named boundaries (facet index arrays, for boundary
conditions).  Generators:

- :func:`column` — rectangle [0, width] x [0, height], tags bottom/top/left/right; ``grading`` > 1 refines towards
  the top (the drained face of a Terzaghi column): top element height = bottom element height / grading.
- :func:`mandel_slab` — quarter of Mandel's slab [0, a] x [0, b] (symmetry on left/bottom, drained "right",
  plate "top").
- :func:`layered_bed` — stacked layers (bottom up), regions layer0 (bottom), layer1, ...
- :func:`box3d` — tetrahedral box, tags left/right (x), front/back (y), bottom/top (z).
- :func:`from_meshio` — a gmsh .msh (or any meshio mesh): physical groups of cells -> regions, of facets ->
  boundaries.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import skfem

from continuum.errors import MeshError

log = logging.getLogger(__name__)

__all__ = ["TaggedMesh", "column", "mandel_slab", "layered_bed", "box3d", "rectangle", "from_meshio"]


@dataclass
class TaggedMesh:
    mesh: skfem.Mesh
    regions: dict = field(default_factory=dict)
    boundaries: dict = field(default_factory=dict)

    def __post_init__(self):
        if not self.regions:
            self.regions = {"all": np.arange(self.mesh.nelements)}
        self.regions = {k: np.asarray(v, dtype=np.int64) for k, v in self.regions.items()}
        self.boundaries = {k: np.asarray(v, dtype=np.int64) for k, v in self.boundaries.items()}

    @property
    def dim(self) -> int:
        return int(self.mesh.dim())

    @property
    def points(self) -> np.ndarray:
        """Vertex coordinates (np, dim)."""
        return self.mesh.p.T.copy()

    def element_sizes(self) -> np.ndarray:
        """Element size h across the element: 2D sqrt(2) * (smallest altitude) = the leg of a right isosceles
        triangle (so elongated elements count by their thin direction); 3D (6 sqrt(2) volume)^(1/3)."""
        p, t = self.mesh.p, self.mesh.t
        if self.dim == 2:
            a = p[:, t[1]] - p[:, t[0]]
            b = p[:, t[2]] - p[:, t[0]]
            area = 0.5 * np.abs(a[0] * b[1] - a[1] * b[0])
            lmax = np.max([np.linalg.norm(p[:, t[i]] - p[:, t[j]], axis=0) for i, j in ((0, 1), (1, 2), (2, 0))],
                          axis=0)
            return np.sqrt(2.0) * 2.0 * area / lmax
        a, b, c = (p[:, t[i]] - p[:, t[0]] for i in (1, 2, 3))
        vol = np.abs(np.einsum("ij,ij->j", a, np.cross(b, c, axis=0))) / 6.0
        return (6.0 * np.sqrt(2.0) * vol) ** (1.0 / 3.0)

    def facets_elements(self, tag) -> np.ndarray:
        """Elements adjacent to the facets of a boundary tag."""
        f2t = self.mesh.f2t[:, self.boundaries[tag]]
        e = f2t.ravel()
        return np.unique(e[e >= 0])


def _tags_by_plane(mesh, planes: dict) -> dict:
    out = {}
    mid = mesh.p[:, mesh.facets].mean(axis=1)
    bf = mesh.boundary_facets()
    for name, (axis, value) in planes.items():
        scale = max(np.ptp(mesh.p[axis]), 1e-300)
        sel = bf[np.abs(mid[axis, bf] - value) <= 1e-9 * scale]
        out[name] = sel
    return out


def _graded(n, length, grading):
    """n cells over [0, length] whose sizes shrink geometrically by the factor ``grading`` from 0 to length."""
    if n < 1:
        raise MeshError(f"number of cells = {n!r}: expected an integer >= 1")
    if grading is None or abs(grading - 1.0) < 1e-12:
        return np.linspace(0.0, length, n + 1)
    if grading <= 0:
        raise MeshError(f"grading = {grading!r}: expected > 0 (ratio first cell / last cell)")
    r = (1.0 / grading) ** (1.0 / max(n - 1, 1))
    sizes = r ** np.arange(n)
    x = np.concatenate([[0.0], np.cumsum(sizes)])
    return x * (length / x[-1])


def rectangle(x, y, regions=None) -> TaggedMesh:
    """Structured triangle mesh on the tensor grid x (nx+1) by y (ny+1); tags bottom/top/left/right."""
    m = skfem.MeshTri.init_tensor(np.asarray(x, float), np.asarray(y, float))
    b = _tags_by_plane(m, {"bottom": (1, y[0]), "top": (1, y[-1]), "left": (0, x[0]), "right": (0, x[-1])})
    return TaggedMesh(m, regions or {}, b)


def column(height, width=None, nx=2, ny=40, grading=None) -> TaggedMesh:
    """Terzaghi column [0, width] x [0, height] (z = y up); ``grading`` refines towards the top."""
    for name, v in (("height", height), ("width", width if width is not None else 1.0)):
        if not float(v) > 0:
            raise MeshError(f"{name} = {v!r}: expected > 0 m")
    width = float(height) / 10.0 if width is None else float(width)
    return rectangle(np.linspace(0.0, width, int(nx) + 1), _graded(int(ny), float(height), grading))


def mandel_slab(a, b, nx=40, ny=4, grading=None) -> TaggedMesh:
    """Quarter of Mandel's slab [0, a] x [0, b]: left (x=0) and bottom (y=0) are symmetry planes, right (x=a)
    is the drained free side, top (y=b) the rigid plate; ``grading`` refines towards the drained side."""
    if not (float(a) > 0 and float(b) > 0):
        raise MeshError(f"mandel_slab: a = {a!r}, b = {b!r}: expected > 0 m")
    return rectangle(_graded(int(nx), float(a), grading), np.linspace(0.0, float(b), int(ny) + 1))


def layered_bed(width, thicknesses, nx=20, ny_per_layer=8) -> TaggedMesh:
    """Layers stacked from the bottom (y = 0) up; regions layer0 (bottom), layer1, ...; boundaries
    bottom/top/left/right and interfaces ``interface0`` (between layer0 and layer1), ..."""
    th = [float(h) for h in thicknesses]
    if not th or any(not h > 0 for h in th):
        raise MeshError(f"thicknesses = {thicknesses!r}: expected a non-empty list of positive thicknesses (m)")
    nys = [int(ny_per_layer)] * len(th) if np.isscalar(ny_per_layer) else [int(n) for n in ny_per_layer]
    ys = [np.zeros(1)]
    y0 = 0.0
    for h, n in zip(th, nys):
        ys.append(y0 + np.linspace(0.0, h, n + 1)[1:])
        y0 += h
    y = np.concatenate(ys)
    tm = rectangle(np.linspace(0.0, float(width), int(nx) + 1), y)
    m = tm.mesh
    yc = m.p[1, m.t].mean(axis=0)
    edges = np.concatenate([[0.0], np.cumsum(th)])
    lay = np.clip(np.searchsorted(edges, yc) - 1, 0, len(th) - 1)
    tm.regions = {f"layer{i}": np.nonzero(lay == i)[0] for i in range(len(th))}
    fm = m.p[1, m.facets].mean(axis=0)
    horiz = np.abs(m.p[1, m.facets[0]] - m.p[1, m.facets[1]]) < 1e-12 * y0
    for i, e in enumerate(edges[1:-1]):
        tm.boundaries[f"interface{i}"] = np.nonzero(horiz & (np.abs(fm - e) < 1e-9 * y0))[0]
    return tm


def box3d(lx=1.0, ly=1.0, lz=1.0, nx=4, ny=4, nz=4) -> TaggedMesh:
    """Tetrahedral box [0,lx] x [0,ly] x [0,lz]; tags left/right (x), front/back (y), bottom/top (z)."""
    x, y, z = (np.linspace(0.0, float(L), int(n) + 1) for L, n in ((lx, nx), (ly, ny), (lz, nz)))
    m = skfem.MeshTet.init_tensor(x, y, z)
    b = _tags_by_plane(m, {"left": (0, 0.0), "right": (0, x[-1]), "front": (1, 0.0), "back": (1, y[-1]),
                           "bottom": (2, 0.0), "top": (2, z[-1])})
    return TaggedMesh(m, {}, b)


_CELL2D = ("triangle",)
_CELL3D = ("tetra",)


def from_meshio(source) -> TaggedMesh:
    """Read a mesh (path or ``meshio.Mesh``); gmsh physical groups of cells become regions and those of
    facets (lines in 2D, triangles in 3D) boundaries.  Linear triangles or tetrahedra only."""
    import meshio

    if isinstance(source, meshio.Mesh):
        mm = source
    else:
        path = Path(source)
        if not path.is_file():
            raise MeshError(f"mesh file = {str(path)!r}: no such file")
        try:
            mm = meshio.read(str(path))
        except (Exception, SystemExit) as exc:  # meshio raises many types (even SystemExit) for a non-mesh
            raise MeshError(f"mesh file = {str(path)!r} is not a readable mesh ({type(exc).__name__}: {exc}); "
                            f"expected a gmsh .msh or another meshio format with triangle/tetra cells") from None
    types = [cb.type for cb in mm.cells]
    if "tetra" in types:
        dim, ctype, ftype, cls = 3, "tetra", "triangle", skfem.MeshTet
    elif "triangle" in types:
        dim, ctype, ftype, cls = 2, "triangle", "line", skfem.MeshTri
    else:
        raise MeshError(f"mesh cell types = {types!r}: expected linear 'triangle' (2D) or 'tetra' (3D) cells")
    pts = np.asarray(mm.points, float)[:, :dim]
    cells_all = [(i, cb) for i, cb in enumerate(mm.cells) if cb.type == ctype]
    t = np.concatenate([cb.data for _, cb in cells_all]).astype(np.int64)
    used = np.unique(t)
    remap = -np.ones(len(pts), dtype=np.int64)
    remap[used] = np.arange(len(used))
    m = cls(pts[used].T.copy(), remap[t].T.copy())
    names = {}
    for name, data in (mm.field_data or {}).items():
        names[(int(data[1]), int(data[0]))] = name  # (dim, tag) -> name
    phys = mm.cell_data.get("gmsh:physical")
    regions, bounds = {}, {}
    if phys is not None:
        off = 0
        for i, cb in enumerate(mm.cells):
            tags = np.asarray(phys[i])
            if cb.type == ctype:
                n = len(cb.data)
                idx = np.arange(off, off + n)
                for tg in np.unique(tags):
                    regions[names.get((dim, int(tg)), f"region{int(tg)}")] = idx[tags == tg]
                off += n
            elif cb.type == ftype:
                fac = np.sort(remap[cb.data], axis=1)
                if np.any(fac < 0):
                    raise MeshError("mesh facet group uses points no cell uses")
                fids = _match_facets(m, fac)
                for tg in np.unique(tags):
                    bounds[names.get((dim - 1, int(tg)), f"boundary{int(tg)}")] = fids[tags == tg]
    log.info("read mesh: %d points, %d cells, regions %s, boundaries %s", m.nvertices, m.nelements,
             sorted(regions), sorted(bounds))
    return TaggedMesh(m, regions, bounds)


def _match_facets(m, fac):
    mf = np.sort(m.facets.T, axis=1)
    n = m.nvertices
    key_m = np.zeros(len(mf), dtype=np.int64)
    key_q = np.zeros(len(fac), dtype=np.int64)
    for j in range(mf.shape[1]):
        key_m = key_m * n + mf[:, j]
        key_q = key_q * n + fac[:, j]
    order = np.argsort(key_m)
    pos = np.searchsorted(key_m[order], key_q)
    pos = np.clip(pos, 0, len(order) - 1)
    found = key_m[order][pos] == key_q
    if not np.all(found):
        raise MeshError(f"{int((~found).sum())} facets of a physical group are not facets of the mesh")
    return order[pos]
