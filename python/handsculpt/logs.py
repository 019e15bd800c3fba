"""Glove logs: record live sources to a file, read them back, replay them, and import CSV files
written by other glove software.

The log format, "HSLOG 1"
=========================
A log is UTF-8 text, one record per line, lines ended by LF. A path ending in ``.gz`` is written
gzip-compressed; the reader recognises gzip by its magic bytes, whatever the name. The writer
writes bytes, so a log is the same file on every system; the reader also takes CRLF line ends and
a UTF-8 byte order mark, as a log saved by a Windows editor has them.

Line 1, the header: the magic ``#handsculpt-log``, one space, then one JSON object on the same
line::

    #handsculpt-log {"format":"HSLOG","version":1,"kind":"glove","device":"CyberGlove II",
                     "sensors":22,"units":"cm","rate_hz":100.0,"clock":"monotonic",
                     "created":"2025-01-01T12:00:00Z","calibration":{...},"hand_model":{...}}

  format     "HSLOG"
  version    1; a reader refuses versions it does not know
  kind       "glove" (raw sensor bytes) or "joints" (hand joints from a network tracker)
  sensors    glove logs: sensor bytes per sample (18 or 22 for a CyberGlove)
  joints     joints logs: joints per sample; layout: their layout ("mediapipe21", "openxr26",
             "grid5x5"), or null
  device     free text naming the device, or null
  units      the units of positions ("cm", "in", "mm", "m")
  rate_hz    the nominal sample rate, or null
  clock      what the times count: "monotonic" (host time.monotonic() seconds) unless told otherwise
  created    when the log was opened, UTC, ISO 8601
  calibration, hand_model
             opaque JSON objects supplied by the recording application ({} when none)
  anything else the writer was given in `extra`

Every further line is one sample, fields separated by single spaces; numbers are written with
Python's shortest round-trip repr, so they read back bit for bit:

  glove:   TIME SENSORS [X Y Z QW QX QY QZ]
           SENSORS is the sensor bytes as one hexadecimal string, two digits per sensor, in the
           glove's sensor order (22 sensors: 44 digits).
  joints:  TIME X0 Y0 Z0 X1 Y1 Z1 ... [X Y Z QW QX QY QZ]
           3 numbers per joint.

  TIME is seconds, never decreasing from one sample to the next. The optional last seven numbers
  are the wrist (tracker) pose: position in `units`, then a unit quaternion (w, x, y, z); a sample
  either has all seven or none. Lines that start with ``#`` after the header are comments and blank
  lines are ignored.

Robustness: the writer only ever writes whole lines and flushes at least every `FLUSH_INTERVAL`
seconds (gzip: with Z_SYNC_FLUSH, so what was flushed can be decompressed without the rest), and
fsyncs on close. A process killed mid-recording therefore leaves a readable log that lacks at most
its last second. The reader treats a final line without its LF as cut off: it drops it and warns
(`LogTruncatedWarning`); a gzip stream without its trailer is read as far as it goes, with the same
warning.

Limits: the reader streams the file (gzip inflated piece by piece), so its memory follows the
samples it keeps, not the size of the file or of what it inflates to. It refuses, as a malformed
line (LogFormatError naming the file, line and field; skipped and counted with on_error="skip"),
a line longer than MAX_LINE_BYTES, a time beyond ±MAX_TIME seconds and a position, joint
coordinate or quaternion component beyond ±MAX_COORDINATE (1e12: past it a value could overflow
float32 on its way into the core); it refuses the whole file for a header line longer than
MAX_HEADER_BYTES, JSON nested too deeply for Python's parser, or more than MAX_SENSORS sensors
(MAX_JOINTS joints). Damaged gzip data is reported with the byte offset in the file where zlib
met it. The writer refuses values the reader would refuse. `import_csv` keeps the same limits on
times and pose values after scaling, refuses a line longer than MAX_LINE_BYTES characters, a field
past the csv module's field limit and a used cell that is not UTF-8 (each naming the line), and
scales that are not finite or are zero.
"""

from __future__ import annotations

import array
import csv
import dataclasses
import datetime
import gzip
import json
import math
import os
import threading
import time
import warnings
import zlib
from collections import deque
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence

import numpy as np

from .devices.base import GloveSample, JointsSample, TrackerSample
from .devices.rotations import IDENTITY, MAX_COORDINATE, slerp

__all__ = [
    "CsvColumns",
    "CsvRangeWarning",
    "FLUSH_INTERVAL",
    "GloveLog",
    "LogFormatError",
    "LogTruncatedWarning",
    "LogWarning",
    "LogWriter",
    "MAGIC",
    "MAX_HEADER_BYTES",
    "MAX_JOINTS",
    "MAX_LINE_BYTES",
    "MAX_SENSORS",
    "MAX_TIME",
    "Recorder",
    "Replay",
    "ReplayFrame",
    "VERSION",
    "import_csv",
    "read_log",
    "write_log",
]

MAGIC = "#handsculpt-log"
FORMAT = "HSLOG"
VERSION = 1
KINDS = ("glove", "joints")
# The writer flushes to the operating system at least this often (seconds), so a killed process
# loses less than a second.
FLUSH_INTERVAL = 0.5
# ... and sooner when this many bytes wait, to bound memory.
FLUSH_BYTES = 1 << 20
# Values in the optional pose group: x y z qw qx qy qz.
POSE_VALUES = 7
POSE_FIELDS = ("position x", "position y", "position z", "orientation w", "orientation x",
               "orientation y", "orientation z")
# Header keys the writer fills itself; `extra` may not override them.
_RESERVED_KEYS = ("format", "version", "kind", "device", "sensors", "joints", "layout", "units",
                  "rate_hz", "clock", "created", "calibration", "hand_model")
# Centimetres per unit, for converting tracker positions into the log's units.
_CM_PER_UNIT = {"cm": 1.0, "mm": 0.1, "m": 100.0, "in": 2.54}
# Quaternions shorter than this cannot be normalised.
_MIN_QUAT_NORM = 1e-9
_GZIP_MAGIC = b"\x1f\x8b"
# Bytes read from a log file at a time (and fed to the gzip decompressor).
_GZIP_CHUNK = 1 << 16
# Most bytes the decompressor hands out per call: a few kilobytes of gzip can inflate to
# gigabytes, and this keeps what is inflated but not yet parsed small.
_INFLATE_CHUNK = 1 << 18
# Reader limits. A sample line of MAX_JOINTS joints with a pose, each number in repr's 25
# characters at most, is 77 KB; a longer line is damage, and the cap bounds the memory one line can
# take however the file was made.
MAX_LINE_BYTES = 1 << 20
# The header holds calibration tables and the hand model, a few kilobytes; 16 MiB leaves room for
# any `extra` a recording application adds.
MAX_HEADER_BYTES = 1 << 24
# Sensor bytes per glove sample (a CyberGlove has 18 or 22) and joints per joints sample (26 in
# OpenXR): far above any device, low enough that every valid line fits MAX_LINE_BYTES.
MAX_SENSORS = 256
MAX_JOINTS = 1024
# Sample times (seconds): 1e10 s is three centuries, past any monotonic clock and Unix time, so a
# larger time is damage or a unit mistake (milliseconds since 1970 are 1.7e12), and spans of
# such times stay exact enough to count frames at any rate.
MAX_TIME = 1e10
# Frames interpolated together by Replay.frames.
_FRAME_CHUNK = 1024


class LogWarning(UserWarning):
    """Base of the warnings about glove logs."""


class LogTruncatedWarning(LogWarning):
    """The log ends early (cut-off last line, missing gzip trailer); what came before is intact."""


class CsvRangeWarning(LogWarning):
    """CSV sensor values fell outside 0..255 after scaling and were clipped."""


