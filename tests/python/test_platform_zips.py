"""The extension zips of every platform (scripts/build-extension), read back and validated.

For the running Python, scripts/build-extension writes one zip per platform (linux_x64,
windows_x64, macos_arm64 and, for CPython 3.11, macos_x64) and a camera zip beside each. Each must
carry only its own platform's wheels, claim that platform alone and the Blender range of its
Python (Intel Macs: to before 5.0), and pass Blender's own `extension validate` (the bpy module's
bl_pkg CLI), run here on the zip as built. --wheels DIR must bundle the given wheels untouched
(the release path: wheels as PyPI has them).

The zips of other platforms cannot be installed into this machine's Blender; the Linux zip is
installed into real Blender releases by test_extension_zips.py, the Windows core is run under wine
by test_windows.py, and the macOS wheels are read by their structure (test_wheel_structure.py).
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import build_extension  # noqa: E402
import extension_checks  # noqa: E402

PYTHON = f"{sys.version_info.major}.{sys.version_info.minor}"
TARGET = build_extension.TARGETS.get(PYTHON)
pytestmark = pytest.mark.skipif(TARGET is None, reason=f"no extension target for Python {PYTHON}")
VERSION = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
PLATFORMS = [p for p, pythons in build_extension.PLATFORMS.items() if PYTHON in pythons]
# Wheel platform tags of each Blender platform's handsculpt wheel.
WHEEL_TAG = {"linux-x64": "manylinux_2_28_x86_64", "windows-x64": "win_amd64",
             "macos-arm64": "macosx_11_0_arm64", "macos-x64": "macosx_10_15_x86_64"}



def zip_name(platform: str, camera: bool = False) -> str:
    target = TARGET.on(platform)
    kind = "handsculpt_camera" if camera else "handsculpt"
    return f"{kind}-{VERSION}-{target.label}-{platform.replace('-', '_')}.zip"


@pytest.fixture(scope="module")
def zips() -> dict[str, Path]:
    """This Python's zip of every platform, (re)built when missing or older than the sources."""
    dist = ROOT / "dist"
    wanted = [dist / zip_name(p) for p in PLATFORMS]
    newest = max(p.stat().st_mtime for p in build_extension.sources())
    if any(not z.exists() or z.stat().st_mtime < newest for z in wanted):
        done = subprocess.run([str(ROOT / "scripts" / "build-extension"), PYTHON],
                              capture_output=True, text=True, timeout=3000)
        assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return {p: z for p, z in zip(PLATFORMS, wanted)}


def read_zip(path: Path) -> tuple[dict, list[str]]:
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        manifest = tomllib.loads(zf.read("blender_manifest.toml").decode("utf-8"))
    return manifest, names


def validators():
    found = build_extension.validators()
    if not found:
        pytest.fail("no bpy with Blender's extension CLI in .venv or .venv-3.13 (scripts/setup)")
    return found


def test_every_platform_has_a_zip_for_this_python():
    expected = {"linux-x64", "windows-x64", "macos-arm64"} | ({"macos-x64"} if PYTHON == "3.11"
                                                              else set())
    assert set(PLATFORMS) == expected


@pytest.mark.parametrize("platform", PLATFORMS)
def test_zip_claims_its_platform_alone_with_its_own_wheels(zips, platform):
    manifest, names = read_zip(zips[platform])
    assert manifest["platforms"] == [platform]
    listed = sorted(w.removeprefix("./") for w in manifest["wheels"])
    assert listed == sorted(n for n in names if n.startswith("wheels/") and n.endswith(".whl"))
    compiled = [w for w in listed if extension_checks.blender_platforms([w])]
    assert len(compiled) == 1, compiled
    (core,) = compiled
    tag = "cp" + PYTHON.replace(".", "")
    assert core.startswith(f"wheels/handsculpt-{VERSION}-{tag}-{tag}-")
    assert WHEEL_TAG[platform] in core.split("-")[-1][:-4].split(".")
    assert extension_checks.blender_platforms([core]) == [platform]
    target = TARGET.on(platform)
    assert manifest["blender_version_min"] == target.blender_min
    assert manifest.get("blender_version_max") == target.blender_max
    assert set(manifest["permissions"]) == {"files", "network", "camera"}


def test_intel_macs_stop_at_blender_4_5():
    assert TARGET.on("macos-x64").blender_max == ("5.0.0" if PYTHON == "3.11" else None)
    assert TARGET.on("macos-arm64").blender_max == TARGET.blender_max


