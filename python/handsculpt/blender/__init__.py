"""HandSculpt inside Blender: the bpy-dependent library the add-on and batch jobs call.

Importing this subpackage imports ``bpy``; ``import handsculpt`` does not import it.

In the scene: an anchor Empty maps the hand's millimetres (tracker space) to scene units; the
projection centre and the preview of the hand surface are its children (their coordinates are
hand mm). A bound mesh carries its binding as point attributes (hs_uv, hs_distance, hs_weight,
hs_mapped) and the ID property mesh["handsculpt"]; the HandSculpt Geometry Nodes modifier adds
Strength x hs_offset to its positions, and deform_object writes hs_offset each frame. All of it
is mesh data: it is saved with the .blend and follows undo.

    import handsculpt.blender as hsb
    anchor = hsb.ensure_anchor()
    settings = hsb.BindSettings(center_distance_mm=250.0)
    hsb.place_center(anchor, grid5, settings, palm_sign=model.palm_sign)
    hsb.bind_object(obj, anchor, grid5, settings, palm_sign=model.palm_sign)
    hsb.deform_object(obj, anchor, new_grid5)      # every frame

Blender 4.2 to 5.x: the API paths that changed are feature-detected (see nodes.py).
"""

from ._common import (ATTR_BASE, ATTR_DISTANCE, ATTR_MAPPED, ATTR_MAPPING, ATTR_OFFSET, ATTR_UV,
                      ATTR_WEIGHT, MODIFIER_NAME, NODE_GROUP_NAME, PROP_KEY, ROLE_KEY,
                      BindingMismatch, BindSettings, NotBoundError, local_from_anchor,
                      world_matrix)
from .binding import (bake_shape_key, bind_object, binding_info, clear_cache, deform_object,
                      is_bound, load_binding, mapping_colors, reset_offsets, unbind_object,
                      write_mapping_view)
from .nodes import ensure_modifier, ensure_node_group, find_modifier, get_strength, set_strength
from .scene import (PARALLEL_MARKER_MM, center_location, ensure_anchor, ensure_center,
                    find_center, find_preview, palm_frame, place_center, update_preview)
from .sources import (armature_grid, default_bone_names, find_finger_chains, log_grid_at_frame,
                      log_time)

__all__ = [
    "ATTR_BASE", "ATTR_DISTANCE", "ATTR_MAPPED", "ATTR_MAPPING", "ATTR_OFFSET", "ATTR_UV", "ATTR_WEIGHT",
    "MODIFIER_NAME", "NODE_GROUP_NAME", "PARALLEL_MARKER_MM", "PROP_KEY", "ROLE_KEY",
    "BindSettings", "BindingMismatch", "NotBoundError",
    "armature_grid", "bake_shape_key", "bind_object", "binding_info", "center_location",
    "clear_cache", "default_bone_names", "deform_object", "ensure_anchor", "ensure_center",
    "ensure_modifier", "ensure_node_group", "find_center", "find_finger_chains",
    "find_modifier", "find_preview", "get_strength", "is_bound", "load_binding",
    "local_from_anchor", "log_grid_at_frame", "log_time", "mapping_colors", "palm_frame",
    "place_center", "reset_offsets", "set_strength", "unbind_object", "update_preview",
    "world_matrix", "write_mapping_view",
]
