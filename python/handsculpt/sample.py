"""A built-in procedural hand: a 5x5 grid that needs no glove.

This is a stand-in for the calibrated hand model of the devices layer: it gives plausible hand
points (millimetres, wrist at the origin, palm facing +z, fingers along +y, thumb towards -x) for a
closure between 0 (flat hand) and 1 (fist-like grasp), so that demos, tests and benchmarks run
anywhere.

Grid layout (as everywhere in HandSculpt): rows thumb to little finger, columns palm to fingertip:
column 0 lies 2/3 of the way from the wrist to the knuckle, then the knuckle (MCP), PIP, DIP and
the fingertip.
"""

from __future__ import annotations

import numpy as np

__all__ = ["grasp_grid", "grasp_sequence", "uv_sphere"]

# Knuckle positions (x, y) in the palm plane and phalanx lengths (proximal, middle, distal), in
# millimetres, for an average adult hand; the thumb is modelled as a short finger on the side.
_KNUCKLES = np.array([[-48.0, 40.0], [-25.0, 88.0], [-3.0, 92.0], [18.0, 88.0], [37.0, 80.0]])
_PHALANGES = np.array(
    [[32.0, 28.0, 24.0], [40.0, 24.0, 20.0], [45.0, 28.0, 22.0], [42.0, 27.0, 21.0],
     [33.0, 20.0, 18.0]]
)
# Flexion at full closure of the MCP, PIP and DIP joints, in degrees.
_MAX_FLEXION = np.array([60.0, 90.0, 60.0])
# The thumb closes less and across the palm.
_THUMB_FLEXION_SCALE = 0.6


def grasp_grid(closure: float, scale: float = 1.0) -> np.ndarray:
    """The (5, 5, 3) hand grid at a closure in [0, 1] (0 flat, 1 grasp), times `scale`."""
    closure = float(closure)
    if not np.isfinite(closure) or not 0.0 <= closure <= 1.0:
        raise ValueError(f"closure: expected a number in [0, 1], got {closure}")
    grid = np.zeros((5, 5, 3))
    for finger in range(5):
        kx, ky = _KNUCKLES[finger]
        knuckle = np.array([kx, ky, 0.0])
        grid[finger, 0] = knuckle * (2.0 / 3.0)
        grid[finger, 1] = knuckle
        # Fingers leave the knuckle along +y (the thumb fans out towards -x) and curl towards +z.
        axis = np.array([-0.6, 0.8, 0.0]) if finger == 0 else np.array([kx * 0.004, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        flex_scale = _THUMB_FLEXION_SCALE if finger == 0 else 1.0
        angle = 0.0
        point = knuckle
        for joint in range(3):
            angle += np.radians(_MAX_FLEXION[joint] * closure * flex_scale)
            direction = np.cos(angle) * axis + np.sin(angle) * np.array([0.0, 0.0, 1.0])
            point = point + _PHALANGES[finger, joint] * direction
            grid[finger, joint + 2] = point
    return grid * scale


def grasp_sequence(frames: int, scale: float = 1.0) -> np.ndarray:
    """(frames, 5, 5, 3) grids closing smoothly from flat to the full grasp."""
    if frames < 1:
        raise ValueError(f"frames: expected at least 1, got {frames}")
    t = np.linspace(0.0, 1.0, frames)
    eased = t * t * (3.0 - 2.0 * t)
    return np.stack([grasp_grid(c, scale) for c in eased])


def uv_sphere(vertices: int, center=(0.0, 0.0, 0.0), radius: float = 1.0):
    """A UV sphere with about `vertices` vertices: (vertices (n, 3) float32, faces (m, 3) int32).

    Vertices run ring by ring from pole to pole, the order a modeller's mesh has, and the faces
    are triangles (each quad split in two).
    """
    if vertices < 6:
        raise ValueError(f"vertices: expected at least 6, got {vertices}")
    rings = max(2, int(round(np.sqrt(vertices / 2.0))))
    segments = max(3, int(round((vertices - 2) / (rings - 1))))
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    body = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    points = np.vstack([[0.0, 0.0, 1.0], body, [0.0, 0.0, -1.0]])
    points = points * radius + np.asarray(center, dtype=np.float64)

    def ring(k):  # vertex indices of ring k (0-based among the body rings)
        return 1 + k * segments + np.arange(segments)

    nxt = np.roll(np.arange(segments), -1)
    faces = [np.column_stack([np.zeros(segments, int), ring(0)[nxt], ring(0)])]
    for k in range(rings - 2):
        a, b = ring(k), ring(k + 1)
        faces.append(np.column_stack([a, a[nxt], b[nxt]]))
        faces.append(np.column_stack([a, b[nxt], b]))
    last = len(points) - 1
    faces.append(np.column_stack([np.full(segments, last), ring(rings - 2), ring(rings - 2)[nxt]]))
    return points.astype(np.float32), np.vstack(faces).astype(np.int32)
