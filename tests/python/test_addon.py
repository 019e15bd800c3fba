"""The Blender extension (addon/) inside the real bpy module (pinned in requirements-dev.txt).

The add-on is enabled the way a developer runs it from the source tree: addon/ linked as
"handsculpt" into a local extension repository in a temporary folder, with the handsculpt package
on sys.path. The built zips are installed into each Blender release in test_extension_zips.py.

Expected positions come from the core directly (handsculpt.bind / deform on the mesh's rest
positions, in the object's local space), never from the add-on or its library.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

# Blender reads this once, when bpy is first imported: keep installed extensions and their
# wheels out of the user's configuration.
_TMP = Path(tempfile.mkdtemp(prefix="handsculpt-addon-tests-"))
os.environ.setdefault("BLENDER_USER_EXTENSIONS", str(_TMP / "extensions"))

import bpy  # noqa: E402
import addon_utils  # noqa: E402  (on sys.path once bpy is imported)
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import handsculpt as hs  # noqa: E402
from handsculpt.hand import Calibration, HandModel, gesture_angles  # noqa: E402
from bpy_mesh import evaluated_positions, rest_positions  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
ADDON_DIR = ROOT / "addon"
MM = 0.001                     # the anchor's scale in a default metric scene: mm -> m
BORDER_MM = 20.0
D_C_MM = 250.0
# Float32 positions around 0.1 m: a few ulps after rest + (V' - rest) in the modifier.
ATOL = 2e-6


@pytest.fixture(scope="session", autouse=True)
def _cleanup_tmp():
    yield
    shutil.rmtree(_TMP, ignore_errors=True)


# --- the add-on, enabled from the source tree ----------------------------------------------------

class Addon:
    def __init__(self, name: str):
        self.name = name

    @property
    def module(self):
        return sys.modules[self.name]

    @property
    def live(self):
        return sys.modules[self.name + ".live"]

    @property
    def sculpt(self):
        return sys.modules[self.name + ".sculpt"]

    @property
    def scene_hands(self):
        return sys.modules[self.name + ".feeds.scene_hands"]

    def enable(self):
        module = addon_utils.enable(self.name, default_set=True)
        assert module is not None, f"{self.name} did not enable"
        return module

    def disable(self):
        addon_utils.disable(self.name, default_set=True)


@contextlib.contextmanager
def dev_addon(folder: str, repo_name: str):
    """The add-on from the source tree, enabled from a local extension repository `folder` (under
    this session's scratch folder: one per test module) for the duration; disabled, its live
    state stopped and the repository removed afterwards."""
    repo_dir = _TMP / folder
    repo_dir.mkdir()
    (repo_dir / "handsculpt").symlink_to(ADDON_DIR, target_is_directory=True)
    repos = bpy.context.preferences.extensions.repos
    assert bpy.ops.preferences.extension_repo_add(
        name=repo_name, type='LOCAL', use_custom_directory=True,
        custom_directory=str(repo_dir)) == {'FINISHED'}
    index = len(repos) - 1
    added = Addon(f"bl_ext.{repos[index].module}.handsculpt")
    added.enable()
    try:
        yield added
    finally:
        added.live.stop_all()
        added.disable()
        bpy.ops.preferences.extension_repo_remove(index=index, remove_files=False)


@pytest.fixture(scope="module")
def addon():
    """Enabled for this module's tests only: other modules' bpy tests see Blender without it."""
    with dev_addon("dev", "HandSculpt dev") as added:
        yield added


@pytest.fixture
def scene(addon):
    """An empty file with the add-on enabled; nothing live afterwards."""
    bpy.ops.wm.read_homefile(use_empty=True)
    yield bpy.context.scene
    addon.live.stop_all()
    assert getattr(addon.module, "__addon_enabled__", False), "the add-on got disabled"


# --- helpers -------------------------------------------------------------------------------------

def world(obj) -> np.ndarray:
    return np.array(obj.matrix_world, dtype=np.float64)


def simulated_grid(blend: float, gesture: str = "grasp") -> np.ndarray:
    """What a 22-sensor glove with the default calibration sends for the blended pose."""
    flat = gesture_angles("flat")
    angles = flat + blend * (gesture_angles(gesture) - flat)
    calibration = Calibration.default(22)
    return HandModel().grid(calibration.angles(calibration.raw(angles)))


def palm_frame_mm(grid5: np.ndarray, palm_sign: float = -1.0):
    """(palm centre, unit normal towards the palm) of the hand surface, hand mm."""
    grid7 = hs.extend_grid(grid5, BORDER_MM)
    surface = hs.HandSurface(grid7, *hs.chord_parameters(grid7))
    return np.asarray(surface.palm_center), palm_sign * np.asarray(surface.palm_normal)


def palm_center_mm(grid5: np.ndarray, palm_sign: float = -1.0, d_c: float = D_C_MM):
    """P_c: d_c in front of the palm centre along the palm-side normal (hand mm)."""
    center, normal = palm_frame_mm(grid5, palm_sign)
    return center + d_c * normal


class Oracle:
    """The core's answer for a mesh bound at grid_bind (in the object's local space)."""

    def __init__(self, obj, anchor, grid_bind, rest=None, palm_sign: float = -1.0,
                 mode: str = "central"):
        self.matrix = np.linalg.inv(world(obj)) @ world(anchor)
        self.rest = rest_positions(obj) if rest is None else rest
        grid7 = self.local(hs.extend_grid(grid_bind, BORDER_MM))
        self.surface = hs.HandSurface(grid7, *hs.chord_parameters(grid7))
        if mode == "central":
            self.center = self.local(palm_center_mm(grid_bind, palm_sign))
            self.projection = hs.CentralProjection(self.center)
        else:                                 # rays onto the palm, along its normal
            direction = self.matrix[:3, :3] @ -palm_frame_mm(grid_bind, palm_sign)[1]
            self.projection = hs.ParallelProjection(direction / np.linalg.norm(direction))
        self.binding = hs.bind(self.rest, self.surface, self.projection, refine=True,
                               ramp="linear")

    def local(self, points_mm: np.ndarray) -> np.ndarray:
        return points_mm @ self.matrix[:3, :3].T + self.matrix[:3, 3]

    def positions(self, grid_now, center_mm=None) -> np.ndarray:
        """Deformed positions; center_mm: the centre moved to there (anchor mm) since bind."""
        self.surface.refit(self.local(hs.extend_grid(grid_now, BORDER_MM)))
        projection = self.projection if center_mm is None else \
            hs.CentralProjection(self.local(np.asarray(center_mm, dtype=np.float64)))
        return hs.deform(self.binding, self.rest, self.surface, projection)


def add_sphere(location=(0.005, 0.085, 0.05), radius: float = 0.035, scale: float = 1.2):
    """A UV sphere (metres) in front of the default hand's palm, or at `location`."""
    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12, radius=radius,
                                         location=tuple(float(x) for x in location))
    obj = bpy.context.active_object
    obj.scale = (scale, scale, scale)
    bpy.context.view_layer.update()           # matrix_world for the oracles
    return obj


