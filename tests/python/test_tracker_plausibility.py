"""The tracker drivers' checks on well-framed records, through a pseudo-terminal: what a driver
must not deliver (angles out of range, stations not asked for, a record cut short after its first
byte), each served beside a good record that must come through unchanged."""

from __future__ import annotations

import contextlib
import os
import time

import numpy as np
import pytest

from handsculpt import rotations as rot
from handsculpt.emulate.fastrak import encode_record
from handsculpt.emulate.flock import encode_words, quantize_words
from handsculpt.emulate.pty_port import PtyPort
from handsculpt.devices.fastrak import Fastrak
from handsculpt.devices.flock import FlockOfBirds

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals")

# Inches per Flock position word at the 36-inch full scale, twice (the quantum, and rounding).
FLOCK_POSITION_TOL = 36 * 2 / 32768


@pytest.fixture
def stack():
    """Closes drivers before their ports, even when a test fails."""
    with contextlib.ExitStack() as exits:
        yield exits


def serve_until(port: PtyPort, data: bytes, predicate, timeout: float = 2.0) -> bool:
    """Writes `data` again and again (a driver flushes its input when it opens) until `predicate`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        port.write(data)
        port.read(timeout=0.0)          # what the driver sends: not needed here
        if predicate():
            return True
        time.sleep(0.02)
    return bool(predicate())


# --- FASTRAK ------------------------------------------------------------------------------------

@pytest.mark.parametrize("angles", [(0.0, 95.0, 0.0), (0.0, -95.0, 0.0), (185.0, 0.0, 0.0),
                                    (0.0, 0.0, -185.0)])
def test_fastrak_drops_euler_angles_out_of_range(stack, angles):
    # Azimuth and roll lie in +-180 degrees, elevation in +-90: anything else is line noise.
    port = stack.enter_context(PtyPort())
    tracker = stack.enter_context(Fastrak(port.path, items=(2, 4, 1), binary=True))
    good = b"01 " + np.array([1, 2, 3, 10, 20, 30], "<f4").tobytes() + b"\r\n"
    bad = b"01 " + np.array([4, 5, 6, *angles], "<f4").tobytes() + b"\r\n"
    assert serve_until(port, bad + good, lambda: tracker.stats.samples >= 5)
    assert tracker.stats.corrupt_frames >= 4
    expected = rot.euler_zyx_to_quaternion(10.0, 20.0, 30.0)
    for sample in tracker.drain():
        np.testing.assert_array_equal(sample.position, [1, 2, 3])
        np.testing.assert_allclose(sample.orientation, expected, atol=1e-6)


@pytest.mark.parametrize("binary", [False, True])
def test_fastrak_ignores_stations_not_asked_for(stack, binary):
    # A station outside `stations` is neither a sample nor a corrupt frame.
    port = stack.enter_context(PtyPort())
    tracker = stack.enter_context(Fastrak(port.path, stations=(1,), binary=binary))
    mine, _ = encode_record(1, (2, 11, 1), (1, 2, 3), None, (1, 0, 0, 0), binary=binary)
    other, _ = encode_record(2, (2, 11, 1), (7, 8, 9), None, (0, 1, 0, 0), binary=binary)
    assert serve_until(port, other + mine, lambda: tracker.stats.samples >= 5)
    samples = tracker.drain()
    assert samples and {s.station for s in samples} == {1}
    for sample in samples:
        np.testing.assert_array_equal(sample.position, [1, 2, 3])
    assert tracker.latest(2) is None
    assert tracker.stats.corrupt_frames == 0


# --- Flock of Birds -----------------------------------------------------------------------------

def test_flock_drops_an_elevation_out_of_range(stack):
    port = stack.enter_context(PtyPort())
    bird = stack.enter_context(FlockOfBirds(port.path, record="position_angles"))
    position = quantize_words([1.0, -2.0, 3.0], 36.0).tolist()
    good = encode_words(position + quantize_words([10.0, 20.0, 30.0], 180.0).tolist())
    bad = encode_words(quantize_words([4.0, 5.0, 6.0], 36.0).tolist()
                       + quantize_words([10.0, 100.0, 30.0], 180.0).tolist())
    assert serve_until(port, bad + good, lambda: bird.stats.samples >= 5)
    assert bird.stats.corrupt_frames >= 4
    expected = rot.euler_zyx_to_quaternion(10.0, 20.0, 30.0)
    for sample in bird.drain():
        np.testing.assert_allclose(sample.position, [1, -2, 3], atol=FLOCK_POSITION_TOL)
        assert min(np.abs(sample.orientation - expected).max(),
                   np.abs(sample.orientation + expected).max()) < 2e-4


@pytest.mark.parametrize("kept", [1, 2, 3])
def test_flock_drops_a_record_cut_short_after_any_byte(stack, kept):
    # Only the first `kept` bytes of a record arrive before the next record's phasing byte.
    port = stack.enter_context(PtyPort())
    bird = stack.enter_context(FlockOfBirds(port.path, record="position"))
    good = encode_words(quantize_words([1.0, -2.0, 3.0], 36.0).tolist())
    assert serve_until(port, good[:kept] + good, lambda: bird.stats.samples >= 5)
    assert bird.stats.corrupt_frames >= 4
    for sample in bird.drain():
        np.testing.assert_allclose(sample.position, [1, -2, 3], atol=FLOCK_POSITION_TOL)
