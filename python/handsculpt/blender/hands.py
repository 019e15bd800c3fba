"""Two hands on one object: what each bound hand is given per frame, how their bindings blend,
and which of them the mapping view shows.

An object bound to both hands is deformed by handsculpt.two_hands.TwoHandBinding: each hand's
own deformation (its surface, its projection centre, its mode and d_c) as offsets, blended per
vertex by the weights hs.blend_weights derives from the two bindings and the rule. The weights
are never stored: they follow from the stored bindings and the rule whenever those are loaded.
The paper's second method ("earlier", §2) stays one-hand: an object bound by it takes no second
hand, and no object bound to two hands takes it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..hands import HANDS, check_hand
from ..two_hands import TwoHandBinding
from ._common import BindingMismatch, BindSettings
from .storage import stored_method


def per_hand(value, hands, name: str, obj) -> dict:
    """value for the bound `hands` (HANDS order): a Mapping {hand: value} gives each bound hand
    in it its value (keys among HANDS; a hand not bound is ignored: the caller may pass every
    hand it sees to every object); anything else is the value of the object's one bound hand
    (ValueError when it is bound to two)."""
    if isinstance(value, Mapping):
        for key in value:
            check_hand(key, f"{name} key")
        return {hand: value[hand] for hand in hands if hand in value}
    if len(hands) > 1:
        raise ValueError(f"{obj.name}: bound to both hands; pass {name} as a mapping "
                         f"{{hand: value}} of {', '.join(hands)}")
    return {next(iter(hands)): value}


def refuse_earlier(obj, hand: str, settings: BindSettings, bound: Mapping) -> None:
    """ValueError when binding `hand` with `settings` would give obj two hands and either
    binding is the earlier method's (it is one-hand)."""
    others = [h for h in bound if h != hand]
    if not others:
        return
    other = others[0]
    if settings.method == "earlier":
        raise ValueError(f"{obj.name}: the earlier method binds one hand only, and the object "
                         f"is bound to the {other} hand; unbind that hand first or bind with "
                         "the ray method")
    if stored_method(bound[other].data) == "earlier":
        raise ValueError(f"{obj.name}: its {other} hand is bound by the earlier method, which "
                         f"takes no second hand; re-bind it with the ray method to add the "
                         f"{hand} hand")


def pair_of(obj, bindings: Mapping, rule: str) -> TwoHandBinding:
    """The two-hand binding of obj's stored bindings {hand: Binding} and rule; BindingMismatch
    when the stored data cannot make one (an earlier-method binding, differing sizes)."""
    try:
        return TwoHandBinding(bindings, rule)
    except (TypeError, ValueError) as exc:
        raise BindingMismatch(f"{obj.name}: its two hands' bindings do not go together ({exc}); "
                              "re-bind the object to sculpt it again") from None


def dominant(pair: TwoHandBinding) -> np.ndarray:
    """Per vertex, the index into pair.hands of the hand with the larger blend weight (the
    first of them, in HANDS order, on a tie)."""
    weights = np.stack([pair.weights[hand] for hand in pair.hands])
    return np.argmax(weights, axis=0)


def hand_order(hands) -> tuple[str, ...]:
    """`hands` in HANDS order."""
    return tuple(h for h in HANDS if h in hands)
