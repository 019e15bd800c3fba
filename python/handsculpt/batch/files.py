"""Batch files: where a job's finished outputs and its unfinished part lie in the output
folder, the JSON written beside them, and what a part on disk is still good for.

A job's frames are written into one part, NAME.pc2.part: the PC2 header, then every frame at
its place (32 + 12 x vertices x frame bytes in). A job cut into chunks of frames (plan.py) has
each chunk write its own frames there, at their places, and keep its own sidecar saying how
many of them are on disk (flushed and fsynced first):

    NAME.pc2.part.json       the chunk from frame 0 (a job that is not cut: its only one)
    NAME.pc2.part.F.json     the chunk from frame F

When every chunk is complete the stitcher (outputs.py) renames the part NAME.pc2 (nothing is
copied) and writes NAME.json, the manifest of the finished job. A chunk writes under its own
lock (.NAME.lock for a job not cut, .NAME.F.lock for a chunk), the stitcher holds .NAME.lock.
Chunks write disjoint byte ranges of the part, from as many processes or machines as run them.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

from ..atomic import TMP_MARK, atomic_open, is_temporary
from .pc2 import PC2_HEADER
from .settings import Chunk, Job

__all__ = ["SIDECAR_INTERVAL", "finished_sidecar", "frame_offset", "leftover_temporaries",
           "lock_name", "part_path", "ply_path", "read_json", "resume_state", "sidecar_path",
           "stray_parts", "temporary_target", "write_json"]

# A sidecar is rewritten at least this often (seconds) while its part grows.
SIDECAR_INTERVAL = 0.5


def write_json(path: Path, data: dict) -> None:
    """data as JSON in path, atomically (handsculpt.atomic: a temporary file beside it, fsynced
    and renamed over it; WriteError naming path)."""
    with atomic_open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(json.dumps(data, indent=1, sort_keys=True))


def read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def temporary_target(path: Path) -> str | None:
    """The name of the file a temporary of handsculpt.atomic was to become (None: path is no
    such temporary). Blender's own temporaries of it (a trailing @ or suffix) count too."""
    if not is_temporary(path):
        return None
    return path.name[1:path.name.rfind(TMP_MARK)]


def leftover_temporaries(job: Job, chunk: Chunk) -> list[Path]:
    """Temporary files of handsculpt.atomic left by a killed run, that the chunk owns: its
    sidecar's, its frames' PLY files'; the chunk from frame 0 also the job's finished files'
    (NAME.pc2, .json, .blend, .abc, .usdc), which only a stitch or a chunk of the job writes."""
    names = {sidecar_path(job, chunk).name}
    if chunk.first == 0:
        names |= {job.path(s).name for s in (".pc2", ".json", ".blend", ".abc", ".usdc")}
    ply = re.compile(re.escape(job.name) + r"_(\d+)\.ply")
    found = []
    for folder in (Path(job.out_dir), job.path("_ply")):
        if not folder.is_dir():
            continue
        for path in folder.iterdir():
            target = temporary_target(path)
            if target is None:
                continue
            frame = ply.fullmatch(target) if folder.name.endswith("_ply") else None
            if (frame and chunk.first <= int(frame.group(1)) < chunk.end) or \
                    (target in names and not folder.name.endswith("_ply")):
                found.append(path)
    return sorted(found)


def part_path(job: Job, chunk: Chunk | None = None) -> Path:
    """The job's part (one for all its chunks)."""
    return job.path(".pc2.part")


def ply_path(job: Job, frame: int) -> Path:
    """Frame frame's PLY file (--format ply)."""
    return job.path("_ply") / f"{job.name}_{frame:05d}.ply"


def sidecar_path(job: Job, chunk: Chunk) -> Path:
    return job.path(".pc2.part.json") if chunk.first == 0 else \
        job.path(f".pc2.part.{chunk.first}.json")


def lock_name(job: Job, chunk: Chunk | None = None) -> str:
    """The lock file's name of a chunk's writer, or (chunk None) of the job's stitcher."""
    return f".{job.name}.lock" if chunk is None or chunk.single else \
        f".{job.name}.{chunk.first}.lock"


def frame_offset(frame: int, points: int) -> int:
    """Where a frame starts in the part (and the PC2): after the header and the frames before."""
    return PC2_HEADER.size + frame * 12 * points


