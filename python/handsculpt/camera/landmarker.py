"""MediaPipe Tasks' HandLandmarker in VIDEO mode: one RGB frame and its time -> the hands found.

VIDEO mode tracks the hand from frame to frame (the palm detector runs only when the tracked hand
is lost), which is what makes it 20-30 ms a frame on a CPU; it needs strictly increasing
millisecond times, which `detect` enforces. Call close() (or use a context manager): MediaPipe's
own clean-up at interpreter exit prints an error otherwise.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from .model import find_model, require_packages

__all__ = ["Detection", "Landmarker"]


@dataclasses.dataclass(frozen=True)
class Detection:
    image: np.ndarray           # (21, 3): x, y fractions of the width and height; z relative depth
    world: np.ndarray           # (21, 3) metres, hand-centred, camera-aligned (x right, y down)
    label: str                  # MediaPipe's "Left" or "Right"
    score: float                # its confidence in the label, 0..1


class Landmarker:
    """model: the .task file (default `find_model()`); hands: how many hands to look for."""

    def __init__(self, model: str | os.PathLike | None = None, *, hands: int = 1,
                 min_confidence: float = 0.5):
        require_packages()
        import mediapipe as mp
        from mediapipe.tasks.python import vision
        from mediapipe.tasks.python.core.base_options import BaseOptions
        self._mp = mp
        path = os.fspath(model) if model is not None else os.fspath(find_model())
        options = vision.HandLandmarkerOptions(
            base_options=BaseOptions(model_asset_path=path),
            running_mode=vision.RunningMode.VIDEO, num_hands=int(hands),
            min_hand_detection_confidence=min_confidence,
            min_hand_presence_confidence=min_confidence, min_tracking_confidence=min_confidence)
        try:
            self._landmarker = vision.HandLandmarker.create_from_options(options)
        except (OSError, RuntimeError, ValueError) as exc:   # not a model MediaPipe reads
            raise ValueError(f"{path}: not a hand landmarker model "
                             f"({' '.join(str(exc).split())})") from None
        self._last_ms = -1

    def detect(self, rgb: np.ndarray, time_s: float) -> list[Detection]:
        """The hands in one (H, W, 3) uint8 RGB frame at `time_s` seconds, best first."""
        ms = max(int(round(time_s * 1000.0)), self._last_ms + 1)
        self._last_ms = ms
        image = self._mp.Image(image_format=self._mp.ImageFormat.SRGB,
                               data=np.ascontiguousarray(rgb))
        result = self._landmarker.detect_for_video(image, ms)
        out = []
        for image_pts, world_pts, labels in zip(result.hand_landmarks,
                                                result.hand_world_landmarks, result.handedness):
            best = labels[0]
            out.append(Detection(np.array([[p.x, p.y, p.z] for p in image_pts]),
                                 np.array([[p.x, p.y, p.z] for p in world_pts]),
                                 best.category_name, float(best.score)))
        return out

    def close(self) -> None:
        if self._landmarker is not None:
            self._landmarker.close()
            self._landmarker = None

    def __enter__(self) -> "Landmarker":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
