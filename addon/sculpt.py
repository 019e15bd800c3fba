"""Bound objects and the clutch, for one hand or two: bind, unbind, engage, release and applying
the hands' grids to every object bound to the scene's anchor.

One enabled hand works exactly as before two hands: each object follows the scene's hand
(hsb.deform_object with one grid) while its clutch is engaged. Two hands: an object may be bound
to either or both; each frame the engaged hands' grids go to hsb.deform_object as a mapping, and a
released hand holds the grid it had when it was released (stored on the scene, so undo, saving
and reloading keep it); a hand not seen this frame holds too (the library keeps its last grid).

Nothing here holds on to bpy objects between calls: objects are looked up by name, so undo,
deleting an object or loading a file never leaves a dangling reference.
"""

from __future__ import annotations

import numpy as np

from handsculpt import blender as hsb

from . import status
from .feeds.scene_hands import current_grids, ensure_anchor, feed_config, palm_sign
from .hand_settings import (HANDS, bind_settings, enabled_hands, engaged_hands, hand_props,
                            other_hand, scene_hand, two_hands)

# Scene ID property: {hand: 75 floats}, the grid each released hand holds (hand mm).
HELD_KEY = "handsculpt_held"

# Objects whose mesh no longer fits its binding: name -> message (the panel offers re-bind).
problems: dict[str, str] = {}
# Bumped by invalidate(): the live loop applies its next frame even if the hands are still.
generation = 0
# Set by apply_grids when it left a bound object out (in edit mode): the live loop then applies
# the next frame even if the hand has not moved, so the object catches up on leaving edit mode.
skipped = False
# Names of the objects the last applied frame found bound.
_last_bound: frozenset = frozenset()
# (mapped, fallback, unmapped) per object name (binding_counts).
_counts: dict[str, tuple[int, int, int]] = {}
# The grid last applied to each hand, per scene name: what a hand released now holds.
_applied: dict[str, dict[str, np.ndarray]] = {}


def invalidate() -> None:
    """Makes the next tick apply its frame even if the hands have not moved."""
    global generation
    generation += 1


# --- bound objects -------------------------------------------------------------------------

def bound_anchor_name(obj) -> str | None:
    """The name of the anchor obj's mesh is bound to, or None."""
    if obj.type != "MESH":
        return None
    prop = obj.data.get(hsb.PROP_KEY)
    return None if prop is None else prop.get("anchor")


def bound_objects(scene, anchor=None):
    """Mesh objects of the scene bound to `anchor` (default: the scene's)."""
    anchor = anchor or scene.handsculpt.anchor
    if anchor is None:
        return []
    return [obj for obj in scene.objects if bound_anchor_name(obj) == anchor.name]


def object_hands(obj) -> tuple[str, ...]:
    """The hands obj is bound to, in HANDS order (() when unbound)."""
    if obj.type != "MESH" or not hsb.is_bound(obj):
        return ()
    return tuple(hsb.bound_hands(obj))


def _stored_counts(obj) -> tuple[int, int, int]:
    prop = obj.data.get(hsb.PROP_KEY) if obj.type == "MESH" else None
    if prop is None:
        return 0, 0, 0
    mapped = int(prop.get("mapped_count", 0))
    return mapped, int(prop.get("fallback_count", 0)), int(prop.get("vertex_count", 0)) - mapped


def binding_counts(obj) -> tuple[int, int, int]:
    """(mapped, fallback, unmapped) vertices of obj's stored binding (zeros if unbound); the
    fallback ones are mapped, by the nearest hit instead of the exact one. Bound to two hands:
    mapped by either hand (fallback: by the nearest hit of either). Cached per object until it
    is bound or unbound again, or the file's data changes (undo, load)."""
    cached = _counts.get(obj.name)
    if cached is not None:
        return cached
    counts = _stored_counts(obj)
    hands = object_hands(obj)
    if len(hands) == 2:
        try:
            bindings = [hsb.load_binding(obj, hand) for hand in hands]
        except (hsb.BindingMismatch, hsb.NotBoundError):
            bindings = []                     # reported when it is deformed
        if bindings:
            mapped = int(np.count_nonzero(bindings[0].mapped | bindings[1].mapped))
            fallback = sum(int(b.fallback_count) for b in bindings)
            counts = (mapped, min(fallback, mapped), len(bindings[0].mapped) - mapped)
    _counts[obj.name] = counts
    return counts


