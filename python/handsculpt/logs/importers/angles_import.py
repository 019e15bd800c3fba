"""The angles importer: a CSV recording of calibrated joint angles (degrees, radians or raw
sensor bytes, any sign convention), described by an angle map (`angle_map`), into HSLOG
"angles" logs, one per take.

    logs = import_angles("study.csv", "study-map.json")
    for log in logs:
        write_log(log, take_name("study", log.header["take"], log.header["takes"]))
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ...hand import SENSOR_NAMES
from ..format import (
    ANGLES,
    FORMAT,
    MAX_ANGLE,
    WRITE_VERSION,
    GloveLog,
    LogFormatError,
    _set_pose_table,
)
from .angle_map import AngleMap, load_angle_map
from .csv_import import ANGLES_WRIST, finish_takes, handedness
from .csv_table import median_rate, read_columns

__all__ = ["import_angles"]


def import_angles(path: str | os.PathLike, map: AngleMap | str | os.PathLike | None = None, *,
                  hand: str | None = None, split: bool = True,
                  has_header: bool | None = True) -> list[GloveLog]:
    """Reads the CSV file `path` through the angle map `map` (an AngleMap or its JSON file) into
    logs of kind "angles": one per take (the clock restarting starts a new take; split=False makes
    that a LogFormatError naming the line), in recorded order, nothing reordered.

    Each log holds the 22 angles in degrees (sensors the map does not give hold
    hand.NEUTRAL_ANGLES) and the wrist pose when the map names pose columns. Header: the HSLOG
    keys (units: the positions' units; rate_hz: the median rate measured; clock "recording"),
    source, hand_model.handedness (`hand`, else right by default: joint angles carry no
    chirality), handedness_source, wrist, take, takes, sensors_given and range_warnings (joints
    among those given that leave their range, also warned as a LogWarning; never clipped).
    An angle beyond ±MAX_ANGLE degrees after conversion is refused, naming the line and sensor.
    """
    if map is None:
        raise ValueError("import_angles: needs an angle map (map=, or --map MAP.json)")
    angle_map = map if isinstance(map, AngleMap) else load_angle_map(map)
    side, side_source = handedness(hand)
    table = read_columns(path, angle_map.columns, delimiter=angle_map.delimiter,
                         has_header=has_header, restarts=True, origin=angle_map.origin())
    with np.errstate(over="ignore", invalid="ignore"):
        angles = angle_map.angles(table.values)
    bad = ~(np.abs(angles) <= MAX_ANGLE)
    if bad.any():
        row, k = np.argwhere(bad)[0]
        sensor = next(s for s in angle_map.sensors if s.name == SENSOR_NAMES[k])
        columns = ", ".join(column for column, _ in sensor.weights)
        raise LogFormatError(path, int(table.lines[row]), f"sensor {sensor.name} (columns "
                             f"{columns}, {angle_map.path}): {float(angles[row, k])!r} degrees is "
                             f"beyond ±{MAX_ANGLE:g}, the limit for an angle (units wrong?)")
    given = angle_map.given
    header = {"format": FORMAT, "version": WRITE_VERSION["angles"], "kind": "angles",
              "hand": side, "device": angle_map.device or "csv", "sensors": ANGLES,
              "sensors_given": given,
              "units": angle_map.position_units, "rate_hz": median_rate(table.times),
              "clock": "recording", "calibration": {}, "hand_model": {"handedness": side},
              "source": {"format": "angles", "file": Path(path).name},
              "handedness_source": side_source, "wrist": ANGLES_WRIST}
    log = GloveLog(header=header, times=table.times, angles=angles, path=str(path))
    _set_pose_table(log, table.has_pose, table.poses)
    return finish_takes(log, path, table.lines, split, angles, given)

