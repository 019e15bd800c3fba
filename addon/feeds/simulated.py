"""The simulated sources: one glove whose pose the panel sets, and the simulated pair. No bpy.

The simulated glove is a `SimulatedGlove` whose held pose follows the panel (a blend from a flat
hand to a gesture), so it sends raw sensor bytes through the same calibration and hand model as
a real CyberGlove. Connected, it runs on the library's reader thread (SimulatedFeed); on the
timeline its grid is computed at once (HeldSimulatedFeed). The pair (handsculpt.devices.
simulated_pair: the left hand holds a cup, the right pushes towards it and back) plays on the
clock while connected, or holds at the Blend slider's point of its sequence.
"""

from __future__ import annotations

import functools
import time

import numpy as np

from handsculpt.devices.rig import Rig
from handsculpt.devices.simulated import SimulatedGlove
from handsculpt.hand import Calibration, HandModel, gesture_angles

from .base import Feed, FeedConfig, LiveHand, LiveHandFeed, PairFeed

__all__ = ["HeldSimulatedFeed", "HeldSimulatedPairFeed", "PanelGlove", "SimulatedFeed",
           "SimulatedPairFeed", "blend_angles", "simulated_grid", "simulated_pair"]

# The simulated glove: a 22-sensor CyberGlove streaming at 100 Hz.
SIMULATED_SENSORS = 22
SIMULATED_RATE_HZ = 100.0
# Seconds per step of the simulated glove's looping sequence (flat, gesture, flat).
SEQUENCE_STEP_S = 1.0


def blend_angles(gesture: str, blend: float) -> np.ndarray:
    """22 joint angles from a flat hand (blend 0) to `gesture` (blend 1)."""
    flat = gesture_angles("flat")
    return flat + float(blend) * (gesture_angles(gesture) - flat)


def simulated_grid(gesture: str, blend: float, model: HandModel | None = None,
                   calibration: Calibration | None = None) -> np.ndarray:
    """The (5, 5, 3) mm grid the simulated glove sends for this pose: through its raw bytes, the
    calibration and the hand model, exactly as a `Rig` computes it from the glove's records."""
    model = model or HandModel()
    calibration = calibration or Calibration.default(SIMULATED_SENSORS)
    raw = calibration.raw(blend_angles(gesture, blend))
    return model.grid(calibration.angles(raw))


class PanelGlove(SimulatedGlove):
    """A simulated glove whose pose the panel sets: held (gesture and blend) or looping."""

    def __init__(self, gesture: str = "flat", blend: float = 0.0, animate: bool = False, *,
                 calibration: Calibration | None = None):
        super().__init__(sequence=[("flat", SEQUENCE_STEP_S)], loop=True,
                         sensors=SIMULATED_SENSORS, rate_hz=SIMULATED_RATE_HZ,
                         calibration=calibration)
        self._pose: np.ndarray | None = None
        self.set_pose(gesture, blend, animate)

    def set_pose(self, gesture: str, blend: float, animate: bool) -> None:
        """Called on the main thread; the reader thread sees the new pose at its next record
        (one reference assignment each, which is atomic in CPython)."""
        if animate:
            self.sequence = [("flat", SEQUENCE_STEP_S), (gesture, SEQUENCE_STEP_S),
                             ("flat", SEQUENCE_STEP_S)]
            self._pose = None
        else:
            self._pose = blend_angles(gesture, blend)

    def angles_at(self, t) -> np.ndarray:
        pose = self._pose
        if pose is None:
            return super().angles_at(t)
        shape = np.shape(t)
        return np.broadcast_to(pose, shape + pose.shape).copy()


class SimulatedFeed(LiveHandFeed):
    """The simulated glove at the panel's pose (held, or looping with Animate)."""

    kind = "SIMULATED"
    panel_sections = ("pose",)
    draws_hand_size = True
    records = True
    sculpts_on_settings = True

    @classmethod
    def open(cls, config: FeedConfig) -> "SimulatedFeed":
        base = config.base
        glove = PanelGlove(base.gesture, base.blend, base.animate,
                           calibration=base.calibration())
        live = LiveHand(cls.kind, Rig(glove, model=base.model(), calibration=glove.calibration),
                        SIMULATED_RATE_HZ)
        return cls(config.hands, live.start())

    def follow(self, config: FeedConfig) -> None:
        super().follow(config)
        base = config.base
        self.live.glove.set_pose(base.gesture, base.blend, base.animate)


class HeldSimulatedFeed(Feed):
    """The simulated glove's grid at the panel's pose, computed at once (no glove running):
    what the Blend slider sculpts, connected or not."""

    kind = "SIMULATED"
    overrides_session = True

    def __init__(self, hands: tuple[str, ...], grid: np.ndarray):
        super().__init__(hands, None)
        self.grid = grid

    @classmethod
    def open(cls, config: FeedConfig) -> "HeldSimulatedFeed":
        base = config.base
        return cls(config.hands, simulated_grid(base.gesture, base.blend, base.model(),
                                                base.calibration()))

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        return {self.hands[0]: self.grid}


@functools.lru_cache(maxsize=1)
def simulated_pair():
    """The simulated pair's sequence (built once: it does not depend on the scene)."""
    from handsculpt.devices.simulated_pair import SimulatedPair

    return SimulatedPair.default()


def _pair_grids(hands: tuple[str, ...], t: float) -> dict[str, np.ndarray]:
    grids = simulated_pair().grids_at(t)
    return {hand: np.asarray(grids[hand], dtype=np.float64) for hand in hands if hand in grids}


class SimulatedPairFeed(PairFeed):
    """The simulated pair, held at the Blend slider's point of its sequence or playing on the
    clock (looping)."""

    kind = "SIMULATED"

    def __init__(self, hands: tuple[str, ...], sequence_time: float | None = None):
        super().__init__(hands, SIMULATED_RATE_HZ)
        self.pair = simulated_pair()
        self.sequence_time = sequence_time
        self._start = time.monotonic()

    @classmethod
    def open(cls, config: FeedConfig) -> "SimulatedPairFeed":
        feed = cls(config.hands)
        feed.follow(config)
        return feed

    def follow(self, config: FeedConfig) -> None:
        point = config.sequence_point
        self.sequence_time = None if point is None else point * self.pair.duration

    def time_now(self) -> float:
        if self.sequence_time is not None:
            return float(self.sequence_time)
        return (time.monotonic() - self._start) % self.pair.duration

    def _read(self, drain: bool):
        now = time.monotonic()
        return {hand: (grid, now) for hand, grid in _pair_grids(self.hands,
                                                                self.time_now()).items()}


class HeldSimulatedPairFeed(Feed):
    """The simulated pair held at the Blend slider's point of its sequence (no clock running);
    a connected pair (SimulatedPairFeed) answers instead."""

    kind = "SIMULATED"

    def __init__(self, hands: tuple[str, ...], point: float):
        super().__init__(hands, None)
        self.point = point

    @classmethod
    def open(cls, config: FeedConfig) -> "HeldSimulatedPairFeed":
        return cls(config.hands, float(config.base.blend))

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        return _pair_grids(self.hands, self.point * simulated_pair().duration)
