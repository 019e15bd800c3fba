"""The built wheels checked by their structure (scripts/check_wheels.py), and each of its rules
shown failing on a wheel made to break it.

The wheels are those in dist/wheels/ (or $HANDSCULPT_WHEELS): every one found must pass, and the
macOS ones must be there, since no Mac runs here to check them otherwise. The bad wheels hold
small C modules that zig builds in a few hundred milliseconds (`zig build-lib` without
compiler-rt, which `zig cc` would first build for each new target, for about 20 s each).
"""

from __future__ import annotations

import base64
import csv
import hashlib
import io
import itertools
import os
import struct
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
import ziglang

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import check_wheels  # noqa: E402  (scripts/ is not a package)
import cross_wheels  # noqa: E402

VERSION = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
WHEELS = Path(os.environ.get("HANDSCULPT_WHEELS", ROOT / "dist" / "wheels"))
ZIG = Path(ziglang.__file__).parent / "zig"

# --- the built wheels -------------------------------------------------------------------------

MACOS = [(p, python) for p in cross_wheels.PLATFORMS.values() if p.name.startswith("macos")
         for python in p.pythons]


@pytest.mark.parametrize("platform,python", MACOS,
                         ids=[f"{p.name}-cp{py.replace('.', '')}" for p, py in MACOS])
def test_macos_wheel_is_built(platform, python):
    digits = python.replace(".", "")
    name = f"handsculpt-{VERSION}-cp{digits}-cp{digits}-{platform.wheel_platform}.whl"
    assert (WHEELS / name).is_file(), (
        f"{WHEELS / name} is missing; build it with `python scripts/cross_wheels.py "
        f"--platform {platform.name} --python {python} --out {WHEELS}`")


@pytest.mark.parametrize("wheel", sorted(WHEELS.glob("handsculpt-*.whl")), ids=lambda p: p.name)
def test_built_wheel_has_no_problems(wheel):
    assert check_wheels.check_wheel(wheel) == []


# --- wheels made to break one rule each -------------------------------------------------------

MAC_ARM = "cp311-cp311-macosx_11_0_arm64"
MAC_X64 = "cp311-cp311-macosx_10_15_x86_64"
MAC_UNIVERSAL = "cp311-cp311-macosx_11_0_universal2"
WIN = "cp311-cp311-win_amd64"
LINUX = "cp311-cp311-manylinux_2_28_x86_64"
MOD_MAC = "handsculpt/_core.cpython-311-darwin.so"
MOD_WIN = "handsculpt/_core.cp311-win_amd64.pyd"
MOD_LINUX = "handsculpt/_core.cpython-311-x86_64-linux-gnu.so"


