"""A Leap Motion or Ultraleap controller, live: the tracking service's WebSocket (protocol 6,
ws://HOST:6437/v6.json; the Orion service, or the UltraleapTrackingWebSocket bridge for Gemini),
one hand or both. No bpy.
"""

from __future__ import annotations

from .base import SourceConfig
from .joints import JointsFeed, JointsPairFeed

__all__ = ["LeapFeed", "LeapPairFeed"]


class LeapFeed(JointsFeed):
    """The scene's hand as the Leap service tracks it (its `type`, checked against its palm)."""

    kind = "LEAP"
    panel_sections = ("leap",)
    follows_own_hand = True

    @classmethod
    def source(cls, base: SourceConfig):
        from handsculpt.devices.leap_ws import LeapSource

        return LeapSource(base.leap_host, int(base.leap_port))


class LeapPairFeed(JointsPairFeed):
    """Both hands the Leap service tracks."""

    kind = "LEAP"
    one_hand = LeapFeed
