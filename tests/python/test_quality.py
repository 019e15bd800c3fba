"""Deformation quality measures on meshes built to have known answers."""

from __future__ import annotations

import numpy as np
import pytest

from handsculpt import quality, sample

TETRA_V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
TETRA_F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]])


def octahedron():
    v = np.array([[1.0, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    top = [[4, i, (i + 1) % 4] for i in range(4)]
    bottom = [[5, (i + 1) % 4, i] for i in range(4)]
    return v, np.array(top + bottom)


def cube():
    v = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    f = [[a, b, c] for a, b, c, d in quads] + [[a, c, d] for a, b, c, d in quads]
    return v, np.array(f)


def sphere(n=600):
    v, f = sample.uv_sphere(n)
    return v.astype(np.float64), f


# ---------------------------------------------------------------------------- inverted faces

def test_tetrahedron_vertex_through_opposite_face_flips_its_three_faces():
    d = TETRA_V.copy()
    d[3] = [0.2, 0.2, -0.5]  # through the face (0, 2, 1)
    mask = quality.inverted_mask(TETRA_V, d, TETRA_F)
    assert mask.tolist() == [False, True, True, True]
    assert quality.inverted_faces(TETRA_V, d, TETRA_F) == 3
    assert quality.inverted_faces(TETRA_V, TETRA_V, TETRA_F) == 0


@pytest.mark.parametrize("h, expected", [(1.0, 0), (-0.4, 0), (-0.6, 4), (-2.0, 4)])
def test_octahedron_apex_pushed_down(h, expected):
    # Top face (apex, e_i, e_i+1) has normal ~ (h, h, 1) in its own frame: dot with rest = 2h + 1.
    v, f = octahedron()
    d = v.copy()
    d[4] = [0.0, 0.0, h]
    assert quality.inverted_faces(v, d, f) == expected
    assert quality.inverted_mask(v, d, f)[4:].sum() == 0


@pytest.mark.parametrize("k", [0, 1, 5, 17])
def test_soup_with_k_mirrored_triangles(k):
    rng = np.random.default_rng(k)
    m = 40
    v = rng.normal(size=(3 * m, 3))
    f = np.arange(3 * m).reshape(m, 3)
    d = v.copy()
    chosen = rng.choice(m, k, replace=False)
    # Swapping two vertices' positions reverses the triangle's orientation.
    d[f[chosen, 0]], d[f[chosen, 1]] = v[f[chosen, 1]], v[f[chosen, 0]]
    assert quality.inverted_faces(v, d, f) == k
    assert set(np.flatnonzero(quality.inverted_mask(v, d, f))) == set(chosen.tolist())


def test_cube_corner_inverted_through_centre():
    # Corner 7 = (1, 1, 1) moved to (-1, -1, -1): every triangle holding it flips, the others not.
    v, f = cube()
    d = v.copy()
    d[7] = [-1.0, -1.0, -1.0]
    holding = (f == 7).any(1)
    normals_r = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    normals_d = np.cross(d[f[:, 1]] - d[f[:, 0]], d[f[:, 2]] - d[f[:, 0]])
    expected = (np.einsum("ij,ij->i", normals_r, normals_d) < 0)
    assert expected[~holding].sum() == 0 and expected[holding].sum() > 0
    assert quality.inverted_faces(v, d, f) == int(expected.sum())


def test_degenerate_triangles_are_not_inverted_but_reported():
    d2 = TETRA_V.copy()
    d2[3] = d2[0]  # faces (0, 1, 3) and (2, 0, 3) collapse to segments
    assert quality.degenerate_mask(TETRA_V, d2, TETRA_F).tolist() == [False, True, False, True]
    assert quality.inverted_mask(TETRA_V, d2, TETRA_F)[[1, 3]].sum() == 0
    m = quality.measure(TETRA_V, d2, TETRA_F)
    assert m["degenerate_faces"] == 2


# ---------------------------------------------------------------------------- intersections

def crossing_pair():
    v = np.array([[0.0, 0, 0], [2, 0, 0], [0, 2, 0],  # in z = 0
                  [0.5, 0.5, -1], [0.5, 0.5, 1], [1.5, 1.5, 0.3]])  # pierces the first
    return v, np.array([[0, 1, 2], [3, 4, 5]])


def test_two_crossing_triangles_intersect_once():
    v, f = crossing_pair()
    assert quality.self_intersections(v, f) == 1
    assert quality.intersecting_pairs(v, f).tolist() == [[0, 1]]
    moved = v.copy()
    moved[3:, 2] += 5.0  # lifted clear
    assert quality.self_intersections(moved, f) == 0


def test_touching_at_a_shared_vertex_is_not_counted():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0.5], [0, -1, -0.5]])
    f = np.array([[0, 1, 2], [0, 3, 4]])
    assert quality.self_intersections(v, f) == 0
    # The same triangles with the vertex duplicated (not shared) touch: contact counts.
    v2 = np.vstack([v, v[:1]])
    assert quality.self_intersections(v2, np.array([[0, 1, 2], [5, 3, 4]])) == 1


