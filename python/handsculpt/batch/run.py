"""Batch chunk runner: one chunk of a job's frames deformed and written to its part, in this
process, wherever that is (the run's own process, a local worker process, a Dask worker).

The job is prepared once per process and kept while its chunks come (Prepared): the logs read,
the mesh loaded in Blender (batch's mesh.py) and bound in the object's local space to each hand
at the bind time exactly as the add-on binds (hands.bind_hand), the plan checked against the
mesh (plan.check_plan). Frames are deformed as the add-on deforms (hands.HandFrames; --method
earlier: hs.deform_earlier), their grids computed in blocks of GRID_CHUNK frames aligned to
absolute frame indices, so that every frame is computed from the same arrays however the job is
cut or resumed. The part grows frame by frame; its sidecar is rewritten at least every
SIDECAR_INTERVAL seconds after a flush and fsync, and says when the part is complete (with the
chunk's largest displacement and the job's figures, so that a resume need not load the mesh
for it).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..atomic import WriteError, atomic_path
from .checks import Displacement, JobFigures
from .files import (SIDECAR_INTERVAL, finished_sidecar, frame_offset, lock_name, part_path,
                    ply_path, resume_state, sidecar_path, write_json)
from .hands import HandFrames, bind_hand, read_job_hands
from .lock import OutputLock
from .mesh import BatchError, load_mesh, mesh_axes
from .pc2 import PC2Writer, pc2_header
from .plan import check_disk, check_plan
from .settings import BatchSettings, Chunk, Job

__all__ = ["ChunkResult", "ChunkTask", "GRID_CHUNK", "PAUSE_AFTER_ENV", "PAUSE_ONCE_ENV",
           "STOP_AFTER_ENV", "STOP_EXIT_CODE", "describe_error", "forget", "prepare",
           "run_chunk"]

# Frames whose grids are computed together, in blocks starting at multiples of this absolute
# frame index, so that a chunk or a resumed run computes every frame from the same arrays.
GRID_CHUNK = 256
# Test hook: a chunk stops dead (os._exit) after writing this many frames in this process.
STOP_AFTER_ENV = "HANDSCULPT_BATCH_STOP_AFTER"
STOP_EXIT_CODE = 75           # the exit status of a chunk stopped by STOP_AFTER_ENV
# Test hook: a chunk checkpoints after this many frames and then sleeps (holding its lock) for
# up to PAUSE_SECONDS, so that a test can start a second run beside it or kill it. With
# PAUSE_ONCE_ENV naming a file, only the process that creates that file pauses (it writes its
# pid and its parent's there): the task run again after the kill goes on.
PAUSE_AFTER_ENV = "HANDSCULPT_BATCH_PAUSE_AFTER"
PAUSE_ONCE_ENV = "HANDSCULPT_BATCH_PAUSE_ONCE"  # test hook: see PAUSE_AFTER_ENV
PAUSE_SECONDS = 120.0

# One Blender scene per process: chunks in threads of one process (a Dask worker with several
# threads) take turns.
_BLENDER = threading.Lock()


@dataclasses.dataclass
class ChunkTask:
    """One chunk of a job's plan to run: what the runner needs, and nothing that needs a
    Blender to pickle. run_id names the run (a part it wrote is continued when its task runs
    again after a worker died); lock_wait: seconds to wait for the chunk's lock (a worker the
    scheduler gave up on may still be finishing it); environment: the client's
    (environment.check_environment, on a cluster)."""

    job: Job
    chunk: Chunk
    frames: int                       # the job's
    start: float                      # the job's first and last frame times
    end: float
    fingerprint: dict[str, Any]
    resume: bool = False
    run_id: str = ""
    lock_wait: float = 0.0
    environment: dict[str, str] | None = None


@dataclasses.dataclass
class ChunkResult:
    """What a chunk did: ok, or the error naming the file; the frames found on disk and those
    written now; the job's figures with this chunk's largest displacement."""

    name: str
    first: int
    count: int
    ok: bool = False
    error: str | None = None
    warnings: list[str] = dataclasses.field(default_factory=list)
    vertices: int = 0
    planned_bytes: int = 0
    figures: JobFigures | None = None
    kept: int = 0                      # frames already on disk
    written: int = 0
    timings: dict[str, float] = dataclasses.field(default_factory=dict)


def describe_error(exc: BaseException, source: str) -> str:
    """A job's error for its summary: the message of ours and of a log's; an OSError with the
    file it names; anything else with its type and the job's source."""
    from ..logs import LogFormatError  # noqa: PLC0415

    if isinstance(exc, (BatchError, LogFormatError, WriteError)):
        return str(exc)
    if isinstance(exc, OSError) and getattr(exc, "filename", None):
        return f"{exc.filename}: {exc.strerror or exc}"
    return f"{source}: {type(exc).__name__}: {exc}"


