"""Batch deformation: recorded glove logs -> point caches of a mesh, with no one at a screen.

    handsculpt batch take1.hslog take2.hslog.gz --mesh apple.blend --object Apple --out caches/
    handsculpt batch take.hslog --mesh bust.obj --anchor "0,0,0,0.001" --format pc2 ply blend
    handsculpt batch both.hslog --mesh ball.ply --out caches/            # a two-hand log
    handsculpt batch t.left.hslog t.right.hslog --pair --mesh ball.ply --out caches/

Each log is one job: the mesh is loaded in Blender (bpy) from a .blend (object by name) or
through Blender's importers (OBJ, PLY, STL, glTF/GLB, USD, Alembic), bound in the object's local
space to the hand of the log at the bind time (the start of the range unless --bind-time says
otherwise) exactly as the add-on binds (handsculpt.blender.bind_object: the anchor transform maps
the hand's millimetres to the scene, P_c placed on the palm normal at d_c), and deformed at the
frame times start, start + 1/fps, ... (the log resampled by Replay.grids_at) as the add-on
deforms (refit in local space with the bind's parameters, the bind-time P_c). --method earlier
uses the paper's earlier method (§2, hs.bind_earlier / hs.deform_earlier on the same local 7x7
grid, blending parameter --alpha; the projection settings --mode and --dc do not apply). Frames
stream to a
PC2 point cache (local coordinates, what Blender's Mesh Cache modifier reads); optionally
per-frame PLY, a .blend with the mesh and a Mesh Cache modifier, Alembic and USD through
Blender's exporters.

Interruption and resume: the cache is written to NAME.pc2.part with a JSON sidecar
NAME.pc2.part.json saying how many frames are on disk (updated at least twice a second, after a
flush and fsync); --resume truncates the .part to that count and carries on, so the finished file
is byte-identical to an uninterrupted run's (every frame depends only on the bind and its own
time). A finished job leaves NAME.json (settings fingerprint, frames, timings); --resume skips a
job whose NAME.json matches. Jobs are independent and deterministic: results are identical for
any --jobs and any kernel thread count. A resumed part is checked first: one whose sidecar
fingerprint is not this run's (the log, the mesh or a setting changed) or whose header is not this
job's is restarted from frame 0, one shorter than its sidecar says is cut to its complete frames,
and leftover .tmp files are removed; each with a warning.

Guards, before anything is written: every number is checked (finite; d_c at least
MIN_CENTER_DISTANCE_MM from the palm in the central mode); a job whose plan passes --max-frames
or --max-gb (PlanLimits: a stray timestamp in a log, a huge --fps) is refused with the planned
frames and bytes, the sample that stretches the range and the option that allows it; so is one
whose outputs would not fit the free disk space. One run at a time per output folder: run_batch
holds an OutputLock (fcntl.flock, dropped by the kernel however the run ends, SIGKILL included)
and the process running a job one on the job; a second run fails at once naming the first (pid,
host, start time).

Empty results (handsculpt.batch_checks): each job's summary, on stderr and in NAME.json
("checks"), names the mapped fraction and the largest displacement over all frames (mm); under
1% mapped or a largest displacement of 0 is a warning, and with --strict a failed job. Mesh axes
(handsculpt.batch_mesh): --up-axis / --forward-axis go to the OBJ, PLY and STL importers (glTF,
USD, Alembic and .blend take none: an error), and the summary says which convention each mesh
was read with.

Two hands (handsculpt.batch_hands): a two-hand log, or with --pair a left and a right log named
STEM.left.* and STEM.right.*, is one job; each hand is bound to its own grid with its own P_c,
and their displacements combine by --blend-rule (two_hands.TwoHandBinding). A one-hand log runs
exactly as before, byte for byte.
"""

from __future__ import annotations

import argparse
import dataclasses
import gzip
import hashlib
import json
import math
import os
import shutil
import sys
import time
import zlib
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .checks import Displacement, JobFigures
from .hands import RULES, HandFrames, JobHands, bind_hand, log_stem, pair_logs, \
    read_job_hands
from .lock import LOCK_NAME, OutputLock
from .mesh import AXES, AXIS_FORMATS, BatchError, _clean, _operator, check_axes, \
    load_mesh, mesh_axes
from .pc2 import PC2_HEADER, PC2_MAGIC, PC2_MAX_SAMPLES, PC2Writer, pc2_header, read_pc2

__all__ = ["BatchError", "BatchSettings", "Job", "JobResult", "LOCK_NAME", "OutputLock",
           "PC2_HEADER", "PC2_MAGIC", "PC2Writer",
           "PlanLimits", "FORMATS", "JobFigures", "add_arguments", "frame_count", "frame_times",
           "load_mesh", "make_jobs", "planned_bytes", "read_pc2", "run_batch", "run_job", "main"]

FORMATS = ("pc2", "ply", "blend", "abc", "usd")
# Frames whose grids are computed together; chunks start at multiples of this absolute frame
# index, so that a resumed run computes every frame from exactly the same arrays.
GRID_CHUNK = 256
# The sidecar of a .part file is rewritten at least this often (seconds).
SIDECAR_INTERVAL = 0.5
# Test hook: a job stops dead (os._exit) after writing this many frames in this process.
STOP_AFTER_ENV = "HANDSCULPT_BATCH_STOP_AFTER"
STOP_EXIT_CODE = 75
# Test hook: a job checkpoints after this many frames and then sleeps (holding the output lock)
# for up to PAUSE_SECONDS, so that a test can start a second run beside it or kill it.
PAUSE_AFTER_ENV = "HANDSCULPT_BATCH_PAUSE_AFTER"
PAUSE_SECONDS = 120.0
_FINGERPRINT_VERSION = 1
FLOAT32_MAX = float(np.finfo(np.float32).max)

