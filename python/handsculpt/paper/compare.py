"""The paper's comparisons, measured: the earlier method (paper §2) against the new one.

    python -m handsculpt.paper.compare --out out/compare [--quick]

For every mesh x motion x projection region, every frame of the simulated glove's motion is
deformed by

- the earlier method (``hs.bind_earlier`` / ``hs.deform_earlier``) with alpha = 0, 0.5 and 1;
- the new method with exact hits (``hs.bind(..., refine=True)``) and with the paper's hits
  (``refine=False``),

and measured with :func:`handsculpt.quality.measure` against the rest mesh. The earlier method
has no centre of projection (it always projects parallel onto its base plane), so its rows are
the same for every region; they are repeated under each region so that every table compares like
with like.

Outputs under ``--out``: ``results.csv`` (one row per mesh/motion/region/method/frame),
``summary.md`` (maxima per mesh/motion/region/method, totals, and the verdict), ``verdict.md``,
``table1.md`` (the paper's Table 1 beside our timings, also printed) and ``plots-<motion>.png``.

Meshes (built here, in millimetres, placed on the palm side of the hand as in the paper's plates):
a button (a flattened capsule with four dimples), the Utah teapot at about 529 and 2081 vertices
(tessellated from its 32 Bezier patches), an apple (a sphere with an apple profile and dimples at
top and bottom) and a face (Suzanne, subdivided once, through bpy when it is installed).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import re
import sys
import time
from pathlib import Path

import numpy as np

import handsculpt as hs
from handsculpt import quality, sample
from handsculpt.devices.simulated import blend_sequence
from handsculpt.hand import HandModel, gesture_angles

DATA = Path(__file__).resolve().parents[1] / "data"
BORDER_MM = 30.0
RAMP = "linear"
GAP_MM = 8.0                                   # between the palm and the object at bind

# The paper's Table 1 (200 MHz MIPS R4400): vertices, mapping total (s), per vertex (ms),
# modification total (s), per vertex (ms). Fit: 0.005-0.01 s.
PAPER_TABLE1 = {
    "button": ("Button", 701, 0.35, 0.50, 0.35, 0.050),
    "teapot-high": ("Teapot (high)", 2081, 1.00, 0.48, 0.11, 0.055),
    "teapot-low": ("Teapot (low)", 529, 0.26, 0.49, 0.03, 0.055),
    "apple": ("Apple", 867, 0.45, 0.52, 0.05, 0.050),
    "face": ("Face", 2278, 0.86, 0.38, 0.13, 0.055),
}
PAPER_FIT_S = (0.005, 0.01)

# Motions: the simulated glove's sequences (gesture, seconds); push is built separately.
MOTIONS = {
    "grasp": [("flat", 0.5), ("cup", 1.0), ("grasp", 1.0)],
    "push": None,
    "pinch": [("flat", 0.5), ("cup", 1.0), ("pinch", 1.0)],
}
PUSH_FRACTION = 0.25                           # of the object's size along the palm normal
PUSH_CUP = 0.35                                # how far towards "cup" the push closes
REGIONS = {
    "reduced": 250.0,                          # P_c in front of hand and object (d_c > 0)
    "enlarged": -160.0,                        # P_c behind the hand (d_c < 0)
    "parallel": None,
}
METHODS = ("earlier a=0", "earlier a=0.5", "earlier a=1", "new exact", "new paper hits")
EARLIER_ALPHA = {"earlier a=0": 0.0, "earlier a=0.5": 0.5, "earlier a=1": 1.0}

CSV_COLUMNS = ["mesh", "vertices", "faces", "motion", "region", "method", "frame", "time_s",
               "mapped", "inverted_faces", "degenerate_faces", "self_intersections",
               "rest_self_intersections", "extra_self_intersections", "stretch_mean",
               "stretch_max", "volume_change", "border_jump", "max_displacement_mm"]


# ---------------------------------------------------------------------------------------------
# Meshes


@dataclasses.dataclass
class Mesh:
    key: str
    title: str
    vertices: np.ndarray                       # (n, 3) float32, centred, mm
    faces: np.ndarray                          # (m, 3) int64
    target: int                                # the paper's vertex count
    note: str = ""


def weld(points: np.ndarray, faces: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merges points closer than about `tol` (by rounding), drops triangles that collapse and
    duplicate triangles; returns (points, faces) with unused points removed."""
    keys = np.round(points / tol).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    f = inverse[faces]
    ok = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[ok]
    _, keep = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    f = f[np.sort(keep)]
    used, f = np.unique(f, return_inverse=True)
    return points[first][used], f.reshape(-1, 3)


