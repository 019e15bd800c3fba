"""The add-on's operators: one per action, each reading the scene's settings and calling sculpt.py
(the bound objects), feeds/scene_hands.py (logs) or live.py (the session), which call the handsculpt
package. Failures are reported with self.report, never raised."""

from __future__ import annotations

import os

import bpy
import handsculpt.blender as hsb
from bpy.props import BoolProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from . import feeds, live, sculpt
from .feeds import scene_hands
from .hand_settings import HANDS, enabled_hands, hand_props, other_hand
from .properties import apply_defaults, preferences

# What an operator reports when the library or a device refuses: the errors a user can act on.
USER_ERRORS = (ValueError, OSError, RuntimeError, LookupError)


def _editable_meshes(context):
    """Selected mesh objects (the active one included) that are not in edit mode, nor the hand's
    own helpers (the preview mesh)."""
    objects = list(context.selected_objects)
    active = context.active_object
    if active is not None and active not in objects:
        objects.append(active)
    return [obj for obj in objects
            if obj.type == 'MESH' and obj.mode != 'EDIT' and hsb.ROLE_KEY not in obj]


def _selected_bound(context):
    return [obj for obj in _editable_meshes(context) if hsb.is_bound(obj)]


def _hand_option():
    return StringProperty(name="Hand", description="The hand (left or right); empty: every "
                          "enabled hand", default="", options={'SKIP_SAVE'})


def _clutches(scene) -> list[bool]:
    """The clutch of each enabled hand: engaged or not."""
    settings = scene.handsculpt
    return [hand_props(settings, h).engaged for h in enabled_hands(settings)]


def _hand(op) -> str | None:
    """The operator's hand option (None: every enabled hand); ValueError for anything else."""
    if not op.hand:
        return None
    if op.hand not in HANDS:
        raise ValueError(f"hand: expected left or right, got {op.hand!r}")
    return op.hand


def _fail(op, exc) -> set:
    op.report({'ERROR'}, str(exc) or type(exc).__name__)
    return {'CANCELLED'}


class HANDSCULPT_OT_bind(bpy.types.Operator):
    """Bind the selected meshes to the hand at its current pose"""

    bl_idname = "handsculpt.bind"
    bl_label = "Bind"
    bl_options = {'REGISTER', 'UNDO'}

    object_name: StringProperty(name="Object", description="Bind this object instead of the "
                                "selection (re-bind after its mesh changed)", default="",
                                options={'SKIP_SAVE'})

    @classmethod
    def poll(cls, context):
        return context.scene is not None and context.mode == 'OBJECT' and (
            bool(_editable_meshes(context)) or bool(sculpt.problems))

    def execute(self, context):
        if self.object_name:
            obj = context.scene.objects.get(self.object_name)
            if obj is None or obj.type != 'MESH':
                self.report({'ERROR'}, f"No mesh object named {self.object_name!r} in the scene")
                return {'CANCELLED'}
            objects = [obj]
        else:
            objects = _editable_meshes(context)
        if not objects:
            self.report({'ERROR'}, "Select one or more mesh objects to bind")
            return {'CANCELLED'}
        try:
            count, mapped, hands = sculpt.bind(context.scene, objects,
                                              live.scene_session(context.scene))
        except USER_ERRORS as exc:
            return _fail(self, exc)
        total = sum(len(obj.data.vertices) for obj in objects)
        onto = "the hand" if len(hands) == 1 else "the hands (" + ", ".join(hands) + ")"
        self.report({'INFO'}, f"Bound {count} object{'s' * (count != 1)}: {mapped:,} of "
                              f"{total:,} vertices mapped onto {onto}")
        return {'FINISHED'}


