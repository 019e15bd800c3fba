"""Reading glove logs: read_log streams a file (gzip inflated piece by piece) through the line
splitter and the header and sample parsers into a GloveLog, within the format's limits."""

from __future__ import annotations

import array
import math
import os
import warnings
import zlib
from typing import Any, Iterable, Iterator

import numpy as np

from ..rotations import MAX_COORDINATE
from .format import (
    _MIN_QUAT_NORM,
    ANGLES,
    MAX_ANGLE,
    MAX_HEADER_BYTES,
    MAX_LINE_BYTES,
    MAX_TIME,
    POSE_FIELDS,
    POSE_VALUES,
    TWO_HAND_VERSION,
    GloveLog,
    LogFormatError,
    LogTrailingDataWarning,
    LogTruncatedWarning,
    _set_pose_table,
    open_regular,
)
from .header import hand_header, parse_header

_GZIP_MAGIC = b"\x1f\x8b"
# Bytes read from a log file at a time (and fed to the gzip decompressor).
_GZIP_CHUNK = 1 << 16
# Most bytes the decompressor hands out per call: a few kilobytes of gzip can inflate to
# gigabytes, and this keeps what is inflated but not yet parsed small.
_INFLATE_CHUNK = 1 << 18


class _Bytes:
    """The bytes of a log file in pieces of bounded size, inflated on the fly when it is gzip.

    Iterating yields the pieces; afterwards `short` says why the data ended early (a damaged or
    unfinished gzip stream), or is None. At most _GZIP_CHUNK compressed and _INFLATE_CHUNK
    inflated bytes are held at a time, however far the file inflates.
    """

    def __init__(self, handle: Any, path: Any, on_error: str):
        self.handle = handle
        self.path = path
        self.on_error = on_error
        self.short: str | None = None
        self.trailing: int | None = None    # the file offset of bytes after the gzip streams
        self.gzip = False

    def __iter__(self) -> Iterator[bytes]:
        first = self.handle.read(_GZIP_CHUNK)
        self.gzip = first.startswith(_GZIP_MAGIC)
        if not self.gzip:
            chunk = first
            while chunk:
                yield chunk
                chunk = self.handle.read(_GZIP_CHUNK)
            return
        yield from self._inflate(first)

    def _inflate(self, pending: bytes) -> Iterator[bytes]:
        offset = 0                  # the file offset of pending[0]
        while pending:              # one gzip member per pass
            inflater = zlib.decompressobj(wbits=zlib.MAX_WBITS | 16)
            full = False            # the last call stopped at the output cap: more may follow
            while not inflater.eof:
                if not pending and not full:
                    pending = self.handle.read(_GZIP_CHUNK)
                    if not pending:
                        self.short = "no gzip trailer (the writer was probably killed)"
                        return
                before = inflater.copy()
                try:
                    out = inflater.decompress(pending, _INFLATE_CHUNK)
                except zlib.error as exc:
                    # Feed the same bytes again one at a time from the state before them: that
                    # yields what they hold up to the damage and finds the byte zlib refuses.
                    at = offset + (yield from self._up_to_damage(before, pending))
                    if self.on_error == "raise":
                        raise LogFormatError(self.path, None, f"corrupt gzip data at byte {at} "
                                             f"of the file ({exc})") from None
                    self.short = f"corrupt gzip data at byte {at} ({exc}; kept what came before)"
                    return
                full = len(out) == _INFLATE_CHUNK
                rest = inflater.unused_data if inflater.eof else inflater.unconsumed_tail
                offset += len(pending) - len(rest)
                pending = rest
                if out:
                    yield out
            if len(pending) < len(_GZIP_MAGIC):
                pending += self.handle.read(_GZIP_CHUNK)
            # Zero bytes after a member are padding (a tape's or a block device's), which gzip
            # skips without a word: skipped here too, up to the next member or the end.
            while pending[:1] == b"\0":
                rest = pending.lstrip(b"\0")
                offset += len(pending) - len(rest)
                pending = rest
                if len(pending) < len(_GZIP_MAGIC):
                    more = self.handle.read(_GZIP_CHUNK)
                    if not more:
                        break
                    pending += more
            if pending and not pending.startswith(_GZIP_MAGIC):
                self.trailing = offset  # what gzip ignores as "trailing garbage"; said, not read
                return

    @staticmethod
    def _up_to_damage(state: Any, data: bytes) -> Iterator[bytes]:
        """Feeds `data` byte by byte to a decompressor `state`, yielding the output; returns the
        index of the byte zlib refuses (the last one if none is refused)."""
        for i in range(len(data)):
            piece = data[i:i + 1]
            full = True
            try:
                while piece or full:
                    out = state.decompress(piece, _INFLATE_CHUNK)
                    piece, full = state.unconsumed_tail, len(out) == _INFLATE_CHUNK
                    if out:
                        yield out
            except zlib.error:
                return i
        return max(len(data) - 1, 0)


