"""A rig: a glove and, optionally, a wrist tracker, combined into timestamped hand grids."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..hand import Calibration, HandModel
from .base import GloveSample, JointsSample, LiveSource, TrackerSample

__all__ = ["HandFrame", "Rig"]


@dataclasses.dataclass(frozen=True)
class HandFrame:
    """One hand pose: the 5x5 grid in millimetres (world frame when a tracker is present)."""

    time: float
    grid: np.ndarray                      # (5, 5, 3) float64
    glove: GloveSample | JointsSample     # the hand record the grid came from
    tracker: TrackerSample | None = None


class Rig:
    """Combines the latest glove record with the latest wrist pose, never blocking.

        with Rig(CyberGlove(port), Fastrak(port2)) as rig:
            frame = rig.latest()          # HandFrame or None before the first glove record

    The hand source may also send joints (an `OscHand`): those are mapped onto the grid as they
    are, already in the tracker's world, and need no calibration or wrist pose.
    """

    def __init__(self, glove: LiveSource, tracker: LiveSource | None = None, *,
                 model: HandModel | None = None, calibration: Calibration | None = None,
                 station: int | None = None):
        self.glove = glove
        self.tracker = tracker
        self.model = model or HandModel()
        self.calibration = calibration
        self.station = station

    def start(self) -> "Rig":
        self.glove.start()
        if self.tracker is not None:
            self.tracker.start()
        return self

    def stop(self) -> None:
        self.glove.stop()
        if self.tracker is not None:
            self.tracker.stop()

    def __enter__(self) -> "Rig":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _calibration_for(self, sensors: int) -> Calibration:
        if self.calibration is None or self.calibration.sensors != sensors:
            if self.calibration is not None:
                raise ValueError(f"calibration: has {self.calibration.sensors} sensors, the glove "
                                 f"sends {sensors}")
            self.calibration = Calibration.default(sensors)
        return self.calibration

    def latest_pose(self) -> TrackerSample | None:
        if self.tracker is None:
            return None
        if self.station is not None:
            try:
                return self.tracker.latest(station=self.station)
            except TypeError:  # a tracker with one station
                pass
        return self.tracker.latest()

    def frame(self, glove: GloveSample | JointsSample,
              pose: TrackerSample | None = None) -> HandFrame:
        """The hand frame of one glove record (or joints sample) and one wrist pose."""
        if isinstance(glove, JointsSample):
            from ..joint_layouts import joints_to_grid

            return HandFrame(time=glove.time, grid=joints_to_grid(glove.joints, glove.layout),
                             glove=glove, tracker=None)
        calibration = self._calibration_for(len(glove.raw))
        angles = calibration.angles(glove.raw)
        if pose is None:
            grid = self.model.grid(angles)
        else:
            grid = self.model.grid(angles, pose.position, pose.orientation, units=pose.units)
        return HandFrame(time=glove.time, grid=grid, glove=glove, tracker=pose)

    def latest(self) -> HandFrame | None:
        glove = self.glove.latest()
        if glove is None:
            return None
        return self.frame(glove, self.latest_pose())