class Builder:
    """Compiles small Python modules with zig into a folder of its own."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.count = itertools.count()

    def _zig(self, args: list) -> None:
        done = subprocess.run([ZIG, *map(str, args)], capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr

    def module(self, target: str, *, init: str = "_core", libs: tuple[str, ...] = (),
               python_dll: str = "python311.dll", rpaths: tuple[str, ...] = ()) -> bytes:
        """A module for zig's `target` whose PyInit_<init> calls PyModule_Create2 and one
        function from each library in libs (install names on macOS, DLL names on Windows),
        searching rpaths (macOS)."""
        work = self.folder / f"m{next(self.count)}"
        work.mkdir()
        windows = "windows" in target
        calls = [f"dep{i}" for i in range(len(libs))]
        source = ["void *PyModule_Create2(void *, int);", *(f"int {c}(void);" for c in calls),
                  f"{'__declspec(dllexport) ' if windows else ''}void *PyInit_{init}(void) "
                  f"{{ return PyModule_Create2(0, {' + '.join(f'{c}()' for c in calls) or 1}); }}"]
        inputs = [work / "m.c"]
        if windows:  # no C runtime linked: the DLL's entry point is ours
            machine = "arm64" if target.startswith("aarch64") else "i386:x86-64"
            source.append("int __stdcall _DllMainCRTStartup(void *h, unsigned r, void *p) "
                          "{ return 1; }")
            for dll, symbols in [(python_dll, ["PyModule_Create2"]),
                                 *((lib, [c]) for lib, c in zip(libs, calls))]:
                definition = work / f"{dll}.def"
                definition.write_text(f"LIBRARY {dll}\nEXPORTS\n" + "\n".join(symbols) + "\n")
                inputs.append(work / f"lib{dll}.a")
                self._zig(["dlltool", "-d", definition, "-l", inputs[-1], "-m", machine])
        else:  # macOS: a text stub per library, as the SDK's
            for i, (lib, call) in enumerate(zip(libs, calls)):
                inputs.append(work / f"lib{i}.tbd")
                inputs[-1].write_text(
                    "--- !tapi-tbd\ntbd-version: 4\ntargets: [ arm64-macos, x86_64-macos ]\n"
                    f"install-name: '{lib}'\nexports:\n  - targets: [ arm64-macos, x86_64-macos ]\n"
                    f"    symbols: [ _{call} ]\n...\n")
        inputs[0].write_text("\n".join(source) + "\n")
        out = work / "out.bin"
        self._zig(["build-lib", "-dynamic", "-OReleaseSmall", "-fno-compiler-rt", "-fno-ubsan-rt",
                   "-fallow-shlib-undefined", "-target", target,
                   *itertools.chain(*(("-rpath", r) for r in rpaths)), *inputs,
                   f"-femit-bin={out}"])
        return out.read_bytes()

    def unsigned(self, target: str) -> bytes:
        """A module for `target` with its code signature taken out."""
        fat = check_wheels.lief.MachO.parse(self.module(target))
        binary = fat.at(0)
        binary.remove_signature()
        out = self.folder / f"unsigned{next(self.count)}.bin"
        binary.write(str(out))
        return out.read_bytes()


def fat(*thin: bytes) -> bytes:
    """A universal Mach-O of the thin ones: the big-endian fat header, then each slice aligned
    to 2**14 (the page size of arm64 macOS)."""
    align = 14
    offset = 1 << align
    header = struct.pack(">II", 0xCAFEBABE, len(thin))
    body = b""
    for data in thin:
        cpu, subtype = struct.unpack("<ii", data[4:12])
        header += struct.pack(">iiIII", cpu, subtype, offset + len(body), len(data), align)
        body += data + b"\0" * (-len(data) % (1 << align))
    return header.ljust(offset, b"\0") + body


def record_line(name: str, data: bytes) -> list[str]:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return [name, f"sha256={digest}", str(len(data))]


def make_wheel(folder: Path, tag: str, members: dict[str, bytes], *, wheel_tag: str | None = None,
               edit_record=None) -> Path:
    """A wheel of `members` with handsculpt's metadata, tagged `tag` in its name and wheel_tag
    (default: the same) in its WHEEL file; edit_record(rows) may change RECORD's rows."""
    dist_info = "handsculpt-0.0.1.dist-info"
    files = {"handsculpt/__init__.py": b"from ._core import *\n", **members,
             f"{dist_info}/METADATA": b"Metadata-Version: 2.1\nName: handsculpt\nVersion: 0.0.1\n",
             f"{dist_info}/WHEEL": (f"Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: false\n"
                                    f"Tag: {wheel_tag or tag}\n").encode()}
    rows = [record_line(name, data) for name, data in files.items()]
    rows.append([f"{dist_info}/RECORD", "", ""])
    if edit_record:
        edit_record(rows)
    record = io.StringIO()
    csv.writer(record, lineterminator="\n").writerows(rows)
    files[f"{dist_info}/RECORD"] = record.getvalue().encode()
    path = folder / f"handsculpt-0.0.1-{tag}.whl"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in files.items():
            zf.writestr(name, data)
    return path


def wrong_hash(rows):
    rows[0][1] = "sha256=" + "A" * 43


def wrong_size(rows):
    rows[0][2] = str(int(rows[0][2]) + 1)


def unlisted(rows):
    del rows[0]


def stale(rows):
    rows.append(["handsculpt/gone.py", rows[0][1], rows[0][2]])


