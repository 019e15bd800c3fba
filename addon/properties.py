"""The add-on's settings: one PropertyGroup on every scene (`scene.handsculpt`) and the add-on's
preferences (default ports, units).

Settings that shape the hand surface (border, ramp, refine, parameterisation), the method
(the paper's ray projection or its earlier method, with alpha) and the two hands' blend rule take
effect at the next Bind or Engage; the projection centre (d_c, mode), strength and the mapping
view act at once on every object bound to the scene's anchor.

Two hands: the scene-level settings are the scene's hand's (its Hand setting), as they were before
two hands; the other hand's own (enabled, d_c, mode, clutch, glove port, tracker station, log) are
in `left` / `right` (HandSculptHand). hand_settings.py says which is which.
"""

from __future__ import annotations

import time
import zlib

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)
from handsculpt.devices.ports import default_port, example_port, list_ports

from . import events

# --- the choices -----------------------------------------------------------------------------

SOURCES = (
    ("SIMULATED", "Simulated", "A simulated glove playing gesture presets (no hardware)", "HAND",
     0),
    ("GLOVE", "CyberGlove + Tracker", "A CyberGlove on a serial port, with an optional wrist "
     "tracker (FASTRAK or Flock of Birds)", "PLUGIN", 1),
    ("OSC", "OSC", "Hand joints over OSC (UDP) from a network hand tracker", "URL", 2),
    ("LOG", "Log Replay", "A recorded glove log, played by the timeline (scene frame to log "
     "time)", "TIME", 3),
    ("ARMATURE", "Armature", "The finger bone chains of a hand rig in the scene", "ARMATURE_DATA",
     4),
    ("CAMERA", "Camera", "A webcam or a video file, tracked by a separate process (MediaPipe "
     "hand landmarker) that sends the hand over OSC", "OUTLINER_OB_CAMERA", 5),
    ("LEAP", "Leap Motion", "A Leap Motion or Ultraleap controller, through its tracking "
     "service's WebSocket (protocol 6)", "VIEW_PAN", 6),
    ("VMC", "VMC", "The hands of a VMC-protocol sender (a VTuber or motion capture app), "
     "over OSC (UDP)", "OUTLINER_OB_ARMATURE", 7),
)

CAMERA_INPUTS = (
    ("DEVICE", "Camera", "A camera by its index (0: the first one)"),
    ("VIDEO", "Video File", "A video file, played as if it were a camera"),
)

GESTURES = (
    ("flat", "Flat", "An open, flat hand"),
    ("cup", "Cup", "A cupped hand"),
    ("grasp", "Grasp", "A hand closed around a ball"),
    ("pinch", "Pinch", "Thumb and index finger together"),
    ("point", "Point", "The index finger pointing"),
    ("fist", "Fist", "A closed fist"),
)

TRACKERS = (
    ("NONE", "None", "No wrist tracker: the hand stays at the anchor"),
    ("FASTRAK", "FASTRAK", "Polhemus FASTRAK on a serial port"),
    ("FLOCK", "Flock of Birds", "Ascension Flock of Birds on a serial port"),
)

RAMPS = (
    ("linear", "Linear", "The border weight falls linearly from 1 to 0"),
    ("smooth", "Smooth", "The border weight falls by smoothstep"),
    ("none", "None", "No fade: the border ring moves as fully as the hand"),
)

PARAMETERIZATIONS = (
    ("chord", "Chord Length", "Averaged chord lengths of the bind pose"),
    ("uniform", "Uniform", "Evenly spaced parameters"),
)

MODES = (
    ("central", "Central", "Rays from the projection centre P_c through each vertex"),
    ("parallel", "Parallel", "P_c at infinity: rays along the palm normal"),
)

METHODS = (
    ("ray", "Ray projection (paper)", "The paper's method: rays from the projection centre onto "
     "the B-spline hand surface, with a fading border"),
    ("earlier", "Earlier method (\u00a72)", "The authors' earlier method (paper \u00a72): a "
     "Bezier hand surface, parallel projection onto the base plane of the flat hand, the normal "
     "blended with alpha; no projection centre, no border fade"),
)

