"""The camera source's pure parts, against closed-form answers: the pinhole placement (synthetic
hands from the hand model at known places), the One Euro filter (a ramp's lag and a step), the
Left/Right convention (a known left and right hand, mirrored or not), and where the model is
found. No OpenCV or MediaPipe needed."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from handsculpt.camera import model as camera_model
from handsculpt.camera.hands import Call, hand_from_label, resolve, unmirror
from handsculpt.camera.placement import (DEFAULT_FOV_DEG, MIN_DEPTH_MM, focal_length_px, place_hand,
                                         project, reference_length_mm, skeleton_length)
from handsculpt.camera.smoothing import OneEuroFilter
from handsculpt.hand import HandModel, gesture_angles
from handsculpt.rotations import quaternion_to_matrix

SIZE = (640, 480)
FLIP = np.array([1.0, -1.0, -1.0])          # camera frame <-> MediaPipe's axes


def model_hand(gesture: str = "cup", handedness: str = "right") -> np.ndarray:
    """(21, 3) mediapipe21 points of the hand model, hand frame, mm."""
    joints = HandModel(handedness=handedness).joints(gesture_angles(gesture))
    return np.concatenate([joints["wrist"][None], joints["grid"][:, 1:].reshape(20, 3)])


def random_rotation(rng) -> np.ndarray:
    q = rng.normal(size=4)
    return quaternion_to_matrix(q / np.linalg.norm(q))


def in_view(rng, points: np.ndarray, depth: float) -> np.ndarray:
    """The hand turned at random, its centre at `depth` mm in front of the camera, off-axis."""
    centred = points - points.mean(axis=0)
    lateral = rng.uniform(-0.3, 0.3, size=2) * depth
    return centred @ random_rotation(rng).T + np.array([*lateral, -depth])


def mediapipe_view(placed: np.ndarray, fov: float = DEFAULT_FOV_DEG):
    """What MediaPipe would give for a hand at `placed` (camera frame, mm): world landmarks
    (metres, hand-centred, MediaPipe's axes) and image landmarks (fractions)."""
    world = (placed - placed.mean(axis=0)) * FLIP / 1000.0
    return world, project(placed, SIZE, fov)


def test_focal_length_closed_form():
    assert focal_length_px(640, 90.0) == pytest.approx(320.0)
    assert focal_length_px(640, 60.0) == pytest.approx(320.0 * math.sqrt(3.0))
    with pytest.raises(ValueError, match="fov_deg"):
        focal_length_px(640, 0.0)


@pytest.mark.parametrize("depth", [250.0, 500.0, 1000.0, 2000.0])
def test_placement_recovers_a_known_hand_exactly(rng, depth):
    for _ in range(5):
        truth = in_view(rng, model_hand(), depth)
        world, image = mediapipe_view(truth)
        np.testing.assert_allclose(place_hand(world, image, SIZE), truth, atol=1e-6 * depth)
        # With the known size imposed (here the true one) nothing changes.
        placed = place_hand(world, image, SIZE, skeleton_mm=skeleton_length(truth))
        np.testing.assert_allclose(placed, truth, atol=1e-6 * depth)


def test_placement_with_another_field_of_view_and_image_size(rng):
    truth = in_view(rng, model_hand("fist"), 700.0)
    world = (truth - truth.mean(axis=0)) * FLIP / 1000.0
    image = project(truth, (1280, 720), 75.0)
    np.testing.assert_allclose(place_hand(world, image, (1280, 720), 75.0), truth, atol=1e-6)


def test_moving_the_hand_closer_moves_the_grid_closer(rng):
    hand = in_view(rng, model_hand(), 800.0)
    near = hand * 0.5                         # the same hand half as far, on the same rays
    for points in (hand, near):
        world, image = mediapipe_view(points)
        np.testing.assert_allclose(place_hand(world, image, SIZE), points, atol=1e-6)
    assert place_hand(*mediapipe_view(near), SIZE)[:, 2].mean() > -450.0


def placement_errors(rng, depth, pixel_noise=0.0, scale_error=0.0, fov_error=0.0, n=40):
    """Mean distance (mm) between the placed and the true joints."""
    errors = []
    for _ in range(n):
        truth = in_view(rng, model_hand(rng.choice(["flat", "cup", "fist", "pinch"])), depth)
        world, image = mediapipe_view(truth)
        world = world * (1.0 + scale_error)
        image = image + rng.normal(scale=pixel_noise, size=image.shape) / np.array(SIZE)
        placed = place_hand(world, image, SIZE, DEFAULT_FOV_DEG + fov_error,
                            skeleton_mm=skeleton_length(truth) * (1.0 + scale_error))
        errors.append(np.linalg.norm(placed - truth, axis=1).mean())
    return float(np.mean(errors))


def test_placement_error_under_noise(rng):
    # 1 px of landmark noise at 640x480: a few mm at half a metre, growing with the depth
    # squared (the hand spans fewer pixels).
    assert placement_errors(rng, 500.0, pixel_noise=1.0) < 10.0
    assert placement_errors(rng, 1000.0, pixel_noise=1.0) < 40.0
    # A hand 5 % larger than told is placed 5 % too far: ~5 % of the depth.
    err = placement_errors(rng, 600.0, scale_error=0.05)
    assert 0.03 * 600.0 < err < 0.07 * 600.0
    # A field of view 5 degrees off: mostly depth, about 9 % at 60 degrees.
    assert placement_errors(rng, 600.0, fov_error=5.0) < 0.12 * 600.0


def test_a_hand_behind_the_camera_is_not_placed():
    truth = model_hand() - model_hand().mean(axis=0) + [0.0, 0.0, 500.0]   # behind: z > 0
    world, image = mediapipe_view(truth)
    assert place_hand(world, image, SIZE) is None


def test_mediapipes_own_scale_is_replaced_by_the_hands(rng):
    """MediaPipe's world landmarks 20 % too small: scaled so their finger bones sum to
    skeleton_mm, the hand is placed where it is (on MediaPipe's scale alone, 20 % too near)."""
    truth = in_view(rng, model_hand("cup"), 600.0)
    world, image = mediapipe_view(truth)
    placed = place_hand(world * 0.8, image, SIZE, skeleton_mm=skeleton_length(truth))
    np.testing.assert_allclose(placed, truth, atol=1e-6 * 600.0)
    assert skeleton_length(placed) == pytest.approx(skeleton_length(truth))
    own = place_hand(world * 0.8, image, SIZE)
    assert own[:, 2].mean() == pytest.approx(0.8 * truth[:, 2].mean(), rel=1e-6)


def test_a_hand_partly_nearer_than_the_minimum_depth_is_not_placed():
    """Every joint in front of the camera, the nearest 25 mm from it (under MIN_DEPTH_MM), the
    farthest some 200 mm: not a hand in view; 100 mm farther it is placed."""
    centred = model_hand() - model_hand().mean(axis=0)
    long_axis = int(np.argmax(np.ptp(centred, axis=0)))
    centred = centred[:, [a for a in range(3) if a != long_axis] + [long_axis]]   # length along z
    depth = 25.0 + centred[:, 2].max()
    truth = centred - [0.0, 0.0, depth]
    assert -truth[:, 2].min() > 2 * MIN_DEPTH_MM > 0 < -truth[:, 2].max() < MIN_DEPTH_MM
    assert place_hand(*mediapipe_view(truth), SIZE) is None
    farther = truth - [0.0, 0.0, 100.0]
    np.testing.assert_allclose(place_hand(*mediapipe_view(farther), SIZE), farther, atol=1e-6)


def test_reference_length_is_the_model_fingers():
    from handsculpt.loginfo import model_finger_lengths
    assert reference_length_mm() == pytest.approx(sum(model_finger_lengths().values()), rel=1e-9)
    assert reference_length_mm(1.1) == pytest.approx(1.1 * reference_length_mm())


# --- the One Euro filter ------------------------------------------------------------------------

def lag_of_ramp(filt: OneEuroFilter, speed: float, rate: float = 1000.0, seconds: float = 3.0):
    times = np.arange(0.0, seconds, 1.0 / rate)
    out = np.array([filt.filter(t, speed * t) for t in times])
    return (speed * times[-1] - out[-1]) / speed       # seconds behind


@pytest.mark.parametrize("speed", [0.0001, 100.0, 300.0, 1000.0])
def test_ramp_lag_is_one_over_two_pi_cutoff(speed):
    filt = OneEuroFilter(min_cutoff=1.5, beta=0.01)
    expected = 1.0 / (2.0 * math.pi * (1.5 + 0.01 * speed))
    assert lag_of_ramp(filt, speed) == pytest.approx(expected, rel=0.02)


def test_step_response_is_fast_and_does_not_overshoot():
    rate, filt = 30.0, OneEuroFilter(min_cutoff=1.5, beta=0.01)
    times = np.arange(0.0, 2.0, 1.0 / rate)
    values = np.where(times >= 1.0, 100.0, 0.0)
    out = np.array([filt.filter(t, v) for t, v in zip(times, values)])
    assert np.all(out[times < 1.0] == 0.0)
    assert np.all(np.diff(out) >= -1e-12) and out.max() <= 100.0
    # The speed term opens the filter: half the step within two frames (a plain 1.5 Hz low-pass
    # needs ln 2 / (2 pi 1.5) s = 74 ms, three frames at 30 Hz).
    half = times[np.argmax(out >= 50.0)] - 1.0
    assert half <= 2.0 / rate + 1e-9


def test_filter_on_arrays_reset_and_repeated_time():
    filt = OneEuroFilter()
    first = np.arange(63.0).reshape(21, 3)
    np.testing.assert_array_equal(filt.filter(0.0, first), first)
    later = filt.filter(0.1, first + 10.0)
    assert later.shape == (21, 3) and np.all((later > first) & (later < first + 10.0))
    np.testing.assert_array_equal(filt.filter(0.1, first + 50.0), later)   # time not advancing
    filt.reset()
    np.testing.assert_array_equal(filt.filter(5.0, first + 99.0), first + 99.0)
    with pytest.raises(ValueError, match="min_cutoff"):
        OneEuroFilter(min_cutoff=0.0)


# --- left and right -----------------------------------------------------------------------------

@pytest.mark.parametrize("handedness", ["left", "right"])
def test_label_convention_and_the_geometry_check(rng, handedness):
    other = {"left": "right", "right": "left"}[handedness]
    seen = in_view(rng, model_hand("fist", handedness), 600.0)          # a curled hand
    # Frames as taken: the label is the hand; a wrong label is overruled by the geometry.
    assert hand_from_label(handedness.title(), seen, mirrored=False) == (handedness, True)
    assert hand_from_label(other.title(), seen, mirrored=False) == (handedness, False)
    # Mirrored frames show the other hand: MediaPipe calls it that; flipped back it is ours.
    mirrored_view = seen * [-1.0, 1.0, 1.0]
    assert hand_from_label(other.title(), unmirror(mirrored_view, True), mirrored=True) == \
        (handedness, True)
    # A flat hand has no geometric say: the label stands.
    flat = in_view(rng, model_hand("flat", handedness), 600.0)
    assert hand_from_label(other.title(), flat, mirrored=False) == (other, True)
    with pytest.raises(ValueError, match="handedness label"):
        hand_from_label("Both", seen, mirrored=False)


def test_unmirror_flips_x_back_and_only_when_mirrored(rng):
    seen = in_view(rng, model_hand("fist"), 600.0)
    np.testing.assert_array_equal(unmirror(seen, True), seen * [-1.0, 1.0, 1.0])
    np.testing.assert_array_equal(unmirror(unmirror(seen, True), True), seen)
    assert unmirror(seen, False) is seen


def test_resolve_a_shape_that_decided_beats_a_label_that_agreed():
    """Two detections named the left hand: one by its shape against its label, one by its label
    on a flat hand. The shape is the stronger evidence, whatever MediaPipe's order."""
    shape = Call("left", agreed=False, shape=True, index=1)
    label = Call("left", agreed=True, shape=False, index=0)
    for calls in ([shape, label], [label, shape]):
        kept, dropped = resolve(calls)
        assert kept == {"left": shape} and dropped == [label]


# --- the model file and the packages ------------------------------------------------------------

def test_find_model_env_package_and_missing(tmp_path, monkeypatch):
    task = tmp_path / "hand_landmarker.task"
    task.write_bytes(b"x")
    monkeypatch.setenv(camera_model.MODEL_ENV, str(task))
    assert camera_model.find_model() == task
    monkeypatch.setenv(camera_model.MODEL_ENV, str(tmp_path / "none.task"))
    with pytest.raises(FileNotFoundError, match="HANDSCULPT_HAND_MODEL"):
        camera_model.find_model()
    monkeypatch.delenv(camera_model.MODEL_ENV)
    monkeypatch.setattr(camera_model, "_package_model", lambda: tmp_path / "data" / "x.task")
    with pytest.raises(FileNotFoundError, match="scripts/setup.*build_hand_model.py"):
        camera_model.find_model()


def test_missing_packages_give_one_clear_import_error(monkeypatch):
    for name in ("cv2", "mediapipe"):
        monkeypatch.setitem(sys.modules, name, None)         # import NAME -> ImportError
    with pytest.raises(ImportError, match="the camera part is not installed: missing "
                                          "opencv-python-headless .*; mediapipe .*scripts/setup"):
        camera_model.require_packages()
