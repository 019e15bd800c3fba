"""Hostile input to the readers: glove logs, CSV import, OSC datagrams and the pose checks.

Every case is built as a real file (or sent as a real UDP datagram) and must give a documented
error naming the file, line and field (LogFormatError), a ValueError naming the argument, or a
counted rejection (an OSC source's corrupt-frame counter); never another exception type, a value
that overflows float32 further on, or unbounded memory. The last part mutates valid inputs at
random (seeded) and checks that only the documented exception types ever escape.
"""

from __future__ import annotations

import gzip
import json
import math
import socket
import struct
import time
import tracemalloc
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest
from pythonosc import osc_bundle_builder, osc_message_builder

from handsculpt.devices.osc import LAYOUT_JOINTS, OscHand
from handsculpt.rotations import MAX_COORDINATE, normalize, slerp
from handsculpt.hand import HandModel
from handsculpt.logs import (
    MAGIC,
    MAX_JOINTS,
    MAX_LINE_BYTES,
    MAX_SENSORS,
    MAX_TIME,
    CsvColumns,
    LogFormatError,
    LogTruncatedWarning,
    LogWarning,
    LogWriter,
    Replay,
    import_csv,
    read_log,
)
from test_osc import good_joints
from test_osc import message as osc_message

SENSORS = 22
HEX = "00" * SENSORS
IDENTITY_POSE = "1.0 2.0 3.0 1.0 0.0 0.0 0.0"
# Seconds to wait for a datagram on loopback before calling the test failed.
ARRIVAL = 2.0


def header_line(**fields) -> str:
    header = {"format": "HSLOG", "version": 1, "kind": "glove", "sensors": SENSORS,
              "units": "cm", "calibration": {}, "hand_model": {}}
    header.update(fields)
    return MAGIC + " " + json.dumps(header)


def write_log_text(path: Path, lines: list[str], header: str | None = None) -> Path:
    path.write_text("\n".join([header or header_line()] + lines) + "\n")
    return path


def glove_lines(n: int, pose: bool = True) -> list[str]:
    return [f"{i * 0.01!r} {HEX}" + (f" {IDENTITY_POSE}" if pose else "") for i in range(n)]


def read_error(path: Path, on_error: str = "raise") -> LogFormatError:
    with pytest.raises(LogFormatError) as info:
        read_log(path, on_error=on_error)
    assert str(path) in str(info.value)
    return info.value


# --- values past float32's range ------------------------------------------------------------------


def test_joint_positions_beyond_the_limit_name_the_line_and_joint(tmp_path):
    joints = ["0.0"] * 63
    joints[4] = "1e308"              # joint 1 y
    lines = ["0.0 " + " ".join(["1.0"] * 63), "0.01 " + " ".join(joints)]
    path = write_log_text(tmp_path / "j.hslog", lines,
                          header_line(kind="joints", joints=21, layout="mediapipe21"))
    error = read_error(path)
    assert error.line == 3 and "joint 1 y: 1e308 is beyond ±1e+12" in error.reason
    log = read_log(path, on_error="skip")
    assert log.skipped == 1 and len(log) == 1 and log.skipped_lines[0][0] == 3


def angles_log(path: Path, lines: int) -> Path:
    with LogWriter(path, kind="angles", rate_hz=100.0) as writer:
        for i in range(lines):
            writer.write_angles(i / 100.0, np.full(22, 10.0 + i))
    return path


def test_an_angle_beyond_the_limit_or_not_a_number_names_the_line_and_joint(tmp_path):
    path = angles_log(tmp_path / "a.hslog", 3)
    text = path.read_text().splitlines()
    tokens = text[2].split()
    tokens[1 + 5] = "abc"                    # angle 5 (index_pip) of the second sample
    text[2] = " ".join(tokens)
    tokens = text[3].split()
    tokens[1 + 21] = "1e9"                   # the last angle of the third
    text[3] = " ".join(tokens)
    path.write_text("\n".join(text) + "\n")
    error = read_error(path)
    assert error.line == 3 and error.reason == "angle 5 (index_pip): expected a number, got 'abc'"
    log = read_log(path, on_error="skip")
    assert [line for line, _ in log.skipped_lines] == [3, 4]
    assert log.skipped_lines[1][1] == ("angle 21 (wrist_yaw): 1e9 is beyond ±10000, the "
                                       "limit for this field")


def test_the_field_names_are_made_once_per_log_not_for_every_value(tmp_path, monkeypatch):
    # Issue 20: a name built for every value of every line is work thrown away on valid lines.
    from handsculpt.logs import reader

    made = []
    name = reader._sensor_name
    monkeypatch.setattr(reader, "_sensor_name", lambda i: made.append(i) or name(i))
    log = read_log(angles_log(tmp_path / "a.hslog", 50))
    assert len(log) == 50 and sorted(made) == list(range(22))


