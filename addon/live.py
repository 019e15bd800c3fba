"""The live loop and the timeline drivers: hand grids in, offsets out, on the main thread only.

One session at a time: a connected source (its device threads belong to the library), the scene
it drives, and a `bpy.app.timers` callback at the source's rate. Each tick drains the source,
takes the newest sample, computes the hand grid and calls `deform_object` for every object bound
to the scene's anchor (the fit and deform run in C++ with the GIL released); no thread ever
touches bpy data. Log replay and armatures also follow the timeline (`on_frame_change`), so
scrubbing and rendering work without a session.

Nothing here holds on to bpy objects between calls: scenes and objects are looked up by name each
tick, so undo, deleting an object or loading a file never leaves a dangling reference.
"""

from __future__ import annotations

import collections
import datetime
import os
import time
import traceback

import bpy
import numpy as np

from handsculpt import blender as hsb
from handsculpt.hand import HandModel

from . import sources
from .properties import LIVE_SOURCES, SOURCES, mm_to_scene_units, preferences, resolve_port

# Seconds between status line updates: the status is for people, and every property write
# is a scene update.
STATUS_INTERVAL_S = 0.25
# Weight of the newest frame in the frame time shown (an exponential average).
FRAME_TIME_SMOOTHING = 0.2
# Consecutive failing ticks after which the loop disconnects (one bad sample is reported and
# skipped; a source that fails every time is stopped rather than spamming the console).
MAX_FAILED_TICKS = 50


class Session:
    """A connected source driving one scene."""

    def __init__(self, scene_name: str, kind: str, hand: sources.LiveHand | None,
                 rate_hz: float):
        self.scene_name = scene_name
        self.kind = kind
        self.hand = hand                      # None for the armature (read on the main thread)
        self.interval = 1.0 / rate_hz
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

    def rate_hz(self) -> float:
        if self.hand is not None:
            return self.hand.stats().rate_hz
        now = time.monotonic()
        return float(sum(1 for t in self.ticks if t > now - 1.0))


_session: Session | None = None
# Objects whose mesh no longer fits its binding: name -> message (the panel offers re-bind).
problems: dict[str, str] = {}
# Loaded logs: absolute path -> (modification time, Replay).
_replays: dict[str, tuple[float, object]] = {}
# When the timeline last applied a frame (the status line's rate for replay).
_frame_changes: collections.deque = collections.deque(maxlen=240)
# Names of the objects the last applied frame found bound.
_last_bound: frozenset = frozenset()
# Messages already printed with a traceback, so a failing tick does not flood the console.
_printed: set[str] = set()


def session() -> Session | None:
    return _session


def connected(scene=None) -> bool:
    return _session is not None and (scene is None or _session.scene_name == scene.name)


def source_label(kind: str) -> str:
    """The name the panel shows for a source kind ("SIMULATED" -> "Simulated")."""
    return next((item[1] for item in SOURCES if item[0] == kind), kind)


# --- settings to library objects -------------------------------------------------------------

def bind_settings(settings) -> "hsb.BindSettings":
    return hsb.BindSettings(
        border_mm=settings.border_mm, ramp=settings.ramp, refine=settings.refine,
        parameterization=settings.parameterization, mode=settings.mode,
        center_distance_mm=settings.center_distance_mm, strength=settings.strength,
        method=settings.method, alpha=settings.alpha)


def hand_model(settings) -> HandModel:
    return HandModel(handedness=settings.handedness, size=settings.hand_size)


def palm_sign(scene) -> float:
    settings = scene.handsculpt
    if settings.source == "LOG":
        replay = load_replay(settings.log_path, required=False)
        if replay is not None:
            return replay.hand()[0].palm_sign
    return hand_model(settings).palm_sign