def _bernstein3(t: np.ndarray) -> np.ndarray:
    s = 1.0 - t
    return np.stack([s ** 3, 3 * s * s * t, 3 * s * t * t, t ** 3], axis=-1)


def teapot_mesh(segments: int) -> tuple[np.ndarray, np.ndarray]:
    """The Utah teapot's 32 bicubic patches, each sampled on a segments x segments grid, split
    into triangles and welded: (vertices (n, 3) float64 in the data's units, z up; faces)."""
    data = json.loads((DATA / "teapot.json").read_text(encoding="utf-8"))
    points = np.asarray(data["vertices"] if "vertices" in data else data["points"], np.float64)
    patches = np.asarray(data["patches"], np.int64) - 1
    t = np.linspace(0.0, 1.0, segments + 1)
    b = _bernstein3(t)                                         # (s+1, 4)
    k = segments + 1
    all_points, all_faces = [], []
    ii, jj = np.meshgrid(np.arange(segments), np.arange(segments), indexing="ij")
    a = (ii * k + jj).reshape(-1)
    quads = np.stack([a, a + k, a + k + 1, a + 1], axis=1)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    for p, patch in enumerate(patches):
        control = points[patch].reshape(4, 4, 3)
        surf = np.einsum("ui,vj,ijc->uvc", b, b, control).reshape(-1, 3)
        all_faces.append(tris + p * k * k)
        all_points.append(surf)
    pts = np.concatenate(all_points)
    faces = np.concatenate(all_faces)
    span = float(np.ptp(pts, axis=0).max())
    return weld(pts, faces, span * 1e-5)


def teapot_segments(target: int) -> int:
    """The per-patch sampling whose welded teapot is nearest `target` vertices."""
    best = min(range(2, 16), key=lambda s: abs(len(teapot_mesh(s)[0]) - target))
    return best


def _centre(v: np.ndarray) -> np.ndarray:
    return v - (v.min(axis=0) + v.max(axis=0)) / 2.0


def make_teapot(key: str, target: int, segments: int | None = None) -> Mesh:
    seg = segments if segments is not None else teapot_segments(target)
    v, f = teapot_mesh(seg)
    # z up in the data -> the hand's y (fingers' direction): the teapot's side faces the palm.
    v = np.stack([v[:, 0], v[:, 2], v[:, 1]], axis=1) * (110.0 / np.ptp(v[:, 0]))
    v[:, 2] *= -1.0                                            # a rotation, not a mirror
    title = "Teapot (high)" if key == "teapot-high" else "Teapot (low)"
    return Mesh(key, title, _centre(v).astype(np.float32), f, target,
                f"{seg}x{seg} samples per patch, welded")


def make_button(target: int = 701) -> Mesh:
    """A flattened capsule (a pill: round rim, flat faces) with four dimples on each face."""
    v, f = sample.uv_sphere(target)
    v = np.asarray(v, np.float64)
    radius, half = 40.0, 7.0
    z = np.sign(v[:, 2]) * np.abs(v[:, 2]) ** 0.35 * half
    xy = v[:, :2] * radius
    holes = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) * radius * 0.28
    dist2 = ((xy[:, None, :] - holes[None]) ** 2).sum(-1)
    dimple = np.exp(-dist2 / (radius * 0.12) ** 2).sum(1)
    z = z * (1.0 - 0.6 * np.minimum(dimple, 1.0))
    out = np.column_stack([xy, z])
    return Mesh("button", "Button", out.astype(np.float32), np.asarray(f, np.int64), target,
                "a flattened capsule with four dimples each side (holes not cut through)")


