"""Small rotation helpers shared by the hand model, the logs, the tracker drivers and their emulators
(below all of them: this module imports nothing of handsculpt).

Quaternions are numpy arrays ordered (w, x, y, z) with the scalar first, as FASTRAK and the
Flock of Birds send them. Every function broadcasts over leading axes, so (4,) and (n, 4) inputs
both work. Euler angles follow the trackers' convention: azimuth about Z, then elevation about the
new Y, then roll about the newest X, in degrees; the rotation matrix is Rz(az) @ Ry(el) @ Rx(roll).

`MAX_COORDINATE` is the largest magnitude the readers (logs, CSV import, OSC) and the hand model
accept for a pose value, a position or a joint coordinate.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "IDENTITY",
    "MAX_COORDINATE",
    "euler_zyx_to_quaternion",
    "matrix_to_quaternion",
    "normalize",
    "quaternion_conjugate",
    "quaternion_multiply",
    "quaternion_to_euler_zyx",
    "quaternion_to_matrix",
    "slerp",
]

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])

# The largest magnitude accepted for a position, joint coordinate or quaternion component where a
# hostile value enters (a log line, a CSV cell, an OSC argument, a tracker pose). Hand grids reach
# the core as float32 (largest 3.4e38): 1e12 in metres is 1e15 mm, and squared, as distances are,
# 1e30, so no accepted value turns into inf or NaN on its way there. A million kilometres in
# millimetres is also far beyond any tracker's reach, so nothing real is refused.
MAX_COORDINATE = 1e12

# Below this |dot| gap slerp falls back to normalised linear interpolation: sin(theta) is too
# small to divide by, and the two paths agree to rounding there.
_SLERP_LINEAR_GAP = 1e-6


def _quaternions(q) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"expected quaternions of shape (..., 4), got {q.shape}")
    return q


# Below this length the sum of squares has lost digits to underflow (squares below ~1e-308).
_UNDERFLOW_NORM = 1e-150


def normalize(q) -> np.ndarray:
    """q scaled to unit length along the last axis; raises ValueError on a zero quaternion.

    Any finite non-zero quaternion normalises, however long or short: where the plain sum of
    squares would overflow (components past ~1e154) or underflow, q is first divided by its
    largest component. Elsewhere the result is q / |q| as computed directly.
    """
    q = _quaternions(q)
    if not np.all(np.isfinite(q)):
        raise ValueError("normalize: a quaternion has zero or non-finite length")
    with np.errstate(over="ignore", under="ignore"):  # the extremes are redone below
        norm = np.linalg.norm(q, axis=-1, keepdims=True)
    extreme = ~np.isfinite(norm) | (norm < _UNDERFLOW_NORM)
    if np.any(extreme):
        biggest = np.max(np.abs(q), axis=-1, keepdims=True)
        if np.any(biggest == 0.0):
            raise ValueError("normalize: a quaternion has zero or non-finite length")
        scaled = q / np.where(extreme, biggest, 1.0)
        norm = np.where(extreme, np.linalg.norm(scaled, axis=-1, keepdims=True), norm)
        return scaled / norm
    return q / norm


def quaternion_conjugate(q) -> np.ndarray:
    """The inverse rotation of a unit quaternion: (w, -x, -y, -z)."""
    return _quaternions(q) * np.array([1.0, -1.0, -1.0, -1.0])


def quaternion_multiply(a, b) -> np.ndarray:
    """The Hamilton product a * b: rotating by b first, then by a."""
    a, b = _quaternions(a), _quaternions(b)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def euler_zyx_to_quaternion(azimuth, elevation, roll) -> np.ndarray:
    """The unit quaternion of Rz(azimuth) @ Ry(elevation) @ Rx(roll), angles in degrees."""
    half = np.radians(np.broadcast_arrays(*(np.asarray(a, dtype=np.float64)
                                             for a in (azimuth, elevation, roll)))) / 2.0
    cz, cy, cx = np.cos(half)
    sz, sy, sx = np.sin(half)
    # The product qz(az) * qy(el) * qx(roll), multiplied out.
    return np.stack([
        cz * cy * cx + sz * sy * sx,
        cz * cy * sx - sz * sy * cx,
        cz * sy * cx + sz * cy * sx,
        sz * cy * cx - cz * sy * sx,
    ], axis=-1)


def quaternion_to_matrix(q) -> np.ndarray:
    """The (..., 3, 3) rotation matrix of (not necessarily unit) quaternions q."""
    w, x, y, z = np.moveaxis(normalize(q), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def matrix_to_quaternion(m) -> np.ndarray:
    """The unit quaternion (w >= 0) of (..., 3, 3) rotation matrices (Shepperd's method)."""
    m = np.asarray(m, dtype=np.float64)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"expected matrices of shape (..., 3, 3), got {m.shape}")
    trace = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    # Four candidate formulas; each is well conditioned when its leading term is the largest.
    candidates = np.stack([
        np.stack([1 + trace, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                  m[..., 1, 0] - m[..., 0, 1]], axis=-1),
        np.stack([m[..., 2, 1] - m[..., 1, 2], 1 + 2 * m[..., 0, 0] - trace,
                  m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], axis=-1),
        np.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                  1 + 2 * m[..., 1, 1] - trace, m[..., 1, 2] + m[..., 2, 1]], axis=-1),
        np.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                  m[..., 1, 2] + m[..., 2, 1], 1 + 2 * m[..., 2, 2] - trace], axis=-1),
    ], axis=-2)
    leading = np.stack([trace, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], axis=-1)
    best = np.argmax(leading, axis=-1)
    q = np.take_along_axis(candidates, best[..., None, None], axis=-2)[..., 0, :]
    q = normalize(q)
    return np.where(q[..., :1] < 0.0, -q, q)


def quaternion_to_euler_zyx(q) -> np.ndarray:
    """(..., 3) azimuth, elevation, roll in degrees with q = Rz(az) Ry(el) Rx(roll).

    Elevation lies in [-90, 90], azimuth and roll in (-180, 180]. At elevation ±90 (gimbal lock)
    only az ∓ roll is defined; roll is reported as 0 there.
    """
    w, x, y, z = np.moveaxis(normalize(q), -1, 0)
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    r01 = 2 * (x * y - w * z)
    r11 = 1 - 2 * (x * x + z * z)
    elevation = np.arcsin(np.clip(-r20, -1.0, 1.0))
    locked = np.hypot(r00, r10) < 1e-9
    azimuth = np.where(locked, np.arctan2(-r01, r11), np.arctan2(r10, r00))
    roll = np.where(locked, 0.0, np.arctan2(r21, r22))
    return np.degrees(np.stack([azimuth, elevation, roll], axis=-1))


def slerp(q0, q1, t) -> np.ndarray:
    """Spherical linear interpolation from q0 (t = 0) to q1 (t = 1) along the shorter arc.

    q0 and q1 broadcast against each other and against t, so one pair and an array of t gives
    an array of quaternions. Results are unit quaternions.
    """
    q0, q1 = normalize(q0), normalize(q1)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    # q and -q are the same rotation: flip one so the path is the short way round.
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    near = (1.0 - dot) < _SLERP_LINEAR_GAP
    safe_sin = np.where(near, 1.0, sin_theta)
    w0 = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / safe_sin)
    w1 = np.where(near, t, np.sin(t * theta) / safe_sin)
    return normalize(w0 * q0 + w1 * q1)
