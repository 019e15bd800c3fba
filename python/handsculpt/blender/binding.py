"""Binding meshes to one hand or both, and deforming them.

A binding lives entirely in the mesh datablock, so it is saved with the .blend and restored by
undo (the layout, one binding per hand: storage.py). The deformation reaches the mesh through
the HandSculpt Geometry Nodes modifier, which adds Strength x hs_offset to the positions:
deform_object only writes hs_offset, the mesh's own positions are never changed. An object
bound to both hands has one hs_offset, one modifier and one Strength: the hands' offsets are
blended into it (hands.py).

Everything is in the object's local space: M = obj.matrix_world^-1 @ anchor.matrix_world maps
the hand's millimetres to it, so the object may be moved, rotated or scaled freely (before bind,
or between frames: the hand then moves relative to it).

Two methods (BindSettings.method): "ray", the paper's ray projection onto the B-spline hand
surface (the default), and "earlier", the method of the paper's §2 (hs.bind_earlier /
hs.deform_earlier: a Bezier surface on the 7x7 grid, a base plane fitted to the bind grid,
parallel projection along its normal, Q = H'(u, v) + d [(1 - alpha) N'(u, v) + alpha N0]_I).
An earlier-method binding stores uv, distance and mapped in the same attributes (hs_weight is
1 where mapped, 0 elsewhere: the method has no border weights) and the base plane with
"method": "earlier". The projection centre (P_c, the centre Empty, center_world) is irrelevant
to the earlier method and ignored. It binds one hand only.
"""

from __future__ import annotations

import dataclasses
import uuid
from collections.abc import Mapping

import bpy
import numpy as np

from .. import CentralProjection, EarlierBinding, HandSurface, ParallelProjection, bind, \
    bind_earlier, deform_earlier, extend_grid
from ..hands import check_hand
from . import cache, storage
from ._common import (ATTR_BASE, ATTR_MAPPING, ATTR_OFFSET, BINDING_FORMAT, PROP_KEY,
                      BindingMismatch, BindSettings, check_grid5, local_from_anchor,
                      mesh_of, parameters, point_attribute, remove_attribute, tag_mesh,
                      transform_points, world_matrix)
from .cache import REST_REFRESH_FRAMES, Entry, HandEntry, clear_cache  # noqa: F401 (re-exported)
from .hands import hand_order, pair_of, per_hand, refuse_earlier
from .nodes import (GROUP_VERSION_KEY, ensure_modifier, find_modifier, get_strength,
                    set_strength, sync_frozen, upgrade_modifier)
from .scene import PLACED_KEY, find_center, place_center
from .views import write_mapping_view

# Attributes of a bound mesh that belong to no one hand.
SHARED_ATTRIBUTES = (ATTR_OFFSET, ATTR_MAPPING, ATTR_BASE)


# ---------------------------------------------------------------------------------------------
# Cache entries from the stored bindings


def _bind_grid5(data) -> np.ndarray | None:
    """The bind grid in hand mm: the inner 5x5 of the stored 7x7 bind grid (local units)
    through the inverse of the stored bind matrix (extend_grid keeps the 5x5 points)."""
    try:
        grid7 = np.asarray(data["bind_grid"], dtype=np.float64).reshape(7, 7, 3)
        matrix = np.asarray(data["bind_matrix"], dtype=np.float64).reshape(4, 4)
        return transform_points(np.linalg.inv(matrix), grid7[1:6, 1:6])
    except (KeyError, ValueError, np.linalg.LinAlgError):
        return None