def make_apple(target: int = 867) -> Mesh:
    """A sphere with an apple's profile: wider than tall, a deep dimple at the stem, a shallow
    one underneath."""
    v, f = sample.uv_sphere(target)
    v = np.asarray(v, np.float64)
    theta = np.arccos(np.clip(v[:, 2] / np.linalg.norm(v, axis=1), -1.0, 1.0))
    r = (1.0 + 0.08 * np.sin(theta) ** 2 - 0.06 * np.cos(theta)
         - 0.35 * np.exp(-(theta / 0.45) ** 2) - 0.12 * np.exp(-((math.pi - theta) / 0.4) ** 2))
    out = v / np.linalg.norm(v, axis=1, keepdims=True) * r[:, None] * 42.0
    out[:, 2] *= 0.92
    # Stem up -> the hand's y (towards the fingers).
    out = np.stack([out[:, 0], out[:, 2], -out[:, 1]], axis=1)
    return Mesh("apple", "Apple", _centre(out).astype(np.float32), np.asarray(f, np.int64), target,
                "UV sphere with an apple profile and top/bottom dimples")


def make_face(target: int = 2278) -> Mesh | None:
    """Suzanne subdivided once (bmesh), triangulated; None without bpy."""
    try:
        import bpy  # noqa: F401  (bmesh is importable only after bpy)
        import bmesh
    except ImportError:
        return None
    bm = bmesh.new()
    bmesh.ops.create_monkey(bm)
    bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=1, use_grid_fill=True, smooth=1.0)
    bmesh.ops.triangulate(bm, faces=bm.faces[:])
    bm.verts.ensure_lookup_table()
    v = np.array([vert.co[:] for vert in bm.verts], np.float64)
    f = np.array([[vert.index for vert in face.verts] for face in bm.faces], np.int64)
    bm.free()
    # Suzanne looks along -y with z up; turn her to look along -z (at the palm), top -> hand y.
    v = np.stack([v[:, 0], v[:, 2], v[:, 1]], axis=1) * np.array([1.0, 1.0, 1.0])
    v[:, 0] *= -1.0                                           # keeps it a rotation
    v = v * (120.0 / np.ptp(v[:, 0]))
    return Mesh("face", "Face", _centre(v).astype(np.float32), f, target,
                "Suzanne, one smoothed subdivision (bmesh), triangulated")


def build_meshes(quick: bool) -> tuple[list[Mesh], list[str]]:
    notes = []
    if quick:
        return [make_button(300), make_teapot("teapot-low", 529, segments=4)], notes
    meshes = [make_button(), make_teapot("teapot-high", 2081), make_teapot("teapot-low", 529),
              make_apple()]
    face = make_face()
    if face is None:
        notes.append("bpy is not installed: the face (Suzanne) was skipped.")
    else:
        meshes.append(face)
    return meshes, notes


# ---------------------------------------------------------------------------------------------
# Hands and placement


def hand_frames(motion: str, frames: int, model: HandModel, size_mm: float) -> np.ndarray:
    """(frames, 7, 7, 3) extended hand grids (mm) of a motion."""
    if motion == "push":
        s = np.linspace(0.0, 1.0, frames)
        ramp = s * s * (3.0 - 2.0 * s)
        flat, cup = gesture_angles("flat"), gesture_angles("cup")
        angles = flat[None] + (PUSH_CUP * ramp)[:, None] * (cup - flat)[None]
        grids5 = model.grid(angles)
        g7 = hs.extend_grid(grids5[0], BORDER_MM)
        surf = hs.HandSurface(g7, *hs.chord_parameters(g7))
        towards = np.asarray(surf.palm_normal) * model.palm_sign
        grids5 = grids5 + (PUSH_FRACTION * size_mm * ramp)[:, None, None, None] * towards
    else:
        seq = MOTIONS[motion]
        duration = sum(d for _, d in seq)
        grids5 = model.grid(blend_sequence(seq, np.linspace(0.0, duration, frames)))
    return np.stack([hs.extend_grid(g, BORDER_MM) for g in grids5])


