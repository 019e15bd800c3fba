"""The main job on the built-in default: a sphere grasped by the built-in hand.

Binds a 100k-vertex sphere to the procedural hand (open, palm up), closes the hand into a grasp
over 60 frames, deforms the sphere every frame, and writes a few frames as PLY files (the sphere
coloured by its mapping, as in the paper's plates, and the hand surface), a timing summary and,
where matplotlib is installed, a picture of the sequence.

    python -m handsculpt.demo --out out
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import handsculpt as hs
from handsculpt import sample
from handsculpt.plyio import write_ply

BORDER_MM = 40.0          # border ring of the hand surface: wide, so the grasp blends softly
CENTER_DISTANCE_MM = 260.0  # d_c: P_c in front of the palm, beyond the object (reduced region)
SPHERE_RADIUS_MM = 45.0


def mapping_colors(binding: hs.Binding) -> np.ndarray:
    """The paper's plates: colour from (u, v), border vertices white, unmapped grey."""
    uv = binding.uv
    rgb = np.column_stack([uv[:, 0], uv[:, 1], 1.0 - 0.5 * (uv[:, 0] + uv[:, 1])])
    rgb = (40 + 215 * rgb).astype(np.uint8)
    rgb[binding.weight < 1.0] = 255
    rgb[~binding.mapped] = 128
    return rgb


def surface_mesh(surface: hs.HandSurface, steps: int = 40):
    t = np.linspace(0.0, 1.0, steps)
    uu, vv = np.meshgrid(t, t, indexing="ij")
    points = surface.evaluate(np.column_stack([uu.ravel(), vv.ravel()]))
    idx = np.arange(steps * steps).reshape(steps, steps)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.vstack([np.column_stack([a.ravel(), b.ravel(), c.ravel()]),
                       np.column_stack([a.ravel(), c.ravel(), d.ravel()])])
    return points.astype(np.float32), faces


def render(path: Path, frames: list[tuple[int, np.ndarray, np.ndarray]], faces: np.ndarray,
           colors: np.ndarray) -> bool:
    """Shaded pictures of the saved frames (the mesh coloured by its mapping, the hand as a
    wireframe), side by side; False if matplotlib is not installed."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    except ImportError:
        return False
    # One cube of equal axes for every panel, so that shapes are not distorted.
    everything = np.vstack([np.vstack([sphere, hand]) for _, sphere, hand in frames])
    mid = 0.5 * (everything.min(0) + everything.max(0))
    half = 0.5 * (everything.max(0) - everything.min(0)).max()
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    face_rgb = colors[faces].mean(axis=1) / 255.0
    fig = plt.figure(figsize=(4 * len(frames), 4.6), dpi=110)
    for k, (frame, sphere, hand) in enumerate(frames):
        ax = fig.add_subplot(1, len(frames), k + 1, projection="3d")
        tri = sphere[faces]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        shade = 0.35 + 0.65 * np.abs(normal @ light)
        ax.add_collection3d(Poly3DCollection(tri, facecolors=face_rgb * shade[:, None],
                                             edgecolors="none", linewidths=0))
        ax.plot_wireframe(*(hand[:, i].reshape(40, 40) for i in range(3)), rstride=3, cstride=3,
                          color="0.2", linewidth=0.4)
        ax.set_title(f"frame {frame}")
        ax.view_init(elev=14, azim=-25)
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(mid[2] - half, mid[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
    fig.suptitle("HandSculpt: a sphere grasped by the built-in hand "
                 "(colour: hand surface (u, v); white: border ring; grey: not mapped)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    parser.add_argument("--vertices", type=int, default=100_000)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--save", type=int, nargs="*", default=None,
                        help="frames written as PLY (default: first, thirds and last)")
    args = parser.parse_args(argv)
    if args.frames < 2:
        parser.error("--frames: expected at least 2")
    args.out.mkdir(parents=True, exist_ok=True)
    saved = args.save if args.save is not None else sorted(
        {0, args.frames // 3, 2 * args.frames // 3, args.frames - 1})

    grids = sample.grasp_sequence(args.frames)
    bind_grid = hs.extend_grid(grids[0], BORDER_MM)
    surface = hs.HandSurface(bind_grid, *hs.chord_parameters(bind_grid))
    proj = hs.CentralProjection.from_palm(surface, CENTER_DISTANCE_MM)
    # The sphere rests over the fingers' root, where they close on it.
    center = surface.evaluate([[0.5, 0.55]])[0] + (SPHERE_RADIUS_MM + 8.0) * surface.palm_normal
    vertices, faces = sample.uv_sphere(args.vertices, center, SPHERE_RADIUS_MM)

    start = time.perf_counter()
    binding = hs.bind(vertices, surface, proj, ramp="smooth")
    bind_s = time.perf_counter() - start
    colors = mapping_colors(binding)

    out = np.empty_like(vertices)
    fit_s, deform_s, pictures = [], [], []
    for frame, grid5 in enumerate(grids):
        start = time.perf_counter()
        surface.refit(hs.extend_grid(grid5, BORDER_MM))
        fit_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        hs.deform(binding, vertices, surface, proj, out=out)
        deform_s.append(time.perf_counter() - start)
        if not np.isfinite(out).all():
            raise RuntimeError(f"frame {frame}: deformation produced non-finite positions")
        if frame in saved:
            hand, hand_faces = surface_mesh(surface)
            write_ply(args.out / f"sphere_{frame:03d}.ply", out, faces, colors)
            write_ply(args.out / f"hand_{frame:03d}.ply", hand, hand_faces)
            pictures.append((frame, out.copy(), hand))

    moved = np.linalg.norm(out - vertices, axis=1)
    summary = {
        "vertices": int(len(vertices)),
        "mapped": int(binding.mapped_count),
        "frames": args.frames,
        "bind_ms": round(bind_s * 1e3, 3),
        "fit_us_mean": round(float(np.mean(fit_s)) * 1e6, 2),
        "deform_ms_mean": round(float(np.mean(deform_s)) * 1e3, 3),
        "deform_ms_max": round(float(np.max(deform_s)) * 1e3, 3),
        "max_displacement_mm": round(float(moved.max()), 2),
        "threads": hs.get_num_threads(),
        "ply_frames": saved,
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    drew = render(args.out / "grasp.png", pictures, faces, colors)
    print(f"HandSculpt demo: {summary['vertices']:,} vertices ({summary['mapped']:,} mapped), "
          f"{args.frames} frames")
    print(f"  bind {summary['bind_ms']:.1f} ms | fit (extend + refit, Python) "
          f"{summary['fit_us_mean']:.1f} µs | deform {summary['deform_ms_mean']:.3f} ms mean, "
          f"{summary['deform_ms_max']:.3f} ms max per frame")
    print(f"  largest displacement at the last frame: {summary['max_displacement_mm']} mm")
    print(f"  wrote {len(saved)} sphere and hand PLY frames, summary.json"
          + (", grasp.png" if drew else "") + f" to {args.out}/")


if __name__ == "__main__":
    main()
