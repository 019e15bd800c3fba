"""The main job on the built-in default: the paper's two sequences, played by the simulated glove.

    python -m handsculpt.demo --out out [--quick]

Plate 1: the glove closes from a flat hand through a cup into a grasp around an apple (a
procedural UV-sphere apple with its dimples and a stem), with the projection centre P_c in front
of the hand and the apple (d_c > 0): the reduced region. Plate 2: the glove cups and pinches in
front of a face (Suzanne, Catmull-Clark subdivided), palm towards it, with P_c behind the hand
(d_c < 0): the enlarged region. Each plate is a scene of its own with its own hand anchor, so
that each scene's HandSculpt settings (scene.handsculpt: anchor, d_c, border, ramp, mapping
view, gesture) are those of its plate, as the extension's panel shows them.

Everything goes through the code paths the add-on uses (handsculpt.blender): the glove's raw
sensor bytes -> Calibration -> HandModel grid (as the add-on's simulated source),
ensure_anchor, place_center, update_preview, bind_object (which adds the HandSculpt modifier),
write_mapping_view, and deform_object every frame.

The animation in out/demo.blend: the deformation of every frame the glove plays is baked into
shape keys of the object and of the hand preview, with keyframed values (each key rises
linearly from 0 to 1 at its frame and falls back to 0 at the next baked frame, so playback
interpolates linearly between baked poses; in the full run every third frame is baked, in
--quick every frame). The HandSculpt modifier stays on each object with its binding and zero
offsets. Why shape keys rather than a PC2 cache or the add-on's log replay: the file is
self-contained (no side files to lose when it is moved), it plays on pressing play with the
extension installed or not, renders identically from the command line, and the clutch is
released (engaged = False), so the add-on's live loop writes nothing on top of the baked keys
until the artist engages the hand (go to frame 1, the rest shape, before binding or engaging
live, or mute the keys). Log replay would drive only one anchor per scene and needs the
extension to show anything at all.

Outputs under --out: demo.blend; apple-a/b/c.png and face-a/b/c.png (Cycles on the CPU: the
start, halfway and the end; meshes coloured by the mapping view attribute hs_mapping, the
border white, as in the plates; the hand surface coloured by its own (u, v)); contact-sheet.png
(the six pictures, plates as rows); summary.json with the timings, which are also printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

FPS = 24
HAND_STEPS = 24                 # the hand preview's (u, v) sampling, as the add-on's default
REPO_ADDON = Path(__file__).resolve().parents[2] / "addon"


@dataclasses.dataclass
class Plate:
    key: str                    # file names: apple-a.png ...
    title: str                  # the scene's name
    label: str                  # the stamp on the pictures
    sequence: list              # the simulated glove's (gesture, seconds)
    states: tuple               # times (s) of the pictures a, b, c
    border_mm: float
    center_distance_mm: float   # + in front of the palm, - behind the hand
    ramp: str = "smooth"


APPLE = Plate("apple", "Plate 1 - Apple", "Plate 1", [("flat", 0.5), ("cup", 1.0), ("grasp", 1.0)],
              (0.0, 1.5, 2.5), border_mm=40.0, center_distance_mm=260.0)
FACE = Plate("face", "Plate 2 - Face", "Plate 2", [("flat", 0.5), ("cup", 1.0), ("pinch", 1.0)],
             (0.0, 1.5, 2.5), border_mm=30.0, center_distance_mm=-160.0)
STATE_NAMES = ("a", "b", "c")


@dataclasses.dataclass
class Config:
    apple_segments: int         # around the apple; rings = 5/6 of it
    suzanne_levels: int         # Catmull-Clark levels of Suzanne
    frames: int                 # frames per sequence (both last 2.5 s)
    key_step: int               # bake every key_step-th frame into a shape key
    resolution: tuple
    samples: int


FULL = Config(apple_segments=192, suzanne_levels=3, frames=61, key_step=3, resolution=(480, 360),
              samples=16)
QUICK = Config(apple_segments=40, suzanne_levels=1, frames=7, key_step=1, resolution=(160, 120),
               samples=4)


# ---------------------------------------------------------------------------------------------
# Meshes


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
    idx = np.arange(n_ring).reshape(rings, segments)
    nxt = np.roll(idx, -1, axis=1)
    quads = np.stack([idx[:-1], idx[1:], nxt[1:], nxt[:-1]], axis=-1).reshape(-1, 4)
    t_top, t_bottom = n_ring, n_ring + 1
    tris = [np.stack([np.full(segments, t_top), idx[0], nxt[0]], -1)[:, [0, 2, 1]],
            np.stack([np.full(segments, t_bottom), nxt[-1], idx[-1]], -1)[:, [0, 2, 1]]]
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
    faces = [np.vstack([quads, stem_quads]), np.vstack(tris + [stem_cap])]
    return vertices.astype(np.float32), faces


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
    mesh = preview.data
    attr = mesh.attributes.get(hsb.ATTR_MAPPING) or mesh.attributes.new(
        hsb.ATTR_MAPPING, "FLOAT_COLOR", "POINT")
    attr.data.foreach_set("color", rgba.astype(np.float32).reshape(-1))
    mesh.polygons.foreach_set("use_smooth", np.ones(len(mesh.polygons), bool))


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


def register_settings():
    """The add-on's scene settings (scene.handsculpt), registered from the source tree's addon/
    under another package name, or None when there is no addon/ next to the package."""
    if not (REPO_ADDON / "__init__.py").is_file():
        return None
    import bpy
    from bpy.props import PointerProperty

    name = "handsculpt_demo_addon"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            name, REPO_ADDON / "__init__.py", submodule_search_locations=[str(REPO_ADDON)])
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    properties = sys.modules[name + ".properties"]
    if not hasattr(bpy.types.Scene, "handsculpt"):
        bpy.utils.register_class(properties.HandSculptSettings)
        bpy.types.Scene.handsculpt = PointerProperty(type=properties.HandSculptSettings)
    return properties


def unregister_settings(properties) -> None:
    import bpy

    if properties is not None and hasattr(bpy.types.Scene, "handsculpt"):
        del bpy.types.Scene.handsculpt
        bpy.utils.unregister_class(properties.HandSculptSettings)


def _enum_value(items, identifier: str) -> int:
    for index, item in enumerate(items):
        if item[0] == identifier:
            return item[4] if len(item) > 4 else index
    raise ValueError(identifier)


def write_settings(properties, scene, plate: Plate, anchor, settings, mapped: int) -> None:
    """scene.handsculpt as the panel should show this plate. Properties with update callbacks
    are written as their stored values, so that no callback runs while the file is built."""
    if properties is None:
        return
    s = scene.handsculpt
    s.anchor = anchor
    s.handedness = "right"
    s.hand_size = 1.0
    s.border_mm = settings.border_mm
    s.ramp = settings.ramp
    s.refine = settings.refine
    s.parameterization = settings.parameterization
    s.preview_triangles = False
    s.engaged = False
    s.status_mapped = mapped
    s.status_message = "Demo: press play (baked shape keys); Engage sculpts live from frame 1"
    s["source"] = _enum_value(properties.SOURCES, "SIMULATED")
    s["gesture"] = _enum_value(properties.GESTURES, plate.sequence[-1][0])
    s["blend"] = 0.0
    s["animate"] = False
    s["preview"] = True
    s["mode"] = _enum_value(properties.MODES, settings.mode)
    s["center_distance_mm"] = settings.center_distance_mm
    s["strength"] = settings.strength
    s["mapping_view"] = True
    assert s.mode == settings.mode and s.gesture == plate.sequence[-1][0]
    assert abs(s.center_distance_mm - settings.center_distance_mm) < 1e-3


# ---------------------------------------------------------------------------------------------
# A plate: place, bind, play, bake


def glove_grids(plate: Plate, frames: int):
    """Times and (frames, 5, 5, 3) hand grids (mm) of the simulated glove playing the plate's
    sequence: raw sensor bytes through the calibration and the hand model, as the add-on's
    simulated source computes them."""
    from handsculpt.devices.simulated import SimulatedGlove
    from handsculpt.hand import HandModel

    glove = SimulatedGlove(sequence=plate.sequence, loop=False)
    model = HandModel(handedness="right", size=1.0)
    duration = sum(seconds for _, seconds in plate.sequence)
    times = np.linspace(0.0, duration, frames)
    grids = model.grid(glove.calibration.angles(glove.raw_at(times)))
    return times, grids, model


def bake_keys(obj, frames_positions: list[tuple[int, np.ndarray]], label: str) -> None:
    """Shape keys of the baked poses with keyframed values: key k is 1 at its frame and 0 at
    the neighbouring baked frames (linear), so that playback interpolates between poses."""
    import bpy

    if obj.data.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
    edit = bpy.context.preferences.edit
    previous = edit.keyframe_new_interpolation_type
    edit.keyframe_new_interpolation_type = "LINEAR"
    try:
        baked_frames = [f for f, _ in frames_positions]
        for k, (frame, positions) in enumerate(frames_positions):
            if k == 0:
                continue                       # the first frame is the bind pose: the basis
            key = obj.shape_key_add(name=f"{label} {frame + 1:03d}", from_mix=False)
            key.data.foreach_set("co", np.ascontiguousarray(positions, np.float32).reshape(-1))
            key.slider_max = 1.0
            for neighbour, value in ((baked_frames[k - 1], 0.0), (frame, 1.0),
                                     (baked_frames[k + 1] if k + 1 < len(baked_frames) else None,
                                      0.0)):
                if neighbour is None:
                    continue
                key.value = value
                key.keyframe_insert("value", frame=neighbour + 1)
            key.value = 0.0
    finally:
        edit.keyframe_new_interpolation_type = previous


def build_plate(scene, plate: Plate, config: Config, obj, place, properties, timings: dict):
    """Anchor, centre, preview and binding of one plate; plays the glove's sequence through
    deform_object; bakes it. `place(anchor, surface_points)` puts obj relative to the hand."""
    import handsculpt.blender as hsb

    times, grids, model = glove_grids(plate, config.frames)
    settings = hsb.BindSettings(border_mm=plate.border_mm, ramp=plate.ramp, refine=True,
                                parameterization="chord", mode="central",
                                center_distance_mm=plate.center_distance_mm, strength=1.0)
    anchor = hsb.ensure_anchor(scene, name=f"HandSculpt Anchor ({plate.key})")
    place(anchor, obj, grids[0], settings, model.palm_sign)
    hsb.place_center(anchor, grids[0], settings, palm_sign=model.palm_sign)
    preview = hsb.update_preview(anchor, grids[0], settings, steps=HAND_STEPS)
    preview.name = f"HandSculpt Preview ({plate.key})"
    hsb.find_center(anchor).name = f"HandSculpt Centre ({plate.key})"
    colour_preview(preview, grids[0], settings)
    scene.collection.objects.link(obj)

    start = time.perf_counter()
    binding = hsb.bind_object(obj, anchor, grids[0], settings, palm_sign=model.palm_sign)
    bind_s = time.perf_counter() - start
    hsb.write_mapping_view(obj, True, binding)
    for target, material in ((obj, mapping_material()),
                             (preview, mapping_material("HandSculpt Hand", alpha=0.6))):
        target.data.materials.clear()
        target.data.materials.append(material)

    rest = np.empty((len(obj.data.vertices), 3), np.float32)
    obj.data.vertices.foreach_get("co", rest.reshape(-1))
    bake_every = set(range(0, config.frames, config.key_step)) | {config.frames - 1}
    state_frames = [int(np.argmin(np.abs(times - t))) for t in plate.states]
    bake_every |= set(state_frames)
    baked_obj, baked_hand, deform_s, preview_s = [], [], [], []
    n_preview = len(preview.data.vertices)
    for frame, grid in enumerate(grids):
        start = time.perf_counter()
        offsets = hsb.deform_object(obj, anchor, grid)
        deform_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        hsb.update_preview(anchor, grid, settings, steps=HAND_STEPS)
        preview_s.append(time.perf_counter() - start)
        if not np.isfinite(offsets).all():
            raise RuntimeError(f"{plate.key} frame {frame}: non-finite offsets")
        if frame in bake_every:
            baked_obj.append((frame, rest + offsets))
            hand = np.empty(n_preview * 3, np.float32)
            preview.data.vertices.foreach_get("co", hand)
            baked_hand.append((frame, hand.reshape(-1, 3)))
    displacement = float(np.linalg.norm(baked_obj[-1][1] - rest, axis=1).max())
    # Back to the bind pose: zero offsets through the modifier, the preview at the open hand,
    # then the poses as keyed shape keys.
    hsb.reset_offsets(obj)
    hsb.update_preview(anchor, grids[0], settings, steps=HAND_STEPS)
    start = time.perf_counter()
    bake_keys(obj, baked_obj, plate.key)
    bake_keys(preview, baked_hand, "hand")
    bake_s = time.perf_counter() - start
    write_settings(properties, scene, plate, anchor, settings, binding.mapped_count)
    scene.frame_start, scene.frame_end, scene.frame_current = 1, config.frames, 1
    scene.render.fps = FPS

    timings[plate.key] = {
        "object": obj.name,
        "vertices": len(rest),
        "mapped": int(binding.mapped_count),
        "frames": config.frames,
        "baked_frames": len(baked_obj),
        "center_distance_mm": plate.center_distance_mm,
        "border_mm": plate.border_mm,
        "bind_ms": round(bind_s * 1e3, 3),
        "deform_ms_mean": round(float(np.mean(deform_s)) * 1e3, 3),
        "deform_ms_max": round(float(np.max(deform_s)) * 1e3, 3),
        "preview_ms_mean": round(float(np.mean(preview_s)) * 1e3, 3),
        "bake_ms": round(bake_s * 1e3, 3),
        "max_displacement_mm": round(displacement * 1e3, 2),
        "state_frames": [f + 1 for f in state_frames],
    }
    return anchor, preview, grids, state_frames


def place_apple(anchor, obj, grid5, settings, palm_sign) -> None:
    """The apple rests on the palm, over the knuckles of the middle finger's row (where the
    fingers close on it)."""
    import handsculpt as hs
    from handsculpt.blender._common import surface_mm, transform_points, world_matrix

    surface = surface_mm(grid5, settings)
    normal = np.asarray(surface.palm_normal) * palm_sign
    z_min = min(v.co.z for v in obj.data.vertices)
    gap_mm = 6.0
    u_palm, _ = surface.palm_uv
    v_knuckle = float(hs.chord_parameters(hs.extend_grid(np.asarray(grid5), settings.border_mm))[1][2])
    point = surface.evaluate([[u_palm, v_knuckle + 0.03]])[0] + (-z_min * 1000.0 + gap_mm) * normal
    obj.location = tuple(transform_points(world_matrix(anchor), point))


def place_face_hand(anchor, obj, grid5, settings, palm_sign) -> None:
    """The face stays at the origin looking along -y; the anchor turns the hand upright in front
    of it (fingers up, palm towards the face: hand x -> -x, y -> z, z -> y), its surface's
    middle in line with the face's, the palm 70 mm in front of the nose."""
    import handsculpt.blender as hsb

    anchor.rotation_euler = (math.radians(90.0), 0.0, math.radians(180.0))
    from handsculpt.blender._common import surface_mm
    surface = surface_mm(grid5, settings)
    middle = surface.evaluate([[0.5, 0.5]])[0] * 0.001            # hand m, before the turn
    turned = np.array([-middle[0], middle[2], middle[1]])
    y_front = min(v.co.y for v in obj.data.vertices)
    anchor.location = (-turned[0], y_front - 0.070 - turned[1], 0.02 - turned[2])


