"""Batch plans: a job's frames (start, start + 1/fps, ... end, the log resampled), what its
outputs will weigh, the guards that refuse a plan before anything is written, and the cut of a
job into chunks of frames. The local run and the cluster run the same plans (schedule.py): every
frame depends only on the bind and its own time, so a job gives the same bytes however it is
cut and wherever its chunks run.

plan_job reads the job's logs (no Blender: a client without bpy can plan); what needs the mesh
(the vertex count in check_plan, the disk space in check_disk) is checked where a chunk runs,
before it writes (run.py)."""

from __future__ import annotations

import dataclasses
import gzip
import hashlib
import math
import shutil
import time
import zlib
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .files import read_json
from .hands import JobHands, read_job_hands
from .manifest import manifest_problems
from .mesh import BatchError, UsageError
from .pc2 import PC2_HEADER, PC2_MAX_SAMPLES
from .settings import FLOAT32_MAX, PLY_HEADER_BYTES, Chunk, Job

__all__ = ["FINGERPRINT_VERSION", "JobPlan", "check_disk", "check_plan", "chunk_ranges",
           "count_text", "fingerprint", "frame_count", "frame_times", "plan_job",
           "planned_bytes", "range_cause", "size_text"]

FINGERPRINT_VERSION = 1


def frame_count(start: float, end: float, fps: float) -> int:
    """How many frames frame_times gives, as a Python int however large (nothing is allocated);
    ValueError where (end - start) * fps overflows."""
    span = (end - start) * fps
    if not math.isfinite(span):
        raise ValueError(f"(end - start) x fps = ({end} - {start}) x {fps} overflows")
    return max(math.floor(span + 1e-9) + 1, 0)


def frame_times(start: float, end: float, fps: float) -> np.ndarray:
    """start, start + 1/fps, ... up to end (inclusive up to rounding), as Replay.grids."""
    return start + np.arange(frame_count(start, end, fps), dtype=np.float64) / fps


def planned_bytes(frames: int, vertices: int, triangles: int,
                  formats: Sequence[str]) -> dict[str, int]:
    """Bytes per output format of a job: PC2 exactly; per-frame PLY up to its header
    (PLY_HEADER_BYTES); Alembic and USD as one PC2 each, since they store every frame's
    positions; the .blend holds the mesh once and is not counted."""
    pc2 = PC2_HEADER.size + frames * 12 * vertices
    sizes = {"pc2": pc2}
    if "ply" in formats:
        sizes["ply"] = frames * (PLY_HEADER_BYTES + 12 * vertices + 13 * triangles)
    for f in ("abc", "usd"):
        if f in formats:
            sizes[f] = pc2
    return sizes


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _job_fingerprint(job: Job) -> dict[str, Any]:
    """What a finished or partial output depends on; a resume only continues a matching one."""
    mesh = Path(job.mesh)
    stat = mesh.stat() if mesh.exists() else None
    fingerprint = {"version": FINGERPRINT_VERSION, "log": job.log,
                   "log_sha256": _sha256(job.log), "mesh": job.mesh,
                   "mesh_size": stat.st_size if stat else None,
                   "mesh_mtime_ns": stat.st_mtime_ns if stat else None,
                   "settings": job.settings.to_dict()}
    if job.right_log is not None:
        fingerprint.update(right_log=job.right_log, right_log_sha256=_sha256(job.right_log))
    return fingerprint


def count_text(n: int) -> str:
    """A frame count for a message: 3,000,001; about 10^300 where digits would fill a line."""
    return f"{n:,}" if n < 10**15 else f"about 10^{len(str(n)) - 1}"


