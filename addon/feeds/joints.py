"""Feeds of network sources that send hand joints and name each sample's hand: an OSC listener,
a Leap service's WebSocket, a VMC receiver (and, through OSC, the camera's tracker). One class
for one hand and one for both; a kind's module says only how its source is made (`source`) and
what the panel shows for it. No bpy.
"""

from __future__ import annotations

from handsculpt.devices.rig import Rig

from .base import FeedConfig, LiveHand, LiveHandFeed, PairFeed, SourceConfig

__all__ = ["JointsFeed", "JointsHand", "JointsPairFeed"]


class JointsHand(LiveHand):
    """A started joints source: the rig's `glove` is the source; its own report (the Leap's "no
    frames for 3 s", the VMC's missing bones: `status_line()`, where it has one) is the
    status."""

    def status(self) -> str | None:
        report = getattr(self.rig.glove, "status_line", None)
        return report() if callable(report) else None


class JointsFeed(LiveHandFeed):
    """One hand of a joints source; with `follows_own_hand` only the scene's hand's samples
    (a source that always names its hands: a Leap, VMC), else any sample (an OSC sender older
    than two hands names none)."""

    kind = ""
    records_joints = True
    records = True
    follows_own_hand = False

    @classmethod
    def source(cls, base: SourceConfig):
        """The source of the kind for the settings, not started."""
        raise NotImplementedError

    @classmethod
    def open(cls, config: FeedConfig) -> "JointsFeed":
        base = config.base
        rig = Rig(cls.source(base), model=base.model(),
                  hand=base.handedness if cls.follows_own_hand else None)
        return cls(config.hands, JointsHand(cls.kind, rig, None).start())

    def grids(self, now: float, drain: bool = True):
        source, hand = self.live.rig.glove, self.live.rig.hand
        if hand is None:
            return super().grids(now, drain)
        if drain:
            source.drain()                    # only the newest of the hand is needed live
        grid = source.latest_grid(hand)
        return {} if grid is None else {self.hands[0]: grid}


class JointsPairFeed(PairFeed):
    """Both hands of one joints source (each sample names its hand). `live`: the source's
    JointsHand, started; its recorder, statistics and errors are the connection's."""

    kind = ""
    records_joints = True
    records_two_hands = True
    one_hand = JointsFeed                     # the kind's one-hand class: makes the source

    def __init__(self, hands: tuple[str, ...], live: LiveHand):
        super().__init__(hands, live.nominal_rate_hz, live)

    @classmethod
    def open(cls, config: FeedConfig) -> "JointsPairFeed":
        rig = Rig(cls.one_hand.source(config.base))
        return cls(config.hands, JointsHand(cls.kind, rig, None).start())

    @property
    def source(self):
        return self.live.rig.glove

    def _read(self, drain: bool):
        if drain:
            self.source.drain()               # only the newest of each hand is needed live
        from handsculpt.joint_layouts import joints_to_grid

        out = {}
        for hand in self.hands:
            sample = self.source.latest(hand)
            if sample is not None:
                out[hand] = (joints_to_grid(sample.joints, sample.layout), sample.time)
        return out
