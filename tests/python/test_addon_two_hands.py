"""The add-on with two hands, inside the real bpy module, enabled from the source tree.

Expected positions come from the core directly: each hand's hs.bind on the mesh's rest positions
(in the object's local space) combined by handsculpt.two_hands.TwoHandBinding, never from the
add-on or its Blender library. Hands: the simulated pair (a left hand holding a cup, the right
pushing towards it), with a sphere between the palms; or the same grids sent over OSC.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from test_addon import (ATOL, BORDER_MM, MM, Oracle, add_sphere, bind_selected,  # noqa: I001
                        dev_addon, evaluated_positions, key_positions, moved, palm_center_mm,
                        palm_frame_mm, rest_positions, scene, tick_until, undo_step,
                        world)
from test_two_hand_sources import stack, studio  # the emulated gloves and tracker

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import handsculpt as hs  # noqa: E402
from handsculpt.devices.simulated_pair import SimulatedPair  # noqa: E402
from pair_log import write_pair_log  # noqa: E402
from handsculpt.hand import HandModel  # noqa: E402
from handsculpt.two_hands import HANDS, TwoHandBinding  # noqa: E402

D_C_MM = 250.0
PAIR = SimulatedPair.default()
# Fixtures of other modules, requested by name: test_addon's empty scene (with this module's
# `addon`), test_two_hand_sources' emulated gloves and FASTRAK.
IMPORTED_FIXTURES = (scene, stack, studio)


@pytest.fixture(scope="module")
def addon():
    with dev_addon("two-hands", "HandSculpt two hands") as added:
        yield added


def sign(hand: str) -> float:
    return HandModel(handedness=hand).palm_sign


def pair_grids(fraction: float) -> dict[str, np.ndarray]:
    """The simulated pair's grids at `fraction` of its sequence (what the Blend slider picks: a
    float32 property, and a raw byte can round the other way for a t a float32 step away)."""
    t = float(np.float32(fraction)) * PAIR.duration
    return {h: np.asarray(g, dtype=np.float64) for h, g in PAIR.grids_at(t).items()}


def sphere_between(grids, radius_mm: float = 45.0):
    """A UV sphere (metres) half way between the two palms."""
    centres = [palm_frame_mm(grids[h], sign(h))[0] for h in HANDS]
    return add_sphere(location=0.5 * (centres[0] + centres[1]) * MM, radius=radius_mm * MM,
                      scale=1.0)


def bind_between(grids):
    """A sphere between the palms, bound (Bind) to the enabled hands: (object, rest)."""
    obj = sphere_between(grids)
    rest = rest_positions(obj)
    bind_selected()
    return obj, rest


class TwoOracle:
    """The core's answer for a mesh bound to both hands at `grids` (object local space)."""

    def __init__(self, obj, anchor, grids, rest=None, hands=HANDS, d_c=None, rule="distance"):
        d_c = d_c or {}
        self.matrix = np.linalg.inv(world(obj)) @ world(anchor)
        self.rest = rest_positions(obj) if rest is None else rest
        self.surfaces, self.projections, bindings = {}, {}, {}
        for hand in hands:
            grid7 = self.local(hs.extend_grid(grids[hand], BORDER_MM))
            self.surfaces[hand] = hs.HandSurface(grid7, *hs.chord_parameters(grid7))
            centre = palm_center_mm(grids[hand], sign(hand), d_c.get(hand, D_C_MM))
            self.projections[hand] = hs.CentralProjection(self.local(centre))
            bindings[hand] = hs.bind(self.rest, self.surfaces[hand], self.projections[hand],
                                     refine=True, ramp="linear")
        self.binding = TwoHandBinding(bindings, rule=rule)
        self.bindings = bindings

    def local(self, points_mm):
        return np.asarray(points_mm) @ self.matrix[:3, :3].T + self.matrix[:3, 3]

    def positions(self, grids) -> np.ndarray:
        for hand, grid in grids.items():
            self.surfaces[hand].refit(self.local(hs.extend_grid(grid, BORDER_MM)))
        return self.binding.deform(self.rest, self.surfaces, self.projections)


def both_hands(scene, source='SIMULATED'):
    settings = scene.handsculpt
    settings.source = source
    settings.left.enabled = True              # the scene's hand is the right one
    return settings


def bound_hands(obj):
    return tuple(sys.modules["handsculpt.blender"].bound_hands(obj))


