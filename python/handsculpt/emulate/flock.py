"""An Ascension Flock of Birds emulator (one bird) on a pseudo-terminal, byte for byte.

    python -m handsculpt.emulate flock --link /tmp/bird

It understands POSITION `V`, ANGLES `W`, POSITION/ANGLES `Y`, QUATERNION `\\`, POINT `B` and
STREAM `@`; POINT also ends STREAM mode. Records are 16-bit words sent LS byte then MS byte,
7 data bits each, with the phasing bit on the first byte of a record. The pose source gives
positions in inches and orientations as Euler azimuth/elevation/roll in degrees (3 values) or a
quaternion (w, x, y, z) (4 values), fixed or as a callable `t -> (position, orientation)`.
Faults and the record log work as for the FASTRAK emulator (`SerialEmulator`).
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

import numpy as np

from .poses import PoseSource, circling_pose, pose_parts
from .serial import SentRecord, SerialEmulator, add_fault_arguments, serve_until_interrupted

__all__ = ["FlockEmulator", "encode_words", "main", "quantize_words"]

CMD_POSITION = ord("V")
CMD_ANGLES = ord("W")
CMD_POSITION_ANGLES = ord("Y")
CMD_QUATERNION = ord("\\")
CMD_POINT = ord("B")
CMD_STREAM = ord("@")
FORMAT_COMMANDS = {CMD_POSITION: "position", CMD_ANGLES: "angles",
                   CMD_POSITION_ANGLES: "position_angles", CMD_QUATERNION: "quaternion"}

PHASING_BIT = 0x80
DATA_BITS = 0x7F
WORD_SCALE = 32768.0
ANGLE_FULL_SCALE = 180.0
# The two low bits of a word never travel: words step by 4, in -32768..32764.
WORD_STEP = 4
WORD_MIN, WORD_MAX = -32768, 32767 - 3


def quantize_words(values, full_scale: float) -> np.ndarray:
    """Words (int) for values in units of `full_scale` per 32768, rounded to the wire's step."""
    scaled = np.asarray(values, dtype=np.float64) * (WORD_SCALE / full_scale) / WORD_STEP
    return np.clip(np.round(scaled) * WORD_STEP, WORD_MIN, WORD_MAX).astype(np.int64)


def encode_words(words: Sequence[int]) -> bytes:
    """A record's bytes: each word LS then MS, 7 bits each, the phasing bit on the first byte."""
    out = bytearray()
    for word in words:
        unsigned = int(word) & 0xFFFF
        out.append((unsigned >> 2) & DATA_BITS)
        out.append((unsigned >> 9) & DATA_BITS)
    if out:
        out[0] |= PHASING_BIT
    return bytes(out)


class FlockEmulator(SerialEmulator):
    """One bird: POSITION/ANGLES records on POINT, until told otherwise; STREAM on `@`."""

    def __init__(self, link: str | None = None, *, rate_hz: float = 100.0,
                 full_scale: float = 36.0, seed: int = 0, pose: PoseSource | None = None):
        if rate_hz <= 0:
            raise ValueError(f"rate_hz: expected a positive rate, got {rate_hz}")
        if not full_scale > 0:
            raise ValueError(f"full_scale: expected a positive range in inches, got {full_scale}")
        super().__init__(link, seed=seed)
        self.rate_hz = float(rate_hz)
        self.full_scale = float(full_scale)
        self._source: PoseSource = ((12.0, -3.0, 6.0), (0.0, 0.0, 0.0))
        if pose is not None:
            self.set_source(pose)
        self.record_format = "position_angles"
        self.streaming = False
        self._next_record = 0.0

    def set_source(self, source: PoseSource) -> None:
        """A fixed pose `(position_in, orientation)` or a callable `t -> pose`."""
        if not callable(source):
            pose_parts(source)
        with self._lock:
            self._source = source

    def set_pose(self, position, orientation) -> None:
        self.set_source((position, orientation))

    def pose(self, t: float | None = None):
        """(position in, Euler degrees, quaternion) at time t (default: now)."""
        source = self._source
        return pose_parts(source(self.now() if t is None else t) if callable(source)
                           else source)

    def _receive(self, data: bytes) -> None:
        for byte in data:
            name = chr(byte) if 32 <= byte < 127 else f"0x{byte:02x}"
            self.commands[name] += 1
            if byte in FORMAT_COMMANDS:
                self.record_format = FORMAT_COMMANDS[byte]
            elif byte == CMD_POINT:
                self.streaming = False
                self._emit(self.now())
            elif byte == CMD_STREAM:
                self.streaming = True
                self._next_record = self.now()
            # Other commands (and their argument bytes) are not emulated: ignored.

    def _tick(self, now: float) -> None:
        if not self.streaming or now < self._next_record:
            return
        self._emit(now)
        self._next_record += 1.0 / self.rate_hz
        if self._next_record < now:
            self._next_record = now + 1.0 / self.rate_hz

    def _emit(self, now: float) -> None:
        position, angles, quaternion = self.pose(now)
        words: list[int] = []
        wire: dict = {"position": None, "angles": None, "quaternion": None}
        if self.record_format in ("position", "position_angles"):
            position_words = quantize_words(position, self.full_scale)
            words += position_words.tolist()
            wire["position"] = position_words * (self.full_scale / WORD_SCALE)
        if self.record_format in ("angles", "position_angles"):
            angle_words = quantize_words(angles, ANGLE_FULL_SCALE)
            words += angle_words.tolist()
            wire["angles"] = angle_words * (ANGLE_FULL_SCALE / WORD_SCALE)
        if self.record_format == "quaternion":
            quaternion_words = quantize_words(quaternion, 1.0)
            words += quaternion_words.tolist()
            wire["quaternion"] = quaternion_words / WORD_SCALE
        record = encode_words(words)
        self._send_record(record, lambda intact: SentRecord(
            time=now, station=1, units="in", binary=True, intact=intact, data=record, **wire))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m handsculpt.emulate flock",
                                     description="Emulates an Ascension Flock of Birds on a pty.")
    add_fault_arguments(parser)
    parser.add_argument("--rate", type=float, default=100.0, help="STREAM rate in Hz")
    parser.add_argument("--full-scale", type=float, default=36.0, choices=(36.0, 72.0),
                        help="position range in inches (72: the scaling option)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    pose = None if args.still else circling_pose(radius=4.0, centre=(12.0, 0.0, 4.0))
    emulator = FlockEmulator(args.link, rate_hz=args.rate, full_scale=args.full_scale,
                             seed=args.seed, pose=pose)
    return serve_until_interrupted(emulator, args, f"Flock of Birds at {emulator.path}")


if __name__ == "__main__":
    sys.exit(main())
