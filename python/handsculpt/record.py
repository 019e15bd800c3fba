"""Record a live source into an HSLOG file without Blender: `handsculpt record SOURCE ... --out LOG`.

Sources (each with its own options; `handsculpt record SOURCE --help`):
    simulated  the simulated glove (no hardware): --gesture, --sensors, --rate
    glove      a CyberGlove on a serial port (--port, --baud), with an optional wrist tracker
               (--tracker fastrak|flock, --tracker-port, --tracker-baud, --station)
    osc        hand joints over OSC (UDP): --host, --port
    leap       a Leap Motion / Ultraleap service's WebSocket (protocol 6): --host, --port
    vmc        a VMC-protocol sender (OSC over UDP): --host, --port

The recording stops on Ctrl-C, on SIGTERM, or after --seconds, and keeps everything received
until then: the log is written to LOG.partial as samples arrive and renamed to LOG when the
recording stops (a killed recording leaves LOG.partial, which `handsculpt info` reads). A source
that sends joints makes a joints log; the glove makes a glove log (raw sensors, with the
tracker's poses). --hand both makes one two-hand log from a source that names its hands (osc,
leap, vmc). Exit status: 0 with the log written (also when stopped by Ctrl-C or SIGTERM, the
normal ways to stop), 1 when nothing was received (no log is left), 2 for bad options.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time

from .hands import HANDS

__all__ = ["SOURCES", "add_arguments", "record", "run_from_args"]

# Sources whose samples name their hand, so that one log can hold both hands.
_TWO_HANDED = ("osc", "leap", "vmc")
SOURCES = ("simulated", "glove", "osc", "leap", "vmc")
# Seconds between the status lines on stderr.
STATUS_INTERVAL = 1.0
# Seconds a listener (osc, vmc) has to bind its port before the recording gives up.
LISTEN_TIMEOUT = 2.0


class _Opened:
    """A started source: the samples' source, an optional tracker (its poses go with each
    sample), the tracker's station filter, and what the log's header says of them."""

    def __init__(self, source, tracker=None, station=None, layout: str | None = None,
                 units: str = "cm", rate_hz: float | None = None):
        self.source, self.tracker, self.station = source, tracker, station
        self.layout, self.units, self.rate_hz = layout, units, rate_hz

    def start(self) -> "_Opened":
        self.source.start()
        if self.tracker is not None and self.tracker is not getattr(self.source, "wrist", None):
            self.tracker.start()
        return self

    def stop(self) -> None:
        for device in (self.source, self.tracker):
            stop = getattr(device, "stop", None)
            if stop is not None:
                stop()


def _open(args: argparse.Namespace) -> _Opened:
    """The source the options name, not yet started (raises ValueError for bad options)."""
    one = None if args.hand == "both" else args.hand
    if args.source == "simulated":
        from .devices.simulated import SimulatedGlove
        glove = SimulatedGlove(args.gesture, sensors=args.sensors, rate_hz=args.rate, hand=one)
        return _Opened(glove, rate_hz=args.rate)
    if args.source == "glove":
        from .devices.cyberglove import CyberGlove
        glove = CyberGlove(args.port, args.baud)
        if args.tracker == "none":
            return _Opened(glove)
        if args.tracker == "fastrak":
            from .devices.fastrak import Fastrak
            tracker = Fastrak(args.tracker_port, args.tracker_baud, stations=(args.station,))
        else:
            from .devices.flock import FlockOfBirds
            tracker = FlockOfBirds(args.tracker_port, args.tracker_baud, station=args.station)
        return _Opened(glove, tracker, station=args.station, units=tracker.units)
    if args.source == "osc":
        from .devices.osc import OscHand
        osc = OscHand(args.host, args.port, hand=one or "right")
        return _Opened(osc, osc.wrist)
    if args.source == "leap":
        from .devices.leap_ws import LeapSource
        return _Opened(LeapSource(args.host, args.port), layout="mediapipe21")
    from .devices.vmc import VmcHand
    return _Opened(VmcHand(args.host, args.port), layout="mediapipe21")


def _writer(args: argparse.Namespace, opened: _Opened, first):
    """The log's writer, made once the first sample is known (a joints source's layout)."""
    from .devices.base import JointsSample
    from .hand import HandModel
    from .logs import LogWriter

    options = dict(device=getattr(opened.source, "name", args.source), units=opened.units,
                   rate_hz=opened.rate_hz,
                   extra={"recorded_by": f"handsculpt record {args.source}"})
    if args.hand == "both":
        options["hands"] = HANDS
        options["hand_headers"] = {hand: {"hand_model": HandModel(handedness=hand).to_dict()}
                                   for hand in HANDS}
    else:
        options["hand"] = args.hand
        options["hand_model"] = HandModel(handedness=args.hand).to_dict()
    if isinstance(first, JointsSample):
        return LogWriter(args.out, kind="joints", layout=first.layout, **options)
    return LogWriter(args.out, kind="glove", sensors=len(first.raw), **options)


def _status(args, source, recorder, started: float) -> str:
    stats = source.stats
    line = (f"record {args.source}: {recorder.samples_recorded} samples in "
            f"{time.monotonic() - started:.0f} s, {stats.rate_hz:.0f} Hz")
    if stats.corrupt_frames:
        line += f", {stats.corrupt_frames} refused"
    if getattr(recorder, "samples_other_hand", 0):
        line += f", {recorder.samples_other_hand} of the other hand left out"
    extra = getattr(source, "status_line", None)
    said = extra() if callable(extra) else None
    if said:
        line += f"; {said}"
    elif not stats.connected and stats.last_error:
        line += f"; {stats.last_error}"
    return line


def record(args: argparse.Namespace, stop: threading.Event, say=print) -> int:
    """Records until `stop` is set or args.seconds pass; the exit status (see the docstring).
    say: where the status lines go."""
    from .logs import Recorder

    opened = _open(args).start()
    listening = getattr(opened.source, "wait_listening", None)
    if listening is not None and not listening(LISTEN_TIMEOUT):
        opened.stop()                         # a UDP port in use, or an address not ours
        raise ValueError(f"{args.host}:{args.port}: "
                         + (opened.source.stats.last_error or "not listening after "
                            f"{LISTEN_TIMEOUT:g} s"))
    started = time.monotonic()
    deadline = None if args.seconds is None else started + args.seconds
    writer = recorder = None
    next_status = started
    try:
        while not stop.is_set():
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                break
            if recorder is None:
                first = opened.source.latest()
                if first is not None:   # the buffer still holds it: the recorder drains it
                    writer = _writer(args, opened, first)
                    recorder = Recorder(writer, opened.source, opened.tracker,
                                        station=opened.station).start()
            if now >= next_status:
                if recorder is None:
                    stats = opened.source.stats
                    error = f" ({stats.last_error})" if stats.last_error else ""
                    say(f"record {args.source}: waiting for the first sample{error}")
                else:
                    say(_status(args, opened.source, recorder, started))
                next_status = now + STATUS_INTERVAL
            stop.wait(0.02)
    finally:
        try:
            if recorder is not None:
                recorder.stop()
        finally:
            opened.stop()
            if writer is not None:
                writer.close()
    if writer is None:
        say(f"record {args.source}: nothing received; no log written")
        return 1
    say(f"record {args.source}: {recorder.samples_recorded} samples -> {args.out}")
    return 0


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text}")
    return value


def _port(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port 0..65535, got {text}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="source", metavar="SOURCE")
    sub.required = True

    def source(name: str, help_: str) -> argparse.ArgumentParser:
        command = sub.add_parser(name, help=help_, description=help_)
        command.add_argument("--out", required=True, metavar="LOG",
                             help="the log to write (HSLOG; .gz compresses); never replaced")
        command.add_argument("--seconds", type=_positive, metavar="S",
                             help="stop after S seconds (default: Ctrl-C or SIGTERM)")
        hands = (*HANDS, "both") if name in _TWO_HANDED else HANDS
        command.add_argument("--hand", choices=hands, default="right",
                             help="the hand to record" + (" (both: one two-hand log)"
                                                           if name in _TWO_HANDED else ""))
        return command

    simulated = source("simulated", "the simulated glove (no hardware)")
    simulated.add_argument("--gesture", default="flat", help="the gesture preset to hold")
    simulated.add_argument("--sensors", type=int, choices=(18, 22), default=22)
    simulated.add_argument("--rate", type=_positive, default=100.0, help="records per second")
    glove = source("glove", "a CyberGlove on a serial port, with an optional wrist tracker")
    glove.add_argument("--port", required=True, help="the glove's serial port or pyserial URL")
    glove.add_argument("--baud", type=int, default=115200)
    glove.add_argument("--tracker", choices=("none", "fastrak", "flock"), default="none")
    glove.add_argument("--tracker-port", help="the tracker's serial port or pyserial URL")
    glove.add_argument("--tracker-baud", type=int, default=115200)
    glove.add_argument("--station", type=int, default=1, help="the tracker station on the wrist")
    for name, help_, port in (
            ("osc", "hand joints over OSC (UDP)", 9400),
            ("leap", "a Leap Motion / Ultraleap service's WebSocket (protocol 6)", 6437),
            ("vmc", "a VMC-protocol sender (OSC over UDP)", 39539)):
        network = source(name, help_)
        network.add_argument("--host", default="127.0.0.1",
                             help="the address to " + ("connect to" if name == "leap"
                                                       else "listen on"))
        network.add_argument("--port", type=_port, default=port, help=f"default {port}")


def run_from_args(args: argparse.Namespace) -> int:
    if args.source == "glove" and args.tracker != "none" and not args.tracker_port:
        print("handsculpt record glove: --tracker needs --tracker-port", file=sys.stderr)
        return 2
    from .logs.writer import partial_path

    for path in (args.out, partial_path(args.out)):
        if os.path.lexists(path):
            print(f"handsculpt record {args.source}: {path} exists (a log is never replaced: "
                  "choose another --out)", file=sys.stderr)
            return 2
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return record(args, stop, say=lambda line: print(line, file=sys.stderr, flush=True))
    except (ValueError, FileExistsError) as exc:
        print(f"handsculpt record {args.source}: {exc}", file=sys.stderr)
        return 2
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
