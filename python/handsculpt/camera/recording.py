"""The camera tracker's joints logs: one log for one hand followed, one log per hand for both.

Following one hand, `--record NAME` writes NAME, as it always has. Following both, each hand goes
to its own one-hand log beside NAME, the hand put before the log's extension:
take.hslog.gz -> take.left.hslog.gz and take.right.hslog.gz (`hand_log_path`), each with header
"hand" (its hand_model handedness) that hand, so that `logs.read_hands` or `logs.HandsReplay`
([left, right]) reads the pair back as two hands. (One file holding both hands waits for the
logs' two-hand writer.) A log is opened at its hand's first sample; at the end a hand never seen
gets an empty log, which says so.

Log contents: kind joints, layout mediapipe21, mm, in `placement.CAMERA_FRAME`.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["HandLogs", "hand_log_path", "log_paths", "taken_paths"]

# The extensions a log may have, longest first (the hand goes before them).
_EXTENSIONS = (".hslog.gz", ".hslog")


def hand_log_path(path: str | os.PathLike, hand: str) -> Path:
    """NAME with the hand before its log extension: take.hslog.gz -> take.left.hslog.gz (a name
    with neither extension gets the hand at its end: take -> take.left)."""
    path = Path(path)
    name = path.name
    for extension in _EXTENSIONS:
        if name.endswith(extension) and len(name) > len(extension):
            return path.with_name(f"{name[:-len(extension)]}.{hand}{extension}")
    return path.with_name(f"{name}.{hand}")


def log_paths(path: str | os.PathLike, hands: tuple[str, ...]) -> dict[str, Path]:
    """{hand: its log}: NAME itself for one hand, `hand_log_path` of each for two."""
    if len(hands) == 1:
        return {hands[0]: Path(path)}
    return {hand: hand_log_path(path, hand) for hand in hands}


def taken_paths(path: str | os.PathLike, hands: tuple[str, ...]) -> list[Path]:
    """The paths a recording to NAME must not find: NAME (an earlier take of that name; and the
    one file of both hands, once the logs write two-hand files) and each hand's log."""
    paths = dict.fromkeys([Path(path), *log_paths(path, hands).values()])
    return [p for p in paths if os.path.lexists(p)]


class HandLogs:
    """The log or logs of one tracker run: `write(hand, time, joints)`, then `close()`.

    path: the --record NAME; hands: the hands followed (one: NAME itself; two: a log per hand,
    `hand_log_path`). source: the header's handedness_source for hands that were seen ("declared"
    when the hand was asked for, "data" when the detections decided). video (the clock is the
    video's), mirrored, fov and rate_hz go into every header.
    """

    def __init__(self, path: str | os.PathLike, hands: tuple[str, ...], *, source: str,
                 video: bool, mirrored: bool, fov: float, rate_hz: float | None):
        self.hands = tuple(hands)
        self.paths = log_paths(path, self.hands)
        self._source = source
        self._settings = {"video": video, "mirrored": mirrored, "fov": fov, "rate_hz": rate_hz}
        self._writers: dict = {}

    def write(self, hand: str, time: float, joints: np.ndarray) -> None:
        writer = self._writers.get(hand)
        if writer is None:
            writer = self._writers[hand] = self._open(hand, self._source)
        writer.write_joints(time, joints)

    def close(self) -> None:
        """Closes every log; a hand never seen gets an empty log (handedness_source "declared":
        the hand is the one its log is for)."""
        for hand in self.hands:
            if hand not in self._writers:
                self._writers[hand] = self._open(hand, "declared")
        for writer in self._writers.values():
            writer.close()

    def _open(self, hand: str, source: str):
        from ..logs import LogWriter
        from .placement import CAMERA_FRAME

        settings = self._settings
        return LogWriter(self.paths[hand], kind="joints", layout="mediapipe21", units="mm",
                         device="camera (MediaPipe)", rate_hz=settings["rate_hz"],
                         clock="video" if settings["video"] else "monotonic",
                         hand_model={"handedness": hand},
                         extra={"handedness_source": source, "mirrored": settings["mirrored"],
                                "fov_deg": settings["fov"], "frame": CAMERA_FRAME,
                                "wrist": "MediaPipe's wrist landmark 0, placed by the pinhole "
                                         "camera; column 0 2/3 of the way from it to each "
                                         "finger's base landmark"})