class HANDSCULPT_OT_unbind(bpy.types.Operator):
    """Remove the selected meshes' binding and HandSculpt modifier (their mesh data is as it
    was)"""

    bl_idname = "handsculpt.unbind"
    bl_label = "Unbind"
    bl_options = {'REGISTER', 'UNDO'}

    hand: _hand_option()

    @classmethod
    def poll(cls, context):
        return context.mode == 'OBJECT' and bool(_selected_bound(context))

    def execute(self, context):
        try:
            count = sculpt.unbind(context.scene, _selected_bound(context), _hand(self))
        except USER_ERRORS as exc:
            return _fail(self, exc)
        self.report({'INFO'}, f"Unbound {count} object{'s' * (count != 1)}")
        return {'FINISHED'}


class HANDSCULPT_OT_engage(bpy.types.Operator):
    """Engage the clutch: keep each bound object's current shape, bind it again at the hand's
    current pose and follow the hand from there"""

    bl_idname = "handsculpt.engage"
    bl_label = "Engage"
    bl_options = {'REGISTER', 'UNDO'}

    hand: _hand_option()

    @classmethod
    def poll(cls, context):
        scene = context.scene
        return scene is not None and context.mode == 'OBJECT' and \
            not all(_clutches(scene)) and scene.handsculpt.anchor is not None

    def execute(self, context):
        try:
            count = sculpt.engage(context.scene, live.scene_session(context.scene),
                                 _hand(self))
        except USER_ERRORS as exc:
            return _fail(self, exc)
        self.report({'INFO'}, f"Engaged: {count} object{'s follow' if count != 1 else ' follows'} "
                              "the hand")
        return {'FINISHED'}


class HANDSCULPT_OT_release(bpy.types.Operator):
    """Release the clutch: bound objects keep their shape while the hand moves on"""

    bl_idname = "handsculpt.release"
    bl_label = "Release"
    bl_options = {'REGISTER', 'UNDO'}

    hand: _hand_option()

    @classmethod
    def poll(cls, context):
        return context.scene is not None and any(_clutches(context.scene))

    def execute(self, context):
        try:
            sculpt.release(context.scene, _hand(self))
        except USER_ERRORS as exc:
            return _fail(self, exc)
        return {'FINISHED'}


class HANDSCULPT_OT_bake_shape_key(bpy.types.Operator):
    """Store the selected bound meshes' deformed shape as a shape key"""

    bl_idname = "handsculpt.bake_shape_key"
    bl_label = "Bake to Shape Key"
    bl_options = {'REGISTER', 'UNDO'}

    key_name: StringProperty(name="Shape Key", description="Name of the shape key to write",
                             default="HandSculpt")

    @classmethod
    def poll(cls, context):
        return context.mode == 'OBJECT' and bool(_selected_bound(context))

    def execute(self, context):
        objects = _selected_bound(context)
        try:
            for obj in objects:
                hsb.bake_shape_key(obj, self.key_name)
        except USER_ERRORS as exc:
            return _fail(self, exc)
        self.report({'INFO'}, f"Baked {len(objects)} shape key{'s' * (len(objects) != 1)} "
                              f"{self.key_name!r}")
        return {'FINISHED'}


class HANDSCULPT_OT_connect(bpy.types.Operator):
    """Start the hand source and follow it live (adds the hand anchor if the scene has none)"""

    bl_idname = "handsculpt.connect"
    bl_label = "Connect"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        scene = context.scene
        return scene is not None and feeds.connects(scene.handsculpt.source) and \
            not live.connected(scene)

    def execute(self, context):
        apply_defaults(context.scene.handsculpt, preferences(context))
        try:
            session = live.connect(context.scene)
        except USER_ERRORS as exc:
            return _fail(self, exc)
        self.report({'INFO'}, f"Connected: {scene_hands.source_label(session.kind)} at "
                              f"{1.0 / session.interval:.0f} Hz")
        return {'FINISHED'}


class HANDSCULPT_OT_disconnect(bpy.types.Operator):
    """Stop the hand source (and any recording)"""

    bl_idname = "handsculpt.disconnect"
    bl_label = "Disconnect"
    bl_options = {'REGISTER'}

    @classmethod
    def poll(cls, context):
        return live.connected()

    def execute(self, context):
        try:
            live.disconnect()
        except USER_ERRORS as exc:
            return _fail(self, exc)
        return {'FINISHED'}


