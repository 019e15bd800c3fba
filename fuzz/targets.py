"""Fuzz targets for the Python readers and decoders: one function per target, taking the raw bytes
of one input.

Each target gives the bytes to the code under test in every mode it has (both `on_error` modes of
the log reader, several CSV column specs, several record formats of each device) and lets escape
only what that code documents for bad input: `LogFormatError` from the readers, nothing at all from
the device decoders, which count a bad record in `stats.corrupt_frames` instead. Anything else
escaping is a finding, and so is a numpy RuntimeWarning (an overflow or an invalid value on the
way: the targets run with RuntimeWarning as an error, as the test suite does). The readers' own
warnings (`LogWarning`: a truncated log, clipped CSV values) are documented and ignored. What a
caller relies on in the results (finite values, unit quaternions, times that never decrease,
rejections that are counted) is checked as well (fuzz/checks.py), and a violation raises
`InvariantError`. The importers' targets (Leap, WebXR, MediaPipe, angle maps, LZString) are in
fuzz/import_targets.py and join TARGETS here.

The corpus of each target is `tests/fuzz/<name>/`: plain files of the kind the target reads (a log,
a CSV, a datagram, a stream of device bytes), so a finding is a file that reproduces it with the
public reader. `fuzz/atheris_run.py` drives a target coverage-guided; `tests/fuzz/test_corpus.py`
replays every corpus file.
"""

from __future__ import annotations

import gzip
import struct
from pathlib import Path

import numpy as np
from handsculpt import logs
from handsculpt.devices import cyberglove, fastrak, flock, osc

from fuzz.checks import (
    InvariantError,
    Target,
    check,
    check_log,
    check_unit,
    scratch,
    warnings_policy,
)
from fuzz.import_targets import IMPORT_TARGETS

# A pyserial URL that the drivers accept without opening anything: the decoders are fed directly.
_NO_PORT = "loop://"
# Byte counts of the chunks a stream is fed in after the whole: byte by byte for short inputs
# (where it is cheap), and two odd sizes that cut records anywhere.
_CHUNKS = (5, 64)
_BYTEWISE_MAX = 128


# --------------------------------------------------------------------------------------------------
# Logs


def _read_log_both_modes(path: Path) -> None:
    """read_hands in both modes (any log, one hand or two): each hand's log keeps the GloveLog
    contract and is of the hand it is filed under, in HANDS order; read_log gives the same."""
    for mode in ("raise", "skip"):
        try:
            hands = logs.read_hands(path, on_error=mode)
        except logs.LogFormatError:
            continue
        check(bool(hands) and list(hands) == [h for h in logs.HANDS if h in hands],
              f"read_hands: hands {list(hands)} not one or both of {logs.HANDS} in that order")
        for hand, log in hands.items():
            what = f"read_hands(on_error={mode!r})[{hand!r}]"
            check(log.hand == hand, f"{what}: a log of the {log.hand} hand")
            check_log(log, what)
            if mode == "raise":
                check(log.skipped == 0, f"{what}: skipped lines with on_error='raise'")
        if len(hands) == 1 and log.header.get("version") != 3:
            again = logs.read_log(path, on_error=mode)
            check(again.times.tobytes() == log.times.tobytes(),
                  "read_log and read_hands read different times")


@warnings_policy
def fuzz_log(data: bytes) -> None:
    """read_hands (and read_log) on the bytes as a plain log file."""
    path = scratch("input.hslog")
    path.write_bytes(data)
    _read_log_both_modes(path)


@warnings_policy
def fuzz_log_gz(data: bytes) -> None:
    """read_hands on a gzip log: the bytes as they are when they start with gzip's magic (damaged
    streams, several members), else the bytes compressed (the log text through the gzip path)."""
    if not data.startswith(b"\x1f\x8b"):
        data = gzip.compress(data, mtime=0)
    path = scratch("input.hslog.gz")
    path.write_bytes(data)
    _read_log_both_modes(path)


# --------------------------------------------------------------------------------------------------
# CSV import

# Column specs covering the options of CsvColumns: names with a header, indices without one,
# per-sensor scales, another quaternion order, position only, milliseconds.
CSV_SPECS = (
    (logs.CsvColumns(time="t", sensors=["s0", "s1", "s2"], quaternion=["qw", "qx", "qy", "qz"],
                     position=["x", "y", "z"]), ","),
    (logs.CsvColumns(time=0, sensors=[1, 2], time_scale=0.001, sensor_scale=[2.0, 0.5],
                     sensor_offset=10.0), ","),
    (logs.CsvColumns(time="time", sensors=["a", "b"], quaternion=["x", "y", "z", "w"],
                     quaternion_order="xyzw"), ";"),
    (logs.CsvColumns(time=0, sensors=[1], position=[2, 3, 4], position_scale=10.0), "\t"),
)


