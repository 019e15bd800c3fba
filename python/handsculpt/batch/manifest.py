"""Batch manifests: NAME.json, what a finished job wrote, and the check --resume makes of it.

The stitcher (outputs.py) writes NAME.json last, once every output is in place: the settings
fingerprint, the frames, and one entry per file written (the PC2, each per-frame PLY, the
.blend, the Alembic and USD files) with its path relative to the manifest's own folder, its
size, its sha256 and, for the PC2, its frame count. An output folder copied or moved elsewhere
is the same job there: its manifest names the copy's files.

--resume trusts nothing it has not checked: a job is skipped only where its manifest's
fingerprint is this run's and every file it lists is there with its size, its PC2 header's frame
count and its checksum. Sizes and headers are checked first (cheap), the checksums only when
they all agree. Whatever does not match is named in a warning (the file and what differed) and
the job is done again. A manifest of an older batch (absolute paths, no checksums) cannot be
verified and is treated the same way: its job is done again.

Without --resume, the names a job's outputs take must be free: check_overwrite refuses an
existing file (or a non-empty NAME_ply folder) with OutputExists, naming each, unless the run
says overwrite (--overwrite): the rule `handsculpt import` follows. With --resume they must be a
batch run's: a job's names are claimed by its part NAME.pc2.part or a chunk's sidecar (while its
frames are written) and by its manifest NAME.json (the stitcher writes an incomplete one before
the part takes the PC2's name, the complete one last), so that a user's file of an output's name
with none of these beside it is refused too, never replaced by a run that was only to go on.
"""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path, PurePosixPath
from typing import Any, Sequence

from .files import part_path, ply_path, read_json
from .mesh import BatchError
from .pc2 import PC2_HEADER, PC2_MAGIC
from .settings import Job

__all__ = ["HASH", "MANIFEST_VERSION", "OutputExists", "check_overwrite", "claimed", "digest",
           "existing_outputs", "file_entries", "manifest_problems", "output_paths",
           "pending_manifest"]

MANIFEST_VERSION = 2
# The checksum of every output: hashlib's name (sha256: 0.63 GB/s here, blake2b 0.53).
HASH = "sha256"


class OutputExists(BatchError):
    """Files of the names a run's outputs take exist already (a usage error: exit 2)."""


def output_paths(job: Job) -> list[Path]:
    """The names a job's finished outputs take in its folder: NAME.pc2, the NAME_ply folder,
    NAME.blend, NAME.abc, NAME.usdc (as its formats ask), and its manifest NAME.json."""
    formats = job.settings.formats
    paths = [job.path(".pc2")]
    for fmt, suffix in (("ply", "_ply"), ("blend", ".blend"), ("abc", ".abc"),
                        ("usd", ".usdc")):
        if fmt in formats:
            paths.append(job.path(suffix))
    return paths + [job.path(".json")]


def existing_outputs(job: Job) -> list[Path]:
    """Those of output_paths that exist: a file (or a link, even a broken one), or the PLY
    folder where it holds anything."""
    found = []
    for path in output_paths(job):
        if path.name.endswith("_ply") and path.is_dir() and not path.is_symlink():
            if any(path.iterdir()):
                found.append(path)
        elif os.path.lexists(path):
            found.append(path)
    return found


def pending_manifest(fingerprint: dict) -> dict[str, Any]:
    """The manifest the stitcher writes before the part takes the PC2's name: the job's names
    claimed by a run (claimed), its outputs not yet complete."""
    return {"complete": False, "manifest_version": MANIFEST_VERSION, "fingerprint": fingerprint}


def claimed(job: Job) -> bool:
    """Whether a batch run took the job's names: its manifest (complete or pending, of any
    version: a JSON object with a fingerprint), its part, or a chunk's sidecar is there."""
    manifest = read_json(job.path(".json"))
    if isinstance(manifest, dict) and "fingerprint" in manifest:
        return True
    part = part_path(job)
    if os.path.lexists(part):
        return True
    folder = Path(job.out_dir)
    prefix = part.name                   # NAME.pc2.part.json, NAME.pc2.part.FIRST.json
    return folder.is_dir() and any(p.name.startswith(prefix) and p.name.endswith(".json")
                                   for p in folder.iterdir())


