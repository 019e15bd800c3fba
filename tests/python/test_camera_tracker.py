"""The camera source end to end, on videos made from the shared hand photos: the tracker process
(`handsculpt camera`) in a real subprocess sending to a real OscHand and recording logs that
read back; a video without a hand; the hand lost and found again without a jump; SIGTERM; the
claim the placement rests on (MediaPipe's world landmarks are turned like the camera), checked on
the photos; and two hands in one frame (a photo beside its mirror image), a hand alone, and two
detections of one hand. Needs the camera part (OpenCV, MediaPipe) and the model
(handsculpt/data/hand_landmarker.task or $HANDSCULPT_HAND_MODEL)."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import cv2
import mediapipe  # noqa: F401  (the camera part must be installed: no skipping)
import numpy as np
import pytest
from pythonosc.osc_message import OscMessage

import handsculpt as hs
from handsculpt.camera.hands import Call, resolve
from handsculpt.camera.landmarker import Landmarker
from handsculpt.camera.placement import place_hand, project, reference_length_mm
from handsculpt.camera.source import CameraSource, followed_hands
from handsculpt.devices.osc import OscHand
from handsculpt.handedness import chirality
from handsculpt.hands import HANDS
from handsculpt.joint_layouts import joints_to_grid
from handsculpt.loginfo import describe
from handsculpt.logs import HandsReplay, read_hands, read_log

import camera_video

PYTHONPATH = str(Path(hs.__file__).parent.parent)
SUMMARY = re.compile(r"(\d+) frames, a hand found in (\d+) \(([\d.]+) %\), median latency "
                     r"([\d.]+) ms \(landmarks ([\d.]+) ms\), (\d+) samples")


def tracker(*args, **popen):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [PYTHONPATH, os.environ.get(
        "PYTHONPATH")])))
    return subprocess.Popen([sys.executable, "-m", "handsculpt", "camera", *map(str, args)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **popen)


def finish(process, timeout=120):
    out, err = process.communicate(timeout=timeout)
    assert process.returncode == 0, err[-2000:]
    return out


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    root = tmp_path_factory.mktemp("camera")
    photo = camera_video.photos()[0]
    image, blank = cv2.imread(str(photo)), np.full((512, 512, 3), 128, np.uint8)
    return {"root": root, "photos": camera_video.photo_clip(root / "photos.avi"),
            "blank": camera_video.blank_clip(root / "blank.avi"),
            "gap": camera_video.write_video(root / "gap.avi", [image, blank, image], hold=10)}


def drain_until(source: OscHand, count: int, timeout: float = 2.0) -> list:
    deadline = time.monotonic() + timeout
    received = []
    while time.monotonic() < deadline:
        received += source.drain()
        if len(received) >= count:
            break
        time.sleep(0.02)
    return received


@pytest.fixture(scope="module")
def photo_run(clips):
    """The photo clip through the tracker process (both hands, the default) into a real OscHand
    and a two-hand log."""
    log = clips["root"] / "hand.hslog.gz"
    with OscHand(port=0) as hand:
        assert hand.wait_listening(2.0)
        out = finish(tracker("--video", clips["photos"], "--record", log,
                             "--osc", f"127.0.0.1:{hand.port}"))
        logs = read_hands(log)
        received = drain_until(hand, sum(len(v) for v in logs.values()))
    return {"out": out, "log": log, "logs": logs, "received": received}


def test_photo_clip_through_the_tracker_process(photo_run):
    frames, found, percent, latency, landmarks, samples = SUMMARY.search(
        photo_run["out"]).groups()
    assert int(frames) == 8 * 5
    assert int(found) / int(frames) > 0.8
    assert 0.0 < float(landmarks) <= float(latency) < 500.0
    logs = photo_run["logs"]
    assert list(logs) == list(HANDS)
    assert sum(len(log) for log in logs.values()) == int(samples)
    for hand, log in logs.items():
        assert (log.kind, log.layout, log.units) == ("joints", "mediapipe21", "mm")
        assert log.header["device"] == "camera (MediaPipe)"
        assert log.header["hand_model"]["handedness"] == hand
        assert f"{hand} {len(log)}" in photo_run["out"]
        assert len(log) > 0
        # Times are the video's frame times (30 fps, from 0).
        np.testing.assert_allclose(log.times * 30.0, np.round(log.times * 30.0), atol=1e-3)
        # The hand in front of the camera (z < 0), at a distance a hand in a photo can be.
        assert np.all(log.joints[..., 2] < -200.0) and np.all(log.joints[..., 2] > -5000.0)
        # The header's hand is the hand the geometry shows, wherever the geometry decides.
        decided = chirality(joints_to_grid(log.joints, "mediapipe21"))
        assert set(decided[decided != ""]) <= {hand}
    # The three left-hand photos are frames 0-14, the five right-hand ones 15-39. The left log
    # also has frames of the fifth photo (20-24), the one MediaPipe turns into its mirror image,
    # label and landmarks together (camera.hands): only following one hand keeps them out.
    assert np.all(logs["right"].times > 14.5 / 30.0)
    stray = logs["left"].times[logs["left"].times > 14.5 / 30.0]
    assert np.all((stray > 19.5 / 30.0) & (stray < 24.5 / 30.0))
    assert np.sum(logs["left"].times < 14.5 / 30.0) >= 12
    # The real OscHand got every sample of each hand, as sent (OSC floats are float32).
    received = photo_run["received"]
    for hand, log in logs.items():
        mine = [s for s in received if s.hand == hand]
        assert len(mine) == len(log)
        np.testing.assert_allclose(np.array([s.joints for s in mine]), log.joints, atol=1e-3,
                                   rtol=1e-5)
    assert all(s.layout == "mediapipe21" for s in received)
    assert "status fps" in photo_run["out"]


def test_recorded_hands_have_an_adult_hands_fingers(photo_run):
    info = describe(photo_run["log"])
    assert list(info["per_hand"]) == list(HANDS)
    for hand, per_hand in info["per_hand"].items():
        size = per_hand["hand_size"]
        assert size["all_in_adult_range"], (hand, size["fingers"])
        assert per_hand["handedness"] == {"hand": hand, "source": "data"}


def test_no_hand_gives_no_sample_and_a_no_hand_status(clips):
    log = clips["root"] / "blank.hslog"
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(0.2)
    try:
        out = finish(tracker("--video", clips["blank"], "--record", log, "--osc",
                             f"127.0.0.1:{listener.getsockname()[1]}"))
        messages = []
        while True:
            try:
                messages.append(OscMessage(listener.recv(65536)))
            except socket.timeout:
                break
    finally:
        listener.close()
    assert [m.address for m in messages] == ["/handsculpt/camera/status"] * len(messages)
    assert messages, "no status message"
    fps, detection, latency, hand = messages[-1].params
    assert (detection, hand) == (0.0, 0.0) and fps > 0.0 and latency > 0.0
    assert "ms, no hand" in out and SUMMARY.search(out).group(2) == "0"
    # Following both hands: an empty two-hand log.
    empty = read_hands(log)
    assert list(empty) == list(HANDS) and all(len(v) == 0 for v in empty.values())
    for hand, hand_log in empty.items():
        assert hand_log.header["hand_model"]["handedness"] == hand


def test_a_lost_hand_holds_then_returns_without_a_jump(clips):
    samples = []
    with CameraSource(video=clips["gap"]) as source:
        deadline = time.monotonic() + 60.0
        while not source.ended and time.monotonic() < deadline:
            samples += source.drain()
            time.sleep(0.01)
        samples += source.drain()
        stats = source.camera_stats
    assert stats.frames == 30 and stats.samples == len(samples)
    times = np.array([s.time for s in samples])
    # No sample while the hand is away (frames 10-19), samples before and after.
    assert not np.any((times > 9.5 / 30) & (times < 19.5 / 30))
    before, after = times < 9.5 / 30, times > 19.5 / 30
    assert before.sum() >= 8 and after.sum() >= 8
    joints = np.array([s.joints for s in samples])
    # The same photo again: the hand comes back where it was, not from a default pose. (A fresh
    # detection differs from the tracked frames by MediaPipe's own scatter: on this photo the
    # depth goes from 1096 to 1323 mm between frames, ~20 %, in the old single landmarker's
    # frames as in camera.landmarker's; a default pose would be a metre off.)
    depth = -joints[before][-1][:, 2].mean()
    for held in (joints[before][-1], joints[before].mean(axis=0)):
        assert np.linalg.norm(joints[after][0] - held, axis=1).mean() < 0.25 * depth
    assert source.handedness in ("left", "right")


def test_sigterm_ends_cleanly_with_the_log_closed(clips):
    log = clips["root"] / "term.hslog.gz"
    long_clip = camera_video.photo_clip(clips["root"] / "long.avi", hold=60)
    process = tracker("--video", long_clip, "--record", log, "--osc", "127.0.0.1:9")
    line = process.stdout.readline()
    while line and not line.startswith("status"):
        line = process.stdout.readline()
    process.send_signal(signal.SIGTERM)
    out = finish(process)
    frames = int(SUMMARY.search(out).group(1))
    assert 0 < frames < 8 * 60
    recorded = read_hands(log).values()
    assert not any(r.truncated for r in recorded) and sum(len(r) for r in recorded) > 0


def test_max_frames(clips):
    out = finish(tracker("--video", clips["photos"], "--max-frames", 7, "--osc", "127.0.0.1:9",
                         "--quiet"))
    assert SUMMARY.search(out).group(1) == "7"


def test_bad_video_is_a_clear_error(tmp_path):
    process = tracker("--video", tmp_path / "none.avi")
    out, err = process.communicate(timeout=60)
    assert process.returncode == 2 and "none.avi: no such video file" in err


def test_world_landmarks_are_camera_aligned_on_the_photos():
    """The placement solves for a translation only. On each photo, the placed world landmarks
    project onto the image landmarks within a few percent of the hand's size in the image, and
    MediaPipe's label agrees with the geometry wherever the geometry decides."""
    with Landmarker(hands=1) as landmarker:
        for k, photo in enumerate(camera_video.photos()):
            rgb = cv2.cvtColor(camera_video.letterbox(cv2.imread(str(photo))), cv2.COLOR_BGR2RGB)
            found = []
            for repeat in range(3):          # VIDEO mode: a new photo may need a frame
                found = landmarker.detect(rgb, k + repeat / 30.0)
                if found:
                    break
            assert found, photo.name
            detection = found[0]
            size = (rgb.shape[1], rgb.shape[0])
            placed = place_hand(detection.world, detection.image, size,
                                skeleton_mm=reference_length_mm())
            pixels = detection.image[:, :2] * size
            error = np.linalg.norm(project(placed, size) * size - pixels, axis=1)
            span = np.linalg.norm(pixels.max(axis=0) - pixels.min(axis=0))
            assert np.sqrt(np.mean(error ** 2)) < 0.08 * span, photo.name
            geometry = str(chirality(joints_to_grid(placed, "mediapipe21")))
            assert geometry in ("", detection.label.lower()), photo.name


