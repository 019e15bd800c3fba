"""Batch meshes: a mesh file into a fresh Blender scene, and the axis convention it came in with.

Blender is Z-up. Its OBJ importer reads a file as Y-up (up Y, forward -Z) and turns it to Z-up
(by the object's rotation: the mesh keeps the file's numbers, and batch binds in the object's
local space through its world matrix, so the hand meets the turned mesh), so a mesh another tool
wrote in Z-up coordinates lands rotated by 90 degrees about X; the PLY
and STL importers read a file as Z-up (up Z, forward Y: the file's own coordinates). These three
take up_axis / forward_axis options (Blender's names X Y Z -X -Y -Z here); glTF, USD and
Alembic importers take none (glTF is Y-up by its specification, USD says its up axis in the
stage, Alembic is Y-up: each importer converts on its own), and a .blend is opened as it is.
load_mesh passes the axes through and mesh_axes says, in one line, which convention a mesh was
read with, for the job's summary and for the warning of a mesh that maps to nothing.

Before Blender sees a PLY, OBJ or STL file, load_mesh has `meshcheck` read it through: a vertex
that is not finite, a face index out of range, a file cut off, or a header whose counts do not fit
the file's size is a BatchError naming the file and the place (Blender's importers would set the
vertex to the origin, drop or keep the face, import part of the file, or crash allocating).
"""

from __future__ import annotations

import os
from pathlib import Path

from ..logs.format import irregular
from ..meshcheck import MeshFileError, check_mesh_file

__all__ = ["AXES", "AXIS_FORMATS", "BatchError", "IMPORTERS", "MeshAxes", "UsageError",
           "check_axes", "load_mesh", "mesh_axes"]


class BatchError(Exception):
    """A job cannot go on; the message names the file and what is wrong (handsculpt.batch
    raises it too: one class for the whole batch)."""


class UsageError(BatchError):
    """An option that the job's files show to be wrong (a --bind-time outside the log, a --pair
    file that is not that hand's): the whole run is refused before anything runs, and the
    command line exits 2 (usage) naming the option, as argparse's own refusals."""

    def __init__(self, option: str, message: str):
        super().__init__(f"argument {option}: {message}")
        self.option, self.message = option, message


# File suffix -> Blender import operators to try, newest first (Blender 4.2 to 5.3).
IMPORTERS: dict[str, tuple[tuple[str, str], ...]] = {
    ".obj": (("wm", "obj_import"), ("import_scene", "obj")),
    ".ply": (("wm", "ply_import"), ("import_mesh", "ply")),
    ".stl": (("wm", "stl_import"), ("import_mesh", "stl")),
    ".gltf": (("import_scene", "gltf"),),
    ".glb": (("import_scene", "gltf"),),
    ".usd": (("wm", "usd_import"),),
    ".usda": (("wm", "usd_import"),),
    ".usdc": (("wm", "usd_import"),),
    ".usdz": (("wm", "usd_import"),),
    ".abc": (("wm", "alembic_import"),),
}

# Axis names as the command line takes them -> Blender's enum identifiers.
AXES = {"X": "X", "Y": "Y", "Z": "Z", "-X": "NEGATIVE_X", "-Y": "NEGATIVE_Y",
        "-Z": "NEGATIVE_Z"}
_NAMES = {v: k for k, v in AXES.items()}
# Suffixes whose importers take up_axis / forward_axis (bpy 4.2 and 5.3 both), with the file
# format's name for messages.
AXIS_FORMATS = {".obj": "OBJ", ".ply": "PLY", ".stl": "STL"}
# Their importers' defaults (up, forward) in bpy 4.2 and 5.3; mesh_axes reads the live ones.
AXIS_DEFAULTS = {".obj": ("Y", "-Z"), ".ply": ("Z", "Y"), ".stl": ("Z", "Y")}
# Why the others take none, for --help and the error of an axis option given for one.
NO_AXES = {".gltf": "glTF is Y-up by its specification; the importer converts it",
           ".glb": "glTF is Y-up by its specification; the importer converts it",
           ".usd": "USD states its up axis in the stage; the importer follows it",
           ".usda": "USD states its up axis in the stage; the importer follows it",
           ".usdc": "USD states its up axis in the stage; the importer follows it",
           ".usdz": "USD states its up axis in the stage; the importer follows it",
           ".abc": "Alembic is Y-up; the importer converts it",
           ".blend": "a .blend is opened as it is, in Blender's own Z-up coordinates"}


