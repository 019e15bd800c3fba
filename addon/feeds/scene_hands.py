"""The hand now: each enabled hand's (5, 5, 3) mm grid from the scene's feed, the anchor it is
shown under, and the scene's settings read once into a feeds.FeedConfig.

`current_grids` asks the scene's timeline feed (feeds.open_feed(config, timeline=True): the
simulated glove or pair at the panel's pose, the log at the scene frame, the armature's finger
chains) or, for a kind shown only while connected, the session's feed. One hand is a mapping with
one key. A hand not seen yet is left out of the returned mapping: holding it is the caller's job.
The logs are loaded and cached here (bpy.path resolves their paths).
"""

from __future__ import annotations

import os
import time

import bpy
import numpy as np

from handsculpt import blender as hsb

from .. import feeds
from ..hand_settings import enabled_hands, hand_model, hand_props, other_hand, scene_hand
from ..properties import SOURCES, mm_to_scene_units, preferences, resolve_port

# Loaded logs: a key naming the files and their modification times -> the replay.
_replays: dict[tuple, object] = {}


def source_label(kind: str) -> str:
    """The name the panel shows for a source kind ("SIMULATED" -> "Simulated")."""
    return next((item[1] for item in SOURCES if item[0] == kind), kind)


def ensure_anchor(scene):
    """The scene's anchor (the settings' pointer, else the default one, created if missing)."""
    settings = scene.handsculpt
    anchor = settings.anchor
    if anchor is None or anchor.name not in scene.objects:
        prefs = preferences()
        scale = None if prefs is None or prefs.units == "SCENE" else mm_to_scene_units(scene, prefs)
        anchor = hsb.ensure_anchor(scene, scale=scale)
        settings.anchor = anchor
    return anchor


# --- logs ----------------------------------------------------------------------------------

def _cached(key: tuple, make):
    cached = _replays.get(key)
    if cached is None:
        cached = make()
        _replays.clear()                      # one replay at a time is all the timeline plays
        _replays[key] = cached
    return cached


def _log_file(path: str) -> tuple[str, float]:
    full = bpy.path.abspath(path) if path else ""
    if not full:
        raise feeds.NothingToShow("no glove log chosen (Load Log)")
    return full, os.path.getmtime(full)


def _refuse_tracker_log(full: str, log) -> None:
    if log.kind == "tracker":
        raise ValueError(f"{os.path.basename(full)} is a tracker log: it holds wrist poses "
                         "and no hand to replay (import a glove, angles or joints log)")


def load_replay(path: str, required: bool = True, hand: str = "right"):
    """The Replay of a log file, cached until the file changes: a one-hand log as it is, a
    two-hand log's `hand`. Raises (ValueError, OSError) when required, else returns None for a
    missing or unreadable log."""
    from handsculpt.logs import HandsReplay, Replay

    try:
        full, mtime = _log_file(path)

        def make():
            try:
                replay = Replay(full)
            except ValueError as exc:         # a two-hand log (read_log asks for hand=)?
                try:
                    both = HandsReplay(full)
                except (OSError, ValueError):
                    raise exc from None
                if len(both.hands) < 2:
                    raise exc from None
                if hand not in both.hands:
                    raise ValueError(f"{os.path.basename(full)}: holds no {hand} hand "
                                     f"(it has {', '.join(both.hands)})") from None
                replay = both.replays[hand]
            _refuse_tracker_log(full, replay.log)
            return replay

        return _cached(("one", full, mtime, hand), make)
    except (OSError, ValueError):
        if required:
            raise
        return None


def log_hands(path: str) -> tuple[str, ...]:
    """The hands a log file holds (HANDS order), e.g. to turn both hands on for a two-hand log.
    Raises (ValueError, OSError) for a missing or unreadable log."""
    from handsculpt.logs import read_hands

    full, _ = _log_file(path)
    return tuple(read_hands(full))


def load_hands_replay(settings, required: bool = True):
    """The logs.HandsReplay of the scene's log (one- or two-hand) and, if the other hand names a
    log of its own, that one too: {scene's hand: scene's log, other hand: its log}."""
    from handsculpt.logs import HandsReplay

    own = scene_hand(settings)
    try:
        files = {own: _log_file(settings.log_path)}
        other_path = hand_props(settings, other_hand(own)).log_path
        if other_path:
            files[other_hand(own)] = _log_file(other_path)
        key = ("hands", *sorted((h, *f) for h, f in files.items()))

        def make():
            if len(files) == 1:
                replay = HandsReplay(files[own][0])
            else:
                replay = HandsReplay({hand: full for hand, (full, _) in files.items()})
            for hand, sub in replay.replays.items():
                _refuse_tracker_log(files.get(hand, files[own])[0], sub.log)
            return replay

        return _cached(key, make)
    except (OSError, ValueError):
        if required:
            raise
        return None


