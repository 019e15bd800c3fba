"""The sidebar panel (3D Viewport, tab HandSculpt): source, hand, binding and status."""

from __future__ import annotations

import bpy

import handsculpt.blender as hsb

from . import feeds, live
from .feeds import tracker_process
from .hand_settings import HANDS, enabled_hands, hand_props, other_hand, scene_hand, two_hands
from .properties import CUSTOM_PORT
from .sculpt import library_hand, object_hands, problems


def _status_line(settings) -> str:
    exact = settings.status_mapped - settings.status_fallback
    return (f"{settings.status_rate_hz:.0f} Hz · {settings.status_frame_ms:.1f} ms · "
            f"{settings.status_mapped:,} mapped ({exact:,} exact, "
            f"{settings.status_fallback:,} fallback) · {settings.status_unmapped:,} unmapped")


class VIEW3D_PT_handsculpt(bpy.types.Panel):
    """HandSculpt: the hand source, the clutch and the status line"""

    bl_label = "HandSculpt"
    bl_idname = "VIEW3D_PT_handsculpt"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "HandSculpt"

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "handsculpt")

    def draw(self, context):
        layout = self.layout
        settings = context.scene.handsculpt
        layout.prop(settings, "source")

        row = layout.row(align=True)
        if feeds.connects(settings.source):
            if live.connected(context.scene):
                row.operator("handsculpt.disconnect", icon='CANCEL')
            else:
                row.operator("handsculpt.connect", icon='PLAY')
        else:
            row.operator("handsculpt.load_log", icon='FILEBROWSER')

        row = layout.row(align=True)
        row.scale_y = 1.4
        row.operator("handsculpt.bind", icon='LINKED')
        if not two_hands(settings):
            _clutch_button(row, settings.engaged)
        else:
            for hand in enabled_hands(settings):
                _draw_hand(layout, context.scene, hand)
        _draw_bound_hands(layout, context)

        box = layout.box()
        box.label(text=_status_line(settings), icon='INFO')
        if settings.status_message:
            box.label(text=settings.status_message)
        for name, message in sorted(problems.items()):
            warn = layout.box()
            warn.alert = True
            warn.label(text=message, icon='ERROR')
            op = warn.operator("handsculpt.bind", text=f"Re-bind {name}", icon='FILE_REFRESH')
            op.object_name = name


def _clutch_button(layout, engaged: bool, hand: str = "", text: str | None = None) -> None:
    """Release while engaged, Engage while released; `hand` empty: every enabled hand."""
    if engaged:
        op = layout.operator("handsculpt.release", icon='PAUSE', depress=True,
                             **({} if text is None else {"text": text}))
    else:
        op = layout.operator("handsculpt.engage", icon='HAND',
                             **({} if text is None else {"text": text}))
    op.hand = hand


def _draw_hand(layout, scene, hand: str) -> None:
    """One hand's box: its status, its projection centre and its clutch."""
    settings = scene.handsculpt
    props = hand_props(settings, hand)
    box = layout.box()
    row = box.row(align=True)
    row.label(text=f"{hand.capitalize()} hand", icon='VIEW_PAN')
    _clutch_button(row, props.engaged, hand, "Release" if props.engaged else "Engage")
    box.label(text=live.hand_status(scene, hand))
    anchor = settings.anchor
    center = None if anchor is None else hsb.find_center(anchor, hand=library_hand(scene, hand))
    box.label(text=f"Centre: {center.name if center is not None else 'placed at Bind'}",
              icon='EMPTY_AXIS')
    col = box.column(align=True)
    col.prop(props, "mode")
    sub = col.column(align=True)
    sub.active = props.mode == 'central'
    sub.prop(props, "center_distance_mm")


def _draw_bound_hands(layout, context) -> None:
    """Which hands the selected objects are bound to."""
    for obj in list(context.selected_objects)[:4]:
        hands = object_hands(obj)
        if hands:
            layout.label(text=f"{obj.name}: bound to {', '.join(hands)}", icon='LINKED')


def _draw_hands_choice(col, settings) -> None:
    """The scene's hand, the second hand's switch, and its own channel where it has one."""
    own = scene_hand(settings)
    other = hand_props(settings, other_hand(own))
    col.prop(settings, "handedness")
    col.prop(other, "enabled", text=f"{other_hand(own).capitalize()} Hand Too")
    if not other.enabled:
        return
    for section in feeds.kind_feed(settings.source).hand_sections:
        HAND_SECTIONS[section](col, settings)


def _draw_hand_gloves(col, settings) -> None:
    """Each hand's glove: the other hand's port and speed, and each one's tracker station."""
    for hand in HANDS:
        props = hand_props(settings, hand)
        col.label(text=f"{hand.capitalize()} glove")
        if props is not settings:
            col.prop(props, "glove_port")
            if props.glove_port == CUSTOM_PORT:
                col.prop(props, "glove_port_text")
            col.prop(props, "glove_baud")
        if settings.tracker != 'NONE':
            col.prop(props, "tracker_station")


def _draw_hand_log(col, settings) -> None:
    """The other hand's own log (else both come from the scene's two-hand log)."""
    other = other_hand(scene_hand(settings))
    props = hand_props(settings, other)
    col.prop(props, "log_path", text=f"{other.capitalize()} Log")


