"""Polhemus FASTRAK driver: the magnetic wrist tracker, up to four stations.

    with Fastrak("/dev/ttyUSB0", stations=(1, 2), units="cm") as tracker:
        sample = tracker.latest(station=1)     # a TrackerSample, or None before the first

On open the driver stops any running output (`c`), chooses ASCII or binary (`F`/`f`) and
centimetres or inches (`u`/`U`), enables the requested stations and disables the others
(`l<st>,<0|1>`), sets each station's output list (`O<st>,<items>`), then starts continuous
output (`C`) or, in polled mode, asks for records with `P`. stop() sends `c` before closing.

The output list defaults to 2,11,1 (position, quaternion, CR LF): the device's own quaternion is
used whenever item 11 is in the list; with only item 4 the Euler angles (azimuth about Z, then
elevation about Y, then roll about X) are converted. ASCII records are cut by field width (the
7-character fields can touch, as in `0.5225-0.7601`), binary ones read as little-endian float32.
Records that fail framing or plausibility checks are counted as corrupt and skipped; the reader
re-synchronises on the next record header. Error records (`2 E*ERROR* ...`) become the source's
last_error. A port that vanishes makes the read fail, and the base class reconnects.
"""

from __future__ import annotations

import re
import struct
import threading
import time
from typing import Iterable, Sequence

import numpy as np
import serial

from .base import LiveSource, TrackerSample
from .ports import check_port
from .serial_util import PollClock, close_port
from ..rotations import euler_zyx_to_quaternion

__all__ = ["Fastrak", "RecordLayout"]

# --- protocol constants -----------------------------------------------------------------------

CMD_POINT = b"P"
CMD_CONTINUOUS = b"C"
CMD_STOP_CONTINUOUS = b"c"
CMD_ASCII = b"F"
CMD_BINARY = b"f"
CMD_INCHES = b"U"
CMD_CENTIMETRES = b"u"

ITEM_SPACE = 0
ITEM_CRLF = 1
ITEM_POSITION = 2
ITEM_ANGLES = 4
ITEM_QUATERNION = 11
SUPPORTED_ITEMS = (ITEM_SPACE, ITEM_CRLF, ITEM_POSITION, ITEM_ANGLES, ITEM_QUATERNION)
DEFAULT_ITEMS = (ITEM_POSITION, ITEM_QUATERNION, ITEM_CRLF)
MAX_STATIONS = 4

RECORD_DATA = ord("0")            # first byte of a data record
RECORD_STATUS = ord("2")          # first byte of a status or error record
STATION_DIGITS = b"1234"
HEADER_SIZE = 3                   # record type, station digit, error character
CRLF = b"\r\n"
ERROR_MARK = b"*ERROR*"
ASCII_FIELD_WIDTH = 7             # Sxxx.xx and Sx.xxxx alike
BINARY_FIELD_SIZE = 4             # float32
VALUES_PER_ITEM = {ITEM_POSITION: 3, ITEM_ANGLES: 3, ITEM_QUATERNION: 4}
# A field is spaces, an optional sign, digits, the point and a fixed number of decimals.
ASCII_FIELD = {
    ITEM_POSITION: re.compile(rb" *[-+]?\d+\.\d{2}"),
    ITEM_ANGLES: re.compile(rb" *[-+]?\d+\.\d{2}"),
    ITEM_QUATERNION: re.compile(rb" *[-+]?\d\.\d{4}"),
}

# Plausibility limits that reject records a resync landed in the middle of.
MAX_POSITION = 1000.0             # no FASTRAK reaches 10 m or 1000 in
ANGLE_SLACK = 0.01                # rounding beyond ±180 / ±90 degrees
MAX_QUATERNION_NORM_ERROR = 0.01  # four decimals leave about 2e-4

# Link timing, in seconds.
READ_TIMEOUT = 0.05               # one _read step waits at most this long for bytes
WRITE_TIMEOUT = 0.5
SETTLE_TIME = 0.05                # after `c`, for records already on the way
# Longest status record and the most unframed ASCII kept while waiting for a line end.
MAX_STATUS_LENGTH = 80
MAX_UNFRAMED = 512


