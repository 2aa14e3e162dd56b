"""The CLI's error surface and progress: ``check`` makes the checks ``run`` makes, messages name the scene key and
the cause, exit statuses do not depend on ``--debug``, a closed stdout is quiet, interrupts tell the truth about
checkpoints, completed runs are not resumed by accident, ``--set`` examples name real keys, a job module that
cannot be imported is an error, and the long DEM stages report progress.

Expected values come from the rule each check states (plane-strain lambda = K2D - G; B > 1 exactly when
K3D < alpha (1 - alpha) M) or from the documented exit statuses of ``workflows.cli``; no tolerance is involved
except where stated.
"""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import workflows.api as api
import workflows.registry as registry
import workflows.scenes as scenes
from workflows import cli
from workflows.registry import Job, JobImportError
from workflows.schema import Key, Section

ROOT = Path(__file__).resolve().parents[2]


def _main(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------------------------------- check == run
BAD_SCENES = [
    # (scene, overrides, text the message must hold)
    ("pack", ['packing.radius_m={distribution="lognormal", median=1e-3, sigma=-0.2}'],
     ["[packing] radius_m", "sigma = -0.2", "0 <= sigma <= 2"]),
    ("pack", ['packing.radius_m={distribution="lognormall", median=1e-3, sigma=0.2}'],
     ["[packing] radius_m", "'lognormall'", "'lognormal'"]),
    ("pack", ["packing.load=no-such-packing.h5"], ["[packing] load", "no-such-packing.h5", "no such file"]),
    ("terzaghi", ["continuum.problem=custom", "continuum.mesh=no-such-mesh.msh"],
     ["[continuum] mesh", "no-such-mesh.msh", "no such file"]),
    ("layered-seafloor", ["seafloor.mesh=no-such-mesh.msh"], ["[seafloor] mesh", "no-such-mesh.msh"]),
]


@pytest.mark.parametrize("scene,over,text", BAD_SCENES, ids=["sigma<0", "misspelled", "load", "mesh", "seafloor"])
def test_check_rejects_what_run_rejects_and_run_leaves_no_folder(scene, over, text, tmp_path, capsys):
    sets = [a for o in over for a in ("--set", o)]
    code, _, err = _main(capsys, "check", scene, *sets)
    assert code == cli.EXIT_USER_ERROR
    for t in text:
        assert t in err
    out = tmp_path / "out"
    code, _, err_run = _main(capsys, "run", scene, "-o", str(out), *sets)
    assert code == cli.EXIT_USER_ERROR and err_run == err  # the same validation, the same message
    assert not out.exists()


# ------------------------------------------------------------------------------------------- Biot materials
@pytest.mark.parametrize("scene,K,G", [("terzaghi", 5.0, 5.5), ("mandel", 1.25, 1.5)])
def test_material_with_k_below_g_is_one_rule_in_every_scene(scene, K, G, capsys):
    # K < G in plane strain: lambda = K2D - G < 0 (exact, the solver's law).  The same rule in terzaghi (no
    # allow_textbook) and mandel (allow_textbook = true for its published set): rejected, naming the keys
    code, _, err = _main(capsys, "check", scene, "--set", f"continuum.shear_modulus_pa={G}")
    assert code == cli.EXIT_USER_ERROR
    assert f"[continuum] bulk_modulus_pa = {K:g}" in err and f"shear_modulus_pa = {G:g}" in err
    assert f"lambda = K - G = {K - G:.6g} Pa < 0 because K < G" in err
    assert "[continuum] allow_textbook" in err and "allow_textbook=True" not in err


def test_inconsistent_set_with_positive_lambda_names_the_scene_key_that_admits_it(capsys):
    # terzaghi (alpha 0.6, M 16) with G = 3.5: lambda = 5 - 3.5 = 1.5 >= 0, K3D = 1.5 + 2 (3.5)/3 = 3.833 below
    # alpha (1 - alpha) M = 3.84, so B > 1: rejected, and [continuum] allow_textbook = true admits it
    code, _, err = _main(capsys, "check", "terzaghi", "--set", "continuum.shear_modulus_pa=3.5")
    assert code == cli.EXIT_USER_ERROR
    assert "B = 1.0" in err and "set [continuum] allow_textbook = true" in err and "allow_textbook=True" not in err
    code, out, _ = _main(capsys, "check", "terzaghi", "--set", "continuum.shear_modulus_pa=3.5",
                         "--set", "continuum.allow_textbook=true")
    assert code == 0 and out.startswith("ok:")
    # the built-in Mandel scene's published set (B = 1.048, lambda = 0.5 Pa) stays admitted
    assert _main(capsys, "check", "mandel")[0] == 0


# ------------------------------------------------------------------------------------------- files, folders
def test_output_folder_that_cannot_be_one(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    for out, why in ((f, "is not a folder"), (f / "sub", "cannot be created")):
        code, _, err = _main(capsys, "run", "terzaghi", "-o", str(out))
        assert code == cli.EXIT_USER_ERROR
        assert f"output folder {out}" in err and why in err and "Errno" not in err
    assert f.read_text() == "x"


def test_binary_scene_file_is_named(tmp_path, capsys):
    p = tmp_path / "image.toml"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    code, _, err = _main(capsys, "check", str(p))
    assert code == cli.EXIT_USER_ERROR
    assert str(p) in err and "not a text file" in err and "codec" not in err


def test_closed_stdout_is_quiet():
    # the reader is gone before the first write: EPIPE on the write; exit 141 = 128 + SIGPIPE, nothing on stderr
    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run([sys.executable, "-m", "workflows", "scenes"], stdout=w, stderr=subprocess.PIPE,
                              cwd=ROOT, timeout=60)
    finally:
        os.close(w)
    assert proc.returncode == cli.EXIT_BROKEN_PIPE == 141
    assert proc.stderr == b""


def test_debug_only_adds_the_traceback(capsys):
    code, _, err = _main(capsys, "check", "no-such-scene")
    code_dbg, _, err_dbg = _main(capsys, "--debug", "check", "no-such-scene")
    assert code == code_dbg == cli.EXIT_USER_ERROR
    assert "Traceback" not in err and "Traceback" in err_dbg
    assert err.strip().splitlines()[-1] == err_dbg.strip().splitlines()[-1]


# ------------------------------------------------------------------------------ toy job: interrupts, resume
SEC = Section("toy", [Key("steps", "int", 3, lo=1), Key("interrupt_at", "int", -1, lo=-1),
                      Key("bad", "bool", False)])


def _toy_run(ctx):
    p = ctx.scene["toy"]
    if p["bad"]:
        raise ValueError("[toy] bad = true: expected false")
    for step in range(p["steps"]):
        if step == p["interrupt_at"]:
            raise KeyboardInterrupt
        ctx.checkpoint_save({"step": step})
    ctx.results.put("/toy/steps", [float(p["steps"])])


@pytest.fixture
def toy_scene(monkeypatch, tmp_path):
    job = Job("toy", (SEC,), ("toy",), _toy_run, lambda h5, rep: None, __name__)
    for target in (scenes, api, registry):
        monkeypatch.setattr(target, "get_job", lambda name: job)
    scene = tmp_path / "toy.toml"
    scene.write_text('[run]\njob = "toy"\nname = "toy"\nreport = false\n[toy]\nsteps = 3\n')
    return scene


def test_interrupt_mentions_a_checkpoint_only_when_one_exists(toy_scene, tmp_path, capsys):
    # interrupted before the first checkpoint: nothing kept, and the message says so
    code, _, err = _main(capsys, "run", str(toy_scene), "-o", str(tmp_path / "a"), "--set", "toy.interrupt_at=0")
    assert code == cli.EXIT_INTERRUPTED and "no checkpoint was written" in err and "kept" not in err
    assert not (tmp_path / "a" / "checkpoint.h5").exists()
    # interrupted after two checkpointed steps: the checkpoint exists and the message points at it
    code, _, err = _main(capsys, "run", str(toy_scene), "-o", str(tmp_path / "b"), "--set", "toy.interrupt_at=2")
    assert code == cli.EXIT_INTERRUPTED and (tmp_path / "b" / "checkpoint.h5").exists()
    assert f"the last checkpoint is kept in {tmp_path / 'b'}" in err


def test_resume_of_a_completed_run_needs_force(toy_scene, tmp_path, capsys):
    out = tmp_path / "done"
    assert _main(capsys, "run", str(toy_scene), "-o", str(out))[0] == 0
    code, _, err = _main(capsys, "run", "--resume", str(out))
    assert code == cli.EXIT_USER_ERROR and "complete" in err and "--force" in err
    assert _main(capsys, "run", "--resume", str(out), "--force")[0] == 0
    assert _main(capsys, "run", str(toy_scene), "--force")[0] == cli.EXIT_USER_ERROR  # --force needs --resume


def test_bad_input_found_by_the_job_removes_the_folder_it_created(toy_scene, tmp_path, capsys):
    out = tmp_path / "new"
    code, _, err = _main(capsys, "run", str(toy_scene), "-o", str(out), "--set", "toy.bad=true")
    assert code == cli.EXIT_USER_ERROR and "[toy] bad" in err
    assert not out.exists()


# ------------------------------------------------------------------------------------------- --set examples
def _schema_keys() -> dict[str, set[str]]:
    """job name -> {"section.key", ...} over every job's sections (nested sections as section.sub.key)."""
    def walk(sec, prefix):
        for k in sec.keys:
            yield f"{prefix}.{k.name}"
            if k.kind == "section" and k.sub is not None:
                yield from walk(k.sub, f"{prefix}.{k.name}")

    out = {}
    for name in registry.job_names():
        job = registry.get_job(name)
        out[name] = {"run." + k.name for k in scenes.RUN_SECTION.keys}
        for sec in job.sections:
            out[name].update(walk(sec, sec.name))
    return out


def _help_texts() -> str:
    parser = cli._parser()
    texts = [parser.format_help()]
    for action in parser._actions:
        for sub in (getattr(action, "choices", None) or {}).values():
            if hasattr(sub, "_actions"):
                texts += [a.help or "" for a in sub._actions]
    return "\n".join(texts)


def test_set_examples_in_help_and_readme_name_real_keys():
    keys = _schema_keys()
    builtin = scenes.builtin_scenes()
    checked = 0
    for origin, text in (("CLI help", _help_texts()), ("README.md", (ROOT / "README.md").read_text())):
        for line in text.splitlines():
            for m in re.finditer(r"--set[ =]+`?([A-Za-z_][\w.-]*)=", line):
                key = m.group(1)
                scene = re.search(r"\brun\s+([\w-]+)\s", line)
                scene = scene.group(1) if scene and scene.group(1) in builtin else None
                if scene is not None:  # a command line with its scene: the key must be one of that scene's job
                    job = scenes.load_scene(scene)[0]["run"]["job"]
                    assert key in keys[job], f"{origin}: `--set {key}=` is no key of job {job!r}: {line.strip()}"
                else:
                    assert any(key in ks for ks in keys.values()), f"{origin}: `--set {key}=` is no scene key"
                checked += 1
    assert checked >= 3  # the help's two examples and README's


# ------------------------------------------------------------------------------------------- registry
def test_job_module_that_fails_to_import_is_an_error(monkeypatch):
    import importlib

    real = importlib.import_module

    def fake(name, *a, **k):
        if name == "workflows.jobs.drainage_job":
            raise ModuleNotFoundError("No module named 'h5py'", name="h5py")
        return real(name, *a, **k)

    monkeypatch.setattr(registry.importlib, "import_module", fake)
    monkeypatch.setattr(registry, "_CACHE", None)
    with pytest.raises(JobImportError, match=r"workflows\.jobs\.drainage_job.*h5py"):
        registry.job_names()
    with pytest.raises(JobImportError, match="drainage_job"):
        registry.get_job("drainage")
    # a job in another module is still found by its own module (the fast path imports only that one)
    assert registry.get_job("continuum").name == "continuum"


# ------------------------------------------------------------------------------------------- progress
def test_packing_reports_its_stages_to_a_callback():
    from grainscale.gsd import GSD
    from grainscale.packing import make_packing

    calls = []
    pk = make_packing(40, GSD.mono(1e-3), seed=1, max_steps=20000, progress=lambda *a: calls.append(a))
    stages = [c[2] for c in calls]
    assert {"settling", "compacting"} <= set(stages) and all(c[1] is None for c in calls)  # open-ended loops
    # the counts are the steps taken: the last compacting report is the compaction's step count, and the last
    # count of each settling run (boosted, then plain gravity; each starts again from zero) sums to the settling's
    settle = [c[0] for c in calls if c[2] == "settling"]
    comp = [c[0] for c in calls if c[2] == "compacting"]
    assert comp[-1] == pk.meta["compaction_steps"]
    ends = [s for i, s in enumerate(settle) if i + 1 == len(settle) or settle[i + 1] < s]
    assert len(ends) == 2 and sum(ends) == pk.meta["settle_steps"]


class _Bar:
    made: list = []

    def __init__(self, iterable=None, total=None, desc="", unit="it"):
        self.n, self.total, self.desc, self.unit = 0, total, desc, unit
        self.iterable = iterable
        _Bar.made.append(self)

    def update(self, k):
        self.n += k

    def close(self):
        pass

    def __iter__(self):
        for x in self.iterable:
            self.n += 1
            yield x


@pytest.mark.parametrize("scene,over,stages", [
    ("pack", [], ["pack: settling", "pack: compacting"]),
    # loading 1e4, 3e4; unloading to 1e4; reloading to 3e4: four levels
    ("oedometer", ["oedometer.stresses_pa=[1e4, 3e4]", "oedometer.unload_to_pa=1e4"],
     ["oedometer: settling", "oedometer: level 1/4, 1e+04 Pa", "oedometer: level 4/4, 3e+04 Pa",
      "oedometer: final equilibrium"]),
])
def test_dem_jobs_show_progress(scene, over, stages, tmp_path, monkeypatch):
    from workflows.context import RunContext

    _Bar.made = []
    monkeypatch.setattr(RunContext, "_bar", lambda self, iterable=None, total=None, desc="", unit="it":
                        _Bar(iterable, total, desc, unit))
    api.run_scene(scene, tmp_path / scene, ["packing.grains=60", "packing.max_steps=20000", "run.report=false",
                                            *over], progress=True)
    descs = [b.desc for b in _Bar.made]
    for s in stages:
        assert s in descs
    assert all(b.n > 0 for b in _Bar.made if b.desc.endswith(("settling", "compacting")))
