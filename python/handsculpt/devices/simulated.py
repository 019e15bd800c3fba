"""A simulated glove: named gestures and timed sequences, as raw sensor bytes, with no hardware.

It is the default source wherever no glove is configured. Deterministic: the record at time t
(seconds since start) depends on t only, so tests and demos repeat exactly.

    glove = SimulatedGlove(sequence=[("flat", 1.0), ("grasp", 2.0), ("flat", 1.0)], loop=True)
    with glove:
        sample = glove.latest()         # a GloveSample, like a real CyberGlove's
"""

from __future__ import annotations

import time
from typing import Iterable, Sequence

import numpy as np

from ..hand import SENSORS_18, Calibration, gesture_angles
from ..hands import check_hand
from .base import GloveSample, LiveSource

__all__ = ["SimulatedGlove", "blend_sequence"]

# The glove's status byte: bit7 always set, bit0 glove plugged in.
_STATUS_PLUGGED = 0x81


def _smooth(x: np.ndarray) -> np.ndarray:
    return x * x * (3.0 - 2.0 * x)


def smooth_steps(values, seconds, t, loop: bool = False) -> np.ndarray:
    """values (k, ...) at times t (scalar or array, seconds): step i moves from step i - 1's value
    to its own over seconds[i] by a smoothstep (zero velocity at both ends, so the curve is C1);
    the first step holds its value. loop: t modulo the total, else clamped to the span. The
    callers check that every step has a positive, finite number of seconds."""
    values = np.asarray(values, np.float64)
    seconds = np.asarray(seconds, np.float64)
    t = np.asarray(t, np.float64)
    total = seconds.sum()
    t = np.mod(t, total) if loop else np.clip(t, 0.0, total)
    ends = np.cumsum(seconds)
    k = np.minimum(np.searchsorted(ends, t, side="right"), len(seconds) - 1)
    frac = _smooth(np.clip((t - (ends[k] - seconds[k])) / seconds[k], 0.0, 1.0))
    frac = frac.reshape(frac.shape + (1,) * (values.ndim - 1))
    previous = values[np.maximum(k - 1, 0)]
    return previous + frac * (values[k] - previous)


def blend_sequence(sequence: Sequence[tuple[str, float]], t, loop: bool = False) -> np.ndarray:
    """22 joint angles at times t (scalar or array, seconds) of a sequence of (gesture, seconds):
    each entry blends smoothly from the previous gesture to its own over its duration (the first
    entry holds its gesture)."""
    if not sequence:
        raise ValueError("sequence: expected at least one (gesture, seconds) entry")
    poses = np.stack([gesture_angles(name) for name, _ in sequence])
    durations = np.array([float(d) for _, d in sequence])
    if not (np.isfinite(durations).all() and (durations > 0).all()):
        raise ValueError("sequence: every duration must be a positive number of seconds")
    return smooth_steps(poses, durations, t, loop)


class SimulatedGlove(LiveSource):
    """A glove that plays gestures: same samples as a CyberGlove (raw bytes, status, ticks).

    hand: "left"/"right", the hand the glove says it fits (each GloveSample's `hand`, as a
    CyberGlove's ?R answer); None, the default, says nothing.
    """

    def __init__(self, gesture: str = "flat", *, sequence: Sequence[tuple[str, float]] | None = None,
                 loop: bool = True, sensors: int = 22, rate_hz: float = 100.0,
                 calibration: Calibration | None = None, buffer_size: int = 256,
                 hand: str | None = None):
        super().__init__(buffer_size=buffer_size, name="simulated-glove")
        self.hand = check_hand(hand, optional=True)
        if sensors not in (18, 22):
            raise ValueError(f"sensors: expected 18 or 22, got {sensors}")
        if not (np.isfinite(rate_hz) and 0 < rate_hz <= 1000):
            raise ValueError(f"rate_hz: expected a rate in (0, 1000], got {rate_hz}")
        self.sensors = sensors
        self.rate_hz = float(rate_hz)
        self.loop = loop
        self.sequence = list(sequence) if sequence else [(gesture, 1.0)]
        blend_sequence(self.sequence, 0.0)  # validates names and durations now
        self.calibration = calibration or Calibration.default(sensors)
        if self.calibration.sensors != sensors:
            raise ValueError(f"calibration: has {self.calibration.sensors} sensors, the glove "
                             f"{sensors}")
        self._t0 = 0.0
        self._next = 0

    def set_gesture(self, gesture: str, seconds: float = 0.0) -> None:
        """Switch to a gesture now (held), blending over `seconds` from the current pose."""
        gesture_angles(gesture)  # validates the name
        now = self.elapsed()
        current = self.angles_at(now)
        self._hold = (now, current, gesture, max(float(seconds), 1e-9))

    def elapsed(self) -> float:
        return time.monotonic() - self._t0 if self._t0 else 0.0

    def angles_at(self, t) -> np.ndarray:
        """22 joint angles (degrees) at t seconds after start."""
        hold = getattr(self, "_hold", None)
        if hold is not None:
            start, origin, gesture, seconds = hold
            frac = _smooth(np.clip((np.asarray(t, np.float64) - start) / seconds, 0.0, 1.0))
            return origin + frac[..., None] * (gesture_angles(gesture) - origin)
        return blend_sequence(self.sequence, t, self.loop)

    def raw_at(self, t) -> np.ndarray:
        """The raw bytes the glove sends at t seconds after start, (..., sensors) uint8."""
        angles = self.angles_at(t)
        if self.sensors == 18:
            angles = angles[..., list(SENSORS_18)]
        return self.calibration.raw(angles)

    # --- LiveSource ---------------------------------------------------------------------------

    def _open(self) -> None:
        if not self._t0:
            self._t0 = time.monotonic()

    def _read(self) -> Iterable[GloveSample]:
        period = 1.0 / self.rate_hz
        due = self._t0 + self._next * period
        wait = due - time.monotonic()
        if wait > 0:
            self._stop.wait(min(wait, 0.1))
            if time.monotonic() < due:
                return []
        t = self._next * period
        self._next += 1
        ticks = int(round(t / 8.68048e-6)) & 0xFFFFFFFF
        return [GloveSample(time=time.monotonic(), raw=self.raw_at(t), status=_STATUS_PLUGGED,
                            ticks=ticks, hand=self.hand)]
