"""Small pieces the serial drivers share, and the base of the two tracker drivers (FASTRAK,
Flock of Birds), which read records off a port the same way and differ in how they frame them."""

from __future__ import annotations

import time

import serial

from .base import LiveSource, TrackerSample

__all__ = ["PollClock", "SerialTracker", "close_port"]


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


class SerialTracker(LiveSource):
    """A tracker that sends records over a serial port, streaming or each on a poll command.

    A subclass names its device (DEVICE, for errors) and its poll command (POLL_COMMAND); its
    __init__ sets `_serial` (None), `_rx` (a bytearray), `_in_junk` (False) and `_poll` (a
    PollClock); its _open opens `_serial`. It says whether it polls (`_polled`), which command
    quiets the device on close (`_goodbye`: the one that ends streaming, or None), and frames
    the samples out of `_rx` (`_parse`), calling `_junk` for every byte it has to skip.
    """

    DEVICE = "tracker"
    POLL_COMMAND = b""

    def _polled(self) -> bool:
        raise NotImplementedError

    def _goodbye(self) -> bytes | None:
        raise NotImplementedError

    def _parse(self) -> list[TrackerSample]:
        raise NotImplementedError

    def _close(self) -> None:
        port, self._serial = self._serial, None
        # Stopping the output leaves the device quiet for its next user.
        close_port(port, self._goodbye())

    def _read(self) -> list[TrackerSample]:
        port = self._serial
        if port is None:
            raise serial.SerialException(f"{self.DEVICE} port is not open")
        if self._polled() and self._poll.due():
            port.write(self.POLL_COMMAND)
        chunk = port.read(max(1, port.in_waiting))
        if chunk:
            self._rx += chunk
        return self._parse()

    def _junk(self) -> None:
        """Marks skipped bytes: a run of them counts as one corrupt frame."""
        if not self._in_junk:
            self._in_junk = True
            self._corrupt()
