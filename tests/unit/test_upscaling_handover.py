"""The hand-over pieces of the blind chain: the platen-layer fit, the layered tables, the schedule and the blind
comparisons.  Analytic fields and tables, so every expectation is exact (to round-off)."""
import numpy as np
import pytest

from continuum.tables import StressTable
from upscaling.boundary_layers import piecewise_layer_moduli, summarize_boundary_layers
from upscaling.handover import column_layers, consolidation_coefficient, scaled_table, schedule
from workflows.jobs.blind_results import common_records, comparisons


def test_piecewise_layer_moduli_recover_a_three_layer_column():
    # A column of 6 mm with a 0.8 mm layer on each platen; strains 3e-3 (base), 2e-3 (interior), 4e-3 (top).
    # The displacement field is piecewise linear on exactly these edges, so the hat-function least-squares fit
    # is exact: the moduli q / strain come back to round-off (1e-9 relative).
    rng = np.random.default_rng(1)
    H, t, q = 6e-3, 8e-4, 2e4
    y = np.sort(rng.uniform(0.0, H, 2000))
    edges = np.array([0.0, t, H - t, H])
    strain = np.array([3e-3, 2e-3, 4e-3])
    u_e = -np.concatenate([[0.0], np.cumsum(strain * np.diff(edges))])
    E = piecewise_layer_moduli(y, np.interp(y, edges, u_e), edges, -u_e[-1], q)
    assert np.allclose(E, q / strain, rtol=1e-9)
    with pytest.raises(ValueError, match="did not compress"):
        piecewise_layer_moduli(y, -np.interp(y, edges, u_e), edges, u_e[-1], q)


def test_boundary_summary_has_nan_spread_for_one_seed_and_sample_std_for_more():
    s = [dict(seed=1, r_bottom=0.6, r_top=0.9, E_bottom_pa=3e6, E_interior_pa=5e6, E_top_pa=4.5e6,
              E_column_pa=4.6e6, thickness_m=8e-4, solid_fraction=0.82, k0=0.6)]
    one = summarize_boundary_layers(s)
    assert one["r_bottom"] == 0.6 and np.isnan(one["r_bottom_std"])
    two = summarize_boundary_layers(s + [dict(s[0], seed=2, r_bottom=0.8)])
    assert two["r_bottom"] == pytest.approx(0.7) and two["r_bottom_std"] == pytest.approx(np.sqrt(0.02))


def test_layers_scale_only_the_modulus_and_their_settlement_is_the_series_sum():
    # A constant table (E = 6 MPa): the layered column's drained strain under q is q/E in the interior and
    # q/(r E) in the platen layers, so the settlement is the series sum (exact for a linear material).
    tab = StressTable.constant(6e6, 1e-12, storage_factor=0.8, porosity=0.2, biot_modulus_pa=1.1e10,
                               stress_range_pa=(5e4, 2e5))
    lay = column_layers(tab, 6e-3, 8e-4, 0.5, 0.8)
    assert [round(b - a, 12) for a, b, _ in lay] == [8e-4, 6e-3 - 1.6e-3, 8e-4]
    q, base = 2e4, 1e5
    s = sum((b - a) * float(tb.strain_between(np.array([base]), np.array([base + q]), np.array([1.3e5]))[0])
            for a, b, tb in lay)
    assert s == pytest.approx(q * (8e-4 / 3e6 + 4.4e-3 / 6e6 + 8e-4 / 4.8e6), rel=1e-12)
    # the storage factor, porosity and permeability are those of the interior
    p0 = lay[0][2].evaluate(np.array([1e5]))
    assert p0["storage_factor"][0] == pytest.approx(0.8) and p0["porosity"][0] == pytest.approx(0.2)
    with pytest.raises(ValueError, match="ratio"):
        scaled_table(tab, -1.0)


