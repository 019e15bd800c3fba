"""WebXR / OpenXR hand-joint import: the two shared Quest pose files as they are, and synthetic
recordings of the hand model with known answers."""

import json
import warnings

import numpy as np
import pytest
from handsculpt.joint_layouts import joints_to_grid
from handsculpt.logs import LogFormatError
from handsculpt.logs.importers.handedness_check import HandednessWarning
from handsculpt.logs.importers.webxr import POSE_RATE_HZ, import_openxr, import_webxr, webxr_to_openxr
from joint_hands import joints21, model_grid, rotation, webxr25
from recordings import WEBXR

DATA = WEBXR
# Knuckle-to-tip lengths measured on the shared files (data README), thumb..little, mm.
LENGTHS = (91, 85, 95, 90, 73)


@pytest.mark.parametrize("side", ["left", "right"])
def test_shared_pose_files_give_one_sample_per_pose_in_takes_where_time_steps_back(side):
    path = DATA / f"poses-{side}.json"
    poses = json.loads(path.read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # the labels agree with the joints' chirality
        logs = import_webxr(path, times="recorded")
    times = np.array([p["time"] for p in poses]) / 1000.0
    steps_back = int((np.diff(times) < 0).sum())
    assert len(logs) == steps_back + 1 and steps_back > 0
    assert [log.header["take"] for log in logs] == list(range(1, len(logs) + 1))
    np.testing.assert_array_equal(np.concatenate([log.times for log in logs]), times)
    joints = np.concatenate([log.joints for log in logs])
    assert joints.shape == (55, 26, 3)
    for log in logs:
        head = log.header
        assert head["hand_model"] == {"handedness": side} and head["handedness_source"] == "data"
        assert head["layout"] == "openxr26" and head["units"] == "mm"
        assert head["source"] == {"format": "webxr", "file": path.name}
    raw = np.array([p["jointPositions"] for p in poses], dtype=float)
    np.testing.assert_array_equal(joints[:, 1:], raw)        # the values unchanged
    np.testing.assert_array_equal(joints[:, 0], (raw[:, 10] + raw[:, 11]) / 2)   # the palm
    grid = joints_to_grid(joints, "openxr26")
    lengths = np.linalg.norm(np.diff(grid[:, :, 1:], axis=2), axis=-1).sum(axis=-1)
    np.testing.assert_allclose(np.median(lengths, axis=0), LENGTHS, atol=1.0)
    one = import_webxr(path, times="index", rate_hz=2.0)
    assert len(one) == 1 and one[0].header["take"] == 1
    np.testing.assert_allclose(one[0].times, np.arange(55) / 2.0)
    # By default the poses, taken days apart, are snapshots: one pose a second, one take.
    (auto,) = import_webxr(path)
    np.testing.assert_array_equal(auto.times, np.arange(55) / POSE_RATE_HZ)
    np.testing.assert_array_equal(auto.joints, joints)
    assert auto.header["times_from"].startswith("frame index / 1 Hz (snapshots")


def test_auto_times_keep_a_streamed_recording_and_its_restart(tmp_path):
    frames = [{"time": t, "handedness": "right", "joints": webxr25(joints21("right", "cup")).tolist()}
              for t in (1000.0, 1016.7, 1033.3, 10.0, 26.7)]       # 60 Hz, restarting
    path = tmp_path / "stream.json"
    path.write_text(json.dumps(frames))
    logs = import_webxr(path)
    assert [len(log) for log in logs] == [3, 2]
    np.testing.assert_allclose(np.concatenate([log.times for log in logs]),
                               [1.0, 1.0167, 1.0333, 0.01, 0.0267])
    assert logs[0].header["times_from"] == "recorded 'time' (ms) / 1000"
    gaps = [{"time": 1000.0 * 5 * k, "joints": frames[0]["joints"]} for k in range(3)]
    path.write_text(json.dumps(gaps))
    (log,) = import_webxr(path, rate_hz=4.0)
    np.testing.assert_allclose(log.times, [0.0, 0.25, 0.5])


def test_the_shared_left_poses_declared_right_warn_and_no_split_names_the_frame():
    path = DATA / "poses-left.json"
    with pytest.warns(HandednessWarning, match=r"poses-left\.json: hand declared right, but the "
                      r"joints of \d+ of \d+ frames .*finger curl.*left hand: frames 0, "):
        import_webxr(path, hand="right")
    with pytest.raises(LogFormatError, match=r"poses-left\.json: frame 2: time .* before the "
                       "previous frame's"):
        import_webxr(path, split=False, times="recorded")


def test_a_known_rotation_of_a_known_hand_gives_the_rotated_grid(tmp_path):
    r = rotation([0.3, -1.0, 0.2], 125.0)
    frames = []
    for k, gesture in enumerate(("grasp", "cup", "fist")):
        pts = webxr25(joints21("right", gesture)) @ r.T + [100.0, 200.0, 300.0]
        frames.append({"time": 1000.0 + 50 * k, "handedness": "right",
                       "joints": (pts / 1000.0).tolist()})
    path = tmp_path / "quest.json"
    path.write_text(json.dumps({"units": "m", "frames": frames}))
    (log,) = import_webxr(path)
    want = np.array([model_grid("right", g) for g in ("grasp", "cup", "fist")]) @ r.T
    got = joints_to_grid(log.joints, "openxr26")
    np.testing.assert_allclose(got, want + [100.0, 200.0, 300.0], atol=1e-9)
    np.testing.assert_allclose(log.times, [1.0, 1.05, 1.1])
    assert log.header["rate_hz"] == pytest.approx(20.0)


def test_unlabelled_frames_take_their_chirality_and_openxr_takes_26_joints(tmp_path):
    left = [webxr_to_openxr(webxr25(joints21("left", g))).tolist() for g in ("grasp", "point")]
    path = tmp_path / "openxr.json"
    path.write_text(json.dumps(left))                  # a plain list of 26-joint frames
    (log,) = import_openxr(path, rate_hz=10.0)
    assert log.header["hand_model"] == {"handedness": "left"}
    assert log.header["handedness_source"] == "geometry"
    assert log.header["source"]["format"] == "openxr"
    np.testing.assert_allclose(log.times, [0.0, 0.1])
    np.testing.assert_array_equal(log.joints, np.array(left))
    flat = [webxr25(joints21("right", "flat")).tolist()]
    path.write_text(json.dumps(flat))
    (log,) = import_webxr(path)
    assert log.header["handedness_source"] == "default"
    assert log.header["hand_model"] == {"handedness": "right"}


def test_two_hands_in_one_file_give_a_log_each_left_first(tmp_path):
    frames = [{"time": 10 * k, "handedness": side, "jointPositions": webxr25(joints21(side)).tolist()}
              for k, side in enumerate(["right", "left", "right", "left"])]
    path = tmp_path / "both.json"
    path.write_text(json.dumps(frames))
    logs = import_webxr(path)
    assert [log.header["hand_model"]["handedness"] for log in logs] == ["left", "right"]
    np.testing.assert_allclose(logs[0].times, [0.01, 0.03])
    # A frame whose label is missing joins the hand its joints show, in file order.
    frames.insert(2, {"time": 15, "jointPositions": webxr25(joints21("left", "fist")).tolist()})
    path.write_text(json.dumps(frames))
    logs = import_webxr(path)
    assert [len(log) for log in logs] == [3, 2]
    np.testing.assert_allclose(logs[0].times, [0.01, 0.015, 0.03])


@pytest.mark.parametrize("content, message", [
    ("{", "line 1: not valid JSON"),
    ("[]", "non-empty list of frames"),
    ('[{"time": 1}]', "frame 0: no 'jointPositions' or 'joints'"),
    ('[[[1, 2, 3]]]', r"frame 0: joints: expected 25 or 26 points"),
    ('[{"joints": %s, "time": "soon"}]', "frame 0: 'time': expected a number"),
    ('[{"joints": %s, "handedness": "up"}]', "frame 0: 'handedness': expected"),
    ('{"units": "ft", "frames": [%s]}', "units: expected 'mm' or 'm'"),
    ('[{"joints": %s, "time": 1}, {"joints": %s}]', "frame 1: no 'time'"),
    # Found by fuzzing (tests/fuzz/webxr/finding-*): each escaped as a TypeError, an
    # OverflowError or a numpy overflow instead.
    ('{"units": ["m"], "frames": [%s]}', "units: expected 'mm' or 'm', got .\\['m'\\]"),
    ('[{"joints": %s, "time": 1%s}]'.replace("1%s", "9" * 400),
     r"'time': expected a number \(ms\) within ±1e\+13"),
    ('[{"joints": %s, "time": 1e308}, {"joints": %s, "time": -1e308}]', "frame 0: 'time'"),
    ("[[[" + "9" * 400 + ", 0, 0]" + ", [0, 0, 0]" * 24 + "]]",
     r"frame 0: joints: a coordinate is not a finite number within ±1e\+12"),
    ("[[[0, 0, 0]" + ", [0, 0, 0]" * 9 + ", [1.5e308, 0, 0]" * 2 + ", [0, 0, 0]" * 13 + "]]",
     "frame 0: joints: a coordinate is not a finite number"),
])
def test_bad_input_is_a_clear_error(tmp_path, content, message):
    points = json.dumps(webxr25(joints21()).tolist())
    path = tmp_path / "bad.json"
    path.write_text(content.replace("%s", points))
    with pytest.raises(LogFormatError, match=message):
        import_webxr(path)
