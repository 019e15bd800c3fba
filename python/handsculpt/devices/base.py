"""What every live hand source shares: a reader thread, a bounded buffer of timestamped samples,
the latest sample without blocking, statistics, and reconnection with back-off.

A driver subclasses `LiveSource` and implements `_open`, `_read` and `_close`; the base runs them
on its own thread, so no caller ever blocks on a device. Nothing here touches Blender.

Samples may name their hand (`hand`: "left" or "right"): a source that gives both hands (OSC, the
camera) says whose each sample is, a glove says which hand it is made for. None, the default,
means the source did not say, as every sample did before there were two hands.
"""

from __future__ import annotations

import collections
import dataclasses
import threading
import time
from typing import Any, Iterable

import numpy as np

from ..background import Background
from ..hands import HANDS, check_hand
from ..joint_layouts import joints_to_grid

__all__ = [
    "GloveSample",
    "HandsSource",
    "JointsSample",
    "LiveSource",
    "SourceStats",
    "TrackerSample",
]


@dataclasses.dataclass(frozen=True)
class GloveSample:
    """One glove record: `raw` holds one uint8 per sensor in the glove's sensor order."""

    time: float                     # host clock (time.monotonic()) when the record was complete
    raw: np.ndarray                 # (sensors,) uint8
    status: int | None = None       # the glove's status byte, when it sends one
    ticks: int | None = None        # the glove's own timestamp (8.68048 µs ticks), when enabled
    hand: str | None = None         # "left"/"right" where the glove says which hand it fits


@dataclasses.dataclass(frozen=True)
class TrackerSample:
    """One tracker record for one station, in the tracker's units."""

    time: float
    station: int
    position: np.ndarray            # (3,) float64, in `units`
    orientation: np.ndarray         # (4,) float64 unit quaternion (w, x, y, z)
    units: str = "cm"               # "cm" or "in"
    hand: str | None = None         # "left"/"right" where the source knows whose wrist it is


@dataclasses.dataclass(frozen=True)
class JointsSample:
    """Hand joints from a network tracker, already in a known layout."""

    time: float
    joints: np.ndarray              # (k, 3) float64
    layout: str                     # "mediapipe21", "openxr26", or "grid5x5"
    hand: str | None = None         # "left"/"right" where the source says whose joints they are


@dataclasses.dataclass
class SourceStats:
    """A snapshot of a source's health, for status lines and tests."""

    connected: bool = False
    samples: int = 0                # samples delivered into the buffer
    rate_hz: float = 0.0            # over the last second
    corrupt_frames: int = 0         # records rejected by framing or checks
    dropped_samples: int = 0        # samples pushed out of the full buffer unread
    reconnects: int = 0             # successful opens after the first
    last_error: str | None = None   # the last device error or status message


