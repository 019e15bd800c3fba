"""The wrist trackers: rotation helpers, the FASTRAK and Flock of Birds drivers against their
emulators through pyserial on pseudo-terminals, and the emulators' own wire formats."""

from __future__ import annotations

import contextlib
import math
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import serial

import handsculpt

from handsculpt import rotations as rot
from handsculpt.emulate.fastrak import FastrakEmulator, encode_record
from handsculpt.emulate.flock import FlockEmulator, encode_words, quantize_words
from handsculpt.emulate.pty_port import PtyPort
from handsculpt.devices.fastrak import Fastrak
from handsculpt.devices.flock import FlockOfBirds, decode_words
from conftest import default_sigint
from polling import wait_until

C45 = math.sqrt(0.5)


# --- helpers ----------------------------------------------------------------------------------

def fresh_samples(source, count: int, timeout: float = 2.0) -> list:
    """`count` samples that arrive after this call (older ones are drained away)."""
    source.drain()
    samples: list = []
    deadline = time.monotonic() + timeout
    while len(samples) < count and time.monotonic() < deadline:
        samples += source.drain()
        time.sleep(0.005)
    assert len(samples) >= count, f"only {len(samples)} of {count} samples arrived"
    return samples


def same_rotation(a, b, atol: float) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return min(np.abs(a - b).max(), np.abs(a + b).max()) <= atol