def test_an_existing_log_is_refused_before_anything_starts(tmp_path):
    log = tmp_path / "kept.hslog"
    log.write_text("keep me")
    process = tracker("--video", tmp_path / "none.avi", "--record", log)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 2 and "kept.hslog: the log exists already" in err
    assert log.read_text() == "keep me"


def not_a_model(path: Path) -> Path:
    """A zip archive (as a .task is) without the models in it."""
    import zipfile
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("readme.txt", "not a model")
    return path


@pytest.mark.parametrize("option, value, message", [
    ("--fov", "-5", "argument --fov: expected a number from 1 to 170, got '-5'"),
    ("--fov", "200", "argument --fov: expected a number from 1 to 170"),
    ("--fov", "nan", "argument --fov: expected a number from 1 to 170, got 'nan'"),
    ("--min-cutoff", "-1", "argument --min-cutoff: expected a number above 0, got '-1'"),
    ("--min-cutoff", "0", "argument --min-cutoff: expected a number above 0"),
    ("--min-cutoff", "inf", "argument --min-cutoff: expected a number above 0"),
    ("--beta", "nan", "argument --beta: expected a number from 0, got 'nan'"),
    ("--model", "{tmp}/none.task", "argument --model: {tmp}/none.task: no such file"),
    ("--model", "/etc/hostname", "/etc/hostname: not a hand landmarker model"),
    ("--model", "{zip}", "{zip}: not a hand landmarker model (No file with name"),
    ("--osc", "nohost.invalid:9400", "argument --osc: nohost.invalid:9400: unknown host "
                                     "'nohost.invalid'"),
    ("--osc", "999.1.1.1:9400", "unknown host '999.1.1.1'"),
    ("--max-frames", "-5", "argument --max-frames: expected a whole number of frames, 1 or "
                           "more, got '-5'"),
    ("--max-frames", "0", "argument --max-frames: expected a whole number of frames"),
])
def test_a_bad_option_is_a_usage_error_and_leaves_no_log(clips, tmp_path, option, value,
                                                         message):
    """Exit 2 with one line naming the option, no traceback, and no log: so the same --record
    then works (a bad --fov used to leave an empty log that refused it)."""
    zipped = not_a_model(tmp_path / "other.task")
    fill = {"tmp": tmp_path, "zip": zipped}
    log = tmp_path / "take.hslog"
    process = tracker("--video", clips["photos"], "--record", log, option,
                      value.format(**fill))
    out, err = process.communicate(timeout=120)
    assert process.returncode == 2, err[-2000:]
    assert message.format(**fill) in err and "Traceback" not in err, err[-2000:]
    assert not log.exists()
    finish(tracker("--video", clips["photos"], "--record", log, "--max-frames", 3, "--quiet"))
    assert sum(len(r) for r in read_hands(log).values()) > 0


