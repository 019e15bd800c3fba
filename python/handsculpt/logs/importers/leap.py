"""Leap Motion playback recordings (leapjs-playback, `.json` or `.json.lz`) -> joints logs.

The file: a JSON object ``{"metadata": {...}, "frames": [...]}`` (a bare list of frames is taken
too), either as it is or as LZString `compressToBase64` text (`.json.lz`; recognised by its
content, not its name). Each frame is a WebSocket protocol 6 frame: ``timestamp`` (µs),
``hands`` and ``pointables``. Per hand: ``id``, ``type`` ("left"/"right"), ``palmPosition``,
``palmNormal`` (out of the palm), ``direction`` (palm to fingers), mm in the Leap frame (y up,
+z towards the user). Per finger (a pointable with that ``handId``, ``type`` 0..4 thumb..little):
``mcpPosition``, ``pipPosition``, ``dipPosition``, ``tipPosition``; for the thumb the first is its
CMC joint. Packed frames (arrays with a ``packingStructure``, later playback formats) are refused.

Mapping onto mediapipe21: each finger's four points are mcp, pip, dip, tip (MediaPipe's CMC, MCP,
IP, tip for the thumb), in the Leap frame as they are. Leap gives no wrist: where a hand has
``wristPosition`` it is used, otherwise the wrist is estimated behind the middle finger's knuckle,
against the palm `direction` d, by the hand model's proportion of the middle metacarpal to the
middle finger (`hand.BONES_MM`: 64.6 mm to 93.4 mm, 0.69) times the frame's own middle finger
length L (knuckle to tip along its joints): wrist = mcp_middle - 0.69 L d. Leap's palmPosition is
not used for it: it lies about 18 mm behind the knuckles, far from the middle of the metacarpals
(taking it as the palm centre put the wrist 35 mm from the knuckles on the shared recordings).

One log per hand type (ids change when Leap loses a hand; the type stays), each split into takes.
Frames without a hand are skipped and counted in each header's ``frames_without_hand``; a frame
with two hands of one type keeps the first. The hand's ``palmNormal`` is the chirality cue that
checks the ``type`` label (or the declared hand).
"""

from __future__ import annotations

import os

import numpy as np

from ...hand import BONES_MM, FINGERTIP_TISSUE_MM
from ..format import GloveLog, LogFormatError, open_regular
from .joints_import import HANDS, check_hand, hand_logs, load_json, number_list, order_logs
from .lzstring import LZStringError, decompress_from_base64

__all__ = ["METACARPAL_RATIO", "WRIST_LINE", "estimate_wrist", "import_leap", "read_leap_json"]

# The hand model's middle metacarpal over its middle finger, knuckle to tip (0.692).
_MIDDLE = BONES_MM["middle"]
METACARPAL_RATIO = _MIDDLE[0] / (sum(_MIDDLE[1:]) + FINGERTIP_TISSUE_MM)
WRIST_LINE = ("Leap gives no wrist: estimated behind the middle knuckle against the palm "
              "direction, 0.69 x the middle finger's knuckle-to-tip length (the hand model's "
              "metacarpal proportion); a hand's wristPosition is used where given; column 0 2/3 "
              "of the way from it to each finger's mcpPosition (thumb: CMC)")
_JOINTS = ("mcpPosition", "pipPosition", "dipPosition", "tipPosition")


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


def estimate_wrist(direction, middle_finger) -> np.ndarray:
    """(n, 3) wrists from palm directions (n, 3) and the middle finger's mcp, pip, dip, tip
    (n, 4, 3), as the module docstring says."""
    d = np.asarray(direction, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):    # a zero direction: NaN, refused later
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    finger = np.asarray(middle_finger, np.float64)
    length = np.linalg.norm(np.diff(finger, axis=1), axis=-1).sum(axis=1)
    return finger[:, 0] - (METACARPAL_RATIO * length)[:, None] * d


