"""Griffe extension: the compiled core (`handsculpt._core`) joins the package read from python/.

mkdocstrings reads the package statically from python/ (mkdocs.yml's `paths`), where only the
Python sources are: `scripts/setup` builds the C++ module into the virtual environment, not into
the checkout. Without this, every name the package re-exports from the core would be missing
from the API reference. When the package read from python/ has no `_core`, the one that
`import handsculpt._core` finds (the installed build of this checkout) is inspected and set as
its member, as griffe would have done had the module been beside the sources. Loaded by
mkdocstrings (mkdocs.yml) and by tests/python/test_docs_api.py.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import griffe

PACKAGE = "handsculpt"
CORE = "_core"


class CompiledCore(griffe.Extension):
    def on_package(self, *, pkg, loader, **kwargs) -> None:
        if pkg.path != PACKAGE or CORE in pkg.members:
            return
        # Imported here, with the caller's sys.path (python/ is not on it), so that the
        # installed package is the one found; an ImportError says to run scripts/setup.
        compiled = importlib.import_module(f"{PACKAGE}.{CORE}")
        core = griffe.inspect(CORE, filepath=Path(compiled.__file__),
                              parent=pkg, extensions=loader.extensions,
                              docstring_parser=loader.docstring_parser,
                              docstring_options=loader.docstring_options,
                              lines_collection=loader.lines_collection,
                              modules_collection=loader.modules_collection)
        pkg.set_member(CORE, core)