POSE_FIELD_NAMES = ["position x", "position y", "position z", "orientation w", "orientation x",
                    "orientation y", "orientation z"]


@pytest.mark.parametrize("field", range(7))
def test_every_pose_field_beyond_the_limit_is_refused(tmp_path, field):
    pose = ["1.0", "2.0", "3.0", "1.0", "0.0", "0.0", "0.0"]
    pose[field] = "1e200"
    path = write_log_text(tmp_path / "p.hslog", glove_lines(2) + [f"0.5 {HEX} {' '.join(pose)}"])
    error = read_error(path)
    assert error.line == 4
    assert error.reason.startswith(f"{POSE_FIELD_NAMES[field]}: 1e200 is beyond")
    # The limit itself is accepted: it is a bound, not an open interval.
    pose[field] = repr(MAX_COORDINATE)
    write_log_text(path, glove_lines(2) + [f"0.5 {HEX} {' '.join(pose)}"])
    assert read_log(path).has_pose.all()


def test_a_quaternion_of_1e200_is_not_normalised_to_zero():
    q = normalize([1e200, 1e200, 0.0, 0.0])
    np.testing.assert_allclose(q, [math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0], rtol=1e-15)
    tiny = normalize([0.0, 0.0, 3e-200, 4e-200])
    np.testing.assert_allclose(tiny, [0.0, 0.0, 0.6, 0.8], rtol=1e-15)
    # Ordinary quaternions keep the plain q / |q|, bit for bit.
    plain = np.array([[0.3, -0.1, 0.7, 0.2], [1.0, 2.0, 3.0, 4.0]])
    np.testing.assert_array_equal(normalize(plain),
                                  plain / np.linalg.norm(plain, axis=-1, keepdims=True))
    np.testing.assert_allclose(slerp([1e200, 0, 0, 0], [0, 0, 0, 1e-200], 0.5),
                               [math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)], rtol=1e-15)
    with pytest.raises(ValueError, match="zero or non-finite"):
        normalize([[1.0, 0, 0, 0], [0.0, 0, 0, 0]])


def test_hand_model_pose_checks_refuse_what_would_overflow():
    model = HandModel(mount_orientation=(1e200, 0.0, 0.0, 1e200))
    np.testing.assert_allclose(model.mount_orientation, [math.sqrt(0.5), 0, 0, math.sqrt(0.5)])
    with pytest.raises(ValueError, match="mount_position: .* is beyond"):
        HandModel(mount_position=(0.0, 1e300, 0.0))
    with pytest.raises(ValueError, match="size: expected a positive number up to"):
        HandModel(size=1e300)
    grid = model.grid(np.zeros(22))
    with pytest.raises(ValueError, match="position: 1e\\+300 mm is beyond"):
        model.place(grid, position=[1e300, 0.0, 0.0], orientation=[1.0, 0, 0, 0])
    with pytest.raises(ValueError, match="position: .* is beyond"):
        model.place(grid, position=[1e10, 0.0, 0.0], orientation=[1.0, 0, 0, 0], units="m")
    placed = model.place(grid, position=[1.0, 0.0, 0.0], orientation=[1e200, 0, 0, 0])
    assert np.isfinite(placed).all()
    np.testing.assert_allclose(placed, model.place(grid, [1.0, 0.0, 0.0], [1.0, 0, 0, 0]))


def test_writer_refuses_what_the_reader_would(tmp_path):
    with LogWriter(tmp_path / "w.hslog", sensors=2) as writer:
        with pytest.raises(ValueError, match="time: .* is beyond"):
            writer.write(2e10, [1, 2])
        with pytest.raises(ValueError, match="pose: .* beyond"):
            writer.write(1.0, [1, 2], [0.0, 0.0, 1e300], [1.0, 0, 0, 0])
    with pytest.raises(ValueError, match=f"sensors: expected 1..{MAX_SENSORS}"):
        LogWriter(tmp_path / "x.hslog", sensors=MAX_SENSORS + 1)
    with LogWriter(tmp_path / "j.hslog", kind="joints", joints=2) as writer, \
            pytest.raises(ValueError, match="joints: values beyond"):
        writer.write_joints(0.0, [[0, 0, 0], [0, 1e13, 0]])


# --- headers and sample times ---------------------------------------------------------------------


def test_a_header_nested_100k_deep_is_a_format_error(tmp_path):
    path = tmp_path / "deep.hslog"
    header = header_line()[:-1] + ', "extra": ' + "[" * 100_000 + "]" * 100_000 + "}"
    write_log_text(path, glove_lines(1), header)
    for mode in ("raise", "skip"):
        error = read_error(path, mode)
        assert error.line == 1 and "nested too deeply" in error.reason


