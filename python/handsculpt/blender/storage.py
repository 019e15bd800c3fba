"""Where a mesh keeps its bindings: one per hand, in the mesh datablock (saved, undone, redone).

A mesh bound to one hand looks exactly as it did before two hands existed: the per-vertex
arrays in the point attributes hs_uv, hs_distance, hs_weight and hs_mapped, the small ones and
the settings at the top level of the ID property mesh["handsculpt"]. That untagged binding is
the *first* slot; its hand is mesh["handsculpt"]["hand"], and a file saved before hands had
names has none there: its binding is hand "right" (HANDS order and the contract's rule for
one-hand data without an id).

A mesh bound to both hands keeps the other hand's binding in the *second* slot: its small data
in the group mesh["handsculpt"]["second"] (the same keys, its own "hand"), its per-vertex arrays
in the attributes named with the hand as a suffix (hs_uv_left, hs_distance_left, ...). Unbinding
the first hand of two moves the second into the first slot (the attributes are renamed), so a
mesh bound to one hand always has the layout above, whichever hand it is.

Shared by both hands: the offsets the modifier applies (hs_offset), the clutch's frozen shape
(hs_base), the mapping view (hs_mapping) and the blend rule mesh["handsculpt"]["rule"] (absent:
"distance"). The blend weights themselves are not stored: they are derived from the two
bindings and the rule whenever the bindings are loaded (handsculpt.two_hands.TwoHandBinding).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import Binding, EarlierBinding
from ..hands import HANDS, check_hand
from ..two_hands import RULES
from ._common import (ATTR_DISTANCE, ATTR_MAPPED, ATTR_UV, ATTR_WEIGHT, PROP_KEY,
                      BindingMismatch, NotBoundError, mesh_of, point_attribute,
                      remove_attribute)

# The hand of a first slot that names none (files saved before hands had names).
DEFAULT_HAND = "right"
DEFAULT_RULE = "distance"
HAND_FIELD = "hand"            # in each slot's data: which hand it binds
RULE_FIELD = "rule"            # in mesh[PROP_KEY]: the blend rule of a two-hand binding
SECOND_FIELD = "second"        # in mesh[PROP_KEY]: the second hand's binding data
# Keys of mesh[PROP_KEY] that belong to the mesh, not to the first slot's binding.
SHARED_FIELDS = (RULE_FIELD, SECOND_FIELD)

# The per-vertex binding arrays: attribute name -> (Blender type, foreach property, width,
# numpy dtype, Binding.to_arrays() key).
VERTEX_ARRAYS = {
    ATTR_UV: ("FLOAT2", "vector", 2, np.float32, "uv"),
    ATTR_DISTANCE: ("FLOAT", "value", 1, np.float32, "distance"),
    ATTR_WEIGHT: ("FLOAT", "value", 1, np.float32, "weight"),
    ATTR_MAPPED: ("BOOLEAN", "value", 1, np.bool_, "mapped"),
}
# The earlier method's plane vectors, stored with its binding (EarlierBinding.to_arrays() keys).
EARLIER_PLANE = ("base_origin", "base_normal", "rect_origin", "axis_u", "axis_v")
# The binding's sparse per-vertex lists (rest corrections, fallback vertices), kept as int32 /
# float64 arrays, and left out when empty (bindings of 0.1 have none).
SPARSE = {"correction_index": (np.int32, np.uint32, (-1,)),
          "correction": (np.float64, np.float32, (-1, 3)),
          "fallback_index": (np.int32, np.uint32, (-1,))}


def check_rule(rule) -> str:
    if rule not in RULES:
        raise ValueError(f"rule: expected one of {', '.join(RULES)}, got {rule!r}")
    return rule


@dataclasses.dataclass(frozen=True)
class Slot:
    """One hand's stored binding: its data (an ID property group, or for the first slot the
    whole mesh[PROP_KEY], whose SHARED_FIELDS are not the binding's) and its attributes'
    suffix ("" for the first slot)."""

    hand: str
    data: object
    suffix: str

    @property
    def first(self) -> bool:
        return self.suffix == ""

    def attribute(self, name: str) -> str:
        return name + self.suffix

    def to_dict(self) -> dict:
        data = self.data.to_dict() if hasattr(self.data, "to_dict") else dict(self.data)
        for key in SHARED_FIELDS if self.first else ():
            data.pop(key, None)
        return data


def _mismatch(obj, what: str) -> BindingMismatch:
    return BindingMismatch(f"{obj.name}: {what}; re-bind the object to sculpt it again")


def root(obj):
    """(mesh, mesh[PROP_KEY]); NotBoundError when the mesh has no binding."""
    mesh = mesh_of(obj)
    prop = mesh.get(PROP_KEY)
    if prop is None:
        raise NotBoundError(f"{obj.name}: not bound to the hand (bind it first)")
    return mesh, prop


def slots(obj) -> dict[str, Slot]:
    """obj's stored bindings by hand, in HANDS order ({} when unbound). BindingMismatch when a
    stored hand name is unknown or both slots name the same hand."""
    if getattr(obj, "type", None) != "MESH" or PROP_KEY not in obj.data:
        return {}
    prop = obj.data[PROP_KEY]
    first_hand = str(prop.get(HAND_FIELD, DEFAULT_HAND))
    found = {first_hand: Slot(first_hand, prop, "")}
    second = prop.get(SECOND_FIELD)
    if second is not None:
        hand = str(second.get(HAND_FIELD, ""))
        if hand == first_hand:
            raise _mismatch(obj, f"both of its bindings are for the {hand} hand")
        found[hand] = Slot(hand, second, "_" + hand)
    unknown = [h for h in found if h not in HANDS]
    if unknown:
        raise _mismatch(obj, f"its binding names an unknown hand {unknown[0]!r}")
    return {h: found[h] for h in HANDS if h in found}


def bound_hands(obj) -> tuple[str, ...]:
    """The hands obj is bound to, in HANDS order: () when unbound (or not a mesh); a file saved
    before hands had names gives ("right",)."""
    return tuple(slots(obj))


def slot(obj, hand: str | None) -> Slot:
    """The stored binding of `hand`; hand None: the object's only one (ValueError naming the
    hands when it has two). NotBoundError when that hand is not bound."""
    root(obj)
    found = slots(obj)
    if hand is None:
        if len(found) > 1:
            raise ValueError(f"{obj.name}: bound to both hands ({', '.join(found)}); say which "
                             "(hand=)")
        return next(iter(found.values()))
    check_hand(hand)
    if hand not in found:
        raise NotBoundError(f"{obj.name}: not bound to the {hand} hand (bound to "
                            f"{', '.join(found)})")
    return found[hand]


def stored_rule(obj) -> str:
    """The blend rule stored with obj's bindings (DEFAULT_RULE when none is)."""
    _, prop = root(obj)
    return str(prop.get(RULE_FIELD, DEFAULT_RULE))


