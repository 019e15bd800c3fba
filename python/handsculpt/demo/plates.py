"""The demo's one-hand plates: the apple (P_c in front of the hand) and the face (P_c behind),
each a scene of its own with its hand anchor, played by the simulated glove through the code
paths the add-on uses (handsculpt.blender), baked into keyed shape keys and rendered. The add-on's
scene settings (scene.handsculpt) are registered from the source tree's addon/ so that each
scene's panel shows its plate. See job.py for the whole run."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import sys
import time
from pathlib import Path

import numpy as np

from .scene import FPS, HAND_STEPS, Config, colour_preview, mapping_material

REPO_ADDON = Path(__file__).resolve().parents[3] / "addon"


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
        for cls in _property_groups(properties):
            bpy.utils.register_class(cls)
        bpy.types.Scene.handsculpt = PointerProperty(type=properties.HandSculptSettings)
    return properties


def _property_groups(properties) -> list:
    """The add-on's PropertyGroup classes in its registration order (the scene settings last:
    they may point at the others, e.g. one hand's settings), without its preferences."""
    import bpy

    groups = [c for c in getattr(properties, "classes", (properties.HandSculptSettings,))
              if issubclass(c, bpy.types.PropertyGroup)]
    return groups if properties.HandSculptSettings in groups else \
        groups + [properties.HandSculptSettings]


def unregister_settings(properties) -> None:
    import bpy

    if properties is not None and hasattr(bpy.types.Scene, "handsculpt"):
        del bpy.types.Scene.handsculpt
        for cls in reversed(_property_groups(properties)):
            bpy.utils.unregister_class(cls)


def _enum_value(items, identifier: str) -> int:
    for index, item in enumerate(items):
        if item[0] == identifier:
            return item[4] if len(item) > 4 else index
    raise ValueError(identifier)


def write_settings(properties, scene, gesture: str, anchor, settings, mapped: int) -> None:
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
    s["gesture"] = _enum_value(properties.GESTURES, gesture)
    s["blend"] = 0.0
    s["animate"] = False
    s["preview"] = True
    s["mode"] = _enum_value(properties.MODES, settings.mode)
    s["center_distance_mm"] = settings.center_distance_mm
    s["strength"] = settings.strength
    s["mapping_view"] = True
    assert s.mode == settings.mode and s.gesture == gesture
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


def bake_schedule(config: Config, times: np.ndarray, states) -> tuple[set, list[int]]:
    """(the frames to bake: every key_step-th, the last and the pictures' frames; the pictures'
    frames: those nearest the state times), frames counted from 0."""
    state_frames = [int(np.argmin(np.abs(times - t))) for t in states]
    bake_every = set(range(0, config.frames, config.key_step)) | {config.frames - 1}
    return bake_every | set(state_frames), state_frames


def vertex_positions(obj) -> np.ndarray:
    """obj's mesh positions, (n, 3) float32 (a copy)."""
    co = np.empty((len(obj.data.vertices), 3), np.float32)
    obj.data.vertices.foreach_get("co", co.reshape(-1))
    return co


def finish_plate(scene, config: Config, label: str, baked: list, previews: dict) -> float:
    """Bakes the object's poses (baked: [(obj, [(frame, positions)])] pairs) and each preview's
    ({preview: [(frame, positions)]}) into keyed shape keys, sets the scene's frame range and
    rate; returns the seconds the baking took."""
    start = time.perf_counter()
    for obj, frames in baked:
        bake_keys(obj, frames, label)
    for preview, frames in previews.items():
        bake_keys(preview, frames, "hand")
    seconds = time.perf_counter() - start
    scene.frame_start, scene.frame_end, scene.frame_current = 1, config.frames, 1
    scene.render.fps = FPS
    return seconds


def plate_timings(obj, config: Config, rest: np.ndarray, baked: list, mapped: int, border_mm: float,
                  center_distance_mm: float, bind_s: float, deform_s: list, preview_s: list,
                  bake_s: float, state_frames: list) -> dict:
    """A plate's entry in summary.json: sizes, settings and timings (ms), the largest
    displacement of the last baked frame from `rest` (mm), the pictures' frames (from 1)."""
    last = baked[-1][1]
    return {
        "object": obj.name,
        "vertices": len(rest),
        "mapped": int(mapped),
        "frames": config.frames,
        "baked_frames": len(baked),
        "center_distance_mm": center_distance_mm,
        "border_mm": border_mm,
        "bind_ms": round(bind_s * 1e3, 3),
        "deform_ms_mean": round(float(np.mean(deform_s)) * 1e3, 3),
        "deform_ms_max": round(float(np.max(deform_s)) * 1e3, 3),
        "preview_ms_mean": round(float(np.mean(preview_s)) * 1e3, 3),
        "bake_ms": round(bake_s * 1e3, 3),
        "max_displacement_mm": round(float(np.linalg.norm(last - rest, axis=1).max()) * 1e3, 2),
        "state_frames": [f + 1 for f in state_frames],
    }


