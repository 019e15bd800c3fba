"""The hands in the scene: the anchor (tracker space), each hand's projection centre and preview.

The anchor is an Empty whose world matrix maps the hands' millimetres (tracker space) to scene
units; one anchor serves both hands (one tracker frame). Each hand's centre and preview are the
anchor's children with an identity parent inverse, so their local coordinates are hand
millimetres, and say whose they are by their role (ROLE_KEY) and hand (HAND_KEY); a centre or
preview without a hand (files saved before hands had names) is the right hand's.
"""

from __future__ import annotations

import bpy
import numpy as np

from .. import HandSurface, extend_grid
from ..hands import check_hand
from ._common import (HAND_KEY, ROLE_KEY, BindSettings, check_grid5, link_like,
                      parameters, surface_mm)

ANCHOR_NAME = "HandSculpt Anchor"
CENTER_NAME = "HandSculpt Centre"
PREVIEW_NAME = "HandSculpt Preview"
# Set on the centre Empty by place_center; a centre that was never placed is placed at bind.
PLACED_KEY = "handsculpt_placed"
# The preview's topology: [steps, triangles].
LAYOUT_KEY = "handsculpt_layout"
# In the parallel mode the centre is at infinity; the Empty marks the palm normal this far in
# front of the palm (mm). Only a marker: parallel rays follow the palm normal at bind.
PARALLEL_MARKER_MM = 1000.0


# The hand whose helper objects keep today's names; the other hand's names say which it is.
NAMED_HAND = "right"
# (anchor name, role, hand) -> the name of the child last found with it. Object.children walks
# every object in the file, and the live loop asks for the centre every frame: the name is
# checked first (still there, still the anchor's child, still that role and hand), the walk is
# the fallback.
_ROLE_CHILD: dict[tuple[str, str, str], str] = {}


def helper_name(base: str, hand: str) -> str:
    """The name of a new helper object of `hand`: today's name for the right hand."""
    return base if hand == NAMED_HAND else f"{base} ({hand})"


def _is(child, role: str, hand: str) -> bool:
    return child.get(ROLE_KEY) == role and child.get(HAND_KEY, NAMED_HAND) == hand


def _child_with_role(anchor, role: str, hand: str):
    key = (anchor.name, role, check_hand(hand))
    name = _ROLE_CHILD.get(key)
    if name is not None:
        child = bpy.data.objects.get(name)
        if child is not None and child.parent == anchor and _is(child, role, hand):
            return child
        del _ROLE_CHILD[key]
    for child in anchor.children:
        if _is(child, role, hand):
            _ROLE_CHILD[key] = child.name
            return child
    return None


def ensure_anchor(scene=None, name: str = ANCHOR_NAME, scale: float | None = None):
    """The hand anchor Empty named `name`, created (and linked into the scene) if missing.

    A new anchor maps millimetres to scene units: scale 0.001 / unit_settings.scale_length
    (0.001 in a default, metric scene) unless `scale` says otherwise. An existing anchor keeps
    its transform.
    """
    scene = scene or bpy.context.scene
    obj = bpy.data.objects.get(name)
    if obj is not None and obj.type != "EMPTY":
        raise ValueError(f"{name}: an object of type {obj.type} has this name; the hand anchor "
                         "must be an Empty")
    if obj is None:
        obj = bpy.data.objects.new(name, None)
        obj.empty_display_type = "ARROWS"
        obj.empty_display_size = 50.0          # mm: the axes of tracker space
        if scale is None:
            length = float(getattr(scene.unit_settings, "scale_length", 1.0) or 1.0)
            scale = 0.001 / length
        obj.scale = (scale, scale, scale)
        obj[ROLE_KEY] = "anchor"
    if obj.name not in scene.objects:
        scene.collection.objects.link(obj)
    return obj


def find_center(anchor, hand: str = "right"):
    """The projection-centre Empty of `hand` under the anchor, or None."""
    return _child_with_role(anchor, "center", hand)


def ensure_center(anchor, hand: str = "right"):
    """`hand`'s projection-centre Empty under the anchor (its location, in anchor space, is P_c
    in mm), created at the anchor's origin if missing (place_center puts it on the palm
    normal)."""
    center = find_center(anchor, hand)
    if center is not None:
        return center
    center = bpy.data.objects.new(helper_name(CENTER_NAME, hand), None)
    center.empty_display_type = "SPHERE"
    center.empty_display_size = 8.0           # mm
    center[ROLE_KEY] = "center"
    center[HAND_KEY] = hand
    center[PLACED_KEY] = False
    link_like(center, anchor)
    center.parent = anchor
    center.matrix_parent_inverse.identity()
    return center


def palm_frame(grid5_mm, settings: BindSettings, palm_sign: float = 1.0):
    """(palm centre, unit normal towards the palm side) of the hand surface, in mm."""
    surface = surface_mm(grid5_mm, settings)
    normal = np.asarray(surface.palm_normal, dtype=np.float64) * float(np.sign(palm_sign) or 1.0)
    return np.asarray(surface.palm_center, dtype=np.float64), normal


def center_location(grid5_mm, settings: BindSettings, palm_sign: float = 1.0) -> np.ndarray:
    """Where place_center puts the centre (anchor space, mm): central mode, the palm centre +
    d_c along the palm-side normal; parallel mode, PARALLEL_MARKER_MM in front of the palm."""
    center, normal = palm_frame(grid5_mm, settings, palm_sign)
    if settings.mode == "parallel":
        return center + PARALLEL_MARKER_MM * normal
    return center + settings.center_distance_mm * normal


