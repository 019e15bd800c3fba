"""Argument types the batch commands share (`handsculpt batch`, `handsculpt worker`): argparse
types that refuse what is not a number of the kind, or not a Dask scheduler's address, with the
text given."""

from __future__ import annotations

import argparse
import math
import os
import shutil
import tempfile

__all__ = ["check_address", "gigabytes", "local_directory", "number", "positive_int",
           "scheduler_address"]

# Dask's address schemes where distributed does not import (else its registry's).
SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
# Schemes whose location is HOST:PORT.
HOST_PORT = ("tcp", "tls", "ws", "wss")


def number(text: str) -> float:
    """A finite number (argparse type); ranges are BatchSettings' to check."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """A positive integer (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def gigabytes(text: str) -> float:
    """A positive size in GB (argparse type)."""
    value = number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive size in GB, got {text!r}")
    return value


def _schemes() -> tuple[str, ...]:
    """The schemes a client can reach a scheduler by: distributed's registered comm backends
    (tcp, tls, ws, wss, ucx and any a plugin adds) but inproc (this process only)."""
    try:
        from distributed.comm import registry  # noqa: PLC0415
    except ImportError:
        return SCHEMES
    found = [name for name in registry.backends if name != "inproc"]
    return tuple(sorted(found, key=lambda n: (SCHEMES + (n,)).index(n))) or SCHEMES


def check_address(text: str) -> str:
    """A Dask scheduler's address, SCHEME://HOST:PORT or HOST:PORT (tcp), as given; ValueError
    saying what is expected where the scheme is not one Dask knows (bogus://x), or the host or
    port is missing or the port is not one, so that the run is refused at once, not after a wait."""
    address = text.strip()
    scheme, sep, location = address.rpartition("://")
    scheme = scheme.lower() if sep else "tcp"
    schemes = _schemes()
    if scheme not in schemes:
        raise ValueError(f"unknown address scheme {scheme + '://'!r} in {text!r}: expected "
                         f"{'://, '.join(schemes)}:// (e.g. tcp://HOST:8786)")
    if scheme in HOST_PORT:
        host, colon, port = location.rpartition(":")
        if not colon or location.endswith("]"):          # no port (IPv6: [::1])
            host, port = location, ""
        if not host.strip("[]") or "/" in host:
            raise ValueError(f"no host in {text!r}: expected {scheme}://HOST:PORT")
        if not port:
            raise ValueError(f"no port in {text!r}: expected {scheme}://HOST:PORT (a "
                             "scheduler listens on 8786 unless told otherwise)")
        if not (port.isdigit() and 0 < int(port) < 65536):
            raise ValueError(f"bad port {port!r} in {text!r}: expected {scheme}://HOST:PORT "
                             "with a port 1 .. 65535")
    elif not location:
        raise ValueError(f"no location in {text!r}: expected {scheme}://ADDRESS")
    return f"{scheme}://{location}" if sep else address


def scheduler_address(text: str) -> str:
    """A Dask scheduler's address (argparse type): check_address."""
    try:
        return check_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def local_directory(text: str) -> str:
    """A worker's scratch folder (argparse type), as given: an existing folder this process can
    write in (tried: a folder made in it and removed), or a new one whose parent is such a folder
    (made by Dask). ArgumentTypeError naming the path where it is a file, cannot be written, or
    its parent is missing (a typo, not a tree to make)."""
    path = os.path.abspath(os.path.expanduser(text))
    if os.path.lexists(path) and not os.path.isdir(path):
        raise argparse.ArgumentTypeError(f"{text}: not a folder (a file is there)")
    folder = path if os.path.isdir(path) else os.path.dirname(path)
    if not os.path.isdir(folder):
        raise argparse.ArgumentTypeError(f"{text}: its parent folder {folder} does not exist")
    try:
        shutil.rmtree(tempfile.mkdtemp(prefix=".handsculpt-probe-", dir=folder))
    except OSError as exc:
        raise argparse.ArgumentTypeError(
            f"{text}: cannot write in {folder} ({exc.strerror or exc})") from None
    return text
