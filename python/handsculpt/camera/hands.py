"""Left and right for the camera source: one convention, checked against the hand's geometry.

The convention: a hand is named as the person would name it. MediaPipe Tasks' label ("Left",
"Right") names the hand as it appears in the image it is given; checked on the eight shared photos
(as taken, not mirrored): the label matched the chirality of the world landmarks' geometry
(`handsculpt.handedness.chirality`, finger curl) on all eight. (The legacy solution API labelled
as if every image were mirrored, which is why the two APIs disagreed; `logs.importers.mediapipe` reads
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

Two hands: MediaPipe looks for two, and each detection is named as above. When two detections
of one frame come out as the same hand (`resolve`), the one whose shape decided that hand is
kept, the other dropped (counted: the tracker's status says so): a shape that decides is the
stronger evidence (it is what the deformation's palm side rests on), a label on a flat hand the
weaker. Between two equal in that, the one whose label agreed wins, then MediaPipe's order (best
first). The dropped one is not renamed the other hand: nothing but its label and a shape that
contradicts that says it is, and a hand in the wrong channel deforms the wrong way.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ..handedness import chirality
from ..hands import HANDS
from ..joint_layouts import joints_to_grid

__all__ = ["OTHER", "Call", "hand_from_label", "judge", "resolve", "unmirror"]

OTHER = {"left": "right", "right": "left"}


def unmirror(points: np.ndarray, mirrored: bool) -> np.ndarray:
    """Camera-frame points of a hand seen in mirrored frames, flipped back (x -> -x)."""
    return points * np.array([-1.0, 1.0, 1.0]) if mirrored else points


@dataclasses.dataclass(frozen=True)
class Call:
    """How one detection was named: `hand` "left"/"right"; `agreed`: the label and the shape
    agree (or the shape did not decide); `shape`: the shape decided (it says `hand`); `index`:
    the detection's place in MediaPipe's list (best first)."""

    hand: str
    agreed: bool
    shape: bool
    index: int = 0


def judge(label: str, points: np.ndarray, mirrored: bool, index: int = 0) -> Call:
    """The Call of one detection: MediaPipe's `label` under the convention, and `points`
    (21, 3), already unmirrored; where the shape decides the other hand, the shape's."""
    named = str(label).strip().lower()
    if named not in OTHER:
        raise ValueError(f"handedness label: expected 'Left' or 'Right', got {label!r}")
    if mirrored:
        named = OTHER[named]
    geometry = str(chirality(joints_to_grid(points, "mediapipe21")))
    if geometry:
        return Call(geometry, geometry == named, True, index)
    return Call(named, True, False, index)


def hand_from_label(label: str, points: np.ndarray, mirrored: bool) -> tuple[str, bool]:
    """(hand "left"/"right", agreed) of one detection (`judge` without the rest): agreed is
    False where the geometry decided the other hand (the hand returned is then the geometry's)."""
    call = judge(label, points, mirrored)
    return call.hand, call.agreed


def resolve(calls: Sequence[Call]) -> tuple[dict[str, Call], list[Call]]:
    """({hand: the Call kept}, [the Calls dropped]): one detection per hand, the others that
    claimed a hand already claimed dropped (the module docstring says which one stays)."""
    kept: dict[str, Call] = {}
    dropped: list[Call] = []
    for call in sorted(calls, key=lambda c: (not c.shape, not c.agreed, c.index)):
        if call.hand in kept:
            dropped.append(call)
        else:
            kept[call.hand] = call
    return ({hand: kept[hand] for hand in HANDS if hand in kept},
            sorted(dropped, key=lambda c: c.index))
