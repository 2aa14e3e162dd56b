"""Threading-layer choice and the serial/parallel decision of the DEM (grainscale.threads).

Expectations: the layer priority puts omp first and tbb last unless the user chose (numba's default puts tbb
first, whose short parallel regions made 2 threads slower than one: benchmarks/results/dem.md); importing the
package writes nothing to the environment; GOMP_SPINCOUNT is added only where the user set no OpenMP waiting;
the serial/parallel decision follows the injected step times (parallel only when faster by the margin) and is
taken once per size class.  No wall clock is timed here.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import grainscale.threads as T
from grainscale.contacts import ContactModel
from grainscale.simulation import Simulation
from grainscale.state import Grains, PeriodicCell


def _clean_env():
    return {k: v for k, v in os.environ.items()
            if not k.startswith(("NUMBA_THREADING_LAYER", "OMP_", "GOMP_"))}


def _run(code, env):
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_import_writes_no_environment():
    code = ("import json, os; e = dict(os.environ); import grainscale, grainscale.integrate, "
            "grainscale.simulation, grainscale.threads, grainscale.packing, grainscale.labtests, "
            "grainscale.calibration; print(json.dumps({'same': dict(os.environ) == e}))")
    assert _run(code, _clean_env())["same"]


def test_layer_settings():
    prio, env = T.layer_settings({})
    assert prio[0] == "omp" and prio[-1] == "tbb" and env == {"GOMP_SPINCOUNT": T.GOMP_SPINCOUNT_DEFAULT}
    # the user's choices are kept: a named layer or priority, an OpenMP waiting policy or spin count
    assert T.layer_settings({"NUMBA_THREADING_LAYER": "tbb"}) == (None, {})
    assert T.layer_settings({"NUMBA_THREADING_LAYER": "omp"})[0] is None
    assert T.layer_settings({"NUMBA_THREADING_LAYER_PRIORITY": "tbb omp workqueue"}) == (None, {})
    assert T.layer_settings({"OMP_WAIT_POLICY": "PASSIVE"}) == (list(T.PREFERRED_LAYERS), {})
    assert T.layer_settings({"GOMP_SPINCOUNT": "10"}) == (list(T.PREFERRED_LAYERS), {})


def test_simulation_launches_preferred_layer():
    """End to end in a fresh process: the layer in use is the first of omp, workqueue that loads (never tbb,
    even where tbb is installed), and GOMP_SPINCOUNT is added for omp."""
    code = ("import json, os, numpy as np; from grainscale.simulation import Simulation; "
            "from grainscale.state import Grains, PeriodicCell; import numba\n"
            "g = Grains.create(np.array([[1e-3, 1e-3], [3.1e-3, 1e-3]]), np.array([1e-3, 1e-3]))\n"
            "s = Simulation(g, PeriodicCell.rectangle(6e-3, 6e-3), gravity=None, parallel=True); s.step(2)\n"
            "try:\n    import numba.np.ufunc.omppool; exp = 'omp'\nexcept ImportError:\n    exp = 'workqueue'\n"
            "print(json.dumps({'layer': numba.threading_layer(), 'expected': exp, "
            "'spin': os.environ.get('GOMP_SPINCOUNT')}))")
    out = _run(code, _clean_env())
    assert out["layer"] == out["expected"] != "tbb"
    assert out["spin"] == (T.GOMP_SPINCOUNT_DEFAULT if out["layer"] == "omp" else out["spin"])


def test_decision_from_injected_timings(monkeypatch):
    assert T.decide(1.0, 0.5)
    assert not T.decide(1.0, 1.0 - 0.5 * T.PARALLEL_MARGIN)     # within the margin: serial
    assert not T.decide(1.0, 1.75)                               # 2 threads slower than one: serial
    with pytest.raises(ValueError, match="expected > 0 s"):
        T.decide(0.0, 1.0)
    monkeypatch.setattr(T, "decisions", {})
    monkeypatch.setattr(T, "choose_layer", lambda: None)
    monkeypatch.setattr(T.numba, "get_num_threads", lambda: 2)
    calls = []

    def measure(times):
        return lambda n: calls.append(n) or times

    assert T.parallel_pays(2000, measure((1e-3, 1.75e-3))) is False
    assert T.parallel_pays(2047, measure((1e-3, 1e-4))) is False     # same size class: cached, not measured
    assert T.parallel_pays(10000, measure((1e-3, 0.66e-3))) is True
    assert calls == [2000, 10000]
    monkeypatch.setattr(T.numba, "get_num_threads", lambda: 1)
    assert T.parallel_pays(10000, measure((1e-3, 1e-4))) is False    # one thread: serial, no measurement
    assert calls == [2000, 10000]


def test_auto_simulation_takes_the_pinned_path(monkeypatch):
    monkeypatch.setattr(T, "decisions", {})
    monkeypatch.setattr(T.numba, "get_num_threads", lambda: 2)
    cell = PeriodicCell.rectangle(6e-3, 6e-3)
    for flag in (False, True):
        T.pin(2, flag)
        g = Grains.create(np.array([[1e-3, 1e-3], [3.1e-3, 1e-3]]), np.array([1e-3, 1e-3]))
        assert Simulation(g, cell, ContactModel(), gravity=None, parallel="auto").parallel is flag
    with pytest.raises(ValueError, match="expected True, False or 'auto'"):
        Simulation(g, cell, ContactModel(), gravity=None, parallel="yes")
