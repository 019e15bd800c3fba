"""handsculpt batch: glove logs -> PC2 point caches (and PLY, .blend) with real bpy and real files.

The expected frames are computed here independently from the core (hs.bind / hs.deform) and the
log's grids, not through handsculpt.blender."""

from __future__ import annotations

import gzip
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import handsculpt as hs  # noqa: E402
from handsculpt import batch, sample  # noqa: E402
from handsculpt.devices.simulated import SimulatedGlove  # noqa: E402
from handsculpt.hand import HandModel  # noqa: E402
from handsculpt.logs import LogWriter, Replay  # noqa: E402
from handsculpt.plyio import write_ply  # noqa: E402

MM = 0.001            # the default anchor: hand mm -> metres, at the origin
FPS = 30.0
BORDER = 20.0
DC = 250.0
PYTHONPATH = str(Path(hs.__file__).parent.parent)


def write_take(path: Path, seconds: float = 1.0, sequence=(("flat", 0.3), ("grasp", 0.7))):
    glove = SimulatedGlove(sequence=list(sequence), loop=False)
    with LogWriter(path, sensors=22, rate_hz=100.0) as writer:
        for t in np.arange(0.0, seconds, 0.01):
            writer.write(float(t), glove.raw_at(float(t)))
    return path


def sphere_in_front(log_path: Path, n: int = 1500):
    """A sphere (metres) over the palm of the log's first hand, between the hand and P_c."""
    grid = Replay(log_path).grids_at([0.0])[0]
    surf = hs.HandSurface(hs.extend_grid(grid, BORDER))
    center = surf.palm_center + HandModel().palm_sign * 60.0 * surf.palm_normal
    return sample.uv_sphere(n, center * MM, 45.0 * MM)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("batch")
    take = write_take(root / "take.hslog")
    other = write_take(root / "other.hslog.gz", 0.8, (("cup", 0.2), ("fist", 0.6)))
    vertices, faces = sphere_in_front(take)
    mesh = root / "sphere.ply"
    write_ply(mesh, vertices, faces)
    return {"root": root, "take": take, "other": other, "mesh": mesh,
            "vertices": vertices.astype(np.float32), "faces": faces}


def run(jobs_logs, mesh, out, quiet=True, overwrite=False, **kw):
    settings = batch.BatchSettings(**kw)
    jobs = batch.make_jobs(jobs_logs, mesh, out, settings)
    return batch.run_batch(jobs, quiet=quiet, overwrite=overwrite)


def cli(*args, env=None):
    """The command line in a subprocess, from a neutral folder (importing bpy here may have
    changed this process's working directory)."""
    full_env = dict(os.environ, PYTHONPATH=PYTHONPATH, **(env or {}))
    return subprocess.run([sys.executable, "-m", "handsculpt", "batch", *map(str, args)],
                          env=full_env, cwd=Path(args[0]).parent, capture_output=True,
                          text=True, timeout=120)


def expected_frames(log_path: Path, rest: np.ndarray, mode="central", shift=None):
    """The core, independently: bind in local (= world: the object is at the origin) space to the
    hand at the first frame, P_c d_c along the palm-side normal, then deform every frame. shift
    (metres) moves the rest positions and the hand together (the binding in a shifted space)."""
    if shift is not None:
        rest = (np.asarray(rest, np.float64) + shift).astype(np.float32)
    replay = Replay(log_path)
    times = replay.start + np.arange(int(np.floor(replay.duration * FPS + 1e-9)) + 1) / FPS
    grids = replay.grids_at(times)
    sign = HandModel().palm_sign
    offset = np.zeros(3) if shift is None else np.asarray(shift, np.float64)
    grid7_mm = hs.extend_grid(grids[0], BORDER)
    u, v = hs.chord_parameters(grid7_mm * MM)
    surf = hs.HandSurface(grid7_mm * MM + offset, u, v)
    hand = hs.HandSurface(grid7_mm, u, v)
    if mode == "central":
        proj = hs.CentralProjection((hand.palm_center + DC * sign * hand.palm_normal) * MM + offset)
    else:
        proj = hs.ParallelProjection(-sign * hand.palm_normal)
    binding = hs.bind(rest, surf, proj, refine=True, ramp="linear")
    frames = []
    for grid in grids:
        surf.refit(hs.extend_grid(grid, BORDER) * MM + offset)
        frames.append(hs.deform(binding, rest, surf, proj))
    return np.array(frames), binding


