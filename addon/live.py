"""The live loop and the timeline drivers: hand grids in, offsets out, on the main thread only.

One session at a time: a connected feed (feeds/; its device threads belong to the library), the
scene it drives, and a `bpy.app.timers` callback at the feed's rate. Each tick asks the feed for
the newest grid of each hand it has seen ({hand: grid}, one hand or two) and hands them to
sculpt.apply_grids, which deforms every object bound to the scene's anchor (the fit and deform
run in C++ with the GIL released); no thread ever touches bpy data. Log replay and armatures also
follow the timeline (`on_frame_change`), so scrubbing and rendering work without a session.

The hand now (feeds/scene_hands.py), the bound objects and the clutch (sculpt.py) and the
hands' settings (hand_settings.py) are in their own modules; this one runs the loop.
"""

from __future__ import annotations

import collections
import time

import bpy

import handsculpt.blender as hsb

from . import events, feeds, recording, sculpt, status
from .feeds import scene_hands
from .feeds.scene_hands import ensure_anchor, source_label

from .hand_settings import bind_settings, enabled_hands, hand_props, two_hands

# Seconds between status line updates: the status is for people, and every property write
# is a scene update.
STATUS_INTERVAL_S = 0.25
# Weight of the newest frame in the frame time shown (an exponential average).
FRAME_TIME_SMOOTHING = 0.2
# Consecutive failing ticks after which the loop disconnects (one bad sample is reported and
# skipped; a source that fails every time is stopped rather than spamming the console).
MAX_FAILED_TICKS = 50


class Session:
    """A connected feed (feeds/) driving one scene."""

    def __init__(self, scene_name: str, feed: feeds.Feed):
        self.scene_name = scene_name
        self.feed = feed
        self.kind = feed.kind
        self.interval = 1.0 / feed.rate_hz
        self.last_key = None                  # what the last applied frame was made of
        self.failed_ticks = 0
        self.ticks: collections.deque = collections.deque(maxlen=240)
        self.recorder = None
        self.writer = None
        self.record_path: str | None = None
        self.frame_ms = 0.0                   # smoothed frame time
        self.mapped = 0
        self.message = ""
        self.status_due = 0.0                 # when the status line is next written

    @property
    def recording(self) -> bool:
        return self.recorder is not None

    @property
    def pair_hands(self) -> tuple[str, ...]:
        """The hands of a two-hand feed; () for one hand."""
        return self.feed.hands if len(self.feed.hands) > 1 else ()

    def rate_hz(self) -> float:
        measured = self.feed.measured_rate_hz()
        if measured is not None:
            return measured
        now = time.monotonic()
        return float(sum(1 for t in self.ticks if t > now - 1.0))


_session: Session | None = None
# When the timeline last applied a frame (the status line's rate for replay).
_frame_changes: collections.deque = collections.deque(maxlen=240)


def session() -> Session | None:
    return _session


def connected(scene=None) -> bool:
    return _session is not None and (scene is None or _session.scene_name == scene.name)


def scene_session(scene) -> Session | None:
    """The session if it drives `scene`, else None (what sculpt.bind and engage take)."""
    return _session if connected(scene) else None


def _current_grids(scene, config: feeds.FeedConfig | None = None, depsgraph=None) -> dict:
    """{hand: grid} of the enabled hands now (scene_hands.current_grids with this scene's
    session)."""
    return scene_hands.current_grids(scene, scene_session(scene), depsgraph=depsgraph,
                                     config=config)


def hand_status(scene, hand: str) -> str:
    """The panel's line for one hand: connected and how old its last sample is, or not seen."""
    session_ = scene_session(scene)
    if session_ is None:
        config = scene_hands.feed_config(scene)
        return feeds.kind_feed(config.kind).idle_status(config, hand)
    if not session_.pair_hands:
        return "connected"
    seen = session_.feed.seen(hand)
    if seen is None:
        return "connected · not seen"
    return f"connected · last sample {max(0.0, time.monotonic() - seen):.1f} s ago"


# --- settings changes (published by the properties' update callbacks) ----------------------

