"""Binding meshes to the hand, and deforming them.

A binding lives entirely in the mesh datablock, so it is saved with the .blend and restored by
undo: the per-vertex arrays as point attributes (hs_uv, hs_distance, hs_weight, hs_mapped), the
small ones and the settings in the ID property mesh["handsculpt"]. The deformation reaches the
mesh through the HandSculpt Geometry Nodes modifier, which adds Strength x hs_offset to the
positions: deform_object only writes hs_offset, the mesh's own positions are never changed.

Everything is in the object's local space: M = obj.matrix_world^-1 @ anchor.matrix_world maps
the hand's millimetres to it, so the object may be moved, rotated or scaled freely (before bind,
or between frames: the hand then moves relative to it).

Two methods (BindSettings.method): "ray", the paper's ray projection onto the B-spline hand
surface (the default), and "earlier", the method of the paper's §2 (hs.bind_earlier /
hs.deform_earlier: a Bezier surface on the 7x7 grid, a base plane fitted to the bind grid,
parallel projection along its normal, Q = H'(u, v) + d [(1 - alpha) N'(u, v) + alpha N0]_I).
An earlier-method binding stores uv, distance and mapped in the same attributes (hs_weight is
1 where mapped, 0 elsewhere: the method has no border weights) and the base plane in
mesh["handsculpt"] with "method": "earlier". The projection centre (P_c, the centre Empty,
center_world) is irrelevant to the earlier method and ignored.
"""

from __future__ import annotations

import atexit
import dataclasses
import uuid

import bpy
import numpy as np
from bpy.app.handlers import persistent

from .. import Binding, CentralProjection, EarlierBinding, HandSurface, ParallelProjection, \
    bind, bind_earlier, deform, deform_earlier, extend_grid
from ._common import (ATTR_BASE, ATTR_DISTANCE, ATTR_MAPPED, ATTR_MAPPING, ATTR_OFFSET, ATTR_UV,
                      ATTR_WEIGHT, BINDING_FORMAT, PROP_KEY, BindingMismatch, BindSettings,
                      NotBoundError, check_grid5, local_from_anchor, mesh_of, parameters,
                      point_attribute, read_positions, remove_attribute, tag_mesh,
                      transform_points, world_matrix)
from .nodes import (GROUP_VERSION_KEY, ensure_modifier, find_modifier, get_strength,
                    set_strength, sync_frozen, upgrade_modifier)
from .scene import PLACED_KEY, find_center, place_center

# The per-vertex binding arrays: attribute name -> (Blender type, foreach property, width,
# numpy dtype, Binding.to_arrays() key).
_VERTEX_ARRAYS = {
    ATTR_UV: ("FLOAT2", "vector", 2, np.float32, "uv"),
    ATTR_DISTANCE: ("FLOAT", "value", 1, np.float32, "distance"),
    ATTR_WEIGHT: ("FLOAT", "value", 1, np.float32, "weight"),
    ATTR_MAPPED: ("BOOLEAN", "value", 1, np.bool_, "mapped"),
}
ALL_ATTRIBUTES = (ATTR_UV, ATTR_DISTANCE, ATTR_WEIGHT, ATTR_MAPPED, ATTR_OFFSET, ATTR_MAPPING,
                  ATTR_BASE)
# The earlier method's plane vectors, stored in mesh[PROP_KEY] (EarlierBinding.to_arrays() keys).
_EARLIER_PLANE = ("base_origin", "base_normal", "rect_origin", "axis_u", "axis_v")


# ---------------------------------------------------------------------------------------------
# Cache of what deform_object needs per frame


@dataclasses.dataclass
class _Entry:
    binding: Binding
    settings: BindSettings
    mode: str
    direction: np.ndarray          # parallel mode: ray direction (local)
    bind_center: np.ndarray        # central mode: P_c at bind (local)
    params_u: np.ndarray
    params_v: np.ndarray
    count: int
    rest: np.ndarray               # (n, 3) float32, the mesh's positions + hs_base (_rest)
    offsets: np.ndarray            # (n, 3) float32, the output buffer
    surface: HandSurface | None = None
    method: str = "ray"            # "ray" (binding is a Binding) or "earlier" (an EarlierBinding)
    positions: np.ndarray | None = None  # earlier method: (n, 3) float32 deformed positions
    rest_valid: bool = False       # rest still matches the mesh (see _rest)
    rest_age: int = 0              # frames since rest was read
    frozen: bool = False           # the mesh had an hs_base when rest was read
    synced_frozen: bool | None = None  # what the modifier's Frozen Shape input was set to