def mapped_count(obj) -> int:
    return binding_counts(obj)[0]


def update_mapped(scene) -> None:
    counts = [binding_counts(o) for o in bound_objects(scene)]
    settings = scene.handsculpt
    settings.status_mapped = sum(c[0] for c in counts)
    settings.status_fallback = sum(c[1] for c in counts)
    settings.status_unmapped = sum(c[2] for c in counts)


# --- held grids of released hands ----------------------------------------------------------

def held_grids(scene) -> dict[str, np.ndarray]:
    """{hand: grid} each released hand holds (stored on the scene when it was released)."""
    stored = scene.get(HELD_KEY)
    if stored is None:
        return {}
    out = {}
    for hand in HANDS:
        values = stored.get(hand)
        if values is not None and len(values) == 75:
            out[hand] = np.asarray(values, dtype=np.float64).reshape(5, 5, 3)
    return out


def _hold(scene, hand: str, grid: np.ndarray | None) -> None:
    if grid is None and hand not in scene.get(HELD_KEY, {}):
        return                                # nothing held: leave the scene untouched
    stored = dict(scene.get(HELD_KEY, {}))
    if grid is None:
        stored.pop(hand, None)
    else:
        stored[hand] = [float(x) for x in np.asarray(grid, dtype=np.float64).ravel()]
    scene[HELD_KEY] = stored


# --- bind and the clutch -------------------------------------------------------------------

def library_hand(scene, hand: str) -> str:
    """The id the Blender library keeps `hand`'s binding, centre and preview under.

    Two hands: the hand itself. One hand: the hand of the centre Empty the scene has, if it has
    one hand's only; else the scene's hand. So a one-hand scene saved before hands had names,
    whose untagged centre and bindings the library reads as the right hand's, keeps using them
    whatever its Hand setting says, exactly as before."""
    settings = scene.handsculpt
    if two_hands(settings):
        return hand
    anchor = settings.anchor
    if anchor is not None:
        found = [h for h in HANDS if hsb.find_center(anchor, hand=h) is not None]
        if len(found) == 1:
            return found[0]
    return scene_hand(settings)


def _bind_all(scene, objects, grids: dict, *, commit: bool) -> int:
    """Binds `objects` to the hands in `grids` (commit: from the shape shown now, only the
    hands each is bound to already; else from rest, exactly the hands in `grids`). Places each
    hand's centre first. Returns the vertices mapped over them."""
    settings = scene.handsculpt
    anchor = ensure_anchor(scene)
    lib = {hand: library_hand(scene, hand) for hand in grids}
    configs = {hand: bind_settings(settings, hand) for hand in grids}
    feed_settings = feed_config(scene)     # read once for every hand
    signs = {hand: palm_sign(scene, hand, feed_settings) for hand in grids}
    for hand, grid in grids.items():
        hsb.place_center(anchor, grid, configs[hand], palm_sign=signs[hand], hand=lib[hand])
    rule = settings.blend_rule if two_hands(settings) else None   # None: the stored one
    mapped = 0
    for obj in objects:
        _counts.pop(obj.name, None)
        bound = object_hands(obj)
        if not commit:
            for stale in (h for h in bound if h not in lib.values()):
                hsb.unbind_object(obj, hand=stale)
        hit = None
        for hand, grid in grids.items():
            if commit and lib[hand] not in bound:
                continue                      # engage rebinds the hands it is bound to
            binding = hsb.bind_object(obj, anchor, grid, configs[hand], palm_sign=signs[hand],
                                      hand=lib[hand], from_shown_shape=commit, rule=rule)
            hit = binding.mapped if hit is None else (hit | binding.mapped)
        if hit is not None:
            mapped += int(np.count_nonzero(hit))
        problems.pop(obj.name, None)
        hsb.write_mapping_view(obj, settings.mapping_view)
    return mapped