def test_coplanar_overlap_and_coplanar_apart():
    v = np.array([[0.0, 0, 0], [2, 0, 0], [0, 2, 0], [0.5, 0.5, 0], [3, 0.5, 0], [0.5, 3, 0]])
    f = np.array([[0, 1, 2], [3, 4, 5]])
    assert quality.self_intersections(v, f) == 1
    apart = v.copy()
    # Same plane, boxes overlapping, but past the hypotenuse x + y = 2: only an in-plane edge
    # normal separates them.
    apart[3:] = [[1.5, 1.5, 0], [3, 1.5, 0], [1.5, 3, 0]]
    assert quality.self_intersections(apart, f) == 0
    assert not quality.triangles_intersect(apart[None, :3], apart[None, 3:])[0]
    apart[3:, :2] -= 0.6  # now across the hypotenuse
    assert quality.self_intersections(apart, f) == 1


def test_undeformed_sphere_has_none_and_pushed_band_has_some():
    v, f = sphere(2000)
    assert quality.self_intersections(v, f) == 0
    d = v.copy()
    cap = d[:, 2] > 0.3
    d[cap, 2] -= 1.5  # the top cap pushed through the bottom
    pairs = quality.intersecting_pairs(d, f)
    assert len(pairs) > 0
    # Every reported pair involves a moved triangle, and none share a vertex.
    moved = cap[f].any(1)
    assert np.all(moved[pairs[:, 0]] | moved[pairs[:, 1]])
    assert not np.any((f[pairs[:, 0]][:, :, None] == f[pairs[:, 1]][:, None, :]).any((1, 2)))


def brute_force(v, f, rtol=quality.RTOL):
    """All pairs, the same predicate, no acceleration structure."""
    v = np.asarray(v, float)
    tol = rtol * np.linalg.norm(v.max(0) - v.min(0))
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    ok = np.linalg.norm(n, axis=1) > rtol * (tol / rtol) ** 2
    i, j = np.triu_indices(len(f), 1)
    keep = ok[i] & ok[j] & ~(f[i][:, :, None] == f[j][:, None, :]).any((1, 2))
    i, j = i[keep], j[keep]
    hit = quality.triangles_intersect(v[f[i]], v[f[j]], tol)
    return sorted(zip(i[hit].tolist(), j[hit].tolist()))


@pytest.mark.parametrize("seed", range(6))
def test_random_soups_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    m = 250
    centres = rng.uniform(0, 10, size=(m, 1, 3))
    size = rng.choice([0.3, 1.0, 4.0], size=(m, 1, 1), p=[0.5, 0.4, 0.1])
    v = (centres + rng.normal(size=(m, 3, 3)) * size).reshape(-1, 3)
    f = np.arange(3 * m).reshape(m, 3)
    if seed % 2:  # share some vertices so the exclusion is exercised too
        f = rng.integers(0, 3 * m, size=(m, 3))
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    expected = brute_force(v, f)
    got = [tuple(p) for p in quality.intersecting_pairs(v, f).tolist()]
    assert len(expected) > 20
    assert got == expected