def place(mesh: Mesh, grid7: np.ndarray, palm_sign: float) -> np.ndarray:
    """The mesh on the palm side of the flat hand: its centre over the hand surface's middle,
    its near side GAP_MM from the palm."""
    surf = hs.HandSurface(grid7, *hs.chord_parameters(grid7))
    normal = np.asarray(surf.palm_normal) * palm_sign
    middle = surf.evaluate([[0.5, 0.5]])[0]
    v = mesh.vertices.astype(np.float64)
    near = float(-(v @ normal).min())
    return (v + middle + (near + GAP_MM) * normal).astype(np.float32)


def projection(region: str, surf: hs.HandSurface, palm_sign: float):
    dc = REGIONS[region]
    if dc is None:
        return hs.ParallelProjection.from_palm(surf, palm_sign)
    return hs.CentralProjection.from_palm(surf, dc, palm_sign)


# ---------------------------------------------------------------------------------------------
# Measuring


def _edges(faces: np.ndarray) -> np.ndarray:
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def earlier_weight(mapped: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """A weight for quality.border_jump for the earlier method, which has no border ring: 1 on
    mapped vertices, 0 on unmapped ones, 0.5 on the mapped vertices with an unmapped neighbour
    (the edge of its influence)."""
    w = mapped.astype(np.float64)
    a, b = edges[:, 0], edges[:, 1]
    cross = mapped[a] != mapped[b]
    edge_verts = np.concatenate([a[cross], b[cross]])
    edge_verts = edge_verts[mapped[edge_verts]]
    w[edge_verts] = 0.5
    return w


def _row(mesh: Mesh, rest: np.ndarray, motion, region, method, frame, t, mapped, m, deformed):
    extra = m["self_intersections"] - m["rest_self_intersections"]
    disp = float(np.linalg.norm(deformed.astype(np.float64) - rest, axis=1).max())
    return {
        "mesh": mesh.key, "vertices": len(rest), "faces": len(mesh.faces), "motion": motion,
        "region": region, "method": method, "frame": frame, "time_s": round(float(t), 4),
        "mapped": int(mapped), "inverted_faces": m["inverted_faces"],
        "degenerate_faces": m["degenerate_faces"], "self_intersections": m["self_intersections"],
        "rest_self_intersections": m["rest_self_intersections"],
        "extra_self_intersections": extra,
        "stretch_mean": m["stretch_mean"], "stretch_max": m["stretch_max"],
        "volume_change": m["volume_change"], "border_jump": m["border_jump"],
        "max_displacement_mm": disp,
    }


def run_case(mesh: Mesh, motion: str, regions: list[str], frames: int, model: HandModel):
    """All rows of one mesh x motion (every region, every method), and the timings."""
    size = float(np.ptp(mesh.vertices, axis=0).max())
    grids = hand_frames(motion, frames, model, size)
    rest = place(mesh, grids[0], model.palm_sign)
    rest64 = rest.astype(np.float64)
    faces = mesh.faces
    edges = _edges(faces)
    times = np.linspace(0.0, 1.0, frames)
    rows, timing = [], {}
    rest_si = quality.self_intersections(rest64, faces)

    def measured(deformed, weight):
        m = quality.measure(rest64, deformed, faces, weight=weight)
        assert m["rest_self_intersections"] == rest_si
        return m

    # The earlier method: independent of the region; measured once, listed under each region.
    eb = hs.bind_earlier(rest, grids[0])
    emapped = np.asarray(eb.mapped, bool)
    ew = earlier_weight(emapped, edges)
    earlier_rows = []
    out = np.empty_like(rest)
    for method, alpha in EARLIER_ALPHA.items():
        for k, g in enumerate(grids):
            hs.deform_earlier(eb, rest, g, alpha, out=out)
            m = measured(out, ew)
            earlier_rows.append((method, k, m, out.copy()))

    for region in regions:
        for method, alpha in EARLIER_ALPHA.items():
            for me, k, m, d in earlier_rows:
                if me == method:
                    rows.append(_row(mesh, rest64, motion, region, method, k, times[k],
                                     emapped.sum(), m, d))
        for method, refine in (("new exact", True), ("new paper hits", False)):
            surf = hs.HandSurface(grids[0], *hs.chord_parameters(grids[0]))
            proj = projection(region, surf, model.palm_sign)
            t0 = time.perf_counter()
            b = hs.bind(rest, surf, proj, refine=refine, ramp=RAMP)
            bind_s = time.perf_counter() - t0
            weight = np.asarray(b.weight, np.float64)
            deform_s, refit_s = [], []
            for k, g in enumerate(grids):
                t0 = time.perf_counter()
                surf.refit(g)
                refit_s.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                hs.deform(b, rest, surf, proj, out=out)
                deform_s.append(time.perf_counter() - t0)
                m = measured(out, weight)
                rows.append(_row(mesh, rest64, motion, region, method, k, times[k],
                                 b.mapped_count, m, out))
            timing[(region, method)] = (bind_s, deform_s, refit_s)
    return rows, timing, rest


def time_table1(mesh: Mesh, model: HandModel, repeats: int) -> dict:
    """Our Table 1 figures for a mesh: the grasp, the reduced region, exact hits."""
    size = float(np.ptp(mesh.vertices, axis=0).max())
    grids = hand_frames("grasp", 12, model, size)
    rest = place(mesh, grids[0], model.palm_sign)
    surf = hs.HandSurface(grids[0], *hs.chord_parameters(grids[0]))
    proj = projection("reduced", surf, model.palm_sign)
    bind_s, deform_s, refit_s = [], [], []
    b = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        b = hs.bind(rest, surf, proj, refine=True, ramp=RAMP)
        bind_s.append(time.perf_counter() - t0)
    out = np.empty_like(rest)
    for _ in range(repeats):
        for g in grids:
            t0 = time.perf_counter()
            surf.refit(g)
            refit_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            hs.deform(b, rest, surf, proj, out=out)
            deform_s.append(time.perf_counter() - t0)
    return {"vertices": len(rest), "map_s": float(np.median(bind_s)),
            "deform_s": float(np.median(deform_s)), "fit_s": float(np.median(refit_s)),
            "mapped": int(b.mapped_count)}


# ---------------------------------------------------------------------------------------------
# Writing


def _num(x, digits=3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return f"{x:.{digits}f}"


def summarise(rows: list[dict]) -> list[dict]:
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["mesh"], r["motion"], r["region"], r["method"]), []).append(r)
    out = []
    for (mesh, motion, region, method), rs in groups.items():
        vols = [abs(r["volume_change"]) for r in rs if r["volume_change"] is not None]
        jumps = [r["border_jump"] for r in rs if r["border_jump"] is not None]
        out.append({
            "mesh": mesh, "vertices": rs[0]["vertices"], "motion": motion, "region": region,
            "method": method, "frames": len(rs),
            "max_inverted": max(r["inverted_faces"] for r in rs),
            "max_extra_si": max(r["extra_self_intersections"] for r in rs),
            "bind_extra_si": next(r["extra_self_intersections"] for r in rs if r["frame"] == 0),
            "rest_si": rs[0]["rest_self_intersections"],
            "max_stretch": max(r["stretch_max"] for r in rs),
            "max_volume": max(vols) if vols else None,
            "max_border_jump": max(jumps) if jumps else None,
        })
    return out


