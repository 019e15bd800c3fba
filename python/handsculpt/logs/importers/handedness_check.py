"""The joint importers' handedness check: a hand whose joints' chirality (`handsculpt.handedness`)
disagrees with the handedness it is given (declared by the user or labelled in the data) warns
`HandednessWarning`, naming the file, the first few frames that disagree and their count.

A frame disagrees when its chirality is determined and is the other hand; undetermined frames
(a flat hand without a device palm normal) are neither for nor against. The warning fires when any
frame disagrees: a wrong label on a few frames is as wrong as on all of them, and the count lets
the reader judge tracker noise.
"""

from __future__ import annotations

import warnings

import numpy as np

from ...handedness import chirality
from ..format import LogWarning

__all__ = ["HandednessWarning", "check_handedness", "geometry_handedness"]

# How many disagreeing frame numbers a warning lists.
_FRAMES_SHOWN = 5


class HandednessWarning(LogWarning):
    """A hand's declared or labelled handedness disagrees with its joints' chirality."""


def geometry_handedness(grids, device_palm_normal=None) -> str | None:
    """The hand the majority of the determined frames of (n, 5, 5, 3) grids show, or None when no
    frame is determined or as many are left as right."""
    hands = chirality(grids, device_palm_normal)
    left, right = int((hands == "left").sum()), int((hands == "right").sum())
    if left == right:
        return None
    return "left" if left > right else "right"


def check_handedness(path, grids, handedness: str, frames, *, source: str,
                     device_palm_normal=None, numbered: str = "frame",
                     stacklevel: int = 3) -> int:
    """Warns HandednessWarning when frames of (n, 5, 5, 3) `grids` show the other hand than
    `handedness`. frames: (n,) the frames' numbers in the file, as the warning names them
    (numbered "frame", or "line" for the lines of a text file);
    source: what `handedness` came from ("declared", "data"), said in the warning. Returns the
    number of disagreeing frames."""
    hands = chirality(grids, device_palm_normal)
    other = "left" if handedness == "right" else "right"
    wrong = np.flatnonzero(hands == other)
    if len(wrong):
        frames = np.asarray(frames)
        shown = ", ".join(str(int(f)) for f in frames[wrong[:_FRAMES_SHOWN]])
        more = ", ..." if len(wrong) > _FRAMES_SHOWN else ""
        decided = int((hands != "").sum())
        cue = "the device's palm normal" if device_palm_normal is not None else "finger curl"
        given = "declared" if source == "declared" else "labelled"
        warnings.warn(f"{path}: hand {given} {handedness}, but the joints of {len(wrong)} of "
                      f"{decided} {numbered}s with a clear chirality ({cue}) are a {other} hand: "
                      f"{numbered}s {shown}{more}", HandednessWarning, stacklevel=stacklevel)
    return len(wrong)