# id: (the wheel's tag, its members made by a Builder, the rules it breaks, make_wheel's options)
CASES = {
    "good-macos-arm64": (MAC_ARM, lambda b: {MOD_MAC: b.module("aarch64-macos.11.0")}, set(), {}),
    "good-macos-x86_64": (MAC_X64, lambda b: {MOD_MAC: b.module("x86_64-macos.10.15")}, set(), {}),
    "good-universal2": (MAC_UNIVERSAL, lambda b: {MOD_MAC: fat(
        b.module("aarch64-macos.11.0"), b.module("x86_64-macos.11.0"))}, set(), {}),
    "good-windows": (WIN, lambda b: {MOD_WIN: b.module(
        "x86_64-windows-gnu", libs=("KERNEL32.dll", "api-ms-win-crt-heap-l1-1-0.dll"))}, set(), {}),
    "good-linux": (LINUX, lambda b: {MOD_LINUX: b.module("x86_64-linux-gnu")}, set(), {}),
    "macos-13": (MAC_ARM, lambda b: {MOD_MAC: b.module("aarch64-macos.13.0")}, {"minos"}, {}),
    "macos-11.2-in-11.0-wheel": (
        MAC_ARM, lambda b: {MOD_MAC: b.module("aarch64-macos.11.2")}, {"minos"}, {}),
    "macos-11-in-10.15-wheel": (
        MAC_X64, lambda b: {MOD_MAC: b.module("x86_64-macos.11.0")}, {"minos"}, {}),
    "links-rpath-dylib": (MAC_ARM, lambda b: {MOD_MAC: b.module(
        "aarch64-macos.11.0", libs=("@rpath/libfoo.dylib",))}, {"repair"}, {}),
    "links-homebrew": (MAC_ARM, lambda b: {MOD_MAC: b.module(
        "aarch64-macos.11.0", libs=("/opt/homebrew/lib/libomp.dylib",))}, {"repair"}, {}),
    "links-dylib-in-wheel": (MAC_ARM, lambda b: {
        MOD_MAC: b.module("aarch64-macos.11.0", libs=("@loader_path/.dylibs/libfoo.dylib",)),
        "handsculpt/.dylibs/libfoo.dylib": b.module("aarch64-macos.11.0")}, {"system-libs"}, {}),
    "links-rpath-dylib-in-wheel": (MAC_ARM, lambda b: {
        MOD_MAC: b.module("aarch64-macos.11.0", libs=("@rpath/libfoo.dylib",),
                          rpaths=("/usr/local/lib", "@loader_path/.dylibs")),
        "handsculpt/.dylibs/libfoo.dylib": b.module("aarch64-macos.11.0")}, {"system-libs"}, {}),
    "links-libpython": (MAC_ARM, lambda b: {MOD_MAC: b.module(
        "aarch64-macos.11.0", libs=("/Library/Frameworks/Python.framework/Versions/3.11/Python",))},
        {"libpython"}, {}),
    "macos-no-pyinit": (
        MAC_ARM, lambda b: {MOD_MAC: b.module("aarch64-macos.11.0", init="other")}, {"export"}, {}),
    "x86_64-in-arm64-wheel": (
        MAC_ARM, lambda b: {MOD_MAC: b.module("x86_64-macos.11.0")}, {"arch"}, {}),
    "arm64-in-universal2-wheel": (
        MAC_UNIVERSAL, lambda b: {MOD_MAC: b.module("aarch64-macos.11.0")}, {"arch"}, {}),
    "arm64-unsigned": (MAC_ARM, lambda b: {MOD_MAC: b.unsigned("aarch64-macos.11.0")},
                       {"signature"}, {}),
    "linux-suffix-in-macos-wheel": (MAC_ARM, lambda b: {
        "handsculpt/_core.cpython-311-x86_64-linux-gnu.so": b.module("aarch64-macos.11.0")},
        {"suffix"}, {}),
    "elf-in-macos-wheel": (MAC_ARM, lambda b: {MOD_MAC: b.module("x86_64-linux-gnu")},
                           {"binary"}, {}),
    "pe-libstdcxx": (WIN, lambda b: {MOD_WIN: b.module(
        "x86_64-windows-gnu", libs=("libstdc++-6.dll",))}, {"cxx-runtime"}, {}),
    "pe-vcruntime": (WIN, lambda b: {MOD_WIN: b.module(
        "x86_64-windows-gnu", libs=("VCRUNTIME140.dll",))}, {"cxx-runtime"}, {}),
    "pe-python312-in-cp311-wheel": (WIN, lambda b: {MOD_WIN: b.module(
        "x86_64-windows-gnu", python_dll="python312.dll")}, {"python-dll"}, {}),
    "pe-other-dll": (WIN, lambda b: {MOD_WIN: b.module(
        "x86_64-windows-gnu", libs=("zlib1.dll",))}, {"system-dlls"}, {}),
    "pe-arm64-in-amd64-wheel": (WIN, lambda b: {MOD_WIN: b.module("aarch64-windows-gnu")},
                                {"arch"}, {}),
    "pe-no-pyinit": (WIN, lambda b: {MOD_WIN: b.module("x86_64-windows-gnu", init="other")},
                     {"export"}, {}),
    "pe-cp313-suffix-in-cp311-wheel": (WIN, lambda b: {
        "handsculpt/_core.cp313-win_amd64.pyd": b.module("x86_64-windows-gnu")}, {"suffix"}, {}),
    "elf-aarch64-in-x86_64-wheel": (LINUX, lambda b: {MOD_LINUX: b.module("aarch64-linux-gnu")},
                                    {"arch"}, {}),
    "no-module": (MAC_ARM, lambda b: {}, {"suffix"}, {}),
    "record-wrong-hash": (LINUX, lambda b: {MOD_LINUX: b.module("x86_64-linux-gnu")}, {"record"},
                          {"edit_record": wrong_hash}),
    "record-wrong-size": (LINUX, lambda b: {MOD_LINUX: b.module("x86_64-linux-gnu")}, {"record"},
                          {"edit_record": wrong_size}),
    "record-unlisted-member": (LINUX, lambda b: {MOD_LINUX: b.module("x86_64-linux-gnu")},
                               {"record"}, {"edit_record": unlisted}),
    "record-stale-line": (LINUX, lambda b: {MOD_LINUX: b.module("x86_64-linux-gnu")},
                          {"record"}, {"edit_record": stale}),
    "wheel-tag-not-the-name": (MAC_ARM, lambda b: {MOD_MAC: b.module("aarch64-macos.11.0")},
                               {"tag"}, {"wheel_tag": "cp311-cp311-macosx_11_0_x86_64"}),
}


