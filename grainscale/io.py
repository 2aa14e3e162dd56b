"""Saving and loading packings (HDF5) and exporting grains and contacts for ParaView (legacy VTK).

HDF5 layout of a packing (group ``/packing`` by default): datasets ``pos`` (N,2) m, ``radius`` (N,) m,
``box`` (4,) m; attributes ``density`` (kg/m^3), ``seed``, and ``meta_json``.

VTK export (meshio, legacy ASCII ``.vtk`` version 4.2, which every ParaView reads): grains as ``vertex`` cells
at their centres (z = 0) with ``radius`` (m), ``omega`` (rad/s), ``velocity`` (m/s) and ``force`` (N) point data
(use ParaView's Glyph filter with a sphere/disk scaled by radius); contacts as ``line`` cells between the two
centres with ``normal_force`` and ``shear_force`` (N) cell data.
"""
from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import h5py
import numpy as np

from .packing import Packing


def save_packing(path, pk: Packing, group: str = "packing", mode: str = "a") -> None:
    with h5py.File(path, mode) as f:
        if group in f:
            del f[group]
        g = f.create_group(group)
        g.create_dataset("pos", data=pk.pos)
        g.create_dataset("radius", data=pk.radius)
        g.create_dataset("box", data=np.asarray(pk.box, dtype=float))
        g.attrs["density"] = float(pk.density)
        g.attrs["seed"] = int(pk.seed)
        g.attrs["meta_json"] = json.dumps(pk.meta, default=float)


def load_packing(path, group: str = "packing") -> Packing:
    with h5py.File(path, "r") as f:
        if group not in f:
            raise ValueError(f"{path}: no packing group '/{group}'; expected one written by save_packing")
        g = f[group]
        return Packing(pos=g["pos"][...], radius=g["radius"][...], box=g["box"][...],
                       density=float(g.attrs["density"]), seed=int(g.attrs["seed"]),
                       meta=json.loads(g.attrs.get("meta_json", "{}")))


def _write_vtk(path: Path, points, cells, point_data=None, cell_data=None) -> Path:
    """One legacy ASCII VTK file through meshio; points (N, 2) get z = 0."""
    import meshio

    pts = np.column_stack([points, np.zeros(len(points))])
    mesh = meshio.Mesh(pts, cells, point_data=point_data or {}, cell_data=cell_data or {})
    # meshio prints "VTK ASCII files are only meant for debugging" to stderr on every ASCII write; the text
    # form is chosen on purpose (readable, greppable), so that advisory is kept out of the job's console
    with contextlib.redirect_stderr(io.StringIO()):
        meshio.vtk.write(path, mesh, fmt_version="4.2", binary=False)
    return path


def export_vtk(path, sim, contacts: bool = True) -> list[Path]:
    """Write ``<path>_grains.vtk`` (and ``<path>_contacts.vtk``); returns the paths written."""
    path = Path(path)
    base = path.with_suffix("") if path.suffix == ".vtk" else path
    g = sim.grains
    n = g.n
    z = np.zeros((n, 1))                               # velocity and force as 3-vectors for ParaView
    out = [_write_vtk(Path(f"{base}_grains.vtk"), g.pos, [("vertex", np.arange(n).reshape(-1, 1))],
                      point_data={"radius": np.asarray(g.radius, float), "omega": np.asarray(g.omega, float),
                                  "velocity": np.hstack([g.vel, z]), "force": np.hstack([g.force, z])})]
    if contacts:
        cl = sim.contacts()
        m = len(cl.i)
        # endpoints: grain i centre and i centre + branch (minimum image), so periodic contacts draw short
        p0 = g.pos[cl.i]
        pts = np.empty((2 * m, 2))
        pts[0::2] = p0
        pts[1::2] = p0 + cl.branch
        out.append(_write_vtk(Path(f"{base}_contacts.vtk"), pts, [("line", np.arange(2 * m).reshape(-1, 2))],
                              cell_data={"normal_force": [np.asarray(cl.normal_force, float)],
                                         "shear_force": [np.asarray(cl.shear_force, float)]}))
    return out