def stray_parts(job: Job, chunks: list[Chunk]) -> list[Path]:
    """Sidecars of chunks this plan does not have: left by a run that cut the job at other
    frames (another --chunk-frames)."""
    firsts = {c.first for c in chunks}
    pattern = re.compile(re.escape(job.name) + r"\.pc2\.part\.(\d+)\.json(\.tmp)?")
    folder = Path(job.out_dir)
    if not folder.is_dir():
        return []
    found = []
    for path in folder.iterdir():
        match = pattern.fullmatch(temporary_target(path) or path.name)
        if match and int(match.group(1)) not in firsts:
            found.append(path)
    return sorted(found)


def _sidecar_problem(sidecar: Any, chunk: Chunk, fingerprint: dict, points: int) -> str | None:
    done = sidecar.get("frames_done") if isinstance(sidecar, dict) else None
    if not isinstance(done, int) or isinstance(done, bool) or done < 0:
        return "it has no readable sidecar (.part.json) saying how many frames are done"
    if sidecar.get("fingerprint") != fingerprint:
        return "it was written for other settings, another log or mesh (its sidecar's " \
               "fingerprint is not this run's)"
    if sidecar.get("vertices") != points:
        return f"its sidecar says {sidecar.get('vertices')} vertices, the mesh has {points}"
    if sidecar.get("first", 0) != chunk.first:
        return f"its sidecar says it starts at frame {sidecar.get('first')}, not {chunk.first}"
    return None


def finished_sidecar(job: Job, chunk: Chunk, fingerprint: dict, run_id: str,
                     resume: bool) -> dict | None:
    """The sidecar of a chunk whose part is complete (every frame on disk, said by a sidecar
    that is this job's), where it may be kept: with resume, or when this run wrote it (a task
    run again after its worker died). None otherwise."""
    sidecar = read_json(sidecar_path(job, chunk))
    if not isinstance(sidecar, dict) or not sidecar.get("complete"):
        return None
    if not (resume or (run_id and sidecar.get("run") == run_id)):
        return None
    points = sidecar.get("vertices")
    if not isinstance(points, int) or _sidecar_problem(sidecar, chunk, fingerprint, points) \
            or sidecar.get("frames_done") != chunk.count:
        return None
    part = part_path(job, chunk)
    try:
        size = part.stat().st_size
    except OSError:
        return None
    if size < frame_offset(chunk.end, points):
        return None
    if chunk.first == 0:
        with open(part, "rb") as f:
            if f.read(PC2_HEADER.size) != bytes.fromhex(sidecar.get("header", "")):
                return None
    return sidecar


def resume_state(job: Job, chunk: Chunk, fingerprint: dict, points: int, header: bytes,
                 resume: bool, run_id: str = "") -> tuple[int, list[str]]:
    """(frames of the chunk's part to keep, warnings). Leftover .tmp files of an interrupted
    JSON write go first (the part's lock is held: no one else writes them; the chunk from frame
    0 removes the job's NAME.json.tmp too). With resume, or where this run wrote the part (its
    sidecar names run_id: a task run again after its worker died), a part is kept only if its
    sidecar's fingerprint, vertex count and first frame, and the first part's header, are this
    job's, and only as far as its complete frames go; otherwise (and without resume) 0: the part
    is written again from its first frame."""
    notes = []
    sidecar_file = sidecar_path(job, chunk)
    tmps = [sidecar_file.with_name(sidecar_file.name + ".tmp")]     # an older batch's names
    if chunk.first == 0:
        tmps.append(job.path(".json.tmp"))
    for tmp in [t for t in tmps if t.exists()] + leftover_temporaries(job, chunk):
        tmp.unlink(missing_ok=True)
        notes.append(f"{tmp}: left over by an interrupted run, removed")
    part = part_path(job, chunk)
    if not part.exists():
        return 0, notes
    sidecar = read_json(sidecar_file)
    ours = bool(run_id) and isinstance(sidecar, dict) and sidecar.get("run") == run_id
    if not resume and not ours:
        return 0, notes
    stale = _sidecar_problem(sidecar, chunk, fingerprint, points)
    if stale is None and chunk.first == 0:
        with open(part, "rb") as f:
            if f.read(PC2_HEADER.size) != header:
                stale = "its PC2 header is not this job's"
    if stale:
        notes.append(f"{part}: {stale}; restarted from frame {chunk.first}")
        return 0, notes
    done = min(sidecar["frames_done"], chunk.count)
    complete = max((part.stat().st_size - frame_offset(chunk.first, points)) // (12 * points),
                   0)
    if complete < done:
        notes.append(f"{part}: holds {complete} complete frames, its sidecar says {done}; "
                     f"resumed after the complete ones")
        done = complete
    return done, notes
