"""Recording the live source into a glove log: the connected glove (and tracker) as a one-hand
log, or both hands of an OSC or camera source as one two-hand log (each sample its hand's)."""

from __future__ import annotations

import datetime
import os

import bpy
from handsculpt.hand import HandModel

from .feeds.scene_hands import source_label
from .feeds.simulated import SIMULATED_SENSORS
from .properties import preferences


def record_path(scene) -> str:
    settings = scene.handsculpt
    prefs = preferences()
    folder = settings.record_directory or (prefs.record_directory if prefs else "")
    if folder:
        folder = bpy.path.abspath(folder)
    elif bpy.data.filepath:
        folder = os.path.dirname(bpy.data.filepath)
    else:
        folder = bpy.app.tempdir or os.getcwd()
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return os.path.join(folder, f"handsculpt-{stamp}.hslog")


def start(scene, session_, path: str | None = None) -> str:
    """Records the connected session's glove (and tracker), or both hands of an OSC or camera
    source, into a new HSLOG file; returns its path."""
    from handsculpt.devices.base import JointsSample
    from handsculpt.logs import LogWriter, Recorder

    if session_ is None or session_.feed.live is None:
        raise ValueError("connect a glove, OSC, camera or simulated source to record")
    feed = session_.feed
    if session_.pair_hands and not feed.records_two_hands:
        raise ValueError(f"{source_label(session_.kind)}: recording two hands is not supported "
                         "yet: record with one hand on")
    if session_.recording:
        raise ValueError(f"already recording to {session_.record_path}")
    path = path or record_path(scene)
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    rig = feed.live.rig
    tracker = rig.tracker
    units = getattr(tracker, "units", "cm") if tracker is not None else "cm"
    options = dict(device=rig.glove.name, units=units, rate_hz=feed.rate_hz,
                   hand_model=rig.model.to_dict())
    if not session_.pair_hands:               # a one-hand log names its hand
        options["hand"] = rig.model.handedness
    else:                                     # one two-hand log, each sample as its hand's
        size = scene.handsculpt.hand_size
        options.pop("hand_model")
        options.update(hands=session_.pair_hands, hand_headers={
            hand: {"hand_model": HandModel(handedness=hand, size=size).to_dict()}
            for hand in session_.pair_hands})
    latest = rig.glove.latest()
    if isinstance(latest, JointsSample) or feed.records_joints:
        if latest is None:
            raise ValueError("no hand received yet: start the sender (or show the camera "
                             "your hand), then record")
        writer = LogWriter(path, kind="joints", layout=latest.layout, **options)
        tracker = getattr(rig.glove, "wrist", None)
    else:
        sensors = len(latest.raw) if latest is not None else SIMULATED_SENSORS
        calibration = rig.calibration.to_dict() if rig.calibration is not None and \
            rig.calibration.sensors == sensors else None
        writer = LogWriter(path, kind="glove", sensors=sensors, calibration=calibration, **options)
    recorder = Recorder(writer, rig.glove, tracker)
    rig.glove.drain()                         # start the log now, not at the buffer's oldest
    session_.writer, session_.recorder, session_.record_path = writer, recorder.start(), path
    return path


def stop(session_) -> str | None:
    """Stops the session's recorder, if any, and closes its log; returns the log's path."""
    recorder, writer, path = session_.recorder, session_.writer, session_.record_path
    session_.recorder = session_.writer = session_.record_path = None
    if recorder is None:
        return None
    try:
        recorder.stop()
    finally:
        writer.close()
    return path
