"""`handsculpt info` (handsculpt.loginfo): what a log holds, on logs built here, on logs written to
disk and on the shared WebXR recordings.

Oracles: the hand model's bone lengths (Buryanov & Kotiuk, hand.BONES_MM: a hand's
knuckle-to-tip lengths do not depend on its pose), the angles a test puts in, a clock restart
put in on purpose, and the lengths the data's README measured.
"""

from __future__ import annotations

import argparse
import gzip
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from handsculpt import loginfo
from handsculpt.hand import GESTURES, Calibration, HandModel
from handsculpt.logs import GloveLog, LogWriter
from recordings import RECORDINGS

# The recordings of real hands made by others (tests/data/recordings: the shared data's copies).
SHARED_DATA = RECORDINGS
# Knuckle (grid column 1) to tip per finger of the average adult hand, from the bone table:
# the thumb's column 1 is its CMC joint (so its metacarpal counts), the fingers' the MCP; 5 mm
# of fingertip tissue each.
KNOWN_MM = {"thumb": 46.22 + 31.57 + 21.67 + 5.0, "index": 39.78 + 22.38 + 15.82 + 5.0,
            "middle": 44.63 + 26.33 + 17.40 + 5.0, "ring": 41.37 + 25.65 + 17.30 + 5.0,
            "little": 32.57 + 18.11 + 15.96 + 5.0}


def lengths(info: dict) -> dict[str, float]:
    return {finger: f["mm"] for finger, f in info["hand_size"]["fingers"].items()}


def glove_file(path: Path, *, size: float = 1.0, rate_hz: float = 100.0) -> Path:
    calibration = Calibration.default(22)
    poses = np.stack([GESTURES[name] for name in ("flat", "cup", "grasp", "fist", "point")])
    raw = calibration.raw(poses)
    with LogWriter(path, sensors=22, rate_hz=rate_hz, units="cm",
                   calibration=calibration.to_dict(),
                   hand_model=HandModel(size=size).to_dict()) as writer:
        for i, sample in enumerate(raw):
            writer.write(5.0 + i / rate_hz, sample, [1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0])
    return path


def mediapipe(grids: np.ndarray) -> np.ndarray:
    """MediaPipe joints of hand-model grids: the wrist (the origin), then each row's columns
    1-4."""
    n = len(grids)
    return np.concatenate([np.zeros((n, 1, 3)), grids[:, :, 1:].reshape(n, 20, 3)], axis=1)


def joints_file(path: Path, joints: np.ndarray, times, units: str = "mm") -> Path:
    with LogWriter(path, kind="joints", layout="mediapipe21", units=units, rate_hz=30.0,
                   hand_model={"handedness": "left"}) as writer:
        for t, sample in zip(times, joints):
            writer.write_joints(t, sample)
    return path


def angles_log(angles: np.ndarray, times, **header) -> GloveLog:
    return GloveLog(header={"version": 2, "kind": "angles", "sensors": 22, "units": "cm",
                            **header},
                    times=np.asarray(times, dtype=np.float64), angles=np.asarray(angles, float))


# --- the known hand ---------------------------------------------------------------------------


def test_a_glove_log_on_disk_shows_the_known_hand(tmp_path):
    info = loginfo.describe(glove_file(tmp_path / "glove.hslog.gz"))
    assert info["kind"] == "glove" and info["units"] == "cm" and info["samples"] == 5
    assert lengths(info) == pytest.approx(KNOWN_MM, abs=1e-9)
    assert info["hand_size"]["size"] == pytest.approx(1.0, abs=1e-12)
    assert info["hand_size"]["all_in_adult_range"]
    assert info["duration_s"] == pytest.approx(0.04, abs=1e-12)
    assert info["rate_hz"] == {"nominal": 100.0, "measured_median": pytest.approx(100.0)}
    assert info["handedness"] == {"hand": "right", "source": "header"}
    assert info["poses"] == 5 and len(info["sensors_given"]) == 22
    assert info["range_check"]["violations"] == []
    assert info["range_check"]["source"] == "the raw values through the calibration"


def test_a_smaller_hand_scales_every_finger(tmp_path):
    info = loginfo.describe(glove_file(tmp_path / "small.hslog", size=0.8))
    want = {finger: 0.8 * mm for finger, mm in KNOWN_MM.items()}
    assert lengths(info) == pytest.approx(want, abs=1e-9)
    assert info["hand_size"]["size"] == pytest.approx(0.8, abs=1e-12)


