"""The worker side of batch on a Dask cluster: environment checks, shared storage checks and the
`handsculpt worker` command, on real local clusters (loopback, real worker processes, real
files). A worker that must not see the client's files runs in its own mount namespace with a
tmpfs over the folders (unshare; skipped where that is refused)."""

from __future__ import annotations

import hashlib
import os
import platform
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import bpy
import pytest

import handsculpt as hs
from handsculpt.batch import environment as env_module
from handsculpt.batch.environment import (
    COMPARED,
    METADATA_KEY,
    check_environment,
    check_storage,
    check_workers,
    differences,
    environment,
)
from handsculpt.batch.mesh import BatchError

distributed = pytest.importorskip("distributed")

from conftest import default_sigint  # noqa: E402
from dask_cluster import local_cluster, source_root, worker_environ  # noqa: E402
from polling import wait_until  # noqa: E402  (polls until true or the timeout)

# Seconds a worker command may take to join a scheduler (it imports bpy first) or to stop.
JOIN_TIMEOUT = 60.0
STOP_TIMEOUT = 30.0


def versions_task() -> dict:
    """Runs on a worker: what it imported."""
    import bpy as worker_bpy  # noqa: PLC0415

    import handsculpt as worker_hs  # noqa: PLC0415

    return {"bpy": worker_bpy.app.version_string, "handsculpt": worker_hs.__file__,
            "threads": worker_hs.get_num_threads(), "pid": os.getpid()}


def start(command: list[str], env: dict | None = None, cwd=None) -> subprocess.Popen:
    return subprocess.Popen(command, env=env or worker_environ(), cwd=cwd, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=default_sigint)


def stop(process: subprocess.Popen, signum: int = signal.SIGTERM) -> tuple[int, str, str]:
    """Sends signum, waits STOP_TIMEOUT s (then kills it): (status, stdout, stderr)."""
    if process.poll() is None:
        process.send_signal(signum)
    try:
        out, err = process.communicate(timeout=STOP_TIMEOUT)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
        pytest.fail(f"the worker did not stop within {STOP_TIMEOUT:g} s of {signum!r}:\n{err}")
    return process.returncode, out, err


def handsculpt_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "handsculpt", "worker", *args]


def workers_named(client, prefix: str) -> dict[str, dict]:
    return {address: info for address, info in client.scheduler_info()["workers"].items()
            if str(info.get("name", "")).startswith(prefix)}


def join(client, process: subprocess.Popen, n: int, prefix: str) -> dict[str, dict]:
    """Waits until n workers named prefix* joined; fails with the process's stderr if it
    ended first."""
    joined = wait_until(lambda: len(workers_named(client, prefix)) >= n
                        or process.poll() is not None, JOIN_TIMEOUT)
    if process.poll() is not None or not joined:
        status, out, err = stop(process)
        pytest.fail(f"the worker did not join (status {status}):\n{out}\n{err}")
    return workers_named(client, prefix)


def broken_bpy(tmp_path: Path) -> dict[str, str]:
    """A worker environment where `import bpy` fails: a bpy.py ahead of the real one on
    PYTHONPATH that raises ImportError as a bpy without its _bpy does."""
    fake = tmp_path / "broken-bpy"
    fake.mkdir()
    (fake / "bpy.py").write_text(
        'raise ImportError("No module named \'_bpy\' (a broken bpy for the test)")\n')
    environ = worker_environ()
    environ["PYTHONPATH"] = os.pathsep.join([str(fake), environ["PYTHONPATH"]])
    return environ


# ---------------------------------------------------------------------------------------------
# environment() and the comparisons, in this process


def test_environment_values_are_this_process():
    env = environment()
    with open(hs._core.__file__, "rb") as f:
        core = hashlib.sha256(f.read()).hexdigest()[:16]
    assert env == {"handsculpt": hs.__version__, "core": core,
                   "bpy": bpy.app.version_string, "python": platform.python_version(),
                   "host": socket.gethostname()}
    assert hs._core.__file__.startswith(source_root())
    assert check_environment(None) == env
    assert check_environment(dict(env)) == env


