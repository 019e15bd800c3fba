"""Reading glove logs: read_log streams a file (gzip inflated piece by piece) through the line
splitter and the header and sample parsers into a GloveLog, within the format's limits."""

from __future__ import annotations

import array
import json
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
    MAGIC,
    MAX_ANGLE,
    MAX_HEADER_BYTES,
    MAX_JOINTS,
    MAX_LINE_BYTES,
    MAX_SENSORS,
    MAX_TIME,
    POSE_FIELDS,
    POSE_VALUES,
    VERSION_KINDS,
    VERSIONS,
    GloveLog,
    LogFormatError,
    LogTruncatedWarning,
    _set_pose_table,
)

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
            if not pending.startswith(_GZIP_MAGIC):
                return  # trailing padding, as gzip itself ignores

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


def _parse_header(line: bytes | None, path: Any) -> dict:
    if line is None:
        raise LogFormatError(path, 1, f"header: longer than {MAX_HEADER_BYTES} bytes (the "
                             "limit for a header line)")
    # utf-8-sig: a BOM, as some Windows editors write, is not part of the magic.
    text = line.decode("utf-8-sig", errors="replace").rstrip("\r")
    if not text.startswith(MAGIC + " "):
        raise LogFormatError(path, 1, f"not a HandSculpt log: expected the header "
                             f"{MAGIC!r} followed by JSON, got {text[:40]!r}")
    try:
        header = json.loads(text[len(MAGIC) + 1:])
    except ValueError as exc:  # JSONDecodeError, and integers past Python's digit limit
        raise LogFormatError(path, 1, f"header: invalid JSON: {exc}") from None
    except RecursionError:
        raise LogFormatError(path, 1, "header: invalid JSON: nested too deeply") from None
    if not isinstance(header, dict):
        raise LogFormatError(path, 1, "header: expected a JSON object")
    version = header.get("version")
    if isinstance(version, bool) or version not in VERSIONS:
        raise LogFormatError(path, 1, f"header: version {_short_repr(version)} not supported "
                             f"(this reader knows versions {', '.join(map(str, VERSIONS))})")
    kind = header.get("kind")
    kinds = VERSION_KINDS[version]
    if kind not in kinds:
        raise LogFormatError(path, 1, f"header: kind: expected one of {kinds} (version "
                             f"{version}), got {_short_repr(kind)}")
    for key, types, expected in (("units", (str, type(None)), "a string or null"),
                                 ("layout", (str, type(None)), "a string or null"),
                                 ("calibration", dict, "a JSON object"),
                                 ("hand_model", dict, "a JSON object")):
        if key in header and not isinstance(header[key], types):
            raise LogFormatError(path, 1, f"header: {key}: expected {expected}, "
                                 f"got {_short_repr(header[key])}")
    if kind == "angles":
        _check_angles_header(header, path)
    elif kind == "tracker":
        station = header.get("station")
        if station is not None and (isinstance(station, bool) or not isinstance(station, int)):
            raise LogFormatError(path, 1, f"header: station: expected an integer or null, "
                                 f"got {_short_repr(station)}")
    else:
        field = "sensors" if kind == "glove" else "joints"
        count = header.get(field)
        most = MAX_SENSORS if kind == "glove" else MAX_JOINTS
        if not isinstance(count, int) or isinstance(count, bool) or not 1 <= count <= most:
            raise LogFormatError(path, 1, f"header: {field}: expected a positive integer up to "
                                 f"{most}, got {_short_repr(count)}")
    return header


def _check_angles_header(header: dict, path: Any) -> None:
    """An angles log holds the hand model's 22 angles; "sensors_given", when there, lists names
    of hand.SENSOR_NAMES."""
    from ..hand import SENSOR_NAMES

    count = header.get("sensors")
    if count != ANGLES or isinstance(count, bool):
        raise LogFormatError(path, 1, f"header: sensors: expected {ANGLES} for an angles log, "
                             f"got {_short_repr(count)}")
    given = header.get("sensors_given", list(SENSOR_NAMES))
    if not (isinstance(given, list)
            and all(isinstance(name, str) and name in SENSOR_NAMES for name in given)):
        raise LogFormatError(path, 1, f"header: sensors_given: expected a list of names of "
                             f"hand.SENSOR_NAMES, got {_short_repr(given)}")