def test_the_adult_ranges_hold_the_average_hand_and_the_recorded_ones():
    for finger, (lo, hi) in loginfo.ADULT_RANGE.items():
        assert lo < KNOWN_MM[finger] < hi
    # The shared recordings' README: Leap 92-96 (thumb), 84-89, 88-93, 84-89, 66-69 mm.
    for finger, (lo, hi) in zip(loginfo.ADULT_RANGE, [(92, 96), (84, 89), (88, 93), (84, 89),
                                                     (66, 69)]):
        assert loginfo.ADULT_RANGE[finger][0] <= lo and hi <= loginfo.ADULT_RANGE[finger][1]


def test_a_joints_log_in_centimetres_declared_as_mm_is_out_of_range(tmp_path):
    grids = HandModel().grid(np.stack([GESTURES["flat"], GESTURES["grasp"]]))
    path = joints_file(tmp_path / "cm.hslog", mediapipe(grids) / 10.0, [0.0, 0.1])
    info = loginfo.describe(path)
    assert not info["hand_size"]["all_in_adult_range"]
    assert lengths(info) == pytest.approx({f: mm / 10 for f, mm in KNOWN_MM.items()}, abs=1e-9)
    text = loginfo.format_description(info)
    assert "NOT every finger in the adult range" in text and "(adult 62-104)" in text


# --- range checks -----------------------------------------------------------------------------


def test_an_angle_log_reports_the_issue_s_thumb_and_only_the_given_sensors():
    angles = np.tile(GESTURES["grasp"], (6, 1))
    angles[3:, 0] = 134.0          # thumb rotation 134° against 0-60° (the issue's case)
    angles[1, 4] = -70.0           # index MCP: given, far outside
    angles[:, 5] = 500.0           # index PIP: not given (neutral in a real log), not checked
    log = angles_log(angles, np.arange(6) / 33.0, sensors_given=["thumb_rotation", "index_mcp"],
                     hand_model={"handedness": "left"}, handedness_source="declared")
    info = loginfo.describe(log)
    found = {v["joint"]: v for v in info["range_check"]["violations"]}
    assert set(found) == {"thumb_rotation", "index_mcp"}
    assert (found["thumb_rotation"]["count"], found["thumb_rotation"]["first_frame"]) == (3, 3)
    assert found["thumb_rotation"]["high"] == 134.0
    assert (found["index_mcp"]["count"], found["index_mcp"]["first_frame"]) == (1, 1)
    assert info["handedness"] == {"hand": "left", "source": "declared"}
    assert info["sensors_given"] == ["thumb_rotation", "index_mcp"]
    assert lengths(info) == pytest.approx(KNOWN_MM, abs=1e-9)
    text = loginfo.format_description(info)
    assert "2 joints outside" in text
    assert "thumb_rotation: 3 frame(s) outside 0..60°, first at frame 3" in text
    assert "2 of 22 given: thumb_rotation, index_mcp" in text


def test_grid_flexion_reads_the_model_s_angles_back():
    # PIP, DIP and the thumb's MCP and IP bend in one plane: the grid gives them exactly.
    poses = np.stack([GESTURES[name] for name in ("flat", "cup", "grasp", "fist", "point")])
    angles, names = loginfo.grid_flexion(HandModel("left").grid(poses))
    exact = [k for k, name in enumerate(loginfo.SENSOR_NAMES)
             if name in names and not name.endswith("_mcp") or name == "thumb_mcp"]
    np.testing.assert_allclose(angles[:, exact], poses[:, exact], rtol=0, atol=1e-9)
    # A finger's MCP also holds its spread and the wrist -> knuckle line: within 17°.
    mcp = [4, 7, 11, 15]
    assert np.abs(angles[:, mcp] - poses[:, mcp]).max() < 17.0
    assert "thumb_rotation" not in names and len(names) == 14