# --- settings -----------------------------------------------------------------------------------

def test_the_second_hand_is_off_by_default_and_the_scene_hand_keeps_its_settings(addon, scene):
    settings = scene.handsculpt
    hs_mod = sys.modules[addon.name + ".hand_settings"]
    assert not settings.left.enabled and not settings.right.enabled
    assert hs_mod.enabled_hands(settings) == ("right",)
    assert hs_mod.hand_props(settings, "right") == settings      # today's settings
    assert hs_mod.hand_props(settings, "left") == settings.left
    settings.handedness = 'left'
    assert hs_mod.enabled_hands(settings) == ("left",)
    assert hs_mod.hand_props(settings, "left") == settings
    settings.right.enabled = True
    assert hs_mod.enabled_hands(settings) == HANDS
    assert settings.left.enabled                  # the two flags say the same: two hands on
    settings.handedness = 'right'                 # so switching the Hand keeps both on
    assert hs_mod.enabled_hands(settings) == HANDS
    settings.left.enabled = False
    assert hs_mod.enabled_hands(settings) == ("right",) and not settings.right.enabled
    with pytest.raises(ValueError, match="hand: expected one of"):
        hs_mod.hand_props(settings, "middle")


# --- bind and deform ----------------------------------------------------------------------------

def test_bind_to_both_hands_and_sculpt_with_the_simulated_pair(addon, scene):
    settings = both_hands(scene)
    settings.blend = 0.0
    grids0 = pair_grids(0.0)
    obj, rest = bind_between(grids0)
    assert bound_hands(obj) == HANDS
    assert settings.engaged and settings.left.engaged
    anchor = settings.anchor
    live = addon.live
    for hand in HANDS:                        # each hand its own centre, in front of its palm
        centre = sys.modules["handsculpt.blender"].find_center(anchor, hand=hand)
        np.testing.assert_allclose(centre.location, palm_center_mm(grids0[hand], sign(hand)),
                                   atol=1e-3)
    oracle = TwoOracle(obj, anchor, grids0, rest)
    for hand in HANDS:                        # both hands map part of the sphere
        assert np.count_nonzero(oracle.bindings[hand].mapped) > 20
    either = oracle.bindings["left"].mapped | oracle.bindings["right"].mapped
    assert settings.status_mapped == int(np.count_nonzero(either)) < len(rest)
    assert settings.status_unmapped == len(rest) - settings.status_mapped
    assert moved(evaluated_positions(obj), rest) < ATOL          # the bind pose moves nothing

    settings.blend = 0.3                      # the slider plays the pair's sequence: a push
    grids = pair_grids(0.3)
    assert moved(grids["left"], grids0["left"]) < 1e-9 < moved(grids["right"], grids0["right"])
    expected = oracle.positions(grids)
    assert moved(expected, rest) > 0.002
    np.testing.assert_allclose(evaluated_positions(obj), expected, atol=ATOL)
    np.testing.assert_array_equal(rest_positions(obj), rest)
    assert live.hand_status(scene, "left") == "not connected"


@pytest.mark.parametrize("rule", ["border", "sum"])
def test_the_blend_rule_and_its_d_c_per_hand(addon, scene, rule):
    settings = both_hands(scene)
    settings.blend_rule = rule
    settings.left.center_distance_mm = 320.0  # the left hand's own projection centre
    grids0 = pair_grids(0.0)
    obj, rest = bind_between(grids0)
    assert sys.modules["handsculpt.blender"].binding_info(obj)["rule"] == rule
    oracle = TwoOracle(obj, settings.anchor, grids0, rest, d_c={"left": 320.0}, rule=rule)
    settings.blend = 0.3
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(pair_grids(0.3)),
                               atol=ATOL)


def test_the_earlier_method_is_one_hand_only(addon, scene):
    settings = both_hands(scene)
    settings.method = 'earlier'
    sphere_between(pair_grids(0.0))
    with pytest.raises(RuntimeError, match="earlier"):
        bind_selected()