def _segment_hits_triangle(p, q, tri):
    """Independent check: does segment pq cross triangle tri (general position)?"""
    a, b, c = tri
    n = np.cross(b - a, c - a)
    dp, dq = np.dot(p - a, n), np.dot(q - a, n)
    if dp * dq > 0 or dp == dq:
        return False
    x = p + (q - p) * dp / (dp - dq)
    s = [np.dot(np.cross(b - a, x - a), n), np.dot(np.cross(c - b, x - b), n),
         np.dot(np.cross(a - c, x - c), n)]
    return all(t >= 0 for t in s) or all(t <= 0 for t in s)


def test_predicate_matches_an_edge_crossing_test():
    # In general position two triangles meet iff an edge of one crosses the other.
    rng = np.random.default_rng(7)
    a = rng.normal(size=(400, 3, 3))
    b = rng.normal(size=(400, 3, 3)) + rng.normal(scale=0.5, size=(400, 1, 3))
    got = quality.triangles_intersect(a, b)
    expected = [any(_segment_hits_triangle(s[k], s[(k + 1) % 3], t)
                    for s, t in ((a[p], b[p]), (b[p], a[p])) for k in range(3))
                for p in range(len(a))]
    assert 50 < sum(expected) < 350
    assert got.tolist() == expected


def box_overlaps_brute_force(lo, hi):
    """Every pair (i < j) of boxes that overlap, from all pairs."""
    i, j = np.triu_indices(len(lo), 1)
    keep = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
    return sorted(zip(i[keep].tolist(), j[keep].tolist()))


def test_grid_hash_finds_exactly_the_overlapping_boxes():
    # The acceleration structure may only save work: it must return every overlapping pair
    # of boxes once, and nothing else (here boxes of very different sizes, as on a real mesh).
    v, f = sample.uv_sphere(1500)
    d = v.astype(np.float64)
    d[d[:, 2] > 0.3, 2] -= 1.5
    tris = d[f]
    lo, hi = tris.min(1), tris.max(1)
    i, j = quality._candidate_pairs(lo, hi)
    got = sorted(zip(i.tolist(), j.tolist()))
    assert len(got) == len(set(got))
    assert got == box_overlaps_brute_force(lo, hi)


def test_thirty_thousand_triangles_take_a_bounded_number_of_exact_tests(monkeypatch):
    """The exact predicate runs on the pairs the grid hash keeps: a few per triangle, not all
    n^2 / 2 pairs (what the wall-clock limit of this test used to stand for)."""
    v, f = sample.uv_sphere(15000)
    assert len(f) >= 29_000
    d = v.astype(np.float64)
    cap = d[:, 2] > 0.3
    d[cap, 2] -= 1.5
    tested = []
    exact = quality.triangles_intersect

    def counting(a, b, *args):
        tested.append(len(a))
        return exact(a, b, *args)

    monkeypatch.setattr(quality, "triangles_intersect", counting)
    pairs = quality.intersecting_pairs(d, f)
    assert len(pairs) > 0
    # Each triangle of a closed mesh touches about a dozen neighbours sharing a vertex (those
    # are excluded before the exact test); the pushed cap adds the crossing band.
    assert sum(tested) <= 20 * len(f), sum(tested)
    moved = cap[f].any(1)
    assert np.all(moved[pairs[:, 0]] | moved[pairs[:, 1]])
    assert not np.any((f[pairs[:, 0]][:, :, None] == f[pairs[:, 1]][:, None, :]).any((1, 2)))


# ---------------------------------------------------------------------------- stretch, volume

@pytest.mark.parametrize("s", [0.5, 1.0, 1.7])
def test_uniform_scale_stretch_and_volume(s):
    v, f = sphere(500)
    mean, worst = quality.edge_stretch(v, v * s, f)
    assert mean == pytest.approx(abs(s - 1), abs=1e-12)
    assert worst == pytest.approx(abs(s - 1), abs=1e-12)
    assert quality.volume_change(v, v * s, f) == pytest.approx(s ** 3 - 1, abs=1e-12)
    cv, cf = cube()
    assert quality.volume_change(cv, cv * s + 3.0, cf) == pytest.approx(s ** 3 - 1, abs=1e-12)


def test_stretch_of_one_edge():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    d = v.copy()
    d[1] = [3.0, 0, 0]  # edge 0-1: 1 -> 3 (stretch 2); edge 1-2: sqrt 2 -> sqrt 10; 0-2 same
    mean, worst = quality.edge_stretch(v, d, np.array([[0, 1, 2]]))
    assert worst == pytest.approx(2.0)
    assert mean == pytest.approx((2.0 + np.sqrt(5) - 1) / 3)


