"""MediaPipe landmark import (CSV and Tasks API JSON, world and image coordinates, the mirrored
label convention) on synthetic recordings of the hand model with known answers."""

import csv
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from handsculpt.joint_layouts import joints_to_grid
from handsculpt.logs import LogFormatError
from handsculpt.logs.importers.handedness_check import HandednessWarning
from handsculpt.logs.importers.mediapipe import import_mediapipe
from joint_hands import joints21, model_grid, rotation

COLUMNS = [f"{a}{k}" for k in range(21) for a in "xyz"]
MIRROR = np.array([-1.0, 1.0, 1.0])
# A camera's view of the hand: x right, y down, z away; the hand 400 mm in front.
VIEW = rotation([1.0, 0.2, 0.0], 160.0)


def _camera(handedness, gesture, shift=(0.0, 0.0, 400.0)):
    """(21, 3) mm: the model hand as a camera sees it."""
    return joints21(handedness, gesture) @ VIEW.T + shift


def _write_csv(path, rows, header=("time", "handedness", *COLUMNS)):
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def _row(t, label, pts):
    return [t, label, *np.asarray(pts).reshape(-1).tolist()]


def test_world_csv_mirrored_selfie_labels_are_the_hand_and_the_geometry_is_flipped_back(tmp_path):
    # A real right hand filmed by a selfie camera, the image mirrored: its landmarks are the
    # mirror image, and MediaPipe labels it "Right".
    gestures = ("grasp", "cup", "fist")
    rows = [_row(0.1 * k, "Right", _camera("right", g) * MIRROR / 1000.0)
            for k, g in enumerate(gestures)]
    path = _write_csv(tmp_path / "selfie.csv", rows)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (log,) = import_mediapipe(path)
    head = log.header
    assert head["hand_model"] == {"handedness": "right"} and head["handedness_source"] == "data"
    assert head["coordinates"] == "world" and head["mirrored"] is True
    assert head["layout"] == "mediapipe21" and head["units"] == "mm"
    want = np.array([model_grid("right", g) @ VIEW.T + [0, 0, 400.0] for g in gestures])
    np.testing.assert_allclose(joints_to_grid(log.joints, "mediapipe21"), want, atol=1e-9)
    np.testing.assert_allclose(log.times, [0.0, 0.1, 0.2])


def test_world_csv_not_mirrored_takes_the_other_hand_and_a_misclassified_hand_warns(tmp_path):
    # The same right hand from a camera image as taken: true geometry, labelled "Left".
    rows = [_row(k, "Left", _camera("right", "grasp") / 1000.0) for k in range(4)]
    path = _write_csv(tmp_path / "photo.csv", rows)
    (log,) = import_mediapipe(path, mirrored=False)
    assert log.header["hand_model"] == {"handedness": "right"}
    np.testing.assert_allclose(log.joints, np.broadcast_to(_camera("right", "grasp"), (4, 21, 3)),
                               atol=1e-9)
    # Taken as mirrored, it is a left hand throughout, geometry and label alike: no geometry
    # can tell a mirrored right hand from a left one, so the choice is the user's.
    (mirrored,) = import_mediapipe(path)
    assert mirrored.header["hand_model"] == {"handedness": "left"}
    np.testing.assert_allclose(mirrored.joints, log.joints * MIRROR, atol=1e-9)
    with pytest.warns(HandednessWarning, match="hand declared left"):
        import_mediapipe(path, mirrored=False, hand="left")
    # A label MediaPipe got wrong (the hand's own side, not the mirrored one) warns.
    rows[2][1] = rows[3][1] = "Right"
    path = _write_csv(tmp_path / "photo.csv", rows)
    with pytest.warns(HandednessWarning, match=r"photo\.csv: hand labelled left, but the joints "
                      r"of 2 of 2 lines .*right hand: lines 4, 5$"):
        import_mediapipe(path, mirrored=False)


