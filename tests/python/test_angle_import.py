"""The angles importer and the angle map on real files with known answers: a synthetic recording
like the reach-and-grasp study of issue 11 (23 columns, radians, flexion negative, four trials
whose clocks restart, 33 to 200 Hz) comes in as four takes holding the angles it was made from;
sensors the map leaves out hold the neutral pose; a thumb rotation of 134 degrees is reported,
not clipped; hostile maps and files give errors naming the file, the line and the key or column.
Also import_csv_logs (raw bytes behind the importer interface) on a file whose clock restarts."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from handsculpt.hand import NEUTRAL_ANGLES, SENSOR_NAMES, Calibration, gesture_angles
from handsculpt.logs import (
    CsvColumns,
    LogFormatError,
    LogWarning,
    import_angles,
    import_csv,
    import_csv_logs,
    load_angle_map,
    load_csv_columns,
    read_log,
    take_name,
    write_log,
)

RATES = (33.0, 60.0, 120.0, 200.0)
FRAMES = (20, 30, 40, 50)
# The study's columns after the time: flexions negative, in radians, but for the thumb
# abduction (the glove's raw byte) and the wrist (degrees).
FLEXIONS = {"thumb_rotation": "TRot", "thumb_mcp": "TMCP", "thumb_ip": "TIJ",
            "index_mcp": "IMCP", "index_pip": "IPIJ", "index_dip": "IDIJ",
            "middle_mcp": "MMCP", "middle_pip": "MPIJ", "middle_dip": "MDIJ",
            "ring_mcp": "RMCP", "ring_pip": "RPIJ", "ring_dip": "RDIJ",
            "little_mcp": "PMCP", "little_pip": "PPIJ", "little_dip": "PDIJ"}
COLUMNS = ["time", *FLEXIONS.values(), "TAbd", "IAbd", "MAbd", "RMAbd", "PRAbd", "WPitch",
           "WYaw"]
# The map gives every sensor but these, which hold the neutral pose.
NOT_GIVEN = ("thumb_ip", "palm_arch")
INDEX_ABDUCTION_DEG = 7.0              # IAbd: the index's own spread; MAbd - IAbd is the sensor
THUMB_TAKE, THUMB_FRAMES = 2, (7, 8)   # where the thumb rotation reads 134 degrees


def study_map() -> dict:
    sensors = {name: f"-{column}" for name, column in FLEXIONS.items() if name not in NOT_GIVEN}
    sensors["index_mcp"] = {"column": "-IMCP", "offset": 5.0, "scale": 0.5}
    sensors.update(
        thumb_abduction={"column": "TAbd", "units": "raw"},
        middle_index_abduction={"sum": {"MAbd": 1, "IAbd": -1}},
        ring_middle_abduction="RMAbd", little_ring_abduction="PRAbd",
        wrist_pitch={"column": "WPitch", "units": "deg"},
        wrist_yaw={"column": "-WYaw", "units": "deg"})
    return {"time": "time", "time_scale": 1.0, "units": "rad", "device": "CyberGlove (study)",
            "sensors": sensors}


def expected_angles(rng, n: int) -> np.ndarray:
    """Angles inside every joint's range, in the 22-sensor order; the thumb abduction on the
    default calibration's raw grid (a third of a degree per byte from raw 40)."""
    from handsculpt.hand import typical_range

    angles = np.array([[lo + (hi - lo) * rng.uniform(0.1, 0.9) for lo, hi in
                        map(typical_range, SENSOR_NAMES)] for _ in range(n)])
    angles[:, 3] = (rng.integers(40, 221, n) - 40) / 3.0
    for name in NOT_GIVEN:
        angles[:, SENSOR_NAMES.index(name)] = NEUTRAL_ANGLES[SENSOR_NAMES.index(name)]
    return angles