def _grids_or_raise(scene, session, hands) -> dict:
    grids = {h: g for h, g in current_grids(scene, session).items() if h in hands}
    if not grids:
        raise ValueError(f"no {' or '.join(hands)} hand seen yet")
    return grids


def bind(scene, objects, session=None, grids: dict | None = None) -> tuple[int, int, tuple]:
    """Binds `objects` (from their rest shape) to the enabled hands at their grids (default: the
    source's grids now) and engages those hands' clutches. With a clutch released, the other
    objects on the anchor are engaged at this pose too (as Engage does), so nothing jumps.
    Returns (objects bound, vertices mapped over them, the hands bound to)."""
    settings = scene.handsculpt
    hands = enabled_hands(settings)
    grids = _grids_or_raise(scene, session, hands) if grids is None else grids
    mapped = _bind_all(scene, objects, grids, commit=False)
    released = [h for h in grids if not hand_props(settings, h).engaged]
    if released:
        names = {obj.name for obj in objects}
        others = [obj for obj in bound_objects(scene) if obj.name not in names]
        _bind_all(scene, others, grids, commit=True)
        for hand in released:
            hand_props(settings, hand).engaged = True
            _hold(scene, hand, None)
    update_mapped(scene)
    invalidate()
    return len(objects), mapped, tuple(grids)


def unbind(scene, objects, hand: str | None = None) -> int:
    for obj in objects:
        hsb.unbind_object(obj, hand=hand)
        problems.pop(obj.name, None)
        _counts.pop(obj.name, None)
    update_mapped(scene)
    return len(objects)


def engage(scene, session=None, hand: str | None = None) -> int:
    """The clutch of `hand` (default: every enabled hand): every object on the anchor keeps the
    shape it shows now (as the modifier's frozen displacement; the mesh data stays untouched) and
    is bound again at the hands' poses now, then follows the engaged hands. A hand still
    released is bound at its pose now too and holds that pose."""
    objects = bound_objects(scene)
    if not objects:
        raise ValueError("nothing is bound to this scene's hand (Bind first)")
    settings = scene.handsculpt
    hands = enabled_hands(settings)
    grids = _grids_or_raise(scene, session, hands if hand is None else (hand,))
    if hand is not None:                      # the others at their poses now, or where held
        others = {**held_grids(scene), **current_grids(scene, session)}
        grids = {h: (grids[h] if h in grids else others[h]) for h in hands
                 if h in grids or h in others}
    _bind_all(scene, objects, grids, commit=True)
    for h in hands:
        props = hand_props(settings, h)
        if hand is None or h == hand:
            props.engaged = True
            _hold(scene, h, None)
        elif not props.engaged and h in grids:
            _hold(scene, h, grids[h])         # rebound where it is: it holds that pose
    update_mapped(scene)
    invalidate()
    return len(objects)


def release(scene, hand: str | None = None) -> None:
    """The clutch of `hand` (default: every enabled hand) released: its offsets stay as they
    are, so the shape it gave is frozen while the other hand, if engaged, sculpts on."""
    settings = scene.handsculpt
    applied = _applied.get(scene.name, {})
    for h in enabled_hands(settings):
        if hand is None or h == hand:
            props = hand_props(settings, h)
            if props.engaged and h in applied:
                _hold(scene, h, applied[h])
            props.engaged = False
    invalidate()


# --- applying the hands' grids -------------------------------------------------------------

def center_key(anchor, hands) -> tuple:
    """Where each hand's projection centre is (hands: library ids); a dragged centre re-applies
    the frame."""
    out = []
    for hand in hands:
        center = hsb.find_center(anchor, hand=hand)
        out.append(None if center is None else
                   tuple(np.round(hsb.world_matrix(center)[:3, 3], 9)))
    return tuple(out)


def show_previews(scene) -> None:
    """Shows the enabled hands' previews (if the Preview setting is on) and hides the others."""
    settings = scene.handsculpt
    anchor = settings.anchor
    if anchor is None:
        return
    shown = {library_hand(scene, h) for h in enabled_hands(settings)} if settings.preview \
        else set()
    for hand in HANDS:
        preview = hsb.find_preview(anchor, hand=hand)
        if preview is not None:
            preview.hide_viewport = hand not in shown


