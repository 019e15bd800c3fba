"""`handsculpt camera`: the camera tracker process: a webcam (or a video file) -> the hand over OSC
and/or a recorded joints log. A process of its own, so that Blender never waits on inference.

    handsculpt camera                                   # camera 0 -> OSC 127.0.0.1:9400
    handsculpt camera --device 1 --record take.hslog.gz --no-smoothing
    handsculpt camera --video clip.avi --record hand.hslog.gz --osc 127.0.0.1:9401 --hand left

Both hands are followed unless `--hands left|right` (or `--hand X`, the same: only X) says one.
Each hand seen goes out with its id, `/handsculpt/<hand>/joints "mediapipe21" x0 y0 z0 ...` (mm,
the camera frame of `handsculpt.camera.placement`), both hands of a frame in one bundle; every
second a status message `/handsculpt/camera/status fps detection latency_ms hand` (floats: frames
per second, the share of frames where a hand was found, the median latency from frame read to
placed joints, and 1.0 when the last frame gave a sample of a hand followed, 0.0 for "no hand") is
sent and printed, the printed line naming the hands of the last frame and, once there are any,
the detections dropped because another in their frame was the same hand. The recording
(`--record`, kind joints, layout mediapipe21, mm; `camera.recording`) is a one-hand log following
one hand, a two-hand log following both. Ends at the end of a video, after --max-frames, or on
SIGTERM/SIGINT (exit 0, the log closed); prints a summary: frames, detection rate, median latency
(and the part of it until MediaPipe's landmarks), samples (per hand when following both).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import socket
import sys
import threading
import time
import zipfile

import numpy as np
from pythonosc.udp_client import SimpleUDPClient

from ..devices.osc import DEFAULT_HOST, DEFAULT_PORT, OscSender
from .model import MODEL_NAME
from .placement import DEFAULT_FOV_DEG, FOV_RANGE_DEG

__all__ = ["ADDRESS_STATUS", "add_arguments", "run", "run_from_args"]

ADDRESS_STATUS = "/handsculpt/camera/status"
_STATUS_EVERY_S = 1.0


def _host_port(text: str) -> tuple[str, int]:
    """HOST:PORT, the host one this machine can resolve (a name or an address)."""
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
        if not (host and 0 < number < 65536):
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}") from None
    try:
        socket.getaddrinfo(host, number, type=socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as exc:
        raise argparse.ArgumentTypeError(f"{text}: unknown host {host!r} ({exc})") from None
    return host, number


def _number(low: float, high: float = math.inf, *, above: bool = False):
    """An argparse type: a finite float from low (excluded where above) to high."""
    def number(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if math.isfinite(value) and (value > low if above else value >= low) and value <= high:
            return value
        where = f"above {low:g}" if above else f"from {low:g}"
        where += f" to {high:g}" if high < math.inf else ""
        raise argparse.ArgumentTypeError(f"expected a number {where}, got {text!r}")
    return number


def _frame_count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of frames, 1 or more, got "
                                         f"{text!r}")
    return value


def _model(text: str) -> str:
    """A hand landmarker .task: an existing file that is a zip archive, as MediaPipe's are."""
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError(f"{text}: no such file (the hand landmarker model, "
                                         f"{MODEL_NAME})")
    if not zipfile.is_zipfile(text):
        raise argparse.ArgumentTypeError(f"{text}: not a hand landmarker model (a {MODEL_NAME} "
                                         "is a zip archive)")
    return text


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
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--hands", choices=("left", "right", "both"), default=None,
                       help="the hands to follow (default both)")
    which.add_argument("--hand", choices=("left", "right"), default=None,
                       help="follow only this hand (as --hands)")
    parser.add_argument("--max-frames", type=_frame_count, default=None, metavar="N",
                        help="stop after N frames (1 or more)")
    parser.add_argument("--fov", type=_number(*FOV_RANGE_DEG), default=None, metavar="DEG",
                        help="the camera's horizontal field of view, "
                             f"{FOV_RANGE_DEG[0]:g}-{FOV_RANGE_DEG[1]:g} degrees (default "
                             f"{DEFAULT_FOV_DEG:g})")
    parser.add_argument("--hand-size", type=float, default=1.0, metavar="S",
                        help="the hand's size, 1 = the average adult (sets the depth)")
    parser.add_argument("--no-smoothing", dest="smoothing", action="store_false", default=True)
    parser.add_argument("--min-cutoff", type=_number(0.0, above=True), default=1.5, metavar="HZ",
                        help="One Euro filter cutoff at rest, above 0 (default 1.5)")
    parser.add_argument("--beta", type=_number(0.0), default=0.01,
                        help="One Euro filter speed coefficient, per mm/s, 0 or more "
                             "(default 0.01)")
    parser.add_argument("--model", type=_model, default=None,
                        help=f"the {MODEL_NAME} to use")
    parser.add_argument("--quiet", action="store_true", help="print only the summary")
    parser.add_argument("--exit-with-stdin", action="store_true",
                        help="stop when standard input closes: a parent that starts the tracker "
                             "with a pipe there (the Blender add-on) cannot leave it running, "
                             "even when the parent is killed")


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
    from .recording import open_log
    from .smoothing import OneEuroFilter
    from .source import LAYOUT, Tracker, followed_hands

    stop = stop or threading.Event()       # set by SIGTERM/SIGINT, or by the caller
    fov = DEFAULT_FOV_DEG if args.fov is None else args.fov
    osc = args.osc or (None if args.record else (DEFAULT_HOST, DEFAULT_PORT))
    say = (lambda text: None) if args.quiet else (lambda text: print(text, flush=True))
    device = 0 if args.device is None and args.video is None else args.device
    try:
        # Every value checked before anything is opened (argparse checked them too: run() may
        # be given a namespace of its own).
        smoothing = OneEuroFilter(args.min_cutoff, args.beta) if args.smoothing else None
        hands = followed_hands(args.hand, getattr(args, "hands", None))
        if args.max_frames is not None and args.max_frames < 1:
            raise ValueError(f"max_frames: expected 1 or more, got {args.max_frames}")
    except ValueError as exc:
        print(f"handsculpt camera: {exc}", file=sys.stderr)
        return 2
    if args.record and os.path.lexists(args.record):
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
    tracker = writer = sender = None
    try:
        tracker = Tracker(device=device, video=args.video, model=args.model, fov_deg=fov,
                          hands=hands, hand_size=args.hand_size, mirrored=args.mirrored,
                          smoothing=smoothing)
        sender = _Sender(*osc) if osc else None
        if args.record:                     # the last thing opened: nothing after it can fail
            writer = open_log(args.record, hands, video=tracker.frames.is_file,
                              mirrored=args.mirrored, fov=fov, rate_hz=tracker.frames.fps)
    except (ImportError, OSError, ValueError) as exc:
        _restore(handlers)
        if sender is not None:
            sender.close()
        if tracker is not None:
            tracker.close()
        print(f"handsculpt camera: {exc}", file=sys.stderr)
        return 2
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
            if result.hands:
                if sender is not None:
                    sender.send_hands(result.hands, LAYOUT)
                if writer is not None:
                    for hand, joints in result.hands.items():
                        writer.write_joints(result.time, joints, hand=hand)
            if time.monotonic() >= next_status:
                next_status += _STATUS_EVERY_S
                _status(tracker, sender, say)
        _status(tracker, sender, say)
    finally:
        _restore(handlers)
        if writer is not None:
            writer.close()                      # no hand at all: an empty log says so
        if sender is not None:
            sender.close()
        totals = tracker.stats
        latency = np.median(tracker.latencies) * 1000.0 if tracker.latencies else 0.0
        inference = (np.median(tracker.landmark_latencies) * 1000.0
                     if tracker.landmark_latencies else 0.0)
        tracker.close()
    print(f"handsculpt camera: {totals.frames} frames, a hand found in {totals.detected} "
          f"({100.0 * totals.detection_rate:.1f} %), median latency {latency:.1f} ms "
          f"(landmarks {inference:.1f} ms), {totals.samples} samples{_of_hands(tracker, totals)}"
          f"{_counted(totals.other_hand, 'frames with the other hand')}"
          f"{_counted(totals.label_disagreements, 'labels overruled by the geometry')}"
          f"{_dropped(totals)}", flush=True)
    return 0


def _of_hands(tracker, totals) -> str:
    """Whose the samples are: " of the left hand" (one followed), " (left 12, right 30)"."""
    if len(tracker.hands) == 1:
        return f" of the {tracker.hands[0]} hand"
    return f" ({', '.join(f'{h} {totals.hand_samples.get(h, 0)}' for h in tracker.hands)})"


def _counted(count: int, what: str) -> str:
    """The text ", N what" where N is not 0, else nothing."""
    return f", {count} {what}" if count else ""


def _dropped(totals) -> str:
    if not totals.duplicates:
        return ""
    return (f", {totals.duplicates} duplicate hand{'s' if totals.duplicates > 1 else ''} "
            "dropped (another detection in the frame was that hand)")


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
    seen = f"hand ({' and '.join(stats.seen)})" if stats.hand else "no hand"
    say(f"status fps {values[0]:.1f} detection {values[1]:.2f} latency {values[2]:.1f} ms, "
        f"{seen}{_dropped(stats)}")


def run_from_args(args: argparse.Namespace) -> int:
    return run(args)
