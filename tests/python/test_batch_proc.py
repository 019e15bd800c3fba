"""handsculpt batch and worker as processes, with real subprocesses and signals: the workers of
--jobs N die with their parent (SIGKILL included, multiprocessing's resource tracker with them),
Ctrl-C is one line and exit status 130, a scheduler address that is not one is refused at once
(exit 2) and one where nothing answers fails in bounded time (exit 1), a worker's bad
--local-directory is refused (exit 2), and a --bind-time outside the log is refused naming the
log's range (exit 2)."""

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

import pytest

bpy = pytest.importorskip("bpy")

from handsculpt import batch  # noqa: E402
from handsculpt.batch import argtypes, cli as batch_cli, schedule  # noqa: E402
from handsculpt.batch.environment import SCHEDULER_ENV  # noqa: E402
from handsculpt.plyio import write_ply  # noqa: E402

from conftest import default_sigint  # noqa: E402
from test_batch import PYTHONPATH, sphere_in_front, write_take  # noqa: E402
from polling import wait_until  # noqa: E402

# Guards against a hung child, not a measurement: every wait ends far sooner.
DEADLINE_S = 120.0
# The bound: no child of a SIGKILLed run is left after this.
ORPHAN_S = 5.0


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("proc")
    take = write_take(root / "take.hslog")
    other = root / "other.hslog"
    shutil.copyfile(take, other)
    vertices, faces = sphere_in_front(take, 300)
    mesh = root / "sphere.ply"
    write_ply(mesh, vertices, faces)
    return {"root": root, "take": take, "other": other, "mesh": mesh}


def env(**extra) -> dict:
    full = dict(os.environ, PYTHONPATH=PYTHONPATH, **extra)
    full.pop(SCHEDULER_ENV, None)
    full.update(extra)
    return full


def command(*args) -> list[str]:
    return [sys.executable, "-m", "handsculpt", *map(str, args)]


def cli(*args, extra_env=None, timeout=DEADLINE_S, cwd=None):
    return subprocess.run(command(*args), env=env(**(extra_env or {})), cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def sidecar_frames(path: Path) -> int:
    try:
        return json.loads(path.read_text())["frames_done"]
    except (OSError, ValueError, KeyError):
        return -1


def children(pid: int) -> dict[int, str]:
    """{pid: command line} of every process below pid (Linux's /proc)."""
    parents: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        parents[int(entry)] = int(stat.rpartition(")")[2].split()[1])
    found, todo = {}, [pid]
    while todo:
        here = todo.pop()
        for child, parent in parents.items():
            if parent == here and child not in found:
                try:
                    found[child] = Path(f"/proc/{child}/cmdline").read_bytes() \
                        .replace(b"\0", b" ").decode(errors="replace")
                except OSError:
                    found[child] = "?"
                todo.append(child)
    return found


def alive(pid: int) -> bool:
    """pid is a process that is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return False
    return state != "Z"


def paused_run(data, out: Path, jobs: int, once: Path | None = None,
               **extra) -> subprocess.Popen:
    """batch on both logs with --jobs jobs, every chunk pausing 4 frames in (PAUSE_AFTER_ENV),
    returned once both are paused; with once (PAUSE_ONCE_ENV), only the first chunk to get
    there pauses, returned once the other job is done (its worker then waits, idle). Its own
    session, so that a signal to its group is a terminal's Ctrl-C."""
    if once is not None:
        extra[batch.PAUSE_ONCE_ENV] = str(once)
    proc = subprocess.Popen(
        command("batch", data["take"], data["other"], "--mesh", data["mesh"], "--out", out,
                "--jobs", jobs),
        env=env(**{batch.PAUSE_AFTER_ENV: "4"}, **extra), stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=default_sigint)
    names = ("take", "other") if jobs > 1 else ("take",)
    if once is None:
        there = lambda: all(sidecar_frames(out / f"{n}.pc2.part.json") == 4 for n in names)  # noqa: E731
    else:
        there = lambda: once.exists() and any((out / f"{n}.pc2").exists() for n in names)  # noqa: E731
    ok = wait_until(lambda: proc.poll() is not None or there(), DEADLINE_S)
    assert ok and proc.poll() is None, proc.stderr.read() if proc.poll() is not None else "slow"
    return proc


def end(proc: subprocess.Popen, below: dict[int, str]) -> None:
    for pid in [proc.pid, *below]:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    proc.wait(timeout=DEADLINE_S)


# ---------------------------------------------------------------------------------------------
# --jobs N: the workers die with their parent


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("way", ["signal", "pipe"])
def test_a_sigkilled_run_leaves_no_worker_and_no_resource_tracker(data, tmp_path, way):
    """SIGKILL of `batch --jobs 2` with both workers in a chunk: within 5 s no process it
    started is left (its two workers, multiprocessing's resource tracker), by each of the two
    ways a worker watches for it alone (the kernel's parent-death signal; the pipe)."""
    proc = paused_run(data, tmp_path / "out", 2, **{schedule.PARENT_WATCH_ENV: way})
    below = children(proc.pid)
    try:
        assert len(below) >= 3, below                # 2 workers + the resource tracker
        assert any("resource_tracker" in c for c in below.values()), below
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=DEADLINE_S)
        t0 = time.monotonic()
        gone = wait_until(lambda: not any(alive(p) for p in below), ORPHAN_S)
        left = {p: c for p, c in below.items() if alive(p)}
        assert gone, f"left after {time.monotonic() - t0:.1f} s: {left}"
    finally:
        end(proc, below)
        proc.stderr.close()
    # What a kill leaves is what --resume goes on from.
    again = cli("batch", data["take"], data["other"], "--mesh", data["mesh"], "--out",
                tmp_path / "out", "--jobs", "2", "--resume")
    assert again.returncode == 0, again.stderr
    assert again.stderr.count("resumed at frame 4") == 2, again.stderr


