"""`handsculpt camera`: the camera tracker process: a webcam (or a video file) -> the hand over OSC
and/or a recorded joints log. A process of its own, so that Blender never waits on inference.

    handsculpt camera                                   # camera 0 -> OSC 127.0.0.1:9400
    handsculpt camera --device 1 --record take.hslog.gz --no-smoothing
    handsculpt camera --video clip.avi --record hand.hslog.gz --osc 127.0.0.1:9401

Each hand goes out as `/handsculpt/joints "mediapipe21" x0 y0 z0 ...` (mm, the camera frame of
`handsculpt.camera.placement`); every second a status message
`/handsculpt/camera/status fps detection latency_ms hand` (floats: frames per second, the share
of frames where a hand was found, the median latency from frame read to placed joints, and 1.0 when the last
frame gave a sample of the hand followed, 0.0 for "no hand") is sent and printed. The log (kind joints, layout
mediapipe21, mm) is opened at the first hand, so its header's hand_model handedness is the hand
followed. Ends at the end of a video, after --max-frames, or on SIGTERM/SIGINT (exit 0, the log
closed); prints a summary: frames, detection rate, median latency (and the part of it until
MediaPipe's landmarks).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time

import numpy as np
from pythonosc.udp_client import SimpleUDPClient

from ..devices.osc import DEFAULT_HOST, DEFAULT_PORT, OscSender

__all__ = ["ADDRESS_STATUS", "add_arguments", "run", "run_from_args"]

ADDRESS_STATUS = "/handsculpt/camera/status"
_STATUS_EVERY_S = 1.0


def _host_port(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
        if not (host and 0 < number < 65536):
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}") from None
    return host, number


def add_arguments(parser: argparse.ArgumentParser) -> None:
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--device", type=int, default=None, metavar="N",
                       help="camera index (default 0)")
    where.add_argument("--video", default=None, metavar="FILE", help="a video file instead")
    parser.add_argument("--osc", type=_host_port, default=None, metavar="HOST:PORT",
                        help="where to send the hand (default 127.0.0.1:9400 unless --record "
                             "is given alone)")
    parser.add_argument("--record", default=None, metavar="LOG",
                        help="record a joints log (.hslog or .hslog.gz; must not exist)")
    parser.add_argument("--mirror", dest="mirrored", action="store_true", default=False,
                        help="the frames are mirror images (a camera set to flip its picture)")
    parser.add_argument("--no-mirror", dest="mirrored", action="store_false",
                        help="the frames are as the camera sees (default)")
    parser.add_argument("--hand", choices=("left", "right"), default=None,
                        help="follow this hand (default: the first one seen)")
    parser.add_argument("--max-frames", type=int, default=None, metavar="N")
    parser.add_argument("--fov", type=float, default=None, metavar="DEG",
                        help="the camera's horizontal field of view (default 60)")
    parser.add_argument("--hand-size", type=float, default=1.0, metavar="S",
                        help="the hand's size, 1 = the average adult (sets the depth)")
    parser.add_argument("--no-smoothing", dest="smoothing", action="store_false", default=True)
    parser.add_argument("--min-cutoff", type=float, default=1.5, metavar="HZ",
                        help="One Euro filter cutoff at rest (default 1.5)")
    parser.add_argument("--beta", type=float, default=0.01,
                        help="One Euro filter speed coefficient, per mm/s (default 0.01)")
    parser.add_argument("--model", default=None, help="the hand_landmarker.task to use")
    parser.add_argument("--quiet", action="store_true", help="print only the summary")
    parser.add_argument("--exit-with-stdin", action="store_true",
                        help="stop when standard input closes: a parent that starts the tracker "
                             "with a pipe there (the Blender add-on) cannot leave it running, "
                             "even when the parent is killed")


def _open_log(path, hand: str, source: str, video: bool, mirrored: bool, fov: float,
              rate_hz):
    from ..logs import LogWriter
    from .placement import CAMERA_FRAME
    return LogWriter(path, kind="joints", layout="mediapipe21", units="mm",
                     device="camera (MediaPipe)", rate_hz=rate_hz,
                     clock="video" if video else "monotonic",
                     hand_model={"handedness": hand},
                     extra={"handedness_source": source, "mirrored": mirrored, "fov_deg": fov,
                            "frame": CAMERA_FRAME,
                            "wrist": "MediaPipe's wrist landmark 0, placed by the pinhole "
                                     "camera; column 0 2/3 of the way from it to each "
                                     "finger's base landmark"})


class _Sender(OscSender):
    """The OscSender of the joints, which also sends the status message."""

    def __init__(self, host: str, port: int):
        super().__init__(host, port)
        self._status = SimpleUDPClient(host, port)

    def send_status(self, values: list[float]) -> None:
        self._status.send_message(ADDRESS_STATUS, [float(v) for v in values])

    def close(self) -> None:
        super().close()
        self._status.close()


def run(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    from .placement import DEFAULT_FOV_DEG
    from .smoothing import OneEuroFilter
    from .source import LAYOUT, Tracker

    stop = stop or threading.Event()       # set by SIGTERM/SIGINT, or by the caller
    fov = DEFAULT_FOV_DEG if args.fov is None else args.fov
    osc = args.osc or (None if args.record else (DEFAULT_HOST, DEFAULT_PORT))
    say = (lambda text: None) if args.quiet else (lambda text: print(text, flush=True))
    smoothing = OneEuroFilter(args.min_cutoff, args.beta) if args.smoothing else None
    device = 0 if args.device is None and args.video is None else args.device
    if args.record and os.path.exists(args.record):
        print(f"handsculpt camera: {args.record}: the log exists already", file=sys.stderr)
        return 2
    if args.exit_with_stdin:
        _watch_stdin(stop)
    handlers = {}
    for number in (signal.SIGTERM, signal.SIGINT):
        try:
            handlers[number] = signal.signal(number, lambda *_: stop.set())
        except ValueError:          # not the main thread (tests): the caller's stop event
            pass
    try:
        tracker = Tracker(device=device, video=args.video, model=args.model, fov_deg=fov,
                          hand=args.hand, hand_size=args.hand_size, mirrored=args.mirrored,
                          smoothing=smoothing)
    except (ImportError, OSError, ValueError) as exc:
        _restore(handlers)
        print(f"handsculpt camera: {exc}", file=sys.stderr)
        return 2
    source = "declared" if args.hand else "data"
    sender = _Sender(*osc) if osc else None
    writer = None
    next_status = time.monotonic() + _STATUS_EVERY_S
    say(f"handsculpt camera: {tracker.frames.name} -> "
        f"{'OSC %s:%d' % osc if osc else ''}{' and ' if osc and args.record else ''}"
        f"{args.record or ''}")
    try:
        while not stop.is_set() and (args.max_frames is None
                                     or tracker.stats.frames < args.max_frames):
            result = tracker.step()
            if result is None:
                break
            if result.joints is not None:
                if sender is not None:
                    sender.send_joints(result.joints, LAYOUT)
                if args.record and writer is None:
                    writer = _open_log(args.record, result.hand, source,
                                       tracker.frames.is_file, args.mirrored, fov,
                                       tracker.frames.fps)
                if writer is not None:
                    writer.write_joints(result.time, result.joints)
            if time.monotonic() >= next_status:
                next_status += _STATUS_EVERY_S
                _status(tracker, sender, say)
        _status(tracker, sender, say)
    finally:
        _restore(handlers)
        if args.record and writer is None:      # no hand at all: an empty log says so
            writer = _open_log(args.record, args.hand or "right",
                               source if args.hand else "default", tracker.frames.is_file,
                               args.mirrored, fov, tracker.frames.fps)
        if writer is not None:
            writer.close()
        if sender is not None:
            sender.close()
        totals = tracker.stats
        latency = np.median(tracker.latencies) * 1000.0 if tracker.latencies else 0.0
        inference = (np.median(tracker.landmark_latencies) * 1000.0
                     if tracker.landmark_latencies else 0.0)
        tracker.close()
    print(f"handsculpt camera: {totals.frames} frames, a hand found in {totals.detected} "
          f"({100.0 * totals.detection_rate:.1f} %), median latency {latency:.1f} ms "
          f"(landmarks {inference:.1f} ms), "
          f"{totals.samples} samples{f' of the {tracker.hand} hand' if tracker.hand else ''}"
          f"{f', {totals.other_hand} frames with the other hand' if totals.other_hand else ''}"
          f"{f', {totals.label_disagreements} labels overruled by the geometry' if totals.label_disagreements else ''}",
          flush=True)
    return 0


def _watch_stdin(stop: threading.Event) -> None:
    """Sets `stop` when standard input reaches its end: the parent holding the pipe's other end
    has closed it or died (the kernel closes a killed process's files, SIGKILL included)."""
    def watch() -> None:
        try:
            while sys.stdin.buffer.read(4096):
                pass
        except (OSError, ValueError):
            pass
        stop.set()

    threading.Thread(target=watch, daemon=True, name="handsculpt-camera-stdin").start()


def _restore(handlers: dict) -> None:
    for number, handler in handlers.items():
        signal.signal(number, handler)


def _status(tracker, sender, say) -> None:
    stats = tracker.stats
    values = [stats.fps, stats.detection, stats.latency_ms, 1.0 if stats.hand else 0.0]
    if sender is not None:
        sender.send_status(values)
    say(f"status fps {values[0]:.1f} detection {values[1]:.2f} latency {values[2]:.1f} ms, "
        f"{'hand' if stats.hand else 'no hand'}")


def run_from_args(args: argparse.Namespace) -> int:
    return run(args)
