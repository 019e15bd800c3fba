"""The API reference covers every public name: each name in the `__all__` of handsculpt,
handsculpt.logs, handsculpt.blender and handsculpt.batch is in the built site's inventory
(objects.inv, written by mkdocstrings) and has a docstring that is not empty.

The docstrings are read the way the site reads them: griffe, statically from python/ (so
handsculpt.blender needs no bpy), with the extensions of docs/hooks: the compiled core, which
is not in python/, by inspection of the installed one, and a constant's comment as its
docstring.
"""

from __future__ import annotations

import subprocess
import sys
import zlib
from pathlib import Path

import pytest

griffe = pytest.importorskip("griffe")
pytest.importorskip("mkdocs")

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "docs/hooks"))

from comment_docstrings import CommentDocstrings  # noqa: E402
from compiled_core import CompiledCore  # noqa: E402

MODULES = ("handsculpt", "handsculpt.logs", "handsculpt.blender", "handsculpt.batch")


def load(module: str, search_path: Path = ROOT / "python"):
    loader = griffe.GriffeLoader(search_paths=[str(search_path)],
                                 extensions=griffe.load_extensions(CommentDocstrings(), CompiledCore()))
    found = loader.load(module)
    loader.resolve_aliases(implicit=True, external=False)
    return found


def public_names(module) -> list[str]:
    return [getattr(name, "name", name) for name in (module.exports or ())]


def undocumented(module) -> list[str]:
    """The names of `module`'s __all__ that have no docstring, or none that says anything."""
    missing = []
    for name in public_names(module):
        try:
            docstring = module[name].docstring
        except (KeyError, griffe.AliasResolutionError):
            missing.append(f"{name} (not found)")
            continue
        if docstring is None or not docstring.value.strip():
            missing.append(name)
    return missing


def inventory(site: Path) -> set[str]:
    """The names objects.inv lists, and the anchors they point at (a re-exported binding is
    listed as handsculpt._core.X at #handsculpt.X)."""
    data = (site / "objects.inv").read_bytes()
    body = zlib.decompress(data.split(b"zlib.\n", 1)[1]).decode()
    names = set()
    for line in body.splitlines():
        name, _role, _priority, uri = line.split(" ", 4)[:4]
        names.add(name)
        names.add(uri.rsplit("#", 1)[-1].replace("$", name))
    return names


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The manual built strictly into a temporary folder."""
    out = tmp_path_factory.mktemp("site")
    result = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet",
                             "-f", str(ROOT / "mkdocs.yml"), "-d", str(out)],
                            cwd=ROOT, capture_output=True, text=True,
                            env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"})
    assert result.returncode == 0, result.stderr[-3000:]
    return out


@pytest.mark.parametrize("module", MODULES)
def test_every_public_name_has_a_docstring(module):
    loaded = load(module)
    assert public_names(loaded), f"{module} has no __all__"
    assert undocumented(loaded) == []


@pytest.mark.parametrize("module", MODULES)
def test_every_public_name_is_in_the_built_reference(site, module):
    listed = inventory(site)
    missing = [name for name in public_names(load(module)) if f"{module}.{name}" not in listed]
    assert missing == []


def test_the_bindings_carry_their_own_docstrings():
    """The compiled core's functions and classes, as Python sees them (not griffe)."""
    import handsculpt._core as core

    names = [n for n in dir(core) if not n.startswith("_")]
    assert names and [n for n in names if not (getattr(core, n).__doc__ or "").strip()] == []


def test_a_name_without_a_docstring_is_found(tmp_path):
    """The check can fail: a package whose __all__ names an undocumented function, and a
    constant with neither docstring nor comment."""
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text(
        '"""A package."""\n__all__ = ["documented", "bare", "LIMIT", "NOTED"]\n'
        "LIMIT = 3\n# Seconds a reader waits.\nNOTED = 2.0\n"
        'def documented():\n    """Says why."""\n'
        "def bare():\n    pass\n")
    assert undocumented(load("pkg", tmp_path)) == ["bare", "LIMIT"]
