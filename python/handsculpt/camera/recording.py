"""The camera tracker's joints log (`handsculpt camera --record NAME`): one file, of the hands
followed.

Following one hand, NAME is a one-hand log whose header names that hand ("hand", and its
hand_model's handedness), as it always was. Following both, NAME is a two-hand log
(`logs.LogWriter(hands=("left", "right"))`), each sample written under its hand, each hand's
hand_model its own; `logs.read_hands` or `logs.HandsReplay` read it back as two hands, and a hand
never seen simply has no samples. The log is opened when tracking starts, so a run that never sees
a hand leaves an empty log, which says so.

Contents: kind joints, layout mediapipe21, mm, in `placement.CAMERA_FRAME`; handedness_source
"declared" for one hand asked for, "data" for both (the detections decided whose each sample is).
"""

from __future__ import annotations

import os

__all__ = ["open_log"]


def open_log(path: str | os.PathLike, hands: tuple[str, ...], *, video: bool, mirrored: bool,
             fov: float, rate_hz: float | None):
    """The LogWriter of a run following `hands` (one or both, HANDS order) to `path`, which must
    not exist (FileExistsError). video: the clock is the video's frame times; mirrored, fov and
    rate_hz go into the header."""
    from ..logs import LogWriter
    from .placement import CAMERA_FRAME

    two = len(hands) == 2
    if two:
        whose = {"hands": hands,
                 "hand_headers": {hand: {"hand_model": {"handedness": hand}} for hand in hands}}
    else:
        whose = {"hand": hands[0], "hand_model": {"handedness": hands[0]}}
    return LogWriter(path, kind="joints", layout="mediapipe21", units="mm",
                     device="camera (MediaPipe)", rate_hz=rate_hz,
                     clock="video" if video else "monotonic",
                     extra={"handedness_source": "data" if two else "declared",
                            "mirrored": mirrored, "fov_deg": fov, "frame": CAMERA_FRAME,
                            "wrist": "MediaPipe's wrist landmark 0, placed by the pinhole "
                                     "camera; column 0 2/3 of the way from it to each "
                                     "finger's base landmark"},
                     **whose)