BLEND_RULES = (
    ("distance", "Distance", "Each vertex follows the hands by their border weight over the "
     "squared distance along each ray: near a palm it follows that palm, between two palms it "
     "is squeezed; a vertex one hand maps follows that hand alone"),
    ("border", "Border", "The hands' offsets averaged by their border weights where both map"),
    ("sum", "Sum", "The hands' offsets added (an object carried by both moves twice as far)"),
)

HANDEDNESS = (
    ("right", "Right", "A right hand"),
    ("left", "Left", "A left hand"),
)

UNITS = (
    ("SCENE", "Scene Units", "Hand millimetres converted through the scene's unit scale"),
    ("METERS", "1 Unit = 1 m", "One Blender unit is a metre"),
    ("CENTIMETERS", "1 Unit = 1 cm", "One Blender unit is a centimetre"),
    ("MILLIMETERS", "1 Unit = 1 mm", "One Blender unit is a millimetre"),
)
# Hand millimetres per metre-based unit choice (SCENE divides by the scene's scale_length).
_MM_TO_UNITS = {"METERS": 0.001, "CENTIMETERS": 0.1, "MILLIMETERS": 1.0}

CUSTOM_PORT = "CUSTOM"
# Seconds a port listing stays fresh: the enum's items are asked for on every redraw.
PORTS_TTL_S = 2.0


# --- serial ports ----------------------------------------------------------------------------

_ports_cache: dict = {"time": -1.0, "items": []}


def _port_items(self, context):
    """The enum items: "Custom" (the text field) and the serial ports on this machine.

    Each port's number is a hash of its device path, so a stored choice keeps naming the same port
    when others come and go. The list is cached because Blender keeps only references to the
    strings it is given, and asks again on every redraw.
    """
    now = time.monotonic()
    if now - _ports_cache["time"] > PORTS_TTL_S:
        items = [(CUSTOM_PORT, "Custom", "The port or URL typed below (socket://, rfc2217://)",
                  "GREASEPENCIL", 0)]
        try:
            # COMn on Windows, /dev/cu.* on macOS, /dev/tty* on Linux, in natural order.
            for device, description in list_ports():
                number = (zlib.crc32(device.encode()) & 0x7FFFFFFF) or 1
                items.append((device, device, description, "PLUGIN", number))
        except Exception:  # no pyserial or no port listing on this system: custom text only
            pass
        _ports_cache.update(time=now, items=items)
    return _ports_cache["items"]


def _port_choice(name: str, description: str):
    """A serial port chosen from the ports on this machine (or "Custom": the text field)."""
    return EnumProperty(name=name, description=description, items=_port_items)


def _baud(name: str, description: str):
    """A serial speed, 300 baud to 4 Mbaud; 115200 by default."""
    return IntProperty(name=name, description=description, min=300, max=4_000_000,
                       default=115200)


def resolve_port(choice: str, text: str) -> str:
    """The port to open: the listed one chosen, else the typed text."""
    if choice and choice != CUSTOM_PORT:
        return choice
    return text.strip()


# --- update callbacks: thin, they publish what changed (live.py subscribes) ----------------

def _on_center(self, context):
    events.publish(events.SETTINGS_CHANGED, context.scene, "center")


def _on_strength(self, context):
    events.publish(events.SETTINGS_CHANGED, context.scene, "strength")


def _on_mapping_view(self, context):
    events.publish(events.SETTINGS_CHANGED, context.scene, "mapping_view")


def _on_source(self, context):
    events.publish(events.SETTINGS_CHANGED, context.scene, "source")


def _on_hands(self, context):
    events.publish(events.SETTINGS_CHANGED, context.scene, "hands")


def _on_enabled(self, context):
    """Both hands' flags say the same (two hands on or off), so switching the Hand setting with
    two hands on keeps both on; then the live loop hears of it."""
    settings = self.id_data.handsculpt
    for group in (settings.left, settings.right):
        if group.enabled != self.enabled:
            group.enabled = self.enabled        # its own update finds them equal and stops
    _on_hands(self, context)


def _on_pose(self, context):
    events.publish(events.SETTINGS_CHANGED, context.scene, "pose")


def _on_preview(self, context):
    events.publish(events.SETTINGS_CHANGED, context.scene, "preview")


def _poll_armature(self, obj):
    return obj.type == 'ARMATURE'


# --- one hand's settings --------------------------------------------------------------------

