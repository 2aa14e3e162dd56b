"""Gas clusters of the two-fluid model (grainscale.two_phase, grainscale.gas_clusters): a cluster that splits by
snap-off stays stable, conserves water and gas, and its pieces follow their own ideal-gas laws; a throat that
closes while a meniscus sits in it (gas-water) or while gas fills it (gas-gas)."""
import numpy as np
import pytest

from grainscale.gas_clusters import label_clusters, redistribute_amounts
from grainscale.two_phase import TwoPhaseEffect, meniscus_forces_pores
from workflows.jobs.fluid_job import dense_packing

P_REF = 1e5


def _ideal_gas_residual(tp):
    """max_c |(p_ref + p_c) V_c - A_c| / A_c over the clusters in use."""
    V = tp.cluster_volumes()
    A = tp.clusters.amount
    use = V > 0
    return float(np.max(np.abs((tp.p_ref + tp.cl_p[use]) * V[use] - A[use]) / A[use]))


def test_label_and_redistribute_hand_built():
    # Hand-built chain of 5 pores 0-1-2-3-4 (throats t0..t3), pores 0..3 gas, pore 0 the injector; throat t1
    # (1-2) not open: clusters {0, 1} (label 0, the injector's) and {2, 3} (label 1); pore 4 water (-1).
    th = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    phase = np.array([1, 1, 1, 1, 0], dtype=np.int8)
    lab = np.zeros(5, dtype=np.int64)
    nc = label_clusters(th, phase, np.array([True, False, True, True]), np.array([0]), lab)
    assert nc == 2 and lab.tolist() == [0, 0, 1, 1, -1]
    # Split of one old cluster {0,1,2,3} with amount 10 into volumes 1+1 and 3+5: amounts 10 * 2/10 and 10 * 8/10
    # (shares by volume: the pieces keep the parent's pressure); exact sums of a few terms, tolerance rounding.
    area = np.array([1.0, 1.0, 3.0, 5.0, 7.0])
    out = np.zeros(2)
    lost = redistribute_amounts(np.array([0, 0, 0, 0, -1]), np.array([10.0]), lab, area, out)
    assert lost == 0.0 and np.allclose(out, [2.0, 8.0], rtol=1e-15)
    # Merge back: both old clusters into one new: amounts add.
    out1 = np.zeros(1)
    redistribute_amounts(lab, out, np.array([0, 0, 0, 0, -1]), area, out1)
    assert out1[0] == pytest.approx(10.0, rel=1e-15)


@pytest.fixture(scope="module")
def haines():
    # Deterministic split: grains fixed, gas injected at the base with injection="rate" and zero rate from
    # 20 kPa (gauge).  The first invasion (a Haines jump into a large pore) drops the injector cluster's pressure
    # by the ideal-gas law (A fixed, V up ~20 %) to ~0.1 kPa, below half the entry pressure (~1 kPa) of the
    # throats the gas just passed: they snap off (f_s = 0.5) and the invaded pores become separate clusters.
    sim = dense_packing(grains=150, radius_m=1e-4, compaction_stress_pa=1e5, seed=5)
    sim.grains.fixed[:] = True
    sim.grains.vel[:] = 0.0
    tp = TwoPhaseEffect(water="flow", injection="rate", rate=0.0, reference_pressure=P_REF,
                        initial_gas_pressure=2e4, residual_aperture=1e-5, snap_off_fraction=0.5)
    sim.effects.append(tp)
    tp.setup(sim)
    A0 = tp.amount
    sim.step(3)
    return sim, tp, A0


