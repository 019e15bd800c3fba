"""The camera source's tracker process, started and stopped by the add-on: no bpy in here.

Hand tracking runs in a separate process (`handsculpt camera`, issue 12) so that Blender never
waits for inference. `TrackerProcess` starts it with the Python Blender runs (sys.executable),
with PYTHONPATH set so that the child finds the handsculpt package and the extensions' wheels
(this process's sys.path), and tells it where to send the hand with `--osc 127.0.0.1:PORT`: the
port of the add-on's own OscHand, which receives the joints and the tracker's status messages.

Stopping is terminate, wait STOP_WAIT_S, then kill and wait: the process is always reaped.
Every started process is in `_running` until it is stopped, and `stop_all` (registered with
atexit by `register`) stops what is left when Blender exits, so no tracker outlives the add-on.
The child's output (stdout and stderr in one pipe) is read by a thread (a full pipe would block
it) and its last lines kept, so a tracker that ends or dies is reported with what it said last:
its summary at the end of a video, its error message or the last line of a traceback.
"""

from __future__ import annotations

import atexit
import collections
import dataclasses
import importlib.util
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

__all__ = ["CameraConfig", "TrackerProcess", "find_model", "missing_parts", "stop_all",
           "tracker_argv"]

# Seconds a tracker has to exit after SIGTERM before it is killed.
STOP_WAIT_S = 3.0
# Lines of the tracker's output kept for the status line.
OUTPUT_LINES = 20
# The command before the tracker's options; None: this Python running `handsculpt camera`.
# (The add-on's tests put a stand-in tracker here until the real one is merged.)
TRACKER_PREFIX: list[str] | None = None
# The modules the real tracker imports (find_spec only: importing them costs seconds).
CAMERA_MODULES = ("mediapipe", "cv2", "handsculpt.camera")
MODEL_ENV = "HANDSCULPT_HAND_MODEL"           # as handsculpt.camera.MODEL_ENV
# The optional extension that carries the camera's wheels and the model (addon_camera/).
CAMERA_EXTENSION = "handsculpt_camera"
# Seconds the answer of missing_parts is reused (the panel asks on every redraw).
PARTS_TTL_S = 5.0

_running: set["TrackerProcess"] = set()
_parts_cache: dict = {"time": -1.0, "missing": []}


@dataclasses.dataclass
class CameraConfig:
    """What the tracker is told: a camera index or a video file, the mirror choice and the hand
    to follow (so the hand the tracker sends is the one whose palm side the add-on uses)."""

    device: int = 0
    video: str = ""                     # a file path: play it instead of a camera
    mirror: bool = False                # the frames are mirror images (a flipping camera)
    hand: str = ""                      # "left"/"right": the hand to follow (the panel's Hand);
                                        # "both": two hands, each sent with its id


def missing_parts() -> list[str]:
    """What the real tracker needs and this Python lacks: modules (mediapipe, cv2,
    handsculpt.camera) and the hand model (find_model). Empty when the camera part is
    installed."""
    now = time.monotonic()
    if now - _parts_cache["time"] < PARTS_TTL_S:
        return list(_parts_cache["missing"])
    missing = []
    for name in CAMERA_MODULES:
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(name)
    if find_model() is None:
        missing.append(f"the hand model ({os.environ.get(MODEL_ENV) or 'hand_landmarker.task'})")
    _parts_cache.update(time=now, missing=missing)
    return list(missing)


def find_model() -> str | None:
    """The hand model file: the library's (handsculpt.camera.find_model: $HANDSCULPT_HAND_MODEL
    if set, else the package's data/hand_landmarker.task, which scripts/setup builds), else,
    with no $HANDSCULPT_HAND_MODEL, the one of the enabled HandSculpt Camera extension (its
    MODEL); None where there is none."""
    try:
        from handsculpt.camera import find_model as library_model
    except ImportError:
        library_model = None
    if library_model is not None:
        try:
            return str(library_model())
        except FileNotFoundError:
            pass
    if os.environ.get(MODEL_ENV):
        return None                         # the one named is missing: no other stands in
    for name, module in list(sys.modules.items()):
        if name.startswith("bl_ext.") and name.endswith("." + CAMERA_EXTENSION):
            model = getattr(module, "MODEL", None)
            if isinstance(model, str) and os.path.isfile(model):
                return model
    return None


