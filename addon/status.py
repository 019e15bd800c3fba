"""Messages for the status line and the console, and the viewport redraw that shows them."""

from __future__ import annotations

import traceback

import bpy

# Messages already printed with a traceback, so a failing tick does not flood the console.
_printed: set[str] = set()


def report(scene, message: str, exc: BaseException | None = None) -> None:
    """A message for the status line and the console (with the traceback, once per message)."""
    try:
        scene.handsculpt.status_message = message[:200]
    except Exception:  # noqa: BLE001 - the scene may be read-only during a render
        pass
    if message not in _printed:
        _printed.add(message)
        print(f"HandSculpt: {message}")
        if exc is not None and not isinstance(exc, (ValueError, OSError)):
            traceback.print_exception(exc)


def redraw() -> None:
    wm = getattr(bpy.context, "window_manager", None)
    if wm is None:
        return
    for window in wm.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def forget() -> None:
    """Prints each message again (after a file load or undo)."""
    _printed.clear()