class _Lines:
    """Splits pieces of bytes into lines without their LF.

    A line longer than its limit (`first_limit` for line 1, `limit` after) is not kept: it comes
    out as None once its LF arrives, so one line never holds more than its limit in memory.
    Afterwards `tail` is the length of a last line that has no LF (0 when the data ends with one).
    """

    def __init__(self, pieces: Iterable[bytes], first_limit: int, limit: int):
        self.pieces = pieces
        self.first_limit = first_limit
        self.limit = limit
        self.tail = 0

    def __iter__(self) -> Iterator[bytes | None]:
        carry: list[bytes] = []     # the start of the current line
        held = 0                    # its length so far, counted even once dropped
        dropped = False             # the current line passed its limit
        limit = self.first_limit
        for piece in self.pieces:
            parts = piece.split(b"\n")
            for part in parts[:-1]:
                held += len(part)
                if dropped or held > limit:
                    yield None
                else:
                    yield b"".join(carry) + part if carry else part
                carry, held, dropped, limit = [], 0, False, self.limit
            part = parts[-1]
            held += len(part)
            if held > limit:
                carry, dropped = [], True
            elif part and not dropped:
                carry.append(part)
        self.tail = held


class _BadLine(Exception):
    pass


def _number(token: str, field: str, limit: float = MAX_COORDINATE) -> float:
    try:
        value = float(token)
    except ValueError:
        raise _BadLine(f"{field}: expected a number, got {token[:40]!r}") from None
    if not math.isfinite(value):
        raise _BadLine(f"{field}: expected a finite number, got {token!r}")
    if abs(value) > limit:
        raise _BadLine(f"{field}: {token} is beyond ±{limit:g}, the limit for this field")
    return value


def _parse_pose(tokens: list[str]) -> list[float]:
    pose = [_number(token, field) for token, field in zip(tokens, POSE_FIELDS)]
    if math.hypot(*pose[3:]) < _MIN_QUAT_NORM:
        raise _BadLine("orientation: quaternion has zero length")
    return pose


def read_log(path: str | os.PathLike, on_error: str = "raise", *,
             hand: str | None = None) -> GloveLog:
    """Reads an HSLOG file of version 1, 2 or 3 (plain or gzip) into a GloveLog.

    hand: of a one-hand log, None or its own hand (another is a LogFormatError); of a two-hand
    log (version 3), the hand to read, which it must hold: hand=None is a LogFormatError saying
    to pass hand= or use `read_hands`, which reads both.

    A cut-off last line (no LF) or a missing gzip trailer gives a LogTruncatedWarning and the data
    before it. A malformed line raises LogFormatError (a ValueError naming the file, the line
    number and the problem) with on_error="raise"; with on_error="skip" it is skipped and counted
    in `skipped` / `skipped_lines`. A bad or missing header always raises, and so does damaged
    gzip data with on_error="raise" (naming its byte offset in the file; "skip" keeps what came
    before it, with a LogTruncatedWarning).

    The file is read as a stream, gzip inflated piece by piece: memory holds the samples read, not
    the file. Limits, each refusing what no real log holds: a sample line (or comment) of at most
    MAX_LINE_BYTES, a header of at most MAX_HEADER_BYTES, at most MAX_SENSORS sensors or
    MAX_JOINTS joints, times within ±MAX_TIME s, angles within ±MAX_ANGLE degrees, positions,
    joints and quaternion components within ±MAX_COORDINATE.
    """
    logs = read_file(path, on_error, want=hand, stacklevel=3)
    if None in logs:
        log = logs[None]
        if hand is not None and hand != log.hand:
            raise LogFormatError(path, None, f"hand: asked for the {hand} hand; the log is of "
                                 f"the {log.hand} hand")
        return log
    return logs[hand]


