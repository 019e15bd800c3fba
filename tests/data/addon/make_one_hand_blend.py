"""Makes tests/data/addon/one-hand-{right,left}.blend: a scene saved by the add-on as it was
before two hands (commit a822253), for test_addon_two_hands' old-file tests.

Run with a checkout of that commit (its addon/, python/ with the built core, and its
tests/python/test_addon.py for dev_addon), e.g.
    git archive a822253 addon python/handsculpt tests/python/test_addon.py | tar -x -C /tmp/old
    cp <the built _core*.so> /tmp/old/python/handsculpt/
    cp tests/data/addon/make_one_hand_blend.py /tmp/old/tests/python/
    cd /tmp/old && PYTHONPATH=python python tests/python/make_one_hand_blend.py OUT_DIR
Each file: the Simulated source, Hand right or left, a UV sphere bound at the flat hand
(blend 0) and shown at blend 0.5, saved compressed.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from test_addon import add_sphere, dev_addon  # noqa: E402

import bpy  # noqa: E402


def main(out_dir: str) -> None:
    with dev_addon("old", "HandSculpt old") as _addon:
        for hand in ("right", "left"):
            bpy.ops.wm.read_homefile(use_empty=True)
            settings = bpy.context.scene.handsculpt
            settings.source, settings.handedness = 'SIMULATED', hand
            add_sphere(radius=0.03)
            assert bpy.ops.handsculpt.bind() == {'FINISHED'}
            settings.blend = 0.5
            path = Path(out_dir) / f"one-hand-{hand}.blend"
            bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=True)
            print(path, path.stat().st_size)


if __name__ == "__main__":
    main(sys.argv[1])
