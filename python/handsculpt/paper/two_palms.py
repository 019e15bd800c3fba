"""Two hands face to face: the placement, the motions and the scene of the two-hand comparison.

`facing_palms` places a left and a right hand model so that their palms face each other across a
gap, with an object centred on the origin between them; `motion_poses` gives the two hands'
joint angles and translations over a motion; `TwoPalms` holds the bind pose (each hand's
surface, palm centre and P_c, the latter fixed in the hand's frame: it moves with the hand's
translation, as a centre Empty parented to the hand would), binds a mesh to both hands and plays
a motion as per-frame surfaces and projections. `width_between` measures an object's width
along the line joining the palms. Used by `handsculpt.paper.compare_hands` and
scripts/bench_two_hands.
"""

from __future__ import annotations

import dataclasses

import numpy as np

import handsculpt as hs
from handsculpt.devices.simulated import blend_sequence
from handsculpt.hand import HandModel, gesture_angles
from handsculpt.paper import compare
from handsculpt.two_hands import HANDS

__all__ = ["CENTER_MM", "MOTIONS", "Placement", "TwoPalms", "facing_palms", "motion_poses",
           "width_between"]

CENTER_MM = 400.0            # d_c of each hand: P_c this far in front of its palm, past the object
SQUEEZE_FRACTION = 0.15      # each palm moves in by this fraction of the object's depth
SQUEEZE_CLOSE = 0.35         # ... while closing this far from flat towards grasp
CARRY_FRACTION = 0.25        # the carry moves both hands by this fraction of the object's size
CARRY_DIRECTION = np.array([1.0, 1.0, 1.0]) / np.sqrt(3.0)  # across, along the fingers, and in
GRASP = compare.MOTIONS["grasp"]
MOTIONS = ("squeeze", "carry", "push-hold", "grasp")


# ---------------------------------------------------------------------------------------------
# Placement


@dataclasses.dataclass(frozen=True)
class Placement:
    """A rigid placement of one hand's model frame in the world: x_world = rotation @ x + shift."""

    rotation: np.ndarray    # (3, 3)
    shift: np.ndarray       # (3,)

    def apply(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, np.float64) @ self.rotation.T + self.shift


def _palm_frame(model: HandModel, grid5: np.ndarray, border_mm: float):
    """(palm centre, orthonormal basis [across, fingers, palm normal] as columns) of a grid."""
    grid7 = hs.extend_grid(grid5, border_mm)
    surface = hs.HandSurface(grid7, *hs.chord_parameters(grid7))
    normal = np.asarray(surface.palm_normal) * model.palm_sign
    fingers = grid5[:, -1].mean(axis=0) - grid5[:, 0].mean(axis=0)    # knuckles -> tips
    fingers = fingers - (fingers @ normal) * normal
    fingers /= np.linalg.norm(fingers)
    return np.asarray(surface.palm_center), np.column_stack([np.cross(fingers, normal), fingers,
                                                             normal])


def facing_palms(models, gap_mm: float, angles=None,
                 border_mm: float = compare.BORDER_MM) -> dict[str, Placement]:
    """Placements of the hands in `models` ({"left": HandModel, "right": HandModel}) that put
    their palms face to face: at the pose `angles` (default flat) the right palm's centre lies at
    z = -gap_mm / 2 facing +z, the left's at z = +gap_mm / 2 facing -z, both with the fingers
    along +y, so an object centred on the origin sits between them."""
    if not gap_mm > 0:
        raise ValueError(f"gap_mm: expected a positive distance, got {gap_mm}")
    missing = [h for h in HANDS if h not in models]
    if missing:
        raise ValueError(f"models: no hand model for {missing[0]!r}")
    angles = gesture_angles("flat") if angles is None else angles
    out = {}
    for hand, side in (("left", 1.0), ("right", -1.0)):
        model = models[hand]
        centre, local = _palm_frame(model, model.grid(angles), border_mm)
        # Target basis: across = fingers x normal keeps the rotation proper for either facing.
        target = np.column_stack([[-side, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -side]])
        rotation = target @ local.T
        out[hand] = Placement(rotation, np.array([0.0, 0.0, side * gap_mm / 2]) - rotation @ centre)
    return out


def width_between(rest: np.ndarray, deformed: np.ndarray, a: np.ndarray, b: np.ndarray,
                  near_mm: float) -> float:
    """The span, along the line from palm centre a to palm centre b, of the rest vertices within
    near_mm of that line, taken at their `deformed` positions (nan when none is near)."""
    axis = np.asarray(b, np.float64) - a
    axis /= np.linalg.norm(axis)
    rel = np.asarray(rest, np.float64) - a
    near = np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1) < near_mm
    if not near.any():
        return float("nan")
    along = np.asarray(deformed, np.float64)[near] @ axis
    return float(along.max() - along.min())


