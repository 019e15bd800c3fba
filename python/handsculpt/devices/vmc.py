"""Hand joints from a VMC-protocol performer app (Virtual Motion Capture, VSeeFace, webcam and Leap
bridges): OSC over UDP, by default to 127.0.0.1:39539, the marionette's port.

`VmcHand` is a `LiveSource` built on `osc_receiver.OscReceiver` (the socket and the hardened
datagram and bundle walk it shares with `osc.OscHand`). It keeps the newest pose of every bone it
uses and, by forward kinematics down the avatar's skeleton, turns each hand into a `JointsSample`
in the "mediapipe21" layout, in millimetres, with `hand` "left" or "right".

Messages (protocol.vmc.info, marionette spec)
---------------------------------------------
``/VMC/Ext/Bone/Pos s:name f:px py pz f:qx qy qz qw``
    A Unity HumanBodyBones bone's local position (metres) and local rotation (a quaternion, x y z
    w) relative to its parent bone, in Unity's left-handed, Y-up frame.
``/VMC/Ext/Root/Pos s:name f:px py pz f:qx qy qz qw [f: scale x y z, offset x y z]``
    The avatar root's pose, the parent of Hips (treated as local to the world, as the spec
    recommends). The v2.1 scale and offset for MR compositing are accepted and ignored. Before a
    root pose arrives the root is the identity.
``/VMC/Ext/OK ...``, ``/VMC/Ext/T ...``
    Model-loaded state and the sender's clock: accepted; each ends a frame (below).
Any other address (blend shapes, cameras, devices, ...) is ignored: it is not an error. So is a
Bone/Pos of a bone no hand uses (legs, head, eyes).

A bone message whose arguments are not a name then 7 numbers (Root/Pos: at least 7), a number that
is not finite or beyond ±`MAX_COORDINATE`, a zero quaternion, a malformed datagram (the checks of
`osc_wire`), and a finished hand whose joints land beyond ±MAX_COORDINATE mm, are counted in
`stats.corrupt_frames` with the reason in `stats.last_error`; nothing is raised into the caller.

The skeleton (Unity's HumanBodyBones parents, as HumanTrait.GetParentBone gives them)
----------------------------------------------------------------------------------------
root -> Hips -> Spine -> Chest -> UpperChest (optional: used when the sender sends it) ->
<Side>Shoulder -> <Side>UpperArm -> <Side>LowerArm -> <Side>Hand -> for each finger of Thumb,
Index, Middle, Ring, Little: <Side><Finger>Proximal -> Intermediate -> Distal, each Proximal a
child of the Hand. <Side> is Left or Right. A bone's world pose is its parent's composed with its
local pose: R = R_parent R_local, P = P_parent + R_parent p_local.

Frames and units
----------------
The composition is done in Unity's own coordinates (the quaternion algebra and its matrices are
the same formulas whatever the handedness), then each world point (x, y, z) in metres becomes
(1000 x, 1000 y, -1000 z) mm: right-handed, Y up, the Unity avatar's forward (+z) pointing to -z,
as our joint logs (Leap's Y-up, right-handed frame) have it.

Joints (mediapipe21) and the tip rule
-------------------------------------
Wrist = <Side>Hand; thumb CMC, MCP, IP = ThumbProximal, ThumbIntermediate, ThumbDistal; each
finger's MCP, PIP, DIP = Proximal, Intermediate, Distal. Unity has no fingertip bone, so a tip is
placed from its distal bone: tip = P_distal + k R_distal p_distal, where p_distal is the distal
bone's local position (the intermediate -> distal offset in the intermediate's frame) and
R_distal the distal bone's world rotation. The tip thus continues the finger by the distal's own
bend, at the length k |p_distal|: k = (distal phalanx + fingertip tissue) / the phalanx the
intermediate -> distal segment is (`TIP_RATIO`, from hand.BONES_MM and FINGERTIP_TISSUE_MM: the
middle phalanx for a finger, the proximal for the thumb), so the tip scales with this hand's own
bones.

Frames: a hand is sent when a datagram that carried at least one bone of its own side (Shoulder
down to the finger bones) ends, if that datagram was a bundle or held /VMC/Ext/OK or /VMC/Ext/T
(senders that send bare messages end a frame with those), and when every bone it needs has
arrived at least once. Until then it is not sent, and `missing(hand)` / `status_line()` name the
bones still missing ("left: missing LeftRingDistal, ..."). A body bone (Hips..UpperChest) or the
root moving alone sends no hand. `status_line()` also says "no frames for N s" when nothing came.
"""

from __future__ import annotations

import threading
from typing import Any, Sequence

import numpy as np
from pythonosc import osc_message

from ..hand import BONES_MM, FINGERTIP_TISSUE_MM
from ..hands import HANDS, check_hand
from ..rotations import MAX_COORDINATE, quaternion_to_matrix
from .base import JointsSample
from .osc_receiver import OscReceiver, numbers
from .osc_wire import Malformed

