"""WebXR (25 joints) and OpenXR (26 joints) hand-joint recordings in JSON -> joints logs (openxr26).

The JSON shapes read (the top level is a list of frames, or an object with a "frames" list and
optionally "units", "handedness" for every frame):

- a frame object: the joints under "jointPositions" (handy.js poses, as in the shared
  webxr-poses files) or "joints": 25 points [x, y, z] in WebXR order (wrist first) or 26 in OpenXR
  order (palm first); optional "handedness" ("left"/"right"; "none" or absent: not labelled) and
  "time" (milliseconds, DOMHighResTimeStamp or epoch ms as handy.js stores it). Other keys
  (handy.js "names", "headPosition", ...) are ignored.
- a bare frame: a list of 25 or 26 points.

Every frame is one sample, in file order. times="recorded" keeps each frame's "time": equal
times are kept (a log's times may repeat); a time before the one of the frame before starts a new
take (split=True) or is a LogFormatError naming the frame (split=False). times="index" places frame
k at k / rate_hz seconds (one clean take, the recorded times dropped; rate_hz defaults to 60),
which is also what frames without a "time" get. times="auto" (the default) takes the recorded
times of a recording, and numbers the frames of a set of snapshots: frames whose median gap
exceeds SNAPSHOT_GAP_S (no hand tracker streams slower than 1 Hz) are poses taken apart, like
handy.js's 55 poses taken over days, where the recorded times would make takes of one to 19 poses
spanning eleven days. Snapshots become one pose a second (POSE_RATE_HZ, or rate_hz if given), so
a replay moves from each pose to the next in a second; the header's "times_from" says which.

Units: millimetres as handy.js stores them, or units="m" (WebXR's native metres; a top-level
"units" says it too). 25 joints are mapped onto openxr26 by inserting OpenXR's palm joint: the
midpoint of the middle finger's metacarpal and proximal joints (the centre of the middle
metacarpal bone, as XR_EXT_hand_tracking defines it). Frames are grouped per hand label, one log
per hand and take; unlabelled frames join the labelled hand their chirality (finger curl) shows,
or else form a log of their own, whose hand is the declared one or their chirality.
"""

from __future__ import annotations

import os

import numpy as np

from ...rotations import MAX_COORDINATE
from ..format import MAX_TIME, GloveLog, LogFormatError
from .joints_import import HANDS, check_hand, hand_logs, label_groups, load_json, order_logs

__all__ = ["POSE_RATE_HZ", "SNAPSHOT_GAP_S", "WRIST_LINE", "import_openxr", "import_webxr",
           "webxr_to_openxr"]

# Frames further apart than this (median gap, s) are snapshots, not a stream (see above).
SNAPSHOT_GAP_S = 1.0
# Snapshots in times="auto" become one pose per 1 / POSE_RATE_HZ seconds.
POSE_RATE_HZ = 1.0
# times="index" without a rate: a typical hand tracker's.
INDEX_RATE_HZ = 60.0

WRIST_LINE = ("the tracker's wrist joint as given (handy.js poses: at the origin); column 0 2/3 "
              "of the way from it to each finger's proximal joint (MCP; thumb: its metacarpal "
              "joint, the CMC)")
_UNITS = {"mm": 1.0, "m": 1000.0}
# WebXR indices of the middle finger's metacarpal and proximal joints.
_MIDDLE_METACARPAL, _MIDDLE_PROXIMAL = 10, 11


def webxr_to_openxr(joints) -> np.ndarray:
    """(..., 25, 3) WebXR joints -> (..., 26, 3) OpenXR joints: the palm (midpoint of the middle
    metacarpal and proximal joints) inserted first."""
    pts = np.asarray(joints, dtype=np.float64)
    if pts.shape[-2:] != (25, 3):
        raise ValueError(f"joints: expected shape (..., 25, 3), got {pts.shape}")
    palm = 0.5 * (pts[..., _MIDDLE_METACARPAL, :] + pts[..., _MIDDLE_PROXIMAL, :])
    return np.concatenate([palm[..., None, :], pts], axis=-2)


def _points(path, k: int, value) -> np.ndarray:
    try:
        pts = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        pts = None
    if pts is None or pts.ndim != 2 or pts.shape not in ((25, 3), (26, 3)):
        shape = "?" if pts is None else pts.shape
        raise LogFormatError(path, None, f"frame {k}: joints: expected 25 or 26 points [x, y, "
                             f"z], got {str(value)[:60]} (shape {shape})")
    if not (np.abs(pts) <= MAX_COORDINATE).all():     # also no arithmetic on them overflows
        raise LogFormatError(path, None, f"frame {k}: joints: a coordinate is not a finite number "
                             f"within ±{MAX_COORDINATE:g}")
    return webxr_to_openxr(pts) if len(pts) == 25 else pts


