"""`handsculpt import` and `info` where the disk, the file system or the input is hostile: a full
disk, a symlink, an --out that is a file or unwritable, a FIFO or a device as input, gzip with
trailing bytes; and the results that would be silently wrong (a hand 1000x too large, a clock
that stands still or runs backwards, a glove map of 5 sensors). The real command in a
subprocess, on real files (the shared recordings' copies in tests/data/recordings)."""

from __future__ import annotations

import ctypes
import gzip
import json
import os
import resource
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import handsculpt as hs
from handsculpt.logs import LogTrailingDataWarning, read_log, write_log
from recordings import LEAP, WEBXR

PYTHONPATH = str(Path(hs.__file__).parent.parent)
WAVE = LEAP / "wave.json.lz"


def cli(*args, preexec_fn=None, timeout=60):
    env = dict(os.environ, PYTHONPATH=PYTHONPATH)
    return subprocess.run([sys.executable, "-m", "handsculpt", *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=timeout,
                          preexec_fn=preexec_fn)


def no_traceback(done) -> None:
    assert "Traceback" not in done.stderr, done.stderr


def file_size_limit(limit: int):
    """preexec_fn: the kernel refuses to grow a file past `limit` bytes (EFBIG), as a full disk
    refuses with ENOSPC."""
    def limit_files():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return limit_files


def without_permission_override():
    """preexec_fn: file modes apply to the child even when we are root (the capabilities that
    override them dropped from its bounding set before exec)."""
    if os.geteuid() != 0:
        return
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2, 3):           # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, CAP_FOWNER
        if libc.prctl(24, cap, 0, 0, 0) != 0:       # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


# --- writing: atomic, and messages for what cannot be written ------------------------------------


def test_a_full_disk_keeps_the_old_log_and_says_so_in_one_line(tmp_path):
    target = tmp_path / "wave.hslog.gz"
    old = b"the previous import, not a log but precious" * 100
    target.write_bytes(old)
    done = cli("import", "leap", WAVE, "--out", tmp_path, "--overwrite",
               preexec_fn=file_size_limit(4096))
    assert done.returncode == 1, done.stderr
    no_traceback(done)
    lines = done.stderr.strip().splitlines()
    assert lines == [f"handsculpt import: cannot write {target}: File too large"]
    assert target.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["wave.hslog.gz"]   # no temporary


def test_a_two_hand_log_on_a_full_disk_keeps_the_old_one(tmp_path):
    # --both writes through write_hands, atomically as write_log.
    target = tmp_path / "poses.hslog.gz"
    old = b"the previous two-hand import" * 100
    target.write_bytes(old)
    args = ("import", "webxr", WEBXR / "poses-left.json", WEBXR / "poses-right.json", "--both",
            "--out", tmp_path, "--overwrite")
    done = cli(*args, preexec_fn=file_size_limit(4096))
    assert done.returncode == 1, done.stderr
    no_traceback(done)
    assert done.stderr.strip().splitlines() == [
        f"handsculpt import: cannot write {target}: File too large"]
    assert target.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["poses.hslog.gz"]
    done = cli(*args)
    assert done.returncode == 0, done.stderr
    assert sorted(hs.logs.read_hands(target)) == ["left", "right"]


def test_overwriting_a_symlink_replaces_the_link_not_the_file_it_points_to(tmp_path):
    elsewhere = tmp_path / "elsewhere.txt"
    elsewhere.write_text("someone else's file")
    (tmp_path / "out").mkdir()
    link = tmp_path / "out" / "wave.hslog.gz"
    link.symlink_to(elsewhere)
    refused = cli("import", "leap", WAVE, "--out", tmp_path / "out")
    assert refused.returncode == 1 and "give --overwrite" in refused.stderr
    done = cli("import", "leap", WAVE, "--out", tmp_path / "out", "--overwrite")
    assert done.returncode == 0, done.stderr
    assert elsewhere.read_text() == "someone else's file"
    assert not link.is_symlink() and len(read_log(link)) == 111
    # A dangling link is a name taken too: refused without --overwrite, then replaced.
    dangling = tmp_path / "out" / "wave.hslog.gz"
    dangling.unlink()
    dangling.symlink_to(tmp_path / "gone")
    refused = cli("import", "leap", WAVE, "--out", tmp_path / "out")
    assert refused.returncode == 1 and "give --overwrite" in refused.stderr
    assert dangling.is_symlink() and not (tmp_path / "gone").exists()


def test_write_log_replaces_a_symlink_and_keeps_the_old_file_on_an_error(tmp_path):
    from handsculpt.importing import import_file

    (item,) = import_file("leap", WAVE)
    elsewhere = tmp_path / "elsewhere.hslog.gz"
    write_log(item.log, elsewhere)
    before = elsewhere.read_bytes()
    link = tmp_path / "link.hslog.gz"
    link.symlink_to(elsewhere)
    with pytest.raises(FileExistsError):
        write_log(item.log, link)
    write_log(item.log, link, overwrite=True)
    assert elsewhere.read_bytes() == before and not link.is_symlink()
    broken = item.log
    broken.times[50] = float("nan")         # the writer refuses it half way through
    with pytest.raises(ValueError, match="time"):
        write_log(broken, elsewhere, overwrite=True)
    assert elsewhere.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["elsewhere.hslog.gz", "link.hslog.gz"]


