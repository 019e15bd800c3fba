"""Live hand sources: gloves, trackers, network joints, and a simulated glove.

Every source is a `LiveSource`: a reader thread fills a bounded buffer; `latest()` never blocks.
"""

from .. import rotations
from .base import GloveSample, JointsSample, LiveSource, SourceStats, TrackerSample
from .cyberglove import CyberGlove, CyberGloveError, list_ports
from .fastrak import Fastrak
from .flock import FlockOfBirds
from .osc import OscHand, OscSender, joints_to_grid
from .rig import HandFrame, HandPair, Rig
from .simulated import SimulatedGlove

__all__ = [
    "CyberGlove",
    "CyberGloveError",
    "Fastrak",
    "FlockOfBirds",
    "GloveSample",
    "HandFrame",
    "HandPair",
    "JointsSample",
    "LiveSource",
    "OscHand",
    "OscSender",
    "Rig",
    "SimulatedGlove",
    "SourceStats",
    "TrackerSample",
    "joints_to_grid",
    "list_ports",
    "rotations",
]
