"""handsculpt batch on a real Dask cluster: a distributed.LocalCluster of two worker processes
on loopback (tests/python/dask_cluster.py). Several logs and one long log cut into chunks give
the bytes of a local --jobs 1 run; so does a run whose worker is SIGKILLed in the middle of a
chunk, and a run whose client is killed and then resumed. A bad log fails its own job only."""

from __future__ import annotations

import gzip
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")
pytest.importorskip("distributed")

from handsculpt import batch  # noqa: E402
from handsculpt.batch import cluster  # noqa: E402
from handsculpt.plyio import write_ply  # noqa: E402

from dask_cluster import local_cluster  # noqa: E402
from test_batch import PYTHONPATH, sphere_in_front, write_take  # noqa: E402
from test_batch_chunks import assert_same_outputs  # noqa: E402
from polling import wait_until  # noqa: E402

DEADLINE_S = 120.0


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("cluster")
    logs = [write_take(root / "long.hslog", 8.0,
                       (("flat", 1.0), ("grasp", 3.0), ("cup", 5.0), ("fist", 7.0))),
            write_take(root / "a.hslog", 1.0),
            write_take(root / "b.hslog.gz", 1.5, (("cup", 0.2), ("fist", 1.2)))]
    vertices, faces = sphere_in_front(logs[0], 800)
    mesh = root / "sphere.ply"
    write_ply(mesh, vertices, faces)
    local = root / "local"
    results = run(logs, mesh, local)
    assert all(r.ok for r in results), [r.error for r in results]
    return {"root": root, "logs": logs, "mesh": mesh, "local": local}


@pytest.fixture(scope="module")
def scheduler():
    with local_cluster(2) as lc:
        yield lc.scheduler_address


def run(logs, mesh, out, **kw):
    settings = batch.BatchSettings(formats=("pc2", "ply"))
    jobs = batch.make_jobs(logs, mesh, out, settings)
    return batch.run_batch(jobs, quiet=True, **kw)


def cli(*args, env=None, **popen):
    full_env = dict(os.environ, PYTHONPATH=PYTHONPATH, **(env or {}))
    return subprocess.Popen([sys.executable, "-m", "handsculpt", "batch", *map(str, args)],
                            env=full_env, cwd=Path(args[0]).parent, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **popen)


def workers(address: str) -> set[str]:
    from distributed import Client

    with Client(address, timeout=30) as client:
        return set(client.scheduler_info()["workers"])


def test_logs_and_a_long_log_in_chunks_give_the_bytes_of_a_local_run(data, scheduler,
                                                                      tmp_path):
    before = workers(scheduler)
    results = run(data["logs"], data["mesh"], tmp_path, scheduler=scheduler, chunk_frames=64)
    assert all(r.ok for r in results), [r.error for r in results]
    # No worker died on the way (the scheduler would have sent its tasks again, silently).
    assert workers(scheduler) == before and len(before) == 2
    assert [r.chunks for r in results] == [4, 1, 1]          # 240, 30 and 45 frames
    assert [r.frames_written for r in results] == [r.frames for r in results]
    assert_same_outputs(tmp_path, data["local"])


def test_the_command_line_on_a_cluster(data, scheduler, tmp_path):
    """--scheduler, then DASK_SCHEDULER_ADDRESS: the cluster and its dashboard are named, the
    progress line says how many workers are busy, and the outputs are the local run's."""
    for out, args, env in ((tmp_path / "option", ["--scheduler", scheduler], {}),
                           (tmp_path / "env", [], {cluster.SCHEDULER_ENV: scheduler})):
        proc = cli(*data["logs"], "--mesh", data["mesh"], "--out", out, "--format", "pc2", "ply",
                   "--chunk-frames", "100", *args, env=env)
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert f"batch: cluster {scheduler}: 2 workers, 2 threads" in err, err
        assert "batch: dashboard http://127.0.0.1:" in err, err
        assert "workers busy" in err and "frames/s" in err, err
        assert "long: 240 frames x 800 vertices" in err and "3 chunks" in err, err
        assert_same_outputs(out, data["local"])


def test_a_bad_log_fails_its_own_job_on_the_cluster(data, scheduler, tmp_path):
    bad = tmp_path / "bad.hslog"
    text = data["logs"][1].read_text().splitlines()
    text[5] = text[5].replace(" ", " x", 1)
    bad.write_text("\n".join(text) + "\n")
    results = run([data["logs"][1], bad, data["logs"][2]], data["mesh"], tmp_path / "out",
                  scheduler=scheduler)
    assert [r.ok for r in results] == [True, False, True]
    assert str(bad) in results[1].error and "line 6" in results[1].error, results[1].error
    assert (tmp_path / "out" / "a.pc2").read_bytes() == (data["local"] / "a.pc2").read_bytes()


def test_no_scheduler_is_a_clear_error(data, tmp_path, monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 2.0)
    address = "tcp://127.0.0.1:9"                 # the discard port: nothing listens
    with pytest.raises(batch.BatchError, match=r"--scheduler tcp://127\.0\.0\.1:9: no Dask "
                       r"scheduler answers there .*handsculpt worker"):
        run(data["logs"][1:2], data["mesh"], tmp_path, scheduler=address)
    assert not tmp_path.joinpath("a.pc2").exists()


def wait_for(predicate, what: str):
    assert wait_until(predicate, DEADLINE_S), f"never: {what}"


