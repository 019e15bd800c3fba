"""Batch progress: one line on stderr (frames done of all, jobs done, rate, ETA, and where the
work runs on several processes, the workers busy), and each job's summary when it ends."""

from __future__ import annotations

import sys
import time
from typing import Callable, Sequence

from .plan import size_text
from .settings import Job, JobResult

__all__ = ["Progress", "report"]


class Progress:
    """The run's progress line. update() takes a chunk's frames done (chunks are keyed by
    job and first frame); finish() a job's result. busy: a callable giving (workers busy,
    workers), said on the line where given."""

    def __init__(self, jobs: Sequence[Job], stream=None, quiet: bool = False,
                 busy: Callable[[], tuple[int, int]] | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        self.busy = busy
        self.done: dict[tuple[str, int], int] = {}
        self.total: dict[str, int] = {job.name: 0 for job in jobs}
        self.initial: dict[tuple[str, int], int] = {}
        self.jobs_done = 0
        self.failed = 0
        self.count = len(jobs)
        self.t0 = time.monotonic()
        self.last = 0.0
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def planned(self, name: str, frames: int) -> None:
        self.total[name] = frames

    def update(self, name: str, first: int, done: int, total: int) -> None:
        key = (name, first)
        self.initial.setdefault(key, done if done < total else 0)
        self.done[key] = max(done, self.done.get(key, 0))
        self.show()

    def chunk_done(self, name: str, first: int, kept: int, total: int) -> None:
        """A chunk ended, kept of its frames found on disk (not done in this run)."""
        key = (name, first)
        if kept >= total or key not in self.initial:
            self.initial[key] = kept
        self.done[key] = total

    def finish(self, result: JobResult) -> None:
        self.jobs_done += 1
        if not result.ok:
            self.failed += 1
        elif result.skipped:
            for key in [k for k in self.done if k[0] == result.name]:
                del self.done[key]
            self.initial[(result.name, -1)] = self.done[(result.name, -1)] = result.frames
            self.total[result.name] = result.frames
        self.show(force=True)

    def line(self) -> str:
        done, total = sum(self.done.values()), sum(self.total.values())
        fresh = done - sum(self.initial.get(k, 0) for k in self.done)
        elapsed = max(time.monotonic() - self.t0, 1e-9)
        rate = fresh / elapsed
        remaining = max(total - done, 0)
        eta = f"{remaining / rate:.0f} s" if rate > 0 else "?"
        failed = f", {self.failed} failed" if self.failed else ""
        workers = ""
        if self.busy is not None:
            busy, count = self.busy()
            workers = f", {busy}/{count} workers busy"
        return (f"batch: {done}/{total or '?'} frames, {self.jobs_done}/{self.count} jobs"
                f"{failed}, {rate:.1f} frames/s, ETA {eta}{workers}")

    def show(self, force: bool = False) -> None:
        if self.quiet:
            return
        now = time.monotonic()
        if not force and now - self.last < (0.2 if self.tty else 2.0):
            return
        self.last = now
        end = "\r" if self.tty else "\n"
        print(self.line(), end=end, file=self.stream, flush=True)

    def close(self) -> None:
        if not self.quiet and self.tty:
            print(file=self.stream, flush=True)


def report(result: JobResult, stream, quiet: bool) -> None:
    """The job's warnings and error, and (unless quiet) its summary."""
    stream = stream if stream is not None else sys.stderr
    for message in result.warnings:
        print(f"warning: {message}", file=stream, flush=True)
    if not result.ok:
        print(f"error: {result.name}: {result.error}", file=stream, flush=True)
    elif not quiet:
        how = "already complete, skipped" if result.skipped else \
            (f"resumed at frame {result.resumed_from}" if result.resumed_from else "done")
        size = f" ({size_text(result.planned_bytes)})" if result.planned_bytes else ""
        hands = f", {result.hands}" if result.hands else ""
        chunks = f", {result.chunks} chunks" if result.chunks > 1 else ""
        print(f"{result.name}: {result.frames} frames x {result.vertices:,} vertices{size}"
              f"{hands}{chunks}, {how}: {', '.join(result.outputs)}", file=stream, flush=True)
        if result.figures is not None:
            print(f"{result.name}: {result.figures.line()}", file=stream, flush=True)
