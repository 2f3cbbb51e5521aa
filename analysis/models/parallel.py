"""Independent computations of one report on the machine's cores: the likelihood-ratio tests'
reduced models and the parametric bootstrap's simulated studies are separate fits, so they run in
worker processes (each on one BLAS thread, as the report's own fits: many small factorizations are
faster on one thread than on several).

Workers come from the ``forkserver`` start method: a fresh server process imports the analysis once
and forks each worker from it, so no worker inherits the report's threads. :func:`pool_map` runs in
this process when one core is all there is, or the work is one item.
"""

from __future__ import annotations

import os

#: At most this many worker processes (a report's fits are a handful: more would only wait).
MAX_WORKERS = 4


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _init_worker() -> None:
    from threadpoolctl import threadpool_limits

    global _LIMITS
    _LIMITS = threadpool_limits(limits=1, user_api="blas")


def pool_map(fn, items: list, workers: int | None = None) -> list:
    """``[fn(x) for x in items]``, in worker processes when there are several cores and items
    (``workers``: at most this many; default: the cores, up to :data:`MAX_WORKERS`). ``fn`` must
    be a module-level function and the items picklable."""
    items = list(items)
    n = min(workers or min(cores(), MAX_WORKERS), len(items))
    if n <= 1:
        return [fn(x) for x in items]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["analysis.models.glmm", "analysis.models.lmm", "analysis.models.mixed"])
    with ProcessPoolExecutor(n, mp_context=ctx, initializer=_init_worker) as pool:
        return list(pool.map(fn, items))
