"""Application handlers: the timeline drives log replay and armatures; loading a file, undo and
redo drop what referred to the old data. Every handler is persistent (it must survive loading
files) and is removed again by unregister."""

from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from . import live


@persistent
def on_frame_change_post(scene, depsgraph=None):
    live.on_frame_change(scene, depsgraph)


@persistent
def on_load_pre(*_args):
    # The session's source drives the file being closed: stop it before the data goes.
    live.stop_all()


@persistent
def on_load_post(*_args):
    live.forget_data()


@persistent
def on_undo_redo_post(*_args):
    # Undo restores the bindings stored in the meshes; cached ones may no longer match them.
    live.forget_data()


# (handler list, function) in registration order.
HANDLERS = (
    ("frame_change_post", on_frame_change_post),
    ("load_pre", on_load_pre),
    ("load_post", on_load_post),
    ("undo_post", on_undo_redo_post),
    ("redo_post", on_undo_redo_post),
)


def register():
    for name, func in HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if func not in handlers:
            handlers.append(func)


def unregister():
    for name, func in reversed(HANDLERS):
        handlers = getattr(bpy.app.handlers, name)
        while func in handlers:
            handlers.remove(func)
