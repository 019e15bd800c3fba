"""A rig: a glove and, optionally, a wrist tracker, combined into timestamped hand grids; and a
pair of rigs, one per hand, run as one (`HandPair`).

Two hands from serial devices are two gloves and one tracker with a station per wrist (a FASTRAK
has up to four): two Rigs share the tracker, each reading its own station. A network source that
sends both hands (an `OscHand`) is shared the same way, each Rig taking its own hand. A shared
source must be started and stopped once, not once per Rig (stopping it for one Rig would stop it
for the other): `HandPair` starts and stops every distinct source exactly once.
"""

from __future__ import annotations

import dataclasses
from typing import Mapping

import numpy as np

from ..hand import Calibration, HandModel
from ..hands import HANDS, check_hand
from .base import GloveSample, JointsSample, LiveSource, TrackerSample

__all__ = ["HandFrame", "HandPair", "Rig"]


@dataclasses.dataclass(frozen=True)
class HandFrame:
    """One hand pose: the 5x5 grid in millimetres (world frame when a tracker is present)."""

    time: float
    grid: np.ndarray                      # (5, 5, 3) float64
    glove: GloveSample | JointsSample     # the hand record the grid came from
    tracker: TrackerSample | None = None
    hand: str | None = None               # the rig's hand, else the record's, else None


def _gives_hands(source) -> bool:
    """Whether a source sends several hands and can be asked for one (`latest(hand=...)`), as
    an OscHand does (such sources list the hands they heard from in `hands_seen`)."""
    return hasattr(source, "hands_seen")


class Rig:
    """Combines the latest glove record with the latest wrist pose, never blocking.

        with Rig(CyberGlove(port), Fastrak(port2)) as rig:
            frame = rig.latest()          # HandFrame or None before the first glove record

    The hand source may also send joints (an `OscHand`): those are mapped onto the grid as they
    are, already in the tracker's world, and need no calibration or wrist pose.

    station: the tracker station of this hand's wrist (a FASTRAK's 1..4; for a one-station
        tracker such as a FlockOfBirds, its own `station` or None). None: the newest record of
        any station, as with one hand.
    hand: "left" or "right": the hand this rig is. The default model is then that hand's (a left
        glove needs the left hand model), and from a source that sends both hands (an OscHand)
        only this hand's samples are taken. None: as before there were two hands (the model's
        handedness, right unless a model says otherwise; any sample of the source).
    """

    def __init__(self, glove: LiveSource, tracker: LiveSource | None = None, *,
                 model: HandModel | None = None, calibration: Calibration | None = None,
                 station: int | None = None, hand: str | None = None):
        check_hand(hand, optional=True)
        if model is not None and hand is not None and model.handedness != hand:
            raise ValueError(f"model: a {model.handedness} hand model for the {hand} hand")
        self.glove = glove
        self.tracker = tracker
        self._model_given = model is not None
        self.model = model or HandModel(handedness=hand or "right")
        self.calibration = calibration
        self.station = None if station is None else int(station)
        self.hand = hand
        if self.station is not None and tracker is not None:
            stations = getattr(tracker, "stations", None)
            own = getattr(tracker, "station", None)
            if stations is not None and self.station not in stations:
                raise ValueError(f"station: {self.station} is not one of the tracker's stations "
                                 f"{tuple(stations)}")
            if stations is None and isinstance(own, int) and own != self.station:
                raise ValueError(f"station: {self.station}, but the tracker reports station "
                                 f"{own} only")

    def _assign(self, hand: str) -> None:
        """Makes this the rig of `hand` (HandPair does this for the rigs it is given): a rig
        without a hand takes it, and its default model becomes that hand's."""
        if self.hand is not None and self.hand != hand:
            raise ValueError(f"rigs[{hand!r}]: the rig is the {self.hand} hand's")
        if self._model_given and self.model.handedness != hand:
            raise ValueError(f"rigs[{hand!r}]: its model is a {self.model.handedness} hand model")
        if not self._model_given:
            self.model = HandModel(handedness=hand)
        self.hand = hand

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

    def latest_record(self) -> GloveSample | JointsSample | None:
        """The newest record of this rig's hand (of any hand when the rig has none, or when the
        source sends only one)."""
        if self.hand is not None and _gives_hands(self.glove):
            return self.glove.latest(hand=self.hand)
        return self.glove.latest()

    def frame(self, glove: GloveSample | JointsSample,
              pose: TrackerSample | None = None) -> HandFrame:
        """The hand frame of one glove record (or joints sample) and one wrist pose."""
        hand = self.hand or glove.hand
        if isinstance(glove, JointsSample):
            from ..joint_layouts import joints_to_grid

            return HandFrame(time=glove.time, grid=joints_to_grid(glove.joints, glove.layout),
                             glove=glove, tracker=None, hand=hand)
        calibration = self._calibration_for(len(glove.raw))
        angles = calibration.angles(glove.raw)
        if pose is None:
            grid = self.model.grid(angles)
        else:
            grid = self.model.grid(angles, pose.position, pose.orientation, units=pose.units)
        return HandFrame(time=glove.time, grid=grid, glove=glove, tracker=pose, hand=hand)

    def latest(self) -> HandFrame | None:
        glove = self.latest_record()
        if glove is None:
            return None
        return self.frame(glove, self.latest_pose())


