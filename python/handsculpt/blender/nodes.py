"""The Geometry Nodes group and the modifier that apply the offsets.

The group, two branches behind a Switch: the plain one, Named Attribute "hs_offset" (vector) ->
Set Position (Offset), the least Geometry Nodes can do, taken when Strength is exactly 1 and the
mesh has no frozen shape; the general one, Named Attribute "hs_offset" -> Vector Math Scale by
Strength, plus Named Attribute "hs_base" (the clutch's frozen shape, zero where the mesh has
none) -> Set Position (Offset). Both give the same positions where the plain one is taken. The
hidden input Frozen Shape says whether the mesh has an hs_base; it defaults to True (the general
branch, right for every mesh) and deform_object keeps it in step with the mesh. The API paths
that differ between Blender 4.2 and 5.x are feature-detected, not version-checked:

- modifier inputs: ``mod[identifier]`` (ID properties, 4.2 to 5.1) or
  ``mod.properties.inputs.<identifier>.value`` (5.2+);
- moving a modifier: ``obj.modifiers.move`` where present, else the operator;
- the Named Attribute node's output: the enabled vector output called "Attribute";
- hiding an input from the modifier panel: ``hide_in_modifier`` where present.
"""

from __future__ import annotations

import bpy

from ._common import ATTR_BASE, ATTR_OFFSET, MODIFIER_NAME, NODE_GROUP_NAME

# Custom property on our node group: the version of its layout. A group with another (or no)
# version is rebuilt in place, so files made by older versions get the current graph.
GROUP_VERSION_KEY = "handsculpt_node_group"
# 2: adds the unscaled hs_base; 3: the plain branch for Strength 1 without a frozen shape.
GROUP_VERSION = 3
STRENGTH = "Strength"
FROZEN = "Frozen Shape"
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
            and inputs.get(FROZEN) == "NodeSocketBool"
            and outputs.get(GEOMETRY) == "NodeSocketGeometry"
            and any(n.bl_idname == "GeometryNodeSwitch" for n in group.nodes))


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


def _node(nodes, idname: str, location: tuple[float, float], **settings):
    node = nodes.new(idname)
    node.location = location
    for name, value in settings.items():
        setattr(node, name, value)
    return node


def _build_interface(group) -> None:
    group.interface.clear()
    group.interface.new_socket(name=GEOMETRY, in_out="INPUT", socket_type="NodeSocketGeometry")
    strength = group.interface.new_socket(name=STRENGTH, in_out="INPUT",
                                          socket_type="NodeSocketFloat")
    strength.default_value = 1.0
    strength.min_value = -10.0
    strength.max_value = 10.0
    frozen = group.interface.new_socket(name=FROZEN, in_out="INPUT",
                                        socket_type="NodeSocketBool")
    frozen.default_value = True
    if hasattr(frozen, "hide_in_modifier"):
        frozen.hide_in_modifier = True
    if hasattr(strength, "description"):
        strength.description = "Scales the hand's displacement (0 = rest shape, 1 = full)"
        frozen.description = "The mesh has a frozen shape (hs_base); HandSculpt keeps it in step"
    group.interface.new_socket(name=GEOMETRY, in_out="OUTPUT", socket_type="NodeSocketGeometry")
    if hasattr(group, "is_modifier"):
        group.is_modifier = True


def _build(group) -> None:
    if not hasattr(group, "interface"):
        raise RuntimeError("this Blender has no node-group interface API (Blender 4.0+ needed)")
    group.nodes.clear()
    _build_interface(group)

    nodes, links = group.nodes, group.links
    group_in = _node(nodes, "NodeGroupInput", (-800.0, 0.0))
    attribute = _vector_attribute(nodes, ATTR_OFFSET, (-800.0, -250.0))
    offset = _socket(attribute.outputs, "Attribute", "VECTOR")
    geometry = _socket(group_in.outputs, GEOMETRY)
    strength = _socket(group_in.outputs, STRENGTH)

    # General offset: Strength x hs_offset + hs_base.
    scale = _node(nodes, "ShaderNodeVectorMath", (-550.0, -250.0), operation="SCALE")
    base = _vector_attribute(nodes, ATTR_BASE, (-800.0, -450.0))
    add = _node(nodes, "ShaderNodeVectorMath", (-350.0, -350.0), operation="ADD")
    links.new(offset, scale.inputs[0])
    links.new(strength, _socket(scale.inputs, "Scale"))
    links.new(_socket(scale.outputs, "Vector"), add.inputs[0])
    links.new(_socket(base.outputs, "Attribute", "VECTOR"), add.inputs[1])

    # hs_offset as it is when Strength == 1 exactly and there is no frozen shape. The switch is
    # on the offset field, with a single-value condition: only the chosen field is evaluated,
    # and the geometry goes to one Set Position, which can then work on it in place.
    unit = _node(nodes, "FunctionNodeCompare", (-550.0, 350.0), data_type="FLOAT",
                 operation="EQUAL")
    links.new(strength, unit.inputs[0])
    unit.inputs[1].default_value = 1.0
    _socket(unit.inputs, "Epsilon").default_value = 0.0
    take_plain = _node(nodes, "FunctionNodeBooleanMath", (-350.0, 350.0), operation="NIMPLY")
    links.new(_socket(unit.outputs, "Result"), take_plain.inputs[0])
    links.new(_socket(group_in.outputs, FROZEN), take_plain.inputs[1])
    switch = _node(nodes, "GeometryNodeSwitch", (-150.0, 0.0), input_type="VECTOR")
    links.new(take_plain.outputs[0], _socket(switch.inputs, "Switch"))
    links.new(_socket(add.outputs, "Vector"), _socket(switch.inputs, "False"))
    links.new(offset, _socket(switch.inputs, "True"))
    set_position = _node(nodes, "GeometryNodeSetPosition", (0.0, 0.0))
    links.new(geometry, _socket(set_position.inputs, GEOMETRY))
    links.new(_socket(switch.outputs, "Output"), _socket(set_position.inputs, "Offset"))
    group_out = _node(nodes, "NodeGroupOutput", (200.0, 0.0))
    links.new(_socket(set_position.outputs, GEOMETRY), _socket(group_out.inputs, GEOMETRY))
    group[GROUP_VERSION_KEY] = GROUP_VERSION