class LogFormatError(ValueError):
    """A log (or CSV) that breaks the format; names the file, the line and what was wrong."""

    def __init__(self, path: Any, line: int | None, reason: str):
        self.path = str(path)
        self.line = line
        self.reason = reason
        where = self.path if line is None else f"{self.path}, line {line}"
        super().__init__(f"{where}: {reason}")


# --------------------------------------------------------------------------------------------------
# The log in memory


@dataclasses.dataclass
class GloveLog:
    """A log read into arrays. Rows are samples, oldest first.

    times (n,) float64 seconds; raw (n, sensors) uint8 for glove logs, else None; joints (n, k, 3)
    for joints logs, else None; position (n, 3) and orientation (n, 4) (w, x, y, z) when any
    sample has a pose, else None, with NaN rows where `has_pose` is False.
    """

    header: dict
    times: np.ndarray
    raw: np.ndarray | None = None
    position: np.ndarray | None = None
    orientation: np.ndarray | None = None
    joints: np.ndarray | None = None
    has_pose: np.ndarray | None = None
    path: str | None = None
    skipped: int = 0                                        # malformed lines skipped
    skipped_lines: list = dataclasses.field(default_factory=list)   # (line number, reason)
    truncated: bool = False                                 # the file was cut off

    def __post_init__(self):
        if self.has_pose is None:
            self.has_pose = np.zeros(len(self.times), dtype=bool)

    def __len__(self) -> int:
        return len(self.times)

    @property
    def kind(self) -> str:
        return self.header["kind"]

    @property
    def sensors(self) -> int | None:
        return self.header.get("sensors")

    @property
    def layout(self) -> str | None:
        return self.header.get("layout")

    @property
    def units(self) -> str:
        return self.header.get("units", "cm")


# --------------------------------------------------------------------------------------------------
# Writing


def _utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _layout_joints(layout: str) -> int:
    from .devices.osc import LAYOUT_JOINTS  # only joints logs need the network layouts

    try:
        return LAYOUT_JOINTS[layout]
    except KeyError:
        raise ValueError(f"layout: expected one of {sorted(LAYOUT_JOINTS)} or give joints=, "
                         f"got {layout!r}") from None


def _fmt(values: Sequence[float]) -> str:
    return " ".join(map(float.__repr__, values))


def _check_pose(position: Any, orientation: Any) -> list[float] | None:
    if position is None and orientation is None:
        return None
    if position is None or orientation is None:
        raise ValueError("pose: give both position and orientation, or neither")
    pos = np.asarray(position, dtype=np.float64)
    quat = np.asarray(orientation, dtype=np.float64)
    if pos.shape != (3,):
        raise ValueError(f"position: expected shape (3,), got {pos.shape}")
    if quat.shape != (4,):
        raise ValueError(f"orientation: expected a (w, x, y, z) quaternion of shape (4,), "
                         f"got {quat.shape}")
    pose = np.concatenate([pos, quat])
    if not np.all(np.isfinite(pose)):
        raise ValueError(f"pose: expected finite values, got {pose.tolist()}")
    if np.abs(pose).max() > MAX_COORDINATE:
        raise ValueError(f"pose: {pose.tolist()} has values beyond ±{MAX_COORDINATE:g}, the "
                         "limit the reader takes")
    if np.linalg.norm(quat) < _MIN_QUAT_NORM:
        raise ValueError("orientation: quaternion has zero length")
    return pose.tolist()


