"""CyberGloves on serial ports, with a wrist tracker (FASTRAK, Flock of Birds) or without: one
glove, or two sharing one tracker with a station per hand (devices.rig.HandPair). No bpy.
"""

from __future__ import annotations

from typing import Any

from handsculpt.devices.ports import check_port
from handsculpt.devices.rig import HandPair, Rig
from handsculpt.hand import HandModel

from .base import FeedConfig, GloveChannel, LiveHand, LiveHandFeed, PairFeed, SourceConfig, \
    device_error

__all__ = ["GloveFeed", "GlovePairFeed", "tracker_source"]


def tracker_source(config: SourceConfig, stations: tuple[int, ...] | None = None) -> Any:
    """The wrist tracker the config names (not started), or None. stations: the receivers to
    read (two hands: one on each wrist); None: the tracker's default (station 1)."""
    if config.tracker == "NONE":
        return None
    if not config.tracker_url.strip():
        raise ValueError("Tracker port: choose a serial port or type a URL")
    url = check_port(config.tracker_url, what="Tracker port")
    if config.tracker == "FASTRAK":
        from handsculpt.devices.fastrak import Fastrak

        if stations:
            return Fastrak(url, int(config.tracker_baud), stations=tuple(sorted(set(stations))))
        return Fastrak(url, int(config.tracker_baud))
    if config.tracker == "FLOCK":
        from handsculpt.devices.flock import FlockOfBirds

        if stations and len(set(stations)) > 1:
            raise ValueError("Flock of Birds: one bird per serial connection; two hands need a "
                             "FASTRAK with a receiver on each wrist")

        return FlockOfBirds(url, int(config.tracker_baud))
    raise ValueError(f"tracker: {config.tracker!r} is not a known tracker")


class GloveFeed(LiveHandFeed):
    """A CyberGlove, with a wrist tracker or without."""

    kind = "GLOVE"
    panel_sections = ("glove",)
    hand_sections = ("gloves",)
    draws_hand_size = True
    records = True

    @classmethod
    def open(cls, config: FeedConfig) -> "GloveFeed":
        from handsculpt.devices.cyberglove import CyberGlove

        base = config.base
        if not base.glove_url.strip():
            raise ValueError("Glove port: choose a serial port or type a URL")
        # A port name of another system (COM3 on Linux, /dev/ttyUSB0 on Windows) fails here, with
        # what the names look like on this one, instead of as a port that never opens.
        glove = CyberGlove(check_port(base.glove_url, what="Glove port"), int(base.glove_baud))
        tracker = tracker_source(base)
        live = LiveHand(cls.kind, Rig(glove, tracker, model=base.model(),
                                      calibration=base.calibration()), glove.rate)
        return cls(config.hands, live.start())


class GlovePairFeed(PairFeed):
    """Two CyberGloves sharing one wrist tracker, a station per hand (`pair`: the HandPair)."""

    kind = "GLOVE"

    def __init__(self, hands: tuple[str, ...], pair: HandPair, rate_hz: float | None):
        super().__init__(hands, rate_hz)
        self.pair = pair

    @classmethod
    def open(cls, config: FeedConfig) -> "GlovePairFeed":
        from handsculpt.devices.cyberglove import CyberGlove

        base = config.base
        channels = {hand: config.gloves.get(hand) or GloveChannel() for hand in config.hands}
        tracker = tracker_source(base, tuple(c.station for c in channels.values()))
        rigs, rate = {}, None
        for hand in config.hands:
            channel = channels[hand]
            what = f"{hand.capitalize()} glove port"
            if not channel.url.strip():
                raise ValueError(f"{what}: choose a serial port or type a URL")
            glove = CyberGlove(check_port(channel.url, what=what), int(channel.baud))
            rate = rate or glove.rate
            rigs[hand] = Rig(glove, tracker, model=HandModel(handedness=hand,
                                                             size=base.hand_size),
                             calibration=base.calibration(),
                             station=int(channel.station) if tracker is not None else None)
        feed = cls(config.hands, HandPair(rigs), rate)
        feed.pair.start()
        return feed

    def stop(self) -> None:
        self.pair.stop()

    def _read(self, drain: bool):
        if drain:
            for source in self.pair.sources:
                source.drain()                # only the newest record of each is needed live
        return {hand: (frame.grid, frame.time) for hand, frame in self.pair.latest().items()}

    def status(self) -> str | None:
        """What looks wrong with the pair (a glove made for the other hand), or None."""
        return "; ".join(self.pair.problems()) or None

    def error(self) -> str | None:
        return device_error(device for rig in self.pair.rigs.values()
                            for device in (rig.glove, rig.tracker))
