"""A Polhemus FASTRAK emulator on a pseudo-terminal, byte for byte as the driver expects it.

    python -m handsculpt.emulate fastrak --link /tmp/tracker --stations 2

It understands P, C, c, F, f, U, u, Ctrl-Y, `O<st>,<items>` and `l<st>,<state>`; it sends ASCII
or binary records for every enabled station, status records for queries, and `2 E*ERROR*` error
records for commands it cannot carry out. Poses come from a settable source per station: a fixed
pose or a callable `time -> (position, orientation)`, positions in centimetres (converted for
the inches mode), orientations as Euler azimuth/elevation/roll in degrees (3 values) or a
quaternion (w, x, y, z) (4 values). Faults (dropped, flipped and garbage bytes, unplugging the
port) come from a seeded generator, so a test run is repeatable.

It builds on `serial.SerialEmulator` (the port, the serving thread, faults, the record log), as
the Flock of Birds emulator does.
"""

from __future__ import annotations

import argparse
import re
import sys
from typing import Iterable, Sequence

import numpy as np

from .poses import PoseSource, circling_pose, pose_parts
from .serial import SentRecord, SerialEmulator, add_fault_arguments, serve_until_interrupted

__all__ = [
    "FastrakEmulator",
    "encode_record",
    "error_record",
    "main",
]

# --- the protocol, as the emulator speaks it --------------------------------------------------

CMD_POINT = ord("P")             # one record per enabled station
CMD_CONTINUOUS = ord("C")        # records until `c`
CMD_STOP_CONTINUOUS = ord("c")
CMD_ASCII = ord("F")
CMD_BINARY = ord("f")
CMD_INCHES = ord("U")
CMD_CENTIMETRES = ord("u")
CMD_REINIT = 0x19                # Ctrl-Y: back to the power-up state
CMD_OUTPUT_LIST = ord("O")       # O<st>,<item>,...<CR>; O<st><CR> queries the list
CMD_STATION_STATE = ord("l")     # l<st>,<0|1><CR>; l<st><CR> queries all four states
ARGUMENT_COMMANDS = (CMD_OUTPUT_LIST, CMD_STATION_STATE)
IGNORED_BYTES = b"\r\n "
CR = 0x0D
MAX_COMMAND_LENGTH = 64

ITEM_SPACE, ITEM_CRLF, ITEM_POSITION, ITEM_ANGLES, ITEM_QUATERNION = 0, 1, 2, 4, 11
SUPPORTED_ITEMS = (ITEM_SPACE, ITEM_CRLF, ITEM_POSITION, ITEM_ANGLES, ITEM_QUATERNION)
DEFAULT_ITEMS = (ITEM_POSITION, ITEM_ANGLES, ITEM_CRLF)   # the power-up output list
MAX_STATIONS = 4

RECORD_DATA = b"0"
RECORD_STATUS = b"2"
NO_ERROR = b" "
CM_PER_INCH = 2.54
# ASCII fields: 7 characters, Sxxx.xx for positions and angles, Sx.xxxx for quaternions.
POSITION_FORMAT = "{:7.2f}"
QUATERNION_FORMAT = "{:7.4f}"
ASCII_LIMIT = 999.99             # the largest magnitude Sxxx.xx holds

# Error codes this emulator sends (its own assignment within the manual's -1..-5 and -99).
ERROR_MISSING_FIELD = -1         # a command without its required argument
ERROR_BAD_VALUE = -2             # a station or item number out of range
ERROR_NO_RECEIVER = -3           # enabling a station with no receiver plugged in
ERROR_UNKNOWN_COMMAND = -99