__all__ = [
    "ADDRESS_BONE",
    "ADDRESS_OK",
    "ADDRESS_ROOT",
    "ADDRESS_TIME",
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "FINGERS",
    "PHALANGES",
    "TIP_RATIO",
    "VmcHand",
    "arm_chain",
    "compose",
    "finger_bones",
    "hand_bones",
    "to_ours",
    "to_unity",
]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 39539

ADDRESS_BONE = "/VMC/Ext/Bone/Pos"
ADDRESS_ROOT = "/VMC/Ext/Root/Pos"
ADDRESS_OK = "/VMC/Ext/OK"
ADDRESS_TIME = "/VMC/Ext/T"

# Unity's HumanBodyBones names, by side ("Left", "Right") and finger.
FINGERS = ("Thumb", "Index", "Middle", "Ring", "Little")
PHALANGES = ("Proximal", "Intermediate", "Distal")
_BODY = ("Hips", "Spine", "Chest")
_UPPER_CHEST = "UpperChest"
_ARM = ("Shoulder", "UpperArm", "LowerArm", "Hand")
_SIDE = {"left": "Left", "right": "Right"}

# Per finger: (distal phalanx + tip tissue) / the phalanx between the intermediate and the distal
# bone's joints (the thumb has no middle phalanx: its Intermediate -> Distal is the proximal).
TIP_RATIO = {
    unity: (BONES_MM[ours][3] + FINGERTIP_TISSUE_MM) / BONES_MM[ours][1 if ours == "thumb" else 2]
    for unity, ours in zip(FINGERS, ("thumb", "index", "middle", "ring", "little"))
}
# Metres to millimetres, and Unity's left-handed axes to ours: z turns round.
_TO_OURS = np.array([1000.0, 1000.0, -1000.0])


def arm_chain(hand: str, upper_chest: bool = False) -> tuple[str, ...]:
    """The bones from Hips down to `hand`'s Hand, in parent-to-child order."""
    side = _SIDE[check_hand(hand)]
    body = _BODY + ((_UPPER_CHEST,) if upper_chest else ())
    return body + tuple(side + bone for bone in _ARM)


def finger_bones(hand: str) -> tuple[tuple[str, str, str], ...]:
    """Per finger (Thumb..Little), its Proximal, Intermediate and Distal bone names."""
    side = _SIDE[check_hand(hand)]
    return tuple(tuple(side + finger + phalanx for phalanx in PHALANGES) for finger in FINGERS)


def hand_bones(hand: str) -> tuple[str, ...]:
    """Every bone `hand` needs (UpperChest aside, which is used only where sent)."""
    return arm_chain(hand) + tuple(name for chain in finger_bones(hand) for name in chain)