def _users(group) -> list:
    return [mod for obj in bpy.data.objects for mod in obj.modifiers
            if mod.type == "NODES" and mod.node_group == group]


def ensure_node_group() -> "bpy.types.NodeTree":
    """The "HandSculpt Deform" Geometry Nodes group: reused when present and current, rebuilt in
    place when its layout is out of date (the Strength of every modifier using it is kept),
    created otherwise."""
    group = _find_group()
    if group is not None and _group_is_current(group):
        return group
    if group is None:
        group = bpy.data.node_groups.new(NODE_GROUP_NAME, "GeometryNodeTree")
    strengths = []
    for mod in _users(group):
        try:
            strengths.append((mod, _get_input(mod, input_identifier(group, STRENGTH))))
        except LookupError:
            pass                                   # no Strength before: the default applies
    _build(group)
    identifier = input_identifier(group, STRENGTH)
    for mod, value in strengths:
        _set_input(mod, identifier, value)
        mod.id_data.update_tag(refresh={"DATA"})
    return group


def upgrade_modifier(obj) -> None:
    """Brings the node group of obj's HandSculpt modifier up to date (files saved by older
    versions); nothing when it is current or obj has none."""
    mod = find_modifier(obj)
    if mod is not None and mod.node_group is not None and \
            GROUP_VERSION_KEY in mod.node_group and not _group_is_current(mod.node_group):
        ensure_node_group()


def input_identifier(group, name: str) -> str:
    for item in _interface_sockets(group, "INPUT"):
        if item.name == name:
            return item.identifier
    raise LookupError(f"node group {group.name!r} has no {name} input")


def strength_identifier(group) -> str:
    return input_identifier(group, STRENGTH)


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


def _set_input(mod, identifier: str, value) -> None:
    slot = _input_slot(mod, identifier)
    if slot is not None:
        slot.value = value
    else:
        mod[identifier] = value


def _get_input(mod, identifier: str):
    """The modifier's value of the input, or the socket's default where it has none yet."""
    slot = _input_slot(mod, identifier)
    if slot is not None:
        return slot.value
    try:
        return mod[identifier]
    except KeyError:       # inputs not synced yet: the socket's default applies
        for item in _interface_sockets(mod.node_group, "INPUT"):
            if item.identifier == identifier:
                return item.default_value
        raise


def set_strength(obj, value: float) -> None:
    """Sets the modifier's Strength input and tags obj for re-evaluation."""
    mod = _require_modifier(obj)
    _set_input(mod, strength_identifier(mod.node_group), float(value))
    obj.update_tag(refresh={"DATA"})


def get_strength(obj) -> float:
    """The Strength input of the object's HandSculpt modifier (set_strength sets it)."""
    mod = _require_modifier(obj)
    return float(_get_input(mod, strength_identifier(mod.node_group)))


def sync_frozen(obj, frozen: bool) -> None:
    """Sets the hidden Frozen Shape input (whether the mesh has an hs_base) where it differs,
    tagging obj then. Nothing where the modifier or its group has no such input."""
    mod = find_modifier(obj)
    if mod is None or mod.node_group is None:
        return
    try:
        identifier = input_identifier(mod.node_group, FROZEN)
    except LookupError:
        return                                     # an older group: it always adds hs_base
    if bool(_get_input(mod, identifier)) != frozen:
        _set_input(mod, identifier, frozen)
        obj.update_tag(refresh={"DATA"})