def test_a_5000_digit_sensor_count_is_a_format_error(tmp_path):
    path = tmp_path / "digits.hslog"
    write_log_text(path, glove_lines(1), header_line(sensors=0).replace('"sensors": 0',
                                                                       '"sensors": ' + "9" * 5000))
    error = read_error(path)
    assert error.line == 1 and "header: invalid JSON" in error.reason
    # Within Python's digit limit the number parses, and the count's limit names it briefly.
    write_log_text(path, glove_lines(1), header_line(sensors=0).replace('"sensors": 0',
                                                                       '"sensors": ' + "9" * 4000))
    error = read_error(path)
    assert f"up to {MAX_SENSORS}, got a 4000-digit number" in error.reason
    assert len(str(error)) < 400


@pytest.mark.parametrize("count", [MAX_SENSORS + 1, 10 ** 12, 2 ** 63])
def test_a_huge_sensor_count_is_refused_in_either_mode(tmp_path, count):
    path = write_log_text(tmp_path / "huge.hslog", glove_lines(3), header_line(sensors=count))
    for mode in ("raise", "skip"):
        error = read_error(path, mode)
        assert error.line == 1 and f"sensors: expected a positive integer up to {MAX_SENSORS}" \
            in error.reason
    joints = max(count, MAX_JOINTS + 1)
    write_log_text(path, ["0.0 " + "0.0 " * 3], header_line(kind="joints", joints=joints))
    error = read_error(path, "skip")
    assert "joints: expected a positive integer up to" in error.reason


def test_sample_times_beyond_the_limit_are_refused_where_the_log_is_read(tmp_path):
    path = write_log_text(tmp_path / "t.hslog", glove_lines(3) + [f"1e308 {HEX}"])
    error = read_error(path)
    assert error.line == 5 and error.reason.startswith("time: 1e308 is beyond ±1e+10")
    log = read_log(path, on_error="skip")
    assert log.skipped == 1
    replay = Replay(log)   # the rest replays: no OverflowError from a 1e308 s span
    assert len(list(replay.frames(100.0))) == 3
    write_log_text(path, [f"{-MAX_TIME!r} {HEX}", f"{MAX_TIME!r} {HEX}"])
    replay = Replay(path)  # the limits themselves read, and their span is countable
    with pytest.raises(ValueError, match="rate_hz: 1e\\+300 Hz over .* more frames"):
        next(replay.frames(1e300))
    with pytest.raises(ValueError, match="start: expected a finite number"):
        next(replay.frames(10.0, start=math.nan))
    with pytest.raises(ValueError, match="rate_hz: expected a finite number"):
        next(replay.grids(math.inf))
    with pytest.raises(ValueError, match="times: expected finite seconds"):
        replay.at(math.nan)
    with pytest.raises(ValueError, match="times: expected finite seconds"):
        replay.grids_at([0.0, math.inf])
    with pytest.raises(ValueError, match="t: expected finite seconds"):
        replay.seek(math.nan)


def test_a_line_past_the_line_limit_is_refused_without_holding_it(tmp_path):
    path = tmp_path / "long.hslog"
    lines = glove_lines(2) + ["# " + "x" * (MAX_LINE_BYTES + 10)] + glove_lines(4)[2:]
    write_log_text(path, lines)
    error = read_error(path)
    assert error.line == 4 and f"longer than {MAX_LINE_BYTES} bytes" in error.reason
    log = read_log(path, on_error="skip")
    assert len(log) == 4 and log.skipped == 1


# --- gzip: bounded memory and the offset of damage ------------------------------------------------


def gzip_bomb(path: Path, inflated_mb: int) -> None:
    """A valid header, then one line of `inflated_mb` MB of zeros and one good sample, gzip'd:
    a few hundred kilobytes on disk."""
    packer = zlib.compressobj(9, zlib.DEFLATED, zlib.MAX_WBITS | 16)
    parts = [packer.compress((header_line() + "\n" + glove_lines(1)[0] + "\n").encode())]
    block = b"0" * (1 << 20)
    for _ in range(inflated_mb):
        parts.append(packer.compress(block))
    parts.append(packer.compress(b"\n" + glove_lines(2)[1].encode() + b"\n"))
    parts.append(packer.flush())
    path.write_bytes(b"".join(parts))


