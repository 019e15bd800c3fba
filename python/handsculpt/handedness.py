"""Chirality of a hand from its joints: is a (5, 5, 3) hand grid a left or a right hand?

A hand and its mirror image have the same joint distances, so the joints alone decide chirality
only through a cue that says which side of the hand is the palm. Two cues are used:

1. A device's palm normal (Leap Motion's `palmNormal`, out of the palm), where the data has one:
   the grid's own normal S_u x S_v points out of the back of a right hand and out of the palm of a
   left one (`handsculpt.hand`, `HandModel.palm_sign`), so its sign against the device's normal
   gives the hand. Undetermined only where the two are nearly perpendicular (|cos| < MIN_NORMAL_DOT).
2. Otherwise, finger curl: fingers bend towards the palm, never far the other way. The mean,
   over the four fingers, of the knuckle-to-tip direction's component along S_u x S_v is negative
   for a curled right hand and positive for a curled left hand (the thumb is not used: its side
   is what u already assumes). A flat hand (mean |component| < MIN_CURL) is undetermined, and so
   is a grid whose palm is degenerate (knuckles on a line with the wrist).

The grid axes: u runs across the knuckles from the index to the little finger (grid rows 1 -> 4,
columns 0-1), v from the palm towards the fingers (mean of column 1 - column 0 over the four
fingers). With rows ordered thumb to little these are the core's S_u and S_v up to length, so
n = u x v has the sign of the core's S_u x S_v (`hand_normal`).

Pure geometry on arrays, vectorised over frames; imports nothing of handsculpt. The warning about
a declared hand that disagrees is in `handsculpt.logs.handedness_check`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MIN_CURL", "MIN_NORMAL_DOT", "chirality", "finger_curl", "hand_normal", "palm_normal"]

# Mean finger-curl component (cosine) below which a hand counts as flat: 0.15 is about 9 degrees of
# the knuckle-to-tip direction out of the palm plane, above tracking noise on a flat hand (flat
# poses of the shared WebXR data reach about 0.1) and below any grip or fist (0.5 and more).
MIN_CURL = 0.15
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
    """(...) mean over the four fingers of the knuckle-to-tip unit direction along n (module
    docstring): below 0 curled towards the palm of a right hand, above 0 of a left one."""
    g = np.asarray(grid, dtype=np.float64)
    n, ok = hand_normal(g)
    direction, has = _unit(g[..., 1:, 4, :] - g[..., 1:, 1, :])
    along = np.einsum("...fk,...k->...f", direction, n)
    curl = np.where(has, along, 0.0).sum(axis=-1) / np.maximum(has.sum(axis=-1), 1)
    return np.where(ok, curl, 0.0)


def chirality(grid, device_palm_normal=None) -> np.ndarray:
    """(...) array of "right", "left" or "" (undetermined) per (..., 5, 5, 3) grid.

    device_palm_normal: (..., 3) normals out of the palm from the device (cue 1); without them
    the finger curl decides (cue 2). See the module docstring for when a frame is undetermined.
    """
    g = np.asarray(grid, dtype=np.float64)
    n, ok = hand_normal(g)
    if device_palm_normal is not None:
        device, has = _unit(np.asarray(device_palm_normal, dtype=np.float64))
        if device.shape != n.shape:
            raise ValueError(f"device_palm_normal: expected shape {n.shape}, got {device.shape}")
        score = np.einsum("...k,...k->...", n, device)
        decided = ok & has & (np.abs(score) >= MIN_NORMAL_DOT)
        # n out of the palm means a left hand.
        is_left = score > 0
    else:
        score = finger_curl(g)
        decided = ok & (np.abs(score) >= MIN_CURL)
        is_left = score > 0
    out = np.where(is_left, "left", "right").astype(object)
    out[~decided] = ""
    return np.asarray(out, dtype="<U5")
