"""The earlier method (paper §2): Bezier hand surface, base plane, blended extrusion."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

import handsculpt as hs
from conftest import curved_grid7

# float32 positions of coordinates up to ~300 mm: a few float32 ulps.
POSITION_TOL = 2e-3


def bernstein(t: np.ndarray, degree: int = 6) -> np.ndarray:
    """(len(t), degree + 1) Bernstein values, summed by hand."""
    t = np.asarray(t, dtype=float)[:, None]
    i = np.arange(degree + 1)[None, :]
    c = np.array([comb(degree, k) for k in range(degree + 1)], dtype=float)[None, :]
    return c * t**i * (1 - t) ** (degree - i)


def bernstein_d(t: np.ndarray) -> np.ndarray:
    """d/dt of the degree-6 Bernstein polynomials: 6 (B_{i-1,5} - B_{i,5})."""
    b5 = bernstein(t, 5)
    pad = np.zeros((len(b5), 1))
    return 6.0 * (np.hstack([pad, b5]) - np.hstack([b5, pad]))


def numpy_frame(grid: np.ndarray, uv: np.ndarray):
    bu, bv = bernstein(uv[:, 0]), bernstein(uv[:, 1])
    du, dv = bernstein_d(uv[:, 0]), bernstein_d(uv[:, 1])
    h = np.einsum("ki,kj,ijx->kx", bu, bv, grid)
    hu = np.einsum("ki,kj,ijx->kx", du, bv, grid)
    hv = np.einsum("ki,kj,ijx->kx", bu, dv, grid)
    n = np.cross(hu, hv)
    return h, hu, hv, n / np.linalg.norm(n, axis=1, keepdims=True)


def rotation(rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def flat_grid(rng: np.random.Generator) -> np.ndarray:
    """A flat, evenly spaced (parallelogram) 7x7 grid in a tilted plane: a hand held flat."""
    i, j = np.meshgrid(np.arange(7.0), np.arange(7.0), indexing="ij")
    a, b = np.array([22.0, 3.0, 0.0]), np.array([4.0, 27.0, 0.0])  # not orthogonal
    local = i[..., None] * a + j[..., None] * b
    return local @ rotation(rng).T + np.array([10.0, -40.0, 25.0])


def bent(grid: np.ndarray, normal: np.ndarray, amount: float = 30.0) -> np.ndarray:
    """The grid with its fingers curled along `normal` (quadratic in the column)."""
    j = np.arange(7.0)[None, :, None]
    i = np.arange(7.0)[:, None, None]
    return grid + amount * ((j / 6.0) ** 2 + 0.3 * (i / 6.0 - 0.5) ** 2) * normal


def cloud(grid: np.ndarray, rng: np.random.Generator, n: int, inside: bool = True):
    """Points above and below the flat grid's parallelogram (inside: strictly within it)."""
    lo, hi = (0.02, 0.98) if inside else (-0.5, 1.5)
    s = rng.uniform(lo, hi, size=(n, 2)) * 6.0
    o, a, b = grid[0, 0], grid[1, 0] - grid[0, 0], grid[0, 1] - grid[0, 0]
    normal = np.cross(a, b) / np.linalg.norm(np.cross(a, b))
    heights = rng.uniform(-40.0, 60.0, size=(n, 1))
    return (o + s[:, :1] * a + s[:, 1:] * b + heights * normal).astype(np.float32)


# ---- the Bezier surface ------------------------------------------------------------------------


def test_bezier_closed_form():
    # J(i, j) = (i, j, i^2): H(u, v) = (6u, 6v, 6u + 30u^2) (binomial moments).
    i, j = np.meshgrid(np.arange(7.0), np.arange(7.0), indexing="ij")
    grid = np.stack([i, j, i**2], axis=-1)
    s = hs.BezierHandSurface(grid)
    uv = np.array([[0.0, 0.0], [0.25, 0.7], [0.5, 0.5], [0.9, 0.1], [1.0, 1.0]])
    u, v = uv[:, 0], uv[:, 1]
    np.testing.assert_allclose(s.evaluate(uv), np.stack([6 * u, 6 * v, 6 * u + 30 * u**2], 1),
                               atol=1e-12)
    np.testing.assert_allclose(s.evaluate(uv, du=1), np.stack([6 + 0 * u, 0 * u, 6 + 60 * u], 1),
                               atol=1e-11)
    np.testing.assert_allclose(s.evaluate(uv, du=2)[:, 2], 60.0, atol=1e-10)
    n = np.stack([-6 * (6 + 60 * u), 0 * u, 36 + 0 * u], 1)
    np.testing.assert_allclose(s.normals(uv), n / np.linalg.norm(n, axis=1, keepdims=True),
                               atol=1e-12)


