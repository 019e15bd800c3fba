"""The camera source: frames -> MediaPipe landmarks -> a placed, smoothed mediapipe21 hand (mm).

`Tracker` does one frame at a time, synchronously (the tracker process `handsculpt camera` runs
it in its main loop); `CameraSource` runs a Tracker on a LiveSource thread and delivers
`JointsSample`s like every other source. A frame without a hand (or with only the other hand, once
the hand is chosen) gives no sample and sets `hand` to False in the stats: whoever shows the hand
keeps its last shape.

Which hand: `hand="left"/"right"` follows that hand (MediaPipe looks for two); None follows the
first hand seen (the first detection decides, `Tracker.hand`). Its handedness follows the
convention in `camera.hands`.

Sample times: the video's frame times for a file, the host clock (time.monotonic()) for a camera.
Latency per frame: from the frame read (host clock) to the placed and smoothed joints.
"""

from __future__ import annotations

import collections
import dataclasses
import os
import time
from typing import Iterable

import numpy as np

from ..devices.base import JointsSample, LiveSource
from .frames import Frame, FrameReader
from .hands import hand_from_label, unmirror
from .landmarker import Landmarker
from .placement import DEFAULT_FOV_DEG, place_hand, reference_length_mm
from .smoothing import OneEuroFilter

__all__ = ["CameraSource", "CameraStats", "FrameResult", "Tracker"]

LAYOUT = "mediapipe21"
# A hand lost for longer than this (s) starts the filter afresh where it reappears.
RESET_AFTER_S = 0.5
# Per-frame latencies kept for the summary's median: an hour at 30 frames/s.
KEEP_LATENCIES = 108_000
# The window (s) of the rolling figures (fps, detection, latency) in the status.
WINDOW_S = 1.0


@dataclasses.dataclass(frozen=True)
class FrameResult:
    index: int
    time: float
    joints: np.ndarray | None       # (21, 3) mm in placement.CAMERA_FRAME, None: no hand
    hand: str | None                # "left"/"right" of the sample, None: no sample
    detected: bool                  # MediaPipe found a hand (perhaps the other one)
    latency_s: float                # frame read -> joints placed and smoothed
    landmarks_s: float              # frame read -> MediaPipe's landmarks (the part of latency_s
                                    # that is inference)


@dataclasses.dataclass
class CameraStats:
    """Totals since the start and figures over the last WINDOW_S seconds of frames."""

    frames: int = 0
    detected: int = 0               # frames where MediaPipe found a hand
    samples: int = 0                # frames that gave a sample (the followed hand, placed)
    other_hand: int = 0             # frames with only the hand not followed
    not_placed: int = 0             # hands no pinhole placement in front of the camera fits
    label_disagreements: int = 0    # frames where the geometry overruled MediaPipe's label
    fps: float = 0.0
    detection: float = 0.0          # frames with a hand found / frames, over the window
    latency_ms: float = 0.0         # median over the window
    hand: bool = False              # whether the last frame gave a sample

    @property
    def detection_rate(self) -> float:
        """The share of all frames where MediaPipe found a hand."""
        return self.detected / self.frames if self.frames else 0.0


