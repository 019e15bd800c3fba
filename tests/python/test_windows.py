"""The Windows core under wine, on this test process's CPython minor (3.11 in .venv, 3.13 in
.venv-3.13): the Windows wheel's core imports in the official Windows CPython with numpy's
win_amd64 wheel, the bpy-free test subset (tests/windows/subset.txt) passes there, the same bind
and deform give this Linux core's result, and the batch output lock works with Windows file
locking (msvcrt.locking) between Windows processes.

The Windows CPython and its wheels come from scripts/windows_python.py (cached under
$HANDSCULPT_CACHE, else ~/.cache/handsculpt: a second run downloads nothing). The handsculpt
wheel is taken from $HANDSCULPT_WINDOWS_WHEELS (a folder), else dist/wheels/; its compiled core
runs with this checkout's Python files over the wheel's (the Linux tests, too, run this
checkout's Python code). Without wine these tests fail with the install hint, unless
HANDSCULPT_SKIP_WINE=1.
"""

from __future__ import annotations

import os
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
WINDOWS_TESTS = ROOT / "tests" / "windows"
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(WINDOWS_TESTS))
import windows_python  # noqa: E402
from run_subset import read_subset  # noqa: E402

MINOR = f"{sys.version_info.major}.{sys.version_info.minor}"
TAG = "cp" + MINOR.replace(".", "")

# Seconds: each wine run's own limit (windows_python kills it past this), and pytest-timeout's
# for the test around it, which also pays for the first run's download and wine prefix
# (~1 min) and must fire after the wine limit so that the message is the wine run's.
QUICK = 120
SUBSET_LIMIT = 480
pytestmark = pytest.mark.timeout(QUICK + 180)

# Bind and deform, Windows core against Linux core (both pick their kernels by the same CPU):
# float32 results agree to a few units in the last place of the array's largest value. The
# cores are built by different toolchains against different C runtimes (glibc; the UCRT, here
# wine's), whose math functions may round a last bit differently, and the bind's refinement
# passes such a bit on; 8 ulps at 150 mm is 1.4e-4 mm. (Bit for bit where the libraries agree.)
EQUAL_ULPS = 8


def _skip_or_fail_without_wine() -> None:
    if os.environ.get("HANDSCULPT_SKIP_WINE") == "1":
        pytest.skip("HANDSCULPT_SKIP_WINE=1: the Windows tests under wine are skipped")
    try:
        windows_python.wine_executable()
    except windows_python.WineMissing as exc:
        pytest.fail(f"{exc} (or set HANDSCULPT_SKIP_WINE=1 to skip these tests)",
                    pytrace=False)


def windows_wheel() -> Path:
    """The handsculpt win_amd64 wheel of this minor: from $HANDSCULPT_WINDOWS_WHEELS, else
    dist/wheels/ (the newest where several are); fails saying how to build one."""
    folder = Path(os.environ.get("HANDSCULPT_WINDOWS_WHEELS") or ROOT / "dist" / "wheels")
    found = sorted(folder.glob(f"handsculpt-*-{TAG}-{TAG}-win_amd64.whl"),
                   key=lambda p: p.stat().st_mtime)
    if not found:
        pytest.fail(f"no handsculpt {TAG} win_amd64 wheel in {folder}: build it with "
                    f"`scripts/cross_wheels.py --platform windows-x64 --python {MINOR}` "
                    f"(or name a folder of wheels in HANDSCULPT_WINDOWS_WHEELS)", pytrace=False)
    return found[-1]


def unpack_package(wheel: Path, into: Path) -> Path:
    """The wheel unpacked into `into`, with this checkout's Python files of the package over its
    own (its compiled core kept); `into`, the folder to put on the Windows sys.path."""
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(into)
    source = ROOT / "python" / "handsculpt"
    for path in source.rglob("*.py"):
        target = into / "handsculpt" / path.relative_to(source)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
    cores = list((into / "handsculpt").glob(f"_core.{TAG}-win_amd64.pyd"))
    assert len(cores) == 1, f"{wheel}: expected one _core.{TAG}-win_amd64.pyd, got {cores}"
    return into


class Windows:
    """The Windows CPython of this minor with the wheel's package on its path."""

    def __init__(self, package: Path):
        self.package = package

    def run(self, args, timeout: float = QUICK, **kwargs) -> windows_python.Result:
        return windows_python.run_windows(MINOR, args, paths=[self.package], cwd=ROOT,
                                          timeout=timeout, **kwargs)

    def start(self, args):
        return windows_python.start_windows(MINOR, args, paths=[self.package], cwd=ROOT)


@pytest.fixture(scope="module")
def windows(tmp_path_factory) -> Windows:
    _skip_or_fail_without_wine()
    wheel = windows_wheel()
    windows_python.runtime(MINOR)           # downloads and unpacks once (cached)
    windows_python.wine_prefix()
    return Windows(unpack_package(wheel, tmp_path_factory.mktemp("windows-package")))


def test_the_core_imports_with_numpys_windows_wheel(windows):
    code = ("import sys, numpy, handsculpt, handsculpt._core as core\n"
            "print(sys.platform, sys.version_info[:2], numpy.__version__)\n"
            "print(core.__file__)\n"
            "print('isa', handsculpt.kernel_isa())\n")
    done = windows.run(["-c", code])
    assert done.rc == 0, done.output
    lines = done.output.splitlines()
    assert lines[0].startswith(f"win32 ({MINOR.replace('.', ', ')})"), done.output
    assert lines[1].endswith(f"_core.{TAG}-win_amd64.pyd"), done.output
    assert lines[2].split()[1] in ("baseline", "v3", "v4"), done.output


