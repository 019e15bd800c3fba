"""Checks built wheels by their structure, for the platforms this machine cannot run (macOS).

    python scripts/check_wheels.py WHEEL...

Prints one line per problem, `WHEEL: MEMBER: RULE: what is wrong`, and exits 1 when there is one.
check_wheel(path) gives the same lines as a list. The rules (RULES) are what a Mac or a Windows
machine would otherwise find out at `import handsculpt`, or what Blender's rule on bundled wheels
needs (each wheel self-contained, tagged for what it holds):

- every wheel: the WHEEL file's tags are the file name's, RECORD lists every member with its
  sha256 and size, the extension module has the suffix its platform's CPython looks for, and
  every binary is of its platform's kind (Mach-O, PE or ELF) and of the tag's architecture;
- Mach-O (macOS): the minimum macOS at most Blender 4.2's (11.2) and the tag's; no libpython
  (a module on macOS takes Python's symbols from the process); only the libraries macOS ships
  (/usr/lib, /System/Library); every dependency resolvable on a Mac (the repair check of
  delocate-listdeps, whose own reader needs otool, so macOS); PyInit_<module> exported; arm64
  code signed (macOS on Apple silicon kills unsigned code);
- PE (Windows): PyInit_<module> exported; imports only the python3X.dll of the wheel's tag and
  DLLs every Windows 10/11 ships (SYSTEM_DLLS); no C++ runtime DLL (it is linked statically);
- ELF (Linux): the architecture only; auditwheel checks the rest when it tags the wheel.

lief reads the Mach-O and PE files; ELF needs only two header fields.
"""

from __future__ import annotations

import base64
import csv
import hashlib
import io
import posixpath
import re
import struct
import sys
import zipfile
from pathlib import Path

import lief

# What each rule checks: the RULE part of a problem line.
RULES = {
    "zip": "the wheel opens as a zip, with each member once",
    "name": "the file name is a wheel name: dist-version(-build)-python-abi-platform.whl",
    "tag": "the WHEEL file's Tag lines are the file name's tags",
    "record": "RECORD lists every member, with its sha256 and size, and nothing else",
    "suffix": "extension modules carry the suffix the tag's CPython imports on its platform",
    "binary": "every binary is of the platform's kind (Mach-O, PE, ELF) and readable",
    "arch": "every binary is built for the tag's architecture (both, for universal2)",
    "minos": "the minimum macOS is at most Blender 4.2's (11.2) and the wheel tag's",
    "libpython": "no libpython or Python framework is linked (Mach-O)",
    "system-libs": "only libraries macOS ships (/usr/lib, /System/Library) are linked",
    "repair": "every linked library resolves on a Mac: a system library or one in the wheel",
    "export": "the extension module exports PyInit_<module>",
    "signature": "arm64 Mach-O carries a code signature (LC_CODE_SIGNATURE)",
    "python-dll": "a PE imports only the python3X.dll of the wheel's cpXY tag",
    "cxx-runtime": "a PE imports no C++ runtime DLL: it is linked statically",
    "system-dlls": "a PE imports only DLLs every Windows 10/11 ships (SYSTEM_DLLS)",
}

# Blender 4.2 LTS, the oldest Blender we support, runs on macOS 11.2 and later.
BLENDER_MIN_MACOS = (11, 2, 0)
# Where macOS keeps the libraries it ships (in the dyld shared cache since macOS 11, so a path
# is all that can be checked). libc++ is /usr/lib/libc++.1.dylib.
MACOS_SYSTEM_PREFIXES = ("/usr/lib/", "/System/Library/")
# The DLLs a Windows module may import besides python3X.dll: those in System32 of every Windows
# 10 and 11 (Blender 4.2's floor is Windows 8.1, which has the UCRT through Windows Update), that
# a C or C++ program built by zig (MinGW-w64 headers, UCRT) or MSVC with a static C++ runtime
# imports. The UCRT comes as ucrtbase.dll or its api-ms-win-crt-* API sets; msvcrt.dll is the
# older C runtime that is in every Windows, which MinGW may link.
SYSTEM_DLLS = frozenset({
    "kernel32.dll", "kernelbase.dll", "ntdll.dll", "advapi32.dll", "user32.dll", "shell32.dll",
    "ole32.dll", "oleaut32.dll", "ws2_32.dll", "bcrypt.dll", "bcryptprimitives.dll",
    "synchronization.dll", "ucrtbase.dll", "msvcrt.dll",
})
SYSTEM_DLL_PATTERNS = (re.compile(r"^api-ms-win-(crt|core)-[a-z0-9-]+\.dll$"),)
# C++ (and GCC) runtimes that must not be needed at run time: MinGW's, LLVM's and MSVC's.
CXX_RUNTIME_DLL = re.compile(
    r"^(libstdc\+\+|libgcc_s|libwinpthread|libc\+\+|libunwind|msvcp\d|vcruntime\d|concrt\d)",
    re.IGNORECASE)
