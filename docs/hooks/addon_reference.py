"""The add-on's settings and operators, read from its source with `ast` (the docs build has no
bpy): every property's name, type, default, range and tooltip, every operator's id, label and
description, and which panel section draws what (addon/panel.py).

Only what the definitions spell out is evaluated: literals, the module's own constant tuples
(the enum items), f-strings, and calls of the few pure helpers they use (the serial port
examples, loaded from python/handsculpt/devices/ports.py alone). A property made by a helper
(`_baud("Baud Rate", ...)`) is the helper's `return XProperty(...)` with its arguments bound.
tests/python/test_docs_panel.py checks the result against the registered add-on in real bpy.
"""

from __future__ import annotations

import ast
import importlib.util
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ADDON = ROOT / "addon"

PROPERTY_TYPES = ("BoolProperty", "IntProperty", "FloatProperty", "StringProperty",
                  "EnumProperty", "PointerProperty", "CollectionProperty")
# bpy's defaults where a definition gives none.
IMPLICIT_DEFAULTS = {"BoolProperty": False, "IntProperty": 0, "FloatProperty": 0.0,
                     "StringProperty": ""}
# The pure helpers a definition may call, by the module that holds them (no package import:
# loading handsculpt/__init__ would need the compiled core).
PURE_MODULES = {"handsculpt.devices.ports": ROOT / "python/handsculpt/devices/ports.py"}


class Unresolved(ValueError):
    """A definition uses something this reader does not evaluate (say so, never guess)."""


@dataclass
class Prop:
    """One property as its definition spells it."""
    attr: str                       # the Python attribute (scene.handsculpt.<attr>)
    kind: str                       # "EnumProperty", ...
    name: str = ""
    description: str = ""
    default: object = None
    has_default: bool = False
    items: tuple | None = None      # enum items; None where they come from a function
    items_doc: str = ""             # a dynamic enum: its function's docstring
    minimum: object = None
    maximum: object = None
    soft_min: object = None
    soft_max: object = None
    subtype: str = ""
    unit: str = ""
    options: tuple = ()
    pointer: str = ""               # PointerProperty's type


@dataclass
class Operator:
    cls: str
    idname: str
    label: str
    description: str
    options: tuple = ()
    props: list[Prop] = field(default_factory=list)
    mixins: tuple = ()              # base classes besides bpy.types.Operator (ImportHelper)


@dataclass
class Section:
    """What one panel (or one source's part of it) draws, in order: ("prop", owner, attr) with
    owner "settings" or "hand", and ("op", idname)."""
    title: str
    items: list[tuple] = field(default_factory=list)


def _load_pure(module: str):
    path = PURE_MODULES.get(module)
    if path is None:
        return None
    spec = importlib.util.spec_from_file_location(f"_docs_{path.stem}", path)
    loaded = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(loaded)
    return loaded


