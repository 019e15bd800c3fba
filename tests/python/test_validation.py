"""Every validation branch: bad input raises ValueError naming the argument and what was expected."""

from __future__ import annotations

import numpy as np
import pytest

import handsculpt as hs
from conftest import cloud_in_front, curved_grid7

GRID5 = hs.sample.grasp_grid(0.3)


@pytest.fixture
def bound(surface, rng):
    proj = hs.CentralProjection.from_palm(surface, 150.0)
    vertices = cloud_in_front(surface, 100, rng)
    return hs.bind(vertices, surface, proj), vertices, proj


# --- grids and parameters -------------------------------------------------------------------

@pytest.mark.parametrize(
    "grid, match",
    [
        (np.zeros((4, 5, 3)), r"grid5: expected shape \(5, 5, 3\), got \(4, 5, 3\)"),
        (np.zeros((5, 5)), r"grid5: expected shape \(5, 5, 3\)"),
        (np.full((5, 5, 3), "x"), r"grid5: expected numbers .* got dtype <U1"),
        ([[None] * 3] * 25, r"grid5"),
        (np.where(np.arange(75).reshape(5, 5, 3) == 7, np.nan, GRID5), r"grid5: point \[0, 2\] is not finite"),
    ],
)
def test_extend_grid_rejects_bad_grids(grid, match):
    with pytest.raises(ValueError, match=match):
        hs.extend_grid(grid, 10.0)


@pytest.mark.parametrize("border", [-1.0, np.nan, np.inf])
def test_extend_grid_rejects_bad_borders(border):
    with pytest.raises(ValueError, match="border: expected a finite length >= 0"):
        hs.extend_grid(GRID5, border)


def test_extend_grid_rejects_coincident_edge_points():
    grid = GRID5.copy()
    grid[1, 2] = grid[0, 2]
    with pytest.raises(ValueError, match=r"grid5: points \[0, 2\] and \[1, 2\] coincide"):
        hs.extend_grid(grid, 10.0)


def test_extend_grid_geometry():
    grid7 = hs.extend_grid(GRID5, 12.0)
    np.testing.assert_array_equal(grid7[1:6, 1:6], GRID5)
    edge = GRID5[0, 2] - GRID5[1, 2]
    np.testing.assert_allclose(grid7[0, 3], GRID5[0, 2] + 12.0 * edge / np.linalg.norm(edge))
    du, dv = GRID5[0, 0] - GRID5[1, 0], GRID5[0, 0] - GRID5[0, 1]
    expected = GRID5[0, 0] + 12.0 * (du / np.linalg.norm(du) + dv / np.linalg.norm(dv))
    np.testing.assert_allclose(grid7[0, 0], expected)
    np.testing.assert_array_equal(hs.extend_grid(GRID5, 0.0)[0, 1:6], GRID5[0])


def test_chord_parameters_need_distinct_rows():
    with pytest.raises(ValueError, match="grid7: consecutive rows 0 and 1 coincide"):
        hs.chord_parameters(hs.extend_grid(GRID5, 0.0))
    with pytest.raises(ValueError, match=r"grid7: expected shape \(7, 7, 3\)"):
        hs.chord_parameters(GRID5)


@pytest.mark.parametrize(
    "u, match",
    [
        (np.linspace(0, 1, 6), r"u: expected shape \(7,\), got \(6,\)"),
        ([0, 0.2, 0.2, 0.5, 0.7, 0.9, 1], r"u: parameters must strictly increase"),
        ([0, 0.3, 0.2, 0.5, 0.7, 0.9, 1], r"u: parameters must strictly increase"),
        ([0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 1], r"u: expected 7 parameters from 0 to 1"),
        ([0, 0.2, 0.3, 0.5, 0.7, 0.9, 1.1], r"u: expected 7 parameters from 0 to 1"),
        ([0, 0.2, np.nan, 0.5, 0.7, 0.9, 1], r"u: parameter 2 is not finite"),
        (["a"] * 7, r"u: expected numbers"),
    ],
)
def test_surface_rejects_bad_parameters(u, match):
    with pytest.raises(ValueError, match=match):
        hs.HandSurface(curved_grid7(), u, np.linspace(0, 1, 7))


