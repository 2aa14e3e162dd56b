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


def _second_phase(results):
    # the second phase's tasks depend on the first phase's results: one task per ready result, seeded by it
    return [{"seed": int(1e6 * r), "n": 1000} for r in results]


def test_two_phase_matches_the_serial_chain_on_the_pool_and_dask():
    import dask.distributed as distributed
    from workflows.ensemble import run_ensemble, run_two_phase

    # the serial chain: phase 1, then phase 2 from the results of tasks 1 and 4
    r1 = run_ensemble(seeded_mean, TASKS, workers=1)
    r2 = run_ensemble(seeded_mean, _second_phase([r1[1], r1[4]]), workers=1)
    seen = []
    got = run_two_phase(seeded_mean, TASKS, [4, 1], _second_phase, workers=2, on_first=seen.append)
    assert got == (r1, r2) and seen == [r1]          # identical floats, in task order; on_first called once
    assert run_two_phase(seeded_mean, TASKS, [1, 4], _second_phase, workers=1) == (r1, r2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with distributed.Client(cl) as client:
            assert run_two_phase(seeded_mean, TASKS, [1, 4], _second_phase, scheduler=client) == (r1, r2)