@warnings_policy
def fuzz_csv(data: bytes) -> None:
    """import_csv on the bytes as a CSV file, with each spec of CSV_SPECS."""
    path = scratch("input.csv")
    path.write_bytes(data)
    for spec, delimiter in CSV_SPECS:
        try:
            log = logs.import_csv(path, spec, delimiter=delimiter)
        except logs.LogFormatError:
            continue
        check_log(log, f"import_csv(time={spec.time!r})", unit=True)


# --------------------------------------------------------------------------------------------------
# OSC

_BUNDLE_TAG = b"#bundle\x00"


def _bundle_broken(data: bytes) -> bool:
    """Whether an OSC bundle's framing is broken: an element size that is negative or runs past
    the end of its bundle (checked here from the OSC 1.0 layout, not with python-osc)."""
    if not data.startswith(_BUNDLE_TAG):
        return False
    if len(data) < 16:
        return True
    offset = 16  # the tag, then the 8-byte time tag
    while offset < len(data):
        if len(data) - offset < 4:
            return True
        (size,) = struct.unpack_from(">i", data, offset)
        offset += 4
        if size < 0 or size > len(data) - offset:
            return True
        if _bundle_broken(data[offset:offset + size]):
            return True
        offset += size
    return False


@warnings_policy
def fuzz_osc(data: bytes) -> None:
    """OscHand's datagram decoder on the bytes as one UDP datagram."""
    hand = osc.OscHand(port=0, scale=10.0)
    samples = hand._parse_datagram(data, 0.0)
    wrists = hand.wrist.drain()
    corrupt = hand.stats.corrupt_frames
    for sample in samples:
        count = osc.LAYOUT_JOINTS.get(sample.layout)
        check(count is not None, f"joints sample of unknown layout {sample.layout!r}")
        check(sample.joints.shape == (count, 3), f"joints of shape {sample.joints.shape}")
        check(bool(np.all(np.isfinite(sample.joints))), "non-finite joints")
    for wrist in wrists:
        check(wrist.position.shape == (3,) and bool(np.all(np.isfinite(wrist.position))),
               f"wrist position {wrist.position!r}")
        check_unit(wrist.orientation, "wrist orientation")
    used = len(samples) + len(wrists)
    if not data.startswith(_BUNDLE_TAG):
        # One message: it is a sample, a wrist pose or a counted rejection, never two, never none.
        check(used + corrupt == 1, f"a message gave {used} samples and {corrupt} rejections")
    elif _bundle_broken(data):
        check(corrupt >= 1, f"a bundle with broken framing was not counted as corrupt "
               f"({used} samples)")


# --------------------------------------------------------------------------------------------------
# Device streams


def _chunks(data: bytes, size: int):
    return (data[i:i + size] for i in range(0, len(data), size))


def _chunk_sizes(data: bytes) -> tuple[int, ...]:
    """The chunk sizes a stateful decoder is fed `data` in, one fresh decoder each."""
    whole = (len(data) or 1,)
    return whole + _CHUNKS + ((1,) if len(data) <= _BYTEWISE_MAX else ())


# Record formats the CyberGlove framer is run with: both sensor counts, each option, both echoes.
CYBERGLOVE_FORMATS = (
    cyberglove.RecordFormat(sensors=18),
    cyberglove.RecordFormat(sensors=22, timestamp=True, status=True),
    cyberglove.RecordFormat(sensors=22, status=True, echo=cyberglove.ECHO_GET),
    cyberglove.RecordFormat(sensors=18, timestamp=True),
)


def _check_glove_frames(frames, form: cyberglove.RecordFormat) -> None:
    for record, code, bad in frames:
        check(bad in (0, 1), f"framer counted {bad} corrupt frames for one frame")
        check(code is None or ord(code) in cyberglove._ERROR_CODES, f"unknown error code {code!r}")
        if record is None:
            continue
        raw, ticks, status = record
        check(len(raw) == form.sensors and 0 not in raw, f"record of {len(raw)} sensor bytes "
               f"{raw!r}, expected {form.sensors} non-zero bytes")
        check((ticks is not None) == form.timestamp, f"ticks {ticks!r} with timestamp="
               f"{form.timestamp}")
        if ticks is not None:
            check(0 <= ticks < 1 << 32, f"ticks {ticks} outside 32 bits")
        check((status is not None) == form.status, f"status {status!r} with status={form.status}")
        if status is not None:
            check(bool(status & cyberglove.STATUS_ALWAYS), f"status byte 0x{status:02x} lacks "
                   "bit7")