def test_surface_rejects_bad_grids(surface):
    bad = curved_grid7()
    bad[3, 4, 1] = np.inf
    with pytest.raises(ValueError, match=r"grid7: point \[3, 4\] is not finite"):
        hs.HandSurface(bad)
    with pytest.raises(ValueError, match=r"grid7: point \[3, 4\] is not finite"):
        surface.refit(bad)
    with pytest.raises(ValueError, match=r"grid7: expected shape \(7, 7, 3\), got \(9, 9, 3\)"):
        surface.refit(np.zeros((9, 9, 3)))


@pytest.mark.parametrize(
    "uv, kwargs, match",
    [
        ([[0.5, 1.5]], {}, r"uv: row 0 has v = 1.5"),
        ([[0.5, 0.5], [np.nan, 0.2]], {}, r"uv: row 1 has u = nan"),
        ([0.5, 0.5], {}, r"uv: expected shape \(n, 2\), got \(2,\)"),
        ([[0.5, 0.5]], {"du": 3}, r"du, dv: expected derivative orders in 0..2"),
    ],
)
def test_evaluate_rejects_bad_parameters(surface, uv, kwargs, match):
    with pytest.raises(ValueError, match=match):
        surface.evaluate(uv, **kwargs)


def test_normals_reject_bad_parameters(surface):
    with pytest.raises(ValueError, match=r"uv: row 0 has u = -0.1"):
        surface.normals([[-0.1, 0.5]])


# --- projections ----------------------------------------------------------------------------

