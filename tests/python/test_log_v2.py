"""HSLOG version 2 on real files: angles and tracker logs written and read back bit for bit, the
version each kind is written with, version 1 files (written by HandSculpt before version 2) read
as before, and damage (angles past the limit, a tracker line without its pose, a bad header)
refused with the file, the line and the field."""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest
from handsculpt.devices.base import TrackerSample
from handsculpt.hand import NEUTRAL_ANGLES, SENSOR_NAMES, gesture_angles
from handsculpt.logs import (
    MAGIC,
    MAX_ANGLE,
    GloveLog,
    LogFormatError,
    LogWriter,
    read_log,
    write_log,
)

# Written by the HandSculpt of main before version 2 (LogWriter, then copied here verbatim).
V1_GLOVE = (
    '#handsculpt-log {"format":"HSLOG","version":1,"kind":"glove","device":"test","sensors":4,'
    '"units":"cm","rate_hz":100.0,"clock":"monotonic","created":"2026-12-15T06:50:06Z",'
    '"calibration":{},"hand_model":{}}\n'
    "0.0 00017fff\n"
    "0.01 0a141e28 1.5 -2.25 3.0 1.0 0.0 0.0 0.0\n"
    "0.1 fffefdfc\n")
V1_JOINTS = (
    '#handsculpt-log {"format":"HSLOG","version":1,"kind":"joints","device":null,"joints":2,'
    '"layout":null,"units":"mm","rate_hz":null,"clock":"monotonic",'
    '"created":"2026-12-15T06:50:06Z","calibration":{},"hand_model":{}}\n'
    "1.0 0.1 0.2 0.3 -1e-07 5.5 100000000000.0\n"
    "1.5 0.3333333333333333 0.6666666666666666 1.0 0.0 0.0 0.0 0.0 0.0 0.0 0.5 0.5 0.5 0.5\n")


def header_of(path) -> dict:
    data = path.read_bytes()
    if data[:2] == b"\x1f\x8b":
        data = gzip.decompress(data)
    return json.loads(data.split(b"\n", 1)[0][len(MAGIC) + 1:])


def awkward_angles(rng, n):
    """Angles whose shortest repr is long (random doubles), with exact small values mixed in."""
    angles = rng.uniform(-180.0, 180.0, (n, 22))
    angles[0] = NEUTRAL_ANGLES
    angles[1, :4] = [0.1, -0.0, 1e-300, MAX_ANGLE]
    return angles


@pytest.mark.parametrize("name", ["angles.hslog", "angles.hslog.gz"])
def test_angles_log_round_trip_is_bit_for_bit(tmp_path, rng, name):
    path = tmp_path / name
    n = 50
    times = np.cumsum(rng.uniform(0.001, 0.05, n))
    angles = awkward_angles(rng, n)
    position = rng.normal(0, 30, (n, 3))
    orientation = rng.normal(size=(n, 4))
    given = ["index_mcp", "thumb_rotation"]              # any order in; sensor order out
    with LogWriter(path, kind="angles", sensors_given=given, units="mm", rate_hz=100.0) as w:
        for i in range(n):
            pose = (position[i], orientation[i]) if i % 3 else (None, None)
            w.write_angles(times[i], angles[i], *pose)
    log = read_log(path)
    assert log.kind == "angles" and log.raw is None and log.joints is None
    assert log.angles.dtype == np.float64 and log.angles.tobytes() == angles.tobytes()
    assert log.times.tobytes() == times.tobytes()
    with_pose = np.arange(n) % 3 != 0
    np.testing.assert_array_equal(log.has_pose, with_pose)
    assert log.position[with_pose].tobytes() == position[with_pose].tobytes()
    assert log.orientation[with_pose].tobytes() == orientation[with_pose].tobytes()
    assert np.isnan(log.position[~with_pose]).all()
    header = header_of(path)
    assert header["version"] == 2 and header["sensors"] == 22
    assert header["sensors_given"] == ["thumb_rotation", "index_mcp"]


def test_tracker_log_round_trip_is_bit_for_bit(tmp_path, rng):
    path = tmp_path / "wrist.hslog.gz"
    n = 40
    times = np.cumsum(rng.uniform(0.001, 0.02, n))
    position = rng.normal(0, 100, (n, 3))
    orientation = rng.normal(size=(n, 4))
    with LogWriter(path, kind="tracker", station=2, units="in") as w:
        for i in range(n):
            w.write_pose(times[i], position[i], orientation[i])
    log = read_log(path)
    assert log.kind == "tracker" and log.header["station"] == 2 and log.header["version"] == 2
    assert log.angles is None and log.raw is None and log.joints is None
    assert log.has_pose.all() and len(log) == n
    assert log.times.tobytes() == times.tobytes()
    assert log.position.tobytes() == position.tobytes()
    assert log.orientation.tobytes() == orientation.tobytes()