def peak_bytes(call) -> int:
    tracemalloc.start()
    try:
        call()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_gzip_bomb_is_read_in_bounded_memory(tmp_path):
    path = tmp_path / "bomb.hslog.gz"
    gzip_bomb(path, 64)
    assert path.stat().st_size < 1 << 18          # 64 MB inflated from under 256 KB
    holder = {}

    def skip():
        holder["log"] = read_log(path, on_error="skip")

    # Reading the whole file into memory first (as an inflate-then-split reader does) peaks
    # above 64 MB (the old reader: 270 MB); a streaming reader holds a few pieces and one line.
    assert peak_bytes(skip) < 16 << 20
    log = holder["log"]
    assert len(log) == 2 and log.skipped == 1 and log.skipped_lines[0][0] == 3
    with pytest.raises(LogFormatError, match="line 3: longer than"):
        read_log(path)


def damaged_gzip(tmp_path: Path, rng) -> tuple[Path, int]:
    """A real gzip log of 3000 samples (about 90 KB) whose compressed data is damaged at a known
    byte right after the writer's mid-file flush, and that offset.

    A flush ends with an empty stored block (00 00 ff ff) and the next deflate block starts on
    the byte after it; 0x07 there is a final block of the reserved type 3, which zlib refuses at
    exactly that byte.
    """
    path = tmp_path / "damaged.hslog.gz"
    with LogWriter(path, sensors=SENSORS) as writer:
        for i in range(3000):
            writer.write(i * 0.01, rng.integers(0, 256, SENSORS, dtype=np.uint8))
            if i == 1499:
                writer.flush()
    data = bytearray(path.read_bytes())
    at = data.rindex(b"\x00\x00\xff\xff", 0, len(data) - 1000) + 4
    assert at > 40_000
    data[at] = 0x07
    path.write_bytes(bytes(data))
    return path, at


def test_damaged_gzip_names_the_byte_where_the_damage_is(tmp_path, rng):
    path, at = damaged_gzip(tmp_path, rng)
    error = read_error(path)
    assert error.reason.startswith(f"corrupt gzip data at byte {at} of the file")
    assert "invalid block type" in error.reason
    with pytest.warns(LogTruncatedWarning, match=f"corrupt gzip data at byte {at} "):
        log = read_log(path, on_error="skip")
    # Everything before the damage is kept, up to its last byte.
    assert len(log) == 1500 and log.truncated and log.skipped == 0
    np.testing.assert_array_equal(log.times, np.arange(1500) * 0.01)


def test_damage_found_only_by_the_checksum_is_reported_over_the_lines_it_spoilt(tmp_path, rng):
    path = tmp_path / "spoilt.hslog.gz"
    with LogWriter(path, sensors=SENSORS) as writer:
        for i in range(50):
            writer.write(i * 0.01, rng.integers(0, 256, SENSORS, dtype=np.uint8))
    good = path.read_bytes()
    text = gzip.decompress(good)
    # Recompress with one sample's time spoilt, then put the original checksum back: only the
    # trailer can tell, after the spoilt line has been read.
    spoilt = text.replace(b"\n0.2 ", b"\n0.x ", 1)
    data = bytearray(gzip.compress(spoilt, mtime=0))
    data[-8:] = good[-8:]
    path.write_bytes(bytes(data))
    error = read_error(path)
    found = int(error.reason.split("at byte ")[1].split()[0])
    assert len(data) - 8 <= found < len(data) - 4      # in the CRC32, the first trailer field
    assert "incorrect data check" in error.reason
    assert "line 22 before it is malformed: time: expected a number, got '0.x'" in error.reason
    data[-8:] = gzip.compress(spoilt)[-8:]      # a consistent file: just the bad line
    path.write_bytes(bytes(data))
    assert read_error(path).line == 22


