"""Hand grids from inside Blender: a hand rig's finger bones, and glove logs on the timeline."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ._common import transform_points, world_matrix

FINGERS = ("thumb", "index", "middle", "ring", "pinky")
# Names tried for each finger (case-insensitive), with optional prefixes: plain ("index.01.L"),
# Rigify's metarig ("f_index.01.L") and generated rig layers ("DEF-", "ORG-").
_FINGER_ALIASES = {
    "thumb": ("thumb", "f_thumb"),
    "index": ("index", "f_index"),
    "middle": ("middle", "f_middle"),
    "ring": ("ring", "f_ring"),
    "pinky": ("pinky", "f_pinky", "little", "f_little"),
}
_LAYER_PREFIXES = ("", "def-", "org-")
_SEPARATORS = (".", "_")
_SIDES = ("R", "L")
# Grid column 0: this fraction of the way from the wrist to each chain's first joint (§3.1).
FIRST_JOINT_FRACTION = 2.0 / 3.0


def default_bone_names(side: str = "L", separator: str = ".") -> list[list[str]]:
    """The plain convention: thumb.01.L .. pinky.03.L (rows thumb..pinky)."""
    return [[f"{f}{separator}{k:02d}{separator}{side}" for k in (1, 2, 3)] for f in FINGERS]


def find_finger_chains(armature_obj, side: str | None = None) -> list[list[str]]:
    """The (5, 3) bone names of the finger chains, rows thumb..pinky, proximal to distal, found
    among the common conventions (thumb/index/middle/ring/pinky or Rigify's f_ prefix, .01 .02
    .03, .L/.R or _L/_R, any case). side None takes the right hand if complete, else the left.
    ValueError naming what is missing."""
    bones = {b.name.lower(): b.name for b in armature_obj.data.bones}
    sides = _SIDES if side is None else (side,)
    for s in sides:
        for layer in _LAYER_PREFIXES:
            for sep in _SEPARATORS:
                chains = []
                for finger in FINGERS:
                    chain = None
                    for alias in _FINGER_ALIASES[finger]:
                        names = [f"{layer}{alias}{sep}{k:02d}{sep}{s}".lower() for k in (1, 2, 3)]
                        if all(n in bones for n in names):
                            chain = [bones[n] for n in names]
                            break
                    if chain is None:
                        break
                    chains.append(chain)
                if len(chains) == 5:
                    return chains
    wanted = ", ".join(default_bone_names(sides[0])[0])
    raise ValueError(f"{armature_obj.name}: no complete set of finger chains found (looked for "
                     f"names like {wanted} for thumb, index, middle, ring, pinky); pass "
                     "bone_names")


def _common_parent(pose_bones: Sequence) -> object | None:
    """The nearest bone that is an ancestor of every given bone."""
    def ancestors(bone):
        chain, parent = [], bone.parent
        while parent is not None:
            chain.append(parent)
            parent = parent.parent
        return chain

    first, *others = [ancestors(b) for b in pose_bones]
    other_sets = [{a.name for a in chain} for chain in others]
    for candidate in first:
        if all(candidate.name in names for names in other_sets):
            return candidate
    return None


def armature_grid(armature_obj, anchor, bone_names=None, *, side: str | None = None,
                  wrist: str | None = None, depsgraph=None) -> np.ndarray:
    """The (5, 5, 3) hand grid (anchor space, mm when the anchor maps mm) of a hand rig's pose.

    bone_names: (5, 3) names, rows thumb..pinky, each chain proximal to distal (default: found
    by find_finger_chains). Columns: the point FIRST_JOINT_FRACTION of the way from the wrist to
    the chain's first joint, then the heads of the three bones and the tail of the last. The
    wrist is the head of `wrist` or else of the chains' nearest common parent bone. Uses the
    pose as last evaluated (of the evaluated armature when a depsgraph is given)."""
    if getattr(armature_obj, "type", None) != "ARMATURE":
        raise ValueError(f"{getattr(armature_obj, 'name', armature_obj)}: expected an armature "
                         "object")
    names = find_finger_chains(armature_obj, side) if bone_names is None else \
        [list(row) for row in bone_names]
    if len(names) != 5 or any(len(row) != 3 for row in names):
        raise ValueError("bone_names: expected 5 chains (thumb..pinky) of 3 bone names")
    source = armature_obj.evaluated_get(depsgraph) if depsgraph is not None else armature_obj
    pose = source.pose
    missing = [n for row in names for n in row if n not in pose.bones]
    if missing:
        raise ValueError(f"{armature_obj.name}: no bones named {', '.join(missing)}")
    chains = [[pose.bones[n] for n in row] for row in names]
    if wrist is not None:
        if wrist not in pose.bones:
            raise ValueError(f"{armature_obj.name}: no bone named {wrist}")
        wrist_bone = pose.bones[wrist]
    else:
        wrist_bone = _common_parent([row[0] for row in chains])
        if wrist_bone is None:
            raise ValueError(f"{armature_obj.name}: the finger chains share no parent bone; "
                             "pass wrist= (the hand bone)")
    # 5 chains x (3 heads + 1 tail), armature space; 20 bones, not per-vertex work.
    joints = np.array([[tuple(b.head) for b in row] + [tuple(row[-1].tail)] for row in chains],
                      dtype=np.float64)
    wrist_point = np.array(tuple(wrist_bone.head), dtype=np.float64)
    grid = np.empty((5, 5, 3), dtype=np.float64)
    grid[:, 1:] = joints
    grid[:, 0] = wrist_point + FIRST_JOINT_FRACTION * (joints[:, 0] - wrist_point)
    matrix = np.linalg.inv(world_matrix(anchor)) @ world_matrix(armature_obj)
    return transform_points(matrix, grid)


# ---------------------------------------------------------------------------------------------
# Logs on the timeline


def log_time(scene, frame: float, offset: float = 0.0) -> float:
    """Log time (seconds) of a scene frame: offset + frame / (fps / fps_base). frame may be
    fractional (subframes); offset shifts the timeline against the log (e.g. replay.start to
    play a log with a monotonic clock from frame 0)."""
    fps = scene.render.fps / scene.render.fps_base
    return float(offset) + float(frame) / fps


def log_grid_at_frame(replay, scene, frame: float, model=None, calibration=None, *,
                      offset: float = 0.0) -> np.ndarray:
    """The (5, 5, 3) hand grid (mm) of a handsculpt.logs.Replay at a scene frame:
    replay.grids_at(log_time(scene, frame, offset)) with the given (or the log's) hand model and
    calibration."""
    t = log_time(scene, frame, offset)
    return replay.grids_at(np.array([t]), model=model, calibration=calibration)[0]