def _frame(path, k: int, frame, default_hand: str | None) -> tuple:
    """(joints (26, 3), time in ms or None, hand label or None) of frame k."""
    if isinstance(frame, list):
        return _points(path, k, frame), None, default_hand
    if not isinstance(frame, dict):
        raise LogFormatError(path, None, f"frame {k}: expected an object or a list of joints, "
                             f"got {type(frame).__name__}")
    key = "jointPositions" if "jointPositions" in frame else "joints"
    if key not in frame:
        raise LogFormatError(path, None, f"frame {k}: no 'jointPositions' or 'joints'")
    time = frame.get("time")
    if time is not None and (isinstance(time, bool) or not isinstance(time, (int, float))
                             or not abs(time) <= MAX_TIME * 1000.0):
        raise LogFormatError(path, None, f"frame {k}: 'time': expected a number (ms) within "
                             f"±{MAX_TIME * 1000.0:g}, got {str(time)[:40]}")
    label = frame.get("handedness", default_hand)
    if label in (None, "none", ""):
        label = None
    elif not isinstance(label, str) or label.lower() not in HANDS:
        raise LogFormatError(path, None, f"frame {k}: 'handedness': expected 'left', 'right' or "
                             f"'none', got {str(label)[:40]!r}")
    return _points(path, k, frame[key]), time, label and label.lower()


def _snapshots(stamps: list) -> bool:
    """Whether recorded times (ms, None where a frame has none) are snapshots: their median gap
    between consecutive frames exceeds SNAPSHOT_GAP_S."""
    known = np.array([t for t in stamps if t is not None], dtype=np.float64)
    if len(known) < 2:
        return False
    return float(np.median(np.abs(np.diff(known)))) / 1000.0 > SNAPSHOT_GAP_S


def _import(path, fmt: str, device: str, hand: str | None, split: bool, units: str | None,
            times: str, rate_hz: float | None) -> list[GloveLog]:
    declared = check_hand(hand)
    if times not in ("auto", "recorded", "index"):
        raise ValueError(f"times: expected 'auto', 'recorded' or 'index', got {times!r}")
    if rate_hz is not None and not (isinstance(rate_hz, (int, float)) and np.isfinite(rate_hz)
                                    and rate_hz > 0):
        raise ValueError(f"rate_hz: expected a number > 0, got {rate_hz!r}")
    value = load_json(path)
    default_hand = None
    frames = value
    if isinstance(value, dict):
        frames = value.get("frames")
        units = units or value.get("units")
        default_hand = value.get("handedness")
    if not isinstance(frames, list) or not frames:
        raise LogFormatError(path, None, "expected a non-empty list of frames (or an object with "
                             "a 'frames' list)")
    units = units or "mm"
    if not isinstance(units, str) or units not in _UNITS:
        raise LogFormatError(path, None, f"units: expected 'mm' or 'm', got {str(units)[:20]!r}")
    parsed = [_frame(path, k, frame, default_hand) for k, frame in enumerate(frames)]
    joints = np.array([p[0] for p in parsed]) * _UNITS[units]
    stamps = [p[1] for p in parsed]
    if times == "auto" and _snapshots(stamps):
        rate = POSE_RATE_HZ if rate_hz is None else float(rate_hz)
        seconds = np.arange(len(parsed)) / rate
        clock = (f"frame index / {rate:g} Hz (snapshots: the recorded times are over "
                 f"{SNAPSHOT_GAP_S:g} s apart)")
    elif times == "index" or all(t is None for t in stamps):
        rate = INDEX_RATE_HZ if rate_hz is None else float(rate_hz)
        seconds = np.arange(len(parsed)) / rate
        clock = f"frame index / {rate:g} Hz"
    else:
        missing = [k for k, t in enumerate(stamps) if t is None]
        if missing:
            raise LogFormatError(path, None, f"frame {missing[0]}: no 'time' (other frames have "
                                 "one; import with times='index' to number them)")
        seconds = np.array(stamps, dtype=np.float64) / 1000.0
        clock = "recorded 'time' (ms) / 1000"
    logs = []
    for label, rows in label_groups([p[2] for p in parsed], joints, "openxr26"):
        logs += hand_logs(path, fmt=fmt, device=device, layout="openxr26", times=seconds[rows],
                          joints=joints[rows], frames=rows, hand=declared, data_hand=label,
                          wrist=WRIST_LINE, split=split, extra={"times_from": clock})
    return order_logs(logs)


def import_webxr(path: str | os.PathLike, *, hand: str | None = None, split: bool = True,
                 units: str | None = None, times: str = "auto", rate_hz: float | None = None
                 ) -> list[GloveLog]:
    """Reads WebXR hand joints (25 a frame, or 26 in OpenXR order) into openxr26 joints logs, one
    per hand and take, left first. units: "mm" (default) or "m"; times: "auto" (default), "recorded"
    (each frame's "time", ms) or "index" (frame k at k / rate_hz s). See the module docstring."""
    return _import(path, "webxr", "WebXR hand tracking", hand, split, units, times, rate_hz)


def import_openxr(path: str | os.PathLike, *, hand: str | None = None, split: bool = True,
                  units: str | None = None, times: str = "auto", rate_hz: float | None = None
                  ) -> list[GloveLog]:
    """As import_webxr, for OpenXR (XR_EXT_hand_tracking) recordings of 26 joints a frame (25
    are taken too, and get the palm inserted)."""
    return _import(path, "openxr", "OpenXR hand tracking", hand, split, units, times, rate_hz)