def totals(summary: list[dict]) -> dict[str, dict]:
    """Per method, over all mesh/motion/region cases: sums of the maxima and case counts."""
    res = {}
    for method in METHODS:
        rs = [s for s in summary if s["method"] == method]
        res[method] = {"cases": len(rs), "sum_extra_si": sum(s["max_extra_si"] for s in rs),
                       "sum_inverted": sum(s["max_inverted"] for s in rs),
                       "sum_bind_si": sum(s["bind_extra_si"] for s in rs),
                       "cases_with_si": sum(1 for s in rs if s["max_extra_si"] > 0),
                       "cases_with_inverted": sum(1 for s in rs if s["max_inverted"] > 0)}
    return res


def head_to_head(summary: list[dict], a: str, b: str) -> tuple[int, int, int]:
    """Cases where method b has fewer / as many / more extra self-intersections than a."""
    idx = {(s["mesh"], s["motion"], s["region"], s["method"]): s for s in summary}
    fewer = same = more = 0
    for (mesh, motion, region, method), s in idx.items():
        if method != a:
            continue
        o = idx.get((mesh, motion, region, b))
        if o is None:
            continue
        if o["max_extra_si"] < s["max_extra_si"]:
            fewer += 1
        elif o["max_extra_si"] == s["max_extra_si"]:
            same += 1
        else:
            more += 1
    return fewer, same, more