# What the second hand adds, by the name a feed class lists in its hand_sections.
HAND_SECTIONS = {"gloves": _draw_hand_gloves, "log": _draw_hand_log}


class _SubPanel:
    """What the HandSculpt tab's sub-panels share: where they live, and when they show."""

    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "HandSculpt"
    bl_parent_id = "VIEW3D_PT_handsculpt"

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "handsculpt")


class VIEW3D_PT_handsculpt_source(_SubPanel, bpy.types.Panel):
    bl_label = "Source"
    bl_idname = "VIEW3D_PT_handsculpt_source"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.handsculpt
        kind = feeds.kind_feed(settings.source)
        col = layout.column()
        for section in kind.panel_sections:
            SECTIONS[section](layout, col, settings)
        if kind.offers_two_hands:
            _draw_hands_choice(col, settings)
        else:
            col.prop(settings, "handedness")
        if kind.draws_hand_size:
            col.prop(settings, "hand_size")

        if kind.records:
            session = live.session()
            row = layout.row(align=True)
            if session is not None and session.recording:
                row.operator("handsculpt.stop_recording", icon='SNAP_FACE')
            else:
                row.operator("handsculpt.record", icon='REC')
            layout.prop(settings, "record_directory")


def _draw_pose(layout, col, settings) -> None:
    col.prop(settings, "gesture")
    col.prop(settings, "blend", slider=True)
    col.prop(settings, "animate")


def _draw_glove(layout, col, settings) -> None:
    col.prop(settings, "glove_port")
    if settings.glove_port == CUSTOM_PORT:
        col.prop(settings, "glove_port_text")
    col.prop(settings, "glove_baud")
    col.prop(settings, "calibration_path")
    col.separator()
    col.prop(settings, "tracker")
    if settings.tracker != 'NONE':
        col.prop(settings, "tracker_port")
        if settings.tracker_port == CUSTOM_PORT:
            col.prop(settings, "tracker_port_text")
        col.prop(settings, "tracker_baud")


def _draw_osc(layout, col, settings) -> None:
    col.prop(settings, "osc_host")
    col.prop(settings, "osc_port")


def _draw_leap(layout, col, settings) -> None:
    col.prop(settings, "leap_host")
    col.prop(settings, "leap_port")


def _draw_vmc(layout, col, settings) -> None:
    col.prop(settings, "vmc_host")
    col.prop(settings, "vmc_port")


def _draw_log(layout, col, settings) -> None:
    col.prop(settings, "log_path")
    col.prop(settings, "log_offset_s")


def _draw_armature(layout, col, settings) -> None:
    col.prop(settings, "armature")


def _draw_camera(layout, col, settings) -> None:
    """The camera's input and mirror choice, and a warning where the camera part is missing."""
    col.prop(settings, "camera_input")
    if settings.camera_input == 'VIDEO':
        col.prop(settings, "camera_video")
    else:
        col.prop(settings, "camera_device")
    col.prop(settings, "camera_mirror")
    missing = tracker_process.missing_parts() if tracker_process.TRACKER_PREFIX is None else []
    if missing:
        warn = layout.box()
        warn.alert = True
        warn.label(text="The camera part is not installed", icon='ERROR')
        warn.label(text="Install and enable the HandSculpt Camera extension")
        warn.label(text=f"(missing {', '.join(missing)})")


# The Source panel's sections, by the name a feed class lists in its panel_sections.
SECTIONS = {"pose": _draw_pose, "glove": _draw_glove, "osc": _draw_osc, "leap": _draw_leap,
            "vmc": _draw_vmc, "camera": _draw_camera,
            "log": _draw_log, "armature": _draw_armature}


class VIEW3D_PT_handsculpt_binding(_SubPanel, bpy.types.Panel):
    bl_label = "Binding"
    bl_idname = "VIEW3D_PT_handsculpt_binding"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.handsculpt
        col = layout.column()
        col.prop(settings, "method")
        earlier = settings.method == 'earlier'
        if earlier:
            col.prop(settings, "alpha", slider=True)
        if two_hands(settings):
            col.prop(settings, "blend_rule")
        sub = col.column()
        sub.active = not earlier            # the earlier method has no projection centre
        sub.prop(settings, "mode")
        sub = sub.column()
        sub.active = settings.mode == 'central' and not earlier
        sub.prop(settings, "center_distance_mm")
        col.prop(settings, "strength")
        col.separator()
        col.prop(settings, "border_mm")
        sub = col.column()
        sub.active = not earlier            # ray-method settings
        sub.prop(settings, "ramp")
        sub.prop(settings, "refine")
        sub.prop(settings, "parameterization")
        col.separator()
        col.prop(settings, "mapping_view")
        col.prop(settings, "preview")
        sub = col.column()
        sub.active = settings.preview
        sub.prop(settings, "preview_triangles")
        col.prop(settings, "anchor")
        row = layout.row(align=True)
        row.operator("handsculpt.unbind", icon='UNLINKED')
        row.operator("handsculpt.bake_shape_key", icon='SHAPEKEY_DATA')


classes = (VIEW3D_PT_handsculpt, VIEW3D_PT_handsculpt_source, VIEW3D_PT_handsculpt_binding)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
