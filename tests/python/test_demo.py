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
PLATES = ("apple", "face", "hands")
PICTURES = [f"{plate}-{state}.png" for plate in PLATES for state in "abc"]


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
    assert list(summary["plates"]) == list(PLATES)
    apple, face, hands = (summary["plates"][key] for key in PLATES)
    assert apple["center_distance_mm"] > 0 > face["center_distance_mm"]
    assert hands["center_distance_mm"] > 0
    for plate in (apple, face, hands):
        assert plate["mapped"] > 0.9 * plate["vertices"]
        assert plate["bind_ms"] > 0 and plate["deform_ms_mean"] > 0
    assert apple["max_displacement_mm"] > 1.0 and face["max_displacement_mm"] > 1.0
    # The two-hand plate ends where it starts (the sequence loops back to rest), moved between.
    assert hands["max_displacement_mm"] == 0.0 and hands["squeeze_displacement_mm"] > 10.0
    assert set(hands["mapped_per_hand"]) == {"left", "right"}
    assert hands["mapped_both"] <= min(hands["mapped_per_hand"].values())
    assert hands["rule"] == "distance"
    for key in PLATES:
        assert summary["render_s"][key] > 0


def test_pictures_are_not_blank(demo_out):
    tiles = [pixels(demo_out / name) for name in PICTURES]
    for name, tile in zip(PICTURES, tiles):
        assert tile[..., :3].std() > 0.02, name
    # The start and the end of each sequence differ (the object was deformed).
    for plate in range(len(PLATES)):
        start, end = tiles[3 * plate], tiles[3 * plate + 2]
        assert np.abs(start[..., :3] - end[..., :3]).mean() > 0.002
    sheet = pixels(demo_out / "contact-sheet.png")
    h, w = tiles[0].shape[:2]
    assert sheet.shape[0] > 3 * h and sheet.shape[1] > 3 * w
    assert sheet[..., :3].std() > 0.02


def srgb(linear) -> np.ndarray:
    linear = np.asarray(linear, dtype=np.float64)
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)


# The demo's world: colour (0.62, 0.66, 0.72) at strength 0.45, seen straight by the camera
# through the Standard view transform; 4 samples and the denoiser leave ~0.003 of noise.
BACKGROUND = srgb(0.45 * np.array([0.62, 0.66, 0.72]))
BACKGROUND_ATOL = 0.015
SHEET_GAP = 6


