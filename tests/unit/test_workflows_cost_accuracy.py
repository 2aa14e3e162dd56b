"""The cost-accuracy job: its error budget arithmetic, and a small run end to end."""
import h5py
import numpy as np
import pytest

import workflows.api as api
from workflows.jobs.cost_accuracy_job import error_budget


def test_error_budget_sums_each_knobs_cheapest_change():
    # Hand-built runs (knob, value, wall s, settlement err, pressure err); the reference of each knob leads its
    # block.  Knob 0: cheapest (2 s) moves the errors by 0.01 / 0.02 and saves 8 s; knob 1: cheapest (0.5 s)
    # moves them by 0.03 / 0.00 and saves 0.5 s; a knob whose only other setting went unstable (-1) is skipped.
    runs = np.array([[0, 1, 10.0, 0.02, 0.04],
                     [0, 4, 2.0, 0.03, 0.06],
                     [0, 2, 5.0, 0.025, 0.05],
                     [1, 80, 1.0, 0.02, 0.04],
                     [1, 5, 0.5, 0.05, 0.04],
                     [2, 1.2, 1.0, 0.02, 0.04],
                     [2, 2.2, 0.9, -1.0, -1.0]])
    b = error_budget(runs)
    # exact arithmetic of the stated model (module docstring), to round-off
    assert b["rows"].shape == (2, 6)
    assert b["budget_settlement_linear"] == pytest.approx(0.02 + 0.01 + 0.03, abs=1e-12)
    assert b["budget_settlement_rss"] == pytest.approx(0.02 + np.hypot(0.01, 0.03), abs=1e-12)
    assert b["budget_pressure_linear"] == pytest.approx(0.04 + 0.02 + 0.0, abs=1e-12)
    # settlement error removed per second: knob 0 0.01 / 8 s, knob 1 0.03 / 0.5 s -> knob 1 is the best buy
    assert b["rows"][0, 5] == pytest.approx(0.01 / 8, abs=1e-12)
    assert b["best_knob"] == "continuum_ny"


def test_small_cost_accuracy_run_writes_budget_and_figure(tmp_path):
    # A tiny column (40 grains, 300 DEM steps) with every knob at two settings: the job must record every run
    # and the budget, from results.h5 the report must rebuild its figure.  (Accuracy figures of the shipped
    # scene: benchmarks/results/multiscale.md.)
    over = {"packing": {"grains": 40},
            "multiscale": {"max_steps": 300, "slabs": 2, "profile_tv": [0.5]},
            "continuum": {"ny": 10, "n_out": 20},
            "cost_accuracy": {"pressure_every": [1, 2], "continuum_ny": [10, 4], "continuum_growth": [1.2, 2.0],
                              "parameter_grains": [40, 30], "parameter_seeds": [2, 1]}}
    res = api.run_scene("cost-accuracy", tmp_path, overrides=over, progress=False)
    with h5py.File(res, "r") as f:
        runs = f["cost_accuracy/runs"][()]
        # 2 settings x 5 knobs, every error finite and in [0, 1] (or -1 for an unstable setting)
        assert runs.shape == (10, 5)
        assert set(runs[:, 0].astype(int)) == {0, 1, 2, 3, 4}
        ok = runs[:, 3] >= 0
        assert np.all((runs[ok, 3] <= 1.0) & (runs[ok, 4] >= 0))
        a = f["cost_accuracy"].attrs
        assert a["budget_settlement_linear"] >= a["reference_settlement_err"]
        assert str(a["best_knob"]) in ("pressure_every", "continuum_ny", "continuum_growth", "parameter_grains",
                                       "parameter_seeds")
    assert (tmp_path / "report" / "cost_accuracy.png").exists()