def test_a_sphere_bound_to_one_hand_in_two_hand_mode_follows_that_hand_only(addon, scene):
    settings = both_hands(scene)
    grids0 = pair_grids(0.0)
    obj, rest = bind_between(grids0)
    assert bpy.ops.handsculpt.unbind(hand="left") == {'FINISHED'}
    assert bound_hands(obj) == ("right",)
    with pytest.raises(RuntimeError, match="hand: expected left or right"):
        bpy.ops.handsculpt.unbind(hand="both")
    oracle = Oracle(obj, settings.anchor, grids0["right"], rest, palm_sign=sign("right"))
    settings.blend = 0.3
    np.testing.assert_allclose(evaluated_positions(obj),
                               oracle.positions(pair_grids(0.3)["right"]), atol=ATOL)
    # Bound to the right hand only, with the right hand off: it holds while the left moves.
    settings.handedness, settings.right.enabled = 'left', False
    shown = evaluated_positions(obj)
    settings.blend = 0.5
    np.testing.assert_array_equal(evaluated_positions(obj), shown)


# --- OSC: both hands from one sender ------------------------------------------------------------

def connect_osc(addon, scene):
    """Both hands on, from an OSC listener on a free loopback port; a sender to it."""
    from handsculpt.devices.osc import OscSender

    settings = both_hands(scene, 'OSC')
    settings.osc_port = 0
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    osc = addon.live.session().feed.live.glove
    assert osc.wait_listening(2.0)
    return settings, OscSender("127.0.0.1", osc.port)


def test_osc_moving_only_the_left_moves_only_the_left_region(addon, scene):
    settings, sender = connect_osc(addon, scene)
    live = addon.live
    grids0 = pair_grids(0.0)
    with sender:
        assert live.hand_status(scene, "left") == "connected · not seen"
        for hand in HANDS:
            sender.send_grid(grids0[hand], hand=hand)
        assert tick_until(addon, lambda: set(live.session().feed.grids(time.monotonic(), drain=False)) == set(HANDS))
        assert "last sample" in live.hand_status(scene, "left")
        obj, rest = bind_between(grids0)
        assert bound_hands(obj) == HANDS
        oracle = TwoOracle(obj, settings.anchor, grids0, rest)
        live.tick()                           # both hands still: deformed at the bind pose
        before = evaluated_positions(obj)
        assert moved(before, rest) < ATOL
        # The left hand closes a little; the right one is still.
        left = grids0["left"] + 0.0
        left[1:, 2:] += 6.0 * (palm_frame_mm(grids0["left"], sign("left"))[1])
        sender.send_grid(left, hand="left")
        expected = oracle.positions({"left": left, "right": grids0["right"]})
        assert tick_until(addon, lambda: moved(evaluated_positions(obj), expected) < ATOL)
        shown = evaluated_positions(obj)
        # Vertices the left hand does not weigh are exactly where they were.
        not_left = oracle.binding.weights["left"] == 0.0
        assert 20 < np.count_nonzero(not_left) < len(rest)
        np.testing.assert_array_equal(shown[not_left], before[not_left])
        assert moved(shown[~not_left], rest[~not_left]) > 1e-3

        # The left clutch released: the left hand moves on, the shape stays; the right sculpts.
        assert bpy.ops.handsculpt.release(hand="left") == {'FINISHED'}
        assert settings.engaged and not settings.left.engaged
        sender.send_grid(grids0["left"], hand="left")
        for _ in range(5):
            live.tick()
        np.testing.assert_allclose(evaluated_positions(obj), shown, atol=ATOL)
        right = grids0["right"] + 0.0
        right[1:, 2:] += 6.0 * (palm_frame_mm(grids0["right"], sign("right"))[1])
        sender.send_grid(right, hand="right")
        expected = oracle.positions({"left": left, "right": right})
        assert tick_until(addon, lambda: moved(evaluated_positions(obj), expected) < ATOL)

        # Engaged again: nothing jumps, and the left hand sculpts from where it is now.
        frozen = evaluated_positions(obj)
        assert bpy.ops.handsculpt.engage(hand="left") == {'FINISHED'}
        for _ in range(3):
            live.tick()
        np.testing.assert_allclose(evaluated_positions(obj), frozen, atol=5 * ATOL)


