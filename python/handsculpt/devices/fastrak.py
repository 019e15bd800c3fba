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
last_error. When a station's records keep failing at one length (MISMATCH_RECORDS in a row), the
cause is usually an output list other than the configured one (a unit set up by other software,
a station not configured): last_error then says so, "FASTRAK station 1: records are 75 bytes,
the configured output list [2,11,1] ascii gives 54; they decode as [2,4,11,1] ascii", naming the
lists that decode the record or, failing that, the lists its length fits (fastrak_records). A
port that vanishes makes the read fail, and the base class reconnects.
"""

from __future__ import annotations

import re
import threading
import time
from typing import Iterable, Sequence

import numpy as np
import serial

from .base import TrackerSample
from .ports import check_port
from .serial_util import PollClock, SerialTracker
from ..rotations import euler_zyx_to_quaternion
from .fastrak_records import (CRLF, DEFAULT_ITEMS, ERROR_MARK, HEADER_SIZE, ITEM_ANGLES,
                              ITEM_POSITION, ITEM_QUATERNION, MAX_STATIONS, MAX_STATUS_LENGTH,
                              RECORD_DATA, RECORD_STATUS, STATION_DIGITS, RecordLayout,
                              check_items, mismatch_text)
# Protocol names kept importable from here, where they were first defined (`X as X`).
from .fastrak_records import ITEM_CRLF as ITEM_CRLF
from .fastrak_records import ITEM_SPACE as ITEM_SPACE
from .fastrak_records import MAX_POSITION as MAX_POSITION
from .fastrak_records import SUPPORTED_ITEMS as SUPPORTED_ITEMS

__all__ = ["Fastrak", "RecordLayout"]

# --- protocol constants -----------------------------------------------------------------------

CMD_POINT = b"P"
CMD_CONTINUOUS = b"C"
CMD_STOP_CONTINUOUS = b"c"
CMD_ASCII = b"F"
CMD_BINARY = b"f"
CMD_INCHES = b"U"
CMD_CENTIMETRES = b"u"

# Link timing, in seconds.
READ_TIMEOUT = 0.05               # one _read step waits at most this long for bytes
WRITE_TIMEOUT = 0.5
SETTLE_TIME = 0.05                # after `c`, for records already on the way
# The most unframed ASCII kept while waiting for a line end.
MAX_UNFRAMED = 512
# Framed data records in a row, all of one length the output list does not give, before
# last_error names the mismatch: line noise rarely repeats a wrong length this often, a device
# sending another output list does at once.
MISMATCH_RECORDS = 8
# Bytes a binary reader waits for after a record that failed, to find where the next one starts
# and so measure the failed one: more than the longest output list's record.
MAX_RECORD_LENGTH = 128


def _status_text(record: bytes) -> str:
    return record.rstrip(b"\r\n").decode("ascii", "replace")


def _printable(data: bytes) -> bool:
    return all(32 <= b < 127 for b in data)


class Fastrak(SerialTracker):
    """A FASTRAK on a serial port (or any pyserial URL: socket://, rfc2217://).

    stations: the stations to enable and report, 1..4.
    units: "cm" or "in" for positions.
    binary: float32 records instead of ASCII (exact to the device's float, fewer bytes).
    mode: "continuous" (`C`) or "polled" (`P` at `poll_hz`).
    items: the output list, which must hold 2 (position), 4 or 11 (orientation) and end in
        1 (CR LF, the record end); 0 (space) may appear anywhere.
    select_stations: send `l<st>,<0|1>` so only `stations` report (faster updates per station).
    """

    DEVICE = "FASTRAK"
    POLL_COMMAND = CMD_POINT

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
        self.items = check_items(items)
        self.select_stations = select_stations
        self.layout = RecordLayout(self.items, self.binary)
        self._serial: serial.SerialBase | None = None
        self._rx = bytearray()
        self._in_junk = False                 # inside a run of unframed bytes (counted once)
        self._poll.reset()
        self._station_lock = threading.Lock()
        self._latest_by_station: dict[int, TrackerSample] = {}
        self.last_status: str | None = None   # the last non-error status record, as text
        # station -> (length, records in a row, message) of data records that did not decode
        self._mismatch: dict[int, tuple[int | None, int, str | None]] = {}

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
        self._mismatch.clear()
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

    def _polled(self) -> bool:
        return self.mode == "polled"

    def _goodbye(self) -> bytes | None:
        return CMD_STOP_CONTINUOUS if self.mode == "continuous" else None

    # --- framing ------------------------------------------------------------------------------

    def _parse(self) -> list[TrackerSample]:
        samples = self._parse_binary() if self.binary else self._parse_ascii()
        if samples:
            with self._station_lock:
                for sample in samples:
                    self._latest_by_station[sample.station] = sample
        return samples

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
        if line[0] == RECORD_DATA and line[1:2] in _STATION_BYTES:
            self._mismatched(line)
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
                # Measure the failed record up to the next record start, waiting for it a
                # little; the scan below still resynchronises byte by byte.
                start = self._next_start(i)
                if start is None and len(rx) - i < MAX_RECORD_LENGTH:
                    break
                if start is not None:
                    self._mismatched(bytes(rx[i:start]))
                    self._in_junk = False          # each framed record counts as one frame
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

    def _next_start(self, i: int) -> int | None:
        """Where the record after the one at rx[i] starts: the first CR LF after its header
        that a data or status header follows, within MAX_RECORD_LENGTH; None if not there."""
        rx = self._rx
        end = min(len(rx), i + MAX_RECORD_LENGTH)
        j = rx.find(CRLF, i + HEADER_SIZE, end)
        while 0 <= j and j + 4 <= len(rx):
            kind, station = rx[j + 2], rx[j + 3:j + 4]
            if ((kind == RECORD_DATA and station in _STATION_BYTES)
                    or (kind == RECORD_STATUS and (station in _STATION_BYTES or station == b" "))):
                return j + 2
            j = rx.find(CRLF, j + 1, end)
        return None

    def _mismatched(self, record: bytes) -> None:
        """Counts a framed data record that did not decode. After MISMATCH_RECORDS of one
        station in a row, all of one length, last_error says why when the cause is the output
        list (see fastrak_records.mismatch_text), and says it again every MISMATCH_RECORDS."""
        station = record[1] - ord("0")
        length, run, text = self._mismatch.get(station, (None, 0, None))
        if len(record) != length:
            length, run, text = len(record), 0, None
        run += 1
        if run == MISMATCH_RECORDS:
            text = mismatch_text(record, self.layout)
        if text is not None and run % MISMATCH_RECORDS == 0:
            self._error(f"FASTRAK station {station}: {text}")
        self._mismatch[station] = (length, run, text)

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
        self._mismatch.pop(station, None)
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


_STATION_BYTES = tuple(bytes([digit]) for digit in STATION_DIGITS)
# Returned by _data_record for a well-formed record of a station the caller did not ask for.
_IGNORED = object()
