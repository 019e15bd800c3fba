"""Two hands against one on the same 1M-vertex mesh, same machine, one run: a sphere held between
a left and a right palm (handsculpt.paper.two_palms), both hands at the last frame of the squeeze.

Timed (median of `repeats` calls each, after a warm-up): one hand's `hs.deform` (positions, as a
one-hand frame writes them), one hand's `hs.deform(offsets=True)` (what each hand does inside a
two-hand frame), the two-hand frame `TwoHandBinding.deform` (two deforms into offsets, then
`combine_offsets` with the rest positions), `hs.combine_offsets` alone (the one pass over the
offsets), and the frame's parts called in a row (the left and the right deform to offsets, then
the combine), which tells the frame's own overhead from the stages timed alone and hot. The
issue's target: two hands <= 2 x one hand + one pass. rows() returns the rows for
scripts/bench.py's table; run alone it prints them.
"""

from __future__ import annotations

import argparse

import numpy as np

import handsculpt as hs
from handsculpt import sample
from handsculpt.paper import compare
from handsculpt.paper.two_palms import TwoPalms
from handsculpt.two_hands import HANDS, TwoHandBinding

from bench_common import fmt_time, median_of

RADIUS_MM = 55.0


def _median(fn, repeats: int) -> float:
    fn()                                     # warm-up: first-touch of the buffers
    return median_of(fn, repeats)


def measure(n: int = 1_000_000, repeats: int = 15) -> dict:
    """Seconds (medians) of the one-hand and two-hand frames and of the combining pass."""
    depth = 2.0 * RADIUS_MM
    scene = TwoPalms(depth + 2.0 * compare.GAP_MM)
    vertices, _ = sample.uv_sphere(n, (0.0, 0.0, 0.0), RADIUS_MM)
    vertices = np.ascontiguousarray(vertices, np.float32)
    bindings = scene.bind(vertices)
    pair = TwoHandBinding(bindings)
    *_, (surfaces, projections, _, _) = scene.frames("squeeze", 2, depth, depth)
    one = bindings["right"]
    out = np.empty_like(vertices)
    offsets = [np.empty_like(vertices) for _ in HANDS]
    for h, o in zip(HANDS, offsets):
        hs.deform(bindings[h], vertices, surfaces[h], projections[h], out=o, offsets=True)
    gamma = np.stack([pair.weights[h] for h in HANDS])
    right = (surfaces["right"], projections["right"])

    def parts():
        for h, o in zip(HANDS, offsets):
            hs.deform(bindings[h], vertices, surfaces[h], projections[h], out=o, offsets=True)
        hs.combine_offsets(offsets, gamma, rest=vertices, out=out)

    return {
        "vertices": len(vertices),
        "mapped": {h: bindings[h].mapped_count for h in HANDS},
        "one": _median(lambda: hs.deform(one, vertices, *right, out=out), repeats),
        "one_offsets": _median(lambda: hs.deform(one, vertices, *right, out=out, offsets=True),
                               repeats),
        "two": _median(lambda: pair.deform(vertices, surfaces, projections, out=out), repeats),
        "combine": _median(lambda: hs.combine_offsets(offsets, gamma, rest=vertices, out=out),
                           repeats),
        "parts": _median(parts, repeats),
    }


def rows(fmt=str, n: int = 1_000_000, repeats: int = 15) -> list[tuple[str, ...]]:
    m = measure(n, repeats)
    n = m["vertices"]
    one, two, combine = m["one"], m["two"], m["combine"]
    budget = 2.0 * one + combine
    count = f"{n:,}"
    return [
        (f"one hand: deform, {count} vertices (the two-hand frame's mesh)", count, "", "",
         fmt(one), fmt(one / n), ""),
        ("one hand: deform to offsets (each hand's part of a two-hand frame)", count, "", "",
         fmt(m["one_offsets"]), fmt(m["one_offsets"] / n), ""),
        ("two hands: TwoHandBinding.deform (two deforms + combine)", count, "",
         "≤ 2 x one hand + one pass", fmt(two), f"{two / one:.2f}x one hand",
         f"{two / budget:.2f}x the target's {fmt(budget)}"),
        ("two hands: combine_offsets alone (the one pass)", count, "", "", fmt(combine),
         fmt(combine / n), f"{combine / one:.2f}x one hand's deform"),
        ("two hands: the frame's parts in a row (two deforms to offsets, combine)", count, "",
         "", fmt(m["parts"]), fmt(m["parts"] / n),
         f"the frame takes {two / m['parts']:.2f}x its parts"),
    ]


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--vertices", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    for row in rows(fmt=fmt_time, n=args.vertices, repeats=args.repeats):
        print(" | ".join(row))
