"""Laterally periodic column (``grainscale.platens``, ``grainscale.column_fluid``, ``grainscale.periodic_column``):
a dry column carries its dead load at rest, the x-seam is real, the x-periodic network's fluid forces and volumes
balance, a sealed column takes the undrained pressure B q and a drained one settles to the dry settlement."""
import math

import numpy as np
import pytest

from grainscale import periodic_column as PC
from grainscale.column_fluid import ColumnFluid
from grainscale.contacts import ContactModel
from grainscale.platens import Platens
from grainscale.simulation import Simulation
from grainscale.state import Grains, PeriodicCell

R = 1e-4
BASE = 1e5          # compaction stress (Pa)
Q = 1e4             # load step (Pa)
# soft fluid and a small viscosity: consolidation time ~10 wave transits, the coupled step = the contact step
FLUID = dict(bulk_modulus=1e7, viscosity=2.3e-10)


@pytest.fixture(scope="module")
def column():
    sim = PC.column_packing(grains=200, across=10, radius_m=R, compaction_stress_pa=BASE, seed=1)
    # preloaded to base + 2 q: the load step is on the nearly elastic reloading branch (fluid_setup.overconsolidate)
    return PC.overconsolidate(sim, BASE, BASE + 2 * Q)


def test_dry_column_carries_dead_load_at_rest(column):
    sim = PC.copy_column(column)
    pl = sim.effects[0]
    h0 = pl.height
    pl.load_pa = BASE + Q
    PC.relax(sim, ratio=1e-3, stress_tol=math.inf)        # stops on the grains' ratio and a platen at rest only
    # at rest the platen's acceleration vanishes: its contact force is the dead load, and the column passes it to
    # the bottom platen.  The residual is of the order of the unbalanced force of the ~W/d = 10 bodies at a platen,
    # the stopping ratio 1e-3 times a mean contact force (~ q d) each: 10 * 1e-3 * q d / (q W) = 1e-3 of the
    # load; asserted to 1e-2 (single bodies exceed the mean ratio that the stop criterion bounds)
    s = pl.stress()
    assert s[1] == pytest.approx(BASE + Q, rel=1e-2) and s[0] == pytest.approx(BASE + Q, rel=1e-2)
    assert pl.height < h0                                   # it settled
    assert len(pl.outside(sim.grains.pos)) == 0             # no grain centre beyond a platen
    assert sim.unbalanced_force_ratio() < 1e-3


def test_x_seam_is_periodic():
    W, H = 10 * 2 * R, 40 * R
    pos = np.array([[0.3 * R, H], [W - 1.5 * R, H], [0.5 * W, H + 5 * R]])
    g = Grains.create(pos, np.full(3, R))
    g.vel[2] = (5.0, 0.0)
    pl = Platens(0.5 * H, 1.5 * H, W)
    sim = Simulation(g, PeriodicCell.rectangle(W, 3 * H), ContactModel(kn=1e7), gravity=None, effects=[pl])
    sim.step(1)
    # grains 0 and 1 overlap only through the seam (distance 1.8 R across it): pushed apart along x
    assert sim.grains.force[0, 0] > 0 and sim.grains.force[1, 0] < 0
    c = sim.contacts()
    assert len(c.i) == 1 and abs(c.branch[0, 0]) < 2 * R
    n_steps = int(math.ceil(1.2 * W / (5.0 * sim.dt)))
    sim.step(n_steps)
    # grain 2 travelled 1.2 W along x: it crossed the seam and is back inside [0, W), 0.2 W further on
    x = sim.grains.pos[2, 0]
    assert 0.0 <= x < W
    assert x == pytest.approx((0.5 * W + 5.0 * sim.time) % W, abs=1e-9 * W)


