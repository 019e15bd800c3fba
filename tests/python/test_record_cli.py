"""`handsculpt record`: a live source into a log without Blender, in a real process: stopped by
--seconds, by SIGTERM and by Ctrl-C (SIGINT) with everything received kept, two hands of an OSC
sender in one log, and the refusals (a log already there, a port in use, nothing received)."""

from __future__ import annotations

import os
import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from handsculpt.devices.osc import OscSender
from handsculpt.logs import read_hands, read_log

pytestmark = pytest.mark.timeout(120)


_STARTED: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _no_recorder_left():
    """A recorder a failed test left running (one that ignored its signal) is killed."""
    yield
    while _STARTED:
        process = _STARTED.pop()
        if process.poll() is None:
            process.kill()
            process.communicate()


def _record(*args: str) -> subprocess.Popen:
    process = subprocess.Popen([sys.executable, "-m", "handsculpt", "record", *args],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _STARTED.append(process)
    return process


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _wait_for(process: subprocess.Popen, text: str, timeout: float = 30.0) -> list[str]:
    """The stderr lines up to the first holding `text` (the process keeps running)."""
    lines, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = process.stderr.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"no {text!r} in {lines}")


def test_simulated_for_some_seconds(tmp_path):
    out = tmp_path / "sim.hslog"
    process = _record("simulated", "--out", str(out), "--seconds", "1.0", "--gesture", "fist")
    _, err = process.communicate(timeout=60)
    assert process.returncode == 0, err
    log = read_log(out)
    assert log.kind == "glove" and log.header["hand"] == "right"
    assert len(log.times) >= 20                 # 100 Hz for a second, whatever the machine
    assert np.all(np.diff(log.times) > 0)
    assert f"-> {out}" in err
    assert not os.path.exists(f"{out}.partial")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_it_and_keeps_what_was_received(tmp_path, sig):
    out = tmp_path / "stopped.hslog"
    process = _record("simulated", "--out", str(out))
    _wait_for(process, "samples in")          # recording, with samples
    time.sleep(0.5)
    process.send_signal(sig)
    _, err = process.communicate(timeout=30)
    assert process.returncode == 0, err
    said = int(err.rsplit(" samples -> ", 1)[0].rsplit(" ", 1)[1])
    log = read_log(out)
    assert len(log.times) == said > 0         # every sample it counted is in the log


def test_two_hands_of_an_osc_sender_in_one_log(tmp_path):
    port = _free_udp_port()
    out = tmp_path / "osc.hslog"
    process = _record("osc", "--port", str(port), "--hand", "both", "--out", str(out))
    _wait_for(process, "waiting for the first sample")
    rng = np.random.default_rng(3)
    sent = {hand: [rng.normal(0, 50, (21, 3)) for _ in range(5)] for hand in ("left", "right")}
    with OscSender("127.0.0.1", port) as sender:
        for k in range(5):
            sender.send_hands({hand: sent[hand][k] for hand in sent}, "mediapipe21")
            time.sleep(0.05)
    _wait_for(process, "samples in")
    time.sleep(0.3)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=30)
    assert process.returncode == 0, err
    logs = read_hands(out)
    for hand, joints in sent.items():
        got = logs[hand].joints
        assert got.shape == (5, 21, 3)
        np.testing.assert_allclose(got, np.array(joints), atol=1e-3)  # floats over OSC, text


def test_refusals(tmp_path):
    out = tmp_path / "there.hslog"
    out.write_text("mine")
    # Refused before the source opens: nothing need arrive for a log already there to be safe.
    process = _record("osc", "--port", str(_free_udp_port()), "--out", str(out),
                      "--seconds", "1")
    _, err = process.communicate(timeout=60)
    assert process.returncode == 2 and "exists" in err, err
    assert out.read_text() == "mine"
    (tmp_path / "killed.hslog.partial").write_text("a killed recording's")
    process = _record("simulated", "--out", str(tmp_path / "killed.hslog"), "--seconds", "1")
    _, err = process.communicate(timeout=60)
    assert process.returncode == 2 and "exists" in err, err
    assert (tmp_path / "killed.hslog.partial").read_text() == "a killed recording's"

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        process = _record("osc", "--port", str(port), "--out", str(tmp_path / "busy.hslog"))
        _, err = process.communicate(timeout=60)
    assert process.returncode == 2 and str(port) in err and "in use" in err, err

    silent = tmp_path / "silent.hslog"
    process = _record("osc", "--port", str(_free_udp_port()), "--out", str(silent),
                      "--seconds", "0.5")
    _, err = process.communicate(timeout=60)
    assert process.returncode == 1 and "nothing received" in err
    assert not os.path.exists(silent) and not os.path.exists(f"{silent}.partial")

    process = _record("simulated", "--out", str(tmp_path / "x.hslog"), "--seconds", "-1")
    _, err = process.communicate(timeout=60)
    assert process.returncode == 2 and "positive" in err


RECORDINGS = Path(__file__).resolve().parent.parent / "data" / "recordings" / "leap-playback"


def test_leap_service_into_a_log(tmp_path):
    """The Leap emulator plays the shared `pinch` recording; `record leap` keeps every frame,
    with the importer's joints."""
    from handsculpt.emulate.leap import LeapEmulator, load_frames
    from handsculpt.logs.importers.leap import import_leap

    path = RECORDINGS / "pinch.json.lz"
    imported = max(import_leap(path, split=False), key=len)
    frames = [f for f in load_frames(path) if f.get("hands")]
    out = tmp_path / "leap.hslog"
    with LeapEmulator([], port=0) as emulator:
        process = _record("leap", "--port", str(emulator.port), "--out", str(out))
        assert emulator.wait_clients(1, timeout=30.0)
        for frame in frames:
            emulator.send_raw(json.dumps(frame))
            time.sleep(0.002)
        _wait_for(process, f"{len(frames)} samples in")
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=30)
    assert process.returncode == 0, err
    log = read_log(out)
    assert log.kind == "joints" and log.header["layout"] == "mediapipe21"
    np.testing.assert_allclose(log.joints, imported.joints, atol=1e-9)


def test_vmc_sender_into_a_two_hand_log(tmp_path):
    from handsculpt.emulate.vmc import VmcEmulator

    port = _free_udp_port()
    out = tmp_path / "vmc.hslog"
    process = _record("vmc", "--port", str(port), "--hand", "both", "--out", str(out))
    _wait_for(process, "waiting for the first sample")
    from handsculpt.logs import GloveLog
    from handsculpt.logs.importers.leap import import_leap

    right = max(import_leap(RECORDINGS / "grab.json.lz"), key=len)
    left = GloveLog(header={**right.header, "hand": "left", "hand_model": {"handedness": "left"}},
                    times=right.times, joints=right.joints * np.array([-1.0, 1.0, 1.0]))
    with VmcEmulator({"left": left, "right": right}, port=port) as emulator:
        for frame in range(20):
            emulator.send(frame)
            time.sleep(0.002)
    _wait_for(process, "40 samples in")
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=30)
    assert process.returncode == 0, err
    logs = read_hands(out)
    keep = [j for j in range(21) if j not in (4, 8, 12, 16, 20)]   # tips: the receiver's rule
    for hand, sent in (("left", left), ("right", right)):
        assert len(logs[hand]) == 20
        np.testing.assert_allclose(logs[hand].joints[:, keep], sent.joints[:20, keep], atol=1e-2)