class HandPair:
    """One Rig per hand, run as one: `HandPair({"left": rig_l, "right": rig_r})`.

        tracker = Fastrak(port3, stations=(1, 2))
        with HandPair({"left": Rig(CyberGlove(port1), tracker, station=1),
                       "right": Rig(CyberGlove(port2), tracker, station=2)}) as pair:
            frames = pair.latest()        # {hand: HandFrame}, hands not yet seen left out

    Each rig becomes its key's hand (`Rig(..., hand=)`; a rig without a hand takes it, and with
    it that hand's default model). start() and stop() start and stop every distinct glove and
    tracker once, however many rigs share it. Rigs may share a tracker only on distinct
    stations, and a glove only if it sends both hands (an OscHand). ValueError otherwise, and
    for keys other than "left" and "right".
    """

    def __init__(self, rigs: Mapping[str, Rig]):
        if not rigs:
            raise ValueError("rigs: expected a Rig for 'left', 'right' or both")
        for hand in rigs:
            check_hand(hand, "rigs key")
        self.rigs = {hand: rigs[hand] for hand in HANDS if hand in rigs}
        for hand, rig in self.rigs.items():
            rig._assign(hand)
        pairs = list(self.rigs.values())
        if len(pairs) == 2:
            first, second = pairs
            if first.glove is second.glove and not _gives_hands(first.glove):
                raise ValueError(f"rigs: both hands read one glove ({first.glove.name}), which "
                                 "sends one hand")
            if (first.tracker is not None and first.tracker is second.tracker
                    and (first.station is None or first.station == second.station)):
                raise ValueError(f"rigs: both hands read one tracker ({first.tracker.name}) "
                                 f"without a station each (station={first.station!r} and "
                                 f"{second.station!r})")
        self._sources: list[LiveSource] = []
        for rig in pairs:
            for source in (rig.glove, rig.tracker):
                if source is not None and all(source is not s for s in self._sources):
                    self._sources.append(source)

    @property
    def hands(self) -> tuple[str, ...]:
        """The hands of the pair, HANDS order."""
        return tuple(self.rigs)

    @property
    def sources(self) -> tuple[LiveSource, ...]:
        """Every distinct glove and tracker, each once, in the order they are started."""
        return tuple(self._sources)

    def start(self) -> "HandPair":
        for source in self._sources:
            source.start()
        return self

    def stop(self) -> None:
        for source in self._sources:
            source.stop()

    def __enter__(self) -> "HandPair":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def latest(self) -> dict[str, HandFrame]:
        """{hand: its newest HandFrame}, HANDS order; a hand with no record yet is left out."""
        frames = {}
        for hand, rig in self.rigs.items():
            frame = rig.latest()
            if frame is not None:
                frames[hand] = frame
        return frames

    def problems(self) -> list[str]:
        """What looks wrong now, one line each, for a status display: a glove that says it is
        made for the other hand (its ?R answer; the ports are likely swapped)."""
        found = []
        for hand, rig in self.rigs.items():
            record = rig.latest_record()
            if isinstance(record, GloveSample) and record.hand not in (None, hand):
                found.append(f"{hand} hand: {rig.glove.name} is a {record.hand} glove")
        return found