def _short_repr(value: Any) -> str:
    """repr(value) cut to a readable length (a header value may be megabytes long)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10 ** 40:
        return f"a {len(str(abs(value)))}-digit number"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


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


def read_log(path: str | os.PathLike, on_error: str = "raise") -> GloveLog:
    """Reads an HSLOG file of version 1 or 2 (plain or gzip) into a GloveLog.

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
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error: expected 'raise' or 'skip', got {on_error!r}")
    with open(path, "rb") as handle:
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
        header = _parse_header(first[1], path)
        try:
            log, last_line = _read_samples(numbered, header, path, on_error)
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
    truncation = []
    if source.short:
        truncation.append(source.short)
    if lines.tail:
        truncation.append(f"line {last_line + 1} is cut off ({lines.tail} bytes dropped)")
    if truncation:
        log.truncated = True
        warnings.warn(f"{path}: the log is truncated: {'; '.join(truncation)}",
                      LogTruncatedWarning, stacklevel=2)
    return log


def _read_samples(numbered: Iterator[tuple[int, bytes | None]], header: dict, path: Any,
                  on_error: str) -> tuple[GloveLog, int]:
    """Parses the sample lines after the header into compact arrays; returns the log and the
    number of the last complete line."""
    kind = header["kind"]
    glove = kind == "glove"
    width = {"glove": header.get("sensors"), "joints": 3 * header.get("joints", 0),
             "angles": ANGLES, "tracker": 0}[kind]
    data_tokens = 1 if glove else width
    # Field counts a line may have: the data alone, or the data and a pose (a tracker line is
    # only its pose).
    counts = (1 + POSE_VALUES,) if kind == "tracker" else (1 + data_tokens,
                                                           1 + data_tokens + POSE_VALUES)
    what = {"glove": "time, sensor hex", "joints": f"time, {width} joint coordinates",
            "angles": f"time, {ANGLES} angles", "tracker": "time, x y z qw qx qy qz"}[kind]
    times = array.array("d")
    raws = bytearray()
    joints = array.array("d")               # joint coordinates, or the angles of an angles log
    pose_values = array.array("d")
    has_pose = bytearray()
    skipped: list[tuple[int, str]] = []
    last_time = -math.inf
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
            t = _number(tokens[0], "time", MAX_TIME)
            if t < last_time:
                raise _BadLine(f"time: {tokens[0]} is before the previous sample's {last_time!r}")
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
                coords = [_number(token, f"joint {i // 3} {'xyz'[i % 3]}")
                          for i, token in enumerate(tokens[1:1 + width])]
            else:
                coords = [_number(token, f"angle {_sensor_name(i)}", MAX_ANGLE)
                          for i, token in enumerate(tokens[1:1 + width])]
            pose = _parse_pose(tokens[1 + data_tokens:]) if len(tokens) > 1 + data_tokens else None
        except UnicodeDecodeError:
            reason = "not ASCII text"
        except _BadLine as exc:
            reason = str(exc)
        else:
            last_time = t
            times.append(t)
            has_pose.append(pose is not None)
            if pose is not None:
                pose_values.extend(pose)
            if glove:
                raws += raw
            else:
                joints.extend(coords)
            continue
        if on_error == "raise":
            raise LogFormatError(path, number, reason)
        skipped.append((number, reason))

    n = len(times)
    log = GloveLog(header=header, times=_float_array(times), path=str(path),
                   skipped=len(skipped), skipped_lines=skipped)
    if glove:
        log.raw = (np.frombuffer(raws, dtype=np.uint8) if n else np.zeros(0, np.uint8)).reshape(
            n, width)
    elif kind == "joints":
        log.joints = _float_array(joints).reshape(n, header["joints"], 3)
    elif kind == "angles":
        log.angles = _float_array(joints).reshape(n, ANGLES)
    _set_pose_table(log, np.frombuffer(has_pose, dtype=bool) if n else np.zeros(0, bool),
                    _float_array(pose_values))
    return log, number


def _sensor_name(index: int) -> str:
    from ..hand import SENSOR_NAMES

    return f"{index} ({SENSOR_NAMES[index]})"


def _float_array(values: array.array) -> np.ndarray:
    """A float64 array on the memory of `values`, without a copy."""
    return np.frombuffer(values, dtype=np.float64) if len(values) else np.zeros(0)
