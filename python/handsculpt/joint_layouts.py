"""Joint layouts of hand trackers and their mapping onto HandSculpt's (5, 5, 3) hand grid: what
the network trackers (devices.osc), the joints logs and their importers share. Below the logs and
the devices; imports nothing of handsculpt.

The grid's rows are thumb, index, middle, ring, little; its columns run palm to fingertip:
column 0 is the point 2/3 of the way from the wrist to the finger's base joint, then the base joint
(the knuckle/MCP; for the thumb the CMC), then the next two joints (PIP, DIP; for the thumb MCP,
IP), then the tip.

- mediapipe21: 0 wrist; thumb 1 CMC, 2 MCP, 3 IP, 4 tip; index 5 MCP, 6 PIP, 7 DIP, 8 tip;
  middle 9-12; ring 13-16; little 17-20. Each finger's four points are the grid's columns 1-4.
- openxr26 (XR_EXT_hand_tracking order): 0 palm, 1 wrist; thumb 2 metacarpal, 3 proximal, 4 distal,
  5 tip; index 6 metacarpal, 7 proximal, 8 intermediate, 9 distal, 10 tip; middle 11-15;
  ring 16-20; little 21-25. An OpenXR joint sits at the proximal end of its bone, so a finger's
  base joint (MCP) is its PROXIMAL joint and columns 1-4 are proximal, intermediate, distal, tip.
  The thumb has no intermediate joint, and needs none: its THUMB_METACARPAL joint is the CMC, so
  its columns 1-4 are metacarpal (CMC), proximal (MCP), distal (IP), tip, exactly as MediaPipe's
  thumb. The palm joint and the four finger metacarpal joints (near the wrist) are not used.
- grid5x5: the 25 grid points row by row, used as they are.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["GRID_SHAPE", "LAYOUT_JOINTS", "PALM_FRACTION", "check_layout", "joints_to_grid"]

# Number of joints in each layout.
LAYOUT_JOINTS = {"mediapipe21": 21, "openxr26": 26, "grid5x5": 25}

# Column 0 of a grid row lies this far along the segment from the wrist to the finger's base joint.
PALM_FRACTION = 2.0 / 3.0
GRID_SHAPE = (5, 5, 3)

# Per layout: the wrist index and, per finger (thumb..little), the joints of grid columns 1-4.
_MEDIAPIPE_WRIST = 0
_MEDIAPIPE_CHAINS = ((1, 2, 3, 4), (5, 6, 7, 8), (9, 10, 11, 12), (13, 14, 15, 16),
                     (17, 18, 19, 20))
_OPENXR_WRIST = 1
_OPENXR_CHAINS = ((2, 3, 4, 5), (7, 8, 9, 10), (12, 13, 14, 15), (17, 18, 19, 20), (22, 23, 24, 25))
_CHAINS = {
    "mediapipe21": (_MEDIAPIPE_WRIST, np.array(_MEDIAPIPE_CHAINS)),
    "openxr26": (_OPENXR_WRIST, np.array(_OPENXR_CHAINS)),
}


def check_layout(layout: str) -> int:
    try:
        return LAYOUT_JOINTS[layout]
    except (KeyError, TypeError):
        raise ValueError(f"layout: expected one of {sorted(LAYOUT_JOINTS)}, "
                         f"got {layout!r}") from None


def joints_to_grid(joints: Any, layout: str) -> np.ndarray:
    """Maps joints in `layout` onto the (5, 5, 3) hand grid (see the module docstring).

    `joints` is (..., k, 3) with k the layout's joint count (grid5x5 also takes (..., 5, 5, 3));
    leading axes are frames and are kept: (..., k, 3) -> (..., 5, 5, 3), float64.
    """
    count = check_layout(layout)
    pts = np.asarray(joints, dtype=np.float64)
    if layout == "grid5x5" and pts.shape[-3:] == GRID_SHAPE:
        return pts.copy()
    if pts.ndim < 2 or pts.shape[-2:] != (count, 3):
        raise ValueError(f"joints for layout {layout!r}: expected shape (..., {count}, 3), "
                         f"got {pts.shape}")
    if layout == "grid5x5":
        return pts.reshape(pts.shape[:-2] + GRID_SHAPE)
    wrist_index, chains = _CHAINS[layout]
    chain = pts[..., chains, :]                              # (..., 5, 4, 3)
    wrist = pts[..., wrist_index, :][..., None, :]           # (..., 1, 3)
    base = chain[..., 0, :]                                  # (..., 5, 3)
    palm = wrist + PALM_FRACTION * (base - wrist)
    return np.concatenate([palm[..., None, :], chain], axis=-2)
