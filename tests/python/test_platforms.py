"""What must hold on Windows and macOS as on Linux, tested on whatever this machine is: serial port
names of every system, CRLF (and BOM) files written by Windows tools, files we write with LF only,
and no POSIX-only module imported by the library at import time.

`windows_text_mode` makes text-mode writes behave as on Windows (open() without newline= writes
CRLF), so a write that forgets newline="\\n" fails here too.
"""

from __future__ import annotations

import ast
import builtins
import gzip
import importlib.util
import io
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import handsculpt
from handsculpt.devices import ports
from handsculpt.devices.cyberglove import CyberGlove
from handsculpt.devices.fastrak import Fastrak
from handsculpt.devices.flock import FlockOfBirds
from handsculpt.devices.ports import PortNameError, check_port, port_kind
from handsculpt.hand import Calibration
from handsculpt.logs import CsvColumns, LogTruncatedWarning, LogWriter, import_csv, read_log

ROOT = Path(__file__).resolve().parents[2]
ON_WINDOWS = sys.platform == "win32"


# --- port names ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name, kind", [
    ("COM3", "windows"), ("com12", "windows"), ("COM256", "windows"),
    ("\\\\.\\COM12", "windows"), ("\\\\.\\CNCA0", "windows"), ("  COM4\n", "windows"),
    ("/dev/cu.usbserial-A1B2C3", "macos"), ("/dev/tty.usbserial-1410", "macos"),
    ("/dev/cu.KeySerial1", "macos"),
    ("/dev/ttyUSB0", "posix"), ("/dev/ttyACM1", "posix"), ("/dev/ttyS0", "posix"),
    ("/dev/serial/by-id/usb-FTDI_FT232R_A1B2-if00-port0", "posix"), ("/dev/pts/7", "posix"),
    ("socket://localhost:7777", "url"), ("rfc2217://10.0.0.5:4001", "url"), ("loop://", "url"),
    ("spy://COM3", "url"),
    ("", "empty"), ("   ", "empty"),
    ("COM", "relative"), ("COM0", "relative"), ("COMX", "relative"), ("glove", "relative"),
])
def test_port_kind(name, kind):
    assert port_kind(name) == kind


@pytest.mark.parametrize("name, system, expected", [
    ("COM3", "windows", "COM3"),
    ("com12", "windows", "COM12"),
    (" \\\\.\\com12 ", "windows", "\\\\.\\COM12"),
    ("\\\\.\\CNCA0", "windows", "\\\\.\\CNCA0"),
    ("/dev/cu.usbserial-A1B2C3", "macos", "/dev/cu.usbserial-A1B2C3"),
    ("/dev/tty.usbserial-1410", "macos", "/dev/tty.usbserial-1410"),
    ("/dev/ttyUSB0 ", "posix", "/dev/ttyUSB0"),
    ("/dev/ttyUSB0", "macos", "/dev/ttyUSB0"),      # a plain device path: let the OS decide
    ("socket://host:7777", "windows", "socket://host:7777"),
    ("rfc2217://host:4001", "macos", "rfc2217://host:4001"),
    ("loop://", "posix", "loop://"),
])
def test_check_port_accepts_names_of_the_system(name, system, expected):
    assert check_port(name, system) == expected


@pytest.mark.parametrize("name, system, words", [
    ("COM3", "posix", ["Windows port name", "/dev/ttyUSB0"]),
    ("\\\\.\\COM12", "macos", ["Windows port name", "/dev/cu.usbserial"]),
    ("/dev/ttyUSB0", "windows", ["macOS or Linux device path", "COM3"]),
    ("/dev/cu.usbserial-A1", "windows", ["macOS or Linux device path", "COM3"]),
    ("", "windows", ["empty name", "COM3"]),
    ("  ", "posix", ["empty name", "/dev/ttyUSB0"]),
])
def test_check_port_rejects_names_of_other_systems(name, system, words):
    with pytest.raises(PortNameError) as info:
        check_port(name, system, what="Glove port")
    message = str(info.value)
    assert message.startswith("Glove port: ")
    for word in words:
        assert word in message
    assert isinstance(info.value, ValueError)


def test_check_port_types_and_systems(tmp_path):
    with pytest.raises(PortNameError, match="as text"):
        check_port(3, "posix")
    with pytest.raises(ValueError, match="system"):
        check_port("COM3", "amiga")
    link = tmp_path / "glove"
    assert check_port(link, "posix") == str(link)