def add_suzanne():
    bpy.ops.mesh.primitive_monkey_add(size=0.07, location=(0.0, 0.09, 0.06),
                                      rotation=(0.3, -0.2, 0.5))
    return bpy.context.active_object


def bind_selected():
    assert bpy.ops.handsculpt.bind() == {'FINISHED'}


def moved(a, b) -> float:
    return float(np.abs(np.asarray(a) - np.asarray(b)).max())


# --- register / unregister -----------------------------------------------------------------------

def _ours(functions, addon) -> list:
    return [f for f in functions if getattr(f, "__module__", "").startswith(addon.name)]


def _leftovers(addon) -> list[str]:
    found = []
    for name in dir(bpy.app.handlers):
        handlers = getattr(bpy.app.handlers, name)
        if isinstance(handlers, list) and _ours(handlers, addon):
            found.append(f"handler {name}")
    live = sys.modules.get(addon.name + ".live")
    if live is not None and bpy.app.timers.is_registered(live.tick):
        found.append("timer")
    events = sys.modules.get(addon.name + ".events")
    if events is not None and any(events._handlers.values()):
        found.append("event handlers")
    for part in ("properties", "operators", "panel"):
        for cls in sys.modules[f"{addon.name}.{part}"].classes:
            if cls.is_registered:
                found.append(f"class {cls.__name__}")
    for name in ("HANDSCULPT_OT_bind", "HANDSCULPT_OT_load_log", "VIEW3D_PT_handsculpt"):
        if hasattr(bpy.types, name):
            found.append(f"type {name}")
    if hasattr(bpy.types.Scene, "handsculpt"):
        found.append("Scene.handsculpt")
    if any(t.name.startswith("handsculpt-") and t.is_alive() for t in threading.enumerate()):
        found.append("threads " + ", ".join(t.name for t in threading.enumerate()))
    return found


def test_register_unregister_three_times_leaves_nothing(addon, scene):
    for _ in range(3):
        # Live when disabled: a running source, its timer and threads must all go.
        scene.handsculpt.source = 'SIMULATED'
        assert bpy.ops.handsculpt.connect() == {'FINISHED'}
        assert bpy.app.timers.is_registered(addon.live.tick)
        addon.disable()
        assert _leftovers(addon) == []
        addon.enable()
        assert hasattr(bpy.types, "HANDSCULPT_OT_bind") and hasattr(bpy.types.Scene, "handsculpt")
        assert len(_ours(bpy.app.handlers.frame_change_post, addon)) == 1
        assert len(_ours(bpy.app.handlers.load_post, addon)) == 1
        scene = bpy.context.scene


def test_settings_changes_reach_the_live_loop_through_events(addon, scene):
    """properties.py publishes; live.py subscribes at register (properties imports no live)."""
    events = sys.modules[addon.name + ".events"]
    assert events._handlers[events.SETTINGS_CHANGED] == [addon.live.settings_changed]
    heard = []

    def hear(scene_, what):
        heard.append((scene_.name, what))

    events.subscribe(events.SETTINGS_CHANGED, hear)
    events.subscribe(events.SETTINGS_CHANGED, hear)       # once per handler
    try:
        scene.handsculpt.strength = 0.5
        scene.handsculpt.blend = 0.25
    finally:
        events.unsubscribe(events.SETTINGS_CHANGED, hear)
    assert heard == [(scene.name, "strength"), (scene.name, "pose")]
    scene.handsculpt.strength = 0.75
    assert len(heard) == 2
    properties = (Path(addon.module.__file__).parent / "properties.py").read_text()
    assert "import live" not in properties and "from .live" not in properties


def test_register_functions_mirror(addon, scene):
    module = addon.module
    module.unregister()
    try:
        assert _leftovers(addon) == []
    finally:
        module.register()
    assert hasattr(bpy.types, "VIEW3D_PT_handsculpt")


def test_panel_is_registered_in_the_sidebar(addon, scene):
    panel = bpy.types.VIEW3D_PT_handsculpt
    assert panel.bl_rna.identifier == "VIEW3D_PT_handsculpt"
    assert (panel.bl_space_type, panel.bl_region_type, panel.bl_category) == \
        ('VIEW_3D', 'UI', "HandSculpt")
    assert panel.poll(bpy.context)
    for child in ("VIEW3D_PT_handsculpt_source", "VIEW3D_PT_handsculpt_binding"):
        sub = getattr(bpy.types, child)
        assert sub.bl_parent_id == "VIEW3D_PT_handsculpt" and sub.bl_category == "HandSculpt"
        assert sub.poll(bpy.context)
    settings = scene.handsculpt
    settings.status_rate_hz, settings.status_frame_ms, settings.status_mapped = 99.6, 3.25, 12345
    settings.status_fallback, settings.status_unmapped = 45, 6789
    assert sys.modules[addon.name + ".panel"]._status_line(settings) == \
        "100 Hz · 3.2 ms · 12,345 mapped (12,300 exact, 45 fallback) · 6,789 unmapped"


def test_panel_names_only_real_properties_and_operators(addon, scene):
    """The panels' draw code cannot run without a window; what it names can be checked."""
    import re

    source = (ADDON_DIR / "panel.py").read_text()
    props = set(re.findall(r'\.prop\(settings, "(\w+)"', source))
    operators = set(re.findall(r'\.operator\("handsculpt\.(\w+)"', source))
    assert {"source", "blend", "center_distance_mm", "mode", "strength"} <= props
    known = set(scene.handsculpt.bl_rna.properties.keys())
    assert props <= known, props - known
    assert operators == {"bind", "unbind", "engage", "release", "bake_shape_key", "connect",
                         "disconnect", "record", "stop_recording", "load_log"}
    for name in operators:
        assert hasattr(bpy.types, f"HANDSCULPT_OT_{name}"), name


def test_operators_exist_with_poll_and_undo(addon, scene):
    undoable = {"bind", "unbind", "engage", "release", "bake_shape_key", "connect",
                "stop_recording", "load_log"}
    for name in ("bind", "unbind", "engage", "release", "bake_shape_key", "connect",
                 "disconnect", "record", "stop_recording", "load_log"):
        cls = getattr(bpy.types, f"HANDSCULPT_OT_{name}")
        assert cls.bl_idname == f"handsculpt.{name}"
        assert "poll" in cls.__dict__, f"{name} has no poll"
        assert ('UNDO' in cls.bl_options) == (name in undoable), name
    # Nothing selected, nothing bound, nothing connected: the polls say no.
    for name in ("bind", "unbind", "engage", "release", "bake_shape_key", "disconnect",
                 "record", "stop_recording"):
        assert not getattr(bpy.ops.handsculpt, name).poll(), name
    assert bpy.ops.handsculpt.connect.poll()
    # Failures reach the user through self.report (bpy raises them as RuntimeError).
    add_sphere()
    scene.handsculpt.source = 'GLOVE'
    with pytest.raises(RuntimeError, match="connect it first"):
        bpy.ops.handsculpt.bind()
    scene.handsculpt.source = 'ARMATURE'
    with pytest.raises(RuntimeError, match="choose the hand rig"):
        bpy.ops.handsculpt.connect()
    with pytest.raises(RuntimeError, match="no glove log chosen|No such file"):
        bpy.ops.handsculpt.load_log(filepath=str(_TMP / "missing.hslog"))


