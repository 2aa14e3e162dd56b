"""Threading layer and serial/parallel choice of the DEM's parallel path.

Threading layer.  numba fixes its threading layer at the first parallel launch of the process, taking the
first that loads in ``numba.config.THREADING_LAYER_PRIORITY`` (default: tbb, omp, workqueue).  The DEM step
opens short parallel regions (two per step, a few microseconds of serial work between them), and the layers
differ a lot in the cost of such regions: 2-thread speed-ups of the 10k-disk benchmark (benchmarks/bench_dem.py,
2-core machine, benchmarks/results/dem.md) of 1.52 with omp, 1.07 with workqueue and 0.83 with tbb (0.57 at
2k disks).  ``choose_layer()`` therefore sets the priority ``PREFERRED_LAYERS`` = omp, workqueue, tbb: tbb is
taken only where neither omp (GNU libgomp) nor workqueue loads, or when the user asks for it.  It does nothing
when the user has set ``NUMBA_THREADING_LAYER`` or ``NUMBA_THREADING_LAYER_PRIORITY`` (or changed them in
``numba.config``), nor after the layer has
been launched.  It runs when a ``Simulation`` is built (its constructor asks numba for the thread count,
which launches the layer), not at import.

OpenMP waiting.  libgomp's idle threads spin ``GOMP_SPINCOUNT`` times (~25 ns each) before they sleep: 300 000
(~8 ms) by default, unbounded with ``OMP_WAIT_POLICY=ACTIVE``, none with ``PASSIVE``.  Threads that sleep at once
pay a wake-up (0.1-0.3 ms) about twice per step; long spinning burns the CPU that other processes need on a busy
machine.  With the omp layer ``choose_layer()`` sets ``GOMP_SPINCOUNT = GOMP_SPINCOUNT_DEFAULT`` (3000, ~75 us:
covers the gaps inside a step, sleeps in the Python between steps) in ``os.environ`` -- libgomp reads it only
from the environment, once, when it loads at the launch of the layer -- unless the user has set
``OMP_WAIT_POLICY`` or ``GOMP_SPINCOUNT``.  Child processes inherit it.  Other layers ignore it.  Measured
(benchmarks/results/dem.md, 10k disks, 2 quiet cores): 2-thread speed-up 1.6-2.1 with it, 0.8-1.2 passive,
1.8 active; on a busy machine ACTIVE took 5 x the CPU and up to 50 x the wall time.

Serial or parallel.  ``Simulation(parallel="auto")`` asks ``parallel_pays(n)``: on the first use of a size
class (grain counts in [2^k, 2^(k+1))) in the process, a dense periodic packing of ``n`` disks is stepped
serially and in parallel, interleaved, and the parallel path is kept only if its median wall time per step is
below ``(1 - PARALLEL_MARGIN)`` of the serial one; the decision is cached for the class, so every simulation
of that class in the process takes the same path (``decisions``; ``pin(n, flag)`` fixes it without measuring).
With one thread the answer is serial without measurement.  The two paths give the same trajectories bit for
bit with rolling resistance or bonds, and to round-off with plain frictional contacts
(tests/verification/test_dem_parallel.py); for bit-for-bit reproducible runs pass ``parallel=False``/``True``.
"""
from __future__ import annotations

import logging
import math
import os
import statistics
import time

import numba

log = logging.getLogger(__name__)

PREFERRED_LAYERS = ("omp", "workqueue", "tbb")
NUMBA_PRIORITY = ["tbb", "omp", "workqueue"]     # numba's own default order
GOMP_SPINCOUNT_DEFAULT = "3000"
PARALLEL_MARGIN = 0.05        # parallel must be 5 % faster than serial (measurement noise; ties go serial)

decisions: dict[int, bool] = {}     # size class -> parallel path taken


def layer_settings(environ) -> tuple[list | None, dict]:
    """(priority to set or None, environment entries to add) for the environment ``environ``."""
    user_layer = "NUMBA_THREADING_LAYER" in environ or "NUMBA_THREADING_LAYER_PRIORITY" in environ
    priority = None if user_layer else list(PREFERRED_LAYERS)
    env = {}
    user_wait = "OMP_WAIT_POLICY" in environ or "GOMP_SPINCOUNT" in environ
    wants_omp = priority is not None or str(environ.get("NUMBA_THREADING_LAYER", "")).lower() == "omp"
    if not user_wait and wants_omp:
        env["GOMP_SPINCOUNT"] = GOMP_SPINCOUNT_DEFAULT
    return priority, env


