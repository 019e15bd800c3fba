"""Leap Motion playback recordings (leapjs-playback, `.json` or `.json.lz`) -> joints logs.

The file: a JSON object ``{"metadata": {...}, "frames": [...]}`` (a bare list of frames is taken
too), either as it is or as LZString `compressToBase64` text (`.json.lz`; recognised by its
content, not its name). Each frame is a WebSocket protocol 6 frame: ``timestamp`` (µs),
``hands`` and ``pointables``. Per hand: ``id``, ``type`` ("left"/"right"), ``palmPosition``,
``palmNormal`` (out of the palm), ``direction`` (palm to fingers), mm in the Leap frame (y up,
+z towards the user). Per finger (a pointable with that ``handId``, ``type`` 0..4 thumb..little):
``mcpPosition``, ``pipPosition``, ``dipPosition``, ``tipPosition``; for the thumb the first is its
CMC joint. Packed frames (arrays with a ``packingStructure``, later playback formats) are refused.

The per-frame reading (the mapping onto mediapipe21, the estimated wrist, the checks of every
value) is `handsculpt.leap_frames`, shared with the live client (`devices.leap_ws`).

One log per hand type (ids change when Leap loses a hand; the type stays), each split into takes.
Frames without a hand are skipped and counted in each header's ``frames_without_hand``; a frame
with two hands of one type keeps the first. The hand's ``palmNormal`` is the chirality cue that
checks the ``type`` label (or the declared hand).
"""

from __future__ import annotations

import os

import numpy as np

from ...leap_frames import METACARPAL_RATIO, WRIST_LINE, LeapFrameError, estimate_wrist
from ...leap_frames import frame_hands, place_wrists
from ...leap_frames import hand_name as _where  # looked up per call: a test counts its calls
from ..format import GloveLog, LogFormatError, open_regular
from .joints_import import HANDS, check_hand, hand_logs, load_json, order_logs
from .lzstring import LZStringError, decompress_from_base64

__all__ = ["METACARPAL_RATIO", "WRIST_LINE", "estimate_wrist", "import_leap", "read_leap_json"]


def read_leap_json(path) -> object:
    """The JSON value of a Leap playback file, plain or LZString base64 (by its content)."""
    with open_regular(path) as handle:       # a FIFO or a device: refused, never read
        data = handle.read()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LogFormatError(path, None, f"not UTF-8 text (byte {exc.start})") from None
    stripped = text.lstrip()
    if stripped[:1] not in ("{", "["):
        try:
            text = decompress_from_base64(stripped)
        except LZStringError as exc:
            raise LogFormatError(path, None, f"neither JSON nor LZString base64: {exc}") from None
    return load_json(path, text)


def _frames(path, value) -> list:
    frames = value.get("frames") if isinstance(value, dict) else value
    if not isinstance(frames, list):
        raise LogFormatError(path, None, "expected a JSON object with a 'frames' list (or a list "
                             "of frames)")
    return frames


def import_leap(path: str | os.PathLike, *, hand: str | None = None, split: bool = True
                ) -> list[GloveLog]:
    """Reads a Leap Motion playback recording into joints logs (mediapipe21, mm), one per hand
    type and take, left first. hand: None takes each hand's Leap ``type``; "left"/"right"
    declares every hand in the file that hand (checked against its palm normal). See the module
    docstring for the format, the wrist and the takes."""
    declared = check_hand(hand)
    frames = _frames(path, read_leap_json(path))
    rows: dict[str, list] = {name: [] for name in HANDS}
    without = 0
    for k, frame in enumerate(frames):
        try:
            stamp, hands = frame_hands(frame, where=_where)
        except LeapFrameError as exc:
            raise LogFormatError(path, None, f"frame {k}: {exc}") from None
        if not hands:
            without += 1
            continue
        for found in hands:
            rows[found.type].append((k, stamp / 1e6, found.joints, found.palm_normal,
                                     found.direction))
    logs = []
    for kind, hand_rows in rows.items():
        if not hand_rows:
            continue
        numbers = np.array([r[0] for r in hand_rows])
        times = np.array([r[1] for r in hand_rows])
        joints = np.array([r[2] for r in hand_rows])
        normal, direction = (np.array([r[i] for r in hand_rows]) for i in (3, 4))
        place_wrists(joints, direction)
        logs += hand_logs(path, fmt="leap", device="Leap Motion", layout="mediapipe21",
                          times=times, joints=joints, frames=numbers, hand=declared,
                          data_hand=kind, wrist=WRIST_LINE, split=split,
                          device_palm_normal=normal,
                          extra={"frames_without_hand": without})
    if not logs:
        raise LogFormatError(path, None, f"no frame with a hand (of {len(frames)} frames)")
    return order_logs(logs)
