"""The hand surface against scipy, closed forms and the paper's construction (§3.2)."""

from __future__ import annotations

import numpy as np
import pytest

import handsculpt as hs
from handsculpt import sample
from conftest import random_grid7

# Double precision fits agree with scipy to rounding; the scale of the data is ~100.
TIGHT = 1e-9


def scipy_interpolate():
    """scipy.interpolate, the oracle, imported by the tests that need it: the Windows runtime
    on CPython 3.13 has no scipy (scripts/windows_python.py: its import kills the process under
    wine 8), and the tests that need none still run there."""
    return pytest.importorskip("scipy.interpolate",
                               reason="scipy, the oracle, is not installed (the Windows "
                                      "runtime under wine has none on 3.13)")


def random_parameters(rng: np.random.Generator) -> np.ndarray:
    steps = rng.uniform(0.3, 1.7, size=6)
    p = np.concatenate([[0.0], np.cumsum(steps)])
    p /= p[-1]
    p[-1] = 1.0
    return p


def scipy_interp(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Control points along axis 0 with the paper's end conditions (end slope = end chord slope)."""
    first = (y[1] - y[0]) / (x[1] - x[0])
    last = (y[-1] - y[-2]) / (x[-1] - x[-2])
    spline = scipy_interpolate().make_interp_spline(x, y, k=3,
                                                    bc_type=([(1, first)], [(1, last)]))
    return spline.c


def scipy_control_points(grid: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    rows = np.stack([scipy_interp(v, grid[i]) for i in range(7)])          # (7, 9, 3) along v
    return np.stack([scipy_interp(u, rows[:, n]) for n in range(9)], 1)    # (9, 9, 3) along u


@pytest.mark.parametrize("seed", range(8))
def test_control_points_equal_scipy_for_random_grids_and_parameters(seed):
    rng = np.random.default_rng(seed)
    grid = rng.normal(scale=50.0, size=(7, 7, 3))
    u, v = random_parameters(rng), random_parameters(rng)
    surf = hs.HandSurface(grid, u, v)
    np.testing.assert_allclose(surf.control_points, scipy_control_points(grid, u, v),
                               rtol=0, atol=TIGHT * 100)
    expected_knots = np.r_[[0.0] * 4, u[1:-1], [1.0] * 4]
    np.testing.assert_array_equal(surf.knots_u, expected_knots)
    np.testing.assert_array_equal(surf.knots_v, np.r_[[0.0] * 4, v[1:-1], [1.0] * 4])


def test_paper_end_conditions_on_the_control_net():
    rng = np.random.default_rng(3)
    grid = random_grid7(rng)
    surf = hs.HandSurface(grid)
    # E_0 = J_0 and E_1 = J_0 + (J_1 - J_0) / 3 at the corner rows of P (both directions apply).
    P = surf.control_points
    np.testing.assert_allclose(P[0, 0], grid[0, 0], atol=TIGHT)
    np.testing.assert_allclose(P[8, 8], grid[6, 6], atol=TIGHT)
    np.testing.assert_allclose(P[0, 1], grid[0, 0] + (grid[0, 1] - grid[0, 0]) / 3, atol=TIGHT)
    np.testing.assert_allclose(P[0, 7], grid[0, 6] - (grid[0, 6] - grid[0, 5]) / 3, atol=TIGHT)


@pytest.mark.parametrize("seed", range(4))
def test_interpolates_the_grid_at_the_parameters(seed):
    rng = np.random.default_rng(seed)
    grid = random_grid7(rng)
    u, v = hs.chord_parameters(grid)
    surf = hs.HandSurface(grid, u, v)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    points = surf.evaluate(np.stack([uu.ravel(), vv.ravel()], 1)).reshape(7, 7, 3)
    np.testing.assert_allclose(points, grid, atol=TIGHT)


def test_evaluate_and_derivatives_equal_scipy_bisplev():
    bisplev = scipy_interpolate().bisplev
    rng = np.random.default_rng(7)
    grid = rng.normal(scale=30.0, size=(7, 7, 3))
    u, v = random_parameters(rng), random_parameters(rng)
    surf = hs.HandSurface(grid, u, v)
    tck = lambda axis: (surf.knots_u, surf.knots_v, surf.control_points[..., axis].ravel(), 3, 3)
    uv = rng.uniform(0, 1, size=(50, 2))
    uv[:3] = [[0, 0], [1, 1], [u[2], v[4]]]
    for du, dv in [(0, 0), (1, 0), (0, 1), (1, 1), (2, 0), (0, 2)]:
        ours = surf.evaluate(uv, du=du, dv=dv)
        ref = np.stack([[float(bisplev(a, b, tck(axis), dx=du, dy=dv)) for axis in range(3)]
                        for a, b in uv])
        np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-7, err_msg=f"d{du},{dv}")


def test_a_bilinear_grid_is_reproduced_exactly():
    rng = np.random.default_rng(11)
    c00, c10, c01, c11 = rng.normal(size=(4, 3)) * 40
    u, v = random_parameters(rng), random_parameters(rng)
    def bilinear(a, b):
        a, b = np.asarray(a)[..., None], np.asarray(b)[..., None]
        return (1 - a) * (1 - b) * c00 + a * (1 - b) * c10 + (1 - a) * b * c01 + a * b * c11
    uu, vv = np.meshgrid(u, v, indexing="ij")
    surf = hs.HandSurface(bilinear(uu, vv), u, v)
    uv = rng.uniform(0, 1, size=(200, 2))
    np.testing.assert_allclose(surf.evaluate(uv), bilinear(uv[:, 0], uv[:, 1]), atol=1e-10)


def test_fit_is_affine_invariant():
    rng = np.random.default_rng(5)
    grid = random_grid7(rng)
    A = rng.normal(size=(3, 3))
    t = rng.normal(size=3) * 100
    u, v = random_parameters(rng), random_parameters(rng)
    surf = hs.HandSurface(grid, u, v)
    moved = hs.HandSurface(grid @ A.T + t, u, v)
    np.testing.assert_allclose(moved.control_points, surf.control_points @ A.T + t, atol=1e-9)


def test_refit_keeps_parameters_and_equals_a_fresh_fit():
    rng = np.random.default_rng(9)
    first, second = random_grid7(rng), random_grid7(rng)
    u, v = hs.chord_parameters(first)
    surf = hs.HandSurface(first, u, v)
    view = surf.control_points
    surf.refit(second)
    np.testing.assert_array_equal(surf.params_u, u)
    np.testing.assert_array_equal(surf.control_points, hs.HandSurface(second, u, v).control_points)
    np.testing.assert_array_equal(view, surf.control_points)  # the view follows the refit
    assert not view.flags.writeable


def test_normals_are_unit_and_perpendicular_to_the_partials(surface, rng):
    uv = rng.uniform(0, 1, size=(100, 2))
    n = surface.normals(uv)
    su, sv = surface.evaluate(uv, du=1), surface.evaluate(uv, dv=1)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", n, su), 0, atol=1e-9)
    np.testing.assert_allclose(np.einsum("ij,ij->i", n, sv), 0, atol=1e-9)
    assert np.all(np.einsum("ij,ij->i", n, np.cross(su, sv)) > 0)


def test_palm_centre_is_the_documented_surface_point(surface):
    u, v = surface.params_u, surface.params_v
    assert surface.palm_uv == (u[3], 0.5 * (v[1] + v[2]))
    np.testing.assert_allclose(surface.palm_center, surface.evaluate([surface.palm_uv])[0])
    np.testing.assert_allclose(surface.palm_normal, surface.normals([surface.palm_uv])[0])


def test_uniform_and_chord_parameters():
    u, v = hs.uniform_parameters()
    np.testing.assert_allclose(u, np.arange(7) / 6)
    np.testing.assert_allclose(v, np.arange(7) / 6)
    # Rows spaced 1, 2, 3, ... apart: u_k is the normalised cumulative sum, the same in every column.
    gaps = np.array([1.0, 2.0, 3.0, 1.0, 2.0, 3.0])
    rows = np.concatenate([[0.0], np.cumsum(gaps)])
    i, j = np.meshgrid(rows, np.arange(7.0), indexing="ij")
    grid = np.stack([i, 5 * j, np.zeros_like(i)], -1)
    cu, cv = hs.chord_parameters(grid)
    np.testing.assert_allclose(cu, rows / rows[-1], atol=1e-15)
    np.testing.assert_allclose(cv, np.arange(7) / 6, atol=1e-15)


def test_refit_hand_is_extend_place_and_refit_in_one_call(rng):
    """The live path's one call against its three steps in Python: extend_grid, the affine
    placement (rows: p' = M[:3, :3] p + M[:3, 3]), refit."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    matrix = np.eye(4)
    matrix[:3, :3] = q * 0.001
    matrix[:3, 3] = rng.normal(size=3)
    grid5 = sample.grasp_grid(0.3)
    placed = hs.extend_grid(grid5, 12.0) @ matrix[:3, :3].T + matrix[:3, 3]
    surface = hs.HandSurface(placed, *hs.chord_parameters(placed))
    expected = hs.HandSurface(placed, *hs.chord_parameters(placed))
    moved = sample.grasp_grid(0.9)
    expected.refit(hs.extend_grid(moved, 12.0) @ matrix[:3, :3].T + matrix[:3, 3])
    surface.refit_hand(moved, 12.0, matrix)
    np.testing.assert_allclose(surface.control_points, expected.control_points, rtol=0, atol=1e-12)
    assert np.abs(np.asarray(surface.control_points) -
                  np.asarray(hs.HandSurface(placed, *hs.chord_parameters(placed))
                             .control_points)).max() > 1e-3     # the hand really moved
    before = np.array(surface.control_points)
    for grid, border, m, what in ((np.full((5, 5, 3), np.nan), 12.0, matrix, "grid5"),
                                  (np.zeros((4, 5, 3)), 12.0, matrix, "grid5"),
                                  (moved, 12.0, np.full((4, 4), np.inf), "matrix"),
                                  (moved, 12.0, np.eye(3), "matrix"),
                                  (moved, -1.0, matrix, "border")):
        with pytest.raises(ValueError, match=what):
            surface.refit_hand(grid, border, m)
    np.testing.assert_array_equal(surface.control_points, before)    # a refused call changes nothing
