"""Glove logs: write/read round trips, damaged files, a writer killed mid-recording, replay, CSV."""

from __future__ import annotations

import functools
import gzip
import inspect
import math
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import handsculpt
from handsculpt.devices.base import GloveSample, LiveSource, TrackerSample
from handsculpt.devices.osc import OscHand, OscSender
from handsculpt.logs import (
    MAGIC,
    CsvColumns,
    CsvRangeWarning,
    GloveLog,
    LogFormatError,
    LogTruncatedWarning,
    LogWarning,
    LogWriter,
    Recorder,
    Replay,
    import_csv,
    read_log,
    write_log,
)
from handsculpt.logs.writer import partial_path

import polling

SENSORS = 22
CALIBRATION = {"gain": [0.5] * SENSORS, "offset": [12] * SENSORS, "note": "vendor file"}
HAND_MODEL = {"bones_mm": {"index": [68.12, 39.78, 22.38, 15.82]}, "border": 15.0}


def make_samples(rng: np.random.Generator, n: int, with_pose: bool = True):
    """n glove samples with awkward floats; every third sample lacks a pose."""
    times = np.cumsum(rng.uniform(0.005, 0.015, size=n)) + 1234.5
    raw = rng.integers(0, 256, size=(n, SENSORS), dtype=np.uint8)
    position = rng.normal(scale=30.0, size=(n, 3))
    orientation = rng.normal(size=(n, 4))
    orientation /= np.linalg.norm(orientation, axis=1, keepdims=True)
    has_pose = (np.arange(n) % 3 != 0) & with_pose
    return times, raw, position, orientation, has_pose


def write_samples(path: Path, samples, **options) -> None:
    times, raw, position, orientation, has_pose = samples
    with LogWriter(path, sensors=SENSORS, device="CyberGlove II", rate_hz=100.0,
                   calibration=CALIBRATION, hand_model=HAND_MODEL, **options) as writer:
        for i in range(len(times)):
            pose = (position[i], orientation[i]) if has_pose[i] else (None, None)
            writer.write(times[i], raw[i], *pose)


def assert_log_equals(log: GloveLog, samples, count: int | None = None) -> None:
    times, raw, position, orientation, has_pose = (a[:count] for a in samples)
    assert len(log) == len(times)
    np.testing.assert_array_equal(log.times, times)
    assert log.raw.dtype == np.uint8
    np.testing.assert_array_equal(log.raw, raw)
    np.testing.assert_array_equal(log.has_pose, has_pose)
    np.testing.assert_array_equal(log.position[has_pose], position[has_pose])
    np.testing.assert_array_equal(log.orientation[has_pose], orientation[has_pose])
    assert np.isnan(log.position[~has_pose]).all()


@pytest.fixture(params=["glove.hslog", "glove.hslog.gz"])
def log_path(request, tmp_path) -> Path:
    return tmp_path / request.param


# --- round trips ----------------------------------------------------------------------------------


def test_round_trip_is_exact(log_path, rng):
    samples = make_samples(rng, 200)
    write_samples(log_path, samples)
    log = read_log(log_path)
    assert_log_equals(log, samples)
    assert log.skipped == 0 and not log.truncated


def test_gz_paths_are_gzip_and_plain_paths_are_text(log_path, rng):
    write_samples(log_path, make_samples(rng, 5))
    data = log_path.read_bytes()
    if log_path.suffix == ".gz":
        assert data[:2] == b"\x1f\x8b"
        data = gzip.decompress(data)  # a standard, complete gzip file once closed
    first, *rest = data.decode().splitlines()
    assert first.startswith(MAGIC + " {")
    assert len(rest) == 5


def test_header_fields(log_path, rng):
    write_samples(log_path, make_samples(rng, 3), extra={"operator": "ada", "session": 7})
    log = read_log(log_path)
    header = log.header
    assert header["format"] == "HSLOG" and header["version"] == 1
    assert header["kind"] == log.kind == "glove"
    assert header["device"] == "CyberGlove II"
    assert header["sensors"] == log.sensors == SENSORS
    assert header["units"] == log.units == "cm"
    assert header["rate_hz"] == 100.0
    assert header["clock"] == "monotonic"
    assert header["calibration"] == CALIBRATION
    assert header["hand_model"] == HAND_MODEL
    assert header["operator"] == "ada" and header["session"] == 7
    assert len(header["created"]) == 20 and header["created"].endswith("Z")


def test_header_rejects_what_json_cannot_hold(tmp_path):
    with pytest.raises(ValueError, match="calibration"):
        LogWriter(tmp_path / "a.hslog", calibration={"gain": np.float32(1.5)})
    with pytest.raises(ValueError, match="'kind'"):
        LogWriter(tmp_path / "b.hslog", extra={"kind": "other"})


