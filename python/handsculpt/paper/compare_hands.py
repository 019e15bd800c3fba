"""Two hands on the paper's meshes: the blend rules of `handsculpt.two_hands` compared.

    python -m handsculpt.paper.compare_hands --out out/compare-hands [--quick] [--frames N]

Each mesh of `handsculpt.paper.compare` (button, teapots, apple, face) is held between a left and a
right hand whose palms face each other (`handsculpt.paper.two_palms`: facing_palms, TwoPalms), each
hand with its own projection centre P_c in front of its palm, past the object (so past the other
palm too). Both hands are bound at the flat pose, then four motions are played, every frame
deformed under every rule of `two_hands.RULES` (each hand's `hs.deform` offsets combined by
`hs.combine_offsets` with the gammas of `hs.blend_weights`, as `TwoHandBinding.deform` does) and
under a candidate rule that is not in the core, "distance-p2" (gamma_h proportional to
w_h / d_h^2, the core's rule before it became w_h / |d_h|):

- squeeze: both palms move towards each other and both hands close part of the way to a grasp;
- carry: both hands move alike (the same translation, no finger motion);
- push-hold: the right hand pushes towards the left (closing part of the way to a cup, as
  compare's push) while the left holds still;
- grasp: both hands close from flat through cup to grasp without moving.

A hand's P_c is fixed in that hand's frame: it moves with the hand's translation (as a centre
Empty parented to the hand would), so a rigid motion of a hand moves what it alone maps rigidly.

Measured per mesh x motion x rule x frame against the rest mesh (`handsculpt.quality`): inverted
and degenerate faces, self-intersecting face pairs (and those beyond the rest mesh's own), edge
stretch, volume change; two seam measures (largest displacement jump over an edge / its rest
length):

- both_jump: over the edges whose two ends both hands move (`quality.region_jump`), the only
  place where the blend itself changes anything (elsewhere a vertex follows one hand exactly),
  against one_hand_ring_jump, the worse jump of either hand deforming alone (`hs.deform`) at its
  own border ring for the same frame: the reference the issue sets;
- edge_jump_left / edge_jump_right: over the edges touching that hand's mapping edge (its border
  ring, or a vertex it moves beside one it does not: a silhouette), where the other hand may
  push the other way, against one_hand_edge_jump, either hand alone at its own mapping edge;

and the more faces either hand alone inverts, the width between the palms (`width_between`), the
palms' gap, and for the carry the mean displacement of the vertices both hands map fully over the
hands' motion (1 = moved once).

Outputs under ``--out``: ``results.csv`` (one row per mesh/motion/rule/frame), ``summary.md``
(the rules side by side per motion over the meshes, maxima per mesh/motion/rule, and the
verdict), also printed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import handsculpt as hs
from handsculpt import quality
from handsculpt.paper import compare
from handsculpt.paper.two_palms import (
    CARRY_FRACTION,
    CENTER_MM,
    MOTIONS,
    SQUEEZE_CLOSE,
    SQUEEZE_FRACTION,
    TwoPalms,
    width_between,
)
from handsculpt.two_hands import HANDS, RULES

# Not a core rule: gamma_h proportional to w_h / d_h^2 (the core's "distance" has the exponent 1),
# computed here to show what the exponent buys and costs: between parallel palms it follows the
# nearer palm more (a larger squeeze) but compresses the middle of the gap twice as hard.
CANDIDATE = "distance-p2"
CANDIDATE_POWER = 2
COMPARED = RULES + (CANDIDATE,)
# The width is taken over rest vertices this close to the line joining the palm centres, or 1.5
# median edges where the mesh is coarser (so the line meets vertices on both sides).
NEAR_MM = 10.0
# A vertex "both hands map fully": mapped by each with border weight 1.
FULL = 1.0
# The verdict's tests. A rule squeezes when the width between the palms narrows by at least this
# fraction of the palms' approach on every mesh: averaging or adding the two pushes gives about 0,
# following the nearer palm most of it, so any threshold well inside (0, 1) separates them.
SQUEEZES = 0.25
# A rule carries once when the fully shared vertices move 1 +- this times the hands' motion (the
# sum gives 2; with each P_c moving with its hand the others give 1 up to rounding).
CARRY_ONCE = 0.05

CSV_COLUMNS = ["mesh", "vertices", "faces", "motion", "rule", "frame", "mapped_left",
               "mapped_right", "mapped_both", "inverted_faces", "degenerate_faces",
               "self_intersections", "rest_self_intersections", "extra_self_intersections",
               "stretch_mean", "stretch_max", "volume_change", "both_jump", "one_hand_ring_jump",
               "edge_jump_left", "edge_jump_right", "one_hand_edge_jump", "one_hand_inverted",
               "width_mm", "palm_gap_mm", "carry_ratio", "max_displacement_mm"]


def distance_weights(first: hs.Binding, second: hs.Binding, power: float) -> np.ndarray:
    """(2, n) float32 gammas of the distance rule with exponent `power`: w_h / |d_h|^power
    normalised where both hands move a vertex (multiplied through by |d_first d_second|^power, so
    d = 0 takes that hand whole; both 0: the border weights), 1 for a hand that alone moves it, 0
    where neither does. power 1 is `hs.blend_weights(..., "distance")`; power 2 the candidate."""
    arrays = [b.to_arrays() for b in (first, second)]
    w = [np.where(a["mapped"].astype(bool), np.maximum(a["weight"], 0.0), 0.0).astype(np.float64)
         for a in arrays]
    d = [np.abs(a["distance"].astype(np.float64)) ** power for a in arrays]
    both = (w[0] > 0) & (w[1] > 0)
    scaled = (d[0] + d[1]) > 0
    num = [np.where(scaled, w[0] * d[1], w[0]), np.where(scaled, w[1] * d[0], w[1])]
    total = np.where(both, num[0] + num[1], 1.0)
    gamma = np.stack([np.where(both, num[0] / total, w[0] > 0),
                      np.where(both, num[1] / total, w[1] > 0)])
    return gamma.astype(np.float32)


def mapping_edge(faces: np.ndarray, moved: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Boolean per vertex: a hand's mapping edge, the vertices of its border ring (0 < weight < 1)
    and those on either side of an edge with one end `moved` by the hand and the other not (a
    silhouette, or the ring's outer edge). `quality.border_jump` with this as the weight measures
    the edges touching it."""
    moved = np.asarray(moved, bool)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    cut = edges[moved[edges[:, 0]] != moved[edges[:, 1]]]
    out = (weight > 0.0) & (weight < 1.0)
    out[cut.ravel()] = True
    return out


