"""Feeds the timeline drives: a recorded log (the scene frame's time turned into log time) and
a hand rig in the scene (read on the main thread at each frame or tick). No bpy: the log and the
rig's reader come in the FeedConfig (scene_hands.feed_config).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .base import Feed, FeedConfig, clamp_rate

__all__ = ["ArmatureFeed", "LogFeed"]


class LogFeed(Feed):
    """A recorded log played by the timeline: `now` is the timeline's time, which the log's
    start and the settings' offset turn into log time. One hand: the scene hand's Replay; two:
    a HandsReplay (one two-hand log, or a log per hand)."""

    kind = "LOG"
    overrides_session = True
    follows_timeline = True
    carries_hand_model = True
    panel_sections = ("log",)
    hand_sections = ("log",)
    sculpts_on_settings = True

    def __init__(self, hands: tuple[str, ...], replay, offset_s: float, name: str = ""):
        super().__init__(hands, None)
        self.replay = replay
        self.offset_s = offset_s
        self.name = name

    @classmethod
    def open(cls, config: FeedConfig) -> "LogFeed":
        return cls(config.hands, config.open_log(), config.timeline_offset_s, config.log_name)

    @classmethod
    def idle_status(cls, config: FeedConfig, hand: str) -> str:
        if len(config.hands) == 1:
            return "on the timeline"
        try:
            replay = config.open_log()
        except (OSError, ValueError):
            return "no log loaded"
        return "on the timeline" if hand in replay.hands else "not in the log"

    def palm_sign(self, hand: str) -> float | None:
        if len(self.hands) == 1:
            return self.replay.hand()[0].palm_sign if hand == self.hands[0] else None
        return self.replay.hand_model(hand)[0].palm_sign if hand in self.replay.hands else None

    def log_time(self, now: float) -> float:
        return self.replay.start + self.offset_s + float(now)

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        t = np.array([self.log_time(now)])
        if len(self.hands) == 1:
            return {self.hands[0]: self.replay.grids_at(t)[0]}
        grids = {hand: g[0] for hand, g in self.replay.grids_at(t).items()}
        if not any(hand in grids for hand in self.hands):
            raise ValueError(f"{self.name}: holds neither enabled hand")
        return {hand: np.asarray(grids[hand], dtype=np.float64) for hand in self.hands
                if hand in grids}


class ArmatureFeed(Feed):
    """A hand rig in the scene, read on the main thread each tick (connected) or at each frame
    (the timeline)."""

    kind = "ARMATURE"
    overrides_session = True
    follows_timeline = True
    panel_sections = ("armature",)
    offers_two_hands = False

    def __init__(self, hands: tuple[str, ...], read: Callable[[], np.ndarray]):
        super().__init__(hands, clamp_rate(None))
        self.read = read

    @classmethod
    def open(cls, config: FeedConfig) -> "ArmatureFeed":
        config.read_armature()                # checks the armature now
        return cls(config.hands, config.read_armature)

    @classmethod
    def on_timeline(cls, config: FeedConfig) -> "ArmatureFeed":
        return cls(config.hands, config.read_armature)     # read once, by grids

    def grids(self, now: float, drain: bool = True) -> dict[str, np.ndarray]:
        return {self.hands[0]: self.read()}
