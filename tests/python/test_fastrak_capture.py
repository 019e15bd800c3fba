"""FASTRAK capture files (logs.importers.fastrak_capture.import_fastrak): saved serial streams made by the
emulator's record encoder and by hand from the protocol facts, decoded against the values that
went onto the wire; output-list detection, the errors that list what a record length fits, and
the live driver decoding the same bytes as a cross-check."""

from __future__ import annotations

import math
import os
import re
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import serial
from handsculpt import rotations as rot
from handsculpt.emulate.fastrak import FastrakEmulator, encode_record, error_record
from handsculpt.devices.fastrak import Fastrak
from handsculpt.devices.fastrak_records import RecordLayout
from handsculpt.logs import LogFormatError, LogTruncatedWarning, LogWarning
from handsculpt.logs.importers.fastrak_capture import import_fastrak, parse_items

C45 = math.sqrt(0.5)
# The example record of the project's device notes (shared/reference/devices.md, "cm, list 2
# then 11"), as the notes print it.
DEVICES_MD_EXAMPLE = "01   -24.74  14.23  16.78   0.5225-0.7601-0.2656 0.2805"
LISTS = [(2, 11, 1), (2, 4, 1), (2, 4, 11, 1), (2, 0, 11, 1), (0, 2, 4, 0, 1), (11, 2, 1)]


def pose(k: int, station: int):
    """A pose that changes every record: position cm, Euler degrees, and their quaternion."""
    position = (10.0 * station + 0.37 * k, -5.0 - 0.11 * k, 20.0 + 3.0 * math.sin(k / 7))
    angles = (-170.0 + 3.3 * k % 340.0, 80.0 * math.sin(k / 5), 45.0 * math.cos(k / 3))
    return position, angles, rot.euler_zyx_to_quaternion(*angles)


def capture(items, binary, stations=(1,), records=40, cut=0):
    """(bytes, {station: [wire values, ...]}): `records` cycles of every station, the first `cut`
    bytes removed (a capture that starts mid-record; the cut record is not expected)."""
    data, sent = bytearray(), {s: [] for s in stations}
    for k in range(records):
        for station in stations:
            record, wire = encode_record(station, items, *pose(k, station), binary=binary)
            if len(data) >= cut:
                sent[station].append(wire)
            data += record
    return bytes(data[cut:]), sent


def write(tmp_path, data: bytes, name="capture.raw") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def expected_quaternions(wires):
    if wires[0]["quaternion"] is not None:
        return rot.normalize(np.array([w["quaternion"] for w in wires]))
    return rot.euler_zyx_to_quaternion(*np.array([w["angles"] for w in wires]).T)


def assert_matches(log, wires):
    np.testing.assert_array_equal(log.position, [w["position"] for w in wires])
    np.testing.assert_allclose(log.orientation, expected_quaternions(wires), atol=1e-12)
    assert log.has_pose.all() and len(log) == len(wires)


# --- detection, with known answers --------------------------------------------------------------

@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
@pytest.mark.parametrize("items", LISTS, ids=lambda items: ",".join(map(str, items)))
@pytest.mark.parametrize("stations", [(1,), (1, 3)], ids=["1 station", "2 stations"])
def test_detects_the_output_list_and_decodes_the_wire_values(tmp_path, items, binary, stations):
    data, sent = capture(items, binary, stations, cut=5)   # starts inside the first record
    logs = import_fastrak(write(tmp_path, data))
    assert [log.header["station"] for log in logs] == list(stations)
    for log in logs:
        header = log.header
        assert header["output_list"] == list(items) and header["binary"] == binary
        assert header["output_list_source"] == "detected"
        assert header["kind"] == "tracker" and header["clock"] == "assumed"
        assert header["source"] == {"format": "fastrak", "file": "capture.raw"}
        first = len(encode_record(1, items, *pose(0, 1), binary=binary)[0])
        assert header["capture"]["leading_bytes"] == first - 5 and log.skipped == 0
        assert_matches(log, sent[header["station"]])
        # 120 Hz shared by the active stations: 1 station 120 Hz, 2 stations 60 Hz each.
        assert header["rate_hz"] == 120.0 / len(stations)
        np.testing.assert_allclose(np.diff(log.times), 1.0 / header["rate_hz"])


