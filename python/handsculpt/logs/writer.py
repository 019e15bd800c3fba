"""Writing glove logs: LogWriter (line by line, flushed and fsynced so that a killed process
leaves a readable file) and write_log (a GloveLog to a file). Recording live sources into a
LogWriter is `recorder.Recorder`'s.

Finalisation: a LogWriter records into `NAME.partial` beside its target NAME (`partial_path`)
and renames it to NAME on close(), so NAME is only ever a finished log: a recording is never
half-written over an existing file. The partial file is itself a readable log, lines flushed
as they come: a killed process leaves it, and it is never removed or written over (a new
recording to NAME is refused while it is there, naming it). Without overwrite=True an existing
NAME is never replaced, not even one that appears while recording (the rename is a hard link
that refuses an existing name; the recording then stays at its partial name, said in the
error). A write that fails (a full disk) keeps the partial file and raises WriteError naming
the target. write_log writes a whole GloveLog through `handsculpt.atomic` instead (a hidden
temporary removed on failure, the old file kept)."""

from __future__ import annotations

import datetime
import errno
import gzip as _gzip
import json
import math
import os
import threading
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..atomic import WriteError, atomic_path, describe, fsync_folder
from ..devices.base import GloveSample, JointsSample, TrackerSample
from ..rotations import MAX_COORDINATE
from .format import (
    _MIN_QUAT_NORM,
    ANGLES,
    FORMAT,
    KINDS,
    MAGIC,
    MAX_ANGLE,
    MAX_JOINTS,
    MAX_SENSORS,
    MAX_TIME,
    DEFAULT_HAND,
    TWO_HAND_VERSION,
    WRITE_VERSION,
    GloveLog,
    writer_hands,
)

# The writer flushes to the operating system at least this often (seconds), so a killed process
# loses less than a second.
FLUSH_INTERVAL = 0.5
# ... and sooner when this many bytes wait, to bound memory.
FLUSH_BYTES = 1 << 20
# Header keys the writer fills itself; `extra` may not override them.
RESERVED_KEYS = ("format", "version", "kind", "device", "sensors", "joints", "layout", "units",
                 "rate_hz", "clock", "created", "calibration", "hand_model", "sensors_given",
                 "station", "hand", "hands", "hand_headers")
# The method that appends a sample to a log of each kind (named in the error for the wrong one).
WRITE_METHOD = {"glove": "write", "joints": "write_joints", "angles": "write_angles",
                "tracker": "write_pose"}
# What a LogWriter records into until it is closed: NAME + this, beside NAME.
PARTIAL_SUFFIX = ".partial"
# Centimetres per unit, for converting tracker positions into the log's units.
_CM_PER_UNIT = {"cm": 1.0, "mm": 0.1, "m": 100.0, "in": 2.54}


# --------------------------------------------------------------------------------------------------
# Writing