class MeshAxes:
    """The convention a mesh file was read with: up / forward as Blender names them ("Y",
    "-Z"; None where the importer takes no axes), whether they are the importer's defaults, and
    a line saying so ("up=Y forward=-Z (the OBJ importer's default)")."""

    def __init__(self, suffix: str, up: str | None, forward: str | None, default: bool,
                 text: str):
        self.suffix, self.up, self.forward, self.default, self.text = \
            suffix, up, forward, default, text

    def __str__(self) -> str:
        return self.text

    def hint(self) -> str:
        """What to try when the mesh maps to little or nothing, given this convention."""
        place = "it lies away from the palm: check its position and size against the " \
            "anchor (--anchor)"
        if self.up is None:
            return f"{place} (the axes: {self.text})"
        if self.up == "Z" and self.forward == "Y":
            other = "a mesh written Y-up (most OBJ exporters) lands rotated: try --up-axis Y " \
                    "--forward-axis=-Z"
        else:
            other = "a mesh written Z-up lands rotated: try --up-axis Z --forward-axis Y"
        return f"the mesh was imported with {self.text}; {other}; or {place}"


def check_axes(mesh: str | os.PathLike | None, up_axis: str | None,
               forward_axis: str | None) -> None:
    """ValueError ("up_axis: ..." / "forward_axis: ...") for an axis that is not one of AXES,
    the same axis twice, or (mesh given) axes for a mesh whose importer takes none, or one
    axis that meets the importer's default for the other (--forward-axis Y for an OBJ, whose
    default up is Y)."""
    for name, value in (("up_axis", up_axis), ("forward_axis", forward_axis)):
        if value is not None and value not in AXES:
            raise ValueError(f"{name}: expected one of {' '.join(AXES)}, got {value!r}")
    if up_axis is not None and forward_axis is not None and \
            up_axis.lstrip("-") == forward_axis.lstrip("-"):
        raise ValueError(f"forward_axis: expected an axis other than the up axis ({up_axis}), "
                         f"got {forward_axis}")
    if mesh is None:
        return
    suffix = Path(mesh).suffix.lower()
    given = "up_axis" if up_axis is not None else "forward_axis" if forward_axis else None
    if given and suffix not in AXIS_FORMATS:
        raise ValueError(f"{given}: {Path(mesh).name}: {_no_axes(suffix)}")
    if given and (up_axis is None or forward_axis is None) and suffix in AXIS_DEFAULTS:
        default = dict(zip(("up_axis", "forward_axis"), AXIS_DEFAULTS[suffix]))
        other = "forward_axis" if given == "up_axis" else "up_axis"
        value = up_axis or forward_axis
        if value.lstrip("-") == default[other].lstrip("-"):
            raise ValueError(f"{given}: expected an axis other than the {other.split('_')[0]} "
                             f"axis ({default[other]}, the {AXIS_FORMATS[suffix]} importer's "
                             f"default), got {value}; give --{other.replace('_', '-')} too")


def _no_axes(suffix: str) -> str:
    why = NO_AXES.get(suffix, f"{suffix} is not a mesh format batch reads")
    return (f"this importer takes no axis options ({why}); axes apply to "
            f"{', '.join(AXIS_FORMATS.values())} files")


def _operator(module: str, name: str):
    import bpy  # noqa: PLC0415

    op = getattr(getattr(bpy.ops, module), name)
    try:
        op.get_rna_type()
    except KeyError:
        return None
    return op


