"""Binding (§4) and deformation (§5) against brute force, closed forms and equation (7)."""

from __future__ import annotations

import numpy as np
import pytest

import handsculpt as hs
from conftest import BORDER, cloud_in_front, curved_grid7, random_grid7

# Positions computed in float32 from coordinates of ~200 mm: a few float32 ulps of that.
POSITION_TOL = 2e-3
# float32 parameters.
UV_TOL = 2e-5
D_C = 150.0  # distance of the centre of projection from the palm, mm


def projections(surface: hs.HandSurface) -> dict[str, hs.Projection]:
    return {
        "central-front": hs.CentralProjection.from_palm(surface, D_C),
        "central-back": hs.CentralProjection.from_palm(surface, -D_C),
        "parallel": hs.ParallelProjection.from_palm(surface),
    }


def triangles(grid7: np.ndarray):
    """The 6x6x2 triangles of the paper as corner arrays and their corner (u, v) indices."""
    corners = []
    for i in range(6):
        for j in range(6):
            corners.append([(i, j), (i, j + 1), (i + 1, j + 1)])
            corners.append([(i, j), (i + 1, j + 1), (i + 1, j)])
    idx = np.array(corners)  # (72, 3, 2)
    return grid7[idx[..., 0], idx[..., 1]], idx


