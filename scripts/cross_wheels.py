"""Builds HandSculpt's wheels for Windows x64 and macOS (arm64, x86-64) on Linux, with zig.

    python scripts/cross_wheels.py [--platform P ...] [--python 3.11 ...] [--out DIR]

For each platform and Python (PLATFORMS):

1. CPython's headers for that minor version, from the environment scripts/setup made for it
   (.venv, .venv-3.13), with pyconfig.h replaced by the target's (cmake/cross/pyconfig-*.h:
   the headers are the same on every platform, pyconfig.h is not);
2. on Windows, an import library for python3X.dll, made from the exports of the DLL of python.org's
   embeddable CPython (scripts/windows_python.py fetches and caches it) with `zig dlltool`;
3. the module compiled and linked by CMake with cmake/cross/zig-cross.cmake (zig's clang, libc++
   linked statically, the x86-64 kernels dispatched by CPU as on Linux) in build/cross/<tag>/;
4. the wheel: the pure-Python files and metadata of the project's Linux wheel for the same
   Python (project_wheel: pip, as for the Linux zips; or the one given with --base), with the
   module swapped for the target's, the WHEEL tag and the RECORD rewritten.

scripts/build_extension.py makes the Blender extension zips of every platform from these wheels.
Releases come from native builds instead (.github/workflows/release.yml): Blender asks for
wheels as PyPI has them.
"""

from __future__ import annotations

import argparse
import base64
import csv
import dataclasses
import hashlib
import io
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import windows_python  # noqa: E402  (scripts/ is not a package)


@dataclasses.dataclass(frozen=True)
class Platform:
    name: str              # Blender's platform name
    zig_target: str        # what zig builds for (the deployment target inside, on macOS)
    wheel_platform: str    # the wheel tag's platform part
    pyconfig: str          # cmake/cross/<this>
    pythons: tuple[str, ...]

    def suffix(self, python: str) -> str:
        """The extension module's file name suffix CPython looks for on this platform."""
        digits = python.replace(".", "")
        if self.name.startswith("windows"):
            return f".cp{digits}-win_amd64.pyd"
        return f".cpython-{digits}-darwin.so"

    def soabi(self, python: str) -> str:
        return self.suffix(python)[1:].rsplit(".", 1)[0]


PLATFORMS = {
    p.name: p for p in (
        Platform("windows-x64", "x86_64-windows-gnu", "win_amd64", "pyconfig-windows.h",
                 ("3.11", "3.13")),
        Platform("macos-arm64", "aarch64-macos.11.0", "macosx_11_0_arm64", "pyconfig-macos.h",
                 ("3.11", "3.13")),
        # Intel Macs stop at Blender 4.5 LTS (CPython 3.11): docs/platforms.md.
        Platform("macos-x64", "x86_64-macos.10.15", "macosx_10_15_x86_64", "pyconfig-macos.h",
                 ("3.11",)),
    )
}
# The environment scripts/setup makes for each Python: its headers and build tools.
VENVS = {"3.11": ".venv", "3.13": ".venv-3.13"}
# Python's own modules under handsculpt/ that a wheel must not carry over from Linux.
LINUX_MODULE = re.compile(r"^handsculpt/_core\.cpython-\d+-[^/]*linux[^/]*\.so$")


def say(message: str) -> None:
    print(f"cross-wheels: {message}", flush=True)


class CrossError(RuntimeError):
    pass


def run(args: list, cwd: Path | None = None) -> None:
    done = subprocess.run([str(a) for a in args], cwd=cwd, capture_output=True, text=True)
    if done.returncode != 0:
        raise CrossError(f"{' '.join(map(str, args))} failed ({done.returncode}):\n"
                         f"{done.stdout[-4000:]}{done.stderr[-4000:]}")


def venv_python(python: str) -> Path:
    path = ROOT / VENVS[python] / "bin" / "python"
    if not path.exists():
        raise CrossError(f"no {path.relative_to(ROOT)}; run scripts/setup {python} first")
    return path


def query(python: Path, code: str) -> str:
    return subprocess.check_output([python, "-c", code], text=True).strip()


def zig_binary() -> Path:
    zig = query(venv_python("3.11") if (ROOT / VENVS["3.11"]).exists() else venv_python("3.13"),
                "import os, ziglang; print(os.path.join(os.path.dirname(ziglang.__file__), 'zig'))")
    return Path(zig)


def stage_headers(platform: Platform, python: str, into: Path) -> Path:
    """CPython `python`'s headers with the target's pyconfig.h, in into/python3.X/."""
    host = venv_python(python)
    include = Path(query(host, "import sysconfig; print(sysconfig.get_paths()['include'])"))
    if not (include / "Python.h").is_file():
        raise CrossError(f"{include}: no Python.h (CPython {python}'s headers)")
    dest = into / f"python{python}"
    shutil.rmtree(dest, ignore_errors=True)
    shutil.copytree(include, dest, ignore=shutil.ignore_patterns("pyconfig.h"))
    shutil.copy2(ROOT / "cmake" / "cross" / platform.pyconfig, dest / "pyconfig.h")
    return dest