def test_following_the_right_hand(clips):
    log = clips["root"] / "right.hslog"
    out = finish(tracker("--video", clips["photos"], "--record", log, "--hand", "right",
                         "--quiet"))
    recorded = read_log(log)
    assert recorded.header["hand_model"]["handedness"] == "right" == recorded.header["hand"]
    assert recorded.header["handedness_source"] == "declared"
    # The five right-hand photos are frames 15-39 (the clip is in name order: call, four, none,
    # rock, two each; call and the first four are left hands).
    assert len(recorded) >= 15 and np.all(recorded.times >= 14.5 / 30.0)
    decided = chirality(joints_to_grid(recorded.joints, "mediapipe21"))
    assert set(decided[decided != ""]) <= {"right"}
    assert int(SUMMARY.search(out).group(6)) == len(recorded)


# A parent that starts the tracker with a pipe on its stdin (its output to a file, so that only
# the stdin pipe ties it to the parent), says its pid once it runs, then waits to be killed.
PARENT = """
import os, subprocess, sys, time
out = open(sys.argv[1], "w")
child = subprocess.Popen(sys.argv[2:], stdin=subprocess.PIPE, stdout=out, stderr=out)
while os.path.getsize(sys.argv[1]) == 0:
    time.sleep(0.02)
print(child.pid, flush=True)
time.sleep(600)
"""


