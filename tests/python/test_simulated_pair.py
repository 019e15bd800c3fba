"""The simulated two-hand sequence (devices.simulated_pair): where the hands are, which hand each
grid is, how the push moves and loops, and its logs read back through the log reader.

Oracles independent of the module: the palm's centre is the mean of the grid's palm quad (rows
1-4, columns 0-1); handedness comes from handsculpt.handedness (finger curl, a separate
geometric test); the raw-bytes path is compared with the hand model fed the unquantised angles;
the loop's velocity with finite differences."""

from __future__ import annotations

import json

import numpy as np
import pytest
from handsculpt.devices.simulated_pair import (
    GAP_MM,
    HANDS,
    PUSH_MM,
    PUSH_STEPS,
    SimulatedPair,
    smooth_levels,
)
from handsculpt.hand import Calibration
from handsculpt.handedness import chirality, palm_normal
from handsculpt.logs import HandsReplay, Replay, read_hands
from pair_log import write_pair_log

# Sampled finely enough to see every step of the push (2.5 s at 200 Hz).
TIMES = np.linspace(0.0, 2.5, 501)


@pytest.fixture(scope="module")
def pair():
    return SimulatedPair.default()


@pytest.fixture(scope="module")
def grids(pair):
    return pair.grids_at(TIMES)


def palm_centre(grid: np.ndarray) -> np.ndarray:
    return grid[..., 1:, :2, :].mean(axis=(-3, -2))


def test_default_sequence_shapes_and_hands(pair, grids):
    assert pair.duration == pytest.approx(sum(s for _, s in PUSH_STEPS)) == pytest.approx(2.5)
    assert pair.hands == HANDS == ("left", "right")
    assert list(grids) == ["left", "right"]
    for hand in HANDS:
        assert grids[hand].shape == (len(TIMES), 5, 5, 3) and grids[hand].dtype == np.float64
        assert np.isfinite(grids[hand]).all()
    one = pair.grids_at(0.7)
    assert list(one) == ["left", "right"] and one["left"].shape == (5, 5, 3)
    np.testing.assert_array_equal(one["right"], pair.grids_at(np.array([0.7]))["right"][0])
    assert {h: m.handedness for h, m in pair.models.items()} == {"left": "left", "right": "right"}


def test_left_hand_holds_still(grids):
    np.testing.assert_array_equal(grids["left"], np.broadcast_to(grids["left"][0],
                                                                 grids["left"].shape))


def test_right_palm_approaches_the_left_and_returns(pair, grids):
    gap = np.linalg.norm(palm_centre(grids["right"]) - palm_centre(grids["left"]), axis=-1)
    # At rest the palms are GAP_MM apart across the world x axis, the object's place (the
    # origin) halfway; the palms' centres lie on the x axis's line (within the cup's few mm).
    assert gap[0] == pytest.approx(GAP_MM, abs=3.0)
    left, right = palm_centre(grids["left"][0]), palm_centre(grids["right"][0])
    assert left[0] < 0 < right[0]
    assert abs(left[0] + right[0]) < 1e-6 and np.allclose(left[1:], right[1:])
    # The push: the gap shrinks monotonically to the squeeze (PUSH_MM closer, held 0.4 s), then
    # grows back to exactly the rest gap at the end.
    closest = int(np.argmin(gap))
    assert gap[closest] == pytest.approx(GAP_MM - PUSH_MM, abs=3.0)
    assert np.all(np.diff(gap[:closest + 1]) <= 1e-9)
    squeeze = (TIMES >= 1.25) & (TIMES <= 1.55)
    assert gap[squeeze].max() - gap[squeeze].min() < 1e-9
    assert np.all(np.diff(gap[TIMES >= 1.6]) >= -1e-9)
    assert gap[-1] == gap[0]
    # Only the right hand's wrist moves, along -x towards the left palm.
    position, _ = pair.poses_at("right", TIMES)
    travel = position - position[0]
    np.testing.assert_allclose(travel[:, 1:], 0.0, atol=1e-12)
    assert travel[:, 0].min() == pytest.approx(-PUSH_MM) and travel[:, 0].max() == 0.0


