"""The two hand ids and the checks that read them: the one vocabulary of hands.

Devices, the core's two-hand binding, the logs and the Blender library all name hands; this
module sits below all of them and imports nothing of the package, so that none of them has to
reach up or across a floor for the word "left".
"""

from __future__ import annotations

from typing import Any

__all__ = ["HANDS", "check_hand", "check_hands", "hand_option"]

# The two hand ids, in the order they are listed wherever both are.
HANDS = ("left", "right")


def check_hand(hand: Any, what: str = "hand", *, optional: bool = False) -> str | None:
    """`hand` if it is one of HANDS (or None where `optional`); ValueError naming `what` else."""
    if (hand is None and optional) or hand in HANDS:
        return hand
    expected = " or ".join(repr(h) for h in HANDS) + (" or None" if optional else "")
    raise ValueError(f"{what}: expected {expected}, got {hand!r}")


def check_hands(hands: Any, what: str = "hands") -> tuple[str, ...]:
    """`hands` (an iterable of hand ids: a list, a dict's keys) as a tuple: one or both of HANDS,
    each once, put in HANDS order; ValueError naming `what` and what is wrong."""
    if isinstance(hands, str) or not hasattr(hands, "__iter__"):
        raise ValueError(f"{what}: expected a list of 'left' and/or 'right', got {hands!r:.60}")
    given = list(hands)
    unknown = [h for h in given if h not in HANDS]
    if unknown or not given or len(set(given)) != len(given):
        problem = (f"unknown hand {unknown[0]!r:.40}" if unknown else
                   "no hand" if not given else "a hand listed twice")
        raise ValueError(f"{what}: {problem}; expected 'left' and/or 'right', each once")
    return tuple(h for h in HANDS if h in given)


def hand_option(hand: Any, what: str = "hand") -> str | None:
    """A hand as an importer's option gives it: None (not said), or "left" or "right" in any case
    (a file or a command line may say "Left"); the lower-case id, or ValueError naming `what`."""
    if hand is None:
        return None
    name = str(hand).lower()
    if name not in HANDS:
        raise ValueError(f"{what}: expected 'left', 'right' or None, got {hand!r}")
    return name
