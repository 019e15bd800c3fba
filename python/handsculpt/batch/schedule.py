"""Batch scheduling: the jobs' plans run as tasks, each chunk of frames one task (run.py) and
each job's stitch one more once its chunks are done (outputs.py), on an executor: this process
(--jobs 1), local worker processes (--jobs N), or a Dask cluster (cluster.py, --scheduler). The
same plans, chunk runner and stitcher everywhere, so that the outputs are the same bytes.

At most as many chunks are in flight as the executor has slots (processes, or the cluster's
worker threads), in job order; a job's stitch goes as soon as its last chunk is done, so jobs
finish (and their summaries print) one after another. A chunk that fails fails its job, whose
other chunks are dropped; the other jobs go on.

Local worker processes die with the process that started them (die_with_parent): on Linux the
kernel sends them SIGKILL when it goes (prctl PR_SET_PDEATHSIG), and on every system a thread in
each watches multiprocessing's pipe from the parent and ends the worker when it closes, so a run
killed with SIGKILL leaves no worker writing behind it (and multiprocessing's resource tracker,
which waits for its last user, leaves too). Their parts and sidecars stay as they were: --resume
goes on from them. The workers ignore SIGINT: Ctrl-C reaches the whole process group, and the
run itself stops them (KeyboardInterrupt here, the workers terminated: ProcessExecutor.abort).
"""

from __future__ import annotations

import collections
import ctypes
import os
import signal
import sys
import threading
import time
import uuid
from concurrent.futures import Future
from typing import Sequence

from .mesh import UsageError
from .outputs import StitchTask, WholeTask, job_result, run_whole, skipped_result, stitch_job
from .plan import JobPlan, plan_job
from .progress import Progress, report
from .run import ChunkResult, ChunkTask, describe_error, run_chunk
from .settings import Job, JobResult

__all__ = ["ORPHAN_EXIT_CODE", "PARENT_WATCH_ENV", "ProcessExecutor", "SerialExecutor",
           "die_with_parent", "make_plans", "run_job", "run_local", "schedule"]

# Linux's prctl option that asks the kernel for a signal when the parent goes (linux/prctl.h).
PR_SET_PDEATHSIG = 1
# The exit status of a worker that ends because its parent is gone.
ORPHAN_EXIT_CODE = 70
# Test hook: "signal" (the kernel's signal alone) or "pipe" (the watching thread alone), so
# that a test sees each way work on its own; unset: both.
PARENT_WATCH_ENV = "HANDSCULPT_BATCH_PARENT_WATCH"


class SerialExecutor:
    """Runs each task at once, in this process (its futures are done when submitted)."""

    busy = None

    def __init__(self, progress=None):
        self.progress = progress

    def slots(self) -> int:
        return 1

    def submit(self, fn, task, priority: int = 0) -> Future:
        future: Future = Future()
        future.set_result(fn(task, progress=self.progress))
        return future

    def poll(self, tasks) -> None:
        pass

    def close(self) -> None:
        pass

    def abort(self) -> None:
        pass


_QUEUE = None


def _watch_parent(sentinel) -> None:
    """Until the pipe from the parent closes (the parent is gone), then ends this process."""
    from multiprocessing.connection import wait  # noqa: PLC0415

    while not wait([sentinel]):
        pass
    os._exit(ORPHAN_EXIT_CODE)


def die_with_parent(parent: int) -> None:
    """In a local worker process (a multiprocessing 'spawn' child of the process parent): ends
    it when parent goes, however parent goes (SIGKILL included). On Linux the kernel's parent
    death signal (SIGKILL, prctl PR_SET_PDEATHSIG); everywhere a daemon thread that waits on
    multiprocessing's parent sentinel (the parent's end of a pipe on POSIX, its process
    handle on Windows) and exits with ORPHAN_EXIT_CODE when it is ready. A parent already gone
    when this runs: the exit at once."""
    ways = os.environ.get(PARENT_WATCH_ENV) or "signal pipe"
    if sys.platform.startswith("linux") and "signal" in ways:
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):    # no prctl: the thread below still watches
            pass
    if os.getppid() != parent:           # it went before the signal was asked for
        os._exit(ORPHAN_EXIT_CODE)
    import multiprocessing  # noqa: PLC0415

    mine = multiprocessing.parent_process()
    if mine is not None and mine.sentinel is not None and "pipe" in ways:
        threading.Thread(target=_watch_parent, args=(mine.sentinel,), daemon=True,
                         name="handsculpt-parent-watch").start()


def _worker_init(queue, threads: int, parent: int) -> None:
    global _QUEUE
    die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # the parent stops the workers
    _QUEUE = queue
    from .environment import clean_bpy_path  # noqa: PLC0415

    clean_bpy_path()
    import handsculpt as hs  # noqa: PLC0415

    hs.set_num_threads(threads)


