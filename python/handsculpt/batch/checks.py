"""Batch checks: is a job's result empty or suspicious?

A job can finish without an error and still have done nothing: the mesh lies off the hand (an
importer turned it, the anchor is elsewhere) and no vertex maps, or the hand never moves from
its bind pose. Each job's summary therefore names the mapped fraction (vertices the bind mapped
onto the hand / all vertices) and the largest displacement of any vertex in any frame, in the
hand's millimetres (the mesh's local units through the anchor transform). A mapped fraction
under MIN_MAPPED_FRACTION or a largest displacement under ZERO_DISPLACEMENT_MM is a warning,
and with --strict a failure of the job. A two-hand job names the fraction of each hand and of
the two together (vertices either maps), and each hand under MIN_MAPPED_FRACTION is a warning:
a hand that maps nothing would sculpt nothing.
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

__all__ = ["MIN_MAPPED_FRACTION", "ZERO_DISPLACEMENT_MM", "Displacement", "JobFigures"]

# Under 1% of the vertices mapped is a mesh that (almost) misses the hand: the OBJ
# mapped 0 of 1,500; a mesh meant to be sculpted only in a small patch still maps more.
MIN_MAPPED_FRACTION = 0.01
# A largest displacement under this is "0": a hand held in its bind pose still moves a vertex
# by the float32 rounding of its refit (2e-5 mm measured at the default metre scale:
# test_batch_empty's still hand), while glove noise alone moves a mapped vertex by a tenth of a
# millimetre or more.
ZERO_DISPLACEMENT_MM = 0.01
# Singular values of the local -> mm map equal to this (relative) count as a similarity: the
# displacement in mm is then its length in local units times one factor.
_SIMILAR = 1e-6


class Displacement:
    """The largest |frame - rest| over the frames it is shown, in mm: local_from_mm is the
    (4, 4) transform from hand mm to the mesh's local space (batch's M); its inverse linear
    part turns a local displacement into mm, as one scale factor where M is a similarity (the
    usual anchor: rotation and uniform scale), per vertex otherwise.

    start / wait measure a frame in a thread of its own while the caller writes it out (numpy
    and the file write both release the GIL), so that the check costs the frame loop little:
    the positions must not change until wait() returns; close() ends the thread."""

    def __init__(self, rest: np.ndarray, local_from_mm: np.ndarray):
        self.rest = np.asarray(rest, dtype=np.float32)
        linear = np.linalg.inv(np.asarray(local_from_mm, dtype=np.float64)[:3, :3])
        s = np.linalg.svd(linear, compute_uv=False)
        self.scale = float(s[0]) if s[0] - s[-1] <= _SIMILAR * s[0] else None
        self.linear = linear.astype(np.float32)
        self._d = np.empty_like(self.rest)
        self._squares = np.empty(len(self.rest), dtype=np.float32)
        self.largest_mm = 0.0
        self.frame = -1                      # the frame of the largest (absolute index)
        self._pool: ThreadPoolExecutor | None = None
        self._pending: Future | None = None

    def start(self, positions: np.ndarray, frame: int) -> None:
        """show(positions, frame) in the background; wait() before positions change."""
        self.wait()
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="batch-displacement")
        self._pending = self._pool.submit(self.show, positions, frame)

    def wait(self) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def close(self) -> None:
        """Ends the thread (after the frame it measures, if any)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        self._pending = None

    def show(self, positions: np.ndarray, frame: int) -> None:
        # In place, the sum of squares by two column adds: about 0.5 ms per frame of 100k
        # vertices (einsum took twice as long; a BLAS product as long, but its threads spin
        # beside the kernel's).
        d = np.subtract(positions, self.rest, out=self._d)
        if self.scale is None:
            d = d @ self.linear.T
        np.square(d, out=d)
        squares = np.add(d[:, 0], d[:, 1], out=self._squares)
        np.add(squares, d[:, 2], out=squares)
        largest = float(np.sqrt(squares.max())) * (self.scale or 1.0)
        if largest > self.largest_mm:
            self.largest_mm, self.frame = largest, int(frame)

    def show_frames(self, frames: np.ndarray, first: int = 0) -> None:
        """Frames already on disk (a resumed .part), one at a time."""
        for k in range(len(frames)):
            self.show(np.asarray(frames[k]), first + k)


