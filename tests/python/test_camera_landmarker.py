"""camera.landmarker's palm detection only when fewer hands are tracked than looked for, against
MediaPipe's plain IMAGE-mode landmarker (palm detection on every image) as the oracle, on the
shared photos: the same photos with a hand found and the same landmarks, two hands found when two
are in view (a photo beside its mirror image), and a hand lost and found again, or jumping, found
on the frame it comes back. Needs the camera part (OpenCV, MediaPipe) and the model."""

from __future__ import annotations

import cv2
import mediapipe as mp
import numpy as np
import pytest
from mediapipe.tasks.python import vision
from mediapipe.tasks.python.core.base_options import BaseOptions

from handsculpt.camera import find_model
from handsculpt.camera.landmarker import SEARCH_EVERY, Landmarker

import camera_video

SIZE = (640, 480)            # the bench's frame size
# VIDEO mode's landmarks on a held photo move off the IMAGE-mode oracle's (re-cropped around the
# last landmarks: up to 0.056 of the frame's width on photo 4, in the old single landmarker as
# much as in the new). So each photo's largest difference from the oracle is compared, new
# against old; they differ by MediaPipe's frame-to-frame scatter, a hundredth of that.
SCATTER = 0.005
HOLD = 4                      # frames each photo is held


def rgb(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


@pytest.fixture(scope="module")
def photos() -> list[np.ndarray]:
    return [rgb(camera_video.letterbox(cv2.imread(str(p)), SIZE)) for p in camera_video.photos()]


@pytest.fixture(scope="module")
def oracle(photos) -> list[np.ndarray | None]:
    """Each photo's first hand's image landmarks (21, 3) by the IMAGE-mode landmarker, or None."""
    options = vision.HandLandmarkerOptions(
        base_options=BaseOptions(model_asset_path=str(find_model())),
        running_mode=vision.RunningMode.IMAGE, num_hands=2)
    out = []
    with vision.HandLandmarker.create_from_options(options) as landmarker:
        for photo in photos:
            found = landmarker.detect(mp.Image(image_format=mp.ImageFormat.SRGB, data=photo))
            out.append(np.array([[p.x, p.y, p.z] for p in found.hand_landmarks[0]])
                       if found.hand_landmarks else None)
    return out


def run(landmarker: Landmarker, frames, start: float = 0.0) -> list[list]:
    """The detections of each frame, 30 frames/s from `start` s."""
    return [landmarker.detect(frame, start + k / 30.0) for k, frame in enumerate(frames)]


def deviation(found: list, expected: np.ndarray) -> float:
    """The largest x, y difference between `expected` and the nearest of `found`."""
    return min(float(np.abs(d.image[:, :2] - expected[:, :2]).max()) for d in found)


def held_photos(photos, search_every) -> list[list[list]]:
    """Each photo held HOLD frames, one after the other, as in the bench's clip: the detections
    of each photo's frames."""
    frames = [photo for photo in photos for _ in range(HOLD)]
    with Landmarker(hands=2, search_every=search_every) as landmarker:
        found = run(landmarker, frames)
    return [found[k * HOLD:(k + 1) * HOLD] for k in range(len(photos))]


@pytest.fixture(scope="module")
def before(photos):
    """held_photos by the old single landmarker (palm detection on every frame)."""
    return held_photos(photos, None)


@pytest.mark.parametrize("search_every", [SEARCH_EVERY, 1, None])
def test_the_photos_with_a_hand_and_their_landmarks_are_as_before(photos, oracle, before,
                                                                  search_every):
    """A hand on every frame of each photo where the oracle finds one (none where it finds
    none); each photo's largest landmark difference from the oracle as the old landmarker's."""
    assert sum(o is not None for o in oracle) == 8          # the shared photos all have a hand
    now = held_photos(photos, search_every)
    worst = last = 0.0
    for k, expected in enumerate(oracle):
        assert [bool(f) for f in now[k]] == [expected is not None] * HOLD, k
        if expected is None:
            continue
        old = max(deviation(f, expected) for f in before[k])
        new = max(deviation(f, expected) for f in now[k])
        worst = max(worst, abs(new - old))
        assert abs(new - old) < SCATTER, (k, new, old)
        last = max(last, deviation(now[k][-1], before[k][-1][0].image))
    # For the record: the last frames' landmarks differ too (tracking a still photo does not
    # settle: photo 0 swings by 0.004 from frame to frame), and are not checked.
    print(f"search_every={search_every}: largest differences from the old landmarker: "
          f"{worst:.4f} in the largest from the oracle, {last:.4f} on the last frames")


def pair(photo: np.ndarray) -> np.ndarray:
    """The photo squeezed into the frame's left half beside its mirror image."""
    half = camera_video.letterbox(photo, (SIZE[0] // 2, SIZE[1]))
    return np.concatenate([half, half[:, ::-1]], axis=1)


def alone(photo: np.ndarray) -> np.ndarray:
    """pair()'s frame with the mirror image blacked out."""
    out = pair(photo)
    out[:, SIZE[0] // 2:] = 0
    return out


TWO_HAND_PHOTO = 6           # as test_camera_tracker's: found beside its mirror image


def test_two_hands_in_view_are_both_found(photos):
    frames = [pair(photos[TWO_HAND_PHOTO])] * 12
    with Landmarker(hands=2) as landmarker:
        found = run(landmarker, frames)
    assert [len(f) for f in found] == [2] * len(frames)
    xs = sorted(float(d.image[:, 0].mean()) for d in found[-1])
    assert xs[0] < 0.5 < xs[1]                  # one hand in each half


def test_a_second_hand_entering_is_found_within_search_every_frames(photos):
    one, two = alone(photos[TWO_HAND_PHOTO]), pair(photos[TWO_HAND_PHOTO])
    frames = [one] * 5 + [two] * (SEARCH_EVERY + 2)
    with Landmarker(hands=2) as landmarker:
        counts = [len(f) for f in run(landmarker, frames)]
    assert counts[:5] == [1] * 5
    entered = counts.index(2)
    assert 5 <= entered < 5 + SEARCH_EVERY
    assert counts[entered:] == [2] * (len(frames) - entered)


def test_one_hand_in_view_is_tracked_without_searching_every_frame(photos):
    frames = [photos[0]] * (3 * SEARCH_EVERY)
    with Landmarker(hands=2) as landmarker:
        assert all(len(f) == 1 for f in run(landmarker, frames))
        searches = landmarker.searches
    with Landmarker(hands=2, search_every=None) as landmarker:
        run(landmarker, frames)
        assert landmarker.searches == len(frames)
    # The first frame, its own landmarker's first detection, then one every SEARCH_EVERY.
    assert searches <= 2 + len(frames) // SEARCH_EVERY


@pytest.mark.parametrize("hands", [1, 2])
def test_a_hand_lost_and_found_again_is_found_on_the_frame_it_returns(photos, hands):
    photo, blank = photos[0], np.full_like(photos[0], 128)
    frames = [photo] * 5 + [blank] * 5 + [photo] * 3
    with Landmarker(hands=hands) as landmarker:
        counts = [len(f) for f in run(landmarker, frames)]
    assert counts == [1] * 5 + [0] * 5 + [1] * 3


@pytest.mark.parametrize("hands", [1, 2])
def test_a_hand_that_jumps_is_found_on_the_frame_it_jumps(photos, hands):
    """Tracking looks where the hand was: the hand in the left half, then at once in the right
    half (mirrored), is found again on that frame, not one frame later."""
    photo = photos[TWO_HAND_PHOTO]
    left = alone(photo)
    right = np.zeros_like(left)
    right[:, SIZE[0] // 2:] = pair(photo)[:, SIZE[0] // 2:]
    frames = [left] * 5 + [right] * 3
    with Landmarker(hands=hands) as landmarker:
        found = run(landmarker, frames)
    assert [len(f) for f in found] == [1] * 8
    assert float(found[5][0].image[:, 0].mean()) > 0.5


@pytest.mark.parametrize("option, value, message", [
    ("hands", 0, "hands: expected at least 1, got 0"),
    ("search_every", 0, "search_every: expected at least 1 or None, got 0"),
])
def test_bad_options_are_refused(option, value, message):
    with pytest.raises(ValueError, match=message):
        Landmarker(**{option: value})