def settings_changed(scene, what: str) -> None:
    """events.SETTINGS_CHANGED: apply what changed to the bound objects at once."""
    if scene is None:
        return
    settings = scene.handsculpt
    try:
        config = scene_hands.feed_config(scene)  # the one read of the settings for this change
        if what == "source" and connected(scene) and _session.kind != settings.source:
            disconnect()                      # the panel now offers the new source's controls
        if what == "hands":
            if connected(scene) and _session.pair_hands != (enabled_hands(settings)
                                                            if two_hands(settings) else ()):
                disconnect()                  # connected for other hands: connect again
            elif connected(scene):
                _session.feed.follow(config)    # the one hand's name
            sculpt.show_previews(scene)
            sculpt.recheck()
            sculpt.invalidate()
            return
        if what in ("pose", "source"):
            if connected(scene):
                _session.feed.follow(config)    # the simulated glove's pose
                return                        # the timer applies it
            if feeds.kind_feed(config.kind).sculpts_on_settings and \
                    any(hand_props(settings, h).engaged for h in config.hands):
                try:
                    grids_ = _current_grids(scene, config)
                except ValueError:
                    return                    # no log chosen yet
                sculpt.apply_grids(scene, grids_)   # no loop running: the slider sculpts
            return
        anchor = settings.anchor
        if anchor is None:
            return
        objects = sculpt.bound_objects(scene, anchor)
        if what == "center":
            try:
                grids_ = _current_grids(scene, config)
            except ValueError:
                return                        # no hand yet: placed at the next bind
            for hand, grid in grids_.items():
                hsb.place_center(anchor, grid, bind_settings(settings, hand),
                                 palm_sign=scene_hands.palm_sign(scene, hand, config),
                                 hand=sculpt.library_hand(scene, hand))
            sculpt.invalidate()
            if not connected(scene):
                sculpt.apply_grids(scene, grids_)   # no loop running: show the new region now
        elif what == "strength":
            for obj in objects:
                hsb.set_strength(obj, settings.strength)
        elif what == "mapping_view":
            for obj in objects:
                hsb.write_mapping_view(obj, settings.mapping_view)
        elif what == "preview":
            sculpt.show_previews(scene)
            sculpt.invalidate()
    except Exception as exc:  # an update callback must never raise into the UI
        status.report(scene, f"{what}: {exc}", exc)


# --- the session ---------------------------------------------------------------------------

def connect(scene) -> Session:
    """Starts the scene's source and the timer. Raises ValueError for settings that cannot work."""
    global _session
    settings = scene.handsculpt
    if not feeds.connects(settings.source):
        raise ValueError("Log replay follows the timeline: load a log and play or scrub")
    disconnect()
    ensure_anchor(scene)                      # where the live hand is shown
    _session = Session(scene.name, feeds.open_feed(scene_hands.feed_config(scene)))
    settings.status_message = f"{source_label(_session.kind)}: connected"
    bpy.app.timers.register(tick, first_interval=0.0)
    return _session


def disconnect() -> None:
    """Stops the recorder, the source and the timer; safe to call at any time."""
    global _session
    session_, _session = _session, None
    if bpy.app.timers.is_registered(tick):
        bpy.app.timers.unregister(tick)
    if session_ is None:
        return
    errors = []
    try:
        _stop_recorder(session_)
    except Exception as exc:  # noqa: BLE001 - reported, then the source still stops
        errors.append(exc)
    session_.feed.stop()
    scene = bpy.data.scenes.get(session_.scene_name)
    if scene is not None:
        scene.handsculpt.status_rate_hz = 0.0
        scene.handsculpt.status_message = "Disconnected"
    if errors:
        raise errors[0]


def tick():
    """The timer: apply the newest hand frame; report errors, never raise."""
    session_ = _session
    if session_ is None:
        return None
    scene = bpy.data.scenes.get(session_.scene_name)
    if scene is None:                         # the scene went away (another file, deleted)
        stop_all()
        return None
    try:
        _tick(session_, scene)
        session_.failed_ticks = 0
        if _session is not session_:
            return None                       # disconnected while applying the frame
    except Exception as exc:  # never out of the timer: report, count, go on
        session_.failed_ticks += 1
        status.report(scene, str(exc) or type(exc).__name__, exc)
        if session_.failed_ticks >= MAX_FAILED_TICKS:
            try:
                disconnect()
            except Exception:  # noqa: BLE001 - already reported
                pass
            # After disconnect(), whose "Disconnected" would otherwise hide the reason.
            status.report(scene, f"stopped after {MAX_FAILED_TICKS} failed updates: {exc}")
            return None
    return session_.interval