def test_split_cluster_conserves_and_shares_pressure(haines):
    sim, tp, A0 = haines
    assert tp.n_snapoffs >= 1 and tp.n_clusters >= 2 and tp.n_splits >= 1
    assert np.all(np.isfinite(tp.cl_p)) and np.all(np.isfinite(tp.p_w))
    # gas: no injection acts (rate 0), so sum_c A_c = A_start; the split shares the amount by volume.
    # Tolerance: rounding of sums of a few hundred terms (1e-12 relative).
    assert abs(tp.clusters.amount.sum() - A0) <= 1e-12 * A0
    assert abs(tp.gas_balance()) <= 1e-12 * A0
    # every cluster obeys (p_ref + p_c) V_c = A_c (rounding)
    assert _ideal_gas_residual(tp) <= 1e-12
    # the pieces were cut from one cluster at one pressure and nothing has changed their volumes since (grains
    # fixed): all pressures equal (rounding, 1e-9 relative to p_ref)
    assert np.ptp(tp.cl_p) <= 1e-9 * P_REF
    # the snap-off criterion: every throat that the gas passed and that is now closed has p_c - p_w < f_s pc_t,
    # and every open gas-gas throat is above it (exact comparisons)
    a, b = tp.net.th_tri.T
    gg = (tp.phase[a] == 1) & (tp.phase[b] == 1) & ~(tp._is_inj[a] & tp._is_inj[b])
    passed = np.asarray(tp.invaded_throat)
    closed = passed[~tp.clusters.open[passed]]
    assert closed.size >= 1
    pg = tp.gas_pore_pressure()
    pws = tp._water_side()
    assert np.all(np.maximum(pg[a[closed]], pg[b[closed]]) - pws[closed] < 0.5 * tp.pc_entry[closed])
    op = gg & tp.clusters.open
    assert np.all(pg[a[op]] - pws[op] >= 0.5 * tp.pc_entry[op])
    # water: exactly conserved (sum m + drained + displaced = start; 1e-12 of the start, rounding)
    assert abs(tp.water_balance()) <= 1e-12 * tp.water0


def test_split_clusters_follow_their_own_gas_law(haines):
    sim, tp, A0 = haines
    pores = np.asarray(tp.invaded_order)
    lab = tp.clusters.label
    det = np.unique(lab[pores][lab[pores] > 0])
    assert det.size >= 1
    A_det = tp.clusters.amount[det].copy()
    p_det = tp.cl_p[det].copy()
    # 1) inject at a rate that raises the injector cluster's pressure by 200 Pa in 5 steps (A_0 += p_ref Q dt,
    #    V_0 fixed), below the entry pressures (~1 kPa) of the snapped throats, so nothing reconnects: the
    #    detached clusters keep their amounts and pressures exactly, the injector cluster's pressure rises by
    #    exactly 200 Pa (rounding: 1e-9 relative to p_ref).
    V0 = tp.cluster_volumes()[0]
    p0 = tp.p_gas
    tp.rate = 200.0 * V0 / (P_REF * 5 * sim.dt)
    n_before = len(tp.invaded_order)
    sim.step(5)
    assert len(tp.invaded_order) == n_before and tp.n_merges == 0
    assert tp.p_gas == pytest.approx(p0 + 200.0, abs=1e-9 * P_REF)
    lab = tp.clusters.label
    idx = [int(lab[p]) for p in pores if lab[p] > 0]
    assert np.array_equal(np.sort(tp.clusters.amount[idx]), np.sort(A_det))
    assert np.allclose(tp.cl_p[idx], np.sort(p_det)[0], rtol=0, atol=1e-9 * P_REF)
    assert abs(tp.gas_balance()) <= 1e-12 * A0
    # 2) squeeze one detached pore: move one of its grains 0.2 % of the mean radius towards its centroid (grains
    #    are fixed: the DEM does not move them back).  Its cluster keeps A_c, its volume drops, so its pressure
    #    rises to A_c / V_c - p_ref (ideal gas; rounding), while the injector cluster is not affected by it.
    tp.rate = 0.0
    j = int([p for p in pores if lab[p] > 0][0])
    cj = int(lab[j])
    Aj = float(tp.clusters.amount[cj])
    pj = float(tp.cl_p[cj])
    verts = tp.net.tris[j]
    g = int([tp.net.vgrain[v] for v in verts if tp.net.vgrain[v] >= 0][0])
    cen = tp.geo.centroids()[j]
    d = cen - sim.grains.pos[g]
    sim.grains.pos[g] += 2e-3 * sim.grains.radius.mean() * d / np.hypot(*d)
    sim.step(1)
    cj = int(tp.clusters.label[j])
    Vj = tp.cluster_volumes()[cj]
    assert tp.clusters.amount[cj] == pytest.approx(Aj, rel=1e-14)
    assert tp.cl_p[cj] == pytest.approx(Aj / Vj - P_REF, abs=1e-9 * P_REF)
    assert tp.cl_p[cj] > pj + 1.0          # it was squeezed: its pressure went up (by ~1e2 Pa here)
    assert abs(tp.cl_p[cj] - tp.p_gas) > 1.0
    assert abs(tp.water_balance()) <= 1e-12 * tp.water0


