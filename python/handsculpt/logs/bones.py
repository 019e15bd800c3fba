"""Interpolation of hand joints that keeps bone lengths: what Replay uses between two samples of a
joints log.

Linear interpolation of joint positions shortens a finger that bends between two samples (the
chord of an arc is shorter than the arc: a finger curling 90° at each joint loses half its
length half way). Here each layout's joints form chains from a root (the wrist), and between
two samples

- a root moves linearly in position;
- each bone (a joint minus its parent) turns from its direction in the first sample towards its
  direction in the second by the fraction u of the rotation that takes one to the other (the
  shortest one, about the axis perpendicular to both: slerp of the directions);
- each bone's length changes linearly, so bones of equal length in both samples keep that
  length exactly (to rounding) at every u.

Every bone turns on its own, in the log's frame, not relative to its parent: a finger rotating
rigidly about an axis perpendicular to its bones (flexion) is interpolated as that rotation
exactly; a rotation about an axis along a bone moves it on the great circle between its two
directions, which has the same length and end points.

Two special cases, both continuous with their neighbours:
- Directions 180° apart have no single shortest rotation. The bone then turns about the axis
  perpendicular to it and to the coordinate axis (x, y or z, the first on a tie) along which it
  has its smallest component: a fixed choice, so a replay is the same every time.
- A bone of zero length in either sample has no direction there: it is interpolated linearly
  (which is also its direction in the other sample, with its length linear).

Positions are the first sample's plus the accumulated change of the root and of the bones above
each joint, so u = 0 gives the first sample bit for bit.

Layouts (handsculpt.joint_layouts): mediapipe21 is the wrist, then per finger the chain
wrist -> its 4 points; openxr26 is the wrist, the palm (child of the wrist), then per finger
wrist -> metacarpal -> proximal -> (intermediate ->) distal -> tip; grid5x5 has five roots, the
grid points of column 0 (linear), each row's columns 1-4 a chain from there.
"""

from __future__ import annotations

import numpy as np

from ..joint_layouts import LAYOUT_JOINTS

__all__ = ["ANTIPARALLEL_GAP", "chain_parents", "interpolate_chains", "interpolate_joints"]

# Below this sine of the angle between two opposed directions the axis of their cross product is
# rounding noise (its direction is off by about 1e-16 / sine): the fixed axis is used instead.
# Past it the cross product is good to about 1e-7 rad.
ANTIPARALLEL_GAP = 1e-9


def _grid_parents() -> list[int]:
    """grid5x5: row r's column 0 (index 5r) is a root, column c > 0 hangs from column c - 1."""
    return [-1 if c == 0 else 5 * r + c - 1 for r in range(5) for c in range(5)]


def _parents_from(count: int, wrist: int, chains: tuple, extra: dict[int, int]) -> list[int]:
    """Parents of `count` joints: each chain hangs from the wrist, joint by joint; `extra` maps
    further joints to their parents; the wrist is the root."""
    parents = [-1] * count
    for chain in chains:
        for parent, child in zip((wrist, *chain[:-1]), chain):
            parents[child] = parent
    for child, parent in extra.items():
        parents[child] = parent
    return parents


# Per layout: each joint's parent (-1 for a root).
_PARENTS = {
    "mediapipe21": _parents_from(21, 0, ((1, 2, 3, 4), (5, 6, 7, 8), (9, 10, 11, 12),
                                         (13, 14, 15, 16), (17, 18, 19, 20)), {}),
    "openxr26": _parents_from(26, 1, ((2, 3, 4, 5), (6, 7, 8, 9, 10), (11, 12, 13, 14, 15),
                                      (16, 17, 18, 19, 20), (21, 22, 23, 24, 25)), {0: 1}),
    "grid5x5": _grid_parents(),
}
# Ancestry matrices by parents (one per layout in practice).
_ANCESTRY: dict[tuple[int, ...], np.ndarray] = {}


def chain_parents(layout: str | None) -> np.ndarray | None:
    """(k,) int: the parent of each joint of `layout` (-1 for a root); None for None (joints of
    no known layout, which Replay interpolates linearly)."""
    if layout is None:
        return None
    if layout not in LAYOUT_JOINTS:
        raise ValueError(f"layout: expected one of {sorted(LAYOUT_JOINTS)} or None, "
                         f"got {layout!r}")
    return np.array(_PARENTS[layout])


