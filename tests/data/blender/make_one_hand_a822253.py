"""Writes a .blend bound by HandSculpt before hands had names (commit a822253), and the offsets
that code computes for it."""
import sys
import numpy as np, bpy
import handsculpt.blender as hsb
from handsculpt.hand import HandModel, gesture_angles
out = sys.argv[1]
bpy.ops.wm.read_factory_settings(use_empty=True)
anchor = hsb.ensure_anchor()
anchor.location = (0.3, -0.2, 1.0); anchor.rotation_euler = (0.3, -0.2, 1.1)
bpy.context.view_layer.update()
model = HandModel()
flat, grasp = model.grid(gesture_angles("flat")), model.grid(gesture_angles("grasp"))
m = np.array(anchor.matrix_world)
bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8, radius=0.04,
                                     location=tuple(m[:3, :3] @ [0.0, 100.0, 55.0] + m[:3, 3]))
obj = bpy.context.active_object
obj.name = "Old"
settings = hsb.BindSettings(center_distance_mm=250.0)
hsb.place_center(anchor, flat, settings, palm_sign=model.palm_sign)
hsb.update_preview(anchor, flat, settings)
hsb.bind_object(obj, anchor, flat, settings, palm_sign=model.palm_sign)
hsb.set_strength(obj, 0.8)
offsets = hsb.deform_object(obj, anchor, grasp).copy()
bpy.ops.wm.save_as_mainfile(filepath=out + ".blend", compress=True)
np.savez(out + ".npz", grid=grasp, offsets=offsets)
print(len(obj.data.vertices), np.abs(offsets).max())
