"""The Geometry Nodes group and the modifier that apply the offsets.

The group: Group Input (Geometry, Strength) -> Named Attribute "hs_offset" (vector) -> Vector
Math Scale by Strength, plus Named Attribute "hs_base" (the clutch's frozen shape, zero where the
mesh has none) -> Set Position (Offset) -> Group Output. The API paths that differ
between Blender 4.2 and 5.x are feature-detected, not version-checked:

- modifier inputs: ``mod[identifier]`` (ID properties, 4.2 to 5.1) or
  ``mod.properties.inputs.<identifier>.value`` (5.2+);
- moving a modifier: ``obj.modifiers.move`` where present, else the operator;
- the Named Attribute node's output: the enabled vector output called "Attribute".
"""

from __future__ import annotations

import bpy

from ._common import ATTR_BASE, ATTR_OFFSET, MODIFIER_NAME, NODE_GROUP_NAME

# Custom property on our node group: the version of its layout. A group with another (or no)
# version is rebuilt in place, so files made by older versions get the current graph.
GROUP_VERSION_KEY = "handsculpt_node_group"
GROUP_VERSION = 2  # 2: adds the unscaled hs_base
STRENGTH = "Strength"
GEOMETRY = "Geometry"


def _interface_sockets(group, in_out: str):
    return [item for item in group.interface.items_tree
            if getattr(item, "item_type", "SOCKET") == "SOCKET" and item.in_out == in_out]


def _group_is_current(group) -> bool:
    if group.bl_idname != "GeometryNodeTree" or group.get(GROUP_VERSION_KEY) != GROUP_VERSION:
        return False
    inputs = {s.name: s.socket_type for s in _interface_sockets(group, "INPUT")}
    outputs = {s.name: s.socket_type for s in _interface_sockets(group, "OUTPUT")}
    return (inputs.get(GEOMETRY) == "NodeSocketGeometry"
            and inputs.get(STRENGTH) == "NodeSocketFloat"
            and outputs.get(GEOMETRY) == "NodeSocketGeometry"
            and any(n.bl_idname == "GeometryNodeSetPosition" for n in group.nodes))


def _find_group():
    group = bpy.data.node_groups.get(NODE_GROUP_NAME)
    if group is not None and group.bl_idname == "GeometryNodeTree":
        return group
    for candidate in bpy.data.node_groups:       # ours, renamed or displaced by another group
        if candidate.bl_idname == "GeometryNodeTree" and GROUP_VERSION_KEY in candidate:
            return candidate
    return None


def _socket(sockets, name: str, socket_type: str | None = None):
    for s in sockets:
        if s.name == name and getattr(s, "enabled", True) and \
                (socket_type is None or s.type == socket_type):
            return s
    for s in sockets:
        if s.name == name or s.identifier == name:
            return s
    raise LookupError(f"no socket {name!r} among {[s.name for s in sockets]}")


def _vector_attribute(nodes, name: str, location: tuple[float, float]):
    """A Named Attribute node reading the point vector attribute `name`."""
    node = nodes.new("GeometryNodeInputNamedAttribute")
    node.data_type = "FLOAT_VECTOR"
    node.location = location
    _socket(node.inputs, "Name").default_value = name
    return node


def _build(group) -> None:
    if not hasattr(group, "interface"):
        raise RuntimeError("this Blender has no node-group interface API (Blender 4.0+ needed)")
    group.nodes.clear()
    group.interface.clear()
    group.interface.new_socket(name=GEOMETRY, in_out="INPUT", socket_type="NodeSocketGeometry")
    strength = group.interface.new_socket(name=STRENGTH, in_out="INPUT",
                                          socket_type="NodeSocketFloat")
    strength.default_value = 1.0
    strength.min_value = -10.0
    strength.max_value = 10.0
    if hasattr(strength, "description"):
        strength.description = "Scales the hand's displacement (0 = rest shape, 1 = full)"
    group.interface.new_socket(name=GEOMETRY, in_out="OUTPUT", socket_type="NodeSocketGeometry")
    if hasattr(group, "is_modifier"):
        group.is_modifier = True

    nodes, links = group.nodes, group.links
    group_in = nodes.new("NodeGroupInput")
    group_in.location = (-600.0, 0.0)
    attribute = _vector_attribute(nodes, ATTR_OFFSET, (-600.0, -200.0))
    scale = nodes.new("ShaderNodeVectorMath")
    scale.operation = "SCALE"
    scale.location = (-350.0, -150.0)
    base = _vector_attribute(nodes, ATTR_BASE, (-600.0, -400.0))
    add = nodes.new("ShaderNodeVectorMath")
    add.operation = "ADD"
    add.location = (-250.0, -300.0)
    set_position = nodes.new("GeometryNodeSetPosition")
    set_position.location = (-100.0, 0.0)
    group_out = nodes.new("NodeGroupOutput")
    group_out.location = (150.0, 0.0)

    links.new(_socket(group_in.outputs, GEOMETRY), _socket(set_position.inputs, GEOMETRY))
    links.new(_socket(attribute.outputs, "Attribute", "VECTOR"), scale.inputs[0])
    links.new(_socket(group_in.outputs, STRENGTH), _socket(scale.inputs, "Scale"))
    links.new(_socket(scale.outputs, "Vector"), add.inputs[0])
    links.new(_socket(base.outputs, "Attribute", "VECTOR"), add.inputs[1])
    links.new(_socket(add.outputs, "Vector"), _socket(set_position.inputs, "Offset"))
    links.new(_socket(set_position.outputs, GEOMETRY), _socket(group_out.inputs, GEOMETRY))
    group[GROUP_VERSION_KEY] = GROUP_VERSION


