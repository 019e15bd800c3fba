"""Two hands on one mesh: a binding per hand, and the rule that combines their displacements.

Each hand is bound on its own (`handsculpt.bind`: its own surface, projection centre, mode and
d_c) and deforms the mesh on its own, giving per vertex the offset o_h = w_h (V'_h - V), zero
where the hand does not map the vertex. The mesh moves by

    V' = V + gamma_left o_left + gamma_right o_right,

with blend weights gamma_h fixed at bind time (`handsculpt.blend_weights`) from each binding's
border weight w_h and its distance d_h along the hand's ray:

- "distance" (the default): gamma_h = (w_h / |d_h|) / sum over the hands that map the vertex.
  A vertex takes more of the displacement of the palm it lies nearer: between two parallel
  palms the two displacements are interpolated linearly from one palm to the other, so pressed
  between them the object is squeezed evenly; carried by two hands moving alike it moves once.
  (w_h / d_h^2 squeezes the middle twice as hard as the gap closes, and folds more faces: see
  docs/two-hands.md.)
- "border": gamma_h = w_h / sum: an average where both hands map fully (a squeeze cancels out).
- "sum": gamma_h = 1 where hand h maps: the offsets add up (carried by both, it moves twice).

Under every rule a vertex that one hand alone maps gets gamma 1 for it, so it follows that hand
exactly as a one-hand binding does; the rest pose is exact because both offsets vanish there; and
the weights change continuously across the mesh where a hand's border weight fades to 0. The
per-frame cost is each hand's deformation plus one pass over the offsets (`combine_offsets`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ._core import Binding, HandSurface, Projection, blend_weights, combine_offsets, deform
from .hands import HANDS, check_hands

__all__ = ["HANDS", "RULES", "TwoHandBinding"]

RULES = ("distance", "border", "sum")


class TwoHandBinding:
    """One mesh bound to one hand or two.

        both = TwoHandBinding({"left": hs.bind(v, s_left, p_left),
                               "right": hs.bind(v, s_right, p_right)})
        out = both.deform(v, {"left": s_left, "right": s_right},
                          {"left": p_left, "right": p_right})

    With one hand, deform is exactly `handsculpt.deform`. The scratch buffer for the second
    hand's offsets is kept between calls, so a frame allocates nothing but `out` (none with out=).
    """

    def __init__(self, bindings: Mapping[str, Binding], rule: str = "distance"):
        if not bindings:
            raise ValueError("bindings: expected a binding for 'left', 'right' or both, got none")
        self.hands = check_hands(bindings, "bindings")
        if rule not in RULES:
            raise ValueError(f"rule: expected one of {', '.join(RULES)}, got {rule!r}")
        self.bindings = {h: bindings[h] for h in self.hands}
        for h in self.hands:
            if not isinstance(self.bindings[h], Binding):
                raise TypeError(f"bindings[{h!r}]: expected a handsculpt.Binding, got "
                                f"{type(self.bindings[h]).__name__} (two hands use the ray "
                                "method only)")
        self.rule = rule
        if len(self.hands) == 2:
            left, right = (self.bindings[h] for h in HANDS)
            if len(left) != len(right):
                raise ValueError(f"bindings: 'left' has {len(left)} vertices, 'right' "
                                 f"{len(right)} (bind both hands to the same mesh)")
            self._gamma = blend_weights(left, right, rule)
        else:
            self._gamma = np.ones((1, len(self.bindings[self.hands[0]])), np.float32)
        self.weights = {h: self._gamma[k] for k, h in enumerate(self.hands)}
        self._scratch: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.bindings[self.hands[0]])

    def __repr__(self) -> str:
        return f"<TwoHandBinding hands={'+'.join(self.hands)} rule={self.rule} vertices={len(self)}>"

    def _inputs(self, surfaces: Mapping[str, HandSurface],
                projections: Mapping[str, Projection]) -> list[tuple[HandSurface, Projection]]:
        for what, given in (("surfaces", surfaces), ("projections", projections)):
            missing = [h for h in self.hands if h not in given]
            if missing:
                raise ValueError(f"{what}: no entry for the bound hand {missing[0]!r} (a hand "
                                 "not seen this frame holds: pass its last surface)")
        return [(surfaces[h], projections[h]) for h in self.hands]

    def deform(self, vertices, surfaces: Mapping[str, HandSurface],
               projections: Mapping[str, Projection], *, out: np.ndarray | None = None,
               offsets: bool = False) -> np.ndarray:
        """Deformed (n, 3) float32 positions of the rest `vertices` (offsets=True: their
        displacements), every bound hand at its surface in `surfaces` seen through its
        projection in `projections`."""
        inputs = self._inputs(surfaces, projections)
        if len(inputs) == 1:
            (surface, projection), = inputs
            return deform(self.bindings[self.hands[0]], vertices, surface, projection,
                          out=out, offsets=offsets)
        vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        n = len(self)
        if out is None:
            out = np.empty((n, 3), np.float32)
        if self._scratch is None or self._scratch.shape[0] != n:
            self._scratch = np.empty((n, 3), np.float32)
        (first, p_first), (second, p_second) = inputs
        deform(self.bindings[self.hands[0]], vertices, first, p_first, out=out, offsets=True)
        deform(self.bindings[self.hands[1]], vertices, second, p_second, out=self._scratch,
               offsets=True)
        return combine_offsets([out, self._scratch], self._gamma,
                               rest=None if offsets else vertices, out=out)
