"""Interpolation of hand joints that keeps bone lengths: what Replay uses between two samples of a
joints log.

Linear interpolation of joint positions shortens a finger that bends between two samples (the
chord of an arc is shorter than the arc: a finger curling 90° at each joint loses half its
length half way). Here each layout's joints form chains from a root (the wrist), and between
two samples, at the fraction u of the way:

- a root moves linearly in position;
- each bone (a joint minus its parent) turns by the fraction u of the rotation that takes its
  direction in the first sample to its direction in the second, both seen from its parent bone:
  the second direction is first turned back by the whole rotation of the parent, and what is left
  is the shortest rotation between the two (slerp of the directions, about the axis perpendicular
  to both). The bone then turns by its parent's rotation at u and its own at u. A finger whose
  joints each flex by a fixed angle about one axis is therefore interpolated as each joint's
  flexion times u, however far it curls (a world-frame slerp of each bone would turn a phalanx
  that turns more than 180° in total the short way round, backwards); bones straight from the
  root (wrist -> knuckle) have no parent bone and turn in the log's frame;
- each bone's length changes linearly, so bones of equal length in both samples keep that
  length exactly (to rounding) at every u.

Only directions are interpolated, not twist about a bone (joint positions do not carry it): a hand
turning rigidly about an axis perpendicular to its wrist -> knuckle bones (in the palm's plane)
is interpolated as that rotation exactly; about another axis its bones from the wrist move on the
great circles between their directions, the rest following their parents.

Two special cases, both continuous with their neighbours:
- Directions 180° apart have no single shortest rotation. The bone then turns about the axis
  perpendicular to it and to the coordinate axis (x, y or z, the first on a tie; of the log's
  frame turned back by the parent's rotation) along which it has its smallest component: a fixed
  choice, so a replay is the same every time.
- A bone of zero length in either sample has no direction there: it is interpolated linearly
  (which is also its direction in the other sample, with its length linear), and its children
  turn with its parent.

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
# Chains by parents (one per layout in practice): see _chains.
_CHAINS: dict[tuple[int, ...], tuple[np.ndarray, list[np.ndarray]]] = {}


def chain_parents(layout: str | None) -> np.ndarray | None:
    """(k,) int: the parent of each joint of `layout` (-1 for a root); None for None (joints of
    no known layout, which Replay interpolates linearly)."""
    if layout is None:
        return None
    if layout not in LAYOUT_JOINTS:
        raise ValueError(f"layout: expected one of {sorted(LAYOUT_JOINTS)} or None, "
                         f"got {layout!r}")
    return np.array(_PARENTS[layout])


def _chains(parents) -> tuple[np.ndarray, list[np.ndarray]]:
    """(ancestry, levels) of the chains `parents` gives. ancestry (k, k) is 0/1: row j has ones at
    j and at every joint above it, so summing the changes of a joint's links from the root through
    it gives the joint's change. levels: the joints one bone below a root, two bones below, ...
    (each level's parents are in the one before). ValueError for parents that loop."""
    key = tuple(np.asarray(parents, dtype=np.int64).tolist())
    if key not in _CHAINS:
        k = len(key)
        matrix = np.zeros((k, k))
        depth = np.zeros(k, dtype=np.int64)
        for j in range(k):
            node = j
            while node >= 0:
                if depth[j] > k or node >= k:
                    raise ValueError(f"parents: joint {j} has no root above it")
                matrix[j, node] = 1.0
                node, depth[j] = key[node], depth[j] + 1
        depth -= 1
        levels = [np.flatnonzero(depth == d) for d in range(1, int(depth.max(initial=0)) + 1)]
        _CHAINS[key] = (matrix, levels)
    return _CHAINS[key]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (np.cross without its per-call axis handling, which costs more
    than the arithmetic for the few bones of one frame)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = ay * bz - az * by
    out[..., 1] = az * bx - ax * bz
    out[..., 2] = ax * by - ay * bx
    return out


def _fallback_axes(d: np.ndarray) -> np.ndarray:
    """(..., 3) unit axes perpendicular to the unit directions d: d x e, with e the coordinate
    axis along which d has its smallest component (the first on a tie)."""
    axes = _cross(d, np.eye(3)[np.argmin(np.abs(d), axis=-1)])
    # |d x e| >= sqrt(2/3) for a unit d, as e is d's smallest component.
    return axes / np.linalg.norm(axes, axis=-1, keepdims=True)


def _shortest_turn(e0: np.ndarray, e1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(axis (..., 3), angle (...) radians) of the shortest rotation taking the unit directions
    e0 to e1 (..., 3); the fixed axis of _fallback_axes where they are opposed, or equal. Where
    e0 is zero (a bone without length) the axis is zero and the angle 0 or pi: the caller turns
    such bones by 0."""
    cross = _cross(e0, e1)
    sine = np.sqrt(np.sum(cross * cross, axis=-1))
    cosine = np.sum(e0 * e1, axis=-1)
    # Equal directions (sine 0: no turn, any axis does) or opposed ones: the fixed axis.
    fixed = (sine == 0.0) | ((sine < ANTIPARALLEL_GAP) & (cosine < 0.0))
    axis = cross / np.where(fixed, 1.0, sine)[..., None]
    fixed &= np.any(e0 != 0.0, axis=-1)
    if fixed.any():
        axis[fixed] = _fallback_axes(e0[fixed])
    return axis, np.arctan2(sine, cosine)


def _rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices about the unit axes (..., 3) by the angles (...) radians
    (Rodrigues: c I + s [axis]x + (1 - c) axis axis^T); angle 0 gives the identity exactly."""
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    out = (1.0 - c)[..., None, None] * (axis[..., :, None] * axis[..., None, :])
    for i in range(3):
        out[..., i, i] += c
    sx, sy, sz = s * x, s * y, s * z
    out[..., 0, 1] -= sz
    out[..., 1, 0] += sz
    out[..., 0, 2] += sy
    out[..., 2, 0] -= sy
    out[..., 1, 2] -= sx
    out[..., 2, 1] += sx
    return out


def interpolate_chains(a, b, u, parents) -> np.ndarray:
    """(m, k, 3) joints between a and b ((m, k, 3) each) at the fractions u (m,) in [0, 1],
    keeping bone lengths down the chains that `parents` ((k,), -1 for a root) gives: roots
    linear, each bone turned by u of its rotation relative to its parent, its length linear (see
    the module docstring). u = 0 gives a bit for bit. Vectorised over frames; the loop runs over
    the levels of the chains (5 for a hand)."""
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
    matrix, levels = _chains(parents)
    roots = parents < 0
    up = np.where(roots, np.arange(k), parents)
    bone0, bone1 = a - a[:, up], b - b[:, up]                # zero for the roots
    l0 = np.linalg.norm(bone0, axis=-1)
    l1 = np.linalg.norm(bone1, axis=-1)
    has_length = (l0 > 0.0) & (l1 > 0.0)
    safe0 = np.where(has_length, l0, 1.0)
    safe1 = np.where(has_length, l1, 1.0)
    # Each joint's bone rotation from the first sample, at u ([0]) and at 1 ([1]); the identity
    # at a root.
    turns = np.broadcast_to(np.eye(3), (2, len(u), k, 3, 3)).copy()
    for level in levels:
        above = turns[:, :, up[level]]
        e0 = bone0[:, level] / safe0[:, level, None]
        # The second direction as the parent sees it: turned back by the parent's whole turn.
        e1 = np.einsum("mbji,mbj->mbi", above[1], bone1[:, level]) / safe1[:, level, None]
        axis, angle = _shortest_turn(e0, e1)
        angle = np.where(has_length[:, level], angle, 0.0)
        turns[:, :, level] = above @ _rotation(axis, np.stack([u[:, None] * angle, angle]))
    turned = np.einsum("mkij,mkj->mki", turns[0], bone0)
    scale = (l0 + u[:, None] * (l1 - l0)) / safe0
    linear = bone0 + u[:, None, None] * (bone1 - bone0)
    change = np.where(has_length[..., None], turned * scale[..., None], linear) - bone0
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
