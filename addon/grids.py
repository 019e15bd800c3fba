"""The hand now: each enabled hand's (5, 5, 3) mm grid from the scene's source, and the anchor
it is shown under.

One hand (the scene's): the simulated glove at the panel's pose, the log at the scene frame, the
armature's finger chains or the connected source's newest frame, exactly as before two hands. Two
hands: the simulated pair (held at the Blend slider's point of its sequence, or playing while
connected), a two-hand log or a left and a right log (logs.HandsReplay) at the scene frame, or the
connected source's newest grid of each hand (pair_sources). A hand not seen yet is left out of the
returned mapping: holding it is the caller's job.
"""

from __future__ import annotations

import os
import time

import bpy
import numpy as np

from handsculpt import blender as hsb

from . import sources
from .hand_settings import enabled_hands, hand_model, hand_props, other_hand, scene_hand
from .properties import SOURCES, mm_to_scene_units, preferences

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
        raise ValueError("no glove log chosen (Load Log)")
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


def log_offset(scene, replay) -> float:
    """The log time at scene frame 0, so that the scene's start frame plays the log's first
    sample plus the settings' offset."""
    fps = scene.render.fps / scene.render.fps_base
    return replay.start + scene.handsculpt.log_offset_s - scene.frame_start / fps


def palm_sign(scene, hand: str | None = None) -> float:
    """Which side of `hand`'s surface is its palm: the log's hand model when replaying, else the
    hand model of that hand."""
    settings = scene.handsculpt
    hand = hand or scene_hand(settings)
    if settings.source == "LOG":
        if len(enabled_hands(settings)) == 1:
            replay = load_replay(settings.log_path, required=False, hand=hand)
            if replay is not None:
                return replay.hand()[0].palm_sign
        else:
            replay = load_hands_replay(settings, required=False)
            if replay is not None and hand in replay.hands:
                return replay.hand_model(hand)[0].palm_sign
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


def current_grid(scene, session=None, frame: float | None = None, depsgraph=None) -> np.ndarray:
    """The (5, 5, 3) mm grid of the scene's hand now (one-hand mode). `session`: the connected
    live session of this scene, if any. Raises ValueError with a message for the user where
    there is none yet (a device not connected or silent)."""
    settings = scene.handsculpt
    kind = settings.source
    if kind == "SIMULATED":
        calibration = None
        if settings.calibration_path:
            from handsculpt.hand import Calibration

            calibration = Calibration.load(bpy.path.abspath(settings.calibration_path))
        return sources.simulated_grid(settings.gesture, settings.blend, hand_model(settings),
                                      calibration)
    if kind == "LOG":
        replay = load_replay(settings.log_path, hand=scene_hand(settings))
        return hsb.log_grid_at_frame(replay, scene, _frame(scene, frame),
                                     offset=log_offset(scene, replay))
    if kind == "ARMATURE":
        return armature_grid(scene, depsgraph)
    if session is not None:
        grids = session.feed.grids(time.monotonic(), drain=False)
        if grids:
            return next(iter(grids.values()))
        live = session.feed.live
        name = source_label(kind) if live is None else live.glove.name
        raise ValueError(f"{name}: no hand data received yet")
    raise ValueError(f"{source_label(kind)}: connect it first")


def simulated_pair():
    from handsculpt.devices.simulated_pair import SimulatedPair

    return _cached(("pair",), SimulatedPair.default)


def current_grids(scene, session=None, frame: float | None = None,
                  depsgraph=None) -> dict[str, np.ndarray]:
    """{hand: (5, 5, 3) mm grid} of the enabled hands seen now, in HANDS order. One enabled
    hand: {the scene's hand: current_grid(...)}. Raises ValueError where no hand is there yet."""
    settings = scene.handsculpt
    hands = enabled_hands(settings)
    if len(hands) == 1:
        return {hands[0]: current_grid(scene, session, frame, depsgraph)}
    kind = settings.source
    if kind == "SIMULATED" and (session is None or not session.pair_hands):
        pair = simulated_pair()
        grids = pair.grids_at(float(settings.blend) * pair.duration)
    elif kind == "LOG":
        replay = load_hands_replay(settings)
        t = hsb.log_time(scene, _frame(scene, frame), offset=log_offset(scene, replay))
        grids = {hand: g[0] for hand, g in replay.grids_at(np.array([t])).items()}
        if not any(hand in grids for hand in hands):
            raise ValueError(f"{os.path.basename(settings.log_path)}: holds neither enabled hand")
    elif kind == "ARMATURE":
        raise ValueError("Armature source: one hand only (turn the second hand off)")
    elif session is not None and session.pair_hands:
        grids = session.feed.grids(time.monotonic(), drain=False)
        if not grids:
            raise ValueError(f"{source_label(kind)}: no hand data received yet")
    else:
        raise ValueError(f"{source_label(kind)}: connect it first")
    return {hand: np.asarray(grids[hand], dtype=np.float64) for hand in hands if hand in grids}


def forget() -> None:
    """Drops the loaded logs (a file load, unregister)."""
    _replays.clear()