def test_check_port_follows_sys_platform(monkeypatch):
    monkeypatch.setattr(sys, "platform", "win32")
    assert ports.current_system() == "windows" and check_port("com7") == "COM7"
    with pytest.raises(PortNameError):
        check_port("/dev/ttyUSB0")
    monkeypatch.setattr(sys, "platform", "darwin")
    assert ports.current_system() == "macos"
    with pytest.raises(PortNameError):
        check_port("COM7")
    monkeypatch.setattr(sys, "platform", "linux")
    assert ports.current_system() == "posix" and check_port("/dev/ttyACM0") == "/dev/ttyACM0"


def test_default_and_example_ports():
    assert [ports.default_port(i, "windows") for i in (0, 1)] == ["COM3", "COM4"]
    assert [ports.default_port(i, "posix") for i in (0, 1)] == ["/dev/ttyUSB0", "/dev/ttyUSB1"]
    assert ports.default_port(0, "macos") == ""            # no name to guess: pick a listed one
    assert ports.example_port(0, "macos").startswith("/dev/cu.")
    for system in ports.SYSTEMS:
        for i in (0, 1):
            # every example and non-empty default passes its own system's check
            assert check_port(ports.example_port(i, system), system)
            if ports.default_port(i, system):
                assert check_port(ports.default_port(i, system), system)


def test_ports_sort_naturally():
    names = ["COM10", "\\\\.\\COM12", "COM3", "com2", "COM1", "\\\\.\\CNCA0"]
    assert sorted(names, key=ports.port_sort_key) == ["\\\\.\\CNCA0", "COM1", "com2", "COM3",
                                                      "COM10", "\\\\.\\COM12"]
    names = ["/dev/ttyUSB10", "/dev/ttyS0", "/dev/ttyUSB2", "/dev/ttyACM0"]
    assert sorted(names, key=ports.port_sort_key) == ["/dev/ttyACM0", "/dev/ttyS0",
                                                      "/dev/ttyUSB2", "/dev/ttyUSB10"]


class _Port:
    def __init__(self, device, description):
        self.device, self.description = device, description


@pytest.mark.parametrize("listed, expected", [
    ([("COM10", "USB Serial Port (COM10)"), ("COM3", "Prolific USB-to-Serial Comm Port (COM3)"),
      ("COM1", "Communications Port (COM1)")],
     ["COM1", "COM3", "COM10"]),
    ([("/dev/cu.usbserial-A1B2C3", "FT232R USB UART"), ("/dev/cu.Bluetooth-Incoming-Port", "n/a"),
      ("/dev/cu.KeySerial1", None)],
     ["/dev/cu.Bluetooth-Incoming-Port", "/dev/cu.KeySerial1", "/dev/cu.usbserial-A1B2C3"]),
])
def test_list_ports_of_other_systems(monkeypatch, listed, expected):
    import serial.tools.list_ports as lp

    monkeypatch.setattr(lp, "comports", lambda: [_Port(d, s) for d, s in listed])
    got = ports.list_ports()
    assert [device for device, _ in got] == expected
    assert all(description for _, description in got)       # None becomes the device name


@pytest.mark.skipif(ON_WINDOWS, reason="Windows names are this system's own there")
@pytest.mark.parametrize("driver", [CyberGlove, Fastrak, FlockOfBirds])
def test_drivers_refuse_a_windows_name_here(driver):
    with pytest.raises(ValueError, match="url: 'COM3' is a Windows port name"):
        driver("COM3")
    assert driver(" socket://localhost:7777 ").url == "socket://localhost:7777"


def _load_addon_feeds(monkeypatch):
    """addon/feeds/ (all but scene_hands.py) holds no bpy: load it from a package standing in for
    the add-on's, without the add-on's __init__ (which needs bpy)."""
    package = types.ModuleType("_hs_addon")
    package.__path__ = [str(ROOT / "addon")]
    monkeypatch.setitem(sys.modules, "_hs_addon", package)
    for name in [n for n in sys.modules if n.startswith("_hs_addon.")]:
        monkeypatch.delitem(sys.modules, name)
    module = importlib.import_module("_hs_addon.feeds")
    for name in [n for n in sys.modules if n.startswith("_hs_addon.")]:
        # Set while absent, so that the test's end removes it again.
        monkeypatch.setitem(sys.modules, name, sys.modules.pop(name))
    return module