def test_bind_with_a_hand_not_seen_yet_binds_the_hand_seen(addon, scene):
    settings, sender = connect_osc(addon, scene)
    live = addon.live
    grids0 = pair_grids(0.0)
    with sender:
        obj = sphere_between(grids0)
        with pytest.raises(RuntimeError, match="no hand data received yet"):
            bind_selected()                   # no hand at all yet
        sender.send_grid(grids0["right"], hand="right")
        assert tick_until(addon, lambda: list(live.session().feed.grids(time.monotonic(), drain=False)) ==
                          ["right"])
        bind_selected()
        assert bound_hands(obj) == ("right",) and settings.engaged
        assert live.hand_status(scene, "left") == "connected · not seen"
        sender.send_grid(grids0["left"], hand="left")
        assert tick_until(addon, lambda: len(live.session().feed.grids(time.monotonic(), drain=False)) == 2)
        bind_selected()                       # both seen now: bound to both
        assert bound_hands(obj) == HANDS and settings.left.engaged


# --- clutch, bake, undo, save -------------------------------------------------------------------

def test_clutch_per_hand_with_the_simulated_pair(addon, scene):
    settings = both_hands(scene)
    obj = sphere_between(pair_grids(0.0))
    bind_selected()
    settings.blend = 0.3
    pushed = evaluated_positions(obj)
    assert bpy.ops.handsculpt.release(hand="right") == {'FINISHED'}
    assert not settings.engaged and settings.left.engaged
    settings.blend = 0.0                      # the right hand goes back: it holds the push
    np.testing.assert_allclose(evaluated_positions(obj), pushed, atol=ATOL)
    assert bpy.ops.handsculpt.release(hand="left") == {'FINISHED'}
    assert not bpy.ops.handsculpt.release.poll()
    assert bpy.ops.handsculpt.engage() == {'FINISHED'}          # every hand
    assert settings.engaged and settings.left.engaged
    np.testing.assert_allclose(evaluated_positions(obj), pushed, atol=5 * ATOL)


def test_undo_of_a_hand_release_and_a_release_kept_through_save_and_reload(addon, scene,
                                                                          tmp_path):
    settings = both_hands(scene)
    obj = sphere_between(pair_grids(0.0))
    name = obj.name
    bind_selected()
    settings.blend = 0.3
    pushed = evaluated_positions(obj)
    undo_step(lambda: bpy.ops.handsculpt.release(hand="right"), "Release right")
    bpy.ops.ed.undo()
    settings = bpy.context.scene.handsculpt
    assert settings.engaged and settings.left.engaged       # undone: the right follows again
    bpy.ops.ed.redo()
    settings = bpy.context.scene.handsculpt
    assert not settings.engaged and settings.left.engaged
    path = str(tmp_path / "released.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    settings = bpy.context.scene.handsculpt
    obj = bpy.data.objects[name]
    settings.blend = 0.0                      # the right hand goes back; released, it holds
    np.testing.assert_allclose(evaluated_positions(obj), pushed, atol=ATOL)


def test_bake_undo_save_and_reload_with_two_hands(addon, scene, tmp_path):
    settings = both_hands(scene)
    grids0 = pair_grids(0.0)
    obj = sphere_between(grids0)
    name = obj.name
    rest = rest_positions(obj)
    bpy.ops.ed.undo_push(message="before bind")
    bind_selected()
    bpy.ops.ed.undo_push(message="Bind")
    bpy.ops.ed.undo()                         # undo of Bind: nothing bound
    obj = bpy.data.objects[name]
    assert bound_hands(obj) == () and "HandSculpt" not in obj.modifiers
    bpy.ops.ed.redo()
    obj = bpy.data.objects[name]
    assert bound_hands(obj) == HANDS
    settings = bpy.context.scene.handsculpt
    oracle = TwoOracle(obj, settings.anchor, grids0, rest)
    settings.blend = 0.3
    shaped = evaluated_positions(obj)
    np.testing.assert_allclose(shaped, oracle.positions(pair_grids(0.3)), atol=ATOL)

    undo_step(bpy.ops.handsculpt.bake_shape_key, "Bake")
    obj = bpy.data.objects[name]
    np.testing.assert_allclose(key_positions(obj, "HandSculpt"), shaped, atol=ATOL)

    path = str(tmp_path / "two-hands.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects[name]
    settings = bpy.context.scene.handsculpt
    assert bound_hands(obj) == HANDS and settings.left.enabled
    np.testing.assert_allclose(evaluated_positions(obj), shaped, atol=ATOL)
    settings.blend = 0.15                     # and both hands sculpt on
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(pair_grids(0.15)),
                               atol=ATOL)


DATA = Path(__file__).resolve().parents[1] / "data" / "addon"


@pytest.mark.parametrize("hand", ["right", "left"])
def test_an_old_one_hand_file_deforms_identically(addon, scene, hand):
    """A file saved by the add-on before two hands (tests/data/addon, commit a822253): a
    sphere bound to the simulated glove on the Hand setting's hand, shown at blend 0.5. It opens
    with the second hand off and deforms as the one-hand core says, the centre and the clutch
    as they were."""
    bpy.ops.wm.open_mainfile(filepath=str(DATA / f"one-hand-{hand}.blend"))
    settings = bpy.context.scene.handsculpt
    obj = bpy.data.objects["Sphere"]
    hand_settings = sys.modules[addon.name + ".hand_settings"]
    assert settings.handedness == hand and settings.engaged
    assert hand_settings.enabled_hands(settings) == (hand,)
    assert not settings.left.enabled and not settings.right.enabled
    model = HandModel(handedness=hand)
    rest = rest_positions(obj)

    def grid(blend):
        return model.grid(calibrated_angles(blend))

    oracle = Oracle(obj, settings.anchor, grid(0.0), rest, palm_sign=model.palm_sign)
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(grid(0.5)), atol=ATOL)
    settings.blend = 0.75
    np.testing.assert_allclose(evaluated_positions(obj), oracle.positions(grid(0.75)),
                               atol=ATOL)
    settings.center_distance_mm = 150.0       # d_c still moves the centre the object uses
    moved_centre = palm_center_mm(grid(0.75), model.palm_sign, 150.0)
    np.testing.assert_allclose(evaluated_positions(obj),
                               oracle.positions(grid(0.75), moved_centre), atol=ATOL)
    assert bpy.ops.handsculpt.release() == {'FINISHED'}
    frozen = evaluated_positions(obj)
    settings.blend = 0.25
    np.testing.assert_array_equal(evaluated_positions(obj), frozen)


