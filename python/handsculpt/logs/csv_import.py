"""CSV import: import_csv reads a recording from other glove software, described by CsvColumns,
into a GloveLog, within the limits of the log format."""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import warnings
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from ..rotations import MAX_COORDINATE
from .format import (
    _MIN_QUAT_NORM,
    FORMAT,
    MAX_LINE_BYTES,
    MAX_TIME,
    VERSION,
    CsvRangeWarning,
    GloveLog,
    LogFormatError,
    _set_pose_table,
)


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


def _set_poses(log: GloveLog, poses: list[list[float] | None]) -> None:
    has_pose = np.array([pose is not None for pose in poses], dtype=bool)
    values = np.array([pose for pose in poses if pose is not None], dtype=np.float64)
    _set_pose_table(log, has_pose, values)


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