@pytest.mark.skipif(ON_WINDOWS, reason="checks a Windows name on another system")
def test_addon_source_names_the_setting_of_a_bad_port(monkeypatch):
    feeds = _load_addon_feeds(monkeypatch)

    def open_glove(**settings):
        feeds.open_feed(feeds.FeedConfig(feeds.SourceConfig(kind="GLOVE", **settings)))

    with pytest.raises(ValueError, match="^Glove port: 'COM3' is a Windows port name"):
        open_glove(glove_url="COM3")
    with pytest.raises(ValueError, match="^Tracker port: 'COM4' is a Windows port name"):
        open_glove(glove_url="loop://", tracker="FASTRAK", tracker_url="COM4")
    with pytest.raises(ValueError, match="^Glove port: choose a serial port"):
        open_glove(glove_url="   ")


# --- line endings: CRLF in, LF out ------------------------------------------------------------

@pytest.fixture
def windows_text_mode(monkeypatch):
    """open() as on Windows: text-mode writes without newline= turn "\\n" into "\\r\\n"."""
    real_open = io.open

    def windows_open(file, mode="r", buffering=-1, encoding=None, errors=None, newline=None,
                     closefd=True, opener=None):
        if "b" not in mode and newline is None and any(c in mode for c in "wax+"):
            newline = "\r\n"
        return real_open(file, mode, buffering, encoding, errors, newline, closefd, opener)

    monkeypatch.setattr(io, "open", windows_open)
    monkeypatch.setattr(builtins, "open", windows_open)
    return windows_open


def test_windows_text_mode_fixture_writes_crlf(tmp_path, windows_text_mode):
    # the fixture itself, so that the tests below can fail
    (tmp_path / "a.txt").write_text("x\ny\n")
    assert (tmp_path / "a.txt").read_bytes() == b"x\r\ny\r\n"


def _record(path: Path) -> None:
    with LogWriter(path, sensors=4, device="CyberGlove II", rate_hz=100.0,
                   calibration={"note": "µ-calibrated"}) as writer:
        for i in range(6):
            pose = ([1.0 * i, 2.0, -3.5], [1.0, 0.0, 0.0, 0.0]) if i % 2 else (None, None)
            writer.write(0.01 * i, [10 + i, 20, 30, 255], *pose)


def _same(a, b) -> None:
    assert a.header == b.header
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_array_equal(a.raw, b.raw)
    np.testing.assert_array_equal(a.has_pose, b.has_pose)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.orientation, b.orientation)


@pytest.mark.parametrize("name", ["s.hslog", "s.hslog.gz"])
def test_logs_are_written_with_lf_only(tmp_path, windows_text_mode, name):
    path = tmp_path / name
    _record(path)
    data = path.read_bytes()
    text = gzip.decompress(data) if name.endswith(".gz") else data
    assert b"\r" not in text and text.endswith(b"\n") and text.count(b"\n") == 7
    assert text.startswith(b"#handsculpt-log {")


@pytest.mark.parametrize("bom", [b"", b"\xef\xbb\xbf"])
@pytest.mark.parametrize("gz", [False, True])
def test_crlf_logs_read_like_lf_ones(tmp_path, bom, gz):
    lf = tmp_path / "lf.hslog"
    _record(lf)
    data = lf.read_bytes()
    # a comment and a blank line, as someone editing the log in Notepad might leave
    lines = data.split(b"\n")
    lines.insert(2, b"# checked by hand")
    lines.insert(4, b"")
    crlf_data = bom + b"\r\n".join(lines)
    crlf = tmp_path / ("crlf.hslog.gz" if gz else "crlf.hslog")
    crlf.write_bytes(gzip.compress(crlf_data) if gz else crlf_data)
    assert crlf_data.count(b"\r\n") == data.count(b"\n") + 2
    a, b = read_log(lf), read_log(crlf)
    assert len(b.times) == 6
    _same(a, b)


def test_a_cut_off_crlf_log_drops_only_its_last_line(tmp_path):
    lf = tmp_path / "lf.hslog"
    _record(lf)
    crlf = tmp_path / "crlf.hslog"
    crlf.write_bytes(lf.read_bytes().replace(b"\n", b"\r\n")[:-5])
    with pytest.warns(LogTruncatedWarning, match="line 7 is cut off"):
        log = read_log(crlf)
    np.testing.assert_array_equal(log.times, read_log(lf).times[:5])


