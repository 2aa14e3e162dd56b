"""The multiscale job's plumbing: the cross-check functions, the report (figures present, every table number from
results.h5) and the resume between stages (a killed run, resumed, ends with the same results).

The physics agreement itself is tests/validation/test_multiscale_crosscheck.py.  Here a small column (120 grains)
keeps the three runs of this file inside ~30 s.
"""
import html.parser
import re

import h5py
import numpy as np
import pytest

import workflows.api as api
import workflows.jobs.multiscale_columns as mc
import workflows.jobs.multiscale_job as mj
import workflows.jobs.seafloor_job as sj
from workflows.crosscheck import pressure_error, settlement_error

SMALL = {"packing": {"grains": 120}, "run": {"report": True}}


# ------------------------------------------------------------------------------------------- pure functions
def test_settlement_error_picks_the_worst_time_after_tv_min():
    # synthetic histories: continuum s_c(t) = 1 - exp(-t); grain = s_c + 0.03 at t = 0.5 and + 0.5 at t = 0.001.
    # With c = H = 1, Tv = t: the t = 0.001 spike (Tv < 0.02) is excluded by the definition, so the
    # error is exactly 0.03 / s_final = 0.03 (s_final = 1), which fails a 2 % tolerance and passes 5 %.
    tc = np.linspace(0.0, 2.0, 2001)
    sc = 1.0 - np.exp(-tc)
    tg = np.array([0.001, 0.1, 0.5, 1.0, 1.5])
    sg = 1.0 - np.exp(-tg)
    sg[0] += 0.5
    sg[2] += 0.03
    cc = settlement_error(tg, sg, tc, sc, 1.0, 1.0, 1.0, tolerance=0.02)
    # linear interpolation of exp on a 1e-3 grid: error <= h^2/8 = 1.25e-7
    assert cc.value == pytest.approx(0.03, abs=1e-6)
    assert not cc.passed
    assert settlement_error(tg, sg, tc, sc, 1.0, 1.0, 1.0, tolerance=0.05).passed
    assert not cc.selected[0] and cc.selected[1:].all()


def test_pressure_error_relative_to_load_and_skips_empty_slabs():
    # p_grain differs by 300 Pa in one cell and is NaN (no pore) in another: error = 300 / 1e4 = 0.03 exactly.
    pc = np.full((2, 3), 5000.0)
    pg = pc.copy()
    pg[1, 2] += 300.0
    pg[0, 0] = np.nan
    cc = pressure_error(pg, pc, 1e4, tolerance=0.02)
    assert cc.value == pytest.approx(0.03, rel=1e-12)
    assert not cc.passed and not cc.selected[0, 0]
    with pytest.raises(ValueError, match="load"):
        pressure_error(pg, pc, 0.0)


# ------------------------------------------------------------------------------------------- job runs
@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ms") / "full"
    api.run_scene("multiscale", out, overrides=SMALL, progress=False)
    return out


