"""The add-on's Camera source in real bpy: a tracker process, started and stopped by the add-on.

Two trackers. The real one, `handsculpt camera --video` on clips made here (the shared hand
photos; a blank clip), where the camera part is installed: hands and status arrive over OSC, "no
hand" is shown, Disconnect and a file load leave no process. And a stand-in written here, for
what the real one cannot be made to do on cue: a real child process, started by the add-on's own
command line and environment (TRACKER_PREFIX points at it), that speaks the tracker's OSC over
real UDP (`/handsculpt/joints` mediapipe21 in mm, `/handsculpt/camera/status`) and whose "video"
is a .npy file of known hand poses, with files beside it saying what to do next: so a bound mesh
can be checked against the core's answer, and a tracker can die, end, or ignore SIGTERM.
Processes are checked by pid: os.kill(pid, 0) fails and /proc/<pid> is gone once reaped.
"""

from __future__ import annotations

import os
import sys
import textwrap
import threading
import time
from pathlib import Path

# First: it keeps Blender's extensions out of the user's configuration before bpy loads.
from test_addon import (ATOL, Oracle, add_sphere, bind_selected, dev_addon,
                        evaluated_positions, moved, palm_frame_mm, rest_positions)

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from recordings import PHOTOS  # noqa: E402

from handsculpt.hand import HandModel, gesture_angles  # noqa: E402
from handsculpt.joint_layouts import joints_to_grid  # noqa: E402

# Seconds the stand-in and the add-on get for each step on loopback.
WAIT_S = 5.0
# The figures the stand-in reports, exactly representable in float32.
FPS, DETECTION, LATENCY_MS = 25.0, 0.75, 12.5

STANDIN = textwrap.dedent("""
    import argparse, os, signal, sys, time
    import numpy as np
    from handsculpt.devices.osc import OscSender

    parser = argparse.ArgumentParser()
    parser.add_argument("--device", type=int)
    parser.add_argument("--video")
    parser.add_argument("--osc")
    parser.add_argument("--mirror", action="store_true")
    parser.add_argument("--no-mirror", action="store_true")
    parser.add_argument("--hand")
    parser.add_argument("--exit-with-stdin", action="store_true")
    args = parser.parse_args()
    video = args.video
    if video.endswith("stubborn.npy"):       # before .argv says it runs: the test then signals
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    with open(video + ".argv", "w") as fh:
        fh.write(" ".join(sys.argv[1:]))
    if video.endswith("die.npy"):
        print("reading frames", flush=True)
        print("error: cannot open the camera", file=sys.stderr)
        sys.exit(3)
    if video.endswith("end.npy"):
        print("handsculpt camera: 12 frames, a hand found in 12", flush=True)
        sys.exit(0)
    poses = np.load(video)
    host, port = args.osc.rsplit(":", 1)
    sender = OscSender(host, int(port))
    last_status = 0.0
    while True:
        hand = not os.path.exists(video + ".nohand")
        if hand:
            sender.send_joints(poses[1 if os.path.exists(video + ".go") else 0], "mediapipe21")
        now = time.monotonic()
        if now - last_status > 0.1:
            sender.send_camera_status(%r, %r, %r, hand)
            last_status = now
        time.sleep(0.02)
""" % (FPS, DETECTION, LATENCY_MS))


def joints21(blend: float) -> np.ndarray:
    """(21, 3) mm MediaPipe-order joints of the right model hand, flat (0) to grasp (1)."""
    flat = gesture_angles("flat")
    grid = HandModel("right").grid(flat + blend * (gesture_angles("grasp") - flat))
    return np.concatenate([np.zeros((1, 3)), grid[:, 1:].reshape(20, 3)])


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return not Path(f"/proc/{pid}").exists()
    return False


@pytest.fixture(scope="module")
def addon():
    with dev_addon("dev-camera", "HandSculpt camera") as added:
        yield added


@pytest.fixture
def camera(addon, tmp_path, monkeypatch):
    """The add-on's camera module, its tracker the stand-in."""
    script = tmp_path / "standin_tracker.py"
    script.write_text(STANDIN)
    module = sys.modules[addon.name + ".feeds.tracker_process"]
    monkeypatch.setattr(module, "TRACKER_PREFIX", [sys.executable, str(script)])
    return module


