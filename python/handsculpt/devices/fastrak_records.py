"""FASTRAK data records: where an output list puts each item, decoding many records at once, and
which output lists a record of a given length could come from.

The live driver (`devices.fastrak`) decodes one record at a time as it arrives; the capture
importer (`logs.importers.fastrak_capture`) decodes a whole saved stream in arrays. Both use the same
`RecordLayout.decode`, so a record means the same thing to each, and both name the output lists
a record fits (`layouts_of_size`, `fits_text`) when it does not fit the one expected.

Protocol facts (devices.md, FASTRAK): a data record is `0`, the station digit, an error
character (space when fine), then the items of the station's output list in order: 0 a space,
1 CR LF, 2 position XYZ, 4 Euler angles (azimuth, elevation, roll), 11 quaternion (w, x, y, z).
ASCII values are 7 characters wide (Sxxx.xx for positions and angles, Sx.xxxx for quaternions)
and can touch; binary values are little-endian float32.
"""

from __future__ import annotations

import itertools
import re
import struct
from collections.abc import Sequence

import numpy as np

__all__ = ["RecordLayout", "check_items", "fits_text", "layouts_of_size", "mismatch_text"]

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
ASCII_DECIMALS = {ITEM_POSITION: 2, ITEM_ANGLES: 2, ITEM_QUATERNION: 4}
ITEM_NAMES = {ITEM_POSITION: "position", ITEM_ANGLES: "angles", ITEM_QUATERNION: "quaternion"}
# Longest status record.
MAX_STATUS_LENGTH = 80

# Plausibility limits that reject records a resync landed in the middle of.
MAX_POSITION = 1000.0             # no FASTRAK reaches 10 m or 1000 in
ANGLE_SLACK = 0.01                # rounding beyond ±180 / ±90 degrees
MAX_QUATERNION_NORM_ERROR = 0.01  # four decimals leave about 2e-4

# Output lists tried when a record does not fit the expected one: each order of position with
# angles and/or quaternion, the common ones first (2,11 and 2,4 are what drivers send), and up
# to MAX_SPACES space items anywhere between the header and the CR LF. More spaces than that
# are not worth the guesses: no known driver sends more than one.
ITEM_ORDERS = ((2, 11), (2, 4), (2, 4, 11), (2, 11, 4), (4, 2), (11, 2), (4, 2, 11), (11, 2, 4),
               (4, 11, 2), (11, 4, 2))
MAX_SPACES = 4

_SPACE, _SIGN, _DIGIT, _OTHER = 0, 1, 2, 9     # character classes of an ASCII field
# The same fields as regular expressions: spaces, an optional sign, digits, the point and a
# fixed number of decimals.
ASCII_FIELD = {item: re.compile(rb" *[-+]?\d+\.\d{%d}" % decimals)
               for item, decimals in ASCII_DECIMALS.items()}


class RecordLayout:
    """Where each item of an output list sits in a record, and how to read it back."""

    def __init__(self, items: Sequence[int], binary: bool):
        self.items = tuple(items)
        self.binary = bool(binary)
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

    @property
    def name(self) -> str:
        """The list as a user would type it, and the format: "[2,11,1] ascii"."""
        return f"[{','.join(str(i) for i in self.items)}] {'binary' if self.binary else 'ascii'}"

    def __repr__(self) -> str:
        return f"RecordLayout({self.name}, {self.size} bytes)"

    def decode(self, records) -> tuple[dict[int, np.ndarray], np.ndarray]:
        """({item: (m, values) float64}, problems (m,)) of m records of `size` bytes each
        ((m, size) uint8). problems[k] is "" for a good record, else what is wrong with it
        (header, a missing space or CR LF, a bad field, an implausible value), naming the byte."""
        records = np.asarray(records, dtype=np.uint8)
        if records.ndim != 2 or records.shape[1] != self.size:
            raise ValueError(f"records: expected shape (m, {self.size}), got {records.shape}")
        problems = np.full(len(records), "", dtype=object)

        def flag(bad: np.ndarray, text: str) -> None:
            problems[bad & (problems == "")] = text

        error = records[:, 2]
        flag(records[:, 0] != RECORD_DATA, "not a data record (byte 0 is not '0')")
        flag(~np.isin(records[:, 1], np.frombuffer(STATION_DIGITS, np.uint8)),
             "no station digit at byte 1")
        flag(~((error == 32) | ((error | 32) >= ord("a")) & ((error | 32) <= ord("z"))),
             "bad error character at byte 2")
        values: dict[int, np.ndarray] = {}
        for item, offset, count in self.fields:
            if item == ITEM_SPACE:
                flag(records[:, offset] != 32, f"no space at byte {offset}")
            elif item == ITEM_CRLF:
                flag((records[:, offset] != 13) | (records[:, offset + 1] != 10),
                     f"no CR LF at byte {offset}")
            elif self.binary:
                packed = np.ascontiguousarray(records[:, offset:offset + count * 4])
                with np.errstate(invalid="ignore", over="ignore"):   # line noise: sNaN, inf
                    values[item] = packed.view("<f4").astype(np.float64)
            else:
                columns = []
                for k in range(count):
                    start = offset + k * ASCII_FIELD_WIDTH
                    number, ok = _ascii_numbers(records[:, start:start + ASCII_FIELD_WIDTH],
                                                ASCII_DECIMALS[item])
                    flag(~ok, f"bad {ITEM_NAMES[item]} field at byte {start}")
                    columns.append(number)
                values[item] = np.stack(columns, axis=1)
        _flag_implausible(values, flag)
        return values, problems

    def parse(self, record: bytes) -> dict[int, np.ndarray]:
        """{item: values} of one complete record (the header is the caller's to check); raises
        ValueError naming what is wrong.

        The same rules as `decode`, one record at a time without array overhead (a regex and
        struct take ~15-50 us a record, decode ~300-1000 us for one): this is the live
        driver's path. Tests hold the two to the same answers on damaged records."""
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
                        raise ValueError(f"bad {ITEM_NAMES[item]} field at byte {start}")
                    numbers.append(float(text))
                values[item] = np.array(numbers)
        _check_plausible(values)
        return values