def test_manifest_is_a_valid_extension_manifest():
    import tomllib

    manifest = tomllib.loads((ADDON_DIR / "blender_manifest.toml").read_text())
    assert manifest["schema_version"] == "1.0.0" and manifest["id"] == "handsculpt"
    assert manifest["blender_version_min"] == "4.2.0" and manifest["type"] == "add-on"
    assert manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert set(manifest["permissions"]) == {"files", "network", "camera"}
    assert all(0 < len(r) <= 64 for r in manifest["permissions"].values())
    assert "wheels" not in manifest    # filled in by scripts/build-extension
    # The add-on refers to its own modules only relatively (it is bl_ext.<repo>.handsculpt).
    import ast

    own = {path.stem for path in ADDON_DIR.glob("*.py")} | {"addon"}
    for path in ADDON_DIR.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name.split(".")[0] for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module.split(".")[0]]
            else:
                continue
            assert not own & set(names), f"{path.name}:{node.lineno}: absolute import of {names}"


# --- bind and deform -----------------------------------------------------------------------------

@pytest.mark.parametrize("make", [add_sphere, add_suzanne], ids=["sphere", "suzanne"])
def test_bind_then_pose_matches_core_deform(addon, scene, make):
    settings = scene.handsculpt
    settings.source, settings.gesture, settings.blend = 'SIMULATED', 'grasp', 0.0
    obj = make()
    rest = rest_positions(obj)
    bind_selected()

    anchor = settings.anchor
    assert anchor is not None and np.allclose(anchor.scale, MM)
    assert settings.engaged and settings.status_mapped > 0
    oracle = Oracle(obj, anchor, simulated_grid(0.0), rest)
    centre = next(c for c in anchor.children if c.get("handsculpt_role") == "center")
    assert np.allclose(centre.location, palm_center_mm(simulated_grid(0.0)), atol=1e-4)
    assert settings.status_mapped == int(np.count_nonzero(oracle.binding.mapped))
    assert settings.status_fallback == oracle.binding.fallback_count
    assert settings.status_unmapped == len(rest) - settings.status_mapped
    # The bind pose gives every vertex back.
    assert moved(evaluated_positions(obj), rest) < ATOL

    settings.blend = 0.625                      # the slider sculpts directly
    expected = oracle.positions(simulated_grid(0.625))
    got = evaluated_positions(obj)
    assert moved(expected, rest) > 0.002      # a real deformation, millimetres
    np.testing.assert_allclose(got, expected, atol=ATOL)
    np.testing.assert_array_equal(rest_positions(obj), rest)   # the mesh data is untouched

    obj.modifiers["HandSculpt"].show_viewport = False
    np.testing.assert_array_equal(evaluated_positions(obj), rest)


def find_centre(anchor):
    return next(c for c in anchor.children if c.get("handsculpt_role") == "center")


def test_projection_centre_follows_d_c_and_dragging(addon, scene):
    settings = scene.handsculpt
    obj = add_sphere()
    rest = rest_positions(obj)
    bind_selected()
    anchor = settings.anchor
    oracle = Oracle(obj, anchor, simulated_grid(0.0), rest)
    centre = find_centre(anchor)

    settings.center_distance_mm = 150.0       # the panel's d_c moves the centre...
    placed = palm_center_mm(simulated_grid(0.0), d_c=150.0)
    np.testing.assert_allclose(centre.location, placed, atol=1e-3)
    settings.blend = 0.5                      # ...and the deformation follows it
    np.testing.assert_allclose(evaluated_positions(obj),
                               oracle.positions(simulated_grid(0.5), placed), atol=ATOL)
    reduced = evaluated_positions(obj)

    centre.location = (placed[0] + 30.0, placed[1] - 20.0, placed[2] + 400.0)    # dragged
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    assert addon.live.tick() is not None      # the hand is still; the centre moved
    expected = oracle.positions(simulated_grid(0.5), tuple(centre.location))
    assert moved(expected, reduced) > 1e-4
    assert tick_until(addon, lambda: moved(evaluated_positions(obj), expected) < ATOL)


def test_parallel_mode(addon, scene):
    settings = scene.handsculpt
    settings.mode = 'parallel'
    obj = add_suzanne()
    rest = rest_positions(obj)
    bind_selected()
    assert obj.data["handsculpt"]["projection_mode"] == "parallel"
    oracle = Oracle(obj, settings.anchor, simulated_grid(0.0), rest, mode="parallel")
    settings.blend = 0.75
    expected = oracle.positions(simulated_grid(0.75))
    assert moved(expected, rest) > 0.002
    np.testing.assert_allclose(evaluated_positions(obj), expected, atol=ATOL)


def test_mapping_view_and_preview_toggles(addon, scene):
    settings = scene.handsculpt
    obj = add_sphere()
    bind_selected()
    assert "hs_mapping" not in obj.data.attributes
    settings.mapping_view = True
    attr = obj.data.attributes["hs_mapping"]
    assert (attr.domain, attr.data_type) == ('POINT', 'FLOAT_COLOR')
    settings.mapping_view = False
    assert "hs_mapping" not in obj.data.attributes

    settings.blend = 0.5                      # a frame applied: the hand surface is shown
    preview = next(c for c in settings.anchor.children if c.get("handsculpt_role") == "preview")
    assert len(preview.data.vertices) > 0 and not preview.hide_viewport
    settings.preview = False
    assert preview.hide_viewport
    settings.preview = True
    assert not preview.hide_viewport


def test_preferences_units_and_default_ports(addon, scene):
    prefs = bpy.context.preferences.addons[addon.name].preferences
    try:
        prefs.units = 'CENTIMETERS'
        anchor = addon.scene_hands.ensure_anchor(scene)
        assert np.allclose(anchor.scale, 0.1)
        bpy.ops.wm.read_homefile(use_empty=True)
        scene = bpy.context.scene
        scene.unit_settings.scale_length = 0.01
        prefs.units = 'SCENE'
        assert np.allclose(addon.scene_hands.ensure_anchor(scene).scale, 0.1)
        prefs.glove_port, prefs.osc_port = "socket://localhost:7777", 9555
        assert bpy.ops.handsculpt.connect() == {'FINISHED'}
        settings = scene.handsculpt
        assert settings.glove_port_text == "socket://localhost:7777" and settings.osc_port == 9555
    finally:
        prefs.units, prefs.glove_port, prefs.osc_port = 'SCENE', "/dev/ttyUSB0", 9400


def test_strength_and_modifier_order(addon, scene):
    obj = add_sphere()
    obj.modifiers.new("Smooth", 'SMOOTH')
    rest = rest_positions(obj)
    bind_selected()
    assert [m.name for m in obj.modifiers] == ["HandSculpt", "Smooth"]
    obj.modifiers["Smooth"].show_viewport = False
    scene.handsculpt.blend = 0.75
    full = evaluated_positions(obj)
    scene.handsculpt.strength = 0.5
    np.testing.assert_allclose(evaluated_positions(obj), rest + 0.5 * (full - rest), atol=ATOL)