def test_schedule_is_the_biot_consolidation_time():
    # c = (k / mu) / (b / E + 1 / M) with the table's values; Tc = H^2 / c (EQUATIONS.md, 1D Biot)
    tab = StressTable.constant(6e6, 1e-12, storage_factor=0.8, porosity=0.2, biot_modulus_pa=1.1e10,
                               stress_range_pa=(5e4, 2e5))
    c = consolidation_coefficient(tab, 1e5, 1.3e5, 1e-3)
    assert c == pytest.approx((1e-12 / 1e-3) / (0.8 / 6e6 + 1 / 1.1e10), rel=1e-12)
    sch = schedule(tab, 6e-3, 1e5, 1.3e5, 1e-3, 1.0, [0.1, 0.5, 2.0], 20)
    assert sch["Tc_s"] == pytest.approx(36e-6 / c, rel=1e-12)
    assert np.allclose(sch["profile_time_s"], [0.1 * sch["Tc_s"], 0.5 * sch["Tc_s"]])   # Tv = 2 is past the end


def test_blind_comparisons_of_two_columns_straddling_the_prediction():
    # Columns at +3 % and -1 % of the prediction: their mean is +1 %, the worst 3 %; pressures offset by
    # +-0.02 q and 0: mean 0.01 q (slab-wise), worst 0.02 q.  The band [0.98, 1.04] s holds both.
    t = np.linspace(0.0, 1.0, 11)
    s = 1.0 - np.exp(-3 * t)
    cols = [dict(time_s=t, settlement_m=1.03 * s), dict(time_s=t[:-1], settlement_m=0.99 * s[:-1])]
    tc, sc = common_records(cols)
    assert np.allclose(tc, t[:-1]) and np.allclose(sc[1], 0.99 * s[:-1])
    band = np.vstack([0.98 * s[:-1], 1.04 * s[:-1]])
    pc = np.full((2, 3), 0.5)
    pg = np.stack([pc + 0.02, pc.copy()])
    out = comparisons(tc, sc, s[:-1], band, pg, pc, 1.0, 1.0, 1.0, 1.0, 0.05, 0.02, 0.05)   # c = H = 1: Tv = t
    sel = tc >= 0.05
    assert out["settlement_mean"] == pytest.approx(0.01 * s[:-1][sel].max())
    assert out["settlement_worst"] == pytest.approx(0.03 * s[:-1][sel].max())
    assert out["pressure_mean"] == pytest.approx(0.01) and out["pressure_worst"] == pytest.approx(0.02)
    assert out["band_fraction"] == 1.0


def test_band_factor_is_the_student_t_prediction_interval_of_one_sample():
    # 95 % two-sided prediction interval for one new sample from m samples: t_{0.975, m-1} sqrt(1 + 1/m)
    # (t_{0.975, 4} = 2.7764, t_{0.975, 2} = 4.3027: Student-t tables); no spread is known from one seed
    from upscaling.handover import prediction_factor
    assert prediction_factor(5) == pytest.approx(2.7764 * np.sqrt(1.2), rel=1e-4)
    assert prediction_factor(3) == pytest.approx(4.3027 * np.sqrt(4 / 3), rel=1e-4)
    assert prediction_factor(1) == 0.0


def test_platen_ratio_band_moves_the_compliance_linearly_and_stays_positive():
    # 1/r -/+ n sd / r^2 (the delta method for 1/r): for r = 0.8, sd = 0.1, n = 3 the compliance 1.25 moves by
    # 0.46875; a spread larger than the ratio keeps the soft side positive and caps the stiff side (rigid layer)
    from upscaling.handover import _ratio_shift
    assert 1.0 / _ratio_shift(0.8, 0.1, -3.0) == pytest.approx(1.25 + 0.46875, rel=1e-12)
    assert 1.0 / _ratio_shift(0.8, 0.1, 3.0) == pytest.approx(1.25 - 0.46875, rel=1e-12)
    assert 0.0 < _ratio_shift(0.5, 1.0, -5.0) < 0.5 and _ratio_shift(0.5, 1.0, 5.0) == 1e3
