"""The Leap live client (devices.leap_ws) against the Leap emulator (emulate.leap), over
real WebSockets on loopback: the live joints are the importer's on the same frames, both hands;
faults and bad frames are refused and counted, never raised; a restarted service reconnects.

The shared recordings have one right hand each; two hands are the recording with its mirror
image added (`mirrored`: the left hand), written to a file the importer reads too. Waits have
generous time-outs; no check depends on how fast the machine is."""

from __future__ import annotations

import functools
import json
import math
import socket
import time

import numpy as np
import pytest
from handsculpt.emulate.leap import LeapEmulator, load_frames, mirrored
from handsculpt.devices.leap_ws import MAX_FRAME_BYTES, MISLABELLED_FRAMES, LeapSource
from handsculpt.logs.importers.leap import import_leap
import polling
from recordings import LEAP

WAVE = LEAP / "wave.json.lz"
# Replay speed: wave's 111 frames (0.95 s) in about 0.1 s.
FAST = 8.0
# Generous: seconds any wait below may take on a busy machine.
WAIT = 15.0


wait_until = functools.partial(polling.wait_until, timeout=WAIT)


@pytest.fixture(scope="module")
def wave() -> list:
    return load_frames(WAVE)


def collect(source: LeapSource, count: int) -> list:
    """Every sample until `count` have arrived (or the wait ends)."""
    got: list = []
    wait_until(lambda: got.extend(source.drain()) or len(got) >= count)
    return got


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_live_joints_are_the_importers_on_the_same_frames_both_hands(wave, tmp_path):
    frames = mirrored(wave)
    path = tmp_path / "wave-two-hands.json"
    path.write_text(json.dumps({"frames": frames}))
    logs = {log.hand: log for log in import_leap(path)}
    assert sorted(logs) == ["left", "right"] and all(len(log) == 111 for log in logs.values())
    row = {f["timestamp"]: k for k, f in enumerate(frames)}
    with LeapEmulator(frames, port=0, speed=FAST) as emulator:
        with LeapSource(port=emulator.port, optimize_hmd=True) as source:
            samples = collect(source, 222)
            assert source.hands_seen == ("left", "right")
            assert source.latest("left").hand == "left"
            assert source.latest_grid("right").shape == (5, 5, 3)
    assert emulator.received == [{"enableGestures": False}, {"background": True},
                                 {"focused": True}, {"optimizeHMD": True}]
    assert len(samples) == 222 and source.stats.corrupt_frames == 0
    for hand, log in logs.items():
        mine = [s for s in samples if s.hand == hand]
        assert sorted(row[s.leap_time_us] for s in mine) == list(range(111))
        for s in mine:
            assert s.layout == "mediapipe21"
            np.testing.assert_allclose(s.joints, log.joints[row[s.leap_time_us]], rtol=0,
                                       atol=1e-9)
        # Each hand keeps its Leap id: the recording's 11, and its mirror image's.
        assert {s.leap_id for s in mine} == {11 if hand == "right" else 100011}


def test_dropped_and_malformed_frames_are_counted_and_the_rest_arrive(wave):
    # Frames 7, 14, ... are dropped; 5, 10, ... (not also a 7th) are sent cut in half.
    dropped = {k for k in range(1, 112) if k % 7 == 0}
    malformed = {k for k in range(1, 112) if k % 5 == 0} - dropped
    with LeapEmulator(wave, port=0, speed=FAST, drop_every=7, malformed_every=5) as emulator:
        with LeapSource(port=emulator.port) as source:
            samples = collect(source, 111 - len(dropped) - len(malformed))
            assert wait_until(lambda: source.stats.corrupt_frames >= len(malformed))
            stats = source.stats
    assert (emulator.dropped, emulator.malformed) == (len(dropped), len(malformed))
    assert stats.corrupt_frames == len(malformed) and stats.reconnects == 0
    assert "not JSON" in stats.last_error
    arrived = {k + 1 for k, f in enumerate(wave) if f["timestamp"] in
               {s.leap_time_us for s in samples}}
    assert arrived == set(range(1, 112)) - dropped - malformed


def test_a_service_restart_mid_stream_reconnects_and_frames_resume(wave):
    with LeapEmulator(wave, port=0, speed=FAST, restart_every=40,
                      restart_pause=0.2) as emulator:
        with LeapSource(port=emulator.port) as source:
            assert wait_until(lambda: source.stats.reconnects >= 1)
            after = source.stats.samples
            assert wait_until(lambda: source.stats.samples >= after + 10)
            assert source.running and emulator.restarts >= 1
            assert source.stats.corrupt_frames == 0


def test_an_absent_service_is_an_open_error_never_raised():
    with LeapSource(port=free_port()) as source:
        assert wait_until(lambda: (source.stats.last_error or "").startswith("open failed"))
        assert not source.stats.connected and source.latest() is None
        assert "not connected: open failed" in source.status_line()
        assert source.running


