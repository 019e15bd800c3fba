"""The built extension zips (scripts/build-extension) installed into real Blender releases.

Each zip is installed by Blender's own extension operators into every bpy release it claims that
the running Python can load (scripts/build_extension.py's TARGETS: the first release, each LTS,
the newest), each in a separate process whose sys.path holds that bpy and what it requires, and
nothing of this environment, so that the add-on must import the wheels it bundles. The install
must enable the add-on, bind a mesh and deform it, and print no traceback or error.

The camera zip (dist/handsculpt_camera-..., built where scripts/setup made the hand model) is
checked the same way, and installed beside the main zip into the same releases:
MediaPipe's Tasks API and OpenCV import from its wheels inside Blender, and the add-on finds the
model it carries.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import textwrap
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
# The zips of this machine's platform (the other platforms': test_platform_zips.py).
HOST = build_extension.HOST.replace("-", "_")
OTHER = next((t for t in build_extension.TARGETS.values() if t.python != PYTHON), None)

# What counts as an error on stderr: a traceback, an exception, an error line of Blender's.
ERROR_LINE = re.compile(r"Traceback|Error|Exception|No module named|error:", re.IGNORECASE)



def built_zip(target) -> Path:
    """target's zip in dist/, (re)built when older than the sources."""
    found = sorted((ROOT / "dist").glob(f"handsculpt-{VERSION}-{target.label}-{HOST}.zip"))
    newest = max(p.stat().st_mtime for p in build_extension.sources())
    if len(found) != 1 or found[0].stat().st_mtime < newest:
        done = subprocess.run([str(ROOT / "scripts" / "build-extension"), target.python,
                               "--platform", build_extension.HOST],
                              capture_output=True, text=True, timeout=1200)
        assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
        found = sorted((ROOT / "dist").glob(f"handsculpt-{VERSION}-{target.label}-{HOST}.zip"))
    assert len(found) == 1, found
    return found[0]


def camera_zip(target) -> Path:
    """target's camera zip, built with the main one; skips where there is no hand model."""
    built_zip(target)
    found = sorted((ROOT / "dist").glob(f"handsculpt_camera-{VERSION}-{target.label}-{HOST}.zip"))
    if not found and build_extension.model_files() is None:
        pytest.skip("no hand model in python/handsculpt/data (scripts/setup): no camera zip")
    assert len(found) == 1, found
    return found[0]


