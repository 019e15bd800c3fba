"""The device end of a pseudo-terminal, so emulated devices are opened like real serial ports.

The driver under test opens `port.path` with pyserial (`serial.serial_for_url(path)`), exactly as a
user opens /dev/ttyUSB0. With `link`, the path is a stable symlink to the pty, so that `unplug()`
makes the port disappear and `replug()` brings it back under the same name, as a USB adapter does.

Pseudo-terminals are POSIX (Linux, macOS): on Windows this module imports, but opening a port
raises OSError; a virtual COM pair (com0com) or a socket:// URL serves there instead.
"""

from __future__ import annotations

import os
import select

__all__ = ["PtyPort"]


class PtyPort:
    """With `drop_unread`, a write never blocks: like a UART without flow control, bytes the
    driver does not take within 10 ms are lost (so that an unread pty cannot stall a device that
    streams); without it, a write waits for the driver to read."""

    def __init__(self, link: str | None = None, drop_unread: bool = False):
        self._link = link
        self._drop_unread = drop_unread
        self._master = -1
        self._slave = -1
        self._open()

    def _open(self) -> None:
        try:
            import termios  # noqa: PLC0415  (POSIX only: imported when a port is opened)
            import tty  # noqa: PLC0415
        except ImportError as exc:
            raise OSError(f"emulated serial ports need POSIX pseudo-terminals, which this "
                          f"system lacks ({exc}); use a virtual COM pair or socket://") from None
        self._master, self._slave = os.openpty()
        # Raw mode on our own slave descriptor: no echo, no line editing, 8-bit clean. Keeping it
        # open also keeps the master readable while no driver has the port open.
        tty.setraw(self._slave, termios.TCSANOW)
        os.set_blocking(self._master, False)
        name = os.ttyname(self._slave)
        if self._link:
            tmp = self._link + ".new"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(name, tmp)
            os.replace(tmp, self._link)

    @property
    def path(self) -> str:
        """The path a driver opens."""
        return self._link or os.ttyname(self._slave)

    @property
    def plugged(self) -> bool:
        return self._master >= 0

    def read(self, size: int = 4096, timeout: float = 0.05) -> bytes:
        """Bytes the driver wrote, waiting up to `timeout` seconds; b"" when none (or unplugged)."""
        if self._master < 0:
            return b""
        ready, _, _ = select.select([self._master], [], [], timeout)
        if not ready:
            return b""
        try:
            return os.read(self._master, size)
        except (BlockingIOError, OSError):
            return b""

    def write(self, data: bytes) -> None:
        """Sends bytes to the driver (dropped while unplugged, and with `drop_unread` what it
        does not take in time)."""
        view = memoryview(data)
        while self._master >= 0 and view:
            try:
                written = os.write(self._master, view)
            except BlockingIOError:
                wait = 0.01 if self._drop_unread else 0.05
                _, ready, _ = select.select([], [self._master], [], wait)
                if not ready and self._drop_unread:
                    return
                continue
            except OSError:
                return
            view = view[written:]

    def unplug(self) -> None:
        """The port disappears: the pty is closed and the link removed."""
        for fd in (self._master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = -1
        if self._link and os.path.lexists(self._link):
            os.unlink(self._link)

    def replug(self) -> None:
        """A new pty behind the same link (a link is needed for the path to stay the same)."""
        if self._master < 0:
            self._open()

    def close(self) -> None:
        self.unplug()

    def __enter__(self) -> "PtyPort":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
