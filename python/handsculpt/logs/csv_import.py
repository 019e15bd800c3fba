"""CSV import: import_csv reads a recording of raw sensor bytes from other glove software,
described by CsvColumns (in code or a JSON map file), into a GloveLog, within the limits of the
log format; import_csv_logs does the same behind the importer interface (one log per take).

The CSV reading itself (`read_columns`: header, cells, limits, the optional wrist pose) is shared
with the angles importer (`angles_import`), which maps the same kind of table to joint angles."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import warnings
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from ..rotations import MAX_COORDINATE
from .format import (
    _MIN_QUAT_NORM,
    FORMAT,
    MAX_LINE_BYTES,
    MAX_TIME,
    CsvRangeWarning,
    GloveLog,
    LogFormatError,
    LogWarning,
    _set_pose_table,
)
from .takes import split_takes, take_bounds

# What the importers say about the wrist (header "wrist") for a source of joint angles: the hand
# model's forward kinematics places everything, so it is the same for every glove recording.
ANGLES_WRIST = ("hand model: wrist at the origin of the hand frame; grid column 0 at 2/3 of the "
                "way from the wrist to each finger's MCP (thumb: CMC); the wrist pose, when the "
                "file has one, is the recorded pose")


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


def _columns_spec(columns: CsvColumns | Mapping[str, Any], where: str = "columns") -> CsvColumns:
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
        columns = _columns_spec(data, "map")
        _check_columns(columns)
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


def _check_columns(spec: CsvColumns) -> list:
    """The sensor columns of `spec`, after checking the fields a table read does not check."""
    try:
        sensors = [] if isinstance(spec.sensors, (str, bytes)) else list(spec.sensors)
    except TypeError:
        sensors = []
    if not sensors:
        raise ValueError(f"columns.sensors: expected a list of one or more sensor columns, "
                         f"got {spec.sensors!r}")
    _per_sensor(spec.sensor_scale, len(sensors), "columns.sensor_scale", nonzero=True)
    _per_sensor(spec.sensor_offset, len(sensors), "columns.sensor_offset", nonzero=False)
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
    sensors = _check_columns(spec)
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


def median_rate(times: np.ndarray) -> float | None:
    """The median sample rate (Hz) of `times`, over the steps forward (a clock restart is not a
    step), or None with fewer than two samples a step apart."""
    steps = np.diff(np.asarray(times, dtype=np.float64))
    steps = steps[steps > 0]
    return float(1.0 / np.median(steps)) if len(steps) else None


def import_csv(path: str | os.PathLike, columns: CsvColumns | Mapping[str, Any] | str | os.PathLike,
               *, delimiter: str = ",", has_header: bool | None = None, units: str = "cm",
               device: str | None = None, calibration: dict | None = None,
               hand_model: dict | None = None) -> GloveLog:
    """Reads a CSV recording from other glove software into a GloveLog (kind "glove").

    columns: a CsvColumns, a dict of its fields, or the path of a JSON file holding them
    (`load_csv_columns`). has_header: whether the first row holds column names (default: True
    when any column is given by name). Lines starting with '#' and blank lines are skipped. Errors
    name the file, the line and the column; a time that steps back is refused (import_csv_logs
    splits the file into takes there). `write_log` turns the result into an HSLOG file.
    """
    return _import_raw(path, columns, delimiter=delimiter, has_header=has_header, units=units,
                       device=device, calibration=calibration, hand_model=hand_model,
                       restarts=False)[0]


def _import_raw(path: Any, columns: Any, *, delimiter: str, has_header: bool | None, units: str,
                device: str | None, calibration: dict | None, hand_model: dict | None,
                restarts: bool) -> tuple[GloveLog, np.ndarray]:
    """import_csv's work; also returns the file line of each sample."""
    if isinstance(columns, (str, os.PathLike)):
        columns = load_csv_columns(columns)
    spec = _columns_spec(columns)
    sensors = _check_columns(spec)
    scale = _per_sensor(spec.sensor_scale, len(sensors), "columns.sensor_scale", nonzero=True)
    offset = _per_sensor(spec.sensor_offset, len(sensors), "columns.sensor_offset", nonzero=False)
    table = read_columns(path, spec, delimiter=delimiter, has_header=has_header,
                         restarts=restarts)
    with np.errstate(over="ignore"):  # a value that overflows is clipped like any too large
        scaled = np.round(table.values * scale + offset)
    outside = (scaled < 0) | (scaled > 255)
    if outside.any():
        counts = outside.sum(axis=0)
        where = ", ".join(f"{table.labels[k]!r}: {int(c)}" for k, c in enumerate(counts) if c)
        warnings.warn(f"{path}: sensor values outside 0..255 after scaling were clipped "
                      f"({where})", CsvRangeWarning, stacklevel=3)
    raw = np.clip(scaled, 0, 255).astype(np.uint8)
    header = {"format": FORMAT, "version": 1, "kind": "glove", "device": device or "csv",
              "sensors": len(sensors), "units": units, "rate_hz": median_rate(table.times),
              "clock": "csv", "calibration": dict(calibration or {}),
              "hand_model": dict(hand_model or {}), "source": str(path)}
    log = GloveLog(header=header, times=table.times, raw=raw, path=str(path))
    _set_pose_table(log, table.has_pose, table.poses)
    return log, table.lines


