"""A VMC-protocol sender, live: OSC over UDP (port 39539) from a performer app (a VTuber tool,
webcam or Leap motion capture), its bones turned into each hand's joints by forward kinematics
(devices.vmc). One hand or both. No bpy.
"""

from __future__ import annotations

from .base import SourceConfig
from .joints import JointsFeed, JointsPairFeed

__all__ = ["VmcFeed", "VmcPairFeed"]


class VmcFeed(JointsFeed):
    """The scene's hand from the performer's bones."""

    kind = "VMC"
    panel_sections = ("vmc",)
    follows_own_hand = True

    @classmethod
    def source(cls, base: SourceConfig):
        from handsculpt.devices.vmc import VmcHand

        return VmcHand(base.vmc_host, int(base.vmc_port))


class VmcPairFeed(JointsPairFeed):
    """Both hands of the performer."""

    kind = "VMC"
    one_hand = VmcFeed