# ---------------------------------------------------------------------------------------------


def test_pc2_header_frames_and_core(data, tmp_path):
    results = run([data["take"]], data["mesh"], tmp_path, formats=("pc2", "ply"))
    assert results[0].ok, results[0].error
    header, frames = batch.read_pc2(tmp_path / "take.pc2")
    raw = (tmp_path / "take.pc2").read_bytes()
    assert raw[:12] == b"POINTCACHE2\0"
    n = len(data["vertices"])
    assert header == {"version": 1, "points": n, "start_frame": 0.0, "sample_rate": 1.0,
                      "samples": 30}
    assert len(raw) == 32 + 30 * n * 12
    expected, binding = expected_frames(data["take"], data["vertices"])
    assert binding.mapped_count > n // 4
    np.testing.assert_allclose(frames, expected, atol=2e-6)
    np.testing.assert_allclose(frames[0], data["vertices"], atol=2e-6)   # exact bind pose
    assert np.abs(frames[-1] - data["vertices"]).max() > 5e-3            # the grasp moved it
    plys = sorted((tmp_path / "take_ply").glob("*.ply"))
    assert len(plys) == 30 and plys[7].name == "take_00007.ply"
    body = plys[7].read_bytes()
    start = body.index(b"end_header\n") + len(b"end_header\n")
    xyz = np.frombuffer(body[start:start + n * 12], dtype="<f4").reshape(n, 3)
    np.testing.assert_array_equal(xyz, frames[7])
    assert not list(tmp_path.glob("*.part*"))


def test_parallel_mode_and_settings(data, tmp_path):
    results = run([data["take"]], data["mesh"], tmp_path, mode="parallel")
    assert results[0].ok, results[0].error
    _, frames = batch.read_pc2(tmp_path / "take.pc2")
    expected, _ = expected_frames(data["take"], data["vertices"], mode="parallel")
    np.testing.assert_allclose(frames, expected, atol=2e-6)
    with pytest.raises(ValueError, match="ramp"):
        batch.BatchSettings(ramp="steep")
    with pytest.raises(ValueError, match="format"):
        batch.BatchSettings(formats=("fbx",))
    assert batch.BatchSettings(formats=("blend",)).formats == ("pc2", "blend")


def test_mesh_cache_modifier_plays_it_back(data, tmp_path):
    results = run([data["take"]], data["mesh"], tmp_path, formats=("blend",))
    assert results[0].ok, results[0].error
    _, frames = batch.read_pc2(tmp_path / "take.pc2")
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "take.blend"))
    obj = next(o for o in bpy.data.objects if o.type == "MESH")
    mod = obj.modifiers[-1]
    assert mod.type == "MESH_CACHE" and mod.cache_format == "PC2"
    assert bpy.path.abspath(mod.filepath) == str(tmp_path / "take.pc2")
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, 30)
    for k in (0, 11, 29):
        scene.frame_set(k + 1)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        mesh = obj.evaluated_get(depsgraph).to_mesh()
        co = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", co)
        obj.evaluated_get(depsgraph).to_mesh_clear()
        np.testing.assert_allclose(co.reshape(-1, 3), frames[k], atol=1e-6)
    bpy.ops.wm.read_factory_settings(use_empty=True)


