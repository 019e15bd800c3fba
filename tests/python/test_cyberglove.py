"""The CyberGlove driver against its emulator, through pyserial on a pseudo-terminal.

Every decoded sample is compared byte for byte with what the emulator logged as sent.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import serial

from handsculpt.devices import GloveSample
from handsculpt.devices import cyberglove as cg
from handsculpt.devices.cyberglove import CyberGlove, RecordFormat, decode_timestamp, period_words
from handsculpt.emulate import PtyPort
from handsculpt.emulate.cyberglove import CyberGloveEmulator, Faults
from conftest import default_sigint
from polling import wait_until

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals")

REPLY_TIMEOUT = 0.2
# Tick counts whose bytes are 0 in every pattern the marker byte can describe.
TRICKY_TICKS = [0, 1, 0x100, 0x01000000, 0x00120034, 0x34001200, 0xFFFFFFFF, 0x80000000,
                0x00FF00FF, 0xFF00FF00, 0x12345678]


# --- helpers ----------------------------------------------------------------------------------

class CountingSource:
    """Every record different: bytes 0 and 1 count records, the rest a pattern, all in 1..255."""

    def __init__(self, sensors: int):
        self.sensors = sensors
        self.count = 0

    def __call__(self, t: float) -> list[int]:
        self.count += 1
        k = self.count
        values = [(k * 7 + i * 13) % 255 + 1 for i in range(self.sensors)]
        values[0] = k % 255 + 1
        values[1] = (k // 255) % 255 + 1
        return values


def cycling_ticks(values):
    state = {"n": 0}

    def ticks(t: float) -> int:
        state["n"] += 1
        return values[state["n"] % len(values)]

    return ticks


def collect(glove: CyberGlove, n: int, timeout: float = 2.0) -> list[GloveSample]:
    samples: list[GloveSample] = []
    deadline = time.monotonic() + timeout
    while len(samples) < n and time.monotonic() < deadline:
        samples += glove.drain()
        time.sleep(0.005)
    assert len(samples) >= n, f"only {len(samples)} of {n} samples within {timeout} s"
    return samples


def key(sample: GloveSample):
    return bytes(sample.raw), sample.ticks, sample.status


def assert_exact(samples, emulator: CyberGloveEmulator, *, contiguous: bool = True) -> None:
    """Each sample is a record the emulator sent, in order (and without gaps, if contiguous)."""
    sent = [(r.raw, r.ticks, r.status) for r in emulator.sent_records()]
    index = {k: i for i, k in enumerate(sent)}
    positions = [index.get(key(s)) for s in samples]
    missing = [key(s) for s, p in zip(samples, positions) if p is None]
    assert not missing, f"decoded samples the emulator never sent: {missing[:3]}"
    assert all(b > a for a, b in zip(positions, positions[1:])), f"out of order: {positions}"
    if contiguous:
        assert positions == list(range(positions[0], positions[0] + len(positions))), positions
    for s in samples:
        assert s.raw.dtype == np.uint8 and s.raw.shape == (emulator.sensors,)


def exchange(port: serial.Serial, command: bytes, length: int | None = None,
             timeout: float = 1.0) -> bytes:
    """Sends `command`; the answer up to and including its 0x00, or `length` bytes."""
    port.write(command)
    answer = bytearray()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if length is None and answer.endswith(b"\x00") or length == len(answer):
            break
        answer += port.read(1)
    return bytes(answer)


@pytest.fixture
def make_emulator(tmp_path):
    made = []

    def make(sensors: int = 22, **options) -> CyberGloveEmulator:
        options.setdefault("link", str(tmp_path / f"glove{len(made)}"))
        emulator = CyberGloveEmulator(sensors, **options)
        made.append(emulator)
        emulator.set_raw(CountingSource(sensors))
        return emulator.start()

    yield make
    for emulator in made:
        emulator.close()


@pytest.fixture
def make_glove():
    made = []

    def make(url: str, **options) -> CyberGlove:
        options.setdefault("timeout", REPLY_TIMEOUT)
        glove = CyberGlove(url, **options)
        glove.BACKOFF = (0.05, 0.2)         # quick reconnects for the tests
        made.append(glove)
        return glove

    yield make
    for glove in made:
        glove.close()


# --- pure pieces ------------------------------------------------------------------------------

def test_decode_timestamp_honours_the_zero_marker():
    assert decode_timestamp(bytes([0x8F, 1, 1, 1, 1])) == 0
    assert decode_timestamp(bytes([0x80, 0x78, 0x56, 0x34, 0x12])) == 0x12345678
    # bits 0 and 2 marked: bytes 0 and 2 are zero whatever travelled in their place
    assert decode_timestamp(bytes([0x85, 0x77, 0x12, 0x77, 0x34])) == 0x34001200
    with pytest.raises(ValueError, match="marker byte 0x05 lacks bit7"):
        decode_timestamp(bytes([0x05, 1, 1, 1, 1]))
    with pytest.raises(ValueError, match="expected 5 bytes, got 4"):
        decode_timestamp(bytes(4))


def test_period_words():
    assert period_words(100) == (1152, 1)
    assert period_words(60) == (1920, 1)
    w1, w2 = period_words(1.0)
    assert w1 <= 0xFFFF and w1 * w2 == 115200
    assert period_words(np.int64(100)) == (1152, 1)
    for bad in (0, -5, float("nan"), float("inf"), "fast", None):
        with pytest.raises(ValueError, match="rate: expected a positive finite rate in Hz"):
            period_words(bad)


def test_framer_resynchronises_on_terminators():
    form = RecordFormat(sensors=3, timestamp=False, status=True, echo=ord("S"))
    framer = cg._Framer(form)
    good = b"S\x01\x02\x03\x81"
    stream = (good + b"\x00"               # a record
              + b"\x07\x08" + good + b"\x00"  # garbage, then a record
              + b"S\x01\x02\x00"           # a short (damaged) record
              + b"S\x01\x02\x03\x81" + b"es\x00"  # a record with an error appended
              + b"eg\x00"                  # an error on its own
              + b"S\x09\x09\x09\x81" + good[:-1]  # a lost terminator: two records run together
              + b"\x81\x00")
    frames = framer.feed(stream[:7]) + framer.feed(stream[7:])
    records = [r for r, _, _ in frames if r is not None]
    assert records == [(b"\x01\x02\x03", None, 0x81)] * 4
    assert [code for _, code, _ in frames if code] == ["s", "g"]
    assert sum(bad for _, _, bad in frames) == 3
    # garbage, then a record whose terminator comes in a later read
    frames = framer.feed(b"\x07\x08\x09" + good) + framer.feed(b"\x00")
    assert [r for r, _, _ in frames if r is not None] == [(b"\x01\x02\x03", None, 0x81)]
    assert sum(bad for _, _, bad in frames) == 1


def test_list_ports(monkeypatch):
    class Port:
        def __init__(self, device, description):
            self.device, self.description = device, description

    import serial.tools.list_ports  # noqa: PLC0415  (the package imports it only when asked)

    monkeypatch.setattr(serial.tools.list_ports, "comports",
                        lambda: [Port("/dev/ttyUSB1", "FT232R"), Port("/dev/ttyUSB0", "PL2303")])
    assert cg.list_ports() == [("/dev/ttyUSB0", "PL2303"), ("/dev/ttyUSB1", "FT232R")]


@pytest.mark.parametrize("options, match", [
    (dict(mode="burst"), "mode: expected one of"),
    (dict(rate=0), "rate: expected a positive finite rate"),
    (dict(timeout=-1.0), "timeout: expected a positive number"),
    (dict(baudrate=0), "baudrate: expected a positive integer"),
])
def test_constructor_rejects_bad_settings(options, match):
    with pytest.raises(ValueError, match=match):
        CyberGlove("/dev/null", **options)


# --- the emulator on its own, through pyserial ------------------------------------------------

def test_emulator_answers_like_the_unit(make_emulator):
    emulator = make_emulator(22, right_handed=False)
    emulator.set_raw(np.arange(1, 23))
    with serial.serial_for_url(emulator.path, timeout=0.05) as port:
        assert exchange(port, b"G") == b"G" + bytes(range(1, 23)) + b"\x00"
        assert exchange(port, b"?S") == b"?S\x16\x00"
        assert exchange(port, b"?N") == b"?N\x16\x00"
        assert exchange(port, b"?G") == b"?G\x03\x00"
        assert exchange(port, b"?R", 4) == b"?R\x00\x00"          # left hand: a 0 value
        assert exchange(port, b"?T", 7) == b"?T\x04\x80\x00\x01\x00"  # 1152, 1
        assert b"CyberGlove" in exchange(port, b"?i")
        assert exchange(port, b"t 1920 1\r") == b"t\x00"
        assert exchange(port, b"?T", 7) == b"?T\x07\x80\x00\x01\x00"
        assert emulator.period == pytest.approx(1 / 60)
        assert exchange(port, b"t 100 1\r") == b"es\x00"       # 1152 Hz: too fast
        assert exchange(port, b"t abc 1\r") == b"en\x00"
        assert exchange(port, b"d 2\r") == b"en\x00"
        assert exchange(port, b"q 1\r") == b"e?\x00"
        assert exchange(port, b"X") == b"e?\x00"
        assert exchange(port, b"?X") == b"e?\x00"
        assert exchange(port, b"d 1\r") == b"d\x00" and exchange(port, b"u 1\r") == b"u\x00"
        emulator.set_ticks(0x00120034)
        assert exchange(port, b"G") == (b"G" + bytes(range(1, 23))
                                        + bytes([0x8A, 0x34, 0x01, 0x12, 0x01]) + b"\x81\x00")
        emulator.unplug_glove()
        assert exchange(port, b"G")[-2:] == b"\x80\x00"         # status bit0 clear
        assert exchange(port, b"u 0\r") == b"u\x00"
        assert exchange(port, b"G") == b"Geg\x00"
        assert exchange(port, b"?G") == b"?G\x01\x00"
    assert emulator.received_commands()[:3] == [b"G", b"?S", b"?N"]


def test_emulator_restart_takes_its_delay_and_resets_options(make_emulator):
    emulator = make_emulator(18, restart_delay=0.15)
    with serial.serial_for_url(emulator.path, timeout=0.05) as port:
        assert exchange(port, b"d 1\r") == b"d\x00"
        started = time.monotonic()
        assert exchange(port, b"\x12") == b"\x00"
        assert time.monotonic() - started >= 0.15
        assert not emulator.timestamp
        assert len(exchange(port, b"G")) == 20                 # 18 sensors, no timestamp


def test_emulator_faults_are_deterministic_for_a_seed(make_emulator):
    def damaged_stream(seed: int) -> bytes:
        emulator = make_emulator(18, seed=seed)
        emulator.set_raw(np.full(18, 77))
        emulator.set_faults(drop=0.2, flip=0.1, garbage=0.5)
        with serial.serial_for_url(emulator.path, timeout=0.15) as port:
            port.write(b"G" * 10)
            return port.read(10_000)

    first, again, other = damaged_stream(7), damaged_stream(7), damaged_stream(8)
    assert first == again
    assert first != other
    assert first != (b"G" + bytes([77] * 18) + b"\x00") * 10
    with pytest.raises(ValueError, match=r"drop: expected a probability in \[0, 1\]"):
        Faults(drop=1.5)


# --- the driver: decoding ---------------------------------------------------------------------

@pytest.mark.parametrize("sensors", [18, 22])
@pytest.mark.parametrize("timestamp, status", [(False, False), (True, False), (False, True),
                                               (True, True)])
def test_stream_is_byte_exact(make_emulator, make_glove, sensors, timestamp, status):
    emulator = make_emulator(sensors)
    emulator.set_ticks(cycling_ticks(TRICKY_TICKS))
    with make_glove(emulator.path, timestamp=timestamp, status=status) as glove:
        samples = collect(glove, 15)
        stats = glove.stats
    assert_exact(samples, emulator)
    assert all((s.ticks is not None) == timestamp for s in samples)
    assert all((s.status is not None) == status for s in samples)
    if timestamp:
        assert {s.ticks for s in samples} >= set(TRICKY_TICKS)
    if status:
        assert all(s.status == 0x81 for s in samples)
    wire_lengths = {len(r.wire) for r in emulator.sent_records()}
    assert wire_lengths == {sensors + 2 + 5 * timestamp + status}
    assert stats.corrupt_frames == 0 and stats.reconnects == 0 and stats.last_error is None
    assert b"S" in emulator.received_commands()


@pytest.mark.parametrize("sensors", [18, 22])
def test_poll_is_byte_exact(make_emulator, make_glove, sensors):
    emulator = make_emulator(sensors)
    with make_glove(emulator.path, mode="poll", timestamp=True, status=True) as glove:
        samples = collect(glove, 8)
    assert_exact(samples, emulator)
    commands = emulator.received_commands()
    assert b"S" not in commands and commands.count(b"G") >= 8
    assert {r.echo for r in emulator.sent_records()} == {ord("G")}
    assert not emulator.streaming


@pytest.mark.parametrize("sensors, right", [(18, True), (22, False)])
def test_queries_are_exposed(make_emulator, make_glove, sensors, right):
    emulator = make_emulator(sensors, right_handed=right)
    with make_glove(emulator.path) as glove:
        collect(glove, 1)
        assert glove.sensors == sensors
        assert glove.right_handed is right
        assert glove.glove_connected is True
        info = glove.info
    assert info["sensors_in_hardware"] == sensors and info["sensors_sampled"] == sensors
    assert info["glove_status"] == 0x03
    assert "CyberGlove" in info["description"]
    assert info["rate_hz"] == pytest.approx(100.0)
    commands = emulator.received_commands()
    assert commands[:6] == [b"\x03", b"?S", b"?N", b"?G", b"?R", b"?i"]


def test_unit_without_query_n_uses_query_s(make_emulator, make_glove):
    emulator = make_emulator(18, unsupported=("?N",))
    with make_glove(emulator.path) as glove:
        samples = collect(glove, 5)
        assert glove.sensors == 18
    assert_exact(samples, emulator)


def test_options_reach_the_unit(make_emulator, make_glove):
    emulator = make_emulator(22)
    with make_glove(emulator.path, rate=60, timestamp=True, status=False) as glove:
        samples = collect(glove, 3)
        assert glove.info["period_words"] == (1920, 1)
    commands = emulator.received_commands()
    assert b"d 1" in commands and b"u 0" in commands and b"t 1920 1" in commands
    assert emulator.period == pytest.approx(1 / 60)
    assert all(s.ticks is not None and s.status is None for s in samples)


def test_timestamps_follow_the_unit_clock(make_emulator, make_glove):
    emulator = make_emulator(18)                       # default ticks: the emulator's clock
    with make_glove(emulator.path, timestamp=True) as glove:
        samples = collect(glove, 10)
    assert_exact(samples, emulator)
    steps = np.diff([s.ticks for s in samples]) * cg.TICK_SECONDS
    assert np.all(steps > 0.002) and np.median(steps) == pytest.approx(0.01, abs=0.003)


def test_poll_once_without_the_thread(make_emulator, make_glove):
    emulator = make_emulator(18)
    glove = make_glove(emulator.path, status=True)
    first, second = glove.poll_once(), glove.poll_once()
    assert_exact([first, second], emulator)
    assert glove.sensors == 18
    emulator.unplug_glove()
    assert glove.poll_once() is None
    assert "glove unplugged" in glove.stats.last_error
    glove.close()
    emulator.plug_glove()
    with glove:
        with pytest.raises(RuntimeError, match="reader thread owns the port"):
            glove.poll_once()


def test_restart_on_connect(make_emulator, make_glove):
    emulator = make_emulator(18, restart_delay=0.1)
    with make_glove(emulator.path, restart=True, timestamp=True) as glove:
        samples = collect(glove, 5)
    assert emulator.received_commands()[0] == b"\x12"
    assert_exact(samples, emulator)


# --- the driver: errors and faults ------------------------------------------------------------

@pytest.mark.parametrize("code, meaning", [("?", "unknown command"), ("n", "bad number"),
                                           ("s", "sampling too fast"), ("y", "sync too fast")])
def test_error_replies_surface_as_status(make_emulator, make_glove, code, meaning):
    emulator = make_emulator(18)
    with make_glove(emulator.path, status=True) as glove:
        collect(glove, 2)
        emulator.inject(b"e" + code.encode() + b"\x00")
        assert wait_until(lambda: glove.stats.last_error == f"glove reported e{code} ({meaning})")
        glove.drain()
        samples = collect(glove, 5)
        assert glove.running and glove.stats.reconnects == 0
    assert_exact(samples, emulator)


def test_error_appended_to_a_record(make_emulator, make_glove):
    emulator = make_emulator(18)
    with make_glove(emulator.path, status=True) as glove:
        collect(glove, 2)
        emulator.set_raw(np.full(18, 99))
        marked = bytes([5] * 18)
        emulator.inject(b"S" + marked + b"\x81" + b"es\x00")
        assert wait_until(lambda: "sampling too fast" in (glove.stats.last_error or ""))
        assert wait_until(lambda: bytes(glove.latest().raw) == bytes([99] * 18))
        seen = [bytes(s.raw) for s in glove.drain()]
    assert marked in seen and glove.stats.corrupt_frames == 0


@pytest.mark.parametrize("timestamp", [False, True])
def test_status_and_marker_bytes_without_bit7_are_corrupt(make_emulator, make_glove, timestamp):
    # Records injected between the emulator's own: valid status bytes with the wrist switch or
    # light bits come through as sent; a status byte or a timestamp marker with bit7 clear (a flip
    # on the line) is a corrupt frame, never a sample, and the stream goes on.
    emulator = make_emulator(18)
    stamp = bytes([0x80, 0x11, 0x22, 0x33, 0x44]) if timestamp else b""
    with make_glove(emulator.path, status=True, timestamp=timestamp) as glove:
        collect(glove, 2)
        good = {status: bytes([status & 0x7F] * 18) for status in (0x83, 0x85, 0x87)}
        bad = {status: bytes([0x40 + status] * 18) for status in (0x01, 0x03, 0x07, 0x7F)}
        for status, raw in list(good.items()) + list(bad.items()):
            emulator.inject(b"S" + raw + stamp + bytes([status]) + b"\x00")
        frames = 0
        if timestamp:                       # a valid status byte after a marker without bit7
            emulator.inject(b"S" + bytes([0x20] * 18) + bytes([0x01, 0x11, 0x22, 0x33, 0x44])
                            + b"\x81\x00")
            frames = 1
        samples: list[GloveSample] = []

        def all_arrived() -> bool:
            samples.extend(glove.drain())
            raws = {bytes(s.raw) for s in samples}
            return glove.stats.corrupt_frames >= len(bad) + frames and set(good.values()) <= raws

        assert wait_until(all_arrived)
        samples += collect(glove, 3)        # the stream goes on after them
        seen = {bytes(s.raw): s for s in samples}
        stats = glove.stats
    for status, raw in good.items():
        assert raw in seen and seen[raw].status == status
        assert seen[raw].ticks == (0x44332211 if timestamp else None)
    assert not set(bad.values()) & set(seen) and bytes([0x20] * 18) not in seen
    assert stats.corrupt_frames == len(bad) + frames
    assert stats.reconnects == 0 and glove.glove_connected


@pytest.mark.parametrize("garbage", [b"\x07", b"\x07\x08", b"S", b"\x81\x81\x81"])
def test_garbage_just_before_a_record_costs_no_record(make_emulator, make_glove, garbage):
    # Line noise of one byte or more between a terminator and a record: one corrupt frame, and the
    # record after it still comes through (a record is the last `length` bytes of its frame).
    emulator = make_emulator(18)
    with make_glove(emulator.path, status=True) as glove:
        collect(glove, 2)
        raw = bytes([0x33] * 18)
        emulator.inject(garbage + b"S" + raw + b"\x81\x00")
        samples: list[GloveSample] = []

        def arrived() -> bool:
            samples.extend(glove.drain())
            return any(bytes(s.raw) == raw for s in samples)

        assert wait_until(arrived)
        stats = glove.stats
    assert [s.status for s in samples if bytes(s.raw) == raw] == [0x81]
    assert stats.corrupt_frames == 1 and stats.reconnects == 0


def test_too_fast_rate_is_reported_and_streaming_goes_on(make_emulator, make_glove):
    emulator = make_emulator(18)
    with make_glove(emulator.path, rate=500) as glove:
        samples = collect(glove, 5)
        error = glove.stats.last_error
        assert glove.info["rate_hz"] is None
    assert "t 230 1 answered es (sampling too fast)" in error
    assert emulator.period_words == (1152, 1)
    assert_exact(samples, emulator)


def test_refused_required_option_fails_the_open_clearly(make_emulator, make_glove):
    emulator = make_emulator(18, unsupported=("u",))
    with make_glove(emulator.path, status=True) as glove:
        assert wait_until(lambda: "u 1 answered e? (unknown command)"
                          in (glove.stats.last_error or ""))
        assert glove.running and not glove.stats.connected and glove.latest() is None


@pytest.mark.parametrize("fault, mode", [("drop", "stream"), ("flip", "stream"),
                                         ("garbage", "stream"), ("drop", "poll")])
def test_recovers_after_line_faults(make_emulator, make_glove, fault, mode):
    emulator = make_emulator(22, seed=3)
    level = {"drop": 0.03, "flip": 0.1, "garbage": 1.0}[fault]
    with make_glove(emulator.path, mode=mode, timestamp=True, status=True) as glove:
        assert_exact(collect(glove, 3), emulator)
        emulator.set_faults(**{fault: level})
        assert wait_until(lambda: glove.stats.corrupt_frames >= 3, timeout=3.0)
        during = glove.drain()
        emulator.clear_faults()
        time.sleep(0.05)                    # records damaged in flight
        glove.drain()
        after = collect(glove, 10)
        stats = glove.stats
    if fault == "garbage":                  # garbage between records never costs a record
        assert_exact(during, emulator)
    if fault == "drop":                     # a record with a lost byte is dropped, never delivered
        assert_exact(during, emulator, contiguous=False)
    # A flip inside a value byte cannot be seen (no checksum), one in the status byte can: what
    # comes through has bit7 (always 1 on the wire) and bit0 (glove plugged) set.
    assert all(s.status & 0x81 == 0x81 for s in during), [hex(s.status) for s in during]
    assert_exact(after, emulator)
    assert stats.connected and stats.reconnects == 0 and glove.glove_connected


@pytest.mark.parametrize("mode", ["stream", "poll"])
@pytest.mark.parametrize("status", [True, False])
def test_glove_unplugged_then_plugged(make_emulator, make_glove, mode, status):
    emulator = make_emulator(18)
    with make_glove(emulator.path, mode=mode, status=status) as glove:
        collect(glove, 3)
        emulator.unplug_glove()
        assert wait_until(lambda: glove.glove_connected is False, timeout=1.0)
        expected = "status byte 0x80" if status else "(eg)"
        assert expected in glove.stats.last_error
        time.sleep(0.03)
        glove.drain()
        time.sleep(0.1)
        assert glove.drain() == []          # nothing delivered while the glove is out
        emulator.plug_glove()
        assert wait_until(lambda: glove.glove_connected is True, timeout=1.0)
        samples = collect(glove, 5)
        stats = glove.stats
    assert_exact(samples, emulator)
    assert stats.last_error == "glove plugged in again" and stats.reconnects == 0


@pytest.mark.parametrize("mode", ["stream", "poll"])
def test_port_unplugged_then_replugged(make_emulator, make_glove, mode):
    emulator = make_emulator(22)
    glove = make_glove(emulator.path, mode=mode, status=True)
    glove.BACKOFF = (0.1, 0.2)              # time to see "read failed" before "open failed"
    with glove:
        collect(glove, 3)
        emulator.unplug_port()
        assert wait_until(lambda: not glove.stats.connected, timeout=1.0)
        assert "read failed" in glove.stats.last_error
        time.sleep(0.15)
        assert "open failed" in glove.stats.last_error and not os.path.exists(emulator.path)
        emulator.replug_port()
        assert wait_until(lambda: glove.stats.connected and glove.stats.reconnects == 1)
        glove.drain()
        samples = collect(glove, 5)
    assert_exact(samples, emulator)


def test_silent_stream_after_a_power_glitch_reconnects(make_emulator, make_glove):
    emulator = make_emulator(18, restart_delay=0.05)
    glove = make_glove(emulator.path, timestamp=True, status=True)
    glove.STALL_S = 0.2
    with glove:
        collect(glove, 3)
        emulator.power_cycle()              # stream stops, options forgotten
        assert wait_until(lambda: glove.stats.reconnects == 1, timeout=2.0)
        assert "no data from" in glove.stats.last_error
        glove.drain()
        samples = collect(glove, 5)
    assert emulator.timestamp and emulator.status_byte     # set again by the reconnect
    assert_exact(samples, emulator)


@pytest.mark.parametrize("mode", ["stream", "poll"])
def test_stop_is_prompt_and_stops_the_stream(make_emulator, make_glove, mode):
    emulator = make_emulator(18)
    glove = make_glove(emulator.path, mode=mode).start()
    collect(glove, 2)
    thread = glove._reader.thread
    started = time.monotonic()
    glove.stop()
    assert time.monotonic() - started < 1.0 and not thread.is_alive()
    assert wait_until(lambda: not emulator.streaming, timeout=0.5)
    assert emulator.received_commands()[-1] == (b"\x03" if mode == "stream" else b"G")


def test_stop_is_prompt_while_waiting_for_a_restart(make_emulator, make_glove):
    emulator = make_emulator(18, restart_delay=5.0)
    glove = make_glove(emulator.path, restart=True, restart_timeout=4.0).start()
    assert wait_until(lambda: emulator.restarting, timeout=1.0)
    thread = glove._reader.thread
    started = time.monotonic()
    glove.stop()
    assert time.monotonic() - started < 1.0 and not thread.is_alive()


def test_missing_port_gives_a_clear_status(tmp_path, make_glove):
    path = str(tmp_path / "no-such-port")
    glove = make_glove(path).start()
    assert wait_until(lambda: "open failed" in (glove.stats.last_error or ""), timeout=1.0)
    assert path in glove.stats.last_error and not glove.stats.connected
    started = time.monotonic()
    glove.stop()
    assert time.monotonic() - started < 1.0 and glove.latest() is None
    once = make_glove(path, reconnect=False).start()
    assert wait_until(lambda: not once.running, timeout=1.0)
    assert "open failed" in once.stats.last_error


def test_silent_port_gives_a_clear_status(make_glove):
    with PtyPort() as port, make_glove(port.path) as glove:
        assert wait_until(lambda: "no answer to ?S" in (glove.stats.last_error or ""))
        assert not glove.stats.connected


def test_socket_url(make_emulator, make_glove):
    """serial_for_url: the same driver through a TCP serial server (here a bridge to the pty)."""
    emulator = make_emulator(18)
    server = socket.create_server(("127.0.0.1", 0))
    done = threading.Event()

    def bridge():
        try:
            conn, _ = server.accept()
            with conn, serial.serial_for_url(emulator.path, timeout=0) as tty:
                while not done.is_set():
                    ready, _, _ = select.select([conn, tty.fileno()], [], [], 0.02)
                    if conn in ready:
                        data = conn.recv(4096)
                        if not data:
                            return
                        tty.write(data)
                    if tty.fileno() in ready:
                        conn.sendall(tty.read(4096))
        except OSError:
            return                          # the test's end closed the server

    thread = threading.Thread(target=bridge, daemon=True)
    thread.start()
    try:
        url = f"socket://127.0.0.1:{server.getsockname()[1]}"
        with make_glove(url, timestamp=True) as glove:
            samples = collect(glove, 5)
            assert glove.sensors == 18
    finally:
        done.set()
        server.close()
        thread.join(1.0)
    assert_exact(samples, emulator)


# --- the command line -------------------------------------------------------------------------

def test_command_line_emulator(tmp_path, make_glove):
    link = str(tmp_path / "cli-glove")
    package_root = str(Path(cg.__file__).resolve().parents[2])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (package_root, os.environ.get("PYTHONPATH")) if p))
    process = subprocess.Popen(
        [sys.executable, "-m", "handsculpt.emulate", "cyberglove", "--sensors", "18",
         "--left", "--link", link], stdout=subprocess.PIPE, text=True, env=env,
        preexec_fn=default_sigint)
    try:
        assert process.stdout.readline().strip() == link
        with make_glove(link) as glove:
            sample = glove.wait_for_sample(2.0)
            assert sample is not None and sample.raw.shape == (18,)
            assert glove.right_handed is False
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=3.0) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        process.stdout.close()
