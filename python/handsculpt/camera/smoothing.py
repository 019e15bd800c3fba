"""The One Euro filter (Casiez, Roussel & Vogel, CHI 2012): a low-pass filter whose cutoff rises
with speed, so a still hand does not jitter and a moving hand does not lag.

Per value x (all coordinates at once, as arrays), with the time step dt between samples:

    dx  = (x - x_prev) / dt (x_prev the previous raw value), smoothed by a low-pass of cutoff d_cutoff (Hz)
    fc  = min_cutoff + beta * |dx|                       (Hz; beta in 1 / (units of x))
    out = out_prev + alpha(fc) * (x - out_prev),         alpha(fc) = 1 / (1 + 1 / (2 pi fc dt))

A first-order low-pass of cutoff fc lags a steady ramp by tau = 1 / (2 pi fc) seconds (for dt much
shorter than tau), so a ramp of speed v lags 1 / (2 pi (min_cutoff + beta v)): with the defaults
(1.5 Hz, beta 0.01 per mm/s) a hand still or drifting lags ~100 ms and one moving at 300 mm/s
~35 ms. Written here (about 40 lines) since the PyPI packages are scalar-only.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["OneEuroFilter"]


def _alpha(cutoff, dt: float):
    return 1.0 / (1.0 + 1.0 / (2.0 * math.pi * cutoff * dt))


class OneEuroFilter:
    """Filters arrays of any fixed shape, sample by sample: `filter(t, x)` -> smoothed x.

    min_cutoff (Hz): the cutoff at rest (lower: steadier, more lag); beta: how fast the cutoff
    rises with speed (per unit of x per second); d_cutoff (Hz): the cutoff of the speed estimate.
    A time that does not advance returns the last output; `reset()` forgets the past (after the
    hand was lost, so the filter does not slide from where it was).
    """

    def __init__(self, min_cutoff: float = 1.5, beta: float = 0.01, d_cutoff: float = 1.0):
        for name, value in (("min_cutoff", min_cutoff), ("d_cutoff", d_cutoff)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a frequency > 0 Hz, got {value}")
        if not (math.isfinite(beta) and beta >= 0):
            raise ValueError(f"beta: expected a number >= 0, got {beta}")
        self.min_cutoff, self.beta, self.d_cutoff = float(min_cutoff), float(beta), float(d_cutoff)
        self.reset()

    def reset(self) -> None:
        self._t = None
        self._x = None              # the last output
        self._raw = None            # the last input
        self._dx = None

    def filter(self, t: float, x) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if self._t is None:
            self._t, self._x, self._raw, self._dx = float(t), x.copy(), x.copy(), np.zeros_like(x)
            return x.copy()
        dt = float(t) - self._t
        if not dt > 0:
            return self._x.copy()
        dx = self._dx + _alpha(self.d_cutoff, dt) * ((x - self._raw) / dt - self._dx)
        cutoff = self.min_cutoff + self.beta * np.abs(dx)
        self._x = self._x + _alpha(cutoff, dt) * (x - self._x)
        self._t, self._raw, self._dx = float(t), x.copy(), dx
        return self._x.copy()