class HandSculptHand(bpy.types.PropertyGroup):
    """The settings of one hand (`scene.handsculpt.left`, `.right`) when it is not the scene's hand.

    The scene's hand (the Hand setting) keeps today's scene-level settings (d_c, mode, clutch,
    glove port, log), so one-hand scenes and older files work unchanged; these settings are the
    other hand's, used once it is enabled (two hands). See hand_settings.hand_props.
    """

    enabled: BoolProperty(name="Enabled", description="Use both hands: this one as well as "
                          "the scene's hand, which is always on (the two groups' flags are kept "
                          "equal)", default=False, update=_on_enabled)
    center_distance_mm: FloatProperty(name="d_c", description="Distance of this hand's "
                                      "projection centre from its palm along the palm normal, in "
                                      "millimetres", soft_min=-1000.0, soft_max=1000.0,
                                      default=250.0, update=_on_center)
    mode: EnumProperty(name="Mode", description="Central or parallel projection for this hand",
                       items=MODES, default="central", update=_on_center)
    engaged: BoolProperty(name="Engaged", description="Bound objects follow this hand (its "
                          "clutch); released, this hand holds still", default=False)
    # Its channel where the source has one per hand (two CyberGloves, one tracker).
    glove_port: _port_choice("Glove Port", "This hand's glove serial port")
    glove_port_text: StringProperty(name="Glove URL", description="Serial port or pyserial URL "
                                    "of this hand's glove", default="")
    glove_baud: _baud("Baud Rate", "This hand's glove serial speed")
    tracker_station: IntProperty(name="Station", description="The tracker station (receiver) "
                                 "on this hand's wrist", min=1, max=4, default=2)
    log_path: StringProperty(name="Log", description="A one-hand log of this hand, replayed "
                             "beside the scene's log (empty: the scene's log, if it holds both "
                             "hands)", subtype='FILE_PATH', default="", update=_on_pose)


# --- scene settings --------------------------------------------------------------------------