def test_differences_name_each_compared_key():
    mine = {"handsculpt": "0.1.0", "core": "a" * 16, "bpy": "4.2.23 LTS", "python": "3.11.7",
            "host": "here"}
    assert differences(mine, dict(mine, host="elsewhere")) == []
    theirs = dict(mine, bpy="5.3.1", python="3.13.0", host="elsewhere")
    assert differences(mine, theirs) == ["bpy 4.2.23 LTS here, 5.3.1 on the worker",
                                         "Python 3.11.7 here, 3.13.0 on the worker"]
    theirs = dict(mine, handsculpt="0.2.0", core="b" * 16)
    assert differences(mine, theirs, "w1") == ["handsculpt 0.1.0 here, 0.2.0 on w1",
                                               f"core build {'a' * 16} here, {'b' * 16} on w1"]
    assert set(COMPARED) == {"handsculpt", "core", "bpy", "python"}


def test_check_environment_refuses_a_different_client():
    client = dict(environment(), bpy="9.9.9", host="client-host")
    with pytest.raises(BatchError) as caught:
        check_environment(client)
    message = str(caught.value)
    assert socket.gethostname() in message and "client-host" in message
    assert f"bpy {bpy.app.version_string} here, 9.9.9 on the client" in message


def test_clean_bpy_path_removes_the_shadowing_scripts_modules(tmp_path):
    """A Python that has Blender's scripts/modules on sys.path (as a 'spawn' child of a process
    that imported bpy has) fails `import bpy` unless clean_bpy_path ran first."""
    modules = next(p for p in sys.path if os.path.isfile(os.path.join(p, "bpy", "__init__.py")))
    code = ("import sys; sys.path.insert(0, {modules!r}); {clean}"
            "import bpy; print(bpy.app.version_string)")
    clean = "from handsculpt.batch.environment import clean_bpy_path; clean_bpy_path(); "
    for cleaned in (False, True):
        run = subprocess.run([sys.executable, "-c", code.format(
            modules=modules, clean=clean if cleaned else "")], env=worker_environ(),
            capture_output=True, text=True, timeout=120)
        if cleaned:
            assert run.returncode == 0, run.stderr
            assert run.stdout.strip() == bpy.app.version_string
        else:
            assert run.returncode != 0
            assert "No module named '_bpy'" in run.stderr


def test_environment_says_how_to_install_a_missing_bpy(tmp_path):
    run = subprocess.run(
        [sys.executable, "-c", "from handsculpt.batch.environment import environment; "
                               "environment()"],
        env=broken_bpy(tmp_path), capture_output=True, text=True, timeout=120)
    assert run.returncode == 1
    assert "BatchError: bpy (Blender as a Python module) does not import" in run.stderr
    assert "pip install bpy==" in run.stderr and "a broken bpy for the test" in run.stderr


# ---------------------------------------------------------------------------------------------
# check_workers and check_storage on a 2-worker local cluster


def test_check_workers_on_a_local_cluster():
    mine = environment()
    with local_cluster(2) as cluster, distributed.Client(cluster) as client:
        found = check_workers(client, wait=JOIN_TIMEOUT)
        assert sorted(found) == sorted(client.scheduler_info()["workers"])
        assert len(found) == 2
        for env in found.values():
            assert env == mine
        assert client.get_metadata(METADATA_KEY) == mine
        # The workers really are other processes running the handsculpt under test.
        seen = client.run(versions_task)
        assert len({v["pid"] for v in seen.values()} | {os.getpid()}) == 3
        for v in seen.values():
            assert v["bpy"] == bpy.app.version_string
            assert v["handsculpt"] == hs.__file__
            assert v["threads"] == 1

        changed = dict(mine, bpy="9.9.9")
        with pytest.raises(BatchError) as caught:
            check_workers(client, changed, wait=JOIN_TIMEOUT)
        message = str(caught.value)
        for address in found:
            assert address in message
        assert message.count(f"bpy 9.9.9 here, {bpy.app.version_string} on that worker") == 2
        assert f"host {socket.gethostname()}" in message
        assert "Every worker needs the client's handsculpt, core build, bpy and Python" in message
        assert client.get_metadata(METADATA_KEY) == changed


def test_check_workers_names_the_scheduler_when_no_worker_comes():
    with local_cluster(0) as cluster, distributed.Client(cluster) as client:
        started = time.monotonic()
        with pytest.raises(BatchError, match="no worker joined the scheduler at "
                           + cluster.scheduler_address):
            check_workers(client, wait=1.0)
        assert time.monotonic() - started < 10