def test_a_service_that_goes_away_is_said_in_the_status_line(wave):
    with LeapEmulator(wave[:5], port=0) as emulator:
        source = LeapSource(port=emulator.port).start()
        assert wait_until(lambda: source.stats.samples == 5)
    try:
        assert wait_until(lambda: not source.stats.connected)
        assert "not connected" in source.status_line()
        assert "retrying" in source.status_line()
    finally:
        source.stop()


def test_a_silent_service_is_no_frames_for_n_seconds():
    with LeapEmulator([], port=0) as emulator:
        with LeapSource(port=emulator.port) as source:
            assert wait_until(lambda: source.stats.connected)
            assert "no frames" not in source.status_line()
            assert "no frames for 5 s" in source.status_line(now=time.monotonic() + 5.2)


def _bad(frame: dict, where: str, value) -> str:
    """The frame as JSON with `where` ("hands.palmNormal", "pointables.tipPosition", or
    "timestamp") set to value in its first hand / pointable."""
    frame = json.loads(json.dumps(frame))
    if where == "timestamp":
        frame["timestamp"] = value
    else:
        part, field = where.split(".")
        frame[part][0][field] = value
    return json.dumps(frame)


@pytest.mark.parametrize("message, reason", [
    (lambda f: _bad(f, "pointables.tipPosition", [math.nan, 1.0, 2.0]), "finite numbers"),
    (lambda f: _bad(f, "hands.palmNormal", [1e300, 0.0, 0.0]), "finite numbers"),
    (lambda f: _bad(f, "pointables.tipPosition", [1.0, 2.0]), "'tipPosition': expected 3"),
    (lambda f: _bad(f, "timestamp", math.inf), "'timestamp' is not a finite number"),
    (lambda f: _bad(f, "hands.type", "both"), "expected 'left' or 'right'"),
    (lambda f: json.dumps(f)[:-1], "not JSON"),
    (lambda f: json.dumps({**f, "pad": "x" * MAX_FRAME_BYTES}), "over the 262144-byte limit"),
], ids=["nan", "1e300", "two-numbers", "inf-timestamp", "type", "cut", "huge"])
def test_a_bad_frame_is_refused_and_counted_and_the_connection_kept(wave, message, reason):
    with LeapEmulator([], port=0) as emulator:
        with LeapSource(port=emulator.port) as source:
            assert emulator.wait_clients()
            emulator.send_raw(message(wave[0]))
            emulator.send_raw(json.dumps(wave[1]))      # a good one after: both were read
            assert source.wait_for_sample(WAIT, after=0) is not None
            stats = source.stats
    assert stats.samples == 1 and stats.corrupt_frames == 1 and reason in stats.last_error
    assert stats.reconnects == 0 and emulator.connections == 1
    assert source.latest().leap_time_us == wave[1]["timestamp"]


def test_a_message_over_the_librarys_limit_is_counted_and_the_client_reconnects(wave):
    with LeapEmulator([], port=0) as emulator:
        with LeapSource(port=emulator.port) as source:
            assert emulator.wait_clients()
            emulator.send_raw("x" * (4 * MAX_FRAME_BYTES + 1))
            assert wait_until(lambda: source.stats.reconnects >= 1)
            assert source.stats.corrupt_frames == 1
            # The new connection, not the old one: the service may not have seen the old
            # one close yet, and a send to it reaches nobody.
            assert wait_until(lambda: emulator.connections >= 2)
            assert emulator.send_raw(json.dumps(wave[0])) >= 1
            assert source.wait_for_sample(WAIT, after=0) is not None


def test_a_hand_whose_label_is_not_its_palm_is_refused_after_a_few_frames(wave):
    relabelled = json.loads(json.dumps(wave))
    for frame in relabelled:
        frame["hands"][0]["type"] = "left"             # a right hand by its palm
    with LeapEmulator(relabelled, port=0, speed=FAST) as emulator:
        with LeapSource(port=emulator.port) as source:
            assert wait_until(lambda: source.stats.corrupt_frames == 111 - MISLABELLED_FRAMES
                              + 1)
            stats = source.stats
    assert stats.samples == MISLABELLED_FRAMES - 1
    assert "labelled left, but its palm is the other hand's" in stats.last_error


@pytest.mark.parametrize("hello, reason", [
    ({"serviceVersion": "2.3.1", "version": 7}, "speaks Leap protocol version 7, expected 6"),
    ({"timestamp": 1, "hands": []}, "where the service's version message belongs"),
])
def test_a_service_of_another_protocol_is_an_open_error(wave, hello, reason):
    with LeapEmulator(wave, port=0, hello=hello) as emulator:
        with LeapSource(port=emulator.port) as source:
            assert wait_until(lambda: reason in (source.stats.last_error or ""))
            assert source.stats.samples == 0 and not source.stats.connected


def test_a_port_in_use_is_an_error_naming_it(wave):
    with LeapEmulator(wave, port=0) as emulator:
        with pytest.raises(OSError, match=rf"port {emulator.port} on 127\.0\.0\.1 is in use"):
            LeapEmulator(wave, port=emulator.port).start()
