"""Ascension Flock of Birds driver: one bird on a serial port, positions in inches.

    with FlockOfBirds("/dev/ttyUSB1", full_scale=36) as bird:
        sample = bird.latest()                 # a TrackerSample (units "in"), or None

On open the driver leaves STREAM mode with POINT (`B`; the answer is flushed), selects the record
format (`Y` POSITION/ANGLES by default; `V` POSITION, `W` ANGLES, `\\` QUATERNION), then
starts STREAM (`@`) or, in point mode, asks for one record with `B` at `poll_hz`.

Every 16-bit word travels as two bytes, least significant first, 7 data bits each; only the first
byte of a record has its top bit (the phasing bit) set, which is how the reader finds record
starts again after lost or damaged bytes. A word decodes to v = (MS << 9) | ((LS & 0x7F) << 2)
as signed 16 bits: positions are v × full_scale / 32768 inches (36 or 72, the bird's scaling
setting), angles v × 180 / 32768 degrees, quaternion parts v / 32768. Angles are azimuth about
Z, elevation about Y, roll about X, as for the FASTRAK. Records without position (ANGLES,
QUATERNION) carry NaN positions; POSITION records carry a NaN orientation.
"""

from __future__ import annotations

import time

import numpy as np
import serial

from .base import TrackerSample
from .ports import check_port
from .serial_util import PollClock, SerialTracker
from ..rotations import euler_zyx_to_quaternion

__all__ = ["FlockOfBirds", "RECORD_FORMATS", "decode_words"]

# --- protocol constants -----------------------------------------------------------------------

CMD_POSITION = b"V"
CMD_ANGLES = b"W"
CMD_POSITION_ANGLES = b"Y"
CMD_QUATERNION = b"\\"
CMD_POINT = b"B"                  # one record; also ends STREAM mode (?)
CMD_STREAM = b"@"

# Record format name -> (command, bytes per record).
RECORD_FORMATS = {
    "position": (CMD_POSITION, 6),
    "angles": (CMD_ANGLES, 6),
    "position_angles": (CMD_POSITION_ANGLES, 12),
    "quaternion": (CMD_QUATERNION, 8),
}

PHASING_BIT = 0x80                # set on the first byte of a record only
DATA_BITS = 0x7F
WORD_SCALE = 32768.0              # a full-scale word
ANGLE_FULL_SCALE = 180.0          # degrees
STANDARD_FULL_SCALES = (36.0, 72.0)   # inches: the standard range and the scaling option

# Plausibility: elevation beyond ±90 or a quaternion far from unit length means a bad frame.
ANGLE_SLACK = 0.05
MAX_QUATERNION_NORM_ERROR = 0.01

READ_TIMEOUT = 0.05
WRITE_TIMEOUT = 0.5
SETTLE_TIME = 0.05


def decode_words(record: bytes) -> np.ndarray:
    """The signed 16-bit words of a record (LS byte, then MS byte; 7 data bits each)."""
    data = np.frombuffer(record, dtype=np.uint8).astype(np.int32) & DATA_BITS
    words = (data[1::2] << 9) | (data[0::2] << 2)
    return np.where(words >= 32768, words - 65536, words)