def study_row(t: float, a: np.ndarray) -> list[str]:
    """The study's cells for the angles `a` (degrees, sensor order)."""
    k = {name: i for i, name in enumerate(SENSOR_NAMES)}
    rad = math.radians

    def num(x) -> str:               # shortest repr of the double, whatever its numpy type
        return repr(float(x))

    cells = {"time": num(t)}
    for name, column in FLEXIONS.items():
        degrees = a[k[name]] if name != "index_mcp" else (a[k[name]] - 5.0) / 0.5
        cells[column] = num(-rad(degrees))
    cells["TAbd"] = str(round(a[k["thumb_abduction"]] * 3 + 40))
    cells["IAbd"] = num(rad(INDEX_ABDUCTION_DEG))
    cells["MAbd"] = num(rad(a[k["middle_index_abduction"]] + INDEX_ABDUCTION_DEG))
    cells["RMAbd"] = num(rad(a[k["ring_middle_abduction"]]))
    cells["PRAbd"] = num(rad(a[k["little_ring_abduction"]]))
    cells["WPitch"] = num(a[k["wrist_pitch"]])
    cells["WYaw"] = num(-a[k["wrist_yaw"]])
    return [cells[c] for c in COLUMNS]


@pytest.fixture
def study(tmp_path, rng):
    """(csv path, map path, the four trials' times and angles)."""
    trials = []
    lines = [",".join(COLUMNS)]
    for take, (rate, n) in enumerate(zip(RATES, FRAMES), 1):
        times = np.arange(n) / rate
        angles = expected_angles(rng, n)
        if take == THUMB_TAKE:
            angles[list(THUMB_FRAMES), 0] = 134.0
        trials.append((times, angles))
        lines += [",".join(study_row(t, a)) for t, a in zip(times, angles)]
    csv_path = tmp_path / "reach_grasp_s01.csv"
    csv_path.write_text("\n".join(lines) + "\n")
    map_path = tmp_path / "study-map.json"
    map_path.write_text(json.dumps(study_map(), indent=1))
    return csv_path, map_path, trials


def test_the_study_imports_as_four_takes_of_known_angles(study):
    csv_path, map_path, trials = study
    with pytest.warns(LogWarning, match="take 2: joint angles outside their range") as caught:
        logs = import_angles(csv_path, map_path)
    assert len(caught) == 1
    assert "thumb_rotation: 2 frame(s) outside 0..60 deg" in str(caught[0].message)
    assert "first at frame 7" in str(caught[0].message)
    assert len(logs) == 4
    given = [name for name in SENSOR_NAMES if name not in NOT_GIVEN]
    for k, (log, (times, angles), rate) in enumerate(zip(logs, trials, RATES), 1):
        assert log.kind == "angles" and log.raw is None and log.joints is None
        h = log.header
        assert (h["take"], h["takes"], h["sensors"]) == (k, 4, 22)
        assert h["sensors_given"] == given
        assert h["source"] == {"format": "angles", "file": "reach_grasp_s01.csv"}
        assert h["hand_model"] == {"handedness": "right"} and h["handedness_source"] == "default"
        assert h["clock"] == "recording" and h["device"] == "CyberGlove (study)"
        assert "column 0 at 2/3" in h["wrist"]
        assert h["rate_hz"] == pytest.approx(rate, rel=1e-9)
        np.testing.assert_array_equal(log.times, times)          # the recording's own clock
        # radians to degrees, the sign, offset and scale, the two-column sum: to rounding
        np.testing.assert_allclose(log.angles, angles, rtol=0, atol=1e-9)
        # degrees columns come through bit for bit; the raw byte through the calibration
        np.testing.assert_array_equal(log.angles[:, 20], angles[:, 20])
        np.testing.assert_array_equal(log.angles[:, 21], angles[:, 21])
        for name in NOT_GIVEN:
            i = SENSOR_NAMES.index(name)
            np.testing.assert_array_equal(log.angles[:, i], NEUTRAL_ANGLES[i])
        assert not log.has_pose.any() and log.position is None
    thumb = logs[THUMB_TAKE - 1]
    np.testing.assert_allclose(thumb.angles[list(THUMB_FRAMES), 0], 134.0, atol=1e-9)  # kept
    (warning,) = thumb.header["range_warnings"]
    assert warning["joint"] == "thumb_rotation" and warning["count"] == 2
    assert warning["first_frame"] == 7 and warning["range"] == [0.0, 60.0]
    assert warning["high"] == pytest.approx(134.0)
    assert all(log.header["range_warnings"] == [] for log in logs if log is not thumb)