class LogWriter:
    """Writes an HSLOG 1 file (see the module docstring). Use as a context manager.

    kind "glove" takes `write(time, raw, position=None, orientation=None)`; kind "joints" takes
    `write_joints(time, joints, ...)`; `write_sample(sample, tracker=None)` takes either sample
    type. Lines are kept in memory and written whole at each flush, which happens once the oldest
    unwritten line is `flush_interval` seconds old (checked by each write and by a background
    thread that wakes four times per interval, so pauses in writing do not hold data back): data
    reaches the operating system within 1.25 x flush_interval (0.625 s by default). close() fsyncs.
    overwrite=False refuses to replace an existing file (FileExistsError).
    """

    def __init__(self, path: str | os.PathLike, *, kind: str = "glove", sensors: int = 22,
                 layout: str | None = None, joints: int | None = None, device: str | None = None,
                 units: str = "cm", rate_hz: float | None = None, calibration: dict | None = None,
                 hand_model: dict | None = None, clock: str = "monotonic",
                 extra: Mapping[str, Any] | None = None, overwrite: bool = False,
                 flush_interval: float = FLUSH_INTERVAL, compresslevel: int = 6):
        if kind not in KINDS:
            raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")
        if not flush_interval > 0:
            raise ValueError(f"flush_interval: expected seconds > 0, got {flush_interval}")
        header: dict[str, Any] = {"format": FORMAT, "version": VERSION, "kind": kind,
                                  "device": device}
        if kind == "glove":
            if not 1 <= int(sensors) <= MAX_SENSORS:
                raise ValueError(f"sensors: expected 1..{MAX_SENSORS}, got {sensors}")
            header["sensors"] = self.sensors = int(sensors)
        else:
            count = int(joints) if joints is not None else _layout_joints(layout)
            if not 1 <= count <= MAX_JOINTS:
                raise ValueError(f"joints: expected 1..{MAX_JOINTS}, got {count}")
            header["joints"] = self.joints = count
            header["layout"] = layout
        header.update(units=units, rate_hz=None if rate_hz is None else float(rate_hz),
                      clock=clock, created=_utc_now(), calibration=dict(calibration or {}),
                      hand_model=dict(hand_model or {}))
        for key, value in (extra or {}).items():
            if key in _RESERVED_KEYS:
                raise ValueError(f"extra: key {key!r} is a header field the writer sets")
            header[key] = value
        for key, value in header.items():
            try:
                json.dumps(value, allow_nan=False)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"header field {key!r} is not plain JSON: {exc}") from None
        self.header = header
        self.kind = kind
        self.units = units
        self.path = Path(path)
        self.flush_interval = float(flush_interval)
        self.samples_written = 0
        self._last_time = -math.inf
        self._pending: list[str] = []
        self._pending_bytes = 0
        self._pending_since = math.inf    # host time of the oldest line not yet flushed
        self._lock = threading.Lock()
        self._closed = threading.Event()

        # Unbuffered file: only our flushes move bytes, and only whole lines.
        self._file = open(self.path, "wb" if overwrite else "xb", buffering=0)
        self._gzip = None
        if self.path.suffix == ".gz":
            self._gzip = gzip.GzipFile(fileobj=self._file, mode="wb", compresslevel=compresslevel)
        self._pending.append(MAGIC + " " + json.dumps(header, separators=(",", ":"),
                                                      allow_nan=False) + "\n")
        with self._lock:
            self._flush_locked()
        self._flusher = threading.Thread(target=self._flush_loop, daemon=True,
                                         name=f"handsculpt-log-{self.path.name}")
        self._flusher.start()

    # --- context manager ------------------------------------------------------------------------

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed.is_set()

    # --- writing --------------------------------------------------------------------------------

    def _check_time(self, t: float) -> float:
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"time: expected finite seconds, got {t}")
        if abs(t) > MAX_TIME:
            raise ValueError(f"time: {t!r} s is beyond ±{MAX_TIME:g} s, the limit the reader takes")
        if t < self._last_time:
            raise ValueError(f"time: {t!r} is before the previous sample's {self._last_time!r}")
        return t

    def write(self, time: float, raw: Any, position: Any = None, orientation: Any = None) -> None:
        """Appends one glove sample: raw (sensors,) values 0..255, optional tracker pose."""
        if self.kind != "glove":
            raise ValueError("write: this is a joints log; use write_joints")
        values = np.asarray(raw)
        if values.shape != (self.sensors,):
            raise ValueError(f"raw: expected shape ({self.sensors},), got {values.shape}")
        if values.dtype != np.uint8:
            if not (np.all(np.isfinite(values)) and np.all(values == np.round(values))
                    and values.min() >= 0 and values.max() <= 255):
                raise ValueError(f"raw: expected integers 0..255, got {values.tolist()}")
            values = values.astype(np.uint8)
        pose = _check_pose(position, orientation)
        with self._lock:
            t = self._check_time(time)
            line = f"{t!r} {values.tobytes().hex()}"
            self._append(t, line if pose is None else f"{line} {_fmt(pose)}")

    def write_joints(self, time: float, joints: Any, position: Any = None,
                     orientation: Any = None) -> None:
        """Appends one joints sample: joints (k, 3), optional wrist pose."""
        if self.kind != "joints":
            raise ValueError("write_joints: this is a glove log; use write")
        pts = np.asarray(joints, dtype=np.float64)
        if pts.shape != (self.joints, 3):
            raise ValueError(f"joints: expected shape ({self.joints}, 3), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("joints: expected finite values")
        if pts.size and np.abs(pts).max() > MAX_COORDINATE:
            raise ValueError(f"joints: values beyond ±{MAX_COORDINATE:g}, the limit the reader "
                             "takes")
        pose = _check_pose(position, orientation)
        with self._lock:
            t = self._check_time(time)
            line = f"{t!r} {_fmt(pts.ravel().tolist())}"
            self._append(t, line if pose is None else f"{line} {_fmt(pose)}")

    def write_sample(self, sample: GloveSample | JointsSample,
                     tracker: TrackerSample | None = None) -> None:
        """Appends a live source's sample, with the pose of `tracker` (converted to `units`)."""
        position = orientation = None
        if tracker is not None:
            position = np.asarray(tracker.position, dtype=np.float64) * _unit_factor(
                tracker.units, self.units)
            orientation = tracker.orientation
        if isinstance(sample, GloveSample):
            self.write(sample.time, sample.raw, position, orientation)
        elif isinstance(sample, JointsSample):
            self.write_joints(sample.time, sample.joints, position, orientation)
        else:
            raise TypeError(f"write_sample: expected GloveSample or JointsSample, "
                            f"got {type(sample).__name__}")

    def _append(self, t: float, line: str) -> None:
        if self.closed:
            raise ValueError(f"{self.path}: the log is closed")
        now = time.monotonic()
        if not self._pending:
            self._pending_since = now
        self._pending.append(line + "\n")
        self._pending_bytes += len(line) + 1
        self._last_time = t
        self.samples_written += 1
        if self._pending_bytes >= FLUSH_BYTES or now - self._pending_since >= self.flush_interval:
            self._flush_locked()

    # --- flushing -------------------------------------------------------------------------------

    def _flush_locked(self) -> None:
        if self._pending:
            data = "".join(self._pending).encode("utf-8")
            self._pending.clear()
            self._pending_bytes = 0
            if self._gzip is not None:
                self._gzip.write(data)
                self._gzip.flush()  # Z_SYNC_FLUSH: everything so far decompresses on its own
            else:
                view = memoryview(data)
                while view:  # raw writes may be partial
                    view = view[self._file.write(view):]
        self._pending_since = math.inf

    def _flush_loop(self) -> None:
        # Waking four times per interval bounds the age of unflushed lines by 1.25 intervals.
        while not self._closed.wait(self.flush_interval / 4):
            with self._lock:
                if self._closed.is_set():
                    return
                if time.monotonic() - self._pending_since >= self.flush_interval:
                    self._flush_locked()

    def flush(self) -> None:
        """Writes everything pending to the operating system now."""
        with self._lock:
            if not self.closed:
                self._flush_locked()

    def close(self) -> None:
        """Flushes, ends the gzip stream, fsyncs and closes. Safe to call twice."""
        with self._lock:
            if self.closed:
                return
            self._closed.set()
            try:
                self._flush_locked()
                if self._gzip is not None:
                    self._gzip.close()  # writes the trailer; leaves our file open
                os.fsync(self._file.fileno())
            finally:
                self._file.close()
        if self._flusher is not threading.current_thread():
            self._flusher.join(1.0)


def _unit_factor(source: str, target: str) -> float:
    if source == target:
        return 1.0
    try:
        return _CM_PER_UNIT[source] / _CM_PER_UNIT[target]
    except KeyError:
        raise ValueError(f"units: cannot convert {source!r} to {target!r}; known units are "
                         f"{sorted(_CM_PER_UNIT)}") from None


def write_log(log: GloveLog, path: str | os.PathLike, *, overwrite: bool = False) -> None:
    """Writes a GloveLog (for example from `import_csv`) as an HSLOG 1 file."""
    header = dict(log.header)
    own = {key: header.pop(key, None) for key in _RESERVED_KEYS}
    kind = own["kind"] or "glove"
    options: dict[str, Any] = dict(
        kind=kind, device=own["device"], units=own["units"] or "cm", rate_hz=own["rate_hz"],
        clock=own["clock"] or "monotonic", calibration=own["calibration"],
        hand_model=own["hand_model"], extra=header, overwrite=overwrite)
    if kind == "glove":
        options["sensors"] = log.raw.shape[1]
    else:
        options.update(joints=log.joints.shape[1], layout=own["layout"])
    with LogWriter(path, **options) as writer:
        for i in range(len(log)):
            pose = (log.position[i], log.orientation[i]) if log.has_pose[i] else (None, None)
            if kind == "glove":
                writer.write(log.times[i], log.raw[i], *pose)
            else:
                writer.write_joints(log.times[i], log.joints[i], *pose)


# --------------------------------------------------------------------------------------------------
# Recording live sources


class Recorder:
    """Drains a live source (and optionally a tracker) into a LogWriter on a thread.

    source: any object with drain() returning GloveSample or JointsSample (a LiveSource).
    tracker: optional object with drain() returning TrackerSample (a tracker LiveSource, or an
    OscHand's `wrist` channel); each sample gets the pose of the tracker sample nearest in time if
    that is within `max_tracker_age` seconds, else no pose. station: keep only that tracker station.
    The writer stays open; the caller closes it. stop() re-raises an error the thread met.
    """

    # Most tracker samples kept for pairing (older ones also go once out of reach in time).
    TRACKER_HISTORY = 4096

    def __init__(self, writer: LogWriter, source: Any, tracker: Any = None, *,
                 station: int | None = None, max_tracker_age: float = 0.1,
                 poll_interval: float = 0.005):
        self.writer = writer
        self.source = source
        self.tracker = tracker
        self.station = station
        self.max_tracker_age = float(max_tracker_age)
        self.poll_interval = float(poll_interval)
        self.samples_recorded = 0
        self.error: BaseException | None = None
        self._recent: deque = deque(maxlen=self.TRACKER_HISTORY)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> "Recorder":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> "Recorder":
        if self.running:
            return self
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, daemon=True, name="handsculpt-recorder")
        self._thread.start()
        return self

    def stop(self) -> None:
        """Records what is still buffered, stops the thread; re-raises the thread's error."""
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join()
        if self.error is not None:
            error, self.error = self.error, None
            raise error

    def _nearest_pose(self, t: float) -> TrackerSample | None:
        # Source samples come in time order, so tracker samples too old for this one are too old
        # for every later one.
        while self._recent and self._recent[0].time < t - self.max_tracker_age:
            self._recent.popleft()
        best = None
        for sample in self._recent:
            if best is None or abs(sample.time - t) < abs(best.time - t):
                best = sample
        if best is None or abs(best.time - t) > self.max_tracker_age:
            return None
        return best

    def record_pending(self) -> int:
        """Writes what the sources hold now; returns the number of samples written."""
        if self.tracker is not None:
            for sample in self.tracker.drain():
                if self.station is None or sample.station == self.station:
                    self._recent.append(sample)
        count = 0
        for sample in self.source.drain():
            self.writer.write_sample(sample, self._nearest_pose(sample.time))
            count += 1
        self.samples_recorded += count
        return count

    def _run(self) -> None:
        try:
            while not self._stop.wait(self.poll_interval):
                self.record_pending()
            self.record_pending()
        except BaseException as exc:  # handed to stop(), which re-raises it on the caller's thread
            self.error = exc


