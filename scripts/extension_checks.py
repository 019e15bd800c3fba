"""Checks of the extension zips and their wheels, for scripts/build_extension.py and the tests.

- check_zip: what Blender's extension validator checks (manifest fields and their forms,
  permission reasons, wheel paths and names), run on every zip whether or not Blender's own
  validator ran too;
- check_linux_wheel: the manylinux tag auditwheel gives a wheel, and the glibc / libstdc++ symbol
  versions its shared objects need (read from their ELF version-needed sections);
- blender_platforms: Blender's platform names for a set of wheel file names.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import tomllib
import zipfile
from pathlib import Path

# Wheel platform tags (regular expressions) -> Blender platforms.
PLATFORM_PATTERNS = [
    (r"(many|musl)?linux(_\d+_\d+|\d+)?_x86_64", "linux-x64"),
    (r"(many|musl)?linux(_\d+_\d+|\d+)?_aarch64", "linux-arm64"),
    (r"win_amd64", "windows-x64"),
    (r"win_arm64", "windows-arm64"),
    (r"macosx_\d+_\d+_(arm64|universal2)", "macos-arm64"),
    (r"macosx_\d+_\d+_(x86_64|universal2)", "macos-x64"),
]
REQUIRED = {"schema_version": str, "id": str, "version": str, "name": str, "tagline": str,
            "maintainer": str, "type": str, "license": list, "blender_version_min": str}
PERMISSIONS = {"files", "network", "clipboard", "camera", "microphone"}


def blender_platforms(wheel_names) -> list[str]:
    """The Blender platforms of the compiled wheels among wheel_names (pure wheels have none)."""
    found = set()
    for name in wheel_names:
        for tag in name[:-4].split("-")[-1].split("."):
            for pattern, platform in PLATFORM_PATTERNS:
                if re.fullmatch(pattern, tag):
                    found.add(platform)
    return sorted(found)


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(x) for x in text.split("."))


def write_zip(stage_dir: Path, zip_path: Path) -> None:
    with zipfile.ZipFile(zip_path, "w", zipfile.ZIP_DEFLATED) as zf:
        for base, _dirs, files in os.walk(stage_dir):
            for name in sorted(files):
                path = os.path.join(base, name)
                zf.write(path, os.path.relpath(path, stage_dir).replace(os.sep, "/"))


def check_manifest(manifest: dict) -> list[str]:
    errors = []
    for key, kind in REQUIRED.items():
        if not isinstance(manifest.get(key), kind) or not manifest.get(key):
            errors.append(f"{key}: missing or not a non-empty {kind.__name__}")
    if manifest.get("schema_version") != "1.0.0":
        errors.append("schema_version: expected 1.0.0")
    if not re.fullmatch(r"[a-zA-Z][a-zA-Z0-9_]*", manifest.get("id", "")):
        errors.append("id: expected an identifier")
    if not re.fullmatch(r"\d+\.\d+\.\d+([-+].+)?", manifest.get("version", "")):
        errors.append("version: expected semantic versioning")
    tagline = manifest.get("tagline", "")
    if len(tagline) > 64 or tagline[-1:] in ".!?,;:":
        errors.append("tagline: at most 64 characters, no final punctuation")
    if manifest.get("type") != "add-on":
        errors.append("type: expected add-on")
    versions = {}
    for key in ("blender_version_min", "blender_version_max"):
        value = manifest.get(key)
        if value is None:
            continue
        if not isinstance(value, str) or not re.fullmatch(r"\d+\.\d+\.\d+", value):
            errors.append(f"{key}: expected X.Y.Z, got {value!r}")
        else:
            versions[key] = _version(value)
    if versions.get("blender_version_min", (4, 2, 0)) < (4, 2, 0):
        errors.append("blender_version_min: extensions need 4.2.0 or later")
    if "blender_version_max" in versions and \
            versions["blender_version_max"] <= versions.get("blender_version_min", (0,)):
        errors.append("blender_version_max: must be above blender_version_min")
    if not all(isinstance(x, str) and x.startswith("SPDX:") for x in manifest.get("license", [])):
        errors.append("license: expected SPDX:<identifier> entries")
    for key, reason in manifest.get("permissions", {}).items():
        if key not in PERMISSIONS:
            errors.append(f"permissions: unknown permission {key!r}")
        if not isinstance(reason, str) or not reason or len(reason) > 64 or reason[-1] in ".!?":
            errors.append(f"permissions.{key}: a reason of 1 to 64 characters, no final "
                          "punctuation")
    return errors


def check_zip(zip_path: Path) -> list[str]:
    """The problems of an extension zip, as readable lines (none: valid)."""
    with zipfile.ZipFile(zip_path) as zf:
        names = set(zf.namelist())
        bad = zf.testzip()
        if "blender_manifest.toml" not in names:
            return [f"{zip_path.name}: no blender_manifest.toml at its top level"]
        manifest = tomllib.loads(zf.read("blender_manifest.toml").decode("utf-8"))
    errors = check_manifest(manifest)
    if bad is not None:
        errors.append(f"{zip_path.name}: corrupt member {bad}")
    if "__init__.py" not in names:
        errors.append("zip: no __init__.py at its top level")
    wheels = manifest.get("wheels", [])
    for wheel in wheels:
        if not wheel.startswith("./wheels/") or "\\" in wheel:
            errors.append(f"wheels: {wheel!r} should be ./wheels/<file> with forward slashes")
        if wheel[2:] not in names:
            errors.append(f"wheels: {wheel} is not in the zip")
        if not 5 <= len(os.path.basename(wheel)[:-4].split("-")) <= 6:
            errors.append(f"wheels: {wheel} does not follow the wheel file name spec")
    in_zip = {n for n in names if n.startswith("wheels/") and n.endswith(".whl")}
    unlisted = in_zip - {w[2:] for w in wheels}
    if unlisted:
        errors.append(f"wheels: in the zip but not in the manifest: {sorted(unlisted)}")
    platforms = manifest.get("platforms", [])
    names = [os.path.basename(w) for w in wheels]
    if wheels and not set(platforms) <= set(blender_platforms(names)):
        errors.append(f"platforms: {platforms} do not match the wheels' platforms "
                      f"{blender_platforms(names)}")
    # A wheel for other platforms only does not belong in the zip; a universal2 wheel (both
    # macOS platforms) is in place in a zip of either, as Blender's --split-platforms keeps it.
    for name in names:
        own = blender_platforms([name])
        if own and not set(own) & set(platforms):
            errors.append(f"wheels: {name} is for {own}, not for this zip's {platforms}")
    # (python tag, abi tag) of each wheel; abi3 wheels (cp37-abi3: any CPython from 3.7) load
    # on every Python and name no particular one.
    tags = {tuple(os.path.basename(w)[:-4].split("-")[-3:-1]) for w in wheels}
    compiled = {p for p, abi in tags if p.startswith("cp") and abi != "abi3"}
    if len(compiled) > 1:
        errors.append(f"wheels: several CPython versions {sorted(compiled)} in one zip (Blender "
                      "4.2.0 to 4.2.x picks one by name, not by the running Python)")
    if any("__pycache__" in n or n.endswith(".pyc") for n in names):
        errors.append("zip: holds Python caches")
    return errors


def needed_versions(shared_object: Path) -> dict[str, set[str]]:
    """{library: {symbol version, ...}} from an ELF file's version-needed section."""
    from elftools.elf.elffile import ELFFile   # pyelftools, which auditwheel depends on

    needed: dict[str, set[str]] = {}
    with open(shared_object, "rb") as fh:
        elf = ELFFile(fh)
        section = elf.get_section_by_name(".gnu.version_r")
        if section is None:
            return needed
        for verneed, auxiliaries in section.iter_versions():
            needed.setdefault(verneed.name, set()).update(aux.name for aux in auxiliaries)
    return needed


