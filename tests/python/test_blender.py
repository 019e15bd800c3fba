"""handsculpt.blender against the real bpy module: bind, deform through the Geometry Nodes
modifier, save and reload, mismatches, the mapping view, baking, the armature and log sources.

The expected results are computed here independently, in numpy and the core, from the objects'
evaluated world matrices (the library computes its own from the transform channels)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
bmesh = pytest.importorskip("bmesh")

import handsculpt as hs  # noqa: E402
import handsculpt.blender as hsb  # noqa: E402
from handsculpt.hand import HandModel, gesture_angles  # noqa: E402
from handsculpt.logs import LogWriter, Replay  # noqa: E402
from bpy_mesh import evaluated_positions, rest_positions  # noqa: E402

MODEL = HandModel()                       # a right hand: palm_sign -1
FLAT = MODEL.grid(gesture_angles("flat"))
CUP = MODEL.grid(gesture_angles("cup"))
GRASP = MODEL.grid(gesture_angles("grasp"))
# Where the test objects sit, in hand mm: over the palm, between the hand and P_c (250 mm).
IN_FRONT_MM = np.array([0.0, 100.0, 55.0])


# ---------------------------------------------------------------------------------------------
# Fixtures and helpers


@pytest.fixture
def scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    hsb.clear_cache()
    anchor = hsb.ensure_anchor()
    anchor.location = (0.3, -0.2, 1.0)
    anchor.rotation_euler = (0.3, -0.2, 1.1)
    bpy.context.view_layer.update()
    yield SimpleNamespace(anchor=anchor, scene=bpy.context.scene)
    hsb.clear_cache()


def hand_to_world(anchor, point_mm) -> tuple[float, float, float]:
    m = np.array(anchor.matrix_world)
    return tuple(m[:3, :3] @ point_mm + m[:3, 3])


def add_sphere(anchor, segments=32, rings=16):
    bpy.ops.mesh.primitive_uv_sphere_add(segments=segments, ring_count=rings, radius=0.04,
                                         location=hand_to_world(anchor, IN_FRONT_MM))
    obj = bpy.context.active_object
    obj.rotation_euler = (0.5, 0.1, -0.3)
    obj.scale = (1.2, 0.8, 1.0)
    bpy.context.view_layer.update()
    return obj


def add_suzanne(anchor):
    bpy.ops.mesh.primitive_monkey_add(size=0.07, location=hand_to_world(anchor, IN_FRONT_MM))
    obj = bpy.context.active_object
    obj.rotation_euler = (1.2, 0.0, 0.4)
    bpy.context.view_layer.update()
    return obj


ADDERS = {"sphere": add_sphere, "suzanne": add_suzanne}


def local_matrix(obj, anchor) -> np.ndarray:
    bpy.context.view_layer.update()
    return np.linalg.inv(np.array(obj.matrix_world)) @ np.array(anchor.matrix_world)


def local_grid7(obj, anchor, grid5, border) -> np.ndarray:
    m = local_matrix(obj, anchor)
    return hs.extend_grid(grid5, border) @ m[:3, :3].T + m[:3, 3]


def world_to_local(obj, point) -> np.ndarray:
    m = np.linalg.inv(np.array(obj.matrix_world))
    return m[:3, :3] @ np.asarray(point, dtype=np.float64) + m[:3, 3]


def center_local(obj, anchor) -> np.ndarray:
    bpy.context.view_layer.update()
    return world_to_local(obj, np.array(hsb.find_center(anchor).matrix_world.translation))


def reference(obj, anchor, settings, bind_grid, pose_grid, *, center=None, projection=None):
    """(binding, offsets) computed independently in obj's local space."""
    grid7 = local_grid7(obj, anchor, bind_grid, settings.border_mm)
    params = hs.chord_parameters(grid7) if settings.parameterization == "chord" \
        else hs.uniform_parameters()
    surface = hs.HandSurface(grid7, *params)
    if projection is None:
        projection = hs.CentralProjection(center_local(obj, anchor))
    rest = rest_positions(obj)
    binding = hs.bind(rest, surface, projection, refine=settings.refine, ramp=settings.ramp)
    surface.refit(local_grid7(obj, anchor, pose_grid, settings.border_mm))
    deform_projection = projection if center is None else hs.CentralProjection(center)
    offsets = hs.deform(binding, rest, surface, deform_projection, offsets=True)
    return binding, offsets


def assert_same_binding(a: hs.Binding, b: hs.Binding) -> None:
    arrays_a, arrays_b = a.to_arrays(), b.to_arrays()
    assert arrays_a.keys() == arrays_b.keys()
    for key in arrays_a:
        assert np.array_equal(arrays_a[key], arrays_b[key]), key


def assert_binding_close(a: hs.Binding, b: hs.Binding) -> None:
    """Bindings made from world matrices that agree to float32 rounding."""
    assert np.array_equal(a.mapped, b.mapped)
    np.testing.assert_allclose(a.uv, b.uv, atol=1e-5)
    np.testing.assert_allclose(a.weight, b.weight, atol=1e-4)
    np.testing.assert_allclose(a.distance, b.distance, atol=1e-4)
    np.testing.assert_allclose(a.control_points, b.control_points, rtol=1e-5, atol=1e-6)


def bound(scene, kind="sphere", settings=None):
    obj = ADDERS[kind](scene.anchor)
    settings = settings or hsb.BindSettings()
    binding = hsb.bind_object(obj, scene.anchor, FLAT, settings, palm_sign=MODEL.palm_sign)
    return obj, settings, binding


# ---------------------------------------------------------------------------------------------
# Package, settings, node group, modifier


