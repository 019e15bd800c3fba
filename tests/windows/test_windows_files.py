"""The log readers and importers on Windows: files written as Windows tools write them (CRLF line
ends, a UTF-8 byte order mark) at Windows paths (a drive letter, backslashes, a folder and a name
with spaces and non-ASCII letters), given as str with backslashes, as str with forward slashes
and as Path. Run by tests/python/test_windows.py under wine with the Windows CPython; elsewhere
the module is skipped (no drive letters)."""

from __future__ import annotations

import gzip
import json
import os
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

if sys.platform != "win32":
    pytest.skip("Windows paths (drive letters, backslashes): run under Windows or wine "
                "(tests/python/test_windows.py)", allow_module_level=True)

from handsculpt.__main__ import main as handsculpt_main  # noqa: E402
from handsculpt.logs import (  # noqa: E402
    CsvColumns,
    LogWriter,
    import_angles,
    import_csv,
    read_hands,
    read_log,
    write_hands,
)
from handsculpt.logs.importers.leap import import_leap  # noqa: E402
from handsculpt.logs.importers.lzstring import decompress_from_base64  # noqa: E402
from handsculpt.logs.importers.mediapipe import import_mediapipe  # noqa: E402
from handsculpt.logs.importers.webxr import import_webxr  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
RECORDINGS = ROOT / "tests" / "data" / "recordings"
BOM = b"\xef\xbb\xbf"
# A folder and a file name as a user's might be: spaces, accents, a dash that is not ASCII.
FOLDER = "Données de gant – séance 1"
DRIVE_PATH = re.compile(r"^[A-Za-z]:\\")


def windows_text(data: bytes) -> bytes:
    """data as Notepad saves it: CRLF line ends, a UTF-8 BOM."""
    assert b"\r" not in data
    return BOM + data.replace(b"\n", b"\r\n")


@pytest.fixture
def folder(tmp_path) -> Path:
    """A folder on a drive (C: under wine's prefix), its name with spaces and non-ASCII."""
    path = tmp_path / FOLDER
    path.mkdir()
    assert DRIVE_PATH.match(str(path)) and "\\" in str(path), str(path)
    return path


def spellings(path: Path) -> list:
    """One path three ways: str with backslashes, str with forward slashes, Path."""
    return [str(path), str(path).replace("\\", "/"), path]


def _same_samples(a, b) -> None:
    assert a.kind == b.kind
    np.testing.assert_array_equal(a.times, b.times)
    for name in ("raw", "joints", "angles", "position", "orientation", "has_pose"):
        x, y = getattr(a, name, None), getattr(b, name, None)
        if x is None or y is None:
            assert x is None and y is None, name
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)


def test_the_fixture_is_a_windows_path(folder):
    # What the tests below stand on: a drive letter, backslashes, the non-ASCII name kept.
    assert str(folder)[1:3] == ":\\" and folder.name == FOLDER
    assert os.path.isdir(str(folder).replace("\\", "/"))


@pytest.mark.parametrize("name", ["prise nº1.hslog", "prise nº1.hslog.gz"])
def test_a_log_saved_with_crlf_and_a_bom_reads_like_the_one_written(folder, name):
    written = folder / ("écrit " + name)
    with LogWriter(str(written), sensors=4, device="CyberGlove II", rate_hz=100.0) as writer:
        for i in range(5):
            pose = ([1.0 * i, 2.0, -3.5], [1.0, 0.0, 0.0, 0.0]) if i % 2 else (None, None)
            writer.write(0.01 * i, [10 + i, 20, 30, 255], *pose)
    data = written.read_bytes()
    text = gzip.decompress(data) if name.endswith(".gz") else data
    assert b"\r" not in text                   # the writer writes LF on Windows too
    edited = windows_text(text)
    saved = folder / name
    saved.write_bytes(gzip.compress(edited) if name.endswith(".gz") else edited)
    for spelling in spellings(saved):
        log = read_log(spelling)
        assert len(log.times) == 5
        _same_samples(log, read_log(written))


def test_a_two_hand_log_saved_with_crlf_and_a_bom_keeps_both_hands(folder):
    logs = {}
    for hand in ("left", "right"):
        path = folder / f"{hand}.hslog"
        with LogWriter(path, sensors=4, hand=hand) as writer:
            for i in range(3):
                writer.write(0.02 * i, [i, 2 * i, 3, 4])
        logs[hand] = read_log(path)
    both = folder / "deux mains.hslog"
    write_hands(logs, str(both))
    saved = folder / "deux mains (Notepad).hslog"
    saved.write_bytes(windows_text(both.read_bytes()))
    for spelling in spellings(saved):
        hands = read_hands(spelling)
        assert list(hands) == ["left", "right"]
        for hand in hands:
            _same_samples(hands[hand], logs[hand])


CSV_ROWS = ["# exporté par VendorSuite", "t_ms,s0,s1,qw,qx,qy,qz", "0,10,200,1,0,0,0",
            "10,11,201,,,,", "20,12,202,0.7071067811865476,0.7071067811865476,0,0"]


