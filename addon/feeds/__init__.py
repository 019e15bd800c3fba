"""Hand feeds: what the live loop and the timeline ask of a source of hands, one class per
source kind, and `open_feed`, the one place that turns a source kind into a feed. No bpy in the
package's modules but scene_hands.py (which reads a scene's settings into a FeedConfig and asks
its feed for the hands now; import it as `feeds.scene_hands`).

A feed gives `{hand: (5, 5, 3) mm grid}` of the hands it has seen (`grids`); one hand is the case
of a mapping with one key. One module per job: base.py (the settings, the Feed interface, the
rate's bounds), simulated.py, glove.py, joints.py (the sources that send joints: osc.py,
leap.py, vmc.py), camera.py (with tracker_process.py, the camera's tracker process) and
timeline.py (log replay, the armature). Adding a source kind is one Feed
class and an entry in these tables, plus its menu entry in properties.SOURCES.
"""

from __future__ import annotations

from . import base, camera, glove, joints, leap, osc, simulated, timeline, tracker_process, vmc
from .base import DEFAULT_RATE_HZ, Feed, FeedConfig, GloveChannel, LiveHand, NothingToShow, \
    SourceConfig
from .camera import CameraFeed, CameraPairFeed
from .glove import GloveFeed, GlovePairFeed
from .joints import JointsFeed, JointsPairFeed
from .leap import LeapFeed, LeapPairFeed
from .osc import OscFeed, OscPairFeed
from .simulated import HeldSimulatedFeed, HeldSimulatedPairFeed, SimulatedFeed, \
    SimulatedPairFeed, simulated_grid
from .timeline import ArmatureFeed, LogFeed
from .vmc import VmcFeed, VmcPairFeed

__all__ = ["ArmatureFeed", "CameraFeed", "CameraPairFeed", "DEFAULT_RATE_HZ", "Feed", "FeedConfig",
           "GloveChannel", "GloveFeed", "GlovePairFeed", "HAND_FEEDS", "HeldSimulatedFeed",
           "HeldSimulatedPairFeed", "JointsFeed", "JointsPairFeed", "LeapFeed", "LeapPairFeed",
           "LiveHand", "LogFeed", "NothingToShow", "OscFeed", "OscPairFeed", "PAIR_FEEDS",
           "SimulatedFeed", "SimulatedPairFeed", "SourceConfig", "TIMELINE_HAND_FEEDS",
           "TIMELINE_PAIR_FEEDS", "VmcFeed", "VmcPairFeed", "base", "camera", "connects",
           "feed_class", "glove", "joints", "kind_feed", "leap", "open_feed", "osc", "simulated",
           "simulated_grid", "timeline", "tracker_process", "vmc"]


# The feed of each live source kind: one hand, and two.
HAND_FEEDS: dict[str, type[Feed]] = {
    feed.kind: feed for feed in (SimulatedFeed, GloveFeed, OscFeed, LeapFeed, VmcFeed, CameraFeed,
                                 ArmatureFeed)}
PAIR_FEEDS: dict[str, type[Feed]] = {
    feed.kind: feed for feed in (SimulatedPairFeed, GlovePairFeed, OscPairFeed, LeapPairFeed,
                                 VmcPairFeed, CameraPairFeed)}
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
    if feed is None:
        return None
    return feed.on_timeline(config) if timeline else feed.open(config)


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


def kind_feed(kind: str) -> type[Feed]:
    """The class that speaks for `kind` in the panel and the status (Feed.panel_sections, ...):
    its one-hand connected feed, else its one-hand timeline feed; the plain Feed, which draws
    and connects nothing, for a kind no class has."""
    return HAND_FEEDS.get(kind) or TIMELINE_HAND_FEEDS.get(kind) or Feed


def connects(kind: str) -> bool:
    """Whether `kind` streams by itself and needs Connect (else the timeline drives it)."""
    return kind in HAND_FEEDS