def launched() -> bool:
    """Whether numba has already fixed its threading layer in this process."""
    try:
        numba.threading_layer()
        return True
    except ValueError:
        return False


def active_layer() -> str | None:
    """The threading layer in use (``numba.threading_layer()``), None before the first parallel launch."""
    try:
        return numba.threading_layer()
    except ValueError:
        return None


def choose_layer() -> str | None:
    """Apply ``layer_settings(os.environ)`` if the layer is not launched yet; returns the active layer or None."""
    if launched():
        return active_layer()
    priority, env = layer_settings(os.environ)
    if numba.config.THREADING_LAYER != "default" or list(numba.config.THREADING_LAYER_PRIORITY) != NUMBA_PRIORITY:
        priority = None          # set in numba.config by the program itself: left alone
    if priority is not None:
        numba.config.THREADING_LAYER_PRIORITY = priority
    for k, v in env.items():
        os.environ[k] = v
    log.debug("threading layer priority %s, environment added %s", numba.config.THREADING_LAYER_PRIORITY, env)
    return None


def size_class(n: int) -> int:
    return int(math.floor(math.log2(max(int(n), 1))))


def pin(n: int, parallel: bool) -> None:
    """Fix the serial/parallel choice for the size class of ``n`` grains (no measurement)."""
    decisions[size_class(n)] = bool(parallel)


def decide(serial_s: float, parallel_s: float, margin: float = PARALLEL_MARGIN) -> bool:
    """Parallel only if its time per step is below (1 - margin) of the serial one."""
    if not (serial_s > 0 and parallel_s > 0):
        raise ValueError(f"decide: step times serial = {serial_s} s, parallel = {parallel_s} s; expected > 0 s")
    return parallel_s < (1.0 - margin) * serial_s


def parallel_pays(n: int, measure=None) -> bool:
    """Cached decision for the size class of ``n``; ``measure(n) -> (serial s/step, parallel s/step)``
    (default ``measure_step_times``) runs on the first use of the class."""
    choose_layer()                       # numba.get_num_threads launches the layer
    if numba.get_num_threads() < 2:
        return False
    k = size_class(n)
    if k not in decisions:
        ts, tp = (measure or measure_step_times)(n)
        decisions[k] = decide(ts, tp)
        log.info("DEM path for %d grains (class 2^%d): serial %.3g ms/step, parallel %.3g ms/step (%d threads, "
                 "layer %s) -> %s", n, k, 1e3 * ts, 1e3 * tp, numba.get_num_threads(), active_layer(),
                 "parallel" if decisions[k] else "serial")
    return decisions[k]


def measure_step_times(n: int, repeats: int = 3):
    """Median wall seconds per step, serial and parallel, of a dense periodic packing of ~n disks, interleaved
    repeats of ``clip(2e5 / n, 5, 200)`` steps after a warm-up (compilation, neighbour list)."""
    from .contacts import ContactModel
    from .integrate import LocalDamping
    from .packing import lattice_packing
    from .simulation import Simulation
    from .state import Grains, PeriodicCell
    import numpy as np

    pos, rad, W, H = lattice_packing(max(int(n), 16), 1e-3, 0.03, seed=0, compression=0.005)
    sims = []
    for par in (False, True):
        g = Grains.create(pos, rad)
        g.vel[:] = np.random.default_rng(0).normal(0, 2e-3, g.vel.shape)
        sims.append(Simulation(g, PeriodicCell.rectangle(W, H), ContactModel(kn=1e7, friction=0.5), gravity=None,
                               damping=LocalDamping(0.1), parallel=par))
    steps = int(min(200, max(5, 2e5 / max(n, 1))))
    for s in sims:
        s.step(3)
    times = ([], [])
    for _ in range(repeats):
        for i, s in enumerate(sims):
            t0 = time.perf_counter()
            s.step(steps)
            times[i].append((time.perf_counter() - t0) / steps)
    return statistics.median(times[0]), statistics.median(times[1])
