"""The hand model (§3.1): calibration, forward kinematics, placement; the simulated glove; the rig."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

import handsculpt as hs
from handsculpt.devices.rig import Rig
from handsculpt.devices.simulated import SimulatedGlove, blend_sequence
from handsculpt.hand import (BONES_MM, DIP_SENSORS, FINGERTIP_TISSUE_MM, GESTURES, SENSORS_18,
                             Calibration, HandModel, expand_angles, gesture_angles)

FLEX = {"index": (4, 5, 6), "middle": (7, 8, 9), "ring": (11, 12, 13), "little": (15, 16, 17)}
ROWS = {"index": 1, "middle": 2, "ring": 3, "little": 4}


def quat_about(axis, degrees):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    h = np.radians(degrees) / 2
    return np.r_[np.cos(h), np.sin(h) * axis]


# --- forward kinematics ---------------------------------------------------------------------

@pytest.mark.parametrize("handedness", ["right", "left"])
def test_a_flat_hand_with_no_abduction_is_planar(handedness):
    grid = HandModel(handedness=handedness).grid(np.zeros(22))
    np.testing.assert_allclose(grid[..., 2], 0.0, atol=1e-12)
    # Fingers point along +y, and the thumb lies on the radial side (+x right, -x left).
    side = 1.0 if handedness == "right" else -1.0
    assert np.all(np.diff(grid[1:, :, 1], axis=1) > 0)
    assert side * grid[0, 4, 0] > side * grid[1, 4, 0]


@pytest.mark.parametrize("finger", list(FLEX))
@pytest.mark.parametrize("size", [1.0, 0.85])
def test_each_phalanx_has_its_bone_length_and_turns_by_the_summed_joint_angles(finger, size):
    angles = gesture_angles("fist")
    angles[10] = angles[14] = angles[18] = angles[19] = 0.0  # no abduction, no arch: fingers along +y
    grid = HandModel(size=size).grid(angles)
    row = grid[ROWS[finger]]
    meta, prox, mid, dist = BONES_MM[finger]
    lengths = np.linalg.norm(np.diff(row[1:], axis=0), axis=1)
    np.testing.assert_allclose(lengths, size * np.array([prox, mid, dist + FINGERTIP_TISSUE_MM]))
    total = 0.0
    for k, joint in enumerate(FLEX[finger]):
        total += angles[joint]
        seg = (row[k + 2] - row[k + 1]) / lengths[k]
        expected = np.array([0.0, np.cos(np.radians(total)), np.sin(np.radians(total))])
        np.testing.assert_allclose(seg, expected, atol=1e-12)
    # The fist closes by MCP + PIP + DIP = 260 degrees: the distal phalanx points back and in.
    assert np.isclose(total, 260.0)


def test_first_grid_column_is_two_thirds_from_the_wrist_to_the_first_joint():
    joints = HandModel().joints(gesture_angles("grasp"))
    grid = joints["grid"]
    np.testing.assert_allclose(grid[:, 0], 2.0 / 3.0 * grid[:, 1])  # the wrist is the origin
    np.testing.assert_allclose(joints["palm_center"], 0.5 * grid[1:, 1].mean(axis=0))


def test_thumb_bones_and_abduction():
    angles = np.zeros(22)
    grid = HandModel().grid(angles)
    thumb = grid[0]
    meta, prox, _, dist = BONES_MM["thumb"]
    np.testing.assert_allclose(np.linalg.norm(np.diff(thumb[1:], axis=0), axis=1),
                               [meta, prox, dist + FINGERTIP_TISSUE_MM])
    angles[3] = 60.0  # palmar abduction lifts the metacarpal 60 degrees out of the palm
    lifted = HandModel().grid(angles)[0]
    m = (lifted[2] - lifted[1]) / meta
    assert np.isclose(np.degrees(np.arcsin(m[2])), 60.0)


def test_left_hand_mirrors_the_right():
    angles = gesture_angles("pinch")
    right, left = HandModel("right").grid(angles), HandModel("left").grid(angles)
    np.testing.assert_allclose(left, right * [-1.0, 1.0, 1.0])


def test_18_sensor_gloves_predict_dip_from_pip():
    angles22 = gesture_angles("grasp")
    angles18 = angles22[list(SENSORS_18)]
    full = expand_angles(angles18)
    for dip in DIP_SENSORS:
        assert full[dip] == pytest.approx(2.0 / 3.0 * full[dip - 1])
    expected = angles22.copy()
    expected[list(DIP_SENSORS)] = 2.0 / 3.0 * angles22[[d - 1 for d in DIP_SENSORS]]
    np.testing.assert_allclose(HandModel().grid(angles18), HandModel().grid(expected))
    with pytest.raises(ValueError, match="angles: expected 18 or 22"):
        expand_angles(np.zeros(20))


def test_grids_are_vectorised_over_frames():
    rng = np.random.default_rng(1)
    frames = rng.uniform(0, 80, size=(7, 22))
    model = HandModel(size=1.1)
    batch = model.grid(frames)
    assert batch.shape == (7, 5, 5, 3)
    for k in range(7):
        np.testing.assert_allclose(batch[k], model.grid(frames[k]))


@pytest.mark.parametrize("handedness", ["right", "left"])
@pytest.mark.parametrize("sensors", [18, 22])
def test_one_frame_path_is_the_vectorised_model(handedness, sensors):
    """joints() of a single frame takes a plain-float path (the live loop's): it must give what
    the vectorised path gives for the same frame, over poses well beyond the joints' ranges."""
    rng = np.random.default_rng(sensors)
    model = HandModel(handedness=handedness, size=0.93)
    angles = rng.uniform(-120.0, 150.0, size=(300, sensors))
    angles[:5] = 0.0                                # the flat hand (zero cross products)
    batch = model.joints(angles)
    for k in range(len(angles)):
        one = model.joints(angles[k])
        assert set(one) == set(batch)
        for key, value in one.items():
            assert value.shape == batch[key].shape[1:]
            np.testing.assert_allclose(value, batch[key][k], rtol=0, atol=1e-9)


def test_palm_sign_turns_the_surface_normal_out_of_the_palm():
    for handedness in ("right", "left"):
        model = HandModel(handedness)
        surface = hs.HandSurface(hs.extend_grid(model.grid(gesture_angles("flat")), 20.0))
        assert model.palm_sign * surface.palm_normal[2] > 0.9  # +z is out of the palm


# --- placement ------------------------------------------------------------------------------

def test_placement_applies_the_tracker_pose_and_the_mount():
    model = HandModel(mount_position=(0.0, 0.0, -15.0))
    local = model.grid(gesture_angles("cup"))
    q = quat_about([0, 0, 1], 90.0)
    placed = model.place(local, position=[10.0, 0.0, 2.0], orientation=q, units="cm")
    # The sensor frame sits at (0, 0, -15) in the hand: subtract it, turn 90 degrees about z
    # (x -> y, y -> -x), then move by the sensor's position, 10 cm = 100 mm.
    shifted = local - [0.0, 0.0, -15.0]
    expected = np.stack([-shifted[..., 1], shifted[..., 0], shifted[..., 2]], -1) + [100.0, 0.0, 20.0]
    np.testing.assert_allclose(placed, expected, atol=1e-9)
    inches = model.place(local, position=[1.0, 0.0, 0.0], units="in")
    np.testing.assert_allclose(inches, shifted + [25.4, 0.0, 0.0], atol=1e-9)


def test_mount_orientation_is_undone():
    # A sensor mounted turned 90 degrees about y, reporting the identity, leaves the hand turned
    # back by -90 degrees about y.
    model = HandModel(mount_position=(0.0, 0.0, 0.0), mount_orientation=tuple(quat_about([0, 1, 0], 90)))
    local = model.grid(np.zeros(22))
    placed = model.place(local, position=[0, 0, 0], orientation=[1, 0, 0, 0])
    expected = np.stack([-local[..., 2], local[..., 1], local[..., 0]], -1)
    np.testing.assert_allclose(placed, expected, atol=1e-9)


def test_placement_is_vectorised_and_validates():
    model = HandModel()
    local = model.grid(np.zeros((4, 22)))
    positions = np.arange(12.0).reshape(4, 3)
    quats = np.stack([quat_about([1, 0, 0], 30 * k) for k in range(4)])
    batch = model.place(local, positions, quats)
    for k in range(4):
        np.testing.assert_allclose(batch[k], model.place(local[k], positions[k], quats[k]))
    with pytest.raises(ValueError, match="units"):
        model.place(local, positions, quats, units="furlong")
    with pytest.raises(ValueError, match="orientation: a zero quaternion"):
        model.place(local[0], [0, 0, 0], [0, 0, 0, 0])
    with pytest.raises(ValueError, match="finite"):
        model.place(local[0], [np.nan, 0, 0], [1, 0, 0, 0])


def test_hand_model_validation_and_dict_round_trip():
    with pytest.raises(ValueError, match="handedness"):
        HandModel("both")
    with pytest.raises(ValueError, match="size"):
        HandModel(size=0.0)
    with pytest.raises(ValueError, match="mount_orientation"):
        HandModel(mount_orientation=(0, 0, 0, 0))
    model = HandModel("left", 0.9, (1.0, 2.0, 3.0))
    assert HandModel.from_dict(json.loads(json.dumps(model.to_dict()))) == model
    with pytest.raises(ValueError, match="unknown fields"):
        HandModel.from_dict({"handedness": "left", "wrist": 3})


# --- calibration ----------------------------------------------------------------------------

def test_default_calibration_spans_each_joint_range():
    cal = Calibration.default(22)
    angles = cal.angles(np.array([[40] * 22, [220] * 22]))
    assert angles[0, 4] == pytest.approx(0.0) and angles[1, 4] == pytest.approx(90.0)  # index MCP
    assert angles[0, 20] == pytest.approx(-30.0) and angles[1, 20] == pytest.approx(40.0)  # wrist
    assert Calibration.default(18).sensors == 18


def test_calibration_round_trips_through_raw_and_json(tmp_path):
    rng = np.random.default_rng(2)
    cal = Calibration(rng.uniform(0.3, 0.8, 22), rng.uniform(20, 60, 22),
                      tables={5: ([0, 100, 255], [0.0, 60.0, 110.0])})
    angles = cal.angles(np.arange(40, 62))
    np.testing.assert_array_equal(cal.raw(angles), np.arange(40, 62))
    cal.save(tmp_path / "cal.json")
    again = Calibration.load(tmp_path / "cal.json")
    raw = rng.integers(1, 256, size=(50, 22))
    np.testing.assert_array_equal(again.angles(raw), cal.angles(raw))
    assert again.angles(np.full(22, 100))[5] == pytest.approx(60.0)  # the table
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="bad.json: not a calibration JSON file"):
        Calibration.load(tmp_path / "bad.json")
    (tmp_path / "short.json").write_text(json.dumps({"gain": [1.0] * 5, "offset": [0.0] * 5}))
    with pytest.raises(ValueError, match="short.json: gain: expected 18 or 22 values"):
        Calibration.load(tmp_path / "short.json")