def _check_plausible(values: dict[int, np.ndarray]) -> None:
    """`_flag_implausible` for one record: raises ValueError with the same reasons."""
    for item, v in values.items():
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{ITEM_NAMES[item]}: non-finite value")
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
            raise ValueError("quaternion not of unit length")


def _ascii_numbers(chars: np.ndarray, decimals: int) -> tuple[np.ndarray, np.ndarray]:
    """(values, ok) of (m, 7) ASCII fields: spaces, an optional sign, digits, the point and
    `decimals` digits. The digits are summed as integers and divided once, which rounds exactly
    as float(text) does."""
    point = ASCII_FIELD_WIDTH - decimals - 1
    digit = (chars >= ord("0")) & (chars <= ord("9"))
    sign = (chars == ord("-")) | (chars == ord("+"))
    kind = np.where(chars == 32, _SPACE, np.where(sign, _SIGN, np.where(digit, _DIGIT, _OTHER)))
    head = kind[:, :point]
    ok = ((chars[:, point] == ord(".")) & digit[:, point + 1:].all(axis=1)
          & (head[:, -1] == _DIGIT) & (np.diff(head, axis=1) >= 0).all(axis=1)
          & (head <= _DIGIT).all(axis=1) & ((head == _SIGN).sum(axis=1) <= 1))
    powers = np.array([point - 1 - j + decimals for j in range(point)]
                      + [decimals - j for j in range(1, decimals + 1)], dtype=np.int64)
    digits = np.where(digit, chars.astype(np.int64) - ord("0"), 0)
    digits = np.delete(digits, point, axis=1)
    number = (digits * 10 ** powers).sum(axis=1)
    number = np.where((chars == ord("-")).any(axis=1), -number, number)
    return number / 10.0 ** decimals, ok


def _flag_implausible(values: dict[int, np.ndarray], flag) -> None:
    for item, v in values.items():
        flag(~np.isfinite(v).all(axis=1), f"{ITEM_NAMES[item]}: non-finite value")
    with np.errstate(invalid="ignore", over="ignore"):
        if ITEM_POSITION in values:
            flag((np.abs(values[ITEM_POSITION]) > MAX_POSITION).any(axis=1),
                 "position out of range")
        if ITEM_ANGLES in values:
            azimuth, elevation, roll = np.abs(values[ITEM_ANGLES]).T
            flag((azimuth > 180 + ANGLE_SLACK) | (roll > 180 + ANGLE_SLACK)
                 | (elevation > 90 + ANGLE_SLACK), "angles out of range")
        if ITEM_QUATERNION in values:
            norm = np.linalg.norm(values[ITEM_QUATERNION], axis=1)
            flag(np.abs(norm - 1.0) > MAX_QUATERNION_NORM_ERROR, "quaternion not of unit length")