def test_the_subset_list_says_why_for_each_test_left_out(tmp_path):
    files, deselected = read_subset()
    assert len(files) >= 15 and all((ROOT / name).is_file() for name in files)
    assert deselected and all(why for why in deselected.values())
    for node in deselected:
        assert node.split("::")[0] in files, node
    # The reader refuses a deselection without its reason.
    bad = tmp_path / "subset.txt"
    bad.write_text("tests/python/test_deform.py\n- tests/python/test_deform.py::test_x\n",
                   encoding="utf-8")
    with pytest.raises(ValueError, match="needs a '# why"):
        read_subset(bad)


@pytest.mark.timeout(SUBSET_LIMIT + 180)
def test_the_subset_passes_under_wine(windows):
    done = windows.run(["tests/windows/run_subset.py", "-q", "-p", "no:cacheprovider",
                        "-rfEs", f"--timeout={QUICK}"], timeout=SUBSET_LIMIT)
    summary = done.output.strip().splitlines()[-1] if done.output.strip() else ""
    assert done.rc == 0, done.output[-20000:]
    assert " passed" in summary and "failed" not in summary and "error" not in summary, summary
    print(f"Windows CPython {MINOR} under wine: {summary}")


def _ulps(a: np.ndarray, b: np.ndarray) -> float:
    """The largest difference of a and b in float32 units in the last place of a's largest
    magnitude (0 where they are equal)."""
    scale = np.spacing(np.float32(max(float(np.abs(a).max(initial=0.0)), 1e-30)))
    return float(np.abs(a.astype(np.float64) - b.astype(np.float64)).max(initial=0.0) / scale)


def compare(linux: dict[str, np.ndarray], windows: dict[str, np.ndarray]) -> dict[str, float]:
    """{name: ulps} of each float array; AssertionError where names, shapes, dtypes or flags
    differ, or an array differs by more than EQUAL_ULPS."""
    assert sorted(linux) == sorted(windows)
    worst = {}
    for name, a in linux.items():
        b = windows[name]
        assert a.shape == b.shape and a.dtype == b.dtype, (name, a.shape, b.shape, b.dtype)
        if a.dtype == np.bool_:
            assert np.array_equal(a, b), name
            continue
        worst[name] = _ulps(a, b)
        assert worst[name] <= EQUAL_ULPS, f"{name}: {worst[name]:.1f} ulps apart"
    return worst


def test_the_comparison_fails_on_a_difference():
    a = {"x": np.array([100.0, 1.0], np.float32), "m": np.array([True, False])}
    assert compare(a, {k: v.copy() for k, v in a.items()}) == {"x": 0.0}
    with pytest.raises(AssertionError, match="ulps apart"):
        compare(a, {"x": a["x"] + np.float32(1e-3), "m": a["m"]})
    with pytest.raises(AssertionError):
        compare(a, {"x": a["x"], "m": ~a["m"]})


def test_bind_and_deform_equal_the_linux_cores(windows, tmp_path):
    import bind_deform
    import handsculpt as hs

    done = windows.run(["tests/windows/bind_deform.py", windows_python.windows_path(tmp_path)])
    assert done.rc == 0, done.output
    assert done.output.splitlines()[0] == f"isa {hs.kernel_isa()}", done.output
    linux = bind_deform.compute()
    hs.set_num_threads(0)
    worst = compare(linux, {name: np.load(tmp_path / f"{name}.npy") for name in linux})
    print(f"Windows core under wine against Linux core, ulps: {worst}")


def test_the_batch_lock_refuses_a_second_run_until_the_first_releases(windows, tmp_path):
    out = windows_python.windows_path(tmp_path / "out")
    holder = windows.start(["tests/windows/lock_check.py", "hold", out])
    try:
        line = holder.stdout.readline().decode(windows_python.OUTPUT_ENCODING).split()
        assert line[:1] == ["held"], line
        second = windows.run(["tests/windows/lock_check.py", "try", out])
        assert second.rc == 3, second.output
        assert "in use by another run (pid " + line[1] + "," in second.output, second.output
        rest, _ = holder.communicate(b"\n", timeout=QUICK)
        assert holder.returncode == 0 and b"released" in rest, rest
        third = windows.run(["tests/windows/lock_check.py", "try", out])
        assert third.rc == 0 and "acquired" in third.output, third.output
    finally:
        if holder.poll() is None:
            windows_python.stop_windows(holder)


def test_a_killed_holder_leaves_no_stale_lock(windows, tmp_path):
    out = windows_python.windows_path(tmp_path / "out")
    holder = windows.start(["tests/windows/lock_check.py", "hold", out])
    try:
        line = holder.stdout.readline().decode(windows_python.OUTPUT_ENCODING)
        assert line.startswith("held"), line
    finally:
        windows_python.stop_windows(holder)
    again = windows.run(["tests/windows/lock_check.py", "try", out])
    assert again.rc == 0 and "acquired" in again.output, again.output


def test_a_silent_failure_under_wine_is_run_again_with_a_warning(windows, tmp_path):
    tally = tmp_path / "runs.txt"
    code = (f"import sys\nopen({windows_python.windows_path(tally)!r}, 'a').write('run\\n')\n"
            f"sys.exit(1)\n")
    with pytest.warns(RuntimeWarning, match="exited 1 without any output; ran it again"):
        done = windows.run(["-c", code])
    assert (done.rc, done.output) == (1, "")
    assert tally.read_text().splitlines() == ["run", "run"]
    loud = windows.run(["-c", "import sys\nprint('failing')\nsys.exit(1)\n"])
    assert (loud.rc, loud.output.strip()) == (1, "failing")
