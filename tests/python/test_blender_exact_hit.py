"""The exact hit's extra data in Blender: rest corrections and fallback vertices are stored with
the binding, survive saving, and keep the bind pose exact through the modifier; files bound by
HandSculpt 0.1 (no such data) still load."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import handsculpt as hs  # noqa: E402
import handsculpt.blender as hsb  # noqa: E402
from handsculpt.hand import HandModel, gesture_angles  # noqa: E402

MODEL = HandModel()
CUP = MODEL.grid(gesture_angles("cup"))
GRASP = MODEL.grid(gesture_angles("grasp"))


@pytest.fixture
def near_bound():
    """A sphere around the palm, bound with P_c 2 mm in front of it: many rays graze the hand,
    so the binding has fallback vertices and rest corrections."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    hsb.clear_cache()
    anchor = hsb.ensure_anchor()
    anchor.scale = (0.001, 0.001, 0.001)  # hand mm -> metres
    bpy.context.view_layer.update()
    surface = hs.HandSurface(hs.extend_grid(CUP, 20.0))
    center = np.asarray(surface.palm_center) * 0.001
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=0.09,
                                         location=tuple(center))
    obj = bpy.context.active_object
    bpy.context.view_layer.update()
    settings = hsb.BindSettings(center_distance_mm=2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", hs.ProjectionWarning)
        binding = hsb.bind_object(obj, anchor, CUP, settings, palm_sign=MODEL.palm_sign)
    yield obj, anchor, binding
    hsb.clear_cache()


def evaluated(obj) -> np.ndarray:
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = obj.evaluated_get(depsgraph).to_mesh()
    try:
        out = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", out)
    finally:
        obj.evaluated_get(depsgraph).to_mesh_clear()
    return out.reshape(-1, 3)


def rest(obj) -> np.ndarray:
    out = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", out)
    return out.reshape(-1, 3)


def test_corrections_and_fallbacks_are_stored_and_survive_saving(near_bound, tmp_path):
    obj, anchor, binding = near_bound
    assert binding.fallback_count > 0 and len(binding.correction_index) > 0
    info = hsb.binding_info(obj)
    assert info["fallback_count"] == binding.fallback_count
    assert info["mapped_count"] == binding.mapped_count
    size = float(np.linalg.norm(np.ptp(rest(obj), axis=0)))
    # The bind pose through the modifier gives every vertex back.
    hsb.deform_object(obj, anchor, CUP)
    np.testing.assert_allclose(evaluated(obj), rest(obj), atol=1e-5 * size)
    moved = hsb.deform_object(obj, anchor, GRASP).copy()

    name = obj.name
    path = tmp_path / "near.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    hsb.clear_cache()
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects[name]
    anchor = bpy.data.objects[info["anchor"]]
    loaded = hsb.load_binding(obj)
    for field in ("correction_index", "correction", "fallback_index", "uv", "distance"):
        np.testing.assert_array_equal(getattr(loaded, field), getattr(binding, field))
    np.testing.assert_array_equal(hsb.deform_object(obj, anchor, GRASP), moved)
    hsb.deform_object(obj, anchor, CUP)
    np.testing.assert_allclose(evaluated(obj), rest(obj), atol=1e-5 * size)


def test_a_binding_of_0_1_without_the_sparse_lists_still_loads(near_bound):
    obj, anchor, binding = near_bound
    prop = obj.data[hsb.PROP_KEY]
    for key in ("correction_index", "correction", "fallback_index", "fallback_count"):
        del prop[key]
    hsb.clear_cache()
    loaded = hsb.load_binding(obj)
    assert len(loaded.correction_index) == 0 and loaded.fallback_count == 0
    np.testing.assert_array_equal(loaded.uv, binding.uv)
    hsb.deform_object(obj, anchor, GRASP)  # deforms, without the corrections


def test_a_damaged_correction_list_is_a_named_mismatch(near_bound):
    obj, _, _ = near_bound
    prop = obj.data[hsb.PROP_KEY]
    index = list(prop["correction_index"])
    prop["correction_index"] = np.asarray(index[::-1], dtype=np.int32)
    hsb.clear_cache()
    with pytest.raises(hsb.BindingMismatch, match="correction_index: row 1 is not a vertex index"):
        hsb.load_binding(obj)
