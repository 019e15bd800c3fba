"""The trackers people own, live in the add-on (issue 23), inside the real bpy module: the Leap
service's WebSocket and a VMC sender, each from its real emulator over loopback, through the
Source menu's entry and Connect. A bound sphere follows the hand exactly as the core deforms it
for the grid the receiver made (the oracle: hs.bind / hs.deform on the rest positions); both
hands arrive through the pair feed; an emulator killed and restarted mid-session is reconnected
to with nothing raised into Blender; a recording holds what was received.
"""

from __future__ import annotations

import contextlib
import functools
import time
from pathlib import Path

from test_addon import (ATOL, MM, Oracle, add_sphere, bind_selected, dev_addon,  # noqa: I001
                        evaluated_positions, moved, palm_center_mm, rest_positions, scene,
                        tick_until)

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from handsculpt.hand import HandModel  # noqa: E402
from handsculpt.joint_layouts import joints_to_grid  # noqa: E402
from handsculpt.logs import read_hands  # noqa: E402
from handsculpt.logs.importers.leap import import_leap  # noqa: E402
import polling  # noqa: E402

RECORDINGS = Path(__file__).resolve().parent.parent / "data" / "recordings" / "leap-playback"
IMPORTED_FIXTURES = (scene,)
pytestmark = pytest.mark.timeout(180)


@pytest.fixture(scope="module")
def addon():
    with dev_addon("live-trackers", "HandSculpt live trackers") as added:
        yield added


@pytest.fixture(scope="module")
def grab_log():
    """The shared Leap recording `grab` as a joints log (one right hand)."""
    logs = import_leap(RECORDINGS / "grab.json.lz")
    return max(logs, key=len)


def _source(addon):
    return addon.live.session().feed.live.rig.glove


_wait = functools.partial(polling.wait_until, timeout=10.0)


def _bind_sphere_to(scene, grid, hand: str):
    """A sphere in front of the palm of `grid` (anchor mm), bound; its oracle."""
    sign = HandModel(handedness=hand).palm_sign
    centre = palm_center_mm(grid, sign, d_c=70.0) * MM
    obj = add_sphere(location=centre, radius=0.03, scale=1.0)
    rest = rest_positions(obj)
    bind_selected()
    return obj, Oracle(obj, scene.handsculpt.anchor, grid, rest, palm_sign=sign)


# --- VMC --------------------------------------------------------------------------------------

@contextlib.contextmanager
def vmc_connected(addon, scene, hands: tuple[str, ...] = ("right",)):
    settings = scene.handsculpt
    settings.source, settings.vmc_port = 'VMC', 0         # any free port
    if len(hands) > 1:
        settings.left.enabled = True          # the scene's hand is the right one
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    source = _source(addon)
    assert source.wait_listening(2.0)
    try:
        yield source
    finally:
        assert bpy.ops.handsculpt.disconnect() == {'FINISHED'}