def check_overwrite(jobs: Sequence[Job], resume: bool, overwrite: bool) -> None:
    """OutputExists naming every existing output of the jobs, unless overwrite; with resume
    (the run goes on from what is there, checked) only those of jobs no run has claimed."""
    if overwrite:
        return
    existing = [str(p) for job in jobs if not (resume and claimed(job))
                for p in existing_outputs(job)]
    if not existing:
        return
    them = "it" if len(existing) == 1 else "them"
    if resume:
        raise OutputExists(f"would overwrite {', '.join(existing)}, which no batch run wrote "
                           f"(no manifest, part or sidecar of its job beside {them}; give "
                           f"--overwrite to replace {them})")
    raise OutputExists(f"would overwrite {', '.join(existing)} (give --overwrite to replace "
                       f"{them}, or --resume to go on with a run)")


def digest(path: Path) -> str:
    """The HASH of a file's bytes, hex."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, HASH).hexdigest()


def file_entries(job: Job, frames: int) -> list[dict[str, Any]]:
    """The manifest's entry of every file the job's outputs are (output_paths, the PLY folder
    as its frames' files): path relative to the job's folder, size, HASH; the PC2's frames."""
    folder = Path(job.out_dir)
    paths: list[Path] = []
    for path in output_paths(job)[:-1]:
        if path.name.endswith("_ply"):
            paths += [ply_path(job, k) for k in range(frames)]
        else:
            paths.append(path)
    entries = []
    for path in paths:
        entry: dict[str, Any] = {"path": path.relative_to(folder).as_posix(),
                                 "size": path.stat().st_size, HASH: digest(path)}
        if path.suffix == ".pc2":
            entry["frames"] = frames
        entries.append(entry)
    return entries


def _inside(text: Any) -> bool:
    """Whether a manifest's path is relative and stays inside its folder."""
    if not isinstance(text, str) or not text:
        return False
    path = PurePosixPath(text)
    return not path.is_absolute() and ".." not in path.parts and "\\" not in text \
        and ":" not in text


def _pc2_frames(path: Path) -> int | None:
    with open(path, "rb") as f:
        raw = f.read(PC2_HEADER.size)
    if len(raw) < PC2_HEADER.size or raw[:len(PC2_MAGIC)] != PC2_MAGIC:
        return None
    return PC2_HEADER.unpack(raw)[-1]


def manifest_problems(job: Job, manifest: dict[str, Any]) -> list[str]:
    """What in the job's folder does not match its finished manifest, one line per file ([]:
    every output is as it was written)."""
    name = job.path(".json")
    entries = manifest.get("files")
    if manifest.get("manifest_version") != MANIFEST_VERSION or not isinstance(entries, list) \
            or not entries:
        return [f"{name}: written by an older batch, without checksums: its outputs cannot be "
                f"verified"]
    folder = Path(job.out_dir)
    problems, sized = [], []
    for entry in entries:
        rel = entry.get("path") if isinstance(entry, dict) else None
        size, want = (entry.get("size"), entry.get(HASH)) if rel else (None, None)
        if not _inside(rel) or not isinstance(size, int) or not isinstance(want, str):
            return [f"{name}: an entry of its files is not a path inside its folder with a "
                    f"size and a {HASH} ({entry!r}): its outputs cannot be verified"]
        path = folder / rel
        try:
            st = os.stat(path)
        except FileNotFoundError:
            problems.append(f"{path}: missing")
            continue
        except OSError as exc:
            problems.append(f"{path}: cannot be read ({exc.strerror})")
            continue
        if not stat.S_ISREG(st.st_mode):
            problems.append(f"{path}: not a file")
        elif st.st_size != size:
            problems.append(f"{path}: {st.st_size:,} bytes, the manifest says {size:,}")
        elif "frames" in entry and (found := _pc2_frames(path)) != entry["frames"]:
            problems.append(f"{path}: not a PC2 file (no PC2 header)" if found is None else
                            f"{path}: its PC2 header says {found:,} frames, the manifest says "
                            f"{entry['frames']:,}")
        else:
            sized.append((path, want))
    if problems:
        return problems
    for path, want in sized:
        if digest(path) != want:
            problems.append(f"{path}: its bytes differ from those written (its {HASH} is not "
                            f"the manifest's)")
    return problems