@pytest.mark.parametrize("victim", ["worker", "blender"])
def test_a_worker_killed_in_a_chunk_gives_complete_identical_outputs(data, tmp_path, victim):
    """A chunk pauses 20 frames in (once: the test hook's marker file names the pid of the
    worker's Blender process and of the worker), and there the worker is SIGKILLed (its
    Blender process follows it): the scheduler sends the chunk to a worker again; or the
    Blender process alone is (a crash, the OOM killer): the worker starts another and runs the
    chunk again. Either way it goes on from the part's 20 frames: no frame is missing or
    written twice."""
    marker = tmp_path / "paused.pid"
    out = tmp_path / "out"
    killed = []

    def kill_when_paused():
        wait_for(lambda: marker.exists() and marker.read_text().endswith("\n"), "a pause")
        blender, worker = map(int, marker.read_text().split())
        pid = worker if victim == "worker" else blender
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    with local_cluster(2, **{batch.PAUSE_AFTER_ENV: "20",
                             batch.PAUSE_ONCE_ENV: str(marker)}) as lc:
        killer = threading.Thread(target=kill_when_paused, daemon=True)
        killer.start()
        results = run(data["logs"], data["mesh"], out, scheduler=lc.scheduler_address,
                      chunk_frames=64)
        killer.join(timeout=DEADLINE_S)
    assert killed, "nothing was killed"
    assert all(r.ok for r in results), [r.error for r in results]
    assert sum(r.resumed_from for r in results) >= 20      # the killed chunk's frames kept
    assert_same_outputs(out, data["local"])


def test_resume_after_the_client_is_killed(data, scheduler, tmp_path):
    """The client dies (SIGKILL) once a chunk is complete; the workers finish what they had;
    --resume keeps the complete chunks and parts and writes the rest: the local run's bytes."""
    out = tmp_path / "out"
    args = [*data["logs"], "--mesh", data["mesh"], "--out", out, "--format", "pc2", "ply",
            "--chunk-frames", "32", "--scheduler", scheduler]
    proc = cli(*args)
    try:
        wait_for(lambda: proc.poll() is not None or any(
            json.loads(p.read_text()).get("complete") for p in out.glob("long.pc2.part*.json")
            if _readable(p)), "a complete chunk")
        assert proc.poll() is None, proc.stderr.read()
        proc.send_signal(signal.SIGKILL)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=30)
    assert not (out / "long.pc2").exists()
    again = cli(*args, "--resume")
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert "long: 240 frames" in err and "resumed at frame" in err, err
    assert_same_outputs(out, data["local"])


def _readable(path: Path) -> bool:
    try:
        json.loads(path.read_text())
        return True
    except (OSError, ValueError):
        return False


def manual_cluster_lines() -> list[str]:
    """The commands of the manual's 'Trying it on one machine' block (docs/cluster.md)."""
    page = Path(__file__).resolve().parents[2] / "docs" / "cluster.md"
    text = page.read_text(encoding="utf-8")
    block = text.split("<!-- cluster-try -->", 1)[1].split("```sh\n", 1)[1].split("```", 1)[0]
    return [line for line in block.splitlines() if line.strip()]


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_manual_cluster_commands_work_as_written(data, tmp_path):
    """The manual's lines in a folder with takes/ and sphere.ply: a scheduler, two workers by
    `handsculpt worker`, the batch: the local run's bytes. Only the ports are changed (free
    ones) and .venv/bin/ is this environment's."""
    lines = manual_cluster_lines()
    assert len(lines) == 3 and lines[0].endswith("&") and lines[1].endswith("&")
    (tmp_path / "takes").mkdir()
    for log in data["logs"]:                 # as NAME.hslog.gz, as the manual's glob wants
        raw = log.read_bytes()
        packed = raw if raw[:2] == b"\x1f\x8b" else gzip.compress(raw)
        (tmp_path / "takes" / f"{log.name.split('.')[0]}.hslog.gz").write_bytes(packed)
    (tmp_path / "sphere.ply").write_bytes(data["mesh"].read_bytes())
    port, dashboard = free_port(), free_port()
    bin_dir = str(Path(sys.executable).parent) + "/"
    fixed = [line.replace(".venv/bin/", bin_dir).replace("8786", str(port))
             .replace("8787", str(dashboard)).rstrip(" &") for line in lines]
    env = dict(os.environ, PYTHONPATH=PYTHONPATH, HANDSCULPT_NUM_THREADS="1")
    servers = [subprocess.Popen(["bash", "-c", f"exec {line}"], cwd=tmp_path, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
               for line in fixed[:2]]
    try:
        from distributed import Client

        with Client(f"tcp://127.0.0.1:{port}", timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        done = subprocess.run(["bash", "-c", fixed[2]], cwd=tmp_path, env=env, text=True,
                              capture_output=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert f"batch: cluster tcp://127.0.0.1:{port}: 2 workers" in done.stderr, done.stderr
        assert f"batch: dashboard http://127.0.0.1:{dashboard}/status" in done.stderr
        assert "workers busy" in done.stderr
    finally:
        for proc in reversed(servers):
            proc.send_signal(signal.SIGTERM)
        for proc in reversed(servers):
            try:
                proc.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
    local = {p.name: p.read_bytes() for p in data["local"].glob("*.pc2")}
    got = {p.name: p.read_bytes() for p in (tmp_path / "caches").glob("*.pc2")}
    assert sorted(got) == ["a.pc2", "b.pc2", "long.pc2"] and got == local