def test_tracker_samples_are_converted_to_the_logs_units(tmp_path):
    path = tmp_path / "wrist.hslog"
    with LogWriter(path, kind="tracker", units="cm") as w:
        w.write_sample(TrackerSample(time=1.0, station=1, position=(1.0, 2.0, -3.0),
                                     orientation=(1.0, 0.0, 0.0, 0.0), units="in"))
    log = read_log(path)
    np.testing.assert_array_equal(log.position, [[2.54, 5.08, -7.62]])
    assert log.header["station"] is None


def test_write_log_of_every_kind_reads_back_the_same(tmp_path, rng):
    n = 12
    times = np.linspace(0.0, 1.1, n)
    has_pose = np.arange(n) % 2 == 0
    position = np.where(has_pose[:, None], rng.normal(size=(n, 3)), np.nan)
    orientation = np.where(has_pose[:, None], rng.normal(size=(n, 4)), np.nan)
    extra = {"source": {"format": "angles", "file": "x.csv"}, "take": 2, "takes": 3,
             "range_warnings": [{"joint": "thumb_rotation", "count": 1}]}
    logs = {
        "glove": GloveLog(header={"kind": "glove", **extra}, times=times,
                          raw=rng.integers(0, 256, (n, 22), dtype=np.uint8)),
        "joints": GloveLog(header={"kind": "joints", "layout": "grid5x5", **extra}, times=times,
                           joints=rng.normal(size=(n, 25, 3))),
        "angles": GloveLog(header={"kind": "angles", "sensors_given": ["wrist_yaw"], **extra},
                           times=times, angles=awkward_angles(rng, n)),
    }
    for log in logs.values():
        log.position, log.orientation, log.has_pose = position, orientation, has_pose
    logs["tracker"] = GloveLog(header={"kind": "tracker", "station": 1, **extra}, times=times,
                               position=rng.normal(size=(n, 3)),
                               orientation=rng.normal(size=(n, 4)),
                               has_pose=np.ones(n, dtype=bool))
    for kind, log in logs.items():
        path = tmp_path / f"{kind}.hslog.gz"
        write_log(log, path)
        back = read_log(path)
        assert back.kind == kind
        assert back.header["version"] == (2 if kind in ("angles", "tracker") else 1)
        for key, value in extra.items():
            assert back.header[key] == value
        for field in ("times", "raw", "joints", "angles", "position", "orientation", "has_pose"):
            ours, theirs = getattr(log, field), getattr(back, field)
            if kind == "tracker" or field not in ("position", "orientation"):
                assert (ours is None) == (theirs is None), (kind, field)
                if ours is not None:
                    assert ours.tobytes() == theirs.tobytes(), (kind, field)
            else:
                assert theirs[has_pose].tobytes() == ours[has_pose].tobytes()
    assert read_log(tmp_path / "angles.hslog.gz").header["sensors_given"] == ["wrist_yaw"]


@pytest.mark.parametrize("text, kind", [(V1_GLOVE, "glove"), (V1_JOINTS, "joints")])
def test_version_1_files_read_as_before(tmp_path, text, kind):
    path = tmp_path / "old.hslog"
    path.write_text(text)
    log = read_log(path)
    assert log.kind == kind and log.header["version"] == 1 and log.angles is None
    if kind == "glove":
        np.testing.assert_array_equal(log.raw, [[0, 1, 127, 255], [10, 20, 30, 40],
                                                [255, 254, 253, 252]])
        np.testing.assert_array_equal(log.has_pose, [False, True, False])
        np.testing.assert_array_equal(log.position[1], [1.5, -2.25, 3.0])
    else:
        assert log.joints[0, 1, 2] == 1e11 and log.joints[1, 0, 0] == 1 / 3
        np.testing.assert_array_equal(log.orientation[1], [0.5, 0.5, 0.5, 0.5])


def test_glove_and_joints_logs_are_still_written_as_version_1(tmp_path, rng):
    """What today's writer writes for a glove log is what the writer before version 2 wrote,
    byte for byte but the time it was created, so an older HandSculpt reads it."""
    path = tmp_path / "new.hslog"
    with LogWriter(path, sensors=4, device="test", rate_hz=100.0) as w:
        w.write(0.0, [0, 1, 127, 255])
        w.write(0.01, [10, 20, 30, 40], [1.5, -2.25, 3.0], [1.0, 0.0, 0.0, 0.0])
        w.write(0.1, [255, 254, 253, 252])
    created = header_of(path)["created"]
    assert path.read_text() == V1_GLOVE.replace("2026-12-15T06:50:06Z", created)


