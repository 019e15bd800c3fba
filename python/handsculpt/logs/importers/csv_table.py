"""CSV tables: CsvColumns (where a CSV file keeps what a log needs, in code or a JSON map file)
and read_columns (the header, the cells within limits, the optional wrist pose, line numbers):
what the raw-byte importer (`csv_import`) and the angles importer (`angles_import`) share."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from ...rotations import MAX_COORDINATE
from ..format import _MIN_QUAT_NORM, MAX_LINE_BYTES, MAX_TIME, LogFormatError, check_regular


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


def per_sensor(value: float | Sequence[float], count: int, name: str,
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
    except (TypeError, ValueError, OverflowError):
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


def columns_spec(columns: CsvColumns | Mapping[str, Any], where: str = "columns") -> CsvColumns:
    """A CsvColumns from itself or a dict of its fields; `where` names the source in errors."""
    if isinstance(columns, CsvColumns):
        return columns
    if not isinstance(columns, Mapping):
        raise ValueError(f"{where}: expected a CsvColumns or a JSON object of its fields, got "
                         f"{type(columns).__name__}")
    unknown = set(columns) - {f.name for f in dataclasses.fields(CsvColumns)}
    if unknown:
        raise ValueError(f"{where}: unknown keys {sorted(unknown)}; expected fields of "
                         "CsvColumns")
    try:
        return CsvColumns(**columns)
    except TypeError as exc:
        raise ValueError(f"{where}: {exc}") from None


def load_json_map(path: str | os.PathLike, what: str) -> dict:
    """The JSON object in a map file (UTF-8, a BOM allowed); a LogFormatError naming the file and
    the line for anything else. `what` says what the file should be ("an angle map")."""
    check_regular(path)                  # a FIFO or a device: refused, never read
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LogFormatError(path, None, f"not UTF-8 text ({exc.reason})") from None
    def unique(pairs: list) -> dict:
        # json keeps the last of a key given twice, silently: a sensor mapped twice in a copy.
        keys = [key for key, _ in pairs]
        if len(set(keys)) != len(keys):
            twice = next(key for key in keys if keys.count(key) > 1)
            raise LogFormatError(path, None, f"not {what}: key {twice!r} given twice in one "
                                 "object")
        return dict(pairs)

    try:
        data = json.loads(text, object_pairs_hook=unique)
    except LogFormatError:
        raise
    except json.JSONDecodeError as exc:
        raise LogFormatError(path, exc.lineno, f"not {what}: invalid JSON: {exc.msg}") from None
    except (ValueError, RecursionError) as exc:
        raise LogFormatError(path, None, f"not {what}: invalid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise LogFormatError(path, None, f"not {what}: expected a JSON object")
    return data


def load_csv_columns(path: str | os.PathLike) -> CsvColumns:
    """A CsvColumns from a JSON map file holding its fields, for example
    ``{"time": "t", "time_scale": 0.001, "sensors": ["s0", "s1", ...], "sensor_scale": 1.0}``.
    An unknown key or a bad value is a LogFormatError naming the file."""
    data = load_json_map(path, "a CSV column map")
    try:
        columns = columns_spec(data, "map")
        check_columns(columns)
        check_pose_columns(columns)
    except ValueError as exc:
        raise LogFormatError(path, None, str(exc)) from None
    return columns


def check_pose_columns(spec: CsvColumns) -> tuple[str, list, list, float, float]:
    """(quaternion order, quaternion columns, position columns, time scale, position scale) of
    `spec`, checked: a ValueError naming the field ("columns.quaternion") for a bad one. The map
    readers check with it too, so that a bad map is refused naming the map, not the CSV."""
    order = spec.quaternion_order.lower() if isinstance(spec.quaternion_order, str) else ""
    if sorted(order) != sorted("wxyz"):
        raise ValueError(f"columns.quaternion_order: expected a permutation of 'wxyz', "
                         f"got {spec.quaternion_order!r}")
    columns = []
    for name, value, count in (("quaternion", spec.quaternion, 4), ("position", spec.position, 3)):
        try:
            listed = [] if isinstance(value, (str, bytes)) else list(value or [])
        except TypeError:           # a number from a map file
            listed = []
        if value is not None and len(listed) != count:
            raise ValueError(f"columns.{name}: expected {count} columns, got {value!r}")
        columns.append(listed)
    quat_cols, pos_cols = columns
    # NaN would make every time NaN, 0 every time the same, a negative scale turn time around.
    time_scale = _scale(spec.time_scale, "columns.time_scale", positive=True)
    position_scale = _scale(spec.position_scale, "columns.position_scale", positive=False)
    return order, quat_cols, pos_cols, time_scale, position_scale


def check_columns(spec: CsvColumns) -> list:
    """The sensor columns of `spec`, after checking the fields a table read does not check."""
    try:
        sensors = [] if isinstance(spec.sensors, (str, bytes)) else list(spec.sensors)
    except TypeError:
        sensors = []
    if not sensors:
        raise ValueError(f"columns.sensors: expected a list of one or more sensor columns, "
                         f"got {spec.sensors!r}")
    per_sensor(spec.sensor_scale, len(sensors), "columns.sensor_scale", nonzero=True)
    per_sensor(spec.sensor_offset, len(sensors), "columns.sensor_offset", nonzero=False)
    return sensors


@dataclasses.dataclass
class CsvTable:
    """What `read_columns` read: one row per data line of the file, in file order.

    times (n,) seconds (scaled); values (n, k) the cells of the k value columns as written;
    has_pose (n,) and poses (has_pose.sum(), 7) the wrist poses (x y z qw qx qy qz); lines (n,)
    the file line of each row; labels the k value columns' names (or "#index")."""

    times: np.ndarray
    values: np.ndarray
    has_pose: np.ndarray
    poses: np.ndarray
    lines: np.ndarray
    labels: list[str]