def test_several_objects_on_one_hand(addon, scene):
    a, b = add_sphere(), add_suzanne()
    a.select_set(True)
    b.select_set(True)
    rests = [rest_positions(a), rest_positions(b)]
    bind_selected()
    oracles = [Oracle(o, scene.handsculpt.anchor, simulated_grid(0.0), r)
               for o, r in zip((a, b), rests)]
    scene.handsculpt.blend = 0.5
    for obj, oracle in zip((a, b), oracles):
        np.testing.assert_allclose(evaluated_positions(obj),
                                   oracle.positions(simulated_grid(0.5)), atol=ATOL)


def test_undo_after_bind(addon, scene):
    """Operators with 'UNDO' push an undo step when the UI runs them; bpy in background mode
    does not push one by itself, so the test pushes the steps the UI would."""
    obj = add_sphere()
    name = obj.name
    bpy.ops.ed.undo_push(message="before bind")
    bind_selected()
    bpy.ops.ed.undo_push(message="Bind")
    assert "handsculpt" in obj.data and "HandSculpt" in obj.modifiers
    bpy.ops.ed.undo()
    obj = bpy.data.objects[name]              # undo replaced the datablocks
    assert "handsculpt" not in obj.data and len(obj.modifiers) == 0
    assert "hs_uv" not in obj.data.attributes
    bpy.ops.ed.redo()
    obj = bpy.data.objects[name]
    assert "handsculpt" in obj.data and "HandSculpt" in obj.modifiers
    # The redone binding works (the add-on dropped its caches on undo and redo).
    rest = rest_positions(obj)
    oracle = Oracle(obj, bpy.context.scene.handsculpt.anchor, simulated_grid(0.0), rest)
    bpy.context.scene.handsculpt.blend = 0.375
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(simulated_grid(0.375)),
                               atol=ATOL)


def key_positions(obj, name) -> np.ndarray:
    key = obj.data.shape_keys.key_blocks[name]
    out = np.empty(len(key.data) * 3, dtype=np.float32)
    key.data.foreach_get("co", out)
    return out.reshape(-1, 3)


def undo_step(operator, message: str) -> None:
    """Runs an operator between the undo pushes the UI makes around an 'UNDO' operator."""
    bpy.ops.ed.undo_push(message=f"before {message}")
    assert operator() == {'FINISHED'}
    bpy.ops.ed.undo_push(message=message)


def test_undo_and_redo_of_release_and_engage(addon, scene):
    settings = scene.handsculpt
    obj = add_sphere()
    name = obj.name
    rest = rest_positions(obj)
    bind_selected()
    settings.blend = 0.5
    shaped = evaluated_positions(obj)

    undo_step(bpy.ops.handsculpt.release, "Release")
    assert not bpy.context.scene.handsculpt.engaged
    bpy.ops.ed.undo()
    settings = bpy.context.scene.handsculpt
    assert settings.engaged                       # the clutch is engaged again...
    settings.blend = 0.75                         # ...so the hand sculpts
    obj = bpy.data.objects[name]
    oracle = Oracle(obj, settings.anchor, simulated_grid(0.0), rest)
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(simulated_grid(0.75)),
                               atol=ATOL)
    bpy.ops.ed.redo()
    settings = bpy.context.scene.handsculpt
    assert not settings.engaged                   # released again: the hand moves alone
    frozen = evaluated_positions(bpy.data.objects[name])
    settings.blend = 0.25
    np.testing.assert_array_equal(evaluated_positions(bpy.data.objects[name]), frozen)

    # Engage binds from the frozen shape (hs_base); undoing it takes all of that back.
    assert "hs_base" not in bpy.data.objects[name].data.attributes
    undo_step(bpy.ops.handsculpt.engage, "Engage")
    obj = bpy.data.objects[name]
    assert bpy.context.scene.handsculpt.engaged and "hs_base" in obj.data.attributes
    engaged_info = obj.data["handsculpt"].to_dict()   # a copy: undo frees the data
    bpy.ops.ed.undo()
    obj = bpy.data.objects[name]
    settings = bpy.context.scene.handsculpt
    assert not settings.engaged and "hs_base" not in obj.data.attributes
    np.testing.assert_allclose(evaluated_positions(obj), frozen, atol=ATOL)
    settings.blend = 0.875                        # released: still frozen after the undo
    np.testing.assert_allclose(evaluated_positions(obj), frozen, atol=ATOL)
    bpy.ops.ed.redo()
    obj = bpy.data.objects[name]
    settings = bpy.context.scene.handsculpt
    assert settings.engaged and "hs_base" in obj.data.attributes
    assert obj.data["handsculpt"].to_dict() == engaged_info
    np.testing.assert_array_equal(rest_positions(obj), rest)
    # The redone engage sculpts on from the frozen shape, bound at the pose it was made at.
    settings.blend = 0.625
    oracle = Oracle(obj, settings.anchor, simulated_grid(0.25), frozen)
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(simulated_grid(0.625)),
                               atol=5 * ATOL)
    assert moved(evaluated_positions(obj), shaped) > 1e-4


def test_undo_and_redo_of_unbind_and_bake(addon, scene):
    obj = add_sphere()
    name = obj.name
    rest = rest_positions(obj)
    bind_selected()
    scene.handsculpt.blend = 0.625
    shaped = evaluated_positions(obj)

    undo_step(bpy.ops.handsculpt.bake_shape_key, "Bake")
    np.testing.assert_allclose(key_positions(bpy.data.objects[name], "HandSculpt"), shaped,
                               atol=ATOL)
    # Stored, not applied (Blender 5.1 and later add keys at value 1, which deformed twice).
    assert bpy.data.objects[name].data.shape_keys.key_blocks["HandSculpt"].value == 0.0
    bpy.ops.ed.undo()
    obj = bpy.data.objects[name]
    assert obj.data.shape_keys is None
    np.testing.assert_allclose(evaluated_positions(obj), shaped, atol=ATOL)
    bpy.ops.ed.redo()
    obj = bpy.data.objects[name]
    assert [k.name for k in obj.data.shape_keys.key_blocks] == ["Basis", "HandSculpt"]
    np.testing.assert_allclose(key_positions(obj, "HandSculpt"), shaped, atol=ATOL)
    np.testing.assert_array_equal(key_positions(obj, "Basis"), rest)

    undo_step(bpy.ops.handsculpt.unbind, "Unbind")
    obj = bpy.data.objects[name]
    assert "handsculpt" not in obj.data and "HandSculpt" not in obj.modifiers
    bpy.ops.ed.undo()
    obj = bpy.data.objects[name]
    assert "handsculpt" in obj.data and "HandSculpt" in obj.modifiers
    assert {"hs_uv", "hs_offset"} <= set(obj.data.attributes.keys())
    # The restored binding is live again (the add-on dropped its caches on undo).
    settings = bpy.context.scene.handsculpt
    oracle = Oracle(obj, settings.anchor, simulated_grid(0.0), rest)
    settings.blend = 0.375
    evaluated = evaluated_positions(obj)
    expected = oracle.positions(simulated_grid(0.375))
    # The baked key (relative, value 0 by default) does not change the evaluated shape.
    np.testing.assert_allclose(evaluated, expected, atol=ATOL)
    bpy.ops.ed.redo()
    obj = bpy.data.objects[name]
    assert "handsculpt" not in obj.data and "HandSculpt" not in obj.modifiers
    np.testing.assert_array_equal(rest_positions(obj), rest)
    np.testing.assert_array_equal(evaluated_positions(obj), rest)


