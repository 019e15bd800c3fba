"""Sculpting with a webcam: a camera hand-tracking source (MediaPipe's hand landmarker).

Modules, one job each (imports only downhill; only `frames`, `landmarker` and `source` need
OpenCV and MediaPipe, and they import them when first used, so `handsculpt camera --help` and the
pure geometry work without them):

- `model`: where the hand landmarker model file is (`find_model`), and the clear ImportError
  (`require_packages`) the add-on shows when the camera part is not installed.
- `placement`: the pinhole placement of MediaPipe's hand-centred world landmarks in camera space
  (`place_hand`, `project`), and the camera frame every joint is given in (`CAMERA_FRAME`).
- `smoothing`: the One Euro filter against jitter (`OneEuroFilter`).
- `hands`: the Left/Right convention (`hand_from_label`) and its check against the landmarks'
  chirality.
- `frames`: frames and their times from a camera index or a video file (OpenCV).
- `landmarker`: MediaPipe Tasks' HandLandmarker in VIDEO mode -> `Detection`s.
- `source`: `CameraSource`, a `LiveSource` producing `JointsSample`s (mediapipe21, mm).
- `cli`: the tracker process, `handsculpt camera ...`.
"""

from __future__ import annotations

from .model import MODEL_ENV, find_model, require_packages
from .placement import CAMERA_FRAME, DEFAULT_FOV_DEG, focal_length_px, place_hand, project
from .smoothing import OneEuroFilter

__all__ = ["CAMERA_FRAME", "CameraSource", "DEFAULT_FOV_DEG", "MODEL_ENV", "OneEuroFilter",
           "find_model", "focal_length_px", "place_hand", "project", "require_packages"]


def __getattr__(name: str):
    # CameraSource pulls in the device base; importing it on first use keeps this package light.
    if name == "CameraSource":
        from .source import CameraSource
        return CameraSource
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
