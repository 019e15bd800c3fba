"""Deformation quality measures: compare a rest mesh with a deformed copy of it.

All measures take vertex arrays ``(n, 3)`` (any float dtype, computed in float64) and triangle
faces ``(m, 3)`` (an integer array of vertex indices). They are vectorised with numpy: there is no
Python loop over faces or vertices.

Measures
--------
- :func:`inverted_faces` / :func:`inverted_mask`: triangles whose normal flipped relative to
  rest, ``dot(n_rest, n_def) < 0``. A triangle that is *degenerate* (area below the tolerance) at
  rest or after deformation has no usable orientation: it is never counted as inverted, and
  :func:`degenerate_mask` reports it instead (``measure`` gives both counts).
- :func:`self_intersections`: the number of intersecting triangle pairs of one mesh. Pairs that
  share a vertex (so also pairs sharing an edge) are excluded outright: their contact is the
  mesh's own connectivity, and a fold across a shared edge shows up as an inverted face instead.
  Degenerate triangles are skipped. The pair test is a separating-axis test (see
  :func:`triangles_intersect`) behind a uniform-grid hash on the triangles' bounding boxes.
- :func:`edge_stretch`: mean and maximum of ``|len_def / len_rest - 1|`` over unique edges.
- :func:`volume_change`: ``(V_def - V_rest) / V_rest`` of the signed volume, closed meshes only.
- :func:`border_jump`: the largest displacement jump across an edge touching the border ring.
- :func:`region_jump`: the largest displacement jump across an edge inside a region (both ends in
  it): for two hands, the region both hands move, where only their blend weights change.
- :func:`measure`: all of them in a dict.

Tolerances
----------
Lengths are compared with ``rtol * L`` where ``L`` is the diagonal of the mesh's bounding box
(``RTOL = 1e-9`` by default): a triangle is degenerate when twice its area, ``|n|`` with
``n = (b - a) x (c - a)``, is at most ``rtol * L**2``. Two triangles are separated
when some axis leaves a gap larger than ``rtol * L`` between their projections; closer than that
they count as intersecting (touching within the tolerance is contact).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "RTOL",
    "inverted_faces",
    "inverted_mask",
    "degenerate_mask",
    "self_intersections",
    "intersecting_pairs",
    "triangles_intersect",
    "edge_stretch",
    "volume_change",
    "border_jump",
    "region_jump",
    "measure",
]

RTOL = 1e-9
_CHUNK = 100_000  # triangle pairs per separating-axis batch


# ---------------------------------------------------------------------------- validation

def _vertices(name, value, n=None):
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a (n, 3) array of numbers ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (n, 3), got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name}: expected {n} vertices (as rest), got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains non-finite values")
    return arr


def _faces(value, n):
    arr = np.asarray(value)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"faces: expected shape (m, 3), got {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"faces: expected an integer array, got {arr.dtype}")
    arr = arr.astype(np.int64, copy=False)
    if arr.size and (arr.min() < 0 or arr.max() >= n):
        raise ValueError(f"faces: indices must lie in [0, {n}), got [{arr.min()}, {arr.max()}]")
    return arr


def _pair(rest, deformed, faces):
    rest = _vertices("rest", rest)
    deformed = _vertices("deformed", deformed, rest.shape[0])
    return rest, deformed, _faces(faces, rest.shape[0])


def _rtol(rtol):
    rtol = float(rtol)
    if not np.isfinite(rtol) or rtol < 0:
        raise ValueError(f"rtol: expected a finite number >= 0, got {rtol}")
    return rtol


def _scale(vertices):
    if len(vertices) == 0:
        return 0.0
    return float(np.linalg.norm(vertices.max(0) - vertices.min(0)))


# ---------------------------------------------------------------------------- orientation

def _normals(vertices, faces):
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return np.cross(b - a, c - a)


def _degenerate(vertices, faces, normals, rtol):
    scale = _scale(vertices)
    return np.linalg.norm(normals, axis=1) <= rtol * scale * scale


def degenerate_mask(rest, deformed, faces, rtol=RTOL):
    """(m,) bool: triangles of zero area (``|n| <= rtol * L**2``) at rest or after deformation."""
    rest, deformed, faces = _pair(rest, deformed, faces)
    rtol = _rtol(rtol)
    n_r, n_d = _normals(rest, faces), _normals(deformed, faces)
    return _degenerate(rest, faces, n_r, rtol) | _degenerate(deformed, faces, n_d, rtol)


def inverted_mask(rest, deformed, faces, rtol=RTOL):
    """(m,) bool: ``dot(n_rest, n_def) < 0``, for triangles degenerate neither at rest nor after.

    A degenerate triangle has no orientation to compare, so it is not inverted; see
    :func:`degenerate_mask`. A triangle turned exactly edge-on (dot = 0) is not inverted.
    """
    rest, deformed, faces = _pair(rest, deformed, faces)
    rtol = _rtol(rtol)
    n_r, n_d = _normals(rest, faces), _normals(deformed, faces)
    degenerate = _degenerate(rest, faces, n_r, rtol) | _degenerate(deformed, faces, n_d, rtol)
    return (np.einsum("ij,ij->i", n_r, n_d) < 0.0) & ~degenerate


def inverted_faces(rest, deformed, faces, rtol=RTOL) -> int:
    """Number of triangles whose normal flipped relative to rest (see :func:`inverted_mask`)."""
    return int(np.count_nonzero(inverted_mask(rest, deformed, faces, rtol)))


# ---------------------------------------------------------------------------- intersections

def triangles_intersect(tri_a, tri_b, tol=0.0):
    """Separating-axis test for batches of triangle pairs: (p, 3, 3), (p, 3, 3) -> (p,) bool.

    The candidate axes are the two normals, the nine cross products of an edge of one triangle
    with an edge of the other, and the six in-plane edge normals ``n x e`` (needed when the
    triangles are coplanar). The pair is disjoint when on some axis ``a`` the gap between the
    projection intervals exceeds ``tol * |a|`` (``tol`` is a length); otherwise it intersects,
    touching within ``tol`` included. An inexact axis is still a valid axis, so a reported
    separation is always real up to ``tol``; the axis set is complete for non-degenerate
    triangles. Coordinates are taken relative to a vertex of ``tri_a`` to limit rounding.
    """
    a = np.asarray(tri_a, dtype=np.float64)
    b = np.asarray(tri_b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 3 or a.shape[1:] != (3, 3):
        raise ValueError(f"tri_a, tri_b: expected two (p, 3, 3) arrays, got {a.shape}, {b.shape}")
    origin = a[:, :1, :]
    a = a - origin
    b = b - origin
    ea = np.roll(a, -1, axis=1) - a  # (p, 3, 3): edge k from vertex k to k + 1
    eb = np.roll(b, -1, axis=1) - b
    na = np.cross(ea[:, 0], ea[:, 1])
    nb = np.cross(eb[:, 0], eb[:, 1])
    cross_ee = np.cross(ea[:, :, None, :], eb[:, None, :, :]).reshape(-1, 9, 3)
    axes = np.concatenate(
        [na[:, None], nb[:, None], cross_ee,
         np.cross(na[:, None, :], ea), np.cross(nb[:, None, :], eb)], axis=1)  # (p, 17, 3)
    pa = np.einsum("pki,pvi->pkv", axes, a)
    pb = np.einsum("pki,pvi->pkv", axes, b)
    gap = np.maximum(pb.min(2) - pa.max(2), pa.min(2) - pb.max(2))
    separated = gap > tol * np.linalg.norm(axes, axis=2)
    return ~separated.any(axis=1)


def _candidate_pairs(lo, hi):
    """Pairs (i < j) of boxes that overlap, from a uniform grid hash; each pair once."""
    m = len(lo)
    empty = np.empty(0, np.int64)
    if m < 2:
        return empty, empty
    extent = hi - lo
    cell = max(float(extent.max(1).mean()), 1e-300)
    origin = lo.min(0)
    for _ in range(64):  # coarsen until the boxes cover a bounded number of cells
        c_lo = np.floor((lo - origin) / cell).astype(np.int64)
        c_hi = np.floor((hi - origin) / cell).astype(np.int64)
        sizes = c_hi - c_lo + 1
        counts = sizes.prod(1)
        if counts.sum() <= 16 * m + 1024:
            break
        cell *= 1.5
    total = int(counts.sum())
    box = np.repeat(np.arange(m), counts)
    local = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    sx, sy = sizes[box, 0], sizes[box, 1]
    cells = c_lo[box] + np.stack([local % sx, (local // sx) % sy, local // (sx * sy)], 1)
    dims = cells.max(0) + 1
    key = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    order = np.argsort(key, kind="stable")
    key, box, cells = key[order], box[order], cells[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    ends = np.r_[starts[1:], total]
    group_end = np.repeat(ends, ends - starts)
    partners = group_end - np.arange(total) - 1
    first = np.repeat(np.arange(total), partners)
    second = first + 1 + np.arange(len(first)) - np.repeat(np.cumsum(partners) - partners, partners)
    i, j = box[first], box[second]
    # Boxes overlap, and the pair is kept only in the cell holding the max of the two low corners.
    keep = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
    i, j, where = i[keep], j[keep], cells[first[keep]]
    ref = np.floor((np.maximum(lo[i], lo[j]) - origin) / cell).astype(np.int64)
    keep = np.all(ref == where, axis=1)
    i, j = i[keep], j[keep]
    return np.minimum(i, j), np.maximum(i, j)


def intersecting_pairs(vertices, faces, rtol=RTOL) -> np.ndarray:
    """(k, 2) face index pairs (i < j, sorted) that intersect; see :func:`self_intersections`."""
    vertices = _vertices("vertices", vertices)
    faces = _faces(faces, vertices.shape[0])
    rtol = _rtol(rtol)
    if len(faces) < 2:
        return np.empty((0, 2), np.int64)
    tol = rtol * _scale(vertices)
    normals = _normals(vertices, faces)
    valid = np.flatnonzero(~_degenerate(vertices, faces, normals, rtol))
    tris = vertices[faces[valid]]  # (v, 3, 3)
    lo = tris.min(1) - tol
    hi = tris.max(1) + tol
    i, j = _candidate_pairs(lo, hi)
    fi, fj = faces[valid[i]], faces[valid[j]]
    shared = (fi[:, :, None] == fj[:, None, :]).any(axis=(1, 2))
    i, j = i[~shared], j[~shared]
    hits = np.zeros(len(i), bool)
    for s in range(0, len(i), _CHUNK):
        hits[s:s + _CHUNK] = triangles_intersect(tris[i[s:s + _CHUNK]], tris[j[s:s + _CHUNK]], tol)
    pairs = np.stack([valid[i[hits]], valid[j[hits]]], 1)
    if len(pairs):
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    return pairs


def self_intersections(vertices, faces, rtol=RTOL) -> int:
    """Number of intersecting triangle pairs of one mesh.

    Pairs sharing a vertex (or an edge) are excluded; degenerate triangles (``|n| <= rtol L^2``)
    are skipped; pairs closer than ``rtol * L`` count as intersecting (``L`` the bounding-box
    diagonal). Candidate pairs come from a uniform grid hash of the bounding boxes (cell about the
    mean box size), then the separating-axis test of :func:`triangles_intersect`.
    """
    return int(len(intersecting_pairs(vertices, faces, rtol)))


# ---------------------------------------------------------------------------- edges and volume

def _edges(faces):
    """Unique undirected edges (e, 2) and how many faces use each."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.sort(e, axis=1)
    return np.unique(e, axis=0, return_counts=True)