def read_file(path: str | os.PathLike, on_error: str, *, want: str | None | bool = False,
              stacklevel: int = 2) -> dict[str | None, GloveLog]:
    """The logs of a file: {None: log} for a one-hand log, {hand: log} for each hand of a
    two-hand log (HANDS order). want: False reads any; None refuses a two-hand log (read_log
    without hand=); a hand refuses a two-hand log without it. stacklevel: the truncation
    warning's, counted from here (2: the caller)."""
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error: expected 'raise' or 'skip', got {on_error!r}")
    with open_regular(path) as handle:
        source = _Bytes(handle, path, on_error)
        pieces = iter(source)
        lines = _Lines(pieces, MAX_HEADER_BYTES, MAX_LINE_BYTES)
        numbered = enumerate(lines, start=1)
        first = next(numbered, None)
        if first is None:
            if lines.tail:
                problem = "no complete header line"
            else:
                problem = f"nothing to read ({source.short})" if source.short else "empty file"
            raise LogFormatError(path, 1, problem)
        header = parse_header(first[1], path)
        _check_wanted(header, path, want)
        try:
            logs, last_line = _read_samples(numbered, header, path, on_error)
        except LogFormatError as bad_line:
            if source.gzip and bad_line.line is not None:
                # Damaged gzip data can inflate to malformed lines before zlib notices (a
                # checksum is only checked at the end): the damage is the real problem.
                try:
                    for _ in pieces:
                        pass
                except LogFormatError as damage:
                    raise LogFormatError(path, None, f"{damage.reason}; line {bad_line.line} "
                                         f"before it is malformed: {bad_line.reason}") from None
            raise
    if source.trailing is not None:
        warnings.warn(f"{path}: bytes after the end of the gzip data, from byte "
                      f"{source.trailing} of the file, are not part of the log and were ignored",
                      LogTrailingDataWarning, stacklevel=stacklevel)
    truncation = []
    if source.short:
        truncation.append(source.short)
    if lines.tail:
        truncation.append(f"line {last_line + 1} is cut off ({lines.tail} bytes dropped)")
    if truncation:
        for log in logs.values():
            log.truncated = True
        warnings.warn(f"{path}: the log is truncated: {'; '.join(truncation)}",
                      LogTruncatedWarning, stacklevel=stacklevel)
    return logs


def _check_wanted(header: dict, path: Any, want: str | None | bool) -> None:
    """A two-hand log read for one hand holds it, and read_log names the hand to read."""
    if header["version"] != TWO_HAND_VERSION or want is False:
        return
    hands = header["hands"]
    if want is None:
        raise LogFormatError(path, None, f"a two-hand log (hands {', '.join(hands)}): pass "
                             "hand='left' or hand='right' to read_log, or read both with "
                             "read_hands")
    if want not in hands:
        raise LogFormatError(path, None, f"hand: asked for the {want!r:.40} hand; the log holds "
                             f"{' and '.join(hands)}")


class _Columns:
    """The samples of one hand as they are read, in compact arrays."""

    def __init__(self):
        self.times = array.array("d")
        self.raws = bytearray()
        self.values = array.array("d")       # joint coordinates, or the angles of an angles log
        self.pose_values = array.array("d")
        self.has_pose = bytearray()
        self.last_time = -math.inf

    def add(self, t: float, raw: bytes | None, values: list | None, pose: list | None) -> None:
        self.last_time = t
        self.times.append(t)
        self.has_pose.append(pose is not None)
        if pose is not None:
            self.pose_values.extend(pose)
        if raw is not None:
            self.raws += raw
        elif values is not None:
            self.values.extend(values)

    def log(self, header: dict, path: Any, skipped: list, width: int) -> GloveLog:
        n = len(self.times)
        kind = header["kind"]
        log = GloveLog(header=header, times=_float_array(self.times), path=str(path),
                       skipped=len(skipped), skipped_lines=list(skipped))
        if kind == "glove":
            log.raw = (np.frombuffer(self.raws, dtype=np.uint8) if n else
                       np.zeros(0, np.uint8)).reshape(n, width)
        elif kind == "joints":
            log.joints = _float_array(self.values).reshape(n, header["joints"], 3)
        elif kind == "angles":
            log.angles = _float_array(self.values).reshape(n, ANGLES)
        _set_pose_table(log, np.frombuffer(self.has_pose, dtype=bool) if n else
                        np.zeros(0, bool), _float_array(self.pose_values))
        return log