def partial_path(path: str | os.PathLike) -> Path:
    """Where a LogWriter for `path` records until it is closed: NAME.partial beside it."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL_SUFFIX)


def _utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _layout_joints(layout: str) -> int:
    from ..joint_layouts import LAYOUT_JOINTS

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
    """Writes an HSLOG file (see the `handsculpt.logs` docstring). Use as a context manager.

    kind "glove" takes `write(time, raw, position=None, orientation=None)`; kind "joints" takes
    `write_joints(time, joints, ...)`; kind "angles" takes `write_angles(time, angles22, ...)`
    (degrees; `sensors_given` names the sensors the source measured, default all 22); kind
    "tracker" takes `write_pose(time, position, orientation)` (`station`: the tracker's station
    number, or None). `write_sample(sample, tracker=None)` takes a glove, joints or tracker sample.
    The header's version is the oldest that knows the kind (format.WRITE_VERSION): 1 for glove and
    joints logs, 2 for angles and tracker logs.

    Hands: `hand` ("left" or "right") names the hand of a one-hand log in its header (None: the
    header names none, as before hand ids, and the log reads as the hand its hand_model says,
    else right). `hands=("left", "right")` makes a two-hand log (version 3, whatever the kind):
    each write method then takes `hand=` (write_sample: the sample's `.hand`, else right), each
    hand's times must not decrease, and `hand_headers` {hand: {field: value}} holds the header
    fields of one hand that the other does not share (its hand_model, calibration, station, ...;
    not the shared kind, sensors, joints, layout, units or clock). `hands` naming one hand is
    `hand=` that hand.

    Lines are kept in memory and written whole at each flush, which happens once the oldest
    unwritten line is `flush_interval` seconds old (checked by each write and by a background
    thread that wakes four times per interval, so pauses in writing do not hold data back): data
    reaches the operating system within 1.25 x flush_interval (0.625 s by default). close() fsyncs.

    The lines go to `self.partial` (NAME.partial, see the module docstring) and close() renames
    it to `path`; a `with` block left by an exception still finishes the log when it holds
    samples (a recording stopped by Ctrl-C is kept), and removes it when it holds none.
    overwrite=False refuses to replace an existing file (FileExistsError), at the start and at
    the rename; a NAME.partial already there (a killed recording) is refused too. partial=False
    writes at `path` itself, for a caller that makes the file atomic (write_log); gzip: compress
    (default: when path ends in .gz).
    """

    def __init__(self, path: str | os.PathLike, *, kind: str = "glove", sensors: int = 22,
                 layout: str | None = None, joints: int | None = None, device: str | None = None,
                 units: str = "cm", rate_hz: float | None = None, calibration: dict | None = None,
                 hand_model: dict | None = None, clock: str = "monotonic",
                 extra: Mapping[str, Any] | None = None, overwrite: bool = False,
                 flush_interval: float = FLUSH_INTERVAL, compresslevel: int = 6,
                 sensors_given: Sequence[str] | None = None, station: int | None = None,
                 hand: str | None = None, hands: Sequence[str] | None = None,
                 hand_headers: Mapping[str, Mapping[str, Any]] | None = None,
                 partial: bool = True, gzip: bool | None = None):
        if kind not in KINDS:
            raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")
        hand, hands = writer_hands(hand, hands, hand_model, hand_headers)
        if not flush_interval > 0:
            raise ValueError(f"flush_interval: expected seconds > 0, got {flush_interval}")
        header: dict[str, Any] = {"format": FORMAT, "version": WRITE_VERSION[kind], "kind": kind}
        if len(hands) == 2:
            header.update(version=TWO_HAND_VERSION, hands=list(hands))
        elif hand is not None:
            header["hand"] = hand
        header["device"] = device
        if kind == "glove":
            if not 1 <= int(sensors) <= MAX_SENSORS:
                raise ValueError(f"sensors: expected 1..{MAX_SENSORS}, got {sensors}")
            header["sensors"] = self.sensors = int(sensors)
        elif kind == "angles":
            header["sensors"] = self.sensors = ANGLES
            header["sensors_given"] = _sensors_given(sensors_given)
        elif kind == "tracker":
            if station is not None and (isinstance(station, bool) or not isinstance(station, int)):
                raise ValueError(f"station: expected an integer or None, got {station!r}")
            header["station"] = station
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
            if key in RESERVED_KEYS:
                raise ValueError(f"extra: key {key!r} is a header field the writer sets")
            header[key] = value
        if hand_headers:
            header["hand_headers"] = {h: dict(hand_headers[h]) for h in hands if h in hand_headers}
        for key, value in header.items():
            try:
                json.dumps(value, allow_nan=False)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"header field {key!r} is not plain JSON: {exc}") from None
        self.header = header
        self.hands = hands
        self.hand = hand if len(hands) == 1 else None
        self.kind = kind
        self.units = units
        self.path = Path(path)
        self.partial = partial_path(self.path) if partial else self.path
        self.overwrite = bool(overwrite)
        self.flush_interval = float(flush_interval)
        self.samples_written = 0
        self._last_time = dict.fromkeys(hands, -math.inf)
        self._pending: list[str] = []
        self._pending_bytes = 0
        self._pending_since = math.inf    # host time of the oldest line not yet flushed
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._failed: WriteError | None = None

        self._file = self._open(partial)
        self._gzip = None
        try:
            if self.path.suffix == ".gz" if gzip is None else gzip:
                self._gzip = _gzip.GzipFile(filename=self.path.name, fileobj=self._file,
                                            mode="wb", compresslevel=compresslevel)
            self._pending.append(MAGIC + " " + json.dumps(header, separators=(",", ":"),
                                                          allow_nan=False) + "\n")
            with self._lock:
                self._flush_locked()
        except BaseException:
            self._drop_file()           # not even the header: nothing to keep
            raise
        self._flusher = threading.Thread(target=self._flush_loop, daemon=True,
                                         name=f"handsculpt-log-{self.path.name}")
        self._flusher.start()

    def _open(self, partial: bool):
        """The unbuffered file the lines go to (only our flushes move bytes, and only whole
        lines): the partial file, created new, after checking the target."""
        if self.path.is_dir():
            raise WriteError(self.path, "it is a folder")
        if not self.overwrite and os.path.lexists(self.path):
            raise FileExistsError(errno.EEXIST, "the log exists (give overwrite=True to replace "
                                  "it)", str(self.path))
        if not partial:
            return open(self.path, "wb" if self.overwrite else "xb", buffering=0)
        try:
            return open(self.partial, "xb", buffering=0)
        except FileExistsError:
            raise FileExistsError(errno.EEXIST, f"an unfinished recording of {self.path.name} is "
                                  "there (a killed process?); it is a readable log: rename it "
                                  "to keep it, or remove it", str(self.partial)) from None
        except OSError as exc:
            raise WriteError(self.path, describe(exc)) from None

    # --- context manager ------------------------------------------------------------------------

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and self.samples_written == 0 and self._failed is None:
            self.discard()
            return
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed.is_set()

    # --- writing --------------------------------------------------------------------------------

    def _tag(self, hand: str | None) -> tuple[str, str]:
        """(the hand a sample is of, the prefix of its line: the hand and a space in a two-hand
        log, else nothing); ValueError for a hand the log does not hold."""
        if len(self.hands) == 1:
            if hand is not None and hand != self.hands[0]:
                raise ValueError(f"hand: this log is of the {self.hands[0]} hand, got {hand!r}")
            return self.hands[0], ""
        if hand not in self.hands:
            raise ValueError(f"hand: this two-hand log holds {' and '.join(self.hands)}; give "
                             f"hand='left' or hand='right', got {hand!r}")
        return hand, hand + " "

    def _check_time(self, t: float, hand: str | None = None) -> tuple[float, str, str]:
        """(t as a float, the sample's hand, its line prefix): t finite, within ±MAX_TIME and
        not before the hand's previous sample."""
        hand, prefix = self._tag(hand)
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"time: expected finite seconds, got {t}")
        if abs(t) > MAX_TIME:
            raise ValueError(f"time: {t!r} s is beyond ±{MAX_TIME:g} s, the limit the reader takes")
        last = self._last_time[hand]
        if t < last:
            whose = f"{hand} " if prefix else ""
            raise ValueError(f"time: {t!r} is before the previous {whose}sample's {last!r}")
        return t, hand, prefix

    def _expect_kind(self, kind: str) -> None:
        if self.kind != kind:
            article = "an" if self.kind[0] in "aeiou" else "a"
            raise ValueError(f"{WRITE_METHOD[kind]}: this is {article} {self.kind} log; use "
                             f"{WRITE_METHOD[self.kind]}")

    def write(self, time: float, raw: Any, position: Any = None, orientation: Any = None, *,
              hand: str | None = None) -> None:
        """Appends one glove sample: raw (sensors,) values 0..255, optional tracker pose."""
        self._expect_kind("glove")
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
            t, hand, prefix = self._check_time(time, hand)
            line = f"{prefix}{t!r} {values.tobytes().hex()}"
            self._append(t, hand, line if pose is None else f"{line} {_fmt(pose)}")

    @staticmethod
    def _finite(values: Any, name: str, shape: tuple, finite: str, limit: float,
                beyond: str) -> np.ndarray:
        """values as float64 of `shape`, finite and within ±limit; else a ValueError naming
        `name` (finite: what the values should be; beyond: the limit's unit and reason)."""
        array = np.asarray(values, dtype=np.float64)
        if array.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {array.shape}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name}: expected {finite}")
        if array.size and np.abs(array).max() > limit:
            raise ValueError(f"{name}: values beyond ±{limit:g}{beyond}, the limit the reader "
                             "takes")
        return array

    def _write_numbers(self, time: float, numbers: list, position: Any,
                       orientation: Any, hand: str | None) -> None:
        pose = _check_pose(position, orientation)
        with self._lock:
            t, hand, prefix = self._check_time(time, hand)
            line = f"{prefix}{t!r} {_fmt(numbers)}"
            self._append(t, hand, line if pose is None else f"{line} {_fmt(pose)}")

    def write_joints(self, time: float, joints: Any, position: Any = None,
                     orientation: Any = None, *, hand: str | None = None) -> None:
        """Appends one joints sample: joints (k, 3), optional wrist pose."""
        self._expect_kind("joints")
        pts = self._finite(joints, "joints", (self.joints, 3), "finite values", MAX_COORDINATE,
                           "")
        self._write_numbers(time, pts.ravel().tolist(), position, orientation, hand)

    def write_angles(self, time: float, angles: Any, position: Any = None,
                     orientation: Any = None, *, hand: str | None = None) -> None:
        """Appends one angles sample: the 22 joint angles in degrees (hand.SENSOR_NAMES order),
        optional wrist pose."""
        self._expect_kind("angles")
        values = self._finite(angles, "angles", (ANGLES,), "finite degrees", MAX_ANGLE,
                              " degrees")
        self._write_numbers(time, values.tolist(), position, orientation, hand)

    def write_pose(self, time: float, position: Any, orientation: Any, *,
                   hand: str | None = None) -> None:
        """Appends one tracker sample: position (3,) in `units` and orientation (w, x, y, z)."""
        self._expect_kind("tracker")
        if position is None or orientation is None:
            raise ValueError("write_pose: a tracker sample needs both position and orientation")
        pose = _check_pose(position, orientation)
        with self._lock:
            t, hand, prefix = self._check_time(time, hand)
            self._append(t, hand, f"{prefix}{t!r} {_fmt(pose)}")

    def write_sample(self, sample: GloveSample | JointsSample | TrackerSample,
                     tracker: TrackerSample | None = None, *, hand: str | None = None) -> None:
        """Appends a live source's sample, with the pose of `tracker` (converted to `units`). A
        TrackerSample alone goes to a tracker log, its position converted to `units`. The hand:
        `hand`, else the sample's `.hand`; in a two-hand log a sample that names none is the
        right hand's (one-hand data without an id is right)."""
        hand = hand or getattr(sample, "hand", None)
        if hand is None and len(self.hands) == 2:
            hand = DEFAULT_HAND
        if isinstance(sample, TrackerSample):
            factor = _unit_factor(sample.units, self.units)
            self.write_pose(sample.time, np.asarray(sample.position, np.float64) * factor,
                            sample.orientation, hand=hand)
            return
        position = orientation = None
        if tracker is not None:
            position = np.asarray(tracker.position, dtype=np.float64) * _unit_factor(
                tracker.units, self.units)
            orientation = tracker.orientation
        if isinstance(sample, GloveSample):
            self.write(sample.time, sample.raw, position, orientation, hand=hand)
        elif isinstance(sample, JointsSample):
            self.write_joints(sample.time, sample.joints, position, orientation, hand=hand)
        else:
            raise TypeError(f"write_sample: expected GloveSample, JointsSample or TrackerSample, "
                            f"got {type(sample).__name__}")

    def _append(self, t: float, hand: str, line: str) -> None:
        if self._failed is not None:
            raise self._failed
        if self.closed:
            raise ValueError(f"{self.path}: the log is closed")
        now = time.monotonic()
        if not self._pending:
            self._pending_since = now
        self._pending.append(line + "\n")
        self._pending_bytes += len(line) + 1
        self._last_time[hand] = t
        self.samples_written += 1
        if self._pending_bytes >= FLUSH_BYTES or now - self._pending_since >= self.flush_interval:
            self._flush_locked()

    # --- flushing -------------------------------------------------------------------------------

    def _flush_locked(self) -> None:
        try:
            self._write_pending()
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        """A write the system refused: remembered (every later write and close raise it), the
        partial file kept as it is."""
        if self._failed is None:
            kept = (f"; what was recorded until then is kept in {self.partial}"
                    if self.partial != self.path else "")
            self._failed = WriteError(self.path, describe(exc) + kept)
            self._pending.clear()
        raise self._failed from exc

    def _write_pending(self) -> None:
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
                    try:
                        self._flush_locked()
                    except WriteError:      # kept in _failed: the writer's caller gets it
                        return

    def flush(self) -> None:
        """Writes everything pending to the operating system now."""
        with self._lock:
            if not self.closed:
                self._flush_locked()

    def close(self) -> None:
        """Flushes, ends the gzip stream, fsyncs, closes and renames the partial file to the
        target (see the module docstring). Safe to call twice. WriteError naming the target
        where the system refused a write (the partial file is kept)."""
        with self._lock:
            if self.closed:
                if self._failed is not None:
                    raise self._failed
                return
            self._closed.set()
            try:
                if self._failed is None:
                    try:
                        self._write_pending()
                        if self._gzip is not None:
                            self._gzip.close()  # writes the trailer; leaves our file open
                        os.fsync(self._file.fileno())
                    except OSError as exc:
                        self._fail(exc)
            finally:
                if self._failed is not None and self._gzip is not None:
                    self._gzip.fileobj = None   # the stream stays as far as it was written
                self._file.close()
                self._join_flusher()
            if self._failed is not None:
                raise self._failed
            if self.partial != self.path:
                self._finish()

    def _join_flusher(self) -> None:
        if self._flusher is not threading.current_thread():
            self._lock.release()        # the flusher may be waiting for it
            try:
                self._flusher.join(1.0)
            finally:
                self._lock.acquire()

    def _finish(self) -> None:
        """Renames the closed partial file to the target: over it with overwrite, else only
        where no file has that name (a hard link, which refuses an existing name)."""
        try:
            if self.overwrite:
                os.replace(self.partial, self.path)
            else:
                try:
                    os.link(self.partial, self.path)
                except FileExistsError:
                    raise FileExistsError(errno.EEXIST, "a file of this name appeared while "
                                          f"recording; the recording is kept in {self.partial}",
                                          str(self.path)) from None
                except OSError as exc:
                    if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EXDEV, errno.EMLINK):
                        raise
                    # No hard links here (a FAT or network file system): check, then rename.
                    if os.path.lexists(self.path):
                        raise FileExistsError(errno.EEXIST, "a file of this name appeared while "
                                              f"recording; the recording is kept in "
                                              f"{self.partial}", str(self.path)) from None
                    os.replace(self.partial, self.path)
                else:
                    os.unlink(self.partial)
            fsync_folder(self.path.parent)
        except FileExistsError:
            raise
        except OSError as exc:
            raise WriteError(self.path, f"{describe(exc)}; the recording is kept in "
                             f"{self.partial}") from exc

    def discard(self) -> None:
        """Closes without finishing: the file written so far is removed (write_log on an error,
        a `with` block left by an exception before any sample)."""
        with self._lock:
            if self.closed:
                return
            self._closed.set()
            self._join_flusher()
        self._drop_file()

    def _drop_file(self) -> None:
        if self._gzip is not None:
            self._gzip.fileobj = None   # no trailer into a file being removed
        self._file.close()
        try:
            os.unlink(self.partial)
        except OSError:
            pass