def _ancestry(parents) -> np.ndarray:
    """(k, k) 0/1 matrix: row j has ones at j and at every joint above it (its links from the
    root), so summing the links' changes through it gives each joint's change. ValueError for
    parents that loop."""
    key = tuple(int(p) for p in parents)
    if key not in _ANCESTRY:
        k = len(key)
        matrix = np.zeros((k, k))
        for j in range(k):
            node, steps = j, 0
            while node >= 0:
                if steps == k or node >= k:
                    raise ValueError(f"parents: joint {j} has no root above it")
                matrix[j, node] = 1.0
                node, steps = key[node], steps + 1
        _ANCESTRY[key] = matrix
    return _ANCESTRY[key]


def _fallback_axes(d: np.ndarray) -> np.ndarray:
    """(..., 3) unit axes perpendicular to the unit directions d: d x e, with e the coordinate
    axis along which d has its smallest component (the first on a tie); zero where d is zero
    (a bone without length, interpolated linearly)."""
    e = np.eye(3)[np.argmin(np.abs(d), axis=-1)]
    axes = np.cross(d, e)
    # |d x e| >= sqrt(2/3) for a unit d, as e is d's smallest component.
    norm = np.linalg.norm(axes, axis=-1, keepdims=True)
    return axes / np.where(norm > 0.0, norm, 1.0)


def _bone_changes(b0: np.ndarray, b1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(..., 3) each bone's change from b0 at the fractions u (...): b0 turned by u of the
    rotation to b1's direction and scaled to the linearly interpolated length, minus b0."""
    l0 = np.linalg.norm(b0, axis=-1)
    l1 = np.linalg.norm(b1, axis=-1)
    has_length = (l0 > 0) & (l1 > 0)
    safe0 = np.where(has_length, l0, 1.0)
    d0 = b0 / safe0[..., None]
    d1 = b1 / np.where(has_length, l1, 1.0)[..., None]
    cross = np.cross(d0, d1)
    sine = np.linalg.norm(cross, axis=-1)
    cosine = np.sum(d0 * d1, axis=-1)
    angle = np.arctan2(sine, cosine)
    # No rotation (sine 0, the axis does not matter) or opposed directions: the fixed axis.
    fixed = (sine == 0.0) | ((sine < ANTIPARALLEL_GAP) & (cosine < 0.0))
    axis = np.where(fixed[..., None], _fallback_axes(d0),
                    cross / np.where(fixed, 1.0, sine)[..., None])
    turn = u * angle
    # Rodrigues' rotation of b0 about an axis perpendicular to it: b0 cos + (axis x b0) sin.
    turned = b0 * np.cos(turn)[..., None] + np.cross(axis, b0) * np.sin(turn)[..., None]
    scale = (l0 + u * (l1 - l0)) / safe0
    linear = b0 + u[..., None] * (b1 - b0)
    return np.where(has_length[..., None], turned * scale[..., None], linear) - b0


def interpolate_chains(a, b, u, parents) -> np.ndarray:
    """(m, k, 3) joints between a and b ((m, k, 3) each) at the fractions u (m,) in [0, 1],
    keeping bone lengths down the chains that `parents` ((k,), -1 for a root) gives: roots
    linear, bones by slerp of their directions with linear lengths (see the module docstring).
    u = 0 gives a bit for bit."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    parents = np.asarray(parents, dtype=np.int64)
    k = len(parents)
    if a.shape != b.shape or a.ndim != 3 or a.shape[1:] != (k, 3):
        raise ValueError(f"a, b: expected two arrays of shape (m, {k}, 3), got {a.shape} "
                         f"and {b.shape}")
    if u.shape != a.shape[:1]:
        raise ValueError(f"u: expected shape {a.shape[:1]}, got {u.shape}")
    matrix = _ancestry(parents)
    roots = parents < 0
    up = np.where(roots, np.arange(k), parents)
    # Links: the bone from each joint's parent (a root's own position, handled below).
    change = _bone_changes(a - a[:, up], b - b[:, up], np.broadcast_to(u[:, None], (len(u), k)))
    change[:, roots] = u[:, None, None] * (b[:, roots] - a[:, roots])
    return a + np.einsum("jk,mkc->mjc", matrix, change)


def interpolate_joints(a, b, u, layout: str | None) -> np.ndarray:
    """interpolate_chains down the chains of `layout`; joints of no known layout (None), or not
    shaped as the layout says, linearly."""
    parents = chain_parents(layout)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if parents is None or a.shape[1:] != (len(parents), 3):
        return a + (b - a) * np.asarray(u, dtype=np.float64)[:, None, None]
    return interpolate_chains(a, b, u, parents)
