"""Ensembles of RVE samples: statistics over seeds, the convergence table, and the same results serially and
on a Dask LocalCluster (the sample function is a picklable top-level function of plain data)."""
import numpy as np
import pytest

from upscaling.ensemble import convergence_table, make_tasks, rve_sample, run_rve_ensemble, summarize
from upscaling.properties import EffectiveProperties


def fake_sample(n, seed, K):
    return {"n_grains": n, "seed": seed, "warnings": [], "wall_s": {"suite": 1.0 * n, "packing": 0.1},
            "properties": EffectiveProperties(K=K, G=K / 2, porosity=0.2, M=1e10, alpha=1.0, B=0.99, Ku=1.01e10,
                                              permeability=np.eye(2) * 1e-12).to_attrs()}


def test_summarize_mean_std_and_spread_exponent():
    # spreads chosen to fall exactly like N^-1/2: std(K) = 10 at N=100, 5 at N=400 -> fitted exponent -0.5
    samples = [fake_sample(100, 0, 990.0), fake_sample(100, 1, 1010.0),
               fake_sample(400, 0, 995.0), fake_sample(400, 1, 1005.0)]
    s = summarize(samples)
    assert s[100]["properties"].K == pytest.approx(1000.0) and s[100]["n"] == 2
    assert s[100]["properties"].K_std == pytest.approx(np.std([990, 1010], ddof=1))
    header, rows = convergence_table(s)
    fit = [r for r in rows if r[0] == "fit" and r[1] == "K"][0]
    assert fit[4] == pytest.approx(-0.5, abs=1e-9)


def test_make_tasks_rejects_empty():
    with pytest.raises(ValueError, match="sizes"):
        make_tasks([], [0])


def test_rve_sample_serial_equals_dask_local_cluster():
    distributed = pytest.importorskip("dask.distributed")
    from workflows.ensemble import run_ensemble

    # hexagonal 4x4 samples: small and deterministic; two tasks
    common = dict(hex_lattice=True, tests=["K", "G", "k"], settings={"kn": 1e7, "amplitudes": (1e-6, 2e-6)},
                  packing={"radius": 1e-4, "overlap": 1e-4})
    serial = run_rve_ensemble([16, 36], [0], **common)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with distributed.Client(cl) as client:
            dask = run_rve_ensemble([16, 36], [0], runner=lambda fn, t: run_ensemble(fn, t, scheduler=client),
                                    **common)
    for a, b in zip(serial, dask):
        assert a["properties"]["K_pa"] == b["properties"]["K_pa"]       # bit-identical: same deterministic task
        assert a["properties"]["G_pa"] == b["properties"]["G_pa"]
    # and the hex samples carry the lattice's K = (sqrt3/2) kn to the pre-load order (3 overlap ratios)
    assert serial[0]["properties"]["K_pa"] == pytest.approx(np.sqrt(3) / 2 * 1e7, rel=3e-4)
