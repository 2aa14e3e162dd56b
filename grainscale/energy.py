"""Energy bookkeeping of a DEM run (per unit thickness, J/m).

    E_kin = sum 1/2 m v^2 + 1/2 I omega^2,  E_el = sum_c (F_n^2 / 2 k_n + F_s^2 / 2 k_s [+ M_r^2 / 2 k_r])
    E_pot = -sum m g.x
    dissipated: friction (Coulomb slip work F_cap * slip), viscous (contact dashpots c v_n^2 dt), local/viscous
    global damping (a |F| |v| dt); work input by moving walls (-F_wall . v_wall dt) and by the cell.

Balance: ``E_kin + E_el + E_pot + dissipated - work_in = const``; its drift measures the integration error
(velocity Verlet: bounded, O(dt^2) for a conservative system).
"""
from __future__ import annotations



def potential_energy(sim) -> float:
    g = sim.grains
    return float(-(g.mass[:, None] * sim.gravity[None, :] * g.pos).sum())


def energy_report(sim) -> dict:
    kin = sim.kinetic_energy()
    el = sim.elastic_energy()
    pot = potential_energy(sim)
    e = sim.energy
    diss = e["friction"] + e["viscous"] + e["damping"]
    work = e["wall_work"] + e["cell_work"]
    return {"kinetic": kin, "elastic": el, "potential": pot, "friction": e["friction"], "viscous": e["viscous"],
            "damping": e["damping"], "dissipated": diss, "work_in": work,
            "total": kin + el + pot + diss - work}
