"""handsculpt.blender with two hands, against the real bpy module: a sphere held between a left
and a right palm facing each other (HandModel "left" and "right" placed by HandModel.place), one
object bound to both.

Oracles: the same mesh bound to one hand only (a second object), the core's one-hand and
two-hand deformations (hs.deform, TwoHandBinding) computed here in the object's local space, the
mesh's own rest positions, and logs written to disk (one two-hand log, or a left and a right
log) played back by logs.HandsReplay."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import handsculpt as hs  # noqa: E402
import handsculpt.blender as hsb  # noqa: E402
from handsculpt.hand import HandModel, gesture_angles  # noqa: E402
from handsculpt.logs import HandsReplay, LogWriter  # noqa: E402
from handsculpt.quality import border_jump  # noqa: E402
from handsculpt.two_hands import HANDS, RULES, TwoHandBinding  # noqa: E402
from bpy_mesh import evaluated_positions, rest_positions  # noqa: E402

MODELS = {"left": HandModel(handedness="left"), "right": HandModel()}
# The wrist sensors' orientations (w, x, y, z): the left hand turned half a turn about y, so
# that the two palms face each other along z, fingers both along +y.
ORIENTATION = {"left": (0.0, 0.0, 1.0, 0.0), "right": (1.0, 0.0, 0.0, 0.0)}
GESTURE = "cup"
BORDER_MM = 15.0
D_C_MM = 400.0           # each P_c this far in front of its palm, beyond the sphere and the other
PALM_GAP_MM = 140.8      # between the palm centres (as the core's two-hand test)
RADIUS_MM = 40.0
SETTINGS = hsb.BindSettings(border_mm=BORDER_MM, center_distance_mm=D_C_MM)
SQUEEZE_MM = 15.0        # each palm towards the other
# float32 positions and offsets of a mesh: 4 ulps of its extent (the one-hand rest test's).
F32_ULPS = 4 * float(np.finfo(np.float32).eps)


def wrist_pose(hand: str, shift_mm=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, tuple]:
    """(position mm, orientation) of `hand`'s wrist sensor: its palm centre on the z axis at
    -+PALM_GAP_MM / 2 (right below, left above), moved by shift_mm."""
    model = MODELS[hand]
    angles = gesture_angles(GESTURE)
    at_origin = model.grid(angles, np.zeros(3), ORIENTATION[hand], units="mm")
    centre, _ = hsb.palm_frame(at_origin, SETTINGS, model.palm_sign)
    target = np.array([0.0, 0.0, PALM_GAP_MM / 2 * (1.0 if hand == "left" else -1.0)])
    return target - centre + np.asarray(shift_mm, dtype=np.float64), ORIENTATION[hand]


def hand_grid(hand: str, shift_mm=(0.0, 0.0, 0.0)) -> np.ndarray:
    """`hand`'s (5, 5, 3) grid in the anchor's mm, placed through HandModel.place."""
    position, orientation = wrist_pose(hand, shift_mm)
    return MODELS[hand].grid(gesture_angles(GESTURE), position, orientation, units="mm")


def palm_normal(hand: str) -> np.ndarray:
    return hsb.palm_frame(hand_grid(hand), SETTINGS, MODELS[hand].palm_sign)[1]


BIND = {hand: hand_grid(hand) for hand in HANDS}
SQUEEZED = {hand: hand_grid(hand, SQUEEZE_MM * palm_normal(hand)) for hand in HANDS}


def sphere_mm(rings: int = 16, segments: int = 32) -> tuple[np.ndarray, list]:
    """A UV sphere of RADIUS_MM at the origin (between the palms), poles along y (the fingers'
    direction), in the anchor's mm; (vertices, quads and triangles)."""
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    body = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    vertices = np.vstack([[0.0, 1.0, 0.0], body, [0.0, -1.0, 0.0]]) * RADIUS_MM
    ring = lambda r, s: 1 + r * segments + s % segments  # noqa: E731
    faces = []
    for s in range(segments):
        faces.append((0, ring(0, s + 1), ring(0, s)))
        faces.append((len(vertices) - 1, ring(rings - 2, s), ring(rings - 2, s + 1)))
        faces += [(ring(r, s), ring(r, s + 1), ring(r + 1, s + 1), ring(r + 1, s))
                  for r in range(rings - 2)]
    return vertices, faces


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
    for hand in HANDS:
        hsb.place_center(anchor, BIND[hand], SETTINGS, MODELS[hand].palm_sign, hand=hand)
    yield SimpleNamespace(anchor=anchor)
    hsb.clear_cache()


