"""The manual's pictures drawn from the core (docs/img/), each by its own function below.

docs/img/projection-regions.png, the regions P_c maps (paper §5.2): a flat hand surface
(sample.grasp_grid(0), its border ring added) and a plane of points 60 mm in front of its palm are
bound three ways with hs.bind: a central projection from P_c 250 mm in front of the palm (the
region of the plane that maps is smaller than the hand: reduced), from P_c 250 mm behind the hand
(larger: enlarged) and a parallel projection along the palm normal (the hand's own size). Each
panel shows the plane seen along the palm normal, a point coloured by its border weight where it
maps and grey where its ray misses the hand, with the hand's outline.

docs/img/two-hand-weights.png, the two-hand blend weights (docs/two-hands.md): a UV sphere of
radius 55 mm held between a left and a right palm facing each other
(handsculpt.paper.two_palms.TwoPalms, palms compare.GAP_MM from the sphere, P_c CENTER_MM in front
of each palm), bound to both hands and combined by TwoHandBinding's default rule ("distance",
hs.blend_weights). Seen from beside the gap, a little from above and turned so that the palms
show as surfaces: left, the rest sphere, each face coloured by the left hand's blend weight
gamma_left (0: all the right hand's, 1: all the left's; grey: neither hand maps it), with both
hands' 7x7 grids (red: left, blue: right); right,
the sphere deformed by TwoHandBinding.deform at the last frame of TwoPalms' "squeeze" (both palms
moved in, the fingers closing over it), coloured by the same weights, with the hands' grids of
that frame and the rest sphere's outline dashed.

docs/img/replay-hand-mesh.png, a replayed recording beside its mesh (docs/batch.md): the Leap
recording tests/data/recordings/leap-playback/pinch.json.lz read by
handsculpt.logs.importers.leap.import_leap (a joints log, mediapipe21) and played back by
handsculpt.logs.Replay.grids_at at four times from its start to its end, the batch path's
resampling. A UV sphere of radius 35 mm, GAP_MM in front of the palm, is bound with hs.bind to
the hand at the first time (border 20 mm, P_c 250 mm in front of the palm: the add-on's
defaults) and deformed with hs.deform at each time (surface refitted with the bind's parameters,
the bind-time P_c), as handsculpt batch does. Each panel, titled with the time since the
recording's start, shows the hand's 5x5 grid (red dots and lines) and the deformed sphere, each
face coloured by how far it moved from t = 0 (mm) and shaded by its facing, with the bind-time
sphere's outline dashed; one fixed view, halfway between the bind-time palm's face and its
profile.

Run with the project's Python: `.venv/bin/python scripts/docs_pictures.py [--out docs/img]`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

import handsculpt as hs  # noqa: E402
from handsculpt.atomic import atomic_open  # noqa: E402
from handsculpt import sample  # noqa: E402
from handsculpt.logs import Replay  # noqa: E402
from handsculpt.logs.importers.leap import import_leap  # noqa: E402
from handsculpt.paper import compare  # noqa: E402
from handsculpt.paper.two_palms import TwoPalms  # noqa: E402
from handsculpt.two_hands import HANDS, TwoHandBinding  # noqa: E402

BORDER_MM, DC_MM, PLANE_MM = 20.0, 250.0, 60.0   # the add-on's border and d_c (BindSettings)
TWO_HAND_RADIUS_MM = 55.0                        # the sphere of scripts/bench_two_hands.py
REPLAY_RADIUS_MM = 35.0                          # a ball smaller than the hand's palm
REPLAY = ROOT / "tests" / "data" / "recordings" / "leap-playback" / "pinch.json.lz"
REPLAY_TIMES = 4


def palm_frame(surface):
    """(centre, unit normal towards the palm side, two unit axes in the palm's plane)."""
    center = np.asarray(surface.palm_center, dtype=np.float64)
    normal = np.asarray(surface.palm_normal, dtype=np.float64)
    normal /= np.linalg.norm(normal)
    axis = np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0])
    axis /= np.linalg.norm(axis)
    return center, normal, axis, np.cross(normal, axis)