# ---------------------------------------------------------------------------------------------
# The job, prepared once per process


class Prepared:
    """A job ready to deform in this process's Blender: its hands, the object bound to them,
    the rest positions and the local <- hand mm transform, the figures of the bind."""

    def __init__(self, job: Job, frames: int, start: float, end: float):
        import handsculpt.blender as hsb  # noqa: PLC0415

        from ..blender._common import local_from_anchor, read_positions  # noqa: PLC0415

        settings = job.settings
        self.job, self.frames, self.start = job, frames, start
        self.timings: dict[str, float] = {}
        self.hands, _ = read_job_hands(job.log, job.right_log)   # its warnings: the plan's
        hands = self.hands
        two = len(hands.hands) == 2
        t = time.perf_counter()
        obj = load_mesh(job.mesh, settings.object_name, settings.up_axis, settings.forward_axis)
        axes = mesh_axes(job.mesh, settings.up_axis, settings.forward_axis)
        self.timings["import_s"] = time.perf_counter() - t
        self.triangles = _triangle_count(obj.data) if "ply" in settings.formats else 0
        self.planned = check_plan(job, hands, start, end, frames, len(obj.data.vertices),
                                  self.triangles)

        # The anchor and the bind of each hand, as the add-on binds one.
        t = time.perf_counter()
        anchor = _setup_anchor(obj, settings)
        self.bind_settings = bind_settings = settings.bind_settings()
        bind_time = start if settings.bind_time is None else settings.bind_time
        bind_grids = {h: g[0] for h, g in hands.grids_at([bind_time]).items()}
        if hsb.is_bound(obj):
            hsb.unbind_object(obj)
        self.earlier = bind_settings.method == "earlier"
        bindings = {}
        for h in hands.hands:
            try:
                bindings[h] = bind_hand(obj, anchor, bind_grids[h], bind_settings,
                                        hands.models[h].palm_sign, h if two else None,
                                        settings.blend_rule)
            except ValueError as exc:
                raise BatchError(f"{job.mesh}: cannot bind {obj.name!r} to the "
                                 f"{h + ' ' if two else ''}hand of {hands.files[h]} at "
                                 f"{bind_time} s ({exc})") from None
        self.obj, self.anchor = obj, anchor
        self.rest = read_positions(obj.data)
        self.matrix = local_from_anchor(obj, anchor)
        self.binding = bindings[hands.hands[0]]
        self.deformer = None if self.earlier else HandFrames(
            bindings, self.rest, self.matrix, bind_grids, settings.border_mm, settings.blend_rule)
        self.faces = _triangles(obj.data) if "ply" in settings.formats else None
        self.timings["bind_s"] = time.perf_counter() - t
        by_hand = self.deformer.mapped() if two else None      # {left, right, both}
        self.figures = JobFigures(
            vertices=len(self.rest),
            mapped=by_hand.pop("both") if two else int(self.binding.mapped_count),
            axes=str(axes), axes_hint=axes.hint(), mapped_by_hand=by_hand)
        if job.strict and self.figures.few_mapped():      # nothing worth writing
            raise BatchError(f"job {job.name} ({job.source}, mesh {job.mesh}), --strict: "
                             f"{self.figures.few_mapped()}; nothing written")

    def deform(self, grids: dict, j: int, out: np.ndarray) -> None:
        """Frame j of a block's grids ({hand: (m, 5, 5, 3) mm}) into out."""
        if self.earlier:
            import handsculpt as hs  # noqa: PLC0415

            from ..blender._common import transform_points  # noqa: PLC0415

            grid_now = transform_points(self.matrix, hs.extend_grid(
                grids[self.hands.hands[0]][j], self.job.settings.border_mm))
            hs.deform_earlier(self.binding, self.rest, grid_now,
                              alpha=self.bind_settings.alpha, out=out)
        else:
            self.deformer.deform(grids, j, out)


_PREPARED: tuple[tuple, Prepared] | None = None


def prepare(job: Job, frames: int, start: float, end: float, fingerprint: dict) -> Prepared:
    """The job prepared in this process: the one kept from its last chunk where it is the same
    job (name and fingerprint), else loaded and bound now."""
    global _PREPARED
    key = (job.name, job.out_dir, repr(sorted(fingerprint.items())), frames, start, end)
    if _PREPARED is not None and _PREPARED[0] == key:
        return _PREPARED[1]
    _PREPARED = None
    found = Prepared(job, frames, start, end)
    _PREPARED = (key, found)
    return found