# ---------------------------------------------------------------------------------------------
# Motions


def motion_poses(motion: str, frames: int, depth_mm: float, size_mm: float):
    """Per hand (HANDS order): (angles (frames, 22) degrees, translation (frames, 3) mm in the
    world, applied after the hand's placement). Every motion starts at the flat bind pose."""
    s = np.linspace(0.0, 1.0, frames)
    ramp = s * s * (3.0 - 2.0 * s)
    flat = gesture_angles("flat")
    still = np.repeat(flat[None], frames, axis=0)
    zero = np.zeros((frames, 3))
    inwards = {"left": np.array([0.0, 0.0, -1.0]), "right": np.array([0.0, 0.0, 1.0])}
    if motion == "squeeze":
        closing = flat + np.outer(SQUEEZE_CLOSE * ramp, gesture_angles("grasp") - flat)
        return {h: (closing, np.outer(SQUEEZE_FRACTION * depth_mm * ramp, inwards[h]))
                for h in HANDS}
    if motion == "carry":
        move = np.outer(CARRY_FRACTION * size_mm * ramp, CARRY_DIRECTION)
        return {h: (still, move) for h in HANDS}
    if motion == "push-hold":
        cupping = flat + np.outer(compare.PUSH_CUP * ramp, gesture_angles("cup") - flat)
        push = np.outer(compare.PUSH_FRACTION * depth_mm * ramp, inwards["right"])
        return {"left": (still, zero), "right": (cupping, push)}
    if motion == "grasp":
        duration = sum(d for _, d in GRASP)
        closing = blend_sequence(GRASP, np.linspace(0.0, duration, frames))
        return {h: (closing, zero) for h in HANDS}
    raise ValueError(f"motion: expected one of {', '.join(MOTIONS)}, got {motion!r}")


# ---------------------------------------------------------------------------------------------
# The scene


class TwoPalms:
    """A left and a right hand face to face (`facing_palms`) at the flat bind pose, `gap_mm`
    apart, each with its bind surface, palm centre and P_c (CENTER_MM in front of its palm); the
    scene a mesh centred on the origin is bound in and its motions are played in."""

    def __init__(self, gap_mm: float, models=None):
        self.models = models or {"left": HandModel(handedness="left"), "right": HandModel()}
        if not CENTER_MM > gap_mm:
            raise ValueError(f"gap_mm: P_c ({CENTER_MM:g} mm) would not lie past the other palm "
                             f"({gap_mm:.0f} mm away)")
        self.placements = facing_palms(self.models, gap_mm)
        flat = gesture_angles("flat")
        self.surfaces, self.centers, self.palms = {}, {}, {}
        for h in HANDS:
            grid7 = hs.extend_grid(self.placements[h].apply(self.models[h].grid(flat)),
                                   compare.BORDER_MM)
            surface = hs.HandSurface(grid7, *hs.chord_parameters(grid7))
            normal = np.asarray(surface.palm_normal) * self.models[h].palm_sign
            self.palms[h] = np.asarray(surface.palm_center)
            self.centers[h] = self.palms[h] + CENTER_MM * normal
            self.surfaces[h] = surface

    def bind(self, vertices: np.ndarray) -> dict[str, hs.Binding]:
        """Each hand's binding of the (n, 3) float32 rest vertices (exact hits, compare's ramp)."""
        return {h: hs.bind(vertices, self.surfaces[h], hs.CentralProjection(self.centers[h]),
                           ramp=compare.RAMP) for h in HANDS}

    def frames(self, motion: str, frames: int, depth_mm: float, size_mm: float):
        """Per frame: {hand: HandSurface} (refitted with the bind parameters), {hand: its
        CentralProjection}, {hand: palm centre} and {hand: its translation} (mm)."""
        poses = motion_poses(motion, frames, depth_mm, size_mm)
        for k in range(frames):
            surfaces, projections, palms = {}, {}, {}
            for h in HANDS:
                angles, moved = poses[h]
                grid5 = self.placements[h].apply(self.models[h].grid(angles[k])) + moved[k]
                grid7 = hs.extend_grid(grid5, compare.BORDER_MM)
                surfaces[h] = hs.HandSurface(grid7, self.surfaces[h].params_u,
                                             self.surfaces[h].params_v)
                projections[h] = hs.CentralProjection(self.centers[h] + moved[k])
                palms[h] = self.palms[h] + moved[k]
            yield surfaces, projections, palms, {h: poses[h][1][k] for h in HANDS}
