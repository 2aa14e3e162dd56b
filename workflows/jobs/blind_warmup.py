"""Cold-JIT warm-up of the blind chain: its numba kernels compiled in two families side by side, one per worker.

With an empty numba cache the first RVE cell compiles nearly every kernel of the chain (~32 s on one core) while
the other worker compiles the same ones again.  Two tiny tasks compile disjoint families instead: ``dem`` steps
a 40-grain periodic cell and a 40-grain platen column (contacts, neighbour lists, the fused and the per-step
integrators), ``fluid`` builds the pore networks of a periodic cell and of a platen column on random
non-overlapping disks and calls the fluid effects' per-step methods without a DEM step (pore geometry, pressure
solves, fluid forces, network permeability).  With a warm cache each takes well under a second.  Results: none.
"""
from __future__ import annotations

import logging

import numpy as np


def warm_dem(prep: dict, column: dict) -> int:
    """Step a tiny periodic cell and a tiny platen column (the DEM kernels)."""
    from grainscale.periodic_column import column_packing
    from upscaling.stress_path import SedimentPreparation, prepare_sediment

    prepare_sediment(SedimentPreparation(**prep), 40, 0, 1000.0)
    quiet = logging.getLogger("grainscale.periodic_column")
    level = quiet.level
    quiet.setLevel(logging.ERROR)           # three blocks compile every kernel; the column need not come to rest
    try:
        column_packing(**dict(column, grains=40, across=6.0), seed=1, max_blocks=3)
    finally:
        quiet.setLevel(level)
    return 0


def warm_fluid(column: dict, fluid: dict) -> int:
    """The pore-network and fluid kernels on random disks, no DEM step."""
    from grainscale.column_fluid import ColumnFluid
    from grainscale.contacts import ContactModel
    from grainscale.fluid_effect import FluidEffect
    from grainscale.platens import Platens
    from grainscale.pore_network import rsa_disks
    from grainscale.simulation import Simulation
    from grainscale.state import Grains, PeriodicCell
    from upscaling.permeability import packing_permeability

    R = float(column["radius_m"])
    W = 16.0 * R
    pos, rad = rsa_disks(40, np.array([0.0, W, 0.0, W]), R, polydispersity=float(column["polydispersity"]),
                         seed=1, max_tries=5000)
    cell = PeriodicCell.rectangle(W, W)
    packing_permeability(pos, rad, cell.h, float(fluid["viscosity"]), float(fluid["residual_aperture"]))
    model = ContactModel(kn=float(column["normal_stiffness_n_per_m"]), friction=float(column["friction"]))
    kw = dict(bulk_modulus=float(fluid["bulk_modulus"]), viscosity=float(fluid["viscosity"]),
              residual_aperture=float(fluid["residual_aperture"]))
    runs = [(Simulation(Grains.create(pos.copy(), rad.copy()), PeriodicCell.rectangle(W, W), model,
                        gravity=None, effects=[]), FluidEffect(**kw))]
    pos2, rad2 = rsa_disks(40, np.array([0.0, W, W, 2.0 * W]), R, polydispersity=float(column["polydispersity"]),
                           seed=2, max_tries=5000)
    pl = Platens(W, 2.0 * W, W, load_pa=1e4)
    runs.append((Simulation(Grains.create(pos2, rad2), PeriodicCell.rectangle(W, 3.0 * W), model, gravity=None,
                            effects=[pl]), ColumnFluid(**kw)))
    for sim, fl in runs:
        sim.effects.append(fl)
        fl.setup(sim)
        fl.stable_dt(sim)
        for _ in range(2):
            fl.after_positions(sim, sim.dt)
            fl.add_forces(sim)
    return 0
