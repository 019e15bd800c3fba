"""A Leap Motion service on loopback: a real WebSocket server speaking protocol 6 at
``ws://HOST:PORT/v6.json`` that replays a Leap playback recording (the shared
``leap-playback/*.json.lz``, read by the Leap importer) at its recorded timestamps:

    python -m handsculpt.emulate leap wave.json.lz --port 6437 --loop

Each connection gets the service's version message, ``{"serviceVersion": ..., "version": 6}``,
then the frames from the first, each as JSON text when its timestamp (divided by `speed`) is
due; with `loop` the recording starts over, its timestamps carried on so they keep rising. The
client's configuration messages are kept (`received`). A connection that has been sent the last
frame (without `loop`) stays open and silent, as a service with nobody in view would not be.

Faults, counted over each connection's frames (1-based), for the live client's tests and demos:
drop_every N (frames N, 2N, ... are not sent), malformed_every N (their first half is sent: not
JSON), restart_every N (after frame N the service restarts: every connection is closed with
1012 "service restart", the listening socket too; after `restart_pause` s it listens again on
the same port). `mirrored(frames)` adds to each frame a left hand, the mirror image of its right
one, for two hands from a one-hand recording. `send_raw(text)` sends a message to every client
as it is (a test's bad frame). A port in use is an OSError naming it.
"""

from __future__ import annotations

import argparse
import copy
import errno
import itertools
import json
import sys
import threading
import time

from websockets.exceptions import ConnectionClosed
from websockets.sync.server import serve

from ..background import Background
# Where the client connects by default: the service's address.
from ..devices.leap_ws import DEFAULT_HOST, DEFAULT_PORT
from ..logs.importers.leap import _frames, read_leap_json
from .foreground import serve_until_interrupted

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "HELLO", "LeapEmulator", "load_frames", "main",
           "mirrored"]

# What the Orion v4 service says first.
HELLO = {"serviceVersion": "4.1.0+52211", "version": 6}
# Added to a hand's id for its mirror image (Leap's ids of one session are far below).
MIRROR_ID_OFFSET = 100000
# How often a waiting connection handler looks at the stop flag and the client's messages.
_POLL_S = 0.05


def load_frames(path) -> list:
    """The frames of a Leap playback recording (plain or LZString JSON), as the importer reads
    the file."""
    return _frames(path, read_leap_json(path))


def _mirror(value):
    """value with the x of every 3-vector in it negated (the mirror image in the y-z plane)."""
    if isinstance(value, list):
        if len(value) == 3 and all(isinstance(x, (int, float)) for x in value):
            return [-value[0], value[1], value[2]]
        return [_mirror(v) for v in value]
    if isinstance(value, dict):
        return {k: _mirror(v) for k, v in value.items()}
    return value


def mirrored(frames: list) -> list:
    """The frames with, beside each right hand, its mirror image: a left hand with id + 100000,
    and its pointables (ids + 100000 too). A frame's hands are then right, left."""
    out = []
    for frame in frames:
        frame = copy.deepcopy(frame)
        rights = [h for h in frame.get("hands") or [] if h.get("type") == "right"]
        for hand in rights:
            left = {**_mirror(hand), "type": "left", "id": hand["id"] + MIRROR_ID_OFFSET}
            frame["hands"].append(left)
            frame["pointables"] += [
                {**_mirror(p), "handId": left["id"], "id": p.get("id", 0) + MIRROR_ID_OFFSET}
                for p in frame.get("pointables") or [] if p.get("handId") == hand["id"]]
        out.append(frame)
    return out