def test_an_out_that_is_a_file_is_a_usage_error(tmp_path):
    afile = tmp_path / "notes.txt"
    afile.write_text("x")
    done = cli("import", "leap", WAVE, "--out", afile)
    assert done.returncode == 2
    no_traceback(done)
    assert done.stderr.strip() == f"handsculpt import: --out {afile}: is a file, not a folder"
    below = cli("import", "leap", WAVE, "--out", afile / "logs")
    assert below.returncode == 2
    assert f"--out {afile / 'logs'}: is below {afile}, a file" in below.stderr
    assert afile.read_text() == "x"


def test_an_output_name_that_is_a_folder_is_named(tmp_path):
    (tmp_path / "wave.hslog.gz").mkdir()
    done = cli("import", "leap", WAVE, "--out", tmp_path, "--overwrite")
    assert done.returncode == 1
    no_traceback(done)
    assert f"cannot write {tmp_path / 'wave.hslog.gz'}: it is a folder" in done.stderr
    assert (tmp_path / "wave.hslog.gz").is_dir()


def test_an_unwritable_out_is_named(tmp_path):
    readonly = tmp_path / "readonly"
    readonly.mkdir()
    readonly.chmod(0o555)
    try:
        done = cli("import", "leap", WAVE, "--out", readonly,
                   preexec_fn=without_permission_override)
        made = cli("import", "leap", WAVE, "--out", readonly / "new",
                   preexec_fn=without_permission_override)
    finally:
        readonly.chmod(0o755)
    assert done.returncode == 1
    no_traceback(done)
    assert done.stderr.strip() == (f"handsculpt import: cannot write {readonly / 'wave.hslog.gz'}"
                                   ": Permission denied")
    assert made.returncode == 1
    no_traceback(made)
    assert f"cannot make the folder {readonly / 'new'}: Permission denied" in made.stderr
    assert list(readonly.iterdir()) == []


# --- inputs that are not files -------------------------------------------------------------------


@pytest.mark.parametrize("command", [("import", "leap"), ("info",)])
def test_a_fifo_or_a_device_is_refused_not_waited_for(tmp_path, command):
    fifo = tmp_path / "pipe.json.lz"
    os.mkfifo(fifo)
    for source, what in ((fifo, "a FIFO"), (Path("/dev/zero"), "a device")):
        args = [*command, source] + (["--out", tmp_path / "out"] if command[0] == "import" else [])
        done = cli(*args, timeout=30)
        assert done.returncode == 1, done.stderr
        no_traceback(done)
        assert f"{source}: {what}" in done.stderr and "not a regular file" in done.stderr
    assert not (tmp_path / "out").exists()


DIRECT_IMPORT = """
import importlib, sys
from handsculpt import logs
fifo, call, csv, glove_map = sys.argv[1:5]
module = {"leap": "leap", "webxr": "webxr", "openxr": "webxr", "mediapipe": "mediapipe",
          "fastrak": "fastrak_capture"}
try:
    if call == "csv_logs":
        logs.import_csv_logs(fifo, map=glove_map)
    elif call == "angles_map":
        logs.import_angles(csv, fifo)
    elif call == "csv_map":
        logs.import_csv_logs(csv, map=fifo)
    else:
        mod = importlib.import_module("handsculpt.logs.importers." + module[call])
        getattr(mod, "import_" + call)(fifo)
except logs.LogFormatError as exc:
    print(exc)
    sys.exit(1)
"""


@pytest.mark.parametrize("call", ["leap", "webxr", "openxr", "mediapipe", "fastrak", "csv_logs",
                                  "angles_map", "csv_map"])