def test_an_old_left_hand_file_with_two_hands_waits_for_a_re_bind(addon, scene):
    """The old left-hand file's binding is the library's untagged (right) one: with both hands on
    it would follow the right hand, so it holds and the panel offers a re-bind, after which it
    is bound to both."""
    bpy.ops.wm.open_mainfile(filepath=str(DATA / "one-hand-left.blend"))
    settings = bpy.context.scene.handsculpt
    obj = bpy.data.objects["Sphere"]
    problems = addon.sculpt.problems
    shown = evaluated_positions(obj)
    settings.right.enabled = True
    settings.blend = 0.625
    assert obj.name in problems and "re-bind" in problems[obj.name]
    assert "left hand before two hands" in problems[obj.name]
    np.testing.assert_array_equal(evaluated_positions(obj), shown)
    assert bpy.ops.handsculpt.bind(object_name=obj.name) == {'FINISHED'}
    assert obj.name not in problems and bound_hands(obj) == HANDS


def calibrated_angles(blend: float) -> np.ndarray:
    """The joint angles the simulated glove gives for the blended grasp (its raw bytes through
    the default calibration)."""
    from handsculpt.hand import Calibration, gesture_angles

    flat = gesture_angles("flat")
    angles = flat + blend * (gesture_angles("grasp") - flat)
    calibration = Calibration.default(22)
    return calibration.angles(calibration.raw(angles))


# --- live two-hand sources ----------------------------------------------------------------------

def test_the_simulated_pair_live(addon, scene):
    settings = both_hands(scene)
    grids0 = pair_grids(0.0)
    obj, rest = bind_between(grids0)
    oracle = TwoOracle(obj, settings.anchor, grids0, rest)
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    live = addon.live
    session = live.session()
    assert session.pair_hands == HANDS
    settings.blend = 0.3                      # held at that point of the sequence
    expected = oracle.positions(pair_grids(0.3))
    assert tick_until(addon, lambda: moved(evaluated_positions(obj), expected) < ATOL)
    assert all("last sample" in live.hand_status(scene, h) for h in HANDS)
    assert settings.status_message.startswith("Live")
    for hand in HANDS:                        # each hand shows its own surface
        preview = sys.modules["handsculpt.blender"].find_preview(settings.anchor, hand=hand)
        assert preview is not None and len(preview.data.vertices) > 0
    assert not bpy.ops.handsculpt.record.poll()       # no one-hand glove underneath
    # Turning the second hand off disconnects (the source was opened for both) and hides its
    # preview; the Preview setting hides and shows the enabled hands'.
    settings.left.enabled = False
    assert live.session() is None
    previews = {h: sys.modules["handsculpt.blender"].find_preview(settings.anchor, hand=h)
                for h in HANDS}
    assert previews["left"].hide_viewport and not previews["right"].hide_viewport
    settings.preview = False
    assert previews["right"].hide_viewport
    settings.left.enabled, settings.preview = True, True
    assert not previews["left"].hide_viewport and not previews["right"].hide_viewport