PYTHON_DLL = re.compile(r"^python3\d*(_d)?\.dll$", re.IGNORECASE)
LIBPYTHON = re.compile(r"(^|/)(Python\.framework/|Python$|libpython3[\d.]*[a-z]*\.dylib$)")

# The CPU types each macOS wheel architecture needs.
MACOS_ARCHS = {
    "arm64": {"arm64"},
    "x86_64": {"x86_64"},
    "universal2": {"arm64", "x86_64"},
}
MACHO_CPUS = {lief.MachO.Header.CPU_TYPE.ARM64: "arm64",
              lief.MachO.Header.CPU_TYPE.X86_64: "x86_64"}
PE_MACHINES = {"win_amd64": "AMD64", "win_arm64": "ARM64", "win32": "I386"}
# ELF e_machine values of the Linux architectures wheels are tagged with.
ELF_MACHINES = {62: "x86_64", 183: "aarch64"}
# The load commands through which a Mach-O needs another library (LC_ID_DYLIB names itself).
MACHO_LOADS = {getattr(lief.MachO.LoadCommand.TYPE, name) for name in (
    "LOAD_DYLIB", "LOAD_WEAK_DYLIB", "REEXPORT_DYLIB", "LAZY_LOAD_DYLIB", "LOAD_UPWARD_DYLIB")}

MACHO_MAGICS = (b"\xfe\xed\xfa\xce", b"\xfe\xed\xfa\xcf", b"\xce\xfa\xed\xfe", b"\xcf\xfa\xed\xfe",
                b"\xca\xfe\xba\xbe", b"\xca\xfe\xba\xbf")
# Directories of bundled shared libraries (delocate's, auditwheel's), not extension modules.
LIBRARY_DIR = re.compile(r"(^|/)(\.dylibs|[^/]+\.libs)/")


class Wheel:
    """A wheel's name split into its parts, and its members."""

    def __init__(self, path: Path, zf: zipfile.ZipFile):
        self.path = path
        self.zf = zf
        stem = path.name[:-len(".whl")] if path.name.endswith(".whl") else None
        parts = stem.split("-") if stem else []
        if len(parts) not in (5, 6):
            raise ValueError("not dist-version(-build)-python-abi-platform.whl")
        self.dist, self.version = parts[0], parts[1]
        self.python, self.abi, self.platform = parts[-3:]
        self.tags = {f"{p}-{a}-{pl}" for p in self.python.split(".")
                     for a in self.abi.split(".") for pl in self.platform.split(".")}
        self.members = {info.filename: info for info in zf.infolist() if not info.is_dir()}

    @property
    def os(self) -> str:
        if self.platform.startswith("win"):
            return "windows"
        if self.platform.startswith("macosx_"):
            return "macos"
        if "linux" in self.platform:
            return "linux"
        return "any"

    @property
    def digits(self) -> str:
        """The CPython version of the tag ('311' of cp311), or '' for other Pythons."""
        found = re.fullmatch(r"cp(3\d+)", self.python.split(".")[0])
        return found[1] if found else ""

    def module_suffix(self) -> str:
        """The file name suffix the tag's CPython imports extension modules by."""
        abi3 = self.abi == "abi3"
        if self.os == "windows":
            return ".pyd" if abi3 else f".cp{self.digits}-{self.platform}.pyd"
        if self.os == "macos":
            return ".abi3.so" if abi3 else f".cpython-{self.digits}-darwin.so"
        arch = next((a for a in ELF_MACHINES.values() if self.platform.endswith(a)), "?")
        libc = "musl" if self.platform.startswith("musllinux") else "gnu"
        return ".abi3.so" if abi3 else f".cpython-{self.digits}-{arch}-linux-{libc}.so"