def verdict_text(summary: list[dict]) -> str:
    tot = totals(summary)
    e, n, p = tot["earlier a=0.5"], tot["new exact"], tot["new paper hits"]
    fewer, same, more = head_to_head(summary, "earlier a=0.5", "new exact")
    pf, ps, pm = head_to_head(summary, "earlier a=0.5", "new paper hits")
    best_e = min(("earlier a=0", "earlier a=0.5", "earlier a=1"),
                 key=lambda m: tot[m]["sum_extra_si"])
    if n["sum_extra_si"] < e["sum_extra_si"] and fewer > more:
        claim = "The figures support the paper's claim"
    elif n["sum_extra_si"] == e["sum_extra_si"] and fewer == more:
        claim = "The figures neither support nor contradict the paper's claim"
    else:
        claim = "The figures do not support the paper's claim"
    return (
        f"**Verdict.** {claim} that the new method alleviates the self-intersections of the "
        f"earlier one. Over {e['cases']} mesh/motion/region cases, the largest number of "
        f"self-intersecting face pairs beyond the rest mesh's own, summed over the cases, is "
        f"{e['sum_extra_si']} for the earlier method (alpha = 0.5; {e['cases_with_si']} cases "
        f"with any), {n['sum_extra_si']} for the new method with exact hits "
        f"({n['cases_with_si']} cases with any) and {p['sum_extra_si']} with the paper's hits "
        f"({p['cases_with_si']} cases with any). Case by case, the new method with exact hits has "
        f"fewer in {fewer}, as many in {same} and more in {more} cases than the earlier method "
        f"(paper's hits: fewer in {pf}, as many in {ps}, more in {pm}). Inverted faces, summed "
        f"the same way: {e['sum_inverted']} (earlier, alpha = 0.5), {n['sum_inverted']} (new, "
        f"exact hits), {p['sum_inverted']} (new, paper's hits). The best earlier blend here is "
        f"{best_e} with {tot[best_e]['sum_extra_si']} self-intersecting pairs. Part of the "
        f"earlier method's count is there before the hand moves: at the bind pose (frame 0) it "
        f"already gives {e['sum_bind_si']} pairs summed over the cases (the new method: "
        f"{n['sum_bind_si']} with exact hits, {p['sum_bind_si']} with the paper's hits; a "
        f"negative figure is fewer pairs than the rest mesh's own), because "
        f"its Bezier surface through the flat hand's grid is not the base plane's uniform "
        f"parameter rectangle (it is only for a parallelogram grid, and a hand's fingers "
        f"splay). These are the "
        f"simulated motions and the meshes above, not the paper's recorded sessions; the earlier "
        f"method's figures do not depend on the projection region.\n")