def test_tasks_json_image_landmarks_are_scaled_to_the_average_hand(tmp_path):
    width, height = 640, 480
    px_per_mm = 2.5
    frames = []
    for k in range(3):
        hands, labels = [], []
        for side, shift in (("right", (300.0, 200.0)), ("left", (100.0, 150.0))):
            pts = _camera(side, "point", (0.0, 0.0, 0.0)) * MIRROR * px_per_mm
            pts[:, :2] += shift
            hands.append([{"x": x / width, "y": y / height, "z": z / width} for x, y, z in pts])
            labels.append([{"categoryName": side.title(), "score": 0.98}])
        frames.append({"timestamp_ms": 40 * k, "handedness": labels, "landmarks": hands})
    frames.insert(1, {"timestamp_ms": 20, "handedness": [], "landmarks": []})
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps({"image_size": [width, height], "frames": frames}))
    logs = import_mediapipe(path)
    assert [log.header["hand_model"]["handedness"] for log in logs] == ["left", "right"]
    for log, side in zip(logs, ("left", "right")):
        assert log.header["coordinates"] == "image" and log.header["frames_without_hand"] == 1
        np.testing.assert_allclose(log.times, [0.0, 0.04, 0.08])
        # Relative to the wrist, the hand comes back at the model's size: the model's
        # wrist-to-middle-knuckle length is the average hand's the scale uses.
        got = log.joints - log.joints[:, :1]
        want = _camera(side, "point", (0.0, 0.0, 0.0))
        np.testing.assert_allclose(got, np.broadcast_to(want - want[0], got.shape), atol=1e-9)
    with pytest.raises(LogFormatError, match=r"image coordinates need image_size"):
        path.write_text(json.dumps(frames))
        import_mediapipe(path)


def test_tasks_json_prefers_world_landmarks_and_numbers_frames_without_a_time(tmp_path):
    pts = _camera("left", "fist") * MIRROR
    frame = {"handedness": [[{"category_name": "Left", "score": 0.9}]],
             "hand_landmarks": [[{"x": 0.5, "y": 0.5, "z": 0.0}] * 21],
             "hand_world_landmarks": [[{"x": x, "y": y, "z": z} for x, y, z in pts / 1000.0]]}
    path = tmp_path / "python-api.json"
    path.write_text(json.dumps([frame, frame]))
    (log,) = import_mediapipe(path, rate_hz=25.0)
    assert log.header["coordinates"] == "world"
    assert log.header["hand_model"] == {"handedness": "left"}
    np.testing.assert_allclose(log.times, [0.0, 0.04])
    np.testing.assert_allclose(log.joints[0], _camera("left", "fist"), atol=1e-9)


def test_a_clock_that_restarts_and_bad_cells(tmp_path):
    pts = _camera("right", "grasp") * MIRROR / 1000.0
    path = _write_csv(tmp_path / "trials.csv", [_row(t, "Right", pts) for t in (5, 6, 0, 1)])
    assert [len(log) for log in import_mediapipe(path)] == [2, 2]
    with pytest.raises(LogFormatError, match=r"trials\.csv, line 4: time 0\.0 s is before"):
        import_mediapipe(path, split=False)
    rows = [_row(0, "Right", pts)]
    rows[0][7] = "n/a"
    with pytest.raises(LogFormatError, match=r"bad\.csv, line 2: column 'z1': expected a number"):
        import_mediapipe(_write_csv(tmp_path / "bad.csv", rows))
    rows[0][7], rows[0][1] = "1.0", "Middle"
    with pytest.raises(LogFormatError, match="line 2: handedness: expected 'Left' or 'Right'"):
        import_mediapipe(_write_csv(tmp_path / "bad.csv", rows))
    with pytest.raises(LogFormatError, match="columns not in the header: z20"):
        import_mediapipe(_write_csv(tmp_path / "bad.csv", [], header=("time", *COLUMNS[:-1])))
    with pytest.raises(LogFormatError, match="no hand landmarks"):
        import_mediapipe(_write_csv(tmp_path / "empty.csv", []))
    with pytest.raises(ValueError, match="coordinates: expected"):
        import_mediapipe(path, coordinates="pixels")