def test_the_importers_called_from_python_refuse_a_fifo_too(tmp_path, call):
    """Not only the commands: each importer function (and a map given as a FIFO) refuses a
    named pipe without waiting for a writer (a child process, so that a wait fails the test by
    its timeout instead of hanging the suite)."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    csv, glove_map = tmp_path / "data.csv", tmp_path / "map.json"
    csv.write_text("t,a\n0,1\n")
    glove_map.write_text(json.dumps({"time": "t", "sensors": [f"s{k}" for k in range(18)]}))
    done = subprocess.run([sys.executable, "-c", DIRECT_IMPORT, fifo, call, csv, glove_map],
                          env=dict(os.environ, PYTHONPATH=str(Path(hs.__file__).parent.parent)),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1, done.stderr
    assert done.stdout.startswith(f"{fifo}: a FIFO (a named pipe), not a regular file"), \
        done.stdout + done.stderr


def test_gzip_trailing_bytes_are_named_with_their_offset(tmp_path):
    from handsculpt.importing import import_file

    (item,) = import_file("leap", WAVE)
    path = tmp_path / "wave.hslog.gz"
    write_log(item.log, path)
    size = path.stat().st_size
    with open(path, "ab") as f:
        f.write(b"garbage after the stream")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = read_log(path)
    assert len(log) == 111
    assert [w.category for w in caught] == [LogTrailingDataWarning]
    assert f"{path}: " in str(caught[0].message) and f"byte {size} " in str(caught[0].message)
    info = cli("info", path)
    assert info.returncode == 0 and f"from byte {size} of the file" in info.stdout
    # Zero bytes are padding, which gzip skips without a word; garbage after them is named where
    # it starts.
    padded = tmp_path / "padded.hslog.gz"
    padded.write_bytes(path.read_bytes()[:size] + b"\0" * 70000)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(read_log(padded)) == 111
    padded.write_bytes(path.read_bytes()[:size] + b"\0" * 70000 + b"junk")
    with pytest.warns(LogTrailingDataWarning, match=f"from byte {size + 70000} of the file"):
        assert len(read_log(padded)) == 111
    # Two gzip members are one log, as gzip reads them: no warning.
    with open(tmp_path / "two.hslog.gz", "wb") as f:
        data = gzip.decompress(path.read_bytes()[:size])
        cut = data.index(b"\n", len(data) // 2) + 1
        f.write(gzip.compress(data[:cut]) + gzip.compress(data[cut:]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(read_log(tmp_path / "two.hslog.gz")) == 111


# --- results that would be silently wrong --------------------------------------------------------


def test_units_that_make_the_hand_implausible_warn_and_strict_refuses(tmp_path):
    done = cli("import", "webxr", WEBXR / "poses-left.json", "--units", "m", "--out", tmp_path)
    assert done.returncode == 0, done.stderr
    (line,) = [line for line in done.stderr.splitlines() if "average adult" in line]
    assert line.startswith(f"warning: {WEBXR / 'poses-left.json'}: the left hand is 1.0")
    assert "e+03 x the average adult's size" in line and "--units" in line
    strict = cli("import", "webxr", WEBXR / "poses-left.json", "--units", "m", "--strict",
                 "--out", tmp_path / "strict")
    assert strict.returncode == 1
    assert "refused: --strict" in strict.stderr and not (tmp_path / "strict").exists()
    fine = cli("import", "webxr", WEBXR / "poses-left.json", "--strict", "--out", tmp_path / "ok")
    assert fine.returncode == 0 and fine.stderr == ""


def test_units_a_format_does_not_take_are_a_usage_error(tmp_path):
    done = cli("import", "webxr", WEBXR / "poses-left.json", "--units", "cm", "--out", tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip() == ("handsculpt import: --units cm does not apply to format "
                                   "webxr (expected mm or m)")


def _webxr_times(path: Path, times_ms: list[float]) -> Path:
    frames = json.loads((WEBXR / "poses-left.json").read_text())[:len(times_ms)]
    for frame, t in zip(frames, times_ms):
        frame["time"] = t
    path.write_text(json.dumps(frames))
    return path


def test_a_clock_that_stands_still_or_runs_backwards_is_named_with_its_takes(tmp_path):
    still = _webxr_times(tmp_path / "still.json", [1000.0] * 20)
    done = cli("import", "webxr", still, "--times", "recorded", "--out", tmp_path / "a")
    assert done.returncode == 0, done.stderr
    assert (f"warning: {still}: all 20 samples of the left hand have the same time (1.0 s): 1 take "
            "lasting 0 s") in done.stderr
    back = _webxr_times(tmp_path / "back.json", [1000.0 - 10 * k for k in range(30)])
    done = cli("import", "webxr", back, "--times", "recorded", "--out", tmp_path / "b")
    assert done.returncode == 0, done.stderr
    assert (f"warning: {back}: the clock of the left hand's samples runs backwards: it makes 30 "
            "takes, 30 of them a single sample") in done.stderr
    strict = cli("import", "webxr", back, "--times", "recorded", "--strict", "--out",
                 tmp_path / "c")
    assert strict.returncode == 1 and not (tmp_path / "c").exists()
    # Two real takes (a clock that restarts once) are not a clock running backwards.
    two = _webxr_times(tmp_path / "two.json", [10.0 * k for k in range(10)] * 2)
    done = cli("import", "webxr", two, "--times", "recorded", "--out", tmp_path / "d")
    assert done.returncode == 0 and done.stderr == ""


def test_a_glove_map_of_five_sensors_is_refused_at_import(tmp_path):
    names = ["A", "B", "C", "D", "E"]
    (tmp_path / "map.json").write_text(json.dumps({"time": "t", "sensors": names}))
    (tmp_path / "rec.csv").write_text("t,A,B,C,D,E\n0,1,2,3,4,5\n0.1,1,2,3,4,5\n")
    done = cli("import", "csv", tmp_path / "rec.csv", "--map", tmp_path / "map.json", "--out",
               tmp_path / "out")
    assert done.returncode == 1
    assert (f"{tmp_path / 'map.json'}: sensors: the map names 5 sensor columns; a CyberGlove "
            "log has 18 or 22") in done.stderr
    assert not (tmp_path / "out").exists()
