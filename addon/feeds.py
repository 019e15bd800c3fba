"""Hand feeds: what the live loop asks of a connected source, one class per source kind, and
`open_feed`, the one place that turns a source kind into a feed. No bpy in here.

A feed gives `{hand: (5, 5, 3) mm grid}` of the hands it has seen (`grids`); one hand is the case
of a mapping with one key. The devices underneath are sources.py's LiveHand (one glove, OSC
listener or camera) and pair_sources.py's two-hand sources; the armature is read on the main
thread through a callable the session passes in. Adding a source kind is one Feed class and an
entry in HAND_FEEDS (or PAIR_FEEDS), plus its menu entry in properties.SOURCES.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from typing import Callable

import numpy as np

from handsculpt.devices.ports import check_port
from handsculpt.devices.rig import Rig

from . import camera, pair_sources, sources

__all__ = ["ArmatureFeed", "CameraFeed", "CameraPairFeed", "Feed", "FeedConfig", "GloveFeed",
           "GlovePairFeed", "HAND_FEEDS", "HeldSimulatedFeed", "HeldSimulatedPairFeed",
           "LogFeed", "NothingToShow", "OscFeed", "OscPairFeed", "PAIR_FEEDS", "SimulatedFeed",
           "SimulatedPairFeed", "TIMELINE_HAND_FEEDS", "TIMELINE_PAIR_FEEDS", "feed_class",
           "open_feed", "simulated_pair"]


class NothingToShow(ValueError):
    """A timeline feed with nothing chosen yet (no log loaded): the timeline shows nothing,
    and a bind or a connect says what to choose."""


@dataclasses.dataclass
class FeedConfig:
    """The scene's settings a feed needs, read once (live.feed_config) when it is opened or
    the settings change."""

    base: sources.SourceConfig
    hands: tuple[str, ...] = ("right",)       # the enabled hands, in HANDS order
    gloves: dict[str, pair_sources.GloveChannel] = dataclasses.field(default_factory=dict)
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
    """A started source of hand grids. `live`: the one-hand LiveHand underneath where there is
    one (its glove is what a recording records); None where nothing can be recorded."""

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

    def __init__(self, hands: tuple[str, ...], rate_hz: float | None,
                 live: sources.LiveHand | None = None):
        self.hands = tuple(hands)
        rate = rate_hz or sources.DEFAULT_RATE_HZ
        self.rate_hz = min(max(float(rate), sources.MIN_RATE_HZ), sources.MAX_RATE_HZ)
        self.live = live

    @classmethod
    def open(cls, config: FeedConfig) -> "Feed":
        """Builds and starts the feed. Raises ValueError for settings that cannot work; device
        errors (a port that does not open) arrive later as status, since the readers reconnect."""
        raise NotImplementedError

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


# --- one hand ------------------------------------------------------------------------------

class _LiveHandFeed(Feed):
    """One hand from a started LiveHand."""

    def __init__(self, hands: tuple[str, ...], live: sources.LiveHand):
        super().__init__(hands, live.rate_hz, live)

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        frame = self.live.poll(drain=drain)
        return {} if frame is None else {self.hands[0]: frame.grid}


class SimulatedFeed(_LiveHandFeed):
    """The simulated glove at the panel's pose (held, or looping with Animate)."""

    kind = "SIMULATED"

    @classmethod
    def open(cls, config: FeedConfig) -> "SimulatedFeed":
        base = config.base
        glove = sources.PanelGlove(base.gesture, base.blend, base.animate,
                                   calibration=base.calibration())
        live = sources.LiveHand(cls.kind, Rig(glove, model=base.model(),
                                              calibration=glove.calibration),
                                sources.SIMULATED_RATE_HZ)
        return cls(config.hands, live.start())

    def follow(self, config: FeedConfig) -> None:
        super().follow(config)
        base = config.base
        self.live.glove.set_pose(base.gesture, base.blend, base.animate)


class GloveFeed(_LiveHandFeed):
    """A CyberGlove, with a wrist tracker or without."""

    kind = "GLOVE"

    @classmethod
    def open(cls, config: FeedConfig) -> "GloveFeed":
        from handsculpt.devices.cyberglove import CyberGlove

        base = config.base
        if not base.glove_url.strip():
            raise ValueError("Glove port: choose a serial port or type a URL")
        # A port name of another system (COM3 on Linux, /dev/ttyUSB0 on Windows) fails here, with
        # what the names look like on this one, instead of as a port that never opens.
        glove = CyberGlove(check_port(base.glove_url, what="Glove port"), int(base.glove_baud))
        tracker = sources.tracker_source(base)
        live = sources.LiveHand(cls.kind, Rig(glove, tracker, model=base.model(),
                                              calibration=base.calibration()), glove.rate)
        return cls(config.hands, live.start())