def _hand_entry(hand: str, binding, data, settings: BindSettings) -> HandEntry:
    common = {"hand": hand, "binding": binding, "settings": settings,
              "anchor_name": str(data.get("anchor", "")), "bind_grid5": _bind_grid5(data)}
    if isinstance(binding, EarlierBinding):
        empty = np.zeros(3, dtype=np.float64)
        return HandEntry(**common, mode="earlier", direction=empty, bind_center=empty,
                         params_u=empty[:0], params_v=empty[:0], method="earlier")
    projection = binding.projection
    return HandEntry(**common, mode=projection.mode,
                     direction=np.asarray(projection.direction, dtype=np.float64),
                     bind_center=np.asarray(projection.center, dtype=np.float64),
                     params_u=np.asarray(binding.params_u, dtype=np.float64),
                     params_v=np.asarray(binding.params_v, dtype=np.float64))


def _new_entry(obj, hands: dict[str, HandEntry], count: int) -> Entry:
    entry = Entry(hands=hands, count=count, rest=np.empty((count, 3), dtype=np.float32),
                  offsets=np.zeros((count, 3), dtype=np.float32))
    if next(iter(hands.values())).method == "earlier":     # one hand: two refuse the method
        entry.positions = np.empty((count, 3), dtype=np.float32)
    else:
        entry.pair = pair_of(obj, {h: e.binding for h, e in hands.items()},
                             storage.stored_rule(obj))
    return entry


def _key(obj) -> tuple[str, tuple[str, ...]]:
    return obj.name, tuple(str(s.data.get("binding_id", "")) for s in storage.slots(obj).values())


def _entry(obj) -> Entry:
    mesh, _ = storage.root(obj)
    key = _key(obj)
    entry = cache.CACHE.get(key)
    if entry is not None and entry.count != len(mesh.vertices):
        del cache.CACHE[key]
        entry = None
    if entry is None:
        hands = {}
        for hand, found in storage.slots(obj).items():
            binding = storage.load_binding(obj, hand)   # BindingMismatch when the mesh changed
            settings = BindSettings.from_dict(found.data.get("settings", {}))
            if isinstance(binding, EarlierBinding) and settings.method != "earlier":
                settings = dataclasses.replace(settings, method="earlier")
            hands[hand] = _hand_entry(hand, binding, found.data, settings)
        cache.forget(obj.name)
        upgrade_modifier(obj)                  # a file saved by an older version
        entry = _new_entry(obj, hands, len(mesh.vertices))
        cache.CACHE[key] = entry
    return entry


def _write_offsets(mesh, offsets: np.ndarray) -> None:
    point_attribute(mesh, ATTR_OFFSET, "FLOAT_VECTOR").data.foreach_set("vector",
                                                                        offsets.reshape(-1))


# ---------------------------------------------------------------------------------------------
# Bind


def _center_point(value, name: str = "center_world") -> np.ndarray:
    point = np.asarray(value, dtype=np.float64).reshape(-1)
    if point.shape != (3,) or not np.isfinite(point).all():
        raise ValueError(f"{name}: expected 3 finite numbers, got {value}")
    return point


def _center_world(anchor, hand: str) -> np.ndarray | None:
    """The world position of `hand`'s centre Empty under the anchor, or None."""
    center = find_center(anchor, hand) if anchor is not None else None
    return None if center is None else world_matrix(center)[:3, 3]


def _to_local(obj, point_world: np.ndarray) -> np.ndarray:
    return transform_points(np.linalg.inv(world_matrix(obj)), point_world)


def _freeze_shown_shape(obj, mesh) -> None:
    """The clutch: folds what the modifier shows now (Strength x hs_offset) into hs_base, the
    unscaled displacement the next binding starts from. The mesh's positions are not touched."""
    base = cache.read_vector(mesh, ATTR_BASE)
    offsets = cache.read_vector(mesh, ATTR_OFFSET)
    mod = find_modifier(obj)
    if offsets is not None and mod is not None and mod.node_group is not None and \
            mod.show_viewport:
        shown = np.float32(get_strength(obj)) * offsets
        base = shown if base is None else base + shown
    if base is not None and base.any():
        point_attribute(mesh, ATTR_BASE, "FLOAT_VECTOR").data.foreach_set("vector",
                                                                          base.reshape(-1))


