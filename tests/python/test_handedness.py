"""Chirality from the joints (handsculpt.handedness) and the importers' HandednessWarning, on the
hand model's own hands: a right hand, its mirror image (a left hand), known rotations."""

import warnings

import numpy as np
import pytest

import handsculpt as hs
from handsculpt.hand import HandModel
from handsculpt.handedness import (MIN_CURL, chirality, finger_curl, hand_normal,
                                   palm_normal)
from handsculpt.logs import LogWarning
from handsculpt.logs.importers.handedness_check import (HandednessWarning, check_handedness,
                                              geometry_handedness)
from joint_hands import model_grid, rotation

CURLED = ("cup", "grasp", "pinch", "point", "fist")
MIRROR = np.diag([-1.0, 1.0, 1.0])


@pytest.mark.parametrize("gesture", CURLED)
def test_a_curled_right_hand_is_right_and_its_mirror_image_is_left(gesture):
    right = model_grid("right", gesture)
    assert chirality(right) == "right"
    assert chirality(right @ MIRROR) == "left"
    assert chirality(model_grid("left", gesture)) == "left"     # the model's own left hand


def test_chirality_survives_any_rotation_and_flips_with_any_reflection():
    rng = np.random.default_rng(7)
    grids = np.array([model_grid("right", g) for g in CURLED])
    for _ in range(20):
        r = rotation(rng.normal(size=3), rng.uniform(0, 360))
        moved = grids @ r.T + rng.normal(scale=300, size=3)
        assert (chirality(moved) == "right").all()
        plane = rng.normal(size=3)
        plane /= np.linalg.norm(plane)
        reflect = np.eye(3) - 2 * np.outer(plane, plane)      # any mirror, not only x -> -x
        assert (chirality(moved @ reflect.T) == "left").all()


def test_a_flat_hand_is_undetermined_by_curl_but_not_by_a_palm_normal():
    flat = model_grid("right", "flat")
    assert abs(finger_curl(flat)) < MIN_CURL and chirality(flat) == ""
    # The model's palm is +z for both hands; the device normal decides.
    assert chirality(flat, [0.0, 0.0, 1.0]) == "right"
    assert chirality(flat @ MIRROR, [0.0, 0.0, 1.0]) == "left"
    assert chirality(flat, [0.0, 0.0, -1.0]) == "left"
    assert chirality(flat, [1.0, 0.0, 0.0]) == ""              # in the palm plane: no cue
    assert chirality(np.zeros((5, 5, 3))) == ""                # degenerate: no palm


def test_hand_normal_has_the_sign_of_the_cores_surface_normal():
    for handedness in ("right", "left"):
        model = HandModel(handedness)
        grid = model_grid(handedness, "cup")
        g7 = hs.extend_grid(grid, 15.0)
        surface = hs.HandSurface(g7, *hs.chord_parameters(g7))
        n, ok = hand_normal(grid)
        assert ok and float(n @ np.asarray(surface.palm_normal)) > 0.9
        # Out of the palm: +z in the hand frame for both hands.
        towards = palm_normal(grid, handedness)
        assert towards[2] > 0.9
        assert np.allclose(towards, model.palm_sign * n)


def test_a_declared_wrong_hand_warns_naming_the_frames():
    grids = np.array([model_grid("right", "grasp")] * 10)
    grids[[3, 7]] = grids[[3, 7]] @ MIRROR
    frames = np.arange(100, 110)
    with pytest.warns(HandednessWarning, match=r"rec\.json: hand declared right.* 2 of 10 "
                      r"frames .*frames 103, 107$"):
        assert check_handedness("rec.json", grids, "right", frames, source="declared") == 2
    assert issubclass(HandednessWarning, LogWarning)
    with pytest.warns(HandednessWarning, match=r"labelled left.* 8 of 10 .*100, 101, 102, "
                      r"104, 105, \.\.\.$"):
        check_handedness("rec.json", grids, "left", frames, source="data")
    assert geometry_handedness(grids) == "right"
    assert geometry_handedness(grids[[3, 7]]) == "left"
    assert geometry_handedness(np.array([model_grid("right", "flat")])) is None


def test_a_matching_hand_does_not_warn():
    grids = np.array([model_grid("left", g) for g in CURLED + ("flat",)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_handedness("rec.json", grids, "left", range(6), source="declared") == 0
