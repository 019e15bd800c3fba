"""The command line's serving loop, shared by the emulators that serve until interrupted (the
serial devices over a pty, the Leap service over a WebSocket).

Its own module, below every emulator that uses it.
"""

from __future__ import annotations

import sys
import time

__all__ = ["serve_until_interrupted"]


def serve_until_interrupted(emulator, address: str, description: str | None = None) -> int:
    """Serves with `emulator` (a context manager that starts it and stops it) until Ctrl-C:
    `address` (what a script or a driver opens) goes to stdout first, then `description` to
    stderr. Returns 0, the exit status of a stop the user asked for."""
    with emulator:
        print(address, flush=True)
        if description:
            print(f"{description}; Ctrl-C to stop", file=sys.stderr, flush=True)
        try:
            while True:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
    return 0
