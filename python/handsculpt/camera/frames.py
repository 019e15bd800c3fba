"""Frames from a camera (an OpenCV device index) or a video file, with their times.

Times: a video file's own frame times (CAP_PROP_POS_MSEC, or frame / fps where the container
gives none), from 0 at its first frame; a camera's frames the host clock (time.monotonic()) when
the frame was read. Either way `captured` is the host clock right after the read, where the
per-frame latency starts.
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from .model import require_packages

__all__ = ["Frame", "FrameReader"]


@dataclasses.dataclass(frozen=True)
class Frame:
    index: int                  # 0, 1, ... in read order
    time: float                 # seconds: the video's frame time, or the host clock (camera)
    captured: float             # time.monotonic() right after the frame was read
    rgb: np.ndarray             # (H, W, 3) uint8, contiguous


class FrameReader:
    """Opens `device` (int: a camera index) or `video` (a file path); `read()` -> Frame or None
    at the end of the video (or when the camera stops giving frames). OSError when it cannot be
    opened. Close with close() (or use as a context manager)."""

    def __init__(self, device: int | None = None, video: str | os.PathLike | None = None):
        if (device is None) == (video is None):
            raise ValueError("give a camera index (device) or a video file (video), not both")
        require_packages()
        import cv2
        self._cv2 = cv2
        self.is_file = video is not None
        self.name = os.fspath(video) if self.is_file else f"camera {int(device)}"
        if self.is_file and not os.path.isfile(self.name):
            raise OSError(f"{self.name}: no such video file")
        self._capture = cv2.VideoCapture(self.name if self.is_file else int(device))
        if not self._capture.isOpened():
            self._capture.release()
            raise OSError(f"{self.name}: OpenCV cannot open it")
        fps = self._capture.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps) if fps and np.isfinite(fps) and fps > 0 else None
        self._index = 0
        self._last_time = -1.0

    def read(self) -> Frame | None:
        ok, bgr = self._capture.read()
        captured = time.monotonic()
        if not ok or bgr is None:
            return None
        index, self._index = self._index, self._index + 1
        if self.is_file:
            t = self._capture.get(self._cv2.CAP_PROP_POS_MSEC) / 1000.0
            if self.fps and not (np.isfinite(t) and t > self._last_time):
                t = index / self.fps
            # Frame times must advance (the landmarker and the log need it).
            t = max(t, self._last_time + 1e-3) if index else max(t, 0.0)
        else:
            t = captured
        self._last_time = t
        rgb = np.ascontiguousarray(self._cv2.cvtColor(bgr, self._cv2.COLOR_BGR2RGB))
        return Frame(index, t, captured, rgb)

    @property
    def size(self) -> tuple[int, int]:
        cv2 = self._cv2
        return (int(self._capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
                int(self._capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))

    def close(self) -> None:
        self._capture.release()

    def __enter__(self) -> "FrameReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
