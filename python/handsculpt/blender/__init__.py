"""HandSculpt inside Blender: the bpy-dependent library the add-on and batch jobs call.

Importing this subpackage imports ``bpy``; ``import handsculpt`` does not import it.

In the scene: an anchor Empty maps the hands' millimetres (tracker space) to scene units; each
hand's projection centre and the preview of its surface are the anchor's children (their
coordinates are hand mm). A bound mesh carries a binding per hand ("left", "right") as point
attributes (hs_uv, hs_distance, hs_weight, hs_mapped; the second hand's with its name as a
suffix) and the ID property mesh["handsculpt"] (storage.py); the HandSculpt Geometry Nodes
modifier adds Strength x hs_offset to its positions, and deform_object writes hs_offset each
frame, blending the hands' offsets where the object is bound to both. All of it is mesh data: it
is saved with the .blend and follows undo.

    import handsculpt.blender as hsb
    anchor = hsb.ensure_anchor()
    settings = hsb.BindSettings(center_distance_mm=250.0)
    hsb.place_center(anchor, grid5, settings, palm_sign=model.palm_sign)
    hsb.bind_object(obj, anchor, grid5, settings, palm_sign=model.palm_sign)
    hsb.deform_object(obj, anchor, new_grid5)      # every frame

    # Both hands: bind each (the other's binding is kept), then move them together.
    hsb.bind_object(obj, anchor, left_grid5, settings, palm_sign=left.palm_sign, hand="left")
    hsb.bind_object(obj, anchor, right_grid5, settings, palm_sign=right.palm_sign, hand="right")
    hsb.deform_object(obj, anchor, {"left": new_left, "right": new_right})

Blender 4.2 to 5.x: the API paths that changed are feature-detected (see nodes.py).
"""

from ._common import (ATTR_BASE, ATTR_DISTANCE, ATTR_MAPPED, ATTR_MAPPING, ATTR_OFFSET, ATTR_UV,
                      ATTR_WEIGHT, HAND_KEY, MODIFIER_NAME, NODE_GROUP_NAME, PROP_KEY, ROLE_KEY,
                      BindingMismatch, BindSettings, NotBoundError, local_from_anchor,
                      world_matrix)
from .binding import (bind_object, clear_cache, deform_object, is_bound, reset_offsets,
                      unbind_object)
from .storage import binding_info, bound_hands, load_binding
from .views import bake_shape_key, mapping_colors, write_mapping_view
from .nodes import ensure_modifier, ensure_node_group, find_modifier, get_strength, set_strength
from .scene import (PARALLEL_MARKER_MM, center_location, ensure_anchor, ensure_center,
                    find_center, find_preview, palm_frame, place_center, update_preview)
from .sources import (armature_grid, default_bone_names, find_finger_chains, log_grid_at_frame,
                      log_time)

__all__ = [
    "ATTR_BASE", "ATTR_DISTANCE", "ATTR_MAPPED", "ATTR_MAPPING", "ATTR_OFFSET", "ATTR_UV", "ATTR_WEIGHT",
    "HAND_KEY", "MODIFIER_NAME", "NODE_GROUP_NAME", "PARALLEL_MARKER_MM", "PROP_KEY", "ROLE_KEY",
    "BindSettings", "BindingMismatch", "NotBoundError",
    "armature_grid", "bake_shape_key", "bind_object", "binding_info", "bound_hands",
    "center_location",
    "clear_cache", "default_bone_names", "deform_object", "ensure_anchor", "ensure_center",
    "ensure_modifier", "ensure_node_group", "find_center", "find_finger_chains",
    "find_modifier", "find_preview", "get_strength", "is_bound", "load_binding",
    "local_from_anchor", "log_grid_at_frame", "log_time", "mapping_colors", "palm_frame",
    "place_center", "reset_offsets", "set_strength", "unbind_object", "update_preview",
    "world_matrix", "write_mapping_view",
]
