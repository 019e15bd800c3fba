"""The README's picture of the webcam source (docs/camera-result.png): a shared photo of a real
hand through the whole camera pipeline, and a mesh it deforms.

1. The photo, held for a few frames of a video, goes through `handsculpt.camera.Tracker` (MediaPipe's
   hand landmarker, the pinhole placement, no smoothing): 21 joints in camera millimetres.
2. The bind pose is the hand model's flat hand of the same side, turned and moved onto the
   photo's hand by the rigid fit (Kabsch) of the points that do not move as fingers flex: the
   wrist and the five base joints. A sphere sits in front of that flat palm.
3. The sphere is bound to the flat hand and deformed by the hand in the photo (hs.bind,
   hs.deform: the core, with P_c 250 mm in front of the palm).

Left: the photo with the landmarks MediaPipe found and the grid's rows; right: the deformed
sphere (Workbench, coloured by where each vertex maps on the hand) on the photo's hand surface,
seen from beside the palm. Run with the project's Python: `.venv/bin/python scripts/camera_picture.py`.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PHOTO = ROOT / "tests" / "data" / "recordings" / "hand-photos" / \
    "rock_026fd791-8f64-4fae-8cb0-0e01dc4362ce.jpg"
BORDER_MM, DC_MM, SPHERE_MM = 20.0, 250.0, 40.0


def track(photo: Path, frames: int = 6):
    """(joints (21, 3) mm, hand, image (h, w, 3) BGR, MediaPipe's image landmarks (21, 2) px)
    of the photo."""
    import cv2

    from handsculpt.camera.landmarker import Landmarker
    from handsculpt.camera.source import Tracker

    image = cv2.imread(str(photo))
    if image is None:
        raise FileNotFoundError(photo)
    with tempfile.TemporaryDirectory() as tmp:
        clip = Path(tmp) / "photo.avi"
        writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 30.0,
                                 (image.shape[1], image.shape[0]))
        for _ in range(frames):
            writer.write(image)
        writer.release()
        with Tracker(video=clip) as tracker:
            results = []
            while (result := tracker.step()) is not None:
                results.append(result)
    found = [r for r in results if r.joints is not None]
    if not found:
        raise RuntimeError(f"{photo.name}: no hand found")
    with Landmarker() as landmarker:
        (detection,) = landmarker.detect(np.ascontiguousarray(image[:, :, ::-1]), 0.0)
    pixels = np.asarray(detection.image)[:, :2] * [image.shape[1], image.shape[0]]
    return found[-1].joints, found[-1].hand, image, pixels


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with R @ source_i + t as close as it gets to target_i (least squares, a rotation)."""
    cs, ct = source.mean(axis=0), target.mean(axis=0)
    u, _, vt = np.linalg.svd((source - cs).T @ (target - ct))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, ct - r @ cs


def deform(joints: np.ndarray, hand: str):
    """(rest, deformed, binding, faces, grid_photo): the sphere bound to the flat hand on
    the photo's wrist and base joints, deformed by the photo's hand (mm, camera frame)."""
    import handsculpt as hs
    from handsculpt import sample
    from handsculpt.hand import HandModel, gesture_angles
    from handsculpt.joint_layouts import joints_to_grid

    model = HandModel(handedness=hand)
    grid_photo = joints_to_grid(joints, "mediapipe21")
    flat = model.grid(gesture_angles("flat"))
    fixed = (slice(None), 1)                         # the base joints (thumb: CMC)
    r, t = kabsch(np.vstack([flat[fixed], flat[2, 0:1]]),
                  np.vstack([grid_photo[fixed], grid_photo[2, 0:1]]))
    grid_bind = flat @ r.T + t
    surface = hs.HandSurface(hs.extend_grid(grid_bind, BORDER_MM))
    normal = model.palm_sign * surface.palm_normal
    center = surface.palm_center + 50.0 * normal
    rest, faces = sample.uv_sphere(4000, center, SPHERE_MM)
    projection = hs.CentralProjection(surface.palm_center + DC_MM * normal)
    binding = hs.bind(rest, surface, projection)
    surface.refit(hs.extend_grid(grid_photo, BORDER_MM))
    deformed = hs.deform(binding, rest, surface, projection)
    return rest, deformed, binding, faces, grid_photo


def annotate(image: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """The photo with the 21 landmarks and each finger's chain (the grid's rows) drawn."""
    import cv2

    out = image.copy()
    chains = [(0, 1, 2, 3, 4), (0, 5, 6, 7, 8), (0, 9, 10, 11, 12), (0, 13, 14, 15, 16),
              (0, 17, 18, 19, 20)]
    colours = [(60, 60, 230), (60, 200, 60), (230, 160, 40), (200, 60, 200), (40, 200, 230)]
    scale = max(1, round(image.shape[1] / 250))
    for chain, colour in zip(chains, colours):
        pts = np.round(pixels[list(chain)]).astype(np.int32)
        cv2.polylines(out, [pts.reshape(-1, 1, 2)], False, colour, 2 * scale, cv2.LINE_AA)
    for p in np.round(pixels).astype(np.int32):
        cv2.circle(out, (int(p[0]), int(p[1])), 3 * scale, (255, 255, 255), -1, cv2.LINE_AA)
    return out


def render(deformed, binding, faces, grid_photo, hand, size, out_png: Path) -> None:
    """Workbench render (mm -> m) of the photo's hand surface and the deformed sphere, coloured
    by where each vertex maps on the hand ((u, v) as red and green; white: unmapped), seen from
    beside the palm so the hand and the sphere both show."""
    import bpy

    import handsculpt as hs
    from handsculpt.demo.scene import look_at
    from handsculpt.hand import HandModel

    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene

    def mesh_object(name, vertices_mm, polygons, colour=None, wire=False):
        mesh = bpy.data.meshes.new(name)
        mesh.from_pydata((np.asarray(vertices_mm) / 1000.0).tolist(), [], polygons)
        obj = bpy.data.objects.new(name, mesh)
        scene.collection.objects.link(obj)
        if colour is not None:
            attribute = mesh.color_attributes.new("Colour", "FLOAT_COLOR", "POINT")
            attribute.data.foreach_set("color", colour.astype(np.float32).ravel())
        if wire:
            obj.display_type = "WIRE"
        return obj

    uv = np.asarray(binding.uv, dtype=np.float64).reshape(-1, 2)
    mapped = np.asarray(binding.mapped, dtype=bool).reshape(-1)
    colour = np.ones((len(uv), 4))
    colour[:, 0] = np.where(mapped, 0.25 + 0.75 * uv[:, 0], 1.0)
    colour[:, 1] = np.where(mapped, 0.25 + 0.75 * uv[:, 1], 1.0)
    colour[:, 2] = np.where(mapped, 0.45, 1.0)
    mesh_object("Deformed", deformed, faces.tolist(), colour)
    surface = hs.HandSurface(hs.extend_grid(grid_photo, BORDER_MM))
    steps = 32
    t = np.linspace(0.0, 1.0, steps)
    uu, vv = np.meshgrid(t, t, indexing="ij")
    skin = surface.evaluate(np.column_stack([uu.ravel(), vv.ravel()]))
    idx = np.arange(steps * steps).reshape(steps, steps)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1)
    mesh_object("Hand", skin, quads.reshape(-1, 4).tolist(),
                np.tile([0.86, 0.68, 0.55, 1.0], (len(skin), 1)))

    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "VERTEX"
    scene.display.shading.show_cavity = True
    scene.render.resolution_x, scene.render.resolution_y = size
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    normal = HandModel(handedness=hand).palm_sign * surface.palm_normal
    across = grid_photo[1, 1] - grid_photo[4, 1]
    across /= np.linalg.norm(across)
    up = grid_photo[2, 4] - grid_photo[2, 0]
    up /= np.linalg.norm(up)
    view = normal + 0.7 * across - 0.5 * up
    points = np.vstack([deformed, skin])
    target = 0.5 * (points.min(axis=0) + points.max(axis=0))
    radius = float(np.linalg.norm(points - target, axis=1).max())
    camera.data.lens = 50.0
    half_fov = math.atan(0.5 * 36.0 / 50.0)
    look_at(camera, target / 1000.0, view / np.linalg.norm(view),
            1.05 * radius / 1000.0 / math.sin(half_fov))
    scene.render.filepath = str(out_png)
    bpy.ops.render.render(write_still=True)


def crop(image: np.ndarray, pixels: np.ndarray, pad: float = 0.35) -> tuple[np.ndarray, np.ndarray]:
    """The square around the landmarks, `pad` of their size on each side; (crop, pixels in it)."""
    lo, hi = pixels.min(axis=0), pixels.max(axis=0)
    half = 0.5 * (hi - lo).max() * (1.0 + 2.0 * pad)
    centre = 0.5 * (lo + hi)
    x0, y0 = (np.maximum(centre - half, 0)).astype(int)
    x1 = int(min(centre[0] + half, image.shape[1]))
    y1 = int(min(centre[1] + half, image.shape[0]))
    return image[y0:y1, x0:x1], pixels - [x0, y0]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--photo", type=Path, default=PHOTO)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "camera-result.png")
    args = parser.parse_args(argv)
    import cv2

    joints, hand, image, pixels = track(args.photo)
    rest, deformed, binding, faces, grid_photo = deform(joints, hand)
    height = 420
    part, part_pixels = crop(image, pixels)
    zoom = height / part.shape[0]
    part = cv2.resize(part, (round(part.shape[1] * zoom), height), interpolation=cv2.INTER_CUBIC)
    left = annotate(part, part_pixels * zoom)
    with tempfile.TemporaryDirectory() as tmp:
        right_png = Path(tmp) / "right.png"
        render(deformed, binding, faces, grid_photo, hand, (height, height), right_png)
        right = cv2.imread(str(right_png))
    sheet = np.concatenate([left, np.full((height, 8, 3), 255, np.uint8), right], axis=1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), sheet)
    moved = np.linalg.norm(deformed - rest, axis=1)
    print(f"{args.photo.name}: {hand} hand, {binding.mapped_count} of {len(rest)} vertices "
          f"mapped, largest displacement {moved.max():.1f} mm; wrote {args.out}")


if __name__ == "__main__":
    sys.exit(main())