def test_clutch_release_freezes_engage_continues(addon, scene):
    settings = scene.handsculpt
    obj = add_sphere()
    rest = rest_positions(obj)
    bind_selected()
    settings.blend = 0.5
    frozen = evaluated_positions(obj)
    assert moved(frozen, rest) > 0.002

    assert bpy.ops.handsculpt.release() == {'FINISHED'}
    assert not settings.engaged and not bpy.ops.handsculpt.release.poll()
    settings.blend = 1.0                      # the hand moves on; the shape stays
    np.testing.assert_array_equal(evaluated_positions(obj), frozen)

    assert bpy.ops.handsculpt.engage() == {'FINISHED'}
    assert settings.engaged
    # Engaging binds the frozen shape at the pose now: nothing jumps...
    np.testing.assert_allclose(evaluated_positions(obj), frozen, atol=ATOL)
    # ...and the mesh data itself is still the rest shape (the modifier carries the rest).
    np.testing.assert_array_equal(rest_positions(obj), rest)
    # ...and the hand sculpts on from there.
    settings.blend = 0.875
    oracle = Oracle(obj, settings.anchor, simulated_grid(1.0), frozen)
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(simulated_grid(0.875)),
                               atol=5 * ATOL)


def test_unbind_and_bake_shape_key(addon, scene):
    obj = add_sphere()
    rest = rest_positions(obj)
    bind_selected()
    scene.handsculpt.blend = 0.625
    shaped = evaluated_positions(obj)
    assert bpy.ops.handsculpt.bake_shape_key() == {'FINISHED'}
    key = obj.data.shape_keys.key_blocks["HandSculpt"]
    out = np.empty(len(key.data) * 3, dtype=np.float32)
    key.data.foreach_get("co", out)
    np.testing.assert_allclose(out.reshape(-1, 3), shaped, atol=ATOL)
    assert bpy.ops.handsculpt.unbind() == {'FINISHED'}
    assert "handsculpt" not in obj.data and "HandSculpt" not in obj.modifiers
    np.testing.assert_array_equal(rest_positions(obj), rest)


def test_vertex_count_change_reports_and_offers_rebind(addon, scene):
    settings = scene.handsculpt
    obj = add_sphere()
    bind_selected()
    before = len(obj.data.vertices)
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='SELECT')
    bpy.ops.mesh.subdivide()
    settings.blend = 0.25                      # in edit mode: skipped, nothing breaks
    bpy.ops.object.mode_set(mode='OBJECT')
    settings.blend = 0.5
    problems = addon.sculpt.problems
    assert obj.name in problems
    message = problems[obj.name]
    assert str(before) in message and str(len(obj.data.vertices)) in message
    assert "re-bind" in message.lower() and obj.name in settings.status_message
    # The panel's re-bind button.
    assert bpy.ops.handsculpt.bind(object_name=obj.name) == {'FINISHED'}
    assert obj.name not in problems
    rest = rest_positions(obj)
    oracle = Oracle(obj, settings.anchor, simulated_grid(0.5), rest)
    settings.blend = 0.9375
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(simulated_grid(0.9375)),
                               atol=ATOL)


def test_save_and_reopen_keeps_binding_and_result(addon, scene, tmp_path):
    obj = add_suzanne()
    name = obj.name
    rest = rest_positions(obj)
    bind_selected()
    scene.handsculpt.blend = 0.625
    shaped = evaluated_positions(obj)
    path = str(tmp_path / "sculpt.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert name not in bpy.data.objects
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects[name]
    np.testing.assert_allclose(evaluated_positions(obj), shaped, atol=ATOL)
    settings = bpy.context.scene.handsculpt
    oracle = Oracle(obj, settings.anchor, simulated_grid(0.0), rest)
    settings.blend = 0.9375                      # and it sculpts on
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(simulated_grid(0.9375)),
                               atol=ATOL)


# --- live sessions -------------------------------------------------------------------------------

def tick_until(addon, predicate, timeout=3.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        addon.live.tick()
        if predicate():
            return True
        time.sleep(0.01)
    return False


def test_live_simulated_loop_and_disruptions(addon, scene):
    settings = scene.handsculpt
    obj = add_sphere()
    rest = rest_positions(obj)
    bind_selected()
    oracle = Oracle(obj, settings.anchor, simulated_grid(0.0), rest)
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    live = addon.live
    assert bpy.app.timers.is_registered(live.tick)
    settings.blend = 0.75
    expected = oracle.positions(simulated_grid(0.75))
    assert tick_until(addon, lambda: moved(evaluated_positions(obj), expected) < ATOL)
    # The status line, written a few times a second.
    assert tick_until(addon, lambda: settings.status_rate_hz > 50 and settings.status_frame_ms > 0)
    assert settings.status_mapped == int(np.count_nonzero(oracle.binding.mapped))
    assert settings.status_message == "Live"

    # Edit mode while live: ticks go on and leave the mesh alone.
    bpy.ops.object.mode_set(mode='EDIT')
    settings.blend = 0.125
    for _ in range(5):
        assert live.tick() is not None
    bpy.ops.object.mode_set(mode='OBJECT')
    expected = oracle.positions(simulated_grid(0.125))
    assert tick_until(addon, lambda: moved(evaluated_positions(obj), expected) < ATOL)

    # Switching the source stops the one connected.
    settings.source = 'LOG'
    assert live.session() is None and not bpy.app.timers.is_registered(live.tick)
    settings.source = 'SIMULATED'
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}

    # A bound object deleted while live.
    bpy.data.objects.remove(obj)
    for _ in range(3):
        assert live.tick() is not None
    assert addon.sculpt.problems == {}

    # Loading another file stops the source.
    bpy.ops.wm.read_homefile(use_empty=True)
    assert live.session() is None and not bpy.app.timers.is_registered(live.tick)
    assert not any(t.name.startswith("handsculpt-") for t in threading.enumerate())


