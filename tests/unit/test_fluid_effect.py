"""FluidEffect coupled to the DEM: conservation through rebuilds, drained balance, periodic wraps,
checkpoints, and that a dry scene builds no network."""
import subprocess
import sys

import numpy as np
import pytest

from grainscale.contacts import ContactModel
from grainscale.fluid_effect import FluidEffect
from grainscale.integrate import LocalDamping
from grainscale.pore_network import rsa_disks
from grainscale.simulation import Simulation
from grainscale.state import Grains, PeriodicCell, Walls

R = 1e-4


def _walled(n=100, seed=2, **kw):
    box = np.array([0, 30 * R, 0, 25 * R])
    pos, rad = rsa_disks(n, box, R, seed=seed)
    g = Grains.create(pos, rad)
    walls = Walls.box(*box)
    fl = FluidEffect(**kw)
    sim = Simulation(g, walls, ContactModel(kn=1e7), effects=[fl], gravity=(0, -9.81),
                     damping=LocalDamping(0.7))
    return sim, fl, walls


def _conserved(fl):
    return fl.total_fluid() + fl.drained_volume - fl.source_volume


def test_sealed_compression_conserves_fluid_through_rebuilds():
    sim, fl, walls = _walled()
    walls.set_velocity("y_max", -0.02)
    M0 = _conserved(fl)
    prev = M0
    for k in range(300):
        sim.step(1)
        if k in (100, 200):
            fl.rebuild()                # forced rebuilds in the middle of the transient
        M = _conserved(fl)
        # conservation to rounding, 1e-10 relative per step, through rebuilds too (contents copied / redistributed
        # exactly)
        assert abs(M - prev) <= 1e-10 * M0
        prev = M
    assert fl.n_rebuilds >= 2
    # the sample was compressed undrained: the pressure rose (a few MPa for ~0.2 % strain of water-filled pores)
    assert fl.mean_pressure() > 1e5
    assert np.all(np.isfinite(fl.p)) and np.all(fl.geo.area > 0)


def test_rebuild_in_transient_keeps_pressure_field():
    sim, fl, walls = _walled(boundary={"x_min": "drained"}, drained_pressure={"x_min": 0.0},
                             initial_pressure=1e5)
    sim.step(3)                           # a drainage transient has started (fast: RSA gaps are wide)
    p_mean = fl.mean_pressure()
    spread = fl.p.max() - fl.p.min()
    M = _conserved(fl)
    fl.rebuild()
    # contents conserved exactly; same total pore area, so the area-weighted mean pressure Kf (sum m / sum V - 1)
    # only moves by the reset of drained pores to 0 and rounding: within 1 % of the transient's spread
    assert abs(_conserved(fl) - M) <= 1e-14 * M
    assert abs(fl.mean_pressure() - p_mean) <= 1e-2 * spread
    # matched pores (same grain triangle) keep their pressure; the rest is interpolated within the old range
    assert fl.p.max() <= 1e5 * (1 + 1e-9)
    sim.step(20)
    assert np.all(np.isfinite(fl.p))


def test_drained_sample_mass_balance():
    sim, fl, walls = _walled(boundary={"y_max": "drained", "y_min": "fed"}, drained_pressure={"y_max": 0.0},
                             fed_flux={"y_min": 1e-8})
    M0 = _conserved(fl)
    sim.step(200)
    # content + drained - fed is invariant (rounding of ~1e3 terms per step over 200 steps: 1e-12 relative)
    assert abs(_conserved(fl) - M0) <= 1e-12 * M0
    assert abs(fl.source_volume - 1e-8 * sim.time) <= 1e-6 * 1e-8 * sim.time


def test_periodic_cell_uniform_pressure_and_wraps():
    box = np.array([0, 20 * R, 0, 20 * R])
    pos, rad = rsa_disks(50, box, R, seed=4)
    g = Grains.create(pos, rad)
    rng = np.random.default_rng(1)
    g.vel[:] = rng.normal(size=g.vel.shape) * 1.0       # grains cross the cell faces and get wrapped
    cell = PeriodicCell.rectangle(20 * R, 20 * R)
    fl = FluidEffect(initial_pressure=2e5, rebuild_tol=0.05)
    sim = Simulation(g, cell, ContactModel(kn=1e7), effects=[fl], gravity=(0, 0))
    M0 = fl.total_fluid()
    sim.step(400)
    assert np.abs(fl.image).sum() > 0          # some wraps happened and were tracked
    assert fl.n_rebuilds > 0                   # and periodic rebuilds (grains at ~1 m/s)
    # sealed periodic cell: content conserved through wraps and rebuilds (rounding over 400 steps)
    assert abs(fl.total_fluid() - M0) <= 1e-12 * M0
    # periodic tiling after the motion: triangle areas sum to the cell area (rounding)
    assert abs(fl.geo.tri_area.sum() - cell.area) <= 1e-10 * cell.area
    # uniform pressure -> zero fluid force on every grain (1e-12 relative to p r), whatever the wraps
    fl.set_uniform_pressure(3e5)
    F0 = g.force.copy()
    g.force[:] = 0.0
    fl.add_forces(sim)
    assert np.abs(g.force).max() <= 1e-12 * 3e5 * R
    g.force[:] = F0
    assert np.allclose(sim.cell_stress_extra, 3e5 * np.eye(2))