def test_pictures_show_the_world_where_nothing_is_and_the_sheet_holds_them(demo_out):
    w, h = demo.QUICK.resolution
    tiles = [pixels(demo_out / name) for name in PICTURES]
    for name, tile in zip(PICTURES, tiles):
        assert tile.shape == (h, w, 4), name
        # The camera frames the object and the hand with a margin: the bottom corners (rows
        # come bottom first) see only the world, the stamp is at the top.
        for corner in (tile[:8, :8, :3], tile[:8, -8:, :3]):
            np.testing.assert_allclose(corner.reshape(-1, 3).mean(0), BACKGROUND,
                                       atol=BACKGROUND_ATOL, err_msg=name)
        # Somewhere the object is: pixels far from the world's colour.
        assert (np.abs(tile[..., :3] - BACKGROUND).max(-1) > 0.2).mean() > 0.02, name
    # The contact sheet: plates as rows, a, b, c as columns, 6 px of white between; every tile
    # is the picture itself (both 8-bit PNGs), rows top first.
    sheet = pixels(demo_out / "contact-sheet.png")[::-1]
    assert sheet.shape[:2] == (SHEET_GAP + len(PLATES) * (h + SHEET_GAP),
                               SHEET_GAP + 3 * (w + SHEET_GAP))
    summary = json.loads((demo_out / "summary.json").read_text())
    assert summary["contact_sheet"]["size"] == [sheet.shape[1], sheet.shape[0]]
    white = np.ones(sheet.shape[:2], bool)
    for k, tile in enumerate(tiles):
        y, x = SHEET_GAP + (k // 3) * (h + SHEET_GAP), SHEET_GAP + (k % 3) * (w + SHEET_GAP)
        np.testing.assert_allclose(sheet[y:y + h, x:x + w, :3], tile[::-1, :, :3],
                                   atol=0.5 / 255, err_msg=PICTURES[k])
        white[y:y + h, x:x + w] = False
    np.testing.assert_array_equal(sheet[white][:, :3], 1.0)


def test_summary_follows_from_the_inputs_and_the_blend(demo_out, reopened):
    """The figures summary.json reports, recomputed from the demo's settings and from the
    saved .blend (its meshes, binding attributes and shape keys), not from the demo's code."""
    summary = json.loads((demo_out / "summary.json").read_text())
    config = demo.QUICK
    assert summary["resolution"] == list(config.resolution)
    assert summary["samples"] == config.samples
    for plate in (demo.APPLE, demo.FACE):
        reported = summary["plates"][plate.key]
        obj = reopened.objects[reported["object"]]
        mesh = obj.data
        assert reported["vertices"] == len(mesh.vertices)
        mapped = np.empty(len(mesh.vertices), bool)
        mesh.attributes[hsb.ATTR_MAPPED].data.foreach_get("value", mapped)
        assert reported["mapped"] == int(mapped.sum()) == hsb.binding_info(obj)["mapped_count"]
        assert reported["frames"] == config.frames
        # The pictures' frames: the frames nearest the plate's state times.
        times = np.linspace(0.0, sum(seconds for _, seconds in plate.sequence), config.frames)
        assert reported["state_frames"] == [int(np.argmin(np.abs(times - t))) + 1
                                            for t in plate.states]
        assert reported["center_distance_mm"] == plate.center_distance_mm
        assert reported["border_mm"] == plate.border_mm
        # Every frame is baked (key_step 1): a basis and one key per later frame; the last
        # key's largest move is the reported displacement (metres -> mm, 2 decimals).
        keys = mesh.shape_keys.key_blocks
        assert reported["baked_frames"] == len(keys) == config.frames
        basis = np.empty(len(mesh.vertices) * 3, np.float32)
        keys[0].data.foreach_get("co", basis)
        last = np.empty_like(basis)
        keys[-1].data.foreach_get("co", last)
        assert keys[-1].name == f"{plate.key} {config.frames:03d}"
        moved = np.linalg.norm((last - basis).reshape(-1, 3).astype(np.float64), axis=1)
        assert reported["max_displacement_mm"] == pytest.approx(moved.max() * 1e3, abs=0.006)
        assert np.all(moved[~mapped] == 0.0)              # unmapped vertices never move
        # Playing the file: the first frame shows the basis, the last the last key (the
        # modifier's offsets were reset to zero before saving).
        scene = next(sc for sc in reopened.scenes if obj.name in sc.objects)
        np.testing.assert_array_equal(_positions(scene, obj, scene.frame_start),
                                      basis.reshape(-1, 3))
        np.testing.assert_allclose(_positions(scene, obj, scene.frame_end), last.reshape(-1, 3),
                                   rtol=0, atol=1e-6)
        # The mapping view in the file: (40 + 215 (u, v, 1 - (u + v) / 2)) / 255 where the
        # weight is 1, white on the border ring, grey where unmapped.
        n = len(mesh.vertices)
        uv = np.empty(2 * n, np.float32)
        mesh.attributes[hsb.ATTR_UV].data.foreach_get("vector", uv)
        uv = uv.reshape(-1, 2).astype(np.float64)
        weight = np.empty(n, np.float32)
        mesh.attributes[hsb.ATTR_WEIGHT].data.foreach_get("value", weight)
        colour = np.empty(4 * n, np.float32)
        mesh.attributes[hsb.ATTR_MAPPING].data.foreach_get("color_srgb", colour)
        colour = colour.reshape(-1, 4)
        inner, ring = mapped & (weight >= 1.0), mapped & (weight < 1.0)
        assert inner.any() and ring.any()
        expected = (40.0 + 215.0 * np.column_stack([uv[:, 0], uv[:, 1],
                                                    1.0 - 0.5 * uv.sum(1)])) / 255.0
        # (stored linear, read back as sRGB by Blender in float32: measured up to 1.1e-4)
        np.testing.assert_allclose(colour[inner, :3], expected[inner], atol=3e-4)
        np.testing.assert_allclose(colour[ring, :3], 1.0, atol=1e-4)
        np.testing.assert_allclose(colour[~mapped, :3], 128.0 / 255.0, atol=3e-4)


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


def _shape_key_positions(obj) -> list[np.ndarray]:
    keys = obj.data.shape_keys.key_blocks
    out = []
    for key in keys:
        co = np.empty(len(obj.data.vertices) * 3, np.float32)
        key.data.foreach_get("co", co)
        out.append(co.reshape(-1, 3).astype(np.float64))
    return out


def test_two_hand_plate_squeezes_between_the_palms_and_returns(demo_out, reopened):
    """Plate 3 from the saved .blend: the ball narrows between the palms at the push (the side
    at the right palm moves in, the side at the left palm stays) and is back at rest at the
    sequence's rest frame (its last). The palms' line comes from the sequence's own grids (the
    palm quad's mean), not from the demo's code."""
    from handsculpt.devices.simulated_pair import SimulatedPair

    summary = json.loads((demo_out / "summary.json").read_text())
    reported = summary["plates"]["hands"]
    config, plate = demo.QUICK, demo.HANDS_PLATE
    scene = reopened.scenes[plate.title]
    ball = reopened.objects[reported["object"]]
    assert ball.name in scene.objects
    assert reported["vertices"] == len(ball.data.vertices)
    assert reported["frames"] == config.frames == scene.frame_end
    keys = _shape_key_positions(ball)
    assert reported["baked_frames"] == len(keys) == config.frames
    pair = SimulatedPair.default()
    times = np.linspace(0.0, pair.duration, config.frames)
    assert reported["state_frames"] == [int(np.argmin(np.abs(times - t))) + 1
                                        for t in plate.states]
    # Both hands' previews are in the scene, each animated by its own keys.
    previews = [o for o in scene.objects if o.get(hsb.ROLE_KEY) == "preview"]
    assert len(previews) == 2
    for preview in previews:
        hand = _shape_key_positions(preview)
        assert len(hand) == config.frames and np.abs(hand[0] - hand[-1]).max() < 1e-6
    # The palms' line, in world mm (the anchors map hand mm to metres at the origin).
    grids = pair.grids_at(times)
    centre = {h: grids[h][0, 1:, :2].reshape(-1, 3).mean(0) for h in ("left", "right")}
    axis = (centre["right"] - centre["left"]) / np.linalg.norm(centre["right"] - centre["left"])
    world = np.array(ball.matrix_world)
    rest = (keys[0] @ world[:3, :3].T + world[:3, 3]) * 1e3
    along = (rest - rest.mean(0)) @ axis
    near = np.linalg.norm(rest - rest.mean(0) - along[:, None] * axis, axis=1) <= 20.0

    def extent(points_mm):
        a = (points_mm - rest.mean(0)) @ axis
        return a[near].min(), a[near].max()

    level = pair.level_at(times)
    squeeze = int(np.argmax(level))
    assert reported["squeeze_frame"] == squeeze + 1
    squeezed = (keys[squeeze] @ world[:3, :3].T + world[:3, 3]) * 1e3
    (lo0, hi0), (lo1, hi1) = extent(rest), extent(squeezed)
    assert reported["width_rest_mm"] == pytest.approx(hi0 - lo0, abs=0.5)
    assert reported["width_squeeze_mm"] == pytest.approx(hi1 - lo1, abs=0.5)
    # Narrower: the right side follows the right palm's push (40 mm) most of the way in, the
    # left side (at the holding palm) hardly moves; the ball is squeezed, not carried.
    assert hi1 - lo1 < (hi0 - lo0) - 25.0
    assert hi0 - hi1 > 25.0 and abs(lo1 - lo0) < 3.0
    # Back at rest at the loop's rest frame, the last.
    assert level[-1] == 0.0
    np.testing.assert_allclose(keys[-1], keys[0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(_positions(scene, ball, scene.frame_end), keys[0], rtol=0,
                               atol=1e-6)
    # The mapping view shows each hand's influence: the side at the left palm bluer than the
    # side at the right palm, which is more orange.
    colour = np.empty(4 * len(rest), np.float32)
    ball.data.attributes[hsb.ATTR_MAPPING].data.foreach_get("color", colour)
    colour = colour.reshape(-1, 4)
    left_side, right_side = along < -0.8 * along.max(), along > 0.8 * along.max()
    assert colour[left_side, 2].mean() > colour[left_side, 0].mean()
    assert colour[right_side, 0].mean() > colour[right_side, 2].mean()