def test_joints_log_round_trip(log_path, rng):
    n = 30
    times = np.arange(n) * 0.01
    joints = rng.normal(scale=50.0, size=(n, 26, 3))
    with LogWriter(log_path, kind="joints", layout="openxr26", device="OscHand") as writer:
        for i in range(n):
            pose = ([1.0, 2.0, i], [1.0, 0.0, 0.0, 0.0]) if i % 2 else (None, None)
            writer.write_joints(times[i], joints[i], *pose)
    log = read_log(log_path)
    assert log.kind == "joints" and log.layout == "openxr26" and log.header["joints"] == 26
    assert log.raw is None
    np.testing.assert_array_equal(log.times, times)
    np.testing.assert_array_equal(log.joints, joints)
    np.testing.assert_array_equal(log.has_pose, np.arange(n) % 2 == 1)
    np.testing.assert_array_equal(log.position[1::2, 2], np.arange(1, n, 2))


def test_writer_rejects_bad_samples(tmp_path):
    with LogWriter(tmp_path / "a.hslog", sensors=4) as writer:
        writer.write(1.0, [1, 2, 3, 4])
        with pytest.raises(ValueError, match=r"raw: expected shape \(4,\)"):
            writer.write(2.0, [1, 2, 3])
        with pytest.raises(ValueError, match="0..255"):
            writer.write(2.0, [1, 2, 3, 256])
        with pytest.raises(ValueError, match="before the previous"):
            writer.write(0.5, [1, 2, 3, 4])
        with pytest.raises(ValueError, match="both position and orientation"):
            writer.write(2.0, [1, 2, 3, 4], position=[0, 0, 0])
        with pytest.raises(ValueError, match="this is a glove log"):
            writer.write_joints(2.0, np.zeros((21, 3)))
    assert len(read_log(tmp_path / "a.hslog")) == 1
    with pytest.raises(FileExistsError):
        LogWriter(tmp_path / "a.hslog")
    LogWriter(tmp_path / "a.hslog", overwrite=True).close()
    assert len(read_log(tmp_path / "a.hslog")) == 0


def test_writer_flushes_while_idle(log_path):
    """A paused recording still reaches the file within the flush interval, before close."""
    writer = LogWriter(log_path, sensors=2, flush_interval=0.2)
    try:
        for i in range(3):
            writer.write(i * 0.01, [i, i + 1])
        time.sleep(0.6)  # > 1.25 x the interval, with no writes to trigger a flush
        assert not log_path.exists()            # only a finished log has the name
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            log = read_log(writer.partial)
        # An open gzip stream has no trailer yet; a plain log has only whole lines.
        assert [w.category for w in caught] == ([LogTruncatedWarning]
                                               if log_path.suffix == ".gz" else [])
        np.testing.assert_array_equal(log.raw, [[0, 1], [1, 2], [2, 3]])
    finally:
        writer.close()
    assert len(read_log(log_path)) == 3


# --- damaged files --------------------------------------------------------------------------------


def test_truncated_last_line_warns_and_keeps_the_rest(tmp_path, rng):
    path = tmp_path / "cut.hslog"
    samples = make_samples(rng, 50)
    write_samples(path, samples)
    data = path.read_bytes()
    path.write_bytes(data[:-7])  # cut inside the last line
    with pytest.warns(LogTruncatedWarning, match="line 51 is cut off"):
        log = read_log(path)
    assert log.truncated
    assert_log_equals(log, samples, count=49)


