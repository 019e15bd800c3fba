"""What deform_object keeps between frames: per object its rest shape and offsets buffer, per
bound hand its binding, settings and fitted surface; and when the rest shape must be read again.

The cache is only a speed-up: everything in it is derived from the mesh (storage.py), and an
entry is rebuilt from there whenever its key (the object's name and its bindings' ids) no
longer matches.
"""

from __future__ import annotations

import atexit
import dataclasses

import bpy
import numpy as np
from bpy.app.handlers import persistent

from .. import Binding, EarlierBinding, HandSurface
from ._common import ATTR_BASE, BindSettings, read_positions, tag_mesh


@dataclasses.dataclass
class HandEntry:
    """One bound hand of an object."""

    hand: str
    binding: Binding | EarlierBinding
    settings: BindSettings
    mode: str                      # "central", "parallel" or "earlier"
    direction: np.ndarray          # parallel mode: ray direction (local)
    bind_center: np.ndarray        # central mode: P_c at bind (local)
    params_u: np.ndarray
    params_v: np.ndarray
    anchor_name: str               # the anchor named at bind
    bind_grid5: np.ndarray | None  # the bind grid (hand mm); None in files saved before 0.2
    surface: HandSurface | None = None
    method: str = "ray"            # "ray" (binding is a Binding) or "earlier" (EarlierBinding)
    grid5: np.ndarray | None = None    # the grid it was last deformed to (hand mm)


@dataclasses.dataclass
class Entry:
    """One bound object: its hands (HANDS order) and the buffers they share."""

    hands: dict[str, HandEntry]
    count: int
    rest: np.ndarray               # (n, 3) float32, the mesh's positions + hs_base (rest())
    offsets: np.ndarray            # (n, 3) float32, the output buffer
    pair: object = None            # the ray method: the hands' handsculpt.two_hands.TwoHandBinding
    positions: np.ndarray | None = None  # earlier method: (n, 3) float32 deformed positions
    rest_valid: bool = False       # rest still matches the mesh (see rest())
    rest_age: int = 0              # frames since rest was read
    frozen: bool = False           # the mesh had an hs_base when rest was read
    synced_frozen: bool | None = None  # what the modifier's Frozen Shape input was set to


CACHE: dict[tuple[str, tuple[str, ...]], Entry] = {}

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
    CACHE.clear()


def forget(name: str) -> None:
    """Drops the cached entries of the object called `name`."""
    for key in [k for k in CACHE if k[0] == name]:
        del CACHE[key]


def tag(mesh) -> None:
    """tag_mesh, remembering that the change was ours (the rest shape stays valid)."""
    _TAGGED.add(mesh.name)
    tag_mesh(mesh)


@persistent
def _on_depsgraph_update(_scene, depsgraph) -> None:
    """Marks the cached rest shapes stale whose mesh changed by other hands than ours."""
    if not CACHE:
        _TAGGED.clear()
        return
    changed = {update.id.original.name for update in depsgraph.updates
               if update.is_updated_geometry and isinstance(update.id, bpy.types.Mesh)}
    for (obj_name, _), entry in CACHE.items():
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


# ---------------------------------------------------------------------------------------------
# The rest shape


def vector_attribute(mesh, name: str):
    """The POINT FLOAT_VECTOR attribute `name`, or None."""
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != "POINT" or attr.data_type != "FLOAT_VECTOR":
        return None
    return attr


def read_vector(mesh, name: str) -> np.ndarray | None:
    attr = vector_attribute(mesh, name)
    if attr is None:
        return None
    values = np.empty((len(mesh.vertices), 3), dtype=np.float32)
    attr.data.foreach_get("vector", values.reshape(-1))
    return values


def bound_rest(mesh, out: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
    """The shape a binding starts from: the mesh's own positions plus the clutch's frozen
    displacement hs_base where there is one; and whether there is one."""
    positions = read_positions(mesh, out)
    base = read_vector(mesh, ATTR_BASE)
    if base is not None:
        positions += base
    return positions, base is not None


def rest(obj, mesh, entry: Entry) -> np.ndarray:
    """entry.rest, the bindings' rest shape (bound_rest), read again when it may be stale."""
    if entry.rest_valid and entry.rest_age < REST_REFRESH_FRAMES and obj.mode == "OBJECT":
        entry.rest_age += 1
        return entry.rest
    positions, frozen = bound_rest(mesh, entry.rest)
    remember_rest(entry, obj, frozen)
    return positions


def remember_rest(entry: Entry, obj, frozen: bool) -> None:
    entry.frozen = frozen
    entry.rest_age = 0
    entry.rest_valid = obj.mode == "OBJECT"
    _watch_depsgraph()
