"""Binary PLY output for meshes (vertices float32, triangle faces)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["write_ply"]


def write_ply(path: str | Path, vertices: np.ndarray, faces: np.ndarray,
              colors: np.ndarray | None = None) -> None:
    """Writes a little-endian binary PLY: (n, 3) vertices, (m, 3) triangles, optional (n, 3)
    uint8 colours."""
    vertices = np.ascontiguousarray(vertices, dtype="<f4")
    faces = np.ascontiguousarray(faces, dtype="<i4")
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices: expected shape (n, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces: expected shape (m, 3), got {faces.shape}")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError("faces: indices outside the vertex range")
    props = ["property float x", "property float y", "property float z"]
    vertex_dtype = [("xyz", "<f4", 3)]
    if colors is not None:
        colors = np.ascontiguousarray(colors, dtype=np.uint8)
        if colors.shape != vertices.shape:
            raise ValueError(f"colors: expected shape {vertices.shape}, got {colors.shape}")
        props += ["property uchar red", "property uchar green", "property uchar blue"]
        vertex_dtype.append(("rgb", "u1", 3))
    header = "\n".join(["ply", "format binary_little_endian 1.0",
                        f"element vertex {len(vertices)}", *props,
                        f"element face {len(faces)}", "property list uchar int vertex_indices",
                        "end_header"]) + "\n"
    records = np.empty(len(vertices), dtype=vertex_dtype)
    records["xyz"] = vertices
    if colors is not None:
        records["rgb"] = colors
    face_records = np.empty(len(faces), dtype=[("n", "u1"), ("idx", "<i4", 3)])
    face_records["n"] = 3
    face_records["idx"] = faces
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(records.tobytes())
        f.write(face_records.tobytes())