def test_import_handsculpt_does_not_import_blender():
    code = ("import sys, handsculpt; "
            "assert 'bpy' not in sys.modules and 'handsculpt.blender' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_settings_round_trip_and_validation():
    settings = hsb.BindSettings(border_mm=12.5, ramp="smooth", refine=False,
                                parameterization="uniform", mode="parallel",
                                center_distance_mm=-120.0, strength=0.25)
    assert hsb.BindSettings.from_dict(settings.to_dict()) == settings
    assert hsb.BindSettings.from_dict({**settings.to_dict(), "future": 1}) == settings
    for bad in ({"ramp": "cubic"}, {"mode": "fisheye"}, {"parameterization": "x"},
                {"border_mm": -1.0}, {"strength": float("nan")}):
        with pytest.raises(ValueError):
            hsb.BindSettings(**bad)


def test_node_group_built_once_and_rebuilt_when_stale(scene):
    group = hsb.ensure_node_group()
    assert group.name == hsb.NODE_GROUP_NAME and group.bl_idname == "GeometryNodeTree"
    assert hsb.ensure_node_group() == group and len(bpy.data.node_groups) == 1
    kinds = {n.bl_idname for n in group.nodes}
    assert {"NodeGroupInput", "NodeGroupOutput", "GeometryNodeInputNamedAttribute",
            "ShaderNodeVectorMath", "GeometryNodeSetPosition"} <= kinds
    attribute = next(n for n in group.nodes if n.bl_idname == "GeometryNodeInputNamedAttribute")
    assert attribute.data_type == "FLOAT_VECTOR"
    assert attribute.inputs["Name"].default_value == hsb.ATTR_OFFSET
    inputs = [i.name for i in group.interface.items_tree if i.in_out == "INPUT"]
    assert inputs == ["Geometry", "Strength", "Frozen Shape"]
    assert kinds >= {"GeometryNodeSwitch"}
    # A damaged group (here: emptied by someone) is rebuilt in place, not duplicated.
    group.nodes.clear()
    assert hsb.ensure_node_group() == group and len(bpy.data.node_groups) == 1
    assert any(n.bl_idname == "GeometryNodeSetPosition" for n in group.nodes)


def test_find_center_follows_renames_reparenting_and_removal(scene):
    """find_center remembers the centre's name between calls; it must still answer what a walk
    of the anchor's children answers when that object is renamed, moved away or deleted."""
    anchor = scene.anchor
    center = hsb.ensure_center(anchor)
    assert hsb.find_center(anchor) == center
    center.name = "Renamed Centre"
    assert hsb.find_center(anchor) == center
    # Another object takes the remembered name: not the anchor's child, so not the centre.
    impostor = bpy.data.objects.new("Renamed Centre", None)
    center.name = "Moved Centre"
    impostor.name = "Renamed Centre"
    assert impostor.name == "Renamed Centre"
    assert hsb.find_center(anchor) == center
    center.parent = None
    assert hsb.find_center(anchor) is None
    center.parent = anchor
    assert hsb.find_center(anchor) == center
    bpy.data.objects.remove(center)
    assert hsb.find_center(anchor) is None
    fresh = hsb.ensure_center(anchor)
    assert fresh.name in bpy.data.objects and hsb.find_center(anchor) == fresh


def test_modifier_goes_first_and_is_reused(scene):
    obj = add_sphere(scene.anchor)
    obj.modifiers.new("Displace", "DISPLACE")
    mod = hsb.ensure_modifier(obj)
    assert mod.type == "NODES" and mod.name == hsb.MODIFIER_NAME
    assert obj.modifiers[0] == mod and mod.node_group == hsb.ensure_node_group()
    assert hsb.ensure_modifier(obj) == mod and len(obj.modifiers) == 2
    obj.modifiers.move(0, 1)
    assert hsb.ensure_modifier(obj, first=False) == obj.modifiers[1]
    hsb.set_strength(obj, 0.3)
    assert hsb.get_strength(obj) == pytest.approx(0.3)


def build_v2_group(group) -> None:
    """The node group as version 2 of the add-on built it (files saved before the plain
    branch): Strength x hs_offset + hs_base -> Set Position, one Strength input."""
    group.nodes.clear()
    group.interface.clear()
    group.interface.new_socket(name="Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    group.interface.new_socket(name="Strength", in_out="INPUT",
                               socket_type="NodeSocketFloat").default_value = 1.0
    group.interface.new_socket(name="Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = group.nodes, group.links
    group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")

    def attribute(name):
        node = nodes.new("GeometryNodeInputNamedAttribute")
        node.data_type = "FLOAT_VECTOR"
        node.inputs["Name"].default_value = name
        return next(o for o in node.outputs if o.name == "Attribute" and o.enabled)

    scale, add = nodes.new("ShaderNodeVectorMath"), nodes.new("ShaderNodeVectorMath")
    scale.operation, add.operation = "SCALE", "ADD"
    set_position = nodes.new("GeometryNodeSetPosition")
    links.new(group_in.outputs["Geometry"], set_position.inputs["Geometry"])
    links.new(attribute(hsb.ATTR_OFFSET), scale.inputs[0])
    links.new(group_in.outputs["Strength"], scale.inputs["Scale"])
    links.new(scale.outputs["Vector"], add.inputs[0])
    links.new(attribute(hsb.ATTR_BASE), add.inputs[1])
    links.new(add.outputs["Vector"], set_position.inputs["Offset"])
    links.new(set_position.outputs["Geometry"], group_out.inputs["Geometry"])
    group["handsculpt_node_group"] = 2


def frozen_input(obj) -> bool:
    mod = hsb.find_modifier(obj)
    item = next(i for i in mod.node_group.interface.items_tree
                if i.in_out == "INPUT" and i.name == "Frozen Shape")
    from handsculpt.blender import nodes     # inputs are ID properties before 5.2, not after

    return bool(nodes._get_input(mod, item.identifier))


def test_version_2_files_are_upgraded_in_place_and_deform_the_same(scene, tmp_path):
    # Two objects under a version 2 group: one with a frozen shape and Strength 0.7, one plain.
    frozen, _, _ = bound(scene, "suzanne", hsb.BindSettings(strength=0.7))
    hsb.deform_object(frozen, scene.anchor, CUP)
    hsb.bind_object(frozen, scene.anchor, CUP, hsb.BindSettings(strength=0.7),
                    palm_sign=MODEL.palm_sign, from_shown_shape=True)
    plain, _, _ = bound(scene, "sphere")
    group = hsb.find_modifier(plain).node_group
    build_v2_group(group)
    hsb.set_strength(frozen, 0.7)
    hsb.set_strength(plain, 1.0)
    offsets = {o.name: hsb.deform_object(o, scene.anchor, GRASP).copy() for o in (frozen, plain)}
    base = np.empty(len(frozen.data.vertices) * 3, dtype=np.float32)
    frozen.data.attributes[hsb.ATTR_BASE].data.foreach_get("vector", base)
    np.testing.assert_allclose(evaluated_positions(frozen), rest_positions(frozen)
                               + 0.7 * offsets[frozen.name] + base.reshape(-1, 3), atol=1e-6)
    shown = {o.name: evaluated_positions(o) for o in (frozen, plain)}
    names = frozen.name, plain.name, scene.anchor.name
    path = tmp_path / "v2.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))

    bpy.ops.wm.read_factory_settings(use_empty=True)
    hsb.clear_cache()
    bpy.ops.wm.open_mainfile(filepath=str(path))
    frozen, plain, anchor = (bpy.data.objects[name] for name in names)
    group = hsb.find_modifier(plain).node_group
    assert group.get("handsculpt_node_group") == 2           # opening alone changes nothing
    for obj in (frozen, plain):
        np.testing.assert_array_equal(evaluated_positions(obj), shown[obj.name])
    # The first frame upgrades the group in place: same datablock, Strength kept.
    for obj in (frozen, plain):
        np.testing.assert_array_equal(hsb.deform_object(obj, anchor, GRASP), offsets[obj.name])
    assert group.get("handsculpt_node_group") == 3
    assert list(bpy.data.node_groups) == [group]
    assert hsb.find_modifier(frozen).node_group == group
    assert hsb.get_strength(frozen) == pytest.approx(0.7)
    assert hsb.get_strength(plain) == pytest.approx(1.0)
    assert frozen_input(frozen) and not frozen_input(plain)
    for obj in (frozen, plain):
        np.testing.assert_allclose(evaluated_positions(obj), shown[obj.name], atol=1e-6)


def test_frozen_shape_input_follows_hs_base(scene):
    obj = add_sphere(scene.anchor)
    rest = rest_positions(obj)
    hsb.bind_object(obj, scene.anchor, FLAT, hsb.BindSettings(), palm_sign=MODEL.palm_sign)
    offsets = hsb.deform_object(obj, scene.anchor, CUP).copy()
    assert not frozen_input(obj)                              # Strength 1, no hs_base: plain
    plain = evaluated_positions(obj)
    np.testing.assert_allclose(plain, rest + offsets, atol=1e-6)
    mod = hsb.find_modifier(obj)
    identifier = next(i.identifier for i in mod.node_group.interface.items_tree
                      if i.in_out == "INPUT" and i.name == "Frozen Shape")
    from handsculpt.blender import nodes

    nodes._set_input(mod, identifier, True)                   # the general branch: same result
    obj.update_tag(refresh={"DATA"})
    np.testing.assert_array_equal(evaluated_positions(obj), plain)
    # Engage at Strength 1: the frozen shape must be added, so the general branch is taken.
    hsb.bind_object(obj, scene.anchor, CUP, hsb.BindSettings(), palm_sign=MODEL.palm_sign,
                    from_shown_shape=True)
    assert frozen_input(obj)
    np.testing.assert_allclose(evaluated_positions(obj), plain, atol=1e-6)
    more = hsb.deform_object(obj, scene.anchor, GRASP).copy()
    assert frozen_input(obj)
    np.testing.assert_allclose(evaluated_positions(obj), plain + more, atol=1e-6)
    # A plain bind drops hs_base: back to the plain branch and the mesh's own shape.
    hsb.bind_object(obj, scene.anchor, FLAT, hsb.BindSettings(), palm_sign=MODEL.palm_sign)
    assert not frozen_input(obj)
    np.testing.assert_allclose(evaluated_positions(obj), rest, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# Anchor, centre, preview


def test_anchor_and_centre_placement(scene):
    anchor = scene.anchor
    assert hsb.ensure_anchor() == anchor
    np.testing.assert_allclose(tuple(anchor.scale), (0.001,) * 3)
    center = hsb.ensure_center(anchor)
    assert center.parent == anchor and hsb.ensure_center(anchor) == center

    grid7 = hs.extend_grid(CUP, 20.0)
    surface = hs.HandSurface(grid7, *hs.chord_parameters(grid7))
    palm = MODEL.palm_sign * np.asarray(surface.palm_normal)
    assert palm[2] > 0.9                       # the right hand's palm faces +z in its frame
    for distance in (250.0, -80.0):
        settings = hsb.BindSettings(center_distance_mm=distance)
        placed = hsb.place_center(anchor, CUP, settings, palm_sign=MODEL.palm_sign)
        assert placed == center
        np.testing.assert_allclose(tuple(center.location),
                                   surface.palm_center + distance * palm, atol=1e-3)
    parallel = hsb.BindSettings(mode="parallel")
    hsb.place_center(anchor, CUP, parallel, palm_sign=MODEL.palm_sign)
    np.testing.assert_allclose(tuple(center.location),
                               surface.palm_center + hsb.PARALLEL_MARKER_MM * palm, atol=1e-3)


def test_preview_follows_the_hand_in_place(scene):
    settings = hsb.BindSettings()
    preview = hsb.update_preview(scene.anchor, FLAT, settings, steps=10)
    assert preview.parent == scene.anchor and preview.hide_render
    mesh = preview.data
    assert (len(mesh.vertices), len(mesh.polygons)) == (100, 81)

    def positions():
        out = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", out)
        return out.reshape(-1, 3)

    grid7 = hs.extend_grid(GRASP, settings.border_mm)
    surface = hs.HandSurface(grid7, *hs.chord_parameters(grid7))
    t = np.linspace(0.0, 1.0, 10)
    uu, vv = np.meshgrid(t, t, indexing="ij")
    expected = surface.evaluate(np.column_stack([uu.ravel(), vv.ravel()]))
    assert hsb.update_preview(scene.anchor, GRASP, settings, steps=10) == preview
    assert preview.data == mesh and len(bpy.data.meshes) == 1
    np.testing.assert_allclose(positions(), expected, atol=1e-3)

    hsb.update_preview(scene.anchor, GRASP, settings, steps=10, triangles=True)
    assert len(mesh.vertices) == 149
    assert sum(1 for p in mesh.polygons if p.loop_total == 3) == 72
    np.testing.assert_allclose(positions()[100:], grid7.reshape(-1, 3), atol=1e-3)


# ---------------------------------------------------------------------------------------------
# Bind and deform


@pytest.mark.parametrize("kind", ["sphere", "suzanne"])
def test_deform_matches_core_in_local_space(scene, kind):
    obj, settings, binding = bound(scene, kind)
    assert binding.mapped_count > 0.5 * len(binding)
    expected_binding, expected = reference(obj, scene.anchor, settings, FLAT, GRASP)
    assert_binding_close(binding, expected_binding)
    assert_same_binding(binding, hsb.load_binding(obj))
    np.testing.assert_array_equal(evaluated_positions(obj), rest_positions(obj))  # zero offsets

    offsets = hsb.deform_object(obj, scene.anchor, GRASP)
    assert offsets.dtype == np.float32 and offsets.shape == expected.shape
    scale = np.abs(expected).max()
    assert scale > 0.005                      # the grasp really moves the object
    np.testing.assert_allclose(offsets, expected, atol=1e-4 * scale)
    np.testing.assert_allclose(evaluated_positions(obj), rest_positions(obj) + expected,
                               atol=1e-4 * scale)
    stored = np.empty(offsets.size, dtype=np.float32)
    obj.data.attributes[hsb.ATTR_OFFSET].data.foreach_get("vector", stored)
    np.testing.assert_array_equal(stored.reshape(-1, 3), offsets)


def test_parallel_mode(scene):
    settings = hsb.BindSettings(mode="parallel", border_mm=25.0, parameterization="uniform")
    obj, _, binding = bound(scene, "sphere", settings)
    assert binding.projection.mode == "parallel"
    m = local_matrix(obj, scene.anchor)
    grid7_mm = hs.extend_grid(FLAT, 25.0)
    normal = hs.HandSurface(grid7_mm, *hs.uniform_parameters()).palm_normal
    direction = m[:3, :3] @ (-MODEL.palm_sign * np.asarray(normal))
    direction /= np.linalg.norm(direction)
    np.testing.assert_allclose(binding.projection.direction, direction, atol=1e-6)
    expected_binding, expected = reference(obj, scene.anchor, settings, FLAT, GRASP,
                                           projection=hs.ParallelProjection(direction))
    assert_binding_close(binding, expected_binding)
    offsets = hsb.deform_object(obj, scene.anchor, GRASP)
    scale = np.abs(expected).max()
    assert scale > 0.005
    np.testing.assert_allclose(evaluated_positions(obj), rest_positions(obj) + expected,
                               atol=1e-4 * scale)
    np.testing.assert_allclose(offsets, expected, atol=1e-4 * scale)


def test_moving_the_centre_changes_the_deformation_live(scene):
    obj, settings, _ = bound(scene, "sphere")
    bind_center = center_local(obj, scene.anchor)
    first = hsb.deform_object(obj, scene.anchor, GRASP).copy()
    center = hsb.find_center(scene.anchor)
    center.location = (30.0, 60.0, 140.0)           # dragged closer: no depsgraph update yet
    moved = hsb.deform_object(obj, scene.anchor, GRASP).copy()   # the buffer is reused
    _, expected = reference(obj, scene.anchor, settings, FLAT, GRASP,
                            projection=hs.CentralProjection(bind_center),
                            center=center_local(obj, scene.anchor))
    scale = np.abs(expected).max()
    assert np.abs(moved - first).max() > 0.01 * scale
    np.testing.assert_allclose(moved, expected, atol=1e-4 * scale)
    # An explicit world-space centre overrides the Empty.
    world = hand_to_world(scene.anchor, np.array([-20.0, 40.0, 180.0]))
    explicit = hsb.deform_object(obj, scene.anchor, GRASP, center_world=world).copy()
    assert np.abs(explicit - moved).max() > 0.01 * scale
    center.location = (-20.0, 40.0, 180.0)
    np.testing.assert_allclose(hsb.deform_object(obj, None, GRASP), explicit,   # bind's anchor
                               atol=1e-4 * scale)


def test_strength_half_halves_the_offsets(scene):
    obj, _, _ = bound(scene, "suzanne")
    offsets = hsb.deform_object(obj, scene.anchor, GRASP).copy()
    rest = rest_positions(obj)
    hsb.set_strength(obj, 0.5)
    assert hsb.get_strength(obj) == pytest.approx(0.5)
    np.testing.assert_allclose(evaluated_positions(obj), rest + 0.5 * offsets, atol=1e-6)
    hsb.set_strength(obj, 1.0)
    np.testing.assert_allclose(evaluated_positions(obj), rest + offsets, atol=1e-6)


def test_disabled_modifier_gives_the_original_positions(scene):
    obj, _, _ = bound(scene, "sphere")
    hsb.deform_object(obj, scene.anchor, GRASP)
    rest = rest_positions(obj)
    assert np.abs(evaluated_positions(obj) - rest).max() > 1e-3
    mod = hsb.find_modifier(obj)
    mod.show_viewport = False
    np.testing.assert_array_equal(evaluated_positions(obj), rest)
    mod.show_viewport = True
    assert np.abs(evaluated_positions(obj) - rest).max() > 1e-3


def test_modifiers_after_ours_still_work(scene):
    obj, _, _ = bound(scene, "sphere")
    offsets = hsb.deform_object(obj, scene.anchor, GRASP).copy()
    rest = rest_positions(obj)
    displace = obj.modifiers.new("Displace", "DISPLACE")
    displace.direction = "Z"
    displace.strength = 0.2                      # no texture: (1 - mid level) * strength
    displace.mid_level = 0.5
    array = obj.modifiers.new("Array", "ARRAY")
    array.use_relative_offset = False
    array.use_constant_offset = True
    array.constant_offset_displace = (1.0, 0.0, 0.0)
    array.count = 2
    assert obj.modifiers[0] == hsb.find_modifier(obj)
    evaluated = evaluated_positions(obj)
    n = len(rest)
    assert len(evaluated) == 2 * n
    deformed = rest + offsets + np.array([0.0, 0.0, 0.1], dtype=np.float32)
    np.testing.assert_allclose(evaluated[:n], deformed, atol=1e-5)
    np.testing.assert_allclose(evaluated[n:], deformed + [1.0, 0.0, 0.0], atol=1e-6)


# ---------------------------------------------------------------------------------------------
# The core through Blender, against values that do not come from the core: closed forms on a
# flat hand, and the surface's definition evaluated with scipy on curved ones.

# A flat 5x5 hand in the z = 0 plane of the anchor, rows along x, columns along y, 20 mm apart:
# with a 20 mm border its 7x7 grid is regular (x -60..60, y -20..100), so the surface is the
# affine map S(u, v) = (-60 + 120 u, -20 + 120 v, 0) for chord and uniform parameters alike (the
# end slopes are the end chords, and linear data is reproduced exactly).
PLANE_BORDER_MM = 20.0
PLANE_GRID = np.stack([*np.meshgrid(np.linspace(-40.0, 40.0, 5), np.linspace(0.0, 80.0, 5),
                                    indexing="ij"), np.zeros((5, 5))], axis=-1)
# Its palm centre S(1/2, 1/4) and the palm side: S_u x S_v is +z, the right hand's palm -z.
PLANE_PALM_MM = np.array([0.0, 10.0, 0.0])
PLANE_PALM_SIDE = np.array([0.0, 0.0, -1.0])
# uv in [0, 1] is stored as float32 after the exact hit: half an ulp is 3e-8 (measured 3e-8 on
# bpy 4.2.23; 1.7e-7 on 5.3.1, whose object and Empty matrices round the bind-time inputs more).
UV_ATOL = 3e-7
# The border ramp of the uniform parameters has slope 6, so weights inherit 6x the uv error.
WEIGHT_ATOL = 6 * UV_ATOL
# float32 rounding of a single value: distances are stored as float32 (measured 6e-8 relative).
F32_RTOL = 3e-7
# float32 positions and offsets of a mesh: 4 ulps of its extent (measured 1e-8 m for a 0.09 m
# plane and 1.5e-8 m for a 0.13 m Suzanne, against 4.3e-8 and 6.3e-8).
F32_ULPS = 4 * float(np.finfo(np.float32).eps)


def plane_surface_uv(points_mm) -> np.ndarray:
    """(u, v) of points of the z = 0 plane on the flat hand's affine surface."""
    points_mm = np.asarray(points_mm, dtype=np.float64)
    return np.column_stack([(points_mm[:, 0] + 60.0) / 120.0, (points_mm[:, 1] + 20.0) / 120.0])


def plane_weight(uv) -> np.ndarray:
    """The paper's linear border ramp for the uniform parameters i / 6."""
    ramp = np.minimum(1.0, np.minimum(uv * 6.0, (1.0 - uv) * 6.0))
    return ramp[:, 0] * ramp[:, 1]


def add_plane_mesh(anchor, centre_mm, size_m=0.09, tilt=0.25):
    """A 13 x 13 grid mesh around centre_mm (hand mm), turned with the anchor and tilted a
    little, so that its vertices lie at different heights over the hand."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=12, y_subdivisions=12, size=size_m,
                                    location=hand_to_world(anchor, np.asarray(centre_mm)))
    obj = bpy.context.active_object
    obj.rotation_euler = tuple(anchor.rotation_euler)
    obj.rotation_euler.x += tilt
    bpy.context.view_layer.update()
    return obj


def hand_mm_of(obj, anchor) -> np.ndarray:
    """The mesh's rest vertices in the anchor's millimetres."""
    m = np.linalg.inv(np.array(anchor.matrix_world)) @ np.array(obj.matrix_world)
    return rest_positions(obj).astype(np.float64) @ m[:3, :3].T + m[:3, 3]


def local_from_hand(obj, anchor) -> tuple[np.ndarray, float]:
    """The hand-mm-to-local linear map and its (uniform) scale."""
    linear = local_matrix(obj, anchor)[:3, :3]
    scale = float(np.cbrt(np.linalg.det(linear)))
    np.testing.assert_allclose(linear.T @ linear, scale ** 2 * np.eye(3), atol=1e-12)
    return linear, scale


PLANE_CASES = {
    # mode, d_c, where the mesh sits (hand mm): on the palm side, partly beyond the hand's edge.
    "central in front": ("central", 250.0, (25.0, 40.0, -40.0)),
    "central behind": ("central", -120.0, (45.0, 40.0, -40.0)),
    "parallel": ("parallel", 250.0, (25.0, 40.0, -40.0)),
}


@pytest.mark.parametrize("case", PLANE_CASES)
def test_flat_hand_and_plane_mesh_closed_form(scene, case):
    mode, d_c, centre_mm = PLANE_CASES[case]
    anchor = scene.anchor
    np.testing.assert_array_equal(                       # the regular 7x7 grid assumed above
        hs.extend_grid(PLANE_GRID, PLANE_BORDER_MM)[:, :, :2],
        np.stack(np.meshgrid(np.linspace(-60.0, 60.0, 7), np.linspace(-20.0, 100.0, 7),
                             indexing="ij"), axis=-1))
    obj = add_plane_mesh(anchor, centre_mm)
    settings = hsb.BindSettings(mode=mode, center_distance_mm=d_c, border_mm=PLANE_BORDER_MM)
    binding = hsb.bind_object(obj, anchor, PLANE_GRID, settings, palm_sign=MODEL.palm_sign)
    vertices = hand_mm_of(obj, anchor)
    linear, scale = local_from_hand(obj, anchor)
    rest = rest_positions(obj)
    tol = F32_ULPS * np.linalg.norm(rest.max(0) - rest.min(0))

    # Where each ray meets the plane z = 0, and the signed distance d of V = S + d [P_c - S]_I.
    if mode == "central":
        center = PLANE_PALM_MM + d_c * PLANE_PALM_SIDE
        # (the centre Empty holds it in float32: 1.5e-5 mm at 250 mm)
        np.testing.assert_allclose(center_local(obj, anchor),
                                   local_matrix(obj, anchor)[:3, :3] @ center
                                   + local_matrix(obj, anchor)[:3, 3], rtol=0, atol=1e-7)
        t = center[2] / (center[2] - vertices[:, 2])
        hits = center + t[:, None] * (vertices - center)
        towards = (center - hits) / np.linalg.norm(center - hits, axis=1, keepdims=True)
    else:
        hits = vertices * [1.0, 1.0, 0.0]
        towards = np.broadcast_to(PLANE_PALM_SIDE, hits.shape)
    distance_mm = np.einsum("ij,ij->i", vertices - hits, towards)
    uv = plane_surface_uv(hits)
    inside = np.all((uv > 1e-6) & (uv < 1.0 - 1e-6), axis=1)
    edge = np.any(np.abs(uv - np.round(uv)) < 1e-6, axis=1)     # none here: nothing ambiguous
    assert not edge.any() and inside.any() and (~inside).any()
    assert np.sign(distance_mm).tolist() == [-1.0 if d_c < 0 else 1.0] * len(vertices)

    assert np.array_equal(binding.mapped, inside)
    np.testing.assert_allclose(binding.uv[inside], uv[inside], rtol=0, atol=UV_ATOL)
    # (measured 6e-8 relative on bpy 4.2.23, 1.8e-6 on 5.3.1: see UV_ATOL)
    np.testing.assert_allclose(binding.distance[inside], scale * distance_mm[inside],
                               rtol=10 * F32_RTOL, atol=0)
    np.testing.assert_allclose(binding.weight[inside], plane_weight(uv[inside]),
                               rtol=0, atol=WEIGHT_ATOL)
    assert (binding.weight[inside] < 1.0).any() and (binding.weight[inside] == 1.0).any()

    # The bind pose gives every vertex back (float32 offsets of metre-scale coordinates).
    offsets = hsb.deform_object(obj, anchor, PLANE_GRID).copy()
    assert np.abs(offsets).max() <= tol

    # A hand translated by T, with P_c translated with it in the central mode: the mapped mesh
    # translates by weight x T, the rest stays.
    shift = np.array([7.0, -5.0, 12.0])
    center_world = None
    if mode == "central":
        center_world = hand_to_world(anchor, center + shift)
    offsets = hsb.deform_object(obj, anchor, PLANE_GRID + shift, center_world=center_world)
    expected = np.where(inside[:, None], plane_weight(uv)[:, None] * (linear @ shift), 0.0)
    assert np.abs(expected).max() > 0.01 * scale
    np.testing.assert_allclose(offsets, expected, rtol=0, atol=tol)
    np.testing.assert_allclose(evaluated_positions(obj), rest + expected, rtol=0, atol=tol)


def scipy_surface(grid7, u, v):
    """The hand surface from its definition (§3.2), in scipy: a bicubic B-spline on the knots
    (0, 0, 0, 0, u_1..u_5, 1, 1, 1, 1) interpolating the grid at (u_i, v_j), whose end slopes
    are the end chords. Returns a function (n, 2) uv -> (n, 3) points."""
    from scipy.interpolate import NdBSpline, make_interp_spline

    def control(x, y):
        first = (y[1] - y[0]) / (x[1] - x[0])
        last = (y[-1] - y[-2]) / (x[-1] - x[-2])
        return make_interp_spline(x, y, k=3, bc_type=([(1, first)], [(1, last)])).c

    rows = np.stack([control(v, grid7[i]) for i in range(7)])            # (7, 9, 3)
    net = np.stack([control(u, rows[:, n]) for n in range(9)], axis=1)   # (9, 9, 3)
    knots = [np.r_[[0.0] * 4, p[1:-1], [1.0] * 4] for p in (u, v)]
    return NdBSpline(tuple(knots), net, 3)


@pytest.mark.parametrize("mode", ["central", "parallel"])
def test_bind_and_deform_satisfy_the_surface_definition(scene, mode):
    """Each mapped vertex of a curved hand's binding lies on its ray: V = S(u, v) + d [P_c - S]_I
    (the parallel mode: P_c at infinity on the palm side), with S evaluated by scipy from the
    grid; the deformed mesh is equation (7) with S' of the new pose, also by scipy."""
    settings = hsb.BindSettings(mode=mode)
    obj, _, binding = bound(scene, "suzanne", settings)
    anchor = scene.anchor
    rest = rest_positions(obj).astype(np.float64)
    mapped = binding.mapped
    assert mapped.mean() > 0.5
    grid7 = local_grid7(obj, anchor, FLAT, settings.border_mm)
    u, v = hs.chord_parameters(grid7)
    surface = scipy_surface(grid7, u, v)
    uv = binding.uv.astype(np.float64)[mapped]
    points = surface(uv)
    if mode == "central":
        center = center_local(obj, anchor)
        towards = center - points
        towards /= np.linalg.norm(towards, axis=1, keepdims=True)
    else:
        # P_c at infinity on the palm side: palm_sign x the normal S_u x S_v at the palm centre
        # (u_3, (v_1 + v_2) / 2).
        palm = np.array([[u[3], 0.5 * (v[1] + v[2])]])
        normal = np.cross(surface(palm, nu=(1, 0))[0], surface(palm, nu=(0, 1))[0])
        towards = MODEL.palm_sign * normal / np.linalg.norm(normal)
        towards = np.broadcast_to(towards, points.shape)
    size = np.linalg.norm(rest.max(0) - rest.min(0))
    distance = binding.distance.astype(np.float64)[mapped]
    rebuilt = points + distance[:, None] * towards
    np.testing.assert_allclose(rebuilt, rest[mapped], rtol=0, atol=F32_ULPS * size)

    posed = scipy_surface(local_grid7(obj, anchor, GRASP, settings.border_mm), u, v)(uv)
    if mode == "central":
        towards = center - posed
        towards /= np.linalg.norm(towards, axis=1, keepdims=True)
    weight = binding.weight.astype(np.float64)[mapped, None]
    expected = np.zeros_like(rest)
    expected[mapped] = weight * (posed + distance[:, None] * towards - rest[mapped])
    offsets = hsb.deform_object(obj, anchor, GRASP)
    assert np.abs(expected).max() > 0.05 * size              # the grasp really moves it
    # The kernel runs in float32 on coordinates of up to ~0.3 (ulp 3e-8), a few operations
    # deep: 1e-6 of the mesh's size (measured 1.7e-8 m against 1.3e-7).
    np.testing.assert_allclose(offsets, expected, rtol=0, atol=1e-6 * size)
    assert np.all(offsets[~mapped] == 0.0)


# ---------------------------------------------------------------------------------------------
# Persistence and mismatches


def test_save_and_reload_keeps_binding_and_result(scene, tmp_path):
    obj, _, _ = bound(scene, "suzanne")
    hsb.set_strength(obj, 0.7)
    before = hsb.load_binding(obj).to_arrays()
    offsets = hsb.deform_object(obj, scene.anchor, GRASP).copy()
    evaluated = evaluated_positions(obj)
    info = hsb.binding_info(obj)
    path = tmp_path / "bound.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))

    bpy.ops.wm.read_factory_settings(use_empty=True)
    hsb.clear_cache()
    assert "Suzanne" not in bpy.data.objects
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects["Suzanne"]
    anchor = bpy.data.objects[info["anchor"]]
    assert hsb.is_bound(obj) and hsb.binding_info(obj) == info
    after = hsb.load_binding(obj).to_arrays()
    assert before.keys() == after.keys()
    for key in before:
        assert np.array_equal(before[key], after[key]), key
    assert hsb.get_strength(obj) == pytest.approx(0.7)
    np.testing.assert_array_equal(evaluated_positions(obj), evaluated)   # offsets were saved
    hsb.clear_cache()
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, GRASP), offsets)
    np.testing.assert_array_equal(evaluated_positions(obj), evaluated)


def fresh_offsets(obj, anchor, grid5) -> np.ndarray:
    """deform_object's offsets from a rest shape read from the mesh now."""
    hsb.clear_cache()
    return hsb.deform_object(obj, anchor, grid5).copy()


def move_vertices(obj, delta) -> None:
    """What a script does: new positions, then tags the mesh (Blender 5.x tags it on foreach_set
    already; 4.2 does not, and without the tag not even the modifier stack sees the change)."""
    positions = rest_positions(obj) + np.asarray(delta, dtype=np.float32)
    obj.data.vertices.foreach_set("co", positions.reshape(-1))
    obj.data.update()


def test_cached_rest_shape_follows_edits_of_the_mesh(scene):
    obj, _, _ = bound(scene, "sphere")
    anchor = scene.anchor
    before = hsb.deform_object(obj, anchor, GRASP).copy()
    evaluated_positions(obj)                           # a depsgraph update with our own tag
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, GRASP), before)

    # A script moves the vertices; a depsgraph update follows.
    evaluated_positions(obj)
    move_vertices(obj, (0.0, 0.0, 0.01))
    evaluated_positions(obj)
    edited = hsb.deform_object(obj, anchor, GRASP).copy()
    assert np.abs(edited - before).max() > 1e-3
    np.testing.assert_array_equal(edited, fresh_offsets(obj, anchor, GRASP))

    # Edit mode: the depsgraph updates while the mesh is edited, as the viewport makes it do.
    evaluated_positions(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.transform.translate(value=(0.01, 0.0, 0.0))
    evaluated_positions(obj)
    bpy.ops.object.mode_set(mode="OBJECT")
    moved = hsb.deform_object(obj, anchor, GRASP).copy()
    assert np.abs(moved - edited).max() > 1e-3
    np.testing.assert_array_equal(moved, fresh_offsets(obj, anchor, GRASP))

    # Sculpt mode (or any other mode): the rest shape is read every frame.
    evaluated_positions(obj)
    bpy.ops.object.mode_set(mode="SCULPT")
    move_vertices(obj, (0.0, 0.01, 0.0))
    sculpted = hsb.deform_object(obj, anchor, GRASP).copy()
    bpy.ops.object.mode_set(mode="OBJECT")
    assert np.abs(sculpted - moved).max() > 1e-3
    np.testing.assert_array_equal(sculpted, fresh_offsets(obj, anchor, GRASP))

    # A change that reaches the depsgraph in the same update as our frame is taken up within
    # REST_REFRESH_FRAMES frames.
    evaluated_positions(obj)
    hsb.deform_object(obj, anchor, GRASP)
    move_vertices(obj, (0.0, 0.0, -0.01))
    frames = [hsb.deform_object(obj, anchor, GRASP).copy()
              for _ in range(binding_module().REST_REFRESH_FRAMES + 1)
              if evaluated_positions(obj) is not None]
    np.testing.assert_array_equal(frames[-1], fresh_offsets(obj, anchor, GRASP))


def binding_module():
    import handsculpt.blender.binding as module
    return module


def test_vertex_count_change_raises_binding_mismatch(scene):
    obj, _, _ = bound(scene, "sphere")
    hsb.deform_object(obj, scene.anchor, GRASP)          # cached
    bm = bmesh.new()
    bm.from_mesh(obj.data)
    bm.verts.new((0.0, 0.0, 2.0))
    bm.to_mesh(obj.data)
    bm.free()
    with pytest.raises(hsb.BindingMismatch, match="re-bind"):
        hsb.deform_object(obj, scene.anchor, GRASP)
    with pytest.raises(hsb.BindingMismatch, match="vertices"):
        hsb.load_binding(obj)
    assert hsb.is_bound(obj)
    # Re-binding fixes it.
    hsb.bind_object(obj, scene.anchor, FLAT, hsb.BindSettings(), palm_sign=MODEL.palm_sign)
    assert hsb.deform_object(obj, scene.anchor, GRASP).shape == (len(obj.data.vertices), 3)


def test_missing_attribute_and_unbound_objects_are_reported(scene):
    obj, _, _ = bound(scene, "sphere")
    obj.data.attributes.remove(obj.data.attributes[hsb.ATTR_UV])
    hsb.clear_cache()
    with pytest.raises(hsb.BindingMismatch, match=hsb.ATTR_UV):
        hsb.deform_object(obj, scene.anchor, GRASP)
    other = add_suzanne(scene.anchor)
    assert not hsb.is_bound(other)
    with pytest.raises(hsb.NotBoundError):
        hsb.deform_object(other, scene.anchor, GRASP)


def test_unbind_leaves_the_mesh_as_it_was(scene):
    obj = add_sphere(scene.anchor)
    rest = rest_positions(obj)
    attributes = set(obj.data.attributes.keys())
    hsb.bind_object(obj, scene.anchor, FLAT, hsb.BindSettings(), palm_sign=MODEL.palm_sign)
    hsb.deform_object(obj, scene.anchor, GRASP)
    hsb.write_mapping_view(obj, True)
    hsb.unbind_object(obj)
    assert not hsb.is_bound(obj) and hsb.PROP_KEY not in obj.data
    assert set(obj.data.attributes.keys()) == attributes
    assert len(obj.modifiers) == 0 and hsb.NODE_GROUP_NAME not in bpy.data.node_groups
    np.testing.assert_array_equal(rest_positions(obj), rest)
    np.testing.assert_array_equal(evaluated_positions(obj), rest)


# ---------------------------------------------------------------------------------------------
# Mapping view, baking


def test_mapping_view_colours(scene):
    obj = add_sphere(scene.anchor)
    obj.location = hand_to_world(scene.anchor, IN_FRONT_MM + [-45.0, 40.0, 0.0])  # off the edge
    binding = hsb.bind_object(obj, scene.anchor, FLAT, hsb.BindSettings(border_mm=30.0),
                              palm_sign=MODEL.palm_sign)
    attr = hsb.write_mapping_view(obj, True)
    assert attr.name == hsb.ATTR_MAPPING and attr.data_type == "FLOAT_COLOR"
    assert attr.domain == "POINT"
    assert obj.data.color_attributes.active_color_name == hsb.ATTR_MAPPING
    srgb = np.empty(len(binding) * 4, dtype=np.float32)
    attr.data.foreach_get("color_srgb", srgb)
    srgb = srgb.reshape(-1, 4)
    uv, weight, mapped = binding.uv, binding.weight, binding.mapped
    inner = mapped & (weight >= 1.0)
    border = mapped & (weight < 1.0)
    assert inner.any() and border.any() and (~mapped).any()
    expected = (40.0 + 215.0 * np.column_stack([uv[:, 0], uv[:, 1],
                                                1.0 - 0.5 * (uv[:, 0] + uv[:, 1])])) / 255.0
    # Stored linear, read back as sRGB by Blender in float32 (measured up to 1.1e-4).
    np.testing.assert_allclose(srgb[inner, :3], expected[inner], atol=3e-4)
    np.testing.assert_allclose(srgb[border, :3], 1.0, atol=1e-4)
    np.testing.assert_allclose(srgb[~mapped, :3], 128.0 / 255.0, atol=3e-4)
    np.testing.assert_allclose(srgb[:, 3], 1.0)
    assert hsb.write_mapping_view(obj, False) is None
    assert hsb.ATTR_MAPPING not in obj.data.attributes


def test_bake_shape_key_holds_the_evaluated_positions(scene):
    obj, _, _ = bound(scene, "suzanne")
    hsb.deform_object(obj, scene.anchor, GRASP)
    hsb.set_strength(obj, 0.8)
    evaluated = evaluated_positions(obj)
    rest = rest_positions(obj)
    obj.modifiers.new("Displace", "DISPLACE").strength = 0.3       # after ours: not baked
    key = hsb.bake_shape_key(obj)
    assert key.name == "HandSculpt"
    blocks = obj.data.shape_keys.key_blocks
    assert [k.name for k in blocks] == ["Basis", "HandSculpt"]

    def key_positions(k):
        out = np.empty(len(k.data) * 3, dtype=np.float32)
        k.data.foreach_get("co", out)
        return out.reshape(-1, 3)

    np.testing.assert_array_equal(key_positions(blocks["Basis"]), rest)
    np.testing.assert_allclose(key_positions(key), evaluated, atol=1e-6)
    assert obj.modifiers["Displace"].show_viewport
    assert hsb.bake_shape_key(obj) == obj.data.shape_keys.key_blocks["HandSculpt"]
    assert len(obj.data.shape_keys.key_blocks) == 2


# ---------------------------------------------------------------------------------------------
# Sources: armature, logs


def build_rig(name_of, grid_mm, *, with_palm=True):
    """An armature whose finger chains sit at the joints of grid_mm (metres, wrist at the
    origin): chain row r has bones at columns 1..4; a hand bone at the wrist, and optionally a
    palm bone per finger between them (their common parent stays the hand bone)."""
    armature = bpy.data.armatures.new("Rig")
    rig = bpy.data.objects.new("Rig", armature)
    bpy.context.scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    hand = armature.edit_bones.new("hand.R")
    hand.head, hand.tail = (0.0, 0.0, 0.0), (0.0, 0.03, 0.0)
    joints = grid_mm / 1000.0
    for row in range(5):
        parent = hand
        if with_palm:
            palm = armature.edit_bones.new(f"palm.{row + 1:02d}.R")
            palm.head, palm.tail = (0.0, 0.0, 0.0), tuple(joints[row, 1])
            palm.parent = hand
            parent = palm
        for k in range(3):
            bone = armature.edit_bones.new(name_of(row, k))
            bone.head, bone.tail = tuple(joints[row, 1 + k]), tuple(joints[row, 2 + k])
            bone.parent = parent
            bone.use_connect = k > 0 or with_palm
            parent = bone
    bpy.ops.object.mode_set(mode="OBJECT")
    return rig


RIGIFY = ("thumb", "f_index", "f_middle", "f_ring", "f_pinky")


def test_armature_grid_from_rigify_names(scene):
    rig = build_rig(lambda row, k: f"{RIGIFY[row]}.{k + 1:02d}.R", CUP)
    rig.location = (0.3, -0.2, 1.0)              # the anchor's place: hand frame = rig frame
    rig.rotation_euler = tuple(scene.anchor.rotation_euler)
    grid = hsb.armature_grid(rig, scene.anchor)
    np.testing.assert_allclose(grid, CUP, atol=1e-2)      # float32 bone positions, in mm
    assert hsb.find_finger_chains(rig)[1] == ["f_index.01.R", "f_index.02.R", "f_index.03.R"]
    depsgraph = bpy.context.evaluated_depsgraph_get()
    np.testing.assert_allclose(hsb.armature_grid(rig, scene.anchor, depsgraph=depsgraph), grid,
                               atol=1e-6)
    # Moving the rig moves the grid with it, in anchor space.
    rig.location = (0.3, -0.1, 1.0)
    shifted = hsb.armature_grid(rig, scene.anchor)
    m = np.array(scene.anchor.matrix_world)
    np.testing.assert_allclose(shifted - grid, np.broadcast_to(
        np.linalg.solve(m[:3, :3], [0.0, 0.1, 0.0]), grid.shape), atol=1e-2)


def test_armature_grid_with_explicit_names(scene):
    names = [[f"Finger{row}_{k}" for k in range(3)] for row in range(5)]
    rig = build_rig(lambda row, k: names[row][k], GRASP, with_palm=False)
    scene.anchor.location = (0.0, 0.0, 0.0)
    scene.anchor.rotation_euler = (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="bone_names"):
        hsb.armature_grid(rig, scene.anchor)
    np.testing.assert_allclose(hsb.armature_grid(rig, scene.anchor, names), GRASP, atol=1e-2)
    with pytest.raises(ValueError, match="Nope"):
        hsb.armature_grid(rig, scene.anchor, [["Nope"] * 3] * 5)


@pytest.fixture
def replay(tmp_path):
    path = tmp_path / "take.hslog"
    with LogWriter(path, sensors=22, rate_hz=100.0) as writer:
        for i in range(201):
            t = i / 100.0
            raw = np.clip(np.round(100 + 80 * np.sin(2.0 * t + np.arange(22))), 0, 255)
            writer.write(t, raw)
    return Replay(path)


def test_log_grid_at_frame(scene, replay):
    render = scene.scene.render
    render.fps, render.fps_base = 24, 1.001
    assert hsb.log_time(scene.scene, 24) == pytest.approx(1.001)
    fps = render.fps / render.fps_base             # fps_base is stored as float32
    for frame in (0, 17, 40.5):
        t = frame / fps
        grid = hsb.log_grid_at_frame(replay, scene.scene, frame)
        assert grid.shape == (5, 5, 3)
        np.testing.assert_array_equal(grid, replay.grids_at([t])[0])
    assert not np.allclose(hsb.log_grid_at_frame(replay, scene.scene, 17),
                           replay.grids_at([17 / 24])[0])
    left = HandModel(handedness="left")
    np.testing.assert_array_equal(
        hsb.log_grid_at_frame(replay, scene.scene, 17, model=left, offset=0.25),
        replay.grids_at([0.25 + 17 / fps], model=left)[0])


# ---------------------------------------------------------------------------------------------
# The earlier method (paper §2), selectable with BindSettings.method


def earlier_reference(obj, anchor, settings, bind_grid, pose_grid):
    """(EarlierBinding, offsets) computed independently in obj's local space."""
    rest = rest_positions(obj)
    binding = hs.bind_earlier(rest, local_grid7(obj, anchor, bind_grid, settings.border_mm))
    positions = hs.deform_earlier(binding, rest,
                                  local_grid7(obj, anchor, pose_grid, settings.border_mm),
                                  alpha=settings.alpha)
    return binding, np.asarray(positions) - rest


def test_earlier_settings_defaults_and_validation():
    assert hsb.BindSettings().method == "ray" and hsb.BindSettings().alpha == 0.5
    settings = hsb.BindSettings(method="earlier", alpha=0.25)
    assert hsb.BindSettings.from_dict(settings.to_dict()) == settings
    old = {k: v for k, v in settings.to_dict().items() if k not in ("method", "alpha")}
    assert hsb.BindSettings.from_dict(old) == hsb.BindSettings()
    for bad in ({"method": "bezier"}, {"alpha": -0.1}, {"alpha": 1.5},
                {"alpha": float("nan")}):
        with pytest.raises(ValueError):
            hsb.BindSettings(**bad)


def test_earlier_method_bind_and_deform_match_core(scene):
    settings = hsb.BindSettings(method="earlier")
    obj, _, binding = bound(scene, "sphere", settings)
    assert isinstance(binding, hs.EarlierBinding)
    assert binding.mapped_count > 0.5 * len(binding)
    expected_binding, expected = earlier_reference(obj, scene.anchor, settings, FLAT, GRASP)
    assert np.array_equal(binding.mapped, expected_binding.mapped)
    np.testing.assert_allclose(binding.uv, expected_binding.uv, atol=1e-5)
    np.testing.assert_allclose(binding.distance, expected_binding.distance, atol=1e-4)
    loaded = hsb.load_binding(obj)
    assert isinstance(loaded, hs.EarlierBinding)
    for key, value in binding.to_arrays().items():
        assert np.array_equal(value, loaded.to_arrays()[key]), key
    info = hsb.binding_info(obj)
    assert info["method"] == "earlier" and info["settings"]["method"] == "earlier"
    np.testing.assert_array_equal(evaluated_positions(obj), rest_positions(obj))  # zero offsets

    offsets = hsb.deform_object(obj, scene.anchor, GRASP)
    assert offsets.dtype == np.float32 and offsets.shape == expected.shape
    scale = np.abs(expected).max()
    assert scale > 0.005                      # the grasp really moves the object
    np.testing.assert_allclose(offsets, expected, atol=1e-4 * scale)
    np.testing.assert_allclose(evaluated_positions(obj), rest_positions(obj) + expected,
                               atol=1e-4 * scale)
    assert np.all(offsets[~binding.mapped] == 0.0)
    # The ray method gives a different result on the same object and pose.
    ray_obj, ray_settings, _ = bound(scene, "sphere")
    ray_offsets = hsb.deform_object(ray_obj, scene.anchor, GRASP)
    assert np.abs(ray_offsets - offsets).max() > 1e-3 * scale
    # The projection centre is irrelevant to the earlier method.
    moved = hsb.deform_object(obj, scene.anchor, GRASP, center_world=(5.0, -3.0, 2.0)).copy()
    np.testing.assert_array_equal(moved, offsets)


def test_earlier_method_alpha_is_honoured(scene):
    results = {}
    for alpha in (0.0, 1.0):
        settings = hsb.BindSettings(method="earlier", alpha=alpha)
        obj, _, _ = bound(scene, "sphere", settings)
        offsets = hsb.deform_object(obj, scene.anchor, GRASP).copy()
        _, expected = earlier_reference(obj, scene.anchor, settings, FLAT, GRASP)
        scale = np.abs(expected).max()
        np.testing.assert_allclose(offsets, expected, atol=1e-4 * scale)
        results[alpha] = offsets
    assert np.abs(results[0.0] - results[1.0]).max() > 1e-3 * np.abs(results[0.0]).max()


def test_earlier_method_save_and_reload(scene, tmp_path):
    settings = hsb.BindSettings(method="earlier", alpha=0.3)
    obj, _, _ = bound(scene, "suzanne", settings)
    before = hsb.load_binding(obj).to_arrays()
    offsets = hsb.deform_object(obj, scene.anchor, GRASP).copy()
    evaluated = evaluated_positions(obj)
    info = hsb.binding_info(obj)
    path = tmp_path / "earlier.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))

    bpy.ops.wm.read_factory_settings(use_empty=True)
    hsb.clear_cache()
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects["Suzanne"]
    anchor = bpy.data.objects[info["anchor"]]
    assert hsb.binding_info(obj) == info
    stored = hsb.BindSettings.from_dict(hsb.binding_info(obj)["settings"])
    assert stored.method == "earlier" and stored.alpha == pytest.approx(0.3)
    after = hsb.load_binding(obj)
    assert isinstance(after, hs.EarlierBinding)
    for key in before:
        assert np.array_equal(before[key], after.to_arrays()[key]), key
    np.testing.assert_array_equal(evaluated_positions(obj), evaluated)
    hsb.clear_cache()
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, GRASP), offsets)