# --------------------------------------------------------------------------------------------------
# Reading


class _Bytes:
    """The bytes of a log file in pieces of bounded size, inflated on the fly when it is gzip.

    Iterating yields the pieces; afterwards `short` says why the data ended early (a damaged or
    unfinished gzip stream), or is None. At most _GZIP_CHUNK compressed and _INFLATE_CHUNK
    inflated bytes are held at a time, however far the file inflates.
    """

    def __init__(self, handle: Any, path: Any, on_error: str):
        self.handle = handle
        self.path = path
        self.on_error = on_error
        self.short: str | None = None
        self.gzip = False

    def __iter__(self) -> Iterator[bytes]:
        first = self.handle.read(_GZIP_CHUNK)
        self.gzip = first.startswith(_GZIP_MAGIC)
        if not self.gzip:
            chunk = first
            while chunk:
                yield chunk
                chunk = self.handle.read(_GZIP_CHUNK)
            return
        yield from self._inflate(first)

    def _inflate(self, pending: bytes) -> Iterator[bytes]:
        offset = 0                  # the file offset of pending[0]
        while pending:              # one gzip member per pass
            inflater = zlib.decompressobj(wbits=zlib.MAX_WBITS | 16)
            full = False            # the last call stopped at the output cap: more may follow
            while not inflater.eof:
                if not pending and not full:
                    pending = self.handle.read(_GZIP_CHUNK)
                    if not pending:
                        self.short = "no gzip trailer (the writer was probably killed)"
                        return
                before = inflater.copy()
                try:
                    out = inflater.decompress(pending, _INFLATE_CHUNK)
                except zlib.error as exc:
                    # Feed the same bytes again one at a time from the state before them: that
                    # yields what they hold up to the damage and finds the byte zlib refuses.
                    at = offset + (yield from self._up_to_damage(before, pending))
                    if self.on_error == "raise":
                        raise LogFormatError(self.path, None, f"corrupt gzip data at byte {at} "
                                             f"of the file ({exc})") from None
                    self.short = f"corrupt gzip data at byte {at} ({exc}; kept what came before)"
                    return
                full = len(out) == _INFLATE_CHUNK
                rest = inflater.unused_data if inflater.eof else inflater.unconsumed_tail
                offset += len(pending) - len(rest)
                pending = rest
                if out:
                    yield out
            if len(pending) < len(_GZIP_MAGIC):
                pending += self.handle.read(_GZIP_CHUNK)
            if not pending.startswith(_GZIP_MAGIC):
                return  # trailing padding, as gzip itself ignores

    @staticmethod
    def _up_to_damage(state: Any, data: bytes) -> Iterator[bytes]:
        """Feeds `data` byte by byte to a decompressor `state`, yielding the output; returns the
        index of the byte zlib refuses (the last one if none is refused)."""
        for i in range(len(data)):
            piece = data[i:i + 1]
            full = True
            try:
                while piece or full:
                    out = state.decompress(piece, _INFLATE_CHUNK)
                    piece, full = state.unconsumed_tail, len(out) == _INFLATE_CHUNK
                    if out:
                        yield out
            except zlib.error:
                return i
        return max(len(data) - 1, 0)


class _Lines:
    """Splits pieces of bytes into lines without their LF.

    A line longer than its limit (`first_limit` for line 1, `limit` after) is not kept: it comes
    out as None once its LF arrives, so one line never holds more than its limit in memory.
    Afterwards `tail` is the length of a last line that has no LF (0 when the data ends with one).
    """

    def __init__(self, pieces: Iterable[bytes], first_limit: int, limit: int):
        self.pieces = pieces
        self.first_limit = first_limit
        self.limit = limit
        self.tail = 0

    def __iter__(self) -> Iterator[bytes | None]:
        carry: list[bytes] = []     # the start of the current line
        held = 0                    # its length so far, counted even once dropped
        dropped = False             # the current line passed its limit
        limit = self.first_limit
        for piece in self.pieces:
            parts = piece.split(b"\n")
            for part in parts[:-1]:
                held += len(part)
                if dropped or held > limit:
                    yield None
                else:
                    yield b"".join(carry) + part if carry else part
                carry, held, dropped, limit = [], 0, False, self.limit
            part = parts[-1]
            held += len(part)
            if held > limit:
                carry, dropped = [], True
            elif part and not dropped:
                carry.append(part)
        self.tail = held


def _parse_header(line: bytes | None, path: Any) -> dict:
    if line is None:
        raise LogFormatError(path, 1, f"header: longer than {MAX_HEADER_BYTES} bytes (the "
                             "limit for a header line)")
    # utf-8-sig: a BOM, as some Windows editors write, is not part of the magic.
    text = line.decode("utf-8-sig", errors="replace").rstrip("\r")
    if not text.startswith(MAGIC + " "):
        raise LogFormatError(path, 1, f"not a HandSculpt log: expected the header "
                             f"{MAGIC!r} followed by JSON, got {text[:40]!r}")
    try:
        header = json.loads(text[len(MAGIC) + 1:])
    except ValueError as exc:  # JSONDecodeError, and integers past Python's digit limit
        raise LogFormatError(path, 1, f"header: invalid JSON: {exc}") from None
    except RecursionError:
        raise LogFormatError(path, 1, "header: invalid JSON: nested too deeply") from None
    if not isinstance(header, dict):
        raise LogFormatError(path, 1, "header: expected a JSON object")
    version = header.get("version")
    if version != VERSION:
        raise LogFormatError(path, 1, f"header: version {_short_repr(version)} not supported "
                             f"(this reader knows version {VERSION})")
    kind = header.get("kind")
    if kind not in KINDS:
        raise LogFormatError(path, 1, f"header: kind: expected one of {KINDS}, "
                             f"got {_short_repr(kind)}")
    for key, types, expected in (("units", (str, type(None)), "a string or null"),
                                 ("layout", (str, type(None)), "a string or null"),
                                 ("calibration", dict, "a JSON object"),
                                 ("hand_model", dict, "a JSON object")):
        if key in header and not isinstance(header[key], types):
            raise LogFormatError(path, 1, f"header: {key}: expected {expected}, "
                                 f"got {_short_repr(header[key])}")
    field = "sensors" if kind == "glove" else "joints"
    count = header.get(field)
    most = MAX_SENSORS if kind == "glove" else MAX_JOINTS
    if not isinstance(count, int) or isinstance(count, bool) or not 1 <= count <= most:
        raise LogFormatError(path, 1, f"header: {field}: expected a positive integer up to "
                             f"{most}, got {_short_repr(count)}")
    return header