@warnings_policy
def fuzz_cyberglove(data: bytes) -> None:
    """The CyberGlove framer and sample builder on the bytes as a serial stream, fed whole and in
    chunks, for each of CYBERGLOVE_FORMATS."""
    for form in CYBERGLOVE_FORMATS:
        for size in _chunk_sizes(data):
            framer = cyberglove._Framer(form)
            glove = cyberglove.CyberGlove(_NO_PORT, timestamp=form.timestamp, status=form.status)
            frames = [f for chunk in _chunks(data, size) for f in framer.feed(chunk)]
            _check_glove_frames(frames, form)
            samples = glove._samples(frames, 0.0)
            check(glove.stats.corrupt_frames == sum(bad for _, _, bad in frames),
                   "corrupt frames not counted")
            for sample in samples:
                check(sample.raw.dtype == np.uint8 and sample.raw.shape == (form.sensors,),
                       f"glove sample raw {sample.raw!r}")
                plugged = sample.status is None or bool(
                    sample.status & cyberglove.STATUS_GLOVE_PLUGGED)
                check(plugged, "a sample delivered while the status byte says unplugged")


# FASTRAK configurations: the default output list in ASCII and binary, Euler angles with spaces.
FASTRAK_CONFIGS = (
    {"binary": False},
    {"binary": True},
    {"binary": False, "items": (fastrak.ITEM_POSITION, fastrak.ITEM_SPACE, fastrak.ITEM_ANGLES,
                              fastrak.ITEM_CRLF)},
    {"binary": True, "items": (fastrak.ITEM_SPACE, fastrak.ITEM_POSITION, fastrak.ITEM_ANGLES,
                             fastrak.ITEM_QUATERNION, fastrak.ITEM_CRLF)},
)


def _check_tracker(sample, stations, max_position: float, what: str) -> None:
    check(sample.station in stations, f"{what}: sample of station {sample.station}")
    check(sample.position.shape == (3,) and bool(np.all(np.isfinite(sample.position))),
           f"{what}: position {sample.position!r}")
    check(bool(np.all(np.abs(sample.position) <= max_position)),
           f"{what}: position {sample.position!r} beyond {max_position}")
    check_unit(sample.orientation, f"{what}: orientation")


@warnings_policy
def fuzz_fastrak(data: bytes) -> None:
    """The FASTRAK record decoders on the bytes as a serial stream, fed whole and in chunks, for
    each of FASTRAK_CONFIGS (stations 1 and 3 asked for)."""
    for config in FASTRAK_CONFIGS:
        for size in _chunk_sizes(data):
            tracker = fastrak.Fastrak(_NO_PORT, stations=(1, 3), **config)
            parse = tracker._parse_binary if tracker.binary else tracker._parse_ascii
            samples = []
            for chunk in _chunks(data, size):
                tracker._rx += chunk
                samples += parse()
            for sample in samples:
                _check_tracker(sample, (1, 3), fastrak.MAX_POSITION, "FASTRAK")
        # The record parser alone, on the first record's worth of bytes.
        try:
            tracker.layout.parse(data[:tracker.layout.size])
        except ValueError:
            pass


@warnings_policy
def fuzz_flock(data: bytes) -> None:
    """The Flock of Birds record decoder on the bytes as a serial stream, fed whole and in chunks,
    for each record format."""
    for record in flock.RECORD_FORMATS:
        for size in _chunk_sizes(data):
            bird = flock.FlockOfBirds(_NO_PORT, record=record, full_scale=72.0, station=2)
            samples = []
            for chunk in _chunks(data, size):
                bird._rx += chunk
                samples += bird._parse()
            for sample in samples:
                _check_flock(sample, record, bird.full_scale)


def _check_flock(sample, record: str, full_scale: float) -> None:
    """Records without a position carry NaN positions, POSITION records a NaN orientation (the
    module's documented layout); the rest holds as for any tracker."""
    what = f"Flock {record}"
    check(sample.station == 2, f"{what}: sample of station {sample.station}")
    if record in ("position", "position_angles"):
        check(bool(np.all(np.isfinite(sample.position)))
               and bool(np.all(np.abs(sample.position) <= full_scale)),
               f"{what}: position {sample.position!r} outside +-{full_scale}")
    else:
        check(bool(np.all(np.isnan(sample.position))), f"{what}: position {sample.position!r}")
    if record == "position":
        check(bool(np.all(np.isnan(sample.orientation))), f"{what}: orientation "
               f"{sample.orientation!r}")
    else:
        check_unit(sample.orientation, f"{what}: orientation")


TARGETS = {t.name: t for t in (
    Target("log", fuzz_log, 8192),
    Target("log_gz", fuzz_log_gz, 8192),
    Target("csv", fuzz_csv, 4096),
    Target("osc", fuzz_osc, 2048),
    Target("cyberglove", fuzz_cyberglove, 1024),
    Target("fastrak", fuzz_fastrak, 1024),
    Target("flock", fuzz_flock, 1024),
    *IMPORT_TARGETS,
)}

__all__ = ["CSV_SPECS", "TARGETS", "InvariantError", "Target", "check_log"]
