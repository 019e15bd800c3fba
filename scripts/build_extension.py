"""Builds the Blender extension zips: one per platform and Python that Blender embeds (TARGETS,
PLATFORMS).

Run by scripts/build-extension, which sets up both environments first. For each Python:

1. the project's wheel (compiled core included) with that environment's Python and build tools
   (cmake/zig-toolchain.cmake: glibc 2.28, static libc++);
2. `auditwheel repair` tags it manylinux_2_28 after checking what it links (nothing to graft:
   the core needs only glibc), and the check below reads the symbol versions it needs;
3. the Windows x64 and macOS wheels (arm64; x86-64 for CPython 3.11 only: Intel Macs stop at
   Blender 4.5 LTS) built from it by scripts/cross_wheels.py with zig, or, with --wheels DIR,
   every platform's handsculpt wheel taken from DIR as it is (the release workflow downloads
   them from PyPI: Blender wants bundled wheels as PyPI has them);
4. the wheels of the pure-Python dependencies (pyserial, python-osc, websockets) at the tested
   versions;
5. per platform, addon/ and that platform's wheels staged, the manifest's `wheels`, `platforms`
   (that platform only) and version range filled in, the zip built by Blender's own extension
   tool and validated by the validators of the oldest and of the newest Blender the project is
   tested with (bl_pkg's blender_ext.py, which the bpy module ships), or, where none can be
   found, by the same checks in Python (extension_checks.py).

Zip names say what they cover: dist/handsculpt-<version>-blender<range>-<platform>.zip.

The camera part is a second, optional zip per platform and Python,
dist/handsculpt_camera-<version>-...zip (the extension addon_camera/, beside addon/): the wheels of
requirements-camera.txt and mediapipe for that platform as PyPI publishes them (resolved beside
the numpy of that target's bpy, which Blender bundles and the zip leaves out), and the hand model
with its notice from python/handsculpt/data (scripts/setup builds them). It is about 100-120 MB
against HandSculpt's 1 MB (at most CAMERA_LIMIT), so it is kept out of the main zip, whose
handsculpt wheel leaves the model out too. Built where the model exists; --no-camera skips it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import cross_wheels  # noqa: E402  (scripts/ is not a package)
import extension_checks  # noqa: E402


@dataclasses.dataclass(frozen=True)
class Target:
    python: str                  # the CPython Blender embeds
    venv: str                    # the environment scripts/setup makes for it
    blender_min: str             # first Blender release embedding it (manifest: inclusive)
    blender_max: str | None      # first release that does not (manifest: exclusive)
    label: str                   # what the zip's name says it covers
    # The bpy releases its zip is installed into by the tests (scripts/blender-versions): the
    # first release it claims, each LTS, the newest.
    tested: tuple[str, ...] = ()

    @property
    def tag(self) -> str:
        return "cp" + self.python.replace(".", "")

    def on(self, platform: str) -> "Target":
        """This target as it is on `platform`: Intel Macs stop at Blender 4.5 LTS."""
        if platform == "macos-x64" and self.python == "3.11":
            return dataclasses.replace(self, blender_max="5.0.0", label="blender4.2-4.5")
        return self


TARGETS = {
    "3.11": Target("3.11", ".venv", "4.2.0", "5.1.0", "blender4.2-5.0",
                   ("4.2.0", "4.2.23", "4.5.17", "5.0.1")),
    "3.13": Target("3.13", ".venv-3.13", "5.1.0", None, "blender5.1-and-later",
                   ("5.1.2", "5.2.4", "5.3.1")),
}
# Blender's platforms, each with the Pythons its zips are built for: the machine's own (the wheel
# pip builds here), then the ones scripts/cross_wheels.py builds with zig.
HOST = "linux-x64"
PLATFORMS = {HOST: tuple(TARGETS),
             **{name: p.pythons for name, p in cross_wheels.PLATFORMS.items()}}
# Linux wheels must load on glibc 2.28 (RHEL 8, Debian 10+, Ubuntu 18.10+: Blender's own floor).
MANYLINUX = "manylinux_2_28"
MAX_GLIBC = (2, 28)
MAX_GLIBCXX = (3, 4, 25)
DEPENDENCIES = ("pyserial", "python-osc", "websockets")
MARKER = "# BUILD-EXTENSION: wheels and platforms"
# The camera zip: its sources, its requirements, the model files it carries.
CAMERA_SOURCES = ROOT / "addon_camera"
CAMERA_REQUIREMENTS = ROOT / "requirements-camera.txt"
MEDIAPIPE = "mediapipe==1.2.3"
MODEL_DIR = ROOT / "python" / "handsculpt" / "data"
# The model and its notice (scripts/build_hand_model.py writes both).
MODEL_FILES = ("hand_landmarker.task", "hand_landmarker.task.NOTICE")
# Where the handsculpt wheel would pick them up as package data (pyproject's sdist.include).
MODEL_IN_WHEEL = cross_wheels.MODEL_IN_WHEEL
# The wheel platform tags pip may choose for the camera's wheels of each platform (pip wants the
# tags spelled out: the oldest to the newest deployment target, universal2 too on macOS).
_MAC = [f"{major}_0" for major in range(11, 16)]
CAMERA_PLATFORMS = {
    "linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"),
    "windows-x64": ("win_amd64",),
    "macos-arm64": tuple(f"macosx_{v}_{arch}" for v in ["10_9", *_MAC]
                         for arch in ("arm64", "universal2")),
}
# Platforms without a camera zip, and why: pip finds no mediapipe 1.2.3 (the version the Camera
# source is built and tested on) for Intel Macs; its last macOS x86-64 wheel is 0.10.21.
NO_CAMERA = {"macos-x64": "mediapipe publishes no Intel-Mac (macOS x86-64) wheel of "
                          f"{MEDIAPIPE} (its last one is 0.10.21)"}
# Each camera zip's upload limit (extensions.blender.org's last stated limit per upload).
CAMERA_LIMIT = 300_000_000


def fail(message: str) -> None:
    print(f"build-extension: {message}", file=sys.stderr)
    sys.exit(1)


def say(message: str) -> None:
    print(f"build-extension: {message}", flush=True)


def run(*cmd, quiet: bool = False, **kw) -> subprocess.CompletedProcess:
    """Runs cmd, failing the build if it fails; quiet: its output is shown only then."""
    args = [str(c) for c in cmd]
    if not quiet:
        return subprocess.run(args, check=True, **kw)
    done = subprocess.run(args, capture_output=True, text=True, **kw)
    if done.returncode != 0:
        fail(f"{' '.join(args)} failed ({done.returncode}):\n{done.stdout}{done.stderr}")
    return done


def python_of(target: Target) -> Path:
    python = ROOT / target.venv / "bin" / "python"
    if not python.exists():
        fail(f"no {python}; run scripts/setup {target.python} first")
    return python


def build_wheel(target: Target, work: Path) -> Path:
    python = python_of(target)
    repaired = work / "wheels"
    shutil.rmtree(repaired, ignore_errors=True)
    repaired.mkdir(parents=True)
    say(f"building the handsculpt wheel for CPython {target.python}")
    try:
        wheel = cross_wheels.project_wheel(target.python, work / "raw")
    except cross_wheels.CrossError as error:
        fail(str(error))
    if sys.platform.startswith("linux"):
        say(f"auditwheel: {wheel.name} -> {MANYLINUX}")
        run(python, "-m", "auditwheel", "repair", "--plat", f"{MANYLINUX}_x86_64",
            "-w", repaired, wheel, quiet=True,
            env=dict(os.environ, PATH=f"{python.parent}{os.pathsep}{os.environ.get('PATH', '')}"))
        (wheel,) = repaired.glob("handsculpt-*.whl")
        extension_checks.check_linux_wheel(python, wheel, MANYLINUX, MAX_GLIBC, MAX_GLIBCXX)
    else:
        shutil.copy2(wheel, repaired / wheel.name)
        wheel = repaired / wheel.name
    if f"-{target.tag}-{target.tag}-" not in wheel.name:
        fail(f"{wheel.name}: expected a {target.tag} wheel")
    with zipfile.ZipFile(wheel) as zf:
        model = [n for n in zf.namelist() if n.startswith("handsculpt/data/hand_landmarker")]
    if model:
        fail(f"{wheel.name} holds {model}: the model is for the camera zip only")
    return wheel


def fetch_dependencies(target: Target, into: Path) -> list[Path]:
    python = python_of(target)
    version_of = "import sys, importlib.metadata as m; print(m.version(sys.argv[1]))"
    pins = [name + "==" + subprocess.check_output([python, "-c", version_of, name],
                                                  text=True).strip()
            for name in DEPENDENCIES]
    run(python, "-m", "pip", "download", "-q", "--disable-pip-version-check", "--no-deps",
        "--only-binary=:all:", "--python-version", target.python, "--implementation", "py",
        "--abi", "none", "--platform", "any", "-d", into, *pins)
    return sorted(into.glob("*.whl"))


def fetch_camera_wheels(target: Target, into: Path, platform: str) -> list[Path]:
    """The camera's wheels for target's Python on `platform`: requirements-camera.txt resolved
    with that environment's numpy pinned (Blender bundles numpy: its wheel is dropped), then
    mediapipe without its declared requirements (as scripts/setup installs it). All as PyPI
    publishes them."""
    python = python_of(target)
    shutil.rmtree(into, ignore_errors=True)
    into.mkdir(parents=True)
    numpy = subprocess.check_output([python, "-c", "import numpy; print(numpy.__version__)"],
                                    text=True).strip()
    common = ["-m", "pip", "download", "-q", "--disable-pip-version-check",
              "--only-binary=:all:", "--python-version", target.python,
              *[f"--platform={p}" for p in CAMERA_PLATFORMS[platform]], "-d", into]
    say(f"fetching the camera's wheels for {platform}, CPython {target.python}, beside numpy "
        f"{numpy}")
    run(python, *common, "-r", CAMERA_REQUIREMENTS, f"numpy=={numpy}", quiet=True)
    run(python, *common, "--no-deps", MEDIAPIPE, quiet=True)
    for wheel in into.glob("numpy-*.whl"):
        wheel.unlink()
    return sorted(into.glob("*.whl"))


def copy_sources(source: Path, stage_dir: Path) -> None:
    """source's files into stage_dir, without caches and hidden files."""
    shutil.rmtree(stage_dir, ignore_errors=True)
    for path in sorted(source.rglob("*")):
        rel = path.relative_to(source)
        if path.is_dir() or "__pycache__" in rel.parts or path.suffix == ".pyc" or \
                any(p.startswith(".") for p in rel.parts):
            continue
        dest = stage_dir / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, dest)