@pytest.fixture
def scene(addon, camera):
    bpy.ops.wm.read_homefile(use_empty=True)
    yield bpy.context.scene
    addon.live.stop_all()
    assert camera._running == set()


def video(tmp_path: Path, name: str = "poses.npy") -> Path:
    path = tmp_path / name
    np.save(path, np.stack([joints21(0.0), joints21(0.875)]))
    return path


def connect_camera(scene, path: Path, mirror: bool = False):
    settings = scene.handsculpt
    settings.source, settings.camera_input = 'CAMERA', 'VIDEO'
    settings.camera_video, settings.camera_mirror = str(path), mirror
    assert bpy.ops.handsculpt.connect() == {'FINISHED'}


def tick_until(addon, predicate, timeout=WAIT_S):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        addon.live.tick()
        if predicate():
            return True
        time.sleep(0.01)
    return False


def test_camera_source_drives_a_mesh_shows_the_status_and_disconnect_reaps(addon, scene,
                                                                           tmp_path):
    settings = scene.handsculpt
    path = video(tmp_path)
    connect_camera(scene, path)
    hand = addon.live.session().feed.live
    pid, osc = hand.process.pid, hand.rig.glove
    assert hand.process.alive()
    # Its command line: this Python, the video, the add-on's own free loopback port, no mirror.
    assert hand.process.argv[0] == sys.executable
    assert tick_until(addon, lambda: Path(str(path) + ".argv").exists())
    assert Path(str(path) + ".argv").read_text().split() == \
        ["--video", str(path), "--osc", f"127.0.0.1:{osc.port}", "--no-mirror",
         "--hand", scene.handsculpt.handedness, "--exit-with-stdin"]
    assert osc.port != 0 and osc.host == "127.0.0.1"
    assert tick_until(addon, lambda: osc.latest() is not None)

    obj = add_sphere()
    rest = rest_positions(obj)
    bind_selected()                           # at pose 0, the only one sent so far
    grid0 = joints_to_grid(joints21(0.0).astype(np.float32).astype(np.float64), "mediapipe21")
    oracle = Oracle(obj, settings.anchor, grid0, rest)
    Path(str(path) + ".go").touch()           # now pose 1
    grid1 = joints_to_grid(joints21(0.875).astype(np.float32).astype(np.float64), "mediapipe21")
    expected = oracle.positions(grid1)
    assert moved(expected, rest) > 0.002
    assert tick_until(addon, lambda: moved(evaluated_positions(obj), expected) < ATOL)
    figures = f"camera {FPS:.0f} fps · {100 * DETECTION:.0f}% detected · {LATENCY_MS:.0f} ms"
    assert tick_until(addon, lambda: settings.status_message == f"Live · {figures}"), \
        settings.status_message
    # The joints' rate (the stand-in sends about 50 a second), from the OscHand.
    assert tick_until(addon, lambda: settings.status_rate_hz > 10), settings.status_rate_hz

    # No hand: the status says so, the mesh holds its last shape.
    Path(str(path) + ".nohand").touch()
    assert tick_until(addon, lambda: settings.status_message.endswith(" · no hand")), \
        settings.status_message
    held = evaluated_positions(obj)
    np.testing.assert_allclose(held, expected, atol=ATOL)
    tick_until(addon, lambda: False, timeout=0.3)
    np.testing.assert_array_equal(evaluated_positions(obj), held)

    assert bpy.ops.handsculpt.disconnect() == {'FINISHED'}
    assert gone(pid)
    assert addon.live.session() is None
    assert not any(t.name.startswith("handsculpt-") and t.is_alive()
                   for t in threading.enumerate())