@pytest.mark.parametrize("jobs, idle", [(1, False), (2, False), (2, True)])
def test_ctrl_c_is_one_line_and_exit_130(data, tmp_path, jobs, idle):
    """SIGINT to the run's process group (a terminal's Ctrl-C) with its chunks in flight (and
    with idle: one worker in a chunk, the other waiting for work, where a worker that took the
    SIGINT would print its own KeyboardInterrupt traceback): exit status 130, the one-line
    message, no traceback, and no worker left."""
    proc = paused_run(data, tmp_path / "out", jobs, tmp_path / "once" if idle else None)
    below = children(proc.pid)
    try:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=30)
        err = proc.stderr.read()
    finally:
        end(proc, below)
        proc.stderr.close()
    assert proc.returncode == batch_cli.INTERRUPTED_EXIT, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.splitlines()[-1] == batch_cli.INTERRUPTED, err
    assert err.count("interrupted") == 1, err
    assert wait_until(lambda: not any(alive(p) for p in below), ORPHAN_S), \
        {p: c for p, c in below.items() if alive(p)}
    # As the line says: the frames on disk are kept, and --resume goes on from them.
    again = cli("batch", data["take"], data["other"], "--mesh", data["mesh"], "--out",
                tmp_path / "out", "--jobs", jobs, "--resume")
    assert again.returncode == 0, again.stderr
    paused = 2 if jobs > 1 and not idle else 1
    assert again.stderr.count("resumed at frame 4") == paused, again.stderr


# ---------------------------------------------------------------------------------------------
# --scheduler and DASK_SCHEDULER_ADDRESS


