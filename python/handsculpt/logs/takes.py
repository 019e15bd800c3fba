"""Takes: a recording whose clock restarts (several trials joined into one file) is split where
time steps back, into takes kept in their recorded order; nothing is ever reordered.

A take is a run of samples whose times never decrease. `take_bounds` finds the runs, and
`split_takes` cuts a GloveLog into one log per take, each header saying which take it is
(``"take": k`` counting from 1, ``"takes": n``). The writer refuses a time that steps back, so
a log with several takes is always written as several files (`take_name`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .format import GloveLog

__all__ = ["split_takes", "take_bounds", "take_name"]


def take_bounds(times) -> list[tuple[int, int]]:
    """[(start, stop), ...] index ranges of the takes of `times` (n,): a new take starts at every
    sample whose time is below the one before it. One range (0, n) when the clock never restarts;
    none for no samples."""
    times = np.asarray(times, dtype=np.float64)
    if times.ndim != 1:
        raise ValueError(f"times: expected shape (n,), got {times.shape}")
    if len(times) == 0:
        return []
    starts = np.flatnonzero(np.diff(times) < 0) + 1
    edges = [0, *starts.tolist(), len(times)]
    return list(zip(edges[:-1], edges[1:]))


def _rows(log: GloveLog, start: int, stop: int) -> dict:
    """The log's per-sample arrays (every array field with one row per sample) cut to
    [start, stop)."""
    n = len(log)
    out = {}
    for field in dataclasses.fields(log):
        value = getattr(log, field.name)
        if isinstance(value, np.ndarray) and value.ndim >= 1 and len(value) == n:
            out[field.name] = value[start:stop].copy()
    return out


def split_takes(log: GloveLog) -> list[GloveLog]:
    """One GloveLog per take of `log` (see take_bounds), in recorded order. Each header is the
    log's with ``take`` (1-based) and ``takes`` added; a log with one take comes back as a single
    log with ``take`` 1 of 1."""
    bounds = take_bounds(log.times)
    if not bounds:
        return [dataclasses.replace(log, header={**log.header, "take": 1, "takes": 1})]
    takes = []
    for k, (start, stop) in enumerate(bounds, 1):
        header = {**log.header, "take": k, "takes": len(bounds)}
        rows = _rows(log, start, stop)
        if "has_pose" in rows and not rows["has_pose"].any():
            rows.update(position=None, orientation=None)    # no pose: None, as GloveLog says
        takes.append(dataclasses.replace(log, header=header, **rows))
    return takes


def take_name(stem: str, take: int, takes: int, suffix: str = ".hslog.gz") -> str:
    """The file name of take `take` of `takes`: ``stem.hslog.gz`` for a recording of one take,
    else ``stem.take1.hslog.gz``, ``stem.take2.hslog.gz``, ..."""
    if not 1 <= take <= takes:
        raise ValueError(f"take: expected 1..{takes}, got {take}")
    return f"{stem}{suffix}" if takes == 1 else f"{stem}.take{take}{suffix}"