def _central_cluster(p_gas, seed=3, **kw):
    """Grains fixed; a gas cluster of the pores within 3 radii of the box centre at ``p_gas`` (imposed)."""
    sim = dense_packing(grains=150, radius_m=1e-4, compaction_stress_pa=1e5, seed=seed)
    sim.grains.fixed[:] = True
    sim.grains.vel[:] = 0.0
    wl = sim.boundary
    tmp = TwoPhaseEffect(water="passive", injector="y_min", pressure=0.0)
    tmp.setup(sim)
    c = tmp.geo.centroids()
    mid = np.array([0.5 * (wl.pos[0] + wl.pos[1]), 0.5 * (wl.pos[2] + wl.pos[3])])
    mask = np.hypot(*(c - mid).T) < 3e-4
    tp = TwoPhaseEffect(injector=mask, pressure=p_gas, outlet="y_max", rebuild_tol=0.0, **kw)
    tp.setup(sim)
    sim.effects.append(tp)
    return sim, tp


def _gap(tp, t):
    va, vb = tp.net.th_verts[t]
    return float(np.hypot(*(tp.geo.vpos[vb] - tp.geo.vpos[va])) - tp.geo.vrad[va] - tp.geo.vrad[vb])


def _close_throat(sim, tp, t, steps, overshoot=1.5):
    """Move the grain at vertex b of throat t towards the one at a by ``overshoot`` times the gap, in equal
    increments over ``steps`` steps; yield after each step."""
    va, vb = tp.net.th_verts[t]
    ga, gb = tp.net.vgrain[va], tp.net.vgrain[vb]
    d = sim.grains.pos[ga] - sim.grains.pos[gb]
    step = overshoot * _gap(tp, t) / steps * d / np.hypot(*d)
    for k in range(steps):
        sim.grains.pos[gb] += step
        sim.step(1)
        yield k


