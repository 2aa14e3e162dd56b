"""Regression: small deterministic runs against golden files written from a reviewed version of the code.

Tolerances: drainage sequences are integers and must match exactly.  The Terzaghi FE run and the 400-step DEM
run are deterministic floating-point computations; across BLAS/LLVM builds their results may differ by rounding
only, so we allow 1e-9 relative (about a million times double-precision epsilon, far below any physical change:
a changed time step, load or contact law moves these numbers by >1e-4).
"""
from pathlib import Path

import h5py
import numpy as np
import pytest

from golden_cases import CASES

GOLDEN = Path(__file__).parent / "golden"


def _golden(name):
    with h5py.File(GOLDEN / f"{name}.h5", "r") as f:
        return {k: f[k][()] for k in f}


def test_drainage_matches_golden_exactly():
    got, ref = CASES["drainage"](), _golden("drainage")
    assert np.array_equal(got["pore_seq"], ref["pore_seq"])
    assert np.array_equal(got["trapped"], ref["trapped"])
    assert 0 < ref["trapped"].sum() < ref["trapped"].size  # the case does trap some wetting phase


@pytest.mark.parametrize("name", ["terzaghi", "dem"])
def test_float_cases_match_golden(name):
    got, ref = CASES[name](), _golden(name)
    for key, value in ref.items():
        scale = np.max(np.abs(value))
        assert scale > 0
        np.testing.assert_allclose(got[key], value, rtol=0, atol=1e-9 * scale, err_msg=f"{name}/{key}")