def test_vmc_drives_a_bound_mesh(addon, scene, grab_log):
    from handsculpt.emulate.vmc import VmcEmulator

    with vmc_connected(addon, scene) as source, contextlib.ExitStack() as stack:
        emulator = stack.enter_context(VmcEmulator(grab_log, port=source.port))
        emulator.send(0)
        assert _wait(lambda: source.latest("right") is not None)
        grid0 = source.latest_grid("right")
        obj, oracle = _bind_sphere_to(scene, grid0, "right")
        for frame in (len(emulator.frames) // 2, len(emulator.frames) - 1):
            count = source.stats.samples
            emulator.send(frame)
            assert _wait(lambda: source.stats.samples > count)
            grid = source.latest_grid("right")
            np.testing.assert_allclose(grid, joints_to_grid(
                source.latest("right").joints, "mediapipe21"))
            expected = oracle.positions(grid)
            assert tick_until(addon, lambda: moved(evaluated_positions(obj), expected) < ATOL)
            assert moved(expected, oracle.rest) > 1.0 * MM     # the hand really moved it
        assert "refused" not in scene.handsculpt.status_message


def _two_hand_log(log, tmp_path):
    """The grab hand and its mirror image (x negated: a left hand) as one two-hand log."""
    from handsculpt.logs import GloveLog, write_hands

    mirrored = log.joints * np.array([-1.0, 1.0, 1.0])
    hands = {"left": GloveLog(header={**log.header, "hand": "left",
                                      "hand_model": {"handedness": "left"}},
                              times=log.times, joints=mirrored),
             "right": log}
    path = tmp_path / "both.hslog"
    write_hands(hands, path)
    return path


def test_vmc_both_hands_and_a_recording(addon, scene, grab_log, tmp_path):
    from handsculpt.emulate.vmc import VmcEmulator

    path = _two_hand_log(grab_log, tmp_path)
    with vmc_connected(addon, scene, ("left", "right")) as source, \
            VmcEmulator(path, port=source.port) as emulator:
        feed = addon.live.session().feed
        assert feed.hands == ("left", "right") and feed.records_two_hands
        emulator.send(0)
        assert _wait(lambda: set(source.hands_seen) == {"left", "right"})
        grids = feed.grids(time.monotonic())
        for hand in ("left", "right"):
            np.testing.assert_array_equal(grids[hand], source.latest_grid(hand))
        np.testing.assert_allclose(grids["left"][..., 0], -grids["right"][..., 0], atol=1e-3)
        take = tmp_path / "take.hslog"
        assert bpy.ops.handsculpt.record(filepath=str(take)) == {'FINISHED'}
        for frame in range(1, 11):
            emulator.send(frame)
        assert _wait(lambda: source.stats.samples >= 2 * 11)
        tick_until(addon, lambda: False, timeout=0.3)
        assert bpy.ops.handsculpt.stop_recording() == {'FINISHED'}
    recorded = read_hands(take)
    assert set(recorded) == {"left", "right"}
    for hand, log in recorded.items():
        assert len(log) == 10                 # frames 1..10, each hand's, nothing lost
        want = emulator.joints[hand][1:11]
        tips = [4, 8, 12, 16, 20]             # placed by the receiver's tip rule
        keep = [j for j in range(21) if j not in tips]
        np.testing.assert_allclose(log.joints[:, keep], want[:, keep], atol=1e-2)


def test_vmc_sender_gone_and_back(addon, scene, grab_log):
    """A sender that stops (the app closed) and comes back on the same port: nothing raised,
    the status says how long it has been silent, the hand moves again."""
    from handsculpt.emulate.vmc import VmcEmulator

    with vmc_connected(addon, scene) as source:
        with VmcEmulator(grab_log, port=source.port) as emulator:
            emulator.send(0)
            assert _wait(lambda: source.latest("right") is not None)
        tick_until(addon, lambda: False, timeout=0.2)
        source.SILENCE_S = getattr(source, "SILENCE_S", 1.0)
        assert _wait(lambda: (addon.live.tick() or True) and
                     "no frames" in scene.handsculpt.status_message, timeout=15.0), \
            scene.handsculpt.status_message
        count = source.stats.samples
        with VmcEmulator(grab_log, port=source.port) as emulator:
            emulator.send(5)
            assert _wait(lambda: source.stats.samples > count)
        assert tick_until(addon, lambda: "no frames" not in scene.handsculpt.status_message)


# --- Leap ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def grab_frames():
    from handsculpt.emulate.leap import load_frames

    return [f for f in load_frames(RECORDINGS / "grab.json.lz") if f.get("hands")]


@contextlib.contextmanager
def leap_connected(addon, scene, emulator, hands: tuple[str, ...] = ("right",)):
    settings = scene.handsculpt
    settings.source, settings.leap_port = 'LEAP', emulator.port
    if len(hands) > 1:
        settings.left.enabled = True
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}
    try:
        assert emulator.wait_clients(1, timeout=10.0)
        yield _source(addon)
    finally:
        assert bpy.ops.handsculpt.disconnect() == {'FINISHED'}


