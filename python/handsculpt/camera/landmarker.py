"""MediaPipe Tasks' HandLandmarker in VIDEO mode: one RGB frame and its time -> the hands found.

VIDEO mode tracks each hand from frame to frame and runs the palm detector only while fewer hands
are tracked than it looks for; it needs strictly increasing millisecond times, which `detect`
enforces. Call close() (or use a context manager): MediaPipe's own clean-up at interpreter exit
prints an error otherwise.

Looking for two hands with one in view, a single MediaPipe landmarker would run its palm detector
on every frame (about 13 of the 22 ms a 640x480 frame costs on this project's 2-core machine).
So `Landmarker` keeps one MediaPipe landmarker per hand count, 1..hands, and each frame goes to
the one for the hands tracked on the last frame, which only tracks them. The one looking for all
`hands` runs (and detects palms) when nothing is tracked and every `search_every` frames while
fewer hands are tracked than looked for (to find a hand entering the view); one that loses a
tracked hand runs again on the same frame and detects (so a hand that jumps is found on the frame
it jumps, not the next).
`search_every=None` gives the plain single landmarker (the bench's and the tests' comparison).
Why not the landmark model alone on a region we track ourselves: MediaPipe Tasks does not expose
it; OpenCV's dnn reads hand_landmarks_detector.tflite but runs it in 20 ms, slower than this.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from .model import find_model, require_packages

__all__ = ["Detection", "Landmarker", "SEARCH_EVERY"]

# Frames between palm searches while fewer hands are tracked than looked for: a second hand
# entering the view is found within a third of a second at 30 frames/s, and the detector's
# ~13 ms is spread to ~1.3 ms a frame.
SEARCH_EVERY = 10


@dataclasses.dataclass(frozen=True)
class Detection:
    image: np.ndarray           # (21, 3): x, y fractions of the width and height; z relative depth
    world: np.ndarray           # (21, 3) metres, hand-centred, camera-aligned (x right, y down)
    label: str                  # MediaPipe's "Left" or "Right"
    score: float                # its confidence in the label, 0..1


class Landmarker:
    """model: the .task file (default `find_model()`); hands: how many hands to look for;
    search_every: see the module docstring (None: one MediaPipe landmarker, palm detection on
    every frame with fewer than `hands` tracked)."""

    def __init__(self, model: str | os.PathLike | None = None, *, hands: int = 1,
                 min_confidence: float = 0.5, search_every: int | None = SEARCH_EVERY):
        require_packages()
        import mediapipe as mp
        self._mp = mp
        if int(hands) < 1:
            raise ValueError(f"hands: expected at least 1, got {hands!r}")
        if search_every is not None and int(search_every) < 1:
            raise ValueError(f"search_every: expected at least 1 or None, got {search_every!r}")
        self.hands = int(hands)
        self.search_every = None if search_every is None else int(search_every)
        path = os.fspath(model) if model is not None else os.fspath(find_model())
        counts = [self.hands] if search_every is None else range(1, self.hands + 1)
        # {hand count: a VIDEO-mode MediaPipe landmarker looking for that many}
        self._landmarkers: dict[int, object] = {}
        try:
            for count in counts:
                self._landmarkers[count] = _open(path, count, min_confidence)
        except BaseException:
            self.close()
            raise
        self._last_ms = -1
        self._tracked = 0                # hands found on the last frame
        self._since_search = 0           # frames since the all-hands landmarker last ran
        self.searches = 0                # calls that may run the palm detector

    def detect(self, rgb: np.ndarray, time_s: float) -> list[Detection]:
        """The hands in one (H, W, 3) uint8 RGB frame at `time_s` seconds, best first."""
        ms = max(int(round(time_s * 1000.0)), self._last_ms + 1)
        image = self._mp.Image(image_format=self._mp.ImageFormat.SRGB,
                               data=np.ascontiguousarray(rgb))
        tracked = self._tracked
        search = (tracked == 0 or self.search_every is None
                  or (tracked < self.hands and self._since_search + 1 >= self.search_every))
        result = self._run(self.hands if search else tracked, image, ms, search)
        if not search and len(result.hand_landmarks) < tracked:
            # A tracked hand lost: the same landmarker again, one millisecond on (VIDEO mode
            # wants a new time for each call), now detects, as it tracks fewer than it looks for.
            # (The all-hands one would too, but the one for `tracked` would then detect again
            # on the next frame: its own tracking has lost the hand.)
            search = True
            result = self._run(tracked, image, ms + 1, search)
        self._since_search = 0 if search else self._since_search + 1
        self._tracked = len(result.hand_landmarks)
        out = []
        for image_pts, world_pts, labels in zip(result.hand_landmarks,
                                                result.hand_world_landmarks, result.handedness):
            best = labels[0]
            out.append(Detection(np.array([[p.x, p.y, p.z] for p in image_pts]),
                                 np.array([[p.x, p.y, p.z] for p in world_pts]),
                                 best.category_name, float(best.score)))
        return out

    def _run(self, count: int, image, ms: int, search: bool):
        self._last_ms = ms
        self.searches += search
        return self._landmarkers[count].detect_for_video(image, ms)

    def close(self) -> None:
        landmarkers, self._landmarkers = self._landmarkers, {}
        for landmarker in landmarkers.values():
            landmarker.close()

    def __enter__(self) -> "Landmarker":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _open(path: str, hands: int, min_confidence: float):
    """A VIDEO-mode MediaPipe HandLandmarker looking for `hands` hands."""
    from mediapipe.tasks.python import vision
    from mediapipe.tasks.python.core.base_options import BaseOptions
    options = vision.HandLandmarkerOptions(
        base_options=BaseOptions(model_asset_path=path),
        running_mode=vision.RunningMode.VIDEO, num_hands=hands,
        min_hand_detection_confidence=min_confidence,
        min_hand_presence_confidence=min_confidence, min_tracking_confidence=min_confidence)
    try:
        return vision.HandLandmarker.create_from_options(options)
    except (OSError, RuntimeError, ValueError) as exc:   # not a model MediaPipe reads
        raise ValueError(f"{path}: not a hand landmarker model "
                         f"({' '.join(str(exc).split())})") from None