def _short_repr(value: Any) -> str:
    """repr(value) cut to a readable length (a header value may be megabytes long)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10 ** 40:
        return f"a {len(str(abs(value)))}-digit number"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class _BadLine(Exception):
    pass


def _number(token: str, field: str, limit: float = MAX_COORDINATE) -> float:
    try:
        value = float(token)
    except ValueError:
        raise _BadLine(f"{field}: expected a number, got {token[:40]!r}") from None
    if not math.isfinite(value):
        raise _BadLine(f"{field}: expected a finite number, got {token!r}")
    if abs(value) > limit:
        raise _BadLine(f"{field}: {token} is beyond ±{limit:g}, the limit for this field")
    return value


def _parse_pose(tokens: list[str]) -> list[float]:
    pose = [_number(token, field) for token, field in zip(tokens, POSE_FIELDS)]
    if math.hypot(*pose[3:]) < _MIN_QUAT_NORM:
        raise _BadLine("orientation: quaternion has zero length")
    return pose


def read_log(path: str | os.PathLike, on_error: str = "raise") -> GloveLog:
    """Reads an HSLOG 1 file (plain or gzip) into a GloveLog.

    A cut-off last line (no LF) or a missing gzip trailer gives a LogTruncatedWarning and the data
    before it. A malformed line raises LogFormatError (a ValueError naming the file, the line
    number and the problem) with on_error="raise"; with on_error="skip" it is skipped and counted
    in `skipped` / `skipped_lines`. A bad or missing header always raises, and so does damaged
    gzip data with on_error="raise" (naming its byte offset in the file; "skip" keeps what came
    before it, with a LogTruncatedWarning).

    The file is read as a stream, gzip inflated piece by piece: memory holds the samples read, not
    the file. Limits, each refusing what no real log holds: a sample line (or comment) of at most
    MAX_LINE_BYTES, a header of at most MAX_HEADER_BYTES, at most MAX_SENSORS sensors or
    MAX_JOINTS joints, times within ±MAX_TIME s, positions, joints and quaternion components
    within ±MAX_COORDINATE.
    """
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error: expected 'raise' or 'skip', got {on_error!r}")
    with open(path, "rb") as handle:
        source = _Bytes(handle, path, on_error)
        pieces = iter(source)
        lines = _Lines(pieces, MAX_HEADER_BYTES, MAX_LINE_BYTES)
        numbered = enumerate(lines, start=1)
        first = next(numbered, None)
        if first is None:
            if lines.tail:
                problem = "no complete header line"
            else:
                problem = f"nothing to read ({source.short})" if source.short else "empty file"
            raise LogFormatError(path, 1, problem)
        header = _parse_header(first[1], path)
        try:
            log, last_line = _read_samples(numbered, header, path, on_error)
        except LogFormatError as bad_line:
            if source.gzip and bad_line.line is not None:
                # Damaged gzip data can inflate to malformed lines before zlib notices (a
                # checksum is only checked at the end): the damage is the real problem.
                try:
                    for _ in pieces:
                        pass
                except LogFormatError as damage:
                    raise LogFormatError(path, None, f"{damage.reason}; line {bad_line.line} "
                                         f"before it is malformed: {bad_line.reason}") from None
            raise
    truncation = []
    if source.short:
        truncation.append(source.short)
    if lines.tail:
        truncation.append(f"line {last_line + 1} is cut off ({lines.tail} bytes dropped)")
    if truncation:
        log.truncated = True
        warnings.warn(f"{path}: the log is truncated: {'; '.join(truncation)}",
                      LogTruncatedWarning, stacklevel=2)
    return log


def _read_samples(numbered: Iterator[tuple[int, bytes | None]], header: dict, path: Any,
                  on_error: str) -> tuple[GloveLog, int]:
    """Parses the sample lines after the header into compact arrays; returns the log and the
    number of the last complete line."""
    glove = header["kind"] == "glove"
    width = header["sensors"] if glove else 3 * header["joints"]
    data_tokens = 1 if glove else width
    times = array.array("d")
    raws = bytearray()
    joints = array.array("d")
    pose_values = array.array("d")
    has_pose = bytearray()
    skipped: list[tuple[int, str]] = []
    last_time = -math.inf
    number = 1
    for number, line in numbered:
        try:
            if line is None:
                raise _BadLine(f"longer than {MAX_LINE_BYTES} bytes (the limit for a line)")
            text = line.decode("ascii").strip()
            if not text or text.startswith("#"):
                continue
            tokens = text.split()
            if len(tokens) not in (1 + data_tokens, 1 + data_tokens + POSE_VALUES):
                what = "time, sensor hex" if glove else f"time, {width} joint coordinates"
                raise _BadLine(f"expected {1 + data_tokens} fields ({what}) or "
                               f"{1 + data_tokens + POSE_VALUES} (with a pose), "
                               f"got {len(tokens)}")
            t = _number(tokens[0], "time", MAX_TIME)
            if t < last_time:
                raise _BadLine(f"time: {tokens[0]} is before the previous sample's {last_time!r}")
            if glove:
                digits = tokens[1]
                if len(digits) != 2 * width:
                    raise _BadLine(f"sensors: expected {2 * width} hex digits ({width} sensors), "
                                   f"got {len(digits)}")
                try:
                    raw = bytes.fromhex(digits)
                except ValueError:
                    raise _BadLine(f"sensors: not hexadecimal: {digits!r}") from None
            else:
                coords = [_number(token, f"joint {i // 3} {'xyz'[i % 3]}")
                          for i, token in enumerate(tokens[1:1 + width])]
            pose = _parse_pose(tokens[1 + data_tokens:]) if len(tokens) > 1 + data_tokens else None
        except UnicodeDecodeError:
            reason = "not ASCII text"
        except _BadLine as exc:
            reason = str(exc)
        else:
            last_time = t
            times.append(t)
            has_pose.append(pose is not None)
            if pose is not None:
                pose_values.extend(pose)
            if glove:
                raws += raw
            else:
                joints.extend(coords)
            continue
        if on_error == "raise":
            raise LogFormatError(path, number, reason)
        skipped.append((number, reason))

    n = len(times)
    log = GloveLog(header=header, times=_float_array(times), path=str(path),
                   skipped=len(skipped), skipped_lines=skipped)
    if glove:
        log.raw = (np.frombuffer(raws, dtype=np.uint8) if n else np.zeros(0, np.uint8)).reshape(
            n, width)
    else:
        log.joints = _float_array(joints).reshape(n, header["joints"], 3)
    _set_pose_table(log, np.frombuffer(has_pose, dtype=bool) if n else np.zeros(0, bool),
                    _float_array(pose_values))
    return log, number


def _float_array(values: array.array) -> np.ndarray:
    """A float64 array on the memory of `values`, without a copy."""
    return np.frombuffer(values, dtype=np.float64) if len(values) else np.zeros(0)


def _set_pose_table(log: GloveLog, has_pose: np.ndarray, values: np.ndarray) -> None:
    """Fills position and orientation from the poses of the samples with one (values: 7 each)."""
    log.has_pose = has_pose
    if not has_pose.any():
        return
    table = np.full((len(has_pose), POSE_VALUES), np.nan)
    table[has_pose] = values.reshape(-1, POSE_VALUES)
    log.position, log.orientation = table[:, :3].copy(), table[:, 3:].copy()


def _set_poses(log: GloveLog, poses: list[list[float] | None]) -> None:
    has_pose = np.array([pose is not None for pose in poses], dtype=bool)
    values = np.array([pose for pose in poses if pose is not None], dtype=np.float64)
    _set_pose_table(log, has_pose, values)


# --------------------------------------------------------------------------------------------------
# Replay


@dataclasses.dataclass(frozen=True)
class ReplayFrame:
    """One replayed instant. From `Replay.at` the values are interpolated (raw is float64); from
    `Replay.sample` they are the recorded ones (raw is uint8). None where the log has no such data
    (or, for the pose, no pose near that time)."""

    time: float
    index: int                          # the recorded sample at or before `time`
    raw: np.ndarray | None              # (sensors,)
    position: np.ndarray | None         # (3,)
    orientation: np.ndarray | None      # (4,) (w, x, y, z)
    joints: np.ndarray | None           # (k, 3)


class Replay:
    """Plays a GloveLog back: by time (`at`, `frames`, `play`) or by sample (`sample`, iteration).

    Interpolation between the samples around t: sensors, positions and joints linearly,
    orientation by slerp; times before the first sample or after the last are clamped to it. When
    only one of the two samples has a pose, its pose is held; when neither has, there is none.
    A cursor (`seek`, `time`) is where iteration and `play` start.
    """

    def __init__(self, log: GloveLog | str | os.PathLike):
        self.log = log if isinstance(log, GloveLog) else read_log(log)
        if len(self.log) == 0:
            raise ValueError(f"{self.log.path or 'log'}: no samples to replay")
        self.times = self.log.times
        self._cursor = float(self.times[0])

    def __len__(self) -> int:
        return len(self.times)

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def time(self) -> float:
        """The cursor."""
        return self._cursor

    def seek(self, t: float) -> int:
        """Moves the cursor to t (clamped to the log); returns the sample index at or before it."""
        if not math.isfinite(t):
            raise ValueError(f"t: expected finite seconds, got {t}")
        self._cursor = min(max(float(t), self.start), self.end)
        return self.index_at(self._cursor)

    def index_at(self, t: float) -> int:
        """The index of the last sample at or before t (0 before the start)."""
        return max(int(np.searchsorted(self.times, t, side="right")) - 1, 0)

    def sample(self, i: int) -> ReplayFrame:
        """Sample i exactly as recorded (negative i counts from the end)."""
        n = len(self.times)
        if not -n <= i < n:
            raise IndexError(f"sample index {i} out of range for {n} samples")
        i %= n
        log = self.log
        pose = bool(log.has_pose[i])
        return ReplayFrame(
            time=float(self.times[i]), index=i,
            raw=None if log.raw is None else log.raw[i].copy(),
            position=log.position[i].copy() if pose else None,
            orientation=log.orientation[i].copy() if pose else None,
            joints=None if log.joints is None else log.joints[i].copy())

    def _interpolate(self, ts: np.ndarray) -> dict[str, np.ndarray | None]:
        """Interpolated arrays for the times ts (m,): time, index, raw, position, orientation,
        joints (NaN pose rows where there is no pose)."""
        times, log = self.times, self.log
        n = len(times)
        ts = np.asarray(ts, dtype=np.float64)
        if not np.isfinite(ts).all():
            raise ValueError(f"times: expected finite seconds, got {ts[~np.isfinite(ts)][:3]}")
        ts = np.clip(ts, times[0], times[-1])
        i0 = np.clip(np.searchsorted(times, ts, side="right") - 1, 0, n - 1)
        i1 = np.minimum(i0 + 1, n - 1)
        span = times[i1] - times[i0]
        u = np.where(span > 0, (ts - times[i0]) / np.where(span > 0, span, 1.0), 0.0)

        def lerp(values: np.ndarray) -> np.ndarray:
            a = values[i0].astype(np.float64)
            b = values[i1].astype(np.float64)
            shape = (-1,) + (1,) * (a.ndim - 1)
            return a + (b - a) * u.reshape(shape)

        out: dict[str, Any] = {"time": ts, "index": i0, "raw": None, "joints": None,
                               "position": None, "orientation": None}
        if log.raw is not None:
            out["raw"] = lerp(log.raw)
        if log.joints is not None:
            out["joints"] = lerp(log.joints)
        if log.position is not None:
            has0, has1 = log.has_pose[i0], log.has_pose[i1]
            position = lerp(np.nan_to_num(log.position))
            # Rows where neither sample has a pose slerp identities; they become NaN below.
            known = np.where(log.has_pose[:, None], log.orientation, IDENTITY)
            orientation = slerp(np.where(has0[:, None], known[i0], known[i1]),
                                np.where(has1[:, None], known[i1], known[i0]), u)
            # Hold the one pose there is; none when neither sample has one.
            only0, only1 = has0 & ~has1, has1 & ~has0
            position[only0] = log.position[i0[only0]]
            position[only1] = log.position[i1[only1]]
            orientation[only0] = log.orientation[i0[only0]]
            orientation[only1] = log.orientation[i1[only1]]
            neither = ~has0 & ~has1
            position[neither] = np.nan
            orientation[neither] = np.nan
            out["position"], out["orientation"] = position, orientation
        return out

    @staticmethod
    def _frame(arrays: dict[str, Any], j: int) -> ReplayFrame:
        def row(name: str) -> np.ndarray | None:
            values = arrays[name]
            if values is None or np.isnan(values[j]).any():
                return None
            return values[j]

        return ReplayFrame(time=float(arrays["time"][j]), index=int(arrays["index"][j]),
                           raw=row("raw"), position=row("position"),
                           orientation=row("orientation"), joints=row("joints"))

    def at(self, t: float) -> ReplayFrame:
        """The interpolated state at time t (clamped to the log)."""
        return self._frame(self._interpolate(np.array([t], dtype=np.float64)), 0)

    def _span(self, rate_hz: float, start: float | None, end: float | None) -> tuple[float, int]:
        """The first time and the number of frames at rate_hz up to the last; ValueError naming
        the argument when one is not a finite number or the frames cannot be counted."""
        values = {}
        for name, value, default in (("rate_hz", rate_hz, None), ("start", start, self.start),
                                     ("end", end, self.end)):
            try:
                values[name] = default if value is None else float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name}: expected a number, got {value!r}") from None
            if not math.isfinite(values[name]):
                raise ValueError(f"{name}: expected a finite number, got {value!r}")
        rate, first, last = values["rate_hz"], values["start"], values["end"]
        if not rate > 0:
            raise ValueError(f"rate_hz: expected > 0, got {rate_hz}")
        span = (last - first) * rate
        if not math.isfinite(span):
            raise ValueError(f"rate_hz: {rate_hz!r} Hz over {last - first!r} s is more frames "
                             "than can be counted")
        # The small epsilon keeps a frame that lands on `last` up to rounding.
        return first, max(math.floor(span + 1e-9) + 1, 0)

    def frames(self, rate_hz: float, start: float | None = None,
               end: float | None = None) -> Iterator[ReplayFrame]:
        """Interpolated frames at start, start + 1/rate_hz, ... up to end (default: the whole log).

        The hook for hand-grid conversion: each frame carries raw sensors, pose and joints.
        """
        first, count = self._span(rate_hz, start, end)
        for chunk in range(0, count, _FRAME_CHUNK):
            steps = np.arange(chunk, min(chunk + _FRAME_CHUNK, count), dtype=np.float64)
            arrays = self._interpolate(first + steps / rate_hz)
            for j in range(len(steps)):
                yield self._frame(arrays, j)

    def play(self, rate_hz: float, *, realtime: bool = False,
             speed: float = 1.0) -> Iterator[tuple[float, ReplayFrame]]:
        """(time, frame) at rate_hz from the cursor to the end; the cursor follows. realtime paces
        the frames by the host clock (speed > 1 plays faster)."""
        if not speed > 0:
            raise ValueError(f"speed: expected > 0, got {speed}")
        origin_log, origin_wall = self._cursor, time.monotonic()
        for frame in self.frames(rate_hz, start=self._cursor):
            if realtime:
                delay = origin_wall + (frame.time - origin_log) / speed - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            self._cursor = frame.time
            yield frame.time, frame

    def _from_header(self, field: str, build: Any) -> Any:
        """build(header[field]), a LogFormatError naming the file and the field where the
        header's JSON does not describe one (wrong fields, types or values)."""
        try:
            return build(self.log.header[field])
        except (TypeError, ValueError, KeyError, IndexError) as exc:
            raise LogFormatError(self.log.path or "log", None, f"header: {field}: {exc}") from None

    def hand(self, model=None, calibration=None):
        """The hand model and calibration for this log: the given ones, else the header's, else
        the defaults (an average right hand, the default calibration for its sensor count)."""
        from .hand import Calibration, HandModel

        header = self.log.header
        if model is None:
            model = self._from_header("hand_model", HandModel.from_dict) \
                if header.get("hand_model") else HandModel()
        if calibration is None and self.log.kind == "glove":
            calibration = self._from_header("calibration", Calibration.from_dict) \
                if header.get("calibration") else Calibration.default(self.log.sensors)
        if calibration is not None and self.log.kind == "glove" and \
                calibration.sensors != self.log.sensors:
            raise ValueError(f"calibration: has {calibration.sensors} sensors, the log "
                             f"{self.log.sensors}")
        return model, calibration

    def grids_at(self, times, *, model=None, calibration=None) -> np.ndarray:
        """(m, 5, 5, 3) hand grids in millimetres at the times (m,), vectorised: glove logs
        through the calibration and hand model, placed by the wrist pose where there is one (in
        the hand frame where there is none); joint logs mapped onto the grid."""
        from .hand import UNIT_MM
        from .devices.osc import joints_to_grid

        arrays = self._interpolate(np.atleast_1d(np.asarray(times, dtype=np.float64)))
        model, calibration = self.hand(model, calibration)
        units = self.log.units
        if units not in UNIT_MM:
            raise ValueError(f"{self.log.path or 'log'}: units {units!r} are not one of "
                             f"{', '.join(UNIT_MM)}")
        if self.log.kind == "joints":
            return joints_to_grid(arrays["joints"], self.log.layout) * UNIT_MM[units]
        angles = calibration.angles(arrays["raw"])
        grids = model.grid(angles)
        position, orientation = arrays["position"], arrays["orientation"]
        if position is not None:
            posed = ~np.isnan(position).any(axis=1) & ~np.isnan(orientation).any(axis=1)
            if posed.any():
                grids[posed] = model.place(grids[posed], position[posed], orientation[posed],
                                           units=units)
        return grids

    def grids(self, rate_hz: float, start: float | None = None, end: float | None = None, *,
              model=None, calibration=None) -> Iterator[tuple[float, np.ndarray]]:
        """(time, (5, 5, 3) grid in mm) at rate_hz from start to end (default: the whole log),
        computed in vectorised chunks: the iterator of hand grids for batch use."""
        first, count = self._span(rate_hz, start, end)
        model, calibration = self.hand(model, calibration)
        for chunk in range(0, count, _FRAME_CHUNK):
            ts = first + np.arange(chunk, min(chunk + _FRAME_CHUNK, count)) / rate_hz
            for t, grid in zip(ts, self.grids_at(ts, model=model, calibration=calibration)):
                yield float(t), grid

    def __iter__(self) -> Iterator[tuple[float, ReplayFrame]]:
        """(time, recorded sample) from the cursor on; the cursor follows."""
        first = int(np.searchsorted(self.times, self._cursor, side="left"))
        for i in range(first, len(self.times)):
            self._cursor = float(self.times[i])
            yield self._cursor, self.sample(i)