def palm_sign(scene, hand: str | None = None, config: feeds.FeedConfig | None = None) -> float:
    """Which side of `hand`'s surface is its palm: the hand model of the feed's samples where
    they carry one (a log's), else the hand model of that hand. config: the settings already
    read (feed_config)."""
    settings = scene.handsculpt
    hand = hand or scene_hand(settings)
    config = config or feed_config(scene)
    try:
        feed = feeds.feed_class(config, timeline=True)
        if feed is not None and feed.carries_hand_model:
            sign = feed.on_timeline(config).palm_sign(hand)
            if sign is not None:
                return sign
    except (OSError, ValueError):
        pass                                  # no log (yet): the hand model's
    return hand_model(settings, hand).palm_sign


# --- the grids -----------------------------------------------------------------------------

def armature_grid(scene, depsgraph=None):
    settings = scene.handsculpt
    arm = settings.armature
    if arm is None or arm.type != "ARMATURE":
        raise ValueError("Armature source: choose the hand rig's armature object")
    return hsb.armature_grid(arm, ensure_anchor(scene), depsgraph=depsgraph)


def _frame(scene, frame: float | None) -> float:
    return scene.frame_current + scene.frame_subframe if frame is None else frame


def timeline_time(scene, frame: float | None = None) -> float:
    """The timeline's time (seconds) at `frame` (default: the scene's frame and subframe): what
    a timeline feed's `grids` takes."""
    return hsb.log_time(scene, _frame(scene, frame))


# --- settings to library objects -------------------------------------------------------------

def source_config(settings) -> feeds.SourceConfig:
    return feeds.SourceConfig(
        kind=settings.source, handedness=settings.handedness, hand_size=settings.hand_size,
        calibration_path=bpy.path.abspath(settings.calibration_path),
        gesture=settings.gesture, blend=settings.blend, animate=settings.animate,
        glove_url=resolve_port(settings.glove_port, settings.glove_port_text),
        glove_baud=settings.glove_baud, tracker=settings.tracker,
        tracker_url=resolve_port(settings.tracker_port, settings.tracker_port_text),
        tracker_baud=settings.tracker_baud, osc_host=settings.osc_host,
        osc_port=settings.osc_port, leap_host=settings.leap_host, leap_port=settings.leap_port,
        vmc_host=settings.vmc_host, vmc_port=settings.vmc_port,
        camera=feeds.tracker_process.CameraConfig(
            device=settings.camera_device, mirror=settings.camera_mirror,
            hand=settings.handedness,
            video=bpy.path.abspath(settings.camera_video)
            if settings.camera_input == "VIDEO" else ""))


def feed_config(scene, depsgraph=None) -> feeds.FeedConfig:
    """The scene's settings as a feed needs them: read here once, on connect, on a change and
    at each frame. depsgraph: the evaluated rig to read (a render's frame)."""
    settings = scene.handsculpt
    hands = enabled_hands(settings)
    gloves = {}
    for hand in hands:
        props = hand_props(settings, hand)
        gloves[hand] = feeds.GloveChannel(
            url=resolve_port(props.glove_port, props.glove_port_text), baud=props.glove_baud,
            station=props.tracker_station)
    name = scene.name
    fps = scene.render.fps / scene.render.fps_base
    if len(hands) == 1:
        path, hand = settings.log_path, hands[0]

        def open_log():
            return load_replay(path, hand=hand)
    else:
        def open_log():
            return load_hands_replay(settings)
    return feeds.FeedConfig(
        base=source_config(settings), hands=hands, gloves=gloves,
        sequence_point=None if settings.animate else float(settings.blend),
        read_armature=lambda: armature_grid(bpy.data.scenes[name], depsgraph),
        open_log=open_log, log_name=os.path.basename(settings.log_path),
        timeline_offset_s=settings.log_offset_s - scene.frame_start / fps)


def current_grids(scene, session=None, frame: float | None = None, depsgraph=None,
                  config: feeds.FeedConfig | None = None) -> dict[str, np.ndarray]:
    """{hand: (5, 5, 3) mm grid} of the enabled hands seen now, in HANDS order (one hand: a
    mapping with one key): the scene's timeline feed at `frame`, else the connected `session`'s
    feed. config: the settings already read (feed_config). Raises ValueError where no hand is
    there yet."""
    config = config or feed_config(scene, depsgraph)
    hands = config.hands
    feed = feeds.open_feed(config, timeline=True)
    if feed is not None and (session is None or feed.overrides_session
                             or len(session.feed.hands) != len(hands)):
        grids = feed.grids(timeline_time(scene, frame), drain=False)
    elif session is not None:
        grids = session.feed.grids(time.monotonic(), drain=False)
        if not grids:
            live = session.feed.live
            name = source_label(config.kind) if live is None or len(hands) > 1 \
                else live.glove.name
            raise ValueError(f"{name}: no hand data received yet")
    else:
        raise ValueError(f"{source_label(config.kind)}: connect it first")
    if len(hands) == 1:
        return {hands[0]: next(iter(grids.values()))}
    return {hand: grids[hand] for hand in hands if hand in grids}


def forget() -> None:
    """Drops the loaded logs (a file load, unregister)."""
    _replays.clear()
