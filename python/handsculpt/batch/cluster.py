"""Batch on a Dask cluster: `handsculpt batch ... --scheduler tcp://HOST:PORT` (or the
DASK_SCHEDULER_ADDRESS environment variable) sends the chunks and stitches to the workers of a
Dask scheduler (dask.distributed) instead of this machine's processes.

Before any task: the workers' environments must be the client's (handsculpt, the core's build,
bpy, Python: environment.check_workers), and every worker must see the logs, the meshes and the
output folders at the paths this machine sees them (environment.check_storage): the parts and
outputs are written by the workers, straight to the shared storage. Jobs are cut into chunks of
CHUNK_FRAMES frames unless --chunk-frames says otherwise.

Faults: a worker that dies under a chunk makes the scheduler send the chunk to another worker,
which continues the part from its sidecar (it names this run), so no frame is missing or
written twice; the scheduler gives up after its allowed failures (distributed's
scheduler.allowed-failures, 3 by default) and the job fails saying so. A chunk waits up to
LOCK_WAIT seconds for its lock where the worker the scheduler gave up on is still finishing it.
A client that dies leaves complete chunks and parts behind: --resume continues them.

Progress: the client reads the sidecars of the chunks in flight (shared storage) once a second;
the line says how many workers are busy, and the scheduler's dashboard address is printed when
it has one.
"""

from __future__ import annotations

import asyncio
import time
import uuid
from typing import Sequence

from .argtypes import check_address
from .environment import SCHEDULER_ENV, check_storage, check_workers, environment
from .files import read_json, sidecar_path
from .host import call
from .mesh import BatchError
from .progress import Progress
from .schedule import make_plans, schedule
from .settings import Job, JobResult

__all__ = ["CHUNK_FRAMES", "ClusterExecutor", "LOCK_WAIT", "SCHEDULER_ENV", "connect",
           "run_on_cluster"]

# Frames per chunk on a cluster unless --chunk-frames says: 68 s at 30 fps, a multiple of the
# grid block (run.GRID_CHUNK); a 100k-vertex chunk is 2.5 GB of PC2 and a few seconds of work.
CHUNK_FRAMES = 2048
# Seconds a chunk waits for its lock (a worker given up on may still be writing the part).
LOCK_WAIT = 60.0
# Seconds to wait for the scheduler to answer (connect: the probe, then the client's own).
CONNECT_TIMEOUT = 20.0
# The client reads the sidecars of the chunks in flight this often (seconds).
POLL_INTERVAL = 1.0


def _in_dask(fn, task):
    """A task on a worker: the chunk or the stitch, in the worker's Blender process (host.py:
    Blender runs in a main thread only, Dask's tasks in a pool of threads)."""
    return call(fn, task)


class ClusterExecutor:
    """Tasks on a Dask cluster through client: as many chunks in flight as its workers have
    threads; progress from the sidecars of the chunks in flight."""

    def __init__(self, client, bar: Progress):
        self.client, self.bar = client, bar
        self.last_poll = 0.0

    def slots(self) -> int:
        try:
            return max(sum(self.client.nthreads().values()), 1)
        except Exception:  # noqa: BLE001: a scheduler that went away answers at result()
            return 1

    def submit(self, fn, task, priority: int = 0):
        name = task.job.name if hasattr(task, "job") else task.plan.job.name
        return self.client.submit(_in_dask, fn, task, pure=False, priority=priority,
                                  key=f"handsculpt-{fn.__name__}-{name}-{uuid.uuid4().hex[:8]}")

    def busy(self) -> tuple[int, int]:
        try:
            processing = self.client.processing()
        except Exception:  # noqa: BLE001
            return 0, 0
        return sum(1 for keys in processing.values() if keys), len(processing)

    def poll(self, tasks) -> None:
        now = time.monotonic()
        if now - self.last_poll < POLL_INTERVAL:
            return
        self.last_poll = now
        for task in tasks:
            sidecar = read_json(sidecar_path(task.job, task.chunk))
            done = sidecar.get("frames_done") if isinstance(sidecar, dict) else None
            if isinstance(done, int) and sidecar.get("run") == task.run_id:
                self.bar.update(task.job.name, task.chunk.first, min(done, task.chunk.count),
                                task.chunk.count)

    def close(self) -> None:
        pass