def test_check_workers_names_a_worker_whose_bpy_is_broken(tmp_path):
    """One worker of the client's Python whose bpy does not import (`dask worker`, no preload):
    check_workers names it with environment()'s message; the good worker is not named."""
    with local_cluster(1) as cluster, distributed.Client(cluster) as client:
        good = list(client.scheduler_info()["workers"])
        process = start([sys.executable, "-m", "distributed.cli.dask_worker",
                         cluster.scheduler_address, "--name", "broken", "--nthreads", "1",
                         "--no-dashboard"], env=broken_bpy(tmp_path))
        try:
            (broken,) = join(client, process, 1, "broken")
            with pytest.raises(BatchError) as caught:
                check_workers(client, wait=JOIN_TIMEOUT)
            message = str(caught.value)
            assert f"{broken} (host" in message and "name broken" in message
            assert "bpy (Blender as a Python module) does not import" in message
            assert "1 of the 2 workers" in message and good[0] not in message
        finally:
            stop(process)


def test_check_storage_passes_for_shared_folders(tmp_path):
    log = tmp_path / "logs" / "take1.hslog"
    log.parent.mkdir()
    log.write_bytes(b"HSLOG" + bytes(range(200)))
    existing = tmp_path / "out-existing"
    existing.mkdir()
    (existing / "keep.pc2").write_bytes(b"x")
    new = tmp_path / "caches" / "new"
    with local_cluster(2) as cluster, distributed.Client(cluster) as client:
        check_storage(client, [existing, new, str(new)], [log, str(log)])
    assert new.is_dir()
    assert sorted(os.listdir(new)) == []
    assert sorted(os.listdir(existing)) == ["keep.pc2"]


def test_check_storage_relative_paths_are_the_clients(tmp_path, monkeypatch):
    (tmp_path / "mesh.ply").write_bytes(b"ply\n")
    monkeypatch.chdir(tmp_path)
    with local_cluster(1) as cluster, distributed.Client(cluster) as client:
        check_storage(client, ["out"], ["mesh.ply"])
        with pytest.raises(BatchError, match="cannot read it here"):
            check_storage(client, ["out"], ["absent.ply"])
    assert os.listdir(tmp_path / "out") == []


def _unshare_refusal() -> str | None:
    try:
        run = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c",
                              "mount -t tmpfs tmpfs /mnt"], capture_output=True, text=True,
                             timeout=30)
    except (OSError, subprocess.TimeoutExpired) as e:
        return f"unshare does not run here: {e}"
    if run.returncode != 0:
        return ("a private mount namespace with a tmpfs is refused here (unshare --mount "
                f"--propagation private; needs root or user namespaces): {run.stderr.strip()}")
    return None


def test_check_storage_names_what_a_private_worker_does_not_see(tmp_path):
    """A second worker in its own mount namespace, with a tmpfs over the inputs folder (holding
    another a.bin, 7 bytes) and one over the output folder: it sees a different a.bin, no b.bin
    and no probe; the first worker sees all. The probes are gone afterwards."""
    refusal = _unshare_refusal()
    if refusal:
        pytest.skip(refusal)
    inputs, out = tmp_path / "inputs", tmp_path / "out"
    inputs.mkdir()
    out.mkdir()
    (inputs / "a.bin").write_bytes(b"a" * 100)
    (inputs / "b.bin").write_bytes(b"b" * 50)
    script = ('mount -t tmpfs tmpfs "$1" && mount -t tmpfs tmpfs "$2" && '
              'printf 1234567 > "$1/a.bin" && shift 2 && exec "$@"')
    with local_cluster(1) as cluster, distributed.Client(cluster) as client:
        (shared,) = client.scheduler_info()["workers"]
        process = start(["unshare", "--mount", "--propagation", "private", "sh", "-c", script,
                         "sh", str(inputs), str(out),
                         *handsculpt_command(cluster.scheduler_address, "--name", "private",
                                             "--kernel-threads", "1")])
        try:
            (private,) = join(client, process, 1, "private")
            with pytest.raises(BatchError) as caught:
                check_storage(client, [out], [inputs / "a.bin", inputs / "b.bin"])
            message = str(caught.value)
            assert os.listdir(out) == []
            label = f"worker {private} (host {socket.gethostname()}, name private)"
            assert f"{label} sees a different file at {inputs / 'a.bin'}: 7 bytes there, " \
                   "100 here" in message
            assert f"{label} does not see {inputs / 'b.bin'}" in message
            assert f"{label} does not see the output folder {out}" in message
            assert shared not in message
            assert "must be on storage that every worker mounts at the same path" in message
            # The private view is real: the worker itself reads its own a.bin.
            seen = client.run(lambda: Path(inputs / "a.bin").read_bytes(), workers=[private])
            assert seen == {private: b"1234567"}
        finally:
            status, _, err = stop(process)
        assert status == 0, err
    assert (inputs / "a.bin").read_bytes() == b"a" * 100