def test_bezier_matches_numpy_bernstein_sums(rng):
    grid = curved_grid7(0.6)
    s = hs.BezierHandSurface(grid)
    uv = rng.uniform(0, 1, size=(200, 2))
    h, hu, hv, n = numpy_frame(grid, uv)
    np.testing.assert_allclose(s.evaluate(uv), h, atol=1e-9)
    np.testing.assert_allclose(s.evaluate(uv, du=1), hu, atol=1e-8)
    np.testing.assert_allclose(s.evaluate(uv, dv=1), hv, atol=1e-8)
    np.testing.assert_allclose(s.normals(uv), n, atol=1e-10)
    np.testing.assert_array_equal(s.control_points, grid)


def test_bezier_interpolates_corners_only(rng):
    grid = curved_grid7(0.5)
    s = hs.BezierHandSurface(grid)
    corners = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    np.testing.assert_allclose(s.evaluate(corners), grid[[0, 6, 0, 6], [0, 0, 6, 6]], atol=1e-12)
    # An interior grid point is a control point, not interpolated (the surface is curved).
    assert np.linalg.norm(s.evaluate(np.array([[0.5, 0.5]]))[0] - grid[3, 3]) > 1e-3


def test_flat_grid_gives_a_plane(rng):
    # Any coplanar control net (not evenly spaced) gives a surface in that plane.
    base = rotation(rng)
    local = np.concatenate([rng.uniform(-80, 80, size=(7, 7, 2)), np.zeros((7, 7, 1))], -1)
    i, j = np.meshgrid(np.arange(7.0), np.arange(7.0), indexing="ij")
    local[..., 0] += 25 * i
    local[..., 1] += 25 * j
    grid = local @ base.T + 5.0
    s = hs.BezierHandSurface(grid)
    uv = rng.uniform(0, 1, size=(300, 2))
    plane_n = base[:, 2]
    np.testing.assert_allclose((s.evaluate(uv) - 5.0) @ plane_n, 0.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(s.normals(uv) @ plane_n), 1.0, atol=1e-9)


# ---- binding -----------------------------------------------------------------------------------


def test_base_plane_and_orientation(rng):
    grid = flat_grid(rng)
    b = hs.bind_earlier(np.zeros((0, 3), np.float32), grid)
    n0 = b.base_normal
    np.testing.assert_allclose(np.linalg.norm(n0), 1.0, atol=1e-12)
    np.testing.assert_allclose(b.base_origin, grid.reshape(-1, 3).mean(0), atol=1e-9)
    # Least squares (SVD) normal, oriented like the new method's palm normal.
    _, _, vt = np.linalg.svd(grid.reshape(-1, 3) - grid.reshape(-1, 3).mean(0))
    np.testing.assert_allclose(abs(n0 @ vt[2]), 1.0, atol=1e-12)
    palm = hs.HandSurface(grid, *hs.uniform_parameters()).palm_normal
    assert n0 @ palm > 0.99
    # The same for a noisy, nearly flat hand; the normal is the SVD one.
    noisy = grid + rng.normal(scale=1.0, size=grid.shape)
    b2 = hs.bind_earlier(np.zeros((0, 3), np.float32), noisy)
    _, _, vt = np.linalg.svd(noisy.reshape(-1, 3) - noisy.reshape(-1, 3).mean(0))
    np.testing.assert_allclose(abs(b2.base_normal @ vt[2]), 1.0, atol=1e-12)
    palm2 = hs.HandSurface(noisy, *hs.uniform_parameters()).palm_normal
    assert b2.base_normal @ palm2 > 0


