"""What scripts/build_extension.py stages into each zip, without building anything: the main zip
holds addon/ and the camera zip holds addon_camera/, two sibling folders, so that neither carries
the other's files (the zips themselves: test_extension_zips.py, which builds them)."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import build_extension  # noqa: E402

VERSION = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
TARGET = build_extension.TARGETS["3.11"]
# Stand-ins for the wheels: stage() reads only their names (the platform tags) and copies them.
WHEEL = f"handsculpt-{VERSION}-cp311-cp311-manylinux_2_28_x86_64.whl"


def staged(tmp_path: Path, source: Path) -> set[str]:
    wheel = tmp_path / WHEEL
    wheel.write_bytes(b"")
    stage_dir = tmp_path / "stage"
    build_extension.stage(TARGET, [wheel], stage_dir, VERSION, "linux-x64", source=source)
    return {p.relative_to(stage_dir).as_posix() for p in stage_dir.rglob("*") if p.is_file()}


def sources(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"}


def test_the_main_zip_stages_addon_and_nothing_of_the_camera(tmp_path):
    files = staged(tmp_path, build_extension.ROOT / "addon")
    assert files == sources(ROOT / "addon") | {f"wheels/{WHEEL}"}
    camera = tomllib.loads((build_extension.CAMERA_SOURCES / "blender_manifest.toml").read_text())
    main = tomllib.loads((tmp_path / "stage" / "blender_manifest.toml").read_text())
    assert main["id"] == "handsculpt" != camera["id"]


def test_the_camera_zip_stages_its_sibling_folder(tmp_path):
    assert build_extension.CAMERA_SOURCES == ROOT / "addon_camera"
    assert not build_extension.CAMERA_SOURCES.is_relative_to(ROOT / "addon")
    files = staged(tmp_path, build_extension.CAMERA_SOURCES)
    assert files == sources(ROOT / "addon_camera") | {f"wheels/{WHEEL}"}
    assert "blender_manifest.toml" in files and "__init__.py" in files


@pytest.mark.parametrize("junk", ["__pycache__/x.cpython-311.pyc", ".hidden", "a.pyc"])
def test_caches_and_hidden_files_stay_out(tmp_path, junk):
    source = tmp_path / "src"
    (source / junk).parent.mkdir(parents=True, exist_ok=True)
    (source / junk).write_text("x")
    (source / "kept.py").write_text("x")
    build_extension.copy_sources(source, tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "out").rglob("*") if p.is_file()) == ["kept.py"]
