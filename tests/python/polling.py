"""Waiting, in a test, for what another thread or process brings about (a sample arriving, a
reconnect, a recorder stopping): poll a predicate until it holds or a timeout passes.

A module's own timeout goes in with functools.partial(wait_until, timeout=...).
"""

from __future__ import annotations

import time

__all__ = ["wait_until"]


def wait_until(predicate, timeout: float = 2.0) -> bool:
    """True as soon as `predicate()` is true; after `timeout` seconds, its value once more."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return bool(predicate())
