"""The Blender process of a Dask worker: Blender's Python module runs in one thread only, its
main one (bpy.ops.wm.read_factory_settings, the importers and more crash in any other: seen with
bpy 4.2 and a 100k-vertex PLY), while a Dask worker runs its tasks in a pool of threads. Each
worker process therefore starts one child process (BlenderHost) that runs the tasks in its
main thread, one at a time, and keeps its prepared job (run.prepare) from chunk to chunk.

Tasks and results go over a socket pair as pickles (multiprocessing.connection), so that what
Blender prints on stdout stays out of the way. The child leaves when its parent does (a worker
SIGKILLed leaves no orphan writing a part: it notices within POLL_S), and a child that dies under
a task (a crash in Blender, the OOM killer) is replaced once and the task run again, going on
from its part (the sidecar names the run)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time

__all__ = ["BlenderHost", "call", "main"]

# How often the child checks that its parent is still there (seconds).
POLL_S = 0.25
# Tries of a task whose child died under it.
TRIES = 2


class BlenderHost:
    """A child Python process running tasks in its main thread."""

    def __init__(self):
        from multiprocessing.connection import Connection  # noqa: PLC0415

        ours, theirs = socket.socketpair()
        code = (f"from handsculpt.batch.host import main; main({theirs.fileno()}, "
                f"{os.getpid()})")
        self.proc = subprocess.Popen([sys.executable, "-c", code], pass_fds=(theirs.fileno(),),
                                     stdin=subprocess.DEVNULL)
        theirs.close()
        self.conn = Connection(ours.detach())

    def call(self, fn, task):
        """fn(task, progress=None) in the child; EOFError (or OSError) where it died."""
        self.conn.send((fn, task))
        return self.conn.recv()

    def alive(self) -> bool:
        return self.proc.poll() is None


_HOST: BlenderHost | None = None
_LOCK = threading.Lock()


def call(fn, task):
    """fn(task) in this process's Blender child (started on first use; replaced and the task
    run again once where it dies under it). RuntimeError naming the exit status where it dies
    twice."""
    global _HOST
    with _LOCK:                          # one task at a time in the one Blender
        status = None
        for _ in range(TRIES):
            if _HOST is None or not _HOST.alive():
                _HOST = BlenderHost()
            try:
                return _HOST.call(fn, task)
            except (EOFError, OSError):
                host, _HOST = _HOST, None
                try:
                    status = host.proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    host.proc.kill()
        raise RuntimeError(f"the worker's Blender process died under the task {TRIES} times "
                           f"(exit status {status})")


def _watch(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(POLL_S)


def main(fd: int, parent: int) -> None:
    """The child: tasks from the socket fd, run in this (main) thread, until it closes."""
    from multiprocessing.connection import Connection  # noqa: PLC0415

    threading.Thread(target=_watch, args=(parent,), daemon=True).start()
    conn = Connection(fd)
    while True:
        try:
            fn, task = conn.recv()
        except (EOFError, OSError):
            return
        conn.send(fn(task, progress=None))