def test_calibration_from_two_poses_recovers_the_glove():
    rng = np.random.default_rng(3)
    truth = Calibration(rng.uniform(0.3, 0.8, 22), rng.uniform(20, 60, 22))
    # A glove with `truth` calibration held flat and in a fist (raw as floats: noise-free).
    flat = GESTURES["flat"] / truth.gain + truth.offset
    fist = GESTURES["fist"] / truth.gain + truth.offset
    solved = Calibration.from_poses(np.stack([flat, flat]), fist)
    moving = np.abs(GESTURES["fist"] - GESTURES["flat"]) >= 1.0
    np.testing.assert_allclose(solved.gain[moving], truth.gain[moving])
    np.testing.assert_allclose(solved.offset[moving], truth.offset[moving])
    # Sensors the two poses do not move keep the default gain, with the flat pose as their zero.
    still = ~moving
    assert still.any()
    np.testing.assert_allclose(solved.angles(flat)[still], GESTURES["flat"][still])
    np.testing.assert_allclose(solved.angles(fist), GESTURES["fist"], atol=1e-9)
    with pytest.raises(ValueError, match="flat_raw, fist_raw"):
        Calibration.from_poses(flat[:10], fist[:10])


def test_calibration_validation():
    with pytest.raises(ValueError, match="offset: expected shape"):
        Calibration(np.ones(22), np.ones(18))
    with pytest.raises(ValueError, match="finite"):
        Calibration(np.full(22, np.nan), np.ones(22))
    with pytest.raises(ValueError, match=r"tables\[3\]: raw breakpoints must strictly increase"):
        Calibration(np.ones(22), np.ones(22), tables={3: ([5, 5], [0, 1])})
    with pytest.raises(ValueError, match="raw: expected 22 sensors"):
        Calibration.default().angles(np.zeros(18))
    with pytest.raises(ValueError, match="gesture: expected one of"):
        gesture_angles("wave")


