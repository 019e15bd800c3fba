"""A Leap Motion / Ultraleap controller live, as its service serves it: the Leap WebSocket
protocol, version 6, at ``ws://127.0.0.1:6437/v6.json`` (the Orion v4 service; for Gemini v5 and
v6 the community's UltraleapTrackingWebSocket bridge over LeapC).

`LeapSource` is a `LiveSource` (a reader thread, reconnection with back-off, never blocking the
caller). On connecting it reads the service's first message, ``{"serviceVersion": ..,
"version": 6}`` (any other version, or a frame first, is an "open failed" error and a retry),
then sends ``{"enableGestures": false}``, ``{"background": true}``, ``{"focused": true}`` and
``{"optimizeHMD": <optimize_hmd>}``. Every frame after that gives one `LeapSample` per hand: its
joints as the Leap importer reads a recording's frame (`handsculpt.leap_frames`, one code path:
mediapipe21, mm in the Leap frame, the wrist estimated the same way), its hand from Leap's
``type``, its arrival time on the host clock, and the frame's Leap timestamp and the hand's Leap
id (which Leap keeps while it tracks the hand), so the lag can be measured.

Refused and counted in `stats.corrupt_frames`, with the reason in `stats.last_error`, never
raised: a message that is not JSON; a message over MAX_FRAME_BYTES (the connection is kept); a
frame the importer would refuse (a missing finger, a field that is not 3 finite numbers within
±MAX_COORDINATE, a hand type that is neither "left" nor "right"), or whose joints, wrist
estimated, are not finite. A message over websockets' own limit (4 x MAX_FRAME_BYTES) makes the
library close the connection (code 1009): it is counted too and the source reconnects.

Handedness: each frame's hand is checked against its palm normal (`handedness.chirality`, the
cue the importer's check uses). One frame that disagrees is tracker noise and passes; from the
MISLABELLED_FRAMES-th disagreeing frame in a row that Leap hand's samples are refused (each
counted as a corrupt frame) until a frame agrees again: a live mesh driven by the wrong hand
model bends the wrong way, where a log keeps the label and warns.

`latest(hand)`, `latest_grid(hand)`, `hands_seen` and `drain()` are those of `OscHand`, so a
feed of both hands reads either source alike. `status_line()` says what the user needs to know:
connected or not (and why), "no frames for N s" when the service is silent, the rate and hands.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import time
from typing import Iterable

import numpy as np
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from ..handedness import chirality
from ..joint_layouts import joints_to_grid
from ..leap_frames import LeapFrameError, frame_hands, place_wrists
from ..rotations import MAX_COORDINATE
from .base import HandsSource, JointsSample

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "MAX_FRAME_BYTES", "MISLABELLED_FRAMES",
           "PROTOCOL_VERSION", "LeapSample", "LeapServiceError", "LeapSource"]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 6437
PROTOCOL_VERSION = 6
# A frame with two hands is about 7 KB; a message 30 times that is not a frame.
MAX_FRAME_BYTES = 256 * 1024
# websockets' own limit: past it the library fails the connection (1009), so it sits above ours.
_LIBRARY_MAX_BYTES = 4 * MAX_FRAME_BYTES
# How long one _read waits for a message, so stop() is noticed well within a second.
_RECV_TIMEOUT = 0.1
# Messages taken per _read after the first, without waiting, to keep up with bursts.
_BURST = 64
# Seconds to connect and to wait for the service's version message.
OPEN_TIMEOUT = 2.0
# Seconds a close waits for the service's reply, so stop() and a reconnect stay short.
CLOSE_TIMEOUT = 0.5
# Disagreeing frames in a row after which a hand's label is taken as wrong (see the docstring).
MISLABELLED_FRAMES = 5
# Seconds without a frame after which the status line says the service is silent (the service
# sends about 110 frames a second, also with no hand in view).
SILENT_S = 1.0


class LeapServiceError(OSError):
    """The service at the address does not speak Leap protocol 6."""


@dataclasses.dataclass(frozen=True)
class LeapSample(JointsSample):
    """A JointsSample of one Leap hand, with the frame's Leap timestamp and the hand's id."""

    leap_time_us: float | None = None   # the frame's timestamp, µs of the service's clock
    leap_id: object = None              # the Leap hand id


class LeapSource(HandsSource):
    """Hands from a Leap service over WebSocket protocol 6; produces `LeapSample`s (see the
    module docstring). host, port: the service's address. optimize_hmd: the controller is on a
    headset (sent as ``{"optimizeHMD": ...}``)."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 optimize_hmd: bool = False, buffer_size: int = 256, reconnect: bool = True,
                 name: str | None = None):
        super().__init__(buffer_size=buffer_size, reconnect=reconnect, name=name or "Leap")
        self.host = host
        self.port = int(port)
        self.optimize_hmd = bool(optimize_hmd)
        self.service_version: object = None     # the service's "serviceVersion", once open
        self._ws = None
        self._closing: contextlib.ExitStack | None = None     # closes the connection
        self._disagreeing: dict[object, int] = {}   # Leap hand id -> disagreeing frames in a row
        self._heard_at: float | None = None         # host time of the last message or the open

    @property
    def uri(self) -> str:
        return f"ws://{self.host}:{self.port}/v6.json"

    # --- the caller side (latest, latest_grid, hands_seen: HandsSource's) -----------------------

    def status_line(self, now: float | None = None) -> str:
        """One line for the add-on's status: not connected (and the last error), silent ("no
        frames for N s"), or the rate, the hands and the refused frames."""
        stats = self.stats
        where = f"Leap {self.host}:{self.port}"
        if not stats.connected:
            why = f": {stats.last_error}" if stats.last_error else ""
            return f"{where}: not connected{why}; retrying"
        now = time.monotonic() if now is None else now
        heard = self._heard_at
        if heard is not None and now - heard >= SILENT_S:
            return f"{where}: connected, no frames for {now - heard:.0f} s"
        hands = " + ".join(self.hands_seen) or "no hand"
        refused = f" · {stats.corrupt_frames} refused" if stats.corrupt_frames else ""
        return f"{where}: {stats.rate_hz:.0f} samples/s · {hands}{refused}"

    # --- LiveSource -----------------------------------------------------------------------------

    def _open(self) -> None:
        # As a context manager, the form websockets keeps (a bare connect() is deprecated).
        stack = contextlib.ExitStack()
        ws = stack.enter_context(connect(self.uri, open_timeout=OPEN_TIMEOUT,
                                         close_timeout=CLOSE_TIMEOUT,
                                         max_size=_LIBRARY_MAX_BYTES, proxy=None))
        try:
            first = ws.recv(timeout=OPEN_TIMEOUT)
            try:
                hello = json.loads(first)
            except (ValueError, RecursionError):
                hello = None
            if not isinstance(hello, dict) or "version" not in hello:
                raise LeapServiceError(f"{self.uri} sent {str(first)[:60]!r} where the service's "
                                       "version message belongs")
            if hello["version"] != PROTOCOL_VERSION:
                raise LeapServiceError(f"{self.uri} speaks Leap protocol version "
                                       f"{str(hello['version'])[:20]}, expected "
                                       f"{PROTOCOL_VERSION}")
            for option in ({"enableGestures": False}, {"background": True}, {"focused": True},
                           {"optimizeHMD": self.optimize_hmd}):
                ws.send(json.dumps(option))
        except BaseException:
            stack.close()
            raise
        self.service_version = hello.get("serviceVersion")
        self._disagreeing.clear()
        self._heard_at = time.monotonic()
        self._ws, self._closing = ws, stack

    def _close(self) -> None:
        stack, self._ws, self._closing = self._closing, None, None
        if stack is not None:
            stack.close()

    def _read(self) -> Iterable[LeapSample]:
        ws = self._ws
        if ws is None:
            raise OSError("connection closed")
        try:
            messages = [ws.recv(timeout=_RECV_TIMEOUT, decode=False)]
        except TimeoutError:
            return []
        except ConnectionClosed as exc:
            raise self._closed(exc) from None
        for _ in range(_BURST):          # what else has arrived, without waiting
            try:
                messages.append(ws.recv(timeout=0, decode=False))
            except (TimeoutError, ConnectionClosed):
                break                    # a close is raised by the next _read
        now = time.monotonic()
        self._heard_at = now
        samples = []
        for data in messages:
            samples += self._frame_samples(data, now)
        self._keep_hands(samples)
        return samples

    # --- the frames -----------------------------------------------------------------------------

    def _closed(self, exc: ConnectionClosed) -> OSError:
        """The error a closed connection ends the read with; a message over the library's limit
        (closed by websockets with 1009) also counts as a refused frame."""
        if exc.sent is not None and exc.sent.code == 1009:
            self._refuse(f"a message over {_LIBRARY_MAX_BYTES} bytes: the connection was dropped")
        return OSError(f"the service closed the connection: {exc}")

    def _refuse(self, reason: str) -> list:
        self._corrupt(1)
        self._error(reason)
        return []

    def _frame_samples(self, data: bytes, now: float) -> list[LeapSample]:
        """The samples of one message, or [] with the message counted when it is refused."""
        if len(data) > MAX_FRAME_BYTES:
            return self._refuse(f"a message of {len(data)} bytes, over the {MAX_FRAME_BYTES}"
                                "-byte limit for a frame")
        try:
            frame = json.loads(data)
        except (ValueError, RecursionError) as exc:
            return self._refuse(f"a message that is not JSON: {str(exc)[:80]}")
        try:
            stamp, hands = frame_hands(frame)
        except LeapFrameError as exc:
            return self._refuse(f"frame refused: {exc}")
        if not hands:
            return []
        try:
            stamp = float(stamp)
        except OverflowError:
            stamp = math.inf
        if not math.isfinite(stamp):
            return self._refuse("frame refused: 'timestamp' is not a finite number")
        joints = place_wrists(np.array([h.joints for h in hands]),
                              np.array([h.direction for h in hands]))
        if not (np.isfinite(joints).all() and (np.abs(joints) <= MAX_COORDINATE).all()):
            return self._refuse(f"frame refused: joints not finite or beyond "
                                f"±{MAX_COORDINATE:g} mm (a zero palm direction?)")
        seen = chirality(joints_to_grid(joints, "mediapipe21"),
                         np.array([h.palm_normal for h in hands]))
        samples = []
        for h, pts, palm in zip(hands, joints, seen):
            if self._mislabelled(h.id, h.type, palm):
                self._refuse(f"hand {h.id}: labelled {h.type}, but its palm is the other "
                             f"hand's for {self._disagreeing[h.id]} frames in a row")
                continue
            samples.append(LeapSample(time=now, joints=pts, layout="mediapipe21", hand=h.type,
                                      leap_time_us=stamp, leap_id=h.id))
        return samples

    def _mislabelled(self, hid, label: str, palm: str) -> bool:
        """Whether Leap hand `hid`, labelled `label`, whose palm now shows `palm` ("" when
        undetermined), has disagreed MISLABELLED_FRAMES frames in a row."""
        if palm == label:
            self._disagreeing.pop(hid, None)
        elif palm:
            self._disagreeing[hid] = self._disagreeing.get(hid, 0) + 1
        return self._disagreeing.get(hid, 0) >= MISLABELLED_FRAMES