def edge_stretch(rest, deformed, faces, rtol=RTOL):
    """(mean, max) of ``|len_def / len_rest - 1|`` over the unique edges of the faces.

    Edges of zero rest length (``<= rtol * L``) have no ratio and are left out; a ValueError is
    raised when no edge remains.
    """
    rest, deformed, faces = _pair(rest, deformed, faces)
    rtol = _rtol(rtol)
    edges, _ = _edges(faces)
    l_rest = np.linalg.norm(rest[edges[:, 1]] - rest[edges[:, 0]], axis=1)
    l_def = np.linalg.norm(deformed[edges[:, 1]] - deformed[edges[:, 0]], axis=1)
    ok = l_rest > rtol * _scale(rest)
    if not ok.any():
        raise ValueError("faces: no edge of non-zero rest length")
    stretch = np.abs(l_def[ok] / l_rest[ok] - 1.0)
    return float(stretch.mean()), float(stretch.max())


def _signed_volume(vertices, faces):
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def is_closed(faces) -> bool:
    """Whether every edge of the faces has exactly two faces."""
    faces = np.asarray(faces)
    if len(faces) == 0:
        return False
    _, counts = _edges(faces.astype(np.int64))
    return bool(np.all(counts == 2))


def volume_change(rest, deformed, faces) -> float:
    """Relative signed-volume change ``(V_def - V_rest) / V_rest`` of a closed mesh.

    Raises ValueError for an open mesh (an edge without exactly two faces) or a rest volume of
    zero. The sign convention of the faces does not matter: both volumes share it.
    """
    rest, deformed, faces = _pair(rest, deformed, faces)
    if not is_closed(faces):
        raise ValueError("faces: not a closed mesh (every edge needs exactly two faces)")
    v_rest = _signed_volume(rest, faces)
    if abs(v_rest) <= np.finfo(float).eps * _scale(rest) ** 3:
        raise ValueError("rest: the mesh encloses no volume")
    return (_signed_volume(deformed, faces) - v_rest) / v_rest