def _worker_progress(name: str, first: int, done: int, total: int) -> None:
    if _QUEUE is not None:
        _QUEUE.put((name, first, done, total))


def _in_worker(fn, task):
    return fn(task, progress=_worker_progress)


class ProcessExecutor:
    """n 'spawn' worker processes on this machine, each with cpu_count // n kernel threads;
    their progress comes back through a queue."""

    def __init__(self, n: int, bar: Progress):
        import multiprocessing as mp  # noqa: PLC0415
        from concurrent.futures import ProcessPoolExecutor  # noqa: PLC0415

        ctx = mp.get_context("spawn")
        self.n, self.bar = n, bar
        self.queue = ctx.Queue()
        threads = max(1, (os.cpu_count() or 1) // n)
        self.pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx,
                                        initializer=_worker_init,
                                        initargs=(self.queue, threads, os.getpid()))
        self.running = 0

    def slots(self) -> int:
        return self.n

    def submit(self, fn, task, priority: int = 0) -> Future:
        return self.pool.submit(_in_worker, fn, task)

    def busy(self) -> tuple[int, int]:
        return min(self.running, self.n), self.n

    def poll(self, tasks) -> None:
        import queue as queue_module  # noqa: PLC0415

        self.running = len(tasks)
        while True:
            try:
                name, first, done, total = self.queue.get_nowait()
            except (queue_module.Empty, OSError, ValueError):
                return
            self.bar.update(name, first, done, total)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)
        self.poll([])
        self.queue.close()

    def abort(self) -> None:
        """The run stops (Ctrl-C): the workers terminated where they are (SIGTERM; their parts
        and sidecars as a kill leaves them, for --resume), the pool shut down."""
        for process in list((getattr(self.pool, "_processes", None) or {}).values()):
            if process.is_alive():
                process.terminate()
        self.pool.shutdown(wait=True, cancel_futures=True)
        self.queue.close()


def _died(task, exc: BaseException) -> str:
    """The error of a task whose process (or worker) died under it."""
    from concurrent.futures.process import BrokenProcessPool  # noqa: PLC0415

    job = task.job if isinstance(task, ChunkTask) else task.plan.job
    if isinstance(exc, BrokenProcessPool):
        return f"{job.log}: the worker process died"
    if type(exc).__name__ == "KilledWorker":
        return (f"{job.source}: the cluster's workers died running it, each time it was sent "
                f"({exc})")
    return describe_error(exc, job.source)


def schedule(plans: Sequence[JobPlan], executor, bar: Progress, *, resume: bool = False,
             quiet: bool = False, run_id: str = "",
             environment: dict | None = None, lock_wait: float = 0.0) -> dict[str, JobResult]:
    """Runs the plans' chunks and stitches on executor; {job name: result}."""
    results: dict[str, JobResult] = {}
    done: dict[str, dict[int, ChunkResult]] = {}
    queue: collections.deque[ChunkTask] = collections.deque()
    inflight: dict = {}
    by_name = {plan.job.name: plan for plan in plans}

    def finish(result: JobResult) -> None:
        results[result.name] = result
        bar.finish(result)
        report(result, bar.stream, quiet)

    for plan in plans:
        bar.planned(plan.job.name, plan.frames)
        if plan.done is not None:
            finish(skipped_result(plan))
            continue
        done[plan.job.name] = {}
        queue.extend(ChunkTask(job=plan.job, chunk=chunk, frames=plan.frames, start=plan.start,
                               end=plan.end, fingerprint=plan.fingerprint, resume=resume,
                               run_id=run_id, lock_wait=lock_wait, environment=environment)
                     for chunk in plan.chunks)

    def fail(plan: JobPlan, chunk: ChunkResult) -> None:
        name = plan.job.name
        for future in [f for f, (k, t) in inflight.items()
                       if k == "chunk" and t.job.name == name]:
            future.cancel()
            del inflight[future]
        kept = [t for t in queue if t.job.name != name]
        queue.clear()
        queue.extend(kept)
        result = job_result(plan, sorted(done[name].values(), key=lambda c: c.first))
        result.error = chunk.error
        finish(result)

    def submit(kind: str, fn, task, priority: int = 0) -> None:
        try:
            future = executor.submit(fn, task, priority=priority)
        except Exception as exc:  # noqa: BLE001: a broken pool fails the task's job
            future = Future()
            future.set_exception(exc)
        inflight[future] = (kind, task)

    def collect() -> bool:
        found = False
        for future in [f for f in inflight if f.done()]:
            if future not in inflight:       # dropped with its failed job
                continue
            kind, task = inflight.pop(future)
            found = True
            try:
                outcome = future.result()
            except Exception as exc:  # noqa: BLE001: the process under the task died
                outcome = None
                error = _died(task, exc)
            if kind == "stitch":
                if outcome is None:
                    outcome = job_result(task.plan, task.chunks)
                    outcome.error = error
                finish(outcome)
                continue
            if kind == "whole":                  # (chunk result, job result or None)
                stitched = None
                if outcome is not None:
                    outcome, stitched = outcome
                task = task.chunk
            plan = by_name[task.job.name]
            if task.job.name in results:     # its job failed already
                continue
            if outcome is None:
                outcome = ChunkResult(name=task.job.name, first=task.chunk.first,
                                      count=task.chunk.count, error=error)
            done[plan.job.name][task.chunk.first] = outcome
            if outcome.ok:
                bar.chunk_done(plan.job.name, task.chunk.first, outcome.kept, task.chunk.count)
            else:
                fail(plan, outcome)
            if kind == "whole" and outcome.ok:
                finish(stitched)
            elif outcome.ok and len(done[plan.job.name]) == len(plan.chunks):
                chunks = [done[plan.job.name][c.first] for c in plan.chunks]
                submit("stitch", stitch_job, StitchTask(plan, chunks, environment),
                       priority=1)
        return found

    while queue or inflight:
        while collect():
            pass
        while queue and sum(k != "stitch" for k, _ in inflight.values()) < executor.slots():
            task = queue.popleft()
            if task.chunk.single:
                submit("whole", run_whole, WholeTask(by_name[task.job.name], task, environment))
            else:
                submit("chunk", run_chunk, task)
            if isinstance(executor, SerialExecutor):
                break                        # collect it (and stitch) before the next
        executor.poll([t.chunk if k == "whole" else t for k, t in inflight.values()
                       if k != "stitch"])
        if inflight and not any(f.done() for f in inflight):
            time.sleep(0.05)
    return results