class RecordLayout:
    """Where each item of an output list sits in a record, and how to read it back."""

    def __init__(self, items: Sequence[int], binary: bool):
        self.items = tuple(items)
        self.binary = binary
        self.fields: list[tuple[int, int, int]] = []   # (item, offset, values)
        offset = HEADER_SIZE
        width = BINARY_FIELD_SIZE if binary else ASCII_FIELD_WIDTH
        for item in self.items:
            if item == ITEM_SPACE:
                self.fields.append((item, offset, 0))
                offset += 1
            elif item == ITEM_CRLF:
                self.fields.append((item, offset, 0))
                offset += 2
            else:
                count = VALUES_PER_ITEM[item]
                self.fields.append((item, offset, count))
                offset += count * width
        self.size = offset

    def parse(self, record: bytes) -> dict[int, np.ndarray]:
        """{item: values} of one complete record; raises ValueError naming what is wrong."""
        if len(record) != self.size:
            raise ValueError(f"record of {len(record)} bytes, expected {self.size}")
        values: dict[int, np.ndarray] = {}
        for item, offset, count in self.fields:
            if item == ITEM_SPACE:
                if record[offset:offset + 1] != b" ":
                    raise ValueError(f"no space at byte {offset}")
            elif item == ITEM_CRLF:
                if record[offset:offset + 2] != CRLF:
                    raise ValueError(f"no CR LF at byte {offset}")
            elif self.binary:
                # struct, not numpy: a signalling NaN from line noise must not raise a warning.
                values[item] = np.array(struct.unpack_from(f"<{count}f", record, offset))
            else:
                numbers = []
                for k in range(count):
                    start = offset + k * ASCII_FIELD_WIDTH
                    text = record[start:start + ASCII_FIELD_WIDTH]
                    if not ASCII_FIELD[item].fullmatch(text):
                        raise ValueError(f"bad field {text!r} at byte {start}")
                    numbers.append(float(text))
                values[item] = np.array(numbers)
        _check_plausible(values)
        return values


def _check_plausible(values: dict[int, np.ndarray]) -> None:
    for item, v in values.items():
        if not np.all(np.isfinite(v)):
            raise ValueError(f"item {item}: non-finite value")
    if ITEM_POSITION in values and np.any(np.abs(values[ITEM_POSITION]) > MAX_POSITION):
        raise ValueError("position out of range")
    if ITEM_ANGLES in values:
        azimuth, elevation, roll = values[ITEM_ANGLES]
        if (abs(azimuth) > 180 + ANGLE_SLACK or abs(roll) > 180 + ANGLE_SLACK
                or abs(elevation) > 90 + ANGLE_SLACK):
            raise ValueError("angles out of range")
    if ITEM_QUATERNION in values:
        norm = float(np.linalg.norm(values[ITEM_QUATERNION]))
        if abs(norm - 1.0) > MAX_QUATERNION_NORM_ERROR:
            raise ValueError(f"quaternion of length {norm:.4f}")


def _status_text(record: bytes) -> str:
    return record.rstrip(b"\r\n").decode("ascii", "replace")


def _printable(data: bytes) -> bool:
    return all(32 <= b < 127 for b in data)