@pytest.mark.parametrize("water", ["passive", "flow"])
def test_throat_closes_under_meniscus(water):
    # Hard case: a throat that closes while a meniscus sits in it.  A gas-water throat between two grains
    # (gap ~0.05 r) is closed by moving one grain onto the other, 1.5 gaps in 20 steps (overlap 0.025 r at the
    # end), with the gas at 1.5 kPa (below every entry pressure on the front: no invasion).  Expected at every
    # step, from the stated model (two_phase docstring):
    #  * entry pressure 2 gamma / (max(c, 0) + w0) (rounding), 2 gamma / w0 once closed, and the throat is not
    #    invaded (p_g - p_w < entry pressure);
    #  * the meniscus force on each grain has magnitude gamma exactly (a line force along the arc's tangent):
    #    bounded however the throat closes; the pair's net meniscus force is c pc n (-> 0 as c -> 0, and
    #    reversed for overlapping grains, c < 0);
    #  * the fluid forces on grains + walls still sum to zero (1e-12 of p_g times the box width: rounding);
    #  * nothing is NaN; with the water solved ('flow'), water volume conserved (1e-12).
    # With water="flow" the grain moved by hand squeezes and stretches stiff water (Kf = 2.2 GPa) in tight
    # pores, so p_w jumps by MPa and pc exceeds 2 gamma / c: the arc's half-angle is clipped (sin phi = +-1) and
    # the pair's net force is 2 gamma |sin phi| instead; the balance check is then not expected (the clipped
    # meniscus is not in Young-Laplace equilibrium), the bounds still are.
    sim, tp = _central_cluster(1500.0, water=water)
    net = tp.net
    a, b = net.th_tri.T
    va, vb = net.th_verts.T
    gaps = np.array([_gap(tp, t) for t in range(net.n_throats)])
    men = np.nonzero((tp.phase[a] != tp.phase[b]) & (net.vgrain[va] >= 0) & (net.vgrain[vb] >= 0) & (gaps > 0)
                     & (gaps < 0.1e-4))[0]
    t = int(men[0])
    gam, w0 = tp.gamma, tp.w0
    only = np.zeros(net.n_throats, bool)
    only[t] = True
    seen_closed = False
    for _ in _close_throat(sim, tp, t, 20):
        assert tp.n_rebuilds == 0
        c = _gap(tp, t)
        assert tp.pc_entry[t] == pytest.approx(2 * gam / (max(c, 0.0) + w0), rel=1e-12)
        seen_closed |= c < 0
        assert np.all(np.isfinite(tp.p_w)) and np.all(np.isfinite(tp.cl_p))
        if tp.phase[a[t]] == tp.phase[b[t]]:
            # only with water="flow": the suction behind the moving grain drew the gas through (checked: it
            # obeyed the entry pressure of the throat at the time)
            assert water == "flow" and np.all(np.asarray(tp.invaded_dp) > np.asarray(tp.invaded_pc))
            continue
        f = np.zeros((sim.grains.n, 2))
        tq = np.zeros(sim.grains.n)
        wf = np.zeros((4, 2))
        meniscus_forces_pores(net.th_tri[only], net.th_verts[only], tp.geo.vpos, tp.geo.vrad, net.vgrain,
                              net.vwall, tp.geo.centroids(), tp.phase, tp.pore_pressure(), gam, f, tq, wf)
        fa, fb = f[net.vgrain[va[t]]], f[net.vgrain[vb[t]]]
        assert np.hypot(*fa) == pytest.approx(gam, rel=1e-12) and np.hypot(*fb) == pytest.approx(gam, rel=1e-12)
        pc = tp.p_gas - tp.p_w[a[t] if tp.phase[a[t]] == 0 else b[t]]
        sphi = float(np.clip(c * pc / (2 * gam), -1.0, 1.0))
        assert np.hypot(*(fa + fb)) == pytest.approx(2 * gam * abs(sphi), rel=1e-9, abs=1e-12 * gam)
        sim.grains.force[:] = 0.0
        sim.grains.torque[:] = 0.0
        sim.wall_force[:] = 0.0
        tp.add_forces(sim)
        tot = sim.grains.force.sum(axis=0) + sim.wall_force.sum(axis=0)
        assert np.all(np.isfinite(sim.grains.force)) and np.all(np.isfinite(tp.p_w))
        # water pressures move a little here (the closing grain squeezes water pores): the balance holds for
        # any pressures, since each meniscus cancels the chord-rule imbalance of its own pc
        if tp.n_clipped == 0:
            assert np.abs(tot).max() <= 1e-12 * tp.p_gas * sim.boundary.width
        else:       # bounded: each clipped meniscus leaves at most |pc c| - 2 gamma unbalanced
            assert water == "flow" and np.all(np.isfinite(tot))
    assert seen_closed and tp.pc_entry[t] == pytest.approx(2 * gam / w0, rel=1e-12)
    if water == "passive":      # uniform p_w = 0 < p_g - pc on the front: nothing may invade
        assert len(tp.invaded_order) == 0 and tp.n_clipped == 0
    else:                       # the implicit water solve conserves water exactly (passive water is drained)
        assert abs(tp.water_balance()) <= 1e-12 * tp.water0