class _Tables(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.cells, self.imgs, self._in = [], [], False

    def handle_starttag(self, tag, attrs):
        if tag == "td":
            self._in, self._buf = True, ""
        if tag == "img":
            self.imgs.append(dict(attrs)["src"])

    def handle_endtag(self, tag):
        if tag == "td":
            self._in = False
            self.cells.append(self._buf.strip())

    def handle_data(self, data):
        if self._in:
            self._buf += data


def _h5_numbers(path):
    """Every number results.h5 holds (attrs and dataset elements), as the report formats them (6 significant)."""
    vals = set()

    def add(v):
        a = np.asarray(v)
        if a.dtype.kind in "fiub":
            for x in a.ravel().astype(float):
                vals.add(f"{x:.6g}")

    with h5py.File(path, "r") as f:
        add(np.array([float(v) for k, v in f.attrs.items() if np.asarray(v).dtype.kind in "fiub"]))

        def visit(name, obj):
            for v in obj.attrs.values():
                add(v)
            if isinstance(obj, h5py.Dataset):
                add(obj[()])
        f.visititems(visit)
    return vals


NUM = re.compile(r"^[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?$")


def test_report_has_its_figures_and_every_table_number_is_in_results_h5(small_run):
    page = (small_run / "report" / "index.html").read_text()
    p = _Tables()
    p.feed(page)
    # the report's cross-check figures: settlement vs time with its difference, pressure profiles with theirs
    assert {"settlement.png", "pressure_profiles.png"} <= set(p.imgs)
    for img in p.imgs:
        assert (small_run / "report" / img).stat().st_size > 1000
    numbers = [c for c in p.cells if NUM.match(c)]
    assert len(numbers) >= 20          # parameter table, pressure table, cross-check, stage times, checks
    known = _h5_numbers(small_run / "results.h5")
    missing = [c for c in numbers if f"{float(c):.6g}" not in known]
    assert not missing, f"table numbers not in results.h5: {missing}"
    # and the check verdicts shown are the h5's
    with h5py.File(small_run / "results.h5", "r") as f:
        for name in ("crosscheck_settlement", "crosscheck_pressure"):
            assert f"checks/{name}" in f
            a = f[f"checks/{name}"].attrs
            assert bool(a["passed"]) == (float(a["value"]) <= float(a["tolerance"]))


class Killed(RuntimeError):
    pass


def test_killed_between_stages_resumes_to_identical_results(small_run, tmp_path, monkeypatch):
    out = tmp_path / "killed"

    def boom(*a, **k):
        raise Killed("simulated kill before the continuum stage (the last: it carries the grain wall's load)")

    monkeypatch.setattr(mj, "stage_continuum", boom)
    with pytest.raises(Killed):
        api.run_scene("multiscale", out, overrides=SMALL, progress=False)
    assert (out / "checkpoint.h5").exists()
    with h5py.File(out / "checkpoint.h5", "r") as f:
        assert {"packing", "parameters", "rve", "grainscale"} <= set(f) and "continuum" not in f
    monkeypatch.undo()

    # the resumed run must not redo the finished stages: make them fail if called
    def never(*a, **k):
        raise AssertionError("a checkpointed stage ran again")

    monkeypatch.setattr(mj, "stage_packing", never)
    monkeypatch.setattr(mj, "stage_parameters", never)
    monkeypatch.setattr(mj, "stage_rve", never)
    monkeypatch.setattr(mj, "stage_grainscale", never)
    api.run_scene(None, out, resume=True, progress=False)
    assert not (out / "checkpoint.h5").exists()
    # identical results: every dataset bit for bit (the DEM and the solver are deterministic), and the checks
    with h5py.File(small_run / "results.h5", "r") as a, h5py.File(out / "results.h5", "r") as b:
        names = []
        a.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        assert len(names) > 10
        for n in names:
            np.testing.assert_array_equal(a[n][()], b[n][()], err_msg=n)
        for n in ("crosscheck_settlement", "crosscheck_pressure"):
            assert a[f"checks/{n}"].attrs["value"] == b[f"checks/{n}"].attrs["value"]
        assert b.attrs["status"] == "complete"


def test_layered_seafloor_on_shipped_mesh_reaches_series_steady_state(tmp_path):
    # The shipped gmsh mesh is the generator's output (regions coarse/fine, four boundaries), and the gas
    # overpressure run reaches, after 3 series consolidation times, the steady profile of layers in series
    # (p piecewise linear, drops ~ h_i / k_i): exact for P1 pressure with nodes on the interfaces, so the job's
    # 1 % tolerance is loose; a layer with the wrong material (coarse <-> fine: k ratio ~16) misses it by > 10 %.
    from continuum import meshes

    shipped = meshes.from_meshio(mj._scene_file_path(type("C", (), {"scene": {"run": {}}})(), sj.SEAFLOOR_MESH))
    assert sorted(shipped.regions) == ["coarse", "fine"]
    assert {"top", "bottom", "left", "right"} <= set(shipped.boundaries)
    regen = sj.seafloor_mesh_meshio()
    np.testing.assert_allclose(shipped.mesh.p.T, regen.points[:, :2], atol=1e-12)
    out = tmp_path / "sea"
    api.run_scene("layered-seafloor", out, overrides={"seafloor": {"grains": 60}, "run": {"report": False}},
                  progress=False)
    with h5py.File(out / "results.h5", "r") as f:
        c = f["checks/seafloor_steady_gas_pressure"].attrs
        assert bool(c["passed"]) and float(c["value"]) <= 0.01
        kc = f["seafloor/coarse"].attrs["permeability_m2"]
        kf = f["seafloor/fine"].attrs["permeability_m2"]
        assert kc > 2 * kf          # the two packings differ: coarse grains, wider throats
    assert (out / "continuum.xdmf").exists() and (out / "continuum.h5").exists()


def test_users_packing_file_is_compacted_to_the_scene_stress(tmp_path):
    # [multiscale] packing_file: the user's grains (radii kept exactly) compacted by servo walls to
    # compaction_stress_pa.  grainscale.packing.compact stops within 1 % (its tol) of the target; the relaxation at
    # fixed walls that follows (as in fluid_setup.dense_packing) then loses a few % by rearrangement (observed: 5 %
    # on the sparse top/bottom walls of this 80-grain box), so each wall is held to 10 %, the mean to 5 %.
    from grainscale.io import save_packing
    from grainscale.packing import Packing
    from grainscale.pore_network import rsa_disks

    box = np.array([0.0, 2.5e-3, 0.0, 5e-3])
    pos, rad = rsa_disks(80, box, 1e-4, polydispersity=0.2, seed=3, max_tries=5000)
    f = tmp_path / "mine.h5"
    save_packing(f, Packing(pos=pos, radius=rad, box=box))
    packing = {"normal_stiffness_n_per_m": 1e7, "friction": 0.3, "density_kg_m3": 2650.0,
               "compaction_stress_pa": 1e5}
    st = mj.packing_from_file(f, packing)
    sim = mc.restore_packing(st, packing)
    np.testing.assert_array_equal(sim.grains.radius, rad)
    sim.step(10)
    st_w = sim.boundary.stress()
    assert np.allclose(st_w, 1e5, rtol=0.10), st_w
    assert abs(st_w.mean() / 1e5 - 1) <= 0.05, st_w


def test_spread_seeds_same_on_dask_as_local():
    # a sweep gives the same results on a Dask cluster as in the local pool; each task carries its
    # seed and the DEM/Darcy measurement is deterministic (dry packing + direct solve), so equal to the last bit.
    pytest.importorskip("dask.distributed")
    from dask.distributed import Client, LocalCluster

    from workflows.ensemble import run_ensemble

    packing = {"grains": 40, "radius_m": 1e-4, "polydispersity": 0.2, "aspect": 2.0, "compaction_stress_pa": 1e5,
               "normal_stiffness_n_per_m": 1e7, "friction": 0.3, "density_kg_m3": 2650.0}
    fluid = {"bulk_modulus_pa": 2.2e9, "viscosity_pa_s": 1e-3, "residual_aperture_m": 1e-5, "solver": "direct"}
    tasks = [dict(packing=packing, fluid=fluid, load_pa=2e4, seed=s) for s in (5, 6)]
    local = run_ensemble(mc._spread_sample, tasks, workers=1)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cl, \
            Client(cl) as client:
        remote = run_ensemble(mc._spread_sample, tasks, scheduler=client)
    assert local == remote
    assert local[0]["E_oed_pa"] != local[1]["E_oed_pa"]      # two seeds, two packings


def test_layer_moduli_recover_a_piecewise_linear_column():
    # Grains on a jittered grid in a 10 mm column; displacement field with strains 1e-3, 2e-3, 4e-3 in three
    # equal layers (the top wall's settlement is the sum).  The kinked local fit is exact for a piecewise-linear
    # field, so the moduli load / strain come back to round-off (1e-9 relative).
    rng = np.random.default_rng(0)
    y = np.sort(rng.uniform(0.0, 0.01, 3000))
    edges = np.linspace(0.0, 0.01, 4)
    strain = np.array([1e-3, 2e-3, 4e-3])
    u_e = -np.concatenate([[0.0], np.cumsum(strain * np.diff(edges))])
    uy = np.interp(y, edges, u_e)
    E = mc.layer_moduli(y, uy, 0.01, -u_e[-1], 2e4, 3, 1e-4)
    assert np.allclose(E, 2e4 / strain, rtol=1e-9)
    # too many layers for the grains: a clear error naming the scene key
    with pytest.raises(ValueError, match="stiffness_layers"):
        mc.layer_moduli(y[:5], uy[:5], 0.01, -u_e[-1], 2e4, 50, 1e-6)


def test_rve_parameters_feed_one_modulus_and_record_what_they_feed():
    # A column whose four layer moduli differ (as measured on its own grains) fed with parameters = "rve": the
    # continuum must run on the RVE's single constrained modulus only.  Theory: the drained uniaxial-strain
    # settlement of a homogeneous column is q H_box / E_oed; at t = 20 Tc the consolidation is complete to
    # exp(-pi^2/4 * 20) ~ 1e-22, so the FE settlement (P2 displacements, exact for a linear field) must match
    # to the solver's round-off; 1e-6 leaves room for the time scheme's last step only.
    par = dict(E_oed_pa=5e6, permeability_m2=1e-12, porosity=0.2, M_pa=1.1e10, alpha=1.0, volume_coupling=0.8,
               H_m=0.009, H_box_m=0.01, W_m=0.004, dt_s=1e-7, viscosity_pa_s=1e-3, stiffness_layers=4.0,
               **{f"E_layer{i}_pa": e for i, e in enumerate((3e6, 6e6, 6e6, 4e6))})
    rve = {"constrained_pa": 7e6, "k_m2": 2e-12}
    used = mj.feed(par, rve, "rve")
    assert not any(k.startswith("E_layer") for k in used)
    assert used["E_oed_pa"] == 7e6 and used["permeability_m2"] == 2e-12 and used["stiffness_layers"] == 1.0
    assert mj.feed(par, rve, "column") is par          # the column's own parameters pass through untouched
    cfg = {"ny": 8, "nx": 1, "cap_cells": 1, "cap_permeability_factor": 100.0, "scheme": "bdf2", "growth": 1.5}
    Tc = mc.derived(used)["Tc_s"]
    _, sol, settle, s_final = mc.continuum_column(used, 2e4, cfg, times=np.array([0.0, 0.1 * Tc, 20 * Tc]))
    assert s_final == pytest.approx(2e4 * 0.01 / 7e6, rel=1e-12)
    assert settle[-1] == pytest.approx(s_final, rel=1e-6)


def test_check_rejects_a_missing_packing_file_before_any_stage(tmp_path):
    # check and run share the job's validate(): a missing [multiscale] packing_file is found before the first
    # physics step, and run leaves no output folder behind
    with pytest.raises(ValueError, match=r"\[multiscale\] packing_file = 'nope.h5'"):
        api.check_scene("multiscale", {"multiscale": {"packing_file": "nope.h5"}})
    with pytest.raises(ValueError, match="packing_file"):
        api.run_scene("multiscale", tmp_path / "out", {"multiscale": {"packing_file": "nope.h5"}}, progress=False)
    assert not (tmp_path / "out").exists()


def test_blind_scene_refuses_shared_seeds():
    # a blind prediction uses no packing of the columns it is compared with: shared seeds are an input error
    with pytest.raises(ValueError, match=r"\[blind\] column_seeds and rve_seeds share \[100\]"):
        api.check_scene("blind", {"blind": {"rve_seeds": [0, 100]}})


def test_blind_scene_column_step_fraction_is_range_checked():
    # the columns' consolidation step is a fraction of the contact critical step: above 1 velocity Verlet on the
    # stiffest contact is no longer stable (omega dt > 2), so the scene refuses it, naming the key and the range
    with pytest.raises(Exception, match=r"column_dt_fraction.*1\.5"):
        api.check_scene("blind", {"blind": {"column_dt_fraction": 1.5}})
