"""What every OSC-over-UDP source shares: the socket, the datagram loop and the hardened walk of a
datagram into messages, so `osc.OscHand` (HandSculpt's own addresses) and `vmc.VmcHand` (the VMC
protocol) read the wire one way.

`OscReceiver` is a `LiveSource` that binds a UDP port, reads datagrams in bursts, splits each one
with `osc_wire.split_datagram`, refuses what python-osc would misread (`osc_wire.check_message`),
decodes the rest with python-osc and hands each message to the subclass's `_parse_message`. A bad
message or datagram is counted in `stats.corrupt_frames` with the reason in `stats.last_error`;
it never stops the reader. The subclass may also return samples from `_datagram_done`, called
after the last message of every datagram (VMC completes a hand at the end of a bundle).

Samples carry their hand; `latest(hand)`, `latest_grid(hand)` and `hands_seen` are per hand.
`numbers` is the one check of numeric arguments (finite, within ±MAX_COORDINATE).
"""

from __future__ import annotations

import errno
import math
import socket
import threading
import time
from typing import Any, Iterable, Sequence

from pythonosc import osc_message

from ..rotations import MAX_COORDINATE
from .base import HandsSource, JointsSample
from .osc_wire import Malformed, Unparsable, check_message, split_datagram

__all__ = ["OscReceiver", "PortInUse", "numbers"]

# Largest UDP payload; a datagram is read whole or not at all.
_MAX_DATAGRAM = 65536
# How long one _read waits for a datagram, so stop() is noticed well within a second.
_RECV_TIMEOUT = 0.1
# Datagrams taken per _read after the first, without waiting, to keep up with bursts.
_BURST = 64
# errno of a bind to a port another socket holds (EADDRINUSE; Windows' WSAEADDRINUSE).
_IN_USE = {errno.EADDRINUSE, 10048}


class PortInUse(OSError):
    """The UDP port is taken by another program (or another receiver)."""


def numbers(args: Sequence[Any], address: str, scale: float = 1.0, first: int = 0) -> list[float]:
    """The arguments (the first is argument `first` of the message) as floats times `scale`, each
    a finite number within ±MAX_COORDINATE; Malformed naming the argument otherwise."""
    values = []
    for position, arg in enumerate(args, start=first):
        # bool is an int subclass; OSC T/F arguments are not coordinates.
        if isinstance(arg, bool) or not isinstance(arg, (int, float)):
            raise Malformed(f"{address}: argument {position} is {type(arg).__name__}, "
                            "expected a number")
        value = float(arg)
        if not math.isfinite(value):
            raise Malformed(f"{address}: argument {position} is {value}, expected a finite number")
        value *= scale
        if not abs(value) <= MAX_COORDINATE:
            raise Malformed(f"{address}: argument {position} is {arg!r}"
                            f"{'' if scale == 1.0 else f' (x {scale!r})'}, beyond "
                            f"±{MAX_COORDINATE:g}, the limit for a coordinate")
        values.append(value)
    return values


class OscReceiver(HandsSource):
    """A UDP port read as OSC; subclasses implement `_parse_message` (see the module docstring).

    host, port: where to listen; port 0 picks a free port (read it from `port` once
    `wait_listening()` returned True).
    """

    def __init__(self, host: str, port: int, *, buffer_size: int = 256, reconnect: bool = True,
                 name: str | None = None):
        super().__init__(buffer_size=buffer_size, reconnect=reconnect, name=name)
        self.host = host
        self._requested_port = int(port)
        self._bound_port: int | None = None
        self._socket: socket.socket | None = None
        self._listening = threading.Event()
        # Host clock of the last datagram, good or bad (None before the first); one float
        # assignment, atomic in CPython.
        self.last_datagram: float | None = None

    @property
    def port(self) -> int:
        """The port listened on: the bound one once open, else the one asked for."""
        return self._bound_port if self._bound_port is not None else self._requested_port

    def wait_listening(self, timeout: float = 1.0) -> bool:
        """Blocks until the socket is bound (True) or `timeout` seconds pass (False)."""
        return self._listening.wait(timeout)

    def silence(self, now: float | None = None) -> float | None:
        """Seconds since the last datagram (since listening began before the first), or None
        while not listening."""
        if not self._listening.is_set():
            return None
        now = time.monotonic() if now is None else now
        since = self.last_datagram if self.last_datagram is not None else self._listen_time
        return max(0.0, now - since)

    # --- LiveSource -----------------------------------------------------------------------------

    def _open(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # Keep the port once it was chosen, so a reconnect does not move it.
            sock.bind((self.host, self.port))
        except OSError as exc:
            sock.close()
            if exc.errno in _IN_USE:
                raise PortInUse(f"UDP port {self.port} on {self.host} is in use by another "
                                "program (close it, or choose another port)") from None
            raise
        sock.settimeout(_RECV_TIMEOUT)
        self._socket = sock
        self._bound_port = sock.getsockname()[1]
        self._listen_time = time.monotonic()
        self._listening.set()

    def _close(self) -> None:
        self._listening.clear()
        sock, self._socket = self._socket, None
        if sock is not None:
            sock.close()

    def _read(self) -> Iterable[JointsSample]:
        sock = self._socket
        if sock is None:
            raise OSError("socket closed")
        try:
            datagrams = [sock.recv(_MAX_DATAGRAM)]
        except socket.timeout:
            return []
        # Take what else is already queued without waiting.
        sock.setblocking(False)
        try:
            for _ in range(_BURST):
                datagrams.append(sock.recv(_MAX_DATAGRAM))
        except (BlockingIOError, InterruptedError):
            pass
        finally:
            sock.settimeout(_RECV_TIMEOUT)
        now = time.monotonic()
        self.last_datagram = now
        samples: list[JointsSample] = []
        for dgram in datagrams:
            samples.extend(self._parse_datagram(dgram, now))
        self._keep_hands(samples)
        return samples

    # --- parsing --------------------------------------------------------------------------------

    def _parse_message(self, message: osc_message.OscMessage, now: float) -> JointsSample | None:
        """One decoded message: a sample, or None; Malformed for a message that cannot be used."""
        raise NotImplementedError

    def _datagram_done(self, dgram: bytes, now: float) -> list[JointsSample]:
        """Samples completed by the datagram just parsed (after its last message); none here."""
        return []

    def _parse_datagram(self, dgram: bytes, now: float) -> list[JointsSample]:
        try:
            parts = split_datagram(dgram)
        except Unparsable as exc:
            self._reject(f"unparsable datagram of {len(dgram)} bytes: {exc}")
            return []
        samples = []
        for part in parts:
            try:
                if isinstance(part, Malformed):
                    raise part
                check_message(part)
                # python-osc raises several types on garbage; all mean the message is bad.
                try:
                    message = osc_message.OscMessage(part)
                except Exception as exc:  # noqa: BLE001
                    if len(parts) == 1:
                        raise Malformed(f"unparsable datagram of {len(dgram)} bytes: "
                                        f"{exc}") from None
                    raise Malformed(f"unparsable message of {len(part)} bytes in a bundle: "
                                    f"{exc}") from None
                sample = self._parse_message(message, now)
            except Malformed as exc:
                self._reject(str(exc))
                continue
            if sample is not None:
                samples.append(sample)
        return samples + self._datagram_done(dgram, now)

    def _reject(self, reason: str) -> None:
        self._corrupt(1)
        self._error(reason)