def test_a_joints_log_on_disk_reports_an_impossible_curl(tmp_path):
    poses = np.tile(GESTURES["grasp"], (5, 1))
    poses[2:, 8] = 150.0            # middle PIP 150° (0-100 + 20 margin)
    grids = HandModel().grid(poses)
    info = loginfo.describe(joints_file(tmp_path / "j.hslog.gz", mediapipe(grids),
                                        np.arange(5) / 30.0))
    found = info["range_check"]["violations"]
    assert [(v["joint"], v["count"], v["first_frame"]) for v in found] == [("middle_pip", 3, 2)]
    assert found[0]["high"] == pytest.approx(150.0, abs=1e-9)
    assert info["handedness"]["hand"] == "left" and info["layout"] == "mediapipe21"
    assert lengths(info) == pytest.approx(KNOWN_MM, abs=1e-9)


# --- takes, rates, other kinds ----------------------------------------------------------------


def test_takes_and_a_clock_restart_in_a_log_read_whole():
    times = [10.0, 10.02, 10.04, 0.0, 0.02, 0.04, 0.06]
    log = angles_log(np.tile(GESTURES["flat"], (7, 1)), times, take=2, takes=3, rate_hz=50.0)
    info = loginfo.describe(log)
    assert info["takes"] == {"take": 2, "of": 3, "clock_restarts": 1}
    assert info["duration_s"] == pytest.approx(0.04 + 0.06, abs=1e-12)
    assert info["rate_hz"]["measured_median"] == pytest.approx(50.0)
    assert "take 2 of 3; 1 clock restart in the times" in loginfo.format_description(info)


def test_the_measured_rate_is_the_median_interval(rng):
    times = np.cumsum(np.where(rng.random(200) < 0.1, 0.05, 0.009))   # 111 Hz with dropouts
    info = loginfo.describe(angles_log(np.zeros((200, 22)), times))
    assert info["rate_hz"] == {"nominal": None, "measured_median": pytest.approx(1 / 0.009)}


def test_a_tracker_log_has_poses_and_no_hand():
    log = GloveLog(header={"version": 2, "kind": "tracker", "station": 2, "units": "in"},
                   times=np.array([0.0, 1 / 120]), position=np.zeros((2, 3)),
                   orientation=np.tile([1.0, 0, 0, 0], (2, 1)), has_pose=np.ones(2, bool))
    info = loginfo.describe(log)
    assert info["poses"] == 2 and info["hand_size"] is None and info["range_check"] is None
    text = loginfo.format_description(info)
    assert "hand size  none" in text and "ranges     not checked" in text


def test_an_empty_log_is_described(tmp_path):
    path = tmp_path / "empty.hslog"
    LogWriter(path).close()
    info = loginfo.describe(path)
    assert info["samples"] == 0 and info["duration_s"] == 0.0 and info["hand_size"] is None
    assert "0 over 0 s" in loginfo.format_description(info)


def test_header_fields_of_the_wrong_type_are_noted_not_fatal():
    log = angles_log(np.zeros((3, 22)), [0.0, 0.1, 0.2], rate_hz="fast", take=0, takes=True,
                     sensors_given=["index_mcp", "elbow"])
    info = loginfo.describe(log)
    assert info["rate_hz"]["nominal"] is None and info["takes"]["take"] is None
    assert info["sensors_given"] is None and len(info["notes"]) == 4
    assert info["notes"][0] == "header: rate_hz: expected a positive number or null, got 'fast'"
    assert info["notes"][3].startswith("header: sensors_given: expected a list of hand.SENSOR")
    assert "  note       header: takes: expected a positive integer or null, got True" in \
        loginfo.format_description(info)
    assert info["range_check"]["joints"] == list(loginfo.SENSOR_NAMES)


def test_joints_of_no_layout_have_no_grid():
    log = GloveLog(header={"version": 1, "kind": "joints", "joints": 4, "layout": None,
                           "units": "mm"}, times=np.array([0.0, 1.0]), joints=np.zeros((2, 4, 3)))
    info = loginfo.describe(log)
    assert info["hand_size"] is None and info["range_check"] is None
    assert info["layout"] is None and info["sensors_given"] is None


# --- the shared recordings --------------------------------------------------------------------