def regions(n: int = 121):
    """{title: (plane (n*n, 2) in the palm axes, mapped, weight)} and the outline (k, 2)."""
    grid7 = hs.extend_grid(sample.grasp_grid(0.0), BORDER_MM)
    surface = hs.HandSurface(grid7, *hs.chord_parameters(grid7))
    center, normal, a, b = palm_frame(surface)
    span = np.linspace(-200.0, 200.0, n)
    s, t = np.meshgrid(span, span, indexing="ij")
    flat = np.stack([s.ravel(), t.ravel()], axis=1)
    plane = center + PLANE_MM * normal + flat[:, :1] * a + flat[:, 1:] * b
    projections = {
        f"reduced: P_c {DC_MM:.0f} mm in front": hs.CentralProjection(center + DC_MM * normal),
        f"enlarged: P_c {DC_MM:.0f} mm behind": hs.CentralProjection(center - DC_MM * normal),
        "parallel: P_c at infinity": hs.ParallelProjection(-normal),
    }
    found = {}
    for title, projection in projections.items():
        binding = hs.bind(plane.astype(np.float32), surface, projection, refine=True)
        found[title] = (flat, np.asarray(binding.mapped, bool), np.asarray(binding.weight))
    ring = np.concatenate([grid7[0], grid7[1:, -1], grid7[-1, ::-1], grid7[::-1, 0]])
    outline = np.stack([(ring - center) @ a, (ring - center) @ b], axis=1)
    return found, outline


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_regions(out: Path) -> Path:
    plt = _pyplot()
    found, outline = regions()
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.9), dpi=90)
    for ax, (title, (flat, mapped, weight)) in zip(axes, found.items()):
        ax.scatter(*flat[~mapped].T, s=2, c="0.85", lw=0)
        ax.scatter(*flat[mapped].T, s=2, c=weight[mapped], cmap="viridis", vmin=0, vmax=1, lw=0)
        ax.plot(*outline.T, "k-", lw=1)
        ax.set_title(title, fontsize=10)
        ax.set_aspect("equal")
        ax.set_xticks([]), ax.set_yticks([])
    fig.suptitle(f"Points of a plane {PLANE_MM:.0f} mm in front of the palm that map onto the "
                 "hand (colour: border weight; grey: the ray misses; line: the hand)",
                 fontsize=10)
    fig.tight_layout()
    path = out / "projection-regions.png"
    with atomic_open(path) as f:
        fig.savefig(f, format="png")
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------
# Seen from one side: an orthographic view and the painter's order of the faces


class View:
    """An orthographic view: `right` and `up` span the picture, `toward` points at the viewer."""

    def __init__(self, right, up):
        self.right = np.asarray(right, np.float64) / np.linalg.norm(right)
        up = np.asarray(up, np.float64) - (np.asarray(up) @ self.right) * self.right
        self.up = up / np.linalg.norm(up)
        self.toward = np.cross(self.right, self.up)

    def xy(self, points) -> np.ndarray:
        p = np.asarray(points, np.float64)
        return np.stack([p @ self.right, p @ self.up], axis=-1)

    def depth(self, points) -> np.ndarray:
        return np.asarray(points, np.float64) @ self.toward