def test_projection_validation(surface):
    with pytest.raises(ValueError, match="center: value 1 is not finite"):
        hs.CentralProjection([0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"center: expected shape \(3,\), got \(2,\)"):
        hs.CentralProjection([0.0, 1.0])
    with pytest.raises(ValueError, match="direction: expected a finite, non-zero 3-vector"):
        hs.ParallelProjection([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="distance: expected a finite number"):
        hs.CentralProjection.from_palm(surface, np.inf)
    p = hs.ParallelProjection([0.0, 0.0, -2.0])
    np.testing.assert_array_equal(p.direction, [0.0, 0.0, -1.0])
    assert p.mode == "parallel" and isinstance(p, hs.Projection)
    c = hs.CentralProjection.from_palm(surface, 80.0)
    np.testing.assert_allclose(c.center, surface.palm_center + 80.0 * surface.palm_normal)
    assert c.mode == "central" and "CentralProjection" in repr(c)


# --- bind -----------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "vertices, match",
    [
        (np.zeros((10, 2)), r"vertices: expected shape \(n, 3\), got \(10, 2\)"),
        (np.zeros(9), r"vertices: expected shape \(n, 3\), got \(9,\)"),
        (np.array([["a", "b", "c"]]), r"vertices: expected numbers"),
        (np.array([[0, 0, 0], [1, np.nan, 2]], np.float32), r"vertices: row 1 is not finite"),
        (np.zeros((2, 3), np.complex64), r"vertices: expected numbers"),
    ],
)
def test_bind_rejects_bad_vertices(surface, vertices, match):
    with pytest.raises(ValueError, match=match):
        hs.bind(vertices, surface, hs.CentralProjection.from_palm(surface, 100.0))


def test_bind_converts_other_dtypes(surface, rng):
    proj = hs.CentralProjection.from_palm(surface, 100.0)
    vertices = cloud_in_front(surface, 50, rng)
    as_float32 = hs.bind(vertices, surface, proj)
    as_float64 = hs.bind(vertices.astype(np.float64), surface, proj)
    as_list = hs.bind(vertices.tolist(), surface, proj)
    np.testing.assert_array_equal(as_float32.uv, as_float64.uv)
    np.testing.assert_array_equal(as_float32.uv, as_list.uv)


def test_bind_rejects_a_bad_ramp(surface):
    with pytest.raises(ValueError, match="ramp: expected 'linear', 'smooth' or 'none', got 'cubic'"):
        hs.bind(np.zeros((1, 3)), surface, hs.CentralProjection.from_palm(surface, 100.0),
                ramp="cubic")


def test_bind_rejects_a_degenerate_hand():
    collapsed = hs.HandSurface(np.zeros((7, 7, 3)))
    with pytest.raises(ValueError, match="surface: the hand is degenerate"):
        hs.bind(np.zeros((1, 3)), collapsed, hs.CentralProjection([0.0, 0.0, 1.0]))


def test_bind_rejects_a_centre_or_direction_in_the_palm_plane(surface):
    in_plane = np.cross(surface.palm_normal, [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="center: P_c lies in the plane of the palm"):
        hs.bind(np.zeros((1, 3)), surface, hs.CentralProjection(surface.palm_center + 50 * in_plane))
    with pytest.raises(ValueError, match="direction: parallel to the plane of the palm"):
        hs.bind(np.zeros((1, 3)), surface, hs.ParallelProjection(in_plane))


# --- deform ---------------------------------------------------------------------------------

def test_deform_rejects_a_vertex_count_mismatch(surface, bound):
    b, vertices, proj = bound
    with pytest.raises(ValueError, match="vertices: the binding has 100 vertices, got 99"):
        hs.deform(b, vertices[:99], surface, proj)


def test_deform_rejects_a_surface_with_other_parameters(surface, bound):
    b, vertices, proj = bound
    other = hs.HandSurface(surface.grid, *hs.uniform_parameters())
    with pytest.raises(ValueError, match="surface: its parameters differ from the binding's"):
        hs.deform(b, vertices, other, proj)


@pytest.mark.parametrize(
    "make_out",
    [
        lambda v: np.empty(v.shape, np.float64),
        lambda v: np.empty((len(v) + 1, 3), np.float32),
        lambda v: np.empty((3, len(v)), np.float32).T,
        lambda v: np.frombuffer(bytes(v.nbytes), np.float32).reshape(v.shape),
        lambda v: [[0.0] * 3] * len(v),
    ],
    ids=["float64", "wrong-shape", "not-contiguous", "read-only", "list"],
)
def test_deform_rejects_bad_out_buffers(surface, bound, make_out):
    b, vertices, proj = bound
    with pytest.raises(ValueError, match=r"out: expected a writable C-contiguous float32 array of shape \(100, 3\)"):
        hs.deform(b, vertices, surface, proj, out=make_out(vertices))


# The per-frame checks of deform's `out` and of combine_offsets' arrays build their text only
# when they fail (issue 20); the messages, word for word, are the ones they always gave.
@pytest.mark.parametrize(
    "make_out, message",
    [
        (lambda v: [[0.0] * 3] * len(v),
         "out: expected a writable C-contiguous float32 array of shape (100, 3)"),
        (lambda v: np.empty(v.shape, np.float64),
         "out: expected a writable C-contiguous float32 array of shape (100, 3), got dtype "
         "float64 shape (100, 3)"),
        (lambda v: np.empty((len(v) + 1, 3), np.float32),
         "out: expected a writable C-contiguous float32 array of shape (100, 3), got dtype "
         "float32 shape (101, 3)"),
    ],
    ids=["list", "float64", "wrong-shape"],
)
def test_deform_out_buffer_messages_word_for_word(surface, bound, make_out, message):
    b, vertices, proj = bound
    with pytest.raises(ValueError) as exc:
        hs.deform(b, vertices, surface, proj, out=make_out(vertices))
    assert str(exc.value) == message


def test_combine_offsets_messages_name_the_array_word_for_word():
    off = np.zeros((4, 3), np.float32)
    with pytest.raises(ValueError) as exc:
        hs.combine_offsets([off, off, off[:3]], np.zeros((3, 4), np.float32))
    assert str(exc.value) == "offsets[2]: has 3 rows, offsets[0] 4"
    with pytest.raises(ValueError) as exc:
        hs.combine_offsets([off] * 7 + [off[:, :2]], np.zeros((8, 4), np.float32))
    assert str(exc.value) == "offsets[7]: expected shape (n, 3), got (4, 2)"
    with pytest.raises(ValueError) as exc:
        hs.combine_offsets([off] * 9, np.zeros((9, 4), np.float32))
    assert str(exc.value) == "offsets: expected 1 to 8 arrays of shape (n, 3), got 9"


def test_deform_rejects_out_overlapping_the_rest_positions(surface, bound):
    b, vertices, proj = bound
    with pytest.raises(ValueError, match="out: must not overlap vertices"):
        hs.deform(b, vertices, surface, proj, out=vertices)


# --- restoring a binding --------------------------------------------------------------------

@pytest.mark.parametrize(
    "field, value, match",
    [
        ("uv", lambda a: a[:-1], "uv: has 99 rows, the other per-vertex arrays 100"),
        ("distance", lambda a: a[:-1], "distance: has 99 rows, the other per-vertex arrays 100"),
        ("uv", lambda a: a + 2.0, r"uv: row 0 is outside \[0, 1\]\^2"),
        ("distance", lambda a: np.where(np.arange(len(a)) == 3, np.nan, a), "distance: row 3 is not finite"),
        ("weight", lambda a: a * 0 + 2.0, r"weight: row 0 is outside \[0, 1\]"),
        ("weight", lambda a: a[:, None], r"weight: expected shape \(n,\), got \(100, 1\)"),
        ("mapped", lambda a: a.astype(np.uint8) * 2, r"mapped: row \d+ is 2, expected booleans"),
        # Never wrapped (256 would become 0) or truncated (0.7 would become 0).
        ("mapped", lambda a: a.astype(np.int64) * 256, r"mapped: row \d+ is 256, expected booleans"),
        ("mapped", lambda a: a * 0.7, "mapped: expected booleans .* got dtype float64"),
        ("distance", lambda a: a.astype(np.float64) * 1e39, "distance: row 0 holds .*e\\+.*, beyond float32's range"),
        ("correction_index", lambda a: np.r_[a[:-1], a[-2]], "correction_index: row .* not a vertex index above the previous one"),
        ("correction_index", lambda a: np.r_[a[:-1], 100].astype(np.int64), "correction_index: row .* below 100"),
        ("correction_index", lambda a: np.r_[a[:-1].astype(np.int64), -1], r"correction_index: expected vertex indices in \[0, 2\^32\)"),
        ("correction", lambda a: a[:-1], r"correction: expected shape \(\d+, 3\)"),
        ("correction", lambda a: a + np.nan, "correction: row 0 is not finite"),
        ("fallback_index", lambda a: np.r_[a, 100], "fallback_index: row .* mapped vertices below 100"),
        ("fallback_index", lambda a: a[::-1], "fallback_index: row 1 is not a mapped vertex above"),
        ("refine_failures", lambda a: np.array(-1), "refine_failures: expected a count"),
        ("params_u", lambda a: a[::-1], "params_u: expected 7 parameters from 0 to 1"),
        ("control_points", lambda a: a * np.nan, r"control_points: point \[0, 0\] is not finite"),
        ("projection_mode", lambda a: np.array("sideways"), "projection_mode: expected 'central' or 'parallel'"),
        ("projection_center", lambda a: a[:2], r"projection_center: expected shape \(3,\)"),
    ],
)
def test_from_arrays_rejects_bad_fields(bound, field, value, match):
    b, _, _ = bound
    arrays = b.to_arrays()
    # Valid sparse lists to damage (the fixture's hand may need none).
    some = np.flatnonzero(arrays["mapped"])[:3].astype(np.uint32)
    arrays.update(correction_index=some, correction=np.zeros((3, 3), np.float32),
                  fallback_index=some)
    hs.Binding.from_arrays(**arrays)
    arrays[field] = value(arrays[field])
    with pytest.raises(ValueError, match=match):
        hs.Binding.from_arrays(**arrays)


def test_from_arrays_restores_a_parallel_binding(surface, rng):
    proj = hs.ParallelProjection.from_palm(surface)
    b = hs.bind(cloud_in_front(surface, 20, rng), surface, proj)
    restored = hs.Binding.from_arrays(**b.to_arrays())
    assert restored.projection.mode == "parallel"
    np.testing.assert_array_equal(restored.projection.direction, proj.direction)
    assert restored.refined and restored.refine_failures == b.refine_failures


def test_thread_count_setting():
    hs.set_num_threads(3)
    assert hs.get_num_threads() == 3
    hs.set_num_threads(0)
    assert hs.get_num_threads() >= 1


def test_from_palm_follows_the_palm_sign(surface):
    front = hs.CentralProjection.from_palm(surface, 100.0, palm_sign=-1.0)
    np.testing.assert_allclose(front.center, surface.palm_center - 100.0 * surface.palm_normal)
    rays = hs.ParallelProjection.from_palm(surface, palm_sign=-1.0)
    np.testing.assert_allclose(rays.direction, surface.palm_normal)
    with pytest.raises(ValueError, match="palm_sign: expected 1 or -1"):
        hs.CentralProjection.from_palm(surface, 100.0, palm_sign=0.5)
    with pytest.raises(ValueError, match="palm_sign: expected 1 or -1"):
        hs.ParallelProjection.from_palm(surface, palm_sign=2.0)


# --- values beyond float32, rest vertices, parameter steps (issue 10) ------------------------

def test_coordinates_beyond_float32_are_refused_where_they_enter(surface, bound):
    b, vertices, proj = bound
    with pytest.raises(ValueError, match=r"center: a coordinate of magnitude 1e\+39 is beyond"):
        hs.CentralProjection([0.0, 1e39, 0.0])
    grid = curved_grid7()
    grid[2, 3, 0] = 1e39
    with pytest.raises(ValueError, match=r"grid7: point \[2, 3\] has a coordinate of magnitude 1e\+39"):
        surface.refit(grid)
    with pytest.raises(ValueError, match=r"grid7: point \[2, 3\]"):
        hs.HandSurface(grid)
    far = vertices.astype(np.float64)
    far[7, 2] = -1e39
    with pytest.raises(ValueError, match=r"vertices: row 7 holds -1e\+39, beyond float32's range"):
        hs.bind(far, surface, proj)
    with pytest.raises(ValueError, match=r"vertices: row 7 holds -1e\+39"):
        hs.deform(b, far, surface, proj)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("row", [0, 57, 99])
def test_deform_refuses_non_finite_rest_vertices_naming_the_row(surface, bound, bad, row):
    b, vertices, proj = bound
    rest = vertices.copy()
    rest[row, 1] = bad
    for offsets in (False, True):
        with pytest.raises(ValueError, match=rf"vertices: row {row} is not finite"):
            hs.deform(b, rest, surface, proj, offsets=offsets)
    # The same binding still deforms the good rest positions.
    assert np.isfinite(hs.deform(b, vertices, surface, proj)).all()


def test_deform_finds_the_first_bad_row_among_many_blocks(surface, rng):
    proj = hs.CentralProjection.from_palm(surface, 150.0)
    vertices = cloud_in_front(surface, 40_000, rng)
    b = hs.bind(vertices, surface, proj)
    rest = vertices.copy()
    rest[[33_000, 20_001, 39_999], 0] = np.nan
    with pytest.raises(ValueError, match="vertices: row 20001 is not finite"):
        hs.deform(b, rest, surface, proj)


@pytest.mark.parametrize("step", [1e-9, 5e-5])
def test_parameters_closer_than_the_minimum_step_are_refused(step):
    u = np.array([0.0, 0.2, 0.2 + step, 0.5, 0.7, 0.9, 1.0])
    with pytest.raises(ValueError, match=r"u: parameters \[1\] and \[2\] are .* apart, less than "
                                         r"the 0.0001 accepted \(a binding stores u and v in float32"):
        hs.HandSurface(curved_grid7(), u, np.linspace(0, 1, 7))
    ok = u.copy()
    ok[2] = 0.2 + 1.01e-4
    hs.HandSurface(curved_grid7(), ok, np.linspace(0, 1, 7))