def import_library(python: str, into: Path, zig: Path) -> Path:
    """lib/libpython3X.a: the import library of the embeddable CPython's python3X.dll, from the
    DLL's own export table (data exports marked DATA: they are reached through __imp_ only).

    The DLL is copied beside it: CMake's FindPython takes a Python_LIBRARY with no DLL found
    next to it for a static libpython, and then links the host's python3.X-config --libs
    (-ldl -lm, which no Windows linker has) whenever a config tool is on PATH, as pyenv puts
    one there for the processes it starts."""
    import pefile  # noqa: PLC0415  (only the Windows build needs it)

    digits = python.replace(".", "")
    dll = windows_python.embed_python(python) / f"python{digits}.dll"
    pe = pefile.PE(str(dll), fast_load=True)
    pe.parse_data_directories(
        directories=[pefile.DIRECTORY_ENTRY["IMAGE_DIRECTORY_ENTRY_EXPORT"]])
    executable = pefile.SECTION_CHARACTERISTICS["IMAGE_SCN_MEM_EXECUTE"]
    lines = [f"LIBRARY python{digits}.dll", "EXPORTS"]
    for symbol in pe.DIRECTORY_ENTRY_EXPORT.symbols:
        if not symbol.name:
            continue
        section = pe.get_section_by_rva(symbol.address)
        data = section is None or not section.Characteristics & executable
        lines.append(symbol.name.decode("ascii") + (" DATA" if data else ""))
    if len(lines) < 1000:
        raise CrossError(f"{dll}: only {len(lines) - 2} exports; is it CPython's DLL?")
    into.mkdir(parents=True, exist_ok=True)
    definition = into / f"python{digits}.def"
    definition.write_text("\n".join(lines) + "\n", encoding="ascii")
    library = into / f"libpython{digits}.a"
    run([zig, "dlltool", "-d", definition, "-l", library, "-m", "i386:x86-64"])
    shutil.copy2(dll, into / dll.name)
    return library


def configure_module(platform: Platform, python: str, work: Path) -> Path:
    """The target's build folder, work/build, configured by CMake (the zig toolchain, the
    staged headers, on Windows the import library): the folder to build _core in."""
    zig = zig_binary()
    host = venv_python(python)
    headers = stage_headers(platform, python, work / "include")
    defines = {
        "CMAKE_TOOLCHAIN_FILE": ROOT / "cmake" / "cross" / "zig-cross.cmake",
        "HANDSCULPT_TARGET": platform.zig_target,
        "HANDSCULPT_ZIG": zig,
        "HANDSCULPT_PYTHON": "ON",
        "Python_INCLUDE_DIR": headers,
        "Python_SOABI": platform.soabi(python),
        "pybind11_DIR": query(host, "import pybind11; print(pybind11.get_cmake_dir())"),
        "CMAKE_BUILD_TYPE": "Release",
    }
    if platform.name.startswith("windows"):
        defines["Python_LIBRARY"] = import_library(python, work / "lib", zig)
    glm = Path("/usr/share/cmake/glm")
    if glm.is_dir():  # Debian's libglm-dev; header-only, the same for every target
        defines["glm_DIR"] = glm
    bin_dir = host.parent
    cmake, ninja = bin_dir / "cmake", bin_dir / "ninja"
    build = work / "build"
    shown = build.relative_to(ROOT) if build.is_relative_to(ROOT) else build
    say(f"{platform.name} CPython {python}: building the core in {shown}")
    run([cmake, "-S", ROOT, "-B", build, "-G", "Ninja", f"-DCMAKE_MAKE_PROGRAM={ninja}",
         *[f"-D{k}={v}" for k, v in defines.items()]])
    return build


def build_module(platform: Platform, python: str, work: Path, jobs: int = 2) -> Path:
    """The target's _core module, built in work/ (incrementally on a rerun)."""
    build = configure_module(platform, python, work)
    ninja = venv_python(python).parent / "ninja"
    run([ninja, "-C", build, f"-j{jobs}", "_core"])
    module = build / f"_core{platform.suffix(python)}"
    if not module.is_file():
        raise CrossError(f"the build wrote no {module}")
    return module


def record_line(name: str, data: bytes) -> list[str]:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return [name, f"sha256={digest}", str(len(data))]


