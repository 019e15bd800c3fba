"""Serial port names on Windows, macOS and Linux: what kind a name is, whether it can work on this
system, the order to list ports in, and the ports pyserial finds.

    Windows   COM3, COM12, or the device path \\\\.\\COM12 (pyserial adds \\\\.\\ itself above COM8);
              virtual pairs such as com0com's \\\\.\\CNCA0
    macOS     /dev/cu.usbserial-A1B2C3 (the callout device, what pyserial lists) or
              /dev/tty.usbserial-A1B2C3 (pyserial opens it non-blocking, so it works too)
    Linux     /dev/ttyUSB0, /dev/ttyACM0, /dev/ttyS0, /dev/serial/by-id/..., a pty or a symlink
    anywhere  pyserial URLs: socket://host:port, rfc2217://host:port, loop://, spy://...

Nothing here imports pyserial until `list_ports()` is called, and nothing is POSIX-only.
"""

from __future__ import annotations

import os
import re
import sys

__all__ = [
    "PortNameError",
    "check_port",
    "current_system",
    "default_port",
    "example_port",
    "list_ports",
    "port_kind",
    "port_sort_key",
]

# Systems as this module names them.
WINDOWS, MACOS, POSIX = "windows", "macos", "posix"
SYSTEMS = (WINDOWS, MACOS, POSIX)

_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*://")
_WINDOWS_COM = re.compile(r"^(?:\\\\\.\\)?COM([1-9][0-9]{0,2})$", re.IGNORECASE)
_WINDOWS_DEVICE = re.compile(r"^\\\\\.\\[^\\/]+$")           # \\.\NAME: any Win32 device
_MACOS = re.compile(r"^/dev/(?:cu|tty)\.[^/]+$")
_DIGITS = re.compile(r"(\d+)")

_EXAMPLES = {WINDOWS: ("COM3", "COM4"),
             MACOS: ("/dev/cu.usbserial-A1B2C3", "/dev/cu.usbserial-D4E5F6"),
             POSIX: ("/dev/ttyUSB0", "/dev/ttyUSB1")}
_NAMES = {WINDOWS: "Windows", MACOS: "macOS", POSIX: "Linux"}


class PortNameError(ValueError):
    """A port name that cannot name a serial port on this system."""


def current_system(platform: str | None = None) -> str:
    """"windows", "macos" or "posix" (Linux, the BSDs, Cygwin) for `platform` (sys.platform)."""
    platform = sys.platform if platform is None else platform
    if platform == "win32":
        return WINDOWS
    if platform == "darwin":
        return MACOS
    return POSIX


def _system(system: str | None) -> str:
    if system is None:
        return current_system()
    if system not in SYSTEMS:
        raise ValueError(f"system: expected one of {SYSTEMS}, got {system!r}")
    return system


def port_kind(name: str) -> str:
    """What `name` looks like: "url", "windows", "macos", "posix" (another absolute POSIX path),
    "relative" (a bare name or relative path) or "empty"."""
    text = str(name).strip()
    if not text:
        return "empty"
    if _URL.match(text):
        return "url"
    if _WINDOWS_COM.match(text) or _WINDOWS_DEVICE.match(text):
        return WINDOWS
    if _MACOS.match(text):
        return MACOS
    if text.startswith("/"):
        return POSIX
    return "relative"


def check_port(name: str | os.PathLike, system: str | None = None, what: str = "port") -> str:
    """The port name to open, stripped (and on Windows, COMn upper-cased), or PortNameError (a
    ValueError starting with `what`) when it cannot work on `system` (default: this one): an empty
    name, a Windows name on macOS or Linux, a POSIX device path on Windows. URLs always pass;
    pyserial checks their scheme when it opens them."""
    system = _system(system)
    if not isinstance(name, (str, os.PathLike)):
        raise PortNameError(f"{what}: expected a port name or URL as text, got {name!r}")
    text = os.fspath(name).strip()
    kind = port_kind(text)
    example = example_port(0, system)
    if kind == "empty":
        raise PortNameError(f"{what}: expected a serial port ({example}) or a URL "
                            "(socket://host:port), got an empty name")
    if kind == WINDOWS and system != WINDOWS:
        raise PortNameError(f"{what}: {text!r} is a Windows port name; on {_NAMES[system]} "
                            f"serial ports look like {example}")
    if kind in (MACOS, POSIX) and system == WINDOWS:
        raise PortNameError(f"{what}: {text!r} is a macOS or Linux device path; on Windows "
                            f"serial ports look like {example}")
    if kind == WINDOWS:
        com = _WINDOWS_COM.match(text)
        if com:
            prefix = text[:len(text) - len(com.group(1)) - 3]
            text = prefix + "COM" + com.group(1)
    return text


def example_port(index: int = 0, system: str | None = None) -> str:
    """A typical name of the `index`-th (0 or 1) USB serial adapter on `system`, for help text."""
    return _EXAMPLES[_system(system)][index]


def default_port(index: int = 0, system: str | None = None) -> str:
    """The port a new setup tries for the glove (index 0) or tracker (1): where the first USB
    serial adapters usually appear on Linux (/dev/ttyUSB0) and Windows (COM3, since COM1 and COM2
    are the board's own). On macOS adapters are named after their serial number, so there is no
    name to guess: empty, which makes the user pick a listed port."""
    system = _system(system)
    if system == MACOS:
        return ""
    return _EXAMPLES[system][index]


def port_sort_key(name: str) -> tuple:
    """Natural order, case-insensitive: COM2 < COM10, /dev/ttyUSB2 < /dev/ttyUSB10; \\\\.\\COM12
    sorts as COM12."""
    text = str(name)
    if text.startswith("\\\\.\\"):
        text = text[4:]
    parts = _DIGITS.split(text)
    return tuple(int(p) if i % 2 else p.casefold() for i, p in enumerate(parts))


def list_ports() -> list[tuple[str, str]]:
    """Serial ports on this machine as (device, description), in natural order of the device
    (pyserial's serial.tools.list_ports, which lists COMn on Windows, /dev/cu.* on macOS and
    /dev/tty* on Linux)."""
    import serial.tools.list_ports as lp  # noqa: PLC0415  (only when asked)

    ports = [(port.device, port.description or port.device) for port in lp.comports()]
    return sorted(ports, key=lambda p: (port_sort_key(p[0]), p[0]))