def test_earlier_method_mapping_view(scene):
    obj, _, binding = bound(scene, "sphere", hsb.BindSettings(method="earlier"))
    attr = hsb.write_mapping_view(obj, True)
    assert attr is not None and len(attr.data) == len(binding)


def test_binding_from_the_shown_shape_keeps_the_mesh_data(scene):
    # The clutch's Engage: bind again from what the modifier shows, without writing the mesh.
    obj = add_sphere(scene.anchor)
    rest = rest_positions(obj)
    settings = hsb.BindSettings(strength=0.5)
    hsb.bind_object(obj, scene.anchor, FLAT, settings, palm_sign=MODEL.palm_sign)
    hsb.deform_object(obj, scene.anchor, CUP)
    shown = evaluated_positions(obj)
    assert np.abs(shown - rest).max() > 1e-3
    hsb.bind_object(obj, scene.anchor, CUP, settings, palm_sign=MODEL.palm_sign,
                    from_shown_shape=True)
    np.testing.assert_array_equal(rest_positions(obj), rest)          # mesh data untouched
    np.testing.assert_allclose(evaluated_positions(obj), shown, atol=1e-6)  # nothing jumps
    # The hand sculpts on from the frozen shape: Strength scales only the new displacement.
    offsets = hsb.deform_object(obj, scene.anchor, GRASP).copy()
    np.testing.assert_allclose(evaluated_positions(obj), shown + 0.5 * offsets, atol=1e-6)
    # A plain bind starts from the mesh's own shape again.
    hsb.bind_object(obj, scene.anchor, FLAT, settings, palm_sign=MODEL.palm_sign)
    assert obj.data.attributes.get(hsb.ATTR_BASE) is None
    np.testing.assert_allclose(evaluated_positions(obj), rest, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# Hands: one-hand bindings name their hand; files from before hands had names are the right's

OLD_FILE = Path(__file__).parent.parent / "data" / "blender" / "one_hand_a822253"


def test_a_file_saved_before_hands_had_names_deforms_as_it_did(scene):
    bpy.ops.wm.open_mainfile(filepath=str(OLD_FILE.with_suffix(".blend")))
    hsb.clear_cache()
    expected = np.load(OLD_FILE.with_suffix(".npz"))
    obj, anchor = bpy.data.objects["Old"], bpy.data.objects["HandSculpt Anchor"]
    assert "hand" not in obj.data[hsb.PROP_KEY] and hsb.bound_hands(obj) == ("right",)
    assert hsb.HAND_KEY not in hsb.find_center(anchor, "right")
    assert hsb.find_center(anchor, "left") is None
    assert hsb.find_preview(anchor, "right") is not None
    # Its saved offsets, and the same offsets computed again, as an array and as a mapping.
    stored = np.empty(expected["offsets"].size, dtype=np.float32)
    obj.data.attributes[hsb.ATTR_OFFSET].data.foreach_get("vector", stored)
    np.testing.assert_array_equal(stored.reshape(-1, 3), expected["offsets"])
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, expected["grid"]),
                                  expected["offsets"])
    hsb.clear_cache()
    np.testing.assert_array_equal(hsb.deform_object(obj, None, {"right": expected["grid"]}),
                                  expected["offsets"])
    assert hsb.get_strength(obj) == pytest.approx(0.8)
    # Binding the left hand too keeps the old binding in its slot.
    before = hsb.load_binding(obj).to_arrays()
    hsb.bind_object(obj, anchor, HandModel(handedness="left").grid(gesture_angles("flat")),
                    hand="left", palm_sign=1.0)
    assert hsb.bound_hands(obj) == ("left", "right")
    after = hsb.load_binding(obj, "right").to_arrays()
    for key in before:
        assert np.array_equal(after[key], before[key]), key


