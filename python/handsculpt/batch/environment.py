"""What a batch process runs with, and the checks that a cluster's workers match the client.

A batch on a Dask cluster gives byte-identical outputs only where every worker runs the client's
handsculpt, the same build of the compiled core, the same bpy (Blender) and the same Python:
environment() says what this process has, check_workers compares every worker with the client
before a run, check_environment is what a worker runs at the start of each task (and what
`handsculpt worker` runs at start against what a client published on the scheduler), and
check_storage checks that the workers see the client's inputs and output folders at the same
paths. This module imports neither bpy nor distributed at module level: the functions import
bpy when they run, and the `client` they take is a distributed.Client.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import secrets
import socket
import sys
from pathlib import Path

from .mesh import BatchError

__all__ = ["COMPARED", "METADATA_KEY", "check_environment", "check_storage", "check_workers",
           "clean_bpy_path", "differences", "environment"]

# The environment variable naming the scheduler (Dask's own), for `handsculpt batch` and
# `handsculpt worker` alike.
SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
METADATA_KEY = "handsculpt-environment"       # scheduler metadata key the client publishes
COMPARED = ("handsculpt", "core", "bpy", "python")
# How each compared key reads in messages.
_LABELS = {"handsculpt": "handsculpt", "core": "core build", "bpy": "bpy", "python": "Python"}
# Probe files check_storage writes into output folders: a leading dot and the token in the name.
PROBE_PREFIX = ".handsculpt-storage-probe-"
SHARED = ("logs, meshes and output folders must be on storage that every worker mounts at the "
          "same path as this client")


def clean_bpy_path() -> None:
    """Unless bpy is already imported: removes sys.path entries that hold a bpy/__init__.py
    (Blender's scripts/modules folder: a 'spawn' child, as Dask's nanny starts, inherits the
    parent's sys.path, and where the parent imported bpy that folder's bpy package shadows the
    bpy module: 'No module named _bpy'). Same rule as batch/__init__.py's _worker_init."""
    if "bpy" not in sys.modules:
        sys.path[:] = [p for p in sys.path
                       if not os.path.isfile(os.path.join(p, "bpy", "__init__.py"))]


