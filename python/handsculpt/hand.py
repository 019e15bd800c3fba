"""The hand model (paper §3.1): glove sensors -> joint angles -> joint positions -> the 5x5 grid.

Three steps, each vectorised over frames:

1. `Calibration`: raw sensor bytes to joint angles in degrees, per sensor
   angle = gain * (raw - offset), or a piecewise-linear table. JSON in and out, a default for an
   average hand, and `Calibration.from_poses` solving each sensor's gain and offset from two held
   poses (flat hand and fist).
2. `HandModel.grid`: forward kinematics of a five-finger hand with the adult bone lengths of
   Buryanov & Kotiuk (2010), scaled by `size`, for a right or a left hand. 18-sensor gloves do
   not measure the DIP joints; they are predicted as 2/3 of the PIP (the paper's "fingertips
   predicted" step). The grid's rows are thumb, index, middle, ring, little; its columns run from
   the palm to the fingertip: the point 2/3 of the way from the wrist to the finger's first joint
   (MCP; for the thumb the CMC), that joint, the next two (PIP, DIP; thumb MCP, IP), the tip.
3. `HandModel.place`: the tracker's wrist pose (position in its units, orientation quaternion
   (w, x, y, z)) puts the grid in the world, through the sensor's mounting offset on the hand.

Hand frame (millimetres): the wrist at the origin, +y towards the fingers, +z out of the palm;
+x is radial (towards the thumb) for a right hand, and the left hand is its mirror image
(x -> -x). With rows ordered thumb to little finger, the hand surface's normal S_u x S_v then
points out of the back of a right hand and out of the palm of a left one: `palm_sign` is the
factor that turns it towards the palm.

Joint angles use the 22-sensor CyberGlove order (an 18-sensor glove's angles are expanded):
 0 thumb rotation (CMC)  1 thumb MCP  2 thumb IP  3 thumb abduction
 4 index MCP  5 index PIP  6 index DIP
 7 middle MCP  8 middle PIP  9 middle DIP  10 middle-index abduction
11 ring MCP  12 ring PIP  13 ring DIP  14 ring-middle abduction
15 little MCP  16 little PIP  17 little DIP  18 little-ring abduction
19 palm arch  20 wrist pitch  21 wrist yaw
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from .rotations import MAX_COORDINATE, normalize, quaternion_to_matrix

__all__ = [
    "Calibration",
    "GESTURES",
    "HandModel",
    "NEUTRAL_ANGLES",
    "SENSOR_NAMES",
    "expand_angles",
    "gesture_angles",
]

SENSOR_NAMES = (
    "thumb_rotation", "thumb_mcp", "thumb_ip", "thumb_abduction",
    "index_mcp", "index_pip", "index_dip",
    "middle_mcp", "middle_pip", "middle_dip", "middle_index_abduction",
    "ring_mcp", "ring_pip", "ring_dip", "ring_middle_abduction",
    "little_mcp", "little_pip", "little_dip", "little_ring_abduction",
    "palm_arch", "wrist_pitch", "wrist_yaw",
)
# Positions of the DIP sensors in the 22-sensor order, which an 18-sensor glove lacks.
DIP_SENSORS = (6, 9, 13, 17)
PIP_OF_DIP = {6: 5, 9: 8, 13: 12, 17: 16}
SENSORS_18 = tuple(k for k in range(22) if k not in DIP_SENSORS)
# The usual coupling of the DIP to the PIP joint in natural motion.
DIP_PIP_RATIO = 2.0 / 3.0

# Typical joint ranges in degrees (devices.md; the thumb's from the same sources' glove defaults).
_RANGES = {
    "thumb_rotation": (0.0, 60.0), "thumb_mcp": (0.0, 60.0), "thumb_ip": (0.0, 80.0),
    "thumb_abduction": (0.0, 60.0),
    "mcp": (0.0, 90.0), "pip": (0.0, 100.0), "dip": (0.0, 70.0), "abduction": (0.0, 50.0),
    "palm_arch": (0.0, 40.0), "wrist_pitch": (-30.0, 40.0), "wrist_yaw": (-30.0, 10.0),
}
# Raw bytes an average hand spans over each joint's range (the default calibration).
_DEFAULT_RAW_SPAN = (40.0, 220.0)

# Bone lengths of an adult hand in mm (Buryanov & Kotiuk 2010): metacarpal, proximal, middle,
# distal; the thumb has no middle phalanx.
BONES_MM = {
    "thumb": (46.22, 31.57, 0.0, 21.67),
    "index": (68.12, 39.78, 22.38, 15.82),
    "middle": (64.60, 44.63, 26.33, 17.40),
    "ring": (58.00, 41.37, 25.65, 17.30),
    "little": (53.69, 32.57, 18.11, 15.96),
}
# Soft tissue beyond the distal bone to the fingertip (devices.md: 4-6 mm).
FINGERTIP_TISSUE_MM = 5.0
# The largest `size` a HandModel takes: a hand a hundred kilometres long. Its grid (about 200 mm
# x size) then stays well inside MAX_COORDINATE, so a hostile hand_model cannot push a grid past
# float32's range.
MAX_HAND_SIZE = 1e6
# Where each finger's metacarpal starts at the wrist (x, mm, right hand) and its direction in
# the palm (degrees towards the thumb): the metacarpals fan out slightly from the carpus.
_METACARPAL_BASE_X = {"index": 10.0, "middle": 0.0, "ring": -9.0, "little": -17.0}
_METACARPAL_ANGLE = {"index": 8.0, "middle": 0.0, "ring": -8.0, "little": -16.0}
# Share of the palm arch each finger's metacarpal takes (the arch cups the ulnar side).
_ARCH_SHARE = {"index": 0.0, "middle": 0.0, "ring": 0.5, "little": 1.0}
# Each finger's first flexion sensor (MCP; PIP and DIP follow), in the 22-sensor order.
_FLEX_SENSORS = {"index": 4, "middle": 7, "ring": 11, "little": 15}
# The thumb's carpometacarpal joint (mm, right hand) and its metacarpal's rest direction.
_THUMB_CMC = np.array([22.0, 14.0, 0.0])
_THUMB_REST_ANGLE = 45.0  # degrees from +y towards the thumb side, in the palm plane
# Fraction of the way from the wrist to each finger's first joint of grid column 0 (paper §3.1).
FIRST_JOINT_FRACTION = 2.0 / 3.0

FINGERS = ("thumb", "index", "middle", "ring", "little")


def typical_range(name: str) -> tuple[float, float]:
    """(low, high): the typical range in degrees of the joint `name` (one of SENSOR_NAMES)."""
    if name in _RANGES:
        return _RANGES[name]
    return _RANGES[name.rsplit("_", 1)[-1]]


def expand_angles(angles: np.ndarray) -> np.ndarray:
    """(..., 18) or (..., 22) joint angles -> (..., 22); an 18-sensor glove's DIP joints are
    predicted as 2/3 of the PIP."""
    angles = np.asarray(angles, dtype=np.float64)
    if angles.shape[-1] == 22:
        return angles
    if angles.shape[-1] != 18:
        raise ValueError(f"angles: expected 18 or 22 per frame, got shape {angles.shape}")
    full = np.zeros(angles.shape[:-1] + (22,))
    full[..., SENSORS_18] = angles
    for dip, pip in PIP_OF_DIP.items():
        full[..., dip] = DIP_PIP_RATIO * full[..., pip]
    return full


# ---------------------------------------------------------------------------------------------
# Calibration


@dataclasses.dataclass
class Calibration:
    """Raw sensor bytes -> joint angles in degrees.

    angle = gain * (raw - offset) per sensor, or, for sensors with a table, linear interpolation
    in (raw, angle) breakpoints (clamped at the ends).
    """

    gain: np.ndarray                 # (sensors,) degrees per raw unit
    offset: np.ndarray               # (sensors,) raw value at 0 degrees
    tables: dict[int, tuple[np.ndarray, np.ndarray]] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        self.gain = np.asarray(self.gain, dtype=np.float64)
        self.offset = np.asarray(self.offset, dtype=np.float64)
        if self.gain.ndim != 1 or self.gain.shape[0] not in (18, 22):
            raise ValueError(f"gain: expected 18 or 22 values, got shape {self.gain.shape}")
        if self.offset.shape != self.gain.shape:
            raise ValueError(f"offset: expected shape {self.gain.shape}, got {self.offset.shape}")
        if not (np.isfinite(self.gain).all() and np.isfinite(self.offset).all()):
            raise ValueError("gain, offset: every value must be finite")
        tables = {}
        for k, (raws, degrees) in dict(self.tables).items():
            k = int(k)
            raws, degrees = np.asarray(raws, np.float64), np.asarray(degrees, np.float64)
            if not 0 <= k < self.sensors:
                raise ValueError(f"tables: sensor {k} is outside 0..{self.sensors - 1}")
            if raws.ndim != 1 or raws.shape != degrees.shape or len(raws) < 2:
                raise ValueError(f"tables[{k}]: expected two equal-length lists of 2 or more")
            if not np.all(np.diff(raws) > 0):
                raise ValueError(f"tables[{k}]: raw breakpoints must strictly increase")
            tables[k] = (raws, degrees)
        self.tables = tables

    @property
    def sensors(self) -> int:
        return int(self.gain.shape[0])

    def angles(self, raw) -> np.ndarray:
        """(..., sensors) raw values (uint8 or float) -> (..., sensors) degrees."""
        raw = np.asarray(raw, dtype=np.float64)
        if raw.shape[-1:] != (self.sensors,):
            raise ValueError(f"raw: expected {self.sensors} sensors per frame, got shape {raw.shape}")
        out = self.gain * (raw - self.offset)
        for k, (raws, degrees) in self.tables.items():
            out[..., k] = np.interp(raw[..., k], raws, degrees)
        return out

    def raw(self, angles) -> np.ndarray:
        """The inverse for the linear part: degrees -> raw bytes (rounded, clipped to 1..255),
        as a glove would send them (the simulated glove uses it)."""
        angles = np.asarray(angles, dtype=np.float64)
        if angles.shape[-1:] != (self.sensors,):
            raise ValueError(f"angles: expected {self.sensors} per frame, got shape {angles.shape}")
        with np.errstate(divide="ignore", invalid="ignore"):
            raw = np.where(self.gain != 0, angles / self.gain + self.offset, self.offset)
        for k, (raws, degrees) in self.tables.items():
            order = np.argsort(degrees)
            raw[..., k] = np.interp(angles[..., k], degrees[order], raws[order])
        return np.clip(np.rint(raw), 1, 255).astype(np.uint8)

    @classmethod
    def default(cls, sensors: int = 22) -> "Calibration":
        """An average hand: each joint's typical range spread over raw 40..220."""
        if sensors not in (18, 22):
            raise ValueError(f"sensors: expected 18 or 22, got {sensors}")
        names = [SENSOR_NAMES[k] for k in (range(22) if sensors == 22 else SENSORS_18)]
        lo_raw, hi_raw = _DEFAULT_RAW_SPAN
        gain, offset = [], []
        for name in names:
            lo, hi = typical_range(name)
            g = (hi - lo) / (hi_raw - lo_raw)
            gain.append(g)
            offset.append(lo_raw - lo / g)
        return cls(np.array(gain), np.array(offset))

    @classmethod
    def from_poses(cls, flat_raw, fist_raw, *, flat_angles=None, fist_angles=None,
                   base: "Calibration | None" = None) -> "Calibration":
        """Solves each sensor's gain and offset from two held poses.

        flat_raw, fist_raw: (sensors,) raw values, or (frames, sensors) averaged over frames.
        The poses' angles default to GESTURES["flat"] and GESTURES["fist"]. A sensor whose angle
        or raw value does not change between the poses keeps `base`'s gain (default: the
        average hand) and takes its offset from the flat pose.
        """
        flat = np.asarray(flat_raw, np.float64)
        fist = np.asarray(fist_raw, np.float64)
        flat = flat.mean(axis=0) if flat.ndim == 2 else flat
        fist = fist.mean(axis=0) if fist.ndim == 2 else fist
        if flat.shape != fist.shape or flat.shape[0] not in (18, 22):
            raise ValueError(f"flat_raw, fist_raw: expected 18 or 22 sensors each, got "
                             f"{flat.shape} and {fist.shape}")
        sensors = flat.shape[0]
        pick = list(range(22)) if sensors == 22 else list(SENSORS_18)
        a_flat = np.asarray(GESTURES["flat"] if flat_angles is None else flat_angles, np.float64)
        a_fist = np.asarray(GESTURES["fist"] if fist_angles is None else fist_angles, np.float64)
        a_flat = a_flat[pick] if a_flat.shape[0] == 22 and sensors == 18 else a_flat
        a_fist = a_fist[pick] if a_fist.shape[0] == 22 and sensors == 18 else a_fist
        if a_flat.shape != (sensors,) or a_fist.shape != (sensors,):
            raise ValueError(f"flat_angles, fist_angles: expected {sensors} angles each")
        base = base or cls.default(sensors)
        gain = base.gain.copy()
        d_angle, d_raw = a_fist - a_flat, fist - flat
        solvable = (np.abs(d_angle) >= 1.0) & (np.abs(d_raw) >= 1.0)
        gain[solvable] = d_angle[solvable] / d_raw[solvable]
        offset = flat - a_flat / gain
        return cls(gain, offset)

    def to_dict(self) -> dict:
        return {
            "sensors": self.sensors,
            "gain": self.gain.tolist(),
            "offset": self.offset.tolist(),
            "tables": {str(k): [r.tolist(), d.tolist()] for k, (r, d) in self.tables.items()},
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Calibration":
        try:
            gain, offset = data["gain"], data["offset"]
        except (KeyError, TypeError) as exc:
            raise ValueError(f"calibration: missing field {exc}") from None
        tables = {int(k): (v[0], v[1]) for k, v in dict(data.get("tables", {})).items()}
        return cls(np.asarray(gain, np.float64), np.asarray(offset, np.float64), tables)

    def save(self, path: str | Path) -> None:
        # UTF-8 and LF on every system (text mode would write CRLF on Windows).
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n", encoding="utf-8",
                              newline="\n")

    @classmethod
    def load(cls, path: str | Path) -> "Calibration":
        try:
            # utf-8-sig: Windows tools (PowerShell 5, Notepad before 2019) may add a BOM.
            data = json.loads(Path(path).read_text(encoding="utf-8-sig"))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not a calibration JSON file ({exc})") from None
        try:
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------------------------------
# Gestures


