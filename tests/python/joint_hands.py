"""Known hands for the joint importers' tests: the hand model's joints in the MediaPipe, WebXR and
Leap Motion shapes, and rotations, so that each importer's result can be compared with the hand
that went in."""

from __future__ import annotations

import math

import numpy as np

from handsculpt.hand import HandModel, gesture_angles

FINGERS = range(5)


def model_grid(handedness: str = "right", gesture: str = "grasp") -> np.ndarray:
    """(5, 5, 3) grid of the average hand in the hand frame (mm)."""
    return HandModel(handedness).grid(gesture_angles(gesture))


def joints21(handedness: str = "right", gesture: str = "grasp") -> np.ndarray:
    """(21, 3) MediaPipe-order joints of the model hand: the wrist at the origin, then each
    finger's grid columns 1-4; joints_to_grid gives the model's grid back."""
    grid = model_grid(handedness, gesture)
    return np.concatenate([np.zeros((1, 3)), grid[:, 1:].reshape(20, 3)])


def webxr25(j21: np.ndarray) -> np.ndarray:
    """(25, 3) WebXR joints from MediaPipe-order ones: each finger's metacarpal joint (not in
    MediaPipe) a third of the way from the wrist to its knuckle."""
    out = [j21[0]]
    for f in FINGERS:
        chain = j21[1 + 4 * f:5 + 4 * f]
        if f > 0:
            out.append(j21[0] + (chain[0] - j21[0]) / 3.0)
        out.extend(chain)
    return np.array(out)


def rotation(axis, degrees: float) -> np.ndarray:
    """3x3 matrix of a rotation by `degrees` about `axis` (Rodrigues' formula)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    a = math.radians(degrees)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * cross + (1 - math.cos(a)) * cross @ cross


def leap_hand(j21: np.ndarray, r: np.ndarray, offset, hand_id: int, kind: str) -> tuple:
    """(hand, pointables) of a Leap frame for model joints j21 (hand frame) rotated by r and
    moved by offset: the direction is the hand frame's +y, the palm normal its palm side (+z for
    a right hand, whose x is radial, and for the mirrored left one as well)."""
    pts = j21 @ r.T + offset
    direction, normal = r @ [0.0, 1.0, 0.0], r @ [0.0, 0.0, 1.0]
    hand = {"id": hand_id, "type": kind, "palmPosition": list(pts[9] - 20 * direction),
            "palmNormal": list(normal), "direction": list(direction)}
    names = ("mcpPosition", "pipPosition", "dipPosition", "tipPosition")
    pointables = [{"handId": hand_id, "id": 10 * hand_id + f, "type": f, "tool": False,
                   **{name: list(pts[1 + 4 * f + j]) for j, name in enumerate(names)}}
                  for f in FINGERS]
    return hand, pointables
