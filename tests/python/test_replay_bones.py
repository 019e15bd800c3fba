"""Replay that keeps bone lengths (logs.bones), angle logs and tracker logs in Replay.

Oracles: the hand model's forward kinematics at linearly interpolated joint angles (a finger that
only flexes is exactly that), scipy's rotations (a hand turned about a known axis), the samples
themselves (the ends), and closed forms for the special cases.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from handsculpt.hand import BONES_MM, FINGERTIP_TISSUE_MM, GESTURES, Calibration, HandModel
from handsculpt.joint_layouts import LAYOUT_JOINTS, joints_to_grid
from handsculpt.logs import GloveLog, LogWriter, Replay
from handsculpt.logs.bones import chain_parents, interpolate_chains, interpolate_joints
from test_info import webxr_log

# The issue's case: poses this far apart, the index finger curling 90° at each of its joints.
SPAN_S = 0.5
CURL = (90.0, 90.0, 90.0)
INDEX_MM = sum(BONES_MM["index"][1:]) + FINGERTIP_TISSUE_MM     # knuckle to tip, 82.98 mm
# Floating-point agreement of two ways of computing the same joints, in mm.
EXACT_MM = 1e-9


def model_joints(grid: np.ndarray, layout: str) -> np.ndarray:
    """(..., k, 3) joints in `layout` of hand-model grids (..., 5, 5, 3), the wrist at the
    origin: MediaPipe's points are the grid's columns 1-4; OpenXR's metacarpals sit at column 0
    and the palm half way from the wrist to the middle knuckle."""
    lead = grid.shape[:-3]
    if layout == "grid5x5":
        return grid.reshape(lead + (25, 3))
    if layout == "mediapipe21":
        return np.concatenate([np.zeros(lead + (1, 3)), grid[..., 1:, :].reshape(lead + (20, 3))],
                              axis=-2)
    joints = np.zeros(lead + (26, 3))
    joints[..., 0, :] = grid[..., 2, 1, :] / 2
    joints[..., 2:6, :] = grid[..., 0, 1:, :]
    for row in range(1, 5):
        first = 6 + 5 * (row - 1)
        joints[..., first:first + 5, :] = grid[..., row, :, :]
    return joints


def joints_log(joints: np.ndarray, times, layout: str) -> GloveLog:
    return GloveLog(header={"version": 1, "kind": "joints", "joints": joints.shape[1],
                            "layout": layout, "units": "mm"},
                    times=np.asarray(times, dtype=np.float64), joints=joints)


def curled(curl=CURL, finger_mcp: int = 4) -> np.ndarray:
    angles = GESTURES["flat"].copy()
    angles[finger_mcp:finger_mcp + 3] = curl
    return angles


def chain_length(grids: np.ndarray, row: int = 1) -> np.ndarray:
    """(m,) knuckle (column 1) to tip (column 4) along the row of grids (m, 5, 5, 3)."""
    return np.linalg.norm(np.diff(grids[:, row, 1:], axis=1), axis=2).sum(axis=1)


# --- the chains -------------------------------------------------------------------------------


@pytest.mark.parametrize("layout", sorted(LAYOUT_JOINTS))
def test_chains_follow_the_grid_columns(layout):
    # Each grid row's columns 1-4 must be a chain, column 2 hanging from column 1 and so on:
    # the joint numbers, put through joints_to_grid, say which joints land in which column.
    count = LAYOUT_JOINTS[layout]
    coded = np.zeros((count, 3))
    coded[:, 0] = np.arange(count)
    grid = joints_to_grid(coded, layout)
    parents = chain_parents(layout)
    index = grid[:, 1:, 0].astype(int)
    for row in range(5):
        for col in range(1, 4):
            assert parents[index[row, col]] == index[row, col - 1]
    roots = np.flatnonzero(parents < 0)
    assert len(roots) == (5 if layout == "grid5x5" else 1)


# --- the issue's case: a finger curling between two samples -----------------------------------


@pytest.mark.parametrize("layout", ["mediapipe21", "openxr26", "grid5x5"])
def test_a_curling_finger_keeps_its_length(layout):
    model = HandModel()
    ends = np.stack([model.grid(GESTURES["flat"]), model.grid(curled())])
    replay = Replay(joints_log(model_joints(ends, layout), [0.0, SPAN_S], layout))
    times = np.linspace(0.0, SPAN_S, 51)
    lengths = chain_length(replay.grids_at(times))
    assert np.abs(lengths - INDEX_MM).max() < 0.1
    # What linear interpolation of the positions gave (the issue: 85 -> 41 mm on its hand).
    assert chain_length(ends.mean(axis=0)[None])[0] < 0.55 * INDEX_MM


@pytest.mark.parametrize("layout", ["mediapipe21", "openxr26", "grid5x5"])
def test_flexing_fingers_replay_as_the_interpolated_joint_angles(layout, rng):
    # Flexion only (MCP, PIP, DIP of the four fingers, up to a fist): each bone turns about one
    # fixed axis, so interpolating the bones must give the hand model at the interpolated angles.
    model = HandModel()
    a0, a1 = GESTURES["flat"].copy(), GESTURES["flat"].copy()
    for mcp in (4, 7, 11, 15):
        a0[mcp:mcp + 3] = rng.uniform(0, 30, 3)
        a1[mcp:mcp + 3] = rng.uniform([60, 80, 50], [90, 100, 70])
    ends = np.stack([model.grid(a0), model.grid(a1)])
    replay = Replay(joints_log(model_joints(ends, layout), [2.0, 2.0 + SPAN_S], layout))
    u = np.array([0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0])
    got = replay.grids_at(2.0 + u * SPAN_S)
    want = model.grid(a0 + u[:, None] * (a1 - a0))
    np.testing.assert_allclose(got[:, 1:], want[:, 1:], rtol=0, atol=EXACT_MM)


def test_a_hand_turned_about_a_known_axis_turns_half_way_at_the_middle():
    # A grasping hand (its knuckles in the palm's plane: no arch), placed with its palm normal
    # along a known axis and turned 150° about it, the wrist moving too: at u the joints are the
    # turn by u * 150° about the axis, the wrist u of the way.
    angles = GESTURES["grasp"].copy()
    angles[19] = 0.0
    hand = model_joints(HandModel().grid(angles), "openxr26")
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    place = Rotation.align_vectors([axis], [[0.0, 0.0, 1.0]])[0]
    wrist0, wrist1 = np.array([10.0, 20.0, 30.0]), np.array([-40.0, 5.0, 12.5])
    turn = Rotation.from_rotvec(math.radians(150.0) * axis)
    first = place.apply(hand) + wrist0
    second = (turn * place).apply(hand) + wrist1
    replay = Replay(joints_log(np.stack([first, second]), [0.0, 1.0], "openxr26"))
    for u in (0.5, 0.25, 0.8):
        partial = Rotation.from_rotvec(u * math.radians(150.0) * axis)
        want = (partial * place).apply(hand) + wrist0 + u * (wrist1 - wrist0)
        np.testing.assert_allclose(replay.at(u).joints, want, rtol=0, atol=EXACT_MM)


@pytest.mark.parametrize("side", ["left", "right"])
def test_the_webxr_recordings_replay_with_linear_bone_lengths(side):
    # 55 real poses played one after the other, 0.5 s apart: half way between two poses every
    # bone is as long as the mean of its two lengths (linear interpolation of the positions was
    # up to 27 mm off, the index finger up to 44 mm short).
    log = webxr_log(side)
    parents = chain_parents("openxr26")
    bones = parents >= 0

    def bone_lengths_of(joints):
        return np.linalg.norm(joints[..., bones, :] - joints[..., parents[bones], :], axis=-1)

    middle = np.stack([frame.joints for frame in map(Replay(log).at, log.times[:-1] + 0.25)])
    want = (bone_lengths_of(log.joints[:-1]) + bone_lengths_of(log.joints[1:])) / 2
    np.testing.assert_allclose(bone_lengths_of(middle), want, rtol=0, atol=EXACT_MM)
    linear = (log.joints[:-1] + log.joints[1:]) / 2
    assert np.abs(bone_lengths_of(linear) - want).max() > 20.0


# --- exactness and the special cases ----------------------------------------------------------


def random_hands(rng, n: int, lengths: np.ndarray | None = None) -> np.ndarray:
    """(n, 21, 3) MediaPipe hands with random bone directions; the bones' lengths are `lengths`
    (20,) in every sample when given."""
    parents = chain_parents("mediapipe21")
    joints = np.zeros((n, 21, 3))
    joints[:, 0] = rng.normal(scale=100.0, size=(n, 3))
    for j in range(1, 21):
        bone = rng.normal(size=(n, 3))
        length = rng.uniform(5.0, 70.0, n) if lengths is None else lengths[j - 1]
        bone *= (length / np.linalg.norm(bone, axis=1))[:, None]
        joints[:, j] = joints[:, parents[j]] + bone
    return joints


def test_the_samples_replay_bit_for_bit(rng):
    joints = random_hands(rng, 7)
    times = np.cumsum(rng.uniform(0.01, 0.05, 7))
    replay = Replay(joints_log(joints, times, "mediapipe21"))
    for i, t in enumerate(times):
        np.testing.assert_array_equal(replay.at(t).joints, joints[i])
    np.testing.assert_array_equal(replay.at(times[-1] + 1.0).joints, joints[-1])


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    parents = chain_parents("mediapipe21")
    return np.linalg.norm(joints[..., 1:, :] - joints[..., parents[1:], :], axis=-1)


def test_equal_lengths_stay_equal_and_others_change_linearly(rng):
    lengths = rng.uniform(5.0, 70.0, 20)
    joints = random_hands(rng, 6, lengths)
    replay = Replay(joints_log(joints, np.arange(6.0), "mediapipe21"))
    times = rng.uniform(0.0, 5.0, 200)
    got = bone_lengths(np.stack([replay.at(t).joints for t in times]))
    np.testing.assert_allclose(got, np.broadcast_to(lengths, got.shape), rtol=1e-13, atol=0)
    # Different lengths: each bone's length is linear in u.
    varied = random_hands(rng, 2)
    u = np.linspace(0.0, 1.0, 9)
    out = interpolate_joints(np.repeat(varied[:1], 9, 0), np.repeat(varied[1:], 9, 0), u,
                             "mediapipe21")
    l0, l1 = bone_lengths(varied)
    np.testing.assert_allclose(bone_lengths(out), l0 + u[:, None] * (l1 - l0), rtol=1e-12)


def one_bone(start, end, u) -> np.ndarray:
    """The tip of one bone from the origin (root fixed) between two directions."""
    a = np.array([[[0.0, 0.0, 0.0], start]])
    b = np.array([[[0.0, 0.0, 0.0], end]])
    u = np.atleast_1d(np.asarray(u, dtype=np.float64))
    return interpolate_chains(np.repeat(a, len(u), 0), np.repeat(b, len(u), 0), u, [-1, 0])[:, 1]


def test_opposed_directions_turn_about_the_documented_axis():
    # +x to -x: +x has its smallest component along y (the first of y and z), so the axis is
    # x cross y = +z and half way the bone points along +y, its length kept.
    np.testing.assert_allclose(one_bone([30.0, 0, 0], [-30.0, 0, 0], 0.5)[0], [0.0, 30.0, 0.0],
                               rtol=0, atol=1e-12)
    # +z to -z: smallest along x, axis z cross x = +y, and +z turned 90° about +y is +x.
    np.testing.assert_allclose(one_bone([0, 0, 20.0], [0, 0, -20.0], 0.5)[0], [20.0, 0, 0],
                               rtol=0, atol=1e-12)
    # Nearly opposed (past the gap) turns about the cross product, close to the same path when
    # the offset leans the same way.
    tilt = 1e-6
    near = one_bone([30.0, 0, 0], [-30.0 * math.cos(tilt), 30.0 * math.sin(tilt), 0], 0.5)[0]
    np.testing.assert_allclose(near, [0.0, 30.0, 0.0], rtol=0, atol=1e-4)


def test_a_zero_length_bone_is_interpolated_linearly():
    np.testing.assert_allclose(one_bone([0.0, 0, 0], [0.0, 10.0, 0], [0.0, 0.3, 1.0]),
                               [[0, 0, 0], [0, 3.0, 0], [0, 10.0, 0]], rtol=0, atol=1e-12)


def test_joints_of_no_layout_are_interpolated_linearly(rng):
    joints = rng.normal(size=(2, 5, 3))
    log = GloveLog(header={"version": 1, "kind": "joints", "joints": 5, "layout": None},
                   times=np.array([0.0, 1.0]), joints=joints)
    np.testing.assert_allclose(Replay(log).at(0.25).joints, 0.75 * joints[0] + 0.25 * joints[1],
                               rtol=0, atol=1e-15)


# --- angle, glove and tracker logs ------------------------------------------------------------


def quaternion_about(axis, degrees) -> np.ndarray:
    """(w, x, y, z) of a turn about `axis` (from scipy, which orders x, y, z, w)."""
    x, y, z, w = Rotation.from_rotvec(math.radians(degrees) * np.asarray(axis, float)).as_quat()
    return np.array([w, x, y, z])


def angles_log(angles: np.ndarray, times, *, pose: bool, handedness: str = "right") -> GloveLog:
    n = len(times)
    header = {"version": 2, "kind": "angles", "sensors": 22, "units": "cm",
              "sensors_given": ["index_mcp", "index_pip"],
              "hand_model": {"handedness": handedness}}
    extra = {}
    if pose:
        extra = {"position": np.arange(3 * n, dtype=np.float64).reshape(n, 3),
                 "orientation": np.stack([quaternion_about([0, 0, 1], 60.0 * k)
                                          for k in range(n)]),
                 "has_pose": np.ones(n, dtype=bool)}
    return GloveLog(header=header, times=np.asarray(times, dtype=np.float64), angles=angles,
                    **extra)


def test_angle_logs_replay_linearly_in_the_angles():
    angles = np.stack([GESTURES["flat"], GESTURES["fist"], GESTURES["point"]])
    replay = Replay(angles_log(angles, [0.0, 0.5, 1.5], pose=False))
    frame = replay.at(0.125)
    np.testing.assert_allclose(frame.angles, 0.75 * angles[0] + 0.25 * angles[1], rtol=0,
                               atol=1e-12)
    assert frame.raw is None and frame.joints is None and frame.position is None
    np.testing.assert_array_equal(replay.sample(2).angles, angles[2])
    np.testing.assert_array_equal(replay.at(1.5).angles, angles[2])
    # No pose: the hand model's grid in the hand frame.
    grids = replay.grids_at([0.125, 1.0])
    want = HandModel().grid(np.stack([0.75 * angles[0] + 0.25 * angles[1],
                                      0.5 * angles[1] + 0.5 * angles[2]]))
    np.testing.assert_allclose(grids, want, rtol=0, atol=1e-12)


def test_angle_logs_are_placed_by_their_pose_with_the_headers_hand():
    angles = np.stack([GESTURES["grasp"], GESTURES["pinch"]])
    log = angles_log(angles, [0.0, 1.0], pose=True, handedness="left")
    grid = Replay(log).grids_at([0.5])[0]
    left = HandModel("left")
    # Half way: the mean angles, the mean position (cm -> mm) and a 30° turn about z.
    want = left.place(left.grid(angles.mean(axis=0)), [1.5, 2.5, 3.5],
                      quaternion_about([0, 0, 1], 30.0), units="cm")
    np.testing.assert_allclose(grid, want, rtol=0, atol=1e-9)
    # The left hand is the right hand's mirror image before placing.
    assert np.sign(left.grid(angles[0])[1, 1, 0]) == -1


def test_glove_logs_stay_linear_in_the_raw_values():
    calibration = Calibration.default(22)
    raw = calibration.raw(np.stack([GESTURES["flat"], GESTURES["fist"]]))
    log = GloveLog(header={"version": 1, "kind": "glove", "sensors": 22, "units": "mm"},
                   times=np.array([0.0, 1.0]), raw=raw)
    grid = Replay(log).grids_at([0.25])[0]
    mean = 0.75 * raw[0].astype(float) + 0.25 * raw[1]
    np.testing.assert_allclose(grid, HandModel().grid(calibration.angles(mean)), rtol=0,
                               atol=1e-12)


def tracker_log() -> GloveLog:
    return GloveLog(header={"version": 2, "kind": "tracker", "station": 1, "units": "in"},
                    times=np.array([0.0, 2.0]),
                    position=np.array([[0.0, 0.0, 0.0], [4.0, -2.0, 8.0]]),
                    orientation=np.stack([quaternion_about([1, 0, 0], 0.0),
                                          quaternion_about([1, 0, 0], 90.0)]),
                    has_pose=np.ones(2, dtype=bool))


def test_tracker_logs_give_poses_and_no_hand():
    replay = Replay(tracker_log())
    frame = replay.at(1.0)
    np.testing.assert_allclose(frame.position, [2.0, -1.0, 4.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(frame.orientation, quaternion_about([1, 0, 0], 45.0), rtol=0,
                               atol=1e-12)
    assert frame.raw is None and frame.angles is None and frame.joints is None
    with pytest.raises(ValueError, match="a tracker log holds wrist poses, no hand"):
        replay.grids_at([1.0])
    with pytest.raises(ValueError, match="tracker"):
        next(replay.grids(10.0))


def test_a_joints_log_on_disk_replays_down_its_chains(tmp_path):
    model = HandModel()
    ends = model_joints(np.stack([model.grid(GESTURES["flat"]), model.grid(GESTURES["fist"])]),
                        "openxr26")
    path = tmp_path / "joints.hslog.gz"
    with LogWriter(path, kind="joints", layout="openxr26", units="mm") as writer:
        writer.write_joints(0.0, ends[0])
        writer.write_joints(SPAN_S, ends[1])
    lengths = chain_length(Replay(path).grids_at(np.linspace(0.0, SPAN_S, 11)))
    assert np.abs(lengths - INDEX_MM).max() < 1e-9