# --------------------------------------------------------------------------------------------------
# CSV import


@dataclasses.dataclass
class CsvColumns:
    """Where a CSV file keeps what a glove log needs. Columns are header names (str) or 0-based
    indices (int).

    time, time_scale: the time column; seconds = value * time_scale (0.001 for milliseconds).
    sensors: the sensor columns in HandSculpt's sensor order; raw = round(value * sensor_scale +
        sensor_offset), clipped to 0..255 (with a CsvRangeWarning). Scale and offset are one number
        for all or one per sensor.
    quaternion, quaternion_order: four wrist-rotation columns, and the components they hold in
        that order ("wxyz", "xyzw", ...). position, position_scale: three position columns and the
        factor to the log's units. With only a quaternion the position is 0; with only a position
        the rotation is the identity. A row whose pose cells are all empty has no pose.
    """

    time: str | int
    sensors: Sequence[str | int]
    time_scale: float = 1.0
    sensor_scale: float | Sequence[float] = 1.0
    sensor_offset: float | Sequence[float] = 0.0
    quaternion: Sequence[str | int] | None = None
    quaternion_order: str = "wxyz"
    position: Sequence[str | int] | None = None
    position_scale: float = 1.0


def _per_sensor(value: float | Sequence[float], count: int, name: str,
                nonzero: bool) -> np.ndarray:
    try:
        values = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected one number or {count} (one per sensor), "
                         f"got {value!r}") from None
    if values.ndim == 0:
        values = np.full(count, float(values))
    if values.shape != (count,):
        raise ValueError(f"{name}: expected one number or {count} (one per sensor), "
                         f"got shape {values.shape}")
    if not np.isfinite(values).all() or (nonzero and not values.all()):
        raise ValueError(f"{name}: expected finite{' non-zero' if nonzero else ''} numbers, "
                         f"got {values.tolist()}")
    return values