def test_a_left_hand_alone_has_the_one_hand_layout(scene):
    left = HandModel(handedness="left")
    flat = left.grid(gesture_angles("flat"))
    obj = add_sphere(scene.anchor)
    settings = hsb.BindSettings()
    binding = hsb.bind_object(obj, scene.anchor, flat, settings, palm_sign=left.palm_sign,
                              hand="left")
    assert hsb.bound_hands(obj) == ("left",) and hsb.binding_info(obj)["hand"] == "left"
    assert {"hs_uv", "hs_distance", "hs_weight", "hs_mapped"} <= set(obj.data.attributes.keys())
    assert hsb.find_center(scene.anchor, "right") is None
    center = hsb.find_center(scene.anchor, "left")
    assert center.name == "HandSculpt Centre (left)" and center[hsb.HAND_KEY] == "left"
    assert_same_binding(binding, hsb.load_binding(obj))
    assert_same_binding(binding, hsb.load_binding(obj, "left"))
    with pytest.raises(hsb.NotBoundError, match="not bound to the right hand"):
        hsb.load_binding(obj, "right")
    grasp = left.grid(gesture_angles("grasp"))
    offsets = hsb.deform_object(obj, scene.anchor, grasp).copy()
    np.testing.assert_array_equal(hsb.deform_object(obj, scene.anchor, {"left": grasp}),
                                  offsets)
    # The right hand's grid is not this object's: the left holds its last grid.
    np.testing.assert_array_equal(hsb.deform_object(obj, scene.anchor, {"right": FLAT}), offsets)
    preview = hsb.update_preview(scene.anchor, flat, settings, hand="left")
    assert preview.name == "HandSculpt Preview (left)" and hsb.find_preview(scene.anchor) is None
    with pytest.raises(ValueError, match="hand: expected 'left' or 'right', got"):
        hsb.bind_object(obj, scene.anchor, flat, hand="both")


def test_unbind_without_a_hand_removes_every_hand(scene):
    obj, _, _ = bound(scene, "sphere")
    left = HandModel(handedness="left")
    hsb.bind_object(obj, scene.anchor, left.grid(gesture_angles("flat")),
                    palm_sign=left.palm_sign, hand="left")
    assert hsb.bound_hands(obj) == ("left", "right")
    hsb.unbind_object(obj)
    assert hsb.bound_hands(obj) == () and not hsb.is_bound(obj)
    assert not [a.name for a in obj.data.attributes if a.name.startswith("hs_")]
    assert hsb.find_modifier(obj) is None