class Fastrak(LiveSource):
    """A FASTRAK on a serial port (or any pyserial URL: socket://, rfc2217://).

    stations: the stations to enable and report, 1..4.
    units: "cm" or "in" for positions.
    binary: float32 records instead of ASCII (exact to the device's float, fewer bytes).
    mode: "continuous" (`C`) or "polled" (`P` at `poll_hz`).
    items: the output list, which must hold 2 (position), 4 or 11 (orientation) and end in
        1 (CR LF, the record end); 0 (space) may appear anywhere.
    select_stations: send `l<st>,<0|1>` so only `stations` report (faster updates per station).
    """

    def __init__(self, url: str, baudrate: int = 115200, stations: Iterable[int] = (1,),
                 units: str = "cm", binary: bool = False, *, mode: str = "continuous",
                 poll_hz: float = 60.0, items: Sequence[int] = DEFAULT_ITEMS,
                 select_stations: bool = True, buffer_size: int = 256, reconnect: bool = True,
                 name: str | None = None):
        super().__init__(buffer_size=buffer_size, reconnect=reconnect, name=name)
        self.url = check_port(url, what="url")
        if baudrate <= 0:
            raise ValueError(f"baudrate: expected a positive rate, got {baudrate}")
        self.baudrate = int(baudrate)
        stations = tuple(int(s) for s in stations)
        if not stations or len(set(stations)) != len(stations) or not all(
                1 <= s <= MAX_STATIONS for s in stations):
            raise ValueError(f"stations: expected distinct station numbers in 1..{MAX_STATIONS},"
                             f" got {stations}")
        self.stations = tuple(sorted(stations))
        if units not in ("cm", "in"):
            raise ValueError(f"units: expected 'cm' or 'in', got {units!r}")
        self.units = units
        self.binary = bool(binary)
        if mode not in ("continuous", "polled"):
            raise ValueError(f"mode: expected 'continuous' or 'polled', got {mode!r}")
        self.mode = mode
        if poll_hz <= 0:
            raise ValueError(f"poll_hz: expected a positive rate, got {poll_hz}")
        self.poll_hz = float(poll_hz)
        self._poll = PollClock(self.poll_hz)  # polls at poll_hz in the polled mode
        self.items = _check_items(items)
        self.select_stations = select_stations
        self.layout = RecordLayout(self.items, self.binary)
        self._serial: serial.SerialBase | None = None
        self._rx = bytearray()
        self._in_junk = False                 # inside a run of unframed bytes (counted once)
        self._poll.reset()
        self._station_lock = threading.Lock()
        self._latest_by_station: dict[int, TrackerSample] = {}
        self.last_status: str | None = None   # the last non-error status record, as text

    # --- the caller side ----------------------------------------------------------------------

    def latest(self, station: int | None = None) -> TrackerSample | None:
        """The newest sample of `station`, or of any station when None; never blocks."""
        if station is None:
            return super().latest()
        with self._station_lock:
            return self._latest_by_station.get(station)

    # --- the device side ----------------------------------------------------------------------

    def _open(self) -> None:
        port = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=READ_TIMEOUT,
                                     write_timeout=WRITE_TIMEOUT)
        try:
            self._configure(port)
        except BaseException:
            port.close()
            raise
        self._serial = port
        self._rx.clear()
        self._in_junk = False
        self._poll.reset()

    def _configure(self, port: serial.SerialBase) -> None:
        port.write(CMD_STOP_CONTINUOUS)
        port.flush()
        time.sleep(SETTLE_TIME)
        port.reset_input_buffer()
        commands = [CMD_BINARY if self.binary else CMD_ASCII,
                    CMD_CENTIMETRES if self.units == "cm" else CMD_INCHES]
        item_list = ",".join(str(item) for item in self.items)
        for station in range(1, MAX_STATIONS + 1):
            wanted = station in self.stations
            if self.select_stations:
                commands.append(f"l{station},{int(wanted)}\r".encode("ascii"))
            if wanted:
                commands.append(f"O{station},{item_list}\r".encode("ascii"))
        if self.mode == "continuous":
            commands.append(CMD_CONTINUOUS)
        port.write(b"".join(commands))
        port.flush()

    def _close(self) -> None:
        port, self._serial = self._serial, None
        # Stopping the output leaves the device quiet for its next user.
        close_port(port, CMD_STOP_CONTINUOUS if self.mode == "continuous" else None)

    def _read(self) -> list[TrackerSample]:
        port = self._serial
        if port is None:
            raise serial.SerialException("FASTRAK port is not open")
        if self.mode == "polled" and self._poll.due():
            port.write(CMD_POINT)
        chunk = port.read(max(1, port.in_waiting))
        if chunk:
            self._rx += chunk
        samples = self._parse_binary() if self.binary else self._parse_ascii()
        if samples:
            with self._station_lock:
                for sample in samples:
                    self._latest_by_station[sample.station] = sample
        return samples

    # --- framing ------------------------------------------------------------------------------

    def _junk(self) -> None:
        """Marks skipped bytes: a run of them counts as one corrupt frame."""
        if not self._in_junk:
            self._in_junk = True
            self._corrupt()

    def _parse_ascii(self) -> list[TrackerSample]:
        samples: list[TrackerSample] = []
        while True:
            end = self._rx.find(CRLF)
            if end < 0:
                if len(self._rx) > MAX_UNFRAMED:      # noise without line ends
                    self._junk()
                    del self._rx[:-self.layout.size]
                break
            line = bytes(self._rx[:end + 2])
            del self._rx[:end + 2]
            self._in_junk = False                     # a line end: framing again
            self._ascii_line(line, samples)
        return samples

    def _ascii_line(self, line: bytes, samples: list[TrackerSample]) -> None:
        if line == CRLF:
            return
        if line[0] == RECORD_STATUS and len(line) <= MAX_STATUS_LENGTH and _printable(line[:-2]):
            self._status(line)
            return
        size = self.layout.size
        if len(line) >= size:
            # Noise in front of a record still leaves the record at the end of the line.
            sample = self._data_record(line[-size:])
            if sample is not None:
                if len(line) > size:
                    self._corrupt()
                if sample is not _IGNORED:
                    samples.append(sample)
                return
        self._corrupt()

    def _parse_binary(self) -> list[TrackerSample]:
        samples: list[TrackerSample] = []
        rx, size, i = self._rx, self.layout.size, 0
        while len(rx) - i >= HEADER_SIZE:
            kind, station = rx[i], rx[i + 1]
            if kind == RECORD_DATA and station in STATION_DIGITS:
                if len(rx) - i < size:
                    break                              # wait for the rest of the record
                sample = self._data_record(bytes(rx[i:i + size]))
                if sample is not None:
                    self._in_junk = False
                    if sample is not _IGNORED:
                        samples.append(sample)
                    i += size
                    continue
            elif kind == RECORD_STATUS and (station in STATION_DIGITS or station == ord(" ")):
                end = rx.find(CRLF, i, i + MAX_STATUS_LENGTH)
                if end < 0 and len(rx) - i < MAX_STATUS_LENGTH:
                    break                              # maybe a status record still arriving
                if end >= 0 and _printable(rx[i:end]):
                    self._status(bytes(rx[i:end + 2]))
                    self._in_junk = False
                    i = end + 2
                    continue
            self._junk()
            i += 1
        del rx[:i]
        return samples

    def _data_record(self, record: bytes):
        """A TrackerSample, _IGNORED for a station not asked for, or None when corrupt."""
        if record[0] != RECORD_DATA or record[1] not in STATION_DIGITS:
            return None
        error = record[2:3]
        if error != b" " and not error.isalpha():
            return None
        try:
            values = self.layout.parse(record)
        except ValueError:
            return None
        station = record[1] - ord("0")
        if station not in self.stations:
            return _IGNORED
        if error != b" ":
            self._error(f"FASTRAK station {station} reports system error "
                        f"{error.decode('ascii')!r}")
        if ITEM_QUATERNION in values:
            quaternion = values[ITEM_QUATERNION]
            quaternion = quaternion / np.linalg.norm(quaternion)
        else:
            quaternion = euler_zyx_to_quaternion(*values[ITEM_ANGLES])
        return TrackerSample(time=time.monotonic(), station=station,
                             position=values[ITEM_POSITION], orientation=quaternion,
                             units=self.units)

    def _status(self, record: bytes) -> None:
        text = _status_text(record)
        if ERROR_MARK.decode() in text:
            code = re.search(r"(-?\d+)\s*$", text)
            detail = f" (code {code.group(1)})" if code else ""
            self._error(f"FASTRAK error record{detail}: {text.strip()}")
        else:
            self.last_status = text


# Returned by _data_record for a well-formed record of a station the caller did not ask for.
_IGNORED = object()


def _check_items(items: Sequence[int]) -> tuple[int, ...]:
    items = tuple(int(item) for item in items)
    unsupported = [item for item in items if item not in SUPPORTED_ITEMS]
    if unsupported:
        raise ValueError(f"items: output list items {unsupported} are not supported "
                         f"(supported: {SUPPORTED_ITEMS})")
    if not items or items[-1] != ITEM_CRLF or items.count(ITEM_CRLF) != 1:
        raise ValueError(f"items: the output list must end with 1 (CR LF), once, so records "
                         f"can be framed; got {items}")
    if ITEM_POSITION not in items:
        raise ValueError(f"items: the output list needs 2 (position); got {items}")
    if ITEM_ANGLES not in items and ITEM_QUATERNION not in items:
        raise ValueError(f"items: the output list needs 4 (Euler angles) or 11 (quaternion);"
                         f" got {items}")
    for item in (ITEM_POSITION, ITEM_ANGLES, ITEM_QUATERNION):
        if items.count(item) > 1:
            raise ValueError(f"items: item {item} appears more than once in {items}")
    return items
