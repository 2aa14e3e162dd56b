"""Contact bonds (PFC "contact bond"): a bonded contact carries tension and an uncapped shear force until
``-F_n >= T_n`` (normal strength) or ``|F_s| >= T_s`` (shear strength), then breaks for good and is a plain
frictional contact from then on.

Bonds are an option of the contact model (``ContactModel(bond_normal_strength=..., bond_shear_strength=...)``):
only then does the pair list carry the two strength columns and only then are the bonded kernels
(``contacts.forces_bonded_serial`` / ``forces_bonded_parallel``) called, so a scene without bonds pays
nothing for them.  The force law itself lives in ``contacts._pair``.  This module holds the helpers.
"""
from __future__ import annotations

import numpy as np


def bond_all_contacts(sim, normal_strength=None, shear_strength=None, gap: float = 0.0) -> int:
    """Bond every listed pair whose surface gap is <= gap (m); returns the number of bonds made."""
    return sim.bond_contacts(normal_strength, shear_strength, gap)


def bond_state(sim) -> dict:
    """Intact bonds: pair indices and strengths (empty arrays for a model without bonds)."""
    if not sim._bonded:
        z = np.zeros(0, np.int64)
        return {"i": z, "j": z, "normal_strength": np.zeros(0), "shear_strength": np.zeros(0)}
    sel = sim.hist[:, sim._bcol] > 0
    return {"i": sim.a[sel].astype(np.int64), "j": sim.b[sel].astype(np.int64),
            "normal_strength": sim.hist[sel, sim._bcol].copy(), "shear_strength": sim.hist[sel, sim._bcol + 1].copy()}


def broken_fraction(sim, initial_bonds: int) -> float:
    """Fraction of ``initial_bonds`` that have broken."""
    if initial_bonds <= 0:
        return 0.0
    return 1.0 - sim.n_bonds / initial_bonds