def apply_grids(scene, grids: dict) -> int:
    """Shows each hand's grid (its preview) and deforms every object bound to the scene's anchor
    by the engaged hands. Returns the vertices mapped over the objects deformed."""
    global skipped
    skipped = False
    settings = scene.handsculpt
    anchor = settings.anchor
    if anchor is None or anchor.name not in scene.objects:
        return 0
    if settings.preview:
        for hand, grid in grids.items():
            hsb.update_preview(anchor, grid, bind_settings(settings, hand),
                               triangles=settings.preview_triangles,
                               hand=library_hand(scene, hand))
    objects = bound_objects(scene, anchor)
    if _forget_missing(objects):
        _check_hand_ids(scene, objects)
    moving = {h: grids[h] for h in engaged_hands(settings) if h in grids}
    if not moving:
        return 0
    applied = _applied.setdefault(scene.name, {})
    applied.update(moving)
    one = not two_hands(settings)
    own = library_hand(scene, scene_hand(settings)) if one else None
    held = held_grids(scene)
    mapped = 0
    for obj in objects:
        if obj.mode == "EDIT" or obj.data.is_editmode:
            skipped = True                    # edit mode owns the mesh; resume on leaving it
            continue
        if obj.name in problems:
            continue                          # waiting for a re-bind
        try:
            bound = object_hands(obj)
            if one and len(bound) <= 1:       # exactly as before two hands
                if bound and bound[0] != own:
                    continue                  # bound to the hand that is off: it holds
                hsb.deform_object(obj, anchor, moving[scene_hand(settings)])
            else:                             # (one hand on: the other one holds)
                if not any(h in moving for h in bound):
                    continue                  # its hands are released or not seen
                hsb.deform_object(obj, anchor, {h: moving.get(h, held.get(h)) for h in bound
                                                if h in moving or h in held})
        except hsb.BindingMismatch as exc:      # the message names the object
            problems[obj.name] = str(exc)
            status.report(scene, str(exc))
            continue
        mapped += mapped_count(obj)
    return mapped


def _forget_missing(objects) -> bool:
    """Drops cached data of objects that left the scene since the last call (deleted, unbound,
    renamed), so that nothing of theirs is kept. Returns whether the set of objects changed."""
    global _last_bound
    names = frozenset(obj.name for obj in objects)
    if names == _last_bound:
        return False
    _counts.clear()
    if _last_bound - names:
        hsb.clear_cache()
        for name in [n for n in problems if n not in names]:
            del problems[name]
    _last_bound = names
    return True


def recheck() -> None:
    """Makes the next apply look at every bound object afresh (the hands in use changed)."""
    global _last_bound
    _last_bound = frozenset()


def _check_hand_ids(scene, objects) -> None:
    """Two hands on: an object whose binding for a hand was made with the other hand's palm side
    (a one-hand left-hand scene saved before hands had names keeps its binding as the library's
    right hand) would follow the wrong hand. It waits for a re-bind, with a message saying why."""
    settings = scene.handsculpt
    if not two_hands(settings):
        return
    for obj in objects:
        try:
            for hand in object_hands(obj):
                stored = hsb.binding_info(obj, hand).get("palm_sign")
                if stored is not None and np.sign(stored) != np.sign(palm_sign(scene, hand)):
                    problems[obj.name] = (
                        f"{obj.name}: bound to the {other_hand(hand)} hand before two hands "
                        f"(stored as the {hand} hand's): re-bind it to sculpt with both hands")
                    status.report(scene, problems[obj.name])
                    break
        except hsb.BindingMismatch as exc:    # the message names the object
            problems[obj.name] = str(exc)


def forget_data() -> None:
    """Drops everything that refers to the current file's data (after undo or a file load)."""
    global _last_bound
    _last_bound = frozenset()
    problems.clear()
    _applied.clear()
    _counts.clear()
    hsb.clear_cache()
    invalidate()