def run_local(jobs: Sequence[Job], bar: Progress, *, n_jobs: int = 1, resume: bool = False,
              quiet: bool = False, chunk_frames: int | None = None) -> list[JobResult]:
    """Runs the jobs on this machine: n_jobs 1 in this process, n_jobs > 1 in that many 'spawn'
    worker processes; jobs cut into chunks of chunk_frames frames where given (else whole).
    Results in job order."""
    plans, results = make_plans(jobs, resume, chunk_frames, bar, quiet)
    chunks = sum(len(p.chunks) for p in plans if p.done is None)
    executor = ProcessExecutor(min(n_jobs, chunks), bar) if n_jobs > 1 and chunks > 1 else \
        SerialExecutor(bar.update)
    bar.busy = executor.busy
    try:
        results.update(schedule(plans, executor, bar, resume=resume, quiet=quiet,
                                run_id=uuid.uuid4().hex))
    except BaseException:                # Ctrl-C (KeyboardInterrupt) or a failure here
        executor.abort()
        raise
    executor.close()
    bar.close()
    return [results[job.name] for job in jobs]


def make_plans(jobs: Sequence[Job], resume: bool, chunk_frames: int | None, bar: Progress,
               quiet: bool) -> tuple[list[JobPlan], dict[str, JobResult]]:
    """The jobs' plans, and the results of the jobs that cannot be planned (reported here);
    UsageError, the whole run refused before anything runs, for an option a job's files show
    to be wrong (plan_job)."""
    plans, failed = [], {}
    for job in jobs:
        try:
            plans.append(plan_job(job, resume=resume, chunk_frames=chunk_frames))
        except UsageError:
            raise
        except Exception as exc:  # noqa: BLE001: a job's failure is reported, the others go on
            result = JobResult(name=job.name, log=job.log, ok=False,
                               error=describe_error(exc, job.source))
            failed[job.name] = result
            bar.finish(result)
            report(result, bar.stream, quiet)
    return plans, failed


def run_job(job: Job, *, resume: bool = False, progress=None) -> JobResult:
    """Runs one job in this process: its plan, its chunk, its stitch (no folder lock: run_batch
    takes that). progress(name, done, total) as the job's frames go."""
    def chunk_progress(name: str, first: int, done: int, total: int) -> None:
        if progress:
            progress(name, first + done, first + total)

    bar = Progress([job], quiet=True)
    plans, failed = make_plans([job], resume, None, bar, True)
    if failed:
        return failed[job.name]
    results = schedule(plans, SerialExecutor(chunk_progress), bar, resume=resume, quiet=True,
                       run_id=uuid.uuid4().hex)
    return results[job.name]

