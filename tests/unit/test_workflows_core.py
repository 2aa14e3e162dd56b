"""Unit tests of the workflow core: scene schema, overrides, atomic results, checkpoints, CLI errors."""
import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from workflows.results import NonFiniteError, ResultsStore, load_flat, save_flat
from workflows.scenes import apply_overrides
from workflows.schema import REQUIRED, Key, SceneError, Section, validate_section

SEC = Section("fluid", [
    Key("bulk_modulus_pa", "float", 2.2e9, unit="Pa", lo=0.0, lo_open=True),
    Key("viscosity_pa_s", "float", 1e-3, unit="Pa s", lo=0.0, lo_open=True),
    Key("solver", "str", "auto", choices=("auto", "cg", "direct")),
    Key("steps", "int", REQUIRED, lo=1),
])


def test_schema_fills_defaults_and_converts_ints_to_floats():
    # defaults come from the Key declarations above; an int given for a float key is accepted as a float
    out = validate_section(SEC, {"steps": 3, "bulk_modulus_pa": 2})
    assert out == {"bulk_modulus_pa": 2.0, "viscosity_pa_s": 1e-3, "solver": "auto", "steps": 3}
    assert isinstance(out["bulk_modulus_pa"], float)


@pytest.mark.parametrize("data, fragments", [
    ({"steps": 1, "viscosity_pa_s": -1.0}, ["[fluid] viscosity_pa_s", "-1.0", "> 0", "Pa s"]),
    ({"steps": 1, "solver": "lu"}, ["[fluid] solver", "'lu'", "'cg'"]),
    ({"steps": 0}, ["[fluid] steps", ">= 1"]),
    ({"steps": 1, "bulk_modulus": 1.0}, ["[fluid] bulk_modulus", "unknown", "bulk_modulus_pa"]),
    ({}, ["[fluid] steps", "required"]),
    ({"steps": 1, "bulk_modulus_pa": float("nan")}, ["[fluid] bulk_modulus_pa", "nan"]),
    ({"steps": True}, ["[fluid] steps", "integer"]),
])
def test_schema_errors_name_key_value_and_expected_range(data, fragments):
    # the error contract of the developers' guide: the key, the bad value, the expected range and unit
    with pytest.raises(SceneError) as err:
        validate_section(SEC, data)
    for frag in fragments:
        assert frag in str(err.value)


def test_overrides_parse_toml_values_and_nest():
    raw = {"run": {"job": "x"}, "fluid": {"steps": 1}}
    out = apply_overrides(raw, ["fluid.steps=5", "fluid.solver=cg", "fluid.bulk_modulus_pa=1e9", "new.flag=true"])
    assert out["fluid"] == {"steps": 5, "solver": "cg", "bulk_modulus_pa": 1e9}
    assert out["new"] == {"flag": True}
    assert raw["fluid"] == {"steps": 1}  # the raw scene is not modified in place


def test_results_store_roundtrip_and_refuses_nan(tmp_path):
    store = ResultsStore(tmp_path / "results.h5")
    store.put("/a/x", np.arange(5.0), unit="m")
    store.attrs("/a", K_pa=1.5e9, name="demo")
    store.check("demo", 0.01, 0.02, True)
    store.flush()
    with h5py.File(tmp_path / "results.h5") as f:
        assert np.array_equal(f["a/x"][()], np.arange(5.0))
        assert f["a"].attrs["K_pa"] == 1.5e9 and f["a/x"].attrs["unit"] == "m"
        assert bool(f["checks/demo"].attrs["passed"])
    with pytest.raises(NonFiniteError):
        store.put("/bad", np.array([1.0, np.nan]))
    # no temporary files are left next to the results
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.h5"]


def test_atomic_write_keeps_old_file_when_writer_fails(tmp_path):
    # a writer that dies half way must leave the previous complete file in place (atomic replace)
    store = ResultsStore(tmp_path / "results.h5")
    store.put("/x", np.ones(3))
    store.flush()
    from workflows.results import atomic_h5

    def broken(f):
        f.create_dataset("y", data=np.zeros(2))
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        atomic_h5(tmp_path / "results.h5", broken)
    with h5py.File(tmp_path / "results.h5") as f:
        assert list(f.keys()) == ["x"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.h5"]


def test_checkpoint_roundtrip_nested(tmp_path):
    state = {"step": 12, "time": 0.5, "grains": {"pos": np.random.default_rng(0).random((4, 2))},
             "phase": "settle", "none": None}
    save_flat(tmp_path / "c.h5", state)
    back = load_flat(tmp_path / "c.h5")
    assert back["step"] == 12 and back["time"] == 0.5 and back["phase"] == "settle" and back["none"] is None
    assert np.array_equal(back["grains"]["pos"], state["grains"]["pos"])


def _cli(*args, cwd=None):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "workflows", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=300)


def test_cli_user_errors_exit_nonzero_without_traceback(tmp_path):
    res = _cli("run", "no-such-scene", "-o", str(tmp_path / "o"))
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and "no-such-scene" in res.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[run]\njob = 'nope'\n")
    res = _cli("check", str(bad))
    assert res.returncode == 2 and "[run] job" in res.stderr and "Traceback" not in res.stderr
    res = _cli("report", str(tmp_path / "missing"))
    assert res.returncode == 2 and "results.h5" in res.stderr


def test_cli_scenes_lists_builtin_scenes():
    res = _cli("scenes")
    assert res.returncode == 0
    from workflows.scenes import DEFAULT_SCENE, builtin_scenes

    names = builtin_scenes()
    assert DEFAULT_SCENE in names
    for name in names:
        assert name in res.stdout
