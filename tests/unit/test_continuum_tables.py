"""Unit tests of continuum.tables.StressTable: interpolation, clamping, branches, file round trip, errors."""
import logging

import h5py
import numpy as np
import pytest

from continuum.errors import MaterialError
from continuum.tables import StressTable, write_tables


def _table(virgin=False, **kw):
    s = np.geomspace(1e3, 1e6, 4)
    one = np.ones(4)
    v = StressTable(s, s / 0.01, 0.5 * one, one, 0.4 * one, 1e9 * one,
                    (1e-12 * 1e3 / s)[:, None, None] * np.eye(2)) if virgin else None
    args = dict(effective_stress_pa=s, constrained_modulus_pa=2e7 * (s / 1e4) ** 0.5, k0=0.4 * one,
                storage_factor=0.9 * one, porosity=np.linspace(0.45, 0.35, 4), biot_modulus_pa=5e9 * one,
                permeability_m2=np.array([np.diag([2e-12, 1e-12]) * (1e3 / x) for x in s]), virgin=v,
                preconsolidation_pa=3e4)
    args.update(kw)
    return StressTable(**args)


def test_interpolation_power_law_and_log_linear():
    t = _table()
    x = np.array([2e3, 5e4, 7e5])
    ev = t.evaluate(x)
    # E_oed and the permeability scale: power laws are exact under log-log interpolation
    assert np.allclose(ev["constrained_modulus_pa"], 2e7 * (x / 1e4) ** 0.5, rtol=1e-12)
    assert np.allclose(ev["permeability_m2"][:, 1, 1], 1e-12 * 1e3 / x, rtol=1e-12)
    assert np.allclose(ev["permeability_m2"][:, 0, 0], 2e-12 * 1e3 / x, rtol=1e-12)
    # porosity linear in log sigma' between the levels
    s = t.effective_stress_pa
    th = np.log(x[1] / s[1]) / np.log(s[2] / s[1])
    assert np.isclose(ev["porosity"][1], t.porosity[1] + th * (t.porosity[2] - t.porosity[1]), rtol=1e-12)


def test_clamping_warns_once(caplog):
    t = _table()
    with caplog.at_level(logging.WARNING, logger="continuum.tables"):
        lo = t.evaluate(np.array([10.0, -5.0]))
        t.evaluate(np.array([1.0]))
    assert np.allclose(lo["constrained_modulus_pa"], t.constrained_modulus_pa[0])   # held, not extrapolated
    assert sum("below the table range" in r.message for r in caplog.records) == 1


def test_compliance_inverse_and_branch_switch():
    t = _table(virgin=True)
    s0, smax = np.array([1e4]), np.array([3e4])
    # reloading to sigma'_max: int ds / (E_r); then virgin: a ln(s / s_max)  (closed forms of the power laws)
    e_r = 2.0 * 1e4 ** 0.5 / 2e7 * (np.sqrt(3e4) - np.sqrt(1e4))
    e = e_r + 0.01 * np.log(2.0)
    s1 = t.update_stress(s0, smax, np.array([e]))
    assert np.isclose(s1[0], 6e4, rtol=1e-10)
    assert np.isclose(t.strain_between(s0, s1, smax)[0], e, rtol=1e-10)
    # unloading from 6e4 (sigma'_max now 6e4) follows the reloading branch
    back = t.update_stress(s1, s1, np.array([-e_r]))
    assert back[0] < 6e4 and np.isclose(t.strain_between(back, s1, s1)[0], e_r, rtol=1e-10)
    assert t.branch(np.array([2e4, 3e4]), smax).tolist() == [False, True]
    assert np.isclose(t.properties(np.array([5e4]), smax)["constrained_modulus_pa"][0], 5e4 / 0.01)


def test_reader_writer_round_trip(tmp_path):
    t = _table(virgin=True, std={"constrained_modulus_pa": np.full(4, 1e5)})
    path = tmp_path / "results.h5"
    with h5py.File(path, "w") as f:
        write_tables(f.require_group("/upscaling/tables"), t)
    r = StressTable.from_results(path)
    for name in ("effective_stress_pa", "constrained_modulus_pa", "k0", "storage_factor", "porosity",
                 "biot_modulus_pa", "permeability_m2"):
        assert np.array_equal(getattr(r, name), getattr(t, name)), name
        assert np.array_equal(getattr(r.virgin, name), getattr(t.virgin, name)), name
    assert np.array_equal(r.std["constrained_modulus_pa"], np.full(4, 1e5))
    assert float(r.preconsolidation_pa) == 3e4
    # the band: positive quantities move multiplicatively, v exp(n s / v)
    up = r.shifted(1.0)
    assert np.allclose(up.constrained_modulus_pa, t.constrained_modulus_pa * np.exp(1e5 / t.constrained_modulus_pa))


def test_errors_name_dataset_and_value():
    with pytest.raises(MaterialError, match=r"effective_stress_pa\[2\] = 1000.0"):
        _table(effective_stress_pa=np.array([1e3, 1e4, 1e3, 1e6]))
    with pytest.raises(MaterialError, match=r"constrained_modulus_pa\[1\] = -5.*> 0 Pa"):
        _table(constrained_modulus_pa=np.array([1e6, -5e6, 1e7, 1e8]))
    with pytest.raises(MaterialError, match=r"storage_factor\[0\]"):
        _table(storage_factor=np.array([1.5, 1, 1, 1]))
    # repeated levels (a fixed preconsolidation stress, reached within the protocol's 0.5 % servo tolerance, in
    # any order) are one constant level
    one = StressTable(np.array([3.01e4, 2.99e4, 3.0e4]), np.array([1e6, 2e6, 3e6]), np.full(3, .5), np.ones(3), np.full(3, .4),
                      np.full(3, 1e9), np.full(3, 1e-12))
    assert one.n_levels == 1 and np.isclose(one.constrained_modulus_pa[0], 2e6)