@pytest.mark.parametrize("address, message", [
    ("bogus://x", "unknown address scheme 'bogus://' in 'bogus://x'"),
    ("tcp://", "no host in 'tcp://'"),
    ("10.0.0.5", "no port in '10.0.0.5'"),
    ("tcp://10.0.0.5:99999", "bad port '99999'"),
    ("tcp://10.0.0.5:http", "bad port 'http'"),
])
def test_an_address_that_is_not_one_is_refused_at_once(data, address, message):
    """Exit 2 with argparse's usage, before any connection is tried (was a 40 s stall and the
    TimeoutError of a scheme Dask does not know), from --scheduler and from the variable."""
    for args, extra, prefix in (
            (("--scheduler", address), {}, "argument --scheduler: "),
            ((), {SCHEDULER_ENV: address}, f"{SCHEDULER_ENV}={address}: ")):
        proc = cli("batch", data["take"], "--mesh", data["mesh"], "--out",
                   data["root"] / "never", *args, extra_env=extra, timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert f"handsculpt batch: error: {prefix}{message}" in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr
        assert not (data["root"] / "never").exists()


def test_the_address_check():
    assert argtypes.check_address("tcp://h:8786") == "tcp://h:8786"
    assert argtypes.check_address("h:8786") == "h:8786"
    assert argtypes.check_address("TCP://h:8786") == "tcp://h:8786"
    assert argtypes.check_address("tls://[::1]:8786") == "tls://[::1]:8786"
    for bad in ("tls://[::1]", "inproc://x", "://h:1", "tcp://h/x:1"):
        with pytest.raises(ValueError):
            argtypes.check_address(bad)


def test_nothing_listening_fails_in_bounded_time_in_one_line(data, tmp_path):
    """tcp://127.0.0.1:1 (nothing listens): exit 1 within the connect timeout and a little, one
    line naming the address, no TimeoutError traceback."""
    proc = cli("batch", data["take"], "--mesh", data["mesh"], "--out", tmp_path / "out",
               "--scheduler", "tcp://127.0.0.1:1", timeout=120)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("handsculpt batch: error: --scheduler tcp://127.0.0.1:1: no "
                               "Dask scheduler answers there"), lines
    assert not (tmp_path / "out").exists()


@pytest.fixture
def silent_server():
    """A TCP port that accepts and never answers (not a Dask scheduler)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    server.close()


def test_a_silent_server_or_the_variable_is_one_line_too(data, tmp_path, monkeypatch, capsys,
                                                         silent_server):
    """Something that accepts and never answers, from the environment variable: exit 1 after
    the connect timeout, one line (the identity probe's own timeout, not the client's)."""
    pytest.importorskip("distributed")
    monkeypatch.setattr(batch.cluster, "CONNECT_TIMEOUT", 2.0)
    monkeypatch.setenv(SCHEDULER_ENV, silent_server)
    parser = batch_cli.argparse.ArgumentParser()
    batch_cli.add_arguments(parser)
    args = parser.parse_args([str(data["take"]), "--mesh", str(data["mesh"]), "--out",
                              str(tmp_path / "out")])
    assert batch_cli.run_from_args(args) == 1
    err = capsys.readouterr().err
    assert err.strip() == (f"handsculpt batch: error: --scheduler {silent_server}: no Dask "
                           f"scheduler answers there within 2 s; start one with `dask "
                           f"scheduler` and workers with `handsculpt worker {silent_server}`"), err


# ---------------------------------------------------------------------------------------------
# handsculpt worker --local-directory


def test_a_worker_with_a_bad_local_directory_is_refused(tmp_path):
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    cases = [(a_file, "not a folder (a file is there)"),
             (tmp_path / "no" / "such", f"its parent folder {tmp_path / 'no'} does not exist")]
    if sys.platform.startswith("linux"):
        cases.append((Path("/proc/self"), "cannot write in /proc/self"))
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        cases.append((locked, f"cannot write in {locked}"))
    for folder, message in cases:
        proc = cli("worker", "tcp://127.0.0.1:1", "--local-directory", folder, timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert f"handsculpt worker: error: argument --local-directory: {folder}: {message}" \
            in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr
    # A new folder in a writable one, and an existing one: accepted (Dask makes the first).
    assert argtypes.local_directory(str(tmp_path / "new")) == str(tmp_path / "new")
    assert argtypes.local_directory(str(tmp_path)) == str(tmp_path)
    assert list(tmp_path.iterdir()) == [a_file] + ([locked] if os.geteuid() != 0 else [])


# ---------------------------------------------------------------------------------------------
# --bind-time


def test_a_bind_time_outside_the_log_is_refused_naming_its_range(data, tmp_path):
    """take.hslog spans t = 0 .. 0.99 s: --bind-time 5 or -1 is refused (exit 2, naming the
    log and its range), not clamped to the last or first sample; the ends themselves bind."""
    for when in ("5", "-1", "0.995"):
        proc = cli("batch", data["take"], "--mesh", data["mesh"], "--out", tmp_path / "out",
                   "--bind-time", when)
        assert proc.returncode == 2, proc.stderr
        assert (f"handsculpt batch: error: argument --bind-time: {when} s is outside the "
                f"time range of {data['take']}, t = 0 .. 0.99 s") in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr
        assert not (tmp_path / "out").exists()
    for when in ("0", "0.99"):
        proc = cli("batch", data["take"], "--mesh", data["mesh"], "--out", tmp_path / when,
                   "--bind-time", when)
        assert proc.returncode == 0, proc.stderr


def test_a_worker_given_what_is_not_an_address_is_refused_at_once():
    """handsculpt worker bogus://x (or the variable): exit 2 naming the address, before any
    connection is tried (was Dask's 30 s connect timeout, then a one-line error, exit 1)."""
    proc = cli("worker", "bogus://x", timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert "handsculpt worker: error: argument SCHEDULER: unknown address scheme 'bogus://' in " \
        "'bogus://x'" in proc.stderr, proc.stderr
    proc = cli("worker", extra_env={SCHEDULER_ENV: "tcp://10.0.0.5:99999"}, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert f"handsculpt worker: {SCHEDULER_ENV}=tcp://10.0.0.5:99999: bad port '99999'" \
        in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and "scheduler" not in proc.stdout
