"""The pose sources the tracker emulators take: a fixed pose or a callable `t -> pose`, and a
circling one to watch move. Shared by the FASTRAK and the Flock of Birds emulator."""

from __future__ import annotations

import math
from typing import Callable, Sequence, Union

import numpy as np

from ..rotations import euler_zyx_to_quaternion, normalize, quaternion_to_euler_zyx

__all__ = ["Pose", "PoseSource", "circling_pose", "pose_parts"]

Pose = tuple  # (position (3,), orientation (3,) Euler degrees or (4,) quaternion)
PoseSource = Union[Pose, Callable[[float], Pose]]


def pose_parts(pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position (3,), Euler degrees (3,), quaternion (4,)) from a source's pose."""
    position, orientation = pose
    position = np.asarray(position, dtype=np.float64).reshape(3)
    orientation = np.asarray(orientation, dtype=np.float64).reshape(-1)
    if orientation.shape == (3,):
        return position, orientation, euler_zyx_to_quaternion(*orientation)
    if orientation.shape == (4,):
        quaternion = normalize(orientation)
        return position, quaternion_to_euler_zyx(quaternion), quaternion
    raise ValueError(f"orientation: expected 3 Euler angles or a 4-value quaternion, "
                     f"got {orientation.shape[0]} values")


def circling_pose(radius: float = 10.0, period: float = 4.0,
                  centre: Sequence[float] = (30.0, 0.0, 10.0)) -> Callable[[float], Pose]:
    """A pose source that circles `centre` and turns with it: something to watch move."""
    centre = np.asarray(centre, dtype=np.float64)

    def pose(t: float) -> Pose:
        phase = 2.0 * math.pi * t / period
        offset = radius * np.array([math.cos(phase), math.sin(phase), 0.0])
        angles = (math.degrees(phase) % 360.0 - 180.0, 20.0 * math.sin(phase), 10.0)
        return centre + offset, angles
    return pose
