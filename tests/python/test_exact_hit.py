"""The exact hit (refine=True) against an independent reference: the first point of the spline
surface along each ray, found on a 160x160 tessellation and polished by Newton's method
(reference_hit.py, numpy and scipy only), on flat, curled, grasping, folded and noisy hands, with
P_c in front, behind, at infinity (parallel), 5 degrees above the palm's plane (grazing rays) and
0.1 mm from the palm."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import handsculpt as hs
from reference_hit import HANDS, Case, compare, setup

MODES = ("front", "behind", "parallel", "grazing", "near")
CASES = [Case(f"{hand}-{mode}", hand, mode) for hand in HANDS for mode in MODES]
VERTICES = 1500


@pytest.fixture(scope="module")
def outcomes():
    return {case.name: compare(case, VERTICES) for case in CASES}


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_every_vertex_the_paper_maps_stays_mapped_and_the_rest_pose_is_exact(outcomes, case):
    o = outcomes[case.name]
    assert o.paper_mapped > 0.1 * o.vertices
    assert o.lost == 0, f"{o.lost} vertices the paper's triangles map are unmapped"
    assert o.rest_error <= 1e-5, o
    # Rays that meet the spline surface are mapped (a handful may slip between the chords of
    # the core's tessellation at a silhouette, where the reference's finer one still catches them).
    assert o.reference_unmapped <= max(2, 0.002 * o.reference_hits), o


@pytest.mark.parametrize("hand", HANDS)
def test_the_exact_hit_is_the_first_point_of_the_surface_on_the_ray(outcomes, hand):
    mine = [outcomes[c.name] for c in CASES if c.hand == hand]
    compared = sum(o.compared for o in mine)
    disagree = sum(o.disagree for o in mine)
    assert compared > 2000
    assert disagree <= 0.001 * compared, f"{disagree} of {compared} hit another point"


def test_counts_add_up_and_survive_a_round_trip(rng):
    surface, proj, points, _ = setup(Case("noisy-front", "noisy", "front"), 3000)
    b = hs.bind(points, surface, proj)
    assert b.exact_count + b.fallback_count == b.mapped_count
    assert b.mapped_count + b.unmapped_count == len(b)
    assert b.fallback_count > 0 and len(b.correction_index) >= b.fallback_count
    assert set(b.fallback_index) <= set(b.correction_index)  # central: each fallback corrected
    restored = hs.Binding.from_arrays(**b.to_arrays())
    for field in ("uv", "distance", "weight", "mapped", "correction_index", "correction",
                  "fallback_index"):
        np.testing.assert_array_equal(getattr(restored, field), getattr(b, field))
    grid = np.asarray(surface.grid) + rng.normal(scale=2.0, size=(7, 7, 3))
    surface.refit(grid)
    np.testing.assert_array_equal(hs.deform(restored, points, surface, proj),
                                  hs.deform(b, points, surface, proj))


def test_a_fallback_vertex_moves_with_the_hand_without_a_jump():
    """A fallback vertex follows its nearest hit: when the hand moves a little it moves a little,
    like its exact neighbours (no spike), and at the bind pose it is exactly where it was."""
    surface, proj, points, size = setup(Case("noisy-front", "noisy", "front"), 3000)
    b = hs.bind(points, surface, proj)
    rest = hs.deform(b, points, surface, proj)
    np.testing.assert_allclose(rest, points, atol=1e-5 * size)
    grid = np.asarray(surface.grid).copy()
    grid[..., 2] += 1.0  # the whole hand 1 mm along z
    surface.refit(grid)
    moved = hs.deform(b, points, surface, proj) - points
    fb = b.fallback_index
    w = b.weight[fb]
    # Each moves by at most its weight times a few times the hand's motion.
    assert np.all(np.linalg.norm(moved[fb], axis=1) <= 3.0 * w + 1e-4)


def test_a_centre_near_the_hand_warns_and_keeps_the_bind_pose():
    surface, proj, points, size = setup(Case("curled-near", "curled", "near"), 2000)
    with pytest.warns(hs.ProjectionWarning, match=r"P_c is 0\.1\d* from the hand surface"):
        b = hs.bind(points, surface, proj)
    assert b.center_clearance == pytest.approx(0.1, abs=0.02)
    np.testing.assert_allclose(hs.deform(b, points, surface, proj), points, atol=1e-5 * size)
    far = hs.CentralProjection.from_palm(surface, 250.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", hs.ProjectionWarning)
        b = hs.bind(points, surface, far)
    assert b.center_clearance > 100.0  # the fingers curl towards P_c, 250 mm from the palm
    assert hs.bind(points, surface, hs.ParallelProjection.from_palm(surface)).center_clearance \
        == np.inf
