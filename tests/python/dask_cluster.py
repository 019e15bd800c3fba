"""A local Dask cluster for the tests: real worker processes on loopback.

    with local_cluster() as cluster, distributed.Client(cluster) as client:
        ...

Each worker process loads handsculpt.batch.worker as its preload (clean_bpy_path: a 'spawn'
child inherits this process's sys.path, where an imported bpy left Blender's scripts/modules
with its shadowing bpy package; HANDSCULPT_NUM_THREADS; the check against a published
environment), and gets this process's handsculpt on PYTHONPATH.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import handsculpt

# Seconds a cluster may take to start (its scheduler and every worker) or to close.
START_TIMEOUT = 60.0
CLOSE_TIMEOUT = 30.0


def source_root() -> str:
    """The folder that holds the handsculpt package under test (python/ in a checkout)."""
    return str(Path(handsculpt.__file__).resolve().parent.parent)


def worker_environ(**env) -> dict[str, str]:
    """os.environ for a worker process: PYTHONPATH led by the handsculpt under test and this
    tests folder (a function of a test module submitted to a worker is pickled by reference:
    the worker imports its module), HANDSCULPT_NUM_THREADS=1, then env."""
    environ = dict(os.environ)
    lead = [source_root(), str(Path(__file__).resolve().parent)]
    paths = lead + [p for p in environ.get("PYTHONPATH", "").split(os.pathsep)
                    if p and p not in lead]
    environ["PYTHONPATH"] = os.pathsep.join(paths)
    environ["HANDSCULPT_NUM_THREADS"] = "1"
    environ.update({k: str(v) for k, v in env.items()})
    return environ


@contextlib.contextmanager
def local_cluster(n_workers: int = 2, **env):
    """A distributed.LocalCluster of n_workers worker processes (1 thread each), loopback only
    (127.0.0.1), dashboard on a free port, workers' HANDSCULPT_NUM_THREADS=1, with env (extra
    environment variables, e.g. test hooks) set for the worker processes; yields the
    LocalCluster (its .scheduler_address); closes it. Worker processes must be able to import
    the handsculpt under test (PYTHONPATH) and bpy (clean_bpy_path, see above).

    Startup that fails raises (RuntimeError 'Nanny failed to start' where a worker's preload
    refuses it) and startup that stalls raises after START_TIMEOUT s; a worker process killed
    later is restarted by its nanny under the same name. n_workers=0: a scheduler alone."""
    from distributed import LocalCluster  # noqa: PLC0415

    worker_env = {"PYTHONPATH": worker_environ()["PYTHONPATH"], "HANDSCULPT_NUM_THREADS": "1"}
    worker_env.update({k: str(v) for k, v in env.items()})
    # death_timeout bounds each nanny's start (Dask's Server.start waits that long, then
    # raises); memory_limit=0: no memory limit, so no nanny restarts a worker for its memory.
    cluster = LocalCluster(
        n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address="127.0.0.1:0", worker_dashboard_address="127.0.0.1:0",
        preload=["handsculpt.batch.worker"], env=worker_env, death_timeout=START_TIMEOUT,
        memory_limit=0)
    try:
        if n_workers:
            cluster.wait_for_workers(n_workers, timeout=START_TIMEOUT)
        yield cluster
    finally:
        cluster.close(timeout=CLOSE_TIMEOUT)