def stage(target: Target, wheels: list[Path], stage_dir: Path, version: str, platform: str,
          source: Path = ROOT / "addon") -> dict:
    """source (default addon/; the camera zip's: addon_camera/) and the wheels in stage_dir,
    with the manifest filled in for `platform`; returns the manifest."""
    copy_sources(source, stage_dir)
    (stage_dir / "wheels").mkdir()
    for wheel in wheels:
        shutil.copy2(wheel, stage_dir / "wheels" / wheel.name)

    manifest_path = stage_dir / "blender_manifest.toml"
    text = manifest_path.read_text(encoding="utf-8")
    manifest = tomllib.loads(text)
    where = (source / "blender_manifest.toml").relative_to(ROOT)
    if manifest.get("version") != version:
        fail(f"{where} has version {manifest.get('version')!r}, "
             f"pyproject.toml {version!r}: make them agree")
    if MARKER not in text:
        fail(f"{where} lacks the line {MARKER!r} where wheels go")
    if re.search(r"^(wheels|platforms|blender_version_max)\s*=", text, flags=re.M):
        fail(f"{where} sets wheels, platforms or blender_version_max: leave them to the build")
    names = sorted(w.name for w in wheels)
    for name in names:
        covers = extension_checks.blender_platforms([name])
        if covers and platform not in covers:
            fail(f"{name} is for {', '.join(covers)}, not {platform}")
    if not extension_checks.blender_platforms(names):
        fail(f"no compiled wheel for {platform} among {names}")
    # Only this zip's platform, even where a wheel is universal2 (both Macs).
    platforms = [platform]
    generated = ["wheels = [", *[f'  "./wheels/{n}",' for n in names], "]",
                 "platforms = [" + ", ".join(json.dumps(p) for p in platforms) + "]"]
    if target.blender_max:
        generated.append(f'blender_version_max = "{target.blender_max}"')
    text = text.replace(MARKER, "\n".join(generated))
    text, count = re.subn(r'^blender_version_min\s*=.*$',
                          f'blender_version_min = "{target.blender_min}"', text, flags=re.M)
    if count != 1:
        fail(f"{where}: expected one blender_version_min line")
    manifest_path.write_text(text, encoding="utf-8")
    return tomllib.loads(text)


