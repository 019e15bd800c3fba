"""What every hand feed shares: the settings it is built from (SourceConfig, FeedConfig), the
Feed interface, the timer rate's bounds (clamped once, here), and the two ways a connected feed
reads its devices: one LiveHand (a glove with its tracker, an OSC listener, the camera) or a
pair whose subclass reads both hands (`PairFeed._read`). No bpy in here.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable

import numpy as np

from handsculpt.devices.rig import HandFrame, Rig
from handsculpt.hand import Calibration, HandModel

from .tracker_process import CameraConfig

__all__ = ["DEFAULT_RATE_HZ", "MAX_RATE_HZ", "MIN_RATE_HZ", "Feed", "FeedConfig", "GloveChannel",
           "LiveHand", "LiveHandFeed", "NothingToShow", "PairFeed", "SourceConfig", "clamp_rate"]

# Timer rate for sources without a nominal rate (OSC senders, rigs in the scene).
DEFAULT_RATE_HZ = 60.0
# The timer runs at the source's rate, within these bounds: faster than 120 Hz outruns the
# viewport's redraw; slower than 10 Hz stops feeling live.
MIN_RATE_HZ, MAX_RATE_HZ = 10.0, 120.0


def clamp_rate(rate_hz: float | None) -> float:
    """The timer's rate for a source's nominal rate (None: DEFAULT_RATE_HZ)."""
    return min(max(float(rate_hz or DEFAULT_RATE_HZ), MIN_RATE_HZ), MAX_RATE_HZ)


class NothingToShow(ValueError):
    """A timeline feed with nothing chosen yet (no log loaded): the timeline shows nothing,
    and a bind or a connect says what to choose."""


@dataclasses.dataclass
class SourceConfig:
    """What a live source needs, copied out of the scene's settings."""

    kind: str                           # a feed class's `kind` (properties.SOURCES)
    handedness: str = "right"
    hand_size: float = 1.0
    calibration_path: str = ""
    gesture: str = "flat"
    blend: float = 0.0
    animate: bool = False
    glove_url: str = ""
    glove_baud: int = 115200
    tracker: str = "NONE"               # "NONE", "FASTRAK", "FLOCK"
    tracker_url: str = ""
    tracker_baud: int = 115200
    osc_host: str = "127.0.0.1"
    osc_port: int = 9400
    leap_host: str = "127.0.0.1"
    leap_port: int = 6437
    vmc_host: str = "127.0.0.1"
    vmc_port: int = 39539
    camera: CameraConfig = dataclasses.field(default_factory=CameraConfig)

    def model(self) -> HandModel:
        return HandModel(handedness=self.handedness, size=self.hand_size)

    def calibration(self) -> Calibration | None:
        return Calibration.load(self.calibration_path) if self.calibration_path else None


@dataclasses.dataclass
class GloveChannel:
    """One hand's CyberGlove: its port, speed and the tracker station on its wrist."""

    url: str = ""
    baud: int = 115200
    station: int = 1


@dataclasses.dataclass
class FeedConfig:
    """The scene's settings a feed needs, read once (scene_hands.feed_config) when it is opened,
    the settings change or the frame does."""

    base: SourceConfig
    hands: tuple[str, ...] = ("right",)       # the enabled hands, in HANDS order
    gloves: dict[str, GloveChannel] = dataclasses.field(default_factory=dict)
    # The simulated pair: hold at this fraction of its sequence (the Blend slider); None: play.
    sequence_point: float | None = None
    read_armature: Callable[[], np.ndarray] | None = None   # the armature's grid now
    # Log replay: the loaded log (a Replay for one hand, a HandsReplay for two; raises
    # ValueError or OSError where there is none), its name for messages, and the log time at
    # timeline time 0 less the log's start (the settings' offset less the start frame's time).
    open_log: Callable[[], object] | None = None
    log_name: str = ""
    timeline_offset_s: float = 0.0

    @property
    def kind(self) -> str:
        return self.base.kind


