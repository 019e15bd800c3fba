"""Small pieces the serial drivers share."""

from __future__ import annotations

import time

__all__ = ["PollClock", "close_port"]


def close_port(port, goodbye: bytes | None = None) -> None:
    """Sends `goodbye` (a command that leaves the device quiet for its next user), then closes
    the port; never raises (the port may already be gone)."""
    if port is None:
        return
    if goodbye:
        try:
            port.write(goodbye)
            port.flush()
        except Exception:
            pass
    try:
        port.close()
    except Exception:
        pass


class PollClock:
    """When to send the next poll at a steady rate: a late poll does not try to catch up."""

    def __init__(self, rate_hz: float):
        self.period = 1.0 / float(rate_hz)
        self.next = 0.0

    def reset(self) -> None:
        self.next = 0.0

    def due(self, now: float | None = None) -> bool:
        """True (and the clock advanced) when a poll is due now."""
        now = time.monotonic() if now is None else now
        if now < self.next:
            return False
        self.next += self.period
        if self.next < now:  # late, or the first poll
            self.next = now + self.period
        return True