def add_sphere(anchor, name: str = "Held"):
    """The sphere as a mesh object with a transform of its own (turned and scaled against the
    anchor), its vertices where sphere_mm puts them in the anchor's space."""
    vertices_mm, faces = sphere_mm()
    mesh = bpy.data.meshes.new(name)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = (0.31, -0.18, 1.02)
    obj.rotation_euler = (0.5, 0.1, -0.3)
    obj.scale = (1.3, 1.3, 1.3)
    bpy.context.view_layer.update()
    to_local = np.linalg.inv(np.array(obj.matrix_world)) @ np.array(anchor.matrix_world)
    local = vertices_mm @ to_local[:3, :3].T + to_local[:3, 3]
    mesh.from_pydata(local.tolist(), [], faces)
    mesh.update()
    return obj


def twin(obj, name: str):
    """A copy of the unbound obj (its own mesh data, the same transform)."""
    copy = obj.copy()
    copy.data = obj.data.copy()
    copy.name = name
    bpy.context.scene.collection.objects.link(copy)
    return copy


def bind_hands(obj, anchor, hands=HANDS, grids=BIND, **kwargs):
    return {hand: hsb.bind_object(obj, anchor, grids[hand], SETTINGS,
                                  palm_sign=MODELS[hand].palm_sign, hand=hand, **kwargs)
            for hand in hands}


def triangles(obj) -> np.ndarray:
    mesh = obj.data
    mesh.calc_loop_triangles()
    out = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", out)
    return out.reshape(-1, 3)


def hand_mm(obj, anchor, local) -> np.ndarray:
    """Local positions of obj in the anchor's mm."""
    bpy.context.view_layer.update()
    m = np.linalg.inv(np.array(anchor.matrix_world)) @ np.array(obj.matrix_world)
    return np.asarray(local, dtype=np.float64) @ m[:3, :3].T + m[:3, 3]


def tolerance(obj) -> float:
    rest = rest_positions(obj)
    return F32_ULPS * float(np.linalg.norm(rest.max(0) - rest.min(0)))


def weights(obj) -> dict[str, np.ndarray]:
    """The blend weights of obj's stored bindings and rule, from the core."""
    pair = TwoHandBinding({h: hsb.load_binding(obj, h) for h in hsb.bound_hands(obj)},
                          hsb.binding_info(obj).get("rule", "distance"))
    return pair.weights


def width_between_palms(points_mm, rest_mm, near_mm: float = 10.0) -> float:
    """The span along z (the line joining the palm centres) of the vertices whose rest position
    lies within near_mm of that line, at their positions points_mm."""
    near = np.linalg.norm(rest_mm[:, :2], axis=1) < near_mm
    assert near.sum() >= 2
    return float(np.ptp(points_mm[near, 2]))


# ---------------------------------------------------------------------------------------------
# The layout and its storage


def test_the_palms_face_each_other_with_the_sphere_between():
    normals = {hand: palm_normal(hand) for hand in HANDS}
    assert float(normals["left"] @ normals["right"]) < -0.99
    for hand in HANDS:
        centre, normal = hsb.palm_frame(BIND[hand], SETTINGS, MODELS[hand].palm_sign)
        assert abs(abs(centre[2]) - PALM_GAP_MM / 2) < 1e-9
        assert float(normal @ -centre) > 0        # facing the sphere at the origin


