"""What the serial tracker emulators share (FASTRAK, Flock of Birds): a pseudo-terminal port, the
serving thread, faults from a seeded generator, the log of records sent, and the command line's
fault options and serving loop.

Its own module, below both emulators, so that neither imports the other for it.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import random
import threading
import time
from typing import Callable

import numpy as np

from ..background import Background
from . import foreground
from .pty_port import PtyPort

__all__ = ["Faults", "SentRecord", "SerialEmulator", "add_fault_arguments",
           "serve_until_interrupted"]


@dataclasses.dataclass
class Faults:
    """Per-record probabilities of damage on the way out, all zero by default."""

    drop: float = 0.0            # one byte of the record is lost
    flip: float = 0.0            # one byte of the record is changed
    garbage: float = 0.0         # random bytes go out before the record
    garbage_max: int = 16        # at most this many garbage bytes at a time


@dataclasses.dataclass(frozen=True)
class SentRecord:
    """One record as it went out, with its values as the wire carries them."""

    time: float
    station: int
    units: str                   # "cm" or "in"
    binary: bool
    position: np.ndarray | None  # (3,) wire values (rounded or float32), None if not sent
    angles: np.ndarray | None    # (3,) azimuth, elevation, roll in degrees as sent
    quaternion: np.ndarray | None  # (4,) as sent
    intact: bool                 # False when a fault dropped or changed one of its bytes
    data: bytes = b""            # the record's bytes before any fault


class SerialEmulator:
    """The shared part of the serial emulators: a PtyPort, a serving thread, faults, a log.

    Subclasses implement `_receive(data)` for bytes from the driver and `_tick(now)` for
    records due at `now`, and send records through `_send_record` (which logs them in `sent`).
    Use as a context manager or call start() and close().
    """

    # Seconds the serving thread sleeps between polls of the port: the command latency.
    POLL_INTERVAL = 0.002
    # Bytes of driver input kept in `received`.
    RECEIVED_KEPT = 65536

    def __init__(self, link: str | None = None, *, seed: int = 0, log_size: int = 4096):
        self.port = PtyPort(link)
        self._rng = random.Random(seed)
        self._faults = Faults()
        # One lock for the port and the device state: the test thread unplugs, injects and
        # changes poses while the serving thread reads and writes.
        self._lock = threading.RLock()
        self._server = Background(self._serve, f"emulator-{type(self).__name__}")
        self._epoch = time.monotonic()
        self.sent: collections.deque[SentRecord] = collections.deque(maxlen=log_size)
        self.commands: collections.Counter = collections.Counter()  # command name -> count
        self.received = bytearray()          # every byte from the driver, for tests

    # --- lifecycle ----------------------------------------------------------------------------

    @property
    def path(self) -> str:
        """The path a driver opens."""
        return self.port.path

    def start(self) -> "SerialEmulator":
        self._server.start()
        return self

    def close(self) -> None:
        """Stops serving and removes the port."""
        self._server.stop(2.0)
        with self._lock:
            self.port.close()

    def __enter__(self) -> "SerialEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def now(self) -> float:
        """Seconds since the emulator was made: the time pose sources are called with."""
        return time.monotonic() - self._epoch

    # --- faults and the port ------------------------------------------------------------------

    def set_faults(self, **rates) -> None:
        """Sets fault rates by name (drop, flip, garbage, garbage_max); others are kept."""
        with self._lock:
            self._faults = dataclasses.replace(self._faults, **rates)

    def clear_faults(self) -> None:
        with self._lock:
            self._faults = Faults()

    def inject(self, data: bytes) -> None:
        """Sends raw bytes to the driver now, as line noise would."""
        with self._lock:
            self._write(data)

    def garbage(self, count: int) -> bytes:
        """`count` random bytes from the emulator's seeded generator."""
        with self._lock:
            return bytes(self._rng.randrange(256) for _ in range(count))

    def unplug(self) -> None:
        """The port disappears (the device keeps running, as behind a USB adapter)."""
        with self._lock:
            self.port.unplug()

    def replug(self) -> None:
        with self._lock:
            self.port.replug()

    # --- for subclasses -----------------------------------------------------------------------

    def _receive(self, data: bytes) -> None:
        raise NotImplementedError

    def _tick(self, now: float) -> None:
        pass

    def _write(self, data: bytes) -> None:
        try:
            self.port.write(data)
        except (OSError, ValueError):  # the port went away under us: the bytes are lost
            pass

    def _send_record(self, data: bytes, log: Callable[[bool], SentRecord]) -> None:
        """Sends one record through the fault model, logging `log(intact)` first, so a record
        is in `sent` before the driver can have read it."""
        faults, rng = self._faults, self._rng
        out = bytearray(data)
        intact = True
        if faults.drop and rng.random() < faults.drop and out:
            del out[rng.randrange(len(out))]
            intact = False
        if faults.flip and rng.random() < faults.flip and out:
            out[rng.randrange(len(out))] ^= rng.randrange(1, 256)
            intact = False
        if faults.garbage and rng.random() < faults.garbage:
            noise = bytes(rng.randrange(256) for _ in range(rng.randint(1, faults.garbage_max)))
            out[:0] = noise
        self.sent.append(log(intact))
        self._write(bytes(out))

    def _serve(self) -> None:
        while not self._server.stopping.is_set():
            with self._lock:
                data = self.port.read(timeout=0.0) if self.port.plugged else b""
                if data:
                    self.received += data
                    if len(self.received) > self.RECEIVED_KEPT:
                        del self.received[:-self.RECEIVED_KEPT]
                    self._receive(data)
                self._tick(self.now())
            self._server.stopping.wait(self.POLL_INTERVAL)


def add_fault_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--link", help="a stable path (symlink) to the pty, e.g. /tmp/tracker")
    parser.add_argument("--seed", type=int, default=0, help="seed of the fault generator")
    parser.add_argument("--drop", type=float, default=0.0,
                        help="probability per record of a lost byte")
    parser.add_argument("--flip", type=float, default=0.0,
                        help="probability per record of a changed byte")
    parser.add_argument("--garbage", type=float, default=0.0,
                        help="probability per record of random bytes before it")
    parser.add_argument("--still", action="store_true",
                        help="fixed poses instead of slowly circling ones")


def serve_until_interrupted(emulator: SerialEmulator, args: argparse.Namespace,
                            description: str) -> int:
    """Serves with the command line's faults until Ctrl-C (foreground.serve_until_interrupted)."""
    emulator.set_faults(drop=args.drop, flip=args.flip, garbage=args.garbage)
    return foreground.serve_until_interrupted(emulator, emulator.path, description)
