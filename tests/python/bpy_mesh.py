"""Reading a mesh's vertex positions in real bpy, for the Blender tests: its own (rest) positions,
and the positions after its modifiers (what the HandSculpt modifier shows)."""

from __future__ import annotations

import bpy
import numpy as np


def rest_positions(obj) -> np.ndarray:
    """(n, 3) float32: the mesh data's own positions."""
    out = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.vertices.foreach_get("co", out)
    return out.reshape(-1, 3)


def evaluated_positions(obj) -> np.ndarray:
    """(n, 3) float32: the positions after the object's modifiers, from the evaluated depsgraph."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        out = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", out)
    finally:
        evaluated.to_mesh_clear()
    return out.reshape(-1, 3)