def stored_method(data) -> str:
    return str(data.get("method", "ray"))


def check_count(obj, mesh, data) -> int:
    try:
        count = int(data["vertex_count"])
    except (KeyError, TypeError, ValueError):
        raise _mismatch(obj, "its binding data is incomplete (no vertex count)") from None
    n = len(mesh.vertices)
    if n != count:
        raise _mismatch(obj, f"the mesh has {n} vertices but had {count} when it was bound")
    return count


def read_vertex_arrays(obj, mesh, found: Slot, count: int) -> dict[str, np.ndarray]:
    arrays = {}
    for base, (data_type, prop_name, width, dtype, key) in VERTEX_ARRAYS.items():
        name = found.attribute(base)
        attr = mesh.attributes.get(name)
        if attr is None or attr.data_type != data_type or attr.domain != "POINT":
            raise _mismatch(obj, f"the binding attribute {name} ({data_type}, point) is missing")
        values = np.empty(count * width, dtype=dtype)
        attr.data.foreach_get(prop_name, values)
        arrays[key] = values.reshape(count, width) if width > 1 else values
    return arrays


def sparse_props(arrays: dict) -> dict:
    return {key: np.asarray(arrays[key], dtype=stored).reshape(-1)
            for key, (stored, _, _) in SPARSE.items() if len(arrays[key])}


def _read_sparse(data) -> dict:
    out = {key: np.asarray(data[key], dtype=stored).reshape(shape).astype(loaded)
           for key, (stored, loaded, shape) in SPARSE.items() if key in data}
    if "correction_index" in out and "correction" not in out:
        out["correction"] = np.zeros((0, 3), np.float32)  # from_arrays names the mismatch
    return out


