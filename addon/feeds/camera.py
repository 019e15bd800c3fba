"""The camera source: the hand tracker process (tracker_process.py) sending one hand or both to
a loopback OSC listener. No bpy.
"""

from __future__ import annotations

import dataclasses
import os
import time

from handsculpt.devices.rig import HandFrame, Rig
from handsculpt.hand import HandModel

from . import tracker_process
from .base import FeedConfig, LiveHand, LiveHandFeed, SourceConfig
from .osc import OscPairFeed

__all__ = ["CameraFeed", "CameraHand", "CameraPairFeed", "camera_hand"]


class CameraHand(LiveHand):
    """The camera source: a tracker process sending to this OscHand on a free loopback port.

    Frames with no hand send no joints, so the mesh holds its last shape; the tracker's status
    messages (OscHand.camera_status) say "no hand". A tracker that died makes poll() return None
    and error() say why (its exit code and the last line it wrote)."""

    # Seconds without a status message after which the status line says the tracker is silent
    # (it sends one a second).
    STATUS_STALE_S = 3.0

    def __init__(self, osc, config: tracker_process.CameraConfig,
                 model: HandModel | None = None):
        # The hand model: the hand the user shows (the panel's Hand), for recordings' headers.
        super().__init__("CAMERA", Rig(osc, model=model), None)
        self.config = config
        self.process: tracker_process.TrackerProcess | None = None

    def start(self) -> "CameraHand":
        super().start()
        osc = self.rig.glove
        try:
            if not osc.wait_listening(2.0):
                raise OSError(f"camera: no loopback port to listen on "
                              f"({osc.stats.last_error or 'timed out'})")
            self.process = tracker_process.TrackerProcess(
                tracker_process.tracker_argv(self.config, osc.port)).start()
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


def camera_hand(base: SourceConfig) -> CameraHand:
    """The started tracker and its listener. Raises ValueError where the camera part is not
    installed or the video file is missing."""
    from handsculpt.devices.osc import OscHand

    if tracker_process.TRACKER_PREFIX is None:
        missing = tracker_process.missing_parts()
        if missing:
            raise ValueError("Camera: the camera part is not installed (missing "
                             f"{', '.join(missing)}); see docs/camera-blender.md")
    if base.camera.video and not os.path.isfile(base.camera.video):
        raise ValueError(f"Camera: no video file {base.camera.video}")
    # Port 0: a free loopback port, passed to the tracker with --osc.
    osc = OscHand("127.0.0.1", 0, name="camera", hand=base.handedness)
    return CameraHand(osc, base.camera, base.model()).start()


class CameraFeed(LiveHandFeed):
    """The camera's hand tracker process, sending to a loopback OSC listener."""

    kind = "CAMERA"
    records_joints = True
    panel_sections = ("camera",)
    records = True

    @classmethod
    def open(cls, config: FeedConfig) -> "CameraFeed":
        return cls(config.hands, camera_hand(config.base))


class CameraPairFeed(OscPairFeed):
    """Both hands the camera's tracker sees, sent to its loopback OSC listener."""

    kind = "CAMERA"

    @classmethod
    def open(cls, config: FeedConfig) -> "CameraPairFeed":
        base = dataclasses.replace(config.base, camera=dataclasses.replace(
            config.base.camera, hand="both"))
        return cls(config.hands, camera_hand(base))