def test_palms_face_each_other(grids):
    normals = {hand: palm_normal(grids[hand], hand) for hand in HANDS}
    dot = np.einsum("mk,mk->m", normals["left"], normals["right"])
    assert dot.max() < -0.8
    # Each palm faces the other hand: its normal points from its palm towards the other palm.
    towards = palm_centre(grids["right"]) - palm_centre(grids["left"])
    assert np.all(np.einsum("mk,mk->m", normals["left"], towards) > 0)
    assert np.all(np.einsum("mk,mk->m", normals["right"], towards) < 0)


def test_each_grid_is_its_handedness(grids):
    for hand in HANDS:
        assert set(chirality(grids[hand]).tolist()) == {hand}


def test_right_fingers_close_a_little_as_it_pushes(pair):
    rest, squeeze = pair.gloves["right"].angles_at(np.array([0.0, 1.4]))
    flex = [4, 5, 7, 8, 11, 12, 15, 16]                   # the fingers' MCP and PIP
    assert np.all(squeeze[flex] > rest[flex]) and np.all(squeeze[flex] - rest[flex] < 15.0)


def test_loop_is_continuous_with_its_velocity(pair):
    T = pair.duration
    t = np.array([0.0, 0.3, 1.0, 2.2])
    for hand in HANDS:
        # A loop later: the same pose and wrist (to rounding: t + 3T - 3T is not always t, and
        # such a difference can tip a byte's rounding, so the bytes agree within one).
        glove = pair.gloves[hand]
        np.testing.assert_allclose(glove.angles_at(t + 3 * T), glove.angles_at(t), atol=1e-9)
        for later, now in zip(pair.poses_at(hand, t + 3 * T), pair.poses_at(hand, t)):
            np.testing.assert_allclose(later, now, atol=1e-9)
        raw = pair.raw_at(hand, t + 3 * T).astype(int) - pair.raw_at(hand, t)
        assert np.abs(raw).max() <= 1
        np.testing.assert_array_equal(pair.grids_at(T)[hand], pair.grids_at(0.0)[hand])
    # C1 at the loop: the one-sided finite-difference speeds of the wrist and of the joint
    # angles at T (just before) and at 0 (just after) shrink with the step, as a zero
    # velocity's do, while the push's own wrist speed is some 67 mm/s.
    glove = pair.gloves["right"]
    for h in (1e-2, 1e-3):
        for value in (lambda t: pair.poses_at("right", t)[0], glove.angles_at):
            before = (value(T) - value(T - h)) / h
            after = (value(h) - value(0.0)) / h
            assert np.abs(before).max() < 200.0 * h and np.abs(after).max() < 200.0 * h
        # Near the rest the glove's bytes hold still (no rounding edge at the rest pose).
        for t in (h, T - h):
            np.testing.assert_array_equal(pair.raw_at("right", t), pair.raw_at("right", 0.0))
    mid = (pair.poses_at("right", 0.75 + 1e-3)[0] - pair.poses_at("right", 0.75)[0]) / 1e-3
    assert np.abs(mid).max() > 40.0


def test_smooth_levels_closed_form():
    steps = [(0.0, 1.0), (2.0, 2.0), (-1.0, 1.0)]
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 3.5, 4.0])
    # smoothstep x^2 (3 - 2x) of the fraction through each step, from the previous level.
    expected = [0.0, 0.0, 0.0, 2.0 * 0.15625, 1.0, 2.0, 2.0 - 3.0 * 0.5, -1.0]
    np.testing.assert_allclose(smooth_levels(steps, t, loop=False), expected, atol=1e-12)
    np.testing.assert_allclose(smooth_levels(steps, t + 4.0, loop=True)[:-1], expected[:-1],
                               atol=1e-12)
    assert smooth_levels(steps, 9.0, loop=False) == -1.0
    with pytest.raises(ValueError, match="steps"):
        smooth_levels([(0.0, 0.0)], 0.0)
    with pytest.raises(ValueError, match="steps"):
        smooth_levels([], 0.0)