def blender_ext_tool(python: Path) -> tuple[str, str | None, str] | None:
    """Blender's extension CLI and its tag list, from the bpy module of `python`."""
    code = ("import bpy, os; s = bpy.utils.system_resource('SCRIPTS'); "
            "print(os.path.join(s, 'addons_core', 'bl_pkg', 'cli', 'blender_ext.py')); "
            "print(os.path.join(s, 'modules', '_bpy_internal', 'extensions', 'tags.py')); "
            "print(bpy.app.version_string)")
    out = subprocess.run([python, "-c", code], capture_output=True, text=True)
    lines = [line for line in out.stdout.splitlines() if line.strip()]
    if out.returncode != 0 or len(lines) < 3 or not os.path.isfile(lines[-3]):
        return None
    tags = lines[-2] if os.path.isfile(lines[-2]) else None
    return lines[-3], tags, lines[-1]


def validators() -> list[tuple[Path, str, str | None, str]]:
    """(python, blender_ext.py, tags.py, Blender version) of every environment's bpy, oldest
    Blender first."""
    found = []
    for target in TARGETS.values():
        python = ROOT / target.venv / "bin" / "python"
        tool = blender_ext_tool(python) if python.exists() else None
        if tool is not None:
            found.append((python, *tool))
    return sorted(found, key=lambda v: tuple(int(x) for x in re.findall(r"\d+", v[3])[:3]))