def _sensors_given(names: Sequence[str] | None) -> list[str]:
    """The header's "sensors_given": names from hand.SENSOR_NAMES, each once, in sensor order."""
    from ..hand import SENSOR_NAMES

    if names is None:
        return list(SENSOR_NAMES)
    if isinstance(names, str):
        raise ValueError(f"sensors_given: expected a list of sensor names, got {names!r}")
    given = list(names)
    unknown = [name for name in given if name not in SENSOR_NAMES]
    if unknown or len(set(given)) != len(given):
        problem = f"unknown names {unknown}" if unknown else "a name given twice"
        raise ValueError(f"sensors_given: {problem}; expected names of hand.SENSOR_NAMES")
    return [name for name in SENSOR_NAMES if name in given]


def _unit_factor(source: str, target: str) -> float:
    if source == target:
        return 1.0
    try:
        return _CM_PER_UNIT[source] / _CM_PER_UNIT[target]
    except KeyError:
        raise ValueError(f"units: cannot convert {source!r} to {target!r}; known units are "
                         f"{sorted(_CM_PER_UNIT)}") from None


def write_whole(path: str | os.PathLike, fill: Any, *, overwrite: bool = False,
                **options: Any) -> None:
    """Writes a log whole through `handsculpt.atomic`: LogWriter(**options) on a temporary file
    beside `path`, `fill(writer)` writes the samples, and the file is renamed over `path` only
    when all went well; on any error the temporary is removed and `path` is as it was.
    FileExistsError where path exists without overwrite; WriteError naming path where the system
    refused the write (a full disk, a permission)."""
    path = Path(path)
    if not overwrite and os.path.lexists(path):
        raise FileExistsError(errno.EEXIST, "the log exists (give overwrite=True to replace it)",
                              str(path))
    with atomic_path(path) as tmp:
        writer = LogWriter(tmp, overwrite=True, partial=False, gzip=path.suffix == ".gz",
                           **options)
        try:
            fill(writer)
            writer.close()
        except BaseException as exc:
            writer.discard()
            if isinstance(exc, WriteError):
                raise WriteError(path, exc.reason) from None
            raise