def ensure_anchor(scene):
    """The scene's anchor (the settings' pointer, else the default one, created if missing)."""
    settings = scene.handsculpt
    anchor = settings.anchor
    if anchor is None or anchor.name not in scene.objects:
        prefs = preferences()
        scale = None if prefs is None or prefs.units == "SCENE" else mm_to_scene_units(scene, prefs)
        anchor = hsb.ensure_anchor(scene, scale=scale)
        settings.anchor = anchor
    return anchor


def source_config(settings) -> sources.SourceConfig:
    return sources.SourceConfig(
        kind=settings.source, handedness=settings.handedness, hand_size=settings.hand_size,
        calibration_path=bpy.path.abspath(settings.calibration_path),
        gesture=settings.gesture, blend=settings.blend, animate=settings.animate,
        glove_url=resolve_port(settings.glove_port, settings.glove_port_text),
        glove_baud=settings.glove_baud, tracker=settings.tracker,
        tracker_url=resolve_port(settings.tracker_port, settings.tracker_port_text),
        tracker_baud=settings.tracker_baud, osc_host=settings.osc_host,
        osc_port=settings.osc_port,
        camera=sources.camera.CameraConfig(
            device=settings.camera_device, mirror=settings.camera_mirror,
            hand=settings.handedness,
            video=bpy.path.abspath(settings.camera_video)
            if settings.camera_input == "VIDEO" else ""))


# --- the hand now --------------------------------------------------------------------------

def load_replay(path: str, required: bool = True):
    """The Replay of a log file, cached until the file changes. Raises (ValueError, OSError)
    when required, else returns None for a missing or unreadable log."""
    from handsculpt.logs import Replay

    full = bpy.path.abspath(path) if path else ""
    try:
        if not full:
            raise ValueError("no glove log chosen (Load Log)")
        mtime = os.path.getmtime(full)
        cached = _replays.get(full)
        if cached is not None and cached[0] == mtime:
            return cached[1]
        replay = Replay(full)
        if replay.log.kind == "tracker":
            raise ValueError(f"{os.path.basename(full)} is a tracker log: it holds wrist poses "
                             "and no hand to replay (import a glove, angles or joints log)")
    except (OSError, ValueError):
        if required:
            raise
        return None
    _replays.clear()                          # one log at a time is all the timeline plays
    _replays[full] = (mtime, replay)
    return replay


def _armature_grid(scene, depsgraph=None):
    settings = scene.handsculpt
    arm = settings.armature
    if arm is None or arm.type != "ARMATURE":
        raise ValueError("Armature source: choose the hand rig's armature object")
    return hsb.armature_grid(arm, ensure_anchor(scene), depsgraph=depsgraph)


def log_offset(scene, replay) -> float:
    """The log time at scene frame 0, so that the scene's start frame plays the log's first
    sample plus the settings' offset."""
    fps = scene.render.fps / scene.render.fps_base
    return replay.start + scene.handsculpt.log_offset_s - scene.frame_start / fps


def current_grid(scene, frame: float | None = None, depsgraph=None) -> np.ndarray:
    """The (5, 5, 3) mm hand grid of the scene's source now. Raises ValueError with a message
    for the user where there is none yet (a device not connected or silent)."""
    settings = scene.handsculpt
    kind = settings.source
    if kind == "SIMULATED":
        calibration = None
        if settings.calibration_path:
            from handsculpt.hand import Calibration

            calibration = Calibration.load(bpy.path.abspath(settings.calibration_path))
        return sources.simulated_grid(settings.gesture, settings.blend, hand_model(settings),
                                      calibration)
    if kind == "LOG":
        replay = load_replay(settings.log_path)
        frame = scene.frame_current + scene.frame_subframe if frame is None else frame
        return hsb.log_grid_at_frame(replay, scene, frame, offset=log_offset(scene, replay))
    if kind == "ARMATURE":
        return _armature_grid(scene, depsgraph)
    if _session is not None and _session.scene_name == scene.name and _session.hand is not None:
        frame_ = _session.hand.poll(drain=False)
        if frame_ is not None:
            return frame_.grid
        raise ValueError(f"{_session.hand.glove.name}: no hand data received yet")
    raise ValueError(f"{source_label(kind)}: connect it first")