def test_leap_drives_a_bound_mesh(addon, scene, grab_frames, grab_log):
    import json

    from handsculpt.emulate.leap import LeapEmulator

    imported = {round(float(t) * 1e6): j for t, j in zip(grab_log.times, grab_log.joints)}
    with LeapEmulator([], port=0) as emulator, leap_connected(addon, scene, emulator) as source:
        def send(frame):
            count = source.stats.samples
            assert emulator.send_raw(json.dumps(frame)) == 1
            assert _wait(lambda: source.stats.samples > count)
            sample = source.latest("right")
            # The live joints are the importer's for the same frame.
            np.testing.assert_allclose(sample.joints, imported[frame["timestamp"]], atol=1e-9)
            return source.latest_grid("right")

        grid0 = send(grab_frames[0])
        obj, oracle = _bind_sphere_to(scene, grid0, "right")
        for frame in (grab_frames[len(grab_frames) // 2], grab_frames[-1]):
            expected = oracle.positions(send(frame))
            assert tick_until(addon, lambda: moved(evaluated_positions(obj), expected) < ATOL)
            assert moved(expected, oracle.rest) > 1.0 * MM
        assert emulator.received[:2] == [{"enableGestures": False}, {"background": True}]


def test_leap_both_hands(addon, scene, grab_frames):
    import json

    from handsculpt.emulate.leap import LeapEmulator, mirrored

    frames = mirrored(grab_frames[:3])
    with LeapEmulator([], port=0) as emulator, \
            leap_connected(addon, scene, emulator, ("left", "right")) as source:
        feed = addon.live.session().feed
        assert feed.hands == ("left", "right")
        for frame in frames:
            emulator.send_raw(json.dumps(frame))
        assert _wait(lambda: source.stats.samples >= 6)
        grids = feed.grids(time.monotonic())
        assert set(grids) == {"left", "right"}
        np.testing.assert_allclose(grids["left"][..., 0], -grids["right"][..., 0], atol=1e-9)
        np.testing.assert_allclose(grids["left"][..., 1:], grids["right"][..., 1:], atol=1e-9)


def test_leap_one_hand_is_the_scenes_hand(addon, scene, grab_frames):
    """One hand on (the right), both in view: the feed gives the right hand, though each frame's
    left hand arrives after it."""
    import json

    from handsculpt.emulate.leap import LeapEmulator, mirrored

    frames = mirrored(grab_frames[:3])
    with LeapEmulator([], port=0) as emulator, leap_connected(addon, scene, emulator) as source:
        feed = addon.live.session().feed
        assert feed.hands == ("right",)
        for frame in frames:
            emulator.send_raw(json.dumps(frame))
        assert _wait(lambda: source.stats.samples >= 6)
        assert source.latest().hand == "left"         # the newest of all is the other hand
        grids = feed.grids(time.monotonic())
        np.testing.assert_array_equal(grids["right"], source.latest_grid("right"))


def test_leap_service_killed_and_restarted(addon, scene, grab_frames):
    """The service goes away mid-session and comes back on its port: the status says so,
    nothing is raised into Blender, the client reconnects and the hand moves again."""
    from handsculpt.emulate.leap import LeapEmulator

    emulator = LeapEmulator(grab_frames, port=0, loop=True).start()
    port = emulator.port
    try:
        with leap_connected(addon, scene, emulator) as source:
            assert _wait(lambda: source.stats.samples > 5)
            assert tick_until(addon, lambda: "samples/s" in scene.handsculpt.status_message), \
                scene.handsculpt.status_message
            emulator.stop()
            assert _wait(lambda: not source.stats.connected)
            assert tick_until(addon, lambda: "not connected" in scene.handsculpt.status_message
                              or "LeapSource" in scene.handsculpt.status_message,
                              timeout=5.0), scene.handsculpt.status_message
            emulator = LeapEmulator(grab_frames, port=port, loop=True).start()
            count = source.stats.samples
            assert _wait(lambda: source.stats.connected and source.stats.samples > count + 5,
                         timeout=20.0), source.stats
            assert source.stats.reconnects >= 1
            assert tick_until(addon, lambda: "samples/s" in scene.handsculpt.status_message,
                              timeout=5.0), scene.handsculpt.status_message
            assert addon.live.session() is not None
    finally:
        emulator.stop()
