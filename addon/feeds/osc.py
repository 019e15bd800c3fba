"""An OSC listener: hand joints from another program (a Leap or VR bridge, a script), one hand
or both (each message names its hand; OscHand.latest(hand)). No bpy.
"""

from __future__ import annotations

from .base import FeedConfig, SourceConfig
from .joints import JointsFeed, JointsPairFeed

__all__ = ["OscFeed", "OscPairFeed"]


class OscFeed(JointsFeed):
    """An OSC listener: joints from another program (a Leap or VR bridge, a script). Messages
    that name no hand (senders older than two hands) are the scene's hand; one hand takes any
    sample, as it did before there were two."""

    kind = "OSC"
    panel_sections = ("osc",)

    @classmethod
    def source(cls, base: SourceConfig):
        from handsculpt.devices.osc import OscHand

        return OscHand(base.osc_host, int(base.osc_port), hand=base.handedness)


class OscPairFeed(JointsPairFeed):
    """Both hands of one OSC listener (each message names its hand)."""

    kind = "OSC"
    one_hand = OscFeed

    def _read(self, drain: bool):
        process = getattr(self.live, "process", None)
        if process is not None and process.error() is not None:
            if drain:
                self.source.drain()
            return {}                         # the camera's tracker died (error() says why)
        return super()._read(drain)