class HandsCase:
    """One mesh bound to both hands of a TwoPalms whose palms lie compare.GAP_MM from it: the
    rest mesh, the bindings, and the gammas (2, n) of every compared rule (`hs.blend_weights`
    for the core's, `distance_weights` for the candidate), the vertices each hand moves and both
    do, and each hand's mapping edge (`mapping_edge`)."""

    def __init__(self, mesh: compare.Mesh, models=None):
        self.mesh = mesh
        v = mesh.vertices.astype(np.float64)
        self.depth = float(np.ptp(v[:, 2]))
        self.size = float(np.ptp(v, axis=0).max())
        self.scene = TwoPalms(self.depth + 2.0 * compare.GAP_MM, models)
        v[:, 2] -= (v[:, 2].min() + v[:, 2].max()) / 2.0
        self.rest = v.astype(np.float32)
        self.faces = mesh.faces
        self.bindings = self.scene.bind(self.rest)
        arrays = {h: b.to_arrays() for h, b in self.bindings.items()}
        self.mapped = {h: arrays[h]["mapped"].astype(bool) for h in HANDS}
        self.weight = {h: arrays[h]["weight"].astype(np.float64) for h in HANDS}
        self.full = np.logical_and.reduce([self.mapped[h] & (self.weight[h] >= FULL)
                                           for h in HANDS])
        moved = {h: self.mapped[h] & (self.weight[h] > 0) for h in HANDS}
        self.both = moved["left"] & moved["right"]
        # As border_jump's weight: 0.5 on the mapping edge, 0 elsewhere.
        self.edge = {h: 0.5 * mapping_edge(mesh.faces, moved[h], self.weight[h]) for h in HANDS}
        self.gammas = {rule: hs.blend_weights(self.bindings["left"], self.bindings["right"], rule)
                       for rule in RULES}
        self.gammas[CANDIDATE] = distance_weights(self.bindings["left"], self.bindings["right"],
                                                  CANDIDATE_POWER)
        edges = np.concatenate([self.faces[:, [0, 1]], self.faces[:, [1, 2]]])
        edge = float(np.median(np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)))
        self.near = max(NEAR_MM, 1.5 * edge)
        self.rest_si = quality.self_intersections(self.rest, self.faces)

    def frames(self, motion: str, frames: int):
        """TwoPalms.frames for this mesh's depth and size."""
        return self.scene.frames(motion, frames, self.depth, self.size)