def test_two_cybergloves_and_a_fastrak_with_two_stations(addon, scene, studio):
    """Two emulated CyberGloves and one emulated FASTRAK with a receiver on each wrist, through
    real ptys (test_two_hand_sources' studio): each hand's grid is its glove's angles on its hand
    model, placed at its station."""
    from handsculpt.hand import Calibration

    settings = both_hands(scene, 'GLOVE')
    settings.tracker, settings.tracker_port_text = 'FASTRAK', studio["tracker"].path
    settings.glove_port_text, settings.tracker_station = studio["gloves"]["right"].path, 2
    settings.left.glove_port_text = studio["gloves"]["left"].path
    settings.left.tracker_station = 1
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    live = addon.live
    try:
        pair = live.session().feed
        assert tick_until(addon, lambda: len(pair.grids(0.0, drain=False)) == 2, timeout=5.0)
        assert tick_until(addon, lambda: all(f.tracker is not None
                                             for f in pair.pair.latest().values()))
        frames = pair.pair.latest()
        for hand, station in (("left", 1), ("right", 2)):
            frame = frames[hand]
            assert frame.tracker.station == station
            expected = HandModel(handedness=hand).grid(
                Calibration.default(22).angles(studio["raws"][hand]), frame.tracker.position,
                frame.tracker.orientation, units="cm")
            np.testing.assert_allclose(frame.grid, expected, atol=1e-9)
            assert "last sample" in live.hand_status(scene, hand)
    finally:
        live.disconnect()


def test_the_panel_names_real_hand_settings(addon, scene):
    import re

    source = (Path(addon.module.__file__).parent / "panel.py").read_text()
    named = set(re.findall(r'\.prop\((?:props|other), "(\w+)"', source))
    assert {"enabled", "center_distance_mm", "mode", "glove_port", "log_path"} <= named
    group = set(scene.handsculpt.left.bl_rna.properties.keys())
    scene_level = set(scene.handsculpt.bl_rna.properties.keys())
    assert named <= group, named - group
    # The scene's hand has the same names at the scene level (hand_props gives either).
    assert named - {"enabled"} <= scene_level, (named - {"enabled"}) - scene_level


# --- logs on the timeline -----------------------------------------------------------------------

def pair_logs(folder) -> list:
    """The simulated pair's sequence as a left and a right one-hand log, HANDS order (its
    two-hand log split with handsculpt.logs)."""
    from handsculpt.logs import read_hands, write_hands

    both = read_hands(write_pair_log(PAIR, folder / "pair.hslog", fps=50.0))
    paths = []
    for hand in HANDS:
        paths.append(folder / f"pair-{hand}.hslog")
        write_hands({hand: both[hand]}, paths[-1])
    return paths


def log_grids(replay, t: float) -> dict[str, np.ndarray]:
    return {h: g[0] for h, g in replay.grids_at(np.array([t])).items()}


def test_a_left_and_a_right_log_on_the_timeline(addon, scene, tmp_path):
    from handsculpt.logs import HandsReplay

    left, right = pair_logs(tmp_path)
    replay = HandsReplay([left, right])
    scene.render.fps, scene.render.fps_base, scene.frame_start = 50, 1.0, 1
    scene.frame_set(1)
    settings = both_hands(scene, 'LOG')
    settings.log_path = str(right)
    assert addon.live.hand_status(scene, "left") == "not in the log"
    settings.left.log_path = str(left)
    assert addon.live.hand_status(scene, "left") == "on the timeline"
    grids0 = log_grids(replay, replay.start)
    obj, rest = bind_between(grids0)
    assert bound_hands(obj) == HANDS
    oracle = TwoOracle(obj, settings.anchor, grids0, rest)
    for frame in (40, 70):                    # on the way in, and pushed in
        scene.frame_set(frame)
        expected = oracle.positions(log_grids(replay, replay.start + (frame - 1) / 50.0))
        assert moved(expected, rest) > 1e-3
        np.testing.assert_allclose(evaluated_positions(obj), expected, atol=ATOL)