def ensure_node_group() -> "bpy.types.NodeTree":
    """The "HandSculpt Deform" Geometry Nodes group: reused when present and current, rebuilt in
    place when its layout is out of date, created otherwise."""
    group = _find_group()
    if group is not None and _group_is_current(group):
        return group
    if group is None:
        group = bpy.data.node_groups.new(NODE_GROUP_NAME, "GeometryNodeTree")
    _build(group)
    return group


def strength_identifier(group) -> str:
    for item in _interface_sockets(group, "INPUT"):
        if item.name == STRENGTH:
            return item.identifier
    raise LookupError(f"node group {group.name!r} has no {STRENGTH} input")


def find_modifier(obj):
    """Our NODES modifier on obj (by name, or by its node group), or None."""
    fallback = None
    for mod in obj.modifiers:
        if mod.type != "NODES":
            continue
        if mod.name == MODIFIER_NAME:
            return mod
        group = mod.node_group
        if fallback is None and group is not None and GROUP_VERSION_KEY in group:
            fallback = mod
    return fallback


def _modifier_index(obj, mod) -> int:
    return list(obj.modifiers).index(mod)


def move_to_top(obj, mod) -> None:
    index = _modifier_index(obj, mod)
    if index == 0:
        return
    if hasattr(obj.modifiers, "move"):
        obj.modifiers.move(index, 0)
        return
    with bpy.context.temp_override(object=obj, active_object=obj):   # before Blender 4.0 (?)
        bpy.ops.object.modifier_move_to_index(modifier=mod.name, index=0)


def ensure_modifier(obj, first: bool = True):
    """obj's HandSculpt NODES modifier running the node group, created if missing; moved to the
    top of the stack when `first` (modifiers after it work on the deformed mesh)."""
    group = ensure_node_group()
    mod = find_modifier(obj)
    if mod is None:
        mod = obj.modifiers.new(MODIFIER_NAME, "NODES")
        if mod is None:
            raise ValueError(f"{obj.name}: cannot take a Geometry Nodes modifier")
    if mod.node_group != group:
        mod.node_group = group
    if first:
        move_to_top(obj, mod)
    return mod


def _input_slot(mod, identifier: str):
    """The 5.2+ input property holder (with .value), or None where inputs are ID properties."""
    properties = getattr(mod, "properties", None)
    inputs = getattr(properties, "inputs", None) if properties is not None else None
    if inputs is None:
        return None
    return getattr(inputs, identifier, None)


def _require_modifier(obj):
    mod = find_modifier(obj)
    if mod is None or mod.node_group is None:
        raise ValueError(f"{obj.name}: has no {MODIFIER_NAME} modifier (bind it first)")
    return mod


def set_strength(obj, value: float) -> None:
    """Sets the modifier's Strength input and tags obj for re-evaluation."""
    mod = _require_modifier(obj)
    identifier = strength_identifier(mod.node_group)
    slot = _input_slot(mod, identifier)
    if slot is not None:
        slot.value = float(value)
    else:
        mod[identifier] = float(value)
    obj.update_tag(refresh={"DATA"})


def get_strength(obj) -> float:
    mod = _require_modifier(obj)
    identifier = strength_identifier(mod.node_group)
    slot = _input_slot(mod, identifier)
    if slot is not None:
        return float(slot.value)
    try:
        return float(mod[identifier])
    except KeyError:       # inputs not synced yet: the socket's default applies
        for item in _interface_sockets(mod.node_group, "INPUT"):
            if item.identifier == identifier:
                return float(item.default_value)
        raise