def _measures(case: HandsCase, deformed: np.ndarray) -> dict:
    rest64 = case.rest.astype(np.float64)
    mean, worst = quality.edge_stretch(rest64, deformed, case.faces)
    si = quality.self_intersections(deformed, case.faces)
    closed = quality.is_closed(case.faces)
    return {
        "inverted_faces": quality.inverted_faces(rest64, deformed, case.faces),
        "degenerate_faces": int(quality.degenerate_mask(rest64, deformed, case.faces).sum()),
        "self_intersections": si, "rest_self_intersections": case.rest_si,
        "extra_self_intersections": si - case.rest_si,
        "stretch_mean": mean, "stretch_max": worst,
        "volume_change": quality.volume_change(rest64, deformed, case.faces) if closed else None,
        "both_jump": quality.region_jump(rest64, deformed, case.faces, case.both),
        **{f"edge_jump_{h}": quality.border_jump(rest64, deformed, case.faces, case.edge[h])
           for h in HANDS},
        "max_displacement_mm": float(np.linalg.norm(deformed - rest64, axis=1).max()),
    }


def run_case(case: HandsCase, motion: str, frames: int) -> list[dict]:
    """All rows of one mesh x motion: every compared rule, every frame. Each hand deforms once
    per frame (`hs.deform`, offsets) and every rule combines those offsets
    (`hs.combine_offsets`), as `TwoHandBinding.deform` does for the core's rules."""
    rows = []
    rest64 = case.rest.astype(np.float64)
    base = {"mesh": case.mesh.key, "vertices": len(case.rest), "faces": len(case.faces),
            "motion": motion, "mapped_left": int(case.mapped["left"].sum()),
            "mapped_right": int(case.mapped["right"].sum()),
            "mapped_both": int((case.mapped["left"] & case.mapped["right"]).sum())}
    for k, (surfaces, projections, palms, moved) in enumerate(case.frames(motion, frames)):
        offsets = [hs.deform(case.bindings[h], case.rest, surfaces[h], projections[h],
                             offsets=True) for h in HANDS]
        ring = max(quality.border_jump(rest64, rest64 + o, case.faces, case.weight[h])
                   for h, o in zip(HANDS, offsets))
        edge = max(quality.border_jump(rest64, rest64 + o, case.faces, case.edge[h])
                   for h, o in zip(HANDS, offsets))
        folded = max(quality.inverted_faces(rest64, rest64 + o, case.faces) for o in offsets)
        gap = float(np.linalg.norm(palms["left"] - palms["right"]))
        shift = float(np.linalg.norm(moved["left"]))
        for rule, gamma in case.gammas.items():
            deformed = hs.combine_offsets(offsets, gamma, rest=case.rest).astype(np.float64)
            carry = None
            if motion == "carry" and shift > 0 and case.full.any():
                carry = float(np.linalg.norm(deformed[case.full] - rest64[case.full],
                                             axis=1).mean() / shift)
            rows.append({**base, "rule": rule, "frame": k, **_measures(case, deformed),
                         "one_hand_ring_jump": ring, "one_hand_edge_jump": edge,
                         "one_hand_inverted": folded,
                         "width_mm": width_between(rest64, deformed, case.scene.palms["right"],
                                                   case.scene.palms["left"], case.near),
                         "palm_gap_mm": gap, "carry_ratio": carry})
    return rows


# ---------------------------------------------------------------------------------------------
# Summary and verdict


def _max(values):
    values = [v for v in values if v is not None]
    return max(values) if values else None