def test_load_log_of_a_two_hand_log_turns_both_hands_on(addon, scene, tmp_path):
    from handsculpt.logs import HandsReplay

    both = write_pair_log(PAIR, tmp_path / "both.hslog", fps=50.0)
    replay = HandsReplay(both)
    assert replay.hands == HANDS
    scene.render.fps, scene.render.fps_base, scene.frame_start = 50, 1.0, 1
    scene.frame_set(1)
    settings = scene.handsculpt
    assert bpy.ops.handsculpt.load_log(filepath=str(both)) == {'FINISHED'}
    assert settings.source == 'LOG' and settings.left.enabled
    assert scene.frame_end == 1 + round(replay.duration * 50)
    grids0 = log_grids(replay, replay.start)
    obj, rest = bind_between(grids0)
    oracle = TwoOracle(obj, settings.anchor, grids0, rest)
    scene.frame_set(61)
    np.testing.assert_allclose(evaluated_positions(obj),
                               oracle.positions(log_grids(replay, replay.start + 60 / 50.0)),
                               atol=ATOL)
    # One hand again: the scene's hand plays its part of the two-hand log, as one hand.
    settings.left.enabled = False
    obj2 = add_sphere()
    rest2 = rest_positions(obj2)
    bpy.ops.object.select_all(action='DESELECT')
    obj2.select_set(True)
    bpy.context.view_layer.objects.active = obj2
    bind_selected()
    one = Oracle(obj2, settings.anchor, log_grids(replay, replay.start + 60 / 50.0)["right"],
                 rest2, palm_sign=sign("right"))
    scene.frame_set(100)
    at_61, at_100 = (log_grids(replay, replay.start + k / 50.0) for k in (60, 99))
    np.testing.assert_allclose(evaluated_positions(obj2), one.positions(at_100["right"]),
                               atol=ATOL)
    # The sphere bound to both follows the right hand (from the right centre the second Bind
    # placed, as one hand does for every object on it); the left one, off, holds where it was.
    oracle.projections["right"] = hs.CentralProjection(
        oracle.local(palm_center_mm(at_61["right"], sign("right"))))
    np.testing.assert_allclose(evaluated_positions(obj),
                               oracle.positions({"left": at_61["left"], "right": at_100["right"]}),
                               atol=ATOL)


def test_recording_both_hands_from_osc_makes_a_two_hand_log(addon, scene, tmp_path):
    from handsculpt.logs import read_hands

    settings, sender = connect_osc(addon, scene)
    live = addon.live
    grids0 = pair_grids(0.0)
    path = tmp_path / "both.hslog"
    with sender:
        for hand in HANDS:
            sender.send_grid(grids0[hand], hand=hand)
        assert tick_until(addon, lambda: len(live.session().feed.grids(time.monotonic(), drain=False)) == 2)
        assert bpy.ops.handsculpt.record(filepath=str(path)) == {'FINISHED'}
        for _ in range(3):
            for hand in HANDS:
                sender.send_grid(grids0[hand], hand=hand)
        assert tick_until(addon, lambda: live.session().recorder.samples_recorded >= 6)
        assert bpy.ops.handsculpt.stop_recording() == {'FINISHED'}
    logs = read_hands(path)
    assert tuple(logs) == HANDS and settings.log_path == str(path)
    for hand in HANDS:
        assert logs[hand].header["hand_model"]["handedness"] == hand
        assert len(logs[hand].times) >= 3


# --- the camera: a stand-in tracker sending both hands ------------------------------------------

CAMERA_STANDIN = """
import argparse, sys, time
import numpy as np
from handsculpt.devices.osc import OscSender

parser = argparse.ArgumentParser()
for option in ("--video", "--osc", "--hands"):
    parser.add_argument(option)
args, _ = parser.parse_known_args()         # the rest: as the real tracker's (not needed here)
with open(args.video + ".argv", "w") as fh:
    fh.write(" ".join(sys.argv[1:]))
grids = np.load(args.video)
host, port = args.osc.rsplit(":", 1)
sender = OscSender(host, int(port))
while True:
    for k, hand in enumerate(("left", "right")):
        sender.send_grid(grids[k], hand=hand)
    sender.send_camera_status(25.0, 1.0, 10.0, True)
    time.sleep(0.02)
"""