def read_columns(path: str | os.PathLike, spec: CsvColumns, *, delimiter: str = ",",
                 has_header: bool | None = None, restarts: bool = False,
                 origin: Mapping[Any, str] | None = None) -> CsvTable:
    """Reads the time, the value columns `spec.sensors` (as written, unscaled) and the optional
    wrist pose of a CSV file. restarts=False refuses a time that steps back (naming the line);
    True keeps it, for the caller to split into takes. origin: for a column, where it was named
    (a map file and key), added to the error when the header lacks it."""
    sensors = check_columns(spec)
    if not isinstance(delimiter, str) or len(delimiter) != 1 or delimiter in '\r\n"':
        raise ValueError(f"delimiter: expected one character other than CR, LF and '\"', "
                         f"got {delimiter!r}")
    order, quat_cols, pos_cols, time_scale, position_scale = check_pose_columns(spec)
    wanted = [spec.time] + sensors + quat_cols + pos_cols
    if has_header is None:
        has_header = any(isinstance(column, str) for column in wanted)
    origin = origin or {}

    # surrogateescape: bytes that are not UTF-8 survive decoding; a cell the import uses that holds
    # them is refused with its line and column, other columns may hold anything.
    check_regular(path)                  # a FIFO or a device: refused, never read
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
                return names.index(column)
            if isinstance(column, bool) or not isinstance(column, int) or column < 0:
                raise ValueError(f"columns: expected a name or an index >= 0, got {column!r}")
            return column

        missing = [c for c in wanted if isinstance(c, str) and c not in names]
        if missing:
            named = ", ".join(repr(c) + (f" ({origin[c]})" if c in origin else "")
                              for c in dict.fromkeys(missing))
            raise LogFormatError(path, reader.line_num, f"columns not in the header: {named} "
                                 f"(columns: {', '.join(names)})")
        time_i = index_of(spec.time)
        sensor_i = [index_of(c) for c in sensors]
        quat_i = [index_of(c) for c in quat_cols]
        pos_i = [index_of(c) for c in pos_cols]
        # Where each of w, x, y, z sits among the quaternion columns.
        wxyz = [order.index(axis) for axis in "wxyz"]
        label = {i: (names[i] if i < len(names) else f"#{i}") for i in
                 [time_i] + sensor_i + quat_i + pos_i}
        table = _Cells(path, label)

        times: list[float] = []
        values: list[list[float]] = []
        lines: list[int] = []
        has_pose: list[bool] = []
        poses: list[list[float]] = []
        last = -math.inf
        for row in rows:
            line = reader.line_num
            if not row or all(not cell.strip() for cell in row) or row[0].lstrip().startswith("#"):
                continue
            t = table.cell(row, line, time_i, scale=time_scale, limit=MAX_TIME)
            if t < last and not restarts:
                raise LogFormatError(path, line, f"column {label[time_i]!r}: time {t!r} s is "
                                     f"before the previous row's {last!r} s")
            last = t
            times.append(t)
            lines.append(line)
            # The common case at C speed: every value cell a finite number. Anything else (a
            # missing, empty, non-numeric, non-finite or non-UTF-8 cell) is read again cell by
            # cell, which names the first bad one.
            try:
                row_values = [float(row[i]) for i in sensor_i]
                if not all(map(math.isfinite, row_values)):
                    raise ValueError
            except (ValueError, IndexError):
                row_values = [table.cell(row, line, i) for i in sensor_i]
            values.append(row_values)
            pose_cells = [table.cell(row, line, i, optional=True, limit=MAX_COORDINATE)
                          for i in quat_i] + \
                [table.cell(row, line, i, optional=True, scale=position_scale,
                            limit=MAX_COORDINATE) for i in pos_i]
            if not pose_cells or all(v is None for v in pose_cells):
                has_pose.append(False)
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
            has_pose.append(True)
            poses.append(pos + quat)

    return CsvTable(times=np.array(times, dtype=np.float64),
                    values=np.array(values, dtype=np.float64).reshape(-1, len(sensors)),
                    has_pose=np.array(has_pose, dtype=bool),
                    poses=np.array(poses, dtype=np.float64).reshape(-1, 7),
                    lines=np.array(lines, dtype=np.int64), labels=[label[i] for i in sensor_i])


@dataclasses.dataclass
class _Cells:
    """Reads one number from a row's cell, within limits; errors name the line and column."""

    path: Any
    label: dict

    def cell(self, row: list[str], line: int, i: int, optional: bool = False,
             scale: float = 1.0, limit: float = math.inf) -> float | None:
        path, label = self.path, self.label
        if i >= len(row):
            raise LogFormatError(path, line, f"column {label[i]!r} (index {i}) missing: "
                                 f"the row has {len(row)} columns")
        text = row[i].strip()
        if optional and not text:
            return None
        if not text.isascii() and text != _displayable(text):     # no copy of ASCII cells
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


def median_rate(times: np.ndarray) -> float | None:
    """The median sample rate (Hz) of `times`, over the steps forward (a clock restart is not a
    step), or None with fewer than two samples a step apart."""
    steps = np.diff(np.asarray(times, dtype=np.float64))
    steps = steps[steps > 0]
    return float(1.0 / np.median(steps)) if len(steps) else None
