"""HandSculpt for Blender: sculpt meshes with a glove-driven parametric hand surface.

An extension (see blender_manifest.toml): installed from the zip that scripts/build-extension
makes, it is the module ``bl_ext.<repository>.handsculpt`` and imports the ``handsculpt`` package
from the wheels bundled with it. For development it loads from the source tree the same way: link
this folder into a local extension repository as ``handsculpt`` and put the repository's
``python/`` folder on ``sys.path`` (PYTHONPATH). Only relative imports refer to the add-on itself.
"""

from __future__ import annotations

if __package__ == "handsculpt" or not __package__:
    # Loaded as a top-level "handsculpt" module it would shadow the library it needs.
    raise ImportError("the HandSculpt add-on must be loaded as an extension (bl_ext.<repo>."
                      "handsculpt) or as a package under another name, not as 'handsculpt'")

try:
    import handsculpt as _handsculpt  # noqa: F401 - the library, from the wheels or sys.path
    import handsculpt.blender as _handsculpt_blender  # noqa: F401
except ImportError as exc:
    raise ImportError("HandSculpt's Python package is missing: install the extension zip built "
                      "by scripts/build-extension, or, from a source checkout, put the "
                      f"repository's python/ folder on PYTHONPATH ({exc})") from exc

from . import handlers, live, operators, panel, properties  # noqa: E402
from .feeds import tracker_process  # noqa: E402

# Registered in this order, unregistered in the reverse one (live stops the source, then
# tracker_process stops any tracker process left).
_modules = (tracker_process, properties, operators, panel, handlers, live)


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()