def write_log(log: GloveLog, path: str | os.PathLike, *, overwrite: bool = False) -> None:
    """Writes a GloveLog of any kind (for example one an importer returned) as an HSLOG file,
    atomically (`write_whole`: the old file is kept whole on any error, a symlink at `path` is
    replaced, not written through); the header keys the writer does not set itself (source,
    take, range_warnings, ...) go along."""
    header = dict(log.header)
    own = {key: header.pop(key, None) for key in RESERVED_KEYS}
    kind = own["kind"] or "glove"
    options: dict[str, Any] = dict(
        kind=kind, device=own["device"], units=own["units"] or "cm", rate_hz=own["rate_hz"],
        clock=own["clock"] or "monotonic", calibration=own["calibration"],
        hand_model=own["hand_model"], extra=header, hand=own["hand"])
    if kind == "glove":
        options["sensors"] = log.raw.shape[1]
    elif kind == "joints":
        options.update(joints=log.joints.shape[1], layout=own["layout"])
    elif kind == "angles":
        options["sensors_given"] = own["sensors_given"]
    elif kind == "tracker":
        options["station"] = own["station"]

    def fill(writer: LogWriter) -> None:
        if kind == "tracker":
            for i in range(len(log)):
                writer.write_pose(log.times[i], log.position[i], log.orientation[i])
            return
        data = {"glove": log.raw, "joints": log.joints, "angles": log.angles}.get(kind)
        append = getattr(writer, WRITE_METHOD[kind])
        for i in range(len(log)):
            pose = (log.position[i], log.orientation[i]) if log.has_pose[i] else (None, None)
            append(log.times[i], data[i], *pose)

    write_whole(path, fill, overwrite=overwrite, **options)