def _gone(pid: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                if fh.read().split()[2] == "Z":     # a zombie has exited (init reaps it)
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False


def test_a_parent_killed_with_sigkill_leaves_no_tracker_with_exit_with_stdin(clips):
    """The add-on starts the tracker with --exit-with-stdin and a pipe on its stdin; when the
    parent dies, even by SIGKILL where no handler runs, the kernel closes the pipe and the
    tracker stops. Without the flag the same tracker outlives its parent (the control)."""
    long_clip = camera_video.blank_clip(clips["root"] / "long-blank.avi", frames=3000)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [PYTHONPATH, os.environ.get(
        "PYTHONPATH")])))
    base = [sys.executable, "-m", "handsculpt", "camera", "--video", str(long_clip), "--osc",
            "127.0.0.1:9"]
    pids = {}
    for flag in (True, False):
        output = clips["root"] / f"tracker-{flag}.txt"
        parent = subprocess.Popen([sys.executable, "-c", PARENT, str(output), *base,
                                   *(["--exit-with-stdin"] if flag else [])],
                                  stdout=subprocess.PIPE, text=True, env=env)
        with parent.stdout:
            pids[flag] = int(parent.stdout.readline())
        parent.kill()
        parent.wait()
    try:
        assert _gone(pids[True], timeout=10.0), "the tracker outlived its killed parent"
        assert not _gone(pids[False], timeout=1.0)
    finally:
        for pid in pids.values():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


# --- two hands -----------------------------------------------------------------------------------

# The shared photo used for two hands in one frame: a right hand whose curled fingers decide its
# chirality (rock), found beside its own mirror image (which is then a left hand).
TWO_HAND_PHOTO = 6
PAIR_SIZE = (1024, 512)