def _osc_hand(base: sources.SourceConfig):
    from handsculpt.devices.osc import OscHand

    # Messages that name no hand (senders older than two hands) are the scene's hand.
    osc = OscHand(base.osc_host, int(base.osc_port), hand=base.handedness)
    return sources.LiveHand("OSC", Rig(osc, model=base.model()), None).start()


def _camera_hand(base: sources.SourceConfig) -> sources.CameraHand:
    from handsculpt.devices.osc import OscHand

    if camera.TRACKER_PREFIX is None:
        missing = camera.missing_parts()
        if missing:
            raise ValueError("Camera: the camera part is not installed (missing "
                             f"{', '.join(missing)}); see docs/camera-blender.md")
    if base.camera.video and not os.path.isfile(base.camera.video):
        raise ValueError(f"Camera: no video file {base.camera.video}")
    # Port 0: a free loopback port, passed to the tracker with --osc.
    osc = OscHand("127.0.0.1", 0, name="camera", hand=base.handedness)
    return sources.CameraHand(osc, base.camera, base.model()).start()


class OscFeed(_LiveHandFeed):
    """An OSC listener: joints from another program (a Leap or VR bridge, a script)."""

    kind = "OSC"
    records_joints = True

    @classmethod
    def open(cls, config: FeedConfig) -> "OscFeed":
        return cls(config.hands, _osc_hand(config.base))


class CameraFeed(_LiveHandFeed):
    """The camera's hand tracker process, sending to a loopback OSC listener."""

    kind = "CAMERA"
    records_joints = True

    @classmethod
    def open(cls, config: FeedConfig) -> "CameraFeed":
        return cls(config.hands, _camera_hand(config.base))


class ArmatureFeed(Feed):
    """A hand rig in the scene, read on the main thread each tick (connected) or at each frame
    (the timeline)."""

    kind = "ARMATURE"
    overrides_session = True
    follows_timeline = True

    def __init__(self, hands: tuple[str, ...], read: Callable[[], np.ndarray]):
        super().__init__(hands, sources.DEFAULT_RATE_HZ)
        self.read = read

    @classmethod
    def open(cls, config: FeedConfig) -> "ArmatureFeed":
        config.read_armature()                # checks the armature now
        return cls(config.hands, config.read_armature)

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        return {self.hands[0]: self.read()}


# --- two hands -----------------------------------------------------------------------------

class _PairFeed(Feed):
    """Both hands from a started pair_sources.HandsSource."""

    def __init__(self, source: pair_sources.HandsSource):
        super().__init__(source.hands, source.rate_hz, source.live)
        self.source = source

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        return self.source.grids(drain=drain)

    def seen(self, hand: str) -> float | None:
        return self.source.seen(hand)

    def status(self) -> str | None:
        return self.source.status()

    def error(self) -> str | None:
        return self.source.error()

    def stop(self) -> None:
        self.source.stop()


class SimulatedPairFeed(_PairFeed):
    """The simulated pair, held at the Blend slider's point of its sequence or playing."""

    kind = "SIMULATED"

    @classmethod
    def open(cls, config: FeedConfig) -> "SimulatedPairFeed":
        feed = cls(pair_sources.SimulatedHands(config.hands).start())
        feed.follow(config)
        return feed

    def follow(self, config: FeedConfig) -> None:
        point = config.sequence_point
        self.source.sequence_time = None if point is None else point * self.source.pair.duration


class OscPairFeed(_PairFeed):
    """Both hands of one OSC listener (each message names its hand)."""

    kind = "OSC"
    records_joints = True
    records_two_hands = True

    @classmethod
    def open(cls, config: FeedConfig) -> "OscPairFeed":
        return cls(pair_sources.OscHands(config.hands, _osc_hand(config.base)))


class CameraPairFeed(OscPairFeed):
    """Both hands the camera's tracker sees, sent to its loopback OSC listener."""

    kind = "CAMERA"

    @classmethod
    def open(cls, config: FeedConfig) -> "CameraPairFeed":
        base = dataclasses.replace(config.base, camera=dataclasses.replace(
            config.base.camera, hand="both"))
        return cls(pair_sources.OscHands(config.hands, _camera_hand(base)))


class GlovePairFeed(_PairFeed):
    """Two CyberGloves sharing one wrist tracker, a station per hand."""

    kind = "GLOVE"

    @classmethod
    def open(cls, config: FeedConfig) -> "GlovePairFeed":
        return cls(pair_sources.glove_pair(config).start())


# --- the timeline: what the scene's settings show without a connection -------------------------