def test_parameters_and_distance(rng):
    grid = flat_grid(rng)
    o, a, b_ = grid[0, 0], grid[6, 0] - grid[0, 0], grid[0, 6] - grid[0, 0]
    uv = rng.uniform(0.01, 0.99, size=(100, 2))
    d = rng.uniform(-30, 30, size=100)
    b = hs.bind_earlier(np.zeros((0, 3), np.float32), grid)
    verts = (o + uv[:, :1] * a + uv[:, 1:] * b_ + d[:, None] * b.base_normal).astype(np.float32)
    b = hs.bind_earlier(verts, grid)
    assert b.mapped.all() and b.mapped_count == 100
    np.testing.assert_allclose(b.uv, uv, atol=2e-5)
    np.testing.assert_allclose(b.distance, d, atol=2e-4)
    assert not b.uv.flags.writeable and not b.distance.flags.writeable


# ---- deformation: the flat-hand closed forms ---------------------------------------------------


@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.5, 1.0])
def test_rest_pose_returns_every_vertex(rng, alpha):
    grid = flat_grid(rng)
    verts = cloud(grid, rng, 2000, inside=False)
    b = hs.bind_earlier(verts, grid)
    assert 0 < b.mapped_count < len(verts)
    out = hs.deform_earlier(b, verts, grid, alpha=alpha)
    assert out.dtype == np.float32 and out.shape == verts.shape
    np.testing.assert_allclose(out, verts, atol=POSITION_TOL)


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_translation_along_n0_moves_by_t(rng, alpha):
    grid = flat_grid(rng)
    verts = cloud(grid, rng, 1000, inside=False)
    b = hs.bind_earlier(verts, grid)
    t = 37.5
    out = hs.deform_earlier(b, verts, grid + t * b.base_normal, alpha=alpha)
    m = b.mapped
    np.testing.assert_allclose(out[m] - verts[m], np.broadcast_to(t * b.base_normal, (m.sum(), 3)),
                               atol=POSITION_TOL)
    np.testing.assert_array_equal(out[~m], verts[~m])


def test_alpha_one_extrudes_along_n0(rng):
    grid = flat_grid(rng)
    verts = cloud(grid, rng, 500)
    b = hs.bind_earlier(verts, grid)
    now = bent(grid, b.base_normal) + rng.normal(scale=2.0, size=grid.shape)
    out = hs.deform_earlier(b, verts, now, alpha=1.0)
    h, _, _, _ = numpy_frame(now, b.uv.astype(float))
    expected = h + b.distance[:, None].astype(float) * b.base_normal
    np.testing.assert_allclose(out, expected, atol=POSITION_TOL)
    # The displacement from the surface point is exactly along N0.
    off = out - h
    resid = off - (off @ b.base_normal)[:, None] * b.base_normal
    assert np.abs(resid).max() < POSITION_TOL


def test_alpha_zero_follows_surface_normal(rng):
    grid = flat_grid(rng)
    verts = cloud(grid, rng, 500)
    b = hs.bind_earlier(verts, grid)
    now = bent(grid, b.base_normal, 45.0)
    out = hs.deform_earlier(b, verts, now, alpha=0.0)
    h, _, _, n = numpy_frame(now, b.uv.astype(float))
    d = b.distance[:, None].astype(float)
    np.testing.assert_allclose(out, h + d * n, atol=POSITION_TOL)
    # Differs measurably from the alpha = 1 extrusion on a bent hand.
    assert np.abs(out - (h + d * b.base_normal)).max() > 1.0


def test_blend_is_normalised(rng):
    grid = flat_grid(rng)
    verts = cloud(grid, rng, 300)
    b = hs.bind_earlier(verts, grid)
    now = bent(grid, b.base_normal, 45.0)
    alpha = 0.4
    out = hs.deform_earlier(b, verts, now, alpha=alpha)
    h, _, _, n = numpy_frame(now, b.uv.astype(float))
    w = (1 - alpha) * n + alpha * b.base_normal
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    np.testing.assert_allclose(out, h + b.distance[:, None] * w, atol=POSITION_TOL)