def blender_site(release: str) -> Path:
    """build/blender/bpy-<release>: that bpy and its requirements (scripts/blender-versions)."""
    done = subprocess.run([str(ROOT / "scripts" / "blender-versions"), PYTHON, release],
                          capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    site = ROOT / "build" / "blender" / f"bpy-{release}"
    assert (site / "bpy").is_dir()
    return site


# Set to 1 to keep the installed releases between runs (a rerun then installs nothing). By
# default each is removed once the tests of its release are done, so that the disk holds one
# extra Blender at a time (seven of them took 8 GB, more than a CI machine had free).
KEEP_ENV = "HANDSCULPT_KEEP_BLENDERS"


@pytest.fixture(scope="module", params=TARGET.tested if TARGET else [])
def release_site(request):
    """(release, its site folder): pytest runs the tests of one release together."""
    release = request.param
    site = blender_site(release)
    yield release, site
    if os.environ.get(KEEP_ENV) != "1":
        shutil.rmtree(site, ignore_errors=True)


# What every install script starts with: the release's bpy, a local extension repository
# (HS_REPO) as `repo`; and ends with: bpy as a module before 5.0 fails at interpreter exit once
# any Python-defined operator has run (4.2: a crash in bpy_class_free, 4.5: a hang; reproduced
# with a ten-line operator and no HandSculpt; Blender itself quits through WM_exit and is not
# affected), so the script ends itself there.
SCRIPT_HEAD = textwrap.dedent("""
    import os, sys
    sys.path.insert(0, os.environ["HS_SITE"])
    import bpy
    print("BLENDER", bpy.app.version_string)
    prefs = bpy.context.preferences
    assert bpy.ops.preferences.extension_repo_add(
        name="zip", type='LOCAL', use_custom_directory=True,
        custom_directory=os.environ["HS_REPO"]) == {'FINISHED'}
    repo = prefs.extensions.repos[-1]
""")
SCRIPT_TAIL = textwrap.dedent("""
    if bpy.app.version < (5, 0, 0):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)
""")

INSTALL_SCRIPT = SCRIPT_HEAD + textwrap.dedent("""
    import numpy as np
    result = bpy.ops.extensions.package_install_files(
        filepath=os.environ["HS_ZIP"], repo=repo.module, enable_on_install=True)
    assert result == {'FINISHED'}, result
    name = "bl_ext." + repo.module + ".handsculpt"
    assert name in prefs.addons, list(prefs.addons.keys())
    import handsculpt
    print("LIBRARY", handsculpt.__file__)
    print("CORE", handsculpt._core.__file__)
    ops = [n for n in ("bind", "unbind", "engage", "release", "bake_shape_key", "connect",
                       "disconnect", "record", "stop_recording", "load_log")
           if hasattr(bpy.types, "HANDSCULPT_OT_" + n)]
    print("OPERATORS", " ".join(ops))
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.035, location=(0.005, 0.085, 0.05))
    obj = bpy.context.active_object
    rest = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", rest)
    assert bpy.ops.handsculpt.bind() == {'FINISHED'}
    print("BOUND", "HandSculpt" in obj.modifiers)

    def evaluated():
        depsgraph = bpy.context.evaluated_depsgraph_get()
        mesh = obj.evaluated_get(depsgraph).data
        out = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", out)
        return out.reshape(-1, 3)

    at_bind = evaluated()
    bpy.context.scene.handsculpt.blend = 0.625
    bpy.context.view_layer.update()
    moved = evaluated()
    print("BIND_POSE_ERROR", float(np.abs(at_bind - rest.reshape(-1, 3)).max()))
    print("DEFORMED", float(np.linalg.norm(moved - at_bind, axis=1).max()),
          bool(np.isfinite(moved).all()))
    bpy.ops.preferences.addon_disable(module=name)
    print("DISABLED", name not in prefs.addons)
""") + SCRIPT_TAIL


def install(zip_path: Path, site: Path, tmp_path: Path,
            script: str = INSTALL_SCRIPT, **extra: str) -> subprocess.CompletedProcess:
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "HS_SITE": str(site),
           "HS_ZIP": str(zip_path), "HS_REPO": str(tmp_path / "repo"), **extra,
           "BLENDER_USER_EXTENSIONS": str(tmp_path / "extensions"),
           "BLENDER_USER_CONFIG": str(tmp_path / "config"),
           "BLENDER_USER_SCRIPTS": str(tmp_path / "scripts")}
    # -S -s -E: no site-packages of this environment, no user site, no PYTHON* variables.
    return subprocess.run([sys.executable, "-S", "-s", "-E", "-c", script], env=env,
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)


def test_zip_holds_only_its_own_pythons_wheels_and_claims_its_range():
    zip_path = built_zip(TARGET)
    assert extension_checks.check_zip(zip_path) == []
    with zipfile.ZipFile(zip_path) as zf:
        manifest = tomllib.loads(zf.read("blender_manifest.toml").decode())
        wheels = [n for n in zf.namelist() if n.endswith(".whl")]
    ours = [w for w in wheels if "/handsculpt-" in w]
    assert len(ours) == 1 and f"-{TARGET.tag}-{TARGET.tag}-" in ours[0]
    assert "manylinux_2_28_x86_64" in ours[0] or sys.platform != "linux"
    assert all(w.endswith("-none-any.whl") for w in wheels if w not in ours)
    with zipfile.ZipFile(zip_path) as zf, zipfile.ZipFile(zf.open(ours[0])) as wheel:
        # The camera part (its extension's sources, the model) is the camera zip's alone.
        camera = {"addon_camera", "camera_extension"}
        assert not [n for n in zf.namelist() if n.split("/")[0] in camera]
        assert not [n for n in wheel.namelist() if "hand_landmarker" in n]
    assert manifest["blender_version_min"] == TARGET.blender_min
    assert manifest.get("blender_version_max") == TARGET.blender_max
    assert manifest["platforms"] == extension_checks.blender_platforms(wheels)


def test_zip_installs_enables_binds_and_deforms(release_site, tmp_path):
    release, site = release_site
    zip_path = built_zip(TARGET)
    done = install(zip_path, site, tmp_path)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    errors = [line for line in done.stderr.splitlines() if ERROR_LINE.search(line)]
    assert errors == [], done.stderr[-3000:]
    lines = dict(line.split(" ", 1) for line in done.stdout.splitlines()
                 if line.split(" ", 1)[0] in {"BLENDER", "LIBRARY", "CORE", "OPERATORS", "BOUND",
                                              "BIND_POSE_ERROR", "DEFORMED", "DISABLED"})
    assert lines["BLENDER"].startswith(release), lines["BLENDER"]
    for key in ("LIBRARY", "CORE"):
        assert lines[key].startswith(str(tmp_path / "extensions")), lines[key]
    assert lines["OPERATORS"].split() == ["bind", "unbind", "engage", "release",
                                          "bake_shape_key", "connect", "disconnect", "record",
                                          "stop_recording", "load_log"]
    assert lines["BOUND"].split()[0] == "True"
    assert float(lines["BIND_POSE_ERROR"]) < 1e-5          # metres: the bind pose is the rest
    moved, finite = lines["DEFORMED"].split()
    assert finite == "True" and float(moved) > 1e-3       # the grasp moves it by millimetres
    assert lines["DISABLED"] == "True"


