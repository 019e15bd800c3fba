"""Mesh files checked before Blender imports them: PLY (ascii and binary), OBJ and STL.

Blender's importers set a NaN or infinite vertex to the origin, accept face indices out of range,
turn an OBJ cut off mid-file into a partial mesh without a word, and crash on a PLY header that
claims more vertices than memory holds. `check_mesh_file` reads the file once, as a stream (a
chunk of records at a time, never the whole file), and raises MeshFileError, one line naming the
problem and where it is, for:

- a vertex coordinate that is not finite, or not finite once stored as float32 (Blender keeps
  float32): "vertex 12 (line 15) is not finite: y = nan";
- a face index outside the mesh's vertices: "face 3 (line 40): vertex index 9 is out of range
  (the file has 8 vertices)";
- a file that ends before what it declares: "the file ends at byte 1234, inside vertex 50 of 100:
  it is cut off";
- a header whose counts cannot fit the file's size, checked before anything is read past the
  header (a 2e9-vertex header on a 1 kB file): "the header declares 2000000000 vertices, 0
  faces: at least 24000000000 bytes after the header, and the file has 12".

What "cut off" means where the format does not say its own size:
- PLY declares every element's count, so any cut short of the last record is seen.
- A binary STL declares its triangle count: the file must be 84 + 50 x count bytes. An ascii
  STL must end with its `endsolid` line.
- An OBJ declares nothing, so a cut is seen only where it leaves a record incomplete: a `v`, `vt`
  or `vn` with too few numbers or a number cut to a non-number (`1.5e`), a face corner cut after
  its `/` (`4/`), a face with fewer than 3 corners, or a face naming a vertex the file has not
  defined yet (every OBJ writer writes an element's vertices before it; a face of a cut file can
  name one that was cut off). These are refused anywhere in the file, not only on its last line.
  A cut at the end of a line, or inside the digits of a last number, leaves a valid shorter file
  and cannot be seen. A `#` comment after a record is read as Blender reads it (`f 1 2 3 # tri`).

glTF, USD, Alembic and .blend files are left to their importers.
"""

from __future__ import annotations

import os
from pathlib import Path

from .base import MeshFileError
from .obj import check_obj
from .ply import check_ply
from .stl import check_stl

__all__ = ["MeshFileError", "check_mesh_file"]

_CHECKS = {".ply": check_ply, ".obj": check_obj, ".stl": check_stl}


def check_mesh_file(path: str | os.PathLike) -> None:
    """MeshFileError for a .ply, .obj or .stl file Blender would import wrong (see the module
    docstring); other suffixes are not checked. OSError where the file cannot be read."""
    path = Path(path)
    check = _CHECKS.get(path.suffix.lower())
    if check is None:
        return
    with open(path, "rb") as f:
        check(f, os.fstat(f.fileno()).st_size)