def test_gzip_without_trailer_warns_and_keeps_the_rest(tmp_path, rng):
    path = tmp_path / "cut.hslog.gz"
    samples = make_samples(rng, 50)
    write_samples(path, samples)
    data = path.read_bytes()
    path.write_bytes(data[:-8])  # the gzip trailer: CRC32 and size
    with pytest.warns(LogTruncatedWarning, match="no gzip trailer"):
        log = read_log(path)
    assert_log_equals(log, samples)
    # Cut deep into the compressed data: whatever decompresses is an intact prefix.
    path.write_bytes(data[:len(data) // 2])
    with pytest.warns(LogTruncatedWarning):
        log = read_log(path)
    assert 0 < len(log) < 50
    assert_log_equals(log, samples, count=len(log))


def test_log_warnings_share_a_base():
    assert issubclass(LogTruncatedWarning, LogWarning) and issubclass(CsvRangeWarning, LogWarning)


BAD_LINES = {
    "short hex": ("1300.0 0102", "sensors: expected 44 hex digits (22 sensors), got 4"),
    "not hex": ("1300.0 " + "zz" * SENSORS, "sensors: not hexadecimal"),
    "field count": ("1300.0 " + "00" * SENSORS + " 1.0 2.0", "expected 2 fields"),
    "bad time": ("12:00 " + "00" * SENSORS, "time: expected a number, got '12:00'"),
    "nan pose": ("1300.0 " + "00" * SENSORS + " 1 2 nan 1 0 0 0",
                 "position z: expected a finite number"),
    "zero quaternion": ("1300.0 " + "00" * SENSORS + " 1 2 3 0 0 0 0", "zero length"),
    "time backwards": ("1.0 " + "00" * SENSORS, "time: 1.0 is before the previous sample's"),
    "binary": ("1300.0 \xff" + "00" * SENSORS, "not ASCII text"),
}


def insert_line(path: Path, after: int, line: str) -> None:
    lines = path.read_bytes().split(b"\n")
    lines.insert(after, line.encode("latin-1"))
    path.write_bytes(b"\n".join(lines))


@pytest.mark.parametrize("name", BAD_LINES)
def test_malformed_line_is_an_error_naming_file_line_and_problem(tmp_path, rng, name):
    path = tmp_path / "bad.hslog"
    samples = make_samples(rng, 10)
    write_samples(path, samples)
    bad, reason = BAD_LINES[name]
    insert_line(path, 5, bad)  # after the header and 4 samples: file line 6
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    message = str(info.value)
    assert isinstance(info.value, ValueError)
    assert str(path) in message and "line 6" in message and reason in message
    assert info.value.line == 6


@pytest.mark.parametrize("name", BAD_LINES)
def test_skip_mode_skips_and_counts_malformed_lines(tmp_path, rng, name):
    path = tmp_path / "bad.hslog"
    samples = make_samples(rng, 10)
    write_samples(path, samples)
    insert_line(path, 5, BAD_LINES[name][0])
    insert_line(path, 9, "also broken")
    log = read_log(path, on_error="skip")
    assert log.skipped == 2
    assert [line for line, _ in log.skipped_lines] == [6, 10]  # 0-based insert 9 = line 10
    assert BAD_LINES[name][1] in log.skipped_lines[0][1]
    assert_log_equals(log, samples)


def test_comments_and_blank_lines_are_ignored(tmp_path, rng):
    path = tmp_path / "notes.hslog"
    samples = make_samples(rng, 6)
    write_samples(path, samples)
    insert_line(path, 3, "# glove re-seated here")
    insert_line(path, 5, "")
    assert_log_equals(read_log(path), samples)


@pytest.mark.parametrize("first, reason", [
    ("hello world", "not a HandSculpt log"),
    (MAGIC + " {not json", "invalid JSON"),
    (MAGIC + ' {"version":4,"kind":"glove","sensors":22}', "version 4 not supported"),
    (MAGIC + ' {"version":1,"kind":"angles","sensors":22}', "kind: .* \\(version 1\\)"),
    (MAGIC + ' {"version":1,"kind":"mocap","sensors":22}', "kind"),
    (MAGIC + ' {"version":1,"kind":"glove"}', "sensors: expected a positive integer"),
])
def test_bad_header_is_an_error_in_either_mode(tmp_path, first, reason):
    path = tmp_path / "header.hslog"
    path.write_text(first + "\n0.0 00\n")
    for mode in ("raise", "skip"):
        with pytest.raises(LogFormatError, match=reason) as info:
            read_log(path, on_error=mode)
        assert info.value.line == 1 and str(path) in str(info.value)


def test_empty_file_is_an_error(tmp_path):
    path = tmp_path / "empty.hslog"
    path.write_bytes(b"")
    with pytest.raises(LogFormatError, match="empty file"):
        read_log(path)


# --- a writer killed mid-recording ----------------------------------------------------------------


def child_sample(i):
    """Sample i of the child's recording: a pure function of i, shared with the child."""
    raw = [(i + 7 * j) % 256 for j in range(22)]
    angle = 0.01 * i
    position = [0.5 * i, -0.25 * i, 1.0 + i / 3.0]
    orientation = [math.cos(angle), 0.0, 0.0, math.sin(angle)]
    return i / 100.0, raw, position, orientation


CHILD_RATE_HZ = 100.0
CHILD_MAIN = """
import sys, time
from handsculpt.logs import LogWriter
writer = LogWriter(sys.argv[1], sensors=22, device="sigkill-child", rate_hz=RATE)
print("ready", flush=True)
start = time.monotonic()
i = 0
while True:
    writer.write(*child_sample(i))
    print(i, time.monotonic(), flush=True)
    i += 1
    delay = start + i / RATE - time.monotonic()
    if delay > 0:
        time.sleep(delay)
"""
# Seconds the child records before it is killed, and the most a kill may lose.
RECORD_FOR = 1.5
MAY_LOSE = 1.0


def test_a_recording_takes_its_name_only_when_it_is_finished(tmp_path, rng):
    # Issue 20: recordings finish by rename. While recording only NAME.partial exists; an old
    # file of the name is replaced at close (overwrite=True) and not before; without overwrite a
    # file that took the name meanwhile is not replaced and the recording stays in NAME.partial.
    samples = make_samples(rng, 20)
    path = tmp_path / "take.hslog.gz"
    path.write_bytes(b"the old take")
    writer = LogWriter(path, sensors=SENSORS, overwrite=True)
    for i in range(10):
        writer.write(samples[0][i], samples[1][i])
    writer.flush()
    assert path.read_bytes() == b"the old take" and writer.partial == partial_path(path)
    assert writer.partial.name == "take.hslog.gz.partial" and writer.partial.exists()
    writer.close()
    assert len(read_log(path)) == 10 and not writer.partial.exists()

    other = tmp_path / "other.hslog"
    writer = LogWriter(other, sensors=SENSORS)
    writer.write(samples[0][0], samples[1][0])
    other.write_text("someone else's file, made while recording")
    with pytest.raises(FileExistsError, match="the recording is kept in .*other.hslog.partial"):
        writer.close()
    assert other.read_text() == "someone else's file, made while recording"
    assert len(read_log(partial_path(other))) == 1
    # A partial file left behind (a killed recording) is not overwritten by a new one.
    other.unlink()
    with pytest.raises(FileExistsError, match="an unfinished recording of other.hslog is there"):
        LogWriter(other, sensors=SENSORS)
    assert len(read_log(partial_path(other))) == 1
    # A with block left by an exception before any sample leaves nothing behind.
    with pytest.raises(KeyboardInterrupt):
        with LogWriter(tmp_path / "none.hslog", sensors=SENSORS):
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "other.hslog.partial", "take.hslog.gz"]


FULL_DISK_CHILD = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
from handsculpt.logs import LogWriter
writer = LogWriter(sys.argv[1], sensors=22, flush_interval=3600.0)
try:
    for i in range(100000):
        writer.write(i / 100.0, [i % 256] * 22)
        writer.flush()
except OSError as exc:
    print(i, exc, sep="\\n")
try:
    writer.close()
except OSError as exc:
    print(exc)
"""


def test_a_full_disk_while_recording_keeps_what_was_recorded(tmp_path):
    # The kernel refuses to grow the file past 20,000 bytes, as a full disk would: the error is
    # one line naming the log (at the write and again at close), and what was flushed before it
    # is kept in NAME.partial, a readable log.
    path = tmp_path / "full.hslog"
    env = dict(os.environ, PYTHONPATH=str(Path(handsculpt.__file__).resolve().parent.parent))
    done = subprocess.run([sys.executable, "-c", FULL_DISK_CHILD, str(path)], env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    count, error, again = done.stdout.splitlines()
    message = (f"cannot write {path}: File too large; what was recorded until then is kept in "
               f"{partial_path(path)}")
    assert error == again == message
    assert not path.exists()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = read_log(partial_path(path))      # the line the limit cut is dropped, and said
    assert all(issubclass(w.category, LogTruncatedWarning) for w in caught), caught
    # Lost: only the line of the write the system refused (sample `count`, cut by the limit);
    # every sample flushed before it is there.
    assert len(log) == int(count) > 0 and partial_path(path).stat().st_size <= 20000
    np.testing.assert_array_equal(log.times, np.arange(len(log)) / 100.0)


@pytest.mark.parametrize("name", ["killed.hslog", "killed.hslog.gz"])
def test_sigkill_loses_at_most_the_last_second(tmp_path, name):
    path = tmp_path / name
    code = f"import math\nRATE = {CHILD_RATE_HZ}\n{inspect.getsource(child_sample)}\n{CHILD_MAIN}"
    package_root = str(Path(handsculpt.__file__).resolve().parent.parent)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (package_root, os.environ.get("PYTHONPATH")) if p))
    child = subprocess.Popen([sys.executable, "-c", code, str(path)], stdout=subprocess.PIPE,
                             text=True, env=env)
    try:
        assert child.stdout.readline().strip() == "ready"
        time.sleep(RECORD_FOR)
        killed_at = time.monotonic()
        os.kill(child.pid, signal.SIGKILL)
        child.wait(5)
        printed = [line.split() for line in child.stdout.read().splitlines()]
    finally:
        if child.poll() is None:
            child.kill()
        child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    # The kill may cut the child's last line short: only that one may be incomplete.
    if printed and len(printed[-1]) != 2:
        printed.pop()
    written_at = {int(i): float(t) for i, t in printed}
    assert len(written_at) > CHILD_RATE_HZ * RECORD_FOR * 0.5, "the child wrote too little to judge"

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # The killed recording is its partial file, a readable log; the name stays free.
        assert not path.exists()
        log = read_log(partial_path(path))
    assert all(issubclass(w.category, LogTruncatedWarning) for w in caught), caught
    if name.endswith(".gz"):
        assert caught, "a killed gzip writer leaves no trailer, which the reader should report"

    n = len(log)
    must_have = max(i for i, t in written_at.items() if t <= killed_at - MAY_LOSE)
    assert n > must_have, f"lost samples older than {MAY_LOSE} s: read {n}, wrote {must_have + 1}"
    assert n <= max(written_at) + 2  # never more than the child wrote (its last print may lag)
    expected = [child_sample(i) for i in range(n)]
    np.testing.assert_array_equal(log.times, [e[0] for e in expected])
    np.testing.assert_array_equal(log.raw, [e[1] for e in expected])
    np.testing.assert_array_equal(log.position, [e[2] for e in expected])
    np.testing.assert_array_equal(log.orientation, [e[3] for e in expected])
    assert log.header["device"] == "sigkill-child"


# --- replay ---------------------------------------------------------------------------------------


def linear_log(n: int = 9, step: float = 0.25) -> GloveLog:
    """Sensors, positions and joints linear in time, on dyadic times, so interpolation is exact."""
    times = 10.0 + np.arange(n) * step
    k = np.arange(n, dtype=np.float64)
    raw = (np.arange(4)[None, :] * 3 + 16 * k[:, None]).astype(np.uint8)
    position = np.stack([k, 2 * k, -4 * k], axis=1)
    orientation = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    log = GloveLog(header={"version": 1, "kind": "glove", "sensors": 4}, times=times, raw=raw,
                   position=position, orientation=orientation, has_pose=np.ones(n, dtype=bool))
    return log


def test_replay_interpolates_linear_data_exactly():
    replay = Replay(linear_log())
    frame = replay.at(10.0 + 2.5 * 0.25)  # halfway between samples 2 and 3
    assert frame.index == 2
    np.testing.assert_array_equal(frame.raw, [40.0, 43.0, 46.0, 49.0])
    np.testing.assert_array_equal(frame.position, [2.5, 5.0, -10.0])
    frame = replay.at(10.0 + 6.75 * 0.25)
    np.testing.assert_array_equal(frame.raw, [108.0, 111.0, 114.0, 117.0])
    np.testing.assert_array_equal(frame.position, [6.75, 13.5, -27.0])


def test_replay_matches_the_line_at_any_time(rng):
    replay = Replay(linear_log())
    for t in rng.uniform(10.0, 12.0, size=50):
        k = (t - 10.0) / 0.25
        frame = replay.at(t)
        np.testing.assert_allclose(frame.raw, np.arange(4) * 3 + 16 * k, rtol=0, atol=1e-9)
        np.testing.assert_allclose(frame.position, [k, 2 * k, -4 * k], rtol=0, atol=1e-12)
        assert frame.index == int(k)


def test_replay_clamps_at_the_ends():
    replay = Replay(linear_log())
    before, after = replay.at(-100.0), replay.at(1e6)
    np.testing.assert_array_equal(before.raw, replay.sample(0).raw)
    np.testing.assert_array_equal(after.raw, replay.sample(-1).raw)
    np.testing.assert_array_equal(after.position, [8.0, 16.0, -32.0])
    assert before.time == replay.start and after.time == replay.end
    assert (before.index, after.index) == (0, 8)


def rotation_z(degrees: float) -> np.ndarray:
    half = math.radians(degrees) / 2.0
    return np.array([math.cos(half), 0.0, 0.0, math.sin(half)])


def two_pose_log(q0, q1) -> GloveLog:
    return GloveLog(header={"version": 1, "kind": "glove", "sensors": 1},
                    times=np.array([0.0, 1.0]), raw=np.zeros((2, 1), np.uint8),
                    position=np.zeros((2, 3)), orientation=np.array([q0, q1]),
                    has_pose=np.ones(2, dtype=bool))


def test_slerp_midpoint_and_quarter():
    replay = Replay(two_pose_log(rotation_z(0.0), rotation_z(90.0)))
    np.testing.assert_allclose(replay.at(0.5).orientation, rotation_z(45.0), rtol=0, atol=1e-12)
    # At a quarter slerp turns a quarter of the way; a normalised lerp would give ~21.6 degrees.
    np.testing.assert_allclose(replay.at(0.25).orientation, rotation_z(22.5), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(replay.at(0.0).orientation, rotation_z(0.0))


def test_slerp_takes_the_short_way_round():
    # -q is the same rotation as q; the midpoint must still be 45 degrees, not 45 + 180.
    replay = Replay(two_pose_log(rotation_z(0.0), -rotation_z(90.0)))
    frame = replay.at(0.5).orientation
    np.testing.assert_allclose(frame * np.sign(frame[0]), rotation_z(45.0), rtol=0, atol=1e-12)


def test_pose_is_held_next_to_a_sample_without_one():
    log = linear_log(4)
    log.has_pose[2:] = False
    log.position[2:] = np.nan
    log.orientation[2:] = np.nan
    replay = Replay(log)
    np.testing.assert_array_equal(replay.at(10.125).position, [0.5, 1.0, -2.0])
    np.testing.assert_array_equal(replay.at(10.375).position, [1.0, 2.0, -4.0])  # held
    frame = replay.at(10.625)                                                    # none either side
    assert frame.position is None and frame.orientation is None and frame.raw is not None


def test_seek_sample_and_iteration():
    replay = Replay(linear_log())
    assert replay.seek(10.6) == 2 and replay.time == 10.6
    times = [t for t, _ in replay]
    assert times == [10.75, 11.0, 11.25, 11.5, 11.75, 12.0]
    assert replay.time == 12.0
    replay.seek(-5.0)
    assert replay.time == replay.start
    first = next(iter(replay))
    assert first[0] == 10.0 and first[1].raw.dtype == np.uint8
    np.testing.assert_array_equal(replay.sample(3).raw, [48, 51, 54, 57])
    assert replay.sample(-1).index == 8
    with pytest.raises(IndexError):
        replay.sample(9)


def test_frames_and_play_at_a_rate():
    replay = Replay(linear_log())  # 10.0 .. 12.0
    frames = list(replay.frames(10.0))
    assert len(frames) == 21
    np.testing.assert_allclose([f.time for f in frames], 10.0 + np.arange(21) / 10.0)
    np.testing.assert_allclose(frames[5].position, [2.0, 4.0, -8.0], rtol=0, atol=1e-12)
    replay.seek(11.5)
    played = list(replay.play(4.0))
    assert [t for t, _ in played] == [11.5, 11.75, 12.0]
    assert replay.time == 12.0
    replay.seek(11.9)
    started = time.monotonic()
    assert len(list(replay.play(20.0, realtime=True))) == 3   # 11.9, 11.95, 12.0
    assert time.monotonic() - started >= 0.09


def test_replay_of_joints_and_from_a_path(tmp_path):
    path = tmp_path / "joints.hslog.gz"
    joints = np.arange(2 * 21 * 3, dtype=np.float64).reshape(2, 21, 3)
    with LogWriter(path, kind="joints", layout="mediapipe21") as writer:
        writer.write_joints(0.0, joints[0])
        writer.write_joints(0.5, joints[1])
    replay = Replay(path)
    frame = replay.at(0.25)
    assert frame.raw is None and frame.position is None
    np.testing.assert_array_equal(frame.joints, (joints[0] + joints[1]) / 2)


def test_replay_needs_samples(tmp_path):
    path = tmp_path / "none.hslog"
    LogWriter(path).close()
    with pytest.raises(ValueError, match="no samples"):
        Replay(path)


# --- CSV import -----------------------------------------------------------------------------------


def write_vendor_csv(path: Path, rows: int = 8) -> dict:
    """A recording as other glove software might write it: milliseconds, sensors as 0..1 floats,
    a quaternion in x, y, z, w order and a position in millimetres."""
    sensor_names = [f"s{j}" for j in range(SENSORS)]
    header = ["frame", "timestamp_ms"] + sensor_names + ["qx", "qy", "qz", "qw", "px", "py", "pz"]
    lines = [",".join(header)]
    expected = {"times": [], "raw": [], "orientation": [], "position": []}
    for i in range(rows):
        raw = [(i * 11 + j * 9) % 256 for j in range(SENSORS)]
        angle = 0.1 * i
        quat_xyzw = [0.0, math.sin(angle), 0.0, math.cos(angle)]
        pos_mm = [10.0 * i, 20.0, -5.0 * i]
        cells = [str(i), str(1000 + 10 * i)] + [repr(v / 255.0) for v in raw]
        cells += [repr(v) for v in quat_xyzw + pos_mm]
        lines.append(",".join(cells))
        expected["times"].append((1000 + 10 * i) / 1000.0)
        expected["raw"].append(raw)
        expected["orientation"].append([math.cos(angle), 0.0, math.sin(angle), 0.0])
        expected["position"].append([v / 10.0 for v in pos_mm])
    path.write_text("\n".join(lines) + "\n")
    return expected


VENDOR_COLUMNS = {
    "time": "timestamp_ms", "time_scale": 0.001,
    "sensors": [f"s{j}" for j in range(SENSORS)], "sensor_scale": 255.0,
    "quaternion": ["qx", "qy", "qz", "qw"], "quaternion_order": "xyzw",
    "position": ["px", "py", "pz"], "position_scale": 0.1,
}


def test_csv_import_with_a_column_map(tmp_path):
    path = tmp_path / "vendor.csv"
    expected = write_vendor_csv(path)
    log = import_csv(path, VENDOR_COLUMNS, device="VendorGlove", calibration=CALIBRATION)
    assert log.kind == "glove" and log.sensors == SENSORS
    assert log.header["device"] == "VendorGlove" and log.header["calibration"] == CALIBRATION
    assert log.header["rate_hz"] == pytest.approx(100.0)
    np.testing.assert_allclose(log.times, expected["times"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(log.raw, expected["raw"])
    np.testing.assert_allclose(log.orientation, expected["orientation"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(log.position, expected["position"], rtol=0, atol=1e-12)
    assert log.has_pose.all()


def test_csv_import_drives_replay_and_converts_to_a_log(tmp_path):
    path = tmp_path / "vendor.csv"
    write_vendor_csv(path)
    log = import_csv(path, CsvColumns(**VENDOR_COLUMNS))
    out = tmp_path / "converted.hslog.gz"
    write_log(log, out)
    again = read_log(out)
    assert again.header["source"] == str(path)
    np.testing.assert_array_equal(again.times, log.times)
    np.testing.assert_array_equal(again.raw, log.raw)
    np.testing.assert_array_equal(again.orientation, log.orientation)
    assert Replay(again).at(1.035).index == 3


def test_csv_by_index_with_offset_and_without_pose(tmp_path):
    path = tmp_path / "plain.csv"
    path.write_text("# exported by some tool\n0.0;100;-20\n\n0.5;110;-10\n")
    columns = CsvColumns(time=0, sensors=[1, 2], sensor_offset=[-100.0, 20.0])
    log = import_csv(path, columns, delimiter=";")
    np.testing.assert_array_equal(log.times, [0.0, 0.5])
    np.testing.assert_array_equal(log.raw, [[0, 0], [10, 10]])
    assert log.position is None and not log.has_pose.any()


def test_csv_missing_columns_are_named(tmp_path):
    path = tmp_path / "vendor.csv"
    write_vendor_csv(path)
    columns = {**VENDOR_COLUMNS, "quaternion": ["qx", "qy", "qz", "q_w"], "time": "t"}
    with pytest.raises(LogFormatError, match=r"columns not in the header: 't', 'q_w'") as info:
        import_csv(path, columns)
    assert str(path) in str(info.value)
    with pytest.raises(ValueError, match="unknown keys"):
        import_csv(path, {**VENDOR_COLUMNS, "wrist": ["a"]})
    with pytest.raises(ValueError, match="permutation of 'wxyz'"):
        import_csv(path, {**VENDOR_COLUMNS, "quaternion_order": "xyzz"})
    with pytest.raises(ValueError, match="4 columns"):
        import_csv(path, {**VENDOR_COLUMNS, "quaternion": ["qx", "qy", "qz"]})


def test_csv_bad_cells_name_line_and_column(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("t,a,b\n0.0,1,2\n0.1,1,oops\n")
    with pytest.raises(LogFormatError, match=r"line 3: column 'b': expected a number, got 'oops'"):
        import_csv(path, {"time": "t", "sensors": ["a", "b"]})
    path.write_text("t,a,b\n0.0,1,2\n0.1,1\n")
    with pytest.raises(LogFormatError, match=r"line 3: column 'b' \(index 2\) missing"):
        import_csv(path, {"time": "t", "sensors": ["a", "b"]})
    path.write_text("t,a\n1.0,1\n0.5,1\n")
    with pytest.raises(LogFormatError, match="line 3.*before the previous row"):
        import_csv(path, {"time": "t", "sensors": ["a"]})


def test_csv_values_out_of_range_are_clipped_with_a_warning(tmp_path):
    path = tmp_path / "range.csv"
    path.write_text("t,a,b\n0.0,300,5\n0.1,-3,6\n")
    with pytest.warns(CsvRangeWarning, match="'a': 2"):
        log = import_csv(path, {"time": "t", "sensors": ["a", "b"]})
    np.testing.assert_array_equal(log.raw, [[255, 5], [0, 6]])


# --- recording live sources -----------------------------------------------------------------------


class ListSource(LiveSource):
    """A live source that delivers a fixed list of samples once."""

    def __init__(self, samples):
        super().__init__(buffer_size=10_000, reconnect=False)
        self._pending = list(samples)

    def _open(self):
        pass

    def _read(self):
        if self._pending:
            out, self._pending = self._pending, []
            return out
        time.sleep(0.01)
        return []


wait_until = functools.partial(polling.wait_until, timeout=3.0)


def test_recorder_pairs_glove_and_tracker_into_a_log(tmp_path, rng):
    n = 150
    raw = rng.integers(0, 256, size=(n, SENSORS), dtype=np.uint8)
    gloves = [GloveSample(time=100.0 + i * 0.01, raw=raw[i]) for i in range(n)]
    quat = np.array([0.0, 1.0, 0.0, 0.0])
    # Station 1 in inches from t = 100.5 on, 2 ms after each glove record; station 2 is noise.
    trackers = []
    for i in range(50, n):
        trackers.append(TrackerSample(100.002 + i * 0.01, 1, np.array([i, 0.0, 1.0]), quat, "in"))
        trackers.append(TrackerSample(100.003 + i * 0.01, 2, np.array([-1.0, -1.0, -1.0]), quat))
    glove, tracker = ListSource(gloves).start(), ListSource(trackers).start()
    path = tmp_path / "recorded.hslog"
    try:
        assert wait_until(lambda: glove.stats.samples == n
                          and tracker.stats.samples == 2 * (n - 50))
        with LogWriter(path, sensors=SENSORS) as writer:
            recorder = Recorder(writer, glove, tracker, station=1).start()
            assert wait_until(lambda: recorder.samples_recorded == n)
            recorder.stop()
    finally:
        glove.stop()
        tracker.stop()
    log = read_log(path)
    np.testing.assert_array_equal(log.times, [g.time for g in gloves])
    np.testing.assert_array_equal(log.raw, raw)
    # The first station-1 sample (t = 100.502) is within 0.1 s of records 41 on, not of 40
    # (t = 100.40); later records get the station-1 sample 2 ms after them, in centimetres.
    np.testing.assert_array_equal(log.has_pose, np.arange(n) >= 41)
    np.testing.assert_allclose(log.position[50:, 0], np.arange(50, n) * 2.54, rtol=1e-15)
    np.testing.assert_allclose(log.position[41:50, 0], 50 * 2.54, rtol=1e-15)
    np.testing.assert_array_equal(log.position[41:, 1:], np.tile([0.0, 2.54], (n - 41, 1)))
    np.testing.assert_array_equal(log.orientation[41:], np.tile(quat, (n - 41, 1)))


def test_recorder_reraises_writer_errors(tmp_path):
    glove = ListSource([GloveSample(1.0, np.zeros(5, np.uint8))]).start()
    try:
        with LogWriter(tmp_path / "wrong.hslog", sensors=SENSORS) as writer:
            recorder = Recorder(writer, glove).start()
            assert wait_until(lambda: not recorder.running)
            with pytest.raises(ValueError, match=r"raw: expected shape \(22,\)"):
                recorder.stop()
    finally:
        glove.stop()


def test_recording_osc_joints_with_the_wrist_channel(tmp_path, rng):
    path = tmp_path / "osc.hslog"
    sent = [rng.normal(scale=50.0, size=(21, 3)).astype(np.float32) for _ in range(5)]
    with OscHand(port=0) as hand:
        assert hand.wait_listening(2.0)
        with LogWriter(path, kind="joints", layout="mediapipe21", units="cm") as writer:
            with Recorder(writer, hand, hand.wrist) as recorder:
                with OscSender(port=hand.port) as sender:
                    for k, joints in enumerate(sent):
                        sender.send_joints(joints, "mediapipe21",
                                           wrist=([k, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]))
                        time.sleep(0.01)
                assert wait_until(lambda: recorder.samples_recorded == len(sent))
    log = read_log(path)
    assert log.layout == "mediapipe21"
    np.testing.assert_array_equal(log.joints, np.array(sent, dtype=np.float64))
    assert log.has_pose.all()
    np.testing.assert_array_equal(log.position[:, 0], np.arange(len(sent)))
