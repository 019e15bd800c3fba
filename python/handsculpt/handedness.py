"""Chirality of a hand from its joints: is a (5, 5, 3) hand grid a left or a right hand?

A hand and its mirror image have the same joint distances, so the joints alone decide chirality
only through a cue that says which side of the hand is the palm. Two cues are used:

1. A device's palm normal (Leap Motion's `palmNormal`, out of the palm), where the data has one:
   the grid's own normal S_u x S_v points out of the back of a right hand and out of the palm of a
   left one (`handsculpt.hand`, `HandModel.palm_sign`), so its sign against the device's normal
   gives the hand. Undetermined only where the two are nearly perpendicular (|cos| < MIN_NORMAL_DOT).
2. Otherwise, finger curl: the PIP and DIP joints bend only towards the palm (they cannot
   hyperextend by more than a few degrees; the MCP can, so it is not used: a "flare" pose bends
   it backwards by 20 degrees). The bend axis of a joint, cross(bone before, bone after), lies
   along -u for a right hand and +u for a left one whatever the hand's pose (a fist included),
   so the mean over the four fingers of sin(PIP bend) + sin(DIP bend), signed along u, is
   negative for a right hand and positive for a left one (`finger_curl`; the thumb is not used:
   its side is what u already assumes). A flat hand (|curl| < MIN_CURL) is undetermined, and so
   is a grid whose knuckles coincide.

The grid axes: u runs across the knuckles from the index to the little finger (grid rows 1 -> 4,
columns 0-1), v from the palm towards the fingers (mean of column 1 - column 0 over the four
fingers). With rows ordered thumb to little these are the core's S_u and S_v up to length, so
n = u x v has the sign of the core's S_u x S_v (`hand_normal`).

Pure geometry on arrays, vectorised over frames; imports nothing of handsculpt. The warning about
a declared hand that disagrees is in `handsculpt.logs.importers.handedness_check`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MIN_CURL", "MIN_NORMAL_DOT", "chirality", "finger_curl", "hand_normal", "palm_normal"]

# Finger curl (mean of sin PIP + sin DIP) below which a hand counts as flat: 0.3 is about 17
# degrees of bend per finger; the flat and splayed poses of the shared WebXR data reach 0.15 (a
# slight PIP hyperextension plus tracking noise), the hand model's cup 0.8, its pinch 0.69.
MIN_CURL = 0.3
# A device palm normal closer than this (cosine) to the palm plane says nothing about chirality.
MIN_NORMAL_DOT = 0.3
# Axes shorter than this (mm) are degenerate: no palm plane.
_MIN_AXIS_MM = 1e-6


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = norm[..., 0] > _MIN_AXIS_MM
    return np.where(ok[..., None], v / np.where(norm > 0, norm, 1.0), 0.0), ok


def hand_normal(grid) -> tuple[np.ndarray, np.ndarray]:
    """(normal (..., 3), ok (...)): the unit normal n = u x v of (..., 5, 5, 3) grids (module
    docstring), out of the back of a right hand and out of the palm of a left one; `ok` is False
    (and the normal zero) where the palm is degenerate."""
    g = np.asarray(grid, dtype=np.float64)
    if g.shape[-3:] != (5, 5, 3):
        raise ValueError(f"grid: expected shape (..., 5, 5, 3), got {g.shape}")
    u = g[..., 4, :2, :].mean(axis=-2) - g[..., 1, :2, :].mean(axis=-2)
    v = (g[..., 1:, 1, :] - g[..., 1:, 0, :]).mean(axis=-2)
    n, ok = _unit(np.cross(u, v))
    return n, ok


def palm_normal(grid, handedness: str) -> np.ndarray:
    """(..., 3) unit normals out of the palm of (..., 5, 5, 3) grids taken as `handedness` hands:
    HandModel(handedness).palm_sign * n."""
    if handedness not in ("left", "right"):
        raise ValueError(f"handedness: expected 'left' or 'right', got {handedness!r}")
    n, _ = hand_normal(grid)
    return n if handedness == "left" else -n


def finger_curl(grid) -> np.ndarray:
    """(...) the fingers' bend at PIP and DIP about the knuckle axis u (module docstring), the
    mean over the four fingers of sin(bend at PIP) + sin(bend at DIP), signed by the bend axis
    along u: below 0 the fingers curl towards the palm of a right hand, above 0 of a left one."""
    g = np.asarray(grid, dtype=np.float64)
    u, ok = _unit(g[..., 4, :2, :].mean(axis=-2) - g[..., 1, :2, :].mean(axis=-2))
    bones, has = _unit(np.diff(g[..., 1:, 1:, :], axis=-2))        # (..., 4, 3, 3)
    axes = np.cross(bones[..., :-1, :], bones[..., 1:, :]).sum(axis=-2)   # (..., 4, 3)
    bend = np.einsum("...fk,...k->...f", axes, u)
    return np.where(ok & has.all(axis=(-1, -2)), bend.mean(axis=-1), 0.0)


def chirality(grid, device_palm_normal=None) -> np.ndarray:
    """(...) array of "right", "left" or "" (undetermined) per (..., 5, 5, 3) grid.

    device_palm_normal: (..., 3) normals out of the palm from the device (cue 1); without them
    the finger curl decides (cue 2). See the module docstring for when a frame is undetermined.
    """
    g = np.asarray(grid, dtype=np.float64)
    if device_palm_normal is not None:
        n, ok = hand_normal(g)
        device, has = _unit(np.asarray(device_palm_normal, dtype=np.float64))
        if device.shape != n.shape:
            raise ValueError(f"device_palm_normal: expected shape {n.shape}, got {device.shape}")
        score = np.einsum("...k,...k->...", n, device)
        decided = ok & has & (np.abs(score) >= MIN_NORMAL_DOT)
        # n out of the palm means a left hand.
        is_left = score > 0
    else:
        score = finger_curl(g)
        decided = np.abs(score) >= MIN_CURL
        is_left = score > 0
    out = np.where(is_left, "left", "right").astype(object)
    out[~decided] = ""
    return np.asarray(out, dtype="<U5")
