"""A small publish/subscribe at the bottom of the add-on: the properties' update callbacks say
what changed without importing the live loop that acts on it (which imports them)."""

from __future__ import annotations

from typing import Callable

# A scene setting changed: handlers are called with (scene, what), `what` one of the
# properties' update names ("center", "strength", "mapping_view", "source", "hands", "pose",
# "preview").
SETTINGS_CHANGED = "settings_changed"

_handlers: dict[str, list[Callable]] = {}


def subscribe(event: str, handler: Callable) -> None:
    """Calls `handler` on every `publish(event, ...)` until unsubscribed; once per handler."""
    handlers = _handlers.setdefault(event, [])
    if handler not in handlers:
        handlers.append(handler)


def unsubscribe(event: str, handler: Callable) -> None:
    """Stops calling `handler` for `event`; a handler not subscribed is left alone."""
    handlers = _handlers.get(event, [])
    if handler in handlers:
        handlers.remove(handler)


def publish(event: str, *args) -> None:
    """Calls each handler of `event` with `args`, in the order they subscribed."""
    for handler in tuple(_handlers.get(event, ())):
        handler(*args)
