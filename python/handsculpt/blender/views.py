"""What a bound mesh shows besides its deformation: the mapping view, and the shape-key bake.

The mapping view colours each vertex by where it sits on the hand (the paper's plates). On an
object bound to both hands a vertex takes the colours of the hand with the larger blend weight,
the hand that moves it most (on a tie, the first in HANDS order; unmapped by both: grey), so
the view shows the hands' regions side by side and where their influence changes.
"""

from __future__ import annotations

import bpy
import numpy as np

from . import storage
from ._common import ATTR_MAPPING, mesh_of, point_attribute, read_positions, remove_attribute, \
    tag_mesh
from .cache import tag
from .hands import dominant, pair_of
from .nodes import find_modifier


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def mapping_colors(uv: np.ndarray, weight: np.ndarray, mapped: np.ndarray) -> np.ndarray:
    """The paper's plates as (n, 4) float32 sRGB colours: (u, v) -> (u, v, 1 - (u + v) / 2)
    brightened into [40/255, 1], border vertices (weight < 1) white, unmapped grey."""
    uv = np.asarray(uv, dtype=np.float32)
    rgb = np.column_stack([uv[:, 0], uv[:, 1], 1.0 - 0.5 * (uv[:, 0] + uv[:, 1])])
    rgb = (40.0 + 215.0 * rgb) / 255.0
    rgb[np.asarray(weight) < 1.0] = 1.0
    rgb[~np.asarray(mapped, dtype=bool)] = 128.0 / 255.0
    rgba = np.ones((len(uv), 4), dtype=np.float32)
    rgba[:, :3] = rgb
    return rgba


def _hand_arrays(binding) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(uv, weight, mapped) of a binding; the earlier method has no border weights: every
    mapped vertex has weight 1."""
    weight = getattr(binding, "weight", None)
    if weight is None:
        weight = np.asarray(binding.mapped, dtype=np.float32)
    return np.asarray(binding.uv), np.asarray(weight), np.asarray(binding.mapped, dtype=bool)


def view_arrays(obj, binding=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(uv, weight, mapped) the mapping view shows: the one binding's (`binding`, or the
    stored one), or per vertex those of the hand with the larger blend weight."""
    hands = storage.bound_hands(obj)
    if binding is not None or len(hands) < 2:
        return _hand_arrays(binding or storage.load_binding(obj))
    bindings = {hand: storage.load_binding(obj, hand) for hand in hands}
    pair = pair_of(obj, bindings, storage.stored_rule(obj))
    pick = dominant(pair)
    each = [_hand_arrays(bindings[hand]) for hand in pair.hands]
    rows = np.arange(len(pick))
    return tuple(np.stack([arrays[k] for arrays in each])[pick, rows] for k in range(3))


def write_mapping_view(obj, enabled: bool, binding=None):
    """The mapping view: enabled writes the FLOAT_COLOR point attribute hs_mapping (colours of
    mapping_colors, stored linear; two hands: see the module's docstring) and makes it the
    active colour attribute; disabled removes it. Returns the attribute or None."""
    mesh = mesh_of(obj)
    if not enabled:
        remove_attribute(mesh, ATTR_MAPPING)
        tag(mesh)
        return None
    rgba = mapping_colors(*view_arrays(obj, binding))
    rgba[:, :3] = _srgb_to_linear(rgba[:, :3])
    attr = point_attribute(mesh, ATTR_MAPPING, "FLOAT_COLOR")
    attr.data.foreach_set("color", np.ascontiguousarray(rgba, dtype=np.float32).reshape(-1))
    colors = mesh.color_attributes
    if hasattr(colors, "active_color_name"):
        colors.active_color_name = ATTR_MAPPING
    else:
        colors.active_color = colors[ATTR_MAPPING]
    tag(mesh)
    return mesh.attributes[ATTR_MAPPING]


def bake_shape_key(obj, name: str = "HandSculpt"):
    """Stores the current deformed positions in the shape key `name` (created, with a Basis key
    first if the mesh has none; overwritten if it exists) and returns it. The positions are the
    evaluated mesh's with the modifiers after HandSculpt's switched off for the evaluation (a
    shape key is applied before all modifiers: baking theirs in would apply them twice). The
    key's value is left as it is (0 for a new key): set it to 1 and disable the modifier to use
    it."""
    mesh = mesh_of(obj)
    if mesh.is_editmode:
        raise ValueError(f"{obj.name}: leave edit mode before baking")
    mod = find_modifier(obj)
    hidden = []
    if mod is not None:
        after = list(obj.modifiers)[list(obj.modifiers).index(mod) + 1:]
        for other in after:
            if other.show_viewport:
                other.show_viewport = False
                hidden.append(other.name)
    try:
        depsgraph = bpy.context.evaluated_depsgraph_get()
        evaluated = obj.evaluated_get(depsgraph)
        result = evaluated.to_mesh()
        try:
            n = len(result.vertices)
            positions = read_positions(result)
        finally:
            evaluated.to_mesh_clear()
    finally:
        for other_name in hidden:
            obj.modifiers[other_name].show_viewport = True
    if n != len(mesh.vertices):
        raise ValueError(f"{obj.name}: the modifiers before {mod.name if mod else 'the end'} "
                         f"change the vertex count ({len(mesh.vertices)} -> {n}); cannot "
                         "bake to a shape key")
    if mesh.shape_keys is None or len(mesh.shape_keys.key_blocks) == 0:
        obj.shape_key_add(name="Basis", from_mix=False)
    key = mesh.shape_keys.key_blocks.get(name)
    if key is None:
        key = obj.shape_key_add(name=name, from_mix=False)
        # A stored shape, not applied: with the modifier still on, a key at full value would
        # deform the mesh twice. Blender 4.2 to 5.0 add keys at value 0, 5.1 and later at 1.
        key.value = 0.0
    key.data.foreach_set("co", positions.reshape(-1))
    tag_mesh(mesh)
    return key