def _largest_jump(rest, deformed, edges, rtol) -> float:
    """The largest |d_i - d_j| / |r_i - r_j| over `edges`, leaving out edges of zero rest length."""
    if len(edges) == 0:
        return 0.0
    d = deformed - rest
    jump = np.linalg.norm(d[edges[:, 1]] - d[edges[:, 0]], axis=1)
    length = np.linalg.norm(rest[edges[:, 1]] - rest[edges[:, 0]], axis=1)
    ok = length > rtol * _scale(rest)
    if not ok.any():
        return 0.0
    return float((jump[ok] / length[ok]).max())


def _vertex_values(name, value, n, dtype):
    v = np.asarray(value, dtype=dtype)
    if v.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},), got {v.shape}")
    return v


def border_jump(rest, deformed, faces, weight, rtol=RTOL) -> float:
    """The largest ``|d_i - d_j| / |r_i - r_j|`` over mesh edges (i, j) touching the border ring.

    ``d = deformed - rest`` is the displacement, ``r`` the rest position; the border ring is the
    vertices with ``0 < weight < 1``, and an edge counts when at least one endpoint is in it. The
    value is dimensionless (a jump equal to the edge's own rest length gives 1). Edges of zero
    rest length are left out; 0.0 when no edge touches the ring.
    """
    rest, deformed, faces = _pair(rest, deformed, faces)
    rtol = _rtol(rtol)
    w = _vertex_values("weight", weight, rest.shape[0], np.float64)
    if not np.all(np.isfinite(w)):
        raise ValueError("weight: contains non-finite values")
    edges, _ = _edges(faces)
    ring = (w > 0.0) & (w < 1.0)
    return _largest_jump(rest, deformed, edges[ring[edges[:, 0]] | ring[edges[:, 1]]], rtol)


