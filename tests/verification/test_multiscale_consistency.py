"""Consistency of the coupled grain model with Biot theory (a self-consistency check, not a blind validation:
the blind prediction of unseen columns is the default ``blind`` run's ``/checks``): the grain-scale consolidation
of a column and the continuum consolidation of the same column, run on the parameters measured on the same packing (E_oed from a drained load step, k from a
Darcy solve, M = Kf/phi, alpha = 1, and b, the pore area lost per unit strain in the same step), agree in
settlement and pore pressure.

The case is the default ``multiscale`` scene (200 grains, 2 x 14 grains, load 2e4 Pa on 1e5 Pa compaction, preloaded to
1.5 x the load and unloaded, E_oed from a 10-increment dry step, 4 continuum layers with the moduli measured from the
grain displacements, deterministic ``lu-pcg`` pressure solves, the continuum under the load history of the grain
column's wall).  Measured on it: settlement error 1.81 % of the final settlement (Tv >= 0.02), pressure error 1.94 % of
the load: the 2 % / 2 % cross-check tolerance is met by the default scene (its own /checks entries, PASS); seeds 1 and
2: 2.02 % / 1.99 % and 0.88 % / 1.29 %.  What each modelling choice is worth (settlement / pressure error, each step
adding to the ones before): b = 1 in c, 6.3 % / 10.6 %; the measured b, 3.3 % / 8.9 %; the PI servo and the preload,
2.9 % / 4.0 %; the gradual dry step and the layer moduli, 2.5 % / 2.5 %; the viscous shear of the throats (the chord
rule alone loses ~1 % of the load between top and base), local damping relative to the neighbours (PFC's holds 1.5-2 %
of the load against the creeping column) and slab means compared with slab means (the drained boundary pores are not in
the top slab), 1.8 % / 1.9 %.

The tests hold the 2 % cross-check tolerance on this case.  Margin against rounding-level differences between machines
(other BLAS or LLVM builds): perturbing one grain's position by 1e-15 or 1e-12 relative before the grain column moves
the figures by < 4e-7 (settlement) and 3e-5 (pressure), against margins of 1.9e-3 and 5.8e-4.  Another seed is another
sample, not a rounding difference, and the default seed is a favourable one: over seeds 0-9 the median error is 1.9 % /
3.5 % and only seeds 0 and 2 meet both targets (seed 1: 2.02 % / 1.99 %; benchmarks/results/multiscale.md, "Ten seeds").
What these tests hold is the default scene's figure.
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


def test_settlement_agrees_within_two_percent(default_run):
    # cross-check tolerance: settlement within 2 % of the final settlement at every time with Tv >= 0.02
    # (measured 1.81 %).  A wrong E_oed hand-over (K2D = lambda + G instead of lambda + 2G: s_final 33 % larger), one
    # modulus for the whole column (3.5 %), PFC's damping (2.15 %) or the chord rule without the throat shear (2.15 %)
    # would fail it.
    e = _checks(default_run)["crosscheck_settlement"]
    assert e <= 0.02, f"settlement cross-check {e:.4f} > 0.02"


def test_pressure_agrees_within_two_percent(default_run):
    # cross-check tolerance: pore pressure within 2 % of the load at the profile times, slab means on both scales
    # (measured 1.94 %).  PFC's damping (2.30 %) or the chord rule without the throat shear (2.21 %) would fail it.
    e = _checks(default_run)["crosscheck_pressure"]
    assert e <= 0.02, f"pressure cross-check {e:.4f} > 0.02"