def webxr_log(side: str, step_s: float = 0.5) -> GloveLog:
    """The shared WebXR poses of one hand as an openxr26 joints log, a pose every step_s.
    WebXR's 25 joints are OpenXR's 26 without the palm (which the grid does not use): one is put
    in, half way from the wrist to the middle metacarpal."""
    path = SHARED_DATA / "webxr-poses" / f"poses-{side}.json"
    poses = json.loads(path.read_text(encoding="utf-8"))
    joints = np.array([pose["jointPositions"] for pose in poses], dtype=np.float64)
    palm = (joints[:, :1] + joints[:, 11:12]) / 2
    return GloveLog(header={"version": 1, "kind": "joints", "joints": 26, "layout": "openxr26",
                            "units": "mm", "hand_model": {"handedness": side}},
                    times=np.arange(len(joints)) * step_s,
                    joints=np.concatenate([palm, joints], axis=1), path=str(path))


@pytest.mark.parametrize("side", ["left", "right"])
def test_the_webxr_recordings_show_a_real_hand(side):
    info = loginfo.describe(webxr_log(side))
    # The README's measurement: 91, 85, 95, 90, 73 mm.
    assert lengths(info) == pytest.approx(dict(zip(KNOWN_MM, (91, 85, 95, 90, 73))), abs=1.0)
    assert info["hand_size"]["all_in_adult_range"]
    assert info["range_check"]["violations"] == []
    assert info["handedness"] == {"hand": side, "source": "header"}
    assert info["samples"] == 55 and info["duration_s"] == 27.0


# --- the command ------------------------------------------------------------------------------


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="handsculpt info")
    loginfo.add_arguments(parser)
    return loginfo.run_from_args(parser.parse_args(argv))


def test_the_command_prints_each_log(tmp_path, capsys):
    glove = glove_file(tmp_path / "glove.hslog.gz")
    assert run([str(glove)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == str(glove)
    assert "  kind       glove, units cm" in out
    assert "5 over 0.04 s at 100 Hz (median interval; nominal 100 Hz)" in out
    assert "thumb 104.5, index 83.0, middle 93.4, ring 89.3, little 71.6 mm" in out
    assert "1 x the average adult; every finger in the adult range" in out


def test_the_command_s_json_is_describe_s(tmp_path, capsys):
    glove = glove_file(tmp_path / "glove.hslog")
    joints = joints_file(tmp_path / "joints.hslog", mediapipe(HandModel().grid(
        np.stack([GESTURES["flat"], GESTURES["fist"]]))), [0.0, 0.5])
    assert run(["--json", str(glove), str(joints)]) == 0
    printed = json.loads(capsys.readouterr().out)
    want = [loginfo.describe(glove), loginfo.describe(joints)]
    assert [{k: v for k, v in p.items() if k != "warnings"} for p in printed] == \
        json.loads(json.dumps(want))
    assert [p["warnings"] for p in printed] == [[], []]


def test_the_command_names_bad_files_and_describes_the_rest(tmp_path, capsys):
    good = glove_file(tmp_path / "good.hslog")
    bad = tmp_path / "bad.hslog"
    bad.write_text(good.read_text(encoding="utf-8").replace("\n5.02 ", "\nfive ", 1),
                   encoding="utf-8")
    missing = tmp_path / "missing.hslog"
    assert run([str(missing), str(bad), str(good)]) == 1
    captured = capsys.readouterr()
    assert f"handsculpt info: {missing}: No such file or directory" in captured.err
    assert f"handsculpt info: {bad}, line 4: " in captured.err
    assert captured.out.splitlines()[0] == str(good)


def test_a_calibration_that_does_not_fit_is_named(tmp_path, capsys):
    path = tmp_path / "mismatch.hslog"
    with LogWriter(path, sensors=22, calibration=Calibration.default(18).to_dict()) as writer:
        writer.write(0.0, np.full(22, 100, np.uint8))
    with pytest.raises(ValueError, match="mismatch.hslog: calibration: has 18 sensors"):
        loginfo.describe(path)
    assert run([str(path)]) == 1
    assert capsys.readouterr().err == \
        f"handsculpt info: {path}: calibration: has 18 sensors, the log 22\n"


def test_the_command_reports_a_cut_off_file(tmp_path, capsys):
    path = glove_file(tmp_path / "cut.hslog.gz")
    data = gzip.decompress(path.read_bytes())
    path.write_bytes(gzip.compress(data[:-7]))        # the last line loses its end
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert run([str(path)]) == 0
    out = capsys.readouterr().out
    assert "the file is cut off" in out and "  warning    " in out