def _bind_ray(obj, anchor, grid5: np.ndarray, settings: BindSettings, palm_sign: float,
              hand: str, rest: np.ndarray):
    """(binding, its stored data, its surface) of one hand by the ray method."""
    matrix = local_from_anchor(obj, anchor)
    grid7_mm = extend_grid(grid5, settings.border_mm)
    grid7 = transform_points(matrix, grid7_mm)
    u, v = parameters(grid7, settings.parameterization)
    surface = HandSurface(grid7, u, v)
    if settings.mode == "central":
        center = find_center(anchor, hand)
        if center is None or not center.get(PLACED_KEY, False):
            center = place_center(anchor, grid5, settings, palm_sign, hand=hand)
        projection = CentralProjection(_to_local(obj, world_matrix(center)[:3, 3]))
    else:
        towards_palm = -float(np.sign(palm_sign) or 1.0) * np.asarray(
            HandSurface(grid7_mm, u, v).palm_normal)
        direction = matrix[:3, :3] @ towards_palm
        projection = ParallelProjection(direction / np.linalg.norm(direction))
    binding = bind(rest, surface, projection, refine=settings.refine, ramp=settings.ramp)
    arrays = binding.to_arrays()
    data = {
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
        **storage.sparse_props(arrays),
        # For reference (and the held grid of a hand not yet moved): the bind pose's
        # hand-to-local matrix and 7x7 grid (local units).
        "bind_matrix": matrix.reshape(-1),
        "bind_grid": grid7.reshape(-1),
    }
    return binding, data, arrays, surface


def _bind_earlier(obj, anchor, grid5: np.ndarray, settings: BindSettings, palm_sign: float,
                  rest: np.ndarray):
    """(binding, its stored data, its surface None) of one hand by the earlier method."""
    matrix = local_from_anchor(obj, anchor)
    grid7 = transform_points(matrix, extend_grid(grid5, settings.border_mm))
    binding = bind_earlier(rest, grid7)
    arrays = binding.to_arrays()
    mapped = np.asarray(arrays["mapped"], dtype=bool)
    data = {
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
        **{key: np.asarray(arrays[key], dtype=np.float64).reshape(3)
           for key in storage.EARLIER_PLANE},
    }
    vertex = {"uv": arrays["uv"], "distance": arrays["distance"],
              "weight": mapped.astype(np.float32), "mapped": mapped}
    return binding, data, vertex, None


def _held_grid(obj, hand: str) -> np.ndarray | None:
    """The grid `hand` was last deformed to (its bind grid when it has not been since it was
    bound or the file loaded)."""
    entry = cache.CACHE.get(_key(obj))
    found = entry.hands.get(hand) if entry is not None else None
    if found is not None and found.grid5 is not None:
        return found.grid5
    return _bind_grid5(storage.slot(obj, hand).data)


def _rebind_args(obj, anchor, found: storage.Slot):
    """(anchor, grid, settings, palm_sign) to bind an already bound hand again where it is."""
    data = found.data
    own = bpy.data.objects.get(str(data.get("anchor", "")))
    grid = _held_grid(obj, found.hand)
    if grid is None:
        raise storage._mismatch(obj, f"its {found.hand} hand's bind grid is missing")
    return (own if own is not None else anchor, grid,
            BindSettings.from_dict(data.get("settings", {})), float(data.get("palm_sign", 1.0)))


