"""Batch settings and jobs: what every job of a run shares (BatchSettings), the limits a plan
must stay within (PlanLimits), one job (Job: a log, or a left and a right log, deformed onto a
mesh), a chunk of its frames (Chunk) and what became of it (JobResult); make_jobs turns logs
into jobs."""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .checks import JobFigures
from .hands import RULES, log_stem, pair_logs
from .mesh import check_axes

__all__ = ["BatchSettings", "Chunk", "FORMATS", "Job", "JobResult", "PlanLimits", "make_jobs"]

FORMATS = ("pc2", "ply", "blend", "abc", "usd")  # the output formats, --format's choices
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
    up_axis: str | None = None          # mesh import axes (mesh.AXES names; None: the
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
    strict: bool = False      # an empty result (checks) fails the job instead of a warning
    right_log: str | None = None  # --pair: the right hand's log, log the left's (hands)

    def path(self, suffix: str) -> Path:
        return Path(self.out_dir) / f"{self.name}{suffix}"

    @property
    def source(self) -> str:
        """The job's log, or its two logs 'LEFT + RIGHT' (--pair), for messages."""
        return self.log if self.right_log is None else f"{self.log} + {self.right_log}"


@dataclasses.dataclass(frozen=True)
class Chunk:
    """Frames first .. first + count - 1 of a job (absolute frame indices). single: the job's
    only chunk, whose part and lock keep the names of a job that is not cut (files.py)."""

    first: int
    count: int
    single: bool = True

    @property
    def end(self) -> int:
        return self.first + self.count


@dataclasses.dataclass
class JobResult:
    """How one job (one log) ended: ok, or the error that stopped it."""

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
    chunks: int = 1                  # the chunks of frames the job was cut into (plan.py)


def make_jobs(logs: Sequence[str | os.PathLike], mesh: str | os.PathLike,
              out_dir: str | os.PathLike, settings: BatchSettings,
              limits: PlanLimits | None = None, strict: bool = False,
              pair: bool = False) -> list[Job]:
    """One job per log, named after the log's file name (without .hslog / .gz); repeated names
    get -2, -3, ...; strict: an empty result fails the job (checks). pair: STEM.left.EXT
    and STEM.right.EXT are one two-hand job named STEM (hands.pair_logs; ValueError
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