def test_outside_rectangle_is_unmapped_and_stays(rng):
    grid = flat_grid(rng)
    o, a, b_ = grid[0, 0], grid[6, 0] - grid[0, 0], grid[0, 6] - grid[0, 0]
    s = np.array([[-0.01, 0.5], [1.01, 0.5], [0.5, -0.01], [0.5, 1.01], [2.0, 2.0], [0.5, 0.5]])
    verts = (o + s[:, :1] * a + s[:, 1:] * b_ + 10.0 * np.cross(a, b_) / np.linalg.norm(
        np.cross(a, b_))).astype(np.float32)
    b = hs.bind_earlier(verts, grid)
    np.testing.assert_array_equal(b.mapped, [False] * 5 + [True])
    out = hs.deform_earlier(b, verts, bent(grid, b.base_normal) + 50.0, alpha=0.5)
    np.testing.assert_array_equal(out[:5], verts[:5])
    assert np.linalg.norm(out[5] - verts[5]) > 1.0


def test_out_buffer_and_round_trip(rng):
    grid = flat_grid(rng)
    verts = cloud(grid, rng, 400, inside=False)
    b = hs.bind_earlier(verts, grid)
    saved = b.to_arrays()
    b2 = hs.EarlierBinding.from_arrays(**saved)
    now = bent(grid, b.base_normal)
    out = np.empty_like(verts)
    res = hs.deform_earlier(b2, verts, now, alpha=0.2, out=out)
    assert res is out
    np.testing.assert_array_equal(out, hs.deform_earlier(b, verts, now, alpha=0.2))
    np.testing.assert_array_equal(b2.mapped, b.mapped)


# ---- validation and threads --------------------------------------------------------------------


def test_validation_errors(rng):
    grid = flat_grid(rng)
    verts = cloud(grid, rng, 10)
    bad = verts.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="vertices"):
        hs.bind_earlier(bad, grid)
    with pytest.raises(ValueError, match="vertices"):
        hs.bind_earlier(verts[:, :2], grid)
    with pytest.raises(ValueError, match="grid7"):
        hs.bind_earlier(verts, grid[:5])
    g = grid.copy()
    g[2, 2, 0] = np.inf
    with pytest.raises(ValueError, match="grid7"):
        hs.bind_earlier(verts, g)
    line = np.zeros((7, 7, 3))
    line[..., 0] = np.arange(49.0).reshape(7, 7)
    with pytest.raises(ValueError, match="grid7"):
        hs.bind_earlier(verts, line)
    b = hs.bind_earlier(verts, grid)
    for alpha in (-0.1, 1.5, np.nan):
        with pytest.raises(ValueError, match="alpha"):
            hs.deform_earlier(b, verts, grid, alpha=alpha)
    with pytest.raises(ValueError, match="vertices"):
        hs.deform_earlier(b, verts[:5], grid)
    with pytest.raises(ValueError, match="grid7"):
        hs.deform_earlier(b, verts, g)
    with pytest.raises(ValueError, match="out"):
        hs.deform_earlier(b, verts, grid, out=np.empty((10, 3), np.float64))
    saved = b.to_arrays()
    with pytest.raises(ValueError, match="base_normal"):
        hs.EarlierBinding.from_arrays(**{**saved, "base_normal": saved["base_normal"] * 2})
    with pytest.raises(ValueError, match="uv"):
        hs.EarlierBinding.from_arrays(**{**saved, "uv": saved["uv"] + 2.0})
    with pytest.raises(ValueError, match="u"):
        hs.BezierHandSurface(grid).evaluate(np.array([[1.5, 0.0]]))


def test_empty_mesh(rng):
    grid = flat_grid(rng)
    empty = np.zeros((0, 3), np.float32)
    b = hs.bind_earlier(empty, grid)
    assert len(b) == 0
    assert hs.deform_earlier(b, empty, grid).shape == (0, 3)


def test_thread_count_does_not_change_results(rng):
    grid = flat_grid(rng)
    verts = cloud(grid, rng, 30000, inside=False)
    now = bent(grid, hs.bind_earlier(verts[:0], grid).base_normal, 40.0)
    results = []
    for threads in (1, 3, 8):
        hs.set_num_threads(threads)
        b = hs.bind_earlier(verts, grid)
        results.append((b.uv.copy(), b.distance.copy(), hs.deform_earlier(b, verts, now, 0.3)))
    for r in results[1:]:
        for x, y in zip(results[0], r):
            np.testing.assert_array_equal(x, y)