def test_both_hands_bind_one_object_each_with_its_own_centre(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    assert hsb.bound_hands(obj) == ()
    bound = bind_hands(obj, anchor, hands=("right", "left"))
    assert hsb.bound_hands(obj) == ("left", "right")
    centers = {hand: hsb.find_center(anchor, hand) for hand in HANDS}
    assert centers["left"] != centers["right"]
    for hand, center in centers.items():
        assert center.parent == anchor and center[hsb.HAND_KEY] == hand
        assert center.get(hsb.ROLE_KEY) == "center"
    assert centers["right"].name == "HandSculpt Centre"
    assert centers["left"].name == "HandSculpt Centre (left)"
    # The first bound hand keeps today's layout; the second its suffixed attributes and group.
    info = hsb.binding_info(obj)
    assert info["hand"] == "right" and info["second"]["hand"] == "left"
    for name in ("hs_uv", "hs_distance", "hs_weight", "hs_mapped"):
        assert name in obj.data.attributes and f"{name}_left" in obj.data.attributes
    assert [m.name for m in obj.modifiers] == [hsb.MODIFIER_NAME]
    # Each stored binding is the one the core makes of that hand alone, in local space.
    for hand in HANDS:
        loaded = hsb.load_binding(obj, hand)
        assert np.array_equal(loaded.uv, bound[hand].uv)
        assert np.array_equal(loaded.weight, bound[hand].weight)
        assert hsb.binding_info(obj, hand)["settings"] == SETTINGS.to_dict()
        assert loaded.mapped_count > 0.5 * len(loaded)
    with pytest.raises(ValueError, match="both hands"):
        hsb.load_binding(obj)
    with pytest.raises(ValueError, match="hand: expected 'left' or 'right', got"):
        hsb.load_binding(obj, "middle")


def test_binding_the_same_hand_again_replaces_only_its_own(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bind_hands(obj, anchor)
    before = hsb.binding_info(obj, "left")
    hsb.bind_object(obj, anchor, BIND["right"], SETTINGS, MODELS["right"].palm_sign,
                    hand="right")
    assert hsb.bound_hands(obj) == ("left", "right")
    after = hsb.binding_info(obj, "left")
    assert after.keys() == before.keys()
    for key in before:                                  # the very same binding, id and all
        assert np.array_equal(np.asarray(after[key]), np.asarray(before[key])), key


def untag_as_today(obj, anchor) -> None:
    """What a file saved before hands had names holds: the same layout without hand names."""
    del obj.data[hsb.PROP_KEY]["hand"]
    for role in (hsb.find_center(anchor), hsb.find_preview(anchor)):
        if role is not None and hsb.HAND_KEY in role:
            del role[hsb.HAND_KEY]


def test_an_untagged_binding_is_the_right_hands_and_deforms_as_before(scene):
    anchor = scene.anchor
    bpy.data.objects.remove(hsb.find_center(anchor, "left"))      # a one-hand scene of today
    obj = add_sphere(anchor)
    hsb.bind_object(obj, anchor, BIND["right"], SETTINGS, MODELS["right"].palm_sign)
    hsb.update_preview(anchor, BIND["right"], SETTINGS)
    expected = hsb.deform_object(obj, anchor, SQUEEZED["right"]).copy()
    untag_as_today(obj, anchor)
    hsb.clear_cache()
    assert hsb.bound_hands(obj) == ("right",)
    assert hsb.find_center(anchor, "right") is not None and hsb.find_center(anchor, "left") is None
    assert hsb.find_preview(anchor, "right") is not None
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, SQUEEZED["right"]), expected)
    np.testing.assert_array_equal(
        hsb.deform_object(obj, anchor, {"right": SQUEEZED["right"]}), expected)
    # A left hand's grid is not this object's: it holds its last grid.
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, {"left": BIND["left"]}),
                                  expected)
    # A binding that names its hand is that hand's.
    obj.data[hsb.PROP_KEY]["hand"] = "left"
    assert hsb.bound_hands(obj) == ("left",)


# ---------------------------------------------------------------------------------------------
# The deformation