def test_imported_takes_write_and_read_back_bit_for_bit(study, tmp_path):
    csv_path, map_path, _ = study
    with pytest.warns(LogWarning):
        logs = import_angles(csv_path, load_angle_map(map_path), hand="left")
    for log in logs:
        path = tmp_path / take_name("s01", log.header["take"], log.header["takes"])
        write_log(log, path)
        back = read_log(path)
        assert back.header["version"] == 2 and back.kind == "angles"
        assert back.angles.tobytes() == log.angles.tobytes()
        assert back.times.tobytes() == log.times.tobytes()
        for key in ("sensors_given", "range_warnings", "take", "takes", "source", "wrist",
                    "hand_model", "handedness_source", "rate_hz"):
            assert back.header[key] == log.header[key], key
    assert back.header["hand_model"] == {"handedness": "left"}
    assert back.header["handedness_source"] == "declared"
    assert sorted(p.name for p in tmp_path.glob("s01.take*")) == [
        f"s01.take{k}.hslog.gz" for k in range(1, 5)]


def test_no_split_refuses_the_clock_restart_at_its_line(study):
    csv_path, map_path, _ = study
    with pytest.raises(LogFormatError, match="line 22: time 0.0 s is before the previous row's"):
        import_angles(csv_path, map_path, split=False)