def test_grids_come_through_the_raw_bytes(pair):
    t = np.linspace(0.0, pair.duration, 26)
    grids = pair.grids_at(t)
    for hand in HANDS:
        glove, model = pair.gloves[hand], pair.models[hand]
        raw = pair.raw_at(hand, t)
        assert raw.dtype == np.uint8 and raw.shape == (26, 22)
        position, orientation = pair.poses_at(hand, t)
        # The bytes, through the calibration: exactly the grids.
        np.testing.assert_array_equal(
            grids[hand], model.grid(glove.calibration.angles(raw), position, orientation))
        # The unquantised angles give nearly the same hand (one byte is under a degree).
        exact = model.grid(glove.angles_at(t), position, orientation)
        assert np.abs(exact - grids[hand]).max() < 3.0
    # Another calibration sends other bytes for the same hand.
    other = Calibration(gain=np.full(22, 0.5), offset=np.full(22, 60.0))
    shifted = SimulatedPair(calibrations={"right": other})
    assert not np.array_equal(shifted.raw_at("right", t), pair.raw_at("right", t))
    np.testing.assert_allclose(shifted.grids_at(t)["right"], grids["right"], atol=3.0)


def test_write_log_reads_back_as_the_same_hands(pair, tmp_path):
    path = write_pair_log(pair, tmp_path / "pair.hslog", fps=24)
    assert path == tmp_path / "pair.hslog"
    header = json.loads(path.read_text().splitlines()[0].split(" ", 1)[1])
    assert header["hands"] == ["left", "right"] and header["units"] == "mm"
    times = np.arange(61) / 24.0                     # 2.5 s at 24 fps, the end included
    expected = pair.grids_at(times)
    logs = read_hands(path)
    assert list(logs) == ["left", "right"]
    for hand, log in logs.items():
        np.testing.assert_array_equal(log.times, times)
        model, calibration = Replay(log).hand()
        assert model.handedness == hand
        np.testing.assert_array_equal(calibration.gain, pair.calibrations[hand].gain)
    # Played back through the logs' two-hand replay: the sequence's own grids.
    replay = HandsReplay(path)
    assert replay.hands == ("left", "right")
    assert replay.start == 0.0 and replay.end == pytest.approx(pair.duration)
    for hand, grids in replay.grids_at(times).items():
        np.testing.assert_allclose(grids, expected[hand], atol=1e-9)
    with pytest.raises(FileExistsError):
        write_pair_log(pair, path, fps=24)
    gz = write_pair_log(pair, tmp_path / "take.hslog.gz", fps=10)
    assert {h: len(log) for h, log in read_hands(gz).items()} == {"left": 26, "right": 26}


@pytest.mark.parametrize("kwargs, field", [
    ({"gap_mm": 0.0}, "gap_mm"), ({"gap_mm": float("nan")}, "gap_mm"),
    ({"push_mm": -1.0}, "push_mm"), ({"push_mm": 150.0}, "push_mm"),
    ({"calibrations": {"both": Calibration.default()}}, "calibrations"),
    ({"steps": [(0.0, -1.0)]}, "steps"),
])
def test_bad_arguments_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SimulatedPair(**kwargs)


def test_bad_hand_and_rate(pair, tmp_path):
    with pytest.raises(ValueError, match="hand: expected one of"):
        pair.poses_at("middle", 0.0)
    with pytest.raises(ValueError, match="hand"):
        pair.raw_at("Left", 0.0)
    for fps in (0.0, float("inf")):
        with pytest.raises(ValueError, match="fps"):
            write_pair_log(pair, tmp_path / "x.hslog", fps=fps)


def test_gloves_run_as_live_sources_of_their_hand():
    # A fresh pair: its gloves start their clocks when they start.
    pair = SimulatedPair.default()
    for hand, glove in pair.gloves.items():
        with glove:
            sample = glove.wait_for_sample(timeout=5.0)
        assert sample is not None and sample.hand == hand
        # The first record is the sequence's t = 0: the rest bytes.
        np.testing.assert_array_equal(sample.raw, pair.raw_at(hand, 0.0))