def place_center(anchor, grid5_mm, settings: BindSettings | None = None, palm_sign: float = 1.0,
                 *, hand: str = "right"):
    """Puts `hand`'s centre Empty on the palm normal at d_c (settings.center_distance_mm: + in front
    of the palm, - behind the hand), palm_sign turning S_u x S_v towards the palm
    (HandModel.palm_sign). In the parallel mode P_c is at infinity: the Empty goes
    PARALLEL_MARKER_MM in front of the palm as a marker of the ray direction, and moving it does
    nothing. Returns the Empty."""
    settings = settings or BindSettings()
    center = ensure_center(anchor, hand)
    center.location = tuple(center_location(grid5_mm, settings, palm_sign))
    center[PLACED_KEY] = True
    return center


# ---------------------------------------------------------------------------------------------
# Preview


def _preview_topology(steps: int, triangles: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(loop vertex indices, loop starts, loop totals) of the preview: a steps x steps quad grid
    over (u, v), then optionally the 7x7 grid's 6x6x2 triangles."""
    idx = np.arange(steps * steps, dtype=np.int32).reshape(steps, steps)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1)
    loops = [quads.reshape(-1)]
    totals = [np.full(quads.shape[0] * quads.shape[1], 4, dtype=np.int32)]
    if triangles:
        g = np.arange(49, dtype=np.int32).reshape(7, 7) + steps * steps
        a, b, c, d = g[:-1, :-1], g[1:, :-1], g[1:, 1:], g[:-1, 1:]
        tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                               np.stack([a, c, d], -1).reshape(-1, 3)])
        loops.append(tris.reshape(-1))
        totals.append(np.full(len(tris), 3, dtype=np.int32))
    loop_vertices = np.concatenate(loops)
    loop_totals = np.concatenate(totals)
    loop_starts = np.concatenate([[0], np.cumsum(loop_totals)[:-1]]).astype(np.int32)
    return loop_vertices, loop_starts, loop_totals


def _rebuild_preview(mesh, vertex_count: int, steps: int, triangles: bool) -> None:
    loop_vertices, loop_starts, loop_totals = _preview_topology(steps, triangles)
    mesh.clear_geometry()
    mesh.vertices.add(vertex_count)
    mesh.loops.add(len(loop_vertices))
    mesh.loops.foreach_set("vertex_index", loop_vertices)
    mesh.polygons.add(len(loop_starts))
    mesh.polygons.foreach_set("loop_start", loop_starts)
    if not bpy.types.MeshPolygon.bl_rna.properties["loop_total"].is_readonly:
        mesh.polygons.foreach_set("loop_total", loop_totals)      # Blender before 4.0 (?)
    mesh.update(calc_edges=True)


def preview_points(grid5_mm, settings: BindSettings, steps: int = 24,
                   triangles: bool = False) -> np.ndarray:
    """The preview's vertices (anchor space, mm, float32): the surface sampled on a steps x steps
    (u, v) grid, then the 7x7 grid points when `triangles`."""
    grid7 = extend_grid(check_grid5(grid5_mm), settings.border_mm)
    surface = HandSurface(grid7, *parameters(grid7, settings.parameterization))
    t = np.linspace(0.0, 1.0, steps)
    uu, vv = np.meshgrid(t, t, indexing="ij")
    points = surface.evaluate(np.column_stack([uu.ravel(), vv.ravel()]))
    if triangles:
        points = np.concatenate([points, grid7.reshape(-1, 3)])
    return np.ascontiguousarray(points, dtype=np.float32)


def find_preview(anchor, hand: str = "right"):
    """The preview mesh object of `hand` under the anchor, or None."""
    return _child_with_role(anchor, "preview", hand)


def update_preview(anchor, grid5_mm, settings: BindSettings | None = None, steps: int = 24,
                   triangles: bool = False, *, hand: str = "right"):
    """`hand`'s preview mesh object under the anchor, showing the hand surface of grid5_mm (and with
    `triangles`, the 6x6x2 triangulated hand model through the 7x7 grid), created if missing.
    Positions are written in place with foreach_set; the topology is rebuilt only when steps or
    triangles change. Not rendered."""
    settings = settings or BindSettings()
    steps = int(steps)
    if steps < 2:
        raise ValueError(f"steps: expected at least 2, got {steps}")
    points = preview_points(grid5_mm, settings, steps, triangles)
    obj = find_preview(anchor, hand)
    if obj is None or obj.type != "MESH":
        name = helper_name(PREVIEW_NAME, hand)
        obj = bpy.data.objects.new(name, bpy.data.meshes.new(name))
        obj[ROLE_KEY] = "preview"
        obj[HAND_KEY] = hand
        obj.hide_render = True
        obj.show_wire = True
        link_like(obj, anchor)
        obj.parent = anchor
        obj.matrix_parent_inverse.identity()
    mesh = obj.data
    layout = [steps, int(bool(triangles))]
    stored = obj.get(LAYOUT_KEY)
    if stored is None or list(stored) != layout or len(mesh.vertices) != len(points):
        _rebuild_preview(mesh, len(points), steps, bool(triangles))
        obj[LAYOUT_KEY] = layout
    mesh.vertices.foreach_set("co", points.reshape(-1))
    mesh.update_tag()
    return obj
