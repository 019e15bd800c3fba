"""The HSLOG format's constants and limits, its warnings and error, and the log in memory
(GloveLog): what the writer, the reader, replay and CSV import share. See `handsculpt.logs` for
the format itself."""

from __future__ import annotations

import dataclasses
import os
import stat
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..hands import HANDS, check_hands

MAGIC = "#handsculpt-log"             # the first text of every log's header line
FORMAT = "HSLOG"
# The newest version this package reads and writes. Version 2 adds the kinds "angles" and
# "tracker"; glove and joints lines are the same in both, so the writer marks glove and joints logs
# version 1 (WRITE_VERSION), and a HandSculpt from before version 2 still reads them. Version 3
# is the two-hand log (TWO_HAND_VERSION), and only it: a log of one hand is still written as
# version 1 or 2.
VERSION = 3
VERSIONS = (1, 2, 3)                  # the versions this package reads
TWO_HAND_VERSION = 3
# The newest version of a one-hand log.
ONE_HAND_VERSION = 2
KINDS = ("glove", "joints", "angles", "tracker")
# The kinds each version knows, and the version the writer puts on each kind of one-hand log:
# the oldest that knows it.
VERSION_KINDS = {1: ("glove", "joints"), 2: KINDS, 3: KINDS}
WRITE_VERSION = {"glove": 1, "joints": 1, "angles": 2, "tracker": 2}
# The hand of one-hand data that names none (what every log before hand ids was).
DEFAULT_HAND = "right"
# Header fields of a two-hand log that both hands share; everything else may differ per hand
# (in "hand_headers").
SHARED_KEYS = ("format", "version", "kind", "sensors", "joints", "layout", "units", "clock",
               "created", "hands", "hand_headers", "hand")
# Joint angles per sample of an "angles" log: always the hand model's 22 (hand.SENSOR_NAMES).
ANGLES = 22
# Values in the optional pose group: x y z qw qx qy qz.
POSE_VALUES = 7
POSE_FIELDS = ("position x", "position y", "position z", "orientation w", "orientation x",
               "orientation y", "orientation z")
# Quaternions shorter than this cannot be normalised.
_MIN_QUAT_NORM = 1e-9
# Reader limits. A sample line of MAX_JOINTS joints with a pose, each number in repr's 25
# characters at most, is 77 KB; a longer line is damage, and the cap bounds the memory one line can
# take however the file was made.
MAX_LINE_BYTES = 1 << 20
# The header holds calibration tables and the hand model, a few kilobytes; 16 MiB leaves room for
# any `extra` a recording application adds.
MAX_HEADER_BYTES = 1 << 24
# Sensor bytes per glove sample (a CyberGlove has 18 or 22) and joints per joints sample (26 in
# OpenXR): far above any device, low enough that every valid line fits MAX_LINE_BYTES.
MAX_SENSORS = 256
MAX_JOINTS = 1024                     # joints per joints sample at most (see MAX_SENSORS)
# Sample times (seconds): 1e10 s is three centuries, past any monotonic clock and Unix time, so a
# larger time is damage or a unit mistake (milliseconds since 1970 are 1.7e12), and spans of
# such times stay exact enough to count frames at any rate.
MAX_TIME = 1e10
# Joint angles (degrees) of an "angles" log: no joint turns more than a few hundred degrees, and
# an angle past ±1e4 (28 turns) is damage or a unit mistake (a raw count read as degrees), refused
# like any out-of-limit value.
MAX_ANGLE = 1e4


class LogWarning(UserWarning):
    """Base of the warnings about glove logs."""


class LogTruncatedWarning(LogWarning):
    """The log ends early (cut-off last line, missing gzip trailer); what came before is intact."""


class CsvRangeWarning(LogWarning):
    """CSV sensor values fell outside 0..255 after scaling and were clipped."""


class LogFormatError(ValueError):
    """A log (or CSV) that breaks the format; names the file, the line and what was wrong."""

    def __init__(self, path: Any, line: int | None, reason: str):
        self.path = str(path)
        self.line = line
        self.reason = reason
        where = self.path if line is None else f"{self.path}, line {line}"
        super().__init__(f"{where}: {reason}")


class LogTrailingDataWarning(LogWarning):
    """A gzip file has bytes after its last gzip stream (gzip ignores them); they are not read."""


# --------------------------------------------------------------------------------------------------
# Input files