class FlockOfBirds(SerialTracker):
    """One bird of a Flock of Birds (stand-alone, RS-232 to the bird itself).

    record: "position_angles" (Y), "position" (V), "angles" (W) or "quaternion" (\\).
    mode: "stream" (@) or "point" (B at `poll_hz`).
    full_scale: the bird's position range in inches: 36, or 72 with its scaling option set.
    station: the number put in each TrackerSample (the bird's address, for bookkeeping).
    rts: the RTS line while open; the bird is held in reset while RTS is asserted (?), so the
        default is False; None leaves pyserial's default.
    """

    DEVICE = "Flock of Birds"
    POLL_COMMAND = CMD_POINT

    def __init__(self, url: str, baudrate: int = 115200, *, record: str = "position_angles",
                 mode: str = "stream", poll_hz: float = 60.0, full_scale: float = 36.0,
                 station: int = 1, rts: bool | None = False, buffer_size: int = 256,
                 reconnect: bool = True, name: str | None = None):
        super().__init__(buffer_size=buffer_size, reconnect=reconnect, name=name)
        self.url = check_port(url, what="url")
        if baudrate <= 0:
            raise ValueError(f"baudrate: expected a positive rate, got {baudrate}")
        self.baudrate = int(baudrate)
        if record not in RECORD_FORMATS:
            raise ValueError(f"record: expected one of {sorted(RECORD_FORMATS)}, got {record!r}")
        self.record = record
        self._command, self.record_size = RECORD_FORMATS[record]
        if mode not in ("stream", "point"):
            raise ValueError(f"mode: expected 'stream' or 'point', got {mode!r}")
        self.mode = mode
        if poll_hz <= 0:
            raise ValueError(f"poll_hz: expected a positive rate, got {poll_hz}")
        self.poll_hz = float(poll_hz)
        self._poll = PollClock(self.poll_hz)  # polls at poll_hz in the polled mode
        if not full_scale > 0:
            raise ValueError(f"full_scale: expected a positive range in inches (36 or 72), "
                             f"got {full_scale}")
        self.full_scale = float(full_scale)
        self.station = int(station)
        self.rts = rts
        self._serial: serial.SerialBase | None = None
        self._rx = bytearray()
        self._in_junk = False
        self._poll.reset()

    @property
    def position_quantum(self) -> float:
        """The smallest position step on the wire, in inches (the low 2 bits are never sent)."""
        return 4.0 * self.full_scale / WORD_SCALE

    # --- the device side ----------------------------------------------------------------------

    def _open(self) -> None:
        port = serial.serial_for_url(self.url, do_not_open=True, baudrate=self.baudrate,
                                     timeout=READ_TIMEOUT, write_timeout=WRITE_TIMEOUT)
        if self.rts is not None:
            port.rts = self.rts                # applied by open()
        port.open()
        try:
            port.write(CMD_POINT)              # out of STREAM mode, whatever the bird was doing
            port.flush()
            time.sleep(SETTLE_TIME)
            port.reset_input_buffer()
            port.write(self._command + (CMD_STREAM if self.mode == "stream" else b""))
            port.flush()
        except BaseException:
            port.close()
            raise
        self._serial = port
        self._rx.clear()
        self._in_junk = False
        self._poll.reset()

    def _polled(self) -> bool:
        return self.mode == "point"

    def _goodbye(self) -> bytes | None:
        return CMD_POINT if self.mode == "stream" else None

    # --- framing ------------------------------------------------------------------------------

    def _parse(self) -> list[TrackerSample]:
        rx, size = self._rx, self.record_size
        samples: list[TrackerSample] = []
        start = 0
        while True:
            # The next phasing byte starts a record; anything before it is a broken one.
            while start < len(rx) and not rx[start] & PHASING_BIT:
                start += 1
                self._junk()
            if len(rx) - start < size:
                break
            record = bytes(rx[start:start + size])
            later = next((k for k in range(1, size) if record[k] & PHASING_BIT), None)
            if later is not None:                   # a record cut short by lost bytes
                self._junk()
                start += later
                continue
            sample = self._decode(record)
            if sample is None:
                self._junk()
                start += 1
                continue
            self._in_junk = False
            samples.append(sample)
            start += size
        del rx[:start]
        return samples

    def _decode(self, record: bytes) -> TrackerSample | None:
        words = decode_words(record).astype(np.float64)
        position = np.full(3, np.nan)
        orientation = np.full(4, np.nan)
        if self.record in ("position", "position_angles"):
            position = words[:3] * (self.full_scale / WORD_SCALE)
        if self.record in ("angles", "position_angles"):
            angles = words[-3:] * (ANGLE_FULL_SCALE / WORD_SCALE)
            if abs(angles[1]) > 90.0 + ANGLE_SLACK:
                return None
            orientation = euler_zyx_to_quaternion(*angles)
        elif self.record == "quaternion":
            quaternion = words / WORD_SCALE
            norm = float(np.linalg.norm(quaternion))
            if abs(norm - 1.0) > MAX_QUATERNION_NORM_ERROR:
                return None
            orientation = quaternion / norm
        return TrackerSample(time=time.monotonic(), station=self.station, position=position,
                             orientation=orientation, units="in")
