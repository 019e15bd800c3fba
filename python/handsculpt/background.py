"""One background thread that runs a loop until asked to stop: the start/stop lifecycle the live
sources, the recorder and the device emulators share.

The loop polls `stopping` (an Event: `while not stopping.is_set()`, or `stopping.wait(s)` to
sleep and wake at once on stop). start() is a no-op while the thread runs and starts a fresh one
after stop(); stop() never joins the thread it is called from (a loop that stops itself).
Imports nothing of the package, so every floor may use it.
"""

from __future__ import annotations

import threading
from typing import Callable

__all__ = ["Background"]


class Background:
    """A daemon thread running `loop()`, named `name` (a string, or a callable giving it at each
    start), started and stopped any number of times."""

    def __init__(self, loop: Callable[[], None], name: str | Callable[[], str]):
        self._loop = loop
        self._name = name
        self.stopping = threading.Event()
        self.thread: threading.Thread | None = None

    @property
    def running(self) -> bool:
        return self.thread is not None and self.thread.is_alive()

    def start(self) -> None:
        if self.running:
            return
        self.stopping.clear()
        name = self._name() if callable(self._name) else self._name
        self.thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self.thread.start()

    def stop(self, timeout: float | None = None) -> None:
        """Asks the loop to stop and waits for it up to `timeout` seconds (None: until it ends)."""
        self.stopping.set()
        thread, self.thread = self.thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout)
