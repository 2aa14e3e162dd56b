"""Cross-scale validation (issue 8): the grain-scale consolidation of a column and the continuum consolidation of
the same column, run on the parameters measured on the same packing (E_oed from a drained load step, k from a
Darcy solve, M = Kf/phi, alpha = 1, and b, the pore area lost per unit strain in the same step), agree in
settlement and pore pressure.

The case is the default ``multiscale`` scene (200 grains, 2 x 14 grains, load 2e4 Pa on 1e5 Pa compaction,
preloaded to 1.5 x the load and unloaded, E_oed from a 10-increment dry step, 4 continuum layers with the moduli
measured from the grain displacements, deterministic ``lu-pcg`` pressure solves).  Measured on it (2026-12-13, second
session): settlement error 2.5 % of the final settlement (Tv >= 0.02), pressure error 2.5 % of the load; seeds
1 and 2: 2.7 % / 1.9 % and 1.1 % / 3.2 %.  History: 6.3 % / 10.6 % with b = 1 in c; 3.3 % / 8.9 % with b; 2.9 % /
4.0 % with the PI servo (the step load is really applied) and the preload (the column reloads nearly elastically
instead of contracting on its virgin branch, which had pushed the deep pressure 9-15 % above the load); then the
gradual dry step and the layer moduli.  The issue's 2 % / 2 % is NOT reached by this small column (the early deep
pressure of the grain column stays ~2 % below the continuum's); the test holds the bounds we can justify (below)
and keeps the 2 % target as the scene's own /checks entries (they report FAIL today; see the issue note).
"""
import h5py
import pytest

import workflows.api as api


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("msval")
    return api.run_scene("multiscale", out, overrides={"run": {"report": False}}, progress=False)


def _checks(path):
    with h5py.File(path, "r") as f:
        return {n: float(f[f"checks/{n}"].attrs["value"]) for n in ("crosscheck_settlement", "crosscheck_pressure")}


def test_settlement_agrees_within_justified_bound(default_run):
    # Bound 4 %: a regression bound, not theory: the measured 2.5 % (seeds 1, 2: 2.7 %, 1.1 %) plus a margin of
    # 1.5 %.  The run-to-run knobs moved it by 3e-4 (cost-accuracy: pressure_every 1..4).  A wrong E_oed
    # hand-over (K2D = lambda + G instead of lambda + 2G: s_final 33 % larger) or one modulus for the whole column
    # (3.5 %, seed 0) would be caught.
    e = _checks(default_run)["crosscheck_settlement"]
    assert e <= 0.04, f"settlement cross-check {e:.4f} > 0.04"


def test_pressure_agrees_within_justified_bound(default_run):
    # Bound 4 % of the load: the measured 2.5 % (seeds 1, 2: 1.9 %, 3.2 %) plus the slab-averaging noise of ~30
    # pores per slab (~1 %).  (Not derived from theory: a regression bound that keeps the reported gap from growing
    # unnoticed; it was 13 % while the measured value was 8.9 %, 7 % at 4.0 %.)
    e = _checks(default_run)["crosscheck_pressure"]
    assert e <= 0.04, f"pressure cross-check {e:.4f} > 0.04"