def tracker_argv(config: CameraConfig, port: int, host: str = "127.0.0.1") -> list[str]:
    """The tracker's command line, sending to host:port."""
    # -P: not the working folder first on sys.path, where a folder named handsculpt (this
    # add-on's, say) would shadow the library.
    prefix = TRACKER_PREFIX or [sys.executable, "-P", "-m", "handsculpt", "camera"]
    source = ["--video", config.video] if config.video else ["--device", str(int(config.device))]
    if config.hand in ("left", "right"):
        hand = ["--hand", config.hand]
    else:                                   # "both": each hand it sees, sent with its id
        hand = ["--hands", "both"] if config.hand == "both" else []
    return [*prefix, *source, "--osc", f"{host}:{int(port)}",
            "--mirror" if config.mirror else "--no-mirror", *hand, "--exit-with-stdin"]


def child_environment() -> dict[str, str]:
    """This environment with PYTHONPATH naming the handsculpt package's folder first, then every
    folder on this process's sys.path (where Blender put the extensions' wheels)."""
    import handsculpt

    folders = [str(Path(handsculpt.__file__).resolve().parent.parent)]
    folders += [p for p in sys.path if p and os.path.isdir(p)]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(folders))
    env.setdefault("PYTHONUNBUFFERED", "1")         # its lines arrive as written
    model = find_model()
    if model is not None:
        env[MODEL_ENV] = model                      # the camera extension's, for one
    return env


class TrackerProcess:
    """One running tracker: start, alive, error, stop (idempotent)."""

    def __init__(self, argv: list[str]):
        self.argv = list(argv)
        self._process: subprocess.Popen | None = None
        self._output: collections.deque = collections.deque(maxlen=OUTPUT_LINES)
        self._reader: threading.Thread | None = None
        self._stopping = False

    @property
    def pid(self) -> int | None:
        return None if self._process is None else self._process.pid

    def start(self) -> "TrackerProcess":
        """Starts the process; OSError (no such program) is raised to the caller."""
        # stdin a pipe that only this process holds: the tracker (--exit-with-stdin) stops
        # when it closes, so even a Blender killed with SIGKILL leaves no tracker behind.
        self._process = subprocess.Popen(
            self.argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, env=child_environment(), text=True, errors="replace")
        _running.add(self)
        self._reader = threading.Thread(target=self._read_output, daemon=True,
                                        name=f"handsculpt-camera-output-{self._process.pid}")
        self._reader.start()
        return self

    def _read_output(self) -> None:
        for line in self._process.stdout:
            if line.strip():
                self._output.append(line.rstrip())

    def alive(self) -> bool:
        return self._process is not None and self._process.poll() is None

    def last_line(self) -> str:
        """The last line the tracker wrote (stdout or stderr), or ""."""
        return self._output[-1] if self._output else ""

    def error(self) -> str | None:
        """Why the tracker is gone, for the status line, or None while it runs (or after stop)."""
        if self._process is None or self._stopping or self.alive():
            return None
        if self._reader is not None:
            self._reader.join(timeout=1.0)          # its last words, before the message
        said = self.last_line()
        code = self._process.returncode
        what = "camera tracker ended" if code == 0 else f"camera tracker exited with code {code}"
        return what + (f": {said}" if said else "")

    def stop(self, timeout: float = STOP_WAIT_S) -> int | None:
        """Terminates the process, waits, kills it after `timeout`; returns its exit code."""
        process = self._process
        _running.discard(self)
        if process is None:
            return None
        self._stopping = True
        if process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        if self._reader is not None:
            self._reader.join(timeout=1.0)
        for pipe in (process.stdout, process.stdin):
            if pipe is not None:
                try:
                    pipe.close()
                except OSError:             # the tracker gone with unread input: nothing to do
                    pass
        return process.returncode


def stop_all() -> None:
    """Stops every tracker still running (unregister, Blender's exit)."""
    for process in list(_running):
        process.stop()


def register():
    atexit.register(stop_all)


def unregister():
    stop_all()
    atexit.unregister(stop_all)