# --- bound objects -------------------------------------------------------------------------

def bound_anchor_name(obj) -> str | None:
    """The name of the anchor obj's mesh is bound to, or None."""
    if obj.type != "MESH":
        return None
    prop = obj.data.get(hsb.PROP_KEY)
    return None if prop is None else prop.get("anchor")


def bound_objects(scene, anchor=None):
    """Mesh objects of the scene bound to `anchor` (default: the scene's)."""
    anchor = anchor or scene.handsculpt.anchor
    if anchor is None:
        return []
    return [obj for obj in scene.objects if bound_anchor_name(obj) == anchor.name]


def binding_counts(obj) -> tuple[int, int, int]:
    """(mapped, fallback, unmapped) vertices of obj's stored binding (zeros if unbound); the
    fallback ones are mapped, by the nearest hit instead of the exact one."""
    prop = obj.data.get(hsb.PROP_KEY) if obj.type == "MESH" else None
    if prop is None:
        return 0, 0, 0
    mapped = int(prop.get("mapped_count", 0))
    return mapped, int(prop.get("fallback_count", 0)), int(prop.get("vertex_count", 0)) - mapped


def mapped_count(obj) -> int:
    return binding_counts(obj)[0]


def _update_mapped(scene) -> None:
    counts = [binding_counts(o) for o in bound_objects(scene)]
    settings = scene.handsculpt
    settings.status_mapped = sum(c[0] for c in counts)
    settings.status_fallback = sum(c[1] for c in counts)
    settings.status_unmapped = sum(c[2] for c in counts)


def _bind_all(scene, objects, grid, *, commit: bool) -> int:
    settings = scene.handsculpt
    anchor = ensure_anchor(scene)
    config = bind_settings(settings)
    sign = palm_sign(scene)
    hsb.place_center(anchor, grid, config, palm_sign=sign)
    mapped = 0
    for obj in objects:
        # Engage binds from the shape shown now (kept beside the mesh data, not in it).
        binding = hsb.bind_object(obj, anchor, grid, config, palm_sign=sign,
                                  from_shown_shape=commit)
        mapped += int(np.count_nonzero(binding.mapped))
        problems.pop(obj.name, None)
        hsb.write_mapping_view(obj, settings.mapping_view)
    return mapped


def bind(scene, objects, grid=None) -> tuple[int, int]:
    """Binds `objects` (from their rest shape) at the hand grid, default the source's grid now,
    and engages the clutch. With the clutch released, the other objects on the anchor are engaged
    at this pose too (as Engage does), so that nothing jumps. Returns (objects bound, vertices
    mapped over them)."""
    settings = scene.handsculpt
    grid = current_grid(scene) if grid is None else grid
    mapped = _bind_all(scene, objects, grid, commit=False)
    if not settings.engaged:
        names = {obj.name for obj in objects}
        others = [obj for obj in bound_objects(scene) if obj.name not in names]
        _bind_all(scene, others, grid, commit=True)
        settings.engaged = True
    _update_mapped(scene)
    invalidate()
    return len(objects), mapped


def unbind(scene, objects) -> int:
    for obj in objects:
        hsb.unbind_object(obj)
        problems.pop(obj.name, None)
    _update_mapped(scene)
    return len(objects)


def engage(scene) -> int:
    """The clutch: every object on the anchor keeps the shape it shows now (as the modifier's
    frozen displacement; the mesh data stays untouched) and is bound again at the hand pose now,
    then follows the hand."""
    objects = bound_objects(scene)
    if not objects:
        raise ValueError("nothing is bound to this scene's hand (Bind first)")
    _bind_all(scene, objects, current_grid(scene), commit=True)
    scene.handsculpt.engaged = True
    _update_mapped(scene)
    invalidate()
    return len(objects)


def release(scene) -> None:
    """The clutch released: the offsets stay as they are, so the shape is frozen."""
    scene.handsculpt.engaged = False
    invalidate()