def test_state_dict_roundtrip_continues_identically():
    sim, fl, walls = _walled(boundary={"x_min": "drained"}, initial_pressure=5e4)
    sim.step(30)
    d = sim.state_dict()
    sim.step(20)
    p_ref = fl.p.copy()
    sim2, fl2, walls2 = _walled(boundary={"x_min": "drained"}, initial_pressure=5e4)
    sim2.load_state_dict(d)
    sim2.step(20)
    # same arithmetic from the same state: identical to rounding of the (re-factorised) CG solve
    assert np.allclose(fl2.p, p_ref, rtol=0, atol=1e-3 * 5e4 * 1e-3)


def test_dry_scene_builds_no_network():
    # a DEM without the fluid effect never imports the pore-network modules (so it cannot build one)
    code = ("import sys, numpy as np\n"
            "from grainscale.state import Grains, Walls\n"
            "from grainscale.simulation import Simulation\n"
            "g = Grains.create(np.array([[1e-3, 1e-3], [1.3e-3, 1.0e-3]]), np.array([1e-4, 1e-4]))\n"
            "sim = Simulation(g, Walls.box(0, 3e-3, 0, 3e-3))\n"
            "sim.step(10)\n"
            "bad = [m for m in ('grainscale.pore_network', 'grainscale.fluid_flow', 'grainscale.fluid_effect')"
            " if m in sys.modules]\n"
            "assert not bad, bad\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("kw,tol", [({"pressure_every": 4}, 0.02), ({"conductance_every": 20}, 1e-4)])
def test_update_interval_knobs_conserve_and_track_the_reference(kw, tol):
    # drained transient (1e5 Pa -> ~0 in ~10 steps at mu = 0.05 Pa s) with the pressure solved every 4 steps
    # (dt_f = 4 dt) or conductances frozen for 20 steps: fluid is conserved exactly and the mean pressure after
    # 16 steps follows the every-step run.  Tolerances (fractions of the initial 1e5 Pa): backward Euler over
    # 4x longer steps lags by a first-order time error (~0.4 % measured, 2 % allowed); frozen conductances
    # over 16 steps of ~1e-5 r motion change nothing measurable (1e-4 allowed)
    res = {}
    for name, extra in (("ref", {}), ("knob", kw)):
        sim, fl, walls = _walled(boundary={"x_min": "drained"}, initial_pressure=1e5, viscosity=0.05, **extra)
        sim.dt = 1.5e-7              # below stable_dt() of the every-step run
        M0 = _conserved(fl)
        sim.step(16)
        assert abs(_conserved(fl) - M0) <= 1e-12 * M0
        res[name] = fl.mean_pressure()
    assert abs(res["knob"] - res["ref"]) <= tol * 1e5


def test_pressure_interval_number_and_its_warning(caplog):
    """``interval_omega_t``: max omega T of the fluid coupling over one pressure interval T = n dt, with the
    stiffness of a solve over T, k(T) = sum |c|^2 / (V/Kf + T sum C).  Per grain, k(16 dt) / k(4 dt) lies between
    1/4 (drainage dominates the denominator) and 1 (storage does), so omega T grows by a factor between 2 and 4
    from n = 4 to n = 16: exact bounds, no tolerance.  ``add_fluid`` warns when it exceeds 1 (the measured
    boundary of a held pressure, stable_dt) and stays silent for n = 1 and for a small interval."""
    import logging

    from workflows.jobs.fluid_job import FLUID, PRESSURE_INTERVAL_LIMIT, add_fluid, dense_packing

    sim = dense_packing(grains=150, seed=0)
    state = sim.state_dict()
    values = {}
    for n in (1, 4, 16, 64):
        sim.effects = []
        sim.load_state_dict(state)
        fd = FLUID.defaults()
        fd.update(residual_aperture_m=1e-5, pressure_every=n)
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="workflows.jobs.fluid_job"):
            fl = add_fluid(sim, fd, boundary={"y_max": "drained"})
        values[n] = fl.interval_omega_t(sim)
        warned = any("omega T" in r.getMessage() for r in caplog.records)
        assert warned == (n > 1 and values[n] > PRESSURE_INTERVAL_LIMIT), (n, values[n])
    # the step add_fluid sets resolves the every-step coupling: omega dt <= 2 x the default safety 0.3
    assert values[1] <= 0.6 + 1e-12
    assert 2.0 - 1e-9 <= values[16] / values[4] <= 4.0 + 1e-9
    assert values[64] > PRESSURE_INTERVAL_LIMIT        # so the warning above was exercised