# --------------------------------------------------------------------------------------------------
# The importer interface


def handedness(hand: str | None) -> tuple[str, str]:
    """(handedness, handedness_source) of a glove recording: the declared hand, else a right
    hand by default (joint angles carry no chirality to check a declaration against)."""
    if hand is None:
        return "right", "default"
    if hand not in ("left", "right"):
        raise ValueError(f"hand: expected 'left', 'right' or None, got {hand!r}")
    return hand, "declared"


def finish_takes(log: GloveLog, path: Any, lines: np.ndarray, split: bool, angles: np.ndarray,
                 given: Sequence[str]) -> list[GloveLog]:
    """The takes of an imported glove log (split where its clock restarts; with split=False a
    step back is a LogFormatError naming the file and line), each with "range_warnings": the
    joints among `given` that leave their range in `angles` (n, 22) degrees, also warned as a
    LogWarning, one line per joint, and "rate_hz" measured over the take alone. A file without
    a data row is a LogFormatError: no take to give."""
    from ..joint_ranges import check_ranges

    if not len(log):
        raise LogFormatError(path, None, "no data rows to import (a header and comments only)")
    back = np.flatnonzero(np.diff(log.times) < 0)
    if len(back) and not split:
        k = back[0] + 1
        raise LogFormatError(path, int(lines[k]), f"time {float(log.times[k])!r} s is before "
                             f"the previous row's {float(log.times[k - 1])!r} s (a clock "
                             "restart; split into takes to import it)")
    takes = split_takes(log)
    bounds = take_bounds(log.times) or [(0, 0)]
    for take, (start, stop) in zip(takes, bounds):
        take.header["rate_hz"] = median_rate(take.times)   # each take's own
        found = check_ranges(angles[start:stop], joints=list(given)) if stop > start else []
        take.header["range_warnings"] = [violation.to_dict() for violation in found]
        if found:
            where = f"{path}" + (f", take {take.header['take']}" if len(takes) > 1 else "")
            warnings.warn(f"{where}: joint angles outside their range (reported, not clipped):\n"
                          + "\n".join(f"  {violation}" for violation in found), LogWarning,
                          stacklevel=3)
    return takes


def import_csv_logs(path: str | os.PathLike, *, hand: str | None = None, split: bool = True,
                    map: str | os.PathLike | None = None,
                    columns: CsvColumns | Mapping[str, Any] | None = None, delimiter: str = ",",
                    has_header: bool | None = None, units: str = "cm", device: str | None = None,
                    calibration: dict | None = None) -> list[GloveLog]:
    """The importer interface to import_csv (raw sensor bytes): `map` is a JSON file of CsvColumns
    fields (`load_csv_columns`; or give `columns` in code). One log per take, in recorded order
    (split=False: a clock restart is a LogFormatError naming the line). Headers carry the
    importer keys: source, hand_model.handedness (hand, else right by default),
    handedness_source, wrist, take/takes, sensors_given (the sensor names of an 18- or 22-sensor
    glove) and range_warnings (the angles through `calibration`, else the default one)."""
    from ..hand import SENSOR_NAMES, SENSORS_18, Calibration

    if (map is None) == (columns is None):
        raise ValueError("import_csv_logs: give the column map as map= (a JSON file) or "
                         "columns=, not both or neither")
    side, side_source = handedness(hand)
    log, lines = _import_raw(path, map if columns is None else columns, delimiter=delimiter,
                             has_header=has_header, units=units, device=device,
                             calibration=calibration, hand_model={"handedness": side},
                             restarts=True)
    sensors = log.raw.shape[1]
    names = list(SENSOR_NAMES) if sensors == 22 else [SENSOR_NAMES[k] for k in SENSORS_18]
    given = names if sensors in (18, 22) else []
    angles = np.zeros((len(log), 22))
    if given:
        try:
            table = Calibration.from_dict(calibration) if calibration else \
                Calibration.default(sensors)
        except ValueError as exc:
            raise ValueError(f"calibration: {exc}") from None
        if table.sensors != sensors:
            raise ValueError(f"calibration: has {table.sensors} sensors, the map {sensors}")
        angles[:, [SENSOR_NAMES.index(name) for name in given]] = table.angles(log.raw)
    log.header.update(clock="recording", source={"format": "csv", "file": Path(path).name},
                      handedness_source=side_source, wrist=ANGLES_WRIST, sensors_given=given)
    return finish_takes(log, path, lines, split, angles, given)