def write_summary(path: Path, summary: list[dict], meshes: list[Mesh], notes: list[str],
                  verdict: str, frames: int) -> None:
    lines = ["# HandSculpt: the earlier method against the new one", "",
             f"Frames per motion: {frames}. Border {BORDER_MM:g} mm, ramp {RAMP}. Regions: reduced "
             f"(P_c {REGIONS['reduced']:g} mm in front of the palm), enlarged (P_c "
             f"{-REGIONS['enlarged']:g} mm behind the hand), parallel. Push: the hand moves "
             f"{PUSH_FRACTION:g} x the object's size along the palm normal while cupping "
             f"{PUSH_CUP:g} of the way.", "", "## Meshes", "",
             "| mesh | vertices | paper | off by | faces | rest self-intersections | built as |",
             "|---|---|---|---|---|---|---|"]
    rest_si = {s["mesh"]: s["rest_si"] for s in summary}
    for m in meshes:
        off = 100.0 * (len(m.vertices) - m.target) / m.target
        lines.append(f"| {m.key} | {len(m.vertices)} | {m.target} | {off:+.1f}% | {len(m.faces)} "
                     f"| {rest_si.get(m.key, 'n/a')} | {m.note} |")
    lines += [""] + [f"- {n}" for n in notes] + ["", "## Maxima over the frames", "",
              "si+ = self-intersecting face pairs beyond the rest mesh's own; |dV| = |volume "
              "change| (closed meshes only); jump = quality.border_jump (earlier method: across "
              "the edge of its mapped region).", "",
              "| mesh | motion | region | method | inverted | si+ | stretch max | abs dV | jump |",
              "|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        lines.append(f"| {s['mesh']} | {s['motion']} | {s['region']} | {s['method']} | "
                     f"{s['max_inverted']} | {s['max_extra_si']} | {_num(s['max_stretch'])} | "
                     f"{_num(s['max_volume'])} | {_num(s['max_border_jump'])} |")
    tot = totals(summary)
    lines += ["", "## Totals over all cases", "",
              "| method | cases | sum of max si+ | cases with si+ | sum of max inverted | "
              "cases with inverted | sum of si+ at the bind pose (frame 0) |",
              "|---|---|---|---|---|---|---|"]
    for method in METHODS:
        t = tot[method]
        lines.append(f"| {method} | {t['cases']} | {t['sum_extra_si']} | {t['cases_with_si']} | "
                     f"{t['sum_inverted']} | {t['cases_with_inverted']} | {t['sum_bind_si']} |")
    lines += ["", "Case by case against the earlier method (alpha = 0.5), by max si+:", "",
              "| method | fewer | as many | more |", "|---|---|---|---|"]
    for method in ("earlier a=0", "earlier a=1", "new exact", "new paper hits"):
        f, s, m = head_to_head(summary, "earlier a=0.5", method)
        lines.append(f"| {method} | {f} | {s} | {m} |")
    lines += ["", "## Verdict", "", verdict]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8", newline="\n")


def table1_text(ours: dict[str, dict], threads: int) -> str:
    lines = ["# Table 1 side by side", "",
             "Paper: 200 MHz MIPS R4400. Ours: this machine, the C++ core with "
             f"{threads} threads, exact hits, the reduced region, the grasp; medians. Mapping = "
             "hs.bind, modification = hs.deform per frame, fit = HandSurface.refit per frame. "
             "Ratio = paper / ours (how many times faster). Timings are reported, not asserted.",
             "",
             "| model | vertices (paper / ours) | mapping total (paper / ours / ratio) | "
             "mapping per vertex | modification total (paper / ours / ratio) | "
             "modification per vertex | fit (paper / ours / ratio) |",
             "|---|---|---|---|---|---|---|"]
    for key, o in ours.items():
        title, nv, map_s, map_v, mod_s, mod_v = PAPER_TABLE1[key]
        n = o["vertices"]
        omv, odv = o["map_s"] / n * 1e3, o["deform_s"] / n * 1e3
        fit_mid = sum(PAPER_FIT_S) / 2
        lines.append(
            f"| {title} | {nv} / {n} | {map_s:.2f} s / {o['map_s'] * 1e3:.3f} ms / "
            f"{map_s / o['map_s']:.0f}x | {map_v:.2f} ms / {omv * 1e3:.3f} us / "
            f"{map_v / omv:.0f}x | {mod_s:.2f} s / {o['deform_s'] * 1e3:.3f} ms / "
            f"{mod_s / o['deform_s']:.0f}x | {mod_v:.3f} ms / {odv * 1e3:.4f} us / "
            f"{mod_v / odv:.0f}x | {PAPER_FIT_S[0]}-{PAPER_FIT_S[1]} s / "
            f"{o['fit_s'] * 1e6:.1f} us / {fit_mid / o['fit_s']:.0f}x |")
    return "\n".join(lines) + "\n"


