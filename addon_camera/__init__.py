"""HandSculpt Camera: the packages and the hand model of HandSculpt's Camera source.

An optional second extension beside HandSculpt (scripts/build-extension builds both zips): it has
no operators or panels of its own. Its wheels (MediaPipe, a headless OpenCV, what MediaPipe's
Tasks API imports) go where Blender puts every extension's wheels, on the sys.path that the
HandSculpt add-on passes to the tracker process; `MODEL` is the hand landmarker model beside this
file (Apache-2.0, its notice beside it), which the add-on hands to the tracker as
HANDSCULPT_HAND_MODEL. Kept apart because it is about a hundred times the size of HandSculpt
itself, and glove users need none of it.
"""

from __future__ import annotations

import os

# The hand landmarker model (MediaPipe's palm detector and hand landmark model, bundled).
MODEL = os.path.join(os.path.dirname(os.path.abspath(__file__)), "hand_landmarker.task")


def register():
    pass


def unregister():
    pass
