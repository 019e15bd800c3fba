"""A CyberGlove interface unit on a pseudo-terminal, byte for byte, with fault injection.

    with CyberGloveEmulator(sensors=22, link="/tmp/glove") as emu:
        emu.set_raw(lambda t: ...)          # what the glove measures (uint8 1..255 per sensor)
        ... open emu.path with the driver ...
        emu.sent_records()                  # exactly what went out, for comparison

It answers G, S (records every sample period until Ctrl-C), ?S ?N ?G ?R ?T ?i, the lower-case
commands "t w1 w2", "d 0|1", "u 0|1" (ended by CR), and Ctrl-R (silent for `restart_delay`
seconds, then 0x00, options back to their power-on values). Errors: e? unknown command, en bad
number, es period too fast, eg for a record while the glove is unplugged and no status byte is
enabled (with the status byte, records keep coming with bit0 clear).

Choices where the reference leaves the wire format open (the driver does not depend on them):
a successful lower-case command is acknowledged with its letter and 0x00; ?T answers w1 and w2 as
16-bit words, most significant byte first; a timestamp byte that is really 0 travels as 0x01.

Faults (set_faults, deterministic for a seed): drop or flip each outgoing byte with a probability,
put random garbage before records; unplug_glove()/plug_glove(); unplug_port()/replug_port().

Command line: python -m handsculpt.emulate cyberglove [--sensors 22] [--rate 100] ...
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import math
import random
import sys
import threading
import time
from typing import Callable

import numpy as np

from ..background import Background
from .foreground import serve_until_interrupted
from .pty_port import PtyPort

__all__ = ["CyberGloveEmulator", "Faults", "SentRecord", "main", "wave_source"]

# --- the wire ---------------------------------------------------------------------------------

GET = ord("G")
STREAM = ord("S")
QUERY = ord("?")
CTRL_C = 0x03
CTRL_R = 0x12
CR = 0x0D
LF = 0x0A
SPACE = 0x20
TERMINATOR = b"\x00"
ERROR = b"e"

TICK_SECONDS = 8.68048e-6
TIMESTAMP_MARKER = 0x80
ZERO_STAND_IN = 0x01            # sent in place of a timestamp byte that is really 0

STATUS_ALWAYS = 0x80
STATUS_GLOVE_PLUGGED = 0x01
STATUS_WRIST_SWITCH = 0x02
STATUS_LIGHT = 0x04
GLOVE_STATUS_INITIALISED = 0x01
GLOVE_STATUS_CONNECTED = 0x02

PERIOD_CLOCK_HZ = 115200        # period = w1 * w2 / PERIOD_CLOCK_HZ
MAX_WORD = 0xFFFF
MAX_LINE = 32                   # longest lower-case command line accepted
IDLE_WAIT_S = 0.02              # longest the serving loop sleeps between looks at the port
SENSOR_COUNTS = (18, 22)
DEFAULT_INFO = "CyberGlove emulator (HandSculpt), {sensors} sensors, {hand} hand"


@dataclasses.dataclass(frozen=True)
class SentRecord:
    """One data record as the emulator meant to send it (before any injected fault)."""

    time: float                 # emulator clock (time.monotonic()) when it was sent
    echo: int                   # ord("G") or ord("S")
    raw: bytes                  # one byte per sensor
    ticks: int | None           # timestamp ticks, when enabled
    status: int | None          # status byte, when enabled
    wire: bytes                 # the exact bytes, terminator included


@dataclasses.dataclass(frozen=True)
class Faults:
    """Per-byte probabilities of dropping and of flipping; per-record probability of garbage."""

    drop: float = 0.0
    flip: float = 0.0
    garbage: float = 0.0
    garbage_max: int = 8        # garbage runs are 1..garbage_max random bytes (0x00 included)

    def __post_init__(self):
        for name in ("drop", "flip", "garbage"):
            value = getattr(self, name)
            if not (0.0 <= value <= 1.0):
                raise ValueError(f"{name}: expected a probability in [0, 1], got {value!r}")
        if self.garbage_max < 1:
            raise ValueError(f"garbage_max: expected at least 1, got {self.garbage_max!r}")

    @property
    def any(self) -> bool:
        return bool(self.drop or self.flip or self.garbage)


def wave_source(sensors: int, hz: float = 0.25) -> Callable[[float], np.ndarray]:
    """Slowly opening and closing fingers: a sine per sensor with a phase along the hand."""
    phase = np.arange(sensors) / sensors

    def raw(t: float) -> np.ndarray:
        return np.rint(128.0 + 100.0 * np.sin(2.0 * np.pi * (hz * t + phase))).astype(np.uint8)

    return raw


def _encode_ticks(ticks: int) -> bytes:
    """Marker byte 1xxxDCBA (bit i: tick byte i is 0), then the 4 tick bytes, LS first, no 0x00."""
    marker = TIMESTAMP_MARKER
    body = bytearray()
    for index, value in enumerate(ticks.to_bytes(4, "little")):
        if value == 0:
            marker |= 1 << index
            value = ZERO_STAND_IN
        body.append(value)
    return bytes([marker]) + bytes(body)


class CyberGloveEmulator:
    """A CyberGlove unit behind `path`; start() (or `with`) runs it on its own thread."""

    def __init__(self, sensors: int = 22, *, right_handed: bool = True, link: str | None = None,
                 raw=None, seed: int = 0, rate: float = 100.0, restart_delay: float = 1.75,
                 max_rate: float = 150.0, unsupported: tuple[str, ...] = (),
                 info: str | None = None):
        if sensors not in SENSOR_COUNTS:
            raise ValueError(f"sensors: expected one of {SENSOR_COUNTS}, got {sensors!r}")
        if not (math.isfinite(rate) and 0 < rate <= max_rate):
            raise ValueError(f"rate: expected a rate in (0, max_rate={max_rate}] Hz, got {rate!r}")
        if not (math.isfinite(restart_delay) and restart_delay >= 0):
            raise ValueError(f"restart_delay: expected seconds >= 0, got {restart_delay!r}")
        self.sensors = sensors
        self.right_handed = bool(right_handed)
        self.restart_delay = float(restart_delay)
        self.max_rate = float(max_rate)
        # Commands this unit answers with e? (an older firmware): "u", "d", "t", "?N", "G", ...
        self.unsupported = frozenset(unsupported)
        self.info = info or DEFAULT_INFO.format(sensors=sensors,
                                                hand="right" if right_handed else "left")
        self.wrist_switch = False
        self.light = False
        self._power_on_words = (max(1, min(MAX_WORD, round(PERIOD_CLOCK_HZ / rate))), 1)
        self._rng = random.Random(seed)
        self._faults = Faults()
        self._source: Callable[[float], object] | None = None
        self._fixed_raw = np.full(sensors, 128, dtype=np.uint8)
        self._ticks: Callable[[float], int] | None = None
        self._glove_plugged = True
        self._lock = threading.Lock()           # faults, logs
        self._port_lock = threading.Lock()      # the pty, shared with unplug_port()/replug_port()
        self._port = PtyPort(link, drop_unread=True)
        self._sent: collections.deque = collections.deque(maxlen=100_000)
        self._received: collections.deque = collections.deque(maxlen=100_000)
        self._server = Background(self._serve, "cyberglove-emulator")
        self._t0 = time.monotonic()
        self._streaming = False
        self._next_due = 0.0
        self._restart_at: float | None = None
        self._line: bytearray | None = None     # a lower-case command being received
        self._query = False                     # "?" seen, the letter comes next
        self._power_on()
        if raw is not None:
            self.set_raw(raw)

    # --- life cycle ---------------------------------------------------------------------------

    def start(self) -> "CyberGloveEmulator":
        self._server.start()
        return self

    def stop(self) -> None:
        self._server.stop(2.0)

    def close(self) -> None:
        self.stop()
        with self._port_lock:
            self._port.close()

    def __enter__(self) -> "CyberGloveEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def path(self) -> str:
        """The serial port path a driver opens."""
        return self._port.path

    # --- what the glove measures --------------------------------------------------------------

    def set_raw(self, raw) -> None:
        """A fixed array of `sensors` values in 1..255, or a callable (seconds since start ->
        array-like), called once per record; its values are rounded and clipped to 1..255."""
        if callable(raw):
            self._source = raw
            return
        values = np.asarray(raw)
        if values.shape != (self.sensors,):
            raise ValueError(f"raw: expected shape ({self.sensors},), got {values.shape}")
        if not np.issubdtype(values.dtype, np.integer) or values.min() < 1 or values.max() > 255:
            raise ValueError("raw: expected integers in 1..255 (0 would end the record)")
        self._fixed_raw = values.astype(np.uint8)
        self._source = None

    def set_ticks(self, ticks=None) -> None:
        """Timestamp source: None (the emulator's clock), a fixed int, or a callable
        (seconds since start -> int); taken modulo 2**32."""
        if ticks is None or callable(ticks):
            self._ticks = ticks
        else:
            value = int(ticks)
            self._ticks = lambda t: value

    # --- faults -------------------------------------------------------------------------------

    @property
    def faults(self) -> Faults:
        return self._faults

    def set_faults(self, **changes) -> None:
        """Changes some of Faults' fields (drop, flip, garbage, garbage_max) at runtime."""
        with self._lock:
            self._faults = dataclasses.replace(self._faults, **changes)

    def clear_faults(self) -> None:
        with self._lock:
            self._faults = Faults()

    @property
    def glove_plugged(self) -> bool:
        return self._glove_plugged

    def unplug_glove(self) -> None:
        """The glove's cable comes out of the interface unit (the unit stays on the port)."""
        self._glove_plugged = False

    def plug_glove(self) -> None:
        self._glove_plugged = True

    @property
    def port_plugged(self) -> bool:
        return self._port.plugged

    def unplug_port(self) -> None:
        """The USB serial adapter comes out: the path vanishes, the unit keeps its state."""
        with self._port_lock:
            self._port.unplug()
            self._line, self._query = None, False

    def replug_port(self) -> None:
        """The adapter comes back under the same path (needs `link`)."""
        with self._port_lock:
            self._port.replug()

    def power_cycle(self) -> None:
        """A power glitch: the unit restarts as after Ctrl-R (stream stopped, options reset)."""
        self._streaming = False
        self._restart_at = time.monotonic() + self.restart_delay

    def inject(self, data: bytes) -> None:
        """Writes bytes as they are, between records (no faults applied): odd answers for tests."""
        with self._port_lock:
            self._port.write(bytes(data))

    # --- state and logs, for tests ------------------------------------------------------------

    @property
    def streaming(self) -> bool:
        return self._streaming

    @property
    def restarting(self) -> bool:
        return self._restart_at is not None

    @property
    def timestamp(self) -> bool:
        return self._timestamp

    @property
    def status_byte(self) -> bool:
        return self._status_byte

    @property
    def period_words(self) -> tuple[int, int]:
        return self._words

    @property
    def period(self) -> float:
        """Seconds between streamed records."""
        return self._words[0] * self._words[1] / PERIOD_CLOCK_HZ

    def sent_records(self) -> list[SentRecord]:
        with self._lock:
            return list(self._sent)

    def received_commands(self) -> list[bytes]:
        """Commands in arrival order: b"G", b"?S", b"t 1152 1", b"\\x03", ..."""
        with self._lock:
            return list(self._received)

    def clear_logs(self) -> None:
        with self._lock:
            self._sent.clear()
            self._received.clear()

    # --- the unit -----------------------------------------------------------------------------

    def _power_on(self) -> None:
        self._words = self._power_on_words
        self._timestamp = False
        self._status_byte = False
        self._streaming = False
        self._line, self._query = None, False

    def _serve(self) -> None:
        while not self._server.stopping.is_set():
            now = time.monotonic()
            wait = IDLE_WAIT_S
            if self._streaming:
                wait = min(wait, self._next_due - now)
            if self._restart_at is not None:
                wait = min(wait, self._restart_at - now)
            wait = max(0.0, wait)
            with self._port_lock:
                plugged = self._port.plugged
                data = self._port.read(timeout=wait) if plugged else b""
            if not plugged:
                self._server.stopping.wait(wait)   # nothing to read; do not spin
            now = time.monotonic()
            for byte in data:
                self._on_byte(byte, now)
            if self._restart_at is not None and now >= self._restart_at:
                self._restart_at = None
                self._power_on()
                self._write(TERMINATOR)
            if self._streaming and now >= self._next_due:
                self._send_record(STREAM, now)
                self._next_due += self.period
                if self._next_due < now:    # fell behind: skip, never burst
                    self._next_due = now + self.period

    def _log(self, command: bytes) -> None:
        with self._lock:
            self._received.append(command)

    def _on_byte(self, byte: int, now: float) -> None:
        if self._restart_at is not None:
            return                              # restarting: deaf
        if byte == CTRL_C:
            self._log(bytes([byte]))
            self._streaming = False
            self._line, self._query = None, False
        elif byte == CTRL_R:
            self._log(bytes([byte]))
            self._streaming = False
            self._line, self._query = None, False
            self._restart_at = now + self.restart_delay
        elif self._line is not None:
            if byte in (CR, LF):
                line, self._line = bytes(self._line), None
                self._log(line)
                self._run_line(line)
            elif len(self._line) >= MAX_LINE:
                self._line = None
                self._reply_error("?")
            else:
                self._line.append(byte)
        elif self._query:
            self._query = False
            self._log(bytes([QUERY, byte]))
            self._answer_query(byte)
        elif byte == QUERY:
            self._query = True
        elif ord("a") <= byte <= ord("z"):
            self._line = bytearray([byte])
        elif byte in (CR, LF, SPACE):
            pass                                # stray line ends between commands
        else:
            self._log(bytes([byte]))
            if chr(byte) in self.unsupported:
                self._reply_error("?")
            elif byte == GET:
                self._send_record(GET, now)
            elif byte == STREAM:
                self._streaming = True
                self._next_due = now
            else:
                self._reply_error("?")

    def _answer_query(self, letter: int) -> None:
        name = chr(letter)
        if f"?{name}" in self.unsupported:
            self._reply_error("?")
            return
        if name in "SN":
            value = bytes([self.sensors])
        elif name == "G":
            value = bytes([GLOVE_STATUS_INITIALISED
                           | (GLOVE_STATUS_CONNECTED if self._glove_plugged else 0)])
        elif name == "R":
            value = bytes([1 if self.right_handed else 0])
        elif name == "T":
            value = self._words[0].to_bytes(2, "big") + self._words[1].to_bytes(2, "big")
        elif name == "i":
            value = self.info.encode("ascii", "replace").replace(TERMINATOR, b" ")
        else:
            self._reply_error("?")
            return
        self._write(bytes([QUERY, letter]) + value + TERMINATOR)

    def _run_line(self, line: bytes) -> None:
        name = chr(line[0])
        args = line[1:].decode("ascii", "replace").split()
        if name in self.unsupported or name not in "tdu":
            self._reply_error("?")
            return
        try:
            numbers = [int(arg) for arg in args]
        except ValueError:
            self._reply_error("n")
            return
        if name == "t":
            if len(numbers) != 2 or not all(1 <= n <= MAX_WORD for n in numbers):
                self._reply_error("n")
                return
            if PERIOD_CLOCK_HZ / (numbers[0] * numbers[1]) > self.max_rate:
                self._reply_error("s")
                return
            self._words = (numbers[0], numbers[1])
        else:
            if numbers not in ([0], [1]):
                self._reply_error("n")
                return
            if name == "d":
                self._timestamp = bool(numbers[0])
            else:
                self._status_byte = bool(numbers[0])
        self._write(bytes([line[0]]) + TERMINATOR)

    def _reply_error(self, code: str) -> None:
        self._write(ERROR + code.encode("ascii") + TERMINATOR)

    def _send_record(self, echo: int, now: float) -> None:
        if not self._glove_plugged and not self._status_byte:
            self._write(bytes([echo]) + ERROR + b"g" + TERMINATOR)
            return
        t = now - self._t0
        raw = self._raw(t)
        wire = bytearray([echo]) + raw
        ticks = None
        if self._timestamp:
            source = self._ticks
            ticks = (int(source(t)) if source else int(t / TICK_SECONDS)) & 0xFFFFFFFF
            wire += _encode_ticks(ticks)
        status = None
        if self._status_byte:
            status = (STATUS_ALWAYS | (STATUS_GLOVE_PLUGGED if self._glove_plugged else 0)
                      | (STATUS_WRIST_SWITCH if self.wrist_switch else 0)
                      | (STATUS_LIGHT if self.light else 0))
            wire.append(status)
        wire += TERMINATOR
        with self._lock:
            self._sent.append(SentRecord(now, echo, raw, ticks, status, bytes(wire)))
        self._write(bytes(wire), record=True)

    def _raw(self, t: float) -> bytes:
        if self._source is None:
            return self._fixed_raw.tobytes()
        values = np.rint(np.asarray(self._source(t), dtype=np.float64))
        if values.shape != (self.sensors,):
            raise ValueError(f"raw source: expected shape ({self.sensors},), got {values.shape}")
        return np.clip(values, 1, 255).astype(np.uint8).tobytes()

    def _write(self, data: bytes, *, record: bool = False) -> None:
        with self._lock:
            faults = self._faults
            if faults.any:
                data = self._damage(data, faults, record)
        with self._port_lock:
            self._port.write(data)

    def _damage(self, data: bytes, faults: Faults, record: bool) -> bytes:
        rng = self._rng
        out = bytearray()
        if record and faults.garbage and rng.random() < faults.garbage:
            out += bytes(rng.randrange(256) for _ in range(rng.randint(1, faults.garbage_max)))
        for byte in data:
            if faults.drop and rng.random() < faults.drop:
                continue
            if faults.flip and rng.random() < faults.flip:
                byte ^= rng.randint(1, 255)
            out.append(byte)
        return bytes(out)


# --- command line -----------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m handsculpt.emulate cyberglove",
        description="A CyberGlove on a pseudo-terminal: prints the port path, serves until Ctrl-C.")
    parser.add_argument("--sensors", type=int, choices=SENSOR_COUNTS, default=22)
    parser.add_argument("--left", action="store_true", help="a left-hand glove")
    parser.add_argument("--rate", type=float, default=100.0, help="power-on sample rate, Hz")
    parser.add_argument("--link", help="a stable path (symlink) for the port")
    parser.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    parser.add_argument("--drop", type=float, default=0.0, help="probability of losing a byte")
    parser.add_argument("--flip", type=float, default=0.0, help="probability of flipping a byte")
    parser.add_argument("--garbage", type=float, default=0.0,
                        help="probability of garbage before a record")
    parser.add_argument("--restart-delay", type=float, default=1.75,
                        help="seconds a Ctrl-R restart takes")
    args = parser.parse_args(argv)
    emulator = CyberGloveEmulator(args.sensors, right_handed=not args.left, link=args.link,
                                  seed=args.seed, rate=args.rate,
                                  restart_delay=args.restart_delay,
                                  raw=wave_source(args.sensors))
    emulator.set_faults(drop=args.drop, flip=args.flip, garbage=args.garbage)
    return serve_until_interrupted(emulator, emulator.path)


if __name__ == "__main__":
    sys.exit(main())