def test_recording_the_camera_gives_a_joints_log_of_the_hand_shown(addon, scene, tmp_path):
    from handsculpt.logs import read_log

    scene.handsculpt.handedness = 'left'
    connect_camera(scene, video(tmp_path))
    osc = addon.live.session().feed.live.rig.glove
    assert tick_until(addon, lambda: osc.latest() is not None)
    path = tmp_path / "camera.hslog"
    assert bpy.ops.handsculpt.record(filepath=str(path)) == {'FINISHED'}
    tick_until(addon, lambda: False, timeout=0.3)
    assert bpy.ops.handsculpt.stop_recording() == {'FINISHED'}
    log = read_log(path)
    assert log.kind == "joints" and log.layout == "mediapipe21" and len(log) >= 5
    assert log.header["hand_model"]["handedness"] == "left"
    np.testing.assert_array_equal(log.joints[-1], joints21(0.0).astype(np.float32))


def test_a_file_load_and_unregister_stop_the_tracker(addon, scene, tmp_path, camera):
    path = video(tmp_path)
    connect_camera(scene, path, mirror=True)
    pid = addon.live.session().feed.live.process.pid
    assert "--mirror" in addon.live.session().feed.live.process.argv
    bpy.ops.wm.read_homefile(use_empty=True)          # load_pre stops the session
    assert gone(pid) and camera._running == set()

    connect_camera(bpy.context.scene, path)
    pid = addon.live.session().feed.live.process.pid
    addon.disable()
    try:
        assert gone(pid)
    finally:
        addon.enable()
    assert sys.modules[addon.name + ".feeds.tracker_process"]._running == set()


def test_a_tracker_that_dies_is_an_error_with_its_last_line(addon, scene, tmp_path):
    settings = scene.handsculpt
    connect_camera(scene, video(tmp_path, "die.npy"))
    pid = addon.live.session().feed.live.process.pid
    message = "camera tracker exited with code 3: error: cannot open the camera"
    assert tick_until(addon, lambda: settings.status_message == message), \
        settings.status_message
    assert gone(pid)                          # reaped by poll(), nothing left to stop
    assert bpy.ops.handsculpt.disconnect() == {'FINISHED'}
    # The end of a video is no error, and says what the tracker's summary said.
    connect_camera(scene, video(tmp_path, "end.npy"))
    message = "camera tracker ended: handsculpt camera: 12 frames, a hand found in 12"
    assert tick_until(addon, lambda: settings.status_message == message), \
        settings.status_message


def test_stop_kills_a_tracker_that_ignores_sigterm(camera, tmp_path):
    path = video(tmp_path, "stubborn.npy")
    process = camera.TrackerProcess(
        camera.tracker_argv(camera.CameraConfig(video=str(path)), 9)).start()
    deadline = time.monotonic() + WAIT_S       # SIGTERM is ignored once the script says so
    while not Path(str(path) + ".argv").exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert process.alive() and camera._running == {process}
    started = time.monotonic()
    assert process.stop(timeout=0.5) == -9    # killed after the wait
    assert 0.5 <= time.monotonic() - started < 3.0
    assert gone(process.pid) and camera._running == set()
    assert process.stop() == -9               # idempotent
    # What atexit runs at Blender's exit: every tracker still running is stopped.
    other = camera.TrackerProcess(
        camera.tracker_argv(camera.CameraConfig(video=str(video(tmp_path))), 9)).start()
    camera.stop_all()
    assert gone(other.pid) and camera._running == set()


def test_connect_refuses_clearly_where_the_camera_part_is_missing(addon, scene, camera,
                                                                  monkeypatch, tmp_path):
    monkeypatch.setattr(camera, "TRACKER_PREFIX", None)
    assert camera.tracker_argv(camera.CameraConfig(device=2, mirror=True), 5555) == \
        [sys.executable, "-P", "-m", "handsculpt", "camera", "--device", "2",
         "--osc", "127.0.0.1:5555", "--mirror", "--exit-with-stdin"]
    assert camera.tracker_argv(camera.CameraConfig(video="v.avi", hand="left"), 7)[5:] == \
        ["--video", "v.avi", "--osc", "127.0.0.1:7", "--no-mirror", "--hand", "left",
         "--exit-with-stdin"]
    monkeypatch.setattr(camera, "CAMERA_MODULES", ("cv2", "handsculpt_no_such_module"))
    monkeypatch.setenv(camera.MODEL_ENV, str(tmp_path / "missing.task"))
    camera._parts_cache["time"] = -1.0
    missing = camera.missing_parts()
    assert "handsculpt_no_such_module" in missing
    assert any("missing.task" in m for m in missing)
    scene.handsculpt.source = 'CAMERA'
    with pytest.raises(RuntimeError, match="the camera part is not installed.*"
                                           "handsculpt_no_such_module"):
        bpy.ops.handsculpt.connect()
    assert addon.live.session() is None and camera._running == set()
    camera._parts_cache["time"] = -1.0


