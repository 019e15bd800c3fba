"""The panel reference's generated part: addon_reference's reading of the add-on, as Markdown
tables grouped by the panel's sections, then each hand's own settings, what the panel does not
show, the operators with their options, and the preferences."""

from __future__ import annotations

import html

import addon_reference as ref

SETTINGS_PATH = "scene.handsculpt."
HAND_PATH = "scene.handsculpt.left.", "scene.handsculpt.right."
PREFERENCES_PATH = "preferences."
HEADER = ("| Setting | Python | Type | Default | Range | Tooltip |\n"
          "|---|---|---|---|---|---|")
KIND_NAMES = {"BoolProperty": "Boolean", "IntProperty": "Integer", "FloatProperty": "Float",
              "StringProperty": "Text", "EnumProperty": "Choice", "PointerProperty": "Object",
              "CollectionProperty": "Collection"}


def _cell(text: str) -> str:
    return html.escape(str(text), quote=False).replace("|", "&#124;").replace("\n", " ")


def _code(value) -> str:
    if isinstance(value, str):
        return f'`"{value}"`' if value == "" else f"`{value}`"
    return f"`{value!r}`"


def _number(value) -> str:
    return f"{value:g}" if isinstance(value, float) else f"{value:,}".replace(",", "\u2009")


def prop_type(prop: ref.Prop) -> str:
    kind = KIND_NAMES[prop.kind]
    if prop.kind == "PointerProperty":
        kind = f"Pointer to {prop.pointer}"
    extra = [s.lower().replace("_", " ") for s in (prop.subtype, prop.unit) if s]
    return kind + (f" ({', '.join(extra)})" if extra else "")


def prop_range(prop: ref.Prop) -> str:
    parts = []
    if prop.minimum is not None or prop.maximum is not None:
        low = "" if prop.minimum is None else _number(prop.minimum)
        high = "" if prop.maximum is None else _number(prop.maximum)
        parts.append(f"{low} to {high}".strip())
    if prop.soft_min is not None or prop.soft_max is not None:
        low = "" if prop.soft_min is None else _number(prop.soft_min)
        high = "" if prop.soft_max is None else _number(prop.soft_max)
        parts.append(f"slider {low} to {high}".strip())
    return "; ".join(parts) or "\u2014"


def prop_tooltip(prop: ref.Prop) -> str:
    text = _cell(prop.description)
    if prop.items:
        choices = "".join(f"<br>`{item[0]}` {_cell(item[1])}: {_cell(item[2])}"
                          for item in prop.items)
        text += choices
    elif prop.kind == "EnumProperty":
        text += f"<br>Listed when drawn: {_cell(prop.items_doc)}"
    return text


def prop_row(prop: ref.Prop, paths: tuple[str, ...]) -> str:
    python = "<br>".join(f"`{path}{prop.attr}`" for path in paths)
    default = _code(prop.default) if prop.has_default else "\u2014"
    return (f"| {_cell(prop.name or prop.attr)} | {python} | {prop_type(prop)} | {default} | "
            f"{prop_range(prop)} | {prop_tooltip(prop)} |")


def _op_anchor(idname: str) -> str:
    return "op-" + idname.replace(".", "-").replace("_", "-")


def operator_row(op: ref.Operator) -> str:
    return (f"| {_cell(op.label)} | [`bpy.ops.{op.idname}()`](#{_op_anchor(op.idname)}) | "
            f"Button | \u2014 | \u2014 | {_cell(op.description)} |")


def render() -> str:
    classes = ref.settings()
    scene = {p.attr: p for p in classes["HandSculptSettings"]}
    hand = {p.attr: p for p in classes["HandSculptHand"]}
    ops = {op.idname: op for op in ref.operators()}
    out, shown = ["## The panel", ""], set()
    for section in ref.panel_sections():
        rows = []
        for item in section.items:
            if item[0] == "op":
                key = item
                row = operator_row(ops[item[1]])
            elif item[2] in scene:
                key = ("prop", item[1], item[2])
                paths = (SETTINGS_PATH,) + (HAND_PATH if item[1] == "hand" else ())
                row = prop_row(scene[item[2]], paths)
            else:
                key = ("hand", item[2])
                row = prop_row(hand[item[2]], HAND_PATH)
            if key not in shown:
                shown.add(key)
                rows.append(row)
        if rows:
            out += [f"### {section.title}", "", HEADER, *rows, ""]
    out += ["## Each hand's own settings", "",
            "With two hands the scene's hand (its Hand setting) uses the settings above; the "
            "other hand uses its own group, `scene.handsculpt.left` or `.right` "
            "(`HandSculptHand`).", "", HEADER,
            *(prop_row(p, HAND_PATH) for p in classes["HandSculptHand"]), ""]
    hidden = [p for p in classes["HandSculptSettings"]
              if ("prop", "settings", p.attr) not in shown and p.pointer != "HandSculptHand"]
    out += ["## Not drawn as a setting", "",
            "Written by the live loop (the status line shows them) or kept for the add-on's own "
            "use.", "", HEADER, *(prop_row(p, (SETTINGS_PATH,)) for p in hidden), ""]
    out += ["## Operators", ""]
    for op in ops.values():
        out += [f"### {_cell(op.label)} {{ #{_op_anchor(op.idname)} }}", "",
                f"`bpy.ops.{op.idname}()`: {_cell(op.description)}", ""]
        if op.mixins:
            out += [f"It also takes the properties it inherits from "
                    f"{', '.join(f'`{m}`' for m in op.mixins)} (the file browser's).", ""]
        visible = [p for p in op.props if "HIDDEN" not in p.options]
        if visible:
            out += [HEADER, *(prop_row(p, ("",)) for p in visible), ""]
    out += ["## Preferences", "",
            "Edit > Preferences > Add-ons > HandSculpt; new scenes copy the ports from here.", "",
            HEADER, *(prop_row(p, (PREFERENCES_PATH,)) for p in classes["HandSculptPreferences"]),
            ""]
    return "\n".join(out)