def test_the_example_record_of_devices_md_decodes(tmp_path):
    # `01   -24.74  14.23  16.78   0.5225-0.7601-0.2656 0.2805`: 55 characters and CR LF, which
    # is the list 2, 11 with a space before the position and two before the quaternion.
    (log,) = import_fastrak(write(tmp_path, (DEVICES_MD_EXAMPLE + "\r\n").encode() * 4))
    assert log.header["output_list"] == [0, 2, 0, 0, 11, 1] and log.header["record_bytes"] == 57
    np.testing.assert_array_equal(log.position[0], [-24.74, 14.23, 16.78])
    np.testing.assert_allclose(log.orientation[0],
                               rot.normalize(np.array([0.5225, -0.7601, -0.2656, 0.2805])))


@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
@pytest.mark.parametrize("angles, expected", [((90, 0, 0), (C45, 0, 0, C45)),
                                              ((0, 90, 0), (C45, 0, C45, 0)),
                                              ((0, 0, 90), (C45, C45, 0, 0)),
                                              ((180, 0, 0), (0, 0, 0, 1))])
def test_a_known_rotation_decodes_to_the_known_quaternion(tmp_path, binary, angles, expected):
    # Hand-packed from the protocol facts: header `01 `, then position and Euler angles (list
    # 2,4,1) or position and quaternion (list 2,11,1), as fixed-width text or float32.
    if binary:
        euler = b"01 " + np.array([1, 2, 3, *angles], "<f4").tobytes() + b"\r\n"
        quat = b"02 " + np.array([1, 2, 3, *expected], "<f4").tobytes() + b"\r\n"
    else:
        euler = b"01 " + "".join(f"{v:7.2f}" for v in (1, 2, 3, *angles)).encode() + b"\r\n"
        quat = b"02 " + "".join(f"{v:7.2f}" for v in (1, 2, 3)).encode() + "".join(
            f"{v:7.4f}" for v in expected).encode() + b"\r\n"
    one, two = import_fastrak(write(tmp_path, (euler + quat) * 3))
    assert one.header["output_list"][1] == 4 and two.header["output_list"][1] == 11
    for log in (one, two):
        np.testing.assert_array_equal(log.position, [[1, 2, 3]] * 3)
        tolerance = 1e-7 if binary or log is one else 1e-4   # 4 decimals on the wire
        for q in log.orientation:
            assert min(np.abs(q - expected).max(), np.abs(q + expected).max()) <= tolerance
        np.testing.assert_allclose(np.linalg.norm(log.orientation, axis=1), 1.0, atol=1e-12)


def test_stations_with_their_own_output_lists(tmp_path):
    # The device keeps an output list per station: each station's is detected on its own.
    data, wires = bytearray(), {1: [], 2: []}
    for k in range(12):
        for station, items in ((1, (2, 4, 1)), (2, (2, 0, 11, 1))):
            record, wire = encode_record(station, items, *pose(k, station), binary=False)
            data += record
            wires[station].append(wire)
    one, two = import_fastrak(write(tmp_path, bytes(data)))
    assert one.header["output_list"] == [2, 4, 1] and two.header["output_list"] == [2, 0, 11, 1]
    assert_matches(one, wires[1])
    assert_matches(two, wires[2])


def test_a_few_stray_headers_of_a_station_that_does_not_decode_are_ignored(tmp_path):
    data, sent = capture((2, 11, 1), True, records=20)
    noise = b"03 " + bytes(range(100, 140)) + b"\r\n"       # looks like station 3, is not
    (log,) = import_fastrak(write(tmp_path, data[:330] + noise + data[330:]))
    assert log.header["capture"]["ignored_stations"] == [3]
    assert_matches(log, sent[1])