class HeldSimulatedFeed(Feed):
    """The simulated glove's grid at the panel's pose, computed at once (no glove running):
    what the Blend slider sculpts, connected or not."""

    kind = "SIMULATED"
    overrides_session = True

    def __init__(self, hands: tuple[str, ...], grid: np.ndarray):
        super().__init__(hands, None)
        self.grid = grid

    @classmethod
    def open(cls, config: FeedConfig) -> "HeldSimulatedFeed":
        base = config.base
        return cls(config.hands, sources.simulated_grid(base.gesture, base.blend, base.model(),
                                                        base.calibration()))

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        return {self.hands[0]: self.grid}


@functools.lru_cache(maxsize=1)
def simulated_pair():
    """The simulated pair's sequence (built once: it does not depend on the scene)."""
    from handsculpt.devices.simulated_pair import SimulatedPair

    return SimulatedPair.default()


class HeldSimulatedPairFeed(Feed):
    """The simulated pair held at the Blend slider's point of its sequence; a connected pair
    (SimulatedPairFeed) plays instead."""

    kind = "SIMULATED"

    def __init__(self, hands: tuple[str, ...], point: float):
        super().__init__(hands, None)
        self.point = point

    @classmethod
    def open(cls, config: FeedConfig) -> "HeldSimulatedPairFeed":
        return cls(config.hands, float(config.base.blend))

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        pair = simulated_pair()
        grids = pair.grids_at(self.point * pair.duration)
        return {hand: np.asarray(grids[hand], dtype=np.float64) for hand in self.hands
                if hand in grids}


class LogFeed(Feed):
    """A recorded log played by the timeline: `now` is the timeline's time, which the log's
    start and the settings' offset turn into log time. One hand: the scene hand's Replay; two:
    a HandsReplay (one two-hand log, or a log per hand)."""

    kind = "LOG"
    overrides_session = True
    follows_timeline = True

    def __init__(self, hands: tuple[str, ...], replay, offset_s: float, name: str = ""):
        super().__init__(hands, None)
        self.replay = replay
        self.offset_s = offset_s
        self.name = name

    @classmethod
    def open(cls, config: FeedConfig) -> "LogFeed":
        return cls(config.hands, config.open_log(), config.timeline_offset_s, config.log_name)

    def log_time(self, now: float) -> float:
        return self.replay.start + self.offset_s + float(now)

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        t = np.array([self.log_time(now)])
        if len(self.hands) == 1:
            return {self.hands[0]: self.replay.grids_at(t)[0]}
        grids = {hand: g[0] for hand, g in self.replay.grids_at(t).items()}
        if not any(hand in grids for hand in self.hands):
            raise ValueError(f"{self.name}: holds neither enabled hand")
        return {hand: np.asarray(grids[hand], dtype=np.float64) for hand in self.hands
                if hand in grids}


# The feed of each live source kind: one hand, and two.
HAND_FEEDS: dict[str, type[Feed]] = {
    feed.kind: feed for feed in (SimulatedFeed, GloveFeed, OscFeed, CameraFeed, ArmatureFeed)}
PAIR_FEEDS: dict[str, type[Feed]] = {
    feed.kind: feed for feed in (SimulatedPairFeed, GlovePairFeed, OscPairFeed, CameraPairFeed)}
# The feed of each kind the scene's settings show without a connection (the timeline, the
# panel's sliders): one hand, and two. A kind missing here shows only while connected.
TIMELINE_HAND_FEEDS: dict[str, type[Feed]] = {
    feed.kind: feed for feed in (HeldSimulatedFeed, LogFeed, ArmatureFeed)}
TIMELINE_PAIR_FEEDS: dict[str, type[Feed]] = {
    feed.kind: feed for feed in (HeldSimulatedPairFeed, LogFeed)}


def open_feed(config: FeedConfig, timeline: bool = False) -> Feed | None:
    """Builds and starts the feed of the config's kind and hands. Raises ValueError for settings
    that cannot work. timeline: the feed the scene's settings show without a connection
    (nothing started; `grids` takes the timeline's time), or None for a kind that shows only
    while connected."""
    feed = feed_class(config, timeline)
    return None if feed is None else feed.open(config)


def feed_class(config: FeedConfig, timeline: bool = False) -> type[Feed] | None:
    """The class open_feed would build for the config (None: none on the timeline); raises as
    open_feed does for a kind and hand count that has none."""
    kind = config.kind
    hand_feeds, pair_feeds = ((TIMELINE_HAND_FEEDS, TIMELINE_PAIR_FEEDS) if timeline
                              else (HAND_FEEDS, PAIR_FEEDS))
    if len(config.hands) > 1:
        feed = pair_feeds.get(kind)
        if feed is None and (kind in hand_feeds or not timeline):
            raise ValueError(f"{kind.lower()}: one hand only (turn the second hand off)")
    else:
        feed = hand_feeds.get(kind)
        if feed is None and not timeline:
            raise ValueError(f"source: {kind!r} is not a live device")
    return feed