@pytest.mark.parametrize("release_site", TARGET.tested[-1:] if TARGET else [], indirect=True)
def test_the_other_pythons_zip_is_refused_by_its_version_range(release_site, tmp_path):
    """A zip never installs where its wheel cannot load: the other Python's zip is refused by
    the newest release this Python runs, through blender_version_min / _max, with a message."""
    if OTHER is None:
        pytest.skip("one target only")
    zip_path = built_zip(OTHER)
    done = install(zip_path, release_site[1], tmp_path)
    assert done.returncode != 0
    assert re.search(r"Blender version|incompatible|not compatible", done.stdout + done.stderr,
                     re.IGNORECASE), done.stdout[-2000:] + done.stderr[-2000:]
    assert not (tmp_path / "extensions").exists() or \
        not any((tmp_path / "extensions").rglob("_core*"))


def test_camera_zip_holds_the_camera_wheels_and_the_model_and_claims_the_same_range():
    zip_path = camera_zip(TARGET)
    assert extension_checks.check_zip(zip_path) == []
    with zipfile.ZipFile(zip_path) as zf:
        manifest = tomllib.loads(zf.read("blender_manifest.toml").decode())
        names = zf.namelist()
        model = zf.getinfo("hand_landmarker.task").file_size
    wheels = {n.split("/")[-1].split("-")[0].lower() for n in names if n.endswith(".whl")}
    assert {"mediapipe", "opencv_python_headless", "absl_py", "flatbuffers",
            "matplotlib"} <= wheels
    # Blender bundles numpy; HandSculpt's own wheels are in the main zip.
    assert not wheels & {"numpy", "handsculpt", "pyserial", "python_osc", "websockets"}
    assert model > 1_000_000 and any("NOTICE" in n for n in names if "/" not in n)
    assert manifest["id"] == "handsculpt_camera"
    assert manifest["blender_version_min"] == TARGET.blender_min
    assert manifest.get("blender_version_max") == TARGET.blender_max
    assert set(manifest["permissions"]) == {"camera"}


CAMERA_SCRIPT = SCRIPT_HEAD + textwrap.dedent("""
    for path in (os.environ["HS_ZIP"], os.environ["HS_CAMERA_ZIP"]):
        result = bpy.ops.extensions.package_install_files(
            filepath=path, repo=repo.module, enable_on_install=True)
        assert result == {'FINISHED'}, result
    for name in ("handsculpt", "handsculpt_camera"):
        assert "bl_ext." + repo.module + "." + name in prefs.addons, list(prefs.addons.keys())
    import cv2, mediapipe
    from mediapipe.tasks.python import vision  # noqa: F401 - what the tracker imports
    print("CV2", cv2.__file__)
    print("MEDIAPIPE", mediapipe.__file__)
    import importlib
    camera = importlib.import_module("bl_ext." + repo.module + ".handsculpt.feeds.tracker_process")
    print("MODEL", camera.find_model())
    print("MISSING", " ".join(camera.missing_parts()) or "-")
""") + SCRIPT_TAIL


def test_camera_zip_installs_beside_the_main_one_and_its_packages_import(release_site, tmp_path):
    release, site = release_site
    camera = camera_zip(TARGET)
    done = install(built_zip(TARGET), site, tmp_path, CAMERA_SCRIPT,
                   HS_CAMERA_ZIP=str(camera))
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    lines = dict(line.split(" ", 1) for line in done.stdout.splitlines()
                 if line.split(" ", 1)[0] in {"BLENDER", "CV2", "MEDIAPIPE", "MODEL", "MISSING"})
    assert lines["BLENDER"].startswith(release), lines["BLENDER"]
    for key in ("CV2", "MEDIAPIPE"):            # the wheels: Blender's extensions site
        assert lines[key].startswith(str(tmp_path / "extensions")), lines[key]
    # The model: in the camera extension's own folder, in the repository it was installed to.
    assert lines["MODEL"] == str(tmp_path / "repo" / "handsculpt_camera" / "hand_landmarker.task")
    # Nothing missing: the tracker's own module comes with the handsculpt wheel.
    assert lines["MISSING"] == "-", lines["MISSING"]