def summarise(rows: list[dict]) -> list[dict]:
    """Per mesh/motion/rule: maxima over the frames, and the last frame's width and gap against
    the first's (the squeeze's narrowing over the palms' approach)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["mesh"], r["motion"], r["rule"]), []).append(r)
    out = []
    for (mesh, motion, rule), rs in groups.items():
        first, last = rs[0], rs[-1]
        approach = first["palm_gap_mm"] - last["palm_gap_mm"]
        narrowed = first["width_mm"] - last["width_mm"]
        out.append({
            "mesh": mesh, "vertices": first["vertices"], "motion": motion, "rule": rule,
            "frames": len(rs),
            "max_inverted": max(r["inverted_faces"] for r in rs),
            "max_extra_si": max(r["extra_self_intersections"] for r in rs),
            "max_stretch": max(r["stretch_max"] for r in rs),
            "max_volume": _max([abs(r["volume_change"]) for r in rs
                                if r["volume_change"] is not None]),
            "max_both_jump": max(r["both_jump"] for r in rs),
            "max_one_hand_ring_jump": max(r["one_hand_ring_jump"] for r in rs),
            "max_edge_jump": max(max(r["edge_jump_left"], r["edge_jump_right"]) for r in rs),
            "max_one_hand_edge_jump": max(r["one_hand_edge_jump"] for r in rs),
            "max_one_hand_inverted": max(r["one_hand_inverted"] for r in rs),
            "narrowed_mm": narrowed, "approach_mm": approach,
            "squeeze": narrowed / approach if abs(approach) > 1e-9 else None,
            "carry_ratio": last["carry_ratio"],
        })
    return out


def _by(summary, motion, rule):
    return [s for s in summary if s["motion"] == motion and s["rule"] == rule]


def rule_figures(summary: list[dict]) -> dict[str, dict]:
    """Per compared rule, over the meshes: the squeeze's and the carry's (min, max), the sums of
    the maxima of inverted faces and extra self-intersections, the cases (of how many) whose jump
    in the region both hands move exceeds the one-hand jump at a border ring, and those whose
    jump at a hand's mapping edge exceeds the one-hand jump there."""
    nan = (float("nan"),) * 2
    figures = {}
    for rule in COMPARED:
        squeeze = [s["squeeze"] for s in _by(summary, "squeeze", rule) if s["squeeze"] is not None]
        carry = [s["carry_ratio"] for s in _by(summary, "carry", rule)
                 if s["carry_ratio"] is not None]
        rs = [s for s in summary if s["rule"] == rule]
        figures[rule] = {
            "squeeze": (min(squeeze), max(squeeze)) if squeeze else nan,
            "carry": (min(carry), max(carry)) if carry else nan,
            "inverted": sum(s["max_inverted"] for s in rs),
            "si": sum(s["max_extra_si"] for s in rs),
            "seams_worse": sum(1 for s in rs
                               if s["max_both_jump"] > s["max_one_hand_ring_jump"]),
            "edges_worse": sum(1 for s in rs
                               if s["max_edge_jump"] > s["max_one_hand_edge_jump"]),
            "cases": len(rs),
        }
    return figures


def qualifies(f: dict) -> bool:
    """Squeezes on every mesh and carries once on every mesh."""
    return f["squeeze"][0] >= SQUEEZES and abs(f["carry"][0] - 1) <= CARRY_ONCE \
        and abs(f["carry"][1] - 1) <= CARRY_ONCE


def verdict_text(summary: list[dict]) -> str:
    """Which core rule to default to, from the numbers: among the rules that squeeze (the width
    between the palms narrows by SQUEEZES of the palms' approach or more) and carry once (within
    CARRY_ONCE), the one that folds least (inverted faces plus extra self-intersections); then the
    candidate against it."""
    figures = rule_figures(summary)
    folds = {r: figures[r]["inverted"] + figures[r]["si"] for r in COMPARED}
    good = [r for r in RULES if qualifies(figures[r])]
    lines = []
    for rule in COMPARED:
        f = figures[rule]
        lines.append(
            f"- {rule}{' (candidate, not in the core)' if rule == CANDIDATE else ''}: the squeeze "
            f"narrows the width between the palms by {f['squeeze'][0]:.2f} to "
            f"{f['squeeze'][1]:.2f} of the palms' approach; the carry moves the vertices both "
            f"hands map fully {f['carry'][0]:.3f} to {f['carry'][1]:.3f} times the hands' "
            f"motion; inverted faces (sum of the maxima over the cases) {f['inverted']}, extra "
            f"self-intersecting pairs {f['si']}; the jump in the region both hands move exceeds "
            f"the one-hand jump at a border ring in {f['seams_worse']} of {f['cases']} cases, the "
            f"jump at a hand's mapping edge the one-hand jump there in {f['edges_worse']}.")
    if not good:
        head = ("**Verdict.** No core rule both squeezes and carries once on every mesh here; "
                "see the figures.")
    else:
        best = min(good, key=lambda r: (folds[r], RULES.index(r)))
        failed = [r for r in RULES if r not in good]
        head = (f"**Verdict.** Default to \"{best}\": of the core's rules it "
                f"{'is the only one that' if len(good) == 1 else 'folds least of those that'} "
                f"squeezes an object between the palms (narrowing it by at least {SQUEEZES:g} of "
                f"the palms' approach) and carries it once (within {CARRY_ONCE:.0%})"
                + (f"; {' and '.join(failed)} fail{'s' if len(failed) == 1 else ''} that"
                   if failed else "") + ".")
        c, b = figures[CANDIDATE], figures[best]
        if qualifies(c):
            more = "more" if c["squeeze"][0] > b["squeeze"][0] else "no more"
            cost = ("folds more" if folds[CANDIDATE] > folds[best] else "folds no more")
            head += (f" The candidate {CANDIDATE} (w / d^2) squeezes {more}, by "
                     f"{c['squeeze'][0]:.2f} to {c['squeeze'][1]:.2f} of the approach against "
                     f"{b['squeeze'][0]:.2f} to {b['squeeze'][1]:.2f}, and {cost}: "
                     f"{folds[CANDIDATE]} inverted faces and extra self-intersections against "
                     f"{folds[best]}.")
    alone = sum(s["max_one_hand_inverted"] for s in summary if s["rule"] == RULES[0])
    lines.append(f"- either hand deforming alone, the same frames: inverted faces (the more of the "
                 f"two hands, summed the same way) {alone}.")
    return head + "\n\n" + "\n".join(lines) + "\n"


