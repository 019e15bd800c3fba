"""Names, settings, errors and the small matrix and mesh helpers the rest of the package shares."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

import bpy
import numpy as np

from .. import chord_parameters, extend_grid, uniform_parameters, HandSurface

# Point attributes of a bound mesh (all on the POINT domain).
ATTR_UV = "hs_uv"              # FLOAT2: (u, v) on the hand surface
ATTR_DISTANCE = "hs_distance"  # FLOAT: signed distance d along the ray
ATTR_WEIGHT = "hs_weight"      # FLOAT: border weight in [0, 1]
ATTR_MAPPED = "hs_mapped"      # BOOLEAN: the vertex's ray met the hand
ATTR_OFFSET = "hs_offset"      # FLOAT_VECTOR: displacement the modifier applies (local units)
ATTR_MAPPING = "hs_mapping"    # FLOAT_COLOR: the mapping view (optional)
# FLOAT_VECTOR: the shape frozen by the clutch, as a displacement from the mesh's own positions
# (added unscaled; the binding's rest shape is the mesh plus this). Absent until an Engage.
ATTR_BASE = "hs_base"

MODIFIER_NAME = "HandSculpt"          # the Geometry Nodes modifier on a bound mesh
NODE_GROUP_NAME = "HandSculpt Deform"  # the node group that modifier runs
PROP_KEY = "handsculpt"        # ID property on the mesh: the binding's small arrays and settings

# Custom property naming what a HandSculpt helper object is ("anchor", "center", "preview").
ROLE_KEY = "handsculpt_role"
# Custom property naming the hand ("left", "right") a centre or preview belongs to; absent on
# those of files saved before hands had names: they are the right hand's.
HAND_KEY = "handsculpt_hand"
# Version of the data layout in mesh[PROP_KEY].
BINDING_FORMAT = 1

RAMPS = ("linear", "smooth", "none")
PARAMETERIZATIONS = ("chord", "uniform")
MODES = ("central", "parallel")
# "ray": the paper's ray projection onto the B-spline hand surface; "earlier": the method of the
# paper's §2 (Bezier surface, base plane, parallel projection, blended normal with alpha).
METHODS = ("ray", "earlier")


class BindingMismatch(ValueError):
    """The mesh no longer fits its binding (vertex count changed, binding data missing or
    damaged). The message says what and suggests re-binding."""


class NotBoundError(ValueError):
    """The object has no HandSculpt binding."""


@dataclasses.dataclass
class BindSettings:
    """What a bind uses, stored with the binding (`mesh[PROP_KEY]["settings"]`)."""

    border_mm: float = 20.0            # border ring width of the hand surface
    ramp: str = "linear"               # border weight: "linear", "smooth", "none"
    refine: bool = True                # Newton refinement of the hit (exact bind pose)
    parameterization: str = "chord"    # "chord" (bind-pose chord lengths) or "uniform"
    mode: str = "central"              # "central" (rays from P_c) or "parallel"
    center_distance_mm: float = 250.0  # d_c, signed: + in front of the palm, - behind the hand
    strength: float = 1.0              # the modifier's Strength input
    # "ray" (the paper's method) or "earlier" (§2). The earlier method ignores ramp, refine,
    # parameterization, mode and center_distance_mm: it has no border weights and projects
    # every vertex along the base plane's normal, so the projection centre is irrelevant.
    method: str = "ray"
    alpha: float = 0.5                 # earlier method: blend of N'(u, v) (0) and N0 (1)

    def __post_init__(self):
        for name in ("border_mm", "center_distance_mm", "strength", "alpha"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"{name}: expected a finite number, got {value}")
            setattr(self, name, value)
        if self.border_mm < 0:
            raise ValueError(f"border_mm: expected >= 0, got {self.border_mm}")
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha: expected a number in [0, 1], got {self.alpha}")
        self.refine = bool(self.refine)
        for name, allowed in (("ramp", RAMPS), ("parameterization", PARAMETERIZATIONS),
                              ("mode", MODES), ("method", METHODS)):
            value = str(getattr(self, name))
            if value not in allowed:
                raise ValueError(f"{name}: expected one of {', '.join(allowed)}, got {value!r}")
            setattr(self, name, value)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "BindSettings":
        """Reads the fields it knows and ignores others (files saved by later versions); fields
        missing (files saved before they existed, e.g. method and alpha) take their defaults."""
        if hasattr(data, "to_dict"):          # an IDPropertyGroup
            data = data.to_dict()
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in dict(data).items() if k in known})


# ---------------------------------------------------------------------------------------------
# Hand grids and surfaces


def check_grid5(grid5_mm, name: str = "grid5_mm") -> np.ndarray:
    grid = np.asarray(grid5_mm, dtype=np.float64)
    if grid.shape != (5, 5, 3):
        raise ValueError(f"{name}: expected a (5, 5, 3) hand grid, got shape {grid.shape}")
    if not np.isfinite(grid).all():
        raise ValueError(f"{name}: every value must be finite")
    return grid


def parameters(grid7: np.ndarray, parameterization: str) -> tuple[np.ndarray, np.ndarray]:
    if parameterization == "uniform":
        return uniform_parameters()
    return chord_parameters(grid7)


def surface_mm(grid5_mm, settings: BindSettings) -> HandSurface:
    """The hand surface of a grid in hand space (mm), with the settings' border and
    parameterisation."""
    grid7 = extend_grid(check_grid5(grid5_mm), settings.border_mm)
    return HandSurface(grid7, *parameters(grid7, settings.parameterization))


# ---------------------------------------------------------------------------------------------
# Matrices


def as_array(matrix) -> np.ndarray:
    """A mathutils.Matrix as a float64 numpy array (rows as in Blender: M @ v)."""
    return np.array(matrix, dtype=np.float64)


def world_matrix(obj) -> np.ndarray:
    """obj's world matrix as a (4, 4) array, current even when the depsgraph has not run since
    a script moved it or its parents: computed from the transform channels (location,
    rotation, scale, deltas) through the parent chain. Objects with constraints or a bone or
    vertex parent use matrix_world as last evaluated."""
    if len(obj.constraints) or (obj.parent is not None and obj.parent_type != "OBJECT"):
        return as_array(obj.matrix_world)
    m = as_array(obj.matrix_basis)
    if obj.parent is not None:
        m = world_matrix(obj.parent) @ as_array(obj.matrix_parent_inverse) @ m
    return m


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(..., 3) points through a (4, 4) affine matrix, float64."""
    points = np.asarray(points, dtype=np.float64)
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def local_from_anchor(obj, anchor) -> np.ndarray:
    """M = obj.matrix_world^-1 @ anchor.matrix_world: hand mm -> obj's local space."""
    return np.linalg.inv(world_matrix(obj)) @ world_matrix(anchor)


