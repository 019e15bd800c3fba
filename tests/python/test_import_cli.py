"""`handsculpt import` and `handsculpt info` as a user runs them: the real command in a subprocess
on the shared recordings (copies in tests/data/recordings) and on files written here, with the
logs read back from disk."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import handsculpt as hs
from handsculpt import importing
from handsculpt.hand import SENSOR_NAMES, gesture_angles
from handsculpt.joint_layouts import joints_to_grid
from handsculpt.logs import GloveLog, read_log
from recordings import LEAP, WEBXR

PYTHONPATH = str(Path(hs.__file__).parent.parent)


def cli(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=PYTHONPATH)
    return subprocess.run([sys.executable, "-m", "handsculpt", *map(str, args)], env=env,
                          cwd=cwd, capture_output=True, text=True, timeout=120)


def test_every_shared_leap_recording_imports_with_one_command(tmp_path):
    files = sorted(LEAP.glob("*.json.lz"))
    done = cli("import", "leap", *files, "--out", tmp_path / "logs")
    assert done.returncode == 0, done.stderr
    # By name as str sorts it (a Windows path sorts ignoring case).
    written = sorted((tmp_path / "logs").iterdir(), key=lambda p: p.name)
    assert [p.name for p in written] == sorted(f.name.replace(".json.lz", ".hslog.gz")
                                               for f in files)
    for path in written:
        assert f"wrote {path}: " in done.stdout
        log = read_log(path)
        assert log.kind == "joints" and log.layout == "mediapipe21" and log.units == "mm"
        assert log.header["hand_model"] == {"handedness": "right"}
        assert log.header["source"]["format"] == "leap"
        grid = joints_to_grid(log.joints, log.layout)
        lengths = np.linalg.norm(np.diff(grid[:, :, 1:], axis=2), axis=-1).sum(axis=-1)
        # The data README's measured knuckle-to-tip ranges, thumb..little, 1 mm of slack.
        for k, (lo, hi) in enumerate([(92, 96), (84, 89), (88, 93), (84, 89), (66, 69)]):
            assert lo - 1 <= np.median(lengths[:, k]) <= hi + 1
    info = cli("info", "--json", *written)
    assert info.returncode == 0, info.stderr
    described = json.loads(info.stdout)
    assert len(described) == len(written)
    assert all(d["handedness"]["hand"] == "right" for d in described)


def test_the_shared_webxr_poses_import_one_log_per_hand(tmp_path):
    done = cli("import", "webxr", WEBXR / "poses-left.json", WEBXR / "poses-right.json",
               "--out", tmp_path)
    assert done.returncode == 0, done.stderr
    for side in ("left", "right"):
        log = read_log(tmp_path / f"poses-{side}.hslog.gz")
        assert log.header["hand_model"]["handedness"] == side and len(log) == 55
        np.testing.assert_array_equal(log.times, np.arange(55.0))      # one pose a second


def _angles_csv(path: Path) -> np.ndarray:
    """Two trials of a flat-to-fist reach in radians with flexion negative, the clock restarting;
    returns the degrees of index_mcp written."""
    rows, degrees = ["t,IMCP,TRot"], []
    for trial in range(2):
        for k in range(5):
            a = 18.0 * k
            degrees.append(a)
            rows.append(f"{0.02 * k!r},{float(-np.radians(a))!r},{float(np.radians(10.0))!r}")
    path.write_text("\n".join(rows) + "\n")
    return np.array(degrees)


def test_an_angle_csv_with_a_restarting_clock_becomes_takes(tmp_path):
    degrees = _angles_csv(tmp_path / "reach.csv")
    angle_map = tmp_path / "map.json"
    angle_map.write_text(json.dumps({"time": "t", "units": "rad",
                                     "sensors": {"index_mcp": "-IMCP", "thumb_rotation": "TRot"}}))
    done = cli("import", "angles", tmp_path / "reach.csv", "--map", angle_map, "--out",
               tmp_path / "out")
    assert done.returncode == 0, done.stderr
    takes = [read_log(tmp_path / "out" / f"reach.take{k}.hslog.gz") for k in (1, 2)]
    np.testing.assert_allclose(np.concatenate([t.angles[:, SENSOR_NAMES.index("index_mcp")]
                                               for t in takes]), degrees, atol=1e-12)
    assert takes[1].header["take"] == 2 and takes[1].header["takes"] == 2
    assert takes[0].header["sensors_given"] == ["thumb_rotation", "index_mcp"]
    np.testing.assert_array_equal(takes[0].angles[:, SENSOR_NAMES.index("ring_pip")],
                                  gesture_angles("flat")[SENSOR_NAMES.index("ring_pip")])
    refused = cli("import", "angles", tmp_path / "reach.csv", "--map", angle_map, "--out",
                  tmp_path / "again", "--no-split")
    assert refused.returncode == 1
    assert "reach.csv, line 7" in refused.stderr and not (tmp_path / "again").exists()


def test_nothing_is_overwritten_and_options_that_do_not_apply_are_named(tmp_path):
    leap = LEAP / "wave.json.lz"
    assert cli("import", "leap", leap, "--out", tmp_path).returncode == 0
    before = (tmp_path / "wave.hslog.gz").read_bytes()
    again = cli("import", "leap", leap, "--out", tmp_path)
    assert again.returncode == 1 and "give --overwrite" in again.stderr
    assert (tmp_path / "wave.hslog.gz").read_bytes() == before
    assert cli("import", "leap", leap, "--out", tmp_path, "--overwrite").returncode == 0
    wrong = cli("import", "leap", leap, "--out", tmp_path, "--image-size", "640x480")
    assert wrong.returncode == 2 and "--image-size does not apply to format leap" in wrong.stderr
    bad = cli("import", "mediapipe", leap, "--out", tmp_path, "--image-size", "640")
    assert bad.returncode == 2 and "expected WIDTHxHEIGHT" in bad.stderr


def test_a_file_that_fails_is_named_and_the_others_are_still_written(tmp_path):
    broken = tmp_path / "broken.json"
    broken.write_text('{"frames": [{"joints": [[0, 0]]}]}')
    done = cli("import", "webxr", broken, WEBXR / "poses-left.json", "--out", tmp_path / "o")
    assert done.returncode == 1
    assert "broken.json" in done.stderr
    assert (tmp_path / "o" / "poses-left.hslog.gz").exists()
    assert not any(p.name.startswith("broken") for p in (tmp_path / "o").iterdir())


def test_two_inputs_that_would_write_one_name_are_refused_before_writing(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for d in ("a", "b"):
        (tmp_path / d / "wave.json.lz").write_bytes((LEAP / "wave.json.lz").read_bytes())
    done = cli("import", "leap", tmp_path / "a" / "wave.json.lz", tmp_path / "b" / "wave.json.lz",
               "--out", tmp_path / "out")
    assert done.returncode == 1 and "would both write" in done.stderr
    assert not (tmp_path / "out").exists()


def _log(hand=None, take=1, takes=1, kind="joints", station=None):
    header = {"kind": kind, "take": take, "takes": takes}
    if hand:
        header["hand_model"] = {"handedness": hand}
    if station:
        header["station"] = station
    return GloveLog(header=header, times=np.zeros(1))


def test_file_names_per_hand_station_and_take():
    names = importing.output_names
    assert names("s/rec.json.lz", [_log("right")]) == ["rec.hslog.gz"]
    assert names("rec.json", [_log("left"), _log("right", 1, 2), _log("right", 2, 2)]) == \
        ["rec.left.hslog.gz", "rec.right.take1.hslog.gz", "rec.right.take2.hslog.gz"]
    assert names("cap.raw", [_log(kind="tracker", station=1), _log(kind="tracker", station=3)]) \
        == ["cap.station1.hslog.gz", "cap.station3.hslog.gz"]
    assert names("trials.csv", [_log(None, 1, 2), _log(None, 2, 2)]) == \
        ["trials.take1.hslog.gz", "trials.take2.hslog.gz"]
    with pytest.raises(ValueError, match="would share file names"):
        names("rec.json", [_log("right"), _log("right")])


def test_a_fastrak_capture_of_two_stations_imports_as_one_tracker_log_each(tmp_path):
    from handsculpt.emulate.fastrak import encode_record
    from handsculpt.rotations import euler_zyx_to_quaternion

    data = bytearray()
    for k in range(30):
        for station in (1, 2):
            angles = (10.0 * station, 0.0, 0.0)
            record, _ = encode_record(station, (2, 11, 1), (1.0 * k, 2.0 * station, -3.0),
                                      angles, euler_zyx_to_quaternion(*angles), binary=True)
            data += record
    capture = tmp_path / "session.raw"
    capture.write_bytes(bytes(data[5:]))          # saved from mid-record, as `cat` saves it
    done = cli("import", "fastrak", capture, "--out", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    for station in (1, 2):
        log = read_log(tmp_path / "out" / f"session.station{station}.hslog.gz")
        assert log.kind == "tracker" and log.header["station"] == station
        assert log.header["clock"] == "assumed" and log.header["rate_hz"] == 60.0
        first = 1 if station == 1 else 0                  # station 1's first record was cut
        np.testing.assert_array_equal(log.position[:, 0], np.arange(first, 30, dtype=float))
        half = np.radians(5.0 * station)
        np.testing.assert_allclose(log.orientation, [[np.cos(half), 0, 0, np.sin(half)]] *
                                   len(log), atol=1e-6)
    info = cli("info", tmp_path / "out" / "session.station2.hslog.gz")
    assert info.returncode == 0, info.stderr
    assert "tracker" in info.stdout
    forced = cli("import", "fastrak", capture, "--out", tmp_path / "o2", "--items", "2,4,1",
                 "--binary")
    assert forced.returncode == 1 and "session.raw" in forced.stderr
