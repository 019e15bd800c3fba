"""One Leap WebSocket protocol-6 frame -> its hands' joints (mediapipe21, mm, the Leap frame):
the one per-frame reading that the Leap importer (`logs.importers.leap`, a recording's frames)
and the live client (`devices.leap_ws`, the service's frames) share, so both place every joint
and refuse every bad value alike.

A frame: ``timestamp`` (µs), ``hands`` and ``pointables``. Per hand: ``id``, ``type``
("left"/"right"), ``palmNormal`` (out of the palm), ``direction`` (palm to fingers), mm in the
Leap frame (y up, +z towards the user). Per finger (a pointable with that ``handId``, ``type``
0..4 thumb..little): ``mcpPosition``, ``pipPosition``, ``dipPosition``, ``tipPosition``; for the
thumb the first is its CMC joint. Each finger's four points are mediapipe21's (CMC, MCP, IP, tip
for the thumb) as they are.

Leap gives no wrist: where a hand has ``wristPosition`` it is used, otherwise the wrist is
estimated behind the middle finger's knuckle, against the palm `direction` d, by the hand model's
proportion of the middle metacarpal to the middle finger (`hand.BONES_MM`: 64.6 mm to 93.4 mm,
0.69) times the frame's own middle finger length L (knuckle to tip along its joints): wrist =
mcp_middle - 0.69 L d. Leap's palmPosition is not used for it: it lies about 18 mm behind the
knuckles, far from the middle of the metacarpals (taking it as the palm centre put the wrist
35 mm from the knuckles on the shared recordings).

A frame with two hands of one type keeps the first. A bad value is a `LeapFrameError` saying what
was wrong and where in the frame; the importer adds the file and the frame's number, the live
client counts the frame and goes on. Imports only the hand model's proportions, the hand ids and
the coordinate limit, so both floors above can use it.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from .hand import BONES_MM, FINGERTIP_TISSUE_MM
from .hands import HANDS
from .rotations import MAX_COORDINATE

__all__ = ["LeapFrameError", "LeapHand", "METACARPAL_RATIO", "WRIST_LINE", "estimate_wrist",
           "frame_hands", "hand_name", "number_field", "place_wrists"]

# The hand model's middle metacarpal over its middle finger, knuckle to tip (0.692).
_MIDDLE = BONES_MM["middle"]
METACARPAL_RATIO = _MIDDLE[0] / (sum(_MIDDLE[1:]) + FINGERTIP_TISSUE_MM)
WRIST_LINE = ("Leap gives no wrist: estimated behind the middle knuckle against the palm "
              "direction, 0.69 x the middle finger's knuckle-to-tip length (the hand model's "
              "metacarpal proportion); a hand's wristPosition is used where given; column 0 2/3 "
              "of the way from it to each finger's mcpPosition (thumb: CMC)")
_JOINTS = ("mcpPosition", "pipPosition", "dipPosition", "tipPosition")


class LeapFrameError(ValueError):
    """A frame that breaks the protocol: the reason, naming the hand, finger and field (not the
    file or the frame's number: the caller knows those)."""


@dataclasses.dataclass(frozen=True)
class LeapHand:
    """One hand of one frame, as read."""

    id: object                  # the Leap hand id (kept while Leap tracks the hand)
    type: str                   # "left" or "right", Leap's label
    joints: np.ndarray          # (21, 3) mediapipe21 mm; row 0 NaN until `place_wrists`
    palm_normal: list           # (3,) out of the palm: the chirality cue that checks `type`
    direction: list             # (3,) palm to fingers


def hand_name(hid, finger: int | None = None) -> str:
    """The object an error names: "hand 3" or "hand 3 finger 1" (made only for an error: a
    valid frame's 20-odd fields cost no text)."""
    return f"hand {hid}" if finger is None else f"hand {hid} finger {finger}"


def number_field(obj, name: str, count: int, what: str | Callable[[], str]) -> list[float]:
    """obj[name], which must be a list of `count` finite numbers within ±MAX_COORDINATE (so that
    no arithmetic on them overflows), else a LeapFrameError naming `what` (the object: "hand 3
    finger 1"; or a function making it, called only for the error) and the field."""
    value = obj.get(name) if isinstance(obj, dict) else None
    ok = isinstance(value, list) and len(value) == count and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and abs(x) <= MAX_COORDINATE
        for x in value)
    if not ok:
        if callable(what):
            what = what()
        raise LeapFrameError(f"{what}: {name!r}: expected {count} finite numbers within "
                             f"±{MAX_COORDINATE:g}, got {str(value)[:60]}")
    return value