@functools.lru_cache(maxsize=None)
def _core_hash(path: str) -> str:
    """Hashed once per process (check_environment runs at every task): the file as it was
    when first asked, which is the loaded module even if the file is replaced later."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()[:16]


def environment() -> dict[str, str]:
    """This process: {"handsculpt": handsculpt.__version__, "core": a short hash (16 hex of
    sha256) of the loaded compiled core file (handsculpt._core.__file__), "bpy":
    bpy.app.version_string, "python": platform.python_version(), "host": socket.gethostname()}
    (host is said in messages, never compared). Calls clean_bpy_path first. BatchError
    naming what is missing and how to install it when bpy or the core does not import."""
    clean_bpy_path()
    python = f"Python {platform.python_version()} ({sys.executable})"
    try:
        import handsculpt  # noqa: PLC0415
        from handsculpt import _core  # noqa: PLC0415
    except ImportError as e:
        raise BatchError(
            f"the compiled core of handsculpt (handsculpt._core) does not import in {python}: "
            f"{e}. Install the client's handsculpt wheel, built for this Python, into it "
            f"({sys.executable} -m pip install handsculpt-...whl), or build it with "
            "scripts/setup") from e
    try:
        import bpy  # noqa: PLC0415

        bpy_version = str(bpy.app.version_string)
    except (ImportError, AttributeError) as e:
        raise BatchError(
            f"bpy (Blender as a Python module) does not import in {python}: {e}. Install the "
            f"client's bpy version into this Python ({sys.executable} -m pip install "
            "bpy==VERSION; each bpy release is built for one Python version: bpy 4.2 for "
            "Python 3.11, bpy 5.3 for 3.13)") from e
    return {"handsculpt": str(handsculpt.__version__), "core": _core_hash(_core.__file__),
            "bpy": bpy_version, "python": platform.python_version(),
            "host": socket.gethostname()}


def differences(mine: dict, theirs: dict, where: str = "the worker") -> list[str]:
    """One line per COMPARED key that differs: 'bpy 4.2.23 LTS here, 5.3.1 on the worker'."""
    return [f"{_LABELS[key]} {mine.get(key, 'missing')} here, "
            f"{theirs.get(key, 'missing')} on {where}"
            for key in COMPARED if mine.get(key) != theirs.get(key)]


def check_environment(expected: dict | None) -> dict[str, str]:
    """In a worker (called at the start of every task): environment(); BatchError naming the
    host and each difference when expected (the client's) is given and differs."""
    mine = environment()
    if expected:
        lines = differences(mine, expected, "the client")
        if lines:
            raise BatchError(
                f"the worker on {mine['host']} does not match the client"
                f"{' on ' + expected['host'] if expected.get('host') else ''}: "
                + "; ".join(lines)
                + ". Every worker needs the client's handsculpt, core build, bpy and Python")
    return mine


def _labels(client, hosts: dict[str, str]) -> dict[str, str]:
    """Worker address -> 'ADDRESS (host HOST, name NAME)': hosts as the workers said them
    (socket.gethostname()), else the scheduler's; the name where it is not the address."""
    labels = {}
    for address, info in client.scheduler_info()["workers"].items():
        label = f"{address} (host {hosts.get(address) or info.get('host', '?')}"
        name = info.get("name")
        if name is not None and str(name) != address:
            label += f", name {name}"
        labels[address] = label + ")"
    return labels


def check_workers(client, mine: dict | None = None, wait: float = 30.0) -> dict[str, dict]:
    """Before a run: publishes mine (default environment()) as scheduler metadata METADATA_KEY
    (so a worker started later checks itself against it), waits up to `wait` s for at least
    one worker (BatchError naming the scheduler address when none comes), runs environment()
    on every worker (client.run) and returns {worker address: environment}. BatchError
    naming each differing worker (address and host) and how it differs, and saying that every
    worker needs the client's handsculpt, core build, bpy and Python."""
    if mine is None:
        mine = environment()
    client.set_metadata(METADATA_KEY, dict(mine))
    address = client.scheduler.address
    try:
        client.wait_for_workers(1, timeout=wait)
    except (TimeoutError, OSError) as e:
        raise BatchError(
            f"no worker joined the scheduler at {address} within {wait:g} s: start workers "
            f"with `handsculpt worker {address}` on machines that have this handsculpt and "
            "bpy") from e
    found = client.run(environment, on_error="return")
    names = _labels(client, {w: env.get("host", "") for w, env in found.items()
                             if isinstance(env, dict)})
    problems = []
    for worker, env in sorted(found.items()):
        label = names.get(worker, worker)
        if isinstance(env, BaseException):
            problems.append(f"{label}: {env}")
            continue
        lines = differences(mine, env, "that worker")
        if lines:
            problems.append(f"{label}: " + "; ".join(lines))
    if problems:
        raise BatchError(
            f"{len(problems)} of the {len(found)} workers of {address} do not match this "
            "client:\n  " + "\n  ".join(problems)
            + "\nEvery worker needs the client's handsculpt, core build, bpy and Python "
            f"(here: {', '.join(f'{_LABELS[k]} {mine.get(k)}' for k in COMPARED)})")
    return dict(found)


def _storage_problems(probes: dict[str, str], inputs: dict[str, int]) -> tuple[str, list[str]]:
    """On a worker: its host name and what it sees differently from the client. probes: probe
    file -> token; inputs: input path -> its size on the client."""
    problems = []
    for path, token in probes.items():
        folder = os.path.dirname(path)
        try:
            with open(path, encoding="utf-8") as f:
                seen = f.read()
        except FileNotFoundError:
            problems.append(f"does not see the output folder {folder} (the probe file the "
                            f"client wrote there, {os.path.basename(path)}, is missing)")
            continue
        except OSError as e:
            problems.append(f"cannot read the probe file {path} in the output folder "
                            f"{folder}: {e}")
            continue
        if seen != token:
            problems.append(f"sees a different file at {path}: the output folder {folder} "
                            "there is not the client's")
    for path, size in inputs.items():
        try:
            st = os.stat(path)
        except FileNotFoundError:
            problems.append(f"does not see {path}")
            continue
        except OSError as e:
            problems.append(f"cannot read {path}: {e}")
            continue
        if st.st_size != size:
            problems.append(f"sees a different file at {path}: {st.st_size} bytes there, "
                            f"{size} here")
    return socket.gethostname(), problems


def check_storage(client, folders, inputs) -> None:
    """Shared storage: writes a probe file with a random token into each output folder
    (creating the folder), then on every worker (client.run) checks that each probe reads back
    with its token and each input path exists with the size the client sees. BatchError naming
    the worker, the path and what is wrong ('does not see ...', 'sees a different file ...'),
    and saying that logs, meshes and output folders must be on storage every worker mounts at
    the same path. The probes are removed whatever happens.

    Paths are made absolute on the client (a worker's working folder is its own). An input the
    client itself does not see is a BatchError before any worker is asked. Checks the workers
    the scheduler has now (none: nothing to check; check_workers waits for them)."""
    sizes: dict[str, int] = {}
    for path in inputs:
        full = os.path.abspath(os.fspath(path))
        try:
            sizes[full] = os.stat(full).st_size
        except OSError as e:
            raise BatchError(f"{full}: cannot read it here: {e}") from e
    probes: dict[str, str] = {}
    try:
        for folder in dict.fromkeys(os.path.abspath(os.fspath(f)) for f in folders):
            token = secrets.token_hex(16)
            probe = os.path.join(folder, PROBE_PREFIX + token)
            try:
                Path(folder).mkdir(parents=True, exist_ok=True)
                with open(probe, "x", encoding="utf-8") as f:
                    f.write(token)
            except OSError as e:
                raise BatchError(f"{folder}: cannot write into the output folder: {e}") from e
            probes[probe] = token
        found = client.run(_storage_problems, probes, sizes, on_error="return")
    finally:
        for probe in probes:
            try:
                os.remove(probe)
            except FileNotFoundError:
                pass
    names = _labels(client, {w: found[w][0] for w in found if isinstance(found[w], tuple)})
    lines = []
    for worker, result in sorted(found.items()):
        label = names.get(worker, worker)
        if isinstance(result, BaseException):
            lines.append(f"worker {label}: the storage check failed there: {result!r}")
        else:
            lines.extend(f"worker {label} {problem}" for problem in result[1])
    if lines:
        raise BatchError("shared storage: the workers do not see what this client sees:\n  "
                         + "\n  ".join(lines) + f"\n{SHARED[0].upper()}{SHARED[1:]}")
