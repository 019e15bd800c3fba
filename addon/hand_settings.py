"""Which hands a scene uses and where each hand's settings are: the scene's or the other's.

The scene's hand is its Hand setting (`handedness`) and it is always on: its projection centre
(d_c, mode), clutch, glove port and log are today's scene-level settings, so a one-hand scene and a
file saved before two hands existed behave exactly as before. The other hand has its own group
(`settings.left` or `settings.right`, a `HandSculptHand`) and is used once its `enabled` flag is
set (both groups' flags are kept equal, so changing the Hand setting keeps two hands on).
`hand_props` returns whichever object holds a hand's settings; both carry the same property names
(center_distance_mm, mode, engaged, glove_port, glove_port_text, glove_baud, tracker_station,
log_path), so callers and the panel read and write them alike.

Hand ids are "left" and "right", listed in that order wherever both are (two_hands.HANDS).
"""

from __future__ import annotations

import handsculpt.blender as hsb
from handsculpt.hand import HandModel
from handsculpt.two_hands import HANDS


def other_hand(hand: str) -> str:
    """The hand that is not `hand` ("left" <-> "right")."""
    if hand not in HANDS:
        raise ValueError(f"hand: expected one of {HANDS}, got {hand!r}")
    return HANDS[1 - HANDS.index(hand)]


def scene_hand(settings) -> str:
    """The scene's own hand: its Hand setting."""
    return settings.handedness


def hand_props(settings, hand: str):
    """The object holding `hand`'s settings: the scene's settings for the scene's hand, else
    that hand's group (`settings.left` / `settings.right`)."""
    if hand == scene_hand(settings):
        return settings
    other_hand(hand)                          # a clear error for anything but left/right
    return getattr(settings, hand)


def enabled_hands(settings) -> tuple[str, ...]:
    """The hands in use, in HANDS order: the scene's hand, and the other one if enabled."""
    own = scene_hand(settings)
    other = hand_props(settings, other_hand(own))
    return tuple(h for h in HANDS if h == own or (h != own and other.enabled))


def two_hands(settings) -> bool:
    """Both hands are in use."""
    return len(enabled_hands(settings)) == 2


def engaged_hands(settings) -> tuple[str, ...]:
    """The enabled hands whose clutch is engaged (they move what is bound to them)."""
    return tuple(h for h in enabled_hands(settings) if hand_props(settings, h).engaged)


def bind_settings(settings, hand: str | None = None) -> "hsb.BindSettings":
    """The library's bind settings for `hand` (default: the scene's hand): the surface settings
    are the scene's, the projection centre's (d_c, mode) the hand's own."""
    props = hand_props(settings, hand or scene_hand(settings))
    return hsb.BindSettings(
        border_mm=settings.border_mm, ramp=settings.ramp, refine=settings.refine,
        parameterization=settings.parameterization, mode=props.mode,
        center_distance_mm=props.center_distance_mm, strength=settings.strength,
        method=settings.method, alpha=settings.alpha)


def hand_model(settings, hand: str | None = None) -> HandModel:
    """The hand model of `hand` (default: the scene's hand) at the scene's hand size."""
    return HandModel(handedness=hand or scene_hand(settings), size=settings.hand_size)
