"""Angle maps: a JSON file saying how the columns of a CSV recording of joint angles become the
hand model's 22 angles in degrees (`load_angle_map` -> AngleMap; `AngleMap.angles` does the
arithmetic on whole columns). The angles importer (`angles_import`) reads the CSV with it.

The format (every key but "time" and "sensors" optional)::

    {"time": "t", "time_scale": 1.0,
     "units": "rad",
     "sensors": {"thumb_rotation": "-TRot",
                 "index_mcp": {"column": "-IMCP", "offset": 5.0, "scale": 1.1},
                 "middle_index_abduction": {"sum": {"MAbd": 1, "IAbd": -1}, "units": "deg"}},
     "calibration": "glove-calibration.json",
     "quaternion": ["qw", "qx", "qy", "qz"], "quaternion_order": "wxyz",
     "position": ["x", "y", "z"], "position_scale": 0.1, "position_units": "cm",
     "device": "CyberGlove II", "delimiter": ","}

- time, time_scale: the time column; seconds = value * time_scale.
- sensors: names of hand.SENSOR_NAMES. A string is one column, "-COL" the column negated. An
  object has "column" (the same string) or "sum" (column name -> weight: the sensor is the
  weighted sum of several columns; the weight carries the sign), and optionally "offset" (degrees, default 0), "scale" (default 1) and
  "units". The angle is scale * degrees(value) + offset. Sensors not named hold the hand model's
  neutral angle (hand.NEUTRAL_ANGLES).
- units: "deg", "rad" or "raw" for every sensor (default "deg"); a sensor's own "units" wins.
  "raw" is the glove's sensor byte, turned into degrees by the calibration: the JSON file
  "calibration" names (a path relative to the map; `Calibration.save` writes one), else the
  default Calibration of an average hand.
- quaternion, quaternion_order, position, position_scale: the optional wrist pose, as in
  CsvColumns; position_units: the units of the positions after scaling (the log's "units",
  default "cm").

Every error names the map file and the key ("sensors.index_mcp.scale").
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ...hand import NEUTRAL_ANGLES, SENSOR_NAMES, SENSORS_18, Calibration
from ..format import LogFormatError
from .csv_table import CsvColumns, check_pose_columns, load_json_map

__all__ = ["ANGLE_UNITS", "AngleMap", "SensorMap", "load_angle_map", "parse_angle_map"]

ANGLE_UNITS = ("deg", "rad", "raw")
_TOP_KEYS = ("time", "time_scale", "units", "sensors", "calibration", "quaternion",
             "quaternion_order", "position", "position_scale", "position_units", "device",
             "delimiter")
_SENSOR_KEYS = ("column", "sum", "offset", "scale", "units")
_POSITION_UNITS = ("mm", "cm", "m", "in")


@dataclasses.dataclass(frozen=True)
class SensorMap:
    """One sensor: angle = scale * degrees(sum of weight * column) + offset."""

    name: str                         # a name of hand.SENSOR_NAMES
    weights: tuple[tuple[str, float], ...]   # (column, weight), in the order the map gives
    units: str = "deg"
    scale: float = 1.0
    offset: float = 0.0               # degrees


@dataclasses.dataclass(frozen=True)
class AngleMap:
    """A parsed angle map (see the module docstring). `columns` is the CsvColumns that reads the
    time, the pose and every source column once (`sources`, in first-use order)."""

    path: str
    sensors: tuple[SensorMap, ...]    # in hand.SENSOR_NAMES order
    columns: CsvColumns
    calibration: Calibration
    position_units: str = "cm"
    device: str | None = None
    delimiter: str = ","

    @property
    def given(self) -> list[str]:
        """The names of the sensors the map gives, in sensor order."""
        return [sensor.name for sensor in self.sensors]

    @property
    def sources(self) -> list[str]:
        return list(self.columns.sensors)

    def origin(self) -> dict[str, str]:
        """For each column, the first map key naming it (for errors about the CSV)."""
        where = {self.columns.time: f"{self.path}: time"}
        for sensor in self.sensors:
            for column, _ in sensor.weights:
                where.setdefault(column, f"{self.path}: sensors.{sensor.name}")
        for key in ("quaternion", "position"):
            for column in getattr(self.columns, key) or ():
                where.setdefault(column, f"{self.path}: {key}")
        return where

    def angles(self, values: np.ndarray) -> np.ndarray:
        """(n, 22) degrees from (n, len(sources)) cells of the source columns; sensors not given
        hold NEUTRAL_ANGLES."""
        values = np.asarray(values, dtype=np.float64)
        index = {column: k for k, column in enumerate(self.sources)}
        out = np.tile(NEUTRAL_ANGLES, (len(values), 1))
        raw_sensors = []
        for sensor in self.sensors:
            value = np.zeros(len(values))
            for column, weight in sensor.weights:
                value += weight * values[:, index[column]]
            k = SENSOR_NAMES.index(sensor.name)
            if sensor.units == "raw":
                raw_sensors.append(k)
            elif sensor.units == "rad":
                value = np.degrees(value)
            out[:, k] = value
        if raw_sensors:
            out[:, raw_sensors] = self._calibrated(out)[:, raw_sensors]
        for sensor in self.sensors:
            k = SENSOR_NAMES.index(sensor.name)
            out[:, k] = sensor.scale * out[:, k] + sensor.offset
        return out

    def _calibrated(self, raw22: np.ndarray) -> np.ndarray:
        """The calibration's degrees for (n, 22) raw values (an 18-sensor calibration reads the
        18 sensors it has; load_angle_map refuses raw units on the others)."""
        if self.calibration.sensors == 22:
            return self.calibration.angles(raw22)
        out = np.zeros_like(raw22)
        out[:, SENSORS_18] = self.calibration.angles(raw22[:, SENSORS_18])
        return out


def load_angle_map(path: str | os.PathLike) -> AngleMap:
    """Reads an angle map JSON file (see the module docstring); a LogFormatError naming the file
    and the key for anything it cannot use."""
    return parse_angle_map(load_json_map(path, "an angle map"), path)


def parse_angle_map(data: Mapping[str, Any], path: str | os.PathLike) -> AngleMap:
    """An AngleMap from the JSON object `data` of the map file `path` (which names it in errors
    and anchors a relative calibration path)."""

    def bad(key: str, reason: str) -> LogFormatError:
        return LogFormatError(path, None, f"{key}: {reason}")

    unknown = [key for key in data if key not in _TOP_KEYS]
    if unknown:
        raise bad(unknown[0], f"unknown key; expected some of {', '.join(_TOP_KEYS)}")
    if "time" not in data:
        raise bad("time", "missing: name the time column")
    if not isinstance(data["time"], str) or not data["time"]:
        raise bad("time", f"expected a column name, got {data['time']!r}")
    units = data.get("units", "deg")
    if units not in ANGLE_UNITS:
        raise bad("units", f"expected one of {', '.join(ANGLE_UNITS)}, got {units!r}")
    sensors = data.get("sensors")
    if not isinstance(sensors, dict) or not sensors:
        raise bad("sensors", "expected an object of sensor name -> column (at least one)")
    parsed = {}
    for name, spec in sensors.items():
        if name not in SENSOR_NAMES:
            raise bad(f"sensors.{name}", f"unknown sensor; expected names of hand.SENSOR_NAMES: "
                      f"{', '.join(SENSOR_NAMES)}")
        parsed[name] = _sensor(name, spec, units, bad)
    ordered = tuple(parsed[name] for name in SENSOR_NAMES if name in parsed)

    calibration = Calibration.default(22)
    if "calibration" in data:
        where = data["calibration"]
        if not isinstance(where, str) or not where:
            raise bad("calibration", f"expected the path of a calibration file, got {where!r}")
        file = Path(path).parent / where
        if not file.is_file():          # /dev/zero or a FIFO would be read without end
            raise bad("calibration", f"cannot read {file}: not a file")
        try:
            calibration = Calibration.load(file)
        except (OSError, ValueError) as exc:
            raise bad("calibration", f"cannot read {file}: {exc}") from None
    if calibration.sensors == 18:
        unmeasured = [s.name for s in ordered if s.units == "raw"
                      and SENSOR_NAMES.index(s.name) not in SENSORS_18]
        if unmeasured:
            raise bad(f"sensors.{unmeasured[0]}", "units 'raw' needs a 22-sensor calibration "
                      "(the calibration file has 18 sensors, without the DIP joints)")

    sources = list(dict.fromkeys(column for s in ordered for column, _ in s.weights))
    pose = {key: data[key] for key in ("quaternion", "quaternion_order", "position",
                                       "position_scale") if key in data}
    for key in ("quaternion", "position"):
        if key in pose and not (isinstance(pose[key], list)
                                and all(isinstance(c, str) for c in pose[key])):
            raise bad(key, f"expected a list of column names, got {pose[key]!r}")
    if not isinstance(pose.get("quaternion_order", "wxyz"), str):
        raise bad("quaternion_order", f"expected a string such as 'wxyz', "
                  f"got {pose['quaternion_order']!r}")
    time_scale = _finite(data.get("time_scale", 1.0), "time_scale", bad, positive=True)
    if "position_scale" in pose:
        pose["position_scale"] = _finite(pose["position_scale"], "position_scale", bad)
    position_units = data.get("position_units", "cm")
    if position_units not in _POSITION_UNITS:
        raise bad("position_units", f"expected one of {', '.join(_POSITION_UNITS)}, "
                  f"got {position_units!r}")
    device = data.get("device")
    if device is not None and not isinstance(device, str):
        raise bad("device", f"expected text, got {device!r}")
    delimiter = data.get("delimiter", ",")
    if not isinstance(delimiter, str) or len(delimiter) != 1 or delimiter in '\r\n"':
        raise bad("delimiter", f"expected one character other than CR, LF and '\"', "
                  f"got {delimiter!r}")
    columns = CsvColumns(time=data["time"], sensors=sources, time_scale=time_scale, **pose)
    try:
        check_pose_columns(columns)
    except ValueError as exc:       # "columns.quaternion: ...": the map's key is "quaternion"
        raise LogFormatError(path, None, str(exc).removeprefix("columns.")) from None
    return AngleMap(path=str(path), sensors=ordered, columns=columns, calibration=calibration,
                    position_units=position_units, device=device, delimiter=delimiter)


def _sensor(name: str, spec: Any, default_units: str, bad: Any) -> SensorMap:
    key = f"sensors.{name}"
    if isinstance(spec, str):
        spec = {"column": spec}
    if not isinstance(spec, dict):
        raise bad(key, f"expected a column name or an object, got {spec!r}")
    unknown = [k for k in spec if k not in _SENSOR_KEYS]
    if unknown:
        raise bad(f"{key}.{unknown[0]}", f"unknown key; expected some of {', '.join(_SENSOR_KEYS)}")
    if ("column" in spec) == ("sum" in spec):
        raise bad(key, "expected one of 'column' or 'sum'")
    if "column" in spec:
        weights = [_signed_column(spec["column"], f"{key}.column", bad)]
    else:
        terms = spec["sum"]
        if not isinstance(terms, dict) or not terms:
            raise bad(f"{key}.sum", "expected an object of column -> weight (at least one)")
        weights = []
        for column, weight in terms.items():
            if not column:
                raise bad(f"{key}.sum", "expected column names, got an empty one")
            w = _finite(weight, f"{key}.sum.{column}", bad, nonzero=True)
            weights.append((column, w))
    units = spec.get("units", default_units)
    if units not in ANGLE_UNITS:
        raise bad(f"{key}.units", f"expected one of {', '.join(ANGLE_UNITS)}, got {units!r}")
    return SensorMap(name=name, weights=tuple(weights), units=units,
                     scale=_finite(spec.get("scale", 1.0), f"{key}.scale", bad, nonzero=True),
                     offset=_finite(spec.get("offset", 0.0), f"{key}.offset", bad))


def _signed_column(text: Any, key: str, bad: Any) -> tuple[str, float]:
    """("COL", 1.0) for "COL", ("COL", -1.0) for "-COL"."""
    if not isinstance(text, str) or text in ("", "-"):
        raise bad(key, f"expected a column name (\"-NAME\" negates it), got {text!r}")
    return (text[1:], -1.0) if text.startswith("-") else (text, 1.0)


def _finite(value: Any, key: str, bad: Any, *, nonzero: bool = False,
            positive: bool = False) -> float:
    """A finite number from the map (JSON's NaN and Infinity, which Python's parser takes, and
    1e999 are refused), non-zero or positive where asked."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise bad(key, f"expected a number, got {value!r}")
    try:
        number = float(value)
    except OverflowError:           # an integer past float's range
        number = math.inf
    if not math.isfinite(number) or (nonzero and number == 0) or (positive and number <= 0):
        need = "> 0" if positive else "!= 0" if nonzero else ""
        raise bad(key, f"expected a finite number {need}".rstrip() + f", got {value!r}")
    return number