class LiveSource:
    """Base of every live source. Use as a context manager, or call start() and stop().

    Subclasses implement:
      _open()  -> None: open the device (raise OSError or serial.SerialException on failure)
      _read()  -> iterable of samples: one read step, returning within about 0.1 s
      _close() -> None: release the device; must not raise
    and may call `_corrupt(n)` and `_error(message)` from `_read`.
    """

    # Seconds between reconnection attempts: doubling from the first to the last.
    BACKOFF = (0.1, 2.0)
    # Seconds stop() waits for the reader thread.
    STOP_TIMEOUT = 1.0

    def __init__(self, *, buffer_size: int = 256, reconnect: bool = True, name: str | None = None):
        if buffer_size < 1:
            raise ValueError(f"buffer_size: expected at least 1, got {buffer_size}")
        self._buffer: collections.deque = collections.deque(maxlen=buffer_size)
        self._lock = threading.Lock()
        self._reader = Background(self._run, lambda: f"handsculpt-{self.name}")
        self._stop = self._reader.stopping        # what the reader loops wait on
        self._reconnect = reconnect
        self._stats = SourceStats()
        self._times: collections.deque = collections.deque()
        self._latest: Any = None
        self._opened_once = False
        self.name = name or type(self).__name__

    # --- the device side, for subclasses ------------------------------------------------------

    def _open(self) -> None:
        raise NotImplementedError

    def _read(self) -> Iterable[Any]:
        raise NotImplementedError

    def _close(self) -> None:
        pass

    def _corrupt(self, frames: int = 1) -> None:
        with self._lock:
            self._stats.corrupt_frames += frames

    def _error(self, message: str) -> None:
        with self._lock:
            self._stats.last_error = message

    # --- the caller side ----------------------------------------------------------------------

    def start(self) -> "LiveSource":
        self._reader.start()
        return self

    def stop(self) -> None:
        """Stops the reader and closes the device, within STOP_TIMEOUT seconds."""
        self._reader.stop(self.STOP_TIMEOUT)

    def __enter__(self) -> "LiveSource":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._reader.running

    def latest(self) -> Any:
        """The newest sample, or None before the first; never blocks on the device."""
        with self._lock:
            return self._latest

    def drain(self) -> list:
        """Every buffered sample, oldest first, emptying the buffer; never blocks."""
        with self._lock:
            items = list(self._buffer)
            self._buffer.clear()
        return items

    def wait_for_sample(self, timeout: float = 1.0, after: int | None = None) -> Any:
        """Blocks until more than `after` samples have arrived (default: as many as now, i.e. a
        new one) and returns the latest, or None on time-out (tests and scripts)."""
        deadline = time.monotonic() + timeout
        start = self.stats.samples if after is None else after
        while time.monotonic() < deadline:
            if self.stats.samples > start:
                return self.latest()
            time.sleep(0.002)
        return None

    @property
    def stats(self) -> SourceStats:
        with self._lock:
            now = time.monotonic()
            while self._times and self._times[0] < now - 1.0:
                self._times.popleft()
            self._stats.rate_hz = float(len(self._times))
            return dataclasses.replace(self._stats)

    # --- the reader thread --------------------------------------------------------------------

    def _push(self, sample: Any) -> None:
        with self._lock:
            if len(self._buffer) == self._buffer.maxlen:
                self._stats.dropped_samples += 1
            self._buffer.append(sample)
            self._latest = sample
            self._stats.samples += 1
            now = time.monotonic()
            self._times.append(now)
            while self._times and self._times[0] < now - 1.0:
                self._times.popleft()

    def _set_connected(self, connected: bool) -> None:
        with self._lock:
            self._stats.connected = connected
            if connected and self._opened_once:
                self._stats.reconnects += 1
            if connected:
                self._opened_once = True

    def _run(self) -> None:
        backoff = self.BACKOFF[0]
        while not self._stop.is_set():
            try:
                self._open()
            except Exception as exc:  # a missing or busy port: report, wait, retry
                self._error(f"open failed: {exc}")
                if not self._reconnect:
                    return
                self._stop.wait(backoff)
                backoff = min(backoff * 2.0, self.BACKOFF[1])
                continue
            self._set_connected(True)
            backoff = self.BACKOFF[0]
            try:
                while not self._stop.is_set():
                    for sample in self._read():
                        self._push(sample)
            except Exception as exc:  # the port vanished or the device failed mid-stream
                self._error(f"read failed: {exc}")
            finally:
                self._set_connected(False)
                try:
                    self._close()
                except Exception:
                    pass
            if not self._reconnect:
                return
            self._stop.wait(backoff)


class HandsSource(LiveSource):
    """A live source whose joint samples name their hand (an OSC or VMC receiver, the Leap
    client): the newest sample of each hand besides the newest of all, for a feed of both hands.
    The reader calls `_keep_hands(samples)` with what it read."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._hand_lock = threading.Lock()
        self._latest_by_hand: dict[str, JointsSample] = {}

    def _keep_hands(self, samples: list) -> None:
        if samples:
            with self._hand_lock:
                for sample in samples:
                    self._latest_by_hand[sample.hand] = sample

    def latest(self, hand: str | None = None) -> Any:
        """The newest sample of `hand` ("left"/"right"), or of either when None; never blocks."""
        if check_hand(hand, optional=True) is None:
            return super().latest()
        with self._hand_lock:
            return self._latest_by_hand.get(hand)

    def latest_grid(self, hand: str | None = None) -> np.ndarray | None:
        """The newest sample of `hand` (None: of either) mapped onto the (5, 5, 3) grid, or None
        before the first."""
        sample = self.latest(hand)
        return None if sample is None else joints_to_grid(sample.joints, sample.layout)

    @property
    def hands_seen(self) -> tuple[str, ...]:
        """The hands joints arrived for so far, in HANDS order."""
        with self._hand_lock:
            return tuple(hand for hand in HANDS if hand in self._latest_by_hand)