class Module:
    """One add-on module: its constants, its helpers and its imported pure functions."""

    def __init__(self, path: Path):
        self.path = path
        self.tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        self.functions = {node.name: node for node in self.tree.body
                          if isinstance(node, ast.FunctionDef)}
        self.classes = {node.name: node for node in self.tree.body
                        if isinstance(node, ast.ClassDef)}
        self.calls = {}                         # imported pure functions by local name
        for node in self.tree.body:
            if isinstance(node, ast.ImportFrom) and node.module in PURE_MODULES:
                loaded = _load_pure(node.module)
                for alias in node.names:
                    self.calls[alias.asname or alias.name] = getattr(loaded, alias.name)
        self.constants = {}
        for node in self.tree.body:
            if isinstance(node, ast.Assign) and len(node.targets) == 1 and \
                    isinstance(node.targets[0], ast.Name):
                try:
                    self.constants[node.targets[0].id] = self.evaluate(node.value, {})
                except Unresolved:
                    pass

    def evaluate(self, node, env: dict):
        """The value of an expression made of literals, constants, f-strings and pure calls."""
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name):
            for scope in (env, self.constants):
                if node.id in scope:
                    return scope[node.id]
            if node.id in self.classes:         # type=HandSculptHand: the class's name
                return node.id
            raise Unresolved(f"{self.path.name}:{node.lineno}: name {node.id!r}")
        if isinstance(node, (ast.Tuple, ast.List)):
            return tuple(self.evaluate(e, env) for e in node.elts)
        if isinstance(node, ast.Set):
            return tuple(sorted(self.evaluate(e, env) for e in node.elts))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            value = self.evaluate(node.operand, env)
            return -value if isinstance(node.op, ast.USub) else value
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
            return self.evaluate(node.left, env) + self.evaluate(node.right, env)
        if isinstance(node, ast.JoinedStr):
            return "".join(self.evaluate(v, env) if isinstance(v, ast.Constant)
                           else format(self.evaluate(v.value, env)) for v in node.values)
        if isinstance(node, ast.Attribute):     # bpy.types.Object: the type's name
            return node.attr
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
                node.func.id in self.calls:
            args = [self.evaluate(a, env) for a in node.args]
            kwargs = {k.arg: self.evaluate(k.value, env) for k in node.keywords}
            return self.calls[node.func.id](*args, **kwargs)
        raise Unresolved(f"{self.path.name}:{getattr(node, 'lineno', '?')}: "
                         f"{ast.dump(node)[:80]}")

    def prop(self, attr: str, call: ast.Call, env: dict | None = None) -> Prop:
        """The property a call makes: XProperty(...) or a helper returning one."""
        env = env or {}
        func = call.func.id if isinstance(call.func, ast.Name) else ""
        if func in self.functions:              # a helper: bind its parameters, read its return
            helper = self.functions[func]
            params = [a.arg for a in helper.args.args]
            bound = dict(zip(params, (self.evaluate(a, env) for a in call.args)))
            bound.update({k.arg: self.evaluate(k.value, env) for k in call.keywords})
            returns = [n for n in ast.walk(helper) if isinstance(n, ast.Return)]
            if len(returns) != 1 or not isinstance(returns[0].value, ast.Call):
                raise Unresolved(f"{self.path.name}: helper {func} is not one return XProperty")
            return self.prop(attr, returns[0].value, bound)
        if func not in PROPERTY_TYPES:
            raise Unresolved(f"{self.path.name}:{call.lineno}: {attr} is not a property call")
        prop = Prop(attr=attr, kind=func)
        for keyword in call.keywords:
            key, value = keyword.arg, keyword.value
            if key in ("update", "poll", "get", "set"):
                continue
            if key == "items" and isinstance(value, ast.Name) and value.id in self.functions:
                prop.items_doc = (ast.get_docstring(self.functions[value.id]) or "").split(
                    "\n\n")[0].replace("\n", " ")
                continue
            evaluated = self.evaluate(value, env)
            if key == "items":
                prop.items = evaluated
            elif key == "default":
                prop.default, prop.has_default = evaluated, True
            elif key in ("min", "max"):
                setattr(prop, "minimum" if key == "min" else "maximum", evaluated)
            elif key == "type":
                prop.pointer = evaluated
            elif key in ("name", "description", "soft_min", "soft_max", "subtype", "unit",
                         "options"):
                setattr(prop, key, evaluated)
        prop.name = prop.name or attr            # Blender names an unnamed property by its id
        if not prop.has_default:
            if func in IMPLICIT_DEFAULTS:
                prop.default, prop.has_default = IMPLICIT_DEFAULTS[func], True
            elif func == "EnumProperty" and prop.items:
                prop.default, prop.has_default = prop.items[0][0], True
        return prop

    def class_props(self, name: str) -> list[Prop]:
        """The properties a class declares as annotations, in order."""
        props = []
        for node in self.classes[name].body:
            if isinstance(node, ast.AnnAssign) and isinstance(node.annotation, ast.Call):
                props.append(self.prop(node.target.id, node.annotation))
        return props

    def class_value(self, name: str, attr: str, default=None):
        for node in self.classes[name].body:
            if isinstance(node, ast.Assign) and any(
                    isinstance(t, ast.Name) and t.id == attr for t in node.targets):
                return self.evaluate(node.value, {})
        return default


def _docstring_text(node) -> str:
    """A docstring as Blender shows it in a tooltip: its lines joined."""
    return " ".join((ast.get_docstring(node) or "").split())


# --- what the add-on defines ------------------------------------------------------------------

def settings() -> dict[str, list[Prop]]:
    """The properties of each settings class in addon/properties.py, by class name."""
    module = Module(ADDON / "properties.py")
    return {name: module.class_props(name)
            for name in ("HandSculptSettings", "HandSculptHand", "HandSculptPreferences")}