class Tracker:
    """Frames of a camera or video file -> FrameResults. See the module docstring.

    fov_deg: the camera's horizontal field of view; hand_size: HandModel.size of the person's
    hand (1: the average adult), which sets the depth; mirrored: see `camera.hands`;
    smoothing: a OneEuroFilter, or None for none. Close with close().
    """

    def __init__(self, *, device: int | None = None, video: str | os.PathLike | None = None,
                 model: str | os.PathLike | None = None, fov_deg: float = DEFAULT_FOV_DEG,
                 hand: str | None = None, hand_size: float = 1.0, mirrored: bool = False,
                 smoothing: OneEuroFilter | None = None):
        if hand not in (None, "left", "right"):
            raise ValueError(f"hand: expected 'left', 'right' or None, got {hand!r}")
        self.fov_deg = float(fov_deg)
        self.mirrored = bool(mirrored)
        self.hand = hand
        self.skeleton_mm = reference_length_mm(hand_size)
        self.smoothing = smoothing
        self.frames = FrameReader(device=device, video=video)
        try:
            self.landmarker = Landmarker(model, hands=1 if hand is None else 2)
        except BaseException:
            self.frames.close()
            raise
        # Per frame, the last KEEP_LATENCIES: read -> placed, read -> landmarks (s).
        self.latencies: collections.deque = collections.deque(maxlen=KEEP_LATENCIES)
        self.landmark_latencies: collections.deque = collections.deque(maxlen=KEEP_LATENCIES)
        self._totals = CameraStats()
        self._window: collections.deque = collections.deque()   # (host time, detected, latency)
        self._last_sample_time: float | None = None

    # --- one frame --------------------------------------------------------------------------

    def _joints(self, frame: Frame) -> tuple[np.ndarray | None, str | None, bool]:
        detections = self.landmarker.detect(frame.rgb, frame.time)
        self.landmark_latencies.append(time.monotonic() - frame.captured)
        size = frame.rgb.shape[1], frame.rgb.shape[0]
        stats = self._totals
        other = False
        for detection in detections:
            placed = place_hand(detection.world, detection.image, size, self.fov_deg,
                                self.skeleton_mm)
            if placed is None:
                stats.not_placed += 1
                continue
            points = unmirror(placed, self.mirrored)
            which, agreed = hand_from_label(detection.label, points, self.mirrored)
            if self.hand is None:
                self.hand = which
            if which != self.hand:
                other = True
                continue
            stats.label_disagreements += not agreed
            return points, which, True
        stats.other_hand += other
        return None, None, bool(detections)

    def step(self) -> FrameResult | None:
        """Reads and tracks one frame; None at the end of the video."""
        frame = self.frames.read()
        if frame is None:
            return None
        joints, which, detected = self._joints(frame)
        if joints is not None and self.smoothing is not None:
            if (self._last_sample_time is not None
                    and frame.time - self._last_sample_time > RESET_AFTER_S):
                self.smoothing.reset()
            joints = self.smoothing.filter(frame.time, joints)
        if joints is not None:
            self._last_sample_time = frame.time
        now = time.monotonic()
        latency = now - frame.captured
        self.latencies.append(latency)
        stats = self._totals
        stats.frames += 1
        stats.detected += detected
        stats.samples += joints is not None
        stats.hand = joints is not None
        self._window.append((now, detected, latency))
        return FrameResult(frame.index, frame.time, joints, which, detected, latency,
                           self.landmark_latencies[-1])

    @property
    def stats(self) -> CameraStats:
        now = time.monotonic()
        while self._window and self._window[0][0] < now - WINDOW_S:
            self._window.popleft()
        out = dataclasses.replace(self._totals)
        if self._window:
            out.fps = len(self._window) / WINDOW_S
            out.detection = sum(w[1] for w in self._window) / len(self._window)
            out.latency_ms = 1000.0 * float(np.median([w[2] for w in self._window]))
        return out

    def close(self) -> None:
        self.landmarker.close()
        self.frames.close()

    def __enter__(self) -> "Tracker":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class CameraSource(LiveSource):
    """A camera (device index) or a video file as a LiveSource of JointsSamples (mediapipe21,
    mm, placement.CAMERA_FRAME); options as `Tracker`'s. `camera_stats` has the camera's
    figures (fps, detection, latency, hand), `stats.last_error` says "no hand" while there is
    none. A video ends the source (no reconnect)."""

    def __init__(self, *, device: int | None = None, video: str | os.PathLike | None = None,
                 buffer_size: int = 256, name: str | None = None, **options):
        super().__init__(buffer_size=buffer_size, reconnect=video is None, name=name)
        self._where = {"device": device, "video": video}
        self._options = options
        self._tracker: Tracker | None = None
        self._last_stats = CameraStats()
        self._hand: str | None = options.get("hand")
        self.ended = False

    @property
    def camera_stats(self) -> CameraStats:
        tracker = self._tracker
        if tracker is not None:
            self._last_stats = tracker.stats
        return dataclasses.replace(self._last_stats)

    @property
    def handedness(self) -> str | None:
        """The hand followed: the one asked for, or the first one seen (None before)."""
        tracker = self._tracker
        if tracker is not None:
            self._hand = tracker.hand
        return self._hand

    def _open(self) -> None:
        self._tracker = Tracker(**self._where, **self._options)

    def _read(self) -> Iterable[JointsSample]:
        result = self._tracker.step()
        if result is None:
            self.ended = True
            self._stop.set()
            return []
        if result.joints is None:
            self._error("no hand")
            return []
        if self._stats.last_error == "no hand":
            self._error(None)
        return [JointsSample(result.time, result.joints, LAYOUT)]

    def _close(self) -> None:
        tracker, self._tracker = self._tracker, None
        if tracker is not None:
            self._last_stats, self._hand = tracker.stats, tracker.hand
            tracker.close()