def plot(path: Path, rows: list[dict], motion: str, meshes: list[str], regions: list[str]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"earlier a=0": "#bbbbbb", "earlier a=0.5": "#d62728", "earlier a=1": "#ff9896",
               "new exact": "#1f77b4", "new paper hits": "#2ca02c"}
    fig, axes = plt.subplots(len(regions), len(meshes), squeeze=False,
                             figsize=(max(2.3 * len(meshes), 5.0) + 0.6, 1.9 * len(regions) + 0.8), dpi=72)
    for i, region in enumerate(regions):
        for j, mesh in enumerate(meshes):
            ax = axes[i][j]
            for method in METHODS:
                rs = [r for r in rows if r["motion"] == motion and r["region"] == region
                      and r["mesh"] == mesh and r["method"] == method]
                if not rs:
                    continue
                f = [r["frame"] for r in rs]
                ax.plot(f, [r["extra_self_intersections"] for r in rs], "-", color=colours[method],
                        lw=1.4, label=method if (i, j) == (0, 0) else None)
                ax.plot(f, [r["inverted_faces"] for r in rs], ":", color=colours[method], lw=1.2)
            ax.tick_params(labelsize=6)
            if i == 0:
                ax.set_title(mesh, fontsize=8)
            if j == 0:
                ax.set_ylabel(region, fontsize=8)
            if i == len(regions) - 1:
                ax.set_xlabel("frame", fontsize=7)
    fig.suptitle(f"{motion}: self-intersecting pairs beyond rest (solid), inverted faces "
                 "(dotted)", fontsize=9)
    fig.legend(loc="lower center", ncol=5 if len(meshes) > 3 else 3, fontsize=6, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 0.95))
    fig.savefig(path)
    plt.close(fig)


def _csv_value(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return v


def write_csv(path: Path, rows: list[dict], columns: list[str]) -> None:
    """The rows as CSV with a header of `columns` (None as an empty cell, floats in full)."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_value(r[k]) for k in columns})


def run(out: Path, quick: bool = False, frames: int | None = None, docs: Path | None = None,
        stream=sys.stdout) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    frames = frames or (4 if quick else 16)
    model = HandModel(handedness="right", size=1.0)
    meshes, notes = build_meshes(quick)
    rows, timings = [], {}
    for mesh in meshes:
        for i, motion in enumerate(MOTIONS):
            regions = [list(REGIONS)[i]] if quick else list(REGIONS)
            r, t, _ = run_case(mesh, motion, regions, frames, model)
            rows += r
            timings[(mesh.key, motion)] = t
            print(f"{mesh.key} ({len(mesh.vertices)} vertices) {motion}: {len(r)} rows",
                  file=stream)
    write_csv(out / "results.csv", rows, CSV_COLUMNS)
    summary = summarise(rows)
    verdict = verdict_text(summary)
    write_summary(out / "summary.md", summary, meshes, notes, verdict, frames)
    (out / "verdict.md").write_text(verdict, encoding="utf-8", newline="\n")

    ours = {m.key: time_table1(m, model, 2 if quick else 7) for m in meshes
            if m.key in PAPER_TABLE1}
    table1 = table1_text(ours, hs.get_num_threads())
    (out / "table1.md").write_text(table1, encoding="utf-8", newline="\n")
    (out / "table1.json").write_text(json.dumps(ours, indent=1), encoding="utf-8", newline="\n")

    plots = []
    mesh_keys = [m.key for m in meshes]
    for i, motion in enumerate(MOTIONS):
        regions = sorted({r["region"] for r in rows if r["motion"] == motion},
                         key=list(REGIONS).index)
        p = out / f"plots-{motion}.png"
        plot(p, rows, motion, mesh_keys, regions)
        plots.append(p)
    if docs is not None:
        docs.mkdir(parents=True, exist_ok=True)
        (docs / "compare-self-intersections.png").write_bytes(plots[0].read_bytes())
    print("", file=stream)
    print(table1, file=stream)
    print(verdict, file=stream)
    return {"rows": rows, "summary": summary, "verdict": verdict, "table1": ours,
            "meshes": meshes, "plots": plots}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m handsculpt.paper.compare",
                                     description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out/compare"))
    parser.add_argument("--quick", action="store_true",
                        help="small meshes, 4 frames, one region per motion (for tests)")
    parser.add_argument("--frames", type=int, default=None, help="frames per motion")
    parser.add_argument("--docs", type=Path, default=None,
                        help="also copy the grasp plot to DOCS/compare-self-intersections.png")
    args = parser.parse_args(argv)
    run(args.out, quick=args.quick, frames=args.frames, docs=args.docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
