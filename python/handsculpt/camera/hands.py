"""Left and right for the camera source: one convention, checked against the hand's geometry.

The convention: a hand is named as the person would name it. MediaPipe Tasks' label ("Left",
"Right") names the hand as it appears in the image it is given; checked on the eight shared photos
(as taken, not mirrored): the label matched the chirality of the world landmarks' geometry
(`handsculpt.handedness.chirality`, finger curl) on all eight. (The legacy solution API labelled
as if every image were mirrored, which is why the two APIs disagreed; `logs.mediapipe` reads
files from either and keeps its own `mirrored` option.)

`mirrored`: whether the frames are mirror images of the scene (a camera or driver set to flip its
picture, a selfie video saved as shown). OpenCV reads what the sensor sees, so for a camera
`mirrored=False` is right unless its driver flips; then the person's hand is the other one, and
the landmarks are flipped back (x -> -x in the camera frame) so that their geometry is that
hand's. Where the geometry decides (fingers curled enough, see `handedness.MIN_CURL`) and
disagrees with the label, the geometry wins (it is what sets the palm side of the deformation),
and the frame is counted; a flat hand keeps the label. No check catches MediaPipe turning a hand
into its mirror image, label and landmarks together: it did so on one shared photo (3 of 5
frames in VIDEO mode); following one hand (`--hand`) keeps such frames out.
"""

from __future__ import annotations

import numpy as np

from ..handedness import chirality
from ..joint_layouts import joints_to_grid

__all__ = ["OTHER", "hand_from_label", "unmirror"]

OTHER = {"left": "right", "right": "left"}


def unmirror(points: np.ndarray, mirrored: bool) -> np.ndarray:
    """Camera-frame points of a hand seen in mirrored frames, flipped back (x -> -x)."""
    return points * np.array([-1.0, 1.0, 1.0]) if mirrored else points


def hand_from_label(label: str, points: np.ndarray, mirrored: bool) -> tuple[str, bool]:
    """(hand "left"/"right", agreed) of one detection: MediaPipe's `label` under the convention,
    and `points` (21, 3), already unmirrored; agreed is False where the geometry decided the
    other hand (the hand returned is then the geometry's)."""
    named = str(label).strip().lower()
    if named not in OTHER:
        raise ValueError(f"handedness label: expected 'Left' or 'Right', got {label!r}")
    if mirrored:
        named = OTHER[named]
    geometry = str(chirality(joints_to_grid(points, "mediapipe21")))
    if geometry and geometry != named:
        return geometry, False
    return named, True