def test_uniform_pressure_balances_and_drained_top_stays_zero(column):
    sim = PC.copy_column(column)
    fl = PC.attach_fluid(sim, **FLUID)
    pl = sim.effects[0]
    sim._compute_forces()
    f0 = sim.grains.force.copy()
    fl.set_uniform_pressure(2e4)
    sim._compute_forces()
    # the chords around a grain close: a uniform pressure puts no net force on any grain (to rounding of the
    # contact forces, ~1e-16 of them), and pushes each platen with p W
    assert np.abs(sim.grains.force - f0).max() <= 1e-12 * np.abs(sim.fn).max()
    assert pl.external[1, 1] == pytest.approx(2e4 * pl.width, rel=1e-12)
    assert pl.external[0, 1] == pytest.approx(-2e4 * pl.width, rel=1e-12)
    m0 = fl.total_fluid() + fl.drained_volume - fl.source_volume
    for _ in range(30):
        sim.step(10)
        assert np.all(fl.p[fl.fixed] == 0.0)
        # volume balance of the implicit solve: contents + drained - injected, to rounding (1e-10 relative)
        assert fl.total_fluid() + fl.drained_volume - fl.source_volume == pytest.approx(m0, rel=1e-10)
    assert fl.drained_volume > 0                           # the top pores drained the overpressure


def _params_pair(column):
    # E_oed and b of the dry step q and of the effective-stress step (1 - B) q that the undrained skeleton takes
    par = PC.measure_parameters(column, Q, FLUID)
    par_eff = PC.measure_parameters(column, (1.0 - par["B"]) * Q, FLUID)
    return par, par_eff


def test_sealed_column_takes_undrained_pressure(column):
    par, pe = _params_pair(column)
    sim = PC.copy_column(column)
    # 16 wave transits: the damped loading transient has died out (at 8 it is still ~3e-3 of B q)
    res = PC.consolidation_column(sim, Q, FLUID, 16 * par["t_wave_s"], profile_times=[16 * par["t_wave_s"]],
                                  slabs=4, top="sealed")
    # mass is conserved in a sealed column: nothing drained
    assert res["drained_volume_m2"] == 0.0
    assert abs(res["fluid_balance_m2"]) <= 1e-10 * par["porosity"] * par["H_m"] * par["W_m"]
    p = res["pressure_profiles_pa"][-1]
    B = pe["B"]
    # tolerance: the nonlinearity of the skeleton and of the pore-area coupling between the steps (1 - B) q and q
    # carried through B = b M / (b M + E) (dB/B = (1 - B)(db/b - dE/E)), plus the terms the linear storage
    # drops, p / Kf and the relative pore-volume change b eps / phi
    eps = (1.0 - B) * Q / pe["E_oed_pa"]
    dE = abs(pe["E_oed_pa"] / par["E_oed_pa"] - 1.0)
    db = abs(pe["volume_coupling"] / par["volume_coupling"] - 1.0)
    tol = (1.0 - B) * (dE + db) + B * Q / FLUID["bulk_modulus"] + pe["volume_coupling"] * eps / pe["porosity"]
    assert np.all(np.abs(p / (B * Q) - 1.0) <= tol), (p / (B * Q), tol)
    # the top platen's fluid share of the load is the same B (the fluid pushes it with p W)
    assert res["top_fluid_share"][-1] == pytest.approx(B, rel=tol)