def record_digest(data: bytes) -> str:
    return "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


def is_module(name: str) -> bool:
    """Whether member `name` is an extension module (not a bundled library)."""
    return name.endswith((".so", ".pyd")) and not LIBRARY_DIR.search(name)


def module_init(name: str) -> str:
    """The init function CPython calls in extension module `name`: PyInit_ and its base name."""
    return "PyInit_" + posixpath.basename(name).split(".", 1)[0]


def kind_of(data: bytes) -> str | None:
    head = data[:4]
    if head in MACHO_MAGICS:
        return "macos"
    if data[:2] == b"MZ":
        return "windows"
    if head == b"\x7fELF":
        return "linux"
    return None


# --- wheel-wide rules -------------------------------------------------------------------------

def check_tags(wheel: Wheel, dist_info: str) -> list[tuple[str, str, str]]:
    member = f"{dist_info}/WHEEL"
    if member not in wheel.members:
        return [(member, "tag", "missing")]
    text = wheel.zf.read(member).decode("utf-8", "replace")
    found = {line.split(":", 1)[1].strip() for line in text.splitlines()
             if line.startswith("Tag:")}
    if found != wheel.tags:
        return [(member, "tag", f"Tag {', '.join(sorted(found)) or '(none)'} but the file name "
                                f"says {', '.join(sorted(wheel.tags))}")]
    return []


def check_record(wheel: Wheel, dist_info: str) -> list[tuple[str, str, str]]:
    record = f"{dist_info}/RECORD"
    if record not in wheel.members:
        return [(record, "record", "missing")]
    problems = []
    listed = {}
    rows = csv.reader(io.StringIO(wheel.zf.read(record).decode("utf-8", "replace")))
    for row in rows:
        if not row:
            continue
        if len(row) != 3:
            problems.append((record, "record", f"a line of {len(row)} fields: {row!r}"))
            continue
        listed[row[0]] = row
    # RECORD cannot hold its own hash; signatures of RECORD are made after it.
    unhashed = {record, f"{dist_info}/RECORD.jws", f"{dist_info}/RECORD.p7s"}
    for name in wheel.members:
        if name not in listed:
            problems.append((name, "record", "not listed in RECORD"))
            continue
        if name in unhashed:
            continue
        _, digest, size = listed[name]
        data = wheel.zf.read(name)
        if not digest.startswith("sha256="):
            problems.append((name, "record", f"hash {digest or '(none)'} is not a sha256"))
        elif digest != record_digest(data):
            problems.append((name, "record", f"sha256 in RECORD is not the member's ({digest})"))
        if size != str(len(data)):
            problems.append((name, "record", f"size {size or '(none)'} in RECORD, "
                                             f"{len(data)} in the wheel"))
    for name in sorted(set(listed) - set(wheel.members)):
        problems.append((name, "record", "listed in RECORD but not in the wheel"))
    return problems


def check_modules(wheel: Wheel) -> list[tuple[str, str, str]]:
    modules = [name for name in wheel.members if is_module(name)]
    if wheel.os == "any":
        return [(name, "suffix", "an extension module in a pure-Python wheel")
                for name in modules]
    suffix = wheel.module_suffix()
    problems = [(name, "suffix", f"not {suffix}, the suffix CPython imports on {wheel.platform}")
                for name in modules if not name.endswith(suffix)]
    if not modules:
        problems.append(("(wheel)", "suffix", f"no extension module (*{suffix})"))
    return problems


# --- Mach-O -----------------------------------------------------------------------------------

def _version(triple) -> tuple[int, ...]:
    return tuple(int(v) for v in triple)


def _shown(version: tuple[int, ...]) -> str:
    return ".".join(str(v) for v in (version[:2] if version[2:] == (0,) else version))


def macos_tag(platform: str) -> tuple[tuple[int, ...], str] | None:
    """(the minimum macOS, the architecture) of a macosx_X_Y_ARCH platform tag."""
    found = re.fullmatch(r"macosx_(\d+)_(\d+)_(\w+)", platform)
    return ((int(found[1]), int(found[2]), 0), found[3]) if found else None