def brute_force_first_hit(grid7, u, v, origins, directions, t_min):
    """Every ray against every triangle (Moller-Trumbore); the smallest t >= t_min wins."""
    tri, idx = triangles(grid7)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e1, e2 = b - a, c - a
    n_rays = len(origins)
    best_t = np.full(n_rays, np.inf)
    best_uv = np.full((n_rays, 2), np.nan)
    for k in range(len(tri)):
        p = np.cross(directions, e2[k])
        det = p @ e1[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = origins - a[k]
            beta = np.einsum("ij,ij->i", s, p) / det
            q = np.cross(s, e1[k])
            gamma = np.einsum("ij,ij->i", directions, q) / det
            t = q @ e2[k] / det
        ok = (np.abs(det) > 1e-12) & (beta >= 0) & (gamma >= 0) & (beta + gamma <= 1) & (t >= t_min)
        better = ok & (t < best_t)
        corner_uv = np.stack([u[idx[k, :, 0]], v[idx[k, :, 1]]], 1)  # (3, 2)
        w = np.stack([1 - beta - gamma, beta, gamma], 1)
        best_uv[better] = (w @ corner_uv)[better]
        best_t[better] = t[better]
    return best_t, best_uv


def rays(projection: hs.Projection, vertices: np.ndarray):
    v = vertices.astype(np.float64)
    if projection.mode == "central":
        d = v - projection.center
        return np.broadcast_to(projection.center, v.shape), d / np.linalg.norm(d, axis=1)[:, None], 0.0
    return v, np.broadcast_to(projection.direction, v.shape), -np.inf


@pytest.mark.parametrize("mode", ["central-front", "central-back", "parallel"])
def test_unrefined_bind_matches_a_brute_force_scan_of_all_triangles(surface, rng, mode):
    proj = projections(surface)[mode]
    vertices = cloud_in_front(surface, 3000, rng)
    b = hs.bind(vertices, surface, proj, refine=False)
    origins, directions, t_min = rays(proj, vertices)
    t, uv = brute_force_first_hit(surface.grid, surface.params_u, surface.params_v,
                                  origins, directions, t_min)
    hit = np.isfinite(t)
    np.testing.assert_array_equal(b.mapped, hit)
    assert hit.mean() > 0.5
    np.testing.assert_allclose(b.uv[hit], uv[hit], atol=UV_TOL)
    # Equation (8), signed: |d| = |V - S(u, v)|.
    s = surface.evaluate(b.uv[hit].astype(np.float64))
    np.testing.assert_allclose(np.abs(b.distance[hit]), np.linalg.norm(vertices[hit] - s, axis=1),
                               rtol=1e-5, atol=1e-3)


@pytest.mark.parametrize("mode", ["central-front", "central-back", "parallel"])
def test_refined_hit_lies_on_the_ray_and_recovers_the_vertex(surface, rng, mode):
    proj = projections(surface)[mode]
    vertices = cloud_in_front(surface, 3000, rng)
    b = hs.bind(vertices, surface, proj)
    assert b.mapped.mean() > 0.5
    # Every vertex the paper's triangles map is mapped; the few whose exact hit fails (rays that
    # pass just outside the spline's curved outer edge) are mapped by the fallback.
    paper = hs.bind(vertices, surface, proj, refine=False)
    assert np.all(b.mapped[paper.mapped])
    fallback = np.zeros(len(vertices), bool)
    fallback[b.fallback_index] = True
    assert np.all(b.mapped[fallback])
    assert b.exact_count + b.fallback_count == b.mapped_count
    assert b.fallback_count < 0.01 * len(vertices)
    m = b.mapped & ~fallback  # the exact hits
    s = surface.evaluate(b.uv[m].astype(np.float64))
    origins, directions, _ = rays(proj, vertices[m])
    w = s - origins
    off_ray = np.linalg.norm(w - np.einsum("ij,ij->i", w, directions)[:, None] * directions, axis=1)
    assert off_ray.max() < POSITION_TOL
    # V = S + d [P_c - S]_I, with [P_c - S]_I = -ray direction (from the hand back to P_c).
    np.testing.assert_allclose(s - b.distance[m, None] * directions, vertices[m], atol=POSITION_TOL)
    # The sign: d > 0 where the vertex lies between P_c and its hit, d < 0 beyond the hit.
    t_hit = np.einsum("ij,ij->i", w, directions)
    t_vertex = np.einsum("ij,ij->i", vertices[m] - origins, directions)
    np.testing.assert_array_equal(b.distance[m] > 0, t_hit > t_vertex)
    if mode == "central-front":
        assert np.mean(b.distance[m] > 0) > 0.95  # mostly between the hand and P_c
    if mode == "central-back":
        assert np.mean(b.distance[m] < 0) > 0.95  # mostly beyond the hand, seen from P_c


@pytest.mark.parametrize("mode", ["central-front", "central-back", "parallel"])
@pytest.mark.parametrize("border", ["linear", "smooth", "none", "zero-width"])
def test_rest_pose_returns_every_vertex_where_it_was(rng, mode, border):
    if border == "zero-width":
        grid = curved_grid7(border=0.0)
        surface = hs.HandSurface(grid, *hs.uniform_parameters())
        ramp = "linear"
    else:
        grid = curved_grid7()
        surface = hs.HandSurface(grid, *hs.chord_parameters(grid))
        ramp = border
    proj = projections(surface)[mode]
    vertices = cloud_in_front(surface, 5000, rng, depth=(-20.0, 80.0))
    b = hs.bind(vertices, surface, proj, ramp=ramp)
    assert b.mapped_count > 1000
    out = hs.deform(b, vertices, surface, proj)
    assert out.dtype == np.float32 and out.shape == vertices.shape
    np.testing.assert_allclose(out, vertices, atol=POSITION_TOL)


@pytest.mark.parametrize("mode", ["central-front", "central-back"])
def test_paper_mode_moves_vertices_at_bind_time_on_a_curved_hand(surface, rng, mode):
    # Without refinement S(u, v) is off the ray, so even the bind pose moves vertices (§4.1):
    # each to S + d [P_c - S]_I with d = ±|V - S| (equation 8), the sign from where the vertex
    # lies on its ray, here taken from the brute-force triangle hit, not from the binding. (The
    # parallel mode moves by w ΔS alone, nothing at bind time.)
    proj = projections(surface)[mode]
    vertices = cloud_in_front(surface, 3000, rng, depth=(-30.0, 60.0))
    b = hs.bind(vertices, surface, proj, refine=False)
    out = hs.deform(b, vertices, surface, proj)
    assert np.abs(out - vertices).max() > 10 * POSITION_TOL

    origins, directions, t_min = rays(proj, vertices)
    t_hit, _ = brute_force_first_hit(surface.grid, surface.params_u, surface.params_v,
                                     origins, directions, t_min)
    m = b.mapped
    np.testing.assert_array_equal(m, np.isfinite(t_hit))
    v = vertices[m].astype(np.float64)
    s = surface.evaluate(b.uv[m].astype(np.float64))
    t_vertex = np.einsum("ij,ij->i", v - origins[m], directions[m])
    d = np.where(t_hit[m] >= t_vertex, 1.0, -1.0) * np.linalg.norm(v - s, axis=1)
    assert (d > 0).any() and (d < 0).any()
    to_c = proj.center - s
    to_c /= np.linalg.norm(to_c, axis=1)[:, None]
    u, w = b.uv[m].astype(np.float64).T
    weight = (edge_weight(u, surface.params_u) * edge_weight(w, surface.params_v))[:, None]
    expected = weight * (s + d[:, None] * to_c) + (1 - weight) * v
    np.testing.assert_allclose(out[m], expected, atol=POSITION_TOL)
    np.testing.assert_array_equal(out[~m], vertices[~m])


@pytest.mark.parametrize("refine", [False, True])
@pytest.mark.parametrize("mode", ["central-front", "central-back", "parallel-down", "parallel-up"])
def test_signed_distance_matches_the_closed_form_on_a_flat_hand(rng, mode, refine):
    # A flat hand in z = 0 on uniform parameters: the spline reproduces the linear grid, so S(u, v)
    # is exactly where the ray meets the plane, in the paper's mode too, and d is the signed
    # length along the ray from the vertex to that point: positive where the vertex lies between
    # P_c and the hand, negative beyond it. Vertices on both sides of the hand.
    grid = flat_hand()
    surface = hs.HandSurface(grid)
    L = 120.0
    proj = {"central-front": hs.CentralProjection([0.0, 0.0, L]),
            "central-back": hs.CentralProjection([0.0, 0.0, -L]),
            "parallel-down": hs.ParallelProjection([0.0, 0.0, -1.0]),
            "parallel-up": hs.ParallelProjection([0.0, 0.0, 1.0])}[mode]
    n = 2000
    heights = rng.uniform(5, 40, n) * rng.choice([-1.0, 1.0], n)
    vertices = np.column_stack([rng.uniform(-30, 30, (n, 2)), heights]).astype(np.float32)
    b = hs.bind(vertices, surface, proj, refine=refine, ramp="none")
    assert b.mapped.all()

    v = vertices.astype(np.float64)
    if proj.mode == "central":
        c = proj.center
        hit = c + (c[2] / (c[2] - v[:, 2]))[:, None] * (v - c)  # the ray P_c -> V meets z = 0
        expected = np.linalg.norm(hit - c, axis=1) - np.linalg.norm(v - c, axis=1)
    else:
        expected = -v[:, 2] / proj.direction[2]  # from V along the direction to z = 0
        hit = v.copy()
        hit[:, 2] = 0.0
    assert (expected > 0).any() and (expected < 0).any()
    np.testing.assert_allclose(b.distance, expected, atol=POSITION_TOL)
    np.testing.assert_allclose(surface.evaluate(b.uv.astype(np.float64)), hit, atol=POSITION_TOL)


def test_deform_is_equation_7_with_border_weights_for_a_moved_centre(surface, rng):
    proj = projections(surface)["central-front"]
    vertices = cloud_in_front(surface, 4000, rng)
    b = hs.bind(vertices, surface, proj)
    surface.refit(curved_grid7(0.8))
    moved = hs.CentralProjection(proj.center + [30.0, -20.0, 40.0])  # an artist drags P_c
    out = hs.deform(b, vertices, surface, moved)
    m = b.mapped
    s = surface.evaluate(b.uv[m].astype(np.float64))
    to_c = moved.center - s
    target = s + b.distance[m, None] * to_c / np.linalg.norm(to_c, axis=1)[:, None]
    w = b.weight[m, None]
    # Vertices with a rest correction (here the fallback ones) add it.
    correction = np.zeros_like(vertices)
    correction[b.correction_index] = b.correction
    np.testing.assert_allclose(out[m], w * target + (1 - w) * vertices[m] + correction[m],
                               atol=POSITION_TOL)
    np.testing.assert_array_equal(out[~m], vertices[~m])


def test_parallel_mode_moves_each_vertex_by_exactly_delta_s(rng):
    grid = random_grid7(rng)
    surface = hs.HandSurface(grid, *hs.chord_parameters(grid))
    proj = hs.ParallelProjection.from_palm(surface)
    vertices = cloud_in_front(surface, 4000, rng)
    b = hs.bind(vertices, surface, proj)
    uv = b.uv.astype(np.float64)
    before = surface.evaluate(uv)
    surface.refit(grid + rng.normal(scale=6.0, size=grid.shape))
    delta = surface.evaluate(uv) - before
    out = hs.deform(b, vertices, surface, proj)
    np.testing.assert_allclose(out - vertices, b.weight[:, None] * delta, atol=POSITION_TOL)


def flat_hand() -> np.ndarray:
    i, j = np.meshgrid(np.arange(7.0), np.arange(7.0), indexing="ij")
    return np.stack([(i - 3) * 20.0, (j - 3) * 20.0, np.zeros_like(i)], -1)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_pushed_hand_matches_the_closed_form_and_the_region_effect(rng, side):
    # Flat hand in z = 0 with P_c on its axis at z = side * L; vertices in the slab over the palm.
    L, push = 120.0, 10.0
    grid = flat_hand()
    surface = hs.HandSurface(grid)
    center = np.array([0.0, 0.0, side * L])
    proj = hs.CentralProjection(center)
    xy = rng.uniform(-30, 30, size=(3000, 2))
    vertices = np.column_stack([xy, rng.uniform(5, 40, size=3000)]).astype(np.float32)
    b = hs.bind(vertices, surface, proj, ramp="none")
    assert b.mapped.all()
    surface.refit(grid + [0.0, 0.0, push])
    out = hs.deform(b, vertices, surface, proj).astype(np.float64)

    # Closed form: S is where the ray from P_c through V meets z = 0, moved up by `push`.
    v = vertices.astype(np.float64)
    k = center[2] / (center[2] - v[:, 2])
    s = center + k[:, None] * (v - center)
    t_hit, t_v = np.linalg.norm(s - center, axis=1), np.linalg.norm(v - center, axis=1)
    d = t_hit - t_v
    s_new = s + [0.0, 0.0, push]
    to_c = center - s_new
    expected = s_new + d[:, None] * to_c / np.linalg.norm(to_c, axis=1)[:, None]
    np.testing.assert_allclose(out, expected, atol=POSITION_TOL)

    # §5.2: in front, the push fades away from the palm centre (reduced region); behind, it grows.
    radius = np.linalg.norm(s[:, :2], axis=1)
    moved = np.linalg.norm(out - v, axis=1)
    near, far = moved[radius < 8].mean(), moved[radius > 25].mean()
    if side > 0:
        assert far < near < push + 1e-3
    else:
        assert far > near > push - 1e-3


def edge_weight(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.where(x < p[1], x / p[1], np.where(x > p[5], (1 - x) / (1 - p[5]), 1.0))


@pytest.mark.parametrize("ramp", ["linear", "smooth", "none"])
def test_border_weights(surface, rng, ramp):
    proj = hs.CentralProjection.from_palm(surface, D_C)
    vertices = cloud_in_front(surface, 6000, rng, depth=(1.0, 30.0))
    b = hs.bind(vertices, surface, proj, ramp=ramp)
    m = b.mapped
    u, v = b.uv[m, 0].astype(np.float64), b.uv[m, 1].astype(np.float64)
    wu, wv = edge_weight(u, surface.params_u), edge_weight(v, surface.params_v)
    if ramp == "smooth":
        wu, wv = wu * wu * (3 - 2 * wu), wv * wv * (3 - 2 * wv)
    if ramp == "none":
        wu = wv = np.ones_like(u)
    np.testing.assert_allclose(b.weight[m], wu * wv, atol=1e-6)
    pu, pv = surface.params_u, surface.params_v
    inside = (u >= pu[1]) & (u <= pu[5]) & (v >= pv[1]) & (v <= pv[5])
    assert inside.any() and (~inside).any()
    np.testing.assert_array_equal(b.weight[m][inside], 1.0)


def test_weights_are_zero_at_the_outer_edge_and_continuous_across_the_border():
    # A flat hand seen straight on, sampled densely along a line from outside the grid to inside.
    grid = flat_hand()
    surface = hs.HandSurface(grid)
    proj = hs.ParallelProjection([0.0, 0.0, -1.0])
    xs = np.linspace(-59.9, 0.0, 2000)
    vertices = np.column_stack([xs, np.zeros_like(xs), np.full_like(xs, 10.0)]).astype(np.float32)
    b = hs.bind(vertices, surface, proj)
    assert b.mapped.all()
    w = b.weight
    assert w[0] < 0.01 and w[-1] == 1.0
    assert np.all(np.diff(w) >= -1e-6)  # rises monotonically towards the inside
    # Lipschitz: the ramp's slope is 1 / (border width) = 1 / 20 mm; samples are 0.03 mm apart.
    assert np.abs(np.diff(w)).max() <= (xs[1] - xs[0]) / 20.0 * 1.01


def test_vertices_whose_ray_misses_stay_exactly_where_they_are(surface, rng):
    proj = hs.CentralProjection.from_palm(surface, D_C)
    far_away = (rng.normal(size=(500, 3)) * 20 + [1000.0, 0.0, 0.0]).astype(np.float32)
    b = hs.bind(far_away, surface, proj)
    assert b.mapped_count == 0
    surface.refit(curved_grid7(0.9))
    np.testing.assert_array_equal(hs.deform(b, far_away, surface, proj), far_away)


def folded_grid7() -> np.ndarray:
    # Fingers curled past the fist so that they come back over the palm: two layers on a ray.
    return hs.extend_grid(hs.sample.grasp_grid(1.0), BORDER)


@pytest.mark.parametrize("seed", range(6))
def test_no_nan_on_random_and_folded_hands(seed):
    rng = np.random.default_rng(seed)
    bind_grid = folded_grid7() if seed % 2 else random_grid7(rng, noise=25.0)
    surface = hs.HandSurface(bind_grid)
    vertices = (rng.normal(size=(4000, 3)) * 60 + surface.palm_center).astype(np.float32)
    for proj in projections(surface).values():
        b = hs.bind(vertices, surface, proj)
        assert np.isfinite(b.uv).all() and np.isfinite(b.distance).all()
        for _ in range(3):
            surface.refit(bind_grid + rng.normal(scale=30.0, size=bind_grid.shape))
            out = hs.deform(b, vertices, surface, proj)
            assert np.isfinite(out).all()
        surface.refit(bind_grid)


def test_no_nan_when_the_centre_sits_on_the_deformed_surface(rng):
    grid = flat_hand()
    surface = hs.HandSurface(grid)
    proj = hs.CentralProjection([0.0, 0.0, 100.0])
    vertices = np.array([[0.0, 0.0, 30.0], [5.0, 5.0, 30.0]], np.float32)
    b = hs.bind(vertices, surface, proj, ramp="none")
    surface.refit(grid + [0.0, 0.0, 100.0])  # the hand moves onto P_c: P_c - S' vanishes at (0, 0)
    out = hs.deform(b, vertices, surface, proj)
    assert np.isfinite(out).all()
    # The bind-time direction (+z) takes over: S' + d * z.
    np.testing.assert_allclose(out[0], [0.0, 0.0, 100.0 + b.distance[0]], atol=POSITION_TOL)


def test_same_results_for_one_and_for_all_threads(surface, rng):
    proj = hs.CentralProjection.from_palm(surface, D_C)
    vertices = cloud_in_front(surface, 60000, rng)
    # Shuffle half of the mesh so that runs of one patch are short and irregular.
    vertices[30000:] = rng.permutation(vertices[30000:])
    results = []
    for threads in (1, 2, 5):
        hs.set_num_threads(threads)
        assert hs.get_num_threads() == threads
        b = hs.bind(vertices, surface, proj)
        moved = hs.HandSurface(curved_grid7(0.9), surface.params_u, surface.params_v)
        results.append((b.uv.copy(), b.distance.copy(), hs.deform(b, vertices, moved, proj)))
    for other in results[1:]:
        for a, c in zip(results[0], other):
            np.testing.assert_array_equal(a, c)


def test_out_buffer_is_reused(surface, rng):
    proj = hs.CentralProjection.from_palm(surface, D_C)
    vertices = cloud_in_front(surface, 1000, rng)
    b = hs.bind(vertices, surface, proj)
    out = np.empty_like(vertices)
    result = hs.deform(b, vertices, surface, proj, out=out)
    assert result is out
    np.testing.assert_allclose(out, vertices, atol=POSITION_TOL)


def test_empty_mesh_is_valid(surface):
    proj = hs.CentralProjection.from_palm(surface, D_C)
    empty = np.zeros((0, 3), np.float32)
    b = hs.bind(empty, surface, proj)
    assert len(b) == 0 and b.uv.shape == (0, 2)
    assert hs.deform(b, empty, surface, proj).shape == (0, 3)


def test_binding_round_trips_through_arrays_and_a_file(surface, rng, tmp_path):
    proj = hs.CentralProjection.from_palm(surface, -D_C)
    vertices = cloud_in_front(surface, 2000, rng)
    b = hs.bind(vertices, surface, proj, ramp="smooth")
    np.savez(tmp_path / "binding.npz", **b.to_arrays())
    with np.load(tmp_path / "binding.npz") as saved:
        restored = hs.Binding.from_arrays(**saved)
    for name in ("uv", "distance", "weight", "mapped", "params_u", "params_v", "control_points"):
        np.testing.assert_array_equal(getattr(restored, name), getattr(b, name))
    assert restored.projection.mode == "central"
    np.testing.assert_array_equal(restored.projection.center, proj.center)
    surface.refit(curved_grid7(0.7))
    np.testing.assert_array_equal(hs.deform(restored, vertices, surface, proj),
                                  hs.deform(b, vertices, surface, proj))


def test_binding_views_are_read_only(surface, rng):
    b = hs.bind(cloud_in_front(surface, 10, rng), surface, hs.CentralProjection.from_palm(surface, D_C))
    for view in (b.uv, b.distance, b.weight, b.mapped):
        assert not view.flags.writeable
    assert b.mapped.dtype == np.bool_ and b.uv.dtype == np.float32


@pytest.mark.parametrize("mode", ["central-front", "central-back", "parallel"])
def test_vertex_order_does_not_change_the_result(surface, rng, mode):
    # Coherent meshes run in vertex order, shuffled ones in patch order: both give the same shape.
    proj = projections(surface)[mode]
    vertices, _ = hs.sample.uv_sphere(30000, surface.palm_center + 60 * surface.palm_normal, 50.0)
    perm = rng.permutation(len(vertices))
    ordered = hs.bind(vertices, surface, proj)
    shuffled = hs.bind(vertices[perm], surface, proj)
    np.testing.assert_array_equal(shuffled.uv, ordered.uv[perm])
    surface.refit(curved_grid7(0.9))
    expected = hs.deform(ordered, vertices, surface, proj)[perm]
    np.testing.assert_allclose(hs.deform(shuffled, vertices[perm], surface, proj), expected,
                               atol=POSITION_TOL)


def test_degenerate_directions_fall_back_in_shuffled_meshes_too(rng):
    grid = flat_hand()
    surface = hs.HandSurface(grid)
    proj = hs.CentralProjection([0.0, 0.0, 100.0])
    # Many vertices on the axis (all mapped to the palm centre), shuffled among others.
    on_axis = np.column_stack([np.zeros(3000), np.zeros(3000), rng.uniform(5, 50, 3000)])
    others = np.column_stack([rng.uniform(-30, 30, (9000, 2)), rng.uniform(5, 50, 9000)])
    vertices = rng.permutation(np.vstack([on_axis, others])).astype(np.float32)
    b = hs.bind(vertices, surface, proj, ramp="none")
    surface.refit(grid + [0.0, 0.0, 100.0])
    out = hs.deform(b, vertices, surface, proj)
    assert np.isfinite(out).all()
    axis = (vertices[:, 0] == 0) & (vertices[:, 1] == 0)
    np.testing.assert_allclose(out[axis, 2], 100.0 + b.distance[axis], atol=POSITION_TOL)


@pytest.mark.parametrize("mode", ["central-front", "central-back", "parallel"])
def test_offsets_are_the_displacements_from_the_rest_positions(surface, rng, mode):
    proj = projections(surface)[mode]
    vertices, _ = hs.sample.uv_sphere(20000, surface.palm_center + 60 * surface.palm_normal, 50.0)
    vertices[10000:] = rng.permutation(vertices[10000:])  # both visiting orders
    b = hs.bind(vertices, surface, proj)
    surface.refit(curved_grid7(0.8))
    positions = hs.deform(b, vertices, surface, proj)
    offsets = hs.deform(b, vertices, surface, proj, offsets=True)
    np.testing.assert_allclose(vertices + offsets, positions, atol=POSITION_TOL)
    np.testing.assert_array_equal(offsets[~b.mapped], 0.0)
    assert np.abs(offsets[b.mapped]).max() > 1.0


@pytest.mark.parametrize("changed", ["u", "v"])
def test_deform_rejects_a_surface_with_other_parameters_in_one_direction(surface, rng, changed):
    # The binding's (u, v) mean something only on the bind-time parameters, in both directions.
    proj = hs.CentralProjection.from_palm(surface, D_C)
    vertices = cloud_in_front(surface, 100, rng)
    b = hs.bind(vertices, surface, proj)
    uniform = hs.uniform_parameters()[0]
    u = uniform if changed == "u" else surface.params_u
    v = uniform if changed == "v" else surface.params_v
    assert not np.array_equal(uniform, surface.params_u if changed == "u" else surface.params_v)
    other = hs.HandSurface(surface.grid, u, v)
    with pytest.raises(ValueError, match="surface: its parameters differ from the binding's"):
        hs.deform(b, vertices, other, proj)