@pytest.mark.parametrize("angles", [(180, 0, 0), (0, 0, 180), (90, 0, 0)])
def test_float_residues_of_a_half_turn_do_not_hide_the_list(tmp_path, angles):
    # cos(90 deg) is 6.1e-17 in float64 and goes out as that float32: tiny, yet real.
    quaternion = rot.euler_zyx_to_quaternion(*angles)
    data = b"".join(encode_record(1, (2, 11, 1), (1, 2, 3), None, quaternion, binary=True)[0]
                    for _ in range(10))
    (log,) = import_fastrak(write(tmp_path, data))
    assert log.header["output_list"] == [2, 11, 1] and log.header["binary"]
    np.testing.assert_allclose(log.orientation, [quaternion] * 10, atol=1e-7)


@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_status_and_error_records_inside_are_listed_and_skipped(tmp_path, binary):
    data, sent = capture((2, 11, 1), binary, (1, 2), records=20)
    record = len(encode_record(1, (2, 11, 1), *pose(0, 1), binary=binary)[0])
    middle = 10 * 2 * record
    status, error = b"21O  2 11  1\r\n", error_record(-5)
    data = data[:middle] + status + error + data[middle:]
    with pytest.warns(LogWarning, match=rf"byte offset {middle + len(status)}: .*EC -5"):
        one, two = import_fastrak(write(tmp_path, data))
    assert one.header["capture"]["status_records"] == [
        {"offset": middle, "text": "21O  2 11  1"},
        {"offset": middle + len(status), "text": "2 E*ERROR* EC -5"}]
    assert one.header["capture"]["status_count"] == 2
    assert_matches(one, sent[1])
    assert_matches(two, sent[2])
    assert one.skipped == two.skipped == 0
    np.testing.assert_allclose(np.diff(one.times), 1 / 60.0)   # status records take no slot


@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_a_damaged_record_is_skipped_and_keeps_its_slot(tmp_path, binary):
    data, sent = capture((2, 4, 1), binary, records=30)
    size = len(data) // 30
    damaged = bytearray(data)
    damaged[5 * size + 4] = ord("x") if not binary else 0xFF   # inside the first value
    damaged[5 * size + 6] = 0xFF
    del damaged[9 * size + 7]                                   # record 9 a byte short
    (log,) = import_fastrak(write(tmp_path, bytes(damaged)))
    kept = [w for k, w in enumerate(sent[1]) if k not in (5, 9)]
    assert_matches(log, kept)
    assert log.skipped == 2
    assert [s["offset"] for s in log.header["skipped_records"]] == [5 * size, 9 * size]
    assert log.header["skipped_records"][1]["reason"] == f"{size - 1} bytes, not {size}"
    expected_times = np.array([k for k in range(30) if k not in (5, 9)]) / 120.0
    np.testing.assert_allclose(log.times, expected_times)


@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_records_merged_by_a_lost_crlf_do_not_hide_the_record_length(tmp_path, binary):
    """A CR LF lost on the line (the first record's and a later one's) merges two records into
    one of 2 x size - 2 bytes, and the first record starts such a merge: the record length is
    still the most common one, the merged records are skipped and keep their two slots."""
    data, sent = capture((2, 4, 1), binary, records=30)
    size = len(data) // 30
    assert data[size - 2:size] == b"\r\n"
    merged = bytearray(data)
    del merged[13 * size - 2:13 * size]                         # records 12 and 13 merge
    del merged[size - 2:size]                                   # records 0 and 1 merge
    (log,) = import_fastrak(write(tmp_path, bytes(merged)))
    assert log.header["record_bytes"] == size
    assert log.header["output_list"] == [2, 4, 1] and log.header["binary"] is binary
    lost = (0, 1, 12, 13)
    assert_matches(log, [w for k, w in enumerate(sent[1]) if k not in lost])
    assert log.skipped == 2
    assert [s["offset"] for s in log.header["skipped_records"]] == [0, 12 * size - 2]
    assert {s["reason"] for s in log.header["skipped_records"]} == {
        f"{2 * size - 2} bytes, not {size}"}
    expected_times = np.array([k for k in range(30) if k not in lost]) / 120.0
    np.testing.assert_allclose(log.times, expected_times)


