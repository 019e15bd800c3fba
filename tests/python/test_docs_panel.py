"""The manual's panel reference against the add-on registered in real bpy.

docs/hooks/addon_reference.py reads the add-on's definitions with `ast` (the docs build has no
bpy) and docs/hooks/panel_page.py writes them into docs/panel.md. Here every property of the
registered settings, hand groups and preferences, and every registered operator, is compared with
that reading (name, description, default, range, enum items) and looked for in the page's text.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from test_addon import dev_addon

import bpy  # noqa: E402
import bpy_extras.io_utils  # noqa: E402  (on sys.path once bpy is imported)
import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "docs/hooks"))

import addon_reference  # noqa: E402
import panel_page  # noqa: E402


@pytest.fixture(scope="module")
def addon():
    """The add-on enabled from the tree, from this module's own extension repository."""
    with dev_addon("docs-panel", "HandSculpt docs panel") as added:
        yield added


# What every PropertyGroup and Operator has without the add-on declaring it.
BUILTIN = {"rna_type", "name", "bl_idname"}
# Float defaults and ranges go through Blender's float32.
FLOAT_TOL = 1e-6


def _same(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return abs(float(a) - float(b)) <= FLOAT_TOL * max(1.0, abs(float(a)))
    return a == b


def differences(props: list, rna_props) -> list[str]:
    """What the reading `props` says differently from the registered `rna_props`, and the
    registered properties it lacks: one line each."""
    found = []
    registered = {p.identifier: p for p in rna_props if p.identifier not in BUILTIN}
    read = {p.attr: p for p in props}
    found += [f"{attr}: registered, missing from the reference" for attr in registered
              if attr not in read]
    for attr, prop in read.items():
        rna = registered.get(attr)
        if rna is None:
            found.append(f"{attr}: in the reference, not registered")
            continue
        checks = [("name", prop.name, rna.name), ("description", prop.description,
                                                  rna.description)]
        if prop.subtype:
            checks.append(("subtype", prop.subtype, rna.subtype))
        if prop.kind in ("BoolProperty", "IntProperty", "FloatProperty", "StringProperty"):
            checks.append(("default", prop.default, rna.default))
        if prop.kind in ("IntProperty", "FloatProperty"):
            for key, value, rna_value in (("min", prop.minimum, rna.hard_min),
                                          ("max", prop.maximum, rna.hard_max),
                                          ("soft_min", prop.soft_min, rna.soft_min),
                                          ("soft_max", prop.soft_max, rna.soft_max)):
                if value is not None:
                    checks.append((key, value, rna_value))
        if prop.kind == "EnumProperty" and prop.items is not None:
            checks.append(("default", prop.default, rna.default))
            checks.append(("items", [tuple(i[:3]) for i in prop.items],
                           [(i.identifier, i.name, i.description) for i in rna.enum_items]))
        if prop.kind == "PointerProperty":
            checks.append(("type", prop.pointer, rna.fixed_type.identifier))
        found += [f"{attr}: {key} {value!r} in the reference, {rna_value!r} registered"
                  for key, value, rna_value in checks if not _same(value, rna_value)]
    return found


def _preferences_rna(addon):
    return bpy.context.preferences.addons[addon.name].preferences.bl_rna.properties


def _settings_rna():
    """The registered HandSculptSettings' properties (a PropertyGroup is not in bpy.types)."""
    return bpy.types.Scene.bl_rna.properties["handsculpt"].fixed_type.properties


def _hand_rna():
    return _settings_rna()["left"].fixed_type.properties


def test_settings_match_the_registered_ones(addon):
    classes = addon_reference.settings()
    assert differences(classes["HandSculptSettings"],
                       _settings_rna()) == []
    assert differences(classes["HandSculptHand"],
                       _hand_rna()) == []
    assert differences(classes["HandSculptPreferences"], _preferences_rna(addon)) == []


def test_operators_match_the_registered_ones(addon):
    read = {op.idname: op for op in addon_reference.operators()}
    registered = {f"handsculpt.{name}" for name in dir(bpy.ops.handsculpt)}
    assert set(read) == registered
    for idname, op in read.items():
        rna = getattr(bpy.ops.handsculpt, idname.split(".")[1]).get_rna_type()
        assert (op.label, op.description) == (rna.name, " ".join(rna.description.split()))
        inherited = {name for mixin in op.mixins
                     for name in getattr(bpy_extras.io_utils, mixin).__annotations__}
        assert differences(op.props, [p for p in rna.properties
                                      if p.identifier not in inherited]) == []


def test_the_page_shows_every_property_and_operator():
    """The generated text: each setting's Python path and tooltip, each operator's id."""
    page = panel_page.render()
    classes = addon_reference.settings()
    for cls, path in (("HandSculptSettings", "scene.handsculpt."),
                      ("HandSculptHand", "scene.handsculpt.left."),
                      ("HandSculptPreferences", "preferences.")):
        for prop in classes[cls]:
            if prop.pointer == "HandSculptHand":
                continue
            assert f"`{path}{prop.attr}`" in page, (cls, prop.attr)
            assert panel_page._cell(prop.description) in page, (cls, prop.attr)
    for op in addon_reference.operators():
        assert f"`bpy.ops.{op.idname}()`" in page
        assert panel_page._cell(op.description) in page


def test_a_drifted_description_is_found(addon):
    """The check can fail: a reading whose tooltip, default or item differs is reported."""
    props = addon_reference.settings()["HandSculptSettings"]
    rna = _settings_rna()
    by_attr = {p.attr: p for p in props}
    drifted = [dataclasses.replace(p, description=p.description + " (old text)")
               if p.attr == "border_mm" else p for p in props]
    assert differences(drifted, rna) == [
        f"border_mm: description {by_attr['border_mm'].description + ' (old text)'!r} in the "
        f"reference, {rna['border_mm'].description!r} registered"]
    items = list(by_attr["mode"].items)
    items[0] = (items[0][0], items[0][1], "rays from elsewhere")
    drifted = [dataclasses.replace(p, items=tuple(items)) if p.attr == "mode" else p
               for p in props]
    assert [line.split(":")[0] for line in differences(drifted, rna)] == ["mode"]
    drifted = [dataclasses.replace(p, default=21.0) if p.attr == "border_mm" else p
               for p in props if p.attr != "strength"]
    assert sorted(differences(drifted, rna)) == [
        "border_mm: default 21.0 in the reference, 20.0 registered",
        "strength: registered, missing from the reference"]


def test_the_reader_refuses_what_it_cannot_evaluate(tmp_path):
    """A definition built from something not spelled out in the module is an error, not a
    guess."""
    source = tmp_path / "props.py"
    source.write_text("from bpy.props import FloatProperty\nimport random\n"
                      "class S:\n    x: FloatProperty(name='X', default=random.random())\n")
    with pytest.raises(addon_reference.Unresolved, match="props.py:4"):
        addon_reference.Module(source).class_props("S")
