"""An independent reference for the exact hit: the first point of the spline surface along a ray,
found on a fine tessellation of the surface and polished by Newton's method.

Written with numpy and scipy only, from the definitions (the surface is the tensor-product cubic
B-spline of the binding's knots and control points, evaluated here through scipy's BSpline basis;
rays as in the paper's §4), sharing no code with the core's tracer: the tessellation is uniform
in (u, v) at `quads` quads per side of the whole domain (not per span), the triangles are tested
by brute force (Moeller-Trumbore) behind a box test per block of quads, and the polish is plain
Newton's method on S(u, v) - (O + t D) = 0.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.interpolate import BSpline

BLOCK = 16  # quads per side of a culling block


@dataclasses.dataclass
class ReferenceHits:
    hit: np.ndarray      # (m,) bool: the ray meets the tessellation
    exact: np.ndarray    # (m,) bool: Newton converged near the tessellation hit
    uv: np.ndarray       # (m, 2) parameters of the hit (polished where exact)
    t: np.ndarray        # (m,) ray parameter of the hit (inf where none)
    points: np.ndarray   # (m, 3) S(u, v) at the hit


class SplineReference:
    """S(u, v) and its first derivatives from the knots and the (9, 9, 3) control net."""

    def __init__(self, knots_u, knots_v, control):
        self.control = np.asarray(control, dtype=np.float64)
        eye = np.eye(self.control.shape[0])
        self.basis_u = BSpline(np.asarray(knots_u, dtype=np.float64), eye, 3)
        self.basis_v = BSpline(np.asarray(knots_v, dtype=np.float64), eye, 3)
        self.basis_u1 = self.basis_u.derivative()
        self.basis_v1 = self.basis_v.derivative()

    @classmethod
    def of(cls, surface) -> "SplineReference":
        return cls(surface.knots_u, surface.knots_v, surface.control_points)

    def points(self, u, v) -> np.ndarray:
        return np.einsum("ia,ib,abk->ik", self.basis_u(u), self.basis_v(v), self.control)

    def frame(self, u, v):
        bu, bv = self.basis_u(u), self.basis_v(v)
        bu1, bv1 = self.basis_u1(u), self.basis_v1(v)
        s = np.einsum("ia,ib,abk->ik", bu, bv, self.control)
        su = np.einsum("ia,ib,abk->ik", bu1, bv, self.control)
        sv = np.einsum("ia,ib,abk->ik", bu, bv1, self.control)
        return s, su, sv


def rays(center, direction, vertices):
    """Origins, unit directions, t_min and each vertex's own t for the central (center given) or
    parallel (direction given) projection."""
    vertices = np.asarray(vertices, dtype=np.float64)
    if center is not None:
        w = vertices - np.asarray(center, dtype=np.float64)
        length = np.linalg.norm(w, axis=1)
        origins = np.broadcast_to(np.asarray(center, dtype=np.float64), vertices.shape).copy()
        return origins, w / length[:, None], 0.0, length
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    return vertices.copy(), np.broadcast_to(d, vertices.shape).copy(), -np.inf, \
        np.zeros(len(vertices))


def _tessellation(ref: SplineReference, quads: int):
    params = np.linspace(0.0, 1.0, quads + 1)
    uu, vv = np.meshgrid(params, params, indexing="ij")
    points = ref.points(uu.ravel(), vv.ravel()).reshape(quads + 1, quads + 1, 3)
    return params, points


def _block_triangles(points, params, i0, j0, size):
    """Corners (k, 3, 3) and corner parameters (k, 3, 2) of the triangles of one block."""
    corners, uv = [], []
    for i in range(i0, i0 + size):
        for j in range(j0, j0 + size):
            a, b, c, d = (i, j), (i, j + 1), (i + 1, j + 1), (i + 1, j)
            for tri in ((a, b, c), (a, c, d)):
                corners.append([points[p] for p in tri])
                uv.append([(params[p[0]], params[p[1]]) for p in tri])
    return np.asarray(corners), np.asarray(uv)


def _intersect(origins, directions, t_min, corners):
    """Moeller-Trumbore of every ray with every triangle: (m, k) t (inf where missed) and the
    barycentric weights of corners 1 and 2."""
    a = corners[None, :, 0]
    e1 = corners[None, :, 1] - a
    e2 = corners[None, :, 2] - a
    d = directions[:, None]
    p = np.cross(d, e2)
    det = np.einsum("mkx,mkx->mk", e1, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = origins[:, None] - a
        b1 = np.einsum("mkx,mkx->mk", s, p) * inv
        q = np.cross(s, e1)
        b2 = np.einsum("mkx,mkx->mk", d, q) * inv
        t = np.einsum("mkx,mkx->mk", e2, q) * inv
    eps = 1e-9
    ok = (np.abs(det) > 1e-300) & (b1 >= -eps) & (b2 >= -eps) & (b1 + b2 <= 1 + eps) & (t >= t_min)
    return np.where(ok, t, np.inf), b1, b2


def first_hits(surface, origins, directions, t_min, quads: int = 160,
               newton_steps: int = 30) -> ReferenceHits:
    """The reference first hit of each ray on `surface` (a handsculpt.HandSurface, read only for
    its knots and control points)."""
    ref = SplineReference.of(surface)
    params, points = _tessellation(ref, quads)
    m = len(origins)
    best_t = np.full(m, np.inf)
    best_uv = np.zeros((m, 2))
    for i0 in range(0, quads, BLOCK):
        for j0 in range(0, quads, BLOCK):
            size = min(BLOCK, quads - i0, quads - j0)
            block = points[i0:i0 + size + 1, j0:j0 + size + 1].reshape(-1, 3)
            lo, hi = block.min(0), block.max(0)
            pad = 1e-9 * np.linalg.norm(hi - lo) + 1e-12
            with np.errstate(divide="ignore", invalid="ignore"):
                t0 = (lo - pad - origins) / directions
                t1 = (hi + pad - origins) / directions
            near = np.nanmax(np.minimum(t0, t1), axis=1)
            far = np.nanmin(np.maximum(t0, t1), axis=1)
            rows = np.flatnonzero((near <= far) & (far >= t_min) & (near < best_t))
            if len(rows) == 0:
                continue
            corners, corner_uv = _block_triangles(points, params, i0, j0, size)
            for chunk in np.array_split(rows, max(1, len(rows) // 256)):
                t, b1, b2 = _intersect(origins[chunk], directions[chunk], t_min, corners)
                k = np.argmin(t, axis=1)
                tk = t[np.arange(len(chunk)), k]
                better = tk < best_t[chunk]
                sel = chunk[better]
                kb = k[better]
                w1 = b1[better, kb]
                w2 = b2[better, kb]
                w0 = 1.0 - w1 - w2
                uv = corner_uv[kb]
                best_t[sel] = tk[better]
                best_uv[sel] = w0[:, None] * uv[:, 0] + w1[:, None] * uv[:, 1] + w2[:, None] * uv[:, 2]
    hit = np.isfinite(best_t)
    exact = np.zeros(m, bool)
    uv = best_uv.copy()
    t = best_t.copy()
    idx = np.flatnonzero(hit)
    if len(idx):
        scale = np.linalg.norm(points.reshape(-1, 3).max(0) - points.reshape(-1, 3).min(0))
        x = np.column_stack([uv[idx], t[idx]])
        o, d = origins[idx], directions[idx]
        for _ in range(newton_steps):
            s, su, sv = ref.frame(np.clip(x[:, 0], 0, 1), np.clip(x[:, 1], 0, 1))
            f = s - (o + x[:, 2:3] * d)
            # [S_u S_v -D] step = -f by Cramer's rule (a singular system gives no step).
            c0, c1, c2, r = su, sv, -d, -f
            det = np.einsum("kx,kx->k", c0, np.cross(c1, c2))
            with np.errstate(all="ignore"):
                step = np.column_stack([np.einsum("kx,kx->k", r, np.cross(c1, c2)),
                                        np.einsum("kx,kx->k", c0, np.cross(r, c2)),
                                        np.einsum("kx,kx->k", c0, np.cross(c1, r))]) / det[:, None]
            x = x + np.nan_to_num(step, nan=0.0, posinf=0.0, neginf=0.0)
            x[:, :2] = np.clip(x[:, :2], 0.0, 1.0)
        s = ref.points(x[:, 0], x[:, 1])
        residual = np.linalg.norm(s - (o + x[:, 2:3] * d), axis=1)
        cell = 3.0 / quads
        local = np.all(np.abs(x[:, :2] - uv[idx]) <= cell, axis=1)
        good = (residual <= 1e-9 * scale) & local & (x[:, 2] >= t_min)
        exact[idx[good]] = True
        uv[idx[good]] = x[good, :2]
        t[idx[good]] = x[good, 2]
    pts = np.full((m, 3), np.nan)
    if hit.any():
        pts[hit] = ref.points(uv[hit, 0], uv[hit, 1])
    return ReferenceHits(hit=hit, exact=exact, uv=uv, t=t, points=pts)


# --- the comparison cases -------------------------------------------------------------------

@dataclasses.dataclass
class Case:
    name: str
    hand: str            # flat, curled, grasp, folded, noisy
    mode: str            # front, behind, parallel, grazing, near
    seed: int = 0


HANDS = ("flat", "curled", "grasp", "folded", "noisy")
MODES = ("front", "behind", "parallel")


def hand_grid7(hand: str, seed: int) -> np.ndarray:
    """The 7x7 grid of a named hand (mm), border 20 mm."""
    import handsculpt as hs
    from handsculpt import sample
    from handsculpt.hand import SENSOR_NAMES, HandModel

    rng = np.random.default_rng(seed)
    if hand == "flat":
        grid5 = sample.grasp_grid(0.0)
    elif hand == "curled":
        grid5 = sample.grasp_grid(0.5)
    elif hand == "grasp":
        grid5 = sample.grasp_grid(1.0)
    elif hand == "folded":  # 0.9 rad at every finger and thumb flexion joint
        angles = np.zeros(len(SENSOR_NAMES))
        for k, name in enumerate(SENSOR_NAMES):
            if name.endswith(("_mcp", "_pip", "_dip", "_ip")):
                angles[k] = np.degrees(0.9)
        grid5 = HandModel().grid(angles)
    elif hand == "noisy":
        grid5 = sample.grasp_grid(0.4) + rng.normal(scale=3.0, size=(5, 5, 3))
    else:
        raise ValueError(hand)
    return hs.extend_grid(grid5, 20.0)


def setup(case: Case, vertices: int = 3000):
    """(surface, projection, float32 vertices, mesh size) of a case: vertices uniform in the
    hand's box grown by 30 mm; P_c 250 mm from the palm centre in front of or behind it, parallel
    rays onto the palm, a grazing P_c 5 degrees above the palm's plane at 300 mm, or P_c 0.1 mm
    in front of the palm."""
    import handsculpt as hs

    grid = hand_grid7(case.hand, case.seed)
    surface = hs.HandSurface(grid, *hs.chord_parameters(grid))
    c, n = np.asarray(surface.palm_center), np.asarray(surface.palm_normal)
    rng = np.random.default_rng(1000 + case.seed)
    lo, hi = grid.reshape(-1, 3).min(0) - 30.0, grid.reshape(-1, 3).max(0) + 30.0
    points = rng.uniform(lo, hi, size=(vertices, 3)).astype(np.float32)
    if case.mode == "front":
        proj = hs.CentralProjection(c + 250.0 * n)
    elif case.mode == "behind":
        proj = hs.CentralProjection(c - 250.0 * n)
    elif case.mode == "parallel":
        proj = hs.ParallelProjection(-n)
    elif case.mode == "grazing":
        side = np.cross(n, [1.0, 0.0, 0.0])
        side /= np.linalg.norm(side)
        a = np.radians(5.0)
        proj = hs.CentralProjection(c + 300.0 * (np.cos(a) * side + np.sin(a) * n))
    elif case.mode == "near":
        proj = hs.CentralProjection(c + 0.1 * n)
    else:
        raise ValueError(case.mode)
    return surface, proj, points, float(np.linalg.norm(hi - lo))


@dataclasses.dataclass
class Outcome:
    vertices: int
    paper_mapped: int
    lost: int             # mapped by the paper's triangles, unmapped by refine=True
    reference_hits: int
    reference_unmapped: int  # the reference hits the surface, refine=True leaves it unmapped
    compared: int         # mapped by refine=True and hit by the reference
    disagree: int         # of those, a different point of the surface (not the first hit)
    fallback: int
    rest_error: float     # max |bind-pose deform - V| / mesh size


def compare(case: Case, vertices: int = 3000, quads: int = 160) -> Outcome:
    import warnings

    import handsculpt as hs

    surface, proj, points, size = setup(case, vertices)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", hs.ProjectionWarning)
        b = hs.bind(points, surface, proj)
    paper = hs.bind(points, surface, proj, refine=False)
    central = proj.mode == "central"
    origins, directions, t_min, _ = rays(proj.center if central else None,
                                         None if central else proj.direction, points)
    ref = first_hits(surface, origins, directions, t_min, quads=quads)
    ours = SplineReference.of(surface).points(b.uv[:, 0].astype(np.float64),
                                              b.uv[:, 1].astype(np.float64))
    both = b.mapped & ref.hit
    far = np.linalg.norm(ours - ref.points, axis=1) > 1e-4 * size
    rest = hs.deform(b, points, surface, proj)
    return Outcome(
        vertices=len(points), paper_mapped=int(paper.mapped.sum()),
        lost=int((paper.mapped & ~b.mapped).sum()), reference_hits=int(ref.hit.sum()),
        reference_unmapped=int((ref.hit & ~b.mapped).sum()), compared=int(both.sum()),
        disagree=int((both & far).sum()), fallback=int(b.fallback_count),
        rest_error=float(np.abs(rest - points).max() / size))
