"""Takes (a clock that restarts splits a recording, in order) and joint range checks."""

import numpy as np
import pytest

from handsculpt.hand import SENSOR_NAMES, gesture_angles
from handsculpt.joint_ranges import RANGE_MARGIN_DEG, check_ranges, joint_range
from handsculpt.logs import GloveLog, split_takes, take_bounds, take_name


def _log(times):
    n = len(times)
    raw = (np.arange(n * 22) % 256).astype(np.uint8).reshape(n, 22)
    has_pose = np.arange(n) % 2 == 0
    position = np.where(has_pose[:, None], np.arange(n * 3, dtype=float).reshape(n, 3), np.nan)
    orientation = np.where(has_pose[:, None], [1.0, 0, 0, 0], np.nan)
    return GloveLog(header={"kind": "glove", "sensors": 22}, times=np.asarray(times, float),
                    raw=raw, position=position, orientation=orientation, has_pose=has_pose,
                    path="trials.csv")


def test_a_known_clock_restart_splits_into_takes_in_recorded_order():
    times = [0.0, 0.5, 1.0, 1.0, 0.0, 0.25, 3.0, 0.1, 0.2]
    assert take_bounds(times) == [(0, 4), (4, 7), (7, 9)]
    log = _log(times)
    takes = split_takes(log)
    assert [t.header["take"] for t in takes] == [1, 2, 3]
    assert {t.header["takes"] for t in takes} == {3}
    joined = np.concatenate([t.times for t in takes])
    np.testing.assert_array_equal(joined, times)           # never reordered
    np.testing.assert_array_equal(np.concatenate([t.raw for t in takes]), log.raw)
    np.testing.assert_array_equal(np.concatenate([t.has_pose for t in takes]), log.has_pose)
    np.testing.assert_array_equal(np.concatenate([t.position for t in takes]), log.position)
    assert takes[1].path == "trials.csv" and len(takes[1]) == 3
    assert "take" not in log.header                         # the original is untouched


def test_a_take_without_a_pose_has_none():
    # Samples 0 and 2 have a pose, 1 and 3 not: the last take (sample 3 alone) has none, and its
    # position and orientation are None, as GloveLog says of a log without a pose.
    takes = split_takes(_log([1.0, 0.0, 2.0, 1.0]))
    assert [len(t) for t in takes] == [1, 2, 1]
    assert takes[3 - 1].position is None and takes[2].orientation is None
    assert not takes[2].has_pose.any()
    np.testing.assert_array_equal(takes[1].position[1], [6.0, 7.0, 8.0])


def test_one_take_and_no_samples():
    assert take_bounds([0.0, 0.0, 1.0]) == [(0, 3)]
    assert take_bounds([]) == []
    (only,) = split_takes(_log([0.0, 1.0]))
    assert only.header["take"] == 1 and only.header["takes"] == 1
    with pytest.raises(ValueError, match=r"times: expected shape \(n,\)"):
        take_bounds(np.zeros((2, 2)))


def test_take_names():
    assert take_name("trial", 1, 1) == "trial.hslog.gz"
    assert take_name("trial", 2, 4) == "trial.take2.hslog.gz"
    assert take_name("trial", 1, 4) == "trial.take1.hslog.gz"     # numbered as soon as there are two
    with pytest.raises(ValueError, match="take: expected 1..4"):
        take_name("trial", 5, 4)


def test_angles_in_range_pass_and_a_known_excursion_is_reported_per_joint():
    ok = np.stack([gesture_angles(g) for g in ("flat", "fist", "pinch", "point")])
    assert check_ranges(ok) == []
    bad = np.repeat(gesture_angles("flat")[None], 10, axis=0)
    thumb = SENSOR_NAMES.index("thumb_rotation")
    bad[3:6, thumb] = 134.0                                # the 134 deg thumb rotation
    bad[8, SENSOR_NAMES.index("index_pip")] = -5.0         # inside the margin: not reported
    bad[9, SENSOR_NAMES.index("ring_mcp")] = np.nan
    found = {v.joint: v for v in check_ranges(bad)}
    assert set(found) == {"thumb_rotation", "ring_mcp"}
    v = found["thumb_rotation"]
    assert (v.count, v.first_frame, v.high, v.range) == (3, 3, 134.0, (0.0, 60.0))
    assert "thumb_rotation: 3 frame(s) outside 0..60 deg" in str(v)
    assert found["ring_mcp"].count == 1 and found["ring_mcp"].first_frame == 9
    # limited to the sensors a recording gave
    assert [v.joint for v in check_ranges(bad, joints=["ring_mcp"])] == ["ring_mcp"]
    # the margin is the boundary
    lo, hi = joint_range("thumb_rotation")
    edge = np.repeat(gesture_angles("flat")[None], 2, axis=0)
    edge[0, thumb], edge[1, thumb] = hi + RANGE_MARGIN_DEG, hi + RANGE_MARGIN_DEG + 1e-9
    assert check_ranges(edge)[0].count == 1 and check_ranges(edge)[0].first_frame == 1


def test_range_check_refuses_unknown_joints_and_bad_shapes():
    with pytest.raises(ValueError, match="joint: expected one of"):
        check_ranges(np.zeros((1, 22)), joints=["pinky"])
    with pytest.raises(ValueError, match="angles: expected 18 or 22"):
        check_ranges(np.zeros((2, 5)))
