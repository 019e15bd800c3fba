"""Hand joints over the network as OSC (Open Sound Control) over UDP.

`OscHand` is a `LiveSource` that listens on a UDP port (127.0.0.1:9400 unless told otherwise;
9400 is StretchSense Hand Engine's default) and turns joint messages into `JointsSample`s.
`OscSender` sends the same messages, for tests and for bridging other trackers into HandSculpt.
`joints_to_grid` maps any supported layout onto HandSculpt's (5, 5, 3) hand grid.

Address patterns (all arguments are OSC floats `f`; doubles `d` and integers `i` are accepted too)
-------------------------------------------------------------------------------------------------
``/handsculpt/joints <layout:s> x0 y0 z0 x1 y1 z1 ...``
    One hand pose. ``layout`` is one of ``"mediapipe21"`` (21 points), ``"openxr26"`` (26 joints)
    or ``"grid5x5"`` (25 points, the hand grid itself, row by row); 3 numbers per joint follow.
``/handsculpt/joints/<layout> x0 y0 z0 ...``
    The same without the layout argument, one address per layout
    (``/handsculpt/joints/mediapipe21``, ``/handsculpt/joints/openxr26``,
    ``/handsculpt/joints/grid5x5``).
``/handsculpt/wrist x y z qw qx qy qz``
    The wrist pose: a position and a rotation quaternion (w, x, y, z; normalised on arrival). It
    does not make a `JointsSample`; it is kept on the side channel `OscHand.wrist`
    (`latest()`, `drain()`, as `TrackerSample`s with station 0).
``/handsculpt/<hand>/joints ...``, ``/handsculpt/<hand>/joints/<layout> ...``,
``/handsculpt/<hand>/wrist ...``
    The same messages for a named hand, ``<hand>`` being ``left`` or ``right`` (lower case), so
    one sender can send both hands, each in its own messages (``/handsculpt/left/joints
    "mediapipe21" ...``, ``/handsculpt/right/wrist ...``). A message without a hand in its
    address (every message of a sender older than two hands) is the hand the `OscHand` was made
    for (`hand`, default ``"right"``). Any other word in the hand's place
    (``/handsculpt/Left/joints``, ``/handsculpt/both/wrist``) is a bad message, "unknown hand".
    Every `JointsSample` and wrist `TrackerSample` carries its hand (`.hand`); `latest(hand)`,
    `latest_grid(hand)` and `wrist.latest(hand)` give one hand's newest, `hands_seen` the hands
    heard from so far.
``/handsculpt/camera/status fps detection latency_ms hand``
    What a camera tracker process (`handsculpt camera`) reports about itself about once a second:
    frames per second, the fraction of frames with a hand (0..1), the per-frame latency in
    milliseconds, and whether the last frame had a hand (1.0) or not (0.0). One per tracker,
    whichever hands it follows (the last frame had any hand it follows). It does not make a
    `JointsSample` either; the newest one is kept on `OscHand.camera_status` (a `CameraStatus`,
    None before the first).

Messages may arrive alone or inside OSC bundles (a sender can bundle joints and wrist so they arrive
together, or both hands); bundle time tags are ignored, every message is applied on arrival. A
datagram that does not parse, an unknown address, an unknown hand, an unknown layout, a wrong number
of values, a non-numeric or a non-finite value, a value beyond ±`MAX_COORDINATE` (1e12, after
`scale`: past it a hand grid could overflow float32), or a zero quaternion is counted in
`stats.corrupt_frames` (one per bad message, or one per datagram that does not parse at all) with
the reason in `stats.last_error`; it never stops the reader. So is a message with a type tag
python-osc does not decode (it would skip the tag without its bytes and misread the arguments after
it), and a message whose bytes do not fill its type tags exactly: an address, type tag string or
argument cut off by the end of the message (python-osc would pad a cut float with zero bytes and
read a wrong last coordinate), or bytes left after the last argument. A bundle parses only when
every element's size is a non-negative multiple of 4 that fits in the bundle and it nests at most
`osc_wire.MAX_BUNDLE_DEPTH` (8) deep; an element that is neither a message nor a bundle, and a
bundle with no elements, is one bad message. So every datagram cut short is counted, except a
bundle cut exactly at the end of one of its elements: that is a whole bundle of fewer elements, and
the elements in it arrive. (The datagram and address level is `devices.osc_wire`; the socket and
the walk of a datagram into messages, shared with the VMC receiver, `devices.osc_receiver`.)

Sample times are the host clock (`time.monotonic()`) when the datagram was received. Coordinates
are multiplied by `scale` on arrival (for example 1000 for a tracker that sends metres when the hand
model works in millimetres).

Layouts and the grid: `handsculpt.joint_layouts` (`joints_to_grid` is also here).
"""

