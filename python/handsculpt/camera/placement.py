"""Placing MediaPipe's hand in camera space with a pinhole camera.

MediaPipe gives two sets of 21 landmarks per hand: image landmarks (x, y as fractions of the
image's width and height; their z is only a relative depth) and world landmarks (metres, the
hand's own shape, centred on the hand, axes those of the camera: x right, y down, z away from the
camera). The world landmarks are hand-centred, so on their own a hand moving towards the camera
would not move. `place_hand` finds the translation T that puts the world landmarks W_i in front
of a pinhole camera so that their projections fall on the image landmarks (u_i, v_i):

    f (X_i + T_x) = (u_i - c_x) (Z_i + T_z),    f (Y_i + T_y) = (v_i - c_y) (Z_i + T_z)

42 equations linear in T (3 unknowns), solved in the least-squares sense (each divided by f, so
the residual is the image error times the depth). The rotation is not solved for: MediaPipe's
world landmarks are already turned like the camera (checked on the shared photos: the image
landmarks are the projection of the placed world landmarks within a few percent of the hand's
size, tests/python/test_camera_tracker.py).

The hand's size: MediaPipe's world scale is its own guess and jumps from frame to frame (the sum
of its finger lengths ran from 0.7 to 1.1 of one another over the shared photos), and depth is
proportional to it. So the world landmarks are first scaled so that the sum of their 15 finger
bones (knuckle to tip along each finger, the thumb from its CMC: rigid bones, so the sum does not
change with the pose) is the hand model's (`hand.HandModel`, `size` 1 = the average adult,
442 mm); the shape, the palm included, stays MediaPipe's. The wrist is left out of the measure:
MediaPipe's wrist landmark lies nearer the forearm than the hand model's wrist. A hand 10 %
larger than told is placed 10 % too far.

The field of view: a typical webcam's is 60-70 degrees across (the Logitech C920's 70.4 diagonal
is about 62 horizontal); 60 is the default. The principal point is the image's centre, pixels are
square. A field of view wrong by a few degrees mostly moves the hand in depth, evenly for every
frame, which the binding in Blender does not mind.

CAMERA_FRAME: the joints come out in millimetres in the camera's frame with x to the right of the
image, y up, z towards the viewer (out of the screen; Blender's camera axes), origin at the
camera's centre of projection: a hand in front of the camera has z < 0, and bringing it closer
raises z towards 0. From MediaPipe's axes this is (x, -y, -z), a rotation, so chirality is kept.
"""

from __future__ import annotations

import numpy as np

from ..hand import HandModel, gesture_angles

__all__ = ["CAMERA_FRAME", "DEFAULT_FOV_DEG", "FOV_RANGE_DEG", "focal_length_px", "place_hand",
           "project", "reference_length_mm", "skeleton_length"]

CAMERA_FRAME = ("millimetres; origin at the camera; x right in the image, y up, z towards the "
                "viewer (a hand in front of the camera has z < 0)")
DEFAULT_FOV_DEG = 60.0
# The horizontal fields of view a pinhole camera is placed with (degrees).
FOV_RANGE_DEG = (1.0, 170.0)
# The nearest a hand can be placed (mm): a solution closer than this is not a hand in view.
MIN_DEPTH_MM = 50.0
# MediaPipe's axes -> the camera frame.
_FLIP = np.array([1.0, -1.0, -1.0])
# The 15 finger bones of mediapipe21: along each finger from its base joint to its tip.
_BONES = np.array([(4 * f + k, 4 * f + k + 1) for f in range(5) for k in (1, 2, 3)])


def focal_length_px(width: float, fov_deg: float = DEFAULT_FOV_DEG) -> float:
    """The pinhole focal length in pixels of an image `width` pixels wide seen over `fov_deg`
    degrees horizontally."""
    low, high = FOV_RANGE_DEG
    if not low <= fov_deg <= high:
        raise ValueError(f"fov_deg: expected a horizontal field of view of {low:g}-{high:g} "
                         f"degrees, got {fov_deg}")
    return 0.5 * width / np.tan(np.radians(fov_deg) / 2.0)


def skeleton_length(points) -> np.ndarray:
    """(...) the sum of the 15 finger bone lengths of (..., 21, 3) mediapipe21 points (see
    the module docstring)."""
    p = np.asarray(points, dtype=np.float64)
    return np.linalg.norm(p[..., _BONES[:, 0], :] - p[..., _BONES[:, 1], :], axis=-1).sum(axis=-1)


def reference_length_mm(size: float = 1.0) -> float:
    """skeleton_length of the hand model's wrist and grid joints (columns 1-4), mm."""
    joints = HandModel(size=size).joints(gesture_angles("flat"))
    points = np.concatenate([joints["wrist"][None], joints["grid"][:, 1:].reshape(20, 3)])
    return float(skeleton_length(points))


def place_hand(world, image, image_size, fov_deg: float = DEFAULT_FOV_DEG,
               skeleton_mm: float | None = None) -> np.ndarray | None:
    """(21, 3) mm in CAMERA_FRAME, or None where no placement in front of the camera fits.

    world: (21, 3) MediaPipe world landmarks (metres, hand-centred, camera-aligned); image:
    (21, 2 or 3) image landmarks (fractions of width and height; a z column is ignored);
    image_size: (width, height) pixels; skeleton_mm: scale the world landmarks to this
    skeleton_length first (None: MediaPipe's own scale). See the module docstring.
    """
    w = np.asarray(world, dtype=np.float64) * 1000.0
    uv = np.asarray(image, dtype=np.float64)[..., :2]
    if w.shape != (21, 3) or uv.shape != (21, 2):
        raise ValueError(f"expected (21, 3) world and (21, 2) image landmarks, got {w.shape} "
                         f"and {uv.shape}")
    if skeleton_mm is not None:
        measured = skeleton_length(w)
        if not measured > 0:
            return None
        w = (w - w.mean(axis=0)) * (skeleton_mm / measured)
    width, height = (float(v) for v in image_size)
    f = focal_length_px(width, fov_deg)
    a = (uv[:, 0] * width - 0.5 * width) / f          # x/z of each landmark's ray
    b = (uv[:, 1] * height - 0.5 * height) / f        # y/z
    ones, zeros = np.ones(21), np.zeros(21)
    A = np.concatenate([np.stack([ones, zeros, -a], axis=1), np.stack([zeros, ones, -b], axis=1)])
    rhs = np.concatenate([a * w[:, 2] - w[:, 0], b * w[:, 2] - w[:, 1]])
    t, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    placed = w + t
    if not (np.isfinite(placed).all() and placed[:, 2].min() > MIN_DEPTH_MM):
        return None
    return placed * _FLIP


def project(points_mm, image_size, fov_deg: float = DEFAULT_FOV_DEG) -> np.ndarray:
    """(..., 2) image landmarks (fractions of width and height) of (..., 3) points in
    CAMERA_FRAME (mm): the pinhole camera place_hand assumes, for tests and synthetic hands."""
    p = np.asarray(points_mm, dtype=np.float64) * _FLIP
    width, height = (float(v) for v in image_size)
    f = focal_length_px(width, fov_deg)
    u = (f * p[..., 0] / p[..., 2] + 0.5 * width) / width
    v = (f * p[..., 1] / p[..., 2] + 0.5 * height) / height
    return np.stack([u, v], axis=-1)