@pytest.mark.parametrize("platform", PLATFORMS)
def test_zip_passes_blenders_validator(zips, platform):
    for python, tool, tags, blender in validators():
        args = [str(python), tool, "validate", str(zips[platform])]
        if tags:
            args.append(f"--valid-tags={tags}")
        done = subprocess.run(args, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, (blender, done.stdout, done.stderr)
    assert extension_checks.check_zip(zips[platform]) == []


@pytest.mark.parametrize("platform", PLATFORMS)
def test_camera_zip_carries_its_platforms_wheels_and_the_model(zips, platform):
    path = ROOT / "dist" / zip_name(platform, camera=True)
    if platform in build_extension.NO_CAMERA:
        assert not path.exists()      # Intel Macs: no mediapipe wheel of the tested version
        assert platform == "macos-x64"
        return
    if build_extension.model_files() is None:
        pytest.skip("no hand model in python/handsculpt/data (scripts/setup): no camera zip")
    assert path.stat().st_mtime >= zips[platform].stat().st_mtime - 600, "stale camera zip"
    assert path.stat().st_size < build_extension.CAMERA_LIMIT
    manifest, names = read_zip(path)
    assert manifest["platforms"] == [platform]
    assert set(manifest["permissions"]) == {"camera"}
    wheels = [n for n in names if n.startswith("wheels/")]
    for project in ("mediapipe-", "opencv_python_headless-"):
        (wheel,) = [w for w in wheels if w.startswith("wheels/" + project)]
        assert platform in extension_checks.blender_platforms([wheel]), wheel
    assert not [w for w in wheels if w.startswith("wheels/numpy-")]   # Blender bundles numpy
    for wheel in wheels:
        covers = extension_checks.blender_platforms([wheel])
        assert not covers or platform in covers, wheel
    assert "hand_landmarker.task" in names and "hand_landmarker.task.NOTICE" in names
    for python, tool, tags, blender in validators()[-1:]:
        args = [str(python), tool, "validate", str(path)] + ([f"--valid-tags={tags}"] if tags else [])
        done = subprocess.run(args, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, (blender, done.stdout, done.stderr)


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def test_given_wheels_are_bundled_untouched(zips, tmp_path):
    """--wheels DIR: the zip carries DIR's wheel byte for byte (the release workflow's path). The
    given wheel is the built one stored uncompressed: the same files, other bytes."""
    with zipfile.ZipFile(zips["windows-x64"]) as zf:
        (core,) = [n for n in zf.namelist() if n.startswith("wheels/handsculpt-")]
        built = zf.read(core)
    given = tmp_path / "wheels" / Path(core).name
    given.parent.mkdir()
    with zipfile.ZipFile(zips["windows-x64"]) as outer, \
            zipfile.ZipFile(outer.open(core)) as src, \
            zipfile.ZipFile(given, "w", zipfile.ZIP_STORED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info))
    assert _sha256(given.read_bytes()) != _sha256(built)
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "build_extension.py"), PYTHON, "--platform",
         "windows-x64", "--wheels", str(given.parent), "--no-camera", "--dist", str(tmp_path)],
        capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    with zipfile.ZipFile(tmp_path / zips["windows-x64"].name) as zf:
        assert _sha256(zf.read(core)) == _sha256(given.read_bytes())


def test_given_wheels_without_a_platforms_wheel_are_refused(tmp_path):
    empty = tmp_path / "wheels"
    empty.mkdir()
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "build_extension.py"), PYTHON, "--platform",
         "macos-arm64", "--wheels", str(empty), "--no-camera", "--dist", str(tmp_path)],
        capture_output=True, text=True, timeout=300)
    assert done.returncode == 1
    assert f"expected one handsculpt cp{PYTHON.replace('.', '')} wheel for macos-arm64" in \
        done.stderr


def _fake_zip(path: Path, platforms: list[str], wheels: list[str]) -> Path:
    manifest = "\n".join([
        'schema_version = "1.0.0"', 'id = "fake"', 'version = "1.0.0"', 'name = "Fake"',
        'tagline = "A zip for the platform check"', 'maintainer = "Test"', 'type = "add-on"',
        'blender_version_min = "4.2.0"', 'license = ["SPDX:GPL-3.0-or-later"]',
        f"platforms = {platforms!r}", f"wheels = {[f'./wheels/{w}' for w in wheels]!r}", ""])
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("blender_manifest.toml", manifest)
        zf.writestr("__init__.py", "")
        for wheel in wheels:
            zf.writestr(f"wheels/{wheel}", b"")
    return path


def test_zip_check_takes_universal2_wheels_and_refuses_other_platforms(tmp_path):
    arm = "m-1.0-cp311-cp311-macosx_11_0_arm64.whl"
    universal = "k-1.0-cp311-cp311-macosx_10_9_universal2.whl"
    windows = "w-1.0-cp311-cp311-win_amd64.whl"
    good = _fake_zip(tmp_path / "good.zip", ["macos-arm64"], [arm, universal])
    assert [e for e in extension_checks.check_zip(good) if "platform" in e] == []
    foreign = _fake_zip(tmp_path / "foreign.zip", ["macos-arm64"], [arm, windows])
    assert any(f"{windows} is for ['windows-x64']" in e
               for e in extension_checks.check_zip(foreign))
    uncovered = _fake_zip(tmp_path / "uncovered.zip", ["macos-arm64", "linux-x64"], [arm])
    assert any(e.startswith("platforms: ") for e in extension_checks.check_zip(uncovered))