def plate_settings(plate):
    """The plate's BindSettings: central projection at its d_c, chord parameters, refined."""
    import handsculpt.blender as hsb

    return hsb.BindSettings(border_mm=plate.border_mm, ramp=plate.ramp, refine=True,
                            parameterization="chord", mode="central",
                            center_distance_mm=plate.center_distance_mm, strength=1.0)


def show_with_materials(obj, previews) -> None:
    """The mapping material on obj, the see-through hand material on each preview."""
    for target, material in [(obj, mapping_material())] + [
            (p, mapping_material("HandSculpt Hand", alpha=0.6)) for p in previews]:
        target.data.materials.clear()
        target.data.materials.append(material)


def build_plate(scene, plate: Plate, config: Config, obj, place, properties, timings: dict):
    """Anchor, centre, preview and binding of one plate; plays the glove's sequence through
    deform_object; bakes it. `place(anchor, surface_points)` puts obj relative to the hand."""
    import handsculpt.blender as hsb

    times, grids, model = glove_grids(plate, config.frames)
    settings = plate_settings(plate)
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
    show_with_materials(obj, [preview])

    rest = vertex_positions(obj)
    bake_every, state_frames = bake_schedule(config, times, plate.states)
    baked_obj, baked_hand, deform_s, preview_s = [], [], [], []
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
            baked_hand.append((frame, vertex_positions(preview)))
    # Back to the bind pose: zero offsets through the modifier, the preview at the open hand,
    # then the poses as keyed shape keys.
    hsb.reset_offsets(obj)
    hsb.update_preview(anchor, grids[0], settings, steps=HAND_STEPS)
    bake_s = finish_plate(scene, config, plate.key, [(obj, baked_obj)], {preview: baked_hand})
    write_settings(properties, scene, plate.sequence[-1][0], anchor, settings,
                   binding.mapped_count)
    timings[plate.key] = plate_timings(obj, config, rest, baked_obj, binding.mapped_count,
                                       plate.border_mm, plate.center_distance_mm, bind_s,
                                       deform_s, preview_s, bake_s, state_frames)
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
    from handsculpt.blender._common import surface_mm

    anchor.rotation_euler = (math.radians(90.0), 0.0, math.radians(180.0))
    surface = surface_mm(grid5, settings)
    middle = surface.evaluate([[0.5, 0.5]])[0] * 0.001            # hand m, before the turn
    turned = np.array([-middle[0], middle[2], middle[1]])
    y_front = min(v.co.y for v in obj.data.vertices)
    anchor.location = (-turned[0], y_front - 0.070 - turned[1], 0.02 - turned[2])


# ---------------------------------------------------------------------------------------------
# Rendering


def plate_notes(plate: Plate) -> list[str]:
    """The stamps of a one-hand plate's pictures a, b, c: its gestures and where P_c is."""
    where = "P_c in front: reduced region" if plate.center_distance_mm > 0 else \
        "P_c behind: enlarged region"
    return [f"{plate.label}{STATE_NAMES[k]}: {plate.key}, {plate.sequence[k][0]} | {where}"
            for k in range(len(STATE_NAMES))]


def render_states(scene, key: str, notes: list[str], previews, state_frames,
                  out: Path) -> tuple[list, float]:
    """Renders pictures KEY-a, b, c at their frames, stamped with `notes`, the hand previews
    shown; returns (paths, seconds)."""
    import bpy

    for preview in previews:
        preview.hide_render = False            # the hands in the pictures, as in the plates
    paths, start = [], time.perf_counter()
    # A scene renders its animation at its own frame only as the context's scene (otherwise
    # the shape keys render as last evaluated for the context scene).
    try:
        with bpy.context.temp_override(scene=scene, view_layer=scene.view_layers[0]):
            for k, frame in enumerate(state_frames):
                scene.frame_set(frame + 1)
                scene.render.stamp_note_text = notes[k]
                path = out / f"{key}-{STATE_NAMES[k]}.png"
                scene.render.filepath = str(path)
                bpy.ops.render.render(write_still=True, scene=scene.name)
                paths.append(path)
            scene.frame_set(1)
    finally:
        for preview in previews:
            preview.hide_render = True
    return paths, time.perf_counter() - start
