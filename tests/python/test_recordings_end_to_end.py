"""Every shared recording of a real hand, end to end: imported with one command, replayed without
bone-length change, and deforming a mesh in a real batch job (bpy) with plausible figures: the
recording's handedness, finger lengths in the adult range, a palm normal that never flips between
frames, most of a sphere in front of the palm mapped and moved."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import handsculpt as hs  # noqa: E402
from handsculpt import batch, importing, loginfo, sample  # noqa: E402
from handsculpt.hand import HandModel  # noqa: E402
from handsculpt.handedness import palm_normal  # noqa: E402
from handsculpt.joint_layouts import joints_to_grid  # noqa: E402
from handsculpt.logs import Replay, read_log, write_log  # noqa: E402
from handsculpt.logs.bones import chain_parents  # noqa: E402
from handsculpt.plyio import write_ply  # noqa: E402
from recordings import LEAP, WEBXR  # noqa: E402

MM = 0.001                # batch's default anchor: hand mm -> metres
REPLAY_HZ = 60.0
RECORDINGS = [("leap", p, "right") for p in sorted(LEAP.glob("*.json.lz"))] + \
    [("webxr", WEBXR / f"poses-{side}.json", side) for side in ("left", "right")]


def _bone_lengths(joints: np.ndarray, parents) -> np.ndarray:
    """(n, bones) lengths of every joint's bone to its parent."""
    child = [j for j, p in enumerate(parents) if p >= 0]
    parent = [parents[j] for j in child]
    return np.linalg.norm(joints[:, child] - joints[:, parent], axis=-1)


@pytest.fixture(scope="module", params=RECORDINGS, ids=lambda r: r[1].name)
def imported(request, tmp_path_factory):
    fmt, path, side = request.param
    out = tmp_path_factory.mktemp(path.name.replace(".", "_"))
    (item,) = importing.import_file(fmt, path)          # one hand, one take each
    target = out / item.name
    write_log(item.log, target)
    return {"log": read_log(target), "path": target, "side": side, "out": out}


def test_replay_keeps_every_bone_within_its_recorded_lengths(imported):
    log = imported["log"]
    replay = Replay(log)
    played = list(replay.frames(REPLAY_HZ))               # interpolated in vectorised chunks
    times = np.array([f.time for f in played])
    chunk = np.array([f.joints for f in played])
    frames = np.array([replay.at(t).joints for t in times[:: max(1, len(times) // 400)]])
    parents = chain_parents(log.layout)
    recorded = _bone_lengths(log.joints, parents)
    i0 = np.clip(np.searchsorted(log.times, times, side="right") - 1, 0, len(log) - 1)
    i1 = np.minimum(i0 + 1, len(log) - 1)
    lo = np.minimum(recorded[i0], recorded[i1])
    hi = np.maximum(recorded[i0], recorded[i1])
    lengths = _bone_lengths(chunk, parents)
    assert np.all(lengths >= lo - 0.1) and np.all(lengths <= hi + 0.1)
    np.testing.assert_allclose(frames, chunk[:: max(1, len(times) // 400)], rtol=0, atol=1e-9)


def test_the_hand_is_the_recordings_and_its_palm_never_flips(imported):
    log, side = imported["log"], imported["side"]
    assert log.header["hand_model"]["handedness"] == side
    info = loginfo.describe(log)
    assert info["hand_size"]["all_in_adult_range"], info["hand_size"]
    replay = Replay(log)
    times = replay.start + np.arange(int(replay.duration * REPLAY_HZ) + 1) / REPLAY_HZ
    grids = replay.grids_at(times)
    normals = palm_normal(grids, side)
    dots = np.einsum("ij,ij->i", normals[1:], normals[:-1])
    assert dots.min() > 0.5, f"the palm normal turns by {np.degrees(np.arccos(dots.min())):.0f}°"


def test_a_batch_job_deforms_a_sphere_in_front_of_the_palm(imported):
    log, out = imported["log"], imported["out"]
    grid = Replay(log).grids_at([log.times[0]])[0]
    surface = hs.HandSurface(hs.extend_grid(grid, 20.0))
    sign = HandModel(handedness=imported["side"]).palm_sign
    center = surface.palm_center + sign * 60.0 * surface.palm_normal
    vertices, faces = sample.uv_sphere(1500, center * MM, 45.0 * MM)
    mesh = out / "sphere.ply"
    write_ply(mesh, vertices, faces)
    jobs = batch.make_jobs([imported["path"]], mesh, out / "caches",
                           batch.BatchSettings(fps=30.0), strict=True)
    (result,) = batch.run_batch(jobs, quiet=True)
    assert result.ok, result.error
    figures = result.figures
    assert figures.mapped_fraction > 0.5, figures.line()
    assert 1.0 < figures.largest_mm < 200.0, figures.line()
    assert result.frames == int(np.floor((log.times[-1] - log.times[0]) * 30.0 + 1e-9)) + 1