def load_binding(obj, hand: str | None = None) -> Binding | EarlierBinding:
    """The binding of `hand` stored in obj's mesh (hand None: its only one): a Binding (method
    "ray") or an EarlierBinding (method "earlier"). BindingMismatch when the mesh's vertex count
    changed since bind or the stored data is missing or damaged; NotBoundError when there is
    none."""
    mesh = mesh_of(obj)
    found = slot(obj, hand)
    data = found.data
    count = check_count(obj, mesh, data)
    arrays = read_vertex_arrays(obj, mesh, found, count)
    method = stored_method(data)
    if method not in ("ray", "earlier"):
        raise _mismatch(obj, f"its binding uses an unknown method {method!r}")
    try:
        if method == "earlier":
            return EarlierBinding.from_arrays(
                uv=arrays["uv"], distance=arrays["distance"], mapped=arrays["mapped"],
                **{key: np.asarray(data[key], dtype=np.float64) for key in EARLIER_PLANE})
        return Binding.from_arrays(
            **arrays,
            params_u=np.asarray(data["params_u"], dtype=np.float64),
            params_v=np.asarray(data["params_v"], dtype=np.float64),
            control_points=np.asarray(data["control_points"], dtype=np.float64).reshape(9, 9, 3),
            projection_mode=str(data["projection_mode"]),
            projection_center=np.asarray(data["projection_center"], dtype=np.float64),
            projection_direction=np.asarray(data["projection_direction"], dtype=np.float64),
            refined=bool(data["refined"]),
            refine_failures=int(data["refine_failures"]),
            **_read_sparse(data))
    except KeyError as exc:
        raise _mismatch(obj, f"its binding data is incomplete (no {exc.args[0]})") from None
    except ValueError as exc:
        raise _mismatch(obj, f"its binding data is damaged ({exc})") from None


def binding_info(obj, hand: str | None = None) -> dict:
    """The stored binding's small data as plain Python (settings, counts, anchor name, id).
    hand None: all of mesh[PROP_KEY] as stored (the first hand's keys, the rule and the second
    hand's group); a hand: that hand's keys only."""
    _, prop = root(obj)
    if hand is None:
        return prop.to_dict()
    return slot(obj, hand).to_dict()


# ---------------------------------------------------------------------------------------------
# Writing and removing


def write_slot(obj, hand: str, data: dict, arrays: dict[str, np.ndarray]) -> Slot:
    """Stores `hand`'s binding (its small data and its per-vertex arrays), replacing that hand's
    earlier binding and keeping the other hand's: the first slot when the mesh has no binding
    or its first one is this hand's, else the second."""
    mesh = mesh_of(obj)
    data = {**data, HAND_FIELD: check_hand(hand)}
    found = slots(obj)
    if not found or next(iter(s for s in found.values() if s.first)).hand == hand:
        kept = {key: mesh[PROP_KEY][key] for key in SHARED_FIELDS
                if PROP_KEY in mesh and key in mesh[PROP_KEY]}
        mesh[PROP_KEY] = {**data, **{k: (v.to_dict() if hasattr(v, "to_dict") else v)
                                     for k, v in kept.items()}}
        suffix = ""
    else:
        mesh[PROP_KEY][SECOND_FIELD] = data
        suffix = "_" + hand
    written = Slot(hand, mesh[PROP_KEY] if not suffix else mesh[PROP_KEY][SECOND_FIELD], suffix)
    for base, (data_type, prop_name, _, dtype, key) in VERTEX_ARRAYS.items():
        values = np.ascontiguousarray(arrays[key], dtype=dtype).reshape(-1)
        point_attribute(mesh, written.attribute(base), data_type).data.foreach_set(prop_name,
                                                                                   values)
    return written


def set_rule(obj, rule: str) -> None:
    _, prop = root(obj)
    prop[RULE_FIELD] = check_rule(rule)


def remove_slot(obj, hand: str) -> bool:
    """Removes `hand`'s binding and keeps the other's (moved into the first slot when `hand`
    had it). Returns whether a binding is left. Removing a hand that is not bound does
    nothing."""
    mesh = mesh_of(obj)
    found = slots(obj)
    if hand not in found:
        return bool(found)
    gone = found.pop(hand)
    for base in VERTEX_ARRAYS:
        remove_attribute(mesh, gone.attribute(base))
    if not found:
        del mesh[PROP_KEY]
        return False
    prop = mesh[PROP_KEY]
    if gone.first:
        kept = next(iter(found.values()))
        shared = {key: prop[key] for key in SHARED_FIELDS if key in prop and key != SECOND_FIELD}
        mesh[PROP_KEY] = {**kept.data.to_dict(), **shared}
        for base in VERTEX_ARRAYS:
            attr = mesh.attributes.get(kept.attribute(base))
            if attr is not None:
                attr.name = base
    else:
        del prop[SECOND_FIELD]
    return True