class Feed:
    """A source of hand grids, one class per source kind. `live`: the one-hand LiveHand
    underneath where there is one (its glove is what a recording records); None where nothing
    can be recorded."""

    kind = ""
    # A timeline feed that answers for the scene even while a session is connected (the
    # panel's pose, the log, the rig); else the connected feed answers.
    overrides_session = False
    # A timeline feed that the scene's frame changes drive (scrubbing, playback, a render),
    # unless a session is connected; else only the settings' changes show it.
    follows_timeline = False
    # What a recording of this feed holds: joints (OSC, camera) rather than glove sensors.
    records_joints = False
    # Whether a two-hand recording of this feed can be made (one log holding both hands).
    records_two_hands = False
    # Its samples carry their own hand model, whose palm side binds (a log's header).
    carries_hand_model = False

    # What the kind's one-hand class (feeds.kind_feed) says for the whole kind, so that nothing
    # outside open_feed names a kind. The Source panel's sections (panel.SECTIONS) in order, and
    # the second hand's (panel.HAND_SECTIONS) when both hands are on:
    panel_sections: tuple[str, ...] = ()
    hand_sections: tuple[str, ...] = ()
    # The panel offers the second hand; else only the Hand setting.
    offers_two_hands = True
    # The panel shows the hand size (the kind builds the hand from joint angles).
    draws_hand_size = False
    # The panel offers Record (the kind's connected feed has a LiveHand to record).
    records = False
    # A change of the panel's settings sculpts at once when not connected (the pose, the log's
    # offset), through the timeline feed.
    sculpts_on_settings = False

    def __init__(self, hands: tuple[str, ...], rate_hz: float | None,
                 live: "LiveHand | None" = None):
        self.hands = tuple(hands)
        self.rate_hz = clamp_rate(rate_hz)
        self.live = live

    @classmethod
    def open(cls, config: FeedConfig) -> "Feed":
        """Builds and starts the feed. Raises ValueError for settings that cannot work; device
        errors (a port that does not open) arrive later as status, since the readers reconnect."""
        raise NotImplementedError

    @classmethod
    def on_timeline(cls, config: FeedConfig) -> "Feed":
        """Builds the feed for one look at the timeline (a frame, a settings change): open,
        without the checks a connect makes."""
        return cls.open(config)

    @classmethod
    def idle_status(cls, config: FeedConfig, hand: str) -> str:
        """The panel's line for `hand` while no session is connected."""
        return "on the timeline" if cls.follows_timeline else "not connected"

    def palm_sign(self, hand: str) -> float | None:
        """The palm side of `hand`'s samples (carries_hand_model), or None: the scene's hand
        model's."""
        return None

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        """{hand: grid} of the newest sample of each hand seen, in HANDS order; never blocks.
        now: time.monotonic() for a connected feed, the timeline's time (seconds: frame / fps)
        for a timeline feed. drain: discard the buffered samples in between (a recorder
        drains them itself, so while recording the loop only peeks)."""
        raise NotImplementedError

    def follow(self, config: FeedConfig) -> None:
        """The scene's settings changed while connected: take what applies without reopening
        (the simulated glove's pose, the one hand's name)."""
        if len(self.hands) == 1 and len(config.hands) == 1:
            self.hands = tuple(config.hands)

    def seen(self, hand: str) -> float | None:
        """When `hand` last sent a new sample (time.monotonic()), or None (never, or a feed of
        one hand, which says only "connected")."""
        return None

    def measured_rate_hz(self) -> float | None:
        """The device's own measured rate, or None (the loop counts its ticks instead)."""
        return None if self.live is None else self.live.stats().rate_hz

    def status(self) -> str | None:
        """What the source says about itself beyond the rate (the camera's figures), or None."""
        return None if self.live is None else self.live.status()

    def error(self) -> str | None:
        return None if self.live is None else self.live.error()

    def stop(self) -> None:
        if self.live is not None:
            self.live.stop()


class LiveHand:
    """A started device (glove, optional tracker) and what the live loop asks of it.
    nominal_rate_hz: the device's own rate (None: none), which the feed clamps."""

    def __init__(self, kind: str, rig: Rig, nominal_rate_hz: float | None):
        self.kind = kind
        self.rig = rig
        self.nominal_rate_hz = nominal_rate_hz

    @property
    def glove(self):
        return self.rig.glove

    @property
    def tracker(self):
        return self.rig.tracker

    def start(self) -> "LiveHand":
        self.rig.start()
        return self

    def stop(self) -> None:
        self.rig.stop()

    def poll(self, drain: bool = True) -> HandFrame | None:
        """The newest hand frame, or None before the first record; never blocks.

        drain: empty the buffers first (the samples in between are not needed live). A recorder
        drains them itself, so while recording the loop only peeks at the newest.
        """
        if drain:
            samples = self.rig.glove.drain()
            if self.rig.tracker is not None:
                self.rig.tracker.drain()
            if samples:
                return self.rig.frame(samples[-1], self.rig.latest_pose())
        return self.rig.latest()

    def stats(self):
        return self.rig.glove.stats

    def status(self) -> str | None:
        """What the source says about itself beyond the rate (the camera's figures), or None."""
        return None

    def error(self) -> str | None:
        """The last error either device reported, for the status line."""
        return device_error((self.rig.glove, self.rig.tracker))


def device_error(devices) -> str | None:
    """The first "name: last error" of the devices (None entries skipped) that lost their
    connection, or None."""
    for device in devices:
        if device is not None:
            stats = device.stats
            if not stats.connected and stats.last_error:
                return f"{device.name}: {stats.last_error}"
    return None


class LiveHandFeed(Feed):
    """One hand from a started LiveHand."""

    def __init__(self, hands: tuple[str, ...], live: LiveHand):
        super().__init__(hands, live.nominal_rate_hz, live)

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        frame = self.live.poll(drain=drain)
        return {} if frame is None else {self.hands[0]: frame.grid}


class PairFeed(Feed):
    """Both hands of one connection; subclasses fill in `_read` (and start their devices)."""

    def __init__(self, hands: tuple[str, ...], rate_hz: float | None,
                 live: LiveHand | None = None):
        super().__init__(hands, rate_hz, live)
        self._seen: dict[str, float] = {}

    def _read(self, drain: bool) -> dict[str, tuple[np.ndarray, float]]:
        """{hand: (grid, its sample's time.monotonic() time)} for the hands seen so far."""
        raise NotImplementedError

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        now = time.monotonic()
        read = self._read(drain)
        out = {}
        for hand in self.hands:
            if hand in read:
                grid, when = read[hand]
                self._seen[hand] = min(float(when), now)
                out[hand] = grid
        return out

    def follow(self, config: FeedConfig) -> None:
        """A pair keeps its hands: a change of hands reconnects."""

    def seen(self, hand: str) -> float | None:
        return self._seen.get(hand)
