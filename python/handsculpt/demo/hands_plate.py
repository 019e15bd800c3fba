"""The demo's third plate: both hands shaping one clay ball held between the palms.

The simulated two-hand sequence (devices.simulated_pair.SimulatedPair.default()) plays: the left
hand holds still in a gentle cup, the right pushes 40 mm towards it, its fingers closing a
little, holds the squeeze and goes back to rest. The ball (radius 50 mm) sits halfway between
the palms, 150 mm apart. Each hand has its own projection centre, in front of its own palm
beyond the ball (d_c = 300 mm: past the other palm, so that each hand's rays cross the whole
ball), and its own hand preview.

The ball is bound to both hands with rule "distance" (handsculpt.two_hands.TwoHandBinding): each
vertex takes the displacement of the palm it lies nearer, so the push squeezes the ball (the
side at the right palm follows it, the side at the left palm stays) instead of carrying it.

It goes through the Blender library's two-hand API, as the add-on does: one anchor, a centre
Empty and a preview per hand (hsb.place_center / update_preview with hand=), the ball bound to
each hand (hsb.bind_object(..., hand=, rule="distance"), which keeps the other hand's binding),
and hsb.deform_object(ball, anchor, {hand: grid}) every frame; the frames are baked into keyed
shape keys like the other plates, and the HandSculpt modifier stays on the ball with both
bindings and zero offsets.

The ball's colours (hs_mapping, the attribute the plates' material shows) are each hand's
influence rather than the library's mapping view: the left's blue, the right's orange, mixed by
the blend weights gamma (hs.blend_weights of the two bindings), fading towards white with each
hand's border weight; grey where neither hand maps. They show the rule at work: the side at each
palm takes that palm's colour. (The add-on's Mapping View toggle writes the library's view.)

summary.json's entry for the plate: mapped per hand, the width of the ball between the palms
(along the direction from one palm centre to the other, through the ball's centre, of the
vertices within WIDTH_RADIUS_MM of that line) at rest and at the squeeze, and the timings of the
other plates.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..two_hands import HANDS
from .plates import (STATE_NAMES, bake_schedule, finish_plate, plate_settings, plate_timings,
                     show_with_materials, vertex_positions, write_settings)
from .scene import (HAND_STEPS, Config, ball_arrays, colour_preview, mesh_from_arrays,
                    srgb_to_linear, write_colours)


@dataclasses.dataclass
class TwoHandPlate:
    key: str                    # file names: hands-a.png ...
    title: str                  # the scene's name
    label: str                  # the stamp on the pictures
    states: tuple               # times (s) of the pictures a, b, c: rest, pushing, the squeeze
    border_mm: float
    center_distance_mm: float   # each hand's d_c, in front of its own palm
    rule: str = "distance"      # TwoHandBinding's rule
    ramp: str = "smooth"


HANDS_PLATE = TwoHandPlate("hands", "Plate 3 - Two hands", "Plate 3", (0.0, 0.75, 1.4),
                           border_mm=40.0, center_distance_mm=300.0)
BALL_RADIUS_M = 0.05
# The ball's width between the palms is measured on the vertices within this distance (mm) of
# the palm-to-palm line through its centre: the part the palms press, not the ball's sides.
WIDTH_RADIUS_MM = 20.0
# The mapping view's colour of each hand's influence (sRGB).
HAND_COLOURS = {"left": (0.25, 0.48, 0.95), "right": (0.96, 0.55, 0.18)}


def pair_grids(frames: int):
    """(times, {hand: (frames, 5, 5, 3) mm grids}, the SimulatedPair) of one loop of the
    built-in two-hand sequence, the last frame back at rest."""
    from handsculpt.devices.simulated_pair import SimulatedPair

    pair = SimulatedPair.default()
    times = np.linspace(0.0, pair.duration, frames)
    return times, pair.grids_at(times), pair


def width_between(points_mm: np.ndarray, axis: np.ndarray, centre: np.ndarray,
                  near: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """(extent along the unit `axis`, the vertices used) of (n, 3) points in mm: the points
    within WIDTH_RADIUS_MM of the line along `axis` through `centre` (or those of `near`, a
    boolean mask, so that a deformed frame is measured on the rest frame's vertices)."""
    along = (points_mm - centre) @ axis
    if near is None:
        off_axis = points_mm - centre - along[:, None] * axis
        near = np.linalg.norm(off_axis, axis=1) <= WIDTH_RADIUS_MM
    return float(along[near].max() - along[near].min()), near


def influence_colours(gamma: dict, bindings: dict) -> np.ndarray:
    """(n, 4) float32 linear colours of the mapping view (module docstring): gamma {hand: (n,)
    blend weights}, bindings {hand: Binding} (their border weights and mapped flags)."""
    n = len(next(iter(gamma.values())))
    rgb = np.zeros((n, 3), np.float64)
    mapped = np.zeros(n, bool)
    for hand in gamma:
        g = np.asarray(gamma[hand], np.float64)[:, None]
        weight = np.asarray(bindings[hand].weight, np.float64)[:, None]
        rgb += g * (weight * np.asarray(HAND_COLOURS[hand]) + (1.0 - weight))
        mapped |= np.asarray(bindings[hand].mapped, bool)
    rgb[~mapped] = 128.0 / 255.0
    rgba = np.ones((n, 4), np.float32)
    rgba[:, :3] = srgb_to_linear(rgb)
    return rgba


def plate_notes(plate: TwoHandPlate) -> list[str]:
    """The stamps of pictures a, b, c."""
    what = ("rest", "pushing", "squeezed")
    return [f"{plate.label}{STATE_NAMES[k]}: ball, {what[k]} | two hands, {plate.rule} rule"
            for k in range(len(STATE_NAMES))]


def build_two_hand_plate(scene, config: Config, properties, timings: dict,
                         plate: TwoHandPlate = HANDS_PLATE):
    """The ball between the two hands: one anchor with a centre and a preview per hand, the
    ball bound to both (hsb.bind_object(..., hand=h, rule=plate.rule)); plays the pair's
    sequence through hsb.deform_object(ball, anchor, {hand: grid}); bakes it. Returns (anchor,
    previews {hand: preview}, grids {hand: (frames, 5, 5, 3)}, the pictures' frames, ball)."""
    import bpy

    import handsculpt as hs
    import handsculpt.blender as hsb

    times, grids, pair = pair_grids(config.frames)
    settings = plate_settings(plate)
    verts, faces = ball_arrays(config.ball_segments, BALL_RADIUS_M)
    ball = bpy.data.objects.new("Ball", mesh_from_arrays("Ball", verts, faces))
    scene.collection.objects.link(ball)
    anchor = hsb.ensure_anchor(scene, name=f"HandSculpt Anchor ({plate.key})")
    signs = {hand: pair.models[hand].palm_sign for hand in HANDS}
    previews = {}
    for hand in HANDS:
        centre = hsb.place_center(anchor, grids[hand][0], settings, palm_sign=signs[hand],
                                  hand=hand)
        centre.name = f"HandSculpt Centre ({plate.key} {hand})"
        preview = hsb.update_preview(anchor, grids[hand][0], settings, steps=HAND_STEPS,
                                     hand=hand)
        preview.name = f"HandSculpt Preview ({plate.key} {hand})"
        colour_preview(preview, grids[hand][0], settings)
        previews[hand] = preview

    start = time.perf_counter()
    bindings = {hand: hsb.bind_object(ball, anchor, grids[hand][0], settings,
                                      palm_sign=signs[hand], hand=hand, rule=plate.rule)
                for hand in HANDS}
    bind_s = time.perf_counter() - start
    gamma = hs.blend_weights(bindings["left"], bindings["right"], plate.rule)
    write_colours(ball, influence_colours(dict(zip(HANDS, gamma)), bindings))
    show_with_materials(ball, previews.values())

    rest = vertex_positions(ball)
    bake_every, state_frames = bake_schedule(config, times, plate.states)
    baked_ball, baked_hands = [], {previews[h]: [] for h in HANDS}
    deform_s, preview_s = [], []
    for frame in range(config.frames):
        start = time.perf_counter()
        offsets = hsb.deform_object(ball, anchor, {h: grids[h][frame] for h in HANDS})
        deform_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        for hand in HANDS:
            hsb.update_preview(anchor, grids[hand][frame], settings, steps=HAND_STEPS, hand=hand)
        preview_s.append(time.perf_counter() - start)
        if not np.isfinite(offsets).all():
            raise RuntimeError(f"{plate.key} frame {frame}: non-finite offsets")
        if frame in bake_every:
            baked_ball.append((frame, rest + offsets))
            for hand in HANDS:
                baked_hands[previews[hand]].append((frame, vertex_positions(previews[hand])))
    # Back to the bind pose (zero offsets, the previews at rest), then the keyed shape keys.
    hsb.reset_offsets(ball)
    for hand in HANDS:
        hsb.update_preview(anchor, grids[hand][0], settings, steps=HAND_STEPS, hand=hand)
    bake_s = finish_plate(scene, config, plate.key, [(ball, baked_ball)], baked_hands)
    mapped = {h: np.asarray(bindings[h].mapped, bool) for h in HANDS}
    either = int((mapped["left"] | mapped["right"]).sum())
    write_settings(properties, scene, "cup", anchor, settings, either)
    _enable_second_hand(scene, settings)

    entry = plate_timings(ball, config, rest, baked_ball, either, plate.border_mm,
                          plate.center_distance_mm, bind_s, deform_s, preview_s, bake_s,
                          state_frames)
    entry.update(squeeze_figures(ball, anchor, grids, settings, pair, rest, baked_ball, times))
    entry["rule"] = plate.rule
    entry["mapped_per_hand"] = {h: int(bindings[h].mapped_count) for h in HANDS}
    entry["mapped_both"] = int((mapped["left"] & mapped["right"]).sum())
    timings[plate.key] = entry
    return anchor, previews, grids, state_frames, ball


def _enable_second_hand(scene, settings) -> None:
    """Where the add-on's settings have per-hand settings (scene.handsculpt.left), the left
    hand on beside the scene's (right) hand, with the plate's d_c and mode: the panel shows both
    hands. Stored values, so that no update callback runs while the file is built."""
    s = getattr(scene, "handsculpt", None)
    other = getattr(s, "left", None)
    if other is None or not hasattr(other, "enabled"):
        return
    other["enabled"] = True
    other["center_distance_mm"] = settings.center_distance_mm


def squeeze_figures(ball, anchor, grids, settings, pair, rest, baked, times) -> dict:
    """The ball's width between the palms (mm): along the line from the left palm's centre to
    the right's at rest, through the ball's rest centroid, at rest and at the deepest push (the
    baked frame of the pair's largest push level); that frame (from 1)."""
    import handsculpt.blender as hsb
    from handsculpt.blender._common import transform_points, world_matrix

    to_mm = np.linalg.inv(world_matrix(anchor)) @ world_matrix(ball)   # ball local -> hand mm
    centres = {hand: hsb.palm_frame(grids[hand][0], settings, pair.models[hand].palm_sign)[0]
               for hand in HANDS}
    axis = (centres["right"] - centres["left"]) / np.linalg.norm(centres["right"] - centres["left"])
    rest_mm = transform_points(to_mm, rest)
    width_rest, near = width_between(rest_mm, axis, rest_mm.mean(axis=0))
    level = pair.level_at(times)
    frames = np.array([f for f, _ in baked])
    deepest = int(frames[np.argmax(level[frames])])
    width_squeeze, _ = width_between(transform_points(to_mm, dict(baked)[deepest]), axis,
                                     rest_mm.mean(axis=0), near)
    moved = np.linalg.norm(dict(baked)[deepest] - rest, axis=1).max()
    return {"width_rest_mm": round(width_rest, 2), "width_squeeze_mm": round(width_squeeze, 2),
            "squeeze_frame": deepest + 1, "width_vertices": int(near.sum()),
            "squeeze_displacement_mm": round(float(moved) * 1e3, 2)}