def _read_samples(numbered: Iterator[tuple[int, bytes | None]], header: dict, path: Any,
                  on_error: str) -> tuple[dict[str | None, GloveLog], int]:
    """Parses the sample lines after the header into compact arrays, per hand for a two-hand
    log; returns {None: log} (one hand) or {hand: log} (two-hand log) and the number of the
    last complete line. Skipped lines are the file's: each hand's log lists them all."""
    kind = header["kind"]
    glove = kind == "glove"
    width = {"glove": header.get("sensors"), "joints": 3 * header.get("joints", 0),
             "angles": ANGLES, "tracker": 0}[kind]
    data_tokens = 1 if glove else width
    # Field counts a line may have: the data alone, or the data and a pose (a tracker line is
    # only its pose); a two-hand log's lines start with the hand.
    tagged = header["version"] == TWO_HAND_VERSION
    counts = (1 + POSE_VALUES,) if kind == "tracker" else (1 + data_tokens,
                                                           1 + data_tokens + POSE_VALUES)
    what = {"glove": "time, sensor hex", "joints": f"time, {width} joint coordinates",
            "angles": f"time, {ANGLES} angles", "tracker": "time, x y z qw qx qy qz"}[kind]
    if tagged:
        counts = tuple(count + 1 for count in counts)
        what = "hand, " + what
    hands = tuple(header["hands"]) if tagged else (None,)
    columns = {hand: _Columns() for hand in hands}
    # The values' names for their errors, made once per log rather than for every value read.
    fields = [f"joint {i // 3} {'xyz'[i % 3]}" for i in range(width)] if kind == "joints" else \
        [f"angle {_sensor_name(i)}" for i in range(width)] if kind == "angles" else []
    skipped: list[tuple[int, str]] = []
    number = 1
    for number, line in numbered:
        try:
            if line is None:
                raise _BadLine(f"longer than {MAX_LINE_BYTES} bytes (the limit for a line)")
            text = line.decode("ascii").strip()
            if not text or text.startswith("#"):
                continue
            tokens = text.split()
            if len(tokens) not in counts:
                if kind == "tracker":
                    raise _BadLine(f"expected {counts[0]} fields ({what}), got {len(tokens)}")
                raise _BadLine(f"expected {counts[0]} fields ({what}) or {counts[1]} (with a "
                               f"pose), got {len(tokens)}")
            hand = tokens.pop(0) if tagged else None
            if hand not in columns:
                raise _BadLine(f"hand: expected {' or '.join(map(repr, hands))} (the header's "
                               f"hands), got {hand[:40]!r}")
            into = columns[hand]
            t = _number(tokens[0], "time", MAX_TIME)
            last_time = into.last_time
            if t < last_time:
                raise _BadLine(f"time: {tokens[0]} is before the previous "
                               f"{hand + ' ' if tagged else ''}sample's {last_time!r}")
            raw = coords = None
            if glove:
                digits = tokens[1]
                if len(digits) != 2 * width:
                    raise _BadLine(f"sensors: expected {2 * width} hex digits ({width} sensors), "
                                   f"got {len(digits)}")
                try:
                    raw = bytes.fromhex(digits)
                except ValueError:
                    raise _BadLine(f"sensors: not hexadecimal: {digits!r}") from None
            elif kind == "joints":
                coords = [_number(token, field)
                          for token, field in zip(tokens[1:1 + width], fields)]
            else:
                coords = [_number(token, field, MAX_ANGLE)
                          for token, field in zip(tokens[1:1 + width], fields)]
            pose = _parse_pose(tokens[1 + data_tokens:]) if len(tokens) > 1 + data_tokens else None
        except UnicodeDecodeError:
            reason = "not ASCII text"
        except _BadLine as exc:
            reason = str(exc)
        else:
            into.add(t, raw, coords, pose)
            continue
        if on_error == "raise":
            raise LogFormatError(path, number, reason)
        skipped.append((number, reason))

    if not tagged:
        return {None: columns[None].log(header, path, skipped, width)}, number
    return {hand: columns[hand].log(hand_header(header, hand), path, skipped, width)
            for hand in hands}, number


def _sensor_name(index: int) -> str:
    from ..hand import SENSOR_NAMES

    return f"{index} ({SENSOR_NAMES[index]})"


def _float_array(values: array.array) -> np.ndarray:
    """A float64 array on the memory of `values`, without a copy."""
    return np.frombuffer(values, dtype=np.float64) if len(values) else np.zeros(0)