CSV_ROWS = ["# exported by VendorSuite 2.1", "t_ms,s0,s1,qw,qx,qy,qz", "0,10,200,1,0,0,0",
            "10,11,201,,,,", "", "20,12,202,0.7071067811865476,0.7071067811865476,0,0"]


@pytest.mark.parametrize("ending, bom", [("\r\n", ""), ("\r\n", "\ufeff"), ("\n", "\ufeff")])
def test_crlf_csv_imports_like_lf(tmp_path, ending, bom):
    columns = CsvColumns(time="t_ms", time_scale=0.001, sensors=["s0", "s1"],
                         quaternion=["qw", "qx", "qy", "qz"])
    lf = tmp_path / "lf.csv"
    lf.write_bytes(("\n".join(CSV_ROWS) + "\n").encode())
    other = tmp_path / "other.csv"
    other.write_bytes((bom + ending.join(CSV_ROWS) + ending).encode("utf-8"))
    assert other.read_bytes() != lf.read_bytes()
    a, b = import_csv(lf, columns), import_csv(other, columns)
    assert len(a.times) == 3
    np.testing.assert_array_equal(a.raw, [[10, 200], [11, 201], [12, 202]])
    a.header.pop("source"), b.header.pop("source")
    _same(a, b)


def test_calibration_json_is_lf_and_reads_back_crlf_and_bom(tmp_path, windows_text_mode):
    calibration = Calibration.default(22)
    path = tmp_path / "cal.json"
    calibration.save(path)
    data = path.read_bytes()
    assert b"\r" not in data and data.endswith(b"}\n")
    crlf = tmp_path / "cal-crlf.json"
    crlf.write_bytes(b"\xef\xbb\xbf" + data.replace(b"\n", b"\r\n"))
    again = Calibration.load(crlf)
    assert again.to_dict() == calibration.to_dict()


def test_batch_state_json_is_lf(tmp_path, windows_text_mode):
    from handsculpt.batch import files

    path = tmp_path / "state.json"
    files.write_json(path, {"frames": 3, "log": "C:\\logs\\a.hslog"})
    assert b"\r" not in path.read_bytes()
    assert files.read_json(path) == {"frames": 3, "log": "C:\\logs\\a.hslog"}


# --- no POSIX-only imports where Windows loads the library -------------------------------------

POSIX_ONLY = {"termios", "tty", "pty", "fcntl", "resource", "grp", "pwd", "posix", "readline"}


def _module_level_imports(tree: ast.Module) -> set[str]:
    """Modules imported when the file is imported: the module body, including its if/try blocks
    (not function bodies)."""
    names: set[str] = set()
    todo = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module.split(".")[0])
        elif isinstance(node, (ast.If, ast.Try, ast.With)):
            for field in ("body", "orelse", "finalbody", "handlers"):
                for child in getattr(node, field, []):
                    todo.extend(child.body if isinstance(child, ast.ExceptHandler) else [child])
    return names


def test_no_posix_only_module_is_imported_at_module_level():
    package = Path(handsculpt.__file__).parent
    files = sorted(package.rglob("*.py")) + sorted((ROOT / "addon").glob("*.py"))
    assert len(files) > 20
    offenders = {}
    for path in files:
        found = _module_level_imports(ast.parse(path.read_text(encoding="utf-8"))) & POSIX_ONLY
        if found:
            offenders[str(path)] = sorted(found)
    assert offenders == {}


def test_the_scan_sees_module_level_imports():
    tree = ast.parse("import os\ntry:\n    import termios\nexcept ImportError:\n    pass\n"
                     "def f():\n    import fcntl\n")
    assert _module_level_imports(tree) == {"os", "termios"}


@pytest.mark.skipif(ON_WINDOWS, reason="the emulators' ptys exist on POSIX only")
def test_the_pty_emulator_imports_without_termios():
    # As on Windows: termios and tty cannot be imported (after pyserial, which needs them here).
    code = (
        "import sys, handsculpt.devices\n"
        "sys.modules['termios'] = None; sys.modules['tty'] = None\n"
        "from handsculpt.emulate.pty_port import PtyPort\n"
        "import handsculpt.emulate.cyberglove\n"
        "try:\n"
        "    PtyPort()\n"
        "except OSError as exc:\n"
        "    print('OSError:', exc)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "OSError: emulated serial ports need POSIX pseudo-terminals" in done.stdout
