"""Live hand sources for the add-on, built from plain settings: no bpy in here.

Each source runs its device on the library's reader threads; the add-on's timer asks for the newest
hand frame on the main thread and never blocks. The simulated glove is a `SimulatedGlove` whose
held pose follows the panel (a blend from a flat hand to a gesture), so it sends raw sensor bytes
through the same calibration and hand model as a real CyberGlove.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from handsculpt.devices.ports import check_port
from handsculpt.devices.rig import HandFrame, Rig
from handsculpt.devices.simulated import SimulatedGlove
from handsculpt.hand import Calibration, HandModel, gesture_angles

from . import camera

__all__ = [
    "CameraHand",
    "LiveHand",
    "PanelGlove",
    "SourceConfig",
    "blend_angles",
    "simulated_grid",
    "tracker_source",
]

# The simulated glove: a 22-sensor CyberGlove streaming at 100 Hz.
SIMULATED_SENSORS = 22
SIMULATED_RATE_HZ = 100.0
# Seconds per step of the simulated glove's looping sequence (flat, gesture, flat).
SEQUENCE_STEP_S = 1.0
# Timer rate for sources without a nominal rate (OSC senders, rigs in the scene).
DEFAULT_RATE_HZ = 60.0
# The timer runs at the source's rate, within these bounds: faster than 120 Hz outruns the
# viewport's redraw; slower than 10 Hz stops feeling live.
MIN_RATE_HZ, MAX_RATE_HZ = 10.0, 120.0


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


@dataclasses.dataclass
class SourceConfig:
    """What a live source needs, copied out of the scene's settings."""

    kind: str                           # "SIMULATED", "GLOVE", "OSC", "CAMERA"
    handedness: str = "right"
    hand_size: float = 1.0
    calibration_path: str = ""
    gesture: str = "flat"
    blend: float = 0.0
    animate: bool = False
    glove_url: str = ""
    glove_baud: int = 115200
    tracker: str = "NONE"               # "NONE", "FASTRAK", "FLOCK"
    tracker_url: str = ""
    tracker_baud: int = 115200
    osc_host: str = "127.0.0.1"
    osc_port: int = 9400
    camera: camera.CameraConfig = dataclasses.field(default_factory=camera.CameraConfig)

    def model(self) -> HandModel:
        return HandModel(handedness=self.handedness, size=self.hand_size)

    def calibration(self) -> Calibration | None:
        return Calibration.load(self.calibration_path) if self.calibration_path else None


class LiveHand:
    """A started device (glove, optional tracker) and what the live loop asks of it."""

    def __init__(self, kind: str, rig: Rig, nominal_rate_hz: float | None):
        self.kind = kind
        self.rig = rig
        rate = nominal_rate_hz or DEFAULT_RATE_HZ
        self.rate_hz = min(max(float(rate), MIN_RATE_HZ), MAX_RATE_HZ)

    @property
    def glove(self):
        return self.rig.glove

    @property
    def tracker(self):
        return self.rig.tracker

    def start(self) -> "LiveHand":
        self.rig.start()
        return self

    def stop(self) -> None:
        self.rig.stop()

    def poll(self, drain: bool = True) -> HandFrame | None:
        """The newest hand frame, or None before the first record; never blocks.

        drain: empty the buffers first (the samples in between are not needed live). A recorder
        drains them itself, so while recording the loop only peeks at the newest.
        """
        if drain:
            samples = self.rig.glove.drain()
            if self.rig.tracker is not None:
                self.rig.tracker.drain()
            if samples:
                return self.rig.frame(samples[-1], self.rig.latest_pose())
        return self.rig.latest()

    def stats(self):
        return self.rig.glove.stats

    def status(self) -> str | None:
        """What the source says about itself beyond the rate (the camera's figures), or None."""
        return None

    def error(self) -> str | None:
        """The last error either device reported, for the status line."""
        for device in (self.rig.glove, self.rig.tracker):
            if device is not None:
                stats = device.stats
                if not stats.connected and stats.last_error:
                    return f"{device.name}: {stats.last_error}"
        return None


class CameraHand(LiveHand):
    """The camera source: a tracker process sending to this OscHand on a free loopback port.

    Frames with no hand send no joints, so the mesh holds its last shape; the tracker's status
    messages (OscHand.camera_status) say "no hand". A tracker that died makes poll() return None
    and error() say why (its exit code and the last line it wrote)."""

    # Seconds without a status message after which the status line says the tracker is silent
    # (it sends one a second).
    STATUS_STALE_S = 3.0

    def __init__(self, osc, config: camera.CameraConfig, model: HandModel | None = None):
        # The hand model: the hand the user shows (the panel's Hand), for recordings' headers.
        super().__init__("CAMERA", Rig(osc, model=model), None)
        self.config = config
        self.process: camera.TrackerProcess | None = None

    def start(self) -> "CameraHand":
        super().start()
        osc = self.rig.glove
        try:
            if not osc.wait_listening(2.0):
                raise OSError(f"camera: no loopback port to listen on "
                              f"({osc.stats.last_error or 'timed out'})")
            self.process = camera.TrackerProcess(
                camera.tracker_argv(self.config, osc.port)).start()
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        try:
            if self.process is not None:
                self.process.stop()
        finally:
            super().stop()

    def poll(self, drain: bool = True) -> HandFrame | None:
        if self.process is not None and self.process.error() is not None:
            return None
        return super().poll(drain)

    def error(self) -> str | None:
        if self.process is not None:
            died = self.process.error()
            if died is not None:
                return died
        return super().error()

    def status(self) -> str | None:
        report = self.rig.glove.camera_status
        if report is None:
            return "camera: starting"
        age = time.monotonic() - report.time
        if age > self.STATUS_STALE_S:
            return f"camera: no status for {age:.0f} s"
        return report.summary()


def tracker_source(config: SourceConfig, stations: tuple[int, ...] | None = None) -> Any:
    """The wrist tracker the config names (not started), or None. stations: the receivers to
    read (two hands: one on each wrist); None: the tracker's default (station 1)."""
    if config.tracker == "NONE":
        return None
    if not config.tracker_url.strip():
        raise ValueError("Tracker port: choose a serial port or type a URL")
    url = check_port(config.tracker_url, what="Tracker port")
    if config.tracker == "FASTRAK":
        from handsculpt.devices.fastrak import Fastrak

        if stations:
            return Fastrak(url, int(config.tracker_baud), stations=tuple(sorted(set(stations))))
        return Fastrak(url, int(config.tracker_baud))
    if config.tracker == "FLOCK":
        from handsculpt.devices.flock import FlockOfBirds

        if stations and len(set(stations)) > 1:
            raise ValueError("Flock of Birds: one bird per serial connection; two hands need a "
                             "FASTRAK with a receiver on each wrist")

        return FlockOfBirds(url, int(config.tracker_baud))
    raise ValueError(f"tracker: {config.tracker!r} is not a known tracker")
