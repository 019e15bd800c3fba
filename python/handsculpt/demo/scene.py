"""The demo's scenes: its sizes (Config), meshes (the apple, Suzanne, the clay ball), materials
(the mapping view's colours), cameras and lights, and the pictures (PNG in and out, the contact
sheet). Nothing here knows a plate: python -m handsculpt.demo (job.py) builds the plates from
these parts (plates.py, hands_plate.py).

Everything that touches Blender imports bpy inside the function, so that the module imports
without Blender (the Config and the mesh arrays are plain numpy)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

FPS = 24
HAND_STEPS = 24                 # the hand preview's (u, v) sampling, as the add-on's default


@dataclasses.dataclass
class Config:
    apple_segments: int         # around the apple; rings = 5/6 of it
    suzanne_levels: int         # Catmull-Clark levels of Suzanne
    frames: int                 # frames per sequence (all three last 2.5 s)
    key_step: int               # bake every key_step-th frame into a shape key
    resolution: tuple
    samples: int
    ball_segments: int = 32     # around the clay ball of the two-hand plate; rings = half of it


FULL = Config(apple_segments=192, suzanne_levels=3, frames=61, key_step=3, resolution=(480, 360),
              samples=16, ball_segments=256)
QUICK = Config(apple_segments=40, suzanne_levels=1, frames=7, key_step=1, resolution=(160, 120),
               samples=4, ball_segments=32)


# ---------------------------------------------------------------------------------------------
# Meshes


def sphere_faces(rings: int, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """(quads (k, 4), triangles (2 segments, 3)) of a UV sphere whose rings x segments points
    come first, ring by ring from the top, then its top and bottom poles: faces wound so that
    their normals point outwards."""
    idx = np.arange(rings * segments).reshape(rings, segments)
    nxt = np.roll(idx, -1, axis=1)
    quads = np.stack([idx[:-1], idx[1:], nxt[1:], nxt[:-1]], axis=-1).reshape(-1, 4)
    top, bottom = rings * segments, rings * segments + 1
    tris = np.vstack([np.stack([np.full(segments, top), idx[0], nxt[0]], -1),
                      np.stack([np.full(segments, bottom), nxt[-1], idx[-1]], -1)])
    return quads, tris


def apple_arrays(segments: int, radius: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """An apple (metres, centred, stem up +z): a UV sphere through an apple's profile, wider at
    the shoulder, with a deep dimple at the stem, a shallow one below, five faint lobes at the
    bottom, and a short bent stem. Returns (vertices (n, 3) float32, [quads, tris] index arrays)."""
    rings = max(8, (segments * 5) // 6)
    theta = np.linspace(0.0, np.pi, rings + 2)[1:-1]           # polar angle, poles excluded
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    lobes = 1.0 + 0.025 * np.cos(5 * ph) * np.sin(th) ** 2 * np.clip(-np.cos(th), 0, 1)
    rho = radius * np.sin(th) * (1.0 + 0.08 * np.cos(th)) * lobes
    z = radius * (0.92 * np.cos(th) - 0.34 * np.exp(-(th / 0.42) ** 2)
                  + 0.14 * np.exp(-((np.pi - th) / 0.38) ** 2))
    ring_points = np.stack([rho * np.cos(ph), rho * np.sin(ph), z], axis=-1).reshape(-1, 3)
    top = [0.0, 0.0, radius * (0.92 - 0.34)]
    bottom = [0.0, 0.0, radius * (-0.92 + 0.14)]
    n_ring = rings * segments
    quads, tris = sphere_faces(rings, segments)
    # The stem: a tapered tube bending sideways, from inside the dimple up past the shoulder.
    around, along = 8, 6
    s = np.linspace(0.0, 1.0, along)
    a = np.linspace(0.0, 2 * np.pi, around, endpoint=False)
    ss, aa = np.meshgrid(s, a, indexing="ij")
    r_stem = radius * (0.065 - 0.02 * ss)
    cx = radius * 0.12 * ss ** 2
    cz = top[2] - 0.05 * radius + radius * 0.5 * ss
    stem = np.stack([cx + r_stem * np.cos(aa), r_stem * np.sin(aa), cz], -1).reshape(-1, 3)
    base = n_ring + 2
    sidx = np.arange(along * around).reshape(along, around) + base
    snxt = np.roll(sidx, -1, axis=1)
    stem_quads = np.stack([sidx[:-1], snxt[:-1], snxt[1:], sidx[1:]], -1).reshape(-1, 4)
    cap = base + along * around
    stem_cap = np.stack([np.full(around, cap), sidx[-1], snxt[-1]], -1)
    vertices = np.vstack([ring_points, [top, bottom], stem,
                          [[radius * 0.12, 0.0, top[2] - 0.05 * radius + 0.5 * radius]]])
    faces = [np.vstack([quads, stem_quads]), np.vstack([tris, stem_cap])]
    return vertices.astype(np.float32), faces


def ball_arrays(segments: int, radius: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """A clay ball (metres, centred): a UV sphere of `segments` around and segments // 2 rings
    (poles included), slightly flattened at the poles (z 0.94) so that its shading shows the
    squeeze. Returns (vertices (n, 3) float32, [quads, tris] index arrays), outward faces."""
    rings = max(4, segments // 2)
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]           # polar angle, poles apart
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    ring_points = radius * np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph),
                                     0.94 * np.cos(th)], axis=-1).reshape(-1, 3)
    quads, tris = sphere_faces(len(theta), segments)
    vertices = np.vstack([ring_points, [[0.0, 0.0, 0.94 * radius], [0.0, 0.0, -0.94 * radius]]])
    return vertices.astype(np.float32), [quads, tris]


def mesh_from_arrays(name: str, vertices: np.ndarray, face_groups: list[np.ndarray]):
    """A bpy mesh from vertex and face index arrays (written with foreach_set), smooth shaded."""
    import bpy

    mesh = bpy.data.meshes.new(name)
    loops = np.concatenate([f.reshape(-1) for f in face_groups]).astype(np.int32)
    totals = np.concatenate([np.full(len(f), f.shape[1], np.int32) for f in face_groups])
    starts = np.concatenate([[0], np.cumsum(totals)[:-1]]).astype(np.int32)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", np.ascontiguousarray(vertices, np.float32).reshape(-1))
    mesh.loops.add(len(loops))
    mesh.loops.foreach_set("vertex_index", loops)
    mesh.polygons.add(len(starts))
    mesh.polygons.foreach_set("loop_start", starts)
    mesh.update(calc_edges=True)
    mesh.validate()
    mesh.polygons.foreach_set("use_smooth", np.ones(len(starts), bool))
    return mesh


def suzanne_mesh(levels: int, scale: float):
    """Suzanne (bpy.ops.mesh.primitive_monkey_add's mesh, made with bmesh so that no operator
    context is needed), scaled and Catmull-Clark subdivided `levels` times (a Subdivision
    Surface modifier, evaluated and taken as a new mesh)."""
    import bmesh
    import bpy

    base = bpy.data.meshes.new("Suzanne base")
    bm = bmesh.new()
    bmesh.ops.create_monkey(bm)
    bmesh.ops.scale(bm, vec=(scale, scale, scale), verts=bm.verts)
    bm.to_mesh(base)
    bm.free()
    temp = bpy.data.objects.new("Suzanne base", base)
    scene = bpy.context.scene
    scene.collection.objects.link(temp)
    mod = temp.modifiers.new("Subdivision", "SUBSURF")
    mod.levels = mod.render_levels = levels
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = bpy.data.meshes.new_from_object(temp.evaluated_get(depsgraph))
    mesh.name = "Suzanne"
    bpy.data.objects.remove(temp)
    bpy.data.meshes.remove(base)
    mesh.polygons.foreach_set("use_smooth", np.ones(len(mesh.polygons), bool))
    return mesh


# ---------------------------------------------------------------------------------------------
# Scene helpers


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def mapping_material(name: str = "HandSculpt Mapping", alpha: float = 1.0):
    """Principled BSDF whose base colour is the hs_mapping point attribute (Attribute node);
    alpha < 1 for the see-through hand."""
    import bpy

    mat = bpy.data.materials.get(name)
    if mat is not None:
        return mat
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:              # Blender before 5.0: node trees on request
        mat.use_nodes = True
    nodes = mat.node_tree.nodes
    bsdf = next(n for n in nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")
    bsdf.inputs["Roughness"].default_value = 0.45
    bsdf.inputs["Alpha"].default_value = alpha
    attribute = nodes.new("ShaderNodeAttribute")
    attribute.attribute_type = "GEOMETRY"
    attribute.attribute_name = "hs_mapping"
    attribute.location = (-300.0, 200.0)
    mat.node_tree.links.new(attribute.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def colour_preview(preview, grid5, settings) -> None:
    """Colours the hand preview by its own (u, v), border ring white (the plates' key), in the
    same hs_mapping attribute the bound meshes carry."""
    import handsculpt as hs
    import handsculpt.blender as hsb

    grid7 = hs.extend_grid(np.asarray(grid5, np.float64), settings.border_mm)
    pu, pv = hs.chord_parameters(grid7)
    t = np.linspace(0.0, 1.0, HAND_STEPS)
    uu, vv = np.meshgrid(t, t, indexing="ij")
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    inside = ((uv[:, 0] >= pu[1] - 1e-9) & (uv[:, 0] <= pu[5] + 1e-9)
              & (uv[:, 1] >= pv[1] - 1e-9) & (uv[:, 1] <= pv[5] + 1e-9))
    rgba = hsb.mapping_colors(uv, inside.astype(np.float32), np.ones(len(uv), bool))
    rgba[:, :3] = srgb_to_linear(rgba[:, :3])
    write_colours(preview, rgba)
    preview.data.polygons.foreach_set("use_smooth", np.ones(len(preview.data.polygons), bool))


def write_colours(obj, rgba: np.ndarray) -> None:
    """(n, 4) linear colours into obj's hs_mapping point attribute (created if missing), the
    attribute the mapping material shows."""
    import handsculpt.blender as hsb

    mesh = obj.data
    attr = mesh.attributes.get(hsb.ATTR_MAPPING) or mesh.attributes.new(
        hsb.ATTR_MAPPING, "FLOAT_COLOR", "POINT")
    attr.data.foreach_set("color", np.ascontiguousarray(rgba, np.float32).reshape(-1))


def look_at(obj, target, direction, distance) -> None:
    from mathutils import Vector

    d = Vector(direction).normalized()
    obj.location = Vector(target) + distance * d
    obj.rotation_euler = (-d).to_track_quat("-Z", "Y").to_euler()


def setup_render(scene, config: Config, target, radius, direction) -> None:
    import bpy

    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = config.samples
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.max_bounces = 4
    try:
        scene.cycles.use_denoising = True
        scene.cycles.denoiser = "OPENIMAGEDENOISE"
    except (AttributeError, TypeError):
        scene.cycles.use_denoising = False
    scene.render.resolution_x, scene.render.resolution_y = config.resolution
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.view_settings.view_transform = "Standard"
    r = scene.render
    r.use_stamp = True
    r.use_stamp_note = True
    for name in ("date", "time", "render_time", "frame", "frame_range", "memory", "hostname",
                 "camera", "lens", "scene", "marker", "filename", "sequencer_strip"):
        if hasattr(r, "use_stamp_" + name):
            setattr(r, "use_stamp_" + name, False)
    r.stamp_font_size = max(9, config.resolution[1] // 26)
    r.stamp_background = (0.0, 0.0, 0.0, 0.55)

    world = bpy.data.worlds.new(f"{scene.name} World")
    if world.node_tree is None:
        world.use_nodes = True
    background = world.node_tree.nodes.get("Background")
    background.inputs["Color"].default_value = (0.62, 0.66, 0.72, 1.0)
    background.inputs["Strength"].default_value = 0.45
    scene.world = world

    cam = bpy.data.objects.new(f"{scene.name} Camera", bpy.data.cameras.new(f"{scene.name} Camera"))
    cam.data.lens = 50.0
    cam.data.clip_start = 0.01
    scene.collection.objects.link(cam)
    half_fov = math.atan(0.5 * 36.0 * config.resolution[1] / config.resolution[0] / 50.0)
    look_at(cam, target, direction, 1.08 * radius / math.sin(half_fov))
    scene.camera = cam
    sun = bpy.data.objects.new(f"{scene.name} Sun", bpy.data.lights.new(f"{scene.name} Sun", "SUN"))
    sun.data.energy = 3.2
    sun.data.angle = math.radians(8.0)
    look_at(sun, target, (direction[0] * 0.4 + 0.3, direction[1] * 0.6 - 0.2, 1.0), 1.0)
    scene.collection.objects.link(sun)

def framing(obj, extra_points: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """(centre, radius) in world space of the bounding box of obj's vertices and the extra (k, 3)
    world points (the hand grids): what the camera frames."""
    from handsculpt.blender._common import transform_points, world_matrix

    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    pts = np.vstack([transform_points(world_matrix(obj), co.reshape(-1, 3))] + extra_points)
    lo, hi = pts.min(0), pts.max(0)
    return 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))


def hand_points(anchor, grids) -> list[np.ndarray]:
    """The (..., 5, 5, 3) hand-mm grids in world space through the anchor, as (k, 3) arrays."""
    from handsculpt.blender._common import transform_points, world_matrix

    return [transform_points(world_matrix(anchor), g.reshape(-1, 3)) for g in grids]


# ---------------------------------------------------------------------------------------------
# Pictures


def read_png(path: Path) -> np.ndarray:
    """(h, w, 4) float32 pixels, top row first, read back through bpy.data.images."""
    import bpy

    image = bpy.data.images.load(str(path), check_existing=False)
    try:
        w, h = image.size
        pixels = np.empty(w * h * 4, np.float32)
        image.pixels.foreach_get(pixels)
    finally:
        bpy.data.images.remove(image)
    return pixels.reshape(h, w, 4)[::-1]


def write_png(path: Path, pixels: np.ndarray) -> None:
    import bpy

    h, w = pixels.shape[:2]
    image = bpy.data.images.new(path.stem, w, h, alpha=False)
    try:
        image.pixels.foreach_set(np.ascontiguousarray(pixels[::-1], np.float32).reshape(-1))
        image.filepath_raw = str(path)
        image.file_format = "PNG"
        image.save()
    finally:
        bpy.data.images.remove(image)


def contact_sheet(rows: list[list[Path]], path: Path, gap: int = 6, shrink: int = 1) -> tuple:
    """The pictures as a grid (plates as rows) on a white ground; `shrink` averages
    shrink x shrink pixel blocks. Returns (width, height)."""
    tiles = [[read_png(p) for p in row] for row in rows]
    if shrink > 1:
        tiles = [[t[: t.shape[0] // shrink * shrink, : t.shape[1] // shrink * shrink]
                  .reshape(t.shape[0] // shrink, shrink, t.shape[1] // shrink, shrink, 4)
                  .mean(axis=(1, 3)) for t in row] for row in tiles]
    th, tw = tiles[0][0].shape[:2]
    ncols = max(len(row) for row in tiles)
    sheet = np.ones((gap + len(tiles) * (th + gap), gap + ncols * (tw + gap), 4), np.float32)
    for r, row in enumerate(tiles):
        for c, tile in enumerate(row):
            y, x = gap + r * (th + gap), gap + c * (tw + gap)
            sheet[y:y + th, x:x + tw] = tile
    sheet[..., 3] = 1.0
    write_png(path, sheet)
    return sheet.shape[1], sheet.shape[0]