def test_rest_pose_is_exact_with_both_hands_bound(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bind_hands(obj, anchor)
    rest = rest_positions(obj)
    np.testing.assert_array_equal(evaluated_positions(obj), rest)        # zero offsets at bind
    offsets = hsb.deform_object(obj, anchor, BIND)
    assert np.abs(offsets).max() <= tolerance(obj)
    np.testing.assert_allclose(evaluated_positions(obj), rest, rtol=0, atol=tolerance(obj))
    gamma = weights(obj)
    both = (gamma["left"] > 0) & (gamma["right"] > 0)
    assert both.mean() > 0.5                       # most vertices are held by both hands


def sphere_with_one_hand_twins(anchor):
    """A sphere bound to both hands, and {hand: a copy of it bound to that hand only}."""
    obj = add_sphere(anchor)
    alone = {hand: twin(obj, f"Only {hand}") for hand in HANDS}
    bind_hands(obj, anchor)
    for hand, other in alone.items():
        bind_hands(other, anchor, hands=(hand,))
    return obj, alone


def test_a_vertex_only_one_hand_maps_follows_it_exactly(scene):
    anchor = scene.anchor
    obj, alone = sphere_with_one_hand_twins(anchor)
    moved = {"left": hand_grid("left", (4.0, -6.0, -9.0)),
             "right": hand_grid("right", (-3.0, 5.0, 7.0))}
    both = hsb.deform_object(obj, anchor, moved).copy()
    gamma = weights(obj)
    for hand, other_hand in (("left", "right"), ("right", "left")):
        single = hsb.deform_object(alone[hand], anchor, moved[hand])
        only = (gamma[hand] == 1) & (gamma[other_hand] == 0)
        assert only.any()
        np.testing.assert_array_equal(both[only], single[only])
        assert np.abs(single[only]).max() > 100 * tolerance(obj)   # they really moved


@pytest.mark.parametrize("rule", RULES)
def test_the_two_hands_blend_as_the_core_does(scene, rule):
    """Against TwoHandBinding with the rule run here on bindings made by the core in the
    object's local space from the anchor's and the object's evaluated matrices."""
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bind_hands(obj, anchor, rule=rule)
    assert hsb.binding_info(obj)["rule"] == rule
    bpy.context.view_layer.update()
    to_local = np.linalg.inv(np.array(obj.matrix_world)) @ np.array(anchor.matrix_world)
    rest = rest_positions(obj)

    def local_surface(grid, params=None):
        grid7 = hs.extend_grid(grid, BORDER_MM) @ to_local[:3, :3].T + to_local[:3, 3]
        return hs.HandSurface(grid7, *(params or hs.chord_parameters(grid7)))

    surfaces, projections, bindings = {}, {}, {}
    for hand in HANDS:
        centre = np.array(hsb.find_center(anchor, hand).matrix_world.translation)
        centre = np.linalg.inv(np.array(obj.matrix_world)) @ np.r_[centre, 1.0]
        projections[hand] = hs.CentralProjection(centre[:3])
        bind_surface = local_surface(BIND[hand])
        bindings[hand] = hs.bind(rest, bind_surface, projections[hand])
        surfaces[hand] = local_surface(SQUEEZED[hand],
                                       (bind_surface.params_u, bind_surface.params_v))
    expected = TwoHandBinding(bindings, rule).deform(rest, surfaces, projections, offsets=True)
    offsets = hsb.deform_object(obj, anchor, SQUEEZED)
    scale = np.abs(expected).max()
    assert scale > 100 * tolerance(obj)                 # the squeeze really moves the sphere
    # The library's matrices come from the transform channels in float64, the test's from the
    # evaluated float32 matrix_world: near a hand's edge the bind inherits that rounding
    # (measured 8e-7 of the largest offset on bpy 4.2.23, 1.5e-4 on 5.3.1).
    np.testing.assert_allclose(offsets, expected, rtol=0, atol=3e-4 * scale)


def test_moving_only_the_left_hand_moves_only_what_it_maps(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bind_hands(obj, anchor)
    at_rest = hsb.deform_object(obj, anchor, BIND).copy()
    offsets = hsb.deform_object(obj, anchor, {"left": hand_grid("left", (0.0, 0.0, -15.0))})
    gamma = weights(obj)
    untouched = gamma["left"] == 0
    assert untouched.any() and (gamma["right"][untouched] > 0).any()
    # Where the left hand has no say, nothing changed: exactly the rest pose's offsets (the
    # right hand, holding its grid, leaves its float32 residual), exactly 0 where no hand maps.
    np.testing.assert_array_equal(offsets[untouched], at_rest[untouched])
    assert np.abs(offsets[untouched]).max() <= tolerance(obj)
    unmapped = untouched & (gamma["right"] == 0)
    assert unmapped.any() and (offsets[unmapped] == 0).all()
    moved = np.linalg.norm(offsets, axis=1) > 100 * tolerance(obj)
    assert moved.any() and (gamma["left"][moved] > 0).all()


def test_a_hand_left_out_holds_its_last_grid(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bind_hands(obj, anchor)
    squeezed = hsb.deform_object(obj, anchor, SQUEEZED).copy()
    np.testing.assert_array_equal(
        hsb.deform_object(obj, anchor, {"left": SQUEEZED["left"]}), squeezed)
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, {}), squeezed)
    hsb.reset_offsets(obj)                           # back to the bind grids
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, {}),
                                  hsb.deform_object(obj, anchor, BIND))


