"""The camera source: frames -> MediaPipe landmarks -> a placed, smoothed mediapipe21 hand (mm).

`Tracker` does one frame at a time, synchronously (the tracker process `handsculpt camera` runs
it in its main loop); `CameraSource` runs a Tracker on a LiveSource thread and delivers
`JointsSample`s like every other source, each with its hand (`JointsSample.hand`). A frame without
a hand followed gives no sample and sets `hand` to False in the stats: whoever shows the hand keeps
its last shape. So does a hand missing from a frame where the other hand is seen: only the hand
seen gives a sample.

Which hands: MediaPipe looks for two; `hands` (default both, "left" and "right") are followed,
`hand="left"/"right"` follows that one only (a detection of the other is counted as `other_hand`).
Each detection's handedness follows the convention in `camera.hands` (the shape wins over the
label); two detections that come out as the same hand keep one, the other dropped and counted
(`CameraStats.duplicates`, `camera.hands.resolve`). Each hand has its own smoothing filter.
MediaPipe looks for two hands even when one is followed (so the one followed is found beside
the other: one looked for, it could keep tracking the other hand for good). With one hand in
view, the palm detector this costs runs only every `landmarker.SEARCH_EVERY` frames, not on every
frame (`camera.landmarker`): scripts/bench_camera.py measures both.

Sample times: the video's frame times for a file, the host clock (time.monotonic()) for a camera.
Latency per frame: from the frame read (host clock) to the placed and smoothed joints.
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import os
import time
from collections.abc import Iterable, Sequence

import numpy as np

from ..devices.base import JointsSample, LiveSource
from ..hands import HANDS, check_hand
from .frames import Frame, FrameReader
from .hands import judge, resolve, unmirror
from .landmarker import Landmarker
from .placement import DEFAULT_FOV_DEG, focal_length_px, place_hand, reference_length_mm
from .smoothing import OneEuroFilter

__all__ = ["CameraSource", "CameraStats", "FrameResult", "Tracker", "followed_hands"]

LAYOUT = "mediapipe21"
# A hand lost for longer than this (s) starts the filter afresh where it reappears.
RESET_AFTER_S = 0.5
# Per-frame latencies kept for the summary's median: an hour at 30 frames/s.
KEEP_LATENCIES = 108_000
# The window (s) of the rolling figures (fps, detection, latency) in the status.
WINDOW_S = 1.0


def followed_hands(hand: str | None = None, hands: str | Sequence[str] | None = None
                   ) -> tuple[str, ...]:
    """The hands a tracker follows, HANDS order: `hand` alone where given, else `hands`
    ("left", "right", "both" or a sequence of hands; default both). ValueError naming the
    argument for anything else, or for a `hand` and `hands` that disagree."""
    check_hand(hand, optional=True)
    if hands is None or hands == "both":
        wanted = HANDS
    elif isinstance(hands, str):
        wanted = (check_hand(hands, "hands"),)
    else:
        wanted = tuple(check_hand(h, "hands") for h in hands)
        if not wanted:
            raise ValueError("hands: expected at least one hand")
    if hand is not None:
        if hands is not None and hand not in wanted:
            raise ValueError(f"hand: {hand!r} is not among hands {hands!r}")
        wanted = (hand,)
    return tuple(h for h in HANDS if h in wanted)


@dataclasses.dataclass(frozen=True)
class FrameResult:
    index: int
    time: float
    joints: np.ndarray | None       # (21, 3) mm in placement.CAMERA_FRAME of the first hand in
                                    # `hands` (HANDS order), None: no hand
    hand: str | None                # "left"/"right" of that sample, None: no sample
    detected: bool                  # MediaPipe found a hand (perhaps one not followed)
    latency_s: float                # frame read -> joints placed and smoothed
    landmarks_s: float              # frame read -> MediaPipe's landmarks (the part of latency_s
                                    # that is inference)
    # Every hand followed that the frame gave, {hand: (21, 3) mm}, HANDS order.
    hands: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class CameraStats:
    """Totals since the start and figures over the last WINDOW_S seconds of frames."""

    frames: int = 0
    detected: int = 0               # frames where MediaPipe found a hand
    samples: int = 0                # samples given (a hand followed, placed; two per frame at
                                    # most)
    other_hand: int = 0             # frames with only a hand not followed
    not_placed: int = 0             # hands no pinhole placement in front of the camera fits
    label_disagreements: int = 0    # samples where the geometry overruled MediaPipe's label
    duplicates: int = 0             # detections dropped: another in the frame was that hand
    fps: float = 0.0
    detection: float = 0.0          # frames with a hand found / frames, over the window
    latency_ms: float = 0.0         # median over the window
    hand: bool = False              # whether the last frame gave a sample
    seen: tuple[str, ...] = ()      # the hands the last frame gave, HANDS order
    # Samples per hand, {hand: count} (hands with none left out).
    hand_samples: dict[str, int] = dataclasses.field(default_factory=dict)

    @property
    def detection_rate(self) -> float:
        """The share of all frames where MediaPipe found a hand."""
        return self.detected / self.frames if self.frames else 0.0


class Tracker:
    """Frames of a camera or video file -> FrameResults. See the module docstring.

    fov_deg: the camera's horizontal field of view; hand_size: HandModel.size of the person's
    hand (1: the average adult), which sets the depth; mirrored: see `camera.hands`;
    hand / hands: which hands to follow (`followed_hands`; default both);
    smoothing: a OneEuroFilter (each hand filters with a copy), or None for none. Close with
    close().
    """

    def __init__(self, *, device: int | None = None, video: str | os.PathLike | None = None,
                 model: str | os.PathLike | None = None, fov_deg: float = DEFAULT_FOV_DEG,
                 hand: str | None = None, hands: str | Sequence[str] | None = None,
                 hand_size: float = 1.0, mirrored: bool = False,
                 smoothing: OneEuroFilter | None = None):
        self.hands = followed_hands(hand, hands)
        focal_length_px(1.0, fov_deg)          # ValueError for a field of view out of range
        self.fov_deg = float(fov_deg)
        self.mirrored = bool(mirrored)
        self._first_seen: str | None = None
        self.skeleton_mm = reference_length_mm(hand_size)
        self.smoothing = smoothing
        self._filters = {h: copy.deepcopy(smoothing) for h in self.hands} if smoothing else {}
        self.frames = FrameReader(device=device, video=video)
        try:
            # Two even for one hand: the one followed is found beside the other.
            self.landmarker = Landmarker(model, hands=2)
        except BaseException:
            self.frames.close()
            raise
        # Per frame, the last KEEP_LATENCIES: read -> placed, read -> landmarks (s).
        self.latencies: collections.deque = collections.deque(maxlen=KEEP_LATENCIES)
        self.landmark_latencies: collections.deque = collections.deque(maxlen=KEEP_LATENCIES)
        self._totals = CameraStats()
        self._window: collections.deque = collections.deque()   # (host time, detected, latency)
        self._last_sample_time: dict[str, float] = {}

    @property
    def hand(self) -> str | None:
        """The hand followed where one is; following both, the first hand seen (None before)."""
        return self.hands[0] if len(self.hands) == 1 else self._first_seen

    # --- one frame --------------------------------------------------------------------------

    def _joints(self, frame: Frame) -> tuple[dict[str, np.ndarray], bool]:
        """({hand: (21, 3) mm} of the hands followed in the frame, MediaPipe found a hand)."""
        detections = self.landmarker.detect(frame.rgb, frame.time)
        self.landmark_latencies.append(time.monotonic() - frame.captured)
        size = frame.rgb.shape[1], frame.rgb.shape[0]
        stats = self._totals
        other = False
        calls, points = [], {}
        for index, detection in enumerate(detections):
            placed = place_hand(detection.world, detection.image, size, self.fov_deg,
                                self.skeleton_mm)
            if placed is None:
                stats.not_placed += 1
                continue
            points[index] = unmirror(placed, self.mirrored)
            call = judge(detection.label, points[index], self.mirrored, index)
            if call.hand not in self.hands:
                other = True
                continue
            calls.append(call)
        kept, dropped = resolve(calls)
        stats.duplicates += len(dropped)
        stats.label_disagreements += sum(not call.agreed for call in kept.values())
        if not kept:
            stats.other_hand += other
        elif self._first_seen is None:
            self._first_seen = next(iter(kept))
        return {hand: points[call.index] for hand, call in kept.items()}, bool(detections)

    def _smooth(self, hand: str, t: float, joints: np.ndarray) -> np.ndarray:
        """The hand's joints through its own filter, started afresh after RESET_AFTER_S away."""
        last, self._last_sample_time[hand] = self._last_sample_time.get(hand), t
        smoothing = self._filters.get(hand)
        if smoothing is None:
            return joints
        if last is not None and t - last > RESET_AFTER_S:
            smoothing.reset()
        return smoothing.filter(t, joints)

    def step(self) -> FrameResult | None:
        """Reads and tracks one frame; None at the end of the video."""
        frame = self.frames.read()
        if frame is None:
            return None
        found, detected = self._joints(frame)
        hands = {hand: self._smooth(hand, frame.time, joints) for hand, joints in found.items()}
        now = time.monotonic()
        latency = now - frame.captured
        self.latencies.append(latency)
        stats = self._totals
        stats.frames += 1
        stats.detected += detected
        stats.samples += len(hands)
        for hand in hands:
            stats.hand_samples[hand] = stats.hand_samples.get(hand, 0) + 1
        stats.hand = bool(hands)
        stats.seen = tuple(hands)
        self._window.append((now, detected, latency))
        first = next(iter(hands), None)
        return FrameResult(frame.index, frame.time, hands.get(first), first, detected, latency,
                           self.landmark_latencies[-1], hands)

    @property
    def stats(self) -> CameraStats:
        now = time.monotonic()
        while self._window and self._window[0][0] < now - WINDOW_S:
            self._window.popleft()
        out = dataclasses.replace(self._totals, hand_samples=dict(self._totals.hand_samples))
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
    mm, placement.CAMERA_FRAME, each with its hand; both hands of a frame one after the other,
    HANDS order); options as `Tracker`'s. `camera_stats` has the camera's figures (fps,
    detection, latency, hand), `stats.last_error` says "no hand" while there is none. A video
    ends the source (no reconnect)."""

    def __init__(self, *, device: int | None = None, video: str | os.PathLike | None = None,
                 buffer_size: int = 256, name: str | None = None, **options):
        super().__init__(buffer_size=buffer_size, reconnect=video is None, name=name)
        self._where = {"device": device, "video": video}
        self._options = options
        self._tracker: Tracker | None = None
        self._last_stats = CameraStats()
        self._hand: str | None = None
        self.hands = followed_hands(options.get("hand"), options.get("hands"))
        if len(self.hands) == 1:
            self._hand = self.hands[0]
        self.ended = False

    @property
    def camera_stats(self) -> CameraStats:
        tracker = self._tracker
        if tracker is not None:
            self._last_stats = tracker.stats
        return dataclasses.replace(self._last_stats)

    @property
    def handedness(self) -> str | None:
        """The hand followed where one is; following both, the first one seen (None before)."""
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
        if not result.hands:
            self._error("no hand")
            return []
        if self._stats.last_error == "no hand":
            self._error(None)
        return [JointsSample(result.time, joints, LAYOUT, hand=hand)
                for hand, joints in result.hands.items()]

    def _close(self) -> None:
        tracker, self._tracker = self._tracker, None
        if tracker is not None:
            self._last_stats, self._hand = tracker.stats, tracker.hand
            tracker.close()