# Default plan limits (PlanLimits, --max-frames / --max-gb). 1,000,000 frames are 9.3 hours at
# 30 fps, 2.3 hours at 120 fps: longer than any take, while one stray timestamp at t = 100000 s
# plans 3,000,001. 100 GB is an hour at 30 fps of a 75,000-vertex mesh; a run meant to be bigger
# says so with the option.
MAX_FRAMES = 1_000_000
MAX_GB = 100.0
# PLY bytes per file besides the vertices and faces (the header, with room for long counts).
PLY_HEADER_BYTES = 200

# d_c of the central mode, mm. The API refuses P_c in the palm's plane; the batch places P_c
# from a float32 Empty and glove data noisy to about a millimetre, so a d_c under 1 mm is in the
# plane in all but name: tried at 1e-6 mm it left the mesh unmoved in front (+) and threw it
# 0.2 m behind (-).
MIN_CENTER_DISTANCE_MM = 1.0
# Lengths in mm (d_c, the border) beyond a kilometre are typos: P_c that far is the parallel
# mode, and its float32 scene position would be coarser than 0.1 mm at the default scale.
MAX_LENGTH_MM = 1e6

# ---------------------------------------------------------------------------------------------
# Settings and jobs


@dataclasses.dataclass
class BatchSettings:
    """What every job of a run shares. Times are log seconds (None: the log's first / last
    sample; bind_time None: the start). anchor: (tx, ty, tz, scale) for the anchor Empty, or
    None for the .blend's HandSculpt anchor (or a new default one: origin, mm -> scene units)."""

    fps: float = 30.0
    start: float | None = None
    end: float | None = None
    bind_time: float | None = None
    mode: str = "central"
    center_distance_mm: float = 250.0
    border_mm: float = 20.0
    ramp: str = "linear"
    refine: bool = True
    parameterization: str = "chord"
    anchor: tuple[float, float, float, float] | None = None
    object_name: str | None = None
    formats: tuple[str, ...] = ("pc2",)
    method: str = "ray"                 # "ray" (the paper's) or "earlier" (§2)
    alpha: float = 0.5                  # earlier method: normal blend, 0..1
    up_axis: str | None = None          # mesh import axes (batch_mesh.AXES names; None: the
    forward_axis: str | None = None     # importer's default)
    blend_rule: str = "distance"        # two hands: two_hands.RULES (one hand: not used)

    def __post_init__(self):
        if not (math.isfinite(float(self.fps)) and float(self.fps) > 0):
            raise ValueError(f"fps: expected a positive number, got {self.fps}")
        self.fps = float(self.fps)
        for name in ("start", "end", "bind_time"):
            value = getattr(self, name)
            if value is not None:
                value = float(value)
                if not math.isfinite(value):
                    raise ValueError(f"{name}: expected a finite number, got {value}")
                setattr(self, name, value)
        if self.start is not None and self.end is not None and self.end < self.start:
            raise ValueError(f"end: expected a time at or after start ({self.start}), got "
                             f"{self.end}")
        formats = []
        for f in self.formats:
            if f not in FORMATS:
                raise ValueError(f"format: expected one of {', '.join(FORMATS)}, got {f!r}")
            if f not in formats:
                formats.append(f)
        if any(f in formats for f in ("blend", "abc", "usd")) and "pc2" not in formats:
            formats.insert(0, "pc2")        # the .blend and the exporters play the PC2 back
        if not formats:
            formats = ["pc2"]
        self.formats = tuple(formats)
        if self.anchor is not None:
            anchor = tuple(float(x) for x in self.anchor)
            # Blender keeps the anchor's location and scale in float32.
            if len(anchor) != 4 or not all(abs(x) <= FLOAT32_MAX for x in anchor) or \
                    np.float32(anchor[3]) == 0:
                raise ValueError(f"anchor: expected tx,ty,tz,scale (finite in float32, scale "
                                 f"not 0), got {self.anchor}")
            self.anchor = anchor
        if self.blend_rule not in RULES:
            raise ValueError(f"blend_rule: expected one of {', '.join(RULES)}, got "
                             f"{self.blend_rule!r}")
        self.method = str(self.method)
        self.alpha = float(self.alpha)
        check_axes(None, self.up_axis, self.forward_axis)
        self.bind_settings()                 # validates mode, ramp, parameterisation, method, numbers
        self.center_distance_mm = float(self.center_distance_mm)
        self.border_mm = float(self.border_mm)
        for name in ("center_distance_mm", "border_mm"):
            if abs(getattr(self, name)) > MAX_LENGTH_MM:
                raise ValueError(f"{name}: expected at most {MAX_LENGTH_MM:g} mm in size, got "
                                 f"{getattr(self, name)}")
        if self.method == "ray" and self.mode == "central" and \
                not abs(self.center_distance_mm) >= MIN_CENTER_DISTANCE_MM:
            raise ValueError(f"center_distance_mm: P_c would lie in (or within "
                             f"{MIN_CENTER_DISTANCE_MM:g} mm of) the palm's plane; expected a "
                             f"distance of at least {MIN_CENTER_DISTANCE_MM:g} mm, + in front of "
                             f"the palm or - behind the hand, got {self.center_distance_mm}")

    def bind_settings(self):
        from ..blender._common import BindSettings  # noqa: PLC0415 (imports bpy)
        return BindSettings(border_mm=self.border_mm, ramp=self.ramp, refine=self.refine,
                            parameterization=self.parameterization, mode=self.mode,
                            center_distance_mm=self.center_distance_mm, method=self.method,
                            alpha=self.alpha)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["formats"] = list(self.formats)
        d["anchor"] = None if self.anchor is None else list(self.anchor)
        for name in ("up_axis", "forward_axis"):     # unset: the fingerprint of earlier runs
            if d[name] is None:
                del d[name]
        del d["blend_rule"]      # a two-hand job's fingerprint adds it; one hand never uses it
        return d