def test_a_squeeze_between_the_palms_narrows_the_sphere(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bind_hands(obj, anchor)
    rest_mm = hand_mm(obj, anchor, rest_positions(obj))
    before = width_between_palms(rest_mm, rest_mm)
    assert before == pytest.approx(2 * RADIUS_MM, abs=1e-3)
    hsb.deform_object(obj, anchor, SQUEEZED)
    after = width_between_palms(hand_mm(obj, anchor, evaluated_positions(obj)), rest_mm)
    # The distance rule interpolates the two pushes linearly between the palms: each pole moves
    # 15 (d_far - d_near) / (d_far + d_near) mm in, 2 x 15 x 80 / 140.8 = 17.0 mm in all for
    # poles 30.4 and 110.4 mm from the palms (measured 17.0 mm).
    assert after < before - 0.5 * 2 * SQUEEZE_MM


def test_no_seam_where_the_influence_changes(scene):
    """The largest displacement jump across edges touching the vertices both hands share
    (0 < gamma < 1) is no worse than a one-hand binding's at its border ring, for the same
    motion (each palm 12 mm towards the other), measured by handsculpt.quality.border_jump."""
    anchor = scene.anchor
    obj, alone = sphere_with_one_hand_twins(anchor)
    moved = {hand: hand_grid(hand, 12.0 * palm_normal(hand)) for hand in HANDS}
    faces = triangles(obj)
    rest = rest_positions(obj)
    two = rest + hsb.deform_object(obj, anchor, moved)
    shared = weights(obj)["left"]
    assert ((shared > 0) & (shared < 1)).any()
    jump_two = border_jump(rest, two, faces, shared)
    ring = max(border_jump(rest, rest + hsb.deform_object(alone[h], anchor, moved[h]), faces,
                           hsb.load_binding(alone[h]).weight) for h in HANDS)
    assert 0 < jump_two <= ring


def test_grids_and_centres_per_hand_are_checked_by_name(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bind_hands(obj, anchor)
    with pytest.raises(ValueError, match="bound to both hands; pass grid5_mm as a mapping"):
        hsb.deform_object(obj, anchor, BIND["left"])
    with pytest.raises(ValueError, match="grid5_mm key: expected 'left' or 'right', got"):
        hsb.deform_object(obj, anchor, {"middle": BIND["left"]})
    with pytest.raises(ValueError, match=r"grid5_mm\['left'\]: expected a \(5, 5, 3\)"):
        hsb.deform_object(obj, anchor, {"left": np.zeros((4, 5, 3)), "right": BIND["right"]})
    with pytest.raises(ValueError, match="rule: expected one of distance, border, sum"):
        hsb.bind_object(obj, anchor, BIND["left"], SETTINGS, hand="left", rule="max")
    assert "rule" not in hsb.binding_info(obj)            # the default, "distance"
    with pytest.raises(ValueError, match="center_world: expected 3 finite numbers"):
        hsb.deform_object(obj, anchor, BIND, center_world={"left": (0.0, np.nan, 0.0)})
    # A centre per hand: moving the left one changes only what the left hand moves.
    at_rest = hsb.deform_object(obj, anchor, BIND).copy()
    left_centre = np.array(hsb.find_center(anchor, "left").matrix_world.translation)
    moved = hsb.deform_object(obj, anchor, BIND,
                              center_world={"left": left_centre + (0.05, 0.0, 0.0)})
    untouched = weights(obj)["left"] == 0
    np.testing.assert_array_equal(moved[untouched], at_rest[untouched])
    assert np.abs(moved - at_rest).max() > 100 * tolerance(obj)


def test_the_earlier_method_stays_one_hand(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    earlier = hsb.BindSettings(method="earlier", border_mm=BORDER_MM)
    bind_hands(obj, anchor, hands=("left",))
    with pytest.raises(ValueError, match="earlier method binds one hand only"):
        hsb.bind_object(obj, anchor, BIND["right"], earlier, hand="right")
    other = add_sphere(anchor, "Earlier")
    hsb.bind_object(other, anchor, BIND["right"], earlier, hand="right")
    with pytest.raises(ValueError, match="its right hand is bound by the earlier method"):
        hsb.bind_object(other, anchor, BIND["left"], SETTINGS, hand="left")
    assert hsb.bound_hands(obj) == ("left",) and hsb.bound_hands(other) == ("right",)


# ---------------------------------------------------------------------------------------------
# Persistence, undo, bake


def test_save_and_reload_keep_both_bindings_and_the_result(scene, tmp_path):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bind_hands(obj, anchor, rule="border")
    hsb.set_strength(obj, 0.7)
    before = {hand: hsb.load_binding(obj, hand).to_arrays() for hand in HANDS}
    offsets = hsb.deform_object(obj, anchor, SQUEEZED).copy()
    evaluated = evaluated_positions(obj)
    info = hsb.binding_info(obj)
    path = tmp_path / "two hands.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))

    bpy.ops.wm.read_factory_settings(use_empty=True)
    hsb.clear_cache()
    assert "Held" not in bpy.data.objects
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj, anchor = bpy.data.objects["Held"], bpy.data.objects[info["anchor"]]
    assert hsb.bound_hands(obj) == HANDS and hsb.binding_info(obj) == info
    assert info["rule"] == "border"
    for hand in HANDS:
        after = hsb.load_binding(obj, hand).to_arrays()
        assert after.keys() == before[hand].keys()
        for key in after:
            assert np.array_equal(after[key], before[hand][key]), (hand, key)
        assert hsb.find_center(anchor, hand)[hsb.HAND_KEY] == hand
    np.testing.assert_array_equal(evaluated_positions(obj), evaluated)   # offsets were saved
    hsb.clear_cache()
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, SQUEEZED), offsets)
    np.testing.assert_array_equal(evaluated_positions(obj), evaluated)


def test_undo_and_redo_of_binding_the_second_hand(scene):
    """bpy in background mode pushes no undo steps by itself: the test pushes the UI's."""
    anchor = scene.anchor
    name = anchor.name
    obj = add_sphere(anchor)
    bind_hands(obj, anchor, hands=("right",))
    bpy.ops.ed.undo_push(message="Bind right")
    bind_hands(obj, anchor, hands=("left",))
    bpy.ops.ed.undo_push(message="Bind left")
    both = hsb.deform_object(obj, anchor, SQUEEZED).copy()
    bpy.ops.ed.undo()
    obj, anchor = bpy.data.objects["Held"], bpy.data.objects[name]  # new datablocks
    assert hsb.bound_hands(obj) == ("right",)
    assert "hs_uv_left" not in obj.data.attributes and "hs_uv" in obj.data.attributes
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, SQUEEZED["right"]),
                                  hsb.deform_object(obj, anchor, {"right": SQUEEZED["right"]}))
    bpy.ops.ed.redo()
    obj, anchor = bpy.data.objects["Held"], bpy.data.objects[name]  # new datablocks
    assert hsb.bound_hands(obj) == HANDS
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, SQUEEZED), both)