def operators() -> list[Operator]:
    """Every operator in addon/operators.py, in the order of its `classes` tuple."""
    module = Module(ADDON / "operators.py")
    found = []
    for name, node in module.classes.items():
        idname = module.class_value(name, "bl_idname")
        if idname is None:
            continue
        description = module.class_value(name, "bl_description") or _docstring_text(node)
        found.append(Operator(cls=name, idname=idname, label=module.class_value(name, "bl_label"),
                              description=description,
                              options=module.class_value(name, "bl_options", ()),
                              props=module.class_props(name),
                              mixins=tuple(b.id for b in node.bases if isinstance(b, ast.Name))))
    return found


def _feeds_sections() -> tuple[dict, dict]:
    """Which source kinds list each panel section and each second-hand section (addon/feeds)."""
    panel, hand = {}, {}
    for path in sorted((ADDON / "feeds").glob("*.py")):
        module = Module(path)
        for name in module.classes:
            kind = module.class_value(name, "kind")
            if not kind:
                continue
            for attr, table in (("panel_sections", panel), ("hand_sections", hand)):
                for section in module.class_value(name, attr, ()):
                    if kind not in table.setdefault(section, []):
                        table[section].append(kind)
    return panel, hand


class _PanelReader:
    """Walks addon/panel.py's draw code: the props and operators each function draws, following
    calls of the module's own functions and the SECTIONS tables."""

    def __init__(self):
        self.module = Module(ADDON / "panel.py")
        self.tables = {}
        for node in self.module.tree.body:
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Dict):
                self.tables[node.targets[0].id] = {
                    k.value: v.id for k, v in zip(node.value.keys, node.value.values)}

    def items(self, function: ast.FunctionDef, tables: list | None = None) -> list[tuple]:
        """("prop", owner, attr) and ("op", idname) in source order; a call through a table
        (SECTIONS[section](...)) is noted as ("table", name) in `tables` and not followed."""
        found = []
        for node in sorted((n for n in ast.walk(function) if isinstance(n, ast.Call)),
                           key=lambda n: (n.lineno, n.col_offset)):
            func = node.func
            if isinstance(func, ast.Attribute) and func.attr == "prop" and len(node.args) >= 2:
                owner = node.args[0].id if isinstance(node.args[0], ast.Name) else ""
                found.append(("prop", "settings" if owner in ("settings", "self") else "hand",
                              node.args[1].value))
            elif isinstance(func, ast.Attribute) and func.attr == "operator" and node.args:
                found.append(("op", node.args[0].value))
            elif isinstance(func, ast.Name) and func.id in self.module.functions:
                found.extend(self.items(self.module.functions[func.id], tables))
            elif isinstance(func, ast.Subscript) and isinstance(func.value, ast.Name) and \
                    func.value.id in self.tables and tables is not None:
                tables.append(func.value.id)
        return found

    def panels(self) -> list[tuple[str, ast.FunctionDef]]:
        """(label, draw) of each Panel class, in the order of the module's `classes`."""
        found = []
        for name, node in self.module.classes.items():
            label = self.module.class_value(name, "bl_label")
            draws = [n for n in node.body if isinstance(n, ast.FunctionDef) and n.name == "draw"]
            if label and draws:
                found.append((label, draws[0]))
        return found


def panel_sections() -> list[Section]:
    """The panel's sections in the order a user meets them: each panel's own items, then one
    section per source-specific part (titled by the sources that show it)."""
    reader = _PanelReader()
    source_labels = {item[0]: item[1] for item in Module(ADDON / "properties.py")
                     .constants["SOURCES"]}
    by_table = dict(zip(("SECTIONS", "HAND_SECTIONS"), _feeds_sections()))
    sections = []
    for label, draw in reader.panels():
        tables: list[str] = []
        sections.append(Section(label, reader.items(draw, tables)))
        for table in dict.fromkeys(tables):
            for key, function in reader.tables[table].items():
                kinds = by_table[table].get(key, [])
                names = ", ".join(source_labels[k] for k in kinds) or key
                title = f"{label}: {names}" if table == "SECTIONS" else \
                    f"{label}: {names}, the second hand"
                sections.append(Section(title, reader.items(reader.module.functions[function])))
    return sections