def region_jump(rest, deformed, faces, inside, rtol=RTOL) -> float:
    """The largest ``|d_i - d_j| / |r_i - r_j|`` over mesh edges with both endpoints `inside`
    (a boolean per vertex), as :func:`border_jump` measures it; 0.0 when no edge lies inside."""
    rest, deformed, faces = _pair(rest, deformed, faces)
    rtol = _rtol(rtol)
    mask = _vertex_values("inside", inside, rest.shape[0], bool)
    edges, _ = _edges(faces)
    return _largest_jump(rest, deformed, edges[mask[edges[:, 0]] & mask[edges[:, 1]]], rtol)


def measure(rest, deformed, faces, weight=None, rtol=RTOL) -> dict:
    """All measures in one dict.

    Keys: ``inverted_faces``, ``degenerate_faces``, ``self_intersections`` (of the deformed mesh),
    ``rest_self_intersections``, ``stretch_mean``, ``stretch_max``, ``volume_change`` (None for an
    open mesh), ``border_jump`` (None without ``weight``).
    """
    rest, deformed, faces = _pair(rest, deformed, faces)
    mean, worst = edge_stretch(rest, deformed, faces, rtol)
    return {
        "inverted_faces": inverted_faces(rest, deformed, faces, rtol),
        "degenerate_faces": int(np.count_nonzero(degenerate_mask(rest, deformed, faces, rtol))),
        "self_intersections": self_intersections(deformed, faces, rtol),
        "rest_self_intersections": self_intersections(rest, faces, rtol),
        "stretch_mean": mean,
        "stretch_max": worst,
        "volume_change": volume_change(rest, deformed, faces) if is_closed(faces) else None,
        "border_jump": None if weight is None else border_jump(rest, deformed, faces, weight, rtol),
    }
