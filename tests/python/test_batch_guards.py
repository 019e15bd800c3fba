"""handsculpt batch guards, with real bpy, real files and real processes: every numeric option
checked, plans that would explode refused before anything is written, one run at a time per
output folder (a flock that a SIGKILL does not leave stale), and --resume restarting or cutting
stale parts."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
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

MM = 0.001
PYTHONPATH = str(Path(hs.__file__).parent.parent)
# Guards against a hung child, not a measurement: every wait ends far sooner.
DEADLINE_S = 120.0


def write_take(path: Path, seconds: float = 1.0, stray: float | None = None) -> Path:
    """100 samples a second of a hand going flat -> grasp; stray: one more sample at that time."""
    glove = SimulatedGlove(sequence=[("flat", 0.3), ("grasp", 0.7)], loop=False)
    with LogWriter(path, sensors=22, rate_hz=100.0) as writer:
        for t in np.arange(0.0, seconds, 0.01):
            writer.write(float(t), glove.raw_at(float(t)))
        if stray is not None:
            writer.write(float(stray), glove.raw_at(seconds))
    return path


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("guards")
    take = write_take(root / "take.hslog")
    grid = Replay(take).grids_at([0.0])[0]
    surf = hs.HandSurface(hs.extend_grid(grid, 20.0))
    center = surf.palm_center + HandModel().palm_sign * 60.0 * surf.palm_normal
    vertices, faces = sample.uv_sphere(400, center * MM, 45.0 * MM)
    mesh = root / "sphere.ply"
    write_ply(mesh, vertices, faces)
    return {"root": root, "take": take, "mesh": mesh, "n": len(vertices),
            "triangles": len(faces)}


def run(logs, mesh, out, limits=None, resume=False, **kw):
    jobs = batch.make_jobs(logs, mesh, out, batch.BatchSettings(**kw), limits)
    return batch.run_batch(jobs, resume=resume, quiet=True)


def cli_args(*args):
    return [sys.executable, "-m", "handsculpt", "batch", *map(str, args)]


def cli(*args, env=None):
    """The command line in a subprocess, from the log's folder."""
    full_env = dict(os.environ, PYTHONPATH=PYTHONPATH, **(env or {}))
    return subprocess.run(cli_args(*args), env=full_env, cwd=Path(args[0]).parent,
                          capture_output=True, text=True, timeout=DEADLINE_S)


def size_text(n: int) -> str:
    return f"{n / 1e9:.1f} GB"


# ---------------------------------------------------------------------------------------------
# Numbers


def test_dc_in_the_palm_plane_is_refused_like_the_api(data, tmp_path):
    # The core refuses P_c in the palm's plane ...
    grid7 = hs.extend_grid(Replay(data["take"]).grids_at([0.0])[0], 20.0)
    surf = hs.HandSurface(grid7)
    with pytest.raises(ValueError, match="plane"):
        hs.bind(np.zeros((1, 3), np.float32), surf, hs.CentralProjection.from_palm(surf, 0.0))
    # ... and so does the batch, on the command line, before anything is written.
    out = tmp_path / "out"
    proc = cli(data["take"], "--mesh", data["mesh"], "--out", out, "--dc", "0")
    assert proc.returncode == 2, proc.stderr
    assert "usage: handsculpt batch" in proc.stderr
    assert "error: argument --dc: P_c would lie in" in proc.stderr and "got 0.0" in proc.stderr
    assert not out.exists()
    for dc in (0.0, 0.5, -0.999, 1e-300):
        with pytest.raises(ValueError, match="center_distance_mm: P_c would lie in"):
            batch.BatchSettings(center_distance_mm=dc)
    # d_c does not apply to the parallel mode or the earlier method; +-1 mm is allowed.
    assert batch.BatchSettings(mode="parallel", center_distance_mm=0.0).mode == "parallel"
    assert batch.BatchSettings(method="earlier", center_distance_mm=0.0).method == "earlier"
    assert batch.BatchSettings(center_distance_mm=-1.0).center_distance_mm == -1.0