def test_gas_throat_closed_by_grains_snaps_off_and_splits():
    # Grain motion closes a gas-gas throat: the gas first invades a few pores (imposed 3.5 kPa, grains fixed,
    # passive water); then the grains of a throat the gas passed are pushed together (1.2 gaps in 20 steps).
    # Its entry pressure 2 gamma / w rises past p_g / f_s = 7 kPa (at the latest at closure, 2 gamma / w0 =
    # 1.4e4 kPa), so it snaps off; the invaded pore beyond it has no other gas neighbour, so it becomes its own
    # cluster with amount (p_ref + p_g) V at the snap-off (the parent's pressure).  Squeezed further, its
    # pressure follows A / V - p_ref and rises above the injector's imposed 3.5 kPa; when it exceeds the entry
    # pressure of the closing throat the gas vents back into the injector's cluster (the two merge), which
    # snaps off again at 3.5 kPa.  Expected: at the split the amount is (p_ref + 3500) V (rounding); between
    # merges the detached amount is constant (1e-14) and its pressure is A / V - p_ref (1e-9 p_ref, rounding);
    # gas balance (injection booked) and every cluster's ideal-gas law to rounding; pressures finite.
    sim, tp = _central_cluster(3500.0, water="passive")
    sim.step(1)
    net = tp.net
    a, b = net.th_tri.T
    va, vb = net.th_verts.T
    inv = np.asarray(tp.invaded_order)
    thr = np.asarray(tp.invaded_throat)
    assert inv.size >= 2 and tp.n_clusters == 1
    # the passed throat of smallest gap between two grains whose far pore has no other gas neighbour (the
    # smallest gap: closing it moves one grain least, so no other throat of the cluster closes first)
    cand = []
    for j, t in zip(inv, thr):
        nb = np.r_[b[a == j], a[b == j]]
        if (tp.phase[nb] == 1).sum() == 1 and net.vgrain[va[t]] >= 0 and net.vgrain[vb[t]] >= 0:
            cand.append((_gap(tp, t), int(j), int(t)))
    assert cand
    _, j, t = min(cand)
    split_at = None
    prev = None            # (n_merges, amount) of j's detached cluster at the previous step
    separate = 0
    for k in _close_throat(sim, tp, t, 20, overshoot=1.2):
        assert np.all(np.isfinite(tp.cl_p)) and _ideal_gas_residual(tp) <= 1e-12
        assert abs(tp.gas_balance()) <= 1e-12 * tp.clusters.amount.sum()
        cj = int(tp.clusters.label[j])
        if cj == 0:
            assert split_at is None           # once cut, the pore stays cut (the throat keeps closing)
            continue
        Aj, Vj = float(tp.clusters.amount[cj]), float(tp.cluster_volumes()[cj])
        if split_at is None:
            split_at = k
            assert not tp.clusters.open[t] and tp.n_snapoffs >= 1 and 3500.0 < 0.5 * tp.pc_entry[t]
            assert Aj == pytest.approx((P_REF + 3500.0) * Vj, rel=1e-12)
        elif prev[0] == tp.n_merges:          # no venting since the last step: amount kept, pressure A / V
            assert Aj == pytest.approx(prev[1], rel=1e-14)
            assert tp.cl_p[cj] == pytest.approx(Aj / Vj - P_REF, abs=1e-9 * P_REF)
            separate += tp.cl_p[cj] > 3500.0 + 100.0
        prev = (tp.n_merges, Aj)
    assert split_at is not None and split_at < 15
    assert separate >= 3 and tp.p_gas == 3500.0


def test_splitting_clusters_stable_with_moving_grains():
    # Grains free under a 10 kPa confining stress (servo walls), water solved implicitly ("flow", drained top),
    # gas injected at the base at a constant rate (ideal gas, A_0 += p_ref Q dt).  The moving grains open and
    # close gas throats: clusters split by snap-off and merge again when a cluster's pressure exceeds a closed
    # throat's entry pressure (hundreds of each in 500 steps).  Expected: stable (finite pressures and forces),
    # water conserved (1e-12 of the start: rounding), gas conserved with the injection booked (sum_c A_c = A_start
    # + p_ref Q t, 1e-12 relative: rounding of ~1e3 updates), every cluster on its ideal-gas law (1e-12).
    from workflows.jobs.fluid_job import PACKING
    from workflows.jobs.gas_invasion_job import _grain_sim_under_stress

    pk = dict(PACKING.defaults(), grains=150, radius_m=1e-5, compaction_stress_pa=1e4, normal_stiffness_n_per_m=1e7)
    sim = _grain_sim_under_stress(pk, 1e4, seed=2)
    tp = TwoPhaseEffect(water="flow", injector="y_min", injection="rate", initial_gas_pressure=0.0,
                        snap_off_fraction=0.5)
    sim.effects.append(tp)
    tp.setup(sim)
    sim.dt = min(sim.dt, tp.stable_dt(sim))
    # the rate that would take the injector pores alone to 80 kPa in 1500 steps
    tp.rate = tp.cluster_volumes()[0] * 8e4 / (P_REF * 1500 * sim.dt)
    n_max = 1
    for _ in range(5):
        sim.step(100)
        n_max = max(n_max, tp.n_clusters)
        assert np.all(np.isfinite(tp.cl_p)) and np.all(np.isfinite(sim.grains.force))
        assert np.all(np.isfinite(sim.grains.pos)) and np.all(np.isfinite(tp.p_w))
        assert abs(tp.water_balance()) <= 1e-12 * tp.water0
        assert abs(tp.gas_balance()) <= 1e-12 * tp.clusters.amount.sum()
        assert _ideal_gas_residual(tp) <= 1e-12
    assert tp.n_splits >= 1 and n_max >= 2 and len(tp.invaded_order) >= 5
    assert tp.gas_injected > 0