def _clean(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _importer(path: Path):
    suffix = path.suffix.lower()
    if suffix not in IMPORTERS:
        raise BatchError(f"{path}: unknown mesh format {suffix!r} (expected .blend or one of "
                         f"{', '.join(sorted(IMPORTERS))})")
    ops = [op for op in (_operator(m, n) for m, n in IMPORTERS[suffix]) if op is not None]
    if not ops:
        raise BatchError(f"{path}: this Blender has no importer for {suffix} files")
    return ops[0]


def mesh_axes(path: str | os.PathLike, up_axis: str | None = None,
              forward_axis: str | None = None) -> MeshAxes:
    """The convention load_mesh reads path with, given these options (None: the importer's
    default, read from this Blender's importer, not assumed)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in AXIS_FORMATS:
        return MeshAxes(suffix, None, None, True, NO_AXES.get(suffix, "its importer's own axes"))
    props = {p.identifier: p for p in _importer(path).get_rna_type().properties}
    if "up_axis" not in props or "forward_axis" not in props:
        return MeshAxes(suffix, None, None, True, "its importer's own axes (this Blender's "
                        f"{AXIS_FORMATS[suffix]} importer takes no axis options)")
    up = up_axis or _NAMES.get(props["up_axis"].default, props["up_axis"].default)
    forward = forward_axis or _NAMES.get(props["forward_axis"].default,
                                         props["forward_axis"].default)
    default = up_axis is None and forward_axis is None
    how = f"the {AXIS_FORMATS[suffix]} importer's default" if default else "--up-axis / " \
        "--forward-axis"
    return MeshAxes(suffix, up, forward, default, f"up={up} forward={forward} ({how})")


def load_mesh(path: str | os.PathLike, object_name: str | None = None,
              up_axis: str | None = None, forward_axis: str | None = None):
    """Loads the mesh into a fresh Blender session and returns the object: a .blend is opened
    (the object named object_name, or its only mesh object), other files are imported into an
    empty scene through the first import operator this Blender has, with up_axis /
    forward_axis (AXES names; None: the importer's default) where given. BatchError naming the
    file and what went wrong."""
    import bpy  # noqa: PLC0415

    import handsculpt.blender as hsb  # noqa: PLC0415

    path = Path(path)
    hsb.clear_cache()
    if not path.is_file():
        what = irregular(path)
        raise BatchError(f"{path}: {what}, not a regular file: a mesh is read from a file (a "
                         "pipe or device may block or never end)" if what else
                         f"{path}: no such mesh file")
    suffix = path.suffix.lower()
    if (up_axis or forward_axis) and suffix not in AXIS_FORMATS:
        raise BatchError(f"{path}: {_no_axes(suffix)}")
    try:
        check_axes(path, up_axis, forward_axis)
    except ValueError as exc:
        raise BatchError(f"{path}: {exc}") from None
    if suffix == ".blend":
        try:
            bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
        except RuntimeError as exc:
            raise BatchError(f"{path}: Blender could not open it ({_clean(exc)})") from None
        hsb.clear_cache()
    else:
        op = _importer(path)
        try:
            check_mesh_file(path)
        except MeshFileError as exc:
            raise BatchError(f"{path}: {exc}") from None
        except OSError as exc:
            raise BatchError(f"{path}: cannot read it ({exc.strerror or exc})") from None
        options = {name: AXES[value] for name, value in
                   (("up_axis", up_axis), ("forward_axis", forward_axis)) if value is not None}
        props = {p.identifier for p in op.get_rna_type().properties}
        if not set(options) <= props:
            raise BatchError(f"{path}: this Blender's {suffix} importer takes no axis options")
        bpy.ops.wm.read_factory_settings(use_empty=True)
        hsb.clear_cache()
        try:
            result = op(filepath=str(path), **options)
        except RuntimeError as exc:
            raise BatchError(f"{path}: Blender could not import it ({_clean(exc)})") from None
        if "FINISHED" not in result:
            raise BatchError(f"{path}: Blender's importer did not finish ({sorted(result)})")
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    if object_name is not None:
        obj = bpy.data.objects.get(object_name)
        if obj is None or obj.type != "MESH":
            names = ", ".join(sorted(o.name for o in meshes)) or "none"
            what = "no object" if obj is None else f"a {obj.type} object, not a mesh,"
            raise BatchError(f"{path}: {what} named {object_name!r} (mesh objects: {names})")
    elif len(meshes) == 1:
        obj = meshes[0]
    elif not meshes:
        raise BatchError(f"{path}: no mesh in the file (is it a valid {suffix} file?)")
    else:
        names = ", ".join(sorted(o.name for o in meshes))
        raise BatchError(f"{path}: several mesh objects ({names}); pass --object NAME")
    if len(obj.data.vertices) == 0:
        raise BatchError(f"{path}: the mesh {obj.name!r} has no vertices")
    if obj.name not in bpy.context.scene.objects:
        bpy.context.scene.collection.objects.link(obj)
    return obj