def test_the_writer_refuses_what_the_reader_would(tmp_path):
    with LogWriter(tmp_path / "a.hslog", kind="angles") as w:
        with pytest.raises(ValueError, match="shape \\(22,\\)"):
            w.write_angles(0.0, np.zeros(18))
        with pytest.raises(ValueError, match="finite"):
            w.write_angles(0.0, np.full(22, np.nan))
        with pytest.raises(ValueError, match="beyond"):
            w.write_angles(0.0, np.full(22, 2 * MAX_ANGLE))
        with pytest.raises(ValueError, match="write: this is an angles log; use write_angles"):
            w.write(0.0, np.zeros(22))
    with LogWriter(tmp_path / "t.hslog", kind="tracker") as w:
        with pytest.raises(ValueError, match="needs both position and orientation"):
            w.write_pose(0.0, [0, 0, 0], None)
        with pytest.raises(ValueError, match="write_angles: this is a tracker log; use write_pose"):
            w.write_angles(0.0, gesture_angles("fist"))
    with pytest.raises(ValueError, match="sensors_given: unknown names \\['pinky'\\]"):
        LogWriter(tmp_path / "b.hslog", kind="angles", sensors_given=["pinky"])
    with pytest.raises(ValueError, match="station"):
        LogWriter(tmp_path / "c.hslog", kind="tracker", station="1")


def angles_file(path, lines: list[str], header: dict | None = None):
    head = {"format": "HSLOG", "version": 2, "kind": "angles", "sensors": 22, **(header or {})}
    path.write_text(MAGIC + " " + json.dumps(head) + "\n" + "".join(f"{line}\n" for line in lines))
    return path


def angle_line(t: float, angles=NEUTRAL_ANGLES, pose: str = "") -> str:
    return f"{t!r} " + " ".join(map(repr, map(float, angles))) + (f" {pose}" if pose else "")


@pytest.mark.parametrize("bad, reason", [
    (angle_line(0.2, np.r_[NEUTRAL_ANGLES[:5], 10001.0, NEUTRAL_ANGLES[6:]]),
     "angle 5 \\(index_pip\\): 10001.0 is beyond ±10000"),
    (angle_line(0.2, np.r_[NEUTRAL_ANGLES[:21], np.nan]),
     "angle 21 \\(wrist_yaw\\): expected a finite number"),
    (angle_line(0.2, NEUTRAL_ANGLES[:21]), "expected 23 fields \\(time, 22 angles\\) or 30"),
    (angle_line(0.2, pose="0 0 0 0 0 0 0"), "orientation: quaternion has zero length"),
    (angle_line(0.05), "time: 0.05 is before the previous sample's 0.1"),
])
def test_damaged_angles_lines_name_file_line_and_field(tmp_path, bad, reason):
    path = angles_file(tmp_path / "a.hslog", [angle_line(0.0), angle_line(0.1), bad,
                                              angle_line(0.3)])
    with pytest.raises(LogFormatError, match=reason) as info:
        read_log(path)
    assert info.value.line == 4 and str(path) in str(info.value)
    log = read_log(path, on_error="skip")
    assert log.skipped == 1 and len(log) == 3 and log.angles.shape == (3, 22)


def test_tracker_lines_need_their_pose(tmp_path):
    path = tmp_path / "t.hslog"
    head = {"format": "HSLOG", "version": 2, "kind": "tracker", "station": 0}
    path.write_text(MAGIC + " " + json.dumps(head) + "\n0.0 1 2 3 1 0 0 0\n0.1\n"
                    "0.2 1 2 3 1 0 0 0 9\n")
    with pytest.raises(LogFormatError, match="line 3: expected 8 fields \\(time, x y z qw qx qy "
                       "qz\\), got 1"):
        read_log(path)
    log = read_log(path, on_error="skip")
    assert [line for line, _ in log.skipped_lines] == [3, 4] and len(log) == 1


@pytest.mark.parametrize("header, reason", [
    ({"sensors": 18}, "sensors: expected 22 for an angles log, got 18"),
    ({"sensors_given": ["thumb_rotation", "pinky"]}, "sensors_given: expected a list of names"),
    ({"sensors_given": "thumb_rotation"}, "sensors_given: expected a list"),
    ({"kind": "tracker", "station": 1.5}, "station: expected an integer or null"),
    ({"version": 1}, "kind: expected one of \\('glove', 'joints'\\) \\(version 1\\)"),
    ({"version": True}, "version True not supported"),
])
def test_bad_version_2_headers_are_refused(tmp_path, header, reason):
    path = angles_file(tmp_path / "a.hslog", [angle_line(0.0)], header)
    with pytest.raises(LogFormatError, match=reason) as info:
        read_log(path)
    assert info.value.line == 1


def test_sensor_names_are_the_hand_models():
    # The angles line is in this order; a change here is a change of the file format.
    assert len(SENSOR_NAMES) == 22 and SENSOR_NAMES[0] == "thumb_rotation"
    assert SENSOR_NAMES[21] == "wrist_yaw"