def test_hostile_json_and_csv_are_clear_errors_not_crashes(tmp_path):
    # Found by fuzzing (tests/fuzz/mediapipe_*/finding-*): a TypeError, a KeyError, an
    # OverflowError or a numpy overflow escaped instead of a LogFormatError.
    pts = _camera("left", "fist") * MIRROR / 1000.0
    world = [{"x": x, "y": y, "z": z} for x, y, z in pts]
    path = tmp_path / "hostile.json"

    def refused(frame, message, **options):
        path.write_text(json.dumps([frame]).replace('"HUGE"', "9" * 400))
        with pytest.raises(LogFormatError, match=message):
            import_mediapipe(path, **options)

    refused({"worldLandmarks": 5}, "frame 0: worldLandmarks: expected a list of hands, got 5")
    for categories in (7, {"a": 1}):
        refused({"worldLandmarks": [world], "handedness": categories},
                "frame 0: handedness: expected a list")
    refused({"worldLandmarks": [world], "handedness": [[{"categoryName": "Middle"}]]},
            "frame 0: handedness: expected 'Left' or 'Right', got 'Middle'")
    refused({"worldLandmarks": [world], "timestamp_ms": "HUGE"}, "frame 0: time inf s")
    far = [dict(p) for p in world]
    far[4]["x"] = "HUGE"
    refused({"worldLandmarks": [far]}, r"frame 0: worldLandmarks\[0\]: expected 21 landmarks "
            r"\{x, y, z\} of finite numbers within ±1e\+12")
    far[4]["x"] = 1e12                                      # 1e15 mm: past the log limit
    refused({"worldLandmarks": [far]}, "frame 0: joint coordinates not finite or beyond")
    refused({"landmarks": [world], "image_size": ["HUGE", 480]},
            r"frame 0: image coordinates need image_size")
    rows = [_row(0, "Left", pts)]
    rows[0][5] = "1e308"                                    # x1: chirality's products overflowed
    with pytest.raises(LogFormatError, match=r"line 2: column 'x1': not finite or beyond ±1e\+12"):
        import_mediapipe(_write_csv(tmp_path / "far.csv", rows))
    text = _write_csv(tmp_path / "latin.csv", [_row(0, "Left", pts)] * 2).read_bytes()
    (tmp_path / "latin.csv").write_bytes(text.replace(b"Left", b"Gauche \xe0", 1))
    with pytest.raises(LogFormatError, match=r"latin\.csv, line 2: not UTF-8 text \(byte \d+\)"):
        import_mediapipe(tmp_path / "latin.csv")


# MediaPipe's own output on the eight shared hand photos (see the file's "source"): real hands
# with MediaPipe's labels, which assume a mirrored image.
PHOTOS = Path(__file__).with_name("data") / "mediapipe-hand-photos.json"


@pytest.mark.parametrize("coordinates", ["world", "image"])
def test_real_landmarks_of_the_shared_photos_agree_with_their_labels_either_way(coordinates):
    frames = json.loads(PHOTOS.read_text())["frames"]
    labels = [f["handedness"][0][0]["categoryName"].lower() for f in frames]
    with warnings.catch_warnings():
        warnings.simplefilter("error")       # geometry and labels agree under both conventions
        as_taken = import_mediapipe(PHOTOS, mirrored=False, coordinates=coordinates)
        selfie = import_mediapipe(PHOTOS, coordinates=coordinates)
    # Photos as taken: each hand is the other one than MediaPipe's label.
    for log in as_taken:
        side = log.header["hand_model"]["handedness"]
        assert all(labels[int(t)] != side for t in log.times)
        assert log.header["coordinates"] == coordinates
    assert [len(log) for log in as_taken] == [4, 4]
    # Taken as mirrored, the same joints come back mirrored, the hand the label.
    for a, b in zip(as_taken, selfie[::-1]):
        np.testing.assert_array_equal(a.times, b.times)
        np.testing.assert_allclose(a.joints * MIRROR, b.joints)
    world = import_mediapipe(PHOTOS, mirrored=False)
    knuckle = np.concatenate([np.linalg.norm(log.joints[:, 9] - log.joints[:, 0], axis=-1)
                              for log in world])
    assert ((knuckle > 60) & (knuckle < 110)).all()          # world landmarks: real sizes, mm


def test_a_real_photo_mislabelled_warns_naming_its_frame(tmp_path):
    data = json.loads(PHOTOS.read_text())
    category = data["frames"][6]["handedness"][0][0]
    category["categoryName"] = "Right" if category["categoryName"] == "Left" else "Left"
    path = tmp_path / "mislabelled.json"
    path.write_text(json.dumps(data))
    with pytest.warns(HandednessWarning, match=r"mislabelled\.json: hand labelled .* 1 of \d "
                      r"frames .*: frames 6$"):
        import_mediapipe(path, mirrored=False)