# --- applying a hand grid ------------------------------------------------------------------

def invalidate() -> None:
    """Makes the next tick apply its frame even if the hand has not moved."""
    if _session is not None:
        _session.last_key = None


def _center_key(anchor):
    center = hsb.find_center(anchor)
    return None if center is None else tuple(np.round(hsb.world_matrix(center)[:3, 3], 9))


# Set by apply_grid when it left a bound object out (in edit mode): the live loop then applies
# the next frame even if the hand has not moved, so the object catches up on leaving edit mode.
_skipped = False


def apply_grid(scene, grid) -> int:
    """Shows the hand grid (preview) and, while engaged, deforms every object bound to the
    scene's anchor. Returns the vertices mapped over the objects deformed."""
    global _skipped
    _skipped = False
    settings = scene.handsculpt
    anchor = settings.anchor
    if anchor is None or anchor.name not in scene.objects:
        return 0
    if settings.preview:
        hsb.update_preview(anchor, grid, bind_settings(settings),
                           triangles=settings.preview_triangles)
    objects = bound_objects(scene, anchor)
    _forget_missing(objects)
    mapped = 0
    if settings.engaged:
        for obj in objects:
            if obj.mode == "EDIT" or obj.data.is_editmode:
                _skipped = True               # edit mode owns the mesh; resume on leaving it
                continue
            if obj.name in problems:
                continue                      # waiting for a re-bind
            try:
                hsb.deform_object(obj, anchor, grid)
            except hsb.BindingMismatch as exc:      # the message names the object
                problems[obj.name] = str(exc)
                _report(scene, str(exc))
                continue
            mapped += mapped_count(obj)
    return mapped


def _forget_missing(objects) -> None:
    """Drops cached data of objects that left the scene since the last call (deleted, unbound,
    renamed), so that nothing of theirs is kept."""
    global _last_bound
    names = frozenset(obj.name for obj in objects)
    if names == _last_bound:
        return
    if _last_bound - names:
        hsb.clear_cache()
        for name in [n for n in problems if n not in names]:
            del problems[name]
    _last_bound = names


def settings_changed(scene, what: str) -> None:
    """Property update callbacks: apply what changed to the bound objects at once."""
    if scene is None:
        return
    settings = scene.handsculpt
    try:
        if what == "source" and connected(scene) and _session.kind != settings.source:
            disconnect()                      # the panel now offers the new source's controls
        if what in ("pose", "source"):
            if connected(scene):
                if _session.kind == "SIMULATED" and settings.source == "SIMULATED":
                    _session.hand.glove.set_pose(settings.gesture, settings.blend,
                                                 settings.animate)
                return                        # the timer applies it
            if settings.engaged and settings.source in ("SIMULATED", "LOG"):
                try:
                    grid = current_grid(scene)
                except ValueError:
                    return                    # no log chosen yet
                apply_grid(scene, grid)       # no loop running: the slider sculpts directly
            return
        anchor = settings.anchor
        if anchor is None:
            return
        objects = bound_objects(scene, anchor)
        if what == "center":
            try:
                grid = current_grid(scene)
            except ValueError:
                return                        # no hand yet: placed at the next bind
            hsb.place_center(anchor, grid, bind_settings(settings), palm_sign=palm_sign(scene))
            invalidate()
            if not connected(scene) and settings.engaged:
                apply_grid(scene, grid)       # no loop running: show the new region now
        elif what == "strength":
            for obj in objects:
                hsb.set_strength(obj, settings.strength)
        elif what == "mapping_view":
            for obj in objects:
                hsb.write_mapping_view(obj, settings.mapping_view)
        elif what == "preview":
            preview = hsb.find_preview(anchor)
            if preview is not None:
                preview.hide_viewport = not settings.preview
            invalidate()
    except Exception as exc:  # an update callback must never raise into the UI
        _report(scene, f"{what}: {exc}", exc)


# --- the session ---------------------------------------------------------------------------