def test_a_failing_source_stops_the_loop_and_leaves_the_mesh(addon, scene):
    """A source that fails every tick (a hand rig that lost a finger bone) is reported, counted
    and, after MAX_FAILED_TICKS consecutive failures, disconnected with a status message that
    says why; the mesh keeps the last shape the hand gave it."""
    rig = make_hand_rig(scene)
    settings = scene.handsculpt
    settings.source, settings.armature = 'ARMATURE', rig
    obj = add_sphere()
    rest = rest_positions(obj)
    bind_selected()
    oracle = Oracle(obj, settings.anchor, rig_grid_mm(rig, settings.anchor), rest)
    live = addon.live
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    bend_fingers(rig, 25.0)
    bpy.context.view_layer.update()
    assert live.tick() is not None
    shaped = evaluated_positions(obj)
    np.testing.assert_allclose(shaped, oracle.positions(rig_grid_mm(rig, settings.anchor)),
                               atol=ATOL)
    assert moved(shaped, rest) > 0.002

    bone = rig.data.bones["index.02.R"]
    limit = live.MAX_FAILED_TICKS
    # Failures that stop short of the limit, then one good tick: the count starts again.
    bone.name = "broken"
    for _ in range(limit - 1):
        assert live.tick() is not None
    assert live.session().failed_ticks == limit - 1
    assert "finger chains" in settings.status_message  # the rig's problem, named
    bone.name = "index.02.R"
    assert live.tick() is not None and live.session().failed_ticks == 0
    # Now it fails for good: still live until the limit, stopped at it.
    bone.name = "broken"
    for _ in range(limit - 1):
        assert live.tick() is not None
    assert live.session() is not None
    assert live.tick() is None
    assert live.session() is None and not bpy.app.timers.is_registered(live.tick)
    message = settings.status_message
    assert f"stopped after {limit} failed updates" in message, message
    assert "finger chains" in message
    assert not any(t.name.startswith("handsculpt-") for t in threading.enumerate())
    # The mesh: untouched data, the last good shape shown, nothing non-finite.
    np.testing.assert_array_equal(rest_positions(obj), rest)
    np.testing.assert_array_equal(evaluated_positions(obj), shaped)
    assert np.isfinite(evaluated_positions(obj)).all()


def test_record_then_replay_the_recording(addon, scene, tmp_path):
    from handsculpt.logs import read_log

    settings = scene.handsculpt
    settings.blend = 0.25
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    path = tmp_path / "take.hslog"
    assert bpy.ops.handsculpt.record(filepath=str(path)) == {'FINISHED'}
    assert not bpy.ops.handsculpt.record.poll()
    tick_until(addon, lambda: False, timeout=0.3)
    assert bpy.ops.handsculpt.stop_recording() == {'FINISHED'}
    log = read_log(path)
    assert len(log) >= 10 and log.sensors == 22
    assert settings.log_path == str(path)
    calibration = Calibration.default(22)
    np.testing.assert_array_equal(log.raw[-1], calibration.raw(
        gesture_angles("flat") + 0.25 * (gesture_angles("grasp") - gesture_angles("flat"))))


def test_osc_source(addon, scene):
    from handsculpt.devices.osc import OscSender

    settings = scene.handsculpt
    settings.source, settings.osc_port = 'OSC', 0     # any free port
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    glove = addon.live.session().feed.live.glove
    assert glove.wait_listening(2.0)
    grid0 = simulated_grid(0.0)
    with OscSender("127.0.0.1", glove.port) as sender:
        sender.send_grid(grid0)
        assert glove.wait_for_sample(2.0, after=0) is not None
        obj = add_sphere()
        rest = rest_positions(obj)
        bind_selected()
        oracle = Oracle(obj, settings.anchor, grid0, rest)
        grid1 = simulated_grid(0.875)
        sender.send_grid(grid1)
        expected = oracle.positions(grid1)
        assert tick_until(addon, lambda: moved(evaluated_positions(obj), expected) < ATOL)


def test_cyberglove_source_through_the_emulator(addon, scene, tmp_path):
    from handsculpt.emulate.cyberglove import CyberGloveEmulator

    calibration = Calibration.default(22)
    raw = calibration.raw(gesture_angles("cup"))
    with CyberGloveEmulator(22, link=str(tmp_path / "glove"), raw=raw) as emulator:
        settings = scene.handsculpt
        settings.source, settings.tracker = 'GLOVE', 'NONE'
        settings.glove_port = 'CUSTOM'
        settings.glove_port_text = emulator.path
        assert bpy.ops.handsculpt.connect() == {'FINISHED'}
        hand = addon.live.session().feed.live
        assert hand.glove.wait_for_sample(3.0, after=0) is not None
        obj = add_sphere()
        rest = rest_positions(obj)
        bind_selected()
        expected_grid = HandModel().grid(calibration.angles(raw))
        oracle = Oracle(obj, settings.anchor, expected_grid, rest)
        assert moved(evaluated_positions(obj), oracle.positions(expected_grid)) < ATOL
        assert bpy.ops.handsculpt.disconnect() == {'FINISHED'}
    assert not any(t.name.startswith("handsculpt-") for t in threading.enumerate())


# --- the timeline: log replay and armatures ------------------------------------------------------

def write_log(path: Path) -> None:
    from handsculpt.devices.simulated import SimulatedGlove
    from handsculpt.logs import LogWriter

    glove = SimulatedGlove(sequence=[("flat", 0.5), ("grasp", 1.0), ("fist", 0.5)], loop=False)
    with LogWriter(path, kind="glove", sensors=22, rate_hz=100.0,
                   calibration=glove.calibration.to_dict(),
                   hand_model=HandModel().to_dict()) as writer:
        for i in range(201):
            writer.write(1000.0 + i / 100.0, glove.raw_at(i / 100.0))


def test_log_replay_follows_the_timeline(addon, scene, tmp_path):
    from handsculpt.logs import Replay

    path = tmp_path / "grasp.hslog"
    write_log(path)
    scene.render.fps, scene.render.fps_base = 24, 1.0
    scene.frame_start = 1
    scene.frame_set(1)
    assert bpy.ops.handsculpt.load_log(filepath=str(path)) == {'FINISHED'}
    settings = scene.handsculpt
    assert settings.source == 'LOG' and scene.frame_end == 1 + 48
    assert scene.render.use_lock_interface
    obj = add_sphere()
    rest = rest_positions(obj)
    bind_selected()

    replay = Replay(path)

    def grid_at(frame):
        return replay.grids_at([1000.0 + (frame - 1) / 24.0])[0]

    oracle = Oracle(obj, settings.anchor, grid_at(1), rest)
    for frame in (37, 12, 37):                # forwards, scrubbing back, forwards again
        scene.frame_set(frame)
        np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(grid_at(frame)),
                                   atol=ATOL)
    assert moved(oracle.positions(grid_at(37)), rest) > 0.002
    scene.frame_set(1)
    assert moved(evaluated_positions(obj), rest) < ATOL


def test_an_imported_left_hand_recording_replays_with_its_own_palm(addon, scene, tmp_path):
    """A real recording imported with `handsculpt import` (the Quest poses of a left hand) drives
    the Log Replay source with the log's own hand: P_c on the left palm's side, the sphere in
    front of that palm following the core's answer for palm sign +1."""
    from handsculpt import importing
    from handsculpt.logs import Replay, write_log
    from recordings import WEBXR

    (item,) = importing.import_file("webxr", WEBXR / "poses-left.json")
    path = tmp_path / item.name
    write_log(item.log, path)
    scene.render.fps, scene.render.fps_base = 24, 1.0
    scene.frame_start = 1
    scene.frame_set(1)
    assert bpy.ops.handsculpt.load_log(filepath=str(path)) == {'FINISHED'}
    replay = Replay(path)

    def grid_at(frame):
        return replay.grids_at([replay.start + (frame - 1) / 24.0])[0]

    center, normal = palm_frame_mm(grid_at(1), +1.0)
    obj = add_sphere((center + 55.0 * normal) / 1000.0, scale=1.0)
    rest = rest_positions(obj)
    bind_selected()
    settings = scene.handsculpt
    oracle = Oracle(obj, settings.anchor, grid_at(1), rest, palm_sign=+1.0)
    assert oracle.binding.mapped_count > 0.5 * len(rest)
    for frame in (30, 90, 30):
        scene.frame_set(frame)
        np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(grid_at(frame)),
                                   atol=ATOL)
    assert moved(oracle.positions(grid_at(90)), rest) > 0.002
    wrong = Oracle(obj, settings.anchor, grid_at(1), rest, palm_sign=-1.0)
    assert moved(wrong.positions(grid_at(90)), oracle.positions(grid_at(90))) > 0.002