def test_volume_of_tetrahedron_moves():
    d = TETRA_V.copy()
    d[3] = [0.0, 0.0, 2.0]  # height doubles
    assert quality.volume_change(TETRA_V, d, TETRA_F) == pytest.approx(1.0)


def test_open_mesh_raises():
    v, f = cube()
    with pytest.raises(ValueError, match="faces: not a closed mesh"):
        quality.volume_change(v, v, f[1:])
    with pytest.raises(ValueError, match="closed"):
        quality.volume_change(v, v, np.vstack([f, f[:1]]))  # an edge with three faces
    assert quality.measure(v, v, f[1:])["volume_change"] is None


# ---------------------------------------------------------------------------- border jump

def test_border_jump_hand_built():
    # A strip of unit squares along x: vertices 0..3 at y = 0, 4..7 at y = 1.
    x = np.arange(4.0)
    rest = np.vstack([np.c_[x, np.zeros(4), np.zeros(4)], np.c_[x, np.ones(4), np.zeros(4)]])
    f = np.array([[i, i + 1, i + 5] for i in range(3)] + [[i, i + 5, i + 4] for i in range(3)])
    weight = np.array([1.0, 0.5, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0])  # ring: vertex 1 only
    d = rest.copy()
    d[0, 2] += 3.0   # edges of 0: 0-1 (ring, len 1), 0-4, 0-5 (not ring)
    d[4, 2] += 10.0  # big jump, but not on an edge touching the ring except 4-1? no: 4-1 absent
    d[1, 2] += 1.0
    # Ring edges: 1-0 (|3-1| / 1 = 2), 1-2 (1 / 1), 1-5 (|1 - 0| / sqrt 2), 1-6 (1 / sqrt 2).
    assert quality.border_jump(rest, d, f, weight) == pytest.approx(2.0)
    weight[1] = 1.0  # no ring at all
    assert quality.border_jump(rest, d, f, weight) == 0.0
    weight[5] = 0.25  # ring vertex 5: edges 5-4 (|0 - 10| / 1 = 10), 5-0 (3 / sqrt 2) ...
    assert quality.border_jump(rest, d, f, weight) == pytest.approx(10.0)


def test_measure_keys():
    v, f = sphere(300)
    m = quality.measure(v, v * 2.0, f, weight=np.full(len(v), 0.5))
    assert m["inverted_faces"] == 0 and m["self_intersections"] == 0
    assert m["stretch_max"] == pytest.approx(1.0)
    assert m["volume_change"] == pytest.approx(7.0)
    # Uniform scale by 2: displacement difference equals the rest edge (jump 1 everywhere).
    assert m["border_jump"] == pytest.approx(1.0)


# ---------------------------------------------------------------------------- validation

@pytest.mark.parametrize("call, match", [
    (lambda: quality.inverted_faces(np.zeros((4, 2)), np.zeros((4, 2)), TETRA_F), "rest"),
    (lambda: quality.inverted_faces(TETRA_V, TETRA_V[:3], TETRA_F), "deformed"),
    (lambda: quality.edge_stretch(TETRA_V, TETRA_V * np.nan, TETRA_F), "deformed"),
    (lambda: quality.edge_stretch(TETRA_V, TETRA_V, TETRA_F + 1), "faces"),
    (lambda: quality.edge_stretch(TETRA_V, TETRA_V, TETRA_F - 1), "faces"),
    (lambda: quality.edge_stretch(TETRA_V, TETRA_V, TETRA_F.astype(float)), "faces"),
    (lambda: quality.edge_stretch(TETRA_V, TETRA_V, TETRA_F[:, :2]), "faces"),
    (lambda: quality.self_intersections(TETRA_V[:, :2], TETRA_F), "vertices"),
    (lambda: quality.border_jump(TETRA_V, TETRA_V, TETRA_F, np.ones(3)), "weight"),
    (lambda: quality.border_jump(TETRA_V, TETRA_V, TETRA_F, np.full(4, np.inf)), "weight"),
])
def test_validation_names_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()
