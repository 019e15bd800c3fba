"""Batch outputs: a job's chunks stitched into its finished files, wherever the chunks ran.

The chunks have written their frames at their places in the job's part (files.py): once all
are complete the part is cut to its size and renamed NAME.pc2, the bytes a job not cut writes
(nothing is copied). Then the Blender outputs
(a .blend with the mesh and a Mesh Cache modifier playing the PC2, Alembic and USD through
Blender's exporters, each written to a temporary beside it and renamed: handsculpt.atomic), and
last NAME.json, the manifest that --resume checks the outputs against (manifest.py): the
fingerprint, frames, every file's path relative to the folder with its size and sha256, timings,
warnings and the figures of batch's checks (the largest displacement is the largest of the
chunks', at its first frame, as one pass over the frames finds it).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from pathlib import Path
from typing import Iterator

from ..atomic import WriteError, atomic_path, describe, fsync_folder
from .checks import JobFigures
from .files import frame_offset, lock_name, part_path, sidecar_path, stray_parts, write_json
from .lock import OutputLock
from .manifest import MANIFEST_VERSION, file_entries, pending_manifest
from .mesh import BatchError, _clean, _operator
from .plan import JobPlan
from .run import _BLENDER, ChunkResult, ChunkTask, describe_error, forget, prepare, run_chunk
from .settings import Job, JobResult

__all__ = ["StitchTask", "WholeTask", "check_figures", "job_result", "run_whole",
           "skipped_result", "stitch_job"]


@dataclasses.dataclass
class StitchTask:
    """A job whose chunks are all done: its plan and its chunks' results, in frame order."""

    plan: JobPlan
    chunks: list[ChunkResult]
    environment: dict[str, str] | None = None


@dataclasses.dataclass
class WholeTask:
    """A job that is not cut: its one chunk and then its stitch, in one task, so that the
    stitch finds the job prepared (its exports need the bound object)."""

    plan: JobPlan
    chunk: ChunkTask
    environment: dict[str, str] | None = None


def run_whole(task: WholeTask, progress=None) -> tuple[ChunkResult, JobResult | None]:
    """The chunk's result, and the job's (None where the chunk failed)."""
    chunk = run_chunk(task.chunk, progress)
    if not chunk.ok:
        return chunk, None
    return chunk, stitch_job(StitchTask(task.plan, [chunk], task.environment))


def job_result(plan: JobPlan, chunks: list[ChunkResult]) -> JobResult:
    """The job's result so far from its plan and its chunks' results: the frames, those kept
    and written, the vertices, the planned bytes, the warnings and timings (summed over the
    chunks), the figures with the largest displacement of all the chunks."""
    job = plan.job
    result = JobResult(name=job.name, log=job.log, ok=False, frames=plan.frames,
                       hands=plan.hands, chunks=len(plan.chunks))
    result.warnings += plan.warnings
    result.timings.update(plan.timings)
    figures = None
    for chunk in chunks:
        result.warnings += chunk.warnings
        result.resumed_from += chunk.kept
        result.frames_written += chunk.written
        result.vertices = chunk.vertices or result.vertices
        result.planned_bytes = chunk.planned_bytes or result.planned_bytes
        for key, value in chunk.timings.items():
            result.timings[key] = result.timings.get(key, 0.0) + value
        if chunk.figures is None:
            continue
        if figures is None:
            figures = dataclasses.replace(chunk.figures, largest_mm=0.0, largest_frame=-1)
        largest = chunk.figures.largest_mm
        if largest is not None and largest > figures.largest_mm:   # the first of equals
            figures.largest_mm, figures.largest_frame = largest, chunk.figures.largest_frame
    result.figures = figures
    return result


def stitch_job(task: StitchTask, progress=None) -> JobResult:
    """The job's finished files from its chunks' parts, holding the job's lock; never raises
    (the result says what went wrong)."""
    plan = task.plan
    job = plan.job
    result = job_result(plan, task.chunks)
    try:
        if task.environment is not None:
            from .environment import check_environment  # noqa: PLC0415

            check_environment(task.environment)
        with _BLENDER, OutputLock(job.out_dir, lock_name(job), f"{job.out_dir} (job "
                                  f"{job.name})", wait=5.0):
            _stitch(plan, result)
        result.ok = True
    except Exception as exc:  # noqa: BLE001: a job's failure is reported, the others go on
        result.error = describe_error(exc, job.source)
    return result


def _stitch(plan: JobPlan, result: JobResult) -> None:
    job, settings = plan.job, plan.job.settings
    t0 = time.perf_counter()
    timings = result.timings
    n = result.vertices
    pc2_path = job.path(".pc2")
    part = part_path(job)
    size = frame_offset(plan.frames, n)
    have = part.stat().st_size if part.exists() else 0
    if have < size:
        raise BatchError(f"{part}: holds {have} bytes, its {plan.frames} frames need {size}; "
                         f"run the job again with --resume")
    write_json(job.path(".json"), pending_manifest(plan.fingerprint))   # the names stay claimed
    try:
        with open(part, "r+b") as f:
            f.truncate(size)             # anything past the frames: left by an older part
            os.fsync(f.fileno())
        os.replace(part, pc2_path)       # the part is the temporary of the PC2
    except OSError as exc:
        raise WriteError(pc2_path, describe(exc)) from None
    fsync_folder(pc2_path.parent)
    for chunk in plan.chunks:
        sidecar_path(job, chunk).unlink(missing_ok=True)
    for stray in stray_parts(job, plan.chunks):
        stray.unlink(missing_ok=True)
    timings["stitch_s"] = time.perf_counter() - t0
    outputs = [str(pc2_path)]
    if "ply" in settings.formats:
        outputs.append(str(job.path("_ply")))

    # Blender outputs: the mesh with a Mesh Cache modifier playing the PC2.
    t = time.perf_counter()
    if any(f in settings.formats for f in ("blend", "abc", "usd")):
        prep = prepare(job, plan.frames, plan.start, plan.end, plan.fingerprint)
        forget()                         # the object is about to change
        outputs += _blender_outputs(job, prep.obj, pc2_path, plan.frames)
    timings["export_s"] = time.perf_counter() - t
    t = time.perf_counter()
    entries = file_entries(job, plan.frames)
    timings["checksum_s"] = time.perf_counter() - t
    timings["total_s"] = sum(v for k, v in timings.items() if k != "total_s")
    result.outputs = outputs
    figures = result.figures
    if figures is not None:
        result.warnings += figures.problems()
    folder = Path(job.out_dir)
    write_json(job.path(".json"), {
        "complete": True, "manifest_version": MANIFEST_VERSION, "fingerprint": plan.fingerprint,
        "vertices": n, "frames": plan.frames,
        "outputs": [Path(p).relative_to(folder).as_posix() for p in outputs], "files": entries,
        "timings": timings, "warnings": result.warnings,
        "checks": figures.to_dict() if figures else None})
    check_figures(job, result, warn=False)