def test_an_angles_log_replays_through_the_hand_model(addon, scene, tmp_path):
    from handsculpt.logs import LogWriter, Replay

    path = tmp_path / "study.hslog"
    flat, fist = gesture_angles("flat"), gesture_angles("grasp")
    with LogWriter(path, kind="angles", rate_hz=100.0, hand_model=HandModel().to_dict()) as w:
        for i in range(201):
            w.write_angles(i / 100.0, flat + (i / 200.0) * (fist - flat))
    scene.render.fps, scene.render.fps_base = 24, 1.0
    scene.frame_start = 1
    scene.frame_set(1)
    assert bpy.ops.handsculpt.load_log(filepath=str(path)) == {'FINISHED'}
    obj = add_sphere()
    rest = rest_positions(obj)
    bind_selected()
    replay = Replay(path)

    def grid_at(frame):
        return replay.grids_at([(frame - 1) / 24.0])[0]

    np.testing.assert_allclose(grid_at(25), HandModel().grid(flat + 0.5 * (fist - flat)),
                               atol=1e-9)
    oracle = Oracle(obj, scene.handsculpt.anchor, grid_at(1), rest)
    scene.frame_set(37)
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(grid_at(37)),
                               atol=ATOL)
    assert moved(oracle.positions(grid_at(37)), rest) > 0.002


def test_a_tracker_log_is_refused_by_name(addon, scene, tmp_path):
    from handsculpt.logs import LogWriter

    path = tmp_path / "wrist.hslog"
    with LogWriter(path, kind="tracker", rate_hz=120.0) as w:
        for i in range(10):
            w.write_pose(i / 120.0, (0.0, 0.0, 10.0 + i), (1.0, 0.0, 0.0, 0.0))
    with pytest.raises(RuntimeError, match="tracker log"):
        bpy.ops.handsculpt.load_log(filepath=str(path))
    scene.frame_set(3)                        # the timeline still plays
    assert scene.frame_current == 3


def render_frames(scene, folder: Path, frames: tuple[int, int]) -> list[np.ndarray]:
    """Renders an animation (Workbench, 32 x 32) over two frames; their pixels."""
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(camera)
    camera.data.type, camera.data.ortho_scale = 'ORTHO', 0.12
    camera.location = (0.005, 0.085, 0.5)     # above the sphere, looking down -z
    scene.camera = camera
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x = scene.render.resolution_y = 32
    scene.frame_start, scene.frame_end = frames
    scene.frame_step = frames[1] - frames[0]
    scene.render.filepath = str(folder / "frame")
    assert bpy.ops.render.render(animation=True) == {'FINISHED'}
    pixels = []
    for frame in frames:
        image = bpy.data.images.load(str(folder / f"frame{frame:04d}.png"))
        pixels.append(np.array(image.pixels[:]))
        bpy.data.images.remove(image)
    return pixels


def test_log_replay_renders_an_animation(addon, scene, tmp_path):
    path = tmp_path / "grasp.hslog"
    write_log(path)
    scene.render.fps, scene.render.fps_base = 24, 1.0
    scene.frame_start = 1
    scene.frame_set(1)
    assert bpy.ops.handsculpt.load_log(filepath=str(path)) == {'FINISHED'}
    obj = add_sphere()
    bind_selected()
    first, last = render_frames(scene, tmp_path / "engaged", (1, 37))
    assert np.abs(first - last).max() > 0.1   # the grasp reached the rendered frame
    bpy.ops.handsculpt.release()
    scene.frame_set(1)
    first, last = render_frames(scene, tmp_path / "released", (1, 37))
    np.testing.assert_array_equal(first, last)
    assert obj.name in scene.objects


FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def make_hand_rig(scene):
    """An armature whose finger chains follow the flat simulated hand (metres)."""
    grid = simulated_grid(0.0) * MM
    data = bpy.data.armatures.new("HandRig")
    rig = bpy.data.objects.new("HandRig", data)
    scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode='EDIT')
    hand = data.edit_bones.new("hand.R")
    hand.head, hand.tail = (0.0, 0.0, 0.0), (0.0, 0.03, 0.0)
    for row, finger in enumerate(FINGERS):
        parent = hand
        for k in range(3):
            bone = data.edit_bones.new(f"{finger}.{k + 1:02d}.R")
            bone.head, bone.tail = tuple(grid[row, k + 1]), tuple(grid[row, k + 2])
            bone.parent = parent
            bone.use_connect = k > 0
            parent = bone
    bpy.ops.object.mode_set(mode='OBJECT')
    return rig


def rig_grid_mm(rig, anchor) -> np.ndarray:
    """The hand grid of the rig's current pose, from its bones, in the anchor's mm."""
    to_anchor = np.linalg.inv(world(anchor)) @ world(rig)
    grid = np.empty((5, 5, 3))
    wrist = np.array(rig.pose.bones["hand.R"].head)
    for row, finger in enumerate(FINGERS):
        bones = [rig.pose.bones[f"{finger}.{k:02d}.R"] for k in (1, 2, 3)]
        grid[row, 1:4] = [tuple(b.head) for b in bones]
        grid[row, 4] = tuple(bones[-1].tail)
        grid[row, 0] = wrist + 2.0 / 3.0 * (grid[row, 1] - wrist)
    return grid @ to_anchor[:3, :3].T + to_anchor[:3, 3]


def bend_fingers(rig, degrees: float, frame: int | None = None):
    from mathutils import Euler

    for finger in FINGERS[1:]:
        for k in (1, 2, 3):
            bone = rig.pose.bones[f"{finger}.{k:02d}.R"]
            bone.rotation_mode = 'XYZ'
            bone.rotation_euler = Euler((np.radians(degrees), 0.0, 0.0))
            if frame is not None:
                bone.keyframe_insert("rotation_euler", frame=frame)


def test_armature_source_live_and_on_the_timeline(addon, scene):
    rig = make_hand_rig(scene)
    settings = scene.handsculpt
    settings.source, settings.armature = 'ARMATURE', rig
    obj = add_sphere()
    rest = rest_positions(obj)
    bind_selected()
    anchor = settings.anchor
    grid0 = rig_grid_mm(rig, anchor)
    np.testing.assert_allclose(grid0, simulated_grid(0.0), atol=1e-3)   # the rig is the hand
    oracle = Oracle(obj, anchor, grid0, rest)

    # Live: the timer follows the posed rig.
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    bend_fingers(rig, 25.0)
    bpy.context.view_layer.update()
    assert addon.live.tick() is not None
    grid1 = rig_grid_mm(rig, anchor)
    assert moved(grid1, grid0) > 5.0
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(grid1), atol=ATOL)
    assert bpy.ops.handsculpt.disconnect() == {'FINISHED'}

    # The timeline: keyed poses play through the frame-change handler.
    bend_fingers(rig, 0.0, frame=1)
    bend_fingers(rig, 40.0, frame=20)
    scene.frame_set(20)
    grid20 = rig_grid_mm(rig, anchor)
    assert moved(grid20, grid0) > 5.0
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(grid20), atol=ATOL)