@dataclasses.dataclass
class JobFigures:
    """A job's figures for its summary and NAME.json: mapped / vertices, the largest
    displacement (mm) and its frame, and the mesh's axis convention (mesh.MeshAxes's
    line and hint)."""

    vertices: int
    mapped: int
    largest_mm: float | None = None
    largest_frame: int | None = None
    axes: str = ""
    axes_hint: str = ""
    # Two hands: vertices each maps ({"left": ..., "right": ...}; mapped: those either maps).
    mapped_by_hand: dict[str, int] | None = None

    @property
    def mapped_fraction(self) -> float:
        return self.mapped / self.vertices if self.vertices else 0.0

    def _fraction(self, mapped: int) -> float:
        return mapped / self.vertices if self.vertices else 0.0

    def few_mapped(self) -> str | None:
        """The warning for a mapped fraction under MIN_MAPPED_FRACTION (with two hands: of
        either hand), or None."""
        counts = self.mapped_by_hand or {"": self.mapped}
        few = {h: m for h, m in counts.items() if self._fraction(m) < MIN_MAPPED_FRACTION}
        if not few:
            return None
        what = "; ".join(f"only {m:,} of {self.vertices:,} vertices ({100 * self._fraction(m):.2f}"
                         f"%) map onto the {h + ' ' if h else ''}hand" for h, m in few.items())
        result = "the result is (nearly) the undeformed mesh" if len(few) == len(counts) else \
            f"the {' and '.join(few)} hand sculpts (nearly) nothing"
        return (f"{what} (under {100 * MIN_MAPPED_FRACTION:g}%): {result}. "
                f"Likely cause: {self.axes_hint}")

    def no_displacement(self) -> str | None:
        """The warning for a largest displacement under ZERO_DISPLACEMENT_MM, or None (also
        while no frame has been shown)."""
        if self.largest_mm is None or self.largest_mm >= ZERO_DISPLACEMENT_MM:
            return None
        why = "no vertex maps onto the hand" if self.mapped == 0 else \
            "the hand never moves from its bind pose in the range (check --start / --end " \
            "/ --bind-time and the log)"
        return (f"the largest displacement over all frames is {self.largest_mm:.3g} mm (under "
                f"{ZERO_DISPLACEMENT_MM:g} mm): no frame moves the mesh; {why}")

    def problems(self) -> list[str]:
        return [m for m in (self.few_mapped(), self.no_displacement()) if m]

    def line(self) -> str:
        """'mapped 1,203/1,510 (79.7%), largest displacement 147.2 mm (frame 29); mesh axes
        up=Y forward=-Z (the OBJ importer's default)'."""
        text = (f"mapped {self.mapped:,}/{self.vertices:,} "
                f"({100 * self.mapped_fraction:.1f}%)")
        if self.mapped_by_hand:
            text += " by either hand (" + ", ".join(
                f"{h} {m:,}, {100 * self._fraction(m):.1f}%"
                for h, m in self.mapped_by_hand.items()) + ")"
        if self.largest_mm is not None:
            text += f", largest displacement {self.largest_mm:.3g} mm"
            if self.largest_frame is not None and self.largest_frame >= 0:
                text += f" (frame {self.largest_frame})"
        return f"{text}; mesh axes {self.axes}" if self.axes else text

    def to_dict(self) -> dict[str, Any]:
        return {"vertices": self.vertices, "mapped": self.mapped,
                "mapped_fraction": self.mapped_fraction,
                "largest_displacement_mm": self.largest_mm,
                "largest_displacement_frame": self.largest_frame, "mesh_axes": self.axes,
                "axes_hint": self.axes_hint, "warnings": self.problems(),
                **({"mapped_by_hand": dict(self.mapped_by_hand)} if self.mapped_by_hand else {})}

    @classmethod
    def from_dict(cls, d: Any) -> JobFigures | None:
        """From NAME.json's "checks" (None where it has none: a job finished before them)."""
        try:
            return cls(vertices=int(d["vertices"]), mapped=int(d["mapped"]),
                       largest_mm=None if d["largest_displacement_mm"] is None
                       else float(d["largest_displacement_mm"]),
                       largest_frame=d.get("largest_displacement_frame"),
                       axes=str(d.get("mesh_axes", "")), axes_hint=str(d.get("axes_hint", "")),
                       mapped_by_hand={str(h): int(m) for h, m in d["mapped_by_hand"].items()}
                       if d.get("mapped_by_hand") else None)
        except (KeyError, TypeError, ValueError):
            return None