# ---------------------------------------------------------------------------------------------
# handsculpt worker, and dask worker with the preload


@pytest.mark.parametrize("how", ["argument-sigterm", "variable-sigint-2-workers"])
def test_worker_command_joins_runs_and_stops(how):
    nworkers = 2 if "2-workers" in how else 1
    signum = signal.SIGINT if "sigint" in how else signal.SIGTERM
    with local_cluster(0) as cluster, distributed.Client(cluster) as client:
        address = cluster.scheduler_address
        environ = worker_environ()
        args = ["--name", "hw", "--nworkers", str(nworkers), "--kernel-threads", "2"]
        if how.startswith("variable"):
            environ["DASK_SCHEDULER_ADDRESS"] = address
        else:
            args.insert(0, address)
        process = start(handsculpt_command(*args), env=environ)
        try:
            joined = join(client, process, nworkers, "hw")
            names = sorted(str(info["name"]) for info in joined.values())
            assert names == (["hw"] if nworkers == 1 else ["hw-0", "hw-1"])
            futures = [client.submit(versions_task, pure=False, workers=[w])
                       for w in joined]
            for result in client.gather(futures):
                assert result["bpy"] == bpy.app.version_string
                assert result["handsculpt"] == hs.__file__
                assert result["threads"] == 2
                assert result["pid"] != process.pid
            assert check_workers(client, wait=1.0).keys() == joined.keys()
        finally:
            status, out, err = stop(process, signum)
        assert status == 0, err
        first = out.splitlines()[0]
        mine = environment()
        assert first.startswith(f"handsculpt worker: handsculpt {mine['handsculpt']}, core "
                                f"{mine['core']}, bpy {mine['bpy']}, Python {mine['python']}"
                                f" -> scheduler {address}")
        assert f"{signal.Signals(signum).name}, stopping the workers" in err
        assert wait_until(lambda: not workers_named(client, "hw"), STOP_TIMEOUT)