def rz(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def ry(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def rx(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def axis_angle(axis, deg):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    half = math.radians(deg) / 2
    return np.concatenate([[math.cos(half)], math.sin(half) * axis])


def moving_pose(t: float):
    """A pose that changes every record, so 'equals a sent record' means something."""
    return ((20.0 + 7.0 * math.sin(3.1 * t), -10.0 + 5.0 * math.cos(2.3 * t), 15.0 + t),
            (40.0 * math.sin(1.7 * t), 25.0 * math.cos(1.1 * t), 60.0 * math.sin(0.7 * t)))


def assert_each_matches_a_sent_record(samples, emulator):
    """Every sample equals, exactly, the wire values of an undamaged record that went out."""
    sent = {}
    for record in list(emulator.sent):
        if record.intact and record.position is not None:
            sent[(record.station, tuple(record.position))] = record
    for sample in samples:
        record = sent.get((sample.station, tuple(sample.position)))
        assert record is not None, f"decoded {sample.position} was never sent"
        if record.quaternion is not None:
            expected = rot.normalize(record.quaternion)
        else:
            expected = rot.euler_zyx_to_quaternion(*record.angles)
        np.testing.assert_allclose(sample.orientation, expected, atol=1e-12)


@pytest.fixture
def stack():
    """Closes drivers before emulators (reverse order of entry), even when a test fails."""
    with contextlib.ExitStack() as exits:
        yield exits


# --- rotations --------------------------------------------------------------------------------

def test_euler_quarter_turns_about_each_axis():
    np.testing.assert_allclose(rot.euler_zyx_to_quaternion(90, 0, 0), [C45, 0, 0, C45], atol=1e-15)
    np.testing.assert_allclose(rot.euler_zyx_to_quaternion(0, 90, 0), [C45, 0, C45, 0], atol=1e-15)
    np.testing.assert_allclose(rot.euler_zyx_to_quaternion(0, 0, 90), [C45, C45, 0, 0], atol=1e-15)
    # Azimuth 90 turns x onto y; elevation 90 turns x onto -z; roll 90 turns y onto z.
    np.testing.assert_allclose(rot.quaternion_to_matrix([C45, 0, 0, C45]) @ [1, 0, 0], [0, 1, 0],
                               atol=1e-15)
    np.testing.assert_allclose(rot.quaternion_to_matrix([C45, 0, C45, 0]) @ [1, 0, 0], [0, 0, -1],
                               atol=1e-15)
    np.testing.assert_allclose(rot.quaternion_to_matrix([C45, C45, 0, 0]) @ [0, 1, 0], [0, 0, 1],
                               atol=1e-15)
    np.testing.assert_allclose(rot.quaternion_to_matrix(rot.IDENTITY), np.eye(3), atol=0)


def test_euler_matches_the_matrix_product_and_round_trips(rng):
    angles = np.column_stack([rng.uniform(-180, 180, 200), rng.uniform(-89, 89, 200),
                              rng.uniform(-180, 180, 200)])
    quaternions = rot.euler_zyx_to_quaternion(*angles.T)
    assert quaternions.shape == (200, 4)
    np.testing.assert_allclose(np.linalg.norm(quaternions, axis=1), 1.0, atol=1e-12)
    matrices = rot.quaternion_to_matrix(quaternions)
    for (az, el, roll), matrix in zip(angles[:20], matrices[:20]):
        np.testing.assert_allclose(matrix, rz(az) @ ry(el) @ rx(roll), atol=1e-12)
    np.testing.assert_allclose(rot.quaternion_to_euler_zyx(quaternions), angles, atol=1e-9)
    back = rot.matrix_to_quaternion(matrices)
    assert np.all(back[:, 0] >= 0)
    np.testing.assert_allclose(np.abs(np.sum(back * quaternions, axis=1)), 1.0, atol=1e-12)
    # Half-turns, where the trace-based formula alone would divide by zero.
    for axis in np.eye(3):
        q = axis_angle(axis, 180)
        assert same_rotation(rot.matrix_to_quaternion(rot.quaternion_to_matrix(q)), q, 1e-12)


def test_quaternion_multiply_composes_rotations(rng):
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    np.testing.assert_array_equal(rot.quaternion_multiply(i, j), k)
    np.testing.assert_array_equal(rot.quaternion_multiply(j, i), -k)
    np.testing.assert_array_equal(rot.quaternion_multiply(rot.IDENTITY, j), j)
    a = rot.normalize(rng.normal(size=(50, 4)))
    b = rot.normalize(rng.normal(size=(50, 4)))
    np.testing.assert_allclose(rot.quaternion_to_matrix(rot.quaternion_multiply(a, b)),
                               rot.quaternion_to_matrix(a) @ rot.quaternion_to_matrix(b),
                               atol=1e-12)
    np.testing.assert_allclose(rot.quaternion_multiply(a, rot.quaternion_conjugate(a)),
                               np.tile(rot.IDENTITY, (50, 1)), atol=1e-12)
    # Euler order: azimuth first in the product, i.e. applied last.
    np.testing.assert_allclose(
        rot.euler_zyx_to_quaternion(30, 20, 10),
        rot.quaternion_multiply(rot.quaternion_multiply(axis_angle([0, 0, 1], 30),
                                                        axis_angle([0, 1, 0], 20)),
                                axis_angle([1, 0, 0], 10)), atol=1e-15)


def test_slerp_endpoints_midpoint_and_shortest_path():
    q0, q1 = rot.IDENTITY, axis_angle([0, 0, 1], 90)
    np.testing.assert_allclose(rot.slerp(q0, q1, 0.0), q0, atol=1e-15)
    np.testing.assert_allclose(rot.slerp(q0, q1, 1.0), q1, atol=1e-15)
    np.testing.assert_allclose(rot.slerp(q0, q1, 0.5), axis_angle([0, 0, 1], 45), atol=1e-15)
    path = rot.slerp(q0, q1, np.linspace(0, 1, 7))
    assert path.shape == (7, 4)
    np.testing.assert_allclose(path, [axis_angle([0, 0, 1], 15 * n) for n in range(7)],
                               atol=1e-14)
    # -q1 is the same rotation: the path still turns 45 degrees, not the long way round.
    assert same_rotation(rot.slerp(q0, -q1, 0.5), axis_angle([0, 0, 1], 45), 1e-15)
    # Pairs broadcast; nearly equal quaternions do not divide by zero.
    pairs = rot.slerp(np.tile(q0, (3, 1)), [q1, q0, axis_angle([1, 0, 0], 1e-7)], 0.5)
    assert pairs.shape == (3, 4) and np.all(np.isfinite(pairs))
    np.testing.assert_allclose(pairs[1], q0, atol=1e-15)


def test_normalize_and_shape_checks():
    np.testing.assert_allclose(rot.normalize([[2, 0, 0, 0], [0, 3, 4, 0]]),
                               [[1, 0, 0, 0], [0, 0.6, 0.8, 0]], atol=1e-15)
    with pytest.raises(ValueError, match="zero"):
        rot.normalize([0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        rot.quaternion_to_matrix([1, 0, 0])


# --- the FASTRAK emulator on the wire ---------------------------------------------------------

def raw_port(emulator):
    return serial.serial_for_url(emulator.path, timeout=1.0)


def test_fastrak_emulator_ascii_fields_are_fixed_width_and_touch(stack):
    emulator = stack.enter_context(FastrakEmulator())
    emulator.set_pose(1, (-24.74, 14.23, 16.78), (0.5225, -0.7601, -0.2656, 0.2805))
    port = stack.enter_context(raw_port(emulator))
    port.write(b"uO1,2,11,1\rP")
    assert port.read_until(b"\r\n") == b"01  -24.74  14.23  16.78 0.5225-0.7601-0.2656 0.2805\r\n"
    emulator.set_pose(1, (25.4, -2.54, 0.0), (90.0, -45.5, 180.0))
    port.write(b"UO1,2,0,4,1\rP")                # inches, a space item, Euler angles
    assert port.read_until(b"\r\n") == b"01   10.00  -1.00   0.00   90.00 -45.50 180.00\r\n"


def test_fastrak_emulator_binary_is_little_endian_float32(stack):
    emulator = stack.enter_context(FastrakEmulator(stations=2))
    emulator.set_pose(2, (1.1, -2.2, 3.3), (10.0, 20.0, 30.0))
    port = stack.enter_context(raw_port(emulator))
    port.write(b"fuO2,2,4,1\rl1,0\rP")
    record = port.read(3 + 12 + 12 + 2)
    assert record[:3] == b"02 " and record[-2:] == b"\r\n"
    np.testing.assert_array_equal(np.frombuffer(record[3:27], dtype="<f4"),
                                  np.array([1.1, -2.2, 3.3, 10, 20, 30], dtype=np.float32))


def test_fastrak_emulator_reinit_queries_and_error_records(stack):
    emulator = stack.enter_context(FastrakEmulator())
    port = stack.enter_context(raw_port(emulator))
    port.write(b"fuO1,11,1\r\x19P")              # Ctrl-Y: ASCII, inches, list 2,4,1 again
    line = port.read_until(b"\r\n")
    assert len(line) == 3 + 6 * 7 + 2 and line.startswith(b"01 ")
    assert line[3:10] == b"   3.94"               # 10 cm in inches
    port.write(b"O1\r")
    assert port.read_until(b"\r\n") == b"21O  2  4  1\r\n"
    port.write(b"l1\r")
    assert port.read_until(b"\r\n") == b"21l1000\r\n"
    port.write(b"O9,2\r")
    assert port.read_until(b"\r\n") == b"2 E*ERROR* EC -2\r\n"
    port.write(b"l2,1\r")                         # no receiver on station 2
    assert port.read_until(b"\r\n") == b"22E*ERROR* EC -3\r\n"
    port.write(b"X")
    assert port.read_until(b"\r\n") == b"2 E*ERROR* EC -99\r\n"


# --- the FASTRAK driver -----------------------------------------------------------------------

POSE_CM = ((12.3456, -24.7449, 16.781), (30.0, 20.0, 10.0))


@pytest.mark.parametrize("units", ["cm", "in"])
def test_fastrak_ascii_decodes_to_the_wire_precision(stack, units):
    emulator = stack.enter_context(FastrakEmulator(poses={1: POSE_CM}))
    tracker = stack.enter_context(Fastrak(emulator.path, units=units))
    sample = tracker.wait_for_sample(2.0)
    assert sample is not None and sample.units == units and sample.station == 1
    assert emulator.metric == (units == "cm") and emulator.continuous and not emulator.binary
    expected = np.array(POSE_CM[0]) / (1.0 if units == "cm" else 2.54)
    assert np.abs(sample.position - expected).max() <= 0.005 + 1e-9
    np.testing.assert_array_equal(sample.position, emulator.sent[-1].position)
    assert same_rotation(sample.orientation, rot.euler_zyx_to_quaternion(*POSE_CM[1]), 1e-4)
    assert tracker.stats.corrupt_frames == 0


@pytest.mark.parametrize("units", ["cm", "in"])
def test_fastrak_binary_is_float32_exact(stack, units):
    emulator = stack.enter_context(FastrakEmulator(poses={1: POSE_CM}))
    tracker = stack.enter_context(Fastrak(emulator.path, units=units, binary=True))
    sample = tracker.wait_for_sample(2.0)
    assert sample is not None and emulator.binary
    expected = np.array(POSE_CM[0]) / (1.0 if units == "cm" else 2.54)
    np.testing.assert_array_equal(sample.position, expected.astype(np.float32))
    sent_quaternion = rot.euler_zyx_to_quaternion(*POSE_CM[1]).astype(np.float32)
    np.testing.assert_allclose(sample.orientation, rot.normalize(sent_quaternion), atol=1e-15)


@pytest.mark.parametrize("binary", [False, True])
def test_fastrak_euler_only_list_is_converted(stack, binary):
    orientation = axis_angle([1, 2, 3], 70)        # sent as Euler angles, back as a quaternion
    emulator = stack.enter_context(FastrakEmulator(poses={1: ((1, 2, 3), orientation)}))
    tracker = stack.enter_context(Fastrak(emulator.path, binary=binary, items=(2, 4, 1)))
    sample = tracker.wait_for_sample(2.0)
    assert sample is not None and emulator.sent[-1].quaternion is None
    assert same_rotation(sample.orientation, orientation, 1e-4 if not binary else 1e-6)
    np.testing.assert_allclose(np.linalg.norm(sample.orientation), 1.0, atol=1e-12)


def serve_raw_records(port: PtyPort, record: bytes, predicate, timeout: float = 2.0):
    """Writes `record` again and again (the driver flushes its input on open) until `predicate`;
    returns what the driver wrote meanwhile, or None if `predicate` never held."""
    received = bytearray()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        port.write(record)
        received += port.read(timeout=0.0)
        if predicate():
            return bytes(received)
        time.sleep(0.02)
    return None


def test_fastrak_prefers_the_device_quaternion(stack):
    port = stack.enter_context(PtyPort())
    tracker = stack.enter_context(Fastrak(port.path, items=(2, 4, 11, 1)))
    # Euler angles say azimuth 90; the quaternion says roll 90: the quaternion wins.
    record, _ = encode_record(1, (2, 4, 11, 1), (1, 2, 3), (90, 0, 0), (C45, C45, 0, 0),
                              binary=False)
    commands = serve_raw_records(port, record, lambda: tracker.latest() is not None)
    assert commands is not None and b"O1,2,4,11,1\r" in commands
    np.testing.assert_allclose(tracker.latest().orientation, [C45, C45, 0, 0], atol=1e-15)


@pytest.mark.parametrize("angles, expected", [((90, 0, 0), (C45, 0, 0, C45)),
                                              ((0, 90, 0), (C45, 0, C45, 0)),
                                              ((0, 0, 90), (C45, C45, 0, 0))])
def test_fastrak_euler_convention_from_hand_made_records(stack, angles, expected):
    port = stack.enter_context(PtyPort())
    tracker = stack.enter_context(Fastrak(port.path, items=(2, 4, 1), binary=True))
    record = (b"01 " + np.array([1, 2, 3, *angles], dtype="<f4").tobytes() + b"\r\n")
    assert serve_raw_records(port, record, lambda: tracker.latest() is not None) is not None
    np.testing.assert_allclose(tracker.latest().orientation, expected, atol=1e-7)


@pytest.mark.parametrize("binary", [False, True])
def test_fastrak_reports_station_error_characters_and_error_records(stack, binary):
    port = stack.enter_context(PtyPort())
    tracker = stack.enter_context(Fastrak(port.path, binary=binary))
    record, _ = encode_record(1, (2, 11, 1), (1, 2, 3), None, (1, 0, 0, 0), binary=binary)
    record = record[:2] + b"A" + record[3:]       # the header's error character
    assert serve_raw_records(
        port, record, lambda: "system error 'A'" in (tracker.stats.last_error or "")) is not None
    np.testing.assert_array_equal(tracker.latest().position, [1, 2, 3])
    port.write(b"2 E*ERROR* EC -5\r\n")
    assert wait_until(lambda: "code -5" in (tracker.stats.last_error or ""))
    assert tracker.running and tracker.stats.corrupt_frames == 0


def test_fastrak_station_without_receiver_is_a_status(stack):
    emulator = stack.enter_context(FastrakEmulator(stations=1, poses={1: POSE_CM}))
    tracker = stack.enter_context(Fastrak(emulator.path, stations=(1, 2)))
    assert tracker.wait_for_sample(2.0) is not None
    assert wait_until(lambda: "code -3" in (tracker.stats.last_error or ""))
    assert tracker.latest(2) is None and tracker.latest(1) is not None


@pytest.mark.parametrize("binary, bad, good", [
    (True, b"01 " + np.array([np.nan, 0, 0, 1, 0, 0, 0], "<f4").tobytes() + b"\r\n",
     b"01 " + np.array([1, 2, 3, 1, 0, 0, 0], "<f4").tobytes() + b"\r\n"),
    (True, b"01 " + np.array([1, 2, 3, 0.5, 0, 0, 0], "<f4").tobytes() + b"\r\n",
     b"01 " + np.array([1, 2, 3, 1, 0, 0, 0], "<f4").tobytes() + b"\r\n"),
    (False, b"01    1.00   2.00   3.00 0.5000 0.0000 0.0000 0.0000\r\n",
     b"01    1.00   2.00   3.00 1.0000 0.0000 0.0000 0.0000\r\n"),
    (False, b"01    1.00   2.0x   3.00 1.0000 0.0000 0.0000 0.0000\r\n",
     b"01    1.00   2.00   3.00 1.0000 0.0000 0.0000 0.0000\r\n"),
])
def test_fastrak_rejects_well_framed_but_implausible_records(stack, binary, bad, good):
    port = stack.enter_context(PtyPort())
    tracker = stack.enter_context(Fastrak(port.path, binary=binary))
    assert serve_raw_records(port, bad + good, lambda: tracker.stats.samples >= 5) is not None
    assert tracker.stats.corrupt_frames >= 4
    for sample in tracker.drain():
        np.testing.assert_array_equal(sample.position, [1, 2, 3])
        np.testing.assert_array_equal(sample.orientation, [1, 0, 0, 0])


def test_emulator_faults_damage_as_named_and_repeat_with_the_seed(stack):
    def damaged(seed, **faults):
        emulator = stack.enter_context(FastrakEmulator(seed=seed))
        port = stack.enter_context(raw_port(emulator))
        port.timeout = 0.1
        emulator.set_faults(**faults)
        port.write(b"P")
        out = port.read(200)
        return out, emulator.sent[-1]

    out, record = damaged(1, drop=1.0)
    assert not record.intact and len(out) == len(record.data) - 1
    out, record = damaged(1, flip=1.0)
    assert not record.intact and len(out) == len(record.data)
    assert sum(a != b for a, b in zip(out, record.data)) == 1
    out, record = damaged(1, garbage=1.0, garbage_max=8)
    assert record.intact and out.endswith(record.data) and 1 <= len(out) - len(record.data) <= 8
    assert damaged(5, drop=0.5, flip=0.5, garbage=0.5)[0] == damaged(5, drop=0.5, flip=0.5,
                                                                      garbage=0.5)[0]


@pytest.mark.parametrize("stations, binary", [((1, 2, 3), False), ((1, 3), True)])
def test_fastrak_several_stations_keep_their_own_latest(stack, stations, binary):
    poses = {s: ((10.0 * s, -7.5 * s, 3.25 * s), (20.0 * s, -10.0 * s, 5.0 * s))
             for s in (1, 2, 3)}
    emulator = stack.enter_context(FastrakEmulator(stations=3, poses=poses, rate_hz=360))
    tracker = stack.enter_context(Fastrak(emulator.path, stations=stations, binary=binary))
    assert wait_until(lambda: all(tracker.latest(s) is not None for s in stations))
    for s in stations:
        sample = tracker.latest(s)
        assert sample.station == s
        np.testing.assert_allclose(sample.position, poses[s][0], atol=0.005 + 1e-6)
        assert same_rotation(sample.orientation, rot.euler_zyx_to_quaternion(*poses[s][1]), 1e-4)
    unused = set((1, 2, 3)) - set(stations)
    for s in unused:
        assert tracker.latest(s) is None and not emulator.enabled[s]
    assert {sample.station for sample in tracker.drain()} <= set(stations)


def test_fastrak_polled_mode_asks_with_P(stack):
    emulator = stack.enter_context(FastrakEmulator(stations=2, poses={1: POSE_CM}))
    tracker = stack.enter_context(Fastrak(emulator.path, stations=(1, 2), mode="polled",
                                          poll_hz=100))
    samples = fresh_samples(tracker, 6)
    assert not emulator.continuous and emulator.commands["C"] == 0
    assert emulator.commands["P"] >= 3
    assert {s.station for s in samples} == {1, 2}
    assert_each_matches_a_sent_record(samples, emulator)


def test_fastrak_stop_is_prompt_and_quiets_the_device(stack):
    emulator = stack.enter_context(FastrakEmulator())
    tracker = Fastrak(emulator.path).start()
    assert tracker.wait_for_sample(2.0) is not None and emulator.continuous
    started = time.monotonic()
    tracker.stop()
    assert time.monotonic() - started < 1.0
    assert not tracker.running and not tracker.stats.connected
    assert wait_until(lambda: not emulator.continuous, 1.0)
    assert emulator.received.endswith(b"c")


@pytest.mark.parametrize("binary", [False, True])
def test_fastrak_resynchronises_after_faults(stack, binary):
    emulator = stack.enter_context(FastrakEmulator(stations=2, rate_hz=480, seed=7,
                                                   poses={1: moving_pose, 2: POSE_CM}))
    tracker = stack.enter_context(Fastrak(emulator.path, stations=(1, 2), binary=binary))
    assert tracker.wait_for_sample(2.0) is not None
    emulator.set_faults(drop=0.2, flip=0.2, garbage=0.3)
    time.sleep(0.5)
    emulator.clear_faults()
    emulator.inject(emulator.garbage(200) + b"01 \r\n0")   # noise, a torn record
    assert tracker.stats.corrupt_frames > 0
    time.sleep(0.05)                                       # let damaged records drain
    samples = fresh_samples(tracker, 20)
    assert_each_matches_a_sent_record(samples, emulator)
    assert tracker.running and tracker.stats.connected
    assert "read failed" not in (tracker.stats.last_error or "")


def test_fastrak_reconnects_after_unplug(stack, tmp_path):
    link = str(tmp_path / "fastrak")
    emulator = stack.enter_context(FastrakEmulator(link, poses={1: POSE_CM}))
    tracker = stack.enter_context(Fastrak(link))
    assert tracker.wait_for_sample(2.0) is not None
    emulator.unplug()
    assert wait_until(lambda: not tracker.stats.connected, 1.0)
    assert tracker.running
    assert tracker.stats.last_error.startswith(("read failed", "open failed"))
    emulator.set_pose(1, (1.0, 2.0, 3.0), (0, 0, 0))
    emulator.replug()
    assert wait_until(lambda: tracker.stats.connected and tracker.stats.reconnects == 1, 3.0)
    assert wait_until(lambda: np.array_equal(tracker.latest().position, [1, 2, 3]), 2.0)


@pytest.mark.parametrize("driver", [Fastrak, FlockOfBirds])
def test_a_missing_port_is_a_status_then_connects(stack, tmp_path, driver):
    link = str(tmp_path / "not-yet")
    source = stack.enter_context(driver(link))
    assert wait_until(lambda: (source.stats.last_error or "").startswith("open failed"), 1.0)
    assert source.running and not source.stats.connected and source.latest() is None
    emulator = FastrakEmulator if driver is Fastrak else FlockEmulator
    stack.enter_context(emulator(link))
    assert source.wait_for_sample(3.0) is not None and source.stats.connected
    started = time.monotonic()
    source.stop()
    assert time.monotonic() - started < 1.0


@pytest.mark.parametrize("binary, sent, expected", [
    (False, (2, 4, 11, 1), ("records are 75 bytes, the configured output list [2,11,1] ascii "
                            "gives 54; they decode as [2,4,11,1] ascii")),
    (True, (2, 4, 1), ("records are 29 bytes, the configured output list [2,11,1] binary gives "
                       "33; they decode as [2,4,1] binary")),
    (False, (2, 0, 11, 1), ("records are 55 bytes, the configured output list [2,11,1] ascii "
                            "gives 54; they decode as [2,0,11,1] ascii")),
])
def test_fastrak_names_an_output_list_mismatch(stack, binary, sent, expected):
    # The device sends another output list than the driver set: no sample comes through, and
    # last_error says why (the stream gave 0 samples and last_error None).
    emulator = stack.enter_context(FastrakEmulator(poses={1: POSE_CM}, fixed_items=sent))
    tracker = stack.enter_context(Fastrak(emulator.path, binary=binary))
    assert wait_until(lambda: tracker.stats.last_error is not None)
    assert tracker.stats.last_error.startswith(f"FASTRAK station 1: {expected}")
    assert tracker.stats.samples == 0 and tracker.stats.corrupt_frames >= 8
    assert emulator.sent and emulator.sent[-1].binary == binary


@pytest.mark.parametrize("record, expected", [
    # 51 bytes: 6 fields and 4 letters; the length fits two lists but neither decodes it.
    (b"01 " + b"   1.00" * 6 + b"xyxy\r\n",
     ("records are 51 bytes, the configured output list [2,11,1] ascii gives 54; fits [2,4,1] "
      "ascii with 4 spaces (item 0); [4,2,1] ascii with 4 spaces (item 0)")),
    # 60 bytes: no list of up to 4 spaces gives it.
    (b"01 " + b"   1.00" * 7 + b"123456\r\n",
     ("records are 60 bytes, the configured output list [2,11,1] ascii gives 54; fits no "
      "output list of items 2, 4, 11 with up to 4 spaces")),
])
def test_fastrak_mismatch_lists_the_lists_a_length_fits(stack, record, expected):
    port = stack.enter_context(PtyPort())
    tracker = stack.enter_context(Fastrak(port.path))
    served = serve_raw_records(port, record, lambda: tracker.stats.last_error is not None)
    assert served is not None
    assert tracker.stats.last_error.startswith(f"FASTRAK station 1: {expected}")


def test_fastrak_noise_of_the_right_length_is_not_called_a_mismatch(stack):
    port = stack.enter_context(PtyPort())
    tracker = stack.enter_context(Fastrak(port.path))
    good, _ = encode_record(1, (2, 11, 1), (1, 2, 3), None, (1, 0, 0, 0), binary=False)
    bad = good[:10] + b"x" + good[11:]                 # damaged, still 54 bytes
    assert serve_raw_records(port, bad, lambda: tracker.stats.corrupt_frames >= 20) is not None
    assert tracker.stats.last_error is None
    assert serve_raw_records(port, good, lambda: tracker.stats.samples >= 1) is not None


def test_fastrak_rejects_bad_settings():
    with pytest.raises(ValueError, match="stations"):
        Fastrak("/dev/null", stations=(1, 5))
    with pytest.raises(ValueError, match="units"):
        Fastrak("/dev/null", units="mm")
    with pytest.raises(ValueError, match=r"items \[3\]"):
        Fastrak("/dev/null", items=(2, 3, 1))
    with pytest.raises(ValueError, match="end with 1"):
        Fastrak("/dev/null", items=(2, 11))
    with pytest.raises(ValueError, match="4 .* or 11"):
        Fastrak("/dev/null", items=(2, 1))
    with pytest.raises(ValueError, match="mode"):
        Fastrak("/dev/null", mode="sometimes")


# --- the Flock of Birds -----------------------------------------------------------------------

def test_flock_word_codec_closed_form():
    words = [8192, -16384, 0, 4, -4, 32764, -32768]
    data = encode_words(words)
    assert list(data[:2]) == [0x80, 0x10]          # 8192: LS 0 with the phasing bit, MS 16
    assert list(data[6:10]) == [0x01, 0x00, 0x7F, 0x7F]   # 4 and -4
    assert all(b & 0x80 == 0 for b in data[1:])
    np.testing.assert_array_equal(decode_words(data), words)
    np.testing.assert_array_equal(quantize_words([9.0, -18.0, 36.0, 0.0011], 36.0),
                                  [8192, -16384, 32764, 0])
    np.testing.assert_array_equal(quantize_words([90.0, -45.0, 180.0], 180.0),
                                  [16384, -8192, 32764])


def test_flock_emulator_position_angles_record(stack):
    emulator = stack.enter_context(FlockEmulator(pose=((9.0, -18.0, 0.0), (90.0, -45.0, 180.0))))
    port = stack.enter_context(raw_port(emulator))
    port.write(b"YB")
    record = port.read(12)
    assert len(record) == 12 and record[0] & 0x80 and not any(b & 0x80 for b in record[1:])
    np.testing.assert_array_equal(decode_words(record), [8192, -16384, 0, 16384, -8192, 32764])
    # qz(90) qy(-45) qx(180) = (-c45 s, c45 c, c45 c, c45 s) with c, s of 22.5 degrees.
    c, s = math.cos(math.radians(22.5)), math.sin(math.radians(22.5))
    port.write(b"\\B")
    np.testing.assert_array_equal(decode_words(port.read(8)),
                                  [-8868, 21408, 21408, 8868])
    np.testing.assert_allclose(np.array([-8868, 21408, 21408, 8868]) / 32768,
                               [-C45 * s, C45 * c, C45 * c, C45 * s], atol=2 / 32768)
    emulator.set_pose((0, 0, 0), (1, 0, 0, 0))
    port.write(b"B")                              # the identity: w = 1 saturates at 32764
    np.testing.assert_array_equal(decode_words(port.read(8)), [32764, 0, 0, 0])


@pytest.mark.parametrize("full_scale", [36.0, 72.0])
def test_flock_stream_decodes_to_the_word_quantum(stack, full_scale):
    pose = ((12.345, -24.74, 16.78), (30.0, 20.0, 10.0))
    emulator = stack.enter_context(FlockEmulator(pose=pose, full_scale=full_scale))
    bird = stack.enter_context(FlockOfBirds(emulator.path, full_scale=full_scale))
    sample = bird.wait_for_sample(2.0)
    assert sample is not None and sample.units == "in" and emulator.streaming
    quantum = 4 * full_scale / 32768
    assert bird.position_quantum == quantum
    assert np.abs(sample.position - pose[0]).max() <= quantum / 2 + 1e-12
    np.testing.assert_array_equal(sample.position, emulator.sent[-1].position)
    angle_quantum = 4 * 180 / 32768
    np.testing.assert_allclose(sample.orientation,
                               rot.euler_zyx_to_quaternion(*emulator.sent[-1].angles), atol=1e-15)
    assert same_rotation(sample.orientation, rot.euler_zyx_to_quaternion(*pose[1]),
                         math.radians(angle_quantum))


@pytest.mark.parametrize("record, mode", [("position", "stream"), ("angles", "point"),
                                          ("quaternion", "stream"), ("position_angles", "point")])
def test_flock_other_records_and_point_mode(stack, record, mode):
    orientation = axis_angle([0, 1, 1], 50)
    emulator = stack.enter_context(FlockEmulator(pose=((3.0, 2.0, -1.0), orientation)))
    bird = stack.enter_context(FlockOfBirds(emulator.path, record=record, mode=mode,
                                            poll_hz=100))
    samples = fresh_samples(bird, 3)
    sample = samples[-1]
    assert emulator.record_format == record and emulator.streaming == (mode == "stream")
    if mode == "point":
        assert emulator.commands["B"] >= 4 and emulator.commands["@"] == 0
    if record in ("position", "position_angles"):
        np.testing.assert_allclose(sample.position, [3.0, 2.0, -1.0], atol=36 * 2 / 32768)
    else:
        assert np.all(np.isnan(sample.position))
    if record == "position":
        assert np.all(np.isnan(sample.orientation))
    else:
        assert same_rotation(sample.orientation, orientation, 2e-4)


def test_flock_resynchronises_on_the_phasing_bit(stack):
    emulator = stack.enter_context(FlockEmulator(rate_hz=500, seed=3, pose=moving_pose))
    bird = stack.enter_context(FlockOfBirds(emulator.path))
    assert bird.wait_for_sample(2.0) is not None
    emulator.set_faults(drop=0.2, flip=0.2, garbage=0.3)
    time.sleep(0.5)
    emulator.clear_faults()
    emulator.inject(bytes([0x85, 0x01, 0x02]) + emulator.garbage(100))   # a torn record
    assert bird.stats.corrupt_frames > 0
    time.sleep(0.05)
    samples = fresh_samples(bird, 20)
    sent = {tuple(r.position): r for r in list(emulator.sent) if r.intact}
    for sample in samples:
        record = sent.get(tuple(sample.position))
        assert record is not None, f"decoded {sample.position} was never sent"
        np.testing.assert_allclose(sample.orientation,
                                   rot.euler_zyx_to_quaternion(*record.angles), atol=1e-15)
    assert bird.running and "read failed" not in (bird.stats.last_error or "")


@pytest.mark.parametrize("record", ["position", "position_angles"])
def test_flock_drops_records_cut_short_by_lost_bytes(stack, record):
    port = stack.enter_context(PtyPort())
    bird = stack.enter_context(FlockOfBirds(port.path, record=record))
    words = quantize_words([1.0, -2.0, 3.0], 36.0).tolist()
    if record == "position_angles":
        words += quantize_words([10.0, 20.0, 30.0], 180.0).tolist()
    good = encode_words(words)
    torn = good[:len(good) // 2 + 1]             # the next phasing byte comes too early
    assert serve_raw_records(port, torn + good, lambda: bird.stats.samples >= 5) is not None
    assert bird.stats.corrupt_frames >= 4
    for sample in bird.drain():
        np.testing.assert_allclose(sample.position, [1, -2, 3], atol=36 * 2 / 32768)
        if record == "position_angles":
            assert same_rotation(sample.orientation, rot.euler_zyx_to_quaternion(10, 20, 30),
                                 2e-4)


def test_flock_reconnects_after_unplug_and_stops_promptly(stack, tmp_path):
    link = str(tmp_path / "bird")
    emulator = stack.enter_context(FlockEmulator(link))
    bird = FlockOfBirds(link).start()
    try:
        assert bird.wait_for_sample(2.0) is not None
        emulator.unplug()
        assert wait_until(lambda: not bird.stats.connected, 1.0)
        emulator.set_pose((1.0, -2.0, 3.0), (0, 0, 0))
        emulator.replug()
        assert wait_until(lambda: bird.stats.reconnects == 1 and bird.stats.connected, 3.0)
        assert wait_until(lambda: np.allclose(bird.latest().position, [1, -2, 3], atol=0.01))
    finally:
        started = time.monotonic()
        bird.stop()
        assert time.monotonic() - started < 1.0
    assert wait_until(lambda: not emulator.streaming, 1.0)


def test_flock_rejects_bad_settings():
    with pytest.raises(ValueError, match="record"):
        FlockOfBirds("/dev/null", record="matrix")
    with pytest.raises(ValueError, match="full_scale"):
        FlockOfBirds("/dev/null", full_scale=0)
    with pytest.raises(ValueError, match="mode"):
        FlockOfBirds("/dev/null", mode="continuous")


# --- the command line -------------------------------------------------------------------------

@pytest.mark.parametrize("name, driver", [("fastrak", Fastrak), ("flock", FlockOfBirds)])
def test_emulator_command_line_serves_until_interrupted(stack, tmp_path, name, driver):
    link = str(tmp_path / name)
    # The child imports the same handsculpt as this process (installed, or the source tree).
    package_root = str(Path(handsculpt.__file__).resolve().parent.parent)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (package_root, os.environ.get("PYTHONPATH")) if p))
    process = subprocess.Popen(
        [sys.executable, "-m", "handsculpt.emulate", name, "--link", link],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        preexec_fn=default_sigint)
    try:
        ready, _, _ = select.select([process.stdout], [], [], 10.0)
        assert ready, "the emulator printed no path"
        assert process.stdout.readline().strip() == link
        source = stack.enter_context(driver(link))
        first = source.wait_for_sample(3.0)
        assert first is not None
        # The default poses move: a later sample differs.
        assert wait_until(lambda: not np.array_equal(source.latest().position, first.position))
        source.stop()
        process.send_signal(signal.SIGINT)
        _, errors = process.communicate(timeout=5)
        assert process.returncode == 0, errors
        assert not os.path.lexists(link)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