def resolves(dependency: str, member: str, rpaths: list[str], members) -> bool:
    """Whether `dependency` of wheel member `member` is found on a Mac: a system library, or a
    member of the wheel by @loader_path or an @rpath the binary sets. @executable_path is
    Blender's, never the wheel's."""
    if dependency.startswith(MACOS_SYSTEM_PREFIXES):
        return True
    here = posixpath.dirname(member)

    def inside(path: str) -> bool:
        if not path.startswith("@loader_path"):
            return False
        return posixpath.normpath(posixpath.join(here, path[len("@loader_path/"):])) in members

    if dependency.startswith("@rpath/"):
        rest = dependency[len("@rpath/"):]
        return any(inside(posixpath.join(rpath, rest)) for rpath in rpaths)
    return inside(dependency)


def check_macho_slice(binary, member: str, wheel: Wheel, limit: tuple[int, ...],
                      module: bool) -> list[tuple[str, str, str]]:
    arch = MACHO_CPUS.get(binary.header.cpu_type, str(binary.header.cpu_type))
    where = f"{member} [{arch}]"
    problems = []
    if binary.has_build_version:
        build = binary.build_version
        if build.platform != lief.MachO.BuildVersion.PLATFORMS.MACOS:
            problems.append((where, "binary", f"built for {build.platform}, not macOS"))
        minos = _version(build.minos)
    elif binary.has_version_min:
        minos = _version(binary.version_min.version)
    else:
        minos = None
        problems.append((where, "minos", "no LC_BUILD_VERSION or LC_VERSION_MIN_MACOSX"))
    if minos is not None and minos > limit:
        problems.append((where, "minos", f"needs macOS {_shown(minos)}, newer than "
                         f"{_shown(limit)} (Blender 4.2's 11.2 and the tag's, the lower)"))
    rpaths = [command.path for command in binary.rpaths]
    for library in binary.libraries:
        if library.command not in MACHO_LOADS:
            continue
        name = library.name
        if LIBPYTHON.search(name):
            problems.append((where, "libpython", f"links {name}: a module takes Python's "
                             "symbols from the process (-undefined dynamic_lookup)"))
        elif not resolves(name, member, rpaths, wheel.members):
            problems.append((where, "repair", f"{name} is neither a macOS library nor in the "
                             "wheel"))
        elif not name.startswith(MACOS_SYSTEM_PREFIXES):
            problems.append((where, "system-libs", f"links {name}, not a library macOS ships "
                             "(/usr/lib, /System/Library)"))
    if module:
        symbol = "_" + module_init(member)
        if not any(s.name == symbol for s in binary.exported_symbols):
            problems.append((where, "export", f"{symbol} is not exported"))
    if arch == "arm64" and not binary.has_code_signature:
        problems.append((where, "signature", "no LC_CODE_SIGNATURE: macOS on arm64 runs only "
                         "signed code (ad hoc is enough)"))
    return problems


def check_macho(data: bytes, member: str, wheel: Wheel) -> list[tuple[str, str, str]]:
    tag = macos_tag(wheel.platform)
    if tag is None:
        return [(member, "name", f"{wheel.platform}: not macosx_X_Y_ARCH")]
    tag_min, tag_arch = tag
    fat = lief.MachO.parse(data)
    if fat is None or fat.size == 0:
        return [(member, "binary", "lief cannot read it as Mach-O")]
    slices = [fat.at(i) for i in range(fat.size)]
    archs = {MACHO_CPUS.get(b.header.cpu_type, str(b.header.cpu_type)) for b in slices}
    wanted = MACOS_ARCHS.get(tag_arch)
    problems = []
    if wanted is None:
        problems.append((member, "arch", f"unknown macOS architecture {tag_arch} in the tag"))
    elif archs != wanted:
        problems.append((member, "arch", f"holds {', '.join(sorted(archs))}, the tag says "
                                         f"{tag_arch} ({', '.join(sorted(wanted))})"))
    limit = min(BLENDER_MIN_MACOS, tag_min)
    for binary in slices:
        problems += check_macho_slice(binary, member, wheel, limit, is_module(member))
    return problems


# --- PE ---------------------------------------------------------------------------------------

def is_system_dll(name: str) -> bool:
    lower = name.lower()
    return lower in SYSTEM_DLLS or any(p.match(lower) for p in SYSTEM_DLL_PATTERNS)