@pytest.mark.parametrize("args, message", [
    (["--dc", "nan"], "argument --dc: expected a finite number, got 'nan'"),
    (["--dc", "-0.5"], "argument --dc: P_c would lie in"),
    (["--dc", "2e6"], "argument --dc: expected at most 1e+06 mm in size"),
    (["--fps", "0"], "argument --fps: expected a positive number, got 0.0"),
    (["--fps", "inf"], "argument --fps: expected a finite number, got 'inf'"),
    (["--fps", "fast"], "argument --fps: expected a number, got 'fast'"),
    (["--border", "-1"], "argument --border: expected >= 0, got -1.0"),
    (["--border", "1e30"], "argument --border: expected at most 1e+06 mm"),
    (["--alpha", "1.5"], "argument --alpha: expected a number in [0, 1], got 1.5"),
    (["--start", "nan"], "argument --start: expected a finite number"),
    (["--end=-inf"], "argument --end: expected a finite number"),
    (["--start", "1", "--end", "0.5"], "argument --end: expected a time at or after start"),
    (["--bind-time", "inf"], "argument --bind-time: expected a finite number"),
    (["--anchor", "0,0,0,0"], "argument --anchor: expected tx,ty,tz,scale (finite in float32"),
    (["--anchor", "0,0,0,1e-50"], "argument --anchor: expected tx,ty,tz,scale (finite in"),
    (["--anchor", "1e39,0,0,0.001"], "argument --anchor: expected tx,ty,tz,scale (finite in"),
    (["--anchor", "nan,0,0,0.001"], "argument --anchor: expected tx,ty,tz,scale (finite in"),
    (["--anchor", "1,2,3"], "argument --anchor: expected 4 numbers"),
    (["--jobs", "0"], "argument --jobs: expected a positive integer, got '0'"),
    (["--max-frames", "-5"], "argument --max-frames: expected a positive integer"),
    (["--max-gb", "0"], "argument --max-gb: expected a positive size in GB"),
    (["--max-gb", "nan"], "argument --max-gb: expected a finite number"),
])
def test_every_numeric_option_is_checked(data, tmp_path, capsys, args, message):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_:
        batch.main([str(data["take"]), "--mesh", str(data["mesh"]), "--out", str(out), *args])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "usage: handsculpt batch" in err and f"handsculpt batch: error: {message}" in err
    assert not out.exists()


def test_plan_limits_and_frame_count():
    with pytest.raises(ValueError, match="max_frames: expected a positive integer or None"):
        batch.PlanLimits(max_frames=0)
    with pytest.raises(ValueError, match="max_bytes"):
        batch.PlanLimits(max_bytes=1.5)
    assert batch.PlanLimits(max_frames=None).max_frames is None
    for start, end, fps in ((0.0, 0.99, 30.0), (0.2, 0.5, 60.0), (1.0, 1.0, 7.0)):
        assert batch.frame_count(start, end, fps) == len(batch.frame_times(start, end, fps))
    assert batch.frame_count(0.0, 100000.0, 30.0) == 3_000_001
    assert batch.frame_count(0.0, 1.0, 1e300) > 10**299        # counted, not allocated
    with pytest.raises(ValueError, match="overflows"):
        batch.frame_count(-1e308, 1e308, 30.0)


# ---------------------------------------------------------------------------------------------
# Plans that would explode


def test_a_stray_sample_is_refused_naming_it(data, tmp_path):
    """One sample at t = 100000 s: 3,000,001 frames; refused with the line of the sample, the
    planned frames and bytes and the options that would allow it, and nothing written."""
    n = data["n"]
    for name in ("stray.hslog", "stray.hslog.gz"):
        log = write_take(tmp_path / name, stray=100000.0)
        out = tmp_path / f"out-{name}"
        proc = cli(log, "--mesh", data["mesh"], "--out", out, "--format", "pc2", "ply")
        assert proc.returncode == 1, proc.stderr
        err = proc.stderr
        pc2 = 32 + 3_000_001 * 12 * n
        ply = 3_000_001 * (batch.PLY_HEADER_BYTES + 12 * n + 13 * data["triangles"])
        assert f"{log}: refused before writing anything: the plan is 3,000,001 frames " \
               f"(t = 0 .. 100000 s at --fps 30) of {n:,} vertices, {size_text(pc2 + ply)} " \
               f"(pc2 {size_text(pc2)}, ply {size_text(ply)}), over the limit of 1,000,000 " \
               f"frames" in err, err
        # Lines 2..101 are the 100 good samples, the stray one is line 102.
        assert "the samples at line 101 (t = 0.99 s) and line 102 (t = 100000 s) are 99999 s " \
               "apart; a stray timestamp?" in err, err
        allow = "--max-frames 3000001"
        if pc2 + ply > 100 * 10**9:                        # past the default --max-gb too
            allow += f" --max-gb {-(-(pc2 + ply) // 10**9)}"
        assert f"Narrow the range with --start / --end, or allow it with {allow}." in err
        assert not out.exists()