_CACHE: dict[tuple[str, str], _Entry] = {}

# The rest shape is read from the mesh (foreach_get, which also makes Blender copy the position
# array it shares with the evaluated mesh) only when it may have changed: on a new entry, while
# the object is in another mode than Object mode, after a depsgraph update that changed the
# mesh's geometry when we had not tagged it ourselves (an edit, undo, a script or operator),
# and at the latest every REST_REFRESH_FRAMES frames (for a change that reached the depsgraph
# in the same update as one of our frames). clear_cache() forgets it too.
REST_REFRESH_FRAMES = 30
_TAGGED: set[str] = set()          # meshes we tagged since the last depsgraph update


def clear_cache() -> None:
    """Forgets every cached binding, surface and rest shape (they are reloaded from the mesh on
    demand). Call it after changing a bound mesh's positions from a script when no depsgraph
    update runs before the next deform_object."""
    _CACHE.clear()


def _tag(mesh) -> None:
    _TAGGED.add(mesh.name)
    tag_mesh(mesh)


@persistent
def _on_depsgraph_update(_scene, depsgraph) -> None:
    """Marks the cached rest shapes stale whose mesh changed by other hands than ours."""
    if not _CACHE:
        _TAGGED.clear()
        return
    changed = {update.id.original.name for update in depsgraph.updates
               if update.is_updated_geometry and isinstance(update.id, bpy.types.Mesh)}
    for (obj_name, _), entry in _CACHE.items():
        obj = bpy.data.objects.get(obj_name)
        if obj is None or obj.mode != "OBJECT" or obj.data is None or \
                (obj.data.name in changed and obj.data.name not in _TAGGED):
            entry.rest_valid = False
    _TAGGED.clear()


def _ours(handler) -> bool:
    return getattr(handler, "__name__", "") == _on_depsgraph_update.__name__ and \
        getattr(handler, "__module__", "") == __name__


def _watch_depsgraph() -> None:
    handlers = bpy.app.handlers.depsgraph_update_post
    if not any(_ours(h) for h in handlers):
        handlers.append(_on_depsgraph_update)
        atexit.register(_unwatch_depsgraph)


def _unwatch_depsgraph() -> None:
    """Removes the handler before the interpreter goes: bpy as a module before 5.0 crashes at
    exit when a Python handler is still registered."""
    atexit.unregister(_unwatch_depsgraph)
    handlers = bpy.app.handlers.depsgraph_update_post
    for handler in [h for h in handlers if _ours(h)]:
        handlers.remove(handler)


def _forget(name: str) -> None:
    for key in [k for k in _CACHE if k[0] == name]:
        del _CACHE[key]


# ---------------------------------------------------------------------------------------------
# Reading and writing the stored binding


def _prop(obj):
    mesh = mesh_of(obj)
    prop = mesh.get(PROP_KEY)
    if prop is None:
        raise NotBoundError(f"{obj.name}: not bound to the hand (bind it first)")
    return mesh, prop


def is_bound(obj) -> bool:
    """Whether obj's mesh carries a HandSculpt binding (even one that no longer fits the mesh:
    load_binding says)."""
    return getattr(obj, "type", None) == "MESH" and PROP_KEY in obj.data


def binding_info(obj) -> dict:
    """The stored binding's small data as plain Python (settings, counts, anchor name, id)."""
    _, prop = _prop(obj)
    return prop.to_dict()


def _mismatch(obj, what: str) -> BindingMismatch:
    return BindingMismatch(f"{obj.name}: {what}; re-bind the object to sculpt it again")


def _check_count(obj, mesh, prop) -> int:
    try:
        count = int(prop["vertex_count"])
    except (KeyError, TypeError, ValueError):
        raise _mismatch(obj, "its binding data is incomplete (no vertex count)") from None
    n = len(mesh.vertices)
    if n != count:
        raise _mismatch(obj, f"the mesh has {n} vertices but had {count} when it was bound")
    return count