def _frames(path, value) -> list:
    frames = value.get("frames") if isinstance(value, dict) else value
    if not isinstance(frames, list):
        raise LogFormatError(path, None, "expected a JSON object with a 'frames' list (or a list "
                             "of frames)")
    return frames


def _where(hid, finger: int | None = None) -> str:
    """The object an error names: "hand 3" or "hand 3 finger 1" (made only for an error: a
    valid frame's 20-odd fields cost no text)."""
    return f"hand {hid}" if finger is None else f"hand {hid} finger {finger}"


def _hand_frame(path, k: int, hand: dict, pointables: list) -> tuple:
    """(joints (21, 3) with the wrist NaN when it is to be estimated, palm normal, direction)
    of one hand of frame k."""
    def field(obj, name, finger=None):
        return number_list(path, k, obj, name, 3, lambda: _where(hid, finger))

    hid = hand.get("id")
    if not isinstance(pointables, list):
        raise LogFormatError(path, None, f"frame {k}: 'pointables': expected a list, got "
                             f"{str(pointables)[:40]}")
    fingers = {}
    for p in pointables:
        if isinstance(p, dict) and p.get("handId") == hid and not p.get("tool", False):
            kind = p.get("type")
            if isinstance(kind, int) and not isinstance(kind, bool):
                fingers.setdefault(kind, p)
    joints = np.full((21, 3), np.nan)
    for f in range(5):
        if f not in fingers:
            raise LogFormatError(path, None, f"frame {k}: hand {hid}: no finger of type {f} "
                                 "among the pointables")
        for j, name in enumerate(_JOINTS):
            joints[1 + 4 * f + j] = field(fingers[f], name, f)
    if "wristPosition" in hand:
        joints[0] = field(hand, "wristPosition")
    return joints, field(hand, "palmNormal"), field(hand, "direction")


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
        if not isinstance(frame, dict):
            raise LogFormatError(path, None, f"frame {k}: expected a JSON object, got "
                                 f"{type(frame).__name__} (packed playback frames are not read)")
        hands = frame.get("hands") or []
        if not isinstance(hands, list) or not hands:
            without += 1
            continue
        stamp = frame.get("timestamp")
        if isinstance(stamp, bool) or not isinstance(stamp, (int, float)):
            raise LogFormatError(path, None, f"frame {k}: 'timestamp': expected a number (µs), "
                                 f"got {str(stamp)[:40]}")
        seen = set()
        for h in hands:
            kind = h.get("type") if isinstance(h, dict) else None
            if kind not in HANDS:
                raise LogFormatError(path, None, f"frame {k}: hand 'type': expected 'left' or "
                                     f"'right', got {str(kind)[:40]!r}")
            if kind in seen:
                continue
            seen.add(kind)
            rows[kind].append((k, stamp / 1e6, *_hand_frame(path, k, h, frame.get("pointables")
                                                             or [])))
    logs = []
    for kind, hand_rows in rows.items():
        if not hand_rows:
            continue
        numbers = np.array([r[0] for r in hand_rows])
        times = np.array([r[1] for r in hand_rows])
        joints = np.array([r[2] for r in hand_rows])
        normal, direction = (np.array([r[i] for r in hand_rows]) for i in (3, 4))
        estimate = np.isnan(joints[:, 0, 0])
        if estimate.any():
            joints[estimate, 0] = estimate_wrist(direction[estimate], joints[estimate][:, 9:13])
        logs += hand_logs(path, fmt="leap", device="Leap Motion", layout="mediapipe21",
                          times=times, joints=joints, frames=numbers, hand=declared,
                          data_hand=kind, wrist=WRIST_LINE, split=split,
                          device_palm_normal=normal,
                          extra={"frames_without_hand": without})
    if not logs:
        raise LogFormatError(path, None, f"no frame with a hand (of {len(frames)} frames)")
    return order_logs(logs)
