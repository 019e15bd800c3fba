"""Two simulated gloves in one world frame: the built-in two-hand sequence (one holds, one pushes).

A left and a right simulated CyberGlove (`SimulatedGlove`), each with its own hand model
(handedness "left" / "right") and calibration, are placed in one world frame (millimetres) by
fixed wrist poses, as two gloves with two tracker stations would be:

    x: from the left palm to the right one;  y: forward, along the fingers (away from the
    sculptor, who looks from -y);  z: up, where the thumbs point.

The palms face each other across the x axis, GAP_MM apart at rest, the object's place (the
origin) halfway between them. The left hand holds still in a gentle cup. The right hand pushes
towards the left by PUSH_MM along -x, its fingers closing a little as it pushes, holds the
squeeze, and goes back; the sequence loops. Every move is a smoothstep between held levels, so
positions and angles are continuous with zero velocity at each hold: the loop is C1 (the end is
the start, at rest, with zero velocity on both sides).

Why this sequence is the demo's default: it is the two-hand case the issue asks the demo to
show (grasping an object between two palms squeezes it, a hand that holds still moves nothing).

Grids go the way a live rig computes them: joint angles -> the glove's raw sensor bytes
(`SimulatedGlove.raw_at`) -> `Calibration.angles` -> `HandModel.grid` placed by the wrist pose,
vectorised over times. Deterministic: a grid depends on t only.

    pair = SimulatedPair.default()
    grids = pair.grids_at(np.linspace(0.0, pair.duration, 61))   # {"left": (61,5,5,3), ...}
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from ..hand import Calibration, HandModel, gesture_angles
from ..hands import HANDS
from ..rotations import matrix_to_quaternion
from .simulated import SimulatedGlove, smooth_steps

__all__ = ["GAP_MM", "HANDS", "PUSH_MM", "PairGlove", "SimulatedPair", "smooth_levels"]

# The palms' centres at rest, across the x axis (mm): room for a ball of ~100 mm between them
# with some 25 mm to spare on each side.
GAP_MM = 150.0
# How far the right palm travels towards the left at the squeeze (mm).
PUSH_MM = 40.0
# How far the palm centres (HandModel.joints' palm_center, 30 mm from the wrist) sit behind the
# object's centre (mm, along -y, towards the wrists): the object is level with the proximal
# phalanges, the middle of the hand grid (which starts two thirds of the way to the knuckles),
# so that the palms map it with their inner surface rather than their border ring.
PALM_BEHIND_MM = 70.0
# The hands' cups, as fractions of the way from the flat hand to the "cup" gesture: the left
# holds a gentle cup; the right's fingers close a little as it pushes. Both stay well above the
# finger curl handedness.chirality needs to tell a hand (MIN_CURL 0.3 is about a 0.36 cup). The
# fractions keep every rest byte of the default calibration 0.1 or more from a rounding edge
# (0.5 and 0.55 put some exactly on one), so that the bytes hold still near the loop's rest.
LEFT_CUP = 0.52
RIGHT_CUP_REST, RIGHT_CUP_PUSH = 0.52, 0.78
# The right hand's push: (level, seconds) steps, level 0 at rest and 1 at the squeeze, each step
# a smoothstep from the previous level to its own; the first holds level 0.
PUSH_STEPS = ((0.0, 0.3), (1.0, 0.9), (1.0, 0.4), (0.0, 0.9))

# Hand frame -> world (columns: the hand's x, y, z in world axes). The hand frame: y along the
# fingers, z out of the palm for both hands; x towards the thumb of a right hand (the left
# model mirrors x, so its thumb is at -x). Fingers forward (+y), palms facing across x, thumbs
# up (+z): proper rotations for both.
_RIGHT_AXES = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]).T
_LEFT_AXES = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]).T


def smooth_levels(steps: Sequence[tuple[float, float]], t, loop: bool = True) -> np.ndarray:
    """The level at times t (scalar or array, s) of (level, seconds) steps: each step moves by a
    smoothstep from the previous step's level to its own over its seconds (zero velocity at both
    ends, so the curve is C1); the first step holds its level. loop: t modulo the total (C1 at
    the loop where the last level is the first), else clamped to the span."""
    levels = np.array([float(level) for level, _ in steps])
    seconds = np.array([float(s) for _, s in steps])
    if len(steps) == 0 or not (np.isfinite(seconds).all() and (seconds > 0).all()):
        raise ValueError("steps: expected (level, seconds) entries with positive seconds")
    return smooth_steps(levels, seconds, t, loop)


class PairGlove(SimulatedGlove):
    """A simulated glove whose joint angles move between two poses by a level curve:
    angles(t) = rest + level(t) (push - rest), level from `smooth_levels(steps, t)`. Same samples
    as any SimulatedGlove (raw bytes through its calibration, each sample's `hand` the glove's),
    so it also works as a live source."""

    def __init__(self, rest_angles, push_angles, steps: Sequence[tuple[float, float]], *,
                 calibration: Calibration | None = None, rate_hz: float = 100.0,
                 hand: str | None = None):
        super().__init__("flat", loop=True, sensors=22, rate_hz=rate_hz, calibration=calibration,
                         hand=hand)
        self.rest_angles = np.asarray(rest_angles, np.float64)
        self.push_angles = np.asarray(push_angles, np.float64)
        if self.rest_angles.shape != (22,) or self.push_angles.shape != (22,):
            raise ValueError("rest_angles, push_angles: expected 22 joint angles each")
        self.steps = tuple((float(level), float(s)) for level, s in steps)
        smooth_levels(self.steps, 0.0)            # validates the steps now
        self.duration = float(sum(s for _, s in self.steps))

    def level_at(self, t) -> np.ndarray:
        return smooth_levels(self.steps, t, self.loop)

    def angles_at(self, t) -> np.ndarray:
        """22 joint angles (degrees) at t seconds (scalar or (m,) array)."""
        level = self.level_at(t)[..., None]
        return self.rest_angles + level * (self.push_angles - self.rest_angles)


def _cup(fraction: float) -> np.ndarray:
    flat = gesture_angles("flat")
    return flat + fraction * (gesture_angles("cup") - flat)


@dataclasses.dataclass
class _Hand:
    glove: PairGlove
    model: HandModel
    orientation: np.ndarray       # (4,) wrist quaternion w, x, y, z (fixed)
    rest_position: np.ndarray     # (3,) mm: the sensor's position at rest
    push_direction: np.ndarray    # (3,) mm of sensor travel per unit level


class SimulatedPair:
    """A left and a right simulated glove placed in one world frame (mm); see the module
    docstring. `grids_at(t)` -> {"left": grid, "right": grid}, HANDS order."""

    def __init__(self, *, gap_mm: float = GAP_MM, push_mm: float = PUSH_MM,
                 steps: Sequence[tuple[float, float]] = PUSH_STEPS,
                 calibrations: Mapping[str, Calibration] | None = None, size: float = 1.0):
        if not (np.isfinite(gap_mm) and gap_mm > 0):
            raise ValueError(f"gap_mm: expected a positive distance, got {gap_mm}")
        if not (np.isfinite(push_mm) and 0 <= push_mm < gap_mm):
            raise ValueError(f"push_mm: expected 0 <= push_mm < gap_mm ({gap_mm}), got {push_mm}")
        calibrations = dict(calibrations or {})
        unknown = set(calibrations) - set(HANDS)
        if unknown:
            raise ValueError(f"calibrations: unknown hands {sorted(unknown)}, expected {HANDS}")
        self.gap_mm, self.push_mm = float(gap_mm), float(push_mm)
        # The left glove holds (its level is 0 throughout: rest and push poses are the same).
        still = ((0.0, float(sum(s for _, s in steps))),)
        poses = {"left": (_cup(LEFT_CUP), _cup(LEFT_CUP), still),
                 "right": (_cup(RIGHT_CUP_REST), _cup(RIGHT_CUP_PUSH), steps)}
        axes = {"left": _LEFT_AXES, "right": _RIGHT_AXES}
        side = {"left": -1.0, "right": 1.0}
        self._hands: dict[str, _Hand] = {}
        for hand in HANDS:
            rest, push, hand_steps = poses[hand]
            glove = PairGlove(rest, push, hand_steps, calibration=calibrations.get(hand), hand=hand)
            model = HandModel(handedness=hand, size=size)
            q = matrix_to_quaternion(axes[hand])
            # Put the rest pose's palm centre at (side * gap / 2, -PALM_BEHIND_MM, 0): where the
            # sensor must be is that point less the palm centre placed at position 0.
            centre = model.joints(glove.calibration.angles(glove.raw_at(0.0)))["palm_center"]
            at_zero = model.place(centre[None], np.zeros(3), q)[0]
            target = np.array([side[hand] * 0.5 * self.gap_mm, -PALM_BEHIND_MM, 0.0])
            travel = np.array([-side[hand] * self.push_mm, 0.0, 0.0]) if hand == "right" \
                else np.zeros(3)
            self._hands[hand] = _Hand(glove, model, q, target - at_zero, travel)
        self.duration = self._hands["right"].glove.duration

    @classmethod
    def default(cls) -> SimulatedPair:
        """The built-in sequence (GAP_MM, PUSH_MM, PUSH_STEPS): 2.5 s, rest at t = 0."""
        return cls()

    @property
    def hands(self) -> tuple[str, ...]:
        return HANDS

    @property
    def models(self) -> dict[str, HandModel]:
        return {hand: h.model for hand, h in self._hands.items()}

    @property
    def calibrations(self) -> dict[str, Calibration]:
        return {hand: h.glove.calibration for hand, h in self._hands.items()}

    @property
    def gloves(self) -> dict[str, PairGlove]:
        return {hand: h.glove for hand, h in self._hands.items()}

    def level_at(self, t) -> np.ndarray:
        """The right hand's push at t: 0 at rest, 1 at the squeeze."""
        return self._hands["right"].glove.level_at(t)

    def poses_at(self, hand: str, t) -> tuple[np.ndarray, np.ndarray]:
        """(position (..., 3) mm, orientation (..., 4)) of `hand`'s wrist sensor at times t."""
        h = self._hand(hand)
        level = np.asarray(h.glove.level_at(t))[..., None]
        position = h.rest_position + level * h.push_direction
        return position, np.broadcast_to(h.orientation, position.shape[:-1] + (4,))

    def raw_at(self, hand: str, t) -> np.ndarray:
        """(..., 22) uint8: the raw sensor bytes `hand`'s glove sends at times t."""
        return self._hand(hand).glove.raw_at(t)

    def grids_at(self, t) -> dict[str, np.ndarray]:
        """{"left": grid, "right": grid} in world mm: (5, 5, 3) float64 for a scalar t, (m, 5, 5,
        3) for an array of times; raw bytes -> calibration -> hand model -> wrist pose."""
        out = {}
        for hand, h in self._hands.items():
            position, orientation = self.poses_at(hand, t)
            out[hand] = h.model.grid_from_raw(h.glove.raw_at(t), h.glove.calibration,
                                              position, orientation)
        return out

    def _hand(self, hand: str) -> _Hand:
        try:
            return self._hands[hand]
        except KeyError:
            raise ValueError(f"hand: expected one of {HANDS}, got {hand!r}") from None