def photo_clip(path: Path, hold: int = 30) -> Path:
    """The shared hand photos, letterboxed into 640x480 and each held `hold` frames (MJPG)."""
    import cv2

    photos = sorted(PHOTOS.glob("*.jpg"))
    assert len(photos) == 8, PHOTOS
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (640, 480))
    for photo in photos:
        image = cv2.imread(str(photo))
        scale = min(640 / image.shape[1], 480 / image.shape[0])
        w, h = int(image.shape[1] * scale), int(image.shape[0] * scale)
        frame = np.zeros((480, 640, 3), np.uint8)
        frame[(480 - h) // 2:(480 - h) // 2 + h, (640 - w) // 2:(640 - w) // 2 + w] = \
            cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
        for _ in range(hold):
            writer.write(frame)
    writer.release()
    return path


@pytest.fixture
def real_tracker(camera, monkeypatch):
    """The add-on's camera module with its own tracker, `handsculpt camera`."""
    monkeypatch.setattr(camera, "TRACKER_PREFIX", None)
    camera._parts_cache["time"] = -1.0
    missing = camera.missing_parts()
    assert not missing, f"the camera part is not installed (scripts/setup installs it): {missing}"
    return camera


def test_the_real_tracker_drives_the_camera_source(addon, scene, real_tracker, tmp_path):
    """`handsculpt camera --video` on the photo clip, started by Connect: hands arrive over OSC,
    the status shows its figures, and Disconnect leaves no process."""
    settings = scene.handsculpt
    connect_camera(scene, photo_clip(tmp_path / "photos.avi"))
    hand = addon.live.session().feed.live
    pid, osc = hand.process.pid, hand.rig.glove
    # Loading MediaPipe and its model takes a few seconds.
    assert tick_until(addon, lambda: osc.latest() is not None, timeout=60.0), \
        settings.status_message
    grid = osc.latest_grid()
    assert np.isfinite(grid).all()
    assert tick_until(addon, lambda: " fps · " in settings.status_message, timeout=10.0), \
        settings.status_message
    # A sphere 50 mm in front of the palm the tracker sees, bound to that hand, is deformed as
    # the hand changes from photo to photo (the anchor: hand mm -> metres at the origin).
    center, normal = palm_frame_mm(grid, HandModel(handedness=settings.handedness).palm_sign)
    obj = add_sphere((center + 50.0 * normal) / 1000.0, radius=0.03, scale=1.0)
    rest = rest_positions(obj)
    bind_selected()
    assert tick_until(addon, lambda: moved(evaluated_positions(obj), rest) > 0.001,
                      timeout=60.0), settings.status_message
    assert np.isfinite(evaluated_positions(obj)).all()
    assert bpy.ops.handsculpt.disconnect() == {'FINISHED'}
    assert gone(pid)


def test_the_real_tracker_says_no_hand_and_a_file_load_stops_it(addon, scene, real_tracker,
                                                                tmp_path):
    import cv2

    clip = tmp_path / "blank.avi"
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (320, 240))
    frame = np.full((240, 320, 3), 128, np.uint8)
    for _ in range(900):                      # long enough for a few status messages
        writer.write(frame)
    writer.release()
    settings = scene.handsculpt
    connect_camera(scene, clip)
    pid = addon.live.session().feed.live.process.pid
    assert tick_until(addon, lambda: settings.status_message.endswith(" · no hand"),
                      timeout=60.0), settings.status_message
    assert settings.status_message.startswith("Waiting for the first sample · camera ")
    assert addon.live.session().feed.live.rig.glove.latest() is None     # no joints were sent
    bpy.ops.wm.read_homefile(use_empty=True)
    assert gone(pid) and real_tracker._running == set()
