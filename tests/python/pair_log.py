"""The simulated pair's sequence as a two-hand glove log on disk, for the tests that replay it.

Here rather than on SimulatedPair: only tests write such a log, and a device module that wrote
logs would import handsculpt.logs, a floor above the devices."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from handsculpt.devices.simulated_pair import SimulatedPair
from handsculpt.logs import LogWriter


def write_pair_log(pair: SimulatedPair, path: str | os.PathLike, fps: float, *,
                   overwrite: bool = False) -> Path:
    """Writes one loop of the sequence (t = 0 .. duration, fps samples a second, the end
    included) as one two-hand glove log (HSLOG version 3): raw bytes and wrist poses in mm, the
    left and the right sample of each time on consecutive lines, each hand's hand model and
    calibration in its own header fields. Returns the path."""
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: expected a positive rate, got {fps}")
    times = np.arange(round(pair.duration * fps) + 1) / float(fps)
    samples = {hand: (pair.raw_at(hand, times), *pair.poses_at(hand, times))
               for hand in pair.hands}
    headers = {hand: {"hand_model": pair.models[hand].to_dict(),
                      "calibration": pair.calibrations[hand].to_dict()}
               for hand in pair.hands}
    with LogWriter(path, kind="glove", sensors=22, device="simulated CyberGlove pair",
                   units="mm", rate_hz=float(fps), clock="sequence", hands=pair.hands,
                   hand_headers=headers, overwrite=overwrite) as writer:
        for k, t in enumerate(times):
            for hand in pair.hands:
                raw, position, orientation = samples[hand]
                writer.write(float(t), raw[k], position[k], orientation[k], hand=hand)
    return Path(path)