@pytest.fixture(scope="module")
def two_hand_clips(clips):
    """pair: the photo (left half of the frame) beside its mirror image (right half), then the
    photo alone (its mirror blacked out), then the pair again, 8 frames each; same: the photo
    twice, unmirrored (two detections of one right hand)."""
    photo = camera_video.letterbox(cv2.imread(str(camera_video.photos()[TWO_HAND_PHOTO])))
    pair = np.concatenate([photo, photo[:, ::-1]], axis=1)
    alone = np.concatenate([photo, np.zeros_like(photo)], axis=1)
    same = np.concatenate([photo, photo], axis=1)
    root = clips["root"]
    return {"pair": camera_video.write_video(root / "pair.avi", [pair, alone, pair], hold=8,
                                             size=PAIR_SIZE),
            "same": camera_video.write_video(root / "same.avi", [same], hold=8, size=PAIR_SIZE)}


def test_two_hands_in_one_frame_are_sent_and_recorded_each_with_its_id(two_hand_clips, clips):
    log = clips["root"] / "both.hslog.gz"
    with OscHand(port=0) as receiver:
        assert receiver.wait_listening(2.0)
        out = finish(tracker("--video", two_hand_clips["pair"], "--record", log,
                             "--osc", f"127.0.0.1:{receiver.port}"))
        logs = read_hands(log)
        received = drain_until(receiver, sum(len(v) for v in logs.values()))
        assert receiver.hands_seen == HANDS and receiver.stats.corrupt_frames == 0
    left, right = logs["left"], logs["right"]
    assert re.search(rf"(\d+) samples \(left {len(left)}, right {len(right)}\)", out)
    assert "hand (left and right)" in out             # a status line with both hands
    # The right hand is in every frame, the left only while the mirror image is there.
    assert len(right) >= 20
    alone = (left.times > 7.5 / 30) & (left.times < 15.5 / 30)
    assert len(left) >= 12 and not alone.any()
    assert np.any((right.times > 7.5 / 30) & (right.times < 15.5 / 30))
    for hand, recorded in logs.items():
        assert recorded.header["hand_model"]["handedness"] == hand
        decided = chirality(joints_to_grid(recorded.joints, "mediapipe21"))
        assert set(decided) == {hand}, hand        # the shape decides, every frame
        mine = [s for s in received if s.hand == hand]
        assert len(mine) == len(recorded)
        np.testing.assert_allclose(np.array([s.joints for s in mine]), recorded.joints,
                                   atol=1e-3, rtol=1e-5)
    # The frame is its own mirror image about the camera's axis (x -> -x in the camera frame),
    # so the left hand is the right one mirrored, to MediaPipe's scatter (a few % of depth).
    common, li, ri = np.intersect1d(left.times, right.times, return_indices=True)
    assert len(common) >= 12
    mirrored = left.joints[li] * np.array([-1.0, 1.0, 1.0])
    depth = -right.joints[ri][..., 2].mean()
    assert np.linalg.norm(mirrored - right.joints[ri], axis=-1).mean() < 0.08 * depth
    # The log replays as two hands, each at its own samples.
    replay = HandsReplay(log)
    grids = replay.grids_at(common[:3])
    assert replay.hands == HANDS
    for hand, recorded, index in (("left", left, li), ("right", right, ri)):
        np.testing.assert_allclose(grids[hand], joints_to_grid(recorded.joints[index[:3]],
                                                               "mediapipe21"), atol=1e-6)
    # The right hand is the photo as taken, in the image's left half: x < 0.
    assert np.all(right.joints[..., 0].mean(axis=-1) < 0) and np.all(
        left.joints[..., 0].mean(axis=-1) > 0)


def test_two_detections_of_one_hand_keep_one_and_say_so(two_hand_clips, clips):
    out = finish(tracker("--video", two_hand_clips["same"], "--osc", "127.0.0.1:9"))
    frames, found = SUMMARY.search(out).group(1, 2)
    assert re.search(r"8 samples \(left 0, right 8\)", out)
    assert "8 duplicate hands dropped (another detection in the frame was that hand)" in out
    assert re.search(r"status .*, hand \(right\), \d+ duplicate hands? dropped", out)
    # The camera source keeps the same one: one right-hand sample per frame.
    with CameraSource(video=two_hand_clips["same"]) as source:
        deadline = time.monotonic() + 60.0
        samples = []
        while not source.ended and time.monotonic() < deadline:
            samples += source.drain()
            time.sleep(0.01)
        samples += source.drain()
        stats = source.camera_stats
    assert [s.hand for s in samples] == ["right"] * 8 and stats.duplicates == 8
    assert stats.hand_samples == {"right": 8}