# --- the simulated glove and the rig ---------------------------------------------------------

def test_simulated_glove_is_deterministic_and_blends_between_gestures():
    sequence = [("flat", 1.0), ("fist", 2.0)]
    glove = SimulatedGlove(sequence=sequence, loop=False)
    cal = glove.calibration
    np.testing.assert_array_equal(glove.raw_at(0.5), cal.raw(GESTURES["flat"]))
    np.testing.assert_array_equal(glove.raw_at(3.0), cal.raw(GESTURES["fist"]))
    mid = blend_sequence(sequence, 2.0)  # halfway through the blend, smoothstep(0.5) = 0.5
    np.testing.assert_allclose(mid, 0.5 * (GESTURES["flat"] + GESTURES["fist"]))
    np.testing.assert_array_equal(glove.raw_at(2.0), SimulatedGlove(sequence=sequence).raw_at(2.0))
    g18 = SimulatedGlove("fist", sensors=18)
    assert g18.raw_at(0.0).shape == (18,)


def test_simulated_glove_streams_like_a_glove():
    glove = SimulatedGlove("grasp", rate_hz=200.0)
    with glove:
        first = glove.wait_for_sample(timeout=1.0)
        time.sleep(0.25)
        stats = glove.stats
    assert not glove.running
    assert isinstance(first, hs.devices.GloveSample) and first.raw.dtype == np.uint8
    np.testing.assert_array_equal(first.raw, glove.calibration.raw(GESTURES["grasp"]))
    assert stats.connected and 20 <= stats.samples <= 80 and stats.corrupt_frames == 0
    assert len(glove.drain()) == glove.stats.samples  # all buffered, none dropped


