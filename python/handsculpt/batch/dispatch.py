"""Batch runs: a run's jobs on this machine (schedule.run_local) or on a Dask cluster
(cluster.run_on_cluster), holding the output folders' locks for the whole run."""

from __future__ import annotations

from typing import Sequence

from .cluster import run_on_cluster
from .lock import OutputLock
from .manifest import check_overwrite
from .progress import Progress
from .schedule import run_local
from .settings import Job, JobResult

__all__ = ["run_batch"]


def run_batch(jobs: Sequence[Job], *, n_jobs: int = 1, resume: bool = False, stream=None,
              quiet: bool = False, chunk_frames: int | None = None,
              scheduler: str | None = None, overwrite: bool = False) -> list[JobResult]:
    """Runs the jobs, showing progress on stream (stderr); results in job order. Locally:
    n_jobs 1 in this process, n_jobs > 1 in that many 'spawn' worker processes (each with
    cpu_count // n_jobs kernel threads), jobs cut into chunks of chunk_frames frames where
    given (else whole). With scheduler (a Dask scheduler's address): on that cluster, cut into
    chunks of chunk_frames (default cluster.CHUNK_FRAMES). The outputs are the same bytes
    either way. Holds an OutputLock on every output folder for the whole run: BatchError,
    before any job starts, where another run holds one, or where the cluster cannot be used
    (cluster.run_on_cluster says why). Without resume or overwrite, manifest.OutputExists (a
    BatchError) before any job starts where a file of an output's name exists."""
    locks: list[OutputLock] = []
    bar = Progress(jobs, stream, quiet)
    try:
        for folder in sorted({job.out_dir for job in jobs}):
            locks.append(OutputLock(folder).acquire())
        check_overwrite(jobs, resume, overwrite)
        if scheduler:
            return run_on_cluster(jobs, scheduler, bar, resume=resume, quiet=quiet,
                                  chunk_frames=chunk_frames)
        return run_local(jobs, bar, n_jobs=n_jobs, resume=resume, quiet=quiet,
                         chunk_frames=chunk_frames)
    finally:
        for lock in reversed(locks):
            lock.release()
