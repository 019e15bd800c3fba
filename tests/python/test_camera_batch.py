"""The camera's recorded log deforms a mesh through `handsculpt batch` (real bpy): the clip made
from the shared photos -> `handsculpt camera --record` -> `handsculpt batch`. Needs the camera
part and bpy in one interpreter (the project venv)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import mediapipe  # noqa: F401  (the camera part must be installed: no skipping)
import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import handsculpt as hs  # noqa: E402
from handsculpt import batch, sample  # noqa: E402
from handsculpt.logs import Replay, read_log  # noqa: E402
from handsculpt.plyio import write_ply  # noqa: E402

import camera_video  # noqa: E402

PYTHONPATH = str(Path(hs.__file__).parent.parent)
MM = 0.001            # batch's default anchor: hand mm -> metres, at the origin
BORDER = 20.0


def command(*args, cwd: Path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [PYTHONPATH, os.environ.get(
        "PYTHONPATH")])))
    result = subprocess.run([sys.executable, "-m", "handsculpt", *map(str, args)], env=env,
                            cwd=cwd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    return result


def test_camera_log_deforms_a_mesh_through_batch(tmp_path):
    clip = camera_video.photo_clip(tmp_path / "clip.avi")
    log_path = tmp_path / "hand.hslog.gz"
    # The clip's photos show left and right hands; following one gives a one-hand log.
    command("camera", "--video", clip, "--record", log_path, "--hand", "right", "--quiet",
            cwd=tmp_path)
    log = read_log(log_path)
    assert len(log) >= 10
    # A sphere over the palm of the recorded hand at its first sample.
    replay = Replay(log)
    model, _ = replay.hand()
    assert model.handedness == log.header["hand_model"]["handedness"]
    grid = replay.grids_at([replay.start])[0]
    surface = hs.HandSurface(hs.extend_grid(grid, BORDER))
    center = surface.palm_center + model.palm_sign * 60.0 * surface.palm_normal
    vertices, faces = sample.uv_sphere(1200, center * MM, 45.0 * MM)
    write_ply(tmp_path / "sphere.ply", vertices, faces)

    command("batch", log_path, "--mesh", tmp_path / "sphere.ply", "--out", tmp_path / "out",
            "--quiet", cwd=tmp_path)
    header, frames = batch.read_pc2(tmp_path / "out" / "hand.pc2")
    expected = int(np.floor(replay.duration * 30.0 + 1e-9)) + 1
    assert header["points"] == len(vertices) and header["samples"] == expected == len(frames)
    assert np.isfinite(frames).all()
    np.testing.assert_allclose(frames[0], vertices, atol=2e-6)          # the bind pose
    moved = np.linalg.norm(frames - frames[0], axis=2).max(axis=1)
    assert moved.max() > 5e-3                                            # the hand moved it
    # ... by no more than the hand itself moved (mm -> m), with room for the border's lever.
    joints = log.joints * MM
    hand_moved = np.linalg.norm(joints - joints[0], axis=2).max()
    assert moved.max() < 3.0 * hand_moved