def test_simulated_glove_validation():
    with pytest.raises(ValueError, match="sensors"):
        SimulatedGlove(sensors=20)
    with pytest.raises(ValueError, match="rate_hz"):
        SimulatedGlove(rate_hz=0)
    with pytest.raises(ValueError, match="gesture"):
        SimulatedGlove(sequence=[("flat", 1.0), ("jazz", 1.0)])
    with pytest.raises(ValueError, match="duration"):
        SimulatedGlove(sequence=[("flat", 0.0)])


def test_rig_turns_the_latest_glove_record_into_a_grid():
    glove = SimulatedGlove("cup", rate_hz=200.0)
    model = HandModel()
    with Rig(glove, model=model) as rig:
        assert glove.wait_for_sample(1.0) is not None
        frame = rig.latest()
    assert frame.grid.shape == (5, 5, 3) and frame.tracker is None
    expected = model.grid(glove.calibration.angles(frame.glove.raw))
    np.testing.assert_allclose(frame.grid, expected)


# --- replaying logs as hand grids -----------------------------------------------------------

def test_replayed_log_grids_match_the_hand_model(tmp_path):
    from handsculpt.logs import LogWriter, Replay

    model = HandModel("left", 0.9)
    cal = Calibration.default(22)
    glove = SimulatedGlove(sequence=[("flat", 0.5), ("fist", 1.0)], loop=False, calibration=cal)
    times = np.arange(0, 1.5, 0.01)
    raw = glove.raw_at(times)
    positions = np.column_stack([times, np.zeros_like(times), np.full_like(times, 3.0)])  # cm
    quats = np.stack([quat_about([0, 0, 1], 60 * t) for t in times])
    path = tmp_path / "session.hslog"
    with LogWriter(path, sensors=22, units="cm", calibration=cal.to_dict(),
                   hand_model=model.to_dict()) as writer:
        for k, t in enumerate(times):
            writer.write(t, raw[k], positions[k], quats[k])
    replay = Replay(path)
    # At the recorded instants the grids equal the hand model's, placed by the recorded pose.
    grids = replay.grids_at(times[::10])
    expected = model.grid(cal.angles(raw[::10]), positions[::10], quats[::10], units="cm")
    np.testing.assert_allclose(grids, expected, atol=1e-9)
    # The iterator gives the same at its own rate, and covers the whole log.
    frames = list(replay.grids(rate_hz=10.0))
    assert len(frames) == 15
    np.testing.assert_allclose(frames[3][1], replay.grids_at([0.3])[0], atol=1e-12)
    # Another hand model may be imposed on a log.
    other = replay.grids_at([0.0], model=HandModel("right"))
    assert not np.allclose(other, grids[:1])


def test_rig_maps_network_joints_onto_the_grid():
    from handsculpt.devices.osc import OscHand, OscSender

    grid = HandModel().grid(gesture_angles("pinch"))
    hand = OscHand(port=0)
    with Rig(hand) as rig:
        assert hand.wait_listening(1.0)
        with OscSender(port=hand.port, double=True) as sender:
            deadline = time.monotonic() + 2.0
            while hand.stats.samples == 0 and time.monotonic() < deadline:
                sender.send_grid(grid)
                time.sleep(0.02)
        frame = rig.latest()
    assert frame is not None and frame.tracker is None
    np.testing.assert_allclose(frame.grid, grid)
