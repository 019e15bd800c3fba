"""Batch point caches: the PC2 files batch writes frame by frame, and their reader.

PC2 (Blender's Mesh Cache modifier reads it): a 32-byte header (magic, version 1, points, start
frame, sample rate, samples), then float32 x, y, z per point per frame, little-endian.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import WriteError, describe
from .mesh import BatchError

__all__ = ["PC2_HEADER", "PC2_MAGIC", "PC2_MAX_SAMPLES", "PC2Writer", "pc2_header", "read_pc2"]

PC2_MAGIC = b"POINTCACHE2\0"             # the first 12 bytes of a PC2 file
PC2_HEADER = struct.Struct("<12siiffi")   # magic, version, points, start frame, sample rate, samples
# PC2 stores the frame count as an int32.
PC2_MAX_SAMPLES = 2**31 - 1


def pc2_header(points: int, samples: int, start_frame: float, sample_rate: float = 1.0) -> bytes:
    """The 32-byte PC2 header of a cache of samples frames of points points."""
    return PC2_HEADER.pack(PC2_MAGIC, 1, int(points), float(start_frame), float(sample_rate),
                           int(samples))


class PC2Writer:
    """A PC2 point cache written frame by frame: the 32-byte header (magic, version 1, points,
    start frame, sample rate, samples), then float32 x, y, z per point per frame, little-endian.
    resume_frames > 0 reopens an existing file, keeps its first resume_frames frames (the header
    must match) and truncates what comes after.

    A chunk of a cache (batch's plan): first is its first frame, frames how many it writes. The
    file is shared with the other chunks, each writing its frames at their places: it is opened
    without truncating, the chunk from frame 0 writes (or, resuming, checks) the header, and the
    frames go from frame first + resume_frames on.

    An error of the operating system (a full disk, a file-size limit, a permission) comes out
    as handsculpt.atomic's WriteError, one line naming the file."""

    def __init__(self, path: str | os.PathLike, points: int, samples: int, start_frame: float,
                 sample_rate: float = 1.0, resume_frames: int = 0, *,
                 first: int | None = None, frames: int | None = None):
        self.path = Path(path)
        self.points, self.samples = int(points), int(samples)
        self.limit = self.samples if frames is None else int(frames)
        self.header = pc2_header(self.points, self.samples, start_frame, sample_rate)
        self.frame_bytes = 12 * self.points
        self.frames = int(resume_frames) if resume_frames > 0 else 0
        try:
            self._open(first)
        except OSError as exc:
            raise WriteError(self.path, describe(exc)) from None

    def _open(self, first: int | None) -> None:
        if first is None and not self.frames:
            f = open(self.path, "wb")
            f.write(self.header)
            self._file = f
            return
        if first is None:
            f = open(self.path, "r+b")
        else:
            f = os.fdopen(os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644), "r+b")
        if first in (None, 0):
            if self.frames and f.read(PC2_HEADER.size) != self.header:
                f.close()
                raise BatchError(f"{self.path}: its header does not match this job")
            if not self.frames:
                f.seek(0)
                f.write(self.header)
        if first is None:
            f.truncate(PC2_HEADER.size + self.frames * self.frame_bytes)
        f.seek(PC2_HEADER.size + ((first or 0) + self.frames) * self.frame_bytes)
        self._file = f

    def write(self, positions: np.ndarray) -> None:
        if self.frames >= self.limit:
            raise BatchError(f"{self.path}: all {self.limit} frames are already written")
        data = np.ascontiguousarray(positions, dtype="<f4")
        if data.shape != (self.points, 3):
            raise ValueError(f"positions: expected ({self.points}, 3), got {data.shape}")
        try:
            self._file.write(memoryview(data).cast("B"))
        except OSError as exc:
            raise WriteError(self.path, describe(exc)) from None
        self.frames += 1

    def sync(self) -> None:
        try:
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:
            raise WriteError(self.path, describe(exc)) from None

    def close(self) -> None:
        if not self._file.closed:
            try:
                self.sync()
            finally:
                try:
                    self._file.close()
                except OSError:
                    pass                 # said by sync


def read_pc2(path: str | os.PathLike) -> tuple[dict[str, Any], np.ndarray]:
    """(header fields, (samples, points, 3) float32 memory map) of a PC2 file."""
    path = Path(path)
    with open(path, "rb") as f:
        raw = f.read(PC2_HEADER.size)
    if len(raw) < PC2_HEADER.size:
        raise BatchError(f"{path}: too short for a PC2 header")
    magic, version, points, start, rate, samples = PC2_HEADER.unpack(raw)
    if magic != PC2_MAGIC:
        raise BatchError(f"{path}: not a PC2 file (magic {magic!r})")
    header = {"version": version, "points": points, "start_frame": start, "sample_rate": rate,
              "samples": samples}
    frames = np.memmap(path, dtype="<f4", mode="r", offset=PC2_HEADER.size,
                       shape=(samples, points, 3))
    return header, frames
