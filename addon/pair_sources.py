"""Live sources that give both hands, for the add-on's two-hand mode: no bpy in here.

One connection, both hands: the simulated pair (handsculpt.devices.simulated_pair), an OSC
listener or the camera's tracker (each message names its hand; OscHand.latest_grid(hand=...)),
or two CyberGloves sharing one wrist tracker with a station per hand (devices.rig.HandPair). The
live loop asks `grids()` each tick for the newest grid of every hand seen so far; a hand left out
has not been seen yet (the caller holds it). `seen(hand)` says when a hand last sent something
(time.monotonic() seconds), for the panel's "last sample" line.

Each one-hand piece (the OscHand's LiveHand with its recorder support, the camera's tracker
process) is reused from sources.py; only what two hands add is here.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from . import sources

__all__ = ["GloveChannel", "HandsSource", "OscHands", "RigHands", "SimulatedHands", "glove_pair"]


@dataclasses.dataclass
class GloveChannel:
    """One hand's CyberGlove: its port, speed and the tracker station on its wrist."""

    url: str = ""
    baud: int = 115200
    station: int = 1


class HandsSource:
    """What the live loop asks of a two-hand source (subclasses fill in `_read`)."""

    kind = ""

    def __init__(self, hands: tuple[str, ...], rate_hz: float | None,
                 live: sources.LiveHand | None = None):
        self.hands = tuple(hands)
        rate = rate_hz or sources.DEFAULT_RATE_HZ
        self.rate_hz = min(max(float(rate), sources.MIN_RATE_HZ), sources.MAX_RATE_HZ)
        # The one-hand LiveHand underneath where there is one (OSC, camera): its recorder,
        # statistics and errors are the connection's.
        self.live = live
        self._seen: dict[str, float] = {}

    def start(self) -> "HandsSource":
        if self.live is not None:
            self.live.start()
        return self

    def stop(self) -> None:
        if self.live is not None:
            self.live.stop()

    def _read(self, drain: bool) -> dict[str, tuple[np.ndarray, float]]:
        """{hand: (grid, its sample's time.monotonic() time)} for the hands seen so far."""
        raise NotImplementedError

    def grids(self, drain: bool = True) -> dict[str, np.ndarray]:
        """The newest (5, 5, 3) mm grid of each hand seen, in HANDS order; never blocks.

        drain: discard the buffered samples in between (a recorder drains them itself)."""
        now = time.monotonic()
        read = self._read(drain)
        out = {}
        for hand in self.hands:
            if hand in read:
                grid, when = read[hand]
                self._seen[hand] = min(float(when), now)
                out[hand] = grid
        return out

    def seen(self, hand: str) -> float | None:
        """When `hand` last sent a new sample (time.monotonic()), or None if never."""
        return self._seen.get(hand)

    def status(self) -> str | None:
        return None if self.live is None else self.live.status()

    def error(self) -> str | None:
        return None if self.live is None else self.live.error()


class SimulatedHands(HandsSource):
    """The simulated pair: the left hand holds a cup, the right pushes towards it and back.

    Played on the clock (looping) or held at `sequence_time` seconds into the sequence."""

    kind = "SIMULATED"

    def __init__(self, hands: tuple[str, ...], sequence_time: float | None = None):
        from handsculpt.devices.simulated_pair import SimulatedPair

        super().__init__(hands, sources.SIMULATED_RATE_HZ)
        self.pair = SimulatedPair.default()
        self.sequence_time = sequence_time
        self._start = time.monotonic()

    def time_now(self) -> float:
        if self.sequence_time is not None:
            return float(self.sequence_time)
        return (time.monotonic() - self._start) % self.pair.duration

    def _read(self, drain: bool):
        now = time.monotonic()
        grids = self.pair.grids_at(self.time_now())
        return {hand: (np.asarray(grids[hand], dtype=np.float64), now) for hand in grids}


class OscHands(HandsSource):
    """An OSC listener (or the camera's, which the tracker sends to) giving each hand by id."""

    def __init__(self, hands: tuple[str, ...], live: sources.LiveHand):
        super().__init__(hands, live.rate_hz, live)
        self.kind = live.kind

    @property
    def osc(self):
        return self.live.rig.glove

    def _read(self, drain: bool):
        if drain:
            self.osc.drain()                  # only the newest of each hand is needed live
        process = getattr(self.live, "process", None)
        if process is not None and process.error() is not None:
            return {}                         # the camera's tracker died (error() says why)
        from handsculpt.joint_layouts import joints_to_grid

        out = {}
        for hand in self.hands:
            sample = self.osc.latest(hand)    # as latest_grid(hand), with its arrival time
            if sample is not None:
                out[hand] = (joints_to_grid(sample.joints, sample.layout), sample.time)
        return out


class RigHands(HandsSource):
    """Two gloves with a tracker station each (devices.rig.HandPair)."""

    kind = "GLOVE"

    def __init__(self, hands: tuple[str, ...], pair, rate_hz: float | None):
        super().__init__(hands, rate_hz)
        self.pair = pair

    def start(self) -> "RigHands":
        self.pair.start()
        return self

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
        for rig in self.pair.rigs.values():
            for device in (rig.glove, rig.tracker):
                if device is not None and not device.stats.connected and device.stats.last_error:
                    return f"{device.name}: {device.stats.last_error}"
        return None


def glove_pair(config) -> RigHands:
    """Two CyberGloves (not started) sharing the config's tracker (feeds.FeedConfig: base,
    hands, gloves)."""
    from handsculpt.devices.cyberglove import CyberGlove
    from handsculpt.devices.ports import check_port
    from handsculpt.devices.rig import HandPair, Rig
    from handsculpt.hand import HandModel

    base = config.base
    channels = {hand: config.gloves.get(hand) or GloveChannel() for hand in config.hands}
    tracker = sources.tracker_source(base, tuple(c.station for c in channels.values()))
    rigs, rate = {}, None
    for hand in config.hands:
        channel = channels[hand]
        if not channel.url.strip():
            raise ValueError(f"{hand.capitalize()} glove port: choose a serial port or type a URL")
        glove = CyberGlove(check_port(channel.url, what=f"{hand.capitalize()} glove port"),
                           int(channel.baud))
        rate = rate or glove.rate
        rigs[hand] = Rig(glove, tracker, model=HandModel(handedness=hand, size=base.hand_size),
                         calibration=base.calibration(),
                         station=int(channel.station) if tracker is not None else None)
    return RigHands(config.hands, HandPair(rigs), rate)