# ---------------------------------------------------------------------------------------------
# Rendering


def render_states(scene, plate: Plate, preview, state_frames, out: Path) -> tuple[list, float]:
    """Renders the plate's pictures a, b, c at their frames; returns (paths, seconds)."""
    import bpy

    preview.hide_render = False                # the hand in the pictures, as in the plates
    paths, start = [], time.perf_counter()
    gestures = [plate.sequence[0][0], plate.sequence[1][0], plate.sequence[2][0]]
    where = "P_c in front: reduced region" if plate.center_distance_mm > 0 else \
        "P_c behind: enlarged region"
    # A scene renders its animation at its own frame only as the context's scene (otherwise
    # the shape keys render as last evaluated for the context scene).
    try:
        with bpy.context.temp_override(scene=scene, view_layer=scene.view_layers[0]):
            for k, frame in enumerate(state_frames):
                scene.frame_set(frame + 1)
                scene.render.stamp_note_text = (f"{plate.label}{STATE_NAMES[k]}: {plate.key}, "
                                                f"{gestures[k]} | {where}")
                path = out / f"{plate.key}-{STATE_NAMES[k]}.png"
                scene.render.filepath = str(path)
                bpy.ops.render.render(write_still=True, scene=scene.name)
                paths.append(path)
            scene.frame_set(1)
    finally:
        preview.hide_render = True
    return paths, time.perf_counter() - start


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


