"""handsculpt batch cut into chunks of frames (--chunk-frames), on this machine: the plan, the
chunk runner and the stitcher the cluster uses too. A job cut anywhere, run in this process or
in two worker processes, interrupted and resumed (with the same or another cut), gives the
bytes of a run that is not cut: the PC2, every PLY, the manifest's figures."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from handsculpt import batch  # noqa: E402
from handsculpt.batch import files, plan  # noqa: E402
from handsculpt.batch.pc2 import PC2Writer, pc2_header  # noqa: E402

from test_batch import PYTHONPATH, sphere_in_front, write_take  # noqa: E402
from handsculpt.plyio import write_ply  # noqa: E402

SECONDS = 10.0         # 300 frames at 30 fps: past a grid block (run.GRID_CHUNK = 256)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("chunks")
    take = write_take(root / "take.hslog", SECONDS,
                      (("flat", 1.0), ("grasp", 3.0), ("cup", 6.0), ("fist", 9.0)))
    other = write_take(root / "other.hslog", 2.0, (("cup", 0.2), ("fist", 1.6)))
    vertices, faces = sphere_in_front(take, 800)
    mesh = root / "sphere.ply"
    write_ply(mesh, vertices, faces)
    whole = root / "whole"
    results = run([take, other], mesh, whole)
    assert all(r.ok for r in results), [r.error for r in results]
    assert [r.chunks for r in results] == [1, 1]
    return {"root": root, "take": take, "other": other, "mesh": mesh, "whole": whole,
            "n": len(vertices)}


def run(logs, mesh, out, *, n_jobs=1, chunk_frames=None, resume=False, **kw):
    settings = batch.BatchSettings(formats=kw.pop("formats", ("pc2", "ply")), **kw)
    jobs = batch.make_jobs(logs, mesh, out, settings)
    return batch.run_batch(jobs, n_jobs=n_jobs, resume=resume, quiet=True,
                           chunk_frames=chunk_frames)


def outputs(folder: Path) -> dict[str, bytes]:
    """Every file the run left, by name: the PC2s, the PLY frames; the manifests' checks."""
    found = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file() and path.suffix in (".pc2", ".ply"):
            found[str(path.relative_to(folder))] = path.read_bytes()
        elif path.is_file() and path.suffix == ".json":
            found[path.name] = json.dumps(json.loads(path.read_text())["checks"]).encode()
    return found


def assert_same_outputs(folder: Path, whole: Path) -> None:
    got, want = outputs(folder), outputs(whole)
    assert sorted(got) == sorted(want)
    different = [name for name in want if got[name] != want[name]]
    assert different == []
    assert not list(folder.glob("*.part*")) and not list(folder.glob(".*.lock"))


def test_chunk_ranges_cover_every_frame_once():
    assert plan.chunk_ranges(301, None) == [batch.Chunk(0, 301, True)]
    assert plan.chunk_ranges(301, 301) == [batch.Chunk(0, 301, True)]
    chunks = plan.chunk_ranges(301, 100)
    assert [(c.first, c.count, c.single) for c in chunks] == \
        [(0, 100, False), (100, 100, False), (200, 100, False), (300, 1, False)]
    for frames, size in ((1, 1), (7, 2), (1000, 256), (1001, 7)):
        cut = plan.chunk_ranges(frames, size)
        covered = np.concatenate([np.arange(c.first, c.end) for c in cut])
        np.testing.assert_array_equal(covered, np.arange(frames))


def test_chunks_write_their_frames_at_their_places_in_one_part(tmp_path):
    frames = [np.full((4, 3), k, dtype=np.float32) for k in range(5)]
    path = tmp_path / "part"
    later = PC2Writer(path, 4, 5, 0.0, first=2, frames=3)       # the later chunk first
    first = PC2Writer(path, 4, 5, 0.0, first=0, frames=2)
    for writer, mine in ((later, frames[2:]), (first, frames[:2])):
        for frame in mine:
            writer.write(frame)
        with pytest.raises(batch.BatchError, match=f"all {len(mine)} frames are already"):
            writer.write(frames[0])
        writer.close()
    assert path.read_bytes() == pc2_header(4, 5, 0.0) + b"".join(f.tobytes() for f in frames)
    # A chunk resumed after 1 of its 3 frames writes from its second on, truncating nothing.
    again = PC2Writer(path, 4, 5, 0.0, resume_frames=1, first=2, frames=3)
    again.write(frames[3] + 10)
    again.close()
    want = [*frames[:3], frames[3] + 10, frames[4]]
    assert path.read_bytes() == pc2_header(4, 5, 0.0) + b"".join(f.tobytes() for f in want)