def point_values(obj, name: str, prop: str, dtype, width: int = 1) -> np.ndarray:
    out = np.empty(len(obj.data.vertices) * width, dtype=dtype)
    obj.data.attributes[name].data.foreach_get(prop, out)
    return out if width == 1 else out.reshape(-1, width)


# --- a new source kind: one feed class and one menu entry ---------------------------------------

@contextlib.contextmanager
def menu_entry(addon, scene, entry: tuple):
    """properties.SOURCES with `entry` added, for as long as the block runs: the source
    property defined again on the registered settings class, then restored."""
    properties = sys.modules[addon.name + ".properties"]
    settings_type = type(scene.handsculpt)

    def define(items):
        settings_type.source = bpy.props.EnumProperty(
            name="Source", description="Where the hand comes from", items=items,
            default="SIMULATED", update=properties._on_source)

    define(properties.SOURCES + (entry,))
    try:
        yield
    finally:
        scene.handsculpt.source = 'SIMULATED'
        define(properties.SOURCES)


def test_a_new_kind_is_one_feed_class_and_one_menu_entry(addon, scene, monkeypatch):
    """A feed class the test writes, put in the feed tables, with its menu entry: Connect opens
    it, Bind binds to its grid, and the mesh follows the grid it gives, as the core deforms."""
    feeds = sys.modules[addon.name + ".feeds"]

    class HeldHand(feeds.Feed):
        """One hand at the grid the test sets."""

        kind = "TEST_HELD"
        panel_sections = ("pose",)
        grid = simulated_grid(0.0)

        @classmethod
        def open(cls, config):
            return cls(config.hands, None)

        def grids(self, now, drain=True):
            return {self.hands[0]: type(self).grid}

    monkeypatch.setitem(feeds.HAND_FEEDS, HeldHand.kind, HeldHand)
    with menu_entry(addon, scene, (HeldHand.kind, "Held", "A hand the test holds", "HAND", 99)):
        settings = scene.handsculpt
        settings.source = HeldHand.kind
        assert settings.source == HeldHand.kind
        obj = add_sphere()
        rest = rest_positions(obj)
        assert bpy.ops.handsculpt.connect() == {'FINISHED'}
        session = addon.live.session()
        assert type(session.feed) is HeldHand and session.interval == pytest.approx(1 / 60)
        bind_selected()
        assert addon.live.tick() is not None
        assert moved(evaluated_positions(obj), rest) < ATOL         # at the bind pose
        oracle = Oracle(obj, settings.anchor, HeldHand.grid, rest)

        HeldHand.grid = simulated_grid(0.8)
        assert addon.live.tick() is not None
        expected = oracle.positions(HeldHand.grid)
        assert moved(expected, rest) > 0.002
        np.testing.assert_allclose(evaluated_positions(obj), expected, atol=ATOL)
        assert addon.live.hand_status(scene, settings.handedness) == "connected"
        assert bpy.ops.handsculpt.disconnect() == {'FINISHED'}
    assert addon.live.hand_status(scene, scene.handsculpt.handedness) == "not connected"


@pytest.mark.parametrize("mode", ["central", "parallel"])
def test_a_translated_hand_translates_the_mesh_by_the_weight(addon, scene, mode):
    """A closed form, not the core's answer: when the hand (and, centrally, P_c with it) moves
    by T, S'(u, v) = S(u, v) + T and equation (7) moves every mapped vertex by weight x T;
    unmapped vertices stay. At the bind pose every vertex is where it was."""
    rig = make_hand_rig(scene)
    settings = scene.handsculpt
    settings.source, settings.armature, settings.mode = 'ARMATURE', rig, mode
    obj = add_sphere()
    obj.location.x += 0.07                    # partly off the hand: some vertices unmapped
    bpy.context.view_layer.update()
    rest = rest_positions(obj)
    bind_selected()
    anchor = settings.anchor
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    assert addon.live.tick() is not None
    assert moved(evaluated_positions(obj), rest) < ATOL
    mapped = point_values(obj, "hs_mapped", "value", bool)
    weight = point_values(obj, "hs_weight", "value", np.float32).astype(np.float64)
    assert mapped.any() and (~mapped).any() and (weight[mapped] < 1.0).any()

    shift_world = np.array([0.007, -0.005, 0.012])          # metres
    rig.location = tuple(np.array(rig.location) + shift_world)
    if mode == "central":
        centre = find_centre(anchor)
        to_anchor = np.linalg.inv(world(anchor))[:3, :3]
        centre.location = tuple(np.array(centre.location) + to_anchor @ shift_world)
    bpy.context.view_layer.update()
    assert addon.live.tick() is not None
    shift_local = np.linalg.inv(world(obj))[:3, :3] @ shift_world
    expected = rest + np.where(mapped[:, None], weight[:, None] * shift_local, 0.0)
    assert moved(expected, rest) > 0.005
    np.testing.assert_allclose(evaluated_positions(obj), expected, rtol=0, atol=ATOL)


# --- the earlier method (paper §2) ---------------------------------------------------------------

@pytest.mark.parametrize("alpha", [0.5, 1.0])
def test_bind_with_the_earlier_method(addon, scene, alpha):
    settings = scene.handsculpt
    assert settings.method == 'ray' and settings.alpha == pytest.approx(0.5)   # the defaults
    settings.source, settings.gesture, settings.blend = 'SIMULATED', 'grasp', 0.0
    settings.method, settings.alpha = 'earlier', alpha
    obj = add_sphere()
    rest = rest_positions(obj)
    bind_selected()

    anchor = settings.anchor
    info = obj.data["handsculpt"]
    assert info["method"] == "earlier" and info["settings"]["method"] == "earlier"
    assert info["settings"]["alpha"] == pytest.approx(alpha)
    matrix = np.linalg.inv(world(obj)) @ world(anchor)

    def local_grid7(grid5):
        return hs.extend_grid(grid5, BORDER_MM) @ matrix[:3, :3].T + matrix[:3, 3]

    binding = hs.bind_earlier(rest, local_grid7(simulated_grid(0.0)))
    assert settings.status_mapped == binding.mapped_count > 0
    assert moved(evaluated_positions(obj), rest) < ATOL

    settings.blend = 0.625
    expected = hs.deform_earlier(binding, rest, local_grid7(simulated_grid(0.625)), alpha=alpha)
    assert moved(expected, rest) > 0.002
    np.testing.assert_allclose(evaluated_positions(obj), expected, atol=ATOL)
    # Not the ray method's result.
    ray = Oracle(obj, anchor, simulated_grid(0.0), rest).positions(simulated_grid(0.625))
    assert moved(ray, expected) > 1e-4