def test_the_allowing_options_and_a_huge_fps(data, tmp_path):
    log = write_take(tmp_path / "late.hslog", stray=40.0)          # 1201 frames at 30 fps
    n = data["n"]
    refused = run([log], data["mesh"], tmp_path / "a", batch.PlanLimits(max_frames=1000))
    assert not refused[0].ok and "the plan is 1,201 frames" in refused[0].error
    assert "line 102 (t = 40 s)" in refused[0].error and "--max-frames 1201" in refused[0].error
    assert not (tmp_path / "a").exists()
    small = run([log], data["mesh"], tmp_path / "a", batch.PlanLimits(max_bytes=10**6))
    assert not small[0].ok and "over the limit of 1.0 MB" in small[0].error
    assert "--max-gb 1" in small[0].error and "--max-frames" not in small[0].error
    allowed = run([log], data["mesh"], tmp_path / "a", batch.PlanLimits(max_frames=1201))
    assert allowed[0].ok, allowed[0].error
    header, frames = batch.read_pc2(tmp_path / "a" / "late.pc2")
    assert header["samples"] == 1201
    assert (tmp_path / "a" / "late.pc2").stat().st_size == allowed[0].planned_bytes == \
        32 + 1201 * 12 * n
    assert np.isfinite(frames).all()

    # A huge --fps on a one-second take, from the command line; then one past PC2's int32.
    proc = cli(data["take"], "--mesh", data["mesh"], "--out", tmp_path / "b", "--fps", "1e7")
    assert proc.returncode == 1
    assert "the plan is 9,900,001 frames (t = 0 .. 0.99 s at --fps 1e+07)" in proc.stderr
    assert "The log's 100 samples span t = 0 .. 0.99 s." in proc.stderr
    assert "--max-frames 9900001" in proc.stderr
    huge = run([data["take"]], data["mesh"], tmp_path / "b", fps=1e300)
    assert "about 10^299 frames" in huge[0].error
    assert "over the limit of PC2's 2,147,483,647 frames" in huge[0].error
    assert "allow it" not in huge[0].error
    # --end far past the log is named as the cause.
    late = run([data["take"]], data["mesh"], tmp_path / "b", end=1e6)
    assert "--end 1e+06 is 999999 s after the log's last sample (t = 0.99 s)" in late[0].error
    # Values whose product overflows: a clear message, no OverflowError.
    over = run([data["take"]], data["mesh"], tmp_path / "b", start=-1e308, end=1e308)
    assert "refused before writing anything: the range t = -1e+308 .. 1e+308 s at --fps 30 " \
        "has more frames than a float can count. --end 1e+308 is " in over[0].error
    frame = run([data["take"]], data["mesh"], tmp_path / "b", start=1e30, end=1e30, fps=1e10)
    assert "the PC2 start frame, start x fps = 1e+30 x 1e+10, does not fit" in frame[0].error
    assert not (tmp_path / "b").exists()


def test_planned_bytes_match_the_files(data, tmp_path):
    results = run([data["take"]], data["mesh"], tmp_path, formats=("pc2", "ply"))
    assert results[0].ok, results[0].error
    sizes = batch.planned_bytes(30, data["n"], data["triangles"], ("pc2", "ply"))
    assert (tmp_path / "take.pc2").stat().st_size == sizes["pc2"]
    plys = sorted((tmp_path / "take_ply").glob("*.ply"))
    actual = sum(p.stat().st_size for p in plys)
    assert len(plys) == 30 and actual <= sizes["ply"] < actual + 30 * batch.PLY_HEADER_BYTES
    assert set(batch.planned_bytes(3, 10, 4, ("pc2", "abc", "usd"))) == {"pc2", "abc", "usd"}


def test_not_enough_disk_space_is_refused(data, tmp_path):
    """A plan twice the free space of the real disk, past no limit: refused, nothing written."""
    free = shutil.disk_usage(tmp_path).free
    frames = 2 * free // (12 * data["n"]) + 1
    if frames > batch.PC2_MAX_SAMPLES:
        pytest.skip("this disk is too big for a PC2 that outgrows it")
    fps = frames / 0.99
    out = tmp_path / "out"
    results = run([data["take"]], data["mesh"], out,
                  batch.PlanLimits(max_frames=None, max_bytes=None), fps=fps)
    assert not results[0].ok
    assert f"{out}: not enough free disk space for take: its outputs need" in results[0].error
    assert "free (refused before writing anything)" in results[0].error
    assert not out.exists()


# ---------------------------------------------------------------------------------------------
# One run at a time