def estimate_wrist(direction, middle_finger) -> np.ndarray:
    """(n, 3) wrists from palm directions (n, 3) and the middle finger's mcp, pip, dip, tip
    (n, 4, 3), as the module docstring says."""
    d = np.asarray(direction, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):    # a zero direction: NaN, refused later
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    finger = np.asarray(middle_finger, np.float64)
    length = np.linalg.norm(np.diff(finger, axis=1), axis=-1).sum(axis=1)
    return finger[:, 0] - (METACARPAL_RATIO * length)[:, None] * d


def place_wrists(joints: np.ndarray, direction) -> np.ndarray:
    """Fills in place the wrists (row 0) left NaN in (n, 21, 3) joints, from their (n, 3) palm
    directions; returns joints. A zero direction leaves a NaN wrist for the caller's finite
    check to refuse."""
    estimate = np.isnan(joints[:, 0, 0])
    if estimate.any():
        joints[estimate, 0] = estimate_wrist(np.asarray(direction)[estimate],
                                             joints[estimate][:, 9:13])
    return joints


def _hand(hand: dict, pointables, where: Callable) -> LeapHand:
    """One hand of a frame, its wrist NaN when it is to be estimated."""
    def field(obj, name, finger=None):
        return number_field(obj, name, 3, lambda: where(hid, finger))

    hid = hand.get("id")
    if not isinstance(pointables, list):
        raise LeapFrameError(f"'pointables': expected a list, got {str(pointables)[:40]}")
    fingers = {}
    for p in pointables:
        if isinstance(p, dict) and p.get("handId") == hid and not p.get("tool", False):
            kind = p.get("type")
            if isinstance(kind, int) and not isinstance(kind, bool):
                fingers.setdefault(kind, p)
    joints = np.full((21, 3), np.nan)
    for f in range(5):
        if f not in fingers:
            raise LeapFrameError(f"hand {hid}: no finger of type {f} among the pointables")
        for j, name in enumerate(_JOINTS):
            joints[1 + 4 * f + j] = field(fingers[f], name, f)
    if "wristPosition" in hand:
        joints[0] = field(hand, "wristPosition")
    return LeapHand(hid, hand["type"], joints, field(hand, "palmNormal"),
                    field(hand, "direction"))


def frame_hands(frame, *, where: Callable = hand_name) -> tuple[object, list[LeapHand]]:
    """(timestamp µs, hands) of one frame, the wrists NaN where `place_wrists` is to estimate
    them. A frame without hands is (its timestamp unchecked, []). where: makes the name an error
    gives a hand or finger (called only for an error; `hand_name` unless told)."""
    if not isinstance(frame, dict):
        raise LeapFrameError(f"expected a JSON object, got {type(frame).__name__} (packed "
                             "playback frames are not read)")
    hands = frame.get("hands") or []
    if not isinstance(hands, list) or not hands:
        return frame.get("timestamp"), []
    stamp = frame.get("timestamp")
    if isinstance(stamp, bool) or not isinstance(stamp, (int, float)):
        raise LeapFrameError(f"'timestamp': expected a number (µs), got {str(stamp)[:40]}")
    seen = set()
    out = []
    for h in hands:
        kind = h.get("type") if isinstance(h, dict) else None
        if kind not in HANDS:
            raise LeapFrameError(f"hand 'type': expected 'left' or 'right', got "
                                 f"{str(kind)[:40]!r}")
        if kind in seen:
            continue
        seen.add(kind)
        out.append(_hand(h, frame.get("pointables") or [], where))
    return stamp, out