def build_zip(stage_dir: Path, zip_path: Path) -> None:
    tools = [] if os.environ.get("BUILD_EXTENSION_VALIDATOR") == "python" else validators()
    if zip_path.exists():
        zip_path.unlink()
    if tools:
        python, tool, tags, blender = tools[-1]          # the newest Blender builds it
        say(f"building {zip_path.name} with Blender {blender}'s extension tool")
        tag_args = [f"--valid-tags={tags}"] if tags else []
        run(python, tool, "build", "--source-dir", stage_dir, "--output-filepath", zip_path,
            *tag_args, quiet=True)
        for python, tool, tags, blender in (tools[0], tools[-1]) if len(tools) > 1 else tools:
            say(f"validating {zip_path.name} with Blender {blender}'s validator")
            tag_args = [f"--valid-tags={tags}"] if tags else []
            run(python, tool, "validate", zip_path, *tag_args, quiet=True)
    else:
        say("Blender's extension validator is not available here (no bpy module with "
            "Blender's scripts): zipping, then running the validator's checks in Python")
        extension_checks.write_zip(stage_dir, zip_path)
    errors = extension_checks.check_zip(zip_path)
    if errors:
        fail(f"{zip_path.name} is not valid:\n  " + "\n  ".join(errors))


def model_files() -> list[Path] | None:
    """The model and its notice from python/handsculpt/data, or None when either is missing."""
    files = [MODEL_DIR / name for name in MODEL_FILES]
    return files if all(f.is_file() for f in files) else None


def build_camera_zip(target: Target, work: Path, dist: Path, version: str, span: str,
                     platform: str) -> None:
    """dist/handsculpt_camera-<version>-<range>-<platform>.zip: addon_camera/, the
    camera's wheels and the model with its notice."""
    if platform in NO_CAMERA:
        say(f"no camera zip for {platform}: {NO_CAMERA[platform]}")
        suffix = platform.replace("-", "_")
        (dist / f"handsculpt_camera-{version}-{target.label}-{suffix}.zip").unlink(missing_ok=True)
        return
    model = model_files()
    if model is None:
        say(f"no hand model and notice in {MODEL_DIR.relative_to(ROOT)} (scripts/setup builds "
            "them with scripts/build_hand_model.py): the camera zip is skipped")
        return
    wheels = fetch_camera_wheels(target, work / "camera-wheels", platform)
    stage_dir = work / "handsculpt_camera"
    manifest = stage(target, wheels, stage_dir, version, platform, source=CAMERA_SOURCES)
    for path in model:
        shutil.copy2(path, stage_dir / path.name)
    suffix = "-".join(p.replace("-", "_") for p in manifest["platforms"])
    zip_path = dist / f"handsculpt_camera-{version}-{target.label}-{suffix}.zip"
    build_zip(stage_dir, zip_path)
    if zip_path.stat().st_size >= CAMERA_LIMIT:
        fail(f"{zip_path.name} is {zip_path.stat().st_size / 1e6:.1f} MB, over the "
             f"{CAMERA_LIMIT / 1e6:.0f} MB an upload may be")
    say(f"{shown(zip_path)} ({zip_path.stat().st_size / 1e6:.1f} MB): the camera "
        f"part for Blender {span}; {', '.join(p.name for p in model)}; wheels "
        f"{', '.join(w.name for w in wheels)}")


def sources() -> list[Path]:
    """The files the zips are built from: a zip older than the newest of them is stale (the
    tests rebuild it then)."""
    return [*(ROOT / "addon").rglob("*.py"), *(ROOT / "addon").rglob("*.toml"),
            *(ROOT / "addon_camera").glob("*"),
            *(ROOT / "python" / "handsculpt").rglob("*.py"), *(ROOT / "cpp").rglob("*.*"),
            ROOT / "CMakeLists.txt", ROOT / "pyproject.toml", *(ROOT / "cmake").rglob("*.*"),
            *(ROOT / "scripts").glob("*.py"), ROOT / "scripts" / "build-extension",
            ROOT / "requirements-camera.txt"]


