"""Batch output locks: one run at a time per output folder, one process per job.

OutputLock holds an exclusive fcntl.flock (msvcrt.locking on Windows), which the kernel drops
however the holder ends, SIGKILL included, so a killed run never leaves a stale lock.
"""

from __future__ import annotations

import datetime
import json
import os
import socket
import time
from pathlib import Path

from .mesh import BatchError

__all__ = ["LOCK_NAME", "OutputLock"]

# The lock file of an output folder (OutputLock).
LOCK_NAME = ".handsculpt-batch.lock"

# How a lock file is opened: not inherited by child processes (O_CLOEXEC on POSIX; Windows has
# none, and os.open's handles are not inheritable there anyway, PEP 446), and in binary mode on
# Windows (O_BINARY: no newline translation of the holder's note).
_OPEN_FLAGS = os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)


# The byte msvcrt.locking locks on Windows: far past the holder's note at the file's start,
# because a Windows lock is mandatory (a locked byte cannot be read by another process, and a
# refused run reads the note to name the holder). Windows locks beyond the end of a file.
_WINDOWS_LOCK_OFFSET = 1 << 30


def _lock_exclusive(fd: int) -> bool:
    """Takes an exclusive lock on the open file fd without waiting; False when another process
    holds it. fcntl.flock on POSIX, msvcrt.locking of one byte (_WINDOWS_LOCK_OFFSET) on
    Windows: both are dropped by the system when the process ends (imported here: neither
    exists everywhere). fd's position is 0 after it."""
    if os.name == "nt":
        import msvcrt
        os.lseek(fd, _WINDOWS_LOCK_OFFSET, os.SEEK_SET)
        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        except OSError:
            return False
        finally:
            os.lseek(fd, 0, os.SEEK_SET)
        return True
    import fcntl
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


class OutputLock:
    """One run at a time in an output folder: an exclusive fcntl.flock (msvcrt.locking on
    Windows) on folder/name (LOCK_NAME; run_job takes one per job too, .NAME.lock, held by the
    process that writes, so a worker left running by a killed parent still holds its job). The
    kernel drops either when its process ends, however it ends (SIGKILL included), so a killed
    run never leaves a stale lock; the file names the holder (pid, host, start time) for the
    error a second run gives, and is removed on release (with the folder, if acquire made it and
    it is still empty). Use as a context manager, or acquire() / release()."""

    def __init__(self, folder: str | os.PathLike, name: str = LOCK_NAME, what: str = "",
                 wait: float = 0.0):
        self.folder = Path(folder)
        self.wait = float(wait)      # seconds to wait for a holder to finish before refusing
        self.path = self.folder / name
        self.what = what or str(self.folder)
        self._fd: int | None = None
        self._made_folder = False

    def acquire(self) -> OutputLock:
        """Takes the lock or raises BatchError naming the run that holds it."""
        if self._fd is not None:
            return self
        self._made_folder = not self.folder.exists()
        deadline = time.monotonic() + self.wait
        while True:
            try:
                self.folder.mkdir(parents=True, exist_ok=True)
                fd = os.open(self.path, _OPEN_FLAGS, 0o644)
            except OSError as exc:
                raise BatchError(f"{self.folder}: cannot be an output folder "
                                 f"({exc.strerror or exc})") from None
            if not _lock_exclusive(fd):
                holder = self._holder(fd)
                os.close(fd)
                if time.monotonic() < deadline:
                    time.sleep(0.2)
                    continue
                raise BatchError(f"{self.what}: in use by another run ({holder}); wait for it "
                                 f"to end or choose another --out") from None
            # The holder may have released (and removed) the file between our open and flock:
            # then this lock is on a file no one else will open; try again with a fresh one.
            try:
                if os.stat(self.path).st_ino == os.fstat(fd).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        since = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
        info = json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "since": since})
        os.ftruncate(fd, 0)
        os.write(fd, info.encode("utf-8") + b"\n")
        self._fd = fd
        return self

    @staticmethod
    def _holder(fd: int) -> str:
        try:
            os.lseek(fd, 0, os.SEEK_SET)
            info = json.loads(os.read(fd, 4096).decode("utf-8"))
            return f"pid {info['pid']}, host {info['host']}, since {info['since']}"
        except (OSError, ValueError, KeyError, TypeError):
            return "it has not written its pid and host yet"

    def release(self) -> None:
        if self._fd is None:
            return
        if os.name == "nt":
            # Windows refuses to remove a file that is open: close it first, then remove it
            # unless another run has opened it meanwhile (it then locks and rewrites it).
            os.close(self._fd)
            self._fd = None
            try:
                self.path.unlink(missing_ok=True)
            except PermissionError:
                pass
        else:
            try:
                self.path.unlink(missing_ok=True)    # while still held: no one has it open locked
            finally:
                os.close(self._fd)
                self._fd = None
        if self._made_folder:
            try:
                self.folder.rmdir()
            except OSError:
                pass                             # not empty: the run wrote something

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