def _not_regular(mode: int) -> str | None:
    """What a file of this st_mode is when it is not a regular file, else None."""
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (a named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "a socket" if stat.S_ISSOCK(mode) else "not a regular file"


def _refuse(path: Any, what: str) -> LogFormatError:
    return LogFormatError(path, None, f"{what}, not a regular file: only a recording saved to a "
                          "file can be read (a pipe or device may block or never end)")


def irregular(path: Any) -> str | None:
    """What `path` is where it is there but not a regular file ("a FIFO (a named pipe)", "a
    device", "a folder"; a symlink counts as what it points to), else None (a regular file, or
    nothing there)."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, TypeError, ValueError):
        return None
    return _not_regular(mode)


def check_regular(path: Any) -> None:
    """A LogFormatError naming `path` where it is not a regular file (a FIFO, a device, a
    folder; a symlink counts as what it points to). A missing file passes: opening it says so."""
    what = irregular(path)
    if what:
        raise _refuse(path, what)


# Opening a FIFO without waiting for a writer: O_NONBLOCK on POSIX. Windows has none (and no
# FIFOs), and its os.set_blocking (CPython 3.12+) works on pipes only: "Invalid function" on a
# file, so the flag is undone only where it was set.
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)


def open_regular(path: Any):
    """open(path, "rb") of a regular file, refusing anything else without blocking: a FIFO is
    opened non-blocking, so that no writer is waited for, and refused (LogFormatError)."""
    fd = os.open(path, os.O_RDONLY | _NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        what = _not_regular(os.fstat(fd).st_mode)
        if what:
            raise _refuse(path, what)
        if _NONBLOCK:
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


# --------------------------------------------------------------------------------------------------
# Hand ids


def declared_hand(header: Any) -> str | None:
    """The hand a one-hand log's header names, or None where it names none: its "hand", else its
    hand_model's "handedness". ValueError naming the field where one is not "left" or "right", or
    the two disagree. The one place that reads a log's hand (the reader, replay, info and the
    importers' file names all ask it)."""
    if not isinstance(header, dict):
        return None
    hand = header.get("hand")
    model = header.get("hand_model")
    handedness = model.get("handedness") if isinstance(model, dict) else None
    for field, value in (("hand", hand), ("hand_model.handedness", handedness)):
        if value is not None and value not in HANDS:
            raise ValueError(f"{field}: expected 'left' or 'right', got {value!r:.60}")
    if hand is not None and handedness is not None and hand != handedness:
        raise ValueError(f"hand: {hand!r} but hand_model.handedness is {handedness!r}")
    return hand if hand is not None else handedness


def log_hand(header: Any) -> str:
    """The hand of a one-hand log: the one its header names (declared_hand), else "right"."""
    return declared_hand(header) or DEFAULT_HAND


def writer_hands(hand: str | None, hands: Any, hand_model: dict | None,
                 hand_headers: Mapping[str, Mapping[str, Any]] | None
                 ) -> tuple[str | None, tuple[str, ...]]:
    """(the one hand a LogWriter names in its header, or None; the hands its log holds) from its
    options, each checked (ValueError naming the option): hand or hands, not both; hand_headers
    only for two hands, keyed by them, not setting a shared field (SHARED_KEYS); no hand model
    whose handedness is another hand. A one-hand log that names no hand holds the hand its
    hand_model says, else right."""
    if hand is not None and hands is not None:
        raise ValueError("give hand= (a one-hand log) or hands= (a two-hand log), not both")
    if hands is not None:
        hands = check_hands(hands)
        hand = hands[0] if len(hands) == 1 else None
    elif hand is not None:
        hand = check_hands([hand])[0]
    two = hands is not None and len(hands) == 2
    if hand_headers and not two:
        raise ValueError("hand_headers: only a two-hand log (hands=('left', 'right')) has them")
    for h, fields in (hand_headers or {}).items():
        if h not in hands or not isinstance(fields, Mapping):
            raise ValueError(f"hand_headers: expected {{hand: {{field: value}}}} for the hands "
                             f"{hands}, got the key {h!r:.40}")
        shared = [key for key in SHARED_KEYS if key in fields]
        if shared:
            raise ValueError(f"hand_headers.{h}: {shared[0]} is a field both hands share")
    for h in hands if two else (hand,):
        model = (hand_headers or {}).get(h, {}).get("hand_model", hand_model)
        declared = declared_hand({"hand_model": model or {}})
        if h is not None and declared not in (None, h):
            where = f"hand_headers.{h}" if two else "hand"
            raise ValueError(f"{where}: the {h} hand's hand_model.handedness is {declared!r}")
    if not two:
        hands = (hand or declared_hand({"hand_model": hand_model or {}}) or DEFAULT_HAND,)
    return hand, hands


# --------------------------------------------------------------------------------------------------
# The log in memory


@dataclasses.dataclass
class GloveLog:
    """A log read into arrays. Rows are samples, oldest first.

    times (n,) float64 seconds; raw (n, sensors) uint8 for glove logs, else None; joints (n, k, 3)
    for joints logs, else None; angles (n, 22) float64 degrees in hand.SENSOR_NAMES order for
    angles logs, else None; position (n, 3) and orientation (n, 4) (w, x, y, z) when any sample
    has a pose (every sample of a tracker log has one), else None, with NaN rows where `has_pose`
    is False.
    """

    header: dict
    times: np.ndarray
    raw: np.ndarray | None = None
    position: np.ndarray | None = None
    orientation: np.ndarray | None = None
    joints: np.ndarray | None = None
    angles: np.ndarray | None = None
    has_pose: np.ndarray | None = None
    path: str | None = None
    skipped: int = 0                                        # malformed lines skipped
    skipped_lines: list = dataclasses.field(default_factory=list)   # (line number, reason)
    truncated: bool = False                                 # the file was cut off

    def __post_init__(self):
        if self.has_pose is None:
            self.has_pose = np.zeros(len(self.times), dtype=bool)

    def __len__(self) -> int:
        return len(self.times)

    @property
    def kind(self) -> str:
        return self.header["kind"]

    @property
    def sensors(self) -> int | None:
        return self.header.get("sensors")

    @property
    def layout(self) -> str | None:
        return self.header.get("layout")

    @property
    def units(self) -> str:
        return self.header.get("units", "cm")

    @property
    def hand(self) -> str:
        """"left" or "right": the header's "hand", else its hand model's handedness, else
        "right" (`log_hand`)."""
        return log_hand(self.header)


def _set_pose_table(log: GloveLog, has_pose: np.ndarray, values: np.ndarray) -> None:
    """Fills position and orientation from the poses of the samples with one (values: 7 each)."""
    log.has_pose = has_pose
    if not has_pose.any():
        return
    table = np.full((len(has_pose), POSE_VALUES), np.nan)
    table[has_pose] = values.reshape(-1, POSE_VALUES)
    log.position, log.orientation = table[:, :3].copy(), table[:, 3:].copy()