def bind_object(obj, anchor, grid5_mm, settings: BindSettings | None = None,
                palm_sign: float = 1.0, *, hand: str = "right", from_shown_shape: bool = False,
                rule: str | None = None):
    """Binds obj's mesh to `hand`'s surface of grid5_mm (hand mm, the anchor's space), keeping
    its binding to the other hand if it has one: an object bound to both hands.

    In obj's local space: the 7x7 grid extend_grid(grid5_mm, border_mm) through M, its
    parameters (chord or uniform) from that bind pose; central mode: P_c the world position of
    `hand`'s centre Empty in local space (the centre is placed by place_center first if the
    anchor has none for this hand or it was never placed); parallel mode: rays along the palm
    normal, travelling onto the palm (palm_sign turns S_u x S_v towards the palm, as
    HandModel.palm_sign). Stores the binding in the mesh (storage.py), adds the modifier (at the
    top of the stack when it is new), sets its Strength and zeroes the offsets. Refuses a mesh
    in edit mode (its vertex data is not current there).

    settings.method "earlier" binds with the paper's §2 method instead (hs.bind_earlier on the
    same local 7x7 grid) and returns an EarlierBinding; the projection centre is not used (nor
    placed) then, nor palm_sign (the base normal is oriented by the core). It binds one hand
    only: ValueError when the object is bound to the other hand, and when the other hand's
    binding is the earlier method's.

    from_shown_shape (the clutch's Engage) binds from the shape the modifier shows now instead
    of the mesh's own: that shape is kept as the unscaled displacement hs_base, which the
    modifier adds, so the mesh data itself stays untouched. A plain bind starts from the mesh's
    own positions again (and drops hs_base). The other hand's binding, if there is one, is kept
    as it is while the shape the bindings start from stays the same; where that shape changed
    (a clutch that froze a deformation, a plain bind that dropped one, an edit that changed the
    vertex count), the other hand is bound again too, from the new shape, at the grid it was
    last deformed to (its bind grid if it was not since the file loaded), with its own
    settings, centre, palm_sign and anchor, so that both hands deform from where they are and
    nothing jumps.

    rule, one of handsculpt.two_hands.RULES, is how two hands' offsets blend (stored with the
    bindings; None keeps the stored one, "distance" when none is). Returns `hand`'s binding."""
    settings = settings or BindSettings()
    check_hand(hand)
    if rule is not None:
        storage.check_rule(rule)
    mesh = mesh_of(obj)
    if mesh.is_editmode:
        raise ValueError(f"{obj.name}: leave edit mode before binding")
    bound = storage.slots(obj)
    refuse_earlier(obj, hand, settings, bound)
    grid5 = check_grid5(grid5_mm)
    others = [h for h in bound if h != hand]
    again = {h: _rebind_args(obj, anchor, bound[h]) for h in others}
    try:
        kept = {h: _entry(obj).hands[h] for h in others}
    except BindingMismatch:                            # the mesh changed: bind it again too
        kept = {}
    before = cache.bound_rest(mesh)[0] if kept else None
    if from_shown_shape and bound:
        _freeze_shown_shape(obj, mesh)
    elif not from_shown_shape:
        remove_attribute(mesh, ATTR_BASE)
    rest, frozen = cache.bound_rest(mesh)
    if before is not None and np.array_equal(before, rest):
        again = {}                                     # the other hand's binding still fits
    else:
        kept = {}

    first = find_modifier(obj) is None
    entries, result = dict(kept), None
    for h in hand_order({hand, *again}):
        args = (anchor, grid5, settings, palm_sign) if h == hand else again[h]
        if args[2].method == "earlier":
            binding, data, arrays, surface = _bind_earlier(obj, *args, rest)
        else:
            binding, data, arrays, surface = _bind_ray(obj, *args, h, rest)
        storage.write_slot(obj, h, data, arrays)
        entries[h] = _hand_entry(h, binding, data, args[2])
        entries[h].surface = surface
        entries[h].grid5 = np.array(args[1], dtype=np.float64)
        result = binding if h == hand else result
    if rule is not None:
        storage.set_rule(obj, rule)
    _write_offsets(mesh, np.zeros((len(rest), 3), dtype=np.float32))
    ensure_modifier(obj, first=first)
    set_strength(obj, settings.strength)
    sync_frozen(obj, frozen)

    cache.forget(obj.name)
    entry = _new_entry(obj, {h: entries[h] for h in hand_order(entries)}, len(rest))
    entry.rest[:] = rest
    cache.remember_rest(entry, obj, frozen)
    entry.synced_frozen = frozen
    cache.CACHE[_key(obj)] = entry
    if mesh.attributes.get(ATTR_MAPPING) is not None:
        write_mapping_view(obj, True, result if len(entries) == 1 else None)
    cache.tag(mesh)
    return result