@pytest.mark.parametrize("snap", [0.0, 0.5])
def test_withdrawal_imbibition_and_trapping(snap):
    # Withdrawal: gas invades a few pores at 3.5 kPa (grains fixed, water solved, drained top), then the imposed
    # pressure is lowered in steps to 0.  With imbibition on (f_i = 1: a gas pore i with an outlet-connected
    # water neighbour refills when p_c - p_w < gamma / r_i, r_i = sqrt(V_i / pi)):
    #  * snap-off off: the gas recedes into the injector, every invaded pore turns back to water (p = 0 < gamma /
    #    r_i for every pore);
    #  * snap-off at 0.5: the throats the gas passed snap off first (at p < gamma / w, above gamma / r_i for a
    #    throat narrower than its pore), the pores beyond are cut off and stay as trapped bubbles (the last pore
    #    of a cluster cannot refill: insoluble gas) -- residual trapping.
    # Expected in both: after each step no pore is left that should have refilled (criterion, exact comparison),
    # each refilled pore met it; water conserved (1e-12 of the start: the refilled pores' water comes from the
    # outlet reservoir) and gas conserved with the injector's exchanges booked (1e-12 relative; rounding).
    P = {"p": 3500.0}
    sim, tp = _central_cluster(lambda t: P["p"], water="flow", snap_off_fraction=snap, imbibition_fraction=1.0)
    inj = tp._is_inj.copy()
    sim.step(1)
    n_inv = len(tp.invaded_order)
    assert n_inv >= 2 and len(tp.imbibed_order) == 0
    a, b = tp.net.th_tri.T
    for p in (3000.0, 2000.0, 1000.0, 500.0, 0.0):
        P["p"] = p
        k0 = len(tp.imbibed_order)
        sim.step(1)
        pc_imb = tp.gamma / np.sqrt(tp.geo.area / np.pi)
        for i in tp.imbibed_order[k0:]:
            assert p - tp.p_w[i] < pc_imb[i]
        # pending: a non-injector gas pore of cluster 0 (several pores) next to outlet-connected water below it
        esc = tp._escapes()
        lab = tp.clusters.label
        nbw = np.full(tp.net.n_pores, -np.inf)
        m = (tp.phase[a] == 1) & esc[b]
        np.maximum.at(nbw, a[m], tp.p_w[b[m]])
        m = (tp.phase[b] == 1) & esc[a]
        np.maximum.at(nbw, b[m], tp.p_w[a[m]])
        size = np.bincount(lab[lab >= 0])
        cand = (tp.phase == 1) & ~inj & np.isfinite(nbw) & (size[np.maximum(lab, 0)] > 1)
        pc_now = np.where(cand, tp.gas_pore_pressure() - np.where(cand, nbw, 0.0), np.inf)
        assert not np.any(pc_now < pc_imb)
        assert abs(tp.water_balance()) <= 1e-12 * tp.water0
        assert abs(tp.gas_balance()) <= 1e-12 * tp.clusters.amount.sum()
    beyond = (tp.phase == 1) & ~inj
    if snap == 0.0:
        assert not beyond.any() and len(tp.imbibed_order) == n_inv
        assert abs(tp.displaced_to_reservoir) <= 1e-12 * tp.water0     # all displaced water came back
    else:
        assert beyond.any() and tp.n_snapoffs >= 1
        assert np.all(tp.clusters.label[beyond] > 0)      # trapped: not connected to the injector
        # the trapped bubbles keep the pressure they were cut at (in this packing the throats snap at the 1 kPa
        # level: 1 kPa < f_s 2 gamma / w of them), while the injector is at 0 (grains fixed: volumes unchanged;
        # rounding)
        assert np.allclose(tp.cl_p[tp.clusters.label[beyond]], 1000.0, atol=1e-9 * P_REF) and tp.p_gas == 0.0