def test_drained_column_settles_to_dry_settlement(column):
    par = PC.measure_parameters(column, Q, FLUID)
    tv_end = 2.5
    sim = PC.copy_column(column)
    res = PC.consolidation_column(sim, Q, FLUID, tv_end * par["Tc_s"], slabs=4, records=50)
    assert abs(res["fluid_balance_m2"]) <= 1e-10 * par["porosity"] * par["H_m"] * par["W_m"]
    s_dry = par["s_final_m"]          # dry copy, the same dead load step at once, relaxed
    # the drained settlement of a frictional packing depends on the loading path (a consolidating skeleton takes
    # its load gradually and from the top down): bounded above by the sudden dry step (the most sliding) and
    # below by its reversible part, the elastic rebound when that step is taken off again
    c = PC.copy_column(column)
    pl = c.effects[0]
    pl.load_pa += Q
    PC.relax(c)
    y1 = float(pl.y[1])
    pl.load_pa -= Q
    PC.relax(c)
    s_el = float(pl.y[1]) - y1
    # Terzaghi's remaining consolidation at Tv_end (first term, 8 / pi^2 exp(-pi^2 Tv / 4))
    rest = 8.0 / math.pi ** 2 * math.exp(-math.pi ** 2 * tv_end / 4.0)
    s_end = res["settlement_m"][-1]
    assert (1.0 - rest) * s_el <= s_end <= s_dry, (s_end / s_dry, s_el / s_dry, rest)
    # the settlement grows monotonically under the dead load once the platen is on the fluid (no bounce)
    s = res["settlement_m"][len(res["settlement_m"]) // 10:]
    assert np.all(np.diff(s) >= -1e-3 * s_dry)
    # the quasi-static condition the scene was built with: consolidation time >> wave transit
    assert par["Tc_over_t_wave"] > 5


def _terzaghi_slab(tv, z0, z1, terms=400):
    """Terzaghi's p / p0 averaged over heights [z0, z1] H above the sealed base, drained at the top:
    p / p0 = sum 2 / M sin(M xi) exp(-M^2 Tv), M = (2m + 1) pi / 2, xi = 1 - z (depth below the drained top)."""
    a, b = 1.0 - z1, 1.0 - z0
    s = 0.0
    for m in range(terms):
        M = (2 * m + 1) * math.pi / 2
        s += 2 / M * (math.cos(M * a) - math.cos(M * b)) / (M * (b - a)) * math.exp(-M * M * tv)
    return s


def test_drained_column_early_pressure_is_undrained(column):
    from workflows.jobs.multiscale_columns import layer_moduli

    par0 = PC.measure_parameters(column, Q, FLUID)
    # viscosity raised so that Tc = 400 wave transits: at Tv = 0.03 the loading transient (12 transits) is over
    # while the drainage front is still ~2 sqrt(Tv) H = 0.35 H below the top
    fluid = dict(FLUID, viscosity=FLUID["viscosity"] * 400 * par0["t_wave_s"] / par0["Tc_s"])
    q_eff = (1.0 - par0["B"]) * Q                      # the skeleton's share of an undrained step
    pe = PC.measure_parameters(column, q_eff, fluid)
    # the undrained region is the bottom of the column, whose stiffness differs from the column's mean: the
    # sampling noise of the packing.  B of the bottom half and quarter from the layer moduli of the same dry step
    c = PC.copy_column(column)
    pl = c.effects[0]
    y0, h0 = c.grains.pos[:, 1].copy(), pl.height
    pl.load_pa += q_eff
    PC.relax(c)
    r_med = float(np.median(c.grains.radius))
    E_b = [pe["E_oed_pa"]] + [layer_moduli(y0 - pl.y[0], c.grains.pos[:, 1] - y0, h0, h0 - pl.height, q_eff, n,
                                           r_med)[0] for n in (2, 4)]
    bM = pe["volume_coupling"] * pe["M_pa"]
    Bs = [bM / (bM + E) for E in E_b]
    tv = 0.03
    res = PC.consolidation_column(PC.copy_column(column), Q, fluid, tv * pe["Tc_s"], profile_times=[tv * pe["Tc_s"]],
                                  slabs=4)
    p_base = res["pressure_profiles_pa"][-1][0] / Q
    terz = _terzaghi_slab(tv, 0.0, 0.25)              # drainage has barely reached the bottom slab
    # tolerance of B itself as in the sealed test: the storage terms the linear theory drops
    eps = q_eff / pe["E_oed_pa"]
    tol = pe["B"] * Q / fluid["bulk_modulus"] + pe["volume_coupling"] * eps / pe["porosity"]
    assert min(Bs) * terz * (1 - tol) <= p_base <= max(Bs) * (1 + tol), (p_base, Bs, terz)