from __future__ import annotations

import collections
import dataclasses
import math
import threading
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from pythonosc import osc_bundle_builder, osc_message, osc_message_builder, udp_client

from ..hands import check_hand
from ..joint_layouts import GRID_SHAPE, LAYOUT_JOINTS, check_layout, joints_to_grid
from .base import JointsSample, TrackerSample
from .osc_receiver import OscReceiver, numbers
from .osc_wire import ADDRESS_CAMERA_STATUS, ADDRESS_JOINTS, ADDRESS_WRIST
from .osc_wire import Malformed as _Malformed  # the name the mutation catalog's texts use
from .osc_wire import joints_address, read_address, wrist_address

__all__ = [
    "ADDRESS_CAMERA_STATUS",
    "ADDRESS_JOINTS",
    "ADDRESS_WRIST",
    "CameraStatus",
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "LAYOUT_JOINTS",
    "OscHand",
    "OscSender",
    "WristChannel",
    "joints_to_grid",
]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 9400

# Wrist poses kept on the side channel.
_WRIST_BUFFER = 256
# Quaternions shorter than this cannot be normalised.
_MIN_QUAT_NORM = 1e-9


@dataclasses.dataclass(frozen=True)
class CameraStatus:
    """A camera tracker's report on itself (ADDRESS_CAMERA_STATUS), as received."""

    time: float                 # host clock (time.monotonic()) at arrival
    fps: float                  # frames per second the tracker processes
    detection: float            # fraction of recent frames with a hand, 0..1
    latency_ms: float           # per-frame latency, frame read to message sent
    hand: bool                  # the last frame had a hand (False: "no hand")

    def summary(self) -> str:
        """One line for a status display: rate, detection, latency, or "no hand"."""
        text = (f"camera {self.fps:.0f} fps · {100.0 * self.detection:.0f}% detected · "
                f"{self.latency_ms:.0f} ms")
        return text if self.hand else text + " · no hand"


def _camera_status(args: Sequence[Any], now: float) -> CameraStatus:
    """A CameraStatus from the message's arguments; _Malformed for values no tracker sends."""
    if len(args) != 4:
        raise _Malformed(f"{ADDRESS_CAMERA_STATUS}: needs 4 values (fps detection latency_ms "
                         f"hand), got {len(args)}")
    fps, detection, latency, hand = numbers(args, ADDRESS_CAMERA_STATUS)
    if fps < 0.0 or latency < 0.0:
        raise _Malformed(f"{ADDRESS_CAMERA_STATUS}: fps {fps:g} and latency_ms {latency:g} "
                         "must not be negative")
    if not 0.0 <= detection <= 1.0:
        raise _Malformed(f"{ADDRESS_CAMERA_STATUS}: detection {detection:g} is not a fraction "
                         "from 0 to 1")
    if hand not in (0.0, 1.0):
        raise _Malformed(f"{ADDRESS_CAMERA_STATUS}: hand {hand:g} is neither 0 (no hand) nor 1")
    return CameraStatus(time=now, fps=fps, detection=detection, latency_ms=latency,
                        hand=hand == 1.0)


class WristChannel:
    """The wrist poses an `OscHand` received: a bounded buffer with `latest()` and `drain()`.

    It has the caller side of a LiveSource, so a `Recorder` can take it as its tracker. Each pose
    carries its hand; `latest(hand)` is one hand's newest (a `Rig` with `hand=` asks for it).
    """

    def __init__(self, buffer_size: int = _WRIST_BUFFER):
        self._lock = threading.Lock()
        self._buffer: collections.deque = collections.deque(maxlen=buffer_size)
        self._latest: TrackerSample | None = None
        self._latest_by_hand: dict[str, TrackerSample] = {}

    def _push(self, sample: TrackerSample) -> None:
        with self._lock:
            self._buffer.append(sample)
            self._latest = sample
            self._latest_by_hand[sample.hand] = sample

    def latest(self, hand: str | None = None) -> TrackerSample | None:
        """The newest wrist pose of `hand` ("left"/"right"), or of either when None."""
        check_hand(hand, optional=True)
        with self._lock:
            return self._latest if hand is None else self._latest_by_hand.get(hand)

    def drain(self) -> list[TrackerSample]:
        with self._lock:
            items = list(self._buffer)
            self._buffer.clear()
        return items


