"""CSV import: import_csv reads a recording of raw sensor bytes from other glove software,
described by CsvColumns (in code or a JSON map file), into a GloveLog, within the limits of the
log format; import_csv_logs does the same behind the importer interface (one log per take).

The CSV reading itself (`csv_table.read_columns`: header, cells, limits, the optional wrist pose)
is shared with the angles importer (`angles_import`), which maps the same kind of table to joint
angles."""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..format import (
    FORMAT,
    CsvRangeWarning,
    GloveLog,
    LogFormatError,
    LogWarning,
    _set_pose_table,
)
from ..takes import split_takes, take_bounds
from .csv_table import (
    CsvColumns,
    check_columns,
    columns_spec,
    load_csv_columns,
    median_rate,
    per_sensor,
    read_columns,
)

# What the importers say about the wrist (header "wrist") for a source of joint angles: the hand
# model's forward kinematics places everything, so it is the same for every glove recording.
ANGLES_WRIST = ("hand model: wrist at the origin of the hand frame; grid column 0 at 2/3 of the "
                "way from the wrist to each finger's MCP (thumb: CMC); the wrist pose, when the "
                "file has one, is the recorded pose")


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
    spec = columns_spec(columns)
    sensors = check_columns(spec)
    scale = per_sensor(spec.sensor_scale, len(sensors), "columns.sensor_scale", nonzero=True)
    offset = per_sensor(spec.sensor_offset, len(sensors), "columns.sensor_offset", nonzero=False)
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
    from ...joint_ranges import check_ranges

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
    handedness_source, wrist, take/takes, sensors_given (the sensor names of the 18- or 22-sensor
    glove) and range_warnings (the angles through `calibration`, else the default one). A map of
    another sensor count is refused (LogFormatError naming the map file; ValueError for
    columns given in code): replay, info and batch read
    glove logs of 18 or 22 sensors only."""
    from ...hand import SENSOR_NAMES, SENSORS_18, Calibration

    if (map is None) == (columns is None):
        raise ValueError("import_csv_logs: give the column map as map= (a JSON file) or "
                         "columns=, not both or neither")
    side, side_source = handedness(hand)
    log, lines = _import_raw(path, map if columns is None else columns, delimiter=delimiter,
                             has_header=has_header, units=units, device=device,
                             calibration=calibration, hand_model={"handedness": side},
                             restarts=True)
    sensors = log.raw.shape[1]
    if not len(log):
        return finish_takes(log, path, lines, split, np.zeros((0, 22)), [])   # refuses it
    if sensors not in (18, 22):
        # A glove log of another count is refused by replay, `info` and batch: say so now.
        reason = (f"the map names {sensors} sensor column{'' if sensors == 1 else 's'}; a "
                  "CyberGlove log has 18 or 22 (a map of fewer joints: import them as angles, "
                  "with an angle map)")
        if map is not None:                  # the map file is what is wrong: the file's error
            raise LogFormatError(map, None, f"sensors: {reason}")
        raise ValueError(f"columns.sensors: {reason}")
    given = list(SENSOR_NAMES) if sensors == 22 else [SENSOR_NAMES[k] for k in SENSORS_18]
    angles = np.zeros((len(log), 22))
    try:
        table = Calibration.from_dict(calibration) if calibration else \
            Calibration.default(sensors)
    except ValueError as exc:
        raise ValueError(f"calibration: {exc}") from None
    if table.sensors != sensors:
        raise ValueError(f"calibration: has {table.sensors} sensors, the map {sensors}")
    angles[:, [SENSOR_NAMES.index(name) for name in given]] = table.angles(log.raw)
    log.header.update(hand=side, clock="recording",
                      source={"format": "csv", "file": Path(path).name},
                      handedness_source=side_source, wrist=ANGLES_WRIST, sensors_given=given)
    return finish_takes(log, path, lines, split, angles, given)