class FastrakEmulator(SerialEmulator):
    """A FASTRAK with receivers on `stations` (a count from station 1, or station numbers).

    The device state starts as at power-up: ASCII, inches, output list 2,4,1 for every station,
    records only on `P`. Stations with a receiver start enabled. `fixed_items`: every station
    sends this output list whatever `O` commands say (they are accepted and ignored), a device
    that disagrees with what a driver configured.
    """

    def __init__(self, link: str | None = None, *, stations: int | Iterable[int] = 1,
                 rate_hz: float = 120.0, seed: int = 0,
                 poses: dict[int, PoseSource] | None = None,
                 fixed_items: Sequence[int] | None = None):
        if isinstance(stations, int):
            if not 1 <= stations <= MAX_STATIONS:
                raise ValueError(f"stations: expected 1..{MAX_STATIONS} receivers, "
                                 f"got {stations}")
            receivers = tuple(range(1, stations + 1))
        else:
            receivers = tuple(sorted(set(int(s) for s in stations)))
            if not receivers or receivers[0] < 1 or receivers[-1] > MAX_STATIONS:
                raise ValueError(f"stations: expected station numbers in 1..{MAX_STATIONS}, "
                                 f"got {receivers}")
        if rate_hz <= 0:
            raise ValueError(f"rate_hz: expected a positive rate, got {rate_hz}")
        super().__init__(link, seed=seed)
        self.receivers = receivers
        self.rate_hz = float(rate_hz)
        self.fixed_items = None if fixed_items is None else tuple(fixed_items)
        if self.fixed_items is not None and not all(i in SUPPORTED_ITEMS for i in self.fixed_items):
            raise ValueError(f"fixed_items: expected items of {SUPPORTED_ITEMS}, got {fixed_items}")
        self._sources: dict[int, PoseSource] = {
            station: ((10.0 * station, -5.0 * station, 20.0), (0.0, 0.0, 0.0))
            for station in receivers}
        for station, source in (poses or {}).items():
            self.set_source(station, source)
        self._pending: bytearray | None = None   # an argument command waiting for its CR
        self._next_cycle = 0.0
        self._power_up()

    def _power_up(self) -> None:
        self.binary = False
        self.metric = False
        self.continuous = False
        self.output_lists = {station: self.fixed_items or DEFAULT_ITEMS
                             for station in range(1, MAX_STATIONS + 1)}
        self.enabled = {station: station in self.receivers
                        for station in range(1, MAX_STATIONS + 1)}
        self._pending = None

    # --- what tests and the CLI change --------------------------------------------------------

    def set_source(self, station: int, source: PoseSource) -> None:
        """A fixed pose `(position_cm, orientation)` or a callable `t -> pose` for a station."""
        if station not in self.receivers:
            raise ValueError(f"station {station} has no receiver (receivers: {self.receivers})")
        if not callable(source):
            pose_parts(source)              # fail here, not on the serving thread
        with self._lock:
            self._sources[station] = source

    def set_pose(self, station: int, position, orientation) -> None:
        self.set_source(station, (position, orientation))

    def pose(self, station: int, t: float | None = None) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
        """(position cm, Euler degrees, quaternion) of a station at time t (default: now)."""
        source = self._sources[station]
        return pose_parts(source(self.now() if t is None else t) if callable(source)
                           else source)

    def send_error(self, code: int, station: int | None = None) -> None:
        """Sends an error record now, as the device does after a failed command."""
        with self._lock:
            self._write(error_record(code, station))

    @property
    def units(self) -> str:
        return "cm" if self.metric else "in"

    # --- the device ---------------------------------------------------------------------------

    def _receive(self, data: bytes) -> None:
        for byte in data:
            if byte == CMD_REINIT:           # Ctrl-Y works even inside an unfinished command
                self._single_command(byte)
            elif self._pending is not None:
                if byte == CR:
                    command, self._pending = bytes(self._pending), None
                    self._argument_command(command)
                elif len(self._pending) >= MAX_COMMAND_LENGTH:
                    self._pending = None
                    self._write(error_record(ERROR_BAD_VALUE))
                else:
                    self._pending.append(byte)
            elif byte in ARGUMENT_COMMANDS:
                self._pending = bytearray([byte])
            else:
                self._single_command(byte)

    def _single_command(self, byte: int) -> None:
        name = chr(byte) if 32 <= byte < 127 else f"0x{byte:02x}"
        if byte in IGNORED_BYTES:
            return
        self.commands[name] += 1
        if byte == CMD_POINT:
            self._emit_all()
        elif byte == CMD_CONTINUOUS:
            self.continuous = True
            self._next_cycle = self.now()
        elif byte == CMD_STOP_CONTINUOUS:
            self.continuous = False
        elif byte == CMD_ASCII:
            self.binary = False
        elif byte == CMD_BINARY:
            self.binary = True
        elif byte == CMD_INCHES:
            self.metric = False
        elif byte == CMD_CENTIMETRES:
            self.metric = True
        elif byte == CMD_REINIT:
            self._power_up()
        else:
            self._write(error_record(ERROR_UNKNOWN_COMMAND))

    def _argument_command(self, command: bytes) -> None:
        letter, text = chr(command[0]), command[1:].decode("ascii", "replace")
        self.commands[letter] += 1
        fields = [f.strip() for f in text.split(",")] if text.strip() else []
        if not fields or not all(re.fullmatch(r"-?\d+", f) for f in fields):
            self._write(error_record(ERROR_MISSING_FIELD))
            return
        values = [int(f) for f in fields]
        station = values[0]
        if not 1 <= station <= MAX_STATIONS:
            self._write(error_record(ERROR_BAD_VALUE))
            return
        if command[0] == CMD_OUTPUT_LIST:
            items = tuple(values[1:])
            if not items:                    # a query: 2<st>O then the items, 3 wide
                listing = "".join(f"{item:3d}" for item in self.output_lists[station])
                self._write(RECORD_STATUS + str(station).encode() + b"O"
                            + listing.encode() + b"\r\n")
            elif all(item in SUPPORTED_ITEMS for item in items):
                self.output_lists[station] = self.fixed_items or items
            else:
                self._write(error_record(ERROR_BAD_VALUE, station))
        else:                                # station state
            if len(values) == 1:             # a query: 2<st>l then four 0/1 flags
                flags = "".join("1" if self.enabled[s] else "0"
                                for s in range(1, MAX_STATIONS + 1))
                self._write(RECORD_STATUS + str(station).encode() + b"l"
                            + flags.encode() + b"\r\n")
            elif values[1] not in (0, 1):
                self._write(error_record(ERROR_BAD_VALUE, station))
            elif values[1] == 1 and station not in self.receivers:
                self._write(error_record(ERROR_NO_RECEIVER, station))
            else:
                self.enabled[station] = bool(values[1])

    def _enabled_stations(self) -> list[int]:
        return [s for s in range(1, MAX_STATIONS + 1) if self.enabled[s]]

    def _tick(self, now: float) -> None:
        if not self.continuous:
            return
        stations = self._enabled_stations()
        if not stations:
            return
        # The update rate is shared by the enabled stations, as on the device.
        period = len(stations) / self.rate_hz
        if now < self._next_cycle:
            return
        self._emit_all(now)
        self._next_cycle += period
        if self._next_cycle < now:           # fell behind (or just started): no burst
            self._next_cycle = now + period

    def _emit_all(self, now: float | None = None) -> None:
        now = self.now() if now is None else now
        for station in self._enabled_stations():
            self._emit(station, now)

    def _emit(self, station: int, now: float) -> None:
        position, angles, quaternion = self.pose(station, now)
        if not self.metric:
            position = position / CM_PER_INCH
        items = self.output_lists[station]
        record, wire = encode_record(station, items, position, angles, quaternion,
                                     binary=self.binary)
        self._send_record(record, lambda intact: SentRecord(
            time=now, station=station, units=self.units, binary=self.binary, intact=intact,
            data=record, **wire))


