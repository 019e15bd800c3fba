"""Range checks of joint angles: which joints of a recording leave their physiological range, how
often and from which frame. Reported, never clipped: a value far outside its range is usually a
unit or sign mistake in an import (radians read as degrees, a negated flexion), and the user
should hear of it rather than have it quietly cut.

The ranges are the hand model's (`handsculpt.hand`, from devices.md), widened on each side by
`RANGE_MARGIN_DEG`: real hands pass the typical ranges a little (hyperextended fingers, a
loose thumb), and the check is for what no hand does.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .hand import SENSOR_NAMES, typical_range, expand_angles

__all__ = ["RANGE_MARGIN_DEG", "RangeViolation", "check_ranges", "joint_range"]

# Degrees beyond each end of a joint's typical range that still count as in range.
RANGE_MARGIN_DEG = 20.0


def joint_range(name: str) -> tuple[float, float]:
    """(low, high) degrees: the typical range of the joint `name` (one of hand.SENSOR_NAMES)."""
    if name not in SENSOR_NAMES:
        raise ValueError(f"joint: expected one of {', '.join(SENSOR_NAMES)}, got {name!r}")
    return typical_range(name)


@dataclasses.dataclass(frozen=True)
class RangeViolation:
    """One joint's frames outside its range widened by the margin."""

    joint: str
    count: int                   # frames outside
    first_frame: int             # index of the first of them
    low: float                   # the smallest and the largest angle recorded, degrees
    high: float
    range: tuple[float, float]   # the joint's typical range (without the margin)

    def __str__(self) -> str:
        lo, hi = self.range
        return (f"{self.joint}: {self.count} frame(s) outside {lo:g}..{hi:g} deg "
                f"(±{RANGE_MARGIN_DEG:g} margin), first at frame {self.first_frame}, "
                f"recorded {self.low:.4g}..{self.high:.4g} deg")

    def to_dict(self) -> dict:
        return {"joint": self.joint, "count": self.count, "first_frame": self.first_frame,
                "low": self.low, "high": self.high, "range": list(self.range)}


def check_ranges(angles, joints=None, margin: float = RANGE_MARGIN_DEG) -> list[RangeViolation]:
    """The joints of `angles` ((n, 18) or (n, 22) degrees, the hand model's order) with frames
    outside their range widened by `margin`, in sensor order. `joints` limits the check to those
    names (the sensors a recording gave: the others hold the neutral value). Non-finite angles
    count as outside."""
    a = expand_angles(np.atleast_2d(np.asarray(angles, dtype=np.float64)))
    if a.ndim != 2:
        raise ValueError(f"angles: expected shape (n, 18) or (n, 22), got {np.shape(angles)}")
    if not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin: expected a finite number >= 0, got {margin}")
    wanted = SENSOR_NAMES if joints is None else tuple(joints)
    for name in wanted:
        joint_range(name)
    out = []
    for k, name in enumerate(SENSOR_NAMES):
        if name not in wanted or len(a) == 0:
            continue
        lo, hi = typical_range(name)
        column = a[:, k]
        bad = ~((column >= lo - margin) & (column <= hi + margin))
        if bad.any():
            finite = column[np.isfinite(column)]
            out.append(RangeViolation(
                joint=name, count=int(bad.sum()), first_frame=int(np.argmax(bad)),
                low=float(finite.min()) if len(finite) else float("nan"),
                high=float(finite.max()) if len(finite) else float("nan"), range=(lo, hi)))
    return out