def test_worker_command_without_a_scheduler_exits_2():
    environ = worker_environ()
    environ.pop("DASK_SCHEDULER_ADDRESS", None)
    run = subprocess.run(handsculpt_command(), env=environ, capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 2
    assert "DASK_SCHEDULER_ADDRESS" in run.stderr
    assert run.stdout == ""


def test_worker_command_refuses_a_published_difference():
    with local_cluster(0) as cluster, distributed.Client(cluster) as client:
        client.set_metadata(METADATA_KEY, dict(environment(), bpy="9.9.9", host="the-client"))
        run = subprocess.run(handsculpt_command(cluster.scheduler_address, "--name", "hw"),
                             env=worker_environ(), capture_output=True, text=True,
                             timeout=120)
        assert run.returncode == 1, run.stderr
        assert "handsculpt worker refuses" in run.stderr
        assert f"bpy {bpy.app.version_string} here, 9.9.9 on the client" in run.stderr
        assert "(on the-client)" in run.stderr
        assert not workers_named(client, "hw")

        # The client's own environment published: the same command joins.
        client.set_metadata(METADATA_KEY, environment())
        process = start(handsculpt_command(cluster.scheduler_address, "--name", "hw"))
        try:
            join(client, process, 1, "hw")
        finally:
            status, _, err = stop(process)
        assert status == 0, err


def test_worker_command_refuses_a_broken_bpy(tmp_path):
    run = subprocess.run(handsculpt_command("tcp://127.0.0.1:9"), env=broken_bpy(tmp_path),
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1
    assert "handsculpt worker: bpy (Blender as a Python module) does not import" in run.stderr
    assert "pip install bpy==" in run.stderr


def test_worker_command_names_an_unreachable_scheduler():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    environ = worker_environ(DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s")
    run = subprocess.run(handsculpt_command(f"tcp://127.0.0.1:{port}"), env=environ,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1
    assert f"cannot reach the scheduler at tcp://127.0.0.1:{port}" in run.stderr


def test_dask_worker_with_the_preload(tmp_path):
    """`dask worker ADDR --preload handsculpt.batch.worker`: refuses (exit 1, before it
    registers) where a client published another bpy; joins and runs bpy tasks with
    HANDSCULPT_NUM_THREADS where the client's environment matches."""
    dask = Path(sys.executable).with_name("dask")
    command = ([str(dask)] if dask.exists()
               else [sys.executable, "-m", "dask"]) + ["worker"]
    with local_cluster(0) as cluster, distributed.Client(cluster) as client:
        address = cluster.scheduler_address
        args = [address, "--preload", "handsculpt.batch.worker", "--name", "dw",
                "--nthreads", "1", "--no-dashboard"]
        client.set_metadata(METADATA_KEY, dict(environment(), bpy="9.9.9"))
        run = subprocess.run(command + args, env=worker_environ(), capture_output=True,
                             text=True, timeout=120)
        assert run.returncode == 1
        assert (f"handsculpt worker refuses: this machine ({socket.gethostname()}) does not "
                "match the client") in run.stderr
        assert f"bpy {bpy.app.version_string} here, 9.9.9 on the client" in run.stderr
        assert not workers_named(client, "dw")

        client.set_metadata(METADATA_KEY, environment())
        process = start(command + args, env=worker_environ(HANDSCULPT_NUM_THREADS="2"))
        try:
            (worker,) = join(client, process, 1, "dw")
            result = client.submit(versions_task, pure=False, workers=[worker]).result(
                timeout=JOIN_TIMEOUT)
            assert result["bpy"] == bpy.app.version_string and result["threads"] == 2
        finally:
            status, _, err = stop(process)
        assert status == 0, err
        assert "Run preload setup: handsculpt.batch.worker" in err
        assert "handsculpt worker: handsculpt" in err and "kernel threads: 2" in err


def test_dask_setup_is_a_coroutine_function():
    """Dask awaits a coroutine dask_setup (it asks the scheduler for the published
    environment over the worker's connection)."""
    import inspect  # noqa: PLC0415

    from handsculpt.batch import worker  # noqa: PLC0415

    assert inspect.iscoroutinefunction(worker.dask_setup)
    assert env_module.METADATA_KEY == "handsculpt-environment"


def test_local_cluster_raises_when_a_worker_cannot_start():
    """The helper's startup fails loudly and quickly: here every worker refuses at its preload
    (a HANDSCULPT_NUM_THREADS that is not a number)."""
    started = time.monotonic()
    with pytest.raises(RuntimeError, match="Nanny failed to start"):
        with local_cluster(1, HANDSCULPT_NUM_THREADS="many"):
            pass
    assert time.monotonic() - started < 30


def test_local_cluster_restarts_a_killed_worker():
    """A worker process killed (SIGKILL) comes back under its nanny with the same name, passes
    its start check against the environment the client published, and imports bpy and the
    handsculpt under test again (its preload cleans sys.path again)."""
    with local_cluster(2) as cluster, distributed.Client(cluster) as client:
        assert len(check_workers(client, wait=JOIN_TIMEOUT)) == 2
        before = client.run(os.getpid)
        names = {str(info["name"]) for info in client.scheduler_info()["workers"].values()}
        victim = sorted(before)[0]
        os.kill(before[victim], signal.SIGKILL)

        def replaced() -> bool:
            workers = client.scheduler_info()["workers"]
            return (len(workers) == 2 and victim not in workers
                    and {str(info["name"]) for info in workers.values()} == names)

        assert wait_until(replaced, JOIN_TIMEOUT)
        after = client.run(versions_task)
        assert before[victim] not in {v["pid"] for v in after.values()}
        for v in after.values():
            assert v["bpy"] == bpy.app.version_string and v["handsculpt"] == hs.__file__
        assert len(check_workers(client, wait=1.0)) == 2


def test_worker_command_ends_when_the_scheduler_closes():
    with local_cluster(0) as cluster, distributed.Client(cluster) as client:
        process = start(handsculpt_command(cluster.scheduler_address, "--name", "hw"))
        join(client, process, 1, "hw")
    try:
        out, err = process.communicate(timeout=STOP_TIMEOUT)
    except subprocess.TimeoutExpired:
        stop(process)
        pytest.fail(f"the worker did not end within {STOP_TIMEOUT:g} s of its scheduler")
    assert process.returncode == 0, err
    assert "handsculpt worker: the workers stopped (the scheduler closed them)" in err