def check_figures(job: Job, result: JobResult, warn: bool = True) -> None:
    """The empty-result checks of checks.py on a finished (or skipped) job: warnings (warn:
    added to result.warnings here), and with job.strict a BatchError naming the job and the
    figure. The outputs stay: they are what the settings give; NAME.json records the checks."""
    figures = result.figures
    problems = figures.problems() if figures is not None else []
    if job.strict and problems:              # said once, as the error
        result.warnings = [w for w in result.warnings if w not in problems]
        raise BatchError(f"job {job.name} ({job.source}, mesh {job.mesh}), --strict: "
                         f"{'; '.join(problems)}")
    if warn:
        result.warnings += problems


def skipped_result(plan: JobPlan) -> JobResult:
    """The result of a job --resume found complete (plan.done: its NAME.json)."""
    job, manifest = plan.job, plan.done
    result = JobResult(name=job.name, log=job.log, ok=False, frames=plan.frames,
                       hands=plan.hands, skipped=True,
                       outputs=[str(Path(job.out_dir) / p) for p in manifest["outputs"]],
                       vertices=int(manifest.get("vertices", 0)), chunks=len(plan.chunks),
                       figures=JobFigures.from_dict(manifest.get("checks")))
    result.warnings += plan.warnings
    try:
        check_figures(job, result)
        result.ok = True
    except BatchError as exc:
        result.error = str(exc)
    return result


def _blender_outputs(job: Job, obj, pc2_path: Path, frames: int) -> list[str]:
    import bpy  # noqa: PLC0415

    import handsculpt.blender as hsb  # noqa: PLC0415

    hsb.unbind_object(obj)               # the .blend plays the cache, not the live binding
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, max(frames, 1)
    scene.render.fps = max(int(round(job.settings.fps)), 1)
    scene.render.fps_base = scene.render.fps / job.settings.fps
    mod = obj.modifiers.new("HandSculpt Cache", "MESH_CACHE")
    mod.cache_format = "PC2"
    mod.filepath = str(pc2_path)
    mod.time_mode = "FRAME"
    mod.play_mode = "SCENE"
    mod.frame_start = 1.0                 # scene frame 1 plays the cache's first frame
    mod.frame_scale = 1.0
    mod.forward_axis, mod.up_axis = "POS_Y", "POS_Z"
    outputs = []
    fmts = job.settings.formats
    for o in bpy.data.objects:
        o.select_set(o == obj)
    bpy.context.view_layer.objects.active = obj
    if "abc" in fmts:
        path = job.path(".abc")
        _export(("wm", "alembic_export"), path, start=1, end=max(frames, 1), selected=True)
        outputs.append(str(path))
    if "usd" in fmts:
        path = job.path(".usdc")
        _export(("wm", "usd_export"), path, selected_objects_only=True, export_animation=True)
        outputs.append(str(path))
    if "blend" in fmts:
        path = job.path(".blend")
        mod.filepath = "//" + pc2_path.name        # relative: the folder can move
        with _blender_temporary(path) as tmp:      # a copy: the session's file stays as it is
            bpy.ops.wm.save_as_mainfile(filepath=str(tmp), check_existing=False, copy=True,
                                        relative_remap=False)
        outputs.append(str(path))
    return outputs


@contextlib.contextmanager
def _blender_temporary(path: Path) -> Iterator[Path]:
    """atomic_path's temporary for Blender to write, ending in path's suffix (Blender and USD
    choose the format by it): .NAME.SUFFIX.tmp-PID-RANDOM.SUFFIX, renamed over path when
    written (atomic.is_temporary knows the name)."""
    with atomic_path(path) as tmp:
        named = tmp.with_name(tmp.name + path.suffix)
        try:
            yield named
            if not named.is_file():
                raise WriteError(path, "Blender wrote nothing")
            os.replace(named, tmp)
        finally:
            named.unlink(missing_ok=True)


def _export(op_name: tuple[str, str], path: Path, **kwargs) -> None:
    op = _operator(*op_name)
    if op is None:
        raise BatchError(f"{path}: this Blender has no {'.'.join(op_name)} exporter")
    props = {p.identifier for p in op.get_rna_type().properties}
    kwargs = {k: v for k, v in kwargs.items() if k in props}
    with _blender_temporary(path) as tmp:
        try:
            result = op(filepath=str(tmp), **kwargs)
        except RuntimeError as exc:
            raise BatchError(f"{path}: export failed ({_clean(exc)})") from None
        if "FINISHED" not in result or not tmp.exists():
            raise BatchError(f"{path}: export did not finish")