# ---------------------------------------------------------------------------------------------
# Meshes


def mesh_of(obj):
    if obj is None or getattr(obj, "type", None) != "MESH":
        kind = None if obj is None else getattr(obj, "type", type(obj).__name__)
        name = getattr(obj, "name", obj)
        raise ValueError(f"{name}: expected a mesh object, got {kind}")
    return obj.data


def read_positions(mesh, out: np.ndarray | None = None) -> np.ndarray:
    """The mesh's vertex positions (n, 3) float32 (the 'position' attribute, the fast path;
    vertices.co where there is none)."""
    n = len(mesh.vertices)
    if out is None or out.shape != (n, 3):
        out = np.empty((n, 3), dtype=np.float32)
    attr = mesh.attributes.get("position")
    if attr is not None and attr.data_type == "FLOAT_VECTOR" and attr.domain == "POINT":
        attr.data.foreach_get("vector", out.reshape(-1))
    else:
        mesh.vertices.foreach_get("co", out.reshape(-1))
    return out


def point_attribute(mesh, name: str, data_type: str):
    """The POINT attribute `name` of `data_type`, created (or re-created when its type or domain
    is wrong)."""
    attr = mesh.attributes.get(name)
    if attr is not None and (attr.data_type != data_type or attr.domain != "POINT"):
        mesh.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = mesh.attributes.new(name, data_type, "POINT")
    return attr


def remove_attribute(mesh, name: str) -> None:
    attr = mesh.attributes.get(name)
    if attr is not None:
        mesh.attributes.remove(attr)


def tag_mesh(mesh) -> None:
    """Tells the depsgraph the mesh data changed (attribute writes through foreach_set do not)."""
    mesh.update_tag()


def link_like(obj, reference, scene=None) -> None:
    """Links obj into the collections of `reference` (or the scene's master collection)."""
    collections = list(getattr(reference, "users_collection", ()) or ())
    if not collections:
        scene = scene or bpy.context.scene
        collections = [scene.collection]
    for collection in collections:
        if obj.name not in collection.objects:
            collection.objects.link(obj)