def test_a_csv_of_sensor_bytes_with_crlf_and_a_bom(folder):
    columns = CsvColumns(time="t_ms", time_scale=0.001, sensors=["s0", "s1"],
                         quaternion=["qw", "qx", "qy", "qz"])
    lf = folder / "lf.csv"
    lf.write_bytes(("\n".join(CSV_ROWS) + "\n").encode("utf-8"))
    saved = folder / "gant à 100 Hz.csv"
    saved.write_bytes(windows_text(lf.read_bytes()))
    for spelling in spellings(saved):
        log = import_csv(spelling, columns)
        np.testing.assert_array_equal(log.raw, [[10, 200], [11, 201], [12, 202]])
        _same_samples(log, import_csv(lf, columns))


def test_a_csv_of_angles_and_its_map_with_crlf_and_a_bom(folder):
    angle_map = {"time": "t", "units": "deg", "sensors": {"index_mcp": "IMCP", "index_pip": "IPIP"}}
    map_path = folder / "carte des angles.json"
    map_path.write_bytes(windows_text(json.dumps(angle_map, indent=1).encode("utf-8")))
    csv_path = folder / "angles – essai.csv"
    csv_path.write_bytes(windows_text(b"t,IMCP,IPIP\n0,10,20\n0.01,11,21\n0.02,12,22\n"))
    for spelling in spellings(csv_path):
        (log,) = import_angles(spelling, str(map_path))
        assert len(log.times) == 3
        np.testing.assert_allclose(log.times, [0.0, 0.01, 0.02])


def _leap_json() -> bytes:
    """The shared Leap recording grab.json.lz as the JSON it holds, indented (so it has lines)."""
    text = decompress_from_base64((RECORDINGS / "leap-playback" / "grab.json.lz").read_text())
    return json.dumps(json.loads(text), indent=1).encode("utf-8")


def test_a_leap_recording_saved_as_json_with_crlf_and_a_bom(folder):
    lf = folder / "grab.json"
    lf.write_bytes(_leap_json())
    saved = folder / "saisie Leap – grab.json"
    saved.write_bytes(windows_text(lf.read_bytes()))
    reference = import_leap(lf)
    for spelling in spellings(saved):
        logs = import_leap(spelling)
        assert len(logs) == len(reference) >= 1
        for a, b in zip(logs, reference):
            _same_samples(a, b)


def test_webxr_poses_saved_with_crlf_and_a_bom(folder):
    poses = json.loads((RECORDINGS / "webxr-poses" / "poses-left.json").read_text("utf-8"))
    lf = folder / "poses-left.json"
    lf.write_bytes(json.dumps(poses, indent=1).encode("utf-8"))
    saved = folder / "poses gauche (Quest).json"
    saved.write_bytes(windows_text(lf.read_bytes()))
    reference = import_webxr(lf)
    for spelling in spellings(saved):
        logs = import_webxr(spelling)
        assert len(logs) == len(reference) >= 1
        for a, b in zip(logs, reference):
            _same_samples(a, b)


def test_a_mediapipe_csv_with_crlf_and_a_bom(folder):
    columns = [f"{a}{k}" for k in range(21) for a in "xyz"]
    rng = np.random.default_rng(3)
    # A hand-like cloud in metres (MediaPipe world landmarks): what matters is that both files
    # give the same samples, whatever the importer makes of the geometry.
    base = np.array([[0.01 * (k % 5), 0.02 * (k // 5), 0.0] for k in range(21)])
    rows = [",".join(["time", "handedness", *columns])]
    for t in range(4):
        pts = base + rng.normal(scale=0.001, size=base.shape)
        rows.append(",".join([repr(0.1 * t), "Right", *map(repr, pts.reshape(-1).tolist())]))
    lf = folder / "landmarks.csv"
    lf.write_bytes(("\n".join(rows) + "\n").encode("utf-8"))
    saved = folder / "repères MediaPipe.csv"
    saved.write_bytes(windows_text(lf.read_bytes()))
    with warnings.catch_warnings():
        # The cloud is no real hand: the handedness check may warn, alike for both files.
        warnings.simplefilter("ignore")
        reference = import_mediapipe(lf)
        for spelling in spellings(saved):
            logs = import_mediapipe(spelling)
            assert len(logs) == len(reference) >= 1
            for a, b in zip(logs, reference):
                _same_samples(a, b)


def test_the_import_command_reads_and_writes_at_windows_paths(folder, capsys):
    saved = folder / "saisie Leap – grab.json"
    saved.write_bytes(windows_text(_leap_json()))
    out = folder / "journaux importés"
    assert handsculpt_main(["import", "leap", str(saved), "--out", str(out)]) == 0
    (written,) = sorted(out.iterdir())
    assert written.name == "saisie Leap – grab.hslog.gz"
    assert f"wrote {written}" in capsys.readouterr().out
    _same_samples(read_log(written), import_leap(saved)[0])
    assert handsculpt_main(["info", str(written)]) == 0
    assert written.name in capsys.readouterr().out
