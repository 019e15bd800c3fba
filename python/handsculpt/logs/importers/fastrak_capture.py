"""FASTRAK captures: the bytes a Polhemus FASTRAK sent over its serial line, saved to a file
(a terminal program's log, `cat /dev/ttyUSB0 > capture.raw`), decoded into one "tracker" log
per station without a port or a pseudo-terminal.

    logs = import_fastrak("capture.raw")                   # output list and format detected
    logs = import_fastrak("capture.raw", items="2,4,1", binary=True, units="in")

What the file holds decides everything it can:
- Records are found where a header follows a CR LF (every output list ends in item 1, CR LF):
  `0`, a station digit 1..4 and an error character (space, or a letter) start a data record;
  `2` and a station digit or a space start a status or error record. Bytes before the first
  header (a capture started mid-record) are dropped; a last record cut short is dropped with a
  LogTruncatedWarning.
- Per station, the record length is the most common distance between record starts. The output
  list and the format are the candidates of that length (fastrak_records.layouts_of_size: each
  order of position, angles and quaternion, up to 4 spaces anywhere, ASCII and binary) that
  decode the most records: ASCII fields 7 wide with the point where the item puts it, binary
  float32 that are plausible (positions within 1000, angles within ±180/±90, quaternions of
  unit length). Ties go to the list with fewer tiny non-zero binary values (misaligned bytes
  read as floats give values such as 1e-30), then to fewer spaces, then to the common orders
  (2,11 and 2,4 first); the header names lists that decode as well
  ("output_list_alternatives").
  When none decodes at least half of them, LogFormatError says which lists the length fits.
  `items` and `binary` skip the guess; then records of another length are an error naming the
  byte offset of the first.
- A capture has no time stamps, so times are assumed: each data record takes one slot of the
  device's update cycle, 120 Hz shared by the active stations (devices.md; the emulator does the
  same), so each station's samples are `rate_hz` = 120 / stations apart unless `rate_hz` says
  otherwise; damaged records keep their slot, so a gap stays a gap. The header says
  "clock": "assumed".
- Data records do not say their units (the `U`/`u` command set them): "cm" unless `units`.
- Orientation: the record's quaternion, normalised, when item 11 is in the list, else the
  Euler angles through rotations.euler_zyx_to_quaternion.
Records that fail to decode, and records of another length, are skipped: the log's `skipped`
counts them and the header's "skipped_records" lists the first few with their byte offsets.
Status and error records (`2 E*ERROR* EC -5`) are listed in the header under "capture"; error
records also warn (LogWarning), naming the offset.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Sequence

import numpy as np

from ...devices.fastrak_records import (
    CRLF,
    ERROR_MARK,
    ITEM_ANGLES,
    ITEM_POSITION,
    ITEM_QUATERNION,
    MAX_STATUS_LENGTH,
    RECORD_DATA,
    RECORD_STATUS,
    RecordLayout,
    check_items,
    fits_text,
    layouts_of_size,
)
from ...rotations import euler_zyx_to_quaternion, normalize
from ..format import (FORMAT, GloveLog, LogFormatError, LogTruncatedWarning, LogWarning,
                      open_regular)
from ..takes import split_takes

__all__ = ["import_fastrak", "parse_items"]

SOURCE_FORMAT = "fastrak"
DEVICE = "Polhemus FASTRAK"
# Kind "tracker" is new in HSLOG version 2.
TRACKER_VERSION = 2
# The device's update rate, shared by the active stations (one record per station per cycle).
UPDATE_RATE_HZ = 120.0
# A capture is read whole; beyond this it is not a capture (hours of records are ~100 MB).
MAX_CAPTURE_BYTES = 1 << 30
# Detection: the records each candidate list is tried on (spread over the station's records),
# and the share of them the chosen list must decode.
DETECTION_RECORDS = 2048
# Records each candidate is screened on before it sees DETECTION_RECORDS; one decoding less than
# half of MIN_DECODED_SHARE of these is out.
SCREEN_RECORDS = 64
MIN_DECODED_SHARE = 0.5
# Non-zero binary values below this are seldom a tracker's: misaligned bytes read as floats.
TINY_VALUE = 1e-6
# A station with fewer data records than this that no list decodes is line noise that looked
# like a header, when another station decodes; with none decoding it is an error.
MIN_STATION_RECORDS = 8
# Entries kept in the header's lists of skipped and status records.
MAX_LISTED = 20
WRIST = ("the receiver's position and orientation as the FASTRAK reports them, in its source's "
         "frame; the receiver is taken to sit on the wrist; no hand joints, so no grid column 0")


def parse_items(items: str | Sequence[int]) -> tuple[int, ...]:
    """An output list from "2,11,1" (as typed after `O1,`) or a sequence of ints, checked."""
    if isinstance(items, str):
        try:
            items = [int(part) for part in items.replace(" ", "").split(",") if part]
        except ValueError:
            raise ValueError(f"items: expected numbers separated by commas, got {items!r}")
    return check_items(items)


def _record_starts(data: np.ndarray) -> np.ndarray:
    """Offsets where a record (or an empty CR LF line) starts: offset 0 or just after a CR LF,
    where a data header, a status header or another CR LF follows."""
    n = len(data)
    after = np.flatnonzero((data[:-1] == 13) & (data[1:] == 10)) + 2
    candidates = np.concatenate([[0], after[after < n]]) if n else after
    first = data[candidates]
    second = data[np.minimum(candidates + 1, n - 1)]
    third = data[np.minimum(candidates + 2, n - 1)]
    has_two = candidates + 1 < n
    station = (second >= ord("1")) & (second <= ord("4")) & has_two
    letter = ((third | 32) >= ord("a")) & ((third | 32) <= ord("z"))
    data_start = (first == RECORD_DATA) & station & (candidates + 2 < n) & ((third == 32) | letter)
    status_start = (first == RECORD_STATUS) & (station | ((second == 32) & has_two))
    empty_line = (first == 13) & (second == 10) & has_two
    return candidates[data_start | status_start | empty_line]


def _rows(data: np.ndarray, starts: np.ndarray, size: int) -> np.ndarray:
    """(m, size) uint8: the records of `size` bytes at `starts`."""
    return data[starts[:, None] + np.arange(size)]


def _score(layout: RecordLayout, rows: np.ndarray) -> tuple[float, float]:
    """(share of `rows` that decode, minus the share of decoded binary values that are tiny):
    the first decides, the second breaks ties between lists that decode alike (misaligned
    float32 bytes often read as 1e-30; a real rotation's 6e-17 is rarer, and only a tie-break)."""
    values, problems = layout.decode(rows)
    good = problems == ""
    if not layout.binary or not good.any():
        return float(good.mean()), 0.0
    with np.errstate(invalid="ignore"):
        tiny = np.mean([((v[good] != 0) & (np.abs(v[good]) < TINY_VALUE)).mean()
                        for v in values.values()])
    return float(good.mean()), -float(tiny)


def _choose_layout(path, station: int, data: np.ndarray, starts: np.ndarray, size: int,
                   items: tuple[int, ...] | None, binary: bool | None):
    """(layout, alternatives) for the station's records of `size` bytes, or LogFormatError."""
    formats = (False, True) if binary is None else (binary,)
    if items is not None:
        candidates = [RecordLayout(items, b) for b in formats]
        fitting = [c for c in candidates if c.size == size]
        if not fitting:
            sizes = " or ".join(f"{c.size} ({c.name})" for c in candidates)
            raise LogFormatError(path, None, f"station {station}: records are {size} bytes (the "
                                 f"first at byte offset {int(starts[0])}), the output list gives "
                                 f"{sizes}; the length {fits_text(size)}")
        return fitting[0], []            # one at most: ASCII and binary sizes always differ
    fitting = sorted((c for b in formats for c in layouts_of_size(size, b)),
                     key=lambda c: c.items.count(0))
    pick = np.unique(np.linspace(0, len(starts) - 1, min(len(starts), DETECTION_RECORDS))
                     .astype(np.int64))
    rows = _rows(data, starts[pick], size)
    # A few records first: most candidates fail on every record, and need not see them all.
    few = rows[::max(1, len(rows) // SCREEN_RECORDS)]
    scores = [_score(c, rows) if _score(c, few)[0] >= MIN_DECODED_SHARE / 2 else (0.0, 0.0)
              for c in fitting]
    best = max(scores, default=(0.0, 0.0))
    if best[0] < MIN_DECODED_SHARE:
        tried = (f"; none of these decodes them (the best, {fitting[scores.index(best)].name}, "
                 f"{best[0]:.0%})" if fitting else "")
        raise LogFormatError(path, None, f"station {station}: records are {size} bytes "
                             f"({len(starts)} of them, the first at byte offset "
                             f"{int(starts[0])}): {fits_text(size)}{tried}; give the output "
                             f"list (items) and format if known")
    chosen = scores.index(best)
    alternatives = [c.name for c, s in zip(fitting, scores) if s == best and c is not
                    fitting[chosen]]
    return fitting[chosen], alternatives


def _status_records(path, data: bytes, starts, ends, statuses) -> tuple[list, list]:
    """(status records, malformed offsets) of the segments starting with `2`; one warning
    for the error records among them, naming the first and the count."""
    found, bad, errors = [], [], []
    for k in statuses:
        start, end = int(starts[k]), int(ends[k])
        text = data[start:end]
        if (text.endswith(CRLF) and len(text) <= MAX_STATUS_LENGTH
                and all(32 <= b < 127 for b in text[:-2])):
            entry = {"offset": start, "text": text[:-2].decode("ascii")}
            found.append(entry)
            if ERROR_MARK in text:
                errors.append(entry)
        else:
            bad.append(start)
    if errors:
        more = f" ({len(errors)} error records in all)" if len(errors) > 1 else ""
        warnings.warn(f"{path}: byte offset {errors[0]['offset']}: the FASTRAK sent an error "
                      f"record {errors[0]['text']!r}{more}", LogWarning, stacklevel=3)
    return found, bad


def _check_options(hand, rate_hz, units, items, binary):
    if hand not in (None, "left", "right"):
        raise ValueError(f"hand: expected None, 'left' or 'right', got {hand!r}")
    if rate_hz is not None and not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz)
                                    and rate_hz > 0):
        raise ValueError(f"rate_hz: expected a positive rate in Hz, got {rate_hz!r}")
    if units not in (None, "cm", "in"):
        raise ValueError(f"units: expected 'cm' or 'in', got {units!r}")
    if binary not in (None, True, False):
        raise ValueError(f"binary: expected None, True or False, got {binary!r}")
    return None if items is None else parse_items(items)


def import_fastrak(path: str | os.PathLike, *, hand: str | None = None, split: bool = True,
                   items: str | Sequence[int] | None = None, binary: bool | None = None,
                   rate_hz: float | None = None, units: str | None = None) -> list[GloveLog]:
    """One "tracker" GloveLog per station of the capture at `path`, ordered by station (see the
    module docstring for what is detected and assumed).

    hand: the hand whose wrist carries the receivers ("left"/"right"), stored as the log's hand
    model; None: "right", said to be a default. split: accepted for the importer interface;
    the assumed clock never steps back, so each log is one take either way (take 1 of 1).
    items, binary: the output list ("2,11,1" or a sequence) and format, when known; rate_hz:
    samples per second per station; units: "cm" or "in" (default "cm")."""
    items = _check_options(hand, rate_hz, units, items, binary)
    size_on_disk = os.path.getsize(path)
    if size_on_disk > MAX_CAPTURE_BYTES:
        raise LogFormatError(path, None, f"{size_on_disk} bytes: larger than a capture can be "
                             f"({MAX_CAPTURE_BYTES})")
    with open_regular(path) as handle:       # a FIFO or a device: refused, never read
        raw = handle.read()
    data = np.frombuffer(raw, dtype=np.uint8)
    starts = _record_starts(data)
    if not len(starts):
        raise LogFormatError(path, None, "no FASTRAK record: no '0' + station digit header "
                             "after a CR LF (is this a capture of a FASTRAK?)")
    ends = np.append(starts[1:], len(data))
    kinds = data[starts]
    lengths = ends - starts
    digits = data[np.minimum(starts + 1, len(data) - 1)].astype(np.int64)
    stations_of = np.where(kinds == RECORD_DATA, digits - ord("0"), 0)
    complete = np.ones(len(starts), dtype=bool)
    if len(raw) < 2 or raw[-2:] != CRLF:
        complete[-1] = False
        warnings.warn(f"{path}: the capture ends inside a record (byte offset {int(starts[-1])},"
                      f" {int(lengths[-1])} bytes); dropped", LogTruncatedWarning, stacklevel=2)
    status, bad_status = _status_records(path, raw, starts, ends,
                                         np.flatnonzero((kinds == RECORD_STATUS) & complete))
    capture = {"bytes": len(raw), "leading_bytes": int(starts[0]),
               "status_records": status[:MAX_LISTED], "status_count": len(status),
               "malformed_status": len(bad_status)}

    layouts: dict[int, tuple[RecordLayout, list]] = {}
    ignored = []
    for station in np.unique(stations_of[stations_of > 0]).tolist():
        mine = (stations_of == station) & complete
        if not mine.any():
            continue
        size = int(np.bincount(lengths[mine]).argmax())
        try:
            layouts[station] = _choose_layout(path, station, data, starts[mine & (lengths == size)],
                                              size, items, binary)
        except LogFormatError as error:
            if mine.sum() >= MIN_STATION_RECORDS:
                raise
            ignored.append((station, error))
    if not layouts:
        if ignored:                     # only a few records, none decoding: the first's error
            raise ignored[0][1]
        raise LogFormatError(path, None, "no complete FASTRAK data record")
    capture["ignored_stations"] = [station for station, _ in ignored]

    # Slots of the update cycle: one per data record of a decoded station (two for a damaged
    # run as long as two records, and so on); status records and empty lines take none.
    record_size = np.zeros(len(starts), dtype=np.int64)
    for station, (layout, _) in layouts.items():
        record_size[stations_of == station] = layout.size
    slots = np.where(record_size > 0, np.maximum(1, np.rint(lengths / np.maximum(record_size, 1))),
                     0).astype(np.int64)
    slot = np.cumsum(slots) - slots
    active = len(layouts)
    per_station = float(rate_hz) if rate_hz is not None else UPDATE_RATE_HZ / active
    times_all = slot / (per_station * active)

    logs = []
    for station, (layout, alternatives) in sorted(layouts.items()):
        logs += _station_log(path, raw, data, starts, lengths, complete, stations_of == station,
                             times_all, station, layout, alternatives, capture,
                             {"hand": hand, "units": units or "cm", "rate_hz": per_station,
                              "given": items is not None, "units_given": units is not None})
    return logs


def _station_log(path, raw, data, starts, lengths, complete, mine, times_all, station,
                 layout: RecordLayout, alternatives, capture, options) -> list[GloveLog]:
    """The log of one station: its records of the layout's length, decoded; the rest skipped."""
    fits = mine & complete & (lengths == layout.size)
    values, problems = layout.decode(_rows(data, starts[fits], layout.size))
    good = problems == ""
    if not good.any():
        raise LogFormatError(path, None, f"station {station}: no record decodes as {layout.name}"
                             f" (byte offset {int(starts[fits][0])}: {problems[0]})")
    other = np.flatnonzero(mine & complete & ~fits)
    failed = np.flatnonzero(fits)[~good]
    skipped = sorted([(int(starts[k]), f"{int(lengths[k])} bytes, not {layout.size}")
                      for k in other[:MAX_LISTED]]
                     + [(int(starts[k]), reason) for k, reason in
                        zip(failed[:MAX_LISTED], problems[~good][:MAX_LISTED])])[:MAX_LISTED]
    position = values[ITEM_POSITION][good]
    if ITEM_QUATERNION in values:
        orientation = normalize(values[ITEM_QUATERNION][good])
    else:
        orientation = euler_zyx_to_quaternion(*values[ITEM_ANGLES][good].T)
    errors = data[starts[fits][good] + 2]
    station_errors = {chr(c): int(n) for c, n in zip(*np.unique(errors[errors != 32],
                                                                return_counts=True))}
    hand = options["hand"]
    header = {
        "format": FORMAT, "version": TRACKER_VERSION, "kind": "tracker", "hand": hand or "right",
        "device": DEVICE,
        "station": station, "units": options["units"], "rate_hz": options["rate_hz"],
        "clock": "assumed", "calibration": {}, "hand_model": {"handedness": hand or "right"},
        "handedness_source": "declared" if hand else "default", "wrist": WRIST,
        "source": {"format": SOURCE_FORMAT, "file": os.path.basename(os.fspath(path))},
        "output_list": list(layout.items), "binary": layout.binary,
        "output_list_source": "given" if options["given"] else "detected",
        "output_list_alternatives": alternatives, "record_bytes": layout.size,
        "units_source": "given" if options["units_given"] else "default",
        "station_errors": station_errors, "capture": capture,
        "skipped_records": [{"offset": offset, "reason": reason} for offset, reason in skipped],
    }
    log = GloveLog(header=header, times=times_all[fits][good].astype(np.float64),
                   position=position, orientation=orientation,
                   has_pose=np.ones(int(good.sum()), dtype=bool), path=str(path),
                   skipped=len(other) + len(failed), truncated=not bool(complete[-1]))
    return split_takes(log)