# The side-by-side table's columns: the core's default, the candidate beside it, then the others.
SIDE = ("distance", CANDIDATE, "border", "sum")


def _span(values, digits):
    values = [v for v in values if v is not None]
    if not values:
        return "n/a"
    low, high = f"{min(values):.{digits}f}", f"{max(values):.{digits}f}"
    return low if low == high else f"{low} to {high}"


def side_by_side_rows(summary: list[dict]) -> list[str]:
    """Markdown rows, one per motion and measure, a column per rule of SIDE and one for either hand
    alone: the squeeze or carry ratio (range over the meshes), inverted faces and extra
    self-intersecting pairs (sums of the maxima), and the meshes where a seam measure exceeds its
    one-hand reference (in the region both hands move; at a hand's mapping edge)."""
    out = []
    for motion in MOTIONS:
        by = {rule: _by(summary, motion, rule) for rule in SIDE}
        n = len(by[SIDE[0]])
        cells = []
        if motion in ("squeeze", "push-hold"):
            cells.append(("narrowed / palms' approach",
                          [_span([s["squeeze"] for s in by[r]], 2) for r in SIDE], "n/a"))
        if motion == "carry":
            cells.append(("moved / hands' motion",
                          [_span([s["carry_ratio"] for s in by[r]], 3) for r in SIDE], "1"))
        cells += [
            ("inverted faces", [str(sum(s["max_inverted"] for s in by[r])) for r in SIDE],
             str(sum(s["max_one_hand_inverted"] for s in by[SIDE[0]]))),
            ("extra self-intersecting pairs",
             [str(sum(s["max_extra_si"] for s in by[r])) for r in SIDE], "n/a"),
            (f"both > one-hand ring (of {n})",
             [str(sum(s["max_both_jump"] > s["max_one_hand_ring_jump"] for s in by[r]))
              for r in SIDE], "n/a"),
            (f"edge > one-hand edge (of {n})",
             [str(sum(s["max_edge_jump"] > s["max_one_hand_edge_jump"] for s in by[r]))
              for r in SIDE], "n/a")]
        out += [f"| {motion} | {name} | {' | '.join(values)} | {alone} |"
                for name, values, alone in cells]
    return out


SIDE_HEADER = "| motion | measure | " + " | ".join(SIDE) + " | one hand |"
LEGEND = ("si+ = self-intersecting face pairs beyond the rest mesh's own; both = the largest jump "
          "over the edges whose two ends both hands move; ring = the worse jump of either hand "
          "deforming alone at its own border ring (the reference for both); edge = the larger "
          "jump at either hand's mapping edge (its ring or silhouette); one hand edge = the worse "
          "jump of either hand alone at its own mapping edge; one hand inv. = the more inverted "
          "faces of either hand deforming alone, for the same frames; narrowed = the width "
          "between the palms at the first frame less the last's; squeeze = narrowed / the palms' "
          "approach; carry = mean displacement of the fully shared vertices / the hands' motion.")