def test_a_truncated_last_record_is_dropped_with_a_warning(tmp_path):
    data, sent = capture((2, 11, 1), False, records=10)
    with pytest.warns(LogTruncatedWarning, match=r"ends inside a record \(byte offset 486, 20"):
        (log,) = import_fastrak(write(tmp_path, data[:-34]))
    assert_matches(log, sent[1][:9])
    assert log.truncated


def test_an_ascii_field_that_touches_its_neighbour_is_cut_by_width(tmp_path):
    record = b"01  -24.74  14.23  16.78 0.5225-0.7601-0.2656 0.2805\r\n"
    (log,) = import_fastrak(write(tmp_path, record * 2))
    np.testing.assert_array_equal(log.position, [[-24.74, 14.23, 16.78]] * 2)
    assert log.header["output_list"] == [2, 11, 1]


# --- what the user gives ------------------------------------------------------------------------

def test_given_items_and_format_skip_detection(tmp_path):
    # Positions that are also valid angles: detection cannot tell 2,4 from 4,2; the user can.
    data = b"".join(encode_record(1, (4, 2, 1), (1, 2, 3), (10, 20, 30), None, binary=True)[0]
                    for _ in range(4))
    (detected,) = import_fastrak(write(tmp_path, data))
    assert detected.header["output_list"] == [2, 4, 1]
    assert detected.header["output_list_alternatives"] == ["[4,2,1] binary"]
    (given,) = import_fastrak(write(tmp_path, data), items="4,2,1", binary=True, rate_hz=50,
                              units="in", hand="left")
    header = given.header
    assert header["output_list"] == [4, 2, 1] and header["output_list_source"] == "given"
    np.testing.assert_array_equal(given.position, [[1, 2, 3]] * 4)
    np.testing.assert_allclose(given.orientation[0], rot.euler_zyx_to_quaternion(10, 20, 30),
                               atol=1e-7)
    assert header["units"] == "in" and header["units_source"] == "given"
    assert header["rate_hz"] == 50 and np.allclose(np.diff(given.times), 0.02)
    assert header["hand_model"] == {"handedness": "left"}
    assert header["handedness_source"] == "declared"
    assert header["take"] == 1 and header["takes"] == 1
    assert detected.header["hand_model"] == {"handedness": "right"}
    assert detected.header["handedness_source"] == "default"
    assert detected.header["units"] == "cm" and detected.header["units_source"] == "default"


def test_given_items_of_another_length_name_the_record_offset(tmp_path):
    data, _ = capture((2, 4, 11, 1), False, records=5, cut=10)
    with pytest.raises(LogFormatError, match=r"station 1: records are 75 bytes \(the first at "
                       r"byte offset 65\), the output list gives 54 \(\[2,11,1\] ascii\)"):
        import_fastrak(write(tmp_path, data), items=(2, 11, 1), binary=False)
    with pytest.raises(LogFormatError, match=r"no record decodes as \[0,2,4,1\] ascii"
                       r" \(byte offset 0: bad position field at byte 4\)"):
        import_fastrak(write(tmp_path, capture((2, 4, 0, 1), False, records=3)[0]),
                       items=(0, 2, 4, 1))


# --- what nothing fits --------------------------------------------------------------------------

