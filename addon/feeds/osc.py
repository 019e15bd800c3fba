"""An OSC listener: hand joints from another program (a Leap or VR bridge, a script), one hand
or both (each message names its hand; OscHand.latest(hand)). No bpy.
"""

from __future__ import annotations

from handsculpt.devices.rig import Rig

from .base import FeedConfig, LiveHand, LiveHandFeed, PairFeed, SourceConfig

__all__ = ["OscFeed", "OscPairFeed", "osc_hand"]


def osc_hand(base: SourceConfig) -> LiveHand:
    """A started OSC listener on the config's host and port."""
    from handsculpt.devices.osc import OscHand

    # Messages that name no hand (senders older than two hands) are the scene's hand.
    osc = OscHand(base.osc_host, int(base.osc_port), hand=base.handedness)
    return LiveHand("OSC", Rig(osc, model=base.model()), None).start()


class OscFeed(LiveHandFeed):
    """An OSC listener: joints from another program (a Leap or VR bridge, a script)."""

    kind = "OSC"
    records_joints = True
    panel_sections = ("osc",)
    records = True

    @classmethod
    def open(cls, config: FeedConfig) -> "OscFeed":
        return cls(config.hands, osc_hand(config.base))


class OscPairFeed(PairFeed):
    """Both hands of one OSC listener (each message names its hand). `live`: the listener's
    LiveHand, started; its recorder, statistics and errors are the connection's."""

    kind = "OSC"
    records_joints = True
    records_two_hands = True

    def __init__(self, hands: tuple[str, ...], live: LiveHand):
        super().__init__(hands, live.nominal_rate_hz, live)

    @classmethod
    def open(cls, config: FeedConfig) -> "OscPairFeed":
        return cls(config.hands, osc_hand(config.base))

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
