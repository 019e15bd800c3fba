"""Files written whole or not at all: a temporary file beside the target, fsynced, renamed over it.

Every file HandSculpt finishes (an imported log, a batch output, a manifest, a .blend export)
goes through `atomic_path` or `atomic_open`. The data is written to a temporary file in the
target's own folder (so the rename never crosses file systems), flushed and fsynced, and then
renamed over the target with os.replace; the folder is fsynced so the rename itself survives a
power cut. A failure at any point (a full disk, a permission error, an exception in the caller's
code) removes the temporary file and leaves whatever was at the target as it was.

The target is replaced, never written through: when it is a symbolic link, the link itself is
replaced by the new file and the file it pointed to is left untouched (this is what rename does;
writing through a link would change a file elsewhere that the user never named).

Errors of the operating system come out as WriteError, whose message is one line naming the
file and the reason ("cannot write out/take.hslog.gz: No space left on device").

Temporary names are `.NAME.tmp-PID-RANDOM`: hidden, and recognisable (`is_temporary`) so that
the leftovers of a killed process can be found and removed.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
from pathlib import Path
from typing import IO, Iterator

__all__ = ["WriteError", "atomic_open", "atomic_path", "describe", "fsync_folder",
           "is_temporary", "temporary_name"]

TMP_MARK = ".tmp-"

# How the finished temporary file is opened to fsync it: Windows flushes only a handle opened
# for writing (FlushFileBuffers needs write access; os.fsync of a read-only one is "Permission
# denied"), POSIX any handle (read-only, so that a file its writer made read-only still works).
_FSYNC_FLAGS = os.O_RDWR if os.name == "nt" else os.O_RDONLY


class WriteError(OSError):
    """A file could not be written; str() is one line naming the file and the reason."""

    def __init__(self, path: os.PathLike | str, reason: str):
        super().__init__(f"cannot write {os.fspath(path)}: {reason}")
        self.path = os.fspath(path)
        self.reason = reason

    def __str__(self) -> str:       # OSError's own str() would prefix an errno
        return self.args[0]


def describe(exc: BaseException) -> str:
    """The reason of an OSError, without its errno and file name ('No space left on device')."""
    if isinstance(exc, WriteError):
        return exc.reason
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc) or type(exc).__name__


def temporary_name(target: Path) -> Path:
    """A fresh temporary path beside target (same folder, hence the same file system)."""
    return target.with_name(f".{target.name}{TMP_MARK}{os.getpid()}-{secrets.token_hex(4)}")


def is_temporary(path: Path, target_name: str | None = None) -> bool:
    """Whether path is a temporary file of atomic_path (of target_name, when given)."""
    name = path.name
    if not (name.startswith(".") and TMP_MARK in name):
        return False
    return target_name is None or name.startswith(f".{target_name}{TMP_MARK}")


def fsync_folder(folder: Path) -> None:
    """fsync a folder, so that a rename inside it is on disk (a no-op where folders can't be)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _check_target(target: Path) -> None:
    """Refuses targets that cannot become a regular file: a folder, a device, a FIFO."""
    try:
        st = os.stat(target, follow_symlinks=False)
    except FileNotFoundError:
        parent = target.parent
        if not parent.is_dir():
            reason = "is not a folder" if parent.exists() else "does not exist"
            raise WriteError(target, f"its folder {parent} {reason}") from None
        return
    except OSError as exc:
        raise WriteError(target, describe(exc)) from None
    if stat.S_ISDIR(st.st_mode):
        raise WriteError(target, "it is a folder")
    if not (stat.S_ISREG(st.st_mode) or stat.S_ISLNK(st.st_mode)):
        raise WriteError(target, "it is not a regular file (a device, FIFO or socket)")


@contextlib.contextmanager
def atomic_path(target: os.PathLike | str) -> Iterator[Path]:
    """Yields a temporary path beside target for the caller (or a library: Blender, an
    exporter) to write; on a clean exit it is fsynced and renamed over target. On an exception
    it is removed and target is untouched; OSErrors come out as WriteError naming target."""
    target = Path(target)
    _check_target(target)
    tmp = temporary_name(target)
    try:
        yield tmp
        if not tmp.is_file():
            raise WriteError(target, "nothing was written")
        fd = os.open(tmp, _FSYNC_FLAGS)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
        fsync_folder(target.parent)
    except WriteError:
        _remove(tmp)
        raise
    except OSError as exc:
        _remove(tmp)
        raise WriteError(target, describe(exc)) from exc
    except BaseException:
        _remove(tmp)
        raise


@contextlib.contextmanager
def atomic_open(target: os.PathLike | str, mode: str = "wb", **kwargs) -> Iterator[IO]:
    """open(target, mode) through a temporary file: see atomic_path. mode is 'w' or 'wb'
    (with an optional 't'); kwargs go to open()."""
    if mode.replace("t", "") not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode must be 'w' or 'wb', not {mode!r}")
    with atomic_path(target) as tmp:
        try:
            f = open(tmp, mode, **kwargs)
        except OSError as exc:
            raise WriteError(target, describe(exc)) from exc
        try:
            yield f
            f.flush()
        finally:
            f.close()


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink()