def _pose(*, mcp=0.0, pip=0.0, dip=None, abduction=(10.0, 8.0, 10.0), thumb=(0.0, 0.0, 0.0, 10.0),
          arch=0.0, fingers=None) -> np.ndarray:
    """22 angles from per-finger flexions. thumb = (rotation, MCP, IP, abduction); fingers
    optionally overrides (mcp, pip, dip) for index, middle, ring, little."""
    a = np.zeros(22)
    a[0:4] = thumb
    flex = fingers or [(mcp, pip, DIP_PIP_RATIO * pip if dip is None else dip)] * 4
    for (m, p, d), k in zip(flex, (4, 7, 11, 15)):
        a[k], a[k + 1], a[k + 2] = m, p, d
    a[10], a[14], a[18] = abduction
    a[19] = arch
    return a


GESTURES: dict[str, np.ndarray] = {
    "flat": _pose(),
    "cup": _pose(mcp=30, pip=30, dip=20, abduction=(5, 5, 5), thumb=(30, 20, 20, 40), arch=20),
    "grasp": _pose(mcp=50, pip=60, dip=40, abduction=(5, 4, 5), thumb=(45, 30, 30, 50), arch=25),
    "pinch": _pose(fingers=[(45, 50, 30), (20, 25, 15), (15, 20, 12), (10, 15, 10)],
                   abduction=(5, 5, 5), thumb=(60, 30, 20, 50), arch=10),
    "point": _pose(fingers=[(0, 0, 0), (85, 100, 65), (85, 100, 65), (85, 100, 65)],
                   abduction=(5, 0, 0), thumb=(40, 40, 50, 20), arch=20),
    "fist": _pose(mcp=90, pip=100, dip=70, abduction=(0, 0, 0), thumb=(50, 50, 60, 30), arch=30),
}