def unbind_object(obj, hand: str | None = None) -> None:
    """Removes the binding to `hand` (None: to every hand). An object bound to both hands keeps
    the other one's, and shows its deformation alone at the grid that hand was last deformed to
    (recomputed at once; its anchor is the one named at bind). The last binding goes with
    everything HandSculpt put on the mesh: the attributes (and the mapping view), mesh[PROP_KEY]
    and the modifier (and the node group once nothing uses it). The mesh's positions were never
    changed and stay as they are."""
    mesh = mesh_of(obj)
    bound = storage.slots(obj)
    if hand is not None and check_hand(hand) in bound and len(bound) > 1:
        try:
            kept = _entry(obj).hands
        except ValueError:                     # a stale binding: reloaded from the mesh
            kept = {}
        storage.remove_slot(obj, hand)
        cache.forget(obj.name)
        (other,) = [h for h in bound if h != hand]
        if other in kept:
            entry = _new_entry(obj, {other: kept[other]}, len(mesh.vertices))
            cache.CACHE[_key(obj)] = entry
        try:
            deform_object(obj, None, {})
        except ValueError:                     # its anchor is gone: the rest shape
            reset_offsets(obj)
        return
    if hand is not None and hand not in bound:
        return
    for h in bound:
        storage.remove_slot(obj, h)
    for name in SHARED_ATTRIBUTES:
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
    cache.forget(obj.name)
    tag_mesh(mesh)


# ---------------------------------------------------------------------------------------------
# Deform


def _anchor_of(obj, anchor, found: HandEntry):
    if anchor is not None:
        return anchor
    own = bpy.data.objects.get(found.anchor_name)
    if own is None:
        raise ValueError(f"{obj.name}: its hand anchor {found.anchor_name!r} is not in the file")
    return own


def _fit(found: HandEntry, grid5_mm, placement: np.ndarray, name: str) -> np.ndarray | None:
    """Fits found's surface to the grid placed in local space; the earlier method (which has no
    cached surface) gets the local 7x7 grid back instead."""
    border = found.settings.border_mm
    if found.method != "earlier" and found.surface is not None:
        # The live path: extend, place and refit in one call (it checks the grid too).
        try:
            found.surface.refit_hand(grid5_mm, border, placement)
        except (TypeError, ValueError):
            check_grid5(grid5_mm, name)               # a bad grid: the other paths' message
            raise
        return None
    grid7 = transform_points(placement, extend_grid(check_grid5(grid5_mm, name), border))
    if found.method != "earlier":
        found.surface = HandSurface(grid7, found.params_u, found.params_v)
    return grid7