# ---------------------------------------------------------------------------------------------


def run(out: Path, config: Config, render: bool = True, docs: Path | None = None) -> dict:
    import bpy

    import handsculpt as hs
    import handsculpt.blender as hsb

    total_start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    hsb.clear_cache()
    properties = register_settings()
    timings: dict = {}
    try:
        # Plate 1: the apple, on the right hand lying palm up at the origin.
        scene1 = bpy.context.scene
        scene1.name = APPLE.title
        verts, faces = apple_arrays(config.apple_segments, radius=0.042)
        apple = bpy.data.objects.new("Apple", mesh_from_arrays("Apple", verts, faces))
        _, preview1, grids1, states1 = build_plate(scene1, APPLE, config, apple, place_apple,
                                                   properties, timings)
        # Plate 2: the face, with the hand upright in front of it.
        scene2 = bpy.data.scenes.new(FACE.title)
        scene2.unit_settings.scale_length = scene1.unit_settings.scale_length
        face = bpy.data.objects.new("Face", suzanne_mesh(config.suzanne_levels, 0.1))
        _, preview2, grids2, states2 = build_plate(scene2, FACE, config, face, place_face_hand,
                                                   properties, timings)

        from handsculpt.blender._common import transform_points, world_matrix

        def frame_of(obj, extra):
            co = np.empty(len(obj.data.vertices) * 3, np.float32)
            obj.data.vertices.foreach_get("co", co)
            pts = np.vstack([transform_points(world_matrix(obj), co.reshape(-1, 3))] + extra)
            lo, hi = pts.min(0), pts.max(0)
            return 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))

        def hand_points(anchor_obj, grids):
            return [transform_points(world_matrix(anchor_obj), g.reshape(-1, 3)) for g in grids]

        c1, r1 = frame_of(apple, hand_points(preview1.parent, grids1))
        setup_render(scene1, config, c1, r1, (0.95, -1.0, 0.75))
        c2, r2 = frame_of(face, hand_points(preview2.parent, grids2))
        setup_render(scene2, config, c2, r2, (-1.2, -0.8, 0.75))

        pictures, render_s = [], {}
        if render:
            for scene, plate, preview, states in ((scene1, APPLE, preview1, states1),
                                                  (scene2, FACE, preview2, states2)):
                paths, seconds = render_states(scene, plate, preview, states, out)
                pictures.append(paths)
                render_s[plate.key] = round(seconds, 3)
            sheet = out / "contact-sheet.png"
            size = contact_sheet(pictures, sheet)
            if docs is not None:
                docs.mkdir(parents=True, exist_ok=True)
                contact_sheet(pictures, docs / "demo-contact-sheet.png",
                              shrink=2 if config.resolution[0] >= 400 else 1)
        start = time.perf_counter()
        blend = out / "demo.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(blend), compress=True, check_existing=False)
        save_s = time.perf_counter() - start
    finally:
        unregister_settings(properties)

    summary = {
        "blender": bpy.app.version_string,
        "threads": hs.get_num_threads(),
        "resolution": list(config.resolution),
        "samples": config.samples,
        "plates": timings,
        "render_s": render_s,
        "render_s_per_picture": round(sum(render_s.values()) / max(1, 3 * len(render_s)), 3),
        "save_s": round(save_s, 3),
        "total_s": round(time.perf_counter() - total_start, 3),
        "files": sorted(p.name for p in out.iterdir() if p.suffix in (".png", ".blend")),
    }
    if render:
        summary["contact_sheet"] = {"file": "contact-sheet.png", "size": list(size)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8",
                                      newline="\n")
    return summary


