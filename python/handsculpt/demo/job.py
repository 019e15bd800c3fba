"""The main job on the built-in default: the paper's two sequences, played by the simulated glove,
and both hands shaping one object, played by the simulated pair of gloves.

    python -m handsculpt.demo --out out [--quick]

Plate 1: the glove closes from a flat hand through a cup into a grasp around an apple (a
procedural UV-sphere apple with its dimples and a stem), with the projection centre P_c in front
of the hand and the apple (d_c > 0): the reduced region. Plate 2: the glove cups and pinches in
front of a face (Suzanne, Catmull-Clark subdivided), palm towards it, with P_c behind the hand
(d_c < 0): the enlarged region. Plate 3: a clay ball held between two palms, the left hand
holding still, the right pushing in and back (devices.simulated_pair.SimulatedPair.default()),
bound to both hands with the "distance" rule, so that the push squeezes the ball
(hands_plate.py). Each plate is a scene of its own with its own hand anchor (plate 3: one
anchor, a centre and a preview per hand), so that each scene's HandSculpt settings (scene.handsculpt: anchor, d_c, border, ramp,
mapping view, gesture) are those of its plate, as the extension's panel shows them.

The modules of handsculpt.demo: scene.py (sizes, meshes, materials, camera, pictures), plates.py
(the one-hand plates and the bake and render steps every plate shares), hands_plate.py (plate 3),
this file (the run, its report and the command line; __main__.py calls its main).

Plates 1 and 2 go through the code paths the add-on uses (handsculpt.blender): the glove's raw
sensor bytes -> Calibration -> HandModel grid (as the add-on's simulated source),
ensure_anchor, place_center, update_preview, bind_object (which adds the HandSculpt modifier),
write_mapping_view, and deform_object every frame; plate 3 through the same functions with a
hand named (hand="left" / "right") and a grid per hand (see hands_plate.py).

The animation in out/demo.blend: the deformation of every frame the glove plays is baked into
shape keys of the object and of the hand preview, with keyframed values (each key rises
linearly from 0 to 1 at its frame and falls back to 0 at the next baked frame, so playback
interpolates linearly between baked poses; in the full run every third frame is baked, in
--quick every frame). The HandSculpt modifier stays on each object with its binding and zero
offsets. Why shape keys rather than a PC2 cache or the add-on's log replay: the file is
self-contained (no side files to lose when it is moved), it plays on pressing play with the
extension installed or not, renders identically from the command line, and the clutch is
released (engaged = False), so the add-on's live loop writes nothing on top of the baked keys
until the artist engages the hand (go to frame 1, the rest shape, before binding or engaging
live, or mute the keys). Log replay would drive only one anchor per scene and needs the
extension to show anything at all.

Outputs under --out: demo.blend; apple-a/b/c.png, face-a/b/c.png (Cycles on the CPU: the
start, halfway and the end; meshes coloured by the mapping view attribute hs_mapping, the
border white, as in the plates; the hand surface coloured by its own (u, v)) and hands-a/b/c.png
(rest, pushing, the squeeze; the ball coloured by each hand's influence); contact-sheet.png (the
nine pictures, plates as rows); summary.json with the timings and, for plate 3, the mapped
vertices per hand and the ball's width between the palms at rest and at the squeeze, which are
also printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from .hands_plate import HANDS_PLATE, build_two_hand_plate
from .hands_plate import plate_notes as two_hand_notes
from .plates import (APPLE, FACE, REPO_ADDON, STATE_NAMES, Plate, build_plate, place_apple,
                     place_face_hand, plate_notes, register_settings, render_states,
                     unregister_settings)
from .scene import (FPS, FULL, HAND_STEPS, QUICK, Config, apple_arrays, colour_preview,
                    contact_sheet, framing, hand_points, look_at, mapping_material,
                    mesh_from_arrays, read_png, setup_render, suzanne_mesh, write_png)

# The names tests and scripts use from here: the plates, the configs, the add-on settings, and
# the scene helpers that lived here before the split (scripts/camera_picture.py uses look_at).
__all__ = ["APPLE", "FACE", "FPS", "FULL", "HANDS_PLATE", "HAND_STEPS", "QUICK", "REPO_ADDON",
           "STATE_NAMES", "Config", "Plate", "apple_arrays", "colour_preview", "contact_sheet",
           "look_at", "main", "mapping_material", "mesh_from_arrays", "read_png",
           "register_settings", "report", "run", "setup_render", "suzanne_mesh",
           "unregister_settings", "write_png"]


# ---------------------------------------------------------------------------------------------


def run(out: Path, config: Config, render: bool = True, docs: Path | None = None) -> dict:
    import bpy

    import handsculpt as hs
    import handsculpt.blender as hsb

    total_start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    hsb.clear_cache()
    properties = register_settings()
    timings: dict = {}
    try:
        # Plate 1: the apple, on the right hand lying palm up at the origin.
        scene1 = bpy.context.scene
        scene1.name = APPLE.title
        verts, faces = apple_arrays(config.apple_segments, radius=0.042)
        apple = bpy.data.objects.new("Apple", mesh_from_arrays("Apple", verts, faces))
        _, preview1, grids1, states1 = build_plate(scene1, APPLE, config, apple, place_apple,
                                                   properties, timings)
        # Plate 2: the face, with the hand upright in front of it.
        scene2 = bpy.data.scenes.new(FACE.title)
        scene2.unit_settings.scale_length = scene1.unit_settings.scale_length
        face = bpy.data.objects.new("Face", suzanne_mesh(config.suzanne_levels, 0.1))
        _, preview2, grids2, states2 = build_plate(scene2, FACE, config, face, place_face_hand,
                                                   properties, timings)

        # Plate 3: the ball between both hands, palms facing across x, fingers up.
        scene3 = bpy.data.scenes.new(HANDS_PLATE.title)
        scene3.unit_settings.scale_length = scene1.unit_settings.scale_length
        anchor3, previews3, grids3, states3, ball = build_two_hand_plate(
            scene3, config, properties, timings)

        c1, r1 = framing(apple, hand_points(preview1.parent, grids1))
        setup_render(scene1, config, c1, r1, (0.95, -1.0, 0.75))
        c2, r2 = framing(face, hand_points(preview2.parent, grids2))
        setup_render(scene2, config, c2, r2, (-1.2, -0.8, 0.75))
        c3, r3 = framing(ball, [p for hand in grids3
                                for p in hand_points(anchor3, grids3[hand])])
        setup_render(scene3, config, c3, r3, (0.06, -1.0, 0.6))

        pictures, render_s = [], {}
        if render:
            for scene, plate, preview, states in ((scene1, APPLE, preview1, states1),
                                                  (scene2, FACE, preview2, states2)):
                paths, seconds = render_states(scene, plate.key, plate_notes(plate), [preview],
                                               states, out)
                pictures.append(paths)
                render_s[plate.key] = round(seconds, 3)
            paths, seconds = render_states(scene3, HANDS_PLATE.key, two_hand_notes(HANDS_PLATE),
                                           list(previews3.values()), states3, out)
            pictures.append(paths)
            render_s[HANDS_PLATE.key] = round(seconds, 3)
            sheet = out / "contact-sheet.png"
            size = contact_sheet(pictures, sheet)
            if docs is not None:
                docs.mkdir(parents=True, exist_ok=True)
                contact_sheet(pictures, docs / "demo-contact-sheet.png",
                              shrink=2 if config.resolution[0] >= 400 else 1)
        start = time.perf_counter()
        blend = out / "demo.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(blend), compress=True, check_existing=False)
        save_s = time.perf_counter() - start
    finally:
        unregister_settings(properties)

    summary = {
        "blender": bpy.app.version_string,
        "threads": hs.get_num_threads(),
        "resolution": list(config.resolution),
        "samples": config.samples,
        "plates": timings,
        "render_s": render_s,
        "render_s_per_picture": round(sum(render_s.values()) / max(1, 3 * len(render_s)), 3),
        "save_s": round(save_s, 3),
        "total_s": round(time.perf_counter() - total_start, 3),
        "files": sorted(p.name for p in out.iterdir() if p.suffix in (".png", ".blend")),
    }
    if render:
        summary["contact_sheet"] = {"file": "contact-sheet.png", "size": list(size)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8",
                                      newline="\n")
    return summary


def report(summary: dict, out: Path) -> None:
    print(f"HandSculpt demo (Blender {summary['blender']}, {summary['threads']} threads)")
    for key, p in summary["plates"].items():
        side = "in front (reduced)" if p["center_distance_mm"] > 0 else "behind (enlarged)"
        hands = p.get("mapped_per_hand")
        mapped = f"{p['mapped']:,} mapped" if hands is None else \
            ", ".join(f"{n:,} by the {h}" for h, n in hands.items()) + f", {p['mapped_both']:,} by both"
        print(f"  {key:5s}: {p['vertices']:,} vertices ({mapped}), P_c {side}, "
              f"{p['frames']} frames, {p['baked_frames']} baked")
        if hands is not None:
            print(f"         rule {p['rule']} | width between the palms {p['width_rest_mm']} mm "
                  f"at rest, {p['width_squeeze_mm']} mm at the squeeze (frame "
                  f"{p['squeeze_frame']})")
        largest = f"{p['max_displacement_mm']} mm" if hands is None else \
            f"{p['squeeze_displacement_mm']} mm at the squeeze, {p['max_displacement_mm']} at the end"
        print(f"         bind {p['bind_ms']:.1f} ms | deform_object {p['deform_ms_mean']:.2f} ms "
              f"mean, {p['deform_ms_max']:.2f} ms max per frame | preview "
              f"{p['preview_ms_mean']:.2f} ms | bake {p['bake_ms']:.0f} ms | largest "
              f"displacement {largest}")
    if summary["render_s"]:
        w, h = summary["resolution"]
        print(f"  render (Cycles CPU, {w}x{h}, {summary['samples']} samples): "
              + ", ".join(f"{k} {v:.1f} s" for k, v in summary["render_s"].items())
              + f" ({summary['render_s_per_picture']:.2f} s a picture)")
    print(f"  save {summary['save_s']:.2f} s | total {summary['total_s']:.1f} s")
    print(f"  wrote {', '.join(summary['files'])}, summary.json to {out}/")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m handsculpt.demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    parser.add_argument("--quick", action="store_true",
                        help="small meshes, few frames, tiny renders (for tests)")
    parser.add_argument("--samples", type=int, default=None, help="Cycles samples per pixel")
    parser.add_argument("--no-render", action="store_true", help="only the .blend and timings")
    parser.add_argument("--docs", type=Path, default=None,
                        help="also write a half-size contact sheet to DOCS/demo-contact-sheet.png")
    args = parser.parse_args(argv)
    config = dataclasses.replace(QUICK if args.quick else FULL)
    if args.samples is not None:
        if args.samples < 1:
            parser.error("--samples: expected at least 1")
        config.samples = args.samples
    summary = run(args.out, config, render=not args.no_render, docs=args.docs)
    report(summary, args.out)


if __name__ == "__main__":
    main()
