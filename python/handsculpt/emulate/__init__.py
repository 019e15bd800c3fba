"""Device emulators speaking the real protocols (the serial devices over pseudo-terminals, the
Leap service over a WebSocket, a VMC sender over UDP), for tests and for trying the live path
without hardware; `handsculpt emulate NAME ...` runs them too. Above devices/ and logs/ (the
emulators replay recordings), below nothing but the command line:

    python -m handsculpt.emulate cyberglove --link /tmp/glove
    python -m handsculpt.emulate fastrak --link /tmp/tracker
    python -m handsculpt.emulate flock --link /tmp/bird
    python -m handsculpt.emulate leap RECORDING.json.lz --port 6437   (a WebSocket)
    python -m handsculpt.emulate vmc --log take.hslog [--port 39539]   (UDP, not a pty)

Each prints the port path to open, then serves until interrupted.
"""

from __future__ import annotations

import importlib
import sys

from .pty_port import PtyPort

__all__ = ["PtyPort", "main"]

# Emulator name -> module in this package with a main(argv) function.
EMULATORS = {"cyberglove": "cyberglove", "fastrak": "fastrak", "flock": "flock", "leap": "leap",
             "vmc": "vmc"}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in EMULATORS:
        print(f"usage: python -m handsculpt.emulate {{{','.join(EMULATORS)}}} [options]",
              file=sys.stderr)
        return 2
    module = importlib.import_module(f".{EMULATORS[argv[0]]}", __name__)
    return module.main(argv[1:])