def report(summary: dict, out: Path) -> None:
    print(f"HandSculpt demo (Blender {summary['blender']}, {summary['threads']} threads)")
    for key, p in summary["plates"].items():
        side = "in front (reduced)" if p["center_distance_mm"] > 0 else "behind (enlarged)"
        print(f"  {key:5s}: {p['vertices']:,} vertices ({p['mapped']:,} mapped), P_c {side}, "
              f"{p['frames']} frames, {p['baked_frames']} baked")
        print(f"         bind {p['bind_ms']:.1f} ms | deform_object {p['deform_ms_mean']:.2f} ms "
              f"mean, {p['deform_ms_max']:.2f} ms max per frame | preview "
              f"{p['preview_ms_mean']:.2f} ms | bake {p['bake_ms']:.0f} ms | largest "
              f"displacement {p['max_displacement_mm']} mm")
    if summary["render_s"]:
        w, h = summary["resolution"]
        print(f"  render (Cycles CPU, {w}x{h}, {summary['samples']} samples): "
              + ", ".join(f"{k} {v:.1f} s" for k, v in summary["render_s"].items())
              + f" ({summary['render_s_per_picture']:.2f} s a picture)")
    print(f"  save {summary['save_s']:.2f} s | total {summary['total_s']:.1f} s")
    print(f"  wrote {', '.join(summary['files'])}, summary.json to {out}/")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    parser.add_argument("--quick", action="store_true",
                        help="small meshes, few frames, tiny renders (for tests)")
    parser.add_argument("--samples", type=int, default=None, help="Cycles samples per pixel")
    parser.add_argument("--no-render", action="store_true", help="only the .blend and timings")
    parser.add_argument("--docs", type=Path, default=None,
                        help="also write a half-size contact sheet to DOCS/demo-contact-sheet.png")
    args = parser.parse_args(argv)
    config = dataclasses.replace(QUICK if args.quick else FULL)
    if args.samples is not None:
        if args.samples < 1:
            parser.error("--samples: expected at least 1")
        config.samples = args.samples
    summary = run(args.out, config, render=not args.no_render, docs=args.docs)
    report(summary, args.out)


if __name__ == "__main__":
    main()