class HANDSCULPT_OT_record(bpy.types.Operator):
    """Record the connected glove (and tracker) into a new glove log"""

    bl_idname = "handsculpt.record"
    bl_label = "Record"
    bl_options = {'REGISTER'}

    filepath: StringProperty(name="File", description="The new log (empty: a timestamped file "
                             "in the recording folder)", subtype='FILE_PATH', default="",
                             options={'SKIP_SAVE'})

    @classmethod
    def poll(cls, context):
        session = live.session()
        return session is not None and session.feed.live is not None and \
            not session.recording

    def execute(self, context):
        path = bpy.path.abspath(self.filepath) if self.filepath else None
        try:
            path = live.start_recording(context.scene, path)
        except (*USER_ERRORS, FileExistsError) as exc:
            return _fail(self, exc)
        self.report({'INFO'}, f"Recording to {path}")
        return {'FINISHED'}


class HANDSCULPT_OT_stop_recording(bpy.types.Operator):
    """Stop recording; the new log becomes the scene's replay log"""

    bl_idname = "handsculpt.stop_recording"
    bl_label = "Stop Recording"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        session = live.session()
        return session is not None and session.recording

    def execute(self, context):
        try:
            path = live.stop_recording()
        except USER_ERRORS as exc:
            return _fail(self, exc)
        context.scene.handsculpt.log_path = path
        self.report({'INFO'}, f"Recorded {os.path.basename(path)}")
        return {'FINISHED'}


class HANDSCULPT_OT_load_log(bpy.types.Operator, ImportHelper):
    """Load a glove log for the timeline to replay (scene frame to log time)"""

    bl_idname = "handsculpt.load_log"
    bl_label = "Load Log"
    bl_options = {'REGISTER', 'UNDO'}

    filename_ext = ".hslog"
    filter_glob: StringProperty(default="*.hslog;*.hslog.gz;*.log;*.gz", options={'HIDDEN'})
    set_frame_range: BoolProperty(name="Set Frame Range", description="Make the scene's frame "
                                  "range cover the log", default=True)

    @classmethod
    def poll(cls, context):
        return context.scene is not None and context.mode == 'OBJECT'

    def execute(self, context):
        scene = context.scene
        settings = scene.handsculpt
        try:
            hands = scene_hands.log_hands(self.filepath)
            replay = scene_hands.load_replay(self.filepath, hand=settings.handedness)
        except USER_ERRORS as exc:
            return _fail(self, exc)
        if live.connected(scene):
            live.disconnect()
        settings.log_path = self.filepath
        settings.source = 'LOG'
        if len(hands) == 2:                   # a two-hand log: both hands play
            other = hand_props(settings, other_hand(settings.handedness))
            other.log_path = ""
            other.enabled = True
            replay = scene_hands.load_hands_replay(settings)
        fps = scene.render.fps / scene.render.fps_base
        if self.set_frame_range:
            scene.frame_end = scene.frame_start + max(1, round(replay.duration * fps))
        # Frame-change handlers write mesh data: a render must not draw the UI meanwhile.
        scene.render.use_lock_interface = True
        live.on_frame_change(scene)
        count = sum(len(r) for r in (replay.replays.values() if len(hands) == 2 else [replay]))
        both = " (both hands)" if len(hands) == 2 else ""
        self.report({'INFO'}, f"Loaded {count:,} samples{both}, {replay.duration:.2f} s "
                              f"({replay.duration * fps:.0f} frames)")
        return {'FINISHED'}


classes = (
    HANDSCULPT_OT_bind,
    HANDSCULPT_OT_unbind,
    HANDSCULPT_OT_engage,
    HANDSCULPT_OT_release,
    HANDSCULPT_OT_bake_shape_key,
    HANDSCULPT_OT_connect,
    HANDSCULPT_OT_disconnect,
    HANDSCULPT_OT_record,
    HANDSCULPT_OT_stop_recording,
    HANDSCULPT_OT_load_log,
)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
