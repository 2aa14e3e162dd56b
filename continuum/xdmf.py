"""XDMF time series of a continuum Solution for ParaView.

meshio 5.3.5 ``TimeSeriesWriter`` writes its heavy-data ``.h5`` into the *current* folder, not beside the
``.xdmf`` (BENCHMARKS.md); :func:`write_xdmf` therefore writes from inside the target folder, so that the
``.xdmf`` and its ``.h5`` land together whatever the caller's current folder.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

__all__ = ["write_xdmf"]


@contextlib.contextmanager
def _cwd(path: Path):
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


def write_xdmf(sol, path) -> Path:
    """Write pressure [Pa] and displacement [m] at the vertices for every output time to ``path`` (.xdmf)."""
    import meshio

    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh = sol.system.problem.mesh.mesh
    cell = "triangle" if mesh.dim() == 2 else "tetra"
    pts = sol.points
    if pts.shape[1] == 2:
        pts = np.c_[pts, np.zeros(len(pts))]
    with _cwd(path.parent):
        with meshio.xdmf.TimeSeriesWriter(path.name) as w:
            w.write_points_cells(pts, [(cell, mesh.t.T.astype(np.int64))])
            for i, t in enumerate(sol.times):
                u = sol.displacement[i]
                if u.shape[1] == 2:
                    u = np.c_[u, np.zeros(len(u))]
                w.write_data(float(t), point_data={"pressure": sol.pressure[i], "displacement": u})
    return path