def connect(scene) -> Session:
    """Starts the scene's source and the timer. Raises ValueError for settings that cannot work."""
    global _session
    settings = scene.handsculpt
    if settings.source not in LIVE_SOURCES:
        raise ValueError("Log replay follows the timeline: load a log and play or scrub")
    disconnect()
    ensure_anchor(scene)                      # where the live hand is shown
    if settings.source == "ARMATURE":
        _armature_grid(scene)                 # checks the armature now
        _session = Session(scene.name, "ARMATURE", None, sources.DEFAULT_RATE_HZ)
    else:
        hand = sources.open_source(source_config(settings))
        _session = Session(scene.name, settings.source, hand, hand.rate_hz)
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
    if session_.hand is not None:
        session_.hand.stop()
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
        _report(scene, str(exc) or type(exc).__name__, exc)
        if session_.failed_ticks >= MAX_FAILED_TICKS:
            try:
                disconnect()
            except Exception:  # noqa: BLE001 - already reported
                pass
            # After disconnect(), whose "Disconnected" would otherwise hide the reason.
            _report(scene, f"stopped after {MAX_FAILED_TICKS} failed updates: {exc}")
            return None
    return session_.interval


def _tick(session_: Session, scene) -> None:
    settings = scene.handsculpt
    start = time.perf_counter()
    session_.ticks.append(time.monotonic())
    if session_.hand is None:
        grid = _armature_grid(scene)
    else:
        frame = session_.hand.poll(drain=not session_.recording)
        if frame is None:
            session_.message = session_.hand.error() or _with_status(
                "Waiting for the first sample", session_.hand.status())
            _write_status(session_, settings)
            return
        grid = frame.grid
    anchor = settings.anchor
    key = (grid.tobytes(), settings.engaged, None if anchor is None else _center_key(anchor))
    if key != session_.last_key:              # else the hand and the centre have not moved
        mapped = apply_grid(scene, grid)
        session_.last_key = None if _skipped else key
        elapsed = (time.perf_counter() - start) * 1000.0
        if session_.frame_ms:
            session_.frame_ms += FRAME_TIME_SMOOTHING * (elapsed - session_.frame_ms)
        else:
            session_.frame_ms = elapsed
        if settings.engaged:
            session_.mapped = mapped
        session_.message = "Recording" if session_.recording else (
            "Live" if settings.engaged else "Released: the shape is frozen")
    if session_.hand is not None:
        session_.message = _with_status(session_.message, session_.hand.status())
    _write_status(session_, settings)


def _with_status(message: str, status: str | None) -> str:
    """The loop's message with the source's own report (the camera's figures) after it."""
    base = message.split(" · ", 1)[0]
    return base if not status else f"{base} · {status}"


def _write_status(session_: Session, settings) -> None:
    now = time.monotonic()
    if now < session_.status_due:
        return
    session_.status_due = now + STATUS_INTERVAL_S
    settings.status_rate_hz = session_.rate_hz()
    settings.status_frame_ms = session_.frame_ms
    if settings.engaged:
        settings.status_mapped = session_.mapped
    if session_.message and not problems:
        settings.status_message = session_.message
    _redraw()


def on_frame_change(scene, depsgraph=None) -> None:
    """Timeline-driven sources: log replay (scene frame -> log time) and armatures."""
    settings = getattr(scene, "handsculpt", None)
    if settings is None or settings.source not in ("LOG", "ARMATURE"):
        return
    if settings.source == "ARMATURE" and connected(scene):
        return                                # the timer already follows the rig
    if settings.source == "LOG" and not settings.log_path:
        return
    try:
        start = time.perf_counter()
        grid = current_grid(scene, depsgraph=depsgraph)
        mapped = apply_grid(scene, grid)
        now = time.monotonic()
        _frame_changes.append(now)
        settings.status_rate_hz = float(sum(1 for t in _frame_changes if t > now - 1.0))
        settings.status_frame_ms = (time.perf_counter() - start) * 1000.0
        if settings.engaged:
            settings.status_mapped = mapped
    except Exception as exc:  # a handler must never break playback or a render
        _report(scene, str(exc) or type(exc).__name__, exc)