def test_pose_columns_and_a_calibration_file(tmp_path):
    """The wrist pose as CsvColumns reads it, and raw bytes through the map's calibration."""
    Calibration(gain=np.full(22, 0.5), offset=np.full(22, 10.0)).save(tmp_path / "cal.json")
    (tmp_path / "map.json").write_text(json.dumps({
        "time": "ms", "time_scale": 0.001, "calibration": "cal.json", "units": "raw",
        "sensors": {"index_pip": "F"}, "quaternion": ["qx", "qy", "qz", "qw"],
        "quaternion_order": "xyzw", "position": ["px", "py", "pz"], "position_scale": 0.1,
        "position_units": "cm"}))
    (tmp_path / "rec.csv").write_text("ms,F,qx,qy,qz,qw,px,py,pz\n"
                                      "0,50,0,0,0,2,10,20,30\n"
                                      "10,130,,,,,,,\n")
    (log,) = import_angles(tmp_path / "rec.csv", tmp_path / "map.json")
    np.testing.assert_array_equal(log.times, [0.0, 0.01])
    np.testing.assert_array_equal(log.angles[:, 5], [20.0, 60.0])      # 0.5 * (raw - 10)
    np.testing.assert_array_equal(np.delete(log.angles, 5, axis=1),
                                  np.delete(np.tile(NEUTRAL_ANGLES, (2, 1)), 5, axis=1))
    np.testing.assert_array_equal(log.has_pose, [True, False])
    np.testing.assert_array_equal(log.position[0], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(log.orientation[0], [1.0, 0.0, 0.0, 0.0])
    assert log.header["units"] == "cm" and log.header["sensors_given"] == ["index_pip"]


def test_a_take_without_a_pose_has_none_and_a_csv_without_rows_is_refused(tmp_path):
    # Found by fuzzing (tests/fuzz/angles/finding-*): the second take kept all-NaN pose arrays
    # while none of its rows had a pose, and a header-only CSV gave one empty log.
    (tmp_path / "map.json").write_text(json.dumps({
        "time": "t", "sensors": {"index_pip": "F"}, "quaternion": ["qw", "qx", "qy", "qz"]}))
    (tmp_path / "rec.csv").write_text("t,F,qw,qx,qy,qz\n0,1,1,0,0,0\n1,2,1,0,0,0\n0.5,3,,,,\n")
    first, second = import_angles(tmp_path / "rec.csv", tmp_path / "map.json")
    np.testing.assert_array_equal(first.orientation, [[1.0, 0.0, 0.0, 0.0]] * 2)
    assert second.times.tolist() == [0.5] and second.has_pose.tolist() == [False]
    assert second.position is None and second.orientation is None
    (tmp_path / "rec.csv").write_text("t,F,qw,qx,qy,qz\n# nothing recorded\n")
    with pytest.raises(LogFormatError, match=r"rec\.csv: no data rows to import"):
        import_angles(tmp_path / "rec.csv", tmp_path / "map.json")
    (tmp_path / "cols.json").write_text(json.dumps({"time": "t", "sensors": ["F"]}))
    with pytest.raises(LogFormatError, match=r"rec\.csv: no data rows to import"):
        import_csv_logs(tmp_path / "rec.csv", map=tmp_path / "cols.json")


def write_case(tmp_path, sensors, csv_text="t,A,B\n0,1,2\n0.1,3,4\n", **top):
    (tmp_path / "m.json").write_text(json.dumps({"time": "t", "sensors": sensors, **top})
                                     if isinstance(sensors, dict) else sensors)
    (tmp_path / "r.csv").write_text(csv_text)
    return tmp_path / "r.csv", tmp_path / "m.json"


@pytest.mark.parametrize("sensors, top, reason", [
    ({"index_mcp": "A"}, {"sensor": {}}, "sensor: unknown key"),
    ({"pinky_mcp": "A"}, {}, "sensors.pinky_mcp: unknown sensor"),
    ({"index_mcp": {"column": "A", "units": "grad"}}, {},
     "sensors.index_mcp.units: expected one of deg, rad, raw, got 'grad'"),
    ({"index_mcp": "A"}, {"units": "degrees"}, "units: expected one of deg, rad, raw"),
    ({"index_mcp": {"column": "A", "ofset": 1}}, {}, "sensors.index_mcp.ofset: unknown key"),
    ({"index_mcp": {"column": "A", "sum": {"B": 1}}}, {}, "expected one of 'column' or 'sum'"),
    ({"index_mcp": {"sum": {"A": 1, "B": 0}}}, {}, "sum.B: expected a finite number != 0"),
    ({"index_mcp": {"column": "A", "scale": "2"}}, {}, "index_mcp.scale: expected a number"),
    ({"index_mcp": "-"}, {}, "sensors.index_mcp.column: expected a column name"),
    ({"index_mcp": "A"}, {"time_scale": 0}, "time_scale: expected a finite number > 0"),
    ({"index_mcp": "A"}, {"calibration": "none.json"}, "calibration: cannot read"),
    ({"index_mcp": "A"}, {"calibration": "/dev/zero"},
     "calibration: cannot read /dev/zero: not a file"),
    ({}, {}, "sensors: expected an object"),
    # Found by fuzzing (tests/fuzz/angles/finding-*): a ValueError naming no file escaped.
    ({"index_mcp": "A"}, {"quaternion": ["A", "B"]}, r"quaternion: expected 4 columns, got \["),
    ({"index_mcp": "A"}, {"position": ["A"]}, "position: expected 3 columns"),
])
def test_bad_maps_name_the_map_file_and_the_key(tmp_path, sensors, top, reason):
    csv_path, map_path = write_case(tmp_path, sensors, **top)
    with pytest.raises(LogFormatError, match=reason) as info:
        import_angles(csv_path, map_path)
    assert info.value.path == str(map_path)


@pytest.mark.parametrize("number", ['"scale": NaN', '"scale": 1e999', '"offset": -Infinity'])
def test_non_finite_numbers_in_a_map_are_refused(tmp_path, number):
    text = '{"time": "t", "sensors": {"index_mcp": {"column": "A", ' + number + '}}}'
    _, map_path = write_case(tmp_path, text)
    with pytest.raises(LogFormatError, match="sensors.index_mcp.(scale|offset): expected a "
                       "finite number"):
        load_angle_map(map_path)


def test_a_sensor_mapped_twice_is_refused(tmp_path):
    _, map_path = write_case(tmp_path, '{"time": "t", "sensors": {"index_mcp": "A", '
                             '"index_mcp": "-B"}}')
    with pytest.raises(LogFormatError, match="m.json: not an angle map: key 'index_mcp' given "
                       "twice"):
        load_angle_map(map_path)


def test_invalid_json_names_the_line(tmp_path):
    _, map_path = write_case(tmp_path, '{"time": "t",\n "sensors": {,}}')
    with pytest.raises(LogFormatError, match="m.json, line 2: not an angle map: invalid JSON"):
        load_angle_map(map_path)


def test_a_column_the_csv_lacks_names_the_map_key(tmp_path):
    csv_path, map_path = write_case(tmp_path, {"index_mcp": "A",
                                               "middle_mcp": {"sum": {"B": 1, "C": 1}}})
    with pytest.raises(LogFormatError, match="columns not in the header: 'C' \\(.*m.json: "
                       "sensors.middle_mcp\\)") as info:
        import_angles(csv_path, map_path)
    assert info.value.path == str(csv_path) and info.value.line == 1


@pytest.mark.parametrize("cell, reason", [
    ("nan", "line 3: column 'A': expected a finite number, got 'nan'"),
    ("", "line 3: column 'A': expected a number, got ''"),
    ("1e5", "line 3: sensor index_mcp \\(columns A, .*m.json\\): 100000.0 degrees is beyond"),
])
def test_bad_cells_name_the_file_line_and_column(tmp_path, cell, reason):
    csv_path, map_path = write_case(tmp_path, {"index_mcp": "A"}, f"t,A\n0,1\n0.1,{cell}\n")
    with pytest.raises(LogFormatError, match=reason) as info:
        import_angles(csv_path, map_path)
    assert info.value.path == str(csv_path)


def test_degrees_read_as_radians_are_reported_not_clipped(tmp_path):
    """The unit mistake the range check is for: a file in degrees mapped as radians. 1.2 reads
    as 68.75 degrees, in range; 68.75 as 3939 degrees: reported, and kept."""
    csv_path, map_path = write_case(tmp_path, {"index_mcp": "A"}, "t,A\n0,68.75\n0.1,1.2\n",
                                    units="rad")
    with pytest.warns(LogWarning, match="index_mcp: 1 frame\\(s\\) outside 0..90 deg"):
        (log,) = import_angles(csv_path, map_path)
    np.testing.assert_allclose(log.angles[:, 4], np.degrees([68.75, 1.2]))
    assert log.header["range_warnings"][0]["first_frame"] == 0


# --------------------------------------------------------------------------------------------------
# Raw bytes: import_csv_logs


def test_raw_csv_with_a_map_file_splits_takes(tmp_path):
    fist = Calibration.default(22).raw(gesture_angles("fist"))
    flat = Calibration.default(22).raw(gesture_angles("flat"))
    names = [f"s{k}" for k in range(22)]
    rows = [[0.0, *flat], [0.02, *fist], [0.0, *fist], [0.01, *flat], [0.02, *flat]]
    (tmp_path / "raw.csv").write_text(",".join(["ms", *names]) + "\n" + "".join(
        ",".join(repr(v * 1000) if i == 0 else str(int(v)) for i, v in enumerate(row)) + "\n"
        for row in rows))
    (tmp_path / "cols.json").write_text(json.dumps({"time": "ms", "time_scale": 0.001,
                                                    "sensors": names}))
    logs = import_csv_logs(tmp_path / "raw.csv", map=tmp_path / "cols.json", hand="right")
    assert [len(log) for log in logs] == [2, 3]
    np.testing.assert_array_equal(logs[0].raw, [flat, fist])
    np.testing.assert_array_equal(logs[1].raw, [fist, flat, flat])
    np.testing.assert_array_equal(logs[1].times, [0.0, 0.01, 0.02])
    h = logs[1].header
    assert (h["take"], h["takes"], h["kind"], h["version"]) == (2, 2, "glove", 1)
    assert h["source"] == {"format": "csv", "file": "raw.csv"} and h["clock"] == "recording"
    assert h["handedness_source"] == "declared" and h["sensors_given"] == list(SENSOR_NAMES)
    assert h["range_warnings"] == [] and h["rate_hz"] == pytest.approx(100.0)
    with pytest.raises(LogFormatError, match="raw.csv, line 4: time 0.0 s is before"):
        import_csv_logs(tmp_path / "raw.csv", map=tmp_path / "cols.json", split=False)
    with pytest.raises(LogFormatError, match="line 4: column 'ms': time 0.0 s is before"):
        import_csv(tmp_path / "raw.csv", tmp_path / "cols.json")     # as it always did
    assert isinstance(load_csv_columns(tmp_path / "cols.json"), CsvColumns)


@pytest.mark.parametrize("count", [5, 17, 21, 23])
def test_a_glove_map_of_another_count_than_18_or_22_is_refused(tmp_path, count):
    # Issue 20: replay, info and batch read glove logs of 18 or 22 sensors only; a map naming
    # another count made a log that nothing else accepts.
    names = [f"s{k}" for k in range(count)]
    (tmp_path / "raw.csv").write_text(",".join(["t", *names]) + "\n" + "".join(
        ",".join([str(t / 100), *["100"] * count]) + "\n" for t in range(3)))
    (tmp_path / "cols.json").write_text(json.dumps({"time": "t", "sensors": names}))
    with pytest.raises(LogFormatError, match=rf"cols\.json: sensors: the map names {count} sensor "
                       "columns; a CyberGlove log has 18 or 22"):
        import_csv_logs(tmp_path / "raw.csv", map=tmp_path / "cols.json")
    if count > 22:              # the same file through a map of 18 or of 22 of its columns
        for given in (18, 22):
            (tmp_path / "cols.json").write_text(json.dumps({"time": "t",
                                                            "sensors": names[:given]}))
            (log,) = import_csv_logs(tmp_path / "raw.csv", map=tmp_path / "cols.json")
            assert log.raw.shape == (3, given)


def test_csv_column_maps_name_the_file_and_key(tmp_path):
    (tmp_path / "cols.json").write_text(json.dumps({"time": "t", "sensor": ["a"]}))
    with pytest.raises(LogFormatError, match="cols.json: map: unknown keys \\['sensor'\\]"):
        load_csv_columns(tmp_path / "cols.json")
    (tmp_path / "cols.json").write_text(json.dumps({"time": "t", "sensors": ["a"],
                                                    "sensor_scale": 0}))
    with pytest.raises(LogFormatError, match="cols.json: columns.sensor_scale: expected finite "
                       "non-zero"):
        load_csv_columns(tmp_path / "cols.json")
    # Found by fuzzing (tests/fuzz/angles/finding-*): the pose fields were checked only when
    # the CSV was read, a ValueError (or AttributeError) naming no file.
    for fields, reason in (({"quaternion": ["q0", "q1", "q2"]}, "columns.quaternion: expected 4"),
                           ({"quaternion_order": 5},
                            "columns.quaternion_order: expected a permutation of 'wxyz', got 5"),
                           ({"position_scale": "1" + "0" * 400},
                            "columns.position_scale: expected a finite number")):
        text = json.dumps({"time": "t", "sensors": ["a"], **fields}).replace('"1' + "0" * 400
                                                                             + '"', "1" + "0" * 400)
        (tmp_path / "cols.json").write_text(text)
        with pytest.raises(LogFormatError, match=r"cols\.json: " + reason):
            load_csv_columns(tmp_path / "cols.json")
    with pytest.raises(ValueError, match="not both or neither"):
        import_csv_logs(tmp_path / "x.csv")


def test_the_neutral_pose_is_the_flat_hand_and_in_range():
    from handsculpt.joint_ranges import check_ranges

    np.testing.assert_array_equal(NEUTRAL_ANGLES, gesture_angles("flat"))
    assert check_ranges(NEUTRAL_ANGLES[None], margin=0.0) == []
    with pytest.raises(ValueError, match="read-only"):
        NEUTRAL_ANGLES[0] = 1.0