def compose(parent_r: np.ndarray, parent_p: np.ndarray, local_r: np.ndarray,
            local_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A child's world (rotation matrix, position) from its parent's and its own local pose."""
    return parent_r @ local_r, parent_p + parent_r @ local_p


def to_ours(points_m: Any) -> np.ndarray:
    """Unity world points (..., 3) in metres -> ours in mm (x, y, -z)."""
    return np.asarray(points_m, np.float64) * _TO_OURS


def to_unity(points_mm: Any) -> np.ndarray:
    """Our points (..., 3) in mm -> Unity world metres: the inverse of `to_ours`."""
    return np.asarray(points_mm, np.float64) / _TO_OURS


# The bones of one side (Shoulder down to the fingers), and which hand each is of.
_HAND_OF_BONE = {name: hand for hand in HANDS for name in hand_bones(hand) if name not in _BODY}
_USED = frozenset(_BODY + (_UPPER_CHEST,)) | frozenset(_HAND_OF_BONE)


def _pose(args: Sequence[Any], address: str, extra: bool) -> tuple[str, tuple, tuple]:
    """(name, position (x, y, z) m, quaternion (w, x, y, z), not normalised) of a Bone/Pos or
    Root/Pos message's arguments. Plain floats: a bundle carries some 50 bones, and the matrices
    of the ones a hand uses are made together when the hand is (`VmcHand._joints`)."""
    if len(args) < 8 or (len(args) != 8 and not extra) or not isinstance(args[0], str):
        unnamed = bool(args) and not isinstance(args[0], str)
        raise Malformed(f"{address}: needs a name then 7 numbers (px py pz qx qy qz qw)"
                        f"{', then optional scale and offset' if extra else ''}, got "
                        f"{len(args)} arguments{', the first not a name' if unnamed else ''}")
    values = numbers(args[1:8], f"{address} {args[0]}", first=1)
    qx, qy, qz, qw = values[3:]
    if not any((qx, qy, qz, qw)):
        raise Malformed(f"{address} {args[0]}: quaternion has zero length")
    return args[0], tuple(values[:3]), (qw, qx, qy, qz)


class VmcHand(OscReceiver):
    """One or two hands from VMC bone messages; produces mediapipe21 `JointsSample`s in mm (see
    the module docstring). host, port: where to listen (port 0: a free one, read `port` once
    `wait_listening()` returned True). `latest(hand)`, `latest_grid(hand)`, `hands_seen`,
    `drain()`, `stats`: as every OSC source's."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 buffer_size: int = 256, reconnect: bool = True, name: str | None = None):
        super().__init__(host, port, buffer_size=buffer_size, reconnect=reconnect, name=name)
        self._bones_lock = threading.Lock()
        # name -> (local position (x, y, z) m, local rotation quaternion (w, x, y, z)); the
        # reader thread writes it.
        self._bones: dict[str, tuple[tuple, tuple]] = {}
        self._root = ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
        # What the datagram being parsed brought; applied whole at its end, so the bones a
        # status line sees, and every hand's kinematics, are from whole datagrams.
        self._incoming: dict[str, tuple[tuple, tuple]] = {}
        self._touched: set[str] = set()
        self._frame_end = False

    # --- status ---------------------------------------------------------------------------------

    def missing(self, hand: str) -> tuple[str, ...]:
        """The bones `hand` needs that have not arrived yet, in skeleton order."""
        with self._bones_lock:
            return tuple(name for name in hand_bones(hand) if name not in self._bones)

    def status_line(self, hands: Sequence[str] = HANDS, now: float | None = None) -> str:
        """One line for a status display: the rate and the hands seen, the bones each of `hands`
        that has begun to arrive still lacks, "no frames for N s" when nothing arrived for a
        second or more, and the count of refused messages."""
        stats = self.stats
        seen = self.hands_seen
        parts = [f"VMC {stats.rate_hz:.0f} Hz · hands {'+'.join(seen) if seen else 'none yet'}"]
        for hand in hands:
            absent = self.missing(hand)
            own = [name for name in absent if name in _HAND_OF_BONE]
            # A hand none of whose own bones came is not being sent: nothing to say about it.
            if absent and len(own) < len(_HAND_OF_BONE) // len(HANDS):
                shown = ", ".join(absent[:4]) + (f" and {len(absent) - 4} more"
                                                 if len(absent) > 4 else "")
                parts.append(f"{hand}: missing {shown}")
        silent = self.silence(now)
        if silent is not None and silent >= 1.0:
            parts.append(f"no frames for {silent:.0f} s")
        if stats.corrupt_frames:
            parts.append(f"{stats.corrupt_frames} refused")
        return " · ".join(parts)

    # --- parsing --------------------------------------------------------------------------------

    def _parse_message(self, message: osc_message.OscMessage, now: float) -> None:
        address, args = message.address, message.params
        if address in (ADDRESS_OK, ADDRESS_TIME):
            self._frame_end = True
        elif address == ADDRESS_ROOT:
            _, position, rotation = _pose(args, address, extra=True)
            self._incoming[ADDRESS_ROOT] = (position, rotation)
        elif address == ADDRESS_BONE:
            if args and isinstance(args[0], str) and args[0] not in _USED:
                return None                    # a bone no hand uses (legs, head, eyes)
            name, position, rotation = _pose(args, address, extra=False)
            self._incoming[name] = (position, rotation)
            if name in _HAND_OF_BONE:
                self._touched.add(_HAND_OF_BONE[name])
        return None

    def _datagram_done(self, dgram: bytes, now: float) -> list[JointsSample]:
        incoming, self._incoming = self._incoming, {}
        with self._bones_lock:
            if ADDRESS_ROOT in incoming:
                self._root = incoming.pop(ADDRESS_ROOT)
            self._bones.update(incoming)
        ends = self._frame_end or not dgram.startswith(b"/")
        self._frame_end = False
        if not ends:
            return []
        touched, self._touched = self._touched, set()
        samples = []
        for hand in HANDS:
            if hand in touched and not self.missing(hand):
                joints = self._joints(hand)
                if not np.all(np.abs(joints) <= MAX_COORDINATE):   # NaN fails too
                    self._reject(f"VMC {hand} hand: joints beyond ±{MAX_COORDINATE:g} mm")
                    continue
                samples.append(JointsSample(time=now, joints=joints, layout="mediapipe21",
                                            hand=hand))
        return samples

    def _joints(self, hand: str) -> np.ndarray:
        """The (21, 3) mediapipe21 joints of `hand` in mm, by forward kinematics."""
        with self._bones_lock:
            bones = dict(self._bones)
            root = self._root
        arm = arm_chain(hand, upper_chest=_UPPER_CHEST in bones)
        fingers = finger_bones(hand)
        poses = [root] + [bones[name] for name in arm] + [bones[name] for chain in fingers
                                                           for name in chain]
        local_p = np.array([pose[0] for pose in poses])
        local_r = quaternion_to_matrix(np.array([pose[1] for pose in poses]))   # normalised
        with np.errstate(all="ignore"):        # huge chains overflow to inf: refused above
            rotation, position = local_r[0], local_p[0]
            for k in range(1, 1 + len(arm)):
                rotation, position = compose(rotation, position, local_r[k], local_p[k])
            points = [position]
            k = 1 + len(arm)
            for finger, chain in zip(FINGERS, fingers):
                r, p = rotation, position
                for _ in chain:
                    r, p = compose(r, p, local_r[k], local_p[k])
                    points.append(p)
                    k += 1
                points.append(p + TIP_RATIO[finger] * (r @ local_p[k - 1]))
            return to_ours(np.array(points))