class LeapEmulator:
    """A Leap service replaying `frames` (see the module docstring); start() binds the port
    (an OSError naming it when it is taken) and serves on a background thread."""

    def __init__(self, frames: list, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 speed: float = 1.0, loop: bool = False, drop_every: int = 0,
                 malformed_every: int = 0, restart_every: int = 0, restart_pause: float = 0.5,
                 hello: dict | None = None):
        if not speed > 0:
            raise ValueError(f"speed: expected a positive factor, got {speed}")
        for name, every in (("drop_every", drop_every), ("malformed_every", malformed_every),
                            ("restart_every", restart_every)):
            if every < 0:
                raise ValueError(f"{name}: expected 0 (never) or a frame count, got {every}")
        self.frames = list(frames)
        self.host = host
        self._port = int(port)
        self.speed = float(speed)
        self.loop = loop
        self.drop_every, self.malformed_every = drop_every, malformed_every
        self.restart_every, self.restart_pause = restart_every, restart_pause
        self.hello = HELLO if hello is None else hello
        stamps = [f["timestamp"] for f in self.frames]
        steps = sorted(b - a for a, b in zip(stamps, stamps[1:]))
        self._first = stamps[0] if stamps else 0
        # One lap: first to last frame plus a typical step, so a looped timestamp keeps rising.
        self._lap = (stamps[-1] - stamps[0] + steps[len(steps) // 2]) if steps else 0
        self._texts = [json.dumps(f) for f in self.frames]
        self._lock = threading.Lock()
        self._clients: set = set()
        self._restart = threading.Event()
        self._service = Background(self._serve, "handsculpt-emulate-leap")
        self._server = None
        self.received: list = []        # the clients' messages, parsed
        self.connections = self.sent = self.dropped = self.malformed = self.restarts = 0
        self.error: str | None = None   # why listening again after a restart failed

    @property
    def port(self) -> int:
        """The port served: the bound one (port 0 picks a free one)."""
        return self._port

    @property
    def uri(self) -> str:
        return f"ws://{self.host}:{self.port}/v6.json"

    def _bind(self):
        try:
            server = serve(self._handle, self.host, self._port, compression=None)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise OSError(exc.errno, f"port {self._port} on {self.host} is in use (another "
                              "Leap service or emulator?)") from None
            raise
        self._port = server.socket.getsockname()[1]
        return server

    def start(self) -> "LeapEmulator":
        if not self._service.running:
            self._server = self._bind()
            self._service.start()
        return self

    def stop(self) -> None:
        self._service.stop(5.0)

    def __enter__(self) -> "LeapEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def restart(self) -> None:
        """Restarts the service now (as restart_every does)."""
        self._restart.set()

    def send_raw(self, text: str | bytes) -> int:
        """Sends `text` as it is to every connected client; returns how many got it."""
        with self._lock:
            clients = list(self._clients)
        count = 0
        for conn in clients:
            try:
                conn.send(text)
                count += 1
            except ConnectionClosed:
                pass
        return count

    def wait_clients(self, count: int = 1, timeout: float = 5.0) -> bool:
        """Blocks until `count` clients have been sent the version message (tests)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if len(self._clients) >= count:
                    return True
            time.sleep(0.01)
        return False

    # --- the service thread -------------------------------------------------------------------

    def _serve(self) -> None:
        stopping = self._service.stopping
        while not stopping.is_set():
            server = self._server
            accept = threading.Thread(target=server.serve_forever, daemon=True,
                                      name="handsculpt-emulate-leap-accept")
            accept.start()
            while not stopping.is_set() and not self._restart.wait(_POLL_S):
                pass
            server.shutdown(code=1001 if stopping.is_set() else 1012)
            accept.join()
            if stopping.is_set():
                return
            self._restart.clear()
            self.restarts += 1
            while not stopping.wait(self.restart_pause):
                try:
                    self._server = self._bind()
                    break
                except OSError as exc:      # taken while we were down: say so, try again
                    self.error = str(exc)

    def _listen(self, conn, until: float) -> None:
        """Takes the client's messages until host time `until` (ConnectionClosed when the
        connection closes; returns at once when the emulator stops)."""
        while not self._service.stopping.is_set():
            left = until - time.monotonic()
            if left <= 0:
                return
            try:
                message = conn.recv(timeout=min(left, _POLL_S))
            except TimeoutError:
                continue
            try:
                self.received.append(json.loads(message))
            except ValueError:
                self.received.append(message)

    def _text(self, i: int, lap: int) -> str:
        if lap == 0:
            return self._texts[i]
        return json.dumps({**self.frames[i], "timestamp": self.frames[i]["timestamp"]
                           + lap * self._lap})

    def _handle(self, conn) -> None:
        try:
            conn.send(json.dumps(self.hello))
            with self._lock:
                self._clients.add(conn)
                self.connections += 1
            start, n = time.monotonic(), 0
            for lap in itertools.count():
                for i, frame in enumerate(self.frames):
                    offset = lap * self._lap + frame["timestamp"] - self._first
                    self._listen(conn, start + offset / 1e6 / self.speed)
                    if self._service.stopping.is_set():
                        return
                    n += 1
                    if self.drop_every and n % self.drop_every == 0:
                        self.dropped += 1
                        continue
                    text = self._text(i, lap)
                    if self.malformed_every and n % self.malformed_every == 0:
                        text = text[: len(text) // 2]
                        self.malformed += 1
                    conn.send(text)
                    self.sent += 1
                    if self.restart_every and n % self.restart_every == 0:
                        self.restart()
                if not self.loop or not self.frames:
                    break
            while not self._service.stopping.is_set():
                self._listen(conn, time.monotonic() + 1.0)
        except ConnectionClosed:
            pass
        finally:
            with self._lock:
                self._clients.discard(conn)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m handsculpt.emulate leap",
                                     description="Serves a Leap playback recording as a Leap "
                                     "service (WebSocket protocol 6).")
    parser.add_argument("recording", help="a Leap playback file (.json or .json.lz)")
    parser.add_argument("--host", default=DEFAULT_HOST)
    parser.add_argument("--port", type=int, default=DEFAULT_PORT)
    parser.add_argument("--speed", type=float, default=1.0, help="replay speed factor")
    parser.add_argument("--loop", action="store_true", help="start over after the last frame")
    parser.add_argument("--two-hands", action="store_true",
                        help="add each right hand's mirror image as a left hand")
    parser.add_argument("--drop-every", type=int, default=0, metavar="N")
    parser.add_argument("--malformed-every", type=int, default=0, metavar="N")
    parser.add_argument("--restart-every", type=int, default=0, metavar="N")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    frames = load_frames(args.recording)
    if args.two_hands:
        frames = mirrored(frames)
    emulator = LeapEmulator(frames, host=args.host, port=args.port, speed=args.speed,
                            loop=args.loop, drop_every=args.drop_every,
                            malformed_every=args.malformed_every,
                            restart_every=args.restart_every)
    try:
        emulator.start()
    except OSError as exc:
        print(f"emulate leap: {exc.strerror or exc}", file=sys.stderr)
        return 1
    return serve_until_interrupted(emulator, emulator.uri,
                                   f"Leap service replaying {len(frames)} frames")