def error_record(code: int, station: int | None = None) -> bytes:
    """`2`, the station (space for the system), `E*ERROR* EC`, the code, CR LF."""
    where = b" " if station is None else str(station).encode()
    return RECORD_STATUS + where + b"E*ERROR* EC " + str(code).encode() + b"\r\n"


def _ascii_field(value: float, pattern: str, limit: float) -> tuple[bytes, float]:
    text = pattern.format(min(max(value, -limit), limit))
    if text.strip() in ("-0.00", "-0.0000"):    # no negative zero on the wire
        text = pattern.format(0.0)
    return text.encode("ascii"), float(text)


def encode_record(station: int, items: Sequence[int], position, angles, quaternion, *,
                  binary: bool) -> tuple[bytes, dict]:
    """One data record's bytes and the values it carries ({position, angles, quaternion})."""
    out = bytearray(RECORD_DATA + str(station).encode() + NO_ERROR)
    wire: dict = {"position": None, "angles": None, "quaternion": None}
    groups = {ITEM_POSITION: ("position", position, POSITION_FORMAT, ASCII_LIMIT),
              ITEM_ANGLES: ("angles", angles, POSITION_FORMAT, ASCII_LIMIT),
              ITEM_QUATERNION: ("quaternion", quaternion, QUATERNION_FORMAT, 1.0)}
    for item in items:
        if item == ITEM_SPACE:
            out += b" "
        elif item == ITEM_CRLF:
            out += b"\r\n"
        else:
            key, values, pattern, limit = groups[item]
            if binary:
                packed = np.asarray(values, dtype="<f4")
                out += packed.tobytes()
                wire[key] = packed.astype(np.float64)
            else:
                sent = []
                for value in values:
                    text, number = _ascii_field(float(value), pattern, limit)
                    out += text
                    sent.append(number)
                wire[key] = np.array(sent)
    return bytes(out), wire


# --- the command line -------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m handsculpt.emulate fastrak",
                                     description="Emulates a Polhemus FASTRAK on a pty.")
    add_fault_arguments(parser)
    parser.add_argument("--stations", type=int, default=1, choices=range(1, MAX_STATIONS + 1),
                        help="receivers plugged in, from station 1")
    parser.add_argument("--rate", type=float, default=120.0,
                        help="update rate in Hz, shared by the enabled stations")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    poses = None
    if not args.still:
        poses = {station: circling_pose(centre=(30.0, 15.0 * (station - 1), 10.0),
                                        period=4.0 + station)
                 for station in range(1, args.stations + 1)}
    emulator = FastrakEmulator(args.link, stations=args.stations, rate_hz=args.rate,
                               seed=args.seed, poses=poses)
    return serve_until_interrupted(
        emulator, args, f"FASTRAK with {args.stations} station(s) at {emulator.path}")


if __name__ == "__main__":
    sys.exit(main())
