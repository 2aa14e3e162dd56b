"""The cases behind the golden files in tests/regression/golden/.

Each case is a small, fast, deterministic run whose outputs were written once by ``make_golden.py`` from a
reviewed version of the code.  The regression tests re-run the cases and compare: a change of these numbers is a
change of behaviour that must be deliberate (regenerate with ``python tests/regression/make_golden.py`` and say
why in the commit).
"""
from __future__ import annotations

import numpy as np


def drainage_case() -> dict:
    """Invasion percolation with trapping on a seeded 2D lattice: integer sequences, exact."""
    from grainscale.drainage.invasion import invasion_percolation
    from grainscale.drainage.lattice import lattice_network

    net = lattice_network((16, 12), seed=3)
    res = invasion_percolation(net, trapping="outlet")
    return {"pore_seq": np.asarray(res.pore_seq), "trapped": np.asarray(res.trapped).astype(np.int8)}


def terzaghi_case() -> dict:
    """The built-in Terzaghi scene's column, coarse: pressure histories at the vertices."""
    from continuum import BiotMaterial, BiotProblem, Displacement, Drained, Traction, meshes, solve

    mat = BiotMaterial.from_lame(lam=2.0, G=3.0, alpha=0.6, M=16.0, permeability=1.5, viscosity=1.0, dim=2)
    mesh = meshes.column(10.0, width=1.0, nx=1, ny=16)
    bcs = [Displacement("bottom", "all", 0.0), Displacement("left", 0, 0.0), Displacement("right", 0, 0.0),
           Traction("top", normal=-1.0), Drained("top", 0.0)]
    times = np.array([0.01, 0.1, 1.0]) * 10.0**2 / mat.c
    sol = solve(BiotProblem(mesh, {"all": mat}, bcs), times=times, scheme="bdf2")
    return {"pressure": sol.pressure, "displacement": sol.displacement}


def dem_case() -> dict:
    """Twenty disks settling in a walled box for 400 steps (short enough to stay far from chaotic divergence)."""
    from grainscale.contacts import ContactModel
    from grainscale.integrate import LocalDamping
    from grainscale.simulation import Simulation
    from grainscale.state import Grains, Walls

    rng = np.random.default_rng(5)
    nx, ny, r = 5, 4, 1e-3
    xs, ys = np.meshgrid(np.arange(nx) * 2.2 * r + 1.5 * r, np.arange(ny) * 2.2 * r + 1.5 * r)
    pos = np.column_stack([xs.ravel(), ys.ravel()])
    radius = r * (1 + 0.05 * rng.standard_normal(pos.shape[0]))
    grains = Grains.create(pos, radius)
    walls = Walls.box(0.0, nx * 2.2 * r + r, 0.0, ny * 2.2 * r + 2 * r)
    sim = Simulation(grains, walls, ContactModel(kn=1e6, friction=0.5), gravity=(0.0, -9.81),
                     damping=LocalDamping(0.7), dt=2e-6)
    sim.step(400)
    return {"pos": sim.grains.pos.copy(), "vel": sim.grains.vel.copy()}


CASES = {"drainage": drainage_case, "terzaghi": terzaghi_case, "dem": dem_case}