def size_text(n: int) -> str:
    """Bytes for a message, in decimal units as disks are sold: 54.0 GB, 512 bytes."""
    for unit, scale in (("EB", 10**18), ("PB", 10**15), ("TB", 10**12), ("GB", 10**9),
                        ("MB", 10**6), ("kB", 10**3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}" if n < 10**21 else \
                f"about 10^{len(str(n)) - 1} bytes"
    return f"{n} bytes"


def sample_lines(path: str, indices: Sequence[int]) -> dict[int, int]:
    """Line numbers of the samples at these indices (0 = the first sample), counted as read_log
    counts them (line 1 the header; blank and # lines are no samples). Streams the file, plain
    or gzip; a sample beyond a damaged end is left out."""
    wanted, found = {int(i) for i in indices}, {}
    with open(path, "rb") as raw:
        gz = raw.read(2) == b"\x1f\x8b"
    sample = -1
    try:
        with (gzip.open(path, "rb") if gz else open(path, "rb")) as f:
            for number, line in enumerate(f, start=1):
                if number == 1:
                    continue
                text = line.decode("ascii", "replace").strip()
                if not text or text.startswith("#"):
                    continue
                sample += 1
                if sample in wanted:
                    found[sample] = number
                    if len(found) == len(wanted):
                        break
    except (OSError, EOFError, ValueError, zlib.error):
        pass                                     # read_log has said what is wrong with it
    return found


def range_cause(job: Job, replay, start: float, end: float, lines: bool = True) -> str:
    """What makes the range long: --start / --end beyond the log, one gap between two samples
    that is most of it (a stray timestamp, named by line and time; by sample without lines),
    or the log's own span. replay: a Replay, or a job's JobHands (said for each hand)."""
    if isinstance(replay, JobHands):
        return replay.range_cause(job, start, end, range_cause)
    settings, times = job.settings, replay.times
    if settings.end is not None and end > replay.end:
        return (f"--end {end:g} is {end - replay.end:g} s after the log's last sample "
                f"(t = {replay.end:g} s).")
    if settings.start is not None and start < replay.start:
        return (f"--start {start:g} is {replay.start - start:g} s before the log's first "
                f"sample (t = {replay.start:g} s).")
    first = max(int(np.searchsorted(times, start, side="right")) - 1, 0)
    last = min(int(np.searchsorted(times, end, side="left")), len(times) - 1)
    if last > first and end > start:
        gaps = np.diff(times[first:last + 1])
        k = int(np.argmax(gaps))
        if gaps[k] > 0.5 * (end - start):
            a, b = first + k, first + k + 1
            found = sample_lines(job.log, (a, b)) if lines else {}
            where = [f"line {found[i]} " if i in found else f"sample {i + 1} " for i in (a, b)]
            return (f"One gap is most of it: in {job.log} the samples at {where[0]}"
                    f"(t = {times[a]:g} s) and {where[1]}(t = {times[b]:g} s) are "
                    f"{gaps[k]:g} s apart; a stray timestamp?")
    return f"The log's {len(times):,} samples span t = {replay.start:g} .. {replay.end:g} s."


def check_plan(job: Job, replay, start: float, end: float, frames: int, vertices: int,
                triangles: int) -> int:
    """The planned bytes of the job's outputs; BatchError, before anything is written, for a
    plan past the job's PlanLimits or what PC2 can hold."""
    settings, limits = job.settings, job.limits
    start_frame = start * settings.fps
    if not abs(start_frame) <= FLOAT32_MAX:
        raise BatchError(f"{job.log}: the PC2 start frame, start x fps = {start:g} x "
                         f"{settings.fps:g}, does not fit its float32 field; expected "
                         f"|--start x --fps| <= {FLOAT32_MAX:.3g}")
    sizes = planned_bytes(frames, vertices, triangles, settings.formats)
    total = sum(sizes.values())
    over, allow = [], []
    if frames > PC2_MAX_SAMPLES:
        over.append(f"PC2's {PC2_MAX_SAMPLES:,} frames (its int32 count; no option lifts it)")
    elif limits.max_frames is not None and frames > limits.max_frames:
        over.append(f"{limits.max_frames:,} frames")
        allow.append(f"--max-frames {frames}")
    if limits.max_bytes is not None and total > limits.max_bytes:
        over.append(size_text(limits.max_bytes))
        allow.append(f"--max-gb {-(-total // 10**9)}")
    if not over:
        return total
    parts = ", ".join(f"{name} {size_text(size)}" for name, size in sizes.items())
    allowed = f", or allow it with {' '.join(allow)}" if frames <= PC2_MAX_SAMPLES else ""
    raise BatchError(
        f"{job.source}: refused before writing anything: the plan is {count_text(frames)} frames "
        f"(t = {start:g} .. {end:g} s at --fps {settings.fps:g}) of {vertices:,} vertices, "
        f"{size_text(total)} ({parts}), over the limit of {' and '.join(over)}. "
        f"{range_cause(job, replay, start, end)} Narrow the range with --start / --end"
        f"{allowed}.")


def check_disk(job: Job, needed: int) -> None:
    """BatchError where the folder's file system has less free space than needed bytes."""
    folder = Path(job.out_dir)
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if needed > free:
        raise BatchError(f"{job.out_dir}: not enough free disk space for {job.name}: its "
                         f"outputs need {size_text(needed)}, the disk has {size_text(free)} free "
                         f"(refused before writing anything)")




# ---------------------------------------------------------------------------------------------
# The plan of a job


def fingerprint(job: Job, frames: int, hands: JobHands) -> dict[str, Any]:
    """What a finished job or a part depends on: the log(s) (path and sha256), the mesh (path,
    size, mtime), the settings and the frame count; with two hands, which hands and the blend
    rule (one-hand fingerprints stay those of earlier runs). A resume continues only a part
    whose sidecar holds the same."""
    found = _job_fingerprint(job)
    found["frames"] = frames
    if len(hands.hands) == 2:
        found.update(hands=list(hands.hands), blend_rule=job.settings.blend_rule)
    return found


def chunk_ranges(frames: int, chunk_frames: int | None) -> list[Chunk]:
    """The job's frames cut into chunks of chunk_frames (the last shorter); one chunk, the
    whole job, where chunk_frames is None or not under frames."""
    if not chunk_frames or frames <= chunk_frames:
        return [Chunk(0, frames, single=True)]
    return [Chunk(first, min(chunk_frames, frames - first), single=False)
            for first in range(0, frames, chunk_frames)]


@dataclasses.dataclass
class JobPlan:
    """A job's frames and how they are cut: frames at start, start + 1/fps, ... (frame_times),
    the chunks, the fingerprint its parts and manifest carry, the logs' warnings and, with
    --resume, the manifest of a job already complete (nothing to run)."""

    job: Job
    frames: int
    start: float
    end: float
    fingerprint: dict[str, Any]
    chunks: list[Chunk]
    warnings: list[str] = dataclasses.field(default_factory=list)
    hands: str = ""                      # JobHands.label(): '' for one hand
    done: dict[str, Any] | None = None   # --resume: the finished job's NAME.json
    timings: dict[str, float] = dataclasses.field(default_factory=dict)


def plan_job(job: Job, *, resume: bool = False, chunk_frames: int | None = None) -> JobPlan:
    """The job's plan, from its logs (read before Blender is touched, so that a bad log fails
    fast). With resume, a job whose manifest is this run's and whose outputs all match it
    (manifest.manifest_problems) is done (plan.done); a warning names each output that does not
    match, and the job is done again. BatchError (or the logs' LogFormatError) naming the file
    for a log that cannot be read, an empty range, a range with more frames than a float counts,
    or two hands with the earlier method; UsageError (the whole run refused) for a --bind-time
    outside the logs' span (it would be clamped to their first or last sample) or a --pair file
    that is not that hand's (hands.read_job_hands)."""
    t0 = time.perf_counter()
    settings = job.settings
    hands, messages = read_job_hands(job.log, job.right_log)
    if len(hands.hands) == 2 and settings.method == "earlier":
        raise BatchError(f"{hands.label()}: --method earlier binds one hand only; two hands "
                         "use the ray method (the default)")
    if settings.bind_time is not None and not hands.start <= settings.bind_time <= hands.end:
        raise UsageError("--bind-time", f"{settings.bind_time:g} s is outside the time range "
                         f"of {job.source}, t = {hands.start:g} .. {hands.end:g} s; give a "
                         "time in it (default: the start of the range)")
    start = hands.start if settings.start is None else settings.start
    end = hands.end if settings.end is None else settings.end
    if end < start:
        raise BatchError(f"{job.source}: the range {start} .. {end} s is empty")
    try:
        frames = frame_count(start, end, settings.fps)
    except ValueError:
        raise BatchError(f"{job.source}: refused before writing anything: the range t = "
                         f"{start:g} .. {end:g} s at --fps {settings.fps:g} has more frames "
                         f"than a float can count. {range_cause(job, hands, start, end)} "
                         f"Narrow the range with --start / --end.") from None
    found = fingerprint(job, frames, hands)
    done = None
    timings = {"log_s": time.perf_counter() - t0}
    if resume:
        t = time.perf_counter()
        manifest = read_json(job.path(".json"))
        problems: list[str] = []
        if manifest and manifest.get("complete") and manifest.get("fingerprint") == found \
                and not (problems := manifest_problems(job, manifest)):
            done = manifest
        messages = [*messages, *(f"{problem}; job {job.name} done again" for problem in problems)]
        timings["verify_s"] = time.perf_counter() - t
    # A plan past PC2's count or --max-frames is refused where the mesh is known (check_plan,
    # whose message names the bytes too): it is not cut.
    most = min(PC2_MAX_SAMPLES, job.limits.max_frames or PC2_MAX_SAMPLES)
    chunks = chunk_ranges(frames, chunk_frames) if frames <= most else \
        [Chunk(0, frames, single=True)]
    return JobPlan(job=job, frames=frames, start=start, end=end, fingerprint=found,
                   chunks=chunks, warnings=messages, hands=hands.label(), done=done,
                   timings=timings)