def test_bake_with_two_hands_holds_the_evaluated_positions(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bind_hands(obj, anchor)
    hsb.deform_object(obj, anchor, SQUEEZED)
    evaluated = evaluated_positions(obj)
    key = hsb.bake_shape_key(obj)
    assert [k.name for k in obj.data.shape_keys.key_blocks] == ["Basis", "HandSculpt"]
    assert key.value == 0.0
    out = np.empty(len(key.data) * 3, dtype=np.float32)
    key.data.foreach_get("co", out)
    np.testing.assert_allclose(out.reshape(-1, 3), evaluated, rtol=0, atol=1e-6)
    np.testing.assert_allclose(evaluated_positions(obj), evaluated, rtol=0, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# Logs on disk: one two-hand log, or a left and a right log


def write_hand_logs(tmp_path, both: bool) -> list:
    """Angles logs of the two hands (each hand's model in its header): the cupped hands at their
    bind poses at t = 0, each palm SQUEEZE_MM towards the other at t = 1, wrist poses in mm. One
    two-hand log (both) or a left and a right one; returns the paths."""
    paths = [tmp_path / "both.hslog"] if both else [tmp_path / f"{h}.hslog" for h in HANDS]
    writers = [LogWriter(paths[0], kind="angles", units="mm", rate_hz=1.0, hands=HANDS,
                         hand_headers={h: {"hand_model": MODELS[h].to_dict()} for h in HANDS})] \
        if both else [LogWriter(path, kind="angles", units="mm", rate_hz=1.0, hand=h,
                                hand_model=MODELS[h].to_dict()) for path, h in zip(paths, HANDS)]
    for t in (0.0, 1.0):
        for k, hand in enumerate(HANDS):
            position, orientation = wrist_pose(hand, t * SQUEEZE_MM * palm_normal(hand))
            writers[0 if both else k].write_angles(t, gesture_angles(GESTURE), position,
                                                   orientation, hand=hand if both else None)
    for writer in writers:
        writer.close()
    return paths


@pytest.mark.parametrize("both", [True, False], ids=["two-hand log", "left and right logs"])
def test_two_hands_from_logs_on_disk(scene, tmp_path, both):
    """Both palms pushing towards each other between t = 0 and 1, played by logs.HandsReplay:
    bound at t = 0 the sphere's rest pose is exact, at t = 1 it is squeezed, as the same grids
    given directly squeeze it."""
    anchor = scene.anchor
    paths = write_hand_logs(tmp_path, both)
    replay = HandsReplay(paths[0] if both else paths)
    assert replay.hands == HANDS
    for hand in HANDS:
        assert replay.hand_model(hand)[0].handedness == hand
    grids = replay.grids_at(np.array([0.0, 1.0]))
    for hand in HANDS:
        np.testing.assert_allclose(grids[hand][0], BIND[hand], rtol=0, atol=1e-9)
        np.testing.assert_allclose(grids[hand][1], SQUEEZED[hand], rtol=0, atol=1e-9)

    obj = add_sphere(anchor)
    direct = twin(obj, "Direct")
    bind_hands(obj, anchor, grids={hand: grids[hand][0] for hand in HANDS})
    bind_hands(direct, anchor)
    rest = rest_positions(obj)
    at_rest = hsb.deform_object(obj, anchor, {hand: grids[hand][0] for hand in HANDS})
    assert np.abs(at_rest).max() <= tolerance(obj)
    squeezed = hsb.deform_object(obj, anchor, {hand: grids[hand][1] for hand in HANDS})
    rest_mm = hand_mm(obj, anchor, rest)
    assert width_between_palms(hand_mm(obj, anchor, rest + squeezed), rest_mm) < \
        2 * RADIUS_MM - 0.5 * 2 * SQUEEZE_MM
    np.testing.assert_allclose(squeezed, hsb.deform_object(direct, anchor, SQUEEZED),
                               rtol=0, atol=tolerance(obj))


# ---------------------------------------------------------------------------------------------
# Clutch, unbind per hand, mapping view


def test_engaging_one_hand_keeps_the_shown_shape_and_rebinds_both(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bind_hands(obj, anchor)
    hsb.deform_object(obj, anchor, SQUEEZED)
    shown = evaluated_positions(obj)
    ids = {hand: hsb.binding_info(obj, hand)["binding_id"] for hand in HANDS}
    # Engage the left hand where it is now: nothing jumps, the mesh data stays as it was.
    rest = rest_positions(obj)
    hsb.bind_object(obj, anchor, SQUEEZED["left"], SETTINGS, MODELS["left"].palm_sign,
                    hand="left", from_shown_shape=True)
    np.testing.assert_array_equal(rest_positions(obj), rest)
    assert hsb.ATTR_BASE in obj.data.attributes
    np.testing.assert_allclose(evaluated_positions(obj), shown, rtol=0, atol=1e-6)
    assert all(hsb.binding_info(obj, hand)["binding_id"] != ids[hand] for hand in HANDS)
    # Both hands now start from where they are: holding still shows the same shape.
    assert np.abs(hsb.deform_object(obj, anchor, SQUEEZED)).max() <= tolerance(obj)
    np.testing.assert_allclose(evaluated_positions(obj), shown, rtol=0, atol=1e-6)
    # A plain bind starts from the mesh's own shape again, both hands where they are.
    hsb.bind_object(obj, anchor, SQUEEZED["left"], SETTINGS, MODELS["left"].palm_sign,
                    hand="left")
    assert hsb.ATTR_BASE not in obj.data.attributes
    assert np.abs(hsb.deform_object(obj, anchor, SQUEEZED)).max() <= tolerance(obj)


@pytest.mark.parametrize("first", HANDS)
def test_unbinding_one_hand_keeps_the_other(scene, first):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    (kept,) = [hand for hand in HANDS if hand != first]
    alone = twin(obj, "Alone")
    bind_hands(obj, anchor, hands=(first, kept))
    bind_hands(alone, anchor, hands=(kept,))
    binding = hsb.load_binding(obj, kept).to_arrays()
    hsb.deform_object(obj, anchor, SQUEEZED)
    hsb.unbind_object(obj, first)
    assert hsb.bound_hands(obj) == (kept,)
    assert hsb.binding_info(obj)["hand"] == kept and "second" not in hsb.binding_info(obj)
    assert not [a.name for a in obj.data.attributes if a.name.endswith(("_left", "_right"))]
    after = hsb.load_binding(obj).to_arrays()
    for key in after:
        assert np.array_equal(after[key], binding[key]), key
    # The kept hand alone, at the grid it was last given, at once and from then on.
    expected = hsb.deform_object(alone, anchor, SQUEEZED[kept]).copy()
    stored = np.empty(len(expected) * 3, dtype=np.float32)
    obj.data.attributes[hsb.ATTR_OFFSET].data.foreach_get("vector", stored)
    np.testing.assert_array_equal(stored.reshape(-1, 3), expected)
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, SQUEEZED), expected)
    hsb.unbind_object(obj, first)                       # not bound: nothing to do
    assert hsb.bound_hands(obj) == (kept,)
    # The last hand goes with everything, as a one-hand unbind does.
    hsb.unbind_object(obj, kept)
    assert not hsb.is_bound(obj) and hsb.bound_hands(obj) == ()
    assert not [a.name for a in obj.data.attributes if a.name.startswith("hs_")]
    assert len(obj.modifiers) == 0


def test_mapping_view_shows_the_hand_with_the_larger_weight(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bound = bind_hands(obj, anchor)
    attr = hsb.write_mapping_view(obj, True)
    srgb = np.empty(len(obj.data.vertices) * 4, dtype=np.float32)
    attr.data.foreach_get("color_srgb", srgb)
    srgb = srgb.reshape(-1, 4)
    gamma = weights(obj)
    picked = np.where(gamma["right"] > gamma["left"], 1, 0)
    assert (picked == 0).any() and (picked == 1).any()
    expected = np.empty((len(picked), 4), dtype=np.float32)
    for k, hand in enumerate(HANDS):
        b = bound[hand]
        expected[picked == k] = hsb.mapping_colors(b.uv, b.weight, b.mapped)[picked == k]
    # Stored linear, read back as sRGB by Blender in float32 (as the one-hand test).
    np.testing.assert_allclose(srgb, expected, rtol=0, atol=3e-4)
    # Binding again keeps the view up to date.
    hsb.bind_object(obj, anchor, SQUEEZED["left"], SETTINGS, MODELS["left"].palm_sign,
                    hand="left")
    assert obj.data.attributes.get(hsb.ATTR_MAPPING) is not None


def test_binding_one_hand_after_an_edit_binds_the_other_again(scene):
    anchor = scene.anchor
    obj = add_sphere(anchor)
    bind_hands(obj, anchor)
    obj.data.vertices.add(1)                   # an edit: a loose vertex at the origin
    obj.data.update()
    with pytest.raises(hsb.BindingMismatch, match="483 vertices but had 482"):
        hsb.deform_object(obj, anchor, SQUEEZED)
    bind_hands(obj, anchor, hands=("left",))
    assert [hsb.binding_info(obj, h)["vertex_count"] for h in HANDS] == [483, 483]
    assert np.abs(hsb.deform_object(obj, anchor, BIND)).max() <= tolerance(obj)