class HandSculptSettings(bpy.types.PropertyGroup):
    """HandSculpt's settings for one scene."""

    source: EnumProperty(name="Source", description="Where the hand comes from", items=SOURCES,
                         default="SIMULATED", update=_on_source)

    # Simulated glove
    gesture: EnumProperty(name="Gesture", description="The gesture the blend slider moves to",
                          items=GESTURES, default="grasp", update=_on_pose)
    blend: FloatProperty(name="Blend", description="From a flat hand (0) to the gesture (1)",
                         min=0.0, max=1.0, default=0.0, subtype='FACTOR', update=_on_pose)
    animate: BoolProperty(name="Play", description="Loop flat, gesture, flat (one second each) "
                          "instead of holding the blend", default=False, update=_on_pose)

    # Hand model
    handedness: EnumProperty(name="Hand", description="Which hand the glove or rig is on (the "
                             "scene's hand; with two hands, the one these settings are for)",
                             items=HANDEDNESS, default="right", update=_on_hands)
    hand_size: FloatProperty(name="Hand Size", description="Scale of the average adult hand's "
                             "bone lengths", min=0.5, max=2.0, default=1.0)
    calibration_path: StringProperty(name="Calibration", description="A glove calibration "
                                     "(JSON); empty for the default calibration",
                                     subtype='FILE_PATH', default="")

    # CyberGlove + tracker
    glove_port: _port_choice("Glove Port", "The glove's serial port")
    glove_port_text: StringProperty(name="Glove URL", description="Serial port or pyserial URL "
                                    f"({example_port(0)}, socket://host:port, rfc2217://host:port)",
                                    default="")
    glove_baud: _baud("Baud Rate", "The glove's serial speed")
    tracker: EnumProperty(name="Tracker", description="The wrist tracker", items=TRACKERS,
                          default="NONE")
    tracker_port: _port_choice("Tracker Port", "The tracker's serial port")
    tracker_port_text: StringProperty(name="Tracker URL", description="Serial port or pyserial "
                                      "URL of the tracker", default="")
    tracker_baud: _baud("Tracker Baud Rate", "The tracker's serial speed")
    tracker_station: IntProperty(name="Station", description="With two gloves: the tracker "
                                 "station (receiver) on the scene's hand's wrist", min=1, max=4,
                                 default=1)

    # OSC
    osc_host: StringProperty(name="Host", description="Address to listen on",
                             default="127.0.0.1")
    osc_port: IntProperty(name="OSC Port", description="UDP port to listen on", min=0,
                          max=65535, default=9400)

    # Leap Motion / Ultraleap (the tracking service's WebSocket)
    leap_host: StringProperty(name="Service Host", description="The machine running the Leap "
                              "tracking service (or its WebSocket bridge)", default="127.0.0.1")
    leap_port: IntProperty(name="Service Port", description="The service's WebSocket port",
                           min=1, max=65535, default=6437)

    # VMC (a performer app sending OSC)
    vmc_host: StringProperty(name="Listen Address", description="Address to listen on for "
                             "the VMC sender (0.0.0.0: every network)", default="127.0.0.1")
    vmc_port: IntProperty(name="VMC Port", description="UDP port the VMC sender sends to",
                          min=0, max=65535, default=39539)

    # Camera (a tracker process started by Connect)
    camera_input: EnumProperty(name="Input", description="Where the tracker reads frames",
                               items=CAMERA_INPUTS, default="DEVICE")
    camera_device: IntProperty(name="Camera Index", description="Which camera (0: the first)",
                               min=0, max=63, default=0)
    camera_video: StringProperty(name="Video", description="A video file the tracker plays "
                                 "instead of a camera", subtype='FILE_PATH', default="")
    camera_mirror: BoolProperty(name="Mirrored Frames", description="The frames are mirror "
                                "images (a camera set to flip its picture, a selfie view): "
                                "left and right hands are told apart accordingly",
                                default=False)

    # Log replay and recording
    log_path: StringProperty(name="Log", description="The glove log the timeline replays",
                             subtype='FILE_PATH', default="")
    log_offset_s: FloatProperty(name="Log Offset", description="Seconds into the log at the "
                                "scene's start frame", default=0.0, unit='TIME_ABSOLUTE',
                                update=_on_pose)
    record_directory: StringProperty(name="Record To", description="Folder for new glove logs "
                                     "(empty: the preferences' folder, else next to the "
                                     ".blend file)", subtype='DIR_PATH', default="")

    # Armature
    armature: PointerProperty(name="Armature", description="A hand rig whose finger bone chains "
                              "give the hand grid", type=bpy.types.Object, poll=_poll_armature)

    # The hand in the scene
    anchor: PointerProperty(name="Anchor", description="The Empty that places tracker space in "
                            "the scene", type=bpy.types.Object)
    preview: BoolProperty(name="Preview", description="Show the hand surface under the anchor",
                          default=True, update=_on_preview)
    preview_triangles: BoolProperty(name="Hand Mesh", description="Show the triangulated hand "
                                    "model in the preview", default=False)

    # Binding
    method: EnumProperty(name="Method", description="How meshes are bound to the hand (at the "
                         "next Bind or Engage)", items=METHODS, default="ray")
    blend_rule: EnumProperty(name="Two Hands", description="How two hands' deformations blend "
                             "on a mesh bound to both (at the next Bind or Engage)",
                             items=BLEND_RULES, default="distance")
    alpha: FloatProperty(name="Alpha", description="Earlier method: blend of the current surface "
                         "normal (0) and the base plane's normal N0 (1)", min=0.0, max=1.0,
                         default=0.5)
    border_mm: FloatProperty(name="Border", description="Width of the fading border ring around "
                             "the hand, in millimetres", min=0.0, soft_max=60.0, default=20.0)
    ramp: EnumProperty(name="Ramp", description="How the border ring fades out", items=RAMPS,
                       default="linear")
    refine: BoolProperty(name="Exact Hit", description="Newton steps put the surface point "
                         "exactly on each ray, so the bind pose moves nothing", default=True)
    parameterization: EnumProperty(name="Parameters", description="Knot parameters of the hand "
                                   "surface", items=PARAMETERIZATIONS, default="chord")
    center_distance_mm: FloatProperty(name="d_c", description="Distance of the projection centre "
                                      "from the palm along its normal, in millimetres (negative: "
                                      "behind the hand, which enlarges the region)",
                                      soft_min=-1000.0, soft_max=1000.0, default=250.0,
                                      update=_on_center)
    mode: EnumProperty(name="Mode", description="Central or parallel projection", items=MODES,
                       default="central", update=_on_center)
    strength: FloatProperty(name="Strength", description="Scales the deformation of every bound "
                            "object", soft_min=0.0, soft_max=1.0, default=1.0, update=_on_strength)
    mapping_view: BoolProperty(name="Mapping View", description="Colour bound meshes by their "
                               "(u, v) on the hand: border white, unmapped grey",
                               default=False, update=_on_mapping_view)
    defaults_applied: BoolProperty(name="Defaults Applied", description="The preferences' "
                                   "default ports have been copied in", default=False,
                                   options={'HIDDEN'})
    engaged: BoolProperty(name="Engaged", description="Bound objects follow the hand (the "
                          "clutch); released, their shape is frozen", default=False)

    # The hands: the scene's hand (Hand) uses the settings above; the other one these.
    left: PointerProperty(type=HandSculptHand)
    right: PointerProperty(type=HandSculptHand)

    # Status, written by the live loop
    status_rate_hz: FloatProperty(name="Rate", description="Samples per second from the source",
                                  default=0.0)
    status_frame_ms: FloatProperty(name="Frame Time", description="Milliseconds from sample to "
                                   "written offsets", default=0.0)
    status_mapped: IntProperty(name="Mapped", description="Vertices mapped onto the hand, over "
                               "every bound object", default=0)
    status_fallback: IntProperty(name="Fallback", description="Mapped vertices whose exact hit "
                                 "on the hand surface failed (a grazing ray, or the surface's "
                                 "edge): they follow the nearest hit, with a rest correction",
                                 default=0)
    status_unmapped: IntProperty(name="Unmapped", description="Vertices whose ray meets no part "
                                 "of the hand: they stay where they are", default=0)
    status_message: StringProperty(name="Status", description="The last message of the live loop",
                                   default="")


