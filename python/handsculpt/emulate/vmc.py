"""A VMC-protocol performer for a recorded hand: sends the bundles a performer app sends (OSC
over UDP, to 127.0.0.1:39539 unless told otherwise) for one or two hands of any of our logs, at
the log's timestamps.

    python -m handsculpt.emulate vmc --log take.hslog [--host H] [--port P]
                                             [--speed 2] [--loop]

Logs: a joints log in mediapipe21 is sent as it is; every other log a Replay can make hand grids
of (openxr26 and grid5x5 joints logs, glove logs through their calibration and hand model, angle
logs through the hand model, each placed by its wrist pose where it has one) goes through the
grid, the wrist recovered from the grid's palm column (`joint_layouts.PALM_FRACTION`). A two-hand
log sends both hands; a one-hand log its own. Units become mm.

Each frame is one bundle: /VMC/Ext/OK, /VMC/Ext/T, /VMC/Ext/Root/Pos (with the v2.1 scale and
offset), the body Hips..UpperChest with fixed, plausible offsets and turns, each hand's arm and
its 15 finger bones, then a blend shape and /VMC/Ext/Blend/Apply, as a receiver must ignore.

The inverse of `devices.vmc`'s forward kinematics: every bone's world rotation is a frame whose
x axis points from the bone's joint to its child's (the Hand's: to the middle finger's MCP, its
y axis in the palm), the Shoulder..LowerArm keep fixed local poses, and every local position is
the child's world offset seen from its parent (p = R_parent^T (P - P_parent)), so the receiver's
composition gives back the log's joints to float32 rounding: the LowerArm -> Hand offset carries
the wrist to where the log has it. A distal bone's x axis points at the log's tip, so the
receiver's tip rule places the tip on the log's distal -> tip direction, at the rule's length
(not the log's): tests compare tips with the rule.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import time
from typing import Any, Mapping, Sequence

import numpy as np
from pythonosc import osc_bundle_builder, osc_message_builder

from ..background import Background
from ..hand import UNIT_MM
from ..hands import HANDS, check_hand
from ..joint_layouts import PALM_FRACTION
from ..logs import GloveLog, Replay, read_hands
from ..rotations import euler_zyx_to_quaternion, matrix_to_quaternion, quaternion_to_matrix
from ..devices import vmc

__all__ = ["VmcEmulator", "frame_bones", "log_joints", "main"]

# The root and the body down to the arms: (local position m, Euler az/el/roll degrees). Turned a
# little each, so the receiver's composition of rotations is exercised, not only its sums.
_ROOT = ((0.3, 0.0, -0.2), (25.0, 0.0, 0.0))
_BODY = {"Hips": ((0.0, 0.95, 0.0), (0.0, 5.0, 0.0)),
         "Spine": ((0.0, 0.10, 0.01), (0.0, 0.0, 4.0)),
         "Chest": ((0.0, 0.12, 0.0), (3.0, 0.0, 0.0)),
         "UpperChest": ((0.0, 0.12, -0.01), (0.0, -2.0, 0.0))}
# The arm's fixed local poses for the left side; the right side mirrors x and the turns.
_ARM = {"Shoulder": ((-0.04, 0.16, 0.0), (0.0, 0.0, -6.0)),
        "UpperArm": ((-0.10, 0.0, 0.0), (10.0, 20.0, 0.0)),
        "LowerArm": ((-0.27, 0.0, 0.0), (-15.0, 30.0, 5.0))}
# Joint indices of mediapipe21: the wrist, each finger's chain of four (base .. tip).
_WRIST = 0
_CHAINS = ((1, 2, 3, 4), (5, 6, 7, 8), (9, 10, 11, 12), (13, 14, 15, 16), (17, 18, 19, 20))
_MIDDLE_MCP, _INDEX_MCP, _LITTLE_MCP = 9, 5, 17
# Shorter than this (m) a bone has no direction of its own: it keeps its parent's rotation.
_MIN_LENGTH = 1e-9
# The VMC v2.1 MR scale and offset after the root pose (receivers ignore them).
_ROOT_EXTRAS = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0)


def _rotation(euler: Sequence[float]) -> np.ndarray:
    return quaternion_to_matrix(euler_zyx_to_quaternion(*euler))


def _frame(direction: np.ndarray, reference: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """A rotation whose x axis is `direction` and whose y axis lies towards `reference`; the
    `fallback` rotation where the direction is too short or along the reference."""
    length = np.linalg.norm(direction)
    if length < _MIN_LENGTH:
        return fallback
    x = direction / length
    for ref in (reference, fallback[:, 1], fallback[:, 2]):
        y = ref - np.dot(ref, x) * x
        if np.linalg.norm(y) > _MIN_LENGTH:
            y = y / np.linalg.norm(y)
            return np.column_stack([x, y, np.cross(x, y)])
    return fallback


def frame_bones(hands: Mapping[str, np.ndarray], *, upper_chest: bool = True
                ) -> tuple[tuple, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """One frame's root pose and bones for {hand: (21, 3) mediapipe21 joints in our mm}: the root
    (position, rotation matrix) and {bone name: (local position m, local rotation matrix)}."""
    root = (np.array(_ROOT[0]), _rotation(_ROOT[1]))
    bones: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    world_r, world_p = root[1], root[0]
    names = [name for name in _BODY if upper_chest or name != "UpperChest"]
    for name in names:
        local = (np.array(_BODY[name][0]), _rotation(_BODY[name][1]))
        bones[name] = local
        world_r, world_p = vmc.compose(world_r, world_p, local[1], local[0])
    for hand, joints in hands.items():
        side = vmc.arm_chain(check_hand(hand))[-4:]
        mirror = np.array([-1.0, 1.0, 1.0]) if hand == "right" else np.ones(3)
        r, p = world_r, world_p
        for name, (offset, euler) in zip(side[:3], _ARM.values()):
            turn = euler if hand == "left" else (-euler[0], -euler[1], euler[2])
            local = (np.array(offset) * mirror, _rotation(turn))
            bones[name] = local
            r, p = vmc.compose(r, p, local[1], local[0])
        pts = vmc.to_unity(joints)
        palm = np.cross(pts[_INDEX_MCP] - pts[_WRIST], pts[_LITTLE_MCP] - pts[_WRIST])
        hand_r = _frame(pts[_MIDDLE_MCP] - pts[_WRIST], np.cross(palm, pts[_MIDDLE_MCP]
                                                                 - pts[_WRIST]), r)
        bones[side[3]] = _local(r, p, hand_r, pts[_WRIST])
        for chain, names in zip(_CHAINS, vmc.finger_bones(hand)):
            parent_r, parent_p = hand_r, pts[_WRIST]
            for k, name in enumerate(names):
                here, child = pts[chain[k]], pts[chain[k + 1]]
                bone_r = _frame(child - here, hand_r[:, 1], parent_r)
                bones[name] = _local(parent_r, parent_p, bone_r, here)
                parent_r, parent_p = bone_r, here
    return root, bones


def _local(parent_r: np.ndarray, parent_p: np.ndarray, r: np.ndarray, p: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """The local (position, rotation) of a bone at world (r, p) under a parent at world pose."""
    return parent_r.T @ (p - parent_p), parent_r.T @ r


def log_joints(log: GloveLog) -> np.ndarray:
    """(n, 21, 3) mediapipe21 joints in mm of every sample of a log (see the module docstring)."""
    if log.kind == "joints" and log.layout == "mediapipe21":
        if log.units not in UNIT_MM:
            raise ValueError(f"{log.path or 'log'}: units {log.units!r} are not one of "
                             f"{', '.join(UNIT_MM)}")
        return np.asarray(log.joints, np.float64) * UNIT_MM[log.units]
    grids = Replay(log).grids_at(log.times)                  # (n, 5, 5, 3) mm
    # Column 0 = wrist + PALM_FRACTION (base - wrist): each row gives the wrist back.
    wrist = ((grids[:, :, 0] - PALM_FRACTION * grids[:, :, 1]) / (1.0 - PALM_FRACTION)).mean(1)
    return np.concatenate([wrist[:, None], grids[:, :, 1:].reshape(len(grids), 20, 3)], axis=1)


def _logs(source: Any) -> dict[str, GloveLog]:
    if isinstance(source, GloveLog):
        return {source.hand: source}
    if isinstance(source, Mapping):
        return {check_hand(hand): source[hand] for hand in HANDS if hand in source}
    return {hand: log for hand, log in read_hands(os.fspath(source)).items() if len(log)}


def _message(address: str, *args: Any) -> Any:
    builder = osc_message_builder.OscMessageBuilder(address=address)
    for arg in args:
        builder.add_arg(arg, "s" if isinstance(arg, str) else "i" if isinstance(arg, int)
                        else "f")
    return builder.build()


def _pose_args(position: np.ndarray, rotation: np.ndarray) -> list[float]:
    w, x, y, z = matrix_to_quaternion(rotation)
    return [float(v) for v in position] + [float(x), float(y), float(z), float(w)]


class VmcEmulator:
    """Sends a log's hands as VMC bundles to host:port at its timestamps (divided by `speed`),
    once or over and over (`loop`). source: a log path (one or two hands), a GloveLog, or
    {hand: GloveLog}. drop_bones: bone names never sent (a sender whose avatar lacks them).
    upper_chest: send the optional UpperChest bone."""

    def __init__(self, source: Any, host: str = vmc.DEFAULT_HOST, port: int = vmc.DEFAULT_PORT,
                 *, speed: float = 1.0, loop: bool = False, drop_bones: Sequence[str] = (),
                 upper_chest: bool = True):
        if not np.isfinite(speed) or speed <= 0.0:
            raise ValueError(f"speed: expected a positive number, got {speed}")
        self.logs = _logs(source)
        if not self.logs:
            raise ValueError("source: no hand with samples")
        self.host, self.port, self.speed, self.loop = host, int(port), float(speed), loop
        self.drop_bones = frozenset(drop_bones)
        self.upper_chest = upper_chest
        self.joints = {hand: log_joints(log) for hand, log in self.logs.items()}
        # (time, {hand: sample index}) for every distinct time of any hand, in time order.
        events: dict[float, dict[str, int]] = {}
        for hand, log in self.logs.items():
            for index, t in enumerate(log.times.tolist()):
                events.setdefault(t, {})[hand] = index
        self.frames = sorted(events.items())
        self.sent = 0
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._thread = Background(self._play, "handsculpt-emulate-vmc")

    def datagram(self, frame: int, clock: float = 0.0) -> bytes:
        """The bundle of frame `frame` (an index into `frames`); clock: the /VMC/Ext/T value."""
        _, indices = self.frames[frame]
        hands = {hand: self.joints[hand][index] for hand, index in indices.items()}
        root, bones = frame_bones(hands, upper_chest=self.upper_chest)
        bundle = osc_bundle_builder.OscBundleBuilder(osc_bundle_builder.IMMEDIATELY)
        bundle.add_content(_message(vmc.ADDRESS_OK, 1, 3, 0, 1))
        bundle.add_content(_message(vmc.ADDRESS_TIME, float(clock)))
        bundle.add_content(_message(vmc.ADDRESS_ROOT, "root", *_pose_args(root[0], root[1]),
                                    *_ROOT_EXTRAS))
        for name, (position, rotation) in bones.items():
            if name not in self.drop_bones:
                bundle.add_content(_message(vmc.ADDRESS_BONE, name,
                                            *_pose_args(position, rotation)))
        bundle.add_content(_message("/VMC/Ext/Blend/Val", "Joy", 0.0))
        bundle.add_content(_message("/VMC/Ext/Blend/Apply"))
        return bundle.build().dgram

    def send(self, frame: int, clock: float = 0.0) -> None:
        self._socket.sendto(self.datagram(frame, clock), (self.host, self.port))
        self.sent += 1

    def _play(self) -> None:
        stop = self._thread.stopping
        t0 = self.frames[0][0]
        span = self.frames[-1][0] - t0
        start = time.monotonic()
        while not stop.is_set():
            for frame, (t, _) in enumerate(self.frames):
                due = start + (t - t0) / self.speed
                if stop.wait(max(0.0, due - time.monotonic())):
                    return
                self.send(frame, clock=time.monotonic() - start)
            if not self.loop:
                return
            # The next round starts one mean frame gap after this one's last frame.
            start += (span + span / max(1, len(self.frames) - 1)) / self.speed

    def start(self) -> "VmcEmulator":
        self._thread.start()
        return self

    def wait(self, timeout: float | None = None) -> bool:
        """Blocks until the playing ends (True) or `timeout` seconds pass (False)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self._thread.running:
            if deadline is not None and time.monotonic() > deadline:
                return False
            time.sleep(0.005)
        return True

    def stop(self) -> None:
        self._thread.stop(1.0)

    def close(self) -> None:
        self.stop()
        self._socket.close()

    def __enter__(self) -> "VmcEmulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m handsculpt.emulate vmc",
                                     description="Sends a recorded hand as VMC bundles over UDP.")
    parser.add_argument("--log", required=True, help="an HSLOG file (one or two hands)")
    parser.add_argument("--host", default=vmc.DEFAULT_HOST)
    parser.add_argument("--port", type=int, default=vmc.DEFAULT_PORT)
    parser.add_argument("--speed", type=float, default=1.0, help="playback speed factor")
    parser.add_argument("--loop", action="store_true", help="play the log over and over")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    with VmcEmulator(args.log, args.host, args.port, speed=args.speed,
                     loop=args.loop) as emulator:
        print(f"VMC: {'+'.join(emulator.logs)} from {args.log} to {args.host}:{args.port}",
              flush=True)
        emulator.start()
        try:
            emulator.wait()
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