def wait_for(predicate, proc: subprocess.Popen):
    deadline = time.monotonic() + DEADLINE_S
    while not predicate():
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else proc.returncode
        assert time.monotonic() < deadline, "the child never got there"
        time.sleep(0.05)


def sidecar_frames(path: Path) -> int:
    try:
        return json.loads(path.read_text())["frames_done"]
    except (OSError, ValueError, KeyError):
        return -1


def test_a_second_run_is_refused_and_a_killed_run_leaves_no_stale_lock(data, tmp_path):
    full = run([data["take"]], data["mesh"], tmp_path / "full")
    assert full[0].ok, full[0].error
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=PYTHONPATH, **{batch.PAUSE_AFTER_ENV: "4"})
    first = subprocess.Popen(cli_args(data["take"], "--mesh", data["mesh"], "--out", out),
                             env=env, cwd=tmp_path, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: sidecar_frames(out / "take.pc2.part.json") == 4, first)
        second = cli(data["take"], "--mesh", data["mesh"], "--out", out, "--resume")
        assert second.returncode == 1
        assert f"handsculpt batch: error: {out}: in use by another run (pid {first.pid}, " \
               f"host {socket.gethostname()}, since " in second.stderr, second.stderr
        assert "wait for it to end or choose another --out" in second.stderr
        assert sidecar_frames(out / "take.pc2.part.json") == 4     # the second touched nothing
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=DEADLINE_S)
        first.stderr.close()
    assert first.returncode == -signal.SIGKILL
    assert json.loads((out / batch.LOCK_NAME).read_text())["pid"] == first.pid  # left behind
    third = cli(data["take"], "--mesh", data["mesh"], "--out", out, "--resume")
    assert third.returncode == 0, third.stderr
    assert "resumed at frame 4" in third.stderr
    assert (out / "take.pc2").read_bytes() == (tmp_path / "full" / "take.pc2").read_bytes()
    assert not list(out.glob(".*lock")) and not list(out.glob("*.part*"))


def test_runs_started_together_never_race(data, tmp_path):
    """Three runs started at once on one folder: each finishes or is refused as in use (which
    depends on timing), none fails otherwise, and they leave one good cache and nothing else."""
    reference = run([data["take"]], data["mesh"], tmp_path / "ref")
    assert reference[0].ok
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=PYTHONPATH)
    procs = [subprocess.Popen(cli_args(data["take"], "--mesh", data["mesh"], "--out", out,
                                       "--overwrite"),
                              env=env, cwd=tmp_path, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True) for _ in range(3)]
    errors = [p.communicate(timeout=DEADLINE_S)[1] for p in procs]
    codes = [p.returncode for p in procs]
    assert 0 in codes, errors
    for code, err in zip(codes, errors, strict=True):
        # Refused: the holder is named, or (caught between taking the lock and writing its pid)
        # said not to have named itself yet.
        refused = "in use by another run (pid " in err or \
            "in use by another run (it has not written its pid and host yet)" in err
        assert code == 0 or (code == 1 and refused), err
    assert (out / "take.pc2").read_bytes() == (tmp_path / "ref" / "take.pc2").read_bytes()
    assert sorted(p.name for p in out.iterdir()) == ["take.json", "take.pc2"]


HOLDER = f"""
import sys, time
from handsculpt.batch import OutputLock
lock = OutputLock(sys.argv[1], *sys.argv[2:]).acquire()
print("locked", flush=True)
time.sleep({DEADLINE_S})
"""


def hold_lock(folder: Path, *name: str) -> subprocess.Popen:
    """Another process holding an OutputLock (folder, or one job's with name)."""
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder), *name],
                            env=dict(os.environ, PYTHONPATH=PYTHONPATH),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert line == "locked\n", proc.stderr.read()
    return proc


def kill(proc: subprocess.Popen) -> None:
    proc.kill()
    proc.wait(timeout=DEADLINE_S)
    proc.stdout.close()
    proc.stderr.close()