def _scale(value: Any, name: str, positive: bool) -> float:
    """A scale factor from CsvColumns: finite and non-zero (and > 0 where `positive`)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number) or number == 0 or (positive and number < 0):
        raise ValueError(f"{name}: expected a finite number {'> 0' if positive else '!= 0'}, "
                         f"got {value!r}")
    return number


def _csv_lines(handle: Any, path: Any) -> Iterator[str]:
    """The lines of a CSV file, refusing one longer than MAX_LINE_BYTES characters before it is
    held whole (a line with no end would otherwise be read into memory entire)."""
    number = 0
    while True:
        line = handle.readline(MAX_LINE_BYTES + 2)   # room for the CR LF of a full line
        if not line:
            return
        number += 1
        if len(line.rstrip("\r\n")) > MAX_LINE_BYTES:
            raise LogFormatError(path, number, f"longer than {MAX_LINE_BYTES} characters (the "
                                 "limit for a line)")
        yield line


def _csv_rows(reader: Any, path: Any) -> Iterator[list[str]]:
    """The reader's rows, with the csv module's errors (a field past its size limit, a bad
    quote) as LogFormatError naming the line."""
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:
            raise LogFormatError(path, reader.line_num, f"not valid CSV: {exc}") from None
        yield row


def _displayable(text: str) -> str:
    """`text` with bytes that were not UTF-8 (kept as surrogates) shown as U+FFFD, so it can be
    printed anywhere."""
    return text.encode("utf-8", "surrogateescape").decode("utf-8", "replace")


def import_csv(path: str | os.PathLike, columns: CsvColumns | Mapping[str, Any], *,
               delimiter: str = ",", has_header: bool | None = None, units: str = "cm",
               device: str | None = None, calibration: dict | None = None,
               hand_model: dict | None = None) -> GloveLog:
    """Reads a CSV recording from other glove software into a GloveLog (kind "glove").

    columns: a CsvColumns or a dict of its fields. has_header: whether the first row holds column
    names (default: True when any column is given by name). Lines starting with '#' and blank
    lines are skipped. Errors name the file, the line and the column. `write_log` turns the
    result into an HSLOG file.
    """
    if not isinstance(columns, CsvColumns):
        unknown = set(columns) - {f.name for f in dataclasses.fields(CsvColumns)}
        if unknown:
            raise ValueError(f"columns: unknown keys {sorted(unknown)}; expected fields of "
                             "CsvColumns")
        try:
            columns = CsvColumns(**columns)
        except TypeError as exc:
            raise ValueError(f"columns: {exc}") from None
    spec = columns
    try:
        sensors = [] if isinstance(spec.sensors, (str, bytes)) else list(spec.sensors)
    except TypeError:
        sensors = []
    if not sensors:
        raise ValueError(f"columns.sensors: expected a list of one or more sensor columns, "
                         f"got {spec.sensors!r}")
    if not isinstance(delimiter, str) or len(delimiter) != 1 or delimiter in '\r\n"':
        raise ValueError(f"delimiter: expected one character other than CR, LF and '\"', "
                         f"got {delimiter!r}")
    order = spec.quaternion_order.lower()
    if sorted(order) != sorted("wxyz"):
        raise ValueError(f"columns.quaternion_order: expected a permutation of 'wxyz', "
                         f"got {spec.quaternion_order!r}")
    quat_cols = list(spec.quaternion) if spec.quaternion is not None else []
    pos_cols = list(spec.position) if spec.position is not None else []
    if spec.quaternion is not None and len(quat_cols) != 4:
        raise ValueError(f"columns.quaternion: expected 4 columns, got {len(quat_cols)}")
    if spec.position is not None and len(pos_cols) != 3:
        raise ValueError(f"columns.position: expected 3 columns, got {len(pos_cols)}")
    scale = _per_sensor(spec.sensor_scale, len(sensors), "columns.sensor_scale", nonzero=True)
    offset = _per_sensor(spec.sensor_offset, len(sensors), "columns.sensor_offset", nonzero=False)
    # NaN would make every time NaN, 0 every time the same, a negative scale turn time around.
    time_scale = _scale(spec.time_scale, "columns.time_scale", positive=True)
    position_scale = _scale(spec.position_scale, "columns.position_scale", positive=False)
    wanted = [spec.time] + sensors + quat_cols + pos_cols
    if has_header is None:
        has_header = any(isinstance(column, str) for column in wanted)

    # surrogateescape: bytes that are not UTF-8 survive decoding; a cell the import uses that holds
    # them is refused with its line and column, other columns may hold anything.
    with open(path, newline="", encoding="utf-8-sig", errors="surrogateescape") as handle:
        reader = csv.reader(_csv_lines(handle, path), delimiter=delimiter)
        rows = _csv_rows(reader, path)
        names: list[str] = []
        if has_header:
            for row in rows:
                if row and not row[0].lstrip().startswith("#"):
                    names = [_displayable(name.strip()) for name in row]
                    break
            else:
                raise LogFormatError(path, None, "no header row")

        def index_of(column: str | int) -> int:
            if isinstance(column, str):
                if column not in names:
                    raise LogFormatError(path, reader.line_num if names else None,
                                         f"column {column!r} not in the header "
                                         f"(columns: {', '.join(names)})")
                return names.index(column)
            if isinstance(column, bool) or not isinstance(column, int) or column < 0:
                raise ValueError(f"columns: expected a name or an index >= 0, got {column!r}")
            return column

        missing = [c for c in wanted if isinstance(c, str) and c not in names]
        if missing:
            raise LogFormatError(path, reader.line_num, f"columns not in the header: "
                                 f"{', '.join(map(repr, missing))} (columns: {', '.join(names)})")
        time_i = index_of(spec.time)
        sensor_i = [index_of(c) for c in sensors]
        quat_i = [index_of(c) for c in quat_cols]
        pos_i = [index_of(c) for c in pos_cols]
        # Where each of w, x, y, z sits among the quaternion columns.
        wxyz = [order.index(axis) for axis in "wxyz"]
        label = {i: (names[i] if i < len(names) else f"#{i}") for i in
                 [time_i] + sensor_i + quat_i + pos_i}

        times: list[float] = []
        values: list[list[float]] = []
        poses: list[list[float] | None] = []
        last = -math.inf
        for row in rows:
            line = reader.line_num
            if not row or all(not cell.strip() for cell in row) or row[0].lstrip().startswith("#"):
                continue

            def cell(i: int, optional: bool = False, scale: float = 1.0,
                     limit: float = math.inf) -> float | None:
                if i >= len(row):
                    raise LogFormatError(path, line, f"column {label[i]!r} (index {i}) missing: "
                                         f"the row has {len(row)} columns")
                text = row[i].strip()
                if optional and not text:
                    return None
                if text != _displayable(text):
                    raise LogFormatError(path, line, f"column {label[i]!r}: not UTF-8 text: "
                                         f"{_displayable(text)[:40]!r}")
                try:
                    value = float(text)
                except ValueError:
                    raise LogFormatError(path, line, f"column {label[i]!r}: expected a number, "
                                         f"got {text[:40]!r}") from None
                if not math.isfinite(value):
                    raise LogFormatError(path, line, f"column {label[i]!r}: expected a finite "
                                         f"number, got {text[:40]!r}")
                value *= scale
                if not abs(value) <= limit:
                    scaled = "" if scale == 1.0 else f" (x {scale!r})"
                    raise LogFormatError(path, line, f"column {label[i]!r}: {text}{scaled} is "
                                         f"beyond ±{limit:g}, the limit for this column")
                return value

            t = cell(time_i, scale=time_scale, limit=MAX_TIME)
            if t < last:
                raise LogFormatError(path, line, f"column {label[time_i]!r}: time {t!r} s is "
                                     f"before the previous row's {last!r} s")
            last = t
            times.append(t)
            values.append([cell(i) for i in sensor_i])
            pose_cells = [cell(i, optional=True, limit=MAX_COORDINATE) for i in quat_i] + \
                [cell(i, optional=True, scale=position_scale, limit=MAX_COORDINATE)
                 for i in pos_i]
            if not pose_cells or all(v is None for v in pose_cells):
                poses.append(None)
                continue
            if any(v is None for v in pose_cells):
                empty = [label[i] for i, v in zip(quat_i + pos_i, pose_cells) if v is None]
                raise LogFormatError(path, line, f"pose columns partly empty: {', '.join(empty)}")
            quat = [1.0, 0.0, 0.0, 0.0]
            if quat_i:
                quat = [pose_cells[k] for k in wxyz]
                norm = math.hypot(*quat)
                if norm < _MIN_QUAT_NORM:
                    raise LogFormatError(path, line, "quaternion has zero length")
                quat = [q / norm for q in quat]
            pos = [0.0, 0.0, 0.0]
            if pos_i:
                pos = pose_cells[len(quat_i):]
            poses.append(pos + quat)

    with np.errstate(over="ignore"):  # a value that overflows is clipped like any too large
        scaled = np.round(np.array(values, dtype=np.float64).reshape(-1, len(sensors)) * scale
                          + offset)
    outside = (scaled < 0) | (scaled > 255)
    if outside.any():
        counts = outside.sum(axis=0)
        where = ", ".join(f"{label[sensor_i[k]]!r}: {int(c)}" for k, c in enumerate(counts) if c)
        warnings.warn(f"{path}: sensor values outside 0..255 after scaling were clipped "
                      f"({where})", CsvRangeWarning, stacklevel=2)
    raw = np.clip(scaled, 0, 255).astype(np.uint8)
    times_array = np.array(times, dtype=np.float64)
    steps = np.diff(times_array)
    steps = steps[steps > 0]
    header = {"format": FORMAT, "version": VERSION, "kind": "glove", "device": device or "csv",
              "sensors": len(sensors), "units": units,
              "rate_hz": float(1.0 / np.median(steps)) if len(steps) else None,
              "clock": "csv", "calibration": dict(calibration or {}),
              "hand_model": dict(hand_model or {}), "source": str(path)}
    log = GloveLog(header=header, times=times_array, raw=raw, path=str(path))
    _set_poses(log, poses)
    return log