def shown(path: Path) -> Path:
    return path.relative_to(ROOT) if path.is_relative_to(ROOT) else path


def given_wheel(wheels_dir: Path, target: Target, platform: str) -> Path:
    """The handsculpt wheel for target's Python and `platform` in wheels_dir (--wheels)."""
    found = [w for w in sorted(wheels_dir.glob(f"handsculpt-*-{target.tag}-{target.tag}-*.whl"))
             if platform in extension_checks.blender_platforms([w.name])]
    if len(found) != 1:
        fail(f"{wheels_dir}: expected one handsculpt {target.tag} wheel for {platform}, found "
             f"{[w.name for w in found] or 'none'}")
    return found[0]


def platform_wheel(target: Target, platform: str, built: Path, linux: Path | None,
                   wheels_dir: Path | None) -> Path:
    """The handsculpt wheel of `platform`: from --wheels, else this machine's own (copied into
    `built`), else built into `built` by cross_wheels from the Linux wheel's Python files.
    `built` (dist/wheels) is where the wine and structure tests find the wheels the zips hold."""
    if wheels_dir is not None:
        return given_wheel(wheels_dir, target, platform)
    built.mkdir(parents=True, exist_ok=True)
    if platform == HOST:
        for old in built.glob(f"handsculpt-*-{target.tag}-{target.tag}-manylinux*.whl"):
            old.unlink()
        return Path(shutil.copy2(linux, built / linux.name))
    try:
        return cross_wheels.build_wheel(platform, target.python, built, base=linux)
    except cross_wheels.CrossError as error:
        fail(str(error))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pythons", nargs="*", default=list(TARGETS), choices=list(TARGETS),
                        help="the Pythons to build for (default: all)")
    parser.add_argument("--platform", action="append", choices=list(PLATFORMS),
                        help="a Blender platform to build zips for (repeatable; default: all)")
    parser.add_argument("--wheels", type=Path, metavar="DIR",
                        help="take the handsculpt wheels from DIR (e.g. downloaded from PyPI) "
                             "instead of building them")
    parser.add_argument("--dist", type=Path, default=ROOT / "dist", metavar="DIR",
                        help="where the zips go (default: dist/)")
    parser.add_argument("--tested", action="store_true",
                        help="print the bpy releases the zips of these Pythons are tested on")
    parser.add_argument("--no-camera", dest="camera", action="store_false",
                        help="skip the camera zips (dist/handsculpt_camera-...)")
    args = parser.parse_args()
    if args.tested:
        for name in args.pythons:
            print("\n".join(TARGETS[name].tested))
        return
    if args.wheels is not None and not args.wheels.is_dir():
        parser.error(f"--wheels {args.wheels}: no such folder")
    platforms = args.platform or list(PLATFORMS)
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    dist = args.dist.resolve()
    dist.mkdir(parents=True, exist_ok=True)
    for name in args.pythons:
        base = TARGETS[name]
        chosen = [p for p in platforms if name in PLATFORMS[p]]
        if not chosen:
            continue
        root = ROOT / "build" / "extension" / base.tag
        linux = None if args.wheels else build_wheel(base, root)
        deps = fetch_dependencies(base, root / "deps")
        for platform in chosen:
            target = base.on(platform)
            work = root / platform
            wheel = platform_wheel(target, platform, dist / "wheels", linux, args.wheels)
            wheels = sorted({wheel, *deps})
            stage_dir = work / "handsculpt"
            manifest = stage(target, wheels, stage_dir, version, platform)
            zip_path = dist / f"handsculpt-{version}-{target.label}-{platform.replace('-', '_')}.zip"
            build_zip(stage_dir, zip_path)
            span = f"{target.blender_min} to before {target.blender_max}" if target.blender_max \
                else f"{target.blender_min} and later"
            say(f"{shown(zip_path)} ({zip_path.stat().st_size / 1e6:.1f} MB): Blender "
                f"{span} (CPython {target.python}), {', '.join(manifest['platforms'])}; wheels "
                f"{', '.join(w.name for w in wheels)}")
            if args.camera:
                build_camera_zip(target, work, dist, version, span, platform)
    say("install a zip in Blender with Edit > Preferences > Get Extensions > Install from Disk "
        "(the camera zip beside the HandSculpt one, for the Camera source)")


if __name__ == "__main__":
    main()