# --- recording -----------------------------------------------------------------------------

def record_path(scene) -> str:
    settings = scene.handsculpt
    prefs = preferences()
    folder = settings.record_directory or (prefs.record_directory if prefs else "")
    if folder:
        folder = bpy.path.abspath(folder)
    elif bpy.data.filepath:
        folder = os.path.dirname(bpy.data.filepath)
    else:
        folder = bpy.app.tempdir or os.getcwd()
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return os.path.join(folder, f"handsculpt-{stamp}.hslog")


def start_recording(scene, path: str | None = None) -> str:
    """Records the connected glove (and tracker) into a new HSLOG file; returns its path."""
    from handsculpt.devices.base import JointsSample
    from handsculpt.logs import LogWriter, Recorder

    session_ = _session
    if session_ is None or session_.hand is None:
        raise ValueError("connect a glove, OSC, camera or simulated source to record")
    if session_.recording:
        raise ValueError(f"already recording to {session_.record_path}")
    path = path or record_path(scene)
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    rig = session_.hand.rig
    tracker = rig.tracker
    units = getattr(tracker, "units", "cm") if tracker is not None else "cm"
    options = dict(device=rig.glove.name, units=units, rate_hz=session_.hand.rate_hz,
                   hand_model=rig.model.to_dict())
    latest = rig.glove.latest()
    if isinstance(latest, JointsSample) or session_.kind in ("OSC", "CAMERA"):
        if latest is None:
            raise ValueError("no hand received yet: start the sender (or show the camera "
                             "your hand), then record")
        writer = LogWriter(path, kind="joints", layout=latest.layout, **options)
        tracker = getattr(rig.glove, "wrist", None)
    else:
        sensors = len(latest.raw) if latest is not None else sources.SIMULATED_SENSORS
        calibration = rig.calibration.to_dict() if rig.calibration is not None and \
            rig.calibration.sensors == sensors else None
        writer = LogWriter(path, kind="glove", sensors=sensors, calibration=calibration, **options)
    recorder = Recorder(writer, rig.glove, tracker)
    rig.glove.drain()                         # start the log now, not at the buffer's oldest
    session_.writer, session_.recorder, session_.record_path = writer, recorder.start(), path
    return path


def _stop_recorder(session_: Session) -> str | None:
    recorder, writer, path = session_.recorder, session_.writer, session_.record_path
    session_.recorder = session_.writer = session_.record_path = None
    if recorder is None:
        return None
    try:
        recorder.stop()
    finally:
        writer.close()
    return path


def stop_recording() -> str:
    if _session is None or not _session.recording:
        raise ValueError("not recording")
    return _stop_recorder(_session)


# --- reporting and cleanup -----------------------------------------------------------------

def _report(scene, message: str, exc: BaseException | None = None) -> None:
    """A message for the status line and the console (with the traceback, once per message)."""
    try:
        scene.handsculpt.status_message = message[:200]
    except Exception:  # noqa: BLE001 - the scene may be read-only during a render
        pass
    if message not in _printed:
        _printed.add(message)
        print(f"HandSculpt: {message}")
        if exc is not None and not isinstance(exc, (ValueError, OSError)):
            traceback.print_exception(exc)


def _redraw() -> None:
    wm = getattr(bpy.context, "window_manager", None)
    if wm is None:
        return
    for window in wm.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def forget_data() -> None:
    """Drops everything that refers to the current file's data (after undo or a file load)."""
    global _last_bound
    _last_bound = frozenset()
    problems.clear()
    _printed.clear()
    hsb.clear_cache()
    invalidate()


def stop_all() -> None:
    """Disconnects and forgets: what unregister and loading another file need."""
    try:
        disconnect()
    finally:
        _replays.clear()
        forget_data()


def register():
    pass


def unregister():
    stop_all()
