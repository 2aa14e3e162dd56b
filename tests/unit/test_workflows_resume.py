"""A killed run resumes from its checkpoint and ends with the same results as an uninterrupted one.

The job here is a small explicit integration of dx/dt = -x (exact x(t) = exp(-t)) that checkpoints every step; a
'kill' is simulated by an exception part-way.  This tests the mechanism (api.run_scene, RunContext checkpoints,
ResultsStore) independently of any physics job.
"""
import json

import h5py
import numpy as np
import pytest

import workflows.api as api
import workflows.scenes as scenes
from workflows.registry import Job
from workflows.schema import Key, Section

SEC = Section("decay", [Key("steps", "int", 50, lo=1), Key("dt_s", "float", 0.02, unit="s", lo=0.0, lo_open=True)])


class Killed(RuntimeError):
    pass


KILL_AT = {"step": None}


def _run(ctx):
    p = ctx.scene["decay"]
    state = ctx.checkpoint_load() or {"step": 0, "x": 1.0, "history": np.zeros(p["steps"] + 1)}
    hist = np.array(state["history"], dtype=float)
    step, x = int(state["step"]), float(state["x"])
    hist[step] = x
    while step < p["steps"]:
        x = x * (1.0 - p["dt_s"])
        step += 1
        hist[step] = x
        ctx.checkpoint_save({"step": step, "x": x, "history": hist})
        if KILL_AT["step"] == step:
            raise Killed("simulated kill")
    ctx.results.put("/decay/x", hist)
    ctx.results.put("/decay/time_s", np.arange(p["steps"] + 1) * p["dt_s"])


def _report(h5, rep):
    rep.table("decay", ["final x"], [[float(h5["decay/x"][-1])]])


@pytest.fixture
def toy_job(monkeypatch):
    job = Job("decay", (SEC,), ("decay",), _run, _report, __name__)
    monkeypatch.setattr(scenes, "get_job", lambda name: job)
    monkeypatch.setattr(api, "get_job", lambda name: job)
    monkeypatch.setattr("workflows.registry.get_job", lambda name: job)
    return job


def test_resume_gives_same_results_as_uninterrupted(tmp_path, toy_job):
    scene = tmp_path / "decay.toml"
    scene.write_text('[run]\njob = "decay"\nname = "decay"\n[decay]\nsteps = 40\n')
    KILL_AT["step"] = None
    ref = api.run_scene(scene, tmp_path / "ref", progress=False)
    KILL_AT["step"] = 17
    with pytest.raises(Killed):
        api.run_scene(scene, tmp_path / "killed", progress=False)
    # the killed run left its checkpoint (the last good state) and no half-written results
    assert (tmp_path / "killed" / "checkpoint.h5").exists()
    KILL_AT["step"] = None
    res = api.run_scene(None, tmp_path / "killed", resume=True, progress=False)
    with h5py.File(ref) as a, h5py.File(res) as b:
        # bit-for-bit: the resumed run continues from the exact state (same floating-point sequence)
        assert np.array_equal(a["decay/x"][()], b["decay/x"][()])
        assert b.attrs["status"] == "complete"
        assert json.loads(b.attrs["scene_json"])["decay"]["steps"] == 40
    # explicit Euler of dx/dt=-x: x_n = (1-dt)^n exactly
    with h5py.File(ref) as a:
        assert a["decay/x"][-1] == pytest.approx((1 - 0.02) ** 40, rel=1e-12)
    assert not (tmp_path / "killed" / "checkpoint.h5").exists()
    assert (tmp_path / "killed" / "report" / "index.html").exists()