def check_pe(data: bytes, member: str, wheel: Wheel) -> list[tuple[str, str, str]]:
    binary = lief.PE.parse(data)
    if binary is None:
        return [(member, "binary", "lief cannot read it as PE")]
    problems = []
    machine = binary.header.machine.name
    wanted = PE_MACHINES.get(wheel.platform.split(".")[0])
    if machine != wanted:
        problems.append((member, "arch", f"machine {machine}, the tag {wheel.platform} needs "
                                         f"{wanted}"))
    if not binary.header.has_characteristic(lief.PE.Header.CHARACTERISTICS.DLL):
        problems.append((member, "binary", "not a DLL"))
    python_dll = "python3.dll" if wheel.abi == "abi3" else f"python{wheel.digits}.dll"
    dlls = [i.name for i in binary.imports] + [i.name for i in binary.delay_imports]
    for dll in dlls:
        if PYTHON_DLL.match(dll):
            if dll.lower() != python_dll:
                problems.append((member, "python-dll", f"imports {dll}, the tag "
                                 f"{wheel.python}-{wheel.abi} needs {python_dll}"))
        elif CXX_RUNTIME_DLL.match(dll):
            problems.append((member, "cxx-runtime", f"imports {dll}: the C++ runtime must be "
                             "linked statically"))
        elif not is_system_dll(dll):
            problems.append((member, "system-dlls", f"imports {dll}, not a Windows system DLL"))
    if is_module(member):
        symbol = module_init(member)
        exported = binary.get_export()
        names = {e.name for e in exported.entries} if exported is not None else set()
        if symbol not in names:
            problems.append((member, "export", f"{symbol} is not exported"))
    return problems


# --- ELF --------------------------------------------------------------------------------------

def check_elf(data: bytes, member: str, wheel: Wheel) -> list[tuple[str, str, str]]:
    order = "<" if data[5:6] == b"\x01" else ">"
    (machine,) = struct.unpack(order + "H", data[18:20])
    arch = ELF_MACHINES.get(machine, f"e_machine {machine}")
    if not any(p.endswith("_" + arch) for p in wheel.platform.split(".")):
        return [(member, "arch", f"{arch}, the tag says {wheel.platform}")]
    return []


CHECKERS = {"macos": check_macho, "windows": check_pe, "linux": check_elf}


def check_wheel(path) -> list[str]:
    """The problems of the wheel at `path`, one line each: `WHEEL: MEMBER: RULE: detail`."""
    path = Path(path)
    lief.logging.disable()  # its parser's own warnings would go to stderr
    found: list[tuple[str, str, str]] = []
    try:
        zf = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as error:
        return [f"{path.name}: (zip): zip: {error}"]
    with zf:
        try:
            wheel = Wheel(path, zf)
        except ValueError as error:
            return [f"{path.name}: (name): name: {error}"]
        names = [info.filename for info in zf.infolist()]
        for name in sorted({n for n in names if names.count(n) > 1}):
            found.append((name, "zip", "in the zip more than once"))
        dist_infos = {name.split("/", 1)[0] for name in wheel.members
                      if name.split("/", 1)[0].endswith(".dist-info")}
        if len(dist_infos) != 1:
            found.append(("(wheel)", "record", f"{len(dist_infos)} .dist-info directories"))
        else:
            (dist_info,) = dist_infos
            found += check_tags(wheel, dist_info)
            found += check_record(wheel, dist_info)
        found += check_modules(wheel)
        for name in sorted(wheel.members):
            data = zf.read(name)
            kind = kind_of(data)
            if kind is None:
                if is_module(name):
                    found.append((name, "binary", "not a Mach-O, PE or ELF file"))
                continue
            if kind != wheel.os:
                found.append((name, "binary", f"a {kind} binary in a {wheel.platform} wheel"))
                continue
            found += CHECKERS[kind](data, name, wheel)
    return [f"{path.name}: {member}: {rule}: {detail}" for member, rule, detail in found]


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args or args[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if args else 2
    problems = [line for wheel in args for line in check_wheel(wheel)]
    for line in problems:
        print(line)
    if problems:
        return 1
    print(f"check-wheels: {len(args)} wheels, no problems")
    return 0


if __name__ == "__main__":
    sys.exit(main())
