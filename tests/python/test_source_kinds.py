"""No module outside tests compares against a source-kind string ("SIMULATED", "LOG", ...): the
kinds live in addon/feeds/ (each class's `kind`, the tables open_feed looks up) and in the menu
(properties.SOURCES); everything else asks a feed class (feeds.kind_feed, feeds.connects).

The scan reads the sources' syntax trees (no import, no bpy): a `==`, `!=`, `in` or `not in`
with a kind string on either side (alone or in a literal tuple, list or set), and a `match` case
on one."""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCANNED = ("addon", "python")


def source_kinds(root: Path = ROOT) -> set[str]:
    """The menu's identifiers: the first item of each entry of properties.SOURCES."""
    tree = ast.parse((root / "addon" / "properties.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "SOURCES" for t in node.targets):
            return {entry.elts[0].value for entry in node.value.elts}
    raise AssertionError("properties.SOURCES not found")


def _kind_strings(node, kinds: set[str]) -> list[str]:
    if isinstance(node, ast.Constant) and node.value in kinds:
        return [node.value]
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return [s for elt in node.elts for s in _kind_strings(elt, kinds)]
    return []


def _is_object_type(node) -> bool:
    """`x.type` or `getattr(x, "type", ...)`."""
    if isinstance(node, ast.Attribute):
        return node.attr == "type"
    return isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
        node.func.id == "getattr" and len(node.args) >= 2 and \
        isinstance(node.args[1], ast.Constant) and node.args[1].value == "type"


def kind_comparisons(root: Path = ROOT) -> list[str]:
    """'file:line: code' for each comparison against a source-kind string under root's addon/
    and python/. A comparison with a `.type` (or getattr(obj, "type")) is Blender's object type,
    which spells one kind's name: not a kind."""
    kinds = source_kinds(root)
    found = []
    for folder in SCANNED:
        for path in sorted((root / folder).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            text = path.read_text(encoding="utf-8")
            lines = text.splitlines()
            for node in ast.walk(ast.parse(text)):
                hits = []
                if isinstance(node, ast.Compare) and not any(
                        _is_object_type(side) for side in (node.left, *node.comparators)):
                    for side in (node.left, *node.comparators):
                        hits += _kind_strings(side, kinds)
                elif isinstance(node, ast.match_case):
                    hits += [s for n in ast.walk(node.pattern) for s in _kind_strings(n, kinds)]
                if hits:
                    line = (node.pattern if isinstance(node, ast.match_case) else node).lineno
                    code = lines[line - 1].strip()
                    found.append(f"{rel}:{line}: {code}")
    return found


def test_the_kinds_are_the_menus():
    assert source_kinds() == {"SIMULATED", "GLOVE", "OSC", "LOG", "ARMATURE", "CAMERA", "LEAP",
                              "VMC"}


def test_no_module_compares_against_a_source_kind():
    assert kind_comparisons() == []


def _copy(tmp_path: Path) -> Path:
    for folder in SCANNED:
        shutil.copytree(ROOT / folder, tmp_path / folder,
                        ignore=shutil.ignore_patterns("__pycache__", "*.so", "data"))
    return tmp_path


def test_a_planted_comparison_is_found(tmp_path):
    root = _copy(tmp_path)
    panel = root / "addon" / "panel.py"
    panel.write_text(panel.read_text() + "\n\ndef planted(settings):\n"
                     "    return settings.source == 'LOG'\n")
    live = root / "python" / "handsculpt" / "planted.py"
    live.write_text("def f(kind):\n    if kind in ('OSC', 'CAMERA'):\n        return 1\n"
                    "    match kind:\n        case 'GLOVE':\n            return 2\n")
    found = kind_comparisons(root)
    assert found == ["addon/panel.py:" + str(len(panel.read_text().splitlines())) +
                     ": return settings.source == 'LOG'",
                     "python/handsculpt/planted.py:2: if kind in ('OSC', 'CAMERA'):",
                     "python/handsculpt/planted.py:5: case 'GLOVE':"]


def test_a_kind_in_a_table_or_an_assignment_is_not_a_comparison(tmp_path):
    root = _copy(tmp_path)
    (root / "python" / "handsculpt" / "planted.py").write_text(
        "kind = 'LOG'\nTABLE = {'OSC': 1}\nlabel = TABLE.get('OSC')\n")
    assert kind_comparisons(root) == []


def test_blenders_object_type_is_not_a_kind_but_a_kind_beside_it_is(tmp_path):
    root = _copy(tmp_path)
    (root / "python" / "handsculpt" / "planted.py").write_text(
        "def f(obj, s):\n    return obj.type == 'ARMATURE' or s.kind == 'ARMATURE'\n")
    assert kind_comparisons(root) == [
        "python/handsculpt/planted.py:2: return obj.type == 'ARMATURE' or s.kind == 'ARMATURE'"]