@pytest.mark.parametrize("chunk_frames, n_jobs", [(100, 1), (37, 1), (64, 2)])
def test_a_job_cut_into_chunks_gives_the_bytes_of_one_not_cut(data, tmp_path, chunk_frames,
                                                              n_jobs):
    results = run([data["take"], data["other"]], data["mesh"], tmp_path, n_jobs=n_jobs,
                  chunk_frames=chunk_frames)
    assert all(r.ok for r in results), [r.error for r in results]
    assert [r.frames for r in results] == [300, 60]
    assert [r.chunks for r in results] == [-(-300 // chunk_frames), -(-60 // chunk_frames)]
    assert [r.frames_written for r in results] == [300, 60]
    assert [r.warnings for r in results] == [[], []]
    assert_same_outputs(tmp_path, data["whole"])
    whole = json.loads((data["whole"] / "take.json").read_text())["checks"]
    assert whole["largest_displacement_frame"] > 0 and whole["largest_displacement_mm"] > 1


def cli(*args, env=None):
    full_env = dict(os.environ, PYTHONPATH=PYTHONPATH, **(env or {}))
    return subprocess.run([sys.executable, "-m", "handsculpt", "batch", *map(str, args)],
                          env=full_env, cwd=Path(args[0]).parent, capture_output=True,
                          text=True, timeout=300)


def test_an_interrupted_chunked_run_resumes_to_the_same_bytes(data, tmp_path):
    """Killed in the first chunk, then (resumed) in the second: the third run keeps the first
    chunk whole from its sidecar, continues the second from its frames and writes the rest."""
    args = [data["take"], "--mesh", data["mesh"], "--out", tmp_path, "--format", "pc2", "ply",
            "--chunk-frames", "100"]
    cut = cli(*args, env={batch.STOP_AFTER_ENV: "40"})
    assert cut.returncode == batch.STOP_EXIT_CODE, cut.stderr
    assert json.loads((tmp_path / "take.pc2.part.json").read_text())["frames_done"] == 40
    again = cli(*args, "--resume", env={batch.STOP_AFTER_ENV: "70"})
    assert again.returncode == batch.STOP_EXIT_CODE, again.stderr
    first = json.loads((tmp_path / "take.pc2.part.json").read_text())
    assert first["complete"] and first["frames_done"] == 100
    second = json.loads((tmp_path / "take.pc2.part.100.json").read_text())
    assert second["frames_done"] == 70 and not second.get("complete")
    done = cli(*args, "--resume")
    assert done.returncode == 0, done.stderr
    assert "resumed at frame 170" in done.stderr, done.stderr     # 100 + 70 kept
    assert "3 chunks" in done.stderr
    whole = data["root"] / "whole-take"
    assert run([data["take"]], data["mesh"], whole)[0].ok
    assert_same_outputs(tmp_path, whole)


def test_a_resume_with_another_cut_keeps_what_fits_and_removes_the_rest(data, tmp_path):
    args = [data["take"], "--mesh", data["mesh"], "--out", tmp_path, "--chunk-frames", "50"]
    cut = cli(*args, env={batch.STOP_AFTER_ENV: "30"})
    assert cut.returncode == batch.STOP_EXIT_CODE, cut.stderr
    # The part from frame 0 (30 of its 50 frames) is good for a cut at 120 too.
    results = run([data["take"]], data["mesh"], tmp_path, chunk_frames=120, resume=True,
                  formats=("pc2",))
    assert results[0].ok, results[0].error
    assert results[0].resumed_from == 30 and results[0].frames_written == 270
    whole = data["whole"] / "take.pc2"
    assert (tmp_path / "take.pc2").read_bytes() == whole.read_bytes()
    assert not list(tmp_path.glob("*.part*"))


def test_stray_sidecars_of_another_cut_are_found(data, tmp_path):
    job = batch.make_jobs([data["take"]], data["mesh"], tmp_path, batch.BatchSettings())[0]
    for name in ("take.pc2.part", "take.pc2.part.json", "take.pc2.part.50.json",
                 "take.pc2.part.100.json", "take.pc2.part.120.json.tmp", "take.pc2",
                 "other.pc2.part.50.json", "take.pc2.part.x.json"):
        (tmp_path / name).write_bytes(b"")
    chunks = plan.chunk_ranges(300, 100)
    assert [p.name for p in files.stray_parts(job, chunks)] == \
        ["take.pc2.part.120.json.tmp", "take.pc2.part.50.json"]


def test_the_chunk_runner_and_the_stitcher_alone(data, tmp_path):
    """run_chunk writes a chunk's frames at their places in the job's part (the chunk from
    frame 0 the PC2 header too), the bytes of those frames in the uncut PC2; a chunk already
    complete is kept from its sidecar, without loading the mesh (with resume, or run again by
    the same run); stitch_job
    renames the part: that PC2."""
    from handsculpt.batch.outputs import StitchTask, stitch_job
    from handsculpt.batch.run import ChunkTask, forget, run_chunk

    settings = batch.BatchSettings(formats=("pc2",))
    job = batch.make_jobs([data["take"]], data["mesh"], tmp_path, settings)[0]
    job_plan = batch.plan_job(job, chunk_frames=128)
    assert [(c.first, c.count) for c in job_plan.chunks] == [(0, 128), (128, 128), (256, 44)]
    whole = (data["whole"] / "take.pc2").read_bytes()
    frame = 12 * data["n"]
    results = []
    for chunk in reversed(job_plan.chunks):             # any order
        task = ChunkTask(job=job, chunk=chunk, frames=job_plan.frames, start=job_plan.start,
                         end=job_plan.end, fingerprint=job_plan.fingerprint, run_id="run-1")
        result = run_chunk(task)
        assert result.ok, result.error
        assert (result.kept, result.written, result.vertices) == (0, chunk.count, data["n"])
        part = files.part_path(job).read_bytes()
        a, b = 32 + chunk.first * frame, 32 + chunk.end * frame
        assert part[a:b] == whole[a:b]
        assert (part[:32] == whole[:32]) == (chunk.first == 0)
        forget()                                        # no job prepared in this process
        again = run_chunk(task)                         # the same run: kept, nothing written
        assert again.ok and (again.kept, again.written) == (chunk.count, 0)
        assert again.figures == result.figures and "import_s" not in again.timings
        other = run_chunk(ChunkTask(**{**task.__dict__, "run_id": "run-2"}))
        assert other.ok and (other.kept, other.written) == (0, chunk.count)   # no --resume
        results.insert(0, other)
    assert [r.first for r in results] == [0, 128, 256]
    stitched = stitch_job(StitchTask(job_plan, results))
    assert stitched.ok, stitched.error
    assert (tmp_path / "take.pc2").read_bytes() == whole
    assert not list(tmp_path.glob("take.pc2.part*"))
    checks = json.loads((tmp_path / "take.json").read_text())["checks"]
    assert checks == json.loads((data["whole"] / "take.json").read_text())["checks"]


def test_a_part_short_inside_its_last_chunk_resumes_from_the_frames_on_disk(data, tmp_path):
    """Every chunk's sidecar says complete, but the part ends half-way through frame 250 (a
    disk that lost the tail): --resume keeps the first two chunks, continues the last from the
    50 frames really on disk (not the 100 its sidecar claims) and gives the uncut run's bytes."""
    from handsculpt.batch.run import ChunkTask, forget, run_chunk

    settings = batch.BatchSettings(formats=("pc2",))
    job = batch.make_jobs([data["take"]], data["mesh"], tmp_path, settings)[0]
    job_plan = batch.plan_job(job, chunk_frames=100)
    for chunk in job_plan.chunks:
        task = ChunkTask(job=job, chunk=chunk, frames=job_plan.frames, start=job_plan.start,
                         end=job_plan.end, fingerprint=job_plan.fingerprint, run_id="run-1")
        assert run_chunk(task).ok
    forget()
    frame = 12 * data["n"]
    os.truncate(files.part_path(job), 32 + 250 * frame + frame // 2)
    last = json.loads((tmp_path / "take.pc2.part.200.json").read_text())
    assert last["complete"] and last["frames_done"] == 100
    done = cli(data["take"], "--mesh", data["mesh"], "--out", tmp_path, "--chunk-frames", "100",
               "--resume")
    assert done.returncode == 0, done.stderr
    assert "holds 50 complete frames, its sidecar says 100; resumed after the complete ones" \
        in done.stderr, done.stderr
    assert "resumed at frame 250" in done.stderr and "3 chunks" in done.stderr
    assert (tmp_path / "take.pc2").read_bytes() == (data["whole"] / "take.pc2").read_bytes()
    assert not list(tmp_path.glob("*.part*"))