@pytest.fixture(scope="module")
def builder(tmp_path_factory) -> Builder:
    return Builder(tmp_path_factory.mktemp("modules"))


def rules_of(problems: list[str]) -> set[str]:
    return {line.split(": ")[2] for line in problems}


@pytest.mark.parametrize("case", CASES)
def test_rule(case, builder, tmp_path):
    tag, members, broken, options = CASES[case]
    wheel = make_wheel(tmp_path, tag, members(builder), **options)
    problems = check_wheels.check_wheel(wheel)
    assert rules_of(problems) == broken, problems
    assert all(line.startswith(wheel.name + ": ") for line in problems)


def test_every_rule_is_shown_failing():
    shown = set().union(*(broken for _, _, broken, _ in CASES.values()))
    assert set(check_wheels.RULES) - shown == {"zip", "name"}  # those two: test_unreadable


def test_unreadable(tmp_path):
    not_zip = tmp_path / "handsculpt-0.0.1-cp311-cp311-win_amd64.whl"
    not_zip.write_bytes(b"not a zip")
    badly_named = tmp_path / "handsculpt-cp311-win_amd64.whl"
    zipfile.ZipFile(badly_named, "w").close()
    assert rules_of(check_wheels.check_wheel(not_zip)) == {"zip"}
    assert rules_of(check_wheels.check_wheel(badly_named)) == {"name"}


def test_command_line(builder, tmp_path):
    """One line per problem naming the wheel, the member and the rule; exit 1, or 0 when none."""
    good = make_wheel(tmp_path, MAC_ARM, {MOD_MAC: builder.module("aarch64-macos.11.0")})
    (tmp_path / "bad").mkdir()
    bad = make_wheel(tmp_path / "bad", MAC_ARM, {MOD_MAC: builder.module("aarch64-macos.13.0")})
    script = ROOT / "scripts" / "check_wheels.py"
    run = [sys.executable, script]
    passed = subprocess.run([*run, good], capture_output=True, text=True, timeout=60)
    assert passed.returncode == 0, passed.stdout + passed.stderr
    failed = subprocess.run([*run, good, bad], capture_output=True, text=True, timeout=60)
    assert failed.returncode == 1
    assert failed.stdout.splitlines() == [
        f"{bad.name}: {MOD_MAC} [arm64]: minos: needs macOS 13.0, newer than 11.0 "
        "(Blender 4.2's 11.2 and the tag's, the lower)"]