def write_summary(path: Path, summary: list[dict], meshes, notes, verdict: str,
                  frames: int) -> None:
    num = compare._num
    setup = (f"Frames per motion: {frames}. Border {compare.BORDER_MM:g} mm, ramp "
             f"{compare.RAMP}, each hand's P_c {CENTER_MM:g} mm in front of its palm (moving with "
             f"the hand); the palms {compare.GAP_MM:g} mm from the object at bind. Squeeze: each "
             f"palm {SQUEEZE_FRACTION:g} x the object's depth in, closing {SQUEEZE_CLOSE:g} of the "
             f"way to grasp. Carry: both hands {CARRY_FRACTION:g} x the object's size along "
             f"(1, 1, 1). Push-hold: the right palm {compare.PUSH_FRACTION:g} x the depth in, "
             "the left still. Grasp: both hands flat, cup, grasp.")
    lines = ["# HandSculpt: two hands, the blend rules compared", "", setup, "",
             "| mesh | vertices | faces |", "|---|---|---|"]
    lines += [f"| {m.key} | {len(m.vertices)} | {len(m.faces)} |" for m in meshes]
    lines += [""] + [f"- {n}" for n in notes] + ["", "## The rules side by side", "",
              ("Over the meshes: ratios as their range, faces and pairs as sums of each case's "
               "maximum over the frames, seams as the number of meshes where the measure exceeds "
               "its one-hand reference; one hand = either hand deforming alone (the more inverted "
               "faces of the two)."), "", SIDE_HEADER, "|---" * (len(SIDE) + 3) + "|"]
    lines += side_by_side_rows(summary)
    lines += ["", "## Maxima over the frames", "", LEGEND, "",
              ("| mesh | motion | rule | inverted | si+ | stretch max | abs dV | both | ring | "
               "edge | one hand edge | one hand inv. | narrowed mm | squeeze | carry |"),
              "|---" * 15 + "|"]
    for s in summary:
        pressed = s["motion"] in ("squeeze", "push-hold")
        lines.append(
            f"| {s['mesh']} | {s['motion']} | {s['rule']} | {s['max_inverted']} | "
            f"{s['max_extra_si']} | {num(s['max_stretch'])} | {num(s['max_volume'])} | "
            f"{num(s['max_both_jump'])} | {num(s['max_one_hand_ring_jump'])} | "
            f"{num(s['max_edge_jump'])} | {num(s['max_one_hand_edge_jump'])} | "
            f"{s['max_one_hand_inverted']} | {num(s['narrowed_mm'] if pressed else None, 1)} | "
            f"{num(s['squeeze'] if pressed else None, 2)} | {num(s['carry_ratio'], 3)} |")
    lines += ["", "## Verdict", "", verdict]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8", newline="\n")


def run(out: Path, quick: bool = False, frames: int | None = None, stream=sys.stdout) -> dict:
    """Runs the comparison into `out`; returns rows, summary, verdict and meshes."""
    out.mkdir(parents=True, exist_ok=True)
    frames = frames or (4 if quick else 12)
    meshes, notes = compare.build_meshes(quick)
    rows = []
    for mesh in meshes:
        case = HandsCase(mesh)
        for motion in MOTIONS:
            got = run_case(case, motion, frames)
            rows += got
            print(f"{mesh.key} ({len(mesh.vertices)} vertices) {motion}: {len(got)} rows",
                  file=stream)
    compare.write_csv(out / "results.csv", rows, CSV_COLUMNS)
    summary = summarise(rows)
    verdict = verdict_text(summary)
    write_summary(out / "summary.md", summary, meshes, notes, verdict, frames)
    print(file=stream)
    print((out / "summary.md").read_text(encoding="utf-8"), file=stream)
    return {"rows": rows, "summary": summary, "verdict": verdict, "meshes": meshes}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m handsculpt.paper.compare_hands",
                                     description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out/compare-hands"))
    parser.add_argument("--quick", action="store_true",
                        help="the two small meshes, 4 frames per motion (for tests)")
    parser.add_argument("--frames", type=int, default=None, help="frames per motion")
    args = parser.parse_args(argv)
    if args.frames is not None and args.frames < 2:
        parser.error(f"--frames: expected at least 2, got {args.frames}")
    run(args.out, quick=args.quick, frames=args.frames)
    return 0


if __name__ == "__main__":
    sys.exit(main())
