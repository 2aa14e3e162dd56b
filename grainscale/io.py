"""Saving and loading packings (HDF5) and exporting grains and contacts for ParaView (legacy VTK).

HDF5 layout of a packing (group ``/packing`` by default): datasets ``pos`` (N,2) m, ``radius`` (N,) m,
``box`` (4,) m; attributes ``density`` (kg/m^3), ``seed``, and ``meta_json``.

VTK export: legacy ASCII ``.vtk`` polydata written by hand (no extra dependency): grains as points with
``radius``, ``velocity``, ``omega`` point data (use ParaView's Glyph filter with a sphere/disk scaled by
radius); contacts as lines between the two centres with ``normal_force`` and ``shear_force`` cell data.
"""
from __future__ import annotations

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


def export_vtk(path, sim, contacts: bool = True) -> list[Path]:
    """Write ``<path>_grains.vtk`` (and ``<path>_contacts.vtk``); returns the paths written."""
    path = Path(path)
    base = path.with_suffix("") if path.suffix == ".vtk" else path
    g = sim.grains
    n = g.n
    out = []
    pg = Path(f"{base}_grains.vtk")
    with open(pg, "w") as f:
        f.write("# vtk DataFile Version 3.0\ngrainscale grains\nASCII\nDATASET POLYDATA\n")
        f.write(f"POINTS {n} double\n")
        np.savetxt(f, np.column_stack([g.pos, np.zeros(n)]), fmt="%.9g")
        f.write(f"VERTICES {n} {2 * n}\n")
        np.savetxt(f, np.column_stack([np.ones(n, int), np.arange(n)]), fmt="%d")
        f.write(f"POINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default\n")
        np.savetxt(f, g.radius, fmt="%.9g")
        f.write("SCALARS omega double 1\nLOOKUP_TABLE default\n")
        np.savetxt(f, g.omega, fmt="%.9g")
        f.write("VECTORS velocity double\n")
        np.savetxt(f, np.column_stack([g.vel, np.zeros(n)]), fmt="%.9g")
        f.write("VECTORS force double\n")
        np.savetxt(f, np.column_stack([g.force, np.zeros(n)]), fmt="%.9g")
    out.append(pg)
    if contacts:
        cl = sim.contacts()
        m = len(cl.i)
        pc = Path(f"{base}_contacts.vtk")
        with open(pc, "w") as f:
            f.write("# vtk DataFile Version 3.0\ngrainscale contacts\nASCII\nDATASET POLYDATA\n")
            # endpoints: grain i centre and i centre + branch (minimum image), so periodic contacts draw short
            p0 = g.pos[cl.i]
            p1 = p0 + cl.branch
            pts = np.empty((2 * m, 3))
            pts[0::2, :2] = p0
            pts[1::2, :2] = p1
            pts[:, 2] = 0.0
            f.write(f"POINTS {2 * m} double\n")
            np.savetxt(f, pts, fmt="%.9g")
            f.write(f"LINES {m} {3 * m}\n")
            np.savetxt(f, np.column_stack([np.full(m, 2), 2 * np.arange(m), 2 * np.arange(m) + 1]), fmt="%d")
            f.write(f"CELL_DATA {m}\nSCALARS normal_force double 1\nLOOKUP_TABLE default\n")
            np.savetxt(f, cl.normal_force, fmt="%.9g")
            f.write("SCALARS shear_force double 1\nLOOKUP_TABLE default\n")
            np.savetxt(f, cl.shear_force, fmt="%.9g")
        out.append(pc)
    return out