def _read_vertex_arrays(obj, mesh, count: int) -> dict[str, np.ndarray]:
    arrays = {}
    for name, (data_type, prop_name, width, dtype, key) in _VERTEX_ARRAYS.items():
        attr = mesh.attributes.get(name)
        if attr is None or attr.data_type != data_type or attr.domain != "POINT":
            raise _mismatch(obj, f"the binding attribute {name} ({data_type}, point) is missing")
        values = np.empty(count * width, dtype=dtype)
        attr.data.foreach_get(prop_name, values)
        arrays[key] = values.reshape(count, width) if width > 1 else values
    return arrays


def _stored_method(prop) -> str:
    return str(prop.get("method", "ray"))


# The binding's sparse per-vertex lists (rest corrections, fallback vertices), kept in
# mesh[PROP_KEY] as int32 / float64 arrays, and left out when empty (bindings of 0.1 have none).
_SPARSE = {"correction_index": (np.int32, np.uint32, (-1,)),
           "correction": (np.float64, np.float32, (-1, 3)),
           "fallback_index": (np.int32, np.uint32, (-1,))}


def _sparse_props(arrays: dict) -> dict:
    return {key: np.asarray(arrays[key], dtype=stored).reshape(-1)
            for key, (stored, _, _) in _SPARSE.items() if len(arrays[key])}


def _read_sparse(prop) -> dict:
    out = {key: np.asarray(prop[key], dtype=stored).reshape(shape).astype(loaded)
           for key, (stored, loaded, shape) in _SPARSE.items() if key in prop}
    if "correction_index" in out and "correction" not in out:
        out["correction"] = np.zeros((0, 3), np.float32)  # from_arrays names the mismatch
    return out


def load_binding(obj) -> Binding | EarlierBinding:
    """The binding stored in obj's mesh: a Binding (method "ray") or an EarlierBinding (method
    "earlier"). BindingMismatch when the mesh's vertex count changed since bind or the stored
    data is missing or damaged; NotBoundError when there is none."""
    mesh, prop = _prop(obj)
    count = _check_count(obj, mesh, prop)
    arrays = _read_vertex_arrays(obj, mesh, count)
    method = _stored_method(prop)
    if method not in ("ray", "earlier"):
        raise _mismatch(obj, f"its binding uses an unknown method {method!r}")
    if method == "earlier":
        try:
            return EarlierBinding.from_arrays(
                uv=arrays["uv"], distance=arrays["distance"], mapped=arrays["mapped"],
                **{key: np.asarray(prop[key], dtype=np.float64) for key in _EARLIER_PLANE})
        except KeyError as exc:
            raise _mismatch(obj, f"its binding data is incomplete (no {exc.args[0]})") from None
        except ValueError as exc:
            raise _mismatch(obj, f"its binding data is damaged ({exc})") from None
    try:
        return Binding.from_arrays(
            **arrays,
            params_u=np.asarray(prop["params_u"], dtype=np.float64),
            params_v=np.asarray(prop["params_v"], dtype=np.float64),
            control_points=np.asarray(prop["control_points"], dtype=np.float64).reshape(9, 9, 3),
            projection_mode=str(prop["projection_mode"]),
            projection_center=np.asarray(prop["projection_center"], dtype=np.float64),
            projection_direction=np.asarray(prop["projection_direction"], dtype=np.float64),
            refined=bool(prop["refined"]),
            refine_failures=int(prop["refine_failures"]),
            **_read_sparse(prop))
    except KeyError as exc:
        raise _mismatch(obj, f"its binding data is incomplete (no {exc.args[0]})") from None
    except ValueError as exc:
        raise _mismatch(obj, f"its binding data is damaged ({exc})") from None


def _write_vertex_arrays(mesh, arrays: dict[str, np.ndarray]) -> None:
    for name, (data_type, prop_name, width, dtype, key) in _VERTEX_ARRAYS.items():
        values = np.ascontiguousarray(arrays[key], dtype=dtype).reshape(-1)
        point_attribute(mesh, name, data_type).data.foreach_set(prop_name, values)


def _write_offsets(mesh, offsets: np.ndarray) -> None:
    point_attribute(mesh, ATTR_OFFSET, "FLOAT_VECTOR").data.foreach_set("vector",
                                                                        offsets.reshape(-1))


# ---------------------------------------------------------------------------------------------
# Bind


def _center_world(anchor, center_world=None) -> np.ndarray | None:
    if center_world is not None:
        point = np.asarray(center_world, dtype=np.float64).reshape(-1)
        if point.shape != (3,) or not np.isfinite(point).all():
            raise ValueError(f"center_world: expected 3 finite numbers, got {center_world}")
        return point
    center = find_center(anchor) if anchor is not None else None
    if center is None:
        return None
    return world_matrix(center)[:3, 3]