def test_the_camera_sends_both_hands(addon, scene, tmp_path, monkeypatch):
    script = tmp_path / "standin.py"
    script.write_text(CAMERA_STANDIN)
    camera = sys.modules[addon.name + ".feeds.tracker_process"]
    monkeypatch.setattr(camera, "TRACKER_PREFIX", [sys.executable, str(script)])
    grids0 = pair_grids(0.0)
    clip = tmp_path / "two.npy"
    np.save(clip, np.stack([grids0["left"], grids0["right"]]))
    settings = both_hands(scene, 'CAMERA')
    settings.camera_input, settings.camera_video = 'VIDEO', str(clip)
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    live = addon.live
    try:
        pair = live.session().feed
        assert tick_until(addon, lambda: len(pair.grids(0.0, drain=False)) == 2, timeout=10.0)
        argv = (tmp_path / "two.npy.argv").read_text().split()
        assert argv[argv.index("--hands") + 1] == "both" and "--hand" not in argv
        for hand in HANDS:
            np.testing.assert_allclose(pair.grids(0.0, drain=False)[hand], grids0[hand], atol=1e-3)
        obj = sphere_between(grids0)
        bind_selected()
        assert bound_hands(obj) == HANDS
        assert tick_until(addon, lambda: "camera" in settings.status_message)
    finally:
        live.disconnect()
    assert camera._running == set()


# --- the panel, drawn into a recording layout ---------------------------------------------------

class Layout:
    """Stands in for Blender's UILayout (which needs a window): records what is drawn, and
    checks each property against the data's RNA and each operator against bpy.types."""

    def __init__(self, log: list):
        self.log = log

    def __getattr__(self, name):               # use_property_split, active, alert, scale_y...
        return None

    def _child(self, *args, **kwargs):
        return Layout(self.log)

    row = column = box = split = _child

    def separator(self, *args, **kwargs):
        pass

    def label(self, text="", **kwargs):
        self.log.append(("label", text))

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties.keys(), (data, name)
        self.log.append(("prop", type(data).__name__, name))

    def operator(self, idname, **kwargs):
        group, op = idname.split(".")
        assert hasattr(bpy.types, f"{group.upper()}_OT_{op}"), idname
        self.log.append(("operator", idname, kwargs.get("text")))
        return type("Op", (), {})()           # the operator's properties, set by the panel


def draw_panels(context) -> list:
    log: list = []
    for name in ("VIEW3D_PT_handsculpt", "VIEW3D_PT_handsculpt_source",
                 "VIEW3D_PT_handsculpt_binding"):
        panel = getattr(bpy.types, name)
        panel.draw(type("Panel", (), {"layout": Layout(log)})(), context)
    return log


@pytest.mark.parametrize("source", ['SIMULATED', 'GLOVE', 'OSC', 'CAMERA', 'LOG'])
def test_the_panel_draws_a_box_per_hand(addon, scene, source):
    settings = scene.handsculpt
    settings.source = source
    if source == 'GLOVE':
        settings.tracker = 'FASTRAK'
    log = draw_panels(bpy.context)
    assert ("label", "Left hand") not in log and ("prop", "HandSculptHand", "enabled") in log
    settings.left.enabled = True
    if source == 'SIMULATED':
        obj = sphere_between(pair_grids(0.0))
        bind_selected()
    log = draw_panels(bpy.context)
    labels = [entry[1] for entry in log if entry[0] == "label"]
    assert "Left hand" in labels and "Right hand" in labels
    clutches = [entry for entry in log if entry[0] == "operator" and entry[2] in ("Engage",
                                                                                  "Release")]
    assert len(clutches) == 2
    assert ("prop", "HandSculptHand", "center_distance_mm") in log
    assert ("prop", "HandSculptSettings", "blend_rule") in log
    if source == 'SIMULATED':
        assert f"{obj.name}: bound to left, right" in labels
        assert any(label.startswith("Centre: HandSculpt") for label in labels)
    if source == 'GLOVE':
        assert ("prop", "HandSculptHand", "glove_port") in log
        assert ("prop", "HandSculptHand", "tracker_station") in log
    if source == 'LOG':
        assert ("prop", "HandSculptHand", "log_path") in log