def test_a_record_length_nothing_fits_lists_what_would(tmp_path):
    record = b"01 " + b"   1.00" * 7 + b"123456\r\n"            # 60 bytes
    with pytest.raises(LogFormatError) as caught:
        import_fastrak(write(tmp_path, record * 5))
    assert caught.value.reason == (
        "station 1: records are 60 bytes (5 of them, the first at byte offset 0): fits no output "
        "list of items 2, 4, 11 with up to 4 spaces (ascii lists are 47, 54 or 75 bytes and "
        "binary ones 29, 33 or 45, each plus one per space); give the output list (items) and "
        "format if known")
    assert caught.value.path == str(tmp_path / "capture.raw") and caught.value.line is None


def test_a_length_that_fits_but_does_not_decode_lists_the_fits(tmp_path):
    record = b"01 " + b"   1.00" * 6 + b"xyxy\r\n"              # 51 bytes
    with pytest.raises(LogFormatError, match=re.escape(
            "records are 51 bytes (3 of them, the first at byte offset 0): fits [2,4,1] ascii "
            "with 4 spaces (item 0); [4,2,1] ascii with 4 spaces (item 0); none of these decodes "
            "them (the best, [0,0,0,0,2,4,1] ascii, 0%)")):
        import_fastrak(write(tmp_path, record * 3))


@pytest.mark.parametrize("data, match", [
    (b"", "no FASTRAK record"),
    (b"hello\r\nworld\r\n", "no FASTRAK record"),
    (b"2 E*ERROR* EC -1\r\n", "no complete FASTRAK data record"),
])
def test_files_without_data_records_are_refused(tmp_path, data, match):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)
        with pytest.raises(LogFormatError, match=match):
            import_fastrak(write(tmp_path, data))


def test_bad_options_are_named(tmp_path):
    path = write(tmp_path, capture((2, 11, 1), False, records=2)[0])
    for options, match in [({"hand": "both"}, "hand"), ({"units": "mm"}, "units"),
                           ({"rate_hz": 0}, "rate_hz"), ({"rate_hz": float("nan")}, "rate_hz"),
                           ({"items": "2,x"}, "items"), ({"items": (2, 3, 1)}, r"items \[3\]"),
                           ({"items": (2, 11)}, "end with 1"), ({"binary": "yes"}, "binary")]:
        with pytest.raises(ValueError, match=match):
            import_fastrak(path, **options)
    assert parse_items(" 2, 11 ,1") == (2, 11, 1)


# --- the live driver agrees ---------------------------------------------------------------------

@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_the_capture_decodes_as_the_live_driver_decodes_the_same_bytes(tmp_path, binary):
    items = (0, 2, 4, 11, 1)
    data, _ = capture(items, binary, (1, 2), records=30, cut=3)
    logs = import_fastrak(write(tmp_path, data))
    tracker = Fastrak("/dev/null", stations=(1, 2), binary=binary, items=items)
    tracker._rx += data
    samples = tracker._parse_binary() if binary else tracker._parse_ascii()
    for log in logs:
        mine = [s for s in samples if s.station == log.header["station"]]
        np.testing.assert_array_equal(log.position, [s.position for s in mine])
        np.testing.assert_allclose(log.orientation, [s.orientation for s in mine], atol=1e-15)


# --- one record at a time and in arrays: the same rules ----------------------------------------

@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
@pytest.mark.parametrize("items", [(2, 11, 1), (0, 2, 4, 0, 11, 1)], ids=["2,11,1", "spaces"])
def test_the_driver_parse_and_the_array_decode_agree_on_damaged_records(items, binary):
    # The driver's per-record parse (regex, struct) and the capture's array decode are two
    # codings of one set of rules: every single-byte change past the header gets the same
    # verdict, the same reason and the same values from both.
    layout = RecordLayout(items, binary)
    good, _ = encode_record(2, items, (-24.74, 14.23, 999.99), (-180, 89.99, 12.5),
                            (0.5225, -0.7601, -0.2656, 0.2805), binary=binary)
    replacements = b" -+.09x\r\n\x00\xff\x7f\x80"
    records = [good] + [good[:k] + bytes([r]) + good[k + 1:] for k in range(3, len(good))
                        for r in replacements if r != good[k]]
    values, problems = layout.decode(np.frombuffer(b"".join(records), np.uint8)
                                     .reshape(len(records), -1))
    verdicts = set()
    for k, record in enumerate(records):
        try:
            parsed = layout.parse(record)
        except ValueError as error:
            assert problems[k] == str(error), record
        else:
            assert problems[k] == "", record
            for item, v in parsed.items():
                np.testing.assert_array_equal(values[item][k], v)
        verdicts.add(problems[k].split(" at byte")[0])
    assert "" in verdicts and len(verdicts) >= 4           # good ones, and several kinds of bad