def _to_local(obj, point_world: np.ndarray) -> np.ndarray:
    return transform_points(np.linalg.inv(world_matrix(obj)), point_world)


def _new_entry(binding, settings: BindSettings, count: int) -> _Entry:
    if isinstance(binding, EarlierBinding):
        empty = np.zeros(3, dtype=np.float64)
        return _Entry(binding=binding, settings=settings, mode="earlier", direction=empty,
                      bind_center=empty, params_u=empty[:0], params_v=empty[:0], count=count,
                      rest=np.empty((count, 3), dtype=np.float32),
                      offsets=np.zeros((count, 3), dtype=np.float32), method="earlier",
                      positions=np.empty((count, 3), dtype=np.float32))
    projection = binding.projection
    return _Entry(binding=binding, settings=settings, mode=projection.mode,
                  direction=np.asarray(projection.direction, dtype=np.float64),
                  bind_center=np.asarray(projection.center, dtype=np.float64),
                  params_u=np.asarray(binding.params_u, dtype=np.float64),
                  params_v=np.asarray(binding.params_v, dtype=np.float64),
                  count=count, rest=np.empty((count, 3), dtype=np.float32),
                  offsets=np.zeros((count, 3), dtype=np.float32))


def _vector_attribute(mesh, name: str):
    """The POINT FLOAT_VECTOR attribute `name`, or None."""
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != "POINT" or attr.data_type != "FLOAT_VECTOR":
        return None
    return attr


def _read_vector(mesh, name: str) -> np.ndarray | None:
    attr = _vector_attribute(mesh, name)
    if attr is None:
        return None
    values = np.empty((len(mesh.vertices), 3), dtype=np.float32)
    attr.data.foreach_get("vector", values.reshape(-1))
    return values