def draw_mesh(ax, view: View, vertices, faces, colors):
    """The faces that face the viewer, far ones first, filled with `colors` (one per face)."""
    from matplotlib.collections import PolyCollection

    tri = np.asarray(vertices, np.float64)[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    front = normal @ view.toward > 0
    order = np.argsort(view.depth(tri[front].mean(axis=1)))
    polys = view.xy(tri[front][order])
    colors = np.asarray(colors)[front][order]
    # Edges in the faces' own colours close the hairline seams antialiasing leaves between them.
    ax.add_collection(PolyCollection(polys, facecolors=colors, edgecolors=colors, lw=0.3,
                                     zorder=2))


def shading(view: View, vertices, faces) -> np.ndarray:
    """Per face, 0.35..1: how squarely it faces a light behind the viewer's left shoulder."""
    tri = np.asarray(vertices, np.float64)[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12   # a sliver stays finite
    light = view.toward + 0.5 * view.up - 0.4 * view.right
    light /= np.linalg.norm(light)
    return 0.35 + 0.65 * np.clip(normal @ light, 0.0, 1.0)


def draw_grid(ax, view: View, grid, color, depth_split: float, marker=None):
    """A hand grid's rows and columns as lines (and its points as dots with `marker`); segments
    nearer the viewer than depth_split are drawn over the mesh, the others under it."""
    from matplotlib.collections import LineCollection

    g = np.asarray(grid, np.float64)
    segments = np.concatenate([np.stack([g[:, :-1], g[:, 1:]], axis=2).reshape(-1, 2, 3),
                               np.stack([g[:-1], g[1:]], axis=2).reshape(-1, 2, 3)])
    near = view.depth(segments.mean(axis=1)) > depth_split
    for part, z in ((near, 3), (~near, 1)):
        ax.add_collection(LineCollection(view.xy(segments[part]), colors=color, lw=1.2, zorder=z))
    if marker:
        points = g.reshape(-1, 3)
        near = view.depth(points) > depth_split
        for part, z in ((near, 3), (~near, 1)):
            ax.scatter(*view.xy(points[part]).T, s=9, c=color, marker=marker, zorder=z, lw=0)


def draw_outline(ax, view: View, vertices):
    """The outline of `vertices` seen in the view (their convex hull), dashed."""
    from scipy.spatial import ConvexHull

    xy = view.xy(vertices)
    ring = ConvexHull(xy).vertices
    ax.plot(*xy[np.append(ring, ring[0])].T, "k--", lw=0.8, zorder=4)


def _frame_axes(ax, title):
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xticks([]), ax.set_yticks([])


# ---------------------------------------------------------------------------------------------
# (b) The two-hand blend weights


def two_hands(n: int = 4000):
    """(rest, faces, gamma_left, mapped by either, deformed, bind grids, squeeze grids)."""
    rest, faces = sample.uv_sphere(n, (0.0, 0.0, 0.0), TWO_HAND_RADIUS_MM)
    rest = np.ascontiguousarray(rest, np.float32)
    depth = 2.0 * TWO_HAND_RADIUS_MM
    scene = TwoPalms(depth + 2.0 * compare.GAP_MM)
    pair = TwoHandBinding(scene.bind(rest))
    *_, (surfaces, projections, _, _) = scene.frames("squeeze", 2, depth, depth)
    deformed = pair.deform(rest, surfaces, projections)
    mapped = (pair.weights["left"] + pair.weights["right"]) > 0
    return (rest, faces, pair.weights["left"], mapped, deformed,
            {h: np.asarray(scene.surfaces[h].grid) for h in HANDS},
            {h: np.asarray(surfaces[h].grid) for h in HANDS})


def draw_two_hands(out: Path) -> Path:
    plt = _pyplot()
    rest, faces, gamma, mapped, deformed, bind_grids, squeeze_grids = two_hands()
    # Palms face each other along z, fingers along +y: look along x, a little from above and
    # turned so the palms show as surfaces.
    view = View([0.4, 0.0, 1.0], [0.0, 1.0, 0.25])
    cmap = plt.get_cmap("coolwarm")
    face_gamma = gamma[faces].mean(axis=1)
    face_mapped = mapped[faces].all(axis=1)
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 4.8), dpi=90, sharex=True, sharey=True)
    colors = {"left": "tab:red", "right": "tab:blue"}
    panels = (("bind pose: colour = the left hand's weight", rest, bind_grids),
              ("squeezed (TwoHandBinding.deform)", deformed, squeeze_grids))
    for ax, (title, vertices, grids) in zip(axes, panels):
        shade = shading(view, vertices, faces)[:, None]
        rgba = cmap(face_gamma)
        rgba[~face_mapped] = (0.8, 0.8, 0.8, 1.0)
        rgba[:, :3] *= 0.45 + 0.55 * shade
        draw_mesh(ax, view, vertices, faces, rgba)
        draw_outline(ax, view, rest)
        for h in HANDS:
            draw_grid(ax, view, grids[h], colors[h], depth_split=0.0)
            tip = view.xy(grids[h][3, -1])
            ax.text(*tip, f" {h}", color=colors[h], fontsize=9, va="bottom", ha="center")
        _frame_axes(ax, title)
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, 1))
    fig.colorbar(sm, ax=axes, shrink=0.7, label="gamma_left (0: right hand, 1: left hand)")
    fig.suptitle("Two-hand blend weights (rule \"distance\"), a sphere between two palms; "
                 "grey: neither hand maps it; dashed: the rest outline", fontsize=10)
    path = out / "two-hand-weights.png"
    with atomic_open(path) as f:
        fig.savefig(f, format="png")
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------
# (c) A replayed recording's hand beside its mesh