def assert_same_but_grazing(frames: np.ndarray, expected: np.ndarray) -> None:
    """The same deformation computed through other transforms: equal up to rounding, but for the
    odd ray that grazes a fold of the hand, where which of two near-tangent crossings comes first
    can change with the float32 rounding of the coordinates (here 1 vertex of 1,510, at a border
    weight of 0.33, 0.07 mm apart)."""
    error = np.abs(frames - expected).max(axis=(0, 2))
    assert np.mean(error <= 3e-6) >= 0.999 and error.max() <= 1e-4, np.sort(error)[-5:]


def test_blend_input_with_anchor(data, tmp_path):
    """A .blend with the object moved and a HandSculpt anchor: the anchor is taken from the file,
    the cache is in the object's local space."""
    import handsculpt.blender as hsb

    bpy.ops.wm.read_factory_settings(use_empty=True)
    mesh = bpy.data.meshes.new("Ball")
    v, f = data["vertices"], data["faces"]
    mesh.from_pydata((v - [0.01, 0.0, 0.0]).tolist(), [], f.tolist())
    obj = bpy.data.objects.new("Ball", mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = (0.01, 0.0, 0.0)
    bpy.data.objects.new("Other", bpy.data.meshes.new("Other"))
    hsb.ensure_anchor()
    blend = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    out = tmp_path / "out"
    results = run([data["take"]], blend, out, object_name="Ball")
    assert results[0].ok, results[0].error
    _, frames = batch.read_pc2(out / "take.pc2")
    expected, _ = expected_frames(data["take"], data["vertices"])
    assert_same_but_grazing(frames + [0.01, 0.0, 0.0], expected)
    # --anchor overrides the file's: the hand moved with the object, local space as before.
    results = run([data["take"]], blend, out, object_name="Ball", anchor=(0.01, 0.0, 0.0, MM),
                  overwrite=True)
    assert results[0].ok, results[0].error
    _, frames = batch.read_pc2(out / "take.pc2")
    local = (data["vertices"] - [0.01, 0.0, 0.0]).astype(np.float32)
    assert_same_but_grazing(frames, expected_frames(data["take"], local)[0])
    bpy.ops.wm.read_factory_settings(use_empty=True)


def test_cli_jobs_identical_bad_log_and_progress(data, tmp_path):
    bad = tmp_path / "bad.hslog"
    lines = data["take"].read_text().splitlines(keepends=True)
    lines[5] = "0.05 zz\n"
    bad.write_text("".join(lines))
    logs = [data["take"], data["other"], bad]
    one = cli(*logs, "--mesh", data["mesh"], "--out", tmp_path / "j1", "--jobs", "1")
    two = cli(*logs, "--mesh", data["mesh"], "--out", tmp_path / "j2", "--jobs", "2")
    for proc in (one, two):
        assert proc.returncode == 1, proc.stderr
        assert f"{bad}, line 6: " in proc.stderr and "1 of 3 jobs failed" in proc.stderr
        assert "frames/s" in proc.stderr and "ETA" in proc.stderr
    for name in ("take", "other"):
        a = (tmp_path / "j1" / f"{name}.pc2").read_bytes()
        assert a == (tmp_path / "j2" / f"{name}.pc2").read_bytes()
        assert len(a) == 32 + batch.read_pc2(tmp_path / "j1" / f"{name}.pc2")[0]["samples"] * \
            len(data["vertices"]) * 12
    assert not (tmp_path / "j1" / "bad.pc2").exists()
    ok = cli(data["take"], "--mesh", data["mesh"], "--out", tmp_path / "j3", "--fps", "60",
             "--start", "0.2", "--end", "0.5", "--quiet")
    assert ok.returncode == 0, ok.stderr
    header, _ = batch.read_pc2(tmp_path / "j3" / "take.pc2")
    assert header["samples"] == 19 and header["start_frame"] == pytest.approx(12.0)


def test_resume_is_byte_identical(data, tmp_path):
    args = (data["take"], data["other"], "--mesh", data["mesh"], "--format", "pc2", "ply")
    full = cli(*args, "--out", tmp_path / "full")
    assert full.returncode == 0, full.stderr
    cut = cli(*args, "--out", tmp_path / "cut", env={batch.STOP_AFTER_ENV: "7"})
    assert cut.returncode == batch.STOP_EXIT_CODE
    assert (tmp_path / "cut" / "take.pc2.part").exists()
    assert not (tmp_path / "cut" / "take.pc2").exists()
    # The sidecar says 7 frames; garbage after them (a half-written frame) is cut off.
    with open(tmp_path / "cut" / "take.pc2.part", "ab") as f:
        f.write(b"\x01" * 1000)
    resumed = cli(*args, "--out", tmp_path / "cut", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert "resumed at frame 7" in resumed.stderr
    for name in ("take", "other"):
        assert (tmp_path / "cut" / f"{name}.pc2").read_bytes() == \
            (tmp_path / "full" / f"{name}.pc2").read_bytes()
    assert not list((tmp_path / "cut").glob("*.part*"))
    again = cli(*args, "--out", tmp_path / "cut", "--resume")
    assert again.returncode == 0 and again.stderr.count("already complete") == 2


def test_truncated_log_and_broken_mesh(data, tmp_path):
    trunc = tmp_path / "trunc.hslog.gz"
    raw = gzip.compress(data["take"].read_bytes())
    trunc.write_bytes(raw[: len(raw) * 2 // 3])
    results = run([trunc, data["take"]], data["mesh"], tmp_path / "t")
    assert all(r.ok for r in results), [r.error for r in results]
    assert any("truncated" in w for w in results[0].warnings)
    header, _ = batch.read_pc2(tmp_path / "t" / "trunc.pc2")
    assert 0 < header["samples"] < 30

    broken = tmp_path / "broken.ply"
    broken.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 100\n"
                       b"property float x\nend_header\n\x00\x01")
    results = run([data["take"], data["other"]], broken, tmp_path / "b")
    assert not any(r.ok for r in results)
    assert all(str(broken) in r.error for r in results), [r.error for r in results]
    missing = run([data["take"]], tmp_path / "nope.obj", tmp_path / "b")
    assert "no such mesh file" in missing[0].error
    wrong = run([data["take"]], data["mesh"], tmp_path / "b", object_name="Nope")
    assert "'Nope'" in wrong[0].error
    proc = cli(data["take"], "--mesh", broken, "--out", tmp_path / "c")
    assert proc.returncode == 1 and str(broken) in proc.stderr


def expected_earlier_frames(log_path: Path, rest: np.ndarray, alpha: float):
    """The earlier method (paper §2) in the core, independently: bind in local (= world) space
    to the hand at the first frame, then deform every frame with alpha."""
    replay = Replay(log_path)
    times = replay.start + np.arange(int(np.floor(replay.duration * FPS + 1e-9)) + 1) / FPS
    grids = replay.grids_at(times)
    binding = hs.bind_earlier(rest, hs.extend_grid(grids[0], BORDER) * MM)
    frames = [hs.deform_earlier(binding, rest, hs.extend_grid(grid, BORDER) * MM, alpha=alpha)
              for grid in grids]
    return np.array(frames), binding


def test_earlier_method_from_the_command_line(data, tmp_path):
    args = (data["take"], "--mesh", data["mesh"], "--out", tmp_path)
    proc = cli(*args, "--method", "earlier", "--alpha", "0.25", "--quiet")
    assert proc.returncode == 0, proc.stderr
    _, frames = batch.read_pc2(tmp_path / "take.pc2")
    expected, binding = expected_earlier_frames(data["take"], data["vertices"], 0.25)
    assert binding.mapped_count > len(data["vertices"]) // 4
    np.testing.assert_allclose(frames, expected, atol=2e-6)
    assert np.abs(frames[-1] - data["vertices"]).max() > 5e-3            # the grasp moved it
    ray, _ = expected_frames(data["take"], data["vertices"])
    assert np.abs(frames[-1] - ray[-1]).max() > 1e-4                    # not the ray method
    # The method and alpha are part of the resume fingerprint: another alpha is redone.
    again = cli(*args, "--method", "earlier", "--alpha", "0.25", "--resume")
    assert again.returncode == 0 and "already complete" in again.stderr
    other = cli(*args, "--method", "earlier", "--alpha", "1.0", "--resume")
    assert other.returncode == 0 and "already complete" not in other.stderr
    _, frames = batch.read_pc2(tmp_path / "take.pc2")
    np.testing.assert_allclose(frames, expected_earlier_frames(data["take"], data["vertices"],
                                                               1.0)[0], atol=2e-6)
    ray_run = cli(*args, "--resume")
    assert ray_run.returncode == 0 and "already complete" not in ray_run.stderr
    np.testing.assert_allclose(batch.read_pc2(tmp_path / "take.pc2")[1], ray, atol=2e-6)
    bad = cli(*args, "--method", "earlier", "--alpha", "2")
    assert bad.returncode == 2 and "alpha" in bad.stderr
    with pytest.raises(ValueError, match="method"):
        batch.BatchSettings(method="bezier")


def cut_part(data, out: Path, after: int, *args) -> np.ndarray:
    """A CLI run that dies after `after` frames; returns the complete frames of its .part."""
    proc = cli(data["take"], "--mesh", data["mesh"], "--out", out, *args,
               env={batch.STOP_AFTER_ENV: str(after)})
    assert proc.returncode == batch.STOP_EXIT_CODE, proc.stderr
    n = len(data["vertices"])
    body = (out / "take.pc2.part").read_bytes()[32:]
    assert len(body) == after * n * 12
    return np.frombuffer(body, dtype="<f4").reshape(after, n, 3)


def resume(data, out: Path, **kw) -> batch.JobResult:
    jobs = batch.make_jobs([data["take"]], data["mesh"], out, batch.BatchSettings(**kw))
    result = batch.run_batch(jobs, resume=True, quiet=True)[0]
    assert result.ok, result.error
    return result


def test_resume_after_a_settings_change_starts_again(data, tmp_path):
    """A part written with d_c = 250 is not continued by a resume with d_c = 200: its sidecar's
    fingerprint is another run's, so every frame is computed again."""
    expected, _ = expected_frames(data["take"], data["vertices"])       # d_c = DC = 250
    stale = cut_part(data, tmp_path, 20, "--dc", "200")
    assert np.abs(stale - expected[:20]).max() > 1e-4                   # the d_c shows
    result = resume(data, tmp_path, center_distance_mm=DC)
    assert result.resumed_from == 0 and result.frames_written == 30
    assert any("fingerprint is not this run's" in w for w in result.warnings), result.warnings
    _, frames = batch.read_pc2(tmp_path / "take.pc2")
    np.testing.assert_allclose(frames, expected, atol=2e-6)


def test_resume_of_a_part_shorter_than_its_sidecar(data, tmp_path):
    """The sidecar says 20 frames, the part holds 12 and a half: the resume keeps the 12 and
    computes the rest; the cache is byte-identical to an uninterrupted run's."""
    full = cli(data["take"], "--mesh", data["mesh"], "--out", tmp_path / "full")
    assert full.returncode == 0, full.stderr
    out = tmp_path / "cut"
    cut_part(data, out, 20)
    frame = 12 * len(data["vertices"])
    os.truncate(out / "take.pc2.part", 32 + 12 * frame + frame // 2)
    result = resume(data, out)
    assert result.resumed_from == 12 and result.frames_written == 18
    assert any("holds 12 complete frames, its sidecar says 20" in w for w in result.warnings)
    assert (out / "take.pc2").read_bytes() == (tmp_path / "full" / "take.pc2").read_bytes()
    _, frames = batch.read_pc2(out / "take.pc2")
    np.testing.assert_allclose(frames, expected_frames(data["take"], data["vertices"])[0],
                               atol=2e-6)