def test_following_one_hand_of_two_records_that_hand_alone(two_hand_clips, clips):
    log = clips["root"] / "left-only.hslog"
    with OscHand(port=0, hand="right") as receiver:
        assert receiver.wait_listening(2.0)
        out = finish(tracker("--video", two_hand_clips["pair"], "--record", log,
                             "--hands", "left", "--osc", f"127.0.0.1:{receiver.port}"))
        recorded = read_log(log)
        received = drain_until(receiver, len(recorded))
    assert recorded.header["hand_model"]["handedness"] == "left" == recorded.header["hand"]
    assert recorded.header["handedness_source"] == "declared"
    assert len(recorded) >= 12 and f"{len(recorded)} samples of the left hand" in out
    assert f"{int(SUMMARY.search(out).group(1)) - len(recorded)} frames with the other hand" \
        in out
    assert list(read_hands(log)) == ["left"]
    # Sent with its id: the receiver, whose own hand is right, files them as left.
    assert len(received) == len(recorded) and {s.hand for s in received} == {"left"}


def test_the_two_hand_camera_source_delivers_each_hand_with_its_id(two_hand_clips):
    with CameraSource(video=two_hand_clips["pair"]) as source:
        deadline = time.monotonic() + 60.0
        samples = []
        while not source.ended and time.monotonic() < deadline:
            samples += source.drain()
            time.sleep(0.01)
        samples += source.drain()
        stats = source.camera_stats
    hands = [s.hand for s in samples]
    assert set(hands) == set(HANDS) and stats.samples == len(samples)
    assert stats.hand_samples == {h: hands.count(h) for h in HANDS}
    # Both hands of a frame come one after the other, left first, at one time.
    for first, second in zip(samples, samples[1:]):
        if first.time == second.time:
            assert (first.hand, second.hand) == ("left", "right")
    assert source.handedness in HANDS and source.hands == HANDS


def call(hand, agreed=True, shape=True, index=0):
    return Call(hand, agreed, shape, index)


@pytest.mark.parametrize("calls, kept, dropped", [
    # One per hand: both kept, HANDS order.
    ([call("right", index=0), call("left", index=1)], {"left": 1, "right": 0}, []),
    # The shape that decided beats a label on a flat hand, whatever MediaPipe's order.
    ([call("left", shape=False, index=0), call("left", index=1)], {"left": 1}, [0]),
    # Both decided by shape: the one whose label agreed.
    ([call("right", agreed=False, index=0), call("right", index=1)], {"right": 1}, [0]),
    # Equal evidence: MediaPipe's order (best first).
    ([call("right", index=1), call("right", index=0), call("left", shape=False, index=2)],
     {"left": 2, "right": 0}, [1]),
    ([], {}, []),
])
def test_resolve_keeps_one_detection_per_hand(calls, kept, dropped):
    got, lost = resolve(calls)
    assert list(got) == list(kept) and {h: c.index for h, c in got.items()} == kept
    assert [c.index for c in lost] == dropped


def test_followed_hands():
    assert followed_hands() == HANDS == followed_hands(hands="both")
    assert followed_hands("left") == ("left",) == followed_hands(hands="left")
    assert followed_hands(hands=("right", "left")) == HANDS
    assert followed_hands("right", hands="both") == ("right",)
    for hand, hands, match in (("Left", None, "hand: expected"), (None, "two", "hands: expected"),
                               (None, (), "at least one"),
                               ("left", "right", "not among hands")):
        with pytest.raises(ValueError, match=match):
            followed_hands(hand, hands)


def test_hand_and_hands_together_are_refused(tmp_path):
    process = tracker("--video", tmp_path / "none.avi", "--hand", "left", "--hands", "both")
    out, err = process.communicate(timeout=60)
    assert process.returncode == 2 and "not allowed with argument" in err