def too_new(needed: dict[str, set[str]], max_glibc, max_glibcxx) -> list[str]:
    """The symbol versions above the limits: GLIBC_x.y beyond max_glibc, GLIBCXX_x.y.z beyond
    max_glibcxx (and CXXABI / GCC_ versions are reported as they are, for the message)."""
    problems = []
    for library, versions in sorted(needed.items()):
        for version in sorted(versions):
            match = re.fullmatch(r"(GLIBC|GLIBCXX)_([\d.]+)", version)
            if not match:
                continue
            limit = max_glibc if match.group(1) == "GLIBC" else max_glibcxx
            if _version(match.group(2)) > tuple(limit):
                problems.append(f"{library}: {version}")
    return problems


def check_linux_wheel(python, wheel: Path, manylinux: str, max_glibc, max_glibcxx) -> None:
    """Raises SystemExit with a message unless auditwheel says the wheel is `manylinux` (or
    older) and every shared object in it needs no newer glibc / libstdc++ than the limits."""
    show = subprocess.run([str(python), "-m", "auditwheel", "show", str(wheel)],
                          capture_output=True, text=True)
    text = " ".join(show.stdout.split())
    match = re.search(r'following platform tag:\s*"manylinux_(\d+)_(\d+)_\w+"', text)
    limit = tuple(int(x) for x in manylinux.split("_")[1:3])
    if show.returncode != 0 or match is None or \
            (int(match.group(1)), int(match.group(2))) > limit:
        sys.exit(f"build-extension: auditwheel show {wheel.name}: not {manylinux} or older:\n"
                 f"{show.stdout}{show.stderr}")
    with tempfile.TemporaryDirectory() as tmp, zipfile.ZipFile(wheel) as zf:
        objects = [n for n in zf.namelist() if re.search(r"\.so(\.|$)", n)]
        if not objects:
            sys.exit(f"build-extension: {wheel.name} holds no shared object")
        for name in objects:
            path = Path(zf.extract(name, tmp))
            problems = too_new(needed_versions(path), max_glibc, max_glibcxx)
            if problems:
                sys.exit(f"build-extension: {wheel.name}: {name} needs symbol versions beyond "
                         f"glibc {'.'.join(map(str, max_glibc))} / GLIBCXX "
                         f"{'.'.join(map(str, max_glibcxx))}: {', '.join(problems)}")
    print(f"build-extension: {wheel.name}: auditwheel: manylinux_{match.group(1)}_"
          f"{match.group(2)}; symbol versions within glibc {'.'.join(map(str, max_glibc))}, "
          f"GLIBCXX {'.'.join(map(str, max_glibcxx))}", flush=True)
