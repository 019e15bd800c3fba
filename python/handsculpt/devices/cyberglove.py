"""CyberGlove serial driver (18 and 22 sensor gloves, 8-bit binary records).

    with CyberGlove("/dev/ttyUSB0", baudrate=115200) as glove:
        sample = glove.latest()          # GloveSample: time, raw (uint8 per sensor), status, ticks

The port is opened with `serial.serial_for_url`, so "socket://host:port" and "rfc2217://host:port"
reach a glove behind a network serial server as well. On connect the driver stops any stream left
running, asks the unit what it is (?S, ?N, ?G, ?R, ?i), sets the options (d, u, t) and then either
streams (S ... Ctrl-C) or polls (G repeatedly).

Framing: a record is the echo byte, one byte per sensor (1..255), 5 timestamp bytes when enabled,
one status byte when enabled, then 0x00. Because no value byte is 0, every 0x00 ends a frame, and
the driver re-synchronises on it after lost, flipped or extra bytes. A flipped byte that stays
non-zero inside a sensor value cannot be detected: the protocol has no checksum.

Device errors (e?, eg, en, es, ey) and an unplugged glove (status bit0 clear, or eg) are reported
through `stats.last_error` and `glove_connected`; they never stop the reader. A port that vanishes
raises inside `_read`, and the LiveSource base reconnects with back-off.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from typing import Callable, Iterable

import numpy as np
import serial

from .base import GloveSample, LiveSource
from .ports import check_port, list_ports

__all__ = [
    "CyberGlove",
    "CyberGloveError",
    "CyberGloveReplyError",
    "CyberGloveTimeout",
    "ERROR_MEANINGS",
    "RecordFormat",
    "TICK_SECONDS",
    "decode_timestamp",
    "list_ports",
    "period_words",
]

# --- protocol bytes and numbers ---------------------------------------------------------------

CMD_GET = b"G"              # one record
CMD_STREAM = b"S"           # records at the sample period until Ctrl-C
CMD_QUERY = b"?"            # "?" + letter: a binary answer "?", letter, value, 0x00
CTRL_C = b"\x03"            # stops a stream
CTRL_R = b"\x12"            # restarts the unit; it answers 0x00 when ready
CR = b"\r"                  # ends a lower-case (ASCII argument) command
TERMINATOR = 0x00           # ends every record and answer
ERROR_MARK = ord("e")       # "e" + code: an error answer

ECHO_GET = CMD_GET[0]
ECHO_STREAM = CMD_STREAM[0]

TIMESTAMP_BYTES = 5         # marker byte, then a 32-bit tick count, least significant byte first
TIMESTAMP_MARKER = 0x80     # the marker byte is 1xxxDCBA: bit i set = tick byte i is really 0
TICK_SECONDS = 8.68048e-6   # one timestamp tick

STATUS_ALWAYS = 0x80        # bit7 of the status byte is always 1
STATUS_GLOVE_PLUGGED = 0x01
STATUS_WRIST_SWITCH = 0x02
STATUS_LIGHT = 0x04

GLOVE_STATUS_INITIALISED = 0x01   # ?G bits
GLOVE_STATUS_CONNECTED = 0x02

PERIOD_CLOCK_HZ = 115200    # "t w1 w2": period = w1 * w2 / PERIOD_CLOCK_HZ seconds
MAX_PERIOD_WORD = 0xFFFF

# Error code (the byte after "e") -> meaning.
ERROR_MEANINGS = {
    "?": "unknown command",
    "g": "glove not plugged in",
    "n": "bad number",
    "s": "sampling too fast",
    "y": "sync too fast",
}
_ERROR_CODES = frozenset(ord(code) for code in ERROR_MEANINGS)

MODES = ("stream", "poll")


class CyberGloveError(OSError):
    """The unit did not answer, answered nonsense, or refused a setting the driver needs."""


class CyberGloveTimeout(CyberGloveError):
    """The unit sent no (complete) answer in time."""


class CyberGloveReplyError(CyberGloveError):
    """The unit answered a command with an error code ("e" + code)."""

    def __init__(self, command: str, code: str):
        meaning = ERROR_MEANINGS.get(code, "unknown error")
        super().__init__(f"{command} answered e{code} ({meaning})")
        self.command = command
        self.code = code


# --- pure helpers -----------------------------------------------------------------------------

def decode_timestamp(data: bytes) -> int:
    """The tick count from the 5 timestamp bytes of a record (marker byte first)."""
    if len(data) != TIMESTAMP_BYTES:
        raise ValueError(f"timestamp: expected {TIMESTAMP_BYTES} bytes, got {len(data)}")
    marker = data[0]
    if not marker & TIMESTAMP_MARKER:
        raise ValueError(f"timestamp: marker byte 0x{marker:02x} lacks bit7")
    ticks = 0
    for index in range(4):
        # A marked byte travels as a non-zero stand-in (0x00 would end the record).
        value = 0 if marker & (1 << index) else data[1 + index]
        ticks |= value << (8 * index)
    return ticks


def period_words(rate_hz: float) -> tuple[int, int]:
    """(w1, w2) for "t w1 w2" giving the nearest sample period to `rate_hz`: 100 Hz -> (1152, 1)."""
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError):
        rate = math.nan
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate: expected a positive finite rate in Hz, got {rate_hz!r}")
    total = PERIOD_CLOCK_HZ / rate
    w2 = max(1, math.ceil(total / MAX_PERIOD_WORD))
    w1 = min(MAX_PERIOD_WORD, max(1, round(total / w2)))
    return w1, w2


@dataclasses.dataclass(frozen=True)
class RecordFormat:
    """What a record looks like with the current options (terminator not counted in `length`)."""

    sensors: int
    timestamp: bool = False
    status: bool = False
    echo: int = ECHO_STREAM

    @property
    def length(self) -> int:
        extra = (TIMESTAMP_BYTES if self.timestamp else 0) + (1 if self.status else 0)
        return 1 + self.sensors + extra

    def decode(self, frame: bytes) -> tuple[bytes, int | None, int | None] | None:
        """(raw, ticks, status) from one frame without its terminator; None if not a record."""
        if len(frame) != self.length or frame[0] != self.echo:
            return None
        end = 1 + self.sensors
        raw = frame[1:end]
        ticks = None
        if self.timestamp:
            stamp = frame[end:end + TIMESTAMP_BYTES]
            if not stamp[0] & TIMESTAMP_MARKER:
                return None
            ticks = decode_timestamp(stamp)
            end += TIMESTAMP_BYTES
        status = None
        if self.status:
            status = frame[end]
            if not status & STATUS_ALWAYS:
                return None
        return bytes(raw), ticks, status


def _error_code(frame: bytes) -> str | None:
    """The code when `frame` ends in "e" + a known code."""
    if len(frame) >= 2 and frame[-2] == ERROR_MARK and frame[-1] in _ERROR_CODES:
        return chr(frame[-1])
    return None


class _Framer:
    """Splits the byte stream on terminators and sorts each frame into record, error or junk."""

    def __init__(self, form: RecordFormat):
        self.form = form
        self._pending = bytearray()
        self._trimmed = False           # junk already cut from the pending run (counted once)

    def feed(self, data: bytes) -> list[tuple[tuple | None, str | None, int]]:
        """One (record, error code, corrupt frames) triple per complete frame in `data`."""
        if not data:
            return []
        self._pending += data
        frames = self._pending.split(bytes([TERMINATOR]))
        self._pending = frames.pop()
        results = [self._classify(bytes(frame)) for frame in frames]
        if frames:
            self._trimmed = False
        # A record is always the last `length` bytes before a terminator, so older bytes of an
        # over-long run without terminator can never belong to one.
        if len(self._pending) > self.form.length:
            del self._pending[:-self.form.length]
            if not self._trimmed:
                self._trimmed = True
                results.append((None, None, 1))
        return results

    def _classify(self, frame: bytes) -> tuple[tuple | None, str | None, int]:
        form = self.form
        record = form.decode(frame)
        if record is not None:
            return record, None, 0
        code = _error_code(frame)
        if code is not None:
            head = frame[:-2]
            if not head or head == bytes([form.echo]):
                return None, code, 0
            record = form.decode(head)          # a record with an error appended
            if record is not None:
                return record, code, 0
        if len(frame) > form.length:
            # Extra bytes before a good record: garbage on the line, or the remains of a record
            # whose terminator was lost.
            record = form.decode(frame[-form.length:])
            if record is not None:
                return record, None, 1
        if code is not None and frame[:-2].endswith(bytes([form.echo])):
            return None, code, 1
        return None, None, 1


# --- the driver -------------------------------------------------------------------------------

class CyberGlove(LiveSource):
    """A CyberGlove on a serial port (or socket:// / rfc2217:// URL), read on its own thread.

    mode: "stream" (S, stopped with Ctrl-C) or "poll" (one G per sample, paced at `rate`).
    rate: sample rate in Hz sent as "t w1 w2"; None keeps the unit's period (polls then go at
        100 Hz). timestamp / status: ask for the 5 timestamp bytes (d 1) and the status byte (u 1).
    timeout: seconds to wait for each answer (queries, commands, a polled record).
    restart: send Ctrl-R first and wait up to `restart_timeout` s for the unit to come back.
    """

    # Seconds one serial read waits for a first byte: keeps _read and stop() prompt.
    READ_POLL_S = 0.05
    # Upper bound on discarding what a unit left streaming before the queries.
    DRAIN_LIMIT_S = 0.5
    # A stream silent this long (or 5 sample periods, if longer) means the line is dead: reopen.
    STALL_S = 1.0
    DEFAULT_POLL_HZ = 100.0

    def __init__(self, url: str, baudrate: int = 115200, *, mode: str = "stream",
                 rate: float | None = 100.0, timestamp: bool = False, status: bool = True,
                 timeout: float = 0.5, restart: bool = False, restart_timeout: float = 3.0,
                 buffer_size: int = 256, reconnect: bool = True, name: str | None = None):
        url = check_port(url, what="url")
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
        if not (isinstance(baudrate, int) and baudrate > 0):
            raise ValueError(f"baudrate: expected a positive integer, got {baudrate!r}")
        if not (math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"timeout: expected a positive number of seconds, got {timeout!r}")
        if not (math.isfinite(restart_timeout) and restart_timeout > 0):
            raise ValueError(f"restart_timeout: expected a positive number of seconds, "
                             f"got {restart_timeout!r}")
        self._words = period_words(rate) if rate is not None else None
        super().__init__(buffer_size=buffer_size, reconnect=reconnect, name=name)
        self.url = url
        self.baudrate = baudrate
        self.mode = mode
        self.rate = rate
        self.timestamp = bool(timestamp)
        self.status_byte = bool(status)
        self.timeout = float(timeout)
        self.restart = bool(restart)
        self.restart_timeout = float(restart_timeout)
        self._serial = None
        self._framer: _Framer | None = None
        self._info: dict = {}
        self._glove_connected: bool | None = None
        self._awaiting_since: float | None = None   # poll mode: when the unanswered G went out
        self._next_poll = 0.0
        self._last_data = 0.0
        period = 1.0 / rate if rate is not None else 1.0 / self.DEFAULT_POLL_HZ
        self._poll_interval = period

    # --- what the unit said about itself ------------------------------------------------------

    @property
    def info(self) -> dict:
        """What the last connect learnt: sensors_in_hardware, sensors_sampled, glove_status,
        right_handed, description (the ?i text, or None), timestamp, status_byte, period_words,
        rate_hz. Empty before the first connect."""
        return dict(self._info)

    @property
    def sensors(self) -> int | None:
        """Sensors per record (?N, or ?S on units without ?N); None before the first connect."""
        return self._info.get("sensors_sampled")

    @property
    def right_handed(self) -> bool | None:
        return self._info.get("right_handed")

    @property
    def hand(self) -> str | None:
        """"right" or "left" as the unit answered ?R (each GloveSample carries it); None before
        the first connect."""
        right = self._info.get("right_handed")
        return None if right is None else ("right" if right else "left")

    @property
    def glove_connected(self) -> bool | None:
        """Whether the glove itself is plugged into its interface unit; None before connecting."""
        return self._glove_connected

    # --- LiveSource ---------------------------------------------------------------------------

    def _open(self) -> None:
        self._connect(stream=self.mode == "stream", abort=self._stop)

    def _read(self) -> Iterable[GloveSample]:
        port = self._serial
        now = time.monotonic()
        if self.mode == "poll" and self._awaiting_since is None:
            wait = self._next_poll - now
            if wait > 0:
                self._stop.wait(min(wait, self.READ_POLL_S))
                return []
            port.write(CMD_GET)
            self._awaiting_since = now
            self._next_poll = now + self._poll_interval
        data = self._receive(port)
        now = time.monotonic()
        frames = self._framer.feed(data)
        if data:
            self._last_data = now
        elif self.mode == "stream" and now - self._last_data > self._stall_limit():
            # A unit that restarted (a power glitch) stops streaming and forgets its options:
            # reconnecting sets them again.
            raise CyberGloveError(f"no data from {self.url} for {self._stall_limit():.1f} s")
        if self.mode == "poll":
            if frames:
                self._awaiting_since = None
            elif now - self._awaiting_since > self.timeout:
                # A lost terminator: the next answer will carry the remains, and the framer
                # keeps only its record.
                self._error(f"no complete answer to G within {self.timeout} s")
                self._awaiting_since = None
        return self._samples(frames, now)

    def _stall_limit(self) -> float:
        return max(self.STALL_S, 5.0 * self._poll_interval)

    def _close(self) -> None:
        port, self._serial = self._serial, None
        if port is None:
            return
        try:
            if self.mode == "stream":
                port.write(CTRL_C)      # leave the unit quiet for whoever opens it next
        except Exception:
            pass                        # the port may already be gone
        try:
            port.close()
        except Exception:
            pass

    # --- one-shot use without the reader thread -----------------------------------------------

    def poll_once(self, timeout: float | None = None) -> GloveSample | None:
        """Opens the port if needed (kept open until close()), sends one G and returns the record,
        or None when the unit answers with an error or nothing within `timeout` seconds."""
        if self.running:
            raise RuntimeError("poll_once(): the reader thread owns the port; use latest()")
        timeout = self.timeout if timeout is None else timeout
        if self._serial is None:
            self._connect(stream=False, abort=None)
        port = self._serial
        framer = _Framer(dataclasses.replace(self._framer.form, echo=ECHO_GET))
        try:
            port.reset_input_buffer()
            port.write(CMD_GET)
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                data = self._receive(port)
                frames = framer.feed(data)
                if frames:      # a complete answer: a record, or an error / unplugged status
                    samples = self._samples(frames, time.monotonic())
                    return samples[-1] if samples else None
            self._error(f"no complete answer to G within {timeout} s")
            return None
        except Exception:
            self._close()
            raise

    def close(self) -> None:
        """Stops the reader thread (if any) and releases a port left open by poll_once()."""
        self.stop()
        if not self.running:
            self._close()

    # --- connecting ---------------------------------------------------------------------------

    def _connect(self, *, stream: bool, abort: threading.Event | None) -> None:
        self._close()                   # a port left open by poll_once()
        port = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=self.READ_POLL_S,
                                     write_timeout=self.timeout)
        try:
            form = self._handshake(port, abort)
            if stream:
                port.write(CMD_STREAM)
        except BaseException:
            try:
                port.close()
            except Exception:
                pass
            raise
        self._framer = _Framer(dataclasses.replace(form, echo=ECHO_STREAM if stream else ECHO_GET))
        self._serial = port
        self._awaiting_since = None
        self._next_poll = 0.0
        self._last_data = time.monotonic()

    def _handshake(self, port, abort: threading.Event | None) -> RecordFormat:
        if self.restart:
            port.write(CTRL_R)
            self._await(port, lambda buf: True if TERMINATOR in buf else None, "Ctrl-R (restart)",
                        abort, self.restart_timeout)
        port.write(CTRL_C)              # a unit left streaming by an earlier session stops first
        self._drain(port, abort)
        hardware = self._query(port, "S", 1, abort)[0]
        try:
            sampled = self._query(port, "N", 1, abort)[0]
        except CyberGloveReplyError:
            sampled = hardware          # older units know only ?S
        if sampled == 0:
            raise CyberGloveError(f"{self.url}: the unit reports 0 sensors sampled")
        glove_status = self._query(port, "G", 1, abort)[0]
        handedness = self._query(port, "R", 1, abort)[0]
        try:
            description = self._query(port, "i", None, abort).decode("ascii", "replace").strip()
        except CyberGloveError:
            description = None          # only informative; some units do not answer it
        self._command(port, f"d {int(self.timestamp)}", abort, required=True)
        self._command(port, f"u {int(self.status_byte)}", abort, required=True)
        words = None
        if self._words is not None:
            w1, w2 = self._words
            if self._command(port, f"t {w1} {w2}", abort, required=False):
                words = self._words
        self._info = {
            "sensors_in_hardware": hardware,
            "sensors_sampled": sampled,
            "glove_status": glove_status,
            "right_handed": handedness == 1,
            "description": description,
            "timestamp": self.timestamp,
            "status_byte": self.status_byte,
            "period_words": words,
            "rate_hz": PERIOD_CLOCK_HZ / (words[0] * words[1]) if words else None,
        }
        self._set_glove(bool(glove_status & GLOVE_STATUS_CONNECTED),
                        f"glove not plugged in (?G answered 0x{glove_status:02x})")
        return RecordFormat(sampled, self.timestamp, self.status_byte)

    def _drain(self, port, abort: threading.Event | None) -> None:
        """Discards input until the line has been quiet for one read poll."""
        port.reset_input_buffer()
        deadline = time.monotonic() + self.DRAIN_LIMIT_S
        while time.monotonic() < deadline and not (abort and abort.is_set()):
            if not self._receive(port):
                return

    def _query(self, port, letter: str, length: int | None, abort) -> bytes:
        """The value of "?<letter>": `length` bytes, or the text up to 0x00 when length is None."""
        command = f"?{letter}"
        prefix = command.encode("ascii")
        port.write(prefix)

        def parse(buf: bytearray):
            start = buf.find(prefix)
            if start < 0:
                for frame in bytes(buf).split(bytes([TERMINATOR]))[:-1]:
                    code = _error_code(frame)
                    if code is not None:
                        raise CyberGloveReplyError(command, code)
                return None
            body = buf[start + len(prefix):]
            if length is None:
                end = body.find(TERMINATOR)
                return None if end < 0 else bytes(body[:end])
            if len(body) < length + 1:
                return None
            if body[length] != TERMINATOR:
                raise CyberGloveError(f"{command}: malformed answer {bytes(buf)!r} from {self.url}")
            return bytes(body[:length])

        return self._await(port, parse, command, abort, self.timeout)

    def _command(self, port, text: str, abort, *, required: bool) -> bool:
        """Sends a lower-case command; False (and a status) when the unit refuses it.

        Units that answer nothing are taken to have accepted it after `timeout`."""
        port.write(text.encode("ascii") + CR)

        def parse(buf: bytearray):
            end = buf.find(TERMINATOR)
            return None if end < 0 else bytes(buf[:end])

        try:
            answer = self._await(port, parse, text, abort, self.timeout)
        except CyberGloveTimeout:
            return True
        code = _error_code(answer)
        if code is None:
            return True
        error = CyberGloveReplyError(text, code)
        if required:
            raise error
        self._error(f"{error}; the unit keeps its previous setting")
        return False

    def _await(self, port, parse: Callable, what: str, abort, timeout: float):
        """Reads until parse(buffer) returns a value, the timeout passes or `abort` is set."""
        buf = bytearray()
        deadline = time.monotonic() + timeout
        while True:
            result = parse(buf)
            if result is not None:
                return result
            if abort is not None and abort.is_set():
                raise CyberGloveError(f"stopped while waiting for the answer to {what}")
            if time.monotonic() > deadline:
                raise CyberGloveTimeout(
                    f"no answer to {what} from {self.url} within {timeout} s "
                    f"(is a CyberGlove connected, powered and set to {self.baudrate} baud?)")
            buf += self._receive(port)

    @staticmethod
    def _receive(port) -> bytes:
        """What the port has: waits up to READ_POLL_S for the first byte, then takes the rest."""
        data = port.read(1)
        if data:
            waiting = port.in_waiting
            if waiting:
                data += port.read(waiting)
        return data

    # --- records into samples -----------------------------------------------------------------

    def _samples(self, frames, now: float) -> list[GloveSample]:
        samples = []
        corrupt = 0
        for record, code, bad in frames:
            corrupt += bad
            if code == "g":
                self._set_glove(False, "glove not plugged in (eg)")
            elif code is not None:
                self._error(f"glove reported e{code} ({ERROR_MEANINGS[code]})")
            if record is None:
                continue
            raw, ticks, status = record
            if status is not None and not status & STATUS_GLOVE_PLUGGED:
                # Values from an unplugged glove mean nothing: report, deliver nothing.
                self._set_glove(False, f"glove unplugged (status byte 0x{status:02x})")
                continue
            self._set_glove(True, "glove plugged in again")
            samples.append(GloveSample(now, np.frombuffer(raw, dtype=np.uint8).copy(),
                                       status, ticks, hand=self.hand))
        if corrupt:
            self._corrupt(corrupt)
        return samples

    def _set_glove(self, connected: bool, message: str) -> None:
        """Records the glove's plug state; the message goes to the status line on a change."""
        previous, self._glove_connected = self._glove_connected, connected
        if previous != connected and (previous is not None or not connected):
            self._error(message)