def _bound_rest(mesh, out: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
    """The shape a binding starts from: the mesh's own positions plus the clutch's frozen
    displacement hs_base where there is one; and whether there is one."""
    rest = read_positions(mesh, out)
    base = _read_vector(mesh, ATTR_BASE)
    if base is not None:
        rest += base
    return rest, base is not None


def _rest(obj, mesh, entry: _Entry) -> np.ndarray:
    """entry.rest, the binding's rest shape (_bound_rest), read again when it may be stale."""
    if entry.rest_valid and entry.rest_age < REST_REFRESH_FRAMES and obj.mode == "OBJECT":
        entry.rest_age += 1
        return entry.rest
    rest, frozen = _bound_rest(mesh, entry.rest)
    _remember_rest(entry, obj, frozen)
    return rest


def _remember_rest(entry: _Entry, obj, frozen: bool) -> None:
    entry.frozen = frozen
    entry.rest_age = 0
    entry.rest_valid = obj.mode == "OBJECT"
    _watch_depsgraph()


def _freeze_shown_shape(obj, mesh) -> None:
    """The clutch: folds what the modifier shows now (Strength x hs_offset) into hs_base, the
    unscaled displacement the next binding starts from. The mesh's positions are not touched."""
    base = _read_vector(mesh, ATTR_BASE)
    offsets = _read_vector(mesh, ATTR_OFFSET)
    mod = find_modifier(obj)
    if offsets is not None and mod is not None and mod.node_group is not None and \
            mod.show_viewport:
        shown = np.float32(get_strength(obj)) * offsets
        base = shown if base is None else base + shown
    if base is not None and base.any():
        point_attribute(mesh, ATTR_BASE, "FLOAT_VECTOR").data.foreach_set("vector",
                                                                          base.reshape(-1))


def bind_object(obj, anchor, grid5_mm, settings: BindSettings | None = None,
                palm_sign: float = 1.0, *, from_shown_shape: bool = False) -> Binding:
    """Binds obj's mesh to the hand surface of grid5_mm (hand mm, the anchor's space).

    In obj's local space: the 7x7 grid extend_grid(grid5_mm, border_mm) through M, its
    parameters (chord or uniform) from that bind pose; central mode: P_c the centre Empty's
    world position in local space (the centre is placed by place_center first if the anchor has
    none or it was never placed); parallel mode: rays along the palm normal, travelling onto the
    palm (palm_sign turns S_u x S_v towards the palm, as HandModel.palm_sign). Stores the
    binding in the mesh (attributes and mesh[PROP_KEY]), adds the modifier (at the top of the
    stack when it is new), sets its Strength and zeroes the offsets. Refuses a mesh in edit
    mode (its vertex data is not current there).

    settings.method "earlier" binds with the paper's §2 method instead (hs.bind_earlier on the
    same local 7x7 grid) and returns an EarlierBinding; the projection centre is not used (nor
    placed) then, nor palm_sign (the base normal is oriented by the core).

    from_shown_shape (the clutch's Engage) binds from the shape the modifier shows now instead
    of the mesh's own: that shape is kept as the unscaled displacement hs_base, which the
    modifier adds, so the mesh data itself stays untouched. A plain bind starts from the mesh's
    own positions again (and drops hs_base)."""
    settings = settings or BindSettings()
    mesh = mesh_of(obj)
    if mesh.is_editmode:
        raise ValueError(f"{obj.name}: leave edit mode before binding")
    if from_shown_shape and is_bound(obj):
        _freeze_shown_shape(obj, mesh)
    elif not from_shown_shape:
        remove_attribute(mesh, ATTR_BASE)
    grid5 = check_grid5(grid5_mm)
    matrix = local_from_anchor(obj, anchor)
    grid7_mm = extend_grid(grid5, settings.border_mm)
    grid7 = transform_points(matrix, grid7_mm)
    if settings.method == "earlier":
        return _bind_earlier(obj, mesh, anchor, settings, matrix, grid7, palm_sign)
    u, v = parameters(grid7, settings.parameterization)
    surface = HandSurface(grid7, u, v)

    if settings.mode == "central":
        center = find_center(anchor)
        if center is None or not center.get(PLACED_KEY, False):
            center = place_center(anchor, grid5, settings, palm_sign)
        projection = CentralProjection(_to_local(obj, world_matrix(center)[:3, 3]))
    else:
        hand = HandSurface(grid7_mm, u, v)
        towards_palm = -float(np.sign(palm_sign) or 1.0) * np.asarray(hand.palm_normal)
        direction = matrix[:3, :3] @ towards_palm
        projection = ParallelProjection(direction / np.linalg.norm(direction))

    rest, frozen = _bound_rest(mesh)
    binding = bind(rest, surface, projection, refine=settings.refine, ramp=settings.ramp)
    arrays = binding.to_arrays()

    first = find_modifier(obj) is None
    _write_vertex_arrays(mesh, arrays)
    _write_offsets(mesh, np.zeros((len(rest), 3), dtype=np.float32))
    mesh[PROP_KEY] = {
        "format": BINDING_FORMAT,
        "binding_id": uuid.uuid4().hex,
        "vertex_count": len(rest),
        "mapped_count": int(binding.mapped_count),
        "anchor": anchor.name,
        "palm_sign": float(palm_sign),
        "settings": settings.to_dict(),
        "params_u": np.asarray(arrays["params_u"], dtype=np.float64),
        "params_v": np.asarray(arrays["params_v"], dtype=np.float64),
        "control_points": np.asarray(arrays["control_points"], dtype=np.float64).reshape(-1),
        "projection_mode": str(arrays["projection_mode"]),
        "projection_center": np.asarray(arrays["projection_center"], dtype=np.float64),
        "projection_direction": np.asarray(arrays["projection_direction"], dtype=np.float64),
        "refined": bool(arrays["refined"]),
        "refine_failures": int(arrays["refine_failures"]),
        "fallback_count": int(binding.fallback_count),
        **_sparse_props(arrays),
        # For reference: the bind pose's hand-to-local matrix and 7x7 grid (local units).
        "bind_matrix": matrix.reshape(-1),
        "bind_grid": grid7.reshape(-1),
    }
    ensure_modifier(obj, first=first)
    set_strength(obj, settings.strength)
    sync_frozen(obj, frozen)
    if mesh.attributes.get(ATTR_MAPPING) is not None:
        write_mapping_view(obj, True, binding)

    _forget(obj.name)
    entry = _new_entry(binding, settings, len(rest))
    entry.surface = surface
    entry.rest[:] = rest
    _remember_rest(entry, obj, frozen)
    entry.synced_frozen = frozen
    _CACHE[(obj.name, mesh[PROP_KEY]["binding_id"])] = entry
    _tag(mesh)
    return binding


def _bind_earlier(obj, mesh, anchor, settings: BindSettings, matrix: np.ndarray,
                  grid7: np.ndarray, palm_sign: float) -> EarlierBinding:
    rest, frozen = _bound_rest(mesh)
    binding = bind_earlier(rest, grid7)
    arrays = binding.to_arrays()
    mapped = np.asarray(arrays["mapped"], dtype=bool)
    first = find_modifier(obj) is None
    _write_vertex_arrays(mesh, {"uv": arrays["uv"], "distance": arrays["distance"],
                                "weight": mapped.astype(np.float32), "mapped": mapped})
    _write_offsets(mesh, np.zeros((len(rest), 3), dtype=np.float32))
    prop = {
        "format": BINDING_FORMAT,
        "method": "earlier",
        "binding_id": uuid.uuid4().hex,
        "vertex_count": len(rest),
        "mapped_count": int(binding.mapped_count),
        "anchor": anchor.name,
        "palm_sign": float(palm_sign),
        "settings": settings.to_dict(),
        "bind_matrix": matrix.reshape(-1),
        "bind_grid": grid7.reshape(-1),
    }
    for key in _EARLIER_PLANE:
        prop[key] = np.asarray(arrays[key], dtype=np.float64).reshape(3)
    mesh[PROP_KEY] = prop
    ensure_modifier(obj, first=first)
    set_strength(obj, settings.strength)
    sync_frozen(obj, frozen)
    if mesh.attributes.get(ATTR_MAPPING) is not None:
        write_mapping_view(obj, True, binding)

    _forget(obj.name)
    entry = _new_entry(binding, settings, len(rest))
    entry.rest[:] = rest
    _remember_rest(entry, obj, frozen)
    entry.synced_frozen = frozen
    _CACHE[(obj.name, mesh[PROP_KEY]["binding_id"])] = entry
    _tag(mesh)
    return binding


def unbind_object(obj) -> None:
    """Removes the binding: the attributes (and the mapping view), mesh[PROP_KEY] and the
    modifier (and the node group once nothing uses it). The mesh's positions were never changed
    and stay as they are."""
    mesh = mesh_of(obj)
    for name in ALL_ATTRIBUTES:
        remove_attribute(mesh, name)
    if PROP_KEY in mesh:
        del mesh[PROP_KEY]
    mod = find_modifier(obj)
    group = None
    if mod is not None:
        group = mod.node_group
        obj.modifiers.remove(mod)
    if group is not None and group.users == 0 and GROUP_VERSION_KEY in group:
        bpy.data.node_groups.remove(group)
    _forget(obj.name)
    tag_mesh(mesh)


# ---------------------------------------------------------------------------------------------
# Deform


def _entry(obj) -> _Entry:
    mesh, prop = _prop(obj)
    key = (obj.name, str(prop.get("binding_id", "")))
    entry = _CACHE.get(key)
    if entry is not None and entry.count != len(mesh.vertices):
        del _CACHE[key]
        entry = None
    if entry is None:
        binding = load_binding(obj)            # BindingMismatch when the mesh changed
        settings = BindSettings.from_dict(prop.get("settings", {}))
        if isinstance(binding, EarlierBinding) and settings.method != "earlier":
            settings = dataclasses.replace(settings, method="earlier")
        _forget(obj.name)
        upgrade_modifier(obj)                  # a file saved by an older version
        entry = _new_entry(binding, settings, len(binding))
        _CACHE[key] = entry
    return entry


def deform_object(obj, anchor, grid5_mm, *, center_world=None) -> np.ndarray:
    """Deforms obj to the hand of grid5_mm: refits the object's cached surface (in local space,
    with the bind's parameters), runs the core's deform with offsets=True into a cached float32
    buffer and writes it to hs_offset with foreach_set, then tags the mesh.

    anchor None means the anchor named at bind. The central mode's P_c is center_world (a
    world-space point) if given, else the anchor's centre Empty, else the bind-time centre. Returns the (n, 3) float32 offsets (local units,
    before Strength): a cached buffer the next call overwrites. A mesh in edit mode is left
    alone (its attribute writes would be lost) and the last offsets are returned.
    BindingMismatch when the vertex count changed since bind. The rest shape (the mesh's
    positions plus hs_base) is cached between frames and read again when the mesh may have
    changed (see _rest; clear_cache() forces it).

    An earlier-method binding deforms with hs.deform_earlier on the current local grid and the
    bind's alpha, the offsets being the deformed positions minus the rest positions;
    center_world is ignored there."""
    entry = _entry(obj)
    mesh = obj.data
    if mesh.is_editmode:
        return entry.offsets
    if anchor is None:
        name = str(mesh[PROP_KEY].get("anchor", ""))
        anchor = bpy.data.objects.get(name)
        if anchor is None:
            raise ValueError(f"{obj.name}: its hand anchor {name!r} is not in the file")
    if len(mesh.vertices) != entry.count:
        _forget(obj.name)
        raise _mismatch(obj, f"the mesh has {len(mesh.vertices)} vertices but had "
                             f"{entry.count} when it was bound")
    to_local = np.linalg.inv(world_matrix(obj))       # world -> obj's local space
    placement = to_local @ world_matrix(anchor)       # hand mm -> obj's local space
    if entry.method != "earlier" and entry.surface is not None:
        # The live path: extend, place and refit in one call (it checks the grid too).
        try:
            entry.surface.refit_hand(grid5_mm, entry.settings.border_mm, placement)
        except (TypeError, ValueError):
            check_grid5(grid5_mm)                     # a bad grid: the other paths' message
            raise
        grid7 = None
    else:
        grid7 = transform_points(placement,
                                 extend_grid(check_grid5(grid5_mm), entry.settings.border_mm))
    if entry.method == "earlier":
        rest = _rest(obj, mesh, entry)
        deform_earlier(entry.binding, rest, grid7, entry.settings.alpha, out=entry.positions)
        np.subtract(entry.positions, rest, out=entry.offsets)
        _write_frame(obj, mesh, entry)
        return entry.offsets
    if entry.surface is None:
        entry.surface = HandSurface(grid7, entry.params_u, entry.params_v)
    if entry.mode == "central":
        point = _center_world(anchor, center_world)
        center = entry.bind_center if point is None else transform_points(to_local, point)
        projection = CentralProjection(center)
    else:
        projection = ParallelProjection(entry.direction)
    deform(entry.binding, _rest(obj, mesh, entry), entry.surface, projection,
           out=entry.offsets, offsets=True)
    _write_frame(obj, mesh, entry)
    return entry.offsets


def _write_frame(obj, mesh, entry: _Entry) -> None:
    """A frame's offsets to hs_offset, the modifier's Frozen Shape input in step with hs_base
    (it picks the plain node branch), and the tag that makes the depsgraph take them up."""
    _write_offsets(mesh, entry.offsets)
    if entry.synced_frozen is not entry.frozen:
        sync_frozen(obj, entry.frozen)
        entry.synced_frozen = entry.frozen
    _tag(mesh)


def reset_offsets(obj) -> None:
    """Zeroes hs_offset (the rest shape through the modifier)."""
    entry = _entry(obj)
    entry.offsets.fill(0.0)
    _write_offsets(obj.data, entry.offsets)
    _tag(obj.data)


# ---------------------------------------------------------------------------------------------
# Mapping view and baking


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


def write_mapping_view(obj, enabled: bool, binding=None):
    """The mapping view: enabled writes the FLOAT_COLOR point attribute hs_mapping (colours of
    mapping_colors, stored linear) and makes it the active colour attribute; disabled removes
    it. Returns the attribute or None."""
    mesh = mesh_of(obj)
    if not enabled:
        remove_attribute(mesh, ATTR_MAPPING)
        _tag(mesh)
        return None
    binding = binding or load_binding(obj)
    # The earlier method has no border weights: every mapped vertex has weight 1.
    weight = getattr(binding, "weight", None)
    if weight is None:
        weight = np.asarray(binding.mapped, dtype=np.float32)
    rgba = mapping_colors(binding.uv, weight, binding.mapped)
    rgba[:, :3] = _srgb_to_linear(rgba[:, :3])
    attr = point_attribute(mesh, ATTR_MAPPING, "FLOAT_COLOR")
    attr.data.foreach_set("color", np.ascontiguousarray(rgba, dtype=np.float32).reshape(-1))
    colors = mesh.color_attributes
    if hasattr(colors, "active_color_name"):
        colors.active_color_name = ATTR_MAPPING
    else:
        colors.active_color = colors[ATTR_MAPPING]
    _tag(mesh)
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