def test_the_lock_against_another_process(data, tmp_path):
    out = tmp_path / "out"
    holder = hold_lock(out)
    try:
        with pytest.raises(batch.BatchError, match=rf"in use by another run \(pid {holder.pid}, "):
            run([data["take"]], data["mesh"], out)
        with pytest.raises(batch.BatchError, match="in use by another run"):
            batch.OutputLock(out).acquire()
        assert not (out / "take.pc2.part").exists()
    finally:
        kill(holder)
    # SIGKILLed: its file is still there, its flock is not.
    assert (out / batch.LOCK_NAME).exists()
    with batch.OutputLock(out) as lock:
        info = json.loads(lock.path.read_text())
        assert info["pid"] == os.getpid() and info["host"] == socket.gethostname()
    assert not (out / batch.LOCK_NAME).exists()
    # A job's own lock (a worker left running by a killed parent holds it): that job fails,
    # named, and the others run.
    other = write_take(tmp_path / "other.hslog", 0.5)
    holder = hold_lock(out, ".take.lock")
    try:
        results = run([data["take"], other], data["mesh"], out)
    finally:
        kill(holder)
    assert not results[0].ok and f"{out} (job take): in use by another run (pid " \
        f"{holder.pid}, " in results[0].error
    assert results[1].ok, results[1].error
    assert run([data["take"]], data["mesh"], out)[0].ok


def test_an_output_folder_that_cannot_be_one(data, tmp_path):
    taken = tmp_path / "a-file"
    taken.write_text("not a folder")
    proc = cli(data["take"], "--mesh", data["mesh"], "--out", taken)
    assert proc.returncode == 1
    assert f"handsculpt batch: error: {taken}: cannot be an output folder (File exists)" in \
        proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and taken.read_text() == "not a folder"
    with pytest.raises(batch.BatchError, match=r"below: cannot be an output folder \(Not a "):
        run([data["take"]], data["mesh"], taken / "below")


def test_a_refused_run_removes_the_folder_it_made(data, tmp_path):
    out = tmp_path / "new" / "out"
    results = run([data["take"]], data["mesh"], out, batch.PlanLimits(max_frames=10))
    assert not results[0].ok and "the plan is 30 frames" in results[0].error
    assert not out.exists()
    (tmp_path / "kept").mkdir()
    run([data["take"]], data["mesh"], tmp_path / "kept", batch.PlanLimits(max_frames=10))
    assert (tmp_path / "kept").is_dir() and not list((tmp_path / "kept").iterdir())


# ---------------------------------------------------------------------------------------------
# --resume and stale parts (a settings change and a part shorter than its sidecar: test_batch.py)


def cut_run(data, out: Path, after: int, *args) -> None:
    """A run that dies (os._exit) after `after` frames, leaving take.pc2.part and its sidecar."""
    proc = cli(data["take"], "--mesh", data["mesh"], "--out", out, *args,
               env={batch.STOP_AFTER_ENV: str(after)})
    assert proc.returncode == batch.STOP_EXIT_CODE, proc.stderr
    assert sidecar_frames(out / "take.pc2.part.json") == after


def test_resume_cleans_leftovers_and_restarts_broken_parts(data, tmp_path):
    full = run([data["take"]], data["mesh"], tmp_path / "full")
    expected = (tmp_path / "full" / "take.pc2").read_bytes()
    out = tmp_path / "out"
    sidecar = out / "take.pc2.part.json"

    # Leftover .tmp files of an interrupted JSON write: removed; the part itself is good.
    cut_run(data, out, 9)
    (out / "take.pc2.part.json.tmp").write_text('{"frames_do')
    (out / "take.json.tmp").write_text("")
    results = run([data["take"]], data["mesh"], out, resume=True)
    assert results[0].ok and results[0].resumed_from == 9, results[0].error
    assert sum("left over by an interrupted run, removed" in w for w in results[0].warnings) == 2
    assert not list(out.glob("*.tmp")) and (out / "take.pc2").read_bytes() == expected

    # A sidecar that is not JSON, or whose count is not a count; a part whose header is not
    # this job's (here: another vertex count): each restarted from frame 0.
    def breaks_sidecar():
        sidecar.write_text("{ not json")

    def breaks_count():
        sidecar.write_text(json.dumps(dict(json.loads(sidecar.read_text()), frames_done="9")))

    def breaks_header():
        with open(out / "take.pc2.part", "r+b") as f:
            f.seek(16)
            f.write((data["n"] + 1).to_bytes(4, "little"))

    for damage, reason in ((breaks_sidecar, "no readable sidecar"),
                           (breaks_count, "no readable sidecar"),
                           (breaks_header, "its PC2 header is not this job's")):
        shutil.rmtree(out)
        cut_run(data, out, 9)
        damage()
        results = run([data["take"]], data["mesh"], out, resume=True)
        assert results[0].ok, results[0].error
        assert results[0].resumed_from == 0 and results[0].frames_written == 30
        assert any(reason in w and "restarted from frame 0" in w for w in results[0].warnings)
        assert (out / "take.pc2").read_bytes() == expected
    assert full[0].ok