async def _identity(address: str, timeout: float) -> dict:
    """What the server at address says it is (Dask's identity call), within timeout seconds."""
    from distributed.comm import connect as open_comm  # noqa: PLC0415

    async def ask() -> dict:
        comm = await open_comm(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    return await asyncio.wait_for(ask(), timeout)


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 160 else text[:157] + "..."


def connect(address: str):
    """A distributed.Client of the scheduler at address; BatchError saying what to do when
    distributed is not installed, the address is not one (argtypes.check_address), or no Dask
    scheduler answers there within CONNECT_TIMEOUT seconds: nothing listens, the host does not
    resolve, something that is not a scheduler answers (a web server, a Dask worker), or
    nothing answers at all. The scheduler is asked who it is before the client is made, so
    that a failure is one line within the time, never a traceback or a longer wait."""
    try:
        address = check_address(address)
    except ValueError as exc:
        raise BatchError(f"--scheduler: {exc}") from None
    try:
        from distributed import Client  # noqa: PLC0415
    except ImportError:
        raise BatchError("--scheduler needs Dask's distributed package: pip install "
                         "'handsculpt[cluster]' (or distributed) on this machine and on "
                         "every worker") from None
    hint = (f"start one with `dask scheduler` and workers with `handsculpt worker {address}`")
    try:
        found = asyncio.run(_identity(address, CONNECT_TIMEOUT))
    except (asyncio.TimeoutError, TimeoutError):
        raise BatchError(f"--scheduler {address}: no Dask scheduler answers there within "
                         f"{CONNECT_TIMEOUT:g} s; {hint}") from None
    except Exception as exc:  # noqa: BLE001: refused, unresolved, or not Dask's protocol
        raise BatchError(f"--scheduler {address}: no Dask scheduler answers there "
                         f"({type(exc).__name__}: {_reason(exc)}); {hint}") from None
    kind = found.get("type") if isinstance(found, dict) else None
    if kind != "Scheduler":
        raise BatchError(f"--scheduler {address}: what answers there is "
                         f"{'a Dask ' + str(kind) if kind else 'not Dask'}, not a scheduler; "
                         f"give the scheduler's address (`dask scheduler` prints it)")
    try:
        return Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except Exception as exc:  # noqa: BLE001: it went away between the two
        raise BatchError(f"--scheduler {address}: no Dask scheduler answers there "
                         f"({type(exc).__name__}: {_reason(exc)}); {hint}") from None


def run_on_cluster(jobs: Sequence[Job], address: str, bar: Progress, *, resume: bool = False,
                   quiet: bool = False, chunk_frames: int | None = None) -> list[JobResult]:
    """Runs the jobs on the cluster of the scheduler at address; results in job order.
    BatchError before any task where the cluster cannot be used (no scheduler, no workers,
    another environment, storage a worker does not see)."""
    client = connect(address)
    try:
        mine = environment()
        workers = check_workers(client, mine)
        inputs = sorted({p for job in jobs for p in (job.log, job.right_log, job.mesh) if p})
        check_storage(client, sorted({job.out_dir for job in jobs}), inputs)
        if not quiet:
            threads = sum(client.nthreads().values())
            print(f"batch: cluster {address}: {len(workers)} workers, {threads} threads",
                  file=bar.stream, flush=True)
            services = client.scheduler_info().get("services", {})
            if "dashboard" in services:
                print(f"batch: dashboard {client.dashboard_link}", file=bar.stream, flush=True)
        plans, results = make_plans(jobs, resume, chunk_frames or CHUNK_FRAMES, bar, quiet)
        executor = ClusterExecutor(client, bar)
        bar.busy = executor.busy
        results.update(schedule(plans, executor, bar, resume=resume, quiet=quiet,
                                run_id=uuid.uuid4().hex, environment=mine,
                                lock_wait=LOCK_WAIT))
        bar.close()
        return [results[job.name] for job in jobs]
    finally:
        client.close()