# --- a capture saved from the emulator's serial port -------------------------------------------

@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals")
@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_a_capture_saved_from_the_serial_port_decodes_to_what_was_sent(tmp_path, binary):
    # What `cat /dev/ttyUSB0 > capture.raw` would save, started while records were flowing.
    poses = {s: (lambda t, s=s: ((5.0 * s + 3.0 * math.sin(9 * t), -2.0, 10.0 * t),
                                 (50.0 * math.sin(5 * t), 10.0 * s, 0.0))) for s in (1, 2)}
    with FastrakEmulator(stations=2, rate_hz=480, poses=poses) as emulator, \
            serial.serial_for_url(emulator.path, timeout=0.05) as port:
        port.write((b"f" if binary else b"F") + b"uO1,2,4,1\rO2,2,11,1\rC")
        time.sleep(0.1)
        port.reset_input_buffer()                     # the capture starts mid-stream
        data = bytearray()
        deadline = time.monotonic() + 0.4
        while time.monotonic() < deadline:
            data += port.read(4096)
        port.write(b"c")
        sent = list(emulator.sent)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogTruncatedWarning)     # it may stop mid-record
        one, two = import_fastrak(write(tmp_path, bytes(data)))
    assert one.header["output_list"] == [2, 4, 1] and two.header["output_list"] == [2, 11, 1]
    assert one.header["binary"] is binary and len(one) >= 20 and len(two) >= 20
    for log in (one, two):
        wire = {tuple(r.position): r for r in sent if r.station == log.header["station"]}
        matched = [wire[tuple(p)] for p in log.position]   # each decoded position was sent
        times = [r.time for r in matched]
        assert times == sorted(times)                       # in the order it was sent
        assert_matches(log, [{"position": r.position, "angles": r.angles,
                              "quaternion": r.quaternion} for r in matched])


def test_damaged_captures_give_logs_or_a_named_error_never_a_crash(tmp_path):
    # Seeded damage (changed, lost and added bytes, cut ends, noise) on captures of each list:
    # every result is a LogFormatError or logs with finite poses, unit quaternions, rising times.
    rng = np.random.default_rng(11)
    outcomes = set()
    for trial in range(100):
        items = LISTS[trial % len(LISTS)]
        data = bytearray(capture(items, bool(trial % 2), (1, 2), records=int(rng.integers(1, 12)),
                                 cut=int(rng.integers(0, 30)))[0])
        for _ in range(int(rng.integers(0, 8))):
            at = int(rng.integers(0, len(data) + 1))
            kind = rng.integers(0, 3)
            if kind == 0 and at < len(data):
                data[at] = int(rng.integers(0, 256))
            elif kind == 1 and at < len(data):
                del data[at]
            else:
                data[at:at] = rng.integers(0, 256, int(rng.integers(1, 20)), np.uint8).tobytes()
        path = write(tmp_path, bytes(data))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LogWarning)
            try:
                logs = import_fastrak(path)
            except LogFormatError as error:
                assert error.path == str(path)
                outcomes.add("error")
                continue
        for log in logs:
            assert np.isfinite(log.position).all() and np.isfinite(log.orientation).all()
            np.testing.assert_allclose(np.linalg.norm(log.orientation, axis=1), 1.0, atol=1e-9)
            assert np.all(np.diff(log.times) > 0)
        outcomes.add("logs")
    assert outcomes == {"error", "logs"}