@dataclasses.dataclass(frozen=True)
class PlanLimits:
    """The most frames and output bytes a job may plan (None: no limit); a plan past one is
    refused before anything is written. Not part of the settings fingerprint: a limit changes
    whether a job runs, never what it writes. PC2's int32 frame count and the free disk space
    are checked whatever the limits say."""

    max_frames: int | None = MAX_FRAMES
    max_bytes: int | None = int(MAX_GB * 1e9)

    def __post_init__(self):
        for name in ("max_frames", "max_bytes"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                      or value < 1):
                raise ValueError(f"{name}: expected a positive integer or None, got {value!r}")


@dataclasses.dataclass
class Job:
    """One log deformed onto the mesh; outputs are out_dir / name + suffix."""

    log: str
    mesh: str
    out_dir: str
    name: str
    settings: BatchSettings
    limits: PlanLimits = dataclasses.field(default_factory=PlanLimits)
    strict: bool = False      # an empty result (batch_checks) fails the job instead of a warning
    right_log: str | None = None  # --pair: the right hand's log, log the left's (batch_hands)

    def path(self, suffix: str) -> Path:
        return Path(self.out_dir) / f"{self.name}{suffix}"

    @property
    def source(self) -> str:
        """The job's log, or its two logs 'LEFT + RIGHT' (--pair), for messages."""
        return self.log if self.right_log is None else f"{self.log} + {self.right_log}"


@dataclasses.dataclass
class JobResult:
    name: str
    log: str
    ok: bool
    error: str | None = None
    warnings: list[str] = dataclasses.field(default_factory=list)
    frames: int = 0
    frames_written: int = 0          # in this run (0 for a skipped, complete job)
    vertices: int = 0
    skipped: bool = False
    resumed_from: int = 0
    planned_bytes: int = 0           # the outputs' planned size (checked against the free disk)
    outputs: list[str] = dataclasses.field(default_factory=list)
    timings: dict[str, float] = dataclasses.field(default_factory=dict)
    figures: JobFigures | None = None    # mapped fraction, largest displacement, mesh axes
    hands: str = ""                  # two hands: which, from which files (JobHands.label)


def make_jobs(logs: Sequence[str | os.PathLike], mesh: str | os.PathLike,
              out_dir: str | os.PathLike, settings: BatchSettings,
              limits: PlanLimits | None = None, strict: bool = False,
              pair: bool = False) -> list[Job]:
    """One job per log, named after the log's file name (without .hslog / .gz); repeated names
    get -2, -3, ...; strict: an empty result fails the job (batch_checks). pair: STEM.left.EXT
    and STEM.right.EXT are one two-hand job named STEM (batch_hands.pair_logs; ValueError
    naming a .left / .right log without its partner)."""
    jobs, seen = [], {}
    limits = limits or PlanLimits()
    groups = pair_logs(logs) if pair else [(log_stem(str(log)), (log,)) for log in logs]
    for stem, files in groups:
        count = seen.get(stem, 0) + 1
        seen[stem] = count
        name = stem if count == 1 else f"{stem}-{count}"
        paths = [str(Path(f).absolute()) for f in files]
        jobs.append(Job(log=paths[0], mesh=str(Path(mesh).absolute()),
                        out_dir=str(Path(out_dir).absolute()), name=name, settings=settings,
                        limits=limits, strict=strict,
                        right_log=paths[1] if len(paths) > 1 else None))
    return jobs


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


# ---------------------------------------------------------------------------------------------
# One job


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _fingerprint(job: Job) -> dict[str, Any]:
    """What a finished or partial output depends on; a resume only continues a matching one."""
    mesh = Path(job.mesh)
    stat = mesh.stat() if mesh.exists() else None
    fingerprint = {"version": _FINGERPRINT_VERSION, "log": job.log,
                   "log_sha256": _sha256(job.log), "mesh": job.mesh,
                   "mesh_size": stat.st_size if stat else None,
                   "mesh_mtime_ns": stat.st_mtime_ns if stat else None,
                   "settings": job.settings.to_dict()}
    if job.right_log is not None:
        fingerprint.update(right_log=job.right_log, right_log_sha256=_sha256(job.right_log))
    return fingerprint


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True), encoding="utf-8", newline="\n")
    os.replace(tmp, path)


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _outputs_exist(job: Job, manifest: dict) -> bool:
    return all(Path(p).exists() for p in manifest.get("outputs", []))


# ---------------------------------------------------------------------------------------------
# Guards: the plan, the disk, the resume state, the output folder's lock


def _count(n: int) -> str:
    """A frame count for a message: 3,000,001; about 10^300 where digits would fill a line."""
    return f"{n:,}" if n < 10**15 else f"about 10^{len(str(n)) - 1}"