# --- preferences -----------------------------------------------------------------------------

class HandSculptPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    glove_port: StringProperty(name="Glove Port", description="Port or URL new scenes use for "
                               f"the glove, e.g. {example_port(0)}",
                               default=default_port(0))
    tracker_port: StringProperty(name="Tracker Port", description="Port or URL new scenes use "
                                 f"for the tracker, e.g. {example_port(1)}",
                                 default=default_port(1))
    baud_rate: _baud("Baud Rate", "Serial speed new scenes use")
    osc_port: IntProperty(name="OSC Port", description="UDP port new scenes listen on", min=0,
                          max=65535, default=9400)
    units: EnumProperty(name="Units", description="How hand millimetres map to scene units when "
                        "an anchor is made", items=UNITS, default="SCENE")
    record_directory: StringProperty(name="Logs Folder", description="Where new glove logs go "
                                     "when the scene names no folder", subtype='DIR_PATH',
                                     default="")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        col = layout.column()
        col.prop(self, "glove_port")
        col.prop(self, "tracker_port")
        col.prop(self, "baud_rate")
        col.prop(self, "osc_port")
        col.separator()
        col.prop(self, "units")
        col.prop(self, "record_directory")


def preferences(context=None):
    """The add-on's preferences, or None when it runs without being enabled as an add-on
    (registered by hand from the source tree)."""
    context = context or bpy.context
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon is not None else None


def mm_to_scene_units(scene, prefs=None) -> float:
    """Scene units per hand millimetre, from the preferences' units choice."""
    choice = prefs.units if prefs is not None else "SCENE"
    if choice in _MM_TO_UNITS:
        return _MM_TO_UNITS[choice]
    scale_length = scene.unit_settings.scale_length or 1.0
    return 0.001 / scale_length


def apply_defaults(settings, prefs) -> None:
    """Copies the preferences' default ports into a scene's settings, once per scene."""
    if prefs is None or settings.defaults_applied:
        return
    settings.defaults_applied = True
    if not settings.glove_port_text:
        settings.glove_port_text = prefs.glove_port
    if not settings.tracker_port_text:
        settings.tracker_port_text = prefs.tracker_port
    settings.glove_baud = settings.tracker_baud = prefs.baud_rate
    settings.osc_port = prefs.osc_port


classes = (HandSculptHand, HandSculptSettings, HandSculptPreferences)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.handsculpt = PointerProperty(type=HandSculptSettings)


def unregister():
    del bpy.types.Scene.handsculpt
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
