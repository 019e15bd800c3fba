"""The manual's pictures drawn from the core (docs/img/): for now the projection regions P_c maps
(paper §5.2), docs/img/projection-regions.png.

A flat hand surface (sample.grasp_grid(0), its border ring added) and a plane of points 60 mm in
front of its palm are bound three ways with hs.bind: a central projection from P_c 250 mm in front
of the palm (the region of the plane that maps is smaller than the hand: reduced), from P_c 250 mm
behind the hand (larger: enlarged) and a parallel projection along the palm normal (the hand's own
size). Each panel shows the plane seen along the palm normal, a point coloured by its border
weight where it maps and grey where its ray misses the hand, with the hand's outline.

Run with the project's Python: `.venv/bin/python scripts/docs_pictures.py [--out docs/img]`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))

import handsculpt as hs  # noqa: E402
from handsculpt import sample  # noqa: E402

BORDER_MM, DC_MM, PLANE_MM = 20.0, 250.0, 60.0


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


def draw(out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    path = draw(args.out)
    print(f"{path} ({path.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