def _size(n: int) -> str:
    """Bytes for a message, in decimal units as disks are sold: 54.0 GB, 512 bytes."""
    for unit, scale in (("EB", 10**18), ("PB", 10**15), ("TB", 10**12), ("GB", 10**9),
                        ("MB", 10**6), ("kB", 10**3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}" if n < 10**21 else \
                f"about 10^{len(str(n)) - 1} bytes"
    return f"{n} bytes"


def _sample_lines(path: str, indices: Sequence[int]) -> dict[int, int]:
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


def _range_cause(job: Job, replay, start: float, end: float, lines: bool = True) -> str:
    """What makes the range long: --start / --end beyond the log, one gap between two samples
    that is most of it (a stray timestamp, named by line and time; by sample without lines),
    or the log's own span. replay: a Replay, or a job's JobHands (said for each hand)."""
    if isinstance(replay, JobHands):
        return replay.range_cause(job, start, end, _range_cause)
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
            found = _sample_lines(job.log, (a, b)) if lines else {}
            where = [f"line {found[i]} " if i in found else f"sample {i + 1} " for i in (a, b)]
            return (f"One gap is most of it: in {job.log} the samples at {where[0]}"
                    f"(t = {times[a]:g} s) and {where[1]}(t = {times[b]:g} s) are "
                    f"{gaps[k]:g} s apart; a stray timestamp?")
    return f"The log's {len(times):,} samples span t = {replay.start:g} .. {replay.end:g} s."


def _check_plan(job: Job, replay, start: float, end: float, frames: int, vertices: int,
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
        over.append(_size(limits.max_bytes))
        allow.append(f"--max-gb {-(-total // 10**9)}")
    if not over:
        return total
    parts = ", ".join(f"{name} {_size(size)}" for name, size in sizes.items())
    allowed = f", or allow it with {' '.join(allow)}" if frames <= PC2_MAX_SAMPLES else ""
    raise BatchError(
        f"{job.source}: refused before writing anything: the plan is {_count(frames)} frames "
        f"(t = {start:g} .. {end:g} s at --fps {settings.fps:g}) of {vertices:,} vertices, "
        f"{_size(total)} ({parts}), over the limit of {' and '.join(over)}. "
        f"{_range_cause(job, replay, start, end)} Narrow the range with --start / --end"
        f"{allowed}.")


def _check_disk(job: Job, needed: int) -> None:
    """BatchError where the folder's file system has less free space than needed bytes."""
    folder = Path(job.out_dir)
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if needed > free:
        raise BatchError(f"{job.out_dir}: not enough free disk space for {job.name}: its "
                         f"outputs need {_size(needed)}, the disk has {_size(free)} free "
                         f"(refused before writing anything)")


def _triangle_count(mesh) -> int:
    """Triangles of the mesh's loop triangulation (an n-gon gives n - 2), without computing it."""
    totals = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", totals)
    return int(np.maximum(totals.astype(np.int64) - 2, 0).sum())


def _resume_state(job: Job, fingerprint: dict, points: int, frames: int, header: bytes,
                  resume: bool) -> tuple[int, list[str]]:
    """(frames of NAME.pc2.part to keep, warnings). Leftover .tmp files of an interrupted JSON
    write go first (the run holds the folder's lock: no one else writes them). With resume, a
    part is kept only if its sidecar's fingerprint, vertex count and the part's header are this
    job's, and only as far as its complete frames go; otherwise (and without resume) 0: the part
    is written again from frame 0."""
    notes = []
    for suffix in (".pc2.part.json.tmp", ".json.tmp"):
        tmp = job.path(suffix)
        if tmp.exists():
            tmp.unlink()
            notes.append(f"{tmp}: left over by an interrupted run, removed")
    part_path = job.path(".pc2.part")
    if not resume or not part_path.exists():
        return 0, notes
    sidecar = _read_json(job.path(".pc2.part.json"))
    done = sidecar.get("frames_done") if isinstance(sidecar, dict) else None
    stale = None
    if not isinstance(done, int) or isinstance(done, bool) or done < 0:
        stale = "it has no readable sidecar (.part.json) saying how many frames are done"
    elif sidecar.get("fingerprint") != fingerprint:
        stale = "it was written for other settings, another log or mesh (its sidecar's " \
                "fingerprint is not this run's)"
    elif sidecar.get("vertices") != points:
        stale = f"its sidecar says {sidecar.get('vertices')} vertices, the mesh has {points}"
    else:
        with open(part_path, "rb") as f:
            if f.read(PC2_HEADER.size) != header:
                stale = "its PC2 header is not this job's"
    if stale:
        notes.append(f"{part_path}: {stale}; restarted from frame 0")
        return 0, notes
    done = min(done, frames)
    complete = max((part_path.stat().st_size - PC2_HEADER.size) // (12 * points), 0)
    if complete < done:
        notes.append(f"{part_path}: holds {complete} complete frames, its sidecar says {done}; "
                     f"resumed after the complete ones")
        done = complete
    return done, notes


def run_job(job: Job, *, resume: bool = False,
            progress: Callable[[str, int, int], None] | None = None) -> JobResult:
    """Runs one job, holding its lock (OutputLock on .NAME.lock in the output folder); never
    raises for a bad log or mesh, or a job another run holds (the result says what went
    wrong)."""
    result = JobResult(name=job.name, log=job.log, ok=False)
    try:
        with OutputLock(job.out_dir, f".{job.name}.lock", f"{job.out_dir} (job {job.name})"):
            _run_job(job, resume, progress, result)
        result.ok = True
    except Exception as exc:  # noqa: BLE001: a job's failure is reported, the others go on
        from ..logs import LogFormatError  # noqa: PLC0415

        if isinstance(exc, (BatchError, LogFormatError)):
            result.error = str(exc)
        elif isinstance(exc, OSError) and getattr(exc, "filename", None):
            result.error = f"{exc.filename}: {exc.strerror or exc}"
        else:
            result.error = f"{job.source}: {type(exc).__name__}: {exc}"
    return result


def _run_job(job: Job, resume: bool, progress, result: JobResult) -> None:
    import handsculpt as hs  # noqa: PLC0415

    settings = job.settings
    out_dir = Path(job.out_dir)
    t0 = time.perf_counter()
    timings = result.timings

    # The log(s): read before Blender is touched, so a bad log fails fast. One hand or two.
    hands, messages = read_job_hands(job.log, job.right_log)
    result.warnings += messages
    result.hands = hands.label()
    two = len(hands.hands) == 2
    if two and settings.method == "earlier":
        raise BatchError(f"{hands.label()}: --method earlier binds one hand only; two hands "
                         "use the ray method (the default)")
    start = hands.start if settings.start is None else settings.start
    end = hands.end if settings.end is None else settings.end
    if end < start:
        raise BatchError(f"{job.source}: the range {start} .. {end} s is empty")
    try:
        frames = frame_count(start, end, settings.fps)
    except ValueError:
        raise BatchError(f"{job.source}: refused before writing anything: the range t = "
                         f"{start:g} .. {end:g} s at --fps {settings.fps:g} has more frames "
                         f"than a float can count. {_range_cause(job, hands, start, end)} "
                         f"Narrow the range with --start / --end.") from None
    result.frames = frames
    fingerprint = _fingerprint(job)
    fingerprint["frames"] = frames
    if two:                              # one-hand fingerprints stay those of earlier runs
        fingerprint.update(hands=list(hands.hands), blend_rule=settings.blend_rule)
    manifest_path = job.path(".json")
    if resume:
        manifest = _read_json(manifest_path)
        if manifest and manifest.get("complete") and manifest.get("fingerprint") == fingerprint \
                and _outputs_exist(job, manifest):
            result.skipped = True
            result.outputs = list(manifest["outputs"])
            result.vertices = int(manifest.get("vertices", 0))
            result.figures = JobFigures.from_dict(manifest.get("checks"))
            if progress:
                progress(job.name, frames, frames)
            _check_figures(job, result)
            return
    timings["log_s"] = time.perf_counter() - t0

    # The mesh, then the plan: refused here, before the frame times, the bind or any file.
    t = time.perf_counter()
    obj = load_mesh(job.mesh, settings.object_name, settings.up_axis, settings.forward_axis)
    axes = mesh_axes(job.mesh, settings.up_axis, settings.forward_axis)
    timings["import_s"] = time.perf_counter() - t
    triangles = _triangle_count(obj.data) if "ply" in settings.formats else 0
    planned = _check_plan(job, hands, start, end, frames, len(obj.data.vertices), triangles)
    result.planned_bytes = planned
    times = frame_times(start, end, settings.fps)

    # The anchor and the bind of each hand, as the add-on binds one.
    t = time.perf_counter()
    import handsculpt.blender as hsb  # noqa: PLC0415
    from ..blender._common import local_from_anchor, read_positions, transform_points  # noqa

    anchor = _setup_anchor(obj, settings)
    bind_settings = settings.bind_settings()
    bind_time = start if settings.bind_time is None else settings.bind_time
    bind_grids = {h: g[0] for h, g in hands.grids_at([bind_time]).items()}
    if hsb.is_bound(obj):
        hsb.unbind_object(obj)
    earlier = bind_settings.method == "earlier"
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
    mesh = obj.data
    rest = read_positions(mesh)
    n = len(rest)
    result.vertices = n
    matrix = local_from_anchor(obj, anchor)
    binding = bindings[hands.hands[0]]
    deformer = None if earlier else HandFrames(bindings, rest, matrix, bind_grids,
                                               settings.border_mm, settings.blend_rule)
    faces = _triangles(mesh) if "ply" in settings.formats else None
    timings["bind_s"] = time.perf_counter() - t
    by_hand = deformer.mapped() if two else None      # {left, right, both}
    figures = result.figures = JobFigures(
        vertices=n, mapped=by_hand.pop("both") if two else int(binding.mapped_count),
        axes=str(axes), axes_hint=axes.hint(), mapped_by_hand=by_hand)
    if job.strict and figures.few_mapped():      # nothing worth writing
        raise BatchError(f"job {job.name} ({job.source}, mesh {job.mesh}), --strict: "
                         f"{figures.few_mapped()}; nothing written")

    # Resume state, the disk, then the first writes.
    pc2_path, part_path = job.path(".pc2"), job.path(".pc2.part")
    sidecar_path = job.path(".pc2.part.json")
    # PC2 start frame: the first frame's number on a timeline whose frame 0 is log time 0.
    header = pc2_header(n, len(times), start * settings.fps)
    done, notes = _resume_state(job, fingerprint, n, len(times), header, resume)
    result.warnings += notes
    _check_disk(job, planned - (PC2_HEADER.size + done * 12 * n if done else 0))
    out_dir.mkdir(parents=True, exist_ok=True)
    if manifest_path.exists():
        manifest_path.unlink()
    result.resumed_from = done
    ply_dir = job.path("_ply")
    if "ply" in settings.formats:
        ply_dir.mkdir(exist_ok=True)

    # Frames: chunks of grids aligned to absolute frame indices, one frame in memory at a time.
    stop_after = int(os.environ.get(STOP_AFTER_ENV, "0") or 0)
    pause_after = int(os.environ.get(PAUSE_AFTER_ENV, "0") or 0)
    writer = PC2Writer(part_path, n, len(times), start_frame=start * settings.fps,
                       sample_rate=1.0, resume_frames=done)
    out = np.empty_like(rest)
    moved = Displacement(rest, matrix)
    if done:
        moved.show_frames(np.memmap(part_path, dtype="<f4", mode="r", offset=PC2_HEADER.size,
                                    shape=(done, n, 3)))
    t_frames = time.perf_counter()
    t_write = 0.0
    last_sync = time.monotonic()
    written = 0

    def checkpoint() -> None:
        writer.sync()
        _write_json(sidecar_path, {"fingerprint": fingerprint, "vertices": n,
                                   "frames_done": writer.frames, "frames": len(times)})

    try:
        if done == 0:
            checkpoint()
        for chunk_start in range(done - done % GRID_CHUNK, len(times), GRID_CHUNK):
            chunk = times[chunk_start:chunk_start + GRID_CHUNK]
            grids = hands.grids_at(chunk)
            for j in range(max(done - chunk_start, 0), len(chunk)):
                moved.wait()                 # the last frame's measure is done with out
                if earlier:
                    grid_now = transform_points(matrix, hs.extend_grid(
                        grids[hands.hands[0]][j], settings.border_mm))
                    hs.deform_earlier(binding, rest, grid_now, alpha=bind_settings.alpha,
                                      out=out)
                else:
                    deformer.deform(grids, j, out)
                moved.start(out, chunk_start + j)    # beside the writes
                tw = time.perf_counter()
                writer.write(out)
                if faces is not None:
                    from ..plyio import write_ply  # noqa: PLC0415
                    write_ply(ply_dir / f"{job.name}_{chunk_start + j:05d}.ply", out, faces)
                t_write += time.perf_counter() - tw
                written += 1
                now = time.monotonic()
                hook = written in (stop_after, pause_after)
                if now - last_sync >= SIDECAR_INTERVAL or hook:
                    checkpoint()
                    last_sync = now
                    if progress:
                        progress(job.name, writer.frames, len(times))
                if stop_after and written == stop_after:
                    sys.stderr.flush()
                    os._exit(STOP_EXIT_CODE)
                if pause_after and written == pause_after:
                    print(f"{job.name}: paused after {written} frames ({PAUSE_AFTER_ENV})",
                          file=sys.stderr, flush=True)
                    time.sleep(PAUSE_SECONDS)
        writer.close()
        moved.wait()
    finally:
        moved.close()
        writer.close()
    result.frames_written = written
    figures.largest_mm, figures.largest_frame = moved.largest_mm, moved.frame
    timings["frames_s"] = time.perf_counter() - t_frames
    timings["write_s"] = t_write
    os.replace(part_path, pc2_path)
    sidecar_path.unlink(missing_ok=True)
    if progress:
        progress(job.name, len(times), len(times))
    outputs = [str(pc2_path)]
    if "ply" in settings.formats:
        outputs.append(str(ply_dir))

    # Blender outputs: the mesh with a Mesh Cache modifier playing the PC2.
    t = time.perf_counter()
    if any(f in settings.formats for f in ("blend", "abc", "usd")):
        outputs += _blender_outputs(job, obj, pc2_path, len(times))
    timings["export_s"] = time.perf_counter() - t
    timings["total_s"] = time.perf_counter() - t0
    result.outputs = outputs
    result.warnings += figures.problems()
    _write_json(manifest_path, {"complete": True, "fingerprint": fingerprint, "vertices": n,
                                "frames": len(times), "outputs": outputs, "timings": timings,
                                "warnings": result.warnings, "checks": figures.to_dict()})
    _check_figures(job, result, warn=False)


def _check_figures(job: Job, result: JobResult, warn: bool = True) -> None:
    """The empty-result checks of batch_checks on a finished (or skipped) job: warnings (warn:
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
        bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
        if pc2_path.parent == path.parent:
            mod.filepath = "//" + pc2_path.name        # relative: the folder can move
            bpy.ops.wm.save_mainfile(filepath=str(path))
        outputs.append(str(path))
    return outputs


def _export(op_name: tuple[str, str], path: Path, **kwargs) -> None:
    op = _operator(*op_name)
    if op is None:
        raise BatchError(f"{path}: this Blender has no {'.'.join(op_name)} exporter")
    props = {p.identifier for p in op.get_rna_type().properties}
    kwargs = {k: v for k, v in kwargs.items() if k in props}
    try:
        result = op(filepath=str(path), **kwargs)
    except RuntimeError as exc:
        raise BatchError(f"{path}: export failed ({_clean(exc)})") from None
    if "FINISHED" not in result or not path.exists():
        raise BatchError(f"{path}: export did not finish")


# ---------------------------------------------------------------------------------------------
# Many jobs


class _Progress:
    """One line on stderr: frames done of all, jobs done, rate (frames/s this run) and ETA."""

    def __init__(self, jobs: Sequence[Job], stream=None, quiet: bool = False):
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        self.done = {job.name: 0 for job in jobs}
        self.total = {job.name: 0 for job in jobs}
        self.initial: dict[str, int] = {}
        self.jobs_done = 0
        self.failed = 0
        self.count = len(jobs)
        self.t0 = time.monotonic()
        self.last = 0.0
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def update(self, name: str, done: int, total: int) -> None:
        self.initial.setdefault(name, done if done < total else 0)
        self.done[name], self.total[name] = done, total
        self.show()

    def finish(self, result: JobResult) -> None:
        self.jobs_done += 1
        if not result.ok:
            self.failed += 1
        elif result.skipped:
            self.initial[result.name] = result.frames
            self.done[result.name] = self.total[result.name] = result.frames
        self.show(force=True)

    def line(self) -> str:
        done, total = sum(self.done.values()), sum(self.total.values())
        fresh = done - sum(self.initial.get(k, 0) for k in self.done)
        elapsed = max(time.monotonic() - self.t0, 1e-9)
        rate = fresh / elapsed
        remaining = max(total - done, 0)
        eta = f"{remaining / rate:.0f} s" if rate > 0 else "?"
        failed = f", {self.failed} failed" if self.failed else ""
        return (f"batch: {done}/{total or '?'} frames, {self.jobs_done}/{self.count} jobs"
                f"{failed}, {rate:.1f} frames/s, ETA {eta}")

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


_QUEUE = None


def _worker_init(queue, threads: int) -> None:
    global _QUEUE
    _QUEUE = queue
    # A 'spawn' child starts with its parent's sys.path; where the parent had imported bpy,
    # that holds Blender's scripts/modules, whose bpy package would shadow the bpy module.
    if "bpy" not in sys.modules:
        sys.path[:] = [p for p in sys.path
                       if not os.path.isfile(os.path.join(p, "bpy", "__init__.py"))]
    import handsculpt as hs  # noqa: PLC0415

    hs.set_num_threads(threads)


def _worker_progress(name: str, done: int, total: int) -> None:
    if _QUEUE is not None:
        _QUEUE.put((name, done, total))


def _worker_run(job: Job, resume: bool) -> JobResult:
    return run_job(job, resume=resume, progress=_worker_progress)


def run_batch(jobs: Sequence[Job], *, n_jobs: int = 1, resume: bool = False, stream=None,
              quiet: bool = False) -> list[JobResult]:
    """Runs the jobs (n_jobs > 1: in that many 'spawn' worker processes, each with
    cpu_count // n_jobs kernel threads), showing progress on stream (stderr). Results in job
    order. Holds an OutputLock on every output folder for the whole run: BatchError, before any
    job starts, where another run holds one."""
    locks: list[OutputLock] = []
    try:
        for folder in sorted({job.out_dir for job in jobs}):
            locks.append(OutputLock(folder).acquire())
        return _run_jobs(jobs, n_jobs, resume, stream, quiet)
    finally:
        for lock in reversed(locks):
            lock.release()


def _run_jobs(jobs: Sequence[Job], n_jobs: int, resume: bool, stream,
              quiet: bool) -> list[JobResult]:
    bar = _Progress(jobs, stream, quiet)
    results: dict[str, JobResult] = {}
    if n_jobs <= 1 or len(jobs) <= 1:
        for job in jobs:
            result = run_job(job, resume=resume, progress=bar.update)
            results[job.name] = result
            bar.finish(result)
            _report(result, bar.stream, quiet)
    else:
        import multiprocessing as mp  # noqa: PLC0415
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait  # noqa
        from concurrent.futures.process import BrokenProcessPool  # noqa: PLC0415

        ctx = mp.get_context("spawn")
        queue = ctx.Queue()
        workers = min(n_jobs, len(jobs))
        threads = max(1, (os.cpu_count() or 1) // workers)
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                                 initargs=(queue, threads)) as pool:
            futures = {pool.submit(_worker_run, job, resume): job for job in jobs}
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                _drain(queue, bar)
                for future in finished:
                    job = futures[future]
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        result = JobResult(name=job.name, log=job.log, ok=False,
                                           error=f"{job.log}: the worker process died")
                    results[job.name] = result
                    bar.finish(result)
                    _report(result, bar.stream, quiet)
            _drain(queue, bar)
        queue.close()
    bar.close()
    return [results[job.name] for job in jobs]


def _drain(queue, bar: _Progress) -> None:
    import queue as queue_module  # noqa: PLC0415

    while True:
        try:
            name, done, total = queue.get_nowait()
        except (queue_module.Empty, OSError, ValueError):
            return
        bar.update(name, done, total)


def _report(result: JobResult, stream, quiet: bool) -> None:
    stream = stream if stream is not None else sys.stderr
    for message in result.warnings:
        print(f"warning: {message}", file=stream, flush=True)
    if not result.ok:
        print(f"error: {result.name}: {result.error}", file=stream, flush=True)
    elif not quiet:
        how = "already complete, skipped" if result.skipped else \
            (f"resumed at frame {result.resumed_from}" if result.resumed_from else "done")
        size = f" ({_size(result.planned_bytes)})" if result.planned_bytes else ""
        hands = f", {result.hands}" if result.hands else ""
        print(f"{result.name}: {result.frames} frames x {result.vertices:,} vertices{size}"
              f"{hands}, {how}: {', '.join(result.outputs)}", file=stream, flush=True)
        if result.figures is not None:
            print(f"{result.name}: {result.figures.line()}", file=stream, flush=True)


# ---------------------------------------------------------------------------------------------
# Command line


def _number(text: str) -> float:
    """A finite number (argparse type); ranges are BatchSettings' to check."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _count_arg(text: str) -> int:
    """A positive integer (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _gigabytes(text: str) -> float:
    """A positive size in GB (argparse type)."""
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive size in GB, got {text!r}")
    return value


def _anchor(text: str) -> tuple[float, float, float, float]:
    try:
        values = tuple(float(x) for x in text.replace(" ", "").split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected tx,ty,tz,scale, got {text!r}") from None
    if len(values) != 4:
        raise argparse.ArgumentTypeError(f"expected 4 numbers tx,ty,tz,scale, got {text!r}")
    return values  # type: ignore[return-value]


# BatchSettings fields -> the options that set them, for argparse-style errors.
_OPTIONS = {"fps": "--fps", "start": "--start", "end": "--end", "bind_time": "--bind-time",
            "mode": "--mode", "center_distance_mm": "--dc", "border_mm": "--border",
            "ramp": "--ramp", "parameterization": "--parameterization", "anchor": "--anchor",
            "object_name": "--object", "format": "--format", "method": "--method",
            "alpha": "--alpha", "up_axis": "--up-axis", "forward_axis": "--forward-axis",
            "blend_rule": "--blend-rule"}


def _axis(text: str) -> str:
    """An axis (argparse type): X Y Z -X -Y -Z, or Blender's NEGATIVE_X ... (any case)."""
    name = text.strip().upper().replace("NEGATIVE_", "-")
    if name not in AXES:
        raise argparse.ArgumentTypeError(f"expected one of {' '.join(AXES)}, got {text!r}")
    return name


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("logs", nargs="+", metavar="LOG", help="glove logs (HSLOG, .gz too); a "
                        "two-hand log deforms with both hands")
    parser.add_argument("--pair", action="store_true", help="join a left and a right log named "
                        "STEM.left.hslog and STEM.right.hslog (any log suffix) into one two-hand "
                        "job named STEM; other logs stay jobs of their own")
    parser.add_argument("--blend-rule", choices=RULES, default="distance",
                        help="two hands: how their displacements combine where both map a "
                        "vertex: distance (the nearer palm leads: a squeeze; default), border "
                        "(an average), sum (added)")
    parser.add_argument("--mesh", required=True, help=".blend, OBJ, PLY, STL, glTF/GLB, USD, "
                        "Alembic")
    parser.add_argument("--object", help="the mesh object's name (needed when the file has "
                        "several)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--format", nargs="+", default=["pc2"], choices=FORMATS,
                        help="outputs (default pc2; blend, abc and usd add the pc2 they play)")
    parser.add_argument("--start", type=_number, help="first frame's log time, s (default: the "
                        "first sample)")
    parser.add_argument("--end", type=_number, help="last frame's log time, s (default: the last "
                        "sample)")
    parser.add_argument("--bind-time", type=_number, help="log time of the bind pose, s "
                        "(default: --start)")
    parser.add_argument("--fps", type=_number, default=30.0, help="frame rate (default 30)")
    parser.add_argument("--method", choices=("ray", "earlier"), default="ray",
                        help="ray: the paper's method (default); earlier: its earlier method "
                             "(paper §2; --mode and --dc do not apply)")
    parser.add_argument("--alpha", type=_number, default=0.5, help="earlier method: blend of the "
                        "surface normal (0) and the base plane's normal (1) (default 0.5)")
    parser.add_argument("--mode", choices=("central", "parallel"), default="central")
    parser.add_argument("--dc", type=_number, default=250.0, help="d_c in mm, + in front of "
                        f"the palm, - behind the hand, at least {MIN_CENTER_DISTANCE_MM:g} in "
                        "size (default 250)")
    parser.add_argument("--border", type=_number, default=20.0, help="border ring, mm (default 20)")
    parser.add_argument("--ramp", choices=("linear", "smooth", "none"), default="linear")
    parser.add_argument("--no-refine", action="store_true", help="the paper's hit (no Newton)")
    parser.add_argument("--parameterization", choices=("chord", "uniform"), default="chord")
    parser.add_argument("--anchor", type=_anchor, help='"tx,ty,tz,scale": the anchor Empty '
                        "(hand mm -> scene); default: the .blend's HandSculpt anchor, else the "
                        "origin at 0.001 per mm")
    parser.add_argument("--jobs", type=_count_arg, default=1,
                        help="logs processed in parallel")
    parser.add_argument("--max-frames", type=_count_arg, default=MAX_FRAMES,
                        help=f"refuse a job planning more frames (default {MAX_FRAMES:,}: "
                        "9 hours at 30 fps; a stray timestamp plans millions)")
    parser.add_argument("--max-gb", type=_gigabytes, default=MAX_GB,
                        help=f"refuse a job whose outputs would pass this many GB (default "
                        f"{MAX_GB:g})")
    formats = "/".join(AXIS_FORMATS.values())
    parser.add_argument("--up-axis", type=_axis, metavar="AXIS",
                        help=f"{formats} meshes: the file's up axis, X Y Z -X -Y -Z (default: "
                        "the importer's: Y for OBJ, Z for PLY/STL); write a negative one as "
                        "--up-axis=-Y. Other meshes (glTF, USD, Alembic, .blend) take no axes "
                        "and give an error")
    parser.add_argument("--forward-axis", type=_axis, metavar="AXIS",
                        help=f"{formats} meshes: the file's forward axis (default: the "
                        "importer's: -Z for OBJ, Y for PLY/STL). A mesh written Z-up as OBJ: "
                        "--up-axis Z --forward-axis Y")
    parser.add_argument("--strict", action="store_true",
                        help="fail a job whose result is empty: under 1%% of the vertices "
                        "mapped, or a largest displacement of 0 (default: a warning)")
    parser.add_argument("--resume", action="store_true", help="keep finished jobs and frames")
    parser.add_argument("--quiet", action="store_true", help="errors and warnings only")
    parser.set_defaults(_batch_parser=parser)    # run_from_args' errors name the option


def _usage_error(args: argparse.Namespace, message: str) -> int:
    """An argparse-style error (usage, then 'error: argument --X: ...'), exit status 2."""
    parser = getattr(args, "_batch_parser", None)
    if parser is not None:
        parser.error(message)                # exits 2
    print(f"handsculpt batch: error: {message}", file=sys.stderr)
    return 2


def run_from_args(args: argparse.Namespace) -> int:
    try:
        settings = BatchSettings(
            fps=args.fps, start=args.start, end=args.end, bind_time=args.bind_time,
            mode=args.mode, center_distance_mm=args.dc, border_mm=args.border, ramp=args.ramp,
            refine=not args.no_refine, parameterization=args.parameterization,
            anchor=args.anchor, object_name=args.object, formats=tuple(args.format),
            method=args.method, alpha=args.alpha, up_axis=getattr(args, "up_axis", None),
            forward_axis=getattr(args, "forward_axis", None),
            blend_rule=getattr(args, "blend_rule", "distance"))
        check_axes(args.mesh, settings.up_axis, settings.forward_axis)
    except ValueError as exc:
        field, _, problem = str(exc).partition(": ")
        option = _OPTIONS.get(field)
        return _usage_error(args, f"argument {option}: {problem}" if option else str(exc))
    if args.jobs < 1:
        return _usage_error(args, "argument --jobs: expected a positive integer")
    # Past 1e12 GB (a zettabyte) a limit is no limit; the cap keeps the int finite.
    limits = PlanLimits(max_frames=args.max_frames,
                        max_bytes=max(int(min(args.max_gb, 1e12) * 1e9), 1))
    try:
        jobs = make_jobs(args.logs, args.mesh, args.out, settings, limits,
                         strict=getattr(args, "strict", False), pair=getattr(args, "pair", False))
    except ValueError as exc:                # --pair: a log without its other hand
        return _usage_error(args, f"argument --pair: {exc}")
    try:
        results = run_batch(jobs, n_jobs=args.jobs, resume=args.resume, quiet=args.quiet)
    except BatchError as exc:                # the output folder is another run's
        print(f"handsculpt batch: error: {exc}", file=sys.stderr)
        return 1
    failed = [r for r in results if not r.ok]
    if failed:
        print(f"handsculpt batch: {len(failed)} of {len(results)} jobs failed", file=sys.stderr)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="handsculpt batch", description=__doc__.split("\n")[0])
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))
