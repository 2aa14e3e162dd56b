"""XDMF time series of a continuum Solution for ParaView.

meshio 5.3.5 ``TimeSeriesWriter`` writes its heavy-data ``.h5`` into the *current* folder, not beside the
``.xdmf`` (BENCHMARKS.md); :func:`time_series_writer` therefore opens the writer from inside the target folder,
so that the ``.xdmf`` and its ``.h5`` land together (and the relative reference inside the XDMF holds) whatever
the caller's current folder.  It is the one place that does so: :func:`write_xdmf` and the workflows'
``RunContext.xdmf`` both go through it.
"""
from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

__all__ = ["write_xdmf", "time_series_writer"]


@contextlib.contextmanager
def time_series_writer(path):
    """A meshio ``TimeSeriesWriter`` for ``path`` (.xdmf) whose ``.h5`` lands beside it; creates the folder."""
    import meshio

    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    with contextlib.chdir(path.parent), meshio.xdmf.TimeSeriesWriter(path.name) as writer:
        yield writer


def write_xdmf(sol, path) -> Path:
    """Write pressure [Pa] and displacement [m] at the vertices for every output time to ``path`` (.xdmf)."""
    path = Path(path).resolve()
    mesh = sol.system.problem.mesh.mesh
    cell = "triangle" if mesh.dim() == 2 else "tetra"
    pts = sol.points
    if pts.shape[1] == 2:
        pts = np.c_[pts, np.zeros(len(pts))]
    with time_series_writer(path) as w:
        w.write_points_cells(pts, [(cell, mesh.t.T.astype(np.int64))])
        for i, t in enumerate(sol.times):
            u = sol.displacement[i]
            if u.shape[1] == 2:
                u = np.c_[u, np.zeros(len(u))]
            w.write_data(float(t), point_data={"pressure": sol.pressure[i], "displacement": u})
    return path
