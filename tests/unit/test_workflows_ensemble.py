"""Ensembles give the same results on the local process pool, in-process, and on a Dask LocalCluster."""
import numpy as np


def seeded_mean(seed: int, n: int) -> float:
    # a deterministic task: the mean of n seeded uniform numbers
    return float(np.random.default_rng(seed).random(n).mean())


TASKS = [{"seed": s, "n": 1000} for s in range(6)]


def test_local_pool_matches_serial():
    from workflows.ensemble import run_ensemble

    serial = run_ensemble(seeded_mean, TASKS, workers=1)
    pooled = run_ensemble(seeded_mean, TASKS, workers=2)
    # identical floats: the same seeded task gives the same answer wherever it runs, in task order
    assert pooled == serial
    # sanity of the tasks themselves: the mean of U(0,1) over 1000 draws is 0.5 +- 4 sigma (sigma = 0.289/sqrt(1000))
    assert all(abs(m - 0.5) < 4 * 0.289 / np.sqrt(1000) for m in serial)


def test_dask_local_cluster_matches_serial():
    import dask.distributed as distributed  # part of the test extra
    from workflows.ensemble import run_ensemble

    serial = run_ensemble(seeded_mean, TASKS, workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with distributed.Client(cl) as client:
            assert run_ensemble(seeded_mean, TASKS, scheduler=client) == serial
            # and through the address, as the CLI's --scheduler passes it
            assert run_ensemble(seeded_mean, TASKS, scheduler=cl.scheduler_address) == serial