# The hand model's neutral pose (degrees, SENSOR_NAMES order): the angle a sensor takes when a
# recording does not measure it. The flat gesture, because it is the pose the model's bones and the
# grid are defined in (every flexion 0, the fingers' small natural spread, the thumb slightly
# abducted), the rest pose a calibration starts from (`Calibration.from_poses`), and a joint
# held there bends nothing the recording did not bend. Read-only: it is shared.
NEUTRAL_ANGLES = GESTURES["flat"].copy()
NEUTRAL_ANGLES.flags.writeable = False


def gesture_angles(name: str) -> np.ndarray:
    """The 22 joint angles (degrees) of a named gesture: flat, cup, grasp, pinch, point, fist."""
    try:
        return GESTURES[name].copy()
    except KeyError:
        raise ValueError(f"gesture: expected one of {', '.join(GESTURES)}, got {name!r}") from None


# ---------------------------------------------------------------------------------------------
# Forward kinematics


UNIT_MM = {"mm": 1.0, "cm": 10.0, "in": 25.4, "m": 1000.0}


@dataclasses.dataclass
class HandModel:
    """Forward kinematics from joint angles to the 5x5 hand grid (millimetres)."""

    handedness: str = "right"        # "right" or "left"
    size: float = 1.0                # scale of every bone length (1 = the average adult)
    # Where the tracker's sensor sits on the hand, in the hand frame (mm), and how it is turned
    # (quaternion w, x, y, z, from the hand frame to the sensor's). Default: on the back of the
    # hand over the wrist, 15 mm out of the back, axes aligned with the hand's.
    mount_position: tuple[float, float, float] = (0.0, 0.0, -15.0)
    mount_orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)

    def __post_init__(self):
        if self.handedness not in ("right", "left"):
            raise ValueError(f"handedness: expected 'right' or 'left', got {self.handedness!r}")
        if not (np.isfinite(self.size) and 0 < self.size <= MAX_HAND_SIZE):
            raise ValueError(f"size: expected a positive number up to {MAX_HAND_SIZE:g}, "
                             f"got {self.size}")
        mp = np.asarray(self.mount_position, np.float64)
        mq = np.asarray(self.mount_orientation, np.float64)
        if mp.shape != (3,) or not np.isfinite(mp).all():
            raise ValueError(f"mount_position: expected 3 finite numbers, got {self.mount_position}")
        if np.abs(mp).max() > MAX_COORDINATE:
            raise ValueError(f"mount_position: {mp.tolist()} mm is beyond ±{MAX_COORDINATE:g} mm")
        if mq.shape != (4,) or not np.isfinite(mq).all() or not np.any(mq):
            raise ValueError("mount_orientation: expected a non-zero quaternion (w, x, y, z)")
        self.mount_position = tuple(float(x) for x in mp)
        # normalize copes with any finite length (a plain norm overflows past ~1e154 and turns
        # the quaternion into zeros).
        self.mount_orientation = tuple(float(x) for x in normalize(mq))

    @property
    def palm_sign(self) -> float:
        """+1 where the surface normal S_u x S_v already points out of the palm (left hand),
        -1 where it points out of the back (right hand)."""
        return -1.0 if self.handedness == "right" else 1.0

    # --- joint positions ----------------------------------------------------------------------

    def joints(self, angles) -> dict[str, np.ndarray]:
        """Joint positions in the hand frame for (..., 18 or 22) angles in degrees.

        Returns arrays with the frames' leading shape: "grid" (..., 5, 5, 3), "wrist" (..., 3),
        "palm_center" (..., 3): the midpoint of the wrist and the mean of the four finger
        MCP joints (the paper deduces the palm centre from the wrist and these joints).
        """
        a = expand_angles(angles)
        if a.ndim == 1:                       # one frame (the live path): plain floats
            return self._joints_one(a)
        lead = a.shape[:-1]
        grid = np.zeros(lead + (5, 5, 3))
        z_axis = np.broadcast_to([0.0, 0.0, 1.0], lead + (3,))
        s = self.size
        arch = a[..., 19]
        yaw = {"middle": np.zeros(lead), "index": a[..., 10], "ring": -a[..., 14],
               "little": -(a[..., 14] + a[..., 18])}
        for row, finger in enumerate(FINGERS[1:], start=1):
            meta, prox, mid, dist = (s * L for L in BONES_MM[finger])
            phi = np.radians(_METACARPAL_ANGLE[finger])
            base = np.array([s * _METACARPAL_BASE_X[finger], 0.0, 0.0])
            knuckle = base + meta * np.array([np.sin(phi), np.cos(phi), 0.0])
            knuckle = np.broadcast_to(knuckle, lead + (3,))
            psi = np.radians(yaw[finger])[..., None]
            forward = np.concatenate([np.sin(psi), np.cos(psi), np.zeros_like(psi)], axis=-1)
            palmar = z_axis
            beta = _ARCH_SHARE[finger] * arch
            if _ARCH_SHARE[finger]:
                knuckle = _arch(knuckle, beta)
                forward = _arch(forward, beta)
                palmar = _arch(palmar, beta)
            alpha = np.zeros(lead)
            point = knuckle
            grid[..., row, 0, :] = FIRST_JOINT_FRACTION * knuckle
            grid[..., row, 1, :] = knuckle
            first = _FLEX_SENSORS[finger]
            for col, (joint, length) in enumerate(zip(range(first, first + 3), (prox, mid, dist)),
                                                  start=2):
                alpha = alpha + np.radians(a[..., joint])
                if col == 4:
                    length = length + s * FINGERTIP_TISSUE_MM
                direction = np.cos(alpha)[..., None] * forward + np.sin(alpha)[..., None] * palmar
                point = point + length * direction
                grid[..., row, col, :] = point

        # The thumb: metacarpal from the CMC, lifted out of the palm by the abduction; its
        # flexion plane turned about the metacarpal by the CMC rotation (opposition).
        meta, prox, _, dist = (s * L for L in BONES_MM["thumb"])
        cmc = np.broadcast_to(s * _THUMB_CMC, lead + (3,))
        rest = np.radians(_THUMB_REST_ANGLE)
        m0 = np.array([np.sin(rest), np.cos(rest), 0.0])
        bend0 = np.array([-np.cos(rest), np.sin(rest), 0.0])  # in the palm, towards the fingers
        abd = np.radians(a[..., 3])[..., None]
        m = np.cos(abd) * m0 + np.sin(abd) * z_axis
        # The bend direction, perpendicular to m: in-plane part, then towards the palm.
        lift = np.cross(m, bend0)
        lift = lift * np.sign(lift[..., 2:3] + 1e-12)  # the side out of the palm
        b_in = bend0 - np.sum(bend0 * m, axis=-1, keepdims=True) * m
        b_in /= np.linalg.norm(b_in, axis=-1, keepdims=True)
        lift = lift / np.linalg.norm(lift, axis=-1, keepdims=True)
        rot = np.radians(a[..., 0])[..., None]
        bend = np.cos(rot) * b_in + np.sin(rot) * lift
        mcp = cmc + meta * m
        t1 = np.radians(a[..., 1])[..., None]
        t2 = t1 + np.radians(a[..., 2])[..., None]
        ip = mcp + prox * (np.cos(t1) * m + np.sin(t1) * bend)
        tip = ip + (dist + s * FINGERTIP_TISSUE_MM) * (np.cos(t2) * m + np.sin(t2) * bend)
        grid[..., 0, 0, :] = FIRST_JOINT_FRACTION * cmc
        grid[..., 0, 1, :] = cmc
        grid[..., 0, 2, :] = mcp
        grid[..., 0, 3, :] = ip
        grid[..., 0, 4, :] = tip

        wrist = np.zeros(lead + (3,))
        palm_center = 0.5 * (wrist + grid[..., 1:, 1, :].mean(axis=-2))
        if self.handedness == "left":
            mirror = np.array([-1.0, 1.0, 1.0])
            grid, palm_center = grid * mirror, palm_center * mirror
        return {"grid": grid, "wrist": wrist, "palm_center": palm_center}

    def _joints_one(self, a: np.ndarray) -> dict[str, np.ndarray]:
        """joints() of one frame of 22 angles with Python floats: the same model, without the
        per-call cost of some three hundred small numpy operations (about 10x faster for one
        frame; test_hand.py compares both on random poses)."""
        sin, cos, rad = math.sin, math.cos, math.radians
        d = [rad(x) for x in a.tolist()]
        s = self.size
        out = [0.0] * 75                       # (5, 5, 3), row-major
        mcp_sum = [0.0, 0.0, 0.0]              # the four finger MCP joints (palm centre)
        arch = d[19]
        yaw = {"middle": 0.0, "index": d[10], "ring": -d[14], "little": -(d[14] + d[18])}
        for row, finger in enumerate(FINGERS[1:], start=1):
            meta, prox, mid, dist = (s * L for L in BONES_MM[finger])
            phi = rad(_METACARPAL_ANGLE[finger])
            kx, ky, kz = s * _METACARPAL_BASE_X[finger] + meta * sin(phi), meta * cos(phi), 0.0
            psi = yaw[finger]
            fx, fy, fz = sin(psi), cos(psi), 0.0
            px, py, pz = 0.0, 0.0, 1.0
            share = _ARCH_SHARE[finger]
            if share:
                c, n = cos(share * arch), sin(share * arch)
                kx, kz = kx * c + kz * n, -kx * n + kz * c
                fx, fz = fx * c + fz * n, -fx * n + fz * c
                px, pz = px * c + pz * n, -px * n + pz * c
            k = row * 15
            mcp_sum[0] += kx
            mcp_sum[1] += ky
            mcp_sum[2] += kz
            out[k:k + 6] = (FIRST_JOINT_FRACTION * kx, FIRST_JOINT_FRACTION * ky,
                            FIRST_JOINT_FRACTION * kz, kx, ky, kz)
            alpha, x, y, z = 0.0, kx, ky, kz
            first = _FLEX_SENSORS[finger]
            for col, length in ((2, prox), (3, mid), (4, dist + s * FINGERTIP_TISSUE_MM)):
                alpha += d[first + col - 2]
                ca, sa = cos(alpha), sin(alpha)
                x += length * (ca * fx + sa * px)
                y += length * (ca * fy + sa * py)
                z += length * (ca * fz + sa * pz)
                out[k + 3 * col:k + 3 * col + 3] = (x, y, z)

        meta, prox, _, dist = (s * L for L in BONES_MM["thumb"])
        cx, cy, cz = (s * float(v) for v in _THUMB_CMC)
        rest = rad(_THUMB_REST_ANGLE)
        m0x, m0y = sin(rest), cos(rest)
        b0x, b0y = -cos(rest), sin(rest)
        ca, sa = cos(d[3]), sin(d[3])
        mx, my, mz = ca * m0x, ca * m0y, sa
        # lift = m x bend0 (bend0 has no z), turned out of the palm; b_in = bend0 without m.
        lx, ly, lz = -mz * b0y, mz * b0x, mx * b0y - my * b0x
        side = 1.0 if lz + 1e-12 > 0 else (-1.0 if lz + 1e-12 < 0 else 0.0)
        lx, ly, lz = side * lx, side * ly, side * lz
        dot = b0x * mx + b0y * my
        bx, by, bz = b0x - dot * mx, b0y - dot * my, -dot * mz
        norm = math.sqrt(bx * bx + by * by + bz * bz)
        bx, by, bz = bx / norm, by / norm, bz / norm
        norm = math.sqrt(lx * lx + ly * ly + lz * lz)
        lx, ly, lz = lx / norm, ly / norm, lz / norm
        cr, sr = cos(d[0]), sin(d[0])
        ex, ey, ez = cr * bx + sr * lx, cr * by + sr * ly, cr * bz + sr * lz   # the bend
        ux, uy, uz = cx + meta * mx, cy + meta * my, cz + meta * mz            # MCP
        t1, t2 = d[1], d[1] + d[2]
        c1, s1, c2, s2 = cos(t1), sin(t1), cos(t2), sin(t2)
        ix, iy, iz = (ux + prox * (c1 * mx + s1 * ex), uy + prox * (c1 * my + s1 * ey),
                      uz + prox * (c1 * mz + s1 * ez))
        tip = dist + s * FINGERTIP_TISSUE_MM
        out[0:15] = (FIRST_JOINT_FRACTION * cx, FIRST_JOINT_FRACTION * cy,
                     FIRST_JOINT_FRACTION * cz, cx, cy, cz, ux, uy, uz, ix, iy, iz,
                     ix + tip * (c2 * mx + s2 * ex), iy + tip * (c2 * my + s2 * ey),
                     iz + tip * (c2 * mz + s2 * ez))

        if self.handedness == "left":
            out[0::3] = [-x for x in out[0::3]]
            mcp_sum[0] = -mcp_sum[0]
        grid = np.array(out, dtype=np.float64).reshape(5, 5, 3)
        palm_center = np.array([0.125 * x for x in mcp_sum])
        return {"grid": grid, "wrist": np.zeros(3), "palm_center": palm_center}

    def grid(self, angles, position=None, orientation=None, units: str = "mm") -> np.ndarray:
        """(..., 5, 5, 3) hand grid in mm: in the hand frame, or placed by the tracker's pose
        (position (..., 3) in `units`, orientation (..., 4) quaternion w, x, y, z)."""
        local = self.joints(angles)["grid"]
        if position is None and orientation is None:
            return local
        return self.place(local, position, orientation, units)

    def grid_from_raw(self, raw, calibration: Calibration, position=None, orientation=None,
                      units: str = "mm") -> np.ndarray:
        """Raw glove bytes -> placed (..., 5, 5, 3) grids, through `calibration`."""
        return self.grid(calibration.angles(raw), position, orientation, units)

    def place(self, points, position=None, orientation=None, units: str = "mm") -> np.ndarray:
        """Hand-frame points (..., k, 3) or (..., 5, 5, 3) -> world mm, through the sensor mount.

        world = p + R(q) R_m^T (x - m): the sensor reports its own pose p, q; the mount says
        where the sensor sits on the hand (m) and how it is turned (R_m).
        """
        if units not in UNIT_MM:
            raise ValueError(f"units: expected one of {', '.join(UNIT_MM)}, got {units!r}")
        points = np.asarray(points, np.float64)
        lead = points.shape[:-3] if points.ndim >= 3 and points.shape[-3:-1] == (5, 5) else points.shape[:-2]
        p = np.zeros(lead + (3,)) if position is None else np.asarray(position, np.float64) * UNIT_MM[units]
        q = np.broadcast_to([1.0, 0.0, 0.0, 0.0], lead + (4,)) if orientation is None \
            else np.asarray(orientation, np.float64)
        if p.shape[-1] != 3 or q.shape[-1] != 4:
            raise ValueError(f"position, orientation: expected (..., 3) and (..., 4), got "
                             f"{p.shape} and {q.shape}")
        if not (np.isfinite(p).all() and np.isfinite(q).all()):
            raise ValueError("position, orientation: every value must be finite")
        if p.size and np.abs(p).max() > MAX_COORDINATE:
            raise ValueError(f"position: {np.abs(p).max():g} mm is beyond ±{MAX_COORDINATE:g} mm, "
                             "the largest position a hand grid can take")
        if np.any(~np.any(q, axis=-1)):
            raise ValueError("orientation: a zero quaternion")
        mount = np.asarray(self.mount_position)
        if self.handedness == "left":
            mount = mount * [-1.0, 1.0, 1.0]
        rm_t = quaternion_to_matrix(np.asarray(self.mount_orientation)).T
        local = (points - mount) @ rm_t.T
        r = quaternion_to_matrix(q)
        flat = local.reshape(lead + (-1, 3))
        world = np.einsum("...ij,...kj->...ki", r, flat) + p[..., None, :]
        return world.reshape(points.shape)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self) | {"mount_position": list(self.mount_position),
                                           "mount_orientation": list(self.mount_orientation)}

    @classmethod
    def from_dict(cls, data: dict) -> "HandModel":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"hand_model: unknown fields {sorted(unknown)}")
        return cls(**data)


def _arch(v: np.ndarray, degrees: np.ndarray) -> np.ndarray:
    """The palm arch: rotates (..., 3) vectors about +y so that -x (the ulnar side of a right
    hand) moves towards +z (out of the palm), by per-frame angles."""
    b = np.radians(degrees)[..., None]
    c, s = np.cos(b), np.sin(b)
    x, y, z = v[..., 0:1], v[..., 1:2], v[..., 2:3]
    return np.concatenate([x * c + z * s, np.broadcast_to(y, x.shape), -x * s + z * c], axis=-1)