def check_items(items: Sequence[int], what: str = "items") -> tuple[int, ...]:
    """The output list as a tuple, or ValueError: it must hold 2 (position), 4 or 11
    (orientation), each once, and end in 1 (CR LF, the record end), once; 0 anywhere."""
    items = tuple(int(item) for item in items)
    unsupported = [item for item in items if item not in SUPPORTED_ITEMS]
    if unsupported:
        raise ValueError(f"{what}: output list items {unsupported} are not supported "
                         f"(supported: {SUPPORTED_ITEMS})")
    if not items or items[-1] != ITEM_CRLF or items.count(ITEM_CRLF) != 1:
        raise ValueError(f"{what}: the output list must end with 1 (CR LF), once, so records "
                         f"can be framed; got {items}")
    if ITEM_POSITION not in items:
        raise ValueError(f"{what}: the output list needs 2 (position); got {items}")
    if ITEM_ANGLES not in items and ITEM_QUATERNION not in items:
        raise ValueError(f"{what}: the output list needs 4 (Euler angles) or 11 (quaternion);"
                         f" got {items}")
    for item in (ITEM_POSITION, ITEM_ANGLES, ITEM_QUATERNION):
        if items.count(item) > 1:
            raise ValueError(f"{what}: item {item} appears more than once in {items}")
    return items


def _base_size(order: Sequence[int], binary: bool) -> int:
    return RecordLayout((*order, ITEM_CRLF), binary).size


def layouts_of_size(size: int, binary: bool) -> list[RecordLayout]:
    """Every output list (ITEM_ORDERS with up to MAX_SPACES spaces placed anywhere) whose records
    are `size` bytes in the given format: fewest spaces first, then in ITEM_ORDERS order."""
    found = []
    for order in ITEM_ORDERS:
        spaces = size - _base_size(order, binary)
        if not 0 <= spaces <= MAX_SPACES:
            continue
        gaps = len(order) + 1                     # before each value item, and before CR LF
        for places in itertools.combinations_with_replacement(range(gaps), spaces):
            items: list[int] = []
            for gap in range(gaps):
                items += [ITEM_SPACE] * places.count(gap)
                items.append(order[gap] if gap < len(order) else ITEM_CRLF)
            found.append((spaces, RecordLayout(items, binary)))
    found.sort(key=lambda pair: pair[0])          # stable: ITEM_ORDERS order within a count
    return [layout for _, layout in found]


def fits_text(size: int) -> str:
    """Which output lists give records of `size` bytes, in words, for error messages:
    "fits [2,11,1] ascii with 3 spaces (item 0); [4,2,1] ascii ..." or "fits no output list"."""
    fits = []
    for binary in (False, True):
        for order in ITEM_ORDERS:
            spaces = size - _base_size(order, binary)
            if 0 <= spaces <= MAX_SPACES:
                name = RecordLayout((*order, ITEM_CRLF), binary).name
                fits.append(name + (f" with {spaces} space{'s' * (spaces > 1)} (item 0)"
                                    if spaces else ""))
    if not fits:
        def sizes(binary: bool) -> str:
            found = sorted({_base_size(order, binary) for order in ITEM_ORDERS})
            return ", ".join(str(size) for size in found[:-1]) + f" or {found[-1]}"
        return (f"fits no output list of items 2, 4, 11 with up to {MAX_SPACES} spaces "
                f"(ascii lists are {sizes(False)} bytes and binary ones {sizes(True)}, each "
                f"plus one per space)")
    return "fits " + "; ".join(fits)


def mismatch_text(record: bytes, expected: RecordLayout) -> str | None:
    """Why `record` (a framed data record, CR LF included) is not one of `expected`: its length
    against the expected one, and the output lists that decode it, or failing that, the lists
    its length fits. None for a record of the expected length that no other list decodes
    either: that is damage, not another output list."""
    size = len(record)
    if size == expected.size:
        head = (f"records are {size} bytes as the configured output list {expected.name} gives,"
                f" but do not decode as it")
    else:
        head = (f"records are {size} bytes, the configured output list {expected.name} gives "
                f"{expected.size}")
    row = np.frombuffer(record, dtype=np.uint8)[None, :]
    decoding = [layout.name for binary in (expected.binary, not expected.binary)
                for layout in layouts_of_size(size, binary)
                if layout.items != expected.items or layout.binary != expected.binary
                if not layout.decode(row)[1][0]]
    if decoding:
        return f"{head}; they decode as {' or '.join(decoding[:4])}"
    if size == expected.size:
        return None
    return f"{head}; {fits_text(size)}"