def forget() -> None:
    """Drops the prepared job (its object is about to change: the stitcher's exports)."""
    global _PREPARED
    _PREPARED = None


# ---------------------------------------------------------------------------------------------
# One chunk


def run_chunk(task: ChunkTask,
              progress: Callable[[str, int, int, int], None] | None = None) -> ChunkResult:
    """Runs one chunk, holding its lock; never raises for a bad log or mesh, or a chunk another
    run holds (the result says what went wrong). progress(job name, chunk's first frame, frames
    done of the chunk, its frame count)."""
    job, chunk = task.job, task.chunk
    result = ChunkResult(name=job.name, first=chunk.first, count=chunk.count)
    what = f"{job.out_dir} (job {job.name}" + \
        ("" if chunk.single else f", frames {chunk.first}..{chunk.end - 1}") + ")"
    try:
        if task.environment is not None:
            from .environment import check_environment  # noqa: PLC0415

            check_environment(task.environment)
        with _BLENDER, OutputLock(job.out_dir, lock_name(job, chunk), what,
                                  wait=task.lock_wait):
            _run_chunk(task, progress, result)
        result.ok = True
    except Exception as exc:  # noqa: BLE001: a job's failure is reported, the others go on
        result.error = describe_error(exc, job.source)
    return result


def _finished(task: ChunkTask, result: ChunkResult) -> bool:
    """A chunk complete on disk (files.finished_sidecar): its result from its sidecar."""
    sidecar = finished_sidecar(task.job, task.chunk, task.fingerprint, task.run_id, task.resume)
    figures = JobFigures.from_dict(sidecar.get("checks")) if sidecar else None
    if figures is None:
        return False
    result.figures = figures
    result.vertices = figures.vertices
    result.planned_bytes = int(sidecar.get("planned_bytes", 0))
    result.kept = task.chunk.count
    return True


def _run_chunk(task: ChunkTask, progress, result: ChunkResult) -> None:
    job, chunk, settings = task.job, task.chunk, task.job.settings
    if _finished(task, result):
        return
    prep = prepare(job, task.frames, task.start, task.end, task.fingerprint)
    result.timings.update(prep.timings)
    prep.timings = {}                    # counted once, by the first chunk that prepared it
    n = len(prep.rest)
    result.vertices, result.planned_bytes = n, prep.planned
    figures = result.figures = dataclasses.replace(prep.figures)

    # Resume state, the disk, then the first writes.
    part, sidecar = part_path(job, chunk), sidecar_path(job, chunk)
    start_frame = task.start * settings.fps   # PC2: frame 0 of the timeline is log time 0
    header = pc2_header(n, task.frames, start_frame)
    done, notes = resume_state(job, chunk, task.fingerprint, n, header, task.resume,
                               task.run_id)
    result.warnings += notes
    check_disk(job, prep.planned - _kept_bytes(task, n, done))
    Path(job.out_dir).mkdir(parents=True, exist_ok=True)
    result.kept = done
    ply_dir = job.path("_ply")
    if prep.faces is not None:
        ply_dir.mkdir(exist_ok=True)

    stop_after = int(os.environ.get(STOP_AFTER_ENV, "0") or 0)
    pause_after = int(os.environ.get(PAUSE_AFTER_ENV, "0") or 0)
    writer = PC2Writer(part, n, task.frames, start_frame=start_frame, sample_rate=1.0,
                       resume_frames=done, first=chunk.first, frames=chunk.count)
    out = np.empty_like(prep.rest)
    moved = Displacement(prep.rest, prep.matrix)
    if done:
        moved.show_frames(np.memmap(part, dtype="<f4", mode="r",
                                    offset=frame_offset(chunk.first, n), shape=(done, n, 3)),
                          first=chunk.first)
    t_frames = time.perf_counter()
    t_write = 0.0
    last_sync = time.monotonic()
    written = 0

    def checkpoint(**more) -> None:
        writer.sync()
        write_json(sidecar, {"fingerprint": task.fingerprint, "vertices": n,
                             "frames_done": writer.frames, "frames": chunk.count,
                             "first": chunk.first, "job_frames": task.frames,
                             "run": task.run_id, **more})

    try:
        if done == 0:
            checkpoint()
        lo, hi = chunk.first + done, chunk.end
        for block in range(lo - lo % GRID_CHUNK, hi, GRID_CHUNK):
            block_end = min(block + GRID_CHUNK, task.frames)
            grids = prep.hands.grids_at(_block_times(task, block, block_end))
            for j in range(max(lo - block, 0), min(hi, block_end) - block):
                frame = block + j
                moved.wait()                 # the last frame's measure is done with out
                prep.deform(grids, j, out)
                moved.start(out, frame)      # beside the writes
                tw = time.perf_counter()
                writer.write(out)
                if prep.faces is not None:
                    from ..plyio import write_ply  # noqa: PLC0415
                    with atomic_path(ply_path(job, frame)) as tmp:
                        write_ply(tmp, out, prep.faces)
                t_write += time.perf_counter() - tw
                written += 1
                now = time.monotonic()
                hook = written in (stop_after, pause_after)
                if now - last_sync >= SIDECAR_INTERVAL or hook:
                    checkpoint()
                    last_sync = now
                    if progress:
                        progress(job.name, chunk.first, writer.frames, chunk.count)
                if stop_after and written == stop_after:
                    sys.stderr.flush()
                    os._exit(STOP_EXIT_CODE)
                if pause_after and written == pause_after:
                    _pause(job, written)
        moved.wait()
        writer.sync()
        figures.largest_mm, figures.largest_frame = moved.largest_mm, moved.frame
        checkpoint(complete=True, checks=figures.to_dict(), planned_bytes=prep.planned,
                   header=header.hex())
    finally:
        moved.close()
        writer.close()
    result.written = written
    result.timings["frames_s"] = time.perf_counter() - t_frames
    result.timings["write_s"] = t_write
    if progress:
        progress(job.name, chunk.first, chunk.count, chunk.count)