def _tick(session_: Session, scene) -> None:
    settings = scene.handsculpt
    start = time.perf_counter()
    session_.ticks.append(time.monotonic())
    grids_ = session_.feed.grids(time.monotonic(), drain=not session_.recording)
    if not grids_:
        session_.message = session_.feed.error() or _with_status(
            "Waiting for the first sample", session_.feed.status())
        _write_status(session_, settings)
        return
    anchor = settings.anchor
    hands = enabled_hands(settings)
    engaged = tuple(hand_props(settings, h).engaged for h in hands)
    key = (tuple((h, g.tobytes()) for h, g in grids_.items()), engaged, sculpt.generation,
           None if anchor is None else sculpt.center_key(
               anchor, [sculpt.library_hand(scene, h) for h in hands]))
    if key != session_.last_key:              # else the hands and the centres have not moved
        mapped = sculpt.apply_grids(scene, grids_)
        session_.last_key = None if sculpt.skipped else key
        elapsed = (time.perf_counter() - start) * 1000.0
        if session_.frame_ms:
            session_.frame_ms += FRAME_TIME_SMOOTHING * (elapsed - session_.frame_ms)
        else:
            session_.frame_ms = elapsed
        if any(engaged):
            session_.mapped = mapped
        session_.message = "Recording" if session_.recording else (
            "Live" if all(engaged) else "Released: the shape is frozen" if not any(engaged)
            else "Live: " + ", ".join(h for h, e in zip(hands, engaged) if e) + " engaged")
    session_.message = _with_status(session_.message, session_.feed.status())
    _write_status(session_, settings)


def _with_status(message: str, report: str | None) -> str:
    """The loop's message with the source's own report (the camera's figures) after it."""
    base = message.split(" · ", 1)[0]
    return base if not report else f"{base} · {report}"


def _write_status(session_: Session, settings) -> None:
    now = time.monotonic()
    if now < session_.status_due:
        return
    session_.status_due = now + STATUS_INTERVAL_S
    settings.status_rate_hz = session_.rate_hz()
    settings.status_frame_ms = session_.frame_ms
    if any(hand_props(settings, h).engaged for h in enabled_hands(settings)):
        settings.status_mapped = session_.mapped
    if session_.message and not sculpt.problems:
        settings.status_message = session_.message
    status.redraw()


def on_frame_change(scene, depsgraph=None) -> None:
    """Timeline-driven feeds (log replay: scene frame -> log time; armatures), unless a session
    drives the scene."""
    if getattr(scene, "handsculpt", None) is None or connected(scene):
        return                                # a connected feed: the timer follows it
    try:
        start = time.perf_counter()
        config = scene_hands.feed_config(scene, depsgraph)
        feed = feeds.feed_class(config, timeline=True)
        if feed is None or not feed.follows_timeline:
            return
        try:
            grids_ = scene_hands.current_grids(scene, config=config)
        except feeds.NothingToShow:
            return                            # no log chosen yet
        mapped = sculpt.apply_grids(scene, grids_)
        settings = scene.handsculpt
        now = time.monotonic()
        _frame_changes.append(now)
        settings.status_rate_hz = float(sum(1 for t in _frame_changes if t > now - 1.0))
        settings.status_frame_ms = (time.perf_counter() - start) * 1000.0
        if any(hand_props(settings, h).engaged for h in config.hands):
            settings.status_mapped = mapped
    except Exception as exc:  # a handler must never break playback or a render
        status.report(scene, str(exc) or type(exc).__name__, exc)


# --- recording (recording.py) ---------------------------------------------------------------

def start_recording(scene, path: str | None = None) -> str:
    """Records the connected source into a new HSLOG file; returns its path."""
    return recording.start(scene, _session, path)


def _stop_recorder(session_: Session) -> str | None:
    return recording.stop(session_)


def stop_recording() -> str:
    if _session is None or not _session.recording:
        raise ValueError("not recording")
    return recording.stop(_session)


# --- cleanup -------------------------------------------------------------------------------

def forget_data() -> None:
    """Drops everything that refers to the current file's data (after undo or a file load)."""
    sculpt.forget_data()
    status.forget()
    if _session is not None:
        _session.last_key = None


def stop_all() -> None:
    """Disconnects and forgets: what unregister and loading another file need."""
    try:
        disconnect()
    finally:
        scene_hands.forget()
        forget_data()


def register():
    events.subscribe(events.SETTINGS_CHANGED, settings_changed)


def unregister():
    events.unsubscribe(events.SETTINGS_CHANGED, settings_changed)
    stop_all()