def deform_object(obj, anchor, grid5_mm, *, center_world=None) -> np.ndarray:
    """Deforms obj to the hands' grids: per bound hand refits its cached surface (in local
    space, with its bind's parameters) and builds its projection, then runs the core's deform
    with offsets=True into a cached float32 buffer (through TwoHandBinding.deform: one hand is
    exactly hs.deform, two are blended), writes it to hs_offset with foreach_set and tags the mesh.

    grid5_mm: a (5, 5, 3) grid (hand mm) for an object bound to one hand, or a Mapping {hand:
    grid}: each bound hand in it moves, a bound hand left out holds the grid it was last
    deformed to (its bind grid at first). center_world likewise: a world-space point, or a
    Mapping {hand: point}; a hand's P_c in the central mode is its point if given, else its
    centre Empty under the anchor, else its bind-time centre. anchor None means each hand's
    anchor named at bind. Returns the (n, 3) float32 offsets (local units, before Strength): a
    cached buffer the next call overwrites. A mesh in edit mode is left alone (its attribute
    writes would be lost) and the last offsets are returned. BindingMismatch when the vertex
    count changed since bind. The rest shape (the mesh's positions plus hs_base) is cached
    between frames and read again when the mesh may have changed (see cache.rest;
    clear_cache() forces it).

    An earlier-method binding deforms with hs.deform_earlier on the current local grid and the
    bind's alpha, the offsets being the deformed positions minus the rest positions;
    center_world is ignored there."""
    entry = _entry(obj)
    mesh = obj.data
    if mesh.is_editmode:
        return entry.offsets
    if len(mesh.vertices) != entry.count:
        cache.forget(obj.name)
        raise storage._mismatch(obj, f"the mesh has {len(mesh.vertices)} vertices but had "
                                     f"{entry.count} when it was bound")
    grids = per_hand(grid5_mm, entry.hands, "grid5_mm", obj)
    centers = {} if center_world is None else \
        per_hand(center_world, entry.hands, "center_world", obj)
    to_local = np.linalg.inv(world_matrix(obj))       # world -> obj's local space
    surfaces, projections = {}, {}
    for hand, found in entry.hands.items():
        hand_anchor = _anchor_of(obj, anchor, found)
        placement = to_local @ world_matrix(hand_anchor)   # hand mm -> obj's local space
        grid = grids.get(hand)
        if grid is None:
            grid = found.grid5 if found.grid5 is not None else found.bind_grid5
        name = "grid5_mm" if not isinstance(grid5_mm, Mapping) else f"grid5_mm[{hand!r}]"
        grid7 = _fit(found, grid, placement, name)
        found.grid5 = np.array(grid, dtype=np.float64)
        if found.method == "earlier":
            rest = cache.rest(obj, mesh, entry)
            deform_earlier(found.binding, rest, grid7, found.settings.alpha,
                           out=entry.positions)
            np.subtract(entry.positions, rest, out=entry.offsets)
            _write_frame(obj, mesh, entry)
            return entry.offsets
        surfaces[hand] = found.surface
        if found.mode == "central":
            point = _center_point(centers[hand]) if hand in centers else \
                _center_world(hand_anchor, hand)
            center = found.bind_center if point is None else transform_points(to_local, point)
            projections[hand] = CentralProjection(center)
        else:
            projections[hand] = ParallelProjection(found.direction)
    # One hand: TwoHandBinding.deform is exactly hs.deform.
    entry.pair.deform(cache.rest(obj, mesh, entry), surfaces, projections, out=entry.offsets,
                      offsets=True)
    _write_frame(obj, mesh, entry)
    return entry.offsets


def _write_frame(obj, mesh, entry: Entry) -> None:
    """A frame's offsets to hs_offset, the modifier's Frozen Shape input in step with hs_base
    (it picks the plain node branch), and the tag that makes the depsgraph take them up."""
    _write_offsets(mesh, entry.offsets)
    if entry.synced_frozen is not entry.frozen:
        sync_frozen(obj, entry.frozen)
        entry.synced_frozen = entry.frozen
    cache.tag(mesh)


def reset_offsets(obj) -> None:
    """Zeroes hs_offset (the rest shape through the modifier); every hand then holds its bind
    grid until it is given another."""
    entry = _entry(obj)
    entry.offsets.fill(0.0)
    for found in entry.hands.values():
        found.grid5 = None
    _write_offsets(obj.data, entry.offsets)
    cache.tag(obj.data)


def is_bound(obj) -> bool:
    """Whether obj's mesh carries a HandSculpt binding (to either hand; even one that no longer
    fits the mesh: load_binding says)."""
    return getattr(obj, "type", None) == "MESH" and PROP_KEY in obj.data

