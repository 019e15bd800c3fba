"""Live hand sources: gloves, trackers, network joints, and a simulated glove.

Every source is a `LiveSource`: a reader thread fills a bounded buffer; `latest()` never blocks.
"""

from .base import GloveSample, JointsSample, LiveSource, SourceStats, TrackerSample

__all__ = ["GloveSample", "JointsSample", "LiveSource", "SourceStats", "TrackerSample"]