class OscHand(OscReceiver):
    """Hand joints from OSC over UDP; produces `JointsSample`s (see the module docstring).

    host, port: where to listen; port 0 picks a free port (read it from `port` once
    `wait_listening()` returned True). scale: multiplies every coordinate on arrival.
    units: the units of the wrist positions (after scaling), copied into their TrackerSamples.
    hand: the hand of messages whose address names none ("left" or "right").
    The socket, the datagram walk, `latest(hand)`, `latest_grid(hand)` and `hands_seen` are
    `osc_receiver.OscReceiver`'s.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, scale: float = 1.0,
                 units: str = "cm", hand: str = "right", buffer_size: int = 256,
                 reconnect: bool = True, name: str | None = None):
        super().__init__(host, port, buffer_size=buffer_size, reconnect=reconnect, name=name)
        if not math.isfinite(scale) or scale == 0.0:
            raise ValueError(f"scale: expected a finite non-zero number, got {scale}")
        self.hand = check_hand(hand)
        self.scale = float(scale)
        self.units = units
        self.wrist = WristChannel()
        # The newest camera tracker status; one reference assignment, atomic in CPython.
        self.camera_status: CameraStatus | None = None

    def _parse_message(self, message: osc_message.OscMessage, now: float) -> JointsSample | None:
        address = message.address
        args = message.params
        named = read_address(address)
        hand = named.hand or self.hand
        if named.kind == "wrist":
            self._parse_wrist(args, now, address, hand)
            return None
        if named.kind == "camera status":
            self.camera_status = _camera_status(args, now)
            return None
        layout = named.layout
        if layout is None:
            if not args or not isinstance(args[0], str):
                raise _Malformed(f"{address}: first argument must be the layout name "
                                 f"{sorted(LAYOUT_JOINTS)}")
            layout, args = args[0], args[1:]
        if layout not in LAYOUT_JOINTS:
            raise _Malformed(f"{address}: unknown layout {layout!r}, expected one of "
                             f"{sorted(LAYOUT_JOINTS)}")
        count = LAYOUT_JOINTS[layout]
        if len(args) != 3 * count:
            raise _Malformed(f"{address}: layout {layout} needs {3 * count} values "
                             f"({count} joints x 3), got {len(args)}")
        joints = np.array(numbers(args, address, self.scale), dtype=np.float64).reshape(count, 3)
        return JointsSample(time=now, joints=joints, layout=layout, hand=hand)

    def _parse_wrist(self, args: Sequence[Any], now: float, address: str, hand: str) -> None:
        if len(args) != 7:
            raise _Malformed(f"{address}: needs 7 values (x y z qw qx qy qz), "
                             f"got {len(args)}")
        position = np.array(numbers(args[:3], address, self.scale), dtype=np.float64)
        quat = np.array(numbers(args[3:], address, first=3), dtype=np.float64)
        norm = math.hypot(*quat)
        if norm < _MIN_QUAT_NORM:
            raise _Malformed(f"{address}: quaternion has zero length")
        self.wrist._push(TrackerSample(time=now, station=0, position=position,
                                       orientation=quat / norm, units=self.units, hand=hand))


class OscSender:
    """Sends hand joints and wrist poses as OSC over UDP (python-osc's UDP client).

    double: send 64-bit doubles (`d`) instead of the usual 32-bit floats (`f`).
    hand: the hand ("left"/"right") named in the address of every joints and wrist message that
        does not name its own (`hand=` of the send methods); None: no hand in the address, as
        senders older than two hands (the receiver takes its own `hand`).
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, double: bool = False,
                 hand: str | None = None):
        self.hand = check_hand(hand, optional=True)
        self._client = udp_client.UDPClient(host, port)
        self._type = "d" if double else "f"

    def __enter__(self) -> "OscSender":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._client.close()

    def _hand(self, hand: str | None) -> str | None:
        return self.hand if hand is None else check_hand(hand)

    def _message(self, address: str, values: Iterable[float],
                 prefix: Sequence[str] = ()) -> osc_message.OscMessage:
        builder = osc_message_builder.OscMessageBuilder(address=address)
        for text in prefix:
            builder.add_arg(text, "s")
        for value in values:
            builder.add_arg(float(value), self._type)
        return builder.build()

    def _joints_message(self, joints: Any, layout: str, per_layout_address: bool,
                        hand: str | None) -> osc_message.OscMessage:
        count = check_layout(layout)
        pts = np.asarray(joints, dtype=np.float64)
        if layout == "grid5x5" and pts.shape == GRID_SHAPE:
            pts = pts.reshape(count, 3)
        if pts.shape != (count, 3):
            raise ValueError(f"joints for layout {layout!r}: expected shape ({count}, 3), "
                             f"got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("joints: expected finite values")
        if per_layout_address:
            return self._message(joints_address(hand, layout), pts.ravel())
        return self._message(joints_address(hand), pts.ravel(), prefix=(layout,))

    def _wrist_message(self, position: Any, orientation: Any,
                       hand: str | None) -> osc_message.OscMessage:
        pos = np.asarray(position, dtype=np.float64)
        quat = np.asarray(orientation, dtype=np.float64)
        if pos.shape != (3,) or quat.shape != (4,):
            raise ValueError(f"wrist: expected position (3,) and quaternion (4,) (w, x, y, z), "
                             f"got {pos.shape} and {quat.shape}")
        return self._message(wrist_address(hand), np.concatenate([pos, quat]))

    def _send(self, messages: list[osc_message.OscMessage]) -> None:
        """One message alone, several in one bundle (they arrive together or not at all)."""
        if len(messages) == 1:
            self._client.send(messages[0])
            return
        bundle = osc_bundle_builder.OscBundleBuilder(osc_bundle_builder.IMMEDIATELY)
        for message in messages:
            bundle.add_content(message)
        self._client.send(bundle.build())

    def _pose_messages(self, joints: Any, layout: str, wrist: tuple[Any, Any] | None,
                       per_layout_address: bool, hand: str | None) -> list:
        hand = self._hand(hand)
        messages = [self._joints_message(joints, layout, per_layout_address, hand)]
        if wrist is not None:
            messages.append(self._wrist_message(*wrist, hand))
        return messages

    def send_joints(self, joints: Any, layout: str, *, wrist: tuple[Any, Any] | None = None,
                    per_layout_address: bool = False, hand: str | None = None) -> None:
        """Sends one pose: `joints` (k, 3) in `layout`; with `wrist=(position, quaternion)` both go
        in one bundle. per_layout_address: use /handsculpt/joints/<layout> instead of the layout
        argument. hand: the hand to name (None: the sender's `hand`)."""
        self._send(self._pose_messages(joints, layout, wrist, per_layout_address, hand))

    def send_hands(self, joints: Mapping[str, Any], layout: str, *,
                   wrists: Mapping[str, tuple[Any, Any]] | None = None,
                   per_layout_address: bool = False) -> None:
        """Sends the poses of several hands ({hand: joints}, each named in its addresses) in one
        bundle, with each hand's wrist from `wrists` where given: one frame of a tracker that
        sees both hands arrives whole."""
        messages = []
        for hand, pts in joints.items():
            wrist = None if wrists is None else wrists.get(hand)
            messages += self._pose_messages(pts, layout, wrist, per_layout_address,
                                            check_hand(hand, "joints key"))
        if not messages:
            raise ValueError("joints: expected at least one hand")
        self._send(messages)

    def send_grid(self, grid: Any, *, wrist: tuple[Any, Any] | None = None,
                  hand: str | None = None) -> None:
        """Sends a (5, 5, 3) hand grid as layout grid5x5."""
        self.send_joints(grid, "grid5x5", wrist=wrist, hand=hand)

    def send_wrist(self, position: Any, orientation: Any, *, hand: str | None = None) -> None:
        """Sends a wrist pose: position (3,) and quaternion (w, x, y, z)."""
        self._client.send(self._wrist_message(position, orientation, self._hand(hand)))

    def send_camera_status(self, fps: float, detection: float, latency_ms: float,
                           hand: bool) -> None:
        """Sends a camera tracker's status (ADDRESS_CAMERA_STATUS), four floats."""
        self._client.send(self._message(ADDRESS_CAMERA_STATUS,
                                        (fps, detection, latency_ms, 1.0 if hand else 0.0)))

    def send_sample(self, sample: JointsSample, tracker: TrackerSample | None = None) -> None:
        """Bridges another source: sends a JointsSample (and a wrist TrackerSample with it),
        naming the sample's hand where it has one."""
        wrist = None if tracker is None else (tracker.position, tracker.orientation)
        self.send_joints(sample.joints, sample.layout, wrist=wrist, hand=sample.hand)