def replay_frames(n: int = 3000):
    """(times since the start, grids (m, 5, 5, 3), deformed spheres, faces, bind palm frame)."""
    log, = [log for log in import_leap(REPLAY) if log.hand == "right"]
    replay = Replay(log)
    times = np.linspace(replay.start, replay.end, REPLAY_TIMES)
    grids = replay.grids_at(times)
    palm_sign = replay.hand()[0].palm_sign
    grid7 = hs.extend_grid(grids[0], BORDER_MM)
    bound = hs.HandSurface(grid7, *hs.chord_parameters(grid7))
    center = np.asarray(bound.palm_center, np.float64)
    normal = np.asarray(bound.palm_normal, np.float64) * palm_sign
    normal /= np.linalg.norm(normal)
    ball = center + (compare.GAP_MM + REPLAY_RADIUS_MM) * normal
    rest, faces = sample.uv_sphere(n, ball, REPLAY_RADIUS_MM)
    rest = np.ascontiguousarray(rest, np.float32)
    projection = hs.CentralProjection(center + DC_MM * normal)
    binding = hs.bind(rest, bound, projection, refine=True)
    meshes = []
    for grid in grids:
        g7 = hs.extend_grid(grid, BORDER_MM)
        surface = hs.HandSurface(g7, bound.params_u, bound.params_v)
        meshes.append(hs.deform(binding, rest, surface, projection))
    fingers = grids[0][:, -1].mean(axis=0) - grids[0][:, 0].mean(axis=0)
    return times - replay.start, grids, meshes, faces, (center, normal, fingers)


def draw_replay(out: Path) -> Path:
    plt = _pyplot()
    times, grids, meshes, faces, (center, normal, fingers) = replay_frames()
    fingers = fingers - (fingers @ normal) * normal
    fingers /= np.linalg.norm(fingers)
    across = np.cross(fingers, normal)
    # Halfway between the palm's profile and its face: the fingers' curl and the ball both show.
    view = View(normal + across, fingers)
    cmap, top = plt.get_cmap("YlGnBu"), max(np.linalg.norm(m - meshes[0], axis=1).max()
                                              for m in meshes)
    fig, axes = plt.subplots(1, len(times), figsize=(10.5, 3.9), dpi=90,
                             sharex=True, sharey=True)
    fig.subplots_adjust(left=0.01, right=0.9, bottom=0.02, top=0.86, wspace=0.03)
    for ax, t, grid, mesh in zip(axes, times, grids, meshes):
        moved = np.linalg.norm(mesh - meshes[0], axis=1)[faces].mean(axis=1)
        rgba = cmap(moved / top)
        rgba[:, :3] *= (0.45 + 0.55 * shading(view, mesh, faces))[:, None]
        draw_mesh(ax, view, mesh, faces, rgba)
        draw_outline(ax, view, meshes[0])
        draw_grid(ax, view, grid, "tab:red", depth_split=view.depth(mesh).mean(), marker="o")
        _frame_axes(ax, f"t = {t:.2f} s")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, top))
    fig.colorbar(sm, cax=fig.add_axes((0.92, 0.1, 0.015, 0.7)), label="displacement (mm)")
    fig.suptitle(f"{REPLAY.name} (Leap, right hand) replayed: its 5x5 grid (red) and a sphere "
                 "bound at t = 0 (dashed: its outline there), deformed by hs.deform",
                 fontsize=10)
    path = out / "replay-hand-mesh.png"
    with atomic_open(path) as f:
        fig.savefig(f, format="png")
    plt.close(fig)
    return path


PICTURES = (draw_regions, draw_two_hands, draw_replay)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for draw in PICTURES:
        path = draw(args.out)
        print(f"{path} ({path.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