def assemble_wheel(base: Path, module: Path, platform: Platform, python: str,
                   out_dir: Path) -> Path:
    """base (the Linux wheel of the same Python) with its module replaced by `module`, tagged
    for `platform`."""
    digits = python.replace(".", "")
    tag = f"cp{digits}-cp{digits}-{platform.wheel_platform}"
    match = re.match(r"^(?P<dist>[^-]+)-(?P<version>[^-]+)-cp(?P<py>\d+)-", base.name)
    if not match or match["py"] != digits:
        raise CrossError(f"{base.name}: not a cp{digits} wheel of handsculpt")
    name = f"{match['dist']}-{match['version']}-{tag}.whl"
    dist_info = f"{match['dist']}-{match['version']}.dist-info"
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / name
    entries: list[tuple[str, bytes]] = []
    replaced = 0
    with zipfile.ZipFile(base) as zf:
        for info in zf.infolist():
            if info.is_dir() or info.filename in (f"{dist_info}/RECORD", f"{dist_info}/WHEEL"):
                continue
            if LINUX_MODULE.match(info.filename):
                replaced += 1
                continue
            if info.filename.startswith(f"{match['dist']}.libs/"):
                continue  # auditwheel's grafted Linux libraries (none today)
            entries.append((info.filename, zf.read(info)))
        wheel_meta = zf.read(f"{dist_info}/WHEEL").decode("utf-8")
    if replaced != 1:
        raise CrossError(f"{base.name}: expected one Linux _core module, found {replaced}")
    entries.append((f"handsculpt/{module.name}", module.read_bytes()))
    lines = [line for line in wheel_meta.splitlines() if not line.startswith("Tag:")]
    lines = [line for line in lines if line.strip()] + [f"Tag: {tag}"]
    entries.append((f"{dist_info}/WHEEL", ("\n".join(lines) + "\n").encode("utf-8")))
    record = io.StringIO()
    writer = csv.writer(record, lineterminator="\n")
    for filename, data in entries:
        writer.writerow(record_line(filename, data))
    writer.writerow([f"{dist_info}/RECORD", "", ""])
    entries.append((f"{dist_info}/RECORD", record.getvalue().encode("utf-8")))
    partial = target.with_name(target.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
        for filename, data in entries:
            info = zipfile.ZipInfo(filename, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, data)
    with open(partial, "rb") as f:
        os.fsync(f.fileno())
    os.replace(partial, target)
    return target


# The hand model belongs to the camera zip, not to every HandSculpt install (pyproject.toml's
# sdist.include would otherwise put it into the wheel).
MODEL_IN_WHEEL = ("handsculpt/data/hand_landmarker.task*",)


def project_wheel(python: str, out_dir: Path) -> Path:
    """The project's wheel for this machine (Linux) and CPython `python`, built by pip with that
    environment's build tools (no isolation: the incremental build folder under build/ is
    reused), without the hand model. Returns the wheel written into out_dir (emptied first)."""
    host = venv_python(python)
    shutil.rmtree(out_dir, ignore_errors=True)
    out_dir.mkdir(parents=True)
    run([host, "-m", "pip", "wheel", "-q", "--disable-pip-version-check", "--no-deps",
         "--no-build-isolation", "-C", "wheel.exclude=" + ";".join(MODEL_IN_WHEEL),
         "-w", out_dir, ROOT])
    (wheel,) = out_dir.glob("handsculpt-*.whl")
    return wheel


def build_wheel(platform: str, python: str, out_dir: Path, base: Path | None = None) -> Path:
    """The wheel of `platform` (PLATFORMS) for CPython `python`, written into out_dir."""
    if platform not in PLATFORMS:
        raise CrossError(f"unknown platform {platform!r}; known: {', '.join(PLATFORMS)}")
    plat = PLATFORMS[platform]
    if python not in plat.pythons:
        raise CrossError(f"{platform} is built for CPython {', '.join(plat.pythons)}, "
                         f"not {python}")
    digits = python.replace(".", "")
    module = build_module(plat, python, ROOT / "build" / "cross" / f"cp{digits}-{plat.name}")
    if base is None:
        base = project_wheel(python, ROOT / "build" / "cross" / f"cp{digits}-linux")
    wheel = assemble_wheel(base, module, plat, python, out_dir)
    say(f"{wheel.name} ({wheel.stat().st_size / 1e6:.1f} MB)")
    return wheel


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platform", action="append", choices=list(PLATFORMS),
                        help="a platform to build (repeatable; default: all)")
    parser.add_argument("--python", action="append", choices=list(VENVS),
                        help="a Python to build for (repeatable; default: each platform's)")
    parser.add_argument("--out", type=Path, default=ROOT / "dist" / "wheels",
                        help="where the wheels go (default: dist/wheels)")
    parser.add_argument("--base", type=Path, action="append", default=[],
                        help="the Linux wheel to take the Python files from (one per Python; "
                             "default: built with pip)")
    args = parser.parse_args()
    bases = {}
    for wheel in args.base:
        found = re.search(r"-cp(3)(\d+)-", wheel.name)
        if not found:
            parser.error(f"--base {wheel}: not a CPython wheel")
        bases[f"{found[1]}.{found[2]}"] = wheel
    try:
        for platform in args.platform or list(PLATFORMS):
            for python in args.python or PLATFORMS[platform].pythons:
                if python in PLATFORMS[platform].pythons:
                    build_wheel(platform, python, args.out, bases.get(python))
    except CrossError as error:
        print(f"cross-wheels: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