def test_gzip_members_and_padding_still_read(tmp_path):
    path = tmp_path / "members.hslog.gz"
    text = (header_line() + "\n" + "\n".join(glove_lines(5)) + "\n").encode()
    cut = text.index(b"\n", len(text) // 2) + 1
    path.write_bytes(gzip.compress(text[:cut]) + gzip.compress(text[cut:]) + b"\0" * 100)
    assert len(read_log(path)) == 5


# --- CSV import -----------------------------------------------------------------------------------


def test_csv_bytes_that_are_not_utf8_name_the_line_and_column(tmp_path):
    path = tmp_path / "latin1.csv"
    path.write_bytes(b"t,a,note\n0.0,1,ok\n0.1,2,caf\xe9\n0.2,\xff3,x\n")
    with pytest.raises(LogFormatError, match=r"line 4: column 'a': not UTF-8 text"):
        import_csv(path, {"time": "t", "sensors": ["a"]})
    # Bytes in a column the import does not use are no concern of it.
    path.write_bytes(b"t,a,note\n0.0,1,ok\n0.1,2,caf\xe9\n")
    log = import_csv(path, {"time": "t", "sensors": ["a"]})
    np.testing.assert_array_equal(log.raw[:, 0], [1, 2])
    # A header name that is not UTF-8 is shown printably when a column is missing.
    path.write_bytes(b"t,\xe9\n0.0,1\n")
    with pytest.raises(LogFormatError, match="columns not in the header: 'a'") as info:
        import_csv(path, {"time": "t", "sensors": ["a"]})
    str(info.value).encode("utf-8")     # no lone surrogates in the message


def test_csv_cells_are_not_copied_to_check_their_text(tmp_path, monkeypatch):
    # Issue 20: a text built for every cell of every row (the UTF-8 check's copy) is work thrown
    # away on valid rows; only the header's names and a cell that is not ASCII need it.
    from handsculpt.logs.importers import csv_table

    made = []
    displayable = csv_table._displayable
    monkeypatch.setattr(csv_table, "_displayable", lambda text: made.append(text) or
                        displayable(text))
    path = tmp_path / "poses.csv"
    path.write_text("t,a,px,py,pz\n" + "".join(f"{k / 100},{k},1,2,3\n" for k in range(50)))
    log = import_csv(path, {"time": "t", "sensors": ["a"], "position": ["px", "py", "pz"]})
    assert len(log) == 50 and made == ["t", "a", "px", "py", "pz"]
    made.clear()
    path.write_bytes(b"t,a\n0.0,1\n0.1,2\n\xff0.2,3\n")
    with pytest.raises(LogFormatError, match=r"line 4: column 't': not UTF-8 text"):
        import_csv(path, {"time": "t", "sensors": ["a"]})


def test_csv_field_past_the_limits(tmp_path):
    path = tmp_path / "field.csv"
    # Past the csv module's field limit (131072) but within the line limit.
    path.write_text("t,a\n0.0,1\n0.1," + "7" * 200_000 + "\n")
    with pytest.raises(LogFormatError, match=r"line 3: not valid CSV: field larger than"):
        import_csv(path, {"time": "t", "sensors": ["a"]})
    # A 200 MB field: refused at the line limit, without reading the line whole.
    with path.open("w") as handle:
        handle.write("t,a\n0.0,1\n0.1,")
        block = "7" * (1 << 20)
        for _ in range(200):
            handle.write(block)
        handle.write("\n")

    def read():
        with pytest.raises(LogFormatError, match=f"line 3: longer than {MAX_LINE_BYTES}"):
            import_csv(path, {"time": "t", "sensors": ["a"]})

    assert peak_bytes(read) < 32 << 20


@pytest.mark.parametrize("field, value, expected", [
    ("time_scale", math.nan, "columns.time_scale: expected a finite number > 0"),
    ("time_scale", math.inf, "columns.time_scale: expected a finite number > 0"),
    ("time_scale", 0.0, "columns.time_scale: expected a finite number > 0"),
    ("time_scale", -0.001, "columns.time_scale: expected a finite number > 0"),
    ("time_scale", "ms", "columns.time_scale: expected a finite number > 0"),
    ("position_scale", math.nan, "columns.position_scale: expected a finite number != 0"),
    ("position_scale", 0.0, "columns.position_scale: expected a finite number != 0"),
    ("sensor_scale", math.nan, "columns.sensor_scale: expected finite non-zero numbers"),
    ("sensor_scale", [1.0, 0.0], "columns.sensor_scale: expected finite non-zero numbers"),
    ("sensor_offset", [0.0, -math.inf], "columns.sensor_offset: expected finite numbers"),
    ("sensor_offset", "x", "columns.sensor_offset: expected one number or 2"),
])
def test_csv_scales_must_be_finite_and_non_zero(tmp_path, field, value, expected):
    path = tmp_path / "scale.csv"
    path.write_text("t,a,b,x,y,z\n0.0,1,2,0,0,0\n")
    columns = {"time": "t", "sensors": ["a", "b"], "position": ["x", "y", "z"], field: value}
    with pytest.raises(ValueError, match=expected):
        import_csv(path, columns)


def test_csv_values_beyond_the_limits_name_line_and_column(tmp_path):
    path = tmp_path / "big.csv"
    columns = CsvColumns(time="t", sensors=["a"], quaternion=["qw", "qx", "qy", "qz"],
                         position=["x", "y", "z"], position_scale=1000.0)
    path.write_text("t,a,qw,qx,qy,qz,x,y,z\n0.0,1,1,0,0,0,1,2,3\n1e300,1,1,0,0,0,1,2,3\n")
    with pytest.raises(LogFormatError, match=r"line 3: column 't': 1e300 .* beyond ±1e\+10"):
        import_csv(path, columns)
    path.write_text("t,a,qw,qx,qy,qz,x,y,z\n0.0,1,1e200,1e200,0,0,1,2,3\n")
    with pytest.raises(LogFormatError, match=r"line 2: column 'qw': 1e200 .* beyond"):
        import_csv(path, columns)
    # 1e10 is within the limit, but not once the position scale multiplies it.
    path.write_text("t,a,qw,qx,qy,qz,x,y,z\n0.0,1,1,0,0,0,1,1e10,3\n")
    with pytest.raises(LogFormatError, match=r"line 2: column 'y': 1e10 \(x 1000.0\) is beyond"):
        import_csv(path, columns)
    # A sensor value that overflows when scaled is clipped like any too large, with the warning.
    path.write_text("t,a\n0.0,1e308\n")
    with pytest.warns(LogWarning, match="clipped"):
        log = import_csv(path, {"time": "t", "sensors": ["a"], "sensor_scale": 10.0})
    assert log.raw[0, 0] == 255


def test_csv_delimiter_is_checked(tmp_path):
    path = tmp_path / "d.csv"
    path.write_text("0.0,1\n")
    for bad in ("", ";;", "\n", 5):
        with pytest.raises(ValueError, match="delimiter: expected one character"):
            import_csv(path, {"time": 0, "sensors": [1]}, delimiter=bad)


# --- OSC ------------------------------------------------------------------------------------------


@pytest.fixture
def hand():
    source = OscHand(port=0)
    source.start()
    assert source.wait_listening(ARRIVAL), source.stats.last_error
    yield source
    source.stop()


def bundle(*elements: bytes, sizes: list[int] | None = None) -> bytes:
    """An OSC bundle of raw elements; `sizes` overrides the element sizes written."""
    out = b"#bundle\x00" + b"\x00" * 7 + b"\x01"
    for k, element in enumerate(elements):
        size = len(element) if sizes is None else sizes[k]
        out += struct.pack(">i", size) + element
    return out


def send_then_good(hand: OscHand, *dgrams: bytes) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for dgram in dgrams:
            raw.sendto(dgram, ("127.0.0.1", hand.port))
        raw.sendto(good_joints(), ("127.0.0.1", hand.port))
        deadline = time.monotonic() + ARRIVAL
        while hand.stats.samples < 1 and time.monotonic() < deadline:
            time.sleep(0.002)
    assert hand.stats.samples == 1


def osc_padded(text: bytes) -> bytes:
    return text + b"\0" * (4 - len(text) % 4)


def with_a_char_argument() -> bytes:
    """grid5x5 joints after an OSC char argument ('c', 4 bytes), a type python-osc skips without
    reading its bytes, so that it would read every joint one slot early."""
    return (osc_padded(b"/handsculpt/joints/grid5x5") + osc_padded(b",c" + b"f" * 75)
            + b"\0\0\0A" + struct.pack(">75f", *range(75)))


HOSTILE_OSC = {
    "unknown type tag": (with_a_char_argument(), "unsupported OSC type tag 'c'"),
    "negative size": (bundle(good_joints(), sizes=[-8]), "size -8"),
    "size -4": (bundle(good_joints(), sizes=[-4]), "size -4"),
    "size not a multiple of 4": (bundle(good_joints(), sizes=[len(good_joints()) - 2]),
                                 "not a multiple of 4"),
    "size past the end": (bundle(good_joints(), sizes=[len(good_joints()) + 4]), "bytes left"),
    "nested too deep": (bundle(bundle(bundle(bundle(bundle(bundle(bundle(bundle(bundle(
        good_joints()))))))))), "nested more than"),
    "element neither": (bundle(b"\x00\x00\x00\x00"), "neither a message nor a bundle"),
    "joint of 1e308": (osc_message("/handsculpt/joints/grid5x5", *([1.0] * 74), 1e308,
                                   types="d" * 75), "argument 74 is 1e+308, beyond"),
    "wrist quaternion 1e200": (osc_message("/handsculpt/wrist", 0.0, 0.0, 0.0, 1e200, 1e200,
                                           0.0, 0.0, types="d" * 7), "argument 3 is 1e+200"),
    "wrist position 1e300": (osc_message("/handsculpt/wrist", 1e300, 0.0, 0.0, 1.0, 0.0, 0.0,
                                         0.0, types="d" * 7), "argument 0 is 1e+300"),
}


@pytest.mark.parametrize("name", HOSTILE_OSC)
def test_hostile_osc_datagrams_are_counted(hand, name):
    dgram, reason = HOSTILE_OSC[name]
    send_then_good(hand, dgram)
    assert hand.stats.corrupt_frames == 1, hand.stats.last_error
    assert reason in hand.stats.last_error
    assert hand.wrist.latest() is None


def test_scale_that_pushes_coordinates_past_the_limit_is_counted():
    hand = OscHand(port=0, scale=1000.0).start()
    try:
        assert hand.wait_listening(ARRIVAL)
        values = [1.0] * 63
        values[10] = 2e9                     # 2e12 after scaling
        send_then_good(hand, osc_message("/handsculpt/joints", "mediapipe21", *values,
                                         types="s" + "d" * 63))
        assert hand.stats.corrupt_frames == 1
        assert "argument 10 is 2000000000.0 (x 1000.0), beyond" in hand.stats.last_error
    finally:
        hand.stop()


def test_good_elements_of_a_bundle_with_one_bad_element_still_arrive(hand):
    wrist = osc_message("/handsculpt/wrist", 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 2.0)
    send_then_good(hand, bundle(wrist, b"\x00" * 8))
    assert hand.stats.corrupt_frames == 1
    latest = hand.wrist.latest()
    assert latest is not None
    np.testing.assert_array_equal(latest.orientation, [0.0, 0.0, 0.0, 1.0])


# --- random mutation: only the documented exception types escape --------------------------------


TOKENS = [b"1e308", b"-1e308", b"nan", b"inf", b"1e200", b"-", b"9" * 50, b"0x1p3", b"\xff",
          b"\xc3", b"\r", b"\n", b"\x00", b" ", b",", b'"', b"{", b"[" * 50, b"}", b"#",
          b'"sensors": 99999999999', b'"kind": "joints"', b"\x1f\x8b"]


def mutate(data: bytes, rng: np.random.Generator) -> bytes:
    """One to three random edits: flip, overwrite, insert a token or random bytes, delete,
    duplicate a span, or cut the end."""
    out = bytearray(data)
    for _ in range(int(rng.integers(1, 4))):
        at = int(rng.integers(0, len(out) + 1))
        op = int(rng.integers(0, 7))
        if op == 0 and out:
            at = min(at, len(out) - 1)
            out[at] ^= 1 << int(rng.integers(0, 8))
        elif op == 1:
            token = TOKENS[int(rng.integers(0, len(TOKENS)))]
            out[at:at] = token
        elif op == 2:
            out[at:at] = rng.integers(0, 256, int(rng.integers(1, 9)), dtype=np.uint8).tobytes()
        elif op == 3:
            del out[at:at + int(rng.integers(1, 17))]
        elif op == 4:
            span = bytes(out[at:at + int(rng.integers(1, 33))])
            out[at:at] = span
        elif op == 5:
            del out[at:]
        elif out:
            at = min(at, len(out) - 1)
            out[at] = int(rng.integers(0, 256))
    return bytes(out)


def seed_log(path: Path, kind: str) -> bytes:
    rng = np.random.default_rng(7)
    if kind == "glove":
        with LogWriter(path, sensors=4, rate_hz=100.0) as writer:
            for i in range(6):
                pose = ([1.0, -2.0, 3.5], [0.5, 0.5, 0.5, 0.5]) if i % 2 else (None, None)
                writer.write(i * 0.01, rng.integers(0, 256, 4, dtype=np.uint8), *pose)
    else:
        with LogWriter(path, kind="joints", joints=3) as writer:
            for i in range(6):
                writer.write_joints(i * 0.01, rng.normal(size=(3, 3)),
                                    [1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0])
    return path.read_bytes()


def check_log(log) -> None:
    """What any log read_log accepts must hold: times and values inside the limits."""
    assert np.all(np.abs(log.times) <= MAX_TIME) and np.all(np.diff(log.times) >= 0)
    for values in (log.joints, log.position, log.orientation):
        if values is not None:
            finite = values[~np.isnan(values)]
            assert np.all(np.abs(finite) <= MAX_COORDINATE)
    if log.raw is not None:
        assert log.raw.shape == (len(log), log.sensors)


@pytest.mark.parametrize("name", ["glove.hslog", "glove.hslog.gz", "joints.hslog",
                                  "joints.hslog.gz"])
def test_mutated_logs_raise_only_documented_errors(tmp_path, name):
    seed = seed_log(tmp_path / name, name.split(".")[0])
    rng = np.random.default_rng(20261215)
    path = tmp_path / ("m-" + name)
    outcomes = {"read": 0, "refused": 0}
    for _ in range(250):
        path.write_bytes(mutate(seed, rng))
        for mode in ("raise", "skip"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", LogWarning)
                try:
                    log = read_log(path, on_error=mode)
                except LogFormatError:
                    outcomes["refused"] += 1
                    continue
            outcomes["read"] += 1
            check_log(log)
            if len(log):
                Replay(log).at(log.times[0])
    # Both outcomes occur, so the mutations reach past the header and the checks ran.
    assert outcomes["read"] > 50 and outcomes["refused"] > 50, outcomes


def test_mutated_csv_files_raise_only_documented_errors(tmp_path):
    lines = ["time_ms,s0,s1,qw,qx,qy,qz,px,py,pz"]
    for i in range(6):
        lines.append(f"{10 * i},{0.1 * i!r},{0.5},0.5,0.5,0.5,0.5,{i},{-i},1.5")
    seed = ("\n".join(lines) + "\n").encode()
    columns = CsvColumns(time="time_ms", time_scale=0.001, sensors=["s0", "s1"],
                         sensor_scale=255.0, quaternion=["qw", "qx", "qy", "qz"],
                         position=["px", "py", "pz"], position_scale=10.0)
    rng = np.random.default_rng(5)
    path = tmp_path / "m.csv"
    outcomes = {"read": 0, "refused": 0}
    for _ in range(800):
        path.write_bytes(mutate(seed, rng))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LogWarning)
            try:
                log = import_csv(path, columns)
            except LogFormatError:
                outcomes["refused"] += 1
                continue
        outcomes["read"] += 1
        check_log(log)
        if log.orientation is not None:
            norms = np.linalg.norm(log.orientation[log.has_pose], axis=1)
            np.testing.assert_allclose(norms, 1.0, rtol=1e-12)
    assert outcomes["read"] > 20 and outcomes["refused"] > 100, outcomes


def test_mutated_osc_datagrams_never_raise():
    values = [float(v) for v in np.linspace(-100.0, 100.0, 63)]
    seeds = [
        osc_message("/handsculpt/joints", "mediapipe21", *values),
        osc_message("/handsculpt/joints/mediapipe21", *values, types="d" * 63),
        osc_message("/handsculpt/wrist", 1.0, 2.0, 3.0, 0.5, 0.5, 0.5, 0.5),
    ]
    builder = osc_bundle_builder.OscBundleBuilder(osc_bundle_builder.IMMEDIATELY)
    builder.add_content(osc_message_builder.OscMessageBuilder("/handsculpt/joints/grid5x5")
                        .build())
    seeds.append(bundle(seeds[0], seeds[2]))
    seeds.append(builder.build().dgram)
    hand = OscHand(port=0)      # never started: the decoder alone, fed directly
    rng = np.random.default_rng(99)
    samples = 0
    for k in range(3000):
        dgram = mutate(seeds[k % len(seeds)], rng)
        for sample in hand._parse_datagram(dgram, now=float(k)):
            samples += 1
            assert sample.joints.shape == (LAYOUT_JOINTS[sample.layout], 3)
            assert np.all(np.abs(sample.joints) <= MAX_COORDINATE)
    for tracker in hand.wrist.drain():
        assert np.all(np.abs(tracker.position) <= MAX_COORDINATE)
        np.testing.assert_allclose(np.linalg.norm(tracker.orientation), 1.0, rtol=1e-12)
    stats = hand.stats
    assert samples > 50 and stats.corrupt_frames > 1000, (samples, stats.corrupt_frames)


# --- header fields that later steps use -----------------------------------------------------------


@pytest.mark.parametrize("field, value", [("units", ["cm"]), ("layout", 5),
                                          ("calibration", [1, 2]), ("hand_model", "big")])
def test_header_fields_of_the_wrong_type_are_refused_on_reading(tmp_path, field, value):
    path = write_log_text(tmp_path / "h.hslog", glove_lines(2), header_line(**{field: value}))
    error = read_error(path)
    assert error.line == 1 and error.reason.startswith(f"header: {field}: expected")


@pytest.mark.parametrize("field, value, words", [
    ("hand_model", {"size": "large"}, "hand_model"),
    ("hand_model", {"wrist": 1}, "unknown fields"),
    ("hand_model", {"mount_orientation": [1e200, 0, 0, "x"]}, "hand_model"),
    ("calibration", {"gain": [1.0] * 22}, "missing field"),
    ("calibration", {"gain": [1.0] * 22, "offset": [0.0] * 22, "tables": {"0": [1]}},
     "calibration"),
    ("calibration", {"gain": [1.0] * 22, "offset": [0.0] * 22,
                     "tables": {"x": [[0, 1], [0, 1]]}}, "calibration"),
])
def test_a_header_hand_model_or_calibration_that_does_not_build_names_the_field(tmp_path, field,
                                                                                value, words):
    path = write_log_text(tmp_path / "h.hslog", glove_lines(2), header_line(**{field: value}))
    replay = Replay(path)
    with pytest.raises(LogFormatError, match=f"header: {field}: ") as info:
        replay.hand()
    assert str(path) in str(info.value) and words in str(info.value)
