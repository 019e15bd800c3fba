"""The demo (python -m handsculpt.demo --quick) end to end: it runs in a subprocess (it resets
Blender's data), then its .blend is reopened here and checked."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

import handsculpt
import handsculpt.blender as hsb
from handsculpt import demo

PYTHONPATH = str(Path(handsculpt.__file__).resolve().parent.parent)
PICTURES = [f"{plate}-{state}.png" for plate in ("apple", "face") for state in "abc"]


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    env = dict(os.environ)
    env["PYTHONPATH"] = PYTHONPATH + os.pathsep + env.get("PYTHONPATH", "")
    result = subprocess.run([sys.executable, "-m", "handsculpt.demo", "--out", str(out),
                             "--quick"], env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "bind" in result.stdout and "render" in result.stdout
    return out


@pytest.fixture
def reopened(demo_out):
    """The demo's .blend, opened with the add-on's scene settings registered (as the demo
    registers them from addon/, unless the add-on is already enabled)."""
    ours = not hasattr(bpy.types.Scene, "handsculpt")
    properties = demo.register_settings() if ours else None
    bpy.ops.wm.open_mainfile(filepath=str(demo_out / "demo.blend"))
    hsb.clear_cache()
    try:
        yield bpy.data
    finally:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        hsb.clear_cache()
        demo.unregister_settings(properties)


def pixels(path: Path) -> np.ndarray:
    image = bpy.data.images.load(str(path), check_existing=False)
    try:
        w, h = image.size
        data = np.empty(w * h * 4, np.float32)
        image.pixels.foreach_get(data)
    finally:
        bpy.data.images.remove(image)
    return data.reshape(h, w, 4)


def test_files_and_summary(demo_out):
    for name in ["demo.blend", "contact-sheet.png", "summary.json", *PICTURES]:
        assert (demo_out / name).is_file(), name
    summary = json.loads((demo_out / "summary.json").read_text())
    assert set(summary["plates"]) == {"apple", "face"}
    apple, face = summary["plates"]["apple"], summary["plates"]["face"]
    assert apple["center_distance_mm"] > 0 > face["center_distance_mm"]
    for plate in (apple, face):
        assert plate["mapped"] > 0.9 * plate["vertices"]
        assert plate["bind_ms"] > 0 and plate["deform_ms_mean"] > 0
        assert plate["max_displacement_mm"] > 1.0
    assert summary["render_s"]["apple"] > 0 and summary["render_s"]["face"] > 0


def test_pictures_are_not_blank(demo_out):
    tiles = [pixels(demo_out / name) for name in PICTURES]
    for name, tile in zip(PICTURES, tiles):
        assert tile[..., :3].std() > 0.02, name
    # The start and the end of each sequence differ (the object was deformed).
    for plate in range(2):
        start, end = tiles[3 * plate], tiles[3 * plate + 2]
        assert np.abs(start[..., :3] - end[..., :3]).mean() > 0.002
    sheet = pixels(demo_out / "contact-sheet.png")
    h, w = tiles[0].shape[:2]
    assert sheet.shape[0] > 2 * h and sheet.shape[1] > 3 * w
    assert sheet[..., :3].std() > 0.02


def _positions(scene, obj, frame: int) -> np.ndarray:
    scene.frame_set(frame)
    depsgraph = scene.view_layers[0].depsgraph
    depsgraph.update()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        co = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", co)
    finally:
        evaluated.to_mesh_clear()
    return co.reshape(-1, 3)


def test_blend_reopens_bound_and_animated(reopened):
    data = reopened
    for name, sign in (("Apple", 1.0), ("Face", -1.0)):
        obj = data.objects[name]
        assert hsb.is_bound(obj)
        assert hsb.find_modifier(obj) is not None
        assert obj.data.attributes.get(hsb.ATTR_MAPPING) is not None
        hsb.load_binding(obj)                  # the stored binding fits the mesh
        info = hsb.binding_info(obj)
        anchor = data.objects[info["anchor"]]
        assert hsb.find_center(anchor) is not None and hsb.find_preview(anchor) is not None
        assert np.sign(info["settings"]["center_distance_mm"]) == sign
        scene = next(s for s in data.scenes if obj.name in s.objects)
        assert anchor.name in scene.objects
        rest = _positions(scene, obj, scene.frame_start)
        end = _positions(scene, obj, scene.frame_end)
        assert np.abs(end - rest).max() > 1e-3, name     # metres: the shape keys play
        if hasattr(scene, "handsculpt"):                 # the add-on's panel state
            settings = scene.handsculpt
            assert settings.anchor == anchor
            assert settings.source == "SIMULATED" and settings.mapping_view
            assert not settings.engaged                  # the baked keys play alone
            assert settings.border_mm == pytest.approx(info["settings"]["border_mm"])
            assert settings.center_distance_mm == pytest.approx(
                info["settings"]["center_distance_mm"])