def _block_times(task: ChunkTask, first: int, end: int) -> np.ndarray:
    """Frame times of frames first .. end - 1, each as plan.frame_times gives it."""
    return task.start + np.arange(first, end, dtype=np.float64) / task.job.settings.fps


def _kept_bytes(task: ChunkTask, points: int, done: int) -> int:
    """Bytes of the job's PC2 already on disk, for the disk check: the part as far as it goes
    (its chunks' frames so far), at least this chunk's kept frames."""
    try:
        size = part_path(task.job).stat().st_size
    except OSError:
        size = 0
    kept = max(size, frame_offset(task.chunk.first + done, points) if done else 0)
    return min(kept, frame_offset(task.frames, points))


def _pause(job: Job, written: int) -> None:
    """The PAUSE_AFTER test hook (once per marker file with PAUSE_ONCE_ENV)."""
    marker = os.environ.get(PAUSE_ONCE_ENV)
    if marker:
        try:
            fd = os.open(marker, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            return
        os.write(fd, f"{os.getpid()} {os.getppid()}\n".encode())
        os.close(fd)
    print(f"{job.name}: paused after {written} frames ({PAUSE_AFTER_ENV})", file=sys.stderr,
          flush=True)
    time.sleep(PAUSE_SECONDS)


# ---------------------------------------------------------------------------------------------
# Blender side


def _find_anchor(obj):
    """The anchor of a .blend: the one obj is bound to, else an Empty with the anchor role."""
    import bpy  # noqa: PLC0415

    import handsculpt.blender as hsb  # noqa: PLC0415
    from handsculpt.blender.scene import ANCHOR_NAME  # noqa: PLC0415

    if hsb.is_bound(obj):
        name = str(hsb.binding_info(obj).get("anchor", ""))
        anchor = bpy.data.objects.get(name)
        if anchor is not None and anchor.type == "EMPTY":
            return anchor
    candidates = [o for o in bpy.data.objects
                  if o.type == "EMPTY" and o.get(hsb.ROLE_KEY) == "anchor"]
    named = bpy.data.objects.get(ANCHOR_NAME)
    if named is not None and named.type == "EMPTY" and named not in candidates:
        candidates.append(named)
    return candidates[0] if candidates else None


def _setup_anchor(obj, settings: BatchSettings):
    import handsculpt.blender as hsb  # noqa: PLC0415

    anchor = None if settings.anchor is not None else _find_anchor(obj)
    if anchor is None:
        anchor = hsb.ensure_anchor()
        if settings.anchor is not None:
            tx, ty, tz, scale = settings.anchor
            anchor.parent = None
            anchor.location = (tx, ty, tz)
            anchor.rotation_mode = "XYZ"
            anchor.rotation_euler = (0.0, 0.0, 0.0)
            anchor.delta_location = anchor.delta_rotation_euler = (0.0, 0.0, 0.0)
            anchor.delta_scale = (1.0, 1.0, 1.0)
            anchor.scale = (scale, scale, scale)
    return anchor


def _triangles(mesh) -> np.ndarray:
    mesh.calc_loop_triangles()
    tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", tris)
    return tris.reshape(-1, 3)


def _triangle_count(mesh) -> int:
    """Triangles of the mesh's loop triangulation (an n-gon gives n - 2), without computing it."""
    totals = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", totals)
    return int(np.maximum(totals.astype(np.int64) - 2, 0).sum())


